//! The whole-body cases of `benches/whole_body.rs`, shared with the tests
//! that check them (`tests/whole_body_cascade.rs`): a 29-joint humanoid on a
//! free flyer, and serial chains of any length with 1 to 8 levels, targets
//! compatible or conflicting. Each case is a closed loop at 500 Hz: a
//! [`Case::tick`] updates the kinematics, solves the hierarchy and
//! integrates `q`, so consecutive ticks see what a control loop sees.

use std::sync::Arc;

use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
use hqp::model::{KinematicState, Model, RootJoint, UrdfOptions};
use hqp::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use hqp::solver::{Hqp, HqpSettings, LevelInfo, TaskHandle};
use hqp::tasks::{FramePoseTask, FramePositionTask, PostureTask};

/// Control period \[s\] (500 Hz).
pub const DT: f64 = 0.002;

/// The kinematic skeleton of the Unitree G1 (29 joints), generated from
/// example-robot-data by `benches/fixtures/generate_skeletons.py`.
pub const G1_URDF: &str = include_str!("../fixtures/g1_29dof.urdf");

/// The kinematic skeleton of the UR5, generated the same way.
pub const UR5_URDF: &str = include_str!("../fixtures/ur5.urdf");

/// A closed-loop case: a hierarchy, its state, and `q` integrated each tick.
pub struct Case {
    /// Case name, as in the bench ids.
    pub name: String,
    /// The hierarchy.
    pub hqp: Hqp,
    /// The kinematic state at `q`.
    pub state: KinematicState,
    /// Configuration \[rad\], \[m\].
    pub q: Vec<f64>,
    /// The last tick's joint velocity \[rad/s\], \[m/s\].
    pub qdot: Vec<f64>,
    next: Vec<f64>,
    /// Ticks run so far.
    pub ticks: usize,
    /// A pose task whose target moves through `targets`, one every
    /// `RETARGET` ticks (the UR5 reach).
    retarget: Option<(TaskHandle<FramePoseTask>, Vec<Isometry3<f64>>)>,
}

/// Ticks between two targets of a retargeted case.
pub const RETARGET: usize = 100;

impl Case {
    fn new(name: String, hqp: Hqp, state: KinematicState, q: Vec<f64>) -> Self {
        let nv = state.dof();
        let nq = q.len();
        Self {
            name,
            hqp,
            state,
            q,
            qdot: vec![0.0; nv],
            next: vec![0.0; nq],
            ticks: 0,
            retarget: None,
        }
    }

    /// One control tick: kinematics at `q`, the hierarchy solve, then
    /// `q <- q (+) DT qdot`. Allocates nothing.
    pub fn tick(&mut self) -> &[LevelInfo] {
        if let Some((handle, targets)) = &self.retarget {
            if self.ticks % RETARGET == 0 {
                let target = targets[(self.ticks / RETARGET) % targets.len()];
                let task = self.hqp.task_mut(*handle).expect("own handle");
                task.set_target(target).expect("finite target");
            }
        }
        self.ticks += 1;
        self.state.update(&self.q).expect("finite q");
        let info = self
            .hqp
            .solve(&self.state, DT, &mut self.qdot)
            .expect("solve");
        self.state
            .model()
            .integrate(&self.q, &self.qdot, DT, &mut self.next)
            .expect("integrate");
        std::mem::swap(&mut self.q, &mut self.next);
        info
    }
}

fn limits(b: &mut hqp::solver::HqpBuilder, model: &Model) {
    b.constraint(0, JointPositionLimit::from_model(model));
    b.constraint(
        0,
        JointVelocityLimit::from_model(model).expect("velocity limits"),
    );
}

