//! Shared test helpers: a tiny RNG, random QP generation, a KKT checker and
//! a brute-force reference solver for small problems.
#![allow(dead_code)]
// Dense reference linear algebra reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use hqp::solver::dense_qp::DenseQpSolver;

/// SplitMix64 pseudo-random generator (deterministic, dependency free).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15)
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
    /// Approximately standard normal (sum of uniforms).
    pub fn normal(&mut self) -> f64 {
        (0..6).map(|_| self.unit()).sum::<f64>() * std::f64::consts::SQRT_2
            - 3.0 * std::f64::consts::SQRT_2
    }
    /// `10^U(a, b)`.
    pub fn log_uniform(&mut self, a: f64, b: f64) -> f64 {
        10f64.powf(self.range(a, b))
    }
}

/// An owned QP in the solver's layout (the crate's own), with the
/// helpers below.
pub use hqp::solver::dense_qp::OwnedQp as Problem;

/// The tests' helpers on a [`Problem`].
pub trait ProblemExt {
    /// Unconstrained problem with the given H and g.
    fn unconstrained(n: usize, h: Vec<f64>, g: Vec<f64>) -> Self;
    /// Row `i` of C.
    fn row(&self, i: usize) -> Vec<f64>;
    /// `1/2 x^T H x + g^T x` and the magnitude `1/2 |x^T H x| + |g^T x|`.
    fn objective(&self, x: &[f64]) -> (f64, f64);
    /// (value, lower, upper, row norm) of constraint `k` (rows, then box).
    fn constraint(&self, k: usize, x: &[f64]) -> (f64, f64, f64, f64);
}

impl ProblemExt for Problem {
    fn unconstrained(n: usize, h: Vec<f64>, g: Vec<f64>) -> Self {
        Self {
            n,
            m: 0,
            h,
            g,
            c: vec![],
            lo: vec![],
            hi: vec![],
            xlo: vec![f64::NEG_INFINITY; n],
            xhi: vec![f64::INFINITY; n],
        }
    }

    fn row(&self, i: usize) -> Vec<f64> {
        (0..self.n).map(|j| self.c[i + j * self.m]).collect()
    }

    fn objective(&self, x: &[f64]) -> (f64, f64) {
        let hx = mat_vec(&self.h, self.n, self.n, x);
        let quad = 0.5 * dot(x, &hx);
        let lin = dot(&self.g, x);
        (quad + lin, quad.abs() + lin.abs())
    }

    fn constraint(&self, k: usize, x: &[f64]) -> (f64, f64, f64, f64) {
        if k < self.m {
            let r = self.row(k);
            (dot(&r, x), self.lo[k], self.hi[k], norm(&r))
        } else {
            let j = k - self.m;
            (x[j], self.xlo[j], self.xhi[j], 1.0)
        }
    }
}

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

pub fn norm_inf(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// `A x` for a column-major `rows x cols` matrix.
pub fn mat_vec(a: &[f64], rows: usize, cols: usize, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; rows];
    for j in 0..cols {
        for i in 0..rows {
            y[i] += a[i + j * rows] * x[j];
        }
    }
    y
}

/// Parameters of a random problem.
#[derive(Debug, Clone, Copy)]
pub struct Shape {
    pub n: usize,
    pub m: usize,
    pub seed: u64,
}

