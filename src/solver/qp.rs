//! The inner QP of one level and the backend interface.

pub use super::dense_qp::DenseQp;

/// Outcome of one inner QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to the backend's tolerances.
    Optimal,
    /// Solved to reduced accuracy.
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
pub struct QpOutcome {
    /// Status.
    pub status: QpStatus,
    /// Iterations taken.
    pub iterations: u32,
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
pub trait QpBackend: std::fmt::Debug + Send {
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
}

/// The dense Goldfarb-Idnani active-set backend (see [`super::dense_qp`]):
/// one allocation-free solver per slot, warm-started from that slot's
/// previous active set when the settings ask for it.
#[derive(Debug)]
pub struct DenseActiveSetBackend {
    settings: super::dense_qp::DenseQpSettings,
    slots: Vec<Option<super::dense_qp::DenseQpSolver>>,
}

impl DenseActiveSetBackend {
    /// A backend with the given settings.
    pub fn new(settings: super::dense_qp::DenseQpSettings) -> Self {
        Self {
            settings,
            slots: Vec::new(),
        }
    }
}

impl QpBackend for DenseActiveSetBackend {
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
}
