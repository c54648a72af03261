//! The per-tick path allocates nothing after set-up: counted with a global
//! allocator that tallies every allocation made by the current thread.

mod common;
mod counting_allocator;

use std::sync::Arc;

use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState};
use nalgebra::Vector3;

fn allocations_in(f: impl FnOnce()) -> usize {
    counting_allocator::count(f).0
}

#[test]
fn counter_sees_allocations() {
    // The counter itself works: a Vec allocates.
    let n = allocations_in(|| drop(std::hint::black_box(vec![1u8; 16])));
    assert_eq!(n, 1);
}

#[test]
fn kinematics_update_and_queries_do_not_allocate() {
    let model = Arc::new(common::vs050());
    let flange = model.frame_id("flange").unwrap();
    let mut state = KinematicState::new(model.clone());
    let mut j6 = Mat::<f64>::zeros(6, 6);
    let mut j3 = Mat::<f64>::zeros(3, 6);
    let point = Vector3::new(0.0, 0.0, 0.3);
    let n = allocations_in(|| {
        for k in 0..100 {
            let t = k as f64 * 0.01;
            state.update(&[t, -t, 0.5 * t, 0.2, -0.3, t]).unwrap();
            let _ = std::hint::black_box(state.frame_pose(flange).unwrap());
            state
                .frame_jacobian_into(flange, JacobianFrame::WorldAligned, j6.as_mut())
                .unwrap();
            state
                .frame_jacobian_into(flange, JacobianFrame::Local, j6.as_mut())
                .unwrap();
            state
                .point_jacobian_into(flange, &point, j3.as_mut())
                .unwrap();
            // The hot-path errors do not allocate either.
            assert!(state.update(&[0.0; 5]).is_err());
        }
    });
    assert_eq!(n, 0, "{n} heap allocations on the per-tick kinematics path");
}

/// The 3-level VS050 hierarchy: flange position, orientation, posture, with
/// position and velocity limits at level 0 and acceleration limits at
/// level 1; and 200 ticks of it retargeted each tick, with one tick before
/// the count (the set-up of backends that build a level's problem when they
/// first see it).
fn count_hierarchy_ticks(settings: hqp::solver::HqpSettings) -> usize {
    use hqp::constraints::{JointAccelerationLimit, JointPositionLimit, JointVelocityLimit};
    use hqp::nalgebra::UnitQuaternion;
    use hqp::solver::Hqp;
    use hqp::tasks::{FrameOrientationTask, FramePositionTask, PostureTask};

    let model = Arc::new(common::vs050());
    let flange = model.frame_id("flange").unwrap();
    let q0 = [0.0, 0.457, 1.375, 0.0, 0.611, -1.571];
    let mut b = Hqp::builder(&model);
    let pos = b.task(
        0,
        FramePositionTask::new(flange, Vector3::new(0.45, 0.1, 0.4)).unwrap(),
    );
    b.task(
        1,
        FrameOrientationTask::new(flange, UnitQuaternion::identity()).unwrap(),
    );
    b.task(2, PostureTask::new(&q0).unwrap());
    b.constraint(0, JointPositionLimit::from_model(&model));
    b.constraint(
        0,
        JointVelocityLimit::from_model(&model).expect("velocity limits"),
    );
    b.constraint(1, JointAccelerationLimit::new(&[50.0; 6]).unwrap());
    let mut hqp = b.build(settings).unwrap();
    let mut state = KinematicState::new(model.clone());
    let mut q = q0.to_vec();
    let mut qdot = vec![0.0; 6];
    let mut tick = |k: usize| {
        hqp.task_mut(pos)
            .unwrap()
            .set_target(Vector3::new(0.45, 0.1 + 1e-4 * k as f64, 0.4))
            .unwrap();
        state.update(&q).unwrap();
        let info = hqp.solve(&state, 0.002, &mut qdot).unwrap();
        assert!(info.iter().all(|l| l.status.is_solved()), "{info:?}");
        for (qi, vi) in q.iter_mut().zip(&qdot) {
            *qi += vi * 0.002;
        }
    };
    tick(0);
    allocations_in(|| (1..=200).for_each(&mut tick))
}

