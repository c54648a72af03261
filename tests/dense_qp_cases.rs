//! Deterministic solver cases: closed-form solutions, infeasibility,
//! iteration cap, warm start, degenerate constraints and misuse errors.

#[path = "dense_qp_support/mod.rs"]
mod common;

use common::{
    Problem, ProblemExt, Rng, Shape, brute_force, kkt, norm, random_problem, solve_default,
    solve_linear,
};
use hqp::solver::dense_qp::{DenseQp, DenseQpError, DenseQpSettings, DenseQpSolver, DenseQpStatus};

const INF: f64 = f64::INFINITY;

fn spd(n: usize, rng: &mut Rng) -> Vec<f64> {
    let mm: Vec<f64> = (0..n * n).map(|_| rng.normal()).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            h[i + j * n] = (0..n).map(|k| mm[k + i * n] * mm[k + j * n]).sum::<f64>();
        }
        h[i + i * n] += 0.5;
    }
    h
}

fn assert_close(a: &[f64], b: &[f64], rel: f64) {
    let scale = norm(a).max(norm(b)).max(f64::MIN_POSITIVE);
    let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    assert!(norm(&diff) <= rel * scale, "{a:?} vs {b:?}");
}

fn assert_kkt_tight(p: &Problem, x: &[f64], s: &DenseQpSolver) {
    let r = kkt(p, x, s.active_rows(), s.multipliers());
    assert!(
        r.primal <= 1e-9 && r.complementarity <= 1e-9 && r.stationarity <= 1e-9 && r.signs_ok,
        "{r:?}"
    );
}

#[test]
fn unconstrained_equals_newton_step() {
    let mut rng = Rng::new(1);
    let n = 7;
    let h = spd(n, &mut rng);
    let g: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
    let p = Problem::unconstrained(n, h.clone(), g.clone());
    let (x, info, solver) = solve_default(&p);
    assert_eq!(info.status, DenseQpStatus::Optimal);
    assert_eq!(info.iterations, 0);
    let row_major: Vec<f64> = (0..n * n).map(|k| h[(k % n) * n + k / n]).collect();
    let x_ref: Vec<f64> = solve_linear(row_major, g.iter().map(|v| -v).collect()).expect("SPD");
    assert_close(&x, &x_ref, 1e-12);
    assert!(solver.active_rows().iter().all(|&a| a == 0));
    assert!(solver.multipliers().iter().all(|&v| v == 0.0));
    let (f, _) = p.objective(&x);
    assert!((info.objective - f).abs() <= 1e-14 * f.abs());
}

#[test]
fn box_only_with_diagonal_hessian_is_projection() {
    let mut rng = Rng::new(2);
    let n = 12;
    let diag: Vec<f64> = (0..n).map(|_| rng.log_uniform(-3.0, 3.0)).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        h[i + i * n] = diag[i];
    }
    let g: Vec<f64> = (0..n).map(|i| diag[i] * rng.range(-2.0, 2.0)).collect();
    let mut p = Problem::unconstrained(n, h, g);
    for i in 0..n {
        let (lo, hi) = match i % 4 {
            0 => (-1.0, 1.0),
            1 => (-INF, 0.5),
            2 => (-0.5, INF),
            _ => (0.25, 0.25),
        };
        p.xlo[i] = lo;
        p.xhi[i] = hi;
    }
    let (x, info, solver) = solve_default(&p);
    assert_eq!(info.status, DenseQpStatus::Optimal);
    for i in 0..n {
        let expected = (-p.g[i] / diag[i]).clamp(p.xlo[i], p.xhi[i]);
        assert!(
            (x[i] - expected).abs() <= 1e-14 * expected.abs().max(1.0),
            "x[{i}]"
        );
        // mu_i = H_ii x_i + g_i
        let mu = diag[i] * x[i] + p.g[i];
        assert!((solver.multipliers()[i] - mu).abs() <= 1e-12 * p.g[i].abs().max(diag[i]));
    }
    assert_kkt_tight(&p, &x, &solver);
}

