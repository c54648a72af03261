//! P and T slave-mode poses to and from a flange pose in the robot's base
//! frame: one convention for the session and the simulator.
//!
//! - P (7 values): X, Y, Z \[mm\], RX, RY, RZ \[deg\], figure. The rotation
//!   is `Rz(RZ) Ry(RY) Rx(RX)` (about the fixed X, then Y, then Z axes) [?]:
//!   the protocol notes do not define it; this is the usual reading of
//!   Denso's RPY angles.
//! - T (10 values): X, Y, Z \[mm\], the O vector (the flange's y axis), the
//!   A vector (its z axis, "approach"), figure [?].
//!
//! The figure (arm configuration code) is passed through as a number.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Largest deviation from unit length and orthogonality accepted for T's
/// O and A vectors.
pub const T_VECTOR_TOLERANCE: f64 = 1e-6;

/// The P values of `flange` (base frame, \[m\]) with `figure`.
pub fn to_p(flange: &Isometry3<f64>, figure: i32) -> [f64; 7] {
    let t = flange.translation.vector * 1e3;
    let (rx, ry, rz) = flange.rotation.euler_angles();
    [
        t.x,
        t.y,
        t.z,
        rx.to_degrees(),
        ry.to_degrees(),
        rz.to_degrees(),
        f64::from(figure),
    ]
}

/// The T values of `flange` (base frame, \[m\]) with `figure`.
pub fn to_t(flange: &Isometry3<f64>, figure: i32) -> [f64; 10] {
    let t = flange.translation.vector * 1e3;
    let r = flange.rotation.to_rotation_matrix();
    let (o, a) = (r.matrix().column(1), r.matrix().column(2));
    let fig = f64::from(figure);
    [t.x, t.y, t.z, o[0], o[1], o[2], a[0], a[1], a[2], fig]
}

/// The flange pose (base frame, \[m\]) of P values; `None` for fewer than 6
/// values or non-finite ones.
pub fn from_p(p: &[f64]) -> Option<Isometry3<f64>> {
    let p = p.get(..6).filter(|p| p.iter().all(|v| v.is_finite()))?;
    let rot = Rotation3::from_euler_angles(p[3].to_radians(), p[4].to_radians(), p[5].to_radians());
    Some(Isometry3::from_parts(
        Translation3::new(p[0] * 1e-3, p[1] * 1e-3, p[2] * 1e-3),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

/// The flange pose (base frame, \[m\]) of T values; `None` for fewer than 9
/// values, non-finite ones, or O and A vectors that are not orthonormal
/// within [`T_VECTOR_TOLERANCE`].
pub fn from_t(p: &[f64]) -> Option<Isometry3<f64>> {
    let p = p.get(..9).filter(|p| p.iter().all(|v| v.is_finite()))?;
    let o = Vector3::new(p[3], p[4], p[5]);
    let a = Vector3::new(p[6], p[7], p[8]);
    let tol = T_VECTOR_TOLERANCE;
    if (o.norm() - 1.0).abs() > tol || (a.norm() - 1.0).abs() > tol || o.dot(&a).abs() > tol {
        return None;
    }
    let m = Matrix3::from_columns(&[o.cross(&a), o, a]);
    let rot = Rotation3::from_matrix_unchecked(m);
    Some(Isometry3::from_parts(
        Translation3::new(p[0] * 1e-3, p[1] * 1e-3, p[2] * 1e-3),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}
