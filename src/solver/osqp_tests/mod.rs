//! Shared helpers for the OSQP backend tests: a deterministic RNG, a random problem
//! generator and an independent exact reference solver (primal active-set method).

#![allow(dead_code, clippy::needless_range_loop)]

mod backend;

pub(crate) use crate::solver::osqp_backend::{OsqpBackend, OsqpSettings};
pub(crate) use crate::solver::qp::{QpBackend, QpStatus};
pub(crate) use crate::solver::test_support::OwnedQp as Problem;

/// SplitMix64: small deterministic generator, no dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    /// Uniform integer in [a, b].
    pub fn int(&mut self, a: usize, b: usize) -> usize {
        a + (self.next_u64() % (b - a + 1) as u64) as usize
    }
}

/// Random strictly convex QP with `n` variables and `m` rows, feasible at a known
/// point `x0` (returned too): H = B'B + 0.1 I, rows are one-sided, two-sided, equality (at most n/3
/// of them) or free; bounds have slack around `x0` except for equalities.
pub fn random_problem(rng: &mut Rng, n: usize, m: usize) -> (Problem, Vec<f64>) {
    let mut b = vec![0.0; n * n];
    for v in &mut b {
        *v = rng.range(-1.0, 1.0);
    }
    let mut h = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..n {
            let mut s = if i == j { 0.1 } else { 0.0 };
            for k in 0..n {
                s += b[k + i * n] * b[k + j * n];
            }
            h[i + j * n] = s;
        }
    }
    let g: Vec<f64> = (0..n).map(|_| rng.range(-5.0, 5.0)).collect();
    let x0: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut c = vec![0.0; m * n];
    for v in &mut c {
        *v = rng.range(-1.0, 1.0);
    }
    let mut lo = vec![0.0; m];
    let mut hi = vec![0.0; m];
    let mut equalities = 0;
    for i in 0..m {
        let v: f64 = (0..n).map(|j| c[i + j * m] * x0[j]).sum();
        let kind = rng.int(0, 9);
        let (l, u) = match kind {
            0 if equalities < n / 3 => {
                equalities += 1;
                (v, v)
            }
            1 => (f64::NEG_INFINITY, f64::INFINITY),
            2 | 3 => (v - rng.range(0.05, 1.0), f64::INFINITY),
            4 | 5 => (f64::NEG_INFINITY, v + rng.range(0.05, 1.0)),
            _ => (v - rng.range(0.05, 1.0), v + rng.range(0.05, 1.0)),
        };
        lo[i] = l;
        hi[i] = u;
    }
    let mut xlo = vec![0.0; n];
    let mut xhi = vec![0.0; n];
    for j in 0..n {
        let (l, u) = match rng.int(0, 3) {
            0 => (f64::NEG_INFINITY, f64::INFINITY),
            _ => (x0[j] - rng.range(0.05, 0.8), x0[j] + rng.range(0.05, 0.8)),
        };
        xlo[j] = l;
        xhi[j] = u;
    }
    let p = Problem {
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
    (p, x0)
}

/// Solves `a z = b` (dense, row-major `k x k`) by Gaussian elimination with partial
/// pivoting; `a` and `b` are overwritten, the solution is left in `b`.
fn solve_dense(a: &mut [f64], b: &mut [f64], k: usize) {
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&r, &s| a[r * k + col].abs().total_cmp(&a[s * k + col].abs()))
            .unwrap();
        assert!(
            a[piv * k + col].abs() > 1e-14,
            "singular KKT matrix in reference"
        );
        if piv != col {
            for j in 0..k {
                a.swap(piv * k + j, col * k + j);
            }
            b.swap(piv, col);
        }
        for r in col + 1..k {
            let f = a[r * k + col] / a[col * k + col];
            if f != 0.0 {
                for j in col..k {
                    a[r * k + j] -= f * a[col * k + j];
                }
                b[r] -= f * b[col];
            }
        }
    }
    for col in (0..k).rev() {
        let mut s = b[col];
        for j in col + 1..k {
            s -= a[col * k + j] * b[j];
        }
        b[col] = s / a[col * k + col];
    }
}

