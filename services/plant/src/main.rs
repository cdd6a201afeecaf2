//! `chair-plant`: the simulated chair, its user, sensors and motor driver,
//! speaking only CAN. On each SYNC it advances exactly one period with the
//! last motor command and answers with the cycle's sensor frames (its one
//! wake-up a cycle, time-triggered: polled from shortly before the SYNC is
//! due, `[ipc] wait`; io's motor frames wait until then); ground truth
//! goes to its own topic for evaluation.

use anyhow::{Context as _, Result};
use bus::{CanSide, topics};
use can::{Transport, TransportKind};
use clap::Parser;
use msgs::{CanFrame, FaultRequest, PlantTruth};
use service::{CommonArgs, Context, ServiceId, state};
use sim::devices::SimulatedChair;
use sim::faults::FaultSpec;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "chair-plant",
    version,
    about = "Simulated chair, user, sensors and motor driver on the CAN bus"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

/// The longest the plant sleeps before looking at its stop flag again.
const WAIT_NS: u64 = 100_000_000;

fn main() -> std::process::ExitCode {
    service::exit_code("chair-plant", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let mut ctx = Context::start(ServiceId::Plant, &args.common)?;
    let scenario = sim::load::scenario_of(ctx.scenario()?, &ctx.scenario_overrides())?;
    let mut chair =
        SimulatedChair::new(&ctx.cfg, &scenario).context("building the simulated chair")?;
    let mut can: Box<dyn Transport> = match ctx.cfg.can.transport {
        TransportKind::Sim => Box::new(ctx.bus.sim_can(CanSide::Devices)?),
        TransportKind::Socketcan => {
            Box::new(can::socket::SocketTransport::open(&ctx.cfg.can.interface)?)
        }
    };
    let truth = ctx.bus.publisher::<PlantTruth>(&topics::TRUTH)?;
    // `chair fault` requests, heard only when fault injection is enabled.
    let faults = if ctx.cfg.faults.enabled {
        Some(ctx.bus.quiet_subscriber::<FaultRequest>(&topics::FAULTS)?)
    } else {
        None
    };
    ctx.health(state::READY, 0);
    tracing::info!(scenario = %scenario.name, "plant ready");
    let mut replies: Vec<CanFrame> = Vec::with_capacity(80);
    let mut truths: Vec<PlantTruth> = Vec::with_capacity(16);
    let mut last_tick = 0;
    let mut pending: Vec<CanFrame> = Vec::with_capacity(32);
    let sync_id = ctx.cfg.can.frames.sync.id;
    let mut cycle_log = ctx.cycle_log(&["sync_received", "frames_sent"]);
    let mut waiter = ctx.waiter();
    let mut next_tick = None;
    while !ctx.stop_requested() {
        if let Some(requests) = &faults {
            while let Some(r) = requests.try_recv()? {
                match FaultSpec::from_request(&r).filter(|f| !f.kind.is_process_fault()) {
                    Some(spec) => {
                        tracing::warn!(
                            target = spec.target.name(),
                            kind = spec.kind.name(),
                            "fault injected"
                        );
                        chair.inject(spec);
                    }
                    None => tracing::debug!(?r, "not a device fault; the supervisor's"),
                }
            }
        }
        // Time-triggered: asleep (on the event too) until shortly before the
        // next SYNC is due, then polling. io's motor frames of the last tick
        // wake nobody: they wait for the SYNC's wake-up.
        let deadline = bus::monotonic_ns() + WAIT_NS;
        let mut early = None;
        if let Some(w) = waiter.plan(next_tick, deadline) {
            let now = bus::monotonic_ns();
            if w.from_ns > now + bus::MIN_SLEEP_NS {
                early = can.recv_timeout(Duration::from_nanos(w.from_ns - now))?;
            }
            if early.is_none() {
                waiter.spin(w.until_ns, || can.ready() != Some(false));
            }
        }
        let left = deadline.saturating_sub(bus::monotonic_ns());
        let frame = match early {
            Some(f) => f,
            None => match can.recv_timeout(Duration::from_nanos(left))? {
                Some(f) => f,
                None => continue,
            },
        };
        let received_ns = bus::monotonic_ns();
        // Everything already waiting. After an outage of the simulation (the
        // plant stopped) several SYNCs wait: the world advances through every
        // one of them, but the sensors answer only the newest, as sensors on
        // a bus do (they never answer a SYNC they missed, later): an answer
        // to an old SYNC would reach io in a later cycle's window and be
        // taken for that cycle's.
        pending.clear();
        pending.push(frame);
        // (Looked at first where the bus can tell without a system call.)
        while can.ready() != Some(false) {
            match can.recv_timeout(Duration::ZERO)? {
                Some(f) => pending.push(f),
                None => break,
            }
        }
        let newest_sync = pending.iter().rposition(|f| f.id == sync_id);
        for (i, frame) in pending.iter().enumerate() {
            let stale_sync = frame.id == sync_id && Some(i) != newest_sync;
            replies.clear();
            truths.clear();
            chair.on_frame(frame, &mut |f| replies.push(f), &mut |t| truths.push(t));
            if stale_sync {
                replies.clear();
            }
            // A SYNC is the frame that yields the truth of its tick. Marked as
            // handed to the bus (io may run before a mark after the send).
            if let Some(t) = truths.last() {
                waiter.arrived(t.header.tick, received_ns);
                next_tick = Some(t.header.tick + 1);
                cycle_log.mark_at(t.header.tick, 0, received_ns);
                cycle_log.mark(t.header.tick, 1);
            }
            for f in &replies {
                can.send(f)?;
            }
            if !replies.is_empty() {
                can.flush()?;
            }
            for t in &truths {
                truth.send(*t)?;
                last_tick = t.header.tick;
                // A heartbeat once a second of wall time (ticks may skip after an outage).
                ctx.beat(state::READY, last_tick);
            }
        }
    }
    cycle_log.finish()?;
    let e = chair.errors();
    tracing::info!(
        last_tick,
        unknown_id = e.unknown_id,
        wrong_dlc = e.wrong_dlc,
        out_of_range = e.out_of_range,
        "plant stopping"
    );
    ctx.health(state::STOPPING, last_tick);
    Ok(())
}
