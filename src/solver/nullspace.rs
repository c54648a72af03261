//! The nullspace basis of the levels solved so far, and its update by a
//! rank-revealing QR.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

use super::kernels::{
    WIDE_MIN_FLOPS, WIDE_MIN_N, axpy, cholesky, dot, gemv, householder_vector, wide, wide_if, zero,
};

/// An orthonormal basis `Z` (`n x free`) of the nullspace of the task
/// Jacobians of the levels solved so far; `N = Z Z^T`. `Z_0 = I`.
#[derive(Debug)]
pub(super) struct Nullspace {
    n: usize,
    /// Column-major `n x n`; `Z` is its `free` columns from `offset` on,
    /// unless `Z` is still the identity.
    basis: Vec<f64>,
    /// The `n x n` identity, `Z` before any level removed rank (so a new
    /// tick starts without rewriting `basis`).
    eye: Vec<f64>,
    free: usize,
    /// Where `Z`'s first column starts in `basis` (a blocked update keeps
    /// the last columns of the old basis, updated in place).
    offset: usize,
    /// `Z` is still the identity (no level removed rank yet this tick).
    identity: bool,
    /// `(A_k Z)^T`, factorised in place.
    qr_w: Vec<f64>,
    /// Householder vectors (`free` each) and their `2 / v^T v`.
    qr_v: Vec<f64>,
    qr_beta: Vec<f64>,
    /// `Q_2`, the columns of `Q` that span the new nullspace (or `Z V` in a
    /// blocked update), and the product `Z Q_2`.
    qr_q: Vec<f64>,
    qr_z: Vec<f64>,
    /// The blocked form of the reflectors: `T`, `T V_2^T` and `V^T v_i`.
    qr_t: Vec<f64>,
    qr_tw: Vec<f64>,
    qr_y: Vec<f64>,
    /// `Z` may have columns that are unit vectors (it is the identity, or
    /// [`Self::shrink_live`] kept some of its columns since): only then can
    /// `M = A_k Z` have zero columns.
    unit_columns: bool,
    /// The columns of `M` that are not zero ([`Self::shrink_wide`]), and
    /// the columns of `Z` at them.
    live: Vec<usize>,
    qr_g: Vec<f64>,
    /// The squared norms of `W`'s remaining columns (downdated), and each
    /// as it was last computed ([`Self::factor_w_wide`]).
    qr_norms: Vec<f64>,
}

/// Whether `M` (the first `rows` rows and `nz` columns of `m`,
/// `rows >= nz`) certainly has the full column rank `nz` that
/// [`Nullspace::factor_w`] would find: a cheaper proof for an arm's
/// square or tall level (a pose task on six joints) than the pivoted QR,
/// whose reflectors and `Q_2` are not needed when nothing is left. `false`
/// means "not proven" (the QR then decides), never "rank deficient".
///
/// The QR's pivot at step `t` is the largest column norm of the trailing
/// block `B_t` (`nz - t` by `rows - t`) of `W = M^T`, so it is at least
/// `||B_t||_2 / sqrt(rows) >= sigma_min(M) / sqrt(rows)` (removing `t`
/// directions leaves `||B_t||_2 >= sigma_{t+1}(W)`, Eckart and Young); its
/// threshold is `max(tol * p_0, floor)` with `p_0 <= ||M||_F`. So the
/// rank is `nz` once `sigma_min^2 > rows max(tol^2 ||M||_F^2, floor^2)`.
/// `sigma_min^2 = lambda_min(M^T M) >= 1 / ||L^-1||_F^2` for the Cholesky
/// factor `L` of `M^T M`; the test asks for 16 times the bound (a factor 4
/// in `sigma`), less the rounding of the Gram product and the factor, and
/// only for `M` of condition number below `1e4` and of norm well inside
/// the range of `f64`, where the rounding of either method is far below
/// that margin. (Out of line: the levels it does not apply to keep a small
/// [`Nullspace::shrink`]; an arm's six or seven columns are instantiated
/// with their size known.)
#[inline(never)]
fn full_rank_certified(
    m: &Mat<f64>,
    rows: usize,
    nz: usize,
    rank_tolerance: f64,
    rank_floor: f64,
) -> bool {
    match nz {
        6 => certify::<6>(m, rows, 6, rank_tolerance, rank_floor),
        7 => certify::<7>(m, rows, 7, rank_tolerance, rank_floor),
        _ => certify::<{ WIDE_MIN_N - 1 }>(m, rows, nz, rank_tolerance, rank_floor),
    }
}

/// [`full_rank_certified`] for `nz <= N` columns.
#[inline(always)]
fn certify<const N: usize>(
    m: &Mat<f64>,
    rows: usize,
    nz: usize,
    rank_tolerance: f64,
    rank_floor: f64,
) -> bool {
    let nz = nz.min(N);
    let mut store = [[0.0f64; N]; N];
    // G = M^T M, column-major `nz x nz` (the lower triangle).
    let g = &mut store.as_flattened_mut()[..nz * nz];
    let mut trace = 0.0;
    for b in 0..nz {
        let cb = &m.col_as_slice(b)[..rows];
        for a in b..nz {
            // (A plain sum: any order of it is within the slack below.)
            let ca = &m.col_as_slice(a)[..rows];
            g[a + b * nz] = ca.iter().zip(cb).map(|(x, y)| x * y).sum::<f64>();
        }
        trace += g[b + b * nz];
    }
    // (Not a number, infinite, or near the ends of the range: not proven.)
    if !(trace > 1e-200 && trace < 1e200) || cholesky(g, nz, 0.0).is_err() {
        return false;
    }
    // ||L^-1||_F^2, column by column of L^-1 (forward substitution of e_j;
    // its entries above j are zero).
    let mut x = [0.0f64; N];
    let mut inv2 = 0.0;
    for j in 0..nz {
        for i in j..nz {
            let mut v = if i == j { 1.0 } else { 0.0 };
            for (p, &xp) in x.iter().enumerate().take(i).skip(j) {
                v -= g[i + p * nz] * xp;
            }
            x[i] = v / g[i + i * nz];
            inv2 += x[i] * x[i];
        }
    }
    // The Gram product's and the factor's rounding, generously.
    let slack = 8.0 * ((rows + nz) * (nz + 1)) as f64 * f64::EPSILON * trace;
    let lower = 0.5 / inv2 - slack;
    let needed = (rank_tolerance * rank_tolerance * trace).max(rank_floor * rank_floor);
    lower >= 16.0 * rows as f64 * needed && lower >= 1e-8 * trace
}

