// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! The hierarchy: levels, handles, workspace and the per-tick cascade.

use std::marker::PhantomData;
use std::time::{Duration, Instant};

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

use super::clarabel_backend::ClarabelBackend;
use super::kernels::{axpy, cholesky, cholesky_solve, dot, norm2, zeros_padded};
use super::qp::{DenseActiveSetBackend, DenseQp, QpBackend, QpStatus};
use super::{BackendKind, DenseQpSettings, HqpSettings, SolveError};
use crate::constraints::{Constraint, ConstraintContext, ConstraintKind, ConstraintRows};
use crate::model::KinematicState;
use crate::tasks::Task;

/// Typed handle of a task owned by an [`Hqp`]: [`Hqp::task_mut`] returns
/// `&mut T` for retargeting between ticks.
#[derive(Debug)]
pub struct TaskHandle<T> {
    level: usize,
    index: usize,
    _type: PhantomData<fn() -> T>,
}

impl<T> Clone for TaskHandle<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for TaskHandle<T> {}

/// Typed handle of a constraint owned by an [`Hqp`].
#[derive(Debug)]
pub struct ConstraintHandle<C> {
    level: usize,
    index: usize,
    _type: PhantomData<fn() -> C>,
}

impl<C> Clone for ConstraintHandle<C> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<C> Copy for ConstraintHandle<C> {}

#[derive(Debug, Default)]
struct LevelSpec {
    tasks: Vec<Box<dyn Task>>,
    constraints: Vec<Box<dyn Constraint>>,
}

/// Collects the levels, tasks and constraints of a hierarchy; [`build`]
/// sizes every buffer.
///
/// [`build`]: HqpBuilder::build
#[derive(Debug)]
pub struct HqpBuilder {
    dof: usize,
    levels: Vec<LevelSpec>,
}

impl HqpBuilder {
    /// A hierarchy for a robot with `dof` joints.
    pub fn new(dof: usize) -> Self {
        Self {
            dof,
            levels: Vec::new(),
        }
    }

    fn level_mut(&mut self, level: usize) -> &mut LevelSpec {
        if self.levels.len() <= level {
            self.levels.resize_with(level + 1, LevelSpec::default);
        }
        &mut self.levels[level]
    }

    /// Adds a task at `level` (0 = highest priority; levels are created as
    /// needed).
    pub fn task<T: Task>(&mut self, level: usize, task: T) -> TaskHandle<T> {
        let tasks = &mut self.level_mut(level).tasks;
        tasks.push(Box::new(task));
        TaskHandle {
            level,
            index: tasks.len() - 1,
            _type: PhantomData,
        }
    }

    /// Adds a constraint that holds from `level` down to the lowest level.
    pub fn constraint<C: Constraint>(
        &mut self,
        level: usize,
        constraint: C,
    ) -> ConstraintHandle<C> {
        let constraints = &mut self.level_mut(level).constraints;
        constraints.push(Box::new(constraint));
        ConstraintHandle {
            level,
            index: constraints.len() - 1,
            _type: PhantomData,
        }
    }

    /// Sizes the workspace and prepares the QP backend. Everything the
    /// per-tick [`Hqp::solve`] needs is allocated here.
    ///
    /// # Errors
    /// [`SolveError::InvalidSettings`], [`SolveError::EmptyHierarchy`].
    pub fn build(self, settings: HqpSettings) -> Result<Hqp, SolveError> {
        settings.validate()?;
        if self.levels.is_empty() {
            return Err(SolveError::EmptyHierarchy);
        }
        Ok(Hqp::new(self.dof, self.levels, settings))
    }
}

/// How a level's QP ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LevelStatus {
    /// Solved.
    Optimal,
    /// Solved to reduced accuracy.
    ReducedAccuracy,
    /// The hard rows introduced at this level were infeasible; they were
    /// relaxed (and the relaxation is kept below).
    InfeasibleRelaxed,
    /// The iteration cap was hit; the level's best iterate was used.
    IterationLimit,
    /// The level could not be solved; it contributes nothing (`qdot` is the
    /// one of the level above).
    Failed,
    /// Not solved yet.
    NotSolved,
}

/// Diagnostics of one level after [`Hqp::solve`].
#[derive(Debug, Clone)]
pub struct LevelInfo {
    /// Outcome.
    pub status: LevelStatus,
    /// `||A_k qdot - b_k||` with the final `qdot` (task units per second).
    pub residual: f64,
    /// Largest slack this level used \[row units\].
    pub slack: f64,
    /// Inner QP iterations (both solves when relaxed).
    pub iterations: u32,
    /// The level's QP went to the backend. `false` when the active-set
    /// shortcut ([`HqpSettings::active_set_shortcut`]) found its optimum or
    /// the level had no freedom left to use.
    pub used_backend: bool,
    /// Wall time of the level (task evaluation excluded).
    pub time: Duration,
    /// Rank this level removed from the nullspace.
    pub rank: usize,
    active: Vec<bool>,
}

impl LevelInfo {
    /// One flag per constraint row of the hierarchy (in order of level, then
    /// constraint, then row): `true` when the row is at one of its bounds in
    /// this level's solution. Rows not yet introduced are `false`.
    pub fn active_rows(&self) -> &[bool] {
        &self.active
    }

    /// Number of active rows.
    pub fn active_count(&self) -> usize {
        self.active.iter().filter(|a| **a).count()
    }
}

/// One constraint row of the hierarchy.
#[derive(Debug, Clone, Copy)]
struct RowInfo {
    /// Level that introduces the row.
    level: usize,
    /// Slack weight for soft rows.
    soft: Option<f64>,
    /// For rows of a plain joint-bound constraint (`A = I`): the joint.
    joint: Option<usize>,
}

/// Per-level sizes and QP buffers.
#[derive(Debug)]
struct LevelWork {
    rows: usize,
    /// `A_k`: the level's task Jacobians, weighted (`rows x n`), with
    /// `b_k` (`-sqrt(w) gain e`) and the tasks' errors `e`.
    a: Mat<f64>,
    b: Vec<f64>,
    error: Vec<f64>,
    /// Rows active at this level (introduced at <= level).
    active_rows: usize,
    /// Rows introduced at this level, and the soft ones among them.
    own_rows: usize,
    own_soft: usize,
    /// Rows at a bound in this level's last solution, with their side
    /// (`+1` lower, `-1` upper): the working set tried first next tick.
    guess: Vec<(usize, f64)>,
}

