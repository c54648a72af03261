//! The hierarchy of each formulation, one control tick, and the closed
//! loop.

use std::time::Instant;

use nalgebra::Vector3;

use super::{
    MAX_DURATION_S, MAX_TICKS, MAX_TRACED_MARKERS, Outcome, Rig, Scenario, Tick, TrialError,
};
use crate::constraints::{InsertionDepthConstraint, JointPositionLimit, JointVelocityLimit};
use crate::model::{KinematicState, Model};
use crate::solver::{BackendKind, Hqp, HqpSettings, LevelStatus, TaskHandle};
use crate::tasks::{ImagePointTask, ImageTarget, PostureTask, RcmForm, RcmTask};

/// The seed paper's 2-level HQP or the crate's robust 3-level one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// Level 1 scalar RCM with slack joint limits; level 2 image point; the
    /// final qdot clipped to the velocity limits. Insertion depth free.
    Paper,
    /// Level 1 vector RCM + insertion-depth bounds; level 2 image point;
    /// level 3 posture; joint position (slack) and velocity limits at every
    /// level.
    Robust,
}

impl Formulation {
    /// Its name on the command line and in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Paper => "paper",
            Formulation::Robust => "robust",
        }
    }
}

/// What a [`Plant`] returns when it fails (a lost connection, a refused
/// command): any error, boxed.
pub type PlantError = Box<dyn std::error::Error + Send + Sync>;

/// How the commanded motion reaches the robot: `q` is the configuration
/// at the start of the tick \[rad\], `qdot` the command \[rad/s\], `dt` the
/// period \[s\]; the closure writes the configuration at the next tick into
/// `q`.
pub type Plant<'a> = dyn FnMut(&mut [f64], &[f64], f64) -> Result<(), PlantError> + 'a;

/// Explicit Euler, `q += qdot dt` (perfect kinematics). Never fails.
///
/// # Errors
/// None; the `Result` is the [`Plant`] signature.
pub fn euler(q: &mut [f64], qdot: &[f64], dt: f64) -> Result<(), PlantError> {
    for (qi, vi) in q.iter_mut().zip(qdot) {
        *qi += vi * dt;
    }
    Ok(())
}

/// A trial ready to run.
#[derive(Debug)]
pub struct Trial {
    /// The scenario (validated).
    pub scenario: Scenario,
    /// The robot, endoscope and camera.
    pub rig: Rig,
    /// The hierarchy run.
    pub formulation: Formulation,
    /// The hierarchy.
    pub hqp: Hqp,
    image: TaskHandle<ImagePointTask>,
    velocity_limits: Vec<f64>,
    marker_names: Vec<String>,
    /// Marker positions in `marker_names` order, base frame \[m\].
    markers: Vec<Vector3<f64>>,
    /// Target positions in `scenario.targets` order, base frame \[m\].
    targets: Vec<Vector3<f64>>,
}

impl Trial {
    /// Sets up the rig and the hierarchy of `formulation`. The dense backend
    /// runs with the active-set shortcut (the crate default); Clarabel and
    /// OSQP solve every level's QP, so that comparisons cover every tick.
    ///
    /// # Errors
    /// [`TrialError::Scenario`] for an invalid scenario (see [`Rig::new`]);
    /// [`TrialError::Task`] or [`TrialError::Solve`] if the hierarchy
    /// cannot be built.
    pub fn new(
        scenario: Scenario,
        formulation: Formulation,
        backend: BackendKind,
    ) -> Result<Self, TrialError> {
        let shortcut = matches!(backend, BackendKind::DenseActiveSet(_));
        Self::with_shortcut(scenario, formulation, backend, shortcut)
    }

