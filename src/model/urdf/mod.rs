//! Building a [`Model`] from URDF.
//!
//! Reading is [`xml`] (tolerant and streaming, like urdfdom); the tree and its
//! order are [`build`]. A robot already parsed by urdf-rs can be given to
//! `Model::from_urdf_robot` (feature `urdf-rs`).

mod build;
mod raw;
pub(crate) mod xml;

use std::path::Path;

use super::{Model, ModelError};

/// The largest URDF accepted, from a file or as text \[bytes\] (256 MiB).
pub const MAX_URDF_BYTES: usize = xml::MAX_BYTES;

/// The joint placed between the world and the URDF's root link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum RootJoint {
    /// The root link is the world frame (a fixed base).
    #[default]
    Fixed,
    /// A free-flying base (Pinocchio's `JointModelFreeFlyer`): `q` has 7
    /// entries `[x y z qx qy qz qw]` (the root link's position \[m\] and unit
    /// quaternion in the world frame), `v` has 6 entries `[v; w]`, the root
    /// link's linear \[m/s\] and angular \[rad/s\] velocity **expressed in the
    /// root link's own frame** (a body twist, Pinocchio's convention).
    FreeFlyer,
    /// A planar base in the world's x-y plane: `q` has 3 entries `[x y theta]`
    /// (\[m\], \[m\], \[rad\]; Pinocchio stores `[x y cos sin]`), `v` has 3
    /// entries `[vx vy wz]`, expressed in the root link's frame.
    Planar,
}

/// What to do with `<mimic>` joints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum MimicJoints {
    /// A follower is not a degree of freedom: its value is
    /// `multiplier * q_leader + offset` and its Jacobian column is folded into
    /// the leader's (Pinocchio's `mimic=True`). Its limits are physical and
    /// are kept: folded through the multiplier and offset they bound the
    /// leader's position and velocity (as pyroki folds them; Pinocchio drops
    /// them), so no follower is driven past its limits and
    /// [`Model::check_configuration`] refuses a leader value that would put
    /// a follower outside its own. A fold that leaves the leader no value is
    /// [`ModelWarning::MimicLimitsConflict`](crate::model::ModelWarning::MimicLimitsConflict).
    #[default]
    Follow,
    /// Every follower is an independent joint (Pinocchio's default,
    /// `mimic=False`).
    Independent,
}

/// How to load a URDF: which part of the tree, which root joint, what to do
/// with mimic joints. The default loads the whole tree on a fixed base with
/// mimic joints followed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct UrdfOptions {
    /// Link that becomes the model's root (default: the URDF's root link).
    pub base: Option<String>,
    /// If set, only the movable joints on the path from `base` to this link
    /// are kept (a serial chain); links attached through fixed joints stay.
    pub tip: Option<String>,
    /// Joint between the world and `base`.
    pub root_joint: RootJoint,
    /// Mimic joints followed or independent.
    pub mimic: MimicJoints,
}

impl UrdfOptions {
    /// The defaults: whole tree, fixed base, mimic joints followed.
    pub fn new() -> Self {
        Self::default()
    }

    /// Roots the model at link `base`.
    pub fn with_base(mut self, base: &str) -> Self {
        self.base = Some(base.to_owned());
        self
    }

    /// Keeps only the serial chain from the base to link `tip`.
    pub fn with_tip(mut self, tip: &str) -> Self {
        self.tip = Some(tip.to_owned());
        self
    }

    /// Sets the root joint (fixed, free flyer, planar).
    pub fn with_root_joint(mut self, root_joint: RootJoint) -> Self {
        self.root_joint = root_joint;
        self
    }

    /// Sets the treatment of mimic joints.
    pub fn with_mimic(mut self, mimic: MimicJoints) -> Self {
        self.mimic = mimic;
        self
    }
}

