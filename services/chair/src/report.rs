//! `chair report RUN_DIR`: the paper's figures from any run's `ticks.csv`
//! (and `summary.json`), as PNG files in the run's folder:
//!
//! - `fig8-estimation.png`: slope and acceleration estimates against truth;
//! - `fig9-adaptive.png`: tracking of the level-ground reference and the
//!   parameter estimates against their true values;
//! - `fig10-hands-free.png`: position, speed, hands and brake (the hold);
//! - `effort.png`: effort on level ground and uphill for each control mode
//!   (scenarios that define both windows).

use anyhow::{Context, Result, bail};
use chair_config::ChairConfig;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// The columns of `ticks.csv`, by name.
struct Ticks {
    cols: HashMap<String, Vec<f64>>,
}

impl Ticks {
    fn read(path: &Path) -> Result<Self> {
        let mut r =
            csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
        let names: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
        let mut cols: HashMap<String, Vec<f64>> =
            names.iter().map(|n| (n.clone(), Vec::new())).collect();
        for (i, rec) in r.records().enumerate() {
            let rec = rec.with_context(|| format!("{} row {}", path.display(), i + 2))?;
            for (n, v) in names.iter().zip(rec.iter()) {
                // Missing parts of a faulty tick are NaN: drawn as gaps.
                cols.get_mut(n)
                    .expect("named")
                    .push(v.trim().parse().unwrap_or(f64::NAN));
            }
        }
        if cols.get("t_s").is_none_or(|t| t.len() < 2) {
            bail!("{}: no ticks (or no t_s column)", path.display());
        }
        Ok(Self { cols })
    }

    fn col(&self, name: &str) -> Result<&[f64]> {
        self.cols
            .get(name)
            .map(Vec::as_slice)
            .with_context(|| format!("ticks.csv has no column {name}"))
    }

    fn xy(&self, name: &str) -> Result<Vec<(f64, f64)>> {
        let t = self.col("t_s")?;
        Ok(t.iter()
            .zip(self.col(name)?)
            .map(|(a, b)| (*a, *b))
            .collect())
    }
}

/// One line of a panel.
struct Line<'a> {
    label: &'a str,
    points: Vec<(f64, f64)>,
    color: RGBColor,
}

const TRUTH: RGBColor = RGBColor(0, 0, 0);
const ESTIMATE: RGBColor = RGBColor(220, 40, 40);
const OTHER: RGBColor = RGBColor(60, 110, 200);
const FOURTH: RGBColor = RGBColor(40, 160, 80);

/// A time-series panel with its own y range, axis labels and legend.
fn panel(area: &Area, title: &str, y_label: &str, lines: &[Line]) -> Result<()> {
    let finite = |f: fn(&(f64, f64)) -> f64| {
        lines
            .iter()
            .flat_map(move |l| l.points.iter().map(f))
            .filter(|v| v.is_finite())
    };
    let (x0, x1) = finite(|p| p.0).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (mut y0, mut y1) = finite(|p| p.1).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !y0.is_finite() {
        (y0, y1) = (-1.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.08).max(1e-6);
    let mut c = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))?;
    c.configure_mesh()
        .light_line_style(WHITE)
        .x_desc("time (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .draw()?;
    for l in lines {
        let color = l.color;
        // Split at NaN so gaps stay gaps.
        let mut segment = Vec::new();
        let mut segments = Vec::new();
        for p in &l.points {
            if p.1.is_finite() {
                segment.push(*p);
            } else if !segment.is_empty() {
                segments.push(std::mem::take(&mut segment));
            }
        }
        segments.push(segment);
        let mut first = true;
        for s in segments {
            let series = c.draw_series(LineSeries::new(s, color.stroke_width(2)))?;
            if first {
                series.label(l.label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
                first = false;
            }
        }
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}

fn line<'a>(label: &'a str, points: Vec<(f64, f64)>, color: RGBColor) -> Line<'a> {
    Line {
        label,
        points,
        color,
    }
}

