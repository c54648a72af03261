//! A Franka Panda that must not hit itself or its table: self-collision
//! and an obstacle on a real robot's collision meshes.
//!
//! Run: `cargo run --release --example panda_collision [-- --out docs/panda_collision --quiet]`
//!
//! The Panda is example-robot-data's URDF with its collision meshes (the
//! convex hull of each, `hqp::geometry::collision_shapes`), its fingers'
//! boxes and its SRDF's allowed pairs
//! (`hqp::geometry::AllowedCollisions::from_srdf_file`); a table is a box
//! obstacle whose top is at the base's height. One hierarchy, 500 Hz:
//!
//! * level 1: joint position and velocity limits, and one
//!   `CollisionConstraint`: the 16 closest of the robot's self pairs and
//!   its shapes against the table, each kept >= 10 mm apart;
//! * level 2: the hand's TCP to a target: 15 cm under the table top, then
//!   into the robot's own first link, then back up (2 s each);
//! * level 3: the ready posture.
//!
//! Two runs, with and without the collision rows. A brute-force monitor
//! measures every checked pair each tick (not only the 16 with rows).
//! Prints their figures; with `--out DIR` writes `summary.json` and
//! `min_distance.svg`.

mod scene;

use std::error::Error;
use std::io::Write as _;
use std::path::PathBuf;

use plotters::prelude::*;

fn main() {
    if let Err(e) = run() {
        eprintln!("panda_collision: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), Box<dyn Error>> {
    let mut out: Option<PathBuf> = None;
    let mut quiet = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = Some(args.next().ok_or("--out needs a directory")?.into()),
            "--quiet" => quiet = true,
            other => return Err(format!("unknown argument `{other}` (--out DIR, --quiet)").into()),
        }
    }
    let scene = scene::load()?;
    let ticks = scene::Run::total_ticks();
    let with = scene::simulate(&scene, true, ticks)?;
    let without = scene::simulate(&scene, false, ticks)?;
    let mut stdout = std::io::stdout().lock();
    for t in [&with, &without] {
        let (d, a, b, time) = &t.worst;
        let (ds, sa, sb, st) = &t.worst_self;
        let line = format!(
            "{:<14} min distance {:+.4} m ({a} - {b} at {time:.3} s), self {:+.4} m ({sa} - {sb} at {st:.3} s); hand to targets {}; rows used <= {}, pairs left out <= {}, exact distances per tick {:.1}",
            if t.with_rows {
                "with rows:"
            } else {
                "without rows:"
            },
            d,
            ds,
            t.target_errors
                .iter()
                .map(|e| format!("{e:.3} m"))
                .collect::<Vec<_>>()
                .join(", "),
            t.rows_used_max,
            t.dropped_max,
            t.considered_mean,
        );
        if writeln!(stdout, "{line}").is_err() {
            return Ok(()); // closed pipe
        }
    }
    if !quiet {
        let _ = writeln!(
            stdout,
            "{} shapes, {} monitored pairs, d_safe {} m, {} rows",
            scene.shapes.len() + 1,
            scene.monitored_pairs()?.len(),
            scene::D_SAFE,
            scene::ROWS
        );
    }
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir)?;
        let summary = summary(&scene, &with, &without)?;
        std::fs::write(dir.join("summary.json"), summary)?;
        plot(&[&with, &without], &dir.join("min_distance.svg"))?;
    }
    Ok(())
}

fn summary(
    scene: &scene::Scene,
    with: &scene::Trace,
    without: &scene::Trace,
) -> Result<String, Box<dyn Error>> {
    let run = |t: &scene::Trace| {
        serde_json::json!({
            "min_distance_m": t.worst.0,
            "min_pair": [t.worst.1, t.worst.2],
            "min_time_s": t.worst.3,
            "min_self_distance_m": t.worst_self.0,
            "min_self_pair": [t.worst_self.1, t.worst_self.2],
            "min_self_time_s": t.worst_self.3,
            "hand_to_targets_m": t.target_errors,
            "rows_used_max": t.rows_used_max,
            "pairs_left_out_max": t.dropped_max,
            "exact_distances_per_tick": t.considered_mean,
        })
    };
    let value = serde_json::json!({
        "robot": "panda (example-robot-data 6.0.0), fixed base, collision meshes as convex hulls",
        "shapes": scene.shapes.len(),
        "obstacles": ["table: box 1.2 x 1.2 x 0.05 m, top at z = 0"],
        "monitored_pairs": scene.monitored_pairs()?.len(),
        "safe_distance_m": scene::D_SAFE,
        "rows": scene::ROWS,
        "dt_s": scene::DT,
        "targets_m": scene::TARGETS,
        "with_rows": run(with),
        "without_rows": run(without),
    });
    Ok(serde_json::to_string_pretty(&value)? + "\n")
}

fn plot(traces: &[&scene::Trace], path: &std::path::Path) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let t_end = traces[0].time.last().copied().unwrap_or(1.0);
    let lo = traces
        .iter()
        .flat_map(|t| t.min_distance.iter().copied())
        .fold(0.0f64, f64::min)
        .max(-0.5);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Panda: smallest distance over every checked pair",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_end, lo..0.12)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("distance [m]")
        .draw()?;
    let colours = [RGBColor(31, 119, 180), RGBColor(214, 39, 40)];
    for (t, colour) in traces.iter().zip(colours) {
        let label = if t.with_rows {
            "with collision rows"
        } else {
            "without"
        };
        chart
            .draw_series(LineSeries::new(
                t.time
                    .iter()
                    .copied()
                    .zip(t.min_distance.iter().map(|d| d.max(lo))),
                colour,
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .draw_series(LineSeries::new(
            [(0.0, scene::D_SAFE), (t_end, scene::D_SAFE)],
            BLACK.mix(0.5),
        ))?
        .label("d_safe")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
