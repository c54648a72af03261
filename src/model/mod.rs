//! Robot model from URDF and its kinematic state.
//!
//! A [`Model`] is the immutable description of a kinematic tree: every
//! movable joint (names, axes, limits, mimic relations) and every frame
//! rigidly attached to a body (URDF links, and tool frames attached in code
//! with [`Model::attach_frame`]). A [`KinematicState`] holds the frame poses
//! for one configuration: [`KinematicState::update`] computes all of them in
//! one pass, after which poses and Jacobians are read without allocating.
//!
//! # Joint order, `q` and `v`
//!
//! * Joints are numbered **depth first from the root, siblings in byte-wise
//!   order of their joint names**: Pinocchio's order (it inherits urdfdom's
//!   name-sorted children), so `q` and `v` line up with Pinocchio's.
//! * The configuration `q` has [`Model::nq`] entries and the velocity `v`
//!   has [`Model::nv`] entries; [`Joint::q_range`] and [`Joint::v_range`]
//!   give each joint's entries. Revolute, continuous and prismatic joints
//!   have one of each (a continuous joint's `q` is its angle \[rad\], not
//!   Pinocchio's cos/sin pair). A free-flyer root has 7 and 6, a planar root 3
//!   and 3 (see [`RootJoint`]). A mimic follower has none.
//! * Every Jacobian, task and solver works in `v` coordinates (`nv`
//!   columns); [`Model::integrate`] turns a velocity into the next `q`.
//!
//! # Frames and conventions
//!
//! * Every pose is expressed in the model's **base frame** ([`Model::base`]:
//!   the root link for a fixed base, the `universe` frame under a floating
//!   root joint), written `base_from_frame`.
//! * A URDF joint places its child link at `parent * origin * motion(q)`.
//!   Fixed joints are folded into constant transforms.
//! * Jacobians are 6 x nv with the **linear rows first** (rows 0..3 the
//!   velocity of the reference point \[m/s\], rows 3..6 the angular velocity
//!   \[rad/s\], per unit of `v`). [`JacobianFrame::WorldAligned`] expresses
//!   both in base-frame axes; [`JacobianFrame::Local`] in the frame's own
//!   axes. The reference point is the frame origin. Columns of joints that do
//!   not move the frame are exactly zero.

mod collision;
mod error;
mod group;
mod inertial;
mod lie;
mod state;
mod urdf;
mod warning;

pub use collision::{Collision, CollisionGeometry};
pub use error::{ModelError, ModelErrorKind};
pub use inertial::Inertial;
pub use state::{JacobianFrame, KinematicState, RelativeAxes};
pub use urdf::{MAX_URDF_BYTES, MimicJoints, RootJoint, UrdfOptions};
pub use warning::ModelWarning;

use std::ops::Range;

use nalgebra::{Isometry3, Vector3};

/// Kind of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointKind {
    /// Rotation about the axis \[rad\], with position limits.
    Revolute,
    /// Rotation about the axis \[rad\] without position limits.
    Continuous,
    /// Translation along the axis \[m\].
    Prismatic,
    /// Free motion (URDF `floating`, or the [`RootJoint::FreeFlyer`] root):
    /// `q = [x y z qx qy qz qw]`, `v` the child's body twist `[v; w]`.
    FreeFlyer,
    /// Motion in the joint frame's x-y plane (URDF `planar`, whose axis
    /// Pinocchio ignores too, or the [`RootJoint::Planar`] root):
    /// `q = [x y theta]`, `v = [vx vy wz]` in the child frame.
    Planar,
}

impl JointKind {
    /// Entries of `q` and of `v` of an independent joint of this kind.
    pub fn dimensions(self) -> (usize, usize) {
        match self {
            Self::Revolute | Self::Continuous | Self::Prismatic => (1, 1),
            Self::FreeFlyer => (7, 6),
            Self::Planar => (3, 3),
        }
    }
}

