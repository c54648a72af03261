use faer::MatMut;
use nalgebra::{Isometry3, Matrix6, Vector6};

use super::se3::{se3_log, se3_right_jacobian_inverse};
use super::{
    Task, TaskError, TaskGains, check_finite3, check_frames, check_rotation, check_scratch,
};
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

/// What a pose task adds to its [`TaskGains`]: the orientation rows' own
/// gain (by default the task's gain, which then drives all six rows) and
/// one weight per axis (rows `[x y z rx ry rz]`, in the axes chosen by
/// [`PoseAxes`]).
///
/// Position rows are in \[m\] and orientation rows in \[rad\]: with equal
/// weights, 1 mm of position error costs as much as 1 mrad of orientation
/// error; scale the axis weights to trade one for the other.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PoseRows {
    orientation_gain: Option<f64>,
    axis_weights: [f64; 6],
}

impl Default for PoseRows {
    fn default() -> Self {
        Self {
            orientation_gain: None,
            axis_weights: [1.0; 6],
        }
    }
}

/// The pose-specific setters of a pose task (a struct with `gains:
/// TaskGains` and `rows: PoseRows` fields); `with_gain`, `with_weight`,
/// `gains` and `gains_mut` come from `gains_setters!`.
macro_rules! pose_setters {
    ($t:ty) => {
        super::gains_setters!($t);

        impl $t {
            /// Gives the three orientation rows their own gain \[1/s\]
            /// (builder style); without it they use the task's gain
            /// ([`Self::with_gain`], which then is the position rows').
            ///
            /// # Errors
            /// [`TaskError::InvalidGain`] for a negative or non-finite value.
            pub fn with_orientation_gain(mut self, gain: f64) -> Result<Self, TaskError> {
                self.set_orientation_gain(gain)?;
                Ok(self)
            }

            /// Sets the orientation rows' own gain \[1/s\].
            ///
            /// # Errors
            /// [`TaskError::InvalidGain`] for a negative or non-finite value.
            pub fn set_orientation_gain(&mut self, gain: f64) -> Result<(), TaskError> {
                if !(gain.is_finite() && gain >= 0.0) {
                    return Err(TaskError::InvalidGain { value: gain });
                }
                self.rows.orientation_gain = Some(gain);
                Ok(())
            }

            /// The orientation rows' gain \[1/s\]: their own, or the task's.
            pub fn orientation_gain(&self) -> f64 {
                self.rows.orientation_gain.unwrap_or(self.gains.gain())
            }

            /// Sets the weights of rows `[x y z rx ry rz]`, in the axes of
            /// [`Self::with_axes`] (builder style; 0 masks an axis out); the
            /// task's weight multiplies them.
            ///
            /// # Errors
            /// [`TaskError::InvalidWeight`] for a negative or non-finite entry.
            pub fn with_axis_weights(mut self, weights: [f64; 6]) -> Result<Self, TaskError> {
                self.set_axis_weights(weights)?;
                Ok(self)
            }

            /// Sets the weights of rows `[x y z rx ry rz]`.
            ///
            /// # Errors
            /// [`TaskError::InvalidWeight`] for a negative or non-finite entry.
            pub fn set_axis_weights(&mut self, weights: [f64; 6]) -> Result<(), TaskError> {
                if let Some(&w) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
                    return Err(TaskError::InvalidWeight { value: w });
                }
                self.rows.axis_weights = weights;
                Ok(())
            }

            /// The weights of rows `[x y z rx ry rz]`.
            pub fn axis_weights(&self) -> &[f64; 6] {
                &self.rows.axis_weights
            }

            /// Writes the error in `axes` (builder style; default
            /// [`PoseAxes::Target`]).
            pub fn with_axes(mut self, axes: PoseAxes) -> Self {
                self.axes = axes;
                self
            }
        }
    };
}

