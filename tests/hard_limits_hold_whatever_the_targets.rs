#![allow(clippy::needless_range_loop)]
//! A hard row that a status calls satisfied is satisfied: the joint
//! velocity limits hold whatever the targets and gains (up to 1e300), a
//! robot that starts outside its position limits moves back at its velocity
//! limits, a hard row that conflicts with the velocity box gives way to it,
//! and with the default (hard) position limits no joint ever crosses a
//! limit in closed loop. Both backends.

mod common;

use std::sync::Arc;

use common::{ConstantRows, ConstantTask, Lcg};
use faer::Mat;
use hqp::constraints::{ConstraintKind, JointPositionLimit, JointVelocityLimit};
use hqp::model::{KinematicState, Model};
use hqp::solver::{BackendKind, Hqp, HqpSettings, LevelFailure, LevelStatus};
use hqp::tasks::{FramePositionTask, PostureTask};
use nalgebra::Vector3;
use proptest::prelude::*;

/// The tolerance of the hard-row check for a joint bound `b`
/// (`HqpSettings::hard_row_tolerance`, default 1e-9).
fn tol(b: f64) -> f64 {
    1e-9 * (1.0 + b.abs())
}

/// The documented tolerance of a hard row with bound `b` after `levels`
/// levels of a `dof`-joint hierarchy
/// (`HqpSettings::hard_row_tolerance_at`, which grows with `dof` and the
/// levels; [`tol`] is its value for a 6-DOF arm's first level).
fn tol_at(dof: usize, levels: usize, b: f64) -> f64 {
    HqpSettings::default().hard_row_tolerance_at(dof, levels - 1) * (1.0 + b.abs())
}

/// How far past a position limit one step may end, from a joint at `q`:
/// the hard-row tolerance of its velocity bound `(limit - q) / dt`, times
/// `dt` (an interior-point backend meets its rows only to that tolerance),
/// for a `dof`-joint hierarchy of `levels` levels.
fn position_tol(dof: usize, levels: usize, limit: f64, q: f64, dt: f64) -> f64 {
    tol_at(dof, levels, (limit - q) / dt) * dt + 1e-15
}

fn backend(clarabel: bool, shortcut: bool) -> HqpSettings {
    let s = HqpSettings::default().with_active_set_shortcut(shortcut);
    if let Some(b) = common::clarabel_backend().filter(|_| clarabel) {
        s.with_backend(b)
    } else {
        s
    }
}

/// Every configuration of settings the guarantees must hold for.
fn all_settings() -> [HqpSettings; 3] {
    [
        backend(false, true),
        backend(false, false),
        backend(true, false),
    ]
}

/// `max_i |qdot_i| / v_max_i`.
fn velocity_ratio(qdot: &[f64], v_max: &[f64]) -> f64 {
    qdot.iter()
        .zip(v_max)
        .map(|(q, v)| q.abs() / v)
        .fold(0.0, f64::max)
}

fn assert_within_velocity_limits(qdot: &[f64], v_max: &[f64], what: &str) {
    for (i, (q, v)) in qdot.iter().zip(v_max).enumerate() {
        assert!(
            q.is_finite() && q.abs() <= v + tol(*v),
            "{what}: joint {i}: {q} rad/s against {v}"
        );
    }
}

/// The VS050 reaching for `target` with its flange at level 0 (hard position
/// and velocity limits there) and a posture level below.
fn vs050_reach(
    target: Vector3<f64>,
    gain: f64,
    settings: HqpSettings,
) -> (Vec<f64>, Vec<LevelStatus>) {
    let model = Arc::new(common::vs050());
    let flange = model.frame_id("flange").unwrap();
    let q0 = [0.0, 0.457, 1.375, 0.0, 0.611, -1.571];
    let mut b = Hqp::builder(&model);
    b.task(
        0,
        FramePositionTask::new(flange, target)
            .unwrap()
            .with_gain(gain)
            .unwrap(),
    );
    b.task(1, PostureTask::new(&q0).unwrap());
    b.constraint(0, JointPositionLimit::from_model(&model));
    b.constraint(
        0,
        JointVelocityLimit::from_model(&model).expect("velocity limits"),
    );
    let mut hqp = b.build(settings).unwrap();
    let mut state = KinematicState::new(model);
    state.update(&q0).unwrap();
    let mut qdot = vec![0.0; 6];
    let info = hqp.solve(&state, 0.002, &mut qdot).unwrap();
    (qdot, info.iter().map(|l| l.status).collect())
}

