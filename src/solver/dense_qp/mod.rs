//! Allocation-free dense QP solver for small strictly convex problems.
//!
//! Solves
//!
//! ```text
//! min  1/2 x^T H x + g^T x
//! s.t. lo  <= C x <= hi     (m general rows, two-sided, ±inf allowed)
//!      xlo <=  x  <= xhi    (n box rows, ±inf allowed)
//! ```
//!
//! with the dual active-set method of Goldfarb & Idnani (1983), "A numerically
//! stable dual method for solving strictly convex quadratic programs",
//! Math. Programming 27, 1–33 (the method behind `quadprog`).
//!
//! # Method (paper notation)
//!
//! * `H = L L^T` (Cholesky, once per solve). The start point is the
//!   unconstrained minimiser `x = -H^{-1} g`, the working set `A` is empty.
//! * For the working set with normals `N` (one column `n_k` per member) the
//!   solver keeps `J = L^{-T} Q` and the upper triangular `R` of the QR
//!   factorisation `L^{-1} N = Q [R; 0]`. Adding or dropping a constraint
//!   updates `J` and `R` by Givens rotations; nothing is refactorised.
//! * Every constraint is written as `n_k^T x >= b_k`: the lower side of a row
//!   is `c_i^T x >= lo_i`, the upper side is `-c_i^T x >= -hi_i`. A two-sided
//!   row is a single constraint whose side is chosen by the sign of its
//!   violation. Equality rows (`lo == hi`) and fixed variables (`xlo == xhi`)
//!   are added first and are never dropped. Box rows are unit normals
//!   `±e_i`; they are never stored as dense rows.
//! * Main loop: pick the most violated constraint `p` (violation divided by
//!   the row norm), compute the primal step direction `z = J_2 J_2^T n_p`
//!   and the dual step direction `r = R^{-1} J_1^T n_p`; take the full step
//!   `t_2 = -s_p(x) / z^T n_p` or the partial step
//!   `t_1 = min { u_j / r_j : r_j > 0, j inequality in A }`, whichever is
//!   shorter. A full step adds `p` to `A`, a partial step drops the blocking
//!   constraint and repeats with the same `p`. When `z = 0` and no `r_j > 0`
//!   the problem is infeasible.
//!
//! # Degenerate vertices
//!
//! When the constraint `p` being added depends on the working set and no
//! working constraint can be dropped, the method declares the problem
//! infeasible. At a degenerate vertex (several constraints whose common
//! feasible set has zero width, such as projected joint limits pinning a
//! direction to zero) rounding alone can make `p` look violated. The
//! iterates are `x_unc` plus steps, so their rounding scales with
//! `||x_unc||` and the conditioning of `H`, which in the level QPs of a deep
//! hierarchy can be many orders above the solution's own scale. So before
//! declaring infeasibility the solver refines the working set's KKT point
//! (`x += J_1 R^{-T} (b_A - N^T x)`, which puts every member on its bound
//! with rounding at the scale of the residual) and checks `p`'s violation
//! against `feasibility_tolerance * (|b_p| + ||c_p|| ||x||)`; below it, `p`
//! is set aside as satisfied and the solve restarts without it. A
//! genuinely infeasible problem violates its constraints by far more and
//! is still reported. The same refinement runs before a point is called
//! optimal, and a constraint set aside must hold at the final point, or
//! the solve starts over with every constraint a candidate.

//! # Storage
//!
//! All matrices are dense and column-major, entry `(i, j)` of an
//! `rows x cols` matrix at index `i + j * rows`. The solver owns all its work
//! memory, allocated once by [`DenseQpSolver::new`]; [`DenseQpSolver::solve`]
//! never allocates.
//!
//! # Constraint numbering
//!
//! Results that refer to constraints ([`DenseQpSolver::active_rows`],
//! [`DenseQpSolver::multipliers`]) use `m + n` entries: the `m` general rows
//! first, then the `n` box rows (variable `j` is entry `m + j`).