/// The `Task` methods shared by the pose tasks (use inside `impl Task`).
macro_rules! pose_task_gains {
    () => {
        fn gain(&self) -> f64 {
            self.gains.gain()
        }

        fn weight(&self) -> f64 {
            self.gains.weight()
        }

        fn row_gain(&self, row: usize) -> f64 {
            if row < 3 {
                self.gains.gain()
            } else {
                self.orientation_gain()
            }
        }

        fn row_weight(&self, row: usize) -> f64 {
            self.gains.weight() * self.rows.axis_weights.get(row).copied().unwrap_or(0.0)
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
    body_jacobian: &[f64],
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
    for (j, col) in body_jacobian.chunks_exact(6).enumerate() {
        if col.iter().all(|v| *v == 0.0) {
            continue;
        }
        let out = map_column(map.as_slice(), col);
        match jacobian.as_mut().col_mut(j).try_as_col_major_mut() {
            Some(dst) => dst.as_slice_mut()[..6].copy_from_slice(&out),
            None => {
                for (r, v) in out.into_iter().enumerate() {
                    jacobian[(r, j)] = v;
                }
            }
        }
    }
}

/// `map v` for a column-major 6 x 6 `map = [[A, B], [0, D]]` whose lower
/// left block is exact zeros (`J_r^-1` of SE(3) is, and so is its product
/// with `blockdiag(R, R)`): nalgebra's product, a sum over the columns in
/// order, with the three products by those zeros left out of rows 3-5 (the
/// same values, a zero's sign aside).
#[inline(always)]
fn map_column(m: &[f64], v: &[f64]) -> [f64; 6] {
    let mut out = [0.0; 6];
    for (i, o) in out.iter_mut().enumerate() {
        let first = if i < 3 { 0 } else { 3 };
        let mut y = m[i + 6 * first] * v[first];
        for k in first + 1..6 {
            y += m[i + 6 * k] * v[k];
        }
        *o = y;
    }
    out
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
/// Rows 0-2 use the task's gain, rows 3-5 the orientation gain
/// ([`FramePoseTask::with_orientation_gain`], by default the task's gain);
/// each row has its own weight ([`FramePoseTask::with_axis_weights`]). The error is defined for rotation
/// errors below pi \[rad\].
#[derive(Debug, Clone)]
pub struct FramePoseTask {
    frame: FrameId,
    target: Isometry3<f64>,
    axes: PoseAxes,
    gains: TaskGains,
    rows: PoseRows,
    local: Vec<f64>,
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
            gains: TaskGains::default(),
            rows: PoseRows::default(),
            local: Vec::new(),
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
        self.local = vec![0.0; 6 * model.nv()];
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        check_scratch(SCRATCH, state.dof(), self.local.len() / 6)?;
        let pose = *state.frame_pose(self.frame)?;
        let nv = state.dof();
        state.frame_jacobian_into(
            self.frame,
            JacobianFrame::Local,
            MatMut::from_column_major_slice_mut(&mut self.local, 6, nv),
        )?;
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
    gains: TaskGains,
    rows: PoseRows,
    relative: Vec<f64>,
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
            gains: TaskGains::default(),
            rows: PoseRows::default(),
            relative: Vec::new(),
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
        self.relative = vec![0.0; 6 * model.nv()];
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        check_scratch(SCRATCH, state.dof(), self.relative.len() / 6)?;
        let pose = state.relative_pose(self.a, self.b)?;
        state.relative_frame_jacobian_into(
            self.a,
            self.b,
            RelativeAxes::Frame,
            MatMut::from_column_major_slice_mut(&mut self.relative, 6, state.dof()),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::test_support::Lcg;

    /// `map_column` gives nalgebra's product (`==`: a zero of either sign
    /// is a zero) for maps shaped as `J_r^-1` of SE(3), in either axes, on
    /// columns with exact zeros and signed zeros among them.
    #[test]
    fn the_block_product_equals_the_full_one() {
        let mut rng = Lcg(0xb10c);
        let draw = |rng: &mut Lcg| match rng.range(0.0, 8.0) as usize {
            0 => 0.0,
            1 => -0.0,
            2 => rng.range(-1e-300, 1e-300),
            3 => rng.range(-1e150, 1e150),
            _ => rng.range(-3.0, 3.0),
        };
        for case in 0..20_000 {
            let xi = Vector6::from_fn(|_, _| rng.range(-1.5, 1.5));
            let mut map = se3_right_jacobian_inverse(&xi);
            if case % 2 == 1 {
                let r = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                ))
                .to_rotation_matrix()
                .into_inner();
                let mut m = Matrix6::zeros();
                m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
                m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
                map = m * map;
            }
            let v = Vector6::from_fn(|_, _| draw(&mut rng));
            let full = map * v;
            let block = map_column(map.as_slice(), v.as_slice());
            assert_eq!(full.as_slice(), &block[..], "case {case}");
        }
    }
}
