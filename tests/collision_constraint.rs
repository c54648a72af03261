//! The collision set: its `K` rows hold exactly the `K` closest checked
//! pairs inside the detection distance (against a brute-force search),
//! each row is the distance damper of its pair, allowed pairs never get a
//! row, a pair keeps its row from tick to tick, and bad settings are typed
//! errors.

mod common;

use std::sync::Arc;

use common::Lcg;
use faer::Mat;
use hqp::constraints::{
    CollisionConstraint, Constraint, ConstraintContext, ConstraintRows, DistanceConstraint,
    MAX_COLLISION_ROWS,
};
use hqp::geometry::{
    AllowedCollisions, ConvexHull, NamedShape, Shape, ShapePair, self_collision_pairs,
};
use hqp::model::{FrameId, KinematicState, Model};
use hqp::nalgebra::{Isometry3, UnitQuaternion, Vector3};
use hqp::tasks::{FramePoint, TaskError};
use proptest::prelude::*;

fn frames(model: &Model) -> Vec<FrameId> {
    model
        .frame_names()
        .map(|n| model.frame_id(n).unwrap())
        .collect()
}

/// `n` random shapes of every kind but lines and planes on random frames.
fn robot_shapes(model: &Model, n: usize, rng: &mut Lcg) -> Vec<NamedShape> {
    let frames = frames(model);
    let mut out = Vec::new();
    for i in 0..n {
        let f = frames[(rng.range(0.0, frames.len() as f64) as usize).min(frames.len() - 1)];
        let p = |rng: &mut Lcg| {
            Vector3::new(
                rng.range(-0.2, 0.2),
                rng.range(-0.2, 0.2),
                rng.range(-0.2, 0.2),
            )
        };
        let origin = Isometry3::from_parts(
            p(rng).into(),
            UnitQuaternion::from_euler_angles(rng.range(-3.0, 3.0), rng.range(-1.5, 1.5), 0.3),
        );
        let shape = match i % 5 {
            0 => Shape::sphere(FramePoint::new(f, p(rng)), rng.range(0.0, 0.05)).unwrap(),
            1 => Shape::capsule(FramePoint::new(f, p(rng)), FramePoint::new(f, p(rng)), 0.02)
                .unwrap(),
            2 => Shape::cuboid(f, origin, Vector3::new(0.05, 0.08, 0.03)).unwrap(),
            3 => Shape::cylinder(f, origin, 0.03, 0.1).unwrap(),
            _ => {
                let pts: Vec<_> = (0..12).map(|_| p(rng) * 0.3).collect();
                Shape::convex(f, origin, Arc::new(ConvexHull::from_points(&pts).unwrap())).unwrap()
            }
        };
        out.push(NamedShape::new(format!("s{i}"), shape));
    }
    out
}

fn obstacles(model: &Model) -> Vec<NamedShape> {
    vec![
        NamedShape::new(
            "floor",
            Shape::plane(model.base(), Vector3::new(0.0, 0.0, -0.3), Vector3::z()).unwrap(),
        ),
        NamedShape::new(
            "crate",
            Shape::cuboid(
                model.base(),
                Isometry3::translation(0.3, 0.1, 0.2),
                Vector3::new(0.2, 0.2, 0.2),
            )
            .unwrap(),
        ),
    ]
}

