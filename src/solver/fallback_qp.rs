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
//! set afresh in its nullspace: `A_W^T = Q R` (Householder), `Z` the last
//! `n - w` columns of `Q`, the step `p = -Z (Z^T H Z)^{-1} Z^T g_x` and the
//! multipliers from `R lambda = Q_1^T (H p + g_x)`. O(n^3) per iteration,
//! fine for a fallback. The step never passes through `H^{-1} g_x`: the
//! range-space form `p = -H^{-1} g_x + H^{-1} A_W^T lambda` cancels two
//! terms of the size of the unconstrained minimiser, which far targets make
//! many orders larger than the step (a level whose task is 1e9 m away
//! missed its joint bounds by 0.2 that way), and the iterates drift off
//! the set's rows by that rounding.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::dense_qp::{DenseQp, DenseQpSettings, DenseQpSolver, DenseQpStatus};
use super::kernels::{
    axpy, cholesky, cholesky_solve, dot, householder_apply_qt, householder_complement,
    householder_qr,
};

/// A Cholesky pivot must exceed this times its diagonal entry.
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;

/// A member whose normal keeps at most this fraction of its norm outside
/// the span of the members before it is (numerically) dependent on them.
const DEPENDENT_MEMBER: f64 = 1e-10;

/// The multipliers solve `R lambda = Q_1^T (H p + g_x)`: member `k`'s is
/// rounded by about this times `||g_x|| / |R_kk|`. A far target makes
/// `g_x` many orders larger than the step, and a member dropped for a
/// negative multiplier within that rounding can send the iterate to another
/// vertex of the same objective to rounding, and back (a cycle, seen at
/// targets 1e11 m away). So a member dropped for such a sign that comes
/// back into the set ends the benefit of the doubt: from then on in the
/// solve, only a sign beyond the rounding drops a member. (Until then every
/// negative sign does, which resolves the small multipliers of boxes and
/// rows that the rounding of the large ones does not reach.)
const MULTIPLIER_NOISE: f64 = 16.0 * f64::EPSILON;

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
    /// `C x` of a feasibility check ([`Self::is_feasible`]).
    values: Vec<f64>,
    work: Work,
}

