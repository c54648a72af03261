//! The hierarchical QP solver: levels of tasks stacked by nullspace
//! projection, with constraints at every level.
//!
//! # The cascade
//!
//! Level k (k = 1 is the highest priority) stacks its tasks into
//! `A_k = [sqrt(w_i) J_i]`, `b_k = [-sqrt(w_i) gain_i e_i]` and solves, over
//! `z` and the slacks `w` of its soft rows,
//!
//! ```text
//! min  1/2 ||A_k (qdot_{k-1} + Z_{k-1} z) - b_k||^2 + mu_k/2 ||z||^2 + sum_i rho_i/2 w_i^2
//! s.t. every constraint row introduced at levels <= k, on qdot_{k-1} + Z_{k-1} z
//! ```
//!
//! then `qdot_k = qdot_{k-1} + Z_{k-1} z*`, where the columns of `Z_{k-1}`
//! (`dof x free`) are an orthonormal basis of the nullspace of
//! `A_1 .. A_{k-1}` (`Z_0 = I`; `N = Z Z^T` is the projector of the seed
//! paper's eq. 16, and with the damping the two formulations have the same
//! solution). Because every lower level moves inside that nullspace,
//! `A_j qdot` of a higher level j is kept exactly: strict priority. A
//! level's QP has only as many variables as there is freedom left.
//!
//! `Z_k` comes from a Householder QR with column pivoting of
//! `(A_k Z_{k-1})^T`: the pivots reveal the rank (a pivot at or below
//! `max(rank_tolerance * |r_11|, rank_floor)` ends it), and the remaining
//! columns of `Q` span the new nullspace. (Pivoted QR estimates the
//! singular values within a small factor and, for the few rows of a level,
//! costs a fraction of faer's SVD, which the first version used.)
//!
//! * **Damping.** `mu_k = damping * ||A_k Z_{k-1}||_F^2` (relative, so the
//!   same setting works for tasks in metres and in pixels). It makes the
//!   minimiser unique when `A_k Z_{k-1}` is rank deficient (always the case
//!   for an RCM task) and hence independent of the QP backend.
//! * **Scaling.** Each level's objective is divided by
//!   `||A_k Z_{k-1}||_F^2` before it reaches the QP backend (the minimiser is
//!   unchanged), so a task error of 1e-3 m is not lost under an interior-point
//!   solver's tolerances.
//! * **Slack.** See [`crate::constraints`]: soft rows get a slack at the level
//!   that introduces them; the slack used there is kept as a relaxed hard
//!   bound at every lower level, so no lower level can increase a violation.
//! * **Working-set shortcut.** Most ticks of a control loop have the same
//!   rows at a bound as the tick before (often none). Each level therefore
//!   first factorises its Hessian `M^T M + mu I` (`M = A_k Z_{k-1}`) in its
//!   small form, `M M^T + mu I` when the level has fewer rows than freedom,
//!   and checks two working sets by the KKT conditions: the previous tick's
//!   (the backend's final working set if the level went to the QP, see
//!   [`QpBackend::working_set`], else the rows that ended at a bound) and
//!   the empty one (the unconstrained minimiser). A set whose
//!   equality-constrained minimiser has multipliers of the right sign and
//!   satisfies every other row (strictly; inherited rows no worse than they
//!   are; the set's own rows to 1e-12 after one step of iterative
//!   refinement) is the level QP's optimum, since the QP is strictly
//!   convex; then no QP is formed.
//!   Otherwise the level goes to the QP backend. Soft rows of the level
//!   itself never enter a guessed set (with a slack they might prefer to be
//!   violated), so such levels go to the backend whenever a soft row is at
//!   its bound. [`HqpSettings::active_set_shortcut`] turns this off.
//! * **Infeasibility.** If the hard rows introduced at a level have no common
//!   point with what the levels above fixed, the level is solved again with
//!   every row it introduces relaxed by a slack of weight
//!   `relaxation_weight` (in the level's normalised units); the status says
//!   [`LevelStatus::InfeasibleRelaxed`] and the violation is kept, as above.

mod clarabel_backend;
pub mod dense_qp;
mod hqp;
mod kernels;
#[cfg(feature = "osqp")]
mod osqp_backend;
mod qp;

pub use clarabel_backend::{ClarabelBackend, ClarabelSettings};
pub use dense_qp::DenseQpSettings;
pub use hqp::{ConstraintHandle, Hqp, HqpBuilder, LevelInfo, LevelStatus, TaskHandle};
#[cfg(feature = "osqp")]
pub use osqp_backend::{OsqpBackend, OsqpSettings};
pub use qp::{DenseActiveSetBackend, DenseQp, QpBackend, QpOutcome, QpStatus};

use crate::tasks::TaskError;

/// Which inner QP solver the hierarchy uses.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum BackendKind {
    /// The dense Goldfarb-Idnani active-set solver (see
    /// [`DenseActiveSetBackend`]): exact active sets, no allocation per
    /// solve, warm-started from the previous tick. The default, with
    /// `warm_start: true`.
    DenseActiveSet(DenseQpSettings),
    /// Clarabel's interior-point method (see [`ClarabelBackend`]): general
    /// and robust; the oracle the dense backend is tested against. Allocates
    /// once per solve.
    Clarabel(ClarabelSettings),
    /// OSQP (ADMM), the seed paper's solver (cargo feature `osqp`): for
    /// comparisons on identical problems. See [`OsqpBackend`].
    #[cfg(feature = "osqp")]
    Osqp(OsqpSettings),
}