/// A position target 1e15 m (and 1e18, 1e25 m) away, or a gain of 1e200:
/// the dense backend used to return 1.32, 179 and 4e8 times the velocity
/// limit with every level `Optimal`.
#[test]
fn a_huge_target_never_leaves_the_velocity_box() {
    let v_max = common::vs050().velocity_limits();
    for settings in all_settings() {
        for (target, gain) in [(1e15, 1.0), (1e18, 1.0), (1e25, 1.0), (1.0, 1e200)] {
            let (qdot, statuses) = vs050_reach(Vector3::new(target, 0.0, 0.4), gain, settings);
            let what = format!("target {target:e} m, gain {gain:e}, {settings:?}");
            assert_within_velocity_limits(&qdot, &v_max, &what);
            // The level either solved the problem inside the box or says it
            // could not.
            assert!(
                statuses[0].is_solved() || matches!(statuses[0], LevelStatus::Failed(_)),
                "{what}: {statuses:?}"
            );
            println!(
                "{what}: {:?}, max |qdot|/v_max {:.3}",
                statuses[0],
                velocity_ratio(&qdot, &v_max)
            );
        }
    }
}

/// The robot starts 0.5 rad past joint 2's upper limit, with hard position
/// and velocity limits at the same level: the level used to be infeasible
/// and split the difference (`qdot[1] = -126 rad/s` against 2.618 rad/s).
/// Now joint 2 moves back at its velocity limit and the level says
/// `Recovering`.
#[test]
fn a_start_outside_the_position_limits_moves_back_at_the_velocity_limit() {
    let model = Arc::new(common::vs050());
    let (upper, v_max) = (model.upper_limits(), model.velocity_limits());
    let flange = model.frame_id("flange").unwrap();
    let mut q0 = vec![0.0, 0.457, 1.375, 0.0, 0.611, -1.571];
    q0[1] = upper[1] + 0.5;
    for settings in all_settings() {
        for soft in [false, true] {
            let mut b = Hqp::builder(&model);
            b.task(
                0,
                FramePositionTask::new(flange, Vector3::new(0.3, 0.1, 0.5)).unwrap(),
            );
            b.task(1, PostureTask::new(&q0).unwrap());
            let limits = JointPositionLimit::from_model(&model);
            b.constraint(
                0,
                if soft {
                    limits.soft(1.0).unwrap()
                } else {
                    limits
                },
            );
            b.constraint(
                0,
                JointVelocityLimit::from_model(&model).expect("velocity limits"),
            );
            let mut hqp = b.build(settings).unwrap();
            let mut state = KinematicState::new(model.clone());
            state.update(&q0).unwrap();
            let mut qdot = vec![0.0; 6];
            let info = hqp.solve(&state, 0.002, &mut qdot).unwrap();
            let what = format!("soft {soft}, {settings:?}");
            assert_within_velocity_limits(&qdot, &v_max, &what);
            if soft {
                // The slack resolves the conflict; the box still holds.
                assert!(info[0].status.is_solved(), "{what}: {:?}", info[0].status);
                assert!(qdot[1] < 0.0, "{what}: {qdot:?}");
            } else {
                assert_eq!(info[0].status, LevelStatus::Recovering, "{what}");
                assert_eq!(info[0].clipped_rows, 1, "{what}");
                assert!(
                    (qdot[1] + v_max[1]).abs() <= tol(v_max[1]),
                    "{what}: {qdot:?}"
                );
            }
        }
    }
}

