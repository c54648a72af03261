//! The cascade at whole-body scale: a 29-joint humanoid on a free flyer
//! (`whole_body/humanoid_g1`), serial chains of 24, 48 and 96 DOF with 1, 2,
//! 4 and 8 levels, targets compatible and conflicting
//! (`whole_body/chain_<n>dof_<levels>_levels_<kind>`), the UR5 five-pose
//! reach and the paper trial's tick in both formulations. Every iteration is the next tick of a
//! closed loop at 500 Hz (kinematics update, hierarchy solve, integration);
//! the loop restarts from its first configuration every 500 ticks, so the
//! measurement covers the motion, not only the converged state. The cases
//! are in `benches/support/whole_body.rs`.
//!
//! **Instructions per tick** (the figures to report: they do not depend on
//! the machine's load): `benches/callgrind.sh` runs this binary under
//! callgrind with `HQP_CALLGRIND_CASE=<case>` and `HQP_TICKS=0` and `=500`,
//! and prints the difference over 500.
//!
//! **What a run did**: with `HQP_STATS=1` as well, a run prints per level
//! how often the QP backend ran and its iterations, and a fingerprint of
//! every tick's `qdot` bits (the trial's; the Panda scene's `q`; the
//! 1000-sphere case has none): two builds
//! that print the same fingerprint ran the same closed loop to the bit,
//! which is how a speed change that should move no digit is checked.

#[path = "support/whole_body.rs"]
#[allow(dead_code)] // `Case::name` and the spec types serve the tests
mod whole_body;

#[cfg(feature = "trial")]
#[path = "support/trial_samples.rs"]
mod trial_samples;

#[path = "../examples/panda_collision/scene.rs"]
#[allow(dead_code)]
mod panda;

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use hqp::solver::HqpSettings;
use whole_body::Case;

/// Ticks of one closed-loop run.
const RUN: usize = 500;

/// A case by its name, as in the bench ids. With `stats`, each tick adds
/// its levels' statistics to `stats` (see [`Stats`]).
fn case(name: &str) -> Option<Box<dyn FnMut()>> {
    case_with_stats(name, None)
}

/// Per level: ticks that went to the QP backend, backend iterations,
/// ticks not `Optimal` (by status name).
#[derive(Debug, Default, Clone)]
struct Stats {
    backend: Vec<usize>,
    /// Per level: the ticks its QP was solved in joint space, and of
    /// those the ticks it started from the level above's vertex.
    joint_space: Vec<usize>,
    descents: Vec<usize>,
    iterations: Vec<u64>,
    statuses: Vec<std::collections::BTreeMap<String, usize>>,
    /// Per level: the sum over ticks of its active rows, of the rows that
    /// entered or left its active set since the tick before, and that set.
    active: Vec<usize>,
    changed: Vec<usize>,
    last_active: Vec<Vec<bool>>,
    /// A hash of every tick's `qdot` bits: two builds that print the same
    /// one ran the same closed loop to the bit (a speed change that should
    /// not move a digit is checked with it).
    fingerprint: u64,
}

