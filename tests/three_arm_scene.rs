//! The three-arm surgical scene in closed loop (`examples/three_arm_scene`,
//! issue 26), two periods (16 s at 500 Hz), in its six runs:
//!
//! * with the view rows (keep-in-view for both tips, zoom) both tips stay
//!   100 px inside the image on >= 99 % of the ticks; without them (the
//!   negative control, centring only) at least one leaves the margin;
//! * with `HorizonTask` the horizon error stays <= 1 deg; without it the
//!   image rolls by more than 10 deg;
//! * the calm camera (dead-band rows and weak centring of the tips taken
//!   as static) travels less than half the path of plain centring and its
//!   angular jitter is less than a third, at equal visibility; without its
//!   dead-band rows a tip leaves the central box (so the rows act);
//! * in every run each RCM error stays <= 0.001 mm and every shaft-shaft
//!   distance >= the safe 10 mm up to 1 um (a first-order damper over one
//!   explicit Euler step leaves a second-order residual, as in
//!   `tests/surgical_scene.rs`), the lens above the tissue, the instruments
//!   on their paths;
//! * with the scope kept too deep to see both tips in its dead-band, the
//!   view level relaxes and reports it, the levels above it untouched;
//! * a scene tick allocates nothing;
//! * the README's table is `docs/three_arm_scene/summary.json`, and that
//!   file is today's code.

#[path = "../examples/three_arm_scene/scene.rs"]
#[allow(dead_code)]
mod scene;

mod counting_allocator;

use std::sync::OnceLock;

use scene::{SceneOptions, simulate};

const SECONDS: f64 = 2.0 * scene::PERIOD;

/// The example's five runs, by name (as `examples/three_arm_scene/main.rs`).
const RUNS: [(&str, SceneOptions); 6] = [
    ("calm", opts(true, true, true, true, scene::SCOPE_MIN_DEPTH)),
    (
        "plain_centring",
        opts(true, true, false, false, scene::SCOPE_MIN_DEPTH),
    ),
    (
        "calm_without_dead_band",
        opts(true, true, true, false, scene::SCOPE_MIN_DEPTH),
    ),
    (
        "without_view_rows",
        opts(false, true, false, false, scene::SCOPE_MIN_DEPTH),
    ),
    (
        "without_horizon",
        opts(true, false, true, true, scene::SCOPE_MIN_DEPTH),
    ),
    ("beyond_view", opts(true, true, true, true, 0.045)),
];

const fn opts(
    view: bool,
    horizon: bool,
    calm: bool,
    dead_band: bool,
    scope_min_depth: f64,
) -> SceneOptions {
    SceneOptions {
        view,
        horizon,
        calm,
        dead_band,
        scope_min_depth,
    }
}

/// Each run's summary, computed once for all tests.
fn summaries() -> &'static Vec<(&'static str, serde_json::Value)> {
    static CACHE: OnceLock<Vec<(&'static str, serde_json::Value)>> = OnceLock::new();
    CACHE.get_or_init(|| {
        RUNS.iter()
            .map(|(name, o)| (*name, simulate(*o, SECONDS).unwrap().summary()))
            .collect()
    })
}

fn run(name: &str) -> &'static serde_json::Value {
    &summaries().iter().find(|(n, _)| *n == name).unwrap().1
}

fn f(v: &serde_json::Value, path: &[&str]) -> f64 {
    let mut v = v;
    for k in path {
        v = &v[*k];
    }
    v.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number: {v}"))
}

#[test]
fn the_example_runs_are_the_tests_runs() {
    let main = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/three_arm_scene/main.rs"
    ))
    .unwrap();
    for (name, o) in RUNS {
        let depth = if o.scope_min_depth == scene::SCOPE_MIN_DEPTH {
            "scene::SCOPE_MIN_DEPTH".to_owned()
        } else {
            format!("{}", o.scope_min_depth)
        };
        let block = format!(
            "\"{name}\",\n        SceneOptions {{\n            view: {},\n            horizon: {},\n            calm: {},\n            dead_band: {},\n            scope_min_depth: {depth},",
            o.view, o.horizon, o.calm, o.dead_band
        );
        assert!(main.contains(&block), "run `{name}` differs in main.rs");
    }
}

#[test]
fn the_view_rows_keep_both_tips_in_view_and_without_them_one_leaves() {
    for name in [
        "calm",
        "plain_centring",
        "calm_without_dead_band",
        "without_horizon",
    ] {
        for tip in ["a", "b"] {
            let v = f(run(name), &["visibility", tip]);
            assert!(v >= 0.99, "{name}: tip {tip} in view on {:.2} %", v * 100.0);
        }
    }
    let off = run("without_view_rows");
    let worst = f(off, &["visibility", "a"]).min(f(off, &["visibility", "b"]));
    assert!(
        worst < 0.99,
        "the negative control should lose a tip: {:.2} %",
        worst * 100.0
    );
}

