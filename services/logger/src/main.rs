//! `chair-logger`: records every sample of every topic at full rate into a
//! Rerun recording (`.rrd`), on a `tick` sequence timeline and a `time`
//! timeline (seconds of chair time). The file is flushed to the OS at least
//! every `--flush-ms` (default 100 ms), so after a SIGKILL of any process, the
//! logger included, the file reads back with every sample up to that bound.
//!
//! Entity paths (stable; docs/TELEMETRY.md lists them with units):
//! `slope/{true,estimate,raw,kalman,check}` (deg), `accel/{true,estimate}`,
//! `speed/{true,estimate}`, `position/{true,estimate,reference}`,
//! `torque/human/{left,right}` (measured), `torque/human_true/{left,right}`,
//! `torque/motor/{left,right}` (commanded), `params/{M,K,mu_M}` and
//! `params/true/{M,K,mu_M}`, `tracking/{e,s}`, `brake`, `mode` and `faults`
//! (text logs on change), `health/SERVICE` (text log on change).

use anyhow::{Context as _, Result};
use clap::Parser;
use rerun::{RecordingStream, RecordingStreamBuilder, Scalars, TextLog};
use service::recorder::{Sample, TopicRecorder};
use service::{CommonArgs, Context, ServiceId, state};
use std::path::PathBuf;
use std::time::{Duration, Instant};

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

/// What was last logged as text, to log text only on change.
#[derive(Default)]
struct Last {
    mode: Option<(u8, u8)>,
    faults: Option<u32>,
    health: [Option<u8>; 8],
}

/// Samples lost before the logger saw them (real time only: a slow reader's
/// oldest samples are overwritten rather than holding the control loop back).
#[derive(Default)]
struct Gaps {
    last_tick: [Option<u64>; 5],
    dropped: u64,
}

impl Gaps {
    fn see(&mut self, topic: usize, tick: u64) {
        if let Some(last) = self.last_tick[topic]
            && tick > last + 1
        {
            self.dropped += tick - last - 1;
        }
        self.last_tick[topic] = Some(tick);
    }
}

struct Logger {
    rec: RecordingStream,
    rate_hz: f64,
    truth_params: [f64; 3],
    last: Last,
    gaps: Gaps,
}

impl Logger {
    fn at(&self, tick: u64) {
        self.rec.set_time_sequence("tick", tick as i64);
        self.rec
            .set_duration_secs("time", tick as f64 / self.rate_hz);
    }

    fn scalar(&self, path: &str, v: f64) -> Result<()> {
        self.rec.log(path, &Scalars::new([v]))?;
        Ok(())
    }

    fn text(&self, path: &str, text: String, level: &str) -> Result<()> {
        self.rec.log(path, &TextLog::new(text).with_level(level))?;
        Ok(())
    }

