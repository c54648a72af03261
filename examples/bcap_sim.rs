//! Runs the simulated RC8 + VS050 b-CAP controller standalone.
//!
//! ```text
//! cargo run --example bcap_sim -- --listen 127.0.0.1:5007
//! cargo run --example bcap_sim -- --listen 127.0.0.1:0 --duration 2     # CI short mode
//! cargo run --example bcap_sim -- --listen 127.0.0.1:0 --max-clients 1
//! cargo run --example bcap_sim -- --recv-format 0x0124 --cycle-ms 8
//! ```
//!
//! `--recv-format HEX` starts the controller in another slvRecvFormat (as
//! the ROS driver leaves it: 0x0124); `--cycle-ms MS` sets the slave cycle
//! (1..=100, default 8, the RC8's).
//!
//! Prints `listening tcp=ADDR udp=ADDR` once bound, then serves TCP and UDP
//! until Ctrl-C, until `--duration S` seconds have passed, or until
//! `--max-clients N` TCP clients have connected and left (`--duration` is
//! at most 3600 s; without it the server runs until stopped). Prints the
//! final controller status on exit. Exit codes: 0 done, 1 cannot listen,
//! 2 a bad command line.

use std::net::SocketAddr;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use hqp::bcap::sim::{SimController, SimSettings};

struct Args {
    listen: SocketAddr,
    settings: SimSettings,
    max_clients: Option<u64>,
    duration: Option<Duration>,
}

/// The longest `--duration` \[s\]: one day.
const MAX_DURATION_S: f64 = 86_400.0;

const USAGE: &str = "usage: bcap_sim [--listen ADDR] [--max-clients N] [--duration SECONDS] [--recv-format HEX] [--cycle-ms MS]";

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        listen: SocketAddr::from(([127, 0, 0, 1], 5007)),
        settings: SimSettings::default(),
        max_clients: None,
        duration: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--listen" => args.listen = value()?.parse().map_err(|e| format!("--listen: {e}"))?,
            "--max-clients" => {
                args.max_clients = Some(
                    value()?
                        .parse()
                        .map_err(|e| format!("--max-clients: {e}"))?,
                )
            }
            "--duration" => {
                let s: f64 = value()?
                    .parse()
                    .map_err(|e| format!("--duration: {e}\n{USAGE}"))?;
                if !(0.0..=MAX_DURATION_S).contains(&s) {
                    return Err(format!(
                        "--duration must be in [0, {MAX_DURATION_S}] s, got {s}\n{USAGE}"
                    ));
                }
                // In range (NaN and infinities refused above): cannot panic.
                args.duration = Some(Duration::from_secs_f64(s));
            }
            "--recv-format" => {
                let v = value()?;
                let hex = v.trim().trim_start_matches("0x");
                args.settings.initial_recv_format = i32::from_str_radix(hex, 16)
                    .map_err(|e| format!("--recv-format `{v}`: {e}\n{USAGE}"))?;
            }
            "--cycle-ms" => {
                let v = value()?;
                let ms: f64 = v
                    .parse()
                    .map_err(|e| format!("--cycle-ms `{v}`: {e}\n{USAGE}"))?;
                if !(1.0..=100.0).contains(&ms) {
                    return Err(format!("--cycle-ms must be in [1, 100], got {ms}\n{USAGE}"));
                }
                args.settings.cycle = Duration::from_secs_f64(ms * 1e-3);
            }
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other}\n{USAGE}")),
        }
    }
    Ok(args)
}

/// True once the stop condition holds. Ctrl-C ends the process (no handler
/// is installed: std has none, and the OS closes the sockets).
fn done(sim: &SimController, args: &Args, started: Instant) -> bool {
    if args.duration.is_some_and(|d| started.elapsed() >= d) {
        return true;
    }
    if let Some(n) = args.max_clients {
        return sim.status().tcp_connections_closed >= n;
    }
    false
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(msg) => {
            eprintln!("{msg}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = args.settings.validate() {
        eprintln!("{e}\n{USAGE}");
        return ExitCode::from(2);
    }
    let sim = match SimController::start(args.listen, args.settings.clone()) {
        Ok(sim) => sim,
        Err(e) => {
            eprintln!("cannot listen on {}: {e}", args.listen);
            return ExitCode::FAILURE;
        }
    };
    println!("listening tcp={} udp={}", sim.tcp_addr(), sim.udp_addr());
    let started = Instant::now();
    while !done(&sim, &args, started) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = sim.status();
    sim.shutdown();
    println!(
        "stopped after {:.1} s: {} TCP connection(s), {} request(s), joints [rad] {:?}",
        started.elapsed().as_secs_f64(),
        status.tcp_connections,
        status.requests_executed,
        status.joints
    );
    println!(
        "slave targets: {} received, {} consumed in {} cycles, {} dropped, {} buffer full, {} starved cycles, {} errors",
        status.targets_received,
        status.targets_consumed,
        status.cycles,
        status.targets_dropped,
        status.buffer_full,
        status.starved_cycles,
        status.slave_errors
    );
    ExitCode::SUCCESS
}