impl Default for BackendKind {
    fn default() -> Self {
        BackendKind::DenseActiveSet(DenseQpSettings {
            warm_start: true,
            ..DenseQpSettings::default()
        })
    }
}

/// Settings of the hierarchy. Every default is listed with its field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HqpSettings {
    /// Relative Tikhonov damping: `mu_k = damping * ||A_k Z_{k-1}||_F^2`.
    /// Default 1e-6.
    pub damping: f64,
    /// Relative rank tolerance of the nullspace update (a QR pivot at or
    /// below `rank_tolerance * |r_11|` ends the rank). Default 1e-9.
    pub rank_tolerance: f64,
    /// Absolute floor of the rank tolerance (pivots below it never count).
    /// Default 1e-12.
    pub rank_floor: f64,
    /// Slack weight of rows relaxed after an infeasible level, in the level's
    /// normalised units. Default 1e6.
    pub relaxation_weight: f64,
    /// Tolerance for reporting a row as active, relative to `1 + |bound|`.
    /// Default 1e-7.
    pub active_tolerance: f64,
    /// The inner QP solver. Default: [`BackendKind::DenseActiveSet`] with
    /// warm start.
    pub backend: BackendKind,
    /// Check each level's unconstrained minimiser and its previous working
    /// set by the KKT conditions before calling the QP backend (see the
    /// module docs). The answer is the same either way, up to rounding;
    /// turn it off to have the backend solve every level, e.g. to compare
    /// backends on the QPs themselves. Default `true`.
    pub active_set_shortcut: bool,
}

impl Default for HqpSettings {
    fn default() -> Self {
        Self {
            damping: 1e-6,
            rank_tolerance: 1e-9,
            rank_floor: 1e-12,
            relaxation_weight: 1e6,
            active_tolerance: 1e-7,
            backend: BackendKind::default(),
            active_set_shortcut: true,
        }
    }
}

impl HqpSettings {
    fn validate(&self) -> Result<(), SolveError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.damping) {
            return Err(SolveError::InvalidSettings {
                field: "damping",
                reason: "must be finite and > 0",
            });
        }
        if !(positive(self.rank_tolerance) && self.rank_tolerance < 1.0) {
            return Err(SolveError::InvalidSettings {
                field: "rank_tolerance",
                reason: "must be in (0, 1)",
            });
        }
        if !(self.rank_floor.is_finite() && self.rank_floor >= 0.0) {
            return Err(SolveError::InvalidSettings {
                field: "rank_floor",
                reason: "must be finite and >= 0",
            });
        }
        if !positive(self.relaxation_weight) {
            return Err(SolveError::InvalidSettings {
                field: "relaxation_weight",
                reason: "must be finite and > 0",
            });
        }
        if !positive(self.active_tolerance) {
            return Err(SolveError::InvalidSettings {
                field: "active_tolerance",
                reason: "must be finite and > 0",
            });
        }
        Ok(())
    }
}

/// Misuse of the solver. A level that cannot be solved is not an error: it
/// is a [`LevelStatus`] with a best-effort `qdot`. No variant allocates.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolveError {
    /// A settings value out of range.
    #[error("invalid setting `{field}`: {reason}")]
    InvalidSettings {
        /// The field.
        field: &'static str,
        /// What is required.
        reason: &'static str,
    },
    /// The hierarchy has no level.
    #[error("the hierarchy has no level")]
    EmptyHierarchy,
    /// A task or constraint whose joint count differs from the hierarchy's.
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
    /// `dt` is not finite and > 0.
    #[error("dt must be finite and > 0 [s]")]
    InvalidDt,
    /// A task or constraint changed its row count after the solver was built.
    #[error("level {level}: item {index} changed its row count")]
    ShapeChanged {
        /// Level (0 = highest priority).
        level: usize,
        /// Index of the task or constraint in its level.
        index: usize,
    },
    /// A task's evaluation failed.
    #[error("level {level}, task {index}: {source}")]
    Task {
        /// Level (0 = highest priority).
        level: usize,
        /// Index of the task in its level.
        index: usize,
        /// The task's error.
        source: TaskError,
    },
    /// A constraint's evaluation failed.
    #[error("level {level}, constraint {index}: {source}")]
    Constraint {
        /// Level (0 = highest priority).
        level: usize,
        /// Index of the constraint in its level.
        index: usize,
        /// The constraint's error.
        source: TaskError,
    },
    /// A task produced a non-finite error or Jacobian entry.
    #[error("level {level}, task {index} produced a non-finite value")]
    NonFiniteTask {
        /// Level (0 = highest priority).
        level: usize,
        /// Index of the task in its level.
        index: usize,
    },
    /// A constraint produced non-finite rows, NaN bounds or lower > upper.
    #[error("level {level}, constraint {index} produced invalid rows or bounds")]
    InvalidConstraintRows {
        /// Level (0 = highest priority).
        level: usize,
        /// Index of the constraint in its level.
        index: usize,
    },
}
