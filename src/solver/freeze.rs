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

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

use super::kernels::{
    BLOCKED_CHOLESKY_MIN_N, WIDE_MIN_N, cholesky, cholesky_blocked, cholesky_scratch_bytes,
    cholesky_solve, dot, householder_vector, wide, zeros_padded,
};
use super::nullspace::Nullspace;
use super::rows::ConstraintStack;

/// From this many free directions on, a level freezes the rows that block
/// it: below, the multipliers cost more than the QPs they save, and an
/// arm keeps its answers to the bit.
pub(super) const FREEZE_MIN_FREE: usize = WIDE_MIN_N;

/// A row is frozen when its projected weight exceeds this share of the
/// largest; a weight below minus this share means no certificate.
pub(super) const FREEZE_WEIGHT: f64 = 1e-6;

/// The rows frozen so far in a solve, one flag per row of the constraint
/// stack.
#[derive(Debug)]
pub(super) struct FrozenRows {
    flags: Vec<bool>,
    any: bool,
}

impl FrozenRows {
    /// No row frozen, for a stack of `rows` rows.
    pub(super) fn new(rows: usize) -> Self {
        Self {
            flags: vec![false; rows],
            any: false,
        }
    }

    /// Whether row `r` is frozen.
    #[inline(always)]
    pub(super) fn contains(&self, r: usize) -> bool {
        self.any && self.flags[r]
    }

    /// Whether any row is.
    #[inline(always)]
    pub(super) fn any(&self) -> bool {
        self.any
    }

    /// Thaws every row (at the start of a solve).
    #[inline]
    pub(super) fn clear(&mut self) {
        if self.any {
            self.flags.fill(false);
            self.any = false;
        }
    }

    /// Freezes row `r`.
    pub(super) fn insert(&mut self, r: usize) {
        self.flags[r] = true;
        self.any = true;
    }
}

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
    /// `[s_i d_i]^T` (`w x free`, column-major with stride `w`), and the
    /// copy the QR works on.
    normals_t: Vec<f64>,
    d: Vec<f64>,
    /// The candidates' joints when they are all plain joint bounds, and
    /// their sides.
    joints: Vec<usize>,
    sides: Vec<f64>,
    /// The candidates frozen (their indices), and their normals as rows
    /// (`f x free`) for the nullspace update.
    picked: Vec<usize>,
    normals: Mat<f64>,
    weights: Vec<f64>,
    v: Vec<f64>,
    beta: Vec<f64>,
    /// The Gram matrix `[s_i d_i]^T [s_i d_i]`'s factor, and a vector of
    /// the free directions.
    gram: Vec<f64>,
    y: Vec<f64>,
    /// Scratch of the Gram matrix's blocked factorisation (its diagonal,
    /// faer's memory).
    gram_diag: Vec<f64>,
    gram_stack: Vec<std::mem::MaybeUninit<u8>>,
}

impl Freezer {
    /// Storage for `n` joints (a working set has at most `n` members).
    pub(super) fn new(n: usize) -> Self {
        Self {
            candidates: Vec::with_capacity(n),
            normals_t: vec![0.0; n * n],
            d: vec![0.0; n * n],
            joints: Vec::with_capacity(n),
            sides: vec![0.0; n],
            picked: Vec::with_capacity(n),
            normals: zeros_padded(n, n),
            weights: vec![0.0; n],
            v: vec![0.0; n * n],
            beta: vec![0.0; n],
            gram: vec![0.0; n * n],
            y: vec![0.0; n],
            gram_diag: vec![0.0; n],
            gram_stack: vec![std::mem::MaybeUninit::new(0); cholesky_scratch_bytes(n)],
        }
    }

    /// The candidates, to be cleared and filled by the level just solved.
    pub(super) fn candidates(&mut self) -> &mut Vec<Blocking> {
        &mut self.candidates
    }

    /// Freezes the candidates that no motion in `basis` (the nullspace
    /// already shrunk by the level's tasks) can move, as the module docs
    /// say: adds them to `frozen` and shrinks `basis` by their normals.
    /// Returns how many were frozen.
    pub(super) fn freeze(
        &mut self,
        stack: &ConstraintStack,
        basis: &mut Nullspace,
        frozen: &mut FrozenRows,
        rank_tolerance: f64,
        rank_floor: f64,
    ) -> usize {
        let w = self.candidates.len();
        let free = basis.free();
        if w == 0 || free == 0 {
            return 0;
        }
        wide(
            #[inline(always)]
            || self.freeze_wide(stack, basis, frozen, rank_tolerance, rank_floor),
        )
    }

