//! Issue 27: the batch engines' side. tools/batch/shard started as a
//! Kubernetes Indexed Job starts it (JOB_COMPLETION_INDEX, CHAIR_SHARDS) and
//! tools/batch/chair.sbatch as a Slurm array starts it (SLURM_ARRAY_TASK_ID,
//! SLURM_ARRAY_TASK_COUNT, SLURM_CPUS_PER_TASK) each run their shard of a
//! trial; merged, both are the unsharded trial. The manifests of
//! config/batch/ agree with themselves and with the image (read with PyYAML)
//! and pass Kubernetes' schemas strictly (kubernetes-validate, offline).

use std::path::Path;
use std::process::{Command, Output};
use system_tests::{as_batch_engine, chair, repo_root, succeeded};

const RUNS: &str = "4";

/// The trial arguments every shard gets (the entrypoint adds --shard).
fn trial_args(out: &Path) -> Vec<String> {
    let file = repo_root().join("config/trials/population.toml");
    ["trial", file.to_str().unwrap(), "--runs", RUNS, "--out"]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
}

/// `script ARGS` with only `env` of the batch engines' variables set.
fn engine(script: &str, args: &[String], env: &[(&str, String)]) -> Output {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
    as_batch_engine(&repo_root().join(script), &args, &env)
}

fn merged(dir: &Path) -> Vec<u8> {
    let o = chair(&["trial", "merge", dir.to_str().unwrap()]);
    succeeded(&o, "chair trial merge");
    std::fs::read(dir.join("trial.csv")).unwrap()
}

#[test]
fn a_trial_sharded_by_kubernetes_and_by_slurm_merges_into_the_unsharded_trial() {
    let d = tempfile::tempdir().unwrap();
    let whole = d.path().join("whole");
    succeeded(
        &chair(
            &trial_args(&whole)
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>(),
        ),
        "the unsharded trial",
    );
    let expected = std::fs::read(whole.join("trial.csv")).unwrap();

    let k8s = d.path().join("k8s");
    for k in 0..2 {
        let o = engine(
            "tools/batch/shard",
            &trial_args(&k8s),
            &[
                ("JOB_COMPLETION_INDEX", k.to_string()),
                ("CHAIR_SHARDS", "2".into()),
            ],
        );
        succeeded(&o, &format!("Kubernetes pod {k}"));
        assert!(k8s.join(format!("shard-{k}-of-2.csv")).exists());
    }
    assert!(
        merged(&k8s) == expected,
        "Kubernetes' shards merged are not the unsharded trial.csv"
    );

    let slurm = d.path().join("slurm");
    for k in 0..3 {
        let o = engine(
            "tools/batch/chair.sbatch",
            &trial_args(&slurm),
            &[
                ("SLURM_ARRAY_TASK_ID", k.to_string()),
                ("SLURM_ARRAY_TASK_COUNT", "3".into()),
                ("SLURM_CPUS_PER_TASK", "1".into()),
                ("SLURM_SUBMIT_DIR", repo_root().display().to_string()),
            ],
        );
        succeeded(&o, &format!("Slurm array task {k}"));
    }
    assert!(
        merged(&slurm) == expected,
        "Slurm's shards merged are not the unsharded trial.csv"
    );
}

#[test]
fn the_shard_entrypoint_refuses_what_no_batch_engine_started() {
    let d = tempfile::tempdir().unwrap();
    let args = trial_args(d.path());
    let cases: [(&[(&str, String)], &str); 3] = [
        (&[], "the number of shards is unknown"),
        (&[("CHAIR_SHARDS", "2".into())], "no shard index"),
        (
            &[
                ("JOB_COMPLETION_INDEX", "2".into()),
                ("CHAIR_SHARDS", "2".into()),
            ],
            "K must be below N",
        ),
    ];
    for (env, says) in cases {
        let o = engine("tools/batch/shard", &args, env);
        assert!(!o.status.success(), "{env:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{env:?}: {err}");
    }
    let o = engine(
        "tools/batch/shard",
        &["sim".into()],
        &[("CHAIR_SHARDS", "2".into())],
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("only 'trial' and 'replay'"));
    assert!(
        std::fs::read_dir(d.path()).unwrap().next().is_none(),
        "nothing written"
    );
}

#[test]
fn the_kubernetes_manifests_agree_with_each_other_and_the_image() {
    let python = repo_root().join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} missing: tools/test installs PyYAML there",
        python.display()
    );
    let o = Command::new(python)
        .arg(repo_root().join("tests/python/check_batch_manifests.py"))
        .arg(repo_root())
        .output()
        .unwrap();
    succeeded(&o, "config/batch/*.yaml");
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 4);
    // And Kubernetes' own schema takes them, strictly (no field it does not know).
    let o = Command::new(repo_root().join(".venv/bin/kubernetes-validate"))
        .arg("--strict")
        .arg(repo_root().join("config/batch/trial-job.yaml"))
        .arg(repo_root().join("config/batch/trial-merge-job.yaml"))
        .output()
        .unwrap();
    succeeded(&o, "kubernetes-validate --strict");
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.matches(" passed ").count(), 2, "{out}");
}

/// tools/batch/submit-slurm against a stand-in `sbatch` (it records what it
/// is asked and answers a job id): the array of N tasks on chair.sbatch with
/// the job's arguments, then the merge of the same folder, after all of them.
#[test]
fn submit_slurm_asks_for_the_array_and_the_merge_after_it() {
    let d = tempfile::tempdir().unwrap();
    let log = d.path().join("sbatch.log");
    let fake = d.path().join("sbatch");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\necho \"$*\" >> {}\nwc -l < {} | tr -d ' '\n",
            log.display(),
            log.display()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let out = d.path().join("out");
    let path = format!("{}:{}", d.path().display(), std::env::var("PATH").unwrap());
    let o = Command::new(repo_root().join("tools/batch/submit-slurm"))
        .args([
            "3",
            "trial",
            "config/trials/population.toml",
            "--runs",
            "4",
            "--out",
        ])
        .arg(&out)
        .env("PATH", path)
        .env("CHAIR", "/opt/chair")
        .output()
        .unwrap();
    succeeded(&o, "submit-slurm");
    let asked = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = asked.lines().collect();
    assert_eq!(lines.len(), 2, "{asked}");
    assert!(
        lines[0].starts_with("--parsable --array=0-2 tools/batch/chair.sbatch trial config/trials/population.toml --runs 4 --out"),
        "{}",
        lines[0]
    );
    assert!(lines[1].contains("--dependency=afterok:1"), "{}", lines[1]);
    assert!(
        lines[1].ends_with(&format!("--wrap=/opt/chair trial merge {}", out.display())),
        "{}",
        lines[1]
    );
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("shards: job 1 (3 array tasks); merge: job 2"),
        "{said}"
    );
    // Without --out there is no folder to merge: refused before submitting.
    let o = Command::new(repo_root().join("tools/batch/submit-slurm"))
        .args(["3", "trial", "config/trials/population.toml"])
        .env("PATH", format!("{}:/usr/bin:/bin", d.path().display()))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), 2);
}
