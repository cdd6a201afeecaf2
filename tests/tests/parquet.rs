//! Issue 27: results as Parquet beside CSV. A run's ticks.parquet and a
//! trial's trial.parquet, read back with the stock pyarrow (installed by
//! tools/test into .venv), hold the CSV's columns and values exactly, and
//! docs/DATA.md lists the schema the files are written with.

use std::path::Path;
use std::process::Command;
use system_tests::{chair, repo_root, sim};

/// pyarrow's verdict on `parquet` against `csv` (tests/python/check_parquet.py).
fn read_back(parquet: &Path, csv: &Path) -> String {
    let python = repo_root().join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} missing: tools/test installs pyarrow there",
        python.display()
    );
    let o = Command::new(python)
        .arg(repo_root().join("tests/python/check_parquet.py"))
        .arg(parquet)
        .arg(csv)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{} does not read back as {}:\n{out}{}",
        parquet.display(),
        csv.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

#[test]
fn a_runs_ticks_parquet_reads_back_with_pyarrow_as_its_ticks_csv() {
    let d = tempfile::tempdir().unwrap();
    sim("hands-free-hold", d.path(), &[]);
    for name in ["ticks", "ticks-proportional"] {
        let (parquet, csv) = (
            d.path().join(format!("{name}.parquet")),
            d.path().join(format!("{name}.csv")),
        );
        let out = read_back(&parquet, &csv);
        // The record's integer fields keep their types: ticks, encoder counts, flags.
        for kind in ["uint64", "int32", "uint32", "uint8", "double"] {
            assert!(out.contains(kind), "{name}: no {kind} column: {out}");
        }
    }
}

#[test]
fn a_trials_parquet_reads_back_with_pyarrow_as_its_trial_csv() {
    let d = tempfile::tempdir().unwrap();
    let file = repo_root().join("config/trials/population.toml");
    let o = chair(&[
        "trial",
        file.to_str().unwrap(),
        "--runs",
        "3",
        "--out",
        d.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = read_back(&d.path().join("trial.parquet"), &d.path().join("trial.csv"));
    assert!(out.starts_with("ok 3 rows"), "{out}");
}

#[test]
fn docs_data_md_lists_the_schema_the_files_are_written_with() {
    let o = chair(&["schema"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let tables = String::from_utf8(o.stdout).unwrap();
    let doc = std::fs::read_to_string(repo_root().join("docs/DATA.md")).unwrap();
    let block = doc
        .split_once("<!-- begin: chair schema")
        .and_then(|(_, rest)| rest.split_once("<!-- end: chair schema -->"))
        .map(|(block, _)| block)
        .expect("docs/DATA.md has the schema's marks");
    assert!(
        block.contains(&tables),
        "docs/DATA.md's schema is out of date: run `chair schema --doc docs/DATA.md`"
    );
}
