//! What a recording file holds for certain, for its progress file.

/// The ticks the file holds for certain: from the first tick of any topic to
/// the newest tick every per-tick topic has reached (the topics are drained
/// one after another, so the newest of one can be ahead of another's). A
/// topic silent for over a second is down (its service was killed), not
/// behind, and does not hold the others back.
pub struct Written {
    first: Option<u64>,
    /// Newest tick of truth, sensors, estimate, command, control.
    newest: [Option<u64>; 5],
    down_after_ticks: u64,
}

impl Written {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            first: None,
            newest: [None; 5],
            down_after_ticks: rate_hz.max(1.0) as u64,
        }
    }

    pub fn see(&mut self, s: &service::recorder::Sample) {
        use service::recorder::Sample as S;
        let topic = match s {
            S::Truth(_) => 0,
            S::Sensors(_) => 1,
            S::Estimate(_) => 2,
            S::Command(_) => 3,
            S::Control(_) => 4,
            S::Timing(_) | S::Health(_) => return,
        };
        let t = s.tick();
        self.first = Some(self.first.map_or(t, |f| f.min(t)));
        self.newest[topic] = Some(self.newest[topic].map_or(t, |n| n.max(t)));
    }

    pub fn span(&self) -> Option<[u64; 2]> {
        let first = self.first?;
        let newest = self.newest.iter().flatten().copied().max()?;
        let all = self
            .newest
            .iter()
            .flatten()
            .copied()
            .filter(|t| t + self.down_after_ticks >= newest)
            .min()?;
        Some([first, all])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{Estimate, Header, Message, PlantTruth};
    use service::recorder::Sample;

    fn truth(t: u64) -> Sample {
        Sample::Truth(PlantTruth {
            header: Header::new(PlantTruth::VERSION, t, 0),
            ..Default::default()
        })
    }

    fn estimate(t: u64) -> Sample {
        Sample::Estimate(Estimate {
            header: Header::new(Estimate::VERSION, t, 0),
            ..Default::default()
        })
    }

    #[test]
    fn the_file_holds_for_certain_what_every_live_topic_has_reached() {
        let mut w = Written::new(100.0);
        assert_eq!(w.span(), None);
        for t in 5..=50 {
            w.see(&truth(t));
        }
        for t in 5..=40 {
            w.see(&estimate(t));
        }
        // The estimate lags: only up to tick 40 is every topic in.
        assert_eq!(w.span(), Some([5, 40]));
        // The estimator died: after a second of silence it holds nobody back.
        for t in 51..=200 {
            w.see(&truth(t));
        }
        assert_eq!(w.span(), Some([5, 200]));
    }
}
