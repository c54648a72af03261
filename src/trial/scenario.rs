//! The scenario file: its JSON types, reading and validation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::model::ModelError;

/// Tolerance of the rotation checks: the rotation block `R` of a 4x4
/// transform must satisfy `||R^T R - I||_max <= ROTATION_TOLERANCE` and
/// `det R > 0` (so `det R = +1` to about that tolerance).
pub const ROTATION_TOLERANCE: f64 = 1e-6;
/// Shortest control period accepted, `control.dt` \[s\].
pub const MIN_DT_S: f64 = 1e-5;
/// Longest control period accepted, `control.dt` \[s\].
pub const MAX_DT_S: f64 = 1.0;
/// Longest run accepted, `control.t_max` and a run's duration \[s\].
pub const MAX_DURATION_S: f64 = 3600.0;
/// Largest image side accepted, `camera.width` and `camera.height` \[px\].
pub const MAX_IMAGE_SIZE_PX: f64 = 1e5;
/// Largest focal length accepted, `camera.fx` and `camera.fy` \[px\].
pub const MAX_FOCAL_PX: f64 = 1e6;
/// Smallest focal length accepted, `camera.fx` and `camera.fy` \[px\]: a
/// focal length below one pixel maps the whole half space in front of the
/// camera into about one pixel (5e-324 px was accepted).
pub const MIN_FOCAL_PX: f64 = 1.0;
/// Smallest image side accepted, `camera.width` and `camera.height` \[px\].
pub const MIN_IMAGE_SIZE_PX: f64 = 1.0;
/// Farthest the endoscope tip and the camera may sit from the flange, the
/// translations of `endoscope.T_flange_tip` and `camera.T_flange_camera`
/// \[m\] (surgical endoscopes are 0.3 to 0.5 m; a camera 1e6 m behind the
/// flange was accepted).
pub const MAX_TOOL_OFFSET_M: f64 = 2.0;
/// Shortest shaft accepted, the distance from the flange origin to the tip
/// (`endoscope.T_flange_tip`'s translation) \[m\]: the RCM task needs a
/// shaft line, which a zero-length shaft does not define.
pub const MIN_SHAFT_LENGTH_M: f64 = 0.01;
/// Farthest a point of the scene may be from the robot's base, `trocar.p`
/// and each of `markers` \[m\] (the VS050 reaches 0.5 m; a trocar at
/// 1e300 m was accepted and hung the plots).
pub const MAX_WORKSPACE_M: f64 = 10.0;
/// Largest scenario file accepted by [`Scenario::load`] \[bytes\] (16 MiB;
/// the paper's scenario is 9 kB, 100 000 markers about 3 MB).
pub const MAX_SCENARIO_BYTES: usize = 16 << 20;
/// Largest magnitude of an insertion-depth bound \[m\].
pub const MAX_INSERTION_M: f64 = 10.0;

