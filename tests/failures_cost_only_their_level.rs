#![allow(clippy::needless_range_loop)]
//! A task or constraint that fails costs only its own level and the levels
//! below it: the levels above keep their solution, `qdot` stays finite, and
//! the failed level's status names the culprit. One test per defect the
//! solver used to have (a zero-row constraint panicked, a NaN gain gave a
//! NaN `qdot`, invalid settings built, `ShapeChanged` named the wrong
//! item), the failure semantics as properties, and the paper trial with a
//! marker that passes behind the camera.

mod common;

use std::cell::Cell;
use std::sync::Arc;

use common::{ConstantRows, ConstantTask, Lcg};
use faer::{Mat, MatMut};
use hqp::constraints::{
    Constraint, ConstraintContext, ConstraintKind, ConstraintRows, JointAccelerationLimit,
};
use hqp::model::KinematicState;
use hqp::solver::dense_qp::DenseQpSettings;
use hqp::solver::{
    AfterFailure, BackendKind, Hqp, HqpSettings, ItemKind, LevelFailure, LevelStatus, SolveError,
};
use hqp::tasks::{Task, TaskError};
use proptest::prelude::*;

const DT: f64 = 0.002;

/// How a [`Faulty`] task or constraint goes wrong.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    None,
    /// `evaluate` returns an error.
    Error,
    /// A NaN in the error (or a bound, for a constraint).
    NanValue,
    /// An infinite Jacobian entry (or coefficient).
    InfiniteJacobian,
    /// A NaN gain (tasks only).
    NanGain,
    /// A finite gain and error whose product overflows (tasks only).
    OverflowingRate,
    /// A finite entry so large that the row's norm overflows.
    HugeJacobian,
}

/// A constant task that can be told to fail.
#[derive(Debug, Clone)]
struct Faulty {
    inner: ConstantTask,
    fault: Fault,
}

impl Task for Faulty {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        self.inner.evaluate(state, error, jacobian.as_mut())?;
        match self.fault {
            Fault::Error => return Err(TaskError::BehindCamera { depth: -0.1 }),
            Fault::NanValue => error[0] = f64::NAN,
            Fault::InfiniteJacobian => jacobian[(0, 0)] = f64::INFINITY,
            Fault::OverflowingRate => error[0] = 1e300,
            Fault::HugeJacobian => jacobian[(0, 0)] = 1e300,
            Fault::None | Fault::NanGain => {}
        }
        Ok(())
    }
    fn gain(&self) -> f64 {
        match self.fault {
            Fault::NanGain => f64::NAN,
            Fault::OverflowingRate => 1e300,
            _ => self.inner.gain(),
        }
    }
    fn weight(&self) -> f64 {
        self.inner.weight()
    }
    fn name(&self) -> &str {
        "faulty task"
    }
}

/// Constant rows that can be told to fail.
#[derive(Debug, Clone)]
struct FaultyRows {
    inner: ConstantRows,
    fault: Fault,
}

impl Constraint for FaultyRows {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        rows.a.copy_from(self.inner.a.as_ref());
        rows.lower.copy_from_slice(&self.inner.lower);
        rows.upper.copy_from_slice(&self.inner.upper);
        let _ = context;
        match self.fault {
            Fault::Error => return Err(TaskError::Degenerate { reason: "test" }),
            Fault::NanValue => rows.lower[0] = f64::NAN,
            Fault::InfiniteJacobian => rows.a[(0, 0)] = f64::INFINITY,
            Fault::HugeJacobian => rows.a[(0, 0)] = 1e300,
            _ => {}
        }
        Ok(())
    }
    fn kind(&self) -> ConstraintKind {
        self.inner.kind
    }
    fn name(&self) -> &str {
        "faulty rows"
    }
}

/// Per level: two tasks and one hard constraint (feasible at 0), on an
/// `n`-joint chain, with a velocity box at level 0.
#[derive(Debug, Clone)]
struct Problem {
    n: usize,
    tasks: Vec<[Faulty; 2]>,
    rows: Vec<FaultyRows>,
}

fn problem(seed: u64, n: usize, levels: usize) -> Problem {
    let mut rng = Lcg(seed);
    let task = |rng: &mut Lcg| {
        let m = 1 + (rng.range(0.0, 3.0) as usize);
        let error = (0..m).map(|_| rng.range(-1.0, 1.0)).collect();
        Faulty {
            inner: ConstantTask::new(error, common::random_matrix(rng, m, n)),
            fault: Fault::None,
        }
    };
    let tasks = (0..levels)
        .map(|_| [task(&mut rng), task(&mut rng)])
        .collect();
    let rows = (0..levels)
        .map(|_| FaultyRows {
            inner: ConstantRows {
                a: common::random_matrix(&mut rng, 2, n),
                lower: (0..2).map(|_| rng.range(-1.0, -0.05)).collect(),
                upper: (0..2).map(|_| rng.range(0.05, 1.0)).collect(),
                kind: ConstraintKind::Hard,
            },
            fault: Fault::None,
        })
        .collect();
    Problem { n, tasks, rows }
}

