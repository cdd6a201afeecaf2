//! `chair trial`: a small trial of the shipped population, run twice; the
//! same seed gives a byte-identical trial.csv, trial.json has every figure of
//! every mode, trial.png is drawn, and a worst run's command re-runs that run
//! alone with the same figures.

use serde_json::Value;
use system_tests::{chair, repo_root};

const RUNS: &str = "6";

fn trial(out: &std::path::Path) -> (String, Value) {
    let file = repo_root().join("config/trials/population.toml");
    let o = chair(&[
        "trial",
        file.to_str().unwrap(),
        "--runs",
        RUNS,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        o.status.success(),
        "chair trial failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let csv = std::fs::read_to_string(out.join("trial.csv")).unwrap();
    let json =
        serde_json::from_str(&std::fs::read_to_string(out.join("trial.json")).unwrap()).unwrap();
    (csv, json)
}

#[test]
fn a_trial_is_reproducible_and_its_worst_runs_re_run_alone() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (csv, json) = trial(a.path());
    let (again, _) = trial(b.path());
    assert_eq!(
        csv, again,
        "the same seed must give a byte-identical trial.csv"
    );
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 1 + 6, "a header and one row per run");
    let header: Vec<&str> = rows[0].split(',').collect();
    for mode in ["adaptive", "proportional", "none"] {
        let spread = &json["spread"][mode];
        assert_eq!(spread["max_speed_mps"]["n"], 6, "{mode}: {spread}");
        let p = |q: &str| spread["max_speed_mps"][q].as_f64().unwrap();
        assert!(p("p5") <= p("p50") && p("p50") <= p("p95") && p("p95") <= p("max"));
        assert!(header.contains(&format!("{mode}_max_speed_mps").as_str()));
    }
    // The baselines identify nothing: no parameter figures for them.
    assert!(json["spread"]["none"]["m_err_pct"].is_null());
    // A worst run, re-run alone: the figures of its row.
    let worst = &json["worst"][0];
    let run = worst["run"].as_u64().unwrap() as usize;
    let d = tempfile::tempdir().unwrap();
    let file = repo_root().join("config/trials/population.toml");
    let o = chair(&[
        "trial",
        file.to_str().unwrap(),
        "--run",
        &run.to_string(),
        "--out",
        d.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        worst["command"]
            .as_str()
            .unwrap()
            .contains(&format!("--run {run}")),
        "{worst}"
    );
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("summary.json")).unwrap())
            .unwrap();
    let row: Vec<&str> = rows[1 + run].split(',').collect();
    let column = header
        .iter()
        .position(|h| *h == "adaptive_max_speed_mps")
        .unwrap();
    let in_row: f64 = row[column].parse().unwrap();
    let alone = s["by_mode"]["adaptive"]["safety"]["max_speed_mps"]
        .as_f64()
        .unwrap();
    assert_eq!(in_row, alone, "run {run} alone differs from its row");
    assert!(d.path().join("config/chair.toml").exists());
    // A trial file that is not one is refused clearly.
    let bad = d.path().join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nruns = 0\n").unwrap();
    let o = chair(&["trial", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.toml"), "{err}");
}

/// The adaptive assist over 50 people of the shipped population (its
/// distributions, its seed): the promises of issue 12 that it holds, checked
/// on figures the trial computes. The full trial's figures are in
/// docs/USERS.md.
#[test]
fn fifty_people_of_the_population_get_the_promised_assist() {
    let shipped =
        std::fs::read_to_string(repo_root().join("config/trials/population.toml")).unwrap();
    let fifty = shipped
        .replacen("\nruns = 1000\n", "\nruns = 50\n", 1)
        .replacen(
            "\nmodes = [\"adaptive\", \"proportional\", \"none\"]\n",
            "\nmodes = [\"adaptive\"]\n",
            1,
        );
    assert_eq!(
        fifty.len(),
        shipped.len() - 26,
        "population.toml's runs or modes line changed: update this test"
    );
    let d = tempfile::tempdir().unwrap();
    let file = d.path().join("fifty.toml");
    std::fs::write(&file, fifty).unwrap();
    let out = d.path().join("out");
    let o = chair(&[
        "trial",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("trial.json")).unwrap()).unwrap();
    let a = &json["spread"]["adaptive"];
    let at = |figure: &str, q: &str| {
        a[figure][q]
            .as_f64()
            .unwrap_or_else(|| panic!("{figure} {q}: {a}"))
    };
    assert_eq!(a["m_err_pct"]["n"], 50, "every run identifies: {a}");
    assert!(at("m_err_pct", "p95") <= 5.0, "{}", a["m_err_pct"]);
    // K within 10 % or 2 N s/m (a light chair's K is small).
    assert!(
        at("k_err_pct", "p95") <= 10.0 || at("k_err_nspm", "p95") <= 2.0,
        "{} {}",
        a["k_err_pct"],
        a["k_err_nspm"]
    );
    // People's self-selected speeds on level ground: the light feel lets them.
    assert!(
        at("level_speed_mps", "p50") >= 0.8,
        "{}",
        a["level_speed_mps"]
    );
    // Forwards only, mu M is not told from the inclinometers' offset, and
    // the controller says so; what it does identify is mu M - M b.
    assert_eq!(
        at("mu_m_identified", "max"),
        0.0,
        "{}",
        a["mu_m_identified"]
    );
    assert!(
        at("resistance_err_pct", "p95") <= 30.0,
        "{}",
        a["resistance_err_pct"]
    );
    assert!(at("drift_m", "p95") <= 0.02, "{}", a["drift_m"]);
    // Where no safety limit held the assist back, the slope felt like level
    // ground. (The acceptance's p5-p95 within 0.95-1.05 is the 1000-person
    // trial's, docs/USERS.md; of about 40 runs the p95 is the second worst.)
    let free = &a["effort_ratio_free"];
    assert!(at("effort_ratio_free", "n") >= 25.0, "{free}");
    assert!(
        (at("effort_ratio_free", "p50") - 1.0).abs() <= 0.02,
        "{free}"
    );
    assert!(at("effort_ratio_free", "p5") >= 0.95, "{free}");
    assert!(at("effort_ratio_free", "max") <= 1.10, "{free}");
    assert_eq!(
        at("invariants_broken", "max"),
        0.0,
        "{}",
        a["invariants_broken"]
    );
    // Backward tip (issue 17): every chair pitches by its user's setup, the
    // anti-tip rule knows it; the motors never keep the front up beyond the
    // estimator's latency (a lip at a ramp's foot bumps it up under them,
    // issue 33), and what the rule took off the assist is reported per run.
    assert!(
        // The invariant's bound (evaluation::invariants::MOTOR_LIFT_BOUND_S).
        at("motor_lift_s", "max") <= 0.1,
        "{}",
        a["motor_lift_s"]
    );
    assert!(at("max_pitch_deg", "max") < 1.0, "{}", a["max_pitch_deg"]);
    assert_eq!(
        at("tip_given_up_nm_s", "n"),
        50.0,
        "{}",
        a["tip_given_up_nm_s"]
    );
}

/// Issue 27: the same trial as 4 shards in separate processes (the index
/// from the command line and from a batch engine's variable), merged: the
/// same trial.csv and trial.parquet byte for byte and the same figures in
/// trial.json; a shard
/// run again rewrites the same files; a merge with a shard missing names it.
#[test]
fn a_trial_in_four_shards_merges_into_the_unsharded_trial() {
    let (whole, sharded) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (csv, json) = trial(whole.path());
    let file = repo_root().join("config/trials/population.toml");
    let shard = |k: usize, env: &[(&str, &str)]| {
        let spec = if env.is_empty() {
            format!("{k}/4")
        } else {
            "4".to_string()
        };
        let out = sharded.path().to_str().unwrap();
        let args = [
            "trial",
            file.to_str().unwrap(),
            "--runs",
            RUNS,
            "--shard",
            &spec,
            "--out",
            out,
        ];
        let o = system_tests::as_batch_engine(&system_tests::bin("chair"), &args, env);
        system_tests::succeeded(&o, &format!("shard {k}"));
    };
    shard(0, &[]);
    shard(1, &[("JOB_COMPLETION_INDEX", "1")]);
    shard(2, &[("SLURM_ARRAY_TASK_ID", "2")]);
    let read = |name: &str| std::fs::read(sharded.path().join(name)).unwrap();
    let before = read("shard-2-of-4.csv");
    shard(2, &[]);
    assert_eq!(
        read("shard-2-of-4.csv"),
        before,
        "a retried shard rewrites the same file"
    );
    // Shard 3 missing: the merge says so and writes nothing.
    let o = chair(&["trial", "merge", sharded.path().to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("shards missing: 3/4"), "{err}");
    assert!(!sharded.path().join("trial.csv").exists());
    // Issue 35, item 8: shard 2's description copied over shard 3's is told
    // as a copy, not as shard 3 missing.
    let merge = || chair(&["trial", "merge", sharded.path().to_str().unwrap()]);
    let at = |name: &str| sharded.path().join(name);
    std::fs::copy(at("shard-2-of-4.json"), at("shard-3-of-4.json")).unwrap();
    let err = String::from_utf8_lossy(&merge().stderr).into_owned();
    assert!(
        err.contains("shard-3-of-4.json: holds shard 2/4's description"),
        "{err}"
    );
    shard(3, &[]);
    // A shard's rows lost: the run is named with the file it belongs in.
    let rows = read("shard-3-of-4.csv");
    let header_only = rows.split(|b| *b == b'\n').next().unwrap().to_vec();
    std::fs::write(
        at("shard-3-of-4.csv"),
        [header_only, b"\n".to_vec()].concat(),
    )
    .unwrap();
    let err = String::from_utf8_lossy(&merge().stderr).into_owned();
    assert!(
        err.contains("run 3: not in ") && err.contains("shard-3-of-4.csv, whose run it is"),
        "{err}"
    );
    std::fs::write(at("shard-3-of-4.csv"), rows).unwrap();
    let o = chair(&["trial", "merge", sharded.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let merged = std::fs::read_to_string(sharded.path().join("trial.csv")).unwrap();
    assert_eq!(
        merged, csv,
        "merged shards are the unsharded trial.csv, byte for byte"
    );
    let merged_json: Value =
        serde_json::from_str(&std::fs::read_to_string(sharded.path().join("trial.json")).unwrap())
            .unwrap();
    assert_eq!(merged_json["spread"], json["spread"]);
    assert_eq!(merged_json["counts"], json["counts"]);
    assert!(sharded.path().join("trial.png").exists());
    assert_eq!(
        std::fs::read(sharded.path().join("trial.parquet")).unwrap(),
        std::fs::read(whole.path().join("trial.parquet")).unwrap(),
        "merged shards are the unsharded trial.parquet, byte for byte"
    );
}
