//! The nodes of this machine, and the resources dead processes left behind.

use super::*;
use std::path::Path;

/// Nodes of this machine, as iceoryx2 sees them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NodeCensus {
    pub alive: Vec<String>,
    pub dead: Vec<String>,
}

/// List every node; with `cleanup`, remove the resources of the dead ones.
pub fn census(cleanup: bool) -> NodeCensus {
    let mut out = NodeCensus::default();
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        match state {
            NodeState::Alive(view) => out.alive.push(node_label(view.details())),
            NodeState::Dead(view) => {
                let label = node_label(view.details());
                let named = view.details().is_some();
                out.dead.push(label.clone());
                if cleanup && let Err(e) = view.try_remove_stale_resources() {
                    // A node killed while being created has no details and
                    // cannot be cleaned by iceoryx2; it holds nothing of ours.
                    if named {
                        tracing::warn!(node = %label, error = ?e, "could not remove a dead node's resources");
                    } else {
                        tracing::debug!(error = ?e, "could not remove a half-created dead node");
                    }
                }
            }
            _ => {}
        }
        CallbackProgression::Continue
    });
    out
}

fn node_label(details: &Option<iceoryx2::node::NodeDetails>) -> String {
    details
        .as_ref()
        .map(|d| d.name().as_str().to_string())
        .unwrap_or_else(|| "(unnamed)".into())
}

/// Remove what dead processes left behind; returns how many dead nodes were found.
pub fn cleanup_dead_nodes() -> usize {
    remove_abandoned_segments(Path::new("/dev/shm"), ABANDONED_AFTER);
    census(true).dead.len()
}

/// A segment still write-only this long after it was made was abandoned.
const ABANDONED_AFTER: Duration = Duration::from_secs(10);

/// iceoryx2 0.10 creates a shared-memory segment write-only and opens its
/// permissions once it is initialised. A process killed in between (a
/// SIGKILLed launcher takes its children down while they start) leaves it
/// write-only for good, and the stale-resource cleanup then waits forever
/// to open it (seen here: a launcher stuck 3 minutes in `cleanup_dead_nodes`,
/// freed by removing the one write-only `.connection` file). A live creator
/// initialises its segment within microseconds, so an `iox2_` segment that is
/// write-only after `min_age` is removed. Returns how many were.
pub fn remove_abandoned_segments(dir: &Path, min_age: Duration) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        if !name.to_string_lossy().starts_with("iox2_") {
            continue;
        }
        let Ok(meta) = entry.metadata() else { continue };
        let write_only = meta.permissions().mode() & 0o777 == 0o200;
        let old = meta
            .modified()
            .ok()
            .and_then(|m| m.elapsed().ok())
            .is_some_and(|age| age >= min_age);
        if meta.is_file() && write_only && old && std::fs::remove_file(entry.path()).is_ok() {
            tracing::warn!(segment = %name.to_string_lossy(), "removed a shared-memory segment a dead process left half made");
            removed += 1;
        }
    }
    removed
}

/// True when a sample stamped `sample_tick` is more than `max_age_ticks` behind `now_tick`.
pub fn is_stale(sample_tick: u64, now_tick: u64, max_age_ticks: u64) -> bool {
    now_tick.saturating_sub(sample_tick) > max_age_ticks
}
