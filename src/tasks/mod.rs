//! Tasks: what a level of the hierarchy tries to achieve.
//!
//! # Convention
//!
//! A task has a fixed number of rows `dim()`. Each tick it writes its **error**
//! `e(q)` (`dim` values, in the task's unit) and its **Jacobian** `J(q) = de/dq`
//! (`dim x dof`) into buffers owned by the solver. The solver then asks for
//! the joint velocity `qdot` that best achieves the **desired task rate**
//!
//! ```text
//! J(q) qdot = -gain * e(q)
//! ```
//!
//! so that, when the task is achieved exactly, the error decays as
//! `e(t) = e(0) exp(-gain t)`. `gain` is in \[1/s\]. A task may add a
//! feed-forward term `f` to that rate (`J qdot = -gain e + f`,
//! [`Task::feedforward`]): a moving target's velocity, or the RCM task's
//! second-order step correction. Tasks in one level are
//! stacked with their `weight` (the level minimises
//! `sum_i weight_i ||J_i qdot + gain_i e_i||^2`); a zero weight switches a
//! task off without changing the hierarchy's shape.

pub(crate) mod camera;
mod center_of_mass;
mod distance;
mod frame;
mod horizon;
mod image_centroid;
mod image_point;
pub(crate) mod image_points;
mod image_spread;
mod insertion;
mod matrix;
mod pose;
mod posture;
mod rcm;
mod relative;
mod se3;
pub(crate) mod shaft;

pub use crate::geometry::FramePoint;
pub use crate::model::ModelErrorKind;
pub use camera::{PinholeCamera, Projection};
pub use center_of_mass::CenterOfMassTask;
pub use distance::DistanceTask;
pub use frame::{FrameOrientationTask, FramePositionTask};
pub use horizon::HorizonTask;
pub use image_centroid::ImageCentroidTask;
pub use image_point::{ImagePointTask, ImageTarget};
pub use image_points::ImagePointMotion;
pub use image_spread::ImageSpreadTask;
pub use insertion::InsertionDepthTask;
pub use matrix::{ROTATION_MATRIX_TOLERANCE, pose_from_matrix, rotation_from_matrix};
pub use pose::{FramePoseTask, PoseAxes, RelativeFramePoseTask};
pub use posture::PostureTask;
pub use rcm::{RcmForm, RcmTask};
pub use relative::RelativePositionTask;
pub use shaft::{Shaft, ShaftGeometry};

use faer::MatMut;
use nalgebra::UnitQuaternion;

use crate::model::{FrameId, KinematicState, Model, ModelError};

/// What a task's [`Task::feedforward`] may read each tick.
#[derive(Debug, Clone, Copy)]
pub struct TickContext<'a> {
    /// The kinematic state of this tick.
    pub state: &'a KinematicState,
    /// Control period \[s\].
    pub dt: f64,
    /// The solver's previous output \[rad/s\] (zeros before the first
    /// solve).
    pub previous_qdot: &'a [f64],
    /// The state one explicit Euler step ahead under the previous output,
    /// `q (+) dt previous_qdot`, computed once per tick by the hierarchy when
    /// some task asks for it ([`Task::needs_prediction`]); `None` otherwise,
    /// and while the previous output is zero.
    pub predicted: Option<&'a KinematicState>,
}

/// Errors of tasks and constraints. No variant allocates, so they can be
/// returned from the per-tick path.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    /// A gain that is negative or not finite.
    #[error("gain {value} is invalid: it must be finite and >= 0 [1/s]")]
    InvalidGain {
        /// The value given.
        value: f64,
    },
    /// A weight that is negative or not finite.
    #[error("weight {value} is invalid: it must be finite and >= 0")]
    InvalidWeight {
        /// The value given.
        value: f64,
    },
    /// A parameter that is out of range or not finite.
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// What is required.
        reason: &'static str,
    },
    /// A vector of the wrong length.
    #[error("{name} has length {actual}, expected {expected}")]
    WrongLength {
        /// What was given.
        name: &'static str,
        /// Length required.
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// The task is undefined at the current configuration (e.g. a zero-length
    /// shaft, or a point behind the camera).
    #[error("task is degenerate: {reason}")]
    Degenerate {
        /// What went wrong.
        reason: &'static str,
    },
    /// A shaft whose two points coincide (`p_pre == p_post`).
    #[error("zero-length shaft: p_pre and p_post coincide")]
    ZeroLengthShaft,
    /// The trocar is not in front of the shaft base along the shaft
    /// (`(p_trocar - p_pre) . s <= 0`), e.g. on the shaft's base point.
    #[error("the trocar is not in front of the shaft base (lambda = {lambda} m)")]
    TrocarNotAlongShaft {
        /// `(p_trocar - p_pre) . s` \[m\].
        lambda: f64,
    },
    /// A point at zero, negative or non-finite depth in the camera frame.
    #[error("point is behind the camera or at invalid depth ({depth} m)")]
    BehindCamera {
        /// The depth `Z` in the camera frame \[m\].
        depth: f64,
    },
    /// A kinematic query failed.
    #[error("kinematics: {0}")]
    Model(ModelErrorKind),
}

