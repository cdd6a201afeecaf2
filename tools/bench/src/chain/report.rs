//! The chain benchmark's outputs: chain.json, chain.md (with the machine it
//! ran on) and the latency CDF plot.

use super::*;

pub fn to_json(
    cases: &[Case],
    floors: &[Floor],
    lockstep: &[Lockstep],
    o: &Options,
) -> serde_json::Value {
    let pct = |h: &Histogram<u64>| {
        serde_json::json!({
            "p50": us(h, 0.5), "p90": us(h, 0.9), "p99": us(h, 0.99),
            "p999": us(h, 0.999), "max": max_us(h), "count": h.len(),
        })
    };
    let v: Vec<_> = cases
        .iter()
        .map(|c| {
            let hops: serde_json::Map<String, serde_json::Value> = HOPS
                .iter()
                .zip(&c.hops_ns)
                .map(|(h, hist)| (h.name.to_string(), pct(hist)))
                .collect();
            serde_json::json!({
                "rate_hz": c.rate_hz, "transport": c.chain.transport, "wait": c.chain.wait,
                "bench_fifo": c.rt, "scheduler": c.scheduler,
                "load_busy_processes": c.load, "runs": c.runs,
                "ticks": c.ticks, "deadline_misses": c.misses, "miss_fraction": c.miss_fraction(),
                "miss_causes": c.miss_causes, "onboard_misses": c.onboard_misses, "host_steal_ms": c.steal_ms,
                "end_to_end_us": pct(&c.e2e_ns), "onboard_us": pct(&c.onboard_ns), "sync_jitter_us": pct(&c.jitter_ns),
                "hops_us": hops, "proc": c.proc,
            })
        })
        .collect();
    serde_json::json!({
        "scenario": o.scenario, "duration_s": o.duration_s, "repeats": o.repeats, "set": o.set,
        "warmup_s": o.warmup_s, "knee_miss_fraction": o.knee_miss_fraction,
        "one_hop_p99_us": o.one_hop_p99_us, "machine": machine(),
        "cases": v,
        "floors": floors.iter().map(|f| serde_json::json!({
            "rate_hz": f.rate_hz, "load_busy_processes": f.load, "bench_fifo": f.rt,
            "fifo_priority": f.fifo_priority, "lateness_us": pct(&f.lateness_ns),
            "later_than_half_a_period": f.later_than(500_000_000 / u64::from(f.rate_hz.max(1))),
            "later_than_a_period": f.later_than(1_000_000_000 / u64::from(f.rate_hz.max(1))),
            "host_steal_ms": f.steal_ms,
        })).collect::<Vec<_>>(),
        "lockstep": lockstep.iter().map(|l| serde_json::json!({
            "transport": l.chain.transport, "wait": l.chain.wait,
            "scenario": o.lockstep_scenario, "ticks": l.ticks,
            "speed_x_realtime": l.speed, "median": l.median(),
        })).collect::<Vec<_>>(),
    })
}

/// Cores, kernel, CPU model and virtualisation of this machine.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| {
                l.strip_prefix("model name")
                    .map(|v| v.trim_start_matches([' ', '\t', ':']).to_string())
            })
        })
        .unwrap_or_else(|| "?".into());
    let virt = std::fs::read_to_string("/proc/cpuinfo").is_ok_and(|s| s.contains(" hypervisor"));
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "?".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!(
        "{cores} cores, {cpu}, Linux {kernel}, {}",
        if virt {
            "virtualised (hypervisor flag)"
        } else {
            "bare metal"
        }
    )
}

pub fn to_markdown(cases: &[Case], floors: &[Floor], lockstep: &[Lockstep], o: &Options) -> String {
    let mut s = String::new();
    header(&mut s, o);
    e2e_table(&mut s, cases);
    ratio_table(&mut s, cases);
    floor_table(&mut s, cases, floors);
    knees(&mut s, cases, o);
    hop_table(&mut s, cases);
    against_one_hop(&mut s, cases, o);
    cost_table(&mut s, cases);
    lockstep_table(&mut s, lockstep, o);
    miss_causes(&mut s, cases);
    s
}

