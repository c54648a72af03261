//! The solver: its parts, and one tick of the cascade in [`Hqp::solve`].

use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

use super::builder::{ConstraintHandle, HqpBuilder, LevelSpec, TaskHandle};
#[cfg(feature = "clarabel")]
use super::clarabel_backend::ClarabelBackend;
use super::freeze::{FREEZE_MIN_FREE, Freezer};
use super::info::{ItemKind, LevelFailure, LevelInfo, LevelStatus};
use super::kernels::{WIDE_MIN_N, dot, zeros_padded};
use super::level_qp::{LevelQp, QpSettings};
use super::nullspace::Nullspace;
use super::qp::{DenseActiveSetBackend, QpBackend, QpStatus};
use super::rows::{ConstraintStack, Mode};
use super::shortcut::{LevelProblem, SetCheck, Shortcut};
use super::task_stack::TaskStack;
use super::vertex::ShrinkProblem;
use super::{AfterFailure, BackendKind, HqpSettings, SolveError};
use crate::constraints::{Constraint, ConstraintContext};
use crate::model::{FrameId, KinematicState, Model};
use crate::tasks::{Task, TickContext};

/// A hierarchical QP: owns its tasks, constraints, workspace and QP backend.
/// Built by [`HqpBuilder`].
///
/// The parts, in the order one tick uses them: the task and constraint
/// stacks (evaluated and checked), the nullspace basis of the levels solved
/// so far, the active-set shortcut, and the level QP with its backend.
#[derive(Debug)]
pub struct Hqp {
    dof: usize,
    /// The model's base frame id: a state whose model did not issue it is
    /// another model's.
    base: FrameId,
    /// The tag of this hierarchy's handles.
    owner: u64,
    settings: HqpSettings,
    levels: Vec<LevelSpec>,
    /// Names of every level's tasks and constraints, for diagnostics.
    names: Vec<(Vec<String>, Vec<String>)>,
    tasks: TaskStack,
    rows: ConstraintStack,
    nullspace: Nullspace,
    shortcut: Shortcut,
    qp: LevelQp,
    info: Vec<LevelInfo>,
    /// Per level: the failure found while evaluating its tasks and
    /// constraints this tick.
    failures: Vec<Option<LevelFailure>>,
    qdot: Vec<f64>,
    /// `qdot` before the current level's step, and the previous tick's.
    qdot_before: Vec<f64>,
    previous_qdot: Vec<f64>,
    /// This level's joint step `Z z` (length `n`).
    step: Vec<f64>,
    /// `M = A_k Z` and the residual `A_k qdot - b_k` (any level).
    m_k: Mat<f64>,
    /// The rows that block a level, frozen for the levels below.
    freezer: Freezer,
    residual: Vec<f64>,
    /// The state one step ahead, when a task needs it.
    prediction: Option<Prediction>,
}

/// The state one explicit Euler step ahead under the previous output
/// ([`TickContext::predicted`]), computed once per tick when some task
/// asks for it.
#[derive(Debug)]
pub(super) struct Prediction {
    state: KinematicState,
    q_next: Vec<f64>,
}

impl Prediction {
    pub(super) fn new(model: &Model) -> Self {
        Self {
            state: KinematicState::new(std::sync::Arc::new(model.clone())),
            q_next: vec![0.0; model.nq()],
        }
    }

    /// `q (+) dt v` at `state`'s configuration; `false` (nothing predicted)
    /// when `v` is zero or the step fails (a non-finite `v`).
    fn update(&mut self, state: &KinematicState, v: &[f64], dt: f64) -> bool {
        if v.iter().all(|x| *x == 0.0) {
            return false;
        }
        state
            .model()
            .integrate(state.q(), v, dt, &mut self.q_next)
            .and_then(|()| self.state.update(&self.q_next))
            .is_ok()
    }
}

impl Hqp {
    /// Starts a hierarchy for `model` (same as [`HqpBuilder::new`]).
    pub fn builder(model: &Model) -> HqpBuilder {
        HqpBuilder::new(model)
    }

