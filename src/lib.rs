//! Hierarchical quadratic programming (HQP) inverse kinematics.
//!
//! Every control tick, [`solver::Hqp`] turns a stack of prioritised tasks
//! into joint velocities: level 1 is achieved as well as it can be, level 2
//! as well as it can be without disturbing level 1, and so on, with hard
//! constraints (joint limits) that hold at every level whatever the targets,
//! and a failure that costs only its own level and the ones below.
//!
//! # Quick start
//!
//! A 7-DOF arm (the Franka Emika Panda, `data/panda_arm.urdf` in the
//! repository) reaches a pose, with a posture task below using the seventh
//! degree of freedom. `examples/reach.rs` is the full program.
//!
//! ```
//! use std::{f64::consts::PI, sync::Arc};
//! use hqp::prelude::*;
//!
//! # let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/data/panda_arm.urdf");
//! let model = Arc::new(Model::from_urdf_file(urdf)?); // 7 joints
//! let tcp = model.frame_id("panda_hand_tcp")?;
//! let mut q = vec![0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
//! let target = Isometry3::from_parts(
//!     Translation3::new(0.45, 0.2, 0.35), // [m], base frame
//!     UnitQuaternion::from_euler_angles(PI, 0.0, 0.5), // pointing down
//! );
//!
//! let mut builder = Hqp::builder(&model);
//! builder.constraint(0, JointPositionLimit::from_model(&model));
//! builder.constraint(0, JointVelocityLimit::from_model(&model)?);
//! let reach = builder.task(0, FramePoseTask::new(tcp, target)?.with_gain(10.0)?);
//! builder.task(1, PostureTask::new(&q)?); // what the 7th joint is left for
//! let mut hqp = builder.build(HqpSettings::default())?; // checks every task
//!
//! let mut state = KinematicState::new(model.clone());
//! let (mut v, mut next) = (vec![0.0; model.nv()], vec![0.0; model.nq()]);
//! for _ in 0..1000 {
//!     // 2 s at 500 Hz; nothing here allocates
//!     state.update(&q)?;
//!     hqp.solve(&state, 0.002, &mut v)?;
//!     model.integrate(&q, &v, 0.002, &mut next)?;
//!     std::mem::swap(&mut q, &mut next);
//! }
//! // The pose error [m, rad] as the last solve saw it.
//! assert!(hqp.task_error_norm(reach)? < 1e-3);
//! # Ok::<(), hqp::Error>(())
//! ```
//!
//! # What is where
//!
//! * [`model`]: a kinematic tree from URDF (floating bases, mimic joints,
//!   joint groups), forward kinematics and frame, point and relative
//!   Jacobians without allocation per tick.
//! * [`tasks`]: the [`Task`](tasks::Task) trait and the tasks: frame pose,
//!   position and orientation, relative pose and position, posture, the
//!   distance between two shapes, and the surgical ones (remote centre of
//!   motion, insertion depth, image point).
//! * [`constraints`]: joint position, velocity and acceleration limits, the
//!   insertion depth, distances between shapes (collision avoidance, self
//!   collision), keeping a point in view, and the
//!   [`Constraint`](constraints::Constraint) trait.
//! * [`geometry`]: shapes fixed on model frames (spheres, capsules, lines,
//!   planes, boxes, cylinders, convex hulls of meshes), their distances,
//!   witness points and distance Jacobians, a URDF's collision elements
//!   with their meshes, SRDF allowed-collision matrices.
//! * [`solver`]: the hierarchy, its settings, its per-level report and the
//!   standalone dense QP solver.
//! * `bcap` (feature `bcap`): Denso's b-CAP protocol and, with `bcap-sim`,
//!   a simulated RC8 controller.
//! * `batch` (feature `batch`): many independent reach problems solved in
//!   parallel.
//! * `trial` (feature `trial`): the seed paper's endoscope trial, its
//!   validated scenario file and its run loop.
//! * [`prelude`] for one glob import, [`Error`] for one error type.
//!
//! # Cargo features
//!
//! | feature | default | what it adds |
//! |---|---|---|
//! | `clarabel` | yes | `BackendKind::Clarabel`, the interior-point QP backend |
//! | `urdf-rs` | yes | `Model::from_urdf_robot` for robots parsed by urdf-rs |
//! | `bcap` | yes | the b-CAP codec, client and slave-mode session |
//! | `bcap-sim` | yes | the simulated RC8 b-CAP server (implies `bcap`) |
//! | `trial` | yes | the endoscope trial (`serde`, `serde_json`) |
//! | `batch` | yes | `hqp::batch`, reach problems in parallel (`rayon`) |
//! | `osqp` | no | `BackendKind::Osqp`, the seed paper's solver (needs cmake) |
//!
//! With `default-features = false` the crate is the model, the tasks, the
//! constraints and the dense solver alone.
//!
//! # Conventions
//!
//! * SI units (m, rad, s); pixels where a doc says \[px\].
//! * Poses are `base_from_frame` ([`nalgebra::Isometry3`]).
//! * Jacobians are `6 x nv`, linear rows first; a twist is `[v; w]`.
//! * A task asks for `J v = -gain * e`: its error decays as
//!   `e(0) exp(-gain t)` when achieved ([`tasks`]).
//! * `q` has `nq` entries and `v` has `nv` (they differ for floating bases
//!   and continuous joints kept as angles); integrate with
//!   [`Model::integrate`](model::Model::integrate).
//!
//! # Geometry types
//!
//! Points, rotations and rigid transforms use [`nalgebra`]'s fixed-size types
//! (`Vector3<f64>`, `UnitQuaternion<f64>`, `Isometry3<f64>`): they live on the
//! stack, never allocate, and are what most Rust robotics crates already
//! exchange. `faer` has no fixed-size types; it is used for the run-time-sized
//! linear algebra (Jacobians with `nv` columns, stacked task matrices,
//! nullspace bases), always through views over buffers allocated at set-up.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub use faer;
pub use nalgebra;

#[cfg(feature = "batch")]
pub mod batch;
#[cfg(feature = "bcap")]
pub mod bcap;
pub mod constraints;
mod error;
pub mod geometry;
pub mod io;
pub mod model;
pub mod prelude;
pub mod solver;
pub mod tasks;
#[cfg(feature = "trial")]
pub mod trial;

pub use error::{Error, Result};

/// The README's code blocks, compiled and run as doc tests (not rendered).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
