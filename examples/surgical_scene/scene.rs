//! The two-arm laparoscopic scene: building it, one tick of it, and a
//! closed-loop run with its figures. Shared by the example's `main`, the
//! closed-loop test (`tests/surgical_scene.rs`) and the bench.
//!
//! Frames: `world` of `data/dual_vs050_cell.urdf` (x towards the patient, z
//! up, y to arm A's side). Units: m, rad, s; pixels where it says \[px\].

use std::error::Error;
use std::sync::Arc;
use std::time::Instant;

use hqp::constraints::{
    DistanceConstraint, InsertionDepthConstraint, JointPositionLimit, JointVelocityLimit,
    KeepInViewConstraint,
};
use hqp::geometry::{Shape, ShapePair};
use hqp::model::{FrameId, KinematicState, Model};
use hqp::nalgebra::{Isometry3, Vector3};
use hqp::solver::{Hqp, HqpSettings, LevelStatus, TaskHandle};
use hqp::tasks::{
    FramePoint, FramePositionTask, ImagePointTask, ImageTarget, InsertionDepthTask, PinholeCamera,
    RcmForm, RcmTask, Shaft,
};

/// Control period \[s\] (500 Hz, the seed paper's rate).
pub const DT: f64 = 0.002;
/// Tool length from flange to tip, both tools \[m\] (the trial's endoscope).
pub const TOOL_LENGTH: f64 = 0.30;
/// Endoscope radius (a 10 mm scope) \[m\].
pub const SCOPE_RADIUS: f64 = 0.005;
/// Instrument radius (a 5 mm instrument) \[m\].
pub const INSTRUMENT_RADIUS: f64 = 0.0025;
/// Safe distance between the two shafts' surfaces \[m\].
pub const SHAFT_SAFE: f64 = 0.010;
/// Safe distance from the lens (the scope's tip, a 5 mm sphere) to the
/// tissue plane \[m\].
pub const LENS_SAFE: f64 = 0.005;
/// The instrument tip (a 2.5 mm sphere) stays above the tissue by this
/// \[m\].
pub const TIP_SAFE: f64 = 0.0005;
/// Tissue plane height in `world` \[m\] (the seed trial's tissue plane).
pub const TISSUE_Z: f64 = 0.176;
/// Keep-in-view margin \[px\].
pub const VIEW_MARGIN: f64 = 100.0;
/// Figure-eight period \[s\].
pub const PERIOD: f64 = 8.0;
/// Figure-eight centre: this far from the cell's target up the scope's
/// line of sight \[m\].
pub const PATH_CENTRE: f64 = 0.020;
/// Figure-eight half-length along the scope's line of sight, and the lobes'
/// half-width across it \[m\].
pub const AMPLITUDE: [f64; 2] = [0.024, 0.030];
/// Weight of the image task next to the path task in level 2: pixels in
/// metres at the working depth, `(Z / f)^2` with `Z = 0.05 m` and
/// `f = 1100 px`. Without it the level would mix pixels (~1e4 px/rad) and
/// metres (~0.3 m/rad) in one least-squares problem, and the level's
/// damping, which scales with its Jacobian's norm, would freeze the
/// instrument.
pub const PIXEL_WEIGHT: f64 = (0.05 / 1100.0) * (0.05 / 1100.0);
/// The scope's working insertion depth (its tip past trocar A) \[m\].
pub const SCOPE_DEPTH: f64 = 0.050;
/// Settling time before the run (instrument to the path's start, camera
/// onto it) \[s\].
pub const SETTLE: f64 = 3.0;

/// Arm A's 60-degree set-up from `data/README.md` \[rad\]; arm B mirrors
/// it (joints 1, 4 and 6 negated).
const Q_SETUP_A: [f64; 6] = [
    0.20436173177053826,
    0.47235000184547904,
    1.4291853884228227,
    -0.6505366740377488,
    0.6331215482845645,
    -0.6265612943224668,
];

