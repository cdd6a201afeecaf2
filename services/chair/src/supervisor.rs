//! Supervision of a running set: each service's restart policy (never,
//! on-failure, always; at most `max_restarts` within `window_s`; a backoff
//! doubled per restart in the window), the process faults of a scenario or of
//! `chair fault` (SIGKILL; SIGSTOP then SIGCONT), and the record of every
//! restart for the invariants. Restarts stop the moment a stop begins, so no
//! restart races a stop.

use anyhow::{Context, Result, bail};
use chair_config::{Restart, RestartPolicy, SupervisionParams};
use msgs::ServiceId;
use sim::faults::{FaultKind, FaultSpec};
use sim::invariants::Restart as RestartEvent;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

fn bin_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the chair executable")?;
    Ok(exe
        .parent()
        .context("executable has no folder")?
        .to_path_buf())
}

/// Start `chair-NAME` with `args`; it dies with the launcher (PR_SET_PDEATHSIG).
pub fn spawn(id: ServiceId, args: &[String]) -> Result<Child> {
    let name = id.name();
    let path = bin_dir()?.join(format!("chair-{name}"));
    if !path.exists() {
        bail!(
            "{} not found next to chair: build every binary (cargo build --workspace)",
            path.display()
        );
    }
    let mut cmd = Command::new(&path);
    cmd.args(args);
    // SAFETY: prctl is async-signal-safe; it only sets this child's death signal.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("starting {}", path.display()))?;
    tracing::debug!(service = name, pid = child.id(), "started");
    Ok(child)
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, sig) };
}

/// One supervised service.
pub struct Service {
    pub id: ServiceId,
    child: Option<Child>,
    policy: RestartPolicy,
    /// Needed for the run to go on (io); others may stay down, the chair safe.
    essential: bool,
    restarts: Vec<Instant>,
    restart_at: Option<Instant>,
    stalled_until: Option<Instant>,
    /// Index into `events` of the restart waiting for its service to be ready.
    awaiting_ready: Option<usize>,
    /// How many times the service has been started.
    pub generation: u32,
    started_at: Instant,
}

/// What the caller must do after [`Supervisor::poll`].
pub enum Action {
    /// Start this service again (the caller adds the per-start arguments).
    Restart(ServiceId),
}

pub struct Supervisor {
    pub services: Vec<Service>,
    params: SupervisionParams,
    stopping: bool,
    pub events: Vec<RestartEvent>,
}

impl Supervisor {
    /// How often `id` has been started so far (0: never).
    pub fn starts(&self, id: ServiceId) -> u32 {
        self.services
            .iter()
            .find(|s| s.id == id)
            .map_or(0, |s| s.generation)
    }

    pub fn new(params: &SupervisionParams) -> Self {
        Self {
            services: Vec::new(),
            params: params.clone(),
            stopping: false,
            events: Vec::new(),
        }
    }

    /// Start a service under its policy (services without one, the plant: never restarted).
    pub fn start(&mut self, id: ServiceId, args: &[String]) -> Result<()> {
        let child = spawn(id, args)?;
        let policy = self.params.policy(id).copied().unwrap_or(RestartPolicy {
            restart: Restart::Never,
            max_restarts: 0,
            window_s: 0.0,
            backoff_ms: 0.0,
        });
        match self.services.iter_mut().find(|s| s.id == id) {
            Some(s) => {
                s.child = Some(child);
                s.generation += 1;
                s.started_at = Instant::now();
            }
            None => self.services.push(Service {
                id,
                child: Some(child),
                policy,
                essential: matches!(id, ServiceId::Io | ServiceId::Plant),
                restarts: Vec::new(),
                restart_at: None,
                stalled_until: None,
                awaiting_ready: None,
                generation: 1,
                started_at: Instant::now(),
            }),
        }
        Ok(())
    }

    fn get(&mut self, id: ServiceId) -> Option<&mut Service> {
        self.services.iter_mut().find(|s| s.id == id)
    }

    /// The service's new instance reported ready at `tick`.
    pub fn ready(&mut self, id: ServiceId, tick: u64) {
        if let Some(i) = self.get(id).and_then(|s| s.awaiting_ready.take()) {
            self.events[i].ready_tick = Some(tick);
            tracing::info!(service = id.name(), tick, "restarted service ready");
        }
    }

    /// Kill `id` as hung when neither its start nor its last heartbeat
    /// (`last_heard`) is within `timeout`; its exit is then handled like any
    /// other (restart by policy). A service stalled by a fault is left alone.
    pub fn kill_if_silent(
        &mut self,
        id: ServiceId,
        last_heard: Option<Instant>,
        timeout: Duration,
    ) {
        let Some(s) = self.get(id) else { return };
        let (Some(child), None) = (&s.child, s.stalled_until) else {
            return;
        };
        let heard = last_heard.map_or(s.started_at, |h| h.max(s.started_at));
        if heard.elapsed() > timeout {
            tracing::error!(
                service = id.name(),
                silent_s = heard.elapsed().as_secs_f64(),
                "no heartbeat: killing it as hung"
            );
            signal(child, libc::SIGKILL);
        }
    }

