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
    config_copy(root);
    let chair_toml = std::fs::read(root.join("config/chair.toml")).unwrap();

    // `--out .` with ./config the configuration folder (chair's default).
    let o = paper_in(root, "sim", ".", &["--set", "chair.mass_kg=120"]);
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
    let o = paper_in(root, "run", "run", &["--set", "scenario.duration_s=0.5"]);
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

/// A copy of the repository's configuration folder in `root/config`.
fn config_copy(root: &std::path::Path) -> std::path::PathBuf {
    let dir = root.join("config");
    let copy = Command::new("cp")
        .args(["-r", repo_root().join("config").to_str().unwrap()])
        .arg(&dir)
        .output()
        .unwrap();
    succeeded(&copy, "cp -r config");
    dir
}

/// The configuration's drive description made unreadable (no entry has a
/// data type): what io cannot boot.
fn break_drive_file(config: &std::path::Path) {
    let eds = config.join("canopen/hub-drive.eds");
    let text = std::fs::read_to_string(&eds).unwrap();
    std::fs::write(&eds, text.replace("DataType=", "DataTyp=")).unwrap();
}

/// `chair --config config CMD paper-estimation --out OUT EXTRA...` in `root`.
fn paper_in(root: &std::path::Path, cmd: &str, out: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["--config", "config", cmd, "paper-estimation", "--out", out];
    args.extend_from_slice(extra);
    chair_in(root, &args)
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn listing(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Issue 35, item 3: a run folder is replaced whole, or not at all.
#[test]
fn a_run_folder_is_replaced_whole_and_a_failed_run_leaves_the_earlier_one() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    config_copy(root);
    let sim = |out: &str, extra: &[&str]| paper_in(root, "sim", out, extra);
    // Three modes, then one: no stale ticks of the other two.
    let o = sim(
        "run",
        &[
            "--set",
            "scenario.duration_s=1.0",
            "--set",
            "scenario.modes=[\"adaptive\", \"proportional\", \"none\"]",
        ],
    );
    succeeded(&o, "chair sim, three modes");
    assert!(root.join("run/ticks-none.csv").exists());
    let o = sim("run", &["--set", "scenario.duration_s=1.0"]);
    succeeded(&o, "chair sim, one mode");
    assert_eq!(
        listing(&root.join("run")),
        ["config", "summary.json", "ticks.csv", "ticks.parquet"]
    );
    assert_eq!(listing(root), ["config", "run"], "nothing left beside it");

    // A failed run (a device file io cannot read) changes nothing.
    let before: Vec<(String, Vec<u8>)> = ["summary.json", "ticks.csv"]
        .iter()
        .map(|f| {
            (
                f.to_string(),
                std::fs::read(root.join("run").join(f)).unwrap(),
            )
        })
        .collect();
    break_drive_file(&root.join("config"));
    let o = paper_in(root, "run", "run", &[]);
    assert!(!o.status.success());
    let err = stderr(&o);
    // The user's own file, not the run folder's copy of it.
    assert!(err.contains("config/canopen/bus.toml"), "{err}");
    assert!(!err.contains("partial"), "{err}");
    for (f, bytes) in &before {
        assert_eq!(
            &std::fs::read(root.join("run").join(f)).unwrap(),
            bytes,
            "{f}"
        );
    }
    assert_eq!(listing(root), ["config", "run"]);

    // A folder that is not a run folder is never replaced.
    std::fs::create_dir(root.join("notes")).unwrap();
    std::fs::write(root.join("notes/thesis.tex"), "years").unwrap();
    let o = sim("notes", &["--set", "scenario.duration_s=0.5"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("is not a run folder"), "{}", stderr(&o));
    assert_eq!(listing(&root.join("notes")), ["thesis.tex"]);

    // A folder that cannot be made is named.
    let o = paper_in(root, "sim", "/proc/xyz", &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("/proc/xyz"), "{}", stderr(&o));
}

/// Issue 35, item 4: a trial's draws are checked with chair.toml's ranges
/// at load, before any run.
#[test]
fn a_trial_whose_draws_the_configuration_refuses_fails_at_once_naming_its_key() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let shipped =
        std::fs::read_to_string(repo_root().join("config/trials/population.toml")).unwrap();
    let cases = [
        (
            "mass_kg = { uniform = [50.0, 160.0] }",
            "mass_kg = { uniform = [-50.0, 160.0] }",
            "`chair.mass_kg` = { uniform = [-50.0, 160.0] }: can draw -50",
        ),
        (
            "mass_kg = { uniform = [50.0, 160.0] }",
            "mass_kg = { normal = [200.0, 10.0], within = [50.0, 160.0] }",
            "its mean 200 lies outside its bounds",
        ),
        (
            "mass_kg = { uniform = [50.0, 160.0] }",
            "mass_kg = { normal = [100.0, 1.0], within = [110.0, 160.0] }",
            "its mean 100 lies outside its bounds",
        ),
        (
            "mass_kg = { uniform = [50.0, 160.0] }",
            "mass_kg = { normal = [100.0, 10.0], within = [100.0, 100.001] }",
            "of its draws would end clamped at a bound",
        ),
        (
            "mass_kg = { uniform = [50.0, 160.0] }",
            "mass_kg = 1e308",
            "`chair.mass_kg` = 1e308: is too large to compute with",
        ),
        (
            "mass_kg = { uniform = [50.0, 160.0] }",
            "mass_kg = { gauss = [80.0, 10.0] }",
            "`chair.mass_kg`: expected a number, { uniform = [lo, hi] }",
        ),
        (
            "viscous_nspm = { uniform = [10.0, 40.0] }",
            "viscous_nspm = -30.0",
            "`chair.viscous_nspm` = -30: must lie within [0, 1000]",
        ),
        (
            "hands_free_s = 12.0",
            "hands_free_s = -5.0",
            "`user.hands_free_s` = -5.0: can draw -5, and it must not be negative",
        ),
    ];
    for (i, (from, to, want)) in cases.iter().enumerate() {
        assert!(shipped.contains(from), "the shipped trial changed: {from}");
        let file = root.join(format!("t{i}.toml"));
        std::fs::write(&file, shipped.replacen(from, to, 1)).unwrap();
        let started = std::time::Instant::now();
        let o = system_tests::chair(&[
            "trial",
            file.to_str().unwrap(),
            "--out",
            root.join(format!("out{i}")).to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{to} ran");
        let err = stderr(&o);
        assert!(err.contains(want), "{to}:\n{err}");
        assert!(
            !root.join(format!("out{i}")).exists(),
            "{to}: a folder was written"
        );
        // Refused at load, not after the runs (a run takes seconds here).
        assert!(
            started.elapsed().as_secs() < 20,
            "{to}: {:?}",
            started.elapsed()
        );
    }
}

/// Issue 35, items 5 and 6: nonsense that ran (NaN figures with exit 0, a
/// profile read from a device without end, a day of ticks in memory, a
/// trillion-sample PRBS) is refused with what was wrong.
#[test]
fn values_that_overflow_special_files_and_unbounded_sizes_are_refused() {
    let o = system_tests::chair(&["check", "--set", "chair.mass_kg=1e308"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("too large to compute with"),
        "{}",
        stderr(&o)
    );
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let sim_with = |set: &str| {
        system_tests::chair(&[
            "sim",
            "paper-estimation",
            "--out",
            out.to_str().unwrap(),
            "--set",
            set,
        ])
    };
    let o = sim_with("chair.mass_kg=1e308");
    assert!(!o.status.success(), "a mass of 1e308 ran");

    let o = sim_with("scenario.duration_s=86400");
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("holds its ticks in memory"),
        "{}",
        stderr(&o)
    );

    // A torque profile whose path is a character device.
    let root = tmp.path();
    let config = config_copy(root);
    let scenario = config.join("scenarios/tip-wheelie.toml");
    let text = std::fs::read_to_string(&scenario).unwrap();
    assert!(text.contains("path = \"data/wheelie.csv\""));
    std::fs::write(
        &scenario,
        text.replace("path = \"data/wheelie.csv\"", "path = \"/dev/zero\""),
    )
    .unwrap();
    let started = std::time::Instant::now();
    let o = chair_in(
        root,
        &["--config", "config", "sim", "tip-wheelie", "--out", "w"],
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("/dev/zero: torque profile: is a character device, not a file"),
        "{}",
        stderr(&o)
    );
    assert!(started.elapsed().as_secs() < 20);

    let o = Command::new(bin("chair-sysid"))
        .args(["prbs", "--samples", "1000000000000", "--out"])
        .arg(root.join("u.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("must be 1 to 10000000"),
        "{}",
        stderr(&o)
    );
}

/// Issue 35, item 7: a service that fails for good is told by its own
/// error, in the supervisor's last message and its exit.
#[test]
fn the_supervisor_ends_with_the_failing_services_own_error() {
    let tmp = tempfile::tempdir().unwrap();
    let config = config_copy(tmp.path());
    break_drive_file(&config);
    let mut sup = Command::new(bin("chair-supervisor"))
        .arg("--config")
        .arg(&config)
        .args(["--prefix", &format!("sup-cause-{}", std::process::id())])
        .args(["--set", "can.transport=\"sim\""])
        .args([
            "--set",
            &format!(
                "recording.directory=\"{}\"",
                tmp.path().join("rec").display()
            ),
        ])
        .env("RUST_LOG", "info")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let status = loop {
        if let Some(s) = sup.try_wait().unwrap() {
            break s;
        }
        if std::time::Instant::now() > until {
            let _ = sup.kill();
            panic!("chair-supervisor still running after 60 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut sup.stderr.take().unwrap(), &mut err).unwrap();
    assert!(!status.success());
    let last = err
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    assert!(
        last.contains("is not restarted")
            && last.contains("it failed with: ")
            && last.contains("hub-drive.eds"),
        "the last line:\n{last}\n\nall:\n{err}"
    );
}

/// Issue 35, item 8: each message says what was wrong with what.
#[test]
fn messages_say_what_was_wrong_with_what() {
    let o = system_tests::chair(&["check", "--set", "chair.bogus=1"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("cannot set `chair.bogus`: ") && err.contains("has no such key"),
        "{err}"
    );

    let tmp = tempfile::tempdir().unwrap();
    let eds = tmp.path().join("twice.eds");
    let shipped =
        std::fs::read_to_string(repo_root().join("config/canopen/hub-drive.eds")).unwrap();
    std::fs::write(&eds, shipped.replacen("[1000]", "[1000]\n[1000]", 1)).unwrap();
    let o = system_tests::chair(&["eds", eds.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("[1000] is in the file twice"),
        "{}",
        stderr(&o)
    );

    // A usage error (exit status 2) that says what is wrong.
    let usage = |tool: &str, args: &[&str], says: &str| {
        let o = Command::new(bin(tool)).args(args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{tool} {args:?}");
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
    };
    usage(
        "chair-emg",
        &[
            "a=a.csv",
            "--grip",
            "1",
            "--effort",
            "2",
            "--window-ms",
            "0",
        ],
        "must be 1 to 1000 ms",
    );
    usage(
        "chair-sysid",
        &["fit", "x.csv", "--key", "NAME"],
        "[possible values: g_theta, g_accel]",
    );
}
