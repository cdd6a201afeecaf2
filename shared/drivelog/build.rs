//! The build's version, for the drive log's header: `git describe` of the
//! checkout (with -dirty for uncommitted changes), or the package version
//! outside a git checkout.
use std::process::Command;

fn main() {
    let describe = Command::new("git")
        .args(["describe", "--always", "--dirty", "--tags"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty());
    let version = describe.unwrap_or_else(|| {
        format!(
            "{} (no git)",
            std::env::var("CARGO_PKG_VERSION").unwrap_or_default()
        )
    });
    println!("cargo:rustc-env=CHAIR_BUILD={version}");
    // A new commit or a change to the index makes another version.
    for f in ["../../.git/HEAD", "../../.git/index"] {
        println!("cargo:rerun-if-changed={f}");
    }
}