fn figure(path: &Path, rows: usize, draw: impl FnOnce(&[Area]) -> Result<()>) -> Result<()> {
    let root = BitMapBackend::new(path, (1200, 330 * rows as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((rows, 1));
    draw(&areas)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// One signal as recorded and as replayed (`chair replay`), with their
/// difference below.
pub fn overlay(
    path: &Path,
    signal: &str,
    unit: &str,
    recorded: Vec<(f64, f64)>,
    replayed: Vec<(f64, f64)>,
) -> Result<()> {
    let diff: Vec<(f64, f64)> = recorded
        .iter()
        .zip(&replayed)
        .map(|(a, b)| (b.0, b.1 - a.1))
        .collect();
    figure(path, 2, |a| {
        panel(
            &a[0],
            &format!("{signal}: recorded and replayed"),
            unit,
            &[
                line("recorded", recorded, TRUTH),
                line("replayed", replayed, ESTIMATE),
            ],
        )?;
        panel(
            &a[1],
            &format!("{signal}: replayed - recorded"),
            unit,
            &[line("difference", diff, OTHER)],
        )
    })
}

/// Write the figures of `run_dir`; returns the files written.
pub fn report(run_dir: &Path, cfg: &ChairConfig, font: &Path) -> Result<Vec<PathBuf>> {
    plotfont::register(font)?;
    let t = Ticks::read(&run_dir.join("ticks.csv"))?;
    let mut out = Vec::new();

    let fig8 = run_dir.join("fig8-estimation.png");
    figure(&fig8, 2, |a| {
        panel(
            &a[0],
            "Fig. 8 (a): slope",
            "slope (deg)",
            &[
                line("inclinometer (raw)", t.xy("slope_raw_deg")?, OTHER),
                line("true", t.xy("slope_deg")?, TRUTH),
                line("estimate", t.xy("slope_est_deg")?, ESTIMATE),
            ],
        )?;
        panel(
            &a[1],
            "Fig. 8 (b): acceleration",
            "acceleration (m/s^2)",
            &[
                line("true", t.xy("a_mps2")?, TRUTH),
                line("estimate", t.xy("accel_est_mps2")?, ESTIMATE),
            ],
        )
    })?;
    out.push(fig8);

    let ch = &cfg.chair;
    let flat =
        |v: f64| -> Result<Vec<(f64, f64)>> { Ok(t.col("t_s")?.iter().map(|x| (*x, v)).collect()) };
    let fig9 = run_dir.join("fig9-adaptive.png");
    figure(&fig9, 5, |a| {
        panel(
            &a[0],
            "Fig. 9 (a): position and the level-ground reference",
            "position (m)",
            &[
                line("chair", t.xy("x_m")?, TRUTH),
                line("reference x_d", t.xy("x_d_m")?, ESTIMATE),
            ],
        )?;
        panel(
            &a[1],
            "Fig. 9 (b): tracking error e = x - x_d",
            "error (m)",
            &[line("e", t.xy("e_m")?, ESTIMATE)],
        )?;
        panel(
            &a[2],
            "Fig. 9 (c): mass estimate",
            "M (kg)",
            &[
                line("true M", flat(ch.mass_kg)?, TRUTH),
                line("estimate", t.xy("m_hat_kg")?, ESTIMATE),
            ],
        )?;
        panel(
            &a[3],
            "Fig. 9 (d): viscous friction estimate",
            "K (N s/m)",
            &[
                line("true K", flat(ch.viscous_nspm)?, TRUTH),
                line("estimate", t.xy("k_hat_nspm")?, ESTIMATE),
            ],
        )?;
        panel(
            &a[4],
            "Fig. 9 (e): rolling friction estimate",
            "mu M (kg)",
            &[
                line("true mu M", flat(ch.rolling_mu * ch.mass_kg)?, TRUTH),
                line("estimate", t.xy("mu_m_hat_kg")?, ESTIMATE),
            ],
        )
    })?;
    out.push(fig9);

    let fig10 = run_dir.join("fig10-hands-free.png");
    figure(&fig10, 3, |a| {
        panel(
            &a[0],
            "Fig. 10 (a): position",
            "position (m)",
            &[line("chair", t.xy("x_m")?, TRUTH)],
        )?;
        panel(
            &a[1],
            "Fig. 10 (b): speed",
            "speed (m/s)",
            &[
                line("true", t.xy("v_mps")?, TRUTH),
                line("estimate", t.xy("speed_est_mps")?, ESTIMATE),
            ],
        )?;
        panel(
            &a[2],
            "Fig. 10 (c): hands on the rims, brake closed, rim torque",
            "on (1) / off (0); torque / 50 N m",
            &[
                line("hands on", t.xy("hands_on")?, OTHER),
                line("brake", t.xy("applied_brake")?, ESTIMATE),
                line(
                    "rim torque, both / 50 N m",
                    t.col("t_s")?
                        .iter()
                        .zip(t.col("tau_h_left_nm")?.iter().zip(t.col("tau_h_right_nm")?))
                        .map(|(x, (l, r))| (*x, (l + r) / 50.0))
                        .collect(),
                    FOURTH,
                ),
            ],
        )
    })?;
    out.push(fig10);

    if let Some(effort) = effort_chart(run_dir)? {
        out.push(effort);
    }
    Ok(out)
}

/// Level and uphill effort of every mode, from `summary.json`, when the
/// scenario defines both windows.
fn effort_chart(run_dir: &Path) -> Result<Option<PathBuf>> {
    let path = run_dir.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let s: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let modes: Vec<(String, f64, f64)> = s["modes"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|m| {
            let m = m.as_str()?;
            let e = &s["by_mode"][m]["effort"];
            Some((
                m.to_string(),
                e["level_rms_nm"].as_f64()?,
                e["uphill_rms_nm"].as_f64()?,
            ))
        })
        .collect();
    if modes.is_empty() {
        return Ok(None);
    }
    let out = run_dir.join("effort.png");
    let file = out.clone();
    let root = BitMapBackend::new(&file, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let top = modes.iter().map(|m| m.1.max(m.2)).fold(0.0, f64::max) * 1.2;
    let n = modes.len();
    let mut c = ChartBuilder::on(&root)
        .caption(
            "Effort: RMS rim torque per stroke, level against uphill",
            ("sans-serif", 22),
        )
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d((0..n.saturating_sub(1)).into_segmented(), 0.0..top)?;
    c.configure_mesh()
        .disable_x_mesh()
        .light_line_style(WHITE)
        .y_desc("RMS rim torque (N m)")
        .x_desc("control mode")
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => modes.get(*i).map_or(String::new(), |m| m.0.clone()),
            _ => String::new(),
        })
        .label_style(("sans-serif", 16))
        .draw()?;
    for (k, (label, color)) in [("level", OTHER), ("uphill", ESTIMATE)]
        .into_iter()
        .enumerate()
    {
        c.draw_series(modes.iter().enumerate().map(|(i, m)| {
            let v = if k == 0 { m.1 } else { m.2 };
            let mut bar = Rectangle::new(
                [
                    (SegmentValue::Exact(i), 0.0),
                    (SegmentValue::Exact(i + 1), v),
                ],
                color.filled(),
            );
            // Two bars side by side in each mode's segment.
            if k == 0 {
                bar.set_margin(0, 0, 40, 150);
            } else {
                bar.set_margin(0, 0, 150, 40);
            }
            bar
        }))?
        .label(label)
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], color.filled()));
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    root.present()?;
    drop(root);
    Ok(Some(out))
}
