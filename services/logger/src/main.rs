//! `chair-logger`: records every sample of every topic at full rate into a
//! Rerun recording (`.rrd`), on a `tick` sequence timeline and a `time`
//! timeline (seconds of chair time). The file is flushed to the OS at least
//! every `--flush-ms` (default 100 ms), so after a SIGKILL of any process, the
//! logger included, the file reads back with every sample up to that bound.
//!
//! Entity paths (stable, written by the `telemetry` crate; docs/TELEMETRY.md lists them with units):
//! `slope/{true,estimate,raw,kalman,check}` (deg), `accel/{true,estimate}`,
//! `speed/{true,estimate}`, `position/{true,estimate,reference}`,
//! `torque/human/{left,right}` (measured), `torque/human_true/{left,right}`,
//! `torque/motor/{left,right}` (commanded), `params/{M,K,mu_M}` and
//! `params/true/{M,K,mu_M}`, `tracking/{e,s}`, `brake`, `mode` and `faults`
//! (text logs on change), `health/SERVICE` (text log on change).
//!
//! After each flush the ticks now safely in the file are written (one
//! `--recording FILE`, not rotating recordings) to
//! `FILE.progress.json` (`{"first_tick":..,"flushed_tick":..}`, replaced
//! atomically), so the supervisor knows what a killed logger's file holds.
//! In real time the logger runs SCHED_IDLE where the chain is on the normal
//! scheduler (it only takes a core the chain leaves idle), and normal where
//! the chain runs SCHED_FIFO (`service::recorder::yield_to_the_control_path`).
//!
//! Beside each `.rrd` it writes the drive log (`.drive`, crate `drive-log`):
//! the sensor samples, estimates, commands and controller telemetry byte for
//! byte as published, after a header with the resolved configuration, the
//! scenario and the build, so `chair replay` can re-run the drive. It is
//! flushed with the recording and rotated and deleted with it.

use anyhow::{Context as _, Result};
use rerun::RecordingStreamBuilder;
use service::args::LoggerArgs;
use service::files::LoggerProgress;
use service::recorder::{STOP_DRAIN, TopicRecorder};
use service::{Context, Flow, ServiceId, Task, state};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use telemetry::Writer;

/// The drive log beside a recording.
type DriveLog = drive_log::LogWriter<std::io::BufWriter<std::fs::File>>;

/// Where the recording goes: one file, or a rotating series.
struct Target {
    dir: Option<PathBuf>,
    file: PathBuf,
    start_unix_s: u64,
    sequence: u32,
    max_bytes: u64,
    keep: usize,
    drive_header: drive_log::LogHeader,
}

impl Target {
    fn open_drive_log(&self) -> Result<DriveLog> {
        let path = self.file.with_extension(drive_log::EXTENSION);
        let f =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        drive_log::LogWriter::create(std::io::BufWriter::new(f), &self.drive_header)
            .with_context(|| format!("writing {}", path.display()))
    }

    fn open(&self) -> Result<rerun::RecordingStream> {
        if let Some(dir) = self.file.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let rec = RecordingStreamBuilder::new("chair")
            .save(&self.file)
            .with_context(|| format!("creating {}", self.file.display()))?;
        telemetry::send_blueprint(&rec)?;
        Ok(rec)
    }

    /// Rotating: past the size limit, the next file (and the oldest beyond the limit deleted).
    fn next_if_full(&mut self) -> Result<Option<rerun::RecordingStream>> {
        let Some(dir) = self.dir.clone() else {
            return Ok(None);
        };
        let size = std::fs::metadata(&self.file).map(|m| m.len()).unwrap_or(0);
        if size < self.max_bytes {
            return Ok(None);
        }
        self.sequence += 1;
        self.file = dir.join(telemetry::rotation::file_name(
            self.start_unix_s,
            self.sequence,
        ));
        let rec = self.open()?;
        let names: Vec<String> = std::fs::read_dir(&dir)?
            .flatten()
            .filter_map(|e| e.file_name().into_string().ok())
            .collect();
        for old in telemetry::rotation::to_delete(&names, self.keep) {
            if let Err(e) = std::fs::remove_file(dir.join(&old)) {
                tracing::warn!(file = %old, error = %e, "could not delete an old recording");
            }
            let drive = dir.join(&old).with_extension(drive_log::EXTENSION);
            if drive.exists()
                && let Err(e) = std::fs::remove_file(&drive)
            {
                tracing::warn!(file = %drive.display(), error = %e, "could not delete an old drive log");
            }
        }
        tracing::info!(file = %self.file.display(), "recording rotated");
        Ok(Some(rec))
    }
}

