//! io's cycle as pure rules, behind a CAN transport ([`can::Transport`]), the
//! chain that answers with a command ([`Chain`]) and a [`Clock`]: the service
//! `chair-io` runs it on socketcan or the simulated bus with the monotonic
//! clock; `chair sim` runs it in process; the tests run it on fake time.
//!
//! One cycle:
//! 1. Frames still queued answered an earlier SYNC too late (sensor frames
//!    carry no tick): dropped and counted (`late_frames`).
//! 2. SYNC(k) goes out (with its counter; a TIME object before it where the
//!    ticks do not follow on: io's first cycle, a restart, skipped ticks).
//! 3. Sensor frames are taken until the devices' burst has ended (a simulated
//!    bus marks it), or all are in (a real bus), or the sensor window closes
//!    (real time: `sensor_window_fraction` of the wait). A silent device costs
//!    the sample a flag, never the command its time.
//! 4. The sensor sample goes to the chain; its command of tick k is awaited
//!    for the rest of the wait (an older one is stale and ignored).
//! 5. The command goes out as motor frames (unannounced: the next SYNC
//!    wakes the devices), or, with none in time or an actuator that cannot
//!    act (`can::monitor`: a device lost, a drive in Fault), zero torque
//!    with io's own brake decision (`fallback_brake` on the encoders' speed
//!    and the raw inclinometer). Each drive's controlword follows its
//!    statusword: Operation enabled, the quick stop, a fault reset at rest.
//!
//! Pacing ([`IoCycle::pace`]): in real time the next SYNC is due on an
//! absolute deadline; a cycle that ends past it is a deadline miss, and when
//! more than a whole period late io skips to the tick wall time has reached
//! (never past the run's last tick, which always goes out). In lockstep the
//! next SYNC goes out at once; a cycle that begins long after the last one's
//! waits means io was not running (a stall): the ticks that passed are
//! skipped, so an outage lasts as long in simulated time as in wall time.

use can::{Gateway, Transport, TransportError};
use msgs::{MotorCommand, SensorSample, SensorStatus};
use onboard::control::fallback_brake;
use onboard::estimator::EncoderSpeed;
use onboard::params::SafetyParams;
pub use onboard::time::Clock;
use std::time::Duration;

#[cfg(test)]
mod tests;

/// The rest of the chain, seen from io: it takes the sensor sample and
/// answers with commands.
pub trait Chain {
    fn publish(&mut self, sample: SensorSample) -> Result<(), CycleError>;
    /// The next command to arrive within `timeout` (of any tick), if any.
    fn recv_command(&mut self, timeout: Duration) -> Result<Option<MotorCommand>, CycleError>;
}

#[derive(Debug, thiserror::Error)]
pub enum CycleError {
    #[error(transparent)]
    Can(#[from] TransportError),
    #[error("{0}")]
    Chain(String),
    /// Devices did not boot: each one's failure, by node and object.
    #[error("CANopen boot: {} of {total} device(s) did not boot: {}", .failed.len(), list(.failed))]
    Boot {
        failed: Vec<canopen::master::BootError>,
        total: usize,
    },
    /// The devices booted, but what they said of their scaling does not fit
    /// the chair (a drive whose max torque is below what it is sent).
    #[error("CANopen boot: the devices' scaling: {0}")]
    Scaling(String),
}

/// How io runs its cycle.
#[derive(Debug, Clone)]
pub struct IoParams {
    pub period_ns: u64,
    pub realtime: bool,
    /// Real time: the share of the wait given to the sensor frames.
    pub sensor_window_fraction: f64,
    /// How long inputs are waited for while they come: the period in real
    /// time; in lockstep the long budget (a healthy run on a busy machine
    /// never loses one) for the frames and again for the command.
    pub healthy_wait: Duration,
    /// After a lost cycle (no frame or no command), until inputs are back:
    /// the real-time wait, so an outage lasts as long in simulated time as in
    /// wall time.
    pub lost_wait: Duration,
    /// Lockstep: a cycle beginning this long after the last one's waits means
    /// io was not running.
    pub lockstep_gap: Duration,
    pub safety: SafetyParams,
    pub metres_per_count: f64,
    /// The first tick (a restarted io carries on from the tick wall time reached).
    pub first_tick: u64,
    /// Ticks of the run (`None`: until stopped).
    pub ticks: Option<u64>,
}

impl IoParams {
    /// io's parameters from the chair's configuration: in real time it
    /// waits a period for its inputs; in lockstep the long budget (a
    /// healthy run on a busy machine never loses one), and a period once
    /// inputs are lost, so an outage lasts as long in simulated time as in
    /// wall time.
    pub fn of(
        cfg: &chair_config::ChairConfig,
        realtime: bool,
        first_tick: u64,
        ticks: Option<u64>,
    ) -> Self {
        let period_ns = (cfg.period_s() * 1e9).round() as u64;
        let period = Duration::from_nanos(period_ns);
        let lockstep_budget = Duration::from_secs_f64(cfg.supervision.lockstep_budget_ms * 1e-3);
        Self {
            period_ns,
            realtime,
            sensor_window_fraction: cfg.can.sensor_window_fraction,
            healthy_wait: if realtime { period } else { lockstep_budget },
            lost_wait: period,
            lockstep_gap: lockstep_budget,
            safety: cfg.safety,
            metres_per_count: cfg
                .sensors
                .encoder
                .metres_per_count(cfg.chair.wheel_radius_m),
            first_tick,
            ticks,
        }
    }
}

/// What io counts over its run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IoCounters {
    pub incomplete_cycles: u64,
    pub missing_commands: u64,
    pub stale_commands: u64,
    pub skipped_ticks: u64,
    pub late_frames: u64,
    pub deadline_misses: u64,
}

