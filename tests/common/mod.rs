//! Shared test helpers: the VS050 loader, random chains, finite differences and
//! proptest strategies.
#![allow(dead_code)]

use std::sync::Arc;

use faer::Mat;
use hqp::model::{FrameId, JacobianFrame, KinematicState, Model};
use nalgebra::Vector3;
use proptest::prelude::*;

#[path = "proptest_config.rs"]
mod proptest_config;

/// Path of the crate's VS050 model.
pub const VS050_URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/vs050.urdf");

/// The VS050 model.
pub fn vs050() -> Model {
    Model::from_urdf_file(VS050_URDF).expect("data/vs050.urdf loads")
}

#[allow(unused_imports)]
pub use proptest_config::{PROPTEST_SEED, config, config_in};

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

/// A plain serial chain of `n` revolute joints (alternating z/y axes, 0.1 m
/// links, limits +-2.5 rad, 2 rad/s): a model of any size for solver tests.
pub fn serial_chain(n: usize) -> Model {
    let mut xml = String::from("<robot name=\"chain\"><link name=\"l0\"/>");
    for i in 0..n {
        let axis = if i % 2 == 0 { "0 0 1" } else { "0 1 0" };
        xml += &format!(
            "<link name=\"l{}\"/><joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{}\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"{axis}\"/><limit lower=\"-2.5\" upper=\"2.5\" velocity=\"2\" effort=\"1\"/></joint>",
            i + 1,
            i + 1
        );
    }
    xml += "</robot>";
    Model::from_urdf_str(&xml).expect("serial chain")
}

/// A task with a fixed error and Jacobian (random problems for the solver).
#[derive(Debug, Clone)]
pub struct ConstantTask {
    pub error: Vec<f64>,
    pub jacobian: Mat<f64>,
    pub gain: f64,
    pub weight: f64,
}

impl ConstantTask {
    pub fn new(error: Vec<f64>, jacobian: Mat<f64>) -> Self {
        Self {
            error,
            jacobian,
            gain: 1.0,
            weight: 1.0,
        }
    }
}

impl hqp::tasks::Task for ConstantTask {
    fn dim(&self) -> usize {
        self.error.len()
    }
    fn evaluate(
        &mut self,
        _state: &KinematicState,
        error: &mut [f64],
        mut jacobian: faer::MatMut<'_, f64>,
    ) -> Result<(), hqp::tasks::TaskError> {
        error.copy_from_slice(&self.error);
        jacobian.copy_from(self.jacobian.as_ref());
        Ok(())
    }
    fn gain(&self) -> f64 {
        self.gain
    }
    fn weight(&self) -> f64 {
        self.weight
    }
    fn name(&self) -> &str {
        "constant"
    }
}

/// Constraint rows with fixed `A`, bounds and kind.
#[derive(Debug, Clone)]
pub struct ConstantRows {
    pub a: Mat<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub kind: hqp::constraints::ConstraintKind,
}

impl hqp::constraints::Constraint for ConstantRows {
    fn dim(&self) -> usize {
        self.lower.len()
    }
    fn evaluate(
        &mut self,
        _context: &hqp::constraints::ConstraintContext<'_>,
        mut rows: hqp::constraints::ConstraintRows<'_>,
    ) -> Result<(), hqp::tasks::TaskError> {
        rows.a.copy_from(self.a.as_ref());
        rows.lower.copy_from_slice(&self.lower);
        rows.upper.copy_from_slice(&self.upper);
        Ok(())
    }
    fn kind(&self) -> hqp::constraints::ConstraintKind {
        self.kind
    }
    fn name(&self) -> &str {
        "constant rows"
    }
}

/// A random `rows x cols` matrix with entries in [-1, 1].
pub fn random_matrix(rng: &mut Lcg, rows: usize, cols: usize) -> Mat<f64> {
    Mat::from_fn(rows, cols, |_, _| rng.range(-1.0, 1.0))
}

/// `A x` for a dense matrix.
pub fn mat_vec(a: &Mat<f64>, x: &[f64]) -> Vec<f64> {
    (0..a.nrows())
        .map(|i| (0..a.ncols()).map(|j| a[(i, j)] * x[j]).sum())
        .collect()
}

/// How the endoscope sits on the flange.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mount {
    /// The scenario's 0-degree scope: shaft along flange z, tip 0.3 m out.
    Axial,
    /// The paper group's real tool: 30 mm along flange z, then the shaft
    /// along flange -y (frame rotated rpy (pi/2, 0, 0)), tip 0.3 m out.
    Side,
}