/// A hierarchical QP: owns its tasks, constraints, workspace and QP backend.
/// Built by [`HqpBuilder`].
#[derive(Debug)]
pub struct Hqp {
    dof: usize,
    settings: HqpSettings,
    levels: Vec<LevelSpec>,
    work: Vec<LevelWork>,
    info: Vec<LevelInfo>,
    backend: Box<dyn QpBackend>,
    // Constraint rows of all levels, stacked in level order.
    row_info: Vec<RowInfo>,
    c_all: Mat<f64>,
    lo_all: Vec<f64>,
    hi_all: Vec<f64>,
    relax_lo: Vec<f64>,
    relax_hi: Vec<f64>,
    /// The coefficients of the rows that are not plain joint bounds, copied
    /// row-major (`c_rows[r * n..(r + 1) * n]` is row `r`; joint-bound rows
    /// are `e_i^T` and are never stored).
    c_rows: Vec<f64>,
    /// Per row: `||C_r||^2` (this tick), `C_r qdot` at the current `qdot`,
    /// and `||C_r Z||^2` (this level, QP path only).
    row_c2: Vec<f64>,
    row_val: Vec<f64>,
    row_cz2: Vec<f64>,
    // Cascade state.
    /// Orthonormal basis `Z` of the nullspace of the levels solved so far,
    /// column-major `n x n`: its first `free` columns (`n x free`);
    /// `N = Z Z^T`.
    nullspace: Vec<f64>,
    /// Dimension of the remaining freedom.
    free: usize,
    /// `Z` is still the identity (no level removed rank yet this tick).
    identity_nullspace: bool,
    /// Per joint: the row of the level QP that carries its joint bounds.
    joint_row: Vec<Option<usize>>,
    qdot: Vec<f64>,
    previous_qdot: Vec<f64>,
    /// This level's joint step `Z z` (length `n`).
    step: Vec<f64>,
    /// Factor of the level's small Gram matrix (see `factor_level`), a
    /// right-hand side for it, and the level's `mu`.
    gram: Vec<f64>,
    gram_rhs: Vec<f64>,
    level_mu: f64,
    /// The level's unconstrained minimiser `z_u`.
    qp_z: Vec<f64>,
    /// Working-set check: normals `c_i` (`free` each), `U = H^{-1} C^T`,
    /// `S = C U` and the right-hand side / multipliers.
    kkt_c: Vec<f64>,
    kkt_u: Vec<f64>,
    kkt_s: Vec<f64>,
    kkt_rhs: Vec<f64>,
    /// Working-set check: the targets and the refinement residual.
    kkt_t: Vec<f64>,
    kkt_e: Vec<f64>,
    /// `||A_k||_F` per level (this tick).
    a_norm: Vec<f64>,
    m_k: Mat<f64>,
    cn: Mat<f64>,
    /// `(A_k Z)^T`, factorised in place by the nullspace update.
    qr_w: Vec<f64>,
    /// Householder vectors (`free` each) and their `2 / v^T v`.
    qr_v: Vec<f64>,
    qr_beta: Vec<f64>,
    /// `Q_2`, the columns of `Q` that span the new nullspace, and the
    /// product `Z Q_2`.
    qr_q: Vec<f64>,
    qr_z: Vec<f64>,
    // QP buffers sized for the largest level problem.
    qp_h: Vec<f64>,
    qp_g: Vec<f64>,
    qp_c: Vec<f64>,
    qp_lo: Vec<f64>,
    qp_hi: Vec<f64>,
    qp_xlo: Vec<f64>,
    qp_xhi: Vec<f64>,
    qp_x: Vec<f64>,
    /// Which hierarchy row each QP row comes from, and the shape (rows,
    /// variables) of the last QP passed to the backend.
    qp_rows: Vec<QpRow>,
    last_qp_shape: (usize, usize),
    residual_scratch: Vec<f64>,
    /// The shortcut's relative feasibility tolerance for rows outside the
    /// working set: the dense backend's (its default for other backends).
    feasibility_tolerance: f64,
}

/// One general row of a level's QP.
#[derive(Debug, Clone, Copy, Default)]
struct QpRow {
    /// The hierarchy row it is built from.
    source: usize,
    /// Slack column and its coefficient, for a relaxed row.
    slack: Option<(usize, f64)>,
    /// The row's normal has no component in the remaining freedom (only the
    /// slack enters).
    frozen: bool,
}

impl Hqp {
    /// Starts a hierarchy for `dof` joints (same as [`HqpBuilder::new`]).
    pub fn builder(dof: usize) -> HqpBuilder {
        HqpBuilder::new(dof)
    }

