//! The Panda scene: a Franka Panda (example-robot-data's URDF, its collision
//! meshes as convex hulls, its SRDF's allowed pairs) on a table, its hand
//! sent to targets that would drive it through the table and into its own
//! base. Shared by the example, its test and the benches.

use std::error::Error;
use std::sync::Arc;

use hqp::constraints::{CollisionConstraint, JointPositionLimit, JointVelocityLimit};
use hqp::geometry::{
    AllowedCollisions, MeshPaths, NamedShape, Shape, ShapePair, collision_shapes,
    self_collision_pairs,
};
use hqp::model::{FrameId, KinematicState, Model, UrdfOptions};
use hqp::nalgebra::{Isometry3, Vector3};
use hqp::solver::{ConstraintHandle, Hqp, HqpSettings, TaskHandle};
use hqp::tasks::{FramePositionTask, PostureTask};

/// example-robot-data's files as the test fixtures hold them (Apache-2.0,
/// see `tests/fixtures/collision/README.md`).
pub const PACKAGES: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/collision/example-robot-data"
);

/// Control period \[s\] (500 Hz).
pub const DT: f64 = 0.002;
/// Safe distance between any two checked shapes \[m\].
pub const D_SAFE: f64 = 0.01;
/// Rows of the collision set (the K closest pairs).
pub const ROWS: usize = 16;
/// Seconds per target.
pub const SECONDS_PER_TARGET: f64 = 2.0;

/// Targets in free space, away from the table and the robot (the hand
/// moves 10-25 cm from its ready pose): a tick where no collision row is
/// near its bound, for the benches.
#[allow(dead_code)] // used by benches/whole_body.rs, not by the example
pub const FREE_TARGETS: [[f64; 3]; 3] = [[0.45, 0.2, 0.45], [0.5, -0.15, 0.35], [0.35, 0.0, 0.6]];

/// The Panda's "ready" configuration (7 arm joints, then the finger) \[rad\],
/// \[m\].
pub const READY: [f64; 8] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.02];

/// The hand's targets, base frame \[m\]: 15 cm under the table top, into
/// the robot's own first link, then back up.
pub const TARGETS: [[f64; 3]; 3] = [[0.55, 0.0, -0.15], [0.05, 0.0, 0.25], [0.4, 0.3, 0.5]];

/// The robot, its shapes and the table.
pub struct Scene {
    /// The Panda, fixed base, fingers mimicked.
    pub model: Arc<Model>,
    /// The robot's collision shapes (`<link>_<index>`).
    pub shapes: Vec<NamedShape>,
    /// Each shape's link.
    pub links: Vec<FrameId>,
    /// The SRDF's allowed pairs.
    pub allowed: AllowedCollisions,
    /// The table: a box under the robot's workspace, top at z = 0.
    pub table: NamedShape,
    /// The hand frame.
    pub hand: FrameId,
}

/// Loads the Panda and builds its table.
pub fn load() -> Result<Scene, Box<dyn Error>> {
    let robots = format!("{PACKAGES}/robots/panda_description");
    let model = Arc::new(Model::from_urdf_file_with_options(
        format!("{robots}/urdf/panda.urdf"),
        &UrdfOptions::new(),
    )?);
    let found = collision_shapes(
        &model,
        &MeshPaths::new().package("example-robot-data", PACKAGES),
    );
    if let Some(w) = found.warnings.first() {
        return Err(format!(
            "{} collision elements not loaded, first: {w}",
            found.warnings.len()
        )
        .into());
    }
    let allowed = AllowedCollisions::from_srdf_file(format!("{robots}/srdf/panda.srdf"))?;
    // The table in front of the robot: 1.2 x 1.2 m, 5 cm thick, top at z = 0,
    // its near edge 0.1 m in front of the base (the base stands beside it).
    let table = Shape::cuboid(
        model.base(),
        Isometry3::translation(0.75, 0.0, -0.025),
        Vector3::new(1.2, 1.2, 0.05),
    )?;
    Ok(Scene {
        hand: model.frame_id("panda_hand_tcp")?,
        shapes: found.shapes,
        links: found.links,
        allowed,
        table: NamedShape::new("table", table),
        model,
    })
}

