// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! The factorisation of a working set's Schur complement, updated one row
//! at a time: the linear algebra of the active-set shortcut.
//!
//! For a level with Hessian `H` and a working set of rows with normals
//! `c_1 .. c_w` (in the level's coordinates), the equality-constrained
//! minimiser needs `S = C H^{-1} C^T` (`w x w`, `C` the normals as rows).
//! [`SetFactor`] keeps `U = H^{-1} C^T` and the Cholesky factor `L` of `S`.
//! Adding a row costs `O(w free)` (one new column of `S` and one new row of
//! `L`), removing one `O(w free + w^2)` (Givens rotations restore the
//! triangle), so a working set that differs from a known one by a few rows
//! costs a few such updates instead of a factorisation, and a row that only
//! changes the side it is held at costs nothing here (only the targets
//! change).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::kernels::{axpy, cholesky, dot};

/// A Cholesky pivot of `S` must exceed this times its diagonal entry;
/// below it the new row depends on the set (see [`SetFactor::push`]).
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;

/// A working set, its normals `C`, `U = H^{-1} C^T` and the Cholesky
/// factor `L` of `S = C U`, for sets of at most `cap` rows in at most `cap`
/// coordinates. Owns its storage; no method allocates.
#[derive(Debug)]
pub(super) struct SetFactor {
    cap: usize,
    /// Coordinates of the level (`free`), the stride of `c` and `u`.
    dim: usize,
    /// The set's rows: hierarchy row and side (`+1` lower, `-1` upper).
    members: Vec<(usize, f64)>,
    /// Normals and `H^{-1}` times them, `dim` entries per member.
    c: Vec<f64>,
    u: Vec<f64>,
    /// `L`, row-major lower triangle with stride `cap`: `L[a][b]` at
    /// `a * cap + b`, `b <= a`.
    l: Vec<f64>,
    /// The new row of `L` in [`Self::push`]; `S` in [`Self::factorize`].
    row: Vec<f64>,
    s: Vec<f64>,
    /// Members staged by [`Self::stage`] since the last factorisation.
    staged: bool,
}

impl SetFactor {
    /// Storage for sets of up to `cap` rows in up to `cap` coordinates.
    pub(super) fn new(cap: usize) -> Self {
        Self {
            cap,
            dim: 0,
            members: Vec::with_capacity(cap),
            c: vec![0.0; cap * cap],
            u: vec![0.0; cap * cap],
            l: vec![0.0; cap * cap],
            row: vec![0.0; cap],
            s: vec![0.0; cap * cap],
            staged: false,
        }
    }

    /// Empties the set, for a level with `dim` coordinates.
    pub(super) fn clear(&mut self, dim: usize) {
        debug_assert!(dim <= self.cap);
        self.dim = dim;
        self.members.clear();
        self.staged = false;
    }

    /// Number of rows in the set.
    #[inline]
    pub(super) fn len(&self) -> usize {
        self.members.len()
    }

    /// The set's rows and their sides.
    #[inline]
    pub(super) fn members(&self) -> &[(usize, f64)] {
        &self.members
    }

    /// Holds member `i` at the other side (the factor does not change).
    #[inline]
    pub(super) fn set_side(&mut self, i: usize, side: f64) {
        self.members[i].1 = side;
    }

    /// Normal `c_i` of member `i`.
    #[inline]
    pub(super) fn normal(&self, i: usize) -> &[f64] {
        &self.c[i * self.dim..(i + 1) * self.dim]
    }

    /// `H^{-1} c_i` of member `i`.
    #[inline]
    pub(super) fn h_inverse_normal(&self, i: usize) -> &[f64] {
        &self.u[i * self.dim..(i + 1) * self.dim]
    }

    /// Adds `row` at `side` with normal `c` and `u = H^{-1} c` (`dim`
    /// entries each). `false`, and nothing added, when the set is full or
    /// the normal depends on the set's (the new pivot of `S` is not above
    /// `PIVOT_TOL` times its diagonal entry).
    pub(super) fn push(&mut self, row: usize, side: f64, c: &[f64], u: &[f64]) -> bool {
        debug_assert!(!self.staged, "factorize staged members first");
        let (w, dim, cap) = (self.len(), self.dim, self.cap);
        if w >= cap.min(dim) {
            return false;
        }
        // The new column of S, then L's new row by forward substitution.
        let s_new = dot(c, u);
        for a in 0..w {
            let s = dot(&self.c[a * dim..(a + 1) * dim], u);
            let done = dot(&self.l[a * cap..a * cap + a], &self.row[..a]);
            self.row[a] = (s - done) / self.l[a * cap + a];
        }
        let d = s_new - dot(&self.row[..w], &self.row[..w]);
        if !(s_new > 0.0 && d > PIVOT_TOL * s_new) {
            return false;
        }
        self.l[w * cap..w * cap + w].copy_from_slice(&self.row[..w]);
        self.l[w * cap + w] = d.sqrt();
        self.c[w * dim..(w + 1) * dim].copy_from_slice(c);
        self.u[w * dim..(w + 1) * dim].copy_from_slice(u);
        self.members.push((row, side));
        true
    }

