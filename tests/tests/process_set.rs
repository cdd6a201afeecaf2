//! The process set end to end: separate processes over iceoryx2 and the
//! simulated CAN bus, started and stopped by `chair run`.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{bin, chair, level_push_scenario, num, repo_root, sim};

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn run(scenario: &str, out: &Path) -> serde_json::Value {
    let o = chair(&["run", scenario, "--out", out.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "chair run {scenario} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// What only a process-set run has: its timing and its recording (and the
/// recording's invariant).
fn without_timing(mut v: serde_json::Value) -> serde_json::Value {
    let o = v.as_object_mut().unwrap();
    o.remove("timing");
    o.remove("recording");
    o.remove("recording_parts");
    o.remove("recording_dropped_samples");
    let recorded = "recording_gaps_outside_logger_downtime";
    if let Some(i) = o.get_mut("invariants").and_then(|i| i.as_object_mut()) {
        i.remove(recorded);
    }
    for m in o
        .get_mut("by_mode")
        .and_then(|m| m.as_object_mut())
        .unwrap()
        .values_mut()
    {
        m["invariants"].as_object_mut().unwrap().remove(recorded);
    }
    v
}

/// The multi-process set is bit-identical to the in-process reference.
#[test]
fn lockstep_run_equals_sim_bit_for_bit() {
    for scenario in ["paper-estimation", "hands-free-hold", "turn-on-slope"] {
        let (a, b) = (tmp(), tmp());
        let s = sim(scenario, a.path(), &[]);
        let r = run(scenario, b.path());
        for mode in s["modes"].as_array().unwrap() {
            let m = mode.as_str().unwrap();
            assert_eq!(
                s["by_mode"][m]["command_stream_sha256"], r["by_mode"][m]["command_stream_sha256"],
                "{scenario}/{m}"
            );
        }
        assert_eq!(
            without_timing(s),
            without_timing(r.clone()),
            "{scenario}: summaries differ"
        );
        let ticks = |d: &Path| std::fs::read(d.join("ticks.csv")).unwrap();
        assert!(
            ticks(a.path()) == ticks(b.path()),
            "{scenario}: ticks.csv differ"
        );
        assert_eq!(num(&r, "timing.deadline_misses"), 0.0);
        assert_eq!(num(&r, "timing.missing_commands"), 0.0);
        assert!(num(&r, "timing.latency_us.p50") > 0.0);
    }
}

/// Every way of waiting in lockstep (polling first, `ipc.lockstep_poll_us`,
/// or the event alone) and the Unix-socket transport give the same run as
/// `chair sim`: how a process sleeps changes when it runs, never what it
/// computes.
#[test]
fn every_wait_strategy_and_transport_run_bit_for_bit() {
    let a = tmp();
    let s = sim("paper-estimation", a.path(), &[]);
    for set in [
        "ipc.lockstep_poll_us=0",
        "ipc.lockstep_poll_us=100",
        "ipc.transport=\"unix\"",
    ] {
        let b = tmp();
        let o = chair(&[
            "run",
            "paper-estimation",
            "--no-record",
            "--set",
            set,
            "--out",
            b.path().to_str().unwrap(),
        ]);
        assert!(
            o.status.success(),
            "{set}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(b.path().join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(
            s["command_stream_sha256"], r["command_stream_sha256"],
            "{set}"
        );
        assert_eq!(num(&r, "timing.missing_commands"), 0.0, "{set}");
        let ticks = |d: &Path| std::fs::read(d.join("ticks.csv")).unwrap();
        assert!(
            ticks(a.path()) == ticks(b.path()),
            "{set}: ticks.csv differ"
        );
    }
}

/// A device that falls silent, answers late or babbles is the estimator's
/// to flag: the command path carries on, and the process set runs exactly
/// as `chair sim` (io once waited out its budget for a missing frame, and
/// the driver braked every cycle the redundant inclinometer was lost).
#[test]
fn device_faults_run_in_the_process_set_exactly_as_in_sim() {
    for (target, kind) in [
        ("incl1", "can-drop"),
        ("encoder-left", "can-delay"),
        ("bus", "can-babble"),
    ] {
        let dir = tmp();
        let scenario = level_push_scenario(
            dir.path(),
            6.0,
            &format!(
                "[set]\n\"supervision.lockstep_budget_ms\" = 30.0\n\n\
                 [[faults]]\nat_s = 2.5\ntarget = \"{target}\"\nkind = \"{kind}\"\n\
                 duration_s = 1.0\nmagnitude = 2.0\n"
            ),
        );
        let scenario = scenario.to_str().unwrap();
        let (a, b) = (dir.path().join("sim"), dir.path().join("run"));
        let s = sim(scenario, &a, &[]);
        let r = run(scenario, &b);
        assert_eq!(
            s["command_stream_sha256"], r["command_stream_sha256"],
            "{target} {kind}"
        );
        let ticks = |d: &Path| std::fs::read(d.join("ticks.csv")).unwrap();
        assert!(ticks(&a) == ticks(&b), "{target} {kind}: ticks.csv differ");
        assert_eq!(num(&r, "timing.missing_commands"), 0.0, "{target} {kind}");
    }
}

/// Answers that come late (here the whole simulated chair, stopped for
/// 100 ms in real time, then answering every SYNC it missed at once) cost
/// the cycles they missed, never the ones after: io drops what is still
/// queued when a cycle begins, so every later sample is of its own tick.
/// Sensor frames carry no tick; taken for a later cycle they made every
/// sample after the stall several periods old.
#[test]
fn after_late_answers_every_sample_is_of_its_own_tick() {
    let d = tmp();
    let mut launcher = Command::new(bin("chair"))
        .args([
            "run",
            "matrix-level-push",
            "--realtime",
            "--no-record",
            "--out",
        ])
        .arg(d.path())
        .arg("--config")
        .arg(repo_root().join("config"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    let deadline = Instant::now() + Duration::from_secs(20);
    let plant = loop {
        if let Some(p) = system_tests::pid_of(&["chair-plant", &prefix]) {
            break p;
        }
        assert!(Instant::now() < deadline, "the plant never started");
        std::thread::sleep(Duration::from_millis(10));
    };
    // Mid-drive (the run starts within a second of the plant).
    std::thread::sleep(Duration::from_millis(3000));
    unsafe { libc::kill(plant, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(100));
    unsafe { libc::kill(plant, libc::SIGCONT) };
    assert!(launcher.wait().unwrap().success());

    // Encoder distance against the chair's true distance, tick by tick: a
    // constant offset (counter quantisation) when every sample is of its own
    // tick, an error of speed times the lag when it is not.
    let text = std::fs::read_to_string(d.path().join("ticks.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(text.as_bytes());
    let h = rows.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (x, l, r, missing) = (
        col("x_m"),
        col("encoder_left_counts"),
        col("encoder_right_counts"),
        col("missing"),
    );
    let per_count = std::f64::consts::TAU * 0.3 / 4096.0;
    let errors: Vec<f64> = rows
        .records()
        .map(|r| r.unwrap())
        .filter(|rec| rec[missing].parse::<u32>().unwrap() == 0)
        .filter_map(|rec| {
            let counts: f64 = rec[l].parse::<f64>().ok()? + rec[r].parse::<f64>().ok()?;
            Some(0.5 * counts * per_count - rec[x].parse::<f64>().ok()?)
        })
        .collect();
    let last = &errors[errors.len() - 100..];
    let worst = last.iter().fold(0f64, |w, e| w.max(e.abs()));
    assert!(
        worst < 0.002,
        "the samples of the last second are off the chair by {worst} m (late frames taken as current)"
    );
}

fn config_args(prefix: &str) -> Vec<String> {
    vec![
        "--config".into(),
        repo_root().join("config").display().to_string(),
        "--scenario".into(),
        "paper-estimation".into(),
        "--prefix".into(),
        prefix.into(),
    ]
}

#[test]
fn a_second_controller_is_refused_by_the_ipc_layer() {
    let prefix = format!("chair-test-second-{}", std::process::id());
    let mut first = Command::new(bin("chair-controller"))
        .args(config_args(&prefix))
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the first one's node is alive.
    let deadline = Instant::now() + Duration::from_secs(10);
    while !ipc::census(false)
        .alive
        .iter()
        .any(|n| n == &format!("{prefix}/controller"))
    {
        assert!(Instant::now() < deadline, "first controller never came up");
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = Command::new(bin("chair-controller"))
        .args(config_args(&prefix))
        .output()
        .unwrap();
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("refused a publisher") && err.contains("command"),
        "{err}"
    );
}

fn spawn_run(scenario: &str, out: &Path) -> Child {
    Command::new(bin("chair"))
        .args(["run", scenario, "--out", out.to_str().unwrap(), "--config"])
        .arg(repo_root().join("config"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Processes whose command line mentions `needle` (our run's prefix).
fn processes_mentioning(needle: &str) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains(needle))
                .unwrap_or(false)
        })
        .collect()
}

fn nodes_with(prefix: &str) -> (usize, usize) {
    let c = ipc::census(false);
    let f = |v: &Vec<String>| v.iter().filter(|n| n.starts_with(prefix)).count();
    (f(&c.alive), f(&c.dead))
}

fn wait_for_nodes(prefix: &str, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while nodes_with(prefix).0 < n {
        assert!(Instant::now() < deadline, "the run never came up");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn sigint_stops_the_run_and_leaves_nothing_behind() {
    let d = tmp();
    let mut launcher = spawn_run("uphill-effort", d.path());
    let prefix = format!("chair-run-{}-", launcher.id());
    wait_for_nodes(&prefix, 5);
    std::thread::sleep(Duration::from_millis(300));
    unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
    let status = launcher.wait().unwrap();
    assert!(
        !status.success(),
        "an interrupted run must not report success"
    );
    assert!(
        processes_mentioning(&prefix).is_empty(),
        "children survived"
    );
    assert_eq!(nodes_with(&prefix), (0, 0), "iceoryx2 nodes left behind");
    assert!(
        !d.path().join("summary.json").exists(),
        "no summary for an interrupted run"
    );
}

#[test]
fn after_a_sigkill_of_the_launcher_a_new_run_cleans_up_and_succeeds() {
    let d = tmp();
    let mut launcher = spawn_run("uphill-effort", d.path());
    let prefix = format!("chair-run-{}-", launcher.id());
    wait_for_nodes(&prefix, 5);
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    // The children die with the launcher (PR_SET_PDEATHSIG).
    let deadline = Instant::now() + Duration::from_secs(5);
    while !processes_mentioning(&prefix).is_empty() {
        assert!(Instant::now() < deadline, "children survived the launcher");
        std::thread::sleep(Duration::from_millis(20));
    }
    let e = tmp();
    let s = run("paper-estimation", e.path());
    assert_eq!(num(&s, "ticks"), 1500.0);
    assert_eq!(
        nodes_with(&prefix),
        (0, 0),
        "the dead run's nodes were not cleaned"
    );
}

#[test]
fn a_malformed_can_frame_is_counted_and_does_not_disturb_the_run() {
    let (a, b) = (tmp(), tmp());
    let reference = sim("hands-free-hold", a.path(), &[]);
    let mut launcher = spawn_run("hands-free-hold", b.path());
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    wait_for_nodes(&prefix, 5);
    // Another device on the bus sends garbage towards io.
    let injector = ipc::Bus::open(
        "test-injector",
        &ipc::BusConfig {
            prefix: prefix.clone(),
            lockstep: true,
            transport: ipc::Transport::default(),
        },
    )
    .unwrap();
    let up = injector
        .publisher::<msgs::CanFrame>(&ipc::topics::CAN_UP)
        .unwrap();
    let mut wrong_dlc = msgs::CanFrame::new(0x181, &[1, 2, 3]);
    wrong_dlc.dlc = 3;
    // io's node exists a moment before its CAN subscriber: retry until io gets each frame.
    let deadline = Instant::now() + Duration::from_secs(10);
    for f in [msgs::CanFrame::new(0x7FF, &[0; 8]), wrong_dlc] {
        while up.send(f).unwrap() == 0 {
            assert!(Instant::now() < deadline, "io never listened on can/up");
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    // The injector stays on the bus until the run is over (its samples live in its memory).
    assert!(launcher.wait().unwrap().success());
    drop(up);
    drop(injector);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(num(&r, "timing.can_errors"), 2.0);
    assert_eq!(
        reference["command_stream_sha256"],
        r["command_stream_sha256"]
    );
}

#[test]
fn a_short_real_time_run_reports_its_timing() {
    let d = tmp();
    let o = chair(&[
        "run",
        "paper-estimation",
        "--realtime",
        "--out",
        d.path().to_str().unwrap(),
        "--set",
        "scenario.duration_s=2.0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["timing"]["realtime"], true);
    assert_eq!(num(&s, "ticks"), 200.0);
    for p in ["p50", "p99", "p999", "max"] {
        assert!(num(&s, &format!("timing.latency_us.{p}")) > 0.0);
    }
    // Real time runs at about 1x: 2 s of simulated time take about 2 s.
    let speedup = num(&s, "timing.speedup");
    assert!((0.3..1.5).contains(&speedup), "speed-up {speedup}");
}

/// The stock iceoryx2 CLI (installed by tools/test) sees our services and
/// nodes as an outside tool would.
#[test]
fn the_stock_iox2_cli_lists_our_services_and_nodes() {
    let iox2 = repo_root().join("target/tools/bin/iox2");
    assert!(
        iox2.exists(),
        "{} missing: tools/test installs iceoryx2-cli 0.10.0 there",
        iox2.display()
    );
    let path = format!(
        "{}:{}",
        iox2.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let d = tmp();
    let mut launcher = spawn_run("uphill-effort", d.path());
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    wait_for_nodes(&prefix, 5);
    let cli = |args: &[&str]| {
        let o = Command::new(&iox2)
            .args(args)
            .env("PATH", &path)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "iox2 {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let services = cli(&["service", "--format", "JSON", "list"]);
    let nodes = cli(&["node", "--format", "JSON", "list"]);
    unsafe { libc::kill(launcher.id() as i32, libc::SIGTERM) };
    launcher.wait().unwrap();
    for topic in [
        "sensors", "estimate", "command", "control", "truth", "health", "can/down", "can/up",
    ] {
        let name = format!("\"{prefix}/{topic}\"");
        assert!(
            services.contains(&name),
            "iox2 does not list {name}:\n{services}"
        );
    }
    for node in ["chair", "io", "estimator", "controller", "plant"] {
        let name = format!("\"{prefix}/{node}\"");
        assert!(
            nodes.contains(&name),
            "iox2 does not list node {name}:\n{nodes}"
        );
    }
}

/// `chair run --external-devices` starts no plant: on a bus without the
/// chair's devices io's boot refuses to run, naming every device it did not
/// hear (a real chair with its cable unplugged), and the run fails.
#[test]
fn external_devices_missing_from_the_bus_are_each_named_and_the_run_fails() {
    let d = tmp();
    let o = chair(&[
        "run",
        "paper-estimation",
        "--external-devices",
        "--no-record",
        "--set",
        "scenario.duration_s=1.0",
        "--set",
        "supervision.io.restart=\"never\"",
        "--out",
        d.path().to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "a run without devices succeeded:\n{err}"
    );
    assert!(
        err.contains("CANopen boot: 7 of 7 device(s) did not boot"),
        "{err}"
    );
    for device in ["drive_left (node 1)", "incl2 (node 18)", "brake (node 49)"] {
        assert!(
            err.contains(&format!("{device}: no boot-up message within 5.0 s")),
            "{device} not named:\n{err}"
        );
    }
    assert!(!d.path().join("summary.json").exists());
}
