//! The hierarchy solve per tick, for every QP backend: the full control tick
//! of the paper trial in both formulations (kinematics update + every task,
//! constraint and level), on states sampled along the trial; 1, 2 and 3
//! levels on the VS050; 1 to 4 levels on random 7-, 12- and 30-DOF problems;
//! and the two-arm surgical scene's tick (`hqp/scene`: 12 DOF, two RCMs,
//! image point, distance and keep-in-view rows; `examples/surgical_scene`).
//! (`hqp/trial` needs the `trial` feature, on by default.)

#[cfg(feature = "trial")]
#[path = "support/trial_samples.rs"]
mod trial_samples;

#[path = "../examples/surgical_scene/scene.rs"]
#[allow(dead_code)]
mod scene;

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use faer::{Mat, MatMut};
use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::{UnitQuaternion, Vector3};
use hqp::solver::{BackendKind, Hqp, HqpSettings};
use hqp::tasks::{FrameOrientationTask, FramePositionTask, PostureTask, Task, TaskError};

const DT: f64 = 0.002;

/// The configurations compared: name, backend and whether the active-set
/// shortcut is on. `dense` is the crate's default; `dense-qp`, `clarabel`
/// and `osqp` solve every level's QP with their backend, so that they
/// compare the QP solvers on identical problems.
fn backends() -> Vec<(&'static str, BackendKind, bool)> {
    vec![
        ("dense", BackendKind::default(), true),
        ("dense-qp", BackendKind::default(), false),
        #[cfg(feature = "clarabel")]
        (
            "clarabel",
            BackendKind::Clarabel(hqp::solver::ClarabelSettings::default()),
            false,
        ),
        #[cfg(feature = "osqp")]
        (
            "osqp",
            BackendKind::Osqp(hqp::solver::OsqpSettings::default()),
            false,
        ),
    ]
}

/// The full tick of the paper trial: the states (q, active target) of every
/// tick of a dense-backend run, replayed in order, one tick per iteration
/// (as in the control loop, each tick follows the one before it, which is
/// what the warm starts see).
#[cfg(feature = "trial")]
fn paper_trial(c: &mut Criterion) {
    use hqp::trial;
    let mut group = c.benchmark_group("hqp/trial");
    for formulation in [trial::Formulation::Paper, trial::Formulation::Robust] {
        let (scenario, samples) = trial_samples::trial_samples(formulation);
        for (name, backend, shortcut) in backends() {
            let mut tr =
                trial::Trial::with_shortcut(scenario.clone(), formulation, backend, shortcut)
                    .expect("trial");
            let mut state = KinematicState::new(tr.rig.model.clone());
            let mut qdot = [0.0; 6];
            let mut k = 0;
            group.bench_function(format!("{}/{name}", formulation.name()), |bench| {
                bench.iter(|| {
                    let (q, target) = &samples[k % samples.len()];
                    k += 1;
                    state.update(black_box(q)).expect("valid q");
                    tr.control(&state, *target, &mut qdot).expect("tick");
                })
            });
        }
    }
    group.finish();
}

fn vs050(c: &mut Criterion) {
    let model = Arc::new(
        Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/data/vs050.urdf"))
            .expect("VS050 model"),
    );
    let flange = model.frame_id("flange").expect("flange");
    let q = [0.05, 0.5, 1.3, 0.1, 0.6, -1.5];
    let mut state = KinematicState::new(model.clone());
    state.update(&q).expect("valid q");
    let mut group = c.benchmark_group("hqp/vs050");
    for (name, backend, shortcut) in backends() {
        for levels in 1..=3 {
            let mut b = Hqp::builder(state.model());
            b.task(
                0,
                FramePositionTask::new(flange, Vector3::new(0.45, 0.1, 0.4)).expect("target"),
            );
            if levels >= 2 {
                b.task(
                    1,
                    FrameOrientationTask::new(flange, UnitQuaternion::identity()).unwrap(),
                );
            }
            if levels >= 3 {
                b.task(2, PostureTask::new(&q).expect("posture"));
            }
            b.constraint(0, JointPositionLimit::from_model(&model));
            b.constraint(
                0,
                JointVelocityLimit::from_model(&model).expect("velocity limits"),
            );
            let settings = HqpSettings::default()
                .with_backend(backend)
                .with_active_set_shortcut(shortcut);
            let mut hqp = b.build(settings).expect("hierarchy");
            let mut qdot = vec![0.0; 6];
            group.bench_function(format!("{name}/{levels}_levels"), |bench| {
                bench.iter(|| {
                    hqp.solve(black_box(&state), DT, &mut qdot).expect("solve");
                })
            });
        }
    }
    group.finish();
}

