//! A tolerant, streaming reader of the kinematic part of URDF text.
//!
//! urdf-rs deserialises every element strictly (a `<texture/>` without a file
//! name, two `<material>`s in a visual or an undeclared namespace prefix in a
//! `<gazebo>` block refuse the whole file) and its reader recurses once per
//! nesting level (a deep file aborts the process). urdfdom, which ROS and
//! Pinocchio use, reads only the elements it knows and ignores the rest. This
//! reader does the same on quick-xml's pull parser, which does not recurse:
//!
//! * under `<robot>` only `<link name>` and `<joint>` are read; under a joint
//!   only `<origin>`, `<parent>`, `<child>`, `<axis>`, `<limit>` and
//!   `<mimic>`; under a link only `<collision>` (its `<origin>` and the
//!   shape in its `<geometry>`; a collision that cannot be read is skipped
//!   with a warning, since kinematics does not need it) and the first
//!   `<inertial>` (its `<origin>` and `<mass>`; the `<inertia>` tensor is
//!   not read; one that cannot be read is skipped with a warning and its
//!   link counts as massless). Everything else (visual, material, gazebo,
//!   transmission, unknown or namespaced elements) is skipped unread;
//! * a repeated element keeps its first copy (urdfdom), with a warning;
//! * defaults follow the URDF specification and urdfdom (see
//!   [`RawJoint`]);
//! * numbers are strict: every token must parse and be finite, and a vector
//!   has exactly its number of entries (urdfdom refuses "1 abc 2 3", "nan"
//!   and "inf"; urdf-rs accepts them);
//! * nesting deeper than [`MAX_DEPTH`] and text longer than [`MAX_BYTES`] are
//!   refused before anything is built.
//!
//! Every error names the element and its line.

use nalgebra::{Quaternion, UnitQuaternion};
use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use super::raw::{
    RawCollision, RawJoint, RawJointType, RawLimit, RawLink, RawMimic, RawRobot,
    origin_from_xyz_rpy,
};
use crate::model::{CollisionGeometry, Inertial};
use crate::model::{ModelError, ModelWarning};

/// Deepest element nesting accepted. tinyxml2, which urdfdom uses, refuses
/// 500 levels; a URDF needs 5.
pub const MAX_DEPTH: usize = 256;

/// Longest URDF text accepted \[bytes\] (a 5000-link chain is about 2 MB).
pub const MAX_BYTES: usize = 256 << 20;

/// Line numbers from byte offsets, counted incrementally (offsets mostly
/// grow, so the whole text is scanned about once).
struct Lines<'a> {
    text: &'a [u8],
    offset: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            text: text.as_bytes(),
            offset: 0,
            line: 1,
        }
    }

    /// Line (1-based) of the first non-blank byte at or after `offset`.
    fn at(&mut self, offset: usize) -> usize {
        let mut offset = offset.min(self.text.len());
        while offset < self.text.len() && self.text[offset].is_ascii_whitespace() {
            offset += 1;
        }
        if offset < self.offset {
            self.offset = 0;
            self.line = 1;
        }
        self.line += self.text[self.offset..offset]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        self.offset = offset;
        self.line
    }
}

/// A joint while its children are read.
struct JointDraft {
    name: String,
    line: usize,
    kind: RawJointType,
    parent: Option<String>,
    child: Option<String>,
    origin: Option<nalgebra::Isometry3<f64>>,
    axis: Option<[f64; 3]>,
    limit: Option<RawLimit>,
    mimic: Option<RawMimic>,
}

/// One element's attributes, decoded.
struct Attributes {
    element: String,
    line: usize,
    pairs: Vec<(String, String)>,
}