/// A mimic relation: the follower's value is `multiplier * q_leader + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// Index of the leader in [`Model::joints`].
    pub leader: usize,
    /// Multiplier \[-\].
    pub multiplier: f64,
    /// Offset \[rad\] or \[m\].
    pub offset: f64,
}

/// One joint of the model.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Joint {
    /// Joint name as in the URDF (`root_joint` for a root joint).
    pub name: String,
    /// The joint's kind.
    pub kind: JointKind,
    /// Unit axis in the joint frame (the child link frame), or zero for a
    /// joint whose URDF axis is zero ([`ModelWarning::ZeroAxis`]); unused by
    /// free-flyer and planar joints.
    pub axis: Vector3<f64>,
    /// Lower position limit \[rad\] or \[m\]; `-inf` where there is none
    /// (continuous, free-flyer, planar). A mimic follower keeps its own
    /// (they bound its leader's, which are folded from them); a leader's
    /// are its own intersected with its followers' folded ones.
    pub lower: f64,
    /// Upper position limit \[rad\] or \[m\]; `+inf` where there is none.
    pub upper: f64,
    /// Velocity limit (absolute value) \[rad/s\] or \[m/s\]; `None` when the
    /// URDF gives none (or 0) and for free-flyer and planar joints. A
    /// leader's is at most each follower's divided by `|multiplier|`.
    pub velocity: Option<f64>,
    /// `Some` for a mimic follower (no entries of its own in `q` and `v`).
    pub mimic: Option<Mimic>,
    pub(crate) q_start: usize,
    pub(crate) v_start: usize,
}

impl Joint {
    /// This joint's entries of the configuration vector (empty for a mimic
    /// follower).
    pub fn q_range(&self) -> Range<usize> {
        let (nq, _) = self.dimensions();
        self.q_start..self.q_start + nq
    }

    /// This joint's entries of the velocity vector (empty for a mimic
    /// follower).
    pub fn v_range(&self) -> Range<usize> {
        let (_, nv) = self.dimensions();
        self.v_start..self.v_start + nv
    }

    /// `(nq, nv)` of this joint: (0, 0) for a mimic follower.
    pub fn dimensions(&self) -> (usize, usize) {
        if self.mimic.is_some() {
            (0, 0)
        } else {
            self.kind.dimensions()
        }
    }
}

/// A frame of one [`Model`]: its index in the model's frame list and the
/// identity of the model that issued it. Obtained from [`Model::frame_id`],
/// [`Model::tip`], [`Model::base`] or [`Model::attach_frame`].
///
/// An id is valid in the model that issued it, in its clones and in its
/// joint groups ([`Model::joint_group`]), which share its frame list. Every
/// query with an id from another model (another URDF load, or a clone that
/// attached different frames since) is
/// [`ModelError::ForeignFrameId`], never another frame's answer.
///
/// Two ids are equal when they name the same frame of the same loaded
/// model, whenever they were obtained (before or after an
/// [`Model::attach_frame`]); ordering and hashing follow equality.
#[derive(Debug, Clone, Copy)]
pub struct FrameId {
    pub(crate) index: usize,
    /// The tag of the frame list the id was issued from, and its position
    /// in the model's [`Lineage`] (so the check is one comparison).
    pub(crate) tag: u64,
    pub(crate) generation: usize,
    /// The tag of the load the model comes from (its lineage's first).
    pub(crate) root: u64,
}

impl FrameId {
    fn key(&self) -> (u64, usize) {
        (self.root, self.index)
    }
}

impl PartialEq for FrameId {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}

impl Eq for FrameId {}

impl std::hash::Hash for FrameId {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.key().hash(state);
    }
}

impl PartialOrd for FrameId {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for FrameId {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key().cmp(&other.key())
    }
}

impl FrameId {
    /// Position of the frame in the model's frame list.
    pub fn index(self) -> usize {
        self.index
    }
}

