use faer::Mat;
use nalgebra::Vector3;

use super::{Constraint, ConstraintContext, ConstraintKind, ConstraintRows};
use crate::model::{JacobianFrame, KinematicState, Model};
use crate::tasks::{FramePoint, PinholeCamera, Projection, TaskError};

/// Keeps a point inside the image with a margin: the four inequalities
///
/// `m <= u <= W - m`, `m <= v <= H - m`   \[px\]
///
/// (image `W x H` \[px\], margin `m` \[px\]) as two two-sided damped rows,
/// velocity-damper style:
///
/// `-lambda (u - m) <= J_u qdot <= lambda (W - m - u)`, and the same in `v`,
///
/// so a border is approached no faster than `lambda` times the pixels left
/// (`lambda` capped at `1/dt`), and a point outside the margin is brought
/// back at that rate. The point is a [`FramePoint`] (an instrument tip on
/// another arm, or a point fixed on the base), projected with its true
/// depth. With `p_c = R^T (p - o)` the point in the optical frame
/// (`x = X/Z`, `y = Y/Z`), `J_cam` the camera frame's 6 x dof Jacobian in
/// its own axes and `J_p` the point's 3 x dof Jacobian in base axes:
///
/// ```text
/// J_u = fx (L_u J_cam + (1/Z) [1  0  -x] R^T J_p)
/// J_v = fy (L_v J_cam + (1/Z) [0  1  -y] R^T J_p)
/// ```
///
/// with `L_u`, `L_v` the rows of the point interaction matrix of
/// [`ImagePointTask`](crate::tasks::ImagePointTask) (the camera's own
/// motion); the second term is the point's motion, so both arms' joints
/// enter. A point behind the camera is reported as
/// [`TaskError::BehindCamera`], as by `ImagePointTask`; the level then
/// fails and says so. Hard by default.
#[derive(Debug, Clone)]
pub struct KeepInViewConstraint {
    camera: PinholeCamera,
    point: FramePoint,
    margin: f64,
    gain: f64,
    kind: ConstraintKind,
    camera_jacobian: Mat<f64>,
    point_jacobian: Vec<Vector3<f64>>,
    last: Option<Projection>,
}

impl KeepInViewConstraint {
    /// Default damper gain `lambda` \[1/s\].
    pub const DEFAULT_GAIN: f64 = 10.0;

    /// Keeps `point` at least `margin` \[px\] inside `camera`'s image.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite point, or a margin
    /// that is negative, non-finite or leaves no image (`2 m >= W` or
    /// `2 m >= H`).
    pub fn new(camera: PinholeCamera, point: FramePoint, margin: f64) -> Result<Self, TaskError> {
        crate::tasks::check_finite3(&point.point, "keep-in-view point")?;
        let (w, h) = camera.size();
        if !(margin.is_finite() && margin >= 0.0 && 2.0 * margin < w && 2.0 * margin < h) {
            return Err(TaskError::InvalidParameter {
                name: "image margin",
                reason: "must be finite, >= 0 and leave part of the image [px]",
            });
        }
        Ok(Self {
            camera,
            point,
            margin,
            gain: Self::DEFAULT_GAIN,
            kind: ConstraintKind::Hard,
            camera_jacobian: Mat::zeros(6, 0),
            point_jacobian: Vec::new(),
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

    /// Makes the rows soft with slack weight `weight` \[1/(px/s)^2\].
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] unless finite and > 0.
    pub fn soft(mut self, weight: f64) -> Result<Self, TaskError> {
        self.kind = ConstraintKind::soft(weight)?;
        Ok(self)
    }

    /// The margin \[px\].
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Whether `pixel` is inside the image by at least the margin.
    pub fn inside_margin(&self, pixel: [f64; 2]) -> bool {
        let (w, h) = self.camera.size();
        let m = self.margin;
        (m..=w - m).contains(&pixel[0]) && (m..=h - m).contains(&pixel[1])
    }

    /// The projection of the last evaluation (`None` before the first, or
    /// after a point behind the camera).
    pub fn last_projection(&self) -> Option<&Projection> {
        self.last.as_ref()
    }

    /// The point's projection at the configuration of `state`.
    ///
    /// # Errors
    /// As [`PinholeCamera::project`].
    pub fn projection(&self, state: &KinematicState) -> Result<Projection, TaskError> {
        let p = state.point_position(self.point.frame, &self.point.point)?;
        self.camera.project(state, &p)
    }
}

impl Constraint for KeepInViewConstraint {
    fn dim(&self) -> usize {
        2
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        crate::tasks::check_frames(model, &[self.camera.frame(), self.point.frame])?;
        self.camera_jacobian = Mat::zeros(6, model.nv());
        self.point_jacobian = vec![Vector3::zeros(); model.nv()];
        Ok(())
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        let state = context.state;
        crate::tasks::check_scratch(
            "keep-in-view scratch (call prepare with the model)",
            state.dof(),
            self.point_jacobian.len(),
        )?;
        self.last = None;
        let proj = self.projection(state)?;
        self.last = Some(proj);
        state.frame_jacobian_into(
            self.camera.frame(),
            JacobianFrame::Local,
            self.camera_jacobian.as_mut(),
        )?;
        state.point_jacobian_columns(
            self.point.frame,
            &self.point.point,
            &mut self.point_jacobian,
        )?;
        let to_camera = state.frame_pose(self.camera.frame())?.rotation.inverse();
        let (fx, fy) = self.camera.focal();
        let z = proj.point.z;
        let (x, y) = (proj.point.x / z, proj.point.y / z);
        let [lu, lv] = crate::tasks::camera::interaction_rows(&proj.point);
        for j in 0..state.dof() {
            let (mut du, mut dv) = (0.0, 0.0);
            for r in 0..6 {
                du += lu[r] * self.camera_jacobian[(r, j)];
                dv += lv[r] * self.camera_jacobian[(r, j)];
            }
            let pc = to_camera * self.point_jacobian[j];
            du += (pc.x - x * pc.z) / z;
            dv += (pc.y - y * pc.z) / z;
            rows.a[(0, j)] = fx * du;
            rows.a[(1, j)] = fy * dv;
        }
        let rate = self.gain.min(1.0 / context.dt);
        let (w, h) = self.camera.size();
        let m = self.margin;
        let [u, v] = proj.pixel;
        rows.lower[0] = -rate * (u - m);
        rows.upper[0] = rate * (w - m - u);
        rows.lower[1] = -rate * (v - m);
        rows.upper[1] = rate * (h - m - v);
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        self.kind
    }

    fn name(&self) -> &str {
        "keep in view"
    }
}