    pub(super) fn new(
        dof: usize,
        base: FrameId,
        owner: u64,
        levels: Vec<LevelSpec>,
        settings: HqpSettings,
        prediction: Option<Prediction>,
    ) -> Result<Self, SolveError> {
        let n = dof;
        let backend: Box<dyn QpBackend> = match settings.backend {
            #[cfg(feature = "clarabel")]
            BackendKind::Clarabel(s) => Box::new(ClarabelBackend::new(s)?),
            BackendKind::DenseActiveSet(s) => Box::new(DenseActiveSetBackend::new(s)),
            #[cfg(feature = "osqp")]
            BackendKind::Osqp(s) => Box::new(super::osqp_backend::OsqpBackend::new(s)),
        };
        let tasks = TaskStack::new(n, &levels);
        let rows = ConstraintStack::new(n, &levels);
        let max_rows = tasks.max_rows();
        let names = levels
            .iter()
            .map(|l| {
                (
                    l.tasks.iter().map(|t| t.name().to_owned()).collect(),
                    l.constraints.iter().map(|c| c.name().to_owned()).collect(),
                )
            })
            .collect();
        Ok(Self {
            dof,
            base,
            owner,
            settings,
            names,
            qp: LevelQp::new(
                n,
                max_rows,
                &rows,
                backend,
                QpSettings {
                    damping: settings.damping,
                    rank_tolerance: settings.rank_tolerance,
                    relaxation_weight: settings.relaxation_weight,
                    active_tolerance: settings.active_tolerance,
                    feasibility_tolerance: settings.feasibility_tolerance(),
                    verify: matches!(settings.backend, BackendKind::DenseActiveSet(_)),
                    joint_space: settings.joint_space_vertex
                        && matches!(settings.backend, BackendKind::DenseActiveSet(_)),
                },
            ),
            shortcut: Shortcut::new(
                n,
                max_rows,
                rows.len(),
                levels.len(),
                settings.feasibility_tolerance(),
            ),
            nullspace: Nullspace::new(n, max_rows),
            info: (0..levels.len())
                .map(|_| LevelInfo::new(rows.len()))
                .collect(),
            failures: vec![None; levels.len()],
            levels,
            tasks,
            rows,
            qdot: vec![0.0; n],
            qdot_before: vec![0.0; n],
            previous_qdot: vec![0.0; n],
            step: vec![0.0; n],
            m_k: zeros_padded(max_rows, n),
            freezer: Freezer::new(n),
            residual: vec![0.0; max_rows],
            prediction,
        })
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

    /// The name of the task or constraint that made `level` fail in the last
    /// [`solve`](Self::solve) (for
    /// [`LevelFailure::HardRowViolated`], the constraint that owns the row),
    /// or `None` when the level did not fail or no single item caused it.
    pub fn culprit(&self, level: usize) -> Option<&str> {
        let failure = self.info.get(level)?.status.failure()?;
        let (level, kind, index) = match *failure {
            LevelFailure::HardRowViolated { level, index, .. } => {
                (level, ItemKind::Constraint, index)
            }
            _ => {
                let (kind, index) = failure.item()?;
                (level, kind, index)
            }
        };
        self.item_name(level, kind, index)
    }

    /// The name of task or constraint `index` of `level`.
    pub fn item_name(&self, level: usize, kind: ItemKind, index: usize) -> Option<&str> {
        let (tasks, constraints) = self.names.get(level)?;
        let names = match kind {
            ItemKind::Task => tasks,
            ItemKind::Constraint => constraints,
        };
        names.get(index).map(String::as_str)
    }

    fn unknown(level: usize, item: ItemKind, index: usize) -> SolveError {
        SolveError::UnknownHandle { level, item, index }
    }

    /// The task behind `handle`, for retargeting between ticks.
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn task_mut<T: Task>(&mut self, handle: TaskHandle<T>) -> Result<&mut T, SolveError> {
        let (level, index) = (handle.level, handle.index);
        let task = (handle.owner == self.owner)
            .then(|| self.levels.get_mut(level)?.tasks.get_mut(index))
            .flatten()
            .ok_or(Self::unknown(level, ItemKind::Task, index))?;
        (task.as_mut() as &mut dyn std::any::Any)
            .downcast_mut::<T>()
            .ok_or(Self::unknown(level, ItemKind::Task, index))
    }

    /// Switches the task behind `handle` on or off, without rebuilding and
    /// without allocating: an off task is not evaluated and its rows are
    /// zero (as with a weight of 0), so its level optimises the others
    /// alone. Every task starts on.
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn set_task_enabled<T: Task>(
        &mut self,
        handle: TaskHandle<T>,
        on: bool,
    ) -> Result<(), SolveError> {
        self.task(handle)?;
        self.tasks.levels[handle.level].enabled[handle.index] = on;
        Ok(())
    }

    /// Whether the task behind `handle` is on
    /// ([`set_task_enabled`](Self::set_task_enabled)).
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn task_enabled<T: Task>(&self, handle: TaskHandle<T>) -> Result<bool, SolveError> {
        self.task(handle)?;
        Ok(self.tasks.levels[handle.level].enabled[handle.index])
    }

    /// Switches the constraint behind `handle` on or off, without
    /// rebuilding and without allocating: an off constraint is not
    /// evaluated and its rows constrain nothing (no coefficients, infinite
    /// bounds). Every constraint starts on.
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn set_constraint_enabled<C: Constraint>(
        &mut self,
        handle: ConstraintHandle<C>,
        on: bool,
    ) -> Result<(), SolveError> {
        self.constraint(handle)?;
        self.rows.enabled[handle.level][handle.index] = on;
        Ok(())
    }

    /// Whether the constraint behind `handle` is on
    /// ([`set_constraint_enabled`](Self::set_constraint_enabled)).
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn constraint_enabled<C: Constraint>(
        &self,
        handle: ConstraintHandle<C>,
    ) -> Result<bool, SolveError> {
        self.constraint(handle)?;
        Ok(self.rows.enabled[handle.level][handle.index])
    }

    /// The task behind `handle`.
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn task<T: Task>(&self, handle: TaskHandle<T>) -> Result<&T, SolveError> {
        let (level, index) = (handle.level, handle.index);
        let task = (handle.owner == self.owner)
            .then(|| self.levels.get(level)?.tasks.get(index))
            .flatten()
            .ok_or(Self::unknown(level, ItemKind::Task, index))?;
        (task.as_ref() as &dyn std::any::Any)
            .downcast_ref::<T>()
            .ok_or(Self::unknown(level, ItemKind::Task, index))
    }

    /// The task's error `e(q)` at the configuration of the last
    /// [`solve`](Self::solve) (`dim` entries, in the task's units: \[m\],
    /// \[rad\], \[px\] ...; before any weight or gain), so a caller reads
    /// how far each task is from its target without recomputing it. Zeros
    /// before the first solve and when the task's level failed to evaluate.
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn task_error<T: Task>(&self, handle: TaskHandle<T>) -> Result<&[f64], SolveError> {
        self.task(handle)?;
        Ok(self.tasks.task_error(handle.level, handle.index))
    }

    /// The Euclidean norm of [`task_error`](Self::task_error).
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn task_error_norm<T: Task>(&self, handle: TaskHandle<T>) -> Result<f64, SolveError> {
        Ok(super::kernels::norm2(self.task_error(handle)?))
    }

    /// The constraint behind `handle`, read-only (for example a
    /// [`DistanceConstraint`](crate::constraints::DistanceConstraint)'s last
    /// separation after a solve).
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn constraint<C: Constraint>(&self, handle: ConstraintHandle<C>) -> Result<&C, SolveError> {
        let (level, index) = (handle.level, handle.index);
        let c = (handle.owner == self.owner)
            .then(|| self.levels.get(level)?.constraints.get(index))
            .flatten()
            .ok_or(Self::unknown(level, ItemKind::Constraint, index))?;
        (c.as_ref() as &dyn std::any::Any)
            .downcast_ref::<C>()
            .ok_or(Self::unknown(level, ItemKind::Constraint, index))
    }

    /// The constraint behind `handle`, for changing it between ticks.
    ///
    /// # Errors
    /// [`SolveError::UnknownHandle`] for a handle of another hierarchy.
    pub fn constraint_mut<C: Constraint>(
        &mut self,
        handle: ConstraintHandle<C>,
    ) -> Result<&mut C, SolveError> {
        let (level, index) = (handle.level, handle.index);
        let c = (handle.owner == self.owner)
            .then(|| self.levels.get_mut(level)?.constraints.get_mut(index))
            .flatten()
            .ok_or(Self::unknown(level, ItemKind::Constraint, index))?;
        (c.as_mut() as &mut dyn std::any::Any)
            .downcast_mut::<C>()
            .ok_or(Self::unknown(level, ItemKind::Constraint, index))
    }

    /// Forgets the previous command (used by
    /// [`JointAccelerationLimit`](crate::constraints::JointAccelerationLimit)).
    ///
    /// # Errors
    /// [`SolveError::WrongLength`], [`SolveError::NonFiniteInput`].
    pub fn reset_previous_qdot(&mut self, qdot: &[f64]) -> Result<(), SolveError> {
        check_len(qdot.len(), self.dof)?;
        if let Some(index) = qdot.iter().position(|v| !v.is_finite()) {
            return Err(SolveError::NonFiniteInput {
                what: "previous qdot",
                index,
            });
        }
        self.previous_qdot.copy_from_slice(qdot);
        Ok(())
    }

    /// Forgets everything a solve carries to the next one: the previous
    /// `qdot` (set to zero), every level's working-set guess and the dense
    /// backend's warm start. With the dense backend (the default) the next
    /// solve then gives the answer a freshly built hierarchy would give, to
    /// the bit (the tasks' own state aside, such as the RCM task's last
    /// error direction); use it between independent problems (the batch
    /// does). Clarabel keeps no warm start; OSQP keeps its own. Allocates
    /// nothing.
    pub fn reset_warm_start(&mut self) {
        self.previous_qdot.fill(0.0);
        self.shortcut.reset();
        self.qp.reset_warm_start();
    }

    /// Every level QP the dense backend solved since the last call, in
    /// order, with the solver slot (level and mode) it went to; empty with
    /// another backend. Cargo feature `qp-trace`, for benchmarks: with it,
    /// each backend solve allocates a copy of its problem. The crate's
    /// `benches/qp_replay.rs` replays a trace through
    /// [`DenseQpSolver`](super::dense_qp::DenseQpSolver) alone.
    #[cfg(feature = "qp-trace")]
    pub fn take_qp_trace(&mut self) -> Vec<super::dense_qp::TracedQp> {
        self.qp.take_qp_trace()
    }

    /// Solves the hierarchy at `state` for a control period `dt` \[s\] and
    /// writes the joint velocity \[rad/s\] into `qdot`.
    ///
    /// What it guarantees:
    /// * `qdot` is always finite.
    /// * A level whose task or constraint fails to evaluate (an error, a
    ///   non-finite value), whose QP fails, or whose solution misses a hard
    ///   row, costs only itself and the levels below it: its status is
    ///   [`LevelStatus::Failed`] with the cause, and `qdot` is the solution
    ///   of the levels above it. The levels below are skipped or solved as
    ///   [`HqpSettings::after_failure`] says.
    /// * Every hard row introduced at or above a level that is not failed or
    ///   skipped holds at `qdot` to [`HqpSettings::hard_row_tolerance`]. In
    ///   particular hard joint velocity limits at the first level hold
    ///   whatever the targets and gains (a level that cannot keep them fails
    ///   and `qdot` is that of the levels above it, or zero).
    /// * Conflicting hard joint bounds of one level are resolved by
    ///   precedence ([`JointBounds`](crate::constraints::JointBounds)), so a
    ///   robot outside its position limits moves back at its velocity
    ///   limits ([`LevelStatus::Recovering`]).
    ///
    /// Allocation: none with the default dense backend, once the solver is
    /// built. Clarabel rebuilds (allocating) a level's problem when its shape
    /// changes (a nullspace shrinks, a bound becomes finite); OSQP's C side
    /// allocates when it polishes.
    ///
    /// # Errors
    /// Only for misuse: [`SolveError::ForeignState`],
    /// [`SolveError::DofMismatch`],
    /// [`SolveError::WrongLength`], [`SolveError::InvalidDt`],
    /// [`SolveError::ShapeChanged`].
    pub fn solve(
        &mut self,
        state: &KinematicState,
        dt: f64,
        qdot: &mut [f64],
    ) -> Result<&[LevelInfo], SolveError> {
        self.check_call(state, dt, qdot.len())?;
        // 1. Evaluate and check every task and constraint; a failure marks
        //    its level.
        self.failures.fill(None);
        let context = ConstraintContext {
            state,
            dt,
            previous_qdot: &self.previous_qdot,
        };
        self.rows
            .evaluate(&mut self.levels, &context, &mut self.failures)?;
        let predicted = match &mut self.prediction {
            Some(p) => p.update(state, &self.previous_qdot, dt).then_some(&p.state),
            None => None,
        };
        let task_context = TickContext {
            state,
            dt,
            previous_qdot: &self.previous_qdot,
            predicted,
        };
        for k in 0..self.levels.len() {
            let failure = self.tasks.evaluate(k, &mut self.levels[k], &task_context)?;
            if let Some(f) = failure {
                self.failures[k].get_or_insert(f);
            }
        }
        // 2. Hard joint bounds that conflict give way by precedence.
        self.rows.clip_joint_bounds();
        // 3. The cascade: qdot = 0, Z = I, then level by level.
        self.nullspace.reset();
        self.shortcut.frozen.clear();
        self.qp.begin_cascade();
        self.qdot.fill(0.0);
        self.rows.begin_cascade();
        let mut stopped = false;
        // One clock reading per level boundary.
        let mut start = Instant::now();
        for k in 0..self.levels.len() {
            self.info[k].clear();
            self.info[k].clipped_rows = self.rows.clipped[k];
            if stopped {
                self.info[k].status = LevelStatus::Skipped;
                self.info[k].clear_active();
                continue;
            }
            self.info[k].status = match self.failures[k] {
                Some(failure) => {
                    if self.settings.after_failure == AfterFailure::SolveLower {
                        // No task rows: only the level's constraints that
                        // could be evaluated move the robot.
                        self.tasks.levels[k].clear();
                        self.solve_level(k);
                    } else {
                        self.info[k].clear_active();
                    }
                    LevelStatus::Failed(failure)
                }
                None => self.solve_level(k),
            };
            stopped = matches!(self.info[k].status, LevelStatus::Failed(_))
                && self.settings.after_failure == AfterFailure::SkipLower;
            let end = Instant::now();
            self.info[k].time = end.duration_since(start);
            start = end;
        }
        // 4. Report.
        for k in 0..self.levels.len() {
            self.info[k].residual = if matches!(
                self.info[k].status.failure(),
                Some(LevelFailure::Task { .. } | LevelFailure::InvalidTaskOutput { .. })
            ) {
                f64::NAN
            } else {
                self.tasks.residual(k, &self.qdot, &mut self.residual)
            };
        }
        qdot.copy_from_slice(&self.qdot);
        self.previous_qdot.copy_from_slice(&self.qdot);
        Ok(&self.info)
    }

    fn check_call(&self, state: &KinematicState, dt: f64, len: usize) -> Result<(), SolveError> {
        let n = self.dof;
        if state.dof() != n {
            return Err(SolveError::DofMismatch {
                expected: n,
                actual: state.dof(),
            });
        }
        if state.model().frame_name(self.base).is_err() {
            return Err(SolveError::ForeignState);
        }
        check_len(len, n)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SolveError::InvalidDt { dt });
        }
        Ok(())
    }

    /// One level of the cascade: the active-set shortcut if a guessed
    /// working set passes, otherwise the level QP (relaxed if infeasible);
    /// then checks the hard rows, accumulates `qdot`, keeps slack and
    /// shrinks the nullspace. A level whose step fails the check
    /// contributes nothing.
    ///
    /// A level that failed while being evaluated (solved only with
    /// [`AfterFailure::SolveLower`]) has no task rows here (its `A_k` is
    /// zero): it only moves as far as its constraints need.
    fn solve_level(&mut self, k: usize) -> LevelStatus {
        let n = self.dof;
        let rows = self.tasks.levels[k].rows;
        let nz = self.nullspace.free();
        // M = A_k Z: a copy while Z is still I, the rows of Z for a posture
        // or joint level (a row selection), else the product.
        if self.nullspace.is_identity() {
            if n < WIDE_MIN_N {
                // Column by column: faer's general copy costs an arm more.
                let level = &self.tasks.levels[k];
                for j in 0..n {
                    self.m_k.col_as_slice_mut(j)[..rows].copy_from_slice(level.column(j));
                }
            } else {
                self.m_k
                    .as_mut()
                    .submatrix_mut(0, 0, rows, n)
                    .copy_from(self.tasks.levels[k].a());
            }
        } else if self.tasks.levels[k].selection {
            self.tasks.levels[k].select_rows_into(self.nullspace.basis(), nz, &mut self.m_k);
        } else {
            matmul(
                self.m_k.as_mut().submatrix_mut(0, 0, rows, nz),
                Accum::Replace,
                self.tasks.levels[k].a(),
                self.nullspace.as_mat(),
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
        self.tasks.residual_into(k, &self.qdot, &mut self.residual);

        // No freedom left for this level's tasks (A_k N_{k-1} = 0 up to the
        // rank tolerance): z = 0 is optimal unless the level's own rows need
        // motion.
        let tol = self.settings.rank_tolerance * self.tasks.levels[k].a_norm;
        let no_freedom = norm2.sqrt() <= tol.max(self.settings.rank_floor);
        self.info[k].free_directions = nz;
        // (A level whose tasks ask for nothing, all weights zero, is not
        // starved.)
        self.info[k].no_freedom =
            self.tasks.levels[k].a_norm > self.settings.rank_floor && (no_freedom || nz == 0);
        if no_freedom {
            // What is left of A_k N_{k-1} is rounding noise: scaling it up
            // would turn noise into motion.
            self.m_k.fill(0.0);
            self.residual.fill(0.0);
            self.tasks.levels[k].uniform_selection = None;
        }
        let scale = if no_freedom || norm2 <= f64::MIN_POSITIVE {
            1.0
        } else {
            1.0 / norm2
        };
        let mu = self.settings.damping / scale;
        if nz == 0 || (no_freedom && self.rows.own[k] == 0) {
            // Nothing can move: the level's own rows keep the value they
            // have, violated or not.
            let violation = self.rows.keep_violation(k, None);
            self.info[k].slack = violation;
            self.info[k].clear_active();
            return if violation > 0.0 {
                LevelStatus::InfeasibleRelaxed
            } else {
                LevelStatus::Optimal
            };
        }

        let problem = LevelProblem::new(k, &self.m_k, rows, &self.residual, mu)
            .with_jacobian((!no_freedom).then(|| self.tasks.levels[k].a_slice()))
            .with_uniform_selection(&self.tasks.levels[k]);
        // A level the joint-space solver starts from the vertex the level
        // above just ended at skips the shortcut: that descent costs a
        // fraction of the shortcut's in z-space.
        let from_above = self.qp.starts_from_above(k, &self.rows, &self.nullspace);
        if from_above {
            self.shortcut.skip();
        }
        let shortcut =
            self.settings.active_set_shortcut && !from_above && !self.shortcut.paused(k, nz) && {
                let solved =
                    self.shortcut
                        .solve(&problem, &self.rows, &self.nullspace, &mut self.step);
                self.shortcut.record(k, nz, solved);
                solved
            };
        let outcome = if shortcut {
            None
        } else {
            Some(
                self.qp
                    .solve(&problem, scale, &self.rows, &self.nullspace, &mut self.step),
            )
        };
        let mode = outcome.map_or(Mode::Hard, |o| o.mode);
        let info = &mut self.info[k];
        info.used_backend = !shortcut;
        info.joint_space = !shortcut && self.qp.answered_in_joint_space();
        info.joint_space_descent = info.joint_space && self.qp.descended_in_joint_space();
        info.iterations = outcome.map_or(0, |o| o.iterations);
        let backend_status = match outcome.map(|o| o.status) {
            None | Some(QpStatus::Optimal) => LevelStatus::Optimal,
            Some(QpStatus::ReducedAccuracy) => LevelStatus::ReducedAccuracy,
            Some(QpStatus::IterationLimit) => LevelStatus::IterationLimit,
            Some(QpStatus::Infeasible | QpStatus::NumericalError) => {
                return self.fail(k, LevelFailure::Backend);
            }
        };
        let clipped = self.rows.clipped[k] > 0;
        let mut status = solved_status(mode, clipped, backend_status);

        // qdot_k = qdot_{k-1} + Z z, if every hard row holds there.
        self.qdot_before.copy_from_slice(&self.qdot);
        self.take_step();
        let mut failure = self.check_hard_rows(k, mode);
        let polished = failure.is_some();
        if failure.is_some() && mode == Mode::Hard {
            failure = self.polish(k, rows, mu, !shortcut);
        }
        if failure.is_some() && !shortcut && !self.qp.is_exact() {
            // An inexact backend (interior point, ADMM) meets its rows only
            // to its own accuracy: the exact fallback solves the same QP.
            self.qdot.copy_from_slice(&self.qdot_before);
            self.rows.restore_values();
            if self.qp.rescue(&self.nullspace, &mut self.step) {
                self.take_step();
                failure = self.check_hard_rows(k, mode);
                // The answer is the exact method's now, not the backend's.
                status = solved_status(mode, clipped, LevelStatus::Optimal);
            }
        }
        if let Some(failure) = failure {
            self.qdot.copy_from_slice(&self.qdot_before);
            self.rows.restore_values();
            return self.fail(k, failure);
        }
        // Keep exactly the violation this level's solution has on the rows
        // it introduced with a slack: lower levels see
        // [min(lo, C qdot_k), max(hi, C qdot_k)] as hard bounds.
        self.info[k].slack = if mode == Mode::Hard {
            0.0
        } else {
            self.rows.keep_violation(k, Some(mode))
        };
        self.mark_active_rows(k);
        if !shortcut {
            self.remember_working_set(k, mode == Mode::Hard);
        }
        self.shortcut.finish_level(k);
        if k + 1 < self.levels.len() {
            let freeze = self.settings.freeze_blocking_rows
                && mode == Mode::Hard
                && !polished
                && nz >= FREEZE_MIN_FREE;
            if freeze {
                self.find_blocking(k, rows, mu, shortcut);
            }
            // After a joint-space answer, the update in joint space: the
            // frozen joints leave the variables.
            let update = if freeze && self.info[k].joint_space {
                self.shrink_in_joint_space(k, rows)
            } else {
                None
            };
            if let Some(Some((rank, frozen))) = update {
                (self.info[k].rank, self.info[k].frozen_rows) = (rank, frozen);
            } else {
                self.info[k].rank = self.nullspace.shrink(
                    &self.m_k,
                    rows,
                    self.settings.rank_tolerance,
                    self.settings.rank_floor,
                );
                // (No certificate in joint space: none in z-space either.)
                if freeze && update.is_none() {
                    self.info[k].frozen_rows = self.freezer.freeze(
                        &self.rows,
                        &mut self.nullspace,
                        &mut self.shortcut.frozen,
                        self.settings.rank_tolerance,
                        self.settings.rank_floor,
                    );
                }
            }
        }
        status
    }

    /// The nullspace update and freezing after level `k` in joint space
    /// ([`LevelQp::shrink_in_joint_space`]; out of line, so that the
    /// levels it does not apply to keep a small `solve_level`).
    #[inline(never)]
    fn shrink_in_joint_space(&mut self, k: usize, rows: usize) -> Option<Option<(usize, usize)>> {
        let problem = ShrinkProblem {
            jacobian: self.tasks.levels[k].a_slice(),
            rows,
            rank_tolerance: self.settings.rank_tolerance,
            rank_floor: self.settings.rank_floor,
        };
        self.qp.shrink_in_joint_space(
            &problem,
            self.freezer.candidates(),
            &self.rows,
            &mut self.nullspace,
            &mut self.shortcut.frozen,
        )
    }

    /// The candidates for freezing after level `k`: its final working set
    /// with the multipliers of its KKT point: the shortcut's accepted set,
    /// the dense QP's rows with their multipliers, or (a backend without
    /// exact multipliers) the KKT system of the QP's final set.
    fn find_blocking(&mut self, k: usize, rows: usize, mu: f64, shortcut: bool) {
        let candidates = self.freezer.candidates();
        candidates.clear();
        if shortcut {
            self.shortcut.accepted_candidates(k, &self.rows, candidates);
        } else if !self.qp.blocking_candidates(
            k,
            self.nullspace.free(),
            &self.rows,
            &self.info[k].active,
            self.settings.active_tolerance,
            candidates,
        ) {
            // No exact multipliers from the backend: the KKT system of the
            // QP's final set, at the values the level started from (those
            // the shortcut's KKT system is relative to).
            self.rows.swap_values();
            let problem = LevelProblem::new(k, &self.m_k, rows, &self.residual, mu)
                .with_uniform_selection(&self.tasks.levels[k]);
            self.shortcut.qp_blocking_candidates(
                &problem,
                &self.rows,
                &self.nullspace,
                &self.step,
                candidates,
            );
            self.rows.swap_values();
        }
    }

    /// Level `k` contributes nothing: its own rows keep the value they have
    /// for the levels below, and no row is active in its solution.
    fn fail(&mut self, k: usize, failure: LevelFailure) -> LevelStatus {
        self.info[k].slack = self.rows.keep_violation(k, None);
        self.info[k].clear_active();
        LevelStatus::Failed(failure)
    }

    /// Flags the rows of level `k` at one of their bounds at the current
    /// `qdot`.
    fn mark_active_rows(&mut self, k: usize) {
        let tol = self.settings.active_tolerance;
        let active = self.rows.active[k];
        let flags = &mut self.info[k].active;
        for (r, flag) in flags[..active].iter_mut().enumerate() {
            *flag = self.rows.at_bound(r, self.rows.val[r], tol);
        }
        flags[active..].fill(false);
    }

    /// Level `k`'s working set (the backend's final one when `from_qp`,
    /// else its active rows) as the shortcut's next guess.
    fn remember_working_set(&mut self, k: usize, from_qp: bool) {
        self.qp.remember_working_set(
            k,
            self.nullspace.free(),
            from_qp,
            &self.rows,
            &self.info[k].active,
            self.settings.active_tolerance,
            &mut self.shortcut.guesses[k],
        );
    }

    /// `qdot += step`, and the row values at the new `qdot`.
    #[inline]
    fn take_step(&mut self) {
        for (q, s) in self.qdot.iter_mut().zip(&self.step) {
            *q += s;
        }
        self.rows.update_values(&self.qdot);
    }

    /// Level `k`'s step (hard mode) misses a hard row: polish it by the
    /// shortcut's KKT check, which is exact to rounding on the right working
    /// set. A backend meets its rows only to its own tolerance (an interior
    /// point to its accuracy, the dense QP relative to its unconstrained
    /// solution), so its final working set (or the rows it holds at a bound)
    /// is the start; a primal active-set iteration then adds the rows the
    /// candidate misses and drops those with a multiplier of the wrong sign,
    /// at most [`POLISH_STEPS`] times. Returns the failure that remains
    /// (`qdot` is then for the caller to restore).
    // `None` is the success here ("no failure left"), so `?` would read wrong.
    #[allow(clippy::question_mark)]
    fn polish(
        &mut self,
        k: usize,
        rows: usize,
        mu: f64,
        from_backend: bool,
    ) -> Option<LevelFailure> {
        let nz = self.nullspace.free();
        let tol = self.hard_row_tolerance(k);
        let mut failure = self.check_hard_rows(k, Mode::Hard);
        if from_backend {
            self.mark_active_rows(k);
            self.remember_working_set(k, true);
        } else {
            // The guess holds the set the shortcut accepted: add the row the
            // step misses.
            let Some((r, _)) = self.rows.find_violated(k, Mode::Hard, &self.qdot, tol) else {
                return failure;
            };
            let lower = self.rows.val[r] < self.rows.relax_lo[r];
            if !add_to_set(&mut self.shortcut.guesses[k], nz, &self.rows, r, lower) {
                return failure;
            }
        }
        self.qdot.copy_from_slice(&self.qdot_before);
        self.rows.restore_values();
        for _ in 0..POLISH_STEPS {
            let problem = LevelProblem::new(k, &self.m_k, rows, &self.residual, mu)
                .with_uniform_selection(&self.tasks.levels[k]);
            let check =
                self.shortcut
                    .check_guess(&problem, &self.rows, &self.nullspace, &mut self.step);
            let guess = &mut self.shortcut.guesses[k];
            match check {
                SetCheck::Accepted => {
                    self.take_step();
                    let Some(missed) = self.check_hard_rows(k, Mode::Hard) else {
                        return None;
                    };
                    failure = Some(missed);
                    let Some((r, _)) = self.rows.find_violated(k, Mode::Hard, &self.qdot, tol)
                    else {
                        return failure;
                    };
                    let lower = self.rows.val[r] < self.rows.relax_lo[r];
                    self.qdot.copy_from_slice(&self.qdot_before);
                    self.rows.restore_values();
                    if !add_to_set(&mut self.shortcut.guesses[k], nz, &self.rows, r, lower) {
                        return failure;
                    }
                }
                SetCheck::Violated { row, lower } => {
                    if !add_to_set(guess, nz, &self.rows, row, lower) {
                        return failure;
                    }
                }
                SetCheck::WrongSign(i) => {
                    guess.remove(i);
                }
                SetCheck::Refused => return failure,
            }
        }
        failure
    }

    /// The hard-row tolerance after level `k`
    /// ([`HqpSettings::hard_row_tolerance_at`]).
    fn hard_row_tolerance(&self, k: usize) -> f64 {
        self.settings.hard_row_tolerance_at(self.dof, k)
    }

    /// A non-finite `qdot`, or else the first hard row that it misses, as a
    /// failure of level `k`.
    fn check_hard_rows(&self, k: usize, mode: Mode) -> Option<LevelFailure> {
        if !self.qdot.iter().all(|v| v.is_finite()) {
            return Some(LevelFailure::NonFiniteSolution);
        }
        let tol = self.hard_row_tolerance(k);
        if let Some((r, violation)) = self.rows.find_violated(k, mode, &self.qdot, tol) {
            let row = self.rows.info[r];
            return Some(LevelFailure::HardRowViolated {
                level: row.level,
                index: row.constraint,
                row: row.offset,
                violation,
            });
        }
        None
    }
}

/// The status of a level solved in `mode` whose QP answer had `status`:
/// relaxed if the final QP was elastic; `Recovering` if joint bounds were
/// clipped (`clipped`) and the answer is otherwise optimal.
fn solved_status(mode: Mode, clipped: bool, status: LevelStatus) -> LevelStatus {
    if matches!(mode, Mode::Elastic | Mode::ElasticAll) {
        LevelStatus::InfeasibleRelaxed
    } else if clipped && status == LevelStatus::Optimal {
        LevelStatus::Recovering
    } else {
        status
    }
}

/// How the rounding of a step grows with the problem: after level `k`
/// (0-based) of an `n`-joint hierarchy, `sqrt(n (k + 1) / 6)`, at least 1.
/// Each entry of `qdot` is a sum over `n` terms per level, and each of the
/// `k + 1` levels solved so far adds its own rounding, so the error of the
/// sum grows like the square root of the terms (a random walk). A 6-DOF arm
/// at its first level keeps the tolerance as set; a 48-DOF chain after 8
/// levels gets 8 times it.
pub(super) fn size_factor(n: usize, k: usize) -> f64 {
    ((n * (k + 1)) as f64 / 6.0).sqrt().max(1.0)
}

/// How many working sets [`Hqp::polish`] tries before the level fails.
const POLISH_STEPS: usize = 12;

/// Adds row `r` at its lower (`lower`) or upper bound to a working set of
/// at most `free` rows; `false` if it is there already or the set is full.
/// A joint-bound row takes the place of a row of the same joint in the set
/// (their normals are the same: the one the step misses is the tighter).
fn add_to_set(
    set: &mut Vec<(usize, f64)>,
    free: usize,
    rows: &ConstraintStack,
    r: usize,
    lower: bool,
) -> bool {
    if set.iter().any(|&(s, _)| s == r) {
        return false;
    }
    let side = if lower { 1.0 } else { -1.0 };
    if let Some(joint) = rows.info[r].joint {
        if let Some(same) = set
            .iter_mut()
            .find(|(s, _)| rows.info[*s].joint == Some(joint))
        {
            *same = (r, side);
            return true;
        }
    }
    if set.len() >= free.min(set.capacity()) {
        return false;
    }
    set.push((r, side));
    true
}

fn check_len(actual: usize, expected: usize) -> Result<(), SolveError> {
    if actual == expected {
        Ok(())
    } else {
        Err(SolveError::WrongLength { expected, actual })
    }
}
