// Index loops over joints and matrix entries read best as they are.
#![allow(clippy::needless_range_loop)]

use super::{Constraint, ConstraintContext, ConstraintKind, ConstraintRows, JointBounds};
use crate::model::{Model, ModelError};
use crate::tasks::TaskError;

/// Joint position limits as velocity bounds (seed paper eq. 8):
///
/// `(q_min - q) / dt <= qdot <= (q_max - q) / dt`   \[rad/s\] or \[m/s\]
///
/// so that one explicit Euler step `q + qdot dt` stays inside the limits.
///
/// **Hard by default**: no joint crosses its limit while some `qdot` within
/// the other hard rows keeps it there (pink's and mink's behaviour). When the
/// robot is already outside its limits, the rows conflict with the velocity
/// limits and are clipped into them (see
/// [`JointBounds`]): the joint moves back at the velocity limit, and the
/// level reports [`Recovering`](crate::solver::LevelStatus::Recovering).
/// [`JointPositionLimit::soft`] gives the seed paper's slack limits
/// (`1/2 ||w||^2`, eq. 8 and 17), which a task may push past the limit at a
/// quadratic cost. Continuous joints give infinite bounds, and so do the
/// entries of a free-flyer or planar base (one row per entry of `v`).
#[derive(Debug, Clone)]
pub struct JointPositionLimit {
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// The entry of `q` that each entry of `v` moves one to one.
    q_index: Vec<Option<usize>>,
    nq: usize,
    kind: ConstraintKind,
}

impl JointPositionLimit {
    /// The model's position limits, hard.
    pub fn from_model(model: &Model) -> Self {
        Self {
            lower: model.lower_limits(),
            upper: model.upper_limits(),
            q_index: model.q_index_of_v(),
            nq: model.nq(),
            kind: ConstraintKind::Hard,
        }
    }

    /// Makes the rows soft with slack weight `weight` (the seed paper's
    /// limits use 1): each row gets a slack `w >= 0` costing
    /// `weight/2 * w^2` \[(rad/s)^2\] at the level that introduces it.
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] unless finite and > 0.
    pub fn soft(mut self, weight: f64) -> Result<Self, TaskError> {
        self.kind = ConstraintKind::soft(weight)?;
        Ok(self)
    }

    /// Makes the rows hard (no slack), the default.
    pub fn hard(mut self) -> Self {
        self.kind = ConstraintKind::Hard;
        self
    }
}

impl Constraint for JointPositionLimit {
    fn dim(&self) -> usize {
        self.lower.len()
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        super::check_joint_rows(model, self.dim(), "joint position limits")?;
        if self.nq != model.nq() {
            return Err(TaskError::WrongLength {
                name: "joint position limits (configuration)",
                expected: model.nq(),
                actual: self.nq,
            });
        }
        Ok(())
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        let q = context.state.q();
        check_len(context.state.dof(), self.lower.len())?;
        check_len(q.len(), self.nq)?;
        write_box(&mut rows, |i| match self.q_index[i] {
            Some(k) => (
                (self.lower[i] - q[k]) / context.dt,
                (self.upper[i] - q[k]) / context.dt,
            ),
            None => (f64::NEG_INFINITY, f64::INFINITY),
        });
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        self.kind
    }

    fn joint_bounds(&self) -> Option<JointBounds> {
        Some(JointBounds::Position)
    }

    fn name(&self) -> &str {
        "joint position limit"
    }
}

/// Joint velocity limits, a hard box: `-v_max <= v <= v_max` \[rad/s\] or
/// \[m/s\], one row per entry of `v`. The entries of a free-flyer or planar
/// base are unbounded (+inf): a base velocity limit is a constraint of its own.
#[derive(Debug, Clone)]
pub struct JointVelocityLimit {
    max: Vec<f64>,
}

