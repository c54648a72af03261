//! What a solve reports per level: its status, the cause of a failure, and
//! diagnostics.

use std::time::Duration;

use crate::tasks::TaskError;

/// How a level ended in the last [`Hqp::solve`](super::Hqp::solve).
///
/// Every status but [`Failed`](Self::Failed), [`Skipped`](Self::Skipped)
/// and [`NotSolved`](Self::NotSolved) means the level's step is in the
/// returned `qdot` and every hard row introduced at or above this level
/// holds at it (to
/// [`hard_row_tolerance`](super::HqpSettings::hard_row_tolerance); rows
/// relaxed by
/// [`InfeasibleRelaxed`](Self::InfeasibleRelaxed) levels at their relaxed
/// bounds).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum LevelStatus {
    /// Solved.
    Optimal,
    /// Solved to reduced accuracy (the backend said so).
    ReducedAccuracy,
    /// Solved, but hard joint bounds introduced at this level conflicted
    /// with joint bounds of higher precedence and were clipped into them
    /// (see [`JointBounds`](crate::constraints::JointBounds)): typically the
    /// robot is outside its position limits and moves back at its velocity
    /// limits. [`LevelInfo::clipped_rows`] counts the clipped rows.
    Recovering,
    /// The hard rows introduced at this level had no common point with what
    /// the levels above fixed; they were relaxed (and the relaxation is kept
    /// below). Plain joint bounds are never relaxed while the other rows
    /// can give way (see the [module docs](super)).
    InfeasibleRelaxed,
    /// The backend hit its iteration cap; its best iterate was used (it
    /// passed the hard-row check).
    IterationLimit,
    /// The level contributes nothing: `qdot` is the one of the levels above
    /// it (with [`AfterFailure::SolveLower`](super::AfterFailure::SolveLower),
    /// a level whose task or constraint failed still moves as far as its
    /// constraints that could be evaluated need). The cause names the task,
    /// constraint or row.
    Failed(LevelFailure),
    /// Not solved because a level above failed and
    /// [`HqpSettings::after_failure`](super::HqpSettings::after_failure) is
    /// [`AfterFailure::SkipLower`](super::AfterFailure::SkipLower).
    Skipped,
    /// Not solved yet.
    NotSolved,
}

impl LevelStatus {
    /// `true` when the level's solution is in `qdot` (every status but
    /// `Failed`, `Skipped` and `NotSolved`).
    pub fn is_solved(&self) -> bool {
        !matches!(
            self,
            LevelStatus::Failed(_) | LevelStatus::Skipped | LevelStatus::NotSolved
        )
    }

    /// The cause, for a failed level.
    pub fn failure(&self) -> Option<&LevelFailure> {
        match self {
            LevelStatus::Failed(f) => Some(f),
            _ => None,
        }
    }
}

/// Whether a failure or a shape error is about a task or a constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemKind {
    /// A task ([`crate::tasks::Task`]).
    Task,
    /// A constraint ([`crate::constraints::Constraint`]).
    Constraint,
}

