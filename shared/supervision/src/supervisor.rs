//! The processes of a running set under their restart policies: started,
//! reaped, restarted after their backoff ([`RestartBudget`]), killed when
//! silent, faulted on request ([`ProcessFault`]), and stopped. Every restart
//! is recorded ([`RestartRecord`]). Restarts stop the moment a stop begins,
//! so no restart races a stop. Written against [`Processes`] and a
//! [`Clock`], so the rules are tested on fake processes and fake time.

use crate::fault::{ProcessFault, ProcessFaultKind};
use crate::policy::{Decision, RestartBudget};
use crate::process::Processes;
use anyhow::{Result, bail};
use chair_config::SupervisionParams;
use msgs::ServiceId;
use onboard::time::Clock;
use std::time::Duration;

/// A service that went down at `down_tick`, and the tick its new instance
/// reported ready at (`None`: never, or not restarted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartRecord {
    pub service: ServiceId,
    pub down_tick: u64,
    pub ready_tick: Option<u64>,
}

/// What the services of a set are to its supervisor.
#[derive(Debug, Clone, Default)]
pub struct Roles {
    /// Needed for the set to go on: one of them down for good is an error
    /// that ends the supervision (the lab's io and plant).
    pub essential: Vec<ServiceId>,
    /// May exit cleanly when its work is done (the lab's io at the end of a
    /// scenario): not a failure, not restarted.
    pub finishes: Option<ServiceId>,
}

struct Supervised<Child> {
    id: ServiceId,
    child: Option<Child>,
    budget: RestartBudget,
    restart_at_ns: Option<u64>,
    stalled_until_ns: Option<u64>,
    /// Index into `records` of the restart waiting for its service to be ready.
    awaiting_ready: Option<usize>,
    /// How many times the service has been started.
    generation: u32,
    started_at_ns: u64,
    /// This instance was sent SIGKILL as hung: a process starved of the CPU
    /// takes its time to die too, and is not killed (nor told of) again.
    killed_as_hung: bool,
    /// Down and not to be restarted (its policy, or its budget spent).
    down_for_good: bool,
}

/// What the caller must do after [`Supervisor::poll`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Start this service again (the caller adds the per-start arguments).
    Restart(ServiceId),
}

pub struct Supervisor<P: Processes, C: Clock> {
    procs: P,
    clock: C,
    services: Vec<Supervised<P::Child>>,
    params: SupervisionParams,
    roles: Roles,
    stopping: bool,
    pub records: Vec<RestartRecord>,
}

/// How long services have to stop after SIGTERM before they are killed.
pub const STOP_WITHIN: Duration = Duration::from_secs(3);

// A recorder's stop drains what waits for up to `STOP_DRAIN`, then flushes
// (half a second here): the kill must not cut that short.
const _: () = assert!(STOP_WITHIN.as_millis() >= service::recorder::STOP_DRAIN.as_millis() + 500);

impl<P: Processes, C: Clock> Supervisor<P, C> {
    pub fn new(params: &SupervisionParams, roles: Roles, procs: P, clock: C) -> Self {
        Self {
            procs,
            clock,
            services: Vec::new(),
            params: params.clone(),
            roles,
            stopping: false,
            records: Vec::new(),
        }
    }

    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// From now on, these roles (the chair's set: every service essential
    /// while it comes up, none once up, where the watchdog takes over).
    pub fn set_roles(&mut self, roles: Roles) {
        self.roles = roles;
    }

    /// How often `id` has been started so far (0: never).
    pub fn starts(&self, id: ServiceId) -> u32 {
        self.find(id).map_or(0, |s| s.generation)
    }

    fn find(&self, id: ServiceId) -> Option<&Supervised<P::Child>> {
        self.services.iter().find(|s| s.id == id)
    }

    fn get(&mut self, id: ServiceId) -> Option<&mut Supervised<P::Child>> {
        self.services.iter_mut().find(|s| s.id == id)
    }

    /// Start a service under its policy (one without a policy, the plant,
    /// is never restarted).
    pub fn start(&mut self, id: ServiceId, args: &[String]) -> Result<()> {
        let child = self.procs.spawn(id, args)?;
        let now = self.clock.now_ns();
        match self.get(id) {
            Some(s) => {
                s.child = Some(child);
                s.generation += 1;
                s.started_at_ns = now;
                s.killed_as_hung = false;
                s.down_for_good = false;
            }
            None => {
                let budget = self
                    .params
                    .policy(id)
                    .map_or_else(RestartBudget::never, |p| RestartBudget::new(*p));
                self.services.push(Supervised {
                    id,
                    child: Some(child),
                    budget,
                    restart_at_ns: None,
                    stalled_until_ns: None,
                    awaiting_ready: None,
                    generation: 1,
                    started_at_ns: now,
                    killed_as_hung: false,
                    down_for_good: false,
                });
            }
        }
        Ok(())
    }

