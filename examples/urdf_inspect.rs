//! Inspect a URDF chain: joints, limits and, for a configuration, the tip pose
//! and Jacobian.
//!
//! Run: `cargo run --example urdf_inspect -- data/vs050.urdf --q 0,0.5,1.2,0,0.6,0`
//!
//! Options: `--base LINK`, `--tip LINK`, `--q q1,q2,...` [rad or m], `--json`.
//! Prints the chain (joint name, type, limits) and, with `--q`, the tip pose
//! (4x4 homogeneous transform in the base frame) and the 6 x dof Jacobian of
//! the tip origin in base-aligned axes (linear rows first). With `--json` the
//! output is one JSON object `{"joints": [...], "pose": [[..]x4],
//! "jacobian": [[..]x6]}` (`pose`/`jacobian` only with `--q`).

use std::process::ExitCode;
use std::sync::Arc;

use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState, Model};

struct Args {
    urdf: String,
    base: Option<String>,
    tip: Option<String>,
    q: Option<Vec<f64>>,
    json: bool,
}

const USAGE: &str = "usage: urdf_inspect <urdf> [--base B] [--tip T] [--q q1,q2,...] [--json]";

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut args = Args {
        urdf: String::new(),
        base: None,
        tip: None,
        q: None,
        json: false,
    };
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            "--base" => args.base = Some(value("--base")?),
            "--tip" => args.tip = Some(value("--tip")?),
            "--q" => {
                let text = value("--q")?;
                let q = text
                    .split(',')
                    .map(|s| s.trim().parse::<f64>())
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| format!("--q `{text}`: {e}"))?;
                args.q = Some(q);
            }
            "--json" => args.json = true,
            "-h" | "--help" => return Err(USAGE.into()),
            s if s.starts_with("--") => return Err(format!("unknown option {s}\n{USAGE}")),
            s if args.urdf.is_empty() => args.urdf = s.to_owned(),
            s => return Err(format!("unexpected argument {s}\n{USAGE}")),
        }
    }
    if args.urdf.is_empty() {
        return Err(USAGE.into());
    }
    Ok(args)
}

fn run(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let model = Arc::new(Model::from_urdf_file_with(
        &args.urdf,
        args.base.as_deref(),
        args.tip.as_deref(),
    )?);
    let joints: Vec<serde_json::Value> = model
        .joints()
        .iter()
        .map(|j| {
            serde_json::json!({
                "name": j.name, "type": format!("{:?}", j.kind).to_lowercase(),
                "lower": finite_or_null(j.lower), "upper": finite_or_null(j.upper),
                "velocity": finite_or_null(j.velocity),
            })
        })
        .collect();
    let mut out = serde_json::json!({ "joints": joints });

    if !args.json {
        println!(
            "{}: {} joints, base `{}`, tip `{}`",
            model.name(),
            model.dof(),
            model.frame_name(model.base())?,
            model.frame_name(model.tip())?
        );
        for j in model.joints() {
            println!(
                "  {:<12} {:<10} [{:>10.6}, {:>10.6}]  |v| <= {:.6}",
                j.name,
                format!("{:?}", j.kind).to_lowercase(),
                j.lower,
                j.upper,
                j.velocity
            );
        }
    }

    if let Some(q) = &args.q {
        let mut state = KinematicState::new(model.clone());
        state.update(q)?;
        let pose = state.frame_pose(model.tip())?.to_homogeneous();
        let mut jac = Mat::zeros(6, model.dof());
        state.frame_jacobian_into(model.tip(), JacobianFrame::WorldAligned, jac.as_mut())?;
        let pose_rows: Vec<Vec<f64>> = (0..4)
            .map(|r| (0..4).map(|c| pose[(r, c)]).collect())
            .collect();
        let jac_rows: Vec<Vec<f64>> = (0..6)
            .map(|r| (0..model.dof()).map(|c| jac[(r, c)]).collect())
            .collect();
        if args.json {
            out["pose"] = serde_json::json!(pose_rows);
            out["jacobian"] = serde_json::json!(jac_rows);
        } else {
            println!("tip pose in the base frame:");
            for row in &pose_rows {
                println!("  {}", fmt_row(row));
            }
            println!("tip Jacobian (base-aligned axes, linear rows first):");
            for row in &jac_rows {
                println!("  {}", fmt_row(row));
            }
        }
    }
    if args.json {
        println!("{out}");
    }
    Ok(())
}

fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        v.into()
    } else {
        serde_json::Value::Null
    }
}

fn fmt_row(row: &[f64]) -> String {
    row.iter()
        .map(|v| format!("{v:>10.6}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(msg) => {
            eprintln!("{msg}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
