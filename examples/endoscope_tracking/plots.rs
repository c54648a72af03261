//! SVG plots of a trial (the seed paper's figures 5 to 7).

use std::error::Error;
use std::path::Path;

use plotters::prelude::*;

use hqp::trial::{Outcome, Trial};

const SIZE: (u32, u32) = (900, 420);
const COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Largest magnitude an axis end may have: the scene is a few metres, the
/// errors millimetres, the image a few thousand pixels. Past this a value
/// is absurd, and an axis of 1e300 +- 0.2 has no width in `f64` (plotters'
/// key-point search then never ends).
const MAX_AXIS: f64 = 1e9;

/// Writes every plot into `out`. A plot whose data gives no sane axis
/// (non-finite, absurd or zero-width) is skipped with a note on stderr,
/// never drawn with a degenerate range.
pub fn all(trial: &Trial, o: &Outcome, out: &Path) -> Result<(), Box<dyn Error>> {
    type Plot<'a> = (
        &'a str,
        Box<dyn Fn(&Path) -> Result<(), Box<dyn Error>> + 'a>,
    );
    let plots: [Plot; 4] = [
        ("rcm_error.svg", Box::new(|p| rcm_error(o, p))),
        ("pixel_error.svg", Box::new(|p| pixel_error(o, p))),
        ("shaft_path.svg", Box::new(|p| shaft_path(trial, o, p))),
        (
            "image_trajectories.svg",
            Box::new(|p| image_trajectories(trial, o, p)),
        ),
    ];
    for (name, plot) in plots {
        if let Err(e) = plot(&out.join(name)) {
            if e.is::<AxisError>() {
                eprintln!("warning: plot {name} skipped: {e}");
            } else {
                return Err(e);
            }
        }
    }
    Ok(())
}

/// An axis that cannot be drawn.
#[derive(Debug)]
struct AxisError(String);

impl std::fmt::Display for AxisError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl Error for AxisError {}

/// `lo..hi` if both ends are finite, within [`MAX_AXIS`], and far enough
/// apart to be told apart in `f64`.
fn axis(name: &str, lo: f64, hi: f64) -> Result<std::ops::Range<f64>, AxisError> {
    let sane = |v: f64| v.is_finite() && v.abs() <= MAX_AXIS;
    let width_ok = hi - lo > 1e-9 * lo.abs().max(hi.abs()).max(1e-12);
    if sane(lo) && sane(hi) && width_ok {
        Ok(lo..hi)
    } else {
        Err(AxisError(format!(
            "the {name} axis would run from {lo:e} to {hi:e}"
        )))
    }
}

/// The largest finite value, or `floor` when there is none larger.
fn finite_max(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    values.filter(|v| v.is_finite()).fold(floor, f64::max)
}

fn t_end(o: &Outcome) -> f64 {
    o.duration_s.max(1e-3)
}

fn rcm_error(o: &Outcome, path: &Path) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    // Micrometres: the errors are a few um.
    let um = |t: &hqp::trial::Tick| t.rcm_error_m * 1e6;
    let ymax = finite_max(o.trace.iter().map(um), 1e-3) * 1.1;
    let (x, y) = (axis("t", 0.0, t_end(o))?, axis("RCM error", 0.0, ymax)?);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("RCM error ({})", o.formulation.name()),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("RCM error [um]")
        .draw()?;
    chart.draw_series(LineSeries::new(
        o.trace
            .iter()
            .map(|t| (t.t, um(t)))
            .filter(|(_, e)| e.is_finite()),
        &COLOURS[0],
    ))?;
    root.present()?;
    Ok(())
}