    /// Carry out a process fault now.
    pub fn inject(&mut self, f: &FaultSpec) {
        let name = f.target.name();
        let Some(s) = f.target.service().and_then(|id| self.get(id)) else {
            tracing::warn!(service = name, "fault for a service that is not running");
            return;
        };
        let Some(child) = &s.child else {
            tracing::warn!(service = name, "fault for a service that is down");
            return;
        };
        match f.kind {
            FaultKind::Kill => {
                tracing::warn!(service = name, "fault: SIGKILL");
                signal(child, libc::SIGKILL);
            }
            FaultKind::Stall => {
                tracing::warn!(service = name, duration_s = f.duration_s, "fault: SIGSTOP");
                signal(child, libc::SIGSTOP);
                s.stalled_until = Some(Instant::now() + Duration::from_secs_f64(f.duration_s));
            }
            _ => {}
        }
    }

    /// Reap, resume stalled services, and decide restarts. `now_tick` is the
    /// newest tick seen; a dead logger's downtime begins at `logger_since`
    /// (its last flush). An exit that the policy does not cover, of a service
    /// the run needs, is an error.
    pub fn poll(&mut self, now_tick: u64, logger_since: u64) -> Result<Vec<Action>> {
        let mut actions = Vec::new();
        let now = Instant::now();
        for i in 0..self.services.len() {
            let s = &mut self.services[i];
            if let (Some(until), Some(child)) = (s.stalled_until, &s.child)
                && now >= until
            {
                tracing::info!(service = s.id.name(), "fault over: SIGCONT");
                signal(child, libc::SIGCONT);
                s.stalled_until = None;
            }
            if let Some(at) = s.restart_at
                && now >= at
                && !self.stopping
            {
                s.restart_at = None;
                actions.push(Action::Restart(s.id));
                continue;
            }
            let Some(child) = &mut s.child else { continue };
            let Some(status) = child.try_wait()? else {
                continue;
            };
            s.child = None;
            s.stalled_until = None;
            let id = s.id;
            let name = id.name();
            if id == ServiceId::Io && status.success() {
                continue; // the scenario's last tick went out
            }
            tracing::warn!(service = name, %status, tick = now_tick, "service exited");
            // Its subscriptions would hold lockstep publishers back forever.
            bus::cleanup_dead_nodes();
            let wants = match s.policy.restart {
                Restart::Never => false,
                Restart::OnFailure => !status.success(),
                Restart::Always => true,
            };
            let window = Duration::from_secs_f64(s.policy.window_s);
            s.restarts.retain(|t| now.duration_since(*t) <= window);
            let allowed = (s.restarts.len() as u32) < s.policy.max_restarts;
            self.events.push(RestartEvent {
                service: id,
                down_tick: if id == ServiceId::Logger {
                    logger_since
                } else {
                    now_tick
                },
                ready_tick: None,
            });
            let s = &mut self.services[i];
            if wants && allowed && !self.stopping {
                let backoff = s.policy.backoff_ms * 2f64.powi(s.restarts.len() as i32);
                s.restarts.push(now);
                s.restart_at = Some(now + Duration::from_secs_f64(backoff * 1e-3));
                s.awaiting_ready = Some(self.events.len() - 1);
                tracing::info!(service = name, backoff_ms = backoff, "restarting");
            } else if s.essential {
                bail!(
                    "chair-{name} exited ({}) and is not restarted",
                    describe(status)
                );
            } else {
                tracing::error!(
                    service = name,
                    "stays down: the chair runs without it, safely"
                );
            }
        }
        Ok(actions)
    }

    /// No more restarts from now on; resume any stalled service so it can stop.
    pub fn begin_stop(&mut self) {
        self.stopping = true;
        for s in &mut self.services {
            s.restart_at = None;
            if let (Some(_), Some(child)) = (s.stalled_until.take(), &s.child) {
                signal(child, libc::SIGCONT);
            }
        }
    }

    /// Whether `id` has exited by itself (io at the end of a scenario).
    pub fn exited_cleanly(&mut self, id: ServiceId) -> bool {
        self.get(id).is_some_and(|s| {
            s.child.is_none() && s.restart_at.is_none() && s.awaiting_ready.is_none()
        })
    }

    /// SIGTERM everyone, wait, SIGKILL whoever is left; reap all.
    pub fn stop_all(&mut self) {
        self.begin_stop();
        // Every sample is in the logger's buffers by now; it drains them on SIGTERM.
        for c in self.services.iter().filter_map(|s| s.child.as_ref()) {
            signal(c, libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_secs(3);
        let running = |s: &mut Service| {
            s.child
                .as_mut()
                .is_some_and(|c| matches!(c.try_wait(), Ok(None)))
        };
        while Instant::now() < deadline && self.services.iter_mut().any(running) {
            std::thread::sleep(Duration::from_millis(10));
        }
        for s in &mut self.services {
            if let Some(mut c) = s.child.take() {
                if matches!(c.try_wait(), Ok(None)) {
                    tracing::warn!(service = s.id.name(), "did not stop on SIGTERM; killing it");
                    let _ = c.kill();
                }
                let _ = c.wait();
            }
        }
    }
}

fn describe(s: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match s.signal() {
        Some(sig) => format!("signal {sig}"),
        None => s.to_string(),
    }
}

/// The file of a service's `generation`-th start: `first` itself for the
/// first, `STEM.N.EXT` for the N-th restart (nothing of a killed
/// predecessor is overwritten): `recording.rrd`, then `recording.1.rrd`,
/// `recording.2.rrd`, ... after restarts of the logger.
pub fn part_path(first: &Path, generation: u32) -> PathBuf {
    if generation <= 1 {
        return first.to_path_buf();
    }
    let stem = first.file_stem().unwrap_or_default().to_string_lossy();
    let ext = first.extension().unwrap_or_default().to_string_lossy();
    first.with_file_name(format!("{stem}.{}.{ext}", generation - 1))
}