/// The iterations' workspace (all `n x n` matrices column-major).
#[derive(Debug)]
struct Work {
    /// The Cholesky factor of `H` (its positive definiteness, checked once),
    /// then of the reduced Hessian `Z^T H Z`.
    l: Vec<f64>,
    set: Vec<Member>,
    /// Constraints set aside at the current vertex (dependent on the set).
    skipped: Vec<bool>,
    /// The rounding of the multipliers at unit `|R_kk|`
    /// ([`MULTIPLIER_NOISE`]), the constraints dropped for a sign within
    /// their rounding, and whether one of them came back.
    noise: f64,
    doubted: Vec<bool>,
    tolerant: bool,
    /// `A_W^T` (the set's signed normals as columns), factorised in place
    /// into `R` and the Householder vectors (below the diagonal, with
    /// their leading entries in `v0` and their `2 / v^T v` in `beta`).
    normals: Vec<f64>,
    v0: Vec<f64>,
    beta: Vec<f64>,
    /// `Z`, `H Z`, and `Z^T g_x` then the reduced step `y`.
    z: Vec<f64>,
    hz: Vec<f64>,
    y: Vec<f64>,
    /// Multipliers, gradient `g_x = H x + g`, direction.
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
            values: vec![0.0; m],
            work: Work::new(n, m),
        }
    }

    /// Whether `x` satisfies every row and box of `qp` to `tol * (1 + |b|)`
    /// for the bound `b` it is checked against: as strict as the
    /// hierarchy's hard-row check of a joint bound, so that an answer that
    /// passes here is not failed there. (Evaluating `C_i x` itself rounds
    /// by about `eps ||C_i|| ||x||`, far below this.)
    ///
    /// `values` (at least `qp.m` entries) receives `C x`, formed column by
    /// column (each row's products added in the order of its columns).
    pub(super) fn is_feasible(qp: &DenseQp<'_>, x: &[f64], tol: f64, values: &mut [f64]) -> bool {
        let (n, m) = (qp.n, qp.m);
        let within = |v: f64, lo: f64, hi: f64| within(v, lo, hi, tol);
        let values = &mut values[..m];
        values.fill(0.0);
        for (column, &xj) in qp.c[..m * n].chunks_exact(m.max(1)).zip(x) {
            for (v, &c) in values.iter_mut().zip(column) {
                *v += c * xj;
            }
        }
        values
            .iter()
            .zip(qp.lo.iter().zip(qp.hi))
            .all(|(&v, (&lo, &hi))| within(v, lo, hi))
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
    #[inline(never)]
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
            if Self::is_feasible(qp, x, tol, &mut self.values) {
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
        if let Some(start) = start.filter(|s| Self::is_feasible(qp, s, tol, &mut self.values)) {
            for j in 0..n {
                x[j] = start[j] / d[j];
            }
            let primal = self.work.run(&scaled, x);
            unscale(d, x);
            if let Some(primal) = primal.filter(|_| Self::is_feasible(qp, x, tol, &mut self.values))
            {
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
            noise: 0.0,
            doubted: vec![false; n + m],
            tolerant: false,
            normals: vec![0.0; n * n],
            v0: vec![0.0; n],
            beta: vec![0.0; n],
            z: vec![0.0; n * n],
            hz: vec![0.0; n * n],
            y: vec![0.0; n],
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
        self.doubted[..n + m].fill(false);
        self.tolerant = false;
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
                self.tolerant |= self.doubted[member.index];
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
                .filter(|&(i, lambda)| {
                    let floor = if self.tolerant {
                        -self.noise(i, n)
                    } else {
                        0.0
                    };
                    lambda < floor || lambda.is_nan()
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match worst {
                None => return Some(iteration as u32 + 1),
                Some((i, lambda)) => {
                    let index = self.set.remove(i).index;
                    self.doubted[index] |= lambda >= -self.noise(i, n);
                    // Leaving the vertex: the rows set aside there may block
                    // again.
                    self.skipped[..n + m].fill(false);
                }
            }
        }
        None
    }

    /// The rounding of member `k`'s multiplier.
    fn noise(&self, k: usize, n: usize) -> f64 {
        self.noise / self.normals[k + k * n].abs()
    }

    /// The step `p` from `x` to the minimiser on the working set, and the
    /// multipliers (times the side) in `lambda`, in the set's nullspace
    /// (see the module docs): `H p + g_x = A_W^T lambda`, `A_W p = 0`.
    /// `false` if the last member's normal is (numerically) in the span of
    /// the others, or the reduced Hessian is not positive definite.
    fn newton_step(&mut self, qp: &DenseQp<'_>, x: &[f64]) -> bool {
        let (n, m) = (qp.n, qp.m);
        let w = self.set.len();
        let f = n - w;
        // g_x = H x + g.
        let grad = &mut self.grad[..n];
        grad.copy_from_slice(&qp.g[..n]);
        for j in 0..n {
            axpy(x[j], &qp.h[j * n..(j + 1) * n], grad);
        }
        self.noise = MULTIPLIER_NOISE * dot(grad, grad).sqrt();
        // A_W^T, then its Householder QR in place.
        let a = &mut self.normals[..n * w];
        a.fill(0.0);
        for (k, member) in self.set.iter().enumerate() {
            let c = &mut a[k * n..(k + 1) * n];
            if member.index < m {
                for j in 0..n {
                    c[j] = member.side * qp.c[member.index + j * m];
                }
            } else {
                c[member.index - m] = member.side;
            }
        }
        if !householder_qr(a, n, w, DEPENDENT_MEMBER, &mut self.v0, &mut self.beta) {
            return false;
        }
        householder_complement(a, n, w, &self.v0, &self.beta, &mut self.z);
        // The reduced Hessian Z^T H Z and its Cholesky factor.
        let h = MatRef::from_column_major_slice(&qp.h[..n * n], n, n);
        let zm = MatRef::from_column_major_slice(&self.z[..n * f], n, f);
        let hz = &mut self.hz[..n * f];
        matmul(
            MatMut::from_column_major_slice_mut(hz, n, f),
            Accum::Replace,
            h,
            zm,
            1.0,
            Par::Seq,
        );
        let rh = &mut self.l[..f * f];
        matmul(
            MatMut::from_column_major_slice_mut(rh, f, f),
            Accum::Replace,
            zm.transpose(),
            MatRef::from_column_major_slice(&self.hz[..n * f], n, f),
            1.0,
            Par::Seq,
        );
        if f > 0 && cholesky(rh, f, PIVOT_TOL).is_err() {
            return false;
        }
        // y = -(Z^T H Z)^{-1} Z^T g_x, p = Z y.
        let z = &self.z[..n * f];
        let y = &mut self.y[..f];
        for (c, yc) in y.iter_mut().enumerate() {
            *yc = -dot(&z[c * n..(c + 1) * n], grad);
        }
        if f > 0 {
            cholesky_solve(&self.l[..f * f], f, y);
        }
        let p = &mut self.p[..n];
        p.fill(0.0);
        for (c, &yc) in y.iter().enumerate() {
            axpy(yc, &z[c * n..(c + 1) * n], p);
        }
        // lambda = R^{-1} Q_1^T (H p + g_x), with H p = (H Z) y.
        let r = &mut self.grad[..n];
        for (c, &yc) in y.iter().enumerate() {
            axpy(yc, &self.hz[c * n..(c + 1) * n], r);
        }
        let a = &self.normals[..n * w];
        householder_apply_qt(a, n, w, &self.v0, &self.beta, r);
        let lambda = &mut self.lambda[..w];
        for k in (0..w).rev() {
            let mut s = r[k];
            for (j, &lj) in lambda.iter().enumerate().skip(k + 1) {
                s -= a[k + j * n] * lj;
            }
            lambda[k] = s / a[k + k * n];
        }
        p.iter().all(|v| v.is_finite()) && lambda.iter().all(|v| v.is_finite())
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

/// Whether `v` is within `[lo, hi]` to `tol * (1 + |b|)` for the bound `b`
/// it is checked against (the check of [`FallbackQp::is_feasible`]).
#[inline]
pub(super) fn within(v: f64, lo: f64, hi: f64, tol: f64) -> bool {
    v >= lo - tol * (1.0 + finite(lo)) && v <= hi + tol * (1.0 + finite(hi))
}

fn finite(b: f64) -> f64 {
    if b.is_finite() { b.abs() } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::test_support::{Lcg, OwnedQp};

    /// A QP whose optimum `x*` is known exactly: `n` variables in the box
    /// `[-1, 1]`, the first `n - free` of them at a bound of the box at
    /// `x*` with multipliers of size `scale`, the rest strictly inside; `m`
    /// general rows inactive at `x*` (and at the start `0`); `H` of rank
    /// `n / 2` plus `1e-6 I` (conditioned like 1e6, as a level QP is).
    struct Known {
        qp: OwnedQp,
        x_star: Vec<f64>,
    }

    impl Known {
        fn new(rng: &mut Lcg, n: usize, m: usize, free: usize, scale: f64) -> Self {
            let rank = n / 2;
            let b: Vec<f64> = (0..n * rank).map(|_| rng.range(-1.0, 1.0)).collect();
            let mut h = vec![0.0; n * n];
            for j in 0..n {
                for i in 0..n {
                    let s: f64 = (0..rank).map(|k| b[i + k * n] * b[j + k * n]).sum();
                    h[i + j * n] = s / n as f64 + if i == j { 1e-6 } else { 0.0 };
                }
            }
            let x_star: Vec<f64> = (0..n)
                .map(|j| {
                    if j < n - free {
                        if rng.range(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 }
                    } else {
                        rng.range(-0.5, 0.5)
                    }
                })
                .collect();
            // H x* + g = sum of lambda_j (signed normal e_j): +e_j at a
            // lower bound, -e_j at an upper one.
            let g: Vec<f64> = (0..n)
                .map(|j| {
                    let hx: f64 = (0..n).map(|i| h[j + i * n] * x_star[i]).sum();
                    let lambda = if j < n - free {
                        scale * rng.range(0.5, 1.5)
                    } else {
                        0.0
                    };
                    // x*_j = -1 (lower) gives +lambda, x*_j = 1 (upper) -lambda.
                    -hx - x_star[j] * lambda
                })
                .collect();
            let c: Vec<f64> = (0..m * n).map(|_| rng.range(-1.0, 1.0)).collect();
            let (mut lo, mut hi) = (vec![0.0; m], vec![0.0; m]);
            for i in 0..m {
                let cx: f64 = (0..n).map(|j| c[i + j * m] * x_star[j]).sum();
                lo[i] = cx.min(0.0) - 1.0;
                hi[i] = cx.max(0.0) + 1.0;
            }
            let qp = OwnedQp {
                n,
                m,
                h,
                g,
                c,
                lo,
                hi,
                xlo: vec![-1.0; n],
                xhi: vec![1.0; n],
            };
            Self { qp, x_star }
        }
    }

    /// From the feasible point `0`, the primal iterations end at the known
    /// optimum to 1e-9 with multipliers from 1 to 1e12 against a solution
    /// of size 1 (the unconstrained minimiser up to 1e18 away): the steps
    /// are taken in the working set's nullspace, not through the
    /// unconstrained minimiser. (The range-space steps this replaced missed
    /// by 7e-9 already at multipliers of 1.) Beyond that the multipliers of
    /// the small members are resolved only to `eps` times the large ones,
    /// which is where such a method ends.
    #[test]
    fn the_primal_iterations_find_the_optimum_of_a_far_unconstrained_minimiser() {
        let mut rng = Lcg(0x5eed_fa11);
        for scale in [1.0, 1e4, 1e8, 1e12] {
            for case in 0..12 {
                let (n, m) = (24, 10);
                let free = 2 + case % 7;
                let p = Known::new(&mut rng, n, m, free, scale);
                let mut work = Work::new(n, m);
                let mut x = vec![0.0; n];
                let iterations = work.run(&p.qp.qp(), &mut x);
                assert!(
                    iterations.is_some(),
                    "scale {scale:e}, case {case}: no optimum"
                );
                let miss = x
                    .iter()
                    .zip(&p.x_star)
                    .fold(0.0f64, |a, (x, s)| a.max((x - s).abs()));
                assert!(
                    miss <= 1e-9,
                    "scale {scale:e}, case {case}: |x - x*| = {miss:e}"
                );
            }
        }
    }
}
