//! The endoscope trial of `endoscope_tracking`, with every joint command
//! sent through b-CAP slave mode to an RC8 (simulated unless given a real one).
//!
//! Run: `cargo run --release --example bcap_endoscope`
//!
//! By default the example starts a simulated RC8 (`hqp::bcap::sim`, 8 ms
//! slave cycle, as the real one) on loopback and streams to it; with
//! `--controller HOST:PORT` it streams to a real controller instead (the arm
//! moves: clear the cell first).
//!
//! Modes (`--mode`):
//! - `0x102` (default): asynchronous. The trial runs at its own 500 Hz
//!   (dt 2 ms, paced by this process's clock); each tick's target
//!   `q + qdot dt` is sent at once and the newest one wins, so the
//!   controller takes one target per 8 ms cycle and drops the others. The
//!   HQP integrates its own command (as a position-controlled arm's driver
//!   does), so the target times equal the in-process trial's; the measured
//!   joints of the replies give the tracking lag.
//! - `0x202`: blocking. Each slvMove waits for the controller's next 8 ms
//!   cycle, so the trial runs at 125 Hz: its dt becomes 8 ms (it is not
//!   re-timed: 1 s of trial takes 1 s), and the measured joints of each
//!   reply are the next tick's `q`. `--check` compares with the
//!   in-process trial at the same 8 ms dt.
//!
//! Prints the same summary as `endoscope_tracking`, then what the
//! controller did: targets sent, consumed (per controller cycle) and
//! dropped, starved cycles, controller errors, the b-CAP round trip
//! (median / p99 / max) and the tracking lag (how many ms behind the
//! newest command the measured joints are).
//!
//! Options: `--mode 0x102|0x202`, `--formulation robust|paper`,
//! `--duration S`, `--udp` (default TCP), `--controller HOST:PORT`,
//! `--cycle-ms MS` (simulated cycle, 1..=100, default 8), `--timeout-ms MS`
//! (slvMove receive timeout, 1..=10000, default 500 TCP / 50 UDP),
//! `--cleanup-ms MS` (clean-up budget, 1..=60000, default 1000),
//! `--out DIR` (writes `summary.json`: `endoscope_tracking`'s fields plus a
//! `bcap` object), `--quiet` (no summary on stdout), `--check` (also run
//! the trial in-process and fail unless both reach the same targets at
//! the same ticks; CI runs this).
//!
//! Exit codes: 0 done, 1 the run failed, 2 a bad command line or scenario.

use std::error::Error;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use hqp::bcap::sim::{SimController, SimSettings, SimStatus};
use hqp::bcap::{
    ArmLimits, Client, ClientSettings, ControllerSettings, SessionSettings, SlaveMode, SlaveSession,
};
use hqp::trial::{self, Formulation, Outcome, Scenario, Trial};

/// The command line's help text.
pub const USAGE: &str = "usage: bcap_endoscope [--mode 0x102|0x202] [--formulation robust|paper] [--duration S] [--udp] [--controller HOST:PORT] [--cycle-ms MS] [--timeout-ms MS] [--cleanup-ms MS] [--out DIR] [--quiet] [--check]";

/// The parsed command line.
#[derive(Debug, Clone)]
pub struct Args {
    /// The slave mode (0x102 or 0x202).
    pub mode: SlaveMode,
    /// The trial's hierarchy.
    pub formulation: Formulation,
    /// Run length \[s\] (default: the scenario's).
    pub duration: Option<f64>,
    /// UDP instead of TCP.
    pub udp: bool,
    /// A real controller instead of the simulator.
    pub controller: Option<SocketAddr>,
    /// The simulated controller's cycle \[s\].
    pub cycle: Duration,
    /// slvMove receive timeout \[s\] (default by transport).
    pub command_timeout: Option<Duration>,
    /// Clean-up budget \[s\].
    pub cleanup: Duration,
    /// Folder for `summary.json`.
    pub out: Option<PathBuf>,
    /// No summary on stdout.
    pub quiet: bool,
    /// Compare with the in-process trial.
    pub check: bool,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            mode: SlaveMode::Async,
            formulation: Formulation::Robust,
            duration: None,
            udp: false,
            controller: None,
            cycle: Duration::from_millis(8),
            command_timeout: None,
            cleanup: Duration::from_secs(1),
            out: None,
            quiet: false,
            check: false,
        }
    }
}

/// A whole number of milliseconds in `[min, max]`, as a `Duration`.
fn parse_ms(flag: &str, text: &str, min: u64, max: u64) -> Result<Duration, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{flag} `{text}` is not a number\n{USAGE}"))?;
    // Written so that NaN is refused too.
    if !(value >= min as f64 && value <= max as f64) {
        return Err(format!(
            "{flag} {value} is outside [{min}, {max}] ms\n{USAGE}"
        ));
    }
    Ok(Duration::from_secs_f64(value * 1e-3))
}

