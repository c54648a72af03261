//! The Panda collision scene (`examples/panda_collision`) in closed loop, 6 s
//! at 500 Hz, with and without its collision rows:
//!
//! * with the rows every checked pair (measured by brute force, not only
//!   those with rows) stays >= d_safe = 10 mm up to 1 mm of slack (a
//!   first-order damper over an explicit Euler step on curved hulls), the
//!   row budget of 16 is never short, and the hand reaches the targets it
//!   can reach (within 1 cm) and stops above the table for the one it
//!   cannot;
//! * without them the hand goes through the table and a finger into the
//!   first link (both distances < 0);
//! * a scene tick with the rows allocates nothing;
//! * `docs/panda_collision/summary.json` is today's code, and the README's
//!   figures are that file's.

#[path = "../examples/panda_collision/scene.rs"]
#[allow(dead_code)]
mod scene;

mod counting_allocator;

use std::sync::OnceLock;

use scene::{D_SAFE, Trace};

/// Slack below d_safe the damper may leave \[m\].
const SLACK: f64 = 1e-3;

fn runs() -> &'static (Trace, Trace) {
    static RUNS: OnceLock<(Trace, Trace)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let scene = scene::load().unwrap();
        let ticks = scene::Run::total_ticks();
        (
            scene::simulate(&scene, true, ticks).unwrap(),
            scene::simulate(&scene, false, ticks).unwrap(),
        )
    })
}

#[test]
fn with_rows_nothing_comes_closer_than_d_safe_and_without_them_it_collides() {
    let (with, without) = runs();
    assert!(
        with.worst.0 >= D_SAFE - SLACK,
        "with rows: {:?}",
        with.worst
    );
    assert_eq!(with.dropped_max, 0, "the row budget was short");
    assert!(
        with.rows_used_max >= 2,
        "the rows acted: {}",
        with.rows_used_max
    );
    assert!(without.worst.0 < 0.0, "without rows: {:?}", without.worst);
    assert!(
        without.worst.2 == "table",
        "the hand went through the table: {:?}",
        without.worst
    );
    assert!(
        without.worst_self.0 < 0.0,
        "without rows, self: {:?}",
        without.worst_self
    );
    // Targets: the first is under the table (reached only without rows),
    // the others are reached in both runs.
    assert!(with.target_errors[0] > 0.1 && without.target_errors[0] < 0.01);
    for t in [with, without] {
        assert!(
            t.target_errors[1..].iter().all(|e| *e < 0.01),
            "{:?}",
            t.target_errors
        );
    }
}

#[test]
fn a_tick_with_the_collision_rows_does_not_allocate() {
    let scene = scene::load().unwrap();
    let mut run = scene::Run::new(&scene, true).unwrap();
    // Into the part where the rows act (the hand above the table).
    for _ in 0..800 {
        run.tick().unwrap();
    }
    let (n, ()) = counting_allocator::count(|| {
        for _ in 0..200 {
            run.tick().unwrap();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 200 ticks");
    let set = run.hqp.constraint(run.collision.unwrap()).unwrap();
    assert!(set.pairs().count() > 0, "rows in use during the count");
}

#[test]
fn the_committed_summary_and_the_readme_are_the_code() {
    let root = env!("CARGO_MANIFEST_DIR");
    let committed: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{root}/docs/panda_collision/summary.json")).unwrap(),
    )
    .unwrap();
    let (with, without) = runs();
    for (key, t) in [("with_rows", with), ("without_rows", without)] {
        let c = &committed[key];
        let close = |k: &str, v: f64| (c[k].as_f64().unwrap() - v).abs() < 1e-9;
        assert!(close("min_distance_m", t.worst.0), "{key}: {c}");
        assert!(close("min_self_distance_m", t.worst_self.0), "{key}: {c}");
        assert_eq!(c["min_pair"][0], t.worst.1.as_str());
        assert_eq!(c["min_pair"][1], t.worst.2.as_str());
    }
    let readme = std::fs::read_to_string(format!("{root}/README.md")).unwrap();
    let row = |label: &str| {
        readme
            .lines()
            .find(|l| l.starts_with(label))
            .unwrap_or_else(|| panic!("no README row `{label}`"))
            .split('|')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .skip(1)
            .map(str::to_owned)
            .collect::<Vec<_>>()
    };
    let mm = |v: f64| format!("{:.1}", v * 1000.0);
    assert_eq!(
        row("| smallest distance, any pair (mm)"),
        [mm(with.worst.0), mm(without.worst.0)]
    );
    assert_eq!(
        row("| smallest distance, self pairs (mm)"),
        [mm(with.worst_self.0), mm(without.worst_self.0)]
    );
}