/// A problem with two variables, identity Hessian and the given rows.
fn two_var(rows: &[([f64; 2], f64, f64)], xlo: [f64; 2], xhi: [f64; 2]) -> Problem {
    let m = rows.len();
    let mut c = vec![0.0; 2 * m];
    for (i, (r, _, _)) in rows.iter().enumerate() {
        c[i] = r[0];
        c[i + m] = r[1];
    }
    Problem {
        n: 2,
        m,
        h: vec![1.0, 0.0, 0.0, 1.0],
        g: vec![-1.0, 0.5],
        c,
        lo: rows.iter().map(|r| r.1).collect(),
        hi: rows.iter().map(|r| r.2).collect(),
        xlo: xlo.to_vec(),
        xhi: xhi.to_vec(),
    }
}

fn assert_infeasible(p: &Problem) {
    let (x, info, _) = solve_default(p);
    assert_eq!(info.status, DenseQpStatus::Infeasible, "{p:?}");
    assert!(x.iter().all(|v| v.is_finite()));
    assert!(info.objective.is_finite());
}

#[test]
fn contradictory_rows_are_infeasible() {
    let free = ([-INF; 2], [INF; 2]);
    // x1 + x2 >= 1 and x1 + x2 <= 0.
    assert_infeasible(&two_var(
        &[([1.0, 1.0], 1.0, INF), ([1.0, 1.0], -INF, 0.0)],
        free.0,
        free.1,
    ));
    // Scaled copies: 2 x1 + 2 x2 >= 2, -x1 - x2 >= 0.5.
    assert_infeasible(&two_var(
        &[([2.0, 2.0], 2.0, INF), ([-1.0, -1.0], 0.5, INF)],
        free.0,
        free.1,
    ));
    // Inconsistent equalities: x1 = 1, 2 x1 = 3.
    assert_infeasible(&two_var(
        &[([1.0, 0.0], 1.0, 1.0), ([2.0, 0.0], 3.0, 3.0)],
        free.0,
        free.1,
    ));
    // Rows against the box: x1 + x2 >= 3 with 0 <= x <= 1.
    assert_infeasible(&two_var(&[([1.0, 1.0], 3.0, INF)], [0.0; 2], [1.0; 2]));
    // Three rows, pairwise feasible, jointly infeasible.
    assert_infeasible(&two_var(
        &[
            ([1.0, 0.0], 1.0, INF),
            ([0.0, 1.0], 1.0, INF),
            ([1.0, 1.0], -INF, 1.5),
        ],
        free.0,
        free.1,
    ));
    // A zero row that cannot hold, and an unreachable bound.
    assert_infeasible(&two_var(&[([0.0, 0.0], 1.0, 2.0)], free.0, free.1));
    assert_infeasible(&two_var(&[([1.0, 0.0], INF, INF)], free.0, free.1));
    assert_infeasible(&two_var(&[], [-INF, -INF], [INF, -INF]));
}

#[test]
fn iteration_cap_returns_iteration_limit_with_finite_x() {
    let mut rng = Rng::new(3);
    let n = 10;
    let h = spd(n, &mut rng);
    let mut p = Problem::unconstrained(n, h, vec![10.0; n]);
    p.xlo = vec![1.0; n]; // all lower bounds become active
    for cap in [0, 1, 3] {
        let mut solver = DenseQpSolver::new(n, 0);
        let mut x = vec![0.0; n];
        let settings = DenseQpSettings::default().with_max_iterations(Some(cap));
        let info = solver.solve(&p.qp(), &settings, &mut x).expect("valid");
        assert_eq!(info.status, DenseQpStatus::IterationLimit);
        assert_eq!(info.iterations, cap);
        assert!(x.iter().all(|v| v.is_finite()));
    }
    let (x, info, solver) = solve_default(&p);
    assert_eq!(info.status, DenseQpStatus::Optimal);
    assert!(info.iterations >= n);
    assert_kkt_tight(&p, &x, &solver);
}