/// Parses the command line (without the program name). `Ok(None)`: `--help`.
pub fn parse_args(args: impl IntoIterator<Item = String>) -> Result<Option<Args>, String> {
    let mut args_out = Args::default();
    let a = &mut args_out;
    let mut it = args.into_iter();
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value\n{USAGE}"));
        match flag.as_str() {
            "--mode" => {
                let v = value("--mode")?;
                let word = match v.trim().strip_prefix("0x") {
                    Some(hex) => i32::from_str_radix(hex, 16).ok(),
                    None => v.trim().parse().ok(),
                };
                a.mode = match word.and_then(SlaveMode::from_word) {
                    Some(m @ (SlaveMode::Async | SlaveMode::SyncWait)) => m,
                    _ => {
                        return Err(format!(
                            "--mode `{v}`: expected 0x102 (asynchronous) or 0x202 (blocking)\n{USAGE}"
                        ));
                    }
                }
            }
            "--formulation" => {
                a.formulation = value("--formulation")?
                    .parse()
                    .map_err(|e| format!("{e}\n{USAGE}"))?
            }
            "--duration" => {
                let d = trial::parse_duration(&value("--duration")?);
                a.duration = Some(d.map_err(|e| format!("{e}\n{USAGE}"))?)
            }
            "--cycle-ms" => a.cycle = parse_ms("--cycle-ms", &value("--cycle-ms")?, 1, 100)?,
            "--timeout-ms" => {
                a.command_timeout = Some(parse_ms(
                    "--timeout-ms",
                    &value("--timeout-ms")?,
                    1,
                    10_000,
                )?)
            }
            "--cleanup-ms" => {
                a.cleanup = parse_ms("--cleanup-ms", &value("--cleanup-ms")?, 1, 60_000)?
            }
            "--out" => a.out = Some(PathBuf::from(value("--out")?)),
            "--udp" => a.udp = true,
            "--quiet" => a.quiet = true,
            "--check" => a.check = true,
            "--controller" => {
                let v = value("--controller")?;
                a.controller = Some(
                    v.parse()
                        .map_err(|_| format!("--controller `{v}` is not HOST:PORT\n{USAGE}"))?,
                );
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(None);
            }
            other => return Err(format!("unknown argument `{other}`\n{USAGE}")),
        }
    }
    Ok(Some(args_out))
}

/// What the controller did with the stream.
#[derive(Debug, Clone)]
pub struct BcapFigures {
    /// The slvChangeMode word.
    pub mode_word: i32,
    /// `"TCP"` or `"UDP"`.
    pub transport: &'static str,
    /// The trial's control period \[s\].
    pub dt_s: f64,
    /// The controller cycle \[s\] (the simulator's; 8 ms for a real RC8).
    pub cycle_s: f64,
    /// slvMove round trip: median, p99, max \[us\].
    pub round_trip_us: (f64, f64, f64),
    /// slvMoves sent and accepted.
    pub sent: u64,
    /// The controller's figures (simulator only): consumed, dropped,
    /// cycles, starved cycles, slave errors.
    pub controller: Option<SimStatus>,
    /// slvMoves the controller refused.
    pub controller_errors: u64,
    /// How far behind the newest command the measured joints are: median
    /// and max \[ms\] (the age of the command the reply matches best).
    pub lag_ms: (f64, f64),
    /// Largest |measured - commanded| joint difference over the run \[rad\].
    pub tracking_error_max_rad: f64,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct Run {
    /// The trial's outcome.
    pub outcome: Outcome,
    /// The b-CAP figures.
    pub bcap: BcapFigures,
}

/// The scenario, with dt set to the controller cycle in 0x202.
fn scenario(args: &Args) -> Result<Scenario, Box<dyn Error>> {
    let mut scenario = Scenario::load(trial::SCENARIO)?;
    if args.mode == SlaveMode::SyncWait {
        scenario.control.dt = args.cycle.as_secs_f64();
        scenario.validate()?;
    }
    Ok(scenario)
}

/// The same trial in-process (`q += qdot dt`), at the dt of `args`.
pub fn reference(args: &Args) -> Result<Outcome, Box<dyn Error>> {
    let mut local = Trial::new(scenario(args)?, args.formulation, Default::default())?;
    Ok(local.run(args.duration, &mut trial::euler)?)
}

fn percentiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    match v.last() {
        None => (f64::NAN, f64::NAN, f64::NAN),
        Some(&max) => {
            let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
            (at(0.5), at(0.99), max)
        }
    }
}

