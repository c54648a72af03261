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
//! direction to zero) rounding alone can make `p` look violated by ~1e-17.
//! So before declaring infeasibility the solver checks `p`'s violation
//! against `feasibility_tolerance * (|b_p| + ||c_p|| max(||x||, ||x_unc||))`,
//! the rounding scale of this problem; below it, `p` is set aside as
//! satisfied and the solve restarts without it. A genuinely infeasible
//! problem violates its constraints by far more and is still reported.
//!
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

use super::kernels::{axpy, cholesky, dot, norm2};

/// Smallest relative threshold for "the new normal is linearly dependent on
/// the working set": `||J_2^T n_p|| <= tol * ||J^T n_p||`. The tolerance used
/// is `max(DEPENDENCY_TOL_MIN, DEPENDENCY_TOL_FACTOR * eps * kappa_L)` where
/// `kappa_L = max_j L_jj / min_j L_jj` estimates the conditioning of `L`.
const DEPENDENCY_TOL_MIN: f64 = 1e-12;
/// See [`DEPENDENCY_TOL_MIN`].
const DEPENDENCY_TOL_FACTOR: f64 = 1e3;
/// A Cholesky pivot `d_j` must exceed `PIVOT_TOL * H_jj` (otherwise `H` is
/// reported as not positive definite).
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;
/// A violated constraint whose normal depends on the working set (the set
/// pins it already) counts as satisfied when its violation is below
/// `PINNED_TOL * (|b| + ||c|| max(||x||, ||x_unc||))`: rounding, about
/// 4500 eps. Without this, two parallel rows with bound 0 that pin `x` to
/// 0 trade places in the working set, each leaving an `x` a little smaller
/// but never 0, until the iteration cap (a case `hierarchy_properties`
/// found). Setting such a constraint aside does not move `x`; as soon as
/// `x` moves, it is a candidate again.
const PINNED_TOL: f64 = 1e-12;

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
    /// `||c_i||_2` (length `m`).
    row_norm: Vec<f64>,
    /// Working set saved for warm starts: constraint index and side.
    prev_con: Vec<usize>,
    prev_sign: Vec<f64>,
    prev_len: usize,
    prev_n: usize,
    prev_m: usize,
    /// Dependency tolerance for the current factorisation.
    dep_tol: f64,
}

/// Result of a step computation towards constraint `p`.
#[derive(Debug, Clone, Copy)]
struct Directions {
    /// `||J_2^T n_p||^2 = z^T n_p`.
    d2sq: f64,
    /// Whether `n_p` is (numerically) in the span of the working set.
    dependent: bool,
}

impl DenseQpSolver {
    /// Allocates a solver for problems with up to `max_n` variables and
    /// `max_m` general rows.
    pub fn new(max_n: usize, max_m: usize) -> Self {
        let nn = max_n * max_n;
        let nc = max_n + max_m;
        Self {
            max_n,
            max_m,
            n: 0,
            m: 0,
            l: vec![0.0; nn],
            j: vec![0.0; nn],
            r: vec![0.0; nn],
            x_unc: vec![0.0; max_n],
            d: vec![0.0; max_n],
            z: vec![0.0; max_n],
            rv: vec![0.0; max_n],
            w: vec![0.0; max_n],
            np: vec![0.0; max_n],
            u: vec![0.0; max_n],
            ws_con: vec![0; max_n],
            ws_sign: vec![0.0; max_n],
            ws_eq: vec![false; max_n],
            q: 0,
            in_ws: vec![false; nc],
            skipped: vec![false; nc],
            pinned: vec![false; nc],
            any_pinned: false,
            j_ready: false,
            x_scale: 0.0,
            active: vec![0; nc],
            mult: vec![0.0; nc],
            cx: vec![0.0; max_m],
            row_norm: vec![0.0; max_m],
            prev_con: vec![0; max_n],
            prev_sign: vec![0.0; max_n],
            prev_len: 0,
            prev_n: 0,
            prev_m: 0,
            dep_tol: DEPENDENCY_TOL_MIN,
        }
    }

    /// Variable capacity `max_n`.
    pub fn max_n(&self) -> usize {
        self.max_n
    }

    /// Row capacity `max_m`.
    pub fn max_m(&self) -> usize {
        self.max_m
    }