/// A tag no other call returned in this process: identities of frame lists
/// (every load and every [`Model::attach_frame`] draws one) and of
/// hierarchies (whose handles carry it).
pub(crate) fn next_tag() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// The history of a model's frame list: `(tag, frames)` for the list as it
/// was loaded and after each [`Model::attach_frame`]. An id `(tag, index)`
/// is this model's when its entry has that tag and more than `index`
/// frames (frames are only ever appended).
#[derive(Debug, Clone)]
pub(crate) struct Lineage(Vec<(u64, usize)>);

impl Lineage {
    pub(crate) fn new(frames: usize) -> Self {
        Self(vec![(next_tag(), frames)])
    }

    /// The current tag and its position.
    fn current(&self) -> (u64, usize) {
        (
            self.0.last().map_or(0, |e| e.0),
            self.0.len().saturating_sub(1),
        )
    }

    /// The tag of the load.
    fn root(&self) -> u64 {
        self.0.first().map_or(0, |e| e.0)
    }

    fn push(&mut self, frames: usize) {
        self.0.push((next_tag(), frames));
    }

    #[inline]
    fn issued(&self, id: FrameId) -> bool {
        matches!(self.0.get(id.generation), Some(&(tag, frames)) if tag == id.tag && id.index < frames)
    }
}

/// One frame of the model: a link frame or an attached frame.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Frame {
    pub(crate) name: String,
    /// Parent frame; `None` only for the base frame. Parents precede their
    /// children in the frame list.
    pub(crate) parent: Option<usize>,
    /// `parent_from_frame` before the joint motion.
    pub(crate) origin: Isometry3<f64>,
    /// The joint between parent and this frame, if any.
    pub(crate) joint: Option<usize>,
    /// Number of frames above this one (0 for the base).
    pub(crate) depth: usize,
    /// A URDF link (not an attached frame or the universe).
    pub(crate) is_link: bool,
}

/// An immutable kinematic-tree robot model.
///
/// Build it from URDF with [`Model::from_urdf_file`] (the whole tree) or
/// [`Model::from_urdf_file_with_options`] (a chain or subtree, a floating
/// base, mimic joints),
/// restrict it with [`Model::joint_group`], attach tool frames with
/// [`Model::attach_frame`], then create a [`KinematicState`].
///
/// Two models compare equal when their structure is equal (names, joints,
/// frames, poses), whatever ids they issued.
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) joints: Vec<Joint>,
    pub(crate) frames: Vec<Frame>,
    /// `frames[joint_frame[j]]` is the child frame of joint `j`.
    pub(crate) joint_frame: Vec<usize>,
    pub(crate) nq: usize,
    pub(crate) nv: usize,
    pub(crate) tip: Option<usize>,
    pub(crate) warnings: Vec<ModelWarning>,
    pub(crate) lineage: Lineage,
    /// The links' `<collision>` elements (URDF text only).
    pub(crate) collisions: Vec<collision::StoredCollision>,
    /// `(frame index, inertial)` of the links with an `<inertial>`, by
    /// increasing frame index.
    pub(crate) inertials: Vec<(usize, Inertial)>,
    /// The sum of the links' masses \[kg\].
    pub(crate) total_mass: f64,
}

impl PartialEq for Model {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
            && self.joints == other.joints
            && self.frames == other.frames
            && self.joint_frame == other.joint_frame
            && (self.nq, self.nv, self.tip) == (other.nq, other.nv, other.tip)
            && self.warnings == other.warnings
            && self.collisions == other.collisions
            && self.inertials == other.inertials
    }
}

impl Model {
    /// The id of frame `index` of this model.
    pub(crate) fn id(&self, index: usize) -> FrameId {
        let (tag, generation) = self.lineage.current();
        FrameId {
            index,
            tag,
            generation,
            root: self.lineage.root(),
        }
    }

