//! What every chair process shares: the common command line, loading the
//! configuration exactly as `chair sim` does, the log, the bus, the health
//! topic, termination signals, the clock, and the lifecycle every service
//! runs ([`Task`], [`task::main`]): a service is then its ports and a short
//! cycle around the physics core.

pub mod args;
pub mod clock;
pub mod cycle_log;
pub mod deadline;
pub mod episode;
pub mod files;
pub mod log;
pub mod realtime;
pub mod recorder;
pub mod task;

pub use args::CommonArgs;
pub use clock::Monotonic;
pub use deadline::{ControllerDeadlines, InputBudget};
pub use task::{Flow, Task};

use anyhow::{Context as _, Result};
use chair_config::{ChairConfig, ConfigDir, Override, ScenarioFile};
use ipc::{Bus, BusConfig, Publisher, topics};
pub use msgs::ServiceId;
use msgs::{Header, Health, Message};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Where a supervised service leaves its error when it fails (set by the
/// supervisor for each process it starts): the supervisor's last message,
/// and so the journal and the exit, then say why it failed, not only that
/// it was restarted too often.
pub const ERROR_FILE_ENV: &str = "CHAIR_ERROR_FILE";

/// The end of a process: on failure the error is logged (on plain stderr
/// when the log had not started), left for the supervisor
/// ([`ERROR_FILE_ENV`]), and the exit code is non-zero.
pub fn exit_code(name: &str, result: Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            if let Some(file) = std::env::var_os(ERROR_FILE_ENV) {
                // Best effort: the log line below says it either way.
                let _ = std::fs::write(file, format!("{e:#}"));
            }
            if tracing::dispatcher::has_been_set() {
                tracing::error!("failed: {e:#}");
            } else {
                // Before the log was started (the configuration was refused).
                eprintln!("{name}: {e:#}");
            }
            std::process::ExitCode::FAILURE
        }
    }
}

/// Tracks silence on a service's input: reported once per episode (a
/// warning, `stale_inputs`, a DEGRADED heartbeat), and its end logged.
#[derive(Debug, Default)]
pub struct Silence {
    started: bool,
    silent: bool,
    pub last_tick: u64,
}

impl Silence {
    /// The input's deadline passed without a sample.
    pub fn missed(&mut self, ctx: &mut Context, what: &str) {
        // A stop is under way: the input has stopped because the set is
        // stopping (a wait is not cut short by the signal), not a fault.
        if ctx.stop_requested() {
            return;
        }
        if self.started && !self.silent {
            self.silent = true;
            ctx.stale_inputs += 1;
            tracing::warn!(last_tick = self.last_tick, "no {what} within the deadline");
            ctx.health(state::DEGRADED, self.last_tick);
        }
    }

    /// A sample of tick `tick` arrived.
    pub fn heard(&mut self, tick: u64, what: &str) {
        if self.silent {
            tracing::info!(tick, "{what} is back");
        }
        self.silent = false;
        self.started = true;
        self.last_tick = tick;
    }
}

/// `Health::state` values.
pub mod state {
    pub const STARTING: u8 = 0;
    pub const READY: u8 = 1;
    pub const DEGRADED: u8 = 2;
    pub const STOPPING: u8 = 3;
    /// io only: the scenario's last tick has gone out.
    pub const DONE: u8 = 4;
}

/// A stop flag that SIGINT and SIGTERM set.
pub fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop)).context("signal handler")?;
    }
    Ok(stop)
}

/// iceoryx2 takes the configuration folder's `iceoryx2.toml`, where it has one.
pub fn use_folders_iceoryx2(config: &std::path::Path) -> Result<()> {
    let iox = config.join("iceoryx2.toml");
    if iox.exists() {
        ipc::use_iceoryx2_config(&iox)?;
    }
    Ok(())
}

/// Before a launcher (`chair run`, `chair-supervisor`) starts a set: its
/// stop flag, iceoryx2 as the folder configures it, and what dead
/// processes left in iceoryx2 cleaned.
pub fn prepare_launcher(config: &std::path::Path) -> Result<Arc<AtomicBool>> {
    let stop = stop_on_signals()?;
    use_folders_iceoryx2(config)?;
    let dead = ipc::cleanup_dead_nodes();
    if dead > 0 {
        tracing::info!(dead, "cleaned up iceoryx2 resources of dead processes");
    }
    Ok(stop)
}

