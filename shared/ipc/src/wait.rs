//! How a service waits for its next input (`[ipc] wait` of chair.toml).
//!
//! - [`WaitStrategy::Event`]: sleep until the publisher's notification wakes
//!   the process. Over iceoryx2 that is a datagram on the listener's socket,
//!   so each hop pays a kernel wake-up of a sleeping process (13-30 us here),
//!   however cheap the sample itself is in shared memory.
//! - [`WaitStrategy::TimeTriggered`]: the chain is periodic, so a service
//!   knows when its input is due ([`Due`]: learnt from the arrivals against
//!   the tick numbering). It sleeps until `lead` before that (on the event
//!   too, so an early input still wakes it), then polls the shared memory
//!   (yielding the core between looks, so a producer on the same core runs)
//!   until `window` after it, and then falls back to the event wait: an
//!   input that comes late, or while the timer is late, costs no more than
//!   the event wait, plus the polling. The lead must cover the timer's own
//!   lateness to pay: waking a sleeping process costs what it costs, by
//!   timer or by event; only a process already awake takes its input at
//!   shared-memory speed.
//!
//! In lockstep there is no schedule: every input is due as soon as the chain
//! has moved on, so the time-triggered wait polls its window at once.

use std::time::Duration;

/// CLOCK_MONOTONIC, ns: the clock every process of the chain shares.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleep until the absolute CLOCK_MONOTONIC instant `t_ns` (no drift
/// accumulates). Returns false when a signal cut the sleep short (the caller
/// looks at its stop flag).
pub fn sleep_until_ns(t_ns: u64) -> bool {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    let r = unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
    r != libc::EINTR
}

/// Let timers of this process fire when asked, not up to 50 us later: the
/// kernel's default timer slack for normal (non-real-time) threads would
/// spend a time-triggered wait's whole lead (SCHED_FIFO threads have none).
pub fn tight_timers() {
    // SAFETY: PR_SET_TIMERSLACK takes the slack in ns; 1 is the smallest.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
}

/// How a service waits for its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitStrategy {
    /// Sleep until the publisher's notification (today's chain).
    #[default]
    Event,
    /// Sleep until `lead` before the input is due, poll until `window` after,
    /// then wait for the notification.
    TimeTriggered { lead: Duration, window: Duration },
}

impl WaitStrategy {
    pub fn name(self) -> &'static str {
        match self {
            Self::Event => "event",
            Self::TimeTriggered { .. } => "time-triggered",
        }
    }
}

/// When a periodic input is due: tick `k` arrives at `phase + k * period`
/// plus a lateness that is never negative, so the phase is the low envelope
/// of `arrival - k * period`. An earlier arrival lowers it at once; later
/// ones raise it slowly (1/64 of the difference per arrival), and one more
/// than half a period off for [`Due::RESET_AFTER`] arrivals in a row means the
/// schedule itself moved (io restarted): adopted as it is.
#[derive(Debug, Clone, Copy)]
pub struct Due {
    period_ns: u64,
    phase_ns: Option<i128>,
    off_schedule: u32,
}

impl Due {
    pub const RESET_AFTER: u32 = 8;

    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            phase_ns: None,
            off_schedule: 0,
        }
    }

    /// The input of `tick` arrived at `at_ns`.
    pub fn arrived(&mut self, tick: u64, at_ns: u64) {
        let seen = i128::from(at_ns) - i128::from(tick) * i128::from(self.period_ns);
        let Some(phase) = self.phase_ns else {
            self.phase_ns = Some(seen);
            return;
        };
        let late = seen - phase;
        if late <= 0 {
            self.phase_ns = Some(seen);
            self.off_schedule = 0;
        } else if late > i128::from(self.period_ns / 2) {
            self.off_schedule += 1;
            if self.off_schedule >= Self::RESET_AFTER {
                self.phase_ns = Some(seen);
                self.off_schedule = 0;
            }
        } else {
            self.phase_ns = Some(phase + late / 64);
            self.off_schedule = 0;
        }
    }

    /// When the input of `tick` is due (None until one has arrived).
    pub fn of(&self, tick: u64) -> Option<u64> {
        let t = self.phase_ns? + i128::from(tick) * i128::from(self.period_ns);
        u64::try_from(t).ok()
    }
}

