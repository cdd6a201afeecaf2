//! When the controller stops waiting (pure: every instant is given, so the
//! rules are tested on fake time). The controller is woken by the estimate
//! alone; a dead or stalled estimator wakes nobody, so by a deadline on the
//! SYNC schedule it looks at the sensors anyway and pairs them with the last
//! estimate (or commands the safe stop): io always gets a command while the
//! controller lives.
//!
//! - Real time: the deadline is the budget (half a period) after the next
//!   SYNC is due, learnt from the sensor samples' stamps ([`Due`]); before any
//!   sample, half the budget from now.
//! - Lockstep: half the budget from now, then, once the sensors are there,
//!   the whole budget again for the estimate (the pairing's wait), so an
//!   estimator that is alive is never passed over.
//! - After a tick whose estimate did not come, the real-time wait is used in
//!   lockstep too ([`InputBudget`]), so an outage lasts as long in simulated
//!   time as in wall time.
//! - No sensor sample for `silence_ns` (five periods, at least 100 ms): the
//!   sensors are reported silent, once per episode (the caller's [`Silence`]).
//!
//! [`Silence`]: crate::Silence

use ipc::Due;
use std::time::Duration;

/// How long a service waits for an input. Real time: a fixed share of the
/// period. Lockstep: the configured budget (long, so a healthy run on a busy
/// machine never loses an input) until an input is lost; then the real-time
/// wait until it is back, so an outage lasts as long in simulated time as in
/// wall time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputBudget {
    healthy: Duration,
    lost_wait: Duration,
    lost: bool,
}

impl InputBudget {
    /// `realtime_wait`: the wait in real time (and after a loss in
    /// lockstep); `lockstep_wait`: the wait in lockstep while inputs come.
    pub fn new(realtime: bool, realtime_wait: Duration, lockstep_wait: Duration) -> Self {
        Self {
            healthy: if realtime {
                realtime_wait
            } else {
                lockstep_wait
            },
            lost_wait: realtime_wait,
            lost: false,
        }
    }

    pub fn wait(&self) -> Duration {
        if self.lost {
            self.lost_wait
        } else {
            self.healthy
        }
    }

    /// Whether this cycle's input arrived.
    pub fn arrived(&mut self, arrived: bool) {
        self.lost = !arrived;
    }
}

/// The controller's waits, cycle by cycle.
#[derive(Debug, Clone)]
pub struct ControllerDeadlines {
    realtime: bool,
    budget: InputBudget,
    /// Real time: when each tick's SYNC went out (the sensor samples' stamps).
    sync_due: Due,
    next_tick: Option<u64>,
    last_sensors_ns: u64,
    silence_ns: u64,
}

/// What the controller found at a wake-up without a sensor sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoSensors {
    /// Woken before the deadline (an estimate of a tick already answered):
    /// wait again.
    Early,
    /// The deadline passed: io is late or silent; the next tick is expected.
    Late,
    /// The deadline passed and no sample for the silence bound: report it.
    Silent,
}

impl ControllerDeadlines {
    /// `period`: the chain's; `budget`: the controller's input budget;
    /// `now_ns`: the start (silence is counted from it).
    pub fn new(realtime: bool, period: Duration, budget: InputBudget, now_ns: u64) -> Self {
        Self {
            realtime,
            budget,
            sync_due: Due::new(period.as_nanos() as u64),
            next_tick: None,
            last_sensors_ns: now_ns,
            silence_ns: (period * 5).max(Duration::from_millis(100)).as_nanos() as u64,
        }
    }

    /// The tick whose sensor sample comes next, once one has come.
    pub fn next_tick(&self) -> Option<u64> {
        self.next_tick
    }

    /// How long the controller may wait for this cycle's inputs from `now_ns`.
    pub fn deadline_ns(&self, now_ns: u64) -> u64 {
        let wait_ns = self.budget.wait().as_nanos() as u64;
        match self.next_tick.and_then(|k| self.sync_due.of(k)) {
            Some(sync) if self.realtime => (sync + wait_ns).max(now_ns),
            _ => now_ns + wait_ns / 2,
        }
    }

    /// An estimate of `estimate_tick` came with no sensor sample: is its
    /// sample on its way (a tick not answered yet: io hands the sample to the
    /// estimator and to the controller one after the other, and the
    /// controller is not woken by it), worth polling for until the deadline?
    pub fn sample_on_its_way(&self, estimate_tick: u64) -> bool {
        self.next_tick.is_none_or(|k| estimate_tick >= k)
    }

    /// Woken at `woke_ns` with no sensor sample, the wait's deadline being
    /// `deadline_ns`.
    pub fn no_sensors(&mut self, woke_ns: u64, deadline_ns: u64) -> NoSensors {
        if woke_ns < deadline_ns {
            return NoSensors::Early;
        }
        self.next_tick = self.next_tick.map(|k| k + 1);
        if woke_ns.saturating_sub(self.last_sensors_ns) >= self.silence_ns {
            NoSensors::Silent
        } else {
            NoSensors::Late
        }
    }

