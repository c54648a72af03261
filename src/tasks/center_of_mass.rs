use faer::MatMut;
use nalgebra::Vector3;

use super::{Task, TaskError, TaskGains, check_finite3, check_scratch, gains_setters};
use crate::model::{KinematicState, Model, ModelErrorKind};

/// The centre of mass of the whole robot, all three axes or some of them.
///
/// * e(q) = c(q) - c_target   (rows: the chosen axes of x, y, z in that
///   order; 3 by default, 2 for [`CenterOfMassTask::horizontal`]) \[m\],
///   base frame
/// * J(q) = dc/dq             (rows x nv), the centre-of-mass Jacobian in
///   base axes, `sum_i m_i J_p(link i, p_i) / M`
///
/// with `c(q) = sum_i m_i p_i(q) / M` the mass-weighted mean of the links'
/// centres of mass ([`KinematicState::center_of_mass`], from the URDF
/// `<inertial>` elements). A humanoid keeps its centre of mass over its
/// support polygon with the horizontal form (x and y of the base frame,
/// which must then have z up), leaving its height free. Pinocchio's
/// `centerOfMass` and `jacobianCenterOfMass`, pink's `ComTask`; the
/// centre-of-mass Jacobian as a task goes back to Sugihara, Nakamura and
/// Inoue, "Realtime humanoid motion generation through ZMP manipulation
/// based on inverted pendulum control", ICRA 2002.
///
/// Gain 1 \[1/s\], weight 1 by default ([`TaskGains`]). A model without mass
/// is refused by [`Task::prepare`] (`TaskError::Model(ModelErrorKind::Massless)`).
#[derive(Debug, Clone)]
pub struct CenterOfMassTask {
    target: Vector3<f64>,
    axes: [bool; 3],
    /// The chosen axes' indices, the first `dim` entries used.
    rows: [usize; 3],
    dim: usize,
    gains: TaskGains,
    /// The full 3 x nv Jacobian, column major, when fewer than 3 axes are
    /// chosen (sized by `prepare`).
    full: Vec<f64>,
}

gains_setters!(CenterOfMassTask);

impl CenterOfMassTask {
    /// Drives the centre of mass to `target` \[m\] (base frame), all three
    /// axes. Gain 1 \[1/s\], weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target.
    pub fn new(target: Vector3<f64>) -> Result<Self, TaskError> {
        check_finite3(&target, "center of mass target")?;
        Ok(Self {
            target,
            axes: [true; 3],
            rows: [0, 1, 2],
            dim: 3,
            gains: TaskGains::default(),
            full: Vec::new(),
        })
    }

    /// Drives the centre of mass's x and y (base frame) to those of
    /// `target` \[m\], leaving its height free: 2 rows. `target.z` is kept
    /// (see [`CenterOfMassTask::target`]) but enters no row. The same as
    /// `new(target)?.with_axes([true, true, false])`.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target.
    pub fn horizontal(target: Vector3<f64>) -> Result<Self, TaskError> {
        Self::new(target)?.with_axes([true, true, false])
    }

    /// Drives the centre of mass to where it is at `state` (all three axes;
    /// pink's `set_target_from_configuration`). Chain
    /// [`with_axes`](Self::with_axes) for a subset.
    ///
    /// # Errors
    /// [`TaskError::Model`] with [`ModelErrorKind::Massless`] for a model
    /// without mass.
    pub fn from_state(state: &KinematicState) -> Result<Self, TaskError> {
        Self::new(state.center_of_mass()?)
    }

    /// Keeps the rows of the axes set in `axes` (`[x, y, z]` of the base
    /// frame), in that order: `[true, true, false]` is the horizontal form.
    /// Builder style, before the task enters a hierarchy (its row count is
    /// fixed from then on).
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] when no axis is set.
    pub fn with_axes(mut self, axes: [bool; 3]) -> Result<Self, TaskError> {
        let mut dim = 0;
        for (axis, &on) in axes.iter().enumerate() {
            if on {
                self.rows[dim] = axis;
                dim += 1;
            }
        }
        if dim == 0 {
            return Err(TaskError::InvalidParameter {
                name: "center of mass axes",
                reason: "at least one of x, y, z must be set",
            });
        }
        self.axes = axes;
        self.dim = dim;
        Ok(self)
    }

    /// The axes the task's rows hold (`[x, y, z]` of the base frame).
    pub fn axes(&self) -> [bool; 3] {
        self.axes
    }

    /// The target \[m\], base frame (all three coordinates, also those of
    /// axes the task leaves free).
    pub fn target(&self) -> &Vector3<f64> {
        &self.target
    }

    /// Sets the target \[m\], base frame. Does not allocate.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target.
    pub fn set_target(&mut self, target: Vector3<f64>) -> Result<(), TaskError> {
        check_finite3(&target, "center of mass target")?;
        self.target = target;
        Ok(())
    }

    /// Sets the target to the centre of mass at `state`. Does not allocate.
    ///
    /// # Errors
    /// As [`CenterOfMassTask::from_state`].
    pub fn set_target_from(&mut self, state: &KinematicState) -> Result<(), TaskError> {
        self.set_target(state.center_of_mass()?)
    }
}

impl Task for CenterOfMassTask {
    fn dim(&self) -> usize {
        self.dim
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        if model.total_mass() <= 0.0 {
            return Err(TaskError::Model(ModelErrorKind::Massless));
        }
        self.full = if self.dim == 3 {
            Vec::new()
        } else {
            vec![0.0; 3 * model.nv()]
        };
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        let c = state.center_of_mass()?;
        let rows = &self.rows[..self.dim];
        for (e, &axis) in error.iter_mut().zip(rows) {
            *e = c[axis] - self.target[axis];
        }
        if self.dim == 3 {
            state.center_of_mass_jacobian_into(jacobian)?;
            return Ok(());
        }
        let n = state.dof();
        check_scratch(
            "center of mass task scratch (call Task::prepare with the model)",
            3 * n,
            self.full.len(),
        )?;
        let full = MatMut::from_column_major_slice_mut(&mut self.full, 3, n);
        state.center_of_mass_jacobian_into(full)?;
        for j in 0..n {
            for (r, &axis) in rows.iter().enumerate() {
                jacobian[(r, j)] = self.full[3 * j + axis];
            }
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "center of mass"
    }
}
