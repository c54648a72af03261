use super::{Constraint, ConstraintContext, ConstraintKind, ConstraintRows};
use crate::model::Model;
use crate::tasks::image_points::{ImagePointMotion, PixelJacobians, check_pixel};
use crate::tasks::{FramePoint, PinholeCamera, Projection, TaskError};

/// The central zone of an [`ImageDeadBandConstraint`], centred on a pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DeadBandZone {
    /// `|u - u_c| <= half_width`, `|v - v_c| <= half_height` \[px\].
    Box {
        /// Half width \[px\].
        half_width: f64,
        /// Half height \[px\].
        half_height: f64,
    },
    /// `|p - c| <= radius` \[px\].
    Circle {
        /// Radius \[px\].
        radius: f64,
    },
}

/// A dead-band in the image: a point stays inside a central zone, and the
/// rows have no effect while it is well inside.
///
/// For a [`DeadBandZone::Box`] the rows are the point's pixel rates
/// (2 rows, `J_u qdot`, `J_v qdot` \[px/s\]); for a
/// [`DeadBandZone::Circle`] the rate of its distance `r = |p - c|` from the
/// centre (1 row, `(p - c)^T J_p / r` \[px/s\]). `J_u`, `J_v` are the
/// pixel Jacobians with the camera's and the point's motion, as in
/// [`KeepInViewConstraint`](super::KeepInViewConstraint). Each side is a
/// velocity damper that wakes up only near its edge: with `d` \[px\] the
/// pixels left to that edge,
///
/// ```text
/// d <= activation:  rate of approach <= lambda d   (lambda capped at 1/dt)
/// d >  activation:  no bound (+-inf)
/// ```
///
/// so inside the zone, farther than `activation` from its edges, the rows
/// are free and the camera is left alone; a point outside the zone is
/// brought back at `lambda` times its distance. With a weak centring task
/// ([`ImageCentroidTask`](crate::tasks::ImageCentroidTask) or
/// [`ImagePointTask`](crate::tasks::ImagePointTask) at a low gain) this
/// gives a calm camera: it moves when a tool reaches the edge of the
/// central zone, not at every tremor. The row count never changes. A point
/// behind the camera is [`TaskError::BehindCamera`]. Hard by default.
#[derive(Debug, Clone)]
pub struct ImageDeadBandConstraint {
    camera: PinholeCamera,
    point: FramePoint,
    zone: DeadBandZone,
    centre: [f64; 2],
    activation: f64,
    gain: f64,
    kind: ConstraintKind,
    scratch: PixelJacobians,
    last: Option<Projection>,
}

impl ImageDeadBandConstraint {
    /// Default damper gain `lambda` \[1/s\].
    pub const DEFAULT_GAIN: f64 = 10.0;
    /// Default activation distance \[px\].
    pub const DEFAULT_ACTIVATION: f64 = 60.0;

    /// Keeps `point` inside `zone` about the principal point of `camera`.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite point or a zone
    /// size that is not finite and > 0.
    pub fn new(
        camera: PinholeCamera,
        point: FramePoint,
        zone: DeadBandZone,
    ) -> Result<Self, TaskError> {
        crate::tasks::check_finite3(&point.point, "dead-band point")?;
        let ok = |v: f64| v.is_finite() && v > 0.0;
        let valid = match zone {
            DeadBandZone::Box {
                half_width,
                half_height,
            } => ok(half_width) && ok(half_height),
            DeadBandZone::Circle { radius } => ok(radius),
        };
        if !valid {
            return Err(TaskError::InvalidParameter {
                name: "dead-band zone",
                reason: "sizes must be finite and > 0 [px]",
            });
        }
        Ok(Self {
            centre: camera.principal_point(),
            camera,
            point,
            zone,
            activation: Self::DEFAULT_ACTIVATION,
            gain: Self::DEFAULT_GAIN,
            kind: ConstraintKind::Hard,
            scratch: PixelJacobians::default(),
            last: None,
        })
    }

    /// Sets the damper gain `lambda` \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] unless finite and > 0.
    pub fn with_gain(mut self, gain: f64) -> Result<Self, TaskError> {
        self.gain = super::damper_gain(gain)?;
        Ok(self)
    }

