//! `tasks::pose_from_matrix` and `rotation_from_matrix` (what the Python
//! bindings read every target through) on hostile matrices: huge, tiny,
//! non-finite, scaled, sheared, reflected. Either a typed error, or a pose
//! whose rotation is a unit quaternion within the tolerance of the matrix
//! given; never a panic, never a non-finite pose.

#[path = "common/proptest_config.rs"]
mod proptest_config;

use hqp::nalgebra::{Matrix3, Matrix4, UnitQuaternion};
use hqp::tasks::{ROTATION_MATRIX_TOLERANCE, pose_from_matrix, rotation_from_matrix};
use proptest::prelude::*;

fn entry() -> impl Strategy<Value = f64> {
    prop_oneof![
        -2.0..2.0f64,
        Just(0.0),
        Just(1.0),
        Just(-1.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(1e300),
        Just(1e-300),
        Just(5e-324),
    ]
}

/// A rotation, then possibly broken: an entry replaced, a scale, a flip.
fn matrix() -> impl Strategy<Value = Matrix4<f64>> {
    (
        (-4.0..4.0f64, -4.0..4.0f64, -4.0..4.0f64),
        prop::array::uniform3(-1e3..1e3f64),
        prop::option::of((0usize..16, entry())),
        prop_oneof![Just(1.0), Just(-1.0), 0.5..2.0f64, Just(1.0 + 1e-9)],
    )
        .prop_map(|((r, p, y), t, broken, scale)| {
            let mut m = UnitQuaternion::from_euler_angles(r, p, y).to_homogeneous();
            m[(0, 3)] = t[0];
            m[(1, 3)] = t[1];
            m[(2, 3)] = t[2];
            m[(0, 0)] *= scale;
            if let Some((i, v)) = broken {
                m[(i % 4, i / 4)] = v;
            }
            m
        })
}

proptest! {
    #![proptest_config(proptest_config::config(2000))]

    #[test]
    fn a_matrix_is_a_pose_or_a_typed_error(m in matrix()) {
        match pose_from_matrix(&m) {
            Ok(pose) => {
                prop_assert!(pose.translation.vector.iter().all(|v| v.is_finite()));
                let q = pose.rotation.coords;
                prop_assert!((q.norm() - 1.0).abs() < 1e-12);
                // The rotation is the matrix's, to its tolerance.
                let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
                let back = pose.rotation.to_rotation_matrix().into_inner();
                prop_assert!((back - r).amax() < 10.0 * ROTATION_MATRIX_TOLERANCE);
                prop_assert_eq!(m.fixed_view::<1, 4>(3, 0).into_owned(), Matrix4::identity().fixed_view::<1, 4>(3, 0).into_owned());
            }
            Err(e) => prop_assert!(e.to_string().contains("pose matrix") || e.to_string().contains("rotation matrix")),
        }
    }

    #[test]
    fn a_3x3_is_a_rotation_or_a_typed_error(m in matrix()) {
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        if let Ok(q) = rotation_from_matrix(&r) {
            prop_assert!((q.coords.norm() - 1.0).abs() < 1e-12);
            let back = q.to_rotation_matrix().into_inner();
            prop_assert!((back - r).amax() < 10.0 * ROTATION_MATRIX_TOLERANCE);
        }
    }
}
