//! SVG plots of the three-arm scene: both tips' image paths with the
//! margin and the dead-band, the horizon error, the shaft distances against
//! their threshold.

use std::error::Error;
use std::path::Path;

use plotters::prelude::*;

use crate::scene::{self, Run, Sample};

const SIZE: (u32, u32) = (900, 420);
const COLOURS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

fn find<'a>(runs: &'a [(&str, Run)], name: &str) -> Result<&'a Run, Box<dyn Error>> {
    runs.iter()
        .find(|(n, _)| *n == name)
        .map(|(_, r)| r)
        .ok_or_else(|| format!("no run `{name}`").into())
}

/// Writes `image_paths.svg`, `horizon.svg` and `distances.svg` into `out`.
pub fn all(runs: &[(&str, Run)], out: &Path) -> Result<(), Box<dyn Error>> {
    image_paths(
        &[
            ("calm", find(runs, "calm")?),
            ("without view rows", find(runs, "without_view_rows")?),
        ],
        &out.join("image_paths.svg"),
    )?;
    series(
        &[
            ("calm", find(runs, "calm")?),
            ("without horizon task", find(runs, "without_horizon")?),
        ],
        &out.join("horizon.svg"),
        "horizon error",
        "roll [deg]",
        &[("horizon", |s| s.horizon.to_degrees())],
        None,
    )?;
    series(
        &[
            ("calm", find(runs, "calm")?),
            ("without view rows", find(runs, "without_view_rows")?),
        ],
        &out.join("distances.svg"),
        "shaft-shaft surface distances",
        "distance [mm]",
        &[
            ("scope-A", |s| s.shafts[0] * 1e3),
            ("scope-B", |s| s.shafts[1] * 1e3),
            ("A-B", |s| s.shafts[2] * 1e3),
        ],
        Some(scene::SHAFT_SAFE * 1e3),
    )
}

type Line = (&'static str, fn(&Sample) -> f64);

fn series(
    runs: &[(&str, &Run)],
    path: &Path,
    caption: &str,
    y_desc: &str,
    lines: &[Line],
    threshold: Option<f64>,
) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let t_end = runs[0].1.samples.last().map_or(1.0, |s| s.t).max(scene::DT);
    let values = || {
        lines.iter().flat_map(|(_, f)| {
            runs.iter()
                .flat_map(move |(_, r)| r.samples.iter().map(f))
                .filter(|v| v.is_finite())
        })
    };
    let lo = values().fold(0.0, f64::min) * 1.1;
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
    let mut colour = 0;
    for (run_name, run) in runs {
        for (name, f) in lines {
            let c = COLOURS[colour % COLOURS.len()];
            colour += 1;
            chart
                .draw_series(LineSeries::new(
                    run.samples
                        .iter()
                        .map(|s| (s.t, f(s)))
                        .filter(|p| p.1.is_finite()),
                    c.stroke_width(1),
                ))?
                .label(format!("{name}, {run_name}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
    }
    if let Some(t) = threshold {
        chart
            .draw_series(LineSeries::new(
                [(0.0, t), (t_end, t)],
                BLACK.stroke_width(1),
            ))?
            .label(format!("safe distance {t} mm"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}

fn rectangle(cx: f64, cy: f64, hw: f64, hh: f64) -> [(f64, f64); 5] {
    [
        (cx - hw, cy - hh),
        (cx + hw, cy - hh),
        (cx + hw, cy + hh),
        (cx - hw, cy + hh),
        (cx - hw, cy - hh),
    ]
}

fn image_paths(runs: &[(&str, &Run)], path: &Path) -> Result<(), Box<dyn Error>> {
    let root = SVGBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let (w, h) = (2048.0, 1088.0);
    let mut chart = ChartBuilder::on(&root)
        .caption("both instrument tips in the image", ("sans-serif", 20))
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
            rectangle(w / 2.0, h / 2.0, w / 2.0 - m, h / 2.0 - m),
            BLACK.stroke_width(1),
        ))?
        .label("keep-in-view margin")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    let grey = RGBColor(128, 128, 128);
    chart
        .draw_series(LineSeries::new(
            rectangle(w / 2.0, h / 2.0, scene::DEAD_BAND[0], scene::DEAD_BAND[1]),
            grey.stroke_width(1),
        ))?
        .label("dead-band")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
    let mut colour = 0;
    for (run_name, run) in runs {
        for (k, tip) in ["A", "B"].iter().enumerate() {
            let c = COLOURS[colour % COLOURS.len()];
            colour += 1;
            chart
                .draw_series(LineSeries::new(
                    run.samples
                        .iter()
                        .filter(|s| s.pixel[k][0].is_finite())
                        .map(|s| (s.pixel[k][0].clamp(0.0, w), s.pixel[k][1].clamp(0.0, h))),
                    c,
                ))?
                .label(format!("tip {tip}, {run_name}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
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
