//! The three-arm laparoscopic scene: an endoscope between two instruments.
//! Building it, one tick of it, and a closed-loop run with its figures.
//! Shared by the example's `main`, the closed-loop test
//! (`tests/three_arm_scene.rs`) and the bench (`benches/three_arm.rs`).
//!
//! Frames: `world` of `data/three_vs050_cell.urdf` (x towards the patient,
//! z up, y to arm A's side). Units: m, rad, s; pixels where it says \[px\].

use std::error::Error;
use std::sync::Arc;
use std::time::Instant;

use hqp::constraints::{
    DeadBandZone, DistanceConstraint, ImageDeadBandConstraint, InsertionDepthConstraint,
    JointPositionLimit, JointVelocityLimit, KeepInViewConstraint,
};
use hqp::geometry::{Shape, ShapePair};
use hqp::model::{FrameId, KinematicState, Model};
use hqp::nalgebra::{Isometry3, UnitQuaternion, Vector3};
use hqp::solver::{Hqp, HqpSettings, LevelStatus, TaskHandle};
use hqp::tasks::{
    FramePoint, FramePositionTask, HorizonTask, ImageCentroidTask, ImagePointMotion,
    ImageSpreadTask, PinholeCamera, RcmForm, RcmTask, Shaft,
};

/// Control period \[s\] (500 Hz).
pub const DT: f64 = 0.002;
/// Tool length from flange to tip, all three tools \[m\].
pub const TOOL_LENGTH: f64 = 0.30;
/// Endoscope radius (a 10 mm scope) \[m\].
pub const SCOPE_RADIUS: f64 = 0.005;
/// Instrument radius (5 mm instruments) \[m\].
pub const INSTRUMENT_RADIUS: f64 = 0.0025;
/// Safe distance between any two shafts' surfaces \[m\].
pub const SHAFT_SAFE: f64 = 0.010;
/// Safe distance from the lens (a 5 mm sphere) to the tissue \[m\].
pub const LENS_SAFE: f64 = 0.005;
/// Tissue plane height in `world` \[m\].
pub const TISSUE_Z: f64 = 0.176;
/// Keep-in-view margin \[px\].
pub const VIEW_MARGIN: f64 = 100.0;
/// The dead-band: a central box of these half sizes \[px\].
pub const DEAD_BAND: [f64; 2] = [640.0, 330.0];
/// A tip counts as inside the dead-band up to this far past its edge
/// \[px\]: a tip the rows hold on the edge settles onto it with the
/// second-order residual of a first-order damper over an Euler step
/// (observed below 0.01 px).
pub const DEAD_BAND_SLACK: f64 = 0.5;
/// Target spread of the two tips: their RMS radius about their centroid
/// (half their pixel distance) as a fraction of the image height.
pub const SPREAD_FRACTION: f64 = 0.25;
/// Gain of the centring and zoom with the dead-band \[1/s\] (plain
/// centring: 10).
pub const CALM_GAIN: f64 = 0.5;
/// The scope's least insertion depth past trocar S \[m\] (its greatest:
/// 80 mm).
pub const SCOPE_MIN_DEPTH: f64 = 0.020;
/// Path period \[s\].
pub const PERIOD: f64 = 8.0;
/// Settling time before the run \[s\].
pub const SETTLE: f64 = 3.0;
/// Reference direction of the horizon: gravity, down the image.
pub const DOWN: [f64; 3] = [0.0, 0.0, -1.0];
/// Pixels in metres at the working depth, `(Z / f)^2` with `Z = 0.04 m`
/// and `f = 1100 px`: the weight of a pixel row next to a metre row.
pub const PIXEL_WEIGHT: f64 = (0.04 / 1100.0) * (0.04 / 1100.0);
/// Weight of the horizon row (1 rad weighs as 4 cm).
pub const HORIZON_WEIGHT: f64 = 0.04 * 0.04;

