//! systemd's view of the set (sd_notify(3), unit `Type=notify`): READY=1
//! once every service is up, WATCHDOG=1 every half `WatchdogSec` while the
//! set is healthy (every service running with a fresh heartbeat), STATUS=
//! whenever the verdict changes, STOPPING=1 at the stop. A set whose chain
//! (io, estimator, controller) is not healthy gets no pings: a hung
//! supervisor and a chain service that stays down past its restart budget
//! end the same way, systemd stops the unit after `WatchdogSec` and
//! restarts it whole (`Restart=on-failure`); a recorder in trouble is told
//! in the status only (`launch::verdict_of`). Outside systemd (no
//! `NOTIFY_SOCKET`) nothing is sent.

use sd_notify::NotifyState;

/// When the next ping is due (pure; every instant is given).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pings {
    every_ns: u64,
    next_ns: u64,
}

impl Pings {
    /// Half the watchdog's timeout `watchdog_usec`, as sd_watchdog_enabled(3) advises.
    pub fn new(watchdog_usec: u64, now_ns: u64) -> Self {
        let every_ns = watchdog_usec.saturating_mul(1000) / 2;
        Self {
            every_ns,
            next_ns: now_ns,
        }
    }

    /// Whether to ping at `now_ns`, the set being `healthy`. An unhealthy set
    /// gets none, and a ping is due at once when it is healthy again.
    pub fn due(&mut self, now_ns: u64, healthy: bool) -> bool {
        if !healthy {
            self.next_ns = self.next_ns.min(now_ns);
            return false;
        }
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns = now_ns + self.every_ns;
        true
    }
}

/// The supervisor's notifications to systemd.
#[derive(Debug)]
pub struct Watchdog {
    pings: Option<Pings>,
    status: String,
    ready: bool,
}

/// A notification systemd could not take is logged, never fatal: the chair
/// drives on (the watchdog, if any, will tell).
fn send(states: &[NotifyState]) {
    if let Err(e) = sd_notify::notify(false, states) {
        tracing::warn!(error = %e, "systemd notification not sent");
    }
}

impl Watchdog {
    /// From the environment systemd gives the unit (`WATCHDOG_USEC`,
    /// `WATCHDOG_PID`); pings every half of it.
    pub fn from_env(now_ns: u64) -> Self {
        let mut usec = 0;
        let pings = sd_notify::watchdog_enabled(false, &mut usec).then(|| Pings::new(usec, now_ns));
        if let Some(p) = &pings {
            tracing::info!(
                ping_every_ms = p.every_ns / 1_000_000,
                "systemd watchdog enabled"
            );
        }
        Self {
            pings,
            status: String::new(),
            ready: false,
        }
    }

    /// The set is up: READY=1.
    pub fn ready(&mut self, status: &str) {
        self.status = status.to_string();
        self.ready = true;
        send(&[NotifyState::Ready, NotifyState::Status(status)]);
    }

    /// Each supervision step: `Ok(status)` for a healthy set, `Err(why)` not.
    pub fn step(&mut self, now_ns: u64, verdict: Result<String, String>) {
        let healthy = verdict.is_ok();
        let status = match verdict {
            Ok(s) | Err(s) => s,
        };
        if status != self.status {
            if healthy {
                tracing::info!(status = %status, "healthy");
            } else {
                tracing::error!(status = %status, "not healthy: no watchdog pings");
            }
            send(&[NotifyState::Status(&status)]);
            self.status = status;
        }
        if self.ready
            && let Some(p) = &mut self.pings
            && p.due(now_ns, healthy)
        {
            send(&[NotifyState::Watchdog]);
        }
    }

    /// A stop began: STOPPING=1.
    pub fn stopping(&mut self) {
        send(&[NotifyState::Stopping, NotifyState::Status("stopping")]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_healthy_set_pings_every_half_timeout_and_a_sick_one_never() {
        // WatchdogSec=2s: a ping a second.
        let mut p = Pings::new(2_000_000, 0);
        let pinged: Vec<u64> = (0..=50)
            .map(|i| i * 100 * MS)
            .filter(|t| p.due(*t, *t < 3000 * MS))
            .collect();
        assert_eq!(pinged, [0, 1000 * MS, 2000 * MS]);
        // Healthy again: a ping at once, then every second.
        assert!(p.due(6000 * MS, true));
        assert!(!p.due(6500 * MS, true));
        assert!(p.due(7000 * MS, true));
    }
}
