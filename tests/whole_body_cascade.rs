//! The cascade at whole-body scale: deep hierarchies (up to 8 levels) on
//! chains of up to 60 DOF with hard position and velocity limits, targets
//! compatible and conflicting, run in closed loop. No level fails (every
//! level's problem is feasible by construction: the limits are boxes that
//! contain zero velocity, and the task rows are soft), the hard limits
//! hold, and strict priority holds: each level's residual equals the one it
//! has when the levels below it are left out. The cases are those of
//! `benches/whole_body.rs`.

mod common;
#[path = "../benches/support/whole_body.rs"]
#[allow(dead_code)]
mod whole_body;

use hqp::solver::{HqpSettings, LevelStatus};
use proptest::prelude::*;
use whole_body::{ChainSpec, chain_with};

fn check(spec: ChainSpec, ticks: usize) -> Result<(), TestCaseError> {
    let settings = HqpSettings::default();
    let mut full = chain_with(&spec, settings);
    // The first `keep` levels alone, for keep = 1 .. levels - 1.
    let mut truncated: Vec<_> = (1..spec.levels)
        .map(|keep| chain_with(&ChainSpec { keep, ..spec }, settings))
        .collect();
    let mut q = full.q.clone();
    for tick in 0..ticks {
        let info = full.tick().to_vec();
        for (k, level) in info.iter().enumerate() {
            prop_assert!(
                !matches!(level.status, LevelStatus::Failed(_) | LevelStatus::Skipped),
                "tick {tick}, level {}: {:?}",
                k + 1,
                level.status
            );
        }
        // The documented guarantee of a hard row after the deepest level.
        let tol = settings.hard_row_tolerance_at(spec.n, spec.levels - 1) * 3.0;
        for (i, v) in full.qdot.iter().enumerate() {
            prop_assert!(v.abs() <= 2.0 + tol, "tick {tick}: qdot[{i}] = {v}");
        }
        for (i, x) in full.q.iter().enumerate() {
            prop_assert!(x.abs() <= 2.0 + 1e-9, "tick {tick}: q[{i}] = {x}");
        }
        for (keep, case) in truncated.iter_mut().enumerate() {
            case.q.copy_from_slice(&q);
            let alone = case.tick();
            let k = keep; // the lowest level of `case`
            let (r_full, r_alone) = (info[k].residual, alone[k].residual);
            prop_assert!(
                (r_full - r_alone).abs() <= 1e-8 * (1.0 + r_alone),
                "tick {tick}, level {}: residual {r_full} in the full stack, {r_alone} without the levels below",
                k + 1
            );
        }
        q.copy_from_slice(&full.q);
    }
    Ok(())
}

proptest! {
    #![proptest_config(common::config(24))]

    #[test]
    fn deep_hierarchies_fail_no_level_hold_their_limits_and_keep_strict_priority(
        n in 6usize..=60,
        levels in 1usize..=8,
        conflicting in any::<bool>(),
        phase in -3.0f64..3.0,
        pull in 0.05f64..0.6,
        ticks in 5usize..25,
    ) {
        check(ChainSpec { n, levels, conflicting, phase, pull, keep: levels }, ticks)?;
    }
}

/// On how many of `ticks` ticks of the closed loop freezing the rows that
/// block a level ([`HqpSettings::freeze_blocking_rows`]) left some level
/// fewer free directions than the same hierarchy without freezing has at
/// the same configuration. (That freezing changes no answer is checked on
/// well-conditioned random hierarchies, property (g') of
/// `tests/hierarchy_properties.rs`: on these long chains the shortcut and
/// the QP themselves agree only to about 1e-5 of a lower level's residual.)
fn ticks_that_freeze(spec: ChainSpec, on: HqpSettings, ticks: usize) -> usize {
    let mut frozen = chain_with(&spec, on);
    let mut plain = chain_with(&spec, on.with_freeze_blocking_rows(false));
    let mut froze = 0;
    for _ in 0..ticks {
        plain.q.copy_from_slice(&frozen.q);
        let with = frozen.tick().to_vec();
        let without = plain.tick();
        if with
            .iter()
            .zip(without)
            .any(|(a, b)| a.free_directions < b.free_directions)
        {
            froze += 1;
        }
    }
    froze
}

