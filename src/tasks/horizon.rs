use faer::{Mat, MatMut};
use nalgebra::Vector3;

use super::{PinholeCamera, Task, TaskError, TaskGains, gains_setters};
use crate::model::{JacobianFrame, KinematicState, Model};

/// A level horizon: the image's roll about the optical axis, measured
/// against a reference direction fixed in the base frame (gravity, or the
/// surgeon's "down").
///
/// With `g_c = R^T g` the reference direction `g` (base frame, any length)
/// in the camera's optical frame (z along the view, x image right, y image
/// down; see [`PinholeCamera`]), the roll is the angle of `g_c`'s projection
/// on the image plane from the image's "down" axis y, positive from y
/// towards x:
///
/// * e(q) = wrap(atan2(g_x, g_y) - roll_target)  (1 row) \[rad\], in (-pi, pi]
/// * J(q) = w_z - g_z (g_x w_x + g_y w_y) / (g_x^2 + g_y^2)  (1 x dof)
///   \[rad/rad\]
///
/// with `w_x, w_y, w_z` the angular rows of the camera frame's Jacobian in
/// its own axes ([`JacobianFrame::Local`]; `dg_c/dt = g_c x w` for a fixed
/// `g`). So `e = 0` means "`g` points straight down the image". The seed
/// group orders its levels visual tracking, then this alignment, then
/// depth.
///
/// **Singularity.** When the optical axis is along `g` (looking straight
/// down or up), `g` has no image-plane part and the roll is undefined: the
/// Jacobian grows as `1 / sin(tilt)`. Inside a cone of half-angle
/// `singular_angle` \[rad\] about `±g` (default
/// [`HorizonTask::DEFAULT_SINGULAR_ANGLE`] = 5 deg) the task writes a zero
/// error and a zero Jacobian row, so it asks nothing of the solver, and
/// [`HorizonTask::last_roll`] returns `None`; outside it the task is the
/// exact derivative above. Looking along `g` is not an error.
#[derive(Debug, Clone)]
pub struct HorizonTask {
    camera: PinholeCamera,
    reference: Vector3<f64>,
    roll_target: f64,
    singular_angle: f64,
    gains: TaskGains,
    camera_jacobian: Mat<f64>,
    last: Option<f64>,
}

gains_setters!(HorizonTask);

impl HorizonTask {
    /// Default half-angle of the cone about the reference direction where
    /// the roll is undefined and the task steps aside: 5 deg \[rad\].
    pub const DEFAULT_SINGULAR_ANGLE: f64 = 5.0 * std::f64::consts::PI / 180.0;

    /// Levels `camera`'s image against `reference` (base frame, e.g.
    /// gravity `(0, 0, -1)`): that direction is to point down the image.
    /// Roll target 0 \[rad\], gain 1 \[1/s\], weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a reference direction that is
    /// not finite or shorter than 1e-9.
    pub fn new(camera: PinholeCamera, reference: Vector3<f64>) -> Result<Self, TaskError> {
        super::check_finite3(&reference, "horizon reference direction")?;
        let Some(reference) = reference.try_normalize(1e-9) else {
            return Err(TaskError::InvalidParameter {
                name: "horizon reference direction",
                reason: "must not be zero",
            });
        };
        Ok(Self {
            camera,
            reference,
            roll_target: 0.0,
            singular_angle: Self::DEFAULT_SINGULAR_ANGLE,
            gains: TaskGains::default(),
            camera_jacobian: Mat::zeros(6, 0),
            last: None,
        })
    }

    /// Sets the desired roll \[rad\] (builder style): the angle at which
    /// the reference direction is to appear, from the image's y axis
    /// towards its x axis.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] unless finite.
    pub fn with_roll_target(mut self, roll: f64) -> Result<Self, TaskError> {
        if !roll.is_finite() {
            return Err(TaskError::InvalidParameter {
                name: "horizon roll target",
                reason: "must be finite [rad]",
            });
        }
        self.roll_target = roll;
        Ok(self)
    }

    /// Sets the half-angle of the singular cone \[rad\] (builder style).
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] unless finite and in (0, pi/2).
    pub fn with_singular_angle(mut self, angle: f64) -> Result<Self, TaskError> {
        if !(angle.is_finite() && angle > 0.0 && angle < std::f64::consts::FRAC_PI_2) {
            return Err(TaskError::InvalidParameter {
                name: "horizon singular angle",
                reason: "must be finite and in (0, pi/2) [rad]",
            });
        }
        self.singular_angle = angle;
        Ok(self)
    }

    /// The reference direction (unit, base frame).
    pub fn reference(&self) -> &Vector3<f64> {
        &self.reference
    }

    /// The roll `atan2(g_x, g_y)` \[rad\] at `state` (before subtracting
    /// the target), or `None` inside the singular cone.
    ///
    /// # Errors
    /// [`TaskError::Model`] for a camera frame of another model.
    pub fn roll(&self, state: &KinematicState) -> Result<Option<f64>, TaskError> {
        let g = state.frame_pose(self.camera.frame())?.rotation.inverse() * self.reference;
        Ok(self.roll_of(&g))
    }

    /// The roll error of the last evaluation \[rad\]; `None` before the
    /// first and inside the singular cone.
    pub fn last_roll(&self) -> Option<f64> {
        self.last
    }

    fn roll_of(&self, g: &Vector3<f64>) -> Option<f64> {
        let planar = g.x.hypot(g.y);
        (planar > self.singular_angle.sin()).then(|| g.x.atan2(g.y))
    }
}

/// `a` wrapped into (-pi, pi].
fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

impl Task for HorizonTask {
    fn dim(&self) -> usize {
        1
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        super::check_frames(model, &[self.camera.frame()])?;
        self.camera_jacobian = Mat::zeros(6, model.nv());
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        super::check_scratch(
            "horizon scratch (call Task::prepare with the model)",
            state.dof(),
            self.camera_jacobian.ncols(),
        )?;
        let g = state.frame_pose(self.camera.frame())?.rotation.inverse() * self.reference;
        self.last = None;
        let Some(roll) = self.roll_of(&g) else {
            error[0] = 0.0;
            for j in 0..state.dof() {
                jacobian[(0, j)] = 0.0;
            }
            return Ok(());
        };
        let e = wrap(roll - self.roll_target);
        self.last = Some(e);
        error[0] = e;
        state.frame_jacobian_into(
            self.camera.frame(),
            JacobianFrame::Local,
            self.camera_jacobian.as_mut(),
        )?;
        let r2 = g.x * g.x + g.y * g.y;
        let (cx, cy) = (-g.z * g.x / r2, -g.z * g.y / r2);
        for j in 0..state.dof() {
            let w = |r: usize| self.camera_jacobian[(3 + r, j)];
            jacobian[(0, j)] = w(2) + cx * w(0) + cy * w(1);
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "horizon"
    }
}

#[cfg(test)]
mod tests {
    use super::wrap;
    use std::f64::consts::PI;

    #[test]
    fn wrap_is_into_minus_pi_pi() {
        assert!((wrap(0.3) - 0.3).abs() < 1e-15);
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-PI) - PI).abs() < 1e-12);
        assert!((wrap(-0.5 - 2.0 * PI) + 0.5).abs() < 1e-12);
    }
}
