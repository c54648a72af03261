//! Property tests: KKT conditions on random strictly convex QPs, and the
//! objective against a brute-force active-set enumeration for small sizes.

#[path = "dense_qp_support/mod.rs"]
mod common;

use common::{Problem, ProblemExt, Shape, brute_force, kkt, random_problem, solve_default};
use hqp::solver::dense_qp::{DenseQpSettings, DenseQpSolver, DenseQpStatus};
use proptest::prelude::*;

#[path = "common/proptest_config.rs"]
mod proptest_config;

/// Tolerances of the KKT checks (relative, see `common::Kkt`).
const PRIMAL_TOL: f64 = 1e-9;
const COMPL_TOL: f64 = 1e-9;
const STAT_TOL: f64 = 1e-9;
const OBJ_TOL: f64 = 1e-8;

fn assert_kkt(p: &Problem, x: &[f64], solver: &DenseQpSolver) -> Result<(), TestCaseError> {
    prop_assert!(x.iter().all(|v| v.is_finite()));
    let r = kkt(p, x, solver.active_rows(), solver.multipliers());
    prop_assert!(
        r.primal <= PRIMAL_TOL,
        "primal infeasibility {:e}",
        r.primal
    );
    prop_assert!(
        r.complementarity <= COMPL_TOL,
        "complementarity {:e}",
        r.complementarity
    );
    prop_assert!(
        r.stationarity <= STAT_TOL,
        "stationarity {:e}",
        r.stationarity
    );
    prop_assert!(
        r.signs_ok,
        "multiplier signs {:?} {:?}",
        solver.active_rows(),
        solver.multipliers()
    );
    Ok(())
}

proptest! {
    #![proptest_config(proptest_config::config_in(400, "tests/proptest-regressions/dense_qp_kkt.txt"))]

    /// Small problems: KKT and objective equal to brute force to 1e-8 relative.
    #[test]
    fn small_problems_match_brute_force(n in 1usize..=4, m in 0usize..=6, seed in any::<u64>()) {
        let p = random_problem(Shape { n, m, seed });
        let (x, info, solver) = solve_default(&p);
        prop_assert_eq!(info.status, DenseQpStatus::Optimal);
        assert_kkt(&p, &x, &solver)?;
        let (f, mag) = p.objective(&x);
        prop_assert!((f - info.objective).abs() <= 1e-12 * mag.max(f64::MIN_POSITIVE));
        let (f_ref, x_ref) = brute_force(&p).expect("feasible by construction");
        let (_, mag_ref) = p.objective(&x_ref);
        let scale = mag.max(mag_ref);
        prop_assert!(
            (f - f_ref).abs() <= OBJ_TOL * scale,
            "objective {f:e} vs brute force {f_ref:e} (scale {scale:e}), x={x:?} ref={x_ref:?}"
        );
    }

    /// Realistic sizes, whole-body levels included (from 32 variables the
    /// Hessian and `J` are factorised by faer's blocked kernels): KKT
    /// conditions.
    #[test]
    fn medium_problems_satisfy_kkt(n in 5usize..=48, m in 0usize..=96, seed in any::<u64>()) {
        let p = random_problem(Shape { n, m, seed });
        let (x, info, solver) = solve_default(&p);
        prop_assert_eq!(info.status, DenseQpStatus::Optimal);
        assert_kkt(&p, &x, &solver)?;
    }

    /// Warm start from a related problem reaches the same optimum as a cold
    /// start (up to whole-body sizes: the wrong-side flips from 16
    /// variables, the blocked factorisations from 32).
    #[test]
    fn warm_start_matches_cold(n in 2usize..=40, m in 0usize..=60, seed in any::<u64>(), seed2 in any::<u64>()) {
        let p = random_problem(Shape { n, m, seed });
        // A different problem of the same shape seeds the working set.
        let other = random_problem(Shape { n, m, seed: seed2 });
        let mut warm = DenseQpSolver::new(n, m);
        let mut x = vec![0.0; n];
        warm.solve(&other.qp(), &DenseQpSettings::default(), &mut x).expect("valid");
        let settings = DenseQpSettings::default().with_warm_start(true);
        let info = warm.solve(&p.qp(), &settings, &mut x).expect("valid");
        prop_assert_eq!(info.status, DenseQpStatus::Optimal);
        assert_kkt(&p, &x, &warm)?;
        let (x_cold, _, _) = solve_default(&p);
        let (f_warm, mag) = p.objective(&x);
        let (f_cold, _) = p.objective(&x_cold);
        prop_assert!((f_warm - f_cold).abs() <= OBJ_TOL * mag, "{f_warm:e} vs {f_cold:e}");
    }
}