impl Attributes {
    fn get(&self, key: &str) -> Option<&str> {
        self.pairs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    fn error(&self, reason: impl Into<String>) -> ModelError {
        ModelError::InvalidElement {
            element: self.element.clone(),
            line: Some(self.line),
            reason: reason.into(),
        }
    }

    fn required(&self, key: &str) -> Result<&str, ModelError> {
        self.get(key)
            .ok_or_else(|| self.error(format!("missing attribute `{key}`")))
    }

    /// `key` as exactly `N` finite numbers, or `None` if absent.
    fn numbers<const N: usize>(&self, key: &str) -> Result<Option<[f64; N]>, ModelError> {
        let Some(text) = self.get(key) else {
            return Ok(None);
        };
        let mut out = [0.0; N];
        let mut count = 0;
        for token in text.split_ascii_whitespace() {
            let value: f64 = token
                .parse()
                .map_err(|_| self.error(format!("`{key}`: `{token}` is not a number")))?;
            if !value.is_finite() {
                return Err(self.error(format!("`{key}`: `{token}` is not finite")));
            }
            if count < N {
                out[count] = value;
            }
            count += 1;
        }
        if count != N {
            return Err(self.error(format!(
                "`{key}` has {count} numbers, expected {N}: `{text}`"
            )));
        }
        Ok(Some(out))
    }

    fn number(&self, key: &str) -> Result<Option<f64>, ModelError> {
        Ok(self.numbers::<1>(key)?.map(|[v]| v))
    }
}

/// URDF version as (major, minor); absent means 1.0.
fn version(attrs: &Attributes) -> Result<(u32, u32), ModelError> {
    let Some(text) = attrs.get("version") else {
        return Ok((1, 0));
    };
    let parsed = text
        .split_once('.')
        .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)));
    match parsed {
        Some((1, minor)) if minor <= 2 => Ok((1, minor)),
        _ => Err(ModelError::UnsupportedVersion {
            version: text.to_owned(),
        }),
    }
}

