use faer::{Mat, MatMut};
use nalgebra::{Isometry3, Matrix6, Vector6};

use super::se3::{se3_log, se3_right_jacobian_inverse};
use super::{Task, TaskError, check_finite3, check_frames, check_rotation, check_scratch};
use crate::model::{FrameId, JacobianFrame, KinematicState, Model, RelativeAxes};

/// The axes a pose error is written in: they decide which axes the
/// per-axis weights ([`FramePoseTask::with_axis_weights`]) weigh or mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum PoseAxes {
    /// The target frame's axes (equal to the frame's own at convergence);
    /// pink's and mink's convention. Masking rotation about z frees the
    /// tool's roll.
    #[default]
    Target,
    /// The reference's axes: the base frame for [`FramePoseTask`], frame `b`
    /// for [`RelativeFramePoseTask`]. Masking rotation about z frees the
    /// yaw about the base's vertical.
    Reference,
}

/// Gains and weights of a pose task: one gain for the three position rows,
/// one for the three orientation rows, an overall weight and one weight per
/// axis (rows `[x y z rx ry rz]`, in the axes chosen by [`PoseAxes`]).
///
/// Position rows are in \[m\] and orientation rows in \[rad\]: with equal
/// weights, 1 mm of position error costs as much as 1 mrad of orientation
/// error; scale the axis weights to trade one for the other.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseGains {
    position_gain: f64,
    orientation_gain: f64,
    weight: f64,
    axis_weights: [f64; 6],
}

impl Default for PoseGains {
    /// Gains 1 \[1/s\], weight 1, every axis weight 1.
    fn default() -> Self {
        Self {
            position_gain: 1.0,
            orientation_gain: 1.0,
            weight: 1.0,
            axis_weights: [1.0; 6],
        }
    }
}

fn check_non_negative(value: f64, error: TaskError) -> Result<(), TaskError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(error)
    }
}

impl PoseGains {
    /// The gain of the three position rows \[1/s\].
    pub fn position_gain(&self) -> f64 {
        self.position_gain
    }

    /// The gain of the three orientation rows \[1/s\].
    pub fn orientation_gain(&self) -> f64 {
        self.orientation_gain
    }

    /// The task's weight in its level.
    pub fn weight(&self) -> f64 {
        self.weight
    }

    /// The weights of rows `[x y z rx ry rz]`.
    pub fn axis_weights(&self) -> &[f64; 6] {
        &self.axis_weights
    }

    /// Sets both gains \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] for a negative or non-finite value.
    pub fn set_gain(&mut self, gain: f64) -> Result<(), TaskError> {
        self.set_position_gain(gain)?;
        self.set_orientation_gain(gain)
    }

    /// Sets the position gain \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] for a negative or non-finite value.
    pub fn set_position_gain(&mut self, gain: f64) -> Result<(), TaskError> {
        check_non_negative(gain, TaskError::InvalidGain { value: gain })?;
        self.position_gain = gain;
        Ok(())
    }

    /// Sets the orientation gain \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] for a negative or non-finite value.
    pub fn set_orientation_gain(&mut self, gain: f64) -> Result<(), TaskError> {
        check_non_negative(gain, TaskError::InvalidGain { value: gain })?;
        self.orientation_gain = gain;
        Ok(())
    }

    /// Sets the task's weight.
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] for a negative or non-finite value.
    pub fn set_weight(&mut self, weight: f64) -> Result<(), TaskError> {
        check_non_negative(weight, TaskError::InvalidWeight { value: weight })?;
        self.weight = weight;
        Ok(())
    }

    /// Sets the weights of rows `[x y z rx ry rz]` (0 masks an axis out).
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] for a negative or non-finite entry.
    pub fn set_axis_weights(&mut self, weights: [f64; 6]) -> Result<(), TaskError> {
        for w in weights {
            check_non_negative(w, TaskError::InvalidWeight { value: w })?;
        }
        self.axis_weights = weights;
        Ok(())
    }

    fn row_gain(&self, row: usize) -> f64 {
        if row < 3 {
            self.position_gain
        } else {
            self.orientation_gain
        }
    }

    fn row_weight(&self, row: usize) -> f64 {
        self.weight * self.axis_weights.get(row).copied().unwrap_or(0.0)
    }
}

