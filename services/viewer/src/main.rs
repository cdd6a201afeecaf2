//! `chair-viewer`: live telemetry for the stock Rerun viewer. Serves the
//! chair's samples over gRPC on the configured address and port (127.0.0.1 by
//! default, so nothing is exposed unless configured), decimated to
//! `viewer.rate_hz`, keeping at most `viewer.memory_limit` for late viewers,
//! and sends the blueprint so the viewer opens on ready panels. A laptop
//! connects with `rerun --connect rerun+http://HOST:PORT/proxy`.

use anyhow::{Context as _, Result};
use clap::Parser;
use rerun::{MemoryLimit, RecordingStreamBuilder, ServerOptions};
use service::recorder::{Sample, TopicRecorder};
use service::{CommonArgs, Context, ServiceId, state};
use std::time::Duration;
use telemetry::Writer;

#[derive(Parser)]
#[command(
    name = "chair-viewer",
    version,
    about = "Serves live telemetry to Rerun viewers over gRPC"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    service::exit_code("chair-viewer", run(Args::parse()))
}

fn tick_of(s: &Sample) -> Option<u64> {
    match s {
        Sample::Truth(v) => Some(v.header.tick),
        Sample::Sensors(v) => Some(v.header.tick),
        Sample::Estimate(v) => Some(v.header.tick),
        Sample::Command(v) => Some(v.header.tick),
        Sample::Control(v) => Some(v.header.tick),
        Sample::Timing(v) => Some(v.header.tick),
        Sample::Health(_) => None,
    }
}

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Viewer, &args.common)?;
    if ctx.args.realtime {
        service::recorder::yield_to_the_control_path();
    }
    let v = ctx.cfg.viewer.clone();
    let memory_limit = MemoryLimit::parse(&v.memory_limit)
        .map_err(|e| anyhow::anyhow!("viewer.memory_limit = {:?}: {e}", v.memory_limit))?;
    let rec = RecordingStreamBuilder::new("chair")
        .serve_grpc_opts(
            &v.address,
            v.port,
            ServerOptions {
                memory_limit,
                ..ServerOptions::default()
            },
        )
        .with_context(|| format!("serving gRPC on {}:{}", v.address, v.port))?;
    telemetry::send_blueprint(&rec)?;
    let every = (ctx.cfg.rate_hz / v.rate_hz).round().max(1.0) as u64;
    let ch = &ctx.cfg.chair;
    let mut writer = Writer::new(
        rec,
        ctx.cfg.rate_hz,
        [ch.mass_kg, ch.viscous_nspm, ch.rolling_mu * ch.mass_kg],
    )
    .with_stride(every);
    let topics = TopicRecorder::new(&ctx.bus)?;
    ctx.health(state::READY, 0);
    tracing::info!(
        url = %format!("rerun+http://{}:{}/proxy", v.address, v.port),
        every_nth_tick = every,
        "viewer serving"
    );
    let mut failure = None;
    while !ctx.stop_requested() {
        topics.wait(Duration::from_millis(100));
        topics.drain(&mut |s| {
            if tick_of(&s).is_none_or(|t| t.is_multiple_of(every))
                && let Err(e) = writer.log(&s)
                && failure.is_none()
            {
                failure = Some(e);
            }
        })?;
        if let Some(e) = failure.take() {
            return Err(e.context("sending telemetry"));
        }
        ctx.beat(state::READY, 0);
    }
    writer.rec.flush_blocking().ok();
    tracing::info!("viewer stopping");
    ctx.health(state::STOPPING, 0);
    Ok(())
}