/// The VS050 with an endoscope: model, shaft (flange side to tip) and the
/// tip frame, whose axes are the camera's optical frame (z along the shaft).
pub fn endoscope(mount: Mount) -> (Arc<Model>, hqp::tasks::Shaft, FrameId) {
    use hqp::tasks::{FramePoint, Shaft};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    let mut model = vs050();
    let flange = model.frame_id("flange").unwrap();
    let (base, pre) = match mount {
        Mount::Axial => (flange, FramePoint::origin(flange)),
        Mount::Side => {
            let scope = model
                .attach_frame(
                    "endoscope",
                    flange,
                    Isometry3::from_parts(
                        Translation3::new(0.0, 0.0, 0.03),
                        UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                    ),
                )
                .unwrap();
            (scope, FramePoint::origin(scope))
        }
    };
    let tip = model
        .attach_frame("tip", base, Isometry3::translation(0.0, 0.0, 0.3))
        .unwrap();
    (
        Arc::new(model),
        Shaft::new(pre, FramePoint::origin(tip)),
        tip,
    )
}

/// The paper trial's initial configuration (data/paper_trial.json `q0`).
pub const Q0: [f64; 6] = [
    0.0,
    0.45726116569284003,
    1.3747015624611048,
    0.0,
    0.6114982246381168,
    -std::f64::consts::FRAC_PI_2,
];

/// The paper trial's trocar [m].
pub const TROCAR: [f64; 3] = [0.565, 0.0, 0.268];

/// Central finite-difference check of a task's Jacobian at `q`: prepares
/// the task for `model`, then returns the largest absolute difference
/// between the analytic Jacobian and the differences of the task's error
/// along each direction of `v`, taken on the configuration manifold
/// (`q± = integrate(q, ±h e_i)`; for one-entry joints that is `q_i ± h`).
pub fn task_fd_error(
    task: &mut dyn hqp::tasks::Task,
    model: &Arc<Model>,
    q: &[f64],
    h: f64,
) -> f64 {
    task.prepare(model).expect("task fits the model");
    let (m, nv) = (task.dim(), model.nv());
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    let mut e = vec![0.0; m];
    let mut jac = Mat::zeros(m, nv);
    task.evaluate(&state, &mut e, jac.as_mut()).unwrap();
    let (mut ep, mut em) = (vec![0.0; m], vec![0.0; m]);
    let (mut qp, mut qm) = (vec![0.0; model.nq()], vec![0.0; model.nq()]);
    let mut scratch = Mat::zeros(m, nv);
    let mut fd = Mat::zeros(m, nv);
    for i in 0..nv {
        let mut dir = vec![0.0; nv];
        dir[i] = 1.0;
        model.integrate(q, &dir, h, &mut qp).unwrap();
        model.integrate(q, &dir, -h, &mut qm).unwrap();
        state.update(&qp).unwrap();
        task.evaluate(&state, &mut ep, scratch.as_mut()).unwrap();
        state.update(&qm).unwrap();
        task.evaluate(&state, &mut em, scratch.as_mut()).unwrap();
        for r in 0..m {
            fd[(r, i)] = (ep[r] - em[r]) / (2.0 * h);
        }
    }
    max_abs_diff(&jac, &fd)
}

