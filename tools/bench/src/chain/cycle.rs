//! One run of the chain measured from its services' cycle logs: each tick's
//! end to end, its hops and, for a missed deadline, the part of the cycle
//! that took longest.

use super::*;

/// Causes of a missed deadline that are not the onboard chain's: io woken
/// late by its timer (or skipping the tick after such a wake), and the
/// simulated plant (the devices, hardware on the chair) waking on the SYNC
/// and stepping.
pub const OFFBOARD: [&str; 4] = [
    "SYNC late (io woke late)",
    "tick skipped",
    "SYNC io->plant (CAN)",
    "plant step",
];

/// One service's cycle log: the column of each event, rows by tick.
struct Log {
    columns: Vec<String>,
    rows: BTreeMap<u64, Vec<u64>>,
}

fn read_log(path: &Path) -> Result<Log> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().context("empty cycle log")?;
    let columns: Vec<String> = header.split(',').skip(1).map(str::to_string).collect();
    let mut rows = BTreeMap::new();
    for (i, line) in lines.enumerate() {
        let mut f = line.split(',');
        let tick: u64 = f
            .next()
            .and_then(|v| v.parse().ok())
            .with_context(|| format!("{} line {}", path.display(), i + 2))?;
        let v: Vec<u64> = f.map(|x| x.parse().unwrap_or(0)).collect();
        rows.insert(tick, v);
    }
    Ok(Log { columns, rows })
}

impl Log {
    fn at(&self, tick: u64, event: &str) -> Option<u64> {
        let i = self.columns.iter().position(|c| c == event)?;
        let v = *self.rows.get(&tick)?.get(i)?;
        (v != 0).then_some(v)
    }
}

/// Run the chain once and add what it measured to `case`.
pub(super) fn run_once(
    chair: &Path,
    o: &Options,
    configured: &Priorities,
    case: &mut Case,
    dir: &Path,
) -> Result<()> {
    let mut cmd = chair_run(chair, o, &o.scenario, &case.chain, dir);
    cmd.args(["--realtime", "--cycle-logs"])
        .args(["--set", &format!("rate_hz={}", case.rate_hz)])
        .args(["--set", &format!("scenario.duration_s={}", o.duration_s)]);
    let prio = if case.rt {
        Priorities::bench(&case.chain)
    } else {
        configured.clone()
    };
    // The plant stands in for the devices, which answer in hardware: where
    // the chain runs FIFO it does too (the bench's priorities set it; a
    // configuration's, which knows no plant on the chair, gets its lowest).
    if case.rt || prio.is_fifo() {
        let [io, controller, estimator, plant] = prio.0;
        for (service, p) in [
            ("io", io),
            ("controller", controller),
            ("estimator", estimator),
            ("plant", plant),
        ] {
            cmd.args(["--set", &format!("realtime.{service}.fifo_priority={p}")])
                .args(["--set", &format!("realtime.{service}.lock_memory=true")]);
        }
    }
    // The load lives exactly as long as the run.
    let mut busy = load::Busy::start(case.load, o.duration_s + 30.0)?;
    let steal_before = floor::steal_ms();
    let summary = summary_of(cmd, "chair run");
    case.steal_ms += floor::steal_ms() - steal_before;
    let alive = busy.running();
    drop(busy);
    let summary = summary?;
    if alive < case.load as usize {
        bail!(
            "{} of {} busy processes ended before the run did: it ran under less load than asked",
            case.load as usize - alive,
            case.load
        );
    }
    let mode = summary["mode"]
        .as_str()
        .or_else(|| summary["modes"][0].as_str())
        .unwrap_or("adaptive")
        .to_string();
    let mut logs = BTreeMap::new();
    for s in SERVICES {
        let base = dir.join(format!("cycles-{s}-{mode}.csv"));
        logs.insert(s, read_log(&base)?);
        let mut json = base.clone().into_os_string();
        json.push(".proc.json");
        let p: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(&json).with_context(|| format!("reading {json:?}"))?,
        )?;
        case.proc.entry(s.to_string()).or_default().push(p);
    }
    let io = &logs["io"];
    let period_ns = (1e9 / f64::from(case.rate_hz)).round() as u64;
    let first = *io.rows.keys().next().context("io logged no cycle")?;
    let last = *io.rows.keys().last().expect("not empty");
    let from = first + (o.warmup_s * f64::from(case.rate_hz)) as u64;
    // io's deadlines: its first SYNC's nominal time plus a period per tick
    // (SYNCs are only ever late, so the earliest offset is the nominal one).
    let t0 = io
        .rows
        .keys()
        .filter_map(|&k| {
            io.at(k, "sync")
                .map(|t| t as i128 - (k as i128) * period_ns as i128)
        })
        .min()
        .context("no SYNC logged")?;
    let mut last_sync = None;
    for k in from..=last {
        case.ticks += 1;
        let (Some(sync), Some(sent)) = (io.at(k, "sync"), io.at(k, "frames_sent")) else {
            // A tick io never ran (skipped after an overrun) is a miss.
            case.misses += 1;
            *case.miss_causes.entry("tick skipped".into()).or_default() += 1;
            last_sync = None;
            continue;
        };
        case.e2e_ns.saturating_record(sent.saturating_sub(sync));
        if let Some(prev) = last_sync {
            let dt = sync.saturating_sub(prev) as i64 - period_ns as i64;
            case.jitter_ns.saturating_record(dt.unsigned_abs());
        }
        last_sync = Some(sync);
        let mut parts: Vec<(&str, u64)> = Vec::with_capacity(HOPS.len() + 1);
        let nominal = (t0 + (k as i128) * period_ns as i128) as u64;
        parts.push(("SYNC late (io woke late)", sync.saturating_sub(nominal)));
        for (h, hist) in HOPS.iter().zip(case.hops_ns.iter_mut()) {
            let a = logs[h.from.0].at(k, h.from.1);
            let b = logs[h.to.0].at(k, h.to.1);
            if let (Some(a), Some(b)) = (a, b) {
                let d = b.saturating_sub(a);
                hist.saturating_record(d);
                parts.push((h.name, d));
            }
        }
        let plant_step = parts
            .iter()
            .find(|(n, _)| *n == "plant step")
            .map_or(0, |(_, d)| *d);
        case.onboard_ns
            .saturating_record(sent.saturating_sub(sync).saturating_sub(plant_step));
        let deadline = nominal + period_ns;
        if sent > deadline {
            case.misses += 1;
            let cause = parts
                .iter()
                .max_by_key(|(_, d)| *d)
                .map_or("unknown", |(n, _)| n);
            *case.miss_causes.entry(cause.to_string()).or_default() += 1;
            case.onboard_misses += u64::from(!OFFBOARD.contains(&cause));
        }
    }
    case.runs += 1;
    Ok(())
}
