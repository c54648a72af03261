//! From the raw URDF to a [`Model`]: the tree, its order, the joints.
//!
//! Linear in the number of links and joints (hash maps of names, one
//! explicit-stack traversal, no search of the frames per link), so a
//! 100 000-link chain loads in well under a second in a release build
//! (`tests/bad_model_input.rs` checks the growth) and no file can overflow
//! the stack.

use std::collections::HashMap;

use nalgebra::{Isometry3, Vector3};

use super::raw::{RawJoint, RawJointType, RawRobot};
use super::{MimicJoints, RootJoint, UrdfOptions};
use crate::model::collision::StoredCollision;
use crate::model::{
    Frame, Joint, JointKind, KinematicState, Lineage, Mimic, Model, ModelError, ModelWarning, list,
};

/// Name of the frame above a root joint (Pinocchio's).
const UNIVERSE: &str = "universe";
/// Name of the root joint (Pinocchio's default).
const ROOT_JOINT: &str = "root_joint";

/// The link graph: parent joint and sorted child joints of every link.
struct Graph<'a> {
    raw: &'a RawRobot,
    link_index: HashMap<&'a str, usize>,
    parent_joint: Vec<Option<usize>>,
    /// Child joints of each link, in byte-wise order of joint names.
    children: Vec<Vec<usize>>,
}

impl<'a> Graph<'a> {
    fn new(raw: &'a RawRobot) -> Result<Self, ModelError> {
        if raw.links.is_empty() {
            return Err(ModelError::EmptyRobot);
        }
        let mut link_index = HashMap::with_capacity(raw.links.len());
        for (i, link) in raw.links.iter().enumerate() {
            if let Some(first) = link_index.insert(link.name.as_str(), i) {
                return Err(ModelError::DuplicateName {
                    kind: "link",
                    name: link.name.clone(),
                    line: link.line,
                    first_line: raw.links[first].line,
                });
            }
        }
        let mut joint_index: HashMap<&str, usize> = HashMap::with_capacity(raw.joints.len());
        let mut parent_joint = vec![None; raw.links.len()];
        let mut children = vec![Vec::new(); raw.links.len()];
        for (j, joint) in raw.joints.iter().enumerate() {
            if let Some(first) = joint_index.insert(joint.name.as_str(), j) {
                return Err(ModelError::DuplicateName {
                    kind: "joint",
                    name: joint.name.clone(),
                    line: joint.line,
                    first_line: raw.joints[first].line,
                });
            }
            let find = |name: &str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| ModelError::InvalidElement {
                        element: format!("<joint> `{}`", joint.name),
                        line: joint.line,
                        reason: format!(
                            "names link `{name}`, which does not exist; links are: {}",
                            list(raw.links.iter().map(|l| l.name.as_str()))
                        ),
                    })
            };
            let (parent, child) = (find(&joint.parent)?, find(&joint.child)?);
            if parent == child {
                return Err(ModelError::NotATree {
                    reason: format!(
                        "joint `{}` connects link `{}` to itself",
                        joint.name, joint.child
                    ),
                });
            }
            if let Some(other) = parent_joint[child].replace(j) {
                return Err(ModelError::NotATree {
                    reason: format!(
                        "link `{}` is the child of two joints, `{}` and `{}`",
                        joint.child, raw.joints[other].name, joint.name
                    ),
                });
            }
            children[parent].push(j);
        }
        for c in &mut children {
            c.sort_by(|&a, &b| {
                raw.joints[a]
                    .name
                    .as_bytes()
                    .cmp(raw.joints[b].name.as_bytes())
            });
        }
        Ok(Self {
            raw,
            link_index,
            parent_joint,
            children,
        })
    }

    fn link(&self, name: &str) -> Result<usize, ModelError> {
        self.link_index
            .get(name)
            .copied()
            .ok_or_else(|| ModelError::UnknownLink {
                name: name.to_owned(),
                available: list(self.raw.links.iter().map(|l| l.name.as_str())),
            })
    }

    /// The one root link, after checking that every link hangs from it.
    fn root(&self) -> Result<usize, ModelError> {
        let roots: Vec<usize> = (0..self.raw.links.len())
            .filter(|&l| self.parent_joint[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [root] => *root,
            [] => {
                return Err(ModelError::NotATree {
                    reason: "no root link: the joints form a cycle".into(),
                });
            }
            _ => {
                return Err(ModelError::NotATree {
                    reason: format!(
                        "several root links: {}",
                        list(roots.iter().map(|&l| self.raw.links[l].name.as_str()))
                    ),
                });
            }
        };
        let mut reached = 0;
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            reached += 1;
            stack.extend(self.children[l].iter().map(|&j| self.child(j)));
        }
        if reached != self.raw.links.len() {
            return Err(ModelError::NotATree {
                reason: format!(
                    "{} links are not reachable from the root link `{}` (a cycle)",
                    self.raw.links.len() - reached,
                    self.raw.links[root].name
                ),
            });
        }
        Ok(root)
    }

    fn child(&self, j: usize) -> usize {
        self.link_index[self.raw.joints[j].child.as_str()]
    }

    fn parent(&self, j: usize) -> usize {
        self.link_index[self.raw.joints[j].parent.as_str()]
    }

    /// The joints on the path from `base` down to `tip`, flagged.
    fn path(&self, base: usize, tip: usize) -> Result<Vec<bool>, ModelError> {
        let mut on_path = vec![false; self.raw.joints.len()];
        let mut link = tip;
        while link != base {
            let Some(j) = self.parent_joint[link] else {
                return Err(ModelError::NoPath {
                    base: self.raw.links[base].name.clone(),
                    tip: self.raw.links[tip].name.clone(),
                });
            };
            on_path[j] = true;
            link = self.parent(j);
        }
        Ok(on_path)
    }
}

