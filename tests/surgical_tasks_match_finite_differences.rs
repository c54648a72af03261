//! RCM (all three forms), insertion depth (task and constraint row) and
//! image-point Jacobians equal central finite differences over random VS050
//! configurations, for an axial and a side-mounted endoscope.

mod common;

use std::sync::Arc;

use common::{Mount, endoscope};
use faer::Mat;
use hqp::constraints::{Constraint, ConstraintContext, ConstraintRows, InsertionDepthConstraint};
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::{Point3, Vector3};
use hqp::tasks::{
    ImagePointTask, ImageTarget, InsertionDepthTask, PinholeCamera, RcmForm, RcmTask, Shaft,
};
use proptest::prelude::*;

const H: f64 = 1e-6;

/// A configuration near the trial's q0 (the endoscope must point at the
/// trocar region for the tasks to be defined), plus a trocar placed on the
/// shaft at `along` of its length and offset sideways by `offset` [m].
fn setup(
    mount: Mount,
    dq: &[f64],
    along: f64,
    offset: [f64; 2],
) -> (
    Arc<Model>,
    Shaft,
    hqp::model::FrameId,
    Vec<f64>,
    Vector3<f64>,
) {
    let (model, shaft, tip) = endoscope(mount);
    let q: Vec<f64> = common::Q0.iter().zip(dq).map(|(a, b)| a + b).collect();
    let mut state = KinematicState::new(model.clone());
    state.update(&q).unwrap();
    let pre = state
        .point_position(shaft.pre.frame, &shaft.pre.point)
        .unwrap();
    let post = state
        .point_position(shaft.post.frame, &shaft.post.point)
        .unwrap();
    let s = (post - pre).normalize();
    let a = s
        .cross(&Vector3::x())
        .try_normalize(1e-9)
        .unwrap_or_else(|| s.cross(&Vector3::y()).normalize());
    let b = s.cross(&a);
    let trocar = pre + (post - pre) * along + a * offset[0] + b * offset[1];
    (model, shaft, tip, q, trocar)
}

fn mounts() -> impl Strategy<Value = Mount> {
    prop::sample::select(vec![Mount::Axial, Mount::Side])
}

fn perturbation() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-0.4f64..0.4, 6)
}

