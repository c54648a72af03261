//! Inspect a URDF: its joint tree, frames, warnings and, for a configuration,
//! the pose and Jacobian of any frame.
//!
//! Run: `cargo run --example urdf_inspect -- data/vs050.urdf --q 0,0.5,1.2,0,0.6,0`
//!
//! Options:
//! * `--base LINK`, `--tip LINK`: restrict the model to a link's subtree or
//!   to the chain from the base to the tip (default: the whole tree);
//! * `--root fixed|free-flyer|planar`: the root joint (default fixed);
//! * `--independent-mimic`: load mimic joints as independent joints;
//! * `--frame NAME`: the frame whose pose and Jacobian are printed (default:
//!   the tip, when the model has a single one);
//! * `--q q1,q2,...`: the configuration (`nq` entries) \[rad or m\];
//! * `--json`: one JSON object `{"joints": [...], "frames": [...],
//!   "warnings": [...], "pose": [[..]x4], "jacobian": [[..]x6]}` (`pose` and
//!   `jacobian` only with `--q`).
//!
//! The pose is the 4x4 homogeneous transform of the frame in the base frame;
//! the Jacobian is 6 x nv, of the frame origin in base-aligned axes, linear
//! rows first. Output to a closed pipe (`| head`) ends the program quietly.
//!
//! Exit codes: 0 done, 2 bad input (a bad command line; a URDF that cannot
//! be read, is not a regular file (a FIFO, `/dev/zero`), is too large or is
//! refused; an unknown frame; a bad configuration), 1 anything else.

use std::fmt::Write as _;
use std::io::Write as _;
use std::process::ExitCode;
use std::sync::Arc;

use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState, MimicJoints, Model, RootJoint, UrdfOptions};

struct Args {
    urdf: String,
    options: UrdfOptions,
    frame: Option<String>,
    q: Option<Vec<f64>>,
    json: bool,
}

const USAGE: &str = "usage: urdf_inspect <urdf> [--base B] [--tip T] [--root fixed|free-flyer|planar] \
                     [--independent-mimic] [--frame F] [--q q1,q2,...] [--json]";

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut args = Args {
        urdf: String::new(),
        options: UrdfOptions::new(),
        frame: None,
        q: None,
        json: false,
    };
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            "--base" => args.options = args.options.with_base(&value("--base")?),
            "--tip" => args.options = args.options.with_tip(&value("--tip")?),
            "--root" => {
                let root = match value("--root")?.as_str() {
                    "fixed" => RootJoint::Fixed,
                    "free-flyer" => RootJoint::FreeFlyer,
                    "planar" => RootJoint::Planar,
                    other => {
                        return Err(format!("--root `{other}`: use fixed, free-flyer or planar"));
                    }
                };
                args.options = args.options.with_root_joint(root);
            }
            "--independent-mimic" => {
                args.options = args.options.with_mimic(MimicJoints::Independent)
            }
            "--frame" => args.frame = Some(value("--frame")?),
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