    /// [`Trial::new`] with [`HqpSettings::active_set_shortcut`] chosen.
    ///
    /// # Errors
    /// As [`Trial::new`].
    pub fn with_shortcut(
        scenario: Scenario,
        formulation: Formulation,
        backend: BackendKind,
        shortcut: bool,
    ) -> Result<Self, TrialError> {
        let rig = Rig::new(&scenario)?;
        let targets = scenario
            .targets
            .iter()
            .map(|n| scenario.marker(n))
            .collect::<Result<Vec<_>, _>>()?;
        let settings = HqpSettings::default()
            .with_damping(scenario.formulations.paper.reg)
            .with_backend(backend)
            .with_active_set_shortcut(shortcut);
        let (hqp, image) = hierarchy(&scenario, &rig, formulation, targets[0], settings)?;
        let velocity_limits = rig.model.velocity_limits();
        // The trace keeps the pixels of the first MAX_TRACED_MARKERS markers
        // only: a scenario of 100 000 markers kept every one every tick
        // and ran out of memory.
        let marker_names: Vec<String> = scenario
            .markers
            .keys()
            .take(MAX_TRACED_MARKERS)
            .cloned()
            .collect();
        let markers = marker_names
            .iter()
            .map(|n| scenario.marker(n))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            scenario,
            rig,
            formulation,
            hqp,
            image,
            velocity_limits,
            marker_names,
            markers,
            targets,
        })
    }

    /// Names of the markers the trace follows, in trace order
    /// ([`Tick::marker_pixels`]): the first [`MAX_TRACED_MARKERS`] of
    /// `Scenario::markers` (in name order).
    pub fn marker_names(&self) -> &[String] {
        &self.marker_names
    }

    /// One control tick at `state` (already updated) towards `target`
    /// (base frame \[m\]): retargets the image task, solves the hierarchy
    /// into `qdot` \[rad/s\] and, for the paper formulation, clips qdot to
    /// the velocity limits. Returns how many levels did not end `Optimal`.
    /// Allocates nothing.
    ///
    /// # Errors
    /// [`TrialError::Task`] (a non-finite target), [`TrialError::Solve`]
    /// (misuse: shapes, non-finite input, a handle of another hierarchy).
    pub fn control(
        &mut self,
        state: &KinematicState,
        target: Vector3<f64>,
        qdot: &mut [f64],
    ) -> Result<usize, TrialError> {
        let image = self.hqp.task_mut(self.image)?;
        image.set_target(ImageTarget::World(target))?;
        let info = self.hqp.solve(state, self.scenario.control.dt, qdot)?;
        let non_optimal = info
            .iter()
            .filter(|l| l.status != LevelStatus::Optimal)
            .count();
        if self.formulation == Formulation::Paper {
            for (v, m) in qdot.iter_mut().zip(&self.velocity_limits) {
                *v = v.clamp(-m, *m);
            }
        }
        Ok(non_optimal)
    }

    /// The number of ticks a run of `duration` \[s\] takes (default: the
    /// scenario's `t_max`): `duration / dt`, rounded.
    ///
    /// # Errors
    /// [`TrialError::InvalidDuration`] outside `[dt, MAX_DURATION_S]`,
    /// [`TrialError::TooManyTicks`] beyond [`MAX_TICKS`].
    pub fn ticks(&self, duration: Option<f64>) -> Result<usize, TrialError> {
        let dt = self.scenario.control.dt;
        let duration = duration.unwrap_or(self.scenario.control.t_max);
        // Written so that NaN is refused too.
        if !(duration >= dt && duration <= MAX_DURATION_S) {
            return Err(TrialError::InvalidDuration {
                duration,
                dt,
                max: MAX_DURATION_S,
            });
        }
        let ticks = (duration / dt).round();
        if ticks > MAX_TICKS as f64 {
            return Err(TrialError::TooManyTicks {
                duration,
                dt,
                ticks,
                max: MAX_TICKS,
            });
        }
        Ok(ticks as usize)
    }

    /// Runs for `duration` \[s\] (default: the scenario's `t_max`), stepping
    /// the robot with `plant`, until the last target is reached or the
    /// time is up. The trace grows as the run goes.
    ///
    /// # Errors
    /// [`TrialError::InvalidDuration`] or [`TrialError::TooManyTicks`]
    /// before the first tick ([`Trial::ticks`]); during the run, a failed
    /// kinematic update, projection or solve, or [`TrialError::Plant`].
    pub fn run(
        &mut self,
        duration: Option<f64>,
        plant: &mut Plant<'_>,
    ) -> Result<Outcome, TrialError> {
        let ticks = self.ticks(duration)?;
        let dt = self.scenario.control.dt;
        let threshold = self.scenario.reach_threshold_px;
        let model = self.rig.model.clone();
        let (lower, upper) = (model.lower_limits(), model.upper_limits());
        let mut state = KinematicState::new(model.clone());
        let mut q = self.scenario.q0.clone();
        let mut qdot = vec![0.0; model.dof()];
        let mut reached: Vec<(String, Option<f64>)> = self
            .scenario
            .targets
            .iter()
            .map(|n| (n.clone(), None))
            .collect();
        let mut active = 0;
        let mut trace = Vec::new();
        let (mut violations, mut non_optimal) = (0, 0);
        let mut completed = false;
        let mut final_pixel_error = f64::NAN;
        let centre = self.rig.camera.principal_point();
        for tick in 0..ticks {
            let t = tick as f64 * dt;
            let start = Instant::now();
            state.update(&q)?;
            let update_us = start.elapsed().as_secs_f64() * 1e6;
            let mut target = self.targets[active];
            let mut projection = self.rig.camera.project(&state, &target)?;
            let mut err = (projection.pixel[0] - centre[0]).hypot(projection.pixel[1] - centre[1]);
            final_pixel_error = err;
            if err < threshold {
                reached[active].1 = Some(t);
                active += 1;
                if active == self.targets.len() {
                    completed = true;
                    break;
                }
                target = self.targets[active];
                projection = self.rig.camera.project(&state, &target)?;
                err = (projection.pixel[0] - centre[0]).hypot(projection.pixel[1] - centre[1]);
                final_pixel_error = err;
            }
            let start = Instant::now();
            non_optimal += self.control(&state, target, &mut qdot)?;
            let solve_us = update_us + start.elapsed().as_secs_f64() * 1e6;
            let g = self.rig.shaft.geometry(&state, &self.rig.trocar)?;
            let marker_pixels = self
                .markers
                .iter()
                .map(|m| self.rig.camera.project(&state, m).ok().map(|p| p.pixel))
                .collect();
            trace.push(Tick {
                t,
                q: six(&q),
                qdot: six(&qdot),
                rcm_error_m: g.rcm_error.norm(),
                pixel_error_px: err,
                insertion_depth_m: g.insertion_depth,
                target: active,
                solve_us,
                shaft: [g.pre.into(), g.post.into()],
                marker_pixels,
            });
            plant(&mut q, &qdot, dt).map_err(|source| TrialError::Plant { tick, source })?;
            if q.iter()
                .zip(lower.iter().zip(&upper))
                .any(|(v, (lo, hi))| v < lo || v > hi)
            {
                violations += 1;
            }
        }
        let duration_s = trace.last().map_or(0.0, |t: &Tick| t.t + dt);
        Ok(Outcome {
            formulation: self.formulation,
            completed,
            reached,
            duration_s,
            trace,
            joint_limit_violations: violations,
            non_optimal_levels: non_optimal,
            final_pixel_error_px: final_pixel_error,
        })
    }
}

