//! The batch API (issue 24): Panda reach problems solved in parallel reach
//! their targets (checked on a fresh kinematic state), one and two threads
//! agree, unreachable targets are an honest `converged: false`, bad
//! problems and settings are typed errors.
#![cfg(feature = "batch")]

mod common;

use std::sync::Arc;

use common::Lcg;
use hqp::batch::{BatchError, ReachProblem, ReachSettings, reach_batch};
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::{Isometry3, Vector3};

const START: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// The Panda, its TCP, and `n` targets: the TCP's poses at configurations
/// up to `spread` rad from the start in every joint (reachable by
/// construction), within the limits.
fn problems(
    n: usize,
    spread: f64,
    seed: u64,
) -> (Arc<Model>, hqp::model::FrameId, Vec<ReachProblem>) {
    let model = Arc::new(Model::from_urdf_file("data/panda_arm.urdf").unwrap());
    let tcp = model.frame_id("panda_hand_tcp").unwrap();
    let (lo, hi) = (model.lower_limits(), model.upper_limits());
    let mut rng = Lcg(seed);
    let mut state = KinematicState::new(model.clone());
    let problems = (0..n)
        .map(|_| {
            let q: Vec<f64> = START
                .iter()
                .enumerate()
                .map(|(i, s)| (s + rng.range(-spread, spread)).clamp(lo[i] + 0.01, hi[i] - 0.01))
                .collect();
            state.update(&q).unwrap();
            ReachProblem::new(START.to_vec(), *state.frame_pose(tcp).unwrap())
        })
        .collect();
    (model, tcp, problems)
}

#[test]
fn reachable_targets_are_reached_and_checked_independently() {
    let (model, tcp, problems) = problems(400, 0.5, 7);
    let settings = ReachSettings::new(tcp);
    let results = reach_batch(&model, &problems, &settings).unwrap();
    assert_eq!(results.len(), problems.len());
    let converged = results.iter().filter(|r| r.converged).count();
    assert!(converged >= 396, "{converged} of 400 converged");
    let mut state = KinematicState::new(model.clone());
    for (p, r) in problems.iter().zip(&results) {
        model.check_configuration(&r.q).unwrap();
        state.update(&r.q).unwrap();
        let e = p.target.inverse() * state.frame_pose(tcp).unwrap();
        assert!((e.translation.vector.norm() - r.position_error).abs() < 1e-12);
        if r.converged {
            assert!(e.translation.vector.norm() <= 1e-5 && e.rotation.angle() <= 1e-4);
        }
    }
    let mean = results.iter().map(|r| r.iterations).sum::<usize>() as f64 / 400.0;
    assert!(mean < 15.0, "{mean} iterations per problem on average");
    // Two threads give the same answers, to the bit.
    let two = reach_batch(&model, &problems, &settings.clone().with_threads(2)).unwrap();
    let one = reach_batch(&model, &problems, &settings.with_threads(1)).unwrap();
    assert_eq!(one, two);
}

/// A problem's answer does not depend on the batch it is in: each problem,
/// solved alone, in chunks of 7 or in the whole batch, on one thread or
/// two, gives the same bits, converged or not (before warm starts were
/// reset per problem, unconverged answers moved by radians with the
/// split, found by the Dask example).
#[test]
fn a_problem_gives_the_same_bits_however_the_batch_is_split() {
    let (model, tcp, mut problems) = problems(60, 1.5, 19);
    // Some far and unreachable targets: problems that do not converge in 8
    // iterations, whose answers depend on every step.
    for p in problems.iter_mut().step_by(5) {
        p.target = Isometry3::translation(0.9, 0.3, 0.4) * p.target;
    }
    let mut settings = ReachSettings::new(tcp);
    settings.max_iterations = 8;
    let whole = reach_batch(&model, &problems, &settings.clone().with_threads(2)).unwrap();
    assert!(whole.iter().any(|r| !r.converged) && whole.iter().any(|r| r.converged));
    let one = settings.with_threads(1);
    let chunked: Vec<_> = problems
        .chunks(7)
        .flat_map(|c| reach_batch(&model, c, &one).unwrap())
        .collect();
    assert_eq!(whole, chunked);
    for (p, r) in problems.iter().zip(&whole).rev().take(12) {
        assert_eq!(
            &reach_batch(&model, std::slice::from_ref(p), &one).unwrap()[0],
            r
        );
    }
}

#[test]
fn unreachable_targets_are_reported_not_raised() {
    let (model, tcp, mut problems) = problems(3, 0.1, 3);
    problems[1].target = Isometry3::translation(5.0, 0.0, 0.0);
    let results = reach_batch(&model, &problems, &ReachSettings::new(tcp)).unwrap();
    assert!(results[0].converged && results[2].converged);
    assert!(!results[1].converged && results[1].iterations == 50);
    assert!(results[1].position_error > 3.0);
    model.check_configuration(&results[1].q).unwrap();
}

#[test]
fn bad_problems_and_settings_are_typed_errors() {
    let (model, tcp, problems) = problems(2, 0.1, 5);
    let ok = ReachSettings::new(tcp);
    let mut bad = problems.clone();
    bad[1].start = vec![0.0; 3];
    assert!(matches!(
        reach_batch(&model, &bad, &ok),
        Err(BatchError::InvalidProblem { index: 1, .. })
    ));
    let mut bad = problems.clone();
    bad[0].target.translation.vector = Vector3::new(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        reach_batch(&model, &bad, &ok),
        Err(BatchError::InvalidProblem { index: 0, .. })
    ));
    let mut bad = problems.clone();
    bad[0].start[3] = 10.0; // past the joint's limit
    assert!(matches!(
        reach_batch(&model, &bad, &ok),
        Err(BatchError::InvalidProblem { index: 0, .. })
    ));
    for settings in [
        ReachSettings {
            position_tolerance: 0.0,
            ..ok.clone()
        },
        ReachSettings {
            orientation_tolerance: f64::NAN,
            ..ok.clone()
        },
        ReachSettings {
            max_iterations: 0,
            ..ok.clone()
        },
        ok.clone().with_threads(0),
        ok.clone().with_threads(1_000_000),
    ] {
        assert!(matches!(
            reach_batch(&model, &problems, &settings),
            Err(BatchError::InvalidSettings { .. })
        ));
    }
    // A frame of another model.
    let other = Model::from_urdf_file("data/panda_arm.urdf").unwrap();
    let foreign = ReachSettings::new(other.frame_id("panda_hand_tcp").unwrap());
    assert!(matches!(
        reach_batch(&model, &problems, &foreign),
        Err(BatchError::Solve(_))
    ));
    // No problems: no answers.
    assert!(reach_batch(&model, &[], &ok).unwrap().is_empty());
}