    /// The links' `<collision>` elements, in file order (read from URDF
    /// text; `Model::from_urdf_robot` keeps none). Turn spheres,
    /// cylinders and capsules into distance shapes with
    /// [`Shape::from_collision`](crate::geometry::Shape::from_collision).
    pub fn collisions(&self) -> impl Iterator<Item = Collision> + '_ {
        self.collisions.iter().map(|c| Collision {
            link: self.id(c.frame),
            origin: c.origin,
            geometry: c.geometry.clone(),
            index: c.index,
        })
    }

    /// The total mass of the model's links \[kg\]: the sum of their
    /// `<inertial><mass>` (a link without one, or whose one was skipped
    /// with [`ModelWarning::InertialSkipped`], counts as massless, as do
    /// frames attached in code). Only the links the model holds count: a
    /// chain loaded with [`UrdfOptions::tip`] leaves out the links of the
    /// branches it drops, and [`UrdfOptions::base`] the links above the base.
    /// A link attached through a fixed joint counts (Pinocchio appends it
    /// to its parent body's inertia). So do the links rigidly fixed to the
    /// base frame (a fixed base's root link), which Pinocchio's
    /// `computeTotalMass` and `centerOfMass` leave out ("not moved by the
    /// system"): on a free flyer the two agree, on a fixed base this is the
    /// whole robot's mass.
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }

    /// The mass and centre of mass of a link (its URDF `<inertial>`, the
    /// centre of mass in the link's own frame \[m\], the mass \[kg\]);
    /// `None` for a massless link (no `<inertial>`) and for attached frames.
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`], [`ModelError::ForeignFrameId`].
    pub fn inertial(&self, frame: FrameId) -> Result<Option<Inertial>, ModelError> {
        self.frame(frame)?;
        Ok(self
            .inertials
            .binary_search_by_key(&frame.index, |(f, _)| *f)
            .ok()
            .map(|i| self.inertials[i].1))
    }

    /// Every link with an `<inertial>` and its mass properties, in frame
    /// order (see [`Model::inertial`]).
    pub fn inertials(&self) -> impl Iterator<Item = (FrameId, Inertial)> + '_ {
        self.inertials.iter().map(|&(f, i)| (self.id(f), i))
    }

    /// Robot name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of configuration entries (`q`).
    pub fn nq(&self) -> usize {
        self.nq
    }

    /// Number of velocity entries (`v`): the degrees of freedom, the columns
    /// of every Jacobian and the solver's unknowns.
    pub fn nv(&self) -> usize {
        self.nv
    }

    /// The degrees of freedom, [`Model::nv`].
    pub fn dof(&self) -> usize {
        self.nv
    }

    /// The joints in model order (depth first, siblings by name), mimic
    /// followers and root joint included.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Looks a joint up by name.
    ///
    /// # Errors
    /// [`ModelError::UnknownJoint`] (listing the joints that exist).
    pub fn joint(&self, name: &str) -> Result<&Joint, ModelError> {
        self.joints
            .iter()
            .find(|j| j.name == name)
            .ok_or_else(|| ModelError::UnknownJoint {
                name: name.to_owned(),
                available: list(self.joints.iter().map(|j| j.name.as_str())),
            })
    }

    /// Names of the joints that own entries of `v`, in `v` order (a
    /// free-flyer root appears once for its 6 entries).
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints
            .iter()
            .filter(|j| j.mimic.is_none())
            .map(|j| j.name.as_str())
    }

    /// Lower position limit of each entry of `v` \[rad\] or \[m\] (`-inf`
    /// for free-flyer, planar and continuous entries).
    pub fn lower_limits(&self) -> Vec<f64> {
        self.per_velocity(|j| j.lower)
    }

    /// Upper position limit of each entry of `v` \[rad\] or \[m\].
    pub fn upper_limits(&self) -> Vec<f64> {
        self.per_velocity(|j| j.upper)
    }

    /// Velocity limit of each entry of `v` \[rad/s\] or \[m/s\], `+inf`
    /// where none is given (see [`Joint::velocity`]).
    pub fn velocity_limits(&self) -> Vec<f64> {
        self.per_velocity(|j| j.velocity.unwrap_or(f64::INFINITY))
    }

    /// For each entry of `v`, the entry of `q` it moves one to one, or `None`
    /// (free-flyer and planar entries).
    pub fn q_index_of_v(&self) -> Vec<Option<usize>> {
        let mut out = vec![None; self.nv];
        for j in self.joints.iter().filter(|j| j.mimic.is_none()) {
            if j.kind.dimensions() == (1, 1) {
                out[j.v_start] = Some(j.q_start);
            }
        }
        out
    }

    fn per_velocity(&self, value: impl Fn(&Joint) -> f64) -> Vec<f64> {
        let mut out = vec![0.0; self.nv];
        for j in self.joints.iter().filter(|j| j.mimic.is_none()) {
            for i in j.v_range() {
                out[i] = if j.kind.dimensions() == (1, 1) {
                    value(j)
                } else if value(j) < 0.0 {
                    f64::NEG_INFINITY
                } else {
                    f64::INFINITY
                };
            }
        }
        out
    }

    /// The neutral configuration: zero for one-entry joints, the identity
    /// pose for free-flyer (`qw = 1`) and planar joints. It may lie outside
    /// the joint limits (the Panda's elbow has `q4 < 0`): check a start
    /// configuration with [`Model::check_configuration`].
    pub fn neutral(&self) -> Vec<f64> {
        let mut q = vec![0.0; self.nq];
        for j in &self.joints {
            if j.mimic.is_none() && j.kind == JointKind::FreeFlyer {
                q[j.q_start + 6] = 1.0;
            }
        }
        q
    }

    /// What the model was loaded with that urdfdom and Pinocchio accept but a
    /// user may not expect (zero axes, missing velocity limits, ...).
    pub fn warnings(&self) -> &[ModelWarning] {
        &self.warnings
    }

    /// The base frame: every pose is expressed in it.
    pub fn base(&self) -> FrameId {
        self.id(0)
    }

    /// The tip: the link chosen with [`UrdfOptions::tip`], else the only leaf
    /// link of the tree; `None` for a tree with several leaves.
    pub fn tip(&self) -> Option<FrameId> {
        self.tip.map(|t| self.id(t))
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
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`].
    pub fn frame_name(&self, frame: FrameId) -> Result<&str, ModelError> {
        self.frame(frame).map(|f| f.name.as_str())
    }

    /// The parent of a frame (`None` for the base).
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`].
    pub fn frame_parent(&self, frame: FrameId) -> Result<Option<FrameId>, ModelError> {
        self.frame(frame).map(|f| f.parent.map(|p| self.id(p)))
    }

    /// The joint between a frame and its parent, as an index into
    /// [`Model::joints`] (`None` for a rigid attachment).
    ///
    /// # Errors
    /// [`ModelError::InvalidFrameId`].
    pub fn frame_joint(&self, frame: FrameId) -> Result<Option<usize>, ModelError> {
        self.frame(frame).map(|f| f.joint)
    }

    /// Looks a frame up by name.
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] (listing the frames that exist).
    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frames
            .iter()
            .position(|f| f.name == name)
            .map(|i| self.id(i))
            .ok_or_else(|| ModelError::UnknownFrame {
                name: name.to_owned(),
                available: list(self.frame_names()),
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
        let depth = self.frame(parent)?.depth + 1;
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
        self.frames.push(Frame {
            name: name.to_owned(),
            parent: Some(parent.index),
            origin: parent_from_frame,
            joint: None,
            depth,
            is_link: false,
        });
        // A new tag: a clone that attaches other frames issues other ids.
        self.lineage.push(self.frames.len());
        Ok(self.id(self.frames.len() - 1))
    }

    /// Clamps the one-entry joints of `q` into their position limits, in
    /// place (free-flyer and planar entries are left alone).
    pub fn clamp_to_limits(&self, q: &mut [f64]) {
        for j in self.joints.iter().filter(|j| j.mimic.is_none()) {
            if j.kind.dimensions() == (1, 1)
                && let Some(qi) = q.get_mut(j.q_start)
            {
                *qi = qi.clamp(j.lower, j.upper);
            }
        }
    }

    /// Checks that `q` is a configuration of this robot: `nq` finite
    /// entries, every free-flyer quaternion of unit norm (within 1e-6), and
    /// every joint inside its position limits (mimic followers: the value
    /// their leader gives them). For a start configuration or a user's
    /// target; the per-tick [`KinematicState::update`] checks only the
    /// first two, so a robot outside its limits can still be controlled
    /// back.
    ///
    /// # Errors
    /// [`ModelError::WrongLength`], [`ModelError::NonFiniteJoint`],
    /// [`ModelError::NonUnitQuaternion`], [`ModelError::OutsideLimits`].
    pub fn check_configuration(&self, q: &[f64]) -> Result<(), ModelError> {
        self.check_q_shape(q)?;
        for j in &self.joints {
            if j.kind.dimensions() != (1, 1) {
                continue;
            }
            let value = match j.mimic {
                Some(m) => m.multiplier * q[j.q_start] + m.offset,
                None => q[j.q_start],
            };
            if !(j.lower <= value && value <= j.upper) {
                return Err(ModelError::OutsideLimits {
                    joint: j.name.clone(),
                    value,
                    lower: j.lower,
                    upper: j.upper,
                });
            }
        }
        Ok(())
    }

    /// The shape checks of [`Model::check_configuration`] (length, finite
    /// entries, unit quaternions), without the limits.
    pub(crate) fn check_q_shape(&self, q: &[f64]) -> Result<(), ModelError> {
        if q.len() != self.nq {
            return Err(ModelError::WrongLength {
                expected: self.nq,
                actual: q.len(),
            });
        }
        if let Some(index) = q.iter().position(|v| !v.is_finite()) {
            return Err(ModelError::NonFiniteJoint { index });
        }
        for j in &self.joints {
            if j.mimic.is_none() && j.kind == JointKind::FreeFlyer {
                let s = j.q_start + 3;
                let norm2: f64 = q[s..s + 4].iter().map(|v| v * v).sum();
                if (norm2.sqrt() - 1.0).abs() > 1e-6 {
                    return Err(ModelError::NonUnitQuaternion { index: s });
                }
            }
        }
        Ok(())
    }

    /// Checks that `v` has `nv` finite entries.
    ///
    /// # Errors
    /// [`ModelError::WrongLength`], [`ModelError::NonFiniteJoint`].
    pub fn check_velocity(&self, v: &[f64]) -> Result<(), ModelError> {
        if v.len() != self.nv {
            return Err(ModelError::WrongLength {
                expected: self.nv,
                actual: v.len(),
            });
        }
        match v.iter().position(|x| !x.is_finite()) {
            Some(index) => Err(ModelError::NonFiniteJoint { index }),
            None => Ok(()),
        }
    }

    /// Numbers the `q` and `v` entries in joint order; a follower points at
    /// its leader's.
    pub(crate) fn assign_indices(&mut self) {
        let (mut nq, mut nv) = (0, 0);
        for joint in &mut self.joints {
            joint.q_start = nq;
            joint.v_start = nv;
            let (dq, dv) = joint.dimensions();
            nq += dq;
            nv += dv;
        }
        for i in 0..self.joints.len() {
            if let Some(m) = self.joints[i].mimic {
                let leader = &self.joints[m.leader];
                let (q, v) = (leader.q_start, leader.v_start);
                self.joints[i].q_start = q;
                self.joints[i].v_start = v;
            }
        }
        self.nq = nq;
        self.nv = nv;
    }

    pub(crate) fn frame(&self, frame: FrameId) -> Result<&Frame, ModelError> {
        if !self.lineage.issued(frame) {
            return Err(ModelError::ForeignFrameId { index: frame.index });
        }
        self.frames
            .get(frame.index)
            .ok_or(ModelError::InvalidFrameId {
                index: frame.index,
                count: self.frames.len(),
            })
    }
}

/// At most 40 names, comma separated (error messages of large trees stay
/// readable).
pub(crate) fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let names: Vec<&str> = names.collect();
    let mut out = names
        .iter()
        .take(40)
        .copied()
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > 40 {
        out.push_str(&format!(", ... ({} in all)", names.len()));
    }
    out
}