/// The time-triggered part of one input's wait: [`Waiter::plan`] before the
/// caller's wait, [`Waiter::arrived`] after each input.
#[derive(Debug, Clone, Copy)]
pub struct Waiter {
    strategy: WaitStrategy,
    /// None in lockstep (every input is due at once).
    due: Option<Due>,
}

/// When to poll for an input: from `from_ns` (until then the event wait,
/// so an early input still wakes the process) until `until_ns` (then the
/// event wait again). CLOCK_MONOTONIC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PollWindow {
    pub from_ns: u64,
    pub until_ns: u64,
}

impl Waiter {
    /// `period_ns`: the chain's period in real time; None in lockstep.
    pub fn new(strategy: WaitStrategy, period_ns: Option<u64>) -> Self {
        Self {
            strategy,
            due: period_ns.map(Due::new),
        }
    }

    /// The input of `tick` arrived at `at_ns` (CLOCK_MONOTONIC).
    pub fn arrived(&mut self, tick: u64, at_ns: u64) {
        if let Some(d) = &mut self.due {
            d.arrived(tick, at_ns);
        }
    }

    /// Time-triggered: when to poll for the input of `tick` (`None`: due
    /// now, as an answer to what the caller has just sent): from `lead`
    /// before it is due until `window` after, never past `deadline_ns`.
    /// None: no polling (the event strategy; nothing learnt yet; the window
    /// already past).
    pub fn plan(&self, tick: Option<u64>, deadline_ns: u64) -> Option<PollWindow> {
        let WaitStrategy::TimeTriggered { lead, window } = self.strategy else {
            return None;
        };
        let now = monotonic_ns();
        let due = match (tick, self.due) {
            (Some(k), Some(d)) => d.of(k)?,
            _ => now,
        };
        let w = PollWindow {
            from_ns: due.saturating_sub(lead.as_nanos() as u64).max(now),
            until_ns: due
                .saturating_add(window.as_nanos() as u64)
                .min(deadline_ns),
        };
        (w.until_ns > now).then_some(w)
    }

    /// Poll `ready` until it holds or `until_ns` ([`spin`]; in lockstep
    /// yielding on every look).
    pub fn spin(&self, until_ns: u64, ready: impl FnMut() -> bool) -> bool {
        let every = if self.due.is_some() {
            YIELD_EVERY_NS
        } else {
            0
        };
        spin_yielding_every(until_ns, every, ready)
    }

    /// Time-triggered with nothing to wake on but the clock: sleep until the
    /// window opens, then [`spin`]. False (the caller's event wait follows)
    /// for the event strategy, or when the window passes, or on a signal.
    pub fn poll(
        &self,
        tick: Option<u64>,
        deadline_ns: u64,
        mut ready: impl FnMut() -> bool,
    ) -> bool {
        if self.strategy == WaitStrategy::Event {
            return false;
        }
        if ready() {
            return true;
        }
        let Some(w) = self.plan(tick, deadline_ns) else {
            return false;
        };
        if w.from_ns > monotonic_ns() + MIN_SLEEP_NS && !sleep_until_ns(w.from_ns) {
            return false;
        }
        self.spin(w.until_ns, ready)
    }
}

/// A sleep shorter than this is not worth a timer: poll instead.
pub const MIN_SLEEP_NS: u64 = 5_000;

/// Poll `ready` until it holds (true) or `until_ns` passes (false),
/// yielding the core every [`YIELD_EVERY_NS`]: a producer runnable on this
/// core (or a process of equal SCHED_FIFO priority) gets it soon, while the
/// poller is not pushed behind every other task (each yield moves it back
/// in the fair scheduler's queue).
pub fn spin(until_ns: u64, ready: impl FnMut() -> bool) -> bool {
    spin_yielding_every(until_ns, YIELD_EVERY_NS, ready)
}

/// [`spin`], yielding every `yield_every_ns` (0: on every look).
pub fn spin_yielding_every(
    until_ns: u64,
    yield_every_ns: u64,
    mut ready: impl FnMut() -> bool,
) -> bool {
    let mut next_yield = monotonic_ns() + yield_every_ns;
    loop {
        if ready() {
            return true;
        }
        let now = monotonic_ns();
        if now >= until_ns {
            return false;
        }
        if now >= next_yield {
            std::thread::yield_now();
            next_yield = now + yield_every_ns;
        } else {
            std::hint::spin_loop();
        }
    }
}