/// Instants of a cycle's events, ns (0: did not happen), in [`MARKS`] order.
pub type Marks = [u64; 5];
/// The events of a cycle, as the benchmark's cycle log names them.
pub const MARKS: [&str; 5] = [
    "sync",
    "frames_in",
    "sensors_published",
    "command_received",
    "frames_sent",
];

/// One cycle's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    pub tick: u64,
    pub stamp_ns: u64,
    /// SYNC sent to motor frames sent.
    pub latency_ns: u64,
    /// Real time: SYNC period error against the last cycle's.
    pub jitter_ns: Option<u64>,
    pub deadline_missed: bool,
    pub command_missing: bool,
    /// Every sensor frame of the cycle came.
    pub complete: bool,
    /// Ticks skipped before this cycle (io was not running, lockstep).
    pub skipped_before: u64,
    pub marks: Marks,
}

pub struct IoCycle {
    p: IoParams,
    gateway: Gateway,
    speed: EncoderSpeed,
    tick: u64,
    last_tick: u64,
    /// Deadlines follow the tick numbering, also for a restarted io.
    t0_ns: u64,
    last_sync_ns: Option<u64>,
    /// Start and allowed wait of the last cycle (ns).
    last_cycle: Option<(u64, u64)>,
    lost: bool,
    counters: IoCounters,
}

impl IoCycle {
    pub fn new(p: IoParams, gateway: Gateway, clock: &dyn Clock) -> Self {
        let t0_ns = clock
            .now_ns()
            .saturating_sub(p.first_tick.saturating_mul(p.period_ns));
        let period_s = p.period_ns as f64 * 1e-9;
        Self {
            speed: EncoderSpeed::new(p.metres_per_count, period_s),
            tick: p.first_tick,
            last_tick: p.ticks.map_or(u64::MAX, |n| n.saturating_sub(1)),
            t0_ns,
            last_sync_ns: None,
            last_cycle: None,
            lost: false,
            counters: IoCounters::default(),
            gateway,
            p,
        }
    }

    /// What the cycle was built with.
    pub fn params(&self) -> &IoParams {
        &self.p
    }

    /// The tick the next cycle sends.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Whether the run's last tick has gone out.
    pub fn finished(&self) -> bool {
        self.p.ticks.is_some_and(|n| self.tick >= n)
    }

    pub fn counters(&self) -> IoCounters {
        self.counters
    }

    pub fn can_errors(&self) -> can::ErrorCounters {
        self.gateway.errors()
    }

    /// What io's bus monitor saw since the last call: devices lost or
    /// back, emergencies, drive faults and resets (each a log line).
    pub fn bus_events(&mut self) -> Vec<can::BusEvent> {
        self.gateway.take_events()
    }

    fn wait(&self) -> Duration {
        if self.lost {
            self.p.lost_wait
        } else {
            self.p.healthy_wait
        }
    }