#[test]
fn full_hierarchy_tick_does_not_allocate() {
    let n = count_hierarchy_ticks(hqp::solver::HqpSettings::default());
    assert_eq!(
        n, 0,
        "{n} heap allocations in 200 ticks of a 3-level hierarchy"
    );
}

/// With OSQP, the Rust side of a tick does not allocate either (OSQP's C
/// side uses `malloc` directly, which this allocator does not see).
#[cfg(feature = "osqp")]
#[test]
fn full_hierarchy_tick_with_osqp_does_not_allocate_on_the_rust_side() {
    use hqp::solver::{BackendKind, HqpSettings, OsqpSettings};
    let settings = HqpSettings::default()
        .with_active_set_shortcut(false)
        .with_backend(BackendKind::Osqp(OsqpSettings::default()));
    let n = count_hierarchy_ticks(settings);
    assert_eq!(n, 0, "{n} heap allocations in 200 ticks with OSQP");
}

/// A full control tick of the paper trial, both formulations: kinematics
/// update, RCM / insertion / image / posture tasks and constraints, every
/// level (with the active-set shortcut, the default, and with the dense QP
/// on every level), nullspace updates, velocity clipping.
#[cfg(feature = "trial")]
#[test]
fn full_trial_tick_does_not_allocate() {
    use hqp::trial;
    for (formulation, shortcut) in [
        (trial::Formulation::Robust, true),
        (trial::Formulation::Paper, true),
        (trial::Formulation::Robust, false),
        (trial::Formulation::Paper, false),
    ] {
        let scenario = trial::Scenario::load(trial::SCENARIO).unwrap();
        let marker = scenario.marker("M1").unwrap();
        let dt = scenario.control.dt;
        let mut q = scenario.q0.clone();
        let mut t =
            trial::Trial::with_shortcut(scenario, formulation, Default::default(), shortcut)
                .unwrap();
        let mut state = KinematicState::new(t.rig.model.clone());
        let mut qdot = vec![0.0; 6];
        let n = allocations_in(|| {
            for _ in 0..500 {
                state.update(&q).unwrap();
                t.control(&state, marker, &mut qdot).unwrap();
                for (qi, vi) in q.iter_mut().zip(&qdot) {
                    *qi += vi * dt;
                }
            }
        });
        assert_eq!(
            n, 0,
            "{formulation:?} (shortcut {shortcut}): {n} heap allocations in 500 ticks"
        );
    }
}

/// The paths a hostile tick takes allocate nothing either: joints started
/// outside their limits (clipped bounds, `Recovering`), a target out of
/// reach and one 1e15 m away (hard-row check, polish, failed levels), and a
/// task that writes NaN (failed level, skipped levels below).
#[test]
fn hostile_ticks_do_not_allocate() {
    use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
    use hqp::solver::{Hqp, HqpSettings, LevelStatus};
    use hqp::tasks::{FramePositionTask, PostureTask};

    let n = 7;
    let model = Arc::new(common::serial_chain(n));
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    for (target, shortcut, recovers) in [
        // Out of reach (the chain is 0.7 m long).
        (Vector3::new(2.91, -3.65, 1.33), true, true),
        // 1e15 m away: the dense QP's refinement keeps its answer on the
        // clipped bounds, so these recover too.
        (Vector3::new(1e15, 0.0, 0.4), true, true),
        (Vector3::new(1e15, 0.0, 0.4), false, true),
    ] {
        let mut b = Hqp::builder(&model);
        b.task(
            0,
            FramePositionTask::new(model.tip().expect("a chain"), target)
                .unwrap()
                .with_gain(10.0)
                .unwrap(),
        );
        b.task(1, PostureTask::new(&[0.0; 7]).unwrap());
        let mut nan = common::ConstantTask::new(vec![f64::NAN], Mat::zeros(1, n));
        nan.gain = 1.0;
        b.task(2, nan);
        b.task(3, PostureTask::new(&[0.1; 7]).unwrap());
        b.constraint(0, JointPositionLimit::from_model(&model));
        b.constraint(
            0,
            JointVelocityLimit::from_model(&model).expect("velocity limits"),
        );
        let settings = HqpSettings::default().with_active_set_shortcut(shortcut);
        let mut hqp = b.build(settings).unwrap();
        let mut q = vec![0.3, -1.0, 2.0, 0.5, -2.0, 1.0, 0.2];
        q[0] = upper[0] + 0.3;
        q[3] = lower[3] - 0.2;
        let mut state = KinematicState::new(model.clone());
        let mut qdot = vec![0.0; n];
        let mut statuses = Vec::with_capacity(4 * 300);
        let count = allocations_in(|| {
            for _ in 0..300 {
                state.update(&q).unwrap();
                let info = hqp.solve(&state, 0.01, &mut qdot).unwrap();
                statuses.extend(info.iter().map(|l| l.status));
                for (qi, vi) in q.iter_mut().zip(&qdot) {
                    *qi += vi * 0.01;
                }
            }
        });
        assert_eq!(
            count, 0,
            "{count} heap allocations in 300 hostile ticks ({target:?})"
        );
        // The hostile paths were taken.
        assert!(statuses.iter().any(|s| matches!(s, LevelStatus::Failed(_))));
        assert!(statuses.contains(&LevelStatus::Skipped));
        assert_eq!(statuses.contains(&LevelStatus::Recovering), recovers);
    }
}