/// The first six entries (the rig has six joints: [`Rig::new`] checks).
fn six(v: &[f64]) -> [f64; 6] {
    std::array::from_fn(|i| v[i])
}

/// The hierarchy of `formulation`, built with `settings`, with the image
/// task aimed at `first_target` (base frame \[m\]). The only place the
/// trial constructs tasks and constraints.
fn hierarchy(
    scenario: &Scenario,
    rig: &Rig,
    formulation: Formulation,
    first_target: Vector3<f64>,
    settings: HqpSettings,
) -> Result<(Hqp, TaskHandle<ImagePointTask>), TrialError> {
    let model: &Model = &rig.model;
    let image_task = ImagePointTask::new(rig.camera, ImageTarget::World(first_target))?
        .with_gain(scenario.gains.visual)?;
    let mut b = Hqp::builder(model);
    let image = match formulation {
        Formulation::Paper => {
            let rcm = RcmTask::new(rig.shaft, rig.trocar, RcmForm::Scalar)?;
            b.task(0, rcm.with_gain(scenario.gains.rcm)?);
            b.constraint(0, JointPositionLimit::from_model(model).soft(1.0)?);
            b.task(1, image_task)
        }
        Formulation::Robust => {
            let rcm =
                RcmTask::new(rig.shaft, rig.trocar, RcmForm::Orthogonal)?.with_step_correction();
            b.task(0, rcm.with_gain(scenario.gains.rcm)?);
            let bounds = scenario.depth_bounds()?;
            b.constraint(
                0,
                InsertionDepthConstraint::new(rig.shaft, rig.trocar, bounds.min_m, bounds.max_m)?,
            );
            b.constraint(0, JointPositionLimit::from_model(model).soft(1.0)?);
            b.constraint(0, JointVelocityLimit::from_model(model)?);
            let image = b.task(1, image_task);
            b.task(
                2,
                PostureTask::new(&scenario.q0)?.with_gain(scenario.posture_gain())?,
            );
            image
        }
    };
    Ok((b.build(settings)?, image))
}
