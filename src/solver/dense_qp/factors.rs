//! The working-set factors `J = L^{-T} Q` and `R`: step directions, and
//! their updates by Givens rotations when a constraint is added or dropped.

// Dense linear algebra on column-major slices reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::solver::kernels::{axpy, gemv, gemv_t, wide_if};

impl DenseQpSolver {
    /// Step 2(a) of the paper: `d = J^T n_p`, `z = J_2 d_2`, `r = R^{-1} d_1`.
    pub(super) fn directions(&mut self, p: usize, s: f64) -> Directions {
        wide_if(
            self.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.directions_wide(p, s),
        )
    }

    /// [`Self::directions`], inlined into its vectorised caller.
    #[inline(always)]
    fn directions_wide(&mut self, p: usize, s: f64) -> Directions {
        let dependent = self.transformed_normal_wide(p, s);
        let (n, q) = (self.n, self.q);
        let j = &self.j[..n * n];
        let d = &self.d[..n];
        // z = J_2 d_2 (columns q..n of J).
        let z = &mut self.z[..n];
        gemv(&j[q * n..], n, n - q, &d[q..], z);
        // r = R^{-1} d_1 by column-oriented back substitution.
        let r = &self.r;
        let rv = &mut self.rv[..q];
        rv.copy_from_slice(&d[..q]);
        for i in (0..q).rev() {
            rv[i] /= r[i + i * n];
            let (head, tail) = rv.split_at_mut(i);
            axpy(-tail[0], &r[i * n..i * n + i], head);
        }
        dependent
    }

    /// `d = J^T n_p` alone (what adding `p` to the working set needs), and
    /// whether `n_p` depends on the working set's normals
    /// (`||d_2||^2 <= dep_tol^2 ||d||^2`, or not a number).
    pub(super) fn transformed_normal(&mut self, p: usize, s: f64) -> Directions {
        wide_if(
            self.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.transformed_normal_wide(p, s),
        )
    }

    /// [`Self::transformed_normal`], inlined into its vectorised caller.
    #[inline(always)]
    fn transformed_normal_wide(&mut self, p: usize, s: f64) -> Directions {
        self.ensure_j();
        let (n, q) = (self.n, self.q);
        let j = &self.j[..n * n];
        let d = &mut self.d[..n];
        if p < self.m {
            gemv_t(j, n, n, &self.np[..n], d);
        } else {
            // Box row: J^T (s e_i) is s times row i of J.
            let i = p - self.m;
            for (k, dk) in d.iter_mut().enumerate() {
                *dk = s * j[i + k * n];
            }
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
    pub(super) fn dual_step_length(&self) -> (f64, usize) {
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
    pub(super) fn dual_update(&mut self, t: f64) {
        for k in 0..self.q {
            let v = self.u[k] - t * self.rv[k];
            self.u[k] = if self.ws_eq[k] { v } else { v.max(0.0) };
        }
    }

    /// Primal update `x <- x + t z`.
    pub(super) fn primal_update(&mut self, t: f64, x: &mut [f64]) {
        axpy(t, &self.z[..self.n], x);
        self.refined = false;
        self.cx_current = false;
        self.unpin();
    }

    /// Clears the pinned flags: a constraint is set aside as pinned only at
    /// the point where it was found (see [`PINNED_TOL`]); once `x` moves it
    /// is a candidate again.
    pub(super) fn unpin(&mut self) {
        if self.any_pinned {
            self.pinned[..self.n + self.m].fill(false);
            self.any_pinned = false;
        }
    }

    /// Adds constraint `p` (side `s`, multiplier `up`) to the working set,
    /// using `d = J^T n_p` from [`Self::transformed_normal`]: Givens
    /// rotations zero `d_{q+1..n}` (applied to the columns of `J`), and `d_1`
    /// becomes the new last column of `R`.
    pub(super) fn add_constraint(&mut self, p: usize, s: f64, up: f64, eq: bool) {
        wide_if(
            self.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.add_constraint_wide(p, s, up, eq),
        );
    }

    /// [`Self::add_constraint`], inlined into its vectorised caller.
    #[inline(always)]
    fn add_constraint_wide(&mut self, p: usize, s: f64, up: f64, eq: bool) {
        self.refined = false;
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
        self.r[q * n..q * n + q + 1].copy_from_slice(&self.d[..=q]);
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
    pub(super) fn drop_constraint(&mut self, l: usize) {
        wide_if(
            self.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.drop_constraint_wide(l),
        );
    }

    /// [`Self::drop_constraint`], inlined into its vectorised caller.
    #[inline(always)]
    fn drop_constraint_wide(&mut self, l: usize) {
        self.refined = false;
        let (n, q) = (self.n, self.q);
        self.in_ws[self.ws_con[l]] = false;
        for k in l + 1..q {
            // Column k's first k + 1 entries (its part of R and the
            // subdiagonal entry the rotations below remove) move one left.
            self.r.copy_within(k * n..k * n + k + 1, (k - 1) * n);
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
}

/// Givens rotation `(c, s, h)` with `c a + s b = h`, `-s a + c b = 0`.
pub(super) fn givens(a: f64, b: f64) -> (f64, f64, f64) {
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
#[inline(always)]
pub(super) fn rotate_columns(a: &mut [f64], n: usize, k: usize, c: f64, s: f64) {
    let (left, right) = a.split_at_mut((k + 1) * n);
    let ca = &mut left[k * n..];
    let cb = &mut right[..n];
    for (va, vb) in ca.iter_mut().zip(cb.iter_mut()) {
        let (pa, pb) = (*va, *vb);
        *va = c * pa + s * pb;
        *vb = -s * pa + c * pb;
    }
}
