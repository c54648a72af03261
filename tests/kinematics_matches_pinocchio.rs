//! Forward kinematics and Jacobians of `data/vs050.urdf` agree with Pinocchio
//! (an independent implementation) on 125 configurations to 1e-9.
//!
//! The reference data is produced by `tests/reference/generate_vs050_reference.py`.

mod common;

use std::sync::Arc;

use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState};
use serde::Deserialize;

#[derive(Deserialize)]
struct Reference {
    joint_names: Vec<String>,
    frames: Vec<String>,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    q: Vec<f64>,
    poses: std::collections::HashMap<String, [[f64; 4]; 4]>,
    jacobian_world_aligned: std::collections::HashMap<String, Vec<Vec<f64>>>,
    jacobian_local: std::collections::HashMap<String, Vec<Vec<f64>>>,
}

const TOL: f64 = 1e-9;

fn reference() -> Reference {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/vs050_reference.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn joint_order_matches_pinocchio() {
    let model = common::vs050();
    let names: Vec<&str> = model.joint_names().collect();
    assert_eq!(names, reference().joint_names);
}

#[test]
fn poses_and_jacobians_match_pinocchio() {
    let reference = reference();
    assert!(reference.cases.len() >= 100);
    let model = Arc::new(common::vs050());
    let mut state = KinematicState::new(model.clone());
    let mut jac = Mat::zeros(6, model.dof());
    let (mut worst_pose, mut worst_jac) = (0.0f64, 0.0f64);
    for case in &reference.cases {
        state.update(&case.q).unwrap();
        for name in &reference.frames {
            let frame = model.frame_id(name).unwrap();
            let pose = state.frame_pose(frame).unwrap().to_homogeneous();
            let expected = case.poses[name];
            for r in 0..4 {
                for c in 0..4 {
                    worst_pose = worst_pose.max((pose[(r, c)] - expected[r][c]).abs());
                }
            }
            for (axes, table) in [
                (JacobianFrame::WorldAligned, &case.jacobian_world_aligned),
                (JacobianFrame::Local, &case.jacobian_local),
            ] {
                state
                    .frame_jacobian_into(frame, axes, jac.as_mut())
                    .unwrap();
                let expected = &table[name];
                for r in 0..6 {
                    for c in 0..model.dof() {
                        worst_jac = worst_jac.max((jac[(r, c)] - expected[r][c]).abs());
                    }
                }
            }
        }
    }
    assert!(
        worst_pose < TOL,
        "pose differs from Pinocchio by {worst_pose:e}"
    );
    assert!(
        worst_jac < TOL,
        "Jacobian differs from Pinocchio by {worst_jac:e}"
    );
}

#[test]
fn flange_positions_of_the_fact_sheet() {
    let model = Arc::new(common::vs050());
    let mut state = KinematicState::new(model.clone());
    let flange = model.frame_id("flange").unwrap();
    for (q, p) in [
        ([0.0; 6], [-0.010, 0.0, 0.920]),
        (
            [0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
            [0.325, 0.0, 0.605],
        ),
    ] {
        state.update(&q).unwrap();
        let t = state.frame_pose(flange).unwrap().translation.vector;
        for i in 0..3 {
            approx::assert_abs_diff_eq!(t[i], p[i], epsilon = 1e-12);
        }
    }
}
