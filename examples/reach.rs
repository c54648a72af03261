//! A general quick start: a 7-DOF arm (the Franka Emika Panda,
//! `data/panda_arm.urdf`) reaches a sequence of end-effector poses, position
//! and orientation, while a posture below uses the seventh degree of freedom.
//!
//! Run: `cargo run --release --example reach [-- --duration 15 --out target/reach --quiet]`
//!
//! 500 Hz, explicit Euler integration of q. The hand TCP (`panda_hand_tcp`)
//! is given five poses in turn, each for a 3 s slot:
//! * level 1, hard joint position and velocity limits and one
//!   `FramePoseTask` on the hand TCP (SE(3) error, gain 10/s on position
//!   and on orientation);
//! * level 2, a `PostureTask` towards the libfranka start configuration
//!   (gain 0.4/s). It can only act in level 1's nullspace, the arm's
//!   self-motion, which swings the elbow about the shoulder-wrist line.
//!   The arm starts with its elbow swung 0.19 m out to one side.
//!
//! A target is *reached* when the position error is below 1 mm and the
//! orientation error below 1 mrad from then to the end of its slot; the
//! *hold* is the rest of the slot. Prints, per target, the time to reach it,
//! the errors at the end of the slot, the posture error at the start of the
//! slot, when the pose is reached and at the end of the hold (it falls
//! during the hold while the pose stays put), and how far the elbow moved
//! during the hold; then a summary. Writes `errors.svg` (pose errors and
//! posture error over time) to `--out` (default `target/reach`).
//! `--duration S` runs S seconds, 0.002 to 600 (default 15; the targets
//! repeat, and a short run such as `--duration 2` visits only the first);
//! `--quiet` prints only the summary. A bad argument prints the usage and
//! exits with code 2. Output to a closed pipe ends it quietly.

use std::error::Error;
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use hqp::solver::{Hqp, HqpSettings, LevelStatus};
use hqp::tasks::{FramePoseTask, PostureTask};
use plotters::prelude::*;

/// Control period \[s\] (500 Hz).
pub const DT: f64 = 0.002;
/// Time each target is given \[s\].
pub const SLOT: f64 = 3.0;
/// Longest run accepted \[s\].
pub const MAX_DURATION: f64 = 600.0;
/// Reached: position error below this \[m\] ...
pub const POSITION_TOLERANCE: f64 = 1e-3;
/// ... and orientation error below this \[rad\].
pub const ORIENTATION_TOLERANCE: f64 = 1e-3;
/// Pose task gains \[1/s\].
pub const POSITION_GAIN: f64 = 10.0;
/// Pose task gains \[1/s\].
pub const ORIENTATION_GAIN: f64 = 10.0;
/// Posture task gain \[1/s\].
pub const POSTURE_GAIN: f64 = 0.4;
/// The frame that reaches.
pub const TOOL: &str = "panda_hand_tcp";
/// The frame whose motion shows the redundancy (the elbow, joint 4's axis).
pub const ELBOW: &str = "panda_link4";

/// The posture's reference: the libfranka examples' start configuration
/// \[rad\].
pub const Q_COMFORT: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];
/// Where the arm starts \[rad\]: the hand TCP at the pose `Q_COMFORT` gives
/// it (0.307, 0, 0.487) m, pointing down, but the elbow swung 0.19 m to the
/// left (+y) by self-motion (found by holding that pose at level 1 and
/// pushing the elbow at level 2).
pub const Q_START: [f64; 7] = [
    -0.8688818005963268,
    -0.9654485250673183,
    0.5070470965738901,
    -2.328628744710421,
    0.4145513333146185,
    1.4394372919071377,
    0.28025215813913357,
];