impl Model {
    /// Loads the whole kinematic tree of a URDF file on a fixed base.
    ///
    /// The file is read through [`crate::io::read_to_string_bounded`]: at
    /// most [`MAX_URDF_BYTES`] bytes whatever the file claims, and a FIFO or
    /// a device (`/dev/zero`) is refused before it is opened, so loading
    /// never blocks nor exhausts memory.
    ///
    /// # Errors
    /// [`ModelError::Io`] if the file cannot be read (or is not UTF-8),
    /// [`ModelError::NotAFile`] for a FIFO, device or directory,
    /// [`ModelError::FileTooLarge`] past [`MAX_URDF_BYTES`], then everything
    /// [`Model::from_urdf_str_with_options`] reports.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        Self::from_urdf_file_with_options(path, &UrdfOptions::new())
    }

    /// Loads a URDF file with explicit options: a chain or a subtree
    /// (`UrdfOptions::new().with_base("b").with_tip("t")`), a floating base,
    /// what to do with mimic joints.
    ///
    /// # Errors
    /// As [`Model::from_urdf_file`].
    pub fn from_urdf_file_with_options(
        path: impl AsRef<Path>,
        options: &UrdfOptions,
    ) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text =
            crate::io::read_to_string_bounded(path, xml::MAX_BYTES).map_err(|e| match e {
                crate::io::ReadError::Io { path, source } => ModelError::Io { path, source },
                crate::io::ReadError::NotAFile { path, kind } => {
                    ModelError::NotAFile { path, kind }
                }
                crate::io::ReadError::TooLarge { path, max } => {
                    ModelError::FileTooLarge { path, max }
                }
            })?;
        Self::from_urdf_str_with_options(&text, options)
    }

    /// Loads the whole kinematic tree of URDF text on a fixed base.
    ///
    /// # Errors
    /// As [`Model::from_urdf_str_with_options`].
    pub fn from_urdf_str(xml: &str) -> Result<Self, ModelError> {
        Self::from_urdf_str_with_options(xml, &UrdfOptions::new())
    }

    /// Loads URDF text with explicit options.
    ///
    /// `<collision>` elements are read: their shapes and origins are kept
    /// for [`Model::collisions`] (a mesh as its file name and scale,
    /// [`CollisionGeometry::Mesh`](crate::model::CollisionGeometry::Mesh),
    /// loaded by [`collision_shapes`](crate::geometry::collision_shapes)).
    /// The first `<inertial>` of each link gives its mass and centre of mass
    /// ([`Model::inertial`], [`Model::total_mass`]; the inertia tensor is not
    /// read); a link without one is massless, and one that cannot be read
    /// (a negative or non-finite mass, no mass value) is skipped with
    /// [`ModelWarning::InertialSkipped`](crate::model::ModelWarning::InertialSkipped).
    /// Elements the model never reads (visual, material, texture, gazebo,
    /// transmission, unknown ones) are skipped;
    /// oddities that urdfdom and Pinocchio accept are loaded as they load them
    /// and listed in [`Model::warnings`].
    ///
    /// # Errors
    /// * reading: [`ModelError::Parse`] (malformed XML, with its line),
    ///   [`ModelError::InvalidElement`] (a missing attribute, a bad or
    ///   non-finite number: element and line named),
    ///   [`ModelError::TooDeep`], [`ModelError::TooLarge`],
    ///   [`ModelError::NoRobotElement`], [`ModelError::UnsupportedVersion`];
    /// * the tree: [`ModelError::EmptyRobot`], [`ModelError::DuplicateName`],
    ///   [`ModelError::UnknownLink`], [`ModelError::NotATree`],
    ///   [`ModelError::NoPath`];
    /// * joints: [`ModelError::MissingLimits`],
    ///   [`ModelError::UnsupportedJoint`], [`ModelError::Mimic`],
    ///   [`ModelError::NonFinite`] (a pose that overflows).
    pub fn from_urdf_str_with_options(
        xml: &str,
        options: &UrdfOptions,
    ) -> Result<Self, ModelError> {
        let raw = xml::read(xml)?;
        build::build(&raw, options)
    }

    /// Builds a model from a robot already parsed by urdf-rs (for example
    /// after `urdf_rs::utils::read_urdf_or_xacro`); feature `urdf-rs`, on by
    /// default. urdf-rs accepts
    /// non-finite numbers; they are refused here.
    ///
    /// # Errors
    /// As [`Model::from_urdf_str_with_options`], without the reading errors.
    #[cfg(feature = "urdf-rs")]
    pub fn from_urdf_robot(
        robot: &urdf_rs::Robot,
        options: &UrdfOptions,
    ) -> Result<Self, ModelError> {
        let raw = raw::RawRobot::from_urdf_rs(robot)?;
        build::build(&raw, options)
    }
}
