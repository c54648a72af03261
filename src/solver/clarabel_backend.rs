//! The Clarabel interior-point backend.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};

use super::SolveError;
use super::qp::{DenseQp, QpBackend, QpOutcome, QpStatus};

/// Settings of the Clarabel backend; build them with
/// `ClarabelSettings::default()` and the `with_*` setters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct ClarabelSettings {
    /// Iteration cap per inner QP. Default 100.
    pub max_iterations: u32,
    /// Absolute and relative duality-gap tolerance. Default 1e-10, a tenth
    /// of the hierarchy's hard-row tolerance, so that the hard-row check
    /// seldom has to polish a solution.
    pub tolerance_gap: f64,
    /// Feasibility tolerance. Default 1e-10 (as above).
    pub tolerance_feasibility: f64,
    /// Bounds at or beyond `±infinite_bound` count as infinite (no row).
    /// Default 1e20, Clarabel's own threshold.
    pub infinite_bound: f64,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tolerance_gap: 1e-10,
            tolerance_feasibility: 1e-10,
            infinite_bound: 1e20,
        }
    }
}

impl ClarabelSettings {
    /// Sets [`Self::max_iterations`].
    pub fn with_max_iterations(mut self, max_iterations: u32) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Sets [`Self::tolerance_gap`].
    pub fn with_tolerance_gap(mut self, tolerance_gap: f64) -> Self {
        self.tolerance_gap = tolerance_gap;
        self
    }

    /// Sets [`Self::tolerance_feasibility`].
    pub fn with_tolerance_feasibility(mut self, tolerance_feasibility: f64) -> Self {
        self.tolerance_feasibility = tolerance_feasibility;
        self
    }

    /// Sets [`Self::infinite_bound`].
    pub fn with_infinite_bound(mut self, infinite_bound: f64) -> Self {
        self.infinite_bound = infinite_bound;
        self
    }

    /// Checks every field, and that Clarabel accepts the settings built
    /// from them.
    ///
    /// # Errors
    /// [`SolveError::InvalidSettings`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), SolveError> {
        self.to_clarabel().map(|_| ())
    }

    /// Clarabel's own settings, checked.
    fn to_clarabel(self) -> Result<DefaultSettings<f64>, SolveError> {
        let invalid = |field, reason| Err(SolveError::InvalidSettings { field, reason });
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if self.max_iterations == 0 {
            return invalid("backend.max_iterations", "must be > 0");
        }
        if !positive(self.tolerance_gap) {
            return invalid("backend.tolerance_gap", "must be finite and > 0");
        }
        if !positive(self.tolerance_feasibility) {
            return invalid("backend.tolerance_feasibility", "must be finite and > 0");
        }
        if !positive(self.infinite_bound) {
            return invalid("backend.infinite_bound", "must be finite and > 0");
        }
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(self.max_iterations)
            .tol_gap_abs(self.tolerance_gap)
            .tol_gap_rel(self.tolerance_gap)
            .tol_feas(self.tolerance_feasibility)
            // Clarabel regularises its KKT matrix (1e-8 on the diagonal) and
            // removes the bias by iterative refinement, which by default also
            // stops once the residual is below 1e-12 absolute. A level's
            // objective is scaled, so its right-hand sides can be small
            // enough that this stops refinement early; only the relative
            // criterion (1e-13) is kept.
            .iterative_refinement_abstol(0.0)
            .build()
            .map_err(|_| SolveError::InvalidSettings {
                field: "backend",
                reason: "Clarabel refused the settings",
            })
    }
}

/// One prepared Clarabel problem: a dense pattern over the rows whose
/// bound is finite, refilled each tick.
struct Slot {
    n: usize,
    m: usize,
    /// For each of the `2m + 2n` one-sided rows (`+C`, `-C`, `+I`, `-I`):
    /// whether its bound is finite, i.e. whether the row is in the solver.
    rows: Vec<bool>,
    /// Scratch for the pattern of the current problem.
    scratch: Vec<bool>,
    solver: Option<DefaultSolver<f64>>,
    p_values: Vec<f64>,
    q: Vec<f64>,
    a_values: Vec<f64>,
    b: Vec<f64>,
    /// The rows at a bound in the last solution, read off the duals (the
    /// layout of [`QpBackend::working_set`]), and whether it is valid.
    working: Vec<i8>,
    working_valid: bool,
    duals: Vec<f64>,
}

impl std::fmt::Debug for Slot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slot")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("rows", &self.rows.iter().filter(|r| **r).count())
            .finish_non_exhaustive()
    }
}