// Dense linear algebra on column-major slices reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use std::fmt;

use crate::solver::kernels::WIDE_MIN_N;

mod factors;
mod setup;
mod solve;

/// Smallest relative threshold for "the new normal is linearly dependent on
/// the working set": `||J_2^T n_p|| <= tol * ||J^T n_p||`. The tolerance used
/// is `max(DEPENDENCY_TOL_MIN, DEPENDENCY_TOL_FACTOR * eps * kappa_L)` where
/// `kappa_L = max_j L_jj / min_j L_jj` estimates the conditioning of `L`.
/// At 1e-12 a row 1e-11 out of the working set's span could join it: `R`
/// then had pivots of that size, the dual step `R^{-1} J_1^T n_p` entries
/// of 1e14 to 1e16, and the method called feasible whole-body level QPs
/// infeasible on that step (its Farkas certificate `n_p = N r` missed by
/// 20 times `||n_p||`).
const DEPENDENCY_TOL_MIN: f64 = 1e-10;
/// See [`DEPENDENCY_TOL_MIN`].
const DEPENDENCY_TOL_FACTOR: f64 = 1e3;
/// A Cholesky pivot `d_j` must exceed `PIVOT_TOL * H_jj` (otherwise `H` is
/// reported as not positive definite).
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;
/// A violated constraint whose normal depends on the working set (the set
/// pins it already) counts as satisfied when its violation is below
/// `PINNED_TOL * (|b| + ||c|| max(||x||, ||x_unc||))`: rounding, about
/// 4500 eps. Without this, two parallel rows with bound 0 that pin `x` to 0
/// can trade places in the working set, each leaving an `x` a little
/// smaller but never 0, until the iteration cap. Setting such a constraint
/// aside does not move `x`; as soon as `x` moves, it is a candidate again.
const PINNED_TOL: f64 = 1e-12;
/// A working-set member whose residual at `x` exceeds `REFINE_TOL * (|b| +
/// ||c|| ||x||)` (rounding at the scale of `x` itself, about 4500 eps, as
/// [`PINNED_TOL`]) has the set's KKT point refined (see
/// `DenseQpSolver::refine`).
const REFINE_TOL: f64 = 1e-12;
/// At most this many refinement steps per working set and point.
const REFINE_STEPS: usize = 3;

/// A strictly convex QP in dense column-major storage.
///
/// `min 1/2 x^T H x + g^T x  s.t.  lo <= C x <= hi,  xlo <= x <= xhi`.
///
/// Infinite bounds (`-inf` lower, `+inf` upper) disable a side. `lo == hi`
/// makes a row an equality, `xlo == xhi` fixes a variable. A lower bound of
/// `+inf` or an upper bound of `-inf` cannot be met: the solve reports
/// [`DenseQpStatus::Infeasible`].
#[derive(Debug, Clone, Copy)]
pub struct DenseQp<'a> {
    /// Number of variables.
    pub n: usize,
    /// Number of general constraint rows.
    pub m: usize,
    /// Hessian, `n * n`, column-major, symmetric positive definite. Only the
    /// lower triangle is read by the factorisation (all entries are checked
    /// for finiteness and used for the objective value).
    pub h: &'a [f64],
    /// Linear term, length `n`.
    pub g: &'a [f64],
    /// Constraint matrix, `m * n`, column-major: entry `(i, j)` at `c[i + j * m]`.
    pub c: &'a [f64],
    /// Row lower bounds, length `m` (`-inf` allowed).
    pub lo: &'a [f64],
    /// Row upper bounds, length `m` (`+inf` allowed).
    pub hi: &'a [f64],
    /// Variable lower bounds, length `n` (`-inf` allowed).
    pub xlo: &'a [f64],
    /// Variable upper bounds, length `n` (`+inf` allowed).
    pub xhi: &'a [f64],
}

