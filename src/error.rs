//! The crate-level error: every module's error in one type, so an
//! application can use `?` on any call of the crate and return
//! `Result<_, hqp::Error>`.

use crate::model::ModelError;
use crate::solver::SolveError;
use crate::tasks::TaskError;

/// Any error of this crate. Each variant wraps one module's error, whose
/// message it shows unchanged; match on the variant to handle one kind.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Loading or querying a robot model ([`crate::model`]).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Building a task or constraint ([`crate::tasks`],
    /// [`crate::constraints`]).
    #[error(transparent)]
    Task(#[from] TaskError),
    /// Building or calling the hierarchy ([`crate::solver`]).
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// The standalone dense QP solver ([`crate::solver::dense_qp`]).
    #[error(transparent)]
    DenseQp(#[from] crate::solver::dense_qp::DenseQpError),
    /// A batch of reach problems ([`crate::batch`], feature `batch`).
    #[cfg(feature = "batch")]
    #[error(transparent)]
    Batch(#[from] crate::batch::BatchError),
    /// A b-CAP call ([`crate::bcap`], feature `bcap`).
    #[cfg(feature = "bcap")]
    #[error(transparent)]
    Bcap(#[from] crate::bcap::BcapError),
    /// A b-CAP slave-mode session ([`crate::bcap::SlaveSession`], feature
    /// `bcap`).
    #[cfg(feature = "bcap")]
    #[error(transparent)]
    Session(#[from] crate::bcap::SessionError),
    /// The endoscope trial: its scenario, its rig, its run
    /// ([`crate::trial`], feature `trial`).
    #[cfg(feature = "trial")]
    #[error(transparent)]
    Trial(#[from] crate::trial::TrialError),
}

/// `Result` with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