/// From this many multiply-adds on (`free x rank x kept`), `Q_2` is formed
/// in the blocked form (whole-body levels); below it reflector by reflector,
/// which costs less for an arm (and keeps its figures to the bit).
const BLOCKED_MIN_FLOPS: usize = 1024;

/// Whether `rank` reflectors of length `nz` are applied to the `keep`
/// columns of `Q_2` in the blocked form: from [`BLOCKED_MIN_FLOPS`] on, and
/// only when `keep >= rank`. Forming `T` costs about `rank^2 nz / 2`
/// multiply-adds before the products; applying the reflectors one at a
/// time costs `rank keep nz`, which is less once the level removes more
/// directions than it keeps (a humanoid's two feet: 12 of 18).
#[inline]
fn blocked(nz: usize, rank: usize, keep: usize) -> bool {
    nz * rank * keep >= BLOCKED_MIN_FLOPS && keep >= rank
}

impl Nullspace {
    /// Storage for `n` joints and levels of at most `max_rows` task rows.
    pub(super) fn new(n: usize, max_rows: usize) -> Self {
        let mut eye = vec![0.0; n * n];
        for i in 0..n {
            eye[i + i * n] = 1.0;
        }
        let mut z = Self {
            n,
            basis: vec![0.0; n * n],
            eye,
            free: n,
            offset: 0,
            identity: true,
            qr_w: vec![0.0; max_rows.max(n) * n],
            qr_v: vec![0.0; n * n],
            qr_beta: vec![0.0; n],
            qr_q: vec![0.0; n * n],
            qr_z: vec![0.0; n * n],
            qr_t: vec![0.0; n * n],
            qr_tw: vec![0.0; n * n],
            qr_y: vec![0.0; max_rows.max(n)],
            unit_columns: true,
            live: vec![0; n],
            qr_g: vec![0.0; n * n],
            qr_norms: vec![0.0; 2 * max_rows.max(n)],
        };
        z.reset();
        z
    }

    /// `Z` set to the orthonormal `n x free` columns of `basis`
    /// (column-major).
    pub(super) fn replace(&mut self, basis: &[f64], free: usize) {
        let n = self.n;
        self.basis[..n * free].copy_from_slice(&basis[..n * free]);
        self.offset = 0;
        self.free = free;
        self.identity = false;
        self.unit_columns = false;
    }

    /// `Z = I`.
    pub(super) fn reset(&mut self) {
        self.free = self.n;
        self.offset = 0;
        self.identity = true;
        self.unit_columns = true;
    }

    /// The storage `Z` lives in: `eye` while it is the identity.
    #[inline]
    fn storage(&self) -> &[f64] {
        if self.identity {
            &self.eye
        } else {
            &self.basis[self.offset..]
        }
    }

    /// Number of joints (rows of `Z`).
    #[inline]
    pub(super) fn dim(&self) -> usize {
        self.n
    }

    /// Dimension of the remaining freedom (columns of `Z`).
    #[inline]
    pub(super) fn free(&self) -> usize {
        self.free
    }

    /// `Z` is the identity.
    #[inline]
    pub(super) fn is_identity(&self) -> bool {
        self.identity
    }

    /// `Z`, column-major `n x free`.
    #[inline]
    pub(super) fn basis(&self) -> &[f64] {
        &self.storage()[..self.n * self.free]
    }

    /// Column `j` of `Z`.
    #[inline]
    pub(super) fn column(&self, j: usize) -> &[f64] {
        &self.storage()[j * self.n..(j + 1) * self.n]
    }

    /// `Z` as a matrix view.
    pub(super) fn as_mat(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(self.basis(), self.n, self.free)
    }

    /// `step = Z z` (`z` has `free` entries).
    #[inline]
    pub(super) fn step_into(&self, z: &[f64], step: &mut [f64]) {
        let n = self.n;
        let z = &z[..self.free];
        if self.identity {
            step.copy_from_slice(z);
        } else {
            let basis = self.basis();
            if n * self.free >= WIDE_MIN_FLOPS {
                self.step_wide(z, step);
            } else {
                step.fill(0.0);
                for (j, &zj) in z.iter().enumerate() {
                    axpy(zj, &basis[j * n..(j + 1) * n], step);
                }
            }
        }
    }

