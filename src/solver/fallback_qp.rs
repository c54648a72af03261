// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! The level QP's fallback when its backend gives up (infeasible, a
//! numerical error, the iteration cap) on a [`DenseQp`].
//!
//! The dual method of the dense backend (Goldfarb-Idnani) can call a
//! feasible problem infeasible at a degenerate vertex, where rounding makes
//! a dependent row look violated; the level QPs make that likely, since
//! they mix slack weights of 1e6 with a damping of 1e-6 (a Hessian
//! conditioned like 1e12). So the fallback first equilibrates the problem
//! (`x = D y`, `D = diag(H)^{-1/2}`, unit diagonal) and runs the dual method
//! again, cold. If that fails too and the level knows a feasible point (its
//! relaxed QPs always do: `z = 0` with each slack at the violation its row
//! has there), the primal active-set method runs from it. Every answer is
//! checked against the original rows before it is used. When none passes
//! but the dual method found an optimum to its own tolerance, that optimum
//! is the answer, and the hierarchy's hard-row check decides; otherwise
//! the backend's failure stands, so a failure is reported only when
//! neither method found a point. From the feasible point the primal method
//! keeps every iterate feasible: a step towards the minimiser on the
//! working set stops at the first constraint it would cross, which joins
//! the set; at the minimiser, a member with a multiplier of the wrong sign
//! leaves it. The objective never rises, and the iteration cap bounds the
//! zero-length steps of a degenerate vertex.
//!
//! Each iteration solves the equality-constrained problem on the working
//! set afresh by its Schur complement (`H = L L^T` once; `U = H^{-1} A_W^T`,
//! `S = A_W U`): O(w n^2) per iteration, fine for a fallback.

use super::dense_qp::{DenseQp, DenseQpSettings, DenseQpSolver, DenseQpStatus};
use super::kernels::{axpy, cholesky, cholesky_solve, dot};

/// A Cholesky pivot must exceed this times its diagonal entry.
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;

/// A row whose rate along the step is at most this times its norm and the
/// step's is moved only by rounding (the step is orthogonal to it up to
/// that): it does not block, so the set's normals stay independent.
const DEPENDENT: f64 = 1e-12;

/// A step whose largest entry is at most this times `1 + ||x||_inf` is
/// rounding: the iterate is at the working set's minimiser.
const ZERO_STEP: f64 = 1e-13;

/// One constraint of the working set: general row `i < m` or variable
/// `i - m`, on its lower (`+1`) or upper (`-1`) side.
#[derive(Debug, Clone, Copy)]
struct Member {
    index: usize,
    side: f64,
}

/// The fallback for problems of at most `n` variables and `m` general rows:
/// the equilibrated copy of the problem, a dual solver for it, and the
/// primal iterations' workspace.
#[derive(Debug)]
pub(super) struct FallbackQp {
    /// `D = diag(H)^{-1/2}`, and the problem in `y = D^{-1} x`.
    d: Vec<f64>,
    hs: Vec<f64>,
    gs: Vec<f64>,
    cs: Vec<f64>,
    xlo: Vec<f64>,
    xhi: Vec<f64>,
    /// The dense dual method, for the equilibrated problem.
    dual: DenseQpSolver,
    /// The dual method's first optimum, when it misses the check.
    dual_x: Vec<f64>,
    work: Work,
}

/// The iterations' workspace.
#[derive(Debug)]
struct Work {
    l: Vec<f64>,
    set: Vec<Member>,
    /// Constraints set aside at the current vertex (dependent on the set).
    skipped: Vec<bool>,
    /// Normals of the set (`n` each), `U = H^{-1} A_W^T`, `S`, multipliers,
    /// gradient, direction.
    normals: Vec<f64>,
    u: Vec<f64>,
    s: Vec<f64>,
    lambda: Vec<f64>,
    grad: Vec<f64>,
    p: Vec<f64>,
}

impl FallbackQp {
    pub(super) fn new(n: usize, m: usize) -> Self {
        Self {
            d: vec![0.0; n],
            hs: vec![0.0; n * n],
            gs: vec![0.0; n],
            cs: vec![0.0; m * n],
            xlo: vec![0.0; n],
            xhi: vec![0.0; n],
            dual: DenseQpSolver::new(n, m),
            dual_x: vec![0.0; n],
            work: Work::new(n, m),
        }
    }

