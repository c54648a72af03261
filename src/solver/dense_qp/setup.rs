//! Checking a problem and factorising its Hessian, before the main loop.

// Dense linear algebra on column-major slices reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::solver::kernels::{
    BLOCKED_CHOLESKY_MIN_N, axpy, cholesky, cholesky_blocked, dot, first_non_finite, wide_if,
};

impl DenseQpSolver {
    /// Checks capacities, slice lengths, finiteness and bound order.
    pub(super) fn validate(
        &self,
        qp: &DenseQp<'_>,
        settings: &DenseQpSettings,
        x: &[f64],
    ) -> Result<(), DenseQpError> {
        let (n, m) = (qp.n, qp.m);
        if n > self.max_n || m > self.max_m {
            return Err(DenseQpError::CapacityExceeded {
                n,
                m,
                max_n: self.max_n,
                max_m: self.max_m,
            });
        }
        let lengths: [(&'static str, usize, usize); 8] = [
            ("h", n * n, qp.h.len()),
            ("g", n, qp.g.len()),
            ("c", m * n, qp.c.len()),
            ("lo", m, qp.lo.len()),
            ("hi", m, qp.hi.len()),
            ("xlo", n, qp.xlo.len()),
            ("xhi", n, qp.xhi.len()),
            ("x", n, x.len()),
        ];
        for (what, expected, found) in lengths {
            if expected != found {
                return Err(DenseQpError::DimensionMismatch {
                    what,
                    expected,
                    found,
                });
            }
        }
        for (what, data) in [("h", qp.h), ("g", qp.g), ("c", qp.c)] {
            if let Some(index) = first_non_finite(data) {
                return Err(DenseQpError::NonFinite { what, index });
            }
        }
        for (what, data) in [
            ("lo", qp.lo),
            ("hi", qp.hi),
            ("xlo", qp.xlo),
            ("xhi", qp.xhi),
        ] {
            if let Some(index) = data.iter().position(|v| v.is_nan()) {
                return Err(DenseQpError::NanBound { what, index });
            }
        }
        if let Some(index) = (0..m).find(|&i| qp.lo[i] > qp.hi[i]) {
            return Err(DenseQpError::InvertedBounds { what: "row", index });
        }
        if let Some(index) = (0..n).find(|&i| qp.xlo[i] > qp.xhi[i]) {
            return Err(DenseQpError::InvertedBounds { what: "box", index });
        }
        let t = settings.feasibility_tolerance;
        if !(t.is_finite() && t >= 0.0) {
            return Err(DenseQpError::InvalidSettings);
        }
        Ok(())
    }

    /// Cholesky `H = L L^T` (lower triangle of `H`), then the unconstrained
    /// minimiser `x_unc = -L^{-T} L^{-1} g` and the dependency tolerance.
    pub(super) fn factorize(&mut self, qp: &DenseQp<'_>) -> Result<(), DenseQpError> {
        wide_if(
            qp.n >= WIDE_MIN_N,
            #[inline(always)]
            || self.factorize_wide(qp),
        )
    }

    /// [`Self::factorize`], inlined into its vectorised caller.
    #[inline(always)]
    fn factorize_wide(&mut self, qp: &DenseQp<'_>) -> Result<(), DenseQpError> {
        let n = qp.n;
        let l = &mut self.l[..n * n];
        for jc in 0..n {
            l[jc + jc * n..(jc + 1) * n].copy_from_slice(&qp.h[jc + jc * n..(jc + 1) * n]);
        }
        if n >= BLOCKED_CHOLESKY_MIN_N {
            cholesky_blocked(l, n, PIVOT_TOL, &mut self.w, &mut self.factor_stack)
        } else {
            cholesky(l, n, PIVOT_TOL)
        }
        .map_err(|column| DenseQpError::NotPositiveDefinite { column })?;
        let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
        for i in 0..n {
            dmin = dmin.min(l[i + i * n]);
            dmax = dmax.max(l[i + i * n]);
        }
        let kappa = if n > 0 { dmax / dmin } else { 1.0 };
        self.dep_tol = DEPENDENCY_TOL_MIN.max(DEPENDENCY_TOL_FACTOR * f64::EPSILON * kappa);

        // x_unc = -L^{-T} (L^{-1} g)
        let xu = &mut self.x_unc[..n];
        xu.copy_from_slice(qp.g);
        for k in 0..n {
            xu[k] /= l[k + k * n];
            let (head, tail) = xu.split_at_mut(k + 1);
            axpy(-head[k], &l[k + 1 + k * n..(k + 1) * n], tail);
        }
        for i in (0..n).rev() {
            let s = xu[i] - dot(&l[i + 1 + i * n..(i + 1) * n], &xu[i + 1..]);
            xu[i] = s / l[i + i * n];
        }
        for v in xu.iter_mut() {
            *v = -*v;
        }
        Ok(())
    }

    /// `||c_i||_2` for every general row.
    pub(super) fn compute_row_norms(&mut self, qp: &DenseQp<'_>) {
        let (n, m) = (qp.n, qp.m);
        let norms = &mut self.row_norm[..m];
        norms.fill(0.0);
        for jc in 0..n {
            let col = &qp.c[jc * m..(jc + 1) * m];
            for (s, &v) in norms.iter_mut().zip(col) {
                *s += v * v;
            }
        }
        for s in norms.iter_mut() {
            *s = s.sqrt();
        }
    }
}
