//! The task stack: per level, the weighted task Jacobians `A_k` and desired
//! rates `b_k`, evaluated and checked each tick.

use faer::{Mat, MatMut, MatRef};

use super::SolveError;
use super::builder::LevelSpec;
use super::info::{ItemKind, LevelFailure};
use super::kernels::{WIDE_MIN_N, abs_sum, axpy, norm2_scaled, wide, zero};
use crate::tasks::TickContext;

/// One level's tasks, stacked.
#[derive(Debug)]
pub(super) struct LevelTasks {
    /// Task rows of the level.
    pub(super) rows: usize,
    /// Rows of each task, as built, and its first row.
    dims: Vec<usize>,
    starts: Vec<usize>,
    /// This tick's `sqrt(weight)` of every row.
    sqrt_weight: Vec<f64>,
    /// `A_k`: the level's task Jacobians, weighted (`rows x n`, column-major
    /// without padding: column `j` is `a[j * rows..(j + 1) * rows]`), with
    /// `b_k` (`-sqrt(w) gain e`) and the tasks' errors `e`.
    a: Vec<f64>,
    /// Joints (columns of `A_k`).
    n: usize,
    pub(super) b: Vec<f64>,
    error: Vec<f64>,
    /// The tasks' feed-forward terms (this tick).
    feedforward: Vec<f64>,
    /// `||A_k||_F` (this tick).
    pub(super) a_norm: f64,
    /// Whether each task is switched on ([`Hqp::set_task_enabled`]): an
    /// off task is not evaluated and its rows are zero.
    ///
    /// [`Hqp::set_task_enabled`]: super::Hqp::set_task_enabled
    pub(super) enabled: Vec<bool>,
    /// When [`LevelTasks::selection`] holds: per row, its nonzero entry's
    /// column and value (0 and 0 for a zero row); and scratch for the
    /// count of its nonzero entries and the sum of their columns.
    selected: Vec<usize>,
    coefficient: Vec<f64>,
    count: Vec<f64>,
    column_sum: Vec<f64>,
    /// Scratch: the squares of each row's weighted entries, summed.
    row_sums: Vec<f64>,
    /// This tick's rows were found to be last tick's selection again
    /// ([`weigh_same_selection`], which sets each row's entry aside in
    /// `held`), so [`LevelTasks::detect_selection`] need not scan them.
    same_selection: bool,
    held: Vec<f64>,
    /// `A_k` is a row selection this tick ([`LevelTasks::detect_selection`]).
    pub(super) selection: bool,
    /// The selection is diagonal: a row per joint, and each nonzero row
    /// `r` selects joint `r` (a posture), so `A_k Z` is `Z` with its rows
    /// scaled ([`LevelTasks::select_rows_into`]).
    diagonal: bool,
    /// `Some(a)` when this tick's selection is uniform: every nonzero row
    /// of `A_k` is `a e_j^T`, one `a`, each joint `j` at most once (a
    /// posture, whose floating base may be left free). Then `(A_k Z)^T
    /// (A_k Z) = a^2 (Z^T Z - Z_U^T Z_U) = a^2 (I - Z_U^T Z_U)` for an
    /// orthonormal `Z`, `Z_U` its rows at the joints no row selects
    /// ([`LevelTasks::unselected`]).
    pub(super) uniform_selection: Option<f64>,
    /// The joints no row of a uniform selection selects (the first
    /// `unselected_count`), and scratch: the joints selected.
    unselected: Vec<usize>,
    unselected_count: usize,
    seen: Vec<bool>,
}

/// From this many entries of `A_k` on, a level is checked for a row
/// selection ([`LevelTasks::detect_selection`], vectorised); an arm's levels
/// cost less as products than the check.
const SELECTION_MIN_ENTRIES: usize = 256;

/// Every level's tasks.
#[derive(Debug)]
pub(super) struct TaskStack {
    n: usize,
    pub(super) levels: Vec<LevelTasks>,
}

impl TaskStack {
    pub(super) fn new(n: usize, levels: &[LevelSpec]) -> Self {
        let levels = levels
            .iter()
            .map(|level| LevelTasks::new(level.tasks.iter().map(|t| t.dim()).collect(), n))
            .collect();
        Self { n, levels }
    }

    /// The most task rows of a level.
    pub(super) fn max_rows(&self) -> usize {
        self.levels.iter().map(|l| l.rows).max().unwrap_or(0)
    }