/// The G1 humanoid on a free flyer (nv 35): level 1 both feet's SE(3)
/// poses held where they start, level 2 the right hand's pose 0.25 m
/// forward, 0.1 m up and turned, level 3 a posture; hard position and
/// velocity limits at level 1.
pub fn humanoid(settings: HqpSettings) -> Case {
    let model = Arc::new(
        Model::from_urdf_str_with_options(
            G1_URDF,
            &UrdfOptions::new().with_root_joint(RootJoint::FreeFlyer),
        )
        .expect("G1 model"),
    );
    let mut q = vec![0.0; model.nq()];
    q[2] = 0.75;
    q[6] = 1.0;
    for joint in model.joints() {
        let value = match joint.name.as_str() {
            n if n.ends_with("hip_pitch_joint") => -0.3,
            n if n.ends_with("knee_joint") => 0.6,
            n if n.ends_with("ankle_pitch_joint") => -0.3,
            "left_shoulder_roll_joint" => 0.3,
            "right_shoulder_roll_joint" => -0.3,
            n if n.ends_with("elbow_joint") => 0.8,
            _ => continue,
        };
        q[joint.q_range().start] = value;
    }
    let mut state = KinematicState::new(model.clone());
    state.update(&q).expect("q");
    let frame = |name: &str| model.frame_id(name).expect(name);
    let (left, right, hand) = (
        frame("left_ankle_roll_link"),
        frame("right_ankle_roll_link"),
        frame("right_rubber_hand"),
    );
    let pose = |f| *state.frame_pose(f).expect("pose");
    let mut b = Hqp::builder(&model);
    for foot in [left, right] {
        b.task(
            0,
            FramePoseTask::new(foot, pose(foot))
                .unwrap()
                .with_gain(10.0)
                .unwrap(),
        );
    }
    let reach = Isometry3::from_parts(
        Translation3::new(0.25, 0.0, 0.1),
        UnitQuaternion::from_euler_angles(0.0, -0.5, 0.3),
    ) * pose(hand);
    b.task(
        1,
        FramePoseTask::new(hand, reach)
            .unwrap()
            .with_gain(5.0)
            .unwrap(),
    );
    b.task(2, PostureTask::new(&q).unwrap().with_gain(1.0).unwrap());
    limits(&mut b, &model);
    let hqp = b.build(settings).expect("hierarchy");
    Case::new("humanoid_g1".into(), hqp, state, q)
}

/// A serial chain of `n` revolute joints (axes z, y, x repeating), 1.2 m
/// long, limits +-2 rad and 2 rad/s.
pub fn chain_model(n: usize) -> Model {
    let step = 1.2 / n as f64;
    let mut xml = String::from("<robot name=\"chain\"><link name=\"l0\"/>");
    for i in 0..n {
        let axis = ["0 0 1", "0 1 0", "1 0 0"][i % 3];
        let z = if i == 0 { 0.0 } else { step };
        xml += &format!(
            "<link name=\"l{}\"/><joint name=\"j{i:03}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{}\"/><origin xyz=\"0 0 {z}\"/><axis xyz=\"{axis}\"/><limit lower=\"-2\" upper=\"2\" velocity=\"2\" effort=\"1\"/></joint>",
            i + 1,
            i + 1
        );
    }
    xml += &format!(
        "<link name=\"tip\"/><joint name=\"tip_joint\" type=\"fixed\"><parent link=\"l{n}\"/><child link=\"tip\"/><origin xyz=\"0 0 {step}\"/></joint></robot>"
    );
    Model::from_urdf_str(&xml).expect("chain")
}

/// A chain of `n` DOF with `levels` levels: level 1 the tip's pose, levels
/// 2 .. `levels - 1` the positions of frames spread along the chain, the
/// last level (from 2 levels on) a posture. With `conflicting`, the
/// intermediate targets are pulled 0.3 m sideways from where the tip's
/// solution puts them and the posture asks for +1.5 rad at every joint, so
/// the lower levels fight the tip and most joints sit at a velocity bound;
/// otherwise every target is the pose of one configuration, reachable by
/// all levels at once. Hard position and velocity limits at level 1.
pub fn chain(n: usize, levels: usize, conflicting: bool, settings: HqpSettings) -> Case {
    chain_with(
        &ChainSpec {
            n,
            levels,
            conflicting,
            phase: 0.0,
            pull: 0.3,
            keep: levels,
        },
        settings,
    )
}

