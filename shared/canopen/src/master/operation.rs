//! The master in operation, once the boot is done (CiA 301; CANopenNode's
//! and python-canopen's master keeps boot and operation in one place, and
//! so does this crate): a heartbeat consumer per device, a device booted
//! again alone when it restarted or left operational, a boot that failed
//! tried again after a wait that doubles, a lost device asked by SDO
//! whether it is there. Pure: frames and the caller's time in; frames to
//! send, which devices are up and what happened out. What the chair does
//! with its drives and brake (the CiA 402 profile, when the motors may
//! drive) is `can::BusMonitor`'s, on top of this.
//!
//! The rules:
//! - A device is up while its heartbeat comes (within the bus's
//!   `heartbeat_lost_ms`) and says operational. A boot-up message in
//!   operation is a device that restarted and lost its configuration; a
//!   heartbeat saying pre-operational or stopped is one whose restart went
//!   unheard (it was silent meanwhile) or that left operational on its own
//!   (CiA 301's error behaviour, 0x1029, takes a device to pre-operational
//!   on a communication error). Either is down until it is booted again
//!   ([`Boot::node`]). A boot that fails is tried again after
//!   [`REBOOT_RETRY_FIRST_S`], the wait doubling with each failure up to
//!   [`REBOOT_RETRY_MAX_S`]: a device that was busy or briefly gone comes
//!   back, and one that stays away costs a log line a minute, not one a
//!   cycle.
//! - A device lost is asked by SDO whether it is there (its device type,
//!   0x1000) on the same doubling waits: one that restarted while it could
//!   not be heard comes back with its description's heartbeat, none, and
//!   would stay lost for good. One that answers is booted again; one heard
//!   again is simply back.

use super::{Boot, BootTimes, NodeConfig};
use crate::heartbeat::{Consumer, Event as Beat};
use crate::nmt::State as NmtState;
use crate::sdo::{Client, Object};
use crate::{CanFrame, NodeId};

/// The wait before a failed boot of a device is tried again (s); doubled
/// with each failure in a row.
pub const REBOOT_RETRY_FIRST_S: f64 = 1.0;
/// The longest wait between two boots of a device that keeps failing (s).
pub const REBOOT_RETRY_MAX_S: f64 = 60.0;

/// What happened to a device in operation: each one a log line.
#[derive(Debug, Clone, PartialEq)]
pub enum NodeEvent {
    /// No heartbeat for longer than the consumer time.
    Lost { device: String },
    /// Its heartbeat says a state other than operational (booted again).
    NotOperational { device: String, state: NmtState },
    /// A boot-up message in operation: the device restarted (booted again
    /// alone).
    Restarted { device: String },
    /// Booted again after its restart (seconds from its reset).
    Reconfigured { device: String, boot_s: f64 },
    /// Its boot failed: down, and booted again after `retry_in_s`.
    NotReconfigured {
        device: String,
        error: String,
        retry_in_s: f64,
    },
    /// A failed boot tried again (the `attempt`-th boot in a row).
    BootRetry { device: String, attempt: u32 },
    /// Lost, yet it answered an SDO: alive without its heartbeat, so it
    /// restarted unheard (booted again).
    Unheard { device: String },
    /// Heard operational again after it was down.
    Back { device: String },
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

/// The boots and asks the master runs itself, where it knows the devices'
/// configurations.
#[derive(Debug, Clone)]
struct Services {
    configs: Vec<NodeConfig>,
    times: BootTimes,
    /// Devices booted again alone: its index, its boot.
    reboots: Vec<(usize, Boot)>,
    /// Lost devices asked whether they are there: its index, the SDO read
    /// of its device type under way.
    asks: Vec<(usize, Client)>,
}

/// A frame as the master took it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heard {
    /// A watched device's heartbeat (or boot-up).
    Heartbeat,
    /// Not a heartbeat (an SDO answer it may have taken too).
    Other,
}