fn pixel_error(o: &Outcome, path: &Path) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let ymax = finite_max(o.trace.iter().map(|t| t.pixel_error_px), 1.0) * 1.1;
    let (x, y) = (axis("t", 0.0, t_end(o))?, axis("pixel error", 0.0, ymax)?);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Pixel error of the active target ({})",
                o.formulation.name()
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("pixel error [px]")
        .draw()?;
    chart.draw_series(LineSeries::new(
        o.trace
            .iter()
            .map(|t| (t.t, t.pixel_error_px))
            .filter(|(_, e)| e.is_finite()),
        &COLOURS[0],
    ))?;
    for (i, (name, t)) in o.reached.iter().enumerate() {
        if let Some(t) = t {
            let colour = COLOURS[(i + 1) % COLOURS.len()];
            chart
                .draw_series(LineSeries::new(
                    [(*t, 0.0), (*t, ymax)],
                    colour.stroke_width(1),
                ))?
                .label(format!("{name} reached"))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour));
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// The shaft every few ticks, flange end to tip, in two views about the
/// trocar; the camera looks out of the tip end.
fn shaft_path(trial: &Trial, o: &Outcome, path: &Path) -> Result<(), Box<dyn Error>> {
    let trocar = trial.rig.trocar;
    // Views: (x, z) from the side, (y, z) from the front. Axes first, so a
    // degenerate one skips the plot before the file is created.
    let mut ranges = Vec::with_capacity(2);
    for (axis_index, name) in [(0usize, "x"), (1usize, "y")] {
        let c = trocar[axis_index];
        ranges.push((
            axis_index,
            name,
            axis(name, c - 0.2, c + 0.2)?,
            axis("z", trocar[2] - 0.2, trocar[2] + 0.25)?,
        ));
    }
    let root = SVGBackend::new(path, (900, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((1, 2));
    let every = (o.trace.len() / 60).max(1);
    let finite = |p: &[f64; 3]| p.iter().all(|v| v.is_finite());
    for (panel, (axis_index, name, x, z)) in panels.iter().zip(ranges) {
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "Shaft about the trocar, {name}-z view ({})",
                    o.formulation.name()
                ),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(x, z)?;
        chart
            .configure_mesh()
            .x_desc(format!("{name} [m]"))
            .y_desc("z [m]")
            .draw()?;
        let sampled: Vec<&hqp::trial::Tick> = o
            .trace
            .iter()
            .step_by(every)
            .filter(|t| finite(&t.shaft[0]) && finite(&t.shaft[1]))
            .collect();
        let view = |p: &[f64; 3]| (p[axis_index], p[2]);
        for (k, t) in sampled.iter().enumerate() {
            let [a, b] = t.shaft;
            let series =
                chart.draw_series(LineSeries::new([view(&a), view(&b)], COLOURS[0].mix(0.35)))?;
            if k == 0 {
                series
                    .label("shaft, every few ticks")
                    .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], COLOURS[0].mix(0.6)));
            }
        }
        chart
            .draw_series(
                sampled
                    .iter()
                    .map(|t| Circle::new(view(&t.shaft[1]), 2, COLOURS[2].filled())),
            )?
            .label("tip (the camera end)")
            .legend(|(x, y)| Circle::new((x + 8, y), 3, COLOURS[2].filled()));
        chart
            .draw_series(
                sampled
                    .iter()
                    .map(|t| Circle::new(view(&t.shaft[0]), 2, COLOURS[3].filled())),
            )?
            .label("flange end")
            .legend(|(x, y)| Circle::new((x + 8, y), 3, COLOURS[3].filled()));
        chart
            .draw_series([Circle::new(
                (trocar[axis_index], trocar[2]),
                5,
                COLOURS[1].filled(),
            )])?
            .label("trocar (RCM point)")
            .legend(|(x, y)| Circle::new((x + 8, y), 5, COLOURS[1].filled()));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Each traced marker's pixel track, with its start (circle) and end
/// (triangle), and the principal point (cross) the active target is driven
/// to.
fn image_trajectories(trial: &Trial, o: &Outcome, path: &Path) -> Result<(), Box<dyn Error>> {
    let (w, h) = trial.rig.camera.size();
    let (u_axis, v_axis) = (axis("u", 0.0, w)?, axis("v", 0.0, h)?);
    let root = SVGBackend::new(path, (760, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    // Image coordinates: v grows downwards.
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Markers in the image ({})", o.formulation.name()),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(u_axis, v_axis.end..v_axis.start)?;
    chart
        .configure_mesh()
        .x_desc("u [px]")
        .y_desc("v [px]")
        .draw()?;
    let mut ends = Vec::new();
    for (i, name) in trial.marker_names().iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let points: Vec<(f64, f64)> = o
            .trace
            .iter()
            .filter_map(|t| t.marker_pixels.get(i).copied().flatten())
            .map(|p| (p[0], p[1]))
            .filter(|(u, v)| (0.0..w).contains(u) && (0.0..h).contains(v))
            .collect();
        if let (Some(first), Some(last)) = (points.first(), points.last()) {
            ends.push((*first, *last, colour));
        }
        chart
            .draw_series(LineSeries::new(points, colour))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour));
    }
    chart
        .draw_series(
            ends.iter()
                .map(|(start, _, colour)| Circle::new(*start, 5, colour.stroke_width(2))),
        )?
        .label("start")
        .legend(|(x, y)| Circle::new((x + 8, y), 5, BLACK.stroke_width(2)));
    chart
        .draw_series(
            ends.iter()
                .map(|(_, end, colour)| TriangleMarker::new(*end, 6, colour.filled())),
        )?
        .label("end")
        .legend(|(x, y)| TriangleMarker::new((x + 8, y), 6, BLACK.filled()));
    let [cx, cy] = trial.rig.camera.principal_point();
    chart
        .draw_series([Cross::new((cx, cy), 8, BLACK)])?
        .label("principal point (the image task's goal)")
        .legend(|(x, y)| Cross::new((x + 8, y), 6, BLACK));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
