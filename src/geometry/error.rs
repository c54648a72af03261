//! Errors of shapes and distances.

use crate::model::{FrameId, Model, ModelError, ModelErrorKind};

/// Errors of shapes, shape pairs and distance queries. No variant
/// allocates, so they can be returned from the per-tick path; tasks and
/// constraints pass them on as the
/// [`TaskError`](crate::tasks::TaskError) variant of the same name.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// A parameter that is out of range or not finite.
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// What is required.
        reason: &'static str,
    },
    /// A buffer of the wrong length.
    #[error("{name} has length {actual}, expected {expected}")]
    WrongLength {
        /// What was given.
        name: &'static str,
        /// Length required.
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// The distance is undefined at the current configuration.
    #[error("distance is degenerate: {reason}")]
    Degenerate {
        /// What went wrong.
        reason: &'static str,
    },
    /// A kinematic query failed (a frame of another model).
    #[error("kinematics: {0}")]
    Model(ModelErrorKind),
}

impl From<ModelError> for GeometryError {
    fn from(e: ModelError) -> Self {
        GeometryError::Model(e.kind())
    }
}

pub(crate) fn check_finite3(
    v: &nalgebra::Vector3<f64>,
    name: &'static str,
) -> Result<(), GeometryError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(GeometryError::InvalidParameter {
            name,
            reason: "must be finite",
        })
    }
}

pub(crate) fn check_frames(model: &Model, frames: &[FrameId]) -> Result<(), GeometryError> {
    for &f in frames {
        model.frame_name(f)?;
    }
    Ok(())
}

pub(crate) fn check_length(
    name: &'static str,
    expected: usize,
    actual: usize,
) -> Result<(), GeometryError> {
    if expected == actual {
        Ok(())
    } else {
        Err(GeometryError::WrongLength {
            name,
            expected,
            actual,
        })
    }
}
