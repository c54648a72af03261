//! The inner QP of one level and the backend interface.

pub(crate) use super::dense_qp::DenseQp;

/// Outcome of one inner QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpStatus {
    /// Solved to the backend's tolerances.
    Optimal,
    /// Solved to reduced accuracy (Clarabel and OSQP; the dense solver is
    /// exact or fails).
    #[cfg_attr(not(any(feature = "clarabel", feature = "osqp")), allow(dead_code))]
    ReducedAccuracy,
    /// The constraints have no common point.
    Infeasible,
    /// The iteration cap was hit; the iterate is a best effort.
    IterationLimit,
    /// The backend failed numerically.
    NumericalError,
}

/// What a backend reports besides the solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct QpOutcome {
    /// Status.
    pub(crate) status: QpStatus,
    /// Iterations taken.
    pub(crate) iterations: u32,
}

/// A solver for the inner QP of one level.
///
/// The hierarchy calls [`QpBackend::prepare`] once per problem slot at
/// set-up with the slot's largest shape, then [`QpBackend::solve`] every
/// tick with a problem of at most that shape (a level's variables shrink
/// with the nullspace of the levels above it). `solve` writes the solution
/// (or its best effort) into `x`. The dense backend never allocates in
/// `solve`; the others may rebuild a slot, allocating, when its shape
/// changes.
pub(crate) trait QpBackend: std::fmt::Debug + Send {
    /// Sets a slot up for problems of `n` variables and `m` general rows.
    fn prepare(&mut self, slot: usize, n: usize, m: usize);

    /// Solves `qp` in `slot`; `x` has length `qp.n`.
    fn solve(&mut self, slot: usize, qp: &DenseQp<'_>, x: &mut [f64]) -> QpOutcome;

    /// The final working set of the last solve in `slot`, if the backend
    /// keeps one: `m + n` entries, general rows then variables, `-1` at the
    /// lower bound, `+1` at the upper bound, `0` free (the layout of
    /// [`DenseQpSolver::active_rows`](super::dense_qp::DenseQpSolver::active_rows)).
    /// The hierarchy uses it as the next tick's working-set guess (see
    /// [`HqpSettings::active_set_shortcut`](super::HqpSettings::active_set_shortcut));
    /// with `None`, the default, it guesses from the rows at a bound.
    fn working_set(&self, slot: usize) -> Option<&[i8]> {
        let _ = slot;
        None
    }

    /// The multipliers of the last solve in `slot`, if the backend's are
    /// exact (the layout of
    /// [`DenseQpSolver::multipliers`](super::dense_qp::DenseQpSolver::multipliers)):
    /// the hierarchy tries them as the weights that certify rows frozen
    /// (see [`HqpSettings::freeze_blocking_rows`](super::HqpSettings::freeze_blocking_rows)).
    /// Default `None`.
    fn multipliers(&self, slot: usize) -> Option<&[f64]> {
        let _ = slot;
        None
    }

    /// Forgets every slot's warm start, so the next solve does not depend
    /// on the previous ones (default: nothing is kept).
    fn reset_warm_start(&mut self) {}

    /// The QPs recorded since the last call (cargo feature `qp-trace`; the
    /// dense backend records, the others do not).
    #[cfg(feature = "qp-trace")]
    fn take_trace(&mut self) -> Vec<super::dense_qp::TracedQp> {
        Vec::new()
    }
}

/// The dense Goldfarb-Idnani active-set backend (see [`super::dense_qp`]):
/// one allocation-free solver per slot, warm-started from that slot's
/// previous active set when the settings ask for it.
#[derive(Debug)]
pub(crate) struct DenseActiveSetBackend {
    settings: super::dense_qp::DenseQpSettings,
    slots: Vec<Option<super::dense_qp::DenseQpSolver>>,
    /// Every QP solved since the last [`QpBackend::take_trace`].
    #[cfg(feature = "qp-trace")]
    trace: Vec<super::dense_qp::TracedQp>,
}

impl DenseActiveSetBackend {
    /// A backend with the given settings.
    pub(crate) fn new(settings: super::dense_qp::DenseQpSettings) -> Self {
        Self {
            settings,
            slots: Vec::new(),
            #[cfg(feature = "qp-trace")]
            trace: Vec::new(),
        }
    }
}

impl QpBackend for DenseActiveSetBackend {
    #[cfg(feature = "qp-trace")]
    fn take_trace(&mut self) -> Vec<super::dense_qp::TracedQp> {
        std::mem::take(&mut self.trace)
    }

