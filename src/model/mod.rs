//! Robot model from URDF and its kinematic state.
//!
//! A [`Model`] is the immutable description of one serial chain: the movable
//! joints in order (their names, axes and limits) and every frame rigidly
//! attached to a link of the chain (URDF links, links hanging off the chain
//! through fixed joints, and tool frames attached in code with
//! [`Model::attach_frame`]). A [`KinematicState`] holds the frame poses for one
//! joint configuration: [`KinematicState::update`] computes all of them in one
//! pass, after which poses and Jacobians are read without allocating.
//!
//! # Frames and conventions
//!
//! * Every pose is expressed in the chain's **base frame** (the `base` link
//!   chosen at load time; by default the URDF's root link), written
//!   `base_from_frame`: it maps coordinates in the frame to coordinates in the
//!   base frame.
//! * A URDF joint places its child link at `parent * origin * motion(q)`, with
//!   `motion` a rotation by `q` \[rad\] about `axis` (revolute, continuous) or a
//!   translation by `q` \[m\] along `axis` (prismatic). Fixed joints are folded
//!   into constant transforms.
//! * Jacobians are 6 x dof with the **linear rows first** (rows 0..3 the
//!   velocity of the reference point \[m/s\], rows 3..6 the angular velocity
//!   \[rad/s\], per unit joint velocity). [`JacobianFrame::WorldAligned`]
//!   expresses both in base-frame axes; [`JacobianFrame::Local`] expresses
//!   both in the frame's own axes. The reference point is the frame origin.

mod error;
mod state;
mod urdf;

pub use error::ModelError;
pub use state::{JacobianFrame, KinematicState};

use nalgebra::{Isometry3, Unit, Vector3};

/// Kind of a movable joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, with position limits \[rad\].
    Revolute,
    /// Rotation about the axis without position limits \[rad\].
    Continuous,
    /// Translation along the axis \[m\].
    Prismatic,
}

/// One movable joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name as in the URDF.
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Unit axis in the joint frame (the child link frame).
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit \[rad\] or \[m\]; `-inf` for continuous joints.
    pub lower: f64,
    /// Upper position limit \[rad\] or \[m\]; `+inf` for continuous joints.
    pub upper: f64,
    /// Velocity limit (absolute value) \[rad/s\] or \[m/s\]; `+inf` when the URDF
    /// gives none for a continuous joint.
    pub velocity: f64,
}

/// Index of a frame in a [`Model`]. Obtained from [`Model::frame_id`],
/// [`Model::tip`], [`Model::base`] or [`Model::attach_frame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FrameId(pub(crate) usize);

impl FrameId {
    /// Position of the frame in the model's frame list.
    pub fn index(self) -> usize {
        self.0
    }
}

/// One frame of the model: a link frame or an attached tool frame.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Frame {
    pub(crate) name: String,
    /// Parent frame; `None` only for the base frame.
    pub(crate) parent: Option<usize>,
    /// `parent_from_frame` before the joint motion.
    pub(crate) origin: Isometry3<f64>,
    /// The movable joint between parent and this frame, if any.
    pub(crate) joint: Option<usize>,
    /// Number of movable joints between the base and this frame: the
    /// Jacobian columns `0..joints_before` may be non-zero.
    pub(crate) joints_before: usize,
}

/// An immutable serial-chain robot model.
///
/// Build it from URDF with [`Model::from_urdf_file`] or
/// [`Model::from_urdf_str`], attach tool frames with [`Model::attach_frame`],
/// then create a [`KinematicState`] with [`KinematicState::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) joints: Vec<Joint>,
    pub(crate) frames: Vec<Frame>,
    pub(crate) tip: usize,
    /// `frames[joint_frame\[j\]]` is the child frame of joint `j`.
    pub(crate) joint_frame: Vec<usize>,
}