proptest! {
    #![proptest_config(common::config(64))]

    #[test]
    fn rcm_jacobians_match_finite_differences(
        mount in mounts(), dq in perturbation(), along in 0.2f64..0.9,
        off in prop::array::uniform2(-0.01f64..0.01),
    ) {
        let (model, shaft, _, q, trocar) = setup(mount, &dq, along, off);
        for form in [RcmForm::Scalar, RcmForm::Orthogonal, RcmForm::Full] {
            let mut task = RcmTask::new(shaft, trocar, form).unwrap();
            hqp::tasks::Task::prepare(&mut task, &model).unwrap();
            let err = common::task_fd_error(&mut task, &model, &q, H);
            prop_assert!(err < 1e-6, "{form:?}: Jacobian off by {err:e}");
        }
    }

    #[test]
    fn insertion_depth_jacobians_match_finite_differences(
        mount in mounts(), dq in perturbation(), along in 0.2f64..0.9,
        off in prop::array::uniform2(-0.01f64..0.01),
    ) {
        let (model, shaft, _, q, trocar) = setup(mount, &dq, along, off);
        let mut task = InsertionDepthTask::new(shaft, trocar, 0.05).unwrap();
        hqp::tasks::Task::prepare(&mut task, &model).unwrap();
        let err = common::task_fd_error(&mut task, &model, &q, H);
        prop_assert!(err < 1e-6, "insertion task Jacobian off by {err:e}");

        // The constraint's row is the same derivative; its bounds are the
        // damper on the current depth.
        let mut c = InsertionDepthConstraint::new(shaft, trocar, 0.04, 0.06).unwrap();
        hqp::constraints::Constraint::prepare(&mut c, &model).unwrap();
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let (mut a, mut lo, mut hi) = (Mat::zeros(1, 6), [0.0], [0.0]);
        let zeros = [0.0; 6];
        let ctx = ConstraintContext { state: &state, dt: 0.002, previous_qdot: &zeros };
        c.evaluate(&ctx, ConstraintRows { a: a.as_mut(), lower: &mut lo, upper: &mut hi }).unwrap();
        let mut e = [0.0];
        let mut jt = Mat::zeros(1, 6);
        hqp::tasks::Task::evaluate(&mut task, &state, &mut e, jt.as_mut()).unwrap();
        prop_assert!(common::max_abs_diff(&a, &jt) < 1e-15);
        let d = shaft.geometry(&state, &trocar).unwrap().insertion_depth;
        prop_assert!((lo[0] - 20.0 * (0.04 - d)).abs() < 1e-12 && (hi[0] - 20.0 * (0.06 - d)).abs() < 1e-12);
    }

    #[test]
    fn image_point_jacobian_matches_finite_differences(
        mount in mounts(), dq in perturbation(),
        xy in prop::array::uniform2(-0.5f64..0.5), depth in 0.03f64..0.3,
    ) {
        let (model, _, tip, q, _) = setup(mount, &dq, 0.5, [0.0, 0.0]);
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        // A world point in front of the camera.
        let local = Point3::new(xy[0] * depth, xy[1] * depth, depth);
        let world = (state.frame_pose(tip).unwrap() * local).coords;
        let camera = PinholeCamera::new(tip, 1100.0, 1100.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap();
        let mut task = ImagePointTask::new(camera, ImageTarget::World(world)).unwrap();
        hqp::tasks::Task::prepare(&mut task, &model).unwrap();
        // Pixel errors are ~1e3 and the Jacobian ~1e4 px/rad: compare
        // relative to that scale.
        let err = common::task_fd_error(&mut task, &model, &q, H);
        prop_assert!(err < 1e-6 * 1e4, "image Jacobian off by {err:e} px/rad");
    }
}

#[test]
fn scalar_rcm_is_defined_at_and_near_zero_error() {
    let (model, shaft, _, q, trocar) = setup(Mount::Axial, &[0.0; 6], 0.5, [0.0, 0.0]);
    let mut state = KinematicState::new(model.clone());
    state.update(&q).unwrap();
    // Exactly on the shaft line (up to rounding): e ~ 1e-17, J finite, unit-norm direction.
    let mut task = RcmTask::new(shaft, trocar, RcmForm::Scalar).unwrap();
    hqp::tasks::Task::prepare(&mut task, &model).unwrap();
    let (mut e, mut j) = ([0.0], Mat::zeros(1, 6));
    hqp::tasks::Task::evaluate(&mut task, &state, &mut e, j.as_mut()).unwrap();
    assert!(e[0] < 1e-15, "e = {}", e[0]);
    assert!((0..6).all(|c| j[(0, c)].is_finite()));
    // Near zero (1 um), the gradient is well defined and matches FD.
    let (_, _, _, q2, trocar2) = setup(Mount::Axial, &[0.0; 6], 0.5, [1e-6, 0.0]);
    let mut near = RcmTask::new(shaft, trocar2, RcmForm::Scalar).unwrap();
    hqp::tasks::Task::prepare(&mut near, &model).unwrap();
    let err = common::task_fd_error(&mut near, &model, &q2, 1e-9);
    assert!(err < 1e-5, "FD mismatch {err:e} at 1 um");
    // The vector forms are exact at zero: e_v = 0, J = dp_rcm/dq.
    let mut full = RcmTask::new(shaft, trocar, RcmForm::Full).unwrap();
    hqp::tasks::Task::prepare(&mut full, &model).unwrap();
    let err = common::task_fd_error(&mut full, &model, &q, H);
    assert!(err < 1e-6, "full form at zero off by {err:e}");
    let mut orth = RcmTask::new(shaft, trocar, RcmForm::Orthogonal).unwrap();
    hqp::tasks::Task::prepare(&mut orth, &model).unwrap();
    let err = common::task_fd_error(&mut orth, &model, &q, H);
    assert!(err < 1e-6, "orthogonal form at zero off by {err:e}");
}

#[test]
fn scalar_rcm_at_exact_zero_keeps_its_previous_direction() {
    // A trocar exactly at p_rcm computed the same way as the task does.
    let (model, shaft, _, q, _) = setup(Mount::Axial, &[0.0; 6], 0.5, [0.0, 0.0]);
    let mut state = KinematicState::new(model.clone());
    state.update(&q).unwrap();
    let near_trocar = setup(Mount::Axial, &[0.0; 6], 0.5, [1e-4, 0.0]).4;
    let mut task = RcmTask::new(shaft, near_trocar, RcmForm::Scalar).unwrap();
    hqp::tasks::Task::prepare(&mut task, &model).unwrap();
    let (mut e, mut j1, mut j2) = ([0.0], Mat::zeros(1, 6), Mat::zeros(1, 6));
    hqp::tasks::Task::evaluate(&mut task, &state, &mut e, j1.as_mut()).unwrap();
    let on_line = shaft.geometry(&state, &near_trocar).unwrap().rcm_point;
    task.set_trocar(on_line).unwrap();
    hqp::tasks::Task::evaluate(&mut task, &state, &mut e, j2.as_mut()).unwrap();
    // At rounding level the error counts as zero and the last direction
    // (orthogonal to the shaft already) is kept: the row is unchanged.
    assert_eq!(e[0], 0.0);
    assert!(common::max_abs_diff(&j1, &j2) < 1e-12);
}

/// At the paper trial's start the RCM error is at rounding level (about
/// 1e-16 m), whose direction is noise. It counts as zero, and the row's
/// direction is orthogonal to the shaft (it used to be the noise: cosine
/// 0.087 with the shaft).
#[test]
fn scalar_rcm_at_rounding_level_uses_a_direction_orthogonal_to_the_shaft() {
    let (model, shaft, _) = common::endoscope(Mount::Axial);
    let mut state = KinematicState::new(model.clone());
    state.update(&common::Q0).unwrap();
    let trocar = Vector3::from(common::TROCAR);
    let g = shaft.geometry(&state, &trocar).unwrap();
    let e = g.rcm_error.norm();
    assert!(e > 0.0 && e < RcmTask::ZERO_ERROR * g.length, "e = {e:e}");
    let mut task = RcmTask::new(shaft, trocar, RcmForm::Scalar).unwrap();
    hqp::tasks::Task::prepare(&mut task, &model).unwrap();
    let (mut err, mut j) = ([1.0], Mat::zeros(1, 6));
    hqp::tasks::Task::evaluate(&mut task, &state, &mut err, j.as_mut()).unwrap();
    assert_eq!(err[0], 0.0);
    let p_e = task.scalar_direction().unwrap();
    assert!((p_e.norm() - 1.0).abs() < 1e-15);
    assert!(
        p_e.dot(&g.direction).abs() < 1e-15,
        "cosine {}",
        p_e.dot(&g.direction)
    );
    // Just above the threshold the error is its own direction again.
    let above = trocar + g.rcm_error / e * (2.0 * RcmTask::ZERO_ERROR * g.length);
    task.set_trocar(above).unwrap();
    hqp::tasks::Task::evaluate(&mut task, &state, &mut err, j.as_mut()).unwrap();
    assert!(err[0] > RcmTask::ZERO_ERROR * g.length);
}