    /// Appends `row` at `side` without factorising: the caller writes its
    /// normal and `H^{-1}` times it into the two slices returned (`dim`
    /// entries each), then calls [`Self::factorize`] before any other use.
    /// `None` when the set is full.
    pub(super) fn stage(&mut self, row: usize, side: f64) -> Option<(&mut [f64], &mut [f64])> {
        let (w, dim) = (self.len(), self.dim);
        if w >= self.cap.min(dim) {
            return None;
        }
        self.members.push((row, side));
        self.staged = true;
        Some((
            &mut self.c[w * dim..(w + 1) * dim],
            &mut self.u[w * dim..(w + 1) * dim],
        ))
    }

    /// `U = H^{-1} C^T` of all members, column-major `dim x len()` (for the
    /// caller's blocked products on a staged set).
    pub(super) fn h_inverse_normals_mut(&mut self) -> MatMut<'_, f64> {
        let (w, dim) = (self.len(), self.dim);
        MatMut::from_column_major_slice_mut(&mut self.u[..w * dim], dim, w)
    }

    /// Factorises `S = C U` of a set built by [`Self::stage`], all at once
    /// (faer's matmul for `S`, a Cholesky factorisation): for a large set
    /// this costs a fraction of pushing its rows one by one. When a member
    /// depends on the ones before it (`S` is not positive definite from
    /// there), the set keeps the members before it, whose factor is the
    /// leading block of the Cholesky factor computed so far; the caller
    /// pushes the others one by one, which leaves dependent rows out.
    /// Returns the members kept.
    pub(super) fn factorize(&mut self) -> usize {
        let (w, dim, cap) = (self.len(), self.dim, self.cap);
        self.staged = false;
        let s = &mut self.s[..w * w];
        matmul(
            MatMut::from_column_major_slice_mut(s, w, w),
            Accum::Replace,
            MatRef::from_column_major_slice(&self.c[..w * dim], dim, w).transpose(),
            MatRef::from_column_major_slice(&self.u[..w * dim], dim, w),
            1.0,
            Par::Seq,
        );
        // (Left-looking: the columns before the failed one are final.)
        let kept = cholesky(s, w, PIVOT_TOL).err().unwrap_or(w);
        self.members.truncate(kept);
        // Column-major lower (entry (a, b) at a + b w) to row-major lower.
        for a in 0..kept {
            for b in 0..=a {
                self.l[a * cap + b] = s[a + b * w];
            }
        }
        kept
    }

    /// `(max_i L_ii / min_i L_ii)^2` of the factor `S = L L^T`: a lower
    /// bound on the condition number of `S` (that of a triangular matrix is
    /// at least the ratio of its extreme diagonal entries), which can be
    /// far below it. `1` for an empty set.
    pub(super) fn diagonal_condition_estimate(&self) -> f64 {
        let cap = self.cap;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for a in 0..self.len() {
            let d = self.l[a * cap + a];
            lo = lo.min(d);
            hi = hi.max(d);
        }
        if self.len() == 0 {
            1.0
        } else {
            (hi / lo) * (hi / lo)
        }
    }

    /// A lower bound on the condition number of `S = L L^T` (`1` for an
    /// empty set): the larger of [`Self::diagonal_condition_estimate`] and
    /// `max_i S_ii ||S^{-1} b|| / ||b||` for a right-hand side
    /// `b` of entries `+-1`, each sign chosen as the forward solve reaches
    /// it so that the solution grows (the LINPACK estimator's heuristic).
    /// The diagonal ratio alone can be far below the condition number: a
    /// 3-row set of a weak 5-DOF level had 166 for it where the solve lost
    /// seven digits. Two triangular solves; `row` is their scratch.
    pub(super) fn condition_estimate(&mut self) -> f64 {
        let (w, cap) = (self.len(), self.cap);
        if w == 0 {
            return 1.0;
        }
        let diagonal = self.diagonal_condition_estimate();
        let l = &self.l;
        let mut s_max = 0.0f64;
        for a in 0..w {
            s_max = s_max.max(l[a * cap..=a * cap + a].iter().map(|v| v * v).sum());
        }
        // L y = b, then L^T x = y, in place.
        let x = &mut self.row[..w];
        for i in 0..w {
            let sum: f64 = (0..i).map(|j| l[i * cap + j] * x[j]).sum();
            let b = if sum > 0.0 { -1.0 } else { 1.0 };
            x[i] = (b - sum) / l[i * cap + i];
        }
        for i in (0..w).rev() {
            let sum: f64 = (i + 1..w).map(|j| l[j * cap + i] * x[j]).sum();
            x[i] = (x[i] - sum) / l[i * cap + i];
        }
        let inverse = x.iter().map(|v| v * v).sum::<f64>().sqrt() / (w as f64).sqrt();
        diagonal.max(s_max * inverse)
    }

    /// Removes member `i`; the members after it move up by one.
    pub(super) fn remove(&mut self, i: usize) {
        debug_assert!(!self.staged, "factorize staged members first");
        let (w, dim, cap) = (self.len(), self.dim, self.cap);
        debug_assert!(i < w);
        self.members.remove(i);
        self.c.copy_within((i + 1) * dim..w * dim, i * dim);
        self.u.copy_within((i + 1) * dim..w * dim, i * dim);
        // Delete row i of L: row a > i moves to a - 1 and keeps its a + 1
        // entries, one right of the diagonal, which Givens rotations of
        // columns (j, j + 1) then zero, row j first: S without row and
        // column i is L' L'^T.
        for a in i + 1..w {
            self.l.copy_within(a * cap..a * cap + a + 1, (a - 1) * cap);
        }
        for j in i..w - 1 {
            let (x, y) = (self.l[j * cap + j], self.l[j * cap + j + 1]);
            let r = x.hypot(y);
            let (cs, sn) = if r > 0.0 { (x / r, y / r) } else { (1.0, 0.0) };
            self.l[j * cap + j] = r;
            self.l[j * cap + j + 1] = 0.0;
            for b in j + 1..w - 1 {
                let (p, q) = (self.l[b * cap + j], self.l[b * cap + j + 1]);
                self.l[b * cap + j] = cs * p + sn * q;
                self.l[b * cap + j + 1] = cs * q - sn * p;
            }
        }
    }

    /// `v <- S^{-1} v` (`v` has `len()` entries).
    pub(super) fn solve(&self, v: &mut [f64]) {
        debug_assert!(!self.staged, "factorize staged members first");
        let (w, cap) = (self.len(), self.cap);
        debug_assert_eq!(v.len(), w);
        // L y = v, row by row.
        for a in 0..w {
            let done = dot(&self.l[a * cap..a * cap + a], &v[..a]);
            v[a] = (v[a] - done) / self.l[a * cap + a];
        }
        // L^T x = y, from the last row up, eliminating column a from the
        // rows above it.
        for a in (0..w).rev() {
            v[a] /= self.l[a * cap + a];
            let xa = v[a];
            let (head, _) = v.split_at_mut(a);
            axpy(-xa, &self.l[a * cap..a * cap + a], head);
        }
    }
}

