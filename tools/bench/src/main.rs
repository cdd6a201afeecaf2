//! `chair-bench chain`: the real process chain against the same chain over
//! Unix sockets, from 100 Hz up to its knee (see `chain.rs`).
//!
//! `chair-bench merge`: the peak memory and time of `chair trial merge`
//! as the trial grows (see `merge.rs`).
//!
//! `chair-bench pingpong`: one hop between two processes, iceoryx2 (through
//! our bus layer, as the services use it) against a Unix domain socket, for
//! 64-byte and 4 KiB payloads, each woken by an event (the process sleeps in
//! the kernel until the message is announced) and by busy-waiting (it spins
//! on the receive). The round trip is measured and halved; percentiles from
//! an HDR histogram. Run it on an idle machine, in release:
//!
//! ```sh
//! cargo build --release -p bench && target/release/chair-bench pingpong
//! cargo build --release -p chair -p chair-io -p chair-estimator -p chair-controller -p chair-plant -p bench
//! target/release/chair-bench chain --rates 100,1000 --knee --out runs/bench
//! ```

mod chain;
mod merge;
mod semaphore;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use hdrhistogram::Histogram;
use ipc::topics::Topic;
use ipc::{Bus, BusConfig};
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "chair-bench",
    version,
    about = "Latency benchmarks of the chair's IPC"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum, Debug)]
enum Transport {
    Iceoryx2,
    /// iceoryx2 woken by a semaphore in shared memory (raw ports, 64 B, event only).
    Iceoryx2Semaphore,
    Uds,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum, Debug)]
enum Wake {
    Event,
    Busy,
}

#[derive(Subcommand)]
enum Cmd {
    /// One-hop ping-pong, iceoryx2 against a Unix socket, 64 B and 4 KiB, event and busy
    Pingpong {
        /// Round trips measured per case (after as many again for warm-up, at most 10 000)
        #[arg(long, default_value_t = 100_000)]
        iterations: u64,
        /// Sleep this long before each round trip (paced, like a control cycle)
        #[arg(long, default_value_t = 0)]
        gap_us: u64,
        /// Write the results as JSON here
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// The real chain (io, estimator, controller, plant) in real time, over
    /// iceoryx2 and over Unix sockets alternately, per rate up to the knee
    Chain(Box<chain::Options>),
    /// The peak memory and time of `chair trial merge` as the trial grows,
    /// beside a baseline binary on the same shards
    Merge(merge::Options),
    /// How late a timer wakes a sleeping process (clock_nanosleep to an
    /// absolute instant, timer slack 1 ns): the floor of any wait that sleeps
    Timers {
        /// Periods to sleep, microseconds
        #[arg(long, value_delimiter = ',', default_value = "1000,10000")]
        periods_us: Vec<u64>,
        /// Sleeps per period
        #[arg(long, default_value_t = 2000)]
        count: u64,
    },
    /// A busy process beside the chain (started by chain --load): spins on
    /// a core for at most SECONDS, and ends with chair-bench
    #[command(hide = true)]
    Busy {
        #[arg(long)]
        seconds: f64,
    },
    /// A lone timer at the chain's ticks (started by chain): prints each
    /// wake's lateness in ns
    #[command(hide = true)]
    Floor {
        #[arg(long)]
        rate_hz: u32,
        #[arg(long)]
        seconds: f64,
        #[arg(long, default_value_t = 0.0)]
        warmup_s: f64,
        #[arg(long, default_value_t = 0)]
        fifo_priority: i32,
        #[arg(long)]
        lock_memory: bool,
    },
    /// The echo side (started by pingpong)
    #[command(hide = true)]
    Echo {
        #[arg(long)]
        transport: Transport,
        #[arg(long)]
        wake: Wake,
        #[arg(long)]
        size: usize,
        #[arg(long)]
        name: String,
        #[arg(long)]
        count: u64,
    },
}

const PING: Topic = Topic {
    suffix: "ping",
    max_publishers: 1,
    max_subscribers: 2,
    history: 0,
    buffer: 4,
    recorder_buffer: 4,
    always_lossy: false,
};
/// Byte 1 of a connection probe (never of a measured ping).
const PROBE: u8 = 1;
const PONG: Topic = Topic {
    suffix: "pong",
    ..PING
};

fn main() -> std::process::ExitCode {
    lab::end(run(Cli::parse()))
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Pingpong {
            iterations,
            gap_us,
            json,
        } => pingpong(iterations, Duration::from_micros(gap_us), json),
        Cmd::Merge(o) => merge::run(&o),
        Cmd::Chain(mut o) => {
            if o.rates.is_empty() || o.repeats == 0 || o.duration_s <= o.warmup_s {
                bail!("need at least one rate, one repeat and --duration-s above --warmup-s");
            }
            // One hop at each rate's pace (the processes sleep a period
            // between messages, as in the chain): at most 5 s per case.
            if o.pingpong_iterations > 0 {
                for &rate in &o.rates {
                    let gap = Duration::from_secs_f64(1.0 / f64::from(rate.max(1)));
                    let n = o
                        .pingpong_iterations
                        .min((5.0 * f64::from(rate)) as u64)
                        .max(100);
                    for (name, t) in [
                        ("iceoryx2", Transport::Iceoryx2),
                        ("iceoryx2-semaphore", Transport::Iceoryx2Semaphore),
                        ("unix", Transport::Uds),
                    ] {
                        let h = measure(t, Wake::Event, 64, n / 10, n, gap)?;
                        o.one_hop_p99_us.insert(
                            chain::one_hop_key(name, rate),
                            h.value_at_quantile(0.99) as f64 / 1000.0,
                        );
                    }
                }
            }
            let lockstep = if o.lockstep_repeats > 0 {
                chain::lockstep(&o, &o.lockstep_scenario)?
            } else {
                Vec::new()
            };
            let (cases, floors) = chain::run(&o)?;
            let md = chain::to_markdown(&cases, &floors, &lockstep, &o);
            print!("{md}");
            std::fs::write(o.out.join("chain.md"), &md)?;
            std::fs::write(
                o.out.join("chain.json"),
                serde_json::to_string_pretty(&chain::to_json(&cases, &floors, &lockstep, &o))?
                    + "\n",
            )?;
            let png = o.out.join("chain-cdf.png");
            chain::cdf_png(&cases, &png, &o.font)?;
            println!("\nwritten: chain.json, chain.md, {}", png.display());
            Ok(())
        }
        Cmd::Timers { periods_us, count } => timers(&periods_us, count),
        Cmd::Busy { seconds } => {
            chain::load::spin(seconds);
            Ok(())
        }
        Cmd::Floor {
            rate_hz,
            seconds,
            warmup_s,
            fifo_priority,
            lock_memory,
        } => chain::floor::wake(rate_hz, seconds, warmup_s, fifo_priority, lock_memory),
        Cmd::Echo {
            transport,
            wake,
            size,
            name,
            count,
        } => match (transport, size) {
            (Transport::Iceoryx2, 64) => iox_echo::<64>(&name, wake, count),
            (Transport::Iceoryx2, 4096) => iox_echo::<4096>(&name, wake, count),
            (Transport::Iceoryx2Semaphore, 64) if wake == Wake::Event => {
                semaphore::echo(&name, count)
            }
            (Transport::Uds, _) => uds_echo(&name, wake, size, count),
            _ => bail!("payload sizes are 64 and 4096 bytes"),
        },
    }
}

