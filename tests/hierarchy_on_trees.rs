//! The hierarchy's promises hold on kinematic trees with a floating base and
//! mimic joints, where `q` and `v` differ in length: a lower level never
//! changes a higher level's residual, and the hard joint limits hold (every
//! one-entry joint within its velocity limit, `integrate(q, v, dt)` within its
//! position limits), tick after tick in closed loop.

mod common;

use std::sync::Arc;

use common::Lcg;
use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
use hqp::model::{FrameId, KinematicState, Model, RootJoint, UrdfOptions};
use hqp::solver::{Hqp, HqpSettings, LevelStatus};
use hqp::tasks::{FramePositionTask, PostureTask};
use nalgebra::Vector3;
use proptest::prelude::*;

const DT: f64 = 0.01;

struct Scene {
    model: Arc<Model>,
    a: FrameId,
    b: FrameId,
    target_a: Vector3<f64>,
    target_b: Vector3<f64>,
    q: Vec<f64>,
}

fn scene(seed: u64, links: usize, root: usize) -> Scene {
    let root = [RootJoint::Fixed, RootJoint::FreeFlyer, RootJoint::Planar][root];
    let xml = common::random_tree_urdf(seed, links);
    let model = Arc::new(
        Model::from_urdf_str_with_options(&xml, &UrdfOptions::new().with_root_joint(root)).unwrap(),
    );
    let mut rng = Lcg(seed ^ 0x1234);
    let q = common::random_configuration(&model, &mut rng);
    let mut state = KinematicState::new(model.clone());
    state.update(&q).unwrap();
    let last = model.frame_count() - 1;
    let a = model
        .frame_id(model.frame_names().nth(last).unwrap())
        .unwrap();
    let b = model
        .frame_id(model.frame_names().nth(last / 2).unwrap())
        .unwrap();
    let offset = |rng: &mut Lcg| {
        Vector3::new(
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
        )
    };
    let target_a = state.frame_pose(a).unwrap().translation.vector + offset(&mut rng);
    let target_b = state.frame_pose(b).unwrap().translation.vector + offset(&mut rng);
    Scene {
        model,
        a,
        b,
        target_a,
        target_b,
        q,
    }
}

fn hierarchy(s: &Scene, levels: usize) -> Hqp {
    let mut b = Hqp::builder(&s.model);
    b.task(
        0,
        FramePositionTask::new(s.a, s.target_a)
            .unwrap()
            .with_gain(5.0)
            .unwrap(),
    );
    b.constraint(0, JointVelocityLimit::from_model(&s.model).unwrap());
    b.constraint(0, JointPositionLimit::from_model(&s.model));
    if levels > 1 {
        b.task(
            1,
            FramePositionTask::new(s.b, s.target_b)
                .unwrap()
                .with_gain(5.0)
                .unwrap(),
        );
    }
    if levels > 2 {
        b.task(2, PostureTask::new(&s.model.neutral()).unwrap());
    }
    b.build(HqpSettings::default()).unwrap()
}

fn kept(status: &LevelStatus) -> bool {
    matches!(
        status,
        LevelStatus::Optimal | LevelStatus::ReducedAccuracy | LevelStatus::Recovering
    )
}

proptest! {
    #![proptest_config(common::config(32))]

    #[test]
    fn lower_levels_never_change_a_higher_residual(seed in any::<u64>(), links in 4usize..14, root in 0usize..3) {
        let s = scene(seed, links, root);
        let mut state = KinematicState::new(s.model.clone());
        state.update(&s.q).unwrap();
        let mut v = vec![0.0; s.model.nv()];
        let mut alone = hierarchy(&s, 1);
        let r0 = alone.solve(&state, DT, &mut v).unwrap()[0].residual;
        for levels in [2, 3] {
            let mut full = hierarchy(&s, levels);
            let info = full.solve(&state, DT, &mut v).unwrap();
            prop_assert!(kept(&info[0].status), "{:?}", info[0].status);
            prop_assert!((info[0].residual - r0).abs() <= 1e-6 * (1.0 + r0),
                "level 0 residual {} alone, {} with {levels} levels", r0, info[0].residual);
        }
    }

    #[test]
    fn joint_limits_hold_in_closed_loop(seed in any::<u64>(), links in 4usize..14, root in 0usize..3) {
        let s = scene(seed, links, root);
        let model = &s.model;
        let (lower, upper, v_max) = (model.lower_limits(), model.upper_limits(), model.velocity_limits());
        let q_of_v = model.q_index_of_v();
        let mut hqp = hierarchy(&s, 3);
        let mut state = KinematicState::new(model.clone());
        let (mut q, mut next) = (s.q.clone(), vec![0.0; model.nq()]);
        let mut v = vec![0.0; model.nv()];
        for tick in 0..40 {
            state.update(&q).unwrap();
            let info = hqp.solve(&state, DT, &mut v).unwrap();
            prop_assert!(kept(&info[0].status), "tick {tick}: {:?}", info[0].status);
            model.integrate(&q, &v, DT, &mut next).unwrap();
            for i in 0..model.nv() {
                prop_assert!(v[i].abs() <= v_max[i] * (1.0 + 1e-9) + 1e-9, "tick {tick}: v[{i}] = {}", v[i]);
                if let Some(k) = q_of_v[i] {
                    prop_assert!(next[k] >= lower[i] - 1e-9 && next[k] <= upper[i] + 1e-9,
                        "tick {tick}: q[{k}] = {} outside [{}, {}]", next[k], lower[i], upper[i]);
                }
            }
            // Mimic followers stay within their own limits too: they bound
            // their leaders (issue 25).
            for j in model.joints() {
                if let Some(m) = j.mimic {
                    let value = m.multiplier * next[j.q_range().start] + m.offset;
                    prop_assert!(value >= j.lower - 1e-9 && value <= j.upper + 1e-9,
                        "tick {tick}: follower {} at {value} outside [{}, {}]", j.name, j.lower, j.upper);
                }
            }
            std::mem::swap(&mut q, &mut next);
        }
    }
}