/// A hard user row that asks for more than the velocity box allows, at the
/// same level: it gives way (the level is `InfeasibleRelaxed`), the box does
/// not (it used to split the difference: 6.96 rad/s against 3.93).
#[test]
fn a_hard_row_that_conflicts_with_the_velocity_box_gives_way() {
    let model = Arc::new(common::vs050());
    let v_max = model.velocity_limits();
    let q0 = [0.0, 0.457, 1.375, 0.0, 0.611, -1.571];
    for settings in all_settings() {
        let mut b = Hqp::builder(&model);
        b.task(0, PostureTask::new(&[0.1; 6]).unwrap());
        b.constraint(
            0,
            JointVelocityLimit::from_model(&model).expect("velocity limits"),
        );
        // qdot_1 + qdot_2 >= 20 rad/s: beyond the box.
        let mut a = Mat::zeros(1, 6);
        a[(0, 0)] = 1.0;
        a[(0, 1)] = 1.0;
        b.constraint(
            0,
            ConstantRows {
                a,
                lower: vec![20.0],
                upper: vec![f64::INFINITY],
                kind: ConstraintKind::Hard,
            },
        );
        let mut hqp = b.build(settings).unwrap();
        let mut state = KinematicState::new(model.clone());
        state.update(&q0).unwrap();
        let mut qdot = vec![0.0; 6];
        let info = hqp.solve(&state, 0.002, &mut qdot).unwrap();
        let what = format!("{settings:?}");
        assert_eq!(info[0].status, LevelStatus::InfeasibleRelaxed, "{what}");
        assert_within_velocity_limits(&qdot, &v_max, &what);
        // As close to the row as the box allows.
        assert!(
            (qdot[0] - v_max[0]).abs() < 1e-6 && (qdot[1] - v_max[1]).abs() < 1e-6,
            "{what}: {qdot:?}"
        );
    }
}

/// A random hierarchy on an `n`-joint chain: random levels of constant
/// tasks whose errors and gains span up to 1e300, the chain's (hard)
/// position and velocity limits at level 0, and a random general hard row
/// at level 1 that may ask for more than the box allows.
/// Returns the hierarchy and its general row `a qdot >= reach` with the
/// level that introduces it.
fn random_hierarchy(
    seed: u64,
    model: &Model,
    levels: usize,
    settings: HqpSettings,
) -> (Hqp, Vec<f64>, f64, usize) {
    let mut rng = Lcg(seed);
    let n = model.nv();
    let mut b = Hqp::builder(model);
    for k in 0..levels {
        let m = 1 + (rng.range(0.0, 4.0) as usize);
        let magnitude = 10f64.powf(rng.range(-3.0, 300.0));
        let error = (0..m).map(|_| magnitude * rng.range(-1.0, 1.0)).collect();
        let mut task = ConstantTask::new(error, common::random_matrix(&mut rng, m, n));
        task.gain = 10f64.powf(rng.range(-3.0, 300.0));
        b.task(k, task);
    }
    b.constraint(0, JointPositionLimit::from_model(model));
    b.constraint(
        0,
        JointVelocityLimit::from_model(model).expect("velocity limits"),
    );
    let reach = 10f64.powf(rng.range(-1.0, 3.0));
    let a = common::random_matrix(&mut rng, 1, n);
    let row = (0..n).map(|j| a[(0, j)]).collect();
    let level = 1.min(levels - 1);
    b.constraint(
        level,
        ConstantRows {
            a,
            lower: vec![reach],
            upper: vec![f64::INFINITY],
            kind: ConstraintKind::Hard,
        },
    );
    (b.build(settings).unwrap(), row, reach, level)
}

