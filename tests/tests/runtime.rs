//! The chair's runtime as systemd and a field engineer see it: every
//! service's own log lines (start, ready, a fault's handling, stop) at the
//! configured level, journald's priorities, and `chair-supervisor`'s
//! readiness and watchdog notifications on a fake `NOTIFY_SOCKET`.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{bin, level_push_scenario, pid_of, repo_root};

/// `chair run SCENARIO` with the services' log as a chair would have it:
/// no RUST_LOG (chair.toml's `logging.level` rules), `env` added. Returns stderr.
fn run_logged(scenario: &Path, out: &Path, set: &[&str], env: &[(&str, &str)]) -> String {
    let mut cmd = Command::new(bin("chair"));
    cmd.arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .arg("--no-record")
        .arg("--config")
        .arg(repo_root().join("config"))
        .env_remove("RUST_LOG");
    for s in set {
        cmd.args(["--set", s]);
    }
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd.output().expect("run chair");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "chair run failed:\n{err}");
    err
}

const SERVICES: [&str; 4] = ["io", "estimator", "controller", "plant"];

/// Lines of process `chair-NAME` (or the launcher, `chair`).
fn lines_of<'a>(log: &'a str, process: &str) -> Vec<&'a str> {
    let tag = format!(" {process}: ");
    log.lines().filter(|l| l.contains(&tag)).collect()
}

fn assert_has(log: &str, process: &str, needle: &str) {
    assert!(
        lines_of(log, process).iter().any(|l| l.contains(needle)),
        "no line of {process} with {needle:?} in:\n{log}"
    );
}

/// A controller killed and an inclinometer cut: every service says it
/// started, was ready and stopped, and each one that handles the faults says
/// so, under journald's priorities; at debug level, more.
#[test]
fn every_service_logs_its_start_ready_the_faults_handling_and_its_stop() {
    let d = tempfile::tempdir().unwrap();
    let scenario = level_push_scenario(
        d.path(),
        4.0,
        r#"
[set]
"supervision.lockstep_budget_ms" = 300.0

[[faults]]
at_s = 1.5
target = "controller"
kind = "kill"

[[faults]]
at_s = 2.5
target = "incl1"
kind = "incl-disconnect"
duration_s = 0.5
"#,
    );
    let log = run_logged(
        &scenario,
        &d.path().join("out"),
        &["logging.level=\"debug\""],
        &[("JOURNAL_STREAM", "8:12345")],
    );
    for s in SERVICES {
        let p = format!("chair-{s}");
        assert_has(&log, &p, "starting");
        assert_has(&log, &p, "ready: ");
        assert_has(&log, &p, "stopped");
        // debug: each service also says where its configuration came from.
        assert_has(&log, &p, "configuration loaded");
        for l in lines_of(&log, &p) {
            // journald: a priority, no timestamp of our own.
            assert!(l.starts_with(['<']) && l.as_bytes()[2] == b'>', "{l}");
        }
    }
    assert!(
        lines_of(&log, "chair-io")
            .iter()
            .any(|l| l.starts_with("<6> INFO chair-io: ready: SYNC at 100 Hz")),
        "{log}"
    );
    // io booted its CANopen devices before its first cycle, each by name.
    assert_has(&log, "chair-io", "CANopen bus booted devices=7");
    for device in [
        "drive_left",
        "drive_right",
        "incl1",
        "incl2",
        "torque_left",
        "torque_right",
        "brake",
    ] {
        assert_has(&log, "chair-io", &format!("device booted device={device}"));
    }
    // The kill: the supervisor sees it and restarts the controller, which
    // starts again from the last estimates; io covers the gap and says so.
    assert_has(&log, "chair", "service exited service=\"controller\"");
    assert_has(&log, "chair", "restarting service=\"controller\"");
    assert_has(
        &log,
        "chair",
        "restarted service ready service=\"controller\"",
    );
    assert_eq!(
        lines_of(&log, "chair-controller")
            .iter()
            .filter(|l| l.contains(": starting"))
            .count(),
        2
    );
    assert_has(
        &log,
        "chair-controller",
        "resuming from the last published parameter estimates",
    );
    assert_has(
        &log,
        "chair-io",
        "<4> WARN chair-io: no command from the controller in time",
    );
    assert_has(&log, "chair-io", "the controller's commands are back");
    // The cut cable: frames missing at io, the estimator falls back to the
    // other inclinometer, the controller degrades, and each clears.
    assert_has(&log, "chair-io", "sensor frames missing");
    assert_has(&log, "chair-io", "sensor frames complete again");
    assert_has(
        &log,
        "chair-estimator",
        "estimate flagged tick=250 flag=\"INCL_LOST\"",
    );
    assert_has(&log, "chair-estimator", "estimate flag cleared");
    assert_has(
        &log,
        "chair-controller",
        "safety state changed tick=250 state=\"degraded\"",
    );
}

