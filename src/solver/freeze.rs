//! Freezing the rows that block a level: after a level is solved, the rows
//! of its final working set that no motion left to the levels below can
//! move join the nullspace those levels work in
//! ([`HqpSettings::freeze_blocking_rows`](super::HqpSettings::freeze_blocking_rows)).
//!
//! Below a level whose tasks conflict with its limits, the joints it pressed
//! to their velocity bounds stay there: every lower level's QP would
//! otherwise rebuild that vertex row by row (tens of dual iterations per
//! level and tick on the bench's conflicting chains), to find that it has
//! no freedom left. Escande, Mansard and Wieber (2014) make a level's active
//! inequalities equalities for the levels below for the same reason; here
//! only the rows that provably cannot move are frozen, so the levels below
//! keep every direction they could use.
//!
//! **Which rows.** Let `d_i` be the normal of candidate row `i` (a member
//! of the level's final working set, at its bound on side `s_i`) in the
//! nullspace left after the level's own tasks. A direction `y` of that
//! nullspace keeps the candidate feasible when `s_i d_i^T y >= 0`. If
//! weights `lambda >= 0` with `sum_i lambda_i s_i d_i = 0` exist, then along
//! every `y` that keeps all candidates feasible each term
//! `lambda_i s_i d_i^T y` is `>= 0` and they sum to zero, so every row with
//! `lambda_i > 0` stays where it is: it can be frozen without taking a
//! usable direction from anybody. The level's KKT multipliers are such
//! weights up to the damping's share (stationarity gives
//! `sum_i lambda_i s_i d_i = mu Z^T z`, the damping's force projected on the
//! new nullspace); their projection onto the nullspace of `[s_i d_i]`
//! removes it. Rows whose projected weight exceeds [`FREEZE_WEIGHT`] of the
//! largest are frozen; if a weight comes out below `-FREEZE_WEIGHT` of it,
//! the multipliers were no such certificate and nothing is frozen. An
//! equality row (`lo == hi`) is fixed whatever the levels below do: it is
//! frozen, and its weight may have either sign.
//!
//! **What changes below.** The levels below get fewer free directions, none
//! that they could have used; their damping `mu_k = damping ||A_k Z||_F^2`
//! is relative to the directions left (as it always is), so an answer may
//! move by the damping's share where a level keeps some freedom.

use faer::Mat;

use super::kernels::{WIDE_MIN_N, dot, zeros_padded};
use super::nullspace::Nullspace;
use super::rows::ConstraintStack;

/// From this many free directions on, a level freezes the rows that block
/// it: below, the multipliers cost more than the QPs they save, and an
/// arm keeps its answers to the bit.
pub(super) const FREEZE_MIN_FREE: usize = WIDE_MIN_N;

/// A row is frozen when its projected weight exceeds this share of the
/// largest; a weight below minus this share means no certificate.
const FREEZE_WEIGHT: f64 = 1e-6;

/// A member of a level's final working set: a candidate for freezing.
#[derive(Debug, Clone, Copy)]
pub(super) struct Blocking {
    /// Its row in the constraint stack.
    pub(super) row: usize,
    /// `+1` at its lower bound, `-1` at its upper one.
    pub(super) side: f64,
    /// Its multiplier on that side (`>= 0` at a KKT point), in any units
    /// common to the level's candidates.
    pub(super) weight: f64,
    /// `lo == hi` at the level: fixed whatever the levels below do.
    pub(super) equality: bool,
}

/// The candidates of the level just solved and the workspace that decides
/// which of them to freeze, sized at build for `n` joints.
#[derive(Debug)]
pub(super) struct Freezer {
    candidates: Vec<Blocking>,
    /// `s_i d_i^T` as rows (`w x free`), then the frozen ones first.
    normals: Mat<f64>,
    /// The same, column-major with stride `w`, for the QR.
    d: Vec<f64>,
    weights: Vec<f64>,
    v: Vec<f64>,
    beta: Vec<f64>,
}

