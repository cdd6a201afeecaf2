//! How the chair's samples are written to Rerun: stable entity paths (listed
//! in docs/TELEMETRY.md), a `tick` sequence timeline and a `time` timeline,
//! text logs on change for mode, faults and health, and the blueprint the
//! stock viewer opens on. Used by the logger (every sample, to a file) and the
//! viewer (decimated, served over gRPC); only they depend on rerun.

mod written;
pub use written::Written;

use anyhow::Result;
use rerun::blueprint::{Blueprint, BlueprintActivation, Grid, TextLogView, TimeSeriesView};
use rerun::{RecordingStream, Scalars, TextLog};
use service::recorder::Sample;

/// The stock viewer's panels: slope, acceleration, speed, torques per wheel,
/// parameter estimates against truth, loop latency, mode and faults.
pub fn blueprint() -> Blueprint {
    let series = |name: &str, contents: &[&str]| {
        TimeSeriesView::new(name).with_contents(contents.iter().copied())
    };
    Blueprint::new(Grid::new([
        series(
            "Slope: true, estimate, raw (deg)",
            &["/slope/true", "/slope/estimate", "/slope/raw"],
        )
        .into(),
        series("Acceleration (m/s^2)", &["/accel/**"]).into(),
        series("Speed (m/s)", &["/speed/**"]).into(),
        series(
            "Left wheel torque: human, motor (N m)",
            &["/torque/human/left", "/torque/motor/left"],
        )
        .into(),
        series(
            "Right wheel torque: human, motor (N m)",
            &["/torque/human/right", "/torque/motor/right"],
        )
        .into(),
        series(
            "Mass M (kg): estimate, true",
            &["/params/M", "/params/true/M"],
        )
        .into(),
        series(
            "Viscous K (N s/m): estimate, true",
            &["/params/K", "/params/true/K"],
        )
        .into(),
        series(
            "Rolling mu*M (kg): estimate, true",
            &["/params/mu_M", "/params/true/mu_M"],
        )
        .into(),
        series(
            "Loop latency, SYNC to motor frames (us)",
            &["/timing/latency_us"],
        )
        .into(),
        TextLogView::new("Mode, faults, health")
            .with_contents(["/mode", "/faults", "/health/**"])
            .into(),
    ]))
}

/// Send the blueprint so the viewer opens on it.
pub fn send_blueprint(rec: &RecordingStream) -> Result<()> {
    blueprint().send(
        rec,
        BlueprintActivation {
            make_active: true,
            make_default: true,
        },
    )?;
    Ok(())
}

impl Writer {
    /// `truth_params`: the simulated chair's [M, K, mu M], logged beside the estimates.
    pub fn new(rec: RecordingStream, rate_hz: f64, truth_params: [f64; 3]) -> Self {
        Self {
            rec,
            rate_hz,
            truth_params,
            last: Last::default(),
            gaps: Gaps::default(),
        }
    }

    /// Continue in a new recording (rotation): text logs are repeated there.
    pub fn restart(&mut self, rec: RecordingStream) {
        self.rec = rec;
        self.last = Last::default();
    }

    /// The writer is given every `stride`-th tick (a decimating viewer).
    pub fn with_stride(mut self, stride: u64) -> Self {
        self.gaps.stride = stride.max(1);
        self
    }

    /// Ticks never seen, per topic, summed (samples lost before the writer got them).
    pub fn dropped(&self) -> u64 {
        self.gaps.dropped
    }
}

/// What was last logged as text, to log text only on change.
#[derive(Default)]
struct Last {
    mode: Option<(u8, u8)>,
    faults: Option<u32>,
    health: [Option<u8>; 8],
}

/// Samples lost before the logger saw them (real time only: a slow reader's
/// oldest samples are overwritten rather than holding the control loop back).
#[derive(Default)]
struct Gaps {
    last_tick: [Option<u64>; 5],
    dropped: u64,
    /// Ticks between two samples the writer is given (1, or the viewer's decimation).
    stride: u64,
}

