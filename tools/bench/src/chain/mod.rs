//! `chair-bench chain`: the real process chain (io -> estimator -> controller
//! -> io, with the simulated chair answering io's SYNC over the simulated CAN
//! bus) in real time, in each of its variants (`--chains`: the transport,
//! iceoryx2 or Unix sockets swapped behind the bus API, `ipc.transport`, and
//! how the services wait, `ipc.wait`), alternating run by run, at each rate
//! of `--rates` and then, with `--knee`, rising rates until deadlines start
//! to be missed; and the lockstep process set's speed in each variant.
//!
//! Every service writes its cycles' event instants (`chair run
//! --cycle-logs`); this tool joins them by tick into per-hop and end-to-end
//! latencies (HDR histograms), deadline misses with their cause, SYNC period
//! jitter and each service's CPU, RSS and context switches (/proc), and
//! writes `chain.json`, `chain.md` and `chain-cdf.png` into `--out`.

mod cycle;
pub mod floor;
pub mod load;
mod priorities;
mod report;

use cycle::run_once;
pub use floor::Floor;
pub use priorities::Priorities;
pub use report::{cdf_png, to_json, to_markdown};

use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A hop of the chain: from one service's event to another's.
pub struct Hop {
    pub name: &'static str,
    pub from: (&'static str, &'static str),
    pub to: (&'static str, &'static str),
    /// An IPC hop (one message between two processes), else work inside one.
    pub ipc: bool,
}

/// The chain's hops in cycle order (their sum is the end-to-end latency).
pub const HOPS: [Hop; 10] = [
    hop(
        "SYNC io->plant (CAN)",
        ("io", "sync"),
        ("plant", "sync_received"),
        true,
    ),
    hop(
        "plant step",
        ("plant", "sync_received"),
        ("plant", "frames_sent"),
        false,
    ),
    hop(
        "sensor frames plant->io (CAN)",
        ("plant", "frames_sent"),
        ("io", "frames_in"),
        true,
    ),
    hop(
        "io decode+publish",
        ("io", "frames_in"),
        ("io", "sensors_published"),
        false,
    ),
    hop(
        "sensors io->estimator",
        ("io", "sensors_published"),
        ("estimator", "sensors_received"),
        true,
    ),
    hop(
        "estimator step",
        ("estimator", "sensors_received"),
        ("estimator", "estimate_published"),
        false,
    ),
    hop(
        "estimate estimator->controller",
        ("estimator", "estimate_published"),
        ("controller", "estimate_received"),
        true,
    ),
    hop(
        "controller step",
        ("controller", "estimate_received"),
        ("controller", "command_published"),
        false,
    ),
    hop(
        "command controller->io",
        ("controller", "command_published"),
        ("io", "command_received"),
        true,
    ),
    hop(
        "io motor frames",
        ("io", "command_received"),
        ("io", "frames_sent"),
        false,
    ),
];

const fn hop(
    name: &'static str,
    from: (&'static str, &'static str),
    to: (&'static str, &'static str),
    ipc: bool,
) -> Hop {
    Hop {
        name,
        from,
        to,
        ipc,
    }
}

pub const SERVICES: [&str; 4] = ["io", "plant", "estimator", "controller"];

/// One variant of the chain: how samples travel and how services wait.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Variant {
    pub transport: String,
    pub wait: String,
    /// Time-triggered: `ipc.poll_lead_us` (None: chair.toml's).
    pub lead_us: Option<u32>,
}

impl std::str::FromStr for Variant {
    type Err = String;
    /// `TRANSPORT[/WAIT[@LEAD_US]]`, e.g. `unix`, `iceoryx2/time-triggered@300`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (transport, rest) = s.split_once('/').unwrap_or((s, "event"));
        let (wait, lead) = match rest.split_once('@') {
            Some((w, l)) => (
                w,
                Some(
                    l.parse::<u32>()
                        .map_err(|e| format!("lead {l:?} in {s:?}: {e}"))?,
                ),
            ),
            None => (rest, None),
        };
        transport.parse::<ipc::Transport>()?;
        if !matches!(wait, "event" | "time-triggered") {
            return Err(format!(
                "unknown wait {wait:?} in {s:?}: event or time-triggered"
            ));
        }
        if lead.is_some() && wait != "time-triggered" {
            return Err(format!("{s:?}: only a time-triggered wait has a lead"));
        }
        Ok(Self {
            transport: transport.into(),
            wait: wait.into(),
            lead_us: lead,
        })
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}", self.transport, self.wait)?;
        if let Some(l) = self.lead_us {
            write!(f, " (lead {l} us)")?;
        }
        Ok(())
    }
}

impl Variant {
    /// The Unix-socket chain woken by events: what the others are compared with.
    pub fn is_baseline(&self) -> bool {
        self.transport == "unix" && self.wait == "event"
    }