/// At the shipped level (info), off a terminal and outside journald: plain
/// timestamped lines without colour, no debug, and nothing per tick.
#[test]
fn at_info_the_log_is_plain_text_and_says_nothing_per_tick() {
    let d = tempfile::tempdir().unwrap();
    let scenario = level_push_scenario(d.path(), 6.0, "");
    let log = run_logged(&scenario, &d.path().join("out"), &[], &[]);
    assert!(!log.contains('\x1b'), "colour codes off a terminal:\n{log}");
    assert!(!log.contains("DEBUG"), "{log}");
    for s in SERVICES {
        let p = format!("chair-{s}");
        assert_has(&log, &p, "ready: ");
        let lines = lines_of(&log, &p);
        // 600 ticks: a handful of lines each, none per tick.
        assert!(
            lines.len() <= 12,
            "{p}: {} lines:\n{}",
            lines.len(),
            lines.join("\n")
        );
        for l in lines {
            let stamp = l.split(' ').next().unwrap();
            assert!(stamp.contains('T') && stamp.ends_with('Z'), "{l}");
        }
    }
}

/// The notifications `chair-supervisor` sends, as a fake systemd reads them.
struct FakeSystemd {
    socket: UnixDatagram,
    /// Every message so far, with when it came.
    got: Vec<(Instant, String)>,
}

impl FakeSystemd {
    fn bind(path: &Path) -> Self {
        let socket = UnixDatagram::bind(path).expect("bind the notify socket");
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        Self {
            socket,
            got: Vec::new(),
        }
    }

    /// Read for `d`, keeping every message.
    fn listen(&mut self, d: Duration) {
        let until = Instant::now() + d;
        let mut buf = [0u8; 4096];
        while Instant::now() < until {
            if let Ok(n) = self.socket.recv(&mut buf) {
                let text = String::from_utf8_lossy(&buf[..n]).into_owned();
                self.got.push((Instant::now(), text));
            }
        }
    }

    /// Read until a message contains `needle` (its arrival), or `within` passes.
    fn until(&mut self, needle: &str, within: Duration) -> Option<Instant> {
        let until = Instant::now() + within;
        while Instant::now() < until {
            if let Some((at, _)) = self.got.iter().find(|(_, m)| m.contains(needle)) {
                return Some(*at);
            }
            self.listen(Duration::from_millis(100));
        }
        None
    }

