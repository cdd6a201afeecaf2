//! Per-service real-time settings (`[realtime]` in chair.toml), applied in
//! real-time mode at start: SCHED_FIFO priority, CPU affinity, locked memory.
//! A setting the kernel refuses is an error that names it: a chair configured
//! for real time must not run silently without it.

use anyhow::{Result, bail};
use chair_config::RealtimeSettings;

pub fn apply(service: &str, rt: &RealtimeSettings) -> Result<()> {
    if rt.lock_memory {
        // SAFETY: mlockall takes flags only.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            bail!(
                "realtime.{service}.lock_memory: mlockall refused: {} (needs CAP_IPC_LOCK or a higher RLIMIT_MEMLOCK)",
                std::io::Error::last_os_error()
            );
        }
    }
    if rt.cpu >= 0 {
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET stays within it
        // for cpu < CPU_SETSIZE (validated <= 1023).
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(rt.cpu as usize, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            bail!(
                "realtime.{service}.cpu = {}: sched_setaffinity refused: {}",
                rt.cpu,
                std::io::Error::last_os_error()
            );
        }
    }
    if rt.fifo_priority > 0 {
        let param = libc::sched_param {
            sched_priority: i32::from(rt.fifo_priority),
        };
        // SAFETY: a valid sched_param for this process.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            bail!(
                "realtime.{service}.fifo_priority = {}: SCHED_FIFO refused: {} (needs CAP_SYS_NICE or an RLIMIT_RTPRIO)",
                rt.fifo_priority,
                std::io::Error::last_os_error()
            );
        }
    }
    if !rt.is_default() {
        tracing::info!(
            fifo_priority = rt.fifo_priority,
            cpu = rt.cpu,
            lock_memory = rt.lock_memory,
            "real-time settings applied"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_change_nothing() {
        apply("io", &RealtimeSettings::default()).unwrap();
    }

    /// A CPU this machine does not have is refused, and the error names the key.
    #[test]
    fn a_refused_setting_is_an_error_naming_its_key() {
        let rt = RealtimeSettings {
            cpu: 1000,
            ..Default::default()
        };
        let e = apply("estimator", &rt).unwrap_err().to_string();
        assert!(e.contains("realtime.estimator.cpu = 1000"), "{e}");
    }
}