struct Solved {
    qdot: Vec<f64>,
    residuals: Vec<f64>,
    statuses: Vec<LevelStatus>,
    culprit: Option<String>,
}

/// Solves the first `levels` levels of `p`; `culprit` asks for the name of
/// the item that made level `culprit` fail.
fn solve(p: &Problem, levels: usize, settings: HqpSettings, culprit: usize) -> Solved {
    let model = Arc::new(common::serial_chain(p.n));
    let state = KinematicState::new(model);
    let mut b = Hqp::builder(state.model());
    b.constraint(
        0,
        ConstantRows {
            a: Mat::identity(p.n, p.n),
            lower: vec![-1.5; p.n],
            upper: vec![1.5; p.n],
            kind: ConstraintKind::Hard,
        },
    );
    for k in 0..levels {
        for t in &p.tasks[k] {
            b.task(k, t.clone());
        }
        b.constraint(k, p.rows[k].clone());
    }
    let mut hqp = b.build(settings).unwrap();
    let mut qdot = vec![f64::NAN; p.n];
    let info = hqp.solve(&state, DT, &mut qdot).unwrap();
    let residuals = info.iter().map(|l| l.residual).collect();
    let statuses = info.iter().map(|l| l.status).collect();
    Solved {
        qdot,
        residuals,
        statuses,
        culprit: hqp.culprit(culprit).map(str::to_owned),
    }
}

fn task_fault() -> impl Strategy<Value = Fault> {
    prop::sample::select(vec![
        Fault::Error,
        Fault::NanValue,
        Fault::InfiniteJacobian,
        Fault::NanGain,
        Fault::OverflowingRate,
        Fault::HugeJacobian,
    ])
}

fn constraint_fault() -> impl Strategy<Value = Fault> {
    prop::sample::select(vec![
        Fault::Error,
        Fault::NanValue,
        Fault::InfiniteJacobian,
        Fault::HugeJacobian,
    ])
}

fn settings(shortcut: bool, clarabel: bool, after: AfterFailure) -> HqpSettings {
    let s = HqpSettings::default()
        .with_active_set_shortcut(shortcut)
        .with_after_failure(after);
    if let Some(b) = common::clarabel_backend().filter(|_| clarabel) {
        s.with_backend(b)
    } else {
        s
    }
}

proptest! {
    #![proptest_config(common::config(64))]

    /// A random task or constraint at level k fails: the levels above have
    /// the residuals they have without levels >= k, `qdot` is finite,
    /// level k names the culprit, and the levels below are skipped (or, with
    /// `SolveLower`, solved in their own right).
    #[test]
    fn a_failing_item_costs_only_its_level_and_below(
        seed in any::<u64>(),
        n in prop::sample::select(vec![7usize, 12]),
        levels in 2usize..5,
        failing in 0usize..4,
        in_constraint in any::<bool>(),
        which in 0usize..2,
        tfault in task_fault(),
        cfault in constraint_fault(),
        shortcut in any::<bool>(),
        clarabel in prop::bool::weighted(0.2),
        solve_lower in any::<bool>(),
    ) {
        failing_item_case(FailingItem {
            seed, n, levels, failing, in_constraint, which, tfault, cfault, shortcut, clarabel,
            solve_lower,
        })?;
    }
}

/// One case of [`a_failing_item_costs_only_its_level_and_below`].
#[derive(Debug, Clone, Copy)]
struct FailingItem {
    seed: u64,
    n: usize,
    levels: usize,
    failing: usize,
    in_constraint: bool,
    which: usize,
    tfault: Fault,
    cfault: Fault,
    shortcut: bool,
    clarabel: bool,
    solve_lower: bool,
}

