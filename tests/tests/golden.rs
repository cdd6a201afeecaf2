//! Golden-CSV regression of `paper-estimation`: the signals that matter, every
//! tick, against `tests/golden/paper-estimation.csv`. Any change of physics,
//! estimator, controller or noise shows here. After an intended change,
//! regenerate with
//!
//!     UPDATE_GOLDEN=1 cargo nextest run -p system-tests -E 'test(golden)'
//!
//! and commit the new file with the change that caused it.

use system_tests::{repo_root, sim};

const COLUMNS: &[&str] = &[
    "tick",
    "t_s",
    "x_m",
    "v_mps",
    "slope_deg",
    "incl1_deg",
    "slope_est_deg",
    "slope_raw_deg",
    "slope_kf_deg",
    "accel_est_mps2",
    "speed_est_mps",
    "x_d_m",
    "m_hat_kg",
    "k_hat_nspm",
    "mu_m_hat_kg",
    "cmd_tau_m_left_nm",
    "cmd_tau_m_right_nm",
    "cmd_brake",
    "safety_state",
];

fn select(path: &std::path::Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().clone();
    let idx: Vec<usize> = COLUMNS
        .iter()
        .map(|c| {
            header
                .iter()
                .position(|h| h == *c)
                .unwrap_or_else(|| panic!("no column {c}"))
        })
        .collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            idx.iter().map(|&i| rec[i].to_string()).collect()
        })
        .collect()
}

#[test]
fn golden_paper_estimation_ticks_are_unchanged() {
    let d = tempfile::tempdir().unwrap();
    sim("paper-estimation", d.path(), &[]);
    let now = select(&d.path().join("ticks.csv"));
    let golden_path = repo_root().join("tests/golden/paper-estimation.csv");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        // Regenerating compares nothing: under CI it would pass whatever changed.
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "UPDATE_GOLDEN is set under CI: the golden test would compare nothing; \
             regenerate the file by hand and commit it"
        );
        let mut w = csv::Writer::from_path(&golden_path).unwrap();
        w.write_record(COLUMNS).unwrap();
        for row in &now {
            w.write_record(row).unwrap();
        }
        w.flush().unwrap();
        eprintln!("regenerated {}", golden_path.display());
        return;
    }
    assert!(
        golden_path.exists(),
        "{} is missing: regenerate it (see this file's header)",
        golden_path.display()
    );
    let golden = select(&golden_path);
    assert_eq!(now.len(), golden.len(), "number of ticks changed");
    for (row, (a, b)) in now.iter().zip(&golden).enumerate() {
        for (col, (x, y)) in a.iter().zip(b).enumerate() {
            let (fx, fy): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            let same = fx == fy || (fx - fy).abs() <= 1e-12 * fx.abs().max(fy.abs());
            assert!(
                same,
                "tick {row}, column {}: now {x}, golden {y} (regenerate only if the change is intended)",
                COLUMNS[col]
            );
        }
    }
}
