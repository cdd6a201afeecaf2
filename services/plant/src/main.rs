//! `chair-plant`: the simulated chair, its user, sensors and motor driver,
//! speaking only CAN. On each SYNC it advances exactly one period with the
//! last motor command and answers with the cycle's sensor frames (its one
//! wake-up a cycle, time-triggered: polled from shortly before the SYNC is
//! due, `[ipc] wait`; io's motor frames wait until then); ground truth
//! goes to its own topic for evaluation.

use anyhow::{Context as _, Result};
use can::{Transport, TransportKind};
use ipc::{CanSide, topics};
use msgs::{CanFrame, FaultRequest, PlantTruth};
use service::cycle_log::CycleLog;
use service::{Context, Flow, ServiceId, Task, state};
use sim::devices::SimulatedChair;
use sim::faults::FaultSpec;
use std::time::Duration;

/// The longest the plant sleeps before looking at its stop flag again.
const WAIT_NS: u64 = 100_000_000;

fn main() -> std::process::ExitCode {
    service::task::main::<PlantTask>()
}

struct PlantTask {
    chair: SimulatedChair,
    scenario: String,
    can: Box<dyn Transport>,
    truth: ipc::Publisher<PlantTruth>,
    /// `chair fault` requests, heard only when fault injection is enabled.
    faults: Option<ipc::Subscriber<FaultRequest>>,
    replies: Vec<CanFrame>,
    truths: Vec<PlantTruth>,
    pending: Vec<CanFrame>,
    last_tick: u64,
    sync_id: u32,
    cycle_log: CycleLog,
    waiter: ipc::Waiter,
    next_tick: Option<u64>,
}

impl Task for PlantTask {
    const ID: ServiceId = ServiceId::Plant;
    const ABOUT: &'static str = "Simulated chair, user, sensors and motor driver on the CAN bus";
    type Args = service::task::NoArgs;

    fn start(ctx: &mut Context, _args: service::task::NoArgs) -> Result<Self> {
        let scenario = sim::load::scenario_of(ctx.scenario()?, &ctx.scenario_overrides())?;
        let chair =
            SimulatedChair::new(&ctx.cfg, &scenario).context("building the simulated chair")?;
        let can: Box<dyn Transport> = match ctx.cfg.can.transport {
            TransportKind::Sim => Box::new(ctx.bus.sim_can(CanSide::Devices)?),
            TransportKind::Socketcan => {
                Box::new(can::socket::SocketTransport::open(&ctx.cfg.can.interface)?)
            }
        };
        let faults = if ctx.cfg.faults.enabled {
            Some(ctx.bus.quiet_subscriber::<FaultRequest>(&topics::FAULTS)?)
        } else {
            None
        };
        Ok(Self {
            chair,
            scenario: scenario.name.clone(),
            can,
            truth: ctx.bus.publisher::<PlantTruth>(&topics::TRUTH)?,
            faults,
            replies: Vec::with_capacity(80),
            truths: Vec::with_capacity(16),
            pending: Vec::with_capacity(32),
            last_tick: 0,
            sync_id: can::SYNC_COB_ID,
            cycle_log: ctx.cycle_log(&["sync_received", "frames_sent"]),
            waiter: ctx.waiter(),
            next_tick: None,
        })
    }

    fn describe(&self) -> String {
        format!("scenario {}", self.scenario)
    }

    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow> {
        if let Some(requests) = &self.faults {
            while let Some(r) = requests.try_recv()? {
                match FaultSpec::from_request(&r).filter(|f| !f.kind.is_process_fault()) {
                    Some(spec) => {
                        tracing::warn!(
                            target = spec.target.name(),
                            kind = spec.kind.name(),
                            "fault injected"
                        );
                        self.chair.inject(spec);
                    }
                    None => tracing::debug!(?r, "not a device fault; the supervisor's"),
                }
            }
        }
        let can = &mut self.can;
        // Time-triggered: asleep (on the event too) until shortly before the
        // next SYNC is due, then polling. io's motor frames of the last tick
        // wake nobody: they wait for the SYNC's wake-up.
        let deadline = ipc::monotonic_ns() + WAIT_NS;
        let mut early = None;
        if let Some(w) = self.waiter.plan(self.next_tick, deadline) {
            let now = ipc::monotonic_ns();
            if w.from_ns > now + ipc::MIN_SLEEP_NS {
                early = can.recv_timeout(Duration::from_nanos(w.from_ns - now))?;
            }
            if early.is_none() {
                self.waiter.spin(w.until_ns, || can.ready() != Some(false));
            }
        }
        let left = deadline.saturating_sub(ipc::monotonic_ns());
        let frame = match early {
            Some(f) => f,
            None => match can.recv_timeout(Duration::from_nanos(left))? {
                Some(f) => f,
                None => return Ok(Flow::Continue),
            },
        };
        let received_ns = ipc::monotonic_ns();
        // Everything already waiting. After an outage of the simulation (the
        // plant stopped) several SYNCs wait: the world advances through every
        // one of them, but the sensors answer only the newest, as sensors on
        // a bus do (they never answer a SYNC they missed, later): an answer
        // to an old SYNC would reach io in a later cycle's window and be
        // taken for that cycle's.
        self.pending.clear();
        self.pending.push(frame);
        // (Looked at first where the bus can tell without a system call.)
        while can.ready() != Some(false) {
            match can.recv_timeout(Duration::ZERO)? {
                Some(f) => self.pending.push(f),
                None => break,
            }
        }
        let newest_sync = self.pending.iter().rposition(|f| f.id == self.sync_id);
        for (i, frame) in self.pending.iter().enumerate() {
            let stale_sync = frame.id == self.sync_id && Some(i) != newest_sync;
            let (replies, truths) = (&mut self.replies, &mut self.truths);
            replies.clear();
            truths.clear();
            self.chair
                .on_frame(frame, &mut |f| replies.push(f), &mut |t| truths.push(t));
            if stale_sync {
                replies.clear();
            }
            // A SYNC is the frame that yields the truth of its tick. Marked as
            // handed to the bus (io may run before a mark after the send).
            if let Some(t) = truths.last() {
                self.waiter.arrived(t.header.tick, received_ns);
                self.next_tick = Some(t.header.tick + 1);
                self.cycle_log.mark_at(t.header.tick, 0, received_ns);
                self.cycle_log.mark(t.header.tick, 1);
            }
            for f in replies.iter() {
                can.send(f)?;
            }
            if !replies.is_empty() {
                can.flush()?;
            }
            for t in truths.iter() {
                self.truth.send(*t)?;
                self.last_tick = t.header.tick;
                // A heartbeat once a second of wall time (ticks may skip after an outage).
                ctx.beat(state::READY, self.last_tick);
            }
        }
        Ok(Flow::Continue)
    }

    fn stop(self, _ctx: &mut Context) -> Result<u64> {
        self.cycle_log.finish()?;
        let e = self.chair.errors();
        tracing::info!(
            last_tick = self.last_tick,
            unknown_id = e.unknown_id,
            wrong_dlc = e.wrong_dlc,
            out_of_range = e.out_of_range,
            "frames refused by the simulated devices"
        );
        Ok(self.last_tick)
    }
}
