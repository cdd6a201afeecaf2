//! One launch and supervision loop for a set of services, shared by the
//! simulated set (`chair run`) and the chair's own (`chair run --hardware`):
//! start the services io depends on, wait until each reports ready, start io
//! (the clock master), then every 10 ms drain the recorder, note when a
//! restarted service is ready, kill a silent one (real time), and restart by
//! policy with the arguments of its next start.

use crate::recorder::Recorder;
use crate::supervisor::{Action, Supervisor};
use anyhow::{Result, bail};
use msgs::ServiceId;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The arguments of a service's `generation`-th start beyond the common ones.
pub type StartArgs<'a> = Box<dyn Fn(ServiceId, u32) -> Vec<String> + 'a>;

pub struct Launch<'a> {
    pub sup: Supervisor,
    pub rec: Recorder,
    /// Every service's command line (config, scenario, prefix, real time).
    common: Vec<String>,
    start_args: StartArgs<'a>,
    period_s: f64,
    /// Real time only: in lockstep a stopped consumer holds its publishers
    /// back (by design nothing is dropped), so one silence spreads.
    heartbeat_timeout: Option<Duration>,
}

/// How long services have to report ready after their start.
const READY_WITHIN: Duration = Duration::from_secs(30);
/// A killed logger's file holds what it flushed: up to two flush periods
/// (wall time) before its death.
const LOGGER_FLUSH_BOUND: Duration = Duration::from_millis(200);

impl<'a> Launch<'a> {
    pub fn new(
        sup: Supervisor,
        rec: Recorder,
        common: Vec<String>,
        start_args: StartArgs<'a>,
        period_s: f64,
        heartbeat_timeout: Option<Duration>,
    ) -> Self {
        Self {
            sup,
            rec,
            common,
            start_args,
            period_s,
            heartbeat_timeout,
        }
    }

    /// Start (or restart) `id`, carrying on from what the set last published.
    pub fn start(&mut self, id: ServiceId) -> Result<()> {
        let generation = self.sup.starts(id) + 1;
        let mut args = self.common.clone();
        args.extend((self.start_args)(id, generation));
        args.extend(self.rec.resume_args(id, generation, self.period_s));
        self.sup.start(id, &args)
    }

    /// Start `first`, wait until each has reported ready, then start io.
    pub fn bring_up(&mut self, first: &[ServiceId], stop: &AtomicBool) -> Result<()> {
        for id in first {
            self.start(*id)?;
        }
        let ready_by = Instant::now() + READY_WITHIN;
        loop {
            let waiting: Vec<&str> = first
                .iter()
                .filter(|s| !self.rec.ready[**s as usize])
                .map(|s| s.name())
                .collect();
            if waiting.is_empty() {
                break;
            }
            interrupted(stop)?;
            self.sup.poll(0, 0)?;
            if Instant::now() > ready_by {
                bail!(
                    "not ready within {} s: {}",
                    READY_WITHIN.as_secs(),
                    waiting.join(", ")
                );
            }
            self.rec.wait_and_drain(Duration::from_millis(50))?;
        }
        self.rec.started.clear();
        self.start(ServiceId::Io)
    }

    /// One supervision step; `inject` carries out the faults due at the
    /// newest tick (which it is given) before the supervisor polls. Returns
    /// that tick. A stop request is the caller's to look at.
    pub fn step(
        &mut self,
        mut inject: impl FnMut(&mut Supervisor, u64) -> Result<()>,
    ) -> Result<u64> {
        self.rec.wait_and_drain(Duration::from_millis(10))?;
        let now_tick = self.rec.newest_tick();
        for id in std::mem::take(&mut self.rec.started) {
            // A restarted io starts where the chair is: its first tick.
            let tick = if id == ServiceId::Io {
                self.rec.newest_tick() + 1
            } else {
                now_tick
            };
            self.sup.ready(id, tick);
        }
        inject(&mut self.sup, now_tick)?;
        if let Some(timeout) = self.heartbeat_timeout {
            self.rec.watch_heartbeats(&mut self.sup, timeout);
        }
        let logger_since = self.rec.tick_ago(LOGGER_FLUSH_BOUND);
        for action in self.sup.poll(now_tick, logger_since)? {
            let Action::Restart(id) = action;
            self.start(id)?;
        }
        Ok(now_tick)
    }
}

/// The error of a run stopped by SIGINT or SIGTERM.
pub fn interrupted(stop: &AtomicBool) -> Result<()> {
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted");
    }
    Ok(())
}
