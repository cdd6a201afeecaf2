//! Time as the chair's cycle rules see it: a monotonic clock the services
//! read from CLOCK_MONOTONIC and the tests fake.

/// Monotonic time, in nanoseconds.
pub trait Clock {
    fn now_ns(&self) -> u64;
    /// Sleep until `t_ns` (real time only).
    fn sleep_until_ns(&self, t_ns: u64);
}