#[test]
fn tree_with_a_floating_base_and_pose_tasks_solves_without_allocating() {
    use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
    use hqp::model::{Model, RelativeAxes, RootJoint, UrdfOptions};
    use hqp::solver::{Hqp, HqpSettings};
    use hqp::tasks::{
        FramePoseTask, FramePositionTask, PoseAxes, PostureTask, RelativeFramePoseTask,
    };

    let xml = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/torso_two_arms.urdf"
    ))
    .unwrap();
    let options = UrdfOptions::new().with_root_joint(RootJoint::FreeFlyer);
    let model = Arc::new(Model::from_urdf_str_with_options(&xml, &options).unwrap());
    let (l_hand, r_hand) = (
        model.frame_id("l_hand").unwrap(),
        model.frame_id("r_hand").unwrap(),
    );
    let nv = model.nv();
    let mut state = KinematicState::new(model.clone());
    let (mut j6, mut j3) = (Mat::<f64>::zeros(6, nv), Mat::<f64>::zeros(3, nv));
    let mut b = Hqp::builder(state.model());
    b.task(
        0,
        FramePositionTask::new(l_hand, Vector3::new(0.3, 0.2, 0.4)).unwrap(),
    );
    b.constraint(0, JointVelocityLimit::from_model(&model).unwrap());
    b.constraint(0, JointPositionLimit::from_model(&model));
    b.task(
        1,
        FramePositionTask::new(r_hand, Vector3::new(0.3, -0.2, 0.4)).unwrap(),
    );
    // The pose tasks, both error axes, with per-axis weights.
    let camera = model.frame_id("camera").unwrap();
    let pose = hqp::nalgebra::Isometry3::translation(0.3, 0.0, 0.6);
    b.task(
        1,
        FramePoseTask::new(camera, pose)
            .unwrap()
            .with_axes(PoseAxes::Reference)
            .with_axis_weights([1.0, 1.0, 1.0, 0.5, 0.5, 0.0])
            .unwrap(),
    );
    let hands = hqp::nalgebra::Isometry3::translation(0.0, 0.3, 0.0);
    b.task(
        1,
        RelativeFramePoseTask::new(l_hand, r_hand, hands).unwrap(),
    );
    b.task(2, PostureTask::new(&model.neutral()).unwrap());
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let mut q = model.neutral();
    let (mut next, mut v) = (vec![0.0; model.nq()], vec![0.0; nv]);
    // Warm up once (first-solve work is set-up), then count.
    state.update(&q).unwrap();
    hqp.solve(&state, 0.01, &mut v).unwrap();
    let n = allocations_in(|| {
        for _ in 0..50 {
            state.update(&q).unwrap();
            state
                .frame_jacobian_into(l_hand, JacobianFrame::Local, j6.as_mut())
                .unwrap();
            state
                .relative_frame_jacobian_into(l_hand, r_hand, RelativeAxes::Reference, j6.as_mut())
                .unwrap();
            state
                .point_jacobian_into(r_hand, &Vector3::new(0.0, 0.0, 0.1), j3.as_mut())
                .unwrap();
            let _ = state.relative_pose(l_hand, r_hand).unwrap();
            hqp.solve(&state, 0.01, &mut v).unwrap();
            model.integrate(&q, &v, 0.01, &mut next).unwrap();
            std::mem::swap(&mut q, &mut next);
        }
    });
    assert_eq!(n, 0, "{n} allocations in 50 ticks");
    assert_ne!(q, model.neutral(), "the robot moved");
}

