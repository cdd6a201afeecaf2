//! Supervision of a set of chair services, shared by what runs on the chair
//! (`chair-supervisor`, which systemd starts) and the lab's launcher
//! (`chair run`): restart policies ([`policy`], pure), the processes and
//! their faults ([`supervisor`], on a [`process::Processes`] and a clock, so
//! tested on fake time), what is heard of the set ([`watch`]), one launch and
//! supervision loop ([`launch`]) and systemd's readiness and watchdog
//! ([`watchdog`]). Nothing here knows the simulated world.

pub mod fault;
pub mod launch;
pub mod policy;
pub mod process;
pub mod supervisor;
pub mod watch;
pub mod watchdog;

pub use fault::{ProcessFault, ProcessFaultKind};
pub use launch::Launch;
pub use process::{Binaries, Exit, Processes};
pub use supervisor::{Action, RestartRecord, Roles, Supervisor, part_path};
pub use watch::Watch;

use anyhow::{Context, Result};
use std::path::Path;

/// The configuration a set starts from, written into `dir`: chair.toml with
/// every override applied (the services read it, no `--set` re-serialised
/// into their command lines) and iceoryx2.toml copied from `config_dir`.
pub fn write_resolved(
    dir: &Path,
    config_dir: &Path,
    chair: &chair_config::ChairConfig,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let text = toml::to_string(chair).context("chair.toml as TOML")?;
    let file = dir.join("chair.toml");
    std::fs::write(&file, format!("{RESOLVED_HEADER}{text}"))
        .with_context(|| format!("writing {}", file.display()))?;
    let iox = config_dir.join("iceoryx2.toml");
    if iox.exists() {
        std::fs::copy(&iox, dir.join("iceoryx2.toml"))
            .with_context(|| format!("copying {}", iox.display()))?;
    }
    Ok(())
}

/// The first line of every resolved file.
pub const RESOLVED_HEADER: &str =
    "# Resolved by the supervisor: every override applied. Services of the set read this file.\n";