/// The bus transport chair.toml asks for.
pub fn transport(cfg: &ChairConfig) -> ipc::Transport {
    match cfg.ipc.transport {
        chair_config::IpcTransport::Iceoryx2 => ipc::Transport::Iceoryx2,
        chair_config::IpcTransport::Unix => ipc::Transport::UnixSocket,
    }
}

/// How the services wait for their inputs in real time, as chair.toml asks. Lead and
/// window are used up to half a period each: a longer lead would poll
/// through the cycle before, a longer window into the next input's.
pub fn wait_strategy(cfg: &ChairConfig) -> ipc::WaitStrategy {
    let half_period_us = 0.5e6 / cfg.rate_hz;
    let us = |v: f64| Duration::from_secs_f64(v.clamp(0.0, half_period_us) * 1e-6);
    match cfg.ipc.wait {
        chair_config::IpcWait::Event => ipc::WaitStrategy::Event,
        chair_config::IpcWait::TimeTriggered => ipc::WaitStrategy::TimeTriggered {
            lead: us(cfg.ipc.poll_lead_us),
            window: us(cfg.ipc.poll_window_us),
        },
    }
}

/// A running service: configuration, bus, health publisher, stop flag.
pub struct Context {
    pub id: ServiceId,
    pub cfg: ChairConfig,
    /// The scenario file of a simulated run, untyped: the chair's services read
    /// only its `[set]` and its duration (the plant types it with `sim::load`).
    pub scenario: Option<ScenarioFile>,
    pub bus: Bus,
    pub args: CommonArgs,
    health: Publisher<Health>,
    stop: Arc<AtomicBool>,
    heartbeat: u64,
    last_beat: std::time::Instant,
    /// The state and tick of the last heartbeat (repeated by `keep_alive`).
    last_state: u8,
    last_tick: u64,
    pub stale_inputs: u64,
    pub deadline_misses: u64,
}

/// The configuration a service starts from: chair.toml (and the scenario,
/// in simulation) with the command line's overrides, validated.
pub fn load(args: &CommonArgs) -> Result<(ChairConfig, Option<ScenarioFile>)> {
    let dir = ConfigDir(args.config.clone());
    Ok(match &args.scenario {
        Some(s) => {
            let file = chair_config::read_scenario(&dir, s)?;
            (file.chair(&dir, &args.set)?, Some(file))
        }
        None => (
            chair_config::load_chair(&dir.chair_file(), &args.set)?,
            None,
        ),
    })
}

impl Context {
    /// Termination signals, iceoryx2's configuration, real-time settings,
    /// the bus and the health publisher of service `id`.
    pub fn open(
        id: ServiceId,
        args: &CommonArgs,
        cfg: ChairConfig,
        scenario: Option<ScenarioFile>,
    ) -> Result<Self> {
        let stop = stop_on_signals()?;
        use_folders_iceoryx2(&args.config)?;
        if args.realtime
            && let Some(rt) = cfg.realtime.of(id)
        {
            realtime::apply(id.name(), rt)?;
        }
        let bus_cfg = BusConfig {
            prefix: args.prefix.clone(),
            lockstep: !args.realtime,
            transport: transport(&cfg),
        };
        if args.realtime && wait_strategy(&cfg) != ipc::WaitStrategy::Event {
            ipc::tight_timers();
        }
        let bus = Bus::open(&format!("{}/{}", args.prefix, id.name()), &bus_cfg)?;
        let health = bus.publisher::<Health>(&topics::HEALTH)?;
        Ok(Self {
            id,
            cfg,
            scenario,
            bus,
            args: args.clone(),
            health,
            stop,
            heartbeat: 0,
            last_beat: std::time::Instant::now(),
            last_state: state::STARTING,
            last_tick: 0,
            stale_inputs: 0,
            deadline_misses: 0,
        })
    }

