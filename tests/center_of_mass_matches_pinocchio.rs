//! Link masses, the total mass, the centre of mass and its Jacobian agree
//! with Pinocchio 4.1 (`computeTotalMass`, `centerOfMass`,
//! `jacobianCenterOfMass`) to 1e-12 on the Panda (mimic finger followed and
//! independent), the UR5 (fixed and free-flyer base) and Talos (free flyer
//! and fixed), 8 random configurations each; and so do the
//! [`CenterOfMassTask`]'s error and Jacobian, all axes and horizontal.
//!
//! Pinocchio leaves out the mass fixed to the universe (a fixed base's root
//! link); this crate counts every link. The reference gives both, and the
//! whole-robot numbers are derived from Pinocchio's by the exact relation
//! written in `tests/reference/generate_com_reference.py`; Pinocchio's own
//! numbers are checked against this crate's moving-mass ones too.
//!
//! Tolerance: 1e-12 [m] and [m per unit of v]. Both sides sum about 30
//! products of poses of order 1 m with mass fractions; the difference
//! measured is a few 1e-16.

use std::collections::HashMap;
use std::sync::Arc;

use faer::Mat;
use hqp::model::{KinematicState, MimicJoints, Model, RootJoint, UrdfOptions};
use hqp::nalgebra::Vector3;
use hqp::tasks::{CenterOfMassTask, Task};
use serde::Deserialize;

const TOL: f64 = 1e-12;

#[derive(Deserialize)]
struct Reference {
    pinocchio_version: String,
    models: Vec<ModelCase>,
}

#[derive(Deserialize)]
struct ModelCase {
    name: String,
    urdf: String,
    root_joint: String,
    mimic: bool,
    nv: usize,
    total_mass: f64,
    pinocchio_total_mass: f64,
    universe: Universe,
    link_masses: HashMap<String, [f64; 4]>,
    samples: Vec<Sample>,
}

#[derive(Deserialize)]
struct Universe {
    mass: f64,
    lever: [f64; 3],
}

#[derive(Deserialize)]
struct Sample {
    q: HashMap<String, Vec<f64>>,
    com: [f64; 3],
    jacobian: HashMap<String, Vec<[f64; 3]>>,
    pinocchio: PinocchioSample,
}

#[derive(Deserialize)]
struct PinocchioSample {
    com: [f64; 3],
    jacobian: HashMap<String, Vec<[f64; 3]>>,
}

fn reference() -> Reference {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/com_reference.json"
    ))
    .expect("tests/reference/com_reference.json");
    serde_json::from_str(&text).expect("reference parses")
}

fn options(case: &ModelCase) -> UrdfOptions {
    let root = match case.root_joint.as_str() {
        "fixed" => RootJoint::Fixed,
        "free_flyer" => RootJoint::FreeFlyer,
        other => panic!("root joint {other}"),
    };
    let mimic = if case.mimic {
        MimicJoints::Follow
    } else {
        MimicJoints::Independent
    };
    UrdfOptions::new().with_root_joint(root).with_mimic(mimic)
}

fn path(case: &ModelCase) -> String {
    format!("{}/{}", env!("CARGO_MANIFEST_DIR"), case.urdf)
}

fn load(case: &ModelCase) -> Model {
    Model::from_urdf_file_with_options(path(case), &options(case))
        .unwrap_or_else(|e| panic!("{}: {e}", case.name))
}

/// `q` in the model's layout from the reference's joint names.
fn configuration(model: &Model, sample: &Sample) -> Vec<f64> {
    let mut q = model.neutral();
    let mut used = 0;
    for joint in model.joints().iter().filter(|j| j.mimic.is_none()) {
        let values = &sample.q[&joint.name];
        assert_eq!(values.len(), joint.q_range().len(), "{}", joint.name);
        q[joint.q_range()].copy_from_slice(values);
        used += 1;
    }
    assert_eq!(
        used,
        sample.q.len(),
        "every reference joint is a model joint"
    );
    q
}

/// The largest difference between `jac` (3 x nv, or the rows `rows` of it)
/// and the reference columns, matched by joint name.
fn jacobian_error(
    model: &Model,
    jac: &Mat<f64>,
    rows: &[usize],
    expected: &HashMap<String, Vec<[f64; 3]>>,
    scale: f64,
) -> f64 {
    let mut worst = 0.0f64;
    let mut columns = 0;
    for joint in model.joints().iter().filter(|j| j.mimic.is_none()) {
        let cols = &expected[&joint.name];
        assert_eq!(cols.len(), joint.v_range().len(), "{}", joint.name);
        for (k, c) in joint.v_range().enumerate() {
            for (r, &axis) in rows.iter().enumerate() {
                worst = worst.max((jac[(r, c)] - scale * cols[k][axis]).abs());
            }
            columns += 1;
        }
    }
    assert_eq!(columns, model.nv());
    worst
}

#[test]
fn the_reference_covers_fixed_and_floating_bases_and_mimic_joints() {
    let reference = reference();
    assert_eq!(reference.pinocchio_version, "4.1.0");
    let names: Vec<&str> = reference.models.iter().map(|m| m.name.as_str()).collect();
    for expected in [
        "panda",
        "panda_independent",
        "ur5",
        "ur5_free_flyer",
        "talos_free_flyer",
        "talos_fixed",
    ] {
        assert!(names.contains(&expected), "{expected} missing");
    }
}

