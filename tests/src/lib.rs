//! Helpers for the system tests: find the built binaries, run scenarios,
//! read their outputs.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The workspace's target folder for the profile the tests were built in.
fn target_dir() -> PathBuf {
    // .../target/<profile>/deps/<test-binary>
    let exe = std::env::current_exe().expect("current exe");
    exe.parent()
        .and_then(Path::parent)
        .expect("test binary lives in target/<profile>/deps")
        .to_path_buf()
}

/// Path of a workspace binary; panics with a hint when it was not built.
pub fn bin(name: &str) -> PathBuf {
    let p = target_dir().join(name);
    assert!(
        p.exists(),
        "{} not found: build the workspace's binaries first (tools/test runs cargo build --workspace --all-targets)",
        p.display()
    );
    p
}

pub fn repo_root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// `config/scenarios/matrix-level-push.toml` (the fault matrix's level
/// base, 6 s) lasting `duration_s`, with `extra` (TOML: `[set]`,
/// `[[faults]]`) appended, written into `dir`; returns the file.
pub fn level_push_scenario(dir: &Path, duration_s: f64, extra: &str) -> PathBuf {
    let base = std::fs::read_to_string(repo_root().join("config/scenarios/matrix-level-push.toml"))
        .expect("the matrix's level base scenario");
    assert!(
        base.contains("duration_s = 6.0"),
        "the base scenario changed"
    );
    let text = base.replace("duration_s = 6.0", &format!("duration_s = {duration_s:?}"));
    // The base has a [set] (the paper's chair): the extra's keys join it.
    let (mut set_lines, mut rest) = (String::new(), String::new());
    let mut in_set = false;
    for line in extra.lines() {
        if line.trim_start().starts_with('[') {
            in_set = line.trim() == "[set]";
            if in_set {
                continue;
            }
        }
        let to = if in_set { &mut set_lines } else { &mut rest };
        to.push_str(line);
        to.push('\n');
    }
    assert!(text.contains("\n[set]\n"), "the base scenario has a [set]");
    let text = text.replacen("\n[set]\n", &format!("\n[set]\n{set_lines}"), 1);
    let path = dir.join("scenario.toml");
    std::fs::write(&path, format!("{text}\n{rest}")).expect("write the scenario");
    path
}

/// A run's `summary.json`.
pub fn summary(out: &Path) -> Value {
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// Run `chair ARGS` with the repository's config; returns the process output.
pub fn chair(args: &[&str]) -> Output {
    Command::new(bin("chair"))
        .args(args)
        .arg("--config")
        .arg(repo_root().join("config"))
        .env("RUST_LOG", "warn")
        .output()
        .expect("run chair")
}

/// `chair sim SCENARIO --out DIR EXTRA...`, asserting success; returns summary.json.
pub fn sim(scenario: &str, out: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["sim", scenario, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = chair(&args);
    assert!(
        o.status.success(),
        "chair sim {scenario} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// A number at a dotted path (`slope.rmse_deg`, `by_mode.none.effort.rms_nm`).
pub fn num(v: &Value, path: &str) -> f64 {
    let mut cur = v;
    for part in path.split('.') {
        cur = cur
            .get(part)
            .unwrap_or_else(|| panic!("summary has no `{path}` (stopped at `{part}`)"));
    }
    cur.as_f64()
        .unwrap_or_else(|| panic!("`{path}` is not a number: {cur}"))
}

/// The invariants a mode of a run's summary broke, each with its figures.
pub fn broken_invariants(s: &Value, mode: &str) -> Vec<String> {
    s["by_mode"][mode]["invariants"]
        .as_object()
        .unwrap_or_else(|| panic!("summary has no invariants for {mode}"))
        .iter()
        .filter(|(_, i)| i["held"] != true)
        .map(|(name, i)| format!("{name}: {i}"))
        .collect()
}

/// The pid of a running process whose command line contains every `needle`.
pub fn pid_of(needle: &[&str]) -> Option<i32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_str()?.parse().ok()?;
        let cmd = String::from_utf8_lossy(&std::fs::read(format!("/proc/{pid}/cmdline")).ok()?)
            .into_owned();
        needle.iter().all(|n| cmd.contains(n)).then_some(pid)
    })
}

/// The variables batch engines give a shard (its index, the count, its cores).
pub const BATCH_ENGINE_VARS: [&str; 6] = [
    "JOB_COMPLETION_INDEX",
    "CHAIR_SHARDS",
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_CPUS_PER_TASK",
    "SLURM_SUBMIT_DIR",
];

/// `program ARGS` as a batch engine would start it: none of the engines'
/// variables but `env`; asserts success and returns the output.
pub fn as_batch_engine(program: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(program);
    cmd.args(args).env("CHAIR", bin("chair"));
    for var in BATCH_ENGINE_VARS {
        cmd.env_remove(var);
    }
    cmd.envs(env.iter().copied());
    cmd.output().expect("run under a batch engine's variables")
}

/// Assert that `o` succeeded, showing what it printed otherwise.
pub fn succeeded(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The project's Python, with the stock rerun-sdk (tools/test installs 0.36.3 in .venv).
pub fn python() -> PathBuf {
    let p = repo_root().join(".venv/bin/python");
    assert!(
        p.exists(),
        "{} missing: tools/test installs rerun-sdk 0.36.3 there",
        p.display()
    );
    p
}

/// The stock CLI receiving the viewer service's live stream on `port` into `file`.
pub fn receive_live(port: u16, file: &Path) -> std::process::Child {
    Command::new(repo_root().join(".venv/bin/rerun"))
        .args([
            "--bind",
            "127.0.0.1",
            "--port",
            &(port + 1).to_string(),
            "--save",
        ])
        .arg(file)
        .arg(format!("rerun+http://127.0.0.1:{port}/proxy"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect(".venv/bin/rerun (tools/test installs rerun-sdk 0.36.3)")
}

/// After the run: waits for the receiver to save, then reads back the
/// `/slope/estimate` ticks of `file` ([`slope_ticks`]).
pub fn live_ticks(mut receiver: std::process::Child, file: &Path) -> (String, String) {
    // The stream ends when the viewer service stops; give the CLI a moment to save.
    let deadline = Instant::now() + Duration::from_secs(20);
    while receiver.try_wait().unwrap().is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = receiver.kill();
    let _ = receiver.wait();
    slope_ticks(file)
}

/// The ticks of `/slope/estimate` in a recording, read with the stock
/// rerun-sdk: prints "COUNT ALL_EVERY_4TH BLUEPRINTS FIRST LAST"; returns
/// stdout and stderr.
pub fn slope_ticks(file: &Path) -> (String, String) {
    let script = r#"
import sys, rerun.experimental as rx
r = rx.RrdReader(sys.argv[1])
st = r.stream().collect()
df = st.reader(index="tick", contents=["/slope/estimate"]).to_pandas()
ticks = [int(t) for t, v in zip(df["tick"], df["/slope/estimate:Scalars:scalars"]) if v is not None]
print(len(ticks), all(t % 4 == 0 for t in ticks), len(r.blueprints()), min(ticks, default=-1), max(ticks, default=-1))
"#;
    let o = Command::new(python())
        .arg("-c")
        .arg(script)
        .arg(file)
        .output()
        .unwrap();
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}