/// The properties above hold with rows frozen: in the bench's conflicting
/// chains, which [`the_bench_chains_fail_no_level`] checks, levels end at
/// vertices and freeze rows on 52 (24 DOF) to 100 (48 DOF, 8 levels) of
/// their first 100 ticks; and so they do with the shortcut off.
#[test]
fn the_conflicting_bench_chains_freeze_rows() {
    for (n, levels) in [(24, 8), (48, 4), (48, 8), (96, 8)] {
        let spec = ChainSpec {
            n,
            levels,
            conflicting: true,
            phase: 0.0,
            pull: 0.3,
            keep: levels,
        };
        let froze = ticks_that_freeze(spec, HqpSettings::default(), 100);
        assert!(
            froze >= 25,
            "{n} DOF, {levels} levels: {froze} of 100 ticks froze a row"
        );
    }
    // Without the shortcut, the dense QP's multipliers certify the rows.
    let spec = ChainSpec {
        n: 48,
        levels: 4,
        conflicting: true,
        phase: 0.0,
        pull: 0.3,
        keep: 4,
    };
    let settings = HqpSettings::default().with_active_set_shortcut(false);
    let froze = ticks_that_freeze(spec, settings, 100);
    assert!(
        froze >= 25,
        "without the shortcut: {froze} of 100 ticks froze a row"
    );
}

/// With a backend that reports no multipliers (Clarabel), the
/// certificate's weights come from the shortcut's accepted sets, and from
/// the KKT system of the QP's final set where that reproduces the QP's
/// step: rows are frozen, and no level fails, with the limits held to the
/// interior-point method's accuracy.
#[cfg(feature = "clarabel")]
#[test]
fn freezing_after_an_interior_point_level_fails_no_level() {
    use hqp::solver::{BackendKind, ClarabelSettings};
    let settings =
        HqpSettings::default().with_backend(BackendKind::Clarabel(ClarabelSettings::default()));
    let spec = ChainSpec {
        n: 24,
        levels: 4,
        conflicting: true,
        phase: 0.0,
        pull: 0.3,
        keep: 4,
    };
    let mut case = chain_with(&spec, settings);
    let mut frozen = 0;
    for tick in 0..60 {
        let info = case.tick();
        for (k, level) in info.iter().enumerate() {
            assert!(
                !matches!(level.status, LevelStatus::Failed(_) | LevelStatus::Skipped),
                "tick {tick}, level {}: {:?}",
                k + 1,
                level.status
            );
        }
        frozen += info.iter().map(|l| l.frozen_rows).sum::<usize>();
        assert!(
            case.qdot.iter().all(|v| v.abs() <= 2.0 + 1e-7),
            "tick {tick}"
        );
    }
    assert!(frozen > 0, "no row was frozen in 60 ticks");
}

/// The bench's hardest cases, a few ticks each.
#[test]
fn the_bench_chains_fail_no_level() {
    for (n, levels, conflicting) in [(24, 8, true), (48, 4, true), (48, 8, true), (48, 8, false)] {
        let spec = ChainSpec {
            n,
            levels,
            conflicting,
            phase: 0.0,
            pull: 0.3,
            keep: levels,
        };
        check(spec, 30).unwrap();
    }
}

/// Found by a local run with `PROPTEST_RNG_SEED=778 PROPTEST_CASES=120`
/// (2026-12-23): a 42-DOF chain with 8 compatible levels fails at tick 5,
/// level 7, with `HardRowViolated` (a velocity row 1.2e-7 past its bound,
/// against a tolerance of 6.3e-8): the dense backend reports `Optimal` for
/// a point that misses the row carrying joint 35's bounds by 1.22e-7 (the
/// level's whole step is 1.6e-7 long), the level QP's check of the answer
/// catches it, the fallback finds no answer, so the backend's stands, and
/// the polish refuses the QP's full working set. The same seed fails on
/// b39a82f too (at 43 DOF, with `Failed(Backend)`). The QP's iterates are
/// `x_unc` plus steps, with `||x_unc|| = 88` against a step of 1.6e-7, so
/// their rounding was the miss; fixed by refining the working set's KKT
/// point before the dense QP sets a row aside or reports an optimum.
#[test]
fn regression_a_deep_compatible_chain_fails_no_level() {
    let spec = ChainSpec {
        n: 42,
        levels: 8,
        conflicting: false,
        phase: 0.6969593611157311,
        pull: 0.05,
        keep: 8,
    };
    check(spec, 6).unwrap();
}

/// The chain of [`far_conflicting_targets_fail_no_level`]: 40 DOF, 6
/// levels, conflicting targets `pull` metres sideways.
fn far_chain(pull: f64) -> ChainSpec {
    ChainSpec {
        n: 40,
        levels: 6,
        conflicting: true,
        phase: 0.3,
        pull,
        keep: 6,
    }
}

