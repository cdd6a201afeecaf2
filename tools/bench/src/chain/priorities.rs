//! The SCHED_FIFO priorities a case runs at: the bench's own, or the
//! configuration's, with the simulated plant's beside them.

use super::*;

/// SCHED_FIFO priorities of io, controller, estimator and the plant, in
/// that order (0: the normal scheduler).
#[derive(Clone, Debug, PartialEq)]
pub struct Priorities(pub [i64; 4]);

impl Priorities {
    /// The bench's own (`--with-fifo`). Woken by events: priorities along
    /// the chain. Polling: one priority for all, so a poll's yield lets the
    /// producer it waits for run (a higher-priority poller would starve it).
    pub fn bench(chain: &Variant) -> Self {
        if chain.wait == "time-triggered" {
            Self([80, 80, 80, 80])
        } else {
            Self([80, 79, 78, 77])
        }
    }

    /// The configuration's `[realtime]` (`chair check --resolved`, with the
    /// bench's `--set`s), the plant at the chain's lowest where the chain
    /// runs FIFO.
    pub fn configured(chair: &Path, o: &Options) -> Result<Self> {
        let mut cmd = Command::new(chair);
        if let Some(c) = &o.config {
            cmd.arg("--config").arg(c);
        }
        cmd.args(["check", "--resolved"]);
        for set in &o.set {
            cmd.args(["--set", set]);
        }
        let out = cmd.output().context("starting chair check --resolved")?;
        if !out.status.success() {
            bail!(
                "chair check --resolved failed:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let table: toml::Table = String::from_utf8_lossy(&out.stdout)
            .parse()
            .context("chair check --resolved printed no TOML")?;
        let prio = |s: &str| {
            table["realtime"][s]["fifo_priority"]
                .as_integer()
                .with_context(|| format!("realtime.{s}.fifo_priority"))
        };
        let chain = [prio("io")?, prio("controller")?, prio("estimator")?];
        Ok(Self::with_plant(chain, prio("plant")?))
    }

    /// The chain's priorities with the plant's: the configured one on the
    /// normal scheduler; where the chain runs FIFO, its one priority if it
    /// has one, else just below its lowest (woken last, as a device would
    /// answer after the SYNC).
    fn with_plant(chain: [i64; 3], plant: i64) -> Self {
        let lowest = chain.iter().copied().min().unwrap_or(0);
        let plant = if lowest <= 0 {
            plant
        } else if chain.iter().all(|&p| p == lowest) {
            lowest
        } else {
            lowest - 1
        };
        Self([chain[0], chain[1], chain[2], plant])
    }

    /// The chain (io, controller, estimator) on SCHED_FIFO.
    pub fn is_fifo(&self) -> bool {
        self.0[..3].iter().all(|&p| p > 0)
    }

    pub fn text(&self) -> String {
        let [io, c, e, p] = self.0;
        format!("FIFO {io}/{c}/{e}, plant {p}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_runs_with_a_fifo_chain_at_its_one_priority_or_below_its_lowest() {
        assert_eq!(Priorities::with_plant([80, 80, 80], 0).0, [80, 80, 80, 80]);
        assert_eq!(Priorities::with_plant([80, 79, 78], 0).0, [80, 79, 78, 77]);
        assert_eq!(Priorities::with_plant([0, 0, 0], 0).0, [0, 0, 0, 0]);
        assert!(!Priorities::with_plant([80, 0, 78], 0).is_fifo());
        let bench = Priorities::bench(&"iceoryx2/time-triggered".parse().unwrap());
        assert_eq!(bench.text(), "FIFO 80/80/80, plant 80");
    }
}