/// What to switch on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneOptions {
    /// The distance constraints (shaft-shaft, lens-tissue, tip-tissue);
    /// off for the negative control.
    pub distance: bool,
    /// The keep-in-view rows.
    pub keep_in_view: bool,
    /// The RCM tasks' step correction.
    pub step_correction: bool,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            distance: true,
            keep_in_view: true,
            step_correction: true,
        }
    }
}

/// The frames and points the scene is measured on.
#[derive(Debug, Clone, Copy)]
pub struct Frames {
    /// Arm A's flange (endoscope base).
    pub a_flange: FrameId,
    /// The endoscope tip = the camera's optical frame (z along the shaft).
    pub a_tip: FrameId,
    /// Arm B's flange (instrument base).
    pub b_flange: FrameId,
    /// The instrument tip.
    pub b_tip: FrameId,
    /// Trocar A \[m\], world.
    pub trocar_a: Vector3<f64>,
    /// Trocar B \[m\], world.
    pub trocar_b: Vector3<f64>,
    /// The cell's nominal target, where the shaft axes meet \[m\], world.
    pub target: Vector3<f64>,
}

/// The cell: its model with the two tools, the scene's frames, and the
/// set-up configuration \[rad\].
pub type Cell = (Arc<Model>, Frames, Vec<f64>);

/// The cell model with its two tools and the frames of the scene.
pub fn cell() -> Result<Cell, Box<dyn Error>> {
    let mut model = Model::from_urdf_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/dual_vs050_cell.urdf"
    ))?;
    let tool = Isometry3::translation(0.0, 0.0, TOOL_LENGTH);
    let (a_flange, b_flange) = (model.frame_id("a_flange")?, model.frame_id("b_flange")?);
    let a_tip = model.attach_frame("a_tip", a_flange, tool)?;
    let b_tip = model.attach_frame("b_tip", b_flange, tool)?;
    let model = Arc::new(model);
    let mut q = model.neutral();
    for (k, value) in Q_SETUP_A.iter().enumerate() {
        let mirror = if matches!(k, 0 | 3 | 5) { -1.0 } else { 1.0 };
        q[model.joint(&format!("a_joint_{}", k + 1))?.q_range().start] = *value;
        q[model.joint(&format!("b_joint_{}", k + 1))?.q_range().start] = mirror * value;
    }
    let mut state = KinematicState::new(model.clone());
    state.update(&q)?;
    let at = |name: &str| -> Result<Vector3<f64>, Box<dyn Error>> {
        Ok(state.frame_pose(model.frame_id(name)?)?.translation.vector)
    };
    let frames = Frames {
        a_flange,
        a_tip,
        b_flange,
        b_tip,
        trocar_a: at("trocar_a")?,
        trocar_b: at("trocar_b")?,
        target: at("target")?,
    };
    Ok((model, frames, q))
}

/// The scope's camera: the trial's intrinsics (Ximea MQ022CG-CM, 2048 x
/// 1088 px, f = 1100 px) on the scope tip's optical frame.
pub fn camera(frames: &Frames) -> Result<PinholeCamera, Box<dyn Error>> {
    Ok(PinholeCamera::new(
        frames.a_tip,
        1100.0,
        1100.0,
        1024.0,
        544.0,
        2048.0,
        1088.0,
    )?)
}

/// The instrument tip's path \[m\], world: a figure-eight (lemniscate of
/// Gerono) `c + A0 sin(w t) e1 + A1 sin(2 w t) / 2 e2` with `e1` up the
/// scope's line of sight at the set-up (from the target towards trocar A)
/// and `e2` horizontal across it, centred `PATH_CENTRE` up that line from
/// the target. Its far lobe brings the tip (on the camera's axis, so
/// centring asks the camera for nothing) to 6 mm from the lens's axis:
/// without the distance constraints the instrument runs into the scope.
pub fn path(frames: &Frames, t: f64) -> Vector3<f64> {
    let w = 2.0 * std::f64::consts::PI / PERIOD;
    let (e1, e2) = path_axes(frames);
    frames.target
        + e1 * (PATH_CENTRE + AMPLITUDE[0] * (w * t).sin())
        + e2 * (AMPLITUDE[1] * 0.5 * (2.0 * w * t).sin())
}