/// A chain case in full (see [`chain`]).
#[derive(Debug, Clone, Copy)]
pub struct ChainSpec {
    /// Joints.
    pub n: usize,
    /// Levels of the full hierarchy (>= 1).
    pub levels: usize,
    /// Lower levels pulled away from the tip's solution.
    pub conflicting: bool,
    /// Phase of the start and goal configurations \[rad\] (0 in the bench).
    pub phase: f64,
    /// How far conflicting intermediate targets are pulled sideways \[m\].
    pub pull: f64,
    /// Build only the first `keep` levels (<= `levels`) of the hierarchy, as
    /// they are in the full one: the reference for strict priority.
    pub keep: usize,
}

/// The case of `spec`.
pub fn chain_with(spec: &ChainSpec, settings: HqpSettings) -> Case {
    let &ChainSpec {
        n,
        levels,
        conflicting,
        phase,
        pull,
        keep,
    } = spec;
    assert!(levels >= 1 && keep >= 1 && keep <= levels);
    let model = Arc::new(chain_model(n));
    let start: Vec<f64> = (0..n)
        .map(|i| 0.3 * (0.9 * i as f64 + phase).sin())
        .collect();
    let goal: Vec<f64> = (0..n)
        .map(|i| {
            0.3 * (0.9 * i as f64 + phase).sin()
                + 0.4 * (0.5 * i as f64 + 2.0 * phase).cos() / (1.0 + i as f64 / 8.0)
        })
        .collect();
    let mut at_goal = KinematicState::new(model.clone());
    at_goal.update(&goal).expect("goal");
    let tip = model.frame_id("tip").expect("tip");
    let mut b = Hqp::builder(&model);
    b.task(
        0,
        FramePoseTask::new(tip, *at_goal.frame_pose(tip).unwrap())
            .unwrap()
            .with_gain(5.0)
            .unwrap(),
    );
    let middle = levels.saturating_sub(2);
    for j in 0..middle {
        if 1 + j >= keep {
            break;
        }
        let link = ((j + 1) * n) / (middle + 1);
        let frame = model.frame_id(&format!("l{link}")).expect("link");
        let mut target = at_goal.frame_pose(frame).unwrap().translation.vector;
        if conflicting {
            target += Vector3::new(0.0, if j % 2 == 0 { pull } else { -pull }, 0.0);
        }
        b.task(
            1 + j,
            FramePositionTask::new(frame, target)
                .unwrap()
                .with_gain(5.0)
                .unwrap(),
        );
    }
    if levels >= 2 && keep == levels {
        let posture: Vec<f64> = if conflicting {
            vec![1.5; n]
        } else {
            goal.clone()
        };
        b.task(
            levels - 1,
            PostureTask::new(&posture).unwrap().with_gain(5.0).unwrap(),
        );
    }
    limits(&mut b, &model);
    let hqp = b.build(settings).expect("hierarchy");
    let mut state = KinematicState::new(model.clone());
    state.update(&start).expect("start");
    let kind = if conflicting {
        "conflicting"
    } else {
        "compatible"
    };
    Case::new(
        format!("chain_{n}dof_{levels}_levels_{kind}"),
        hqp,
        state,
        start,
    )
}

/// Every chain case of the bench: 24, 48 and 96 DOF; 1, 2, 4 and 8 levels;
/// compatible, and conflicting from 2 levels on.
pub fn chain_cases() -> Vec<(usize, usize, bool)> {
    let mut cases = Vec::new();
    for n in [24, 48, 96] {
        for levels in [1, 2, 4, 8] {
            cases.push((n, levels, false));
            if levels >= 2 {
                cases.push((n, levels, true));
            }
        }
    }
    cases
}