/// A [`DenseQp`] that owns its data (the same fields, as vectors): a
/// problem to keep, copy or replay.
#[derive(Debug, Clone, PartialEq)]
pub struct OwnedQp {
    /// [`DenseQp::n`].
    pub n: usize,
    /// [`DenseQp::m`].
    pub m: usize,
    /// [`DenseQp::h`].
    pub h: Vec<f64>,
    /// [`DenseQp::g`].
    pub g: Vec<f64>,
    /// [`DenseQp::c`].
    pub c: Vec<f64>,
    /// [`DenseQp::lo`].
    pub lo: Vec<f64>,
    /// [`DenseQp::hi`].
    pub hi: Vec<f64>,
    /// [`DenseQp::xlo`].
    pub xlo: Vec<f64>,
    /// [`DenseQp::xhi`].
    pub xhi: Vec<f64>,
}

impl OwnedQp {
    /// A copy of `qp` (allocates).
    pub fn from_qp(qp: &DenseQp<'_>) -> Self {
        Self {
            n: qp.n,
            m: qp.m,
            h: qp.h.to_vec(),
            g: qp.g.to_vec(),
            c: qp.c.to_vec(),
            lo: qp.lo.to_vec(),
            hi: qp.hi.to_vec(),
            xlo: qp.xlo.to_vec(),
            xhi: qp.xhi.to_vec(),
        }
    }

    /// The problem as [`DenseQpSolver::solve`] takes it.
    pub fn qp(&self) -> DenseQp<'_> {
        DenseQp {
            n: self.n,
            m: self.m,
            h: &self.h,
            g: &self.g,
            c: &self.c,
            lo: &self.lo,
            hi: &self.hi,
            xlo: &self.xlo,
            xhi: &self.xhi,
        }
    }
}

/// A level QP as the hierarchy passed it to the dense backend (cargo
/// feature `qp-trace`; see [`Hqp::take_qp_trace`](crate::solver::Hqp::take_qp_trace)),
/// with the solver slot it was solved in (one slot per level and mode,
/// each warm-started from its own previous solve).
#[cfg(feature = "qp-trace")]
#[derive(Debug, Clone, PartialEq)]
pub struct TracedQp {
    /// The backend's solver slot.
    pub slot: usize,
    /// The problem.
    pub problem: OwnedQp,
}

/// Solver settings. See [`DenseQpSettings::default`] for the defaults;
/// build them with `DenseQpSettings::default()` and the `with_*` setters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct DenseQpSettings {
    /// Cap on the number of iterations (see [`DenseQpInfo::iterations`]).
    /// `None` (default) means [`DenseQpSettings::auto_max_iterations`],
    /// i.e. `10 * (n + m) + 10`.
    pub max_iterations: Option<usize>,
    /// Relative primal feasibility tolerance (dimensionless, default `1e-9`).
    /// A general row `i` counts as violated when
    /// `lo_i - c_i^T x > tol * (|lo_i| + ||c_i||_2 ||x||_2)` (same for the
    /// upper side); a box row uses `||c_i||_2 = 1`. Must be finite and `>= 0`.
    pub feasibility_tolerance: f64,
    /// Start from the working set of the previous solve (default `false`),
    /// i.e. the final working set of the last call that returned `Ok`,
    /// whatever its status; see also [`DenseQpSolver::reset_warm_start`].
    /// When the last solve's set matched the one of the solve before the
    /// previous in more constraints (and sides) than the previous one, the
    /// solves alternate between two sets (a control loop caught in a cycle
    /// of period two, whose bound constraints swap sides every tick), and
    /// the start is the working set of the solve before the previous.
    /// From 16 variables on, the members whose multiplier at that set is
    /// negative and whose constraint has a finite bound on its other side
    /// start on that side (a bound that swaps sides from one solve to the
    /// next costs no drop and re-add); the members still negative are
    /// dropped, one at a time.
    /// The result is still the exact optimum; when the previous working set
    /// cannot be used (dimensions changed, numerical trouble) the solver
    /// silently falls back to a cold start.
    pub warm_start: bool,
}