proptest! {
    #![proptest_config(common::config(96))]

    /// Whatever the targets and gains, and whether the robot starts inside
    /// or outside its position limits: `|qdot_i| <= v_max_i`; the general
    /// hard row holds whenever its level's status says it does; and when
    /// level 0 (which holds the limits) is not failed, every joint inside
    /// its limits stays inside after one step and every joint outside moves
    /// back (at its velocity limit when one step cannot bring it back).
    #[test]
    fn velocity_limits_hold_and_position_limits_hold_or_recover(
        seed in any::<u64>(),
        n in prop::sample::select(vec![6usize, 7, 12]),
        levels in 1usize..4,
        spread in prop::sample::select(vec![2.0f64, 3.0, 4.0]),
        shortcut in any::<bool>(),
        clarabel in prop::bool::weighted(0.25),
    ) {
        let dt = 0.01;
        let model = Arc::new(common::serial_chain(n));
        let (lower, upper, v_max) = (model.lower_limits(), model.upper_limits(), model.velocity_limits());
        let (mut hqp, row, reach, row_level) =
            random_hierarchy(seed, &model, levels, backend(clarabel, shortcut));
        let mut rng = Lcg(seed ^ 0x5eed);
        let q: Vec<f64> = (0..n).map(|_| rng.range(-spread, spread)).collect();
        let mut state = KinematicState::new(model);
        state.update(&q).unwrap();
        let mut qdot = vec![0.0; n];
        let info = hqp.solve(&state, dt, &mut qdot).unwrap();
        for (i, (v, m)) in qdot.iter().zip(&v_max).enumerate() {
            prop_assert!(v.is_finite() && v.abs() <= m + tol_at(n, levels, *m), "joint {}: {} against {}; {:?}", i, v, m, info);
        }
        // The general hard row holds when the status of its level says so
        // (not relaxed, not failed).
        let status = info[row_level].status;
        if status.is_solved() && status != LevelStatus::InfeasibleRelaxed {
            let value: f64 = row.iter().zip(&qdot).map(|(a, v)| a * v).sum();
            let norms = row.iter().map(|a| a * a).sum::<f64>().sqrt() * qdot.iter().map(|v| v * v).sum::<f64>().sqrt();
            prop_assert!(value >= reach - 1e-9 * (1.0 + reach + norms),
                "level {}: {:?} with a qdot = {} < {}", row_level, status, value, reach);
        }
        if !info[0].status.is_solved() {
            return Ok(());
        }
        for i in 0..n {
            let next = q[i] + qdot[i] * dt;
            if q[i] > upper[i] {
                prop_assert!(qdot[i] <= 0.0, "joint {i} above its limit moves on: {}", qdot[i]);
                prop_assert!(next <= upper[i] + position_tol(n, levels, upper[i], q[i], dt) || (qdot[i] + v_max[i]).abs() <= tol_at(n, levels, v_max[i]),
                    "joint {i} above its limit moves back at {} < v_max", qdot[i]);
            } else if q[i] < lower[i] {
                prop_assert!(qdot[i] >= 0.0, "joint {i} below its limit moves on: {}", qdot[i]);
                prop_assert!(next >= lower[i] - position_tol(n, levels, lower[i], q[i], dt) || (qdot[i] - v_max[i]).abs() <= tol_at(n, levels, v_max[i]),
                    "joint {i} below its limit moves back at {} < v_max", qdot[i]);
            } else {
                prop_assert!(
                    next <= upper[i] + position_tol(n, levels, upper[i], q[i], dt)
                        && next >= lower[i] - position_tol(n, levels, lower[i], q[i], dt),
                    "joint {i} leaves its limits: {} + {} dt", q[i], qdot[i]);
            }
        }
    }

    /// Closed loop with the default (hard) position limits: random
    /// unreachable targets pull the chain's tip 5 m away, and no joint ever
    /// crosses a limit. Started outside the limits, the joints move back,
    /// the level says `Recovering` (or, with Clarabel, `ReducedAccuracy`)
    /// and counts its clipped rows while they are clipped, and once inside
    /// they stay inside.
    #[test]
    fn default_limits_are_never_crossed_in_closed_loop(
        seed in any::<u64>(),
        outside in any::<bool>(),
        clarabel in prop::bool::weighted(0.25),
    ) {
        let n = 7;
        let dt = 0.01;
        let model = Arc::new(common::serial_chain(n));
        let tip = model.tip().expect("a chain");
        let (lower, upper) = (model.lower_limits(), model.upper_limits());
        let mut rng = Lcg(seed);
        let direction = Vector3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
        let target = 5.0 * direction.normalize();
        let mut b = Hqp::builder(&model);
        b.task(0, FramePositionTask::new(tip, target).unwrap().with_gain(10.0).unwrap());
        b.task(1, PostureTask::new(&[0.0; 7]).unwrap());
        b.constraint(0, JointPositionLimit::from_model(&model));
        b.constraint(0, JointVelocityLimit::from_model(&model).expect("velocity limits"));
        let mut hqp = b.build(backend(clarabel, true)).unwrap();
        let mut q: Vec<f64> = (0..n).map(|_| rng.range(-2.4, 2.4)).collect();
        if outside {
            q[0] = upper[0] + 0.3;
            q[3] = lower[3] - 0.2;
        }
        let mut state = KinematicState::new(model.clone());
        let mut qdot = vec![0.0; n];
        let mut was_inside = vec![false; n];
        for tick in 0..300 {
            for i in 0..n {
                was_inside[i] |= q[i] >= lower[i] - 1e-8 && q[i] <= upper[i] + 1e-8;
            }
            state.update(&q).unwrap();
            let info = hqp.solve(&state, dt, &mut qdot).unwrap();
            prop_assert!(info[0].status.is_solved(), "tick {tick}: {:?}", info[0].status);
            let clipped = (0..n).any(|i| !was_inside[i] && (q[i] > upper[i] + 2.0 * dt || q[i] < lower[i] - 2.0 * dt));
            if clipped {
                // `Recovering` is `Optimal` with clipped bounds; an answer the
                // interior point solved only to reduced accuracy keeps that
                // status (seed 6747514600782506864, tick 9), and
                // `clipped_rows` tells of the clipping either way.
                prop_assert!(info[0].clipped_rows > 0, "tick {tick}");
                let reduced = clarabel && info[0].status == LevelStatus::ReducedAccuracy;
                prop_assert!(info[0].status == LevelStatus::Recovering || reduced,
                    "tick {tick}: {:?}", info[0].status);
            }
            for i in 0..n {
                let before = q[i];
                q[i] += qdot[i] * dt;
                if was_inside[i] {
                    prop_assert!(
                        q[i] <= upper[i] + position_tol(n, 2, upper[i], before, dt)
                            && q[i] >= lower[i] - position_tol(n, 2, lower[i], before, dt),
                        "tick {tick}: joint {i} at {} crosses [{}, {}]", q[i], lower[i], upper[i]);
                }
            }
        }
        prop_assert!(was_inside.iter().all(|w| *w), "the joints came back: {q:?}");
    }
}