/// The seed trial's q0 for the scope arm \[rad\].
const Q_SCOPE: [f64; 6] = [
    0.0,
    0.45726116569284003,
    1.3747015624611048,
    0.0,
    0.6114982246381168,
    -std::f64::consts::FRAC_PI_2,
];
/// Arm A's 60-degree set-up of `data/dual_vs050_cell.urdf` \[rad\]; arm B
/// mirrors it (joints 1, 4 and 6 negated).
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
    /// The view rows: keep-in-view for both tips and the zoom (spread)
    /// task. Off for the negative control (the centroid is still centred).
    pub view: bool,
    /// The horizon task.
    pub horizon: bool,
    /// Weak centring and zoom ([`CALM_GAIN`], the tips taken as static:
    /// the camera follows them slowly); off: plain centring and zoom (gain
    /// 10 /s, the tips' motion compensated within the tick).
    pub calm: bool,
    /// The dead-band rows on both tips ([`DEAD_BAND`]): they catch what
    /// the weak centring does not follow.
    pub dead_band: bool,
    /// The scope's least insertion depth \[m\] ([`SCOPE_MIN_DEPTH`]; a
    /// deeper bound keeps the scope from backing out far enough to see
    /// both tips: the view gives way).
    pub scope_min_depth: f64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            view: true,
            horizon: true,
            calm: true,
            dead_band: true,
            scope_min_depth: SCOPE_MIN_DEPTH,
        }
    }
}

/// The frames of the scene.
#[derive(Debug, Clone, Copy)]
pub struct Frames {
    /// Scope arm flange and tip (= the camera's optical frame).
    pub s_flange: FrameId,
    /// The endoscope tip.
    pub s_tip: FrameId,
    /// Instrument flanges, arm A then arm B.
    pub flange: [FrameId; 2],
    /// Instrument tips.
    pub tip: [FrameId; 2],
    /// Trocars S, A, B \[m\], world.
    pub trocar: [Vector3<f64>; 3],
    /// Where the instrument axes meet \[m\], world.
    pub target: Vector3<f64>,
}

/// The cell: model, frames, set-up configuration \[rad\].
pub type Cell = (Arc<Model>, Frames, Vec<f64>);

/// The cell model with its three tools.
pub fn cell() -> Result<Cell, Box<dyn Error>> {
    let mut model = Model::from_urdf_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/three_vs050_cell.urdf"
    ))?;
    let tool = Isometry3::translation(0.0, 0.0, TOOL_LENGTH);
    let s_flange = model.frame_id("s_flange")?;
    let flange = [model.frame_id("a_flange")?, model.frame_id("b_flange")?];
    let s_tip = model.attach_frame("s_tip", s_flange, tool)?;
    let tip = [
        model.attach_frame("a_tip", flange[0], tool)?,
        model.attach_frame("b_tip", flange[1], tool)?,
    ];
    let model = Arc::new(model);
    let mut q = model.neutral();
    for k in 0..6 {
        let mirror = if matches!(k, 0 | 3 | 5) { -1.0 } else { 1.0 };
        q[model.joint(&format!("s_joint_{}", k + 1))?.q_range().start] = Q_SCOPE[k];
        q[model.joint(&format!("a_joint_{}", k + 1))?.q_range().start] = Q_SETUP_A[k];
        q[model.joint(&format!("b_joint_{}", k + 1))?.q_range().start] = mirror * Q_SETUP_A[k];
    }
    let mut state = KinematicState::new(model.clone());
    state.update(&q)?;
    let at = |name: &str| -> Result<Vector3<f64>, Box<dyn Error>> {
        Ok(state.frame_pose(model.frame_id(name)?)?.translation.vector)
    };
    let frames = Frames {
        s_flange,
        s_tip,
        flange,
        tip,
        trocar: [at("trocar_s")?, at("trocar_a")?, at("trocar_b")?],
        target: at("target")?,
    };
    Ok((model, frames, q))
}

/// The scope's camera (2048 x 1088 px, f = 1100 px) on the scope tip.
pub fn camera(frames: &Frames) -> Result<PinholeCamera, Box<dyn Error>> {
    Ok(PinholeCamera::new(
        frames.s_tip,
        1100.0,
        1100.0,
        1024.0,
        544.0,
        2048.0,
        1088.0,
    )?)
}

