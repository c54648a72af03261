#![allow(clippy::needless_range_loop)]
//! Properties of the HQP cascade on random problems: strict priority,
//! constraint satisfaction, the damped least-squares closed form, graceful
//! infeasibility, the unconstrained shortcut and typed errors for misuse.
//! Strict priority and constraint satisfaction are checked with a distance
//! row (a sphere on the chain's last link against a plane, or two capsules
//! on the chain) or an image dead-band row (a camera on the chain's last
//! link, a point fixed in the base near the edge of a central box) among
//! the constraints, at level 1 or level 2, at a random configuration.

mod common;

use std::sync::Arc;

use common::{ConstantRows, ConstantTask, Lcg};
use faer::Mat;
use faer::linalg::solvers::Solve;
use hqp::constraints::{
    Constraint, ConstraintContext, ConstraintKind, ConstraintRows, DeadBandZone,
    DistanceConstraint, ImageDeadBandConstraint,
};
use hqp::geometry::{Shape, ShapePair};
use hqp::model::{KinematicState, Model};
use hqp::nalgebra::Vector3;
use hqp::solver::{Hqp, HqpSettings, LevelFailure, LevelStatus, SolveError};
use hqp::tasks::{FramePoint, PinholeCamera};
use proptest::prelude::*;

const DT: f64 = 0.002;

/// A random hierarchy description: per level (rows, error, Jacobian).
#[derive(Debug, Clone)]
struct Problem {
    n: usize,
    levels: Vec<ConstantTask>,
    /// Velocity box (hard) and general rows feasible at 0 (hard).
    bound: f64,
    rows: ConstantRows,
    /// A distance row at a level (0 or 1) and the configuration it is
    /// evaluated at.
    distance: Option<Distance>,
}

#[derive(Debug, Clone)]
struct Distance {
    /// The chain the row's frame ids belong to.
    model: Arc<Model>,
    level: usize,
    q: Vec<f64>,
    constraint: Row,
}

/// The constraint of a [`Distance`] case.
#[derive(Debug, Clone)]
enum Row {
    Distance(DistanceConstraint),
    DeadBand(ImageDeadBandConstraint),
}

/// An image dead-band row on the serial chain: the camera on the last link,
/// a point fixed in the base 5 to 30 cm in front of it, the box's right
/// edge 1 to 50 px beyond the point's pixel (inside the activation
/// distance, so that side's bound is finite and satisfied at `qdot = 0`).
fn dead_band(model: &Arc<Model>, q: &[f64], rng: &mut Lcg) -> Row {
    let n = model.nv();
    let mut state = KinematicState::new(model.clone());
    state.update(q).unwrap();
    let tip = model.frame_id(&format!("l{n}")).unwrap();
    let camera = PinholeCamera::new(tip, 1100.0, 1100.0, 1024.0, 544.0, 2048.0, 1088.0).unwrap();
    let depth = rng.range(0.05, 0.3);
    let (x, y) = (rng.range(0.0, 0.4), rng.range(-0.2, 0.2));
    let local = hqp::nalgebra::Point3::new(x * depth, y * depth, depth);
    let world = (state.frame_pose(tip).unwrap() * local).coords;
    let u = 1100.0 * x + 1024.0;
    let v = 1100.0 * y + 544.0;
    let gap = rng.range(1.0, 50.0);
    let zone = DeadBandZone::Box {
        half_width: u - 1024.0 + gap,
        half_height: (v - 544.0).abs() + 200.0,
    };
    Row::DeadBand(
        ImageDeadBandConstraint::new(camera, FramePoint::new(model.base(), world), zone)
            .unwrap()
            .with_gain(rng.range(0.5, 20.0))
            .unwrap(),
    )
}

/// A distance row on the serial chain at a random configuration, active
/// (inside its influence distance) and satisfied at `qdot = 0`: the gap to
/// `d_safe` is 0.1 to 10 mm and the gain 0.5 to 20 1/s, so the row's bound
/// (0.05 um/s to 0.2 m/s of approach) binds in a good share of the cases
/// (about one in seven of `feasible_constraints_hold`'s).
fn distance(model: &Arc<Model>, seed: u64, level: usize) -> Distance {
    let mut rng = Lcg(seed ^ 0xd15);
    let n = model.nv();
    let q: Vec<f64> = (0..n).map(|_| rng.range(-1.5, 1.5)).collect();
    if seed % 3 == 0 {
        let constraint = dead_band(model, &q, &mut rng);
        return Distance {
            model: model.clone(),
            level,
            q,
            constraint,
        };
    }
    let mut state = KinematicState::new(model.clone());
    state.update(&q).unwrap();
    let link = |i: usize| model.frame_id(&format!("l{i}")).unwrap();
    let gap = rng.range(1e-4, 1e-2);
    let (a, b) = if rng.range(0.0, 1.0) < 0.5 {
        let tip = Shape::sphere(FramePoint::origin(link(n)), 0.01).unwrap();
        let normal = Vector3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        )
        .normalize();
        let centre = state.frame_pose(link(n)).unwrap().translation.vector;
        // The plane 0.01 + 0.01 + gap below the sphere's centre along its normal.
        let plane = Shape::plane(model.base(), centre - normal * (0.02 + gap), normal).unwrap();
        (tip, plane)
    } else {
        let capsule = |i: usize, j: usize| {
            Shape::capsule(
                FramePoint::origin(link(i)),
                FramePoint::origin(link(j)),
                0.01,
            )
            .unwrap()
        };
        (capsule(1, 3), capsule(n - 2, n))
    };
    let mut pair = ShapePair::new(a.clone(), b.clone()).unwrap();
    pair.prepare(model).unwrap();
    let d = pair.separation(&state).unwrap().distance;
    let d_safe = if matches!(b, Shape::Plane { .. }) {
        0.01
    } else {
        d - gap
    };
    let constraint = DistanceConstraint::new(a, b, d_safe)
        .unwrap()
        .with_gain(rng.range(0.5, 20.0))
        .unwrap()
        .with_influence(d_safe + 0.05)
        .unwrap();
    Distance {
        model: model.clone(),
        level,
        q,
        constraint: Row::Distance(constraint),
    }
}

