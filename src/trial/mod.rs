//! The seed paper's endoscope trial in simulation (feature `trial`, on by
//! default): the scenario file, the rig, the hierarchy and the run loop
//! shared by the `endoscope_tracking` and `bcap_endoscope` examples, the
//! trial's tests and the `hqp` benches.
//!
//! A VS050 holds a 0.3 m endoscope through a trocar; a camera at the tip
//! looks along the shaft. Starting centred on marker M0, the controller
//! visits M1, M2 and M3 (a target counts as reached below
//! `reach_threshold_px`), at 500 Hz, until M3 is reached or `t_max`.
//!
//! The data flow, one file each:
//!
//! - [`Scenario`] (`scenario.rs`): the JSON file ([`SCENARIO`] is the
//!   repository's), read and validated by [`Scenario::load`]; every value
//!   the trial uses is checked there and a bad one is a [`ScenarioError`]
//!   naming its JSON field (e.g. `endoscope.T_flange_tip`).
//! - [`Rig`] (`rig.rs`): the robot model with the endoscope tip and camera
//!   frames attached, and the checks that need the model (`q0`).
//! - [`Trial`] (`run.rs`): the hierarchy of a [`Formulation`], one control
//!   tick ([`Trial::control`], allocation free) and the closed loop
//!   ([`Trial::run`]) through a [`Plant`].
//! - [`Outcome`] (`outcome.rs`): the per-tick trace and its figures.
//! - `cli.rs`: what the examples share on the command line
//!   ([`parse_duration`], [`backend`], [`run_main`] and its exit codes).
//!
//! Frames: positions are in the robot's base frame \[m\]; the tool
//! transforms of the scenario are `flange_from_tip` and
//! `flange_from_camera` (the tip / camera frame in the flange frame);
//! the camera frame is optical (z along the view, x right, y down).
//!
//! ```no_run
//! use hqp::trial::{Formulation, SCENARIO, Scenario, Trial, euler};
//!
//! # fn main() -> Result<(), hqp::trial::TrialError> {
//! let scenario = Scenario::load(SCENARIO)?;
//! let mut trial = Trial::new(scenario, Formulation::Robust, Default::default())?;
//! let outcome = trial.run(None, &mut euler)?;
//! assert!(outcome.completed);
//! # Ok(())
//! # }
//! ```

mod cli;
mod outcome;
mod rig;
mod run;
mod scenario;

pub use cli::{
    ArgError, EXIT_BAD_INPUT, EXIT_RUN_FAILED, backend, parse_duration, parse_wall_duration,
    run_main,
};
pub use outcome::{Outcome, Tick, print_summary, summary_json};
pub use rig::Rig;
pub use run::{Formulation, Plant, PlantError, Trial, euler};
pub use scenario::{
    CameraSpec, Control, DepthBounds, Endoscope, Formulations, GainSpec, Gains, MAX_DT_S,
    MAX_DURATION_S, MAX_FOCAL_PX, MAX_IMAGE_SIZE_PX, MAX_INSERTION_M, MAX_SCENARIO_BYTES,
    MAX_TOOL_OFFSET_M, MAX_WORKSPACE_M, MIN_DT_S, MIN_FOCAL_PX, MIN_IMAGE_SIZE_PX,
    MIN_SHAFT_LENGTH_M, PaperSpec, ROTATION_TOLERANCE, RobustLevel1, RobustLevel3, RobustSpec,
    Scenario, ScenarioError, Trocar,
};

use crate::model::ModelError;
use crate::solver::SolveError;
use crate::tasks::TaskError;

/// The repository's scenario file, `data/paper_trial.json` (an absolute
/// path in the source tree the crate was built from).
pub const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/paper_trial.json");

/// Most control ticks one run may take: a run of `duration / dt` ticks
/// beyond this is refused before it starts ([`TrialError::TooManyTicks`]).
/// The trace keeps about 330 bytes per tick with the paper's 4 markers and
/// at most about 430 with [`MAX_TRACED_MARKERS`], whatever the scenario
/// holds, so the cap bounds it near 0.9 GB; an hour at the trial's 500 Hz
/// (1.8 million ticks) fits.
pub const MAX_TICKS: usize = 2_000_000;

/// Most markers whose pixels the trace records per tick
/// ([`Tick::marker_pixels`], [`Trial::marker_names`]): the first 8 in
/// name order. A scenario may hold more markers (up to what
/// [`MAX_SCENARIO_BYTES`] of JSON hold); they can be targets but are not
/// traced.
pub const MAX_TRACED_MARKERS: usize = 8;

/// Errors of setting up or running a trial.
///
/// [`TrialError::is_bad_input`] tells a bad scenario or run length (the
/// caller's input) from a run that failed. The variants a control tick can
/// return ([`TrialError::Model`], [`TrialError::Task`],
/// [`TrialError::Solve`]) do not
/// allocate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrialError {
    /// The scenario is invalid (a value out of range, a field the model
    /// refuses, an unreadable file).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A run duration outside `[dt, MAX_DURATION_S]`.
    #[error("run duration {duration:?} s is outside [dt = {dt:?}, {max:?}] s")]
    InvalidDuration {
        /// The duration asked for \[s\].
        duration: f64,
        /// The control period \[s\].
        dt: f64,
        /// [`MAX_DURATION_S`] \[s\].
        max: f64,
    },
    /// A run of more than [`MAX_TICKS`] ticks.
    #[error("a run of {duration} s at dt = {dt} s is {ticks} ticks, more than the {max} allowed")]
    TooManyTicks {
        /// The duration asked for \[s\].
        duration: f64,
        /// The control period \[s\].
        dt: f64,
        /// `duration / dt`, rounded.
        ticks: f64,
        /// [`MAX_TICKS`].
        max: usize,
    },
    /// A kinematic update or query failed during the run.
    #[error("kinematics")]
    Model(#[from] ModelError),
    /// A task or constraint refused its parameters, or a projection failed
    /// during the run (e.g. the active marker behind the camera).
    #[error("task")]
    Task(#[from] TaskError),
    /// The hierarchy could not be built or refused a solve.
    #[error("solver")]
    Solve(#[from] SolveError),
    /// The plant (the robot or its simulation) failed at a tick.
    #[error("the plant failed at tick {tick}")]
    Plant {
        /// The tick (0-based).
        tick: usize,
        /// The plant's error.
        #[source]
        source: PlantError,
    },
}

impl TrialError {
    /// True for errors in the caller's input (a bad scenario, run duration
    /// or tick count), false for a run that failed.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            TrialError::Scenario(_)
                | TrialError::InvalidDuration { .. }
                | TrialError::TooManyTicks { .. }
        )
    }
}
