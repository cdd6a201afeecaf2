//! chair-emg end to end: two conditions of synthetic EMG, the table and the chart.

use std::process::Command;

fn write(path: &std::path::Path, amplitudes: &[f64], seed: u64) {
    let s = emg::synthetic::recording(seed, amplitudes);
    let mut w = csv::Writer::from_path(path).unwrap();
    w.write_record(["time_s", "adductor", "triceps"]).unwrap();
    for i in 0..s.time_s.len() {
        w.write_record([s.time_s[i], s.grip[i], s.effort[i]].map(|v| v.to_string()))
            .unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn two_conditions_give_a_table_with_their_ratio_and_a_bar_chart() {
    let d = tempfile::tempdir().unwrap();
    let (level, uphill) = (d.path().join("level.csv"), d.path().join("uphill.csv"));
    // The first stroke of each is dropped; the next four are compared.
    write(&level, &[3.0, 0.5, 0.5, 0.5, 0.5, 0.5], 1);
    write(&uphill, &[3.0, 1.0, 1.0, 1.0, 1.0, 1.0], 2);
    let png = d.path().join("effort.png");
    let o = Command::new(env!("CARGO_BIN_EXE_chair-emg"))
        .arg(format!("level={}", level.display()))
        .arg(format!("uphill={}", uphill.display()))
        .args(["--grip", "adductor", "--effort", "triceps", "--png"])
        .arg(&png)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let row = out
        .lines()
        .find(|l| l.starts_with("| uphill |"))
        .expect(&out);
    let ratio: f64 = row.split('|').nth(5).unwrap().trim().parse().unwrap();
    assert!((ratio - 2.0).abs() < 0.1, "{row}");
    let size = std::fs::metadata(&png).unwrap().len();
    assert!(size > 5_000, "the chart is {size} bytes");
    // A missing column is named.
    let o = Command::new(env!("CARGO_BIN_EXE_chair-emg"))
        .arg(format!("level={}", level.display()))
        .args(["--grip", "thumb", "--effort", "triceps"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("no column \"thumb\""),
        "{err}"
    );
}
