//! SVG plots for `reproduce` and `train` (plotters, SVG backend).

use anyhow::{Context, Result};
use plotters::prelude::*;
use std::path::Path;

/// One bar: label, value, an optional interval drawn as a whisker, and the
/// paper's figure drawn as a marker beside it.
pub(crate) struct Bar {
    pub(crate) label: String,
    pub(crate) value: f64,
    pub(crate) interval: Option<(f64, f64)>,
    /// The paper's figure for the same condition, same unit.
    pub(crate) paper: Option<f64>,
    /// Colour group (0 = SPACE / adapter, 1 = baseline, 2 = other).
    pub(crate) group: usize,
}

const COLOURS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(127, 127, 127),
];

/// A horizontal bar chart (one row per bar), values in `0..x_max` (widened
/// to show every paper marker and whisker); the y-label area is sized to
/// the longest label so no tick label is clipped.
pub(crate) fn bars(
    path: &Path,
    title: &str,
    x_label: &str,
    x_max: f64,
    bars: &[Bar],
) -> Result<()> {
    let x_max = bars
        .iter()
        .flat_map(|b| [b.paper, b.interval.map(|i| i.1)])
        .flatten()
        .filter(|v| v.is_finite())
        .fold(x_max, |m, v| m.max(v * 1.05));
    let longest = bars
        .iter()
        .map(|b| b.label.chars().count())
        .max()
        .unwrap_or(0) as u32;
    let label_area = (8 * longest + 24).clamp(120, 520);
    let height = 80 + 28 * bars.len() as u32;
    let root = SVGBackend::new(path, (label_area + 480, height)).into_drawing_area();
    root.fill(&WHITE).context("plot")?;
    let n = bars.len() as i32;
    let any_paper = bars.iter().any(|b| b.paper.is_some());
    let x_desc = if any_paper {
        format!("{x_label}   (bar: simulation with its 95 % interval; ◆: the paper)")
    } else {
        format!("{x_label}   (bar: simulation with its 95 % interval)")
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(label_area)
        .build_cartesian_2d(0.0..x_max, (0..(n - 1).max(1)).into_segmented())
        .context("plot")?;
    let labels: Vec<String> = bars.iter().map(|b| b.label.clone()).collect();
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_desc(x_desc)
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
        if let Some(p) = b.paper.filter(|p| p.is_finite()) {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    diamond(p, row, x_max),
                    BLACK.filled(),
                )))
                .context("plot")?;
        }
    }
    root.present().context("plot")?;
    Ok(())
}

/// A diamond marker at `x` on bar row `row`: as tall as the row, 3 % of
/// the axis wide.
fn diamond(x: f64, row: i32, x_max: f64) -> Vec<(f64, SegmentValue<i32>)> {
    let dx = 0.015 * x_max;
    vec![
        (x - dx, SegmentValue::CenterOf(row)),
        (x, SegmentValue::Exact(row)),
        (x + dx, SegmentValue::CenterOf(row)),
        (x, SegmentValue::Exact(row + 1)),
    ]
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

/// One rollout's paths for [`rollout_paths`]: per tick, the TCP position and
/// the object's centre, base frame, m (`[tcp x, y, z, object x, y, z]`).
pub(crate) struct RolloutPath<'a> {
    pub(crate) path: &'a [[f64; 6]],
    pub(crate) success: bool,
}

impl<'a> RolloutPath<'a> {
    /// The paths of the rollouts of `outcomes` that traced one.
    pub(crate) fn of(
        outcomes: &'a [space_sim::tasks::rollout::RolloutOutcome],
    ) -> Vec<RolloutPath<'a>> {
        outcomes
            .iter()
            .filter(|o| !o.path_trace.is_empty())
            .map(|o| RolloutPath {
                path: &o.path_trace,
                success: o.success,
            })
            .collect()
    }
}

/// Success green, failure red.
const OUTCOME: [RGBColor; 2] = [RGBColor(44, 160, 44), RGBColor(214, 39, 40)];

