//! Issue 24's API frictions: an empty level is an error at build (levels
//! are indexed from 0), tasks and constraints switch on and off on a built
//! hierarchy without rebuilding or allocating (an off item gives exactly
//! the hierarchy without it), and tasks take their target from a state.

mod common;
mod counting_allocator;

use std::sync::Arc;

use faer::Mat;
use hqp::constraints::JointVelocityLimit;
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::Vector3;
use hqp::solver::{Hqp, HqpSettings, SolveError};
use hqp::tasks::{
    FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask, RelativeFramePoseTask,
    Task,
};

fn setup() -> (Arc<Model>, KinematicState) {
    let model = Arc::new(common::serial_chain(6));
    let mut state = KinematicState::new(model.clone());
    state.update(&[0.3, -0.5, 0.8, 0.2, -0.4, 0.6]).unwrap();
    (model, state)
}

#[test]
fn an_empty_level_is_an_error_at_build() {
    let (model, _) = setup();
    let tip = model.frame_id("l6").unwrap();
    let mut b = Hqp::builder(&model);
    // Level 1 used, level 0 left empty (the "levels start at 1" slip).
    b.task(
        1,
        FramePositionTask::new(tip, Vector3::new(0.1, 0.0, 0.5)).unwrap(),
    );
    assert!(matches!(
        b.build(HqpSettings::default()),
        Err(SolveError::EmptyLevel { level: 0 })
    ));
    // A level with only constraints is not empty.
    let mut b = Hqp::builder(&model);
    b.constraint(0, JointVelocityLimit::from_model(&model).unwrap());
    b.task(
        1,
        FramePositionTask::new(tip, Vector3::new(0.1, 0.0, 0.5)).unwrap(),
    );
    assert!(b.build(HqpSettings::default()).is_ok());
}

/// Level 0: the tip's position and (weight 1) the l3 frame's position,
/// which conflict; velocity limits; level 1: a posture.
fn hierarchy(model: &Arc<Model>, with_l3: bool, with_limits: bool) -> Hqp {
    let tip = model.frame_id("l6").unwrap();
    let l3 = model.frame_id("l3").unwrap();
    let mut b = Hqp::builder(model);
    b.task(
        0,
        FramePositionTask::new(tip, Vector3::new(0.2, 0.1, 0.4)).unwrap(),
    );
    if with_l3 {
        b.task(
            0,
            FramePositionTask::new(l3, Vector3::new(-0.1, 0.2, 0.2)).unwrap(),
        );
    }
    if with_limits {
        b.constraint(
            0,
            JointVelocityLimit::from_model(model)
                .unwrap()
                .scaled(0.05)
                .unwrap(),
        );
    }
    b.task(1, PostureTask::new(&[0.0; 6]).unwrap());
    b.build(HqpSettings::default()).unwrap()
}

#[test]
fn an_item_switched_off_gives_the_hierarchy_without_it() {
    let (model, state) = setup();
    let tip = model.frame_id("l6").unwrap();
    let l3 = model.frame_id("l3").unwrap();
    // The full hierarchy, with handles.
    let mut b = Hqp::builder(&model);
    b.task(
        0,
        FramePositionTask::new(tip, Vector3::new(0.2, 0.1, 0.4)).unwrap(),
    );
    let second = b.task(
        0,
        FramePositionTask::new(l3, Vector3::new(-0.1, 0.2, 0.2)).unwrap(),
    );
    let limits = b.constraint(
        0,
        JointVelocityLimit::from_model(&model)
            .unwrap()
            .scaled(0.05)
            .unwrap(),
    );
    b.task(1, PostureTask::new(&[0.0; 6]).unwrap());
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let solve = |h: &mut Hqp| {
        let mut v = [0.0; 6];
        h.solve(&state, 0.002, &mut v).unwrap();
        v
    };
    // To rounding: the off task's zero rows stay in its level's
    // factorisation, and the hierarchy carries the previous tick's working
    // sets, which a fresh one does not.
    let same = |a: [f64; 6], b: [f64; 6]| {
        assert!(
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-12),
            "{a:?} vs {b:?}"
        )
    };
    let full = solve(&mut hqp);
    assert_eq!(full, solve(&mut hierarchy(&model, true, true)));
    // Each switch, and both, against the hierarchy built without the item;
    // switching and solving allocate nothing.
    let (n, v) = counting_allocator::count(|| {
        hqp.set_task_enabled(second, false).unwrap();
        solve(&mut hqp)
    });
    assert_eq!(n, 0, "{n} allocations to switch a task and solve");
    same(v, solve(&mut hierarchy(&model, false, true)));
    let (n, _) = counting_allocator::count(|| {
        hqp.set_constraint_enabled(limits, false).unwrap();
        solve(&mut hqp)
    });
    assert_eq!(n, 0, "{n} allocations to switch a constraint and solve");
    assert!(!hqp.task_enabled(second).unwrap() && !hqp.constraint_enabled(limits).unwrap());
    same(solve(&mut hqp), solve(&mut hierarchy(&model, false, false)));
    hqp.set_task_enabled(second, true).unwrap();
    same(solve(&mut hqp), solve(&mut hierarchy(&model, true, false)));
    hqp.set_constraint_enabled(limits, true).unwrap();
    same(solve(&mut hqp), full);
    // The switches did something: without the limits, and without the
    // second task, the step is another.
    let far = |a: [f64; 6], b: [f64; 6]| a.iter().zip(&b).any(|(x, y)| (x - y).abs() > 1e-3);
    assert!(far(full, solve(&mut hierarchy(&model, true, false))));
    assert!(far(
        solve(&mut hierarchy(&model, false, false)),
        solve(&mut hierarchy(&model, true, false))
    ));
    // A handle of another hierarchy is refused.
    let mut other = Hqp::builder(&model);
    let foreign = other.task(0, PostureTask::new(&[0.0; 6]).unwrap());
    assert!(matches!(
        hqp.set_task_enabled(foreign, false),
        Err(SolveError::UnknownHandle { .. })
    ));
}

