//! `trial.png`: the population's distributions of the key figures, the
//! control modes side by side (empirical CDFs: the share of runs at or below
//! each value), drawn from the columns of `trial.parquet`.

use anyhow::Result;
use onboard::params::ControlModeParam;
use plotters::prelude::*;
use std::path::Path;

/// The figures drawn, in panel order.
const PANELS: [(&str, &str); 6] = [
    ("m_err_pct", "M error (%)"),
    ("k_err_pct", "K error (%)"),
    ("slope_rmse_deg", "slope RMSE (deg)"),
    ("level_speed_mps", "level cruising speed (m/s)"),
    ("max_speed_mps", "top speed (m/s)"),
    ("effort_ratio", "effort uphill / level"),
];

const COLORS: [RGBColor; 3] = [
    RGBColor(200, 30, 30),
    RGBColor(30, 90, 200),
    RGBColor(90, 90, 90),
];

/// Points along each curve: the share of runs at or below each of this
/// many values evenly over the panel's range, counted in one pass of the
/// column (a 500-pixel panel draws no finer; memory flat in the runs).
const STEPS: usize = 2000;

/// Draw `trial.png` at `path` from the figures' columns (`column` feeds
/// every run's value of `MODE_FIGURE` once a call).
pub fn draw(
    path: &Path,
    modes: &[ControlModeParam],
    column: &mut super::rows::Columns,
) -> Result<()> {
    let root = BitMapBackend::new(path, (1500, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 3));
    for ((name, label), area) in PANELS.iter().zip(&areas) {
        let names: Vec<String> = modes
            .iter()
            .map(|m| format!("{}_{name}", m.name()))
            .collect();
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for n in &names {
            column(n, &mut |x| {
                if x.is_finite() {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            })?;
        }
        // The values are finite: a flat distribution has nothing to draw.
        if hi <= lo {
            continue;
        }
        let width = (hi - lo) / STEPS as f64;
        let mut curves: Vec<(ControlModeParam, Vec<(f64, f64)>)> = Vec::new();
        for (mode, n) in modes.iter().zip(&names) {
            let mut bins = vec![0u64; STEPS];
            let mut count = 0u64;
            column(n, &mut |x| {
                if x.is_finite() {
                    let b = (((x - lo) / width) as usize).min(STEPS - 1);
                    bins[b] += 1;
                    count += 1;
                }
            })?;
            if count == 0 {
                continue;
            }
            let mut below = 0u64;
            let points = bins
                .iter()
                .enumerate()
                .map(|(b, c)| {
                    below += c;
                    (lo + (b + 1) as f64 * width, below as f64 / count as f64)
                })
                .collect();
            curves.push((*mode, points));
        }
        let mut c = ChartBuilder::on(area)
            .caption(*label, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(lo..hi, 0.0..1.0)?;
        c.configure_mesh()
            .y_desc("share of runs")
            .label_style(("sans-serif", 14))
            .draw()?;
        for (mode, points) in &curves {
            let color = COLORS[modes.iter().position(|m| m == mode).unwrap_or(0) % 3];
            c.draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))?
            .label(mode.name())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