#[cfg(test)]
mod tests {
    //! Pushes and removes in any order leave a factor whose solves are
    //! those of the Schur complement formed from scratch.

    use super::*;
    use crate::solver::test_support::Lcg;

    /// A random symmetric positive definite `H` (`n x n`, column-major) and
    /// its inverse applied to `c`, by Gaussian elimination.
    fn h_inverse(h: &[f64], n: usize, c: &[f64]) -> Vec<f64> {
        let mut a = h.to_vec();
        let mut x = c.to_vec();
        for k in 0..n {
            let p = a[k + k * n];
            for i in k + 1..n {
                let f = a[i + k * n] / p;
                for j in k..n {
                    a[i + j * n] -= f * a[k + j * n];
                }
                x[i] -= f * x[k];
            }
        }
        for k in (0..n).rev() {
            let s: f64 = (k + 1..n).map(|j| a[k + j * n] * x[j]).sum();
            x[k] = (x[k] - s) / a[k + k * n];
        }
        x
    }

    /// [`SetFactor::condition_estimate`] is a lower bound on `cond_2(S)`
    /// (the eigenvalues of `S` formed from scratch), never below the ratio
    /// of `L`'s diagonal, and close to `cond_2(S)` on sets of nearly
    /// dependent normals with `H = I`, whose diagonal can look benign.
    #[test]
    fn the_condition_estimate_is_a_lower_bound_that_sees_weak_sets() {
        let mut rng = Lcg(5);
        let mut within_100 = 0;
        for case in 0..200 {
            let dim = 4 + case % 5;
            // (Sizes and entries that keep cond(S) below 1e12, where the
            // eigenvalues formed here are accurate.)
            let w = if case % 2 == 0 {
                2 + case % (dim - 1)
            } else {
                2 + case % 3
            };
            let mut set = SetFactor::new(dim);
            set.clear(dim);
            let mut c_all = Vec::new();
            let base: Vec<f64> = (0..dim).map(|_| rng.range(-1.0, 1.0)).collect();
            let spread = 10f64.powf(-rng.range(0.0, 5.0));
            let big = 10f64.powf(rng.range(0.5, 1.5));
            for r in 0..w {
                let c: Vec<f64> = if case % 2 == 0 {
                    // A common direction plus small independent parts.
                    base.iter()
                        .map(|b| b + spread * rng.range(-1.0, 1.0))
                        .collect()
                } else {
                    // Row r of a unit lower triangular L with large entries:
                    // S = L L^T, whose factor's diagonal is all ones.
                    (0..dim)
                        .map(|j| match j.cmp(&r) {
                            std::cmp::Ordering::Less => big * rng.range(-1.0, 1.0),
                            std::cmp::Ordering::Equal => 1.0,
                            std::cmp::Ordering::Greater => 0.0,
                        })
                        .collect()
                };
                assert!(set.push(r, 1.0, &c, &c), "case {case}");
                c_all.push(c);
            }
            let s = faer::Mat::from_fn(w, w, |a, b| {
                c_all[a]
                    .iter()
                    .zip(&c_all[b])
                    .map(|(x, y)| x * y)
                    .sum::<f64>()
            });
            let eig = s
                .self_adjoint_eigenvalues(faer::Side::Lower)
                .expect("eigenvalues");
            let (lo, hi) = eig
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
            let cond = hi / lo;
            let cap = set.cap;
            let diag = (0..w).map(|a| set.l[a * cap + a]);
            let (dlo, dhi) = diag.fold((f64::INFINITY, 0.0f64), |(l, h), d| (l.min(d), h.max(d)));
            let estimate = set.condition_estimate();
            assert!(
                estimate <= cond * (1.0 + 1e-6),
                "case {case}: {estimate} above {cond}"
            );
            assert!(estimate >= (dhi / dlo).powi(2), "case {case}");
            within_100 += usize::from(estimate * 100.0 >= cond);
        }
        assert!(within_100 >= 180, "{within_100} of 200 within a factor 100");
    }