/// Lateness of `count` absolute sleeps per period, as the services sleep.
fn timers(periods_us: &[u64], count: u64) -> Result<()> {
    ipc::tight_timers();
    println!("Timer lateness (woke minus asked), microseconds, {count} sleeps per period:\n");
    println!("| period | p50 | p90 | p99 | p99.9 | max |");
    println!("|---|---|---|---|---|---|");
    for &p in periods_us {
        let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
        let mut t = ipc::monotonic_ns() + p * 1000;
        for _ in 0..count {
            while !ipc::sleep_until_ns(t) {}
            h.saturating_record(ipc::monotonic_ns().saturating_sub(t));
            t += p * 1000;
        }
        let q = |x: f64| h.value_at_quantile(x) as f64 / 1000.0;
        println!(
            "| {p} us | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
            q(0.5),
            q(0.9),
            q(0.99),
            q(0.999),
            h.max() as f64 / 1000.0
        );
    }
    Ok(())
}

/// One measured case.
struct Case {
    transport: Transport,
    wake: Wake,
    size: usize,
    one_way_ns: Histogram<u64>,
}

fn pingpong(iterations: u64, gap: Duration, json: Option<PathBuf>) -> Result<()> {
    let warmup = iterations.min(10_000);
    let mut cases = Vec::new();
    for size in [64usize, 4096] {
        for wake in [Wake::Event, Wake::Busy] {
            for transport in [
                Transport::Iceoryx2,
                Transport::Iceoryx2Semaphore,
                Transport::Uds,
            ] {
                if transport == Transport::Iceoryx2Semaphore && (size, wake) != (64, Wake::Event) {
                    continue;
                }
                let h = measure(transport, wake, size, warmup, iterations, gap)
                    .with_context(|| format!("{transport:?} {wake:?} {size} B"))?;
                cases.push(Case {
                    transport,
                    wake,
                    size,
                    one_way_ns: h,
                });
            }
        }
    }
    let q = |h: &Histogram<u64>, p: f64| h.value_at_quantile(p) as f64 / 1000.0;
    println!("One way (round trip / 2), microseconds, {iterations} round trips per case:\n");
    println!("| transport | wake | payload | p50 | p90 | p99 | p99.9 | max |");
    println!("|---|---|---|---|---|---|---|---|");
    for c in &cases {
        let h = &c.one_way_ns;
        println!(
            "| {:?} | {:?} | {} B | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            c.transport,
            c.wake,
            c.size,
            q(h, 0.5),
            q(h, 0.9),
            q(h, 0.99),
            q(h, 0.999),
            h.max() as f64 / 1000.0
        );
    }
    println!("\nRatio iceoryx2 / Unix socket (p50, p99):");
    for size in [64usize, 4096] {
        for wake in [Wake::Event, Wake::Busy] {
            let find = |t| {
                cases
                    .iter()
                    .find(|c| c.transport == t && c.wake == wake && c.size == size)
            };
            if let (Some(i), Some(u)) = (find(Transport::Iceoryx2), find(Transport::Uds)) {
                println!(
                    "  {size} B, {wake:?}: p50 {:.2}, p99 {:.2}",
                    q(&i.one_way_ns, 0.5) / q(&u.one_way_ns, 0.5),
                    q(&i.one_way_ns, 0.99) / q(&u.one_way_ns, 0.99)
                );
            }
        }
    }
    if let Some(path) = json {
        let v: Vec<_> = cases
            .iter()
            .map(|c| {
                let h = &c.one_way_ns;
                serde_json::json!({
                    "transport": format!("{:?}", c.transport), "wake": format!("{:?}", c.wake),
                    "payload_bytes": c.size, "round_trips": iterations,
                    "one_way_us": { "p50": q(h, 0.5), "p90": q(h, 0.9), "p99": q(h, 0.99),
                                    "p999": q(h, 0.999), "max": h.max() as f64 / 1000.0 },
                })
            })
            .collect();
        std::fs::write(&path, serde_json::to_string_pretty(&v)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn spawn_echo(
    transport: Transport,
    wake: Wake,
    size: usize,
    name: &str,
    count: u64,
) -> Result<Child> {
    let exe = std::env::current_exe()?;
    let t = match transport {
        Transport::Iceoryx2 => "iceoryx2",
        Transport::Iceoryx2Semaphore => "iceoryx2-semaphore",
        Transport::Uds => "uds",
    };
    let w = if wake == Wake::Event { "event" } else { "busy" };
    Command::new(exe)
        .args([
            "echo",
            "--transport",
            t,
            "--wake",
            w,
            "--size",
            &size.to_string(),
        ])
        .args(["--name", name, "--count", &count.to_string()])
        .spawn()
        .context("starting the echo process")
}

/// One-way latencies of `n` round trips after `warmup`, `gap` apart (a
/// paced ping-pong: the sides sleep between messages, as the chain's
/// processes do between cycles).
fn measure(
    transport: Transport,
    wake: Wake,
    size: usize,
    warmup: u64,
    n: u64,
    gap: Duration,
) -> Result<Histogram<u64>> {
    let name = format!("chair-bench-{}-{size}-{wake:?}", std::process::id()).to_lowercase();
    let total = warmup + n;
    let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    match (transport, size) {
        (Transport::Iceoryx2, 64) => iox_ping::<64>(&name, wake, size, warmup, n, gap, &mut h)?,
        (Transport::Iceoryx2, 4096) => iox_ping::<4096>(&name, wake, size, warmup, n, gap, &mut h)?,
        (Transport::Iceoryx2Semaphore, 64) if wake == Wake::Event => {
            semaphore::ping(&name, warmup, n, gap, &mut h, |total| {
                spawn_echo(transport, wake, size, &name, total)
            })?
        }
        (Transport::Uds, _) => {
            let path = std::env::temp_dir().join(format!("{name}.sock"));
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path)?;
            let mut echo = spawn_echo(transport, wake, size, &path.display().to_string(), total)?;
            let (mut s, _) = listener.accept()?;
            if wake == Wake::Busy {
                s.set_nonblocking(true)?;
            }
            let mut buf = vec![0u8; size];
            for i in 0..total {
                buf[0] = i as u8;
                if !gap.is_zero() {
                    std::thread::sleep(gap);
                }
                let t0 = Instant::now();
                write_full(&mut s, &buf)?;
                read_full(&mut s, &mut buf, wake)?;
                if i >= warmup {
                    h.saturating_record(t0.elapsed().as_nanos() as u64 / 2);
                }
            }
            echo.wait()?;
            let _ = std::fs::remove_file(&path);
        }
        _ => bail!("payload sizes are 64 and 4096 bytes"),
    }
    Ok(h)
}

/// Read exactly `buf.len()` bytes; busy-waiting spins on a non-blocking socket.
fn read_full(s: &mut UnixStream, buf: &mut [u8], wake: Wake) -> Result<()> {
    if wake == Wake::Event {
        s.read_exact(buf)?;
        return Ok(());
    }
    let mut got = 0;
    while got < buf.len() {
        match s.read(&mut buf[got..]) {
            Ok(0) => bail!("the other side closed"),
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// Write all of `buf`, spinning while a non-blocking socket is full.
fn write_full(s: &mut UnixStream, buf: &[u8]) -> Result<()> {
    let mut sent = 0;
    while sent < buf.len() {
        match s.write(&buf[sent..]) {
            Ok(k) => sent += k,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

fn uds_echo(path: &str, wake: Wake, size: usize, count: u64) -> Result<()> {
    let mut s = UnixStream::connect(path)?;
    if wake == Wake::Busy {
        s.set_nonblocking(true)?;
    }
    let mut buf = vec![0u8; size];
    for _ in 0..count {
        read_full(&mut s, &mut buf, wake)?;
        write_full(&mut s, &buf)?;
    }
    Ok(())
}

fn open_bus(name: &str, side: &str) -> Result<Bus> {
    Ok(Bus::open(
        &format!("{name}/{side}"),
        &BusConfig {
            prefix: name.to_string(),
            lockstep: false,
            transport: ipc::Transport::Iceoryx2,
        },
    )?)
}

fn iox_ping<const N: usize>(
    name: &str,
    wake: Wake,
    size: usize,
    warmup: u64,
    n: u64,
    gap: Duration,
    h: &mut Histogram<u64>,
) -> Result<()> {
    let bus = open_bus(name, "ping")?;
    let ping = bus.publisher::<[u8; N]>(&PING)?;
    let pong = match wake {
        Wake::Event => bus.subscriber::<[u8; N]>(&PONG)?,
        Wake::Busy => bus.quiet_subscriber::<[u8; N]>(&PONG)?,
    };
    let total = warmup + n;
    let mut echo = spawn_echo(Transport::Iceoryx2, wake, size, name, total)?;
    // Wait until the echo side is connected: it answers a probe (byte 1 set).
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut msg = [0u8; N];
    msg[1] = PROBE;
    'connect: loop {
        ping.send(msg)?;
        let until = Instant::now() + Duration::from_millis(50);
        while Instant::now() < until {
            if pong.try_recv()?.is_some() {
                break 'connect;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if Instant::now() > deadline {
            bail!("the echo process did not connect");
        }
    }
    msg[1] = 0;
    for i in 0..total {
        msg[0] = i as u8;
        if !gap.is_zero() {
            std::thread::sleep(gap);
        }
        let t0 = Instant::now();
        match wake {
            Wake::Event => {
                ping.send(msg)?;
                loop {
                    let m = pong
                        .recv_timeout(Duration::from_secs(5))?
                        .context("no pong")?;
                    if m[1] != PROBE {
                        break;
                    }
                }
            }
            Wake::Busy => {
                ping.send_quietly(msg)?;
                loop {
                    match pong.try_recv()? {
                        Some(m) if m[1] != PROBE => break,
                        _ => std::hint::spin_loop(),
                    }
                }
            }
        }
        if i >= warmup {
            h.saturating_record(t0.elapsed().as_nanos() as u64 / 2);
        }
    }
    echo.wait()?;
    Ok(())
}

fn iox_echo<const N: usize>(name: &str, wake: Wake, count: u64) -> Result<()> {
    let bus = open_bus(name, "echo")?;
    let pong = bus.publisher::<[u8; N]>(&PONG)?;
    let ping = match wake {
        Wake::Event => bus.subscriber::<[u8; N]>(&PING)?,
        Wake::Busy => bus.quiet_subscriber::<[u8; N]>(&PING)?,
    };
    // Answer probes and pings; count the pings.
    let mut seen = 0u64;
    while seen < count {
        let m = match wake {
            Wake::Event => ping
                .recv_timeout(Duration::from_secs(10))?
                .context("no ping")?,
            Wake::Busy => loop {
                if let Some(m) = ping.try_recv()? {
                    break m;
                }
                std::hint::spin_loop();
            },
        };
        match wake {
            Wake::Event => {
                pong.send(m)?;
            }
            Wake::Busy => pong.send_quietly(m)?,
        }
        if m[1] != PROBE {
            seen += 1;
        }
    }
    Ok(())
}
