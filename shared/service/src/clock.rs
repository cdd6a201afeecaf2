//! The one clock of the chair's processes: CLOCK_MONOTONIC, shared by every
//! process of the set (stamps and cycle logs compare across them), behind the
//! [`Clock`] the pure cycle rules are written against (tests fake it).

use onboard::time::Clock;

/// CLOCK_MONOTONIC. `lead_ns`: wake this long before an instant slept to and
/// spin on the clock until it (io's SYNC, time-triggered: the timer's
/// lateness never delays it); 0 sleeps to the instant itself.
#[derive(Debug, Clone, Copy, Default)]
pub struct Monotonic {
    pub lead_ns: u64,
}

impl Clock for Monotonic {
    fn now_ns(&self) -> u64 {
        ipc::monotonic_ns()
    }

    /// Sleep until the absolute time `t_ns` (no drift accumulates; a signal
    /// does not cut it short).
    fn sleep_until_ns(&self, t_ns: u64) {
        let wake = t_ns.saturating_sub(self.lead_ns);
        while !ipc::sleep_until_ns(wake) {}
        if self.lead_ns > 0 {
            ipc::spin_until(t_ns);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_sleeps_to_the_instant_and_never_before() {
        for lead_ns in [0, 200_000] {
            let c = Monotonic { lead_ns };
            let t = c.now_ns() + 2_000_000;
            c.sleep_until_ns(t);
            assert!(c.now_ns() >= t);
        }
        // An instant already past returns at once.
        let c = Monotonic::default();
        let before = c.now_ns();
        c.sleep_until_ns(before - 1);
    }
}
