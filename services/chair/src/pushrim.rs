//! `chair pushrim`: real people's push-rim recordings (SmartWheel CSV)
//! beside simulated people's runs: the pushes and what they add up to, the
//! person's own chair identified by the chair's own identifier, and a
//! recording as a `csv` torque profile (`sim::pushrim` does the work).

use anyhow::{Context, Result, bail};
use chair_config::ChairConfig;
use sim::pushrim::{IdentifyWith, PushAnalysis, PushDetection, Recording};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand)]
pub enum PushrimCommand {
    /// Per record: cadence, push time and angle, peak and mean Mz, rate of
    /// rise, speed, work per metre (and each push with --pushes).
    Analyse {
        /// [NAME=]PATH: a SmartWheel CSV file, a run's ticks*.csv or a run
        /// folder (its ticks.csv: the person's left-hand torque and the chair's path)
        #[arg(required = true, value_parser = parse_named)]
        records: Vec<(String, PathBuf)>,
        /// Also list every push of every record
        #[arg(long)]
        pushes: bool,
        /// The wheels' radius (the SmartWheel's and the chair's 24-inch wheel)
        #[arg(long, default_value_t = 0.30)]
        wheel_radius_m: f64,
        /// Also write the table into this markdown file between its marks
        #[arg(long, value_name = "FILE")]
        doc: Option<PathBuf>,
    },
    /// The person's own chair from a record on level ground: M, K and mu M
    /// by eq. (2), least squares (the chair's own identifier), with their spread.
    Identify {
        /// [NAME=]FILE: SmartWheel CSV files
        #[arg(required = true, value_parser = parse_named)]
        records: Vec<(String, PathBuf)>,
        #[arg(long, default_value_t = 0.30)]
        wheel_radius_m: f64,
        /// Also write the table into this markdown file between its marks
        #[arg(long, value_name = "FILE")]
        doc: Option<PathBuf>,
    },
    /// A SmartWheel recording as a `csv` user's torque profile
    /// (`time_s,left_nm,right_nm`, both hands the recorded Mz), resampled to
    /// the control rate (each period's mean: the impulse kept).
    Convert {
        file: PathBuf,
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Rate of the profile [default: chair.toml's rate_hz]
        #[arg(long)]
        rate_hz: Option<f64>,
    },
}

fn parse_named(s: &str) -> Result<(String, PathBuf), String> {
    let (name, path) = match s.split_once('=') {
        Some((n, p)) if !n.is_empty() && !p.is_empty() => (n.to_string(), p),
        Some(_) => return Err(format!("expected [NAME=]PATH, got {s:?}")),
        None => {
            let p = Path::new(s);
            let stem = p.file_stem().map(|f| f.to_string_lossy().into_owned());
            (stem.unwrap_or_else(|| s.to_string()), s)
        }
    };
    Ok((name, PathBuf::from(path)))
}

/// A SmartWheel CSV file.
pub fn read_smartwheel(path: &Path) -> Result<Recording> {
    let text = bounded::read_text(path, bounded::TEXT_MAX_BYTES)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Recording::parse_smartwheel(&text)
        .map_err(|e| anyhow::anyhow!("{}: not a SmartWheel CSV file: {e}", path.display()))
}

/// A record: a SmartWheel file, a run's ticks file (`ticks*.csv`, with its
/// header), or a run folder (its ticks.csv).
fn read_record(path: &Path, wheel_radius_m: f64) -> Result<Recording> {
    let ticks = if path.is_dir() {
        path.join("ticks.csv")
    } else {
        let head = bounded::read_text(path, bounded::TEXT_MAX_BYTES)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        if !head.starts_with("tick,") {
            return read_smartwheel(path);
        }
        path.to_path_buf()
    };
    let mut rows = csv::Reader::from_path(&ticks)
        .with_context(|| format!("{}: a run folder has ticks.csv", path.display()))?;
    let header = rows.headers()?.clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{} has no column {name}", ticks.display()))
    };
    let (t, x, tau) = (col("t_s")?, col("x_m")?, col("tau_h_left_nm")?);
    let (mut ts, mut xs, mut taus) = (Vec::new(), Vec::new(), Vec::new());
    for r in rows.records() {
        let r = r?;
        let num = |i: usize| -> Result<f64> {
            r[i].parse()
                .with_context(|| format!("{}: {:?} is not a number", ticks.display(), &r[i]))
        };
        ts.push(num(t)?);
        xs.push(num(x)?);
        taus.push(num(tau)?);
    }
    if ts.len() < 2 {
        bail!("{}: fewer than two ticks", ticks.display());
    }
    let rate_hz = (ts.len() - 1) as f64 / (ts[ts.len() - 1] - ts[0]);
    Ok(Recording::from_run(rate_hz, &xs, &taus, wheel_radius_m))
}

fn check_radius(wheel_radius_m: f64) -> Result<()> {
    if !(wheel_radius_m > 0.05 && wheel_radius_m < 1.0) {
        bail!("--wheel-radius-m must be within 0.05..1 m, not {wheel_radius_m}");
    }
    Ok(())
}

