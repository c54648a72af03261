//! The degenerate cases of the distance rows, each as documented: touching
//! axes (the normal is undefined), parallel overlapping capsules (the
//! closest pair is not unique), zero-length capsules (spheres), and misuse
//! (typed errors, never a panic).

use std::sync::Arc;

use faer::Mat;
use hqp::constraints::{
    Constraint, ConstraintContext, ConstraintRows, DistanceConstraint, KeepInViewConstraint,
};
use hqp::geometry::{Shape, ShapePair};
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::Vector3;
use hqp::solver::{Hqp, HqpSettings, SolveError};
use hqp::tasks::{FramePoint, PinholeCamera, TaskError};

/// Two bodies on prismatic joints from the base: `a` moves along x, `b`
/// along y, and `b` also turns about z.
const URDF: &str = r#"<robot name="two">
  <link name="base"/><link name="a"/><link name="b0"/><link name="b"/>
  <joint name="ax" type="prismatic"><parent link="base"/><child link="a"/>
    <axis xyz="1 0 0"/><limit lower="-5" upper="5" velocity="1"/></joint>
  <joint name="by" type="prismatic"><parent link="base"/><child link="b0"/>
    <axis xyz="0 1 0"/><limit lower="-5" upper="5" velocity="1"/></joint>
  <joint name="bz" type="revolute"><parent link="b0"/><child link="b"/>
    <axis xyz="0 0 1"/><limit lower="-5" upper="5" velocity="1"/></joint>
</robot>"#;

fn setup(q: &[f64]) -> (Arc<Model>, KinematicState, FramePoint, FramePoint) {
    let model = Arc::new(Model::from_urdf_str(URDF).unwrap());
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    let a = FramePoint::origin(model.frame_id("a").unwrap());
    let b = FramePoint::origin(model.frame_id("b").unwrap());
    (model, state, a, b)
}

fn at(p: FramePoint, x: f64, y: f64, z: f64) -> FramePoint {
    FramePoint::new(p.frame, Vector3::new(x, y, z))
}

fn row(pair: &mut ShapePair, state: &KinematicState) -> (hqp::geometry::Separation, Vec<f64>) {
    let sep = pair.separation(state).unwrap();
    let mut j = vec![0.0; state.dof()];
    pair.jacobian(state, &sep, &mut j).unwrap();
    (sep, j)
}

#[test]
fn touching_axes_take_the_common_normal_then_keep_the_last_one() {
    // a's axis along x through the origin, b's along y through b0's origin:
    // at q = 0 they cross exactly.
    let (model, mut state, a, b) = setup(&[0.0, 0.0, 0.0]);
    let sa = Shape::capsule(at(a, -1.0, 0.0, 0.0), at(a, 1.0, 0.0, 0.0), 0.01).unwrap();
    let sb = Shape::capsule(at(b, 0.0, -1.0, 0.0), at(b, 0.0, 1.0, 0.0), 0.02).unwrap();
    let mut pair = ShapePair::new(sa.clone(), sb.clone()).unwrap();
    pair.prepare(&model).unwrap();
    // No history: the common normal of the two axes (+-z).
    let (sep, j) = row(&mut pair, &state);
    assert!(sep.touching);
    assert!((sep.distance + 0.03).abs() < 1e-15, "{}", sep.distance);
    assert!(
        (sep.normal.abs() - Vector3::z()).norm() < 1e-15,
        "{:?}",
        sep.normal
    );
    assert!(j.iter().all(|v| v.is_finite()));
    // b slid 1.5 m along y: b's segment starts 0.5 m from a's axis, the
    // normal from b to a is -y.
    let mut pair = ShapePair::new(sa.clone(), sb.clone()).unwrap();
    pair.prepare(&model).unwrap();
    state.update(&[0.0, 1.5, 0.0]).unwrap();
    let (apart, _) = row(&mut pair, &state);
    assert!(!apart.touching && (apart.distance - 0.47).abs() < 1e-12);
    assert!(
        (apart.normal + Vector3::y()).norm() < 1e-15,
        "{:?}",
        apart.normal
    );
    // Back at contact: the last normal is kept (the one-sided limit of
    // the path), not the common normal.
    state.update(&[0.0, 0.0, 0.0]).unwrap();
    let (contact, j) = row(&mut pair, &state);
    assert!(contact.touching);
    assert_eq!(contact.normal, apart.normal);
    // Moving b further along +y separates them at rate 1 along that normal
    // (d grows when B moves against n): J_d = n^T (J_A - J_B).
    assert!((j[1] - 1.0).abs() < 1e-12, "{j:?}");
}

