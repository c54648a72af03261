//! Every task and constraint row of the crate against central finite
//! differences over random configurations.
//!
//! * Frame, pose, relative and posture tasks on random trees (revolute,
//!   continuous, prismatic, fixed and mimic joints; fixed, free-flyer and
//!   planar roots), with differences taken on the configuration manifold
//!   (`q± = integrate(q, ±h e_i)`), so the Jacobians are checked in `v`.
//! * The surgical tasks and the insertion-depth constraint on the VS050 with
//!   an endoscope, near the paper trial's configuration (where they are
//!   defined).
//! * The joint-limit constraints: their rows are `v` itself, their bounds
//!   follow `q` as documented.
//!
//! * Distance rows (`DistanceTask`, `DistanceConstraint`) between random
//!   shapes (spheres, capsules, capsules across two frames, lines, planes)
//!   on random frames of random trees, plus the hard cases built on
//!   purpose: near-parallel capsules and axes 1 um to 100 um apart (with a
//!   step scaled to the distance).
//! * The keep-in-view rows (camera and point on different frames, so both
//!   motions enter) and the RCM task's step correction against a second
//!   difference.
//! * The view tasks of the surgeon's view (issue 26): the horizon (roll
//!   about the optical axis against a random reference direction, away
//!   from its singular cone), the image centroid and spread of two or
//!   three points on frames other than the camera's, and the dead-band
//!   rows (box and circle) with their bounds.
//!
//! * The centre-of-mass task (every subset of axes) on random trees with
//!   random link masses (some links massless, some of zero mass), its
//!   centre of mass also against the mass-weighted mean of the link
//!   centres placed by the frame poses.
//!
//! `every_exported_task_and_constraint_is_covered` reads the crate's
//! `pub use` lists: a new task or constraint cannot be exported without
//! being added here.

mod common;

use std::sync::Arc;

use common::{Lcg, Mount, endoscope};
use faer::Mat;
use hqp::constraints::{
    Constraint, ConstraintContext, ConstraintRows, DeadBandZone, DistanceConstraint,
    ImageDeadBandConstraint, InsertionDepthConstraint, JointAccelerationLimit, JointPositionLimit,
    JointVelocityLimit, KeepInViewConstraint,
};
use hqp::geometry::{Shape, ShapePair};
use hqp::model::{FrameId, KinematicState, Model, RootJoint, UrdfOptions};
use hqp::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use hqp::tasks::{
    CenterOfMassTask, DistanceTask, FrameOrientationTask, FramePoint, FramePoseTask,
    FramePositionTask, HorizonTask, ImageCentroidTask, ImagePointMotion, ImagePointTask,
    ImageSpreadTask, ImageTarget, InsertionDepthTask, PinholeCamera, PoseAxes, PostureTask,
    RcmForm, RcmTask, RelativeFramePoseTask, RelativePositionTask, Task, TickContext,
};
use proptest::prelude::*;

const H: f64 = 1e-6;
const TOL: f64 = 1e-6;

/// The task and constraint types this file checks.
const COVERED: &[&str] = &[
    "FramePositionTask",
    "FrameOrientationTask",
    "FramePoseTask",
    "RelativePositionTask",
    "RelativeFramePoseTask",
    "PostureTask",
    "RcmTask",
    "InsertionDepthTask",
    "ImagePointTask",
    "InsertionDepthConstraint",
    "JointPositionLimit",
    "JointVelocityLimit",
    "JointAccelerationLimit",
    "DistanceTask",
    "DistanceConstraint",
    "KeepInViewConstraint",
    "HorizonTask",
    "ImageCentroidTask",
    "ImageSpreadTask",
    "ImageDeadBandConstraint",
    "CollisionConstraint",
    "CenterOfMassTask",
];

fn tree(seed: u64, links: usize, root: usize) -> Arc<Model> {
    let root = [RootJoint::Fixed, RootJoint::FreeFlyer, RootJoint::Planar][root];
    let xml = common::random_tree_urdf(seed, links);
    let options = UrdfOptions::new().with_root_joint(root);
    Arc::new(Model::from_urdf_str_with_options(&xml, &options).expect("random tree loads"))
}

/// The largest difference between a task's Jacobian at `q` and the central
/// differences of its error along each direction of `v`.
fn fd_error(task: &mut dyn Task, model: &Arc<Model>, q: &[f64]) -> f64 {
    common::task_fd_error(task, model, q, H)
}

fn pose(model: &Arc<Model>, q: &[f64], frame: FrameId) -> Isometry3<f64> {
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    *state.frame_pose(frame).unwrap()
}

/// `t` moved by a random twist: translation up to 0.5 m, rotation up to
/// 2.5 rad (the pose errors are defined below pi).
fn near(t: &Isometry3<f64>, rng: &mut Lcg) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
    );
    let angle = rng.range(0.0, 2.5);
    let rotation = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
    let shift = Vector3::new(
        rng.range(-0.5, 0.5),
        rng.range(-0.5, 0.5),
        rng.range(-0.5, 0.5),
    );
    t * Isometry3::from_parts(Translation3::from(shift), rotation)
}

fn frame(model: &Model, rng: &mut Lcg) -> FrameId {
    let names: Vec<String> = model.frame_names().map(str::to_owned).collect();
    let i = (rng.range(0.0, names.len() as f64) as usize).min(names.len() - 1);
    model.frame_id(&names[i]).unwrap()
}

/// Two different frames.
fn two_frames(model: &Model, rng: &mut Lcg) -> (FrameId, FrameId) {
    let a = frame(model, rng);
    loop {
        let b = frame(model, rng);
        if b != a {
            return (a, b);
        }
    }
}

fn random_point(rng: &mut Lcg) -> Vector3<f64> {
    Vector3::new(
        rng.range(-0.3, 0.3),
        rng.range(-0.3, 0.3),
        rng.range(-0.3, 0.3),
    )
}

/// A random shape of `kind` on random frames: 0 sphere, 1 capsule on one
/// frame, 2 capsule whose ends sit on two frames, 3 line, 4 plane.
fn random_shape(kind: usize, model: &Model, rng: &mut Lcg) -> Shape {
    let on = |rng: &mut Lcg| FramePoint::new(frame(model, rng), random_point(rng));
    let radius = rng.range(0.0, 0.05);
    match kind {
        0 => Shape::sphere(on(rng), radius).unwrap(),
        1 => {
            let f = frame(model, rng);
            let (a, b) = (random_point(rng), random_point(rng));
            Shape::capsule(FramePoint::new(f, a), FramePoint::new(f, b), radius).unwrap()
        }
        2 => Shape::capsule(on(rng), on(rng), radius).unwrap(),
        3 => {
            let f = frame(model, rng);
            let (a, b) = (random_point(rng), random_point(rng));
            Shape::line(FramePoint::new(f, a), FramePoint::new(f, b)).unwrap()
        }
        _ => Shape::plane(frame(model, rng), random_point(rng), random_point(rng)).unwrap(),
    }
}

