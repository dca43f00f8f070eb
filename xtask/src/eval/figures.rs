//! The evaluation's figures, drawn with plotters on a bitmap. Text uses the
//! DejaVu Sans font embedded in the binary (`xtask/assets`), so no system
//! font library is needed.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, ensure};
use plotters::prelude::*;
use plotters::style::FontStyle;
use vistr_data::{Angles, Run};
use vistr_detect::{EstimatorFit, TrainingRun};

use super::Method;
use super::score::RunScores;

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const COLORS: [RGBColor; 14] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
    RGBColor(128, 0, 0),
    RGBColor(0, 100, 0),
    RGBColor(0, 0, 0),
];

/// Registers the embedded font once.
fn font() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    ensure!(ok, "the embedded font does not load");
    Ok(())
}

/// Draws to `<out>/<name>` through a temporary file renamed into place.
fn draw(
    out: &Path,
    name: &str,
    size: (u32, u32),
    paint: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<()>,
) -> Result<PathBuf> {
    font()?;
    let path = out.join(name);
    let tmp = out.join(format!(".{name}.tmp.png"));
    let drawn = || -> Result<()> {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE)?;
        paint(&root)?;
        root.present()?;
        Ok(())
    };
    drawn().with_context(|| format!("cannot draw {}", path.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// Mean and 2.5–97.5 % band over runs, per frame, of joint `j` (degrees).
fn band(series: &[&[f64]], frames: usize, joints: usize, j: usize) -> Vec<(f64, f64, f64)> {
    (0..frames)
        .map(|t| {
            let mut v: Vec<f64> = series.iter().map(|s| s[t * joints + j].to_degrees()).collect();
            v.sort_by(f64::total_cmp);
            let q = |p: f64| {
                let x = p * (v.len() - 1) as f64;
                let (i, f) = (x.floor() as usize, x - x.floor());
                v[i] + f * (v[(i + 1).min(v.len() - 1)] - v[i])
            };
            (v.iter().sum::<f64>() / v.len() as f64, q(0.025), q(0.975))
        })
        .collect()
}

/// Measured vs TR vs CNN angles per joint over a cycle (out-of-sample estimates of the fit runs).
pub fn angles(out: &Path, runs: &[TrainingRun], fitted: [&EstimatorFit; 2], names: &[String]) -> Result<PathBuf> {
    let j = names.len();
    let frames = runs.iter().map(TrainingRun::frames).min().unwrap_or(0);
    let measured: Vec<&[f64]> = runs.iter().map(|r| r.reported.as_slice()).collect();
    let tr: Vec<&[f64]> = fitted[0].out_of_sample.iter().flatten().map(Angles::as_slice).collect();
    let cnn: Vec<&[f64]> = fitted[1].out_of_sample.iter().flatten().map(Angles::as_slice).collect();
    draw(out, "angles.png", (1800, 1000), |root| {
        let (title, body) = root.split_vertically(40);
        title.titled("Joint angles over a cycle: measured (reported, black), TR (blue) and CNN (red) out of sample; mean and 2.5-97.5% band over the fit runs", ("sans-serif", 22))?;
        let panels = body.split_evenly((2, j.div_ceil(2)));
        for (c, panel) in panels.iter().enumerate().take(j) {
            let series = [("measured", &measured, BLACK), ("TR", &tr, COLORS[0]), ("CNN", &cnn, COLORS[1])];
            let bands: Vec<Vec<(f64, f64, f64)>> = series.iter().map(|(_, s, _)| band(s, frames, j, c)).collect();
            let (lo, hi) = bands
                .iter()
                .flatten()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), b| (lo.min(b.1), hi.max(b.2)));
            let pad = 0.05 * (hi - lo).max(1e-3);
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("joint {}", names[c]), ("sans-serif", 20))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..frames as f64, (lo - pad)..(hi + pad))?;
            chart.configure_mesh().x_desc("frame in cycle").y_desc("degrees").label_style(("sans-serif", 14)).draw()?;
            // The title names the colours: a legend box would cover the curves.
            for ((_, _, color), b) in series.iter().zip(&bands) {
                let fill = color.mix(0.15);
                chart.draw_series(std::iter::once(Polygon::new(
                    b.iter()
                        .enumerate()
                        .map(|(t, x)| (t as f64, x.2))
                        .chain(b.iter().enumerate().rev().map(|(t, x)| (t as f64, x.1)))
                        .collect::<Vec<_>>(),
                    fill.filled(),
                )))?;
                chart.draw_series(LineSeries::new(
                    b.iter().enumerate().map(|(t, x)| (t as f64, x.0)),
                    color.stroke_width(2),
                ))?;
            }
        }
        Ok(())
    })
}

