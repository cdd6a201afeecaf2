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
pub use launch::{Health, Launch, verdict_of};
pub use process::{Binaries, Exit, Processes};
pub use supervisor::{Action, RestartRecord, Roles, Supervisor, part_path};
pub use watch::Watch;

use anyhow::{Context, Result};
use std::path::Path;

/// The configuration a set starts from, written into `dir`: chair.toml with
/// every override applied (the services read it, no `--set` re-serialised
/// into their command lines), iceoryx2.toml and the CANopen bus description's
/// folder (`can.bus` and the EDS files beside it) copied from `config_dir`.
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
    let bus = Path::new(&chair.can.bus);
    let from = config_dir.join(bus);
    let (Some(from_dir), Some(rel_dir)) = (from.parent(), bus.parent()) else {
        anyhow::bail!("can.bus = {:?} names no file", chair.can.bus);
    };
    if !from.is_file() {
        anyhow::bail!(
            "the bus description {} (can.bus) is missing",
            from.display()
        );
    }
    let to_dir = dir.join(rel_dir);
    std::fs::create_dir_all(&to_dir).with_context(|| format!("creating {}", to_dir.display()))?;
    for entry in
        std::fs::read_dir(from_dir).with_context(|| format!("reading {}", from_dir.display()))?
    {
        let path = entry?.path();
        if path.is_file() {
            let to = to_dir.join(path.file_name().unwrap_or_default());
            std::fs::copy(&path, &to).with_context(|| format!("copying {}", path.display()))?;
        }
    }
    Ok(())
}

/// The first line of every resolved file.
pub const RESOLVED_HEADER: &str =
    "# Resolved by the supervisor: every override applied. Services of the set read this file.\n";