    fn overrides(&self) -> Vec<String> {
        let mut v = vec![
            format!("ipc.transport=\"{}\"", self.transport),
            format!("ipc.wait=\"{}\"", self.wait),
        ];
        if let Some(l) = self.lead_us {
            v.push(format!("ipc.poll_lead_us={l}"));
        }
        // Lockstep polls unless the variant is woken by events alone.
        if self.wait == "event" {
            v.push("ipc.lockstep_poll_us=0".into());
        }
        v
    }

    /// A file-name-safe tag.
    fn tag(&self) -> String {
        format!(
            "{}-{}{}",
            self.transport,
            self.wait,
            self.lead_us.map_or(String::new(), |l| format!("-{l}"))
        )
    }
}

/// Key of a paced one-hop p99 in [`Options::one_hop_p99_us`].
pub fn one_hop_key(transport: &str, rate_hz: u32) -> String {
    format!("{transport}@{rate_hz}Hz")
}

/// `chair-bench chain`'s options (its command line).
#[derive(clap::Args)]
pub struct Options {
    /// Control rates to measure (Hz)
    #[arg(long, value_delimiter = ',', default_value = "100,1000")]
    pub rates: Vec<u32>,
    /// Then raise the rate (2, 4, 8, 10 kHz) until every variant misses deadlines
    #[arg(long)]
    pub knee: bool,
    /// Seconds per run
    #[arg(long, default_value_t = 20.0)]
    pub duration_s: f64,
    /// Runs per case, alternating the variants
    #[arg(long, default_value_t = 2)]
    pub repeats: u32,
    /// Scenario the chain runs (its user pushes the chair up a slope)
    #[arg(long, default_value = "paper-adaptive")]
    pub scenario: String,
    /// Folder with chair.toml and scenarios/ (default: chair's)
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Variants TRANSPORT/WAIT (iceoryx2 or unix; event or time-triggered),
    /// in the order each case runs them
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "iceoryx2/time-triggered,iceoryx2/event,unix/event"
    )]
    pub chains: Vec<Variant>,
    /// Also set this chair.toml key in every run (repeatable), e.g.
    /// `realtime.io.cpu=0` to pin the chain
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Scenario of the lockstep speed runs
    #[arg(long, default_value = "uphill-effort")]
    pub lockstep_scenario: String,
    /// Lockstep speed runs per variant (0: none)
    #[arg(long, default_value_t = 3)]
    pub lockstep_repeats: u32,
    /// Busy processes beside the chain, one set of cases per count (0: the
    /// board idle): each spins on a core for the whole run on the normal
    /// scheduler, as a web server or a logger at full tilt would
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub load: Vec<u32>,
    /// Also run every case with SCHED_FIFO priorities and locked memory
    #[arg(long)]
    pub with_fifo: bool,
    /// Run every case with SCHED_FIFO only (not also with the normal scheduler)
    #[arg(long, conflicts_with = "with_fifo")]
    pub fifo_only: bool,
    /// A rate missing more than this share of its deadlines is past the knee
    #[arg(long, default_value_t = 0.001)]
    pub knee_miss_fraction: f64,
    /// Seconds at the start of each run left out (start-up)
    #[arg(long, default_value_t = 1.0)]
    pub warmup_s: f64,
    /// One-hop ping-pong round trips for the chain-against-hops check (0: skip)
    #[arg(long, default_value_t = 20_000)]
    pub pingpong_iterations: u64,
    /// Writes chain.json, chain.md, chain-cdf.png and the runs here
    #[arg(long, default_value = "runs/bench")]
    pub out: PathBuf,
    #[arg(
        long,
        default_value = plotfont::DEFAULT_FONT
    )]
    pub font: PathBuf,
    /// One-hop ping-pong p99 (64 B, event-woken) paced at each measured rate
    /// (measured, not an option).
    #[arg(skip)]
    pub one_hop_p99_us: BTreeMap<String, f64>,
}

/// The measured figures of one (rate, variant, settings) case, over its repeats.
pub struct Case {
    pub rate_hz: u32,
    pub chain: Variant,
    /// The bench's own SCHED_FIFO priorities (`--with-fifo`); otherwise the
    /// configuration's `[realtime]` as it is.
    pub rt: bool,
    /// The scheduler the chain ran on, as read: "normal", or "FIFO" with
    /// io/controller/estimator/plant's priorities and whose they are.
    pub scheduler: String,
    /// Busy processes beside the chain in each of its runs.
    pub load: u32,
    pub runs: u32,
    pub ticks: u64,
    pub misses: u64,
    /// Missed deadlines whose longest part is onboard: neither io's own
    /// wake (late, or a tick skipped after one: the machine's, see
    /// [`Floor`]) nor the simulated plant's wake and step ([`cycle::OFFBOARD`]).
    pub onboard_misses: u64,
    /// Missed deadlines by the part of the cycle that took longest in them.
    pub miss_causes: BTreeMap<String, u64>,
    pub e2e_ns: Histogram<u64>,
    /// End to end less the plant's step: the simulated devices' own time
    /// (on the chair, hardware answering the SYNC), so what is left is the
    /// onboard software's and its IPC's.
    pub onboard_ns: Histogram<u64>,
    pub jitter_ns: Histogram<u64>,
    pub hops_ns: Vec<Histogram<u64>>,
    /// Host steal over its runs (ms, [`floor::steal_ms`]).
    pub steal_ms: f64,
    /// Per service: the /proc figures of each run.
    pub proc: BTreeMap<String, Vec<serde_json::Value>>,
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid bounds")
}

