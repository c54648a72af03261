//! The endoscope trial of `endoscope_tracking`, with every joint command
//! sent through b-CAP slave mode.
//!
//! Run: `cargo run --release --example bcap_endoscope`
//!
//! By default the example starts a simulated RC8 (`hqp::bcap::sim`) on
//! loopback, with its slave cycle at the trial's 2 ms, and streams to it; with
//! `--controller HOST:PORT` it streams to a real controller instead (the arm
//! moves: clear the cell first). Each tick the HQP command `q + qdot dt` is
//! sent as a J-pose target (slave mode 0x202, blocking until the controller
//! cycle), and the measured joints of the reply become the next tick's `q`.
//!
//! Options: `--formulation robust|paper`, `--duration S`, `--udp` (default
//! TCP), `--controller HOST:PORT`, `--check` (also run the trial in-process
//! and fail unless both reach the same targets at the same ticks; CI runs
//! this). Prints the same summary as `endoscope_tracking` plus the b-CAP
//! round-trip time (median / p99).
//!
//! Exit codes: 0 done, 1 the run failed, 2 a bad command line or scenario.

use std::error::Error;
use std::net::SocketAddr;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use hqp::bcap::sim::{SimController, SimSettings};
use hqp::bcap::{ArmLimits, Client, ClientSettings, SessionSettings, SlaveMode, SlaveSession};
use hqp::trial::{self, Formulation, Scenario, Trial};

const USAGE: &str = "usage: bcap_endoscope [--formulation robust|paper] [--duration S] [--udp] [--controller HOST:PORT] [--check]";

struct Args {
    formulation: Formulation,
    duration: Option<f64>,
    udp: bool,
    controller: Option<SocketAddr>,
    check: bool,
}

fn parse_args() -> Result<Option<Args>, String> {
    let mut args = Args {
        formulation: Formulation::Robust,
        duration: None,
        udp: false,
        controller: None,
        check: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value\n{USAGE}"));
        match a.as_str() {
            "--formulation" => {
                args.formulation = value("--formulation")?
                    .parse()
                    .map_err(|e| format!("{e}\n{USAGE}"))?
            }
            "--duration" => {
                let d = trial::parse_duration(&value("--duration")?);
                args.duration = Some(d.map_err(|e| format!("{e}\n{USAGE}"))?)
            }
            "--udp" => args.udp = true,
            "--check" => args.check = true,
            "--controller" => {
                let v = value("--controller")?;
                args.controller = Some(
                    v.parse()
                        .map_err(|_| format!("--controller `{v}` is not HOST:PORT"))?,
                );
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(None);
            }
            other => return Err(format!("unknown argument `{other}`\n{USAGE}")),
        }
    }
    Ok(Some(args))
}

fn run(args: &Args) -> Result<(), Box<dyn Error>> {
    let scenario = Scenario::load(trial::SCENARIO)?;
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
    let cycle = Duration::from_secs_f64(dt);

    // The controller: simulated on loopback unless a real one is given.
    let sim = match args.controller {
        Some(_) => None,
        None => Some(SimController::start(
            "127.0.0.1:0".parse()?,
            SimSettings {
                cycle,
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
    client.service_start(",WDT=400,InvokeTimeout=180000")?;
    let ctrl = client.controller_connect("", hqp::bcap::DEFAULT_PROVIDER, "localhost", "")?;
    let robot = client.controller_get_robot(ctrl, "Arm", "")?;
    let settings = SessionSettings {
        period: cycle,
        limits,
        // TCP does not retry: give a loaded machine time to answer.
        command_timeout: Duration::from_millis(if args.udp { 50 } else { 500 }),
        ..SessionSettings::vs050(SlaveMode::SyncWait)
    };

    let mut round_trips = Vec::new();
    let outcome = {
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
        let mut target = vec![0.0; start.len()];
        let mut plant = |q: &mut [f64], qdot: &[f64], dt: f64| -> Result<(), trial::PlantError> {
            for ((t, qi), vi) in target.iter_mut().zip(q.iter()).zip(qdot) {
                *t = qi + vi * dt;
            }
            let sent = Instant::now();
            let measured = session.command(&target)?;
            round_trips.push(sent.elapsed().as_secs_f64() * 1e6);
            q.copy_from_slice(measured);
            Ok(())
        };
        let outcome = trial.run(args.duration, &mut plant)?;
        session.finish()?;
        outcome
    };
    client.robot_release(robot)?;
    client.controller_disconnect(ctrl)?;
    client.service_stop()?;
    if let Some(sim) = sim {
        sim.shutdown();
    }

    trial::print_summary(&outcome);
    round_trips.sort_by(f64::total_cmp);
    if let (Some(_), Some(max)) = (round_trips.first(), round_trips.last()) {
        let at = |p: f64| round_trips[((round_trips.len() - 1) as f64 * p).round() as usize];
        println!(
            "  b-CAP round trip ({}, slave mode 0x202 at {:.0} ms): median {:.0} us, p99 {:.0} us, max {max:.0} us",
            if args.udp { "UDP" } else { "TCP" },
            dt * 1e3,
            at(0.5),
            at(0.99)
        );
    }
    if args.check {
        let mut local = Trial::new(
            Scenario::load(trial::SCENARIO)?,
            args.formulation,
            Default::default(),
        )?;
        let reference = local.run(args.duration, &mut trial::euler)?;
        let same = reference.completed == outcome.completed
            && reference.ticks() == outcome.ticks()
            && reference.reached == outcome.reached;
        println!(
            "  same outcome as the in-process trial: {}",
            if same { "yes" } else { "NO" }
        );
        if !same {
            return Err(format!(
                "b-CAP run {:?} ({} ticks) differs from in-process {:?} ({} ticks)",
                outcome.reached,
                outcome.ticks(),
                reference.reached,
                reference.ticks()
            )
            .into());
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    trial::run_main(parse_args(), run)
}