impl Gaps {
    fn see(&mut self, topic: usize, tick: u64) {
        let stride = self.stride.max(1);
        if let Some(last) = self.last_tick[topic]
            && tick > last + stride
        {
            self.dropped += (tick - last) / stride - 1;
        }
        self.last_tick[topic] = Some(tick);
    }
}

pub struct Writer {
    pub rec: RecordingStream,
    rate_hz: f64,
    truth_params: [f64; 3],
    last: Last,
    gaps: Gaps,
}

impl Writer {
    fn at(&self, tick: u64) {
        self.rec.set_time_sequence("tick", tick as i64);
        self.rec
            .set_duration_secs("time", tick as f64 / self.rate_hz);
    }

    fn scalar(&self, path: &str, v: f64) -> Result<()> {
        self.rec.log(path, &Scalars::new([v]))?;
        Ok(())
    }

    fn text(&self, path: &str, text: String, level: &str) -> Result<()> {
        self.rec.log(path, &TextLog::new(text).with_level(level))?;
        Ok(())
    }

    /// Log one sample at its tick.
    pub fn log(&mut self, s: &Sample) -> Result<()> {
        let deg = f64::to_degrees;
        match s {
            Sample::Truth(v) => self.gaps.see(0, v.header.tick),
            Sample::Sensors(v) => self.gaps.see(1, v.header.tick),
            Sample::Estimate(v) => self.gaps.see(2, v.header.tick),
            Sample::Command(v) => self.gaps.see(3, v.header.tick),
            Sample::Control(v) => self.gaps.see(4, v.header.tick),
            Sample::Timing(_) | Sample::Health(_) => {}
        }
        match s {
            Sample::Truth(t) => {
                self.at(t.header.tick);
                self.scalar("slope/true", deg(t.slope_rad))?;
                self.scalar("accel/true", t.a_mps2)?;
                self.scalar("speed/true", t.v_mps)?;
                self.scalar("position/true", t.x_m)?;
                self.scalar("torque/human_true/left", t.tau_h_left_nm)?;
                self.scalar("torque/human_true/right", t.tau_h_right_nm)?;
                if t.caster_load_n.is_finite() {
                    // The frame pitches (a scenario's [tip]).
                    self.scalar("pitch/true", deg(t.pitch_rad))?;
                    self.scalar("tip/caster_load_true", t.caster_load_n)?;
                }
                let [m, k, mu_m] = self.truth_params;
                self.scalar("params/true/M", m)?;
                self.scalar("params/true/K", k)?;
                self.scalar("params/true/mu_M", mu_m)?;
            }
            Sample::Sensors(v) => {
                self.at(v.header.tick);
                self.scalar("torque/human/left", v.tau_h_left_nm)?;
                self.scalar("torque/human/right", v.tau_h_right_nm)?;
                self.scalar("inclinometer/1", deg(v.incl1_rad))?;
                self.scalar("inclinometer/2", deg(v.incl2_rad))?;
            }
            Sample::Estimate(e) => {
                self.at(e.header.tick);
                self.scalar("slope/estimate", deg(e.slope_rad))?;
                self.scalar("slope/raw", deg(e.slope_raw_rad))?;
                self.scalar("slope/kalman", deg(e.slope_kf_rad))?;
                self.scalar("slope/check", deg(e.slope_check_rad))?;
                self.scalar("pitch/estimate", deg(e.pitch_rad))?;
                self.scalar("accel/estimate", e.accel_mps2)?;
                self.scalar("speed/estimate", e.speed_mps)?;
                self.scalar("position/estimate", e.position_m)?;
            }
            Sample::Command(c) => {
                self.at(c.header.tick);
                self.scalar("torque/motor/left", c.tau_m_left_nm)?;
                self.scalar("torque/motor/right", c.tau_m_right_nm)?;
                self.scalar("brake", f64::from(c.brake))?;
                if self.last.mode != Some((c.mode, c.safety)) {
                    self.last.mode = Some((c.mode, c.safety));
                    let mode = msgs::ControlMode::from_u8(c.mode).map_or("?", |m| m.name());
                    let safety = msgs::SafetyState::from_u8(c.safety).map_or("?", |s| s.name());
                    self.text("mode", format!("{mode} / {safety}"), TextLogLevel::INFO)?;
                }
            }
            Sample::Control(t) => {
                self.at(t.header.tick);
                self.scalar("params/M", t.phi_hat[0])?;
                self.scalar("params/K", t.phi_hat[1])?;
                self.scalar("params/mu_M", t.phi_hat[2])?;
                self.scalar("position/reference", t.x_d_m)?;
                self.scalar("tracking/e", t.e_m)?;
                self.scalar("tracking/s", t.s_mps)?;
                if t.tip_margin_n.is_finite() {
                    self.scalar("tip/margin", t.tip_margin_n)?;
                }
                self.scalar("tip/given_up", t.tip_given_up_nm)?;
                let faults = t.reasons.bits;
                if self.last.faults != Some(faults) {
                    self.last.faults = Some(faults);
                    let names = t.reasons.names();
                    let (text, level) = if names.is_empty() {
                        ("none".to_string(), TextLogLevel::INFO)
                    } else {
                        (names, TextLogLevel::WARN)
                    };
                    self.text("faults", text, level)?;
                }
            }
            Sample::Timing(t) => {
                self.at(t.header.tick);
                self.scalar("timing/latency_us", t.latency_us)?;
                self.scalar("timing/deadline_missed", f64::from(t.deadline_missed))?;
            }
            Sample::Health(h) => {
                let i = usize::from(h.service).min(7);
                if self.last.health[i] != Some(h.state) {
                    self.last.health[i] = Some(h.state);
                    self.at(h.header.tick);
                    let text = format!(
                        "state {} heartbeat {} stale inputs {} deadline misses {}",
                        h.state, h.heartbeat, h.stale_inputs, h.deadline_misses
                    );
                    self.text(
                        &format!("health/{}", service_name(h.service)),
                        text,
                        TextLogLevel::INFO,
                    )?;
                }
            }
        }
        Ok(())
    }
}

