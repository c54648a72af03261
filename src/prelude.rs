//! The names most programs need, for one glob import:
//!
//! ```
//! use hqp::prelude::*;
//! ```
//!
//! The model and its state, the pose, position, orientation, posture and
//! centre-of-mass tasks, the joint limits, the solver with its settings and statuses, the
//! crate's [`Error`], and nalgebra's pose types. Everything else keeps its
//! one path in its module.

pub use crate::Error;
pub use crate::constraints::{
    Constraint, DistanceConstraint, JointAccelerationLimit, JointPositionLimit, JointVelocityLimit,
};
pub use crate::geometry::Shape;
pub use crate::model::{
    CollisionGeometry, FrameId, JointKind, KinematicState, Model, RootJoint, UrdfOptions,
};
pub use crate::solver::{Hqp, HqpSettings, LevelInfo, LevelStatus, TaskHandle};
pub use crate::tasks::{
    CenterOfMassTask, FrameOrientationTask, FramePoint, FramePoseTask, FramePositionTask, PoseAxes,
    PostureTask, RelativeFramePoseTask, RelativePositionTask, Task,
};
pub use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