/// The builder-style setters of a pose task (a struct with a
/// `gains: PoseGains` field).
macro_rules! pose_setters {
    ($t:ty) => {
        impl $t {
            /// Sets both gains \[1/s\] (builder style).
            ///
            /// # Errors
            /// [`TaskError::InvalidGain`].
            pub fn with_gain(mut self, gain: f64) -> Result<Self, TaskError> {
                self.gains.set_gain(gain)?;
                Ok(self)
            }

            /// Sets the position gain \[1/s\] (builder style).
            ///
            /// # Errors
            /// [`TaskError::InvalidGain`].
            pub fn with_position_gain(mut self, gain: f64) -> Result<Self, TaskError> {
                self.gains.set_position_gain(gain)?;
                Ok(self)
            }

            /// Sets the orientation gain \[1/s\] (builder style).
            ///
            /// # Errors
            /// [`TaskError::InvalidGain`].
            pub fn with_orientation_gain(mut self, gain: f64) -> Result<Self, TaskError> {
                self.gains.set_orientation_gain(gain)?;
                Ok(self)
            }

            /// Sets the weight (builder style).
            ///
            /// # Errors
            /// [`TaskError::InvalidWeight`].
            pub fn with_weight(mut self, weight: f64) -> Result<Self, TaskError> {
                self.gains.set_weight(weight)?;
                Ok(self)
            }

            /// Sets the weights of rows `[x y z rx ry rz]`, in the axes of
            /// [`Self::with_axes`] (builder style; 0 masks an axis out).
            ///
            /// # Errors
            /// [`TaskError::InvalidWeight`].
            pub fn with_axis_weights(mut self, weights: [f64; 6]) -> Result<Self, TaskError> {
                self.gains.set_axis_weights(weights)?;
                Ok(self)
            }

            /// Writes the error in `axes` (builder style; default
            /// [`PoseAxes::Target`]).
            pub fn with_axes(mut self, axes: PoseAxes) -> Self {
                self.axes = axes;
                self
            }

            /// Gains and weights, mutable (setters validate).
            pub fn gains_mut(&mut self) -> &mut PoseGains {
                &mut self.gains
            }

            /// Gains and weights.
            pub fn gains(&self) -> &PoseGains {
                &self.gains
            }
        }
    };
}

/// The `Task` methods shared by the pose tasks (use inside `impl Task`).
macro_rules! pose_task_gains {
    () => {
        fn gain(&self) -> f64 {
            self.gains.position_gain
        }

        fn weight(&self) -> f64 {
            self.gains.weight
        }

        fn row_gain(&self, row: usize) -> f64 {
            self.gains.row_gain(row)
        }

        fn row_weight(&self, row: usize) -> f64 {
            self.gains.row_weight(row)
        }
    };
}

/// The name a pose task's unprepared scratch is reported under.
const SCRATCH: &str = "pose task scratch (call Task::prepare with the model)";

fn check_pose(pose: &Isometry3<f64>) -> Result<(), TaskError> {
    check_finite3(&pose.translation.vector, "pose target translation")?;
    check_rotation(&pose.rotation, "pose target rotation")
}

/// Writes `e` and `J = M J_r(e)^-1 J_body` for the error
/// `e = M log(target^-1 pose)`, with `M = blockdiag(R, R)` rotating the
/// error into the reference's axes when `axes` is [`PoseAxes::Reference`]
/// (`R` the target's rotation) and `M = I` otherwise.
fn pose_error(
    pose: &Isometry3<f64>,
    target: &Isometry3<f64>,
    axes: PoseAxes,
    body_jacobian: &Mat<f64>,
    error: &mut [f64],
    mut jacobian: MatMut<'_, f64>,
) {
    let log = se3_log(&(target.inverse() * pose));
    let mut map: Matrix6<f64> = se3_right_jacobian_inverse(&log);
    let mut e: Vector6<f64> = log;
    if axes == PoseAxes::Reference {
        let r = target.rotation.to_rotation_matrix().into_inner();
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        map = m * map;
        e = m * e;
    }
    error[..6].copy_from_slice(e.as_slice());
    for j in 0..body_jacobian.ncols() {
        let col = body_jacobian.col(j);
        if (0..6).all(|r| col[r] == 0.0) {
            continue;
        }
        let c = Vector6::from_fn(|r, _| col[r]);
        let out = map * c;
        for r in 0..6 {
            jacobian[(r, j)] = out[r];
        }
    }
}

/// The pose (position and orientation) of a frame: one SE(3) task.
///
/// * e(q) = log(T_target^-1 T(q))   (6 rows `[rho; phi]`): the twist that
///   takes the target pose to the current one in unit time, in the target's
///   axes ([`PoseAxes::Target`], the default) or rotated into the base
///   frame's axes ([`PoseAxes::Reference`]). `phi` is the rotation vector
///   \[rad\] of `R_target^T R`; `rho` \[m\] is the translation error
///   `R_target^T (p - p_target)`, to first order in the rotation (exactly,
///   `J_l(phi)^-1` times it).
/// * J(q) = J_r(e)^-1 J_local(q)    (6 x nv): the exact derivative of `e`,
///   with `J_local` the frame Jacobian in the frame's own axes and `J_r` the
///   right Jacobian of SE(3).
///
/// Rows 0-2 use the position gain, rows 3-5 the orientation gain; each row
/// has its own weight ([`PoseGains`]). The error is defined for rotation
/// errors below pi \[rad\].
#[derive(Debug, Clone)]
pub struct FramePoseTask {
    frame: FrameId,
    target: Isometry3<f64>,
    axes: PoseAxes,
    gains: PoseGains,
    local: Mat<f64>,
}

pose_setters!(FramePoseTask);

impl FramePoseTask {
    /// Drives `frame` to `target` (`base_from_frame`: position \[m\] and
    /// orientation in the base frame). Gains 1 \[1/s\], weights 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite translation or a
    /// rotation that is not a finite unit quaternion.
    pub fn new(frame: FrameId, target: Isometry3<f64>) -> Result<Self, TaskError> {
        check_pose(&target)?;
        Ok(Self {
            frame,
            target,
            axes: PoseAxes::default(),
            gains: PoseGains::default(),
            local: Mat::zeros(6, 0),
        })
    }

