use faer::MatMut;

use super::{Task, TaskError, TaskGains, gains_setters};
use crate::model::KinematicState;

/// Joint-space posture: pull every joint towards a reference configuration.
///
/// * e(q) = q - q_ref   (dof rows) \[rad\] or \[m\]
/// * J(q) = I           (dof x dof)
///
/// Used at the lowest level to resolve the redundancy left by the tasks above
/// it (e.g. the roll about an endoscope shaft).
#[derive(Debug, Clone)]
pub struct PostureTask {
    target: Vec<f64>,
    gains: TaskGains,
}

gains_setters!(PostureTask);

impl PostureTask {
    /// A posture task towards `target` (one entry per joint), gain 1 \[1/s\],
    /// weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target.
    pub fn new(target: &[f64]) -> Result<Self, TaskError> {
        check(target)?;
        Ok(Self {
            target: target.to_vec(),
            gains: TaskGains::default(),
        })
    }

    /// The reference configuration.
    pub fn target(&self) -> &[f64] {
        &self.target
    }

    /// Sets the reference configuration (same length as before).
    ///
    /// # Errors
    /// [`TaskError::WrongLength`], [`TaskError::InvalidParameter`].
    pub fn set_target(&mut self, target: &[f64]) -> Result<(), TaskError> {
        if target.len() != self.target.len() {
            return Err(TaskError::WrongLength {
                name: "posture target",
                expected: self.target.len(),
                actual: target.len(),
            });
        }
        check(target)?;
        self.target.copy_from_slice(target);
        Ok(())
    }
}

fn check(target: &[f64]) -> Result<(), TaskError> {
    if target.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(TaskError::InvalidParameter {
            name: "posture target",
            reason: "must be finite",
        })
    }
}

impl Task for PostureTask {
    fn dim(&self) -> usize {
        self.target.len()
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        let q = state.q();
        if q.len() != self.target.len() {
            return Err(TaskError::WrongLength {
                name: "posture target",
                expected: q.len(),
                actual: self.target.len(),
            });
        }
        for (i, e) in error.iter_mut().enumerate() {
            *e = q[i] - self.target[i];
        }
        jacobian.fill(0.0);
        for i in 0..q.len() {
            jacobian[(i, i)] = 1.0;
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "posture"
    }
}
