//! The solver's set-up and main loop (steps 1 and 2 of Goldfarb and
//! Idnani): validation, factorisation, warm start, the dual loop.

// Dense linear algebra on column-major slices reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use super::*;
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::{MatMut, MatRef, Par};

use crate::solver::kernels::{axpy, dot, gemv, gemv_columns, gemv_t, norm2, wide_if};

/// From this size on, `J = L^{-T}` is formed by faer's blocked triangular
/// inverse (at 96 variables about a third cheaper than the substitutions;
/// at 24 dearer).
const BLOCKED_INVERSE_MIN_N: usize = 32;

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
            refined: false,
            kkt: vec![0.0; 2 * max_n + max_m],
            cx_current: false,
            j_ready: false,
            x_scale: 0.0,
            active: vec![0; nc],
            mult: vec![0.0; nc],
            cx: vec![0.0; max_m],
            cx_unc: vec![0.0; max_m],
            cx_unc_solve: vec![0; max_m],
            cx_unc_all: 0,
            solve_count: 0,
            row_norm: vec![0.0; max_m],
            prev_con: vec![0; max_n],
            prev_sign: vec![0.0; max_n],
            prev_len: 0,
            prev_n: 0,
            prev_m: 0,
            older_con: vec![0; max_n],
            older_sign: vec![0.0; max_n],
            older_len: 0,
            older_n: 0,
            older_m: 0,
            alternating: false,
            mark: vec![0.0; nc],
            dep_tol: DEPENDENCY_TOL_MIN,
            factor_stack: vec![
                std::mem::MaybeUninit::new(0);
                crate::solver::kernels::cholesky_scratch_bytes(max_n)
            ],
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
        self.older_len = 0;
        self.alternating = false;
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
        self.solve_count += 1;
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
    pub(super) fn run(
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

    /// Empty working set: `q = 0`, `x = x_unc` (`J` is formed lazily).
    pub(super) fn init_cold(&mut self, x: &mut [f64]) {
        // J = L^{-T} is formed only when the first constraint is added
        // (`ensure_j`): an unconstrained optimum needs no more than x_unc.
        self.j_ready = false;
        self.refined = false;
        self.cx_current = false;
        self.q = 0;
        self.in_ws[..self.n + self.m].fill(false);
        x.copy_from_slice(&self.x_unc[..self.n]);
        self.unpin();
    }

    /// Forms `J = L^{-T}` for the empty working set, if not done yet.
    pub(super) fn ensure_j(&mut self) {
        if self.j_ready {
            return;
        }
        wide_if(
            self.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.form_j(),
        );
    }

    /// `J = L^{-T}` ([`Self::ensure_j`]), inlined into its vectorised caller.
    #[inline(always)]
    fn form_j(&mut self) {
        debug_assert_eq!(self.q, 0, "J is formed before any constraint is added");
        let n = self.n;
        if n >= BLOCKED_INVERSE_MIN_N {
            // Faer's blocked inverse (products of blocks), into `J^T`'s
            // lower triangle, `J`'s strict lower one zero.
            let j = &mut self.j[..n * n];
            // J's strict lower triangle, a column at a time (one large fill
            // is a `rep stos`, which callgrind counts per byte).
            for (c, col) in j.chunks_exact_mut(n).enumerate() {
                col[c + 1..].fill(0.0);
            }
            invert_lower_triangular(
                MatMut::from_column_major_slice_mut(j, n, n).transpose_mut(),
                MatRef::from_column_major_slice(&self.l[..n * n], n, n),
                Par::Seq,
            );
            self.j_ready = true;
            return;
        }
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
    pub(super) fn bound(qp: &DenseQp<'_>, p: usize, s: f64) -> f64 {
        let m = qp.m;
        match (p < m, s > 0.0) {
            (true, true) => qp.lo[p],
            (true, false) => qp.hi[p],
            (false, true) => qp.xlo[p - m],
            (false, false) => qp.xhi[p - m],
        }
    }

    /// Whether constraint `p` is an equality (`lo == hi` or `xlo == xhi`).
    pub(super) fn is_equality(qp: &DenseQp<'_>, p: usize) -> bool {
        let m = qp.m;
        if p < m {
            qp.lo[p] == qp.hi[p]
        } else {
            qp.xlo[p - m] == qp.xhi[p - m]
        }
    }

    /// Absolute feasibility tolerance of constraint `p` with bound `b` at a
    /// point of norm `xnorm`: `tol * (|b| + ||c_p|| * xnorm)`.
    pub(super) fn abs_tol(&self, p: usize, b: f64, tol: f64, xnorm: f64) -> f64 {
        let norm = if p < self.m { self.row_norm[p] } else { 1.0 };
        tol * (b.abs() + norm * xnorm)
    }

    /// The rounding level of a constraint `p` that the working set pins
    /// (see [`Self::dual_loop`]), with bound `b` at a point of norm `xnorm`:
    /// `PINNED_TOL * (|b| + ||c_p|| * max(xnorm, ||x_unc||))`. The iterates
    /// are `x_unc` plus steps, so their rounding errors scale with the larger
    /// norm.
    pub(super) fn pinned_tol(&self, p: usize, b: f64, xnorm: f64) -> f64 {
        self.abs_tol(p, b, PINNED_TOL, xnorm.max(self.x_scale))
    }

    /// Stores `n_p = s c_p` densely when `p` is a general row.
    pub(super) fn load_normal(&mut self, qp: &DenseQp<'_>, p: usize, s: f64) {
        let (n, m) = (qp.n, qp.m);
        if p < m {
            for jc in 0..n {
                self.np[jc] = s * qp.c[p + jc * m];
            }
        }
    }

    /// `n_p^T v` for constraint `p` on side `s` (uses `np` for general rows).
    pub(super) fn normal_dot(&self, p: usize, s: f64, v: &[f64]) -> f64 {
        if p < self.m {
            dot(&self.np[..self.n], v)
        } else {
            s * v[p - self.m]
        }
    }

    /// Slack `s_p(x) = n_p^T x - b_p` (negative when violated).
    pub(super) fn slack(&self, qp: &DenseQp<'_>, p: usize, s: f64, x: &[f64]) -> f64 {
        self.normal_dot(p, s, x) - s * Self::bound(qp, p, s)
    }

    /// Adds all equality rows and fixed variables with full (signed) steps.
    /// Returns a status when the equalities are inconsistent or the
    /// iteration cap is reached.
    pub(super) fn add_equalities(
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

    /// Re-adds the previous working set, or the one before it while the
    /// solves alternate (see [`DenseQpSettings::warm_start`]; inequalities
    /// only, after the equality phase), recomputes the primal-dual pair for
    /// it, moves members with negative multipliers to their other bound
    /// once ([`Self::flip_wrong_sides`], from [`WIDE_MIN_N`] variables) and
    /// drops members with negative multipliers until the pair is dual
    /// feasible. Returns `false` when a cold start is needed.
    pub(super) fn seed_warm(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        // The set of the solve before the previous while the solves
        // alternate, else the previous one.
        let older = self.alternating && self.older_n == qp.n && self.older_m == qp.m;
        if !older && (self.prev_n != qp.n || self.prev_m != qp.m) {
            return false;
        }
        let len = if older { self.older_len } else { self.prev_len };
        // `transformed_normal` forms J when the first constraint is re-added.
        let mut added = 0;
        for k in 0..len {
            let (p, s) = if older {
                (self.older_con[k], self.older_sign[k])
            } else {
                (self.prev_con[k], self.prev_sign[k])
            };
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
            if self.transformed_normal(p, s).dependent {
                continue;
            }
            self.add_constraint(p, s, 0.0, false);
            added += 1;
        }
        if added == 0 {
            return true;
        }
        let mut flipped = qp.n < WIDE_MIN_N;
        loop {
            if !self.solve_working_set(qp, x) {
                return false;
            }
            if !flipped {
                flipped = true;
                if self.flip_wrong_sides(qp) {
                    continue;
                }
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

    /// Moves every warm-start member with a negative multiplier whose
    /// constraint is two-sided, with a finite other bound, to that bound:
    /// a control loop whose joints sit at their velocity bounds swaps many
    /// of their sides from one tick to the next. The normal changes sign,
    /// so column `k` of `R` does (`L^{-1} N D = Q (R D)`); `J` stays.
    /// (The multipliers are finite: [`Self::solve_working_set`] checked.)
    /// Returns whether any moved.
    fn flip_wrong_sides(&mut self, qp: &DenseQp<'_>) -> bool {
        let n = self.n;
        let mut any = false;
        for k in 0..self.q {
            if self.ws_eq[k] || self.u[k] >= 0.0 {
                continue;
            }
            let (p, s) = (self.ws_con[k], self.ws_sign[k]);
            if !Self::bound(qp, p, -s).is_finite() {
                continue;
            }
            self.ws_sign[k] = -s;
            for v in &mut self.r[k * n..k * n + k + 1] {
                *v = -*v;
            }
            any = true;
        }
        any
    }

    /// Minimiser of the objective on `{ n_k^T x = b_k, k in A }` and its
    /// multipliers, from the factors: with `w = R^{-T} (b_A - N^T x_unc)`,
    /// `x = x_unc + J_1 w` and `u = R^{-1} w`. Returns `false` if not finite.
    pub(super) fn solve_working_set(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        wide_if(
            qp.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.solve_working_set_wide(qp, x),
        )
    }

    /// [`Self::solve_working_set`], inlined into its vectorised caller.
    #[inline(always)]
    fn solve_working_set_wide(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        let (n, m, q) = (qp.n, qp.m, self.q);
        if n >= WIDE_MIN_N && q > 0 && self.cx_unc_all != self.solve_count {
            // Every row's `c_p^T x_unc` at once, column by column
            // (contiguous and vectorised; the same sums, in the same order,
            // as the row-by-row loop below, which strides through `C`).
            gemv_columns(qp.c, m, n, &self.x_unc[..n], &mut self.cx_unc[..m]);
            self.cx_unc_all = self.solve_count;
        }
        let all = self.cx_unc_all == self.solve_count;
        for k in 0..q {
            let (p, s) = (self.ws_con[k], self.ws_sign[k]);
            let nx = if p < m {
                if !all && self.cx_unc_solve[p] != self.solve_count {
                    let mut acc = 0.0;
                    for jc in 0..n {
                        acc += qp.c[p + jc * m] * self.x_unc[jc];
                    }
                    self.cx_unc[p] = acc;
                    self.cx_unc_solve[p] = self.solve_count;
                }
                s * self.cx_unc[p]
            } else {
                s * self.x_unc[p - m]
            };
            self.w[k] = s * Self::bound(qp, p, s) - nx;
        }
        if n >= WIDE_MIN_N {
            self.working_set_substitutions_wide(q, x);
        } else {
            r_transpose_solve(&self.r, n, &mut self.w[..q]);
            x.copy_from_slice(&self.x_unc[..n]);
            for k in 0..q {
                axpy(self.w[k], &self.j[k * n..(k + 1) * n], x);
            }
            self.u[..q].copy_from_slice(&self.w[..q]);
            r_solve(&self.r, n, &mut self.u[..q]);
        }
        self.refined = false;
        self.cx_current = false;
        x.iter().all(|v| v.is_finite()) && self.u[..q].iter().all(|v| v.is_finite())
    }

    /// The substitutions of [`Self::solve_working_set`] on a whole-body
    /// problem, each a sequence of vector kernels: `w <- R^{-T} w` by dot
    /// products with `R`'s columns, `x = x_unc + J_1 w` by one product, and
    /// `u = R^{-1} w` column by column (axpy form).
    #[inline(always)]
    fn working_set_substitutions_wide(&mut self, q: usize, x: &mut [f64]) {
        let n = self.n;
        for i in 0..q {
            let (done, rest) = self.w.split_at_mut(i);
            rest[0] = (rest[0] - dot(&self.r[i * n..i * n + i], done)) / self.r[i + i * n];
        }
        gemv(&self.j[..n * q], n, q, &self.w[..q], x);
        for (xi, &x0) in x.iter_mut().zip(&self.x_unc[..n]) {
            *xi += x0;
        }
        let u = &mut self.u[..q];
        u.copy_from_slice(&self.w[..q]);
        for i in (0..q).rev() {
            u[i] /= self.r[i + i * n];
            let (head, tail) = u.split_at_mut(i);
            axpy(-tail[0], &self.r[i * n..i * n + i], head);
        }
    }

    /// Whether every constraint set aside as degenerate in this solve holds
    /// at `x` to the feasibility tolerance (`cx` must be `C x`, as after
    /// [`Self::most_violated`]); if one does not, all are candidates again
    /// (the solve then starts over).
    pub(super) fn skipped_hold(&mut self, qp: &DenseQp<'_>, tol: f64, x: &[f64]) -> bool {
        debug_assert!(self.cx_current, "cx is C x at this x");
        let (n, m) = (qp.n, qp.m);
        let xnorm = norm2(x);
        let hold = (0..m + n).filter(|&p| self.skipped[p]).all(|p| {
            let v = if p < m { self.cx[p] } else { x[p - m] };
            let (lo, hi) = if p < m {
                (qp.lo[p], qp.hi[p])
            } else {
                (qp.xlo[p - m], qp.xhi[p - m])
            };
            let (viol, b) = if v < lo { (lo - v, lo) } else { (v - hi, hi) };
            viol <= self.abs_tol(p, b, tol, xnorm)
        });
        if !hold {
            self.skipped[..n + m].fill(false);
        }
        hold
    }

    /// Iterative refinement of the working set's KKT point: with the
    /// residuals `w = b_A - N^T x` of its members at `x`, `x += J_1 R^{-T} w`
    /// puts every member on its bound (`N^T J_1 = R^T`) and `u += R^{-1} w`
    /// keeps `H x + g = N u` (`H J_1 = N R^{-1}`). The iterates are `x_unc`
    /// plus steps, so their rounding scales with `||x_unc||` and the
    /// conditioning of `H`; a correction's scales with the residual only.
    ///
    /// Done once per working set and point, and only while a residual
    /// exceeds [`REFINE_TOL`] at the scale of `x` itself, for at most
    /// [`REFINE_STEPS`] steps, each of which must halve the largest
    /// residual; then the same for stationarity
    /// ([`Self::refine_stationarity`]). Returns whether `x` moved.
    pub(super) fn refine(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        if self.refined {
            return false;
        }
        wide_if(
            qp.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.refine_wide(qp, x),
        )
    }

    /// [`Self::refine`] past its guard, inlined into its vectorised caller.
    #[inline(always)]
    fn refine_wide(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        self.refined = true;
        let (n, m, q) = (qp.n, qp.m, self.q);
        let mut moved = false;
        let mut last = f64::INFINITY;
        for _ in 0..REFINE_STEPS {
            let xnorm = norm2(x);
            if !self.cx_current {
                gemv(qp.c, m, n, x, &mut self.cx[..m]);
                self.cx_current = true;
            }
            // The largest residual relative to its rounding level.
            let mut worst = 0.0f64;
            for k in 0..q {
                let (p, s) = (self.ws_con[k], self.ws_sign[k]);
                let (v, norm) = if p < m {
                    (self.cx[p], self.row_norm[p])
                } else {
                    (x[p - m], 1.0)
                };
                let b = Self::bound(qp, p, s);
                let residual = s * (b - v);
                worst = worst.max(residual.abs() / (REFINE_TOL * (b.abs() + norm * xnorm)));
                self.w[k] = residual;
            }
            if !(worst > 1.0 && worst <= 0.5 * last) {
                break;
            }
            last = worst;
            // w <- R^{-T} w, then the correction J_1 w into z (free between
            // steps: every caller recomputes the directions after this).
            r_transpose_solve(&self.r, n, &mut self.w[..q]);
            let dx = &mut self.z[..n];
            dx.fill(0.0);
            for k in 0..q {
                axpy(self.w[k], &self.j[k * n..(k + 1) * n], dx);
            }
            if !dx.iter().all(|v| v.is_finite()) {
                break;
            }
            axpy(1.0, dx, x);
            self.cx_current = false;
            moved = true;
            // u += R^{-1} w.
            r_solve(&self.r, n, &mut self.w[..q]);
            for i in 0..q {
                let v = self.u[i] + self.w[i];
                if v.is_finite() {
                    self.u[i] = if self.ws_eq[i] { v } else { v.max(0.0) };
                }
            }
        }
        moved |= self.refine_stationarity(qp, x);
        if moved {
            self.unpin();
        }
        moved
    }

    /// The stationarity half of [`Self::refine`]: with the residual
    /// `r = H x + g - N u` of the working set's KKT system, `x -= J_2 J_2^T r`
    /// and `u += R^{-1} J_1^T r` zero it and keep every member on its bound
    /// (`N^T J_2 = 0`), once `r` exceeds [`REFINE_TOL`] of the largest
    /// magnitude of its parts. The primal half puts the members back on
    /// their bounds and trusts stationarity, which every step keeps in exact
    /// arithmetic; on a relaxed level (slacks of weight 1e6, a weak
    /// direction, `cond(H)` near 1e12) a warm start ended with every member
    /// on its bound while `H x + g - N u` was 1e-3 of the multipliers, 2.6e-5
    /// above the optimum in objective. A step that would turn an inequality's
    /// multiplier negative is not taken (the set is then not optimal at the
    /// refined point, which the dual loop's tests would not see). At most
    /// [`REFINE_STEPS`] steps, each of which must halve the largest residual.
    /// Returns whether `x` moved.
    #[inline(always)]
    fn refine_stationarity(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> bool {
        let (n, m, q) = (qp.n, qp.m, self.q);
        let mut moved = false;
        let mut last = f64::INFINITY;
        for _ in 0..REFINE_STEPS {
            let (r, rest) = self.kkt.split_at_mut(n);
            let (dx, lambda) = rest.split_at_mut(n);
            // r = H x + g - N u (`N u = C^T lambda` and the bounds' share),
            // against the largest magnitude of its parts.
            gemv(qp.h, n, n, x, r);
            let mut scale = 0.0f64;
            for (ri, &gi) in r.iter_mut().zip(&qp.g[..n]) {
                scale = scale.max(ri.abs()).max(gi.abs());
                *ri += gi;
            }
            let lambda = &mut lambda[..m];
            lambda.fill(0.0);
            for k in 0..q {
                let (p, su) = (self.ws_con[k], self.ws_sign[k] * self.u[k]);
                if p < m {
                    lambda[p] = su;
                } else {
                    scale = scale.max(su.abs());
                    r[p - m] -= su;
                }
            }
            gemv_t(qp.c, m, n, lambda, &mut dx[..n]);
            for (ri, &t) in r.iter_mut().zip(&dx[..n]) {
                scale = scale.max(t.abs());
                *ri -= t;
            }
            let largest = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            // (A NaN makes `worst` NaN: no step.)
            let worst = largest / (REFINE_TOL * scale);
            if !(worst > 1.0 && worst <= 0.5 * last) {
                break;
            }
            last = worst;
            // a = J^T r: x -= J_2 a_2, u += R^{-1} a_1.
            let a = &mut self.w[..n];
            for (k, ak) in a.iter_mut().enumerate() {
                *ak = dot(&self.j[k * n..(k + 1) * n], r);
            }
            let dx = &mut dx[..n];
            dx.fill(0.0);
            for k in q..n {
                axpy(-a[k], &self.j[k * n..(k + 1) * n], dx);
            }
            if !dx.iter().all(|v| v.is_finite()) {
                break;
            }
            r_solve(&self.r, n, &mut a[..q]);
            // A multiplier the step would turn negative says the set is not
            // optimal at its refined point: the dual loop's sign tests did
            // not see it, so the step is not taken.
            let signs = (0..q).all(|k| self.ws_eq[k] || self.u[k] + a[k] >= 0.0);
            if !signs || !a[..q].iter().all(|v| v.is_finite()) {
                break;
            }
            axpy(1.0, dx, x);
            for (u, a) in self.u[..q].iter_mut().zip(&a[..q]) {
                *u += a;
            }
            self.cx_current = false;
            moved = true;
        }
        moved
    }

    /// Step 1: the most violated constraint outside the working set (largest
    /// violation divided by the row norm), with its violated side `s`.
    pub(super) fn most_violated(
        &mut self,
        qp: &DenseQp<'_>,
        tol: f64,
        x: &[f64],
    ) -> Option<(usize, f64)> {
        let (n, m) = (qp.n, qp.m);
        let xnorm = norm2(x);
        gemv(qp.c, m, n, x, &mut self.cx[..m]);
        self.cx_current = true;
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
    pub(super) fn dual_loop(
        &mut self,
        qp: &DenseQp<'_>,
        tol: f64,
        limit: usize,
        x: &mut [f64],
        iterations: &mut usize,
    ) -> LoopEnd {
        loop {
            // Step 1: choose a violated constraint p; none left means optimal
            // once the working set's KKT point is refined (if it needs it) and
            // the constraints set aside as degenerate hold.
            let Some((p, s)) = self.most_violated(qp, tol, x) else {
                if self.refine(qp, x) {
                    continue;
                }
                if !self.skipped_hold(qp, tol, x) {
                    return LoopEnd::Restart;
                }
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
                    // set pins p already. Refined, the set may hold p; a
                    // violation at the rounding level is rounding (see
                    // PINNED_TOL). Set p aside before any step for it.
                    if self.refine(qp, x) {
                        break;
                    }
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
                    self.refine(qp, x);
                    let viol = -self.slack(qp, p, s, x);
                    let b = Self::bound(qp, p, s);
                    if viol <= self.abs_tol(p, b, tol, norm2(x)) {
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
    pub(super) fn finish(&mut self, qp: &DenseQp<'_>) {
        let nc = qp.n + qp.m;
        self.active[..nc].fill(0);
        self.mult[..nc].fill(0.0);
        self.remember_older(qp);
        for k in 0..self.q {
            let p = self.ws_con[k];
            self.mult[p] = self.ws_sign[k] * self.u[k];
            let side = self.final_side(k);
            self.active[p] = if side > 0.0 { -1 } else { 1 };
            self.prev_con[k] = p;
            self.prev_sign[k] = side;
        }
        self.prev_len = self.q;
        self.prev_n = qp.n;
        self.prev_m = qp.m;
    }

    /// The side working-set member `k` is reported at: `+1` lower, `-1`
    /// upper (an equality by the sign of its multiplier).
    fn final_side(&self, k: usize) -> f64 {
        let lower = if self.ws_eq[k] {
            self.ws_sign[k] * self.u[k] >= 0.0
        } else {
            self.ws_sign[k] > 0.0
        };
        if lower { 1.0 } else { -1.0 }
    }

    /// Before the final working set replaces the previous one: whether the
    /// solves alternate (the final set matches the older one, of the solve
    /// before the previous, in more constraints and sides than the previous
    /// one), and the previous set becomes the older one.
    fn remember_older(&mut self, qp: &DenseQp<'_>) {
        // Mark the final set, count its common members with each saved one.
        for k in 0..self.q {
            self.mark[self.ws_con[k]] = self.final_side(k);
        }
        let common = |con: &[usize], sign: &[f64], len: usize, mark: &[f64]| {
            (0..len).filter(|&k| mark[con[k]] == sign[k]).count()
        };
        let same_shape = |n: usize, m: usize| n == qp.n && m == qp.m;
        let with_prev = if same_shape(self.prev_n, self.prev_m) {
            common(&self.prev_con, &self.prev_sign, self.prev_len, &self.mark)
        } else {
            0
        };
        let with_older = if same_shape(self.older_n, self.older_m) {
            common(
                &self.older_con,
                &self.older_sign,
                self.older_len,
                &self.mark,
            )
        } else {
            0
        };
        for k in 0..self.q {
            self.mark[self.ws_con[k]] = 0.0;
        }
        self.alternating = with_older > with_prev;
        let len = self.prev_len;
        self.older_con[..len].copy_from_slice(&self.prev_con[..len]);
        self.older_sign[..len].copy_from_slice(&self.prev_sign[..len]);
        (self.older_len, self.older_n, self.older_m) = (len, self.prev_n, self.prev_m);
    }
}

/// How the main loop ended.
pub(super) enum LoopEnd {
    /// With a final status.
    Done(DenseQpStatus),
    /// A degenerate constraint was set aside; solve again without it.
    Restart,
}

/// Whether some bound can never be met (`lo = +inf` or `hi = -inf`).
pub(super) fn has_unreachable_bound(qp: &DenseQp<'_>) -> bool {
    let bad_lo = |v: &f64| *v == f64::INFINITY;
    let bad_hi = |v: &f64| *v == f64::NEG_INFINITY;
    qp.lo.iter().any(bad_lo)
        || qp.xlo.iter().any(bad_lo)
        || qp.hi.iter().any(bad_hi)
        || qp.xhi.iter().any(bad_hi)
}

/// `1/2 x^T H x + g^T x`.
pub(super) fn objective(qp: &DenseQp<'_>, x: &[f64]) -> f64 {
    let n = qp.n;
    let mut quad = 0.0;
    for jc in 0..n {
        quad += x[jc] * dot(&qp.h[jc * n..(jc + 1) * n], x);
    }
    0.5 * quad + dot(qp.g, x)
}

/// `v <- R^{-T} v` for the working set's upper triangular `R` (column-major,
/// leading dimension `n`, its first `v.len()` columns): forward
/// substitution, row by row.
fn r_transpose_solve(r: &[f64], n: usize, v: &mut [f64]) {
    for i in 0..v.len() {
        let mut acc = v[i];
        for k in 0..i {
            acc -= r[k + i * n] * v[k];
        }
        v[i] = acc / r[i + i * n];
    }
}

/// `v <- R^{-1} v` for the same `R` as [`r_transpose_solve`]: back
/// substitution, row by row.
fn r_solve(r: &[f64], n: usize, v: &mut [f64]) {
    for i in (0..v.len()).rev() {
        let mut acc = v[i];
        for k in i + 1..v.len() {
            acc -= r[i + k * n] * v[k];
        }
        v[i] = acc / r[i + i * n];
    }
}
