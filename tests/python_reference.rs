//! The Rust side of the Python bindings' round trip: every task and
//! constraint of the crate in five hierarchies (a Panda reaching, a Panda
//! with frame, relative and acceleration rows, the Panda with its
//! collision meshes, SRDF and centre of mass, Talos on a free flyer, the
//! VS050 holding an endoscope through a trocar), each run for a few ticks.
//!
//! `python/tests/reference/rust_ticks.json` holds each case's inputs (the
//! targets as 4 x 4 matrices, exactly as the bindings read them) and
//! outputs (`qdot` of every tick, the final `q`, the statuses). This test
//! recomputes the outputs and fails if they moved by more than 1e-15;
//! `python/tests/test_round_trip.py` builds the same hierarchies through
//! the bindings from the same inputs and compares with the same tolerance.
//! `HQP_WRITE_PYTHON_REFERENCE=1 cargo test --test python_reference`
//! rewrites the file.

use std::sync::Arc;

use hqp::constraints::{
    CollisionConstraint, DeadBandZone, DistanceConstraint, ImageDeadBandConstraint,
    InsertionDepthConstraint, JointAccelerationLimit, JointPositionLimit, JointVelocityLimit,
    KeepInViewConstraint,
};
use hqp::geometry::{AllowedCollisions, MeshPaths, Shape, collision_shapes};
use hqp::model::{KinematicState, Model, RootJoint, UrdfOptions};
use hqp::solver::{Hqp, HqpBuilder, HqpSettings, LevelStatus};
use hqp::tasks::{
    CenterOfMassTask, DistanceTask, FrameOrientationTask, FramePoint, FramePoseTask,
    FramePositionTask, HorizonTask, ImageCentroidTask, ImagePointTask, ImageSpreadTask,
    ImageTarget, InsertionDepthTask, PinholeCamera, PostureTask, RcmForm, RcmTask,
    RelativeFramePoseTask, RelativePositionTask, Shaft, pose_from_matrix,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const REFERENCE: &str = "python/tests/reference/rust_ticks.json";
const DT: f64 = 0.002;
const TICKS: usize = 5;
const ERD: &str = "tests/fixtures/collision/example-robot-data";

fn path(p: &str) -> String {
    format!("{ROOT}/{p}")
}

/// `pose` as the 4 x 4 matrix the JSON stores, and back through the
/// bindings' conversion (so both sides use the same numbers).
fn matrix(pose: &Isometry3<f64>) -> (Value, Isometry3<f64>) {
    let m = pose.to_homogeneous();
    let rows: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| m[(i, j)]).collect())
        .collect();
    (json!(rows), pose_from_matrix(&m).unwrap())
}

fn offset(x: f64, y: f64, z: f64, r: f64, p: f64, w: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, w),
    )
}

/// Runs `ticks` ticks and returns the outputs the JSON keeps.
fn run(model: &Arc<Model>, mut hqp: Hqp, q0: &[f64]) -> Value {
    let mut state = KinematicState::new(model.clone());
    let mut q = q0.to_vec();
    let mut next = vec![0.0; model.nq()];
    let mut qdot = vec![0.0; model.nv()];
    let mut qdots = Vec::new();
    let mut statuses = Vec::new();
    for _ in 0..TICKS {
        state.update(&q).unwrap();
        hqp.solve(&state, DT, &mut qdot).unwrap();
        qdots.push(qdot.clone());
        statuses.push(
            hqp.info()
                .iter()
                .map(|i| status_name(&i.status))
                .collect::<Vec<_>>(),
        );
        model.integrate(&q, &qdot, DT, &mut next).unwrap();
        std::mem::swap(&mut q, &mut next);
    }
    json!({ "qdot": qdots, "q_final": q, "statuses": statuses })
}

fn status_name(s: &LevelStatus) -> &'static str {
    match s {
        LevelStatus::Optimal => "Optimal",
        LevelStatus::ReducedAccuracy => "ReducedAccuracy",
        LevelStatus::Recovering => "Recovering",
        LevelStatus::InfeasibleRelaxed => "InfeasibleRelaxed",
        LevelStatus::IterationLimit => "IterationLimit",
        LevelStatus::Failed(_) => "Failed",
        LevelStatus::Skipped => "Skipped",
        _ => "NotSolved",
    }
}

fn limits(b: &mut HqpBuilder, model: &Model) {
    b.constraint(0, JointPositionLimit::from_model(model));
    b.constraint(0, JointVelocityLimit::from_model(model).unwrap());
}

