//! SVG plots for `reproduce` (plotters, SVG backend).

use anyhow::{Context, Result};
use plotters::prelude::*;
use std::path::Path;

/// One bar: label, value, and an optional interval drawn as a whisker.
pub(crate) struct Bar {
    pub(crate) label: String,
    pub(crate) value: f64,
    pub(crate) interval: Option<(f64, f64)>,
    /// Colour group (0 = SPACE / adapter, 1 = baseline, 2 = other).
    pub(crate) group: usize,
}

const COLOURS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(127, 127, 127),
];

/// A horizontal bar chart (one row per bar), values in `0..x_max`.
pub(crate) fn bars(
    path: &Path,
    title: &str,
    x_label: &str,
    x_max: f64,
    bars: &[Bar],
) -> Result<()> {
    let height = 80 + 28 * bars.len() as u32;
    let root = SVGBackend::new(path, (760, height)).into_drawing_area();
    root.fill(&WHITE).context("plot")?;
    let n = bars.len() as i32;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(300)
        .build_cartesian_2d(0.0..x_max, (0..(n - 1).max(1)).into_segmented())
        .context("plot")?;
    let labels: Vec<String> = bars.iter().map(|b| b.label.clone()).collect();
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_desc(x_label)
        .y_labels(bars.len())
        .y_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => labels
                .get((n - 1 - *i) as usize)
                .cloned()
                .unwrap_or_default(),
            _ => String::new(),
        })
        .draw()
        .context("plot")?;
    for (k, b) in bars.iter().enumerate() {
        let row = n - 1 - k as i32;
        let colour = COLOURS[b.group.min(2)];
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (0.0, SegmentValue::Exact(row)),
                    (b.value.min(x_max), SegmentValue::Exact(row + 1)),
                ],
                colour.mix(0.8).filled(),
            )))
            .context("plot")?;
        if let Some((lo, hi)) = b.interval {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![
                        (lo, SegmentValue::CenterOf(row)),
                        (hi.min(x_max), SegmentValue::CenterOf(row)),
                    ],
                    BLACK.stroke_width(2),
                )))
                .context("plot")?;
        }
    }
    root.present().context("plot")?;
    Ok(())
}

/// Line series `(label, points)` over a shared x axis.
pub(crate) fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<()> {
    let root = SVGBackend::new(path, (760, 420)).into_drawing_area();
    root.fill(&WHITE).context("plot")?;
    let pts = series.iter().flat_map(|s| s.1.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.1).max(1e-9);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
        .context("plot")?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .context("plot")?;
    // The first series is SPACE's colour, the second the baseline's.
    for (k, (label, points)) in series.iter().enumerate() {
        let colour = COLOURS[k % 3];
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                colour.stroke_width(2),
            ))
            .context("plot")?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .context("plot")?;
    root.present().context("plot")?;
    Ok(())
}