    fn new(dof: usize, levels: Vec<LevelSpec>, settings: HqpSettings) -> Self {
        let n = dof;
        let mut row_info = Vec::new();
        for (k, level) in levels.iter().enumerate() {
            for c in &level.constraints {
                let soft = match c.kind() {
                    ConstraintKind::Hard => None,
                    ConstraintKind::Soft { weight } => Some(weight),
                };
                let bounds = c.is_joint_bounds() && c.dim() == n;
                row_info.extend((0..c.dim()).map(|i| RowInfo {
                    level: k,
                    soft,
                    joint: bounds.then_some(i),
                }));
            }
        }
        let total_rows = row_info.len();
        let level_count = levels.len();
        let feasibility_tolerance = match &settings.backend {
            BackendKind::DenseActiveSet(s) => s.feasibility_tolerance,
            _ => DenseQpSettings::DEFAULT_FEASIBILITY_TOLERANCE,
        };
        let mut backend: Box<dyn QpBackend> = match settings.backend {
            BackendKind::Clarabel(s) => Box::new(ClarabelBackend::new(s)),
            BackendKind::DenseActiveSet(s) => Box::new(DenseActiveSetBackend::new(s)),
            #[cfg(feature = "osqp")]
            BackendKind::Osqp(s) => Box::new(super::OsqpBackend::new(s)),
        };
        let mut work = Vec::new();
        let (mut max_nx, mut max_m, mut max_task_rows) = (n, 0, 0);
        for (k, level) in levels.iter().enumerate() {
            let rows: usize = level.tasks.iter().map(|t| t.dim()).sum();
            let active_rows = row_info.iter().filter(|r| r.level <= k).count();
            let own_rows = row_info.iter().filter(|r| r.level == k).count();
            let own_soft = row_info
                .iter()
                .filter(|r| r.level == k && r.soft.is_some())
                .count();
            for mode in [Mode::Hard, Mode::Soft, Mode::Elastic] {
                let slacks = mode.slacks(own_soft, own_rows);
                backend.prepare(mode.slot(k), n + slacks, active_rows + slacks);
            }
            max_nx = max_nx.max(n + own_rows);
            max_m = max_m.max(active_rows + own_rows);
            max_task_rows = max_task_rows.max(rows);
            work.push(LevelWork {
                rows,
                a: zeros_padded(rows, n),
                b: vec![0.0; rows],
                error: vec![0.0; rows],
                active_rows,
                own_rows,
                own_soft,
                guess: Vec::with_capacity(n),
            });
        }
        let info = (0..levels.len())
            .map(|_| LevelInfo {
                status: LevelStatus::NotSolved,
                residual: 0.0,
                slack: 0.0,
                iterations: 0,
                used_backend: false,
                time: Duration::ZERO,
                rank: 0,
                active: vec![false; total_rows],
            })
            .collect();
        Self {
            dof,
            settings,
            levels,
            work,
            info,
            backend,
            row_info,
            c_all: zeros_padded(total_rows, n),
            lo_all: vec![0.0; total_rows],
            hi_all: vec![0.0; total_rows],
            relax_lo: vec![0.0; total_rows],
            relax_hi: vec![0.0; total_rows],
            c_rows: vec![0.0; total_rows * n],
            row_c2: vec![0.0; total_rows],
            row_val: vec![0.0; total_rows],
            row_cz2: vec![0.0; total_rows],
            nullspace: vec![0.0; n * n],
            free: n,
            identity_nullspace: true,
            joint_row: vec![None; n],
            qdot: vec![0.0; n],
            previous_qdot: vec![0.0; n],
            step: vec![0.0; n],
            gram: vec![0.0; max_task_rows.max(n).pow(2)],
            gram_rhs: vec![0.0; max_task_rows.max(n)],
            level_mu: 0.0,
            qp_z: vec![0.0; n],
            kkt_c: vec![0.0; n * n],
            kkt_u: vec![0.0; n * n],
            kkt_s: vec![0.0; n * n],
            kkt_rhs: vec![0.0; n],
            kkt_t: vec![0.0; n],
            kkt_e: vec![0.0; n],
            a_norm: vec![0.0; level_count],
            m_k: zeros_padded(max_task_rows, n),
            cn: zeros_padded(total_rows, n),
            qr_w: vec![0.0; max_task_rows * n],
            qr_v: vec![0.0; n * n],
            qr_beta: vec![0.0; n],
            qr_q: vec![0.0; n * n],
            qr_z: vec![0.0; n * n],
            qp_h: vec![0.0; max_nx * max_nx],
            qp_g: vec![0.0; max_nx],
            qp_c: vec![0.0; max_m * max_nx],
            qp_lo: vec![0.0; max_m],
            qp_hi: vec![0.0; max_m],
            qp_xlo: vec![0.0; max_nx],
            qp_xhi: vec![0.0; max_nx],
            qp_x: vec![0.0; max_nx],
            qp_rows: vec![QpRow::default(); max_m],
            last_qp_shape: (0, 0),
            residual_scratch: vec![0.0; max_task_rows],
            feasibility_tolerance,
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Number of levels.
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// The settings.
    pub fn settings(&self) -> &HqpSettings {
        &self.settings
    }

    /// Diagnostics of every level from the last [`solve`](Self::solve).
    pub fn info(&self) -> &[LevelInfo] {
        &self.info
    }

    /// The task behind `handle`, for retargeting between ticks.
    pub fn task_mut<T: Task>(&mut self, handle: TaskHandle<T>) -> Option<&mut T> {
        let task: &mut dyn Task = self
            .levels
            .get_mut(handle.level)?
            .tasks
            .get_mut(handle.index)?
            .as_mut();
        (task as &mut dyn std::any::Any).downcast_mut::<T>()
    }

    /// The task behind `handle`.
    pub fn task<T: Task>(&self, handle: TaskHandle<T>) -> Option<&T> {
        let task: &dyn Task = self
            .levels
            .get(handle.level)?
            .tasks
            .get(handle.index)?
            .as_ref();
        (task as &dyn std::any::Any).downcast_ref::<T>()
    }

    /// The constraint behind `handle`.
    pub fn constraint_mut<C: Constraint>(&mut self, handle: ConstraintHandle<C>) -> Option<&mut C> {
        let c: &mut dyn Constraint = self
            .levels
            .get_mut(handle.level)?
            .constraints
            .get_mut(handle.index)?
            .as_mut();
        (c as &mut dyn std::any::Any).downcast_mut::<C>()
    }

    /// Forgets the previous command (used by
    /// [`JointAccelerationLimit`](crate::constraints::JointAccelerationLimit)).
    pub fn reset_previous_qdot(&mut self, qdot: &[f64]) -> Result<(), SolveError> {
        check_len(qdot.len(), self.dof)?;
        self.previous_qdot.copy_from_slice(qdot);
        Ok(())
    }

    /// Solves the hierarchy at `state` for a control period `dt` \[s\] and
    /// writes the joint velocity \[rad/s\] into `qdot`. Does not allocate.
    ///
    /// A level that is infeasible or fails is reported in [`Hqp::info`]
    /// with a best-effort `qdot`; `Err` only for misuse.
    ///
    /// # Errors
    /// [`SolveError::DofMismatch`], [`SolveError::WrongLength`],
    /// [`SolveError::InvalidDt`], [`SolveError::ShapeChanged`], task and
    /// constraint failures ([`SolveError::Task`], [`SolveError::Constraint`],
    /// [`SolveError::NonFiniteTask`], [`SolveError::InvalidConstraintRows`]).
    pub fn solve(
        &mut self,
        state: &KinematicState,
        dt: f64,
        qdot: &mut [f64],
    ) -> Result<&[LevelInfo], SolveError> {
        let n = self.dof;
        if state.dof() != n {
            return Err(SolveError::DofMismatch {
                expected: n,
                actual: state.dof(),
            });
        }
        check_len(qdot.len(), n)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SolveError::InvalidDt);
        }
        self.evaluate_constraints(state, dt)?;
        for k in 0..self.levels.len() {
            self.evaluate_tasks(k, state)?;
        }
        self.nullspace.fill(0.0);
        for i in 0..n {
            self.nullspace[i + i * n] = 1.0;
        }
        self.free = n;
        self.identity_nullspace = true;
        self.qdot.fill(0.0);
        self.row_val.fill(0.0);
        self.relax_lo.copy_from_slice(&self.lo_all);
        self.relax_hi.copy_from_slice(&self.hi_all);
        // One clock reading per level boundary.
        let mut start = Instant::now();
        for k in 0..self.levels.len() {
            self.solve_level(k);
            let end = Instant::now();
            self.info[k].time = end.duration_since(start);
            start = end;
        }
        for k in 0..self.levels.len() {
            let residual = self.residual(k);
            self.info[k].residual = residual;
        }
        qdot.copy_from_slice(&self.qdot);
        self.previous_qdot.copy_from_slice(&self.qdot);
        Ok(&self.info)
    }

    fn evaluate_constraints(&mut self, state: &KinematicState, dt: f64) -> Result<(), SolveError> {
        let n = self.dof;
        let mut row = 0;
        let context = ConstraintContext {
            state,
            dt,
            previous_qdot: &self.previous_qdot,
        };
        for (k, level) in self.levels.iter_mut().enumerate() {
            for (index, c) in level.constraints.iter_mut().enumerate() {
                let dim = c.dim();
                if row + dim > self.row_info.len() || self.row_info[row].level != k {
                    return Err(SolveError::ShapeChanged { level: k, index });
                }
                let mut a = self.c_all.as_mut().submatrix_mut(row, 0, dim, n);
                a.fill(0.0);
                let lower = &mut self.lo_all[row..row + dim];
                let upper = &mut self.hi_all[row..row + dim];
                lower.fill(f64::NEG_INFINITY);
                upper.fill(f64::INFINITY);
                c.evaluate(&context, ConstraintRows { a, lower, upper })
                    .map_err(|source| SolveError::Constraint {
                        level: k,
                        index,
                        source,
                    })?;
                // One pass over the rows: finite, ||C_r||^2, and the
                // row-major copy of the general rows.
                // (A constraint's rows are all plain joint bounds or none.)
                let general = self.row_info[row].joint.is_none();
                let mut finite_rows = true;
                let c2 = &mut self.row_c2[row..row + dim];
                c2.fill(0.0);
                for j in 0..n {
                    let col = &self.c_all.col_as_slice(j)[row..row + dim];
                    for (i, (&v, s)) in col.iter().zip(c2.iter_mut()).enumerate() {
                        finite_rows &= v.is_finite();
                        *s += v * v;
                        if general {
                            self.c_rows[(row + i) * n + j] = v;
                        }
                    }
                }
                let bounds_ok = (row..row + dim).all(|i| {
                    !self.lo_all[i].is_nan()
                        && !self.hi_all[i].is_nan()
                        && self.lo_all[i] <= self.hi_all[i]
                });
                if !(finite_rows && bounds_ok) {
                    return Err(SolveError::InvalidConstraintRows { level: k, index });
                }
                row += dim;
            }
        }
        if row != self.row_info.len() {
            return Err(SolveError::ShapeChanged { level: 0, index: 0 });
        }
        Ok(())
    }

