//! The load beside the chain (`chair-bench chain --load N`): N busy
//! processes on the normal scheduler, each spinning on a core, as a logger
//! writing at full tilt or a web server under requests would. Bounded: each
//! ends by itself after its seconds, and dies with chair-bench
//! (`PR_SET_PDEATHSIG`), so a bench killed halfway leaves no spinner.

use anyhow::{Context, Result};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Spin until `seconds` have passed (the `busy` subcommand).
pub fn spin(seconds: f64) {
    let until = Instant::now() + Duration::from_secs_f64(seconds.clamp(0.0, 3600.0));
    let mut x = 0u64;
    while Instant::now() < until {
        for i in 0..10_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(i));
        }
    }
    std::hint::black_box(x);
}

/// Busy processes running; stopped when dropped.
pub struct Busy(Vec<Child>);

impl Busy {
    /// Start `n` spinners of at most `seconds` each.
    pub fn start(n: u32, seconds: f64) -> Result<Busy> {
        let exe = std::env::current_exe().context("locating chair-bench")?;
        let mut children = Vec::new();
        for _ in 0..n {
            let mut cmd = Command::new(&exe);
            cmd.args(["busy", "--seconds", &seconds.to_string()])
                .stdout(Stdio::null())
                .stderr(Stdio::null());
            // SAFETY: prctl is async-signal-safe; it only sets this child's death signal.
            unsafe {
                cmd.pre_exec(|| {
                    if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
            children.push(cmd.spawn().context("starting a busy process")?);
        }
        Ok(Busy(children))
    }

    /// How many are running now.
    pub fn running(&mut self) -> usize {
        let mut n = 0;
        for c in &mut self.0 {
            n += usize::from(matches!(c.try_wait(), Ok(None)));
        }
        n
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spinners run while held and are gone when dropped; each ends by
    /// itself after its seconds too.
    #[test]
    fn busy_processes_run_while_held_and_end_with_it() {
        // The test binary is not chair-bench: spin through a shell instead.
        let mut b = Busy(
            (0..2)
                .map(|_| {
                    Command::new("sh")
                        .args(["-c", "while :; do :; done"])
                        .spawn()
                        .unwrap()
                })
                .collect(),
        );
        assert_eq!(b.running(), 2);
        let pids: Vec<u32> = b.0.iter().map(Child::id).collect();
        drop(b);
        for pid in pids {
            assert!(!std::path::Path::new(&format!("/proc/{pid}")).exists());
        }
        let started = Instant::now();
        spin(0.05);
        assert!(started.elapsed() >= Duration::from_millis(50));
    }
}