    /// Sets the activation distance \[px\]: a side's bound is finite only
    /// within this many pixels of its edge (or outside the zone).
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] unless finite and > 0.
    pub fn with_activation(mut self, activation: f64) -> Result<Self, TaskError> {
        if !(activation.is_finite() && activation > 0.0) {
            return Err(TaskError::InvalidParameter {
                name: "dead-band activation",
                reason: "must be finite and > 0 [px]",
            });
        }
        self.activation = activation;
        Ok(self)
    }

    /// Sets the zone's centre \[px\] (default: the principal point).
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite pixel.
    pub fn with_centre(mut self, centre: [f64; 2]) -> Result<Self, TaskError> {
        check_pixel(centre, "dead-band centre")?;
        self.centre = centre;
        Ok(self)
    }

    /// Makes the rows soft with slack weight `weight` \[1/(px/s)^2\].
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] unless finite and > 0.
    pub fn soft(mut self, weight: f64) -> Result<Self, TaskError> {
        self.kind = ConstraintKind::soft(weight)?;
        Ok(self)
    }

    /// The zone.
    pub fn zone(&self) -> DeadBandZone {
        self.zone
    }

    /// Whether `pixel` \[px\] is inside the zone.
    pub fn contains(&self, pixel: [f64; 2]) -> bool {
        let (du, dv) = (pixel[0] - self.centre[0], pixel[1] - self.centre[1]);
        match self.zone {
            DeadBandZone::Box {
                half_width,
                half_height,
            } => du.abs() <= half_width && dv.abs() <= half_height,
            DeadBandZone::Circle { radius } => du.hypot(dv) <= radius,
        }
    }

    /// The projection of the last evaluation.
    pub fn last_projection(&self) -> Option<&Projection> {
        self.last.as_ref()
    }

    /// The damped bound for `left` pixels to an edge: finite within the
    /// activation distance, `+inf` beyond.
    fn bound(&self, left: f64, rate: f64) -> f64 {
        if left <= self.activation {
            rate * left
        } else {
            f64::INFINITY
        }
    }
}

impl Constraint for ImageDeadBandConstraint {
    fn dim(&self) -> usize {
        match self.zone {
            DeadBandZone::Box { .. } => 2,
            DeadBandZone::Circle { .. } => 1,
        }
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        self.scratch
            .prepare(model, &self.camera, std::iter::once(&self.point))
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        let state = context.state;
        self.last = None;
        self.scratch.camera(
            state,
            &self.camera,
            "dead-band scratch (call prepare with the model)",
        )?;
        let rate = self.gain.min(1.0 / context.dt);
        let [cu, cv] = self.centre;
        match self.zone {
            DeadBandZone::Box {
                half_width,
                half_height,
            } => {
                let a = &mut rows.a;
                let proj = self.scratch.point(
                    state,
                    &self.camera,
                    &self.point,
                    ImagePointMotion::Tracked,
                    |j, du, dv| {
                        a[(0, j)] = du;
                        a[(1, j)] = dv;
                    },
                )?;
                self.last = Some(proj);
                let [u, v] = proj.pixel;
                rows.lower[0] = -self.bound(u - (cu - half_width), rate);
                rows.upper[0] = self.bound(cu + half_width - u, rate);
                rows.lower[1] = -self.bound(v - (cv - half_height), rate);
                rows.upper[1] = self.bound(cv + half_height - v, rate);
            }
            DeadBandZone::Circle { radius } => {
                let world = state.point_position(self.point.frame, &self.point.point)?;
                let pixel = self.camera.project(state, &world)?.pixel;
                let (du0, dv0) = (pixel[0] - cu, pixel[1] - cv);
                let r = du0.hypot(dv0);
                // At the centre the radial direction is undefined; the row
                // is then zero and free (the edge is `radius` away).
                let (nu, nv) = if r > 1e-9 {
                    (du0 / r, dv0 / r)
                } else {
                    (0.0, 0.0)
                };
                let a = &mut rows.a;
                let proj = self.scratch.point(
                    state,
                    &self.camera,
                    &self.point,
                    ImagePointMotion::Tracked,
                    |j, du, dv| {
                        a[(0, j)] = nu * du + nv * dv;
                    },
                )?;
                self.last = Some(proj);
                rows.lower[0] = f64::NEG_INFINITY;
                rows.upper[0] = if r > 1e-9 {
                    self.bound(radius - r, rate)
                } else {
                    f64::INFINITY
                };
            }
        }
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        self.kind
    }

    fn name(&self) -> &str {
        "image dead-band"
    }
}