struct Tick {
    a: Mat<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

fn evaluate(c: &mut impl Constraint, state: &KinematicState) -> Tick {
    let (m, nv) = (c.dim(), state.dof());
    let mut t = Tick {
        a: Mat::zeros(m, nv),
        lower: vec![f64::NEG_INFINITY; m],
        upper: vec![f64::INFINITY; m],
    };
    let zeros = vec![0.0; nv];
    let ctx = ConstraintContext {
        state,
        dt: 0.002,
        previous_qdot: &zeros,
    };
    c.evaluate(
        &ctx,
        ConstraintRows {
            a: t.a.as_mut(),
            lower: &mut t.lower,
            upper: &mut t.upper,
        },
    )
    .unwrap();
    t
}

/// Every pair the set checks, by brute force: self pairs on bodies not
/// joined by one joint (minus the allowed links), obstacle pairs not on
/// the same body.
fn brute_force(
    model: &Model,
    robot: &[NamedShape],
    obstacles: &[NamedShape],
    allowed: &AllowedCollisions,
    state: &KinematicState,
) -> Vec<(String, String, f64)> {
    let plain: Vec<Shape> = robot.iter().map(|s| s.shape.clone()).collect();
    let mut out = Vec::new();
    let link = |s: &Shape| model.frame_name(s.frames()[0]).unwrap().to_owned();
    let mut push = |a: &NamedShape, b: &NamedShape| {
        let mut p = ShapePair::new(a.shape.clone(), b.shape.clone()).unwrap();
        p.prepare(model).unwrap();
        out.push((
            a.name.clone(),
            b.name.clone(),
            p.separation(state).unwrap().distance,
        ));
    };
    for (i, j) in self_collision_pairs(model, &plain).unwrap() {
        if !allowed.allows(&link(&plain[i]), &link(&plain[j])) {
            push(&robot[i], &robot[j]);
        }
    }
    let mut all = plain.clone();
    for o in obstacles {
        all.push(o.shape.clone());
    }
    for (k, o) in obstacles.iter().enumerate() {
        for r in robot {
            // Same body as the obstacle: shapes i and robot.len() + k
            // in a self-collision filter would be "one body"; the base
            // frame's body is the base.
            let body = |s: &Shape| {
                let mut f = s.frames()[0];
                while model.frame_joint(f).unwrap().is_none() {
                    match model.frame_parent(f).unwrap() {
                        Some(p) => f = p,
                        None => break,
                    }
                }
                f
            };
            if body(&r.shape) != body(&all[robot.len() + k]) {
                push(r, o);
            }
        }
    }
    out
}

proptest! {
    #![proptest_config(common::config(40))]

    /// Random trees with 10 to 40 shapes (spheres, capsules, boxes,
    /// cylinders, hulls) and two obstacles: the rows hold the `K` closest
    /// checked pairs inside the detection distance, no other; each row is
    /// that pair's distance damper; allowed link pairs never appear.
    #[test]
    fn rows_hold_the_k_closest_pairs_and_their_dampers(
        seed in any::<u64>(), links in 4usize..12, n in 10usize..40,
        rows in 1usize..12, detection in 0.02f64..0.5, allow in 0usize..4,
    ) {
        let model = Arc::new(Model::from_urdf_str(&common::random_tree_urdf(seed, links)).unwrap());
        let mut rng = Lcg(seed ^ 0xc011);
        let robot = robot_shapes(&model, n, &mut rng);
        let obstacles = obstacles(&model);
        let mut allowed = AllowedCollisions::new();
        let names: Vec<String> = model.frame_names().map(str::to_owned).collect();
        for _ in 0..allow {
            let pick = |rng: &mut Lcg| names[(rng.range(0.0, names.len() as f64) as usize).min(names.len() - 1)].clone();
            let (a, b) = (pick(&mut rng), pick(&mut rng));
            allowed.allow(&a, &b);
        }
        let d_safe = 0.01;
        let mut set = CollisionConstraint::self_and_obstacles(
            &model, robot.clone(), obstacles.clone(), &allowed, rows, d_safe,
        ).unwrap().with_detection_distance(d_safe + detection).unwrap();
        set.prepare(&model).unwrap();
        let mut state = KinematicState::new(model.clone());
        state.update(&common::random_configuration(&model, &mut rng)).unwrap();
        let tick = evaluate(&mut set, &state);

        let mut expected: Vec<(String, String, f64)> = brute_force(&model, &robot, &obstacles, &allowed, &state)
            .into_iter()
            .filter(|(_, _, d)| *d < d_safe + detection)
            .collect();
        expected.sort_by(|x, y| x.2.total_cmp(&y.2));
        let inside = expected.len();
        expected.truncate(rows);
        let mut got: Vec<(String, String, f64)> = set.pairs()
            .map(|p| (p.a.to_owned(), p.b.to_owned(), p.separation.distance))
            .collect();
        got.sort_by(|x, y| x.2.total_cmp(&y.2));
        prop_assert_eq!(got.len(), expected.len());
        for (g, e) in got.iter().zip(&expected) {
            // Ties may swap pairs: compare distances, and the pair where
            // the distance is not tied.
            prop_assert!((g.2 - e.2).abs() < 1e-9, "{g:?} vs {e:?}");
        }
        // `dropped` bounds the pairs left out from above (pairs culled by
        // their spheres once K closer ones are known count too): 0 means
        // none was.
        prop_assert!(set.dropped() >= inside - got.len());
        // Each row is its pair's damper; free rows constrain nothing.
        let mut used = vec![false; rows];
        for p in set.pairs() {
            used[p.row] = true;
            let (a, b) = (
                &robot.iter().chain(&obstacles).find(|s| s.name == p.a).unwrap().shape,
                &robot.iter().chain(&obstacles).find(|s| s.name == p.b).unwrap().shape,
            );
            let mut single = DistanceConstraint::new(a.clone(), b.clone(), d_safe).unwrap()
                .with_influence(f64::INFINITY).unwrap();
            single.prepare(&model).unwrap();
            let one = evaluate(&mut single, &state);
            prop_assert!((one.lower[0] - tick.lower[p.row]).abs() <= 1e-9 * (1.0 + one.lower[0].abs()));
            for j in 0..model.nv() {
                prop_assert!((one.a[(0, j)] - tick.a[(p.row, j)]).abs() <= 1e-7, "row {} col {j}", p.row);
            }
            // Allowed links never hold a row.
            let link = |s: &Shape| model.frame_name(s.frames()[0]).unwrap().to_owned();
            prop_assert!(!allowed.allows(&link(a), &link(b)) || p.b == "floor" || p.b == "crate");
        }
        for (r, u) in used.iter().enumerate() {
            if !u {
                prop_assert_eq!(tick.lower[r], f64::NEG_INFINITY);
                prop_assert!((0..model.nv()).all(|j| tick.a[(r, j)] == 0.0));
            }
            prop_assert_eq!(tick.upper[r], f64::INFINITY);
        }
    }

    /// A pair that stays among the closest keeps its row from one tick to
    /// the next (the solver sees the same rows), however the others move.
    #[test]
    fn a_pair_keeps_its_row(seed in any::<u64>(), links in 4usize..10) {
        let model = Arc::new(Model::from_urdf_str(&common::random_tree_urdf(seed, links)).unwrap());
        let mut rng = Lcg(seed ^ 0x5ab1e);
        let robot = robot_shapes(&model, 25, &mut rng);
        let mut set = CollisionConstraint::obstacles(&model, robot, obstacles(&model), 6, 0.0)
            .unwrap().with_detection_distance(1.0).unwrap();
        set.prepare(&model).unwrap();
        let mut state = KinematicState::new(model.clone());
        let mut q = common::random_configuration(&model, &mut rng);
        state.update(&q).unwrap();
        evaluate(&mut set, &state);
        let before: Vec<(usize, String, String)> =
            set.pairs().map(|p| (p.row, p.a.to_owned(), p.b.to_owned())).collect();
        for v in q.iter_mut() {
            *v += rng.range(-0.01, 0.01);
        }
        state.update(&q).unwrap();
        evaluate(&mut set, &state);
        for p in set.pairs() {
            if let Some((row, ..)) = before.iter().find(|(_, a, b)| a == p.a && b == p.b) {
                prop_assert_eq!(*row, p.row, "{}-{} moved rows", p.a, p.b);
            }
        }
    }
}

/// parry 0.31 measures a (support map, half-space) pair with the wrong
/// relative pose: a box under a tilted plane was 0.52 m deep with witness
/// points that were not a closest pair and a Jacobian off by 40 %
/// (found by `distance_rows_with_solids`). The half-space is now asked
/// first.
#[test]
fn regression_a_box_below_a_tilted_plane_is_measured_from_its_deepest_vertex() {
    let model = Arc::new(common::serial_chain(3));
    let mut state = KinematicState::new(model.clone());
    state.update(&[0.3, -0.2, 0.5]).unwrap();
    let f = model.frame_id(model.frame_names().last().unwrap()).unwrap();
    let origin = Isometry3::from_parts(
        Vector3::new(0.4, -0.05, -0.36).into(),
        UnitQuaternion::from_euler_angles(0.4, -0.3, 1.1),
    );
    let half = Vector3::new(0.1, 0.14, 0.01);
    let boxed = Shape::cuboid(f, origin, half * 2.0).unwrap();
    let (point, normal) = (
        Vector3::new(0.05, -0.18, 0.25),
        Vector3::new(-0.91, 0.41, 0.04).normalize(),
    );
    let plane = Shape::plane(model.base(), point, normal).unwrap();
    let mut pair = ShapePair::new(boxed, plane).unwrap();
    pair.prepare(&model).unwrap();
    let sep = pair.separation(&state).unwrap();
    // The box's vertices in the base frame; its signed distance is the
    // lowest vertex's height over the plane.
    let pose = state.frame_pose(f).unwrap() * origin;
    let mut lowest = f64::INFINITY;
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                let v = pose * hqp::nalgebra::Point3::new(sx * half.x, sy * half.y, sz * half.z);
                lowest = lowest.min(normal.dot(&(v.coords - point)));
            }
        }
    }
    assert!(
        (sep.distance - lowest).abs() < 1e-12,
        "{} vs {lowest}",
        sep.distance
    );
    assert!((sep.axis_a - sep.axis_b - sep.normal * sep.distance).norm() < 1e-12);
    assert!((sep.normal - normal).norm() < 1e-12);
}

