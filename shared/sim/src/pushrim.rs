//! Real people's push-rim recordings: SmartWheel CSV files (the format
//! kineticstoolkit's `pushrimkinetics.read_file(..., 'smartwheel')` reads),
//! their pushes and the person's own chair identified from them. Pure: the
//! caller reads the file.
//!
//! A SmartWheel CSV row is one sample at 240 Hz, comma- or semicolon-separated:
//! column 1 the sample index, column 3 the wheel angle (degrees, wrapping at
//! 360), 6-17 the raw channels, 18-20 the forces Fx, Fy, Fz (N) and 21-23 the
//! moments Mx, My, Mz (N m), Mz the propulsive moment about the hub (positive
//! drives the wheel forwards). One wheel is instrumented: a person pushing
//! straight puts about the same on the other.

use crate::scenario::TorqueProfile;

/// The SmartWheel's sampling rate.
pub const SMARTWHEEL_HZ: f64 = 240.0;

/// One recorded wheel.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub rate_hz: f64,
    /// Wheel angle, unwrapped, from 0 at the first sample (rad).
    pub angle_rad: Vec<f64>,
    /// Propulsive moment on the rim (N m).
    pub mz_nm: Vec<f64>,
}

impl Recording {
    /// Parse a SmartWheel CSV file's text. Blank lines are skipped; a row
    /// without an angle or an Mz, or with a value that is not a number, is an
    /// error naming the line.
    pub fn parse_smartwheel(text: &str) -> Result<Self, String> {
        let mut angle_deg = Vec::new();
        let mut mz_nm = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let sep = if line.contains(';') { ';' } else { ',' };
            let cols: Vec<&str> = line.split(sep).map(str::trim).collect();
            let number = |c: usize, what: &str| -> Result<f64, String> {
                let text = cols
                    .get(c)
                    .ok_or_else(|| format!("line {}: no column {c} ({what})", i + 1))?;
                text.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        format!(
                            "line {}: column {c} ({what}) is {text:?}, not a number",
                            i + 1
                        )
                    })
            };
            angle_deg.push(number(3, "wheel angle, deg")?);
            mz_nm.push(number(23, "Mz, N m")?);
        }
        if angle_deg.len() < 2 {
            return Err("fewer than two samples: not a SmartWheel recording".into());
        }
        Ok(Self {
            rate_hz: SMARTWHEEL_HZ,
            angle_rad: unwrap_deg(&angle_deg),
            mz_nm,
        })
    }

    pub fn len(&self) -> usize {
        self.mz_nm.len()
    }

    pub fn is_empty(&self) -> bool {
        self.mz_nm.is_empty()
    }

    pub fn duration_s(&self) -> f64 {
        self.len() as f64 / self.rate_hz
    }

    /// Time of sample `i` (s).
    pub fn t_s(&self, i: usize) -> f64 {
        i as f64 / self.rate_hz
    }

    /// The distance the wheel rolled, at `wheel_radius_m`.
    pub fn distance_m(&self, wheel_radius_m: f64) -> f64 {
        self.angle_rad.last().copied().unwrap_or(0.0) * wheel_radius_m
    }

    /// The person's Mz on both rims, from `from_s` on (time from 0 there).
    pub fn both_hands(&self, from_s: f64) -> TorqueProfile {
        let first = ((from_s * self.rate_hz).ceil().max(0.0) as usize).min(self.len());
        let time_s: Vec<f64> = (first..self.len())
            .map(|i| self.t_s(i) - self.t_s(first))
            .collect();
        let mz = self.mz_nm[first..].to_vec();
        TorqueProfile {
            time_s,
            left_nm: mz.clone(),
            right_nm: mz,
        }
    }

    /// Mz averaged over each period of `rate_hz` (the impulse kept), with the
    /// angle at each period's end: the recording as a chair sampling at its
    /// own rate would have seen it.
    pub fn resampled(&self, rate_hz: f64) -> Recording {
        let n = (self.duration_s() * rate_hz).floor() as usize;
        let mut angle_rad = Vec::with_capacity(n);
        let mut mz_nm = Vec::with_capacity(n);
        for k in 0..n {
            let (t0, t1) = (k as f64 / rate_hz, (k + 1) as f64 / rate_hz);
            mz_nm.push(self.mean_between(t0, t1));
            angle_rad.push(self.angle_at(t1));
        }
        Recording {
            rate_hz,
            angle_rad,
            mz_nm,
        }
    }

    /// The angle at `t_s`, linearly interpolated.
    fn angle_at(&self, t_s: f64) -> f64 {
        let x = (t_s * self.rate_hz).clamp(0.0, (self.len() - 1) as f64);
        let i = (x.floor() as usize).min(self.len() - 2);
        let f = x - i as f64;
        self.angle_rad[i] + f * (self.angle_rad[i + 1] - self.angle_rad[i])
    }

    /// The mean Mz over `[t0, t1)`, each sample held for its period.
    fn mean_between(&self, t0: f64, t1: f64) -> f64 {
        let dt = 1.0 / self.rate_hz;
        let mut sum = 0.0;
        let first = (t0 * self.rate_hz).floor().max(0.0) as usize;
        for i in first..self.len() {
            let (a, b) = (i as f64 * dt, (i + 1) as f64 * dt);
            if a >= t1 {
                break;
            }
            let overlap = b.min(t1) - a.max(t0);
            if overlap > 0.0 {
                sum += self.mz_nm[i] * overlap;
            }
        }
        sum / (t1 - t0)
    }
}