/// Solves the sequence `g(t) = g0 + t dg`, bounds drifting slowly, once cold
/// and once warm; returns total (cold, warm) iterations.
fn warm_sequence(seed: u64, n: usize, m: usize, steps: usize) -> (usize, usize) {
    let base = random_problem(Shape { n, m, seed });
    let mut rng = Rng::new(seed ^ 77);
    let dg: Vec<f64> = base
        .g
        .iter()
        .map(|v| 0.002 * v.abs().max(1e-30) * rng.normal())
        .collect();
    let mut cold = DenseQpSolver::new(n, m);
    let mut warm = DenseQpSolver::new(n, m);
    let cold_settings = DenseQpSettings::default();
    let warm_settings = cold_settings.with_warm_start(true);
    let (mut x_cold, mut x_warm) = (vec![0.0; n], vec![0.0; n]);
    let (mut it_cold, mut it_warm) = (0, 0);
    for t in 0..steps {
        let mut p = base.clone();
        let tf = t as f64;
        for (gi, di) in p.g.iter_mut().zip(&dg) {
            *gi += tf * di;
        }
        for (lo, hi) in p.lo.iter_mut().zip(p.hi.iter_mut()) {
            let shift = 1e-4 * tf * (lo.abs().min(hi.abs()).min(1.0));
            if lo != hi {
                *lo -= shift;
                *hi += shift;
            }
        }
        let ic = cold
            .solve(&p.qp(), &cold_settings, &mut x_cold)
            .expect("valid");
        let iw = warm
            .solve(&p.qp(), &warm_settings, &mut x_warm)
            .expect("valid");
        assert_eq!(ic.status, DenseQpStatus::Optimal);
        assert_eq!(iw.status, DenseQpStatus::Optimal);
        assert_close(&x_warm, &x_cold, 1e-8);
        assert_kkt_tight(&p, &x_warm, &warm);
        assert!(
            iw.iterations <= ic.iterations,
            "step {t}: warm {} > cold {}",
            iw.iterations,
            ic.iterations
        );
        it_cold += ic.iterations;
        it_warm += iw.iterations;
    }
    (it_cold, it_warm)
}

#[test]
fn warm_start_matches_cold_with_fewer_iterations() {
    let mut total = (0, 0);
    for seed in 0..20 {
        let (c, w) = warm_sequence(seed, 18, 24, 30);
        total.0 += c;
        total.1 += w;
    }
    assert!(total.1 < total.0, "warm {} cold {}", total.1, total.0);
    eprintln!(
        "iterations over the sequences: cold {}, warm {}",
        total.0, total.1
    );
}

/// A loop caught in a cycle of period two gives its QP two problems in
/// turn, whose optimal working sets have the same rows on opposite sides
/// (here: `C x` in a box, pulled to either side by `+g` and `-g`). The warm
/// start then seeds each solve with the set of the solve before the
/// previous: once the third solve has shown the alternation, every solve
/// starts at its optimum (no iteration), and every answer is the cold
/// solve's.
#[test]
fn alternating_problems_warm_start_from_the_set_before_the_previous() {
    let (n, m) = (12, 16);
    let mut rng = Rng::new(41);
    let h = spd(n, &mut rng);
    let c: Vec<f64> = (0..m * n).map(|_| rng.normal()).collect();
    let g: Vec<f64> = (0..n).map(|_| 50.0 * rng.normal()).collect();
    let pulled = |sign: f64| Problem {
        n,
        m,
        h: h.clone(),
        g: g.iter().map(|v| sign * v).collect(),
        c: c.clone(),
        lo: vec![-1.0; m],
        hi: vec![1.0; m],
        xlo: vec![-INF; n],
        xhi: vec![INF; n],
    };
    let problems = [pulled(1.0), pulled(-1.0)];
    let settings = DenseQpSettings::default().with_warm_start(true);
    let mut warm = DenseQpSolver::new(n, m);
    let mut x = vec![0.0; n];
    let mut active = 0;
    for t in 0..10 {
        let p = &problems[t % 2];
        let info = warm.solve(&p.qp(), &settings, &mut x).expect("valid");
        assert_eq!(info.status, DenseQpStatus::Optimal, "solve {t}");
        assert_kkt_tight(p, &x, &warm);
        let (x_cold, cold, _) = solve_default(p);
        assert_close(&x, &x_cold, 1e-9);
        active = warm.active_rows().iter().filter(|&&a| a != 0).count();
        if t >= 3 {
            assert_eq!(info.iterations, 0, "solve {t} (cold: {})", cold.iterations);
        } else if t == 2 {
            // Seeded with the previous set, all of whose sides are wrong.
            assert!(info.iterations > 0, "solve {t}");
        }
    }
    // The sets are not trivial: several rows bind, on opposite sides.
    assert!(active >= 4, "{active} rows in the optimal set");
}

