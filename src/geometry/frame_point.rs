//! A point fixed on a model frame.

use nalgebra::Vector3;

use crate::model::FrameId;

/// A point fixed on a model frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePoint {
    /// The frame carrying the point.
    pub frame: FrameId,
    /// The point in frame coordinates \[m\].
    pub point: Vector3<f64>,
}

impl FramePoint {
    /// The origin of `frame`.
    pub fn origin(frame: FrameId) -> Self {
        Self {
            frame,
            point: Vector3::zeros(),
        }
    }

    /// A point given in `frame` coordinates \[m\].
    pub fn new(frame: FrameId, point: Vector3<f64>) -> Self {
        Self { frame, point }
    }
}