/// The run's machine, scenario and configuration.
fn header(s: &mut String, o: &Options) {
    use std::fmt::Write;
    let _ = writeln!(s, "Machine: {}\n", machine());
    let _ = writeln!(
        s,
        "Scenario `{}`, {} s per run, {} runs per case alternating the variants, first {} s of each run left out.\n",
        o.scenario, o.duration_s, o.repeats, o.warmup_s
    );
    let _ = writeln!(
        s,
        "Configuration: `{}` (its bus set to the simulated plant's).\n",
        o.config
            .as_ref()
            .map_or("chair's default".into(), |c| c.display().to_string())
    );
    if !o.set.is_empty() {
        let _ = writeln!(s, "Set in every run: `{}`.\n", o.set.join("`, `"));
    }
}

/// Each case's end-to-end latency and misses.
fn e2e_table(s: &mut String, cases: &[Case]) {
    use std::fmt::Write;
    let _ = writeln!(
        s,
        "End to end, SYNC sent to motor frames sent (us); onboard: less the plant's step; onboard misses: \
         those whose longest part was neither io woken late (or a tick skipped after) nor the plant's wake \
         on the SYNC or its step:\n"
    );
    let _ = writeln!(
        s,
        "| rate | transport | wait | scheduler | load | p50 | p90 | p99 | p99.9 | max | onboard p99 | missed deadlines | onboard misses | SYNC jitter p99 |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for c in cases {
        let h = &c.e2e_ns;
        let _ = writeln!(
            s,
            "| {} Hz | {} | {} | {} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {} / {} ({:.3} %) | {} ({:.3} %) | {:.0} |",
            c.rate_hz,
            c.chain.transport,
            c.chain.wait,
            c.scheduler,
            c.load,
            us(h, 0.5),
            us(h, 0.9),
            us(h, 0.99),
            us(h, 0.999),
            max_us(h),
            us(&c.onboard_ns, 0.99),
            c.misses,
            c.ticks,
            100.0 * c.miss_fraction(),
            c.onboard_misses,
            100.0 * c.onboard_misses as f64 / c.ticks.max(1) as f64,
            us(&c.jitter_ns, 0.99)
        );
    }
}

/// The highest rate each chain kept its deadlines at.
fn knees(s: &mut String, cases: &[Case], o: &Options) {
    use std::fmt::Write;
    for t in &o.chains {
        match knee(cases, t, o.knee_miss_fraction) {
            Some(r) => {
                let _ = writeln!(
                    s,
                    "\nKnee ({t}): highest rate with at most {:.1} % missed deadlines: {r} Hz.",
                    100.0 * o.knee_miss_fraction
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "\nKnee ({t}): every rate missed more than {:.1} % of its deadlines.",
                    100.0 * o.knee_miss_fraction
                );
            }
        }
    }
}

/// Each hop's latency per case.
fn hop_table(s: &mut String, cases: &[Case]) {
    use std::fmt::Write;
    let _ = writeln!(s, "\nPer hop, p50 / p99 (us):\n");
    let _ = write!(s, "| hop |");
    for c in cases {
        let _ = write!(s, " {} |", c.label());
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "|---|{}", "---|".repeat(cases.len()));
    for (i, h) in HOPS.iter().enumerate() {
        let _ = write!(s, "| {}{} |", h.name, if h.ipc { " (IPC)" } else { "" });
        for c in cases {
            let _ = write!(
                s,
                " {:.1} / {:.1} |",
                us(&c.hops_ns[i], 0.5),
                us(&c.hops_ns[i], 0.99)
            );
        }
        let _ = writeln!(s);
    }
}

/// The chain against the one-hop ping-pong of this run.
fn against_one_hop(s: &mut String, cases: &[Case], o: &Options) {
    use std::fmt::Write;
    if !o.one_hop_p99_us.is_empty() {
        let _ = writeln!(
            s,
            "\nChain against one hop: the chain has {} IPC hops; one-hop ping-pong p99 (64 B, event-woken, paced at the chain's rate, this run):",
            HOPS.iter().filter(|h| h.ipc).count()
        );
        for c in cases.iter().filter(|c| !c.rt && c.chain.wait == "event") {
            if let Some(one) = o
                .one_hop_p99_us
                .get(&one_hop_key(&c.chain.transport, c.rate_hz))
            {
                let bound = 2.0 * one * HOPS.iter().filter(|h| h.ipc).count() as f64;
                let _ = writeln!(
                    s,
                    "- {}: chain p99 {:.0} us against twice the sum of one-hop p99 {:.0} us ({:.1} us each): {}",
                    c.label(),
                    us(&c.e2e_ns, 0.99),
                    bound,
                    one,
                    if us(&c.e2e_ns, 0.99) <= bound {
                        "within"
                    } else {
                        "beyond"
                    }
                );
            }
        }
    }
}

