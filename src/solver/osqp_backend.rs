//! [OSQP](https://osqp.org) backend for the inner dense QP (cargo feature `osqp`).
//!
//! Uses the `osqp` crate 0.6.3, which builds the bundled OSQP 0.6 C sources with
//! `cmake` (no network access needed at build time).
//!
//! # Problem mapping
//!
//! A [`DenseQp`] `min 1/2 x'Hx + g'x  s.t.  lo <= Cx <= hi, xlo <= x <= xhi` is given
//! to OSQP as `min 1/2 x'Px + q'x  s.t.  l <= Ax <= u` with
//!
//! * `P` = upper triangle of `(H + H')/2`, stored densely (explicit zeros kept),
//! * `q = g`,
//! * `A = [C; I]` (the `C` block dense, the identity block structurally diagonal),
//! * `l = [lo; xlo]`, `u = [hi; xhi]`, with every bound clamped to
//!   `±OsqpSettings::infinite_bound` (OSQP 0.6 treats `|bound| >= 1e30` as infinite).
//!
//! Because the sparsity pattern of `P` and `A` only depends on `(n, m)`, each slot
//! owns one [`osqp::Problem`] created in [`QpBackend::prepare`] and every
//! [`QpBackend::solve`] refills it in place (`update_P_A`, `update_lin_cost`,
//! `update_bounds`) and warm starts from the slot's previous solution. When `H` and
//! `C` are bitwise equal to the previous solve's, `update_P_A` (which re-scales the
//! data and refactors the KKT matrix, about half the cost of a warm solve at
//! `n = 18`, `m = 24`) is skipped.
//!
//! # Allocation
//!
//! The Rust side of [`QpBackend::solve`] does not allocate (the `CscMatrix` values
//! handed to OSQP borrow the slot's buffers; checked by a counting global allocator).
//! The C side does: with `polish` on, OSQP 0.6 builds and factors a reduced KKT
//! system with `malloc` on every solve that reaches polishing (measured with an
//! `LD_PRELOAD` malloc counter: 42 `malloc`/`calloc`/`realloc` calls per solve at
//! `n = 18`, `m = 24`). With `polish` off it measured 0 per solve, including solves
//! that refactor after `update_P_A`.
//!
//! # Failure paths
//!
//! Non-finite data, a non-PSD `H` and contradictory bounds (`lo > hi`) are caught
//! before OSQP sees them (OSQP 0.6 would report a non-convex update as solved, and
//! the `osqp` crate panics on bounds it rejects). Should the C library still reject
//! an update, the `osqp` crate panics; the panic is caught (its message is printed by
//! the panic hook; with `panic = "abort"` it aborts instead), the slot's instance is
//! rebuilt from scratch (allocating) and solving goes on. OSQP's own error messages
//! go to stdout through `printf`.
//!
//! # Thread safety
//!
//! `osqp::Problem` is declared `Send` (and `Sync`) by the `osqp` crate itself; no
//! `unsafe` is needed here. That is sound because a `Problem` exclusively owns its C
//! workspace and OSQP 0.6, as built by `osqp-sys` 0.6.3 (`CTRLC=OFF`), keeps no
//! global mutable state on the solve path.

use std::borrow::Cow;
use std::panic::{AssertUnwindSafe, catch_unwind};

use osqp::{CscMatrix, Problem, Settings, Status};

use super::qp::{DenseQp, QpBackend, QpOutcome, QpStatus};

/// Fixed number of ADMM iterations between adaptive-rho updates.
///
/// OSQP's default (`0`, "automatic") picks the interval from wall-clock timings when
/// the library is built with profiling, as `osqp-sys` does, which makes iteration
/// counts and results vary from run to run. A fixed interval keeps solves
/// deterministic.
const ADAPTIVE_RHO_INTERVAL: u32 = 25;

/// Number of ADMM iterations between termination checks.
///
/// OSQP's default of 25 makes every solve cost at least 25 iterations, which wastes
/// most of the benefit of warm starting; a check costs about one iteration.
const CHECK_TERMINATION: u32 = 10;

