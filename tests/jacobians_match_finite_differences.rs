//! Every analytic Jacobian equals central finite differences of the poses to
//! 1e-6, on the VS050 and on random 7-DOF chains with revolute, continuous,
//! prismatic and fixed joints.

mod common;

use std::sync::Arc;

use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState, Model};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

const H: f64 = 1e-6;
const TOL: f64 = 1e-6;

fn check_all_frames(model: &Arc<Model>, q: &[f64]) -> Result<(), TestCaseError> {
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    let point = Vector3::new(0.03, -0.02, 0.11);
    let mut jp = Mat::zeros(3, model.dof());
    for f in 0..model.frame_count() {
        let frame = model.frame_id(model.frame_names().nth(f).unwrap()).unwrap();
        let fd = common::finite_difference_frame_jacobian(model, frame, q, H);
        let world = common::frame_jacobian(model, frame, q, JacobianFrame::WorldAligned);
        let err = common::max_abs_diff(&world, &fd);
        prop_assert!(
            err < TOL,
            "frame {f}: world-aligned Jacobian off by {err:e}"
        );

        // Local = rotate both blocks into the frame's axes.
        let local = common::frame_jacobian(model, frame, q, JacobianFrame::Local);
        let r = state
            .frame_pose(frame)
            .unwrap()
            .rotation
            .to_rotation_matrix();
        let mut rotated = Mat::zeros(6, model.dof());
        for j in 0..model.dof() {
            for blk in [0, 3] {
                let v = Vector3::new(world[(blk, j)], world[(blk + 1, j)], world[(blk + 2, j)]);
                let l = r.inverse() * v;
                for i in 0..3 {
                    rotated[(blk + i, j)] = l[i];
                }
            }
        }
        let err = common::max_abs_diff(&local, &rotated);
        prop_assert!(err < 1e-12, "frame {f}: local Jacobian off by {err:e}");

        state
            .point_jacobian_into(frame, &point, jp.as_mut())
            .unwrap();
        let fd = common::finite_difference_point_jacobian(model, frame, &point, q, H);
        let err = common::max_abs_diff(&jp, &fd);
        prop_assert!(err < TOL, "frame {f}: point Jacobian off by {err:e}");
    }
    Ok(())
}

fn vs050_with_tool() -> Arc<Model> {
    let mut model = common::vs050();
    let flange = model.frame_id("flange").unwrap();
    let tool = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.03),
        UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
    );
    let scope = model.attach_frame("endoscope", flange, tool).unwrap();
    model
        .attach_frame("tip", scope, Isometry3::translation(0.0, 0.0, 0.3))
        .unwrap();
    Arc::new(model)
}

proptest! {
    #![proptest_config(common::config(64))]

    #[test]
    fn vs050_jacobians_match_finite_differences(q in common::configuration(&common::vs050())) {
        check_all_frames(&vs050_with_tool(), &q)?;
    }

    #[test]
    fn random_chain_jacobians_match_finite_differences(seed in any::<u64>(), unit in prop::collection::vec(-1.0f64..1.0, 7)) {
        let model = Arc::new(Model::from_urdf_str(&common::random_chain_urdf(seed)).unwrap());
        prop_assert_eq!(model.dof(), 7);
        let q: Vec<f64> = unit.iter().map(|u| 1.5 * u).collect();
        check_all_frames(&model, &q)?;
    }
}

#[test]
fn random_chain_has_the_joint_kinds_it_was_built_with() {
    use hqp::model::JointKind::*;
    let model = Model::from_urdf_str(&common::random_chain_urdf(7)).unwrap();
    let kinds: Vec<_> = model.joints().iter().map(|j| j.kind).collect();
    assert_eq!(
        kinds,
        [
            Revolute, Prismatic, Revolute, Continuous, Revolute, Prismatic, Revolute
        ]
    );
    // base, 7 joint links, 3 fixed links in between, tool
    assert_eq!(model.frame_count(), 1 + 7 + 3 + 1);
    assert_eq!(model.frame_name(model.tip().unwrap()).unwrap(), "tool");
}

/// Every Jacobian writer overwrites its whole output: one filled with NaN,
/// contiguous or a transposed (strided) view, ends with the same bits as a
/// fresh zero matrix (the zeroing of the columns outside the frame's chain
/// is exercised on both of its paths).
#[test]
fn jacobians_overwrite_a_dirty_output_contiguous_or_strided() {
    use hqp::model::RelativeAxes;
    let model = Arc::new(common::vs050());
    let n = model.dof();
    let mut state = KinematicState::new(model.clone());
    let q: Vec<f64> = (0..model.nq()).map(|i| 0.3 - 0.1 * i as f64).collect();
    state.update(&q).unwrap();
    let names: Vec<String> = model.frame_names().map(str::to_owned).collect();
    // A frame halfway up the chain: the later joints' columns are zero
    // (and, relative to the tip, the shared joints' cancel).
    let (mid, tip) = (
        model.frame_id(&names[names.len() / 2]).unwrap(),
        model.frame_id(names.last().unwrap()).unwrap(),
    );
    let point = Vector3::new(0.01, 0.02, 0.03);
    type Writer<'a> = Box<dyn Fn(faer::MatMut<'_, f64>) + 'a>;
    let writers: Vec<(&str, usize, Writer<'_>)> = vec![
        (
            "frame",
            6,
            Box::new(|out| {
                state
                    .frame_jacobian_into(mid, JacobianFrame::Local, out)
                    .unwrap()
            }),
        ),
        (
            "relative",
            6,
            Box::new(|out| {
                state
                    .relative_frame_jacobian_into(mid, tip, RelativeAxes::Frame, out)
                    .unwrap()
            }),
        ),
        (
            "point",
            3,
            Box::new(|out| state.point_jacobian_into(mid, &point, out).unwrap()),
        ),
    ];
    for (name, rows, write) in &writers {
        let mut fresh = Mat::<f64>::zeros(*rows, n);
        write(fresh.as_mut());
        let zero_columns = (0..n).filter(|&c| (0..*rows).all(|r| fresh[(r, c)] == 0.0));
        assert!(zero_columns.count() > 0, "{name}: no column to zero");
        let mut dirty = Mat::<f64>::from_fn(*rows, n, |_, _| f64::NAN);
        write(dirty.as_mut());
        let mut transposed = Mat::<f64>::from_fn(n, *rows, |_, _| f64::NAN);
        write(transposed.as_mut().transpose_mut());
        for r in 0..*rows {
            for c in 0..n {
                assert_eq!(
                    dirty[(r, c)].to_bits(),
                    fresh[(r, c)].to_bits(),
                    "{name} ({r}, {c})"
                );
                assert_eq!(
                    transposed[(c, r)].to_bits(),
                    fresh[(r, c)].to_bits(),
                    "{name}, strided ({r}, {c})"
                );
            }
        }
    }
}