/// Random strictly convex QP with a known feasible point.
///
/// `H = s_H (M^T M + eps I)` with `s_H = 10^U(-6, 6)`, rows of C with
/// individual scales `10^U(-2, 2)`, a feasible point of scale `10^U(-3, 3)`
/// and bounds of all kinds around it (equality, one-sided with infinities,
/// two-sided, free, some active at the feasible point).
pub fn random_problem(shape: Shape) -> Problem {
    let Shape { n, m, seed } = shape;
    let mut rng = Rng::new(seed);
    let hs = rng.log_uniform(-6.0, 6.0);
    let eps = rng.log_uniform(-3.0, 0.0);
    let mm: Vec<f64> = (0..n * n).map(|_| rng.normal()).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                s += mm[k + i * n] * mm[k + j * n];
            }
            if i == j {
                s += eps * n as f64;
            }
            h[i + j * n] = hs * s;
        }
    }
    // Make H exactly symmetric.
    for i in 0..n {
        for j in 0..i {
            h[j + i * n] = h[i + j * n];
        }
    }
    let xs = rng.log_uniform(-3.0, 3.0);
    let xf: Vec<f64> = (0..n).map(|_| xs * rng.range(-1.0, 1.0)).collect();
    let gs = hs * xs * rng.log_uniform(-1.0, 1.5);
    let g: Vec<f64> = (0..n).map(|_| gs * rng.normal()).collect();

    let mut c = vec![0.0; m * n];
    for i in 0..m {
        let rs = rng.log_uniform(-2.0, 2.0);
        for j in 0..n {
            c[i + j * m] = rs * rng.normal();
        }
    }
    let mut n_eq = 0;
    let max_eq = n.saturating_sub(1);
    let mut lo = vec![0.0; m];
    let mut hi = vec![0.0; m];
    for i in 0..m {
        let row: Vec<f64> = (0..n).map(|j| c[i + j * m]).collect();
        let v = dot(&row, &xf);
        let width = xs * norm(&row);
        let (l, u) = bounds_around(&mut rng, v, width, &mut n_eq, max_eq);
        lo[i] = l;
        hi[i] = u;
    }
    let mut xlo = vec![0.0; n];
    let mut xhi = vec![0.0; n];
    for j in 0..n {
        let (l, u) = bounds_around(&mut rng, xf[j], xs, &mut n_eq, max_eq);
        xlo[j] = l;
        xhi[j] = u;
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

/// Random bounds containing `v`: equality, lower, upper, two-sided or free.
fn bounds_around(rng: &mut Rng, v: f64, width: f64, n_eq: &mut usize, max_eq: usize) -> (f64, f64) {
    let gap = |rng: &mut Rng| {
        if rng.unit() < 0.25 {
            0.0
        } else {
            width * rng.range(0.0, 1.0)
        }
    };
    let kind = rng.unit();
    if kind < 0.1 && *n_eq < max_eq {
        *n_eq += 1;
        (v, v)
    } else if kind < 0.35 {
        (v - gap(rng), f64::INFINITY)
    } else if kind < 0.6 {
        (f64::NEG_INFINITY, v + gap(rng))
    } else if kind < 0.92 {
        (v - gap(rng), v + gap(rng))
    } else {
        (f64::NEG_INFINITY, f64::INFINITY)
    }
}

/// Relative KKT residuals of a solution.
#[derive(Debug, Clone, Copy)]
pub struct Kkt {
    /// max over constraints of violation / (|b| + ||c|| ||x||).
    pub primal: f64,
    /// max over working-set members of |c^T x - b| / (|b| + ||c|| ||x||).
    pub complementarity: f64,
    /// ||H x + g - C^T lambda - mu||_inf / (||g||_inf + ||H x||_inf).
    pub stationarity: f64,
    /// Whether every multiplier has the sign required by its active flag.
    pub signs_ok: bool,
}

/// Computes the KKT residuals of `x` with the solver's multipliers.
pub fn kkt(p: &Problem, x: &[f64], active: &[i8], mult: &[f64]) -> Kkt {
    let (n, m) = (p.n, p.m);
    assert_eq!(active.len(), n + m);
    assert_eq!(mult.len(), n + m);
    let xn = norm(x);
    let mut primal = 0.0f64;
    let mut compl = 0.0f64;
    let mut signs_ok = true;
    for k in 0..n + m {
        let (v, lo, hi, rn) = p.constraint(k, x);
        let rel = |b: f64, viol: f64| {
            let s = b.abs() + rn * xn;
            if s > 0.0 {
                viol / s
            } else {
                viol.abs() * f64::INFINITY
            }
        };
        if v < lo {
            primal = primal.max(rel(lo, lo - v));
        }
        if v > hi {
            primal = primal.max(rel(hi, v - hi));
        }
        let lam = mult[k];
        let eq = lo == hi;
        // Convention for equalities: reported as lower-active when lambda >= 0.
        if eq && active[k] != 0 {
            signs_ok &= (active[k] == -1) == (lam >= 0.0);
        }
        match active[k] {
            -1 => {
                compl = compl.max(rel(lo, (v - lo).abs()));
                signs_ok &= eq || lam >= 0.0;
            }
            1 => {
                compl = compl.max(rel(hi, (v - hi).abs()));
                signs_ok &= eq || lam <= 0.0;
            }
            0 => signs_ok &= lam == 0.0,
            _ => signs_ok = false,
        }
    }
    let hx = mat_vec(&p.h, n, n, x);
    let ctl = {
        let mut y = vec![0.0; n];
        for j in 0..n {
            for i in 0..m {
                y[j] += p.c[i + j * m] * mult[i];
            }
        }
        y
    };
    let res: Vec<f64> = (0..n)
        .map(|j| hx[j] + p.g[j] - ctl[j] - mult[m + j])
        .collect();
    let scale = norm_inf(&p.g) + norm_inf(&hx);
    let stationarity = if scale > 0.0 {
        norm_inf(&res) / scale
    } else {
        norm_inf(&res)
    };
    Kkt {
        primal,
        complementarity: compl,
        stationarity,
        signs_ok,
    }
}

/// LU factorisation with partial pivoting of a square row-major matrix.
struct Lu {
    k: usize,
    lu: Vec<f64>,
    perm: Vec<usize>,
}

impl Lu {
    /// `None` when exactly singular: near-singular systems give points that
    /// the brute force's feasibility check filters (a feasible point can
    /// never beat the optimum).
    fn new(mut a: Vec<f64>, k: usize) -> Option<Self> {
        let mut perm: Vec<usize> = (0..k).collect();
        for col in 0..k {
            let piv =
                (col..k).max_by(|&i, &j| a[i * k + col].abs().total_cmp(&a[j * k + col].abs()))?;
            if a[piv * k + col] == 0.0 {
                return None;
            }
            if piv != col {
                for t in 0..k {
                    a.swap(piv * k + t, col * k + t);
                }
                perm.swap(piv, col);
            }
            for i in col + 1..k {
                let f = a[i * k + col] / a[col * k + col];
                a[i * k + col] = f;
                for t in col + 1..k {
                    a[i * k + t] -= f * a[col * k + t];
                }
            }
        }
        Some(Self { k, lu: a, perm })
    }

    fn solve(&self, b: &[f64]) -> Vec<f64> {
        let k = self.k;
        let mut y: Vec<f64> = self.perm.iter().map(|&p| b[p]).collect();
        for i in 0..k {
            for t in 0..i {
                y[i] -= self.lu[i * k + t] * y[t];
            }
        }
        for i in (0..k).rev() {
            for t in i + 1..k {
                y[i] -= self.lu[i * k + t] * y[t];
            }
            y[i] /= self.lu[i * k + i];
        }
        y
    }
}

/// Solves the square row-major system `a y = b` by Gaussian elimination with
/// partial pivoting and three steps of iterative refinement; `None` when
/// singular or not finite.
pub fn solve_linear(a: Vec<f64>, b: Vec<f64>) -> Option<Vec<f64>> {
    let k = b.len();
    let lu = Lu::new(a.clone(), k)?;
    let mut y = lu.solve(&b);
    for _ in 0..3 {
        let r: Vec<f64> = (0..k)
            .map(|i| b[i] - (0..k).map(|t| a[i * k + t] * y[t]).sum::<f64>())
            .collect();
        let dy = lu.solve(&r);
        y.iter_mut().zip(&dy).for_each(|(v, d)| *v += d);
    }
    y.iter().all(|v| v.is_finite()).then_some(y)
}

/// Brute-force reference: enumerates every active set of at most `n`
/// constraints, solves the equality-constrained
/// KKT system of each, and keeps the best feasible point. Returns
/// `(objective, x)`.
pub fn brute_force(p: &Problem) -> Option<(f64, Vec<f64>)> {
    let total = p.n + p.m;
    let mut choice = vec![0i8; total];
    let mut best: Option<(f64, Vec<f64>)> = None;
    enumerate(p, 0, 0, &mut choice, &mut best);
    best
}

fn enumerate(
    p: &Problem,
    k: usize,
    count: usize,
    choice: &mut [i8],
    best: &mut Option<(f64, Vec<f64>)>,
) {
    if k == choice.len() {
        evaluate(p, choice, best);
        return;
    }
    let zero = vec![0.0; p.n];
    let (_, lo, hi, _) = p.constraint(k, &zero);
    // Equalities may be left out of the active set too (redundant ones must
    // be): feasibility of every row is checked for each candidate anyway.
    let mut options: Vec<i8> = vec![0];
    if lo.is_finite() {
        options.push(-1);
    }
    if hi.is_finite() && lo != hi {
        options.push(1);
    }
    for o in options {
        let c = count + usize::from(o != 0);
        if c > p.n {
            continue;
        }
        choice[k] = o;
        enumerate(p, k + 1, c, choice, best);
    }
    choice[k] = 0;
}

fn evaluate(p: &Problem, choice: &[i8], best: &mut Option<(f64, Vec<f64>)>) {
    let n = p.n;
    let act: Vec<usize> = (0..choice.len()).filter(|&k| choice[k] != 0).collect();
    let q = act.len();
    let dim = n + q;
    // [H  -N; N^T 0] [x; lambda] = [-g; b]
    let mut a = vec![0.0; dim * dim];
    let mut b = vec![0.0; dim];
    for i in 0..n {
        for j in 0..n {
            a[i * dim + j] = p.h[i + j * n];
        }
        b[i] = -p.g[i];
    }
    for (t, &k) in act.iter().enumerate() {
        let row: Vec<f64> = if k < p.m {
            p.row(k)
        } else {
            (0..n)
                .map(|j| if j == k - p.m { 1.0 } else { 0.0 })
                .collect()
        };
        for j in 0..n {
            a[j * dim + n + t] = -row[j];
            a[(n + t) * dim + j] = row[j];
        }
        let zero = vec![0.0; n];
        let (_, lo, hi, _) = p.constraint(k, &zero);
        b[n + t] = if choice[k] < 0 { lo } else { hi };
    }
    let Some(y) = solve_linear(a, b) else { return };
    let x = &y[..n];
    let xn = norm(x);
    for k in 0..n + p.m {
        let (v, lo, hi, rn) = p.constraint(k, x);
        let tol_lo = 1e-12 * (lo.abs() + rn * xn);
        let tol_hi = 1e-12 * (hi.abs() + rn * xn);
        if v < lo - tol_lo || v > hi + tol_hi {
            return;
        }
    }
    let (f, _) = p.objective(x);
    if best.as_ref().is_none_or(|(fb, _)| f < *fb) {
        *best = Some((f, x.to_vec()));
    }
}

/// Solves with a fresh solver and default settings, returning x and info.
pub fn solve_default(p: &Problem) -> (Vec<f64>, hqp::solver::dense_qp::DenseQpInfo, DenseQpSolver) {
    let mut solver = DenseQpSolver::new(p.n, p.m);
    let mut x = vec![0.0; p.n];
    let info = solver
        .solve(&p.qp(), &Default::default(), &mut x)
        .expect("valid problem");
    (x, info, solver)
}