/// The path axes: `e1` from the target towards trocar S (the line of sight
/// reversed), `e2` horizontal towards arm A's side (image x, roughly), `e3
/// = e1 x e2` (image y, roughly).
pub fn path_axes(frames: &Frames) -> [Vector3<f64>; 3] {
    let e1 = (frames.trocar[0] - frames.target).normalize();
    let e2 = -Vector3::z().cross(&e1).normalize();
    [e1, e2, e1.cross(&e2)]
}

/// Tremor on both tips: amplitude \[m\] and frequency \[Hz\] (a hand-held
/// tool's physiological tremor is 8-12 Hz, a few tenths of a millimetre).
pub const TREMOR: (f64, f64) = (0.0005, 6.0);

/// The two instrument tips' paths \[m\], world. Tip A swings along the
/// image's vertical, 28 mm one way and 12 mm the other (one period of
/// `PERIOD`), and 16 mm across: with the camera only centring what the
/// tips span, it leaves the margin. Tip B draws a small, faster circle
/// (3 mm), a tool holding tissue. Both centres are 12 mm up the line of
/// sight from the target and 12 mm to either side of it, and both tips
/// tremble ([`TREMOR`]): a camera that centres them strictly chases it.
pub fn paths(frames: &Frames, t: f64) -> [Vector3<f64>; 2] {
    let [e1, e2, e3] = path_axes(frames);
    let w = 2.0 * std::f64::consts::PI / PERIOD;
    let centre = |side: f64| frames.target + e1 * 0.012 + e2 * (0.012 * side);
    let (sin, cos) = (w * t).sin_cos();
    let swing = (0.020 + 0.008 * sin) * sin;
    let tw = 2.0 * std::f64::consts::PI * TREMOR.1 * t;
    let tremor = |phase: f64| {
        (e2 * (tw + phase).sin() + e3 * (1.3 * tw + 2.0 * phase).cos() - e3) * TREMOR.0
    };
    let a = centre(1.0) + e3 * swing + e2 * (0.008 * (1.0 - cos)) + tremor(0.0);
    let b = centre(-1.0)
        + e2 * (0.003 * (3.0 * w * t).cos() - 0.003)
        + e3 * (0.003 * (3.0 * w * t).sin())
        + tremor(1.0);
    [a, b]
}

#[derive(Debug, Clone)]
struct Shapes {
    shaft: [Shape; 3],
    lens: Shape,
    tissue: Shape,
}

fn shapes(model: &Model, frames: &Frames) -> Result<Shapes, Box<dyn Error>> {
    let world = model.frame_id("world")?;
    let capsule = |a: FrameId, b: FrameId, r: f64| {
        Shape::capsule(FramePoint::origin(a), FramePoint::origin(b), r)
    };
    Ok(Shapes {
        shaft: [
            capsule(frames.s_flange, frames.s_tip, SCOPE_RADIUS)?,
            capsule(frames.flange[0], frames.tip[0], INSTRUMENT_RADIUS)?,
            capsule(frames.flange[1], frames.tip[1], INSTRUMENT_RADIUS)?,
        ],
        lens: Shape::sphere(FramePoint::origin(frames.s_tip), SCOPE_RADIUS)?,
        tissue: Shape::plane(world, Vector3::new(0.0, 0.0, TISSUE_Z), Vector3::z())?,
    })
}

/// The shaft pairs: scope-A, scope-B, A-B.
pub const PAIRS: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];

/// One tick's figures.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Time \[s\].
    pub t: f64,
    /// RCM errors, scope, A, B \[m\].
    pub rcm: [f64; 3],
    /// Shaft surface distances, pairs of [`PAIRS`] \[m\].
    pub shafts: [f64; 3],
    /// Lens surface to tissue \[m\].
    pub lens: f64,
    /// Scope insertion depth \[m\].
    pub scope_depth: f64,
    /// Both tips' pixels \[px\] (NaN behind the camera).
    pub pixel: [[f64; 2]; 2],
    /// Each tip inside the image by the margin.
    pub in_view: [bool; 2],
    /// Each tip inside the dead-band (to [`DEAD_BAND_SLACK`]).
    pub in_dead_band: [bool; 2],
    /// The tips' centroid from the image centre \[px\].
    pub centring: f64,
    /// Half the tips' pixel distance \[px\].
    pub spread: f64,
    /// Horizon error \[rad\] (NaN where undefined).
    pub horizon: f64,
    /// The lens position \[m\], world.
    pub lens_position: Vector3<f64>,
    /// The camera orientation (world from optical frame).
    pub camera_rotation: UnitQuaternion<f64>,
    /// Largest instrument tip error from its path \[m\].
    pub path_error: f64,
    /// Kinematics update plus solve \[s\].
    pub solve_time: f64,
    /// Levels 1 and 2 optimal.
    pub optimal: bool,
    /// The view level (3) neither Optimal nor ReducedAccuracy: it relaxed
    /// or failed.
    pub view_relaxed: bool,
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
    follow: [TaskHandle<FramePositionTask>; 2],
    rcm: [RcmTask; 3],
    horizon: HorizonTask,
    camera: PinholeCamera,
    measure: [ShapePair; 4],
    probe: KinematicState,
    /// The time of the next tick \[s\].
    pub t: f64,
    optimal: bool,
    view_relaxed: bool,
    solve_time: f64,
}

