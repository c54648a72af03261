//! Misuse is refused where it happens, with a typed error: a task or
//! constraint that does not fit the model at `build`, a frame id of another
//! model, a handle of another hierarchy, a target made of NaNs. And what the
//! stack did is readable: each task's error after `solve`, and a level the
//! levels above left no freedom.

mod common;

use std::sync::Arc;

use hqp::model::ModelError;
use hqp::nalgebra::Quaternion;
use hqp::prelude::*;
use hqp::solver::{ItemKind, SolveError};
use hqp::tasks::{ModelErrorKind, TaskError};

const DT: f64 = 0.002;

fn vs050() -> Arc<Model> {
    Arc::new(common::vs050())
}

#[test]
fn a_posture_of_the_wrong_length_fails_at_build() {
    let model = vs050();
    let mut b = Hqp::builder(&model);
    b.task(0, PostureTask::new(&[0.0; 6]).unwrap());
    b.task(1, PostureTask::new(&[0.0; 5]).unwrap());
    let err = b.build(HqpSettings::default()).unwrap_err();
    assert_eq!(
        err,
        SolveError::InvalidItem {
            level: 1,
            item: ItemKind::Task,
            index: 0,
            cause: TaskError::WrongLength {
                name: "posture target",
                expected: 6,
                actual: 5
            }
        }
    );
    // So does a velocity limit with one entry too many.
    let mut b = Hqp::builder(&model);
    b.task(0, PostureTask::new(&[0.0; 6]).unwrap());
    b.constraint(0, JointVelocityLimit::new(&[1.0; 7]).unwrap());
    assert!(matches!(
        b.build(HqpSettings::default()),
        Err(SolveError::InvalidItem {
            item: ItemKind::Constraint,
            cause: TaskError::WrongLength { .. },
            ..
        })
    ));
}

#[test]
fn a_frame_id_of_another_model_is_an_error() {
    let model = vs050();
    let other = vs050(); // the same URDF, loaded again
    let foreign = other.frame_id("flange").unwrap();
    assert_eq!(foreign.index(), model.frame_id("flange").unwrap().index());

    // At build, naming the task.
    let mut b = Hqp::builder(&model);
    b.task(0, PostureTask::new(&[0.0; 6]).unwrap());
    b.task(
        0,
        FramePositionTask::new(foreign, Vector3::new(0.4, 0.0, 0.4)).unwrap(),
    );
    let err = b.build(HqpSettings::default()).unwrap_err();
    assert_eq!(
        err,
        SolveError::InvalidItem {
            level: 0,
            item: ItemKind::Task,
            index: 1,
            cause: TaskError::Model(ModelErrorKind::ForeignFrameId(foreign.index())),
        }
    );
    // In a query, never another frame's pose.
    let state = KinematicState::new(model.clone());
    assert!(matches!(
        state.frame_pose(foreign),
        Err(ModelError::ForeignFrameId { .. })
    ));
    // A hierarchy of one model refuses the state of another.
    let mut b = Hqp::builder(&model);
    b.task(0, PostureTask::new(&[0.0; 6]).unwrap());
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let mut qdot = [0.0; 6];
    assert_eq!(
        hqp.solve(&KinematicState::new(other), DT, &mut qdot)
            .unwrap_err(),
        SolveError::ForeignState
    );
}

#[test]
fn a_handle_of_another_hierarchy_is_an_error() {
    let model = vs050();
    let build = || {
        let mut b = Hqp::builder(&model);
        let h = b.task(0, PostureTask::new(&[0.0; 6]).unwrap());
        (b.build(HqpSettings::default()).unwrap(), h)
    };
    let (mut first, h1) = build();
    let (_second, h2) = build();
    assert!(first.task_mut(h1).is_ok());
    assert!(matches!(
        first.task_mut(h2),
        Err(SolveError::UnknownHandle {
            level: 0,
            index: 0,
            ..
        })
    ));
    assert!(first.task_error(h2).is_err());
}

#[test]
fn constraints_are_read_through_their_handle_and_a_foreign_one_is_an_error() {
    use hqp::constraints::JointVelocityLimit;
    let model = vs050();
    let build = || {
        let mut b = Hqp::builder(&model);
        b.task(0, PostureTask::new(&[0.0; 6]).unwrap());
        let c = b.constraint(0, JointVelocityLimit::from_model(&model).unwrap());
        (b.build(HqpSettings::default()).unwrap(), c)
    };
    let (first, c1) = build();
    let (_second, c2) = build();
    let limit = first.constraint(c1).unwrap();
    assert_eq!(
        limit.max(),
        JointVelocityLimit::from_model(&model).unwrap().max()
    );
    assert!(matches!(
        first.constraint(c2),
        Err(SolveError::UnknownHandle {
            level: 0,
            index: 0,
            ..
        })
    ));
}

#[test]
fn targets_made_of_nans_are_refused() {
    // What `UnitQuaternion::from_quaternion` makes of a zero quaternion.
    let nan = UnitQuaternion::new_normalize(Quaternion::new(0.0, 0.0, 0.0, 0.0));
    assert!(nan.coords.iter().any(|v: &f64| v.is_nan()));
    let model = vs050();
    let flange = model.frame_id("flange").unwrap();
    assert!(matches!(
        FrameOrientationTask::new(flange, nan),
        Err(TaskError::InvalidParameter { .. })
    ));
    let pose = Isometry3::from_parts(Translation3::new(0.4, 0.0, 0.4), nan);
    assert!(FramePoseTask::new(flange, pose).is_err());
    let mut task = FramePoseTask::new(flange, Isometry3::identity()).unwrap();
    assert!(task.set_target(pose).is_err());
    assert_eq!(task.target(), &Isometry3::identity());
    let mut orientation = FrameOrientationTask::new(flange, UnitQuaternion::identity()).unwrap();
    assert!(orientation.set_target(nan).is_err());
    assert!(
        FramePoseTask::new(flange, Isometry3::identity())
            .unwrap()
            .with_axis_weights([1.0, 1.0, 1.0, 1.0, f64::NAN, 1.0])
            .is_err()
    );
}

