//! A humanoid keeps its centre of mass over its feet while a hand reaches:
//! PAL Robotics' Talos (`talos_reduced.urdf` of example-robot-data, 32
//! joints and 90.3 kg, under `tests/fixtures/collision/example-robot-data/`
//! with its licence) on a free-flying base.
//!
//! Run: `cargo run --release --example humanoid_com [-- --duration 4 --quiet]`
//!
//! 500 Hz, explicit Euler integration of `q` on the configuration manifold
//! (`Model::integrate`). From the SRDF's half-sitting posture:
//! * level 1: both soles stay where they start (`FramePoseTask` on
//!   `left_sole_link` and `right_sole_link`, gain 10/s), with hard joint
//!   position and velocity limits;
//! * level 2: the centre of mass's x and y (`CenterOfMassTask::horizontal`,
//!   gain 10/s) over the midpoint between the soles, its height free;
//! * level 3: the left hand (`gripper_left_base_link`, `FramePositionTask`,
//!   gain 4/s) goes to a point 0.35 m forward, 0.1 m to the side and
//!   0.35 m down from where it starts, from `REACH_START` on (before that
//!   it holds its start position while the centre of mass settles);
//! * level 4: a posture towards half-sitting (gain 1/s).
//!
//! Reaching forward and down carries mass forward; the centre-of-mass task,
//! above the hand, moves the hips back to keep the balance. Prints, every
//! 0.5 s, the centre of mass's horizontal distance from the support
//! midpoint, the hand's error and the feet's drift; then a summary: the
//! largest distance while the hand reaches, the hand's final error.
//! `--duration S` runs S seconds, 0.002 to 60 (default 4); `--quiet`
//! prints only the summary. A bad argument prints the usage and exits with
//! code 2.

use std::error::Error;
use std::fmt::Write as _;
use std::io::Write as _;
use std::sync::Arc;

use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
use hqp::model::{KinematicState, Model, RootJoint, UrdfOptions};
use hqp::nalgebra::Vector3;
use hqp::solver::{Hqp, HqpSettings, LevelStatus};
use hqp::tasks::{CenterOfMassTask, FramePoseTask, FramePositionTask, PostureTask};

/// Control period \[s\] (500 Hz).
pub const DT: f64 = 0.002;
/// Longest run accepted \[s\].
pub const MAX_DURATION: f64 = 60.0;
/// Default run \[s\].
pub const DEFAULT_DURATION: f64 = 4.0;
/// When the hand starts its reach \[s\].
pub const REACH_START: f64 = 0.5;
/// The URDF, relative to the crate root.
pub const URDF: &str =
    "tests/fixtures/collision/example-robot-data/robots/talos_data/robots/talos_reduced.urdf";
/// The soles.
pub const FEET: [&str; 2] = ["left_sole_link", "right_sole_link"];
/// The reaching hand.
pub const HAND: &str = "gripper_left_base_link";
/// The reach, from the hand's start position, base frame \[m\].
pub const REACH: [f64; 3] = [0.35, 0.1, -0.35];
/// Gains \[1/s\].
pub const FEET_GAIN: f64 = 10.0;
/// See [`FEET_GAIN`].
pub const COM_GAIN: f64 = 10.0;
/// See [`FEET_GAIN`].
pub const HAND_GAIN: f64 = 4.0;
/// See [`FEET_GAIN`].
pub const POSTURE_GAIN: f64 = 1.0;

/// Talos' half-sitting posture (`talos.srdf` of example-robot-data,
/// `group_state half_sitting`) \[rad\]; other joints at 0. The free flyer
/// starts at the SRDF's (0, 0, 1.01927) m, upright.
pub const HALF_SITTING: [(&str, f64); 20] = [
    ("arm_left_1_joint", 0.25847),
    ("arm_left_2_joint", 0.173046),
    ("arm_left_3_joint", -0.0002),
    ("arm_left_4_joint", -0.525366),
    ("arm_left_7_joint", 0.1),
    ("arm_right_1_joint", -0.25847),
    ("arm_right_2_joint", -0.173046),
    ("arm_right_3_joint", 0.0002),
    ("arm_right_4_joint", -0.525366),
    ("arm_right_7_joint", 0.1),
    ("leg_left_3_joint", -0.411354),
    ("leg_left_4_joint", 0.859395),
    ("leg_left_5_joint", -0.448041),
    ("leg_left_6_joint", -0.001708),
    ("leg_right_3_joint", -0.411354),
    ("leg_right_4_joint", 0.859395),
    ("leg_right_5_joint", -0.448041),
    ("leg_right_6_joint", -0.001708),
    ("torso_2_joint", 0.006761),
    ("root_joint", 1.01927),
];

/// One tick.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Time \[s\].
    pub t: f64,
    /// Horizontal distance of the centre of mass from the support midpoint
    /// \[m\].
    pub com_distance: f64,
    /// Height of the centre of mass \[m\].
    pub com_height: f64,
    /// Distance of the hand from its target \[m\].
    pub hand_error: f64,
    /// The larger of the two soles' position drifts from their start \[m\].
    pub feet_drift: f64,
    /// Levels 1 (feet, limits) and 2 (centre of mass) Optimal or
    /// ReducedAccuracy.
    pub balanced_levels_optimal: bool,
}

