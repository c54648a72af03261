use faer::MatMut;

use super::image_points::{ImagePointMotion, PixelJacobians, check_pixel, check_points};
use super::{FramePoint, PinholeCamera, Task, TaskError, TaskGains, gains_setters};
use crate::model::{KinematicState, Model};

/// Centre what several points span: the centroid of their pixels goes to a
/// desired pixel (two instrument tips: the middle of the work).
///
/// With `p_i = (u_i, v_i)` the pixels of the `N` points \[px\]:
///
/// * e(q) = (1/N) sum_i p_i - p_d  (2 rows) \[px\]
/// * J(q) = (1/N) sum_i J_i(q)  (2 x dof) \[px/rad\]
///
/// where `J_i` is the pixel Jacobian of point `i` with both motions, the
/// camera's (the point interaction matrix of Chaumette & Hutchinson 2006,
/// eq. 11) and the point's own (a point on another arm), as in
/// [`KeepInViewConstraint`](crate::constraints::KeepInViewConstraint);
/// with [`ImagePointMotion::Static`] the camera's term only.
/// The points are [`FramePoint`]s; the camera is any model frame. The
/// desired pixel defaults to the principal point. A point behind the
/// camera is [`TaskError::BehindCamera`].
#[derive(Debug, Clone)]
pub struct ImageCentroidTask {
    camera: PinholeCamera,
    points: Vec<FramePoint>,
    desired: [f64; 2],
    gains: TaskGains,
    motion: ImagePointMotion,
    scratch: PixelJacobians,
    last: Option<[f64; 2]>,
}

gains_setters!(ImageCentroidTask);

impl ImageCentroidTask {
    /// Centres the centroid of `points` (at least one) in `camera`'s image.
    /// Gain 1 \[1/s\], weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for no points or a non-finite point.
    pub fn new(camera: PinholeCamera, points: &[FramePoint]) -> Result<Self, TaskError> {
        check_points(points, 1)?;
        Ok(Self {
            desired: camera.principal_point(),
            camera,
            points: points.to_vec(),
            gains: TaskGains::default(),
            motion: ImagePointMotion::Tracked,
            scratch: PixelJacobians::default(),
            last: None,
        })
    }

    /// Sets the desired centroid pixel \[px\] (builder style).
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite pixel.
    pub fn with_desired(mut self, pixel: [f64; 2]) -> Result<Self, TaskError> {
        check_pixel(pixel, "desired centroid pixel")?;
        self.desired = pixel;
        Ok(self)
    }

    /// The centroid pixel of the last evaluation \[px\].
    pub fn last_centroid(&self) -> Option<[f64; 2]> {
        self.last
    }
}

impl ImageCentroidTask {
    /// Which motions the Jacobian takes in (builder style; default
    /// [`ImagePointMotion::Tracked`], the exact derivative).
    /// [`ImagePointMotion::Static`] leaves the points' own motion out: with
    /// a low gain, a camera that follows slowly instead of compensating
    /// every motion of the tools.
    pub fn with_point_motion(mut self, motion: ImagePointMotion) -> Self {
        self.motion = motion;
        self
    }
}

impl Task for ImageCentroidTask {
    fn dim(&self) -> usize {
        2
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        self.scratch.prepare(model, &self.camera, &self.points)
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        self.last = None;
        self.scratch.camera(
            state,
            &self.camera,
            "image centroid scratch (call Task::prepare with the model)",
        )?;
        let share = 1.0 / self.points.len() as f64;
        let mut centroid = [0.0; 2];
        for j in 0..state.dof() {
            jacobian[(0, j)] = 0.0;
            jacobian[(1, j)] = 0.0;
        }
        for p in &self.points {
            let proj = self
                .scratch
                .point(state, &self.camera, p, self.motion, |j, du, dv| {
                    jacobian[(0, j)] += share * du;
                    jacobian[(1, j)] += share * dv;
                })?;
            centroid[0] += share * proj.pixel[0];
            centroid[1] += share * proj.pixel[1];
        }
        self.last = Some(centroid);
        error[0] = centroid[0] - self.desired[0];
        error[1] = centroid[1] - self.desired[1];
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "image centroid"
    }
}