/// `(A qdot, lower, upper)` of each row of the case's constraint at its
/// configuration.
fn distance_row(p: &Distance, model: &Arc<Model>, qdot: &[f64]) -> Vec<(f64, f64, f64)> {
    let n = model.nv();
    let mut state = KinematicState::new(model.clone());
    state.update(&p.q).unwrap();
    let mut c: Box<dyn Constraint> = match &p.constraint {
        Row::Distance(c) => Box::new(c.clone()),
        Row::DeadBand(c) => Box::new(c.clone()),
    };
    c.prepare(model).unwrap();
    let m = c.dim();
    // Filled as the hierarchy fills them before the call.
    let (mut a, mut lo, mut hi) = (
        Mat::zeros(m, n),
        vec![f64::NEG_INFINITY; m],
        vec![f64::INFINITY; m],
    );
    let zeros = vec![0.0; n];
    let ctx = ConstraintContext {
        state: &state,
        dt: DT,
        previous_qdot: &zeros,
    };
    c.evaluate(
        &ctx,
        ConstraintRows {
            a: a.as_mut(),
            lower: &mut lo,
            upper: &mut hi,
        },
    )
    .unwrap();
    (0..m)
        .map(|r| ((0..n).map(|j| a[(r, j)] * qdot[j]).sum(), lo[r], hi[r]))
        .collect()
}

fn problem(seed: u64, n: usize, level_rows: &[usize]) -> Problem {
    let mut rng = Lcg(seed);
    let levels = level_rows
        .iter()
        .map(|&m| {
            let error = (0..m).map(|_| rng.range(-1.0, 1.0)).collect();
            ConstantTask::new(error, common::random_matrix(&mut rng, m, n))
        })
        .collect();
    let g = 3;
    let rows = ConstantRows {
        a: common::random_matrix(&mut rng, g, n),
        lower: (0..g).map(|_| rng.range(-1.0, -0.05)).collect(),
        upper: (0..g).map(|_| rng.range(0.05, 1.0)).collect(),
        kind: ConstraintKind::Hard,
    };
    Problem {
        n,
        levels,
        bound: rng.range(0.2, 2.0),
        rows,
        distance: None,
    }
}

/// [`problem`] with a distance row at level `level`.
fn problem_with_distance(seed: u64, n: usize, level_rows: &[usize], level: usize) -> Problem {
    let mut p = problem(seed, n, level_rows);
    let model = Arc::new(common::serial_chain(n));
    p.distance = Some(distance(&model, seed, level));
    p
}

/// [`problem`] with its task errors times `10^error_exp` and `g` general
/// rows that are one random direction plus `10^-spread_exp` of noise each,
/// with bounds of 1e-3 to 1e-1 (nearly dependent rows that bind).
fn weak_rows_problem(
    seed: u64,
    n: usize,
    level_rows: &[usize],
    spread_exp: f64,
    g: usize,
    error_exp: f64,
) -> Problem {
    let mut p = problem(seed, n, level_rows);
    for t in &mut p.levels {
        for e in t.error.iter_mut() {
            *e *= 10f64.powf(error_exp);
        }
    }
    let mut rng = Lcg(seed ^ 0x5eed);
    let base: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    let spread = 10f64.powf(-spread_exp);
    p.rows = ConstantRows {
        a: Mat::from_fn(g, n, |_, j| base[j] + spread * rng.range(-1.0, 1.0)),
        lower: (0..g).map(|_| rng.range(-0.1, -0.001)).collect(),
        upper: (0..g).map(|_| rng.range(0.001, 0.1)).collect(),
        kind: ConstraintKind::Hard,
    };
    p
}

fn velocity_box(n: usize, bound: f64) -> ConstantRows {
    ConstantRows {
        a: Mat::identity(n, n),
        lower: vec![-bound; n],
        upper: vec![bound; n],
        kind: ConstraintKind::Hard,
    }
}

/// Solves the first `levels` levels; returns qdot and per-level residuals.
fn solve(p: &Problem, levels: usize, constrained: bool) -> (Vec<f64>, Vec<f64>, Vec<LevelStatus>) {
    solve_with(p, levels, constrained, HqpSettings::default())
}

/// The default settings, with or without the unconstrained shortcut (so
/// that the properties are checked on both paths of a level).
fn dense(shortcut: bool) -> HqpSettings {
    HqpSettings::default().with_active_set_shortcut(shortcut)
}

/// The first joint where `qdot` and `reference` differ by more than
/// `1e-9 (1 + ||reference||)` (the agreement the shortcut and the QP must
/// have), or a NaN.
fn qdot_mismatch(qdot: &[f64], reference: &[f64]) -> Option<usize> {
    let norm = reference.iter().map(|v| v * v).sum::<f64>().sqrt();
    (0..reference.len()).find(|&i| {
        let d = (qdot[i] - reference[i]).abs();
        d.is_nan() || d > 1e-9 * (1.0 + norm)
    })
}

/// Property (g)'s check: with the velocity box (hard) and half of it
/// (soft) at level 0 and the general rows at the last level, the shortcut
/// and the QP give the same statuses and `qdot` tick by tick while the
/// task errors change sign and size.
fn shortcut_and_qp_agree_tick_by_tick(
    seed: u64,
    n: usize,
    rows: &[usize],
    tightness: f64,
) -> Result<(), TestCaseError> {
    agree_tick_by_tick(seed, n, rows, tightness, [dense(true), dense(false)]).map(|_| ())
}

/// The check of [`shortcut_and_qp_agree_tick_by_tick`] between any two
/// settings; returns on how many ticks the first had fewer free directions
/// at some level than the second.
fn agree_tick_by_tick(
    seed: u64,
    n: usize,
    rows: &[usize],
    tightness: f64,
    settings: [HqpSettings; 2],
) -> Result<usize, TestCaseError> {
    agree_on(problem(seed, n, rows), rows, tightness, settings)
}