fn case_with_stats(name: &str, stats: SharedStats) -> Option<Box<dyn FnMut()>> {
    let settings = HqpSettings::default();
    match name {
        "panda_collision" => return Some(panda_ticks(true, panda::TARGETS, stats)),
        "panda_no_collision" => return Some(panda_ticks(false, panda::TARGETS, stats)),
        "panda_free_collision" => return Some(panda_ticks(true, panda::FREE_TARGETS, stats)),
        "panda_free_no_collision" => {
            return Some(panda_ticks(false, panda::FREE_TARGETS, stats));
        }
        "spheres_1000_collision" => return Some(spheres_1000_ticks()),
        _ => {}
    }
    let mut case = match name {
        "humanoid_g1" => whole_body::humanoid(settings),
        "ur5_reach" => whole_body::ur5(settings),
        #[cfg(feature = "trial")]
        "trial_paper" => return Some(trial_ticks(hqp::trial::Formulation::Paper, stats)),
        #[cfg(feature = "trial")]
        "trial_robust" => return Some(trial_ticks(hqp::trial::Formulation::Robust, stats)),
        _ => whole_body::chain_cases()
            .into_iter()
            .find(|&(n, levels, conflicting)| chain_name(n, levels, conflicting) == name)
            .map(|(n, levels, conflicting)| whole_body::chain(n, levels, conflicting, settings))?,
    };
    let start = case.q.clone();
    Some(Box::new(move || {
        if case.ticks % RUN == 0 && case.ticks > 0 {
            restart(&mut case, &start);
        }
        let info = black_box(case.tick());
        if let Some(stats) = &stats {
            let mut s = stats.borrow_mut();
            s.backend.resize(info.len(), 0);
            s.joint_space.resize(info.len(), 0);
            s.descents.resize(info.len(), 0);
            s.iterations.resize(info.len(), 0);
            s.statuses.resize(info.len(), Default::default());
            s.active.resize(info.len(), 0);
            s.changed.resize(info.len(), 0);
            s.last_active.resize(info.len(), Vec::new());
            for (k, level) in info.iter().enumerate() {
                let now = level.active_rows();
                s.active[k] += level.active_count();
                let last = &s.last_active[k];
                let changed = if last.len() == now.len() {
                    last.iter().zip(now).filter(|(a, b)| a != b).count()
                } else {
                    now.iter().filter(|a| **a).count()
                };
                s.changed[k] += changed;
                s.last_active[k] = now.to_vec();
                s.backend[k] += usize::from(level.used_backend);
                s.joint_space[k] += usize::from(level.joint_space);
                s.descents[k] += usize::from(level.joint_space_descent);
                s.iterations[k] += u64::from(level.iterations);
                *s.statuses[k]
                    .entry(format!("{:?}", level.status))
                    .or_default() += 1;
            }
            fold_fingerprint(&mut s, &case.qdot);
        }
    }))
}

/// Folds `values`' bits into the run's fingerprint (FNV-1a).
fn fold_fingerprint(s: &mut Stats, values: &[f64]) {
    for v in values {
        s.fingerprint = (s.fingerprint ^ v.to_bits()).wrapping_mul(0x100_0000_01b3);
    }
}

/// A run's statistics, shared with its tick closure (`None` unless
/// `HQP_STATS` is set).
type SharedStats = Option<std::rc::Rc<std::cell::RefCell<Stats>>>;

fn restart(case: &mut Case, start: &[f64]) {
    case.q.copy_from_slice(start);
}

fn chain_name(n: usize, levels: usize, conflicting: bool) -> String {
    let kind = if conflicting {
        "conflicting"
    } else {
        "compatible"
    };
    format!("chain_{n}dof_{levels}_levels_{kind}")
}

/// Every case name, in the order of the table.
fn names() -> Vec<String> {
    let mut names = vec![
        "humanoid_g1".to_owned(),
        "ur5_reach".to_owned(),
        "panda_collision".to_owned(),
        "panda_no_collision".to_owned(),
        "panda_free_collision".to_owned(),
        "panda_free_no_collision".to_owned(),
        "spheres_1000_collision".to_owned(),
    ];
    if cfg!(feature = "trial") {
        names.push("trial_paper".to_owned());
        names.push("trial_robust".to_owned());
    }
    names.extend(
        whole_body::chain_cases()
            .into_iter()
            .map(|(n, l, c)| chain_name(n, l, c)),
    );
    names
}

/// The paper trial's full tick (kinematics update + every level of the
/// formulation: `paper`, the seed paper's two levels, or `robust`, three),
/// replaying the states of a reference run in order, as `hqp/trial` does.
#[cfg(feature = "trial")]
fn trial_ticks(formulation: hqp::trial::Formulation, stats: SharedStats) -> Box<dyn FnMut()> {
    use hqp::model::KinematicState;
    use hqp::solver::BackendKind;
    use hqp::trial;
    let (scenario, samples) = trial_samples::trial_samples(formulation);
    let mut tr = trial::Trial::new(scenario, formulation, BackendKind::default()).expect("trial");
    let mut state = KinematicState::new(tr.rig.model.clone());
    let mut qdot = [0.0; 6];
    let mut k = 0;
    Box::new(move || {
        let (q, target) = &samples[k % samples.len()];
        k += 1;
        state.update(black_box(q)).expect("valid q");
        tr.control(&state, *target, &mut qdot).expect("tick");
        if let Some(stats) = &stats {
            fold_fingerprint(&mut stats.borrow_mut(), &qdot);
        }
    })
}

