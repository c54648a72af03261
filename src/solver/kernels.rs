//! Small dense kernels on column-major slices, shared by the hierarchy and
//! the dense QP solver. Written as plain slice loops: for the few rows and
//! columns of an arm-sized problem, the bounds-checked element indexing of a
//! general matrix type costs more than the arithmetic.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

/// The host's widest vector instruction set (AVX2 and FMA on an
/// x86-64-v3 machine), detected once.
#[inline]
fn simd_arch() -> pulp::Arch {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    *ARCH.get_or_init(pulp::Arch::new)
}

/// Runs `f` compiled for the host's widest vector instructions (pulp's
/// run-time dispatch, faer's own), so that the kernels inlined into it
/// process four or eight entries per instruction instead of two.
///
/// Only for loops whose arithmetic does not depend on the vector width:
/// element-wise updates ([`axpy`], rotations) and [`dot`]'s four fixed
/// partial sums. Rust never fuses a multiply and an add on its own, so the
/// result is the same to the bit on every host, with or without AVX.
#[inline(always)]
pub(crate) fn wide<R>(f: impl FnOnce() -> R) -> R {
    simd_arch().dispatch(f)
}

/// Dot product of two equally long slices (four partial sums, so that the
/// compiler can vectorise).
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for t in 0..4 {
            acc[t] += x[t] * y[t];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// The index of the first entry of `data` that is not finite (infinite or
/// not a number). A branch-free pass over each chunk (vectorised), and a
/// scan for the index only in a chunk that holds one: a whole-body QP's
/// Hessian and rows are thousands of entries, checked every solve.
pub(crate) fn first_non_finite(data: &[f64]) -> Option<usize> {
    const CHUNK: usize = 64;
    for (c, chunk) in data.chunks(CHUNK).enumerate() {
        // `v * 0` is a zero for a finite `v` and NaN for an infinite or NaN
        // one: four sums of those stay zero unless the chunk holds one.
        let mut acc = [0.0f64; 4];
        let quads = chunk.chunks_exact(4);
        let tail = quads.remainder().iter().fold(0.0, |a, v| a + v * 0.0);
        for x in quads {
            for t in 0..4 {
                acc[t] += x[t] * 0.0;
            }
        }
        if ((acc[0] + acc[1]) + (acc[2] + acc[3]) + tail).is_nan() {
            return chunk
                .iter()
                .position(|v| !v.is_finite())
                .map(|i| c * CHUNK + i);
        }
    }
    None
}

/// `sum |x_i|` by four partial sums (vectorised): zero exactly when every
/// entry is a zero of either sign (a sum of non-negative numbers never
/// rounds to zero), NaN when one is.
#[inline(always)]
pub(crate) fn abs_sum(x: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let quads = x.chunks_exact(4);
    let tail: f64 = quads.remainder().iter().map(|v| v.abs()).sum();
    for q in quads {
        for t in 0..4 {
            acc[t] += q[t].abs();
        }
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// A `rows x cols` zero matrix whose column padding is zero too.
///
/// faer rounds a matrix's column stride up for alignment and leaves the
/// padding rows uninitialised, and its large-size matmul kernel (used once
/// `m n k > 4096`) computes on the padding lanes of the left operand before
/// discarding them. Uninitialised memory can hold subnormal bit patterns,
/// on which arithmetic is many times slower; so the hierarchy builds every
/// matmul operand here.
pub(crate) fn zeros_padded(rows: usize, cols: usize) -> Mat<f64> {
    let stride = Mat::<f64>::zeros(rows, 1).col_stride().unsigned_abs();
    let mut m = Mat::zeros(stride.max(rows), cols);
    m.truncate(rows, cols);
    m
}

/// `x <- 0`, at most [`ZERO_CHUNK`] entries per fill: glibc turns one
/// large fill into a `rep stosb`, which callgrind counts per byte (the
/// instruction counts these kernels are measured in); a fill per column
/// of a strided block costs a call per column.
#[inline]
pub(crate) fn zero(x: &mut [f64]) {
    for chunk in x.chunks_mut(ZERO_CHUNK) {
        chunk.fill(0.0);
    }
}

/// Entries per fill in [`zero`]: 1 KiB, half of glibc's threshold for
/// `rep stosb`.
pub(crate) const ZERO_CHUNK: usize = 128;

/// `y <- y + alpha x`.
#[inline(always)]
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// From this many multiply-adds on, [`gemv`] and [`gemv_t`] use faer's
/// vectorised matmul (run-time dispatch to the host's widest SIMD); below
/// it they run the plain loops (through [`wide`] from [`WIDE_MIN_FLOPS`]
/// on), so arm-sized problems compute bit for bit what they always did.
pub(crate) const GEMV_MIN_FLOPS: usize = 1024;

/// From this many multiply-adds on, a kernel's plain loops run through
/// [`wide`]: below it the dispatch costs more than it saves.
pub(crate) const WIDE_MIN_FLOPS: usize = 256;

/// From this many variables (or free directions) on, the dense QP's
/// updates and solves, the nullspace's QR and [`cholesky`] run through
/// [`wide`]: an arm's few variables do not repay the dispatch.
pub(crate) const WIDE_MIN_N: usize = 16;

/// Runs `f` through [`wide`] when `wide_enough`, else as it is (both
/// compiled: `f` is inlined into either).
#[inline(always)]
pub(crate) fn wide_if<R>(wide_enough: bool, f: impl FnOnce() -> R) -> R {
    #[cfg(test)]
    let wide_enough = wide_enough && !PLAIN.with(std::cell::Cell::get);
    if wide_enough { wide(f) } else { f() }
}

#[cfg(test)]
thread_local! {
    /// Set by [`with_plain_kernels`].
    static PLAIN: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with every kernel on its plain path (compiled for the
/// baseline instruction set): the tests compare it with the wide path,
/// bit for bit.
#[cfg(test)]
pub(crate) fn with_plain_kernels<R>(f: impl FnOnce() -> R) -> R {
    PLAIN.with(|p| p.set(true));
    let r = f();
    PLAIN.with(|p| p.set(false));
    r
}

/// `out = A x`, with `a` the column-major `rows x cols` matrix (`out`:
/// `rows` entries, `x`: `cols`). Below [`GEMV_MIN_FLOPS`], four columns
/// at a time, which sums the same products in the same order as one
/// [`axpy`] per column with a quarter of the loads and stores of `out`.
#[inline]
pub(crate) fn gemv(a: &[f64], rows: usize, cols: usize, x: &[f64], out: &mut [f64]) {
    let out = &mut out[..rows];
    let (a, x) = (&a[..rows * cols], &x[..cols]);
    if rows * cols >= GEMV_MIN_FLOPS {
        matmul(
            MatMut::from_column_major_slice_mut(out, rows, 1),
            Accum::Replace,
            MatRef::from_column_major_slice(a, rows, cols),
            MatRef::from_column_major_slice(x, cols, 1),
            1.0,
            Par::Seq,
        );
        return;
    }
    wide_if(
        rows * cols >= WIDE_MIN_FLOPS,
        #[inline(always)]
        || gemv_columns(a, rows, cols, x, out),
    );
}

/// [`gemv`]'s plain loops at any size, inlined into the caller (which may
/// run them through [`wide`]): `out = A x` four columns at a time, each
/// entry summed in column order from zero, as a scalar loop over a row
/// sums it.
#[inline(always)]
pub(crate) fn gemv_columns(a: &[f64], rows: usize, cols: usize, x: &[f64], out: &mut [f64]) {
    let out = &mut out[..rows];
    let (a, x) = (&a[..rows * cols], &x[..cols]);
    out.fill(0.0);
    let mut blocks = a.chunks_exact(4 * rows.max(1));
    let mut xs = x.chunks_exact(4);
    for (block, xb) in (&mut blocks).zip(&mut xs) {
        let (c0, rest) = block.split_at(rows);
        let (c1, rest) = rest.split_at(rows);
        let (c2, c3) = rest.split_at(rows);
        for ((((o, v0), v1), v2), v3) in out.iter_mut().zip(c0).zip(c1).zip(c2).zip(c3) {
            *o = *o + xb[0] * v0 + xb[1] * v1 + xb[2] * v2 + xb[3] * v3;
        }
    }
    for (col, &xj) in blocks
        .remainder()
        .chunks_exact(rows.max(1))
        .zip(xs.remainder())
    {
        axpy(xj, col, out);
    }
}

/// `out = A^T x`, with `a` the column-major `rows x cols` matrix (`out`:
/// `cols` entries, `x`: `rows`): `out_k` is column `k` of `A` dotted with
/// `x` (faer's matmul from [`GEMV_MIN_FLOPS`] on).
#[inline]
pub(crate) fn gemv_t(a: &[f64], rows: usize, cols: usize, x: &[f64], out: &mut [f64]) {
    let out = &mut out[..cols];
    let (a, x) = (&a[..rows * cols], &x[..rows]);
    if rows * cols >= GEMV_MIN_FLOPS {
        matmul(
            MatMut::from_column_major_slice_mut(out, cols, 1),
            Accum::Replace,
            MatRef::from_column_major_slice(a, rows, cols).transpose(),
            MatRef::from_column_major_slice(x, rows, 1),
            1.0,
            Par::Seq,
        );
        return;
    }
    wide_if(
        rows * cols >= WIDE_MIN_FLOPS,
        #[inline(always)]
        || {
            for (o, col) in out.iter_mut().zip(a.chunks_exact(rows.max(1))) {
                *o = dot(col, x);
            }
        },
    );
}

/// Euclidean norm (plain: the values here are far from overflow).
#[inline]
pub(crate) fn norm2(x: &[f64]) -> f64 {
    dot(x, x).sqrt()
}

/// Euclidean norm of values that may be beyond `1e154` or below `1e-154`
/// (a residual reported to the user: its squares would overflow or vanish),
/// scaled by the largest entry when the plain sum of squares does not hold
/// the norm.
pub(crate) fn norm2_scaled(x: &[f64]) -> f64 {
    let plain = norm2(x);
    if plain.is_finite() && plain > 1e-150 {
        return plain;
    }
    let big = x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if !(big.is_finite() && big > 0.0) {
        return plain;
    }
    let inv = 1.0 / big;
    big * x.iter().map(|v| (v * inv) * (v * inv)).sum::<f64>().sqrt()
}

/// The Householder vector `v` (`v[..t]` zero, `v[t..]` from the column's
/// tail `x` of norm `norm`) with `(I - beta v v^T) x = -sign(x_0) |x| e_0`,
/// and its `beta = 2 / v^T v` (0 for a zero `v`).
#[inline(always)]
pub(crate) fn householder_vector(x: &[f64], norm: f64, t: usize, v: &mut [f64]) -> f64 {
    v.fill(0.0);
    v[t..].copy_from_slice(x);
    let alpha = if v[t] >= 0.0 { -norm } else { norm };
    v[t] -= alpha;
    let vtv = dot(&v[t..], &v[t..]);
    if vtv > 0.0 { 2.0 / vtv } else { 0.0 }
}

/// In-place Householder QR `A = Q R` of the `n x w` column-major `a`
/// (`w <= n`, no pivoting): `R` on and above the diagonal, each
/// reflector's vector below it, with its leading entry in `v0[k]` and its
/// `2 / v^T v` in `beta[k]` (`H_k = I - beta v v^T`, acting on rows
/// `k..n`). `false` when column `k` keeps at most `dependent` of its norm
/// outside the span of the columns before it (or is not a number): the
/// columns from `k` on are then left part-way.
pub(crate) fn householder_qr(
    a: &mut [f64],
    n: usize,
    w: usize,
    dependent: f64,
    v0: &mut [f64],
    beta: &mut [f64],
) -> bool {
    for k in 0..w {
        let (done, rest) = a.split_at_mut((k + 1) * n);
        let col = &mut done[k * n..];
        let full = dot(col, col).sqrt();
        let tail = dot(&col[k..], &col[k..]).sqrt();
        if tail.is_nan() || tail <= dependent * full {
            return false;
        }
        // v = col[k..] - alpha e_1, alpha = -sign(col[k]) |col[k..]|.
        let alpha = if col[k] >= 0.0 { -tail } else { tail };
        let lead = col[k] - alpha;
        let b = 2.0 / (lead * lead + dot(&col[k + 1..], &col[k + 1..]));
        col[k] = alpha; // R_kk; the vector's tail stays below it.
        (v0[k], beta[k]) = (lead, b);
        for c in rest.chunks_exact_mut(n).take(w - k - 1) {
            reflect(&col[k + 1..], k, lead, b, c);
        }
    }
    true
}

/// `x <- H_k x` for reflector `k` of [`householder_qr`], whose vector is
/// `v0` at row `k` and `tail` below it.
#[inline]
fn reflect(tail: &[f64], k: usize, v0: f64, beta: f64, x: &mut [f64]) {
    let d = v0 * x[k] + dot(tail, &x[k + 1..]);
    x[k] -= beta * d * v0;
    axpy(-beta * d, tail, &mut x[k + 1..]);
}

/// `Q_2`, the last `n - w` columns of `Q` of [`householder_qr`]'s factor
/// (an orthonormal basis of the complement of the span of `A`'s
/// columns), into the column-major `n x (n - w)` `z`.
pub(crate) fn householder_complement(
    a: &[f64],
    n: usize,
    w: usize,
    v0: &[f64],
    beta: &[f64],
    z: &mut [f64],
) {
    let z = &mut z[..n * (n - w)];
    z.fill(0.0);
    for c in 0..n - w {
        z[w + c + c * n] = 1.0;
    }
    for k in (0..w).rev() {
        for c in z.chunks_exact_mut(n) {
            reflect(&a[k * n + k + 1..(k + 1) * n], k, v0[k], beta[k], c);
        }
    }
}

/// `x <- Q^T x` with [`householder_qr`]'s factor.
pub(crate) fn householder_apply_qt(
    a: &[f64],
    n: usize,
    w: usize,
    v0: &[f64],
    beta: &[f64],
    x: &mut [f64],
) {
    for k in 0..w {
        reflect(&a[k * n + k + 1..(k + 1) * n], k, v0[k], beta[k], x);
    }
}

/// `x <- Q x` with [`householder_qr`]'s factor (the reflectors in the
/// reverse order of [`householder_apply_qt`]).
pub(crate) fn householder_apply_q(
    a: &[f64],
    n: usize,
    w: usize,
    v0: &[f64],
    beta: &[f64],
    x: &mut [f64],
) {
    for k in (0..w).rev() {
        reflect(&a[k * n + k + 1..(k + 1) * n], k, v0[k], beta[k], x);
    }
}

/// In-place Cholesky `A = L L^T` of the `n x n` column-major `a` (lower
/// triangle read and overwritten with `L`; the strict upper triangle is left
/// alone). Fails with the column `j` whose pivot `d_j` is not above
/// `pivot_tol * A_jj`, i.e. when `A` is not (numerically) positive definite.
pub(crate) fn cholesky(a: &mut [f64], n: usize, pivot_tol: f64) -> Result<(), usize> {
    wide_if(
        n >= WIDE_MIN_N,
        #[inline(always)]
        || cholesky_plain(a, n, pivot_tol),
    )
}

/// [`cholesky`], inlined into its (vectorised or plain) caller; an arm's
/// sizes each with `n` known to the compiler (the same code: the same
/// bits).
#[inline(always)]
fn cholesky_plain(a: &mut [f64], n: usize, pivot_tol: f64) -> Result<(), usize> {
    match n {
        2 => cholesky_fixed::<2>(a, pivot_tol),
        3 => cholesky_fixed::<3>(a, pivot_tol),
        4 => cholesky_fixed::<4>(a, pivot_tol),
        5 => cholesky_fixed::<5>(a, pivot_tol),
        6 => cholesky_fixed::<6>(a, pivot_tol),
        _ => cholesky_sized(a, n, pivot_tol),
    }
}

/// [`cholesky_sized`] for an arm's sizes, `N` known to the compiler: the
/// same terms in the same order (`y + (-l) x` is `y - l x`, exactly), so
/// the same bits, without the four-term grouping a larger matrix needs.
#[inline(always)]
fn cholesky_fixed<const N: usize>(a: &mut [f64], pivot_tol: f64) -> Result<(), usize> {
    let a = &mut a[..N * N];
    for jc in 0..N {
        let ajj = a[jc + jc * N];
        for k in 0..jc {
            let ljk = a[jc + k * N];
            if ljk != 0.0 {
                for i in jc..N {
                    a[i + jc * N] -= ljk * a[i + k * N];
                }
            }
        }
        let djj = a[jc + jc * N];
        if !(ajj > 0.0 && djj > pivot_tol * ajj) {
            return Err(jc);
        }
        let ljj = djj.sqrt();
        a[jc + jc * N] = ljj;
        let inv = 1.0 / ljj;
        for i in jc + 1..N {
            a[i + jc * N] *= inv;
        }
    }
    Ok(())
}

/// [`cholesky_plain`] for one size.
#[inline(always)]
fn cholesky_sized(a: &mut [f64], n: usize, pivot_tol: f64) -> Result<(), usize> {
    if n == 1 {
        // The common case of a one-row working set.
        let d = a[0];
        if !(d > 0.0 && d > pivot_tol * d) {
            return Err(0);
        }
        a[0] = d.sqrt();
        return Ok(());
    }
    // Left-looking, column by column: L[j.., j] = A[j.., j] - sum_k L[j, k] L[j.., k],
    // the terms in increasing k (zero L[j, k] skipped), four at a time.
    for jc in 0..n {
        let (done, rest) = a.split_at_mut(jc * n);
        let col = &mut rest[jc..n];
        let ajj = col[0];
        let mut pending = [(0.0, 0usize); 4];
        let mut count = 0;
        for k in 0..jc {
            let ljk = done[jc + k * n];
            if ljk != 0.0 {
                pending[count] = (-ljk, jc + k * n);
                count += 1;
                if count == 4 {
                    axpy4(&pending, done, col);
                    count = 0;
                }
            }
        }
        for &(alpha, start) in &pending[..count] {
            axpy(alpha, &done[start..start + col.len()], col);
        }
        let djj = col[0];
        if !(ajj > 0.0 && djj > pivot_tol * ajj) {
            return Err(jc);
        }
        let ljj = djj.sqrt();
        col[0] = ljj;
        let inv = 1.0 / ljj;
        for v in &mut col[1..] {
            *v *= inv;
        }
    }
    Ok(())
}

/// From this size on, a dense QP's Hessian is factorised by
/// [`cholesky_blocked`].
pub(crate) const BLOCKED_CHOLESKY_MIN_N: usize = 32;

/// Bytes of scratch memory [`cholesky_blocked`] needs for up to `n` rows.
pub(crate) fn cholesky_scratch_bytes(n: usize) -> usize {
    faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    )
    .unaligned_bytes_required()
}

/// [`cholesky`] by faer's blocked factorisation (its products
/// vectorised), with the same test of each pivot `d_j = L_jj^2` against
/// `pivot_tol * A_jj` (`diag`: scratch for `A`'s diagonal, `n` entries);
/// `scratch` from [`cholesky_scratch_bytes`].
pub(crate) fn cholesky_blocked(
    a: &mut [f64],
    n: usize,
    pivot_tol: f64,
    diag: &mut [f64],
    scratch: &mut [std::mem::MaybeUninit<u8>],
) -> Result<(), usize> {
    use faer::linalg::cholesky::llt::factor::{LltError, LltRegularization, cholesky_in_place};
    let diag = &mut diag[..n];
    for (j, d) in diag.iter_mut().enumerate() {
        *d = a[j + j * n];
    }
    let factored = cholesky_in_place(
        MatMut::from_column_major_slice_mut(&mut a[..n * n], n, n),
        LltRegularization::default(),
        Par::Seq,
        faer::dyn_stack::MemStack::new(scratch),
        Default::default(),
    );
    // The first pivot that fails either test (faer's columns after a
    // non-positive pivot are not factorised).
    let done = match factored {
        Ok(_) => n,
        Err(LltError::NonPositivePivot { index }) => index,
    };
    for (j, &ajj) in diag[..done].iter().enumerate() {
        let ljj = a[j + j * n];
        if !(ajj > 0.0 && ljj * ljj > pivot_tol * ajj) {
            return Err(j);
        }
    }
    if done < n { Err(done) } else { Ok(()) }
}

/// `y <- y + a_0 x_0 + ... + a_3 x_3`, the terms added in that order (so
/// the same sums as four [`axpy`] calls, with a quarter of the loads and
/// stores of `y`); `terms` holds each `a_t` and the offset of `x_t` in
/// `src` (`y.len()` entries each).
#[inline(always)]
fn axpy4(terms: &[(f64, usize); 4], src: &[f64], y: &mut [f64]) {
    let len = y.len();
    let [(a0, s0), (a1, s1), (a2, s2), (a3, s3)] = *terms;
    let (x0, x1, x2, x3) = (
        &src[s0..s0 + len],
        &src[s1..s1 + len],
        &src[s2..s2 + len],
        &src[s3..s3 + len],
    );
    for ((((yi, v0), v1), v2), v3) in y.iter_mut().zip(x0).zip(x1).zip(x2).zip(x3) {
        *yi = *yi + a0 * v0 + a1 * v1 + a2 * v2 + a3 * v3;
    }
}

/// Solves `L L^T x = b` in place (`b` becomes `x`), with `l` from
/// [`cholesky`].
#[inline]
pub(crate) fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    // An arm's sizes each with `n` known to the compiler (the same code:
    // the same bits).
    match n {
        2 => cholesky_solve_sized(l, 2, b),
        3 => cholesky_solve_sized(l, 3, b),
        4 => cholesky_solve_sized(l, 4, b),
        5 => cholesky_solve_sized(l, 5, b),
        6 => cholesky_solve_sized(l, 6, b),
        _ => cholesky_solve_sized(l, n, b),
    }
}

/// [`cholesky_solve`] for one size.
#[inline(always)]
fn cholesky_solve_sized(l: &[f64], n: usize, b: &mut [f64]) {
    if n == 1 {
        b[0] /= l[0] * l[0];
        return;
    }
    // Forward: L y = b (column-oriented).
    for k in 0..n {
        b[k] /= l[k + k * n];
        let (head, tail) = b.split_at_mut(k + 1);
        axpy(
            -head[k],
            &l[k + 1 + k * n..(k + 1) * n],
            &mut tail[..n - k - 1],
        );
    }
    // Backward: L^T x = y (row-oriented on L^T = column-oriented dots on L).
    for i in (0..n).rev() {
        let s = b[i] - dot(&l[i + 1 + i * n..(i + 1) * n], &b[i + 1..n]);
        b[i] = s / l[i + i * n];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `cholesky_blocked` (faer's) agrees with `cholesky` to rounding on
    /// positive definite matrices, and fails at the same column on
    /// indefinite ones and on one whose pivot is positive but below the
    /// relative tolerance.
    #[test]
    fn blocked_cholesky_agrees_with_the_left_looking_one() {
        use crate::solver::test_support::{Lcg, gram_plus_shift};
        let mut rng = Lcg(0x9e37_79b9_7f4a_7c15);
        for n in [1usize, 2, 5, 32, 33, 47, 64, 90] {
            // A = B B^T + n I / 10, and a copy with column `bad` made
            // dependent on the one before it.
            let b: Vec<f64> = (0..n * n).map(|_| rng.range(-0.5, 0.5)).collect();
            let a = gram_plus_shift(&b, n, n as f64 / 10.0);
            let (mut plain, mut fast) = (a.clone(), a.clone());
            let mut diag = vec![0.0; n];
            let mut scratch = vec![std::mem::MaybeUninit::new(0); cholesky_scratch_bytes(n)];
            assert_eq!(cholesky(&mut plain, n, 4.0 * f64::EPSILON), Ok(()));
            assert_eq!(
                cholesky_blocked(&mut fast, n, 4.0 * f64::EPSILON, &mut diag, &mut scratch),
                Ok(())
            );
            for j in 0..n {
                for i in j..n {
                    let (p, f) = (plain[i + j * n], fast[i + j * n]);
                    assert!((p - f).abs() <= 1e-12 * (1.0 + p.abs()), "n {n} ({i}, {j})");
                }
            }
            if n < 2 {
                continue;
            }
            let bad = n / 2;
            for (tweak, expected) in [(0.0, bad), (1e-300, bad), (-1.0, bad)] {
                // Row and column `bad` copy `bad - 1`: pivot `bad` is zero
                // (plus `tweak` on the diagonal).
                let mut s = a.clone();
                for k in 0..n {
                    s[bad + k * n] = s[bad - 1 + k * n];
                }
                for k in 0..n {
                    s[k + bad * n] = s[k + (bad - 1) * n];
                }
                s[bad + bad * n] = s[bad - 1 + (bad - 1) * n] + tweak;
                let (mut plain, mut fast) = (s.clone(), s.clone());
                let tol = 1e-10;
                assert_eq!(
                    cholesky(&mut plain, n, tol),
                    Err(expected),
                    "n {n} tweak {tweak}"
                );
                assert_eq!(
                    cholesky_blocked(&mut fast, n, tol, &mut diag, &mut scratch),
                    Err(expected),
                    "n {n} tweak {tweak}"
                );
            }
        }
    }

    /// `first_non_finite` finds the first infinite or NaN entry wherever it
    /// sits (first, inside or across chunks, last), and none in finite data.
    #[test]
    fn first_non_finite_finds_the_first_bad_entry() {
        for len in [0usize, 1, 7, 63, 64, 65, 200] {
            let data: Vec<f64> = (0..len).map(|i| i as f64 - 50.0).collect();
            assert_eq!(first_non_finite(&data), None, "len {len}");
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                for at in [0, len / 2, len.saturating_sub(1)] {
                    if at >= len {
                        continue;
                    }
                    let mut d = data.clone();
                    d[at] = bad;
                    if at + 70 < len {
                        d[at + 70] = f64::NAN;
                    }
                    assert_eq!(first_non_finite(&d), Some(at), "len {len} at {at}");
                }
            }
        }
        assert_eq!(
            first_non_finite(&[f64::MAX, -f64::MAX, f64::MIN_POSITIVE, 0.0]),
            None
        );
    }

    /// `gemv` / `gemv_t` compute the plain loops' sums to the bit below
    /// `GEMV_MIN_FLOPS` (with and without `wide`), and agree with them to
    /// rounding above it (faer's kernel sums in its own order).
    #[test]
    fn gemv_above_the_threshold_agrees_with_the_scalar_loops() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rand = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (rows, cols) in [
            (6, 6),
            (7, 5),
            (16, 16),
            (20, 30),
            (32, 32),
            (33, 31),
            (48, 47),
            (96, 11),
            (7, 200),
            (41, 9),
            (1, 1024),
            (0, 3),
            (3, 0),
        ] {
            let a: Vec<f64> = (0..rows * cols).map(|_| rand()).collect();
            let v: Vec<f64> = (0..rows.max(cols)).map(|_| rand()).collect();
            let mut fast = vec![0.0; rows];
            gemv(&a, rows, cols, &v, &mut fast);
            for (i, f) in fast.iter().enumerate() {
                // One axpy per column, in column order.
                let slow = (0..cols).fold(0.0, |acc, j| acc + v[j] * a[i + j * rows]);
                if rows * cols < GEMV_MIN_FLOPS {
                    assert_eq!(f.to_bits(), slow.to_bits(), "gemv {rows}x{cols} row {i}");
                } else {
                    assert!((f - slow).abs() <= 1e-13, "gemv {rows}x{cols} row {i}");
                }
            }
            let mut fast = vec![0.0; cols];
            gemv_t(&a, rows, cols, &v, &mut fast);
            for (k, f) in fast.iter().enumerate() {
                let slow = dot(&a[k * rows..(k + 1) * rows], &v[..rows]);
                if rows * cols < GEMV_MIN_FLOPS {
                    assert_eq!(
                        f.to_bits(),
                        slow.to_bits(),
                        "gemv_t {rows}x{cols} column {k}"
                    );
                } else {
                    assert!((f - slow).abs() <= 1e-13, "gemv_t {rows}x{cols} column {k}");
                }
            }
        }
    }

    /// The factorisation sums its terms as one axpy per earlier column, in
    /// order, zero entries skipped: the batched loop gives those sums to
    /// the bit (on matrices with zeros in `L`, so that batches form around
    /// skipped terms).
    #[test]
    fn cholesky_sums_as_one_axpy_per_column() {
        let mut rng = crate::solver::test_support::Lcg(9);
        for n in [2, 3, 5, 6, 9, 12, 17, 30] {
            // A = B B^T + n I with B lower triangular, banded (three
            // diagonals) in its first half and dense in its second: L keeps
            // the band's zeros (no fill-in), so batches form around skipped
            // terms, and is dense below.
            let mut b = vec![0.0; n * n];
            for j in 0..n {
                for i in j..n {
                    if i - j <= 2 || 2 * j >= n {
                        b[i + j * n] = rng.range(-0.5, 0.5);
                    }
                }
            }
            let mut a = crate::solver::test_support::gram_plus_shift(&b, n, n as f64);
            let mut reference = a.clone();
            for jc in 0..n {
                for k in 0..jc {
                    let ljk = reference[jc + k * n];
                    if ljk != 0.0 {
                        for i in jc..n {
                            reference[i + jc * n] += -ljk * reference[i + k * n];
                        }
                    }
                }
                let ljj = reference[jc + jc * n].sqrt();
                reference[jc + jc * n] = ljj;
                let inv = 1.0 / ljj;
                for i in jc + 1..n {
                    reference[i + jc * n] *= inv;
                }
            }
            let zeros = (0..n)
                .flat_map(|j| (j..n).map(move |i| (i, j)))
                .filter(|&(i, j)| reference[i + j * n] == 0.0)
                .count();
            assert!(n < 9 || zeros > 0, "n {n}: no zero in L");
            assert_eq!(cholesky(&mut a, n, 1e-15), Ok(()));
            for j in 0..n {
                for i in j..n {
                    let (got, want) = (a[i + j * n], reference[i + j * n]);
                    assert_eq!(got.to_bits(), want.to_bits(), "n {n} entry ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn cholesky_solves_a_small_spd_system() {
        // A = [4 2 0; 2 5 1; 0 1 3], x = [1, -2, 3] -> b = A x.
        let a0 = [4.0, 2.0, 0.0, 2.0, 5.0, 1.0, 0.0, 1.0, 3.0];
        let x = [1.0, -2.0, 3.0];
        let mut b = [0.0; 3];
        for i in 0..3 {
            for j in 0..3 {
                b[i] += a0[i + 3 * j] * x[j];
            }
        }
        let mut a = a0;
        assert_eq!(cholesky(&mut a, 3, 1e-15), Ok(()));
        cholesky_solve(&a, 3, &mut b);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14, "{b:?}");
        }
    }

    #[test]
    fn one_by_one_systems_take_the_short_path() {
        let mut a = [4.0];
        assert_eq!(cholesky(&mut a, 1, 1e-15), Ok(()));
        assert_eq!(a[0], 2.0);
        let mut b = [2.0];
        cholesky_solve(&a, 1, &mut b);
        assert_eq!(b[0], 0.5);
        assert_eq!(cholesky(&mut [0.0], 1, 1e-15), Err(0));
        assert_eq!(cholesky(&mut [f64::NAN], 1, 1e-15), Err(0));
    }

    #[test]
    fn cholesky_rejects_indefinite_matrices() {
        let mut a = [1.0, 2.0, 2.0, 1.0];
        assert_eq!(cholesky(&mut a, 2, 1e-15), Err(1));
        let mut z = [0.0; 4];
        assert_eq!(cholesky(&mut z, 2, 1e-15), Err(0));
    }

    #[test]
    fn dot_and_axpy_cover_the_unrolled_tail() {
        let a: Vec<f64> = (0..7).map(f64::from).collect();
        assert_eq!(dot(&a, &a), 91.0);
        let mut y = vec![1.0; 7];
        axpy(2.0, &a, &mut y);
        assert_eq!(y[6], 13.0);
        assert_eq!(norm2(&[3.0, 4.0]), 5.0);
    }

    /// The Cholesky factorisation and solve of 2 to 6 unknowns, each
    /// instantiated for its size, give the bits of the same code with the
    /// size unknown to the compiler, and fail at the same column.
    #[test]
    fn sized_cholesky_gives_the_bits_of_the_general_code() {
        use crate::solver::test_support::{Lcg, gram_plus_shift};
        let mut rng = Lcg(17);
        for case in 0..300 {
            let n = 2 + case % 5;
            // Positive definite, or not (a negative shift).
            let shift = if case % 4 == 0 { -0.5 } else { 1e-3 };
            let b: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
            let mut a = gram_plus_shift(&b, n, shift);
            if case % 3 == 1 {
                // Exact zeros off the diagonal (a factor with zero entries,
                // whose terms both skip), diagonally dominant.
                for i in 0..n {
                    a[i + i * n] += n as f64;
                    for j in 0..i {
                        if rng.range(0.0, 1.0) < 0.5 {
                            a[i + j * n] = 0.0;
                            a[j + i * n] = 0.0;
                        }
                    }
                }
            }
            let (mut sized, mut general) = (a.clone(), a);
            let tol = 4.0 * f64::EPSILON;
            let r = cholesky(&mut sized, n, tol);
            let unknown = std::hint::black_box(n);
            assert_eq!(r, cholesky_sized(&mut general, unknown, tol), "size {n}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&sized), bits(&general), "size {n}");
            if r.is_err() {
                continue;
            }
            let b: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
            let (mut x, mut y) = (b.clone(), b);
            cholesky_solve(&sized, n, &mut x);
            cholesky_solve_sized(&general, unknown, &mut y);
            assert_eq!(bits(&x), bits(&y), "solve, size {n}");
        }
    }
}