    /// The target (`base_from_frame`).
    pub fn target(&self) -> &Isometry3<f64> {
        &self.target
    }

    /// Sets the target (`base_from_frame`).
    ///
    /// # Errors
    /// As [`FramePoseTask::new`].
    pub fn set_target(&mut self, target: Isometry3<f64>) -> Result<(), TaskError> {
        check_pose(&target)?;
        self.target = target;
        Ok(())
    }

    /// Sets the target to the frame's pose at the configuration of
    /// `state` (pink's `set_target_from_configuration`): hold it there.
    ///
    /// # Errors
    /// [`TaskError::Model`] for a frame of another model.
    pub fn set_target_from(&mut self, state: &KinematicState) -> Result<(), TaskError> {
        let target = *state.frame_pose(self.frame)?;
        self.set_target(target)
    }
}

impl Task for FramePoseTask {
    fn dim(&self) -> usize {
        6
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        check_frames(model, &[self.frame])?;
        self.local = Mat::zeros(6, model.nv());
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        check_scratch(SCRATCH, state.dof(), self.local.ncols())?;
        let pose = *state.frame_pose(self.frame)?;
        state.frame_jacobian_into(self.frame, JacobianFrame::Local, self.local.as_mut())?;
        pose_error(&pose, &self.target, self.axes, &self.local, error, jacobian);
        Ok(())
    }

    pose_task_gains!();

    fn name(&self) -> &str {
        "frame pose"
    }
}

/// The pose of frame `a` in frame `b`: two hands holding an object, or a
/// tool held in a camera's view, whatever the base does.
///
/// * e(q) = log(T_target^-1 T_ab(q))   (6 rows): as [`FramePoseTask`] with
///   `T_ab = b_from_a` ([`KinematicState::relative_pose`]) in place of the
///   base-frame pose; [`PoseAxes::Reference`] rotates it into `b`'s axes.
/// * J(q) = J_r(e)^-1 J_rel(q)        (6 x nv): `J_rel` the relative Jacobian
///   in `a`'s axes ([`KinematicState::relative_frame_jacobian_into`] with
///   [`RelativeAxes::Frame`]), so the joints `a` and `b` share (a floating
///   base included) have exactly zero columns.
#[derive(Debug, Clone)]
pub struct RelativeFramePoseTask {
    a: FrameId,
    b: FrameId,
    target: Isometry3<f64>,
    axes: PoseAxes,
    gains: PoseGains,
    relative: Mat<f64>,
}

pose_setters!(RelativeFramePoseTask);

impl RelativeFramePoseTask {
    /// Drives the pose of `a` in `b` (`b_from_a`) to `target_in_b`.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for `a == b`, a non-finite
    /// translation or a rotation that is not a finite unit quaternion.
    pub fn new(a: FrameId, b: FrameId, target_in_b: Isometry3<f64>) -> Result<Self, TaskError> {
        if a == b {
            return Err(TaskError::InvalidParameter {
                name: "relative frames",
                reason: "a frame relative to itself does not move",
            });
        }
        check_pose(&target_in_b)?;
        Ok(Self {
            a,
            b,
            target: target_in_b,
            axes: PoseAxes::default(),
            gains: PoseGains::default(),
            relative: Mat::zeros(6, 0),
        })
    }

    /// The target (`b_from_a`).
    pub fn target(&self) -> &Isometry3<f64> {
        &self.target
    }

    /// Sets the target (`b_from_a`).
    ///
    /// # Errors
    /// As [`RelativeFramePoseTask::new`].
    pub fn set_target(&mut self, target_in_b: Isometry3<f64>) -> Result<(), TaskError> {
        check_pose(&target_in_b)?;
        self.target = target_in_b;
        Ok(())
    }

    /// Sets the target to the pose of `a` in `b` at the configuration of
    /// `state`: hold the two frames as they are.
    ///
    /// # Errors
    /// [`TaskError::Model`] for a frame of another model.
    pub fn set_target_from(&mut self, state: &KinematicState) -> Result<(), TaskError> {
        let target = state.relative_pose(self.a, self.b)?;
        self.set_target(target)
    }
}

impl Task for RelativeFramePoseTask {
    fn dim(&self) -> usize {
        6
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        check_frames(model, &[self.a, self.b])?;
        self.relative = Mat::zeros(6, model.nv());
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        check_scratch(SCRATCH, state.dof(), self.relative.ncols())?;
        let pose = state.relative_pose(self.a, self.b)?;
        state.relative_frame_jacobian_into(
            self.a,
            self.b,
            RelativeAxes::Frame,
            self.relative.as_mut(),
        )?;
        pose_error(
            &pose,
            &self.target,
            self.axes,
            &self.relative,
            error,
            jacobian,
        );
        Ok(())
    }

    pose_task_gains!();

    fn name(&self) -> &str {
        "relative frame pose"
    }
}
