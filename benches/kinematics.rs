//! Kinematics: `update` (all frame poses) and a frame Jacobian on the VS050
//! chain and on a 37-DOF floating-base humanoid tree; URDF loading of long
//! generated chains (500, 1000 and 5000 links).

use std::fmt::Write as _;
use std::hint::black_box;
use std::sync::Arc;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState, Model, RootJoint, UrdfOptions};

/// A humanoid-like tree: free-flyer base + torso (3) + two 7-DOF arms +
/// head (2) + two 6-DOF legs = 6 + 31 = 37 velocity entries.
fn humanoid_urdf() -> String {
    let mut xml = String::from("<robot name=\"humanoid\"><link name=\"pelvis\"/>\n");
    let chain = |xml: &mut String, prefix: &str, parent: &str, n: usize, xyz: &str| -> String {
        let mut parent = parent.to_owned();
        for i in 0..n {
            let link = format!("{prefix}{i}");
            let axis = ["1 0 0", "0 1 0", "0 0 1"][i % 3];
            let origin = if i == 0 { xyz } else { "0 0.02 0.12" };
            writeln!(
                xml,
                "<link name=\"{link}\"/><joint name=\"{prefix}j{i}\" type=\"revolute\"><parent link=\"{parent}\"/>\
                 <child link=\"{link}\"/><origin xyz=\"{origin}\" rpy=\"0.1 0 0.2\"/><axis xyz=\"{axis}\"/>\
                 <limit lower=\"-2\" upper=\"2\" velocity=\"3\" effort=\"10\"/></joint>"
            )
            .expect("write to a String");
            parent = link;
        }
        parent
    };
    let chest = chain(&mut xml, "torso", "pelvis", 3, "0 0 0.1");
    let left = chain(&mut xml, "larm", &chest, 7, "0 0.2 0.3");
    let right = chain(&mut xml, "rarm", &chest, 7, "0 -0.2 0.3");
    chain(&mut xml, "head", &chest, 2, "0 0 0.4");
    chain(&mut xml, "lleg", "pelvis", 6, "0 0.1 -0.1");
    chain(&mut xml, "rleg", "pelvis", 6, "0 -0.1 -0.1");
    for (hand, arm) in [("lhand", &left), ("rhand", &right)] {
        writeln!(
            xml,
            "<link name=\"{hand}\"/><joint name=\"{hand}_fixed\" type=\"fixed\"><parent link=\"{arm}\"/>\
             <child link=\"{hand}\"/><origin xyz=\"0 0 0.1\"/></joint>"
        )
        .expect("write to a String");
    }
    xml + "</robot>"
}

/// A serial chain of `n` revolute links.
fn chain_urdf(n: usize) -> String {
    let mut xml = String::from("<robot name=\"chain\"><link name=\"l0\"/>\n");
    for i in 1..=n {
        writeln!(
            xml,
            "<link name=\"l{i}\"/><joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/>\
             <origin xyz=\"0 0 0.01\" rpy=\"0 0.01 0\"/><axis xyz=\"0 0 1\"/>\
             <limit lower=\"-1\" upper=\"1\" velocity=\"1\" effort=\"1\"/></joint>",
            i - 1
        )
        .expect("write to a String");
    }
    xml + "</robot>"
}

/// A serial chain of `n` revolute links, each with a collision sphere.
fn chain_with_collisions_urdf(n: usize) -> String {
    let mut xml = String::from("<robot name=\"chain\"><link name=\"l0\"/>\n");
    for i in 1..=n {
        writeln!(
            xml,
            "<link name=\"l{i}\"><collision><geometry><sphere radius=\"0.01\"/></geometry></collision></link>\
             <joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/>\
             <origin xyz=\"0 0 0.01\" rpy=\"0 0.01 0\"/><axis xyz=\"0 0 1\"/>\
             <limit lower=\"-1\" upper=\"1\" velocity=\"1\" effort=\"1\"/></joint>",
            i - 1
        )
        .expect("write to a String");
    }
    xml + "</robot>"
}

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

    let options = UrdfOptions::new().with_root_joint(RootJoint::FreeFlyer);
    let humanoid =
        Arc::new(Model::from_urdf_str_with_options(&humanoid_urdf(), &options).expect("humanoid"));
    assert_eq!(humanoid.nv(), 37);
    let hand = humanoid.frame_id("lhand").expect("hand frame");
    let mut state = KinematicState::new(humanoid.clone());
    let mut q = humanoid.neutral();
    for (i, x) in q.iter_mut().enumerate().skip(7) {
        *x = 0.1 * (i as f64).sin();
    }
    let mut jac = Mat::<f64>::zeros(6, humanoid.nv());
    group.bench_function("humanoid37/update", |b| {
        b.iter(|| state.update(black_box(&q)).expect("valid q"))
    });
    group.bench_function("humanoid37/frame_jacobian_local", |b| {
        b.iter(|| {
            state
                .frame_jacobian_into(black_box(hand), JacobianFrame::Local, jac.as_mut())
                .expect("hand Jacobian")
        })
    });
    group.finish();

    let mut group = c.benchmark_group("urdf_load");
    group.sample_size(10);
    for n in [500, 1000, 5000, 10_000, 100_000] {
        let xml = chain_urdf(n);
        group.bench_with_input(BenchmarkId::new("chain", n), &xml, |b, xml| {
            b.iter(|| Model::from_urdf_str(black_box(xml)).expect("chain loads"))
        });
    }
    // Every link with a collision sphere: the collision pass used to search
    // the frames per link (quadratic; issue 25).
    for n in [10_000, 100_000] {
        let xml = chain_with_collisions_urdf(n);
        group.bench_with_input(
            BenchmarkId::new("chain_with_collisions", n),
            &xml,
            |b, xml| b.iter(|| Model::from_urdf_str(black_box(xml)).expect("chain loads")),
        );
    }
    group.finish();
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