/// `FILE.progress.json`: the ticks the file holds for certain (replaced
/// whole, so a kill never leaves half of it).
fn write_progress(file: &std::path::Path, first_tick: u64, flushed_tick: u64, dropped_ticks: u64) {
    let progress = LoggerProgress {
        first_tick,
        flushed_tick,
        dropped_ticks,
    };
    if let Err(e) = service::files::write_json(&LoggerProgress::path_of(file), &progress) {
        tracing::warn!(error = %e, "progress not written");
    }
}

fn main() -> std::process::ExitCode {
    service::task::main::<LoggerTask>()
}

struct LoggerTask {
    target: Target,
    drive: DriveLog,
    logger: Writer,
    topics: TopicRecorder,
    flush_every: Duration,
    last_flush: Instant,
    written: telemetry::Written,
    samples: u64,
    reported_drops: u64,
}

impl Task for LoggerTask {
    const ID: ServiceId = ServiceId::Logger;
    const ABOUT: &'static str = "Records every topic into a Rerun .rrd file";
    type Args = LoggerArgs;

    fn start(ctx: &mut Context, args: LoggerArgs) -> Result<Self> {
        if ctx.args.realtime {
            // Before rerun starts its threads: they inherit the policy.
            service::recorder::yield_to_the_control_path(&ctx.cfg.realtime);
        }
        let r = &ctx.cfg.recording;
        let start_unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let target = Target {
            file: match (&args.recording, &args.rotate_dir) {
                (Some(f), _) => f.clone(),
                (None, Some(d)) => d.join(telemetry::rotation::file_name(start_unix_s, 0)),
                (None, None) => anyhow::bail!("give --recording FILE or --rotate-dir DIR"),
            },
            dir: args.rotate_dir.clone(),
            start_unix_s,
            sequence: 0,
            max_bytes: (r.max_file_mib * 1024.0 * 1024.0) as u64,
            keep: r.keep_files as usize,
            drive_header: drive_log::LogHeader {
                build: drive_log::BUILD.to_string(),
                chair_toml: toml::to_string(&ctx.cfg).context("the configuration as TOML")?,
                scenario_toml: match &ctx.scenario {
                    Some(f) => Some(
                        std::fs::read_to_string(&f.path)
                            .with_context(|| format!("reading {}", f.path.display()))?,
                    ),
                    None => None,
                },
                how: if args.rotate_dir.is_some() {
                    "hardware"
                } else if ctx.args.realtime {
                    "real time"
                } else {
                    "lockstep"
                }
                .to_string(),
                started_unix_s: start_unix_s,
            },
        };
        let rec = target.open()?;
        let drive = target.open_drive_log()?;
        let ch = &ctx.cfg.chair;
        let logger = Writer::new(
            rec,
            ctx.cfg.rate_hz,
            [ch.mass_kg, ch.viscous_nspm, ch.rolling_mu * ch.mass_kg],
        );
        Ok(Self {
            target,
            drive,
            logger,
            topics: TopicRecorder::new(&ctx.bus)?,
            flush_every: Duration::from_millis(
                args.flush_ms
                    .unwrap_or(service::args::LoggerArgs::FLUSH_MS)
                    .max(1),
            ),
            last_flush: Instant::now(),
            written: telemetry::Written::new(ctx.cfg.rate_hz),
            samples: 0,
            reported_drops: 0,
        })
    }