    /// Active set of the last solve, `m + n` entries (general rows, then box
    /// rows): `-1` lower bound active, `+1` upper bound active, `0` not in the
    /// working set. Equality rows and fixed variables in the working set are
    /// reported as `-1` when their multiplier is `>= 0`, else `+1`; a
    /// linearly dependent (redundant) equality row is satisfied but reported
    /// as `0`. After `Infeasible` or `IterationLimit` this is the final
    /// working set, which is dual feasible but not optimal.
    /// Empty before the first solve and after a solve that returned `Err`.
    pub fn active_rows(&self) -> &[i8] {
        &self.active[..self.n + self.m]
    }

    /// Lagrange multipliers of the last solve, same layout as
    /// [`active_rows`](Self::active_rows), such that
    /// `H x + g = C^T lambda + mu` with `lambda = multipliers()[..m]` and
    /// `mu = multipliers()[m..]`. A lower-active constraint has a multiplier
    /// `>= 0`, an upper-active one `<= 0`, an inactive one exactly `0`.
    /// Units: objective units per constraint unit.
    pub fn multipliers(&self) -> &[f64] {
        &self.mult[..self.n + self.m]
    }

    /// Forgets the working set saved for warm starts.
    pub fn reset_warm_start(&mut self) {
        self.prev_len = 0;
    }

    /// Solves `qp`, writing the solution (or best effort) into `x` (length `n`).
    ///
    /// Never allocates. Returns `Err` only on misuse (see [`DenseQpError`]),
    /// in which case `x` is left untouched. On `Infeasible` and
    /// `IterationLimit`, `x` holds the last (finite) primal iterate.
    pub fn solve(
        &mut self,
        qp: &DenseQp<'_>,
        settings: &DenseQpSettings,
        x: &mut [f64],
    ) -> Result<DenseQpInfo, DenseQpError> {
        self.n = 0;
        self.m = 0;
        self.validate(qp, settings, x)?;
        self.factorize(qp)?;
        let (n, m) = (qp.n, qp.m);
        self.n = n;
        self.m = m;
        self.compute_row_norms(qp);
        self.x_scale = norm2(&self.x_unc[..n]);
        self.skipped[..n + m].fill(false);
        self.pinned[..n + m].fill(false);
        self.any_pinned = false;
        let tol = settings.feasibility_tolerance;
        let limit = settings.iteration_limit(n, m);

        let mut iterations = 0;
        let status = if has_unreachable_bound(qp) {
            self.init_cold(x);
            DenseQpStatus::Infeasible
        } else {
            self.run(qp, tol, limit, settings.warm_start, x, &mut iterations)
        };
        self.finish(qp);
        Ok(DenseQpInfo {
            status,
            iterations,
            objective: objective(qp, x),
        })
    }

    /// Equality phase, optional warm start, then the main dual loop.
    fn run(
        &mut self,
        qp: &DenseQp<'_>,
        tol: f64,
        limit: usize,
        warm: bool,
        x: &mut [f64],
        iterations: &mut usize,
    ) -> DenseQpStatus {
        self.init_cold(x);
        if let Some(status) = self.add_equalities(qp, tol, limit, x, iterations) {
            return status;
        }
        if warm && !self.seed_warm(qp, x) {
            // Fall back to a cold start: redo the equality phase from scratch.
            *iterations = 0;
            self.init_cold(x);
            if let Some(status) = self.add_equalities(qp, tol, limit, x, iterations) {
                return status;
            }
        }
        loop {
            match self.dual_loop(qp, tol, limit, x, iterations) {
                LoopEnd::Done(status) => return status,
                // A degenerate constraint was set aside: start over without it.
                LoopEnd::Restart => {
                    self.init_cold(x);
                    if let Some(status) = self.add_equalities(qp, tol, limit, x, iterations) {
                        return status;
                    }
                }
            }
        }
    }

