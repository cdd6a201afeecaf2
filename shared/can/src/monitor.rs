//! The master in operation (io's side once the boot is done): a heartbeat
//! consumer per device (CiA 301), the drives' emergencies, and each
//! drive's controlword from the statusword it sent (CiA 402). Pure: frames
//! and the caller's time in; the controlwords, which actuators can act, and
//! what happened (for io's log) out.
//!
//! The rules:
//! - A device is up while its heartbeat comes (within the bus's
//!   `heartbeat_lost_ms`) and says operational. A boot-up message in
//!   operation is a device that restarted and lost its configuration; a
//!   heartbeat saying pre-operational or stopped is one whose restart went
//!   unheard (it was silent meanwhile) or that left operational on its own
//!   (CiA 301's error behaviour, 0x1029, takes a device to pre-operational
//!   on a communication error). Either is down until it is booted again
//!   (the gateway boots it alone: `canopen::master::Boot::node`). A boot
//!   that fails is tried again after [`REBOOT_RETRY_FIRST_S`], the wait
//!   doubling with each failure up to [`REBOOT_RETRY_MAX_S`]: a device that
//!   was busy or briefly gone comes back, and one that stays away costs a
//!   log line a minute, not one a cycle.
//! - A device lost is asked by SDO whether it is there (its device type,
//!   0x1000) on the same doubling waits: one that restarted while it could
//!   not be heard comes back with its description's heartbeat, none, and
//!   would stay lost for good. One that answers is booted again; one heard
//!   again is simply back.
//! - A drive can act when it is up, in Operation enabled and has no
//!   emergency outstanding; the brake when it is up. The motors may drive
//!   only while all three can act: a drive down stops the other one too
//!   (no chair driven on one wheel), and a brake that takes no command
//!   holds (its output's error value), so the motors must not push on it.
//! - While one cannot act, each drive not in Fault gets Quick stop (the
//!   safe stop; io sends zero torque and its brake decision besides). A
//!   drive in Fault is reset (the edge of bit 7) only with the chair at
//!   rest, at most once per [`FAULT_RESET_INTERVAL_S`] and
//!   [`FAULT_RESETS_MAX`] times a run: a fault that keeps coming back
//!   (an over-current that is a short) keeps the chair stopped.
//! - An emergency is cleared by the device's "error reset" (code 0) or by
//!   its drive leaving Fault.
//! - io's own CAN controller (socketcan's error frames, `error_frame`):
//!   bus-off means nothing io sends arrives: no actuator can act until the
//!   controller restarts or a device's frame comes in again (the devices'
//!   own RPDO timeouts stop the drives and hold the brake meanwhile). Error
//!   passive and warning are told (a bus degrading: a cable, a
//!   termination) and the chair drives on, watched by the heartbeats and
//!   each cycle's frames.

use crate::error_frame::ControllerEvent;
use canopen::NodeId;
use canopen::cia402::{Enabler, State as DriveState, Want};
use canopen::emcy::Emergency;
use canopen::heartbeat::{Consumer, Event as Beat};
use canopen::nmt::State as NmtState;
use msgs::CanFrame;

/// Fault resets of one drive a run may try.
pub const FAULT_RESETS_MAX: u32 = 3;
/// Time between two fault resets of one drive (s).
pub const FAULT_RESET_INTERVAL_S: f64 = 1.0;
/// The wait before a failed boot of a device is tried again (s); doubled
/// with each failure in a row.
pub const REBOOT_RETRY_FIRST_S: f64 = 1.0;
/// The longest wait between two boots of a device that keeps failing (s).
pub const REBOOT_RETRY_MAX_S: f64 = 60.0;

