//! `chair-sysid`: identify an inclinometer from a PRBS experiment.
//!
//! ```sh
//! chair-sysid experiment rotary --out rotary.csv         # simulated rig, incl1 of config/chair.toml
//! chair-sysid fit rotary.csv --toml g_theta.toml --key g_theta
//! chair sim sysid-rotary --out runs/rotary             # the same experiment on the plant
//! chair-sysid fit runs/rotary/ticks.csv --u slope_deg --y incl1_deg --from-s 1
//! chair-sysid prbs --order 12 --samples 4096 --out u.csv # an input for a real rig
//! ```

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use sysid::experiment::{Experiment, run_experiment};
use sysid::{aic_grid, prbs, reduce};

#[derive(Parser)]
#[command(
    name = "chair-sysid",
    version,
    about = "Inclinometer identification: PRBS, ARX by AIC, dominant poles, continuous time"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum Kind {
    /// Slope input, zero acceleration (identifies G_theta)
    Rotary,
    /// Acceleration input, zero slope (identifies G_A)
    Translational,
}

#[derive(Subcommand)]
enum Cmd {
    /// Write a maximum-length PRBS as CSV (time_s,u)
    Prbs {
        #[arg(long, default_value_t = 12)]
        order: u32,
        #[arg(long, default_value_t = 1.0)]
        amplitude: f64,
        #[arg(long, default_value_t = 4096, value_parser = sample_count)]
        samples: usize,
        /// Samples each bit is held
        #[arg(long, default_value_t = 1, value_parser = sample_count)]
        hold: usize,
        /// Sample period
        #[arg(long, default_value_t = 0.01, value_parser = period)]
        period_s: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a paper experiment on a simulated inclinometer and write time_s,u,y
    Experiment {
        kind: Kind,
        /// Folder with chair.toml
        #[arg(long, default_value = "config")]
        config: PathBuf,
        /// incl1 or incl2
        #[arg(long, default_value = "incl1")]
        sensor: String,
        /// Degrees of slope (rotary) or m/s^2 (translational)
        #[arg(long)]
        amplitude: Option<f64>,
        #[arg(long, default_value_t = 12)]
        order: u32,
        #[arg(long, default_value_t = 4096, value_parser = sample_count)]
        samples: usize,
        #[arg(long, default_value_t = 4, value_parser = sample_count)]
        hold: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Fit ARX models over a grid, choose by AIC, reduce and convert to continuous time
    Fit {
        /// CSV with a header, time (s) first: time_s,u,y, or a run's ticks.csv with --u and --y
        csv: PathBuf,
        /// Input column (default: the second); `*_deg` columns are read in radians
        #[arg(long, value_name = "COLUMN")]
        u: Option<String>,
        /// Output column (default: the third)
        #[arg(long, value_name = "COLUMN")]
        y: Option<String>,
        /// Use the rows from this time on (a rig's settling before its PRBS)
        #[arg(long, default_value_t = 0.0)]
        from_s: f64,
        #[arg(long, default_value_t = 4)]
        max_na: usize,
        #[arg(long, default_value_t = 4)]
        max_nb: usize,
        #[arg(long, default_value_t = 3)]
        max_nk: usize,
        /// Keep this many slowest poles (default: every pole the sampling resolves)
        #[arg(long)]
        keep: Option<usize>,
        /// Write the model as a chair.toml line here
        #[arg(long)]
        toml: Option<PathBuf>,
        /// The chair.toml key of the line
        #[arg(long, default_value = "g_theta", value_parser = ["g_theta", "g_accel"])]
        key: String,
    },
}

/// The most samples an experiment or a PRBS holds (each sample is kept in
/// memory, several times over in a fit): 10^7, over a day at 100 Hz.
const MAX_SAMPLES: usize = 10_000_000;

fn sample_count(text: &str) -> Result<usize, String> {
    let n: usize = text
        .parse()
        .map_err(|_| format!("{text:?} is not a whole number"))?;
    if !(1..=MAX_SAMPLES).contains(&n) {
        return Err(format!("must be 1 to {MAX_SAMPLES}, not {n}"));
    }
    Ok(n)
}

fn period(text: &str) -> Result<f64, String> {
    let s: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if !(s.is_finite() && s > 0.0 && s <= 10.0) {
        return Err(format!(
            "must be a period of more than 0 and at most 10 s, not {s}"
        ));
    }
    Ok(s)
}

fn main() -> std::process::ExitCode {
    lab::end(run(Cli::parse()))
}

fn write_csv(path: &PathBuf, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    w.write_record(header)?;
    for r in rows {
        w.write_record(r.iter().map(|v| format!("{v:e}")))?;
    }
    w.flush()?;
    Ok(())
}

/// The columns a fit reads: time (`time_s` or `t_s`, else the first column), input and output.
struct Columns<'a> {
    u: Option<&'a str>,
    y: Option<&'a str>,
    from_s: f64,
}

/// time, u, y from `path` (rows from `from_s` on). Time is the `time_s` or
/// `t_s` column, else the first. `u` and `y` name columns
/// (default: the second and third); a column named `*_deg` is read in
/// radians, as the models are.
fn read_csv(path: &std::path::Path, cols: &Columns) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let bytes = bounded::read(path, bounded::TEXT_MAX_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    let header = r
        .headers()
        .with_context(|| format!("{}: no header", path.display()))?
        .clone();
    let index = |name: Option<&str>, default: usize| -> Result<usize> {
        match name {
            None if default < header.len() => Ok(default),
            None => bail!(
                "{}: expected at least three columns time_s,u,y",
                path.display()
            ),
            Some(n) => header.iter().position(|h| h.trim() == n).with_context(|| {
                format!(
                    "{}: no column {n:?} (columns: {})",
                    path.display(),
                    header.iter().collect::<Vec<_>>().join(",")
                )
            }),
        }
    };
    let jt = header
        .iter()
        .position(|h| matches!(h.trim(), "time_s" | "t_s"))
        .unwrap_or(0);
    let (ju, jy) = (index(cols.u, 1)?, index(cols.y, 2)?);
    let scale = |j: usize| {
        if header[j].trim().ends_with("_deg") {
            println!("{}: read in radians", header[j].trim());
            1f64.to_radians()
        } else {
            1.0
        }
    };
    let (su, sy) = (scale(ju), scale(jy));
    let (mut t, mut u, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for (i, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{} row {}", path.display(), i + 2))?;
        let num = |j: usize| -> Result<f64> {
            bounded::finite_cell(path, i, j, rec.get(j)).map_err(anyhow::Error::msg)
        };
        let time = num(jt)?;
        if time + 1e-9 < cols.from_s {
            continue;
        }
        t.push(time);
        u.push(su * num(ju)?);
        y.push(sy * num(jy)?);
    }
    if t.len() < 20 {
        bail!(
            "{}: {} rows are too few to identify anything",
            path.display(),
            t.len()
        );
    }
    Ok((t, u, y))
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Prbs {
            order,
            amplitude,
            samples,
            hold,
            period_s,
            out,
        } => {
            let u = prbs(order, amplitude, samples, hold).map_err(anyhow::Error::msg)?;
            write_csv(
                &out,
                &["time_s", "u"],
                u.iter()
                    .enumerate()
                    .map(|(k, v)| vec![k as f64 * period_s, *v]),
            )?;
            println!(
                "{samples} samples of a maximum-length PRBS (order {order}, period {} bits) in {}",
                (1u64 << order) - 1,
                out.display()
            );
        }
        Cmd::Experiment {
            kind,
            config,
            sensor,
            amplitude,
            order,
            samples,
            hold,
            seed,
            out,
        } => {
            let (exp, default_amplitude) = match kind {
                Kind::Rotary => (Experiment::Rotary, 5.0),
                Kind::Translational => (Experiment::Translational, 1.0),
            };
            let d = run_experiment(
                &chair_config::ConfigDir(config),
                &sensor,
                exp,
                amplitude.unwrap_or(default_amplitude),
                order,
                samples,
                hold,
                seed,
            )
            .map_err(anyhow::Error::msg)?;
            write_csv(
                &out,
                &["time_s", "u", "y"],
                (0..d.u.len()).map(|k| vec![d.time_s[k], d.u[k], d.y[k]]),
            )?;
            println!(
                "{} samples in {} (u: {}, y: rad)",
                d.u.len(),
                out.display(),
                match exp {
                    Experiment::Rotary => "slope, rad",
                    Experiment::Translational => "acceleration, m/s^2",
                }
            );
        }
        Cmd::Fit {
            csv,
            u,
            y,
            from_s,
            max_na,
            max_nb,
            max_nk,
            keep,
            toml,
            key,
        } => {
            let cols = Columns {
                u: u.as_deref(),
                y: y.as_deref(),
                from_s,
            };
            let (t, u, y) = read_csv(&csv, &cols)?;
            let t_s = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
            if t_s.is_nan() || t_s <= 0.0 {
                bail!("time must increase");
            }
            let fits = aic_grid(&u, &y, max_na, max_nb, max_nk);
            let best = fits.first().context("no model could be fitted")?;
            println!("AIC, best five of {} (na, nb, nk):", fits.len());
            for f in fits.iter().take(5) {
                println!(
                    "  ({}, {}, {})  AIC {:.1}  loss {:.3e}",
                    f.na, f.nb, f.nk, f.aic, f.loss
                );
            }
            println!(
                "chosen ARX: a = {:?}, b = {:?}, DC gain {:.6}",
                best.a,
                best.b,
                best.dc_gain()
            );
            let c = reduce(best, t_s, keep).map_err(anyhow::Error::msg)?;
            for p in &c.poles {
                println!(
                    "  pole {:.3} {:+.3}j rad/s (|p| {:.3})",
                    p.re,
                    p.im,
                    p.norm()
                );
            }
            let line = format!("{key} = {}", c.toml());
            println!("continuous: {line}");
            if let Some(path) = toml {
                std::fs::write(
                    &path,
                    format!(
                        "# identified by chair-sysid from {}\n{line}\n",
                        csv.display()
                    ),
                )
                .with_context(|| format!("writing {}", path.display()))?;
            }
        }
    }
    Ok(())
}
