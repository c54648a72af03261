// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! The active-set shortcut: a level's QP solved from a guessed working set
//! by its KKT conditions, without the QP backend.
//!
//! The level's QP (hard mode) is strictly convex, so a point that satisfies
//! its KKT conditions is its optimum. Two working sets are tried: the
//! level's set of the previous tick and the empty one (the unconstrained
//! minimiser). For a working set, the equality-constrained minimiser and its
//! multipliers come from the level's small factorisation; they are accepted
//! when every multiplier has the right sign, the set's rows sit at their
//! bounds to rounding ([`WORKING_ROW_TOL`]) and every other row holds
//! (inherited rows no worse than they are) to the dense QP's feasibility
//! tolerance, as the QP itself would accept it.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

use super::kernels::{axpy, cholesky, cholesky_solve, dot, norm2};
use super::nullspace::Nullspace;
use super::rows::ConstraintStack;

/// A Cholesky pivot must exceed this times its diagonal entry.
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;

/// From this many multiply-adds on, the level's Gram matrix is formed by
/// faer's vectorised matmul (whole-body levels); below it, by the scalar
/// loops, whose call costs less (arm-sized levels, unchanged to the bit).
const GEMM_MIN_FLOPS: usize = 4096;

/// How far (relative to the bound and `||C_r|| ||step||`) a row of the
/// guessed working set may miss its bound in the shortcut's solution before
/// the level is handed to the QP. The set's rows are solved as equalities,
/// so they meet their bounds to rounding; a larger miss means the solve was
/// inaccurate.
const WORKING_ROW_TOL: f64 = 1e-12;

/// A level's problem as the shortcut sees it: `M = A_k Z` (first `rows`
/// rows, `free` columns), the residual `r = A_k qdot_{k-1} - b_k`, and the
/// damping `mu` in the scaled units of the level.
#[derive(Debug, Clone, Copy)]
pub(super) struct LevelProblem<'a> {
    pub(super) level: usize,
    pub(super) m: &'a Mat<f64>,
    pub(super) rows: usize,
    pub(super) residual: &'a [f64],
    pub(super) mu: f64,
}

impl<'a> LevelProblem<'a> {
    /// Level `level`'s problem.
    pub(super) fn new(
        level: usize,
        m: &'a Mat<f64>,
        rows: usize,
        residual: &'a [f64],
        mu: f64,
    ) -> Self {
        Self {
            level,
            m,
            rows,
            residual,
            mu,
        }
    }
}

/// The shortcut's workspace and the per-level working-set guesses.
#[derive(Debug)]
pub(super) struct Shortcut {
    /// Factor of the level's small Gram matrix (see [`Self::factor`]), a
    /// right-hand side for it.
    gram: Vec<f64>,
    gram_rhs: Vec<f64>,
    /// The level's unconstrained minimiser `z_u`, and the candidate `z`.
    z_u: Vec<f64>,
    z: Vec<f64>,
    /// Working-set check: normals `c_i` (`free` each), `U = H^{-1} C^T`,
    /// `S = C U` and the right-hand side / multipliers, the targets and the
    /// refinement residual.
    kkt_c: Vec<f64>,
    kkt_u: Vec<f64>,
    kkt_s: Vec<f64>,
    kkt_rhs: Vec<f64>,
    kkt_t: Vec<f64>,
    kkt_e: Vec<f64>,
    /// Relative feasibility tolerance for rows outside the working set.
    feasibility_tolerance: f64,
    /// Per level: the rows at a bound in its last solution, with their side
    /// (`+1` lower, `-1` upper): the working set tried first next tick (at
    /// most `n` rows).
    pub(super) guesses: Vec<Vec<(usize, f64)>>,
}

impl Shortcut {
    /// Storage for `n` joints, levels of at most `max_rows` task rows.
    pub(super) fn new(
        n: usize,
        max_rows: usize,
        levels: usize,
        feasibility_tolerance: f64,
    ) -> Self {
        let g = max_rows.max(n);
        Self {
            gram: vec![0.0; g * g],
            gram_rhs: vec![0.0; g],
            z_u: vec![0.0; n],
            z: vec![0.0; n],
            kkt_c: vec![0.0; n * n],
            kkt_u: vec![0.0; n * n],
            kkt_s: vec![0.0; n * n],
            kkt_rhs: vec![0.0; n],
            kkt_t: vec![0.0; n],
            kkt_e: vec![0.0; n],
            feasibility_tolerance,
            guesses: (0..levels).map(|_| Vec::with_capacity(n)).collect(),
        }
    }