    /// The blocked (compact WY, Schreiber and Van Loan) form of the
    /// reflectors: `H_1 ... H_rank = I - V T V^T` with `T` upper triangular
    /// (in `qr_t`), and `T V[rank.., :]^T` (`rank x keep`, in `qr_tw`), so
    /// that `Q_2 = [0; I] - V (T V[rank.., :]^T)`: products for faer's
    /// vectorised matmul instead of one reflector at a time. Kept out of
    /// line so that the arm-sized path of [`Self::shrink`] stays small.
    #[inline(never)]
    fn form_t_tw(&mut self, nz: usize, rank: usize, keep: usize) {
        let t = &mut self.qr_t[..rank * rank];
        t.fill(0.0);
        for i in 0..rank {
            let beta = self.qr_beta[i];
            let vi = &self.qr_v[i * nz + i..(i + 1) * nz];
            // y_j = v_j^T v_i (v_i is zero above i), then
            // T[..i, i] = -beta_i T[..i, ..i] y.
            for j in 0..i {
                self.qr_y[j] = dot(&self.qr_v[j * nz + i..(j + 1) * nz], vi);
            }
            for a in 0..i {
                let s: f64 = (a..i).map(|b| t[a + b * rank] * self.qr_y[b]).sum();
                t[a + i * rank] = -beta * s;
            }
            t[i + i * rank] = beta;
        }
        let v = MatRef::from_column_major_slice(&self.qr_v[..nz * rank], nz, rank);
        matmul(
            MatMut::from_column_major_slice_mut(&mut self.qr_tw[..rank * keep], rank, keep),
            Accum::Replace,
            MatRef::from_column_major_slice(&self.qr_t[..rank * rank], rank, rank),
            v.submatrix(rank, 0, keep, rank).transpose(),
            1.0,
            Par::Seq,
        );
    }

    /// [`Self::step_into`] for a whole-body basis: four columns at a time
    /// (the same sums as an axpy per column), faer's matmul from
    /// [`GEMV_MIN_FLOPS`](super::kernels::GEMV_MIN_FLOPS) on. Out of line,
    /// so that an arm's path stays small.
    #[inline(never)]
    fn step_wide(&self, z: &[f64], step: &mut [f64]) {
        gemv(self.basis(), self.n, self.free, z, step);
    }

    /// `Q_2` (in `qr_q`) in the blocked form ([`Self::form_t_tw`]): the
    /// product replaces, and the identity is added after (no fill first).
    #[inline(never)]
    fn form_q2_blocked(&mut self, nz: usize, rank: usize, keep: usize) {
        self.form_t_tw(nz, rank, keep);
        let q2 = &mut self.qr_q[..nz * keep];
        matmul(
            MatMut::from_column_major_slice_mut(q2, nz, keep),
            Accum::Replace,
            MatRef::from_column_major_slice(&self.qr_v[..nz * rank], nz, rank),
            MatRef::from_column_major_slice(&self.qr_tw[..rank * keep], rank, keep),
            -1.0,
            Par::Seq,
        );
        for c in 0..keep {
            q2[rank + c + c * nz] += 1.0;
        }
    }

    /// `Z <- Z Q_2` in the blocked form, without forming `Q_2`:
    /// `Z Q_2 = Z[:, rank..] - (Z V) (T V[rank.., :]^T)`, the last `keep`
    /// columns of `Z` updated in place (`offset` then points at them). For
    /// `rank` reflectors that is `n rank (nz + keep)` multiply-adds instead
    /// of `n nz keep` (and `Q_2`'s `nz rank keep`).
    #[inline(never)]
    fn update_basis_blocked(&mut self, nz: usize, rank: usize, keep: usize) {
        self.form_t_tw(nz, rank, keep);
        let (n, offset) = (self.n, self.offset);
        matmul(
            MatMut::from_column_major_slice_mut(&mut self.qr_q[..n * rank], n, rank),
            Accum::Replace,
            MatRef::from_column_major_slice(&self.basis[offset..offset + n * nz], n, nz),
            MatRef::from_column_major_slice(&self.qr_v[..nz * rank], nz, rank),
            1.0,
            Par::Seq,
        );
        let kept = offset + rank * n;
        matmul(
            MatMut::from_column_major_slice_mut(&mut self.basis[kept..kept + n * keep], n, keep),
            Accum::Add,
            MatRef::from_column_major_slice(&self.qr_q[..n * rank], n, rank),
            MatRef::from_column_major_slice(&self.qr_tw[..rank * keep], rank, keep),
            -1.0,
            Par::Seq,
        );
        self.offset = kept;
    }

    /// Shrinks the basis by the rank of `M = A_k Z` (the first `rows` rows
    /// and `free` columns of `m`): `Z_k = (Z Q)[:, rank..]`, with
    /// `M^T = Q R` a Householder QR with column pivoting of `M^T`
    /// (`free x rows`): the last `free - rank` columns of `Q` span the
    /// nullspace of `M` in the level's reduced coordinates. Returns the rank
    /// removed.
    ///
    /// Rank-revealing by the pivots: at each step the remaining column of
    /// largest norm is reduced, and the factorisation stops once that norm
    /// falls to `max(rank_tolerance * |r_11|, rank_floor)`. The pivots
    /// estimate the singular values of `M` within a small factor; for the
    /// few rows of a level this is several times cheaper than an SVD.
    pub(super) fn shrink(
        &mut self,
        m: &Mat<f64>,
        rows: usize,
        rank_tolerance: f64,
        rank_floor: f64,
    ) -> usize {
        wide_if(
            self.free >= WIDE_MIN_N,
            #[inline(always)]
            || self.shrink_wide(m, rows, rank_tolerance, rank_floor),
        )
    }