/// The figure-eight's axes: `e1` from the target towards trocar A (the
/// scope's line of sight at the set-up, reversed), `e2` horizontal and
/// orthogonal to it.
pub fn path_axes(frames: &Frames) -> (Vector3<f64>, Vector3<f64>) {
    let e1 = (frames.trocar_a - frames.target).normalize();
    let e2 = Vector3::z().cross(&e1).normalize();
    (e1, e2)
}

/// The shapes the scene keeps apart (also measured when the constraints
/// are off).
#[derive(Debug, Clone)]
pub struct Shapes {
    /// The endoscope shaft, flange to tip.
    pub scope: Shape,
    /// The instrument shaft, flange to tip.
    pub instrument: Shape,
    /// The lens: a sphere of the scope's radius at its tip.
    pub lens: Shape,
    /// The instrument tip: a sphere of its radius.
    pub tip: Shape,
    /// The tissue: the half-space above `z = TISSUE_Z`.
    pub tissue: Shape,
}

fn shapes(model: &Model, frames: &Frames) -> Result<Shapes, Box<dyn Error>> {
    let world = model.frame_id("world")?;
    Ok(Shapes {
        scope: Shape::capsule(
            FramePoint::origin(frames.a_flange),
            FramePoint::origin(frames.a_tip),
            SCOPE_RADIUS,
        )?,
        instrument: Shape::capsule(
            FramePoint::origin(frames.b_flange),
            FramePoint::origin(frames.b_tip),
            INSTRUMENT_RADIUS,
        )?,
        lens: Shape::sphere(FramePoint::origin(frames.a_tip), SCOPE_RADIUS)?,
        tip: Shape::sphere(FramePoint::origin(frames.b_tip), INSTRUMENT_RADIUS)?,
        tissue: Shape::plane(world, Vector3::new(0.0, 0.0, TISSUE_Z), Vector3::z())?,
    })
}

/// One tick's figures.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Time \[s\].
    pub t: f64,
    /// RCM error of arm A (scope) and arm B (instrument) \[m\].
    pub rcm: [f64; 2],
    /// Insertion depth of the scope and the instrument \[m\].
    pub depth: [f64; 2],
    /// Shaft-to-shaft surface distance \[m\].
    pub shafts: f64,
    /// Lens surface to tissue \[m\].
    pub lens: f64,
    /// Instrument tip surface to tissue \[m\].
    pub tip: f64,
    /// The instrument tip's pixel \[px\] (NaN when behind the camera).
    pub pixel: [f64; 2],
    /// The tip inside the image by at least the margin.
    pub in_view: bool,
    /// Distance of the tip's pixel from the image centre \[px\].
    pub centring: f64,
    /// Instrument tip from its path point \[m\].
    pub path_error: f64,
    /// Kinematics update plus solve \[s\].
    pub solve_time: f64,
    /// Every level Optimal (or ReducedAccuracy).
    pub optimal: bool,
}

/// The scene, ready to tick.
pub struct Scene {
    /// The cell with its tools.
    pub model: Arc<Model>,
    /// Its frames.
    pub frames: Frames,
    /// The hierarchy.
    pub hqp: Hqp,
    /// The kinematic state of this tick.
    pub state: KinematicState,
    /// The configuration \[rad\].
    pub q: Vec<f64>,
    qdot: Vec<f64>,
    next: Vec<f64>,
    image: TaskHandle<ImagePointTask>,
    follow: TaskHandle<FramePositionTask>,
    rcm: [RcmTask; 2],
    camera: PinholeCamera,
    measure: [ShapePair; 3],
    probe: KinematicState,
    /// The time of the next tick \[s\].
    pub t: f64,
    optimal: bool,
    solve_time: f64,
}