/// How pushes are told from the moment on one rim (after kineticstoolkit's
/// tutorial, which detects them on the total force: up through 5 N, down
/// through 2 N, at least 0.1 s, a peak of at least 25 N; here on Mz, at a
/// hand rim of about 0.27 m: 1.0 N m, 0.5 N m, 0.1 s, a peak of 3 N m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushDetection {
    pub start_nm: f64,
    pub end_nm: f64,
    pub min_push_s: f64,
    pub min_peak_nm: f64,
}

impl Default for PushDetection {
    fn default() -> Self {
        Self {
            start_nm: 1.0,
            end_nm: 0.5,
            min_push_s: 0.1,
            min_peak_nm: 3.0,
        }
    }
}

/// One push: the hand on the rim from `start_s` to `end_s`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Push {
    pub start_s: f64,
    pub end_s: f64,
    pub push_time_s: f64,
    /// How far the wheel turned while the hand pushed.
    pub push_angle_deg: f64,
    pub peak_mz_nm: f64,
    pub mean_mz_nm: f64,
    /// From the start to the peak.
    pub rate_of_rise_nm_per_s: f64,
}

/// A whole record's pushing, per push and per record.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PushAnalysis {
    pub pushes: Vec<Push>,
    /// Pushes per second, from the first push's start to the last one's.
    pub cadence_hz: f64,
    pub push_time_s: Stat,
    pub push_angle_deg: Stat,
    pub peak_mz_nm: Stat,
    pub mean_mz_nm: Stat,
    pub rate_of_rise_nm_per_s: Stat,
    /// The largest change of Mz within 10 ms (a control tick) anywhere in
    /// the record, grips, releases and impacts included: how fast a hand
    /// moves the reading (`estimator::rim_jump` is set beyond it).
    pub steepest_10ms_nm: f64,
    /// The whole record's distance, and the mean speed from the first push on.
    pub distance_m: f64,
    pub speed_mps: f64,
    /// The work both hands did per metre rolled (J/m, the mean propulsive
    /// force), from the first push on; one wheel recorded, the other taken as its twin.
    pub work_per_m_j: f64,
}

/// The median and the 5th and 95th percentiles of a per-push figure.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stat {
    pub p5: f64,
    pub p50: f64,
    pub p95: f64,
}

impl Stat {
    fn of(mut v: Vec<f64>) -> Self {
        if v.is_empty() {
            return Self {
                p5: f64::NAN,
                p50: f64::NAN,
                p95: f64::NAN,
            };
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let x = p * (v.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x.fract());
            v[i] + f * (v[(i + 1).min(v.len() - 1)] - v[i])
        };
        Self {
            p5: q(0.05),
            p50: q(0.5),
            p95: q(0.95),
        }
    }
}