    fn evaluate_tasks(&mut self, k: usize, state: &KinematicState) -> Result<(), SolveError> {
        let n = self.dof;
        let w = &mut self.work[k];
        let mut row = 0;
        let mut norm2 = 0.0;
        for (index, task) in self.levels[k].tasks.iter_mut().enumerate() {
            let dim = task.dim();
            if row + dim > w.rows {
                return Err(SolveError::ShapeChanged { level: k, index });
            }
            // The task writes its Jacobian straight into A_k's rows, which
            // are then checked, weighted and summed up in one pass.
            let err = &mut w.error[row..row + dim];
            let mut jac = w.a.as_mut().submatrix_mut(row, 0, dim, n);
            jac.fill(0.0);
            task.evaluate(state, err, jac)
                .map_err(|source| SolveError::Task {
                    level: k,
                    index,
                    source,
                })?;
            let sw = task.weight().sqrt();
            let gain = task.gain();
            let mut finite = err.iter().all(|v| v.is_finite());
            for j in 0..n {
                for v in &mut w.a.col_as_slice_mut(j)[row..row + dim] {
                    finite &= v.is_finite();
                    *v *= sw;
                    norm2 += *v * *v;
                }
            }
            if !finite {
                return Err(SolveError::NonFiniteTask { level: k, index });
            }
            for i in 0..dim {
                w.b[row + i] = -sw * gain * err[i];
            }
            row += dim;
        }
        if row != w.rows {
            return Err(SolveError::ShapeChanged { level: k, index: 0 });
        }
        self.a_norm[k] = norm2.sqrt();
        Ok(())
    }

    /// One level of the cascade: the active-set shortcut if a guessed
    /// working set passes, otherwise the level QP (relaxed if infeasible);
    /// then accumulates qdot, keeps slack and shrinks the nullspace.
    fn solve_level(&mut self, k: usize) {
        let n = self.dof;
        let rows = self.work[k].rows;
        let nz = self.free;
        // M = A_k Z (a copy while Z is still I).
        if self.identity_nullspace {
            self.m_k
                .as_mut()
                .submatrix_mut(0, 0, rows, n)
                .copy_from(self.work[k].a.as_ref());
        } else {
            matmul(
                self.m_k.as_mut().submatrix_mut(0, 0, rows, nz),
                Accum::Replace,
                self.work[k].a.as_ref(),
                MatRef::from_column_major_slice(&self.nullspace[..n * nz], n, nz),
                1.0,
                Par::Seq,
            );
        }
        let norm2: f64 = (0..nz)
            .map(|j| {
                let c = &self.m_k.col_as_slice(j)[..rows];
                dot(c, c)
            })
            .sum();
        // Residual at z = 0: r = A_k qdot_{k-1} - b_k.
        self.task_residual(k);

        // No freedom left for this level's tasks (A_k N_{k-1} = 0 up to the
        // rank tolerance): z = 0 is optimal unless the level's own rows need
        // motion.
        let tol = self.settings.rank_tolerance * self.a_norm[k];
        let no_freedom = norm2.sqrt() <= tol.max(self.settings.rank_floor);
        if no_freedom {
            // What is left of A_k N_{k-1} is rounding noise: scaling it up
            // would turn noise into motion.
            self.m_k.fill(0.0);
            self.residual_scratch.fill(0.0);
        }
        let scale = if no_freedom || norm2 <= f64::MIN_POSITIVE {
            1.0
        } else {
            1.0 / norm2
        };
        if nz == 0 || (no_freedom && self.work[k].own_rows == 0) {
            // Nothing can move: the level's own rows keep the value they
            // have, violated or not.
            let violation = self.keep_own_rows(k);
            let info = &mut self.info[k];
            info.status = if violation > 0.0 {
                LevelStatus::InfeasibleRelaxed
            } else {
                LevelStatus::Optimal
            };
            info.iterations = 0;
            info.used_backend = false;
            info.slack = violation;
            info.rank = 0;
            info.active.fill(false);
            return;
        }

        let shortcut = self.settings.active_set_shortcut && self.shortcut(k, scale);
        let (mode, status, iterations) = if shortcut {
            (Mode::Hard, LevelStatus::Optimal, 0)
        } else {
            self.solve_level_qp(k, scale)
        };

        // qdot_k = qdot_{k-1} + Z z ; keep the slack as relaxed bounds.
        let mut max_slack: f64 = 0.0;
        if status != LevelStatus::Failed {
            for (q, s) in self.qdot.iter_mut().zip(&self.step) {
                *q += s;
            }
            self.update_row_values();
            // Keep exactly the violation this level's solution has on the
            // rows it introduced with a slack: lower levels see
            // [min(lo, C qdot_k), max(hi, C qdot_k)] as hard bounds.
            for r in 0..self.row_info.len() {
                let info = self.row_info[r];
                if info.level != k || !mode.has_slack(info.soft.is_some()) {
                    continue;
                }
                let v = self.row_val[r];
                max_slack = max_slack.max(v - self.hi_all[r]).max(self.lo_all[r] - v);
                self.relax_lo[r] = self.lo_all[r].min(v);
                self.relax_hi[r] = self.hi_all[r].max(v);
            }
        }
        let info = &mut self.info[k];
        info.status = status;
        info.iterations = iterations;
        info.used_backend = !shortcut;
        info.slack = max_slack;
        // Active rows at this level's solution.
        let active = self.work[k].active_rows;
        for r in 0..self.row_info.len() {
            let is_active = r < active && self.at_bound(r, self.row_val[r]);
            self.info[k].active[r] = is_active;
        }
        if !shortcut {
            let from_qp = mode == Mode::Hard && status != LevelStatus::Failed;
            self.remember_working_set(k, nz, from_qp);
        }
        self.info[k].rank = self.shrink_nullspace(k);
    }

    /// Tries to solve level `k` without the QP backend. The level's QP
    /// (hard mode) is strictly convex, so a point that satisfies its KKT
    /// conditions is its optimum. Two working sets are tried: this level's
    /// set of the previous tick (see [`Self::remember_working_set`]) and the
    /// empty one (the unconstrained minimiser). For a working set the
    /// equality-constrained minimiser and its multipliers come from the
    /// level's small factorisation ([`Self::factor_level`]); they are
    /// accepted when every multiplier has the right sign, the set's rows sit
    /// at their bounds to rounding ([`WORKING_ROW_TOL`]) and every other row
    /// holds (inherited rows no worse than they are) to the dense QP's
    /// feasibility tolerance, as the QP itself would accept it. Leaves the
    /// step in `step` on success.
    ///
    /// The set that passed becomes the next tick's guess (it is the level's
    /// optimal working set).
    fn shortcut(&mut self, k: usize, scale: f64) -> bool {
        if !self.factor_level(k, scale) {
            return false;
        }
        // Last tick's set first: a level that pressed against a row usually
        // still does.
        let w = self.work[k].guess.len();
        if w > 0 && self.check_working_set(k, w) {
            return true;
        }
        if self.check_working_set(k, 0) {
            self.work[k].guess.clear();
            return true;
        }
        false
    }