/// `DistanceTask`'s Jacobian against central differences with step `h`,
/// relative to the largest entry (distances of trees up to metres).
fn distance_fd_error(a: &Shape, b: &Shape, model: &Arc<Model>, q: &[f64], h: f64) -> f64 {
    let mut task = DistanceTask::new(a.clone(), b.clone(), 0.0).unwrap();
    common::task_fd_error(&mut task, model, q, h)
}

/// The separation of `a` and `b` at `q`.
fn separation(a: &Shape, b: &Shape, model: &Arc<Model>, q: &[f64]) -> hqp::geometry::Separation {
    let mut pair = ShapePair::new(a.clone(), b.clone()).unwrap();
    pair.prepare(model).unwrap();
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    pair.separation(&state).unwrap()
}

/// The point `p` (base frame) in `frame`'s coordinates at `q`.
fn to_frame(model: &Arc<Model>, q: &[f64], frame: FrameId, p: &Vector3<f64>) -> Vector3<f64> {
    pose(model, q, frame)
        .inverse_transform_point(&Point3::from(*p))
        .coords
}

/// A unit vector orthogonal to `d`.
fn orthogonal(d: &Vector3<f64>, rng: &mut Lcg) -> Vector3<f64> {
    let r = random_point(rng) + Vector3::new(0.01, 0.02, 0.03);
    let o = r - d * (d.dot(&r) / d.norm_squared());
    o.normalize()
}

/// A random solid on a random frame: 0 box, 1 cylinder, 2 the convex hull
/// of 8 to 40 random points (a mesh's hull), each at a random origin.
fn random_solid(kind: usize, model: &Model, rng: &mut Lcg) -> Shape {
    let f = frame(model, rng);
    let origin = near(&Isometry3::identity(), rng);
    let size = |rng: &mut Lcg| rng.range(0.02, 0.3);
    match kind {
        0 => Shape::cuboid(f, origin, Vector3::new(size(rng), size(rng), size(rng))).unwrap(),
        1 => Shape::cylinder(f, origin, size(rng) * 0.5, size(rng)).unwrap(),
        _ => {
            let n = 8 + (rng.range(0.0, 32.0) as usize);
            let points: Vec<Vector3<f64>> = (0..n).map(|_| random_point(rng) * 0.5).collect();
            let hull =
                std::sync::Arc::new(hqp::geometry::ConvexHull::from_points(&points).unwrap());
            Shape::convex(f, origin, hull).unwrap()
        }
    }
}

/// The distance of `a` and `b` at `q`.
fn distance_at(a: &Shape, b: &Shape, model: &Arc<Model>, q: &[f64]) -> f64 {
    separation(a, b, model, q).distance
}

/// The central difference (step `h`) of the distance of `a` and `b` along
/// joint `i` at `q`, or `None` at a kink (a witness-point switch: the
/// one-sided slopes differ by more than curvature can make them).
fn distance_slope(
    a: &Shape,
    b: &Shape,
    model: &Arc<Model>,
    q: &[f64],
    i: usize,
    h: f64,
) -> Option<f64> {
    let mut dir = vec![0.0; model.nv()];
    dir[i] = 1.0;
    let mut qp = vec![0.0; model.nq()];
    let mut at = |t: f64| {
        model.integrate(q, &dir, t, &mut qp).unwrap();
        distance_at(a, b, model, &qp)
    };
    let (dp, dm, d0) = (at(h), at(-h), at(0.0));
    ((dp - d0) / h - (d0 - dm) / h)
        .abs()
        .le(&1e-2)
        .then_some((dp - dm) / (2.0 * h))
}

/// The finite-difference tolerance of a distance row: 1e-5, and 3e-4 with a
/// cylinder (GJK's distance on its curved side is good to ~1e-8 m only:
/// linear convergence, the simplex stalls near rounding, see
/// `geometry::solid`; up to 1.7e-4 in a difference quotient of step 1e-4
/// over 5000 cylinder-cylinder cases).
fn solid_tolerance(a: &Shape, b: &Shape) -> f64 {
    let cylinder = |s: &Shape| matches!(s, Shape::Cylinder { .. });
    if cylinder(a) || cylinder(b) {
        3e-4
    } else {
        1e-5
    }
}