impl Case {
    fn new(rate_hz: u32, chain: &Variant, rt: bool, load: u32, configured: &Priorities) -> Self {
        let scheduler = if rt {
            format!("{} (bench)", Priorities::bench(chain).text())
        } else if configured.is_fifo() {
            format!("{} (configured)", configured.text())
        } else {
            "normal".into()
        };
        Self {
            rate_hz,
            chain: chain.clone(),
            rt,
            scheduler,
            load,
            runs: 0,
            ticks: 0,
            misses: 0,
            onboard_misses: 0,
            miss_causes: BTreeMap::new(),
            e2e_ns: histogram(),
            onboard_ns: histogram(),
            steal_ms: 0.0,
            jitter_ns: histogram(),
            hops_ns: HOPS.iter().map(|_| histogram()).collect(),
            proc: BTreeMap::new(),
        }
    }

    pub fn miss_fraction(&self) -> f64 {
        if self.ticks == 0 {
            1.0
        } else {
            self.misses as f64 / self.ticks as f64
        }
    }

    pub fn label(&self) -> String {
        format!(
            "{} {} Hz{}{}",
            self.chain,
            self.rate_hz,
            match self.scheduler.as_str() {
                "normal" => String::new(),
                s => format!(" {s}"),
            },
            if self.load > 0 {
                format!(" load {}", self.load)
            } else {
                String::new()
            }
        )
    }

    /// Mean over runs of a /proc figure of `service`.
    pub fn proc_mean(&self, service: &str, key: &str) -> f64 {
        let v: Vec<f64> = self
            .proc
            .get(service)
            .into_iter()
            .flatten()
            .filter_map(|p| p[key].as_f64())
            .collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    }
}

fn us(h: &Histogram<u64>, q: f64) -> f64 {
    if h.is_empty() {
        f64::NAN
    } else {
        h.value_at_quantile(q) as f64 / 1000.0
    }
}

fn max_us(h: &Histogram<u64>) -> f64 {
    h.max() as f64 / 1000.0
}

/// `chair run SCENARIO --no-record --json --out DIR` (DIR emptied first)
/// with the variant's settings and `--set`'s.
fn chair_run(chair: &Path, o: &Options, scenario: &str, chain: &Variant, dir: &Path) -> Command {
    let _ = std::fs::remove_dir_all(dir);
    let mut cmd = Command::new(chair);
    cmd.arg("run").arg(scenario);
    if let Some(c) = &o.config {
        cmd.arg("--config").arg(c);
    }
    cmd.args(["--no-record", "--json", "--out"]).arg(dir);
    // The bench drives the simulated plant whatever bus the configuration
    // names (the package's is the real one).
    cmd.args(["--set", "can.transport=\"sim\""]);
    for set in chain.overrides().iter().chain(&o.set) {
        cmd.args(["--set", set]);
    }
    cmd
}

