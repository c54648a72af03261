//! Kinematics on the VS050: `update` (all frame poses) and a frame Jacobian.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState, Model};

fn kinematics(c: &mut Criterion) {
    let model = Arc::new(
        Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/data/vs050.urdf"))
            .expect("VS050 model"),
    );
    let flange = model.frame_id("flange").expect("flange frame");
    let mut state = KinematicState::new(model.clone());
    let q = [0.1, 0.45, 1.37, -0.2, 0.61, -1.57];
    let mut jac = Mat::<f64>::zeros(6, model.dof());

    let mut group = c.benchmark_group("kinematics");
    group.bench_function("vs050/update", |b| {
        b.iter(|| state.update(black_box(&q)).expect("valid q"))
    });
    group.bench_function("vs050/frame_jacobian_world_aligned", |b| {
        b.iter(|| {
            state
                .frame_jacobian_into(black_box(flange), JacobianFrame::WorldAligned, jac.as_mut())
                .expect("flange Jacobian")
        })
    });
    group.finish();
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