    /// Factorises the level's Hessian `H = M^T M + mu I` (`M = A_k Z`,
    /// `mu = damping / scale`: the level QP's Hessian divided by `scale`) in
    /// the smaller of its two forms, and computes the unconstrained
    /// minimiser `z_u = -H^{-1} M^T r` into `qp_z`:
    /// * `rows <= free`: `G = M M^T + mu I` (`rows x rows`), and
    ///   `z_u = -M^T G^{-1} r`;
    /// * otherwise `G = H` itself (`free x free`).
    fn factor_level(&mut self, k: usize, scale: f64) -> bool {
        let nz = self.free;
        let rows = self.work[k].rows;
        let mu = self.settings.damping / scale;
        let res = &self.residual_scratch[..rows];
        let z = &mut self.qp_z[..nz];
        if rows <= nz {
            // Lower triangle of G, column b += M_bj M[b.., j].
            let g = &mut self.gram[..rows * rows];
            g.fill(0.0);
            for j in 0..nz {
                let col = &self.m_k.col_as_slice(j)[..rows];
                for b in 0..rows {
                    if col[b] != 0.0 {
                        axpy(col[b], &col[b..], &mut g[b + b * rows..(b + 1) * rows]);
                    }
                }
            }
            for a in 0..rows {
                g[a + a * rows] += mu;
            }
            if cholesky(g, rows, PIVOT_TOL).is_err() {
                return false;
            }
            let y = &mut self.gram_rhs[..rows];
            for (y, r) in y.iter_mut().zip(res) {
                *y = -r;
            }
            cholesky_solve(g, rows, y);
            for (j, zj) in z.iter_mut().enumerate() {
                *zj = dot(&self.m_k.col_as_slice(j)[..rows], y);
            }
        } else {
            let g = &mut self.gram[..nz * nz];
            for b in 0..nz {
                let cb = &self.m_k.col_as_slice(b)[..rows];
                for a in b..nz {
                    g[a + b * nz] = dot(&self.m_k.col_as_slice(a)[..rows], cb);
                }
                g[b + b * nz] += mu;
                z[b] = -dot(cb, res);
            }
            if cholesky(g, nz, PIVOT_TOL).is_err() {
                return false;
            }
            cholesky_solve(g, nz, z);
        }
        self.level_mu = mu;
        true
    }

    /// The bounds row `r` has at level `k` on `C_r qdot`: its relaxed
    /// bounds, widened to include the current value for rows inherited from
    /// a higher level (they hold there up to rounding).
    #[inline]
    fn level_bounds(&self, k: usize, r: usize) -> (f64, f64) {
        widen_inherited(
            self.relax_lo[r],
            self.relax_hi[r],
            self.row_val[r],
            self.row_info[r].level < k,
        )
    }

    /// Checks the first `w` rows of level `k`'s guessed working set (each
    /// held at the bound of its side) by the KKT conditions, see
    /// [`Self::shortcut`]. With the normals `c_i = Z^T C_i^T` of the set,
    /// `U = H^{-1} [c_i]` and `S = [c_i]^T U`, the minimiser on the set is
    /// `z = z_u + U nu` with `S nu = t - [c_i]^T z_u` (`t` the targets
    /// relative to the current row values); `nu_i` is the multiplier times
    /// the side (`+1` lower, `-1` upper, `0` equality).
    fn check_working_set(&mut self, k: usize, w: usize) -> bool {
        let (n, nz) = (self.dof, self.free);
        let rows = self.work[k].rows;
        for i in 0..w {
            let (r, side) = self.work[k].guess[i];
            let (lo, hi) = self.level_bounds(k, r);
            let target = if side > 0.0 || lo == hi { lo } else { hi };
            if !target.is_finite()
                || (self.row_info[r].level == k && self.row_info[r].soft.is_some())
            {
                return false;
            }
            self.kkt_t[i] = target - self.row_val[r];
            self.kkt_rhs[i] = self.kkt_t[i];
        }
        // Normals in the level's coordinates, and the right-hand side.
        for i in 0..w {
            let r = self.work[k].guess[i].0;
            let c = &mut self.kkt_c[i * nz..(i + 1) * nz];
            for (col, cc) in c.iter_mut().enumerate() {
                let zc = &self.nullspace[col * n..(col + 1) * n];
                *cc = row_times(&self.row_info, &self.c_rows, n, r, zc);
            }
            self.kkt_rhs[i] -= dot(c, &self.qp_z[..nz]);
        }
        // U = H^{-1} C_W^T, S = C_W U (lower triangle), nu = S^{-1} rhs.
        self.kkt_u[..w * nz].copy_from_slice(&self.kkt_c[..w * nz]);
        for i in 0..w {
            h_inverse(
                &self.m_k,
                &self.gram,
                self.level_mu,
                rows,
                &mut self.gram_rhs,
                &mut self.kkt_u[i * nz..(i + 1) * nz],
            );
        }
        let s = &mut self.kkt_s[..w * w];
        for b in 0..w {
            for a in b..w {
                s[a + b * w] = dot(
                    &self.kkt_c[a * nz..(a + 1) * nz],
                    &self.kkt_u[b * nz..(b + 1) * nz],
                );
            }
        }
        if cholesky(s, w, PIVOT_TOL).is_err() {
            return false;
        }
        let nu = &mut self.kkt_rhs[..w];
        cholesky_solve(s, w, nu);
        let x = &mut self.qp_x[..nz];
        x.copy_from_slice(&self.qp_z[..nz]);
        for (i, &nui) in nu.iter().enumerate() {
            axpy(nui, &self.kkt_u[i * nz..(i + 1) * nz], x);
        }
        if w > 0 {
            // One step of iterative refinement on the working rows: with
            // `mu` small, `U` is large along the nullspace of `M`, and the
            // first solve meets the targets only to about `eps / mu`.
            let e = &mut self.kkt_e[..w];
            for (i, ei) in e.iter_mut().enumerate() {
                *ei = self.kkt_t[i] - dot(&self.kkt_c[i * nz..(i + 1) * nz], x);
            }
            cholesky_solve(s, w, e);
            for (i, &ei) in e.iter().enumerate() {
                nu[i] += ei;
                axpy(ei, &self.kkt_u[i * nz..(i + 1) * nz], x);
            }
        }
        let wrong_sign = |i: usize| {
            let lambda = self.work[k].guess[i].1 * nu[i];
            lambda < 0.0 || lambda.is_nan()
        };
        if (0..w).any(wrong_sign) {
            return false;
        }
        // The working rows must sit at their bounds to rounding; every other
        // row must hold to the dense QP's feasibility tolerance (at a
        // degenerate vertex rows outside the set touch their bounds too).
        // Both relative to the row's bound and `||C_r|| ||step||`.
        self.set_step_from_qp_x();
        let step_norm = norm2(&self.step);
        let set = &self.work[k].guess[..w];
        for r in 0..self.work[k].active_rows {
            let d = row_times(&self.row_info, &self.c_rows, n, r, &self.step);
            let (lo, hi) = self.level_bounds(k, r);
            let v = self.row_val[r] + d;
            if v >= lo && v <= hi {
                continue;
            }
            let finite_abs = |b: f64| if b.is_finite() { b.abs() } else { 0.0 };
            let tol = if set.iter().any(|&(s, _)| s == r) {
                WORKING_ROW_TOL
            } else {
                self.feasibility_tolerance
            };
            let slack =
                tol * (finite_abs(lo).max(finite_abs(hi)) + self.row_c2[r].sqrt() * step_norm);
            if !(v >= lo - slack && v <= hi + slack) {
                return false;
            }
        }
        true
    }