/// A trial scenario, `data/paper_trial.json` (only the fields the trial
/// uses; the file's other fields are documentation and are ignored).
///
/// Units: m, rad, s, px. Positions are in the robot's base frame.
/// [`Scenario::load`] checks every value ([`Scenario::validate`]); the
/// checks that need the robot model (`q0`) run when the [`Rig`](super::Rig)
/// is built.
#[derive(Debug, Clone, Deserialize)]
pub struct Scenario {
    /// The robot's URDF file; a relative path is relative to
    /// [`Scenario::base_dir`].
    pub urdf: String,
    /// The model frame the endoscope is mounted on; it must be moved by at
    /// least one joint (not the base, nor fixed to it).
    pub flange_frame: String,
    /// Control period and run length.
    pub control: Control,
    /// The endoscope's tip.
    pub endoscope: Endoscope,
    /// The camera at the tip.
    pub camera: CameraSpec,
    /// The trocar (remote centre of motion).
    pub trocar: Trocar,
    /// Marker positions by name, base frame \[m\], each within
    /// [`MAX_WORKSPACE_M`] of the base.
    pub markers: BTreeMap<String, [f64; 3]>,
    /// Names of the markers to visit, in order; each in front of the
    /// camera at `q0` (checked by the [`Rig`](super::Rig)).
    pub targets: Vec<String>,
    /// A target is reached when its pixel lies closer than this to the
    /// principal point \[px\].
    pub reach_threshold_px: f64,
    /// Initial joint configuration \[rad\] (model joint order).
    pub q0: Vec<f64>,
    /// Task gains of the RCM and image levels.
    pub gains: Gains,
    /// Parameters of the two formulations.
    pub formulations: Formulations,
    /// The folder relative `urdf` paths resolve against: the scenario
    /// file's folder when read with [`Scenario::load`] (not part of the
    /// JSON).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// `control`: timing.
#[derive(Debug, Clone, Deserialize)]
pub struct Control {
    /// Control period, in `[MIN_DT_S, MAX_DT_S]` \[s\].
    pub dt: f64,
    /// Longest run, in `[dt, MAX_DURATION_S]` \[s\].
    pub t_max: f64,
}

/// `endoscope`: the rigid endoscope on the flange.
#[derive(Debug, Clone, Deserialize)]
pub struct Endoscope {
    /// `T_flange_tip`: the tip frame in the flange frame, a 4x4 homogeneous
    /// transform, row major (translation \[m\] in the last column: the
    /// shaft, from the flange origin to the tip, in
    /// `[MIN_SHAFT_LENGTH_M, MAX_TOOL_OFFSET_M]` long).
    #[serde(rename = "T_flange_tip")]
    pub flange_from_tip: [[f64; 4]; 4],
}

/// `camera`: a pinhole camera on the flange.
#[derive(Debug, Clone, Deserialize)]
pub struct CameraSpec {
    /// Image width, in `[MIN_IMAGE_SIZE_PX, MAX_IMAGE_SIZE_PX]` \[px\].
    pub width: f64,
    /// Image height, in `[MIN_IMAGE_SIZE_PX, MAX_IMAGE_SIZE_PX]` \[px\].
    pub height: f64,
    /// Horizontal focal length, in `[MIN_FOCAL_PX, MAX_FOCAL_PX]` \[px\].
    pub fx: f64,
    /// Vertical focal length, in `[MIN_FOCAL_PX, MAX_FOCAL_PX]` \[px\].
    pub fy: f64,
    /// Principal point, horizontal, in `[0, width]` \[px\].
    pub cx: f64,
    /// Principal point, vertical, in `[0, height]` \[px\].
    pub cy: f64,
    /// `T_flange_camera`: the optical frame (z = viewing direction, x =
    /// image right, y = image down) in the flange frame, a 4x4 homogeneous
    /// transform, row major (translation \[m\] in the last column, at most
    /// [`MAX_TOOL_OFFSET_M`] long).
    #[serde(rename = "T_flange_camera")]
    pub flange_from_camera: [[f64; 4]; 4],
}

/// `trocar`: the incision point.
#[derive(Debug, Clone, Deserialize)]
pub struct Trocar {
    /// Position, base frame \[m\], within [`MAX_WORKSPACE_M`] of the base.
    pub p: [f64; 3],
}

/// `gains`: task gains, each in `[0, 1/dt]` \[1/s\].
#[derive(Debug, Clone, Deserialize)]
pub struct Gains {
    /// RCM task gain (level 1) \[1/s\].
    pub rcm: f64,
    /// Image-point task gain (level 2) \[1/s\].
    pub visual: f64,
}

/// `formulations`: parameters of the paper and robust hierarchies.
#[derive(Debug, Clone, Deserialize)]
pub struct Formulations {
    /// `formulations.paper`.
    pub paper: PaperSpec,
    /// `formulations.robust`.
    pub robust: RobustSpec,
}

/// `formulations.paper`.
#[derive(Debug, Clone, Deserialize)]
pub struct PaperSpec {
    /// Relative Tikhonov damping of every level (both formulations), in
    /// `[0, 1]` (dimensionless: `mu_k = reg * ||A_k||_F^2`).
    pub reg: f64,
}

/// `formulations.robust`.
#[derive(Debug, Clone, Deserialize)]
pub struct RobustSpec {
    /// `formulations.robust.level1`.
    pub level1: RobustLevel1,
    /// `formulations.robust.level3`.
    pub level3: RobustLevel3,
}

/// `formulations.robust.level1`.
#[derive(Debug, Clone, Deserialize)]
pub struct RobustLevel1 {
    /// Insertion-depth bounds; the first entry is used (at least one).
    pub constraints: Vec<DepthBounds>,
}

/// Insertion-depth bounds: the tip's distance past the trocar along the
/// shaft \[m\].
#[derive(Debug, Clone, Deserialize)]
pub struct DepthBounds {
    /// Lower bound, in `[-MAX_INSERTION_M, MAX_INSERTION_M]` \[m\].
    pub min_m: f64,
    /// Upper bound, in `(min_m, MAX_INSERTION_M]` \[m\].
    pub max_m: f64,
}

/// `formulations.robust.level3`.
#[derive(Debug, Clone, Deserialize)]
pub struct RobustLevel3 {
    /// The posture task; the first entry's gain is used (1 \[1/s\] when
    /// empty).
    pub tasks: Vec<GainSpec>,
}

/// A task's gain.
#[derive(Debug, Clone, Deserialize)]
pub struct GainSpec {
    /// Gain, in `[0, 1/dt]` \[1/s\].
    pub gain: f64,
}

/// A scenario that cannot be read or that holds an invalid value. Each
/// value error names its JSON field ([`ScenarioError::field`]), e.g.
/// `endoscope.T_flange_tip` or `control.dt`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario `{}`", path.display())]
    Read {
        /// The path given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The scenario path is not a regular file (a FIFO, a device such as
    /// `/dev/zero`, a directory): refused before it is opened, so loading
    /// never blocks.
    #[error("scenario `{}` is a {kind}, not a regular file", path.display())]
    NotAFile {
        /// The path given.
        path: PathBuf,
        /// What it is ("FIFO", "character device", "directory", ...).
        kind: &'static str,
    },
    /// A scenario file longer than [`MAX_SCENARIO_BYTES`]; reading stopped
    /// at the cap, whatever size the file claims.
    #[error("scenario `{}` is larger than the {max} bytes accepted", path.display())]
    TooLarge {
        /// The path given.
        path: PathBuf,
        /// The cap \[bytes\].
        max: usize,
    },
    /// The text is not JSON or not a scenario (a missing field, a wrong
    /// type, a number outside the range of `f64`).
    #[error("scenario{} line {line} column {column}: {message}", origin(path))]
    Json {
        /// The file, when read from one.
        path: Option<PathBuf>,
        /// Line of the error (1-based).
        line: usize,
        /// Column of the error (1-based).
        column: usize,
        /// The JSON reader's message (it names a missing or mistyped field).
        message: String,
    },
    /// A number outside its range, or not finite.
    #[error(
        "`{field}` = {value:?} is outside {}{min:?}, {max:?}] {unit}",
        if *min_open { "(" } else { "[" }
    )]
    OutOfRange {
        /// The JSON field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Whether `min` itself is refused (`value > min` is required).
        min_open: bool,
        /// Upper bound (accepted).
        max: f64,
        /// Unit of the value and bounds.
        unit: &'static str,
    },
    /// An array entry that is not finite.
    #[error("`{field}[{index}]` is not finite")]
    NotFinite {
        /// The JSON field.
        field: &'static str,
        /// The entry (row-major for a 4x4 matrix).
        index: usize,
    },
    /// A marker position that is not finite.
    #[error("`markers.{name}` is not finite")]
    MarkerNotFinite {
        /// The marker.
        name: String,
    },
    /// A marker farther than [`MAX_WORKSPACE_M`] from the base.
    #[error("`markers.{name}` is {distance_m:e} m from the base, more than {max_m} m")]
    MarkerOutOfRange {
        /// The marker.
        name: String,
        /// Its distance from the base \[m\].
        distance_m: f64,
        /// [`MAX_WORKSPACE_M`] \[m\].
        max_m: f64,
    },
    /// A length outside its range: a point too far from the base, a tool
    /// offset too long, a shaft too short.
    #[error("`{field}`: {what} is {value_m:e} m, outside [{min_m}, {max_m}] m")]
    Length {
        /// The JSON field.
        field: &'static str,
        /// What the length is, e.g. "the distance from the base".
        what: &'static str,
        /// The length given \[m\].
        value_m: f64,
        /// Shortest accepted \[m\].
        min_m: f64,
        /// Longest accepted \[m\].
        max_m: f64,
    },
    /// A target marker behind the camera (or in its plane) at `q0`: the
    /// image task cannot start on it.
    #[error(
        "`targets[{index}]`: marker `{name}` is behind the camera at q0 (depth {depth_m:e} m, must be > 0)"
    )]
    TargetBehindCamera {
        /// The entry of `targets`.
        index: usize,
        /// The marker.
        name: String,
        /// Its depth along the camera's viewing axis at `q0` \[m\].
        depth_m: f64,
    },
    /// `flange_frame` is not moved by any joint (the base, or a frame fixed
    /// to it): the endoscope could not move.
    #[error("`flange_frame`: frame `{frame}` is not moved by any joint (the base or fixed to it)")]
    FlangeNotMoved {
        /// The frame named.
        frame: String,
    },
    /// The rotation block of a 4x4 transform is not a proper rotation
    /// (zero, scaled, sheared or mirrored).
    #[error(
        "`{field}`: the rotation block is not a proper rotation \
         (||R^T R - I||_max = {orthonormality_error:e}, det R = {det}; \
         need ||R^T R - I||_max <= {ROTATION_TOLERANCE:e} and det R = +1)"
    )]
    NotARotation {
        /// The JSON field.
        field: &'static str,
        /// `||R^T R - I||_max`.
        orthonormality_error: f64,
        /// `det R`.
        det: f64,
    },
    /// The last row of a 4x4 transform is not `[0, 0, 0, 1]`.
    #[error("`{field}`: the last row is {row:?}, must be [0, 0, 0, 1]")]
    LastRow {
        /// The JSON field.
        field: &'static str,
        /// The row given.
        row: [f64; 4],
    },
    /// A list that needs at least one entry is empty.
    #[error("`{field}` is empty")]
    Empty {
        /// The JSON field.
        field: &'static str,
    },
    /// A marker name that is not in `markers`.
    #[error("`{field}{}`: no marker `{name}` (markers are: {available})", index_suffix(*index))]
    UnknownMarker {
        /// The JSON field (`targets`, or `markers` for a lookup by name).
        field: &'static str,
        /// The entry of `targets`.
        index: Option<usize>,
        /// The name given.
        name: String,
        /// The markers that exist.
        available: String,
    },
    /// A vector of the wrong length.
    #[error("`{field}` has {actual} entries, the model has {expected} joints")]
    WrongLength {
        /// The JSON field.
        field: &'static str,
        /// The model's joint count.
        expected: usize,
        /// Entries given.
        actual: usize,
    },
    /// An initial joint value outside the model's joint limits.
    #[error(
        "`q0[{index}]` = {value} is outside the limits [{lower}, {upper}] of joint `{joint}` [rad or m]"
    )]
    OutsideJointLimits {
        /// The joint (model order).
        index: usize,
        /// Its name.
        joint: String,
        /// The value given \[rad\] or \[m\].
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// The model does not have the six joints the trial's trace records.
    #[error("`urdf`: the trial needs a {expected}-joint arm, the model has {actual} joints")]
    JointCount {
        /// Joints required.
        expected: usize,
        /// Joints of the model.
        actual: usize,
    },
    /// The model refused a field: the URDF cannot be loaded, no frame
    /// `flange_frame`, a tool frame that cannot be attached.
    #[error("scenario field `{field}`")]
    Model {
        /// The JSON field.
        field: &'static str,
        /// The model's error.
        #[source]
        source: ModelError,
    },
}

