//! One launch and supervision loop for a set of services, shared by the
//! chair's own set (`chair-supervisor`) and the lab's (`chair run`): start
//! the services io depends on, wait until each reports ready, start io (the
//! clock master), then every 10 ms drain what the set published, note when a
//! restarted service is ready, kill a silent one (real time), and restart by
//! policy with the arguments of its next start.

use crate::process::Processes;
use crate::supervisor::{Action, Supervisor};
use crate::watch::Watch;
use anyhow::{Result, bail};
use ipc::Bus;
use msgs::ServiceId;
use onboard::time::Clock;
use service::recorder::{Sample, TopicRecorder};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The arguments of a service's `generation`-th start beyond the common ones.
pub type StartArgs<'a> = Box<dyn Fn(ServiceId, u32) -> Vec<String> + 'a>;

/// Whoever else wants the samples drained (the lab's evaluation).
pub type Sink<'s> = &'s mut dyn FnMut(&Sample);

pub struct Launch<'a, P: Processes, C: Clock> {
    pub sup: Supervisor<P, C>,
    pub watch: Watch,
    topics: TopicRecorder,
    /// Every service's command line (config, scenario, prefix, real time).
    common: Vec<String>,
    start_args: StartArgs<'a>,
    period_s: f64,
    /// Real time only: in lockstep a stopped consumer holds its publishers
    /// back (by design nothing is dropped), so one silence spreads.
    heartbeat_timeout: Option<Duration>,
}

/// How long services have to report ready after their start.
pub const READY_WITHIN: Duration = Duration::from_secs(30);
/// A killed logger's file holds what it flushed: up to two flush periods
/// (wall time) before its death.
const LOGGER_FLUSH_BOUND: Duration = Duration::from_millis(200);

impl<'a, P: Processes, C: Clock> Launch<'a, P, C> {
    /// `bus`: the supervisor's own node on the set's bus.
    pub fn new(
        sup: Supervisor<P, C>,
        bus: &Bus,
        common: Vec<String>,
        start_args: StartArgs<'a>,
        period_s: f64,
        heartbeat_timeout: Option<Duration>,
    ) -> Result<Self> {
        Ok(Self {
            sup,
            watch: Watch::default(),
            topics: TopicRecorder::new(bus)?,
            common,
            start_args,
            period_s,
            heartbeat_timeout,
        })
    }

    fn now_ns(&self) -> u64 {
        self.sup.clock().now_ns()
    }

    /// Start (or restart) `id`, carrying on from what the set last published.
    pub fn start(&mut self, id: ServiceId) -> Result<()> {
        let generation = self.sup.starts(id) + 1;
        let mut args = self.common.clone();
        args.extend((self.start_args)(id, generation));
        args.extend(
            self.watch
                .resume_args(id, generation, self.period_s, self.now_ns()),
        );
        self.sup.start(id, &args)
    }

    /// Wait up to `timeout` for the recorders' period, then take every
    /// sample the set published (also into `sink`).
    pub fn drain(&mut self, timeout: Duration, sink: Sink) -> Result<()> {
        self.topics.wait(timeout);
        let now = self.now_ns();
        let watch = &mut self.watch;
        self.topics.drain(&mut |s| {
            watch.see(&s, now);
            sink(&s);
        })?;
        watch.drained(now);
        Ok(())
    }

    /// Start `first`, wait until each has reported ready, then start io.
    pub fn bring_up(&mut self, first: &[ServiceId], stop: &AtomicBool, sink: Sink) -> Result<()> {
        for id in first {
            self.start(*id)?;
        }
        let ready_by = self.now_ns() + READY_WITHIN.as_nanos() as u64;
        loop {
            let waiting: Vec<&str> = first
                .iter()
                .filter(|s| !self.watch.ready(**s))
                .map(|s| s.name())
                .collect();
            if waiting.is_empty() {
                break;
            }
            interrupted(stop)?;
            self.sup.poll(0, 0)?;
            if self.now_ns() > ready_by {
                bail!(
                    "not ready within {} s: {}",
                    READY_WITHIN.as_secs(),
                    waiting.join(", ")
                );
            }
            self.drain(Duration::from_millis(50), sink)?;
        }
        self.watch.take_started();
        self.start(ServiceId::Io)
    }

    /// One supervision step; `inject` carries out the faults due at the
    /// newest tick (which it is given) before the supervisor polls. Returns
    /// that tick. A stop request is the caller's to look at.
    pub fn step(
        &mut self,
        sink: Sink,
        mut inject: impl FnMut(&mut Supervisor<P, C>, u64) -> Result<()>,
    ) -> Result<u64> {
        self.drain(Duration::from_millis(10), sink)?;
        let now_tick = self.watch.newest_tick();
        for id in self.watch.take_started() {
            // A restarted io starts where the chair is: its first tick.
            let tick = if id == ServiceId::Io {
                now_tick + 1
            } else {
                now_tick
            };
            self.sup.ready(id, tick);
        }
        inject(&mut self.sup, now_tick)?;
        if let Some(timeout) = self.heartbeat_timeout {
            self.kill_the_silent(timeout);
        }
        let logger_since = self.watch.tick_ago(LOGGER_FLUSH_BOUND, self.now_ns());
        for action in self.sup.poll(now_tick, logger_since)? {
            let Action::Restart(id) = action;
            self.start(id)?;
        }
        Ok(now_tick)
    }