    /// Remembers the rows at a bound in level `k`'s solution (at most `nz`,
    /// one per joint, no own soft rows) as the next tick's working-set
    /// guess.
    ///
    /// After a hard-mode QP solve whose backend reports its working set
    /// (`from_qp`), that set is used: at a degenerate vertex more rows touch
    /// their bounds than the set holds, and the rows at a bound would be a
    /// wrong guess.
    fn remember_working_set(&mut self, k: usize, nz: usize, from_qp: bool) {
        let mut guess = std::mem::take(&mut self.work[k].guess);
        guess.clear();
        let (mq, nx) = self.last_qp_shape;
        let reported = if from_qp {
            self.backend
                .working_set(Mode::Hard.slot(k))
                .filter(|set| set.len() == mq + nx && nx == nz)
        } else {
            None
        };
        if let Some(set) = reported {
            let cap = nz.min(guess.capacity());
            // A joint's QP row (or box entry, while Z = I) carries the
            // intersected bounds of all its joint-bound rows: the one of
            // them at its bound is the row to guess.
            let at_bound_row = |joint: usize| {
                (0..self.work[k].active_rows)
                    .find(|&r| self.row_info[r].joint == Some(joint) && self.info[k].active[r])
            };
            for (q, &a) in set.iter().enumerate() {
                if a == 0 || guess.len() >= cap {
                    continue;
                }
                let row = if q < mq {
                    let row = self.qp_rows[q];
                    if row.slack.is_some() {
                        continue;
                    }
                    match self.row_info[row.source].joint {
                        Some(j) => at_bound_row(j),
                        None => Some(row.source),
                    }
                } else {
                    at_bound_row(q - mq)
                };
                if let Some(r) = row {
                    guess.push((r, if a < 0 { 1.0 } else { -1.0 }));
                }
            }
            self.work[k].guess = guess;
            return;
        }
        self.joint_row.fill(None);
        for r in 0..self.work[k].active_rows {
            if guess.len() == nz.min(guess.capacity()) {
                break;
            }
            let info = self.row_info[r];
            let v = self.row_val[r];
            if (info.level == k && info.soft.is_some()) || !self.info[k].active[r] {
                continue;
            }
            if let Some(i) = info.joint {
                if self.joint_row[i].is_some() {
                    continue;
                }
                self.joint_row[i] = Some(r);
            }
            let side = if self.at_upper_bound(r, v) { -1.0 } else { 1.0 };
            guess.push((r, side));
        }
        self.work[k].guess = guess;
    }

    /// `step = Z z` with `z = qp_x[..free]`.
    fn set_step_from_qp_x(&mut self) {
        let (n, nz) = (self.dof, self.free);
        let z = &self.qp_x[..nz];
        if self.identity_nullspace {
            self.step.copy_from_slice(z);
        } else {
            self.step.fill(0.0);
            for (j, &zj) in z.iter().enumerate() {
                axpy(zj, &self.nullspace[j * n..(j + 1) * n], &mut self.step);
            }
        }
    }

    /// `row_val = C qdot` for every row.
    fn update_row_values(&mut self) {
        let n = self.dof;
        for r in 0..self.row_info.len() {
            self.row_val[r] = row_times(&self.row_info, &self.c_rows, n, r, &self.qdot);
        }
    }

    /// Level `k` through the QP backend: soft rows first as hard rows, then
    /// with slacks if one ends at a bound, then elastic if infeasible.
    /// Leaves the step in `step`; returns the mode of the final solve, the
    /// level's status and the iterations.
    fn solve_level_qp(&mut self, k: usize, scale: f64) -> (Mode, LevelStatus, u32) {
        self.project_rows(k);
        // Soft rows first as hard rows: if none of them ends at a bound, that
        // is also the soft problem's optimum (zero slack, zero multiplier);
        // otherwise solve again with the slacks.
        let mut iterations = 0;
        let mut mode = Mode::Hard;
        let mut outcome = self.solve_qp(k, scale, mode);
        iterations += outcome.iterations;
        if self.work[k].own_soft > 0 {
            let solved = matches!(
                outcome.status,
                QpStatus::Optimal | QpStatus::ReducedAccuracy
            );
            if !solved || self.soft_row_at_bound(k) {
                mode = Mode::Soft;
                outcome = self.solve_qp(k, scale, mode);
                iterations += outcome.iterations;
            }
        }
        let mut status = match outcome.status {
            QpStatus::Optimal => LevelStatus::Optimal,
            QpStatus::ReducedAccuracy => LevelStatus::ReducedAccuracy,
            QpStatus::IterationLimit => LevelStatus::IterationLimit,
            QpStatus::Infeasible | QpStatus::NumericalError => LevelStatus::Failed,
        };
        if outcome.status == QpStatus::Infeasible && self.work[k].own_rows > 0 {
            mode = Mode::Elastic;
            outcome = self.solve_qp(k, scale, mode);
            iterations += outcome.iterations;
            status = match outcome.status {
                QpStatus::Optimal | QpStatus::ReducedAccuracy | QpStatus::IterationLimit => {
                    LevelStatus::InfeasibleRelaxed
                }
                QpStatus::Infeasible | QpStatus::NumericalError => LevelStatus::Failed,
            };
        }
        if status != LevelStatus::Failed {
            self.set_step_from_qp_x();
        }
        (mode, status, iterations)
    }

    /// `C Z` for the rows active at level `k` (joint-bound rows are rows of
    /// `Z`) and their squared norms.
    fn project_rows(&mut self, k: usize) {
        let (n, nz) = (self.dof, self.free);
        let active = self.work[k].active_rows;
        for j in 0..nz {
            let zc = &self.nullspace[j * n..(j + 1) * n];
            let out = &mut self.cn.col_as_slice_mut(j)[..active];
            for (r, o) in out.iter_mut().enumerate() {
                *o = row_times(&self.row_info, &self.c_rows, n, r, zc);
            }
        }
        let cz2 = &mut self.row_cz2[..active];
        cz2.fill(0.0);
        for j in 0..nz {
            for (s, c) in cz2.iter_mut().zip(&self.cn.col_as_slice(j)[..active]) {
                *s += c * c;
            }
        }
    }

    /// Whether row value `v` of row `r` sits at one of its (relaxed) bounds.
    #[inline]
    fn at_bound(&self, r: usize, v: f64) -> bool {
        let tol = self.settings.active_tolerance;
        let lo = self.relax_lo[r];
        self.at_upper_bound(r, v) || v <= lo + tol * (1.0 + lo.abs())
    }

    /// Whether row value `v` of row `r` sits at its (relaxed) upper bound.
    #[inline]
    fn at_upper_bound(&self, r: usize, v: f64) -> bool {
        let tol = self.settings.active_tolerance;
        let hi = self.relax_hi[r];
        v >= hi - tol * (1.0 + hi.abs())
    }

    /// Whether a soft row introduced at level `k` is at a bound in the
    /// candidate `qdot + N z` of the last (hard) solve.
    fn soft_row_at_bound(&self, k: usize) -> bool {
        (0..self.work[k].active_rows).any(|r| {
            let info = self.row_info[r];
            if info.level != k || info.soft.is_none() {
                return false;
            }
            let v = self.row_val[r]
                + (0..self.free)
                    .map(|j| self.cn[(r, j)] * self.qp_x[j])
                    .sum::<f64>();
            self.at_bound(r, v)
        })
    }