fn origin(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map_or_else(String::new, |p| format!(" `{}`", p.display()))
}

/// serde_json's message without its " at line L column C" suffix (the
/// variant has the position).
fn json_message(e: &serde_json::Error) -> String {
    let text = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    text.strip_suffix(&suffix).unwrap_or(&text).to_owned()
}

fn index_suffix(index: Option<usize>) -> String {
    index.map_or_else(String::new, |i| format!("[{i}]"))
}

impl ScenarioError {
    /// The JSON field the error is about (`None` for a file that cannot be
    /// read or parsed, whose message names the field where it can).
    pub fn field(&self) -> Option<&'static str> {
        match self {
            ScenarioError::Read { .. }
            | ScenarioError::NotAFile { .. }
            | ScenarioError::TooLarge { .. }
            | ScenarioError::Json { .. } => None,
            ScenarioError::OutOfRange { field, .. }
            | ScenarioError::NotFinite { field, .. }
            | ScenarioError::NotARotation { field, .. }
            | ScenarioError::LastRow { field, .. }
            | ScenarioError::Empty { field }
            | ScenarioError::UnknownMarker { field, .. }
            | ScenarioError::WrongLength { field, .. }
            | ScenarioError::Model { field, .. } => Some(field),
            ScenarioError::Length { field, .. } => Some(field),
            ScenarioError::MarkerNotFinite { .. } | ScenarioError::MarkerOutOfRange { .. } => {
                Some("markers")
            }
            ScenarioError::TargetBehindCamera { .. } => Some("targets"),
            ScenarioError::FlangeNotMoved { .. } => Some("flange_frame"),
            ScenarioError::OutsideJointLimits { .. } => Some("q0"),
            ScenarioError::JointCount { .. } => Some("urdf"),
        }
    }
}

