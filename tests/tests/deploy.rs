//! What the chair is deployed with: the systemd unit, as systemd's own
//! analyser rates it (systemd-analyze, installed by tools/test), and as the
//! supervisor and the package expect it.

use std::process::Command;
use system_tests::repo_root;

fn unit() -> std::path::PathBuf {
    repo_root().join("config/deploy/chair.service")
}

/// `systemd-analyze security --offline=true` rates the unit at most 4.0
/// ("OK"; the unit as first shipped, root with every capability: 9.6).
#[test]
fn the_unit_is_rated_at_most_4_by_systemd_analyze_security() {
    let o = Command::new("systemd-analyze")
        .args(["security", "--offline=true", "--no-pager"])
        .arg(unit())
        .output()
        .expect("systemd-analyze (Debian's systemd; tools/test installs it)");
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out
        .lines()
        .find(|l| l.contains("Overall exposure level"))
        .unwrap_or_else(|| panic!("no verdict:\n{out}{}", String::from_utf8_lossy(&o.stderr)));
    let level: f64 = line
        .split(": ")
        .nth(1)
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("unreadable verdict: {line}"));
    assert!(level <= 4.0, "{line}\n{out}");
}

/// The unit starts the supervisor as its own user, waits for its READY=1 and
/// watches its pings; what the package installs is what it runs.
#[test]
fn the_unit_runs_the_supervisor_as_its_user_with_notify_and_a_watchdog() {
    let text = std::fs::read_to_string(unit()).unwrap();
    let settings: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with('#') && l.contains('='))
        .collect();
    for want in [
        "Type=notify",
        "NotifyAccess=main",
        "WatchdogSec=5s",
        "Restart=on-failure",
        "ExecStart=/opt/chair/bin/chair-supervisor --config /opt/chair/config",
        "User=chair",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "CapabilityBoundingSet=",
        "StateDirectory=chair",
        "LimitRTPRIO=90",
    ] {
        assert!(settings.contains(&want), "chair.service lacks {want}");
    }
    // The user the unit names is the one the package creates.
    let sysusers =
        std::fs::read_to_string(repo_root().join("config/deploy/chair.sysusers")).unwrap();
    assert!(
        sysusers.lines().any(|l| l.starts_with("u chair ")),
        "{sysusers}"
    );
    // The recordings go where the unit lets the set write.
    let chair_toml = std::fs::read_to_string(repo_root().join("config/chair.toml")).unwrap();
    assert!(
        chair_toml.contains("directory = \"/var/lib/chair/recordings\""),
        "recording.directory must lie in StateDirectory=chair"
    );
}

/// Issue 40: the package's chair.toml, as tools/board/build makes it, runs
/// the chain SCHED_FIFO at priorities along it (io, then the controller,
/// then the estimator) with memory locked, keeps every other key and
/// comment of config/chair.toml, and loads; the developer's chair.toml keeps
/// the normal scheduler.
#[test]
fn the_package_runs_the_chain_at_real_time_priorities_and_the_developer_does_not() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("config");
    let cp = Command::new("cp")
        .args(["-r", repo_root().join("config").to_str().unwrap()])
        .arg(&config)
        .output()
        .unwrap();
    assert!(cp.status.success());
    let chair_toml = config.join("chair.toml");
    let o = Command::new(repo_root().join("config/deploy/apply-realtime"))
        .arg(&chair_toml)
        .arg(repo_root().join("config/deploy/realtime.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&chair_toml).unwrap();
    let shipped = std::fs::read_to_string(repo_root().join("config/chair.toml")).unwrap();
    let table = |t: &str| -> toml::Table { t.parse().unwrap() };
    let (deployed, developer) = (table(&text), table(&shipped));
    let prio = |t: &toml::Table, s: &str| {
        let r = &t["realtime"][s];
        (
            r["fifo_priority"].as_integer().unwrap(),
            r["lock_memory"].as_bool().unwrap(),
        )
    };
    assert_eq!(prio(&deployed, "io"), (80, true));
    assert_eq!(prio(&deployed, "controller"), (79, true));
    assert_eq!(prio(&deployed, "estimator"), (78, true));
    for s in ["io", "controller", "estimator"] {
        assert_eq!(prio(&developer, s), (0, false), "the developer's {s}");
    }
    // Only [realtime] changed: every other table is the shipped one, and
    // the comments outside it are kept.
    for (key, value) in &developer {
        if key != "realtime" {
            assert_eq!(&deployed[key], value, "[{key}]");
        }
    }
    // Without the deploy file's lines, the package's file is the shipped one
    // without its [realtime] header and keys.
    let realtime =
        std::fs::read_to_string(repo_root().join("config/deploy/realtime.toml")).unwrap();
    let without_deploy = text.replacen(&realtime, "", 1);
    let mut in_table = false;
    let without_table: String = shipped
        .lines()
        .filter(|l| {
            if *l == "[realtime]" {
                in_table = true;
                return false;
            }
            in_table &= l.contains('=') && !l.starts_with('#');
            !in_table
        })
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(without_deploy, without_table);
    // The package's configuration loads (its real-time keys in range).
    let o = Command::new(system_tests::bin("chair"))
        .arg("--config")
        .arg(&config)
        .arg("check")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