impl Recording {
    /// A record from a run's ticks: the person's torque on one rim and the
    /// chair's path, at the control rate.
    pub fn from_run(rate_hz: f64, x_m: &[f64], tau_h_nm: &[f64], wheel_radius_m: f64) -> Self {
        Self {
            rate_hz,
            angle_rad: x_m.iter().map(|x| (x - x_m[0]) / wheel_radius_m).collect(),
            mz_nm: tau_h_nm.to_vec(),
        }
    }

    /// The pushes and what they add up to.
    pub fn analyse(&self, d: &PushDetection, wheel_radius_m: f64) -> PushAnalysis {
        let mut pushes = Vec::new();
        let mut start: Option<usize> = None;
        for i in 0..self.len() {
            let mz = self.mz_nm[i];
            match start {
                None if mz >= d.start_nm => start = Some(i),
                Some(s) if mz < d.end_nm || i + 1 == self.len() => {
                    start = None;
                    let (peak_i, peak) = (s..i)
                        .map(|j| (j, self.mz_nm[j]))
                        .fold((s, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
                    let push_time_s = (i - s) as f64 / self.rate_hz;
                    if push_time_s < d.min_push_s || peak < d.min_peak_nm {
                        continue;
                    }
                    let mean = self.mz_nm[s..i].iter().sum::<f64>() / (i - s) as f64;
                    let rise_s = (peak_i - s).max(1) as f64 / self.rate_hz;
                    pushes.push(Push {
                        start_s: self.t_s(s),
                        end_s: self.t_s(i),
                        push_time_s,
                        push_angle_deg: (self.angle_rad[i] - self.angle_rad[s]).to_degrees(),
                        peak_mz_nm: peak,
                        mean_mz_nm: mean,
                        rate_of_rise_nm_per_s: (peak - self.mz_nm[s]) / rise_s,
                    });
                }
                _ => {}
            }
        }
        let stat = |f: fn(&Push) -> f64| Stat::of(pushes.iter().map(f).collect());
        let (first, last) = (pushes.first(), pushes.last());
        let cadence_hz = match (first, last) {
            (Some(a), Some(b)) if pushes.len() > 1 && b.start_s > a.start_s => {
                (pushes.len() - 1) as f64 / (b.start_s - a.start_s)
            }
            _ => f64::NAN,
        };
        // From the first push on: the rolling the pushes paid for.
        let from = first.map_or(0, |p| (p.start_s * self.rate_hz).round() as usize);
        let rolled_m = (self.angle_rad[self.len() - 1] - self.angle_rad[from]) * wheel_radius_m;
        let work_j: f64 = (from + 1..self.len())
            .map(|i| 2.0 * self.mz_nm[i] * (self.angle_rad[i] - self.angle_rad[i - 1]))
            .sum();
        let span_s = self.t_s(self.len() - 1) - self.t_s(from);
        PushAnalysis {
            cadence_hz,
            push_time_s: stat(|p| p.push_time_s),
            push_angle_deg: stat(|p| p.push_angle_deg),
            peak_mz_nm: stat(|p| p.peak_mz_nm),
            mean_mz_nm: stat(|p| p.mean_mz_nm),
            rate_of_rise_nm_per_s: stat(|p| p.rate_of_rise_nm_per_s),
            steepest_10ms_nm: {
                let k = ((0.01 * self.rate_hz + 1e-9).floor() as usize).max(1);
                self.mz_nm
                    .windows(k + 1)
                    .map(|w| (w[k] - w[0]).abs())
                    .fold(0.0, f64::max)
            },
            distance_m: self.distance_m(wheel_radius_m),
            speed_mps: if span_s > 0.0 {
                rolled_m / span_s
            } else {
                f64::NAN
            },
            work_per_m_j: if rolled_m > 0.0 {
                work_j / rolled_m
            } else {
                f64::NAN
            },
            pushes,
        }
    }
}

/// The person's own chair identified from a record on level ground: eq. (2)
/// fitted by the chair's own identifier (`onboard::control::identifier`) to
/// both hands' moment (twice the recorded wheel's) and the wheel's motion, at
/// `rate_hz`; over the whole record and over each third of it (the spread).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OwnChair {
    /// `[M kg, K N s/m, mu M kg]` over the whole record.
    pub phi: [f64; 3],
    /// Their standard deviations (the identifier's covariance).
    pub sd: [f64; 3],
    /// Each third's estimates (each from the prior).
    pub thirds: [[f64; 3]; 3],
    /// Windows the identifier learnt from.
    pub updates: u64,
    /// mu = mu M / M.
    pub rolling_mu: f64,
    /// The resistance at the record's mean speed, K v + mu M g (N).
    pub resistance_n: f64,
}

/// The identifier's windows and gates (chair.toml's `[control.identifier]`)
/// and the wheel. Its prior and bounds are not the chair's (those describe
/// the power-assisted chair the controller expects): a record of somebody
/// else's chair starts from next to nothing, bounded only by physics
/// (nothing negative), so what it finds is the record's alone.
#[derive(Debug, Clone, Copy)]
pub struct IdentifyWith<'a> {
    pub params: &'a onboard::params::IdentifierParams,
    pub wheel_radius_m: f64,
    pub gravity_mps2: f64,
    /// The rate the record is resampled to (the chair's control rate).
    pub rate_hz: f64,
}