#[test]
fn warm_start_falls_back_when_shape_changes() {
    let a = random_problem(Shape {
        n: 6,
        m: 8,
        seed: 5,
    });
    let b = random_problem(Shape {
        n: 9,
        m: 3,
        seed: 6,
    });
    let mut solver = DenseQpSolver::new(9, 8);
    let settings = DenseQpSettings::default().with_warm_start(true);
    let mut xa = vec![0.0; 6];
    solver.solve(&a.qp(), &settings, &mut xa).expect("valid");
    let mut xb = vec![0.0; 9];
    let info = solver.solve(&b.qp(), &settings, &mut xb).expect("valid");
    assert_eq!(info.status, DenseQpStatus::Optimal);
    assert_kkt_tight(&b, &xb, &solver);
    let (x_ref, _, _) = solve_default(&b);
    assert_close(&xb, &x_ref, 1e-9);
}

#[test]
fn degenerate_constraints_match_brute_force() {
    // Duplicated rows, a row equal to a box row, redundant equalities.
    let mut rng = Rng::new(9);
    for _ in 0..50 {
        let n = 3;
        let h = spd(n, &mut rng);
        let g: Vec<f64> = (0..n).map(|_| 3.0 * rng.normal()).collect();
        let r0 = [rng.normal(), rng.normal(), rng.normal()];
        let rows: [([f64; 3], f64, f64); 5] = [
            (r0, -0.3, INF),
            (r0, -0.3, 0.4), // duplicate lower side
            ([2.0 * r0[0], 2.0 * r0[1], 2.0 * r0[2]], -INF, 0.8), // parallel
            ([1.0, 0.0, 0.0], 0.1, 0.1), // equality...
            ([-2.0, 0.0, 0.0], -0.2, -0.2), // ...and a redundant copy
        ];
        let m = rows.len();
        let mut c = vec![0.0; m * n];
        for (i, (r, _, _)) in rows.iter().enumerate() {
            for j in 0..n {
                c[i + j * m] = r[j];
            }
        }
        let p = Problem {
            n,
            m,
            h,
            g,
            c,
            lo: rows.iter().map(|r| r.1).collect(),
            hi: rows.iter().map(|r| r.2).collect(),
            xlo: vec![0.1, -0.5, -INF], // x1 fixed by rows and bounded below by the box
            xhi: vec![1.0, 0.5, INF],
        };
        let (x, info, solver) = solve_default(&p);
        assert_eq!(info.status, DenseQpStatus::Optimal);
        assert_kkt_tight(&p, &x, &solver);
        let (f_ref, _) = brute_force(&p).expect("feasible");
        let (f, mag) = p.objective(&x);
        assert!((f - f_ref).abs() <= 1e-9 * mag, "{f} vs {f_ref}");
    }
}

#[test]
fn solution_is_invariant_to_objective_scale() {
    let p = random_problem(Shape {
        n: 15,
        m: 20,
        seed: 11,
    });
    let (x, _, s) = solve_default(&p);
    for scale in [1e-9, 1e9] {
        let mut q = p.clone();
        q.h.iter_mut().for_each(|v| *v *= scale);
        q.g.iter_mut().for_each(|v| *v *= scale);
        let (xs, info, ss) = solve_default(&q);
        assert_eq!(info.status, DenseQpStatus::Optimal);
        assert_close(&xs, &x, 1e-9);
        assert_eq!(ss.active_rows(), s.active_rows());
        for (a, b) in ss.multipliers().iter().zip(s.multipliers()) {
            assert!((a - scale * b).abs() <= 1e-8 * (scale * b).abs().max(1e-300 + scale * 1e-6));
        }
    }
}

#[test]
fn zero_variables() {
    let mut solver = DenseQpSolver::new(0, 1);
    let mut x: [f64; 0] = [];
    let mk = |lo: f64, hi: f64| Problem {
        n: 0,
        m: 1,
        h: vec![],
        g: vec![],
        c: vec![],
        lo: vec![lo],
        hi: vec![hi],
        xlo: vec![],
        xhi: vec![],
    };
    let ok = mk(-1.0, 1.0);
    let info = solver
        .solve(&ok.qp(), &DenseQpSettings::default(), &mut x)
        .expect("valid");
    assert_eq!((info.status, info.objective), (DenseQpStatus::Optimal, 0.0));
    let bad = mk(1.0, 2.0);
    let info = solver
        .solve(&bad.qp(), &DenseQpSettings::default(), &mut x)
        .expect("valid");
    assert_eq!(info.status, DenseQpStatus::Infeasible);
}

