//! `HqpSettings`, `HqpBuilder`, `Hqp` and the per-level report
//! (`LevelInfo`, `LevelStatus`, `Status`).

use std::sync::{Arc, Mutex};

use hqp::model::Model;
use hqp::solver::{AfterFailure, Hqp, HqpSettings, LevelInfo, LevelStatus};
use numpy::PyArray1;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::cell::lock;
use crate::convert::{self, Vector};
use crate::model::{PyKinematicState, PyModel};
use crate::{constraints, errors, tasks};

/// The solver's settings (see the Rust `HqpSettings` for each one's role).
#[pyclass(name = "HqpSettings", module = "hqp", frozen, from_py_object)]
#[derive(Clone)]
pub(crate) struct PyHqpSettings(pub(crate) HqpSettings);

#[pymethods]
impl PyHqpSettings {
    /// The defaults, with any of the fields given. `after_failure`:
    /// `'skip_lower'` (default) or `'solve_lower'`.
    #[new]
    #[pyo3(signature = (*, damping = None, rank_tolerance = None, rank_floor = None, relaxation_weight = None, active_tolerance = None, hard_row_tolerance = None, active_set_shortcut = None, freeze_blocking_rows = None, joint_space_vertex = None, after_failure = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        damping: Option<f64>,
        rank_tolerance: Option<f64>,
        rank_floor: Option<f64>,
        relaxation_weight: Option<f64>,
        active_tolerance: Option<f64>,
        hard_row_tolerance: Option<f64>,
        active_set_shortcut: Option<bool>,
        freeze_blocking_rows: Option<bool>,
        joint_space_vertex: Option<bool>,
        after_failure: Option<&str>,
    ) -> PyResult<Self> {
        let mut s = HqpSettings::default();
        if let Some(v) = damping {
            s = s.with_damping(v);
        }
        if let Some(v) = rank_tolerance {
            s = s.with_rank_tolerance(v);
        }
        if let Some(v) = rank_floor {
            s = s.with_rank_floor(v);
        }
        if let Some(v) = relaxation_weight {
            s = s.with_relaxation_weight(v);
        }
        if let Some(v) = active_tolerance {
            s = s.with_active_tolerance(v);
        }
        if let Some(v) = hard_row_tolerance {
            s = s.with_hard_row_tolerance(v);
        }
        if let Some(v) = active_set_shortcut {
            s = s.with_active_set_shortcut(v);
        }
        if let Some(v) = freeze_blocking_rows {
            s = s.with_freeze_blocking_rows(v);
        }
        if let Some(v) = joint_space_vertex {
            s = s.with_joint_space_vertex(v);
        }
        match after_failure {
            None | Some("skip_lower") => {}
            Some("solve_lower") => s = s.with_after_failure(AfterFailure::SolveLower),
            Some(other) => {
                return Err(PyValueError::new_err(format!(
                    "after_failure must be 'skip_lower' or 'solve_lower', not {other:?}"
                )));
            }
        }
        s.validate().map_err(errors::solve)?;
        Ok(Self(s))
    }

    /// Damping of each level's least squares.
    #[getter]
    fn damping(&self) -> f64 {
        self.0.damping
    }

    /// Tolerance of the hard-row check (row units).
    #[getter]
    fn hard_row_tolerance(&self) -> f64 {
        self.0.hard_row_tolerance
    }

    fn __repr__(&self) -> String {
        format!("{:?}", self.0)
    }
}

/// What happened at one level, as a Python enum.
#[pyclass(name = "Status", module = "hqp", eq, eq_int, frozen, from_py_object)]
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum PyStatus {
    /// Solved.
    Optimal,
    /// Solved to reduced accuracy.
    ReducedAccuracy,
    /// Solved, with hard bounds clipped into those of higher levels.
    Recovering,
    /// The level's hard rows conflicted with the levels above and were
    /// relaxed.
    InfeasibleRelaxed,
    /// The backend hit its iteration cap; its best iterate was used.
    IterationLimit,
    /// The level contributes nothing (`reason` and `culprit` say why).
    Failed,
    /// Not solved because a level above failed.
    Skipped,
    /// Not solved yet.
    NotSolved,
}

#[pymethods]
impl PyStatus {
    /// The variant's name (`'Optimal'`, `'Failed'`, ...).
    #[getter]
    fn name(&self) -> &'static str {
        status_name(*self)
    }
}

/// One level's status: `status` (a `Status`), and for a failed level the
/// `reason` (the Rust failure's text) and the `culprit` (the task or
/// constraint's name). A failure is an honest status, never an exception.
#[pyclass(name = "LevelStatus", module = "hqp", frozen, get_all)]
pub(crate) struct PyLevelStatus {
    /// The kind.
    status: PyStatus,
    /// Why the level failed (`None` unless `Failed`).
    reason: Option<String>,
    /// The task or constraint that made it fail, by name.
    culprit: Option<String>,
}