/// One target: name, TCP position \[m\] and orientation as URDF-style
/// roll-pitch-yaw \[rad\] (`R = Rz(yaw) Ry(pitch) Rx(roll)`), base frame.
/// Roll pi points the tool's z axis down.
pub const TARGETS: [(&str, [f64; 3], [f64; 3]); 5] = [
    ("far, tilted forward", [0.60, 0.05, 0.35], [PI, -0.5, 0.2]),
    ("right, tilted", [0.50, -0.20, 0.25], [2.8, 0.3, -0.4]),
    ("high, yawed", [0.35, 0.05, 0.60], [PI, 0.3, -0.8]),
    ("left, low, yawed", [0.45, 0.25, 0.30], [PI, 0.0, 0.5]),
    ("centre", [0.40, -0.05, 0.40], [PI, 0.0, 0.3]),
];

/// The pose of target `k` (modulo the number of targets).
pub fn target_pose(k: usize) -> Isometry3<f64> {
    let (_, p, rpy) = TARGETS[k % TARGETS.len()];
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// One tick of the run.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Time \[s\].
    pub t: f64,
    /// Index of the slot (target `slot % TARGETS.len()`).
    pub slot: usize,
    /// TCP position error \[m\].
    pub position_error: f64,
    /// TCP orientation error, the angle of `R_target^T R` \[rad\].
    pub orientation_error: f64,
    /// `||q - Q_COMFORT||` \[rad\].
    pub posture_error: f64,
    /// Elbow position \[m\], base frame.
    pub elbow: Vector3<f64>,
    /// Every level's status was Optimal or ReducedAccuracy.
    pub optimal: bool,
}

/// What happened to one target.
#[derive(Debug, Clone, Copy)]
pub struct TargetReport {
    /// Index of the slot.
    pub slot: usize,
    /// Slot start \[s\].
    pub start: f64,
    /// The slot ran its full length (not cut short by the duration).
    pub complete: bool,
    /// Time from the slot start after which both errors stay below their
    /// tolerances to the end of the slot \[s\]; `None`: not reached.
    pub reached_after: Option<f64>,
    /// Errors at the end of the slot \[m\], \[rad\].
    pub final_position_error: f64,
    /// See `final_position_error`.
    pub final_orientation_error: f64,
    /// Posture error at the slot start, when reached, at the end \[rad\].
    pub posture_start: f64,
    /// See `posture_start` (NaN when not reached).
    pub posture_reached: f64,
    /// See `posture_start`.
    pub posture_end: f64,
    /// Elbow displacement during the hold \[m\] (NaN when not reached).
    pub elbow_travel: f64,
}

/// A closed-loop run.
pub struct Run {
    /// The Panda model.
    pub model: Arc<Model>,
    /// One sample per tick.
    pub samples: Vec<Sample>,
    /// One report per slot started.
    pub targets: Vec<TargetReport>,
    /// Largest excursion past a joint position limit \[rad\] (0: none).
    pub max_limit_violation: f64,
    /// Largest `|qdot_i| / qdot_max_i` \[-\].
    pub max_velocity_ratio: f64,
}