/// Top (x–y) and side (x–z) views of every rollout's TCP path (solid) and
/// object path (thin), coloured by outcome, each start marked with a dot;
/// axes in cm, both views on one x scale.
pub(crate) fn rollout_paths(path: &Path, title: &str, rollouts: &[RolloutPath<'_>]) -> Result<()> {
    let root = SVGBackend::new(path, (1000, 460)).into_drawing_area();
    root.fill(&WHITE).context("plot")?;
    let (head, body) = root.split_vertically(36);
    head.draw(&Text::new(
        format!(
            "{title}: {} of {} succeeded (green; failed red). TCP thick, object thin, starts dotted",
            rollouts.iter().filter(|r| r.success).count(),
            rollouts.len()
        ),
        (12, 10),
        ("sans-serif", 16),
    ))
    .context("plot")?;
    let cm = |v: f64| 100.0 * v;
    let range = |axes: &[usize]| {
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for r in rollouts {
            for p in r.path {
                for &a in axes {
                    if p[a].is_finite() {
                        lo = lo.min(cm(p[a]));
                        hi = hi.max(cm(p[a]));
                    }
                }
            }
        }
        if lo > hi {
            (0.0, 1.0)
        } else {
            let pad = ((hi - lo) * 0.05).max(0.5);
            (lo - pad, hi + pad)
        }
    };
    let x = range(&[0, 3]);
    let panels = body.split_evenly((1, 2));
    for (panel, (second, name)) in panels.iter().zip([(1usize, "y"), (2, "z")]) {
        let y = range(&[second, second + 3]);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                if second == 1 { "top view" } else { "side view" },
                ("sans-serif", 15),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .context("plot")?;
        chart
            .configure_mesh()
            .x_desc("x (base), cm")
            .y_desc(format!("{name} (base), cm"))
            .draw()
            .context("plot")?;
        for r in rollouts {
            let colour = OUTCOME[usize::from(!r.success)];
            let tcp = r.path.iter().map(|p| (cm(p[0]), cm(p[second])));
            chart
                .draw_series(LineSeries::new(tcp, colour.mix(0.7).stroke_width(2)))
                .context("plot")?;
            let obj = r.path.iter().map(|p| (cm(p[3]), cm(p[second + 3])));
            chart
                .draw_series(LineSeries::new(obj, colour.mix(0.5).stroke_width(1)))
                .context("plot")?;
            if let Some(p) = r.path.first() {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (cm(p[0]), cm(p[second])),
                        3,
                        colour.filled(),
                    )))
                    .context("plot")?;
            }
        }
    }
    root.present().context("plot")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bar chart shows every label whole (the label area grows with the
    /// longest), a whisker per interval, and a diamond for each paper
    /// figure, with the x range widened to hold a paper figure past the
    /// simulated values.
    #[test]
    fn bars_show_paper_markers_intervals_and_whole_labels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bars.svg");
        let long = "beyond the paper: offline + RLS (λ = 0.99), a long label";
        let bars_in = [
            Bar {
                label: "random".into(),
                value: 6.3,
                interval: Some((5.0, 7.5)),
                paper: Some(6.39),
                group: 0,
            },
            Bar {
                label: long.into(),
                value: 46.3,
                interval: Some((40.0, 52.0)),
                paper: Some(143.94),
                group: 1,
            },
            Bar {
                label: "no paper".into(),
                value: 10.0,
                interval: None,
                paper: None,
                group: 2,
            },
        ];
        bars(&path, "test", "mm", 50.0, &bars_in).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.contains(long), "the long label is written whole");
        assert!(svg.contains("◆: the paper"), "the legend names the marker");
        // two paper markers: filled polygons
        assert_eq!(svg.matches("<polygon").count(), 2, "{svg}");
        // the label area holds the longest label at 8 px per character
        let width: u32 = svg
            .split("width=\"")
            .nth(1)
            .and_then(|w| w.split('"').next())
            .and_then(|w| w.parse().ok())
            .unwrap();
        assert!(width >= 8 * long.chars().count() as u32 + 480, "{width}");
        // the axis reaches past the paper's 143.94 mm
        let ticks: Vec<f64> = svg
            .split("</text>")
            .filter_map(|t| t.rsplit('>').next()?.trim().parse().ok())
            .collect();
        let top = ticks.iter().cloned().fold(0.0, f64::max);
        assert!(top >= 140.0, "x axis ends at {top}: {ticks:?}");
    }

    #[test]
    fn rollout_paths_draw_both_views_coloured_by_outcome() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("paths.svg");
        let a: Vec<[f64; 6]> = (0..20)
            .map(|k| {
                let t = k as f64 / 19.0;
                [0.3 + 0.2 * t, 0.1 * t, 0.3 - 0.2 * t, 0.5, 0.0, 0.02]
            })
            .collect();
        let b: Vec<[f64; 6]> = a
            .iter()
            .map(|p| [p[0], -p[1], p[2], 0.5, 0.1, 0.02])
            .collect();
        rollout_paths(
            &file,
            "pnp-box",
            &[
                RolloutPath {
                    path: &a,
                    success: true,
                },
                RolloutPath {
                    path: &b,
                    success: false,
                },
            ],
        )
        .unwrap();
        let svg = std::fs::read_to_string(&file).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"));
        for text in ["top view", "side view", "1 of 2 succeeded", "z (base), cm"] {
            assert!(svg.contains(text), "{text}");
        }
        assert!(
            svg.contains("#2CA02C") && svg.contains("#D62728"),
            "both outcome colours"
        );
        // no rollout: still a valid, empty plot
        rollout_paths(&file, "none", &[]).unwrap();
    }
}