    /// [`Self::shrink`], inlined into its vectorised caller.
    ///
    /// The columns of `M` that are exactly zero are in its nullspace as
    /// they are: those columns of `Z` stay, and the QR runs on the others
    /// alone ([`Self::shrink_live`]). On a tree they are the joints outside
    /// the level's chains (a humanoid's feet do not move its arms), seen
    /// through the columns of `Z` that are still unit vectors.
    #[inline(always)]
    fn shrink_wide(
        &mut self,
        m: &Mat<f64>,
        rows: usize,
        rank_tolerance: f64,
        rank_floor: f64,
    ) -> usize {
        let nz = self.free;
        if rows == 0 || nz == 0 {
            return 0;
        }
        // Only columns of `Z` that are still unit vectors give `M` zero
        // columns; an arm's level has none worth the scan.
        let scan = self.unit_columns && nz >= WIDE_MIN_N;
        let mut live = if scan { 0 } else { nz };
        for j in 0..if scan { nz } else { 0 } {
            // (A NaN is not zero: its column stays in the QR.)
            if m.col_as_slice(j)[..rows].iter().any(|&v| v != 0.0) {
                self.live[live] = j;
                live += 1;
            }
        }
        if live == 0 {
            return 0;
        }
        if live < nz {
            return self.shrink_live(m, rows, live, rank_tolerance, rank_floor);
        }
        if rows >= nz
            && nz < WIDE_MIN_N
            && full_rank_certified(m, rows, nz, rank_tolerance, rank_floor)
        {
            // The QR would remove every direction (an arm's pose task on
            // all of its joints): no basis is left to form.
            self.unit_columns = false;
            self.identity = false;
            self.offset = 0;
            self.free = 0;
            return nz;
        }
        // W = M^T, column-major nz x rows: faer's transposing copy for a
        // whole-body level, an arm's few entries one by one (a column of M
        // is a row of W).
        let w = &mut self.qr_w[..nz * rows];
        if nz >= WIDE_MIN_N {
            MatMut::from_column_major_slice_mut(w, nz, rows)
                .copy_from(m.as_ref().submatrix(0, 0, rows, nz).transpose());
        } else {
            for i in 0..nz {
                for (c, &v) in m.col_as_slice(i)[..rows].iter().enumerate() {
                    w[i + c * nz] = v;
                }
            }
        }
        let rank = self.factor_w(nz, rows, rank_tolerance, rank_floor);
        if rank == 0 {
            return 0;
        }
        let n = self.n;
        let keep = nz - rank;
        let blocked = blocked(nz, rank, keep);
        // Every column of the new basis mixes the old ones.
        self.unit_columns = false;
        if blocked && !self.identity {
            self.update_basis_blocked(nz, rank, keep);
            self.free = keep;
            return rank;
        }
        self.form_q2(nz, rank, keep);
        self.free = keep;
        if self.identity {
            // Z = I: the new basis is Q_2 itself.
            std::mem::swap(&mut self.basis, &mut self.qr_q);
            self.offset = 0;
            self.identity = false;
            return rank;
        }
        // Z <- Z Q_2 (n x keep), through a scratch product.
        matmul(
            MatMut::from_column_major_slice_mut(&mut self.qr_z[..n * keep], n, keep),
            Accum::Replace,
            MatRef::from_column_major_slice(&self.basis[self.offset..self.offset + n * nz], n, nz),
            MatRef::from_column_major_slice(&self.qr_q[..nz * keep], nz, keep),
            1.0,
            Par::Seq,
        );
        std::mem::swap(&mut self.basis, &mut self.qr_z);
        self.offset = 0;
        rank
    }

    /// [`Self::shrink_wide`] when only the `live` columns of `M` listed in
    /// `self.live` are not zero: `W = M[:, live]^T` (`live x rows`) is
    /// factorised, and `Z <- [Z[:, live] Q_2, Z[:, zero]]`, the columns of
    /// `Z` at the zero columns of `M` kept as they are.
    #[inline(always)]
    fn shrink_live(
        &mut self,
        m: &Mat<f64>,
        rows: usize,
        live: usize,
        rank_tolerance: f64,
        rank_floor: f64,
    ) -> usize {
        let (n, nz) = (self.n, self.free);
        for (i, &j) in self.live[..live].iter().enumerate() {
            let col = &m.col_as_slice(j)[..rows];
            for (c, &v) in col.iter().enumerate() {
                self.qr_w[i + c * live] = v;
            }
        }
        let rank = self.factor_w(live, rows, rank_tolerance, rank_floor);
        if rank == 0 {
            return 0;
        }
        let kept_live = live - rank;
        self.form_q2(live, rank, kept_live);
        let keep = nz - rank;
        let z = &mut self.qr_z[..n * keep];
        if self.identity {
            // Z[:, live] Q_2 is Q_2 scattered to the live joints.
            zero(z);
            for c in 0..kept_live {
                for (i, &j) in self.live[..live].iter().enumerate() {
                    z[j + c * n] = self.qr_q[i + c * live];
                }
            }
        } else {
            let basis = &self.basis[self.offset..self.offset + n * nz];
            for (i, &j) in self.live[..live].iter().enumerate() {
                self.qr_g[i * n..(i + 1) * n].copy_from_slice(&basis[j * n..(j + 1) * n]);
            }
            matmul(
                MatMut::from_column_major_slice_mut(&mut z[..n * kept_live], n, kept_live),
                Accum::Replace,
                MatRef::from_column_major_slice(&self.qr_g[..n * live], n, live),
                MatRef::from_column_major_slice(&self.qr_q[..live * kept_live], live, kept_live),
                1.0,
                Par::Seq,
            );
        }
        // The columns at the zero columns of M, in order.
        let mut c = kept_live;
        let mut next_live = 0;
        for j in 0..nz {
            if next_live < live && self.live[next_live] == j {
                next_live += 1;
                continue;
            }
            let col = &mut z[c * n..(c + 1) * n];
            if self.identity {
                col[j] = 1.0;
            } else {
                col.copy_from_slice(&self.basis[self.offset + j * n..self.offset + (j + 1) * n]);
            }
            c += 1;
        }
        std::mem::swap(&mut self.basis, &mut self.qr_z);
        self.offset = 0;
        self.identity = false;
        self.free = keep;
        rank
    }

