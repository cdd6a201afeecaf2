//! The processes of a set, behind [`Processes`]: started from the binaries
//! beside the supervisor's own, each dying with it (`PR_SET_PDEATHSIG`), or
//! faked in tests.

use anyhow::{Context, Result, bail};
use msgs::ServiceId;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::Command;

/// How a process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Code(i32),
    Signal(i32),
}

impl Exit {
    pub fn success(self) -> bool {
        self == Self::Code(0)
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Code(c) => write!(f, "exit code {c}"),
            Self::Signal(s) => write!(f, "signal {s}"),
        }
    }
}

impl From<std::process::ExitStatus> for Exit {
    fn from(s: std::process::ExitStatus) -> Self {
        match (s.code(), s.signal()) {
            (Some(c), _) => Self::Code(c),
            (None, Some(sig)) => Self::Signal(sig),
            (None, None) => Self::Code(-1),
        }
    }
}

/// Starting, signalling and reaping the set's processes.
pub trait Processes {
    type Child;
    /// Start service `id` with `args`.
    fn spawn(&mut self, id: ServiceId, args: &[String]) -> Result<Self::Child>;
    /// Send `signal` (SIGKILL, SIGSTOP, SIGCONT, SIGTERM).
    fn signal(&mut self, child: &Self::Child, signal: i32);
    /// Its exit, if it has exited (reaped).
    fn try_exit(&mut self, child: &mut Self::Child) -> Result<Option<Exit>>;
    /// Kill it and wait for it.
    fn kill(&mut self, child: &mut Self::Child);
    /// Whether it is stopped (SIGSTOP, by us or by itself).
    fn stopped(&mut self, child: &Self::Child) -> bool;
    /// The error the last instance of `id` failed with, if it said one.
    fn last_error(&mut self, _id: ServiceId) -> Option<String> {
        None
    }
}

/// The longest error kept of a failed service (a line of the journal).
const ERROR_MAX_BYTES: u64 = 4096;

/// Real processes: `chair-NAME` beside this executable, their stderr the
/// supervisor's (journald on the chair) or appended to a file.
#[derive(Debug)]
pub struct Binaries {
    dir: PathBuf,
    stderr_to: Option<PathBuf>,
    /// Each service's error file ([`service::ERROR_FILE_ENV`]), removed
    /// with the supervisor.
    errors: tempfile::TempDir,
}

impl Binaries {
    /// The binaries beside the running executable.
    pub fn beside_this_one() -> Result<Self> {
        let exe = std::env::current_exe().context("locating the running executable")?;
        Ok(Self {
            dir: exe
                .parent()
                .context("executable has no folder")?
                .to_path_buf(),
            stderr_to: None,
            errors: tempfile::Builder::new()
                .prefix("chair-errors-")
                .tempdir()
                .context("creating a folder for the services' errors")?,
        })
    }

    fn error_file(&self, id: ServiceId) -> PathBuf {
        self.errors.path().join(format!("{}.error", id.name()))
    }

    /// Every service's log appended to `file` instead of the supervisor's stderr.
    pub fn logging_to(mut self, file: PathBuf) -> Self {
        self.stderr_to = Some(file);
        self
    }
}

impl Processes for Binaries {
    type Child = std::process::Child;

    fn spawn(&mut self, id: ServiceId, args: &[String]) -> Result<Self::Child> {
        let path = self.dir.join(service::task::process_name(id));
        if !path.exists() {
            bail!(
                "{} not found beside the supervisor: build (cargo build --workspace) or install every binary",
                path.display()
            );
        }
        let mut cmd = Command::new(&path);
        cmd.args(args);
        // A new instance: an earlier one's error is not its.
        let error_file = self.error_file(id);
        let _ = std::fs::remove_file(&error_file);
        cmd.env(service::ERROR_FILE_ENV, &error_file);
        if let Some(file) = &self.stderr_to {
            let log = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(file)
                .with_context(|| format!("opening {}", file.display()))?;
            cmd.stderr(log);
        }
        // systemd's notification socket is the supervisor's alone.
        for var in ["NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"] {
            cmd.env_remove(var);
        }
        // SAFETY: prctl is async-signal-safe; it only sets this child's death signal.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", path.display()))?;
        tracing::debug!(service = id.name(), pid = child.id(), "started");
        Ok(child)
    }

    fn signal(&mut self, child: &Self::Child, signal: i32) {
        // SAFETY: kill(2) on our own child's pid (not reaped yet, so not reused).
        unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    }

    fn try_exit(&mut self, child: &mut Self::Child) -> Result<Option<Exit>> {
        Ok(child.try_wait()?.map(Exit::from))
    }

    fn kill(&mut self, child: &mut Self::Child) {
        let _ = child.kill();
        let _ = child.wait();
    }

    fn last_error(&mut self, id: ServiceId) -> Option<String> {
        use std::io::Read;
        let mut text = String::new();
        std::fs::File::open(self.error_file(id))
            .ok()?
            .take(ERROR_MAX_BYTES)
            .read_to_string(&mut text)
            .ok()?;
        let text = text.trim();
        (!text.is_empty()).then(|| text.to_string())
    }

    fn stopped(&mut self, child: &Self::Child) -> bool {
        // /proc/PID/stat: "pid (comm) S ...", the state after the last ')'.
        std::fs::read_to_string(format!("/proc/{}/stat", child.id()))
            .ok()
            .and_then(|stat| {
                let rest = &stat[stat.rfind(')')? + 1..];
                rest.split_whitespace()
                    .next()
                    .map(|st| st == "T" || st == "t")
            })
            .unwrap_or(false)
    }
}
