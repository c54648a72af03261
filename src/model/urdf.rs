//! Building a [`Model`] from URDF.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{Frame, Joint, JointKind, Model, ModelError};

impl Model {
    /// Loads a model from a URDF file, using the root link as base and the
    /// single leaf link as tip (see [`Model::from_urdf_str_with`] to choose).
    ///
    /// # Errors
    /// [`ModelError::Io`] if the file cannot be read, then everything
    /// [`Model::from_urdf_str_with`] reports.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        Self::from_urdf_file_with(path, None, None)
    }

    /// Loads a model from a URDF file with an explicit base and/or tip link.
    ///
    /// # Errors
    /// As [`Model::from_urdf_file`].
    pub fn from_urdf_file_with(
        path: impl AsRef<Path>,
        base: Option<&str>,
        tip: Option<&str>,
    ) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let xml = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_urdf_str_with(&xml, base, tip)
    }

    /// Loads a model from URDF text with the default chain (root link to the
    /// single leaf).
    ///
    /// # Errors
    /// As [`Model::from_urdf_str_with`].
    pub fn from_urdf_str(xml: &str) -> Result<Self, ModelError> {
        Self::from_urdf_str_with(xml, None, None)
    }

    /// Loads a model from URDF text; the chain runs from `base` (default: the
    /// root link) to `tip` (default: the only leaf link of the tree). Links
    /// attached to the chain through fixed joints become frames of the model
    /// too.
    ///
    /// # Errors
    /// [`ModelError::Parse`] for malformed XML, [`ModelError::UnknownLink`],
    /// [`ModelError::AmbiguousTip`], [`ModelError::NoPath`],
    /// [`ModelError::NotATree`], [`ModelError::MissingLimits`],
    /// [`ModelError::InvalidLimits`], [`ModelError::InvalidAxis`],
    /// [`ModelError::UnsupportedJoint`], [`ModelError::NonFinite`].
    pub fn from_urdf_str_with(
        xml: &str,
        base: Option<&str>,
        tip: Option<&str>,
    ) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(xml).map_err(|e| ModelError::Parse {
            message: e.to_string(),
        })?;
        Tree::new(&robot)?.chain(base, tip)
    }
}

/// The link tree of a URDF, indexed by link name.
struct Tree<'a> {
    robot: &'a urdf_rs::Robot,
    /// Joint index of the joint whose child is the link.
    parent_joint: HashMap<&'a str, usize>,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Result<Self, ModelError> {
        let mut parent_joint = HashMap::new();
        for (i, joint) in robot.joints.iter().enumerate() {
            for link in [&joint.parent.link, &joint.child.link] {
                if !robot.links.iter().any(|l| &l.name == link) {
                    return Err(ModelError::UnknownLink {
                        name: link.clone(),
                        available: link_list(robot),
                    });
                }
            }
            if parent_joint.insert(joint.child.link.as_str(), i).is_some() {
                return Err(ModelError::NotATree {
                    reason: format!("link `{}` has two parent joints", joint.child.link),
                });
            }
        }
        Ok(Self {
            robot,
            parent_joint,
        })
    }

    fn check_link(&self, name: &str) -> Result<(), ModelError> {
        if self.robot.links.iter().any(|l| l.name == name) {
            Ok(())
        } else {
            Err(ModelError::UnknownLink {
                name: name.to_owned(),
                available: link_list(self.robot),
            })
        }
    }

    fn root(&self) -> Result<&'a str, ModelError> {
        let roots: Vec<&str> = self
            .robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !self.parent_joint.contains_key(l))
            .collect();
        match roots.as_slice() {
            [root] => Ok(root),
            [] => Err(ModelError::NotATree {
                reason: "no root link (every link has a parent)".into(),
            }),
            _ => Err(ModelError::NotATree {
                reason: format!("several root links: {}", roots.join(", ")),
            }),
        }
    }

    fn leaves(&self) -> Vec<&'a str> {
        self.robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !self.robot.joints.iter().any(|j| j.parent.link == *l))
            .collect()
    }

    /// Joint indices from `base` down to `tip`.
    fn path(&self, base: &str, tip: &str) -> Result<Vec<usize>, ModelError> {
        let mut joints = Vec::new();
        let mut link = tip;
        while link != base {
            let Some(&j) = self.parent_joint.get(link) else {
                return Err(ModelError::NoPath {
                    base: base.to_owned(),
                    tip: tip.to_owned(),
                });
            };
            if joints.len() > self.robot.joints.len() {
                return Err(ModelError::NotATree {
                    reason: "cycle in the joint graph".into(),
                });
            }
            joints.push(j);
            link = &self.robot.joints[j].parent.link;
        }
        joints.reverse();
        Ok(joints)
    }

    fn chain(&self, base: Option<&str>, tip: Option<&str>) -> Result<Model, ModelError> {
        let base = match base {
            Some(b) => {
                self.check_link(b)?;
                b
            }
            None => self.root()?,
        };
        let tip = match tip {
            Some(t) => {
                self.check_link(t)?;
                t
            }
            None => {
                let leaves = self.leaves();
                match leaves.as_slice() {
                    [leaf] => *leaf,
                    _ => {
                        return Err(ModelError::AmbiguousTip {
                            leaves: leaves.join(", "),
                        });
                    }
                }
            }
        };
        let path = self.path(base, tip)?;

        let mut model = Model {
            name: self.robot.name.clone(),
            joints: Vec::new(),
            frames: vec![Frame {
                name: base.to_owned(),
                parent: None,
                origin: Isometry3::identity(),
                joint: None,
                joints_before: 0,
            }],
            tip: 0,
            joint_frame: Vec::new(),
        };
        for &j in &path {
            let parent = model.frames.len() - 1;
            self.push_joint(&mut model, j, parent)?;
        }
        model.tip = model.frames.len() - 1;

        // Links hanging off the chain through fixed joints (tool flanges,
        // sensor frames): breadth first, so parents precede children.
        let mut next = 0;
        while next < model.frames.len() {
            let parent_name = model.frames[next].name.clone();
            for (j, joint) in self.robot.joints.iter().enumerate() {
                let is_new = !model.frames.iter().any(|f| f.name == joint.child.link);
                if joint.parent.link == parent_name
                    && is_new
                    && matches!(joint.joint_type, urdf_rs::JointType::Fixed)
                {
                    self.push_joint(&mut model, j, next)?;
                }
            }
            next += 1;
        }
        Ok(model)
    }

    fn push_joint(&self, model: &mut Model, j: usize, parent: usize) -> Result<(), ModelError> {
        let joint = &self.robot.joints[j];
        let origin = isometry(joint)?;
        let kind = match joint.joint_type {
            urdf_rs::JointType::Fixed => None,
            urdf_rs::JointType::Revolute => Some(JointKind::Revolute),
            urdf_rs::JointType::Continuous => Some(JointKind::Continuous),
            urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
            urdf_rs::JointType::Floating => return Err(unsupported(joint, "floating")),
            urdf_rs::JointType::Planar => return Err(unsupported(joint, "planar")),
            urdf_rs::JointType::Spherical => return Err(unsupported(joint, "spherical")),
        };
        let joints_before = model.frames[parent].joints_before + usize::from(kind.is_some());
        let joint_index = match kind {
            Some(kind) => {
                model.joints.push(movable_joint(joint, kind)?);
                model.joint_frame.push(model.frames.len());
                Some(model.joints.len() - 1)
            }
            None => None,
        };
        model.frames.push(Frame {
            name: joint.child.link.clone(),
            parent: Some(parent),
            origin,
            joint: joint_index,
            joints_before,
        });
        Ok(())
    }
}