/// A target 1e200 m and 1e300 m away (or a gain of 1e300): the exact
/// backends reach for it at the velocity limit, `Optimal`. (Until
/// 2026-12-24 both dense backends failed at 1e200 m with a hard-row
/// violation of the velocity limit: the dense QP's answer missed the box
/// by its rounding, and so did the fallback's range-space steps; they are
/// taken in the working set's nullspace now.) The interior point only
/// keeps the box.
#[test]
fn a_target_1e300_m_away_is_reached_at_the_velocity_limit() {
    let v_max = common::vs050().velocity_limits();
    for settings in all_settings() {
        let exact = matches!(settings.backend, BackendKind::DenseActiveSet(_));
        for (target, gain) in [(1e200, 1.0), (1e300, 1.0), (1.0, 1e300)] {
            let (qdot, statuses) = vs050_reach(Vector3::new(target, 0.0, 0.4), gain, settings);
            let what = format!("target {target:e} m, gain {gain:e}, {settings:?}");
            assert_within_velocity_limits(&qdot, &v_max, &what);
            if exact {
                assert_eq!(statuses, [LevelStatus::Optimal; 2], "{what}");
                let ratio = velocity_ratio(&qdot, &v_max);
                assert!(ratio >= 1.0 - 1e-9, "{what}: max |qdot| / v_max = {ratio}");
            }
        }
    }
}

/// A target past what a double holds (1e308 m, `f64::MAX`, or a gain of
/// `f64::MAX`: the squares of the level's numbers overflow) fails the
/// level as a non-finite answer or a backend failure, with `qdot` zero
/// and the level below skipped.
#[test]
fn a_target_past_what_a_double_holds_fails_its_level() {
    let v_max = common::vs050().velocity_limits();
    for settings in all_settings() {
        for (target, gain) in [(1e308, 1.0), (f64::MAX, 1.0), (1.0, f64::MAX)] {
            let (qdot, statuses) = vs050_reach(Vector3::new(target, 0.0, 0.4), gain, settings);
            let what = format!("target {target:e} m, gain {gain:e}, {settings:?}");
            assert!(
                matches!(
                    statuses[0],
                    LevelStatus::Failed(LevelFailure::NonFiniteSolution | LevelFailure::Backend)
                ),
                "{what}: {statuses:?}"
            );
            assert!(qdot.iter().all(|v| *v == 0.0), "{what}: {qdot:?}");
            assert_eq!(statuses[1], LevelStatus::Skipped, "{what}");
            assert_within_velocity_limits(&qdot, &v_max, &what);
        }
    }
}
