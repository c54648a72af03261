//! Settings of the hierarchy and the choice of its QP backend, validated
//! once when the solver is built.

use super::SolveError;
#[cfg(feature = "clarabel")]
use super::clarabel_backend::ClarabelSettings;
use super::dense_qp::DenseQpSettings;
#[cfg(feature = "osqp")]
use super::osqp_backend::OsqpSettings;

/// Which inner QP solver the hierarchy uses.
///
/// The set is closed on purpose: the cascade relies on what each backend
/// reports (statuses, final working sets, how infeasibility shows), so a
/// backend is part of the solver, not a plug-in. Whatever the backend
/// returns, every hard row is checked against the result (see
/// [`HqpSettings::hard_row_tolerance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum BackendKind {
    /// The dense Goldfarb-Idnani active-set solver of
    /// [`dense_qp`](super::dense_qp): exact active sets, no allocation per
    /// solve, warm-started from the previous tick. The default, with
    /// `warm_start: true`.
    DenseActiveSet(DenseQpSettings),
    /// Clarabel's interior-point method: general and robust; the oracle the
    /// dense backend is tested against. Allocates when a level's problem
    /// changes shape (its nullspace shrinks or a bound becomes finite).
    /// Cargo feature `clarabel` (on by default).
    #[cfg(feature = "clarabel")]
    Clarabel(ClarabelSettings),
    /// OSQP (ADMM), the seed paper's solver (cargo feature `osqp`): for
    /// comparisons on identical problems.
    #[cfg(feature = "osqp")]
    Osqp(OsqpSettings),
}

impl Default for BackendKind {
    fn default() -> Self {
        BackendKind::DenseActiveSet(DenseQpSettings::default().with_warm_start(true))
    }
}

impl BackendKind {
    fn validate(&self) -> Result<(), SolveError> {
        match self {
            BackendKind::DenseActiveSet(s) => {
                s.validate().map_err(|_| SolveError::InvalidSettings {
                    field: "backend.feasibility_tolerance",
                    reason: "must be finite and >= 0",
                })
            }
            #[cfg(feature = "clarabel")]
            BackendKind::Clarabel(s) => s.validate(),
            #[cfg(feature = "osqp")]
            BackendKind::Osqp(s) => s.validate(),
        }
    }
}

/// What happens to the levels below a level that failed (see
/// [`LevelStatus::Failed`](super::LevelStatus::Failed)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum AfterFailure {
    /// The levels below are not solved
    /// ([`LevelStatus::Skipped`](super::LevelStatus::Skipped)): `qdot` is
    /// the solution of the levels
    /// above the failed one. The default, because the lower levels were
    /// designed to move only in the failed level's nullspace and under its
    /// constraints; without them they could move the robot in ways nobody
    /// asked for (a posture task swinging the arm while the camera task that
    /// should have held it is undefined).
    #[default]
    SkipLower,
    /// The failed level contributes no task (its tasks are dropped, its
    /// constraints that could be evaluated still hold) and the levels below
    /// are solved in the nullspace of the levels above it.
    SolveLower,
}

