use std::path::PathBuf;

/// Errors of model loading and kinematic queries.
///
/// Load-time variants carry names and the valid alternatives; the variants a
/// per-tick query can return ([`ModelError::WrongLength`],
/// [`ModelError::NonFiniteJoint`], [`ModelError::NonFiniteResult`],
/// [`ModelError::InvalidFrameId`],
/// [`ModelError::ForeignFrameId`],
/// [`ModelError::OutputShape`], [`ModelError::Massless`]) do not allocate.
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
    /// The URDF path is not a regular file (a FIFO, a device such as
    /// `/dev/zero`, a directory, a socket): refused before it is opened, so
    /// loading never blocks.
    #[error("URDF `{}` is a {kind}, not a regular file", path.display())]
    NotAFile {
        /// The path that was given.
        path: PathBuf,
        /// What it is ("FIFO", "character device", "directory", ...).
        kind: &'static str,
    },
    /// A URDF file longer than the reader accepts; reading stopped at the
    /// cap, whatever size the file claims.
    #[error("URDF file `{}` is larger than the {max} bytes accepted", path.display())]
    FileTooLarge {
        /// The path that was given.
        path: PathBuf,
        /// The limit \[bytes\] ([`MAX_URDF_BYTES`](super::MAX_URDF_BYTES)).
        max: usize,
    },
    /// The text is not well-formed XML.
    #[error("malformed URDF{}: {message}", line_suffix(*line))]
    Parse {
        /// Line of the error (1-based), where the XML parser knows it.
        line: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// An element with a missing attribute or a bad value (a number that does
    /// not parse or is not finite, a vector of the wrong length, an unknown
    /// joint type, ...).
    #[error("{element}{}: {reason}", line_suffix(*line))]
    InvalidElement {
        /// The element, e.g. `<origin> of joint j1`.
        element: String,
        /// Its line (1-based), when read from text.
        line: Option<usize>,
        /// What is wrong.
        reason: String,
    },
    /// Elements nested deeper than the reader accepts.
    #[error("URDF nesting deeper than {max} elements at line {line}")]
    TooDeep {
        /// Line of the first element too deep.
        line: usize,
        /// The limit.
        max: usize,
    },
    /// A URDF text longer than the reader accepts.
    #[error("URDF of {bytes} bytes is larger than the {max} bytes accepted")]
    TooLarge {
        /// Size given \[bytes\].
        bytes: usize,
        /// The limit \[bytes\].
        max: usize,
    },
    /// The root element is not `<robot>` (or there is none).
    #[error("no <robot> element (the root element is `{found}`)")]
    NoRobotElement {
        /// The root element's name (empty if the text has none).
        found: String,
    },
    /// A `version` other than 1.0, 1.1 or 1.2.
    #[error("URDF version `{version}` is not supported (1.0, 1.1 and 1.2 are)")]
    UnsupportedVersion {
        /// The version as written.
        version: String,
    },
    /// A `<robot>` without links.
    #[error("the URDF has no links")]
    EmptyRobot,
    /// Two links or two joints with the same name.
    #[error("duplicate {kind} name `{name}`{} (first{})", line_suffix(*line), line_suffix(*first_line))]
    DuplicateName {
        /// "link" or "joint".
        kind: &'static str,
        /// The name.
        name: String,
        /// Line of the second element.
        line: Option<usize>,
        /// Line of the first.
        first_line: Option<usize>,
    },
    /// A link name that does not exist (as base, tip, or named by a joint).
    #[error("no link `{name}`; links are: {available}")]
    UnknownLink {
        /// The name that was asked for.
        name: String,
        /// The links of the URDF, comma separated.
        available: String,
    },
    /// A joint name that does not exist.
    #[error("no joint `{name}`; joints are: {available}")]
    UnknownJoint {
        /// The name that was asked for.
        name: String,
        /// The joints of the model, comma separated.
        available: String,
    },
    /// The base link is not an ancestor of the tip link.
    #[error("no kinematic path from base `{base}` to tip `{tip}`")]
    NoPath {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// The links do not form one tree (several roots, a cycle, a link with two
    /// parents).
    #[error("the URDF is not a tree: {reason}")]
    NotATree {
        /// What is wrong.
        reason: String,
    },
    /// A revolute or prismatic joint without `<limit>` (urdfdom refuses it
    /// too).
    #[error("joint `{joint}` has no <limit>; revolute and prismatic joints need one")]
    MissingLimits {
        /// Joint name.
        joint: String,
    },
    /// A joint whose lower limit is above its upper limit. The URDF reader
    /// no longer returns it: reversed limits load as the range they span
    /// with [`ModelWarning::ReversedLimits`](super::ModelWarning::ReversedLimits).
    #[error("joint `{joint}` has lower limit {lower} above upper limit {upper}")]
    InvalidLimits {
        /// Joint name.
        joint: String,
        /// Lower position limit.
        lower: f64,
        /// Upper position limit.
        upper: f64,
    },
    /// Joints whose velocity limit the URDF does not give, asked for by a
    /// constraint built from the model.
    #[error("no velocity limit for joints {joints}; give the values explicitly")]
    MissingVelocityLimits {
        /// The joints, comma separated.
        joints: String,
    },
    /// A joint type that this crate does not model.
    #[error("joint `{joint}` is of type {kind}, which is not supported")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// The URDF type.
        kind: &'static str,
    },
    /// A mimic relation that cannot be followed.
    #[error("joint `{joint}` mimics `{leader}`: {reason}")]
    Mimic {
        /// The follower.
        joint: String,
        /// The leader named.
        leader: String,
        /// What is wrong.
        reason: String,
    },
    /// A non-finite number in the model description.
    #[error("non-finite number in {context}")]
    NonFinite {
        /// Where it was found.
        context: String,
    },
    /// `integrate` or `difference` whose result does not fit in `f64` (a
    /// step or a distance that overflows): finite input, and no finite
    /// answer. Does not allocate.
    #[error("{operation}: entry {index} of the result overflows f64")]
    NonFiniteResult {
        /// `"integrate"` or `"difference"`.
        operation: &'static str,
        /// Index of the first non-finite entry of the result.
        index: usize,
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
    /// A [`FrameId`](super::FrameId) issued by another model (another load
    /// of a URDF, or a clone that attached other frames since).
    #[error("frame id {index} was issued by another model")]
    ForeignFrameId {
        /// The id's index.
        index: usize,
    },
    /// A configuration with a joint outside its position limits.
    #[error("joint `{joint}` is at {value}, outside its limits [{lower}, {upper}]")]
    OutsideLimits {
        /// The joint.
        joint: String,
        /// Its value \[rad\] or \[m\].
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A joint vector of the wrong length.
    #[error("vector has length {actual}, the model needs {expected}")]
    WrongLength {
        /// dof of the model.
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// A free-flyer quaternion in `q` whose norm is not 1 (within 1e-6).
    #[error("configuration entries {index}..{} are not a unit quaternion", index + 4)]
    NonUnitQuaternion {
        /// Index of the quaternion's first entry in `q`.
        index: usize,
    },
    /// A non-finite entry in a joint vector.
    #[error("joint vector entry {index} is not finite")]
    NonFiniteJoint {
        /// Index of the first non-finite entry.
        index: usize,
    },
    /// A centre of mass asked of a model whose total mass is zero (no link
    /// has a `<inertial>` with a positive mass): it has none. Does not
    /// allocate.
    #[error("the model has no mass (no link has a positive <inertial> mass): no centre of mass")]
    Massless,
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

fn line_suffix(line: Option<usize>) -> String {
    line.map(|l| format!(" at line {l}")).unwrap_or_default()
}

/// The allocation-free part of a [`ModelError`], as tasks, constraints and geometry
/// see it: per-tick errors carry it without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelErrorKind {
    /// A frame index out of the model's range.
    #[error("frame index {0} is not in the model")]
    InvalidFrameId(usize),
    /// A frame id issued by another model.
    #[error("frame id {0} was issued by another model")]
    ForeignFrameId(usize),
    /// A buffer of the wrong shape.
    #[error("buffer shape mismatch")]
    Shape,
    /// A centre of mass of a massless model ([`ModelError::Massless`]).
    #[error("the model has no mass: no centre of mass")]
    Massless,
    /// Any other model error.
    #[error("model error")]
    Other,
}

impl ModelError {
    /// The allocation-free kind of this error.
    pub fn kind(&self) -> ModelErrorKind {
        match *self {
            ModelError::InvalidFrameId { index, .. } => ModelErrorKind::InvalidFrameId(index),
            ModelError::ForeignFrameId { index } => ModelErrorKind::ForeignFrameId(index),
            ModelError::OutputShape { .. } => ModelErrorKind::Shape,
            ModelError::Massless => ModelErrorKind::Massless,
            _ => ModelErrorKind::Other,
        }
    }
}