/// Run `cmd` (a `chair run --json`) and return its summary.
fn summary_of(mut cmd: Command, what: &str) -> Result<serde_json::Value> {
    let out = cmd
        .env("RUST_LOG", "warn")
        .output()
        .with_context(|| format!("starting {what}"))?;
    if !out.status.success() {
        bail!(
            "{what} failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    serde_json::from_slice(&out.stdout).context("chair run --json printed no summary")
}

/// `chair`, next to this binary.
fn chair_binary() -> Result<PathBuf> {
    let chair = std::env::current_exe()?
        .parent()
        .context("chair-bench has no folder")?
        .join("chair");
    if !chair.exists() {
        bail!(
            "{} not found next to chair-bench: build both in one profile (cargo build --release -p chair -p bench ...)",
            chair.display()
        );
    }
    Ok(chair)
}

/// Run every case; returns them in the order measured.
pub fn run(o: &Options) -> Result<(Vec<Case>, Vec<Floor>)> {
    let chair = chair_binary()?;
    let configured = Priorities::configured(&chair, o)?;
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
    let settings: Vec<bool> = match (o.with_fifo, o.fifo_only) {
        (_, true) => vec![true],
        (true, _) => vec![false, true],
        _ => vec![false],
    };
    let mut cases: Vec<Case> = Vec::new();
    let mut floors: Vec<Floor> = Vec::new();
    let mut rates = o.rates.clone();
    let mut i = 0;
    while i < rates.len() {
        let rate = rates[i];
        let mut here: Vec<Case> = Vec::new();
        let mut floors_here: Vec<Floor> = Vec::new();
        for &load in &o.load {
            for &rt in &settings {
                for v in &o.chains {
                    here.push(Case::new(rate, v, rt, load, &configured));
                }
                // The lone timer at io's priority: the bench's io is at 80.
                let io = if rt { 80 } else { configured.0[0] };
                floors_here.push(Floor::new(rate, load, rt, io));
            }
        }
        // Alternate variants run by run, so drift of the machine hits all.
        for rep in 0..o.repeats {
            for case in here.iter_mut() {
                let dir = o.out.join("runs").join(format!(
                    "{}-{}{}-load{}-{rep}",
                    rate,
                    case.chain.tag(),
                    if case.rt { "-fifo" } else { "" },
                    case.load
                ));
                eprintln!(
                    "chain: {} run {}/{} ({} s)",
                    case.label(),
                    rep + 1,
                    o.repeats,
                    o.duration_s
                );
                run_once(&chair, o, &configured, case, &dir)
                    .with_context(|| format!("{} run {}", case.label(), rep + 1))?;
            }
            for f in floors_here.iter_mut() {
                eprintln!(
                    "floor: a lone timer at {} Hz, FIFO {}, load {}, run {}/{}",
                    f.rate_hz,
                    f.fifo_priority,
                    f.load,
                    rep + 1,
                    o.repeats
                );
                let mut busy = load::Busy::start(f.load, o.duration_s + 30.0)?;
                let done = f.run_once(o.duration_s, o.warmup_s, f.fifo_priority > 0);
                let alive = busy.running();
                drop(busy);
                done?;
                if alive < f.load as usize {
                    bail!("busy processes ended before the lone timer did");
                }
            }
        }
        floors.extend(floors_here);
        let past_knee = here
            .iter()
            .filter(|c| !c.rt && c.load == o.load[0])
            .all(|c| c.miss_fraction() > o.knee_miss_fraction);
        cases.extend(here);
        i += 1;
        if o.knee && i == rates.len() && !past_knee {
            let next = next_rate(rate);
            if next > rate {
                rates.push(next);
            }
        }
    }
    Ok((cases, floors))
}

/// The next rate of the knee search (chair.toml allows up to 10 kHz).
fn next_rate(rate: u32) -> u32 {
    match rate {
        r if r < 1000 => 1000,
        r if r < 2000 => 2000,
        r => (r * 2).min(10_000),
    }
}

/// The highest rate at which `chain` (without FIFO, on an idle board) kept
/// its deadlines.
pub fn knee(cases: &[Case], chain: &Variant, threshold: f64) -> Option<u32> {
    cases
        .iter()
        .filter(|c| c.chain == *chain && !c.rt && c.load == 0 && c.miss_fraction() <= threshold)
        .map(|c| c.rate_hz)
        .max()
}

/// The lockstep process set's speed in one variant: simulated seconds per
/// wall second over its runs.
pub struct Lockstep {
    pub chain: Variant,
    pub ticks: u64,
    /// Per run: times faster than real time.
    pub speed: Vec<f64>,
}

impl Lockstep {
    pub fn median(&self) -> f64 {
        let mut v = self.speed.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    }
}

/// Run the lockstep process set on `scenario` in every variant, alternating.
pub fn lockstep(o: &Options, scenario: &str) -> Result<Vec<Lockstep>> {
    let chair = chair_binary()?;
    let mut out: Vec<Lockstep> = o
        .chains
        .iter()
        .map(|v| Lockstep {
            chain: v.clone(),
            ticks: 0,
            speed: Vec::new(),
        })
        .collect();
    for rep in 0..o.lockstep_repeats {
        for l in out.iter_mut() {
            eprintln!(
                "lockstep: {} {scenario} run {}/{}",
                l.chain,
                rep + 1,
                o.lockstep_repeats
            );
            let dir = o
                .out
                .join("runs")
                .join(format!("lockstep-{}-{rep}", l.chain.tag()));
            let cmd = chair_run(&chair, o, scenario, &l.chain, &dir);
            let summary = summary_of(cmd, &format!("chair run (lockstep, {})", l.chain))?;
            // Simulated time over io's wall time (the primary mode's run).
            let speed = summary["timing"]["speedup"]
                .as_f64()
                .context("the summary has no timing.speedup")?;
            l.ticks = summary["timing"]["cycles"].as_u64().unwrap_or(0);
            l.speed.push(speed);
        }
    }
    Ok(out)
}
