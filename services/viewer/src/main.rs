//! `chair-viewer`: live telemetry for the stock Rerun viewer. Serves the
//! chair's samples over gRPC on the configured address and port (127.0.0.1 by
//! default, so nothing is exposed unless configured), decimated to
//! `viewer.rate_hz`, keeping at most `viewer.memory_limit` for late viewers,
//! and sends the blueprint so the viewer opens on ready panels. A laptop
//! connects with `rerun --connect rerun+http://HOST:PORT/proxy`.

use anyhow::{Context as _, Result};
use rerun::{MemoryLimit, RecordingStreamBuilder, ServerOptions};
use service::recorder::{Sample, TopicRecorder};
use service::{Context, Flow, ServiceId, Task, state};
use std::time::Duration;
use telemetry::Writer;

fn main() -> std::process::ExitCode {
    service::task::main::<ViewerTask>()
}

struct ViewerTask {
    writer: Writer,
    topics: TopicRecorder,
    url: String,
    every: u64,
}

impl Task for ViewerTask {
    const ID: ServiceId = ServiceId::Viewer;
    const ABOUT: &'static str = "Serves live telemetry to Rerun viewers over gRPC";
    type Args = service::task::NoArgs;

    fn start(ctx: &mut Context, _args: service::task::NoArgs) -> Result<Self> {
        if ctx.args.realtime {
            service::recorder::yield_to_the_control_path(&ctx.cfg.realtime);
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
        let writer = Writer::new(
            rec,
            ctx.cfg.rate_hz,
            [ch.mass_kg, ch.viscous_nspm, ch.rolling_mu * ch.mass_kg],
        )
        .with_stride(every);
        Ok(Self {
            writer,
            topics: TopicRecorder::new(&ctx.bus)?,
            url: format!("rerun+http://{}:{}/proxy", v.address, v.port),
            every,
        })
    }

    fn describe(&self) -> String {
        format!("serving {}, every {} tick(s)", self.url, self.every)
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        self.topics.wait(Duration::from_millis(100));
        let mut failure = None;
        let (writer, every) = (&mut self.writer, self.every);
        self.topics.drain(&mut |s| {
            if tick_of(&s).is_none_or(|t| t.is_multiple_of(every))
                && let Err(e) = writer.log(&s)
                && failure.is_none()
            {
                failure = Some(e);
            }
        })?;
        if let Some(e) = failure {
            return Err(e.context("sending telemetry"));
        }
        ctx.beat(state::READY, 0);
        Ok(Flow::Continue)
    }

    fn stop(self, _ctx: &mut Context) -> Result<u64> {
        self.writer.rec.flush_blocking().ok();
        Ok(0)
    }
}

/// The tick a sample is decimated by (health is always sent).
fn tick_of(s: &Sample) -> Option<u64> {
    match s {
        Sample::Health(_) => None,
        _ => Some(s.tick()),
    }
}