#[test]
fn a_task_used_unprepared_reports_it() {
    let model = vs050();
    let flange = model.frame_id("flange").unwrap();
    let mut state = KinematicState::new(model.clone());
    state.update(&common::Q0).unwrap();
    let mut task = FramePoseTask::new(flange, Isometry3::identity()).unwrap();
    let (mut e, mut j) = ([0.0; 6], faer::Mat::zeros(6, 6));
    assert!(matches!(
        task.evaluate(&state, &mut e, j.as_mut()),
        Err(TaskError::WrongLength { .. })
    ));
    task.prepare(&model).unwrap();
    assert!(task.evaluate(&state, &mut e, j.as_mut()).is_ok());
}

#[test]
fn task_errors_are_readable_after_solve() {
    let model = vs050();
    let flange = model.frame_id("flange").unwrap();
    let q = common::Q0;
    let target = Vector3::new(0.45, 0.05, 0.35);
    let mut b = Hqp::builder(&model);
    let reach = b.task(0, FramePositionTask::new(flange, target).unwrap());
    let rest: Vec<f64> = q.iter().map(|v| v + 0.1).collect();
    let posture = b.task(1, PostureTask::new(&rest).unwrap());
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    assert_eq!(hqp.task_error(reach).unwrap(), &[0.0; 3]);

    let mut state = KinematicState::new(model.clone());
    state.update(&q).unwrap();
    let mut qdot = [0.0; 6];
    hqp.solve(&state, DT, &mut qdot).unwrap();
    let p = state.frame_pose(flange).unwrap().translation.vector;
    let expected = p - target;
    let read = hqp.task_error(reach).unwrap();
    for i in 0..3 {
        assert_eq!(read[i], expected[i]);
    }
    assert_eq!(hqp.task_error_norm(reach).unwrap(), expected.norm());
    let posture_error = hqp.task_error(posture).unwrap();
    for i in 0..6 {
        assert_eq!(posture_error[i], q[i] - rest[i]);
    }
}

#[test]
fn a_level_left_without_freedom_says_so() {
    let model = vs050();
    let flange = model.frame_id("flange").unwrap();
    let mut state = KinematicState::new(model.clone());
    state.update(&common::Q0).unwrap();
    let here = *state.frame_pose(flange).unwrap();
    let far: Vec<f64> = common::Q0.iter().map(|v| v + 0.3).collect();
    let run = |full_pose: bool| {
        let mut b = Hqp::builder(&model);
        if full_pose {
            b.task(0, FramePoseTask::new(flange, here).unwrap());
        } else {
            b.task(
                0,
                FramePositionTask::new(flange, here.translation.vector).unwrap(),
            );
        }
        b.task(1, PostureTask::new(&far).unwrap());
        let mut hqp = b.build(HqpSettings::default()).unwrap();
        let mut qdot = [0.0; 6];
        let info = hqp.solve(&state, DT, &mut qdot).unwrap().to_vec();
        (info, qdot)
    };
    // A full pose on a 6-DOF arm fixes every joint: the posture cannot act.
    let (info, qdot) = run(true);
    assert!(!info[0].no_freedom);
    assert_eq!(info[0].free_directions, 6);
    assert!(info[1].no_freedom);
    assert_eq!(info[1].free_directions, 0);
    assert_eq!(info[1].status, LevelStatus::Optimal);
    assert!(qdot.iter().all(|v| v.abs() < 1e-9), "{qdot:?}");
    // A position leaves three directions, and the posture uses them.
    let (info, qdot) = run(false);
    assert!(!info[1].no_freedom);
    assert_eq!(info[1].free_directions, 3);
    assert!(qdot.iter().any(|v| v.abs() > 1e-3));
}

#[test]
fn check_configuration_checks_the_limits_and_update_does_not() {
    let model = vs050();
    let mut q = common::Q0.to_vec();
    assert!(model.check_configuration(&q).is_ok());
    q[1] = 10.0;
    match model.check_configuration(&q) {
        Err(ModelError::OutsideLimits { joint, value, .. }) => {
            assert_eq!(value, 10.0);
            assert_eq!(joint, model.joints()[1].name);
        }
        other => panic!("{other:?}"),
    }
    // The per-tick update accepts it: the limits bring the robot back.
    let mut state = KinematicState::new(model.clone());
    assert!(state.update(&q).is_ok());
}

/// One error type for the whole crate: `?` works on every module's error.
#[test]
fn the_crate_error_takes_every_module_error() {
    fn setup(urdf: &str, posture: &[f64]) -> hqp::Result<Hqp> {
        let model = Model::from_urdf_str(urdf)?; // ModelError
        let mut b = Hqp::builder(&model);
        b.task(0, PostureTask::new(posture)?.with_gain(-1.0)?); // TaskError
        Ok(b.build(HqpSettings::default())?) // SolveError
    }
    let urdf =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/vs050.urdf")).unwrap();
    assert!(matches!(setup("<robot", &[]), Err(hqp::Error::Model(_))));
    assert!(matches!(
        setup(&urdf, &[0.0; 6]),
        Err(hqp::Error::Task(TaskError::InvalidGain { .. }))
    ));
    let message = setup(&urdf, &[0.0; 6]).unwrap_err().to_string();
    assert!(message.contains("gain -1"), "{message}");
}