/// What io tells of the bus: each one a log line.
#[derive(Debug, Clone, PartialEq)]
pub enum BusEvent {
    /// No heartbeat for longer than the consumer time.
    Lost {
        device: String,
    },
    /// Its heartbeat says a state other than operational (io boots it
    /// again).
    NotOperational {
        device: String,
        state: NmtState,
    },
    /// A boot-up message in operation: the device restarted (io boots it
    /// again alone).
    Restarted {
        device: String,
    },
    /// Booted again after its restart (seconds from its reset).
    Reconfigured {
        device: String,
        boot_s: f64,
    },
    /// Its boot failed: down, and booted again after `retry_in_s`.
    NotReconfigured {
        device: String,
        error: String,
        retry_in_s: f64,
    },
    /// A failed boot tried again (the `attempt`-th boot in a row).
    BootRetry {
        device: String,
        attempt: u32,
    },
    /// Lost, yet it answered an SDO: alive without its heartbeat, so it
    /// restarted unheard (io boots it again).
    Unheard {
        device: String,
    },
    /// Heard operational again after it was down.
    Back {
        device: String,
    },
    Emergency {
        device: String,
        code: u16,
        meaning: &'static str,
    },
    EmergencyCleared {
        device: String,
    },
    /// The drive's statusword says Fault (or its reaction).
    DriveFault {
        device: String,
    },
    /// The CAN controller's own state (socketcan's error frames).
    Controller {
        event: ControllerEvent,
    },
    /// A fault reset sent (the n-th of the run).
    FaultReset {
        device: String,
        attempt: u32,
    },
    /// A drive in Operation enabled again after it was not.
    DriveEnabled {
        device: String,
    },
}

impl BusEvent {
    /// Whether it tells of a fault (a warning) rather than a recovery.
    pub fn is_fault(&self) -> bool {
        matches!(
            self,
            Self::Lost { .. }
                | Self::NotOperational { .. }
                | Self::Restarted { .. }
                | Self::NotReconfigured { .. }
                | Self::Unheard { .. }
                | Self::Emergency { .. }
                | Self::DriveFault { .. }
                | Self::Controller {
                    event: ControllerEvent::BusOff
                        | ControllerEvent::ErrorPassive
                        | ControllerEvent::ErrorWarning
                }
        )
    }
}

impl std::fmt::Display for BusEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Lost { device } => write!(f, "{device}: heartbeat lost"),
            Self::NotOperational { device, state } => {
                write!(
                    f,
                    "{device}: heartbeat says {}: booting it again",
                    state.name()
                )
            }
            Self::Restarted { device } => {
                write!(f, "{device}: restarted (boot-up message): booting it again")
            }
            Self::Reconfigured { device, boot_s } => {
                write!(f, "{device}: booted again in {boot_s:.3} s")
            }
            Self::NotReconfigured {
                device,
                error,
                retry_in_s,
            } => write!(
                f,
                "{device}: not booted again: {error}; next try in {retry_in_s:.0} s"
            ),
            Self::BootRetry { device, attempt } => {
                write!(f, "{device}: booting it again (try {attempt})")
            }
            Self::Unheard { device } => write!(
                f,
                "{device}: lost, yet it answers SDO (restarted unheard, no heartbeat): booting it again"
            ),
            Self::Back { device } => write!(f, "{device}: operational again"),
            Self::Emergency {
                device,
                code,
                meaning,
            } => write!(f, "{device}: emergency {code:#06x} ({meaning})"),
            Self::EmergencyCleared { device } => write!(f, "{device}: emergency cleared"),
            Self::DriveFault { device } => write!(f, "{device}: drive in Fault"),
            Self::FaultReset { device, attempt } => write!(
                f,
                "{device}: fault reset {attempt} of {FAULT_RESETS_MAX}, the chair at rest"
            ),
            Self::DriveEnabled { device } => write!(f, "{device}: operation enabled"),
            Self::Controller { event } => f.write_str(match event {
                ControllerEvent::BusOff => {
                    "bus-off: io's CAN controller left the bus (no command reaches a device)"
                }
                ControllerEvent::Restarted => "CAN controller restarted after bus-off",
                ControllerEvent::ErrorPassive => {
                    "CAN controller error passive (a failing cable or termination?): driving on, watched"
                }
                ControllerEvent::ErrorWarning => "CAN controller error warning level",
                ControllerEvent::Active => "CAN controller error active again",
            }),
        }
    }
}

#[derive(Debug, Clone)]
struct Watched {
    name: String,
    node: NodeId,
    beat: Consumer,
    /// To be booted (it restarted, or left operational) and not
    /// configured since.
    booting: bool,
    /// Boots of it that failed in a row.
    failures: u32,
    /// After a failed boot: when it is booted again.
    retry_at_s: Option<f64>,
    /// Lost: when it is next asked whether it is there, and how many asks
    /// went unanswered.
    ask_at_s: Option<f64>,
    asks: u32,
    up: bool,
}

