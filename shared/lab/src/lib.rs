//! What the lab's command-line tools (`chair`, `chair-bench`, `chair-emg`,
//! `chair-sysid`) share. On the chair the services end through
//! `service::exit_code`, which logs; a tool run by a person prints.

use std::process::ExitCode;

/// A tool's exit: success, or the error with its causes on one line of
/// stderr (`error: what: why`) and exit status 1 (clap's usage errors are
/// status 2, before this).
pub fn end(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
