//! The two-arm surgical scene in closed loop (`examples/surgical_scene`),
//! two figure-eights (16 s at 500 Hz), with and without the distance
//! constraints:
//!
//! * with them, the shafts' surfaces stay at least `SHAFT_SAFE` = 10 mm
//!   apart up to 1 um (a first-order damper over one explicit Euler step
//!   leaves a second-order residual; observed 0.3 um), the lens at least
//!   5 mm and the instrument tip at least 0.5 mm above the tissue, over the
//!   whole run; both RCM errors stay below 0.0002 mm; the instrument tip is
//!   in view (100 px margin) on at least 99 % of the ticks;
//! * without them (the negative control) the instrument runs into the
//!   scope: the shafts come closer than 10 mm (observed -1.4 mm: the
//!   surfaces overlap);
//! * a scene tick (kinematics, targets, solve, integration) allocates
//!   nothing, also while the distance rows act.

#[path = "../examples/surgical_scene/scene.rs"]
#[allow(dead_code)]
mod scene;

mod counting_allocator;

use scene::{SceneOptions, simulate};

const SECONDS: f64 = 2.0 * scene::PERIOD;

fn min(samples: &[scene::Sample], f: fn(&scene::Sample) -> f64) -> f64 {
    samples.iter().map(f).fold(f64::INFINITY, f64::min)
}

fn max(samples: &[scene::Sample], f: fn(&scene::Sample) -> f64) -> f64 {
    samples.iter().map(f).fold(0.0, f64::max)
}

#[test]
fn the_constraints_keep_the_shafts_apart_and_the_lens_off_the_tissue() {
    let run = simulate(SceneOptions::default(), SECONDS).unwrap();
    let s = &run.samples;
    assert_eq!(s.len(), (SECONDS / scene::DT).round() as usize);
    let shafts = min(s, |x| x.shafts);
    assert!(
        shafts >= scene::SHAFT_SAFE - 1e-6,
        "shafts {} mm apart",
        shafts * 1e3
    );
    let lens = min(s, |x| x.lens);
    assert!(lens >= scene::LENS_SAFE - 1e-6, "lens {} mm", lens * 1e3);
    let tip = min(s, |x| x.tip);
    assert!(tip >= scene::TIP_SAFE - 1e-6, "tip {} mm", tip * 1e3);
    for (arm, k) in [("scope", 0), ("instrument", 1)] {
        let rcm = s.iter().map(|x| x.rcm[k]).fold(0.0, f64::max);
        assert!(rcm <= 0.0002e-3, "{arm} RCM error max {} mm", rcm * 1e3);
    }
    let in_view = s.iter().filter(|x| x.in_view).count() as f64 / s.len() as f64;
    assert!(
        in_view >= 0.99,
        "tip in view on {:.2} % of ticks",
        in_view * 100.0
    );
    // The constraint acted: the shafts reached the safe distance (to 0.1 mm).
    assert!(
        shafts <= scene::SHAFT_SAFE + 1e-4,
        "min {} mm",
        shafts * 1e3
    );
    // And the instrument still followed its path (its lag at gain 20 is
    // about 1.5 mm; the scope made room).
    let lag = max(s, |x| x.path_error);
    assert!(lag < 3e-3, "path error max {} mm", lag * 1e3);
    assert!(
        s.iter().all(|x| x.optimal),
        "every level optimal on every tick"
    );
}

#[test]
fn without_the_constraints_the_instrument_runs_into_the_scope() {
    let run = simulate(
        SceneOptions {
            distance: false,
            ..SceneOptions::default()
        },
        SECONDS,
    )
    .unwrap();
    let shafts = min(&run.samples, |x| x.shafts);
    assert!(
        shafts < scene::SHAFT_SAFE,
        "the negative control should collide: shafts {} mm apart",
        shafts * 1e3
    );
    assert!(shafts < 0.0, "surfaces overlap: {} mm", shafts * 1e3);
}