/// Settings of the hierarchy. Every default is listed with its field;
/// build them with `HqpSettings::default()` and the `with_*` setters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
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
    /// How far a hard row may miss its bound at the returned `qdot` before
    /// the level that produced it is rejected
    /// ([`LevelFailure::HardRowViolated`](super::LevelFailure::HardRowViolated)):
    /// `hard_row_tolerance * (1 + |bound|)` for a plain joint bound (its
    /// value is `qdot_i` itself), plus `hard_row_tolerance * ||C_r|| ||qdot||`
    /// for a general row (the rounding of `C_r qdot`), both times
    /// `max(1, sqrt(n (k + 1) / 6))` after level `k + 1` of an `n`-joint
    /// hierarchy: rounding grows with the sums a step is made of, so a
    /// 48-DOF, 8-level stack is checked at 8 times the tolerance of a 6-DOF
    /// arm's first level, where the factor is 1. It does not grow with the
    /// size of a level's unconstrained solution. Default 1e-9.
    pub hard_row_tolerance: f64,
    /// The inner QP solver. Default: [`BackendKind::DenseActiveSet`] with
    /// warm start.
    pub backend: BackendKind,
    /// Check each level's unconstrained minimiser and its previous working
    /// set by the KKT conditions before calling the QP backend (see the
    /// module docs). The answer is the same either way, up to rounding;
    /// turn it off to have the backend solve every level, e.g. to compare
    /// backends on the QPs themselves. Default `true`.
    pub active_set_shortcut: bool,
    /// After a level, hold the rows of its final working set that no
    /// motion left to the levels below could move (the joints a conflicting
    /// level pressed to their velocity bounds, typically) at their bounds,
    /// as part of the nullspace the levels below work in: those levels then
    /// have few or no free directions left instead of rebuilding that
    /// vertex row by row in their QPs. A row is frozen only with a
    /// certificate that it cannot move (nonnegative weights on the set's
    /// normals that sum to zero in the new nullspace, from the level's
    /// multipliers; see the solver's module docs), so no direction a lower
    /// level could use is lost: the answer is the same, up to rounding and
    /// the damping's share (a lower level's damping is relative to its
    /// free directions). Applies to levels of 16 free directions or more
    /// solved in hard mode; the multipliers come from the shortcut's
    /// accepted set or the dense backend's QP, and with Clarabel or OSQP
    /// from the shortcut's factorisation (so with
    /// [`Self::active_set_shortcut`] on). Smaller levels are unchanged to
    /// the bit. [`LevelInfo::frozen_rows`](super::LevelInfo::frozen_rows)
    /// counts them. Default `true`.
    pub freeze_blocking_rows: bool,
    /// With the dense backend, solve a level whose rows are all plain joint
    /// bounds in joint space first, with the bounds as bounds, when it
    /// starts at a vertex of them (its previous working set, or the one the
    /// level above just ended with, leaves at most a few directions free)
    /// and has at least 32 free directions, fewer
    /// left out than kept: a conflicting level of a long chain, whose
    /// joints sit at their velocity bounds. Its unknowns are then the few
    /// joints off their bounds, not the whole remaining freedom; after it,
    /// the nullspace update and freezing (with the same certificate) are
    /// done in joint space too. The answer is the same optimum, up to
    /// rounding; one the joint-space solver cannot certify goes to the
    /// dense QP as before.
    /// [`LevelInfo::joint_space`](super::LevelInfo::joint_space) says which
    /// levels it solved. Smaller levels are unchanged to the bit. Default
    /// `true`.
    pub joint_space_vertex: bool,
    /// What happens below a failed level. Default
    /// [`AfterFailure::SkipLower`].
    pub after_failure: AfterFailure,
}

impl Default for HqpSettings {
    fn default() -> Self {
        Self {
            damping: 1e-6,
            rank_tolerance: 1e-9,
            rank_floor: 1e-12,
            relaxation_weight: 1e6,
            active_tolerance: 1e-7,
            hard_row_tolerance: 1e-9,
            backend: BackendKind::default(),
            active_set_shortcut: true,
            freeze_blocking_rows: true,
            joint_space_vertex: true,
            after_failure: AfterFailure::SkipLower,
        }
    }
}

impl HqpSettings {
    /// The hard-row tolerance the solver applies after level `level` (0 =
    /// the first) of a `dof`-joint hierarchy:
    /// `hard_row_tolerance * max(1, sqrt(dof (level + 1) / 6))` (see
    /// [`Self::hard_row_tolerance`]). Once a level's status calls it
    /// satisfied, a hard row misses its bound `b` by at most this times
    /// `1 + |b|` (plus this times `||C_r|| ||qdot||` for a general row) at
    /// the returned `qdot`, the deepest level solved giving the bound.
    pub fn hard_row_tolerance_at(&self, dof: usize, level: usize) -> f64 {
        self.hard_row_tolerance * super::hqp::size_factor(dof, level)
    }

    /// Sets [`Self::damping`].
    pub fn with_damping(mut self, damping: f64) -> Self {
        self.damping = damping;
        self
    }

    /// Sets [`Self::rank_tolerance`].
    pub fn with_rank_tolerance(mut self, rank_tolerance: f64) -> Self {
        self.rank_tolerance = rank_tolerance;
        self
    }

    /// Sets [`Self::rank_floor`].
    pub fn with_rank_floor(mut self, rank_floor: f64) -> Self {
        self.rank_floor = rank_floor;
        self
    }

    /// Sets [`Self::relaxation_weight`].
    pub fn with_relaxation_weight(mut self, relaxation_weight: f64) -> Self {
        self.relaxation_weight = relaxation_weight;
        self
    }

    /// Sets [`Self::active_tolerance`].
    pub fn with_active_tolerance(mut self, active_tolerance: f64) -> Self {
        self.active_tolerance = active_tolerance;
        self
    }

    /// Sets [`Self::hard_row_tolerance`].
    pub fn with_hard_row_tolerance(mut self, hard_row_tolerance: f64) -> Self {
        self.hard_row_tolerance = hard_row_tolerance;
        self
    }