fn run(args: &Args) -> Result<String, Box<dyn std::error::Error>> {
    let model = Arc::new(Model::from_urdf_file_with_options(
        &args.urdf,
        &args.options,
    )?);
    let mut text = String::new();
    let joints: Vec<serde_json::Value> = model
        .joints()
        .iter()
        .map(|j| {
            serde_json::json!({
                "name": j.name, "type": format!("{:?}", j.kind).to_lowercase(),
                "lower": finite_or_null(j.lower), "upper": finite_or_null(j.upper),
                "velocity": j.velocity,
                "q": [j.q_range().start, j.q_range().end], "v": [j.v_range().start, j.v_range().end],
                "mimic": j.mimic.map(|m| serde_json::json!({
                    "leader": model.joints()[m.leader].name, "multiplier": m.multiplier, "offset": m.offset,
                })),
            })
        })
        .collect();
    let frames: Vec<&str> = model.frame_names().collect();
    let warnings: Vec<String> = model.warnings().iter().map(|w| w.to_string()).collect();
    let mut out = serde_json::json!({ "joints": joints, "frames": frames, "warnings": warnings });

    let tip = match model.tip() {
        Some(t) => model.frame_name(t)?.to_owned(),
        None => "none (several leaves)".to_owned(),
    };
    if !args.json {
        writeln!(
            text,
            "{}: nq {}, nv {}, {} joints, {} frames, base `{}`, tip `{}`",
            model.name(),
            model.nq(),
            model.nv(),
            model.joints().len(),
            model.frame_count(),
            model.frame_name(model.base())?,
            tip
        )?;
        tree(&model, &mut text)?;
        for w in &warnings {
            writeln!(text, "warning: {w}")?;
        }
    }

    if let Some(q) = &args.q {
        let frame = match (&args.frame, model.tip()) {
            (Some(name), _) => model.frame_id(name)?,
            (None, Some(tip)) => tip,
            (None, None) => {
                return Err("the model has several leaves: choose one with --frame".into());
            }
        };
        let mut state = KinematicState::new(model.clone());
        state.update(q)?;
        let pose = state.frame_pose(frame)?.to_homogeneous();
        let mut jac = Mat::zeros(6, model.nv());
        state.frame_jacobian_into(frame, JacobianFrame::WorldAligned, jac.as_mut())?;
        let pose_rows: Vec<Vec<f64>> = (0..4)
            .map(|r| (0..4).map(|c| pose[(r, c)]).collect())
            .collect();
        let jac_rows: Vec<Vec<f64>> = (0..6)
            .map(|r| (0..model.nv()).map(|c| jac[(r, c)]).collect())
            .collect();
        if args.json {
            out["pose"] = serde_json::json!(pose_rows);
            out["jacobian"] = serde_json::json!(jac_rows);
        } else {
            let name = model.frame_name(frame)?;
            writeln!(text, "pose of `{name}` in the base frame:")?;
            for row in &pose_rows {
                writeln!(text, "  {}", fmt_row(row))?;
            }
            writeln!(
                text,
                "Jacobian of `{name}` (base-aligned axes, linear rows first):"
            )?;
            for row in &jac_rows {
                writeln!(text, "  {}", fmt_row(row))?;
            }
        }
    }
    if args.json {
        writeln!(text, "{out}")?;
    }
    Ok(text)
}

/// The frame tree, indented by depth, each frame with the joint above it.
fn tree(model: &Model, text: &mut String) -> std::fmt::Result {
    let mut depth = vec![0usize; model.frame_count()];
    for (i, name) in model.frame_names().enumerate() {
        let id = model.frame_id(name).expect("listed");
        let parent = model.frame_parent(id).expect("valid");
        depth[i] = parent.map_or(0, |p| depth[p.index()] + 1);
        let joint = match model.frame_joint(id).expect("valid") {
            None => String::new(),
            Some(j) => {
                let j = &model.joints()[j];
                let kind = format!("{:?}", j.kind).to_lowercase();
                let limits = if j.lower.is_finite() || j.upper.is_finite() {
                    format!(" [{:.6}, {:.6}]", j.lower, j.upper)
                } else {
                    String::new()
                };
                let velocity = j
                    .velocity
                    .map(|v| format!(" |v| <= {v:.6}"))
                    .unwrap_or_default();
                let mimic = j
                    .mimic
                    .map(|m| {
                        format!(
                            " mimics `{}` x{} + {}",
                            model.joints()[m.leader].name,
                            m.multiplier,
                            m.offset
                        )
                    })
                    .unwrap_or_default();
                format!(
                    "  <- {} ({kind}, q {:?}, v {:?}){limits}{velocity}{mimic}",
                    j.name,
                    j.q_range(),
                    j.v_range()
                )
            }
        };
        writeln!(text, "{}{name}{joint}", "  ".repeat(depth[i]))?;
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
        Ok(text) => match std::io::stdout().lock().write_all(text.as_bytes()) {
            // `| head` closed the pipe: nothing left to say.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
            Ok(()) => ExitCode::SUCCESS,
        },
        // Bad input (a file that cannot be read, is not a regular file, is
        // too large or is not a URDF; an unknown frame; a bad `--q`): 2.
        Err(e) if e.is::<hqp::model::ModelError>() => {
            let mut message = format!("error: {e}");
            let mut source = e.source();
            while let Some(s) = source {
                message.push_str(&format!(": {s}"));
                source = s.source();
            }
            eprintln!("{message}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