pub(crate) fn build(raw: &RawRobot, options: &UrdfOptions) -> Result<Model, ModelError> {
    let graph = Graph::new(raw)?;
    let root = graph.root()?;
    let base = match &options.base {
        Some(name) => graph.link(name)?,
        None => root,
    };
    let keep = match &options.tip {
        Some(name) => Some(graph.path(base, graph.link(name)?)?),
        None => None,
    };
    let mut warnings = raw.warnings.clone();
    let mut model = Model {
        name: raw.name.clone(),
        joints: Vec::new(),
        frames: Vec::new(),
        joint_frame: Vec::new(),
        nq: 0,
        nv: 0,
        tip: None,
        warnings: Vec::new(),
        lineage: Lineage::new(0),
        collisions: Vec::new(),
        inertials: Vec::new(),
        total_mass: 0.0,
    };
    let base_name = raw.links[base].name.clone();
    let root_kind = match options.root_joint {
        RootJoint::Fixed => None,
        RootJoint::FreeFlyer => Some(JointKind::FreeFlyer),
        RootJoint::Planar => Some(JointKind::Planar),
    };
    if let Some(kind) = root_kind {
        if raw.links.iter().any(|l| l.name == UNIVERSE) {
            return Err(ModelError::DuplicateFrame {
                name: UNIVERSE.into(),
            });
        }
        push_frame(
            &mut model,
            UNIVERSE.into(),
            None,
            Isometry3::identity(),
            None,
            false,
        );
        model.joints.push(multi_dof_joint(ROOT_JOINT.into(), kind));
        model.joint_frame.push(1);
        push_frame(
            &mut model,
            base_name,
            Some(0),
            Isometry3::identity(),
            Some(0),
            true,
        );
    } else {
        push_frame(
            &mut model,
            base_name,
            None,
            Isometry3::identity(),
            None,
            true,
        );
    }

    // Depth first from the base, siblings in joint-name order (Pinocchio's
    // order): a stack of (joint, parent frame), children pushed in reverse.
    let base_frame = model.frames.len() - 1;
    let mut raw_of_joint: Vec<Option<usize>> = vec![None; model.joints.len()];
    let mut stack: Vec<(usize, usize)> = graph.children[base]
        .iter()
        .rev()
        .map(|&j| (j, base_frame))
        .collect();
    while let Some((j, parent_frame)) = stack.pop() {
        let joint = &raw.joints[j];
        let movable = joint.kind != RawJointType::Fixed;
        if movable && keep.as_ref().is_some_and(|k| !k[j]) {
            continue;
        }
        let index = if movable {
            model.joints.push(movable_joint(joint, &mut warnings)?);
            raw_of_joint.push(Some(j));
            model.joint_frame.push(model.frames.len());
            Some(model.joints.len() - 1)
        } else {
            None
        };
        let frame = model.frames.len();
        push_frame(
            &mut model,
            joint.child.clone(),
            Some(parent_frame),
            joint.origin,
            index,
            true,
        );
        let child = graph.child(j);
        stack.extend(graph.children[child].iter().rev().map(|&c| (c, frame)));
    }

    model.warnings = warnings;
    if options.mimic == MimicJoints::Follow {
        resolve_mimics(&mut model, raw, &raw_of_joint)?;
    }
    assign_indices(&mut model);
    model.tip = match &options.tip {
        Some(name) => model
            .frames
            .iter()
            .position(|f| f.is_link && &f.name == name),
        None => single_leaf(&model),
    };
    check_poses(&model)?;
    // Link frames by name, so the collision pass is linear (a search of the
    // frames per link made loading quadratic past a few thousand links).
    let mut link_frame: HashMap<&str, usize> = HashMap::with_capacity(model.frames.len());
    for (i, f) in model.frames.iter().enumerate() {
        if f.is_link {
            link_frame.entry(f.name.as_str()).or_insert(i);
        }
    }
    for link in &raw.links {
        let Some(&frame) = link_frame.get(link.name.as_str()) else {
            continue; // a link the tree does not reach (reported elsewhere)
        };
        model
            .collisions
            .extend(link.collisions.iter().map(|c| StoredCollision {
                frame,
                origin: c.origin,
                geometry: c.geometry.clone(),
                index: c.index,
            }));
        if let Some(inertial) = link.inertial {
            model.inertials.push((frame, inertial));
        }
    }
    model.inertials.sort_by_key(|(f, _)| *f);
    model.total_mass = model.inertials.iter().map(|(_, i)| i.mass).sum();
    if !model.total_mass.is_finite() {
        return Err(ModelError::NonFinite {
            context: "the total mass (the links' masses overflow)".into(),
        });
    }
    model.lineage = Lineage::new(model.frames.len());
    Ok(model)
}