    /// Whether `x` satisfies every row and box of `qp` to `tol * (1 + |b|)`
    /// for the bound `b` it is checked against: as strict as the
    /// hierarchy's hard-row check of a joint bound, so that an answer that
    /// passes here is not failed there. (Evaluating `C_i x` itself rounds
    /// by about `eps ||C_i|| ||x||`, far below this.)
    pub(super) fn is_feasible(qp: &DenseQp<'_>, x: &[f64], tol: f64) -> bool {
        let (n, m) = (qp.n, qp.m);
        let within = |v: f64, lo: f64, hi: f64| {
            v >= lo - tol * (1.0 + finite(lo)) && v <= hi + tol * (1.0 + finite(hi))
        };
        (0..m).all(|i| within(row(qp, i, x), qp.lo[i], qp.hi[i]))
            && (0..n).all(|j| within(x[j], qp.xlo[j], qp.xhi[j]))
    }

    /// Solves `qp` after its backend gave up: the dual method again, cold,
    /// on the equilibrated problem (see the module docs), then, if `start`
    /// is a feasible point, the primal method from there. On success `x` is
    /// the optimum and the iterations are returned. When no answer holds
    /// every row to `tol` but the dual method found an optimum to its own
    /// (relative) tolerance, that optimum is returned: the hierarchy's
    /// hard-row check, which measures a joint bound from the joint's bound
    /// rather than from the level's shifted one, has the last word. `None`
    /// when neither method found an optimum: the backend's failure then
    /// stands.
    pub(super) fn solve(
        &mut self,
        qp: &DenseQp<'_>,
        start: Option<&[f64]>,
        x: &mut [f64],
        tol: f64,
    ) -> Option<u32> {
        let (n, m) = (qp.n, qp.m);
        if !self.equilibrate(qp) {
            return None;
        }
        let scaled = DenseQp {
            n,
            m,
            h: &self.hs[..n * n],
            g: &self.gs[..n],
            c: &self.cs[..m * n],
            lo: qp.lo,
            hi: qp.hi,
            xlo: &self.xlo[..n],
            xhi: &self.xhi[..n],
        };
        let d = &self.d[..n];
        // The dual method's optimum holds each row to `t (|b| + ||c|| ||y||)`
        // (in the equilibrated problem), the check to `tol (1 + |b|)`: when
        // the first answer misses the check, the second solve takes the
        // tolerance down to what the check needs at that answer's scale.
        let mut t = DenseQpSettings::DEFAULT_FEASIBILITY_TOLERANCE;
        let mut iterations = 0;
        let mut dual_optimum = None;
        for _ in 0..2 {
            let settings = DenseQpSettings::default().with_feasibility_tolerance(t);
            let Some(info) = self
                .dual
                .solve(&scaled, &settings, x)
                .ok()
                .filter(|info| info.status == DenseQpStatus::Optimal)
            else {
                break;
            };
            iterations += info.iterations as u32;
            let spread =
                max_row_norm(&scaled).max(1.0) * x.iter().map(|v| v * v).sum::<f64>().sqrt();
            unscale(d, x);
            if Self::is_feasible(qp, x, tol) {
                return Some(iterations);
            }
            if dual_optimum.is_none() {
                self.dual_x[..n].copy_from_slice(x);
                dual_optimum = Some(iterations);
            }
            let tighter = tol / (1.0 + spread);
            if tighter.is_nan() || tighter >= t {
                break;
            }
            t = tighter;
        }
        if let Some(start) = start.filter(|s| Self::is_feasible(qp, s, tol)) {
            for j in 0..n {
                x[j] = start[j] / d[j];
            }
            let primal = self.work.run(&scaled, x);
            unscale(d, x);
            if let Some(primal) = primal.filter(|_| Self::is_feasible(qp, x, tol)) {
                return Some(primal);
            }
        }
        // The dual method's first optimum (in the problem's own scaling).
        let dual = dual_optimum?;
        x.copy_from_slice(&self.dual_x[..n]);
        Some(dual)
    }

