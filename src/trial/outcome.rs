//! What a trial did: the per-tick trace and its figures.

use super::Formulation;

/// One control tick of the trace.
#[derive(Debug, Clone)]
pub struct Tick {
    /// Time at the start of the tick \[s\].
    pub t: f64,
    /// Joint configuration at the start of the tick \[rad\].
    pub q: [f64; 6],
    /// Commanded joint velocity \[rad/s\].
    pub qdot: [f64; 6],
    /// Distance from the trocar to the shaft line \[m\].
    pub rcm_error_m: f64,
    /// Distance of the active target's pixel from the principal point
    /// \[px\].
    pub pixel_error_px: f64,
    /// Tip distance past the trocar along the shaft \[m\].
    pub insertion_depth_m: f64,
    /// Index into `targets` of the active target.
    pub target: usize,
    /// Kinematics update + hierarchy solve (+ clipping) \[us\].
    pub solve_us: f64,
    /// Shaft base and tip, base frame \[m\], for the shaft-path plot.
    pub shaft: [[f64; 3]; 2],
    /// Pixels of the traced markers \[px\], in
    /// [`Trial::marker_names`](super::Trial::marker_names) order: the first
    /// [`MAX_TRACED_MARKERS`](super::MAX_TRACED_MARKERS) of
    /// `Scenario::markers` (`None` when behind the camera).
    pub marker_pixels: Vec<Option<[f64; 2]>>,
}

/// What a trial did.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The hierarchy run.
    pub formulation: Formulation,
    /// Whether every target was reached.
    pub completed: bool,
    /// Per target: name and the time it was reached \[s\].
    pub reached: Vec<(String, Option<f64>)>,
    /// Time run: the last tick's end \[s\].
    pub duration_s: f64,
    /// Every tick run, in order.
    pub trace: Vec<Tick>,
    /// Ticks at which some joint was outside its position limits.
    pub joint_limit_violations: usize,
    /// Levels that did not end `Optimal` (count over all ticks).
    pub non_optimal_levels: usize,
    /// Pixel error of the active target at the last tick \[px\] (at the
    /// instant M3 was reached when the trial completed).
    pub final_pixel_error_px: f64,
}

impl Outcome {
    /// Ticks run.
    pub fn ticks(&self) -> usize {
        self.trace.len()
    }

    /// Largest RCM error over the run \[mm\].
    pub fn rcm_error_max_mm(&self) -> f64 {
        self.trace.iter().map(|t| t.rcm_error_m).fold(0.0, f64::max) * 1e3
    }

    /// Mean RCM error over the run \[mm\].
    pub fn rcm_error_mean_mm(&self) -> f64 {
        self.trace.iter().map(|t| t.rcm_error_m).sum::<f64>() / self.trace.len().max(1) as f64 * 1e3
    }

    /// Smallest and largest insertion depth over the run \[mm\].
    pub fn insertion_depth_mm(&self) -> (f64, f64) {
        let d = self.trace.iter().map(|t| t.insertion_depth_m * 1e3);
        (
            d.clone().fold(f64::INFINITY, f64::min),
            d.fold(f64::NEG_INFINITY, f64::max),
        )
    }

    /// Median, p99 and max of the per-tick solve time \[us\] (NaN for an
    /// empty trace).
    pub fn solve_time_us(&self) -> (f64, f64, f64) {
        let mut v: Vec<f64> = self.trace.iter().map(|t| t.solve_us).collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return (f64::NAN, f64::NAN, f64::NAN);
        }
        let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        (at(0.5), at(0.99), v[v.len() - 1])
    }
}

/// Prints the human summary on stdout: target times, RCM error, insertion
/// depth, joint-limit violations, final pixel error, solve times.
pub fn print_summary(o: &Outcome) {
    println!("endoscope trial, formulation `{}`", o.formulation.name());
    for (name, t) in &o.reached {
        match t {
            Some(t) => println!("  {name} reached at {t:.3} s"),
            None => println!("  {name} not reached"),
        }
    }
    let (dmin, dmax) = o.insertion_depth_mm();
    let (median, p99, max) = o.solve_time_us();
    println!(
        "  completed: {} after {:.3} s ({} ticks)",
        o.completed,
        o.duration_s,
        o.ticks()
    );
    println!(
        "  RCM error: max {:.5} mm, mean {:.5} mm",
        o.rcm_error_max_mm(),
        o.rcm_error_mean_mm()
    );
    println!("  insertion depth: {dmin:.3} .. {dmax:.3} mm");
    println!(
        "  joint-limit violations: {} ticks",
        o.joint_limit_violations
    );
    println!(
        "  levels not solved to optimality: {}",
        o.non_optimal_levels
    );
    println!("  final pixel error: {:.2} px", o.final_pixel_error_px);
    println!(
        "  per-tick solve time (kinematics + HQP): median {median:.1} us, p99 {p99:.1} us, max {max:.1} us"
    );
}

/// The figures of `endoscope_tracking`'s `summary.json`, as a JSON value
/// (formulation, completed, targets with their times \[s\], duration \[s\],
/// ticks, RCM error \[mm\], insertion depth \[mm\], joint-limit violations,
/// final pixel error \[px\], solve time \[us\]); `bcap_endoscope` adds its
/// own figures to it.
pub fn summary_json(o: &Outcome) -> serde_json::Value {
    let (median, p99, max) = o.solve_time_us();
    let (dmin, dmax) = o.insertion_depth_mm();
    let targets: Vec<_> = o
        .reached
        .iter()
        .map(|(name, t)| serde_json::json!({"name": name, "reached_at_s": t}))
        .collect();
    serde_json::json!({
        "formulation": o.formulation.name(),
        "completed": o.completed,
        "targets": targets,
        "duration_s": o.duration_s,
        "ticks": o.ticks(),
        "rcm_error_mm": {"max": o.rcm_error_max_mm(), "mean": o.rcm_error_mean_mm()},
        "insertion_depth_mm": {"min": dmin, "max": dmax},
        "joint_limit_violations": o.joint_limit_violations,
        "final_pixel_error_px": o.final_pixel_error_px,
        "solve_time_us": {"median": median, "p99": p99, "max": max},
    })
}
