//! io's cycle rules on fake time: a fake clock that moves only when someone
//! waits, a fake bus whose devices answer each SYNC, a fake chain that
//! answers after a scripted delay.

use super::*;
use can::{Codec, Signal};
use msgs::{CanFrame, Header, Message};
use serde::Deserialize;
use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

const PERIOD_NS: u64 = 10_000_000;

/// The shipped chair's CAN parameters and safety limits (never a copy).
#[derive(Deserialize)]
struct Shipped {
    can: can::CanParams,
    safety: SafetyParams,
}

fn shipped() -> Shipped {
    toml::from_str(include_str!("../../../config/chair.toml")).expect("config/chair.toml")
}

/// The shipped bus's codec at 100 Hz.
fn codec() -> Codec {
    let s = shipped();
    Codec::new(
        can::shipped_bus(),
        &s.can,
        1e9 / PERIOD_NS as f64,
        s.safety.motor_torque_max_nm,
    )
    .expect("the shipped bus fits the shipped chair")
}

#[derive(Clone, Default)]
struct FakeClock(Rc<Cell<u64>>);

impl FakeClock {
    fn advance(&self, d: Duration) {
        self.0.set(self.0.get() + d.as_nanos() as u64);
    }
}

impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        self.0.get()
    }
    fn sleep_until_ns(&self, t_ns: u64) {
        self.0.set(self.0.get().max(t_ns));
    }
}

/// The devices: answer each SYNC with the six sensor frames of a chair at
/// rest on level ground (less the ones `silent` names), after `answer_ns`.
struct FakeBus {
    clock: FakeClock,
    codec: Codec,
    queue: VecDeque<(u64, CanFrame)>,
    answer_ns: u64,
    /// Frame ids that never come (a silent device).
    silent: Vec<u32>,
    marks_bursts: bool,
    burst_end_at: Option<u64>,
    sent: Vec<CanFrame>,
    /// SYNCs seen: every 10th brings the seven devices' heartbeats.
    syncs: u64,
    /// Node ids whose heartbeat does not come.
    unheard: Vec<u8>,
}

impl FakeBus {
    fn new(clock: &FakeClock, marks_bursts: bool) -> Self {
        Self {
            clock: clock.clone(),
            codec: codec(),
            queue: VecDeque::new(),
            answer_ns: 200_000,
            silent: Vec::new(),
            marks_bursts,
            burst_end_at: None,
            sent: Vec::new(),
            syncs: 0,
            unheard: Vec::new(),
        }
    }

    fn sensor_frames(&self, incl_rad: f64) -> Vec<CanFrame> {
        let s = SensorSample {
            incl1_rad: incl_rad,
            incl2_rad: incl_rad,
            ..Default::default()
        };
        let enabled = can::DriveStatus {
            statusword: canopen::cia402::State::OperationEnabled.statusword(),
            torque_nm: 0.0,
        };
        let beats = self.syncs.is_multiple_of(10).then(|| {
            can::shipped_bus()
                .nodes
                .iter()
                .filter(|n| !self.unheard.contains(&n.node.get()))
                .map(|n| CanFrame::new(0x700 + u32::from(n.node.get()), &[0x05]))
        });
        can::sensor_frames(&self.codec, &s, [enabled; 2], &mut Default::default())
            .into_iter()
            .flatten()
            .chain(beats.into_iter().flatten())
            .filter(|f| !self.silent.contains(&f.id))
            .collect()
    }

    /// The brake the last command frames asked for.
    fn braked(&self) -> bool {
        self.sent
            .iter()
            .rev()
            .find_map(|f| match self.codec.decode(f) {
                Ok(Signal::Brake { engaged, .. }) => Some(engaged),
                _ => None,
            })
            .expect("a brake frame went out")
    }