pub fn run(cmd: PushrimCommand, cfg: &ChairConfig) -> Result<()> {
    match cmd {
        PushrimCommand::Analyse {
            records,
            pushes,
            wheel_radius_m,
            doc,
        } => {
            check_radius(wheel_radius_m)?;
            let mut analysed = Vec::new();
            for (name, path) in &records {
                let r = read_record(path, wheel_radius_m)?;
                analysed.push((
                    name.clone(),
                    r.analyse(&PushDetection::default(), wheel_radius_m),
                ));
            }
            let mut table = analysis_table(&analysed);
            if pushes {
                for (name, a) in &analysed {
                    table.push_str(&push_table(name, a));
                }
            }
            print!("{table}");
            if let Some(doc) = doc {
                write_doc(&doc, "analyse", &records, &table)?;
            }
            Ok(())
        }
        PushrimCommand::Identify {
            records,
            wheel_radius_m,
            doc,
        } => {
            check_radius(wheel_radius_m)?;
            let with = IdentifyWith {
                params: &cfg.control.identifier,
                wheel_radius_m,
                gravity_mps2: cfg.chair.gravity_mps2,
                rate_hz: cfg.rate_hz,
            };
            let mut table = String::from(
                "| record | M kg | K N s/m | mu M kg | mu | resistance at its speed N | thirds: M / K / mu M | windows |\n|---|---|---|---|---|---|---|---|\n",
            );
            for (name, path) in &records {
                let r = read_smartwheel(path)?;
                let o = r.identify(&with);
                let thirds: Vec<String> = o
                    .thirds
                    .iter()
                    .map(|[m, k, mu]| format!("{m:.0} / {k:.1} / {mu:.2}"))
                    .collect();
                let [m, k, mu] = o.phi;
                let [sm, sk, smu] = o.sd;
                let _ = writeln!(
                    table,
                    "| {name} | {m:.1} ± {sm:.1} | {k:.2} ± {sk:.2} | {mu:.2} ± {smu:.2} | {:.4} | {:.1} | {} | {} |",
                    o.rolling_mu,
                    o.resistance_n,
                    thirds.join("; "),
                    o.updates
                );
            }
            print!("{table}");
            if let Some(doc) = doc {
                write_doc(&doc, "identify", &records, &table)?;
            }
            Ok(())
        }
        PushrimCommand::Convert { file, out, rate_hz } => {
            let rate = rate_hz.unwrap_or(cfg.rate_hz);
            if !(rate.is_finite() && rate > 0.0 && rate <= 10_000.0) {
                bail!("--rate-hz must be within 0..10000, not {rate}");
            }
            let r = read_smartwheel(&file)?.resampled(rate);
            let mut text = String::from("time_s,left_nm,right_nm\n");
            for (k, mz) in r.mz_nm.iter().enumerate() {
                let _ = writeln!(text, "{},{mz},{mz}", k as f64 / rate);
            }
            std::fs::write(&out, text).with_context(|| format!("writing {}", out.display()))?;
            println!(
                "{}: {} samples at {rate} Hz ({:.1} s) into {}",
                file.display(),
                r.len(),
                r.duration_s(),
                out.display()
            );
            Ok(())
        }
    }
}

/// One row per record: real people beside simulated ones.
fn analysis_table(records: &[(String, PushAnalysis)]) -> String {
    let mut t = String::from(
        "| record | pushes | cadence Hz | push time s | push angle deg | peak Mz N m | mean Mz N m | rate of rise N m/s | steepest 10 ms N m | speed m/s | distance m | work J/m |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let s =
        |x: &sim::pushrim::Stat, d: usize| format!("{:.d$} ({:.d$}-{:.d$})", x.p50, x.p5, x.p95);
    for (name, a) in records {
        let _ = writeln!(
            t,
            "| {name} | {} | {:.2} | {} | {} | {} | {} | {} | {:.1} | {:.2} | {:.1} | {:.1} |",
            a.pushes.len(),
            a.cadence_hz,
            s(&a.push_time_s, 2),
            s(&a.push_angle_deg, 0),
            s(&a.peak_mz_nm, 1),
            s(&a.mean_mz_nm, 1),
            s(&a.rate_of_rise_nm_per_s, 0),
            a.steepest_10ms_nm,
            a.speed_mps,
            a.distance_m,
            a.work_per_m_j,
        );
    }
    t.push_str("\nMedians per push (5th-95th percentiles); the steepest change of Mz within 10 ms (a control tick) over the whole record; speed from the first push on; work of both hands per metre rolled.\n");
    t
}

fn push_table(name: &str, a: &PushAnalysis) -> String {
    let mut t = format!(
        "\n{name}:\n\n| push | start s | end s | time s | angle deg | peak N m | mean N m | rise N m/s |\n|---|---|---|---|---|---|---|---|\n"
    );
    for (i, p) in a.pushes.iter().enumerate() {
        let _ = writeln!(
            t,
            "| {} | {:.2} | {:.2} | {:.2} | {:.0} | {:.1} | {:.1} | {:.0} |",
            i + 1,
            p.start_s,
            p.end_s,
            p.push_time_s,
            p.push_angle_deg,
            p.peak_mz_nm,
            p.mean_mz_nm,
            p.rate_of_rise_nm_per_s
        );
    }
    t
}

/// The table into `doc` between the subcommand's marks, with the command
/// that made it (`chair pushrim SUB NAME=FILE ...`).
fn write_doc(
    doc: &std::path::Path,
    sub: &str,
    records: &[(String, std::path::PathBuf)],
    table: &str,
) -> anyhow::Result<()> {
    let names: Vec<String> = records
        .iter()
        .map(|(n, p)| format!("{n}={}", p.display()))
        .collect();
    let command = format!("`chair pushrim {sub} {}`", names.join(" "));
    crate::doc::write_between_marks(doc, &format!("pushrim {sub}"), &command, table)
}
