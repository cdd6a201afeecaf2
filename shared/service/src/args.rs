//! Each service's command line as one type: the service parses it (clap,
//! `Task::Args`) and whoever starts it writes it (`to_args`), so a flag
//! renamed on one side cannot be missed on the other (the tests below
//! parse what each writes). A launcher writes the fields it knows: `chair
//! run` io's run, `supervision::Watch` the tick a restarted io resumes at.

use chair_config::Override;
use std::path::PathBuf;

/// The command line every service takes (the launcher passes the same to all).
#[derive(clap::Args, Debug, Clone, PartialEq, Default)]
pub struct CommonArgs {
    /// Folder with chair.toml, iceoryx2.toml and scenarios/
    #[arg(long, value_name = "DIR")]
    pub config: PathBuf,
    /// Scenario (simulation); omit on the chair's hardware
    #[arg(long)]
    pub scenario: Option<String>,
    /// Override a configuration key (repeatable), validated like the file
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_override)]
    pub set: Vec<Override>,
    /// Prefix of every iceoryx2 service name of this run
    #[arg(long, default_value = "chair")]
    pub prefix: String,
    /// Real time (SYNC on absolute deadlines); without it, lockstep
    #[arg(long)]
    pub realtime: bool,
    /// Write each cycle's event instants here (CSV) and this process's CPU,
    /// memory and context switches to FILE.proc.json on exit (chair-bench)
    #[arg(long, value_name = "FILE")]
    pub cycle_log: Option<PathBuf>,
}

/// io's own.
#[derive(clap::Args, Debug, Clone, PartialEq, Default)]
pub struct IoArgs {
    /// Stop after this many cycles [default: the scenario's duration; forever without a scenario]
    #[arg(long)]
    pub ticks: Option<u64>,
    /// Write timing and error counters as JSON here on exit
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// First tick to send (a restarted io carries on where the last one stopped) [default: 0]
    #[arg(long)]
    pub first_tick: Option<u64>,
    /// Replay (`chair replay --process-set`): publish this drive log's sensor
    /// samples and truth, one tick at a time in lockstep, instead of the CAN cycle
    #[arg(long, value_name = "DRIVE_LOG")]
    pub replay: Option<PathBuf>,
    /// Lockstep under a supervisor only: after the first cycle at or past
    /// each of these ticks, stop (SIGSTOP to itself) until the supervisor,
    /// having carried out the process fault due then, continues it; so the
    /// fault lands at its tick however fast the run goes or however loaded
    /// the machine is (`chair run` passes its scenario's process faults)
    #[arg(long, value_delimiter = ',', value_name = "TICK")]
    pub hold_after: Vec<u64>,
}

/// The logger's own.
#[derive(clap::Args, Debug, Clone, PartialEq, Default)]
pub struct LoggerArgs {
    /// The recording to write (one file, for a simulated run)
    #[arg(
        long,
        value_name = "FILE",
        required_unless_present = "rotate_dir",
        conflicts_with = "rotate_dir"
    )]
    pub recording: Option<PathBuf>,
    /// On the chair: rotating recordings in this folder, by size, with the
    /// retention of chair.toml's [recording]
    #[arg(long, value_name = "DIR")]
    pub rotate_dir: Option<PathBuf>,
    /// Longest time between flushes to the file, ms (the loss bound after a
    /// crash) [default: 100]
    #[arg(long)]
    pub flush_ms: Option<u64>,
}

/// The controller's own.
#[derive(clap::Args, Debug, Clone, PartialEq, Default)]
pub struct ControllerArgs {
    /// Parameter estimates M,K,muM to start from (a restarted controller
    /// carries on from what the previous one last published)
    #[arg(long, value_name = "M,K,MU_M", value_parser = parse_phi)]
    pub resume_phi: Option<[f64; 3]>,
}

const CYCLE_LOG: &str = "--cycle-log";

/// Writes `--name value` for a value that is there.
fn flag<T: ToString>(out: &mut Vec<String>, name: &str, value: Option<T>) {
    if let Some(v) = value {
        out.push(name.into());
        out.push(v.to_string());
    }
}

fn path(p: &Option<PathBuf>) -> Option<String> {
    p.as_ref().map(|p| p.display().to_string())
}

impl CommonArgs {
    pub fn to_args(&self) -> Vec<String> {
        let mut a = vec!["--config".into(), self.config.display().to_string()];
        flag(&mut a, "--scenario", self.scenario.as_ref());
        for o in &self.set {
            flag(&mut a, "--set", Some(format!("{}={}", o.key, o.value)));
        }
        flag(&mut a, "--prefix", Some(&self.prefix));
        if self.realtime {
            a.push("--realtime".into());
        }
        flag(&mut a, CYCLE_LOG, path(&self.cycle_log));
        a
    }

