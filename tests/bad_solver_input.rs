//! Bad input to the solver's API (issue 25's solver family): absurd level
//! indices are a typed error at `build` (never a panic or an allocation of a
//! billion levels), and a constraint that claims joint bounds but whose
//! rows are not the identity fails its level with a named status instead of
//! silently missing its own rows.

mod common;
mod counting_allocator;

use std::sync::Arc;

use hqp::constraints::{
    Constraint, ConstraintContext, ConstraintKind, ConstraintRows, JointBounds,
};
use hqp::model::KinematicState;
use hqp::solver::{HqpBuilder, HqpSettings, ItemKind, LevelFailure, LevelStatus, SolveError};
use hqp::tasks::{PostureTask, TaskError};

/// A velocity box `|qdot_i| <= 1` that says it is joint bounds, with
/// `scale` on its diagonal and `coupling` off it (1 and 0 are honest).
#[derive(Debug)]
struct ScaledBox {
    n: usize,
    scale: f64,
    /// Written at row 0, column 1 (an entry off the diagonal).
    coupling: f64,
    /// Whether it says its rows are joint bounds (`false`: general rows).
    claims_bounds: bool,
    /// Calls whose `A` was handed over with an entry that is not `+0`
    /// (`ConstraintRows` promises it zeroed).
    dirty: usize,
}

impl ScaledBox {
    fn new(n: usize, scale: f64, coupling: f64) -> Self {
        Self {
            n,
            scale,
            coupling,
            claims_bounds: true,
            dirty: 0,
        }
    }
}

impl Constraint for ScaledBox {
    fn dim(&self) -> usize {
        self.n
    }
    fn evaluate(
        &mut self,
        _: &ConstraintContext<'_>,
        rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        let ConstraintRows {
            mut a,
            lower,
            upper,
        } = rows;
        let zeroed = (0..a.ncols()).all(|j| (0..a.nrows()).all(|i| a[(i, j)].to_bits() == 0));
        self.dirty += usize::from(!zeroed);
        if self.scale.is_infinite() {
            // A failing tick that wrote before it failed.
            a[(0, 0)] = 1.0;
            a[(1, 0)] = 3.0;
            return Err(TaskError::Degenerate {
                reason: "failing on purpose",
            });
        }
        for i in 0..self.n {
            a[(i, i)] = self.scale;
            lower[i] = -1.0;
            upper[i] = 1.0;
        }
        // (Written only when it is not +0: an honest constraint leaves
        // the zeros it was handed alone.)
        if self.coupling.to_bits() != 0 {
            a[(0, 1)] = self.coupling;
        }
        Ok(())
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Hard
    }
    fn joint_bounds(&self) -> Option<JointBounds> {
        self.claims_bounds.then_some(JointBounds::Velocity)
    }
    fn name(&self) -> &str {
        "scaled box"
    }
}

/// A posture far away, so that the box binds.
fn far_posture(n: usize) -> PostureTask {
    PostureTask::new(&vec![2.0; n])
        .unwrap()
        .with_gain(100.0)
        .unwrap()
}

fn chain(n: usize) -> Arc<hqp::model::Model> {
    Arc::new(common::serial_chain(n))
}

#[test]
fn a_task_at_level_usize_max_is_an_error_at_build_not_a_panic() {
    let model = chain(3);
    let mut b = HqpBuilder::new(&model);
    b.task(0, far_posture(3));
    let handle = b.task(usize::MAX, far_posture(3));
    assert_eq!(handle.level(), usize::MAX);
    let err = b.build(HqpSettings::default()).unwrap_err();
    assert_eq!(
        err,
        SolveError::LevelOutOfRange {
            level: usize::MAX,
            item: ItemKind::Task,
            max: HqpBuilder::MAX_LEVELS - 1
        }
    );
    assert!(err.to_string().contains("levels are 0 to 255"), "{err}");
}

#[test]
fn a_level_of_1e9_is_an_error_without_allocating_a_billion_levels() {
    let model = chain(3);
    let mut b = HqpBuilder::new(&model);
    let (n, ()) = counting_allocator::count(|| {
        b.task(1_000_000_000, far_posture(3));
    });
    // Boxing the task is the only allocation.
    assert!(n <= 2, "{n} allocations for one out-of-range task");
    assert!(matches!(
        b.build(HqpSettings::default()),
        Err(SolveError::LevelOutOfRange {
            level: 1_000_000_000,
            ..
        })
    ));
}

#[test]
fn a_constraint_at_an_absurd_level_is_an_error_at_build() {
    let model = chain(3);
    let mut b = HqpBuilder::new(&model);
    b.task(0, far_posture(3));
    b.constraint(HqpBuilder::MAX_LEVELS, ScaledBox::new(3, 1.0, 0.0));
    assert!(matches!(
        b.build(HqpSettings::default()),
        Err(SolveError::LevelOutOfRange {
            item: ItemKind::Constraint,
            ..
        })
    ));
}

#[test]
fn the_last_allowed_level_builds_and_solves() {
    let model = chain(3);
    let mut b = HqpBuilder::new(&model);
    // Every level holds a task (an empty level is an error of its own).
    for level in 0..HqpBuilder::MAX_LEVELS {
        b.task(level, far_posture(3));
    }
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    assert_eq!(hqp.level_count(), HqpBuilder::MAX_LEVELS);
    let state = KinematicState::new(model);
    let mut qdot = vec![0.0; 3];
    let info = hqp.solve(&state, 0.01, &mut qdot).unwrap();
    assert!(info.iter().all(|l| l.status.is_solved()));
    assert!(qdot.iter().all(|v| *v > 1.0), "{qdot:?}");
}

