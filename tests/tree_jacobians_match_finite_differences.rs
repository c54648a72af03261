//! Frame, point and relative Jacobians of random trees (revolute, continuous,
//! prismatic, fixed and mimic joints, on a fixed, free-flyer or planar root)
//! agree with central finite differences taken on the configuration manifold
//! (`Model::integrate`) to 1e-6.

mod common;

use std::sync::Arc;

use common::Lcg;
use faer::Mat;
use hqp::model::{
    FrameId, JacobianFrame, KinematicState, Model, RelativeAxes, RootJoint, UrdfOptions,
};
use nalgebra::{Isometry3, Matrix3, Vector3};
use proptest::prelude::*;

const H: f64 = 1e-6;
const TOL: f64 = 1e-6;

fn model(seed: u64, links: usize, root: usize) -> Arc<Model> {
    let root = [RootJoint::Fixed, RootJoint::FreeFlyer, RootJoint::Planar][root];
    let xml = common::random_tree_urdf(seed, links);
    let options = UrdfOptions::new().with_root_joint(root);
    Arc::new(Model::from_urdf_str_with_options(&xml, &options).expect("random tree loads"))
}

fn pose_at(model: &Arc<Model>, q: &[f64], frame: FrameId) -> Isometry3<f64> {
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    *state.frame_pose(frame).unwrap()
}

/// `[R 0; 0 R] * m`.
fn rotate(r: &Matrix3<f64>, m: &Mat<f64>) -> Mat<f64> {
    let mut out = Mat::zeros(6, m.ncols());
    for c in 0..m.ncols() {
        for block in [0, 3] {
            let v = Vector3::new(m[(block, c)], m[(block + 1, c)], m[(block + 2, c)]);
            let w = r * v;
            for k in 0..3 {
                out[(block + k, c)] = w[k];
            }
        }
    }
    out
}

proptest! {
    #![proptest_config(common::config(48))]

    #[test]
    fn frame_point_and_relative_jacobians_match_finite_differences(
        seed in any::<u64>(),
        links in 2usize..14,
        root in 0usize..3,
        picks in proptest::array::uniform3(any::<prop::sample::Index>()),
    ) {
        let model = model(seed, links, root);
        let mut rng = Lcg(seed ^ 0x5555);
        let q = common::random_configuration(&model, &mut rng);
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let frames: Vec<FrameId> = picks
            .iter()
            .map(|p| model.frame_id(model.frame_names().nth(p.index(model.frame_count())).unwrap()).unwrap())
            .collect();
        let (a, b) = (frames[0], frames[1]);
        let nv = model.nv();
        let mut jac = Mat::zeros(6, nv);

        // Frame Jacobian, both axes.
        let fd = common::finite_difference_in_v(&model, &q, H, |q| pose_at(&model, q, a));
        state.frame_jacobian_into(a, JacobianFrame::WorldAligned, jac.as_mut()).unwrap();
        prop_assert!(common::max_abs_diff(&jac, &fd) < TOL, "world-aligned {}", common::max_abs_diff(&jac, &fd));
        let r_a = state.frame_pose(a).unwrap().rotation.to_rotation_matrix().into_inner();
        state.frame_jacobian_into(a, JacobianFrame::Local, jac.as_mut()).unwrap();
        let local = rotate(&r_a.transpose(), &fd);
        prop_assert!(common::max_abs_diff(&jac, &local) < TOL);

        // Point Jacobian of a point fixed on frame c.
        let c = frames[2];
        let point = Vector3::new(0.1, -0.2, 0.05);
        let fd = common::finite_difference_in_v(&model, &q, H, |q| {
            let pose = pose_at(&model, q, c);
            Isometry3::from_parts((pose * nalgebra::Point3::from(point)).coords.into(), pose.rotation)
        });
        let mut pj = Mat::zeros(3, nv);
        state.point_jacobian_into(c, &point, pj.as_mut()).unwrap();
        let mut worst = 0.0f64;
        for r in 0..3 {
            for k in 0..nv {
                worst = worst.max((pj[(r, k)] - fd[(r, k)]).abs());
            }
        }
        prop_assert!(worst < TOL, "point {worst}");

        // Relative Jacobian: differences of b_from_a, in b's axes, then the
        // other two axes by rotation.
        let fd = common::finite_difference_in_v(&model, &q, H, |q| {
            let mut s = KinematicState::new(model.clone());
            s.update(q).unwrap();
            s.relative_pose(a, b).unwrap()
        });
        state.relative_frame_jacobian_into(a, b, RelativeAxes::Reference, jac.as_mut()).unwrap();
        prop_assert!(common::max_abs_diff(&jac, &fd) < TOL, "relative {}", common::max_abs_diff(&jac, &fd));
        let r_b = state.frame_pose(b).unwrap().rotation.to_rotation_matrix().into_inner();
        state.relative_frame_jacobian_into(a, b, RelativeAxes::WorldAligned, jac.as_mut()).unwrap();
        prop_assert!(common::max_abs_diff(&jac, &rotate(&r_b, &fd)) < TOL);
        let r_ba = state.relative_pose(a, b).unwrap().rotation.to_rotation_matrix().into_inner();
        state.relative_frame_jacobian_into(a, b, RelativeAxes::Frame, jac.as_mut()).unwrap();
        prop_assert!(common::max_abs_diff(&jac, &rotate(&r_ba.transpose(), &fd)) < TOL);
    }

    #[test]
    fn shared_joints_give_exactly_zero_relative_columns(seed in any::<u64>(), links in 3usize..14) {
        let model = model(seed, links, 1);
        let mut rng = Lcg(seed);
        let q = common::random_configuration(&model, &mut rng);
        let mut state = KinematicState::new(model.clone());
        state.update(&q).unwrap();
        let mut jac = Mat::zeros(6, model.nv());
        let last = FrameId::index(model.frame_id(model.frame_names().last().unwrap()).unwrap());
        let (a, b) = (model.frame_id(model.frame_names().nth(last).unwrap()).unwrap(),
                      model.frame_id(model.frame_names().nth(last / 2 + 1).unwrap()).unwrap());
        state.relative_frame_jacobian_into(a, b, RelativeAxes::Frame, jac.as_mut()).unwrap();
        // The free-flyer base moves both frames alike: its 6 columns vanish exactly.
        for c in 0..6 {
            for r in 0..6 {
                prop_assert_eq!(jac[(r, c)], 0.0);
            }
        }
    }

    #[test]
    fn integrate_then_difference_returns_the_velocity(seed in any::<u64>(), links in 2usize..10, root in 0usize..3) {
        let model = model(seed, links, root);
        let mut rng = Lcg(seed ^ 0xABCD);
        let q0 = common::random_configuration(&model, &mut rng);
        let v: Vec<f64> = (0..model.nv()).map(|_| rng.range(-1.0, 1.0)).collect();
        let mut q1 = vec![0.0; model.nq()];
        model.integrate(&q0, &v, 0.5, &mut q1).unwrap();
        let mut back = vec![0.0; model.nv()];
        model.difference(&q0, &q1, &mut back).unwrap();
        for (x, y) in back.iter().zip(&v) {
            prop_assert!((x - 0.5 * y).abs() < 1e-9, "{x} vs {}", 0.5 * y);
        }
    }
}