/// The devices of a bus in operation.
#[derive(Debug, Clone)]
pub struct Master {
    nodes: Vec<Watched>,
    services: Option<Services>,
    now_s: f64,
    lost_after_s: f64,
    started: bool,
    events: Vec<NodeEvent>,
    /// Lost devices to ask now (indices), where the caller asks.
    asks_due: Vec<usize>,
    /// Frames to send (boots again, asks).
    out: Vec<CanFrame>,
}

impl Master {
    /// The master of `configs` (booted already), with `times` for the
    /// boots again; a device silent for `lost_after_s` is lost. It boots
    /// and asks by itself ([`Self::take_frames`]).
    pub fn new(configs: Vec<NodeConfig>, times: BootTimes, lost_after_s: f64) -> Self {
        let named: Vec<(String, NodeId)> =
            configs.iter().map(|c| (c.name.clone(), c.node)).collect();
        let mut m = Self::watching(&named, lost_after_s);
        m.services = Some(Services {
            configs,
            times,
            reboots: Vec::new(),
            asks: Vec::new(),
        });
        m
    }

    /// Only the watch over `nodes` (name, node id): the boots again and
    /// the asks are the caller's ([`Self::to_boot`], [`Self::take_asks`]).
    pub fn watching(nodes: &[(String, NodeId)], lost_after_s: f64) -> Self {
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
            services: None,
            now_s: 0.0,
            lost_after_s,
            started: false,
            events: Vec::new(),
            asks_due: Vec::new(),
            out: Vec::new(),
        }
    }

    /// Whether it has begun (its first cycle).
    pub fn started(&self) -> bool {
        self.started
    }

    /// The `i`-th device's name.
    pub fn name(&self, i: usize) -> &str {
        &self.nodes[i].name
    }

    /// The `i`-th device's node id.
    pub fn node(&self, i: usize) -> NodeId {
        self.nodes[i].node
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Whether the `i`-th device is up: heard operational, not booting.
    pub fn is_up(&self, i: usize) -> bool {
        self.nodes[i].is_up()
    }

    /// A cycle begins at `now_s`. The first: the boot has just heard every
    /// device operational, and from then on silence is a loss. Failed
    /// boots due are tried again, lost devices due are asked.
    pub fn begin(&mut self, now_s: f64) {
        // A gap of half the consumer time is the caller not running (a
        // stall), not a cycle: what queued meanwhile is read stamped with
        // the time before it, so each device not yet lost gets its
        // consumer time from now (else every device is lost on its return).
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
        for (i, n) in self.nodes.iter_mut().enumerate() {
            if n.retry_at_s.is_some_and(|at| now_s >= at) {
                n.boot_now();
                self.events.push(NodeEvent::BootRetry {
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
        if self.services.is_some() {
            self.run_asks();
            self.run_reboots();
        }
    }

    /// Lost devices due to be asked are sent an SDO read of their device
    /// type (0x1000); an ask unanswered in time ends (with the abort CiA
    /// 301 has the client send), and it is asked again later.
    fn run_asks(&mut self) {
        let now_s = self.now_s;
        let due = std::mem::take(&mut self.asks_due);
        let Some(s) = self.services.as_mut() else {
            return;
        };
        for i in due {
            if !s.asks.iter().any(|(j, _)| *j == i) {
                let mut client = Client::new(s.configs[i].node, s.times.sdo_s);
                let device_type = Object {
                    index: 0x1000,
                    sub: 0,
                };
                if let Ok(f) = client.upload(device_type, now_s) {
                    self.out.push(f);
                    s.asks.push((i, client));
                }
            }
        }
        let out = &mut self.out;
        s.asks.retain_mut(|(_, client)| match client.poll(now_s) {
            Some((_, abort)) => {
                out.push(abort);
                false
            }
            None => true,
        });
    }

    /// A device to boot (restarted, not operational, due for another try)
    /// is booted again alone; a boot that ended is told.
    fn run_reboots(&mut self) {
        let now_s = self.now_s;
        let to_boot: Vec<usize> = self.to_boot().collect();
        let Some(s) = self.services.as_mut() else {
            return;
        };
        let out = &mut self.out;
        for i in to_boot {
            if !s.reboots.iter().any(|(j, _)| *j == i) {
                let boot = Boot::node(s.configs[i].clone(), s.times, now_s, &mut |f| out.push(f));
                s.reboots.push((i, boot));
            }
        }
        let mut ended = Vec::new();
        s.reboots.retain_mut(|(i, boot)| {
            boot.poll(now_s, &mut |f| out.push(f));
            if !boot.finished() {
                return true;
            }
            let outcome = match boot.first_error() {
                Some(e) => Err(e.to_string()),
                None => Ok(boot
                    .reports()
                    .first()
                    .and_then(|r| r.outcome.clone().ok())
                    .unwrap_or(0.0)),
            };
            ended.push((*i, outcome));
            false
        });
        for (i, outcome) in ended {
            self.booted_again(i, outcome);
        }
    }

    /// The lost devices to ask now whether they are there (where the
    /// caller asks: [`Self::watching`]).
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
        self.events.push(NodeEvent::Unheard {
            device: n.name.clone(),
        });
    }

    /// A frame from the bus. Before the first cycle, none is taken (the
    /// boot's boot-up messages).
    pub fn on_frame(&mut self, f: &CanFrame) -> Heard {
        if !self.started {
            return Heard::Other;
        }
        let heard = self.on_heartbeat(f);
        let (now_s, out) = (self.now_s, &mut self.out);
        if let Some(s) = self.services.as_mut() {
            for (_, boot) in &mut s.reboots {
                boot.on_frame(f, now_s, &mut |r| out.push(r));
            }
            // Any answer, an abort too, says the device is there.
            let mut answered = Vec::new();
            s.asks.retain_mut(|(i, client)| match client.on_frame(f) {
                Some((_, reply)) => {
                    out.extend(reply);
                    answered.push(*i);
                    false
                }
                None => true,
            });
            for i in answered {
                self.answered(i);
            }
        }
        heard
    }

    fn on_heartbeat(&mut self, f: &CanFrame) -> Heard {
        let now_s = self.now_s;
        for i in 0..self.nodes.len() {
            let is_beat = f.id == crate::cob::heartbeat(self.nodes[i].node);
            if is_beat {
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
                        self.events.push(NodeEvent::Restarted {
                            device: n.name.clone(),
                        });
                    }
                    Beat::State(state)
                        if state != NmtState::Operational
                            && !n.booting
                            && n.retry_at_s.is_none() =>
                    {
                        n.boot_now();
                        self.events.push(NodeEvent::NotOperational {
                            device: n.name.clone(),
                            state,
                        });
                    }
                    Beat::BootUp | Beat::State(_) | Beat::Lost => {}
                }
                self.update_up(i);
                return Heard::Heartbeat;
            }
            if is_beat {
                return Heard::Heartbeat;
            }
        }
        Heard::Other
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
            (true, _) => NodeEvent::Back { device },
            (false, None) => {
                if !n.booting {
                    n.ask_at_s = Some(self.now_s + backoff_s(0));
                    n.asks = 0;
                }
                NodeEvent::Lost { device }
            }
            // Heard, not up: booting, told where that began.
            (false, Some(_)) => return,
        });
    }

    /// The frames of the cycle are in: a device silent too long is lost.
    pub fn end_of_intake(&mut self) {
        for i in 0..self.nodes.len() {
            self.nodes[i].beat.poll(self.now_s);
            self.update_up(i);
        }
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
                NodeEvent::Reconfigured { device, boot_s }
            }
            Err(error) => {
                let retry_in_s = backoff_s(n.failures);
                n.failures += 1;
                n.retry_at_s = Some(now_s + retry_in_s);
                NodeEvent::NotReconfigured {
                    device,
                    error,
                    retry_in_s,
                }
            }
        });
        self.update_up(i);
    }

    /// Frames to send after this cycle's SYNC (a device's boot again, an
    /// ask of a lost one).
    pub fn take_frames(&mut self) -> Vec<CanFrame> {
        std::mem::take(&mut self.out)
    }

    /// What happened since the last call, in order.
    pub fn take_events(&mut self) -> Vec<NodeEvent> {
        std::mem::take(&mut self.events)
    }
}