impl From<crate::geometry::GeometryError> for TaskError {
    fn from(e: crate::geometry::GeometryError) -> Self {
        use crate::geometry::GeometryError as G;
        match e {
            G::InvalidParameter { name, reason } => TaskError::InvalidParameter { name, reason },
            G::WrongLength {
                name,
                expected,
                actual,
            } => TaskError::WrongLength {
                name,
                expected,
                actual,
            },
            G::Degenerate { reason } => TaskError::Degenerate { reason },
            G::Model(kind) => TaskError::Model(kind),
        }
    }
}

impl From<ModelError> for TaskError {
    fn from(e: ModelError) -> Self {
        TaskError::Model(e.kind())
    }
}

/// A task of the hierarchy. Object safe: the solver stores `Box<dyn Task>`.
///
/// Implementations must not allocate in [`Task::evaluate`]; allocate any
/// scratch space when the task is built.
pub trait Task: std::fmt::Debug + Send + std::any::Any {
    /// Number of rows; fixed for the task's lifetime.
    fn dim(&self) -> usize;

    /// Writes the error `e(q)` (`dim` entries) and the Jacobian `de/dq`
    /// (`dim x dof`) at the configuration of `state`. The hierarchy passes
    /// a zeroed Jacobian, so writing its nonzero entries is enough.
    ///
    /// # Errors
    /// [`TaskError::Degenerate`] where the task is undefined; kinematic
    /// errors as [`TaskError::Model`].
    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError>;

    /// Gain [1/s]: desired task rate = `-gain * error`.
    fn gain(&self) -> f64;

    /// Weight of the task within its level (>= 0; 0 switches it off).
    fn weight(&self) -> f64;

    /// Gain of row `row` \[1/s\] (`row < dim()`): tasks whose rows have
    /// different units (a pose's metres and radians) override it. Default:
    /// [`Task::gain`] for every row.
    fn row_gain(&self, row: usize) -> f64 {
        let _ = row;
        self.gain()
    }

    /// Weight of row `row` (`row < dim()`), >= 0: per-axis weights, or a
    /// mask with zeros. Default: [`Task::weight`] for every row.
    fn row_weight(&self, row: usize) -> f64 {
        let _ = row;
        self.weight()
    }

    /// Whether the task has a feed-forward term ([`Task::feedforward`]);
    /// read once per tick. Default: `false`.
    fn has_feedforward(&self) -> bool {
        false
    }

    /// Whether the feed-forward reads [`TickContext::predicted`]; read once
    /// when the hierarchy is built, which then computes that state (one
    /// forward-kinematics pass per tick, shared by every task that asks).
    /// Default: `false`.
    fn needs_prediction(&self) -> bool {
        false
    }

    /// Feed-forward part of the desired rate, called after
    /// [`Task::evaluate`] at the same state when [`Task::has_feedforward`]
    /// says so: the hierarchy then asks for
    ///
    /// ```text
    /// J qdot = -gain * e + f
    /// ```
    ///
    /// with `f` written into `out` (`dim` entries, zeroed before the call,
    /// in the task's unit per second). A moving target's velocity, or a
    /// discretisation correction such as [`RcmTask::with_step_correction`].
    /// Default: nothing.
    ///
    /// # Errors
    /// As [`Task::evaluate`].
    fn feedforward(&mut self, context: &TickContext<'_>, out: &mut [f64]) -> Result<(), TaskError> {
        let _ = (context, out);
        Ok(())
    }

    /// Called once by [`HqpBuilder::build`](crate::solver::HqpBuilder::build)
    /// with the model the hierarchy runs on, before [`Task::dim`] is read:
    /// checks the task against the model (its frame ids are the model's,
    /// its vectors have the model's lengths), sizes scratch buffers, and may
    /// fix the row count. A task used outside a hierarchy must be prepared
    /// by its user. Default: nothing to check.
    ///
    /// # Errors
    /// [`TaskError::Model`] for a frame id of another model,
    /// [`TaskError::WrongLength`] for a vector of the wrong length.
    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        let _ = model;
        Ok(())
    }

    /// A short name for diagnostics.
    fn name(&self) -> &str;
}