/// A closed-loop run.
pub struct Run {
    /// The model.
    pub model: Arc<Model>,
    /// One sample per tick.
    pub samples: Vec<Sample>,
    /// The support midpoint (x, y) \[m\], base frame.
    pub midpoint: [f64; 2],
    /// Largest excursion past a joint position limit \[rad\] (0: none).
    pub max_limit_violation: f64,
}

impl Run {
    /// The largest centre-of-mass distance from the midpoint from `t0` on
    /// \[m\].
    pub fn max_com_distance_from(&self, t0: f64) -> f64 {
        self.samples
            .iter()
            .filter(|s| s.t >= t0)
            .map(|s| s.com_distance)
            .fold(0.0, f64::max)
    }
}

/// The start configuration: half-sitting on the free flyer.
pub fn half_sitting(model: &Model) -> Result<Vec<f64>, Box<dyn Error>> {
    let mut q = model.neutral();
    for (name, value) in HALF_SITTING {
        let joint = model.joint(name)?;
        // The root joint's entry is its height (z).
        let index = joint.q_range().start + if name == "root_joint" { 2 } else { 0 };
        q[index] = value;
    }
    Ok(q)
}

/// Runs Talos for `seconds` (0.002 to `MAX_DURATION`).
pub fn simulate(seconds: f64) -> Result<Run, Box<dyn Error>> {
    simulate_with(seconds, true)
}

/// [`simulate`], with the centre-of-mass task on or off (`balance: false`
/// gives it weight 0: the same hierarchy, nothing holds the balance).
pub fn simulate_with(seconds: f64, balance: bool) -> Result<Run, Box<dyn Error>> {
    if !(seconds.is_finite() && (DT..=MAX_DURATION).contains(&seconds)) {
        return Err(format!("duration {seconds} s: choose {DT} to {MAX_DURATION} s").into());
    }
    let options = UrdfOptions::new().with_root_joint(RootJoint::FreeFlyer);
    let path = format!("{}/{URDF}", env!("CARGO_MANIFEST_DIR"));
    let model = Arc::new(Model::from_urdf_file_with_options(path, &options)?);
    let mut q = half_sitting(&model)?;
    model.check_configuration(&q)?;
    let mut state = KinematicState::new(model.clone());
    state.update(&q)?;

    let feet = [model.frame_id(FEET[0])?, model.frame_id(FEET[1])?];
    let hand = model.frame_id(HAND)?;
    let sole_poses = [*state.frame_pose(feet[0])?, *state.frame_pose(feet[1])?];
    let mid = (sole_poses[0].translation.vector + sole_poses[1].translation.vector) / 2.0;
    let hand_start = state.frame_pose(hand)?.translation.vector;
    let hand_target = hand_start + Vector3::from(REACH);

    let mut builder = Hqp::builder(&model);
    for (foot, pose) in feet.iter().zip(&sole_poses) {
        builder.task(
            0,
            FramePoseTask::new(*foot, *pose)?
                .with_gain(FEET_GAIN)?
                .with_orientation_gain(FEET_GAIN)?,
        );
    }
    builder.constraint(0, JointPositionLimit::from_model(&model));
    builder.constraint(0, JointVelocityLimit::from_model(&model)?);
    // The CoM's height is free: the target's z is not used.
    builder.task(
        1,
        CenterOfMassTask::horizontal(Vector3::new(mid.x, mid.y, 0.0))?
            .with_gain(COM_GAIN)?
            .with_weight(if balance { 1.0 } else { 0.0 })?,
    );
    let reach = builder.task(
        2,
        FramePositionTask::new(hand, hand_start)?.with_gain(HAND_GAIN)?,
    );
    builder.task(3, PostureTask::new(&q)?.with_gain(POSTURE_GAIN)?);
    let mut hqp = builder.build(HqpSettings::default())?;

    let ticks = (seconds / DT).round() as usize;
    let mut run = Run {
        model: model.clone(),
        samples: Vec::with_capacity(ticks),
        midpoint: [mid.x, mid.y],
        max_limit_violation: 0.0,
    };
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    let q_of_v = model.q_index_of_v();
    let (mut v, mut next) = (vec![0.0; model.nv()], vec![0.0; model.nq()]);
    let reach_tick = (REACH_START / DT).round() as usize;
    let mut target = hand_start;
    for tick in 0..ticks {
        if tick == reach_tick {
            target = hand_target;
            hqp.task_mut(reach)?.set_target(target)?;
        }
        state.update(&q)?;
        let com = state.center_of_mass()?;
        let hand_error = (state.frame_pose(hand)?.translation.vector - target).norm();
        let mut feet_drift = 0.0f64;
        for (foot, pose) in feet.iter().zip(&sole_poses) {
            let p = state.frame_pose(*foot)?.translation.vector;
            feet_drift = feet_drift.max((p - pose.translation.vector).norm());
        }
        let info = hqp.solve(&state, DT, &mut v)?;
        let balanced_levels_optimal = info[..2].iter().all(|l| {
            matches!(
                l.status,
                LevelStatus::Optimal | LevelStatus::ReducedAccuracy
            )
        });
        for (i, k) in q_of_v.iter().enumerate() {
            if let Some(k) = *k {
                run.max_limit_violation = run
                    .max_limit_violation
                    .max(lower[i] - q[k])
                    .max(q[k] - upper[i]);
            }
        }
        run.samples.push(Sample {
            t: tick as f64 * DT,
            com_distance: ((com.x - mid.x).powi(2) + (com.y - mid.y).powi(2)).sqrt(),
            com_height: com.z,
            hand_error,
            feet_drift,
            balanced_levels_optimal,
        });
        model.integrate(&q, &v, DT, &mut next)?;
        std::mem::swap(&mut q, &mut next);
    }
    Ok(run)
}

