//! `chair report`: the paper's figures from a run, as PNG files with plots in them.

use std::process::Command;
use system_tests::{chair, repo_root, sim};

#[test]
fn chair_report_draws_the_papers_figures_from_a_run() {
    let d = tempfile::tempdir().unwrap();
    sim(
        "uphill-effort",
        d.path(),
        &["--set", "scenario.duration_s=110"],
    );
    let o = chair(&["report", d.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "fig8-estimation.png",
        "fig9-adaptive.png",
        "fig10-hands-free.png",
        "effort.png",
    ] {
        let p = d.path().join(f);
        assert!(std::fs::metadata(&p).is_ok_and(|m| m.len() > 10_000), "{f}");
        let check = Command::new(repo_root().join(".venv/bin/python"))
            .arg(repo_root().join("tests/python/has_plot.py"))
            .arg(&p)
            .output()
            .expect("tools/test makes .venv");
        assert!(
            check.status.success(),
            "{f}: {}{}",
            String::from_utf8_lossy(&check.stdout),
            String::from_utf8_lossy(&check.stderr)
        );
    }
    // A folder without a run is an error that says so.
    let e = tempfile::tempdir().unwrap();
    let o = chair(&["report", e.path().to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("ticks.csv"));
}
