//! What the launcher records of a running set for its evaluation: every
//! topic of every tick assembled into tick records, and io's per-cycle
//! timing. Fed each sample the launch drains (recorders' quiet subscribers,
//! drained every 10 ms, never waking the control path); readiness,
//! heartbeats and what a restarted service resumes from are the launch's
//! (`supervision::Watch`).

use anyhow::{Context, Result};
use msgs::{ControllerTelemetry, Estimate, MotorCommand, PlantTruth, SensorSample};
use service::recorder::Sample;
use sim::TickRecord;
use std::collections::BTreeMap;

/// Everything recorded of one tick.
#[derive(Default)]
pub struct Partial {
    truth: Option<PlantTruth>,
    sensors: Option<SensorSample>,
    estimate: Option<Estimate>,
    command: Option<MotorCommand>,
    control: Option<ControllerTelemetry>,
}

pub struct Recorder {
    ticks: BTreeMap<u64, Partial>,
    /// The plant's ground truth is published (not when the devices on the
    /// bus are someone else's: a tick's truth is then unknown).
    truth_published: bool,
    /// io's per-cycle timing, over every io that ran (a killed one never
    /// writes its report).
    pub cycles: CycleStats,
}

/// io's per-cycle timing samples, summed up.
pub struct CycleStats {
    pub latency_us: hdrhistogram::Histogram<u64>,
    pub deadline_misses: u64,
    pub missing_commands: u64,
}

impl CycleStats {
    fn new() -> Result<Self> {
        Ok(Self {
            latency_us: hdrhistogram::Histogram::new_with_bounds(1, 60_000_000, 3)
                .context("histogram")?,
            deadline_misses: 0,
            missing_commands: 0,
        })
    }

    fn add(&mut self, t: &msgs::CycleTiming) {
        self.latency_us
            .saturating_record(t.latency_us.max(0.0).round() as u64);
        self.deadline_misses += u64::from(t.deadline_missed != 0);
        self.missing_commands += u64::from(t.command_missing != 0);
    }
}

impl Recorder {
    pub fn new(truth_published: bool) -> Result<Self> {
        Ok(Self {
            ticks: BTreeMap::new(),
            truth_published,
            cycles: CycleStats::new()?,
        })
    }

    /// One sample drained from the set.
    pub fn see(&mut self, s: &Sample) {
        let ticks = &mut self.ticks;
        match *s {
            Sample::Truth(v) => ticks.entry(v.header.tick).or_default().truth = Some(v),
            Sample::Sensors(v) => ticks.entry(v.header.tick).or_default().sensors = Some(v),
            Sample::Estimate(v) => ticks.entry(v.header.tick).or_default().estimate = Some(v),
            Sample::Command(v) => ticks.entry(v.header.tick).or_default().command = Some(v),
            Sample::Control(v) => ticks.entry(v.header.tick).or_default().control = Some(v),
            Sample::Timing(t) => self.cycles.add(&t),
            Sample::Health(_) => {}
        }
    }

    /// Truth for every tick below `n`: nothing more will come for a faulty run.
    pub fn truth_up_to(&self, n: u64) -> bool {
        (0..n).all(|t| self.ticks.get(&t).is_some_and(|p| self.has_truth(p)))
    }

    fn has_truth(&self, p: &Partial) -> bool {
        p.truth.is_some() || !self.truth_published
    }

    pub fn complete_up_to(&self, n: u64) -> bool {
        (0..n).all(|t| {
            self.ticks.get(&t).is_some_and(|p| {
                self.has_truth(p)
                    && p.sensors.is_some()
                    && p.estimate.is_some()
                    && p.command.is_some()
                    && p.control.is_some()
            })
        })
    }

    /// Every tick's record. A healthy run has every part of every tick; a
    /// faulty one may lack parts (marked in `missing`), never the truth
    /// where it is published.
    pub fn records(&self, n: u64, rate_hz: f64, faulty: bool) -> Result<Vec<TickRecord>> {
        (0..n)
            .map(|t| {
                let p = self
                    .ticks
                    .get(&t)
                    .with_context(|| format!("tick {t}: nothing recorded"))?;
                let missing = |what: &str| format!("tick {t}: no {what} sample recorded");
                let unknown;
                let truth = match &p.truth {
                    Some(truth) => truth,
                    None if !self.truth_published => {
                        let stamp_ns = p.sensors.map_or(0, |s| s.header.stamp_ns);
                        unknown = PlantTruth::unknown(t, stamp_ns);
                        &unknown
                    }
                    None => anyhow::bail!(missing("truth")),
                };
                if !faulty {
                    p.sensors.as_ref().with_context(|| missing("sensors"))?;
                    p.estimate.as_ref().with_context(|| missing("estimate"))?;
                    p.command.as_ref().with_context(|| missing("command"))?;
                    p.control.as_ref().with_context(|| missing("control"))?;
                }
                Ok(TickRecord::partial(
                    t as f64 / rate_hz,
                    truth,
                    p.sensors.as_ref(),
                    p.estimate.as_ref(),
                    p.command.as_ref(),
                    p.control.as_ref(),
                ))
            })
            .collect()
    }
}
