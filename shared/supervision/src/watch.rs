//! What a supervisor hears of its set: each service's readiness and
//! heartbeats (the `health` topic), the newest tick the chain has reached,
//! and the controller's last parameter estimates, from which a restarted
//! service carries on. Fed every sample the supervisor drains, with the
//! instant it drained it (CLOCK_MONOTONIC, or a test's).

use msgs::ServiceId;
use service::args::{ControllerArgs, IoArgs};
use service::recorder::Sample;
use std::collections::VecDeque;
use std::time::Duration;

const SERVICES: usize = ServiceId::ALL.len();

#[derive(Debug, Default)]
pub struct Watch {
    /// By `ServiceId`: reported ready at least once.
    ready: [bool; SERVICES],
    /// Services whose new instance reported ready (first heartbeat), since last taken.
    started: Vec<ServiceId>,
    /// By `ServiceId`: when it was last heard on `health`.
    heard_ns: [Option<u64>; SERVICES],
    /// Last parameter estimates the controller published.
    last_phi: Option<[f64; 3]>,
    /// Newest tick of the chain (truth or sensors), and when it was seen.
    newest: Option<(u64, u64)>,
    /// The newest tick over the last second, by wall time.
    history: VecDeque<(u64, u64)>,
}

impl Watch {
    /// One sample, drained at `now_ns`.
    pub fn see(&mut self, s: &Sample, now_ns: u64) {
        match s {
            Sample::Truth(_) | Sample::Sensors(_) => {
                let tick = s.tick();
                if self.newest.is_none_or(|(t, _)| tick > t) {
                    self.newest = Some((tick, now_ns));
                }
            }
            Sample::Control(v) => self.last_phi = Some(v.phi_hat),
            Sample::Health(h) => {
                let Some(id) = ServiceId::from_u8(h.service) else {
                    return;
                };
                self.heard_ns[id as usize] = Some(now_ns);
                if h.state == service::state::READY {
                    self.ready[id as usize] = true;
                    if h.heartbeat == 1 {
                        self.started.push(id);
                    }
                }
            }
            _ => {}
        }
    }

    /// After a drain at `now_ns`: the newest tick goes into the last second's history.
    pub fn drained(&mut self, now_ns: u64) {
        if let Some((t, at)) = self.newest {
            self.history.push_back((at, t));
        }
        while self
            .history
            .front()
            .is_some_and(|(at, _)| now_ns.saturating_sub(*at) > 1_000_000_000)
        {
            self.history.pop_front();
        }
    }

    pub fn ready(&self, id: ServiceId) -> bool {
        self.ready[id as usize]
    }

    /// Services whose new instance has reported ready since the last call.
    pub fn take_started(&mut self) -> Vec<ServiceId> {
        std::mem::take(&mut self.started)
    }

    pub fn last_heard_ns(&self, id: ServiceId) -> Option<u64> {
        self.heard_ns[id as usize]
    }

    /// Heard within `timeout` of `now_ns`.
    pub fn fresh(&self, id: ServiceId, now_ns: u64, timeout: Duration) -> bool {
        self.heard_ns[id as usize]
            .is_some_and(|t| now_ns.saturating_sub(t) <= timeout.as_nanos() as u64)
    }

    pub fn newest_tick(&self) -> u64 {
        self.newest.map_or(0, |(t, _)| t)
    }

    /// The newest tick as it was `ago` before `now_ns`.
    pub fn tick_ago(&self, ago: Duration, now_ns: u64) -> u64 {
        let then = now_ns.saturating_sub(ago.as_nanos() as u64);
        self.history
            .iter()
            .rev()
            .find(|(at, _)| *at <= then)
            .or(self.history.front())
            .map_or(0, |(_, t)| *t)
    }