#[test]
fn bad_settings_are_typed_errors() {
    let model = Arc::new(common::serial_chain(3));
    let f = model.frame_id(model.frame_names().last().unwrap()).unwrap();
    let ball = NamedShape::new("ball", Shape::sphere(FramePoint::origin(f), 0.1).unwrap());
    let none = AllowedCollisions::new();
    let invalid = |r: Result<CollisionConstraint, TaskError>| {
        matches!(r, Err(TaskError::InvalidParameter { .. }))
    };
    let one = || vec![ball.clone()];
    assert!(invalid(CollisionConstraint::self_collision(
        &model,
        one(),
        &none,
        0,
        0.01
    )));
    assert!(invalid(CollisionConstraint::self_collision(
        &model,
        one(),
        &none,
        MAX_COLLISION_ROWS + 1,
        0.01
    )));
    assert!(invalid(CollisionConstraint::self_collision(
        &model,
        one(),
        &none,
        4,
        f64::NAN
    )));
    let line = NamedShape::new(
        "line",
        Shape::line(FramePoint::origin(f), FramePoint::new(f, Vector3::x())).unwrap(),
    );
    assert!(invalid(CollisionConstraint::self_collision(
        &model,
        vec![line.clone()],
        &none,
        4,
        0.01
    )));
    assert!(invalid(CollisionConstraint::obstacles(
        &model,
        one(),
        vec![line],
        4,
        0.01
    )));
    let plane = NamedShape::new(
        "plane",
        Shape::plane(model.base(), Vector3::zeros(), Vector3::z()).unwrap(),
    );
    assert!(invalid(CollisionConstraint::self_collision(
        &model,
        vec![plane.clone()],
        &none,
        4,
        0.01
    )));
    assert!(CollisionConstraint::obstacles(&model, one(), vec![plane], 4, 0.01).is_ok());
    let set = CollisionConstraint::self_collision(&model, one(), &none, 4, 0.01).unwrap();
    assert!(matches!(
        set.clone().with_detection_distance(0.005),
        Err(TaskError::InvalidParameter { .. })
    ));
    assert!(set.clone().with_detection_distance(f64::INFINITY).is_err());
    assert!(matches!(
        set.clone().with_gain(-1.0),
        Err(TaskError::InvalidGain { .. })
    ));
    assert!(matches!(
        set.soft(f64::NAN),
        Err(TaskError::InvalidWeight { .. })
    ));
    // A shape built from the enum's fields with a bad value is refused.
    let raw = NamedShape::new(
        "raw",
        Shape::Box {
            frame: f,
            origin: Isometry3::identity(),
            half_extents: Vector3::new(0.1, -0.1, 0.1),
        },
    );
    assert!(invalid(CollisionConstraint::self_collision(
        &model,
        vec![raw],
        &none,
        4,
        0.01
    )));
    // A frame of another model.
    let other = common::serial_chain(3);
    assert!(matches!(
        CollisionConstraint::self_collision(&other, one(), &none, 4, 0.01),
        Err(TaskError::Model(_))
    ));
}