proptest! {
    #![proptest_config(common::config(48))]

    /// Every pair of shape kinds on random frames of random trees.
    #[test]
    fn distance_rows_between_random_shapes(
        seed in any::<u64>(), links in 3usize..10, root in 0usize..3,
        kind_a in 0usize..4, kind_b in 0usize..5,
    ) {
        let model = tree(seed, links, root);
        let mut rng = Lcg(seed ^ 0xd157);
        let q = common::random_configuration(&model, &mut rng);
        let (a, b) = (random_shape(kind_a, &model, &mut rng), random_shape(kind_b, &model, &mut rng));
        prop_assume!(ShapePair::new(a.clone(), b.clone()).is_ok());
        let sep = separation(&a, &b, &model, &q);
        // Where the distance is smooth: axes apart (the curvature of a
        // distance is ~ 1/d) and a unique closest pair.
        let axis = sep.distance + a.radius() + b.radius();
        let plane = matches!(b, Shape::Plane { .. });
        prop_assume!(sep.unique && (plane || axis > 1e-2));
        let err = distance_fd_error(&a, &b, &model, &q, H);
        prop_assert!(err < TOL, "{kind_a} vs {kind_b}: {err:e} (d = {})", sep.distance);
        // Swapping the pair changes nothing but the normal's sign.
        let swapped = separation(&b, &a, &model, &q);
        prop_assert!((swapped.distance - sep.distance).abs() < 1e-12);
        prop_assert!((swapped.normal + sep.normal).norm() < 1e-12);
    }

    /// Boxes, cylinders and convex hulls against every other kind (GJK;
    /// EPA where they overlap): the row is the derivative of the signed
    /// distance, away from witness-point switches (where the distance has
    /// a kink: the forward and backward differences disagree, and the
    /// case is skipped). Step 1e-4: GJK's distance is exact to about 1e-12
    /// m on polytopes but only to about 1e-10 m on a cylinder's curved side
    /// (restarted, see `geometry::solid`), which a 1e-6 step would turn
    /// into 1e-4 of noise; the central difference's own error is then
    /// `h^2 / 6` times the distance's third derivative (~1/d^2 at most).
    #[test]
    fn distance_rows_with_solids(
        seed in any::<u64>(), links in 3usize..10,
        kind_a in 0usize..3, kind_b in 0usize..8,
    ) {
        let model = tree(seed, links, 0);
        let mut rng = Lcg(seed ^ 0x5011d);
        let q = common::random_configuration(&model, &mut rng);
        let a = random_solid(kind_a, &model, &mut rng);
        let b = if kind_b < 5 { random_shape(kind_b, &model, &mut rng) } else { random_solid(kind_b - 5, &model, &mut rng) };
        prop_assume!(ShapePair::new(a.clone(), b.clone()).is_ok());
        let sep = separation(&a, &b, &model, &q);
        // Away from contact (the normal flips there) and from kinks.
        prop_assume!(sep.distance.abs() > 1e-2);
        let h = 1e-4;
        let nv = model.nv();
        let mut task = DistanceTask::new(a.clone(), b.clone(), 0.0).unwrap();
        task.prepare(&model).unwrap();
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let (mut e, mut jac) = ([0.0], Mat::zeros(1, nv));
        task.evaluate(&state, &mut e, jac.as_mut()).unwrap();
        let mut worst = 0.0f64;
        for i in 0..nv {
            let slope = distance_slope(&a, &b, &model, &q, i, h);
            prop_assume!(slope.is_some());
            worst = worst.max((jac[(0, i)] - slope.unwrap_or(0.0)).abs());
        }
        let tol = solid_tolerance(&a, &b);
        prop_assert!(worst < tol, "{kind_a} vs {kind_b}: {worst:e} (d = {})", sep.distance);
    }

    /// A collision set over random solids and spheres: each row holding a
    /// pair is the derivative of that pair's signed distance (central
    /// differences, kinks skipped as above), its bound the damper.
    #[test]
    fn collision_set_rows(seed in any::<u64>(), links in 4usize..10) {
        use hqp::geometry::{AllowedCollisions, NamedShape};
        let model = tree(seed, links, 0);
        let mut rng = Lcg(seed ^ 0xc0111);
        let q = common::random_configuration(&model, &mut rng);
        let shapes: Vec<NamedShape> = (0..6)
            .map(|i| {
                let s = if i % 3 == 2 { random_shape(0, &model, &mut rng) } else { random_solid(i % 3, &model, &mut rng) };
                NamedShape::new(format!("s{i}"), s)
            })
            .collect();
        let mut set = hqp::constraints::CollisionConstraint::self_collision(
            &model, shapes.clone(), &AllowedCollisions::new(), 15, 0.0,
        ).unwrap().with_detection_distance(1e3).unwrap();
        set.prepare(&model).unwrap();
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let nv = model.nv();
        let zeros = vec![0.0; nv];
        let ctx = ConstraintContext { state: &state, dt: 0.002, previous_qdot: &zeros };
        let (mut rows, mut lo, mut hi) = (Mat::zeros(15, nv), vec![f64::NEG_INFINITY; 15], vec![f64::INFINITY; 15]);
        set.evaluate(&ctx, ConstraintRows { a: rows.as_mut(), lower: &mut lo, upper: &mut hi }).unwrap();
        let shape = |name: &str| shapes.iter().find(|s| s.name == name).unwrap().shape.clone();
        let h = 1e-4;
        for p in set.pairs() {
            let (a, b) = (shape(p.a), shape(p.b));
            if p.separation.distance.abs() < 1e-2 {
                continue;
            }
            let rate = hqp::constraints::CollisionConstraint::DEFAULT_GAIN;
            prop_assert!((lo[p.row] + rate * p.separation.distance).abs() < 1e-12 * (1.0 + lo[p.row].abs()));
            for i in 0..nv {
                let Some(fd) = distance_slope(&a, &b, &model, &q, i, h) else {
                    continue; // a witness switch
                };
                let tol = solid_tolerance(&a, &b);
                prop_assert!((rows[(p.row, i)] - fd).abs() < tol, "{}-{} col {i}: {} vs {fd}", p.a, p.b, rows[(p.row, i)]);
            }
        }
    }

    /// Capsules 1e-4 to 1e-2 rad from parallel, 5 to 50 mm apart, on two
    /// frames of a random tree: the closest pair slides far along the axes
    /// for a small rotation, but the row stays the derivative.
    #[test]
    fn distance_rows_of_near_parallel_capsules(
        seed in any::<u64>(), links in 3usize..10,
        angle in 1e-4f64..1e-2, gap in 5e-3f64..5e-2, overlap in 0.1f64..0.9,
    ) {
        let model = tree(seed, links, 0);
        let mut rng = Lcg(seed ^ 0x9a7a);
        let q = common::random_configuration(&model, &mut rng);
        let (fa, fb) = two_frames(&model, &mut rng);
        let (p0, dir) = (random_point(&mut rng), random_point(&mut rng).normalize() * 0.3);
        let side = orthogonal(&dir, &mut rng);
        let tilt = UnitQuaternion::from_axis_angle(&hqp::nalgebra::Unit::new_normalize(dir.cross(&side)), angle);
        let q0 = p0 + side * gap + dir * overlap;
        let q1 = q0 + tilt * dir;
        let a = Shape::capsule(
            FramePoint::new(fa, to_frame(&model, &q, fa, &p0)),
            FramePoint::new(fa, to_frame(&model, &q, fa, &(p0 + dir))),
            0.0025,
        ).unwrap();
        let b = Shape::capsule(
            FramePoint::new(fb, to_frame(&model, &q, fb, &q0)),
            FramePoint::new(fb, to_frame(&model, &q, fb, &q1)),
            0.005,
        ).unwrap();
        let sep = separation(&a, &b, &model, &q);
        prop_assert!(sep.distance > gap * 0.5 - 0.0075 - 1e-9);
        // Second derivatives grow like 1 / (gap * angle): a step to match.
        let h = (1e-3 * gap * angle).max(1e-9);
        let err = distance_fd_error(&a, &b, &model, &q, h);
        prop_assert!(err < 1e-5, "angle {angle:e}, gap {gap}: {err:e}");
    }

    /// Axes that cross 1 um to 100 um apart (capsules deep in each other):
    /// the row is still the derivative of the distance, with a step well
    /// below the distance.
    #[test]
    fn distance_rows_near_touching_axes(
        seed in any::<u64>(), links in 3usize..10, gap in 1e-6f64..1e-4, sphere in any::<bool>(),
    ) {
        let model = tree(seed, links, 0);
        let mut rng = Lcg(seed ^ 0x7a7a);
        let q = common::random_configuration(&model, &mut rng);
        let (fa, fb) = two_frames(&model, &mut rng);
        let (p0, dir) = (random_point(&mut rng), random_point(&mut rng).normalize() * 0.2);
        let other = orthogonal(&dir, &mut rng);
        let normal = dir.cross(&other).normalize();
        let centre = p0 + dir * 0.5;
        let a = Shape::capsule(
            FramePoint::new(fa, to_frame(&model, &q, fa, &p0)),
            FramePoint::new(fa, to_frame(&model, &q, fa, &(p0 + dir))),
            0.0025,
        ).unwrap();
        let near = centre + normal * gap;
        let b = if sphere {
            Shape::sphere(FramePoint::new(fb, to_frame(&model, &q, fb, &near)), 0.005).unwrap()
        } else {
            Shape::capsule(
                FramePoint::new(fb, to_frame(&model, &q, fb, &(near - other * 0.1))),
                FramePoint::new(fb, to_frame(&model, &q, fb, &(near + other * 0.1))),
                0.005,
            ).unwrap()
        };
        let sep = separation(&a, &b, &model, &q);
        prop_assert!((sep.distance + 0.0075 - gap).abs() < 1e-9 * (1.0 + gap), "{sep:?}");
        prop_assert!(!sep.touching);
        let err = distance_fd_error(&a, &b, &model, &q, gap * 1e-3);
        prop_assert!(err < 1e-5, "gap {gap:e}: {err:e}");
    }

    /// The constraint's row is the task's Jacobian; its bound is the damper
    /// `-min(eta, 1/dt) (d - d_safe)` inside the influence distance and
    /// nothing (no coefficients, infinite bounds) beyond it.
    #[test]
    fn distance_constraint_rows_and_bounds(
        seed in any::<u64>(), links in 3usize..10, kind_a in 0usize..3, kind_b in 0usize..5,
        gain in 0.1f64..2000.0, margin in -0.5f64..0.5,
    ) {
        let model = tree(seed, links, 0);
        let mut rng = Lcg(seed ^ 0xc0c0);
        let q = common::random_configuration(&model, &mut rng);
        let (a, b) = (random_shape(kind_a, &model, &mut rng), random_shape(kind_b, &model, &mut rng));
        let sep = separation(&a, &b, &model, &q);
        let d_safe = sep.distance - margin.abs() * 0.5;
        let influence = d_safe + margin.abs() + 1e-3 * margin.signum();
        let dt = 0.002;
        let mut c = DistanceConstraint::new(a.clone(), b.clone(), d_safe).unwrap()
            .with_influence(influence.max(d_safe + 1e-6)).unwrap()
            .with_gain(gain).unwrap();
        c.prepare(&model).unwrap();
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let nv = model.nv();
        let zeros = vec![0.0; nv];
        let ctx = ConstraintContext { state: &state, dt, previous_qdot: &zeros };
        let (mut row, mut lo, mut hi) = (Mat::zeros(1, nv), [f64::NEG_INFINITY], [f64::INFINITY]);
        c.evaluate(&ctx, ConstraintRows { a: row.as_mut(), lower: &mut lo, upper: &mut hi }).unwrap();
        prop_assert_eq!(hi[0], f64::INFINITY);
        if sep.distance < c.influence() {
            let mut task = DistanceTask::new(a, b, 0.0).unwrap();
            task.prepare(&model).unwrap();
            let (mut e, mut jac) = ([0.0], Mat::zeros(1, nv));
            task.evaluate(&state, &mut e, jac.as_mut()).unwrap();
            for j in 0..nv {
                prop_assert_eq!(row[(0, j)], jac[(0, j)]);
            }
            let expect = -gain.min(1.0 / dt) * (sep.distance - d_safe);
            prop_assert!((lo[0] - expect).abs() <= 1e-12 * (1.0 + expect.abs()), "{} vs {expect}", lo[0]);
        } else {
            prop_assert_eq!(lo[0], f64::NEG_INFINITY);
            prop_assert!((0..nv).all(|j| row[(0, j)] == 0.0));
        }
    }

    /// Keep-in-view rows are the derivative of the point's pixel, with the
    /// camera and the point on different frames (both move), and the bounds
    /// are the damped pixels left to each margin.
    #[test]
    fn keep_in_view_rows(
        seed in any::<u64>(), links in 3usize..10,
        xy in prop::array::uniform2(-0.8f64..0.8), depth in 0.05f64..0.5, gain in 0.1f64..1000.0,
    ) {
        let model = tree(seed, links, 0);
        let mut rng = Lcg(seed ^ 0xca3e);
        let q = common::random_configuration(&model, &mut rng);
        let (fc, fp) = two_frames(&model, &mut rng);
        let camera = PinholeCamera::new(fc, 1100.0, 1000.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap();
        let world = (pose(&model, &q, fc) * Point3::new(xy[0] * depth, xy[1] * depth, depth)).coords;
        let point = FramePoint::new(fp, to_frame(&model, &q, fp, &world));
        let dt = 0.002;
        let mut c = KeepInViewConstraint::new(camera, point, 40.0).unwrap().with_gain(gain).unwrap();
        c.prepare(&model).unwrap();
        let nv = model.nv();
        let probe = c.clone();
        let pixel_at = |q: &[f64]| {
            let mut st = KinematicState::new(model.clone());
            st.update(q).unwrap();
            probe.projection(&st).unwrap().pixel
        };
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let zeros = vec![0.0; nv];
        let ctx = ConstraintContext { state: &state, dt, previous_qdot: &zeros };
        let (mut rows, mut lo, mut hi) = (Mat::zeros(2, nv), [0.0; 2], [0.0; 2]);
        c.evaluate(&ctx, ConstraintRows { a: rows.as_mut(), lower: &mut lo, upper: &mut hi }).unwrap();
        let (mut qp, mut qm) = (vec![0.0; model.nq()], vec![0.0; model.nq()]);
        for j in 0..nv {
            let mut dir = vec![0.0; nv];
            dir[j] = 1.0;
            model.integrate(&q, &dir, H, &mut qp).unwrap();
            model.integrate(&q, &dir, -H, &mut qm).unwrap();
            let (up, um) = (pixel_at(&qp), pixel_at(&qm));
            for r in 0..2 {
                let fd = (up[r] - um[r]) / (2.0 * H);
                prop_assert!((fd - rows[(r, j)]).abs() < TOL * 1e4 * (1.0 + fd.abs() * 1e-3),
                    "row {r}, joint {j}: {} vs {fd}", rows[(r, j)]);
            }
        }
        let [u, v] = pixel_at(&q);
        let rate = gain.min(1.0 / dt);
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * (1.0 + y.abs());
        prop_assert!(close(lo[0], -rate * (u - 40.0)) && close(hi[0], rate * (2048.0 - 40.0 - u)));
        prop_assert!(close(lo[1], -rate * (v - 40.0)) && close(hi[1], rate * (1088.0 - 40.0 - v)));
    }

    /// The horizon task's row is the derivative of the roll, for a random
    /// reference direction and roll target, away from the singular cone
    /// (where the task writes zeros, checked too) and from the wrap at pi.
    #[test]
    fn horizon_task(
        seed in any::<u64>(), links in 3usize..10, root in 0usize..3,
        reference in prop::array::uniform3(-1.0f64..1.0), target in -3.0f64..3.0,
    ) {
        let model = tree(seed, links, root);
        let mut rng = Lcg(seed ^ 0x4012);
        let q = common::random_configuration(&model, &mut rng);
        let fc = frame(&model, &mut rng);
        let camera = PinholeCamera::new(fc, 1100.0, 1000.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap();
        let g = Vector3::from(reference);
        prop_assume!(g.norm() > 0.1);
        let mut task = HorizonTask::new(camera, g).unwrap().with_roll_target(target).unwrap();
        task.prepare(&model).unwrap();
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let g_c = pose(&model, &q, fc).rotation.inverse() * g.normalize();
        let tilt = g_c.x.hypot(g_c.y);
        let roll = task.roll(&state).unwrap();
        if tilt <= HorizonTask::DEFAULT_SINGULAR_ANGLE.sin() {
            prop_assert!(roll.is_none());
            let (mut e, mut jac) = ([1.0], Mat::zeros(1, model.nv()));
            task.evaluate(&state, &mut e, jac.as_mut()).unwrap();
            prop_assert!(e[0] == 0.0 && (0..model.nv()).all(|j| jac[(0, j)] == 0.0));
            return Ok(());
        }
        prop_assume!(tilt > 0.2);
        let roll = roll.unwrap();
        prop_assert!((roll - g_c.x.atan2(g_c.y)).abs() < 1e-12);
        let e = roll - target;
        let wrapped = (e + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        prop_assume!(wrapped.abs() < 3.0);
        let err = fd_error(&mut task, &model, &q);
        prop_assert!(err < TOL * (1.0 / (tilt * tilt)), "horizon: {err:e} rad/rad at tilt {tilt}");
    }

    /// The image centroid and spread tasks of two or three points on frames
    /// other than the camera's (so both motions enter), and the dead-band
    /// rows (box and circle): the derivatives of the pixels, of the radius
    /// from the centre, and their bounds.
    #[test]
    fn multi_point_view_rows(
        seed in any::<u64>(), links in 3usize..10,
        xy in prop::collection::vec(prop::array::uniform2(-0.8f64..0.8), 3),
        depth in prop::collection::vec(0.05f64..0.5, 3), count in 2usize..4,
        activation in 5.0f64..2000.0, gain in 0.1f64..1000.0,
    ) {
        let model = tree(seed, links, 0);
        let mut rng = Lcg(seed ^ 0x7a11);
        let q = common::random_configuration(&model, &mut rng);
        let fc = frame(&model, &mut rng);
        let camera = PinholeCamera::new(fc, 1100.0, 1000.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap();
        let points: Vec<FramePoint> = (0..count)
            .map(|i| {
                let fp = loop {
                    let f = frame(&model, &mut rng);
                    if f != fc { break f; }
                };
                let d = depth[i];
                let world = (pose(&model, &q, fc) * Point3::new(xy[i][0] * d, xy[i][1] * d, d)).coords;
                FramePoint::new(fp, to_frame(&model, &q, fp, &world))
            })
            .collect();
        // Pixels ~1e3 px, Jacobians up to ~1e4 px/rad: relative tolerance.
        let pixel_tol = |j: f64| TOL * 1e4 * (1.0 + j.abs() * 1e-3);
        let mut centroid = ImageCentroidTask::new(camera, &points).unwrap();
        let err = fd_error(&mut centroid, &model, &q);
        prop_assert!(err < pixel_tol(1e4), "centroid: {err:e} px/rad");
        let mut spread = ImageSpreadTask::new(camera, &points, 0.3).unwrap();
        let err = fd_error(&mut spread, &model, &q);
        prop_assert!(err < pixel_tol(1e4), "spread: {err:e} px/rad");
        // `ImagePointMotion::Static` leaves the points' motion out: its
        // Jacobian is the derivative for points that stand still (on the
        // fixed root), and differs from the tracked one for points that move.
        let root = model.frame_id("l0").unwrap();
        let still: Vec<FramePoint> = points
            .iter()
            .map(|p| {
                let w = pose(&model, &q, p.frame) * Point3::from(p.point);
                FramePoint::new(root, to_frame(&model, &q, root, &w.coords))
            })
            .collect();
        let mut fixed = ImageCentroidTask::new(camera, &still).unwrap().with_point_motion(ImagePointMotion::Static);
        let err = fd_error(&mut fixed, &model, &q);
        prop_assert!(err < pixel_tol(1e4), "static centroid: {err:e} px/rad");
        let mut fixed = ImageSpreadTask::new(camera, &still, 0.3).unwrap().with_point_motion(ImagePointMotion::Static);
        let err = fd_error(&mut fixed, &model, &q);
        prop_assert!(err < pixel_tol(1e4), "static spread: {err:e} px/rad");
        // The spread's value: the RMS radius about the centroid.
        let pixels: Vec<[f64; 2]> = points
            .iter()
            .map(|p| {
                let mut st = KinematicState::new(model.clone());
                st.update(&q).unwrap();
                let w = st.point_position(p.frame, &p.point).unwrap();
                camera.project(&st, &w).unwrap().pixel
            })
            .collect();
        let n = count as f64;
        let c = [pixels.iter().map(|p| p[0]).sum::<f64>() / n, pixels.iter().map(|p| p[1]).sum::<f64>() / n];
        let rms = (pixels.iter().map(|p| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sum::<f64>() / n).sqrt();
        let (mut e, mut jac) = ([0.0], Mat::zeros(1, model.nv()));
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        spread.evaluate(&state, &mut e, jac.as_mut()).unwrap();
        prop_assert!((e[0] - (rms - 0.3 * 1088.0)).abs() < 1e-9 * (1.0 + rms));

        let dt = 0.002;
        let nv = model.nv();
        let zeros = vec![0.0; nv];
        let pixel_at = |q: &[f64]| {
            let mut st = KinematicState::new(model.clone());
            st.update(q).unwrap();
            let w = st.point_position(points[0].frame, &points[0].point).unwrap();
            camera.project(&st, &w).unwrap().pixel
        };
        let (mut qp, mut qm) = (vec![0.0; model.nq()], vec![0.0; model.nq()]);
        let rate = gain.min(1.0 / dt);
        let bound = |left: f64| if left <= activation { rate * left } else { f64::INFINITY };
        let close = |x: f64, y: f64| x == y || (x - y).abs() <= 1e-9 * (1.0 + y.abs());
        let [u, v] = pixel_at(&q);
        for zone in [
            DeadBandZone::Box { half_width: 500.0, half_height: 250.0 },
            DeadBandZone::Circle { radius: 400.0 },
        ] {
            let mut c = ImageDeadBandConstraint::new(camera, points[0], zone).unwrap()
                .with_gain(gain).unwrap().with_activation(activation).unwrap();
            c.prepare(&model).unwrap();
            let m = c.dim();
            let ctx = ConstraintContext { state: &state, dt, previous_qdot: &zeros };
            let (mut rows, mut lo, mut hi) = (Mat::zeros(m, nv), vec![0.0; m], vec![0.0; m]);
            c.evaluate(&ctx, ConstraintRows { a: rows.as_mut(), lower: &mut lo, upper: &mut hi }).unwrap();
            let value = |p: [f64; 2]| -> Vec<f64> {
                match zone {
                    DeadBandZone::Box { .. } => vec![p[0], p[1]],
                    DeadBandZone::Circle { .. } => vec![(p[0] - 1024.0).hypot(p[1] - 544.0)],
                }
            };
            for j in 0..nv {
                let mut dir = vec![0.0; nv];
                dir[j] = 1.0;
                model.integrate(&q, &dir, H, &mut qp).unwrap();
                model.integrate(&q, &dir, -H, &mut qm).unwrap();
                let (vp, vm) = (value(pixel_at(&qp)), value(pixel_at(&qm)));
                for r in 0..m {
                    let fd = (vp[r] - vm[r]) / (2.0 * H);
                    prop_assert!((fd - rows[(r, j)]).abs() < pixel_tol(fd),
                        "{zone:?} row {r}, joint {j}: {} vs {fd}", rows[(r, j)]);
                }
            }
            match zone {
                DeadBandZone::Box { half_width, half_height } => {
                    prop_assert!(close(lo[0], -bound(u - (1024.0 - half_width))));
                    prop_assert!(close(hi[0], bound(1024.0 + half_width - u)));
                    prop_assert!(close(lo[1], -bound(v - (544.0 - half_height))));
                    prop_assert!(close(hi[1], bound(544.0 + half_height - v)));
                }
                DeadBandZone::Circle { radius } => {
                    let r = (u - 1024.0).hypot(v - 544.0);
                    prop_assert_eq!(lo[0], f64::NEG_INFINITY);
                    prop_assert!(close(hi[0], bound(radius - r)), "{} vs {}", hi[0], bound(radius - r));
                }
            }
            prop_assert_eq!(c.contains([u, v]), match zone {
                DeadBandZone::Box { half_width, half_height } =>
                    (u - 1024.0).abs() <= half_width && (v - 544.0).abs() <= half_height,
                DeadBandZone::Circle { radius } => (u - 1024.0).hypot(v - 544.0) <= radius,
            });
        }
    }

    /// The RCM step correction is the second-order term of one Euler step:
    /// `-f dt = e(q + dt v) - e(q) - dt J v`, which equals
    /// `dt^2 / 2 v^T (d^2 e / dq^2) v` (a central second difference) up to
    /// third order in `dt v`.
    #[test]
    fn rcm_step_correction_is_the_second_order_term(
        dq in prop::collection::vec(-0.3f64..0.3, 6),
        v in prop::collection::vec(-1.0f64..1.0, 6),
        off_radius in 1e-3f64..1e-2, along in 0.3f64..0.9, orthogonal_form in any::<bool>(),
    ) {
        let (model, shaft, _) = endoscope(Mount::Axial);
        let q: Vec<f64> = common::Q0.iter().zip(&dq).map(|(a, b)| a + b).collect();
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let pre = state.point_position(shaft.pre.frame, &shaft.pre.point).unwrap();
        let post = state.point_position(shaft.post.frame, &shaft.post.point).unwrap();
        let s = (post - pre).normalize();
        let trocar = pre + (post - pre) * along + s.cross(&Vector3::x()).normalize() * off_radius;
        let form = if orthogonal_form { RcmForm::Orthogonal } else { RcmForm::Full };
        let mut task = RcmTask::new(shaft, trocar, form).unwrap().with_step_correction();
        task.prepare(&model).unwrap();
        let m = task.dim();
        let dt = 0.002;
        let (mut e, mut jac) = (vec![0.0; m], Mat::zeros(m, 6));
        task.evaluate(&state, &mut e, jac.as_mut()).unwrap();
        // The state one step ahead, as the hierarchy computes it.
        let mut q_next = vec![0.0; 6];
        model.integrate(&q, &v, dt, &mut q_next).unwrap();
        let mut predicted = KinematicState::new(model.clone());
        predicted.update(&q_next).unwrap();
        let ctx = TickContext { state: &state, dt, previous_qdot: &v, predicted: Some(&predicted) };
        let mut f = vec![0.0; m];
        prop_assert!(task.has_feedforward() && task.needs_prediction());
        task.feedforward(&ctx, &mut f).unwrap();
        // The second difference of e along v, on a copy of the task (its
        // orthogonal basis must stay the one chosen at q).
        let mut probe = task.clone();
        let error_at = |probe: &mut RcmTask, t: f64| {
            let qt: Vec<f64> = q.iter().zip(&v).map(|(a, b)| a + t * b).collect();
            let mut st = KinematicState::new(model.clone());
            st.update(&qt).unwrap();
            let (mut et, mut scratch) = (vec![0.0; m], Mat::zeros(m, 6));
            probe.evaluate(&st, &mut et, scratch.as_mut()).unwrap();
            et
        };
        // Second and third differences (the third-order term is a few
        // percent of the second where the second nearly cancels).
        let hs = 1e-3;
        let (ep, em) = (error_at(&mut probe, hs), error_at(&mut probe, -hs));
        let (ep2, em2) = (error_at(&mut probe, 2.0 * hs), error_at(&mut probe, -2.0 * hs));
        for r in 0..m {
            let second = (ep[r] - 2.0 * e[r] + em[r]) / (hs * hs);
            let third = (ep2[r] - 2.0 * ep[r] + 2.0 * em[r] - em2[r]) / (2.0 * hs * hs * hs);
            let expect = 0.5 * dt * dt * second + dt * dt * dt / 6.0 * third;
            let delta = -f[r] * dt;
            // What is left is of fourth order: dt^4 / 24 e'''' ~ 1e-12.
            prop_assert!((delta - expect).abs() <= 1e-2 * expect.abs() + 1e-12,
                "row {r}: delta {delta:e}, dt^2/2 e'' + dt^3/6 e''' {expect:e}");
        }
        // Without a previous command there is nothing to correct.
        let ctx = TickContext { state: &state, dt, previous_qdot: &[0.0; 6], predicted: None };
        f.fill(0.0); // as the hierarchy passes it
        task.feedforward(&ctx, &mut f).unwrap();
        prop_assert!(f.iter().all(|x| *x == 0.0));
    }
}

proptest! {
    #![proptest_config(common::config(48))]

    #[test]
    fn frame_position_and_orientation_tasks(
        seed in any::<u64>(), links in 3usize..12, root in 0usize..3,
    ) {
        let model = tree(seed, links, root);
        let mut rng = Lcg(seed ^ 0xf00d);
        let q = common::random_configuration(&model, &mut rng);
        let f = frame(&model, &mut rng);
        let target = near(&pose(&model, &q, f), &mut rng);
        let point = Vector3::new(rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), rng.range(-0.3, 0.3));
        let mut position = FramePositionTask::new(f, target.translation.vector)
            .unwrap()
            .with_point(point)
            .unwrap();
        let err = fd_error(&mut position, &model, &q);
        prop_assert!(err < TOL, "position: {err:e}");
        let mut orientation = FrameOrientationTask::new(f, target.rotation).unwrap();
        let err = fd_error(&mut orientation, &model, &q);
        prop_assert!(err < TOL, "orientation: {err:e}");
    }

    #[test]
    fn pose_tasks_in_both_axes(
        seed in any::<u64>(), links in 3usize..12, root in 0usize..3,
    ) {
        let model = tree(seed, links, root);
        let mut rng = Lcg(seed ^ 0xbeef);
        let q = common::random_configuration(&model, &mut rng);
        let f = frame(&model, &mut rng);
        let (a, b) = two_frames(&model, &mut rng);
        let target = near(&pose(&model, &q, f), &mut rng);
        let relative = {
            let mut state = KinematicState::new(model.clone());
            state.update(&q).unwrap();
            near(&state.relative_pose(a, b).unwrap(), &mut rng)
        };
        for axes in [PoseAxes::Target, PoseAxes::Reference] {
            let mut task = FramePoseTask::new(f, target).unwrap().with_axes(axes);
            let err = fd_error(&mut task, &model, &q);
            prop_assert!(err < TOL, "pose ({axes:?}): {err:e}");
            let mut task = RelativeFramePoseTask::new(a, b, relative).unwrap().with_axes(axes);
            let err = fd_error(&mut task, &model, &q);
            prop_assert!(err < TOL, "relative pose ({axes:?}): {err:e}");
        }
        let mut task = RelativePositionTask::new(a, b, relative.translation.vector).unwrap();
        let err = fd_error(&mut task, &model, &q);
        prop_assert!(err < TOL, "relative position: {err:e}");
    }

    /// Near zero error the pose error switches to its series forms (below
    /// 1e-4 rad): the Jacobian is exact on both sides.
    #[test]
    fn pose_task_near_its_target(
        seed in any::<u64>(), links in 3usize..10, exponent in -9.0f64..-1.0,
    ) {
        let model = tree(seed, links, 1);
        let mut rng = Lcg(seed ^ 0x5eed);
        let q = common::random_configuration(&model, &mut rng);
        let f = frame(&model, &mut rng);
        let axis = Vector3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
        let small = Isometry3::from_parts(
            Translation3::new(0.01, -0.02, 0.03),
            UnitQuaternion::from_scaled_axis(axis.normalize() * 10f64.powf(exponent)),
        );
        let mut task = FramePoseTask::new(f, pose(&model, &q, f) * small).unwrap();
        let err = fd_error(&mut task, &model, &q);
        prop_assert!(err < TOL, "pose near target (1e{exponent:.1} rad): {err:e}");
    }

    /// The centre of mass and every subset of its axes (`axes` as bits x,
    /// y, z), on trees with masses on random links (fixed, mimic, free-flyer
    /// and planar joints move them).
    #[test]
    fn center_of_mass_task(
        seed in any::<u64>(), links in 2usize..12, root in 0usize..3, axes in 1usize..8,
    ) {
        let root_joint = [RootJoint::Fixed, RootJoint::FreeFlyer, RootJoint::Planar][root];
        let xml = common::with_random_inertials(&common::random_tree_urdf(seed, links), seed);
        let options = UrdfOptions::new().with_root_joint(root_joint);
        let model = Arc::new(Model::from_urdf_str_with_options(&xml, &options).unwrap());
        prop_assume!(model.total_mass() > 0.0);
        let mut rng = Lcg(seed ^ 0xc0c0);
        let q = common::random_configuration(&model, &mut rng);
        // The centre of mass is the mass-weighted mean of the link centres.
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let mut moment = Vector3::zeros();
        for (frame, inertial) in model.inertials() {
            moment += state.point_position(frame, &inertial.center_of_mass).unwrap() * inertial.mass;
        }
        let c = state.center_of_mass().unwrap();
        prop_assert!((c - moment / model.total_mass()).amax() < 1e-12);
        let mask = [axes & 1 != 0, axes & 2 != 0, axes & 4 != 0];
        let target = c + random_point(&mut rng);
        let mut task = CenterOfMassTask::new(target).unwrap().with_axes(mask).unwrap();
        let err = fd_error(&mut task, &model, &q);
        prop_assert!(err < TOL, "center of mass {mask:?}: {err:e}");
    }

    #[test]
    fn posture_task(seed in any::<u64>(), links in 3usize..12, root in 0usize..3) {
        let model = tree(seed, links, root);
        let mut rng = Lcg(seed ^ 0xcafe);
        let q = common::random_configuration(&model, &mut rng);
        let target = common::random_configuration(&model, &mut rng);
        let mut task = PostureTask::new(&target).unwrap();
        let err = fd_error(&mut task, &model, &q);
        prop_assert!(err < TOL, "posture: {err:e}");
    }

    #[test]
    fn surgical_tasks_and_the_insertion_row(
        side in any::<bool>(),
        dq in prop::collection::vec(-0.4f64..0.4, 6),
        along in 0.2f64..0.9,
        // The trocar 1 to 10 mm off the shaft line: the scalar RCM is a
        // distance, whose curvature ~1/d makes central differences with
        // h = 1e-6 m inexact below ~1 mm (at and near zero it is checked
        // with h = 1e-9 by surgical_tasks_match_finite_differences).
        off_radius in 1e-3f64..1e-2, off_angle in 0.0f64..std::f64::consts::TAU,
        xy in prop::array::uniform2(-0.5f64..0.5), depth in 0.03f64..0.3,
    ) {
        let mount = if side { Mount::Side } else { Mount::Axial };
        let (model, shaft, tip) = endoscope(mount);
        let q: Vec<f64> = common::Q0.iter().zip(&dq).map(|(a, b)| a + b).collect();
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        // A trocar on the shaft at `along`, offset sideways.
        let pre = state.point_position(shaft.pre.frame, &shaft.pre.point).unwrap();
        let post = state.point_position(shaft.post.frame, &shaft.post.point).unwrap();
        let s = (post - pre).normalize();
        let a = s.cross(&Vector3::x()).try_normalize(1e-9).unwrap_or_else(|| s.cross(&Vector3::y()).normalize());
        let (sin, cos) = off_angle.sin_cos();
        let trocar = pre + (post - pre) * along + (a * cos + s.cross(&a) * sin) * off_radius;

        for form in [RcmForm::Scalar, RcmForm::Orthogonal, RcmForm::Full] {
            let mut task = RcmTask::new(shaft, trocar, form).unwrap();
            let err = fd_error(&mut task, &model, &q);
            prop_assert!(err < TOL, "rcm {form:?}: {err:e}");
        }
        let mut insertion = InsertionDepthTask::new(shaft, trocar, 0.05).unwrap();
        let err = fd_error(&mut insertion, &model, &q);
        prop_assert!(err < TOL, "insertion depth: {err:e}");

        // The constraint's row is d(depth)/dq; check it against the depth.
        let mut c = InsertionDepthConstraint::new(shaft, trocar, 0.04, 0.06).unwrap();
        c.prepare(&model).unwrap();
        let (mut row, mut lo, mut hi) = (Mat::zeros(1, 6), [0.0], [0.0]);
        let zeros = [0.0; 6];
        let ctx = ConstraintContext { state: &state, dt: 0.002, previous_qdot: &zeros };
        c.evaluate(&ctx, ConstraintRows { a: row.as_mut(), lower: &mut lo, upper: &mut hi }).unwrap();
        let depth_at = |q: &[f64]| {
            let mut st = KinematicState::new(model.clone());
            st.update(q).unwrap();
            shaft.geometry(&st, &trocar).unwrap().insertion_depth
        };
        for j in 0..6 {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += H;
            qm[j] -= H;
            let fd = (depth_at(&qp) - depth_at(&qm)) / (2.0 * H);
            prop_assert!((fd - row[(0, j)]).abs() < TOL, "insertion row, joint {j}");
        }

        // Pixels are ~1e3 and the Jacobian ~1e4 px/rad: relative tolerance.
        let local = Point3::new(xy[0] * depth, xy[1] * depth, depth);
        let world = (state.frame_pose(tip).unwrap() * local).coords;
        let camera = PinholeCamera::new(tip, 1100.0, 1100.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap();
        let mut image = ImagePointTask::new(camera, ImageTarget::World(world)).unwrap();
        let err = fd_error(&mut image, &model, &q);
        prop_assert!(err < TOL * 1e4, "image point: {err:e} px/rad");
    }

    /// Joint limits: the rows are the identity on `v` (the derivative of
    /// each one-entry joint's `q` along `v`), the position bounds are
    /// `(limit - q) / dt` per entry, the velocity bounds the limits, the
    /// acceleration bounds `previous ± a_max dt`, independent of `q`.
    #[test]
    fn joint_limit_rows(seed in any::<u64>(), links in 3usize..12, root in 0usize..3) {
        let model = tree(seed, links, root);
        let mut rng = Lcg(seed ^ 0xd00d);
        let q = common::random_configuration(&model, &mut rng);
        let nv = model.nv();
        // A tree whose joints are all fixed has no joint-limit rows (and
        // `JointVelocityLimit::new(&[])` is refused).
        prop_assume!(nv > 0);
        let dt = 0.01;
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let previous: Vec<f64> = (0..nv).map(|_| rng.range(-1.0, 1.0)).collect();
        let ctx = ConstraintContext { state: &state, dt, previous_qdot: &previous };
        let mut position = JointPositionLimit::from_model(&model);
        let mut velocity = JointVelocityLimit::new(&vec![2.0; nv]).unwrap();
        let mut acceleration = JointAccelerationLimit::new(&vec![3.0; nv]).unwrap();
        let q_index = model.q_index_of_v();
        let (lower_limit, upper_limit) = (model.lower_limits(), model.upper_limits());
        for (name, c) in [
            ("position", &mut position as &mut dyn Constraint),
            ("velocity", &mut velocity),
            ("acceleration", &mut acceleration),
        ] {
            c.prepare(&model).unwrap();
            prop_assert_eq!(c.dim(), nv);
            let (mut a, mut lo, mut hi) = (Mat::zeros(nv, nv), vec![0.0; nv], vec![0.0; nv]);
            c.evaluate(&ctx, ConstraintRows { a: a.as_mut(), lower: &mut lo, upper: &mut hi }).unwrap();
            for i in 0..nv {
                // A one-entry joint's q moves one to one with its v entry.
                if let Some(k) = q_index[i] {
                    let mut dir = vec![0.0; nv];
                    dir[i] = 1.0;
                    let (mut qp, mut qm) = (vec![0.0; q.len()], vec![0.0; q.len()]);
                    model.integrate(&q, &dir, H, &mut qp).unwrap();
                    model.integrate(&q, &dir, -H, &mut qm).unwrap();
                    prop_assert!(((qp[k] - qm[k]) / (2.0 * H) - 1.0).abs() < TOL);
                }
                let (expect_lo, expect_hi) = match name {
                    "position" => match q_index[i] {
                        Some(k) => ((lower_limit[i] - q[k]) / dt, (upper_limit[i] - q[k]) / dt),
                        None => (f64::NEG_INFINITY, f64::INFINITY),
                    },
                    "velocity" => (-2.0, 2.0),
                    _ => (previous[i] - 3.0 * dt, previous[i] + 3.0 * dt),
                };
                let same = |x: f64, y: f64| x == y || (x - y).abs() <= 1e-12 * (1.0 + y.abs());
                prop_assert!(same(lo[i], expect_lo) && same(hi[i], expect_hi),
                    "{name} row {i}: [{}, {}] vs [{expect_lo}, {expect_hi}]", lo[i], hi[i]);
            }
        }
    }
}

/// Every type exported from `hqp::tasks` whose name ends in `Task`, and
/// every one from `hqp::constraints` ending in `Limit` or `Constraint`, is
/// in [`COVERED`].
#[test]
fn every_exported_task_and_constraint_is_covered() {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut exported = Vec::new();
    for (file, suffixes) in [
        ("src/tasks/mod.rs", &["Task"][..]),
        ("src/constraints/mod.rs", &["Limit", "Constraint"][..]),
    ] {
        let text = std::fs::read_to_string(format!("{root}/{file}")).unwrap();
        // `pub use module::{A, B};` possibly over several lines.
        for item in text.split("pub use ").skip(1) {
            let item = &item[..item.find(';').unwrap()];
            let names = item.rsplit("::").next().unwrap();
            for name in names.trim_matches(|c| c == '{' || c == '}').split(',') {
                let name = name.trim();
                if suffixes.iter().any(|s| name.ends_with(s)) && name != "Task" {
                    exported.push(name.to_owned());
                }
            }
        }
    }
    assert!(exported.len() >= 10, "parsed {exported:?}");
    for name in &exported {
        assert!(
            COVERED.contains(&name.as_str()),
            "`{name}` is exported but has no finite-difference check here"
        );
    }
}
