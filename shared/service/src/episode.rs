//! A condition that comes and goes tick by tick (commands missing, a fault
//! flag), reported as episodes: once when it begins, once when it has been
//! gone for a while, with how many ticks it held. A field log then tells what
//! happened and for how long without a line per tick.

/// What changed at this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// The condition began at this tick.
    Began,
    /// It has been gone for the quiet time; it held on `ticks` ticks of the episode.
    Ended { ticks: u64 },
}

#[derive(Debug, Clone, Copy)]
pub struct Episode {
    /// Inactive this many ticks in a row ends an episode.
    quiet_ticks: u64,
    active_ticks: u64,
    last_active: Option<u64>,
}

impl Episode {
    pub fn new(quiet_ticks: u64) -> Self {
        Self {
            quiet_ticks: quiet_ticks.max(1),
            active_ticks: 0,
            last_active: None,
        }
    }

    /// Whether the condition holds at `tick` (ticks increasing, possibly skipping).
    pub fn observe(&mut self, active: bool, tick: u64) -> Option<Edge> {
        if active {
            self.active_ticks += 1;
            let began = self.last_active.is_none();
            self.last_active = Some(tick);
            return began.then_some(Edge::Began);
        }
        let last = self.last_active?;
        if tick.saturating_sub(last) < self.quiet_ticks {
            return None;
        }
        let ticks = self.active_ticks;
        self.active_ticks = 0;
        self.last_active = None;
        Some(Edge::Ended { ticks })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_is_told_once_at_its_start_and_once_after_its_quiet_time() {
        let mut e = Episode::new(100);
        let pattern = |t: u64| (10..20).contains(&t) || t == 60 || (300..305).contains(&t);
        let edges: Vec<(u64, Edge)> = (0..500)
            .filter_map(|t| e.observe(pattern(t), t).map(|edge| (t, edge)))
            .collect();
        assert_eq!(
            edges,
            [
                (10, Edge::Began),
                // A flicker at 60 belongs to the same episode.
                (160, Edge::Ended { ticks: 11 }),
                (300, Edge::Began),
                (404, Edge::Ended { ticks: 5 }),
            ]
        );
    }
}