/// Tunable OSQP settings used by [`OsqpBackend`]; build them with
/// `OsqpSettings::default()` and the `with_*` setters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct OsqpSettings {
    /// Absolute convergence tolerance (default `1e-5`; OSQP's own default `1e-3` is too
    /// loose for the hierarchy).
    pub eps_abs: f64,
    /// Relative convergence tolerance (default `1e-5`).
    pub eps_rel: f64,
    /// Maximum number of ADMM iterations per solve (default `4000`).
    pub max_iterations: u32,
    /// Polish the ADMM solution by solving the active-set KKT system (default `true`).
    /// Polishing improves accuracy but allocates on the C side.
    pub polish: bool,
    /// Magnitude that infinite (or larger) bounds are clamped to (default `1e30`, OSQP
    /// 0.6's `OSQP_INFTY`; bounds at or beyond it are treated as absent).
    pub infinite_bound: f64,
}

impl Default for OsqpSettings {
    fn default() -> Self {
        Self {
            eps_abs: 1e-5,
            eps_rel: 1e-5,
            max_iterations: 4000,
            polish: true,
            infinite_bound: 1e30,
        }
    }
}

impl OsqpSettings {
    /// Sets [`Self::eps_abs`].
    pub fn with_eps_abs(mut self, eps_abs: f64) -> Self {
        self.eps_abs = eps_abs;
        self
    }

    /// Sets [`Self::eps_rel`].
    pub fn with_eps_rel(mut self, eps_rel: f64) -> Self {
        self.eps_rel = eps_rel;
        self
    }

    /// Sets [`Self::max_iterations`].
    pub fn with_max_iterations(mut self, max_iterations: u32) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Sets [`Self::polish`].
    pub fn with_polish(mut self, polish: bool) -> Self {
        self.polish = polish;
        self
    }

    /// Sets [`Self::infinite_bound`].
    pub fn with_infinite_bound(mut self, infinite_bound: f64) -> Self {
        self.infinite_bound = infinite_bound;
        self
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`SolveError::InvalidSettings`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), crate::solver::SolveError> {
        let invalid =
            |field, reason| Err(crate::solver::SolveError::InvalidSettings { field, reason });
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(self.eps_abs.is_finite() && self.eps_abs >= 0.0) {
            return invalid("backend.eps_abs", "must be finite and >= 0");
        }
        if !(self.eps_rel.is_finite() && self.eps_rel >= 0.0) {
            return invalid("backend.eps_rel", "must be finite and >= 0");
        }
        if self.eps_abs == 0.0 && self.eps_rel == 0.0 {
            return invalid("backend.eps_abs", "eps_abs and eps_rel cannot both be 0");
        }
        if self.max_iterations == 0 {
            return invalid("backend.max_iterations", "must be > 0");
        }
        if !positive(self.infinite_bound) {
            return invalid("backend.infinite_bound", "must be finite and > 0");
        }
        Ok(())
    }

    fn to_osqp(self) -> Settings {
        Settings::default()
            .eps_abs(self.eps_abs)
            .eps_rel(self.eps_rel)
            .max_iter(self.max_iterations)
            .polish(self.polish)
            .verbose(false)
            .warm_start(true)
            .adaptive_rho_interval(Some(ADAPTIVE_RHO_INTERVAL))
            .check_termination(Some(CHECK_TERMINATION))
    }
}

/// Pre-allocated storage and the reusable OSQP instance of one slot.
struct Slot {
    n: usize,
    m: usize,
    p_indptr: Vec<usize>,
    p_indices: Vec<usize>,
    p_data: Vec<f64>,
    a_indptr: Vec<usize>,
    a_indices: Vec<usize>,
    a_data: Vec<f64>,
    q: Vec<f64>,
    l: Vec<f64>,
    u: Vec<f64>,
    /// Zero vectors of length `n` and `m + n` used to reset the warm start.
    zero_x: Vec<f64>,
    zero_y: Vec<f64>,
    /// `n * n` scratch for the convexity check of `H`.
    work: Vec<f64>,
    /// `true` while `p_data`/`a_data` may differ from the `P`/`A` inside `problem`.
    /// While `false`, `P` and `A` need neither re-checking nor refactoring.
    pa_dirty: bool,
    /// `None` after OSQP rejected an update (e.g. a non-convex `H`); rebuilt on the
    /// next solve.
    problem: Option<Problem>,
}