    /// Evaluates level `k`'s tasks at `state`. The first task that fails
    /// (an error; a non-finite error, Jacobian entry, gain, weight or
    /// desired rate; a negative gain or weight; Jacobian rows so large that
    /// the level's Frobenius norm overflows) is returned, and the level's
    /// rows are then zero (it asks for nothing).
    ///
    /// # Errors
    /// [`SolveError::ShapeChanged`] for a task whose row count changed.
    pub(super) fn evaluate(
        &mut self,
        k: usize,
        spec: &mut LevelSpec,
        context: &TickContext<'_>,
    ) -> Result<Option<LevelFailure>, SolveError> {
        let state = context.state;
        let n = self.n;
        let w = &mut self.levels[k];
        let mut row = 0;
        let mut norm2 = 0.0;
        // Every task's block of A_k zeroed at once (the tasks write only
        // their nonzero entries; a switched-off task's rows stay zero).
        zero(&mut w.a[..w.rows * n]);
        for (index, task) in spec.tasks.iter_mut().enumerate() {
            let dim = w.dims[index];
            let actual = task.dim();
            if actual != dim {
                return Err(SolveError::ShapeChanged {
                    level: k,
                    item: ItemKind::Task,
                    index,
                    expected: dim,
                    actual,
                });
            }
            // The task writes its Jacobian straight into A_k's rows, which
            // are then checked, weighted and summed up in one pass.
            let err = &mut w.error[row..row + dim];
            let rows = w.rows;
            let jac =
                MatMut::from_column_major_slice_with_stride_mut(&mut w.a[row..], dim, n, rows);
            if !w.enabled[index] {
                // Switched off: zero rows (what a weight of 0 gives), and
                // the task is not asked.
                err.fill(0.0);
                w.feedforward[row..row + dim].fill(0.0);
                w.sqrt_weight[row..row + dim].fill(0.0);
                w.b[row..row + dim].fill(0.0);
                row += dim;
                continue;
            }
            if let Err(cause) = task.evaluate(state, err, jac) {
                w.clear();
                return Ok(Some(LevelFailure::Task { index, cause }));
            }
            let feedforward = &mut w.feedforward[row..row + dim];
            feedforward.fill(0.0);
            if task.has_feedforward() {
                if let Err(cause) = task.feedforward(context, feedforward) {
                    w.clear();
                    return Ok(Some(LevelFailure::Task { index, cause }));
                }
            }
            // Each row's weight and gain (a pose task's position and
            // orientation rows differ); all must be finite and >= 0.
            let mut finite = err.iter().all(|v| v.is_finite());
            let sqrt_weight = &mut w.sqrt_weight[row..row + dim];
            for (r, (sw, (b, (e, f)))) in sqrt_weight
                .iter_mut()
                .zip(
                    w.b[row..row + dim]
                        .iter_mut()
                        .zip(err.iter().zip(feedforward.iter())),
                )
                .enumerate()
            {
                let (weight, gain) = (task.row_weight(r), task.row_gain(r));
                finite &= weight.is_finite() && weight >= 0.0 && gain.is_finite() && gain >= 0.0;
                *sw = weight.sqrt();
                *b = *sw * (f - gain * e);
                finite &= b.is_finite();
            }
            // A non-finite Jacobian entry makes `norm2` non-finite (its
            // weighted square is infinite or not a number, and the sum of
            // squares cannot cancel it), so the norm's check covers the
            // entries too; `||A_k||_F` must be finite anyway: the level's
            // scaling uses it.
            if n >= WIDE_MIN_N {
                // Whole-body: per-row sums, vectorised across the rows.
                let sums = &mut w.row_sums[..dim];
                sums.fill(0.0);
                let a = &mut w.a;
                // A level of one task that was a selection last tick (a
                // posture) is checked against that selection first.
                w.same_selection = dim == rows
                    && w.selection
                    && weigh_same_selection(
                        &mut a[..rows * n],
                        &w.selected[..rows],
                        &w.count[..rows],
                        &mut w.held[..rows],
                        sqrt_weight,
                        sums,
                    );
                if !w.same_selection {
                    wide(
                        #[inline(always)]
                        || match dim {
                            // A pose's and a position's rows: their sums stay
                            // in registers across the columns.
                            6 => weigh_rows::<6>(a, rows, row, sqrt_weight, sums),
                            3 => weigh_rows::<3>(a, rows, row, sqrt_weight, sums),
                            _ => {
                                for col in a.chunks_exact_mut(rows.max(1)) {
                                    for ((v, sw), s) in col[row..row + dim]
                                        .iter_mut()
                                        .zip(sqrt_weight.iter())
                                        .zip(sums.iter_mut())
                                    {
                                        *v *= sw;
                                        *s += *v * *v;
                                    }
                                }
                            }
                        },
                    );
                }
                norm2 += sums.iter().sum::<f64>();
            } else {
                let a = &mut w.a;
                match dim {
                    // An arm's usual task sizes, the row count known.
                    2 => weigh_rows_into_sum::<2>(a, rows, row, sqrt_weight, &mut norm2),
                    3 => weigh_rows_into_sum::<3>(a, rows, row, sqrt_weight, &mut norm2),
                    6 => weigh_rows_into_sum::<6>(a, rows, row, sqrt_weight, &mut norm2),
                    _ => {
                        for col in a.chunks_exact_mut(rows.max(1)) {
                            for (v, sw) in col[row..row + dim].iter_mut().zip(sqrt_weight.iter()) {
                                *v *= sw;
                                norm2 += *v * *v;
                            }
                        }
                    }
                }
            }
            if !(finite && norm2.is_finite()) {
                w.clear();
                return Ok(Some(LevelFailure::InvalidTaskOutput { index }));
            }
            row += dim;
        }
        w.a_norm = norm2.sqrt();
        w.detect_selection();
        Ok(None)
    }