#[test]
fn parallel_overlapping_capsules_have_the_right_distance_and_a_finite_row() {
    // Both axes along x, b's 0.05 m away along y, overlapping on [0, 1].
    let (model, state, a, b) = setup(&[0.0, 0.05, 0.0]);
    let sa = Shape::capsule(at(a, -1.0, 0.0, 0.0), at(a, 1.0, 0.0, 0.0), 0.01).unwrap();
    let sb = Shape::capsule(at(b, 0.0, 0.0, 0.0), at(b, 3.0, 0.0, 0.0), 0.01).unwrap();
    let mut pair = ShapePair::new(sa.clone(), sb.clone()).unwrap();
    pair.prepare(&model).unwrap();
    let (sep, j) = row(&mut pair, &state);
    assert!(!sep.unique);
    assert!((sep.distance - 0.03).abs() < 1e-15);
    // The middle of the overlap [0, 1] on a: x = 0.5.
    assert!(
        (sep.axis_a - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12,
        "{:?}",
        sep.axis_a
    );
    // Translations: a along x changes nothing, b along y moves away 1:1.
    assert!(j[0].abs() < 1e-12 && (j[1] - 1.0).abs() < 1e-12, "{j:?}");
    assert!(j.iter().all(|v| v.is_finite()));
}

#[test]
fn a_zero_length_capsule_is_a_sphere() {
    let (model, state, a, b) = setup(&[0.3, -0.2, 0.7]);
    let line = Shape::capsule(at(a, -1.0, 0.0, 0.0), at(a, 1.0, 0.5, 0.0), 0.01).unwrap();
    let point = at(b, 0.2, 0.3, 0.1);
    let as_capsule = Shape::capsule(point, point, 0.02).unwrap();
    let as_sphere = Shape::sphere(point, 0.02).unwrap();
    let mut p1 = ShapePair::new(line.clone(), as_capsule.clone()).unwrap();
    let mut p2 = ShapePair::new(line.clone(), as_sphere.clone()).unwrap();
    p1.prepare(&model).unwrap();
    p2.prepare(&model).unwrap();
    let ((s1, j1), (s2, j2)) = (row(&mut p1, &state), row(&mut p2, &state));
    assert_eq!(s1.distance, s2.distance);
    assert_eq!(j1, j2);
}

#[test]
fn bad_shapes_and_settings_are_typed_errors() {
    let (model, state, a, b) = setup(&[0.0, 0.0, 0.0]);
    let base = model.base();
    let plane = Shape::plane(base, Vector3::zeros(), Vector3::z()).unwrap();
    let line = Shape::line(a, at(a, 1.0, 0.0, 0.0)).unwrap();
    let ball = Shape::sphere(b, 0.01).unwrap();
    fn invalid<E: Into<TaskError>>(r: Result<(), E>) -> bool {
        matches!(
            r.map_err(Into::into),
            Err(TaskError::InvalidParameter { .. })
        )
    }
    assert!(invalid(
        ShapePair::new(plane.clone(), plane.clone()).map(|_| ())
    ));
    assert!(invalid(
        ShapePair::new(line.clone(), plane.clone()).map(|_| ())
    ));
    assert!(invalid(
        ShapePair::new(plane.clone(), line.clone()).map(|_| ())
    ));
    assert!(invalid(Shape::sphere(a, -1.0).map(|_| ())));
    assert!(invalid(Shape::sphere(a, f64::NAN).map(|_| ())));
    assert!(invalid(
        Shape::capsule(a, at(a, f64::INFINITY, 0.0, 0.0), 0.1).map(|_| ())
    ));
    assert!(invalid(
        Shape::plane(base, Vector3::zeros(), Vector3::zeros()).map(|_| ())
    ));
    assert!(invalid(
        Shape::plane(base, Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 1.0)).map(|_| ())
    ));
    assert!(invalid(Shape::line(a, a).map(|_| ())));
    // The enum's fields skip the constructors: the pair checks again.
    let raw = Shape::Sphere {
        center: a,
        radius: -0.1,
    };
    assert!(invalid(
        ShapePair::new(raw.clone(), ball.clone()).map(|_| ())
    ));
    let tilted = Shape::Plane {
        frame: base,
        point: Vector3::zeros(),
        normal: Vector3::z() * 4.0,
    };
    let mut pair = ShapePair::new(ball.clone(), tilted.clone()).unwrap();
    pair.prepare(&model).unwrap();
    assert!(
        (pair.separation(&state).unwrap().distance - (0.0 - 0.01)).abs() < 1e-15,
        "normal normalised"
    );
    assert!(invalid(
        DistanceConstraint::new(ball.clone(), plane.clone(), f64::NAN).map(|_| ())
    ));
    let c = DistanceConstraint::new(ball.clone(), plane.clone(), 0.01).unwrap();
    assert!(invalid(c.clone().with_influence(0.01).map(|_| ())));
    assert!(invalid(c.clone().with_influence(f64::NAN).map(|_| ())));
    assert!(matches!(
        c.clone().with_gain(0.0),
        Err(TaskError::InvalidGain { .. })
    ));
    assert!(matches!(
        c.clone().with_gain(f64::INFINITY),
        Err(TaskError::InvalidGain { .. })
    ));
    assert!(matches!(
        c.clone().soft(-1.0),
        Err(TaskError::InvalidWeight { .. })
    ));
    // Used without prepare: a typed error, not an index panic.
    let mut unprepared = c.clone();
    let zeros = [0.0; 3];
    let ctx = ConstraintContext {
        state: &state,
        dt: 0.002,
        previous_qdot: &zeros,
    };
    let (mut m, mut lo, mut hi) = (Mat::zeros(1, 3), [0.0], [0.0]);
    let r = unprepared.evaluate(
        &ctx,
        ConstraintRows {
            a: m.as_mut(),
            lower: &mut lo,
            upper: &mut hi,
        },
    );
    assert!(matches!(r, Err(TaskError::WrongLength { .. })), "{r:?}");
    // A camera margin that leaves no image.
    let camera = PinholeCamera::new(b.frame, 100.0, 100.0, 50.0, 40.0, 100.0, 80.0).unwrap();
    assert!(invalid(
        KeepInViewConstraint::new(camera, a, 40.0).map(|_| ())
    ));
    assert!(invalid(
        KeepInViewConstraint::new(camera, a, -1.0).map(|_| ())
    ));
    assert!(KeepInViewConstraint::new(camera, a, 39.0).is_ok());
    // Shapes on another model's frames are refused when the hierarchy is built.
    let other = Model::from_urdf_str(URDF).unwrap();
    let mut builder = Hqp::builder(&other);
    builder.constraint(0, c);
    assert!(matches!(
        builder.build(HqpSettings::default()),
        Err(SolveError::InvalidItem { .. })
    ));
}

#[test]
fn a_point_behind_the_camera_is_reported_as_the_image_task_reports_it() {
    let (model, state, a, b) = setup(&[0.0, 0.0, 0.0]);
    // The camera on b looks along b's z; the point on a is at z = -1.
    let camera = PinholeCamera::new(b.frame, 100.0, 100.0, 50.0, 40.0, 100.0, 80.0).unwrap();
    let mut c = KeepInViewConstraint::new(camera, at(a, 0.0, 0.0, -1.0), 5.0).unwrap();
    c.prepare(&model).unwrap();
    let zeros = [0.0; 3];
    let ctx = ConstraintContext {
        state: &state,
        dt: 0.002,
        previous_qdot: &zeros,
    };
    let (mut m, mut lo, mut hi) = (Mat::zeros(2, 3), [0.0; 2], [0.0; 2]);
    let r = c.evaluate(
        &ctx,
        ConstraintRows {
            a: m.as_mut(),
            lower: &mut lo,
            upper: &mut hi,
        },
    );
    assert!(matches!(r, Err(TaskError::BehindCamera { .. })), "{r:?}");
    assert!(c.last_projection().is_none());
}
