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

mod collision;
mod distance;
mod image_dead_band;
mod insertion_depth;
mod joint_limits;
mod keep_in_view;

pub use collision::{CollisionConstraint, CollisionPair, MAX_COLLISION_ROWS};
pub use distance::DistanceConstraint;
pub use image_dead_band::{DeadBandZone, ImageDeadBandConstraint};
pub use insertion_depth::InsertionDepthConstraint;
pub(crate) use joint_limits::writes_identity_rows;
pub use joint_limits::{JointAccelerationLimit, JointPositionLimit, JointVelocityLimit};
pub use keep_in_view::KeepInViewConstraint;

use faer::MatMut;

use crate::model::{KinematicState, Model};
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

impl ConstraintKind {
    /// Soft rows with slack weight `weight` (units of the row squared).
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] unless finite and > 0.
    pub fn soft(weight: f64) -> Result<Self, TaskError> {
        if weight.is_finite() && weight > 0.0 {
            Ok(ConstraintKind::Soft { weight })
        } else {
            Err(TaskError::InvalidWeight { value: weight })
        }
    }
}

/// A velocity damper's gain \[1/s\], checked: finite and > 0.
pub(crate) fn damper_gain(gain: f64) -> Result<f64, TaskError> {
    if gain.is_finite() && gain > 0.0 {
        Ok(gain)
    } else {
        Err(TaskError::InvalidGain { value: gain })
    }
}

/// What a constraint of plain per-joint bounds bounds, which decides who
/// wins when hard joint bounds of one level conflict.
///
/// The hierarchy intersects the hard joint bounds of a level joint by joint
/// in this order of precedence: [`Velocity`](Self::Velocity), then
/// [`Acceleration`](Self::Acceleration), then [`Position`](Self::Position),
/// then [`Other`](Self::Other). A row whose interval misses the
/// intersection of those before it is clipped to the nearest end of it (an
/// equality there), so the physical limits always hold. The typical case: a
/// robot that starts past a position limit gets the velocity bound "move
/// back at the velocity limit" instead of an infeasible level; the level's
/// status says [`Recovering`](crate::solver::LevelStatus::Recovering) and
/// [`LevelInfo::clipped_rows`](crate::solver::LevelInfo::clipped_rows)
/// counts the clipped rows. Soft rows are never clipped: their slack
/// resolves the conflict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointBounds {
    /// Joint velocity limits (highest precedence).
    Velocity,
    /// Joint acceleration limits turned into velocity bounds.
    Acceleration,
    /// Joint position limits turned into velocity bounds.
    Position,
    /// Any other per-joint velocity bounds (lowest precedence).
    Other,
}

impl JointBounds {
    /// Rank in the order of precedence (0 wins).
    pub(crate) fn precedence(self) -> u8 {
        match self {
            JointBounds::Velocity => 0,
            JointBounds::Acceleration => 1,
            JointBounds::Position => 2,
            JointBounds::Other => 3,
        }
    }
}

/// Where a constraint writes its rows.
#[derive(Debug)]
pub struct ConstraintRows<'a> {
    /// The row matrix `A`, `dim x dof` (zeroed before each call; the
    /// crate's own joint limits, which write only its diagonal, may find
    /// there the identity they wrote the tick before).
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

    /// `Some` when the rows are plain per-joint bounds on `qdot` (`A` is
    /// the `dof x dof` identity), with what they bound: the solver then
    /// treats them as a box and resolves conflicts between hard joint bounds
    /// of one level by [`JointBounds`] precedence. `None` (the default) for
    /// general rows. The solver checks the identity every tick (except for
    /// the crate's own joint limits, whose rows are the identity by
    /// construction): rows that are not fail their level with
    /// [`LevelFailure::InvalidConstraintRows`](crate::solver::LevelFailure::InvalidConstraintRows).
    fn joint_bounds(&self) -> Option<JointBounds> {
        None
    }

    /// Called once by [`HqpBuilder::build`](crate::solver::HqpBuilder::build)
    /// with the model the hierarchy runs on, before [`Constraint::dim`] is
    /// read: checks lengths and frame ids against the model and sizes
    /// scratch. Default: nothing to check.
    ///
    /// # Errors
    /// [`TaskError::WrongLength`], [`TaskError::Model`].
    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        let _ = model;
        Ok(())
    }

    /// A short name for diagnostics.
    fn name(&self) -> &str;
}

/// Checks in [`Constraint::prepare`] that per-joint bounds have one entry
/// per entry of `v`.
pub(crate) fn check_joint_rows(
    model: &Model,
    rows: usize,
    name: &'static str,
) -> Result<(), TaskError> {
    if rows == model.nv() {
        Ok(())
    } else {
        Err(TaskError::WrongLength {
            name,
            expected: model.nv(),
            actual: rows,
        })
    }
}