fn failing_item_case(c: FailingItem) -> Result<(), TestCaseError> {
    let FailingItem {
        seed,
        n,
        levels,
        failing,
        in_constraint,
        which,
        tfault,
        cfault,
        shortcut,
        clarabel,
        solve_lower,
    } = c;
    let k = failing % levels;
    let mut p = problem(seed, n, levels);
    let after = if solve_lower {
        AfterFailure::SolveLower
    } else {
        AfterFailure::SkipLower
    };
    let s = settings(shortcut, clarabel, after);
    // At level 0 the velocity box is constraint 0.
    let expected = if in_constraint {
        p.rows[k].fault = cfault;
        match cfault {
            Fault::Error => LevelFailure::Constraint {
                index: if k == 0 { 1 } else { 0 },
                cause: TaskError::Degenerate { reason: "test" },
            },
            _ => LevelFailure::InvalidConstraintRows {
                index: if k == 0 { 1 } else { 0 },
            },
        }
    } else {
        p.tasks[k][which].fault = tfault;
        match tfault {
            Fault::Error => LevelFailure::Task {
                index: which,
                cause: TaskError::BehindCamera { depth: -0.1 },
            },
            _ => LevelFailure::InvalidTaskOutput { index: which },
        }
    };
    let failed = solve(&p, levels, s, k);
    prop_assert!(
        failed.qdot.iter().all(|v| v.is_finite()),
        "{:?}",
        failed.qdot
    );
    prop_assert_eq!(failed.statuses[k], LevelStatus::Failed(expected));
    let name = if in_constraint {
        "faulty rows"
    } else {
        "faulty task"
    };
    prop_assert_eq!(failed.culprit.as_deref(), Some(name));
    for j in k + 1..levels {
        if solve_lower {
            // Solved, or failed on its own (an interior point may miss
            // an inherited row by more than the hard-row tolerance).
            prop_assert!(
                failed.statuses[j] != LevelStatus::Skipped
                    && failed.statuses[j] != LevelStatus::NotSolved,
                "level {j}: {:?}",
                failed.statuses[j]
            );
        } else {
            prop_assert_eq!(failed.statuses[j], LevelStatus::Skipped);
        }
    }
    if k > 0 {
        let above = solve(&p, k, s, 0);
        for i in 0..k {
            prop_assert!(failed.statuses[i].is_solved());
            let scale = 1.0 + above.residuals[i];
            prop_assert!(
                (failed.residuals[i] - above.residuals[i]).abs() <= 1e-9 * scale,
                "level {i}: residual {} with the failure, {} without the levels >= {k}",
                failed.residuals[i],
                above.residuals[i]
            );
        }
        if !solve_lower {
            // Nothing below the failure moved the robot.
            let d = failed
                .qdot
                .iter()
                .zip(&above.qdot)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let norm = above.qdot.iter().map(|v| v * v).sum::<f64>().sqrt();
            prop_assert!(d <= 1e-9 * (1.0 + norm), "qdot differs by {d:e}");
        }
    } else if !solve_lower {
        prop_assert!(failed.qdot.iter().all(|v| *v == 0.0), "{:?}", failed.qdot);
    }
    Ok(())
}

/// Found by a fresh `cargo test` (issue 22): the dense backend reported
/// `Failed(Backend)` at level 3 of this feasible problem (statuses
/// `[Optimal, Optimal, Failed(Backend), Skipped]`), whose failing item is at
/// level 4.
#[test]
fn regression_the_dense_backend_solved_a_feasible_level_it_called_failed() {
    failing_item_case(FailingItem {
        seed: 1218818166107242952,
        n: 12,
        levels: 4,
        failing: 3,
        in_constraint: false,
        which: 0,
        tfault: Fault::Error,
        cfault: Fault::Error,
        shortcut: false,
        clarabel: false,
        solve_lower: false,
    })
    .unwrap();
}

/// Found by a local run with `PROPTEST_RNG_SEED=777 PROPTEST_CASES=1000`
/// (2026-12-23): with Clarabel, the shortcut off and a task behind the
/// camera at level 2, level 1 (infeasible, relaxed) came out
/// `Failed(HardRowViolated)`: Clarabel's answer missed the velocity box by
/// 9.3e-9, past the hard-row tolerance, and level 2 was `Skipped` instead of
/// failing. It failed on b39a82f too. Fixed by solving such a level's QP
/// again with the exact fallback when an inexact backend's answer misses a
/// hard row.
#[test]
fn regression_clarabel_level_above_a_failing_task_is_not_lost() {
    failing_item_case(FailingItem {
        seed: 15551559327104787735,
        n: 7,
        levels: 3,
        failing: 2,
        in_constraint: false,
        which: 0,
        tfault: Fault::Error,
        cfault: Fault::Error,
        shortcut: false,
        clarabel: true,
        solve_lower: false,
    })
    .unwrap();
}