    /// The input budget of a service: `realtime_wait` in real time (and in
    /// lockstep after a loss), `lockstep_share` of the lockstep budget otherwise.
    pub fn input_budget(&self, realtime_wait: Duration, lockstep_share: f64) -> InputBudget {
        let lockstep = Duration::from_secs_f64(
            self.cfg.supervision.lockstep_budget_ms * 1e-3 * lockstep_share,
        );
        InputBudget::new(self.args.realtime, realtime_wait, lockstep)
    }

    /// The clock of this service's cycle rules.
    pub fn clock(&self) -> Monotonic {
        Monotonic::default()
    }

    /// The cycle log of `events` when `--cycle-log` asks for one, sized for
    /// the scenario (or ten minutes without one).
    pub fn cycle_log(&self, events: &'static [&'static str]) -> cycle_log::CycleLog {
        let Some(path) = self.args.cycle_log.as_ref() else {
            return cycle_log::CycleLog::off();
        };
        let ticks = match self.run_ticks() {
            Ok(Some(ticks)) => ticks,
            _ => (600.0 * self.cfg.rate_hz) as u64,
        };
        cycle_log::CycleLog::new(path, events, ticks + 16)
    }

    /// The time-triggered part of waiting for one input: in real time
    /// `[ipc] wait` on the chain's period; in lockstep, where every input is
    /// due as soon as the chain has moved on, a poll of `lockstep_poll_us`
    /// at once (0: the event wait alone).
    pub fn waiter(&self) -> ipc::Waiter {
        let period_ns = (self.cfg.period_s() * 1e9).round() as u64;
        if self.args.realtime {
            return ipc::Waiter::new(wait_strategy(&self.cfg), Some(period_ns));
        }
        let poll = Duration::from_secs_f64(self.cfg.ipc.lockstep_poll_us.max(0.0) * 1e-6);
        let strategy = if poll.is_zero() {
            ipc::WaitStrategy::Event
        } else {
            ipc::WaitStrategy::TimeTriggered {
                lead: Duration::ZERO,
                window: poll,
            }
        };
        ipc::Waiter::new(strategy, None)
    }

    /// The scenario file, required by simulation-only services.
    pub fn scenario(&self) -> Result<&ScenarioFile> {
        self.scenario
            .as_ref()
            .context("this service needs --scenario (it is part of the simulation)")
    }

    /// The `scenario.*` overrides of the command line, without the prefix.
    pub fn scenario_overrides(&self) -> Vec<Override> {
        chair_config::split_overrides(&self.args.set).0
    }

    /// Ticks of a simulated run (`None` on the chair, which runs until stopped).
    pub fn run_ticks(&self) -> Result<Option<u64>> {
        let Some(file) = &self.scenario else {
            return Ok(None);
        };
        let duration_s = file.duration_s(&self.args.set)?;
        Ok(Some(chair_config::ticks_of_duration(
            duration_s,
            self.cfg.rate_hz,
        )))
    }

    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// A heartbeat at most once a second, for services not paced by ticks
    /// (the supervisor kills a service silent for `heartbeat_timeout_s`).
    pub fn beat(&mut self, state: u8, tick: u64) {
        if self.last_beat.elapsed() >= Duration::from_secs(1) {
            self.health(state, tick);
        }
    }

    /// A heartbeat once a second with the last state and tick, whatever the
    /// inputs do: a service waiting for input that does not come (io not
    /// started yet, or stopped) is alive, and the supervisor must not take
    /// it for hung. The runner calls it after every cycle.
    pub fn keep_alive(&mut self) {
        self.beat(self.last_state, self.last_tick);
    }

    /// Publish a heartbeat with `state` and the counters.
    pub fn health(&mut self, state: u8, tick: u64) {
        self.last_beat = std::time::Instant::now();
        self.last_state = state;
        self.last_tick = tick;
        self.heartbeat += 1;
        let h = Health {
            header: Header::new(Health::VERSION, tick, 0),
            heartbeat: self.heartbeat,
            stale_inputs: self.stale_inputs,
            deadline_misses: self.deadline_misses,
            service: self.id as u8,
            state,
            _reserved: [0; 6],
        };
        if let Err(e) = self.health.send(h) {
            tracing::warn!(error = %e, "health not published");
        }
    }
}
