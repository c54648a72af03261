//! The three-arm scene's tick (`examples/three_arm_scene`, 18 DOF): three
//! RCMs, insertion ranges, joint limits, three shaft-shaft and one
//! lens-tissue distance rows, two path tasks, and the view level (centroid,
//! zoom, two keep-in-view constraints, horizon, and in the calm run two
//! dead-band constraints). Each iteration is the next control tick
//! (kinematics update, targets, the three-level solve, the Euler step),
//! run continuously along the paths.
//!
//! `cargo bench --bench three_arm` prints the median per tick
//! (`three_arm/tick/calm`, `three_arm/tick/plain_centring`).
//!
//! **Instructions per tick**: run the bench binary with
//! `HQP_CALLGRIND_CASE=calm` (or `plain_centring`) and `HQP_TICKS=N` under
//! `valgrind --tool=callgrind`, for `N = 0` and `N = 500`; the difference
//! over 500 is the cost of a tick (the set-up, settling included, cancels).

#[path = "../examples/three_arm_scene/scene.rs"]
#[allow(dead_code)]
mod scene;

use criterion::{Criterion, criterion_group};
use scene::{Scene, SceneOptions};

fn options(name: &str) -> Option<SceneOptions> {
    match name {
        "calm" => Some(SceneOptions::default()),
        "plain_centring" => Some(SceneOptions {
            calm: false,
            dead_band: false,
            ..SceneOptions::default()
        }),
        _ => None,
    }
}

fn three_arm(c: &mut Criterion) {
    let mut group = c.benchmark_group("three_arm");
    for name in ["calm", "plain_centring"] {
        let mut s = Scene::new(options(name).expect("case")).expect("scene");
        group.bench_function(format!("tick/{name}"), |bench| {
            bench.iter(|| s.tick().expect("tick"))
        });
    }
    group.finish();
}

criterion_group!(benches, three_arm);

fn main() {
    if let Ok(name) = std::env::var("HQP_CALLGRIND_CASE") {
        let ticks: usize = std::env::var("HQP_TICKS")
            .ok()
            .and_then(|t| t.parse().ok())
            .unwrap_or(500);
        let Some(options) = options(&name) else {
            eprintln!("unknown case {name}; cases: calm, plain_centring");
            std::process::exit(2);
        };
        let mut s = Scene::new(options).expect("scene");
        for _ in 0..ticks {
            s.tick().expect("tick");
        }
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