fn error_of(task: &mut dyn Task, model: &Arc<Model>, state: &KinematicState) -> Vec<f64> {
    task.prepare(model).unwrap();
    let mut e = vec![f64::NAN; task.dim()];
    let mut j = Mat::zeros(task.dim(), model.nv());
    task.evaluate(state, &mut e, j.as_mut()).unwrap();
    e
}

#[test]
fn targets_taken_from_a_state_hold_the_robot_where_it_is() {
    let (model, state) = setup();
    let (tip, l3) = (model.frame_id("l6").unwrap(), model.frame_id("l3").unwrap());
    let zero = |e: Vec<f64>| e.iter().all(|v| v.abs() < 1e-12);
    let mut p = FramePositionTask::new(tip, Vector3::zeros())
        .unwrap()
        .with_point(Vector3::new(0.0, 0.05, 0.0))
        .unwrap();
    assert!(!zero(error_of(&mut p, &model, &state)));
    p.set_target_from(&state).unwrap();
    assert!(zero(error_of(&mut p, &model, &state)));
    let mut o = FrameOrientationTask::new(tip, Default::default()).unwrap();
    o.set_target_from(&state).unwrap();
    assert!(zero(error_of(&mut o, &model, &state)));
    let mut pose = FramePoseTask::new(tip, Default::default()).unwrap();
    pose.set_target_from(&state).unwrap();
    assert!(zero(error_of(&mut pose, &model, &state)));
    let mut rel = RelativeFramePoseTask::new(tip, l3, Default::default()).unwrap();
    rel.set_target_from(&state).unwrap();
    assert!(zero(error_of(&mut rel, &model, &state)));
    let mut posture = PostureTask::new(&[0.0; 6]).unwrap();
    posture.set_target_from(&state).unwrap();
    assert!(zero(error_of(&mut posture, &model, &state)));
    // A state of a model of another size.
    let small = Arc::new(common::serial_chain(3));
    let mut other = KinematicState::new(small);
    other.update(&[0.0; 3]).unwrap();
    assert!(posture.set_target_from(&other).is_err());
}

/// After `reset_warm_start`, a solve answers as a freshly built hierarchy
/// does, to the bit, whatever the ticks before (here with velocity limits
/// at their bounds, so the working sets the ticks leave behind are not
/// empty).
#[test]
fn a_reset_hierarchy_answers_as_a_new_one() {
    let (model, state) = setup();
    let mut fresh = hierarchy(&model, true, true);
    let mut first = vec![0.0; 6];
    fresh.solve(&state, 0.01, &mut first).unwrap();
    assert!(fresh.info().iter().any(|i| i.active_count() > 0));

    let mut used = hierarchy(&model, true, true);
    let mut moving = state.clone();
    let (mut q, mut next, mut v) = (state.q().to_vec(), vec![0.0; 6], vec![0.0; 6]);
    for _ in 0..40 {
        moving.update(&q).unwrap();
        used.solve(&moving, 0.01, &mut v).unwrap();
        model.integrate(&q, &v, 0.01, &mut next).unwrap();
        std::mem::swap(&mut q, &mut next);
    }
    let mut again = vec![0.0; 6];
    used.solve(&state, 0.01, &mut again).unwrap();
    used.reset_warm_start();
    used.solve(&state, 0.01, &mut again).unwrap();
    assert_eq!(again, first);
}
