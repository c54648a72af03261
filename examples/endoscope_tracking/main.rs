//! The seed paper's endoscope trial in simulation: a VS050 holds an
//! endoscope through a trocar and visits three markers while the shaft
//! pivots about the trocar.
//!
//! Run: `cargo run --release --example endoscope_tracking`
//!
//! Options:
//! - `--formulation robust|paper`: `robust` (default) is vector RCM +
//!   insertion-depth bounds, image point, posture, joint limits everywhere;
//!   `paper` is the seed paper's two levels exactly (scalar RCM, image point,
//!   slack joint limits, velocity clipping).
//! - `--backend dense|clarabel|osqp`: the inner QP solver (default dense;
//!   `osqp` needs `--features osqp`).
//! - `--scenario FILE`: the scenario (default `data/paper_trial.json`); a
//!   relative `urdf` in it is relative to the file's folder.
//! - `--duration S`: stop after S seconds (default: the scenario's `t_max`,
//!   20 s), at most 3600.
//! - `--out DIR`: output folder (default `target/endoscope_tracking/`).
//! - `--no-plots`: skip the SVG plots; `--quiet`: no summary on stdout.
//!
//! Prints a summary (target times, RCM error, insertion depth, joint-limit
//! violations, per-tick solve time) and writes `summary.json`, `trace.csv`
//! and four SVG plots (the paper's figures 5-7) into the output folder.
//!
//! Exit codes: 0 done, 1 the run failed, 2 a bad command line or scenario
//! (every scenario value is checked when the file is read:
//! `hqp::trial::Scenario::validate`).

mod plots;

use std::error::Error;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use hqp::trial::{self, Formulation, Outcome, Scenario, Trial};

const USAGE: &str = "usage: endoscope_tracking [--formulation robust|paper] [--backend dense|clarabel|osqp] [--scenario FILE] [--duration S] [--out DIR] [--no-plots] [--quiet]";

struct Args {
    formulation: Formulation,
    backend: hqp::solver::BackendKind,
    scenario: PathBuf,
    duration: Option<f64>,
    out: PathBuf,
    plots: bool,
    quiet: bool,
}

fn parse_args() -> Result<Option<Args>, String> {
    let mut args = Args {
        formulation: Formulation::Robust,
        backend: Default::default(),
        scenario: PathBuf::from(trial::SCENARIO),
        duration: None,
        out: PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/target/endoscope_tracking"
        )),
        plots: true,
        quiet: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value\n{USAGE}"));
        match a.as_str() {
            "--formulation" => args.formulation = value("--formulation")?.parse().map_err(arg)?,
            "--backend" => args.backend = trial::backend(&value("--backend")?).map_err(arg)?,
            "--scenario" => args.scenario = PathBuf::from(value("--scenario")?),
            "--duration" => {
                args.duration = Some(trial::parse_duration(&value("--duration")?).map_err(arg)?)
            }
            "--out" => args.out = PathBuf::from(value("--out")?),
            "--no-plots" => args.plots = false,
            "--quiet" => args.quiet = true,
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(None);
            }
            other => return Err(format!("unknown argument `{other}`\n{USAGE}")),
        }
    }
    Ok(Some(args))
}

fn arg(e: trial::ArgError) -> String {
    format!("{e}\n{USAGE}")
}

fn write_trace(o: &Outcome, path: &std::path::Path) -> Result<(), Box<dyn Error>> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(f, "t")?;
    for i in 1..=6 {
        write!(f, ",q{i}")?;
    }
    for i in 1..=6 {
        write!(f, ",qdot{i}")?;
    }
    writeln!(
        f,
        ",rcm_error_m,pixel_error_px,insertion_depth_m,active_target,solve_time_us"
    )?;
    for t in &o.trace {
        write!(f, "{:.3}", t.t)?;
        for v in t.q.iter().chain(&t.qdot) {
            write!(f, ",{v:.9e}")?;
        }
        let target = o.reached.get(t.target).map_or("-", |(n, _)| n.as_str());
        writeln!(
            f,
            ",{:.6e},{:.4},{:.9},{target},{:.2}",
            t.rcm_error_m, t.pixel_error_px, t.insertion_depth_m, t.solve_us
        )?;
    }
    f.flush()?;
    Ok(())
}

fn run(args: &Args) -> Result<(), Box<dyn Error>> {
    // Check the input (scenario, run length) before writing anything.
    let scenario = Scenario::load(&args.scenario)?;
    let mut trial = Trial::new(scenario, args.formulation, args.backend)?;
    trial.ticks(args.duration)?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create output folder {}: {e}", args.out.display()))?;
    let outcome = trial.run(args.duration, &mut trial::euler)?;
    let summary = serde_json::to_string_pretty(&trial::summary_json(&outcome))?;
    let write = |name: &str, text: &str| {
        let path = args.out.join(name);
        std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
    };
    write("summary.json", &summary)?;
    write_trace(&outcome, &args.out.join("trace.csv"))?;
    if args.plots {
        plots::all(&trial, &outcome, &args.out)?;
    }
    if !args.quiet {
        trial::print_summary(&outcome);
        println!("  wrote {}", args.out.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    trial::run_main(parse_args(), run)
}