    /// `D = diag(H)^{-1/2}` and the problem in `y = D^{-1} x`; `false` for a
    /// diagonal entry that is not positive and finite.
    fn equilibrate(&mut self, qp: &DenseQp<'_>) -> bool {
        let (n, m) = (qp.n, qp.m);
        let d = &mut self.d[..n];
        for j in 0..n {
            let hjj = qp.h[j + j * n];
            if !(hjj > 0.0 && hjj.is_finite()) {
                return false;
            }
            d[j] = 1.0 / hjj.sqrt();
        }
        for j in 0..n {
            for i in 0..n {
                self.hs[i + j * n] = qp.h[i + j * n] * d[i] * d[j];
            }
            self.gs[j] = qp.g[j] * d[j];
            self.xlo[j] = qp.xlo[j] / d[j];
            self.xhi[j] = qp.xhi[j] / d[j];
            for i in 0..m {
                self.cs[i + j * m] = qp.c[i + j * m] * d[j];
            }
        }
        true
    }
}

/// `x <- D y` in place.
fn unscale(d: &[f64], x: &mut [f64]) {
    for (x, d) in x.iter_mut().zip(d) {
        *x *= d;
    }
}

impl Work {
    fn new(n: usize, m: usize) -> Self {
        Self {
            l: vec![0.0; n * n],
            set: Vec::with_capacity(n),
            skipped: vec![false; n + m],
            normals: vec![0.0; n * n],
            u: vec![0.0; n * n],
            s: vec![0.0; n * n],
            lambda: vec![0.0; n],
            grad: vec![0.0; n],
            p: vec![0.0; n],
        }
    }
}