    fn log(&mut self, s: &Sample) -> Result<()> {
        let deg = f64::to_degrees;
        match s {
            Sample::Truth(v) => self.gaps.see(0, v.header.tick),
            Sample::Sensors(v) => self.gaps.see(1, v.header.tick),
            Sample::Estimate(v) => self.gaps.see(2, v.header.tick),
            Sample::Command(v) => self.gaps.see(3, v.header.tick),
            Sample::Control(v) => self.gaps.see(4, v.header.tick),
            Sample::Health(_) => {}
        }
        match s {
            Sample::Truth(t) => {
                self.at(t.header.tick);
                self.scalar("slope/true", deg(t.slope_rad))?;
                self.scalar("accel/true", t.a_mps2)?;
                self.scalar("speed/true", t.v_mps)?;
                self.scalar("position/true", t.x_m)?;
                self.scalar("torque/human_true/left", t.tau_h_left_nm)?;
                self.scalar("torque/human_true/right", t.tau_h_right_nm)?;
                let [m, k, mu_m] = self.truth_params;
                self.scalar("params/true/M", m)?;
                self.scalar("params/true/K", k)?;
                self.scalar("params/true/mu_M", mu_m)?;
            }
            Sample::Sensors(v) => {
                self.at(v.header.tick);
                self.scalar("torque/human/left", v.tau_h_left_nm)?;
                self.scalar("torque/human/right", v.tau_h_right_nm)?;
                self.scalar("inclinometer/1", deg(v.incl1_rad))?;
                self.scalar("inclinometer/2", deg(v.incl2_rad))?;
            }
            Sample::Estimate(e) => {
                self.at(e.header.tick);
                self.scalar("slope/estimate", deg(e.slope_rad))?;
                self.scalar("slope/raw", deg(e.slope_raw_rad))?;
                self.scalar("slope/kalman", deg(e.slope_kf_rad))?;
                self.scalar("slope/check", deg(e.slope_check_rad))?;
                self.scalar("accel/estimate", e.accel_mps2)?;
                self.scalar("speed/estimate", e.speed_mps)?;
                self.scalar("position/estimate", e.position_m)?;
            }
            Sample::Command(c) => {
                self.at(c.header.tick);
                self.scalar("torque/motor/left", c.tau_m_left_nm)?;
                self.scalar("torque/motor/right", c.tau_m_right_nm)?;
                self.scalar("brake", f64::from(c.brake))?;
                if self.last.mode != Some((c.mode, c.safety)) {
                    self.last.mode = Some((c.mode, c.safety));
                    let mode = msgs::ControlMode::from_u8(c.mode).map_or("?", |m| m.name());
                    let safety = msgs::SafetyState::from_u8(c.safety).map_or("?", |s| s.name());
                    self.text("mode", format!("{mode} / {safety}"), TextLogLevel::INFO)?;
                }
            }
            Sample::Control(t) => {
                self.at(t.header.tick);
                self.scalar("params/M", t.phi_hat[0])?;
                self.scalar("params/K", t.phi_hat[1])?;
                self.scalar("params/mu_M", t.phi_hat[2])?;
                self.scalar("position/reference", t.x_d_m)?;
                self.scalar("tracking/e", t.e_m)?;
                self.scalar("tracking/s", t.s_mps)?;
                let faults = t.reasons.bits;
                if self.last.faults != Some(faults) {
                    self.last.faults = Some(faults);
                    let names = t.reasons.names();
                    let (text, level) = if names.is_empty() {
                        ("none".to_string(), TextLogLevel::INFO)
                    } else {
                        (names, TextLogLevel::WARN)
                    };
                    self.text("faults", text, level)?;
                }
            }
            Sample::Health(h) => {
                let i = usize::from(h.service).min(7);
                if self.last.health[i] != Some(h.state) {
                    self.last.health[i] = Some(h.state);
                    self.at(h.header.tick);
                    let text = format!(
                        "state {} heartbeat {} stale inputs {} deadline misses {}",
                        h.state, h.heartbeat, h.stale_inputs, h.deadline_misses
                    );
                    self.text(
                        &format!("health/{}", service_name(h.service)),
                        text,
                        TextLogLevel::INFO,
                    )?;
                }
            }
        }
        Ok(())
    }
}

struct TextLogLevel;
impl TextLogLevel {
    const INFO: &'static str = rerun::components::TextLogLevel::INFO;
    const WARN: &'static str = rerun::components::TextLogLevel::WARN;
}

fn service_name(id: u8) -> &'static str {
    use service::ServiceId as S;
    [
        S::Io,
        S::Estimator,
        S::Controller,
        S::Plant,
        S::Logger,
        S::Viewer,
        S::Chair,
    ]
    .into_iter()
    .find(|s| *s as u8 == id)
    .map_or("unknown", |s| s.name())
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
    let mut logger = Logger {
        rec,
        rate_hz: ctx.cfg.rate_hz,
        truth_params: [ch.mass_kg, ch.viscous_nspm, ch.rolling_mu * ch.mass_kg],
        last: Last::default(),
        gaps: Gaps::default(),
    };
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
            if logger.gaps.dropped > reported_drops {
                reported_drops = logger.gaps.dropped;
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
    tracing::info!(samples, dropped = logger.gaps.dropped, recording = %args.recording.display(), "logger stopping");
    ctx.health(state::STOPPING, 0);
    Ok(())
}