/// Each service's CPU, memory and context switches per case.
fn cost_table(s: &mut String, cases: &[Case]) {
    use std::fmt::Write;
    let _ = writeln!(
        s,
        "\nCost per service (mean over runs; CPU in % of one core, RSS at the end, context switches per second):\n"
    );
    let _ = writeln!(
        s,
        "| case | service | CPU % | RSS MiB (private + shared) | voluntary/s | involuntary/s |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for c in cases {
        for sv in SERVICES {
            let wall = c.proc_mean(sv, "wall_s");
            let _ = writeln!(
                s,
                "| {} | {} | {:.2} | {:.1} ({:.1} + {:.1}) | {:.0} | {:.1} |",
                c.label(),
                sv,
                c.proc_mean(sv, "cpu_pct_of_one_core"),
                c.proc_mean(sv, "rss_kib") / 1024.0,
                c.proc_mean(sv, "rss_anon_kib") / 1024.0,
                c.proc_mean(sv, "rss_shmem_kib") / 1024.0,
                c.proc_mean(sv, "voluntary_switches") / wall,
                c.proc_mean(sv, "involuntary_switches") / wall
            );
        }
        let chain: f64 = ["io", "estimator", "controller"]
            .iter()
            .map(|sv| c.proc_mean(sv, "cpu_pct_of_one_core"))
            .sum();
        let _ = writeln!(
            s,
            "| {} | io + estimator + controller | {chain:.2} | | | |",
            c.label()
        );
    }
}

/// How much faster than real time the lockstep set ran.
fn lockstep_table(s: &mut String, lockstep: &[Lockstep], o: &Options) {
    use std::fmt::Write;
    if !lockstep.is_empty() {
        let _ = writeln!(
            s,
            "\nLockstep process set (`chair run {}`, {} runs per variant): times faster than real time\n",
            o.lockstep_scenario, o.lockstep_repeats
        );
        let _ = writeln!(s, "| variant | ticks | median | runs |");
        let _ = writeln!(s, "|---|---|---|---|");
        for l in lockstep {
            let runs: Vec<String> = l.speed.iter().map(|v| format!("{v:.0}")).collect();
            let _ = writeln!(
                s,
                "| {} | {} | {:.0} | {} |",
                l.chain,
                l.ticks,
                l.median(),
                runs.join(", ")
            );
        }
    }
}

/// What took longest in the cycles that missed.
fn miss_causes(s: &mut String, cases: &[Case]) {
    use std::fmt::Write;
    let causes: Vec<&Case> = cases.iter().filter(|c| c.misses > 0).collect();
    if !causes.is_empty() {
        let _ = writeln!(
            s,
            "\nMissed deadlines by the part of the cycle that took longest:\n"
        );
        for c in causes {
            let list: Vec<String> = c
                .miss_causes
                .iter()
                .map(|(k, v)| format!("{k}: {v}"))
                .collect();
            let _ = writeln!(s, "- {}: {}", c.label(), list.join(", "));
        }
    }
}