/// Per-joint residuals with the predictive mean and ±2σ band, and the
/// statistic with the threshold and the onset, for one run, two methods side by side.
pub fn residuals(
    out: &Path,
    run: &Run,
    scores: &RunScores,
    methods: &[(usize, &Method)],
    names: &[String],
    name: &str,
) -> Result<PathBuf> {
    let onset = run.info().attack().map_or(0, |a| a.onset_frame);
    // One attacked cycle and a little of the clean one before it.
    let cycle = run.len() / run.info().cycles.max(1);
    let (from, to) = (onset.saturating_sub(cycle / 10), (onset + cycle + cycle / 10).min(run.len()));
    let j = names.len();
    draw(out, name, (1800, 1600), |root| {
        let (title, body) = root.split_vertically(40);
        title.titled(&format!("{}: residual (black), predictive mean and ±2σ (colour), statistic and threshold; onset at frame {onset}", run.id()), ("sans-serif", 22))?;
        let columns = body.split_evenly((1, methods.len()));
        for (position, ((m, method), column)) in methods.iter().zip(&columns).enumerate() {
            let rows = column.split_evenly((j + 1, 1));
            let series = &scores.methods[*m].series;
            let color = COLORS[position % COLORS.len()];
            for c in 0..j {
                let points: Vec<(f64, f64, f64, f64)> = (from..to)
                    .filter_map(|k| {
                        let s = &series[k];
                        Some((k as f64, s.residual.as_ref()?[c], s.mean.as_ref()?[c], s.sd.as_ref()?[c]))
                    })
                    .collect();
                let (lo, hi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.1).min(p.2 - 2.0 * p.3), hi.max(p.1).max(p.2 + 2.0 * p.3))
                });
                if !lo.is_finite() {
                    continue;
                }
                let mut chart = ChartBuilder::on(&rows[c])
                    .caption(
                        if c == 0 {
                            format!("{} — joint {}", method.name(), names[c])
                        } else {
                            format!("joint {}", names[c])
                        },
                        ("sans-serif", 16),
                    )
                    .margin(4)
                    .x_label_area_size(20)
                    .y_label_area_size(55)
                    .build_cartesian_2d(from as f64..to as f64, lo..hi)?;
                chart.configure_mesh().y_desc("deg").label_style(("sans-serif", 12)).draw()?;
                chart.draw_series(std::iter::once(Polygon::new(
                    points
                        .iter()
                        .map(|p| (p.0, p.2 + 2.0 * p.3))
                        .chain(points.iter().rev().map(|p| (p.0, p.2 - 2.0 * p.3)))
                        .collect::<Vec<_>>(),
                    color.mix(0.2).filled(),
                )))?;
                chart.draw_series(LineSeries::new(points.iter().map(|p| (p.0, p.2)), color.stroke_width(1)))?;
                chart.draw_series(LineSeries::new(points.iter().map(|p| (p.0, p.1)), BLACK.stroke_width(1)))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(onset as f64, lo), (onset as f64, hi)],
                    RED.stroke_width(1),
                )))?;
            }
            let threshold = method.detector.threshold().value;
            let stats: Vec<(f64, f64)> =
                (from..to).filter_map(|k| Some((k as f64, series[k].statistic?.max(1e-2)))).collect();
            // Headroom above the threshold, so that its line is not read as the frame.
            let top = stats.iter().map(|s| s.1).fold(threshold * 5.0, f64::max);
            let mut chart = ChartBuilder::on(&rows[j])
                .caption("tested statistic (log scale) and threshold (thick black)", ("sans-serif", 16))
                .margin(4)
                .x_label_area_size(30)
                .y_label_area_size(55)
                .build_cartesian_2d(from as f64..to as f64, (1e-2f64..top).log_scale())?;
            chart.configure_mesh().x_desc("frame").label_style(("sans-serif", 12)).draw()?;
            chart.draw_series(LineSeries::new(stats, color.stroke_width(1)))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(from as f64, threshold), (to as f64, threshold)],
                BLACK.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(onset as f64, 1e-2), (onset as f64, top)],
                RED.stroke_width(1),
            )))?;
        }
        Ok(())
    })
}

/// Alarm frequency on false-data frames and delay from the deviation per method and replay severity.
pub fn alarms(
    out: &Path,
    severities: &[f64],
    frequency: &[Vec<f64>],
    delay: &[Vec<f64>],
    false_alarm: &[f64],
    methods: &[&str],
) -> Result<PathBuf> {
    draw(out, "alarms.png", (1600, 700), |root| {
        let (title, body) = root.split_vertically(40);
        title.titled("Constant replays: alarm frequency on false-data frames (dashes: each method's false-alarm rate) and mean delay", ("sans-serif", 20))?;
        let (left, right) = body.split_horizontally(800);
        let groups = severities.len() as f64;
        let width = 0.8 / methods.len() as f64;
        for (panel, values, label, is_frequency) in [
            (&left, frequency, "alarm frequency on false-data frames", true),
            (&right, delay, "mean delay from the first false-data frame (frames, censored)", false),
        ] {
            // A frequency's axis ends at 1; the delays' panel carries the one
            // legend, with headroom for it above the bars.
            let y_max = if is_frequency {
                1.05
            } else {
                let top = values.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
                (top * (1.0 + 0.1 * methods.len() as f64)).max(1e-3)
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(label, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..groups, 0f64..y_max)?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(severities.len() * 2 + 1)
                .x_label_formatter(&|x| {
                    let i = (x - 0.5).round();
                    if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < severities.len() {
                        format!("{} cm", severities[i as usize])
                    } else {
                        String::new()
                    }
                })
                .label_style(("sans-serif", 14))
                .draw()?;
            for (m, name) in methods.iter().enumerate() {
                let color = COLORS[m % COLORS.len()];
                chart
                    .draw_series(values[m].iter().enumerate().map(|(g, &v)| {
                        let x0 = g as f64 + 0.1 + m as f64 * width;
                        Rectangle::new([(x0, 0.0), (x0 + width * 0.9, v)], color.filled())
                    }))?
                    .label(*name)
                    .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], color.filled()));
                if is_frequency {
                    let far = false_alarm[m];
                    chart.draw_series((0..severities.len()).map(|g| {
                        let x0 = g as f64 + 0.1 + m as f64 * width;
                        PathElement::new(vec![(x0, far), (x0 + width * 0.9, far)], BLACK.stroke_width(2))
                    }))?;
                }
            }
            if is_frequency {
                continue;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()?;
        }
        Ok(())
    })
}