/// The wait after `n` failures (or unanswered asks) in a row.
fn backoff_s(n: u32) -> f64 {
    (REBOOT_RETRY_FIRST_S * 2f64.powi(n.min(16) as i32)).min(REBOOT_RETRY_MAX_S)
}

impl Watched {
    fn is_up(&self) -> bool {
        !self.booting
            && self.retry_at_s.is_none()
            && self.beat.state() == Some(NmtState::Operational)
    }

    /// Down until booted again (no retry pending: a boot-up or a word of
    /// its state starts one at once).
    fn boot_now(&mut self) {
        self.booting = true;
        self.retry_at_s = None;
    }
}

#[derive(Debug, Clone)]
struct DriveLink {
    /// Index into the watched nodes.
    at: usize,
    enabler: Enabler,
    /// The state this cycle's statusword said.
    state: Option<DriveState>,
    /// Outstanding emergency code.
    emergency: Option<u16>,
    in_fault: bool,
    enabled: bool,
    resets: u32,
    last_reset_s: f64,
}

/// The devices io watches in operation, and the drives it enables.
#[derive(Debug, Clone)]
pub struct BusMonitor {
    nodes: Vec<Watched>,
    drives: [DriveLink; 2],
    brake: usize,
    now_s: f64,
    lost_after_s: f64,
    /// io's controller is bus-off: nothing it sends arrives.
    bus_off: bool,
    started: bool,
    events: Vec<BusEvent>,
    /// Lost devices to ask now (indices), the gateway's to send.
    asks_due: Vec<usize>,
}

impl BusMonitor {
    /// Watch `nodes` (name, node id): `drives` and `brake` index them;
    /// a device silent for `lost_after_s` is lost.
    pub fn new(
        nodes: &[(String, NodeId)],
        drives: [usize; 2],
        brake: usize,
        lost_after_s: f64,
    ) -> Self {
        let link = |at| DriveLink {
            at,
            enabler: Enabler::new(),
            state: None,
            emergency: None,
            in_fault: false,
            enabled: true,
            resets: 0,
            last_reset_s: f64::NEG_INFINITY,
        };
        Self {
            nodes: nodes
                .iter()
                .map(|(name, node)| Watched {
                    name: name.clone(),
                    node: *node,
                    beat: Consumer::new(*node, lost_after_s),
                    booting: false,
                    failures: 0,
                    retry_at_s: None,
                    ask_at_s: None,
                    asks: 0,
                    up: true,
                })
                .collect(),
            drives: drives.map(link),
            brake,
            now_s: 0.0,
            lost_after_s,
            bus_off: false,
            started: false,
            events: Vec::new(),
            asks_due: Vec::new(),
        }
    }

    /// A cycle begins at `now_s` (its SYNC). The first: the boot has just
    /// heard every device operational, and from then on silence is a loss.
    pub fn begin(&mut self, now_s: f64) {
        // A gap of half the consumer time is io not running (a stall), not
        // a cycle: what queued meanwhile is read stamped with the time
        // before it, so each device not yet lost gets its consumer time
        // from now (else every device is lost on io's return).
        if self.started && now_s - self.now_s > self.lost_after_s / 2.0 {
            for n in &mut self.nodes {
                n.beat.resume(now_s);
            }
        }
        self.now_s = now_s;
        if !self.started {
            self.started = true;
            for n in &mut self.nodes {
                n.beat.assume(NmtState::Operational, now_s);
            }
        }
        for d in &mut self.drives {
            d.state = None;
        }
        for (i, n) in self.nodes.iter_mut().enumerate() {
            if n.retry_at_s.is_some_and(|at| now_s >= at) {
                n.boot_now();
                self.events.push(BusEvent::BootRetry {
                    device: n.name.clone(),
                    attempt: n.failures + 1,
                });
            }
            if n.ask_at_s.is_some_and(|at| now_s >= at) {
                n.asks += 1;
                n.ask_at_s = Some(now_s + backoff_s(n.asks));
                self.asks_due.push(i);
            }
        }
    }