#[test]
fn joint_bounds_whose_rows_are_not_the_identity_fail_their_level() {
    let model = chain(3);
    let state = KinematicState::new(model.clone());
    // (scale, coupling, honest): an entry off the diagonal, however small,
    // is not a joint bound (1 + 1e-18 rounds to 1: a row-norm test would
    // let it through); a signed zero is a zero.
    for (scale, coupling, honest) in [
        (1.0, 0.0, true),
        (1.0, -0.0, true),
        (2.0, 0.0, false),
        (0.0, 0.0, false),
        (-1.0, 0.0, false),
        (1.0, 1e-9, false),
        (1.0, 1e-300, false),
        (1.0, f64::NAN, false),
    ] {
        let mut b = HqpBuilder::new(&model);
        b.constraint(0, ScaledBox::new(3, scale, coupling));
        b.task(0, far_posture(3));
        let mut hqp = b.build(HqpSettings::default()).unwrap();
        let mut qdot = vec![f64::NAN; 3];
        let status = hqp.solve(&state, 0.01, &mut qdot).unwrap()[0].status;
        assert!(
            qdot.iter().all(|v| v.is_finite()),
            "scale {scale}, coupling {coupling:e}: {qdot:?}"
        );
        if honest {
            assert_eq!(status, LevelStatus::Optimal);
            // The box binds: every joint at its bound.
            assert!(qdot.iter().all(|v| (v - 1.0).abs() < 1e-9), "{qdot:?}");
        } else {
            // Solved as a box on qdot_i, A = 2I would let qdot reach 1 where
            // its own row says 0.5: refused, and named.
            assert_eq!(
                status,
                LevelStatus::Failed(LevelFailure::InvalidConstraintRows { index: 0 }),
                "scale {scale}, coupling {coupling:e}"
            );
            assert_eq!(hqp.culprit(0), Some("scaled box"));
        }
    }
}

/// `ConstraintRows` hands `A` over zeroed on every call, whatever the tick
/// before left in it: honest rows, rows refused (an entry off the diagonal,
/// a wrong diagonal, a NaN), an error after writing, a tick switched off.
/// For joint-bound rows and for general ones (the solver keeps the two
/// differently: a joint-bound block is only cleared where it was checked).
#[test]
fn every_constraint_call_gets_a_zeroed_row_block() {
    let model = chain(3);
    let state = KinematicState::new(model.clone());
    for claims_bounds in [true, false] {
        let mut b = HqpBuilder::new(&model);
        let mut general = ScaledBox::new(3, 1.0, 0.0);
        general.claims_bounds = claims_bounds;
        let handle = b.constraint(0, general);
        b.task(0, far_posture(3));
        let mut hqp = b.build(HqpSettings::default()).unwrap();
        let mut calls = 0;
        for (scale, coupling, on) in [
            (1.0, 0.0, true),
            (1.0, 0.5, true),
            (1.0, 0.0, true),
            (1.0, 0.0, true),
            (2.0, 0.0, true),
            (1.0, f64::NAN, true),
            (f64::INFINITY, 0.0, true),
            (1.0, 0.0, true),
            (1.0, 0.7, false),
            (1.0, 0.0, true),
            (1.0, 1e-300, true),
            (1.0, 0.0, true),
        ] {
            hqp.set_constraint_enabled(handle, on).unwrap();
            let c = hqp.constraint_mut(handle).unwrap();
            (c.scale, c.coupling) = (scale, coupling);
            let mut qdot = vec![0.0; 3];
            hqp.solve(&state, 0.01, &mut qdot).unwrap();
            calls += usize::from(on);
        }
        let c = hqp.constraint_mut(handle).unwrap();
        assert_eq!(
            c.dirty, 0,
            "joint bounds {claims_bounds}: {} of {calls} calls got a dirty A",
            c.dirty
        );
    }
}

/// Joint-bound blocks are not rewritten from zero each tick (only their
/// diagonal is cleared): a tick whose rows were refused must leave nothing
/// behind, so the honest tick after it solves as a plain box again, and a
/// refused tick is refused whatever the tick before it held.
#[test]
fn a_refused_joint_bound_tick_leaves_nothing_for_the_next() {
    let model = chain(3);
    let state = KinematicState::new(model.clone());
    let mut b = HqpBuilder::new(&model);
    let handle = b.constraint(0, ScaledBox::new(3, 1.0, 0.0));
    b.task(0, far_posture(3));
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let honest = (1.0, 0.0);
    for (tick, (scale, coupling)) in [
        honest,
        (1.0, 0.5),
        honest,
        (2.0, 0.0),
        honest,
        (1.0, f64::NAN),
        honest,
        (1.0, 1e-300),
        (1.0, 1e-300),
        honest,
        honest,
    ]
    .into_iter()
    .enumerate()
    {
        let c = hqp.constraint_mut(handle).unwrap();
        (c.scale, c.coupling) = (scale, coupling);
        let mut qdot = vec![f64::NAN; 3];
        let status = hqp.solve(&state, 0.01, &mut qdot).unwrap()[0].status;
        if (scale, coupling) == honest {
            assert_eq!(status, LevelStatus::Optimal, "tick {tick}");
            assert!(
                qdot.iter().all(|v| (v - 1.0).abs() < 1e-9),
                "tick {tick}: {qdot:?}"
            );
        } else {
            assert_eq!(
                status,
                LevelStatus::Failed(LevelFailure::InvalidConstraintRows { index: 0 }),
                "tick {tick}"
            );
        }
    }
}