    /// Householder QR with column pivoting of `W` (`nz x rows` in `qr_w`),
    /// stopped at the rank (see [`Self::shrink`]): the reflectors in `qr_v`
    /// and `qr_beta`. Returns the rank.
    #[inline(always)]
    fn factor_w(&mut self, nz: usize, rows: usize, rank_tolerance: f64, rank_floor: f64) -> usize {
        if nz >= WIDE_MIN_N {
            return self.factor_w_wide(nz, rows, rank_tolerance, rank_floor);
        }
        let w = &mut self.qr_w;
        let mut rank = 0;
        let mut threshold = rank_floor;
        for t in 0..rows.min(nz) {
            // Pivot: the remaining column of largest norm (rows t..nz).
            let (mut p, mut best) = (t, -1.0);
            for c in t..rows {
                let tail = &w[c * nz + t..(c + 1) * nz];
                let v = dot(tail, tail);
                if v > best {
                    (p, best) = (c, v);
                }
            }
            let norm = best.sqrt();
            if t == 0 {
                threshold = (rank_tolerance * norm).max(rank_floor);
            }
            if norm <= threshold {
                break;
            }
            if p != t {
                for i in 0..nz {
                    w.swap(i + p * nz, i + t * nz);
                }
            }
            let v = &mut self.qr_v[rank * nz..(rank + 1) * nz];
            let beta = householder_vector(&w[t + t * nz..(t + 1) * nz], norm, t, v);
            self.qr_beta[rank] = beta;
            // Apply to the columns after the pivot (the pivot's own column
            // becomes R's, which nothing reads).
            for c in t + 1..rows {
                let col = &mut w[c * nz + t..(c + 1) * nz];
                let d = dot(&v[t..], col);
                axpy(-beta * d, &v[t..], col);
            }
            rank += 1;
        }
        rank
    }

    /// [`Self::factor_w`] for a whole-body `W` (`nz >= WIDE_MIN_N`): the
    /// same pivots and reflectors, with the columns' norms downdated from
    /// step to step instead of recomputed (Businger and Golub; the
    /// safeguard of LAPACK's `dlaqp2`: a norm that fell to `sqrt(eps)` of
    /// the one last computed is computed again), and each reflector applied
    /// to the remaining columns as one product and one rank-1 update once
    /// they are large. The pivot's norm, which decides the rank, is always
    /// computed afresh; when it falls to the threshold, every remaining norm
    /// is, before the factorisation stops.
    #[inline(always)]
    fn factor_w_wide(
        &mut self,
        nz: usize,
        rows: usize,
        rank_tolerance: f64,
        rank_floor: f64,
    ) -> usize {
        /// From this many entries on, a reflector is applied to the
        /// remaining columns by faer's products.
        const BLOCK_MIN: usize = 256;
        let recompute = f64::EPSILON.sqrt();
        let w = &mut self.qr_w;
        let (norms, last) = self.qr_norms.split_at_mut(nz.max(rows));
        for c in 0..rows {
            let col = &w[c * nz..(c + 1) * nz];
            norms[c] = dot(col, col);
            last[c] = norms[c];
        }
        let mut rank = 0;
        let mut threshold = rank_floor;
        let mut exact = true;
        let mut t = 0;
        while t < rows.min(nz) {
            // Pivot: the remaining column of largest (downdated) norm.
            let (mut p, mut best) = (t, -1.0);
            for (c, &v) in norms[..rows].iter().enumerate().skip(t) {
                if v > best {
                    (p, best) = (c, v);
                }
            }
            let tail = &w[p * nz + t..(p + 1) * nz];
            let norm = dot(tail, tail).sqrt();
            if t == 0 {
                threshold = (rank_tolerance * norm).max(rank_floor);
            }
            if norm <= threshold {
                if exact {
                    break;
                }
                // The downdated norms may have picked the wrong column:
                // all of them afresh, then the pivot again.
                for c in t..rows {
                    let tail = &w[c * nz + t..(c + 1) * nz];
                    norms[c] = dot(tail, tail);
                    last[c] = norms[c];
                }
                exact = true;
                continue;
            }
            exact = false;
            if p != t {
                for i in 0..nz {
                    w.swap(i + p * nz, i + t * nz);
                }
                norms.swap(p, t);
                last.swap(p, t);
            }
            let v = &mut self.qr_v[rank * nz..(rank + 1) * nz];
            let beta = householder_vector(&w[t + t * nz..(t + 1) * nz], norm, t, v);
            self.qr_beta[rank] = beta;
            // Apply to the columns after the pivot (the pivot's own column
            // becomes R's, which nothing reads).
            let (len, cols) = (nz - t, rows - t - 1);
            if len * cols >= BLOCK_MIN {
                let d = &mut self.qr_y[..cols];
                let block = &mut w[t + (t + 1) * nz..];
                let vt = MatRef::from_column_major_slice(&v[t..], len, 1);
                matmul(
                    MatMut::from_column_major_slice_mut(d, cols, 1),
                    Accum::Replace,
                    MatRef::from_column_major_slice_with_stride(block, len, cols, nz).transpose(),
                    vt,
                    1.0,
                    Par::Seq,
                );
                matmul(
                    MatMut::from_column_major_slice_with_stride_mut(block, len, cols, nz),
                    Accum::Add,
                    vt,
                    MatRef::from_column_major_slice(d, cols, 1).transpose(),
                    -beta,
                    Par::Seq,
                );
            } else {
                for c in t + 1..rows {
                    let col = &mut w[c * nz + t..(c + 1) * nz];
                    let d = dot(&v[t..], col);
                    axpy(-beta * d, &v[t..], col);
                }
            }
            // Downdate the remaining norms by the entries that row t took.
            for c in t + 1..rows {
                let x = w[t + c * nz];
                let left = norms[c] - x * x;
                if left <= recompute * last[c] {
                    let tail = &w[c * nz + t + 1..(c + 1) * nz];
                    norms[c] = dot(tail, tail);
                    last[c] = norms[c];
                } else {
                    norms[c] = left;
                }
            }
            rank += 1;
            t += 1;
        }
        rank
    }