/// Checks, in `evaluate`, that scratch sized by [`Task::prepare`] fits the
/// state (`actual` entries where `expected` are needed): a task used
/// without being prepared reports it instead of indexing out of bounds.
pub(crate) fn check_scratch(
    name: &'static str,
    expected: usize,
    actual: usize,
) -> Result<(), TaskError> {
    if expected == actual {
        Ok(())
    } else {
        Err(TaskError::WrongLength {
            name,
            expected,
            actual,
        })
    }
}

/// Checks in [`Task::prepare`] that `frames` are frames of `model`.
pub(crate) fn check_frames(model: &Model, frames: &[FrameId]) -> Result<(), TaskError> {
    for &f in frames {
        model.frame_name(f)?;
    }
    Ok(())
}

/// Gain and weight of a task, validated when set. Shared by the tasks of
/// this crate; user tasks may use it too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskGains {
    gain: f64,
    weight: f64,
}

impl TaskGains {
    /// Gain and weight, both validated.
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`], [`TaskError::InvalidWeight`].
    pub fn new(gain: f64, weight: f64) -> Result<Self, TaskError> {
        let mut g = Self::default();
        g.set_gain(gain)?;
        g.set_weight(weight)?;
        Ok(g)
    }

    /// Gain \[1/s\].
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// Weight.
    pub fn weight(&self) -> f64 {
        self.weight
    }

    /// Sets the gain \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] for a negative or non-finite value.
    pub fn set_gain(&mut self, gain: f64) -> Result<(), TaskError> {
        if !(gain.is_finite() && gain >= 0.0) {
            return Err(TaskError::InvalidGain { value: gain });
        }
        self.gain = gain;
        Ok(())
    }

    /// Sets the weight.
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] for a negative or non-finite value.
    pub fn set_weight(&mut self, weight: f64) -> Result<(), TaskError> {
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(TaskError::InvalidWeight { value: weight });
        }
        self.weight = weight;
        Ok(())
    }
}

impl Default for TaskGains {
    /// Gain 1 \[1/s\], weight 1.
    fn default() -> Self {
        Self {
            gain: 1.0,
            weight: 1.0,
        }
    }
}

/// Implements the gain/weight part of [`Task`] and the validated setters for
/// a task struct with a `gains: TaskGains` field.
macro_rules! gains_setters {
    ($t:ty) => {
        impl $t {
            /// Sets the gain \[1/s\] (builder style).
            ///
            /// # Errors
            /// [`TaskError::InvalidGain`](crate::tasks::TaskError::InvalidGain).
            pub fn with_gain(mut self, gain: f64) -> Result<Self, crate::tasks::TaskError> {
                self.gains.set_gain(gain)?;
                Ok(self)
            }

            /// Sets the weight (builder style).
            ///
            /// # Errors
            /// [`TaskError::InvalidWeight`](crate::tasks::TaskError::InvalidWeight).
            pub fn with_weight(mut self, weight: f64) -> Result<Self, crate::tasks::TaskError> {
                self.gains.set_weight(weight)?;
                Ok(self)
            }

            /// Gain and weight, mutable (setters validate).
            pub fn gains_mut(&mut self) -> &mut crate::tasks::TaskGains {
                &mut self.gains
            }

            /// Gain and weight.
            pub fn gains(&self) -> &crate::tasks::TaskGains {
                &self.gains
            }
        }
    };
}
pub(crate) use gains_setters;

/// The `gain` and `weight` methods of [`Task`] for a struct with a
/// `gains: TaskGains` field (use inside the `impl Task`).
macro_rules! task_gains {
    () => {
        fn gain(&self) -> f64 {
            self.gains.gain()
        }

        fn weight(&self) -> f64 {
            self.gains.weight()
        }
    };
}
pub(crate) use task_gains;

pub(crate) fn check_finite3(
    v: &nalgebra::Vector3<f64>,
    name: &'static str,
) -> Result<(), TaskError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(TaskError::InvalidParameter {
            name,
            reason: "must be finite",
        })
    }
}

/// A target orientation: finite, and of unit norm to 1e-9 (a quaternion made
/// from zeros or NaNs is refused, not normalised into some rotation).
pub(crate) fn check_rotation(q: &UnitQuaternion<f64>, name: &'static str) -> Result<(), TaskError> {
    let c = &q.coords;
    if c.iter().all(|v| v.is_finite()) && (c.norm() - 1.0).abs() <= 1e-9 {
        Ok(())
    } else {
        Err(TaskError::InvalidParameter {
            name,
            reason: "must be a finite unit quaternion",
        })
    }
}
