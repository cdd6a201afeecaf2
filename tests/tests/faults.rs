//! Fail safe, end to end: process faults on the running set, the invariants
//! of every run, and the fault matrix.

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{bin, chair, level_push_scenario, num, pid_of, repo_root};

fn run(args: &[&str], out: &Path) -> Value {
    let mut a = vec!["run"];
    a.extend_from_slice(args);
    a.extend(["--out", out.to_str().unwrap()]);
    let o = chair(&a);
    assert!(
        o.status.success(),
        "chair {a:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn assert_all_held(s: &Value) {
    let inv = s["invariants"].as_object().expect("summary has invariants");
    assert!(inv.len() >= 5, "{inv:?}");
    for (name, i) in inv {
        assert_eq!(i["held"], true, "invariant {name} broke: {i}");
    }
}

/// Killing the controller while the chair stands hands-free on the 4 degree
/// slope leaves it within 3 cm of where it stood; the controller is restarted.
#[test]
fn a_killed_controller_leaves_the_chair_standing_on_the_slope() {
    let d = tempfile::tempdir().unwrap();
    let s = run(&["fault-controller-kill-hold", "--no-record"], d.path());
    assert_all_held(&s);
    let restarts = s["restarts"]
        .as_array()
        .expect("the controller was restarted");
    assert_eq!(restarts.len(), 1);
    assert_eq!(restarts[0]["service"], "controller");
    assert!(restarts[0]["ready_tick"].is_u64(), "{restarts:?}");
    assert!(num(&s, "invariants.rollback_on_slope.worst") < 0.03);
    // Where the chair stood when the controller died, and at the end.
    let ticks = std::fs::read_to_string(d.path().join("ticks.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(ticks.as_bytes());
    let header = rows.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (tick, x) = (col("tick"), col("x_m"));
    let down = restarts[0]["down_tick"].as_u64().unwrap();
    let xs: Vec<(u64, f64)> = rows
        .records()
        .map(|r| {
            let r = r.unwrap();
            (r[tick].parse().unwrap(), r[x].parse().unwrap())
        })
        .collect();
    let stood = xs.iter().find(|(t, _)| *t == down).unwrap().1;
    let worst = xs
        .iter()
        .filter(|(t, _)| *t >= down)
        .map(|(_, x)| (x - stood).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.03, "moved {worst} m after the kill");
}

/// Killing the estimator while the user pushes uphill never produces torque
/// beyond the limit, and assist resumes within 0.5 s of the restart.
#[test]
fn a_killed_estimator_while_pushing_uphill_never_spikes_and_assist_resumes() {
    let d = tempfile::tempdir().unwrap();
    let s = run(&["fault-estimator-kill-uphill", "--no-record"], d.path());
    assert_all_held(&s);
    assert!(
        num(&s, "invariants.motor_torque_within_limit.worst")
            <= num(&s, "invariants.motor_torque_within_limit.bound")
    );
    assert!(num(&s, "invariants.assist_resumes_after_restart.worst") <= 0.5);
    let restarts = s["restarts"].as_array().unwrap();
    assert_eq!(restarts[0]["service"], "estimator");
    // Killed at its tick (4.0 s: io stops there until the supervisor has
    // carried the fault out), however fast the lockstep run went.
    let down = restarts[0]["down_tick"].as_u64().unwrap();
    assert!((400..=405).contains(&down), "killed at tick {down}");
    // The safe stop was entered (and left): the outage was real.
    assert!(num(&s, "safety.safe_state_entries") >= 1.0);
}

/// A killed io (the clock master) is restarted where wall time has got to;
/// the run's timing covers the cycles of both instances (the killed one
/// never wrote its report) and the restarted one's report is its own file.
#[test]
fn a_killed_io_is_restarted_and_the_timing_covers_both_instances() {
    let d = tempfile::tempdir().unwrap();
    let scenario = level_push_scenario(
        d.path(),
        6.0,
        "[set]\n\"supervision.lockstep_budget_ms\" = 30.0\n\n\
         [[faults]]\nat_s = 3.0\ntarget = \"io\"\nkind = \"kill\"\n",
    );
    let out = d.path().join("out");
    let s = run(&[scenario.to_str().unwrap(), "--no-record"], &out);
    assert_all_held(&s);
    assert_eq!(s["restarts"][0]["service"], "io", "{}", s["restarts"]);
    assert!(
        !out.join("io-adaptive.json").exists(),
        "a killed io wrote a report"
    );
    assert!(out.join("io-adaptive.1.json").exists());
    // 600 ticks, less the few skipped while no io ran; the restarted io
    // alone ran fewer than half of them.
    let cycles = num(&s, "timing.cycles");
    assert!(cycles > 500.0 && cycles <= 600.0, "{cycles} cycles");
}

/// `chair fault` is refused unless fault injection is enabled, and when it is,
/// it kills a service of the running set, which the supervisor restarts.
#[test]
fn chair_fault_injects_only_when_enabled() {
    let o = chair(&["fault", "controller", "kill", "--prefix", "nobody"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("fault injection is disabled"), "{err}");
    let o = chair(&[
        "fault",
        "controller",
        "explode",
        "--set",
        "faults.enabled=true",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unknown kind") && err.contains("stall"),
        "{err}"
    );

    let d = tempfile::tempdir().unwrap();
    let launcher = launch_hands_off(
        d.path(),
        &[],
        &[
            "faults.enabled=true",
            "scenario.duration_s=60",
            "supervision.lockstep_budget_ms=30",
        ],
    );
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    let deadline = Instant::now() + Duration::from_secs(20);
    let injected = loop {
        let o = chair(&[
            "fault",
            "controller",
            "kill",
            "--prefix",
            &prefix,
            "--set",
            "faults.enabled=true",
        ]);
        if o.status.success() {
            break true;
        }
        if Instant::now() > deadline {
            break false;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let out = launcher.wait_with_output().unwrap();
    assert!(injected, "the fault was never accepted");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("summary.json")).unwrap())
            .unwrap();
    assert_all_held(&s);
    assert_eq!(
        s["restarts"][0]["service"], "controller",
        "{}",
        s["restarts"]
    );
}

/// A redundant inclinometer lost for good while the user pushes down 6
/// degrees for more than the speed limit, then lets go: degraded assist keeps
/// the full torque limit for braking (with it halved the chair reached
/// 1.87 m/s) and brings the hands-off chair to rest and holds it (it rolled
/// on at 0.7 m/s before). Run through the process set, as on the chair.
#[test]
fn a_lost_inclinometer_downhill_keeps_the_speed_limit_and_the_hold() {
    let d = tempfile::tempdir().unwrap();
    let s = run(&["fault-incl-lost-downhill"], d.path());
    assert_all_held(&s);
    let speed = num(&s, "safety.max_speed_mps");
    assert!(speed <= 6.0 / 3.6, "{speed} m/s");
    let end = num(&s, "handsfree.final_speed_mps");
    assert!(end < 0.005, "still rolling at {end} m/s");
}

/// Every applicable fault on every base scenario at two seeded times: zero
/// broken invariants over more than 100 runs.
#[test]
fn the_fault_matrix_holds_every_invariant() {
    let d = tempfile::tempdir().unwrap();
    let o = chair(&[
        "fault-matrix",
        "--times",
        "2",
        "--out",
        d.path().to_str().unwrap(),
    ]);
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{table}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("matrix.json")).unwrap())
            .unwrap();
    assert_eq!(m["all_held"], true);
    assert!(m["runs"].as_u64().unwrap() >= 100, "{}", m["runs"]);
    // Every run's recording has the recording invariant (the logger ran).
    let rows = m["rows"].as_object().unwrap();
    assert!(rows.len() >= 20);
    for (fault, r) in rows {
        assert!(
            r["worst"]
                .get("recording_gaps_outside_logger_downtime")
                .is_some(),
            "{fault}"
        );
    }
}

/// A service that hangs (stopped from outside, not by a scheduled fault) goes
/// silent on `health`; in real time the supervisor kills it after
/// `heartbeat_timeout_s` and restarts it, and the run holds every invariant.
#[test]
fn a_hung_controller_is_found_by_its_heartbeat_and_restarted() {
    // Heartbeats come once a second; 2.5 s leaves 1.5 s for a loaded machine.
    let s = realtime_hands_off_with_a_stop(
        &[
            "scenario.duration_s=9",
            "supervision.heartbeat_timeout_s=2.5",
        ],
        "chair-controller",
        Duration::from_millis(1500),
        None,
    );
    assert_all_held(&s);
    assert_eq!(
        s["restarts"][0]["service"], "controller",
        "{}",
        s["restarts"]
    );
}

/// `chair run matrix-slope-hands-off` (with `flags`, no recording, each of
/// `sets`) into `out`, started: its stdout dropped, its log at warn.
fn launch_hands_off(out: &std::path::Path, flags: &[&str], sets: &[&str]) -> std::process::Child {
    let mut cmd = Command::new(bin("chair"));
    cmd.args(["run", "matrix-slope-hands-off"])
        .args(flags)
        .args(["--no-record", "--out"])
        .arg(out);
    for set in sets {
        cmd.args(["--set", set]);
    }
    cmd.arg("--config")
        .arg(repo_root().join("config"))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// `chair run matrix-slope-hands-off --realtime` with `sets`; the process
/// named `service` is stopped (SIGSTOP) `after` its start, and continued
/// `stopped_for` later (never, with None). Returns the run's summary.
fn realtime_hands_off_with_a_stop(
    sets: &[&str],
    service: &str,
    after: Duration,
    stopped_for: Option<Duration>,
) -> Value {
    let d = tempfile::tempdir().unwrap();
    let mut launcher = launch_hands_off(d.path(), &["--realtime"], sets);
    let prefix = format!("chair-run-{}-adaptive", launcher.id());
    let deadline = Instant::now() + Duration::from_secs(20);
    let pid = loop {
        if let Some(pid) = pid_of(&[service, &prefix]) {
            break pid;
        }
        assert!(Instant::now() < deadline, "no {service}");
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(after);
    // SAFETY: stopping (and continuing) a process of our own test run.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    if let Some(stopped) = stopped_for {
        std::thread::sleep(stopped);
        unsafe { libc::kill(pid, libc::SIGCONT) };
    }
    assert!(launcher.wait().unwrap().success());
    serde_json::from_str(&std::fs::read_to_string(d.path().join("summary.json")).unwrap()).unwrap()
}

/// The controller is woken by the estimate alone: a stalled estimator wakes
/// nobody, and the controller must still answer io every cycle, by its
/// deadline on the SYNC schedule (real time: half a period after the SYNC),
/// with the last estimate and then the safe stop. Stalled for 1 s (100
/// cycles, shorter than the heartbeat timeout, so nobody restarts it): io
/// must get a command in most cycles (a controller woken only by the
/// estimate gives it none in the whole stall); the misses allowed are a
/// loaded machine's, in real time.
#[test]
fn a_stalled_estimator_in_real_time_still_gets_io_a_command_every_cycle() {
    for wait in ["event", "time-triggered"] {
        stalled_estimator_in_real_time(wait);
    }
}

fn stalled_estimator_in_real_time(wait: &str) {
    let s = realtime_hands_off_with_a_stop(
        &["scenario.duration_s=5", &format!("ipc.wait=\"{wait}\"")],
        "chair-estimator",
        Duration::from_millis(2000),
        Some(Duration::from_millis(1000)),
    );
    assert_all_held(&s);
    assert_eq!(
        s["restarts"].as_array().map_or(0, Vec::len),
        0,
        "{wait}: {}",
        s["restarts"]
    );
    // The stall was seen: the estimate aged into the safe stop.
    assert!(
        num(&s, "safety.safe_state_entries") >= 1.0,
        "{wait}: {}",
        s["safety"]
    );
    let missing = num(&s, "timing.missing_commands");
    assert!(
        missing < 50.0,
        "{wait}: io missed {missing} commands, the stall was 100 cycles: {}",
        s["timing"]
    );
}