    /// Run one cycle (steps 1-5 of the crate's documentation).
    pub fn cycle(
        &mut self,
        clock: &dyn Clock,
        can: &mut dyn Transport,
        chain: &mut dyn Chain,
    ) -> Result<Cycle, CycleError> {
        let period_ns = self.p.period_ns;
        let mut skipped_before = 0;
        if let Some((start, waited)) = self.last_cycle
            && !self.p.realtime
        {
            let elapsed = clock.now_ns().saturating_sub(start);
            if elapsed > waited + self.p.lockstep_gap.as_nanos() as u64 {
                skipped_before =
                    ((elapsed - waited) / period_ns).min(self.last_tick.saturating_sub(self.tick));
                self.counters.skipped_ticks += skipped_before;
                self.tick += skipped_before;
            }
        }
        let tick = self.tick;
        let mut marks: Marks = [0; 5];
        let sync_ns = clock.now_ns();
        let jitter_ns = match self.last_sync_ns {
            Some(prev) if self.p.realtime => {
                Some((sync_ns.saturating_sub(prev) as i64 - period_ns as i64).unsigned_abs())
            }
            _ => None,
        };
        self.last_sync_ns = Some(sync_ns);
        let stamp_ns = if self.p.realtime {
            sync_ns
        } else {
            tick * period_ns
        };
        // Step 1: what is still queued answered an earlier SYNC too late.
        while let Some(f) = can.recv_timeout(Duration::ZERO)? {
            if self.gateway.on_late_frame(&f) {
                self.counters.late_frames += 1;
            }
        }
        // Step 2.
        let cycle_start = clock.now_ns();
        marks[0] = cycle_start;
        for f in self.gateway.sync(tick, stamp_ns).into_iter().flatten() {
            can.send(&f)?;
        }
        // A restarted device's boot (NMT, SDO), one step a cycle.
        for f in self.gateway.take_service_frames() {
            can.send(&f)?;
        }
        can.flush()?;
        // Step 3.
        let wait = self.wait();
        let sensor_window = if self.p.realtime {
            wait.mul_f64(self.p.sensor_window_fraction)
        } else {
            wait
        };
        // Lockstep waits the budget for the frames and again for the command.
        self.last_cycle = Some((cycle_start, 2 * wait.as_nanos() as u64));
        let since = |from: u64| Duration::from_nanos(clock.now_ns().saturating_sub(from));
        let (mut complete, mut heard) = (false, false);
        loop {
            let left = sensor_window.saturating_sub(since(cycle_start));
            let Some(f) = can.recv_timeout(left)? else {
                break;
            };
            heard = true;
            complete = self.gateway.on_frame(&f);
            if can.burst_ended() || (complete && !can.marks_bursts()) {
                break;
            }
        }
        if complete {
            marks[1] = clock.now_ns();
        } else {
            self.counters.incomplete_cycles += 1;
        }
        // Step 4.
        let sample = self.gateway.sample();
        let encoders = SensorStatus::ENCODER_LEFT | SensorStatus::ENCODER_RIGHT;
        self.speed.observe(
            sample
                .status
                .contains(encoders)
                .then_some([sample.encoder_left_counts, sample.encoder_right_counts]),
        );
        // Marked as handed over (a receiver may run before a later mark).
        marks[2] = clock.now_ns();
        chain.publish(sample)?;
        let command_start = if self.p.realtime {
            cycle_start
        } else {
            clock.now_ns()
        };
        let command = loop {
            let left = wait.saturating_sub(since(command_start));
            match chain.recv_command(left)? {
                Some(c) if c.header.tick == tick => break Some(c),
                Some(_) => self.counters.stale_commands += 1,
                None => break None,
            }
        };
        if command.is_some() {
            marks[3] = clock.now_ns();
        }
        // Lost is a chain that does not answer; a missing device frame is the
        // estimator's to flag.
        self.lost = !(heard && command.is_some());
        // Step 5. io's own brake decision stands where the controller's
        // command cannot drive (none came, or an actuator cannot act).
        if command.is_none() {
            self.counters.missing_commands += 1;
        }
        let speed_mps = self.speed.speed_mps();
        let brake = fallback_brake(&self.p.safety, speed_mps, slope_of(&sample));
        let at_rest = speed_mps.is_finite() && speed_mps.abs() < self.p.safety.still_speed_mps;
        let frames = self
            .gateway
            .command_frames(command.as_ref(), brake, at_rest);
        for f in frames {
            can.send(&f)?;
        }
        // The devices apply the command at the next SYNC, which wakes them:
        // the motor frames need not (one wake-up a cycle for the devices).
        can.flush_unannounced()?;
        let end = clock.now_ns();
        marks[4] = end;
        let deadline_missed = self.p.realtime && end > self.t0_ns + (tick + 1) * period_ns;
        self.tick += 1;
        Ok(Cycle {
            tick,
            stamp_ns,
            latency_ns: end.saturating_sub(sync_ns),
            jitter_ns,
            deadline_missed,
            command_missing: command.is_none(),
            complete,
            skipped_before,
            marks,
        })
    }