/// The Panda scene's tick (`examples/panda_collision`): meshes as hulls,
/// its SRDF, a table, 16 collision rows at level 1, or none; the hand to
/// the scene's targets (through the table, into the robot: rows bind) or to
/// free-space ones (no row near its bound). The run restarts after its
/// three targets.
fn panda_ticks(with_rows: bool, targets: [[f64; 3]; 3], stats: SharedStats) -> Box<dyn FnMut()> {
    let scene = panda::load().expect("Panda scene");
    let mut run = panda::Run::with_targets(&scene, with_rows, targets).expect("run");
    Box::new(move || {
        if run.ticks == panda::Run::total_ticks() {
            run = panda::Run::with_targets(&scene, with_rows, targets).expect("run");
        }
        run.tick().expect("tick");
        black_box(&run.q);
        if let Some(stats) = &stats {
            fold_fingerprint(&mut stats.borrow_mut(), &run.q);
        }
    })
}

/// 1000 collision spheres on a 50-DOF chain (20 per link), one
/// self-collision set of 32 rows at level 1 with the joint limits, the tip
/// and a posture below: the row budget at scale.
fn spheres_1000_ticks() -> Box<dyn FnMut()> {
    let mut case = whole_body::spheres_1000(HqpSettings::default());
    let start = case.q.clone();
    Box::new(move || {
        if case.ticks % RUN == 0 && case.ticks > 0 {
            restart(&mut case, &start);
        }
        black_box(case.tick());
    })
}

/// Building the 1000-sphere self-collision set and its hierarchy.
fn collision_build(c: &mut Criterion) {
    c.bench_function("collision_build/spheres_1000", |b| {
        b.iter(|| black_box(whole_body::spheres_1000(HqpSettings::default())))
    });
}

fn whole_body(c: &mut Criterion) {
    let mut group = c.benchmark_group("whole_body");
    for name in names() {
        let mut tick = case(&name).expect("case");
        group.bench_function(&name, |bench| bench.iter(&mut tick));
    }
    group.finish();
}

criterion_group!(benches, whole_body, collision_build);

fn main() {
    // Under callgrind: build one case and run it for HQP_TICKS ticks.
    if let Ok(name) = std::env::var("HQP_CALLGRIND_CASE") {
        let ticks: usize = std::env::var("HQP_TICKS")
            .ok()
            .and_then(|t| t.parse().ok())
            .unwrap_or(RUN);
        if name == "list" {
            for name in names() {
                println!("{name}");
            }
            return;
        }
        let stats = std::env::var_os("HQP_STATS")
            .map(|_| std::rc::Rc::new(std::cell::RefCell::new(Stats::default())));
        let Some(mut tick) = case_with_stats(&name, stats.clone()) else {
            eprintln!("unknown case {name}; HQP_CALLGRIND_CASE=list lists them");
            std::process::exit(2);
        };
        for _ in 0..ticks {
            tick();
        }
        if let Some(stats) = stats {
            let s = stats.borrow();
            for k in 0..s.backend.len() {
                println!(
                    "level {}: backend {} of {ticks} ticks ({} in joint space, {} from the level \
                     above's vertex), {:.1} iterations per tick, {:.1} active rows ({:.1} changed) \
                     per tick; {:?}",
                    k + 1,
                    s.backend[k],
                    s.joint_space[k],
                    s.descents[k],
                    s.iterations[k] as f64 / ticks.max(1) as f64,
                    s.active[k] as f64 / ticks.max(1) as f64,
                    s.changed[k] as f64 / ticks.max(1) as f64,
                    s.statuses[k]
                );
            }
            println!("qdot fingerprint {:016x}", s.fingerprint);
        }
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