fn push_frame(
    model: &mut Model,
    name: String,
    parent: Option<usize>,
    origin: Isometry3<f64>,
    joint: Option<usize>,
    is_link: bool,
) {
    let depth = parent.map_or(0, |p| model.frames[p].depth + 1);
    model.frames.push(Frame {
        name,
        parent,
        origin,
        joint,
        depth,
        is_link,
    });
}

fn multi_dof_joint(name: String, kind: JointKind) -> Joint {
    Joint {
        name,
        kind,
        axis: Vector3::z(),
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: None,
        mimic: None,
        q_start: 0,
        v_start: 0,
    }
}

fn movable_joint(joint: &RawJoint, warnings: &mut Vec<ModelWarning>) -> Result<Joint, ModelError> {
    let kind = match joint.kind {
        RawJointType::Revolute => JointKind::Revolute,
        RawJointType::Continuous => JointKind::Continuous,
        RawJointType::Prismatic => JointKind::Prismatic,
        RawJointType::Floating => {
            return Ok(multi_dof_joint(joint.name.clone(), JointKind::FreeFlyer));
        }
        RawJointType::Planar => return Ok(multi_dof_joint(joint.name.clone(), JointKind::Planar)),
        RawJointType::Spherical => {
            return Err(ModelError::UnsupportedJoint {
                joint: joint.name.clone(),
                kind: "spherical",
            });
        }
        RawJointType::Fixed => unreachable!("fixed joints are frames"),
    };
    let a = Vector3::from(joint.axis);
    let norm = a.norm();
    let axis = if norm > 1e-12 {
        a / norm
    } else {
        warnings.push(ModelWarning::ZeroAxis {
            joint: joint.name.clone(),
        });
        Vector3::zeros()
    };
    let (lower, upper, velocity) = match (kind, joint.limit) {
        (JointKind::Continuous, limit) => (
            f64::NEG_INFINITY,
            f64::INFINITY,
            limit.and_then(|l| l.velocity),
        ),
        (_, None) => {
            return Err(ModelError::MissingLimits {
                joint: joint.name.clone(),
            });
        }
        (_, Some(l)) => (l.lower, l.upper, l.velocity),
    };
    // Reversed limits (a Pioneer base's pan joint: lower 2.775, upper
    // -2.775): urdfdom 1.0 and Pinocchio load them as written, which leaves
    // an empty range that no position limit can meet. The two numbers'
    // span is the travel they describe: load that, and say so.
    let (lower, upper) = if lower > upper {
        warnings.push(ModelWarning::ReversedLimits {
            joint: joint.name.clone(),
            lower: upper,
            upper: lower,
        });
        (upper, lower)
    } else {
        (lower, upper)
    };
    if lower == upper {
        warnings.push(ModelWarning::ZeroRangeLimits {
            joint: joint.name.clone(),
        });
    }
    if velocity.is_none() {
        warnings.push(ModelWarning::VelocityLimitNotGiven {
            joint: joint.name.clone(),
        });
    }
    Ok(Joint {
        name: joint.name.clone(),
        kind,
        axis,
        lower,
        upper,
        velocity,
        mimic: None,
        q_start: 0,
        v_start: 0,
    })
}