impl Recording {
    pub fn identify(&self, w: &IdentifyWith) -> OwnChair {
        let c = self.resampled(w.rate_hz);
        let n = c.len();
        // The whole record in memory: a record is one chair on one floor. A
        // prior of 1000 kg, 1000 N s/m and 100 kg spread around a mid guess
        // weighs like less than a window of data.
        let params = onboard::params::IdentifierParams {
            memory_s: 1e9,
            prior_sd: [1e3, 1e3, 1e2],
            ..*w.params
        };
        let run = |range: std::ops::Range<usize>| {
            let mut id = onboard::control::Identifier::new(
                &params,
                [80.0, 10.0, 1.0],
                [-1e9; 3],
                [1e9; 3],
                w.wheel_radius_m,
                w.gravity_mps2,
                1.0 / w.rate_hz,
            );
            for k in range {
                let x = c.angle_rad[k] * w.wheel_radius_m;
                let prev = if k > 0 {
                    c.angle_rad[k - 1]
                } else {
                    c.angle_rad[0]
                };
                id.step(&onboard::control::PeriodInput {
                    position_m: x,
                    speed_mps: (c.angle_rad[k] - prev) * w.wheel_radius_m * w.rate_hz,
                    slope_rad: 0.0,
                    tau_h_total_nm: 2.0 * c.mz_nm[k],
                    tau_m_total_nm: 0.0,
                    usable: true,
                });
            }
            id
        };
        let whole = run(0..n);
        let third = |i: usize| run(i * n / 3..(i + 1) * n / 3).phi_hat();
        let phi = whole.phi_hat();
        let a = self.analyse(&PushDetection::default(), w.wheel_radius_m);
        OwnChair {
            phi,
            sd: whole.sd(),
            thirds: [third(0), third(1), third(2)],
            updates: whole.updates(),
            rolling_mu: phi[2] / phi[0],
            resistance_n: phi[1] * a.speed_mps + phi[2] * w.gravity_mps2,
        }
    }
}