    /// [`Self::freeze`] past its guard, inlined into its vectorised caller.
    #[inline(always)]
    fn freeze_wide(
        &mut self,
        stack: &ConstraintStack,
        basis: &mut Nullspace,
        frozen: &mut FrozenRows,
        rank_tolerance: f64,
        rank_floor: f64,
    ) -> usize {
        let (w, free) = (self.candidates.len(), basis.free());
        // [s_i d_i]^T, column-major (w x free): for candidates that are all
        // plain joint bounds (a whole-body vertex), `d_i` is the row of `Z`
        // at the joint, gathered column by column.
        let normals = &mut self.normals_t[..w * free];
        self.joints.clear();
        if w <= self.sides.len() {
            self.joints
                .extend(self.candidates.iter().map_while(|b| stack.joint_of(b.row)));
        }
        if self.joints.len() == w {
            let (sides, joints) = (&mut self.sides[..w], &self.joints[..w]);
            for (s, b) in sides.iter_mut().zip(&self.candidates) {
                *s = b.side;
            }
            for (j, out) in normals.chunks_exact_mut(w).enumerate() {
                let column = basis.column(j);
                for ((o, &s), &i) in out.iter_mut().zip(sides.iter()).zip(joints) {
                    *o = s * column[i];
                }
            }
        } else {
            for (j, out) in normals.chunks_exact_mut(w).enumerate() {
                let column = basis.column(j);
                for (o, b) in out.iter_mut().zip(&self.candidates) {
                    *o = b.side * stack.row_times(b.row, column);
                }
            }
        }
        let weights = &mut self.weights[..w];
        for (x, b) in weights.iter_mut().zip(&self.candidates) {
            *x = b.weight;
        }
        // The weights' part in the row space of [s_i d_i] is what makes
        // their combination nonzero: take it out. With more candidates than
        // free directions (a vertex) and `[s_i d_i]` well conditioned, by
        // its Gram matrix; else by the QR.
        let gram = GramScratch {
            gram: &mut self.gram,
            y: &mut self.y,
            diag: &mut self.gram_diag,
            stack: &mut self.gram_stack,
        };
        if !(w > free && project_by_gram(normals, w, free, gram, weights)) {
            // (The QR destroys its matrix: a copy.)
            let d = &mut self.d[..w * free];
            d.copy_from_slice(normals);
            project_off_columns(
                d,
                w,
                free,
                rank_tolerance,
                &mut self.v,
                &mut self.beta,
                weights,
            );
        }
        let largest = weights.iter().fold(0.0f64, |a, &x| a.max(x.abs()));
        let floor = FREEZE_WEIGHT * largest;
        let certificate = weights
            .iter()
            .zip(&self.candidates)
            .all(|(&x, b)| b.equality || x >= -floor);
        // (A NaN weight fails the certificate.)
        if largest.is_nan() || largest <= 0.0 || !certificate {
            return 0;
        }
        self.picked.clear();
        for (i, (&weight, b)) in weights.iter().zip(&self.candidates).enumerate() {
            if b.equality || weight > floor {
                frozen.insert(b.row);
                self.picked.push(i);
            }
        }
        let f = self.picked.len();
        for (j, column) in normals.chunks_exact(w).enumerate() {
            let out = self.normals.col_as_slice_mut(j);
            for (o, &i) in out.iter_mut().zip(&self.picked) {
                *o = column[i];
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
/// destroyed): Householder reflectors are built column by column, each
/// column first reflected by those before it; a column whose part below
/// the rows taken is at most `tol` times its length lies in their span (to
/// `tol`) and adds none. `v` (`w x min(w, c)`) and `beta` hold the
/// reflectors. Returns the dimension of the span found. (No pivoting: only
/// the span is wanted, not a rank-revealing order, and the pivots' norm
/// updates would double the cost.)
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
    for col in 0..c {
        if rank == w {
            break;
        }
        let column = &mut a[col * w..(col + 1) * w];
        for t in 0..rank {
            reflect(&v[t * w + t..(t + 1) * w], beta[t], &mut column[t..]);
        }
        // (Reflections keep the length.)
        let full = dot(column, column).sqrt();
        let tail = dot(&column[rank..], &column[rank..]).sqrt();
        if tail.is_nan() || tail <= tol * full {
            continue;
        }
        let t = rank;
        let vt = &mut v[t * w..(t + 1) * w];
        // (A zero `beta`: `v^T v` not positive, or not a number.)
        beta[t] = householder_vector(&column[t..], tail, t, vt);
        if beta[t] == 0.0 {
            continue;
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

/// Pivots of the Gram matrix below this share of their diagonal send
/// [`project_by_gram`] to the QR (the normal equations square the
/// condition number: at this limit, `cond <= 1e4` and the weights are
/// exact to about `1e-8` of the largest, far below [`FREEZE_WEIGHT`]).
const GRAM_PIVOT_TOL: f64 = 1e-8;

/// The workspace of [`project_by_gram`]: the Gram matrix (`c x c`), a
/// vector of `c`, and the scratch of its blocked factorisation.
struct GramScratch<'a> {
    gram: &'a mut [f64],
    y: &'a mut [f64],
    diag: &'a mut [f64],
    stack: &'a mut [std::mem::MaybeUninit<u8>],
}

/// [`project_off_columns`] of `x` for a matrix `e` (`w x c`, column-major,
/// not destroyed) of full column rank: `x - E (E^T E)^{-1} E^T x`, the
/// Gram matrix by faer's product and, from [`BLOCKED_CHOLESKY_MIN_N`]
/// columns on, factorised by faer's blocked Cholesky. `false` (and `x` as
/// it was) when the Gram matrix is not positive definite to
/// [`GRAM_PIVOT_TOL`].
fn project_by_gram(e: &[f64], w: usize, c: usize, scratch: GramScratch<'_>, x: &mut [f64]) -> bool {
    let GramScratch {
        gram,
        y,
        diag,
        stack,
    } = scratch;
    let ev = MatRef::from_column_major_slice(e, w, c);
    let g = &mut gram[..c * c];
    matmul(
        MatMut::from_column_major_slice_mut(g, c, c),
        Accum::Replace,
        ev.transpose(),
        ev,
        1.0,
        Par::Seq,
    );
    let factored = if c >= BLOCKED_CHOLESKY_MIN_N {
        cholesky_blocked(g, c, GRAM_PIVOT_TOL, diag, stack)
    } else {
        cholesky(g, c, GRAM_PIVOT_TOL)
    };
    if factored.is_err() {
        return false;
    }
    let y = &mut y[..c];
    for (j, yj) in y.iter_mut().enumerate() {
        *yj = dot(&e[j * w..(j + 1) * w], x);
    }
    cholesky_solve(g, c, y);
    for (j, &yj) in y.iter().enumerate() {
        for (xi, &eij) in x.iter_mut().zip(&e[j * w..(j + 1) * w]) {
            *xi -= yj * eij;
        }
    }
    true
}

/// `y <- (I - beta v v^T) y`.
#[inline(always)]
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

    /// [`project_by_gram`]'s workspace for `c` columns.
    struct Workspace {
        gram: Vec<f64>,
        y: Vec<f64>,
        diag: Vec<f64>,
        stack: Vec<std::mem::MaybeUninit<u8>>,
    }

    impl Workspace {
        fn new(c: usize) -> Self {
            Self {
                gram: vec![0.0; c * c],
                y: vec![0.0; c],
                diag: vec![0.0; c],
                stack: vec![std::mem::MaybeUninit::new(0); cholesky_scratch_bytes(c)],
            }
        }

        fn scratch(&mut self) -> GramScratch<'_> {
            GramScratch {
                gram: &mut self.gram,
                y: &mut self.y,
                diag: &mut self.diag,
                stack: &mut self.stack,
            }
        }
    }

    /// On full-column-rank matrices with more rows than columns, the
    /// Gram-matrix projection is the QR's to 1e-12; on a rank-deficient
    /// one it declines. (A quarter of the cases have 32 to 47 columns:
    /// faer's blocked factorisation.)
    #[test]
    fn the_gram_projection_is_the_qr_projection() {
        let mut rng = Lcg(23);
        for case in 0..200 {
            let c = if case % 4 == 3 {
                32 + (rng.range(0.0, 16.0) as usize)
            } else {
                1 + (rng.range(0.0, 10.0) as usize)
            };
            let w = c + 1 + (rng.range(0.0, 10.0) as usize);
            let mut e: Vec<f64> = (0..w * c).map(|_| rng.range(-1.0, 1.0)).collect();
            let x0: Vec<f64> = (0..w).map(|_| rng.range(-1.0, 1.0)).collect();
            let mut work = Workspace::new(c);
            let (mut v, mut beta) = (vec![0.0; w * c], vec![0.0; c]);
            let mut by_gram = x0.clone();
            assert!(
                project_by_gram(&e, w, c, work.scratch(), &mut by_gram),
                "case {case}"
            );
            let mut by_qr = x0.clone();
            project_off_columns(&mut e.clone(), w, c, 1e-10, &mut v, &mut beta, &mut by_qr);
            for (a, b) in by_gram.iter().zip(&by_qr) {
                assert!((a - b).abs() <= 1e-12, "case {case}: {a} vs {b}");
            }
            if c >= 2 {
                // Column 1 a copy of column 0: rank deficient.
                let (first, rest) = e.split_at_mut(w);
                rest[..w].copy_from_slice(first);
                let mut x = x0.clone();
                assert!(
                    !project_by_gram(&e, w, c, work.scratch(), &mut x),
                    "case {case}"
                );
                assert_eq!(x, x0);
            }
        }
    }

    /// `A^T x` for `a` (`w x c`, column-major).
    fn at_times(a: &[f64], w: usize, c: usize, x: &[f64]) -> Vec<f64> {
        (0..c).map(|j| dot(&a[j * w..(j + 1) * w], x)).collect()
    }

    /// Over random shapes, ranks (dependent columns, zero columns) and
    /// scales: the projection is orthogonal to every column, leaves a
    /// vector already orthogonal to them as it is, the span's dimension is
    /// the construction's rank, and what it removed lies in the columns'
    /// span (the projection of the removed part is zero).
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
