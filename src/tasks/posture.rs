use faer::MatMut;

use super::{Task, TaskError, TaskGains, gains_setters};
use crate::model::{JointKind, KinematicState, Model};

/// Wraps an angle difference to (-pi, pi].
fn wrap(angle: f64) -> f64 {
    use std::f64::consts::PI;
    let r = angle.rem_euclid(2.0 * PI);
    if r > PI { r - 2.0 * PI } else { r }
}

/// Joint-space posture: pull every joint towards a reference configuration.
///
/// * e(q) = q - q_ref   (one row per entry of `v`) \[rad\] or \[m\]; a
///   continuous joint's difference is wrapped to (-pi, pi]
/// * J(q) = I           (nv x nv)
///
/// The rows of a free-flyer or planar base are zero: a posture moves the
/// joints, not the base (pink's choice too); give the base its own task.
///
/// Used at the lowest level to resolve the redundancy left by the tasks above
/// it (e.g. the roll about an endoscope shaft).
#[derive(Debug, Clone)]
pub struct PostureTask {
    target: Vec<f64>,
    rows: usize,
    gains: TaskGains,
}

gains_setters!(PostureTask);

impl PostureTask {
    /// A posture task towards `target` (`nq` entries of the model it will
    /// run on), gain 1 \[1/s\], weight 1. It has one row per entry of `v`
    /// once prepared for the model ([`Task::prepare`], done by
    /// [`HqpBuilder::build`](crate::solver::HqpBuilder::build)), which
    /// also checks the length.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target.
    pub fn new(target: &[f64]) -> Result<Self, TaskError> {
        check(target)?;
        Ok(Self {
            target: target.to_vec(),
            rows: target.len(),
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

    /// Sets the reference to the configuration of `state`: hold it.
    ///
    /// # Errors
    /// [`TaskError::WrongLength`] for a state of a model of another size.
    pub fn set_target_from(&mut self, state: &KinematicState) -> Result<(), TaskError> {
        self.set_target(state.q())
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
        self.rows
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        if self.target.len() != model.nq() {
            return Err(TaskError::WrongLength {
                name: "posture target",
                expected: model.nq(),
                actual: self.target.len(),
            });
        }
        self.rows = model.nv();
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        let q = state.q();
        if q.len() != self.target.len() || state.dof() != self.rows {
            return Err(TaskError::WrongLength {
                name: "posture target",
                expected: q.len(),
                actual: self.target.len(),
            });
        }
        // (The Jacobian comes zeroed, see `Task::evaluate`: its unit
        // entries are all there is to write.)
        error.fill(0.0);
        for joint in state.model().joints() {
            if joint.mimic.is_some() || joint.kind.dimensions() != (1, 1) {
                continue;
            }
            let (i, k) = (joint.v_range().start, joint.q_range().start);
            let e = q[k] - self.target[k];
            error[i] = if joint.kind == JointKind::Continuous {
                wrap(e)
            } else {
                e
            };
            jacobian[(i, i)] = 1.0;
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "posture"
    }
}