    /// `Q_2 = H_1 ... H_rank [0; I]` (`nz x keep`, in `qr_q`): the last
    /// `nz - rank` columns of `Q`, in the blocked form where [`blocked`]
    /// says it pays, else by applying the reflectors to `[0; I]` in
    /// reverse order (each `H = I - beta v v^T`, `v` zero above its own
    /// index): on a whole-body model to a block of columns at a time
    /// ([`Self::form_q2_rows`]), on an arm a column at a time.
    #[inline(always)]
    fn form_q2(&mut self, nz: usize, rank: usize, keep: usize) {
        if blocked(nz, rank, keep) {
            self.form_q2_blocked(nz, rank, keep);
            return;
        }
        if self.n >= WIDE_MIN_N {
            self.form_q2_rows(nz, rank, keep);
            return;
        }
        // [0; I].
        let q2 = &mut self.qr_q[..nz * keep];
        zero(q2);
        for c in 0..keep {
            q2[rank + c + c * nz] = 1.0;
        }
        for h in (0..rank).rev() {
            let v = &self.qr_v[h * nz + h..(h + 1) * nz];
            let beta = self.qr_beta[h];
            for c in 0..keep {
                let col = &mut q2[c * nz + h..(c + 1) * nz];
                let d = dot(v, col);
                axpy(-beta * d, v, col);
            }
        }
    }

    /// [`Self::form_q2`] on a whole-body model, reflector by reflector:
    /// `Q_2`'s columns in blocks of up to [`ROW_BLOCK`], each block kept
    /// row-major (in `qr_g`) so that a pass over a reflector's entries
    /// updates every column of the block at once (`d = Q^T v`, then
    /// `Q -= beta v d^T`, the block's width known to the compiler), then
    /// written into `qr_q`. A column at a time, each pass costs a dot
    /// product's and an axpy's set-up for the few rows of a level's QR,
    /// more than its arithmetic. Out of line (and dispatched to the wide
    /// instructions itself), so that an arm's path stays as it was.
    #[inline(never)]
    fn form_q2_rows(&mut self, nz: usize, rank: usize, keep: usize) {
        wide(
            #[inline(always)]
            || self.form_q2_rows_wide(nz, rank, keep),
        );
    }

    /// [`Self::form_q2_rows`], inlined into its vectorised caller.
    #[inline(always)]
    fn form_q2_rows_wide(&mut self, nz: usize, rank: usize, keep: usize) {
        let mut c0 = 0;
        while c0 < keep {
            let width = (keep - c0).min(ROW_BLOCK);
            match width {
                1 => self.q2_block::<1>(nz, rank, c0),
                2 => self.q2_block::<2>(nz, rank, c0),
                3 => self.q2_block::<3>(nz, rank, c0),
                4 => self.q2_block::<4>(nz, rank, c0),
                5 => self.q2_block::<5>(nz, rank, c0),
                6 => self.q2_block::<6>(nz, rank, c0),
                7 => self.q2_block::<7>(nz, rank, c0),
                _ => self.q2_block::<ROW_BLOCK>(nz, rank, c0),
            }
            c0 += width;
        }
    }

    /// Columns `c0..c0 + K` of `Q_2` ([`Self::form_q2_rows`]).
    #[inline(always)]
    fn q2_block<const K: usize>(&mut self, nz: usize, rank: usize, c0: usize) {
        let g = &mut self.qr_g[..nz * K];
        // The block of [0; I]: row rank + c0 + c has its one in column c.
        zero(g);
        for c in 0..K {
            if rank + c0 + c < nz {
                g[(rank + c0 + c) * K + c] = 1.0;
            }
        }
        for h in (0..rank).rev() {
            let v = &self.qr_v[h * nz + h..(h + 1) * nz];
            let beta = self.qr_beta[h];
            let block = &mut g[h * K..];
            // (Each chunk is K long: as an array, the compiler knows it.)
            let mut d = [0.0; K];
            for (row, &vi) in block.chunks_exact(K).zip(v) {
                if let Ok(row) = <&[f64; K]>::try_from(row) {
                    for (d, &x) in d.iter_mut().zip(row) {
                        *d += vi * x;
                    }
                }
            }
            for d in &mut d {
                *d *= -beta;
            }
            for (row, &vi) in block.chunks_exact_mut(K).zip(v) {
                if let Ok(row) = <&mut [f64; K]>::try_from(row) {
                    for (x, &d) in row.iter_mut().zip(&d) {
                        *x += d * vi;
                    }
                }
            }
        }
        for (c, col) in self.qr_q[c0 * nz..(c0 + K) * nz]
            .chunks_exact_mut(nz)
            .enumerate()
        {
            for (q, row) in col.iter_mut().zip(g.chunks_exact(K)) {
                *q = row[c];
            }
        }
    }
}

