//! The OSQP backend against an independent active-set reference.

use super::*;

/// `max_i |x_i - r_i| <= tol * max(1, max_i |r_i|)`.
fn assert_close(x: &[f64], r: &[f64], tol: f64, what: &str) {
    let scale = r.iter().fold(1.0f64, |s, v| s.max(v.abs()));
    let err = x
        .iter()
        .zip(r)
        .fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
    assert!(
        err <= tol * scale,
        "{what}: max error {err:e} > {tol:e} * {scale}\n osqp {x:?}\n  ref {r:?}"
    );
}

/// Number of bounds (row or variable, lower or upper) active at `x`.
fn active_bounds(p: &Problem, x: &[f64]) -> usize {
    let (n, m) = (p.n, p.m);
    let rows = (0..m).map(|i| {
        (
            (0..n).map(|j| p.c[i + j * m] * x[j]).sum::<f64>(),
            p.lo[i],
            p.hi[i],
        )
    });
    let vars = (0..n).map(|j| (x[j], p.xlo[j], p.xhi[j]));
    rows.chain(vars)
        .map(|(v, l, u)| {
            usize::from((v - l).abs() < 1e-7) + usize::from((v - u).abs() < 1e-7 && l != u)
        })
        .sum()
}

/// Solves `p` in `slot`, checks it against the reference and returns (max abs error,
/// number of active bounds at the reference).
fn solve_and_check(
    backend: &mut OsqpBackend,
    slot: usize,
    p: &Problem,
    x0: &[f64],
    what: &str,
) -> (f64, usize) {
    let reference = reference_solve(p, x0);
    let mut x = vec![f64::NAN; p.n];
    let out = backend.solve(slot, &p.qp(), &mut x);
    assert_eq!(out.status, QpStatus::Optimal, "{what}: {out:?}");
    assert!(out.iterations > 0, "{what}: {out:?}");
    assert_close(&x, &reference, 1e-4, what);
    // The objective agrees too, and OSQP is not (meaningfully) better than the exact optimum.
    let (fo, fr) = (p.objective(&x), p.objective(&reference));
    assert!(
        (fo - fr).abs() <= 1e-6 * fr.abs().max(1.0),
        "{what}: objective {fo} vs {fr}"
    );
    let err = x
        .iter()
        .zip(&reference)
        .fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
    (err, active_bounds(p, &reference))
}

#[test]
fn random_strictly_convex_problems_match_reference() {
    let mut rng = Rng::new(0x05c9_2024);
    let mut backend = OsqpBackend::new(OsqpSettings::default());
    let mut max_m_seen = 0;
    let (mut worst, mut active, mut constrained) = (0.0f64, 0, 0);
    for case in 0..60 {
        let n = rng.int(6, 20);
        let m = if case < 3 { 0 } else { rng.int(0, 30) };
        max_m_seen = max_m_seen.max(m);
        let (p, x0) = random_problem(&mut rng, n, m);
        backend.prepare(0, n, m);
        let (err, act) = solve_and_check(
            &mut backend,
            0,
            &p,
            &x0,
            &format!("case {case} (n={n}, m={m})"),
        );
        worst = worst.max(err);
        active += act;
        constrained += usize::from(act > 0);
    }
    eprintln!(
        "60 random problems: worst |x - ref| = {worst:e}, {active} active bounds, {constrained} constrained optima"
    );
    assert!(max_m_seen >= 25);
    // The reference optima are genuinely constrained, not just unconstrained minima.
    assert!(constrained >= 50 && active >= 150, "{constrained} {active}");
}

#[test]
fn one_slot_refilled_with_three_problems() {
    let mut rng = Rng::new(7);
    let (n, m) = (10, 14);
    let problems: Vec<_> = (0..3).map(|_| random_problem(&mut rng, n, m)).collect();
    let mut backend = OsqpBackend::new(OsqpSettings::default());
    backend.prepare(0, n, m);
    for round in 0..2 {
        for (k, (p, x0)) in problems.iter().enumerate() {
            solve_and_check(
                &mut backend,
                0,
                p,
                x0,
                &format!("round {round}, problem {k}"),
            );
        }
    }
}

#[test]
fn slots_are_independent() {
    let mut rng = Rng::new(11);
    let (a, a0) = random_problem(&mut rng, 6, 4);
    let (b, b0) = random_problem(&mut rng, 15, 25);
    let mut backend = OsqpBackend::new(OsqpSettings::default());
    backend.prepare(2, 15, 25);
    backend.prepare(0, 6, 4);
    for _ in 0..3 {
        solve_and_check(&mut backend, 0, &a, &a0, "slot 0");
        solve_and_check(&mut backend, 2, &b, &b0, "slot 2");
    }
}