    fn reset_warm_start(&mut self) {
        for solver in self.slots.iter_mut().flatten() {
            solver.reset_warm_start();
        }
    }

    fn prepare(&mut self, slot: usize, n: usize, m: usize) {
        if self.slots.len() <= slot {
            self.slots.resize_with(slot + 1, || None);
        }
        self.slots[slot] = Some(super::dense_qp::DenseQpSolver::new(n, m));
    }

    fn solve(&mut self, slot: usize, qp: &DenseQp<'_>, x: &mut [f64]) -> QpOutcome {
        use super::dense_qp::DenseQpStatus;
        let Some(Some(solver)) = self.slots.get_mut(slot) else {
            return QpOutcome {
                status: QpStatus::NumericalError,
                iterations: 0,
            };
        };
        #[cfg(feature = "qp-trace")]
        self.trace.push(super::dense_qp::TracedQp {
            slot,
            problem: super::dense_qp::OwnedQp::from_qp(qp),
        });
        match solver.solve(qp, &self.settings, x) {
            Ok(info) => QpOutcome {
                status: match info.status {
                    DenseQpStatus::Optimal => QpStatus::Optimal,
                    DenseQpStatus::Infeasible => QpStatus::Infeasible,
                    DenseQpStatus::IterationLimit => QpStatus::IterationLimit,
                },
                iterations: u32::try_from(info.iterations).unwrap_or(u32::MAX),
            },
            Err(_) => QpOutcome {
                status: QpStatus::NumericalError,
                iterations: 0,
            },
        }
    }

    fn working_set(&self, slot: usize) -> Option<&[i8]> {
        self.slots.get(slot)?.as_ref().map(|s| s.active_rows())
    }

    fn multipliers(&self, slot: usize) -> Option<&[f64]> {
        self.slots.get(slot)?.as_ref().map(|s| s.multipliers())
    }
}

#[cfg(all(test, feature = "clarabel"))]
mod tests {
    //! The dense active-set backend and Clarabel solve the same level
    //! problems to the same optimum.
    #![allow(clippy::needless_range_loop)]

    use super::*;
    use crate::solver::ClarabelSettings;
    use crate::solver::clarabel_backend::ClarabelBackend;
    use crate::solver::dense_qp::DenseQpSettings;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, FileFailurePersistence};

    use crate::solver::test_support::OwnedQp as Problem;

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
            // Fixed, as in tests/common/proptest_config.rs: the same result
            // every run.
            rng_seed: proptest::test_runner::RngSeed::Fixed(20261221),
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
            let oracle = ClarabelSettings::default()
                .with_tolerance_gap(1e-12)
                .with_tolerance_feasibility(1e-12)
                .with_max_iterations(200);
            let mut clarabel = ClarabelBackend::new(oracle).unwrap();
            dense.prepare(0, n, m);
            clarabel.prepare(0, n, m);
            let (mut xd, mut xc) = (vec![0.0; n], vec![0.0; n]);
            let od = dense.solve(0, &p.qp(), &mut xd);
            let oc = clarabel.solve(0, &p.qp(), &mut xc);
            if infeasible {
                prop_assert_eq!(od.status, QpStatus::Infeasible);
                prop_assert_eq!(oc.status, QpStatus::Infeasible);
                prop_assert!(xd.iter().all(|v: &f64| v.is_finite()));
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
}