/// [`agree_tick_by_tick`] on a given problem (`rows`: its levels' row
/// counts).
fn agree_on(
    mut p: Problem,
    rows: &[usize],
    tightness: f64,
    settings: [HqpSettings; 2],
) -> Result<usize, TestCaseError> {
    let n = p.n;
    p.bound *= tightness;
    let soft = ConstantRows {
        kind: ConstraintKind::Soft { weight: 10.0 },
        ..velocity_box(n, 0.5 * p.bound)
    };
    let model = Arc::new(common::serial_chain(n));
    let state = KinematicState::new(model);
    let build = |settings: HqpSettings| {
        let mut b = Hqp::builder(state.model());
        let handles: Vec<_> = p
            .levels
            .iter()
            .enumerate()
            .map(|(k, t)| b.task(k, t.clone()))
            .collect();
        b.constraint(0, velocity_box(n, p.bound));
        b.constraint(0, soft.clone());
        b.constraint(rows.len() - 1, p.rows.clone());
        (b.build(settings).unwrap(), handles)
    };
    let (mut with, handles) = build(settings[0]);
    let (mut without, handles_without) = build(settings[1]);
    let mut fewer = 0;
    for factor in [1.0, 1.0, 0.8, 1.5, 1.5, -0.7, 0.1, 0.1] {
        let (mut q1, mut q2) = (vec![0.0; n], vec![0.0; n]);
        for (k, (h, h_without)) in handles.iter().zip(&handles_without).enumerate() {
            for (hqp, h) in [(&mut with, h), (&mut without, h_without)] {
                let task = hqp.task_mut(*h).unwrap();
                for (e, e0) in task.error.iter_mut().zip(&p.levels[k].error) {
                    *e = factor * e0;
                }
            }
        }
        let i1 = with.solve(&state, DT, &mut q1).unwrap().to_vec();
        let i2 = without.solve(&state, DT, &mut q2).unwrap().to_vec();
        let s1: Vec<_> = i1.iter().map(|l| l.status).collect();
        let s2: Vec<_> = i2.iter().map(|l| l.status).collect();
        prop_assert_eq!(&s1, &s2, "factor {}", factor);
        if i1
            .iter()
            .zip(&i2)
            .any(|(a, b)| a.free_directions < b.free_directions)
        {
            fewer += 1;
        }
        if let Some(i) = qdot_mismatch(&q1, &q2) {
            prop_assert!(
                false,
                "factor {factor}, joint {i}: {} with {:?}, {} with {:?}",
                q1[i],
                settings[0],
                q2[i],
                settings[1]
            );
        }
    }
    Ok(fewer)
}

fn solve_with(
    p: &Problem,
    levels: usize,
    constrained: bool,
    settings: HqpSettings,
) -> (Vec<f64>, Vec<f64>, Vec<LevelStatus>) {
    let model = match &p.distance {
        Some(d) => d.model.clone(),
        None => Arc::new(common::serial_chain(p.n)),
    };
    let mut state = KinematicState::new(model);
    let mut b = Hqp::builder(state.model());
    for (k, task) in p.levels.iter().take(levels).enumerate() {
        b.task(k, task.clone());
    }
    if constrained {
        b.constraint(0, velocity_box(p.n, p.bound));
        b.constraint(0, p.rows.clone());
    }
    if let Some(d) = &p.distance {
        state.update(&d.q).unwrap();
        if d.level < levels {
            match &d.constraint {
                Row::Distance(c) => {
                    b.constraint(d.level, c.clone());
                }
                Row::DeadBand(c) => {
                    b.constraint(d.level, c.clone());
                }
            }
        }
    }
    let mut hqp = b.build(settings).unwrap();
    let mut qdot = vec![0.0; p.n];
    let info = hqp.solve(&state, DT, &mut qdot).unwrap();
    (
        qdot,
        info.iter().map(|l| l.residual).collect(),
        info.iter().map(|l| l.status).collect(),
    )
}