    /// The controlwords of the last command frames, [left, right].
    fn controlwords(&self) -> [u16; 2] {
        let last = |right: bool| {
            self.sent
                .iter()
                .rev()
                .find_map(|f| match self.codec.decode(f) {
                    Ok(Signal::CommandLeft { controlword, .. }) if !right => Some(controlword),
                    Ok(Signal::CommandRight { controlword, .. }) if right => Some(controlword),
                    _ => None,
                })
                .expect("a command frame went out")
        };
        [last(false), last(true)]
    }
}

impl Transport for FakeBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError> {
        self.sent.push(*frame);
        if matches!(self.codec.decode(frame), Ok(Signal::Sync { .. })) {
            let at = self.clock.now_ns() + self.answer_ns;
            let frames = self.sensor_frames(0.0);
            self.syncs += 1;
            self.burst_end_at = Some(at);
            for f in frames {
                self.queue.push_back((at, f));
            }
        }
        Ok(())
    }

    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<CanFrame>, TransportError> {
        let now = self.clock.now_ns();
        match self.queue.front() {
            Some((at, _)) if *at <= now + timeout.as_nanos() as u64 => {
                let (at, f) = self.queue.pop_front().expect("front");
                self.clock.sleep_until_ns(at);
                Ok(Some(f))
            }
            _ => {
                self.clock.advance(timeout);
                Ok(None)
            }
        }
    }

    fn burst_ended(&self) -> bool {
        self.marks_bursts && self.queue.is_empty() && self.burst_end_at.is_some()
    }

    fn marks_bursts(&self) -> bool {
        self.marks_bursts
    }
}

#[derive(Clone, Copy)]
enum Answer {
    /// The command of the published tick, after this long.
    After(Duration),
    /// A command of the tick before, after this long.
    Stale(Duration),
    Never,
}

struct FakeChain {
    clock: FakeClock,
    script: VecDeque<Answer>,
    published: Vec<SensorSample>,
}

impl Chain for FakeChain {
    fn publish(&mut self, sample: SensorSample) -> Result<(), CycleError> {
        self.published.push(sample);
        Ok(())
    }

    fn recv_command(&mut self, timeout: Duration) -> Result<Option<MotorCommand>, CycleError> {
        let tick = self.published.last().map_or(0, |s| s.header.tick);
        let answer = self.script.front().copied().unwrap_or(Answer::Never);
        let (delay, tick) = match answer {
            Answer::After(d) => (d, tick),
            Answer::Stale(d) => (d, tick.saturating_sub(1)),
            Answer::Never => {
                self.clock.advance(timeout);
                return Ok(None);
            }
        };
        if delay > timeout {
            self.clock.advance(timeout);
            // It is late: it comes with the next wait.
            self.script[0] = match answer {
                Answer::After(d) => Answer::After(d - timeout),
                Answer::Stale(d) => Answer::Stale(d - timeout),
                Answer::Never => Answer::Never,
            };
            return Ok(None);
        }
        self.clock.advance(delay);
        self.script.pop_front();
        Ok(Some(MotorCommand {
            header: Header::new(MotorCommand::VERSION, tick, 0),
            ..Default::default()
        }))
    }
}

struct Rig {
    clock: FakeClock,
    bus: FakeBus,
    chain: FakeChain,
    io: IoCycle,
}

fn rig(realtime: bool, ticks: u64, script: &[Answer]) -> Rig {
    let clock = FakeClock::default();
    clock.advance(Duration::from_secs(1));
    let s = shipped();
    let period = Duration::from_nanos(PERIOD_NS);
    let p = IoParams {
        period_ns: PERIOD_NS,
        realtime,
        sensor_window_fraction: s.can.sensor_window_fraction,
        healthy_wait: if realtime {
            period
        } else {
            Duration::from_secs(2)
        },
        lost_wait: period,
        lockstep_gap: Duration::from_secs(2),
        safety: s.safety,
        metres_per_count: 0.3 * std::f64::consts::TAU / 4096.0,
        first_tick: 0,
        ticks: Some(ticks),
    };
    let io = IoCycle::new(p, Gateway::new(codec()), &clock);
    Rig {
        bus: FakeBus::new(&clock, !realtime),
        chain: FakeChain {
            clock: clock.clone(),
            script: script.iter().copied().collect(),
            published: Vec::new(),
        },
        clock,
        io,
    }
}

