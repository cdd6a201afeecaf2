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