impl Scene {
    /// Builds the scene and settles it (`SETTLE` s: the tips glide to the
    /// paths' start, the camera follows), then starts the clock at 0.
    pub fn new(options: SceneOptions) -> Result<Scene, Box<dyn Error>> {
        let (model, frames, q) = cell()?;
        let camera = camera(&frames)?;
        let s = shapes(&model, &frames)?;
        let shaft =
            |a: FrameId, b: FrameId| Shaft::new(FramePoint::origin(a), FramePoint::origin(b));
        let shafts = [
            shaft(frames.s_flange, frames.s_tip),
            shaft(frames.flange[0], frames.tip[0]),
            shaft(frames.flange[1], frames.tip[1]),
        ];
        let mut state = KinematicState::new(model.clone());
        state.update(&q)?;
        let tips_now = [
            state.frame_pose(frames.tip[0])?.translation.vector,
            state.frame_pose(frames.tip[1])?.translation.vector,
        ];

        let mut b = Hqp::builder(&model);
        // Level 1: the three RCMs and insertion ranges, joint limits, every
        // shaft-shaft distance and the lens above the tissue.
        for (k, sh) in shafts.iter().enumerate() {
            b.task(
                0,
                RcmTask::new(*sh, frames.trocar[k], RcmForm::Orthogonal)?
                    .with_gain(100.0)?
                    .with_step_correction(),
            );
            let (lo, hi) = if k == 0 {
                (options.scope_min_depth, 0.080)
            } else {
                (0.040, 0.160)
            };
            b.constraint(
                0,
                InsertionDepthConstraint::new(*sh, frames.trocar[k], lo, hi)?,
            );
        }
        b.constraint(0, JointPositionLimit::from_model(&model));
        b.constraint(0, JointVelocityLimit::from_model(&model)?);
        for (i, j) in PAIRS {
            b.constraint(
                0,
                DistanceConstraint::new(s.shaft[i].clone(), s.shaft[j].clone(), SHAFT_SAFE)?
                    .with_gain(20.0)?
                    .with_influence(SHAFT_SAFE + 0.03)?,
            );
        }
        b.constraint(
            0,
            DistanceConstraint::new(s.lens.clone(), s.tissue.clone(), LENS_SAFE)?
                .with_gain(20.0)?,
        );
        // Level 2: the instruments follow their paths.
        let follow = [
            b.task(
                1,
                FramePositionTask::new(frames.tip[0], tips_now[0])?.with_gain(20.0)?,
            ),
            b.task(
                1,
                FramePositionTask::new(frames.tip[1], tips_now[1])?.with_gain(20.0)?,
            ),
        ];
        // Level 3: the view.
        let tips = [
            FramePoint::origin(frames.tip[0]),
            FramePoint::origin(frames.tip[1]),
        ];
        // Settled at gain 10, then run at `view_gain`.
        let (view_gain, motion) = if options.calm {
            (CALM_GAIN, ImagePointMotion::Static)
        } else {
            (10.0, ImagePointMotion::Tracked)
        };
        let centroid = b.task(
            2,
            ImageCentroidTask::new(camera, &tips)?
                .with_point_motion(motion)
                .with_gain(10.0)?
                .with_weight(PIXEL_WEIGHT)?,
        );
        let mut spread = None;
        if options.view {
            spread = Some(
                b.task(
                    2,
                    ImageSpreadTask::new(camera, &tips, SPREAD_FRACTION)?
                        .with_point_motion(motion)
                        .with_gain(10.0)?
                        .with_weight(PIXEL_WEIGHT)?,
                ),
            );
            for tip in tips {
                b.constraint(
                    2,
                    KeepInViewConstraint::new(camera, tip, VIEW_MARGIN)?.with_gain(10.0)?,
                );
            }
        }
        if options.dead_band {
            for tip in tips {
                b.constraint(
                    2,
                    ImageDeadBandConstraint::new(
                        camera,
                        tip,
                        DeadBandZone::Box {
                            half_width: DEAD_BAND[0],
                            half_height: DEAD_BAND[1],
                        },
                    )?
                    .with_gain(10.0)?,
                );
            }
        }
        let horizon = HorizonTask::new(camera, Vector3::from(DOWN))?;
        if options.horizon {
            b.task(
                2,
                horizon
                    .clone()
                    .with_gain(10.0)?
                    .with_weight(HORIZON_WEIGHT)?,
            );
        }
        let hqp = b.build(HqpSettings::default())?;

        let measure = [
            prepared(&model, s.shaft[0].clone(), s.shaft[1].clone())?,
            prepared(&model, s.shaft[0].clone(), s.shaft[2].clone())?,
            prepared(&model, s.shaft[1].clone(), s.shaft[2].clone())?,
            prepared(&model, s.lens.clone(), s.tissue.clone())?,
        ];
        let mut horizon = horizon;
        hqp::tasks::Task::prepare(&mut horizon, &model)?;
        let rcm = [
            RcmTask::new(shafts[0], frames.trocar[0], RcmForm::Full)?,
            RcmTask::new(shafts[1], frames.trocar[1], RcmForm::Full)?,
            RcmTask::new(shafts[2], frames.trocar[2], RcmForm::Full)?,
        ];
        let mut scene = Scene {
            qdot: vec![0.0; model.nv()],
            next: vec![0.0; model.nq()],
            probe: KinematicState::new(model.clone()),
            model,
            frames,
            hqp,
            state,
            q,
            follow,
            rcm,
            horizon,
            camera,
            measure,
            t: 0.0,
            optimal: true,
            view_relaxed: false,
            solve_time: 0.0,
        };
        let start = paths(&frames, 0.0);
        let ticks = (SETTLE / DT).round() as usize;
        for k in 0..ticks {
            let x = (k as f64 / (0.6 * ticks as f64)).min(1.0);
            let blend = x * x * (3.0 - 2.0 * x);
            let targets = [
                tips_now[0] + (start[0] - tips_now[0]) * blend,
                tips_now[1] + (start[1] - tips_now[1]) * blend,
            ];
            scene.step(targets)?;
        }
        scene
            .hqp
            .task_mut(centroid)?
            .gains_mut()
            .set_gain(view_gain)?;
        if let Some(h) = spread {
            scene.hqp.task_mut(h)?.gains_mut().set_gain(view_gain)?;
        }
        scene.t = 0.0;
        Ok(scene)
    }