    /// Fills the level QP into the buffers and calls the backend.
    ///
    /// Only rows that constrain `z` become QP rows: a plain joint bound is a
    /// box on `z_i` while `Z = I`; several joint-bound rows on the same joint
    /// share one row; a row with no finite bound, or whose normal has no
    /// component in the remaining freedom, is left out (after checking that
    /// it holds).
    fn solve_qp(&mut self, k: usize, scale: f64, mode: Mode) -> super::qp::QpOutcome {
        let nz = self.free;
        let rows = self.work[k].rows;
        let active = self.work[k].active_rows;
        let slacks = mode.slacks(self.work[k].own_soft, self.work[k].own_rows);
        let nx = nz + slacks;
        // H = [M^T M * scale + damping I, 0; 0, diag(rho * scale)]
        let h = &mut self.qp_h[..nx * nx];
        h.fill(0.0);
        let res = &self.residual_scratch[..rows];
        let g = &mut self.qp_g[..nx];
        g.fill(0.0);
        for j in 0..nz {
            let mj = &self.m_k.col_as_slice(j)[..rows];
            for i in 0..=j {
                let v = scale * dot(&self.m_k.col_as_slice(i)[..rows], mj);
                h[i + j * nx] = v;
                h[j + i * nx] = v;
            }
            h[j + j * nx] += self.settings.damping;
            // g = [M^T r * scale; 0]
            g[j] = scale * dot(mj, res);
        }
        let (xlo, xhi) = (&mut self.qp_xlo[..nx], &mut self.qp_xhi[..nx]);
        xlo[..nz].fill(f64::NEG_INFINITY);
        xhi[..nz].fill(f64::INFINITY);
        xlo[nz..].fill(0.0);
        xhi[nz..].fill(f64::INFINITY);
        // Pass 1: which rows, with which bounds.
        let mut mq = 0;
        let mut s = 0; // slack index
        let mut own_row_infeasible = false;
        self.joint_row.fill(None);
        for r in 0..active {
            let info = self.row_info[r];
            let shift = self.row_val[r];
            // A row whose normal lies in the span of the higher levels'
            // Jacobians cannot be changed by this level.
            let frozen =
                self.row_cz2[r].sqrt() <= self.settings.rank_tolerance * self.row_c2[r].sqrt();
            let has_slack = info.level == k && mode.has_slack(info.soft.is_some());
            if !has_slack {
                // Inherited rows hold at z = 0 up to rounding: keep z = 0
                // feasible exactly.
                let (lo, hi) =
                    widen_inherited(self.relax_lo[r], self.relax_hi[r], shift, info.level < k);
                let (l, u) = (lo - shift, hi - shift);
                if frozen {
                    own_row_infeasible |= l > 0.0 || u < 0.0;
                } else if let (Some(i), true) = (info.joint, self.identity_nullspace) {
                    // A plain joint bound while Z = I: a box on z_i, no row.
                    xlo[i] = xlo[i].max(l);
                    xhi[i] = xhi[i].min(u);
                } else if l == f64::NEG_INFINITY && u == f64::INFINITY {
                    // Nothing to hold.
                } else if let Some(carrier) = info.joint.and_then(|i| self.joint_row[i]) {
                    // Rows of several joint-bound constraints on joint i are
                    // the same row (Z^T e_i): one row carries their
                    // intersected bounds.
                    self.qp_lo[carrier] = self.qp_lo[carrier].max(l);
                    self.qp_hi[carrier] = self.qp_hi[carrier].min(u);
                } else {
                    if let Some(i) = info.joint {
                        self.joint_row[i] = Some(mq);
                    }
                    self.qp_rows[mq] = QpRow {
                        source: r,
                        slack: None,
                        frozen: false,
                    };
                    self.qp_lo[mq] = l;
                    self.qp_hi[mq] = u;
                    mq += 1;
                }
                continue;
            }
            let weight = if mode == Mode::Elastic && info.soft.is_none() {
                self.settings.relaxation_weight
            } else {
                info.soft.unwrap_or(1.0) * scale
            };
            let col = nz + s;
            h[col + col * nx] = weight;
            // C Z z - w <= hi - shift ; C Z z + w >= lo - shift
            let (l, u) = (self.lo_all[r] - shift, self.hi_all[r] - shift);
            if u < f64::INFINITY {
                self.qp_rows[mq] = QpRow {
                    source: r,
                    slack: Some((col, -1.0)),
                    frozen,
                };
                (self.qp_lo[mq], self.qp_hi[mq]) = (f64::NEG_INFINITY, u);
                mq += 1;
            }
            if l > f64::NEG_INFINITY {
                self.qp_rows[mq] = QpRow {
                    source: r,
                    slack: Some((col, 1.0)),
                    frozen,
                };
                (self.qp_lo[mq], self.qp_hi[mq]) = (l, f64::INFINITY);
                mq += 1;
            }
            s += 1;
        }
        debug_assert_eq!(s, slacks);
        let (lo, hi) = (&self.qp_lo[..mq], &self.qp_hi[..mq]);
        if own_row_infeasible || (0..nz).any(|i| xlo[i] > xhi[i]) || (0..mq).any(|r| lo[r] > hi[r])
        {
            return super::qp::QpOutcome {
                status: QpStatus::Infeasible,
                iterations: 0,
            };
        }
        // Pass 2: the rows' coefficients, column-major mq x nx.
        let c = &mut self.qp_c[..mq * nx];
        c.fill(0.0);
        for j in 0..nz {
            let cn = self.cn.col_as_slice(j);
            let out = &mut c[j * mq..(j + 1) * mq];
            for (o, row) in out.iter_mut().zip(&self.qp_rows[..mq]) {
                if !row.frozen {
                    *o = cn[row.source];
                }
            }
        }
        for (q, row) in self.qp_rows[..mq].iter().enumerate() {
            if let Some((col, coefficient)) = row.slack {
                c[q + col * mq] = coefficient;
            }
        }
        self.last_qp_shape = (mq, nx);
        let qp = DenseQp {
            n: nx,
            m: mq,
            h: &self.qp_h[..nx * nx],
            g: &self.qp_g[..nx],
            c: &self.qp_c[..mq * nx],
            lo: &self.qp_lo[..mq],
            hi: &self.qp_hi[..mq],
            xlo: &self.qp_xlo[..nx],
            xhi: &self.qp_xhi[..nx],
        };
        self.backend.solve(mode.slot(k), &qp, &mut self.qp_x[..nx])
    }

    /// Relaxes the rows introduced at level `k` to include their current
    /// value (for a level that cannot move); returns the largest violation.
    fn keep_own_rows(&mut self, k: usize) -> f64 {
        let mut worst: f64 = 0.0;
        for r in 0..self.row_info.len() {
            if self.row_info[r].level != k {
                continue;
            }
            let v = self.row_val[r];
            worst = worst.max(v - self.hi_all[r]).max(self.lo_all[r] - v);
            self.relax_lo[r] = self.lo_all[r].min(v);
            self.relax_hi[r] = self.hi_all[r].max(v);
        }
        worst
    }