/// A task with fixed random rows.
#[derive(Debug)]
struct Fixed {
    error: Vec<f64>,
    jacobian: Mat<f64>,
}

impl Task for Fixed {
    fn dim(&self) -> usize {
        self.error.len()
    }
    fn evaluate(
        &mut self,
        _: &KinematicState,
        e: &mut [f64],
        mut j: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        e.copy_from_slice(&self.error);
        j.copy_from(self.jacobian.as_ref());
        Ok(())
    }
    fn gain(&self) -> f64 {
        1.0
    }
    fn weight(&self) -> f64 {
        1.0
    }
    fn name(&self) -> &str {
        "fixed"
    }
}

fn chain(n: usize) -> Model {
    let mut xml = String::from("<robot name=\"chain\"><link name=\"l0\"/>");
    for i in 0..n {
        let axis = if i % 2 == 0 { "0 0 1" } else { "0 1 0" };
        xml += &format!(
            "<link name=\"l{}\"/><joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{}\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"{axis}\"/><limit lower=\"-2.5\" upper=\"2.5\" velocity=\"2\" effort=\"1\"/></joint>",
            i + 1,
            i + 1
        );
    }
    Model::from_urdf_str(&(xml + "</robot>")).expect("chain")
}

/// Random hierarchies: `levels` levels of `n / (levels + 1)` rows each, with
/// joint position and velocity limits. The problem depends only on `n` and
/// `levels`, so every backend solves the same one. At the model's velocity
/// limits (`hqp/random`) no limit binds; at a tenth of them
/// (`hqp/random-limited`) many do, from a few rows at 7 DOF to dozens of
/// active rows in the lowest levels at 30 DOF.
fn random(c: &mut Criterion) {
    random_group(c, "hqp/random", 1.0);
    random_group(c, "hqp/random-limited", 0.1);
}

fn random_group(c: &mut Criterion, name: &str, velocity_fraction: f64) {
    let mut group = c.benchmark_group(name);
    for n in [7usize, 12, 30] {
        let model = Arc::new(chain(n));
        let state = KinematicState::new(model.clone());
        for (name, backend, shortcut) in backends() {
            for levels in 1..=4usize {
                let mut seed = 12345u64 + 1000 * n as u64 + levels as u64;
                let mut rnd = move || {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
                };
                let mut b = Hqp::builder(state.model());
                for k in 0..levels {
                    let m = (n / (levels + 1)).max(1);
                    let error = (0..m).map(|_| rnd()).collect();
                    let jacobian = Mat::from_fn(m, n, |_, _| rnd());
                    b.task(k, Fixed { error, jacobian });
                }
                b.constraint(0, JointPositionLimit::from_model(&model));
                b.constraint(
                    0,
                    JointVelocityLimit::from_model(&model)
                        .expect("velocity limits")
                        .scaled(velocity_fraction)
                        .expect("fraction"),
                );
                let mut hqp = b
                    .build(
                        HqpSettings::default()
                            .with_backend(backend)
                            .with_active_set_shortcut(shortcut),
                    )
                    .expect("hierarchy");
                let mut qdot = vec![0.0; n];
                group.bench_function(format!("{name}/{n}dof_{levels}_levels"), |bench| {
                    bench.iter(|| {
                        hqp.solve(black_box(&state), DT, &mut qdot).expect("solve");
                    })
                });
            }
        }
    }
    group.finish();
}

/// One tick of the surgical scene (kinematics update, targets, the
/// four-level solve and the Euler step), run continuously along its
/// figure-eight: each iteration is the next control tick, through the parts
/// where the shaft-shaft row acts and where it does not.
fn surgical_scene(c: &mut Criterion) {
    let mut group = c.benchmark_group("hqp/scene");
    let mut s = scene::Scene::new(scene::SceneOptions::default()).expect("scene");
    group.bench_function("tick/dense", |bench| bench.iter(|| s.tick().expect("tick")));
    group.finish();
}

#[cfg(feature = "trial")]
criterion_group!(benches, paper_trial, surgical_scene, vs050, random);
#[cfg(not(feature = "trial"))]
criterion_group!(benches, surgical_scene, vs050, random);
criterion_main!(benches);
