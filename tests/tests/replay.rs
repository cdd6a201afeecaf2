//! `chair replay`: a drive recorded by `chair run` re-runs through the
//! estimator and controller bit for bit, in one process and through the
//! process set; a changed estimator reports its differences, which match a
//! `chair sim` of the same change until the open-loop caveat applies; a
//! recording cut mid-file replays up to the cut; what is not a recording is
//! refused clearly.

use serde_json::Value;
use std::path::Path;
use system_tests::{chair, sim};

fn run_recorded(out: &Path) {
    let o = chair(&["run", "paper-estimation", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.join("recording.drive").exists(),
        "no drive log beside the recording"
    );
}

fn replay(recording: &Path, out: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "replay",
        recording.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = chair(&args);
    assert!(
        o.status.success(),
        "chair replay {extra:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("replay.json")).unwrap()).unwrap()
}

/// A drive log cut within the first entry past its middle (a cut on an
/// entry's boundary is no damage).
fn cut_mid_entry(bytes: &[u8]) -> &[u8] {
    let json_len = u32::from_le_bytes(bytes[10..14].try_into().unwrap()) as usize;
    let mut at = 14 + json_len + 4;
    while at < bytes.len() / 2 {
        at += 3 + usize::from(u16::from_le_bytes([bytes[at + 1], bytes[at + 2]])) + 4;
    }
    &bytes[..at + 5]
}

fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn a_recorded_drive_replays_bit_for_bit_in_one_process_and_through_the_process_set() {
    let d = tempfile::tempdir().unwrap();
    let drive = d.path().join("drive");
    run_recorded(&drive);
    let recorded = std::fs::read_to_string(drive.join("ticks.csv")).unwrap();
    for (name, extra) in [("one", &[][..]), ("set", &["--process-set"][..])] {
        let out = d.path().join(name);
        // The run folder, the .rrd beside the drive log, or the log itself.
        let r = replay(&drive.join("recording.rrd"), &out, extra);
        assert_eq!(r["commands_identical"], true, "{name}: {r}");
        assert_eq!(
            r["commands"]["recorded_sha256"],
            r["commands"]["replayed_sha256"]
        );
        assert_eq!(r["ticks_replayed"], 1500, "{name}: {r}");
        assert!(r["damage"].is_null());
        assert_eq!(r["config_changes"].as_array().unwrap().len(), 0, "{r}");
        for s in r["signals"].as_array().unwrap() {
            assert!(s["first_diverging_tick"].is_null(), "{name}: {s}");
        }
        let replayed = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
        assert!(
            replayed == recorded,
            "{name}: ticks.csv differs from the recorded drive's"
        );
        // The replay is a recording itself.
        assert!(out.join("recording.drive").exists(), "{name}");
        assert!(out.join("summary.json").exists() && out.join("config/chair.toml").exists());
    }
    assert!(
        d.path().join("set/recording.rrd").exists(),
        "the process set's logger records"
    );
}

#[test]
fn a_changed_estimator_reports_what_changed_as_a_simulation_of_the_change_would() {
    let d = tempfile::tempdir().unwrap();
    let drive = d.path().join("drive");
    run_recorded(&drive);
    let out = d.path().join("kalman");
    let r = replay(&drive, &out, &["--set", "estimator.mode=kalman"]);
    assert_eq!(r["commands_identical"], false, "{r}");
    let changes = r["config_changes"].as_array().unwrap();
    assert_eq!(changes.len(), 1, "{r}");
    assert_eq!(changes[0]["key"], "estimator.mode");
    let slope = r["signals"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["signal"] == "slope_est_deg")
        .unwrap();
    assert!(slope["rms_diff"].as_f64().unwrap() > 0.05, "{slope}");
    assert!(out.join("replay-slope_est_deg.png").exists());
    // Closed loop, the same change: until the new commands have moved the
    // chair (the open-loop caveat), the replay saw what the simulation saw.
    let breaks = r["open_loop"]["first_tick_beyond_tolerance"]
        .as_u64()
        .expect("a changed estimator changes the commands") as usize;
    assert!(breaks > 10, "{r}");
    let sim_dir = d.path().join("sim");
    sim(
        "paper-estimation",
        &sim_dir,
        &["--set", "estimator.mode=kalman"],
    );
    let simulated = std::fs::read_to_string(sim_dir.join("ticks.csv")).unwrap();
    let replayed = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    // Largest difference of a column over the ticks before the first break.
    let early_diff = |name: &str| {
        let (a, b) = (column(&simulated, name), column(&replayed, name));
        a[..breaks]
            .iter()
            .zip(&b[..breaks])
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let early = early_diff("slope_est_deg");
    assert!(
        early < 0.05,
        "before tick {breaks}: replay and simulation differ by {early} deg"
    );
    let early_cmd = early_diff("cmd_tau_m_left_nm");
    assert!(
        early_cmd < 0.5,
        "before tick {breaks}: commands differ by {early_cmd} N m"
    );
}

#[test]
fn a_recording_cut_mid_file_replays_up_to_the_cut_and_garbage_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let drive = d.path().join("drive");
    run_recorded(&drive);
    let bytes = std::fs::read(drive.join("recording.drive")).unwrap();
    let cut = d.path().join("cut.drive");
    std::fs::write(&cut, cut_mid_entry(&bytes)).unwrap();
    let out = d.path().join("cut");
    let r = replay(&cut, &out, &[]);
    let damage = r["damage"].as_str().expect("the cut is reported");
    assert!(damage.contains("cut short"), "{damage}");
    let n = r["ticks_replayed"].as_u64().unwrap() as usize;
    assert!(n > 500 && n < 1000, "{r}");
    // The report says what it compared: every tick with a recorded command
    // (the last ones' commands lie beyond the cut: the logger writes each
    // topic's waiting samples in turn, and on a loaded machine it is far
    // behind), all identical, and counts the rest.
    let c = &r["commands"];
    let compared = c["compared_ticks"].as_u64().unwrap() as usize;
    let not_recorded = c["not_recorded_ticks"].as_u64().unwrap() as usize;
    assert_eq!(compared + not_recorded, n, "{c}");
    assert!(compared > 100, "{c}");
    assert_eq!(c["identical"], true, "{c}");
    assert_eq!(r["commands_identical"], true, "{r}");
    // What was replayed is what was driven, tick for tick: the estimates and
    // commands (the truth of the last ticks may lie beyond the cut: the
    // logger writes each topic's waiting samples in turn).
    let full = std::fs::read_to_string(drive.join("ticks.csv")).unwrap();
    let part = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    assert_eq!(part.lines().count(), n + 1);
    for name in [
        "tick",
        "slope_est_deg",
        "speed_est_mps",
        "position_est_m",
        "m_hat_kg",
        "cmd_tau_m_left_nm",
        "cmd_tau_m_right_nm",
        "cmd_brake",
        "safety_state",
    ] {
        let (a, b) = (column(&full, name), column(&part, name));
        let same = a[..n]
            .iter()
            .zip(&b)
            .all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(
            same,
            "{name} differs from the drive's within the replayed ticks"
        );
    }
    // Not a recording, and no drive log at all: clear errors.
    let junk = d.path().join("junk.drive");
    std::fs::write(&junk, "these are not the bytes you are looking for").unwrap();
    let o = chair(&[
        "replay",
        junk.to_str().unwrap(),
        "--out",
        d.path().join("j").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not a drive log"), "{err}");
    let o = chair(&["replay", d.path().join("none.rrd").to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no drive log"), "{err}");
}

/// A drive recorded by another build with another configuration: replayed
/// with a clear statement of both (the header rewritten as another build
/// and another chair would have written it).
#[test]
fn a_recording_from_another_build_and_configuration_says_what_differs() {
    let d = tempfile::tempdir().unwrap();
    let drive = d.path().join("drive");
    run_recorded(&drive);
    let bytes = std::fs::read(drive.join("recording.drive")).unwrap();
    let log = drive_log::DriveLog::read(&bytes).unwrap();
    let mut header = log.header.clone();
    header.build = "v0.0.1-older".into();
    header.chair_toml = header.chair_toml.replace("k_p = 100.0", "k_p = 80.0");
    assert_ne!(
        header.chair_toml, log.header.chair_toml,
        "the recorded config names k_p"
    );
    let other = d.path().join("other.drive");
    let mut w =
        drive_log::LogWriter::create(std::fs::File::create(&other).unwrap(), &header).unwrap();
    for e in &log.entries {
        w.write(e).unwrap();
    }
    w.flush().unwrap();
    let r = replay(&other, &d.path().join("out"), &[]);
    assert_eq!(r["recorded_build"], "v0.0.1-older");
    let notes = r["notes"].to_string();
    assert!(
        notes.contains("v0.0.1-older") && notes.contains("the code differs"),
        "{notes}"
    );
    // Replayed with the recording's own configuration (k_p 80), and told how
    // it differs from this checkout's chair.toml (k_p 100; the drive's
    // scenario also set the paper's chair and feel).
    assert_eq!(r["config_changes"].as_array().unwrap().len(), 0, "{r}");
    let against = r["recorded_config_against_current"].as_array().unwrap();
    let k_p = against
        .iter()
        .find(|c| c["key"] == "control.k_p")
        .unwrap_or_else(|| panic!("{against:?}"));
    assert_eq!(k_p["in_checkout"], "100.0");
    assert_eq!(k_p["in_recording"], "80.0");
    let keys: Vec<&str> = against.iter().filter_map(|c| c["key"].as_str()).collect();
    assert_eq!(
        keys,
        [
            "chair.rolling_mu",
            "chair.viscous_nspm",
            "control.k_p",
            "control.reference.level"
        ]
    );
}

/// Issue 27: a fleet's folder of drive logs (two chairs' drives, one cut
/// short, one not a drive log at all) replays into one summary; a changed
/// estimator shows where each drive's commands leave the recording; the
/// fleet in two shards (the index from the command line and from a batch
/// engine's variable) merges into the unsharded summary byte for byte.
#[test]
fn a_fleets_drive_logs_replay_into_one_summary_and_its_shards_merge_into_it() {
    let d = tempfile::tempdir().unwrap();
    let drive = d.path().join("drive");
    run_recorded(&drive);
    let bytes = std::fs::read(drive.join("recording.drive")).unwrap();
    let fleet = d.path().join("fleet");
    for (name, content) in [
        ("chair-a/monday.drive", &bytes[..]),
        ("chair-b/tuesday.drive", &bytes[..]),
        ("chair-b/cut.drive", cut_mid_entry(&bytes)),
        ("chair-c/junk.drive", &b"not the bytes of a drive"[..]),
        ("chair-c/notes.txt", &b"not a drive log, not looked at"[..]),
    ] {
        let path = fleet.join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, content).unwrap();
    }
    let fleet_arg = fleet.to_str().unwrap();
    let replay_fleet = |out: &str, extra: &[&str], env: &[(&str, &str)]| {
        let out = d.path().join(out);
        let mut args = vec!["replay", fleet_arg, "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = system_tests::as_batch_engine(&system_tests::bin("chair"), &args, env);
        system_tests::succeeded(&o, &format!("chair replay {extra:?}"));
        out
    };
    let summary = |out: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(out.join("fleet.json")).unwrap()).unwrap()
    };

    let whole = replay_fleet("whole", &[], &[]);
    let s = summary(&whole);
    assert_eq!(s["drives"], 4, "{s}");
    assert_eq!(s["replayed"], 3, "{s}");
    assert_eq!(s["identical"], 3, "{s}");
    assert_eq!(s["damaged"], 1, "{s}");
    assert_eq!(s["failed"], 1, "{s}");
    let failed = &s["failed_drives"][0];
    assert_eq!(failed["drive"], "chair-c/junk.drive");
    assert!(
        failed["error"]
            .as_str()
            .unwrap()
            .contains("not a drive log"),
        "{failed}"
    );
    // Each drive's own replay is where `chair replay` alone would put it.
    let one: Value = serde_json::from_str(
        &std::fs::read_to_string(whole.join("drives/chair-a/monday/replay.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(one["commands_identical"], true);
    let rows = std::fs::read_to_string(whole.join("fleet.csv")).unwrap();
    assert_eq!(
        rows.lines().count(),
        5,
        "a header and a row per drive log:\n{rows}"
    );

    let changed = replay_fleet("kalman", &["--set", "estimator.mode=kalman"], &[]);
    let s = summary(&changed);
    assert_eq!(s["differing"], 3, "{s}");
    for r in s["differing_drives"].as_array().unwrap() {
        assert!(r["first_command_diff_tick"].is_u64(), "{r}");
        assert!(r["max_command_diff_nm"].as_f64().unwrap() > 0.0, "{r}");
    }

    replay_fleet("shards", &["--shard", "0/2"], &[]);
    let o = chair(&["replay", "merge", d.path().join("shards").to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("shards missing: 1/2"), "{err}");
    replay_fleet(
        "shards",
        &["--shard", "2"],
        &[("JOB_COMPLETION_INDEX", "1")],
    );
    let o = chair(&["replay", "merge", d.path().join("shards").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for file in ["fleet.csv", "fleet.json"] {
        assert_eq!(
            std::fs::read(d.path().join("shards").join(file)).unwrap(),
            std::fs::read(whole.join(file)).unwrap(),
            "{file}: the merged shards differ from the unsharded replay"
        );
    }

    // Replays written into the fleet's folder would join the fleet.
    let o = chair(&[
        "replay",
        fleet_arg,
        "--out",
        fleet.join("out").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("inside the fleet's folder"));
}