#[path = "../benches/support/whole_body.rs"]
#[allow(dead_code)]
mod whole_body;

/// The whole-body ticks of `benches/whole_body.rs` (kinematics update,
/// hierarchy solve, integration): the G1 humanoid on a free flyer, and a
/// 48-DOF chain with 4 conflicting levels, where most joints sit at a
/// velocity bound and levels go to the QP backend (and its fallback) every
/// tick, a 24-DOF chain with 8 such levels, and a 96-DOF chain with 8,
/// whose level QPs of 64 variables or more form `J = L^{-T}` by faer's
/// blocked inverse. One tick before the count.
#[test]
fn whole_body_ticks_do_not_allocate() {
    let cases = [
        whole_body::humanoid(hqp::solver::HqpSettings::default()),
        whole_body::chain(48, 4, true, hqp::solver::HqpSettings::default()),
        whole_body::chain(24, 8, true, hqp::solver::HqpSettings::default()),
        whole_body::chain(96, 8, true, hqp::solver::HqpSettings::default()),
    ];
    for mut case in cases {
        case.tick();
        let (mut backend_levels, mut frozen_rows, mut widest_backend) = (0, 0, 0);
        let (mut joint_space_levels, mut below_joint_space) = (0, 0);
        let n = allocations_in(|| {
            for _ in 0..100 {
                let info = case.tick();
                for level in info.iter().filter(|l| l.used_backend) {
                    backend_levels += 1;
                    widest_backend = widest_backend.max(level.free_directions);
                    joint_space_levels += usize::from(level.joint_space);
                }
                frozen_rows += info.iter().map(|l| l.frozen_rows).sum::<usize>();
                below_joint_space += info.iter().filter(|l| l.joint_space_descent).count();
            }
        });
        if case.name.contains("96dof") {
            assert!(
                widest_backend >= 64,
                "{}: no backend level of 64 free directions or more ({widest_backend})",
                case.name
            );
        }
        assert_eq!(n, 0, "{}: {n} heap allocations in 100 ticks", case.name);
        if case.name.contains("48dof") || case.name.contains("96dof") {
            // The joint-space solver of the vertex levels ran too.
            assert!(
                joint_space_levels > 0 && below_joint_space > 0,
                "{}: {joint_space_levels} levels solved in joint space, {below_joint_space} from the vertex of the level above",
                case.name
            );
        }
        if case.name.contains("conflicting") {
            assert!(
                backend_levels > 0 && frozen_rows > 0,
                "{}: the backend path ({backend_levels} levels) or freezing ({frozen_rows} rows) was not exercised",
                case.name
            );
        }
    }
}