impl DenseQpSettings {
    /// Default relative feasibility tolerance.
    pub const DEFAULT_FEASIBILITY_TOLERANCE: f64 = 1e-9;

    /// The automatic iteration cap for `n` variables and `m` rows:
    /// `10 * (n + m) + 10`.
    pub fn auto_max_iterations(n: usize, m: usize) -> usize {
        10 * (n + m) + 10
    }

    /// The iteration cap in force for a problem with `n` variables and `m` rows.
    pub fn iteration_limit(&self, n: usize, m: usize) -> usize {
        self.max_iterations
            .unwrap_or_else(|| Self::auto_max_iterations(n, m))
    }

    /// Sets [`Self::max_iterations`].
    pub fn with_max_iterations(mut self, max_iterations: Option<usize>) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Sets [`Self::feasibility_tolerance`].
    pub fn with_feasibility_tolerance(mut self, feasibility_tolerance: f64) -> Self {
        self.feasibility_tolerance = feasibility_tolerance;
        self
    }

    /// Sets [`Self::warm_start`].
    pub fn with_warm_start(mut self, warm_start: bool) -> Self {
        self.warm_start = warm_start;
        self
    }

    /// Checks the settings: `feasibility_tolerance` finite and `>= 0`.
    ///
    /// # Errors
    /// [`DenseQpError::InvalidSettings`].
    pub fn validate(&self) -> Result<(), DenseQpError> {
        if self.feasibility_tolerance.is_finite() && self.feasibility_tolerance >= 0.0 {
            Ok(())
        } else {
            Err(DenseQpError::InvalidSettings)
        }
    }
}

impl Default for DenseQpSettings {
    /// `max_iterations: None` (automatic), `feasibility_tolerance: 1e-9`,
    /// `warm_start: false`.
    fn default() -> Self {
        Self {
            max_iterations: None,
            feasibility_tolerance: Self::DEFAULT_FEASIBILITY_TOLERANCE,
            warm_start: false,
        }
    }
}

/// Outcome of a solve that did not fail on misuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DenseQpStatus {
    /// `x` is optimal: all constraints hold within the feasibility tolerance
    /// and the multipliers have the correct signs.
    Optimal,
    /// The constraints are inconsistent; `x` is the last primal iterate.
    Infeasible,
    /// The iteration cap was hit; `x` is the last primal iterate.
    IterationLimit,
}

/// Summary of a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenseQpInfo {
    /// Final status.
    pub status: DenseQpStatus,
    /// Number of dual iterations: each adds an equality row, or takes one
    /// step (full, partial or purely dual) towards adding a violated
    /// constraint. Re-adding a warm-start working set is not counted.
    pub iterations: usize,
    /// `1/2 x^T H x + g^T x` at the returned `x`.
    pub objective: f64,
}

/// Misuse of the solver (never returned for infeasible or hard problems).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DenseQpError {
    /// `n` or `m` exceeds the capacity given to [`DenseQpSolver::new`].
    CapacityExceeded {
        /// Requested number of variables.
        n: usize,
        /// Requested number of rows.
        m: usize,
        /// Variable capacity.
        max_n: usize,
        /// Row capacity.
        max_m: usize,
    },
    /// A slice has the wrong length.
    DimensionMismatch {
        /// Name of the slice (`"h"`, `"g"`, `"c"`, `"lo"`, `"hi"`, `"xlo"`, `"xhi"`, `"x"`).
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Actual length.
        found: usize,
    },
    /// An entry of `h`, `g` or `c` is NaN or infinite.
    NonFinite {
        /// Name of the slice.
        what: &'static str,
        /// Index into the slice.
        index: usize,
    },
    /// A bound is NaN.
    NanBound {
        /// Name of the slice (`"lo"`, `"hi"`, `"xlo"`, `"xhi"`).
        what: &'static str,
        /// Index into the slice.
        index: usize,
    },
    /// `lo[i] > hi[i]` (`what == "row"`) or `xlo[i] > xhi[i]` (`what == "box"`).
    InvertedBounds {
        /// `"row"` or `"box"`.
        what: &'static str,
        /// Row or variable index.
        index: usize,
    },
    /// The Cholesky factorisation of `H` failed at this column.
    NotPositiveDefinite {
        /// Column where the pivot was not (numerically) positive.
        column: usize,
    },
    /// `feasibility_tolerance` is negative or not finite.
    InvalidSettings,
}

