//! Moving on the configuration manifold: `integrate` and `difference`.
//!
//! One-entry joints are vector spaces (`q + v dt`); a continuous joint's
//! difference is wrapped to (-pi, pi]. A free flyer is SE(3) and a planar
//! joint SE(2), as in Pinocchio (`liegroup/special-euclidean.hpp`):
//! `integrate(q, v, dt) = M(q) exp(v dt)` and `difference(q0, q1) =
//! log(M(q0)^-1 M(q1))`, with `v` the body twist `[v; w]`. Formulas: Murray,
//! Li and Sastry (1994), ch. 2; Sola, Deray and Atchuthan, "A micro Lie theory
//! for state estimation in robotics", arXiv:1812.01537, appendices.

use std::f64::consts::PI;

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use super::{JointKind, Model, ModelError};

/// Below this rotation angle \[rad\] the series forms of the SE(3) and SE(2)
/// coefficients are used (their closed forms lose digits to cancellation).
const SMALL_ANGLE: f64 = 1e-3;

impl Model {
    /// Writes into `out` the configuration reached from `q` by moving with
    /// velocity `v` for `dt` seconds (exactly, on the manifold: a free-flyer
    /// base follows the screw motion of its body twist).
    ///
    /// Finite in, finite out: any finite rotation rate is integrated (the
    /// rotation angle is formed without overflow, so 1e300 rad/s is just many
    /// turns), and a step whose result does not fit in `f64` (a position
    /// past 1.8e308 m) is an error, never `Ok` with a NaN or an infinity.
    /// `out` is unspecified after an error.
    ///
    /// # Errors
    /// [`ModelError::WrongLength`] for `q` or `out` not `nq` long or `v` not
    /// `nv` long, [`ModelError::NonFiniteJoint`], [`ModelError::NonFinite`]
    /// for a non-finite `dt`, [`ModelError::NonUnitQuaternion`],
    /// [`ModelError::NonFiniteResult`] for a result that overflows.
    pub fn integrate(
        &self,
        q: &[f64],
        v: &[f64],
        dt: f64,
        out: &mut [f64],
    ) -> Result<(), ModelError> {
        self.check_q_shape(q)?;
        self.check_velocity(v)?;
        check_out(out.len(), self.nq)?;
        if !dt.is_finite() {
            return Err(ModelError::NonFinite {
                context: "the time step of integrate".into(),
            });
        }
        for joint in self.joints.iter().filter(|j| j.mimic.is_none()) {
            let (qs, vs) = (joint.q_start, joint.v_start);
            match joint.kind {
                JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic => {
                    out[qs] = q[qs] + v[vs] * dt;
                }
                JointKind::FreeFlyer => {
                    let (p, r) = free_flyer(&q[qs..qs + 7]);
                    let lin = Vector3::new(v[vs], v[vs + 1], v[vs + 2]) * dt;
                    let ang = Vector3::new(v[vs + 3], v[vs + 4], v[vs + 5]) * dt;
                    let p_out = p + r * (se3_v(&ang) * lin);
                    let mut r_out = (r * exp_so3(&ang)).into_inner();
                    // Stay in the input's hemisphere, so difference does not jump.
                    if r_out.coords.dot(&r.coords) < 0.0 {
                        r_out = -r_out;
                    }
                    let r_out = r_out.normalize();
                    out[qs..qs + 7].copy_from_slice(&[
                        p_out.x, p_out.y, p_out.z, r_out.i, r_out.j, r_out.k, r_out.w,
                    ]);
                }
                JointKind::Planar => {
                    let (x, y, theta) = (q[qs], q[qs + 1], q[qs + 2]);
                    let (vx, vy, w) = (v[vs] * dt, v[vs + 1] * dt, v[vs + 2] * dt);
                    let (a, b) = se2_coefficients(w);
                    let (px, py) = (a * vx - b * vy, b * vx + a * vy);
                    let (s, c) = theta.sin_cos();
                    out[qs] = x + c * px - s * py;
                    out[qs + 1] = y + s * px + c * py;
                    out[qs + 2] = theta + w;
                }
            }
        }
        check_finite_result("integrate", out)
    }

