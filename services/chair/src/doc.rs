//! Measured tables written into the docs between their marks
//! (`<!-- begin: chair TOOL` ... `<!-- end: chair TOOL -->`), each with the
//! command, date, commit, machine and build it was measured with.

use anyhow::{Context, Result};
use std::path::Path;

/// Replace what is between `doc`'s marks for `tool` with a header naming
/// `command` and the measurement's circumstances, then `body`.
pub fn write_between_marks(doc: &Path, tool: &str, command: &str, body: &str) -> Result<()> {
    let text =
        std::fs::read_to_string(doc).with_context(|| format!("reading {}", doc.display()))?;
    let begin = format!("<!-- begin: chair {tool}");
    let end = format!("<!-- end: chair {tool} -->");
    let (Some(b), Some(e)) = (text.find(&begin), text.find(&end)) else {
        anyhow::bail!("{} has no {begin} ... {end} marks", doc.display());
    };
    let b = b + text[b..].find('\n').map_or(0, |n| n + 1);
    let build = if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    };
    let header = format!(
        "{command}, {}, commit {}, {} ({build} build):\n\n",
        today(),
        command_output("git", &["rev-parse", "--short", "HEAD"]),
        machine()
    );
    let out = format!("{}{header}{body}{}", &text[..b], &text[e..]);
    std::fs::write(doc, out).with_context(|| format!("writing {}", doc.display()))
}

fn command_output(cmd: &str, args: &[&str]) -> String {
    std::process::Command::new(cmd)
        .args(args)
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

fn today() -> String {
    command_output("date", &["-u", "+%Y-%m-%d"])
}

/// CPUs, model and whether under a hypervisor, from /proc/cpuinfo.
fn machine() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = info
        .lines()
        .find_map(|l| l.strip_prefix("model name"))
        .and_then(|l| l.split_once(':'))
        .map_or("unknown CPU", |(_, m)| m.trim());
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let virt = if info.contains(" hypervisor") {
        " under a hypervisor"
    } else {
        ""
    };
    format!("{cpus} x {model}{virt}")
}
