//! A real person at the rims: a SmartWheel recording nobody here made
//! (Kinetics Toolkit's overground propulsion sample, data/pushrim/) on both
//! rims of the shipped chair, against the person's own distance on their own
//! chair; the simulated person fitted to it; the other recordings' people on
//! the chair too.

use serde_json::Value;
use std::path::Path;
use system_tests::{chair, repo_root, sim};

const RECORD: &str = "data/pushrim/kineticstoolkit/sample_swl_overground_propulsion_withrubber.csv";

/// A run's `ticks*.csv` as (t_s, x_m, v_mps, slope_deg) rows.
fn path_of(file: &Path) -> Vec<[f64; 4]> {
    let mut rows = csv::Reader::from_path(file).unwrap();
    let h = rows.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (t, x, v, s) = (col("t_s"), col("x_m"), col("v_mps"), col("slope_deg"));
    rows.records()
        .map(|r| {
            let r = r.unwrap();
            [t, x, v, s].map(|i| r[i].parse::<f64>().unwrap())
        })
        .collect()
}

/// The cells of `analysed`'s row: `["", record, pushes, cadence, push time,
/// angle, peak, mean, rate of rise, steepest 10 ms, speed, distance, work, ""]`.
const SPEED: usize = 10;
const DISTANCE: usize = 11;