    /// The error `e` of task `index` of level `k` (as last evaluated).
    pub(super) fn task_error(&self, k: usize, index: usize) -> &[f64] {
        let w = &self.levels[k];
        let start = w.starts[index];
        &w.error[start..start + w.dims[index]]
    }

    /// `out = A_k qdot - b_k` at `qdot` (row by row: a level has few rows,
    /// and one short axpy per joint costs more).
    #[inline]
    pub(super) fn residual_into(&self, k: usize, qdot: &[f64], out: &mut [f64]) {
        let w = &self.levels[k];
        let res = &mut out[..w.rows];
        if w.selection {
            // The one product of each row, added to zero as the sum below
            // would (the same bits, signed zeros included).
            for ((r, b), (&j, &a)) in res
                .iter_mut()
                .zip(&w.b)
                .zip(w.selected.iter().zip(&w.coefficient))
            {
                *r = (0.0 + qdot[j] * a) - b;
            }
            return;
        }
        match w.rows {
            // An arm's task rows: the sums stay in registers.
            1 => residual_fixed::<1>(&w.a, &w.b, qdot, res),
            2 => residual_fixed::<2>(&w.a, &w.b, qdot, res),
            3 => residual_fixed::<3>(&w.a, &w.b, qdot, res),
            4 => residual_fixed::<4>(&w.a, &w.b, qdot, res),
            5 => residual_fixed::<5>(&w.a, &w.b, qdot, res),
            6 => residual_fixed::<6>(&w.a, &w.b, qdot, res),
            _ => {
                res.fill(0.0);
                for (j, &qj) in qdot.iter().enumerate() {
                    if qj != 0.0 {
                        axpy(qj, w.column(j), res);
                    }
                }
                for (r, b) in res.iter_mut().zip(&w.b) {
                    *r -= b;
                }
            }
        }
    }

    /// `||A_k qdot - b_k||`, using `scratch`.
    pub(super) fn residual(&self, k: usize, qdot: &[f64], scratch: &mut [f64]) -> f64 {
        self.residual_into(k, qdot, scratch);
        norm2_scaled(&scratch[..self.levels[k].rows])
    }
}

/// [`weigh_rows_with`], each weighted entry's square added to `norm2`
/// in turn: the arm-sized loop of [`TaskStack::evaluate`] with the row
/// count known (the same operations in the same order, the same bits).
#[inline(always)]
fn weigh_rows_into_sum<const D: usize>(
    a: &mut [f64],
    rows: usize,
    row: usize,
    sqrt_weight: &[f64],
    norm2: &mut f64,
) {
    let mut sum = *norm2;
    weigh_rows_with::<D>(a, rows, row, sqrt_weight, |_, square| sum += square);
    *norm2 = sum;
}

/// For a level of one task whose `A_k` was a row selection last tick (a
/// posture): whether the rows the task just wrote (`a`, unweighted) are
/// that selection again. Each row's entry at last tick's column (`selected`,
/// none where `count` is zero) is set aside in `held`, and one vectorised
/// sum of the magnitudes of the whole block must then be zero (a NaN
/// elsewhere makes it NaN). If so, only those entries are weighted, and
/// `sums` gets each row's sum of squares as the dense loop adds it up (its
/// square, the other entries adding `+0`): the same bits, in one pass over
/// the block instead of a weighting pass and a scan. If not, `a` is left as
/// the task wrote it.
#[inline(always)]
fn weigh_same_selection(
    a: &mut [f64],
    selected: &[usize],
    count: &[f64],
    held: &mut [f64],
    sqrt_weight: &[f64],
    sums: &mut [f64],
) -> bool {
    let rows = selected.len();
    for r in 0..rows {
        held[r] = if count[r] == 0.0 {
            0.0
        } else {
            std::mem::replace(&mut a[r + selected[r] * rows], 0.0)
        };
    }
    let same = wide(
        #[inline(always)]
        || abs_sum(a) == 0.0,
    );
    for r in 0..rows {
        if count[r] != 0.0 {
            let entry = &mut a[r + selected[r] * rows];
            *entry = if same {
                held[r] * sqrt_weight[r]
            } else {
                held[r]
            };
            if same {
                sums[r] = *entry * *entry;
            }
        }
    }
    same
}