    #[test]
    fn updates_solve_as_the_complement_formed_from_scratch() {
        let mut rng = Lcg(21);
        for case in 0..60 {
            let n = 3 + case % 9;
            // H = B B^T + I.
            let b: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
            let mut h = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    h[i + j * n] = (0..n).map(|k| b[i + k * n] * b[j + k * n]).sum::<f64>()
                        + if i == j { 1.0 } else { 0.0 };
                }
            }
            let rows: Vec<Vec<f64>> = (0..2 * n)
                .map(|_| (0..n).map(|_| rng.range(-1.0, 1.0)).collect())
                .collect();
            let mut f = SetFactor::new(n);
            f.clear(n);
            let mut set: Vec<usize> = Vec::new();
            for step in 0..4 * n {
                let remove = !set.is_empty() && (set.len() == n || rng.range(0.0, 1.0) < 0.4);
                if remove {
                    let i = (rng.range(0.0, set.len() as f64) as usize).min(set.len() - 1);
                    f.remove(i);
                    set.remove(i);
                } else {
                    let r = (rng.range(0.0, rows.len() as f64) as usize).min(rows.len() - 1);
                    if set.contains(&r) {
                        continue;
                    }
                    let u = h_inverse(&h, n, &rows[r]);
                    assert!(f.push(r, 1.0, &rows[r], &u), "case {case} step {step}");
                    set.push(r);
                }
                assert_eq!(f.members().iter().map(|m| m.0).collect::<Vec<_>>(), set);
                // S from scratch, and S x = rhs through the factor.
                let w = set.len();
                let s: Vec<f64> = (0..w * w)
                    .map(|e| {
                        let (i, j) = (e % w, e / w);
                        dot(&rows[set[i]], &h_inverse(&h, n, &rows[set[j]]))
                    })
                    .collect();
                let rhs: Vec<f64> = (0..w).map(|_| rng.range(-1.0, 1.0)).collect();
                let mut x = rhs.clone();
                f.solve(&mut x);
                for i in 0..w {
                    let back: f64 = (0..w).map(|j| s[i + j * w] * x[j]).sum();
                    assert!(
                        (back - rhs[i]).abs() < 1e-9,
                        "case {case} step {step}: row {i}: {back} against {}",
                        rhs[i]
                    );
                }
            }
        }
    }

    #[test]
    fn a_set_factorised_at_once_solves_as_one_pushed_row_by_row() {
        let mut rng = Lcg(23);
        for case in 0..40 {
            let n = 4 + case % 20;
            let b: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
            let mut h = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    h[i + j * n] = (0..n).map(|k| b[i + k * n] * b[j + k * n]).sum::<f64>()
                        + if i == j { 0.1 } else { 0.0 };
                }
            }
            let w = 1 + case % n;
            let rows: Vec<Vec<f64>> = (0..w)
                .map(|_| (0..n).map(|_| rng.range(-1.0, 1.0)).collect())
                .collect();
            let (mut pushed, mut staged) = (SetFactor::new(n), SetFactor::new(n));
            pushed.clear(n);
            staged.clear(n);
            for (r, c) in rows.iter().enumerate() {
                let u = h_inverse(&h, n, c);
                assert!(pushed.push(r, 1.0, c, &u), "case {case}");
                let (cs, us) = staged.stage(r, 1.0).expect("room");
                cs.copy_from_slice(c);
                us.copy_from_slice(&u);
            }
            assert_eq!(staged.factorize(), w, "case {case}");
            assert_eq!(staged.members(), pushed.members());
            let rhs: Vec<f64> = (0..w).map(|_| rng.range(-1.0, 1.0)).collect();
            let (mut a, mut b) = (rhs.clone(), rhs.clone());
            pushed.solve(&mut a);
            staged.solve(&mut b);
            let scale = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for i in 0..w {
                assert!(
                    (a[i] - b[i]).abs() <= 1e-9 * scale,
                    "case {case}: {a:?} {b:?}"
                );
            }
            // Updates work on a factor made at once.
            if w > 1 {
                staged.remove(0);
                pushed.remove(0);
                let (mut a, mut b) = (rhs[1..].to_vec(), rhs[1..].to_vec());
                pushed.solve(&mut a);
                staged.solve(&mut b);
                for i in 0..w - 1 {
                    assert!((a[i] - b[i]).abs() <= 1e-9 * scale, "case {case}");
                }
            }
        }
    }

    #[test]
    fn a_dependent_set_keeps_the_members_before_the_dependent_one() {
        let mut f = SetFactor::new(3);
        f.clear(3);
        let rows = [[2.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 3.0, 0.0]];
        for (r, c) in rows.iter().enumerate() {
            let (cs, us) = f.stage(r, 1.0).expect("room");
            cs.copy_from_slice(c);
            us.copy_from_slice(c);
        }
        assert_eq!(f.factorize(), 2);
        assert_eq!(f.members(), [(0, 1.0), (1, 1.0)]);
        // The factor kept is the two rows' (H = I): S = [4 2; 2 2].
        let mut v = [6.0, 4.0];
        f.solve(&mut v);
        assert!(
            (v[0] - 1.0).abs() < 1e-15 && (v[1] - 1.0).abs() < 1e-15,
            "{v:?}"
        );
        // The third row still depends on them; a fourth does not.
        assert!(!f.push(2, 1.0, &rows[2], &rows[2]));
        let c = [0.0, 0.0, 1.0];
        assert!(f.push(3, 1.0, &c, &c));
    }

    #[test]
    fn a_dependent_row_is_refused_and_changes_nothing() {
        let mut f = SetFactor::new(3);
        f.clear(3);
        let c1 = [1.0, 0.0, 0.0];
        let c2 = [0.0, 1.0, 0.0];
        assert!(f.push(0, 1.0, &c1, &c1));
        assert!(f.push(1, -1.0, &c2, &c2));
        // c1 + c2 lies in the span of the set.
        let c3 = [1.0, 1.0, 0.0];
        assert!(!f.push(2, 1.0, &c3, &c3));
        assert_eq!(f.len(), 2);
        let mut v = [2.0, 3.0];
        f.solve(&mut v);
        assert_eq!(v, [2.0, 3.0]);
    }
}
