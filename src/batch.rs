//! Many independent inverse-kinematics problems on one model, solved to
//! convergence across all cores (feature `batch`, rayon): retargeting a
//! dataset, a reachability map, a port-placement study.
//!
//! Each problem is a start configuration and a target pose for one frame.
//! Each worker thread builds one hierarchy once and reuses it for every
//! problem it takes (nothing is rebuilt per problem):
//!
//! * level 0: the joint position limits (hard) and the frame's pose
//!   (`FramePoseTask`, gain `1`: with a step of `dt = 1` each iteration is
//!   a damped Gauss-Newton step on the pose error, clipped to the limits);
//! * level 1: a posture towards the start (the redundancy resolved towards
//!   where the robot was).
//!
//! A problem has converged when the position error is at most
//! [`ReachSettings::position_tolerance`] \[m\] and the rotation angle of the
//! orientation error at most [`ReachSettings::orientation_tolerance`]
//! \[rad\]; it stops there or after [`ReachSettings::max_iterations`].
//! Each problem starts cold ([`Hqp::reset_warm_start`]): its answer is the
//! same, to the bit, whatever the number of threads, the other problems of
//! the batch and how the batch is split (into chunks for a cluster, say),
//! converged or not.
//!
//! # Example
//!
//! ```
//! use std::sync::Arc;
//! use hqp::batch::{ReachProblem, ReachSettings, reach_batch};
//! use hqp::model::{KinematicState, Model};
//!
//! let model = Arc::new(Model::from_urdf_file("data/panda_arm.urdf")?);
//! let tcp = model.frame_id("panda_hand_tcp")?;
//! let start = vec![0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
//! // Targets: poses the arm has at nearby configurations.
//! let mut state = KinematicState::new(model.clone());
//! let problems: Vec<ReachProblem> = (0..100)
//!     .map(|i| {
//!         let mut q = start.clone();
//!         q[0] += 0.004 * i as f64;
//!         q[3] += 0.003 * i as f64;
//!         state.update(&q).unwrap();
//!         ReachProblem::new(start.clone(), *state.frame_pose(tcp).unwrap())
//!     })
//!     .collect();
//! let results = reach_batch(&model, &problems, &ReachSettings::new(tcp))?;
//! assert!(results.iter().all(|r| r.converged));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::Arc;

use nalgebra::Isometry3;
use rayon::prelude::*;

use crate::constraints::JointPositionLimit;
use crate::model::{FrameId, KinematicState, Model, ModelError};
use crate::solver::{Hqp, HqpSettings, SolveError, TaskHandle};
use crate::tasks::{FramePoseTask, PostureTask, TaskError};

/// One problem: where the robot starts and where the frame must go.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachProblem {
    /// The start configuration (`nq` entries) \[rad\], \[m\].
    pub start: Vec<f64>,
    /// The frame's target pose, base frame (`base_from_frame`).
    pub target: Isometry3<f64>,
}

impl ReachProblem {
    /// A problem from `start` to `target`.
    pub fn new(start: Vec<f64>, target: Isometry3<f64>) -> Self {
        Self { start, target }
    }
}

/// How the batch solves.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachSettings {
    /// The frame that must reach each target.
    pub frame: FrameId,
    /// Converged at a position error of at most this \[m\] (default 1e-5).
    pub position_tolerance: f64,
    /// ... and an orientation error angle of at most this \[rad\] (default
    /// 1e-4).
    pub orientation_tolerance: f64,
    /// Iterations before a problem is given up (default 50).
    pub max_iterations: usize,
    /// Worker threads (`None`: rayon's global pool, one per core).
    pub threads: Option<usize>,
    /// The hierarchy's settings.
    pub solver: HqpSettings,
}

impl ReachSettings {
    /// Defaults for `frame`.
    pub fn new(frame: FrameId) -> Self {
        Self {
            frame,
            position_tolerance: 1e-5,
            orientation_tolerance: 1e-4,
            max_iterations: 50,
            threads: None,
            solver: HqpSettings::default(),
        }
    }

    /// Uses `threads` worker threads.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = Some(threads);
        self
    }
}

/// One problem's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachResult {
    /// The configuration reached (`nq` entries).
    pub q: Vec<f64>,
    /// Whether both tolerances were met.
    pub converged: bool,
    /// Iterations taken.
    pub iterations: usize,
    /// Final position error \[m\].
    pub position_error: f64,
    /// Final orientation error angle \[rad\].
    pub orientation_error: f64,
}

/// A batch that cannot be solved at all (a single problem that does not
/// converge is an honest `converged: false`, not an error).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BatchError {
    /// A settings value out of range.
    #[error("invalid batch setting `{field}`: {reason}")]
    InvalidSettings {
        /// The field.
        field: &'static str,
        /// What is required.
        reason: &'static str,
    },
    /// Problem `index` is malformed (a start of the wrong length or
    /// outside the limits, a non-finite target).
    #[error("problem {index}: {reason}")]
    InvalidProblem {
        /// The problem's index.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// The hierarchy could not be built or solved (a frame of another
    /// model).
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// A task could not be made.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// A kinematic query failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
}