/// Why a level failed. Indices count tasks or constraints within their
/// level, in the order they were added; [`Hqp::culprit`](super::Hqp::culprit)
/// gives the item's name. No variant allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum LevelFailure {
    /// A task's [`evaluate`](crate::tasks::Task::evaluate) returned an error
    /// (e.g. [`TaskError::BehindCamera`]).
    Task {
        /// Index of the task in its level.
        index: usize,
        /// The task's error.
        cause: TaskError,
    },
    /// A task wrote a non-finite error or Jacobian entry, has a negative or
    /// non-finite gain or weight, or its desired rate `-gain * e` or the
    /// Frobenius norm of its level's Jacobians overflows.
    InvalidTaskOutput {
        /// Index of the task in its level.
        index: usize,
    },
    /// A constraint's [`evaluate`](crate::constraints::Constraint::evaluate)
    /// returned an error.
    Constraint {
        /// Index of the constraint in its level.
        index: usize,
        /// The constraint's error.
        cause: TaskError,
    },
    /// A constraint wrote a non-finite coefficient (or a row whose norm
    /// overflows), a NaN bound or `lower > upper`.
    InvalidConstraintRows {
        /// Index of the constraint in its level.
        index: usize,
    },
    /// The QP backend failed numerically, or the level stayed infeasible
    /// after every relaxation.
    Backend,
    /// The level's solution misses a hard row by more than
    /// [`HqpSettings::hard_row_tolerance`](super::HqpSettings::hard_row_tolerance)
    /// (the backend's tolerance was too coarse for this problem, e.g. a
    /// target 1e15 m away), or is not finite.
    HardRowViolated {
        /// Level of the constraint that owns the row.
        level: usize,
        /// Index of the constraint in that level.
        index: usize,
        /// Row within the constraint.
        row: usize,
        /// By how much the row misses its bound (row units; infinite or NaN
        /// for a non-finite solution).
        violation: f64,
    },
    /// The level's solution has a non-finite entry (and no hard row to
    /// show it).
    NonFiniteSolution,
}

impl LevelFailure {
    /// The task or constraint of the failing level that caused it, if one
    /// did: its kind and index in the level.
    pub fn item(&self) -> Option<(ItemKind, usize)> {
        match *self {
            LevelFailure::Task { index, .. } | LevelFailure::InvalidTaskOutput { index } => {
                Some((ItemKind::Task, index))
            }
            LevelFailure::Constraint { index, .. }
            | LevelFailure::InvalidConstraintRows { index } => Some((ItemKind::Constraint, index)),
            LevelFailure::Backend
            | LevelFailure::HardRowViolated { .. }
            | LevelFailure::NonFiniteSolution => None,
        }
    }
}

impl std::fmt::Display for LevelFailure {
    /// One line for logs and the Python bindings' `LevelStatus.reason`
    /// (indices count within the level; [`Hqp::culprit`](super::Hqp::culprit)
    /// gives the item's name).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LevelFailure::Task { index, cause } => write!(f, "task {index} failed: {cause}"),
            LevelFailure::InvalidTaskOutput { index } => write!(
                f,
                "task {index} wrote a non-finite error or Jacobian, or has an invalid gain or weight"
            ),
            LevelFailure::Constraint { index, cause } => {
                write!(f, "constraint {index} failed: {cause}")
            }
            LevelFailure::InvalidConstraintRows { index } => write!(
                f,
                "constraint {index} wrote a non-finite coefficient or a bound with lower > upper"
            ),
            LevelFailure::Backend => write!(f, "the QP backend failed"),
            LevelFailure::HardRowViolated {
                level,
                index,
                row,
                violation,
            } => write!(
                f,
                "hard row {row} of constraint {index} of level {level} missed by {violation:e}"
            ),
            LevelFailure::NonFiniteSolution => write!(f, "the solution is not finite"),
        }
    }
}

