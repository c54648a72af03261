//! Misuse of the solver.

use super::info::ItemKind;

/// Misuse of the solver: a call that cannot be answered at all. A level that
/// cannot be solved (a task that fails, an infeasible level) is not an
/// error: it is a [`LevelStatus`](super::LevelStatus) and `qdot` keeps the
/// levels above it. No variant allocates.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolveError {
    /// A settings value out of range.
    #[error("invalid setting `{field}`: {reason}")]
    InvalidSettings {
        /// The field (`backend.` fields belong to the backend's settings).
        field: &'static str,
        /// What is required.
        reason: &'static str,
    },
    /// A task or constraint that does not fit the model the hierarchy was
    /// built for (a frame id of another model, a vector of another length),
    /// found by [`HqpBuilder::build`](super::HqpBuilder::build).
    #[error("level {level}: {item:?} {index} does not fit the model: {cause}")]
    InvalidItem {
        /// Level (0 = highest priority).
        level: usize,
        /// Task or constraint.
        item: ItemKind,
        /// Index of the task or constraint in its level.
        index: usize,
        /// What is wrong.
        cause: crate::tasks::TaskError,
    },
    /// A [`TaskHandle`](super::TaskHandle) or
    /// [`ConstraintHandle`](super::ConstraintHandle) of another hierarchy,
    /// or one whose type does not match.
    #[error("level {level}: {item:?} {index} is not in this hierarchy or has another type")]
    UnknownHandle {
        /// The handle's level.
        level: usize,
        /// Task or constraint.
        item: ItemKind,
        /// The handle's index.
        index: usize,
    },
    /// A kinematic state of a model other than the hierarchy's (its frame
    /// ids would name other frames).
    #[error("the kinematic state belongs to another model than the hierarchy's")]
    ForeignState,
    /// The hierarchy has no level.
    #[error("the hierarchy has no level")]
    EmptyHierarchy,
    /// A level with neither a task nor a constraint (levels are indexed
    /// from 0, the highest priority: a hierarchy whose first item went to
    /// level 1 has an empty level 0).
    #[error("level {level} has no task and no constraint (levels are indexed from 0)")]
    EmptyLevel {
        /// The empty level's index.
        level: usize,
    },
    /// A task or constraint was added at a level index past
    /// [`HqpBuilder::MAX_LEVELS`](super::HqpBuilder::MAX_LEVELS) (0-based):
    /// reported by [`HqpBuilder::build`](super::HqpBuilder::build); the item
    /// was not stored.
    #[error("{item:?} added at level {level}: levels are 0 to {max}")]
    LevelOutOfRange {
        /// The level index given.
        level: usize,
        /// What was added there.
        item: ItemKind,
        /// The largest level index allowed.
        max: usize,
    },
    /// The kinematic state's joint count differs from the hierarchy's.
    #[error("the kinematic state has {actual} joints, the hierarchy {expected}")]
    DofMismatch {
        /// dof of the hierarchy.
        expected: usize,
        /// dof given.
        actual: usize,
    },
    /// The output buffer has the wrong length.
    #[error("qdot buffer has length {actual}, expected {expected}")]
    WrongLength {
        /// dof of the hierarchy.
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// An input vector has a non-finite entry.
    #[error("{what} has a non-finite entry at {index}")]
    NonFiniteInput {
        /// Which input.
        what: &'static str,
        /// The entry.
        index: usize,
    },
    /// `dt` is not finite and > 0.
    #[error("dt must be finite and > 0 [s], got {dt}")]
    InvalidDt {
        /// The value given \[s\].
        dt: f64,
    },
    /// A task or constraint changed its row count after the solver was built.
    #[error(
        "level {level}: {item:?} {index} has {actual} rows, {expected} when the solver was built"
    )]
    ShapeChanged {
        /// Level (0 = highest priority).
        level: usize,
        /// Task or constraint.
        item: ItemKind,
        /// Index of the task or constraint in its level.
        index: usize,
        /// Rows at build.
        expected: usize,
        /// Rows now.
        actual: usize,
    },
}