#[test]
fn a_scene_tick_does_not_allocate() {
    let mut scene = scene::Scene::new(SceneOptions::default()).unwrap();
    // Warm up, then count through the part of the figure-eight where the
    // shaft-shaft row acts (t = 1 to 3 s).
    for _ in 0..100 {
        scene.tick().unwrap();
    }
    let (allocations, ()) = counting_allocator::count(|| {
        for _ in 0..1400 {
            scene.tick().unwrap();
        }
    });
    assert_eq!(allocations, 0, "allocations in 1400 scene ticks");
    let s = scene.sample().unwrap();
    assert!(
        s.shafts < scene::SHAFT_SAFE + 1e-3,
        "the row was active: {} mm",
        s.shafts * 1e3
    );
}

#[test]
fn absurd_durations_are_refused() {
    for seconds in [-1.0, f64::NAN, f64::INFINITY, 1e9] {
        assert!(
            simulate(SceneOptions::default(), seconds).is_err(),
            "{seconds}"
        );
    }
}

/// The README's scene table is the committed run (`docs/scene/summary.json`)
/// to the digits it prints, and that run is what the code gives today
/// (every figure but the solve times, which depend on the machine).
#[test]
fn the_readme_table_is_the_committed_run_and_the_committed_run_is_the_code() {
    let root = env!("CARGO_MANIFEST_DIR");
    let committed: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{root}/docs/scene/summary.json")).unwrap(),
    )
    .unwrap();
    let readme = std::fs::read_to_string(format!("{root}/README.md")).unwrap();
    let runs = ["with_distance", "without_distance"];
    let rows: [(&str, &[&[&str]]); 7] = [
        (
            "min shaft-shaft distance (mm)",
            &[&["shaft_distance_min_mm"]],
        ),
        ("min lens-tissue distance (mm)", &[&["lens_tissue_min_mm"]]),
        (
            "RCM error max, scope / instrument (mm)",
            &[
                &["rcm_error_mm", "scope", "max"],
                &["rcm_error_mm", "instrument", "max"],
            ],
        ),
        (
            "scope insertion depth min / max (mm)",
            &[&["scope_depth_mm", "min"], &["scope_depth_mm", "max"]],
        ),
        ("tip in view, 100 px margin (%)", &[&["visibility"]]),
        (
            "centring error median / p95 (px)",
            &[
                &["centring_error_px", "median"],
                &["centring_error_px", "p95"],
            ],
        ),
        (
            "solve time per scene tick, median (us)",
            &[&["solve_time_us", "median"]],
        ),
    ];
    for (label, keys) in rows {
        let line = readme
            .lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap_or_else(|| panic!("no README row `{label}`"));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        for (column, run) in runs.iter().enumerate() {
            for (printed, key) in cells[2 + column].split('/').zip(keys.iter()) {
                let printed = printed.trim();
                let decimals = printed.split('.').nth(1).map_or(0, str::len);
                let x: f64 = printed.parse().unwrap();
                let mut v = &committed[run];
                for k in key.iter() {
                    v = &v[k];
                }
                let mut value = v.as_f64().unwrap();
                if key[0] == "visibility" {
                    value *= 100.0;
                }
                let half_unit = 0.5 * 10f64.powi(-(decimals as i32));
                assert!(
                    (x - value).abs() <= half_unit * (1.0 + 1e-9),
                    "README says {x} for {label}, {run}; summary.json {value}"
                );
            }
        }
    }
    // The committed run is today's code.
    for (run, distance) in runs.iter().zip([true, false]) {
        let options = SceneOptions {
            distance,
            ..SceneOptions::default()
        };
        let mut today = simulate(options, SECONDS).unwrap().summary();
        let mut saved = committed[run].clone();
        today["solve_time_us"] = serde_json::Value::Null;
        saved["solve_time_us"] = serde_json::Value::Null;
        assert_eq!(
            today, saved,
            "{run}: regenerate with `cargo run --release --example surgical_scene -- --quiet --out docs/scene`"
        );
    }
}