proptest! {
    #![proptest_config(common::config(48))]

    /// (a) Level j's residual is the same with and without the levels below
    /// it, and adding a lower level never worsens a higher one.
    #[test]
    fn higher_priority_residual_not_degraded(
        seed in any::<u64>(),
        n in prop::sample::select(vec![7usize, 12]),
        rows in prop::collection::vec(1usize..5, 2..4),
        constrained in any::<bool>(),
        shortcut in any::<bool>(),
        distance_level in prop::option::of(0usize..2),
    ) {
        let p = match distance_level {
            Some(level) => problem_with_distance(seed, n, &rows, level),
            None => problem(seed, n, &rows),
        };
        let (_, full, _) = solve_with(&p, rows.len(), constrained, dense(shortcut));
        for j in 1..rows.len() {
            let (_, partial, _) = solve_with(&p, j, constrained, dense(shortcut));
            for i in 0..j {
                let scale = 1.0 + partial[i];
                prop_assert!((full[i] - partial[i]).abs() <= 1e-6 * scale,
                    "level {i}: residual {} with all levels, {} with {j}", full[i], partial[i]);
            }
        }
    }

    /// (b) Feasible constraints hold to 1e-9 at the returned qdot.
    #[test]
    fn feasible_constraints_hold(
        seed in any::<u64>(),
        n in prop::sample::select(vec![7usize, 12]),
        rows in prop::collection::vec(1usize..6, 1..4),
        shortcut in any::<bool>(),
        // At level 1, where it holds at qdot = 0 with the other rows (at a
        // lower level it may conflict with a higher level's result: an
        // honest InfeasibleRelaxed, not this property).
        with_distance in any::<bool>(),
    ) {
        let p = if with_distance {
            problem_with_distance(seed, n, &rows, 0)
        } else {
            problem(seed, n, &rows)
        };
        let (qdot, _, status) = solve_with(&p, rows.len(), true, dense(shortcut));
        prop_assert!(status.iter().all(|s| matches!(s, LevelStatus::Optimal | LevelStatus::ReducedAccuracy)), "{status:?}");
        for (i, v) in qdot.iter().enumerate() {
            prop_assert!(v.abs() <= p.bound + 1e-9, "joint {i}: |{v}| > {}", p.bound);
        }
        let cq = common::mat_vec(&p.rows.a, &qdot);
        for i in 0..cq.len() {
            prop_assert!(cq[i] <= p.rows.upper[i] + 1e-9 && cq[i] >= p.rows.lower[i] - 1e-9,
                "row {i}: {} not in [{}, {}]", cq[i], p.rows.lower[i], p.rows.upper[i]);
        }
        // The distance row holds where its level exists.
        if let Some(d) = p.distance.as_ref().filter(|d| d.level < rows.len()) {
            let rows = distance_row(d, &d.model, &qdot);
            prop_assert!(rows.iter().any(|&(_, lo, hi)| lo.is_finite() || hi.is_finite()),
                "a bound is active: {rows:?}");
            for (jq, lower, upper) in rows {
                prop_assert!(lower <= 0.0 && upper >= 0.0, "satisfied at qdot = 0: [{lower}, {upper}]");
                prop_assert!(jq >= lower - 1e-9 * (1.0 + lower.abs()) && jq <= upper + 1e-9 * (1.0 + upper.abs()),
                    "{:?} row at level {}: {jq} not in [{lower}, {upper}]", d.constraint, d.level);
            }
        }
    }

    /// (c) One level without constraints is damped least squares:
    /// qdot = (A^T A + mu I)^-1 A^T b, mu = 1e-6 ||A||_F^2, b = -gain e.
    #[test]
    fn single_level_equals_damped_least_squares(
        seed in any::<u64>(),
        n in prop::sample::select(vec![6usize, 7, 12]),
        m in 1usize..8,
        scale in prop::sample::select(vec![1e-3, 1.0, 1e3]),
        clarabel in any::<bool>(),
        shortcut in any::<bool>(),
    ) {
        let mut p = problem(seed, n, &[m]);
        // Task errors from 1e-3 (metres) to 1e3 (pixels), on both backends:
        // the per-level objective scaling keeps Clarabel accurate at 1e-3.
        p.levels[0].error.iter_mut().for_each(|e| *e *= scale);
        let settings = match common::clarabel_backend().filter(|_| clarabel) {
            Some(b) => dense(shortcut).with_backend(b),
            None => dense(shortcut),
        };
        let (qdot, _, _) = solve_with(&p, 1, false, settings);
        let a = &p.levels[0].jacobian;
        let b: Vec<f64> = p.levels[0].error.iter().map(|e| -e).collect();
        let mu = 1e-6 * a.squared_norm_l2();
        let h = a.transpose() * a + Mat::<f64>::identity(n, n) * faer::Scale(mu);
        let rhs = Mat::from_fn(n, 1, |i, _| (0..m).map(|r| a[(r, i)] * b[r]).sum::<f64>());
        let expected = h.full_piv_lu().solve(&rhs);
        let norm = (0..n).map(|i| expected[(i, 0)].powi(2)).sum::<f64>().sqrt();
        for i in 0..n {
            prop_assert!((qdot[i] - expected[(i, 0)]).abs() <= 1e-6 * (1e-12 + norm),
                "joint {i}: {} vs closed form {}", qdot[i], expected[(i, 0)]);
        }
    }

    /// (f) The unconstrained shortcut changes nothing: with and without it
    /// the dense backend returns the same qdot and statuses, on problems
    /// where the constraints are sometimes at their bounds and sometimes
    /// not (the bound is scaled from tight to loose).
    #[test]
    fn shortcut_gives_the_qp_solution(
        seed in any::<u64>(),
        n in prop::sample::select(vec![6usize, 7, 12]),
        rows in prop::collection::vec(1usize..6, 1..4),
        tightness in prop::sample::select(vec![0.05, 0.3, 1.0, 10.0]),
    ) {
        let mut p = problem(seed, n, &rows);
        p.bound *= tightness;
        let (with, _, status_with) = solve_with(&p, rows.len(), true, dense(true));
        let (without, _, status_without) = solve_with(&p, rows.len(), true, dense(false));
        prop_assert_eq!(&status_with, &status_without);
        if let Some(i) = qdot_mismatch(&with, &without) {
            prop_assert!(false, "joint {i}: {} with the shortcut, {} without", with[i], without[i]);
        }
    }

    /// (g) Over several ticks, where the previous tick's working set is
    /// sometimes right and sometimes wrong (the task errors change sign and
    /// size), the shortcut and the QP agree tick by tick; with soft rows.
    #[test]
    fn working_set_guesses_give_the_qp_solution(
        seed in any::<u64>(),
        n in prop::sample::select(vec![6usize, 7, 12]),
        rows in prop::collection::vec(1usize..6, 1..4),
        tightness in prop::sample::select(vec![0.05, 0.3, 1.0]),
    ) {
        shortcut_and_qp_agree_tick_by_tick(seed, n, &rows, tightness)?;
    }

    /// (g'') The same at whole-body sizes (16 to 30 joints), where the
    /// shortcut judges its sets' accuracy by the cheaper diagonal estimate
    /// of `cond(S)` (`Shortcut::needs_refinement`): still the QP's `qdot`
    /// to `1e-9 (1 + ||qdot||)`, tick by tick.
    #[test]
    fn whole_body_working_set_guesses_give_the_qp_solution(
        seed in any::<u64>(),
        n in prop::sample::select(vec![16usize, 20, 30]),
        rows in prop::collection::vec(1usize..8, 1..5),
        tightness in prop::sample::select(vec![0.05, 0.3, 1.0]),
    ) {
        shortcut_and_qp_agree_tick_by_tick(seed, n, &rows, tightness)?;
    }

    /// (g''') The same at whole-body sizes with weak working sets: the
    /// general rows (2 to 5, tight) share one direction up to a spread of
    /// 1e-1 to 1e-6, and the task errors are scaled up to 1e4, so that an
    /// accepted set's solve can lose digits to `cond(S)` and to
    /// cancellation in `z = z_u + U nu`. Fails when the shortcut skips its
    /// refinement at 16 free directions or more.
    #[test]
    fn whole_body_weak_sets_give_the_qp_solution(
        seed in any::<u64>(),
        n in prop::sample::select(vec![16usize, 20, 30]),
        rows in prop::collection::vec(1usize..8, 1..4),
        tightness in prop::sample::select(vec![0.05, 0.3, 1.0]),
        spread_exp in 1.0f64..6.0,
        g in 2usize..6,
        error_exp in 0.0f64..4.0,
    ) {
        let p = weak_rows_problem(seed, n, &rows, spread_exp, g, error_exp);
        agree_on(p, &rows, tightness, [dense(true), dense(false)])?;
    }

    /// (g') The same with and without freezing the rows that block a level
    /// ([`HqpSettings::freeze_blocking_rows`]), on levels wide enough to
    /// freeze (16 free directions or more).
    #[test]
    fn freezing_the_blocking_rows_gives_the_same_solution(
        seed in any::<u64>(),
        n in prop::sample::select(vec![16usize, 20, 30]),
        rows in prop::collection::vec(1usize..8, 1..5),
        tightness in prop::sample::select(vec![0.05, 0.3, 1.0]),
    ) {
        let on = HqpSettings::default();
        agree_tick_by_tick(seed, n, &rows, tightness, [on, on.with_freeze_blocking_rows(false)])?;
    }

    /// (h) A repeated tick (same state, same tasks) gives the same qdot and
    /// statuses, whether the shortcut certifies last tick's working set or
    /// hands the level to the QP again (it may, at an ill-conditioned
    /// vertex). Tight boxes put many joints at their velocity limits, so
    /// rows outside the working set often touch their bounds too.
    #[test]
    fn a_repeated_tick_gives_the_same_answer(
        seed in any::<u64>(),
        n in prop::sample::select(vec![6usize, 7, 12]),
        rows in prop::collection::vec(1usize..6, 1..4),
        tightness in prop::sample::select(vec![0.05, 0.3, 1.0]),
    ) {
        let mut p = problem(seed, n, &rows);
        p.bound *= tightness;
        let state = KinematicState::new(Arc::new(common::serial_chain(n)));
        let mut hqp = repeated_tick_hierarchy(&p, &state);
        let (mut first, mut second) = (vec![0.0; n], vec![0.0; n]);
        let s1: Vec<_> = hqp.solve(&state, DT, &mut first).unwrap().iter().map(|l| l.status).collect();
        let s2: Vec<_> = hqp.solve(&state, DT, &mut second).unwrap().iter().map(|l| l.status).collect();
        prop_assert_eq!(&s1, &s2);
        if let Some(i) = qdot_mismatch(&second, &first) {
            prop_assert!(false, "joint {i}: {} first, {} second", first[i], second[i]);
        }
    }

    /// (d) An infeasible lower level returns a status and a finite qdot, and
    /// the level above keeps its residual.
    #[test]
    fn infeasible_lower_level_is_a_status(seed in any::<u64>(), n in prop::sample::select(vec![7usize, 12])) {
        let p = problem(seed, n, &[n, 2]);
        let model = Arc::new(common::serial_chain(n));
        let state = KinematicState::new(model);
        let mut b = Hqp::builder(state.model());
        b.task(0, p.levels[0].clone());
        b.task(1, p.levels[1].clone());
        // Level 1 fixes qdot completely (n rows of full rank); level 2 asks
        // for a row value that level 1's answer does not have.
        let (qdot1, res1, _) = solve(&p, 1, false);
        let a = common::random_matrix(&mut Lcg(seed ^ 1), 1, n);
        let v = common::mat_vec(&a, &qdot1)[0];
        b.constraint(1, ConstantRows { a, lower: vec![v + 1.0], upper: vec![f64::INFINITY], kind: ConstraintKind::Hard });
        let mut hqp = b.build(HqpSettings::default()).unwrap();
        let mut qdot = vec![0.0; n];
        let info = hqp.solve(&state, DT, &mut qdot).unwrap();
        prop_assert_eq!(info[1].status, LevelStatus::InfeasibleRelaxed);
        prop_assert!(qdot.iter().all(|v| v.is_finite()));
        prop_assert!((info[0].residual - res1[0]).abs() <= 1e-6 * (1.0 + res1[0]), "{} vs {} {:?} {:?}", info[0].residual, res1[0], info[0], info[1]);
    }
}