#[test]
fn the_horizon_task_levels_the_image_and_without_it_the_image_rolls() {
    for name in [
        "calm",
        "plain_centring",
        "calm_without_dead_band",
        "without_view_rows",
    ] {
        let s = run(name);
        assert_eq!(s["horizon_error_deg"]["always_defined"], true, "{name}");
        let max = f(s, &["horizon_error_deg", "max"]);
        assert!(max <= 1.0, "{name}: horizon error max {max} deg");
    }
    let off = f(run("without_horizon"), &["horizon_error_deg", "max"]);
    assert!(
        off > 10.0,
        "without the task the image should roll: {off} deg"
    );
}

/// Stated factors: the calm camera's path length is less than half, and
/// its angular jitter less than a third, of plain centring's.
#[test]
fn the_dead_band_calms_the_camera_at_equal_visibility() {
    let (calm, plain) = (run("calm"), run("plain_centring"));
    let path = [calm, plain].map(|s| f(s, &["camera_path_length_mm"]));
    let jitter = [calm, plain].map(|s| f(s, &["camera_jitter_deg_s2"]));
    assert!(path[0] * 2.0 <= path[1], "path length {path:?} mm");
    assert!(jitter[0] * 3.0 <= jitter[1], "jitter {jitter:?} deg/s^2");
    for tip in ["a", "b"] {
        let v = [calm, plain].map(|s| f(s, &["visibility", tip]));
        assert!(v[0] >= v[1], "visibility of tip {tip}: {v:?}");
        let inside = f(calm, &["in_dead_band", tip]);
        assert!(inside >= 0.99, "calm: tip {tip} in the dead-band {inside}");
    }
    // The rows act: without them the weak centring lets a tip out.
    let without = run("calm_without_dead_band");
    let worst = f(without, &["in_dead_band", "a"]).min(f(without, &["in_dead_band", "b"]));
    assert!(worst < 0.95, "without the dead-band rows: {worst}");
}

/// With the scope kept 45 mm deep (it cannot back out far enough to hold
/// both tips in its dead-band), the view level gives way: it reports the
/// ticks it relaxed, a tip leaves the dead-band, and the levels above it
/// (RCMs, distances, the instruments' paths: checked in every run below)
/// are untouched.
#[test]
fn when_the_scope_cannot_follow_the_view_gives_way_and_says_so() {
    let s = run("beyond_view");
    let relaxed = f(s, &["view_relaxed_ticks"]);
    assert!(relaxed > 0.0, "the view level should report relaxed ticks");
    let worst = f(s, &["in_dead_band", "a"]).min(f(s, &["in_dead_band", "b"]));
    assert!(worst < 0.99, "a tip should leave the dead-band: {worst}");
    // The depth bound holds to 10 um (observed 2 um: the bound is a
    // velocity row over an explicit Euler step on a pivoting shaft).
    let depth = f(s, &["scope_depth_mm", "min"]);
    assert!(depth >= 45.0 - 0.01, "scope depth min {depth} mm");
    for name in [
        "calm",
        "plain_centring",
        "without_view_rows",
        "without_horizon",
    ] {
        assert_eq!(run(name)["view_relaxed_ticks"], 0, "{name}");
    }
}

#[test]
fn rcms_and_distances_hold_in_every_run() {
    for (name, s) in summaries() {
        for arm in ["scope", "instrument_a", "instrument_b"] {
            let rcm = f(s, &["rcm_error_max_mm", arm]);
            assert!(rcm <= 0.001, "{name}: {arm} RCM max {rcm} mm");
        }
        for pair in ["scope_a", "scope_b", "a_b"] {
            let d = f(s, &["shaft_distance_min_mm", pair]);
            assert!(
                d >= scene::SHAFT_SAFE * 1e3 - 1e-3,
                "{name}: shafts {pair} {d} mm apart"
            );
        }
        let lens = f(s, &["lens_tissue_min_mm"]);
        assert!(
            lens >= scene::LENS_SAFE * 1e3 - 1e-3,
            "{name}: lens {lens} mm"
        );
        let lag = f(s, &["path_error_max_mm"]);
        assert!(lag < 3.0, "{name}: path error max {lag} mm");
        assert_eq!(s["non_optimal_ticks"], 0, "{name}: levels 1-2 optimal");
        assert_eq!(s["ticks"], (SECONDS / scene::DT).round() as u64, "{name}");
    }
    // The negative control brings the scope to the safe distance: the
    // distance rows act there.
    let d = f(
        run("without_view_rows"),
        &["shaft_distance_min_mm", "scope_b"],
    );
    assert!(d <= scene::SHAFT_SAFE * 1e3 + 0.1, "min {d} mm");
}

/// The set-up configuration of `data/three_vs050_cell.urdf` (the seed
/// trial's q0 on the scope arm, the two-arm cell's 60 deg set-up on the
/// instrument arms) puts each shaft through its trocar.
#[test]
fn the_cell_starts_on_its_three_rcms() {
    use hqp::tasks::{FramePoint, RcmForm, RcmTask, Shaft};
    let (model, frames, q) = scene::cell().unwrap();
    let mut state = hqp::model::KinematicState::new(model);
    state.update(&q).unwrap();
    let shafts = [
        (frames.s_flange, frames.s_tip),
        (frames.flange[0], frames.tip[0]),
        (frames.flange[1], frames.tip[1]),
    ];
    for (k, (a, b)) in shafts.into_iter().enumerate() {
        let shaft = Shaft::new(FramePoint::origin(a), FramePoint::origin(b));
        let rcm = RcmTask::new(shaft, frames.trocar[k], RcmForm::Full).unwrap();
        let e = rcm.rcm_error(&state).unwrap();
        assert!(e < 1e-12, "arm {k}: RCM error {e} m at the set-up");
        let depth = rcm.insertion_depth(&state).unwrap();
        assert!((depth - 0.05).abs() < 1e-9, "arm {k}: depth {depth} m");
    }
}