    /// What a (re)started service carries on from: io from the tick wall time
    /// has reached at `now_ns` (the ticks that passed while it was down pass
    /// for the chair too), a restarted controller from the last published phi_hat.
    pub fn resume_args(
        &self,
        id: ServiceId,
        generation: u32,
        period_s: f64,
        now_ns: u64,
    ) -> Vec<String> {
        match id {
            ServiceId::Io => {
                let first = self.newest.map_or(0, |(t, at)| {
                    t + 1 + (now_ns.saturating_sub(at) as f64 * 1e-9 / period_s) as u64
                });
                IoArgs {
                    first_tick: Some(first),
                    ..IoArgs::default()
                }
                .to_args()
            }
            ServiceId::Controller if generation > 1 => ControllerArgs {
                resume_phi: self.last_phi,
            }
            .to_args(),
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{ControllerTelemetry, Header, Health, SensorSample};

    const S: u64 = 1_000_000_000;

    fn health(id: ServiceId, state: u8, heartbeat: u64) -> Sample {
        Sample::Health(Health {
            service: id as u8,
            state,
            heartbeat,
            ..Health::default()
        })
    }

    fn sensors(tick: u64) -> Sample {
        Sample::Sensors(SensorSample {
            header: Header {
                tick,
                ..Header::default()
            },
            ..SensorSample::default()
        })
    }

    #[test]
    fn readiness_restarts_and_heartbeats_are_heard() {
        let mut w = Watch::default();
        w.see(&health(ServiceId::Io, service::state::STARTING, 1), 0);
        assert!(!w.ready(ServiceId::Io));
        w.see(&health(ServiceId::Io, service::state::READY, 1), S);
        w.see(&health(ServiceId::Io, service::state::READY, 2), 2 * S);
        assert!(w.ready(ServiceId::Io));
        assert_eq!(
            w.take_started(),
            [ServiceId::Io],
            "the first heartbeat only"
        );
        assert!(w.take_started().is_empty());
        let timeout = Duration::from_secs(3);
        assert!(w.fresh(ServiceId::Io, 5 * S, timeout));
        assert!(!w.fresh(ServiceId::Io, 5 * S + 1, timeout));
        assert!(!w.fresh(ServiceId::Estimator, 0, timeout));
    }

    #[test]
    fn a_restarted_io_starts_at_the_tick_wall_time_has_reached() {
        let mut w = Watch::default();
        assert_eq!(
            w.resume_args(ServiceId::Io, 1, 0.01, 0),
            ["--first-tick", "0"]
        );
        w.see(&sensors(499), 10 * S);
        // 0.25 s later at 100 Hz: 25 ticks have passed for the chair.
        assert_eq!(
            w.resume_args(ServiceId::Io, 2, 0.01, 10 * S + S / 4),
            ["--first-tick", "525"]
        );
    }

    #[test]
    fn a_restarted_controller_resumes_from_the_last_estimates() {
        let mut w = Watch::default();
        assert!(w.resume_args(ServiceId::Controller, 2, 0.01, 0).is_empty());
        w.see(
            &Sample::Control(ControllerTelemetry {
                phi_hat: [90.0, 120.0, 1.5],
                ..ControllerTelemetry::default()
            }),
            0,
        );
        assert!(
            w.resume_args(ServiceId::Controller, 1, 0.01, 0).is_empty(),
            "first start"
        );
        assert_eq!(
            w.resume_args(ServiceId::Controller, 2, 0.01, 0),
            ["--resume-phi", "90,120,1.5"]
        );
    }

    #[test]
    fn the_tick_of_a_moment_ago_comes_from_the_last_second() {
        let mut w = Watch::default();
        for i in 0..20u64 {
            w.see(&sensors(i * 10), i * S / 10);
            w.drained(i * S / 10);
        }
        // At 1.9 s: 0.2 s ago the chain was at tick 170.
        assert_eq!(w.tick_ago(Duration::from_millis(200), 19 * S / 10), 170);
        // Longer ago than the history holds: its oldest.
        assert_eq!(w.tick_ago(Duration::from_secs(5), 19 * S / 10), 90);
    }
}