/// Runs the arm for `seconds` (at least one tick, at most `MAX_DURATION`).
pub fn simulate(seconds: f64) -> Result<Run, Box<dyn Error>> {
    if !(seconds.is_finite() && (DT..=MAX_DURATION).contains(&seconds)) {
        return Err(format!("duration {seconds} s: choose {DT} to {MAX_DURATION} s").into());
    }
    let model = Arc::new(Model::from_urdf_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/panda_arm.urdf"
    ))?);
    let (tool, elbow) = (model.frame_id(TOOL)?, model.frame_id(ELBOW)?);
    let mut q = Q_START.to_vec();
    model.check_configuration(&q)?;

    let first = target_pose(0);
    let mut builder = Hqp::builder(&model);
    builder.constraint(0, JointPositionLimit::from_model(&model));
    builder.constraint(0, JointVelocityLimit::from_model(&model)?);
    let reach = builder.task(
        0,
        FramePoseTask::new(tool, first)?
            .with_gain(POSITION_GAIN)?
            .with_orientation_gain(ORIENTATION_GAIN)?,
    );
    builder.task(1, PostureTask::new(&Q_COMFORT)?.with_gain(POSTURE_GAIN)?);
    let mut hqp = builder.build(HqpSettings::default())?;

    let ticks = (seconds / DT).round() as usize;
    let per_slot = (SLOT / DT).round() as usize;
    let mut run = Run {
        model: model.clone(),
        samples: Vec::with_capacity(ticks),
        targets: Vec::with_capacity(ticks.div_ceil(per_slot)),
        max_limit_violation: 0.0,
        max_velocity_ratio: 0.0,
    };
    let (lower, upper, v_max) = (
        model.lower_limits(),
        model.upper_limits(),
        model.velocity_limits(),
    );
    let mut state = KinematicState::new(model.clone());
    let (mut v, mut next) = (vec![0.0; model.nv()], vec![0.0; model.nq()]);
    let mut target = first;
    // The loop allocates nothing: samples has its capacity.
    for tick in 0..ticks {
        let slot = tick / per_slot;
        if tick % per_slot == 0 {
            target = target_pose(slot);
            hqp.task_mut(reach)?.set_target(target)?;
        }
        state.update(&q)?;
        let pose = state.frame_pose(tool)?;
        let position_error = (pose.translation.vector - target.translation.vector).norm();
        let orientation_error = (target.rotation.inverse() * pose.rotation).angle();
        let elbow_position = state.frame_pose(elbow)?.translation.vector;
        let info = hqp.solve(&state, DT, &mut v)?;
        let optimal = info.iter().all(|l| {
            matches!(
                l.status,
                LevelStatus::Optimal | LevelStatus::ReducedAccuracy
            )
        });
        let mut posture = 0.0;
        for i in 0..q.len() {
            posture += (q[i] - Q_COMFORT[i]).powi(2);
            run.max_limit_violation = run
                .max_limit_violation
                .max(lower[i] - q[i])
                .max(q[i] - upper[i]);
            run.max_velocity_ratio = run.max_velocity_ratio.max(v[i].abs() / v_max[i]);
        }
        run.samples.push(Sample {
            t: tick as f64 * DT,
            slot,
            position_error,
            orientation_error,
            posture_error: posture.sqrt(),
            elbow: elbow_position,
            optimal,
        });
        model.integrate(&q, &v, DT, &mut next)?;
        std::mem::swap(&mut q, &mut next);
    }
    for slot in 0..ticks.div_ceil(per_slot) {
        let end = ((slot + 1) * per_slot).min(ticks);
        run.targets
            .push(report(&run.samples[slot * per_slot..end], per_slot));
    }
    Ok(run)
}

/// The report of one slot's samples (`per_slot` of them when complete).
fn report(samples: &[Sample], per_slot: usize) -> TargetReport {
    let (first, last) = (samples[0], samples[samples.len() - 1]);
    let within = |s: &Sample| {
        s.position_error < POSITION_TOLERANCE && s.orientation_error < ORIENTATION_TOLERANCE
    };
    // The first sample of the final run of samples within the tolerances.
    let settled = samples
        .iter()
        .rposition(|s| !within(s))
        .map_or(0, |i| i + 1);
    let reached = samples.get(settled);
    TargetReport {
        slot: first.slot,
        start: first.t,
        complete: samples.len() == per_slot,
        reached_after: reached.map(|s| s.t - first.t),
        final_position_error: last.position_error,
        final_orientation_error: last.orientation_error,
        posture_start: first.posture_error,
        posture_reached: reached.map_or(f64::NAN, |s| s.posture_error),
        posture_end: last.posture_error,
        elbow_travel: reached.map_or(f64::NAN, |s| (last.elbow - s.elbow).norm()),
    }
}