impl Freezer {
    /// Storage for `n` joints (a working set has at most `n` members).
    pub(super) fn new(n: usize) -> Self {
        Self {
            candidates: Vec::with_capacity(n),
            normals: zeros_padded(n, n),
            d: vec![0.0; n * n],
            weights: vec![0.0; n],
            v: vec![0.0; n * n],
            beta: vec![0.0; n],
        }
    }

    /// The candidates, to be cleared and filled by the level just solved.
    pub(super) fn candidates(&mut self) -> &mut Vec<Blocking> {
        &mut self.candidates
    }

    /// Freezes the candidates that no motion in `basis` (the nullspace
    /// already shrunk by the level's tasks) can move, as the module docs
    /// say: flags them in `frozen` (one entry per row of `stack`) and
    /// shrinks `basis` by their normals. Returns how many were frozen.
    pub(super) fn freeze(
        &mut self,
        stack: &ConstraintStack,
        basis: &mut Nullspace,
        frozen: &mut [bool],
        rank_tolerance: f64,
        rank_floor: f64,
    ) -> usize {
        let w = self.candidates.len();
        let free = basis.free();
        if w == 0 || free == 0 {
            return 0;
        }
        for (i, b) in self.candidates.iter().enumerate() {
            for j in 0..free {
                self.normals[(i, j)] = b.side * stack.row_times(b.row, basis.column(j));
            }
        }
        let d = &mut self.d[..w * free];
        for j in 0..free {
            d[j * w..(j + 1) * w].copy_from_slice(&self.normals.col_as_slice(j)[..w]);
        }
        let weights = &mut self.weights[..w];
        for (x, b) in weights.iter_mut().zip(&self.candidates) {
            *x = b.weight;
        }
        // The weights' part in the row space of [s_i d_i] is what makes
        // their combination nonzero: take it out.
        project_off_columns(
            d,
            w,
            free,
            rank_tolerance,
            &mut self.v,
            &mut self.beta,
            weights,
        );
        let largest = weights.iter().fold(0.0f64, |a, &x| a.max(x.abs()));
        let floor = FREEZE_WEIGHT * largest;
        let certificate = weights
            .iter()
            .zip(&self.candidates)
            .all(|(&x, b)| b.equality || x >= -floor);
        // (A NaN weight fails both tests.)
        if largest.is_nan() || largest <= 0.0 || !certificate {
            return 0;
        }
        let mut f = 0;
        for (i, (&weight, b)) in weights.iter().zip(&self.candidates).enumerate() {
            if b.equality || weight > floor {
                frozen[b.row] = true;
                for j in 0..free {
                    self.normals[(f, j)] = self.normals[(i, j)];
                }
                f += 1;
            }
        }
        if f > 0 {
            basis.shrink(&self.normals, f, rank_tolerance, rank_floor);
        }
        f
    }
}

/// Projects `x` (length `w`) onto the orthogonal complement of the span of
/// the `c` columns of `a` (`w x c`, column-major with stride `w`;
/// destroyed), found by a Householder QR with column pivoting that stops at
/// a column of norm at most `tol` times the first pivot's. `v`
/// (`w x min(w, c)`) and `beta` hold the reflectors. Returns the rank found.
pub(super) fn project_off_columns(
    a: &mut [f64],
    w: usize,
    c: usize,
    tol: f64,
    v: &mut [f64],
    beta: &mut [f64],
    x: &mut [f64],
) -> usize {
    let mut rank = 0;
    let mut threshold = 0.0;
    for t in 0..w.min(c) {
        // Pivot: the remaining column of largest norm (rows t..w).
        let (mut p, mut best) = (t, -1.0);
        for col in t..c {
            let tail = &a[col * w + t..(col + 1) * w];
            let norm2 = dot(tail, tail);
            if norm2 > best {
                (p, best) = (col, norm2);
            }
        }
        let norm = best.sqrt();
        if t == 0 {
            threshold = tol * norm;
        }
        if norm.is_nan() || norm <= threshold {
            break;
        }
        if p != t {
            for i in 0..w {
                a.swap(i + p * w, i + t * w);
            }
        }
        let vt = &mut v[t * w..(t + 1) * w];
        vt[t..].copy_from_slice(&a[t * w + t..(t + 1) * w]);
        let alpha = if vt[t] >= 0.0 { -norm } else { norm };
        vt[t] -= alpha;
        let vv = dot(&vt[t..], &vt[t..]);
        if vv.is_nan() || vv <= 0.0 {
            break;
        }
        beta[t] = 2.0 / vv;
        for col in t + 1..c {
            reflect(&vt[t..], beta[t], &mut a[col * w + t..(col + 1) * w]);
        }
        reflect(&vt[t..], beta[t], &mut x[t..]);
        rank += 1;
    }
    // x is Q^T x0 now: drop its part in the span, and go back.
    x[..rank].fill(0.0);
    for t in (0..rank).rev() {
        reflect(&v[t * w + t..(t + 1) * w], beta[t], &mut x[t..]);
    }
    rank
}

