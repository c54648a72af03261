use std::path::PathBuf;

/// Errors of model loading and kinematic queries.
///
/// Load-time variants carry names and the valid alternatives; the variants a
/// per-tick query can return ([`ModelError::WrongLength`],
/// [`ModelError::NonFiniteJoint`], [`ModelError::InvalidFrameId`],
/// [`ModelError::OutputShape`]) do not allocate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file `{path}`")]
    Io {
        /// The path that was given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not well-formed URDF XML.
    #[error("malformed URDF: {message}")]
    Parse {
        /// The parser's message.
        message: String,
    },
    /// A link name given as base or tip does not exist.
    #[error("no link `{name}`; links are: {available}")]
    UnknownLink {
        /// The name that was asked for.
        name: String,
        /// The links of the URDF, comma separated.
        available: String,
    },
    /// No tip was given and the URDF has more than one leaf link.
    #[error("the URDF is a tree with several leaves ({leaves}); choose a tip link")]
    AmbiguousTip {
        /// The leaf links, comma separated.
        leaves: String,
    },
    /// The base link is not an ancestor of the tip link.
    #[error("no kinematic path from base `{base}` to tip `{tip}`")]
    NoPath {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// The URDF has no root link or has a cycle.
    #[error("the URDF is not a tree: {reason}")]
    NotATree {
        /// What is wrong.
        reason: String,
    },
    /// A revolute or prismatic joint has no usable `<limit>` (urdf-rs reads a
    /// missing element as lower = upper = velocity = 0).
    #[error(
        "joint `{joint}` has no <limit> (or limits 0/0/0); revolute and prismatic joints need lower, upper and velocity"
    )]
    MissingLimits {
        /// Joint name.
        joint: String,
    },
    /// A joint's limits are inconsistent (lower > upper, or velocity <= 0).
    #[error(
        "joint `{joint}` has invalid limits: lower {lower}, upper {upper}, velocity {velocity}"
    )]
    InvalidLimits {
        /// Joint name.
        joint: String,
        /// Lower position limit.
        lower: f64,
        /// Upper position limit.
        upper: f64,
        /// Velocity limit.
        velocity: f64,
    },
    /// A joint axis is zero or not finite.
    #[error("joint `{joint}` has a zero or non-finite axis {axis:?}")]
    InvalidAxis {
        /// Joint name.
        joint: String,
        /// The axis as written.
        axis: [f64; 3],
    },
    /// A joint type on the chain that this crate does not model.
    #[error("joint `{joint}` is of type {kind}, which is not supported on a chain")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// The URDF type.
        kind: &'static str,
    },
    /// A non-finite number in the model description.
    #[error("non-finite number in {context}")]
    NonFinite {
        /// Where it was found.
        context: String,
    },
    /// A frame name that does not exist.
    #[error("no frame `{name}`; frames are: {available}")]
    UnknownFrame {
        /// The name asked for.
        name: String,
        /// The frames of the model, comma separated.
        available: String,
    },
    /// A frame name that is already taken.
    #[error("a frame named `{name}` already exists")]
    DuplicateFrame {
        /// The name.
        name: String,
    },
    /// A [`FrameId`](super::FrameId) that does not belong to this model.
    #[error("frame index {index} is out of range (the model has {count} frames)")]
    InvalidFrameId {
        /// The index.
        index: usize,
        /// Number of frames in the model.
        count: usize,
    },
    /// A joint vector of the wrong length.
    #[error("joint vector has length {actual}, the model has {expected} joints")]
    WrongLength {
        /// dof of the model.
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// A non-finite entry in a joint vector.
    #[error("joint vector entry {index} is not finite")]
    NonFiniteJoint {
        /// Index of the first non-finite entry.
        index: usize,
    },
    /// An output buffer of the wrong shape.
    #[error("output has shape {rows}x{cols}, expected {expected_rows}x{expected_cols}")]
    OutputShape {
        /// Rows expected.
        expected_rows: usize,
        /// Columns expected.
        expected_cols: usize,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
}
