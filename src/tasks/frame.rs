use faer::MatMut;
use nalgebra::{UnitQuaternion, Vector3};

use super::se3::so3_left_jacobian_inverse;
use super::{
    Task, TaskError, TaskGains, check_finite3, check_frames, check_rotation, check_scratch,
    gains_setters,
};
use crate::model::{FrameId, JacobianFrame, KinematicState, Model};

/// Position of a point fixed on a frame.
///
/// * e(q) = p(q) - p_target   (3 rows) \[m\], base frame
/// * J(q) = dp/dq             (3 x dof), the point Jacobian in base axes
#[derive(Debug, Clone)]
pub struct FramePositionTask {
    frame: FrameId,
    point: Vector3<f64>,
    target: Vector3<f64>,
    gains: TaskGains,
}

gains_setters!(FramePositionTask);

impl FramePositionTask {
    /// Drives the origin of `frame` to `target` \[m\] (base frame).
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target.
    pub fn new(frame: FrameId, target: Vector3<f64>) -> Result<Self, TaskError> {
        check_finite3(&target, "position target")?;
        Ok(Self {
            frame,
            point: Vector3::zeros(),
            target,
            gains: TaskGains::default(),
        })
    }

    /// Uses a point fixed on the frame (given in frame coordinates \[m\])
    /// instead of its origin.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite point.
    pub fn with_point(mut self, point_in_frame: Vector3<f64>) -> Result<Self, TaskError> {
        check_finite3(&point_in_frame, "point on frame")?;
        self.point = point_in_frame;
        Ok(self)
    }

    /// The target \[m\], base frame.
    pub fn target(&self) -> &Vector3<f64> {
        &self.target
    }

    /// Sets the target \[m\], base frame.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target.
    pub fn set_target(&mut self, target: Vector3<f64>) -> Result<(), TaskError> {
        check_finite3(&target, "position target")?;
        self.target = target;
        Ok(())
    }

    /// Sets the target to where the task's point is at the configuration
    /// of `state` (pink's `set_target_from_configuration`): hold it there.
    ///
    /// # Errors
    /// [`TaskError::Model`] for a frame of another model.
    pub fn set_target_from(&mut self, state: &KinematicState) -> Result<(), TaskError> {
        let target = state.point_position(self.frame, &self.point)?;
        self.set_target(target)
    }
}

impl Task for FramePositionTask {
    fn dim(&self) -> usize {
        3
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        check_frames(model, &[self.frame])
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        let p = state.point_position(self.frame, &self.point)?;
        for i in 0..3 {
            error[i] = p[i] - self.target[i];
        }
        state.point_jacobian_into(self.frame, &self.point, jacobian)?;
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "frame position"
    }
}

/// Orientation of a frame.
///
/// * e(q) = log(R(q) R_target^T)   (3 rows) \[rad\]: the rotation vector that
///   takes the target orientation to the current one, in base axes.
/// * J(q) = J_l^{-1}(e) J_w(q)     (3 x dof), with J_w the angular rows of the
///   world-aligned frame Jacobian and J_l^{-1} the inverse left Jacobian of
///   SO(3), so that J is the exact derivative of e (not only at e = 0).
///
/// The error is well defined for rotation angles below pi \[rad\]; at exactly
/// pi the direction of the error is ambiguous.
#[derive(Debug, Clone)]
pub struct FrameOrientationTask {
    frame: FrameId,
    target: UnitQuaternion<f64>,
    gains: TaskGains,
    angular: Vec<f64>,
}

gains_setters!(FrameOrientationTask);

impl FrameOrientationTask {
    /// Drives the orientation of `frame` to `target` (`base_from_frame`
    /// rotation). Gain 1 \[1/s\], weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a target that is not a finite
    /// unit quaternion (e.g. one normalised from zeros).
    pub fn new(frame: FrameId, target: UnitQuaternion<f64>) -> Result<Self, TaskError> {
        check_rotation(&target, "orientation target")?;
        Ok(Self {
            frame,
            target,
            gains: TaskGains::default(),
            angular: Vec::new(),
        })
    }

    /// The target orientation.
    pub fn target(&self) -> &UnitQuaternion<f64> {
        &self.target
    }

    /// Sets the target orientation.
    ///
    /// # Errors
    /// As [`FrameOrientationTask::new`].
    pub fn set_target(&mut self, target: UnitQuaternion<f64>) -> Result<(), TaskError> {
        check_rotation(&target, "orientation target")?;
        self.target = target;
        Ok(())
    }

    /// Sets the target to the frame's orientation at the configuration of
    /// `state`: hold it.
    ///
    /// # Errors
    /// [`TaskError::Model`] for a frame of another model.
    pub fn set_target_from(&mut self, state: &KinematicState) -> Result<(), TaskError> {
        let target = state.frame_pose(self.frame)?.rotation;
        self.set_target(target)
    }
}

impl Task for FrameOrientationTask {
    fn dim(&self) -> usize {
        3
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        check_frames(model, &[self.frame])?;
        self.angular = vec![0.0; 6 * model.nv()];
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        let n = state.dof();
        check_scratch(
            "orientation task scratch (call Task::prepare with the model)",
            6 * n,
            self.angular.len(),
        )?;
        let rotation = state.frame_pose(self.frame)?.rotation;
        let e = (rotation * self.target.inverse()).scaled_axis();
        error[..3].copy_from_slice(e.as_slice());
        let full = faer::MatMut::from_column_major_slice_mut(&mut self.angular, 6, n);
        state.frame_jacobian_into(self.frame, JacobianFrame::WorldAligned, full)?;
        let inv = so3_left_jacobian_inverse(&e);
        for j in 0..n {
            let w = Vector3::new(
                self.angular[6 * j + 3],
                self.angular[6 * j + 4],
                self.angular[6 * j + 5],
            );
            let col = inv * w;
            for r in 0..3 {
                jacobian[(r, j)] = col[r];
            }
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "frame orientation"
    }
}