/// `y <- (I - beta v v^T) y`.
fn reflect(v: &[f64], beta: f64, y: &mut [f64]) {
    let s = beta * dot(v, y);
    for (yi, &vi) in y.iter_mut().zip(v) {
        *yi -= s * vi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::test_support::Lcg;

    /// `A^T x` for `a` (`w x c`, column-major).
    fn at_times(a: &[f64], w: usize, c: usize, x: &[f64]) -> Vec<f64> {
        (0..c).map(|j| dot(&a[j * w..(j + 1) * w], x)).collect()
    }

    /// Over random shapes, ranks (dependent columns, zero columns) and
    /// scales: the projection is orthogonal to every column, leaves a
    /// vector already orthogonal to them as it is, the rank is the
    /// construction's, and what it removed lies in the columns' span (the
    /// projection of the removed part is zero).
    #[test]
    fn the_projection_is_onto_the_complement_of_the_columns() {
        let mut rng = Lcg(17);
        for case in 0..300 {
            let w = 1 + (rng.range(0.0, 12.0) as usize);
            let c = 1 + (rng.range(0.0, 12.0) as usize);
            let r = (rng.range(0.0, (w.min(c) + 1) as f64) as usize).min(w.min(c));
            let scale = 10f64.powf(rng.range(-6.0, 6.0));
            // A = B C with B w x r, C r x c: rank r.
            let b: Vec<f64> = (0..w * r).map(|_| rng.range(-1.0, 1.0)).collect();
            let cm: Vec<f64> = (0..r * c).map(|_| rng.range(-1.0, 1.0)).collect();
            let mut a = vec![0.0; w * c];
            for j in 0..c {
                for k in 0..r {
                    for i in 0..w {
                        a[i + j * w] += scale * b[i + k * w] * cm[k + j * r];
                    }
                }
            }
            let x0: Vec<f64> = (0..w).map(|_| rng.range(-1.0, 1.0)).collect();
            let (mut v, mut beta) = (vec![0.0; w * w.min(c)], vec![0.0; w.min(c)]);
            let mut x = x0.clone();
            let rank = project_off_columns(&mut a.clone(), w, c, 1e-10, &mut v, &mut beta, &mut x);
            assert_eq!(rank, r, "case {case}: {w} x {c} of rank {r}");
            let norm_a = a.iter().map(|y| y * y).sum::<f64>().sqrt();
            for (j, p) in at_times(&a, w, c, &x).iter().enumerate() {
                assert!(
                    p.abs() <= 1e-12 * norm_a.max(1e-300),
                    "case {case}, column {j}: {p}"
                );
            }
            let mut again = x.clone();
            project_off_columns(&mut a.clone(), w, c, 1e-10, &mut v, &mut beta, &mut again);
            for (p, q) in again.iter().zip(&x) {
                assert!((p - q).abs() <= 1e-12, "case {case}: not idempotent");
            }
            let mut removed: Vec<f64> = x0.iter().zip(&x).map(|(p, q)| p - q).collect();
            project_off_columns(&mut a.clone(), w, c, 1e-10, &mut v, &mut beta, &mut removed);
            assert!(
                removed.iter().all(|p| p.abs() <= 1e-12),
                "case {case}: {removed:?}"
            );
        }
    }
}
