//! The view tasks and the dead-band constraint of issue 26 refuse bad input
//! with typed errors, report what they cannot do instead of panicking, and
//! the horizon task steps aside (zero row) where its roll is undefined.

mod common;

use common::{Mount, endoscope};
use faer::Mat;
use hqp::constraints::{
    Constraint, ConstraintContext, ConstraintRows, DeadBandZone, ImageDeadBandConstraint,
};
use hqp::model::KinematicState;
use hqp::nalgebra::{Point3, Vector3};
use hqp::tasks::{
    FramePoint, HorizonTask, ImageCentroidTask, ImageSpreadTask, PinholeCamera, Task, TaskError,
};

fn camera(frame: hqp::model::FrameId) -> PinholeCamera {
    PinholeCamera::new(frame, 1100.0, 1100.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap()
}

#[test]
fn bad_parameters_are_typed_errors() {
    let (model, _, tip) = endoscope(Mount::Axial);
    let cam = camera(tip);
    let base = FramePoint::new(model.base(), Vector3::new(0.5, 0.0, 0.2));
    let invalid = |r: Result<(), TaskError>| {
        assert!(
            matches!(r, Err(TaskError::InvalidParameter { .. })),
            "{r:?}"
        )
    };
    invalid(HorizonTask::new(cam, Vector3::zeros()).map(drop));
    invalid(HorizonTask::new(cam, Vector3::new(f64::NAN, 0.0, -1.0)).map(drop));
    let h = HorizonTask::new(cam, -Vector3::z()).unwrap();
    invalid(h.clone().with_roll_target(f64::INFINITY).map(drop));
    for angle in [0.0, -0.1, 1.6, f64::NAN] {
        invalid(h.clone().with_singular_angle(angle).map(drop));
    }
    invalid(ImageCentroidTask::new(cam, &[]).map(drop));
    invalid(ImageSpreadTask::new(cam, &[base], 0.3).map(drop));
    for fraction in [0.0, -0.2, 1.5, f64::NAN] {
        invalid(ImageSpreadTask::new(cam, &[base, base], fraction).map(drop));
    }
    let nan_point = FramePoint::new(model.base(), Vector3::new(f64::NAN, 0.0, 0.0));
    invalid(ImageCentroidTask::new(cam, &[nan_point]).map(drop));
    for zone in [
        DeadBandZone::Box {
            half_width: 0.0,
            half_height: 100.0,
        },
        DeadBandZone::Box {
            half_width: 100.0,
            half_height: f64::INFINITY,
        },
        DeadBandZone::Circle { radius: -1.0 },
    ] {
        invalid(ImageDeadBandConstraint::new(cam, base, zone).map(drop));
    }
    let zone = DeadBandZone::Circle { radius: 300.0 };
    let c = ImageDeadBandConstraint::new(cam, base, zone).unwrap();
    invalid(c.clone().with_activation(0.0).map(drop));
    invalid(c.clone().with_centre([f64::NAN, 0.0]).map(drop));
    assert!(matches!(
        c.clone().with_gain(-1.0),
        Err(TaskError::InvalidGain { .. })
    ));
}

#[test]
fn unprepared_or_degenerate_evaluations_are_errors_not_panics() {
    let (model, _, tip) = endoscope(Mount::Axial);
    let mut state = KinematicState::new(model.clone());
    state.update(&common::Q0).unwrap();
    let cam = camera(tip);
    let pose = *state.frame_pose(tip).unwrap();
    let ahead = (pose * Point3::new(0.01, 0.0, 0.05)).coords;
    let behind = (pose * Point3::new(0.0, 0.0, -0.05)).coords;
    let p = FramePoint::new(model.base(), ahead);
    let (mut e, mut j) = ([0.0; 2], Mat::zeros(2, model.nv()));
    // Not prepared: a WrongLength error.
    let mut centroid = ImageCentroidTask::new(cam, &[p]).unwrap();
    assert!(matches!(
        centroid.evaluate(&state, &mut e, j.as_mut()),
        Err(TaskError::WrongLength { .. })
    ));
    let mut horizon = HorizonTask::new(cam, -Vector3::z()).unwrap();
    assert!(matches!(
        horizon.evaluate(&state, &mut e[..1], j.as_mut().subrows_mut(0, 1)),
        Err(TaskError::WrongLength { .. })
    ));
    // Two points on one pixel: the spread has no direction.
    let mut spread = ImageSpreadTask::new(cam, &[p, p], 0.3).unwrap();
    spread.prepare(&model).unwrap();
    assert!(matches!(
        spread.evaluate(&state, &mut e[..1], j.as_mut().subrows_mut(0, 1)),
        Err(TaskError::Degenerate { .. })
    ));
    // A point behind the camera.
    let mut centroid =
        ImageCentroidTask::new(cam, &[p, FramePoint::new(model.base(), behind)]).unwrap();
    centroid.prepare(&model).unwrap();
    assert!(matches!(
        centroid.evaluate(&state, &mut e, j.as_mut()),
        Err(TaskError::BehindCamera { .. })
    ));
    let mut c = ImageDeadBandConstraint::new(
        cam,
        FramePoint::new(model.base(), behind),
        DeadBandZone::Circle { radius: 300.0 },
    )
    .unwrap();
    c.prepare(&model).unwrap();
    let zeros = vec![0.0; model.nv()];
    let ctx = ConstraintContext {
        state: &state,
        dt: 0.002,
        previous_qdot: &zeros,
    };
    let (mut a, mut lo, mut hi) = (Mat::zeros(1, model.nv()), [0.0], [0.0]);
    assert!(matches!(
        c.evaluate(
            &ctx,
            ConstraintRows {
                a: a.as_mut(),
                lower: &mut lo,
                upper: &mut hi
            }
        ),
        Err(TaskError::BehindCamera { .. })
    ));
}

/// Looking along the reference direction (within the 5 deg cone) the roll is
/// undefined: zero error, zero row, `last_roll()` None; just outside the
/// cone the task is defined again.
#[test]
fn the_horizon_steps_aside_where_the_roll_is_undefined() {
    let (model, _, tip) = endoscope(Mount::Axial);
    let mut state = KinematicState::new(model.clone());
    state.update(&common::Q0).unwrap();
    let cam = camera(tip);
    let rotation = state.frame_pose(tip).unwrap().rotation;
    let axis = rotation * Vector3::z();
    let (mut e, mut j) = ([1.0], Mat::from_fn(1, model.nv(), |_, _| 1.0));
    for reference in [
        axis,
        -axis,
        (rotation * Vector3::new(0.05, 0.0, 1.0)).normalize(),
    ] {
        let mut h = HorizonTask::new(cam, reference).unwrap();
        h.prepare(&model).unwrap();
        h.evaluate(&state, &mut e, j.as_mut()).unwrap();
        assert_eq!(e[0], 0.0);
        assert!((0..model.nv()).all(|c| j[(0, c)] == 0.0));
        assert_eq!(h.last_roll(), None);
        assert_eq!(h.roll(&state).unwrap(), None);
    }
    // 6 deg off the axis, towards the image's x: roll = atan2(g_x, g_y) = 90 deg.
    let tilt = 6f64.to_radians();
    let reference = rotation * Vector3::new(tilt.sin(), 0.0, tilt.cos());
    let mut h = HorizonTask::new(cam, reference).unwrap();
    h.prepare(&model).unwrap();
    h.evaluate(&state, &mut e, j.as_mut()).unwrap();
    assert!(
        (e[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-9,
        "{}",
        e[0]
    );
    assert!((0..model.nv()).any(|c| j[(0, c)] != 0.0));
}