#[test]
fn contradictory_hard_rows_are_relaxed_not_fatal() {
    let n = 7;
    let model = Arc::new(common::serial_chain(n));
    let state = KinematicState::new(model);
    let p = problem(3, n, &[2]);
    let mut b = Hqp::builder(state.model());
    b.task(0, p.levels[0].clone());
    let mut e1 = Mat::zeros(1, n);
    e1[(0, 0)] = 1.0;
    b.constraint(
        0,
        ConstantRows {
            a: e1.clone(),
            lower: vec![1.0],
            upper: vec![f64::INFINITY],
            kind: ConstraintKind::Hard,
        },
    );
    b.constraint(
        0,
        ConstantRows {
            a: e1,
            lower: vec![f64::NEG_INFINITY],
            upper: vec![-1.0],
            kind: ConstraintKind::Hard,
        },
    );
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let mut qdot = vec![0.0; n];
    let info = hqp.solve(&state, DT, &mut qdot).unwrap();
    assert_eq!(info[0].status, LevelStatus::InfeasibleRelaxed);
    assert!(qdot.iter().all(|v| v.is_finite()));
    // The relaxation splits the difference: qdot_0 near 0, slack near 1.
    assert!(qdot[0].abs() < 1e-3, "qdot_0 = {}", qdot[0]);
    assert!(
        (info[0].slack - 1.0).abs() < 1e-3,
        "slack {}",
        info[0].slack
    );
}