#[test]
fn misuse_is_reported_as_errors() {
    let good = two_var(&[([1.0, 1.0], 0.0, 1.0)], [-1.0; 2], [1.0; 2]);
    let mut solver = DenseQpSolver::new(2, 1);
    let settings = DenseQpSettings::default();
    let mut x = [7.0, 7.0];
    let mut check = |p: &Problem, x_len: usize, expected: DenseQpError| {
        let mut xv = vec![7.0; x_len];
        let err = solver
            .solve(&p.qp(), &settings, &mut xv)
            .expect_err("misuse");
        assert_eq!(err, expected);
        assert!(!err.to_string().is_empty());
        assert!(xv.iter().all(|&v| v == 7.0), "x untouched");
        assert!(solver.active_rows().is_empty() && solver.multipliers().is_empty());
    };
    let mut p = good.clone();
    p.h[1] = f64::NAN;
    check(
        &p,
        2,
        DenseQpError::NonFinite {
            what: "h",
            index: 1,
        },
    );
    let mut p = good.clone();
    p.g[0] = INF;
    check(
        &p,
        2,
        DenseQpError::NonFinite {
            what: "g",
            index: 0,
        },
    );
    let mut p = good.clone();
    p.c[1] = f64::NEG_INFINITY;
    check(
        &p,
        2,
        DenseQpError::NonFinite {
            what: "c",
            index: 1,
        },
    );
    let mut p = good.clone();
    p.hi[0] = f64::NAN;
    check(
        &p,
        2,
        DenseQpError::NanBound {
            what: "hi",
            index: 0,
        },
    );
    let mut p = good.clone();
    p.lo[0] = 2.0;
    check(
        &p,
        2,
        DenseQpError::InvertedBounds {
            what: "row",
            index: 0,
        },
    );
    let mut p = good.clone();
    p.xlo[1] = 2.0;
    check(
        &p,
        2,
        DenseQpError::InvertedBounds {
            what: "box",
            index: 1,
        },
    );
    let mut p = good.clone();
    p.h = vec![1.0, 2.0, 2.0, 1.0]; // indefinite
    check(&p, 2, DenseQpError::NotPositiveDefinite { column: 1 });
    let mut p = good.clone();
    p.h = vec![0.0, 0.0, 0.0, 1.0]; // singular
    check(&p, 2, DenseQpError::NotPositiveDefinite { column: 0 });
    let mut p = good.clone();
    p.g.push(0.0);
    check(
        &p,
        2,
        DenseQpError::DimensionMismatch {
            what: "g",
            expected: 2,
            found: 3,
        },
    );
    check(
        &good,
        3,
        DenseQpError::DimensionMismatch {
            what: "x",
            expected: 2,
            found: 3,
        },
    );
    let big = random_problem(Shape {
        n: 3,
        m: 1,
        seed: 1,
    });
    check(
        &big,
        3,
        DenseQpError::CapacityExceeded {
            n: 3,
            m: 1,
            max_n: 2,
            max_m: 1,
        },
    );

    let bad_tol = DenseQpSettings::default().with_feasibility_tolerance(-1.0);
    let err = solver
        .solve(&good.qp(), &bad_tol, &mut x)
        .expect_err("bad settings");
    assert_eq!(err, DenseQpError::InvalidSettings);
    let qp: DenseQp<'_> = good.qp();
    let info = solver
        .solve(&qp, &settings, &mut x)
        .expect("valid after errors");
    assert_eq!(info.status, DenseQpStatus::Optimal);
    assert_eq!(solver.active_rows().len(), 3);
}

