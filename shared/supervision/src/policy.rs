//! A service's restart policy (pure: every instant is given, so it is tested
//! on fake time): restart never, on failure or always; at most
//! `max_restarts` within `window_s`; before each restart a backoff of
//! `backoff_ms`, doubled for every restart already in the window.

use chair_config::{Restart, RestartPolicy};
use std::time::Duration;

/// What to do about a service that exited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Start it again at `at_ns`, `backoff` after its exit.
    Restart { at_ns: u64, backoff: Duration },
    /// Its policy does not restart it (never; on-failure after a clean exit).
    NotRestarted,
    /// It exited again with `max_restarts` restarts already in the window.
    BudgetSpent { max_restarts: u32, window_s: f64 },
    /// A stop is under way: nothing is started any more.
    Stopping,
}

impl Decision {
    pub fn restarts(&self) -> bool {
        matches!(self, Self::Restart { .. })
    }
}

/// One service's restarts so far, under its policy.
#[derive(Debug, Clone)]
pub struct RestartBudget {
    policy: RestartPolicy,
    /// When each restart within the window was decided.
    restarts_ns: Vec<u64>,
}

impl RestartBudget {
    pub fn new(policy: RestartPolicy) -> Self {
        Self {
            policy,
            restarts_ns: Vec::new(),
        }
    }

    /// A policy that never restarts (services the set does not restart).
    pub fn never() -> Self {
        Self::new(RestartPolicy {
            restart: Restart::Never,
            max_restarts: 0,
            window_s: 0.0,
            backoff_ms: 0.0,
        })
    }

    /// The service exited at `now_ns`, `failed` (a non-zero status or a
    /// signal) or cleanly.
    pub fn on_exit(&mut self, failed: bool, now_ns: u64, stopping: bool) -> Decision {
        if stopping {
            return Decision::Stopping;
        }
        let wanted = match self.policy.restart {
            Restart::Never => false,
            Restart::OnFailure => failed,
            Restart::Always => true,
        };
        if !wanted {
            return Decision::NotRestarted;
        }
        let window_ns = (self.policy.window_s * 1e9) as u64;
        self.restarts_ns
            .retain(|t| now_ns.saturating_sub(*t) <= window_ns);
        let used = self.restarts_ns.len() as u32;
        if used >= self.policy.max_restarts {
            return Decision::BudgetSpent {
                max_restarts: self.policy.max_restarts,
                window_s: self.policy.window_s,
            };
        }
        let backoff = Duration::from_secs_f64(
            (self.policy.backoff_ms * 2f64.powi(used as i32)).max(0.0) * 1e-3,
        );
        self.restarts_ns.push(now_ns);
        Decision::Restart {
            at_ns: now_ns + backoff.as_nanos() as u64,
            backoff,
        }
    }

    /// Restarts within the window as of the last exit.
    pub fn used(&self) -> usize {
        self.restarts_ns.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn on_failure(max_restarts: u32) -> RestartBudget {
        RestartBudget::new(RestartPolicy {
            restart: Restart::OnFailure,
            max_restarts,
            window_s: 60.0,
            backoff_ms: 50.0,
        })
    }

    #[test]
    fn the_backoff_doubles_with_every_restart_in_the_window() {
        let mut b = on_failure(5);
        let mut backoffs = Vec::new();
        for i in 0..4 {
            let now = 10 * S + i * S;
            match b.on_exit(true, now, false) {
                Decision::Restart { at_ns, backoff } => {
                    assert_eq!(at_ns, now + backoff.as_nanos() as u64);
                    backoffs.push(backoff.as_millis());
                }
                d => panic!("{d:?}"),
            }
        }
        assert_eq!(backoffs, [50, 100, 200, 400]);
    }

    #[test]
    fn one_exit_too_many_within_the_window_spends_the_budget() {
        let mut b = on_failure(2);
        assert!(b.on_exit(true, 0, false).restarts());
        assert!(b.on_exit(true, 30 * S, false).restarts());
        assert_eq!(
            b.on_exit(true, 59 * S, false),
            Decision::BudgetSpent {
                max_restarts: 2,
                window_s: 60.0
            }
        );
    }

    #[test]
    fn restarts_older_than_the_window_are_forgotten_and_the_backoff_shrinks_again() {
        let mut b = on_failure(2);
        b.on_exit(true, 0, false);
        b.on_exit(true, 30 * S, false);
        // 61 s after the first: only the second is within the window.
        match b.on_exit(true, 61 * S, false) {
            Decision::Restart { backoff, .. } => assert_eq!(backoff.as_millis(), 100),
            d => panic!("{d:?}"),
        }
        assert_eq!(b.used(), 2);
        // Long after: the window is empty, the first backoff again.
        match b.on_exit(true, 1000 * S, false) {
            Decision::Restart { backoff, .. } => assert_eq!(backoff.as_millis(), 50),
            d => panic!("{d:?}"),
        }
    }

    #[test]
    fn each_policy_restarts_what_it_says() {
        let mut never = RestartBudget::never();
        assert_eq!(never.on_exit(true, 0, false), Decision::NotRestarted);
        let mut on_fail = on_failure(5);
        assert_eq!(on_fail.on_exit(false, 0, false), Decision::NotRestarted);
        assert!(on_fail.on_exit(true, 0, false).restarts());
        let mut always = RestartBudget::new(RestartPolicy {
            restart: Restart::Always,
            max_restarts: 1,
            window_s: 10.0,
            backoff_ms: 0.0,
        });
        assert_eq!(
            always.on_exit(false, 0, false),
            Decision::Restart {
                at_ns: 0,
                backoff: Duration::ZERO
            }
        );
    }

    #[test]
    fn nothing_is_restarted_once_a_stop_began() {
        let mut b = on_failure(5);
        assert_eq!(b.on_exit(true, 0, true), Decision::Stopping);
        assert_eq!(b.used(), 0, "a stop spends no restart");
    }
}
