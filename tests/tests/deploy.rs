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
        "ExecStart=/opt/chair/bin/chair-supervisor --config /opt/chair/config/deploy",
        "User=chair",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "CapabilityBoundingSet=",
        "StateDirectory=chair",
        "LimitRTPRIO=90",
        // The supervisor stops its set in order: SIGTERM for it alone.
        "KillMode=mixed",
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

/// The configuration `chair --config DIR check --resolved` prints for DIR.
fn resolved(dir: &std::path::Path) -> toml::Table {
    let o = Command::new(system_tests::bin("chair"))
        .arg("--config")
        .arg(dir)
        .args(["check", "--resolved"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap().parse().unwrap()
}

/// Every dotted key whose value differs between `a` and `b`.
fn differing_keys(a: &toml::Table, b: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, va) in a {
        let key = format!("{prefix}{k}");
        match (va, b.get(k)) {
            (toml::Value::Table(ta), Some(toml::Value::Table(tb))) => {
                differing_keys(ta, tb, &format!("{key}."), out)
            }
            (va, Some(vb)) if va == vb => {}
            _ => out.push(key),
        }
    }
}

/// Issue 40: the package's configuration, staged as tools/board/build and
/// install.sh stage it (config/deploy/stage-config), runs the chain
/// time-triggered at one SCHED_FIFO priority with memory locked on the real
/// bus, and differs from the
/// developer's config/chair.toml in nothing else; the developer's keeps the
/// normal scheduler. The repository's config/deploy is the same folder.
#[test]
fn the_package_runs_the_chain_at_real_time_priorities_and_the_developer_does_not() {
    let root = tempfile::tempdir().unwrap();
    let o = Command::new(repo_root().join("config/deploy/stage-config"))
        .arg(root.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let staged = root.path().join("opt/chair/config/deploy");
    let deployed = resolved(&staged);
    let developer = resolved(&repo_root().join("config"));
    assert_eq!(resolved(&repo_root().join("config/deploy")), deployed);
    let prio = |t: &toml::Table, s: &str| {
        let r = &t["realtime"][s];
        (
            r["fifo_priority"].as_integer().unwrap(),
            r["lock_memory"].as_bool().unwrap(),
        )
    };
    // One priority for the time-triggered chain: a poller above its
    // producer would starve it.
    assert_eq!(deployed["ipc"]["wait"].as_str(), Some("time-triggered"));
    for s in ["io", "controller", "estimator"] {
        assert_eq!(prio(&deployed, s), (80, true), "the package's {s}");
    }
    for s in ["io", "controller", "estimator"] {
        assert_eq!(prio(&developer, s), (0, false), "the developer's {s}");
    }
    let mut changed = Vec::new();
    differing_keys(&developer, &deployed, "", &mut changed);
    changed.sort();
    assert_eq!(
        changed,
        [
            "can.transport",
            "ipc.wait",
            "realtime.controller.fifo_priority",
            "realtime.controller.lock_memory",
            "realtime.estimator.fifo_priority",
            "realtime.estimator.lock_memory",
            "realtime.io.fifo_priority",
            "realtime.io.lock_memory",
        ]
    );
    assert_eq!(deployed["can"]["transport"].as_str(), Some("socketcan"));
    // The package's own files are whole: the staged links lead to the
    // staged base's files, not the repository's.
    for link in ["iceoryx2.toml", "canopen"] {
        let target = std::fs::canonicalize(staged.join(link)).unwrap();
        assert!(
            target.starts_with(std::fs::canonicalize(root.path()).unwrap()),
            "{link}"
        );
    }
}