/// The widest block of `Q_2`'s columns [`Nullspace::form_q2_rows`] updates
/// at once: two vector registers of four.
const ROW_BLOCK: usize = 8;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::kernels::zeros_padded;
    use crate::solver::test_support::Lcg;

    /// `M Z` for the current basis (`rows x free`).
    fn m_times_z(a: &Mat<f64>, z: &Nullspace) -> Mat<f64> {
        a * z.as_mat()
    }

    /// A random `rows x n` matrix of rank `rank` (product of random factors).
    fn low_rank(rng: &mut Lcg, rows: usize, n: usize, rank: usize) -> Mat<f64> {
        let l = Mat::from_fn(rows, rank, |_, _| rng.range(-1.0, 1.0));
        let r = Mat::from_fn(rank, n, |_, _| rng.range(-1.0, 1.0));
        &l * &r
    }

    /// The projector `I - V_r V_r^T` onto the nullspace of `a` from faer's
    /// SVD, with the rank counted as in [`Nullspace::shrink`].
    fn svd_nullspace_projector(a: &Mat<f64>, tol: f64) -> (Mat<f64>, usize) {
        let n = a.ncols();
        let svd = a.svd().expect("svd");
        let s = svd.S().column_vector();
        let top = if s.nrows() > 0 { s[0] } else { 0.0 };
        let rank = (0..s.nrows()).filter(|&i| s[i] > tol * top).count();
        let v = svd.V();
        let mut p = Mat::<f64>::identity(n, n);
        for i in 0..rank {
            for r in 0..n {
                for c in 0..n {
                    p[(r, c)] -= v[(r, i)] * v[(c, i)];
                }
            }
        }
        (p, rank)
    }

    /// The rank [`Nullspace::factor_w`] finds for `m` (`rows x nz`).
    fn qr_rank(m: &Mat<f64>, rows: usize, nz: usize, tol: f64, floor: f64) -> usize {
        let mut z = Nullspace::new(nz, rows);
        for i in 0..nz {
            for c in 0..rows {
                z.qr_w[i + c * nz] = m[(c, i)];
            }
        }
        z.factor_w(nz, rows, tol, floor)
    }

    /// Whenever [`full_rank_certified`] says an arm's square or tall level
    /// has full rank, the pivoted QR finds full rank: over matrices whose
    /// smallest singular value lies from a tenth to ten times the QR's
    /// threshold (and beyond), exactly rank deficient ones, scales from
    /// `1e-160` to `1e160`, tolerances and floors from the defaults to
    /// large, and entries that are not finite. It also proves the
    /// well-conditioned ones (a certificate that never fires saves nothing).
    #[test]
    fn a_full_rank_certificate_agrees_with_the_pivoted_qr() {
        let mut rng = Lcg(2024);
        let (mut certified, mut well_conditioned, mut proven_well) = (0, 0, 0);
        for case in 0..6000 {
            let nz = 1 + case % (WIDE_MIN_N - 1);
            let rows = nz + (rng.range(0.0, 4.0) as usize);
            let tol = [1e-9, 1e-6, 1e-3, 0.3][case % 4];
            let floor = [1e-12, 0.0, 1e-6][case % 3];
            let scale = 10f64.powf(rng.range(-160.0, 160.0) * f64::from(case % 5 == 0));
            let poisoned = case % 97 == 0;
            // M = U diag(s) V^T with chosen singular values.
            let u = Mat::from_fn(rows, rows, |_, _| rng.range(-1.0, 1.0));
            let v = Mat::from_fn(nz, nz, |_, _| rng.range(-1.0, 1.0));
            let (u, v) = (u.qr().compute_Q(), v.qr().compute_Q());
            let mut sv: Vec<f64> = (0..nz).map(|_| 10f64.powf(rng.range(-1.0, 1.0))).collect();
            let kind = case % 7;
            let norm = sv.iter().map(|s| s * s).sum::<f64>().sqrt();
            let threshold = (tol * norm).max(floor / scale) * (rows as f64).sqrt();
            match kind {
                // Near the QR's threshold, on either side.
                0..=2 => sv[0] = threshold * 10f64.powf(rng.range(-1.0, 1.0)),
                // Exactly rank deficient (up to rounding).
                3 => sv[0] = 0.0,
                // Ill conditioned, above the threshold.
                4 => sv[0] = norm * 10f64.powf(rng.range(-9.0, -3.0)),
                // Singular values within a factor 100 (of order one): all
                // proven at the defaults' order of tolerance and floor.
                _ => {
                    well_conditioned +=
                        usize::from(tol <= 1e-6 && floor <= 1e-12 && scale == 1.0 && !poisoned)
                }
            }
            let mut m = Mat::<f64>::zeros(rows, nz);
            for c in 0..nz {
                for r in 0..rows {
                    m[(r, c)] = scale * (0..nz).map(|k| u[(r, k)] * sv[k] * v[(c, k)]).sum::<f64>();
                }
            }
            if poisoned {
                m[(case % rows, case % nz)] = [f64::NAN, f64::INFINITY][case % 2];
            }
            if full_rank_certified(&m, rows, nz, tol, floor) {
                certified += 1;
                proven_well += usize::from(
                    kind >= 5 && tol <= 1e-6 && floor <= 1e-12 && scale == 1.0 && !poisoned,
                );
                assert_eq!(
                    qr_rank(&m, rows, nz, tol, floor),
                    nz,
                    "case {case}: {rows} x {nz}, tol {tol}, floor {floor}, scale {scale}"
                );
            }
        }
        assert!(certified > 0);
        assert!(
            well_conditioned > 0 && proven_well == well_conditioned,
            "{proven_well} of {well_conditioned}"
        );
    }

    #[test]
    fn the_basis_spans_the_nullspace_that_the_svd_finds() {
        let mut rng = Lcg(7);
        for case in 0..240 {
            // Every fifth case a whole-body size, where `Q_2` is formed in
            // the blocked form (`blocked`: `free x rank x kept >=
            // BLOCKED_MIN_FLOPS` and `kept >= rank`) and, from the second
            // level on, `Z` is updated in place (`update_basis_blocked`),
            // or a block of columns at a time (`form_q2_rows`).
            let n = if case % 5 == 4 {
                30 + case % 31
            } else {
                2 + case % 11
            };
            let levels = 1 + case % 4;
            let mut z = Nullspace::new(n, n);
            let mut stacked = Mat::<f64>::zeros(0, n);
            for _ in 0..levels {
                let rows = 1 + (rng.range(0.0, n as f64) as usize).min(n - 1);
                let rank = 1 + (rng.range(0.0, rows as f64) as usize).min(rows - 1);
                let mut a = low_rank(&mut rng, rows, n, rank);
                // Every other whole-body case, the rows of a tree's branch:
                // zero outside a random block of joints, so that `M` has
                // zero columns (the QR on the others alone, `shrink_live`,
                // from `Z = I` and from a basis with unit columns).
                if n >= 30 && case % 10 == 4 {
                    let start = rng.range(0.0, n as f64 / 2.0) as usize;
                    let len = 1 + rng.range(0.0, n as f64 / 2.0) as usize;
                    for j in (0..n).filter(|&j| j < start || j >= start + len) {
                        for i in 0..rows {
                            a[(i, j)] = 0.0;
                        }
                    }
                }
                let free_before = z.free();
                let mut m = zeros_padded(rows, n);
                let mz = m_times_z(&a, &z);
                m.as_mut()
                    .submatrix_mut(0, 0, rows, free_before)
                    .copy_from(mz.as_ref());
                let removed = z.shrink(&m, rows, 1e-9, 1e-12);
                assert_eq!(removed + z.free(), free_before);
                // Orthonormal.
                let zt_z = z.as_mat().transpose() * z.as_mat();
                let eye = Mat::<f64>::identity(z.free(), z.free());
                assert!((&zt_z - &eye).norm_max() < 1e-12, "case {case}: Z^T Z != I");
                // The stacked Jacobians annihilate Z; the projectors agree
                // with the SVD's.
                let mut next = Mat::<f64>::zeros(stacked.nrows() + rows, n);
                next.as_mut()
                    .submatrix_mut(0, 0, stacked.nrows(), n)
                    .copy_from(stacked.as_ref());
                next.as_mut()
                    .submatrix_mut(stacked.nrows(), 0, rows, n)
                    .copy_from(a.as_ref());
                stacked = next;
                assert!(
                    (&stacked * z.as_mat()).norm_max() < 1e-10,
                    "case {case}: A Z != 0"
                );
                // `column`, `basis` and `step_into` read the same `Z`.
                let coords: Vec<f64> = (0..z.free()).map(|_| rng.range(-1.0, 1.0)).collect();
                let mut step = vec![0.0; n];
                z.step_into(&coords, &mut step);
                for (i, &si) in step.iter().enumerate() {
                    let expect: f64 = (0..z.free()).map(|j| z.column(j)[i] * coords[j]).sum();
                    assert!((si - expect).abs() < 1e-12, "case {case}: step_into");
                    for j in 0..z.free() {
                        assert_eq!(z.column(j)[i], z.as_mat()[(i, j)], "case {case}: column");
                    }
                }
                let (p, svd_rank) = svd_nullspace_projector(&stacked, 1e-9);
                assert_eq!(n - svd_rank, z.free(), "case {case}: rank");
                let zzt = z.as_mat() * z.as_mat().transpose();
                assert!((&zzt - &p).norm_max() < 1e-9, "case {case}: projector");
            }
        }
    }

    #[test]
    fn a_zero_level_removes_nothing() {
        let mut z = Nullspace::new(4, 2);
        let m = zeros_padded(2, 4);
        assert_eq!(z.shrink(&m, 2, 1e-9, 1e-12), 0);
        assert_eq!(z.free(), 4);
        assert!(z.is_identity());
    }

    #[test]
    fn step_is_z_times_z() {
        let mut rng = Lcg(3);
        let mut z = Nullspace::new(5, 2);
        let a = low_rank(&mut rng, 2, 5, 2);
        let mut m = zeros_padded(2, 5);
        m.as_mut().submatrix_mut(0, 0, 2, 5).copy_from(a.as_ref());
        z.shrink(&m, 2, 1e-9, 1e-12);
        let coords = [0.3, -1.0, 2.0];
        let mut step = [0.0; 5];
        z.step_into(&coords, &mut step);
        for (i, s) in step.iter().enumerate() {
            let expected: f64 = (0..3).map(|j| z.column(j)[i] * coords[j]).sum();
            assert!((s - expected).abs() < 1e-15);
        }
    }
}