/// 1000 collision spheres on a 50-DOF chain in one self-collision set of 32
/// rows (`whole_body::spheres_1000`, the bench case): the set holds well
/// under a megabyte whatever the number of pairs (about 500 000 here),
/// and its ticks allocate nothing.
#[test]
fn a_collision_set_of_1000_spheres_is_small_and_its_ticks_do_not_allocate() {
    use hqp::constraints::CollisionConstraint;
    use hqp::geometry::{AllowedCollisions, NamedShape, Shape};
    use hqp::tasks::FramePoint;
    let model = whole_body::chain_model(50);
    let shapes: Vec<NamedShape> = (0..1000)
        .map(|k| {
            let frame = model.frame_id(&format!("l{}", 1 + k / 20)).unwrap();
            let p = FramePoint::new(frame, Vector3::new(0.0, 0.0, 0.0012 * (k % 20) as f64));
            NamedShape::new(format!("s{k}"), Shape::sphere(p, 0.003).unwrap())
        })
        .collect();
    let (bytes, set) = counting_allocator::retained_bytes(|| {
        CollisionConstraint::self_collision(&model, shapes, &AllowedCollisions::new(), 32, 0.005)
            .unwrap()
    });
    // Shapes (names included), bounds, sort order, the pair filter.
    assert!(bytes < 1 << 20, "{bytes} bytes for the set");
    eprintln!("1000-sphere collision set: {bytes} bytes");
    drop(set);
    let mut case = whole_body::spheres_1000(hqp::solver::HqpSettings::default());
    case.tick();
    let n = allocations_in(|| {
        for _ in 0..20 {
            case.tick();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 20 ticks");
}

/// A humanoid tick with centre-of-mass tasks (Talos on a free flyer, as in
/// `examples/humanoid_com.rs`): both soles and the joint limits at level 0,
/// the horizontal centre of mass at level 1, a hand and the full 3-axis
/// centre of mass at level 2, posture at level 3; the centre-of-mass
/// targets retargeted every tick (`set_target`, `set_target_from`),
/// and the state's centre of mass and its Jacobian read directly.
#[test]
fn humanoid_tick_with_center_of_mass_tasks_does_not_allocate() {
    use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
    use hqp::model::{Model, RootJoint, UrdfOptions};
    use hqp::solver::{Hqp, HqpSettings};
    use hqp::tasks::{CenterOfMassTask, FramePoseTask, FramePositionTask, PostureTask};

    let options = UrdfOptions::new().with_root_joint(RootJoint::FreeFlyer);
    let model = Arc::new(
        Model::from_urdf_file_with_options(
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/tests/fixtures/collision/example-robot-data/robots/talos_data/robots/talos_reduced.urdf"
            ),
            &options,
        )
        .unwrap(),
    );
    let nv = model.nv();
    let mut q = model.neutral();
    q[2] = 1.0;
    for (name, value) in [
        ("leg_left_3_joint", -0.4),
        ("leg_left_4_joint", 0.86),
        ("leg_left_5_joint", -0.45),
        ("leg_right_3_joint", -0.4),
        ("leg_right_4_joint", 0.86),
        ("leg_right_5_joint", -0.45),
        ("arm_left_4_joint", -0.5),
        ("arm_right_4_joint", -0.5),
    ] {
        q[model.joint(name).unwrap().q_range().start] = value;
    }
    let mut state = KinematicState::new(model.clone());
    state.update(&q).unwrap();
    let mut b = Hqp::builder(&model);
    for foot in ["left_sole_link", "right_sole_link"] {
        let f = model.frame_id(foot).unwrap();
        b.task(
            0,
            FramePoseTask::new(f, *state.frame_pose(f).unwrap()).unwrap(),
        );
    }
    b.constraint(0, JointPositionLimit::from_model(&model));
    b.constraint(0, JointVelocityLimit::from_model(&model).unwrap());
    let com = state.center_of_mass().unwrap();
    let xy = b.task(1, CenterOfMassTask::horizontal(com).unwrap());
    let hand = model.frame_id("gripper_left_base_link").unwrap();
    let reach = state.frame_pose(hand).unwrap().translation.vector + Vector3::new(0.2, 0.0, -0.1);
    b.task(2, FramePositionTask::new(hand, reach).unwrap());
    let full = b.task(
        2,
        CenterOfMassTask::from_state(&state)
            .unwrap()
            .with_weight(0.1)
            .unwrap(),
    );
    b.task(3, PostureTask::new(&q).unwrap());
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let (mut next, mut v) = (vec![0.0; model.nq()], vec![0.0; nv]);
    let mut j3 = Mat::<f64>::zeros(3, nv);
    hqp.solve(&state, 0.002, &mut v).unwrap();
    let n = allocations_in(|| {
        for k in 0..50 {
            state.update(&q).unwrap();
            let c = state.center_of_mass().unwrap();
            state.center_of_mass_jacobian_into(j3.as_mut()).unwrap();
            hqp.task_mut(xy)
                .unwrap()
                .set_target(com + Vector3::new(1e-4 * k as f64, 0.0, 0.0))
                .unwrap();
            hqp.task_mut(full).unwrap().set_target_from(&state).unwrap();
            std::hint::black_box(c);
            hqp.solve(&state, 0.002, &mut v).unwrap();
            model.integrate(&q, &v, 0.002, &mut next).unwrap();
            std::mem::swap(&mut q, &mut next);
        }
    });
    assert_eq!(
        n, 0,
        "{n} allocations in 50 humanoid ticks with centre-of-mass tasks"
    );
    let moved = (state.center_of_mass().unwrap() - com).norm();
    assert!(
        moved > 1e-4,
        "the centre of mass followed its target ({moved} m)"
    );
}