#[test]
fn tasks_and_constraints_with_zero_rows_are_inert() {
    let p = problem(3, 7, 1);
    let model = Arc::new(common::serial_chain(7));
    let state = KinematicState::new(model);
    let mut b = Hqp::builder(state.model());
    for t in &p.tasks[0] {
        b.task(0, t.clone());
    }
    b.constraint(
        0,
        ConstantRows {
            a: Mat::zeros(0, 7),
            lower: vec![],
            upper: vec![],
            kind: ConstraintKind::Hard,
        },
    );
    b.constraint(1, p.rows[0].clone());
    b.task(1, p.tasks[0][0].clone());
    // A level of one task with zero rows.
    b.task(2, ConstantTask::new(vec![], Mat::zeros(0, 7)));
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let mut qdot = vec![0.0; 7];
    let info = hqp.solve(&state, DT, &mut qdot).unwrap();
    assert!(info.iter().all(|l| l.status.is_solved()), "{info:?}");
    assert!(qdot.iter().all(|v| v.is_finite()));
    assert!(matches!(
        JointAccelerationLimit::new(&[]),
        Err(TaskError::InvalidParameter { .. })
    ));
}

#[test]
fn a_nan_gain_without_constraint_rows_fails_its_level_not_qdot() {
    // No constraint rows at all: the shortcut used to accept the NaN rate.
    let p = problem(5, 7, 2);
    let model = Arc::new(common::serial_chain(7));
    let state = KinematicState::new(model);
    for fault in [Fault::NanGain, Fault::OverflowingRate] {
        let mut b = Hqp::builder(state.model());
        b.task(0, p.tasks[0][0].clone());
        let mut bad = p.tasks[1][0].clone();
        bad.fault = fault;
        b.task(1, bad);
        let mut hqp = b.build(HqpSettings::default()).unwrap();
        let mut qdot = vec![0.0; 7];
        let info = hqp.solve(&state, DT, &mut qdot).unwrap();
        assert_eq!(info[0].status, LevelStatus::Optimal);
        assert_eq!(
            info[1].status,
            LevelStatus::Failed(LevelFailure::InvalidTaskOutput { index: 0 })
        );
        assert!(info[1].residual.is_nan());
        assert!(qdot.iter().all(|v| v.is_finite()), "{fault:?}: {qdot:?}");
        assert!(qdot.iter().any(|v| *v != 0.0), "level 0 still moves");
    }
}

#[test]
fn invalid_backend_settings_are_refused_at_build() {
    let p = problem(1, 7, 1);
    let build = |backend: BackendKind| {
        let mut b = Hqp::builder(&common::serial_chain(7));
        b.task(0, p.tasks[0][0].clone());
        b.build(HqpSettings::default().with_backend(backend))
    };
    let field = |r: Result<Hqp, SolveError>| match r {
        Err(SolveError::InvalidSettings { field, .. }) => field,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        field(build(BackendKind::DenseActiveSet(
            DenseQpSettings::default().with_feasibility_tolerance(-1.0)
        ))),
        "backend.feasibility_tolerance"
    );
    #[cfg(feature = "clarabel")]
    {
        use hqp::solver::ClarabelSettings;
        assert_eq!(
            field(build(BackendKind::Clarabel(
                ClarabelSettings::default().with_tolerance_gap(-1.0)
            ))),
            "backend.tolerance_gap"
        );
        assert_eq!(
            field(build(BackendKind::Clarabel(
                ClarabelSettings::default().with_max_iterations(0)
            ))),
            "backend.max_iterations"
        );
    }
    #[cfg(feature = "osqp")]
    assert_eq!(
        field(build(BackendKind::Osqp(
            hqp::solver::OsqpSettings::default().with_eps_abs(f64::NAN)
        ))),
        "backend.eps_abs"
    );
    let mut b = Hqp::builder(&common::serial_chain(7));
    b.task(0, p.tasks[0][0].clone());
    assert!(matches!(
        b.build(HqpSettings::default().with_hard_row_tolerance(-1.0)),
        Err(SolveError::InvalidSettings {
            field: "hard_row_tolerance",
            ..
        })
    ));
}

/// A task or constraint whose row count changes after `build`.
#[derive(Debug)]
struct Shifty {
    rows: Cell<usize>,
}

impl Task for Shifty {
    fn dim(&self) -> usize {
        self.rows.get()
    }
    fn evaluate(
        &mut self,
        _: &KinematicState,
        error: &mut [f64],
        _: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        error.fill(0.0);
        Ok(())
    }
    fn gain(&self) -> f64 {
        1.0
    }
    fn weight(&self) -> f64 {
        1.0
    }
    fn name(&self) -> &str {
        "shifty"
    }
}