/// (e) Misuse returns the right error variant.
#[test]
fn misuse_returns_typed_errors() {
    let n = 7;
    let model = Arc::new(common::serial_chain(n));
    let state = KinematicState::new(model);
    let p = problem(5, n, &[3]);
    let build = |task: ConstantTask, rows: Option<ConstantRows>| {
        let mut b = Hqp::builder(state.model());
        b.task(0, task);
        if let Some(r) = rows {
            b.constraint(0, r);
        }
        b.build(HqpSettings::default()).unwrap()
    };
    let mut hqp = build(p.levels[0].clone(), None);
    let mut qdot = vec![0.0; n];
    assert!(matches!(
        hqp.solve(&state, DT, &mut qdot[..5]),
        Err(SolveError::WrongLength {
            expected: 7,
            actual: 5
        })
    ));
    assert!(matches!(
        hqp.solve(&state, f64::NAN, &mut qdot),
        Err(SolveError::InvalidDt { .. })
    ));
    assert!(matches!(
        hqp.solve(&state, 0.0, &mut qdot),
        Err(SolveError::InvalidDt { .. })
    ));
    let other = KinematicState::new(Arc::new(common::serial_chain(6)));
    assert!(matches!(
        hqp.solve(&other, DT, &mut qdot),
        Err(SolveError::DofMismatch {
            expected: 7,
            actual: 6
        })
    ));
    // A state of another model of the same size: its frame ids are not
    // the hierarchy's.
    let other = KinematicState::new(Arc::new(common::serial_chain(7)));
    assert!(matches!(
        hqp.solve(&other, DT, &mut qdot),
        Err(SolveError::ForeignState)
    ));

    let mut nan_task = p.levels[0].clone();
    nan_task.error[1] = f64::NAN;
    let mut hqp = build(nan_task, None);
    let info = hqp.solve(&state, DT, &mut qdot).unwrap();
    assert_eq!(
        info[0].status,
        LevelStatus::Failed(LevelFailure::InvalidTaskOutput { index: 0 })
    );
    assert!(qdot.iter().all(|v| *v == 0.0));

    let mut nan_jac = p.levels[0].clone();
    nan_jac.jacobian[(0, 3)] = f64::INFINITY;
    let mut hqp = build(nan_jac, None);
    let info = hqp.solve(&state, DT, &mut qdot).unwrap();
    assert_eq!(
        info[0].status,
        LevelStatus::Failed(LevelFailure::InvalidTaskOutput { index: 0 })
    );
    // A weight of 0 does not hide a non-finite Jacobian entry (0 inf is
    // not a number), nor does a huge finite one pass whose square
    // overflows the level's norm.
    for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, 1e200] {
        let mut task = p.levels[0].clone();
        task.jacobian[(1, 2)] = bad;
        task.weight = if bad.is_finite() { 1.0 } else { 0.0 };
        let mut hqp = build(task, None);
        let info = hqp.solve(&state, DT, &mut qdot).unwrap();
        assert_eq!(
            info[0].status,
            LevelStatus::Failed(LevelFailure::InvalidTaskOutput { index: 0 }),
            "Jacobian entry {bad}"
        );
        assert!(qdot.iter().all(|v| *v == 0.0));
    }

    // A constraint coefficient that is not finite (NaN, either infinity)
    // or whose square overflows the row's norm is refused, in a general
    // row as in a bound's.
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e200] {
        let mut a = Mat::identity(n, n);
        a[(2, 4)] = bad;
        let rows = ConstantRows {
            a,
            lower: vec![-1.0; n],
            upper: vec![1.0; n],
            kind: ConstraintKind::Hard,
        };
        let mut hqp = build(p.levels[0].clone(), Some(rows));
        let info = hqp.solve(&state, DT, &mut qdot).unwrap();
        assert_eq!(
            info[0].status,
            LevelStatus::Failed(LevelFailure::InvalidConstraintRows { index: 0 }),
            "coefficient {bad}"
        );
        assert!(qdot.iter().all(|v| *v == 0.0));
    }

    let inverted = ConstantRows {
        a: Mat::identity(n, n),
        lower: vec![1.0; n],
        upper: vec![-1.0; n],
        kind: ConstraintKind::Hard,
    };
    let mut hqp = build(p.levels[0].clone(), Some(inverted));
    let info = hqp.solve(&state, DT, &mut qdot).unwrap();
    assert_eq!(
        info[0].status,
        LevelStatus::Failed(LevelFailure::InvalidConstraintRows { index: 0 })
    );

    assert!(matches!(
        Hqp::builder(&common::serial_chain(n)).build(HqpSettings::default()),
        Err(SolveError::EmptyHierarchy)
    ));
    let bad = HqpSettings::default().with_damping(-1.0);
    let mut b = Hqp::builder(&common::serial_chain(n));
    b.task(0, p.levels[0].clone());
    assert!(matches!(
        b.build(bad),
        Err(SolveError::InvalidSettings {
            field: "damping",
            ..
        })
    ));
}

#[test]
fn task_handles_reach_the_tasks() {
    let n = 7;
    let p = problem(9, n, &[2]);
    let mut b = Hqp::builder(&common::serial_chain(n));
    let h = b.task(0, p.levels[0].clone());
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    hqp.task_mut(h).unwrap().gain = 3.0;
    assert_eq!(hqp.task(h).unwrap().gain, 3.0);
}

/// A task that writes only some Jacobian entries, and different ones on
/// different ticks: the hierarchy zeroes the Jacobian before each call, so
/// an entry written once does not linger (scaled again by the weight on
/// every later tick).
#[derive(Debug)]
struct SparseWriter {
    tick: usize,
}

