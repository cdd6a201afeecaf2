//! Recordings: the logger's `.rrd` read back with the stock Python rerun-sdk
//! 0.36.3 (installed by tools/test into .venv) equals `ticks.csv` tick by tick,
//! and survives a SIGKILL of the logger itself.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{
    bin, chair, level_push_scenario, live_ticks, pid_of, python, receive_live, repo_root, sim,
    slope_ticks, summary,
};

/// `chair run ARGS --out OUT` in the background, quiet, with the repository's config.
fn spawn_run(args: &[&str], out: &Path) -> std::process::Child {
    Command::new(bin("chair"))
        .arg("run")
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--config")
        .arg(repo_root().join("config"))
        .env("RUST_LOG", "warn")
        .env("PATH", "/usr/bin:/bin")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn check(rrd: &Path, ticks: &Path, prefix: bool) -> String {
    let mut cmd = Command::new(python());
    cmd.arg(repo_root().join("tests/python/check_recording.py"));
    if prefix {
        cmd.arg("--prefix");
    }
    let o = cmd.arg(rrd).arg(ticks).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "recording {} does not match {}:\n{out}\n{}",
        rrd.display(),
        ticks.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// `hands-free-hold` on the process set, recorded, into a fresh folder.
fn recorded_hands_free_hold() -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    let o = chair(&[
        "run",
        "hands-free-hold",
        "--out",
        d.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    d
}

#[test]
fn the_recording_read_back_with_rerun_sdk_equals_ticks_csv() {
    let d = recorded_hands_free_hold();
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["recording"], "recording.rrd");
    let out = check(
        &d.path().join("recording.rrd"),
        &d.path().join("ticks.csv"),
        false,
    );
    assert!(
        out.contains("ok /slope/estimate") && out.contains("ok /params/M"),
        "{out}"
    );
    for mode in ["proportional", "none"] {
        check(
            &d.path().join(format!("recording-{mode}.rrd")),
            &d.path().join(format!("ticks-{mode}.csv")),
            false,
        );
    }
}

#[test]
fn a_sigkill_of_the_logger_leaves_a_readable_recording_up_to_the_kill() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let one_mode = ["--set", "scenario.modes=[\"adaptive\"]"];
    sim("uphill-effort", a.path(), &one_mode);
    let mut launcher = spawn_run(&["uphill-effort", "--set", one_mode[1]], b.path());
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    let deadline = Instant::now() + Duration::from_secs(20);
    let logger = loop {
        if let Some(pid) = pid_of(&["chair-logger", &prefix]) {
            break pid;
        }
        assert!(Instant::now() < deadline, "the logger never started");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Let it record for a while, then kill it without warning.
    std::thread::sleep(Duration::from_millis(1500));
    unsafe { libc::kill(logger, libc::SIGKILL) };
    // The logger is not on the control path: the run carries on and says so.
    assert!(
        launcher.wait().unwrap().success(),
        "the run must carry on without its logger"
    );
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let (s, reference) = (read(b.path()), read(a.path()));
    assert_eq!(
        s["command_stream_sha256"],
        reference["command_stream_sha256"]
    );
    let lost = s["recording_incomplete_from_tick"]
        .as_i64()
        .expect("the summary must say the recording is incomplete");
    let out = check(
        &b.path().join("recording.rrd"),
        &a.path().join("ticks.csv"),
        true,
    );
    let last: i64 = out
        .lines()
        .filter_map(|l| {
            l.strip_prefix("last tick ")?
                .split(' ')
                .next()?
                .parse()
                .ok()
        })
        .min()
        .unwrap();
    assert!(last > 100, "only {last} ticks survived the kill:\n{out}");
    // The summary's tick is where the logger's progress file says every
    // topic had reached at its last flush. Rerun's file sink writes in the
    // background, so the file killed with its logger ends within the flush
    // bound of it, either side (measured: 170 ticks beyond it under load,
    // 78 short of it; 100 ms of wall time is up to ~1000 ticks in lockstep).
    assert!(
        (lost - last).abs() < 1000,
        "lost at {lost}, recorded up to {last}: more than the flush bound"
    );
}

/// Live telemetry: `chair run --view` serves the samples over gRPC on the
/// configured port, decimated to viewer.rate_hz, with the blueprint; the stock
/// `rerun` CLI receives the stream into a file, which reads back.
#[test]
fn the_viewer_serves_decimated_live_telemetry_with_its_blueprint() {
    let port = 20000 + (std::process::id() % 20000) as u16;
    let d = tempfile::tempdir().unwrap();
    let mut launcher = spawn_run(
        &[
            "paper-adaptive",
            "--view",
            "--set",
            &format!("viewer.port={port}"),
        ],
        &d.path().join("run"),
    );
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    let deadline = Instant::now() + Duration::from_secs(30);
    while pid_of(&["chair-viewer", &prefix]).is_none() {
        assert!(Instant::now() < deadline, "the viewer never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    let live = d.path().join("live.rrd");
    let receiver = receive_live(port, &live);
    assert!(launcher.wait().unwrap().success());
    let (out, err) = live_ticks(receiver, &live);
    let mut it = out.split_whitespace();
    let n: usize = it.next().and_then(|v| v.parse().ok()).unwrap_or(0);
    assert!(n > 50, "only {n} live samples received: {out} {err}");
    assert_eq!(
        it.next(),
        Some("True"),
        "not decimated to every 4th tick (100 Hz -> 25 Hz)"
    );
    assert_eq!(it.next(), Some("1"), "no blueprint in the live stream");
}

/// A viewer killed mid-drive is restarted by its policy, serves again on its
/// port (a client connecting after the restart receives the drive from
/// then on) and the control path never notices.
#[test]
fn a_killed_viewer_is_restarted_and_serves_again() {
    let port = 20000 + ((std::process::id() + 7919) % 20000) as u16;
    let d = tempfile::tempdir().unwrap();
    let scenario = level_push_scenario(
        d.path(),
        12.0,
        "[[faults]]\nat_s = 1.0\ntarget = \"viewer\"\nkind = \"kill\"\n",
    );
    let mut launcher = spawn_run(
        &[
            scenario.to_str().unwrap(),
            "--realtime",
            "--view",
            "--no-record",
            "--set",
            &format!("viewer.port={port}"),
        ],
        &d.path().join("run"),
    );
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    let wait_for = |what: &str, pred: &dyn Fn(Option<i32>) -> bool| {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let pid = pid_of(&["chair-viewer", &prefix]);
            if pred(pid) {
                return pid.unwrap();
            }
            assert!(Instant::now() < deadline, "{what}");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let first = wait_for("the viewer never started", &|p| p.is_some());
    let second = wait_for("the viewer was never restarted", &|p| {
        p.is_some_and(|p| p != first)
    });
    assert_ne!(first, second);
    // The stock CLI takes seconds to start on a busy machine: the drive goes
    // on for ten more.
    std::thread::sleep(Duration::from_millis(500));
    let live = d.path().join("live.rrd");
    let receiver = receive_live(port, &live);
    assert!(launcher.wait().unwrap().success());
    let (out, err) = live_ticks(receiver, &live);
    let v: Vec<i64> = out
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    // N, blueprints, first and last tick (the boolean is skipped).
    assert_eq!(v.len(), 4, "{out} {err}");
    let (n, first_tick, last_tick) = (v[0], v[2], v[3]);
    assert!(n > 20, "only {n} samples after the restart: {out} {err}");
    assert!(first_tick >= 100, "samples from before the kill: {out}");
    assert!(last_tick > 1000, "the stream stopped early: {out}");
    let s = summary(&d.path().join("run"));
    assert_eq!(s["restarts"][0]["service"], "viewer", "{}", s["restarts"]);
    for (name, i) in s["invariants"].as_object().unwrap() {
        assert_eq!(i["held"], true, "invariant {name} broke: {i}");
    }
}

/// A logger that falls behind in real time loses samples, never anyone's
/// time: stopped for 1.5 s at 1 kHz (half again its 1024-sample buffers),
/// it comes back, reports what it never saw in the summary, and the control
/// loop missed no command meanwhile.
#[test]
fn a_logger_behind_in_real_time_reports_dropped_samples_and_blocks_nobody() {
    let d = tempfile::tempdir().unwrap();
    let scenario = level_push_scenario(
        d.path(),
        4.0,
        "[[faults]]\nat_s = 1.0\ntarget = \"logger\"\nkind = \"stall\"\nduration_s = 1.5\n",
    );
    let o = chair(&[
        "run",
        scenario.to_str().unwrap(),
        "--realtime",
        "--set",
        "rate_hz=1000",
        "--out",
        d.path().join("run").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&d.path().join("run"));
    let dropped = s["recording_dropped_samples"].as_u64().unwrap();
    // Five topics at 1 kHz for 1.5 s, less what 1024-sample buffers keep
    // (about 2400 here; fewer when a loaded machine skips ticks). The stall
    // and the second between a service's beats stay below the heartbeat
    // timeout (3 s), after which the supervisor kills the logger as hung:
    // a 2 s stall was killed in one run of three.
    assert!(dropped > 1000, "dropped {dropped}");
    // A logger that held its publishers back would cost the whole stall,
    // 1500 commands; a busy machine costs a few percent (5 here, idle).
    let missing = s["timing"]["missing_commands"].as_u64().unwrap();
    assert!(missing < 750, "{missing} of 4000 commands missing");
    // The recording still reads back, beginning to end.
    let (out, err) = slope_ticks(&d.path().join("run/recording.rrd"));
    // COUNT, FIRST, LAST (the boolean is skipped, the blueprint count too).
    let v: Vec<i64> = out
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    assert_eq!(v.len(), 4, "{out} {err}");
    let (count, first, last) = (v[0], v[2], v[3]);
    assert!(first < 100 && last > 3900, "{out}");
    // The stall's 1500 samples of the topic overflow its 1024-sample buffer
    // by 476 (492 were missing in one CI run): at least 400 must be gone.
    assert!(
        count <= 4000 - 400,
        "{out}: the stall's samples cannot all be there"
    );
}

/// On the chair the logger rotates its recordings by size and keeps a bounded
/// number: here a second logger joins a run with a 0.1 MiB limit and keeps 2.
#[test]
fn recordings_rotate_by_size_and_the_oldest_are_deleted() {
    let (d, rot) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let mut launcher = spawn_run(&["paper-adaptive"], d.path());
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    let deadline = Instant::now() + Duration::from_secs(20);
    while pid_of(&["chair-plant", &prefix]).is_none() {
        assert!(Instant::now() < deadline, "the run never started");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut logger = Command::new(bin("chair-logger"))
        .args(["--config"])
        .arg(repo_root().join("config"))
        .args(["--prefix", &prefix, "--rotate-dir"])
        .arg(rot.path())
        .args([
            "--set",
            "recording.max_file_mib=0.1",
            "--set",
            "recording.keep_files=2",
        ])
        .args(["--flush-ms", "20"])
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    assert!(launcher.wait().unwrap().success());
    unsafe { libc::kill(logger.id() as i32, libc::SIGTERM) };
    assert!(logger.wait().unwrap().success());
    let mut files: Vec<String> = std::fs::read_dir(rot.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().into_string().unwrap())
        .collect();
    files.sort();
    let rrd: Vec<&String> = files.iter().filter(|f| f.ends_with(".rrd")).collect();
    assert_eq!(rrd.len(), 2, "keep_files = 2: {files:?}");
    assert!(rrd.iter().all(|f| f.starts_with("drive-")));
    assert!(
        !rrd[0].ends_with("-00000.rrd"),
        "the first file should have been rotated away: {files:?}"
    );
    // Each recording has its drive log beside it, deleted with it, and a
    // rotated one replays on its own (its ticks do not start at 0).
    let drives: Vec<String> = rrd.iter().map(|f| f.replace(".rrd", ".drive")).collect();
    assert_eq!(files.len(), 4, "{files:?}");
    assert!(drives.iter().all(|d| files.contains(d)), "{files:?}");
    let out = d.path().join("replay");
    let o = chair(&[
        "replay",
        // The older of the two: whole (the newest may have just begun).
        rot.path().join(&drives[0]).to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("replay.json")).unwrap()).unwrap();
    assert_eq!(r["how_recorded"], "hardware", "{r}");
    assert!(r["ticks_replayed"].as_u64().unwrap() > 0, "{r}");
    assert!(r["first_tick"].as_u64().unwrap() > 0, "{r}");
}

/// The stock viewer renders a recording headless on our blueprint, and the
/// picture has plots in it (tools/screenshot; Mesa's software Vulkan).
#[test]
fn the_stock_viewer_renders_a_recording_on_our_blueprint() {
    let d = recorded_hands_free_hold();
    let shot = d.path().join("shot.png");
    let o = Command::new(repo_root().join("tools/screenshot"))
        .arg(d.path().join("recording.rrd"))
        .arg(&shot)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "the headless viewer failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let o = Command::new(python())
        .arg(repo_root().join("tests/python/not_blank.py"))
        .arg(&shot)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "the screenshot looks blank: {}",
        String::from_utf8_lossy(&o.stdout)
    );
}