    /// Checks capacities, slice lengths, finiteness and bound order.
    fn validate(
        &self,
        qp: &DenseQp<'_>,
        settings: &DenseQpSettings,
        x: &[f64],
    ) -> Result<(), DenseQpError> {
        let (n, m) = (qp.n, qp.m);
        if n > self.max_n || m > self.max_m {
            return Err(DenseQpError::CapacityExceeded {
                n,
                m,
                max_n: self.max_n,
                max_m: self.max_m,
            });
        }
        let lengths: [(&'static str, usize, usize); 8] = [
            ("h", n * n, qp.h.len()),
            ("g", n, qp.g.len()),
            ("c", m * n, qp.c.len()),
            ("lo", m, qp.lo.len()),
            ("hi", m, qp.hi.len()),
            ("xlo", n, qp.xlo.len()),
            ("xhi", n, qp.xhi.len()),
            ("x", n, x.len()),
        ];
        for (what, expected, found) in lengths {
            if expected != found {
                return Err(DenseQpError::DimensionMismatch {
                    what,
                    expected,
                    found,
                });
            }
        }
        for (what, data) in [("h", qp.h), ("g", qp.g), ("c", qp.c)] {
            if let Some(index) = data.iter().position(|v| !v.is_finite()) {
                return Err(DenseQpError::NonFinite { what, index });
            }
        }
        for (what, data) in [
            ("lo", qp.lo),
            ("hi", qp.hi),
            ("xlo", qp.xlo),
            ("xhi", qp.xhi),
        ] {
            if let Some(index) = data.iter().position(|v| v.is_nan()) {
                return Err(DenseQpError::NanBound { what, index });
            }
        }
        if let Some(index) = (0..m).find(|&i| qp.lo[i] > qp.hi[i]) {
            return Err(DenseQpError::InvertedBounds { what: "row", index });
        }
        if let Some(index) = (0..n).find(|&i| qp.xlo[i] > qp.xhi[i]) {
            return Err(DenseQpError::InvertedBounds { what: "box", index });
        }
        let t = settings.feasibility_tolerance;
        if !(t.is_finite() && t >= 0.0) {
            return Err(DenseQpError::InvalidSettings);
        }
        Ok(())
    }

    /// Cholesky `H = L L^T` (lower triangle of `H`), then the unconstrained
    /// minimiser `x_unc = -L^{-T} L^{-1} g` and the dependency tolerance.
    fn factorize(&mut self, qp: &DenseQp<'_>) -> Result<(), DenseQpError> {
        let n = qp.n;
        let l = &mut self.l[..n * n];
        for jc in 0..n {
            l[jc + jc * n..(jc + 1) * n].copy_from_slice(&qp.h[jc + jc * n..(jc + 1) * n]);
        }
        cholesky(l, n, PIVOT_TOL).map_err(|column| DenseQpError::NotPositiveDefinite { column })?;
        let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
        for i in 0..n {
            dmin = dmin.min(l[i + i * n]);
            dmax = dmax.max(l[i + i * n]);
        }
        let kappa = if n > 0 { dmax / dmin } else { 1.0 };
        self.dep_tol = DEPENDENCY_TOL_MIN.max(DEPENDENCY_TOL_FACTOR * f64::EPSILON * kappa);

        // x_unc = -L^{-T} (L^{-1} g)
        let xu = &mut self.x_unc[..n];
        xu.copy_from_slice(qp.g);
        for k in 0..n {
            xu[k] /= l[k + k * n];
            let (head, tail) = xu.split_at_mut(k + 1);
            axpy(-head[k], &l[k + 1 + k * n..(k + 1) * n], tail);
        }
        for i in (0..n).rev() {
            let s = xu[i] - dot(&l[i + 1 + i * n..(i + 1) * n], &xu[i + 1..]);
            xu[i] = s / l[i + i * n];
        }
        for v in xu.iter_mut() {
            *v = -*v;
        }
        Ok(())
    }

    /// `||c_i||_2` for every general row.
    fn compute_row_norms(&mut self, qp: &DenseQp<'_>) {
        let (n, m) = (qp.n, qp.m);
        let norms = &mut self.row_norm[..m];
        norms.fill(0.0);
        for jc in 0..n {
            let col = &qp.c[jc * m..(jc + 1) * m];
            for (s, &v) in norms.iter_mut().zip(col) {
                *s += v * v;
            }
        }
        for s in norms.iter_mut() {
            *s = s.sqrt();
        }
    }

    /// Empty working set: `q = 0`, `x = x_unc` (`J` is formed lazily).
    fn init_cold(&mut self, x: &mut [f64]) {
        // J = L^{-T} is formed only when the first constraint is added
        // (`ensure_j`): an unconstrained optimum needs no more than x_unc.
        self.j_ready = false;
        self.q = 0;
        self.in_ws[..self.n + self.m].fill(false);
        x.copy_from_slice(&self.x_unc[..self.n]);
        self.unpin();
    }

    /// Forms `J = L^{-T}` for the empty working set, if not done yet.
    fn ensure_j(&mut self) {
        if self.j_ready {
            return;
        }
        debug_assert_eq!(self.q, 0, "J is formed before any constraint is added");
        let n = self.n;
        let l = &self.l[..n * n];
        // Y = L^{-1} column by column (forward substitution in axpy form, so
        // the dependency chains stay short), stored in the R buffer, which
        // holds no data while the working set is empty.
        let y = &mut self.r[..n * n];
        y.fill(0.0);
        for k in 0..n {
            let col = &mut y[k * n..(k + 1) * n];
            col[k] = 1.0;
            for t in k..n {
                let yt = col[t] / l[t + t * n];
                col[t] = yt;
                if yt != 0.0 {
                    axpy(-yt, &l[t + 1 + t * n..(t + 1) * n], &mut col[t + 1..]);
                }
            }
        }
        // J = Y^T = L^{-T} (upper triangular).
        let j = &mut self.j[..n * n];
        for k in 0..n {
            for i in 0..n {
                j[i + k * n] = y[k + i * n];
            }
        }
        self.j_ready = true;
    }

    /// Bound `b` of constraint `p` on side `s` (`+1` lower, `-1` upper).
    fn bound(qp: &DenseQp<'_>, p: usize, s: f64) -> f64 {
        let m = qp.m;
        match (p < m, s > 0.0) {
            (true, true) => qp.lo[p],
            (true, false) => qp.hi[p],
            (false, true) => qp.xlo[p - m],
            (false, false) => qp.xhi[p - m],
        }
    }

    /// Whether constraint `p` is an equality (`lo == hi` or `xlo == xhi`).
    fn is_equality(qp: &DenseQp<'_>, p: usize) -> bool {
        let m = qp.m;
        if p < m {
            qp.lo[p] == qp.hi[p]
        } else {
            qp.xlo[p - m] == qp.xhi[p - m]
        }
    }

    /// Absolute feasibility tolerance of constraint `p` with bound `b` at a
    /// point of norm `xnorm`: `tol * (|b| + ||c_p|| * xnorm)`.
    fn abs_tol(&self, p: usize, b: f64, tol: f64, xnorm: f64) -> f64 {
        let norm = if p < self.m { self.row_norm[p] } else { 1.0 };
        tol * (b.abs() + norm * xnorm)
    }

    /// The rounding level of a constraint `p` that the working set pins
    /// (see [`Self::dual_loop`]), with bound `b` at a point of norm `xnorm`:
    /// `PINNED_TOL * (|b| + ||c_p|| * max(xnorm, ||x_unc||))`. The iterates
    /// are `x_unc` plus steps, so their rounding errors scale with the larger
    /// norm.
    fn pinned_tol(&self, p: usize, b: f64, xnorm: f64) -> f64 {
        self.abs_tol(p, b, PINNED_TOL, xnorm.max(self.x_scale))
    }

    /// Stores `n_p = s c_p` densely when `p` is a general row.
    fn load_normal(&mut self, qp: &DenseQp<'_>, p: usize, s: f64) {
        let (n, m) = (qp.n, qp.m);
        if p < m {
            for jc in 0..n {
                self.np[jc] = s * qp.c[p + jc * m];
            }
        }
    }

    /// `n_p^T v` for constraint `p` on side `s` (uses `np` for general rows).
    fn normal_dot(&self, p: usize, s: f64, v: &[f64]) -> f64 {
        if p < self.m {
            dot(&self.np[..self.n], v)
        } else {
            s * v[p - self.m]
        }
    }

    /// Slack `s_p(x) = n_p^T x - b_p` (negative when violated).
    fn slack(&self, qp: &DenseQp<'_>, p: usize, s: f64, x: &[f64]) -> f64 {
        self.normal_dot(p, s, x) - s * Self::bound(qp, p, s)
    }

    /// Step 2(a) of the paper: `d = J^T n_p`, `z = J_2 d_2`, `r = R^{-1} d_1`.
    fn directions(&mut self, p: usize, s: f64) -> Directions {
        self.ensure_j();
        let (n, q) = (self.n, self.q);
        let j = &self.j[..n * n];
        let d = &mut self.d[..n];
        if p < self.m {
            let np = &self.np[..n];
            for (k, dk) in d.iter_mut().enumerate() {
                *dk = dot(&j[k * n..(k + 1) * n], np);
            }
        } else {
            // Box row: J^T (s e_i) is s times row i of J.
            let i = p - self.m;
            for (k, dk) in d.iter_mut().enumerate() {
                *dk = s * j[i + k * n];
            }
        }
        // z = J_2 d_2 (columns q..n of J).
        let z = &mut self.z[..n];
        z.fill(0.0);
        for k in q..n {
            axpy(d[k], &j[k * n..(k + 1) * n], z);
        }
        // r = R^{-1} d_1 by column-oriented back substitution.
        let r = &self.r;
        let rv = &mut self.rv[..q];
        rv.copy_from_slice(&d[..q]);
        for i in (0..q).rev() {
            rv[i] /= r[i + i * n];
            let (head, tail) = rv.split_at_mut(i);
            axpy(-tail[0], &r[i * n..i * n + i], head);
        }
        let d2sq: f64 = d[q..].iter().map(|v| v * v).sum();
        let dsq: f64 = d2sq + d[..q].iter().map(|v| v * v).sum::<f64>();
        let tol = self.dep_tol;
        Directions {
            d2sq,
            dependent: d2sq.is_nan() || d2sq <= tol * tol * dsq,
        }
    }

    /// Step 2(b): partial step length `t_1 = min u_j / r_j` over the
    /// inequality members with `r_j > 0`, and the blocking member `l`.
    fn dual_step_length(&self) -> (f64, usize) {
        let mut t1 = f64::INFINITY;
        let mut blocking = 0;
        for k in 0..self.q {
            let rk = self.rv[k];
            if !self.ws_eq[k] && rk > 0.0 {
                let t = self.u[k] / rk;
                if t < t1 {
                    t1 = t;
                    blocking = k;
                }
            }
        }
        (t1.max(0.0), blocking)
    }

    /// Dual update `u <- u - t r` (inequality multipliers kept `>= 0`).
    fn dual_update(&mut self, t: f64) {
        for k in 0..self.q {
            let v = self.u[k] - t * self.rv[k];
            self.u[k] = if self.ws_eq[k] { v } else { v.max(0.0) };
        }
    }

    /// Primal update `x <- x + t z`.
    fn primal_update(&mut self, t: f64, x: &mut [f64]) {
        axpy(t, &self.z[..self.n], x);
        self.unpin();
    }

    /// Clears the pinned flags: a constraint is set aside as pinned only at
    /// the point where it was found (see [`PINNED_TOL`]); once `x` moves it
    /// is a candidate again.
    fn unpin(&mut self) {
        if self.any_pinned {
            self.pinned[..self.n + self.m].fill(false);
            self.any_pinned = false;
        }
    }

    /// Adds constraint `p` (side `s`, multiplier `up`) to the working set,
    /// using `d = J^T n_p` from [`directions`](Self::directions): Givens
    /// rotations zero `d_{q+1..n}` (applied to the columns of `J`), and `d_1`
    /// becomes the new last column of `R`.
    fn add_constraint(&mut self, p: usize, s: f64, up: f64, eq: bool) {
        let (n, q) = (self.n, self.q);
        for k in (q + 1..n).rev() {
            let (a, b) = (self.d[k - 1], self.d[k]);
            if b == 0.0 {
                continue;
            }
            let (c, sn, h) = givens(a, b);
            self.d[k - 1] = h;
            self.d[k] = 0.0;
            rotate_columns(&mut self.j[..n * n], n, k - 1, c, sn);
        }
        for i in 0..=q {
            self.r[i + q * n] = self.d[i];
        }
        self.ws_con[q] = p;
        self.ws_sign[q] = s;
        self.ws_eq[q] = eq;
        self.u[q] = up;
        self.in_ws[p] = true;
        self.q = q + 1;
    }

    /// Drops working-set member `l`: deletes column `l` of `R`, then restores
    /// the triangular form of the Hessenberg remainder with Givens rotations
    /// on rows `k, k+1` of `R`, applied to columns `k, k+1` of `J`.
    fn drop_constraint(&mut self, l: usize) {
        let (n, q) = (self.n, self.q);
        self.in_ws[self.ws_con[l]] = false;
        for k in l + 1..q {
            for i in 0..=k {
                self.r[i + (k - 1) * n] = self.r[i + k * n];
            }
            self.ws_con[k - 1] = self.ws_con[k];
            self.ws_sign[k - 1] = self.ws_sign[k];
            self.ws_eq[k - 1] = self.ws_eq[k];
            self.u[k - 1] = self.u[k];
        }
        let qn = q - 1;
        for k in l..qn {
            let (a, b) = (self.r[k + k * n], self.r[k + 1 + k * n]);
            if b == 0.0 {
                continue;
            }
            let (c, sn, h) = givens(a, b);
            self.r[k + k * n] = h;
            self.r[k + 1 + k * n] = 0.0;
            for col in k + 1..qn {
                let (ra, rb) = (self.r[k + col * n], self.r[k + 1 + col * n]);
                self.r[k + col * n] = c * ra + sn * rb;
                self.r[k + 1 + col * n] = -sn * ra + c * rb;
            }
            rotate_columns(&mut self.j[..n * n], n, k, c, sn);
        }
        self.q = qn;
    }

    /// Adds all equality rows and fixed variables with full (signed) steps.
    /// Returns a status when the equalities are inconsistent or the
    /// iteration cap is reached.
    fn add_equalities(
        &mut self,
        qp: &DenseQp<'_>,
        tol: f64,
        limit: usize,
        x: &mut [f64],
        iterations: &mut usize,
    ) -> Option<DenseQpStatus> {
        for p in 0..qp.m + qp.n {
            if !Self::is_equality(qp, p) {
                continue;
            }
            if *iterations >= limit {
                return Some(DenseQpStatus::IterationLimit);
            }
            *iterations += 1;
            self.load_normal(qp, p, 1.0);
            let dir = self.directions(p, 1.0);
            let slack = self.slack(qp, p, 1.0, x);
            if dir.dependent {
                let atol = self.abs_tol(p, Self::bound(qp, p, 1.0), tol, norm2(x));
                if slack.abs() <= atol {
                    continue; // redundant but consistent: leave it out
                }
                return Some(DenseQpStatus::Infeasible);
            }
            // Only equalities are in the working set: no sign restriction.
            let t = -slack / dir.d2sq;
            self.primal_update(t, x);
            self.dual_update(t);
            self.add_constraint(p, 1.0, t, true);
        }
        None
    }

    /// Re-adds the previous working set (inequalities only, after the
    /// equality phase), recomputes the primal-dual pair for it and drops
    /// members with negative multipliers until the pair is dual feasible.
    /// Returns `false` when a cold start is needed.
    fn seed_warm(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        if self.prev_n != qp.n || self.prev_m != qp.m {
            return false;
        }
        // `directions` forms J when the first constraint is re-added.
        let mut added = 0;
        for k in 0..self.prev_len {
            let (p, s) = (self.prev_con[k], self.prev_sign[k]);
            if self.q >= qp.n {
                break;
            }
            if p >= qp.m + qp.n || self.in_ws[p] || Self::is_equality(qp, p) {
                continue;
            }
            if !Self::bound(qp, p, s).is_finite() {
                continue;
            }
            self.load_normal(qp, p, s);
            if self.directions(p, s).dependent {
                continue;
            }
            self.add_constraint(p, s, 0.0, false);
            added += 1;
        }
        if added == 0 {
            return true;
        }
        loop {
            if !self.solve_working_set(qp, x) {
                return false;
            }
            // Drop the most negative inequality multiplier, if any.
            let mut worst = None;
            let mut worst_u = 0.0;
            for k in 0..self.q {
                if !self.ws_eq[k] && self.u[k] < worst_u {
                    worst_u = self.u[k];
                    worst = Some(k);
                }
            }
            match worst {
                Some(k) => self.drop_constraint(k),
                None => return true,
            }
        }
    }

    /// Minimiser of the objective on `{ n_k^T x = b_k, k in A }` and its
    /// multipliers, from the factors: with `w = R^{-T} (b_A - N^T x_unc)`,
    /// `x = x_unc + J_1 w` and `u = R^{-1} w`. Returns `false` if not finite.
    fn solve_working_set(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        let (n, m, q) = (qp.n, qp.m, self.q);
        for k in 0..q {
            let (p, s) = (self.ws_con[k], self.ws_sign[k]);
            let nx = if p < m {
                let mut acc = 0.0;
                for jc in 0..n {
                    acc += qp.c[p + jc * m] * self.x_unc[jc];
                }
                s * acc
            } else {
                s * self.x_unc[p - m]
            };
            self.w[k] = s * Self::bound(qp, p, s) - nx;
        }
        // Forward substitution with R^T (lower triangular).
        for i in 0..q {
            let mut acc = self.w[i];
            for k in 0..i {
                acc -= self.r[k + i * n] * self.w[k];
            }
            self.w[i] = acc / self.r[i + i * n];
        }
        x.copy_from_slice(&self.x_unc[..n]);
        for k in 0..q {
            axpy(self.w[k], &self.j[k * n..(k + 1) * n], x);
        }
        // Back substitution u = R^{-1} w.
        for i in (0..q).rev() {
            let mut acc = self.w[i];
            for k in i + 1..q {
                acc -= self.r[i + k * n] * self.u[k];
            }
            self.u[i] = acc / self.r[i + i * n];
        }
        x.iter().all(|v| v.is_finite()) && self.u[..q].iter().all(|v| v.is_finite())
    }

    /// Step 1: the most violated constraint outside the working set (largest
    /// violation divided by the row norm), with its violated side `s`.
    fn most_violated(&mut self, qp: &DenseQp<'_>, tol: f64, x: &[f64]) -> Option<(usize, f64)> {
        let (n, m) = (qp.n, qp.m);
        let xnorm = norm2(x);
        let cx = &mut self.cx[..m];
        cx.fill(0.0);
        for jc in 0..n {
            axpy(x[jc], &qp.c[jc * m..(jc + 1) * m], cx);
        }
        let mut best: Option<(usize, f64)> = None;
        let mut best_score = 0.0;
        for p in 0..m + n {
            if self.in_ws[p] || self.skipped[p] || self.pinned[p] {
                continue;
            }
            let (v, lo, hi, norm) = if p < m {
                (self.cx[p], qp.lo[p], qp.hi[p], self.row_norm[p])
            } else {
                (x[p - m], qp.xlo[p - m], qp.xhi[p - m], 1.0)
            };
            let (viol, s, b) = if v < lo {
                (lo - v, 1.0, lo)
            } else if v > hi {
                (v - hi, -1.0, hi)
            } else {
                continue;
            };
            if viol <= self.abs_tol(p, b, tol, xnorm) {
                continue;
            }
            let score = if norm > 0.0 {
                viol / norm
            } else {
                f64::INFINITY
            };
            if best.is_none() || score > best_score {
                best = Some((p, s));
                best_score = score;
            }
        }
        best
    }

    /// Main loop (steps 1–3 of the paper) from a dual feasible working set.
    fn dual_loop(
        &mut self,
        qp: &DenseQp<'_>,
        tol: f64,
        limit: usize,
        x: &mut [f64],
        iterations: &mut usize,
    ) -> LoopEnd {
        loop {
            // Step 1: choose a violated constraint p; none left means optimal.
            let Some((p, s)) = self.most_violated(qp, tol, x) else {
                return LoopEnd::Done(DenseQpStatus::Optimal);
            };
            self.load_normal(qp, p, s);
            let eq = Self::is_equality(qp, p);
            let mut up = 0.0; // multiplier u_p of the constraint being added
            loop {
                if *iterations >= limit {
                    return LoopEnd::Done(DenseQpStatus::IterationLimit);
                }
                *iterations += 1;
                // Step 2(a): step directions.
                let dir = self.directions(p, s);
                if dir.dependent && up == 0.0 {
                    // p's normal lies in the span of the working set's: the
                    // set pins p already, and a violation at the rounding
                    // level is rounding (see PINNED_TOL). Set p aside before
                    // any step for it.
                    let viol = -self.slack(qp, p, s, x);
                    let b = Self::bound(qp, p, s);
                    if viol <= self.pinned_tol(p, b, norm2(x)) {
                        self.pinned[p] = true;
                        self.any_pinned = true;
                        break;
                    }
                }
                // Step 2(b): partial (dual) and full (primal) step lengths.
                let (t1, blocking) = self.dual_step_length();
                let t2 = if dir.dependent {
                    f64::INFINITY
                } else {
                    (-self.slack(qp, p, s, x) / dir.d2sq).max(0.0)
                };
                if !t2.is_finite() && !t1.is_finite() {
                    // z = 0 and no constraint can be dropped: infeasible,
                    // unless p is violated only at the level of rounding
                    // errors of this problem's own scale (a degenerate
                    // vertex, e.g. two rows pinning x to a zero-width slab):
                    // then p is set aside as satisfied and the solve starts
                    // over.
                    let viol = -self.slack(qp, p, s, x);
                    let b = Self::bound(qp, p, s);
                    if viol <= self.abs_tol(p, b, tol, norm2(x).max(self.x_scale)) {
                        self.skipped[p] = true;
                        return LoopEnd::Restart;
                    }
                    return LoopEnd::Done(DenseQpStatus::Infeasible);
                }
                if t2 <= t1 {
                    // Step 2(c), full step: x += t2 z, u += t2 (-r, 1), add p.
                    self.primal_update(t2, x);
                    self.dual_update(t2);
                    self.add_constraint(p, s, up + t2, eq);
                    break;
                }
                // Partial step (or pure dual step when z = 0), drop the blocker.
                if t2.is_finite() {
                    self.primal_update(t1, x);
                }
                self.dual_update(t1);
                up += t1;
                self.drop_constraint(blocking);
            }
        }
    }

    /// Fills the reported active set and multipliers, saves the working set
    /// for the next warm start.
    fn finish(&mut self, qp: &DenseQp<'_>) {
        let nc = qp.n + qp.m;
        self.active[..nc].fill(0);
        self.mult[..nc].fill(0.0);
        for k in 0..self.q {
            let p = self.ws_con[k];
            let lambda = self.ws_sign[k] * self.u[k];
            self.mult[p] = lambda;
            let lower = if self.ws_eq[k] {
                lambda >= 0.0
            } else {
                self.ws_sign[k] > 0.0
            };
            self.active[p] = if lower { -1 } else { 1 };
            self.prev_con[k] = p;
            self.prev_sign[k] = if lower { 1.0 } else { -1.0 };
        }
        self.prev_len = self.q;
        self.prev_n = qp.n;
        self.prev_m = qp.m;
    }
}

/// How the main loop ended.
enum LoopEnd {
    /// With a final status.
    Done(DenseQpStatus),
    /// A degenerate constraint was set aside; solve again without it.
    Restart,
}

/// Whether some bound can never be met (`lo = +inf` or `hi = -inf`).
fn has_unreachable_bound(qp: &DenseQp<'_>) -> bool {
    let bad_lo = |v: &f64| *v == f64::INFINITY;
    let bad_hi = |v: &f64| *v == f64::NEG_INFINITY;
    qp.lo.iter().any(bad_lo)
        || qp.xlo.iter().any(bad_lo)
        || qp.hi.iter().any(bad_hi)
        || qp.xhi.iter().any(bad_hi)
}

/// `1/2 x^T H x + g^T x`.
fn objective(qp: &DenseQp<'_>, x: &[f64]) -> f64 {
    let n = qp.n;
    let mut quad = 0.0;
    for jc in 0..n {
        quad += x[jc] * dot(&qp.h[jc * n..(jc + 1) * n], x);
    }
    0.5 * quad + dot(qp.g, x)
}

/// Givens rotation `(c, s, h)` with `c a + s b = h`, `-s a + c b = 0`.
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    let mut h = (a * a + b * b).sqrt();
    if !(h.is_normal() && h.is_finite()) {
        h = a.hypot(b); // over- or underflow of the squares
    }
    if h == 0.0 {
        (1.0, 0.0, 0.0)
    } else {
        (a / h, b / h, h)
    }
}

/// Rotates columns `k` and `k + 1` of the `n x n` matrix `a`:
/// `a_k <- c a_k + s a_{k+1}`, `a_{k+1} <- -s a_k + c a_{k+1}`.
fn rotate_columns(a: &mut [f64], n: usize, k: usize, c: f64, s: f64) {
    let (left, right) = a.split_at_mut((k + 1) * n);
    let ca = &mut left[k * n..];
    let cb = &mut right[..n];
    for (va, vb) in ca.iter_mut().zip(cb.iter_mut()) {
        let (pa, pb) = (*va, *vb);
        *va = c * pa + s * pb;
        *vb = -s * pa + c * pb;
    }
}

#[cfg(test)]
mod tests {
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