fn plot(run: &Run, path: &Path) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, (900, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let (upper, lower) = root.split_vertically(400);
    let t_end = run.samples.last().map_or(DT, |s| s.t).max(DT);
    // At most about 3000 points per line.
    let step = (run.samples.len() / 3000).max(1);
    let floor = 1e-6;
    let mut chart = ChartBuilder::on(&upper)
        .caption(
            "Panda reach: hand TCP pose error (level 1)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, (floor..1e3).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("error [mm] / [mrad]")
        .draw()?;
    type Series = (&'static str, RGBColor, fn(&Sample) -> f64);
    let series: [Series; 2] = [
        ("position [mm]", RGBColor(31, 119, 180), |s| {
            s.position_error * 1e3
        }),
        ("orientation [mrad]", RGBColor(214, 39, 40), |s| {
            s.orientation_error * 1e3
        }),
    ];
    for (label, colour, value) in series {
        chart
            .draw_series(LineSeries::new(
                run.samples
                    .iter()
                    .step_by(step)
                    .map(|s| (s.t, value(s).max(floor))),
                &colour,
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    // A new target at every slot start.
    let starts = || run.targets.iter().map(|r| r.start).filter(|&t| t > 0.0);
    for t in starts() {
        chart.draw_series(LineSeries::new([(t, floor), (t, 1e3)], BLACK.mix(0.15)))?;
    }
    chart
        .draw_series(LineSeries::new([(0.0, 1.0), (t_end, 1.0)], BLACK.mix(0.4)))?
        .label("tolerance (1 mm, 1 mrad)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.4)));
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;

    let posture_max = run
        .samples
        .iter()
        .map(|s| s.posture_error)
        .fold(1e-3, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(&lower)
        .caption(
            "posture error (level 2); grey lines: a new target",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, 0.0..posture_max)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("||q - q_comfort|| [rad]")
        .draw()?;
    for t in starts() {
        chart.draw_series(LineSeries::new(
            [(t, 0.0), (t, posture_max)],
            BLACK.mix(0.15),
        ))?;
    }
    chart.draw_series(LineSeries::new(
        run.samples
            .iter()
            .step_by(step)
            .map(|s| (s.t, s.posture_error)),
        &RGBColor(44, 160, 44),
    ))?;
    root.present()?;
    Ok(())
}

/// Command-line options.
#[derive(Debug, Clone)]
pub struct Options {
    /// `--duration` \[s\].
    pub duration: f64,
    /// `--out`: where `errors.svg` goes.
    pub out: PathBuf,
    /// `--quiet`: only the summary.
    pub quiet: bool,
}

const USAGE: &str = "usage: reach [--duration S] [--out DIR] [--quiet]
  --duration S  seconds to run, 0.002 to 600 (default 15: each of the 5 targets once)
  --out DIR     where errors.svg goes (default target/reach)
  --quiet       print only the summary";

/// Parses the arguments (without the program name); `Ok(None)` for
/// `--help`, `Err` with a message for anything else that is not an option
/// with a valid value.
pub fn parse_args(mut args: impl Iterator<Item = String>) -> Result<Option<Options>, String> {
    let mut options = Options {
        duration: SLOT * TARGETS.len() as f64,
        out: PathBuf::from("target/reach"),
        quiet: false,
    };
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--duration" => {
                let s = args.next().ok_or("--duration needs a value")?;
                let d: f64 = s.parse().map_err(|e| format!("--duration `{s}`: {e}"))?;
                if !(d.is_finite() && (DT..=MAX_DURATION).contains(&d)) {
                    return Err(format!("--duration `{s}`: choose {DT} to {MAX_DURATION} s"));
                }
                options.duration = d;
            }
            "--out" => {
                let s = args.next().ok_or("--out needs a directory")?;
                if s.is_empty() {
                    return Err("--out needs a directory".into());
                }
                options.out = PathBuf::from(s);
            }
            "--quiet" => options.quiet = true,
            "--help" | "-h" => return Ok(None),
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(Some(options))
}

fn print(text: &str) -> Result<(), Box<dyn Error>> {
    // `| head` closes the pipe: nothing left to say.
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

fn summary(run: &Run, text: &mut String) -> std::fmt::Result {
    let targets = &run.targets;
    let reached: Vec<&TargetReport> = targets
        .iter()
        .filter(|r| r.reached_after.is_some())
        .collect();
    let slowest = reached
        .iter()
        .filter_map(|r| r.reached_after)
        .fold(0.0, f64::max);
    let worst = |f: fn(&TargetReport) -> f64| targets.iter().map(f).fold(0.0, f64::max);
    let fell = reached
        .iter()
        .filter(|r| r.posture_end < r.posture_reached)
        .count();
    let travel: f64 = reached.iter().map(|r| r.elbow_travel).sum();
    writeln!(
        text,
        "summary: {} of {} targets reached, the slowest after {slowest:.3} s; errors at the end of the slots at most {:.2e} mm and {:.2e} mrad",
        reached.len(),
        targets.len(),
        worst(|r| r.final_position_error) * 1e3,
        worst(|r| r.final_orientation_error) * 1e3,
    )?;
    writeln!(
        text,
        "posture error fell during {fell} of {} holds; the elbow moved {:.1} mm in all while the hand held its poses",
        reached.len(),
        travel * 1e3
    )?;
    writeln!(
        text,
        "joint limits: {}, largest |qdot| {:.3} of its limit; every level optimal on {} of {} ticks",
        if run.max_limit_violation > 0.0 {
            format!("worst excursion {:.1e} rad", run.max_limit_violation)
        } else {
            "never crossed".to_string()
        },
        run.max_velocity_ratio,
        run.samples.iter().filter(|s| s.optimal).count(),
        run.samples.len()
    )?;
    if let Some(last) = targets.last().filter(|r| !r.complete) {
        let ran = run.samples.last().map_or(0.0, |s| s.t + DT) - last.start;
        writeln!(
            text,
            "(--duration cut the last slot short: {ran:.3} of {SLOT} s; reached there means within the tolerances to the end of the run)"
        )?;
    }
    Ok(())
}

#[allow(dead_code)] // the closed-loop test includes this file for `simulate`
fn main() -> Result<(), Box<dyn Error>> {
    let options = match parse_args(std::env::args().skip(1)) {
        Ok(Some(options)) => options,
        Ok(None) => return print(&format!("{USAGE}\n")),
        Err(message) => {
            eprintln!("reach: {message}\n{USAGE}");
            std::process::exit(2);
        }
    };
    let run = simulate(options.duration)?;
    let mut text = String::new();
    if !options.quiet {
        writeln!(
            text,
            "reach: Franka Panda, {} joints, {TOOL} through {} poses, {SLOT} s each, {} ticks at {:.0} Hz",
            run.model.nv(),
            TARGETS.len(),
            run.samples.len(),
            1.0 / DT
        )?;
        writeln!(
            text,
            "level 1: hard joint position and velocity limits; pose of {TOOL} (gain {POSITION_GAIN}/s position, {ORIENTATION_GAIN}/s orientation)"
        )?;
        writeln!(
            text,
            "level 2: posture towards the libfranka start configuration (gain {POSTURE_GAIN}/s)"
        )?;
        writeln!(
            text,
            "reached: position error < {} mm and orientation error < {} mrad to the end of the slot",
            POSITION_TOLERANCE * 1e3,
            ORIENTATION_TOLERANCE * 1e3
        )?;
        writeln!(
            text,
            "\n  #  target                reached [s]  position [mm]  orientation [mrad]  posture [rad] start / reached / end  elbow moved [mm]"
        )?;
        for r in &run.targets {
            let (name, _, _) = TARGETS[r.slot % TARGETS.len()];
            let reached = match r.reached_after {
                Some(t) => format!("{t:.3}"),
                None => "no".to_string(),
            };
            writeln!(
                text,
                "{:>3}  {:<20} {:>11} {:>14.2e} {:>19.2e}   {:>8.4} / {:>7.4} / {:>7.4} {:>17.1}{}",
                r.slot + 1,
                name,
                reached,
                r.final_position_error * 1e3,
                r.final_orientation_error * 1e3,
                r.posture_start,
                r.posture_reached,
                r.posture_end,
                r.elbow_travel * 1e3,
                if r.complete { "" } else { "  (slot cut short)" }
            )?;
        }
        writeln!(text)?;
    }
    summary(&run, &mut text)?;
    std::fs::create_dir_all(&options.out)?;
    let svg = options.out.join("errors.svg");
    plot(&run, &svg)?;
    if !options.quiet {
        writeln!(text, "wrote {}", svg.display())?;
    }
    print(&text)
}