    /// Shrinks the nullspace basis: `Z_k = (Z_{k-1} Q)[:, rank..]`, with
    /// `M^T = Q R` a Householder QR with column pivoting of
    /// `M^T = (A_k Z_{k-1})^T` (`free x rows`): the last `free - rank`
    /// columns of `Q` span the nullspace of `M` in the level's reduced
    /// coordinates. Returns the rank removed.
    ///
    /// Rank-revealing by the pivots: at each step the remaining column of
    /// largest norm is reduced, and the factorisation stops once that norm
    /// falls to `max(rank_tolerance * |r_11|, rank_floor)`. The pivots
    /// estimate the singular values of `M` within a small factor; for the
    /// few rows of a level this is several times cheaper than an SVD.
    fn shrink_nullspace(&mut self, k: usize) -> usize {
        let (n, nz) = (self.dof, self.free);
        let rows = self.work[k].rows;
        if rows == 0 || nz == 0 || k + 1 == self.levels.len() {
            return 0;
        }
        // W = M^T, column-major nz x rows.
        let w = &mut self.qr_w;
        for i in 0..nz {
            let col = self.m_k.col_as_slice(i);
            for c in 0..rows {
                w[i + c * nz] = col[c];
            }
        }
        let mut rank = 0;
        let mut threshold = self.settings.rank_floor;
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
                threshold = (self.settings.rank_tolerance * norm).max(self.settings.rank_floor);
            }
            if norm <= threshold {
                break;
            }
            if p != t {
                for i in 0..nz {
                    w.swap(i + p * nz, i + t * nz);
                }
            }
            // Householder v with (I - 2 v v^T / v^T v) w_t = -sign(w_tt) |w_t| e_t.
            let v = &mut self.qr_v[rank * nz..(rank + 1) * nz];
            v.fill(0.0);
            v[t..].copy_from_slice(&w[t + t * nz..(t + 1) * nz]);
            let alpha = if v[t] >= 0.0 { -norm } else { norm };
            v[t] -= alpha;
            let vtv = dot(&v[t..], &v[t..]);
            self.qr_beta[rank] = if vtv > 0.0 { 2.0 / vtv } else { 0.0 };
            let beta = self.qr_beta[rank];
            // Apply to the remaining columns of W.
            for c in t..rows {
                let col = &mut w[c * nz + t..(c + 1) * nz];
                let d = dot(&v[t..], col);
                axpy(-beta * d, &v[t..], col);
            }
            rank += 1;
        }
        if rank == 0 {
            return 0;
        }
        // Q_2 = H_1 ... H_rank [0; I]: the last nz - rank columns of Q,
        // by applying the reflectors to [0; I] in reverse order (each
        // H = I - beta v v^T, v zero above its own index).
        let keep = nz - rank;
        let q2 = &mut self.qr_q[..nz * keep];
        q2.fill(0.0);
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
        self.free = keep;
        if self.identity_nullspace {
            // Z = I: the new basis is Q_2 itself.
            self.nullspace[..n * keep].copy_from_slice(&self.qr_q[..n * keep]);
            self.identity_nullspace = false;
            return rank;
        }
        // Z <- Z Q_2 (n x keep), through a scratch product.
        matmul(
            MatMut::from_column_major_slice_mut(&mut self.qr_z[..n * keep], n, keep),
            Accum::Replace,
            MatRef::from_column_major_slice(&self.nullspace[..n * nz], n, nz),
            MatRef::from_column_major_slice(&self.qr_q[..nz * keep], nz, keep),
            1.0,
            Par::Seq,
        );
        self.nullspace[..n * keep].copy_from_slice(&self.qr_z[..n * keep]);
        rank
    }

    /// `residual_scratch = A_k qdot - b_k` at the current `qdot` (row by
    /// row: a level has few rows, and one short axpy per joint costs more).
    fn task_residual(&mut self, k: usize) {
        let w = &self.work[k];
        let res = &mut self.residual_scratch[..w.rows];
        res.fill(0.0);
        for (j, &qj) in self.qdot.iter().enumerate() {
            if qj != 0.0 {
                axpy(qj, w.a.col_as_slice(j), res);
            }
        }
        for (r, b) in res.iter_mut().zip(&w.b) {
            *r -= b;
        }
    }

    /// `||A_k qdot - b_k||` at the current `qdot`.
    fn residual(&mut self, k: usize) -> f64 {
        self.task_residual(k);
        norm2(&self.residual_scratch[..self.work[k].rows])
    }
}

/// Which rows of a level's QP get a slack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// None: soft rows are tried as hard rows first.
    Hard,
    /// The soft rows introduced at this level.
    Soft,
    /// Every row introduced at this level (after an infeasible solve).
    Elastic,
}

impl Mode {
    fn slacks(self, own_soft: usize, own_rows: usize) -> usize {
        match self {
            Mode::Hard => 0,
            Mode::Soft => own_soft,
            Mode::Elastic => own_rows,
        }
    }

    fn has_slack(self, soft: bool) -> bool {
        match self {
            Mode::Hard => false,
            Mode::Soft => soft,
            Mode::Elastic => true,
        }
    }

    /// The backend slot of this mode at level `k`.
    fn slot(self, k: usize) -> usize {
        3 * k
            + match self {
                Mode::Hard => 0,
                Mode::Soft => 1,
                Mode::Elastic => 2,
            }
    }
}

/// `C_r v` for row `r`: `v_i` for a plain bound on joint `i`, else the
/// row's coefficients (row-major in `c_rows`) times `v`.
#[inline]
fn row_times(rows: &[RowInfo], c_rows: &[f64], n: usize, r: usize, v: &[f64]) -> f64 {
    match rows[r].joint {
        Some(i) => v[i],
        None => dot(&c_rows[r * n..(r + 1) * n], v),
    }
}

/// Bounds `[lo, hi]` of a row whose value is `now`, widened to include
/// `now` for a row inherited from a higher level.
#[inline]
fn widen_inherited(lo: f64, hi: f64, now: f64, inherited: bool) -> (f64, f64) {
    if inherited {
        (lo.min(now), hi.max(now))
    } else {
        (lo, hi)
    }
}

/// A Cholesky pivot must exceed this times its diagonal entry.
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;

/// How far (relative to the bound and `||C_r|| ||step||`) a row of the
/// guessed working set may miss its bound in the shortcut's solution before
/// the level is handed to the QP. The set's rows are solved as equalities,
/// so they meet their bounds to rounding; a larger miss means the solve was
/// inaccurate.
const WORKING_ROW_TOL: f64 = 1e-12;

/// `v <- H^{-1} v` with the factor `gram` of [`Hqp::factor_level`]; in the
/// `rows <= len(v)` form by the Woodbury identity
/// `H^{-1} = (I - M^T G^{-1} M) / mu`.
fn h_inverse(m: &Mat<f64>, gram: &[f64], mu: f64, rows: usize, t: &mut [f64], v: &mut [f64]) {
    let nz = v.len();
    if rows <= nz {
        let t = &mut t[..rows];
        t.fill(0.0);
        for (j, &vj) in v.iter().enumerate() {
            axpy(vj, &m.col_as_slice(j)[..rows], t);
        }
        cholesky_solve(&gram[..rows * rows], rows, t);
        let inv_mu = 1.0 / mu;
        for (j, vj) in v.iter_mut().enumerate() {
            *vj = (*vj - dot(&m.col_as_slice(j)[..rows], t)) * inv_mu;
        }
    } else {
        cholesky_solve(&gram[..nz * nz], nz, v);
    }
}

fn check_len(actual: usize, expected: usize) -> Result<(), SolveError> {
    if actual == expected {
        Ok(())
    } else {
        Err(SolveError::WrongLength { expected, actual })
    }
}
