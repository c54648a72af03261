//! The batch API on the Panda (issue 24): 1000 reach problems (targets the
//! TCP has at configurations up to 0.5 rad from the start in every joint),
//! solved to 1e-5 m and 1e-4 rad with one and with two threads.
//! Problems per second per core = 1000 / (median time x threads).

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use hqp::batch::{ReachProblem, ReachSettings, reach_batch};
use hqp::model::{KinematicState, Model};

fn problems() -> (Arc<Model>, ReachSettings, Vec<ReachProblem>) {
    let model = Arc::new(Model::from_urdf_file("data/panda_arm.urdf").expect("Panda"));
    let tcp = model.frame_id("panda_hand_tcp").expect("tcp");
    let start = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let (lo, hi) = (model.lower_limits(), model.upper_limits());
    let mut state = KinematicState::new(model.clone());
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut rand = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let problems = (0..1000)
        .map(|_| {
            let q: Vec<f64> = start
                .iter()
                .enumerate()
                .map(|(i, s)| (s + 0.5 * rand()).clamp(lo[i] + 0.01, hi[i] - 0.01))
                .collect();
            state.update(&q).expect("q");
            ReachProblem::new(start.to_vec(), *state.frame_pose(tcp).expect("tcp"))
        })
        .collect();
    (model, ReachSettings::new(tcp), problems)
}

fn batch(c: &mut Criterion) {
    let (model, settings, problems) = problems();
    let mut group = c.benchmark_group("batch/panda_reach_1000");
    group.sample_size(10);
    for threads in [1, 2] {
        let s = settings.clone().with_threads(threads);
        group.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| black_box(reach_batch(&model, &problems, &s).expect("batch")))
        });
    }
    group.finish();
}

criterion_group!(benches, batch);
criterion_main!(benches);