#[pymethods]
impl PyLevelStatus {
    /// The status's name (`'Optimal'`, `'Failed'`, ...).
    #[getter]
    fn name(&self) -> &'static str {
        status_name(self.status)
    }

    /// `True` when the level's solution is in `qdot`.
    #[getter]
    fn is_solved(&self) -> bool {
        !matches!(
            self.status,
            PyStatus::Failed | PyStatus::Skipped | PyStatus::NotSolved
        )
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.extract::<PyStatus>() {
            Ok(s) => s == self.status,
            Err(_) => false,
        }
    }

    fn __repr__(&self) -> String {
        match (&self.reason, &self.culprit) {
            (Some(r), Some(c)) => format!("LevelStatus.Failed({r}; culprit {c:?})"),
            (Some(r), None) => format!("LevelStatus.Failed({r})"),
            _ => format!("LevelStatus.{}", status_name(self.status)),
        }
    }
}

fn status_name(s: PyStatus) -> &'static str {
    match s {
        PyStatus::Optimal => "Optimal",
        PyStatus::ReducedAccuracy => "ReducedAccuracy",
        PyStatus::Recovering => "Recovering",
        PyStatus::InfeasibleRelaxed => "InfeasibleRelaxed",
        PyStatus::IterationLimit => "IterationLimit",
        PyStatus::Failed => "Failed",
        PyStatus::Skipped => "Skipped",
        PyStatus::NotSolved => "NotSolved",
    }
}

fn status(s: &LevelStatus, culprit: Option<&str>) -> PyLevelStatus {
    let (status, reason) = match s {
        LevelStatus::Optimal => (PyStatus::Optimal, None),
        LevelStatus::ReducedAccuracy => (PyStatus::ReducedAccuracy, None),
        LevelStatus::Recovering => (PyStatus::Recovering, None),
        LevelStatus::InfeasibleRelaxed => (PyStatus::InfeasibleRelaxed, None),
        LevelStatus::IterationLimit => (PyStatus::IterationLimit, None),
        LevelStatus::Failed(f) => (PyStatus::Failed, Some(f.to_string())),
        LevelStatus::Skipped => (PyStatus::Skipped, None),
        _ => (PyStatus::NotSolved, None),
    };
    PyLevelStatus {
        status,
        reason,
        culprit: culprit.map(str::to_owned),
    }
}

/// Diagnostics of one level after `Hqp.solve`.
#[pyclass(name = "LevelInfo", module = "hqp", frozen, get_all)]
pub(crate) struct PyLevelInfo {
    /// The outcome.
    status: Py<PyLevelStatus>,
    /// `||A_k qdot - b_k||` with the final `qdot` (task units per second).
    residual: f64,
    /// The largest slack the level used (row units).
    slack: f64,
    /// Inner QP iterations.
    iterations: u32,
    /// Whether the level's QP went to the backend.
    used_backend: bool,
    /// Whether the level's QP was solved in joint space, its joint bounds
    /// as bounds (`HqpSettings(joint_space_vertex=...)`).
    joint_space: bool,
    /// Whether that joint-space solve started from the vertex the level
    /// above ended at, not from the level's own previous set.
    joint_space_descent: bool,
    /// Rank the level removed from the nullspace.
    rank: usize,
    /// Directions the levels above left free for this level.
    free_directions: usize,
    /// Rows this level held at their bounds for the levels below (rows
    /// that block its tasks and that no motion left below could move).
    frozen_rows: usize,
    /// Active inequality rows at the solution.
    active_count: usize,
    /// Wall time of the level [s].
    time: f64,
}

#[pymethods]
impl PyLevelInfo {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "LevelInfo(status={}, residual={:e}, iterations={}, rank={}, free_directions={})",
            self.status.bind(py).get().__repr__(),
            self.residual,
            self.iterations,
            self.rank,
            self.free_directions
        )
    }
}

fn level_info(py: Python<'_>, i: &LevelInfo, culprit: Option<&str>) -> PyResult<PyLevelInfo> {
    Ok(PyLevelInfo {
        status: Py::new(py, status(&i.status, culprit))?,
        residual: i.residual,
        slack: i.slack,
        iterations: i.iterations,
        used_backend: i.used_backend,
        joint_space: i.joint_space,
        joint_space_descent: i.joint_space_descent,
        rank: i.rank,
        free_directions: i.free_directions,
        frozen_rows: i.frozen_rows,
        active_count: i.active_count(),
        time: i.time.as_secs_f64(),
    })
}

enum Entry {
    Task(usize, Py<PyAny>),
    Constraint(usize, Py<PyAny>),
}

