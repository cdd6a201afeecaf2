//! `chair-supervisor`: what systemd starts on the chair. It starts the
//! on-chair set (estimator, controller, logger, then io, the clock master,
//! on the CAN bus of chair.toml) in real time, restarts each service by its
//! policy (`[supervision]`), kills one whose heartbeat stops, and tells
//! systemd how the set is (`Type=notify`): READY=1 once every service is up,
//! WATCHDOG=1 only while every service runs with a fresh heartbeat, STATUS=
//! with what runs or what does not. A service that stays down past its
//! restart budget stops the pings, and systemd restarts the unit whole
//! after `WatchdogSec` (the rest of the set keeps the chair safe meanwhile:
//! io's fallback and the controller's safe stop brake). It links no
//! simulated world and no Rerun (only its logger child does).

use anyhow::{Context as _, Result, bail};
use chair_config::Override;
use clap::Parser;
use ipc::{Bus, BusConfig};
use msgs::{FaultRequest, ServiceId};
use onboard::time::Clock;
use service::Monotonic;
use service::args::{CommonArgs, LoggerArgs};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use supervision::launch::{READY_WITHIN, interrupted};
use supervision::watchdog::Watchdog;
use supervision::{Binaries, Launch, Roles, Supervisor};

#[derive(Parser)]
#[command(
    name = "chair-supervisor",
    version,
    about = "Starts and supervises the chair's services on its CAN bus (systemd's chair.service)",
    after_help = "Logs go to stderr (journald under systemd). Stops cleanly on SIGTERM.\n\
                  Example: chair-supervisor --config /opt/chair/config"
)]
struct Args {
    /// Folder with chair.toml and iceoryx2.toml
    #[arg(long, value_name = "DIR")]
    config: PathBuf,
    /// Override a configuration key (repeatable), validated like the file
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    set: Vec<Override>,
    /// Prefix of every iceoryx2 service name of the set
    #[arg(long, default_value = "chair")]
    prefix: String,
}

fn parse_override(s: &str) -> Result<Override, String> {
    s.parse()
        .map_err(|e: chair_config::ConfigError| e.to_string())
}

/// The services started before io, which starts the chain.
const FIRST: [ServiceId; 3] = [
    ServiceId::Estimator,
    ServiceId::Controller,
    ServiceId::Logger,
];

/// The whole set: the first, then io.
fn the_set() -> Vec<ServiceId> {
    FIRST.iter().copied().chain([ServiceId::Io]).collect()
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    service::exit_code("chair-supervisor", run(&args))
}

fn run(args: &Args) -> Result<()> {
    let chair = chair_config::load_chair(&args.config.join("chair.toml"), &args.set)?;
    service::log::init("chair-supervisor", &chair.logging.level);
    tracing::info!(
        version = env!("CARGO_PKG_VERSION"),
        pid = std::process::id(),
        prefix = %args.prefix,
        can_transport = ?chair.can.transport,
        can_interface = %chair.can.interface,
        "starting"
    );
    if chair.can.transport == can::TransportKind::Sim {
        tracing::warn!(
            "can.transport = \"sim\": io talks to a simulated chair (chair-plant) over iceoryx2, not to a CAN bus"
        );
    }
    let stop = service::prepare_launcher(&args.config)?;
    // The resolved configuration of this start, read by every service:
    // systemd's RuntimeDirectory (/run/chair), else a temporary folder.
    let runtime = std::env::var_os("RUNTIME_DIRECTORY")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let config = runtime.join(format!("chair-supervisor-{}", std::process::id()));
    supervision::write_resolved(&config, &args.config, &chair)?;
    let result = supervise(args, &chair, &config, &stop);
    let _ = std::fs::remove_dir_all(&config);
    result
}

