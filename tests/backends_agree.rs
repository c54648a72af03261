#![allow(clippy::needless_range_loop)]
//! The dense active-set backend and Clarabel solve the same level problems
//! to the same optimum, and drive the whole paper trial identically (and so
//! does OSQP, with `--features osqp`).

#[path = "../examples/endoscope_tracking/trial.rs"]
mod trial;

use hqp::solver::{
    BackendKind, ClarabelBackend, ClarabelSettings, DenseActiveSetBackend, DenseQp,
    DenseQpSettings, QpBackend, QpStatus,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence};

/// A random strictly convex level-like QP: `H = M^T M + eps I`, rows `C`
/// with bounds around a known point (feasible) or with one contradictory
/// pair (infeasible), and a box on some variables.
struct Problem {
    n: usize,
    m: usize,
    h: Vec<f64>,
    g: Vec<f64>,
    c: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    xlo: Vec<f64>,
    xhi: Vec<f64>,
}

impl Problem {
    fn qp(&self) -> DenseQp<'_> {
        DenseQp {
            n: self.n,
            m: self.m,
            h: &self.h,
            g: &self.g,
            c: &self.c,
            lo: &self.lo,
            hi: &self.hi,
            xlo: &self.xlo,
            xhi: &self.xhi,
        }
    }

    fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n;
        let mut v = 0.0;
        for j in 0..n {
            for i in 0..n {
                v += 0.5 * x[i] * self.h[i + j * n] * x[j];
            }
            v += self.g[j] * x[j];
        }
        v
    }

    fn max_violation(&self, x: &[f64]) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..self.m {
            let cx: f64 = (0..self.n).map(|j| self.c[i + j * self.m] * x[j]).sum();
            worst = worst.max(self.lo[i] - cx).max(cx - self.hi[i]);
        }
        for j in 0..self.n {
            worst = worst.max(self.xlo[j] - x[j]).max(x[j] - self.xhi[j]);
        }
        worst
    }
}

fn problem(seed: u64, n: usize, m: usize, infeasible: bool) -> Problem {
    let mut s = seed;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mm: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            h[i + j * n] = (0..n).map(|k| mm[k + i * n] * mm[k + j * n]).sum::<f64>();
        }
        h[i + i * n] += 0.1;
    }
    let g: Vec<f64> = (0..n).map(|_| 3.0 * rnd()).collect();
    let c: Vec<f64> = (0..m * n).map(|_| rnd()).collect();
    let x0: Vec<f64> = (0..n).map(|_| 0.3 * rnd()).collect();
    let cx0: Vec<f64> = (0..m)
        .map(|i| (0..n).map(|j| c[i + j * m] * x0[j]).sum())
        .collect();
    let mut lo: Vec<f64> = cx0.iter().map(|v| v - 0.2 - 0.5 * rnd().abs()).collect();
    let mut hi: Vec<f64> = cx0.iter().map(|v| v + 0.2 + 0.5 * rnd().abs()).collect();
    // A third of the rows one-sided.
    for i in (0..m).step_by(3) {
        hi[i] = f64::INFINITY;
    }
    let xlo: Vec<f64> = x0
        .iter()
        .enumerate()
        .map(|(j, v)| {
            if j % 2 == 0 {
                v - 0.5
            } else {
                f64::NEG_INFINITY
            }
        })
        .collect();
    let xhi: Vec<f64> = x0
        .iter()
        .enumerate()
        .map(|(j, v)| if j % 2 == 0 { v + 0.5 } else { f64::INFINITY })
        .collect();
    if infeasible && m >= 2 {
        // Row 1 = row 0, with disjoint bounds.
        let mut c = c;
        for j in 0..n {
            c[1 + j * m] = c[j * m];
        }
        lo[0] = 1.0;
        hi[0] = 2.0;
        lo[1] = -2.0;
        hi[1] = -1.0;
        return Problem {
            n,
            m,
            h,
            g,
            c,
            lo,
            hi,
            xlo,
            xhi,
        };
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

fn config() -> Config {
    Config {
        cases: 96,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/persisted.txt",
        ))),
        ..Config::default()
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn dense_and_clarabel_agree_on_random_level_problems(
        seed in any::<u64>(), n in 2usize..20, m in 0usize..30, infeasible in any::<bool>(),
    ) {
        let infeasible = infeasible && m >= 2;
        let p = problem(seed, n, m, infeasible);
        let mut dense = DenseActiveSetBackend::new(DenseQpSettings::default());
        // Clarabel as the oracle, at tighter tolerances than its defaults: an
        // interior-point x is accurate to about sqrt(gap / lambda_min(H)).
        let oracle = ClarabelSettings { tolerance_gap: 1e-12, tolerance_feasibility: 1e-12, max_iterations: 200, ..ClarabelSettings::default() };
        let mut clarabel = ClarabelBackend::new(oracle);
        dense.prepare(0, n, m);
        clarabel.prepare(0, n, m);
        let (mut xd, mut xc) = (vec![0.0; n], vec![0.0; n]);
        let od = dense.solve(0, &p.qp(), &mut xd);
        let oc = clarabel.solve(0, &p.qp(), &mut xc);
        if infeasible {
            prop_assert_eq!(od.status, QpStatus::Infeasible);
            prop_assert_eq!(oc.status, QpStatus::Infeasible);
            prop_assert!(xd.iter().all(|v| v.is_finite()));
            return Ok(());
        }
        prop_assert_eq!(od.status, QpStatus::Optimal);
        prop_assert!(matches!(oc.status, QpStatus::Optimal | QpStatus::ReducedAccuracy), "{:?}", oc.status);
        prop_assert!(p.max_violation(&xd) <= 1e-9, "dense violates by {:e}", p.max_violation(&xd));
        prop_assert!(p.max_violation(&xc) <= 1e-7, "clarabel violates by {:e}", p.max_violation(&xc));
        let (fd, fc) = (p.objective(&xd), p.objective(&xc));
        prop_assert!((fd - fc).abs() <= 1e-8 * fd.abs().max(1.0), "objective {fd} vs {fc}");
        let dx = xd.iter().zip(&xc).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        prop_assert!(dx <= 1e-6, "x differs by {dx:e}");
    }
}

fn trial_times(
    formulation: trial::Formulation,
    backend: BackendKind,
    shortcut: bool,
) -> (Vec<(String, Option<f64>)>, usize) {
    let scenario = trial::Scenario::load(trial::SCENARIO).unwrap();
    let mut t = trial::Trial::with_shortcut(scenario, formulation, backend, shortcut).unwrap();
    let o = t.run(None, &mut trial::euler).unwrap();
    let ticks = o.ticks();
    (o.reached, ticks)
}

#[test]
fn the_trial_is_the_same_with_either_backend() {
    for formulation in [trial::Formulation::Paper, trial::Formulation::Robust] {
        // The default (dense with the active-set shortcut), the dense QP on
        // every level, and Clarabel on every level.
        let dense = trial_times(formulation, BackendKind::default(), true);
        let dense_qp = trial_times(formulation, BackendKind::default(), false);
        let clarabel = trial_times(
            formulation,
            BackendKind::Clarabel(ClarabelSettings::default()),
            false,
        );
        assert_eq!(dense, dense_qp, "{formulation:?}");
        assert_eq!(dense, clarabel, "{formulation:?}");
    }
}