    /// The service's new instance reported ready at `tick`.
    pub fn ready(&mut self, id: ServiceId, tick: u64) {
        if let Some(i) = self.get(id).and_then(|s| s.awaiting_ready.take()) {
            self.records[i].ready_tick = Some(tick);
            tracing::info!(service = id.name(), tick, "restarted service ready");
        }
    }

    /// Kill `id` as hung when neither its start nor its last heartbeat
    /// (`last_heard_ns`) is within `timeout`; its exit is then handled like
    /// any other (restart by policy). A service stalled by a fault is left alone.
    pub fn kill_if_silent(&mut self, id: ServiceId, last_heard_ns: Option<u64>, timeout: Duration) {
        let now = self.clock.now_ns();
        let Some(s) = self.services.iter_mut().find(|s| s.id == id) else {
            return;
        };
        let (Some(child), None, false) = (&s.child, s.stalled_until_ns, s.killed_as_hung) else {
            return;
        };
        let heard = last_heard_ns.map_or(s.started_at_ns, |h| h.max(s.started_at_ns));
        let silent = Duration::from_nanos(now.saturating_sub(heard));
        if silent > timeout {
            tracing::error!(
                service = id.name(),
                silent_s = silent.as_secs_f64(),
                "no heartbeat: killing it as hung"
            );
            self.procs.signal(child, libc::SIGKILL);
            s.killed_as_hung = true;
        }
    }

    /// Carry out a process fault now.
    pub fn inject(&mut self, f: &ProcessFault) {
        let name = f.service.name();
        let now = self.clock.now_ns();
        let Some(s) = self.services.iter_mut().find(|s| s.id == f.service) else {
            tracing::warn!(service = name, "fault for a service that is not running");
            return;
        };
        let Some(child) = &s.child else {
            tracing::warn!(service = name, "fault for a service that is down");
            return;
        };
        match f.kind {
            ProcessFaultKind::Kill => {
                tracing::warn!(service = name, "fault: SIGKILL");
                self.procs.signal(child, libc::SIGKILL);
            }
            ProcessFaultKind::Stall { duration_s } => {
                tracing::warn!(service = name, duration_s, "fault: SIGSTOP");
                self.procs.signal(child, libc::SIGSTOP);
                s.stalled_until_ns = Some(now + (duration_s * 1e9) as u64);
            }
        }
    }

