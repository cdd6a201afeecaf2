//! `chair-emg`: effort from surface EMG, as the paper judged its assist.
//!
//! ```sh
//! chair-emg level=level.csv uphill-none=up0.csv uphill-adaptive=up1.csv \
//!     --grip adductor --effort triceps --png effort.png
//! ```
//!
//! Each CSV has a header: a time column (seconds) first, then one column per
//! channel, any sample rate. See the library for the method.

use anyhow::{Context, Result, bail};
use clap::Parser;
use emg::{Params, Selection, kept, strokes};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "chair-emg",
    version,
    about = "Per-stroke triceps EMG RMS over the propulsion phases found from the grip channel"
)]
struct Cli {
    /// NAME=FILE.csv, one per condition (the first is the reference)
    #[arg(required = true, value_parser = parse_condition)]
    conditions: Vec<(String, PathBuf)>,
    /// The grip channel (adductor pollicis): column name or 1-based index
    #[arg(long)]
    grip: String,
    /// The effort channel (triceps): column name or 1-based index
    #[arg(long)]
    effort: String,
    /// iEMG window, 1 to 1000 ms
    #[arg(long, default_value_t = 50.0, value_parser = window_ms)]
    window_ms: f64,
    /// Strokes dropped at the start
    #[arg(long, default_value_t = 1)]
    skip: usize,
    /// Strokes kept after them
    #[arg(long, default_value_t = 4)]
    keep: usize,
    /// Write a bar chart (mean and standard deviation per condition) here
    #[arg(long)]
    png: Option<PathBuf>,
    /// TrueType font for the chart's text
    #[arg(
        long,
        default_value = plotfont::DEFAULT_FONT
    )]
    font: PathBuf,
}

/// A window of 0 found 303 strokes in noise (issue 35): an integration
/// window from 1 ms (a few samples at the usual 1-2 kHz) to 1 s (longer
/// than a stroke's push).
fn window_ms(text: &str) -> Result<f64, String> {
    let ms: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if !(1.0..=1000.0).contains(&ms) {
        return Err(format!("must be 1 to 1000 ms, not {ms}"));
    }
    Ok(ms)
}

fn parse_condition(s: &str) -> Result<(String, PathBuf), String> {
    match s.split_once('=') {
        Some((n, f)) if !n.is_empty() && !f.is_empty() => Ok((n.to_string(), PathBuf::from(f))),
        _ => Err(format!("expected NAME=FILE.csv, got {s:?}")),
    }
}

fn main() -> std::process::ExitCode {
    lab::end(run(Cli::parse()))
}

/// Time column and the two named channels of a CSV.
fn read(
    path: &std::path::Path,
    grip: &str,
    effort: &str,
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let bytes = bounded::read(path, bounded::TEXT_MAX_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    let header = r.headers()?.clone();
    let col = |want: &str| -> Result<usize> {
        if let Ok(i) = want.parse::<usize>()
            && (1..=header.len()).contains(&i)
        {
            return Ok(i - 1);
        }
        header
            .iter()
            .position(|h| h.trim() == want)
            .with_context(|| {
                format!(
                    "{}: no column {want:?} (columns: {})",
                    path.display(),
                    header.iter().collect::<Vec<_>>().join(", ")
                )
            })
    };
    let (g, e) = (col(grip)?, col(effort)?);
    let (mut t, mut gv, mut ev) = (Vec::new(), Vec::new(), Vec::new());
    for (i, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{} row {}", path.display(), i + 2))?;
        let num = |j: usize| -> Result<f64> {
            bounded::finite_cell(path, i, j, rec.get(j)).map_err(anyhow::Error::msg)
        };
        t.push(num(0)?);
        gv.push(num(g)?);
        ev.push(num(e)?);
    }
    Ok((t, gv, ev))
}

/// A named condition and its verdict (the kept strokes' sigma_RMS, mean, SD).
struct Condition {
    name: String,
    verdict: emg::Condition,
}

fn run(cli: Cli) -> Result<()> {
    let p = Params {
        window_s: cli.window_ms * 1e-3,
        selection: Selection {
            skip: cli.skip,
            keep: cli.keep,
        },
        ..Params::default()
    };
    let mut out = Vec::new();
    for (name, path) in &cli.conditions {
        let (t, g, e) = read(path, &cli.grip, &cli.effort)?;
        let all =
            strokes(&t, &g, &e, &p).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let k = kept(&all, &p);
        if k.is_empty() {
            bail!(
                "{}: {} strokes found, none left after dropping {}",
                path.display(),
                all.len(),
                p.selection.skip
            );
        }
        println!(
            "{name}: {} strokes found in {}; kept {}:",
            all.len(),
            path.display(),
            k.len()
        );
        for s in &k {
            println!(
                "  grip {:8.3} s  release {:8.3} s  sigma_RMS {:.4}",
                s.grip_s, s.release_s, s.rms
            );
        }
        let every: Vec<f64> = all.iter().map(|s| s.rms).collect();
        let verdict = emg::Condition::of(&every, &p.selection).expect("k is not empty");
        out.push(Condition {
            name: name.clone(),
            verdict,
        });
    }
    let reference = out[0].verdict.mean;
    println!(
        "\n| condition | strokes | sigma_RMS mean | sd | ratio to {} |",
        out[0].name
    );
    println!("|---|---|---|---|---|");
    for c in &out {
        let (m, sd) = (c.verdict.mean, c.verdict.sd);
        println!(
            "| {} | {} | {:.4} | {:.4} | {:.3} |",
            c.name,
            c.verdict.strokes.len(),
            m,
            sd,
            m / reference
        );
    }
    if let Some(png) = &cli.png {
        chart(png, &cli.font, &out)?;
        println!("\nbar chart: {}", png.display());
    }
    Ok(())
}

fn chart(path: &PathBuf, font: &std::path::Path, conditions: &[Condition]) -> Result<()> {
    use plotters::prelude::*;
    plotfont::register(font)?;
    let stats: Vec<(f64, f64)> = conditions
        .iter()
        .map(|c| (c.verdict.mean, c.verdict.sd))
        .collect();
    let top = stats.iter().map(|(m, sd)| m + sd).fold(0.0, f64::max) * 1.2;
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let n = conditions.len();
    let mut c = ChartBuilder::on(&root)
        .caption(
            "Triceps EMG per push stroke (mean and standard deviation)",
            ("sans-serif", 24),
        )
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (0..n.saturating_sub(1)).into_segmented(),
            0.0..top.max(1e-12),
        )?;
    c.configure_mesh()
        .disable_x_mesh()
        .light_line_style(WHITE)
        .y_desc("sigma_RMS (input units)")
        .x_desc("condition")
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => {
                conditions.get(*i).map_or(String::new(), |c| c.name.clone())
            }
            _ => String::new(),
        })
        .label_style(("sans-serif", 18))
        .draw()?;
    c.draw_series(stats.iter().enumerate().map(|(i, (m, _))| {
        let mut bar = Rectangle::new(
            [
                (SegmentValue::Exact(i), 0.0),
                (SegmentValue::Exact(i + 1), *m),
            ],
            BLUE.mix(0.6).filled(),
        );
        bar.set_margin(0, 0, 30, 30);
        bar
    }))?;
    c.draw_series(stats.iter().enumerate().map(|(i, (m, sd))| {
        ErrorBar::new_vertical(
            SegmentValue::CenterOf(i),
            m - sd,
            *m,
            m + sd,
            BLACK.stroke_width(2),
            16,
        )
    }))?;
    root.present()?;
    Ok(())
}