impl std::fmt::Debug for Slot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slot")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("has_problem", &self.problem.is_some())
            .finish_non_exhaustive()
    }
}

impl Slot {
    fn new(n: usize, m: usize) -> Self {
        let rows = m + n;
        let mut p_indptr = Vec::with_capacity(n + 1);
        let mut p_indices = Vec::with_capacity(n * (n + 1) / 2);
        let mut a_indptr = Vec::with_capacity(n + 1);
        let mut a_indices = Vec::with_capacity((m + 1) * n);
        p_indptr.push(0);
        a_indptr.push(0);
        for j in 0..n {
            p_indices.extend(0..=j);
            p_indptr.push(p_indices.len());
            a_indices.extend(0..m);
            a_indices.push(m + j);
            a_indptr.push(a_indices.len());
        }
        let p_nnz = p_indices.len();
        let a_nnz = a_indices.len();
        let mut slot = Self {
            n,
            m,
            p_indptr,
            p_indices,
            p_data: vec![0.0; p_nnz],
            a_indptr,
            a_indices,
            a_data: vec![0.0; a_nnz],
            q: vec![0.0; n],
            l: vec![0.0; rows],
            u: vec![0.0; rows],
            zero_x: vec![0.0; n],
            zero_y: vec![0.0; rows],
            work: vec![0.0; n * n],
            pa_dirty: false,
            problem: None,
        };
        // Placeholder data with the final sparsity pattern: P = I, A = [0; I], free bounds.
        for j in 0..n {
            let diag = slot.p_indptr[j + 1] - 1;
            slot.p_data[diag] = 1.0;
            slot.a_data[slot.a_indptr[j + 1] - 1] = 1.0;
        }
        slot
    }

    fn p(&self) -> CscMatrix<'_> {
        CscMatrix {
            nrows: self.n,
            ncols: self.n,
            indptr: Cow::Borrowed(&self.p_indptr),
            indices: Cow::Borrowed(&self.p_indices),
            data: Cow::Borrowed(&self.p_data),
        }
    }

    fn a(&self) -> CscMatrix<'_> {
        CscMatrix {
            nrows: self.m + self.n,
            ncols: self.n,
            indptr: Cow::Borrowed(&self.a_indptr),
            indices: Cow::Borrowed(&self.a_indices),
            data: Cow::Borrowed(&self.a_data),
        }
    }

    /// Creates the OSQP instance from the slot's current buffers (allocates).
    fn build(&mut self, settings: &Settings) -> bool {
        self.problem = Problem::new(self.p(), &self.q, self.a(), &self.l, &self.u, settings).ok();
        self.pa_dirty = self.problem.is_none();
        self.problem.is_some()
    }

    /// Copies `qp` into the slot's buffers. Returns `false` if `qp` contains a
    /// non-finite `H`, `g` or `C` entry or a NaN bound, or if `H` is not positive
    /// semidefinite.
    fn fill(&mut self, qp: &DenseQp<'_>, inf: f64) -> bool {
        let (n, m) = (self.n, self.m);
        let mut changed = false;
        let mut k = 0;
        for j in 0..n {
            for i in 0..=j {
                let v = 0.5 * (qp.h[i + j * n] + qp.h[j + i * n]);
                changed |= self.p_data[k] != v;
                self.p_data[k] = v;
                self.work[j + i * n] = v; // lower triangle for the convexity check
                k += 1;
            }
        }
        let mut k = 0;
        for j in 0..n {
            let src = &qp.c[j * m..(j + 1) * m];
            changed |= self.a_data[k..k + m] != *src;
            self.a_data[k..k + m].copy_from_slice(src);
            k += m + 1; // the identity entry stays 1
        }
        self.pa_dirty |= changed;
        self.q.copy_from_slice(qp.g);
        let clamp = |v: f64| v.clamp(-inf, inf);
        for (dst, &src) in self.l.iter_mut().zip(qp.lo.iter().chain(qp.xlo)) {
            *dst = clamp(src);
        }
        for (dst, &src) in self.u.iter_mut().zip(qp.hi.iter().chain(qp.xhi)) {
            *dst = clamp(src);
        }
        self.p_data.iter().all(|v| v.is_finite())
            && self.a_data.iter().all(|v| v.is_finite())
            && self.q.iter().all(|v| v.is_finite())
            && !self.l.iter().chain(&self.u).any(|v| v.is_nan())
            && (!self.pa_dirty || is_positive_semidefinite(&mut self.work, n))
    }
}

