//! The controller's pairing of this tick's sensor sample with its estimate:
//! wait (briefly) for the estimate of the same tick; without it, reuse the
//! last one, degraded, while it is at most `safety.estimate_max_age_ticks`
//! old; beyond that, or with none at all, the safe stop. io always gets a
//! command while the controller lives.

use super::Controller;
use crate::time::Clock;
use msgs::{ControllerTelemetry, Estimate, MotorCommand, SensorSample};
use std::time::Duration;

/// Where estimates come from (the bus in the service, a script in tests).
pub trait EstimateSource {
    type Error;
    /// The next estimate already there, if any.
    fn try_recv(&mut self) -> Result<Option<Estimate>, Self::Error>;
    /// The next estimate to arrive within `timeout`, if any.
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Estimate>, Self::Error>;
}

/// What the pairing found for a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Paired {
    /// The estimate of the sample's own tick.
    Current(Estimate),
    /// None in time: the last one, this many ticks old.
    Reused { estimate: Estimate, age_ticks: u64 },
    /// No estimate ever came.
    Nothing,
}

#[derive(Debug, Default)]
pub struct Pairing {
    last: Option<Estimate>,
}

impl Pairing {
    /// The last estimate seen, of any tick.
    pub fn last(&self) -> Option<&Estimate> {
        self.last.as_ref()
    }

    /// Take every estimate already waiting (the newest becomes the last one).
    pub fn absorb<S: EstimateSource>(&mut self, source: &mut S) -> Result<(), S::Error> {
        while let Some(e) = source.try_recv()? {
            self.last = Some(e);
        }
        Ok(())
    }

    /// Wait up to `wait` for the estimate of tick `k`; every estimate seen on
    /// the way becomes the last one. An estimate of a later tick means this
    /// tick's will never come: no more waiting.
    pub fn pair<S: EstimateSource>(
        &mut self,
        k: u64,
        wait: Duration,
        source: &mut S,
        clock: &dyn Clock,
    ) -> Result<Paired, S::Error> {
        let deadline = clock.now_ns() + wait.as_nanos() as u64;
        loop {
            // Up to this tick's estimate: looking past it would cost the
            // bus a drain of its wake-ups (a system call) before the step.
            while self.last.is_none_or(|e| e.header.tick < k) {
                match source.try_recv()? {
                    Some(e) => self.last = Some(e),
                    None => break,
                }
            }
            match self.last {
                Some(e) if e.header.tick == k => return Ok(Paired::Current(e)),
                Some(e) if e.header.tick > k => return Ok(self.reused(k)),
                _ => {}
            }
            let left = deadline.saturating_sub(clock.now_ns());
            if left == 0 {
                return Ok(self.reused(k));
            }
            if let Some(e) = source.recv_timeout(Duration::from_nanos(left))? {
                self.last = Some(e);
            }
        }
    }

    fn reused(&self, k: u64) -> Paired {
        match self.last {
            Some(e) => Paired::Reused {
                estimate: e,
                age_ticks: k.saturating_sub(e.header.tick),
            },
            None => Paired::Nothing,
        }
    }
}