    fn describe(&self) -> String {
        format!("recording {}", self.target.file.display())
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        self.topics.wait(self.flush_every);
        self.take()?;
        if self.last_flush.elapsed() >= self.flush_every {
            self.flush()?;
            if let Some(rec) = self.target.next_if_full()? {
                self.logger.restart(rec);
                self.drive = self.target.open_drive_log()?;
            }
            let state = if self.reported_drops > 0 {
                state::DEGRADED
            } else {
                state::READY
            };
            ctx.beat(state, self.written.span().map_or(0, |[_, t]| t));
            if self.logger.dropped() > self.reported_drops {
                self.reported_drops = self.logger.dropped();
                ctx.stale_inputs = self.reported_drops;
                tracing::warn!(
                    dropped = self.reported_drops,
                    "the logger fell behind: samples were dropped, nobody was blocked"
                );
                ctx.health(state::DEGRADED, 0);
            }
        }
        Ok(Flow::Continue)
    }

    fn stop(mut self, _ctx: &mut Context) -> Result<u64> {
        // Whatever arrived before the stop request, all of it.
        match self.take_within(STOP_DRAIN) {
            Ok(true) => {}
            Ok(false) => tracing::error!(
                within_s = STOP_DRAIN.as_secs_f64(),
                "the last samples are not all in the recording: more waited than the stop leaves time for"
            ),
            Err(e) => tracing::error!("{e:#}: the last samples are not all in the recording"),
        }
        self.flush()?;
        tracing::info!(
            samples = self.samples,
            dropped = self.logger.dropped(),
            recording = %self.target.file.display(),
            "recording closed"
        );
        Ok(self.written.span().map_or(0, |[_, t]| t))
    }
}

impl LoggerTask {
    /// Every sample waiting into the drive log and the recording; the first
    /// failure is returned once all were taken.
    fn take(&mut self) -> Result<()> {
        self.take_within(service::recorder::DRAIN_BUDGET)
            .map(|_| ())
    }

    /// [`Self::take`] for at most `within`; whether every sample was taken.
    fn take_within(&mut self, within: Duration) -> Result<bool> {
        let mut failure = None;
        let (drive, logger, written, samples) = (
            &mut self.drive,
            &mut self.logger,
            &mut self.written,
            &mut self.samples,
        );
        let all = self.topics.drain_within(
            &mut |s| {
                *samples += 1;
                written.see(&s);
                let logged = drive_entry(&s)
                    .map_or(Ok(()), |e| drive.write(&e))
                    .context("writing the drive log")
                    .and_then(|()| logger.log(&s));
                if let Err(e) = logged
                    && failure.is_none()
                {
                    failure = Some(e);
                }
            },
            within,
        )?;
        failure.map_or(Ok(all), |e| Err(e.context("logging a sample")))
    }

    /// Recording and drive log to the OS, then the progress file.
    fn flush(&mut self) -> Result<()> {
        self.logger
            .rec
            .flush_blocking()
            .context("flushing the recording")?;
        self.drive.flush().context("flushing the drive log")?;
        self.last_flush = Instant::now();
        if let (Some([first, flushed]), None) = (self.written.span(), &self.target.dir) {
            write_progress(&self.target.file, first, flushed, self.logger.dropped());
        }
        Ok(())
    }
}

/// What of a sample goes into the drive log (all but timing and health).
fn drive_entry(s: &service::recorder::Sample) -> Option<drive_log::Entry> {
    use drive_log::Entry;
    use service::recorder::Sample;
    Some(match *s {
        Sample::Truth(m) => Entry::Truth(m),
        Sample::Sensors(m) => Entry::Sensors(m),
        Sample::Estimate(m) => Entry::Estimate(m),
        Sample::Command(m) => Entry::Command(m),
        Sample::Control(m) => Entry::Control(m),
        Sample::Timing(_) | Sample::Health(_) => return None,
    })
}