/// Degrees wrapping at 360 into radians from 0, unwrapped.
fn unwrap_deg(deg: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(deg.len());
    let mut turns = 0.0;
    for (i, d) in deg.iter().enumerate() {
        if i > 0 {
            let step = d - deg[i - 1];
            if step < -180.0 {
                turns += 360.0;
            } else if step > 180.0 {
                turns -= 360.0;
            }
        }
        out.push((d + turns - deg[0]).to_radians());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows as a SmartWheel writes them (24 columns, a trailing separator).
    fn row(i: usize, angle_deg: f64, mz: f64, sep: char) -> String {
        let mut cols: Vec<String> = vec![i.to_string(); 24];
        cols[3] = format!("{angle_deg:.2}");
        cols[23] = format!("{mz:.2}");
        cols.join(&sep.to_string()) + &sep.to_string()
    }

    #[test]
    fn rows_of_either_separator_parse_and_the_angle_is_unwrapped() {
        let text: String = (0..6)
            .map(|i| {
                row(
                    i,
                    (350.0 + 5.0 * i as f64) % 360.0,
                    i as f64,
                    if i % 2 == 0 { ',' } else { ';' },
                )
            })
            .collect::<Vec<_>>()
            .join("\n");
        let r = Recording::parse_smartwheel(&format!("\n{text}\n\n")).unwrap();
        assert_eq!(r.len(), 6);
        assert_eq!(r.mz_nm, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        // 350 -> 355 -> 0 -> 5 ...: 25 degrees in all, across the wrap.
        assert!(
            (r.angle_rad[5] - 25f64.to_radians()).abs() < 1e-9,
            "{:?}",
            r.angle_rad
        );
        assert!((r.distance_m(0.3) - 0.3 * 25f64.to_radians()).abs() < 1e-9);
    }

    #[test]
    fn a_bad_row_is_an_error_naming_its_line_and_column() {
        let e = Recording::parse_smartwheel("1,2,3\n").unwrap_err();
        assert!(e.contains("line 1: no column 3"), "{e}");
        let mut bad = row(0, 2.0, 1.0, ',');
        bad = bad.replace(",1.00,", ",x,");
        let e = Recording::parse_smartwheel(&format!("{}\n{bad}\n", row(0, 0.0, 0.0, ',')))
            .unwrap_err();
        assert!(e.contains("line 2: column 23 (Mz, N m) is \"x\""), "{e}");
        assert!(Recording::parse_smartwheel("").is_err());
    }

    #[test]
    fn pushes_are_found_measured_and_summed_up() {
        // 100 Hz, 4 half-sine pushes of 0.4 s every second, peak 8 N m, and a
        // 0.05 s flicker that is no push; the wheel turns 3 rad/s.
        let rate = 100.0;
        let mz: Vec<f64> = (0..450)
            .map(|i| {
                let t = i as f64 / rate;
                let phase = t - t.floor();
                if t < 4.0 && phase < 0.4 {
                    8.0 * (std::f64::consts::PI * phase / 0.4).sin()
                } else if (4.2..4.25).contains(&t) {
                    5.0
                } else {
                    0.0
                }
            })
            .collect();
        let angle: Vec<f64> = (0..450).map(|i| 3.0 * i as f64 / rate).collect();
        let r = Recording {
            rate_hz: rate,
            angle_rad: angle,
            mz_nm: mz,
        };
        let a = r.analyse(&PushDetection::default(), 0.3);
        assert_eq!(a.pushes.len(), 4, "{:?}", a.pushes);
        assert!((a.cadence_hz - 1.0).abs() < 1e-9);
        let p = a.pushes[1];
        // Above 1 N m from 0.04 s to 0.37 s (below 0.5 N m) of each push.
        assert!(
            (p.start_s - 1.02).abs() < 0.011 && (p.end_s - 1.39).abs() < 0.011,
            "{p:?}"
        );
        assert!((a.peak_mz_nm.p50 - 8.0).abs() < 1e-9);
        assert!((p.push_angle_deg - (3.0 * p.push_time_s).to_degrees()).abs() < 1e-6);
        assert!(
            p.rate_of_rise_nm_per_s > 30.0 && p.rate_of_rise_nm_per_s < 50.0,
            "{p:?}"
        );
        // Work per metre: both hands' impulse times 3 rad/s (four pushes and
        // the flicker) over the metres rolled from the first push on.
        let impulse = 4.0 * 8.0 * 2.0 / std::f64::consts::PI * 0.4 + 5.0 * 0.05;
        let rolled = 0.3 * 3.0 * (4.49 - a.pushes[0].start_s);
        let expect = 2.0 * 3.0 * impulse / rolled;
        assert!(
            (a.work_per_m_j - expect).abs() / expect < 0.02,
            "{} {expect}",
            a.work_per_m_j
        );
        assert!((a.speed_mps - 0.9).abs() < 1e-6 && (a.distance_m - 0.3 * 3.0 * 4.49).abs() < 1e-6);
    }

    /// A record made by eq. (2) itself (M 90 kg, K 4 N s/m, mu M 1.2 kg,
    /// pushes of a varying strength at 240 Hz) gives its chair back.
    #[test]
    fn a_chair_that_follows_eq_2_is_identified_from_its_record() {
        let (m, k, mu_m, r, g) = (90.0, 4.0, 1.2, 0.3, 9.81);
        let dt = 1.0 / SMARTWHEEL_HZ;
        let (mut v, mut x) = (0.0f64, 0.0f64);
        let (mut angle, mut mz) = (Vec::new(), Vec::new());
        for i in 0..(40.0 * SMARTWHEEL_HZ) as usize {
            let t = i as f64 * dt;
            let phase = (t * 0.8).fract();
            let strength = 8.0 + 4.0 * (t * 0.13).sin();
            let tau = if t > 1.0 && phase < 0.35 {
                strength * (std::f64::consts::PI * phase / 0.35).sin()
            } else {
                0.0
            };
            mz.push(tau);
            angle.push(x / r);
            let force = 2.0 * tau / r - k * v - if v > 0.0 { mu_m * g } else { 0.0 };
            v = (v + force / m * dt).max(0.0);
            x += v * dt;
        }
        let rec = Recording {
            rate_hz: SMARTWHEEL_HZ,
            angle_rad: angle,
            mz_nm: mz,
        };
        let params = onboard::params::IdentifierParams {
            window_s: 0.3,
            average_s: 0.1,
            memory_s: 30.0,
            min_speed_mps: 0.03,
            max_slope_change_deg: 0.5,
            force_noise_n: 5.0,
            prior_sd: [40.0, 60.0, 1.0],
            identified_rel_sd: 0.05,
            max_condition: 1e6,
        };
        let o = rec.identify(&IdentifyWith {
            params: &params,
            wheel_radius_m: r,
            gravity_mps2: g,
            rate_hz: 100.0,
        });
        let [m_hat, k_hat, mu_hat] = o.phi;
        assert!((m_hat - m).abs() < 0.05 * m, "{o:?}");
        assert!((k_hat - k).abs() < 1.0, "{o:?}");
        assert!((mu_hat - mu_m).abs() < 0.15, "{o:?}");
    }

    #[test]
    fn resampling_keeps_the_impulse_and_reads_the_angle_at_each_period_end() {
        // 2.4 s at 240 Hz: Mz 0 then 12 N m from 1 s; the wheel turns 1 rad/s.
        let text: String = (0..576)
            .map(|i| {
                let t = i as f64 / 240.0;
                row(
                    i,
                    (t.to_degrees()) % 360.0,
                    if t >= 1.0 { 12.0 } else { 0.0 },
                    ',',
                )
            })
            .collect::<Vec<_>>()
            .join("\n");
        let r = Recording::parse_smartwheel(&text).unwrap();
        let c = r.resampled(100.0);
        assert_eq!(c.len(), 240);
        assert!(c.mz_nm[99].abs() < 1e-9 && (c.mz_nm[100] - 12.0).abs() < 1e-9);
        let impulse = |x: &Recording| x.mz_nm.iter().sum::<f64>() / x.rate_hz;
        assert!((impulse(&c) - 12.0 * 1.4).abs() < 1e-9, "{}", impulse(&c));
        assert!((c.angle_rad[49] - 0.5).abs() < 0.01, "{}", c.angle_rad[49]);
        // Both hands from 1 s: the profile starts there, at 12 N m each.
        let p = r.both_hands(1.0);
        assert_eq!(p.time_s[0], 0.0);
        assert_eq!((p.left_nm[0], p.right_nm[0]), (12.0, 12.0));
    }
}
