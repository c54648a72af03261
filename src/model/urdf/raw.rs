//! The part of a URDF the model keeps, as read: what [`build`](super::build)
//! needs (the tree, collisions, link masses) and nothing else (no visuals,
//! inertia tensors or extensions).

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

#[cfg(feature = "urdf-rs")]
use crate::model::ModelError;
use crate::model::{Inertial, ModelWarning};

/// A URDF reduced to its kinematic tree.
#[derive(Debug, Clone, Default)]
pub(crate) struct RawRobot {
    pub(crate) name: String,
    pub(crate) links: Vec<RawLink>,
    pub(crate) joints: Vec<RawJoint>,
    pub(crate) warnings: Vec<ModelWarning>,
}

/// A `<link>`: only its name matters to kinematics.
#[derive(Debug, Clone)]
pub(crate) struct RawLink {
    pub(crate) name: String,
    /// Line of the element, when read from text.
    pub(crate) line: Option<usize>,
    /// Its `<collision>` elements with a geometry.
    pub(crate) collisions: Vec<RawCollision>,
    /// Its `<inertial>` (mass and centre of mass), if it has a valid one.
    pub(crate) inertial: Option<Inertial>,
}

/// A `<collision>` element: origin and geometry.
#[derive(Debug, Clone)]
pub(crate) struct RawCollision {
    pub(crate) origin: Isometry3<f64>,
    pub(crate) geometry: crate::model::CollisionGeometry,
    /// Position among the link's `<collision>` elements (file order).
    pub(crate) index: usize,
}

/// The URDF joint types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RawJointType {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
    Floating,
    Planar,
    Spherical,
}

/// A `<joint>` with its defaults applied (URDF specification and urdfdom).
#[derive(Debug, Clone)]
pub(crate) struct RawJoint {
    pub(crate) name: String,
    pub(crate) line: Option<usize>,
    pub(crate) kind: RawJointType,
    pub(crate) parent: String,
    pub(crate) child: String,
    /// `parent_from_joint`; identity without `<origin>`.
    pub(crate) origin: Isometry3<f64>,
    /// As written: (1, 0, 0) without `<axis>`, (0, 0, 0) for `<axis/>`.
    pub(crate) axis: [f64; 3],
    pub(crate) limit: Option<RawLimit>,
    pub(crate) mimic: Option<RawMimic>,
}

/// A `<limit>`: lower and upper default to 0 (urdfdom); a velocity that is
/// missing or 0 is "not given".
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawLimit {
    pub(crate) lower: f64,
    pub(crate) upper: f64,
    pub(crate) velocity: Option<f64>,
}

/// A `<mimic>`: multiplier 1 and offset 0 by default.
#[derive(Debug, Clone)]
pub(crate) struct RawMimic {
    pub(crate) joint: String,
    pub(crate) multiplier: f64,
    pub(crate) offset: f64,
}

/// `R = Rz(yaw) Ry(pitch) Rx(roll)`, the URDF's fixed-axis angles.
pub(crate) fn origin_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

impl RawRobot {
    /// The kinematic part of a robot parsed by `urdf-rs` (for users who
    /// already hold one, e.g. after xacro expansion). urdf-rs accepts what
    /// urdfdom refuses (non-finite numbers): those are checked here.
    #[cfg(feature = "urdf-rs")]
    pub(crate) fn from_urdf_rs(robot: &urdf_rs::Robot) -> Result<Self, ModelError> {
        let mut warnings = Vec::new();
        let links = robot
            .links
            .iter()
            .map(|l| RawLink {
                name: l.name.clone(),
                line: None,
                collisions: Vec::new(),
                inertial: inertial_from_urdf_rs(l, &mut warnings),
            })
            .collect();
        let mut joints = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let element = |what: &str| format!("<{what}> of joint `{}`", j.name);
            let finite = |what: &str, values: &[f64]| {
                if values.iter().all(|v| v.is_finite()) {
                    Ok(())
                } else {
                    Err(ModelError::InvalidElement {
                        element: element(what),
                        line: None,
                        reason: "non-finite number".into(),
                    })
                }
            };
            finite("origin", &j.origin.xyz.0)?;
            finite("origin", &j.origin.rpy.0)?;
            finite("axis", &j.axis.xyz.0)?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute => RawJointType::Revolute,
                urdf_rs::JointType::Continuous => RawJointType::Continuous,
                urdf_rs::JointType::Prismatic => RawJointType::Prismatic,
                urdf_rs::JointType::Fixed => RawJointType::Fixed,
                urdf_rs::JointType::Floating => RawJointType::Floating,
                urdf_rs::JointType::Planar => RawJointType::Planar,
                urdf_rs::JointType::Spherical => RawJointType::Spherical,
            };
            let l = &j.limit;
            // urdf-rs reads a missing <limit> as all zeros.
            let limit = if l.lower == 0.0 && l.upper == 0.0 && l.velocity == 0.0 && l.effort == 0.0
            {
                None
            } else {
                if l.lower.is_nan() || l.upper.is_nan() || !l.velocity.is_finite() {
                    return Err(ModelError::InvalidElement {
                        element: element("limit"),
                        line: None,
                        reason: "non-finite number".into(),
                    });
                }
                Some(RawLimit {
                    lower: l.lower,
                    upper: l.upper,
                    velocity: (l.velocity != 0.0).then_some(l.velocity),
                })
            };
            let mimic = match &j.mimic {
                Some(m) => {
                    let multiplier = m.multiplier.unwrap_or(1.0);
                    let offset = m.offset.unwrap_or(0.0);
                    finite("mimic", &[multiplier, offset])?;
                    Some(RawMimic {
                        joint: m.joint.clone(),
                        multiplier,
                        offset,
                    })
                }
                None => None,
            };
            joints.push(RawJoint {
                name: j.name.clone(),
                line: None,
                kind,
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                origin: origin_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0),
                axis: j.axis.xyz.0,
                limit,
                mimic,
            });
        }
        Ok(Self {
            name: robot.name.clone(),
            links,
            joints,
            warnings,
        })
    }
}

/// A link's inertial from urdf-rs, which reads a missing `<inertial>` as
/// mass 0 at the origin (massless, as urdfdom's missing one) and accepts
/// negative and non-finite numbers: those are skipped with
/// [`ModelWarning::InertialSkipped`], as the text reader skips them.
#[cfg(feature = "urdf-rs")]
fn inertial_from_urdf_rs(
    link: &urdf_rs::Link,
    warnings: &mut Vec<ModelWarning>,
) -> Option<Inertial> {
    let i = &link.inertial;
    let (mass, xyz, rpy) = (i.mass.value, i.origin.xyz.0, i.origin.rpy.0);
    let reason = if !mass.is_finite() {
        Some(format!("non-finite mass {mass}"))
    } else if mass < 0.0 {
        Some(format!("negative mass {mass}"))
    } else if !xyz.iter().chain(&rpy).all(|v| v.is_finite()) {
        Some("non-finite <origin>".to_owned())
    } else {
        None
    };
    match reason {
        Some(reason) => {
            warnings.push(ModelWarning::InertialSkipped {
                link: link.name.clone(),
                line: None,
                reason,
            });
            None
        }
        None => Some(Inertial::new(mass, xyz.into())),
    }
}
