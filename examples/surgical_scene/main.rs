//! Two arms in one laparoscopic cell: an endoscope that follows an
//! instrument and never touches it.
//!
//! Run: `cargo run --release --example surgical_scene [-- --duration 16 --out target/scene --quiet]`
//!
//! The cell is `data/dual_vs050_cell.urdf` (two VS050 arms, trocars 10 cm
//! apart, shafts meeting at 60 degrees). Arm A holds a 10 mm endoscope
//! through trocar A, arm B a 5 mm instrument through trocar B, both 0.30 m
//! from flange to tip. One hierarchy over all 12 joints, 500 Hz:
//!
//! * level 1: both RCMs (vector form, gain 100, step correction), both
//!   insertion depths bounded (scope 30-70 mm, instrument 40-160 mm), hard
//!   joint position and velocity limits, and the distance constraints:
//!   shaft to shaft >= 10 mm (capsules of 5 and 2.5 mm radius), lens (a
//!   5 mm sphere) >= 5 mm above the tissue plane z = 0.176 m, instrument
//!   tip above it;
//! * level 2: the instrument tip follows a figure-eight (8 s period) through
//!   the cell's target; the camera centres the instrument tip (image-point
//!   task, true depth) and keeps it 100 px inside the image; the scope keeps
//!   its working depth of 50 mm. Nothing else: the least-norm solution
//!   leaves the remaining freedom (each tool's roll) alone.
//!
//! The run is made twice, with and without the distance constraints: the
//! second shows the collision the first prevents. Prints the figures of both;
//! with `--out DIR` writes `summary.json` and SVG plots of the distances
//! against their thresholds, the tip's image path and the RCM errors.

mod plots;
mod scene;

use std::error::Error;
use std::io::Write as _;
use std::path::PathBuf;

use scene::SceneOptions;

/// `x` with 5 significant digits (and no exponent for ordinary sizes).
fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let decimals = (4 - x.abs().log10().floor() as i32).clamp(0, 12) as usize;
    format!("{x:.decimals$}")
}

fn arg(name: &str) -> Option<String> {
    std::env::args().skip_while(|a| a != name).nth(1)
}

fn run() -> Result<(), Box<dyn Error>> {
    let seconds: f64 = match arg("--duration") {
        Some(s) => s.parse().map_err(|e| format!("--duration `{s}`: {e}"))?,
        None => 2.0 * scene::PERIOD,
    };
    let quiet = std::env::args().any(|a| a == "--quiet");
    let with = scene::simulate(SceneOptions::default(), seconds)?;
    let without = scene::simulate(
        SceneOptions {
            distance: false,
            ..SceneOptions::default()
        },
        seconds,
    )?;
    let (a, b) = (with.summary(), without.summary());
    let mut text = String::new();
    use std::fmt::Write as _;
    writeln!(
        text,
        "surgical scene: 12 joints, {} ticks at {:.0} Hz, figure-eight of {} s",
        with.samples.len(),
        1.0 / scene::DT,
        scene::PERIOD
    )?;
    writeln!(
        text,
        "   t [s]  shafts on/off [mm]   path error on/off [mm]   centring on/off [px]  scope depth on/off [mm]"
    )?;
    let every = (0.5 / scene::DT).round() as usize;
    for (x, y) in with.samples.iter().zip(&without.samples).step_by(every) {
        writeln!(
            text,
            "{:>8.2} {:>9.2} {:>9.2} {:>12.3} {:>11.3} {:>11.1} {:>10.1} {:>10.1} {:>10.1}",
            x.t,
            x.shafts * 1e3,
            y.shafts * 1e3,
            x.path_error * 1e3,
            y.path_error * 1e3,
            x.centring,
            y.centring,
            x.depth[0] * 1e3,
            y.depth[0] * 1e3
        )?;
    }
    writeln!(
        text,
        "{:<34} {:>16} {:>16}",
        "", "constraints on", "constraints off"
    )?;
    let rows: [(&str, &str, &str); 9] = [
        ("min shaft-shaft distance [mm]", "shaft_distance_min_mm", ""),
        ("min lens-tissue distance [mm]", "lens_tissue_min_mm", ""),
        ("min tip-tissue distance [mm]", "tip_tissue_min_mm", ""),
        ("RCM max, scope [mm]", "rcm_error_mm", "scope"),
        ("RCM max, instrument [mm]", "rcm_error_mm", "instrument"),
        ("tip in view (margin) [%]", "visibility", ""),
        ("centring error median [px]", "centring_error_px", "median"),
        ("centring error p95 [px]", "centring_error_px", "p95"),
        ("solve time median [us]", "solve_time_us", "median"),
    ];
    for (label, key, sub) in rows {
        let get = |v: &serde_json::Value| {
            let x = &v[key];
            let x = if sub.is_empty() {
                x
            } else if key == "rcm_error_mm" {
                &x[sub]["max"]
            } else {
                &x[sub]
            };
            let x = x.as_f64().unwrap_or(f64::NAN);
            if key == "visibility" { x * 100.0 } else { x }
        };
        writeln!(
            text,
            "{label:<34} {:>16} {:>16}",
            sig(get(&a)),
            sig(get(&b))
        )?;
    }
    if let Some(dir) = arg("--out") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir)?;
        let json = serde_json::json!({"with_distance": a, "without_distance": b});
        std::fs::write(
            dir.join("summary.json"),
            serde_json::to_string_pretty(&json)? + "\n",
        )?;
        plots::all(&with, &without, &dir)?;
        writeln!(text, "wrote summary.json and plots to {}", dir.display())?;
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
        eprintln!("surgical_scene: {e}");
        std::process::exit(2);
    }
}