/// Turns `<mimic>` joints into followers of their (ultimate) leader.
fn resolve_mimics(
    model: &mut Model,
    raw: &RawRobot,
    raw_of_joint: &[Option<usize>],
) -> Result<(), ModelError> {
    let by_name: HashMap<&str, usize> = model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.as_str(), i))
        .collect();
    // Direct relations first: follower -> (leader, multiplier, offset).
    let mut direct: Vec<Option<Mimic>> = vec![None; model.joints.len()];
    for (i, raw_j) in raw_of_joint.iter().enumerate() {
        let Some(mimic) = raw_j.and_then(|r| raw.joints[r].mimic.as_ref()) else {
            continue;
        };
        let name = &model.joints[i].name;
        let error = |reason: String| ModelError::Mimic {
            joint: name.clone(),
            leader: mimic.joint.clone(),
            reason,
        };
        let Some(&leader) = by_name.get(mimic.joint.as_str()) else {
            return Err(error(
                "the leader is not a movable joint of the model".into(),
            ));
        };
        let one_entry = |k: JointKind| k.dimensions() == (1, 1);
        if !one_entry(model.joints[i].kind) || !one_entry(model.joints[leader].kind) {
            return Err(error(
                "mimic joints must be revolute, continuous or prismatic".into(),
            ));
        }
        direct[i] = Some(Mimic {
            leader,
            multiplier: mimic.multiplier,
            offset: mimic.offset,
        });
    }
    // Chains of followers collapse onto the first leader that follows nobody.
    for i in 0..model.joints.len() {
        let Some(mut m) = direct[i] else { continue };
        let mut steps = 0;
        while let Some(up) = direct[m.leader] {
            steps += 1;
            if steps > model.joints.len() {
                return Err(ModelError::Mimic {
                    joint: model.joints[i].name.clone(),
                    leader: model.joints[m.leader].name.clone(),
                    reason: "the mimic relations form a cycle".into(),
                });
            }
            m = Mimic {
                leader: up.leader,
                multiplier: m.multiplier * up.multiplier,
                offset: m.multiplier * up.offset + m.offset,
            };
        }
        model.joints[i].mimic = Some(m);
        fold_follower_limits(model, i, m);
    }
    Ok(())
}