const PANDA_Q0: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// Case 1: a pose task with its own gains and axis weights, and posture.
fn panda_pose() -> Value {
    let model = Arc::new(Model::from_urdf_file(path("data/panda_arm.urdf")).unwrap());
    let mut state = KinematicState::new(model.clone());
    state.update(&PANDA_Q0).unwrap();
    let tcp = model.frame_id("panda_hand_tcp").unwrap();
    let (target_json, target) =
        matrix(&(offset(0.1, -0.05, -0.1, 0.2, -0.1, 0.3) * state.frame_pose(tcp).unwrap()));
    let posture: Vec<f64> = PANDA_Q0.iter().map(|q| q + 0.1).collect();
    let mut b = Hqp::builder(&model);
    limits(&mut b, &model);
    b.task(
        0,
        FramePoseTask::new(tcp, target)
            .unwrap()
            .with_gain(8.0)
            .unwrap()
            .with_orientation_gain(12.0)
            .unwrap()
            .with_axis_weights([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
            .unwrap()
            .with_weight(2.0)
            .unwrap(),
    );
    b.task(
        1,
        PostureTask::new(&posture).unwrap().with_gain(2.0).unwrap(),
    );
    let hqp = b.build(HqpSettings::default()).unwrap();
    let mut out = run(&model, hqp, &PANDA_Q0);
    out["inputs"] = json!({ "target": target_json, "posture": posture });
    out
}

/// Case 2: position with a point, orientation, relative position and pose
/// tasks over four levels, scaled velocity and acceleration limits.
fn panda_frames() -> Value {
    let model = Arc::new(Model::from_urdf_file(path("data/panda_arm.urdf")).unwrap());
    let mut state = KinematicState::new(model.clone());
    state.update(&PANDA_Q0).unwrap();
    let f = |n: &str| model.frame_id(n).unwrap();
    let (hand, tcp, link2, link4) = (
        f("panda_hand"),
        f("panda_hand_tcp"),
        f("panda_link2"),
        f("panda_link4"),
    );
    let point = Vector3::new(0.0, 0.0, 0.1);
    let position = state.point_position(hand, &point).unwrap() + Vector3::new(0.05, 0.02, -0.03);
    let (rotation_json, rotation) =
        matrix(&(offset(0.0, 0.0, 0.0, 0.1, 0.0, -0.2) * state.frame_pose(tcp).unwrap()));
    let relative =
        state.relative_pose(tcp, link2).unwrap().translation.vector + Vector3::new(0.0, 0.03, 0.0);
    let (rel_pose_json, rel_pose) = matrix(
        &(offset(0.01, 0.0, 0.02, 0.0, 0.1, 0.0) * state.relative_pose(hand, link4).unwrap()),
    );
    let mut b = Hqp::builder(&model);
    b.constraint(
        0,
        JointVelocityLimit::from_model(&model)
            .unwrap()
            .scaled(0.5)
            .unwrap(),
    );
    b.constraint(0, JointAccelerationLimit::new(&[20.0; 7]).unwrap());
    b.task(
        0,
        FramePositionTask::new(hand, position)
            .unwrap()
            .with_point(point)
            .unwrap()
            .with_gain(5.0)
            .unwrap(),
    );
    b.task(
        1,
        FrameOrientationTask::new(tcp, rotation.rotation)
            .unwrap()
            .with_gain(3.0)
            .unwrap(),
    );
    b.task(
        2,
        RelativePositionTask::new(tcp, link2, relative)
            .unwrap()
            .with_weight(0.5)
            .unwrap(),
    );
    b.task(
        3,
        RelativeFramePoseTask::new(hand, link4, rel_pose)
            .unwrap()
            .with_gain(4.0)
            .unwrap(),
    );
    let hqp = b.build(HqpSettings::default()).unwrap();
    let mut out = run(&model, hqp, &PANDA_Q0);
    out["inputs"] = json!({
        "position": position.as_slice(),
        "point": point.as_slice(),
        "rotation": rotation_json,
        "relative": relative.as_slice(),
        "relative_pose": rel_pose_json,
    });
    out
}

/// Case 3: the Panda of example-robot-data with its collision meshes and
/// SRDF, a table, a centre-of-mass task and a distance task.
fn panda_collision_com() -> Value {
    let model = Arc::new(
        Model::from_urdf_file(path(&format!(
            "{ERD}/robots/panda_description/urdf/panda.urdf"
        )))
        .unwrap(),
    );
    let mut q0 = model.neutral();
    q0[..7].copy_from_slice(&PANDA_Q0);
    let mut state = KinematicState::new(model.clone());
    state.update(&q0).unwrap();
    let shapes = collision_shapes(
        &model,
        &MeshPaths::new().package("example-robot-data", path(ERD)),
    );
    let allowed = AllowedCollisions::from_srdf_file(path(&format!(
        "{ERD}/robots/panda_description/srdf/panda.srdf"
    )))
    .unwrap();
    let base = model.base();
    let f = |n: &str| model.frame_id(n).unwrap();
    let table = hqp::geometry::NamedShape::new(
        "table",
        Shape::cuboid(
            base,
            offset(0.5, 0.0, 0.1, 0.0, 0.0, 0.0),
            Vector3::new(0.4, 0.6, 0.04),
        )
        .unwrap(),
    );
    let hand = f("panda_hand");
    let (target_json, target) =
        matrix(&(offset(0.0, 0.1, -0.05, 0.0, 0.0, 0.0) * state.frame_pose(hand).unwrap()));
    let com = state.center_of_mass().unwrap() + Vector3::new(0.01, -0.01, 0.0);
    let mut b = Hqp::builder(&model);
    limits(&mut b, &model);
    b.constraint(
        0,
        CollisionConstraint::self_and_obstacles(
            &model,
            shapes.shapes,
            vec![table],
            &allowed,
            8,
            0.01,
        )
        .unwrap()
        .with_detection_distance(0.1)
        .unwrap(),
    );
    b.constraint(
        0,
        DistanceConstraint::new(
            Shape::sphere(FramePoint::new(hand, Vector3::new(0.0, 0.0, 0.05)), 0.06).unwrap(),
            Shape::plane(
                base,
                Vector3::new(0.0, 0.0, 0.05),
                Vector3::new(0.0, 0.0, 1.0),
            )
            .unwrap(),
            0.02,
        )
        .unwrap()
        .with_influence(0.2)
        .unwrap(),
    );
    b.task(
        0,
        FramePoseTask::new(hand, target)
            .unwrap()
            .with_gain(10.0)
            .unwrap(),
    );
    b.task(
        1,
        CenterOfMassTask::horizontal(com)
            .unwrap()
            .with_gain(2.0)
            .unwrap(),
    );
    b.task(
        2,
        DistanceTask::new(
            Shape::capsule(
                FramePoint::new(f("panda_link4"), Vector3::zeros()),
                FramePoint::new(f("panda_link4"), Vector3::new(0.0, 0.0, 0.1)),
                0.05,
            )
            .unwrap(),
            Shape::sphere(FramePoint::new(base, Vector3::new(0.3, 0.4, 0.5)), 0.1).unwrap(),
            0.3,
        )
        .unwrap(),
    );
    b.task(3, PostureTask::new(&q0).unwrap());
    let hqp = b.build(HqpSettings::default()).unwrap();
    let mut out = run(&model, hqp, &q0);
    out["inputs"] = json!({ "q0": q0, "target": target_json, "com": com.as_slice() });
    out
}

/// Case 4: Talos on a free flyer: soles, centre of mass, a hand, posture.
fn talos_free_flyer() -> Value {
    let options = UrdfOptions::new().with_root_joint(RootJoint::FreeFlyer);
    let model = Arc::new(
        Model::from_urdf_file_with_options(
            path(&format!(
                "{ERD}/robots/talos_data/robots/talos_reduced.urdf"
            )),
            &options,
        )
        .unwrap(),
    );
    let q0 = model.neutral();
    let mut state = KinematicState::new(model.clone());
    state.update(&q0).unwrap();
    let f = |n: &str| model.frame_id(n).unwrap();
    let hand = f("gripper_left_base_link");
    let reach = state.frame_pose(hand).unwrap().translation.vector + Vector3::new(0.1, 0.05, 0.1);
    let mut b = Hqp::builder(&model);
    limits(&mut b, &model);
    for sole in ["left_sole_link", "right_sole_link"] {
        let mut t = FramePoseTask::new(f(sole), Isometry3::identity()).unwrap();
        t.set_target_from(&state).unwrap();
        b.task(0, t.with_gain(10.0).unwrap());
    }
    b.task(
        1,
        CenterOfMassTask::from_state(&state)
            .unwrap()
            .with_axes([true, true, false])
            .unwrap(),
    );
    b.task(
        2,
        FramePositionTask::new(hand, reach)
            .unwrap()
            .with_gain(5.0)
            .unwrap(),
    );
    b.task(3, PostureTask::new(&q0).unwrap().with_weight(0.1).unwrap());
    let hqp = b.build(HqpSettings::default()).unwrap();
    let mut out = run(&model, hqp, &q0);
    out["inputs"] = json!({ "reach": reach.as_slice() });
    out
}

/// Case 5: the VS050 holding an endoscope through a trocar (the seed
/// paper's rig), with every surgical task and constraint.
fn vs050_surgical() -> Value {
    let mut model = Model::from_urdf_file(path("data/vs050.urdf")).unwrap();
    let flange = model.frame_id("flange").unwrap();
    let (tip_json, tip_pose) = matrix(&offset(0.0, 0.0, 0.3, 0.0, 0.0, 0.0));
    let tip = model
        .attach_frame("endoscope_tip", flange, tip_pose)
        .unwrap();
    let model = Arc::new(model);
    let q0 = vec![
        0.0,
        0.45726116569284003,
        1.3747015624611048,
        0.0,
        0.6114982246381168,
        -std::f64::consts::FRAC_PI_2,
    ];
    let base = model.base();
    let trocar = Vector3::new(0.565, 0.0, 0.268);
    let camera = PinholeCamera::new(tip, 1100.0, 1100.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap();
    let shaft = Shaft::new(FramePoint::origin(flange), FramePoint::origin(tip));
    let markers = [
        Vector3::new(0.6421971660683096, 0.0, 0.176),
        Vector3::new(0.6280550304445787, -0.014142135623730949, 0.176),
        Vector3::new(0.6139128948208478, 0.0, 0.176),
    ];
    let points: Vec<_> = markers.iter().map(|m| FramePoint::new(base, *m)).collect();
    let mut b = Hqp::builder(&model);
    limits(&mut b, &model);
    b.constraint(
        0,
        InsertionDepthConstraint::new(shaft, trocar, 0.01, 0.12).unwrap(),
    );
    b.constraint(
        0,
        KeepInViewConstraint::new(camera, points[0], 50.0).unwrap(),
    );
    b.task(
        0,
        RcmTask::new(shaft, trocar, RcmForm::Orthogonal)
            .unwrap()
            .with_gain(50.0)
            .unwrap(),
    );
    b.task(
        1,
        ImagePointTask::new(camera, ImageTarget::World(markers[0]))
            .unwrap()
            .with_desired([1000.0, 550.0])
            .unwrap()
            .with_gain(2.0)
            .unwrap(),
    );
    b.constraint(
        1,
        ImageDeadBandConstraint::new(
            camera,
            points[1],
            DeadBandZone::Box {
                half_width: 900.0,
                half_height: 500.0,
            },
        )
        .unwrap()
        .soft(1.0)
        .unwrap(),
    );
    b.task(2, InsertionDepthTask::new(shaft, trocar, 0.05).unwrap());
    b.task(
        2,
        HorizonTask::new(camera, Vector3::new(0.0, 0.0, 1.0))
            .unwrap()
            .with_weight(0.1)
            .unwrap(),
    );
    b.task(3, ImageCentroidTask::new(camera, &points).unwrap());
    b.task(
        3,
        ImageSpreadTask::new(camera, &points, 0.2)
            .unwrap()
            .with_weight(0.5)
            .unwrap(),
    );
    let hqp = b.build(HqpSettings::default()).unwrap();
    let mut out = run(&model, hqp, &q0);
    out["inputs"] = json!({ "q0": q0, "flange_from_tip": tip_json });
    out
}

fn cases() -> Value {
    json!({
        "about": "Written by tests/python_reference.rs (HQP_WRITE_PYTHON_REFERENCE=1); read by python/tests/test_round_trip.py. dt and ticks are the run's; qdot has one row per tick.",
        "dt": DT,
        "ticks": TICKS,
        "cases": {
            "panda_pose": panda_pose(),
            "panda_frames": panda_frames(),
            "panda_collision_com": panda_collision_com(),
            "talos_free_flyer": talos_free_flyer(),
            "vs050_surgical": vs050_surgical(),
        }
    })
}

/// Every number of `a` and `b` within 1e-15 (relative above 1), every
/// other value equal.
fn assert_close(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-15 * x.abs().max(1.0),
                "{at}: {x} != {y} (difference {:e})",
                x - y
            );
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_close(x, y, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}: keys"
            );
            for (k, v) in x {
                assert_close(v, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn the_python_round_trip_reference_is_what_rust_computes() {
    let now = cases();
    let file = path(REFERENCE);
    if std::env::var_os("HQP_WRITE_PYTHON_REFERENCE").is_some() {
        std::fs::write(&file, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
    }
    let committed: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_close(&now, &committed, "reference");
    // The cases exercise the solver, not only its failure path.
    let statuses = now["cases"]["panda_pose"]["statuses"][0].clone();
    assert_eq!(statuses, json!(["Optimal", "Optimal"]));
}