impl Constraint for Shifty {
    fn dim(&self) -> usize {
        self.rows.get()
    }
    fn evaluate(
        &mut self,
        _: &ConstraintContext<'_>,
        _: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        Ok(())
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Hard
    }
    fn name(&self) -> &str {
        "shifty"
    }
}

#[test]
fn shape_changed_names_the_item_that_changed() {
    let p = problem(2, 7, 2);
    let model = Arc::new(common::serial_chain(7));
    let state = KinematicState::new(model);
    for kind in [ItemKind::Task, ItemKind::Constraint] {
        let mut b = Hqp::builder(state.model());
        for k in 0..2 {
            b.task(k, p.tasks[k][0].clone());
            b.constraint(k, p.rows[k].clone());
        }
        let (task, constraint) = match kind {
            ItemKind::Task => (Some(b.task(1, Shifty { rows: Cell::new(2) })), None),
            ItemKind::Constraint => (None, Some(b.constraint(1, Shifty { rows: Cell::new(2) }))),
        };
        let mut hqp = b.build(HqpSettings::default()).unwrap();
        let mut qdot = vec![0.0; 7];
        hqp.solve(&state, DT, &mut qdot).unwrap();
        match (task, constraint) {
            (Some(h), _) => hqp.task_mut(h).unwrap().rows.set(3),
            (_, Some(h)) => hqp.constraint_mut(h).unwrap().rows.set(3),
            _ => unreachable!(),
        }
        assert_eq!(
            hqp.solve(&state, DT, &mut qdot).unwrap_err(),
            SolveError::ShapeChanged {
                level: 1,
                item: kind,
                index: 1,
                expected: 2,
                actual: 3,
            }
        );
    }
}

/// The robust paper trial, with the marker replaced for 0.2 s by a point
/// behind the camera (the trocar): the image level fails with
/// `BehindCamera` on exactly those ticks, the posture level below it is
/// skipped, and the RCM level above it keeps the RCM error within the
/// bound of the normal run (0.001 mm, `tests/endoscope_trial.rs`).
#[cfg(feature = "trial")]
#[test]
fn a_marker_behind_the_camera_never_costs_the_rcm() {
    use hqp::trial;
    let scenario = trial::Scenario::load(trial::SCENARIO).unwrap();
    let dt = scenario.control.dt;
    let marker = scenario.marker(&scenario.targets[0]).unwrap();
    let mut q = scenario.q0.clone();
    let mut t =
        trial::Trial::new(scenario, trial::Formulation::Robust, Default::default()).unwrap();
    let behind = t.rig.trocar;
    let mut state = KinematicState::new(t.rig.model.clone());
    let mut qdot = vec![0.0; 6];
    let (mut failed_ticks, mut rcm_max) = (0, 0.0f64);
    for tick in 0..1500 {
        state.update(&q).unwrap();
        let hidden = (500..600).contains(&tick);
        let target = if hidden { behind } else { marker };
        t.control(&state, target, &mut qdot).unwrap();
        let info = t.hqp.info();
        assert!(
            info[0].status.is_solved(),
            "tick {tick}: {:?}",
            info[0].status
        );
        if hidden {
            assert!(
                matches!(
                    info[1].status,
                    LevelStatus::Failed(LevelFailure::Task {
                        index: 0,
                        cause: TaskError::BehindCamera { .. }
                    })
                ),
                "tick {tick}: {:?}",
                info[1].status
            );
            assert_eq!(info[2].status, LevelStatus::Skipped);
            failed_ticks += 1;
        } else {
            assert!(
                info[1].status.is_solved(),
                "tick {tick}: {:?}",
                info[1].status
            );
        }
        assert!(qdot.iter().all(|v| v.is_finite()));
        trial::euler(&mut q, &qdot, dt).unwrap();
        state.update(&q).unwrap();
        let g = t.rig.shaft.geometry(&state, &t.rig.trocar).unwrap();
        rcm_max = rcm_max.max(g.rcm_error.norm());
    }
    assert_eq!(failed_ticks, 100);
    assert!(rcm_max * 1e3 < 0.001, "RCM error max {} mm", rcm_max * 1e3);
}

#[test]
fn a_non_finite_previous_qdot_is_refused() {
    let p = problem(4, 7, 1);
    let mut b = Hqp::builder(&common::serial_chain(7));
    b.task(0, p.tasks[0][0].clone());
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let mut bad = [0.0; 7];
    bad[3] = f64::NAN;
    assert_eq!(
        hqp.reset_previous_qdot(&bad),
        Err(SolveError::NonFiniteInput {
            what: "previous qdot",
            index: 3
        })
    );
    assert_eq!(hqp.reset_previous_qdot(&[0.5; 7]), Ok(()));
}