#[test]
fn tiny_relative_violations_are_corrected() {
    // x_unc = (1, 1); the bounds cut it by 1e-8 relative, above the default
    // tolerance 1e-9 and below a loose 1e-6.
    let mut p = Problem::unconstrained(2, vec![1.0, 0.0, 0.0, 1.0], vec![-1.0, -1.0]);
    p.xhi = vec![1.0 - 1e-8, INF];
    p.m = 1;
    p.c = vec![0.0, 1.0];
    p.lo = vec![1.0 + 1e-8];
    p.hi = vec![INF];
    let (x, info, solver) = solve_default(&p);
    assert_eq!(info.status, DenseQpStatus::Optimal);
    assert_eq!(x, vec![1.0 - 1e-8, 1.0 + 1e-8]);
    assert_eq!(solver.active_rows(), &[-1, 1, 0]);
    let loose = DenseQpSettings::default().with_feasibility_tolerance(1e-6);
    let mut x = vec![0.0; 2];
    let mut solver = DenseQpSolver::new(2, 1);
    solver.solve(&p.qp(), &loose, &mut x).expect("valid");
    assert_eq!(x, vec![1.0, 1.0]);
}

/// Three rows whose only common point is the origin (`a x >= 0`,
/// `b x >= 0`, `-(a + b) x >= 0`, with `a`, `b` random): a degenerate
/// vertex. Rounding leaves the third row "violated" by ~1e-17 after the
/// first two are active; the solver must report the origin as optimal, not
/// the problem as infeasible.
#[test]
fn degenerate_vertex_is_optimal_not_infeasible() {
    let mut rng = Rng::new(77);
    let mut statuses = Vec::new();
    for _ in 0..200 {
        let a = [rng.normal(), rng.normal()];
        let b = [rng.normal(), rng.normal()];
        let c3 = [-(a[0] + b[0]), -(a[1] + b[1])];
        // column-major 3 x 2
        let c = [a[0], b[0], c3[0], a[1], b[1], c3[1]];
        let g = [3.0 * rng.normal(), 3.0 * rng.normal()];
        let h = [1.0, 0.0, 0.0, 1.0];
        let qp = DenseQp {
            n: 2,
            m: 3,
            h: &h,
            g: &g,
            c: &c,
            lo: &[0.0; 3],
            hi: &[INF; 3],
            xlo: &[-INF; 2],
            xhi: &[INF; 2],
        };
        let mut solver = DenseQpSolver::new(2, 3);
        let mut x = [0.0; 2];
        let info = solver
            .solve(&qp, &DenseQpSettings::default(), &mut x)
            .unwrap();
        statuses.push(info.status);
        if info.status == DenseQpStatus::Optimal {
            assert!(norm(&x) < 1e-12, "x = {x:?}");
        }
    }
    assert!(
        statuses.iter().all(|s| *s == DenseQpStatus::Optimal),
        "{statuses:?}"
    );
}

#[test]
fn parallel_rows_pinning_x_to_zero_do_not_cycle() {
    // A 1-variable level QP of `hierarchy_properties` (projected velocity
    // boxes with their bounds at 0): rows 6 and 9 are parallel, both say
    // x <= 0, and the unconstrained minimiser is x = 0.053. The solver once
    // swapped them until the iteration cap, each swap leaving an x a little
    // smaller but never 0 (6.9e-18, 7.7e-34, ...).
    let p = Problem {
        n: 1,
        m: 15,
        h: vec![1.000001],
        g: vec![-0.05314943870824377],
        c: vec![
            0.014233624253216214,
            -0.040610845930547645,
            -0.6095302787603424,
            0.28321145229580075,
            0.5545997905052957,
            0.4887037426373447,
            0.014233624253216214,
            -0.040610845930547645,
            -0.6095302787603424,
            0.28321145229580075,
            0.5545997905052957,
            0.4887037426373447,
            -0.04672237360009823,
            -0.4740566259649471,
            -0.1930549100842841,
        ],
        lo: vec![
            -0.051214769668253016,
            -0.05118554927121789,
            -0.05235682788483363,
            -0.05235682788483067,
            0.0,
            -0.05235682788482694,
            -0.03812556269704534,
            -0.038096342300010216,
            -0.039267620913625956,
            -0.039267620913622986,
            0.0,
            -0.03926762091361927,
            -0.8924391366086843,
            -0.202608861765695,
            -0.778908715454924,
        ],
        hi: vec![
            0.001142058216577698,
            0.001171278613612825,
            0.0,
            4.85722573273506e-17,
            0.052356827884834256,
            3.771288836773579e-15,
            0.0,
            2.0816681711721685e-17,
            0.0,
            0.0,
            0.03926762091362658,
            3.681083216022785e-15,
            0.7446524708130045,
            0.9265169357900317,
            0.8825455037956508,
        ],
        xlo: vec![-INF],
        xhi: vec![INF],
    };
    let (x, info, _) = solve_default(&p);
    assert_eq!(info.status, DenseQpStatus::Optimal);
    assert!(info.iterations <= 4, "{} iterations", info.iterations);
    // The feasible set is x in [0, 1.7e-16] up to the rows' rounding.
    assert!(x[0].abs() <= 1e-15, "x = {}", x[0]);
    for i in 0..p.m {
        let v = p.c[i] * x[0];
        assert!(v >= p.lo[i] - 1e-15 && v <= p.hi[i] + 1e-15, "row {i}: {v}");
    }
}