/// A relaxed hierarchy level's QP: `nz` coordinates with a Hessian
/// `M^T M + mu I` of rank `rank < nz` (weak directions held by the damping
/// `mu` alone), `ns` slacks of weight `1e6` (the hierarchy's
/// `relaxation_weight`), each general row `i` as the pair
/// `c_i^T z - s_i <= hi_i`, `c_i^T z + s_i >= lo_i` with bounds that
/// conflict (so the slacks are needed), and a box on `z`. `factor` scales
/// the gradient and the rows' bounds: the next tick of a control loop.
fn relaxed_level(seed: u64, nz: usize, rank: usize, ns: usize, factor: f64) -> Problem {
    let mut rng = common::Rng::new(seed);
    let n = nz + ns;
    let mu = 1e-6;
    let a: Vec<f64> = (0..rank * nz).map(|_| rng.normal()).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..nz {
        for j in 0..nz {
            let s: f64 = (0..rank).map(|k| a[k + i * rank] * a[k + j * rank]).sum();
            h[i + j * n] = s + if i == j { mu } else { 0.0 };
        }
    }
    for k in nz..n {
        h[k + k * n] = 1e6;
    }
    let g: Vec<f64> = (0..n)
        .map(|i| if i < nz { factor * rng.normal() } else { 0.0 })
        .collect();
    // Rows: per slack a pair of general rows, then a box on z.
    let m = 2 * ns;
    let mut c = vec![0.0; m * n];
    let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; m], vec![f64::INFINITY; m]);
    for i in 0..ns {
        let row: Vec<f64> = (0..nz).map(|_| rng.normal()).collect();
        for (j, v) in row.iter().enumerate() {
            c[2 * i + j * m] = *v;
            c[2 * i + 1 + j * m] = *v;
        }
        c[2 * i + (nz + i) * m] = -1.0;
        c[2 * i + 1 + (nz + i) * m] = 1.0;
        // Bounds that the box on z cannot reach for some rows.
        let centre = factor * rng.range(-3.0, 3.0);
        hi[2 * i] = centre + 0.1;
        lo[2 * i + 1] = centre - 0.1;
    }
    let (mut xlo, mut xhi) = (vec![-0.5; n], vec![0.5; n]);
    for k in nz..n {
        (xlo[k], xhi[k]) = (0.0, f64::INFINITY);
    }
    Problem {
        n,
        m,
        h,
        g,
        c,
        lo,
        hi,
        xlo,
        xhi,
    }
}

proptest! {
    #![proptest_config(proptest_config::config_in(200, "tests/proptest-regressions/dense_qp_kkt.txt"))]

    /// A relaxed level warm-started from its previous tick reaches the cold
    /// start's optimum and its KKT point (found on a hierarchy: a warm
    /// start formed `x` at once from `x_unc`, and on a Hessian whose
    /// condition number neared 1e12 missed stationarity by 1e-3 of the
    /// multipliers while every member sat on its bound).
    #[test]
    fn a_relaxed_level_warm_started_from_its_last_tick_matches_cold(
        seed in any::<u64>(),
        nz in 4usize..=16,
        weak in 1usize..=3,
        ns in 1usize..=4,
        factor in prop::sample::select(vec![0.8, 1.5, -0.7, 0.1]),
    ) {
        let rank = nz.saturating_sub(weak).max(1);
        let before = relaxed_level(seed, nz, rank, ns, 1.0);
        let now = relaxed_level(seed, nz, rank, ns, factor);
        let mut warm = DenseQpSolver::new(before.n, before.m);
        let mut x = vec![0.0; before.n];
        let settings = DenseQpSettings::default().with_warm_start(true);
        warm.solve(&before.qp(), &settings, &mut x).expect("valid");
        let info = warm.solve(&now.qp(), &settings, &mut x).expect("valid");
        prop_assert_eq!(info.status, DenseQpStatus::Optimal);
        assert_kkt(&now, &x, &warm)?;
        let (x_cold, _, _) = solve_default(&now);
        let (f_warm, mag) = now.objective(&x);
        let (f_cold, _) = now.objective(&x_cold);
        prop_assert!((f_warm - f_cold).abs() <= OBJ_TOL * mag, "{f_warm:e} vs {f_cold:e}");
    }
}