/// Collects tasks and constraints by level (0-based: level 0 is the
/// highest priority), then builds the hierarchy.
#[pyclass(name = "HqpBuilder", module = "hqp", frozen)]
pub(crate) struct PyHqpBuilder {
    model: Arc<Model>,
    entries: Mutex<Option<Vec<Entry>>>,
}

impl PyHqpBuilder {
    fn push(&self, obj: &Bound<'_, PyAny>, entry: Entry) -> PyResult<()> {
        let mut guard = lock(&self.entries)?;
        let entries = guard
            .as_mut()
            .ok_or_else(|| errors::misuse("this builder was already built; make a new one"))?;
        let already = entries.iter().any(|e| match e {
            Entry::Task(_, o) | Entry::Constraint(_, o) => o.is(obj),
        });
        if already {
            return Err(errors::misuse(
                "this object is already in the builder; make a second one to use it twice",
            ));
        }
        entries.push(entry);
        Ok(())
    }
}

#[pymethods]
impl PyHqpBuilder {
    /// A builder for hierarchies of `model`.
    #[new]
    fn new(model: &PyModel) -> Self {
        Self {
            model: model.0.clone(),
            entries: Mutex::new(Some(Vec::new())),
        }
    }

    /// Adds `task` at `level` (0-based) and returns it. Levels must be
    /// used without gaps: an empty level is an error at `build`.
    fn task<'py>(&self, level: usize, task: Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        if !tasks::is_task(&task) {
            return Err(PyTypeError::new_err(format!(
                "{} is not an hqp task",
                task.get_type().name()?
            )));
        }
        self.push(&task, Entry::Task(level, task.clone().unbind()))?;
        Ok(task)
    }

    /// Adds `constraint` at `level` (0-based): it holds at that level and
    /// every level below. Returns it.
    fn constraint<'py>(
        &self,
        level: usize,
        constraint: Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if !constraints::is_constraint(&constraint) {
            return Err(PyTypeError::new_err(format!(
                "{} is not an hqp constraint",
                constraint.get_type().name()?
            )));
        }
        self.push(
            &constraint,
            Entry::Constraint(level, constraint.clone().unbind()),
        )?;
        Ok(constraint)
    }

    /// Builds the hierarchy: checks every task and constraint against the
    /// model and sizes every buffer. The tasks and constraints added then
    /// live in the hierarchy; their setters keep working on them.
    #[pyo3(signature = (settings = None))]
    fn build(&self, py: Python<'_>, settings: Option<PyHqpSettings>) -> PyResult<Py<PyHqp>> {
        let mut guard = lock(&self.entries)?;
        let entries = guard
            .as_ref()
            .ok_or_else(|| errors::misuse("this builder was already built; make a new one"))?;
        let mut builder = Hqp::builder(&self.model);
        let mut binders = Vec::with_capacity(entries.len());
        for e in entries {
            let binder = match e {
                Entry::Task(level, obj) => tasks::add(obj.bind(py), &mut builder, *level)?,
                Entry::Constraint(level, obj) => {
                    constraints::add(obj.bind(py), &mut builder, *level)?
                }
            };
            // `task` and `constraint` only accept the classes `add` knows.
            binders.push(binder.ok_or_else(|| errors::misuse("unknown task or constraint"))?);
        }
        let settings = settings.map(|s| s.0).unwrap_or_default();
        // A build that fails leaves the builder as it was (the tasks were
        // copied into the Rust builder): fix what it says and build again.
        let hqp = builder.build(settings).map_err(errors::solve)?;
        *guard = None;
        drop(guard);
        let nv = hqp.dof();
        let hqp = Py::new(
            py,
            PyHqp {
                model: self.model.clone(),
                nv,
                inner: Mutex::new(hqp),
            },
        )?;
        for bind in binders {
            bind(py, &hqp)?;
        }
        Ok(hqp)
    }
}

/// The built hierarchy. `solve(state, dt)` returns the joint velocity
/// `qdot` (`nv`) [rad/s, m/s]; `solve_into` writes it into an array of
/// yours and allocates nothing.
#[pyclass(name = "Hqp", module = "hqp", frozen)]
pub(crate) struct PyHqp {
    model: Arc<Model>,
    nv: usize,
    pub(crate) inner: Mutex<Hqp>,
}

impl PyHqp {
    /// Solves into `out` (`nv` entries): the tick, without allocation.
    fn solve_slice(&self, state: &PyKinematicState, dt: f64, out: &mut [f64]) -> PyResult<()> {
        let s = lock(&state.inner)?;
        let mut hqp = lock(&self.inner)?;
        hqp.solve(&s, dt, out).map_err(errors::solve)?;
        Ok(())
    }
}