/// The controller's step with what the pairing found (the safety layer
/// decides what an old or missing estimate allows).
pub fn step_paired(
    controller: &mut Controller,
    s: &SensorSample,
    paired: Paired,
) -> (MotorCommand, ControllerTelemetry) {
    match paired {
        Paired::Current(e) => controller.step(s, &e),
        Paired::Reused {
            estimate,
            age_ticks,
        } => controller.step_with_estimate_age(s, &estimate, age_ticks),
        Paired::Nothing => controller.step_with_estimate_age(s, &Estimate::default(), u64::MAX),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::chair_config;
    use msgs::{Header, Message, SafetyState};
    use std::cell::Cell;
    use std::collections::VecDeque;

    #[derive(Default)]
    struct FakeClock(Cell<u64>);

    impl Clock for FakeClock {
        fn now_ns(&self) -> u64 {
            self.0.get()
        }
        fn sleep_until_ns(&self, t_ns: u64) {
            self.0.set(self.0.get().max(t_ns));
        }
    }

    /// Estimates that arrive at scripted instants.
    struct Script<'c> {
        clock: &'c FakeClock,
        arrivals: VecDeque<(u64, Estimate)>,
    }

    impl EstimateSource for Script<'_> {
        type Error = ();
        fn try_recv(&mut self) -> Result<Option<Estimate>, ()> {
            match self.arrivals.front() {
                Some((at, _)) if *at <= self.clock.now_ns() => {
                    Ok(self.arrivals.pop_front().map(|(_, e)| e))
                }
                _ => Ok(None),
            }
        }
        fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Estimate>, ()> {
            let until = self.clock.now_ns() + timeout.as_nanos() as u64;
            match self.arrivals.front() {
                Some((at, _)) if *at <= until => {
                    self.clock.sleep_until_ns(*at);
                    Ok(self.arrivals.pop_front().map(|(_, e)| e))
                }
                _ => {
                    self.clock.sleep_until_ns(until);
                    Ok(None)
                }
            }
        }
    }

    fn estimate(tick: u64) -> Estimate {
        Estimate {
            header: Header::new(Estimate::VERSION, tick, 0),
            ..Default::default()
        }
    }

    fn sample(tick: u64) -> SensorSample {
        SensorSample {
            header: Header::new(SensorSample::VERSION, tick, 0),
            status: msgs::SensorStatus::HEALTHY,
            ..Default::default()
        }
    }

    const WAIT: Duration = Duration::from_millis(5);

    #[test]
    fn the_estimate_of_the_same_tick_is_waited_for_within_the_wait() {
        let clock = FakeClock::default();
        let mut src = Script {
            clock: &clock,
            arrivals: [(1_000_000, estimate(7))].into(),
        };
        let mut p = Pairing::default();
        let found = p.pair(7, WAIT, &mut src, &clock).unwrap();
        assert_eq!(found, Paired::Current(estimate(7)));
        assert_eq!(clock.now_ns(), 1_000_000, "no longer than it took");
    }

    #[test]
    fn an_estimate_too_late_is_not_waited_for_beyond_the_wait_and_the_last_is_reused() {
        let clock = FakeClock::default();
        let mut src = Script {
            clock: &clock,
            arrivals: [(0, estimate(6)), (9_000_000, estimate(7))].into(),
        };
        let mut p = Pairing::default();
        let found = p.pair(7, WAIT, &mut src, &clock).unwrap();
        assert_eq!(
            found,
            Paired::Reused {
                estimate: estimate(6),
                age_ticks: 1
            }
        );
        assert_eq!(clock.now_ns(), WAIT.as_nanos() as u64);
    }

    #[test]
    fn an_estimate_of_a_later_tick_ends_the_wait_at_once() {
        let clock = FakeClock::default();
        let mut src = Script {
            clock: &clock,
            arrivals: [(0, estimate(9))].into(),
        };
        let mut p = Pairing::default();
        let found = p.pair(7, WAIT, &mut src, &clock).unwrap();
        assert!(matches!(found, Paired::Reused { .. }), "{found:?}");
        assert_eq!(clock.now_ns(), 0);
    }

    /// Reused while at most `estimate_max_age_ticks` old (degraded), then
    /// the safe stop; and the safe stop with no estimate ever.
    #[test]
    fn an_estimate_too_old_gives_the_safe_stop() {
        let cfg = chair_config();
        let max_age = u64::from(cfg.safety.estimate_max_age_ticks);
        let clock = FakeClock::default();
        let mut src = Script {
            clock: &clock,
            arrivals: [(0, estimate(0))].into(),
        };
        let mut ctl = Controller::new(cfg.onboard());
        let mut p = Pairing::default();
        let first = p.pair(0, WAIT, &mut src, &clock).unwrap();
        let (c, _) = step_paired(&mut ctl, &sample(0), first);
        assert_ne!(c.safety, SafetyState::SafeStop as u8);
        for k in 1..=max_age + 1 {
            let found = p.pair(k, WAIT, &mut src, &clock).unwrap();
            assert_eq!(
                found,
                Paired::Reused {
                    estimate: estimate(0),
                    age_ticks: k
                }
            );
            let (c, _) = step_paired(&mut ctl, &sample(k), found);
            let stopped = c.safety == SafetyState::SafeStop as u8;
            assert_eq!(stopped, k > max_age, "tick {k}: safety {}", c.safety);
        }
        let mut never = Script {
            clock: &clock,
            arrivals: VecDeque::new(),
        };
        let mut fresh = Controller::new(cfg.onboard());
        let found = Pairing::default()
            .pair(0, WAIT, &mut never, &clock)
            .unwrap();
        assert_eq!(found, Paired::Nothing);
        let (c, _) = step_paired(&mut fresh, &sample(0), found);
        assert_eq!(c.safety, SafetyState::SafeStop as u8);
    }
}