/// Solves every problem of `problems` (see the module docs), in parallel;
/// results in the problems' order.
///
/// # Errors
/// [`BatchError`] for settings out of range, a malformed problem (checked
/// before any is solved), a frame of another model.
pub fn reach_batch(
    model: &Arc<Model>,
    problems: &[ReachProblem],
    settings: &ReachSettings,
) -> Result<Vec<ReachResult>, BatchError> {
    check(model, problems, settings)?;
    // One worker's hierarchy, built before the pool runs (so a build
    // error is returned, not raised in a worker).
    Worker::new(model, settings)?;
    let run = || {
        problems
            .par_iter()
            .map_init(
                || Worker::new(model, settings).ok(),
                |worker, p| match worker {
                    Some(w) => w.solve(p, settings),
                    None => Err(BatchError::Pool("a worker could not build".into())),
                },
            )
            .collect::<Result<Vec<_>, _>>()
    };
    match settings.threads {
        None => run(),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| BatchError::Pool(e.to_string()))?
            .install(run),
    }
}

fn check(
    model: &Model,
    problems: &[ReachProblem],
    settings: &ReachSettings,
) -> Result<(), BatchError> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(settings.position_tolerance) {
        return Err(BatchError::InvalidSettings {
            field: "position_tolerance",
            reason: "must be finite and > 0 [m]",
        });
    }
    if !positive(settings.orientation_tolerance) {
        return Err(BatchError::InvalidSettings {
            field: "orientation_tolerance",
            reason: "must be finite and > 0 [rad]",
        });
    }
    if settings.max_iterations == 0 || settings.max_iterations > 100_000 {
        return Err(BatchError::InvalidSettings {
            field: "max_iterations",
            reason: "must be between 1 and 100000",
        });
    }
    if settings.threads.is_some_and(|t| t == 0 || t > 4096) {
        return Err(BatchError::InvalidSettings {
            field: "threads",
            reason: "must be between 1 and 4096",
        });
    }
    for (index, p) in problems.iter().enumerate() {
        let invalid = |reason: String| BatchError::InvalidProblem { index, reason };
        model
            .check_configuration(&p.start)
            .map_err(|e| invalid(e.to_string()))?;
        let finite = p.target.translation.vector.iter().all(|v| v.is_finite())
            && p.target.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(invalid("the target pose is not finite".into()));
        }
    }
    Ok(())
}

/// A worker thread's hierarchy and buffers.
struct Worker {
    hqp: Hqp,
    state: KinematicState,
    pose: TaskHandle<FramePoseTask>,
    posture: TaskHandle<PostureTask>,
    qdot: Vec<f64>,
    next: Vec<f64>,
}

impl Worker {
    fn new(model: &Arc<Model>, settings: &ReachSettings) -> Result<Self, BatchError> {
        let mut b = Hqp::builder(model);
        b.constraint(0, JointPositionLimit::from_model(model));
        let pose = b.task(
            0,
            FramePoseTask::new(settings.frame, Isometry3::identity())?.with_gain(1.0)?,
        );
        let posture = b.task(1, PostureTask::new(&model.neutral())?.with_gain(1.0)?);
        let hqp = b.build(settings.solver)?;
        Ok(Self {
            hqp,
            state: KinematicState::new(model.clone()),
            pose,
            posture,
            qdot: vec![0.0; model.nv()],
            next: vec![0.0; model.nq()],
        })
    }

    fn solve(&mut self, p: &ReachProblem, s: &ReachSettings) -> Result<ReachResult, BatchError> {
        // Each problem from a cold start: its answer does not depend on
        // which problems the worker solved before, so it does not depend
        // on the number of threads or how the batch is split.
        self.hqp.reset_warm_start();
        self.hqp.task_mut(self.pose)?.set_target(p.target)?;
        self.hqp.task_mut(self.posture)?.set_target(&p.start)?;
        let mut q = p.start.clone();
        let mut iterations = 0;
        loop {
            self.state.update(&q)?;
            let pose = self.state.frame_pose(s.frame)?;
            let error = p.target.inverse() * pose;
            let (position_error, orientation_error) =
                (error.translation.vector.norm(), error.rotation.angle());
            let converged = position_error <= s.position_tolerance
                && orientation_error <= s.orientation_tolerance;
            if converged || iterations == s.max_iterations {
                return Ok(ReachResult {
                    q,
                    converged,
                    iterations,
                    position_error,
                    orientation_error,
                });
            }
            self.hqp.solve(&self.state, 1.0, &mut self.qdot)?;
            self.state
                .model()
                .integrate(&q, &self.qdot, 1.0, &mut self.next)?;
            std::mem::swap(&mut q, &mut self.next);
            iterations += 1;
        }
    }
}
