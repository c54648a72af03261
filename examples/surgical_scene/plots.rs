//! SVG plots of the scene: distances against their thresholds, the tip's
//! image path, the RCM errors; each with and without the distance
//! constraints.

use std::error::Error;
use std::path::Path;

use plotters::prelude::*;

use crate::scene::{self, Run, Sample};

const SIZE: (u32, u32) = (900, 420);
const ON: RGBColor = RGBColor(31, 119, 180);
const OFF: RGBColor = RGBColor(214, 39, 40);

/// Writes `distances.svg`, `image_path.svg` and `rcm_error.svg` into `out`.
pub fn all(with: &Run, without: &Run, out: &Path) -> Result<(), Box<dyn Error>> {
    series(
        with,
        without,
        &out.join("distances.svg"),
        "shaft-shaft and lens-tissue distances",
        "distance [mm]",
        &[
            ("shafts", |s| s.shafts * 1e3, scene::SHAFT_SAFE * 1e3),
            ("lens-tissue", |s| s.lens * 1e3, scene::LENS_SAFE * 1e3),
        ],
    )?;
    series(
        with,
        without,
        &out.join("rcm_error.svg"),
        "RCM errors",
        "RCM error [mm]",
        &[
            ("scope", |s| s.rcm[0] * 1e3, f64::NAN),
            ("instrument", |s| s.rcm[1] * 1e3, f64::NAN),
        ],
    )?;
    image_path(with, without, &out.join("image_path.svg"))
}

type Line = (&'static str, fn(&Sample) -> f64, f64);

fn series(
    with: &Run,
    without: &Run,
    path: &Path,
    caption: &str,
    y_desc: &str,
    lines: &[Line],
) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let t_end = with.samples.last().map_or(1.0, |s| s.t).max(scene::DT);
    let values = || {
        lines.iter().flat_map(|(_, f, _)| {
            with.samples
                .iter()
                .chain(&without.samples)
                .map(f)
                .filter(|v| v.is_finite())
        })
    };
    let lo = values().fold(0.0, f64::min);
    let hi = values().fold(1e-6, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_desc)
        .draw()?;
    for (k, (name, f, threshold)) in lines.iter().enumerate() {
        let style = |c: RGBColor| {
            if k == 0 {
                c.stroke_width(2)
            } else {
                c.stroke_width(1)
            }
        };
        for (run, colour, label) in [(with, ON, "on"), (without, OFF, "off")] {
            chart
                .draw_series(LineSeries::new(
                    run.samples.iter().map(|s| (s.t, f(s))),
                    style(colour),
                ))?
                .label(format!("{name}, constraints {label}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        if threshold.is_finite() {
            let t = *threshold;
            chart
                .draw_series(LineSeries::new(
                    [(0.0, t), (t_end, t)],
                    BLACK.stroke_width(1),
                ))?
                .label(format!("{name}: threshold {t} mm"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        }
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}

fn image_path(with: &Run, without: &Run, path: &Path) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let (w, h) = (2048.0, 1088.0);
    let mut chart = ChartBuilder::on(&root)
        .caption("instrument tip in the image", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        // Image v grows downwards.
        .build_cartesian_2d(0.0..w, h..0.0)?;
    chart
        .configure_mesh()
        .x_desc("u [px]")
        .y_desc("v [px]")
        .draw()?;
    let m = scene::VIEW_MARGIN;
    chart
        .draw_series(LineSeries::new(
            [(m, m), (w - m, m), (w - m, h - m), (m, h - m), (m, m)],
            BLACK.stroke_width(1),
        ))?
        .label("keep-in-view margin")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    for (run, colour, label) in [(with, ON, "on"), (without, OFF, "off")] {
        chart
            .draw_series(LineSeries::new(
                run.samples
                    .iter()
                    .filter(|s| s.pixel[0].is_finite())
                    .map(|s| (s.pixel[0].clamp(0.0, w), s.pixel[1].clamp(0.0, h))),
                colour,
            ))?
            .label(format!("constraints {label}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}