/// A random kinematic tree of `links` links (2..): each link hangs from a
/// random earlier one through a revolute, continuous, prismatic or fixed
/// joint (random origins and non-unit axes), and about one movable joint in
/// five mimics an earlier movable joint (multiplier in [-2, 2], offset in
/// [-0.5, 0.5]). Joint names are shuffled so that file order is not model
/// order. Every link gets a velocity limit.
pub fn random_tree_urdf(seed: u64, links: usize) -> String {
    let mut rng = Lcg(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(7));
    let mut xml = String::from("<robot name=\"random_tree\">\n<link name=\"l0\"/>\n");
    let mut movable: Vec<String> = Vec::new();
    for i in 1..links {
        let parent = (rng.range(0.0, i as f64) as usize).min(i - 1);
        let kind = ["revolute", "continuous", "prismatic", "fixed", "revolute"]
            [(rng.range(0.0, 5.0) as usize).min(4)];
        // Names sort differently from creation order.
        let name = format!("j{}_{i}", (rng.range(0.0, 1000.0) as usize));
        let mimic = if kind != "fixed"
            && kind != "continuous"
            && !movable.is_empty()
            && rng.range(0.0, 1.0) < 0.2
        {
            let leader =
                &movable[(rng.range(0.0, movable.len() as f64) as usize).min(movable.len() - 1)];
            format!(
                "<mimic joint=\"{leader}\" multiplier=\"{}\" offset=\"{}\"/>",
                rng.range(-2.0, 2.0),
                rng.range(-0.5, 0.5)
            )
        } else {
            String::new()
        };
        xml += &format!(
            "<link name=\"l{i}\"/><joint name=\"{name}\" type=\"{kind}\"><parent link=\"l{parent}\"/><child link=\"l{i}\"/><origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/><axis xyz=\"{} {} {}\"/><limit lower=\"-1.5\" upper=\"1.5\" velocity=\"2\" effort=\"1\"/>{mimic}</joint>\n",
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
        if kind != "fixed" && kind != "continuous" && mimic.is_empty() {
            movable.push(name);
        }
    }
    xml + "</robot>\n"
}

/// `xml` with an `<inertial>` given to about four links in five (`<link
/// name="..."/>` elements): a mass in [0.1, 5] kg (one in ten exactly 0), a
/// centre of mass within 0.3 m of the link origin, a random `rpy` (which
/// must not move it) and a diagonal inertia. The rest stay massless.
pub fn with_random_inertials(xml: &str, seed: u64) -> String {
    let mut rng = Lcg(seed.wrapping_mul(0xA24B_AED4_963E_E407).wrapping_add(3));
    let mut out = String::with_capacity(xml.len() * 2);
    let mut rest = xml;
    while let Some(start) = rest.find("<link name=\"") {
        let end = start + rest[start..].find("/>").expect("an empty link element");
        out += &rest[..start];
        let open = &rest[start..end];
        if rng.range(0.0, 1.0) < 0.8 {
            let mass = if rng.range(0.0, 1.0) < 0.1 {
                0.0
            } else {
                rng.range(0.1, 5.0)
            };
            out += &format!(
                "{open}><inertial><origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/><mass value=\"{mass}\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial></link>",
                rng.range(-0.3, 0.3),
                rng.range(-0.3, 0.3),
                rng.range(-0.3, 0.3),
                rng.range(-3.0, 3.0),
                rng.range(-1.5, 1.5),
                rng.range(-3.0, 3.0),
            );
        } else {
            out += &rest[start..end + 2];
        }
        rest = &rest[end + 2..];
    }
    out + rest
}

/// A random configuration of `model`: one-entry joints in [-1.4, 1.4], a
/// free-flyer base anywhere in [-1, 1]^3 with a random unit quaternion, a
/// planar base in [-1, 1]^2 with a heading in [-pi, pi].
pub fn random_configuration(model: &Model, rng: &mut Lcg) -> Vec<f64> {
    use hqp::model::JointKind;
    let mut q = model.neutral();
    for j in model.joints().iter().filter(|j| j.mimic.is_none()) {
        let s = j.q_range().start;
        match j.kind {
            JointKind::FreeFlyer => {
                for k in 0..3 {
                    q[s + k] = rng.range(-1.0, 1.0);
                }
                let quat = nalgebra::Quaternion::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                )
                .normalize();
                q[s + 3..s + 7].copy_from_slice(&[quat.i, quat.j, quat.k, quat.w]);
            }
            JointKind::Planar => {
                q[s] = rng.range(-1.0, 1.0);
                q[s + 1] = rng.range(-1.0, 1.0);
                q[s + 2] = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
            }
            // Inside the joint's limits (a leader's are narrowed by its
            // mimic followers'), and within +-1.4 rad or m.
            _ => q[s] = rng.range(j.lower.max(-1.4), j.upper.min(1.4)),
        }
    }
    q
}

/// Central finite differences in `v` coordinates of a pose-valued function of
/// the configuration: column `i` is `[(p+ - p-) / 2h; log(R+ R-^T) / 2h]`
/// with `q± = integrate(q, ±h e_i)` (the velocity of the pose's origin and its
/// angular velocity, in the axes the pose is expressed in).
pub fn finite_difference_in_v(
    model: &Model,
    q: &[f64],
    h: f64,
    mut pose: impl FnMut(&[f64]) -> nalgebra::Isometry3<f64>,
) -> Mat<f64> {
    let nv = model.nv();
    let mut out = Mat::zeros(6, nv);
    let (mut qp, mut qm) = (vec![0.0; model.nq()], vec![0.0; model.nq()]);
    for i in 0..nv {
        let mut e = vec![0.0; nv];
        e[i] = 1.0;
        model.integrate(q, &e, h, &mut qp).unwrap();
        model.integrate(q, &e, -h, &mut qm).unwrap();
        let (tp, tm) = (pose(&qp), pose(&qm));
        let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let dr = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        for r in 0..3 {
            out[(r, i)] = dp[r];
            out[(r + 3, i)] = dr[r];
        }
    }
    out
}

/// Clarabel with its default settings, or `None` when the crate is built
/// without its `clarabel` feature (tests then use the dense backend alone).
#[allow(dead_code)]
pub fn clarabel_backend() -> Option<hqp::solver::BackendKind> {
    #[cfg(feature = "clarabel")]
    return Some(hqp::solver::BackendKind::Clarabel(
        hqp::solver::ClarabelSettings::default(),
    ));
    #[cfg(not(feature = "clarabel"))]
    None
}