const USAGE: &str = "usage: humanoid_com [--duration S] [--quiet]
  --duration S  seconds to run, 0.002 to 60 (default 4)
  --quiet       print only the summary";

/// Parses the arguments (without the program name): `(duration, quiet)`;
/// `Ok(None)` for `--help`.
pub fn parse_args(mut args: impl Iterator<Item = String>) -> Result<Option<(f64, bool)>, String> {
    let (mut duration, mut quiet) = (DEFAULT_DURATION, false);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--duration" => {
                let s = args.next().ok_or("--duration needs a value")?;
                let d: f64 = s.parse().map_err(|e| format!("--duration `{s}`: {e}"))?;
                if !(d.is_finite() && (DT..=MAX_DURATION).contains(&d)) {
                    return Err(format!("--duration `{s}`: choose {DT} to {MAX_DURATION} s"));
                }
                duration = d;
            }
            "--quiet" => quiet = true,
            "--help" | "-h" => return Ok(None),
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(Some((duration, quiet)))
}

fn print(text: &str) -> Result<(), Box<dyn Error>> {
    // `| head` closes the pipe: nothing left to say.
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

#[allow(dead_code)] // tests/humanoid_com_example.rs includes this file for `simulate`
fn main() -> Result<(), Box<dyn Error>> {
    let (duration, quiet) = match parse_args(std::env::args().skip(1)) {
        Ok(Some(options)) => options,
        Ok(None) => return print(&format!("{USAGE}\n")),
        Err(message) => {
            eprintln!("humanoid_com: {message}\n{USAGE}");
            std::process::exit(2);
        }
    };
    let run = simulate(duration)?;
    let mut text = String::new();
    if !quiet {
        writeln!(
            text,
            "humanoid_com: Talos on a free flyer, {} joints + 6, {:.3} kg, {} ticks at {:.0} Hz",
            run.model.nv() - 6,
            run.model.total_mass(),
            run.samples.len(),
            1.0 / DT
        )?;
        writeln!(
            text,
            "level 1: both soles fixed + joint limits; level 2: CoM x, y over the support midpoint ({:.4}, {:.4}) m; level 3: {HAND} reaches {REACH:?} m from {REACH_START} s; level 4: posture",
            run.midpoint[0], run.midpoint[1]
        )?;
        writeln!(
            text,
            "{:>6} {:>14} {:>12} {:>14} {:>14}",
            "t [s]", "CoM xy [mm]", "CoM z [m]", "hand err [mm]", "feet drift [um]"
        )?;
        let every = (0.5 / DT).round() as usize;
        for s in run.samples.iter().step_by(every).chain(run.samples.last()) {
            writeln!(
                text,
                "{:>6.3} {:>14.4} {:>12.4} {:>14.3} {:>14.3}",
                s.t,
                s.com_distance * 1e3,
                s.com_height,
                s.hand_error * 1e3,
                s.feet_drift * 1e6
            )?;
        }
    }
    let last = run.samples.last().ok_or("no tick")?;
    let feet = run.samples.iter().map(|s| s.feet_drift).fold(0.0, f64::max);
    writeln!(
        text,
        "summary: CoM within {:.3} mm of the support midpoint while the hand reaches (from {REACH_START} s; {:.3} mm at the start); hand error at the end {:.3} mm; feet drift at most {:.3} um; joint limits {}; levels 1-2 optimal on {} of {} ticks",
        run.max_com_distance_from(REACH_START) * 1e3,
        run.samples[0].com_distance * 1e3,
        last.hand_error * 1e3,
        feet * 1e6,
        if run.max_limit_violation > 0.0 {
            format!("crossed by {:.1e} rad at most", run.max_limit_violation)
        } else {
            "never crossed".into()
        },
        run.samples
            .iter()
            .filter(|s| s.balanced_levels_optimal)
            .count(),
        run.samples.len()
    )?;
    print(&text)
}