#[test]
fn a_three_arm_tick_does_not_allocate() {
    for options in [RUNS[0].1, RUNS[1].1] {
        let mut scene = scene::Scene::new(options).unwrap();
        for _ in 0..100 {
            scene.tick().unwrap();
        }
        let (allocations, ()) = counting_allocator::count(|| {
            for _ in 0..1000 {
                scene.tick().unwrap();
            }
        });
        assert_eq!(allocations, 0, "allocations in 1000 ticks, {options:?}");
    }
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

/// The README's three-arm table is the committed run
/// (`docs/three_arm_scene/summary.json`) to the digits it prints, and that
/// run is today's code (every figure but the tick times).
#[test]
fn the_readme_table_is_the_committed_run_and_the_committed_run_is_the_code() {
    let root = env!("CARGO_MANIFEST_DIR");
    let committed: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{root}/docs/three_arm_scene/summary.json")).unwrap(),
    )
    .unwrap();
    let readme = std::fs::read_to_string(format!("{root}/README.md")).unwrap();
    let header = readme
        .lines()
        .find(|l| l.starts_with("| three-arm scene |"))
        .expect("no README three-arm table");
    let columns: Vec<&str> = header.split('|').map(str::trim).skip(2).collect();
    let names: Vec<&str> = RUNS.iter().map(|(n, _)| *n).collect();
    assert_eq!(&columns[..names.len()], &names[..], "README columns");
    let rows: [(&str, &[&[&str]], f64); 10] = [
        (
            "tip A / tip B in view, 100 px margin (%)",
            &[&["visibility", "a"], &["visibility", "b"]],
            100.0,
        ),
        (
            "tip A / tip B inside the dead-band (%)",
            &[&["in_dead_band", "a"], &["in_dead_band", "b"]],
            100.0,
        ),
        (
            "horizon error median / max (deg)",
            &[
                &["horizon_error_deg", "median"],
                &["horizon_error_deg", "max"],
            ],
            1.0,
        ),
        (
            "camera path length (mm)",
            &[&["camera_path_length_mm"]],
            1.0,
        ),
        (
            "camera angular jitter, RMS angular acceleration (deg/s^2)",
            &[&["camera_jitter_deg_s2"]],
            1.0,
        ),
        (
            "centring error median / p99 (px)",
            &[
                &["centring_error_px", "median"],
                &["centring_error_px", "p99"],
            ],
            1.0,
        ),
        (
            "RCM max, scope / A / B (mm)",
            &[
                &["rcm_error_max_mm", "scope"],
                &["rcm_error_max_mm", "instrument_a"],
                &["rcm_error_max_mm", "instrument_b"],
            ],
            1.0,
        ),
        (
            "min shaft distance, S-A / S-B / A-B (mm)",
            &[
                &["shaft_distance_min_mm", "scope_a"],
                &["shaft_distance_min_mm", "scope_b"],
                &["shaft_distance_min_mm", "a_b"],
            ],
            1.0,
        ),
        (
            "view level relaxed or failed (ticks)",
            &[&["view_relaxed_ticks"]],
            1.0,
        ),
        (
            "tick time median / p99 (us)",
            &[&["tick_time_us", "median"], &["tick_time_us", "p99"]],
            1.0,
        ),
    ];
    for (label, keys, scale) in rows {
        let line = readme
            .lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap_or_else(|| panic!("no README row `{label}`"));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        for (column, run) in names.iter().enumerate() {
            let printed: Vec<&str> = cells[2 + column].split('/').map(str::trim).collect();
            assert_eq!(printed.len(), keys.len(), "{label}, {run}");
            for (printed, key) in printed.iter().zip(keys.iter()) {
                let decimals = printed.split('.').nth(1).map_or(0, str::len);
                let x: f64 = printed.parse().unwrap();
                let value = f(&committed[*run], key) * scale;
                let half_unit = 0.5 * 10f64.powi(-(decimals as i32));
                assert!(
                    (x - value).abs() <= half_unit * (1.0 + 1e-9),
                    "README says {x} for {label}, {run}; summary.json {value}"
                );
            }
        }
    }
    for (name, today) in summaries() {
        let mut today = today.clone();
        let mut saved = committed[*name].clone();
        today["tick_time_us"] = serde_json::Value::Null;
        saved["tick_time_us"] = serde_json::Value::Null;
        assert_eq!(
            today, saved,
            "{name}: regenerate with `cargo run --release --example three_arm_scene -- --quiet --out docs/three_arm_scene`"
        );
    }
}