fn supervise(
    args: &Args,
    chair: &chair_config::ChairConfig,
    config: &std::path::Path,
    stop: &AtomicBool,
) -> Result<()> {
    let prefix = &args.prefix;
    let bus = Bus::open(
        &format!("{prefix}/{}", ServiceId::Chair.name()),
        &BusConfig {
            prefix: prefix.clone(),
            lockstep: false,
            transport: service::transport(chair),
        },
    )?;
    // Process faults asked for by `chair fault`, only where enabled (tests, the bench).
    let fault_requests = if chair.faults.enabled {
        tracing::warn!("fault injection enabled (faults.enabled = true)");
        Some(bus.quiet_subscriber::<FaultRequest>(&ipc::topics::FAULTS)?)
    } else {
        None
    };
    let common = CommonArgs {
        config: config.into(),
        prefix: prefix.clone(),
        realtime: true,
        ..CommonArgs::default()
    }
    .to_args();
    let rotate_dir = chair.recording.directory.clone();
    let start_args = move |id: ServiceId, _generation: u32| -> Vec<String> {
        if id == ServiceId::Logger {
            // Rotating recordings of every drive (chair.toml [recording]).
            LoggerArgs {
                rotate_dir: Some(rotate_dir.clone().into()),
                ..LoggerArgs::default()
            }
            .to_args()
        } else {
            Vec::new()
        }
    };
    let timeout = Duration::from_secs_f64(chair.supervision.heartbeat_timeout_s);
    let set = the_set();
    // While the set comes up, a service that cannot start ends the start.
    let coming_up = Roles {
        essential: set.clone(),
        finishes: None,
    };
    let sup = Supervisor::new(
        &chair.supervision,
        coming_up,
        Binaries::beside_this_one()?,
        Monotonic::default(),
    );
    let mut launch = Launch::new(
        sup,
        &bus,
        common,
        Box::new(start_args),
        chair.period_s(),
        Some(timeout),
    )?;
    let mut watchdog = Watchdog::from_env(launch.sup.clock().now_ns());
    let result = watch_the_set(
        &mut launch,
        &mut watchdog,
        stop,
        timeout,
        fault_requests.as_ref(),
    );
    watchdog.stopping();
    launch.sup.stop_all();
    let gone = launch.sup.down_for_good();
    drop(launch);
    drop(fault_requests);
    drop(bus);
    ipc::cleanup_dead_nodes();
    result.context("the chair's set")?;
    if !gone.is_empty() {
        let names: Vec<&str> = gone.iter().map(|s| s.name()).collect();
        bail!("stopped with {} down for good", names.join(", "));
    }
    tracing::info!("stopped");
    Ok(())
}

/// The set brought up (io last), then watched until a stop is asked: each
/// service restarted by its policy, `chair fault`'s requests carried out,
/// and systemd told how the chain is.
fn watch_the_set(
    launch: &mut Launch<Binaries, Monotonic>,
    watchdog: &mut Watchdog,
    stop: &AtomicBool,
    timeout: Duration,
    fault_requests: Option<&ipc::Subscriber<FaultRequest>>,
) -> Result<()> {
    let set = the_set();
    let none = &mut |_: &service::recorder::Sample| {};
    launch.bring_up(&FIRST, stop, none)?;
    let ready_by = launch.sup.clock().now_ns() + READY_WITHIN.as_nanos() as u64;
    while !launch.watch.ready(ServiceId::Io) {
        interrupted(stop)?;
        launch.step(none, |_, _| Ok(()))?;
        if launch.sup.clock().now_ns() > ready_by {
            bail!("io not ready within {} s", READY_WITHIN.as_secs());
        }
    }
    // Up: from now on a service down for good stops the watchdog's pings.
    launch.sup.set_roles(Roles::default());
    // The chain's health decides the watchdog's pings; the recorders'
    // is told in the status (supervision::verdict_of).
    let chain: Vec<ServiceId> = set
        .iter()
        .copied()
        .filter(|&s| s != ServiceId::Logger)
        .collect();
    let status = launch.verdict(timeout, &chain).unwrap_or_else(|e| e);
    watchdog.ready(&status);
    tracing::info!(%status, "the set is up");
    while !stop.load(Ordering::Relaxed) {
        launch.step(none, |sup, _| match &fault_requests {
            Some(requests) => sup.inject_requested(requests),
            None => Ok(()),
        })?;
        watchdog.step(launch.sup.clock().now_ns(), launch.verdict(timeout, &chain));
    }
    tracing::info!("stop requested");
    Ok(())
}
