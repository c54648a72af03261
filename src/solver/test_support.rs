//! Helpers for the solver's unit tests.

// Dense loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use faer::Mat;

use crate::constraints::{
    Constraint, ConstraintContext, ConstraintKind, ConstraintRows, JointBounds,
};
use crate::model::{KinematicState, Model};
use crate::solver::builder::LevelSpec;
use crate::solver::dense_qp::{DenseQp, DenseQpSettings, DenseQpSolver, DenseQpStatus};
use crate::solver::kernels::{dot, zeros_padded};
use crate::solver::nullspace::Nullspace;
use crate::solver::rows::ConstraintStack;
use crate::tasks::TaskError;

/// A plain serial chain of `n` revolute joints (alternating z/y axes, 0.1 m
/// links, limits +-2.5 rad, 2 rad/s).
pub(crate) fn serial_chain(n: usize) -> Model {
    let mut xml = String::from("<robot name=\"chain\"><link name=\"l0\"/>");
    for i in 0..n {
        let axis = if i % 2 == 0 { "0 0 1" } else { "0 1 0" };
        xml += &format!(
            "<link name=\"l{}\"/><joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{}\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"{axis}\"/><limit lower=\"-2.5\" upper=\"2.5\" velocity=\"2\" effort=\"1\"/></joint>",
            i + 1,
            i + 1
        );
    }
    xml += "</robot>";
    Model::from_urdf_str(&xml).expect("serial chain")
}

/// A small deterministic generator (64-bit LCG) for random test problems.
pub(crate) struct Lcg(pub(crate) u64);

impl Lcg {
    /// Uniform in `[lo, hi)`.
    pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// `B B^T + shift I` for the column-major `n x n` matrix `b`: symmetric
/// positive definite for `shift > 0`.
pub(crate) fn gram_plus_shift(b: &[f64], n: usize, shift: f64) -> Vec<f64> {
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let s: f64 = (0..n).map(|k| b[i + k * n] * b[j + k * n]).sum();
            a[i + j * n] = s + if i == j { shift } else { 0.0 };
        }
    }
    a
}

/// Owned storage for a [`DenseQp`], with (below) its objective and the
/// largest violation of its rows at a point (for the tests that compare
/// backends, and the fallback's).
pub(crate) use super::dense_qp::OwnedQp;