/// How long a poller looks before it yields the core in real time (1 us,
/// 5 us and 20 us measured at 1 kHz: 5 us missed the fewest deadlines,
/// docs/PERFORMANCE.md). In lockstep, where every input is another
/// process's output a moment ago, a poller yields on every look.
pub const YIELD_EVERY_NS: u64 = 5_000;

/// Wait for the clock alone (io before its SYNC): no producer to let run,
/// so no yielding.
pub fn spin_until(t_ns: u64) {
    while monotonic_ns() < t_ns {
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn the_due_instant_is_the_earliest_arrival_on_the_schedule() {
        let mut d = Due::new(P);
        assert_eq!(d.of(5), None);
        d.arrived(10, 10 * P + 30_000);
        d.arrived(11, 11 * P + 12_000);
        d.arrived(12, 12 * P + 50_000);
        // The 50 us late arrival raises the envelope by 1/64 of 38 us only.
        assert_eq!(d.of(13), Some(13 * P + 12_000 + 38_000 / 64));
    }

    #[test]
    fn a_schedule_that_moved_is_adopted_after_a_few_arrivals() {
        let mut d = Due::new(P);
        for k in 0..10 {
            d.arrived(k, k * P + 10_000);
        }
        // io restarted: its ticks now arrive 700 us later in the period.
        for k in 10..10 + u64::from(Due::RESET_AFTER) - 1 {
            d.arrived(k, k * P + 710_000);
            assert_eq!(d.of(k + 1), Some((k + 1) * P + 10_000), "not yet");
        }
        let k = 10 + u64::from(Due::RESET_AFTER) - 1;
        d.arrived(k, k * P + 710_000);
        assert_eq!(d.of(k + 1), Some((k + 1) * P + 710_000));
    }

    #[test]
    fn one_stray_late_arrival_does_not_move_the_schedule() {
        let mut d = Due::new(P);
        d.arrived(0, 10_000);
        d.arrived(1, P + 900_000);
        d.arrived(2, 2 * P + 10_000);
        assert_eq!(d.of(3), Some(3 * P + 10_000));
    }

    #[test]
    fn the_event_strategy_never_polls() {
        let w = Waiter::new(WaitStrategy::Event, Some(P));
        let mut looked = 0;
        assert!(!w.poll(None, u64::MAX, || {
            looked += 1;
            true
        }));
        assert_eq!(looked, 0);
    }

    #[test]
    fn a_time_triggered_wait_polls_its_window_then_gives_up() {
        let tt = WaitStrategy::TimeTriggered {
            lead: Duration::from_micros(20),
            window: Duration::from_micros(200),
        };
        let w = Waiter::new(tt, None);
        let start = monotonic_ns();
        let mut looks = 0u32;
        // Ready on the third look.
        assert!(w.poll(None, u64::MAX, || {
            looks += 1;
            looks == 3
        }));
        // Never ready: gives up once the window has passed, not before.
        assert!(!w.poll(None, u64::MAX, || false));
        assert!(monotonic_ns() - start >= 200_000);
        // A deadline before the window ends cuts it short.
        let t = monotonic_ns();
        assert!(!w.poll(None, t, || false));
    }

    #[test]
    fn a_time_triggered_wait_sleeps_until_shortly_before_the_input_is_due() {
        let tt = WaitStrategy::TimeTriggered {
            lead: Duration::from_micros(100),
            window: Duration::from_micros(100),
        };
        let mut w = Waiter::new(tt, Some(P));
        let now = monotonic_ns();
        // Tick 0 arrived now: tick 3 is due three periods on.
        w.arrived(0, now);
        let window = w.plan(Some(3), u64::MAX).expect("a window");
        assert_eq!(window.from_ns, now + 3 * P - 100_000);
        assert_eq!(window.until_ns, now + 3 * P + 100_000);
        let mut first_look = None;
        let mut first = true;
        assert!(!w.poll(Some(3), u64::MAX, || {
            // The look before sleeping, then the ones after.
            if first {
                first = false;
            } else if first_look.is_none() {
                first_look = Some(monotonic_ns());
            }
            false
        }));
        let looked = first_look.expect("polled after the sleep");
        assert!(looked >= now + 3 * P - 100_000, "woke too early");
        assert!(monotonic_ns() >= now + 3 * P + 100_000, "polled the window");
        // Nothing learnt: no polling, straight to the event.
        let fresh = Waiter::new(tt, Some(P));
        assert!(!fresh.poll(Some(1), u64::MAX, || false));
    }
}