/// `chair pushrim analyse` of one record, as JSON-like numbers from its table row.
fn analysed(path: &Path) -> Vec<String> {
    let o = chair(&["pushrim", "analyse", &format!("r={}", path.display())]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let row = out
        .lines()
        .find(|l| l.starts_with("| r |"))
        .unwrap_or_else(|| panic!("{out}"))
        .to_string();
    row.split('|').map(|c| c.trim().to_string()).collect()
}

/// The median of a `p50 (p5-p95)` cell, or the number of a plain one.
fn median(cell: &str) -> f64 {
    cell.split_whitespace().next().unwrap().parse().unwrap()
}

fn all_held(s: &Value, mode: &str) {
    let inv = s["by_mode"][mode]["invariants"].as_object().unwrap();
    for (name, i) in inv {
        assert_eq!(i["held"], true, "{mode}: invariant {name} broke: {i}");
    }
}

/// The person rolled 27.6 m on their own chair (the wheel angle of the same
/// file); their push on the shipped chair, assisted, within 15 % of that;
/// without assist the heavy chair it would be.
#[test]
fn the_recorded_push_takes_the_assisted_chair_as_far_as_the_person_went() {
    let d = tempfile::tempdir().unwrap();
    let record = repo_root().join(RECORD);
    let own = analysed(&record);
    let own_distance_m = median(&own[DISTANCE]);
    assert!((27.0..28.0).contains(&own_distance_m), "{own:?}");
    let s = sim("real-push-level", d.path(), &[]);
    for mode in ["adaptive", "proportional", "none"] {
        all_held(&s, mode);
    }
    let distance = |file: &str| path_of(&d.path().join(file)).last().unwrap()[1];
    let adaptive = distance("ticks.csv");
    let none = distance("ticks-none.csv");
    assert!(
        (adaptive / own_distance_m - 1.0).abs() <= 0.15,
        "assisted {adaptive:.1} m against the person's own {own_distance_m:.1} m"
    );
    assert!(
        none < 0.4 * own_distance_m,
        "without assist the chair is heavy: {none:.1} m"
    );
    // The analysis of the run sees the record's pushes and the chair's distance.
    let run = analysed(&d.path().join("ticks.csv"));
    assert_eq!(run[2], own[2], "the same pushes: {run:?} {own:?}");
    assert!((median(&run[DISTANCE]) - adaptive).abs() < 0.1);
}

/// Level ground, then up 4 degrees from 10 m: assisted, the push rolls on
/// the slope as the same push rolls on level ground at the same moments
/// (within 10 %; the recorded person slows over the record either way);
/// without assist it never gets there.
#[test]
fn up_a_slope_the_recorded_push_rolls_as_on_level_ground() {
    let d = tempfile::tempdir().unwrap();
    let (up, flat) = (d.path().join("up"), d.path().join("flat"));
    let s = sim("real-push-slope", &up, &[]);
    for mode in ["adaptive", "proportional", "none"] {
        all_held(&s, mode);
    }
    sim("real-push-level", &flat, &[]);
    let (slope_run, level_run) = (
        path_of(&up.join("ticks.csv")),
        path_of(&flat.join("ticks.csv")),
    );
    let on_slope_from = slope_run
        .iter()
        .find(|r| r[3] > 3.99)
        .expect("the chair reaches the slope")[0];
    let mean_from = |rows: &[[f64; 4]]| {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r[0] >= on_slope_from + 3.0)
            .map(|r| r[2])
            .collect();
        assert!(v.len() > 500, "{} ticks on the slope", v.len());
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (up_mps, level_mps) = (mean_from(&slope_run), mean_from(&level_run));
    assert!(
        (up_mps / level_mps - 1.0).abs() <= 0.10,
        "on the slope {up_mps:.3} m/s, the same push on level ground {level_mps:.3} m/s"
    );
    let none = path_of(&up.join("ticks-none.csv"));
    assert!(
        none.iter().all(|r| r[3] < 0.5),
        "the unassisted push reached the slope"
    );
}

/// The other recordings' people (a start, cruise and braked stop; four of
/// them), each with their own mass as identified, on the chair: their
/// distance within 20 % of their own.
#[test]
fn other_recorded_people_go_about_as_far_on_the_chair_as_on_their_own() {
    let d = tempfile::tempdir().unwrap();
    for (file, mass_kg) in [("sample_sw_csvtxt.csv", 91.0), ("smartwheel.csv", 61.0)] {
        let record = repo_root().join("data/pushrim/kineticstoolkit").join(file);
        let own_distance_m = median(&analysed(&record)[DISTANCE]);
        let out = d.path().join(file);
        let path = format!("scenario.user.path={:?}", record.display().to_string());
        let mass = format!("chair.mass_kg={mass_kg}");
        let s = sim(
            "real-push-level",
            &out,
            &[
                "--set",
                &path,
                "--set",
                "scenario.duration_s=66.0",
                "--set",
                &mass,
            ],
        );
        all_held(&s, "adaptive");
        let assisted = path_of(&out.join("ticks.csv")).last().unwrap()[1];
        assert!(
            (assisted / own_distance_m - 1.0).abs() <= 0.20,
            "{file}: assisted {assisted:.1} m against their own {own_distance_m:.1} m"
        );
    }
}

/// The simulated person (`propulsion`) fitted to the record, on the
/// record's own chair at its speed: cadence, push time, peak and mean Mz each
/// within 20 % of the real record's, analysed the same way.
#[test]
fn the_simulated_person_pushes_like_the_recorded_one() {
    let d = tempfile::tempdir().unwrap();
    sim("recorded-person-model", d.path(), &[]);
    let real = analysed(&repo_root().join(RECORD));
    let model = analysed(&d.path().join("ticks.csv"));
    // Columns: | name | pushes | cadence | push time | angle | peak | mean | rise | speed | distance | work |
    for (col, what) in [
        (3, "cadence"),
        (4, "push time"),
        (6, "peak Mz"),
        (7, "mean Mz"),
    ] {
        let (r, m) = (median(&real[col]), median(&model[col]));
        assert!(
            (m / r - 1.0).abs() <= 0.20,
            "{what}: model {m} against the record's {r}\nreal {real:?}\nmodel {model:?}"
        );
    }
    // Its cruise after the first pushes is at the record's speed.
    let rows = path_of(&d.path().join("ticks.csv"));
    let cruise: Vec<f64> = rows.iter().filter(|r| r[0] >= 20.0).map(|r| r[2]).collect();
    let v = cruise.iter().sum::<f64>() / cruise.len() as f64;
    assert!(
        (v / median(&real[SPEED]) - 1.0).abs() <= 0.10,
        "cruise {v:.2} m/s"
    );
}
