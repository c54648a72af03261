//! Oddities of a loaded model that are not errors.

/// Something unusual that a model was loaded with, as urdfdom and Pinocchio
/// load it. Read them with [`Model::warnings`](super::Model::warnings).
///
/// `Eq` holds although some variants carry `f64`: those numbers are joint
/// limits, which the reader only accepts finite or infinite, never NaN.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ModelWarning {
    /// A movable joint whose axis is zero (`<axis/>` without `xyz`, which
    /// urdfdom reads as (0, 0, 0), or an explicit `xyz="0 0 0"`): the joint is
    /// kept as a degree of freedom that never moves anything.
    ZeroAxis {
        /// Joint name.
        joint: String,
    },
    /// A joint whose `<limit>` gives no velocity, or a velocity of 0: the
    /// velocity limit is recorded as "not given"
    /// ([`Joint::velocity`](super::Joint::velocity) is `None`), and
    /// [`JointVelocityLimit::from_model`](crate::constraints::JointVelocityLimit::from_model)
    /// refuses the model until the user gives the values.
    VelocityLimitNotGiven {
        /// Joint name.
        joint: String,
    },
    /// A revolute or prismatic joint with `lower == upper` (for example an
    /// all-zero `<limit>`): loaded as written, as Pinocchio does, so
    /// [`JointPositionLimit`](crate::constraints::JointPositionLimit) locks
    /// it.
    ZeroRangeLimits {
        /// Joint name.
        joint: String,
    },
    /// A revolute or prismatic joint whose `lower` is above its `upper` (a
    /// Pioneer base's pan joint, lower 2.775, upper -2.775). urdfdom 1.0 and
    /// Pinocchio load the numbers as written, which is an empty range no
    /// position limit can meet; this reader loads the range they span,
    /// `[lower, upper]` below, which is the travel the two numbers describe.
    ReversedLimits {
        /// Joint name.
        joint: String,
        /// The lower limit as loaded (the file's `upper`) \[rad\] or \[m\].
        lower: f64,
        /// The upper limit as loaded (the file's `lower`) \[rad\] or \[m\].
        upper: f64,
    },
    /// A mimic follower ([`MimicJoints::Follow`](super::MimicJoints::Follow))
    /// whose position limits, folded through its multiplier and offset,
    /// leave no value of its leader within the leader's own limits. The
    /// leader keeps its own range and the follower's position limits are
    /// dropped (nothing can keep both). Otherwise a follower's limits bound
    /// its leader and raise no warning.
    MimicLimitsConflict {
        /// The follower.
        follower: String,
        /// Its (ultimate) leader.
        leader: String,
        /// The follower's lower limit as written \[rad\] or \[m\].
        follower_lower: f64,
        /// The follower's upper limit as written \[rad\] or \[m\].
        follower_upper: f64,
        /// The leader's lower limit, kept \[rad\] or \[m\].
        leader_lower: f64,
        /// The leader's upper limit, kept \[rad\] or \[m\].
        leader_upper: f64,
    },
    /// A `quat_xyzw` attribute in a URDF older than version 1.1: ignored, as
    /// urdfdom does.
    QuaternionIgnored {
        /// Joint name.
        joint: String,
        /// Line of the `<origin>` element.
        line: usize,
    },
    /// An element that may appear once appeared again: the first one is used,
    /// as urdfdom does.
    RepeatedElement {
        /// The element, e.g. `<origin> of joint j1`.
        element: String,
        /// Line of the ignored copy.
        line: usize,
    },
    /// The `<robot>` element has no `name`.
    MissingRobotName,
    /// A `<collision>` element that could not be read (no `<geometry>`, an
    /// unknown or malformed shape, a negative or non-finite size): skipped,
    /// since kinematics does not need it.
    CollisionSkipped {
        /// Link name.
        link: String,
        /// Line of the element.
        line: usize,
        /// What was wrong.
        reason: String,
    },
    /// An `<inertial>` element that could not be read (no `<mass value>`,
    /// a negative or non-finite mass, a malformed or non-finite `<origin>`):
    /// skipped, so its link counts as massless in
    /// [`Model::total_mass`](super::Model::total_mass) and the centre of
    /// mass. A second `<inertial>` in one link is
    /// [`ModelWarning::RepeatedElement`] (the first is used, as urdfdom
    /// does).
    InertialSkipped {
        /// Link name.
        link: String,
        /// Line of the element, when read from text (`None` from urdf-rs).
        line: Option<usize>,
        /// What was wrong.
        reason: String,
    },
}

impl Eq for ModelWarning {}

impl std::fmt::Display for ModelWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::CollisionSkipped { link, line, reason } => {
                write!(
                    f,
                    "line {line}: a <collision> of link `{link}` skipped: {reason}"
                )
            }
            Self::InertialSkipped { link, line, reason } => {
                if let Some(line) = line {
                    write!(f, "line {line}: ")?;
                }
                write!(
                    f,
                    "the <inertial> of link `{link}` skipped (the link counts as massless): {reason}"
                )
            }
            Self::ZeroAxis { joint } => {
                write!(f, "joint `{joint}` has a zero axis: it never moves")
            }
            Self::VelocityLimitNotGiven { joint } => {
                write!(f, "joint `{joint}` has no (or a zero) velocity limit")
            }
            Self::ZeroRangeLimits { joint } => {
                write!(
                    f,
                    "joint `{joint}` has lower == upper: the position limits lock it"
                )
            }
            Self::QuaternionIgnored { joint, line } => write!(
                f,
                "line {line}: quat_xyzw of joint `{joint}` ignored (needs URDF version 1.1)"
            ),
            Self::RepeatedElement { element, line } => {
                write!(
                    f,
                    "line {line}: repeated {element} ignored (the first one is used)"
                )
            }
            Self::ReversedLimits {
                joint,
                lower,
                upper,
            } => write!(
                f,
                "joint `{joint}` has lower above upper: loaded as the range they span, [{lower}, {upper}]"
            ),
            Self::MimicLimitsConflict {
                follower,
                leader,
                follower_lower,
                follower_upper,
                leader_lower,
                leader_upper,
            } => write!(
                f,
                "mimic joint `{follower}`'s limits [{follower_lower}, {follower_upper}] leave no value of \
                 its leader `{leader}` in [{leader_lower}, {leader_upper}]: the follower's limits are dropped"
            ),
            Self::MissingRobotName => write!(f, "the <robot> element has no name"),
        }
    }
}