/// `|p|` \[m\] without overflow for finite entries (so the message of a
/// point 1e300 m away says 1e300, not `inf`).
fn length(p: &[f64; 3]) -> f64 {
    let v = Vector3::from(*p);
    let m = v.amax();
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * (v / m).norm()
}

/// `min <= value <= max` \[m\], as [`ScenarioError::Length`]; false for NaN.
fn check_length(
    field: &'static str,
    what: &'static str,
    value_m: f64,
    min_m: f64,
    max_m: f64,
) -> Result<(), ScenarioError> {
    if value_m >= min_m && value_m <= max_m {
        Ok(())
    } else {
        Err(ScenarioError::Length {
            field,
            what,
            value_m,
            min_m,
            max_m,
        })
    }
}

/// `min <= value <= max` (`min < value` when `min_open`); false for NaN.
fn check_range(
    field: &'static str,
    value: f64,
    (min, min_open): (f64, bool),
    max: f64,
    unit: &'static str,
) -> Result<(), ScenarioError> {
    let above = if min_open { value > min } else { value >= min };
    if above && value <= max {
        Ok(())
    } else {
        Err(ScenarioError::OutOfRange {
            field,
            value,
            min,
            min_open,
            max,
            unit,
        })
    }
}

const CLOSED: bool = false;
const OPEN: bool = true;