    /// Writes into `out` (`nv` entries) the velocity that moves `q0` to `q1`
    /// in unit time: `integrate(q0, difference(q0, q1), 1) = q1`.
    ///
    /// Finite in, finite out: a difference that overflows `f64` (two
    /// positions 1e308 m either side of the origin) is an error. `out` is
    /// unspecified after an error.
    ///
    /// # Errors
    /// [`ModelError::WrongLength`], [`ModelError::NonFiniteJoint`],
    /// [`ModelError::NonUnitQuaternion`], [`ModelError::NonFiniteResult`].
    pub fn difference(&self, q0: &[f64], q1: &[f64], out: &mut [f64]) -> Result<(), ModelError> {
        self.check_q_shape(q0)?;
        self.check_q_shape(q1)?;
        check_out(out.len(), self.nv)?;
        for joint in self.joints.iter().filter(|j| j.mimic.is_none()) {
            let (qs, vs) = (joint.q_start, joint.v_start);
            match joint.kind {
                JointKind::Revolute | JointKind::Prismatic => out[vs] = q1[qs] - q0[qs],
                JointKind::Continuous => out[vs] = wrap(q1[qs] - q0[qs]),
                JointKind::FreeFlyer => {
                    let (p0, r0) = free_flyer(&q0[qs..qs + 7]);
                    let (p1, r1) = free_flyer(&q1[qs..qs + 7]);
                    let r = r0.inverse() * r1;
                    let p = r0.inverse() * (p1 - p0);
                    let ang = log_so3(&r);
                    let lin = se3_v_inverse(&ang) * p;
                    out[vs..vs + 6].copy_from_slice(&[lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]);
                }
                JointKind::Planar => {
                    let w = wrap(q1[qs + 2] - q0[qs + 2]);
                    let (s, c) = q0[qs + 2].sin_cos();
                    let (dx, dy) = (q1[qs] - q0[qs], q1[qs + 1] - q0[qs + 1]);
                    let (px, py) = (c * dx + s * dy, -s * dx + c * dy);
                    // Invert [a -b; b a].
                    let (a, b) = se2_coefficients(w);
                    let det = a * a + b * b;
                    out[vs] = (a * px + b * py) / det;
                    out[vs + 1] = (-b * px + a * py) / det;
                    out[vs + 2] = w;
                }
            }
        }
        check_finite_result("difference", out)
    }
}

/// Refuses a result with a non-finite entry (a step or a distance that
/// overflows `f64`), without allocating.
fn check_finite_result(operation: &'static str, out: &[f64]) -> Result<(), ModelError> {
    match out.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ModelError::NonFiniteResult { operation, index }),
    }
}

fn check_out(len: usize, expected: usize) -> Result<(), ModelError> {
    if len == expected {
        Ok(())
    } else {
        Err(ModelError::WrongLength {
            expected,
            actual: len,
        })
    }
}

/// Wraps an angle difference to (-pi, pi].
fn wrap(angle: f64) -> f64 {
    let r = angle.rem_euclid(2.0 * PI);
    if r > PI { r - 2.0 * PI } else { r }
}