/// Diagnostics of one level after [`Hqp::solve`](super::Hqp::solve).
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct LevelInfo {
    /// Outcome.
    pub status: LevelStatus,
    /// `||A_k qdot - b_k||` with the final `qdot` (task units per second);
    /// NaN when the level's tasks could not be evaluated.
    pub residual: f64,
    /// Largest slack this level used \[row units\].
    pub slack: f64,
    /// Inner QP iterations (every solve of the level).
    pub iterations: u32,
    /// The level's QP went to the backend. `false` when the active-set
    /// shortcut
    /// ([`active_set_shortcut`](super::HqpSettings::active_set_shortcut))
    /// found its optimum or the
    /// level had no freedom left to use.
    pub used_backend: bool,
    /// The level's QP was solved in joint space, its joint bounds as
    /// bounds ([`joint_space_vertex`](super::HqpSettings::joint_space_vertex)),
    /// not by the backend's z-space QP (`used_backend` is also `true`).
    pub joint_space: bool,
    /// With `joint_space`: the joint-space solver started from the vertex
    /// the level above ended at in the same solve (a primal descent from
    /// its answer with its joints at their bounds held), not from the
    /// level's own previous working set.
    pub joint_space_descent: bool,
    /// Wall time of the level (task evaluation excluded).
    pub time: Duration,
    /// Rank this level removed from the nullspace.
    pub rank: usize,
    /// Directions of `v` the levels above left free for this level (the
    /// dimension of their nullspace; `nv` for the first level).
    pub free_directions: usize,
    /// Rows this level held at their bounds for the levels below
    /// ([`HqpSettings::freeze_blocking_rows`](super::HqpSettings::freeze_blocking_rows)):
    /// they block its tasks, and no motion left below could move them.
    pub frozen_rows: usize,
    /// `true` when this level's tasks ask for motion but the levels above left no
    /// motion that changes them (`A_k N = 0` to the rank tolerance, e.g. a
    /// posture below a full pose task on a 6-DOF arm): the level's tasks
    /// could not act, however far from their targets. Correct under strict
    /// priority, and the reason such a task seems to do nothing.
    pub no_freedom: bool,
    /// Hard joint-bound rows introduced at this level that were clipped into
    /// bounds of higher precedence this tick (see
    /// [`LevelStatus::Recovering`]).
    pub clipped_rows: usize,
    pub(super) active: Vec<bool>,
}

impl LevelInfo {
    pub(super) fn new(total_rows: usize) -> Self {
        Self {
            status: LevelStatus::NotSolved,
            residual: 0.0,
            slack: 0.0,
            iterations: 0,
            used_backend: false,
            joint_space: false,
            joint_space_descent: false,
            time: Duration::ZERO,
            rank: 0,
            free_directions: 0,
            frozen_rows: 0,
            no_freedom: false,
            clipped_rows: 0,
            active: vec![false; total_rows],
        }
    }

    /// Clears the numbers a solve reports (not `status`, and not the
    /// active rows, which a solved level writes in full; see
    /// [`Self::clear_active`]).
    pub(super) fn clear(&mut self) {
        self.slack = 0.0;
        self.iterations = 0;
        self.used_backend = false;
        self.joint_space = false;
        self.joint_space_descent = false;
        self.time = Duration::ZERO;
        self.rank = 0;
        self.free_directions = 0;
        self.frozen_rows = 0;
        self.no_freedom = false;
    }

    /// No row active (a level that did not move).
    pub(super) fn clear_active(&mut self) {
        self.active.fill(false);
    }

    /// One flag per constraint row of the hierarchy (in order of level, then
    /// constraint, then row): `true` when the row is at one of its bounds in
    /// this level's solution. Rows not yet introduced are `false`.
    pub fn active_rows(&self) -> &[bool] {
        &self.active
    }

    /// Number of active rows.
    pub fn active_count(&self) -> usize {
        self.active.iter().filter(|a| **a).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_names_its_item() {
        let cause = TaskError::BehindCamera { depth: -1.0 };
        let failed = LevelStatus::Failed(LevelFailure::Task { index: 2, cause });
        assert!(!failed.is_solved());
        assert_eq!(
            failed.failure().and_then(LevelFailure::item),
            Some((ItemKind::Task, 2))
        );
        let rows = LevelFailure::InvalidConstraintRows { index: 1 };
        assert_eq!(rows.item(), Some((ItemKind::Constraint, 1)));
        assert_eq!(LevelFailure::Backend.item(), None);
        for solved in [
            LevelStatus::Optimal,
            LevelStatus::ReducedAccuracy,
            LevelStatus::Recovering,
            LevelStatus::InfeasibleRelaxed,
            LevelStatus::IterationLimit,
        ] {
            assert!(
                solved.is_solved() && solved.failure().is_none(),
                "{solved:?}"
            );
        }
        for unsolved in [LevelStatus::Skipped, LevelStatus::NotSolved] {
            assert!(!unsolved.is_solved(), "{unsolved:?}");
        }
    }
}
