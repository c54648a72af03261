use faer::MatMut;

use super::image_points::{ImagePointMotion, PixelJacobians, check_points};
use super::{FramePoint, PinholeCamera, Task, TaskError, TaskGains, gains_setters};
use crate::model::{KinematicState, Model};

/// Zoom: keep the spread of several points' pixels at a target fraction
/// of the image height. On an endoscope held through a trocar the solver
/// reaches it through the insertion depth (closer: larger spread).
///
/// With `p_i` the pixels of the `N >= 2` points \[px\], `c` their centroid
/// and `H` the image height \[px\]:
///
/// * s(q) = sqrt((1/N) sum_i |p_i - c|^2)  (the RMS radius) \[px\]
/// * e(q) = s(q) - f H  (1 row) \[px\], `f` the target fraction
/// * J(q) = (1 / (N s)) sum_i (p_i - c)^T J_i(q)  (1 x dof) \[px/rad\]
///
/// (the centroid's own motion drops out, since `sum_i (p_i - c) = 0`),
/// with `J_i` the pixel Jacobian of point `i` with the camera's and the
/// point's motion (the camera's only with [`ImagePointMotion::Static`]), as
/// in [`ImageCentroidTask`](super::ImageCentroidTask).
/// For two points `s` is half their pixel distance. Where all points share
/// one pixel (`s < 1e-9 px`) the spread has no direction and the task
/// reports [`TaskError::Degenerate`].
#[derive(Debug, Clone)]
pub struct ImageSpreadTask {
    camera: PinholeCamera,
    points: Vec<FramePoint>,
    fraction: f64,
    gains: TaskGains,
    motion: ImagePointMotion,
    scratch: PixelJacobians,
    pixels: Vec<[f64; 2]>,
    rows: Vec<[f64; 2]>,
    last: Option<f64>,
}

gains_setters!(ImageSpreadTask);

impl ImageSpreadTask {
    /// Keeps the RMS radius of `points` (at least two) at `fraction` of
    /// `camera`'s image height. Gain 1 \[1/s\], weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for fewer than two points, a
    /// non-finite point or a fraction outside (0, 1].
    pub fn new(
        camera: PinholeCamera,
        points: &[FramePoint],
        fraction: f64,
    ) -> Result<Self, TaskError> {
        check_points(points, 2)?;
        if !(fraction.is_finite() && fraction > 0.0 && fraction <= 1.0) {
            return Err(TaskError::InvalidParameter {
                name: "image spread fraction",
                reason: "must be in (0, 1]",
            });
        }
        Ok(Self {
            camera,
            points: points.to_vec(),
            fraction,
            gains: TaskGains::default(),
            motion: ImagePointMotion::Tracked,
            scratch: PixelJacobians::default(),
            pixels: vec![[0.0; 2]; points.len()],
            rows: Vec::new(),
            last: None,
        })
    }

    /// The target spread \[px\]: the fraction times the image height.
    pub fn target(&self) -> f64 {
        self.fraction * self.camera.size().1
    }

    /// The spread `s` of the last evaluation \[px\].
    pub fn last_spread(&self) -> Option<f64> {
        self.last
    }
}

impl ImageSpreadTask {
    /// Which motions the Jacobian takes in (builder style; default
    /// [`ImagePointMotion::Tracked`], the exact derivative).
    /// [`ImagePointMotion::Static`] leaves the points' own motion out: with
    /// a low gain, a camera that follows slowly instead of compensating
    /// every motion of the tools.
    pub fn with_point_motion(mut self, motion: ImagePointMotion) -> Self {
        self.motion = motion;
        self
    }
}

impl Task for ImageSpreadTask {
    fn dim(&self) -> usize {
        1
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        self.scratch.prepare(model, &self.camera, &self.points)?;
        self.rows = vec![[0.0; 2]; self.points.len() * model.nv()];
        Ok(())
    }

    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        self.last = None;
        let n = state.dof();
        super::check_scratch(
            "image spread scratch (call Task::prepare with the model)",
            self.points.len() * n,
            self.rows.len(),
        )?;
        self.scratch.camera(
            state,
            &self.camera,
            "image spread scratch (call Task::prepare with the model)",
        )?;
        let share = 1.0 / self.points.len() as f64;
        let mut c = [0.0; 2];
        for (i, p) in self.points.iter().enumerate() {
            let rows = &mut self.rows[i * n..(i + 1) * n];
            let proj = self
                .scratch
                .point(state, &self.camera, p, self.motion, |j, du, dv| {
                    rows[j] = [du, dv]
                })?;
            self.pixels[i] = proj.pixel;
            c[0] += share * proj.pixel[0];
            c[1] += share * proj.pixel[1];
        }
        let mut sum = 0.0;
        for p in &self.pixels {
            sum += (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2);
        }
        let s = (share * sum).sqrt();
        if s.is_nan() || s < 1e-9 {
            return Err(TaskError::Degenerate {
                reason: "the image points share one pixel: their spread has no direction",
            });
        }
        self.last = Some(s);
        error[0] = s - self.target();
        let scale = share / s;
        for j in 0..n {
            let mut d = 0.0;
            for (i, p) in self.pixels.iter().enumerate() {
                let r = self.rows[i * n + j];
                d += (p[0] - c[0]) * r[0] + (p[1] - c[1]) * r[1];
            }
            jacobian[(0, j)] = scale * d;
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "image spread"
    }
}