/// `out = A q - b` for `D` rows (`a` column-major, `D` per column): the
/// general loop of [`TaskStack::residual_into`] with the row count known,
/// so that the sums stay in registers (the same products, added in the same
/// order, exact-zero entries of `q` skipped: the same bits).
#[inline(always)]
fn residual_fixed<const D: usize>(a: &[f64], b: &[f64], q: &[f64], out: &mut [f64]) {
    let mut acc = [0.0f64; D];
    for (col, &qj) in a.chunks_exact(D).zip(q) {
        if qj != 0.0 {
            for (s, &v) in acc.iter_mut().zip(col) {
                *s += qj * v;
            }
        }
    }
    for ((o, s), &bi) in out.iter_mut().zip(acc).zip(b) {
        *o = s - bi;
    }
}

/// [`weigh_rows_with`], each weighted entry's square added to its row's
/// sum (`sums`, `D` entries): the whole-body loop of
/// [`TaskStack::evaluate`] with the row count known, so that the sums stay
/// in registers (the same operations in the same order, the same bits).
#[inline(always)]
fn weigh_rows<const D: usize>(
    a: &mut [f64],
    rows: usize,
    row: usize,
    sqrt_weight: &[f64],
    sums: &mut [f64],
) {
    let mut s = [0.0f64; D];
    weigh_rows_with::<D>(a, rows, row, sqrt_weight, |i, square| s[i] += square);
    sums[..D].copy_from_slice(&s);
}

/// Weights a task's `D` rows (from `row` on) in every column of `a`
/// (column-major, `rows` per column) by `sqrt_weight`, and hands each
/// weighted entry's square to `add` with its row (`0..D`), column by
/// column and in row order within a column.
#[inline(always)]
fn weigh_rows_with<const D: usize>(
    a: &mut [f64],
    rows: usize,
    row: usize,
    sqrt_weight: &[f64],
    mut add: impl FnMut(usize, f64),
) {
    let mut sw = [0.0f64; D];
    sw.copy_from_slice(&sqrt_weight[..D]);
    for col in a.chunks_exact_mut(rows.max(1)) {
        let c = &mut col[row..row + D];
        for i in 0..D {
            c[i] *= sw[i];
            add(i, c[i] * c[i]);
        }
    }
}

impl LevelTasks {
    /// `A_k`, column-major `rows x n`.
    pub(super) fn a_slice(&self) -> &[f64] {
        &self.a[..self.rows * self.n]
    }

