//! The Clarabel interior-point backend.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};

use super::qp::{DenseQp, QpBackend, QpOutcome, QpStatus};

/// Settings of the Clarabel backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClarabelSettings {
    /// Iteration cap per inner QP. Default 100.
    pub max_iterations: u32,
    /// Absolute and relative duality-gap tolerance. Default 1e-9.
    pub tolerance_gap: f64,
    /// Feasibility tolerance. Default 1e-9.
    pub tolerance_feasibility: f64,
    /// Bounds beyond `±infinite_bound` are clamped to it (Clarabel's
    /// presolve would otherwise drop such rows and change the problem's
    /// structure, which forbids refilling the solver). Default 1e6, far above
    /// any joint velocity \[rad/s\] or task rate this crate produces.
    pub infinite_bound: f64,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tolerance_gap: 1e-9,
            tolerance_feasibility: 1e-9,
            infinite_bound: 1e6,
        }
    }
}

/// One prepared Clarabel problem: dense sparsity patterns, refilled each tick.
struct Slot {
    n: usize,
    m: usize,
    solver: DefaultSolver<f64>,
    p_values: Vec<f64>,
    q: Vec<f64>,
    a_values: Vec<f64>,
    b: Vec<f64>,
}

impl std::fmt::Debug for Slot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slot")
            .field("n", &self.n)
            .field("m", &self.m)
            .finish_non_exhaustive()
    }
}

/// Clarabel (interior point) for the inner QPs: general and robust; the
/// oracle the faster backends are tested against.
///
/// Each slot keeps one `DefaultSolver` with a fixed dense pattern and is
/// refilled with `update_P/q/A/b` every tick (no rebuild). The rows are
/// `C x <= hi`, `-C x <= -lo`, `x <= xhi`, `-x <= -xlo` in the nonnegative
/// cone.
#[derive(Debug)]
pub struct ClarabelBackend {
    settings: ClarabelSettings,
    slots: Vec<Option<Slot>>,
}

impl ClarabelBackend {
    /// A backend with the given settings.
    pub fn new(settings: ClarabelSettings) -> Self {
        Self {
            settings,
            slots: Vec::new(),
        }
    }

    fn clarabel_settings(&self) -> DefaultSettings<f64> {
        let s = &self.settings;
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(s.max_iterations)
            .tol_gap_abs(s.tolerance_gap)
            .tol_gap_rel(s.tolerance_gap)
            .tol_feas(s.tolerance_feasibility)
            .build()
            .unwrap_or_default()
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

/// Dense pattern of the stacked `(2m + 2n) x n` row matrix.
fn dense_rows(n: usize, m: usize) -> CscMatrix<f64> {
    let rows = 2 * m + 2 * n;
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    for j in 0..n {
        rowval.extend(0..2 * m);
        rowval.push(2 * m + j);
        rowval.push(2 * m + n + j);
        colptr.push(rowval.len());
    }
    let nnz = rowval.len();
    CscMatrix::new(rows, n, colptr, rowval, vec![1.0; nnz])
}

impl QpBackend for ClarabelBackend {
    fn prepare(&mut self, slot: usize, n: usize, m: usize) {
        if self.slots.len() <= slot {
            self.slots.resize_with(slot + 1, || None);
        }
        let p = dense_upper(n);
        let a = dense_rows(n, m);
        let rows = 2 * m + 2 * n;
        let q = vec![0.0; n];
        let b = vec![1.0; rows];
        let cones = [NonnegativeConeT(rows)];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, self.clarabel_settings());
        self.slots[slot] = solver.ok().map(|solver| Slot {
            n,
            m,
            p_values: p.nzval.clone(),
            a_values: a.nzval.clone(),
            solver,
            q,
            b,
        });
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
            return failed;
        }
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
            for i in 0..m {
                s.a_values[k] = qp.c[i + j * m];
                k += 1;
            }
            for i in 0..m {
                s.a_values[k] = -qp.c[i + j * m];
                k += 1;
            }
            s.a_values[k] = 1.0;
            s.a_values[k + 1] = -1.0;
            k += 2;
        }
        // Column j holds rows 0..m (+C), m..2m (-C), then its two box rows.
        for i in 0..m {
            s.b[i] = qp.hi[i].min(big);
            s.b[m + i] = -qp.lo[i].max(-big);
        }
        for j in 0..n {
            s.b[2 * m + j] = qp.xhi[j].min(big);
            s.b[2 * m + n + j] = -qp.xlo[j].max(-big);
        }
        let updated = s.solver.update_P(&s.p_values).is_ok()
            && s.solver.update_q(&s.q).is_ok()
            && s.solver.update_A(&s.a_values).is_ok()
            && s.solver.update_b(&s.b).is_ok();
        if !updated {
            return failed;
        }
        s.solver.solve();
        let solution = &s.solver.solution;
        let status = match solution.status {
            SolverStatus::Solved => QpStatus::Optimal,
            SolverStatus::AlmostSolved => QpStatus::ReducedAccuracy,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::IterationLimit,
            _ => QpStatus::NumericalError,
        };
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
}
