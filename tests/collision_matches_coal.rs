//! Distances between the collision shapes of real robots (the Panda, a UR5
//! and Talos from example-robot-data: meshes, boxes, cylinders) against
//! coal, Pinocchio's collision library, on the same convex hulls at random
//! configurations. The fixture and what coal is given:
//! `tests/fixtures/collision/README.md`; its generator is
//! `tests/fixtures/collision/generate_coal_distances.py`.

use std::collections::HashMap;
use std::sync::Arc;

use hqp::geometry::{AllowedCollisions, MeshPaths, Shape, ShapePair, collision_shapes};
use hqp::model::{KinematicState, MimicJoints, Model, UrdfOptions};
use hqp::nalgebra::Vector3;
use serde_json::Value;

const DIR: &str = "tests/fixtures/collision";

/// Distances agree to this \[m\] (the bound; coal ran at 1e-12).
const DISTANCE_TOL: f64 = 1e-6;

fn fixture() -> Value {
    let text = std::fs::read_to_string(format!("{DIR}/coal_distances.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn vec3(v: &Value) -> Vector3<f64> {
    Vector3::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    )
}

struct Robot {
    model: Arc<Model>,
    shapes: HashMap<(String, usize), Shape>,
}

fn load(robot: &Value) -> Robot {
    let urdf = format!("{DIR}/{}", robot["urdf"].as_str().unwrap());
    // Pinocchio's default: mimic joints are independent joints.
    let options = UrdfOptions::new().with_mimic(MimicJoints::Independent);
    let model = Arc::new(Model::from_urdf_file_with_options(&urdf, &options).unwrap());
    let mut paths = MeshPaths::new().relative_to(std::path::Path::new(&urdf).parent().unwrap());
    for (name, dir) in robot["packages"].as_object().unwrap() {
        paths = paths.package(name, format!("{DIR}/{}", dir.as_str().unwrap()));
    }
    let found = collision_shapes(&model, &paths);
    assert!(found.warnings.is_empty(), "{:?}", found.warnings);
    let mut shapes = HashMap::new();
    for (named, link) in found.shapes.iter().zip(&found.links) {
        let link = model.frame_name(*link).unwrap().to_owned();
        let index: usize = named.name.rsplit('_').next().unwrap().parse().unwrap();
        shapes.insert((link, index), named.shape.clone());
    }
    // Every geometry coal has, we have, of the same kind and hull size.
    for g in robot["geometries"].as_array().unwrap() {
        let key = (
            g["link"].as_str().unwrap().to_owned(),
            g["index"].as_u64().unwrap() as usize,
        );
        let shape = shapes
            .get(&key)
            .unwrap_or_else(|| panic!("no shape for {key:?}"));
        match (g["kind"].as_str().unwrap(), shape) {
            ("mesh", Shape::Convex { hull, .. }) => {
                let n = g["hull_vertices"].as_u64().unwrap() as usize;
                assert_eq!(hull.vertices().len(), n, "{key:?}: hull vertices");
            }
            ("box", Shape::Box { .. })
            | ("cylinder", Shape::Cylinder { .. })
            | ("sphere", Shape::Sphere { .. }) => {}
            (kind, s) => panic!("{key:?}: coal has a {kind}, we have {s:?}"),
        }
    }
    Robot { model, shapes }
}

fn configuration(model: &Model, q: &Value) -> Vec<f64> {
    let mut out = vec![0.0; model.nq()];
    for (name, value) in q.as_object().unwrap() {
        let joint = model.joint(name).unwrap();
        let range = joint.q_range();
        assert_eq!(range.len(), 1, "{name}");
        out[range.start] = value.as_f64().unwrap();
    }
    out
}

#[test]
fn distances_and_witness_points_match_coal_on_three_robots() {
    let fixture = fixture();
    let mut checked = 0;
    let mut penetrating = 0;
    let mut worst = 0.0f64;
    for robot in fixture["robots"].as_array().unwrap() {
        let name = robot["name"].as_str().unwrap();
        let Robot { model, shapes } = load(robot);
        let mut state = KinematicState::new(model.clone());
        for config in robot["configurations"].as_array().unwrap() {
            state.update(&configuration(&model, &config["q"])).unwrap();
            for pair in config["pairs"].as_array().unwrap() {
                let key = |side: &str| {
                    (
                        pair[side]["link"].as_str().unwrap().to_owned(),
                        pair[side]["index"].as_u64().unwrap() as usize,
                    )
                };
                let (a, b) = (shapes[&key("a")].clone(), shapes[&key("b")].clone());
                let mut p = ShapePair::new(a, b).unwrap();
                p.prepare(&model).unwrap();
                let sep = p.separation(&state).unwrap();
                let d = pair["distance"].as_f64().unwrap();
                let err = (sep.distance - d).abs();
                worst = worst.max(err);
                assert!(
                    err < DISTANCE_TOL,
                    "{name} {:?}-{:?}: {} vs coal {d} ({err:e})",
                    key("a"),
                    key("b"),
                    sep.distance
                );
                checked += 1;
                penetrating += usize::from(d < 0.0);
                if d.abs() < 1e-6 {
                    // Touching (stacked cylinders, faces in contact): the
                    // normal is not defined, neither are the witnesses.
                    continue;
                }
                // The witness points are consistent: ours are `d` apart
                // along our normal, and coal's pair is a closest pair along
                // it too (closest pairs need not be unique, faces can be
                // parallel, so the points themselves are compared along the
                // normal).
                let gap = sep.axis_a - sep.axis_b;
                assert!(
                    (gap - sep.normal * sep.distance).norm() < DISTANCE_TOL,
                    "{name}: {gap:?}"
                );
                let (wa, wb) = (vec3(&pair["witness_a"]), vec3(&pair["witness_b"]));
                assert!(
                    ((wa - wb).dot(&sep.normal) - d).abs() < DISTANCE_TOL,
                    "{name} {:?}-{:?}: coal's witness points are not {d} apart along our normal",
                    key("a"),
                    key("b")
                );
                // Both witness points on A lie on A's supporting plane
                // (normal n through our point): coal's is not deeper than
                // ours along n.
                assert!(
                    (wa - sep.axis_a).dot(&sep.normal).abs() < 1e-5,
                    "{name} {:?}-{:?} (d = {d}): coal's witness on A is {} m off our supporting plane",
                    key("a"),
                    key("b"),
                    (wa - sep.axis_a).dot(&sep.normal)
                );
            }
        }
    }
    assert!(checked > 2000, "{checked} pairs");
    assert!(
        penetrating > 50,
        "{penetrating} penetrating pairs (the EPA path)"
    );
    eprintln!("{checked} pairs ({penetrating} penetrating), worst distance error {worst:e} m");
}

#[test]
fn the_shipped_srdfs_are_read() {
    for robot in fixture()["robots"].as_array().unwrap() {
        let Some(srdf) = robot["srdf"].as_str() else {
            continue;
        };
        let acm = AllowedCollisions::from_srdf_file(format!("{DIR}/{srdf}")).unwrap();
        assert!(acm.len() > 3, "{srdf}: {} pairs", acm.len());
        // Every pair the fixture marks disabled by the SRDF is allowed.
        for config in robot["configurations"].as_array().unwrap() {
            for pair in config["pairs"].as_array().unwrap() {
                let (a, b) = (
                    pair["a"]["link"].as_str().unwrap(),
                    pair["b"]["link"].as_str().unwrap(),
                );
                if let Some(disabled) = pair["srdf_disabled"].as_bool() {
                    assert_eq!(acm.allows(a, b), disabled, "{srdf}: {a}-{b}");
                }
            }
        }
    }
}