/// Returns `true` if the symmetric matrix whose lower triangle (column-major, `n x n`)
/// is in `w` is positive semidefinite up to a relative tolerance of `1e-9`; `w` is
/// overwritten.
///
/// OSQP 0.6 does not re-check convexity when `P` is updated: a non-convex QP is then
/// reported as solved. This unpivoted LDL' check (negative pivot => not PSD; a zero
/// pivot must have a zero column) costs `n^3/6` flops.
fn is_positive_semidefinite(w: &mut [f64], n: usize) -> bool {
    let scale = (0..n)
        .map(|k| w[k + k * n].abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let tol = 1e-9 * scale;
    let off_tol = (tol * scale).sqrt();
    for k in 0..n {
        let d = w[k + k * n];
        if d < -tol {
            return false;
        }
        if d <= tol {
            if (k + 1..n).any(|i| w[i + k * n].abs() > off_tol) {
                return false;
            }
            continue;
        }
        for j in k + 1..n {
            let l = w[j + k * n] / d;
            if l != 0.0 {
                for i in j..n {
                    w[i + j * n] -= l * w[i + k * n];
                }
            }
        }
    }
    true
}

/// Returns `true` if some bound pair is contradictory (`lo > hi`, `lo = +inf` or
/// `hi = -inf`), which OSQP would reject instead of reporting infeasibility.
fn trivially_infeasible(lo: &[f64], hi: &[f64]) -> bool {
    lo.iter()
        .zip(hi)
        .any(|(&l, &h)| l > h || l == f64::INFINITY || h == f64::NEG_INFINITY)
}

/// [`QpBackend`] solving each slot's QP with OSQP 0.6 (ADMM, warm started).
///
/// `H` is checked to be positive semidefinite (relative tolerance `1e-9`) before OSQP
/// sees it; a non-convex or non-finite problem is a `NumericalError`.
///
/// Output `x` on each status: `Optimal`, `ReducedAccuracy` and `IterationLimit` give
/// OSQP's (last) primal iterate; `Infeasible` and `NumericalError` give zeros. A
/// non-finite iterate is reported as `NumericalError`.
#[derive(Debug)]
pub(crate) struct OsqpBackend {
    settings: OsqpSettings,
    slots: Vec<Option<Slot>>,
}

impl OsqpBackend {
    /// Creates a backend with no slots; call [`QpBackend::prepare`] for each slot.
    #[must_use]
    pub(crate) fn new(settings: OsqpSettings) -> Self {
        Self {
            settings,
            slots: Vec::new(),
        }
    }
}

impl Default for OsqpBackend {
    fn default() -> Self {
        Self::new(OsqpSettings::default())
    }
}

fn outcome(status: QpStatus, iterations: u32) -> QpOutcome {
    QpOutcome { status, iterations }
}

impl QpBackend for OsqpBackend {
    fn prepare(&mut self, slot: usize, n: usize, m: usize) {
        if self.slots.len() <= slot {
            self.slots.resize_with(slot + 1, || None);
        }
        let mut s = Slot::new(n, m);
        s.build(&self.settings.to_osqp());
        self.slots[slot] = Some(s);
    }

    /// A slot that was not prepared, or a problem of another size than the
    /// slot's, (re)builds the slot's OSQP instance first (allocating).
    /// Slices whose lengths do not match `qp.n`/`qp.m` give
    /// [`QpStatus::NumericalError`].
    fn solve(&mut self, slot: usize, qp: &DenseQp<'_>, x: &mut [f64]) -> QpOutcome {
        let inf = self.settings.infinite_bound;
        let (n, m) = (qp.n, qp.m);
        let lengths_ok = x.len() == n
            && qp.h.len() == n * n
            && qp.g.len() == n
            && qp.c.len() == m * n
            && qp.lo.len() == m
            && qp.hi.len() == m
            && qp.xlo.len() == n
            && qp.xhi.len() == n;
        if !lengths_ok {
            return outcome(QpStatus::NumericalError, 0);
        }
        let fits = matches!(self.slots.get(slot), Some(Some(s)) if s.n == n && s.m == m);
        if !fits {
            self.prepare(slot, n, m);
        }
        let Some(Some(s)) = self.slots.get_mut(slot) else {
            return outcome(QpStatus::NumericalError, 0);
        };

        x.fill(0.0);
        if !s.fill(qp, inf) {
            return outcome(QpStatus::NumericalError, 0);
        }
        if trivially_infeasible(qp.lo, qp.hi) || trivially_infeasible(qp.xlo, qp.xhi) {
            return outcome(QpStatus::Infeasible, 0);
        }

        // Refill the existing instance. The osqp crate panics when the C library rejects
        // an update (e.g. the new KKT matrix is not quasi-definite because H is not
        // positive semidefinite); the instance is then dropped and rebuilt below.
        // Unchanged P and A (bitwise) skip the update and its KKT refactorization.
        if let Some(mut problem) = s.problem.take() {
            let updated = catch_unwind(AssertUnwindSafe(|| {
                if s.pa_dirty {
                    problem.update_P_A(s.p(), s.a());
                }
                problem.update_lin_cost(&s.q);
                problem.update_bounds(&s.l, &s.u);
            }));
            if updated.is_ok() {
                s.problem = Some(problem);
                s.pa_dirty = false;
            }
        }
        if s.problem.is_none() && !s.build(&self.settings.to_osqp()) {
            return outcome(QpStatus::NumericalError, 0);
        }
        let Some(problem) = s.problem.as_mut() else {
            return outcome(QpStatus::NumericalError, 0);
        };

        let result = problem.solve();
        let iterations = result.iter();
        let (status, sol) = match &result {
            Status::Solved(sol) => (QpStatus::Optimal, Some(sol.x())),
            Status::SolvedInaccurate(sol) => (QpStatus::ReducedAccuracy, Some(sol.x())),
            Status::MaxIterationsReached(sol) => (QpStatus::IterationLimit, Some(sol.x())),
            Status::PrimalInfeasible(_) | Status::PrimalInfeasibleInaccurate(_) => {
                (QpStatus::Infeasible, None)
            }
            _ => (QpStatus::NumericalError, None),
        };
        let status = match sol {
            Some(sol) if sol.iter().all(|v| v.is_finite()) => {
                x.copy_from_slice(sol);
                status
            }
            Some(_) => QpStatus::NumericalError,
            None => status,
        };
        if matches!(status, QpStatus::Infeasible | QpStatus::NumericalError) {
            // Do not warm start the next solve from an infeasibility certificate or garbage.
            problem.warm_start(&s.zero_x, &s.zero_y);
        }
        outcome(status, iterations)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_settings_are_documented_values() {
        let s = OsqpSettings::default();
        assert_eq!(s.eps_abs, 1e-5);
        assert_eq!(s.eps_rel, 1e-5);
        assert_eq!(s.max_iterations, 4000);
        assert!(s.polish);
        assert_eq!(s.infinite_bound, 1e30);
        assert_eq!(OsqpBackend::default().settings, s);
    }

    #[test]
    fn backend_is_send() {
        fn assert_send<T: Send>() {}
        assert_send::<OsqpBackend>();
    }

    #[test]
    fn slot_pattern_is_dense_upper_p_and_c_over_identity() {
        let s = Slot::new(3, 2);
        assert_eq!(s.p_indptr, [0, 1, 3, 6]);
        assert_eq!(s.p_indices, [0, 0, 1, 0, 1, 2]);
        assert_eq!(s.a_indptr, [0, 3, 6, 9]);
        assert_eq!(s.a_indices, [0, 1, 2, 0, 1, 3, 0, 1, 4]);
    }

    #[test]
    fn non_finite_data_is_a_numerical_error_with_zeroed_x() {
        let mut b = OsqpBackend::default();
        b.prepare(0, 2, 0);
        let h = [1.0, 0.0, 0.0, f64::NAN];
        let g = [1.0, 1.0];
        let inf = [f64::INFINITY; 2];
        let ninf = [f64::NEG_INFINITY; 2];
        let qp = DenseQp {
            n: 2,
            m: 0,
            h: &h,
            g: &g,
            c: &[],
            lo: &[],
            hi: &[],
            xlo: &ninf,
            xhi: &inf,
        };
        let mut x = [7.0; 2];
        let out = b.solve(0, &qp, &mut x);
        assert_eq!(out.status, QpStatus::NumericalError);
        assert_eq!(x, [0.0; 2]);
    }

    #[test]
    fn psd_check_accepts_singular_and_rejects_indefinite() {
        let psd = |mut h: [f64; 9]| is_positive_semidefinite(&mut h, 3);
        assert!(psd([1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 2.0]));
        assert!(psd([0.0; 9]));
        assert!(psd([4.0, 2.0, 0.0, 2.0, 2.0, 0.0, 0.0, 0.0, 1e-3]));
        assert!(!psd([1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0]));
        assert!(!psd([0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]));
        assert!(!psd([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1e-3]));
    }

    #[test]
    fn singular_psd_hessian_is_solved() {
        let mut b = OsqpBackend::default();
        b.prepare(0, 2, 0);
        let h = [1.0, 1.0, 1.0, 1.0];
        let g = [-1.0, 0.0];
        let mut x = [0.0; 2];
        let out = b.solve(0, &free_qp(&h, &g, &[0.0, 0.0], &[2.0, 0.5]), &mut x);
        assert_eq!(out.status, QpStatus::Optimal);
        // min 1/2 (x0 + x1)^2 - x0 over the box: x0 + x1 = 1 with x1 = 0 is optimal.
        assert!((x[0] - 1.0).abs() < 1e-5 && x[1].abs() < 1e-5, "{x:?}");
    }

    #[test]
    fn crossed_bounds_are_infeasible_not_a_panic() {
        let mut b = OsqpBackend::default();
        b.prepare(0, 1, 1);
        let qp = DenseQp {
            n: 1,
            m: 1,
            h: &[1.0],
            g: &[0.0],
            c: &[1.0],
            lo: &[2.0],
            hi: &[1.0],
            xlo: &[f64::NEG_INFINITY],
            xhi: &[f64::INFINITY],
        };
        let mut x = [0.0];
        assert_eq!(b.solve(0, &qp, &mut x).status, QpStatus::Infeasible);
    }

    fn free_qp<'a>(h: &'a [f64], g: &'a [f64], lo: &'a [f64], hi: &'a [f64]) -> DenseQp<'a> {
        DenseQp {
            n: g.len(),
            m: 0,
            h,
            g,
            c: &[],
            lo: &[],
            hi: &[],
            xlo: lo,
            xhi: hi,
        }
    }

    #[test]
    fn non_convex_update_recovers() {
        let mut b = OsqpBackend::default();
        b.prepare(0, 2, 0);
        let inf = [f64::INFINITY; 2];
        let ninf = [f64::NEG_INFINITY; 2];
        let g = [-1.0, -2.0];
        let mut x = [0.0; 2];
        for bad in [
            [1.0, 0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0, -1e-6],
            [0.0, 1.0, 1.0, 0.0],
        ] {
            let out = b.solve(0, &free_qp(&bad, &g, &ninf, &inf), &mut x);
            assert_eq!(out.status, QpStatus::NumericalError, "{bad:?}");
            assert_eq!(x, [0.0; 2]);
            let good = [1.0, 0.0, 0.0, 1.0];
            let out = b.solve(0, &free_qp(&good, &g, &ninf, &inf), &mut x);
            assert_eq!(out.status, QpStatus::Optimal);
            assert!(
                (x[0] - 1.0).abs() < 1e-6 && (x[1] - 2.0).abs() < 1e-6,
                "{x:?}"
            );
        }
    }
}