impl JointVelocityLimit {
    /// The model's velocity limits.
    ///
    /// # Errors
    /// [`ModelError::MissingVelocityLimits`] naming the joints whose URDF
    /// gives no (or a zero) velocity limit; give them with
    /// [`JointVelocityLimit::new`].
    pub fn from_model(model: &Model) -> Result<Self, ModelError> {
        let missing: Vec<&str> = model
            .joints()
            .iter()
            .filter(|j| j.mimic.is_none() && j.kind.dimensions() == (1, 1) && j.velocity.is_none())
            .map(|j| j.name.as_str())
            .collect();
        if !missing.is_empty() {
            return Err(ModelError::MissingVelocityLimits {
                joints: missing.join(", "),
            });
        }
        Ok(Self {
            max: model.velocity_limits(),
        })
    }

    /// Velocity limits given explicitly, one per entry of `v` \[rad/s\] or
    /// \[m/s\]; `+inf` leaves an entry unbounded.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for an empty slice or an entry that is
    /// NaN or not > 0.
    pub fn new(max: &[f64]) -> Result<Self, TaskError> {
        if max.is_empty() || !max.iter().all(|v| *v > 0.0) {
            return Err(TaskError::InvalidParameter {
                name: "velocity limit",
                reason: "needs one entry per velocity, each > 0 (+inf for none)",
            });
        }
        Ok(Self { max: max.to_vec() })
    }

    /// These limits scaled by `fraction` in (0, 1].
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] outside (0, 1].
    pub fn scaled(mut self, fraction: f64) -> Result<Self, TaskError> {
        if !(fraction > 0.0 && fraction <= 1.0) {
            return Err(TaskError::InvalidParameter {
                name: "velocity limit fraction",
                reason: "must be in (0, 1]",
            });
        }
        self.max.iter_mut().for_each(|v| *v *= fraction);
        Ok(self)
    }

    /// The velocity limits \[rad/s\] or \[m/s\].
    pub fn max(&self) -> &[f64] {
        &self.max
    }
}

impl Constraint for JointVelocityLimit {
    fn dim(&self) -> usize {
        self.max.len()
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        super::check_joint_rows(model, self.dim(), "joint velocity limits")?;
        Ok(())
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        check_len(context.state.dof(), self.max.len())?;
        write_box(&mut rows, |i| (-self.max[i], self.max[i]));
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Hard
    }

    fn joint_bounds(&self) -> Option<JointBounds> {
        Some(JointBounds::Velocity)
    }

    fn name(&self) -> &str {
        "joint velocity limit"
    }
}

/// Joint acceleration limits around the previous command, a hard box:
/// `qdot_prev - a_max dt <= qdot <= qdot_prev + a_max dt` \[rad/s\], with
/// `qdot_prev` the solver's previous output. Smooths the motion.
#[derive(Debug, Clone)]
pub struct JointAccelerationLimit {
    max: Vec<f64>,
}

impl JointAccelerationLimit {
    /// Acceleration limits \[rad/s^2\] or \[m/s^2\], one per joint.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for an empty slice or unless every
    /// entry is finite and > 0.
    pub fn new(max: &[f64]) -> Result<Self, TaskError> {
        if max.is_empty() {
            return Err(TaskError::InvalidParameter {
                name: "acceleration limit",
                reason: "needs one entry per joint, got none",
            });
        }
        if !max.iter().all(|a| a.is_finite() && *a > 0.0) {
            return Err(TaskError::InvalidParameter {
                name: "acceleration limit",
                reason: "must be finite and > 0",
            });
        }
        Ok(Self { max: max.to_vec() })
    }
}

impl Constraint for JointAccelerationLimit {
    fn dim(&self) -> usize {
        self.max.len()
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        super::check_joint_rows(model, self.dim(), "joint acceleration limits")?;
        Ok(())
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        check_len(context.previous_qdot.len(), self.max.len())?;
        write_box(&mut rows, |i| {
            let step = self.max[i] * context.dt;
            (
                context.previous_qdot[i] - step,
                context.previous_qdot[i] + step,
            )
        });
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Hard
    }

    fn joint_bounds(&self) -> Option<JointBounds> {
        Some(JointBounds::Acceleration)
    }

    fn name(&self) -> &str {
        "joint acceleration limit"
    }
}