#[cfg(any(feature = "clarabel", feature = "osqp"))]
impl OwnedQp {
    /// `1/2 x^T H x + g^T x`.
    pub(crate) fn objective(&self, x: &[f64]) -> f64 {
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

    /// The largest violation of a row or box bound at `x`.
    pub(crate) fn max_violation(&self, x: &[f64]) -> f64 {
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

/// Constant rows `lower <= A qdot <= upper`, hard or soft, general or joint
/// bounds.
#[derive(Debug, Clone)]
pub(crate) struct ConstantRows {
    pub(crate) a: Mat<f64>,
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
    pub(crate) kind: ConstraintKind,
    pub(crate) bounds: Option<JointBounds>,
}

impl ConstantRows {
    /// A box `lower <= qdot <= upper` (`A = I`).
    pub(crate) fn joint_box(
        lower: Vec<f64>,
        upper: Vec<f64>,
        kind: ConstraintKind,
        bounds: JointBounds,
    ) -> Self {
        Self {
            a: Mat::identity(lower.len(), lower.len()),
            lower,
            upper,
            kind,
            bounds: Some(bounds),
        }
    }
}

impl ConstantRows {
    /// `g` hard general rows with entries in [-1, 1] and bounds that
    /// straddle zero, some tightly enough to bind.
    pub(crate) fn random_general(rng: &mut Lcg, g: usize, n: usize) -> Self {
        Self {
            a: Mat::from_fn(g, n, |_, _| rng.range(-1.0, 1.0)),
            lower: (0..g).map(|_| -rng.range(0.01, 1.0)).collect(),
            upper: (0..g).map(|_| rng.range(0.01, 1.0)).collect(),
            kind: ConstraintKind::Hard,
            bounds: None,
        }
    }
}

impl Constraint for ConstantRows {
    fn dim(&self) -> usize {
        self.lower.len()
    }
    fn evaluate(
        &mut self,
        _: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        rows.a.copy_from(self.a.as_ref());
        rows.lower.copy_from_slice(&self.lower);
        rows.upper.copy_from_slice(&self.upper);
        Ok(())
    }
    fn kind(&self) -> ConstraintKind {
        self.kind
    }
    fn joint_bounds(&self) -> Option<JointBounds> {
        self.bounds
    }
    fn name(&self) -> &str {
        "constant rows"
    }
}

/// One level's problem, for the unit tests of the shortcut and the level
/// QP: the constraint stack of one level, the nullspace basis, `M = A Z`
/// and the residual.
pub(crate) struct LevelCase {
    pub(super) n: usize,
    pub(super) stack: ConstraintStack,
    pub(super) basis: Nullspace,
    pub(super) m: Mat<f64>,
    pub(super) rows: usize,
    pub(super) residual: Vec<f64>,
}

/// A level with `constraints` (evaluated, clipped, at `qdot = 0`) and
/// `rows` random task rows, in the nullspace of a random 2-row higher level
/// when `higher`.
pub(crate) fn level_case(
    rng: &mut Lcg,
    n: usize,
    rows: usize,
    higher: bool,
    constraints: Vec<ConstantRows>,
) -> LevelCase {
    let mut level = LevelSpec::default();
    for c in constraints {
        level.constraints.push(Box::new(c));
    }
    let mut levels = vec![level];
    let mut stack = ConstraintStack::new(n, &levels);
    let state = KinematicState::new(Arc::new(serial_chain(n)));
    let previous = vec![0.0; n];
    let context = ConstraintContext {
        state: &state,
        dt: 0.01,
        previous_qdot: &previous,
    };
    let mut failures = [None];
    stack
        .evaluate(&mut levels, &context, &mut failures)
        .expect("shape");
    stack.clip_joint_bounds();
    stack.begin_cascade();
    let mut basis = Nullspace::new(n, n);
    if higher {
        let mut m0 = zeros_padded(2, n);
        for j in 0..n {
            for i in 0..2 {
                m0[(i, j)] = rng.range(-1.0, 1.0);
            }
        }
        basis.shrink(&m0, 2, 1e-9, 1e-12);
    }
    let a = Mat::from_fn(rows, n, |_, _| rng.range(-1.0, 1.0));
    let mut m = zeros_padded(rows, n);
    let az = &a * basis.as_mat();
    m.as_mut()
        .submatrix_mut(0, 0, rows, basis.free())
        .copy_from(az.as_ref());
    let residual = (0..rows).map(|_| rng.range(-3.0, 3.0)).collect();
    LevelCase {
        n,
        stack,
        basis,
        m,
        rows,
        residual,
    }
}

impl LevelCase {
    /// The level QP written out row by row (a joint bound as the row
    /// `e_i^T Z`; no box, no merging) and solved by the dense QP:
    /// `H = scale M^T M + damping I`, `g = scale M^T r`. Returns `z` and
    /// the final working set (row, `+1` lower / `-1` upper).
    pub(crate) fn written_out(&self, scale: f64, damping: f64) -> (Vec<f64>, Vec<(usize, f64)>) {
        let nz = self.basis.free();
        let g_rows = self.stack.len();
        let mut h = vec![0.0; nz * nz];
        let mut grad = vec![0.0; nz];
        for j in 0..nz {
            let mj = &self.m.col_as_slice(j)[..self.rows];
            for i in 0..nz {
                h[i + j * nz] = scale * dot(&self.m.col_as_slice(i)[..self.rows], mj);
            }
            h[j + j * nz] += damping;
            grad[j] = scale * dot(mj, &self.residual);
        }
        let mut c = vec![0.0; g_rows * nz];
        for j in 0..nz {
            for r in 0..g_rows {
                c[r + j * g_rows] = self.stack.row_times(r, self.basis.column(j));
            }
        }
        let (inf, ninf) = (vec![f64::INFINITY; nz], vec![f64::NEG_INFINITY; nz]);
        let qp = DenseQp {
            n: nz,
            m: g_rows,
            h: &h,
            g: &grad,
            c: &c,
            lo: &self.stack.lo,
            hi: &self.stack.hi,
            xlo: &ninf,
            xhi: &inf,
        };
        let mut solver = DenseQpSolver::new(nz, g_rows);
        let mut z = vec![0.0; nz];
        let info = solver
            .solve(&qp, &DenseQpSettings::default(), &mut z)
            .expect("valid QP");
        assert_eq!(info.status, DenseQpStatus::Optimal);
        let set = solver.active_rows()[..g_rows]
            .iter()
            .enumerate()
            .filter(|(_, a)| **a != 0)
            .map(|(r, a)| (r, if *a < 0 { 1.0 } else { -1.0 }))
            .collect();
        (z, set)
    }
}