/// Streams the trial to the controller and collects the figures.
pub fn simulate(args: &Args) -> Result<Run, Box<dyn Error>> {
    let scenario = scenario(args)?;
    let dt = scenario.control.dt;
    let mut trial = Trial::new(scenario, args.formulation, Default::default())?;
    // Refuse a bad run length before the controller moves.
    trial.ticks(args.duration)?;
    let model = trial.rig.model.clone();
    let limits = ArmLimits {
        lower: model.lower_limits(),
        upper: model.upper_limits(),
        velocity: model.velocity_limits(),
    };

    // The controller: simulated on loopback unless a real one is given.
    let sim = match args.controller {
        Some(_) => None,
        None => Some(SimController::start(
            "127.0.0.1:0".parse()?,
            SimSettings {
                cycle: args.cycle,
                limits: limits.clone(),
                initial_joints: trial.scenario.q0.clone(),
                ..SimSettings::default()
            },
        )?),
    };
    let addr = match (&sim, args.controller) {
        (Some(sim), _) if args.udp => sim.udp_addr(),
        (Some(sim), _) => sim.tcp_addr(),
        (None, Some(addr)) => addr,
        (None, None) => return Err("no controller".into()),
    };
    let mut client = if args.udp {
        Client::connect_udp(addr, ClientSettings::default())?
    } else {
        Client::connect_tcp(addr, ClientSettings::default())?
    };
    let (ctrl, robot) = client.open(&ControllerSettings::default())?;
    let settings = SessionSettings {
        // The step check: one tick of the trial.
        period: Duration::from_secs_f64(dt),
        limits,
        // TCP does not retry: give a loaded machine time to answer.
        command_timeout: args
            .command_timeout
            .unwrap_or(Duration::from_millis(if args.udp { 50 } else { 500 })),
        cleanup_budget: args.cleanup,
        ..SessionSettings::vs050(args.mode)
    };

    let dof = settings.limits.dof();
    let mut round_trips = Vec::new();
    let mut lags = Vec::new();
    let mut tracking_max = 0.0f64;
    let sync = args.mode == SlaveMode::SyncWait;
    let (outcome, stats) = {
        let mut session = SlaveSession::start(&mut client, robot, settings)?;
        let start = session.measured().to_vec();
        let offset = start
            .iter()
            .zip(&trial.scenario.q0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if offset > 1e-6 {
            return Err(format!(
                "the arm is not at the trial's q0 (max joint offset {offset:.3e} rad)"
            )
            .into());
        }
        // Commands sent so far, newest last (the start pose first), for the lag.
        let mut history: Vec<Vec<f64>> = vec![start];
        let mut target = vec![0.0; dof];
        let mut next_tick = Instant::now();
        let tick = Duration::from_secs_f64(dt);
        let mut plant = |q: &mut [f64], qdot: &[f64], dt: f64| -> Result<(), trial::PlantError> {
            for ((t, qi), vi) in target.iter_mut().zip(q.iter()).zip(qdot) {
                *t = qi + vi * dt;
            }
            if !sync {
                // 0x102: this process's clock paces the loop.
                next_tick += tick;
                std::thread::sleep(next_tick.saturating_duration_since(Instant::now()));
            }
            let sent = Instant::now();
            let measured = session.command(&target)?;
            round_trips.push(sent.elapsed().as_secs_f64() * 1e6);
            history.push(target.clone());
            // The age of the command the measured joints match best.
            let distance = |c: &[f64]| {
                c.iter()
                    .zip(measured)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            };
            let newest = history.len() - 1;
            let (age, _) = (0..=newest.min(64))
                .map(|k| (k, distance(&history[newest - k])))
                .fold((0, f64::INFINITY), |best, (k, d)| {
                    if d < best.1 - 1e-12 { (k, d) } else { best }
                });
            lags.push(age as f64 * dt * 1e3);
            tracking_max = tracking_max.max(distance(&target));
            if history.len() > 128 {
                history.drain(..64);
            }
            if sync {
                q.copy_from_slice(measured); // 0x202: the pose at the cycle
            } else {
                q.copy_from_slice(&target); // 0x102: the HQP integrates its command
            }
            Ok(())
        };
        let outcome = trial.run(args.duration, &mut plant)?;
        let stats = session.stats();
        session.finish()?;
        (outcome, stats)
    };
    // Let the controller take the last buffered target before the snapshot.
    std::thread::sleep(args.cycle * 2);
    let controller = sim.as_ref().map(SimController::status);
    client.close_objects(ctrl, robot)?;
    if let Some(sim) = sim {
        sim.shutdown();
    }
    lags.sort_by(f64::total_cmp);
    let lag = (
        lags.get(lags.len() / 2).copied().unwrap_or(f64::NAN),
        lags.last().copied().unwrap_or(f64::NAN),
    );
    Ok(Run {
        outcome,
        bcap: BcapFigures {
            mode_word: args.mode.word(),
            transport: if args.udp { "UDP" } else { "TCP" },
            dt_s: dt,
            cycle_s: args.cycle.as_secs_f64(),
            round_trip_us: percentiles(round_trips),
            sent: stats.commands,
            controller,
            controller_errors: stats.controller_errors,
            lag_ms: lag,
            tracking_error_max_rad: tracking_max,
        },
    })
}

/// `endoscope_tracking`'s summary fields plus a `bcap` object.
pub fn summary(run: &Run) -> serde_json::Value {
    let b = &run.bcap;
    let (median, p99, max) = b.round_trip_us;
    let c = b.controller.as_ref();
    let per_cycle = c.map(|s| s.targets_consumed as f64 / s.cycles.max(1) as f64);
    let mut v = trial::summary_json(&run.outcome);
    v["bcap"] = serde_json::json!({
        "mode": format!("0x{:03x}", b.mode_word),
        "transport": b.transport,
        "dt_s": b.dt_s,
        "controller_cycle_s": b.cycle_s,
        "round_trip_us": {"median": median, "p99": p99, "max": max},
        "targets_sent": b.sent,
        "targets_consumed": c.map(|s| s.targets_consumed),
        "targets_dropped": c.map(|s| s.targets_dropped),
        "controller_cycles": c.map(|s| s.cycles),
        "consumed_per_cycle": per_cycle,
        "starved_cycles": c.map(|s| s.starved_cycles),
        "controller_errors": b.controller_errors + c.map_or(0, |s| s.slave_errors),
        "tracking_lag_ms": {"median": b.lag_ms.0, "max": b.lag_ms.1},
        "tracking_error_max_rad": b.tracking_error_max_rad,
    });
    v
}

fn print_bcap(b: &BcapFigures) {
    let (median, p99, max) = b.round_trip_us;
    let label = match SlaveMode::from_word(b.mode_word) {
        Some(SlaveMode::SyncWait) => format!(
            "0x202 (blocking: one target per {:.0} ms controller cycle, so the trial runs at {:.0} Hz, dt {:.0} ms; not re-timed)",
            b.cycle_s * 1e3,
            1.0 / b.dt_s,
            b.dt_s * 1e3
        ),
        _ => format!(
            "0x102 (asynchronous: the trial at {:.0} Hz, dt {:.0} ms; the controller takes the newest target every {:.0} ms cycle)",
            1.0 / b.dt_s,
            b.dt_s * 1e3,
            b.cycle_s * 1e3
        ),
    };
    println!("  b-CAP slave mode {label}, {}", b.transport);
    println!("  b-CAP round trip: median {median:.0} us, p99 {p99:.0} us, max {max:.0} us");
    match &b.controller {
        Some(s) => println!(
            "  controller: {} targets sent, {} consumed in {} cycles ({:.2} per cycle), {} dropped, {} starved cycles, {} errors",
            b.sent,
            s.targets_consumed,
            s.cycles,
            s.targets_consumed as f64 / s.cycles.max(1) as f64,
            s.targets_dropped,
            s.starved_cycles,
            b.controller_errors + s.slave_errors
        ),
        None => println!(
            "  controller: {} targets sent, {} errors (consumed and dropped: known to the simulator only)",
            b.sent, b.controller_errors
        ),
    }
    println!(
        "  tracking lag (measured joints vs newest command): median {:.0} ms, max {:.0} ms; largest difference {:.2e} rad",
        b.lag_ms.0, b.lag_ms.1, b.tracking_error_max_rad
    );
}

/// True when both runs reach the same targets at the same times and run
/// the same number of ticks.
pub fn same_outcome(a: &Outcome, b: &Outcome) -> bool {
    a.completed == b.completed && a.ticks() == b.ticks() && a.reached == b.reached
}

fn run(args: &Args) -> Result<(), Box<dyn Error>> {
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out)
            .map_err(|e| format!("cannot create output folder {}: {e}", out.display()))?;
    }
    let result = simulate(args)?;
    if let Some(out) = &args.out {
        let path = out.join("summary.json");
        let text = serde_json::to_string_pretty(&summary(&result))?;
        std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    if !args.quiet {
        trial::print_summary(&result.outcome);
        print_bcap(&result.bcap);
    }
    if args.check {
        let reference = reference(args)?;
        let same = same_outcome(&reference, &result.outcome);
        if !args.quiet {
            println!(
                "  same outcome as the in-process trial (dt {:.0} ms): {}",
                result.bcap.dt_s * 1e3,
                if same { "yes" } else { "NO" }
            );
        }
        if !same {
            return Err(format!(
                "b-CAP run {:?} ({} ticks) differs from in-process {:?} ({} ticks)",
                result.outcome.reached,
                result.outcome.ticks(),
                reference.reached,
                reference.ticks()
            )
            .into());
        }
    }
    Ok(())
}

#[allow(dead_code)] // the tests include this file as a module
fn main() -> ExitCode {
    trial::run_main(parse_args(std::env::args().skip(1)), run)
}