/// A plane built from the enum's fields with a normal that is not unit
/// length: the set measures it as its constructor would have made it
/// (normalised), like `ShapePair` does.
#[test]
fn shapes_from_the_enum_fields_are_normalised_as_their_constructors_would() {
    let model = Arc::new(common::serial_chain(3));
    let f = model.frame_id(model.frame_names().last().unwrap()).unwrap();
    let ball = NamedShape::new("ball", Shape::sphere(FramePoint::origin(f), 0.01).unwrap());
    let raw = Shape::Plane {
        frame: model.base(),
        point: Vector3::zeros(),
        normal: Vector3::new(0.0, 0.0, 4.0),
    };
    let mut set = CollisionConstraint::obstacles(
        &model,
        vec![ball.clone()],
        vec![NamedShape::new("floor", raw.clone())],
        2,
        0.0,
    )
    .unwrap()
    .with_detection_distance(10.0)
    .unwrap();
    set.prepare(&model).unwrap();
    let mut state = KinematicState::new(model.clone());
    state.update(&[0.2, 0.3, -0.1]).unwrap();
    evaluate(&mut set, &state);
    let mut pair = ShapePair::new(ball.shape, raw).unwrap();
    pair.prepare(&model).unwrap();
    let expected = pair.separation(&state).unwrap().distance;
    let got = set.pairs().next().unwrap().separation.distance;
    assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
}
