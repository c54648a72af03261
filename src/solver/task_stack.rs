//! The task stack: per level, the weighted task Jacobians `A_k` and desired
//! rates `b_k`, evaluated and checked each tick.

use faer::Mat;

use super::SolveError;
use super::builder::LevelSpec;
use super::info::{ItemKind, LevelFailure};
use super::kernels::{axpy, norm2_scaled, zeros_padded};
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
    /// `A_k`: the level's task Jacobians, weighted (`rows x n`), with `b_k`
    /// (`-sqrt(w) gain e`) and the tasks' errors `e`.
    pub(super) a: Mat<f64>,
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
}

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
            .map(|level| {
                let dims: Vec<usize> = level.tasks.iter().map(|t| t.dim()).collect();
                let starts = dims
                    .iter()
                    .scan(0, |row, d| {
                        let start = *row;
                        *row += d;
                        Some(start)
                    })
                    .collect();
                let rows = dims.iter().sum();
                LevelTasks {
                    rows,
                    dims,
                    starts,
                    sqrt_weight: vec![0.0; rows],
                    a: zeros_padded(rows, n),
                    b: vec![0.0; rows],
                    error: vec![0.0; rows],
                    feedforward: vec![0.0; rows],
                    a_norm: 0.0,
                    enabled: vec![true; level.tasks.len()],
                }
            })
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
            let mut jac = w.a.as_mut().submatrix_mut(row, 0, dim, n);
            jac.fill(0.0);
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
            for j in 0..n {
                for (v, sw) in w.a.col_as_slice_mut(j)[row..row + dim]
                    .iter_mut()
                    .zip(sqrt_weight.iter())
                {
                    *v *= sw;
                    norm2 += *v * *v;
                }
            }
            if !(finite && norm2.is_finite()) {
                w.clear();
                return Ok(Some(LevelFailure::InvalidTaskOutput { index }));
            }
            row += dim;
        }
        w.a_norm = norm2.sqrt();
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
        res.fill(0.0);
        for (j, &qj) in qdot.iter().enumerate() {
            if qj != 0.0 {
                axpy(qj, w.a.col_as_slice(j), res);
            }
        }
        for (r, b) in res.iter_mut().zip(&w.b) {
            *r -= b;
        }
    }

    /// `||A_k qdot - b_k||`, using `scratch`.
    pub(super) fn residual(&self, k: usize, qdot: &[f64], scratch: &mut [f64]) -> f64 {
        self.residual_into(k, qdot, scratch);
        norm2_scaled(&scratch[..self.levels[k].rows])
    }
}

impl LevelTasks {
    /// No task: `A_k = 0`, `b_k = 0`.
    pub(super) fn clear(&mut self) {
        self.a.fill(0.0);
        self.b.fill(0.0);
        self.error.fill(0.0);
        self.a_norm = 0.0;
    }
}
