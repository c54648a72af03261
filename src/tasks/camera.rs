use nalgebra::{Point3, Vector3};

use super::TaskError;
use crate::model::{FrameId, KinematicState};

/// A pinhole camera (no distortion) attached to a model frame.
///
/// The frame is the **optical frame**: z along the viewing direction, x to
/// the image right, y to the image bottom, origin at the projection centre.
/// A point `(X, Y, Z)` in that frame projects to the pixel
/// `u = fx X / Z + cx`, `v = fy Y / Z + cy` \[px\]; pixel `(0, 0)` is the
/// top-left corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    frame: FrameId,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: f64,
    height: f64,
}

/// A world point seen by a [`PinholeCamera`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Pixel `(u, v)` \[px\].
    pub pixel: [f64; 2],
    /// The point in the optical frame \[m\]; `point.z` is the depth.
    pub point: Vector3<f64>,
    /// Whether the pixel lies inside the image (`0 <= u < width`,
    /// `0 <= v < height`).
    pub in_image: bool,
}

impl PinholeCamera {
    /// A camera on `frame` with focal lengths `fx`, `fy` \[px\], principal
    /// point `cx`, `cy` \[px\] and an image of `width x height` \[px\].
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-positive or non-finite focal
    /// length or image size, or a non-finite principal point.
    pub fn new(
        frame: FrameId,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: f64,
        height: f64,
    ) -> Result<Self, TaskError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(fx) && positive(fy)) {
            return Err(TaskError::InvalidParameter {
                name: "focal length",
                reason: "must be finite and > 0 [px]",
            });
        }
        if !(positive(width) && positive(height)) {
            return Err(TaskError::InvalidParameter {
                name: "image size",
                reason: "must be finite and > 0 [px]",
            });
        }
        if !(cx.is_finite() && cy.is_finite()) {
            return Err(TaskError::InvalidParameter {
                name: "principal point",
                reason: "must be finite [px]",
            });
        }
        Ok(Self {
            frame,
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        })
    }

    /// The optical frame.
    pub fn frame(&self) -> FrameId {
        self.frame
    }

    /// Focal lengths `(fx, fy)` \[px\].
    pub fn focal(&self) -> (f64, f64) {
        (self.fx, self.fy)
    }

    /// Principal point `(cx, cy)` \[px\]: the image centre for a centred sensor.
    pub fn principal_point(&self) -> [f64; 2] {
        [self.cx, self.cy]
    }

    /// Image size `(width, height)` \[px\].
    pub fn size(&self) -> (f64, f64) {
        (self.width, self.height)
    }

    /// Whether a pixel lies inside the image.
    pub fn contains(&self, pixel: [f64; 2]) -> bool {
        (0.0..self.width).contains(&pixel[0]) && (0.0..self.height).contains(&pixel[1])
    }

    /// Projects a base-frame point \[m\] at the configuration of `state`.
    ///
    /// # Errors
    /// [`TaskError::BehindCamera`] for a point at depth `Z <= 0` (or
    /// non-finite), [`TaskError::InvalidParameter`] for a non-finite point,
    /// [`TaskError::Model`] for a frame of another model.
    pub fn project(
        &self,
        state: &KinematicState,
        world_point: &Vector3<f64>,
    ) -> Result<Projection, TaskError> {
        super::check_finite3(world_point, "world point")?;
        let pose = state.frame_pose(self.frame)?;
        let point = pose
            .inverse_transform_point(&Point3::from(*world_point))
            .coords;
        if point.z.is_nan() || point.z <= 0.0 {
            return Err(TaskError::BehindCamera { depth: point.z });
        }
        let pixel = [
            self.fx * point.x / point.z + self.cx,
            self.fy * point.y / point.z + self.cy,
        ];
        Ok(Projection {
            pixel,
            point,
            in_image: self.contains(pixel),
        })
    }
}

/// The point interaction matrix of Chaumette & Hutchinson, *Visual servo
/// control, Part I* (IEEE RAM 2006), eq. (11), for a static point at `p`
/// in the optical frame (`x = X/Z`, `y = Y/Z`): the rows of
/// `d(x, y)/dt = L (v, w)` for the camera twist in its own axes.
pub(crate) fn interaction_rows(p: &Vector3<f64>) -> [[f64; 6]; 2] {
    let z = p.z;
    let (x, y) = (p.x / z, p.y / z);
    [
        [-1.0 / z, 0.0, x / z, x * y, -(1.0 + x * x), y],
        [0.0, -1.0 / z, y / z, 1.0 + y * y, -x * y, -x],
    ]
}
