//! Constraints: rows `lower <= A qdot <= upper` that hold at the level they
//! are added to and at every level below it.
//!
//! A constraint writes `A` (`dim x dof`) and the bounds each tick from the
//! kinematic state and the control period `dt` \[s\] (position limits become
//! velocity bounds). Use `-inf`/`+inf` for one-sided rows and
//! `lower == upper` for equalities.
//!
//! # Hard and soft rows
//!
//! A [`ConstraintKind::Hard`] row is a plain inequality. A
//! [`ConstraintKind::Soft`] row gets a slack `w >= 0` at the level where the
//! constraint is introduced, `lower - w <= A qdot <= upper + w`, with the cost
//! `weight/2 * w^2` added to that level's objective: the seed paper's slack
//! joint limits (its eq. 8 and 17). The slack a level uses is then **kept**:
//! every lower level sees the row as hard with the relaxed bounds
//! `[lower - w*, upper + w*]`, so a lower-priority task can never buy more
//! violation than a higher level needed. Hard rows that turn out infeasible
//! are relaxed the same way (minimal violation first), and the level's status
//! says so.

mod insertion_depth;
mod joint_limits;

pub use insertion_depth::InsertionDepthConstraint;
pub use joint_limits::{JointAccelerationLimit, JointPositionLimit, JointVelocityLimit};

use faer::MatMut;

use crate::model::KinematicState;
use crate::tasks::TaskError;

/// How a constraint's rows are enforced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConstraintKind {
    /// Strict inequality rows.
    Hard,
    /// Rows with a slack penalised by `weight/2 * w^2` (units of the row
    /// squared).
    Soft {
        /// Slack weight (> 0).
        weight: f64,
    },
}

/// Where a constraint writes its rows.
#[derive(Debug)]
pub struct ConstraintRows<'a> {
    /// The row matrix `A`, `dim x dof` (zeroed before each call).
    pub a: MatMut<'a, f64>,
    /// Lower bounds (`dim`), `-inf` for none.
    pub lower: &'a mut [f64],
    /// Upper bounds (`dim`), `+inf` for none.
    pub upper: &'a mut [f64],
}

/// What a constraint may read each tick.
#[derive(Debug, Clone, Copy)]
pub struct ConstraintContext<'a> {
    /// The kinematic state of this tick.
    pub state: &'a KinematicState,
    /// Control period \[s\].
    pub dt: f64,
    /// The solver's previous output \[rad/s\] (zeros before the first solve).
    pub previous_qdot: &'a [f64],
}

/// A constraint of the hierarchy. Object safe: the solver stores
/// `Box<dyn Constraint>`. [`Constraint::evaluate`] must not allocate.
pub trait Constraint: std::fmt::Debug + Send + std::any::Any {
    /// Number of rows; fixed for the constraint's lifetime.
    fn dim(&self) -> usize;

    /// Writes the rows for this tick.
    ///
    /// # Errors
    /// [`TaskError`] where the constraint is undefined.
    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError>;

    /// Hard or soft (with slack).
    fn kind(&self) -> ConstraintKind;

    /// `true` when `A` is the identity (plain per-joint bounds on qdot), so a
    /// backend may treat the rows as a box.
    fn is_joint_bounds(&self) -> bool {
        false
    }

    /// A short name for diagnostics.
    fn name(&self) -> &str;
}