    /// The lost devices to ask now whether they are there.
    pub fn take_asks(&mut self) -> Vec<usize> {
        std::mem::take(&mut self.asks_due)
    }

    /// A lost device answered an SDO: it is there without its heartbeat
    /// (restarted unheard), so it is booted again. Nothing if it is no
    /// longer lost (heard meanwhile) or already booting.
    pub fn answered(&mut self, i: usize) {
        let n = &mut self.nodes[i];
        if n.ask_at_s.is_none() || n.booting {
            return;
        }
        n.ask_at_s = None;
        n.failures = 0;
        n.boot_now();
        self.events.push(BusEvent::Unheard {
            device: n.name.clone(),
        });
    }

    /// A service frame: true if it was a watched device's heartbeat or
    /// emergency (taken here). Before the first cycle, none is.
    pub fn on_frame(&mut self, f: &CanFrame) -> bool {
        if !self.started {
            // The boot's (its boot-up messages): the monitor starts after it.
            return false;
        }
        let now_s = self.now_s;
        for i in 0..self.nodes.len() {
            let is_beat = f.id == canopen::cob::heartbeat(self.nodes[i].node);
            if is_beat {
                self.heard();
                // Heard: not lost, nothing to ask.
                self.nodes[i].ask_at_s = None;
            }
            let n = &mut self.nodes[i];
            if let Some(event) = n.beat.on_frame(f, now_s) {
                // Each told once: the boot that follows resets it again
                // (its boot-up) and hears it pre-operational.
                match event {
                    Beat::BootUp if !n.booting => {
                        // Restarted by itself: a new start, not a retry.
                        n.failures = 0;
                        n.boot_now();
                        self.events.push(BusEvent::Restarted {
                            device: n.name.clone(),
                        });
                    }
                    Beat::State(state)
                        if state != NmtState::Operational
                            && !n.booting
                            && n.retry_at_s.is_none() =>
                    {
                        n.boot_now();
                        self.events.push(BusEvent::NotOperational {
                            device: n.name.clone(),
                            state,
                        });
                    }
                    Beat::BootUp | Beat::State(_) | Beat::Lost => {}
                }
                self.update_up(i);
                return true;
            }
            if is_beat {
                return true;
            }
            if let Some(e) = Emergency::parse(f, n.node) {
                let device = n.name.clone();
                if let Some(d) = self.drives.iter_mut().find(|d| d.at == i) {
                    d.emergency = (!e.is_reset()).then_some(e.code);
                }
                self.events.push(if e.is_reset() {
                    BusEvent::EmergencyCleared { device }
                } else {
                    BusEvent::Emergency {
                        device,
                        code: e.code,
                        meaning: e.meaning(),
                    }
                });
                return true;
            }
        }
        false
    }

    fn update_up(&mut self, i: usize) {
        let n = &mut self.nodes[i];
        let up = n.is_up();
        if up == n.up {
            return;
        }
        n.up = up;
        let device = n.name.clone();
        self.events.push(match (up, n.beat.state()) {
            (true, _) => BusEvent::Back { device },
            (false, None) => {
                if !n.booting {
                    n.ask_at_s = Some(self.now_s + backoff_s(0));
                    n.asks = 0;
                }
                BusEvent::Lost { device }
            }
            // Heard, not up: booting, told where that began.
            (false, Some(_)) => return,
        });
    }

    /// An error frame of io's own CAN controller.
    pub fn on_controller(&mut self, event: ControllerEvent) {
        let news = match event {
            // Each told once: a restart after the bus was heard again is old news.
            ControllerEvent::BusOff => !std::mem::replace(&mut self.bus_off, true),
            ControllerEvent::Restarted => std::mem::replace(&mut self.bus_off, false),
            _ => true,
        };
        if news {
            self.events.push(BusEvent::Controller { event });
        }
    }

    /// A device's frame came in: the bus carries frames again.
    fn heard(&mut self) {
        if self.bus_off {
            self.bus_off = false;
            self.events.push(BusEvent::Controller {
                event: ControllerEvent::Restarted,
            });
        }
    }

