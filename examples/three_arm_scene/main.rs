//! Three arms in one laparoscopic cell: an endoscope that keeps two
//! instruments in the picture, with a level horizon and a calm camera.
//!
//! Run: `cargo run --release --example three_arm_scene [-- --duration 16 --out docs/three_arm_scene --quiet]`
//!
//! The cell is `data/three_vs050_cell.urdf`: three VS050 arms, the scope
//! through trocar S between and behind the two working ports A and B. One
//! hierarchy over all 18 joints, 500 Hz:
//!
//! * level 1: the three RCMs (gain 100, step correction), insertion ranges
//!   (scope 20-80 mm, instruments 40-160 mm), joint position and velocity
//!   limits, every shaft-shaft surface distance >= 10 mm, the lens >= 5 mm
//!   above the tissue;
//! * level 2: both instrument tips follow their paths (tip A swings across
//!   the image, tip B draws a small circle);
//! * level 3, the view: the tips' centroid centred (`ImageCentroidTask`),
//!   their spread held at a quarter of the image height through the scope's
//!   depth (`ImageSpreadTask`), both tips kept 100 px inside the image
//!   (`KeepInViewConstraint`), a level horizon (`HorizonTask`), and, for a
//!   calm camera, both tips inside a central box (`ImageDeadBandConstraint`)
//!   with the centring and zoom at a low gain.
//!
//! Five runs: everything on (`calm`); plain centring (gain 10, the tips'
//! motion compensated, no dead-band); the calm camera without its
//! dead-band rows; no view rows (no keep-in-view, no zoom, plain centring:
//! the negative control); no horizon task; and the calm camera with the
//! scope kept at least 45 mm deep (`beyond_view`: it cannot keep both tips
//! in its dead-band, and the view level reports the ticks it relaxed). Prints their figures; with `--out DIR` writes `summary.json` and
//! SVG plots (both tips' image paths with the margin and the dead-band,
//! the horizon error, the distances against their threshold).

mod plots;
mod scene;

use std::error::Error;
use std::io::Write as _;
use std::path::PathBuf;

use scene::SceneOptions;

/// The six runs, by their `summary.json` names.
pub const RUNS: [(&str, SceneOptions); 6] = [
    (
        "calm",
        SceneOptions {
            view: true,
            horizon: true,
            calm: true,
            dead_band: true,
            scope_min_depth: scene::SCOPE_MIN_DEPTH,
        },
    ),
    (
        "plain_centring",
        SceneOptions {
            view: true,
            horizon: true,
            calm: false,
            dead_band: false,
            scope_min_depth: scene::SCOPE_MIN_DEPTH,
        },
    ),
    (
        "calm_without_dead_band",
        SceneOptions {
            view: true,
            horizon: true,
            calm: true,
            dead_band: false,
            scope_min_depth: scene::SCOPE_MIN_DEPTH,
        },
    ),
    (
        "without_view_rows",
        SceneOptions {
            view: false,
            horizon: true,
            calm: false,
            dead_band: false,
            scope_min_depth: scene::SCOPE_MIN_DEPTH,
        },
    ),
    (
        "without_horizon",
        SceneOptions {
            view: true,
            horizon: false,
            calm: true,
            dead_band: true,
            scope_min_depth: scene::SCOPE_MIN_DEPTH,
        },
    ),
    (
        "beyond_view",
        SceneOptions {
            view: true,
            horizon: true,
            calm: true,
            dead_band: true,
            scope_min_depth: 0.045,
        },
    ),
];

fn arg(name: &str) -> Option<String> {
    std::env::args().skip_while(|a| a != name).nth(1)
}

fn run() -> Result<(), Box<dyn Error>> {
    let seconds: f64 = match arg("--duration") {
        Some(s) => s.parse().map_err(|e| format!("--duration `{s}`: {e}"))?,
        None => 2.0 * scene::PERIOD,
    };
    let quiet = std::env::args().any(|a| a == "--quiet");
    let mut runs = Vec::new();
    for (name, options) in RUNS {
        runs.push((name, scene::simulate(options, seconds)?));
    }
    let mut json = serde_json::Map::new();
    for (name, run) in &runs {
        json.insert((*name).to_owned(), run.summary());
    }
    let json = serde_json::Value::Object(json);
    let mut text = format!(
        "three-arm scene: 18 joints, {} ticks at {:.0} Hz\n",
        runs[0].1.samples.len(),
        1.0 / scene::DT
    );
    if std::env::args().any(|a| a == "--trace") {
        text += "run                    t [s]  path err [mm]  tip A (u, v) [px]  tip B (u, v) [px]  depth [mm]  horizon [deg]  shafts min [mm]\n";
        let every = (0.5 / scene::DT).round() as usize;
        for (name, run) in &runs {
            for x in run.samples.iter().step_by(every) {
                text += &format!(
                    "{name:<20} {:>7.2} {:>10.3} {:>9.0} {:>6.0} {:>10.0} {:>6.0} {:>10.1} {:>12.2} {:>12.2}\n",
                    x.t,
                    x.path_error * 1e3,
                    x.pixel[0][0],
                    x.pixel[0][1],
                    x.pixel[1][0],
                    x.pixel[1][1],
                    x.scope_depth * 1e3,
                    x.horizon.to_degrees(),
                    x.shafts.iter().fold(f64::INFINITY, |a, b| a.min(*b)) * 1e3,
                );
            }
        }
    }
    text += &serde_json::to_string_pretty(&json)?;
    text.push('\n');
    if let Some(dir) = arg("--out") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir)?;
        std::fs::write(
            dir.join("summary.json"),
            serde_json::to_string_pretty(&json)? + "\n",
        )?;
        plots::all(&runs, &dir)?;
        text += &format!("wrote summary.json and plots to {}\n", dir.display());
    }
    if !quiet {
        match std::io::stdout().lock().write_all(text.as_bytes()) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            other => other?,
        }
    }
    Ok(())
}

#[allow(dead_code)] // the closed-loop test includes the scene module only
fn main() {
    if let Err(e) = run() {
        eprintln!("three_arm_scene: {e}");
        std::process::exit(2);
    }
}
