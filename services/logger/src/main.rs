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

use anyhow::{Context as _, Result};
use clap::Parser;
use rerun::RecordingStreamBuilder;
use service::recorder::TopicRecorder;
use service::{CommonArgs, Context, ServiceId, state};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use telemetry::Writer;

#[derive(Parser)]
#[command(
    name = "chair-logger",
    version,
    about = "Records every topic into a Rerun .rrd file"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The recording to write
    #[arg(long, value_name = "FILE")]
    recording: PathBuf,
    /// Longest time between flushes to the file (the loss bound after a crash)
    #[arg(long, default_value_t = 100)]
    flush_ms: u64,
}

fn main() -> std::process::ExitCode {
    service::exit_code("chair-logger", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Logger, &args.common)?;
    if let Some(dir) = args.recording.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let rec = RecordingStreamBuilder::new("chair")
        .save(&args.recording)
        .with_context(|| format!("creating {}", args.recording.display()))?;
    let ch = &ctx.cfg.chair;
    telemetry::send_blueprint(&rec)?;
    let mut logger = Writer::new(
        rec,
        ctx.cfg.rate_hz,
        [ch.mass_kg, ch.viscous_nspm, ch.rolling_mu * ch.mass_kg],
    );
    let topics = TopicRecorder::new(&ctx.bus)?;
    let flush_every = Duration::from_millis(args.flush_ms.max(1));
    ctx.health(state::READY, 0);
    tracing::info!(recording = %args.recording.display(), "logger ready");
    let mut last_flush = Instant::now();
    let mut samples = 0u64;
    let mut failure = None;
    let mut reported_drops = 0;
    while !ctx.stop_requested() {
        topics.wait(flush_every)?;
        topics.drain(&mut |s| {
            samples += 1;
            if let Err(e) = logger.log(&s)
                && failure.is_none()
            {
                failure = Some(e);
            }
        })?;
        if let Some(e) = failure.take() {
            return Err(e.context("logging a sample"));
        }
        if last_flush.elapsed() >= flush_every {
            logger
                .rec
                .flush_blocking()
                .context("flushing the recording")?;
            last_flush = Instant::now();
            if logger.dropped() > reported_drops {
                reported_drops = logger.dropped();
                ctx.stale_inputs = reported_drops;
                tracing::warn!(
                    dropped = reported_drops,
                    "the logger fell behind: samples were dropped, nobody was blocked"
                );
                ctx.health(state::DEGRADED, 0);
            }
        }
    }
    // Whatever arrived before the stop request.
    topics.drain(&mut |s| {
        samples += 1;
        let _ = logger.log(&s);
    })?;
    logger
        .rec
        .flush_blocking()
        .context("flushing the recording")?;
    tracing::info!(samples, dropped = logger.dropped(), recording = %args.recording.display(), "logger stopping");
    ctx.health(state::STOPPING, 0);
    Ok(())
}