    /// A drive's statusword (`side` 0 left, 1 right) this cycle.
    pub fn on_statusword(&mut self, side: usize, statusword: u16) {
        self.heard();
        let d = &mut self.drives[side];
        let state = DriveState::from_statusword(statusword);
        d.state = state;
        let device = self.nodes[d.at].name.clone();
        let in_fault = matches!(
            state,
            Some(DriveState::Fault | DriveState::FaultReactionActive)
        );
        if in_fault && !d.in_fault {
            self.events.push(BusEvent::DriveFault {
                device: device.clone(),
            });
        }
        if d.in_fault && !in_fault && state.is_some() && d.emergency.take().is_some() {
            self.events.push(BusEvent::EmergencyCleared {
                device: device.clone(),
            });
        }
        d.in_fault = in_fault;
        let enabled = state == Some(DriveState::OperationEnabled);
        if enabled && !d.enabled {
            self.events.push(BusEvent::DriveEnabled { device });
        }
        d.enabled = enabled;
    }

    /// The frames of the cycle are in: a device silent too long is lost.
    pub fn end_of_intake(&mut self) {
        for i in 0..self.nodes.len() {
            self.nodes[i].beat.poll(self.now_s);
            self.update_up(i);
        }
    }

    /// Whether the left drive, the right drive and the brake can act.
    pub fn ready(&self) -> [bool; 3] {
        let drive = |d: &DriveLink| {
            self.nodes[d.at].is_up()
                && d.emergency.is_none()
                && d.state == Some(DriveState::OperationEnabled)
        };
        if self.bus_off {
            return [false; 3];
        }
        [
            drive(&self.drives[0]),
            drive(&self.drives[1]),
            self.nodes[self.brake].is_up(),
        ]
    }

    /// Whether the motors may drive: both drives and the brake can act.
    pub fn may_drive(&self) -> bool {
        self.ready().iter().all(|r| *r)
    }

    /// Each drive's controlword for this cycle; `at_rest`: the chair is
    /// still (a drive in Fault may be reset).
    pub fn controlwords(&mut self, at_rest: bool) -> [u16; 2] {
        let down = self.bus_off
            || !self.drives.iter().all(|d| self.nodes[d.at].is_up())
            || !self.nodes[self.brake].is_up()
            || self
                .drives
                .iter()
                .any(|d| d.emergency.is_some() || d.in_fault);
        let now_s = self.now_s;
        let mut words = [0u16; 2];
        for (side, w) in words.iter_mut().enumerate() {
            let d = &mut self.drives[side];
            let may_reset = at_rest
                && self.nodes[d.at].is_up()
                && d.resets < FAULT_RESETS_MAX
                && now_s - d.last_reset_s >= FAULT_RESET_INTERVAL_S;
            let want = if d.in_fault || !down {
                Want::Operation
            } else {
                Want::QuickStop
            };
            *w = d.enabler.controlword(d.state, want, may_reset);
            if *w & canopen::cia402::controlword::FAULT_RESET != 0 {
                d.resets += 1;
                d.last_reset_s = now_s;
                self.events.push(BusEvent::FaultReset {
                    device: self.nodes[d.at].name.clone(),
                    attempt: d.resets,
                });
            }
        }
        words
    }

    /// The devices (indices) to boot again now: restarted, not
    /// operational, or due for another try, and not configured since.
    pub fn to_boot(&self) -> impl Iterator<Item = usize> + '_ {
        self.nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.booting)
            .map(|(i, _)| i)
    }

    /// A device's boot ended: up again once its heartbeat says
    /// operational, or (`Err`) down and tried again after a wait that
    /// doubles with each failure in a row.
    pub fn booted_again(&mut self, i: usize, outcome: Result<f64, String>) {
        let now_s = self.now_s;
        let n = &mut self.nodes[i];
        n.booting = false;
        let device = n.name.clone();
        self.events.push(match outcome {
            Ok(boot_s) => {
                n.failures = 0;
                BusEvent::Reconfigured { device, boot_s }
            }
            Err(error) => {
                let retry_in_s = backoff_s(n.failures);
                n.failures += 1;
                n.retry_at_s = Some(now_s + retry_in_s);
                BusEvent::NotReconfigured {
                    device,
                    error,
                    retry_in_s,
                }
            }
        });
        self.update_up(i);
    }

    /// What happened since the last call.
    pub fn take_events(&mut self) -> Vec<BusEvent> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
mod tests;
