//! In closed loop, a pose task's error decays as `e(0) exp(-gain t)` row by
//! row, with the position rows at the position gain and the orientation rows
//! at the orientation gain: the error is the exact log, its Jacobian the
//! exact derivative, so nothing but the Euler step (O(dt)) separates the
//! loop from the exponential. For `FramePoseTask` on the VS050 in both error
//! axes, and `RelativeFramePoseTask` between the two arms of the dual cell.

mod common;

use std::sync::Arc;

use hqp::prelude::*;

const DT: f64 = 1e-3;
const POSITION_GAIN: f64 = 4.0;
const ORIENTATION_GAIN: f64 = 2.0;

/// Runs `hqp` for `seconds` from `q` and returns the task's error at the
/// start and at the end.
fn run<T: Task>(
    model: &Arc<Model>,
    hqp: &mut Hqp,
    handle: TaskHandle<T>,
    mut q: Vec<f64>,
    seconds: f64,
) -> ([f64; 6], [f64; 6]) {
    let mut state = KinematicState::new(model.clone());
    let (mut v, mut next) = (vec![0.0; model.nv()], vec![0.0; model.nq()]);
    let mut first = None;
    let ticks = (seconds / DT).round() as usize;
    for _ in 0..=ticks {
        state.update(&q).unwrap();
        let info = hqp.solve(&state, DT, &mut v).unwrap();
        assert!(info.iter().all(|l| l.status == LevelStatus::Optimal));
        let e: [f64; 6] = hqp.task_error(handle).unwrap().try_into().unwrap();
        first.get_or_insert(e);
        model.integrate(&q, &v, DT, &mut next).unwrap();
        std::mem::swap(&mut q, &mut next);
    }
    let e: [f64; 6] = hqp.task_error(handle).unwrap().try_into().unwrap();
    (first.unwrap(), e)
}

/// Every row followed its own exponential: within 1% of the largest initial
/// error of its group (position or orientation), plus rounding.
fn assert_exponential(start: &[f64; 6], end: &[f64; 6], seconds: f64, what: &str) {
    for (group, gain) in [(0..3, POSITION_GAIN), (3..6, ORIENTATION_GAIN)] {
        let scale = group.clone().map(|r| start[r].abs()).fold(0.0, f64::max);
        assert!(
            scale > 1e-3,
            "{what}: the start must be away from the target"
        );
        let decay = (-gain * seconds).exp();
        for r in group {
            let expected = start[r] * decay;
            assert!(
                (end[r] - expected).abs() <= 0.01 * scale + 1e-9,
                "{what}, row {r}: {} after {seconds} s, expected {expected} (from {})",
                end[r],
                start[r]
            );
        }
    }
}

#[test]
fn frame_pose_task_converges_at_its_two_gains_in_both_axes() {
    let model = Arc::new(common::vs050());
    let flange = model.frame_id("flange").unwrap();
    let start = common::Q0.to_vec();
    let goal: Vec<f64> = start
        .iter()
        .zip([0.2, -0.15, 0.1, 0.3, -0.2, 0.25])
        .map(|(q, d)| q + d)
        .collect();
    let mut state = KinematicState::new(model.clone());
    state.update(&goal).unwrap();
    let target = *state.frame_pose(flange).unwrap();
    for axes in [PoseAxes::Target, PoseAxes::Reference] {
        let task = FramePoseTask::new(flange, target)
            .unwrap()
            .with_axes(axes)
            .with_gain(POSITION_GAIN)
            .unwrap()
            .with_orientation_gain(ORIENTATION_GAIN)
            .unwrap();
        let mut b = Hqp::builder(&model);
        let h = b.task(0, task);
        let mut hqp = b.build(HqpSettings::default()).unwrap();
        for seconds in [0.25, 0.6] {
            let (e0, e) = run(&model, &mut hqp, h, start.clone(), seconds);
            assert_exponential(&e0, &e, seconds, &format!("pose {axes:?}"));
        }
        // And it gets there.
        let (_, e) = run(&model, &mut hqp, h, start.clone(), 12.0);
        assert!(e.iter().all(|v| v.abs() < 1e-8), "{e:?}");
    }
}

#[test]
fn relative_pose_task_converges_at_its_two_gains() {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/data/dual_vs050_cell.urdf");
    let model = Arc::new(Model::from_urdf_file(urdf).unwrap());
    let (a, b_flange) = (
        model.frame_id("a_flange").unwrap(),
        model.frame_id("b_flange").unwrap(),
    );
    let mut start = vec![0.0; model.nq()];
    for (name, value) in [
        ("a_joint_2", 0.5),
        ("a_joint_3", 1.3),
        ("b_joint_2", 0.4),
        ("b_joint_3", 1.4),
    ] {
        start[model.joint(name).unwrap().q_range().start] = value;
    }
    let mut goal = start.clone();
    for (name, d) in [
        ("a_joint_1", 0.2),
        ("a_joint_5", -0.3),
        ("b_joint_4", 0.3),
        ("b_joint_6", 0.4),
    ] {
        goal[model.joint(name).unwrap().q_range().start] += d;
    }
    let mut state = KinematicState::new(model.clone());
    state.update(&goal).unwrap();
    let target = state.relative_pose(a, b_flange).unwrap();
    let task = RelativeFramePoseTask::new(a, b_flange, target)
        .unwrap()
        .with_gain(POSITION_GAIN)
        .unwrap()
        .with_orientation_gain(ORIENTATION_GAIN)
        .unwrap();
    let mut b = Hqp::builder(&model);
    let h = b.task(0, task);
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let seconds = 0.5;
    let (e0, e) = run(&model, &mut hqp, h, start, seconds);
    assert_exponential(&e0, &e, seconds, "relative pose");
}