impl Model {
    /// Robot name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of movable joints (degrees of freedom).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The movable joints in chain order (base to tip): the order of every
    /// joint vector in this crate.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Joint names in chain order.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// Lower position limits in chain order \[rad\] or \[m\].
    pub fn lower_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.lower).collect()
    }

    /// Upper position limits in chain order \[rad\] or \[m\].
    pub fn upper_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.upper).collect()
    }

    /// Velocity limits in chain order \[rad/s\] or \[m/s\].
    pub fn velocity_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.velocity).collect()
    }

    /// The base frame: every pose is expressed in it.
    pub fn base(&self) -> FrameId {
        FrameId(0)
    }

    /// The tip link chosen at load time.
    pub fn tip(&self) -> FrameId {
        FrameId(self.tip)
    }

    /// Number of frames (links and attached frames).
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Names of all frames, in model order.
    pub fn frame_names(&self) -> impl Iterator<Item = &str> {
        self.frames.iter().map(|f| f.name.as_str())
    }

    /// Name of a frame.
    pub fn frame_name(&self, frame: FrameId) -> Result<&str, ModelError> {
        self.frame(frame).map(|f| f.name.as_str())
    }

    /// Looks a frame up by name.
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] (listing the frames that exist).
    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frames
            .iter()
            .position(|f| f.name == name)
            .map(FrameId)
            .ok_or_else(|| ModelError::UnknownFrame {
                name: name.to_owned(),
                available: self.frame_names().collect::<Vec<_>>().join(", "),
            })
    }

    /// Attaches a new frame rigidly to `parent`: `parent_from_frame` is the
    /// frame's fixed pose in the parent frame (e.g. an endoscope tip or a
    /// camera on the flange). Returns the new frame's id.
    ///
    /// # Errors
    /// [`ModelError::DuplicateFrame`] if the name is taken,
    /// [`ModelError::InvalidFrameId`] if `parent` is not a frame of this
    /// model, [`ModelError::NonFinite`] for a non-finite transform.
    pub fn attach_frame(
        &mut self,
        name: &str,
        parent: FrameId,
        parent_from_frame: Isometry3<f64>,
    ) -> Result<FrameId, ModelError> {
        let parent_frame = self.frame(parent)?;
        if self.frames.iter().any(|f| f.name == name) {
            return Err(ModelError::DuplicateFrame {
                name: name.to_owned(),
            });
        }
        let t = &parent_from_frame.translation.vector;
        let r = &parent_from_frame.rotation;
        if !(t.iter().all(|v| v.is_finite()) && r.coords.iter().all(|v| v.is_finite())) {
            return Err(ModelError::NonFinite {
                context: format!("transform of attached frame `{name}`"),
            });
        }
        let joints_before = parent_frame.joints_before;
        self.frames.push(Frame {
            name: name.to_owned(),
            parent: Some(parent.0),
            origin: parent_from_frame,
            joint: None,
            joints_before,
        });
        Ok(FrameId(self.frames.len() - 1))
    }

    /// Clamps `q` into the position limits, in place.
    pub fn clamp_to_limits(&self, q: &mut [f64]) {
        for (qi, j) in q.iter_mut().zip(&self.joints) {
            *qi = qi.clamp(j.lower, j.upper);
        }
    }

    /// Checks that `q` has `dof` finite entries.
    ///
    /// # Errors
    /// [`ModelError::WrongLength`] or [`ModelError::NonFiniteJoint`].
    pub fn check_configuration(&self, q: &[f64]) -> Result<(), ModelError> {
        if q.len() != self.dof() {
            return Err(ModelError::WrongLength {
                expected: self.dof(),
                actual: q.len(),
            });
        }
        match q.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(ModelError::NonFiniteJoint { index }),
            None => Ok(()),
        }
    }

    pub(crate) fn frame(&self, frame: FrameId) -> Result<&Frame, ModelError> {
        self.frames.get(frame.0).ok_or(ModelError::InvalidFrameId {
            index: frame.0,
            count: self.frames.len(),
        })
    }
}