impl Scene {
    /// The collision set: self-collision (SRDF pairs allowed) and every
    /// robot shape against the table, [`ROWS`] rows, [`D_SAFE`].
    pub fn collision_set(&self) -> Result<CollisionConstraint, Box<dyn Error>> {
        Ok(CollisionConstraint::self_and_obstacles(
            &self.model,
            self.shapes.clone(),
            vec![self.table.clone()],
            &self.allowed,
            ROWS,
            D_SAFE,
        )?)
    }

    /// Every pair the set checks, each as its own [`ShapePair`] with its
    /// names: the brute-force monitor that measures the true minimum
    /// distance, independent of the set's broadphase and row budget.
    pub fn monitored_pairs(&self) -> Result<Vec<Monitored>, Box<dyn Error>> {
        let plain: Vec<Shape> = self.shapes.iter().map(|s| s.shape.clone()).collect();
        let mut out = Vec::new();
        for (i, j) in self_collision_pairs(&self.model, &plain)? {
            let (li, lj) = (
                self.model.frame_name(self.links[i])?,
                self.model.frame_name(self.links[j])?,
            );
            if self.allowed.allows(li, lj) {
                continue;
            }
            out.push(self.pair(&self.shapes[i], &self.shapes[j])?);
        }
        for (s, link) in self.shapes.iter().zip(&self.links) {
            // The base link stands on the table: one body with the world.
            if *link != self.model.frame_id("panda_link0")? {
                out.push(self.pair(s, &self.table)?);
            }
        }
        Ok(out)
    }

    fn pair(&self, a: &NamedShape, b: &NamedShape) -> Result<Monitored, Box<dyn Error>> {
        let mut p = ShapePair::new(a.shape.clone(), b.shape.clone())?;
        p.prepare(&self.model)?;
        Ok((a.name.clone(), b.name.clone(), p))
    }
}

/// A monitored pair: the two shapes' names and the pair.
pub type Monitored = (String, String, ShapePair);

/// One closed-loop run.
pub struct Run {
    /// The hierarchy.
    pub hqp: Hqp,
    /// The state at `q`.
    pub state: KinematicState,
    /// Configuration.
    pub q: Vec<f64>,
    qdot: Vec<f64>,
    next: Vec<f64>,
    target: TaskHandle<FramePositionTask>,
    targets: [[f64; 3]; 3],
    /// The collision set, when the run has it.
    pub collision: Option<ConstraintHandle<CollisionConstraint>>,
    /// Ticks so far.
    pub ticks: usize,
}

impl Run {
    /// Level 1: joint position and velocity limits (and the collision set
    /// when `with_rows`); level 2: the hand to the current target; level 3:
    /// the ready posture.
    pub fn new(scene: &Scene, with_rows: bool) -> Result<Self, Box<dyn Error>> {
        Self::with_targets(scene, with_rows, TARGETS)
    }

    /// [`Run::new`] with other hand targets (base frame \[m\]).
    pub fn with_targets(
        scene: &Scene,
        with_rows: bool,
        targets: [[f64; 3]; 3],
    ) -> Result<Self, Box<dyn Error>> {
        let model = &scene.model;
        let mut b = Hqp::builder(model);
        b.constraint(0, JointPositionLimit::from_model(model));
        b.constraint(0, JointVelocityLimit::from_model(model)?);
        let collision = if with_rows {
            Some(b.constraint(0, scene.collision_set()?))
        } else {
            None
        };
        let target = b.task(
            1,
            FramePositionTask::new(scene.hand, Vector3::from(targets[0]))?.with_gain(3.0)?,
        );
        b.task(2, PostureTask::new(&READY)?.with_gain(1.0)?);
        let hqp = b.build(HqpSettings::default())?;
        let mut state = KinematicState::new(model.clone());
        state.update(&READY)?;
        Ok(Self {
            hqp,
            state,
            q: READY.to_vec(),
            qdot: vec![0.0; model.nv()],
            next: vec![0.0; model.nq()],
            target,
            targets,
            collision,
            ticks: 0,
        })
    }

