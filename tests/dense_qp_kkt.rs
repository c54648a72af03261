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