struct TextLogLevel;
impl TextLogLevel {
    const INFO: &'static str = rerun::components::TextLogLevel::INFO;
    const WARN: &'static str = rerun::components::TextLogLevel::WARN;
}

fn service_name(id: u8) -> &'static str {
    service::ServiceId::from_u8(id).map_or("unknown", |s| s.name())
}

/// Rotating recordings on the chair: file names sort by age.
pub mod rotation {
    /// `drive-<start unix seconds>-<sequence>.rrd`, zero-padded so names sort by age.
    pub fn file_name(start_unix_s: u64, sequence: u32) -> String {
        format!("drive-{start_unix_s:012}-{sequence:05}.rrd")
    }

    /// Of the recordings `names` in a folder, those to delete so that at most
    /// `keep` remain (the oldest first). Names that are not ours are never touched.
    pub fn to_delete(names: &[String], keep: usize) -> Vec<String> {
        let mut ours: Vec<&String> = names
            .iter()
            .filter(|n| n.starts_with("drive-") && n.ends_with(".rrd"))
            .collect();
        ours.sort();
        let excess = ours.len().saturating_sub(keep);
        ours.into_iter().take(excess).cloned().collect()
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn the_oldest_files_beyond_the_limit_go_and_nothing_else() {
            let names: Vec<String> = [
                file_name(1_700_000_000, 2),
                "notes.txt".into(),
                file_name(1_600_000_000, 0),
                file_name(1_700_000_000, 1),
                "other.rrd".into(),
            ]
            .into();
            assert_eq!(
                to_delete(&names, 1),
                vec![file_name(1_600_000_000, 0), file_name(1_700_000_000, 1)]
            );
            assert!(to_delete(&names, 10).is_empty());
            assert!(file_name(99, 1) < file_name(100, 0), "names sort by age");
        }
    }
}