    /// Wait until `id` has stopped itself for a fault due
    /// (`chair-io --hold-after`), for at most `within`; `false` if it did
    /// not. A service not running counts as stopped.
    pub fn await_stopped(&mut self, id: ServiceId, within: Duration) -> bool {
        let Some(child) = self
            .services
            .iter()
            .find(|s| s.id == id)
            .and_then(|s| s.child.as_ref())
        else {
            return true;
        };
        let until = std::time::Instant::now() + within;
        loop {
            if self.procs.stopped(child) {
                return true;
            }
            if std::time::Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Continue `id` after [`Self::await_stopped`] (SIGCONT); one stalled by
    /// a fault stays stopped until the stall is over.
    pub fn resume(&mut self, id: ServiceId) {
        if let Some(s) = self.services.iter().find(|s| s.id == id)
            && let (Some(child), None) = (&s.child, s.stalled_until_ns)
        {
            self.procs.signal(child, libc::SIGCONT);
        }
    }

    /// Carry out every process fault asked for on the `faults` topic
    /// (`chair fault`; a device's faults are the devices' business).
    pub fn inject_requested(
        &mut self,
        requests: &ipc::Subscriber<msgs::FaultRequest>,
    ) -> Result<()> {
        while let Some(r) = requests.try_recv()? {
            if let Some(f) = ProcessFault::from_request(&r) {
                self.inject(&f);
            }
        }
        Ok(())
    }

    /// Reap, resume stalled services, and decide restarts. `now_tick` is the
    /// newest tick seen; a dead logger's downtime begins at `logger_since`
    /// (its last flush). A service of [`Roles::essential`] down for good is
    /// an error.
    pub fn poll(&mut self, now_tick: u64, logger_since: u64) -> Result<Vec<Action>> {
        let mut actions = Vec::new();
        let now = self.clock.now_ns();
        for s in &mut self.services {
            if let (Some(until), Some(child)) = (s.stalled_until_ns, &s.child)
                && now >= until
            {
                tracing::info!(service = s.id.name(), "fault over: SIGCONT");
                self.procs.signal(child, libc::SIGCONT);
                s.stalled_until_ns = None;
            }
            if let Some(at) = s.restart_at_ns
                && now >= at
                && !self.stopping
            {
                s.restart_at_ns = None;
                actions.push(Action::Restart(s.id));
                continue;
            }
            let Some(child) = &mut s.child else { continue };
            let Some(exit) = self.procs.try_exit(child)? else {
                continue;
            };
            s.child = None;
            s.stalled_until_ns = None;
            let id = s.id;
            let name = id.name();
            if self.roles.finishes == Some(id) && exit.success() {
                continue;
            }
            let cause = if exit.success() {
                None
            } else {
                self.procs.last_error(id)
            };
            match &cause {
                Some(error) => {
                    tracing::warn!(service = name, %exit, tick = now_tick, %error, "service exited")
                }
                None => tracing::warn!(service = name, %exit, tick = now_tick, "service exited"),
            }
            // Its subscriptions would hold lockstep publishers back forever.
            ipc::cleanup_dead_nodes();
            let decision = s.budget.on_exit(!exit.success(), now, self.stopping);
            self.records.push(RestartRecord {
                service: id,
                down_tick: if id == ServiceId::Logger {
                    logger_since
                } else {
                    now_tick
                },
                ready_tick: None,
            });
            match decision {
                Decision::Restart { at_ns, backoff } => {
                    s.restart_at_ns = Some(at_ns);
                    s.awaiting_ready = Some(self.records.len() - 1);
                    tracing::info!(
                        service = name,
                        backoff_ms = backoff.as_secs_f64() * 1e3,
                        "restarting"
                    );
                }
                Decision::Stopping => {}
                Decision::NotRestarted | Decision::BudgetSpent { .. } => {
                    s.down_for_good = true;
                    let why = match decision {
                        Decision::BudgetSpent {
                            max_restarts,
                            window_s,
                        } => format!("{max_restarts} restarts within {window_s} s already spent"),
                        _ => "its policy does not restart it".into(),
                    };
                    let error = cause.map_or(String::new(), |c| format!("; it failed with: {c}"));
                    if self.roles.essential.contains(&id) {
                        bail!("chair-{name} exited ({exit}) and is not restarted: {why}{error}");
                    }
                    tracing::error!(service = name, "stays down: {why}{error}");
                }
            }
        }
        Ok(actions)
    }

    /// Services down and not to be restarted.
    pub fn down_for_good(&self) -> Vec<ServiceId> {
        self.services
            .iter()
            .filter(|s| s.down_for_good)
            .map(|s| s.id)
            .collect()
    }

    /// Whether every service started is running now.
    pub fn all_running(&self) -> bool {
        self.services.iter().all(|s| s.child.is_some())
    }

    /// Every service started, and whether it is running now.
    pub fn running(&self) -> impl Iterator<Item = (ServiceId, bool)> + '_ {
        self.services.iter().map(|s| (s.id, s.child.is_some()))
    }

    /// No more restarts from now on; resume any stalled service so it can stop.
    pub fn begin_stop(&mut self) {
        self.stopping = true;
        for s in &mut self.services {
            s.restart_at_ns = None;
            if let (Some(_), Some(child)) = (s.stalled_until_ns.take(), &s.child) {
                self.procs.signal(child, libc::SIGCONT);
            }
        }
    }

    /// Whether `id` has exited by itself (io at the end of a scenario).
    pub fn exited_cleanly(&self, id: ServiceId) -> bool {
        self.find(id).is_some_and(|s| {
            s.child.is_none()
                && s.restart_at_ns.is_none()
                && s.awaiting_ready.is_none()
                && !s.down_for_good
        })
    }

    /// SIGTERM everyone, wait up to [`STOP_WITHIN`], SIGKILL whoever is
    /// left; reap all.
    pub fn stop_all(&mut self) {
        self.begin_stop();
        // Every sample is in the logger's buffers by now; it drains them on SIGTERM.
        for s in &self.services {
            if let Some(c) = &s.child {
                self.procs.signal(c, libc::SIGTERM);
            }
        }
        let deadline = self.clock.now_ns() + STOP_WITHIN.as_nanos() as u64;
        loop {
            for s in &mut self.services {
                if let Some(c) = &mut s.child
                    && !matches!(self.procs.try_exit(c), Ok(None))
                {
                    s.child = None;
                }
            }
            let now = self.clock.now_ns();
            if self.services.iter().all(|s| s.child.is_none()) || now >= deadline {
                break;
            }
            self.clock.sleep_until_ns(now + 10_000_000);
        }
        for s in &mut self.services {
            if let Some(mut c) = s.child.take() {
                tracing::warn!(service = s.id.name(), "did not stop on SIGTERM; killing it");
                self.procs.kill(&mut c);
            }
        }
    }
}

/// The file of a service's `generation`-th start: `first` itself for the
/// first, `STEM.N.EXT` for the N-th restart (nothing of a killed
/// predecessor is overwritten): `recording.rrd`, then `recording.1.rrd`,
/// `recording.2.rrd`, ... after restarts of the logger.
pub fn part_path(first: &std::path::Path, generation: u32) -> std::path::PathBuf {
    if generation <= 1 {
        return first.to_path_buf();
    }
    let stem = first.file_stem().unwrap_or_default().to_string_lossy();
    let ext = first.extension().unwrap_or_default().to_string_lossy();
    first.with_file_name(format!("{stem}.{}.{ext}", generation - 1))
}

#[cfg(test)]
mod tests;