    /// One tick at `self.t`: kinematics, targets, solve, one explicit Euler
    /// step. Allocates nothing.
    pub fn tick(&mut self) -> Result<(), Box<dyn Error>> {
        let targets = paths(&self.frames, self.t);
        self.step(targets)?;
        self.t += DT;
        Ok(())
    }

    fn step(&mut self, targets: [Vector3<f64>; 2]) -> Result<(), Box<dyn Error>> {
        let start = Instant::now();
        self.state.update(&self.q)?;
        for (h, target) in self.follow.iter().zip(targets) {
            self.hqp.task_mut(*h)?.set_target(target)?;
        }
        let info = self.hqp.solve(&self.state, DT, &mut self.qdot)?;
        self.solve_time = start.elapsed().as_secs_f64();
        let fine =
            |s: &LevelStatus| matches!(s, LevelStatus::Optimal | LevelStatus::ReducedAccuracy);
        self.optimal = info[..2].iter().all(|l| fine(&l.status));
        self.view_relaxed = !fine(&info[2].status);
        self.model
            .integrate(&self.q, &self.qdot, DT, &mut self.next)?;
        std::mem::swap(&mut self.q, &mut self.next);
        Ok(())
    }

    /// The figures at the current configuration and the paths at `self.t`
    /// (`solve_time`, `optimal`, `view_relaxed` are filled by the run).
    pub fn sample(&mut self) -> Result<Sample, Box<dyn Error>> {
        self.probe.update(&self.q)?;
        let state = &self.probe;
        let [cx, cy] = self.camera.principal_point();
        let (w, h) = self.camera.size();
        let m = VIEW_MARGIN;
        let mut pixel = [[f64::NAN; 2]; 2];
        let mut in_view = [false; 2];
        let mut in_dead_band = [false; 2];
        let targets = paths(&self.frames, self.t);
        let mut path_error: f64 = 0.0;
        for k in 0..2 {
            let tip = state.frame_pose(self.frames.tip[k])?.translation.vector;
            path_error = path_error.max((tip - targets[k]).norm());
            if let Ok(p) = self.camera.project(state, &tip) {
                pixel[k] = p.pixel;
                in_view[k] = (m..=w - m).contains(&p.pixel[0]) && (m..=h - m).contains(&p.pixel[1]);
                in_dead_band[k] = (p.pixel[0] - cx).abs() <= DEAD_BAND[0] + DEAD_BAND_SLACK
                    && (p.pixel[1] - cy).abs() <= DEAD_BAND[1] + DEAD_BAND_SLACK;
            }
        }
        let centroid = [
            0.5 * (pixel[0][0] + pixel[1][0]),
            0.5 * (pixel[0][1] + pixel[1][1]),
        ];
        let centring = (centroid[0] - cx).hypot(centroid[1] - cy);
        let spread = 0.5 * (pixel[0][0] - pixel[1][0]).hypot(pixel[0][1] - pixel[1][1]);
        let mut shafts = [0.0; 3];
        for (k, pair) in self.measure[..3].iter_mut().enumerate() {
            shafts[k] = pair.separation(state)?.distance;
        }
        let lens = self.measure[3].separation(state)?.distance;
        let camera_pose = *state.frame_pose(self.frames.s_tip)?;
        Ok(Sample {
            t: self.t,
            rcm: [
                self.rcm[0].rcm_error(state)?,
                self.rcm[1].rcm_error(state)?,
                self.rcm[2].rcm_error(state)?,
            ],
            shafts,
            lens,
            scope_depth: self.rcm[0].insertion_depth(state)?,
            pixel,
            in_view,
            in_dead_band,
            centring: if centring.is_finite() {
                centring
            } else {
                f64::INFINITY
            },
            spread,
            horizon: self.horizon.roll(state)?.unwrap_or(f64::NAN),
            lens_position: camera_pose.translation.vector,
            camera_rotation: camera_pose.rotation,
            path_error,
            solve_time: 0.0,
            optimal: true,
            view_relaxed: false,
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
        s.view_relaxed = scene.view_relaxed;
        samples.push(s);
    }
    Ok(Run { options, samples })
}

/// Median, p99 and max of `values` (NaN-free).
fn quantiles(values: &mut [f64]) -> [f64; 3] {
    values.sort_by(f64::total_cmp);
    let at = |p: f64| {
        if values.is_empty() {
            return f64::NAN;
        }
        values[((values.len() - 1) as f64 * p).round() as usize]
    };
    [at(0.5), at(0.99), at(1.0)]
}

/// The camera's motion over a run.
#[derive(Debug, Clone, Copy)]
pub struct CameraMotion {
    /// Path length of the lens \[m\].
    pub path_length: f64,
    /// Angle turned, summed over ticks \[rad\].
    pub angle_turned: f64,
    /// Angular jitter: the RMS angular acceleration \[rad/s^2\], from the
    /// second difference of the orientation (the shake measure).
    pub jitter: f64,
}

impl Run {
    /// The camera's path length, angle turned and jitter.
    pub fn camera_motion(&self) -> CameraMotion {
        let s = &self.samples;
        let mut path_length = 0.0;
        let mut angle_turned = 0.0;
        let mut omega_prev: Option<Vector3<f64>> = None;
        let (mut sum, mut count) = (0.0, 0usize);
        for w in s.windows(2) {
            path_length += (w[1].lens_position - w[0].lens_position).norm();
            let step = (w[0].camera_rotation.inverse() * w[1].camera_rotation).scaled_axis();
            angle_turned += step.norm();
            let omega = step / DT;
            if let Some(prev) = omega_prev {
                sum += ((omega - prev) / DT).norm_squared();
                count += 1;
            }
            omega_prev = Some(omega);
        }
        CameraMotion {
            path_length,
            angle_turned,
            jitter: (sum / count.max(1) as f64).sqrt(),
        }
    }

    /// The figures of the run, as `summary.json` holds them.
    pub fn summary(&self) -> serde_json::Value {
        let s = &self.samples;
        let n = s.len().max(1) as f64;
        let max = |f: &dyn Fn(&Sample) -> f64| s.iter().map(f).fold(0.0, f64::max);
        let min = |f: &dyn Fn(&Sample) -> f64| s.iter().map(f).fold(f64::INFINITY, f64::min);
        let share = |f: &dyn Fn(&Sample) -> bool| s.iter().filter(|x| f(x)).count() as f64 / n;
        let mut horizon: Vec<f64> = s.iter().map(|x| x.horizon.abs().to_degrees()).collect();
        let horizon_defined = horizon.iter().all(|h| h.is_finite());
        horizon.retain(|h| h.is_finite());
        let [h50, _, hmax] = quantiles(&mut horizon);
        let mut centring: Vec<f64> = s
            .iter()
            .map(|x| x.centring)
            .filter(|c| c.is_finite())
            .collect();
        let [c50, c99, _] = quantiles(&mut centring);
        let mut times: Vec<f64> = s.iter().map(|x| x.solve_time * 1e6).collect();
        let [t50, t99, tmax] = quantiles(&mut times);
        let motion = self.camera_motion();
        let o = self.options;
        serde_json::json!({
            "options": {"view": o.view, "horizon": o.horizon, "calm": o.calm, "dead_band": o.dead_band, "scope_min_depth_mm": o.scope_min_depth * 1e3},
            "ticks": s.len(),
            "duration_s": s.len() as f64 * DT,
            "rcm_error_max_mm": {
                "scope": max(&|x| x.rcm[0]) * 1e3,
                "instrument_a": max(&|x| x.rcm[1]) * 1e3,
                "instrument_b": max(&|x| x.rcm[2]) * 1e3,
            },
            "shaft_distance_min_mm": {
                "scope_a": min(&|x| x.shafts[0]) * 1e3,
                "scope_b": min(&|x| x.shafts[1]) * 1e3,
                "a_b": min(&|x| x.shafts[2]) * 1e3,
            },
            "shaft_safe_mm": SHAFT_SAFE * 1e3,
            "lens_tissue_min_mm": min(&|x| x.lens) * 1e3,
            "scope_depth_mm": {"min": min(&|x| x.scope_depth) * 1e3, "max": max(&|x| x.scope_depth) * 1e3},
            "visibility": {"a": share(&|x| x.in_view[0]), "b": share(&|x| x.in_view[1])},
            "in_dead_band": {"a": share(&|x| x.in_dead_band[0]), "b": share(&|x| x.in_dead_band[1])},
            "view_margin_px": VIEW_MARGIN,
            "horizon_error_deg": {"median": h50, "max": hmax, "always_defined": horizon_defined},
            "camera_path_length_mm": motion.path_length * 1e3,
            "camera_angle_turned_deg": motion.angle_turned.to_degrees(),
            "camera_jitter_deg_s2": motion.jitter.to_degrees(),
            "centring_error_px": {"median": c50, "p99": c99},
            "spread_px": {"min": min(&|x| x.spread), "max": max(&|x| x.spread)},
            "path_error_max_mm": max(&|x| x.path_error) * 1e3,
            "view_relaxed_ticks": s.iter().filter(|x| x.view_relaxed).count(),
            "non_optimal_ticks": s.iter().filter(|x| !x.optimal).count(),
            "tick_time_us": {"median": t50, "p99": t99, "max": tmax},
        })
    }
}