    /// Kill whoever has gone silent: every service beats once a second
    /// whatever its inputs do (`service::Context::keep_alive`), so silence
    /// means hung.
    fn kill_the_silent(&mut self, timeout: Duration) {
        use ServiceId as S;
        for id in [S::Io, S::Estimator, S::Controller, S::Logger, S::Viewer] {
            self.sup
                .kill_if_silent(id, self.watch.last_heard_ns(id), timeout);
        }
    }

    /// Whether the set is healthy: every service of `chain` started is
    /// running and heard within `timeout`, none down for good. `Ok` says
    /// what runs (and what of the others does not), `Err` what of the chain
    /// does not. See [`verdict_of`].
    pub fn verdict(&self, timeout: Duration, chain: &[ServiceId]) -> Result<String, String> {
        let now = self.now_ns();
        let gone = self.sup.down_for_good();
        let states: Vec<(ServiceId, Health)> = self
            .sup
            .running()
            .map(|(id, running)| {
                let h = if gone.contains(&id) {
                    Health::DownForGood
                } else if !running {
                    Health::Restarting
                } else if !self.watch.fresh(id, now, timeout) {
                    Health::Silent
                } else {
                    Health::Up
                };
                (id, h)
            })
            .collect();
        verdict_of(&states, chain)
    }
}

/// A supervised service as its supervisor sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    Up,
    Restarting,
    Silent,
    DownForGood,
}

/// The set's verdict from each service's health: `Err` (no watchdog pings,
/// so systemd restarts the unit whole) only for a service of `chain`; the
/// others (the logger, the viewer) are restarted by their policy and told
/// in the status, but never take the chain down with them. A logger
/// starved beside busy processes on the emulated board went silent, was
/// restarted slowly, and its silence stopped the pings: systemd restarted
/// the whole unit, the chain braked (tools/board/guest-test, issue 40).
pub fn verdict_of(states: &[(ServiceId, Health)], chain: &[ServiceId]) -> Result<String, String> {
    let mut up = Vec::new();
    let (mut chain_problems, mut other_problems) = (Vec::new(), Vec::new());
    for &(id, h) in states {
        let name = id.name();
        let problem = match h {
            Health::Up => {
                up.push(name);
                continue;
            }
            Health::Restarting => format!("{name} restarting"),
            Health::Silent => format!("{name} silent"),
            Health::DownForGood => format!("{name} down for good"),
        };
        if chain.contains(&id) {
            chain_problems.push(problem);
        } else {
            other_problems.push(problem);
        }
    }
    if !chain_problems.is_empty() {
        chain_problems.extend(other_problems);
        return Err(chain_problems.join(", "));
    }
    let mut status = format!("running: {}", up.join(", "));
    if !other_problems.is_empty() {
        status.push_str(&format!("; {}", other_problems.join(", ")));
    }
    Ok(status)
}

/// The error of a run stopped by SIGINT or SIGTERM.
pub fn interrupted(stop: &AtomicBool) -> Result<()> {
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted");
    }
    Ok(())
}

#[cfg(test)]
mod verdict_tests {
    use super::*;
    use ServiceId as S;

    const CHAIN: [ServiceId; 3] = [S::Estimator, S::Controller, S::Io];

    #[test]
    fn a_recorder_in_trouble_is_told_and_the_chain_in_trouble_stops_the_pings() {
        let all_up = [
            (S::Estimator, Health::Up),
            (S::Logger, Health::Up),
            (S::Io, Health::Up),
        ];
        assert_eq!(
            verdict_of(&all_up, &CHAIN),
            Ok("running: estimator, logger, io".into())
        );
        for h in [Health::Silent, Health::Restarting, Health::DownForGood] {
            let logger = [
                (S::Estimator, Health::Up),
                (S::Logger, h),
                (S::Io, Health::Up),
            ];
            let v = verdict_of(&logger, &CHAIN).expect("a recorder never stops the pings");
            assert!(v.starts_with("running: estimator, io; logger "), "{v}");
            let io = [(S::Estimator, Health::Up), (S::Logger, h), (S::Io, h)];
            let e = verdict_of(&io, &CHAIN).expect_err("the chain's trouble stops them");
            assert!(e.starts_with("logger ") || e.starts_with("io "), "{e}");
            assert!(e.contains("io "), "{e}");
        }
    }
}