impl Rig {
    fn cycle(&mut self) -> Cycle {
        let c = self
            .io
            .cycle(&self.clock, &mut self.bus, &mut self.chain)
            .unwrap();
        self.io.pace(&self.clock);
        c
    }
}

const FAST: Answer = Answer::After(Duration::from_micros(300));

#[test]
fn a_healthy_cycle_sends_the_command_of_its_own_tick_within_the_period() {
    let mut r = rig(true, 10, &[FAST, FAST]);
    let c = r.cycle();
    assert_eq!(c.tick, 0);
    assert!(c.complete && !c.command_missing && !c.deadline_missed);
    assert!(c.latency_ns < PERIOD_NS, "{c:?}");
    // The next SYNC is due one period after the first.
    let c = r.cycle();
    assert_eq!(c.tick, 1);
    assert_eq!(c.marks[0] - 1_000_000_000, PERIOD_NS);
    assert_eq!(r.io.counters(), IoCounters::default());
}

#[test]
fn a_frame_still_queued_at_sync_is_late_dropped_and_never_taken_for_this_tick() {
    let mut r = rig(true, 10, &[FAST]);
    // An answer to an earlier SYNC that came after its cycle: 10 degrees.
    let late = r.bus.sensor_frames(10f64.to_radians())[4];
    r.bus.queue.push_back((0, late));
    r.cycle();
    assert_eq!(r.io.counters().late_frames, 1);
    let s = r.chain.published[0];
    assert_eq!(s.incl1_rad, 0.0, "the late 10 degrees were taken");
}

#[test]
fn a_missing_command_gets_io_s_own_brake_decision_within_the_period() {
    let mut r = rig(true, 10, &[Answer::Never]);
    let c = r.cycle();
    assert!(c.command_missing);
    assert_eq!(r.io.counters().missing_commands, 1);
    // At rest: the fallback closes the brake.
    assert!(r.bus.braked());
    assert!(c.latency_ns <= PERIOD_NS, "{c:?}");
}

#[test]
fn a_command_of_an_older_tick_is_stale_and_not_sent() {
    let stale = Answer::Stale(Duration::from_micros(100));
    let mut r = rig(true, 10, &[FAST, stale, Answer::Never]);
    r.cycle();
    let c = r.cycle();
    assert_eq!(c.tick, 1);
    assert_eq!(r.io.counters().stale_commands, 1);
    assert!(c.command_missing, "tick 0's command is not tick 1's");
    assert!(r.bus.braked());
}

#[test]
fn a_silent_device_costs_the_sensor_window_never_the_command() {
    let mut r = rig(true, 10, &[FAST]);
    r.bus.silent = vec![codec().incl_cob_ids()[1]];
    let c = r.cycle();
    assert!(!c.complete);
    assert_eq!(r.io.counters().incomplete_cycles, 1);
    assert!(!c.command_missing, "the command still came");
    // The sample went out when the window closed, half the period after SYNC.
    let window = (PERIOD_NS as f64 * shipped().can.sensor_window_fraction) as u64;
    assert_eq!(c.marks[2] - c.marks[0], window);
    assert!(!r.chain.published[0].status.contains(SensorStatus::INCL2));
}