impl Scene {
    /// Builds the scene and settles it: the instrument moves to the path's
    /// start and the camera centres it (`SETTLE` s with the same
    /// hierarchy), then the clock starts at 0.
    pub fn new(options: SceneOptions) -> Result<Scene, Box<dyn Error>> {
        let (model, frames, q) = cell()?;
        let camera = camera(&frames)?;
        let s = shapes(&model, &frames)?;
        let scope_shaft = Shaft::new(
            FramePoint::origin(frames.a_flange),
            FramePoint::origin(frames.a_tip),
        );
        let instrument_shaft = Shaft::new(
            FramePoint::origin(frames.b_flange),
            FramePoint::origin(frames.b_tip),
        );
        let rcm_task = |shaft: Shaft, trocar: Vector3<f64>| -> Result<RcmTask, Box<dyn Error>> {
            let task = RcmTask::new(shaft, trocar, RcmForm::Orthogonal)?.with_gain(100.0)?;
            Ok(if options.step_correction {
                task.with_step_correction()
            } else {
                task
            })
        };
        let mut state = KinematicState::new(model.clone());
        state.update(&q)?;
        let tip_now = state.frame_pose(frames.b_tip)?.translation.vector;

        let mut b = Hqp::builder(&model);
        // Level 1: both RCMs, both depths, joint limits, and the distances.
        b.task(0, rcm_task(scope_shaft, frames.trocar_a)?);
        b.task(0, rcm_task(instrument_shaft, frames.trocar_b)?);
        b.constraint(
            0,
            InsertionDepthConstraint::new(scope_shaft, frames.trocar_a, 0.030, 0.070)?,
        );
        b.constraint(
            0,
            InsertionDepthConstraint::new(instrument_shaft, frames.trocar_b, 0.040, 0.160)?,
        );
        b.constraint(0, JointPositionLimit::from_model(&model));
        b.constraint(0, JointVelocityLimit::from_model(&model)?);
        if options.distance {
            b.constraint(
                0,
                DistanceConstraint::new(s.scope.clone(), s.instrument.clone(), SHAFT_SAFE)?
                    .with_gain(20.0)?
                    .with_influence(SHAFT_SAFE + 0.03)?,
            );
            b.constraint(
                0,
                DistanceConstraint::new(s.lens.clone(), s.tissue.clone(), LENS_SAFE)?
                    .with_gain(20.0)?,
            );
            b.constraint(
                0,
                DistanceConstraint::new(s.tip.clone(), s.tissue.clone(), TIP_SAFE)?
                    .with_gain(20.0)?,
            );
        }
        // Level 2: the instrument follows its path, the camera centres the
        // instrument tip and keeps it in view.
        let follow = b.task(
            1,
            FramePositionTask::new(frames.b_tip, tip_now)?.with_gain(20.0)?,
        );
        let image = b.task(
            1,
            ImagePointTask::new(camera, ImageTarget::World(tip_now))?
                .with_gain(10.0)?
                .with_weight(PIXEL_WEIGHT)?,
        );
        // The scope's working depth (zooming out would also shrink the
        // pixel error: without this the camera backs off to its bound).
        b.task(
            1,
            InsertionDepthTask::new(scope_shaft, frames.trocar_a, SCOPE_DEPTH)?.with_gain(2.0)?,
        );
        if options.keep_in_view {
            b.constraint(
                1,
                KeepInViewConstraint::new(camera, FramePoint::origin(frames.b_tip), VIEW_MARGIN)?
                    .with_gain(10.0)?,
            );
        }

        let hqp = b.build(HqpSettings::default())?;

        let measure = [
            prepared(&model, s.scope.clone(), s.instrument.clone())?,
            prepared(&model, s.lens.clone(), s.tissue.clone())?,
            prepared(&model, s.tip.clone(), s.tissue.clone())?,
        ];
        let model_clone = model.clone();
        let mut scene = Scene {
            qdot: vec![0.0; model.nv()],
            next: vec![0.0; model.nq()],
            model,
            frames,
            hqp,
            state,
            q,
            image,
            follow,
            rcm: [
                RcmTask::new(scope_shaft, frames.trocar_a, RcmForm::Full)?,
                RcmTask::new(instrument_shaft, frames.trocar_b, RcmForm::Full)?,
            ],
            camera,
            measure,
            probe: KinematicState::new(model_clone),
            t: 0.0,
            optimal: true,
            solve_time: 0.0,
        };
        // Settle: the tip glides to the path's start (smoothstep), the
        // camera follows.
        let start = path(&frames, 0.0);
        let ticks = (SETTLE / DT).round() as usize;
        for k in 0..ticks {
            let x = (k as f64 / (0.6 * ticks as f64)).min(1.0);
            let blend = x * x * (3.0 - 2.0 * x);
            scene.step(tip_now + (start - tip_now) * blend)?;
        }
        scene.t = 0.0;
        Ok(scene)
    }