/// The level QPs of a deep hierarchy (issue 22): a Hessian conditioned like
/// 1e8 (a rank-deficient task plus damping 1e-6), an unconstrained minimiser
/// about 100 long, and rows that pin the solution to a slab of width 1e-14
/// around the origin (`Q x` and `-Q x` both at most ~1e-14 above their
/// bounds, like joint bounds projected at a velocity limit), plus loose
/// rows. The dual method's iterates are `x_unc` plus steps, so without the
/// refinement of the working set's KKT point they carried rounding of order
/// `eps ||x_unc|| cond` (1e-7 here) and one such row came out missed by it
/// while the solver called the point optimal. The answer must hold every
/// row to the documented tolerance at its own scale,
/// `tol (|b| + ||c|| ||x||)`.
#[test]
fn a_tiny_solution_far_from_the_unconstrained_minimiser_holds_its_rows() {
    let mut rng = Rng::new(2212);
    let mut worst = 0.0f64;
    for case in 0..200 {
        let n = 4 + case % 21;
        let k = 1 + n / 3;
        // H = A^T A + 1e-6 I with a k x n task A.
        let a: Vec<f64> = (0..k * n).map(|_| rng.normal()).collect();
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                h[i + j * n] = (0..k).map(|r| a[r + i * k] * a[r + j * k]).sum::<f64>();
            }
            h[i + i * n] += 1e-6;
        }
        // x_unc = -H^{-1} g of norm ~100: g = -H x_target.
        let target: Vec<f64> = (0..n).map(|_| 30.0 * rng.normal()).collect();
        let g: Vec<f64> = (0..n)
            .map(|i| -(0..n).map(|j| h[i + j * n] * target[j]).sum::<f64>())
            .collect();
        // Rows: Q, -Q (the slab) and n loose random rows.
        let m = 3 * n;
        let mut c = vec![0.0; m * n];
        let (mut lo, mut hi) = (vec![0.0; m], vec![0.0; m]);
        for r in 0..n {
            let q: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            let loose: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            for j in 0..n {
                c[r + j * m] = q[j];
                c[n + r + j * m] = -q[j];
                c[2 * n + r + j * m] = loose[j];
            }
            lo[r] = -1e-14 * rng.unit();
            lo[n + r] = -1e-14 * rng.unit();
            (lo[2 * n + r], hi[2 * n + r]) = (-4.0, 4.0);
            hi[r] = 4.0;
            hi[n + r] = 4.0;
        }
        let p = Problem {
            n,
            m,
            h,
            g,
            c,
            lo,
            hi,
            xlo: vec![-INF; n],
            xhi: vec![INF; n],
        };
        let (x, info, _) = solve_default(&p);
        assert_eq!(info.status, DenseQpStatus::Optimal, "case {case}: n {n}");
        let xnorm = norm(&x);
        for r in 0..m {
            let row: Vec<f64> = (0..n).map(|j| p.c[r + j * m]).collect();
            let v: f64 = row.iter().zip(&x).map(|(a, b)| a * b).sum();
            let (viol, b) = if v < p.lo[r] {
                (p.lo[r] - v, p.lo[r])
            } else {
                (v - p.hi[r], p.hi[r])
            };
            let tol = 1e-9 * (b.abs() + norm(&row) * xnorm);
            worst = worst.max(viol / tol);
            assert!(
                viol <= tol,
                "case {case} (n {n}): row {r} missed by {viol:e}, tolerance {tol:e}, ||x|| {xnorm:e}"
            );
        }
    }
    eprintln!("worst violation / tolerance: {worst:e}");
}