/// The end-to-end latency CDF of every case, log time axis.
pub fn cdf_png(cases: &[Case], path: &Path, font: &Path) -> Result<()> {
    use plotters::prelude::*;
    plotfont::register(font)?;
    let lo = cases
        .iter()
        .filter(|c| !c.e2e_ns.is_empty())
        .map(|c| c.e2e_ns.min() as f64 / 1000.0)
        .fold(f64::INFINITY, f64::min)
        .max(1.0);
    let hi = cases
        .iter()
        .map(|c| max_us(&c.e2e_ns))
        .fold(0.0, f64::max)
        .max(lo * 10.0);
    let root = BitMapBackend::new(path, (1000, 650)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "End-to-end latency (SYNC to motor frames), CDF",
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((lo * 0.8..hi * 1.2).log_scale(), 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc("latency (us, log scale)")
        .y_desc("fraction of cycles at or below")
        .label_style(("sans-serif", 14))
        .draw()?;
    for (i, c) in cases
        .iter()
        .enumerate()
        .filter(|(_, c)| !c.e2e_ns.is_empty())
    {
        let color = Palette99::pick(i).to_rgba();
        let n = c.e2e_ns.len() as f64;
        let mut acc = 0u64;
        let mut pts = Vec::new();
        for v in c.e2e_ns.iter_recorded() {
            acc += v.count_at_value();
            pts.push((v.value_iterated_to() as f64 / 1000.0, acc as f64 / n));
        }
        let style = if c.chain.transport == "unix" {
            color.stroke_width(2)
        } else {
            color.stroke_width(3)
        };
        chart
            .draw_series(LineSeries::new(pts, style))?
            .label(c.label())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()?;
    Ok(())
}

/// The lone timer's lateness beside the chain's misses, per (rate, load,
/// scheduler): what of the misses the machine itself costs.
fn floor_table(s: &mut String, cases: &[Case], floors: &[Floor]) {
    use std::fmt::Write;
    if floors.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\nThe machine's floor: a lone process waking at the chain's ticks at io's priority (as io sleeps, \
         clock_nanosleep to absolute ticks; memory locked where io's is), beside the same load, as many \
         runs as each case; its lateness (us), and its wakes later than half a period and than a whole \
         one (a deadline no chain can keep), the time the hypervisor gave the machine's vCPUs to others \
         meanwhile (/proc/stat steal), beside the fewest deadlines a chain of that setting missed and \
         the steal over its runs:\n"
    );
    let _ = writeln!(
        s,
        "| rate | io's priority | load | p50 | p99 | p99.9 | max | wakes | > half a period | > a period | steal ms | fewest chain misses | its steal ms |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for f in floors {
        let period_ns = 1_000_000_000 / u64::from(f.rate_hz.max(1));
        let fewest = cases
            .iter()
            .filter(|c| c.rate_hz == f.rate_hz && c.load == f.load && c.rt == f.rt)
            .min_by_key(|c| c.misses);
        let h = &f.lateness_ns;
        let _ = writeln!(
            s,
            "| {} Hz | {} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {} | {} | {} | {:.0} | {} | {} |",
            f.rate_hz,
            if f.fifo_priority > 0 {
                format!("FIFO {}", f.fifo_priority)
            } else {
                "normal".into()
            },
            f.load,
            us(h, 0.5),
            us(h, 0.99),
            us(h, 0.999),
            max_us(h),
            h.len(),
            f.later_than(period_ns / 2),
            f.later_than(period_ns),
            f.steal_ms,
            fewest.map_or("-".into(), |c| format!("{} ({})", c.misses, c.chain)),
            fewest.map_or("-".into(), |c| format!("{:.0}", c.steal_ms)),
        );
    }
}

/// Each variant's percentiles over the Unix-socket chain's of the same
/// rate, scheduler setting and load: end to end and onboard.
fn ratio_table(s: &mut String, cases: &[Case]) {
    use std::fmt::Write;
    let _ = writeln!(
        s,
        "\nRatio to the Unix-socket chain woken by events (same rate, scheduler setting and load), end to end, \
         and onboard (end to end less the plant's step: the simulated devices' time, hardware's on the chair):\n"
    );
    let _ = writeln!(
        s,
        "| rate | variant | scheduler | load | p50 | p99 | onboard p50 | onboard p99 |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for c in cases.iter().filter(|c| !c.chain.is_baseline()) {
        if let Some(u) = cases.iter().find(|u| {
            u.chain.is_baseline() && u.rate_hz == c.rate_hz && u.rt == c.rt && u.load == c.load
        }) {
            let _ = writeln!(
                s,
                "| {} Hz | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
                c.rate_hz,
                c.chain,
                c.scheduler,
                c.load,
                us(&c.e2e_ns, 0.5) / us(&u.e2e_ns, 0.5),
                us(&c.e2e_ns, 0.99) / us(&u.e2e_ns, 0.99),
                us(&c.onboard_ns, 0.5) / us(&u.onboard_ns, 0.5),
                us(&c.onboard_ns, 0.99) / us(&u.onboard_ns, 0.99)
            );
        }
    }
}