impl fmt::Display for DenseQpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::CapacityExceeded { n, m, max_n, max_m } => write!(
                f,
                "problem size n={n}, m={m} exceeds solver capacity n<={max_n}, m<={max_m}"
            ),
            Self::DimensionMismatch {
                what,
                expected,
                found,
            } => write!(f, "slice `{what}` has length {found}, expected {expected}"),
            Self::NonFinite { what, index } => {
                write!(f, "entry {index} of `{what}` is not finite")
            }
            Self::NanBound { what, index } => write!(f, "bound {index} of `{what}` is NaN"),
            Self::InvertedBounds { what, index } => {
                write!(f, "{what} {index} has lower bound greater than upper bound")
            }
            Self::NotPositiveDefinite { column } => write!(
                f,
                "Hessian is not positive definite (Cholesky failed at column {column})"
            ),
            Self::InvalidSettings => {
                write!(f, "feasibility_tolerance must be finite and non-negative")
            }
        }
    }
}

impl std::error::Error for DenseQpError {}

/// Goldfarb–Idnani dual active-set solver with preallocated work memory.
///
/// Create once with [`DenseQpSolver::new`], then call
/// [`DenseQpSolver::solve`] as often as needed; solving never allocates.
#[derive(Debug, Clone)]
pub struct DenseQpSolver {
    max_n: usize,
    max_m: usize,
    /// Dimensions of the last successful solve (0 after an error).
    n: usize,
    m: usize,
    /// Cholesky factor `L` (lower, `n * n`).
    l: Vec<f64>,
    /// `J = L^{-T} Q` (`n * n`).
    j: Vec<f64>,
    /// Upper triangular `R` (`n * n`, leading `q x q` block used).
    r: Vec<f64>,
    /// Unconstrained minimiser `-H^{-1} g`.
    x_unc: Vec<f64>,
    /// `d = J^T n_p`.
    d: Vec<f64>,
    /// Primal step direction `z`.
    z: Vec<f64>,
    /// Dual step direction `r` (paper's `r`, length `q`).
    rv: Vec<f64>,
    /// Scratch vector (length `n`).
    w: Vec<f64>,
    /// Dense normal `n_p` of the general row being added.
    np: Vec<f64>,
    /// Multipliers `u` of the working set (all `>= 0` except equalities).
    u: Vec<f64>,
    /// Constraint index (`0..m+n`) of each working-set member.
    ws_con: Vec<usize>,
    /// Side `s` of each member: `+1` lower (`n = c`), `-1` upper (`n = -c`).
    ws_sign: Vec<f64>,
    /// Whether the member is an equality (never dropped).
    ws_eq: Vec<bool>,
    /// Working-set size `q`.
    q: usize,
    /// Membership flag per constraint (`m + n`).
    in_ws: Vec<bool>,
    /// Constraints found to be degenerate in this solve (see
    /// [`DenseQpSolver::solve`]): treated as satisfied.
    skipped: Vec<bool>,
    /// Constraints pinned by the working set and violated only at the
    /// rounding level at the current `x` (see [`PINNED_TOL`]): treated as
    /// satisfied until `x` moves.
    pinned: Vec<bool>,
    /// Whether any `pinned` flag is set.
    any_pinned: bool,
    /// Whether the working set's KKT point was refined at the current `x`
    /// (see [`DenseQpSolver::refine`]): once per set and point.
    refined: bool,
    /// Scratch of the stationarity step ([`DenseQpSolver::refine`]): the
    /// residual `H x + g - N u` and the step (`n` each), the general rows'
    /// multipliers (`m`).
    kkt: Vec<f64>,
    /// Whether `cx` is `C x` at the current `x`.
    cx_current: bool,
    /// Whether `j` holds `L^{-T}` (or its updates) for this solve.
    j_ready: bool,
    /// `||x_unc||`: the scale of this problem's solution, for the
    /// degeneracy test.
    x_scale: f64,
    /// Reported active set (`m + n`).
    active: Vec<i8>,
    /// Reported multipliers (`m + n`).
    mult: Vec<f64>,
    /// `C x` (length `m`).
    cx: Vec<f64>,
    /// `c_p^T x_unc` of the general rows that joined a working set in this
    /// solve (those whose `cx_unc_solve` is `solve_count`): a warm start's
    /// working-set solves need them again after every drop.
    cx_unc: Vec<f64>,
    cx_unc_solve: Vec<u64>,
    /// The solve in which `cx_unc` was computed for every row at once (a
    /// whole-body problem's first working-set solve).
    cx_unc_all: u64,
    /// Solves so far (never 0 once a solve started).
    solve_count: u64,
    /// `||c_i||_2` (length `m`).
    row_norm: Vec<f64>,
    /// Working set saved for warm starts: constraint index and side.
    prev_con: Vec<usize>,
    prev_sign: Vec<f64>,
    prev_len: usize,
    prev_n: usize,
    prev_m: usize,
    /// The working set of the solve before (same layout), and whether the
    /// last solve's set was nearer that one than the one before it (the
    /// solves alternate: see [`DenseQpSettings::warm_start`]).
    older_con: Vec<usize>,
    older_sign: Vec<f64>,
    older_len: usize,
    older_n: usize,
    older_m: usize,
    alternating: bool,
    /// Scratch: a side per constraint (`m + n`), zero between uses.
    mark: Vec<f64>,
    /// Dependency tolerance for the current factorisation.
    dep_tol: f64,
    /// Scratch memory of the Hessian's blocked factorisation
    /// ([`kernels::cholesky_blocked`](crate::solver::kernels)).
    factor_stack: Vec<std::mem::MaybeUninit<u8>>,
}