    /// One tick at time `self.t` on the path: kinematics, targets, solve,
    /// one explicit Euler step. Allocates nothing.
    pub fn tick(&mut self) -> Result<(), Box<dyn Error>> {
        let target = path(&self.frames, self.t);
        self.step(target)?;
        self.t += DT;
        Ok(())
    }

    fn step(&mut self, target: Vector3<f64>) -> Result<(), Box<dyn Error>> {
        let start = Instant::now();
        self.state.update(&self.q)?;
        let tip = self.state.frame_pose(self.frames.b_tip)?.translation.vector;
        self.hqp.task_mut(self.follow)?.set_target(target)?;
        self.hqp
            .task_mut(self.image)?
            .set_target(ImageTarget::World(tip))?;
        let info = self.hqp.solve(&self.state, DT, &mut self.qdot)?;
        self.solve_time = start.elapsed().as_secs_f64();
        self.optimal = info.iter().all(|l| {
            matches!(
                l.status,
                LevelStatus::Optimal | LevelStatus::ReducedAccuracy
            )
        });
        self.model
            .integrate(&self.q, &self.qdot, DT, &mut self.next)?;
        std::mem::swap(&mut self.q, &mut self.next);
        Ok(())
    }

    /// The figures at the current configuration and the path point at
    /// `self.t` (`solve_time` and `optimal` are filled in by the tick).
    pub fn sample(&mut self) -> Result<Sample, Box<dyn Error>> {
        self.probe.update(&self.q)?;
        let state = &self.probe;
        let tip = state.frame_pose(self.frames.b_tip)?.translation.vector;
        let [shafts, lens, tip_tissue] = &mut self.measure;
        let (pixel, in_view, centring) = match self.camera.project(state, &tip) {
            Ok(p) => {
                let [cx, cy] = self.camera.principal_point();
                let (w, h) = self.camera.size();
                let m = VIEW_MARGIN;
                let inside = (m..=w - m).contains(&p.pixel[0]) && (m..=h - m).contains(&p.pixel[1]);
                (p.pixel, inside, (p.pixel[0] - cx).hypot(p.pixel[1] - cy))
            }
            Err(_) => ([f64::NAN; 2], false, f64::INFINITY),
        };
        Ok(Sample {
            t: self.t,
            rcm: [self.rcm[0].rcm_error(state)?, self.rcm[1].rcm_error(state)?],
            depth: [
                self.rcm[0].insertion_depth(state)?,
                self.rcm[1].insertion_depth(state)?,
            ],
            shafts: shafts.separation(state)?.distance,
            lens: lens.separation(state)?.distance,
            tip: tip_tissue.separation(state)?.distance,
            pixel,
            in_view,
            centring,
            path_error: (tip - path(&self.frames, self.t)).norm(),
            solve_time: 0.0,
            optimal: true,
        })
    }
}