#[test]
fn link_masses_and_the_total_mass_match() {
    for case in reference().models {
        let model = load(&case);
        assert_eq!(model.nv(), case.nv, "{}", case.name);
        let rel = (model.total_mass() - case.total_mass).abs() / case.total_mass;
        assert!(
            rel < 1e-14,
            "{}: total mass {} vs {}",
            case.name,
            model.total_mass(),
            case.total_mass
        );
        // Pinocchio's moving mass: everything but what is fixed to the base.
        let fixed = case.total_mass - case.pinocchio_total_mass;
        assert!((fixed - case.universe.mass).abs() < 1e-12, "{}", case.name);
        // Every link with an <inertial> in the file has it in the model, as
        // written (xml.etree's reading, independent of Pinocchio's).
        assert_eq!(
            model.inertials().count(),
            case.link_masses.len(),
            "{}",
            case.name
        );
        for (link, [mass, x, y, z]) in &case.link_masses {
            let frame = model.frame_id(link).unwrap();
            let inertial = model
                .inertial(frame)
                .unwrap()
                .expect("a link with <inertial>");
            assert_eq!(inertial.mass, *mass, "{}: {link}", case.name);
            assert_eq!(inertial.center_of_mass, Vector3::new(*x, *y, *z), "{link}");
        }
        assert!(
            model
                .warnings()
                .iter()
                .all(|w| !matches!(w, hqp::model::ModelWarning::InertialSkipped { .. }))
        );
    }
}

#[test]
fn center_of_mass_and_its_jacobian_match() {
    for case in reference().models {
        assert!(case.samples.len() >= 8, "{}", case.name);
        let model = Arc::new(load(&case));
        let mut state = KinematicState::new(model.clone());
        let mut jac = Mat::zeros(3, model.nv());
        let (mut com_err, mut jac_err, mut pin_err) = (0.0f64, 0.0f64, 0.0f64);
        let m0 = case.universe.mass;
        let lever = Vector3::from(case.universe.lever);
        let moving = case.pinocchio_total_mass;
        for sample in &case.samples {
            state.update(&configuration(&model, sample)).unwrap();
            let c = state.center_of_mass().unwrap();
            state.center_of_mass_jacobian_into(jac.as_mut()).unwrap();
            com_err = com_err.max((c - Vector3::from(sample.com)).amax());
            jac_err = jac_err.max(jacobian_error(
                &model,
                &jac,
                &[0, 1, 2],
                &sample.jacobian,
                1.0,
            ));
            // Pinocchio's own numbers: the moving mass's centre and Jacobian.
            let c_moving = (c * model.total_mass() - lever * m0) / moving;
            pin_err = pin_err.max((c_moving - Vector3::from(sample.pinocchio.com)).amax());
            let scale = moving / model.total_mass();
            let j = jacobian_error(&model, &jac, &[0, 1, 2], &sample.pinocchio.jacobian, scale);
            pin_err = pin_err.max(j / scale);
        }
        eprintln!(
            "{}: mass {:.6} kg, CoM {com_err:.1e} m, Jacobian {jac_err:.1e}, Pinocchio's moving-mass form {pin_err:.1e}",
            case.name,
            model.total_mass()
        );
        assert!(com_err < TOL, "{}: CoM error {com_err:e}", case.name);
        assert!(jac_err < TOL, "{}: Jacobian error {jac_err:e}", case.name);
        assert!(
            pin_err < TOL,
            "{}: Pinocchio form error {pin_err:e}",
            case.name
        );
    }
}

#[test]
fn the_task_rows_are_the_reference_ones() {
    for case in reference().models {
        let model = Arc::new(load(&case));
        let mut state = KinematicState::new(model.clone());
        let target = Vector3::new(0.1, -0.2, 0.3);
        let mut worst = 0.0f64;
        for (axes, rows) in [
            ([true, true, true], vec![0, 1, 2]),
            ([true, true, false], vec![0, 1]),
            ([false, true, true], vec![1, 2]),
            ([false, false, true], vec![2]),
        ] {
            let mut task = CenterOfMassTask::new(target)
                .unwrap()
                .with_axes(axes)
                .unwrap();
            task.prepare(&model).unwrap();
            assert_eq!(task.dim(), rows.len());
            let mut e = vec![0.0; rows.len()];
            let mut jac = Mat::zeros(rows.len(), model.nv());
            for sample in &case.samples {
                state.update(&configuration(&model, sample)).unwrap();
                task.evaluate(&state, &mut e, jac.as_mut()).unwrap();
                for (r, &axis) in rows.iter().enumerate() {
                    worst = worst.max((e[r] - (sample.com[axis] - target[axis])).abs());
                }
                worst = worst.max(jacobian_error(&model, &jac, &rows, &sample.jacobian, 1.0));
            }
        }
        assert!(worst < TOL, "{}: task rows differ by {worst:e}", case.name);
    }
}

/// The urdf-rs path carries the same inertials as the text reader.
#[cfg(feature = "urdf-rs")]
#[test]
fn urdf_rs_robots_carry_the_same_inertials() {
    for case in reference().models {
        let text = std::fs::read_to_string(path(&case)).unwrap();
        let robot = urdf_rs::read_from_string(&text).expect("urdf-rs reads the file");
        let from_rs = Model::from_urdf_robot(&robot, &options(&case)).unwrap();
        let from_text = load(&case);
        // urdf-rs gives every link an inertial (mass 0 when absent).
        let massive = |m: &Model| -> Vec<(String, f64, Vector3<f64>)> {
            m.inertials()
                .filter(|(_, i)| i.mass > 0.0)
                .map(|(f, i)| {
                    (
                        m.frame_name(f).unwrap().to_owned(),
                        i.mass,
                        i.center_of_mass,
                    )
                })
                .collect()
        };
        assert_eq!(massive(&from_rs), massive(&from_text), "{}", case.name);
        assert_eq!(
            from_rs.total_mass(),
            from_text.total_mass(),
            "{}",
            case.name
        );
    }
}
