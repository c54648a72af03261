//! Helpers for the solver's unit tests.

// Dense loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

use faer::Mat;

use crate::constraints::{
    Constraint, ConstraintContext, ConstraintKind, ConstraintRows, JointBounds,
};
use crate::model::Model;
use crate::solver::dense_qp::DenseQp;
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

/// Owned storage for a [`DenseQp`], with its objective and the largest
/// violation of its rows at a point.
#[derive(Debug, Clone)]
pub(crate) struct OwnedQp {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) h: Vec<f64>,
    pub(crate) g: Vec<f64>,
    pub(crate) c: Vec<f64>,
    pub(crate) lo: Vec<f64>,
    pub(crate) hi: Vec<f64>,
    pub(crate) xlo: Vec<f64>,
    pub(crate) xhi: Vec<f64>,
}

impl OwnedQp {
    pub(crate) fn qp(&self) -> DenseQp<'_> {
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
