//! Every topic, its owner and its limits, defined once.
//!
//! | topic | publisher | subscribers |
//! |---|---|---|
//! | `sensors` | io | estimator, controller, logger, viewer, chair |
//! | `estimate` | estimator | controller, logger, viewer, chair |
//! | `command` | controller (exactly one) | io, logger, viewer, chair |
//! | `control` | controller | logger, viewer, chair |
//! | `truth` | plant (simulation only) | logger, viewer, chair |
//! | `timing` | io | logger, viewer |
//! | `health` | every service | chair, logger |
//! | `mode` | controller | logger, chair |
//! | `faults` | `chair fault` (when enabled) | chair, plant |
//! | `can/down` | io (SYNC, commands) | plant |
//! | `can/up` | plant (sensor frames), other devices | io |

/// A topic: the part of the service name after the run's prefix, and its limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    pub suffix: &'static str,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Samples a late subscriber may ask for.
    pub history: usize,
    /// Samples a subscriber's buffer holds.
    pub buffer: usize,
    /// Samples a recorder's (quiet subscriber's) buffer holds.
    pub recorder_buffer: usize,
    /// Overwrite the oldest sample when a buffer is full, also in lockstep
    /// (for topics outside the control path, joined by tools that do not
    /// know the run's mode).
    pub always_lossy: bool,
}

impl Topic {
    /// Full iceoryx2 service name, for example `chair/command`.
    pub fn name(&self, prefix: &str) -> String {
        format!("{prefix}/{}", self.suffix)
    }
}

const fn topic(suffix: &'static str, max_publishers: usize, buffer: usize) -> Topic {
    Topic {
        suffix,
        max_publishers,
        max_subscribers: 8,
        history: 0,
        buffer,
        recorder_buffer: 1024,
        always_lossy: false,
    }
}

pub const SENSORS: Topic = topic("sensors", 1, 64);
pub const ESTIMATE: Topic = topic("estimate", 1, 64);
/// Exactly one publisher: a second controller must be refused by iceoryx2.
pub const COMMAND: Topic = topic("command", 1, 64);
pub const CONTROL: Topic = topic("control", 1, 64);
pub const TRUTH: Topic = topic("truth", 1, 64);
/// io's per-cycle timing (read by recorders only).
pub const TIMING: Topic = topic("timing", 1, 64);
pub const HEALTH: Topic = Topic {
    history: 1,
    ..topic("health", 8, 64)
};
/// Changes of the safety state, with reasons.
pub const MODE: Topic = topic("mode", 1, 64);
/// Fault injection requests; history 0, so nothing is replayed to a late plant.
pub const FAULTS: Topic = Topic {
    always_lossy: true,
    ..topic("faults", 2, 16)
};
/// A CAN bus has many nodes: io and, in tests, an injector of bad frames.
pub const CAN_DOWN: Topic = topic("can/down", 2, 64);
/// The simulated devices and, in tests, an injector of bad frames.
pub const CAN_UP: Topic = topic("can/up", 2, 64);

pub const ALL: [Topic; 10] = [
    SENSORS, ESTIMATE, COMMAND, CONTROL, TRUTH, HEALTH, MODE, FAULTS, CAN_DOWN, CAN_UP,
];