/// Reads the kinematic tree of a URDF text.
pub(crate) fn read(xml: &str) -> Result<RawRobot, ModelError> {
    if xml.len() > MAX_BYTES {
        return Err(ModelError::TooLarge {
            bytes: xml.len(),
            max: MAX_BYTES,
        });
    }
    let mut lines = Lines::new(xml);
    let mut reader = Reader::from_str(xml);
    reader.config_mut().trim_text(true);

    let mut robot = RawRobot::default();
    let mut version = (1, 0);
    let mut seen_robot = false;
    let mut depth = 0usize;
    // Elements at depths > skip_above are ignored.
    let mut skip_above = usize::MAX;
    let mut joint: Option<JointDraft> = None;
    let mut open = OpenLink::default();

    loop {
        let before = reader.buffer_position() as usize;
        let event = reader.read_event().map_err(|e| ModelError::Parse {
            line: Some(lines.at(reader.error_position() as usize)),
            message: e.to_string(),
        })?;
        let (start, empty) = match event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(_) => {
                if depth == 2
                    && let Some(draft) = joint.take()
                {
                    robot.joints.push(finish_joint(draft)?);
                }
                open.close(depth, &mut robot);
                if depth == skip_above {
                    skip_above = usize::MAX;
                }
                depth = depth.saturating_sub(1);
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        depth += 1;
        if depth > MAX_DEPTH {
            return Err(ModelError::TooDeep {
                line: lines.at(before),
                max: MAX_DEPTH,
            });
        }
        if depth > skip_above {
            if empty {
                depth -= 1;
            }
            continue;
        }
        let line = lines.at(before);
        let name = start.name();
        let tag = name.as_ref();
        match (depth, tag) {
            (1, b"robot") if !seen_robot => {
                seen_robot = true;
                let attrs = attributes(&reader, &start, "<robot>".into(), line)?;
                version = self::version(&attrs)?;
                match attrs.get("name") {
                    Some(n) => robot.name = n.to_owned(),
                    None => robot.warnings.push(ModelWarning::MissingRobotName),
                }
            }
            (1, _) if !seen_robot => {
                return Err(ModelError::NoRobotElement {
                    found: String::from_utf8_lossy(tag).into_owned(),
                });
            }
            (2, b"link") => {
                let attrs = attributes(&reader, &start, "<link>".into(), line)?;
                robot.links.push(RawLink {
                    name: attrs.required("name")?.to_owned(),
                    line: Some(line),
                    collisions: Vec::new(),
                    inertial: None,
                });
                open.link = true;
                open.collisions_seen = 0;
                open.inertial_seen = false;
            }
            (2, b"joint") => {
                let attrs = attributes(&reader, &start, "<joint>".into(), line)?;
                let name = attrs.required("name")?.to_owned();
                let kind = match attrs.required("type")? {
                    "revolute" => RawJointType::Revolute,
                    "continuous" => RawJointType::Continuous,
                    "prismatic" => RawJointType::Prismatic,
                    "fixed" => RawJointType::Fixed,
                    "floating" => RawJointType::Floating,
                    "planar" => RawJointType::Planar,
                    "spherical" => RawJointType::Spherical,
                    other => {
                        return Err(ModelError::InvalidElement {
                            element: format!("<joint> `{name}`"),
                            line: Some(line),
                            reason: format!("unknown joint type `{other}`"),
                        });
                    }
                };
                joint = Some(JointDraft {
                    name,
                    line,
                    kind,
                    parent: None,
                    child: None,
                    origin: None,
                    axis: None,
                    limit: None,
                    mimic: None,
                });
            }
            (3, _) if joint.is_some() => {
                let draft = joint.as_mut().expect("checked");
                joint_child(
                    &reader,
                    &start,
                    tag,
                    line,
                    draft,
                    version,
                    &mut robot.warnings,
                )?;
                skip_above = depth;
            }
            (3, b"collision") if open.link => {
                open.collision = Some(CollisionDraft {
                    index: open.collisions_seen,
                    line,
                    origin: None,
                    geometry: None,
                    problem: None,
                });
            }
            (3, b"inertial") if open.link => {
                if open.inertial_seen {
                    let link = robot.links.last().map_or("", |l| l.name.as_str());
                    robot.warnings.push(ModelWarning::RepeatedElement {
                        element: format!("<inertial> of link `{link}`"),
                        line,
                    });
                    skip_above = depth;
                } else {
                    open.inertial_seen = true;
                    open.inertial = Some(InertialDraft {
                        line,
                        center_of_mass: None,
                        mass: None,
                        problem: None,
                    });
                }
            }
            (4, b"origin") if open.inertial.is_some() => {
                let attrs = attributes(&reader, &start, "<origin> of an <inertial>".into(), line)?;
                if let Some(draft) = open.inertial.as_mut() {
                    // rpy turns the inertia tensor only; checked all the same.
                    match (attrs.numbers::<3>("xyz"), attrs.numbers::<3>("rpy")) {
                        (Ok(xyz), Ok(_)) if draft.center_of_mass.is_none() => {
                            draft.center_of_mass = Some(xyz.unwrap_or_default());
                        }
                        (Ok(_), Ok(_)) => {}
                        (Err(e), _) | (_, Err(e)) => draft.problem = Some(e.to_string()),
                    }
                }
                skip_above = depth;
            }
            (4, b"mass") if open.inertial.is_some() => {
                let attrs = attributes(&reader, &start, "<mass> of an <inertial>".into(), line)?;
                if let Some(draft) = open.inertial.as_mut()
                    && draft.mass.is_none()
                {
                    match attrs.number("value") {
                        Ok(Some(m)) if m >= 0.0 => draft.mass = Some(m),
                        Ok(Some(m)) => draft.problem = Some(format!("negative mass {m}")),
                        Ok(None) => draft.problem = Some("<mass> without a value".into()),
                        Err(e) => draft.problem = Some(e.to_string()),
                    }
                }
                skip_above = depth;
            }
            (4, b"origin") if open.collision.is_some() => {
                let attrs = attributes(&reader, &start, "<origin> of a <collision>".into(), line)?;
                if let Some(draft) = open.collision.as_mut() {
                    match (attrs.numbers::<3>("xyz"), attrs.numbers::<3>("rpy")) {
                        (Ok(xyz), Ok(rpy)) if draft.origin.is_none() => {
                            draft.origin = Some(origin_from_xyz_rpy(
                                xyz.unwrap_or_default(),
                                rpy.unwrap_or_default(),
                            ));
                        }
                        (Ok(_), Ok(_)) => {}
                        (Err(e), _) | (_, Err(e)) => draft.problem = Some(e.to_string()),
                    }
                }
                skip_above = depth;
            }
            (4, b"geometry") if open.collision.is_some() => open.geometry = true,
            (5, shape) if open.geometry => {
                let attrs =
                    attributes(&reader, &start, "<geometry> of a <collision>".into(), line)?;
                if let Some(draft) = open.collision.as_mut()
                    && draft.geometry.is_none()
                {
                    match collision_geometry(shape, &attrs) {
                        Ok(g) => draft.geometry = Some(g),
                        Err(reason) => draft.problem = Some(reason),
                    }
                }
                skip_above = depth;
            }
            _ => skip_above = depth,
        }
        if empty {
            // An empty element closes at once.
            if depth == 2
                && let Some(draft) = joint.take()
            {
                robot.joints.push(finish_joint(draft)?);
            }
            open.close(depth, &mut robot);
            if depth == skip_above {
                skip_above = usize::MAX;
            }
            depth -= 1;
        }
    }
    if depth != 0 {
        return Err(ModelError::Parse {
            line: Some(lines.at(xml.len())),
            message: "unexpected end of file: an element is not closed".into(),
        });
    }
    if !seen_robot {
        return Err(ModelError::NoRobotElement {
            found: String::new(),
        });
    }
    Ok(robot)
}

/// What of a `<link>` is open while reading it.
#[derive(Debug, Default)]
struct OpenLink {
    link: bool,
    /// `<collision>` elements opened in this link so far.
    collisions_seen: usize,
    collision: Option<CollisionDraft>,
    geometry: bool,
    /// Whether this link had an `<inertial>` already (urdfdom reads the
    /// first).
    inertial_seen: bool,
    inertial: Option<InertialDraft>,
}

#[derive(Debug)]
struct InertialDraft {
    line: usize,
    center_of_mass: Option<[f64; 3]>,
    mass: Option<f64>,
    problem: Option<String>,
}

#[derive(Debug)]
struct CollisionDraft {
    /// Position among the link's `<collision>` elements (file order).
    index: usize,
    line: usize,
    origin: Option<nalgebra::Isometry3<f64>>,
    geometry: Option<CollisionGeometry>,
    problem: Option<String>,
}

impl OpenLink {
    /// The element at `depth` closes.
    fn close(&mut self, depth: usize, robot: &mut RawRobot) {
        match depth {
            2 => self.link = false,
            3 => {
                if let (Some(draft), Some(link)) = (self.inertial.take(), robot.links.last_mut()) {
                    match (draft.mass, draft.problem) {
                        (Some(mass), None) => {
                            let c = draft.center_of_mass.unwrap_or_default();
                            link.inertial = Some(Inertial::new(mass, c.into()));
                        }
                        (_, problem) => robot.warnings.push(ModelWarning::InertialSkipped {
                            link: link.name.clone(),
                            line: Some(draft.line),
                            reason: problem.unwrap_or_else(|| "no <mass>".into()),
                        }),
                    }
                    return;
                }
                if self.collision.is_some() {
                    self.collisions_seen += 1;
                }
                let (Some(draft), Some(link)) = (self.collision.take(), robot.links.last_mut())
                else {
                    return;
                };
                match (draft.geometry, draft.problem) {
                    (Some(geometry), None) => link.collisions.push(RawCollision {
                        origin: draft.origin.unwrap_or_else(nalgebra::Isometry3::identity),
                        geometry,
                        index: draft.index,
                    }),
                    (_, problem) => robot.warnings.push(ModelWarning::CollisionSkipped {
                        link: link.name.clone(),
                        line: draft.line,
                        reason: problem.unwrap_or_else(|| "no <geometry> shape".into()),
                    }),
                }
            }
            4 => self.geometry = false,
            _ => {}
        }
    }
}

/// The shape element `tag` of a collision's `<geometry>`.
fn collision_geometry(tag: &[u8], attrs: &Attributes) -> Result<CollisionGeometry, String> {
    let size = |key: &str| -> Result<f64, String> {
        match attrs.number(key) {
            Ok(Some(v)) if v >= 0.0 => Ok(v),
            Ok(Some(v)) => Err(format!("negative {key} {v}")),
            Ok(None) => Err(format!("missing {key}")),
            Err(e) => Err(e.to_string()),
        }
    };
    Ok(match tag {
        b"sphere" => CollisionGeometry::Sphere {
            radius: size("radius")?,
        },
        b"cylinder" => CollisionGeometry::Cylinder {
            radius: size("radius")?,
            length: size("length")?,
        },
        b"capsule" => CollisionGeometry::Capsule {
            radius: size("radius")?,
            length: size("length")?,
        },
        b"box" => match attrs.numbers::<3>("size") {
            Ok(Some(size)) if size.iter().all(|v| *v >= 0.0) => CollisionGeometry::Box { size },
            Ok(_) => return Err("box needs three sizes >= 0".into()),
            Err(e) => return Err(e.to_string()),
        },
        b"mesh" => {
            let filename = match attrs.get("filename") {
                Some(f) if !f.trim().is_empty() => f.trim().to_owned(),
                _ => return Err("mesh without a filename".into()),
            };
            let scale = match attrs.numbers::<3>("scale") {
                Ok(Some(s)) if s.iter().all(|v| *v != 0.0) => s,
                Ok(Some(_)) => return Err("mesh scale with a zero factor (no volume)".into()),
                Ok(None) => [1.0; 3],
                Err(e) => return Err(e.to_string()),
            };
            CollisionGeometry::Mesh { filename, scale }
        }
        other => {
            return Err(format!(
                "unknown shape <{}>",
                String::from_utf8_lossy(other)
            ));
        }
    })
}

fn attributes(
    reader: &Reader<&[u8]>,
    start: &BytesStart<'_>,
    element: String,
    line: usize,
) -> Result<Attributes, ModelError> {
    let mut pairs = Vec::new();
    for attr in start.attributes() {
        let attr = attr.map_err(|e| ModelError::InvalidElement {
            element: element.clone(),
            line: Some(line),
            reason: e.to_string(),
        })?;
        let key = String::from_utf8_lossy(attr.key.as_ref()).into_owned();
        let value = attr
            .decode_and_unescape_value(reader.decoder())
            .map_err(|e| ModelError::InvalidElement {
                element: element.clone(),
                line: Some(line),
                reason: e.to_string(),
            })?
            .into_owned();
        pairs.push((key, value));
    }
    Ok(Attributes {
        element,
        line,
        pairs,
    })
}

/// Reads one child element of a `<joint>`.
fn joint_child(
    reader: &Reader<&[u8]>,
    start: &BytesStart<'_>,
    tag: &[u8],
    line: usize,
    draft: &mut JointDraft,
    version: (u32, u32),
    warnings: &mut Vec<ModelWarning>,
) -> Result<(), ModelError> {
    let what = match tag {
        b"origin" => "origin",
        b"parent" => "parent",
        b"child" => "child",
        b"axis" => "axis",
        b"limit" => "limit",
        b"mimic" => "mimic",
        _ => return Ok(()),
    };
    let element = format!("<{what}> of joint `{}`", draft.name);
    let already = match what {
        "origin" => draft.origin.is_some(),
        "parent" => draft.parent.is_some(),
        "child" => draft.child.is_some(),
        "axis" => draft.axis.is_some(),
        "limit" => draft.limit.is_some(),
        _ => draft.mimic.is_some(),
    };
    if already {
        warnings.push(ModelWarning::RepeatedElement { element, line });
        return Ok(());
    }
    let attrs = attributes(reader, start, element, line)?;
    match what {
        "origin" => {
            let xyz = attrs.numbers::<3>("xyz")?.unwrap_or_default();
            let rpy = attrs.numbers::<3>("rpy")?;
            let quat = attrs.numbers::<4>("quat_xyzw")?;
            let mut origin = origin_from_xyz_rpy(xyz, rpy.unwrap_or_default());
            match quat {
                Some(_) if version < (1, 1) => warnings.push(ModelWarning::QuaternionIgnored {
                    joint: draft.name.clone(),
                    line,
                }),
                Some(_) if rpy.is_some() => {
                    return Err(attrs.error("both `rpy` and `quat_xyzw` are given"));
                }
                Some([x, y, z, w]) => {
                    let q = Quaternion::new(w, x, y, z);
                    let norm = q.norm();
                    if !(norm > 1e-12 && norm.is_finite()) {
                        return Err(attrs.error("`quat_xyzw` has zero norm"));
                    }
                    origin.rotation = UnitQuaternion::from_quaternion(q);
                }
                None => {}
            }
            draft.origin = Some(origin);
        }
        "parent" => draft.parent = Some(attrs.required("link")?.to_owned()),
        "child" => draft.child = Some(attrs.required("link")?.to_owned()),
        // `<axis/>` without xyz is (0, 0, 0) in urdfdom: a joint that never moves.
        "axis" => draft.axis = Some(attrs.numbers::<3>("xyz")?.unwrap_or_default()),
        "limit" => {
            let velocity = attrs.number("velocity")?;
            if velocity.is_some_and(|v| v < 0.0) {
                return Err(attrs.error("negative velocity"));
            }
            attrs.number("effort")?;
            draft.limit = Some(RawLimit {
                lower: attrs.number("lower")?.unwrap_or(0.0),
                upper: attrs.number("upper")?.unwrap_or(0.0),
                velocity: velocity.filter(|&v| v > 0.0),
            });
        }
        _ => {
            draft.mimic = Some(RawMimic {
                joint: attrs.required("joint")?.to_owned(),
                multiplier: attrs.number("multiplier")?.unwrap_or(1.0),
                offset: attrs.number("offset")?.unwrap_or(0.0),
            });
        }
    }
    Ok(())
}

fn finish_joint(draft: JointDraft) -> Result<RawJoint, ModelError> {
    let missing = |what: &str| ModelError::InvalidElement {
        element: format!("<joint> `{}`", draft.name),
        line: Some(draft.line),
        reason: format!("missing <{what} link=...>"),
    };
    let parent = draft.parent.clone().ok_or_else(|| missing("parent"))?;
    let child = draft.child.clone().ok_or_else(|| missing("child"))?;
    Ok(RawJoint {
        name: draft.name,
        line: Some(draft.line),
        kind: draft.kind,
        parent,
        child,
        origin: draft.origin.unwrap_or_else(nalgebra::Isometry3::identity),
        axis: draft.axis.unwrap_or([1.0, 0.0, 0.0]),
        limit: draft.limit,
        mimic: draft.mimic,
    })
}