/// Whether `c` is one of this module's joint limits, whose rows are the
/// identity by construction ([`write_box`] writes the diagonal and nothing
/// else): the solver then need not read a block it knows, and leaves it
/// holding that identity between ticks.
pub(crate) fn writes_identity_rows(c: &dyn Constraint) -> bool {
    let any: &dyn std::any::Any = c;
    any.is::<JointPositionLimit>()
        || any.is::<JointVelocityLimit>()
        || any.is::<JointAccelerationLimit>()
}

/// Writes per-joint bounds `lower_i <= qdot_i <= upper_i` (A = I): the rows
/// `e_i^T` with bounds `bounds(i)`, one per joint, written as the diagonal of
/// `rows.a` (which the solver hands over zeroed, or holding this same
/// identity) and nothing else.
fn write_box(rows: &mut ConstraintRows<'_>, bounds: impl Fn(usize) -> (f64, f64)) {
    for i in 0..rows.lower.len() {
        let (lo, hi) = bounds(i);
        rows.a[(i, i)] = 1.0;
        rows.lower[i] = lo;
        rows.upper[i] = hi;
    }
}

fn check_len(dof: usize, len: usize) -> Result<(), TaskError> {
    if dof == len {
        Ok(())
    } else {
        Err(TaskError::WrongLength {
            name: "joint limit vector",
            expected: dof,
            actual: len,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use faer::{Mat, MatMut};

    use super::*;
    use crate::model::KinematicState;
    use crate::solver::test_support::ConstantRows;

    /// What the solver's trust in [`writes_identity_rows`] rests on: each
    /// built-in joint limit writes exactly the identity, into a zeroed block
    /// or one holding last tick's identity, whatever the state (limits
    /// crossed, huge or not-a-number positions and velocities), and no
    /// other constraint is trusted.
    #[test]
    fn the_built_in_joint_limits_write_the_identity_and_nothing_else() {
        let model =
            Arc::new(Model::from_urdf_str(include_str!("../../data/vs050.urdf")).expect("model"));
        let n = model.dof();
        let mut state = KinematicState::new(model.clone());
        let mut limits: Vec<Box<dyn Constraint>> = vec![
            Box::new(JointPositionLimit::from_model(&model)),
            Box::new(
                JointPositionLimit::from_model(&model)
                    .soft(1.0)
                    .expect("soft"),
            ),
            Box::new(JointVelocityLimit::from_model(&model).expect("velocity")),
            Box::new(JointAccelerationLimit::new(&vec![3.0; n]).expect("acceleration")),
        ];
        for c in &mut limits {
            c.prepare(&model).expect("prepare");
            assert!(writes_identity_rows(c.as_ref()), "{}", c.name());
        }
        let configurations = [0.0, 0.3, -4.0, 1e300, f64::NAN, f64::INFINITY];
        for (t, &x) in configurations.iter().enumerate() {
            let q: Vec<f64> = (0..model.nq())
                .map(|i| x * (1.0 + i as f64 / 7.0))
                .collect();
            // (A non-finite q is refused by the state; the last good one stays.)
            let _ = state.update(&q);
            let previous = vec![x; n];
            let context = ConstraintContext {
                state: &state,
                dt: 0.002,
                previous_qdot: &previous,
            };
            for c in &mut limits {
                for start in [Mat::<f64>::zeros(n, n), Mat::<f64>::identity(n, n)] {
                    let mut a = start;
                    let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
                    let rows = ConstraintRows {
                        a: MatMut::from(a.as_mut()),
                        lower: &mut lower,
                        upper: &mut upper,
                    };
                    c.evaluate(&context, rows).expect("evaluate");
                    for i in 0..n {
                        for j in 0..n {
                            let want = if i == j { 1.0 } else { 0.0 };
                            assert_eq!(a[(i, j)].to_bits(), f64::to_bits(want), "{} {t}", c.name());
                        }
                    }
                }
            }
        }
        // Another constraint that says its rows are joint bounds (and
        // writes the identity) is still read back.
        let mine = ConstantRows::joint_box(
            vec![-1.0; n],
            vec![1.0; n],
            ConstraintKind::Hard,
            JointBounds::Velocity,
        );
        assert!(!writes_identity_rows(&mine));
    }
}
