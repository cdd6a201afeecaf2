//! `trial.png`: the population's distributions of the key figures, the
//! control modes side by side (empirical CDFs: the share of runs at or below
//! each value).

use super::RunFigures;
use anyhow::Result;
use evaluation::trial::Sampled;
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

pub fn draw(
    path: &Path,
    modes: &[ControlModeParam],
    results: &[(Sampled, Vec<RunFigures>)],
) -> Result<()> {
    let root = BitMapBackend::new(path, (1500, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 3));
    for ((name, label), area) in PANELS.iter().zip(&areas) {
        let k = RunFigures::NAMES
            .iter()
            .position(|n| n == name)
            .expect("a figure of RunFigures");
        let curves: Vec<(ControlModeParam, Vec<f64>)> = modes
            .iter()
            .enumerate()
            .map(|(m, mode)| {
                let mut v: Vec<f64> = results
                    .iter()
                    .map(|(_, f)| f[m].values()[k])
                    .filter(|x| x.is_finite())
                    .collect();
                v.sort_by(f64::total_cmp);
                (*mode, v)
            })
            .filter(|(_, v)| !v.is_empty())
            .collect();
        let hi = curves
            .iter()
            .filter_map(|(_, v)| v.last().copied())
            .fold(f64::MIN, f64::max);
        let lo = curves
            .iter()
            .filter_map(|(_, v)| v.first().copied())
            .fold(f64::MAX, f64::min);
        // The values are finite: a flat distribution has nothing to draw.
        if curves.is_empty() || hi <= lo {
            continue;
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
        for (mode, v) in &curves {
            let color = COLORS[modes.iter().position(|m| m == mode).unwrap_or(0) % 3];
            let n = v.len() as f64;
            c.draw_series(LineSeries::new(
                v.iter().enumerate().map(|(i, x)| (*x, (i + 1) as f64 / n)),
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