    /// The sensor sample of `tick`, stamped `stamp_ns` (its SYNC), taken at
    /// `woke_ns`: how long to wait for its estimate.
    pub fn sensors(&mut self, tick: u64, stamp_ns: u64, woke_ns: u64) -> Duration {
        self.last_sensors_ns = woke_ns;
        self.next_tick = Some(tick + 1);
        if self.realtime {
            self.sync_due.arrived(tick, stamp_ns);
            let wait_ns = self.budget.wait().as_nanos() as u64;
            Duration::from_nanos((stamp_ns + wait_ns).saturating_sub(woke_ns))
        } else {
            self.budget.wait()
        }
    }

    /// Whether the estimate of the tick just taken came (the budget of the
    /// next wait follows from it).
    pub fn paired(&mut self, current: bool) {
        self.budget.arrived(current);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const PERIOD: Duration = Duration::from_millis(10);

    fn realtime() -> ControllerDeadlines {
        let budget = InputBudget::new(true, PERIOD / 2, Duration::from_secs(1));
        ControllerDeadlines::new(true, PERIOD, budget, 0)
    }

    fn lockstep() -> ControllerDeadlines {
        let budget = InputBudget::new(false, PERIOD / 2, Duration::from_secs(1));
        ControllerDeadlines::new(false, PERIOD, budget, 0)
    }

    #[test]
    fn real_time_waits_until_half_a_period_after_the_next_sync() {
        let mut d = realtime();
        // Before any sample: half the budget from now.
        assert_eq!(d.deadline_ns(3 * MS), 3 * MS + 5 * MS / 2);
        // Tick 7's SYNC went out at 70 ms; its sample taken at 70.3 ms.
        let wait = d.sensors(7, 70 * MS, 70 * MS + 300_000);
        // The estimate is awaited until half a period after that SYNC.
        assert_eq!(wait, Duration::from_nanos(5 * MS - 300_000));
        d.paired(true);
        // Tick 8's SYNC is due at 80 ms: the deadline is 85 ms whenever the
        // controller starts waiting (a dead estimator costs io nothing).
        assert_eq!(d.next_tick(), Some(8));
        assert_eq!(d.deadline_ns(71 * MS), 85 * MS);
        assert_eq!(d.deadline_ns(84 * MS), 85 * MS);
        // Woken late (a stall): the deadline is now.
        assert_eq!(d.deadline_ns(90 * MS), 90 * MS);
    }

    #[test]
    fn a_sample_taken_after_its_deadline_gets_no_wait_for_its_estimate() {
        let mut d = realtime();
        assert_eq!(d.sensors(0, 0, 6 * MS), Duration::ZERO);
    }

    #[test]
    fn lockstep_waits_half_the_budget_then_the_whole_budget_for_the_estimate() {
        let mut d = lockstep();
        assert_eq!(d.deadline_ns(10 * MS), 10 * MS + 500 * MS);
        // The sample is there: the estimate gets the whole budget.
        assert_eq!(d.sensors(0, 0, 11 * MS), Duration::from_secs(1));
        // Its estimate never came: from now on the real-time wait (an
        // outage lasts in simulated time what it lasts in wall time).
        d.paired(false);
        assert_eq!(d.deadline_ns(20 * MS), 20 * MS + 5 * MS / 2);
        assert_eq!(d.sensors(1, 0, 21 * MS), PERIOD / 2);
        // It is back: the long budget again.
        d.paired(true);
        assert_eq!(d.sensors(2, 0, 22 * MS), Duration::from_secs(1));
    }

    #[test]
    fn silent_sensors_are_reported_after_the_silence_bound_not_before() {
        let mut d = realtime();
        d.sensors(0, 0, 0);
        d.paired(true);
        // Woken early (an estimate of an answered tick): nothing to report.
        assert_eq!(d.no_sensors(5 * MS, 15 * MS), NoSensors::Early);
        assert_eq!(d.next_tick(), Some(1));
        // Each deadline passed without a sample moves the expected tick on.
        assert_eq!(d.no_sensors(15 * MS, 15 * MS), NoSensors::Late);
        assert_eq!(d.next_tick(), Some(2));
        assert_eq!(d.no_sensors(99 * MS, 95 * MS), NoSensors::Late);
        // 100 ms without a sample (five periods, at least 100 ms).
        assert_eq!(d.no_sensors(100 * MS, 95 * MS), NoSensors::Silent);
        // A sample again: the silence starts over.
        d.sensors(9, 90 * MS, 101 * MS);
        assert_eq!(d.no_sensors(150 * MS, 105 * MS), NoSensors::Late);
    }

    #[test]
    fn an_estimate_ahead_of_its_sample_is_worth_polling_for_an_old_one_is_not() {
        let mut d = lockstep();
        assert!(d.sample_on_its_way(0), "nothing answered yet");
        d.sensors(4, 0, 0);
        assert!(d.sample_on_its_way(5));
        assert!(!d.sample_on_its_way(4), "tick 4 is answered");
    }
}