#[pymethods]
impl PyHqp {
    /// A builder for hierarchies of `model` (as `HqpBuilder(model)`).
    #[staticmethod]
    fn builder(model: &PyModel) -> PyHqpBuilder {
        PyHqpBuilder::new(model)
    }

    /// The joint velocity (`nv`) [rad/s, m/s] that achieves the levels in
    /// order at `state`, for a tick of `dt` [s]. An honest failure is a
    /// level status (`info`), not an exception; exceptions are for misuse
    /// (a state of another model, a bad `dt`).
    fn solve<'py>(
        &self,
        py: Python<'py>,
        state: &PyKinematicState,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        convert::new_vector(py, self.nv, |o| self.solve_slice(state, dt, o))
    }

    /// As `solve`, into `out` (a contiguous float64 array of `nv` entries);
    /// allocates nothing.
    fn solve_into(
        &self,
        state: &PyKinematicState,
        dt: f64,
        out: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let out = convert::out_array(out)?;
        convert::write_out(&out, |o| self.solve_slice(state, dt, o))
    }

    /// Forgets what a solve carries to the next (the previous `qdot`, the
    /// working sets, the QP warm start): the next solve answers as a new
    /// hierarchy would. Use it between independent problems.
    fn reset_warm_start(&self) -> PyResult<()> {
        lock(&self.inner)?.reset_warm_start();
        Ok(())
    }

    /// Each level's report from the last solve.
    #[getter]
    fn info(&self, py: Python<'_>) -> PyResult<Vec<PyLevelInfo>> {
        let hqp = lock(&self.inner)?;
        hqp.info()
            .iter()
            .enumerate()
            .map(|(k, i)| level_info(py, i, hqp.culprit(k)))
            .collect()
    }

    /// The statuses of the last solve, one per level.
    #[getter]
    fn statuses(&self) -> PyResult<Vec<PyLevelStatus>> {
        let hqp = lock(&self.inner)?;
        Ok(hqp
            .info()
            .iter()
            .enumerate()
            .map(|(k, i)| status(&i.status, hqp.culprit(k)))
            .collect())
    }

    /// Number of levels.
    #[getter]
    fn level_count(&self) -> PyResult<usize> {
        Ok(lock(&self.inner)?.level_count())
    }

    /// Degrees of freedom (`nv`).
    #[getter]
    fn dof(&self) -> usize {
        self.nv
    }

    /// The model.
    #[getter]
    fn model(&self) -> PyModel {
        PyModel(self.model.clone())
    }

    /// Sets the previous tick's `qdot` (for acceleration limits), e.g.
    /// after a stop.
    fn reset_previous_qdot(&self, qdot: Vector<'_>) -> PyResult<()> {
        lock(&self.inner)?
            .reset_previous_qdot(&convert::slice(&qdot))
            .map_err(errors::solve)
    }

    fn __repr__(&self) -> PyResult<String> {
        Ok(format!(
            "Hqp(levels={}, nv={})",
            lock(&self.inner)?.level_count(),
            self.nv
        ))
    }
}

/// Runs `ticks` control ticks in Rust (`update`, `solve`, `integrate`)
/// from `q` with the hierarchy `hqp`, and returns the configuration
/// reached and the wall time per tick [s]: the Rust tick, measured in the
/// same process as a Python loop over the same problem (the examples
/// compare the two). Allocates only the returned array.
#[pyfunction]
fn _rust_loop<'py>(
    py: Python<'py>,
    hqp: &PyHqp,
    state: &PyKinematicState,
    q: Vector<'py>,
    dt: f64,
    ticks: usize,
) -> PyResult<(Bound<'py, PyArray1<f64>>, f64)> {
    let model = &hqp.model;
    let mut q = convert::slice(&q).into_owned();
    let mut next = vec![0.0; model.nq()];
    let mut qdot = vec![0.0; model.nv()];
    let mut s = lock(&state.inner)?;
    let mut h = lock(&hqp.inner)?;
    let start = std::time::Instant::now();
    for _ in 0..ticks {
        s.update(&q).map_err(errors::model)?;
        h.solve(&s, dt, &mut qdot).map_err(errors::solve)?;
        model
            .integrate(&q, &qdot, dt, &mut next)
            .map_err(errors::model)?;
        std::mem::swap(&mut q, &mut next);
    }
    let per_tick = start.elapsed().as_secs_f64() / ticks.max(1) as f64;
    Ok((PyArray1::from_vec(py, q), per_tick))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyHqpSettings>()?;
    m.add_class::<PyStatus>()?;
    m.add_class::<PyLevelStatus>()?;
    m.add_class::<PyLevelInfo>()?;
    m.add_class::<PyHqpBuilder>()?;
    m.add_class::<PyHqp>()?;
    m.add_function(wrap_pyfunction!(_rust_loop, m)?)?;
    Ok(())
}