/// Clarabel (interior point) for the inner QPs: general and robust; the
/// oracle the faster backends are tested against.
///
/// Each slot keeps one `DefaultSolver` and refills it with
/// `update_P/q/A/b` every tick. The rows are `C x <= hi`, `-C x <= -lo`,
/// `x <= xhi`, `-x <= -xlo` in the nonnegative cone, restricted to the sides
/// whose bound is finite (an infinite bound is no row at all: passing it as a
/// huge number stalls the interior point method). The solver is rebuilt,
/// allocating, only when that set of finite sides or the problem's size
/// changes between ticks.
pub(crate) struct ClarabelBackend {
    settings: ClarabelSettings,
    /// Clarabel's settings, built and checked once; cloned only when a slot
    /// is (re)built.
    clarabel: DefaultSettings<f64>,
    slots: Vec<Option<Slot>>,
}

impl std::fmt::Debug for ClarabelBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelBackend")
            .field("settings", &self.settings)
            .field("slots", &self.slots)
            .finish_non_exhaustive()
    }
}

impl ClarabelBackend {
    /// A backend with the given settings.
    ///
    /// # Errors
    /// [`SolveError::InvalidSettings`] (see [`ClarabelSettings::validate`]).
    pub(crate) fn new(settings: ClarabelSettings) -> Result<Self, SolveError> {
        Ok(Self {
            settings,
            clarabel: settings.to_clarabel()?,
            slots: Vec::new(),
        })
    }
}

/// Upper-triangular dense pattern of an `n x n` matrix in CSC.
fn dense_upper(n: usize) -> CscMatrix<f64> {
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    for j in 0..n {
        rowval.extend(0..=j);
        colptr.push(rowval.len());
    }
    let nnz = rowval.len();
    CscMatrix::new(n, n, colptr, rowval, vec![1.0; nnz])
}

/// The row matrix over the rows flagged in `rows` (dense in the `C` part).
fn row_pattern(n: usize, m: usize, rows: &[bool]) -> CscMatrix<f64> {
    // Position of each kept row in the solver's row list.
    let mut index = vec![usize::MAX; rows.len()];
    let mut count = 0;
    for (k, keep) in rows.iter().enumerate() {
        if *keep {
            index[k] = count;
            count += 1;
        }
    }
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    for j in 0..n {
        rowval.extend((0..2 * m).filter(|&k| rows[k]).map(|k| index[k]));
        for k in [2 * m + j, 2 * m + n + j] {
            if rows[k] {
                rowval.push(index[k]);
            }
        }
        colptr.push(rowval.len());
    }
    let nnz = rowval.len();
    CscMatrix::new(count, n, colptr, rowval, vec![1.0; nnz])
}

/// The bound of one-sided row `k` of `qp` (`+inf` when there is none).
fn row_bound(qp: &DenseQp<'_>, k: usize) -> f64 {
    let (n, m) = (qp.n, qp.m);
    if k < m {
        qp.hi[k]
    } else if k < 2 * m {
        -qp.lo[k - m]
    } else if k < 2 * m + n {
        qp.xhi[k - 2 * m]
    } else {
        -qp.xlo[k - 2 * m - n]
    }
}

impl Slot {
    fn new(n: usize, m: usize) -> Self {
        Slot {
            n,
            m,
            // Until the first problem shows which bounds are finite: the
            // lower and upper bound of every general row.
            rows: (0..2 * m + 2 * n).map(|k| k < 2 * m).collect(),
            scratch: vec![false; 2 * m + 2 * n],
            solver: None,
            p_values: Vec::new(),
            q: vec![0.0; n],
            a_values: Vec::new(),
            b: Vec::new(),
            working: vec![0; m + n],
            working_valid: false,
            duals: vec![0.0; m + n],
        }
    }

    fn build(&mut self, settings: DefaultSettings<f64>) {
        let (n, m) = (self.n, self.m);
        let p = dense_upper(n);
        let a = row_pattern(n, m, &self.rows);
        let count = a.m;
        self.b = vec![1.0; count];
        self.p_values = p.nzval.clone();
        self.a_values = a.nzval.clone();
        let cones = [NonnegativeConeT(count)];
        let cones: &[_] = if count > 0 { &cones } else { &[] };
        self.solver = DefaultSolver::new(&p, &self.q, &a, &self.b, cones, settings).ok();
    }
}

/// The working set of a solution (the layout of
/// [`QpBackend::working_set`]): a one-sided row is at its bound when its
/// dual `z` exceeds its slack `s` (strict complementarity, which an
/// interior point approaches from both sides); of the two sides of an
/// equality, the one with the larger dual. `dual` is scratch (`m + n`).
fn read_working_set(
    rows: &[bool],
    (n, m): (usize, usize),
    (s, z): (&[f64], &[f64]),
    dual: &mut [f64],
    out: &mut [i8],
) {
    out.fill(0);
    dual.fill(0.0);
    for (i, k) in (0..2 * m + 2 * n).filter(|&k| rows[k]).enumerate() {
        let (entry, side) = if k < m {
            (k, 1)
        } else if k < 2 * m {
            (k - m, -1)
        } else if k < 2 * m + n {
            (k - m, 1)
        } else {
            (k - m - n, -1)
        };
        if z[i] > s[i] && z[i] > dual[entry] {
            out[entry] = side;
            dual[entry] = z[i];
        }
    }
}