/// Result of a step computation towards constraint `p`.
#[derive(Debug, Clone, Copy)]
struct Directions {
    /// `||J_2^T n_p||^2 = z^T n_p`.
    d2sq: f64,
    /// Whether `n_p` is (numerically) in the span of the working set.
    dependent: bool,
}

#[cfg(test)]
mod tests {
    use super::factors::givens;
    use super::*;

    #[test]
    fn settings_defaults() {
        let s = DenseQpSettings::default();
        assert_eq!(s.max_iterations, None);
        assert_eq!(s.feasibility_tolerance, 1e-9);
        assert!(!s.warm_start);
        assert_eq!(s.iteration_limit(18, 24), 430);
        let capped = DenseQpSettings {
            max_iterations: Some(7),
            ..s
        };
        assert_eq!(capped.iteration_limit(18, 24), 7);
    }

    #[test]
    fn givens_zeroes_second_component() {
        let (c, s, h) = givens(3.0, -4.0);
        assert!((c * 3.0 + s * -4.0 - h).abs() < 1e-15);
        assert!((-s * 3.0 + c * -4.0).abs() < 1e-15);
        assert_eq!(givens(0.0, 0.0), (1.0, 0.0, 0.0));
    }

    #[test]
    fn error_display_is_informative() {
        let e = DenseQpError::NotPositiveDefinite { column: 2 };
        assert!(e.to_string().contains("column 2"));
    }
}