    /// Sets [`Self::backend`].
    pub fn with_backend(mut self, backend: BackendKind) -> Self {
        self.backend = backend;
        self
    }

    /// Sets [`Self::freeze_blocking_rows`].
    pub fn with_freeze_blocking_rows(mut self, freeze_blocking_rows: bool) -> Self {
        self.freeze_blocking_rows = freeze_blocking_rows;
        self
    }

    /// Sets [`Self::joint_space_vertex`].
    pub fn with_joint_space_vertex(mut self, joint_space_vertex: bool) -> Self {
        self.joint_space_vertex = joint_space_vertex;
        self
    }

    /// Sets [`Self::active_set_shortcut`].
    pub fn with_active_set_shortcut(mut self, active_set_shortcut: bool) -> Self {
        self.active_set_shortcut = active_set_shortcut;
        self
    }

    /// Sets [`Self::after_failure`].
    pub fn with_after_failure(mut self, after_failure: AfterFailure) -> Self {
        self.after_failure = after_failure;
        self
    }

    /// Checks every field, the backend's settings included.
    ///
    /// # Errors
    /// [`SolveError::InvalidSettings`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), SolveError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let invalid = |field, reason| Err(SolveError::InvalidSettings { field, reason });
        if !positive(self.damping) {
            return invalid("damping", "must be finite and > 0");
        }
        if !(positive(self.rank_tolerance) && self.rank_tolerance < 1.0) {
            return invalid("rank_tolerance", "must be in (0, 1)");
        }
        if !(self.rank_floor.is_finite() && self.rank_floor >= 0.0) {
            return invalid("rank_floor", "must be finite and >= 0");
        }
        if !positive(self.relaxation_weight) {
            return invalid("relaxation_weight", "must be finite and > 0");
        }
        if !positive(self.active_tolerance) {
            return invalid("active_tolerance", "must be finite and > 0");
        }
        if !(positive(self.hard_row_tolerance) && self.hard_row_tolerance < 1.0) {
            return invalid("hard_row_tolerance", "must be in (0, 1)");
        }
        self.backend.validate()
    }

    /// The shortcut's relative feasibility tolerance for rows outside the
    /// working set: the dense backend's (its default for other backends).
    pub(super) fn feasibility_tolerance(&self) -> f64 {
        match &self.backend {
            BackendKind::DenseActiveSet(s) => s.feasibility_tolerance,
            #[allow(unreachable_patterns)] // only the dense backend without features
            _ => DenseQpSettings::DEFAULT_FEASIBILITY_TOLERANCE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_documented_values() {
        let s = HqpSettings::default();
        assert_eq!(s.damping, 1e-6);
        assert_eq!(s.rank_tolerance, 1e-9);
        assert_eq!(s.rank_floor, 1e-12);
        assert_eq!(s.relaxation_weight, 1e6);
        assert_eq!(s.active_tolerance, 1e-7);
        assert_eq!(s.hard_row_tolerance, 1e-9);
        assert!(s.active_set_shortcut);
        assert!(s.freeze_blocking_rows);
        assert_eq!(s.after_failure, AfterFailure::SkipLower);
        assert_eq!(
            s.backend,
            BackendKind::DenseActiveSet(DenseQpSettings::default().with_warm_start(true))
        );
        assert_eq!(s.validate(), Ok(()));
    }

    #[test]
    fn every_field_out_of_range_is_named() {
        let cases: [(HqpSettings, &str); 7] = [
            (HqpSettings::default().with_damping(0.0), "damping"),
            (
                HqpSettings::default().with_rank_tolerance(1.0),
                "rank_tolerance",
            ),
            (
                HqpSettings::default().with_rank_floor(f64::NAN),
                "rank_floor",
            ),
            (
                HqpSettings::default().with_relaxation_weight(-1.0),
                "relaxation_weight",
            ),
            (
                HqpSettings::default().with_active_tolerance(f64::INFINITY),
                "active_tolerance",
            ),
            (
                HqpSettings::default().with_hard_row_tolerance(0.0),
                "hard_row_tolerance",
            ),
            (
                HqpSettings::default().with_backend(BackendKind::DenseActiveSet(
                    DenseQpSettings::default().with_feasibility_tolerance(-1.0),
                )),
                "backend.feasibility_tolerance",
            ),
        ];
        for (settings, name) in cases {
            match settings.validate() {
                Err(SolveError::InvalidSettings { field, .. }) => assert_eq!(field, name),
                other => panic!("{name}: {other:?}"),
            }
        }
    }
}