fn unsupported(joint: &urdf_rs::Joint, kind: &'static str) -> ModelError {
    ModelError::UnsupportedJoint {
        joint: joint.name.clone(),
        kind,
    }
}

fn link_list(robot: &urdf_rs::Robot) -> String {
    robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// `parent_from_joint` of a URDF `<origin xyz rpy>`: R = Rz(yaw) Ry(pitch) Rx(roll).
fn isometry(joint: &urdf_rs::Joint) -> Result<Isometry3<f64>, ModelError> {
    let xyz = joint.origin.xyz.0;
    let rpy = joint.origin.rpy.0;
    if !xyz.iter().chain(rpy.iter()).all(|v| v.is_finite()) {
        return Err(ModelError::NonFinite {
            context: format!("<origin> of joint `{}`", joint.name),
        });
    }
    Ok(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    ))
}

fn movable_joint(joint: &urdf_rs::Joint, kind: JointKind) -> Result<Joint, ModelError> {
    let a = joint.axis.xyz.0;
    let axis = Vector3::new(a[0], a[1], a[2]);
    if !axis.iter().all(|v| v.is_finite()) || axis.norm() < 1e-12 {
        return Err(ModelError::InvalidAxis {
            joint: joint.name.clone(),
            axis: a,
        });
    }
    let limit = &joint.limit;
    if ![limit.lower, limit.upper, limit.velocity]
        .iter()
        .all(|v| !v.is_nan())
    {
        return Err(ModelError::NonFinite {
            context: format!("<limit> of joint `{}`", joint.name),
        });
    }
    let (lower, upper, velocity) = match kind {
        JointKind::Continuous => {
            // A continuous joint has no position limits; urdf-rs reads a
            // missing velocity as 0, which means "not given".
            let v = if limit.velocity > 0.0 {
                limit.velocity
            } else {
                f64::INFINITY
            };
            (f64::NEG_INFINITY, f64::INFINITY, v)
        }
        JointKind::Revolute | JointKind::Prismatic => {
            if limit.lower == 0.0 && limit.upper == 0.0 && limit.velocity == 0.0 {
                return Err(ModelError::MissingLimits {
                    joint: joint.name.clone(),
                });
            }
            (limit.lower, limit.upper, limit.velocity)
        }
    };
    if lower > upper || velocity <= 0.0 || lower == f64::INFINITY || upper == f64::NEG_INFINITY {
        return Err(ModelError::InvalidLimits {
            joint: joint.name.clone(),
            lower,
            upper,
            velocity,
        });
    }
    Ok(Joint {
        name: joint.name.clone(),
        kind,
        axis: Unit::new_normalize(axis),
        lower,
        upper,
        velocity,
    })
}
