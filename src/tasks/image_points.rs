//! Shared scratch for the pixel Jacobians of points that move with the
//! model (an instrument tip on another arm): the camera's motion and the
//! point's motion both enter.

use faer::Mat;
use nalgebra::{UnitQuaternion, Vector3};

use super::{FramePoint, PinholeCamera, Projection, TaskError};
use crate::model::{JacobianFrame, KinematicState, Model};

/// Which motions the Jacobian of a tracked image point takes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImagePointMotion {
    /// The camera's motion and the point's own (the exact derivative of
    /// the pixel): when the points ride on other arms of the same
    /// hierarchy, the camera compensates their motion within the tick, as
    /// a feed-forward. The default.
    #[default]
    Tracked,
    /// The camera's motion only, as if the points stood still (classic
    /// image-based servoing of a point seen, not modelled): the points'
    /// motion shows up as error, corrected at the task's gain, so a low
    /// gain low-passes it (a calm camera that does not chase tremor).
    Static,
}

/// The camera Jacobian (once per tick) and a point Jacobian (per point),
/// sized by [`PixelJacobians::prepare`].
#[derive(Debug, Clone)]
pub(crate) struct PixelJacobians {
    camera_jacobian: Mat<f64>,
    point_jacobian: Vec<Vector3<f64>>,
    to_camera: UnitQuaternion<f64>,
}

impl Default for PixelJacobians {
    fn default() -> Self {
        Self {
            camera_jacobian: Mat::zeros(6, 0),
            point_jacobian: Vec::new(),
            to_camera: UnitQuaternion::identity(),
        }
    }
}

impl PixelJacobians {
    /// Checks that the camera's and the points' frames are `model`'s, and
    /// sizes the scratch for it.
    ///
    /// # Errors
    /// As [`check_frames`](super::check_frames).
    pub(crate) fn prepare<'a>(
        &mut self,
        model: &Model,
        camera: &PinholeCamera,
        points: impl IntoIterator<Item = &'a FramePoint>,
    ) -> Result<(), TaskError> {
        super::check_frames(model, &[camera.frame()])?;
        for p in points {
            super::check_frames(model, &[p.frame])?;
        }
        self.camera_jacobian = Mat::zeros(6, model.nv());
        self.point_jacobian = vec![Vector3::zeros(); model.nv()];
        Ok(())
    }

    /// Fills the camera's 6 x dof Jacobian in its own axes at `state`.
    pub(crate) fn camera(
        &mut self,
        state: &KinematicState,
        camera: &PinholeCamera,
        who: &'static str,
    ) -> Result<(), TaskError> {
        super::check_scratch(who, state.dof(), self.point_jacobian.len())?;
        state.frame_jacobian_into(
            camera.frame(),
            JacobianFrame::Local,
            self.camera_jacobian.as_mut(),
        )?;
        self.to_camera = state.frame_pose(camera.frame())?.rotation.inverse();
        Ok(())
    }

    /// Projects `point` and calls `column(j, du/dq_j, dv/dq_j)` \[px/rad\]
    /// for every joint: `fx (L_u J_cam + (1/Z) [1 0 -x] R^T J_p)` and the
    /// same in `v` (see `KeepInViewConstraint`; without the second term
    /// for [`ImagePointMotion::Static`]). Call
    /// [`PixelJacobians::camera`] first at the same state.
    pub(crate) fn point(
        &mut self,
        state: &KinematicState,
        camera: &PinholeCamera,
        point: &FramePoint,
        motion: ImagePointMotion,
        mut column: impl FnMut(usize, f64, f64),
    ) -> Result<Projection, TaskError> {
        let world = state.point_position(point.frame, &point.point)?;
        let proj = camera.project(state, &world)?;
        state.point_jacobian_columns(point.frame, &point.point, &mut self.point_jacobian)?;
        let (fx, fy) = camera.focal();
        let z = proj.point.z;
        let (x, y) = (proj.point.x / z, proj.point.y / z);
        let [lu, lv] = super::camera::interaction_rows(&proj.point);
        for j in 0..state.dof() {
            let (mut du, mut dv) = (0.0, 0.0);
            for r in 0..6 {
                du += lu[r] * self.camera_jacobian[(r, j)];
                dv += lv[r] * self.camera_jacobian[(r, j)];
            }
            if motion == ImagePointMotion::Tracked {
                let pc = self.to_camera * self.point_jacobian[j];
                du += (pc.x - x * pc.z) / z;
                dv += (pc.y - y * pc.z) / z;
            }
            column(j, fx * du, fy * dv);
        }
        Ok(proj)
    }
}

/// Checks a pixel given by the user (a desired centroid, a zone's centre).
///
/// # Errors
/// [`TaskError::InvalidParameter`] naming `name` for a non-finite entry.
pub(crate) fn check_pixel(pixel: [f64; 2], name: &'static str) -> Result<(), TaskError> {
    if pixel.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(TaskError::InvalidParameter {
            name,
            reason: "must be finite [px]",
        })
    }
}

/// Checks a list of view points: at least `min` of them, all finite.
pub(crate) fn check_points(points: &[FramePoint], min: usize) -> Result<(), TaskError> {
    if points.len() < min {
        return Err(TaskError::InvalidParameter {
            name: "image points",
            reason: if min <= 1 {
                "need at least one point"
            } else {
                "need at least two points"
            },
        });
    }
    for p in points {
        super::check_finite3(&p.point, "image point")?;
    }
    Ok(())
}
