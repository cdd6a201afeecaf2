//! io's watch over the chair's bus in operation, once the boot is done:
//! the devices (through `canopen::master::Master`), the drives'
//! emergencies, and each drive's controlword from the statusword it sent
//! (CiA 402). Pure: frames and the caller's time in; the controlwords,
//! which actuators can act, the frames the master sends, and what happened
//! (for io's log) out.
//!
//! The devices themselves (up while heard operational, booted again when
//! they restart or leave operational, a failed boot tried again after a
//! doubling wait, a lost one asked whether it is there) are the CiA 301
//! master's in operation, `canopen::master::Master`: one master for boot
//! and operation, as CANopenNode and python-canopen have it. Here, the
//! chair's own rules on top:
//!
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
use canopen::master::{BootTimes, Heard, Master, NodeConfig, NodeEvent};
use canopen::nmt::State as NmtState;
use msgs::CanFrame;

pub use canopen::master::{REBOOT_RETRY_FIRST_S, REBOOT_RETRY_MAX_S};

/// Fault resets of one drive a run may try.
pub const FAULT_RESETS_MAX: u32 = 3;
/// Time between two fault resets of one drive (s).
pub const FAULT_RESET_INTERVAL_S: f64 = 1.0;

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

impl From<NodeEvent> for BusEvent {
    fn from(e: NodeEvent) -> Self {
        match e {
            NodeEvent::Lost { device } => Self::Lost { device },
            NodeEvent::NotOperational { device, state } => Self::NotOperational { device, state },
            NodeEvent::Restarted { device } => Self::Restarted { device },
            NodeEvent::Reconfigured { device, boot_s } => Self::Reconfigured { device, boot_s },
            NodeEvent::NotReconfigured {
                device,
                error,
                retry_in_s,
            } => Self::NotReconfigured {
                device,
                error,
                retry_in_s,
            },
            NodeEvent::BootRetry { device, attempt } => Self::BootRetry { device, attempt },
            NodeEvent::Unheard { device } => Self::Unheard { device },
            NodeEvent::Back { device } => Self::Back { device },
        }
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
    master: Master,
    drives: [DriveLink; 2],
    brake: usize,
    now_s: f64,
    /// io's controller is bus-off: nothing it sends arrives.
    bus_off: bool,
    events: Vec<BusEvent>,
}

impl BusMonitor {
    /// Watch `nodes` (name, node id): `drives` and `brake` index them;
    /// a device silent for `lost_after_s` is lost. The boots again and
    /// the asks are the caller's ([`Self::to_boot`], [`Self::take_asks`]).
    pub fn new(
        nodes: &[(String, NodeId)],
        drives: [usize; 2],
        brake: usize,
        lost_after_s: f64,
    ) -> Self {
        Self::over(Master::watching(nodes, lost_after_s), drives, brake)
    }

    /// Watch the devices of `configs` with a master that boots them again
    /// and asks the lost ones by itself ([`Self::take_frames`]).
    pub fn booting(
        configs: Vec<NodeConfig>,
        times: BootTimes,
        drives: [usize; 2],
        brake: usize,
        lost_after_s: f64,
    ) -> Self {
        Self::over(Master::new(configs, times, lost_after_s), drives, brake)
    }

    fn over(master: Master, drives: [usize; 2], brake: usize) -> Self {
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
            master,
            drives: drives.map(link),
            brake,
            now_s: 0.0,
            bus_off: false,
            events: Vec::new(),
        }
    }

    /// The master's news, in order, after each call into it.
    fn drain(&mut self) {
        self.events
            .extend(self.master.take_events().into_iter().map(BusEvent::from));
    }

    /// A cycle begins at `now_s` (its SYNC). The first: the boot has just
    /// heard every device operational, and from then on silence is a loss.
    pub fn begin(&mut self, now_s: f64) {
        self.now_s = now_s;
        for d in &mut self.drives {
            d.state = None;
        }
        self.master.begin(now_s);
        self.drain();
    }

    /// The lost devices to ask now whether they are there.
    pub fn take_asks(&mut self) -> Vec<usize> {
        self.master.take_asks()
    }

    /// A lost device answered an SDO: it is booted again.
    pub fn answered(&mut self, i: usize) {
        self.master.answered(i);
        self.drain();
    }

    /// A service frame: true if it was a watched device's heartbeat or
    /// emergency (taken here). Before the first cycle, none is.
    pub fn on_frame(&mut self, f: &CanFrame) -> bool {
        if !self.master.started() {
            // The boot's (its boot-up messages): the monitor starts after it.
            return false;
        }
        let beat =
            (0..self.master.len()).any(|i| f.id == canopen::cob::heartbeat(self.master.node(i)));
        if beat {
            self.heard();
        }
        let heard = self.master.on_frame(f);
        self.drain();
        if heard == Heard::Heartbeat {
            return true;
        }
        for i in 0..self.master.len() {
            if let Some(e) = Emergency::parse(f, self.master.node(i)) {
                let device = self.master.name(i).to_string();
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
        let device = self.master.name(d.at).to_string();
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
        self.master.end_of_intake();
        self.drain();
    }

    /// Whether the left drive, the right drive and the brake can act.
    pub fn ready(&self) -> [bool; 3] {
        let drive = |d: &DriveLink| {
            self.master.is_up(d.at)
                && d.emergency.is_none()
                && d.state == Some(DriveState::OperationEnabled)
        };
        if self.bus_off {
            return [false; 3];
        }
        [
            drive(&self.drives[0]),
            drive(&self.drives[1]),
            self.master.is_up(self.brake),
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
            || !self.drives.iter().all(|d| self.master.is_up(d.at))
            || !self.master.is_up(self.brake)
            || self
                .drives
                .iter()
                .any(|d| d.emergency.is_some() || d.in_fault);
        let now_s = self.now_s;
        let mut words = [0u16; 2];
        for (side, w) in words.iter_mut().enumerate() {
            let d = &mut self.drives[side];
            let may_reset = at_rest
                && self.master.is_up(d.at)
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
                    device: self.master.name(d.at).to_string(),
                    attempt: d.resets,
                });
            }
        }
        words
    }

    /// The devices (indices) to boot again now: restarted, not
    /// operational, or due for another try, and not configured since.
    pub fn to_boot(&self) -> impl Iterator<Item = usize> + '_ {
        self.master.to_boot()
    }

    /// A device's boot ended (where the caller boots: [`Self::new`]).
    pub fn booted_again(&mut self, i: usize, outcome: Result<f64, String>) {
        self.master.booted_again(i, outcome);
        self.drain();
    }

    /// The master's frames to send after this cycle's SYNC (a device's
    /// boot again, an ask of a lost one: [`Self::booting`]).
    pub fn take_frames(&mut self) -> Vec<CanFrame> {
        self.master.take_frames()
    }

    /// What happened since the last call.
    pub fn take_events(&mut self) -> Vec<BusEvent> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
mod tests;
