//! Poses and rotations from matrices, as Python (numpy) and most robotics
//! tools write them: a 4 x 4 homogeneous transform, a 3 x 3 rotation.

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

use super::TaskError;

/// How far from orthonormal a rotation matrix may be: `max |R^T R - I|`
/// (every entry) and `|det R - 1|`. Matrices written from a rotation in
/// double precision are within 1e-15; 1e-6 accepts the rounding of a
/// matrix written with six or seven decimals and refuses anything that is
/// not a rotation (a scaled or sheared matrix, a reflection).
pub const ROTATION_MATRIX_TOLERANCE: f64 = 1e-6;

/// The rotation of a 3 x 3 rotation matrix (the nearest unit quaternion).
///
/// # Errors
/// [`TaskError::InvalidParameter`] for a non-finite entry or a matrix that
/// is not a proper rotation to [`ROTATION_MATRIX_TOLERANCE`].
pub fn rotation_from_matrix(r: &Matrix3<f64>) -> Result<UnitQuaternion<f64>, TaskError> {
    if !r.iter().all(|v| v.is_finite()) {
        return Err(TaskError::InvalidParameter {
            name: "rotation matrix",
            reason: "must be finite",
        });
    }
    let gram = r.transpose() * r - Matrix3::identity();
    if gram.amax() > ROTATION_MATRIX_TOLERANCE
        || (r.determinant() - 1.0).abs() > ROTATION_MATRIX_TOLERANCE
    {
        return Err(TaskError::InvalidParameter {
            name: "rotation matrix",
            reason: "must be orthonormal with determinant 1 (to 1e-6)",
        });
    }
    // The quaternion of a matrix that is orthonormal only to the tolerance
    // is not of unit norm: normalise it (the nearest rotation's).
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Ok(UnitQuaternion::from_quaternion(q.into_inner()))
}

/// The pose of a 4 x 4 homogeneous transform `[R p; 0 0 0 1]`
/// (`base_from_frame`: `p` in \[m\]).
///
/// # Errors
/// [`TaskError::InvalidParameter`] for a non-finite entry, a last row other
/// than `[0 0 0 1]`, or a rotation block that [`rotation_from_matrix`]
/// refuses.
pub fn pose_from_matrix(m: &Matrix4<f64>) -> Result<Isometry3<f64>, TaskError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(TaskError::InvalidParameter {
            name: "pose matrix",
            reason: "must be finite",
        });
    }
    if m[(3, 0)] != 0.0 || m[(3, 1)] != 0.0 || m[(3, 2)] != 0.0 || m[(3, 3)] != 1.0 {
        return Err(TaskError::InvalidParameter {
            name: "pose matrix",
            reason: "the last row must be [0, 0, 0, 1]",
        });
    }
    let rotation = rotation_from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned())?;
    let t = Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    Ok(Isometry3::from_parts(t, rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_survives_its_matrix() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -1.2, 2.9),
        );
        let back = pose_from_matrix(&pose.to_homogeneous()).unwrap();
        assert!((back.translation.vector - pose.translation.vector).amax() < 1e-15);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-14);
    }

    /// Regression (found by tests/pose_matrices.rs): a matrix orthonormal
    /// only to the tolerance (one entry 1 + 1e-9) gave a quaternion of norm
    /// 1 + 5e-10, which every later product carried.
    #[test]
    fn a_nearly_orthonormal_matrix_gives_a_unit_quaternion() {
        let mut m = Matrix3::identity();
        m[(0, 0)] = 1.000000001;
        let q = rotation_from_matrix(&m).unwrap();
        assert!((q.coords.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn what_is_not_a_pose_is_refused() {
        let mut m = Matrix4::identity();
        m[(0, 0)] = 2.0;
        assert!(pose_from_matrix(&m).is_err());
        let mut m = Matrix4::identity();
        m[(0, 0)] = -1.0; // a reflection
        assert!(pose_from_matrix(&m).is_err());
        let mut m = Matrix4::identity();
        m[(3, 0)] = 1.0;
        assert!(pose_from_matrix(&m).is_err());
        let mut m = Matrix4::identity();
        m[(1, 3)] = f64::NAN;
        assert!(pose_from_matrix(&m).is_err());
        assert!(rotation_from_matrix(&Matrix3::zeros()).is_err());
    }
}