fn check_finite(field: &'static str, values: &[f64]) -> Result<(), ScenarioError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ScenarioError::NotFinite { field, index }),
        None => Ok(()),
    }
}

/// A validated 4x4 homogeneous transform as an isometry. The rotation is
/// converted without iterating (a matrix that is not a rotation is refused
/// before), so no input can make this loop.
fn isometry(field: &'static str, m: &[[f64; 4]; 4]) -> Result<Isometry3<f64>, ScenarioError> {
    check_finite(field, m.as_flattened())?;
    if m[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(ScenarioError::LastRow { field, row: m[3] });
    }
    let r = Matrix3::from_fn(|i, j| m[i][j]);
    let orthonormality_error = (r.transpose() * r - Matrix3::identity()).amax();
    let det = r.determinant();
    if !(orthonormality_error <= ROTATION_TOLERANCE && det > 0.0) {
        return Err(ScenarioError::NotARotation {
            field,
            orthonormality_error,
            det,
        });
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    // Within the tolerance the quaternion is unit to ~1e-6: make it exact.
    let rotation = UnitQuaternion::new_normalize(q.into_inner());
    Ok(Isometry3::from_parts(
        Translation3::new(m[0][3], m[1][3], m[2][3]),
        rotation,
    ))
}

impl Scenario {
    /// Reads and validates a scenario file; a relative `urdf` resolves
    /// against the file's folder. The file is read through
    /// [`crate::io::read_to_string_bounded`]: at most [`MAX_SCENARIO_BYTES`],
    /// and a FIFO or device is refused before it is opened.
    ///
    /// # Errors
    /// [`ScenarioError::Read`], [`ScenarioError::NotAFile`],
    /// [`ScenarioError::TooLarge`], [`ScenarioError::Json`], or the first
    /// invalid value ([`Scenario::validate`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text =
            crate::io::read_to_string_bounded(path, MAX_SCENARIO_BYTES).map_err(|e| match e {
                crate::io::ReadError::Io { path, source } => ScenarioError::Read { path, source },
                crate::io::ReadError::NotAFile { path, kind } => {
                    ScenarioError::NotAFile { path, kind }
                }
                crate::io::ReadError::TooLarge { path, max } => {
                    ScenarioError::TooLarge { path, max }
                }
            })?;
        let dir = path.parent().unwrap_or(Path::new(""));
        Self::parse(&text, dir, Some(path))
    }

    /// Parses and validates a scenario from JSON text; a relative `urdf`
    /// resolves against `base_dir`.
    ///
    /// # Errors
    /// As [`Scenario::load`], without [`ScenarioError::Read`].
    pub fn from_json(text: &str, base_dir: impl Into<PathBuf>) -> Result<Self, ScenarioError> {
        Self::parse(text, &base_dir.into(), None)
    }

    fn parse(text: &str, dir: &Path, path: Option<&Path>) -> Result<Self, ScenarioError> {
        let mut scenario: Scenario =
            serde_json::from_str(text).map_err(|e| ScenarioError::Json {
                path: path.map(Path::to_owned),
                line: e.line(),
                column: e.column(),
                message: json_message(&e),
            })?;
        scenario.base_dir = dir.to_owned();
        scenario.validate()?;
        Ok(scenario)
    }

    /// Checks every value the trial uses, in file order, and returns the
    /// first that is invalid:
    ///
    /// - `control.dt` in `[MIN_DT_S, MAX_DT_S]`, `control.t_max` in
    ///   `[dt, MAX_DURATION_S]` \[s\];
    /// - `endoscope.T_flange_tip`, `camera.T_flange_camera`: finite, last
    ///   row `[0, 0, 0, 1]`, rotation block a proper rotation
    ///   ([`ROTATION_TOLERANCE`]); the shaft (the tip's translation) in
    ///   `[MIN_SHAFT_LENGTH_M, MAX_TOOL_OFFSET_M]`, the camera's translation
    ///   at most [`MAX_TOOL_OFFSET_M`] \[m\];
    /// - `camera`: `width`, `height` in `[MIN_IMAGE_SIZE_PX,
    ///   MAX_IMAGE_SIZE_PX]`, `fx`, `fy` in `[MIN_FOCAL_PX, MAX_FOCAL_PX]`,
    ///   `cx` in `[0, width]`, `cy` in `[0, height]` \[px\];
    /// - `trocar.p`, `markers`: finite and within [`MAX_WORKSPACE_M`] of the
    ///   base \[m\]; `q0`: finite; `targets`: not empty, each a marker;
    /// - `reach_threshold_px` in `(0, image diagonal]` \[px\];
    /// - `gains.rcm`, `gains.visual`, the posture gain in `[0, 1/dt]`
    ///   \[1/s\]; `formulations.paper.reg` in `[0, 1]`;
    /// - the insertion bounds: at least one, `min_m` in
    ///   `[-MAX_INSERTION_M, MAX_INSERTION_M]`, `max_m` in
    ///   `(min_m, MAX_INSERTION_M]` \[m\].
    ///
    /// `q0`'s length and joint limits, `flange_frame` (moved by a joint)
    /// and the targets (in front of the camera at `q0`) need the model: the
    /// [`Rig`](super::Rig) checks them.
    ///
    /// # Errors
    /// A [`ScenarioError`] naming the field.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let dt = self.control.dt;
        check_range("control.dt", dt, (MIN_DT_S, CLOSED), MAX_DT_S, "s")?;
        let t_max = self.control.t_max;
        check_range("control.t_max", t_max, (dt, CLOSED), MAX_DURATION_S, "s")?;
        let tip = self.flange_from_tip()?;
        check_length(
            "endoscope.T_flange_tip",
            "the shaft length (flange origin to tip)",
            tip.translation.vector.norm(),
            MIN_SHAFT_LENGTH_M,
            MAX_TOOL_OFFSET_M,
        )?;
        let c = &self.camera;
        check_range(
            "camera.width",
            c.width,
            (MIN_IMAGE_SIZE_PX, CLOSED),
            MAX_IMAGE_SIZE_PX,
            "px",
        )?;
        check_range(
            "camera.height",
            c.height,
            (MIN_IMAGE_SIZE_PX, CLOSED),
            MAX_IMAGE_SIZE_PX,
            "px",
        )?;
        check_range(
            "camera.fx",
            c.fx,
            (MIN_FOCAL_PX, CLOSED),
            MAX_FOCAL_PX,
            "px",
        )?;
        check_range(
            "camera.fy",
            c.fy,
            (MIN_FOCAL_PX, CLOSED),
            MAX_FOCAL_PX,
            "px",
        )?;
        check_range("camera.cx", c.cx, (0.0, CLOSED), c.width, "px")?;
        check_range("camera.cy", c.cy, (0.0, CLOSED), c.height, "px")?;
        let camera = self.flange_from_camera()?;
        check_length(
            "camera.T_flange_camera",
            "the camera's distance from the flange origin",
            camera.translation.vector.norm(),
            0.0,
            MAX_TOOL_OFFSET_M,
        )?;
        check_finite("trocar.p", &self.trocar.p)?;
        check_length(
            "trocar.p",
            "the distance from the base",
            length(&self.trocar.p),
            0.0,
            MAX_WORKSPACE_M,
        )?;
        if let Some((name, _)) = self
            .markers
            .iter()
            .find(|(_, p)| !p.iter().all(|v| v.is_finite()))
        {
            return Err(ScenarioError::MarkerNotFinite { name: name.clone() });
        }
        for (name, p) in &self.markers {
            let distance_m = length(p);
            if distance_m.is_nan() || distance_m > MAX_WORKSPACE_M {
                return Err(ScenarioError::MarkerOutOfRange {
                    name: name.clone(),
                    distance_m,
                    max_m: MAX_WORKSPACE_M,
                });
            }
        }
        if self.targets.is_empty() {
            return Err(ScenarioError::Empty { field: "targets" });
        }
        for (index, name) in self.targets.iter().enumerate() {
            if !self.markers.contains_key(name) {
                return Err(self.unknown_marker("targets", Some(index), name));
            }
        }
        let diagonal = c.width.hypot(c.height);
        check_range(
            "reach_threshold_px",
            self.reach_threshold_px,
            (0.0, OPEN),
            diagonal,
            "px",
        )?;
        check_finite("q0", &self.q0)?;
        let max_gain = 1.0 / dt;
        check_range("gains.rcm", self.gains.rcm, (0.0, CLOSED), max_gain, "1/s")?;
        check_range(
            "gains.visual",
            self.gains.visual,
            (0.0, CLOSED),
            max_gain,
            "1/s",
        )?;
        let f = &self.formulations;
        check_range(
            "formulations.paper.reg",
            f.paper.reg,
            (0.0, CLOSED),
            1.0,
            "",
        )?;
        let bounds = self.depth_bounds()?;
        check_range(
            "formulations.robust.level1.constraints[0].min_m",
            bounds.min_m,
            (-MAX_INSERTION_M, CLOSED),
            MAX_INSERTION_M,
            "m",
        )?;
        check_range(
            "formulations.robust.level1.constraints[0].max_m",
            bounds.max_m,
            (bounds.min_m, OPEN),
            MAX_INSERTION_M,
            "m",
        )?;
        check_range(
            "formulations.robust.level3.tasks[0].gain",
            self.posture_gain(),
            (0.0, CLOSED),
            max_gain,
            "1/s",
        )?;
        Ok(())
    }

    fn unknown_marker(
        &self,
        field: &'static str,
        index: Option<usize>,
        name: &str,
    ) -> ScenarioError {
        ScenarioError::UnknownMarker {
            field,
            index,
            name: name.to_owned(),
            available: self
                .markers
                .keys()
                .map(String::as_str)
                .collect::<Vec<_>>()
                .join(", "),
        }
    }

    /// The URDF file: `urdf`, relative to [`Scenario::base_dir`] unless
    /// absolute.
    pub fn urdf_path(&self) -> PathBuf {
        self.base_dir.join(&self.urdf)
    }

    /// Marker position by name, base frame \[m\].
    ///
    /// # Errors
    /// [`ScenarioError::UnknownMarker`] (listing the markers).
    pub fn marker(&self, name: &str) -> Result<Vector3<f64>, ScenarioError> {
        self.markers
            .get(name)
            .map(|p| Vector3::from(*p))
            .ok_or_else(|| self.unknown_marker("markers", None, name))
    }

    /// `endoscope.T_flange_tip` as an isometry: the tip frame in the
    /// flange frame (translation \[m\]).
    ///
    /// # Errors
    /// [`ScenarioError::NotFinite`], [`ScenarioError::LastRow`] or
    /// [`ScenarioError::NotARotation`].
    pub fn flange_from_tip(&self) -> Result<Isometry3<f64>, ScenarioError> {
        isometry("endoscope.T_flange_tip", &self.endoscope.flange_from_tip)
    }

    /// `camera.T_flange_camera` as an isometry: the optical frame in the
    /// flange frame (translation \[m\]).
    ///
    /// # Errors
    /// As [`Scenario::flange_from_tip`].
    pub fn flange_from_camera(&self) -> Result<Isometry3<f64>, ScenarioError> {
        isometry("camera.T_flange_camera", &self.camera.flange_from_camera)
    }

    /// The robust formulation's insertion-depth bounds (the first entry).
    ///
    /// # Errors
    /// [`ScenarioError::Empty`] when there is none.
    pub fn depth_bounds(&self) -> Result<&DepthBounds, ScenarioError> {
        self.formulations
            .robust
            .level1
            .constraints
            .first()
            .ok_or(ScenarioError::Empty {
                field: "formulations.robust.level1.constraints",
            })
    }

    /// The robust formulation's posture gain (the first level-3 task; 1
    /// when there is none) \[1/s\].
    pub fn posture_gain(&self) -> f64 {
        self.formulations
            .robust
            .level3
            .tasks
            .first()
            .map_or(1.0, |t| t.gain)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_rotation(r: Matrix3<f64>) -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().take(3).enumerate() {
            for (j, v) in row.iter_mut().take(3).enumerate() {
                *v = r[(i, j)];
            }
        }
        m[2][3] = 0.3;
        m[3] = [0.0, 0.0, 0.0, 1.0];
        m
    }

    /// The identity gives exactly the identity (what the iterative
    /// `Rotation3::from_matrix` used before gave), so the committed
    /// scenario's tool frames are unchanged to the bit.
    #[test]
    fn the_identity_converts_exactly() {
        let iso = isometry("t", &with_rotation(Matrix3::identity())).unwrap();
        assert_eq!(iso.rotation, UnitQuaternion::identity());
        assert_eq!(iso.translation.vector, Vector3::new(0.0, 0.0, 0.3));
    }

    /// A general rotation converts to the same rotation the iterative
    /// method finds, to rounding.
    #[test]
    fn a_rotation_converts_to_itself() {
        let q = UnitQuaternion::from_euler_angles(0.3, -1.2, 2.9);
        let r = *q.to_rotation_matrix().matrix();
        let iso = isometry("t", &with_rotation(r)).unwrap();
        assert!(iso.rotation.angle_to(&q) < 1e-14);
        let iterative = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
        assert!(iso.rotation.angle_to(&iterative) < 1e-14);
    }
}