    /// Tries to solve the level without the QP backend: last tick's working
    /// set first (a level that pressed against a row usually still does),
    /// then the empty one. On success the step `Z z` is in `step`, and the
    /// set that passed is the next tick's guess.
    pub(super) fn solve(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> bool {
        if !self.factor(p, basis.free()) {
            return false;
        }
        let w = self.guesses[p.level].len();
        if w > 0 && self.check(p, w, stack, basis, step) == SetCheck::Accepted {
            return true;
        }
        if self.check(p, 0, stack, basis, step) == SetCheck::Accepted {
            self.guesses[p.level].clear();
            return true;
        }
        false
    }

    /// Factorises the level's Hessian `H = M^T M + mu I` in the smaller of
    /// its two forms, and computes the unconstrained minimiser
    /// `z_u = -H^{-1} M^T r`:
    /// * `rows <= free`: `G = M M^T + mu I` (`rows x rows`), and
    ///   `z_u = -M^T G^{-1} r`;
    /// * otherwise `G = H` itself (`free x free`).
    fn factor(&mut self, p: &LevelProblem<'_>, nz: usize) -> bool {
        let rows = p.rows;
        let mu = p.mu;
        let res = &p.residual[..rows];
        let z = &mut self.z_u[..nz];
        if rows <= nz {
            let g = &mut self.gram[..rows * rows];
            if rows * rows * nz >= GEMM_MIN_FLOPS {
                gram_product(g, p.m.as_ref().submatrix(0, 0, rows, nz));
            } else {
                // Lower triangle of G, column b += M_bj M[b.., j].
                g.fill(0.0);
                for j in 0..nz {
                    let col = &p.m.col_as_slice(j)[..rows];
                    for b in 0..rows {
                        if col[b] != 0.0 {
                            axpy(col[b], &col[b..], &mut g[b + b * rows..(b + 1) * rows]);
                        }
                    }
                }
            }
            for a in 0..rows {
                g[a + a * rows] += mu;
            }
            if cholesky(g, rows, PIVOT_TOL).is_err() {
                return false;
            }
            let y = &mut self.gram_rhs[..rows];
            for (y, r) in y.iter_mut().zip(res) {
                *y = -r;
            }
            cholesky_solve(g, rows, y);
            for (j, zj) in z.iter_mut().enumerate() {
                *zj = dot(&p.m.col_as_slice(j)[..rows], y);
            }
        } else {
            let g = &mut self.gram[..nz * nz];
            let gemm = nz * nz * rows >= GEMM_MIN_FLOPS;
            if gemm {
                gram_product(g, p.m.as_ref().submatrix(0, 0, rows, nz).transpose());
            }
            for b in 0..nz {
                let cb = &p.m.col_as_slice(b)[..rows];
                if !gemm {
                    for a in b..nz {
                        g[a + b * nz] = dot(&p.m.col_as_slice(a)[..rows], cb);
                    }
                }
                g[b + b * nz] += mu;
                z[b] = -dot(cb, res);
            }
            if cholesky(g, nz, PIVOT_TOL).is_err() {
                return false;
            }
            cholesky_solve(g, nz, z);
        }
        true
    }

    /// The minimiser of the level's QP with the first `w` rows of its
    /// working set held at their bounds, in `z`, and the multipliers (times
    /// the side) in `kkt_rhs[..w]`. With the normals `c_i = Z^T C_i^T` of
    /// the set, `U = H^{-1} [c_i]` and `S = [c_i]^T U`, the minimiser is
    /// `z = z_u + U nu` with `S nu = t - [c_i]^T z_u` (`t` the targets
    /// relative to the current row values); `nu_i` is the multiplier times
    /// the side (`+1` lower, `-1` upper, `0` equality). `false` when the set
    /// cannot be solved (singular, an unbounded target, a soft row of the
    /// level). Needs [`Self::factor`] first.
    fn solve_set(
        &mut self,
        p: &LevelProblem<'_>,
        w: usize,
        stack: &ConstraintStack,
        basis: &Nullspace,
    ) -> bool {
        let k = p.level;
        let nz = basis.free();
        let guess = &self.guesses[k];
        for i in 0..w {
            let (r, side) = guess[i];
            let (lo, hi) = stack.level_bounds(k, r);
            let target = if side > 0.0 || lo == hi { lo } else { hi };
            if !target.is_finite() || (stack.info[r].level == k && stack.info[r].soft.is_some()) {
                return false;
            }
            self.kkt_t[i] = target - stack.val[r];
            self.kkt_rhs[i] = self.kkt_t[i];
        }
        // Normals in the level's coordinates, and the right-hand side.
        for i in 0..w {
            let r = guess[i].0;
            let c = &mut self.kkt_c[i * nz..(i + 1) * nz];
            for (col, cc) in c.iter_mut().enumerate() {
                *cc = stack.row_times(r, basis.column(col));
            }
            self.kkt_rhs[i] -= dot(c, &self.z_u[..nz]);
        }
        // U = H^{-1} C_W^T, S = C_W U (lower triangle), nu = S^{-1} rhs.
        self.kkt_u[..w * nz].copy_from_slice(&self.kkt_c[..w * nz]);
        for i in 0..w {
            h_inverse(
                p.m,
                &self.gram,
                p.mu,
                p.rows,
                &mut self.gram_rhs,
                &mut self.kkt_u[i * nz..(i + 1) * nz],
            );
        }
        let s = &mut self.kkt_s[..w * w];
        for b in 0..w {
            for a in b..w {
                s[a + b * w] = dot(
                    &self.kkt_c[a * nz..(a + 1) * nz],
                    &self.kkt_u[b * nz..(b + 1) * nz],
                );
            }
        }
        if cholesky(s, w, PIVOT_TOL).is_err() {
            return false;
        }
        let nu = &mut self.kkt_rhs[..w];
        cholesky_solve(s, w, nu);
        let x = &mut self.z[..nz];
        x.copy_from_slice(&self.z_u[..nz]);
        for (i, &nui) in nu.iter().enumerate() {
            axpy(nui, &self.kkt_u[i * nz..(i + 1) * nz], x);
        }
        if w > 0 {
            // One step of iterative refinement on the working rows: with
            // `mu` small, `U` is large along the nullspace of `M`, and the
            // first solve meets the targets only to about `eps / mu`.
            let e = &mut self.kkt_e[..w];
            for (i, ei) in e.iter_mut().enumerate() {
                *ei = self.kkt_t[i] - dot(&self.kkt_c[i * nz..(i + 1) * nz], x);
            }
            cholesky_solve(s, w, e);
            for (i, &ei) in e.iter().enumerate() {
                nu[i] += ei;
                axpy(ei, &self.kkt_u[i * nz..(i + 1) * nz], x);
            }
        }
        true
    }

    /// Checks the first `w` rows of the level's guessed working set (each
    /// held at the bound of its side) by the KKT conditions (see
    /// [`Self::solve_set`]): multipliers of the right sign, the set's rows at
    /// their bounds, every other row held.
    fn check(
        &mut self,
        p: &LevelProblem<'_>,
        w: usize,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> SetCheck {
        let k = p.level;
        if !self.solve_set(p, w, stack, basis) {
            return SetCheck::Refused;
        }
        let guess = &self.guesses[k];
        let nu = &self.kkt_rhs[..w];
        // An equality's multiplier may have either sign.
        let wrong_sign = |i: usize| {
            let lambda = guess[i].1 * nu[i];
            lambda.is_nan() || (lambda < 0.0 && !stack.is_equality(k, guess[i].0))
        };
        if let Some(i) = (0..w).find(|&i| wrong_sign(i)) {
            return SetCheck::WrongSign(i);
        }
        // The working rows must sit at their bounds to rounding; every other
        // row must hold to the dense QP's feasibility tolerance (at a
        // degenerate vertex rows outside the set touch their bounds too).
        // Both relative to the row's bound and `||C_r|| ||step||`.
        basis.step_into(&self.z, step);
        let step_norm = norm2(step);
        if !step_norm.is_finite() {
            // (Rows without coefficients would not see it.)
            return SetCheck::Refused;
        }
        let set = &guess[..w];
        for r in 0..stack.active[k] {
            let d = stack.row_times(r, step);
            let (lo, hi) = stack.level_bounds(k, r);
            let v = stack.val[r] + d;
            if v >= lo && v <= hi {
                continue;
            }
            let finite_abs = |b: f64| if b.is_finite() { b.abs() } else { 0.0 };
            let in_set = set.iter().any(|&(s, _)| s == r);
            let tol = if in_set {
                WORKING_ROW_TOL
            } else {
                self.feasibility_tolerance
            };
            let slack = tol * (finite_abs(lo).max(finite_abs(hi)) + stack.c2[r].sqrt() * step_norm);
            if !(v >= lo - slack && v <= hi + slack) {
                return if in_set || v.is_nan() {
                    SetCheck::Refused
                } else {
                    SetCheck::Violated {
                        row: r,
                        lower: v < lo,
                    }
                };
            }
        }
        SetCheck::Accepted
    }

    /// Checks the level's guessed working set alone (no fallback to the
    /// empty set), leaving the step in `step` when it is accepted. For
    /// [`Hqp`](super::Hqp)'s polish of a step that missed a hard row.
    pub(super) fn check_guess(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> SetCheck {
        if !self.factor(p, basis.free()) {
            return SetCheck::Refused;
        }
        let w = self.guesses[p.level].len();
        self.check(p, w, stack, basis, step)
    }
}

/// `G = A A^T` into the column-major `g` (`rows(A)` squared entries), with
/// faer's vectorised kernel: `M M^T` or `M^T M` of a whole-body level.
fn gram_product(g: &mut [f64], a: MatRef<'_, f64>) {
    let k = a.nrows();
    matmul(
        MatMut::from_column_major_slice_mut(g, k, k),
        Accum::Replace,
        a,
        a.transpose(),
        1.0,
        Par::Seq,
    );
}

/// What the KKT check says of a working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum SetCheck {
    /// Its equality-constrained minimiser is the level's optimum.
    Accepted,
    /// Entry `i` of the set has a multiplier of the wrong sign.
    WrongSign(usize),
    /// The minimiser misses row `row` (outside the set), at its lower or
    /// upper bound.
    Violated {
        /// The hierarchy row.
        row: usize,
        /// The lower bound is missed.
        lower: bool,
    },
    /// The set cannot be checked (singular, unbounded target, a soft row
    /// of the level, or a set row missed beyond rounding).
    Refused,
}

/// `v <- H^{-1} v` with the factor `gram` of [`Shortcut::factor`]; in the
/// `rows <= len(v)` form by the Woodbury identity
/// `H^{-1} = (I - M^T G^{-1} M) / mu`.
fn h_inverse(m: &Mat<f64>, gram: &[f64], mu: f64, rows: usize, t: &mut [f64], v: &mut [f64]) {
    let nz = v.len();
    if rows <= nz {
        let t = &mut t[..rows];
        t.fill(0.0);
        for (j, &vj) in v.iter().enumerate() {
            axpy(vj, &m.col_as_slice(j)[..rows], t);
        }
        cholesky_solve(&gram[..rows * rows], rows, t);
        let inv_mu = 1.0 / mu;
        for (j, vj) in v.iter_mut().enumerate() {
            *vj = (*vj - dot(&m.col_as_slice(j)[..rows], t)) * inv_mu;
        }
    } else {
        cholesky_solve(&gram[..nz * nz], nz, v);
    }
}

#[cfg(test)]
mod tests {
    //! The shortcut against the dense QP on random level problems: whenever
    //! it accepts a working set (the empty one, or the QP's own optimal
    //! set), its step is the QP's optimum.

    use super::*;
    use crate::solver::test_support::{ConstantRows, Lcg, LevelCase, level_case};

    /// The damping of the test levels.
    const MU: f64 = 1e-6;

    /// A level problem with `rows` task rows, in the nullspace of a random
    /// higher level when `higher`, and `g` general rows whose bounds
    /// straddle zero, some tightly enough to bind.
    fn case(rng: &mut Lcg, n: usize, rows: usize, g: usize, higher: bool) -> LevelCase {
        let general = ConstantRows::random_general(rng, g, n);
        level_case(rng, n, rows, higher, vec![general])
    }

    #[test]
    fn an_accepted_working_set_gives_the_qp_optimum() {
        let mut rng = Lcg(11);
        let (mut accepted_empty, mut accepted_set) = (0, 0);
        for t in 0..400 {
            let n = [5, 7, 12][t % 3];
            let rows = 1 + t % 4;
            let c = case(&mut rng, n, rows, 1 + t % 6, t % 2 == 1);
            let (z, set) = c.written_out(1.0, MU);
            let mut step_qp = vec![0.0; n];
            c.basis.step_into(&z, &mut step_qp);
            let problem = LevelProblem {
                level: 0,
                m: &c.m,
                rows: c.rows,
                residual: &c.residual,
                mu: MU,
            };
            let mut shortcut = Shortcut::new(c.n, c.rows, 1, 1e-9);
            let norm = norm2(&step_qp);
            for guess in [Vec::new(), set.clone()] {
                shortcut.guesses[0] = guess.clone();
                let mut step = vec![0.0; n];
                if !shortcut.solve(&problem, &c.stack, &c.basis, &mut step) {
                    continue;
                }
                if guess.is_empty() {
                    accepted_empty += 1;
                } else {
                    accepted_set += 1;
                }
                for i in 0..n {
                    assert!(
                        (step[i] - step_qp[i]).abs() <= 1e-8 * (1.0 + norm),
                        "case {t}, guess {guess:?}: joint {i}: {} against the QP's {}",
                        step[i],
                        step_qp[i]
                    );
                }
            }
            // The QP's own optimal working set is always accepted (the
            // random rows are in general position).
            shortcut.guesses[0] = set.clone();
            let mut step = vec![0.0; n];
            assert!(
                set.len() > c.basis.free()
                    || shortcut.solve(&problem, &c.stack, &c.basis, &mut step),
                "case {t}: the QP's working set {set:?} was refused"
            );
        }
        // Both paths were exercised.
        assert!(
            accepted_empty > 50 && accepted_set > 50,
            "{accepted_empty} / {accepted_set}"
        );
    }
}