#[test]
fn a_cycle_more_than_a_period_late_skips_to_the_tick_wall_time_reached() {
    let mut r = rig(true, 100, &[FAST, FAST]);
    // The chain answering late costs the command, never the deadline: io
    // waits for it until the period ends, no longer.
    let mut slow = rig(
        true,
        100,
        &[Answer::After(Duration::from_nanos(PERIOD_NS * 3))],
    );
    let c = slow.cycle();
    assert!(c.command_missing && !c.deadline_missed);
    assert_eq!(slow.io.counters().deadline_misses, 0);
    // io itself preempted for 3.5 periods after its cycle: a deadline miss,
    // and the ticks the chair lived through meanwhile are not replayed.
    let c = r.io.cycle(&r.clock, &mut r.bus, &mut r.chain).unwrap();
    assert_eq!(c.tick, 0);
    r.clock.advance(Duration::from_nanos(PERIOD_NS * 35 / 10));
    let skipped = r.io.pace(&r.clock);
    assert_eq!(r.io.counters().deadline_misses, 1);
    assert_eq!(skipped, 2);
    assert_eq!(r.io.counters().skipped_ticks, 2);
    let next = r.cycle();
    assert_eq!(next.tick, 3);
    assert!(!next.command_missing);
}

#[test]
fn the_runs_last_tick_always_goes_out() {
    let mut r = rig(true, 5, &[FAST; 5]);
    r.cycle();
    r.clock.advance(Duration::from_secs(1));
    let skipped = r.io.pace(&r.clock);
    assert_eq!(skipped, 3, "skipped to the last tick, not past it");
    let last = r.cycle();
    assert_eq!(last.tick, 4);
    assert!(r.io.finished());
}

#[test]
fn lockstep_skips_the_ticks_that_passed_while_io_was_not_running() {
    let mut r = rig(false, 10_000, &[FAST, FAST]);
    r.cycle();
    // io stalled (SIGSTOP) for 10 s of wall time, far beyond its waits.
    r.clock.advance(Duration::from_secs(10));
    let c = r.cycle();
    // Beyond the two waits of the last cycle (2 x 2 s): 6 s of ticks.
    assert_eq!(c.skipped_before, 600);
    assert_eq!(c.tick, 601);
}

#[test]
fn after_a_lost_cycle_lockstep_waits_only_the_real_time_wait_until_inputs_are_back() {
    let mut r = rig(false, 100, &[Answer::Never]);
    let start = r.clock.now_ns();
    let c = r.cycle();
    assert!(c.command_missing);
    // The healthy lockstep wait: 2 s for the command.
    assert!(r.clock.now_ns() - start >= 2_000_000_000);
    let start = r.clock.now_ns();
    let c = r.cycle();
    assert!(c.command_missing);
    // Lost: one period, so an outage lasts in simulated time as in wall time.
    assert!(
        r.clock.now_ns() - start <= 2 * PERIOD_NS,
        "{}",
        r.clock.now_ns() - start
    );
}

/// Scenario: the brake's node goes silent on a chair at rest. After the
/// consumer time io tells the controller (no BRAKE bit), quick stops both
/// drives and closes the brake itself whatever the command says; the
/// event is there for the log.
#[test]
fn a_brake_whose_heartbeat_stops_gets_the_safe_stop_and_the_controller_is_told() {
    use canopen::cia402::controlword::{ENABLE_OPERATION, QUICK_STOP};
    let mut r = rig(false, 60, &[FAST; 60]);
    for _ in 0..20 {
        r.cycle();
    }
    assert!(!r.bus.braked(), "the controller's command: released");
    assert_eq!(r.bus.controlwords(), [ENABLE_OPERATION; 2]);
    let last = |r: &Rig| r.chain.published.last().copied().unwrap();
    assert!(last(&r).status.contains(msgs::SensorStatus::HEALTHY));
    assert!(r.io.bus_events().is_empty());
    r.bus.unheard = vec![0x31];
    for _ in 0..40 {
        r.cycle();
    }
    assert!(!last(&r).status.contains(msgs::SensorStatus::BRAKE));
    assert!(last(&r).status.contains(msgs::SensorStatus::DRIVE_LEFT));
    assert!(r.bus.braked(), "at rest: io's fallback closes it");
    assert_eq!(r.bus.controlwords(), [QUICK_STOP; 2]);
    let events: Vec<_> = r.io.bus_events().iter().map(|e| e.to_string()).collect();
    assert_eq!(events, ["brake: heartbeat lost"]);
}