/// Rows `x0 + x1 >= 1` and `x0 + x1 <= -1`: each row is fine alone, together infeasible.
fn infeasible_problem() -> Problem {
    let n = 3;
    let m = 2;
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        h[i + i * n] = 1.0;
    }
    Problem {
        n,
        m,
        h,
        g: vec![0.5, -0.5, 1.0],
        c: vec![1.0, 1.0, 1.0, 1.0, 0.0, 0.0],
        lo: vec![1.0, f64::NEG_INFINITY],
        hi: vec![f64::INFINITY, -1.0],
        xlo: vec![-10.0; n],
        xhi: vec![10.0; n],
    }
}

#[test]
fn infeasible_problem_is_reported_and_slot_recovers() {
    let mut backend = OsqpBackend::new(OsqpSettings::default());
    let bad = infeasible_problem();
    backend.prepare(0, bad.n, bad.m);
    let mut x = vec![1.0; bad.n];
    let out = backend.solve(0, &bad.qp(), &mut x);
    assert_eq!(out.status, QpStatus::Infeasible, "{out:?}");
    assert!(x.iter().all(|&v| v == 0.0));

    // Row bounds that conflict with the variable box are infeasible too.
    let mut boxed = infeasible_problem();
    boxed.lo = vec![25.0, f64::NEG_INFINITY];
    boxed.hi = vec![f64::INFINITY, f64::INFINITY];
    let out = backend.solve(0, &boxed.qp(), &mut x);
    assert_eq!(out.status, QpStatus::Infeasible, "{out:?}");

    // Same slot, now a feasible version: solved and matching the reference.
    let mut good = infeasible_problem();
    good.hi[1] = 3.0;
    let x0 = [1.0, 0.5, 0.0];
    solve_and_check(&mut backend, 0, &good, &x0, "feasible after infeasible");
}

#[test]
fn equality_rows_and_infinite_bounds_are_handled() {
    // min 1/2|x|^2 - x0 - x1  s.t.  x0 - x1 = 0.5, x2 free above, x2 >= 1.
    let n = 3;
    let p = Problem {
        n,
        m: 1,
        h: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        g: vec![-1.0, -1.0, 0.0],
        c: vec![1.0, -1.0, 0.0],
        lo: vec![0.5],
        hi: vec![0.5],
        xlo: vec![f64::NEG_INFINITY, f64::NEG_INFINITY, 1.0],
        xhi: vec![f64::INFINITY; 3],
    };
    let mut backend = OsqpBackend::new(OsqpSettings::default());
    backend.prepare(0, n, 1);
    let mut x = vec![0.0; n];
    let out = backend.solve(0, &p.qp(), &mut x);
    assert_eq!(out.status, QpStatus::Optimal);
    assert_close(&x, &[1.25, 0.75, 1.0], 1e-6, "equality");
}

#[test]
fn iteration_limit_is_reported() {
    let mut rng = Rng::new(3);
    let (p, _) = random_problem(&mut rng, 12, 20);
    let mut backend = OsqpBackend::new(
        OsqpSettings::default()
            .with_max_iterations(2)
            .with_polish(false),
    );
    backend.prepare(0, p.n, p.m);
    let mut x = vec![0.0; p.n];
    let out = backend.solve(0, &p.qp(), &mut x);
    assert_eq!(out.status, QpStatus::IterationLimit, "{out:?}");
    assert_eq!(out.iterations, 2);
    assert!(x.iter().all(|v| v.is_finite()));
}

#[test]
fn early_return_does_not_leave_stale_matrices_in_osqp() {
    // A, then B with crossed bounds (returns before reaching OSQP), then B fixed: the
    // last solve must use B's matrices, not A's.
    let mut rng = Rng::new(21);
    let (n, m) = (8, 9);
    let (a, a0) = random_problem(&mut rng, n, m);
    let (b, b0) = random_problem(&mut rng, n, m);
    let mut crossed = b.clone();
    crossed.lo[3] = crossed.hi[3] + 1.0;
    if crossed.lo[3].is_infinite() {
        crossed.lo[3] = 1.0;
        crossed.hi[3] = 0.0;
    }
    let mut nan = b.clone();
    nan.h[0] = f64::NAN;
    let mut backend = OsqpBackend::new(OsqpSettings::default());
    backend.prepare(0, n, m);
    let mut x = vec![0.0; n];
    solve_and_check(&mut backend, 0, &a, &a0, "A");
    assert_eq!(
        backend.solve(0, &crossed.qp(), &mut x).status,
        QpStatus::Infeasible
    );
    solve_and_check(&mut backend, 0, &b, &b0, "B after crossed B");
    solve_and_check(&mut backend, 0, &a, &a0, "A again");
    assert_eq!(
        backend.solve(0, &nan.qp(), &mut x).status,
        QpStatus::NumericalError
    );
    solve_and_check(&mut backend, 0, &a, &a0, "A after NaN B");
    solve_and_check(&mut backend, 0, &b, &b0, "B again");
    // Same matrices, new g and bounds: only the cheap updates run.
    let mut b2 = b.clone();
    for v in &mut b2.g {
        *v *= -0.5;
    }
    solve_and_check(&mut backend, 0, &b2, &b0, "B with new g");
}