    /// After a cycle: real time sleeps until the next SYNC is due, or, past
    /// it, counts a deadline miss and skips the ticks more than a period
    /// behind. Returns the ticks skipped. Lockstep goes on at once.
    pub fn pace(&mut self, clock: &dyn Clock) -> u64 {
        if !self.p.realtime {
            return 0;
        }
        let next = self.t0_ns + self.tick * self.p.period_ns;
        let now = clock.now_ns();
        if now <= next {
            clock.sleep_until_ns(next);
            return 0;
        }
        self.counters.deadline_misses += 1;
        let behind =
            ((now - next) / self.p.period_ns).min(self.last_tick.saturating_sub(self.tick));
        self.counters.skipped_ticks += behind;
        self.tick += behind;
        behind
    }
}

/// Before io's first cycle (and before its [`IoCycle`] is made, whose
/// deadlines start then): boot every device of `bus` (`canopen::master`:
/// reset, identity, heartbeat, PDO mapping, profile, start); any other
/// frame goes through `gateway`'s checks and error counters. Each node's
/// outcome, or every node's failure. What the devices said of their
/// scaling at boot is kept in `bus` and the gateway's codec made again
/// with it: the chair computes with the device's torque scale, not its
/// file's. Where the clock does not move while io waits (in process), the
/// waits count as the boot's time, so a silent device times out there too.
pub fn boot(
    clock: &dyn Clock,
    can: &mut dyn Transport,
    bus: &mut canopen::bus::Bus,
    gateway: &mut Gateway,
) -> Result<Vec<canopen::master::NodeReport>, CycleError> {
    const STEP: Duration = Duration::from_millis(1);
    let t0 = clock.now_ns();
    let mut waited_ns = 0u64;
    let now_s = |waited: u64| clock.now_ns().saturating_sub(t0).max(waited) as f64 * 1e-9;
    let mut out = Vec::new();
    let mut boot =
        canopen::master::Boot::new(bus.nodes.clone(), bus.times, 0.0, &mut |f| out.push(f));
    loop {
        for f in out.drain(..) {
            can.send(&f)?;
        }
        can.flush()?;
        if boot.finished() {
            break;
        }
        let before = clock.now_ns();
        match can.recv_timeout(STEP)? {
            Some(f) => {
                // What is not the boot's is still checked and counted.
                gateway.on_late_frame(&f);
                boot.on_frame(&f, now_s(waited_ns), &mut |f| out.push(f))
            }
            None if clock.now_ns() == before => waited_ns += STEP.as_nanos() as u64,
            None => {}
        }
        waited_ns = waited_ns.max(clock.now_ns().saturating_sub(t0));
        boot.poll(now_s(waited_ns), &mut |f| out.push(f));
    }
    let reports = boot.reports();
    let failed: Vec<_> = reports
        .iter()
        .filter_map(|r| r.outcome.clone().err())
        .collect();
    if failed.is_empty() {
        for (r, n) in reports.iter().zip(bus.nodes.iter_mut()) {
            for (&object, &v) in &r.read {
                n.device
                    .set_read(object, v)
                    .map_err(|e| CycleError::Scaling(e.to_string()))?;
            }
        }
        gateway.rescale(bus).map_err(CycleError::Scaling)?;
        Ok(reports)
    } else {
        Err(CycleError::Boot {
            failed,
            total: reports.len(),
        })
    }
}

fn list(errors: &[canopen::master::BootError]) -> String {
    let each: Vec<String> = errors.iter().map(ToString::to_string).collect();
    each.join("; ")
}

/// io's own slope: the first inclinometer present, raw.
fn slope_of(s: &SensorSample) -> Option<f64> {
    if s.status.contains(SensorStatus::INCL1) {
        Some(s.incl1_rad)
    } else if s.status.contains(SensorStatus::INCL2) {
        Some(s.incl2_rad)
    } else {
        None
    }
}
