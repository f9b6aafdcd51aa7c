//! SVG plots for `reproduce` and `train` (plotters, SVG backend).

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

/// One validation point of [`training_curves`]: epochs trained, success
/// rate and its 95 % interval (all rates in [0, 1]).
pub(crate) struct SuccessPoint {
    pub(crate) epochs: f64,
    pub(crate) rate: f64,
    pub(crate) interval: (f64, f64),
}

/// The curves of a training run: training and validation loss per epoch
/// (x: epochs trained, y: loss on a log axis; non-positive or non-finite
/// losses are left out) and, when `success` is not empty, the validation
/// success with its interval on a second panel below.
pub(crate) fn training_curves(
    path: &Path,
    title: &str,
    train_loss: &[(f64, f64)],
    val_loss: &[(f64, f64)],
    success: &[SuccessPoint],
) -> Result<()> {
    let height = if success.is_empty() { 420 } else { 700 };
    let root = SVGBackend::new(path, (760, height)).into_drawing_area();
    root.fill(&WHITE).context("plot")?;
    let (top, bottom) = if success.is_empty() {
        (root.clone(), None)
    } else {
        let (t, b) = root.split_vertically(420);
        (t, Some(b))
    };
    let keep = |pts: &[(f64, f64)]| -> Vec<(f64, f64)> {
        pts.iter()
            .copied()
            .filter(|&(x, y)| x.is_finite() && y.is_finite() && y > 0.0)
            .collect()
    };
    let (train, val) = (keep(train_loss), keep(val_loss));
    let xs = train
        .iter()
        .chain(&val)
        .map(|p| p.0)
        .chain(success.iter().map(|p| p.epochs));
    let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (x0, x1) = if x0 > x1 {
        (0.0, 1.0)
    } else {
        (x0, x1.max(x0 + 1.0))
    };
    let ys = train.iter().chain(&val).map(|p| p.1);
    let (y0, y1) = ys.fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
    let (y0, y1) = if y0 > y1 {
        (1e-3, 1.0)
    } else {
        (y0 / 1.5, y1 * 1.5)
    };
    let mut chart = ChartBuilder::on(&top)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(70)
        // Labels at the powers of 2: a loss curve spans a decade or two.
        .build_cartesian_2d(x0..x1, (y0..y1).log_scale().base(2.0))
        .context("plot")?;
    chart
        .configure_mesh()
        .x_desc("epochs trained")
        .y_desc("loss (log scale)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| {
            if *v >= 0.01 {
                format!("{v:.3}")
            } else {
                format!("{v:.2e}")
            }
        })
        .draw()
        .context("plot")?;
    for (k, (label, points)) in [("training loss", &train), ("validation loss", &val)]
        .into_iter()
        .enumerate()
    {
        if points.is_empty() {
            continue;
        }
        let colour = COLOURS[k];
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                colour.stroke_width(2),
            ))
            .context("plot")?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .context("plot")?;
    if let Some(bottom) = bottom {
        let mut chart = ChartBuilder::on(&bottom)
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, 0.0..100.0)
            .context("plot")?;
        chart
            .configure_mesh()
            .x_desc("epochs trained")
            .y_desc("validation success, % (95 % CI)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .context("plot")?;
        let colour = COLOURS[0];
        chart
            .draw_series(LineSeries::new(
                success.iter().map(|p| (p.epochs, 100.0 * p.rate)),
                colour.stroke_width(2),
            ))
            .context("plot")?;
        chart
            .draw_series(
                success
                    .iter()
                    .map(|p| Circle::new((p.epochs, 100.0 * p.rate), 4, colour.filled())),
            )
            .context("plot")?;
        chart
            .draw_series(success.iter().map(|p| {
                PathElement::new(
                    vec![
                        (p.epochs, 100.0 * p.interval.0),
                        (p.epochs, 100.0 * p.interval.1),
                    ],
                    BLACK.stroke_width(1),
                )
            }))
            .context("plot")?;
    }
    root.present().context("plot")?;
    Ok(())
}