    /// One tick: the target of this time, kinematics, solve, integrate.
    pub fn tick(&mut self) -> Result<(), Box<dyn Error>> {
        let per = (SECONDS_PER_TARGET / DT).round() as usize;
        if self.ticks % per == 0 {
            let k = (self.ticks / per).min(self.targets.len() - 1);
            self.hqp
                .task_mut(self.target)?
                .set_target(Vector3::from(self.targets[k]))?;
        }
        self.ticks += 1;
        self.state.update(&self.q)?;
        self.hqp.solve(&self.state, DT, &mut self.qdot)?;
        self.state
            .model()
            .integrate(&self.q, &self.qdot, DT, &mut self.next)?;
        std::mem::swap(&mut self.q, &mut self.next);
        Ok(())
    }

    /// Ticks of a whole run.
    pub fn total_ticks() -> usize {
        (SECONDS_PER_TARGET * TARGETS.len() as f64 / DT).round() as usize
    }
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct Trace {
    /// Whether the collision rows were on.
    pub with_rows: bool,
    /// Time of each tick \[s\].
    pub time: Vec<f64>,
    /// The smallest distance over every monitored pair at each tick \[m\].
    pub min_distance: Vec<f64>,
    /// The run's smallest distance \[m\], its pair and time \[s\].
    pub worst: (f64, String, String, f64),
    /// The same over the robot's self pairs only.
    pub worst_self: (f64, String, String, f64),
    /// The hand's distance to each target when the next one comes \[m\].
    pub target_errors: Vec<f64>,
    /// Most pairs inside the detection distance left without a row at one
    /// tick (0: the row budget was never short).
    pub dropped_max: usize,
    /// Most rows in use at one tick.
    pub rows_used_max: usize,
    /// Pairs whose exact distance the set computed, per tick on average
    /// (the rest were culled by their bounding spheres).
    pub considered_mean: f64,
}

/// Runs the whole scene (every target, [`Run::total_ticks`] ticks, or
/// `ticks` if fewer) with or without the collision rows.
pub fn simulate(scene: &Scene, with_rows: bool, ticks: usize) -> Result<Trace, Box<dyn Error>> {
    let mut run = Run::new(scene, with_rows)?;
    let mut monitor = scene.monitored_pairs()?;
    let ticks = ticks.min(Run::total_ticks());
    let per = (SECONDS_PER_TARGET / DT).round() as usize;
    let mut trace = Trace {
        with_rows,
        time: Vec::with_capacity(ticks),
        min_distance: Vec::with_capacity(ticks),
        worst: (f64::INFINITY, String::new(), String::new(), 0.0),
        worst_self: (f64::INFINITY, String::new(), String::new(), 0.0),
        target_errors: Vec::new(),
        dropped_max: 0,
        rows_used_max: 0,
        considered_mean: 0.0,
    };
    for k in 0..ticks {
        run.tick()?;
        run.state.update(&run.q)?;
        let t = (k + 1) as f64 * DT;
        let mut min = f64::INFINITY;
        for (a, b, pair) in monitor.iter_mut() {
            let d = pair.separation(&run.state)?.distance;
            if d < min {
                min = d;
            }
            if d < trace.worst.0 {
                trace.worst = (d, a.clone(), b.clone(), t);
            }
            if d < trace.worst_self.0 && b != "table" {
                trace.worst_self = (d, a.clone(), b.clone(), t);
            }
        }
        trace.time.push(t);
        trace.min_distance.push(min);
        if let Some(h) = run.collision {
            let set = run.hqp.constraint(h)?;
            trace.dropped_max = trace.dropped_max.max(set.dropped());
            trace.rows_used_max = trace.rows_used_max.max(set.pairs().count());
            trace.considered_mean += set.considered() as f64 / ticks as f64;
        }
        if (k + 1) % per == 0 || k + 1 == ticks {
            let target = TARGETS[(k / per).min(TARGETS.len() - 1)];
            let hand = run.state.frame_pose(scene.hand)?.translation.vector;
            trace
                .target_errors
                .push((hand - Vector3::from(target)).norm());
        }
    }
    Ok(trace)
}