/// 1000 collision spheres (radius 3 mm, 20 along each 24 mm link of a
/// 50-DOF chain), one self-collision set of 32 rows keeping 5 mm (pairs
/// within 2 cm get a row), with hard
/// position and velocity limits at level 1; the tip's position at level 2,
/// a posture at level 3. The chain starts coiled, so dozens of pairs are
/// inside the detection distance.
pub fn spheres_1000(settings: HqpSettings) -> Case {
    use hqp::constraints::CollisionConstraint;
    use hqp::geometry::{AllowedCollisions, NamedShape, Shape};
    use hqp::tasks::FramePoint;
    let n = 50;
    let model = Arc::new(chain_model(n));
    let mut shapes = Vec::with_capacity(1000);
    for name in model.frame_names() {
        let frame = model.frame_id(name).expect("frame");
        if model.frame_joint(frame).expect("frame").is_none() {
            continue;
        }
        for k in 0..20 {
            let along = 1.2 / n as f64 * k as f64 / 20.0;
            let p = FramePoint::new(frame, Vector3::new(0.0, 0.0, along));
            shapes.push(NamedShape::new(
                format!("{name}_{k}"),
                Shape::sphere(p, 0.003).expect("sphere"),
            ));
        }
    }
    assert_eq!(shapes.len(), 1000, "one joint per link");
    let set =
        CollisionConstraint::self_collision(&model, shapes, &AllowedCollisions::new(), 32, 0.005)
            .expect("collision set")
            // Links are 24 mm long: the default 5 cm detection margin would
            // reach three links along the chain; 2 cm keeps it local.
            .with_detection_distance(0.02)
            .expect("detection distance");
    let q: Vec<f64> = (0..n)
        .map(|i| if i % 2 == 0 { 0.6 } else { -0.4 })
        .collect();
    let mut state = KinematicState::new(model.clone());
    state.update(&q).expect("q");
    let tip = model.tip().expect("tip");
    let target =
        state.frame_pose(tip).expect("tip").translation.vector + Vector3::new(0.1, 0.1, -0.1);
    let mut b = Hqp::builder(&model);
    limits(&mut b, &model);
    b.constraint(0, set);
    b.task(1, FramePositionTask::new(tip, target).expect("target"));
    b.task(2, PostureTask::new(&q).expect("posture"));
    let hqp = b.build(settings).expect("hierarchy");
    Case::new("spheres_1000_collision".into(), hqp, state, q)
}

/// The UR5 five-pose reach: level 1 the tool's pose, level 2 a posture,
/// hard position and velocity limits; the target moves to the next of five
/// poses every [`RETARGET`] ticks.
pub fn ur5(settings: HqpSettings) -> Case {
    let model = Arc::new(Model::from_urdf_str(UR5_URDF).expect("UR5 model"));
    let q = vec![0.0, -1.2, 1.5, -1.9, -1.57, 0.0];
    let mut state = KinematicState::new(model.clone());
    state.update(&q).expect("q");
    let tool = model.frame_id("tool0").expect("tool0");
    let targets: Vec<_> = (0..5).map(|i| ur5_pose(&state, i)).collect();
    let mut b = Hqp::builder(&model);
    let handle = b.task(
        0,
        FramePoseTask::new(tool, targets[0])
            .unwrap()
            .with_gain(10.0)
            .unwrap(),
    );
    b.task(1, PostureTask::new(&q).unwrap());
    limits(&mut b, &model);
    let hqp = b.build(settings).expect("hierarchy");
    let mut case = Case::new("ur5_reach".into(), hqp, state, q);
    case.retarget = Some((handle, targets));
    case
}

/// Target `i` (mod 5) of the UR5 reach: the start pose of `tool0` moved by
/// up to 0.2 m and turned by up to 0.4 rad.
fn ur5_pose(start: &KinematicState, i: usize) -> Isometry3<f64> {
    let tool = start.model().frame_id("tool0").expect("tool0");
    let offsets = [
        (0.15, 0.0, 0.1, 0.0),
        (0.0, 0.2, 0.0, 0.3),
        (-0.1, 0.1, -0.15, -0.2),
        (0.1, -0.2, 0.05, 0.4),
        (0.0, 0.0, 0.2, 0.0),
    ];
    let (x, y, z, a) = offsets[i % 5];
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(a, 0.0, 0.0),
    ) * start.frame_pose(tool).expect("tool pose")
}
