//! A service's lifecycle, written once: every chair process is a [`Task`]
//! run by [`main`]. The runner parses the command line, loads the
//! configuration, starts the log, opens the context (bus, health, signals),
//! `start`s the task, reports it ready, runs `cycle` until a stop is
//! requested (SIGTERM, SIGINT) or the task is done, `stop`s it and reports
//! that. Start, ready, a failure and stop are logged here, in the same words
//! for every service, so a field log reads the same whoever wrote it.

use crate::{CommonArgs, Context, exit_code, state};
use anyhow::Result;
use clap::{CommandFactory, FromArgMatches};
use msgs::ServiceId;

/// What a cycle tells the runner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// The task has nothing more to do (io: the scenario's last tick went out).
    Done,
}

/// One chair process.
pub trait Task: Sized {
    /// Which service this is.
    const ID: ServiceId;
    /// What it does, for `--help`.
    const ABOUT: &'static str;
    /// Its own command-line arguments, beside the common ones ([`NoArgs`]: none).
    type Args: clap::Args;

    /// Open the task's ports and build its core.
    fn start(ctx: &mut Context, args: Self::Args) -> Result<Self>;

    /// What the ready line says of the task (its mode, its inputs).
    fn describe(&self) -> String;

    /// One wait for input and the work that follows.
    fn cycle(&mut self, ctx: &mut Context) -> Result<Flow>;

    /// After the last cycle: flush, write reports; returns the last tick.
    fn stop(self, ctx: &mut Context) -> Result<u64>;
}

/// A service without arguments of its own.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct NoArgs;

/// Every service's command line: the common arguments and its own.
#[derive(clap::Parser)]
struct Cli<A: clap::Args> {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    own: A,
}

/// The process name of a service's binary (`chair-io`).
pub fn process_name(id: ServiceId) -> String {
    format!("chair-{}", id.name())
}

/// A service's `main`: run `T` to its end; on failure log the error and exit non-zero.
pub fn main<T: Task>() -> std::process::ExitCode {
    let name = process_name(T::ID);
    let matches = Cli::<T::Args>::command()
        .name(name.clone())
        .about(T::ABOUT)
        .version(env!("CARGO_PKG_VERSION"))
        .get_matches();
    let cli = Cli::<T::Args>::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    exit_code(&name, run::<T>(&name, cli.common, cli.own))
}

fn run<T: Task>(name: &str, common: CommonArgs, args: T::Args) -> Result<()> {
    let (cfg, scenario) = crate::load(&common)?;
    crate::log::init(name, &cfg.logging.level);
    tracing::info!(
        version = env!("CARGO_PKG_VERSION"),
        pid = std::process::id(),
        prefix = %common.prefix,
        realtime = common.realtime,
        scenario = common.scenario.as_deref().unwrap_or("-"),
        "starting"
    );
    tracing::debug!(
        config = %common.config.display(),
        rate_hz = cfg.rate_hz,
        level = %cfg.logging.level,
        "configuration loaded"
    );
    let mut ctx = Context::open(T::ID, &common, cfg, scenario)?;
    let mut task = T::start(&mut ctx, args)?;
    ctx.health(state::READY, 0);
    tracing::info!("ready: {}", task.describe());
    let mut flow = Flow::Continue;
    while flow == Flow::Continue && !ctx.stop_requested() {
        flow = task.cycle(&mut ctx)?;
        ctx.keep_alive();
    }
    let why = match flow {
        Flow::Done => "done",
        Flow::Continue => "stop requested",
    };
    tracing::info!("stopping: {why}");
    let tick = task.stop(&mut ctx)?;
    ctx.health(
        match flow {
            Flow::Done => state::DONE,
            Flow::Continue => state::STOPPING,
        },
        tick,
    );
    tracing::info!(tick, "stopped");
    Ok(())
}