/// One-sided constraint `a' x >= b` (or `a' x = b` if `eq`).
struct Constraint {
    a: Vec<f64>,
    b: f64,
    eq: bool,
}

/// Exact reference: primal active-set method (Nocedal & Wright, Alg. 16.3) started at
/// a feasible point `x0`. Independent of OSQP: dense KKT solves, exact line search.
pub fn reference_solve(p: &Problem, x0: &[f64]) -> Vec<f64> {
    let (n, m) = (p.n, p.m);
    let mut cons = Vec::new();
    let mut add = |a: Vec<f64>, l: f64, u: f64| {
        if l == u {
            cons.push(Constraint { a, b: l, eq: true });
            return;
        }
        if l.is_finite() {
            cons.push(Constraint {
                a: a.clone(),
                b: l,
                eq: false,
            });
        }
        if u.is_finite() {
            cons.push(Constraint {
                a: a.iter().map(|v| -v).collect(),
                b: -u,
                eq: false,
            });
        }
    };
    for i in 0..m {
        add((0..n).map(|j| p.c[i + j * m]).collect(), p.lo[i], p.hi[i]);
    }
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        add(e, p.xlo[j], p.xhi[j]);
    }
    let dot = |a: &[f64], x: &[f64]| a.iter().zip(x).map(|(a, x)| a * x).sum::<f64>();
    let mut x = x0.to_vec();
    for c in &cons {
        let r = dot(&c.a, &x) - c.b;
        assert!(
            if c.eq { r.abs() < 1e-9 } else { r > -1e-9 },
            "x0 infeasible"
        );
    }
    let mut working: Vec<usize> = (0..cons.len()).filter(|&i| cons[i].eq).collect();
    for _ in 0..10_000 {
        // EQP: [H -A_W'; A_W 0] [p; lambda] = [-(Hx + g); 0]
        let w = working.len();
        let k = n + w;
        let mut kkt = vec![0.0; k * k];
        let mut rhs = vec![0.0; k];
        for i in 0..n {
            let mut gi = p.g[i];
            for j in 0..n {
                kkt[i * k + j] = p.h[i + j * n];
                gi += p.h[i + j * n] * x[j];
            }
            rhs[i] = -gi;
        }
        for (r, &ci) in working.iter().enumerate() {
            for j in 0..n {
                kkt[j * k + n + r] = -cons[ci].a[j];
                kkt[(n + r) * k + j] = cons[ci].a[j];
            }
        }
        solve_dense(&mut kkt, &mut rhs, k);
        let step = &rhs[..n];
        let lambda = &rhs[n..];
        let step_norm = step.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        if step_norm < 1e-11 {
            let most_negative = working
                .iter()
                .enumerate()
                .filter(|&(_, &ci)| !cons[ci].eq)
                .map(|(r, _)| (r, lambda[r]))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match most_negative {
                Some((r, l)) if l < -1e-10 => {
                    working.remove(r);
                }
                _ => return x,
            }
        } else {
            let mut alpha = 1.0;
            let mut blocking = None;
            for (ci, c) in cons.iter().enumerate() {
                if working.contains(&ci) {
                    continue;
                }
                let ap = dot(&c.a, step);
                if ap < -1e-14 {
                    let t = (c.b - dot(&c.a, &x)) / ap;
                    if t < alpha {
                        alpha = t.max(0.0);
                        blocking = Some(ci);
                    }
                }
            }
            for (xi, si) in x.iter_mut().zip(step) {
                *xi += alpha * si;
            }
            if let Some(ci) = blocking {
                working.push(ci);
            }
        }
    }
    panic!("reference active-set method did not converge");
}