/// Conflicting targets far out of reach (1e3 m to 1e300 m) on a 40-DOF
/// chain of 6 levels: below a level that holds its joints at their
/// velocity bounds the levels descend from its vertex (at 1e3 and 1e5 m,
/// 48 of 134 descents are accepted), and no level fails, the limits hold
/// and strict priority holds. From 1e9 m on, the dense QP's answers miss
/// their rows (its iterates are the unconstrained minimiser plus steps),
/// and the levels are solved by the fallback's primal iterations; at
/// 1e200 m the residuals' squares overflow, which their norm survives.
#[test]
fn far_conflicting_targets_fail_no_level() {
    for pull in [1e3, 1e5, 1e8, 1e20, 1e200, 1e300] {
        check(far_chain(pull), 12).unwrap();
    }
}

/// Found in the review of 2026-12-24: with the targets 1e9 m away, level 3
/// failed at tick 0 with `HardRowViolated` (a velocity row of level 1
/// missed by 0.21), and the levels below were skipped. The dense QP's
/// optimum missed the row by its rounding (its iterates are the level's
/// unconstrained minimiser, many orders above the solution, plus steps);
/// the fallback's primal iterations, which should have solved the level
/// from `z = 0`, took their steps as `-H^{-1} g_x + H^{-1} A^T lambda` and
/// drifted off their rows by the same rounding. They now step in the
/// working set's nullspace. At 1e11 m the fixed iterations then cycled at
/// a full vertex (a multiplier of -1.1e-4 against a gradient of about
/// 1e13, rounding, dropped and put back by the next ratio test); a member
/// that blocks the step right after it was dropped now stays.
#[test]
fn regression_targets_1e9_m_away_fail_no_level() {
    for pull in [1e9, 1e10, 1e11, 1e12] {
        eprintln!("pull {pull}");
        check(far_chain(pull), 12).unwrap();
    }
}

/// The joint-space solver of the conflicting levels
/// ([`HqpSettings::joint_space_vertex`]) gives the dense QP's answers: on
/// the bench's conflicting chains, run in closed loop with it and, at the
/// same configurations, without it, every level's residual agrees to 1e-8
/// (relative) and `qdot` to 1e-5 rad/s, every level freezes as many rows
/// and leaves as many free directions below (the joint-space nullspace
/// update after its levels against the z-space one), and it solved 50
/// levels or more in 100 ticks.
#[test]
fn the_joint_space_solver_gives_the_dense_qps_answers() {
    for (n, levels) in [(48, 4), (48, 8), (60, 4)] {
        let spec = ChainSpec {
            n,
            levels,
            conflicting: true,
            phase: 0.0,
            pull: 0.3,
            keep: levels,
        };
        let settings = HqpSettings::default();
        let mut on = chain_with(&spec, settings);
        let mut off = chain_with(&spec, settings.with_joint_space_vertex(false));
        let (mut used, mut unlike, mut worst_qdot, mut worst_residual) = (0, 0, 0.0f64, 0.0f64);
        for tick in 0..100 {
            off.q.copy_from_slice(&on.q);
            let with = on.tick().to_vec();
            let without = off.tick();
            for (k, (a, b)) in with.iter().zip(without).enumerate() {
                assert!(
                    !matches!(a.status, LevelStatus::Failed(_) | LevelStatus::Skipped),
                    "{n} DOF, tick {tick}, level {}: {:?}",
                    k + 1,
                    a.status
                );
                assert!(!b.joint_space);
                used += usize::from(a.joint_space);
                // The same rows frozen, the same freedom left below.
                if (a.frozen_rows, a.free_directions) != (b.frozen_rows, b.free_directions) {
                    unlike += 1;
                }
                worst_residual =
                    worst_residual.max((a.residual - b.residual).abs() / (1.0 + b.residual));
            }
            for (a, b) in on.qdot.iter().zip(&off.qdot) {
                worst_qdot = worst_qdot.max((a - b).abs());
            }
        }
        // (Measured: up to 6.7e-7 rad/s and 8.1e-10 at 48 DOF and 8 levels,
        // where rounding in the damped levels below the vertex carries
        // furthest.)
        assert!(
            worst_qdot <= 1e-5 && worst_residual <= 1e-8,
            "{n} DOF, {levels} levels: qdot {worst_qdot:e} rad/s apart, residuals {worst_residual:e}"
        );
        assert!(
            used >= 50,
            "{n} DOF, {levels} levels: {used} levels in joint space"
        );
        // Freezing decides alike in joint space and in z-space.
        assert_eq!(
            unlike, 0,
            "{n} DOF, {levels} levels: {unlike} levels froze other rows or kept another freedom"
        );
    }
}
