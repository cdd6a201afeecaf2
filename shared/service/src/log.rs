//! Every process's log: lines on stderr, which journald keeps on the chair
//! (systemd connects the unit's stderr to it) and a terminal shows in the
//! lab. Each line names its process (`chair-io: ...`), since every process
//! of the set writes to the one stream the supervisor was given. Colour only
//! on a terminal; under journald (`JOURNAL_STREAM` set) each line starts with
//! its syslog priority (`<3>` error ... `<7>` debug), which journald strips and
//! keeps as the entry's PRIORITY (`journalctl -p warning`), and no timestamp
//! (journald stamps every entry itself).
//!
//! The level is `RUST_LOG` when set, else `logging.level` of chair.toml.
//! Nothing is logged per tick at info.

use std::io::IsTerminal;
use tracing::Level;
use tracing_subscriber::fmt::format::{FormatEvent, FormatFields, Writer};
use tracing_subscriber::fmt::{FmtContext, FormattedFields};
use tracing_subscriber::registry::LookupSpan;

/// The syslog priority journald reads from a line's `<N>` prefix.
pub fn syslog_priority(level: Level) -> u8 {
    match level {
        Level::ERROR => 3,
        Level::WARN => 4,
        Level::INFO => 6,
        Level::DEBUG | Level::TRACE => 7,
    }
}

/// Whether this process's stderr goes to journald (systemd sets
/// `JOURNAL_STREAM` for a unit whose output it connects to the journal).
pub fn under_journald() -> bool {
    std::env::var_os("JOURNAL_STREAM").is_some()
}

/// A line: `[<N>]TIME LEVEL PROCESS: message fields`.
struct Line {
    process: String,
    journald: bool,
    timer: bool,
}

impl<S, N> FormatEvent<S, N> for Line
where
    S: tracing::Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut w: Writer<'_>,
        event: &tracing::Event<'_>,
    ) -> std::fmt::Result {
        let level = *event.metadata().level();
        if self.journald {
            write!(w, "<{}>", syslog_priority(level))?;
        }
        if self.timer {
            use tracing_subscriber::fmt::time::FormatTime;
            tracing_subscriber::fmt::time::SystemTime.format_time(&mut w)?;
            write!(w, " ")?;
        }
        let ansi = w.has_ansi_escapes();
        let name = level.as_str();
        if ansi {
            let colour = match level {
                Level::ERROR => 31,
                Level::WARN => 33,
                Level::INFO => 32,
                _ => 34,
            };
            write!(w, "\x1b[{colour}m{name:>5}\x1b[0m ")?;
        } else {
            write!(w, "{name:>5} ")?;
        }
        write!(w, "{}: ", self.process)?;
        // The spans this event is in, with their fields (a restart's, say).
        if let Some(scope) = ctx.event_scope() {
            for span in scope.from_root() {
                write!(w, "{}", span.name())?;
                let ext = span.extensions();
                if let Some(fields) = ext.get::<FormattedFields<N>>()
                    && !fields.is_empty()
                {
                    write!(w, "{{{fields}}}")?;
                }
                write!(w, ": ")?;
            }
        }
        ctx.field_format().format_fields(w.by_ref(), event)?;
        writeln!(w)
    }
}

/// Start this process's log on stderr, each line naming `process`; the
/// level from `RUST_LOG`, else `level` (chair.toml's `logging.level`).
/// Called once, before anything worth logging; a second call changes nothing.
pub fn init(process: &str, level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("{level},iceoryx2=warn")));
    let journald = under_journald();
    let line = Line {
        process: process.to_string(),
        journald,
        timer: !journald,
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal() && !journald)
        .event_format(line)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// A writer into a shared buffer, for reading back what was logged.
    #[derive(Clone, Default)]
    struct Buffer(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Buffer {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn logged(journald: bool, f: impl FnOnce()) -> String {
        let buf = Buffer::default();
        let sink = buf.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_writer(move || sink.clone())
            .with_ansi(false)
            .with_max_level(Level::DEBUG)
            .event_format(Line {
                process: "chair-test".into(),
                journald,
                timer: !journald,
            })
            .finish();
        tracing::subscriber::with_default(subscriber, f);
        String::from_utf8(buf.0.lock().unwrap().clone()).unwrap()
    }

    #[test]
    fn journald_lines_carry_their_priority_and_no_timestamp() {
        let out = logged(true, || {
            tracing::error!(node = 3, "drive lost");
            tracing::warn!("late");
            tracing::info!("ready");
            tracing::debug!("detail");
        });
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(
            lines,
            [
                "<3>ERROR chair-test: drive lost node=3",
                "<4> WARN chair-test: late",
                "<6> INFO chair-test: ready",
                "<7>DEBUG chair-test: detail",
            ]
        );
    }

    #[test]
    fn terminal_and_file_lines_are_plain_text_with_a_timestamp() {
        let out = logged(false, || {
            let _s = tracing::info_span!("restart", service = "io").entered();
            tracing::info!(tick = 7, "ready");
        });
        assert!(!out.contains('\x1b'), "{out:?}");
        // 2026-12-17T05:11:54.123456Z  INFO chair-test: restart{service="io"}: ready tick=7
        let (stamp, rest) = out.trim_end().split_once(' ').unwrap();
        assert!(stamp.ends_with('Z') && stamp.contains('T'), "{out}");
        assert_eq!(
            rest,
            " INFO chair-test: restart{service=\"io\"}: ready tick=7"
        );
    }
}
