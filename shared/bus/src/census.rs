//! The nodes of this machine, and the resources dead processes left behind.

use super::*;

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
    census(true).dead.len()
}

/// True when a sample stamped `sample_tick` is more than `max_age_ticks` behind `now_tick`.
pub fn is_stale(sample_tick: u64, now_tick: u64, max_age_ticks: u64) -> bool {
    now_tick.saturating_sub(sample_tick) > max_age_ticks
}