    /// `A_k` as a matrix view (`rows x n`).
    pub(super) fn a(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.a, self.rows, self.n)
    }

    /// Column `j` of `A_k`.
    #[inline]
    pub(super) fn column(&self, j: usize) -> &[f64] {
        &self.a[j * self.rows..(j + 1) * self.rows]
    }

    /// Storage for tasks of `dims` rows each, on `n` joints.
    fn new(dims: Vec<usize>, n: usize) -> Self {
        let starts = dims
            .iter()
            .scan(0, |row, d| {
                let start = *row;
                *row += d;
                Some(start)
            })
            .collect();
        let rows = dims.iter().sum();
        Self {
            rows,
            enabled: vec![true; dims.len()],
            dims,
            starts,
            sqrt_weight: vec![0.0; rows],
            a: vec![0.0; rows * n],
            n,
            b: vec![0.0; rows],
            error: vec![0.0; rows],
            feedforward: vec![0.0; rows],
            a_norm: 0.0,
            selected: vec![0; rows],
            coefficient: vec![0.0; rows],
            count: vec![0.0; rows],
            column_sum: vec![0.0; rows],
            row_sums: vec![0.0; rows],
            same_selection: false,
            held: vec![0.0; rows],
            selection: false,
            diagonal: false,
            uniform_selection: None,
            unselected: vec![0; n],
            unselected_count: 0,
            seen: vec![false; n],
        }
    }

    /// Finds whether `A_k` is a weighted row selection (at most one
    /// nonzero entry per row, as in a posture or joint task) and sets
    /// [`Self::selection`], recording each row's column and coefficient. Then
    /// `A_k Z` is the selected rows of `Z`, scaled
    /// ([`Self::select_rows_into`]), and `A_k qdot` the selected entries of
    /// `qdot`: copies instead of products.
    ///
    /// Branch-free counts per row (nonzero entries, and the sum of their
    /// columns, which is the column when there is one; exact in `f64`),
    /// checked after columns 2, 4, 8, .. so that a dense level stops within
    /// its first columns.
    fn detect_selection(&mut self) {
        let (rows, n) = (self.rows, self.n);
        self.uniform_selection = None;
        self.diagonal = false;
        if rows * n < SELECTION_MIN_ENTRIES {
            self.selection = false;
            return;
        }
        if std::mem::take(&mut self.same_selection) {
            // Last tick's counts and columns hold, but for the rows whose
            // entry is a zero now (a weight of zero): those count none.
            for r in 0..rows {
                if self.count[r] != 0.0 && self.a[r + self.selected[r] * rows] == 0.0 {
                    (self.count[r], self.selected[r]) = (0.0, 0);
                }
            }
        } else if self.scan_selection() {
            for r in 0..rows {
                // The column sum of a row with one entry is that column.
                self.selected[r] = self.column_sum[r] as usize;
            }
        } else {
            self.selection = false;
            return;
        }
        self.selection = true;
        self.diagonal = rows == n;
        for r in 0..rows {
            let j = self.selected[r];
            self.coefficient[r] = if self.count[r] == 0.0 {
                0.0
            } else {
                self.diagonal &= j == r;
                self.a[r + j * rows]
            };
        }
        self.uniform_selection = self.find_uniform_selection();
    }

    /// Counts each row's nonzero entries and sums their columns
    /// (`count`, `column_sum`): `false` as soon as a row has two.
    fn scan_selection(&mut self) -> bool {
        let (rows, n) = (self.rows, self.n);
        wide(
            #[inline(always)]
            || {
                let count = &mut self.count[..rows];
                let column = &mut self.column_sum[..rows];
                count.fill(0.0);
                column.fill(0.0);
                let mut check = 2;
                for j in 0..n {
                    let jf = j as f64;
                    for ((&v, c), s) in self.a[j * rows..(j + 1) * rows]
                        .iter()
                        .zip(count.iter_mut())
                        .zip(column.iter_mut())
                    {
                        let nonzero = if v != 0.0 { 1.0 } else { 0.0 };
                        *c += nonzero;
                        *s += nonzero * jf;
                    }
                    if j + 1 == check || j + 1 == n {
                        if count.iter().any(|&c| c > 1.0) {
                            return false;
                        }
                        check *= 2;
                    }
                }
                true
            },
        )
    }

    /// `Some(s)` when `(A_k Z)^T (A_k Z) = s (I - Z_U^T Z_U)` for every
    /// orthonormal `Z` (`s = a^2`, see [`Self::uniform_selection`]).
    pub(super) fn gram_scale(&self) -> Option<f64> {
        self.uniform_selection.map(|a| a * a)
    }

    /// Joints (columns of `A_k`).
    pub(super) fn n(&self) -> usize {
        self.n
    }

    /// The joints `U` no row of a uniform selection selects (see
    /// [`Self::uniform_selection`]).
    pub(super) fn unselected(&self) -> &[usize] {
        &self.unselected[..self.unselected_count]
    }

    /// `Some(a)` when the selection found is uniform (see
    /// [`Self::uniform_selection`]), with the joints it leaves out.
    fn find_uniform_selection(&mut self) -> Option<f64> {
        let rows = self.rows;
        let mut a = None;
        self.seen.fill(false);
        for (&j, &c) in self.selected[..rows].iter().zip(&self.coefficient[..rows]) {
            if c == 0.0 {
                continue;
            }
            if *a.get_or_insert(c) != c || std::mem::replace(&mut self.seen[j], true) {
                return None;
            }
        }
        self.unselected_count = 0;
        for (j, &seen) in self.seen.iter().enumerate() {
            if !seen {
                self.unselected[self.unselected_count] = j;
                self.unselected_count += 1;
            }
        }
        a
    }

    /// `out = A_k Z` for a level whose [`Self::selection`] holds: row `r` is `a_r Z[j_r, :]` (`z`: column-major, `n` rows,
    /// `free` columns; `out`: its first `rows` rows of `free` columns). The
    /// same numbers as the product, whose other terms are exact zeros.
    pub(super) fn select_rows_into(&self, z: &[f64], free: usize, out: &mut Mat<f64>) {
        let (rows, n) = (self.rows, self.n);
        let (column, coefficient) = (&self.selected[..rows], &self.coefficient[..rows]);
        if self.diagonal {
            // Row r of the product is a_r Z[r, :] (a zero row's a_r is
            // zero: 0 + 0 z as below), column by column without the
            // gather, which the compiler vectorises.
            for c in 0..free {
                let zc = &z[c * n..(c + 1) * n];
                for (o, (&a, &zv)) in out.col_as_slice_mut(c)[..rows]
                    .iter_mut()
                    .zip(coefficient.iter().zip(zc))
                {
                    *o = 0.0 + a * zv;
                }
            }
            return;
        }
        for c in 0..free {
            let zc = &z[c * n..(c + 1) * n];
            for (o, (&j, &a)) in out.col_as_slice_mut(c)[..rows]
                .iter_mut()
                .zip(column.iter().zip(coefficient))
            {
                // Added to zero as the product would (a signed zero too).
                *o = 0.0 + a * zc[j];
            }
        }
    }

    /// No task: `A_k = 0`, `b_k = 0`.
    pub(super) fn clear(&mut self) {
        self.a.fill(0.0);
        self.b.fill(0.0);
        self.error.fill(0.0);
        self.a_norm = 0.0;
        self.selection = false;
        self.same_selection = false;
        self.diagonal = false;
        self.uniform_selection = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::kernels::zeros_padded;
    use crate::solver::test_support::Lcg;
    use faer::linalg::matmul::matmul;
    use faer::{Accum, MatRef, Par};

    /// A level of `rows` rows on `n` joints with `A_k` from `entry(r, j)`.
    fn level(rows: usize, n: usize, entry: impl Fn(usize, usize) -> f64) -> LevelTasks {
        let mut level = LevelTasks::new(vec![rows], n);
        for j in 0..n {
            for r in 0..rows {
                level.a[r + j * rows] = entry(r, j);
            }
        }
        level.detect_selection();
        level
    }

    /// A posture (rows `a e_j^T`, one `a`, each joint once, zero rows for
    /// a free base) is a uniform selection, with the joints it leaves out;
    /// two weights, a joint twice, or a general row is not.
    #[test]
    fn a_posture_is_a_uniform_selection() {
        let n = 20;
        // Rows 0..6 zero (a floating base left free), then one per joint.
        let posture = |r: usize, j: usize| if r >= 6 && r == j { 0.5 } else { 0.0 };
        let level_of = |entry: &dyn Fn(usize, usize) -> f64| level(n, n, entry);
        let p = level_of(&posture);
        assert_eq!(p.uniform_selection, Some(0.5));
        assert_eq!(p.unselected(), &[0, 1, 2, 3, 4, 5]);
        assert_eq!(p.gram_scale(), Some(0.25));
        // Every joint, in another order.
        let permuted = level_of(&|r, j| if j == (r * 7) % n { 2.0 } else { 0.0 });
        assert_eq!(permuted.uniform_selection, Some(2.0));
        assert!(permuted.unselected().is_empty());
        // Two weights.
        let two = level_of(&|r, j| {
            if r == j {
                if r < 3 { 1.0 } else { 2.0 }
            } else {
                0.0
            }
        });
        assert!(two.selection && two.uniform_selection.is_none());
        // A joint selected twice (its other column left out).
        let twice = level_of(&|r, j| if j == r.min(n - 2) { 1.0 } else { 0.0 });
        assert!(twice.selection && twice.uniform_selection.is_none());
        // A general row.
        let general = level_of(&|r, j| {
            if r == j || (r == 3 && j == 4) {
                1.0
            } else {
                0.0
            }
        });
        assert!(!general.selection && general.uniform_selection.is_none());
        // A cleared level.
        let mut cleared = level_of(&posture);
        cleared.clear();
        assert!(cleared.uniform_selection.is_none());
    }

    #[test]
    fn a_selection_gives_the_products_bits() {
        let mut rng = Lcg(7);
        for case in 0..200 {
            let n = 16 + case % 40;
            // Every fourth case a posture's shape: a row per joint, row r
            // at joint r (the diagonal path of `select_rows_into`).
            let diagonal = case % 4 == 3;
            let rows = if diagonal { n } else { 16 + (case * 7) % 50 };
            // Each row: zero, or one entry (any sign, any scale) at a
            // random column.
            let picks: Vec<Option<(usize, f64)>> = (0..rows)
                .map(|r| {
                    (rng.range(0.0, 1.0) > 0.2).then(|| {
                        let j = if diagonal {
                            r
                        } else {
                            (rng.range(0.0, n as f64) as usize).min(n - 1)
                        };
                        (j, rng.range(-2.0, 2.0) * 10f64.powf(rng.range(-8.0, 8.0)))
                    })
                })
                .collect();
            let level = level(rows, n, |r, j| match picks[r] {
                Some((c, v)) if c == j => v,
                _ => 0.0,
            });
            assert!(level.selection, "case {case}");
            assert!(!diagonal || level.diagonal, "case {case}");
            let free = 1 + case % n;
            let z: Vec<f64> = (0..n * free).map(|_| rng.range(-1.0, 1.0)).collect();
            let mut selected = zeros_padded(rows, free);
            level.select_rows_into(&z, free, &mut selected);
            let mut product = zeros_padded(rows, free);
            matmul(
                product.as_mut(),
                Accum::Replace,
                level.a(),
                MatRef::from_column_major_slice(&z, n, free),
                1.0,
                Par::Seq,
            );
            for c in 0..free {
                for r in 0..rows {
                    assert_eq!(
                        selected[(r, c)].to_bits(),
                        product[(r, c)].to_bits(),
                        "case {case}: ({r}, {c})"
                    );
                }
            }
            // The residual: the same bits as the sum over every column.
            let stack = TaskStack {
                n,
                levels: vec![level],
            };
            let qdot: Vec<f64> = (0..n)
                .map(|j| {
                    if j % 5 == 0 {
                        0.0
                    } else {
                        rng.range(-3.0, 3.0)
                    }
                })
                .collect();
            let mut fast = vec![0.0; rows];
            stack.residual_into(0, &qdot, &mut fast);
            let mut dense = stack;
            dense.levels[0].selection = false;
            let mut slow = vec![0.0; rows];
            dense.residual_into(0, &qdot, &mut slow);
            for r in 0..rows {
                assert_eq!(fast[r].to_bits(), slow[r].to_bits(), "case {case}: row {r}");
            }
        }
    }

    #[test]
    fn a_row_with_two_entries_is_not_a_selection() {
        // The second entry of one row, at every column (between the checks
        // at columns 2, 4, 8, .., and at the last).
        let (rows, n) = (20, 37);
        for second in 1..n {
            let level = level(rows, n, |r, j| {
                if (r == 5 && (j == 0 || j == second)) || (r != 5 && j == r) {
                    1.0
                } else {
                    0.0
                }
            });
            assert!(!level.selection, "second entry at column {second}");
        }
        // A dense level, and a posture with a zero row, as they are.
        assert!(!level(20, 37, |r, j| (r + j) as f64 + 1.0).selection);
        assert!(level(20, 37, |r, j| if r == j && r != 3 { 2.0 } else { 0.0 }).selection);
        // Below the size checked, never a selection (products are cheaper).
        assert!(!level(4, 6, |r, j| if r == j { 1.0 } else { 0.0 }).selection);
    }

    /// Random entries with exact zeros and signed zeros among them.
    fn hostile(rng: &mut Lcg) -> f64 {
        match (rng.range(0.0, 8.0)) as usize {
            0 => 0.0,
            1 => -0.0,
            2 => rng.range(-1e-300, 1e-300),
            3 => rng.range(-1e200, 1e200),
            _ => rng.range(-3.0, 3.0),
        }
    }

    /// The fixed-size residual and weighting give the general loops' bits
    /// (zero and signed-zero entries of `qdot` and `A` included).
    #[test]
    fn fixed_size_residual_and_weighting_give_the_general_loops_bits() {
        let mut rng = Lcg(11);
        for case in 0..600 {
            let d = 1 + case % 6;
            let n = 1 + (case * 5) % 15;
            let a: Vec<f64> = (0..d * n).map(|_| hostile(&mut rng)).collect();
            let b: Vec<f64> = (0..d).map(|_| hostile(&mut rng)).collect();
            let q: Vec<f64> = (0..n).map(|_| hostile(&mut rng)).collect();
            // The general loop of `residual_into`.
            let mut expected = vec![0.0; d];
            for (j, &qj) in q.iter().enumerate() {
                if qj != 0.0 {
                    axpy(qj, &a[j * d..(j + 1) * d], &mut expected);
                }
            }
            for (r, b) in expected.iter_mut().zip(&b) {
                *r -= b;
            }
            let mut got = vec![f64::NAN; d];
            match d {
                1 => residual_fixed::<1>(&a, &b, &q, &mut got),
                2 => residual_fixed::<2>(&a, &b, &q, &mut got),
                3 => residual_fixed::<3>(&a, &b, &q, &mut got),
                4 => residual_fixed::<4>(&a, &b, &q, &mut got),
                5 => residual_fixed::<5>(&a, &b, &q, &mut got),
                _ => residual_fixed::<6>(&a, &b, &q, &mut got),
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&got),
                bits(&expected),
                "residual, {d} rows, {n} joints"
            );

            // A task of `d` rows from row `row` of a level of `rows` rows.
            if !matches!(d, 2 | 3 | 6) {
                continue;
            }
            let (row, rows) = (case % 3, case % 3 + d + case % 2);
            let level: Vec<f64> = (0..rows * n).map(|_| hostile(&mut rng)).collect();
            let sw: Vec<f64> = (0..d).map(|_| rng.range(0.0, 3.0)).collect();
            let start = hostile(&mut rng);
            let (mut expected, mut expected_sum) = (level.clone(), start);
            for col in expected.chunks_exact_mut(rows) {
                for (v, s) in col[row..row + d].iter_mut().zip(&sw) {
                    *v *= s;
                    expected_sum += *v * *v;
                }
            }
            let (mut got, mut got_sum) = (level, start);
            match d {
                2 => weigh_rows_into_sum::<2>(&mut got, rows, row, &sw, &mut got_sum),
                3 => weigh_rows_into_sum::<3>(&mut got, rows, row, &sw, &mut got_sum),
                _ => weigh_rows_into_sum::<6>(&mut got, rows, row, &sw, &mut got_sum),
            }
            assert_eq!(bits(&got), bits(&expected), "weights, {d} rows");
            assert_eq!(got_sum.to_bits(), expected_sum.to_bits(), "sum, {d} rows");
        }
    }

    /// A task that writes given rows (every entry, signed zeros too) with
    /// given per-row weights.
    #[derive(Debug, Clone)]
    struct Rows {
        rows: usize,
        /// Column-major, `rows x n`.
        a: Vec<f64>,
        weights: Vec<f64>,
    }

    impl crate::tasks::Task for Rows {
        fn dim(&self) -> usize {
            self.rows
        }
        fn evaluate(
            &mut self,
            _: &crate::model::KinematicState,
            error: &mut [f64],
            mut jacobian: MatMut<'_, f64>,
        ) -> Result<(), crate::tasks::TaskError> {
            for (r, e) in error.iter_mut().enumerate() {
                *e = 0.1 * r as f64;
            }
            for j in 0..jacobian.ncols() {
                for r in 0..self.rows {
                    jacobian[(r, j)] = self.a[r + j * self.rows];
                }
            }
            Ok(())
        }
        fn gain(&self) -> f64 {
            1.0
        }
        fn weight(&self) -> f64 {
            1.0
        }
        fn row_weight(&self, row: usize) -> f64 {
            self.weights[row]
        }
        fn name(&self) -> &str {
            "rows"
        }
    }

    /// A level evaluated tick after tick (which checks each tick's rows
    /// against the tick before's selection) ends each tick exactly as a
    /// level evaluated once, from scratch: the same weighted rows, norm,
    /// selection and coefficients to the bit, and the same failures,
    /// whatever changes between ticks (new values, a weight of zero, an
    /// entry zeroed or of either sign, moved, a second entry, a NaN, a zero
    /// row filled, the task off for a tick).
    #[test]
    fn a_level_kept_across_ticks_equals_one_evaluated_afresh() {
        let mut rng = Lcg(2212);
        for case in 0..300 {
            let n = 16 + case % 30;
            let rows = if case % 3 == 0 {
                n
            } else {
                10 + (case * 7) % 30
            };
            let model = std::sync::Arc::new(crate::solver::test_support::serial_chain(n));
            let state = crate::model::KinematicState::new(model);
            let context = TickContext {
                state: &state,
                dt: 0.002,
                previous_qdot: &vec![0.0; n],
                predicted: None,
            };
            let pick = |rng: &mut Lcg| (rng.range(0.0, n as f64) as usize).min(n - 1);
            let mut columns: Vec<Option<usize>> = (0..rows)
                .map(|r| {
                    (rng.range(0.0, 1.0) > 0.1)
                        .then(|| if case % 3 == 0 { r } else { pick(&mut rng) })
                })
                .collect();
            let mut task = Rows {
                rows,
                a: vec![0.0; rows * n],
                weights: vec![4.0; rows],
            };
            let spec = |task: &Rows| LevelSpec {
                tasks: vec![Box::new(task.clone())],
                constraints: Vec::new(),
            };
            let mut kept = TaskStack::new(n, &[spec(&task)]);
            let mut kept_spec = spec(&task);
            for tick in 0..12 {
                let r = (rng.range(0.0, rows as f64) as usize).min(rows - 1);
                let mut off = false;
                match (rng.range(0.0, 10.0)) as usize {
                    0 => task.weights[r] = 0.0,
                    1 => task.weights[r] = rng.range(0.0, 9.0),
                    2 => columns[r] = Some(pick(&mut rng)),
                    3 => columns[r] = None,
                    4 => off = true,
                    _ => {}
                }
                task.a.fill(0.0);
                for (r, c) in columns.iter().enumerate() {
                    if let Some(c) = c {
                        let v = rng.range(-2.0, 2.0);
                        task.a[r + c * rows] = match (rng.range(0.0, 12.0)) as usize {
                            0 => 0.0,
                            1 => -0.0,
                            2 => 1e-300 * v,
                            _ => v,
                        };
                    } else if rng.range(0.0, 1.0) < 0.3 {
                        task.a[r + pick(&mut rng) * rows] = -0.0;
                    }
                }
                match (rng.range(0.0, 16.0)) as usize {
                    0 => task.a[r + pick(&mut rng) * rows] = 0.5,
                    1 => task.a[r + pick(&mut rng) * rows] = f64::NAN,
                    _ => {}
                }
                let mut fresh = TaskStack::new(n, &[spec(&task)]);
                let mut fresh_spec = spec(&task);
                kept_spec.tasks[0] = Box::new(task.clone());
                kept.levels[0].enabled[0] = !off;
                fresh.levels[0].enabled[0] = !off;
                let got = kept.evaluate(0, &mut kept_spec, &context).unwrap();
                let want = fresh.evaluate(0, &mut fresh_spec, &context).unwrap();
                let at = format!("case {case}, tick {tick}");
                assert_eq!(got, want, "{at}");
                let (g, w) = (&kept.levels[0], &fresh.levels[0]);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(g.a_slice()), bits(w.a_slice()), "{at}: A");
                assert_eq!(bits(&g.b), bits(&w.b), "{at}: b");
                assert_eq!(g.a_norm.to_bits(), w.a_norm.to_bits(), "{at}: norm");
                assert_eq!(
                    (g.selection, g.diagonal, g.uniform_selection),
                    (w.selection, w.diagonal, w.uniform_selection),
                    "{at}"
                );
                if w.selection {
                    assert_eq!(g.selected, w.selected, "{at}");
                    assert_eq!(bits(&g.coefficient), bits(&w.coefficient), "{at}");
                }
                if w.uniform_selection.is_some() {
                    assert_eq!(g.unselected(), w.unselected(), "{at}");
                }
            }
        }
    }
}
