//! What a command reads is never what it writes (issue 35, items 1 and 2):
//! `chair sim X --out .` where `./config` is the configuration folder used
//! to replace its `chair.toml` with the resolved one, and `chair replay RUN
//! --out RUN` destroyed the only recording of a drive. Both are refused
//! before anything is written, and the inputs are left byte for byte.

use std::process::Command;
use system_tests::{bin, repo_root, succeeded};

fn chair_in(cwd: &std::path::Path, args: &[&str]) -> std::process::Output {
    Command::new(bin("chair"))
        .current_dir(cwd)
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap()
}

#[test]
fn a_run_folder_over_the_configuration_or_the_recording_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let copy = Command::new("cp")
        .args(["-r", repo_root().join("config").to_str().unwrap()])
        .arg(root.join("config"))
        .output()
        .unwrap();
    succeeded(&copy, "cp -r config");
    let chair_toml = std::fs::read(root.join("config/chair.toml")).unwrap();

    // `--out .` with ./config the configuration folder (chair's default).
    let o = chair_in(
        root,
        &[
            "--config",
            "config",
            "sim",
            "paper-estimation",
            "--out",
            ".",
            "--set",
            "chair.mass_kg=120",
        ],
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--out . holds the configuration folder config"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(root.join("config/chair.toml")).unwrap(),
        chair_toml
    );
    assert!(!root.join("summary.json").exists(), "nothing written");

    // A recorded drive replayed into its own folder.
    let o = chair_in(
        root,
        &[
            "--config",
            "config",
            "run",
            "paper-estimation",
            "--out",
            "run",
            "--set",
            "scenario.duration_s=0.5",
        ],
    );
    succeeded(&o, "chair run");
    let drive = std::fs::read(root.join("run/recording.drive")).unwrap();
    let summary = std::fs::read(root.join("run/summary.json")).unwrap();
    let o = chair_in(
        root,
        &["--config", "config", "replay", "run", "--out", "run"],
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--out run holds the recording run"), "{err}");
    assert_eq!(
        std::fs::read(root.join("run/recording.drive")).unwrap(),
        drive
    );
    assert_eq!(
        std::fs::read(root.join("run/summary.json")).unwrap(),
        summary
    );
    // Into another folder it replays.
    let o = chair_in(
        root,
        &["--config", "config", "replay", "run", "--out", "replayed"],
    );
    succeeded(&o, "chair replay into a folder of its own");
}