/// Folds follower `i`'s limits into its leader's: `lower_f <= m q_l + o <=
/// upper_f` bounds `q_l` to `[(lower_f - o)/m, (upper_f - o)/m]` (ends
/// swapped for `m < 0`), intersected with the leader's own range, and
/// `|m| |v_l| <= v_f` bounds the leader's speed to `v_f / |m|`. So no
/// follower is driven past its limits. When the intersection is empty the
/// leader keeps its range, the follower's position limits are dropped and
/// [`ModelWarning::MimicLimitsConflict`] says so.
fn fold_follower_limits(model: &mut Model, i: usize, m: Mimic) {
    let follower = &model.joints[i];
    let (lf, uf, vf) = (follower.lower, follower.upper, follower.velocity);
    let leader = &model.joints[m.leader];
    let (ll, ul) = (leader.lower, leader.upper);
    let (lo, hi) = if m.multiplier == 0.0 {
        // A constant follower: any leader value, if the constant fits.
        if lf <= m.offset && m.offset <= uf {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (f64::INFINITY, f64::NEG_INFINITY)
        }
    } else {
        let (a, b) = (
            (lf - m.offset) / m.multiplier,
            (uf - m.offset) / m.multiplier,
        );
        (a.min(b), a.max(b))
    };
    let (new_lower, new_upper) = (ll.max(lo), ul.min(hi));
    if new_lower <= new_upper {
        let leader = &mut model.joints[m.leader];
        leader.lower = new_lower;
        leader.upper = new_upper;
    } else {
        model.warnings.push(ModelWarning::MimicLimitsConflict {
            follower: model.joints[i].name.clone(),
            leader: model.joints[m.leader].name.clone(),
            follower_lower: lf,
            follower_upper: uf,
            leader_lower: ll,
            leader_upper: ul,
        });
        let follower = &mut model.joints[i];
        follower.lower = f64::NEG_INFINITY;
        follower.upper = f64::INFINITY;
    }
    if let Some(vf) = vf
        && m.multiplier != 0.0
    {
        let folded = vf / m.multiplier.abs();
        let leader = &mut model.joints[m.leader];
        leader.velocity = Some(leader.velocity.map_or(folded, |vl| vl.min(folded)));
    }
}

/// `q` and `v` entries in joint order, and the warnings of followers
/// dropped.
fn assign_indices(model: &mut Model) {
    model.assign_indices();
    // Followers are not degrees of freedom (their limits are folded into
    // their leaders'); drop the warnings they raised as independent joints,
    // and a leader's missing velocity once a follower gave it one.
    let given: std::collections::HashSet<&str> = model
        .joints
        .iter()
        .filter(|j| j.velocity.is_some())
        .map(|j| j.name.as_str())
        .collect();
    let followers: std::collections::HashSet<&str> = model
        .joints
        .iter()
        .filter(|j| j.mimic.is_some())
        .map(|j| j.name.as_str())
        .collect();
    model.warnings.retain(|w| match w {
        ModelWarning::VelocityLimitNotGiven { joint } => {
            !followers.contains(joint.as_str()) && !given.contains(joint.as_str())
        }
        ModelWarning::ZeroRangeLimits { joint } => !followers.contains(joint.as_str()),
        _ => true,
    });
}

/// The only link frame without a link child, if there is exactly one.
fn single_leaf(model: &Model) -> Option<usize> {
    let mut has_link_child = vec![false; model.frames.len()];
    for f in &model.frames {
        if f.is_link
            && let Some(p) = f.parent
        {
            has_link_child[p] = true;
        }
    }
    let mut leaves =
        (0..model.frames.len()).filter(|&i| model.frames[i].is_link && !has_link_child[i]);
    match (leaves.next(), leaves.next()) {
        (Some(leaf), None) => Some(leaf),
        _ => None,
    }
}

/// Refuses a tree whose poses overflow at the neutral configuration (two
/// finite origins can add up to an infinite position).
fn check_poses(model: &Model) -> Result<(), ModelError> {
    let state = KinematicState::new(std::sync::Arc::new(model.clone()));
    for (i, f) in model.frames.iter().enumerate() {
        let pose = state.pose_unchecked(i);
        let finite = pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(ModelError::NonFinite {
                context: format!("the pose of frame `{}` (the origins overflow)", f.name),
            });
        }
    }
    Ok(())
}