impl Work {
    /// The primal iterations from the feasible point `x`.
    fn run(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> Option<u32> {
        let (n, m) = (qp.n, qp.m);
        let l = &mut self.l[..n * n];
        l.copy_from_slice(qp.h);
        cholesky(l, n, PIVOT_TOL).ok()?;
        self.set.clear();
        self.skipped[..n + m].fill(false);
        let cap = 4 * (n + m) + 10;
        for iteration in 0..cap {
            if !self.newton_step(qp, x) {
                // The member just added is (numerically) in the span of the
                // others, at its bound: set it aside; the set's rows keep
                // it there to rounding.
                let member = self.set.pop()?;
                self.skipped[member.index] = true;
                continue;
            }
            // Ratio test along p: the first constraint outside the set it
            // would cross.
            let p = &self.p[..n];
            let p_norm = p.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let x_norm = x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let mut alpha = 1.0;
            let mut blocking = None;
            // A full set (n independent normals) or a step at rounding level:
            // the step is zero in exact arithmetic, so it moves nothing and
            // blocks on nothing.
            let moving = self.set.len() < n && p_norm > ZERO_STEP * (1.0 + x_norm);
            for i in (0..m + n).filter(|_| moving) {
                if self.skipped[i] || self.set.iter().any(|s| s.index == i) {
                    continue;
                }
                let (lo, hi) = bounds(qp, i);
                let (v, d, norm) = if i < m {
                    (row(qp, i, x), row(qp, i, p), row_norm(qp, i))
                } else {
                    (x[i - m], p[i - m], 1.0)
                };
                let (bound, side) = if d > 0.0 { (hi, -1.0) } else { (lo, 1.0) };
                // A row the step moves along only by rounding is (nearly) in
                // the span of the set's normals: it stays where it is.
                if d.abs() <= DEPENDENT * norm * p_norm || !bound.is_finite() {
                    continue;
                }
                let a = ((bound - v) / d).max(0.0);
                if a < alpha {
                    alpha = a;
                    blocking = Some(Member { index: i, side });
                }
            }
            if moving {
                axpy(alpha, &self.p[..n], x);
            }
            if let Some(member) = blocking {
                if self.set.len() >= n {
                    return None;
                }
                self.set.push(member);
                continue;
            }
            // At the set's minimiser: drop the most negative multiplier, or
            // stop.
            let worst = (0..self.set.len())
                .filter(|&i| {
                    let (lo, hi) = bounds(qp, self.set[i].index);
                    lo != hi
                })
                .map(|i| (i, self.lambda[i]))
                .filter(|&(_, lambda)| lambda < 0.0 || lambda.is_nan())
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match worst {
                None => return Some(iteration as u32 + 1),
                Some((i, _)) => {
                    self.set.remove(i);
                    // Leaving the vertex: the rows set aside there may block
                    // again.
                    self.skipped[..n + m].fill(false);
                }
            }
        }
        None
    }

    /// The step `p` from `x` to the minimiser on the working set, and the
    /// multipliers (times the side) in `lambda`: with `g_x = H x + g`,
    /// `p = -H^{-1} g_x + U lambda`, `S lambda = A_W H^{-1} g_x` (the step
    /// keeps `A_W p = 0`).
    fn newton_step(&mut self, qp: &DenseQp<'_>, x: &[f64]) -> bool {
        let (n, m) = (qp.n, qp.m);
        let w = self.set.len();
        let l = &self.l[..n * n];
        // g_x = H x + g, then H^{-1} g_x into p (negated below).
        let grad = &mut self.grad[..n];
        grad.copy_from_slice(&qp.g[..n]);
        for j in 0..n {
            axpy(x[j], &qp.h[j * n..(j + 1) * n], grad);
        }
        let p = &mut self.p[..n];
        p.copy_from_slice(grad);
        cholesky_solve(l, n, p);
        // Normals (signed) and U = H^{-1} A_W^T.
        for (k, member) in self.set.iter().enumerate() {
            let c = &mut self.normals[k * n..(k + 1) * n];
            c.fill(0.0);
            if member.index < m {
                for j in 0..n {
                    c[j] = member.side * qp.c[member.index + j * m];
                }
            } else {
                c[member.index - m] = member.side;
            }
            let u = &mut self.u[k * n..(k + 1) * n];
            u.copy_from_slice(c);
            cholesky_solve(l, n, u);
        }
        let s = &mut self.s[..w * w];
        for b in 0..w {
            for a in b..w {
                s[a + b * w] = dot(
                    &self.normals[a * n..(a + 1) * n],
                    &self.u[b * n..(b + 1) * n],
                );
            }
        }
        if w > 0 && cholesky(s, w, PIVOT_TOL).is_err() {
            return false;
        }
        // lambda = S^{-1} A_W H^{-1} g_x (for the signed normals).
        let lambda = &mut self.lambda[..w];
        for k in 0..w {
            lambda[k] = dot(&self.normals[k * n..(k + 1) * n], p);
        }
        if w > 0 {
            cholesky_solve(s, w, lambda);
        }
        for v in p.iter_mut() {
            *v = -*v;
        }
        for k in 0..w {
            axpy(lambda[k], &self.u[k * n..(k + 1) * n], p);
        }
        p.iter().all(|v| v.is_finite())
    }
}

/// Lower and upper bound of constraint `i` (general rows, then variables).
fn bounds(qp: &DenseQp<'_>, i: usize) -> (f64, f64) {
    if i < qp.m {
        (qp.lo[i], qp.hi[i])
    } else {
        (qp.xlo[i - qp.m], qp.xhi[i - qp.m])
    }
}

/// `C_i x` for general row `i`.
fn row(qp: &DenseQp<'_>, i: usize, x: &[f64]) -> f64 {
    let m = qp.m;
    (0..qp.n).map(|j| qp.c[i + j * m] * x[j]).sum()
}

/// `||C_i||` for general row `i`.
fn row_norm(qp: &DenseQp<'_>, i: usize) -> f64 {
    let m = qp.m;
    (0..qp.n)
        .map(|j| qp.c[i + j * m] * qp.c[i + j * m])
        .sum::<f64>()
        .sqrt()
}

/// The largest `||C_i||` of `qp`'s general rows (box rows have norm 1).
fn max_row_norm(qp: &DenseQp<'_>) -> f64 {
    (0..qp.m).map(|i| row_norm(qp, i)).fold(0.0, f64::max)
}

fn finite(b: f64) -> f64 {
    if b.is_finite() { b.abs() } else { 0.0 }
}
