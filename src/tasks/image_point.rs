use faer::{Mat, MatMut};
use nalgebra::Vector3;

use super::{PinholeCamera, Projection, Task, TaskError, TaskGains, gains_setters};
use crate::model::{JacobianFrame, KinematicState, Model};

/// Where the tracked point comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImageTarget {
    /// A 3D point in the base frame \[m\] (simulation, or a triangulated
    /// marker): projected through the camera each tick.
    World(Vector3<f64>),
    /// A measured pixel \[px\] with a depth estimate \[m\] (a real camera).
    Measured {
        /// The pixel `(u, v)` \[px\].
        pixel: [f64; 2],
        /// The estimated depth `Z` in the optical frame \[m\].
        depth: f64,
    },
}

/// Image-point visual servoing: bring a tracked point to a desired pixel.
///
/// * e(q) = (u - u_d, v - v_d)  (2 rows) \[px\]
/// * J(q) = diag(fx, fy) L(x, y, Z) J_cam(q)  (2 x dof) \[px/rad\]
///
/// with `(x, y) = (X/Z, Y/Z)` the normalised image coordinates, `L` the
/// point interaction matrix of Chaumette & Hutchinson, *Visual servo
/// control, Part I* (IEEE RAM 2006), eq. (11):
///
/// ```text
/// L = [ -1/Z   0    x/Z   x y     -(1 + x^2)   y ]
///     [  0   -1/Z   y/Z   1 + y^2  -x y       -x ]
/// ```
///
/// and `J_cam` the 6 x dof Jacobian of the camera (optical) frame in its own
/// axes ([`JacobianFrame::Local`]). For a [`ImageTarget::World`] point this
/// is the exact derivative of the pixel error; for a measured pixel it uses
/// the given depth. The desired pixel defaults to the principal point.
/// A point outside the image is not an error: [`ImagePointTask::last_projection`]
/// reports it.
#[derive(Debug, Clone)]
pub struct ImagePointTask {
    camera: PinholeCamera,
    target: ImageTarget,
    desired: [f64; 2],
    gains: TaskGains,
    camera_jacobian: Mat<f64>,
    last: Option<Projection>,
}

gains_setters!(ImagePointTask);

impl ImagePointTask {
    /// Tracks `target` with `camera`, towards the principal point.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite target or a measured
    /// target with non-finite pixel; [`TaskError::BehindCamera`] for a
    /// measured depth `<= 0`.
    pub fn new(camera: PinholeCamera, target: ImageTarget) -> Result<Self, TaskError> {
        check_target(&target)?;
        Ok(Self {
            desired: camera.principal_point(),
            camera,
            target,
            gains: TaskGains::default(),
            camera_jacobian: Mat::zeros(6, 0),
            last: None,
        })
    }

    /// Sets the desired pixel \[px\] (builder style).
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite pixel.
    pub fn with_desired(mut self, pixel: [f64; 2]) -> Result<Self, TaskError> {
        if !pixel.iter().all(|v| v.is_finite()) {
            return Err(TaskError::InvalidParameter {
                name: "desired pixel",
                reason: "must be finite [px]",
            });
        }
        self.desired = pixel;
        Ok(self)
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// The current target.
    pub fn target(&self) -> &ImageTarget {
        &self.target
    }

    /// Retargets (e.g. the next marker, or this frame's measurement).
    ///
    /// # Errors
    /// As [`ImagePointTask::new`].
    pub fn set_target(&mut self, target: ImageTarget) -> Result<(), TaskError> {
        check_target(&target)?;
        self.target = target;
        Ok(())
    }

    /// The projection used by the last evaluation (pixel, optical-frame
    /// point, whether it is inside the image). For a measured target the
    /// point is reconstructed from the pixel and the depth.
    pub fn last_projection(&self) -> Option<&Projection> {
        self.last.as_ref()
    }

    /// Pixel distance from the desired pixel at the configuration of
    /// `state` \[px\].
    ///
    /// # Errors
    /// As [`PinholeCamera::project`].
    pub fn pixel_error(&self, state: &KinematicState) -> Result<f64, TaskError> {
        let p = self.projection(state)?;
        Ok((p.pixel[0] - self.desired[0]).hypot(p.pixel[1] - self.desired[1]))
    }

    fn projection(&self, state: &KinematicState) -> Result<Projection, TaskError> {
        match self.target {
            ImageTarget::World(p) => self.camera.project(state, &p),
            ImageTarget::Measured { pixel, depth } => {
                let (fx, fy) = self.camera.focal();
                let [cx, cy] = self.camera.principal_point();
                let point = Vector3::new(
                    (pixel[0] - cx) / fx * depth,
                    (pixel[1] - cy) / fy * depth,
                    depth,
                );
                Ok(Projection {
                    pixel,
                    point,
                    in_image: self.camera.contains(pixel),
                })
            }
        }
    }
}

fn check_target(target: &ImageTarget) -> Result<(), TaskError> {
    match target {
        ImageTarget::World(p) => super::check_finite3(p, "image target point"),
        ImageTarget::Measured { pixel, depth } => {
            if !pixel.iter().all(|v| v.is_finite()) {
                return Err(TaskError::InvalidParameter {
                    name: "measured pixel",
                    reason: "must be finite [px]",
                });
            }
            if !(*depth > 0.0 && depth.is_finite()) {
                return Err(TaskError::BehindCamera { depth: *depth });
            }
            Ok(())
        }
    }
}

impl Task for ImagePointTask {
    fn dim(&self) -> usize {
        2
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
            "image point scratch (call Task::prepare with the model)",
            state.dof(),
            self.camera_jacobian.ncols(),
        )?;
        let p = self.projection(state)?;
        self.last = Some(p);
        error[0] = p.pixel[0] - self.desired[0];
        error[1] = p.pixel[1] - self.desired[1];
        state.frame_jacobian_into(
            self.camera.frame(),
            JacobianFrame::Local,
            self.camera_jacobian.as_mut(),
        )?;
        let (fx, fy) = self.camera.focal();
        let [lu, lv] = super::camera::interaction_rows(&p.point);
        for j in 0..state.dof() {
            let (mut du, mut dv) = (0.0, 0.0);
            for r in 0..6 {
                du += lu[r] * self.camera_jacobian[(r, j)];
                dv += lv[r] * self.camera_jacobian[(r, j)];
            }
            jacobian[(0, j)] = fx * du;
            jacobian[(1, j)] = fy * dv;
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "image point"
    }
}