    /// `--cycle-log FILE` alone: what a launcher adds for each service of
    /// a set that logs its cycles, after the arguments all share.
    pub fn cycle_log_arg(file: &std::path::Path) -> Vec<String> {
        let mut a = Vec::new();
        flag(&mut a, CYCLE_LOG, Some(file.display()));
        a
    }
}

impl IoArgs {
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        flag(&mut a, "--ticks", self.ticks);
        flag(&mut a, "--report", path(&self.report));
        flag(&mut a, "--first-tick", self.first_tick);
        flag(&mut a, "--replay", path(&self.replay));
        if !self.hold_after.is_empty() {
            let ticks: Vec<String> = self.hold_after.iter().map(u64::to_string).collect();
            flag(&mut a, "--hold-after", Some(ticks.join(",")));
        }
        a
    }
}

impl LoggerArgs {
    /// The flush interval when none is given (ms).
    pub const FLUSH_MS: u64 = 100;

    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        flag(&mut a, "--recording", path(&self.recording));
        flag(&mut a, "--rotate-dir", path(&self.rotate_dir));
        flag(&mut a, "--flush-ms", self.flush_ms);
        a
    }
}

impl ControllerArgs {
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        flag(
            &mut a,
            "--resume-phi",
            self.resume_phi.map(|[m, k, mu]| format!("{m},{k},{mu}")),
        );
        a
    }
}

fn parse_override(s: &str) -> Result<Override, String> {
    s.parse()
        .map_err(|e: chair_config::ConfigError| e.to_string())
}

fn parse_phi(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [m, k, mu] if v.iter().all(|x| x.is_finite()) => Ok([m, k, mu]),
        _ => Err(format!("expected three finite numbers M,K,muM, got {s:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Line<A: clap::Args> {
        #[command(flatten)]
        args: A,
    }

    /// What `to_args` wrote, parsed back by the service's own parser.
    fn parsed<A: clap::Args + clap::FromArgMatches>(written: Vec<String>) -> A {
        Line::<A>::try_parse_from(std::iter::once("service".to_string()).chain(written))
            .unwrap_or_else(|e| panic!("{e}"))
            .args
    }

    #[test]
    fn every_service_reads_back_what_its_launcher_writes() {
        let common = CommonArgs {
            config: "/run/chair/config".into(),
            scenario: Some("uphill-effort".into()),
            set: vec![
                "control.k_p=120".parse().unwrap(),
                "estimator.mode=two-sensor".parse().unwrap(),
                "control.phi_min=[1.0, 2.0, 3.0]".parse().unwrap(),
            ],
            prefix: "chair-run-7-adaptive".into(),
            realtime: true,
            cycle_log: Some("runs/x/cycles-io-adaptive.csv".into()),
        };
        assert_eq!(parsed::<CommonArgs>(common.to_args()), common);
        let shared = CommonArgs {
            cycle_log: None,
            ..common.clone()
        };
        let mut one = shared.to_args();
        one.extend(CommonArgs::cycle_log_arg(
            common.cycle_log.as_deref().unwrap(),
        ));
        assert_eq!(parsed::<CommonArgs>(one), common);
        let io = IoArgs {
            ticks: Some(3000),
            report: Some("runs/x/io-adaptive.2.json".into()),
            first_tick: Some(525),
            replay: Some("drives/a b.drive".into()),
            hold_after: vec![100, 250],
        };
        assert_eq!(parsed::<IoArgs>(io.to_args()), io);
        assert_eq!(
            parsed::<IoArgs>(IoArgs::default().to_args()),
            IoArgs::default()
        );
        for logger in [
            LoggerArgs {
                recording: Some("runs/x/recording.rrd".into()),
                flush_ms: Some(20),
                ..Default::default()
            },
            LoggerArgs {
                rotate_dir: Some("/var/lib/chair/recordings".into()),
                ..Default::default()
            },
        ] {
            assert_eq!(parsed::<LoggerArgs>(logger.to_args()), logger);
        }
        let controller = ControllerArgs {
            resume_phi: Some([86.5, 12.25, 1.0e-3]),
        };
        assert_eq!(parsed::<ControllerArgs>(controller.to_args()), controller);
    }

    #[test]
    fn a_logger_without_a_recording_or_with_two_is_refused() {
        assert!(Line::<LoggerArgs>::try_parse_from(["logger"]).is_err());
        let both = LoggerArgs {
            recording: Some("a.rrd".into()),
            rotate_dir: Some("d".into()),
            flush_ms: None,
        };
        let line = std::iter::once("logger".to_string()).chain(both.to_args());
        assert!(Line::<LoggerArgs>::try_parse_from(line).is_err());
    }
}
