//! What the launcher hears of a running set: every topic of every tick
//! assembled into tick records (recorders' quiet subscribers, drained every
//! 10 ms, never waking the control path), readiness and heartbeats of each
//! service, io's per-cycle timing, and what a restarted service resumes from.

use crate::supervisor::Supervisor;
use anyhow::{Context, Result};
use bus::Bus;
use msgs::{ControllerTelemetry, Estimate, MotorCommand, PlantTruth, SensorSample, ServiceId};
use service::recorder::{Sample, TopicRecorder};
use sim::TickRecord;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

const SERVICES: usize = ServiceId::ALL.len();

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
    topics: TopicRecorder,
    pub ticks: BTreeMap<u64, Partial>,
    /// By `ServiceId`: reported ready at least once.
    pub ready: [bool; SERVICES],
    /// Services whose new instance reported ready (first heartbeat), since last taken.
    pub started: Vec<ServiceId>,
    /// Last parameter estimates the controller published.
    last_phi: Option<[f64; 3]>,
    /// Newest tick of any sample, and when it was seen.
    newest: Option<(u64, Instant)>,
    /// The newest tick over the last second, by wall time.
    history: std::collections::VecDeque<(Instant, u64)>,
    /// By `ServiceId`: when it was last heard on `health`.
    heard: [Option<Instant>; SERVICES],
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
    pub fn new(bus: &Bus) -> Result<Self> {
        Ok(Self {
            topics: TopicRecorder::new(bus)?,
            ticks: BTreeMap::new(),
            ready: [false; SERVICES],
            started: Vec::new(),
            last_phi: None,
            newest: None,
            history: Default::default(),
            cycles: CycleStats::new()?,
            heard: [None; SERVICES],
        })
    }

    pub fn newest_tick(&self) -> u64 {
        self.newest.map_or(0, |(t, _)| t)
    }

    /// What a (re)started service carries on from: io from the tick wall time
    /// has reached (the ticks that passed while it was down pass for the chair
    /// too), a restarted controller from the last published phi_hat.
    pub fn resume_args(&self, id: ServiceId, generation: u32, period_s: f64) -> Vec<String> {
        match id {
            ServiceId::Io => {
                let first = self.newest.map_or(0, |(t, at)| {
                    t + 1 + (at.elapsed().as_secs_f64() / period_s) as u64
                });
                vec!["--first-tick".into(), first.to_string()]
            }
            ServiceId::Controller if generation > 1 => self
                .last_phi
                .map(|[m, k, mu]| vec!["--resume-phi".into(), format!("{m},{k},{mu}")])
                .unwrap_or_default(),
            _ => Vec::new(),
        }
    }

    /// The newest tick as it was `ago` (wall time) before now.
    pub fn tick_ago(&self, ago: Duration) -> u64 {
        let then = Instant::now() - ago;
        self.history
            .iter()
            .rev()
            .find(|(at, _)| *at <= then)
            .or(self.history.front())
            .map_or(0, |(_, t)| *t)
    }

    /// Sleep a recorder's period, then take everything.
    pub fn wait_and_drain(&mut self, timeout: Duration) -> Result<()> {
        self.topics.wait(timeout);
        if let Some((t, at)) = self.newest {
            self.history.push_back((at, t));
            while self
                .history
                .front()
                .is_some_and(|(at, _)| at.elapsed() > Duration::from_secs(1))
            {
                self.history.pop_front();
            }
        }
        let (ticks, ready, started) = (&mut self.ticks, &mut self.ready, &mut self.started);
        let heard = &mut self.heard;
        let (last_phi, newest) = (&mut self.last_phi, &mut self.newest);
        let cycles = &mut self.cycles;
        self.topics.drain(&mut |s| {
            if let Sample::Truth(v) = &s
                && newest.is_none_or(|(t, _)| v.header.tick > t)
            {
                *newest = Some((v.header.tick, Instant::now()));
            }
            match s {
                Sample::Truth(v) => ticks.entry(v.header.tick).or_default().truth = Some(v),
                Sample::Sensors(v) => ticks.entry(v.header.tick).or_default().sensors = Some(v),
                Sample::Estimate(v) => ticks.entry(v.header.tick).or_default().estimate = Some(v),
                Sample::Command(v) => ticks.entry(v.header.tick).or_default().command = Some(v),
                Sample::Control(v) => {
                    *last_phi = Some(v.phi_hat);
                    ticks.entry(v.header.tick).or_default().control = Some(v);
                }
                Sample::Timing(t) => cycles.add(&t),
                Sample::Health(h) => {
                    let Some(id) = ServiceId::from_u8(h.service) else {
                        return;
                    };
                    heard[id as usize] = Some(Instant::now());
                    if h.state == service::state::READY {
                        ready[id as usize] = true;
                        if h.heartbeat == 1 {
                            started.push(id);
                        }
                    }
                }
            }
        })
    }

    /// Kill whoever has gone silent: io, the logger and the viewer beat by
    /// themselves; estimator and controller only while io's ticks flow. Real
    /// time only: in lockstep a stopped consumer holds its publishers back (by
    /// design nothing is dropped), so one silence spreads to its neighbours.
    pub fn watch_heartbeats(&self, sup: &mut Supervisor, timeout: Duration) {
        use ServiceId as S;
        let fresh = |id: S| self.heard[id as usize].is_some_and(|t| t.elapsed() <= timeout);
        for id in [S::Io, S::Estimator, S::Controller, S::Logger, S::Viewer] {
            if matches!(id, S::Estimator | S::Controller) && !fresh(S::Io) {
                continue;
            }
            sup.kill_if_silent(id, self.heard[id as usize], timeout);
        }
    }

    /// Truth for every tick below `n`: nothing more will come for a faulty run.
    pub fn truth_up_to(&self, n: u64) -> bool {
        (0..n).all(|t| self.ticks.get(&t).is_some_and(|p| p.truth.is_some()))
    }

    pub fn complete_up_to(&self, n: u64) -> bool {
        (0..n).all(|t| {
            self.ticks.get(&t).is_some_and(|p| {
                p.truth.is_some()
                    && p.sensors.is_some()
                    && p.estimate.is_some()
                    && p.command.is_some()
                    && p.control.is_some()
            })
        })
    }

    /// Every tick's record. A healthy run has every part of every tick; a
    /// faulty one may lack parts (marked in `missing`), never the truth.
    pub fn records(&self, n: u64, rate_hz: f64, faulty: bool) -> Result<Vec<TickRecord>> {
        (0..n)
            .map(|t| {
                let p = self
                    .ticks
                    .get(&t)
                    .with_context(|| format!("tick {t}: nothing recorded"))?;
                let missing = |what: &str| format!("tick {t}: no {what} sample recorded");
                let truth = p.truth.as_ref().with_context(|| missing("truth"))?;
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