impl QpBackend for ClarabelBackend {
    fn prepare(&mut self, slot: usize, n: usize, m: usize) {
        if self.slots.len() <= slot {
            self.slots.resize_with(slot + 1, || None);
        }
        let mut s = Slot::new(n, m);
        s.build(self.clarabel.clone());
        self.slots[slot] = Some(s);
    }

    fn solve(&mut self, slot: usize, qp: &DenseQp<'_>, x: &mut [f64]) -> QpOutcome {
        let big = self.settings.infinite_bound;
        let failed = QpOutcome {
            status: QpStatus::NumericalError,
            iterations: 0,
        };
        let Some(Some(s)) = self.slots.get_mut(slot) else {
            return failed;
        };
        let (n, m) = (qp.n, qp.m);
        if n != s.n || m != s.m {
            // A new shape (e.g. a level's nullspace shrank): start the slot
            // over, allocating.
            *s = Slot::new(n, m);
        }
        for k in 0..2 * m + 2 * n {
            s.scratch[k] = row_bound(qp, k) < big;
        }
        if s.scratch != s.rows || s.solver.is_none() {
            s.rows.copy_from_slice(&s.scratch);
            s.build(self.clarabel.clone());
        }
        let Some(solver) = s.solver.as_mut() else {
            return failed;
        };
        let mut k = 0;
        for j in 0..n {
            for i in 0..=j {
                s.p_values[k] = qp.h[i + j * n];
                k += 1;
            }
        }
        s.q.copy_from_slice(qp.g);
        let mut k = 0;
        for j in 0..n {
            for i in 0..2 * m {
                if s.rows[i] {
                    let c = qp.c[i % m + j * m];
                    s.a_values[k] = if i < m { c } else { -c };
                    k += 1;
                }
            }
            for (row, sign) in [(2 * m + j, 1.0), (2 * m + n + j, -1.0)] {
                if s.rows[row] {
                    s.a_values[k] = sign;
                    k += 1;
                }
            }
        }
        let mut r = 0;
        for row in 0..2 * m + 2 * n {
            if s.rows[row] {
                s.b[r] = row_bound(qp, row);
                r += 1;
            }
        }
        let updated = solver.update_P(&s.p_values).is_ok()
            && solver.update_q(&s.q).is_ok()
            && solver.update_A(&s.a_values).is_ok()
            && solver.update_b(&s.b).is_ok();
        if !updated {
            return failed;
        }
        solver.solve();
        let solution = &solver.solution;
        let status = match solution.status {
            SolverStatus::Solved => QpStatus::Optimal,
            SolverStatus::AlmostSolved => QpStatus::ReducedAccuracy,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::IterationLimit,
            _ => QpStatus::NumericalError,
        };
        s.working_valid = matches!(status, QpStatus::Optimal | QpStatus::ReducedAccuracy)
            && solution.s.len() == solution.z.len();
        if s.working_valid {
            read_working_set(
                &s.rows,
                (n, m),
                (&solution.s, &solution.z),
                &mut s.duals,
                &mut s.working,
            );
        }
        let finite = solution.x.iter().all(|v| v.is_finite());
        if finite && solution.x.len() == n {
            x.copy_from_slice(&solution.x);
        } else {
            x.fill(0.0);
        }
        QpOutcome {
            status: if finite {
                status
            } else {
                QpStatus::NumericalError
            },
            iterations: solution.iterations,
        }
    }

    fn working_set(&self, slot: usize) -> Option<&[i8]> {
        let s = self.slots.get(slot)?.as_ref()?;
        s.working_valid.then_some(&s.working[..])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_documented_values() {
        let c = ClarabelSettings::default();
        assert_eq!(
            (
                c.max_iterations,
                c.tolerance_gap,
                c.tolerance_feasibility,
                c.infinite_bound
            ),
            (100, 1e-10, 1e-10, 1e20)
        );
        assert_eq!(c.validate(), Ok(()));
    }

    #[test]
    fn the_working_set_is_read_off_the_duals() {
        // m = 1 general row (both sides finite), n = 2 variables with only an
        // upper bound on x_1: one-sided rows +C, -C, +I_1.
        let rows = [true, true, false, true, false, false];
        // Slacks and duals per kept row: -C is at its bound, +I_1 too.
        let (s, z) = ([1.0, 1e-9, 1e-10], [1e-9, 2.0, 0.5]);
        let mut out = [0i8; 3];
        let mut dual = [0.0; 3];
        read_working_set(&rows, (2, 1), (&s, &z), &mut dual, &mut out);
        assert_eq!(out, [-1, 0, 1]);
    }
}