impl hqp::tasks::Task for SparseWriter {
    fn dim(&self) -> usize {
        1
    }
    fn evaluate(
        &mut self,
        _: &KinematicState,
        error: &mut [f64],
        mut jacobian: faer::MatMut<'_, f64>,
    ) -> Result<(), hqp::tasks::TaskError> {
        error[0] = 1.0;
        jacobian[(0, 0)] = 1.0;
        if self.tick == 0 {
            jacobian[(0, 1)] = 1.0;
        }
        self.tick += 1;
        Ok(())
    }
    fn gain(&self) -> f64 {
        1.0
    }
    fn weight(&self) -> f64 {
        4.0
    }
    fn name(&self) -> &str {
        "sparse writer"
    }
}

#[test]
fn jacobian_entries_are_zeroed_between_ticks() {
    let n = 6;
    let state = KinematicState::new(Arc::new(common::serial_chain(n)));
    let mut b = Hqp::builder(state.model());
    b.task(0, SparseWriter { tick: 0 });
    let mut hqp = b.build(HqpSettings::default()).unwrap();
    let mut qdot = vec![0.0; n];
    hqp.solve(&state, DT, &mut qdot).unwrap();
    assert!(qdot[1].abs() > 0.1, "tick 0 moves joint 1: {qdot:?}");
    for _ in 0..3 {
        hqp.solve(&state, DT, &mut qdot).unwrap();
        assert_eq!(qdot[1], 0.0, "joint 1 left in the Jacobian: {qdot:?}");
        assert!((qdot[0] + 1.0).abs() < 1e-5, "{qdot:?}");
    }
}

/// The hierarchy of property (h): the levels of `p`, its velocity box and
/// its general rows, all hard, with the shortcut on.
fn repeated_tick_hierarchy(p: &Problem, state: &KinematicState) -> Hqp {
    let mut b = Hqp::builder(state.model());
    for (k, task) in p.levels.iter().enumerate() {
        b.task(k, task.clone());
    }
    b.constraint(0, velocity_box(p.n, p.bound));
    b.constraint(0, p.rows.clone());
    b.build(dense(true)).unwrap()
}

/// At a degenerate vertex (more rows at their bounds than the working set
/// holds) the rows outside the set meet their bounds only to rounding; the
/// shortcut must still accept last tick's set on a repeated tick instead of
/// solving the QP again. In these three cases (velocity boxes at 5% of
/// their random bound) it did not while it required rows outside the set to
/// hold exactly.
#[test]
fn a_degenerate_vertex_is_reused_on_the_next_tick() {
    for (seed, n, rows) in [
        (9, 7, vec![2, 2]),
        (9, 6, vec![2, 1, 3]),
        (14, 12, vec![4, 3]),
    ] {
        let mut p = problem(seed, n, &rows);
        p.bound *= 0.05;
        let state = KinematicState::new(Arc::new(common::serial_chain(n)));
        let mut hqp = repeated_tick_hierarchy(&p, &state);
        let (mut first, mut second) = (vec![0.0; n], vec![0.0; n]);
        let info = hqp.solve(&state, DT, &mut first).unwrap();
        assert!(info.iter().all(|l| l.status == LevelStatus::Optimal));
        assert!(
            info.iter().any(|l| l.used_backend),
            "seed {seed}: the first tick needs a QP"
        );
        let info = hqp.solve(&state, DT, &mut second).unwrap();
        for (k, level) in info.iter().enumerate() {
            assert!(
                !level.used_backend,
                "seed {seed}, level {k}: solved by QP again"
            );
        }
        if let Some(i) = qdot_mismatch(&second, &first) {
            panic!(
                "seed {seed}, joint {i}: {} first, {} second",
                first[i], second[i]
            );
        }
    }
}
/// Found by a local run with `PROPTEST_RNG_SEED=901 PROPTEST_CASES=1000`
/// (2026-12-24, failed on 3fc83ea as well): property (g) on seed
/// 3711348127163580716, n 7, rows [2, 5, 2], tightness 1. At the fifth tick
/// (factor 1.5) the shortcut accepted level 2 where the QP path solved it,
/// and `qdot[0]` differed by 4.3e-9 against the test's 2.1e-9. Settled
/// against the level's KKT point solved in exact rational arithmetic (from
/// the doubles each path was given): the QP path's answer was within
/// 1.1e-13 of it, the shortcut's 4.3e-9 off. Level 2 has 5 free directions
/// and a singular value of 3.4e-3, so `U = H^{-1} C^T` is long and the
/// shortcut's `z = z_u + U nu` lost nine digits to cancellation. Fixed by a
/// Newton step in the accepted set's nullspace when the solve's estimated
/// error is above 1e-12 (`Shortcut::refine_if_needed`): the shortcut's
/// answer at that tick is now within 1.1e-16 of the exact one (1.4e-12 at
/// most over the run, where the estimate does not call for the step).
#[test]
fn regression_the_shortcut_and_the_qp_agree_on_a_weak_level() {
    shortcut_and_qp_agree_tick_by_tick(3711348127163580716, 7, &[2, 5, 2], 1.0).unwrap();
}

/// Found while fixing the case above (a local run with
/// `PROPTEST_RNG_SEED=12 PROPTEST_CASES=400`): property (g) on seed
/// 1422633906854091824, n 12, rows [2, 2, 3], tightness 0.3. A first fix
/// refined in the range-space form (`d = -H^{-1} g_s + U d_nu`) and, on a
/// set of 7 rows in 8 free directions with `cond(S)` about 1e6, moved the
/// answer 8.3e-8 away from the exact KKT point (5.4e-8 off it, against the
/// QP path's 2.6e-12): the correction cancels as the solve does. The
/// nullspace step does not.
#[test]
fn regression_a_nearly_full_set_keeps_its_kkt_point() {
    shortcut_and_qp_agree_tick_by_tick(1422633906854091824, 12, &[2, 2, 3], 0.3).unwrap();
}

