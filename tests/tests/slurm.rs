//! Issue 39: the trial array under a running Slurm. A one-node cluster
//! (munged, slurmctld, slurmd: `tools/batch/local-slurm`, as the calling
//! user, in a temporary folder) takes the trial through
//! `tools/batch/submit-slurm` as a user gives it; one array task is killed
//! while it runs and requeued (`scontrol requeue`, what an operator or a
//! lost node does), runs again, and the merge runs only after every task
//! has succeeded. The merged trial.csv and trial.parquet are the unsharded
//! trial's, byte for byte. Where Slurm cannot start, the test fails.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use system_tests::{bin, chair, repo_root, succeeded};

/// The cluster, torn down however the test ends.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn up(dir: &Path) -> Self {
        let o = Command::new(repo_root().join("tools/batch/local-slurm"))
            .arg("up")
            .arg(dir)
            .output()
            .expect("run tools/batch/local-slurm");
        let cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
        };
        succeeded(&o, "a one-node Slurm (tools/batch/local-slurm up)");
        cluster
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn run(&self, program: &str, args: &[&str]) -> Output {
        self.command(program)
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("{program}: {e}"))
    }

    /// `scontrol show job ID`'s `KEY=value`, if the job is known.
    fn job_field(&self, id: &str, key: &str) -> Option<String> {
        let o = self.run("scontrol", &["show", "job", id]);
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        text.split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{key}=")).map(str::to_string))
    }

    /// Wait until job `id` is in one of `states`, telling the logs if not
    /// within `limit`.
    fn wait_state(&self, id: &str, states: &[&str], limit: Duration) -> String {
        let start = Instant::now();
        loop {
            if let Some(s) = self.job_field(id, "JobState")
                && states.contains(&s.as_str())
            {
                return s;
            }
            if start.elapsed() > limit {
                panic!(
                    "job {id} not {states:?} within {limit:?} (now {:?}); {}",
                    self.job_field(id, "JobState"),
                    self.logs()
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for name in ["slurmctld.log", "slurmd.log"] {
            let text = std::fs::read_to_string(self.dir.join("log").join(name)).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            s += &format!(
                "\n--- {name}:\n{}",
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
        s
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(repo_root().join("tools/batch/local-slurm"))
            .arg("down")
            .arg(&self.dir)
            .output();
    }
}

/// The `chair` process of array `job`'s task `task`, if it runs (read from
/// its environment: the three tasks' command lines are the same).
fn shard_process(job: &str, task: u32) -> Option<i32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_str()?.parse().ok()?;
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        let argv0 = cmd.split(|b| *b == 0).next()?;
        if !argv0.ends_with(b"/chair") {
            return None;
        }
        let env = std::fs::read(format!("/proc/{pid}/environ")).ok()?;
        let vars: Vec<&[u8]> = env.split(|b| *b == 0).collect();
        let has = |kv: String| vars.contains(&kv.as_bytes());
        (has(format!("SLURM_ARRAY_JOB_ID={job}")) && has(format!("SLURM_ARRAY_TASK_ID={task}")))
            .then_some(pid)
    })
}

#[test]
fn a_trial_array_under_slurm_with_a_task_requeued_merges_into_the_unsharded_trial() {
    let tmp = tempfile::tempdir().unwrap();
    let cluster = Cluster::up(&tmp.path().join("slurm"));
    let out = tmp.path().join("trial");
    // The population trial's people, 20 s each (a debug build's runs).
    let population =
        std::fs::read_to_string(repo_root().join("config/trials/population.toml")).unwrap();
    assert!(
        population.contains("\nduration_s = 117.0\n"),
        "the population trial's length"
    );
    let trial = tmp.path().join("short.toml");
    std::fs::write(
        &trial,
        population.replace("\nduration_s = 117.0\n", "\nduration_s = 20.0\n"),
    )
    .unwrap();
    let args = ["trial", trial.to_str().unwrap(), "--runs", "6", "--out"];

    // Three array tasks of two people each, on a node that runs two at once.
    let o = cluster
        .command(
            repo_root()
                .join("tools/batch/submit-slurm")
                .to_str()
                .unwrap(),
        )
        .arg("3")
        .args(args)
        .arg(&out)
        .env("CHAIR", bin("chair"))
        .output()
        .unwrap();
    succeeded(&o, "tools/batch/submit-slurm");
    let told = String::from_utf8_lossy(&o.stdout).into_owned();
    // "shards: job A (3 array tasks); merge: job M (after all succeed)"
    let ids: Vec<&str> = told
        .split("job ")
        .skip(1)
        .filter_map(|s| s.split([' ', '(']).next())
        .collect();
    assert_eq!(ids.len(), 2, "{told}");
    let (array, merge) = (ids[0], ids[1]);

    // The last task waits for a free slot. Once its shard runs, it is
    // stopped there (so it is surely killed mid-run), then requeued: Slurm
    // kills it and runs it again from the start.
    let last = format!("{array}_2");
    let start = Instant::now();
    let shard = loop {
        if let Some(pid) = shard_process(array, 2) {
            break pid;
        }
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "task {last}'s shard never ran; {}",
            cluster.logs()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // SAFETY: a plain signal to a process of ours.
    assert_eq!(
        unsafe { libc::kill(shard, libc::SIGSTOP) },
        0,
        "stop {shard}"
    );
    assert_eq!(
        cluster.job_field(&last, "JobState").as_deref(),
        Some("RUNNING"),
        "task {last} with its shard stopped"
    );
    let o = cluster.run("scontrol", &["requeue", &last]);
    succeeded(&o, "scontrol requeue");
    // Slurm holds a requeued job back two minutes (its EligibleTime), once
    // it is pending again; the operator lets it go at once.
    cluster.wait_state(&last, &["PENDING"], Duration::from_secs(60));
    let begin = format!("jobid={last}");
    let o = cluster.run("scontrol", &["update", &begin, "StartTime=now"]);
    succeeded(&o, "scontrol update StartTime=now");
    let merged = cluster.wait_state(
        merge,
        &["COMPLETED", "FAILED", "CANCELLED", "TIMEOUT"],
        Duration::from_secs(600),
    );
    assert_eq!(merged, "COMPLETED", "the merge: {}", cluster.logs());
    for k in 0..3 {
        let task = format!("{array}_{k}");
        assert_eq!(
            cluster.job_field(&task, "JobState").as_deref(),
            Some("COMPLETED"),
            "task {task}"
        );
    }
    assert_eq!(
        cluster.job_field(&last, "Restarts").as_deref(),
        Some("1"),
        "the killed task was requeued once and ran again"
    );

    let whole = tmp.path().join("whole");
    let whole_args: Vec<&str> = args
        .iter()
        .copied()
        .chain([whole.to_str().unwrap()])
        .collect();
    succeeded(&chair(&whole_args), "the unsharded trial");
    for name in ["trial.csv", "trial.parquet"] {
        assert!(
            std::fs::read(out.join(name)).unwrap() == std::fs::read(whole.join(name)).unwrap(),
            "{name}: Slurm's merged trial is not the unsharded one"
        );
    }
}