    fn pings_after(&self, t: Instant) -> usize {
        self.got
            .iter()
            .filter(|(at, m)| *at > t && m.contains("WATCHDOG=1"))
            .count()
    }
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn kill(pid: i32) {
    // SAFETY: kill(2) on a process of this test's set.
    unsafe { libc::kill(pid, libc::SIGKILL) };
}

/// The on-chair set on the simulated bus (a plant stands in for the
/// devices): READY=1 once up, WATCHDOG=1 every half WatchdogSec while healthy,
/// a crash within the restart budget mended, and once the estimator stays
/// down past its budget no more pings (systemd would restart the unit) while
/// the supervisor keeps the rest running; STOPPING=1 at SIGTERM.
#[test]
fn the_supervisor_tells_systemd_ready_pings_while_healthy_and_stops_pinging_for_a_lost_service() {
    let d = tempfile::tempdir().unwrap();
    let prefix = format!("sup-test-{}", std::process::id());
    let config = repo_root().join("config");
    let sock = d.path().join("notify.sock");
    let mut systemd = FakeSystemd::bind(&sock);
    let plant = Killed(
        Command::new(bin("chair-plant"))
            .arg("--config")
            .arg(&config)
            .args([
                "--scenario",
                "hands-free-hold",
                "--realtime",
                "--prefix",
                &prefix,
            ])
            .args(["--set", "scenario.duration_s=600.0"])
            .env("RUST_LOG", "warn")
            .spawn()
            .unwrap(),
    );
    let recordings = format!("recording.directory=\"{}\"", d.path().join("rec").display());
    // As systemd starts it: WATCHDOG_PID is the supervisor's own pid.
    let mut sup = Killed(
        Command::new("sh")
            .arg("-c")
            .arg("WATCHDOG_PID=$$ exec \"$@\"")
            .arg("sh")
            .arg(bin("chair-supervisor"))
            .arg("--config")
            .arg(&config)
            .args(["--prefix", &prefix])
            .args(["--set", "can.transport=\"sim\""])
            .args(["--set", &recordings])
            .args(["--set", "supervision.estimator.max_restarts=1"])
            .env("NOTIFY_SOCKET", &sock)
            .env("WATCHDOG_USEC", "1000000")
            .env("RUST_LOG", "info")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let ready = systemd
        .until("READY=1", Duration::from_secs(40))
        .unwrap_or_else(|| panic!("no READY=1: {:?}", systemd.got));
    systemd.listen(Duration::from_millis(2600));
    let pings = systemd.pings_after(ready);
    assert!(
        (3..=7).contains(&pings),
        "{pings} pings in 2.6 s at WatchdogSec=1s: {:?}",
        systemd.got
    );
    // One crash within the budget: restarted, healthy again, pinging again.
    let first = pid_of(&["chair-estimator", &prefix]).expect("the estimator runs");
    kill(first);
    let deadline = Instant::now() + Duration::from_secs(20);
    let second = loop {
        match pid_of(&["chair-estimator", &prefix]) {
            Some(p) if p != first => break p,
            _ => assert!(Instant::now() < deadline, "the estimator was not restarted"),
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let healthy_again = systemd
        .until("STATUS=running: ", Duration::from_secs(10))
        .expect("healthy again after the restart");
    systemd.listen(Duration::from_millis(1500));
    assert!(systemd.pings_after(healthy_again) >= 2, "{:?}", systemd.got);
    // A second crash within the window: past max_restarts = 1.
    kill(second);
    let lost = systemd
        .until("STATUS=estimator down for good", Duration::from_secs(10))
        .unwrap_or_else(|| panic!("no status for the lost estimator: {:?}", systemd.got));
    systemd.listen(Duration::from_secs(3));
    assert_eq!(systemd.pings_after(lost), 0, "{:?}", systemd.got);
    assert!(
        sup.0.try_wait().unwrap().is_none(),
        "the supervisor keeps the rest running"
    );
    assert!(pid_of(&["chair-controller", &prefix]).is_some());
    assert!(pid_of(&["chair-io", &prefix]).is_some());
    // systemctl stop: STOPPING=1, the set stopped, a failed set's exit code.
    // SAFETY: SIGTERM to our own child.
    unsafe { libc::kill(sup.0.id() as i32, libc::SIGTERM) };
    assert!(
        systemd
            .until("STOPPING=1", Duration::from_secs(5))
            .is_some()
    );
    let status = sup.0.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(sup.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(!status.success(), "{err}");
    assert!(
        err.contains("stopped with estimator down for good"),
        "{err}"
    );
    assert!(
        err.contains("chair-supervisor: ") && err.contains("chair-io: stopped"),
        "{err}"
    );
    assert!(pid_of(&["chair-controller", &prefix]).is_none());
    drop(plant);
}

/// This kernel has no AF_CAN: the chair's set must fail to come up loudly,
/// at once, naming the interface, and leave no process behind.
#[test]
fn the_supervisor_fails_clearly_without_a_can_interface() {
    let d = tempfile::tempdir().unwrap();
    let dir = format!("recording.directory=\"{}\"", d.path().display());
    let prefix = format!("sup-nocan-{}", std::process::id());
    let started = Instant::now();
    let o = Command::new(bin("chair-supervisor"))
        .arg("--config")
        .arg(repo_root().join("config"))
        .args(["--prefix", &prefix])
        .args(["--set", "can.transport=\"socketcan\""])
        .args(["--set", "can.interface=\"can-missing0\""])
        .args(["--set", &dir])
        .env("RUST_LOG", "info")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("can-missing0"), "{err}");
    assert!(err.contains("chair-io exited"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(20));
    assert!(pid_of(&["--prefix", &prefix]).is_none());
}

/// A service with no input (the estimator before io starts, or after io
/// stopped) still beats once a second: alive, not hung. (Found on the
/// emulated board: its bring-up took longer than the heartbeat timeout, and
/// the supervisor killed estimator and controller as hung before io began.)
#[test]
fn a_service_waiting_for_input_keeps_beating() {
    let prefix = format!("beat-test-{}", std::process::id());
    let listener = ipc::Bus::open(
        "beat-test",
        &ipc::BusConfig {
            prefix: prefix.clone(),
            lockstep: false,
            transport: ipc::Transport::default(),
        },
    )
    .unwrap();
    let health = listener
        .quiet_subscriber::<msgs::Health>(&ipc::topics::HEALTH)
        .unwrap();
    let estimator = Killed(
        Command::new(bin("chair-estimator"))
            .arg("--config")
            .arg(repo_root().join("config"))
            .args(["--prefix", &prefix, "--realtime"])
            .env("RUST_LOG", "warn")
            .spawn()
            .unwrap(),
    );
    let mut beats = Vec::new();
    let until = Instant::now() + Duration::from_millis(3500);
    while Instant::now() < until {
        while let Some(h) = health.try_recv().unwrap() {
            if h.service == msgs::ServiceId::Estimator as u8 {
                beats.push(h.heartbeat);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(estimator);
    // READY at 0 s, then one a second: 1, 2, 3 (4 on a quick start).
    assert!(beats.len() >= 3, "heartbeats {beats:?}");
    assert!(beats.windows(2).all(|w| w[1] == w[0] + 1), "{beats:?}");
}
