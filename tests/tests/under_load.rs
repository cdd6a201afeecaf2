//! Issue 40: nothing the chair does for people may starve its chain. The
//! package's configuration (`config/deploy`, its bus set to the simulated
//! plant's) runs the set in real time with the logger recording and the
//! viewer streaming to a stock Rerun client, while a busy process per core
//! loads the machine. Timing goals live in the bench (`chair-bench chain
//! --config config/deploy --load 2`); this test holds what must never
//! happen, however loaded the machine: a service restarted or killed for a
//! missed heartbeat, a recording that drops samples, a stream that stops,
//! a chain that did not run at its real-time priorities. The board test
//! does the same under systemd, its watchdog armed (tools/board/guest-test).

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{bin, live_ticks, pid_of, receive_live, repo_root, summary};

/// Busy processes, one per core, on the normal scheduler; killed when dropped.
struct Busy(Vec<Child>);

impl Busy {
    fn one_per_core() -> Self {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        Self(
            (0..cores)
                .map(|_| {
                    Command::new("sh")
                        .args(["-c", "while :; do :; done"])
                        .spawn()
                        .expect("sh")
                })
                .collect(),
        )
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `/proc/PID/stat`'s policy and real-time priority ("1/80" for SCHED_FIFO 80).
fn policy(pid: i32) -> String {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command's closing parenthesis: state is field 3, so
    // rt_priority (40) and policy (41) are at 37 and 38 from there.
    let rest: Vec<&str> = stat
        .rsplit_once(')')
        .map_or(vec![], |(_, r)| r.split_whitespace().collect());
    match (rest.get(38), rest.get(37)) {
        (Some(p), Some(r)) => format!("{p}/{r}"),
        _ => "gone".into(),
    }
}

#[test]
fn the_installed_configuration_keeps_its_chain_beside_a_busy_process_per_core() {
    let port = 20000 + ((std::process::id() + 4099) % 20000) as u16;
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let log = d.path().join("run.log");
    let busy = Busy::one_per_core();
    let mut run = Command::new(bin("chair"))
        .arg("--config")
        .arg(repo_root().join("config/deploy"))
        .args(["run", "paper-adaptive", "--realtime", "--view"])
        .args(["--set", "can.transport=\"sim\""])
        .args(["--set", &format!("viewer.port={port}")])
        .args(["--set", "scenario.duration_s=10"])
        .arg("--out")
        .arg(&out)
        .env("RUST_LOG", "info")
        .env("PATH", "/usr/bin:/bin")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let prefix = format!("chair-run-{}-adaptive", run.id());
    let deadline = Instant::now() + Duration::from_secs(60);
    let (io, viewer) = loop {
        if let (Some(io), Some(v)) = (
            pid_of(&["chair-io", &prefix]),
            pid_of(&["chair-viewer", &prefix]),
        ) {
            break (io, v);
        }
        assert!(
            Instant::now() < deadline,
            "the set never started:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(500));
    // The package's priorities, as the kernel holds them: the chain at
    // SCHED_FIFO 80; the logger and viewer on the normal scheduler below it
    // (SCHED_IDLE, below everything, starves them here).
    assert_eq!(policy(io), "1/80", "chair-io");
    for s in ["chair-controller", "chair-estimator"] {
        let pid = pid_of(&[s, &prefix]).unwrap_or_else(|| panic!("{s} not running"));
        assert_eq!(policy(pid), "1/80", "{s}");
    }
    assert_eq!(policy(viewer), "0/0", "chair-viewer");
    let logger = pid_of(&["chair-logger", &prefix]).expect("chair-logger running");
    assert_eq!(policy(logger), "0/0", "chair-logger");
    let live = d.path().join("live.rrd");
    let receiver = receive_live(port, &live);
    let status = run.wait().unwrap();
    drop(busy);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(status.success(), "chair run failed:\n{text}");
    let s = summary(&out);
    assert!(
        s.get("restarts").is_none(),
        "a service was restarted: {}",
        s["restarts"]
    );
    for never in ["no heartbeat", "service exited", "fell behind"] {
        assert!(!text.contains(never), "`{never}` under load:\n{text}");
    }
    assert_eq!(
        s["recording_dropped_samples"].as_u64(),
        Some(0),
        "the logger dropped samples"
    );
    let (received, err) = live_ticks(receiver, &live);
    let n: usize = received
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    // 10 s at 25 Hz; the client joins half a second in.
    assert!(n > 150, "only {n} live samples received: {received} {err}");
    // For the record (the bench holds the goals): the chain's deadlines.
    let timing = &s["timing"];
    eprintln!(
        "under load: {} cycles, {} deadlines missed, latency {}",
        timing["cycles"], timing["deadline_misses"], timing["latency_us"]
    );
    assert_eq!(timing["realtime"].as_bool(), Some(true));
    assert!(Path::new(&out.join("recording.rrd")).exists());
}