/// Position and (normalised) rotation of a free-flyer `q`.
fn free_flyer(q: &[f64]) -> (Vector3<f64>, UnitQuaternion<f64>) {
    (
        Vector3::new(q[0], q[1], q[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(q[6], q[3], q[4], q[5])),
    )
}

/// The rotation vector of `r`, angle in [0, pi] (atan2 keeps full precision
/// near 0 and pi, where acos would not).
fn log_so3(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (mut w, mut v) = (r.w, r.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let n = v.norm();
    if n == 0.0 {
        return Vector3::zeros();
    }
    let angle = 2.0 * n.atan2(w);
    v * (angle / n)
}

/// `[w]x`.
fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The angle of the rotation vector `w` halved, and its unit axis (zero for
/// `w = 0`), formed without overflow for any finite `w` (`|w|` itself
/// overflows past about 1.3e154 per entry when squared).
fn half_angle_axis(w: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let m = w.amax();
    if m == 0.0 || !m.is_finite() {
        return (0.5 * m, Vector3::zeros());
    }
    let s = w / m;
    let n = s.norm(); // in [1, sqrt 3]
    (0.5 * m * n, s / n)
}

/// Past this rotation angle \[rad\] (per step: nothing physical comes
/// close) `exp` and `V` are formed from the unit axis and the half angle,
/// which do not overflow; below it, the classic forms (kept bit for bit, so
/// ordinary runs are unchanged).
const HUGE_ANGLE: f64 = 1e8;

/// `exp(w)` of SO(3), for any finite rotation vector (nalgebra's
/// `from_scaled_axis` squares the angle, which overflows past ~1e154 rad).
fn exp_so3(w: &Vector3<f64>) -> UnitQuaternion<f64> {
    let t = w.norm();
    if t.is_finite() && t < HUGE_ANGLE {
        return UnitQuaternion::from_scaled_axis(*w);
    }
    let (half, axis) = half_angle_axis(w);
    let (s, c) = half.sin_cos();
    UnitQuaternion::new_normalize(Quaternion::from_parts(c, axis * s))
}

/// SE(3)'s left Jacobian of SO(3): `V = I + (1 - cos t)/t^2 W + (t - sin t)/t^3 W^2`
/// with `t = |w|`, `W = [w]x`. Past [`HUGE_ANGLE`] (where `t^3` and `|w|`
/// itself overflow) it is written with the unit axis `u` (`W = t [u]x`) and
/// the half angle `h = t/2`, as
/// `V = I + (sin^2 h / h) [u]x + (1 - sin h cos h / h) [u]x^2`, whose
/// coefficients are bounded, so no finite `w` overflows.
fn se3_v(w: &Vector3<f64>) -> Matrix3<f64> {
    let t = w.norm();
    if !(t.is_finite() && t < HUGE_ANGLE) {
        let (half, axis) = half_angle_axis(w);
        let (s, c) = half.sin_cos();
        let ux = hat(&axis);
        return Matrix3::identity() + ux * (s * s / half) + ux * ux * (1.0 - s * c / half);
    }
    let (b, c) = if t < SMALL_ANGLE {
        let t2 = t * t;
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let half = (0.5 * t).sin();
        (2.0 * half * half / (t * t), (t - t.sin()) / (t * t * t))
    };
    let wx = hat(w);
    Matrix3::identity() + wx * b + wx * wx * c
}

/// `V^-1 = I - W/2 + (1 - (t/2) cot(t/2))/t^2 W^2`.
fn se3_v_inverse(w: &Vector3<f64>) -> Matrix3<f64> {
    let t = w.norm();
    let c = if t < SMALL_ANGLE {
        let t2 = t * t;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        let half = 0.5 * t;
        (1.0 - half * half.cos() / half.sin()) / (t * t)
    };
    let wx = hat(w);
    Matrix3::identity() - wx * 0.5 + wx * wx * c
}

/// SE(2): `exp` moves the body by `[a -b; b a] [vx; vy]`, with
/// `a = sin w / w` and `b = (1 - cos w) / w`.
fn se2_coefficients(w: f64) -> (f64, f64) {
    if w.abs() < SMALL_ANGLE {
        let w2 = w * w;
        (
            1.0 - w2 / 6.0 + w2 * w2 / 120.0,
            w / 2.0 - w * w2 / 24.0 + w * w2 * w2 / 720.0,
        )
    } else {
        let half = (0.5 * w).sin();
        (w.sin() / w, 2.0 * half * half / w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_and_closed_forms_agree_at_the_switch() {
        // Just below the switch the series is used: compare it with the
        // closed forms written out, and just above the other way round.
        for t in [SMALL_ANGLE * 0.999_999, SMALL_ANGLE * 1.000_001] {
            let w = Vector3::new(0.0, 0.6 * t, 0.8 * t);
            let wx = hat(&w);
            let b = (1.0 - t.cos()) / (t * t);
            let c = (t - t.sin()) / (t * t * t);
            let closed = Matrix3::identity() + wx * b + wx * wx * c;
            // Cancellation in the written-out closed form costs ~1e-10 here.
            assert!((se3_v(&w) - closed).norm() < 1e-9, "{t}");
            assert!(
                (se3_v(&w) * se3_v_inverse(&w) - Matrix3::identity()).norm() < 1e-15,
                "{t}"
            );
            let series_a = 1.0 - t * t / 6.0 + t.powi(4) / 120.0;
            let series_b = t / 2.0 - t.powi(3) / 24.0 + t.powi(5) / 720.0;
            let (a, b) = se2_coefficients(t);
            assert!(
                (a - series_a).abs() < 1e-15 && (b - series_b).abs() < 1e-15,
                "{t}"
            );
            assert!((a - t.sin() / t).abs() < 1e-15, "{t}");
        }
    }

    /// Huge finite rotation vectors give finite, unit rotations and bounded
    /// V (the squared norm would overflow), and agree with nalgebra where
    /// it does not overflow.
    #[test]
    fn huge_rotation_vectors_stay_finite() {
        for scale in [1.0, 1e7, 1e10, 1e154, 1e200, 1e300, 1e308] {
            let w = Vector3::new(0.6, -0.8, 0.0) * scale;
            let r = exp_so3(&w);
            assert!(r.coords.iter().all(|x| x.is_finite()), "{scale}");
            assert!((r.coords.norm() - 1.0).abs() < 1e-12, "{scale}");
            let v = se3_v(&w);
            assert!(v.iter().all(|x| x.is_finite() && x.abs() <= 3.0), "{scale}");
            if scale <= 1e10 {
                let expected = UnitQuaternion::from_scaled_axis(w);
                // The angle 1e10 rad itself carries ~1e-6 rad of rounding.
                assert!(r.angle_to(&expected) < 1e-5, "{scale}");
            }
        }
    }

    #[test]
    fn exp_agrees_with_nalgebra_for_ordinary_angles() {
        for angle in [0.0, 1e-9, 4e-4, 6e-4, 0.01, 1.0, 3.0, 6.0, 30.0] {
            let w = Vector3::new(0.48, 0.6, 0.64) * angle;
            let expected = UnitQuaternion::from_scaled_axis(w);
            assert!(exp_so3(&w).angle_to(&expected) < 1e-14, "{angle}");
        }
    }

    #[test]
    fn wrap_is_in_minus_pi_to_pi() {
        for x in [-7.0, -PI, -1.0, 0.0, 1.0, PI, 3.5, 100.0] {
            let w = wrap(x);
            assert!(w > -PI && w <= PI, "{x} -> {w}");
            assert!(((x - w) / (2.0 * PI)).fract().abs() < 1e-9);
        }
    }

    #[test]
    fn log_of_exp_is_identity_near_zero_and_pi() {
        for angle in [0.0, 1e-12, 1e-6, 0.5, 3.0, PI - 1e-9] {
            let w = Vector3::new(0.6, 0.0, 0.8) * angle;
            let r = UnitQuaternion::from_scaled_axis(w);
            assert!((log_so3(&r) - w).norm() < 1e-12, "{angle}");
        }
    }
}
