//! Shared test helpers: the VS050 loader, random chains, finite differences and
//! proptest strategies.
#![allow(dead_code)]

use std::sync::Arc;

use faer::Mat;
use hqp::model::{FrameId, JacobianFrame, KinematicState, Model};
use nalgebra::Vector3;
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};

/// Path of the crate's VS050 model.
pub const VS050_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/vs050.urdf");

/// The VS050 model.
pub fn vs050() -> Model {
    Model::from_urdf_file(VS050_URDF).expect("data/vs050.urdf loads")
}

/// proptest configuration: `cases` cases, failures persisted under tests/.
pub fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/persisted.txt",
        ))),
        ..Config::default()
    }
}

/// Configurations within the model's position limits (continuous joints in
/// [-pi, pi]).
pub fn configuration(model: &Model) -> impl Strategy<Value = Vec<f64>> + use<> {
    let ranges: Vec<_> = model
        .joints()
        .iter()
        .map(|j| {
            let lo = j.lower.max(-std::f64::consts::PI);
            let hi = j.upper.min(std::f64::consts::PI);
            lo..=hi
        })
        .collect();
    ranges
}

/// A 7-DOF URDF with revolute, continuous and prismatic joints, fixed joints
/// between them, non-trivial origins (rpy) and non-unit axes; built from
/// `seed` so that every test case sees a different geometry.
pub fn random_chain_urdf(seed: u64) -> String {
    let mut rng = Lcg(seed.wrapping_mul(6364136223846793005).wrapping_add(1));
    let mut xml = String::from("<robot name=\"random7\">\n<link name=\"base\"/>\n");
    let kinds = [
        "revolute",
        "prismatic",
        "revolute",
        "continuous",
        "revolute",
        "prismatic",
        "revolute",
    ];
    let mut parent = "base".to_string();
    for (i, kind) in kinds.iter().enumerate() {
        // A fixed joint in front of every other movable joint.
        if i % 2 == 1 {
            let child = format!("fixed{i}");
            xml += &format!(
                "<link name=\"{child}\"/><joint name=\"f{i}\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"{child}\"/><origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/></joint>\n",
                rng.range(-0.2, 0.2),
                rng.range(-0.2, 0.2),
                rng.range(0.0, 0.3),
                rng.range(-3.0, 3.0),
                rng.range(-1.5, 1.5),
                rng.range(-3.0, 3.0)
            );
            parent = child;
        }
        let child = format!("l{i}");
        xml += &format!(
            "<link name=\"{child}\"/><joint name=\"j{i}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{child}\"/><origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/><axis xyz=\"{} {} {}\"/><limit lower=\"-1.5\" upper=\"1.5\" velocity=\"2\" effort=\"1\"/></joint>\n",
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
            rng.range(0.0, 0.4),
            rng.range(-3.0, 3.0),
            rng.range(-1.5, 1.5),
            rng.range(-3.0, 3.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(0.5, 2.0)
        );
        parent = child;
    }
    xml += &format!(
        "<link name=\"tool\"/><joint name=\"tool_joint\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"tool\"/><origin xyz=\"0.05 -0.02 0.1\" rpy=\"0.3 0.2 0.1\"/></joint>\n</robot>\n"
    );
    xml
}

/// A tiny deterministic generator for test geometry.
pub struct Lcg(pub u64);

impl Lcg {
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let unit = (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * unit
    }
}

/// Central finite-difference Jacobian (6 x dof, linear rows first, base axes)
/// of the origin of `frame`; the angular rows are log(R+ R-^T) / 2h.
pub fn finite_difference_frame_jacobian(
    model: &Arc<Model>,
    frame: FrameId,
    q: &[f64],
    h: f64,
) -> Mat<f64> {
    let n = q.len();
    let mut state = KinematicState::new(model.clone());
    let mut out = Mat::zeros(6, n);
    for j in 0..n {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[j] += h;
        qm[j] -= h;
        state.update(&qp).unwrap();
        let tp = *state.frame_pose(frame).unwrap();
        state.update(&qm).unwrap();
        let tm = *state.frame_pose(frame).unwrap();
        let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let dr = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        for r in 0..3 {
            out[(r, j)] = dp[r];
            out[(r + 3, j)] = dr[r];
        }
    }
    out
}

/// Central finite-difference Jacobian (3 x dof) of a point fixed on `frame`.
pub fn finite_difference_point_jacobian(
    model: &Arc<Model>,
    frame: FrameId,
    point: &Vector3<f64>,
    q: &[f64],
    h: f64,
) -> Mat<f64> {
    let mut state = KinematicState::new(model.clone());
    let mut out = Mat::zeros(3, q.len());
    for j in 0..q.len() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[j] += h;
        qm[j] -= h;
        state.update(&qp).unwrap();
        let pp = state.point_position(frame, point).unwrap();
        state.update(&qm).unwrap();
        let pm = state.point_position(frame, point).unwrap();
        for r in 0..3 {
            out[(r, j)] = (pp[r] - pm[r]) / (2.0 * h);
        }
    }
    out
}

/// Analytic world-aligned frame Jacobian at `q`.
pub fn frame_jacobian(
    model: &Arc<Model>,
    frame: FrameId,
    q: &[f64],
    axes: JacobianFrame,
) -> Mat<f64> {
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    let mut out = Mat::zeros(6, q.len());
    state
        .frame_jacobian_into(frame, axes, out.as_mut())
        .unwrap();
    out
}

/// Largest absolute entry of `a - b`.
pub fn max_abs_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
    let mut m: f64 = 0.0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            m = m.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    m
}