fn prepared(model: &Model, a: Shape, b: Shape) -> Result<ShapePair, Box<dyn Error>> {
    let mut pair = ShapePair::new(a, b)?;
    pair.prepare(model)?;
    Ok(pair)
}

/// A closed-loop run: one sample per tick.
pub struct Run {
    /// What was switched on.
    pub options: SceneOptions,
    /// One sample per tick.
    pub samples: Vec<Sample>,
}

/// Runs the scene for `seconds` (0 to 3600).
pub fn simulate(options: SceneOptions, seconds: f64) -> Result<Run, Box<dyn Error>> {
    if !(seconds.is_finite() && (0.0..=3600.0).contains(&seconds)) {
        return Err(format!("duration {seconds} s: choose 0 to 3600 s").into());
    }
    let mut scene = Scene::new(options)?;
    let ticks = (seconds / DT).round() as usize;
    let mut samples = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        let mut s = scene.sample()?;
        scene.tick()?;
        s.solve_time = scene.solve_time;
        s.optimal = scene.optimal;
        samples.push(s);
    }
    Ok(Run { options, samples })
}

/// Median, p95, p99 and max of `values` (NaN-free).
fn quantiles(values: &mut [f64]) -> [f64; 4] {
    values.sort_by(f64::total_cmp);
    let at = |p: f64| {
        if values.is_empty() {
            return f64::NAN;
        }
        values[((values.len() - 1) as f64 * p).round() as usize]
    };
    [at(0.5), at(0.95), at(0.99), at(1.0)]
}

impl Run {
    /// The figures of the run, as `summary.json` holds them.
    pub fn summary(&self) -> serde_json::Value {
        let run = self;
        let s = &run.samples;
        let n = s.len().max(1) as f64;
        let max = |f: fn(&Sample) -> f64| s.iter().map(f).fold(0.0, f64::max);
        let min = |f: fn(&Sample) -> f64| s.iter().map(f).fold(f64::INFINITY, f64::min);
        let mean = |f: fn(&Sample) -> f64| s.iter().map(f).sum::<f64>() / n;
        let mut centring: Vec<f64> = s
            .iter()
            .map(|x| x.centring)
            .filter(|c| c.is_finite())
            .collect();
        let mut times: Vec<f64> = s.iter().map(|x| x.solve_time * 1e6).collect();
        let [c50, c95, _, _] = quantiles(&mut centring);
        let [t50, _, t99, tmax] = quantiles(&mut times);
        serde_json::json!({
            "distance_constraints": run.options.distance,
            "ticks": s.len(),
            "duration_s": s.len() as f64 * DT,
            "rcm_error_mm": {
                "scope": {"max": max(|x| x.rcm[0]) * 1e3, "mean": mean(|x| x.rcm[0]) * 1e3},
                "instrument": {"max": max(|x| x.rcm[1]) * 1e3, "mean": mean(|x| x.rcm[1]) * 1e3},
            },
            "shaft_distance_min_mm": min(|x| x.shafts) * 1e3,
            "shaft_safe_mm": SHAFT_SAFE * 1e3,
            "lens_tissue_min_mm": min(|x| x.lens) * 1e3,
            "lens_safe_mm": LENS_SAFE * 1e3,
            "tip_tissue_min_mm": min(|x| x.tip) * 1e3,
            "scope_depth_mm": {"min": min(|x| x.depth[0]) * 1e3, "max": max(|x| x.depth[0]) * 1e3},
            "visibility": s.iter().filter(|x| x.in_view).count() as f64 / n,
            "view_margin_px": VIEW_MARGIN,
            "centring_error_px": {"median": c50, "p95": c95},
            "path_error_mm": {"max": max(|x| x.path_error) * 1e3, "mean": mean(|x| x.path_error) * 1e3},
            "solve_time_us": {"median": t50, "p99": t99, "max": tmax},
            "non_optimal_ticks": s.iter().filter(|x| !x.optimal).count(),
        })
    }
}