/// Property (g') on 400 fixed random hierarchies (16, 20 and 30 DOF, 1 to 4
/// levels of 1 to 7 rows, velocity boxes at 5%, 30% and 100%): every one
/// gives the same statuses and `qdot` with and without freezing, and at
/// least 50 of them freeze rows on some tick (76 when written), so that
/// the property is exercised whatever the proptest seed draws.
#[test]
fn freezing_is_exercised_and_changes_no_solution() {
    let on = HqpSettings::default();
    let mut rng = Lcg(99);
    let mut engaged = 0;
    for s in 0..400u64 {
        let n = [16usize, 20, 30][s as usize % 3];
        let levels = 1 + (rng.range(0.0, 4.0) as usize).min(3);
        let rows: Vec<usize> = (0..levels)
            .map(|_| 1 + (rng.range(0.0, 7.0) as usize).min(6))
            .collect();
        let tightness = [0.05, 0.3, 1.0][(s as usize / 3) % 3];
        let settings = [on, on.with_freeze_blocking_rows(false)];
        match agree_tick_by_tick(s * 7919 + 1, n, &rows, tightness, settings) {
            Ok(fewer) => engaged += usize::from(fewer > 0),
            Err(e) => panic!("case {s} ({n} DOF, rows {rows:?}, tightness {tightness}): {e}"),
        }
    }
    assert!(engaged >= 50, "{engaged} of 400 froze a row");
}

/// Found by a local run with `PROPTEST_RNG_SEED=1225 PROPTEST_CASES=20000`
/// (2026-12-25, failed on 6d200a4 as well): property (g) on seed
/// 12468567068172459092, n 6, rows [1, 5], tightness 1. At the fourth tick
/// (factor 1.5) the shortcut accepted a 3-row set in 5 free directions and
/// `qdot[1]` differed from the QP path's by 2.3e-9 against the test's
/// 1.0e-9. The refinement of the accepted minimiser did not run: its
/// estimate of the solve's error, `eps cond(S) max(1, ||z_u|| / ||z||)`,
/// took `cond(S)` from the ratio of `L`'s diagonal entries (166 here) and
/// came to 1.3e-12, below the 1e-10 that calls for the step. With the
/// LINPACK-style estimate of `||S^{-1}||` the step runs and the two paths
/// agree.
#[test]
fn regression_a_weak_set_is_refined_when_its_diagonal_looks_benign() {
    shortcut_and_qp_agree_tick_by_tick(12468567068172459092, 6, &[1, 5], 1.0).unwrap();
}

/// Found by a local run with `PROPTEST_RNG_SEED=77 PROPTEST_CASES=20000`
/// (2026-12-25, failed on 6d200a4 as well): property (h) on seed
/// 16676828462781227204, n 7, rows [1, 2, 4], tightness 1. The first tick
/// went to the QP at every level, the second certified last tick's sets by
/// the shortcut, and `qdot[0]` moved by 3.3e-9: on level 3 (3 rows in 4
/// free directions) the error estimate was 6.1e-11 and the refinement did
/// not run (the same cause as the case above).
#[test]
fn regression_a_repeated_tick_refines_a_weak_set() {
    let (n, rows) = (7, [1usize, 2, 4]);
    let p = problem(16676828462781227204, n, &rows);
    let state = KinematicState::new(Arc::new(common::serial_chain(n)));
    let mut hqp = repeated_tick_hierarchy(&p, &state);
    let (mut first, mut second) = (vec![0.0; n], vec![0.0; n]);
    let s1: Vec<_> = hqp
        .solve(&state, DT, &mut first)
        .unwrap()
        .iter()
        .map(|l| l.status)
        .collect();
    let s2: Vec<_> = hqp
        .solve(&state, DT, &mut second)
        .unwrap()
        .iter()
        .map(|l| l.status)
        .collect();
    assert_eq!(s1, s2);
    assert_eq!(
        qdot_mismatch(&second, &first),
        None,
        "{first:?} then {second:?}"
    );
}

/// Found by a local run with `PROPTEST_RNG_SEED=1225 PROPTEST_CASES=20000`
/// (2026-12-25, failed on 6d200a4 as well): property (g') on seed
/// 7811286275959194198, n 20, rows [1, 5, 2, 4], tightness 1. Not a
/// freezing fault: with freezing off, the dense backend's warm start gave
/// the last level (`InfeasibleRelaxed`) another answer at the second tick
/// (factor 1.0 then 0.8: `qdot[0]` -0.0040863 against -0.0037002, the
/// levels above unchanged to 1e-16), which the tick solved cold, by
/// Clarabel, or as a new hierarchy's first did not. Its QP (15 variables,
/// 3 of them slacks of weight 1e6, 46 rows): the warm start re-added the
/// previous set and formed `x = x_unc + J_1 w` at once; every member sat on
/// its bound, but `H x + g - N u` was 1.1e3 against multipliers of 1e6, and
/// the objective 2.6e-5 above the cold start's. The refinement now checks
/// the stationarity of a warm start's KKT point too
/// (`DenseQpSolver::refine`), and the two agree to 4e-14.
#[test]
fn regression_a_warm_started_relaxed_level_keeps_its_optimum() {
    let on = HqpSettings::default();
    let settings = [on, on.with_freeze_blocking_rows(false)];
    agree_tick_by_tick(7811286275959194198, 20, &[1, 5, 2, 4], 1.0, settings).unwrap();
}

/// Found when property (g''') was written (2026-12-25), with the shortcut's
/// refinement switched off at 16 free directions or more: 30 joints,
/// levels of 3, 2 and 3 rows, two general rows that share one direction up
/// to 10% noise and task errors 105 times property (g)'s. The shortcut's
/// unrefined answer missed the QP's `qdot[22]` by 4.8e-9 on the last tick
/// (factor 0.1), against the test's 1e-9 of `||qdot||`; with the
/// refinement the diagonal estimate calls for there, the two paths agree.
#[test]
fn regression_a_weak_whole_body_set_is_refined() {
    let rows = [3, 2, 3];
    let p = weak_rows_problem(9942190302064010133, 30, &rows, 1.0, 2, 2.020251504792934);
    agree_on(p, &rows, 1.0, [dense(true), dense(false)]).unwrap();
}
