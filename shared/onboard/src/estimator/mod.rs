//! The estimator: encoder odometry, speed and acceleration, the slope by the
//! configured mode (eq. (5) with encoder acceleration, the coupled eqs. (5)+(6),
//! raw, or a Kalman baseline) and the redundancy check between the two
//! inclinometers. Allocation-free per step; never propagates a NaN into its
//! filters (a bad reading is replaced by the last good one and flagged).

pub mod calibration;
mod kalman;
mod odometry;
mod pitch;
mod readings;
mod rim_jump;
mod slope;
mod wheel_scale;

pub use kalman::{MotionFilter, SlopeKalman};
pub use odometry::{EncoderSpeed, Odometry};
pub use pitch::{LiftTorque, RoadAndPitch, RoadPitch};
pub use slope::{EncoderCompensated, PairAssessment, TwoSensor, assess_pair};
pub use wheel_scale::WheelScale;

use crate::dynamics::{WheelGrade, caster_load_n, lift_moment_nm};
use crate::lti::LtiError;
use crate::params::{ChairParams, EstimatorMode, OnboardParams};
use msgs::{Estimate, EstimateFlags, Header, Message, SensorSample, SensorStatus};
use readings::{Inclinometers, LastGood, StuckDetector};

/// After the warm-up the slope filter may still be settling from a restart
/// of a rolling chair: seen 0.5 s beyond it after corrupted encoder frames,
/// where a lift detector taking that for pitch held a wrong road. (At
/// power-on the filters start at rest from the reading: no transient.)
const PITCH_SETTLE_S: f64 = 1.0;

/// A rim torque read well again is trusted after this long (`TORQUE_FAULT`).
const TORQUE_FAULT_HOLD_S: f64 = 0.5;

/// What `road_and_pitch` is told of a tick.
struct PitchInput {
    slope_rad: f64,
    position_m: f64,
    yaw_rad: f64,
    speed_mps: f64,
    /// The encoders' acceleration (scaled).
    accel_enc_mps2: f64,
    tau_h_total_nm: f64,
    /// The rims' and the drives' torque on the wheels.
    tau_total_nm: f64,
    /// The slope's inputs (encoders, inclinometers) present and plausible.
    inputs_trusted: bool,
    /// The filters' transient after a (re)start or a bad input.
    settling: bool,
}

pub struct Estimator {
    mode: EstimatorMode,
    t_s: f64,
    metres_per_count: f64,
    track_width_m: f64,
    incl_range_rad: f64,
    /// Each inclinometer's offset, subtracted from its readings (radians).
    incl_offset_rad: [f64; 2],
    torque_range_nm: f64,
    odometry: Odometry,
    forward: MotionFilter,
    yaw: MotionFilter,
    comp: [EncoderCompensated; 2],
    /// The wheels' real radius over the nominal one, learnt from the pushes.
    wheel_scale: WheelScale,
    /// Odometry with the learnt radius: the last raw position and the scaled one.
    scaled_position: Option<(f64, f64)>,
    two_sensor: Option<TwoSensor>,
    kalman: SlopeKalman,
    /// The road under the chair told from the frame's pitch.
    road_pitch: RoadPitch,
    /// For the hands' lift of the front (`dynamics::caster_load_n`).
    chair: ChairParams,
    /// The setup a lift must be explainable by: the measured one less
    /// `safety.anti_tip.setup_error_m`; and the torque on the wheels (rims
    /// and drives) of the last `pitch::LIFT_SHOWS_WITHIN_S`, a ring.
    setup_low_m: f64,
    /// The anti-tip margin as a moment about the axle (N m).
    lift_margin_nm: f64,
    rear_grade: WheelGrade,
    recent_torque_nm: Vec<f64>,
    recent_next: usize,
    disagree_rad: f64,
    disagree_ticks: u32,
    disagree_count: u32,
    /// The slope when the inclinometers last agreed (held while suspect).
    agreed_slope: f64,
    incl_max_step_rad: f64,
    /// Whether each inclinometer was usable last tick (a returning one restarts its filter).
    incl_was_ok: [bool; 2],
    warmup_ticks: u64,
    wheel_scale_after_ticks: u64,
    /// A lift is told from the road only this long after a (re)start: the
    /// warm-up, and after a restart of a rolling chair `pitch_settle_ticks` more.
    pitch_after_ticks: u64,
    pitch_settle_ticks: u64,
    ticks: u64,
    /// Position and heading at the last accepted encoder reading.
    last_pose: Option<(f64, f64)>,
    last_incl: [LastGood; 2],
    last_torque: [LastGood; 2],
    stuck_ticks: u32,
    max_counts_per_tick: i64,
    last_tick: Option<u64>,
    torque_stuck: [StuckDetector; 2],
    /// Ticks the rim torque stays suspect after its last bad reading.
    torque_fault_hold_ticks: u32,
    torque_fault_ticks: u32,
    /// Each rim's jump check, and how far a hand may move it in a tick.
    rim_jump: [rim_jump::RimJump; 2],
    rim_jump_max_step_nm: f64,
    incl_stuck: [StuckDetector; 2],
}

impl Estimator {
    pub fn new(cfg: OnboardParams<'_>) -> Result<Self, LtiError> {
        let t_s = cfg.period_s();
        let e = &cfg.estimator;
        let s = &cfg.sensors;
        let metres_per_count = s.encoder.metres_per_count(cfg.chair.wheel_radius_m);
        // Quantisation noise of one count, as a standard deviation.
        let position_noise = metres_per_count / 12f64.sqrt();
        let two_sensor = if e.mode == EstimatorMode::TwoSensor {
            Some(TwoSensor::new(
                &s.incl1,
                &s.incl2,
                &e.filter_theta,
                &e.filter_accel,
                t_s,
            )?)
        } else {
            None
        };
        Ok(Self {
            mode: e.mode,
            t_s,
            metres_per_count,
            track_width_m: cfg.chair.track_width_m,
            incl_range_rad: s.incl1.range_deg.min(s.incl2.range_deg).to_radians(),
            incl_offset_rad: cfg.estimator.incl_offset_deg.map(f64::to_radians),
            torque_range_nm: s.torque.range_nm,
            odometry: Odometry::default(),
            forward: MotionFilter::new(t_s, e.motion.jerk_psd, position_noise),
            yaw: MotionFilter::new(
                t_s,
                e.motion.jerk_psd,
                position_noise * 2f64.sqrt() / cfg.chair.track_width_m,
            ),
            comp: [
                EncoderCompensated::new(&s.incl1, &e.filter_theta, t_s)?,
                EncoderCompensated::new(&s.incl2, &e.filter_theta, t_s)?,
            ],
            wheel_scale: WheelScale::new(&e.wheel_scale, t_s),
            scaled_position: None,
            two_sensor,
            kalman: SlopeKalman::new(
                t_s,
                e.kalman.jerk_psd,
                e.kalman.slope_psd,
                position_noise,
                e.kalman.incl_noise_deg.to_radians(),
                cfg.chair.gravity_mps2,
            ),
            road_pitch: RoadPitch::new(
                &e.pitch,
                cfg.safety.anti_tip.land_s,
                t_s,
                cfg.chair.setup.caster_base_m,
            ),
            setup_low_m: (cfg.chair.setup.com_ahead_of_axle_m - cfg.safety.anti_tip.setup_error_m)
                .max(0.0),
            lift_margin_nm: cfg.safety.anti_tip.caster_margin_n * cfg.chair.setup.caster_base_m,
            rear_grade: WheelGrade::new(t_s),
            recent_torque_nm: vec![
                0.0;
                (pitch::LIFT_SHOWS_WITHIN_S / t_s).ceil().max(1.0) as usize
            ],
            recent_next: 0,
            chair: cfg.chair.clone(),
            disagree_rad: e.disagree_deg.to_radians(),
            disagree_ticks: (e.disagree_s / t_s).ceil() as u32,
            disagree_count: 0,
            agreed_slope: 0.0,
            incl_max_step_rad: e.incl_max_rate_dps.to_radians() * t_s,
            incl_was_ok: [true; 2],
            warmup_ticks: (e.warmup_s / t_s).ceil() as u64,
            // Three time constants of the high-pass after the warm-up.
            pitch_after_ticks: 0,
            pitch_settle_ticks: (PITCH_SETTLE_S / t_s).ceil() as u64,
            wheel_scale_after_ticks: ((e.warmup_s + 3.0 / e.wheel_scale.highpass_hz.max(1e-3))
                / t_s)
                .ceil() as u64,
            ticks: 0,
            last_pose: None,
            last_incl: [LastGood::default(); 2],
            last_torque: [LastGood::default(); 2],
            stuck_ticks: (e.stuck_s / t_s).ceil() as u32,
            max_counts_per_tick: (e.max_wheel_speed_mps * t_s / metres_per_count).ceil() as i64 + 1,
            last_tick: None,
            torque_stuck: [StuckDetector::default(); 2],
            torque_fault_hold_ticks: (TORQUE_FAULT_HOLD_S / t_s).ceil() as u32,
            torque_fault_ticks: 0,
            rim_jump: [rim_jump::RimJump::default(); 2],
            rim_jump_max_step_nm: rim_jump::TORQUE_JUMP_NM_PER_S * t_s,
            incl_stuck: [StuckDetector::default(); 2],
        })
    }

    pub fn mode(&self) -> EstimatorMode {
        self.mode
    }

    pub fn period_s(&self) -> f64 {
        self.t_s
    }

    pub fn step(&mut self, s: &SensorSample) -> Estimate {
        let mut flags = EstimateFlags::EMPTY;
        // Ticks skipped (io was stalled or restarted): the filters' notion of
        // one period per step no longer holds; start over, warming up again.
        // The wheels may have turned through every skipped period.
        let periods = match self.last_tick {
            Some(last) if s.header.tick > last => s.header.tick - last,
            _ => 1,
        };
        if self
            .last_tick
            .is_some_and(|last| s.header.tick != last.wrapping_add(1))
        {
            self.ticks = 0;
        }
        // A later restart is not a power-on: the chair may be rolling.
        let power_on = self.last_tick.is_none();
        self.last_tick = Some(s.header.tick);
        let Inclinometers {
            y: [y1, y2],
            ok,
            tau_h_total,
        } = self.assess_readings(s, periods, &mut flags);
        let [ok1, ok2] = ok;
        let wheels = self.odometry_step(s, periods, &mut flags);
        if self.ticks == 0 {
            self.restart_filters([y1, y2], &wheels, power_on);
        }
        let ([raw_x, v, a_enc], [yaw, yaw_rate, _]) = match wheels.counts {
            Some(_) => (
                self.forward.step(wheels.position),
                self.yaw.step(wheels.heading),
            ),
            None => (self.forward.predict(), self.yaw.predict()),
        };
        let position = if wheels.counts.is_some() {
            self.last_pose = Some((wheels.position, wheels.heading));
            wheels.position
        } else {
            raw_x
        };
        let x = raw_x;
        // An inclinometer back after being lost: its filter was fed the
        // held value; its slope path starts over from the reading.
        for (i, (ok, y)) in [(ok1, y1), (ok2, y2)].into_iter().enumerate() {
            if ok && !self.incl_was_ok[i] && self.ticks > 0 {
                self.comp[i].restart_reading(y);
            }
            self.incl_was_ok[i] = ok;
        }
        let k = self.wheel_scale.scale();
        let (th1, share1) = self.comp[0].step_parts(y1, position, k);
        let (th2, share2) = self.comp[1].step_parts(y2, position, k);
        // The radius is learnt from a live inclinometer once every filter has
        // forgotten the last (re)start: a restart's step into a rolling
        // chair is an acceleration the inclinometers never felt.
        if self.ticks >= self.wheel_scale_after_ticks {
            if ok1 {
                self.wheel_scale.step(th1, share1);
            } else if ok2 {
                self.wheel_scale.step(th2, share2);
            }
        }
        // Odometry on the learnt radius: increments scaled, so a change of
        // the scale never makes the position jump.
        let x = match self.scaled_position {
            Some((raw, scaled)) => scaled + k * (x - raw),
            None => x,
        };
        self.scaled_position = Some((raw_x, x));
        let (v, a_enc) = (k * v, k * a_enc);
        let th_kf = self.kalman.step(position, y1);
        let (slope, accel) = match (self.mode, &mut self.two_sensor) {
            // The coupled solve needs both sensors; without one, eq. (5) on the other.
            (EstimatorMode::TwoSensor, Some(ts)) if ok1 && ok2 => ts.step(y1, y2),
            (EstimatorMode::TwoSensor, Some(ts)) => {
                let _ = ts.step(y1, y2);
                (if ok1 { th1 } else { th2 }, a_enc)
            }
            (EstimatorMode::Raw, _) => (if ok1 || !ok2 { y1 } else { y2 }, a_enc),
            (EstimatorMode::Kalman, _) => (th_kf, a_enc),
            _ => (if ok1 || !ok2 { th1 } else { th2 }, a_enc),
        };
        let slope = self.redundancy_check([th1, th2], ok, slope, &mut flags);
        flags.set(EstimateFlags::WARMING_UP, self.ticks < self.warmup_ticks);
        self.ticks += 1;
        // The raw reading has no acceleration compensation: every surge
        // would read as a lift. Nor is a slope estimated on a missing,
        // implausible or lost input, nor the filters' own transient after
        // a (re)start or such an input, told from a pitch (the anti-tip
        // rule's prediction still holds): a lift seen there held a wrong
        // road (fault matrix: encoder frames dropped on 4 deg).
        // (The warm-up itself is a restart's: `pitch_after_ticks` was set then.)
        // A rim torque's fault (missing, out of range, stuck) is none of the
        // slope's inputs: the lift is still told. Taken for one, a corrupted
        // torque frame every few ticks kept the pitch unseen while a brake
        // toggling on it jolted an active setup's front up to its tip.
        let slope_inputs_bad = wheels.counts.is_none()
            || !(ok1 || ok2)
            || flags.intersects(
                EstimateFlags::INCL_DISAGREE
                    .union(EstimateFlags::INCL_LOST)
                    .union(EstimateFlags::INCL_SUSPECT),
            );
        if slope_inputs_bad {
            self.pitch_after_ticks = self
                .pitch_after_ticks
                .max(self.ticks + self.pitch_settle_ticks);
        }
        let settling = self.ticks <= self.pitch_after_ticks || self.mode == EstimatorMode::Raw;
        let RoadAndPitch {
            slope_rad: slope,
            pitch_rad: pitch,
            lifted,
            landed,
            ..
        } = self.road_and_pitch(&PitchInput {
            slope_rad: slope,
            position_m: x,
            yaw_rad: yaw,
            speed_mps: v,
            accel_enc_mps2: a_enc,
            tau_h_total_nm: tau_h_total,
            tau_total_nm: tau_h_total + s.tau_m_left_nm + s.tau_m_right_nm,
            inputs_trusted: !slope_inputs_bad,
            settling,
        });
        flags.set(EstimateFlags::CASTER_LIFT, lifted);
        flags.set(EstimateFlags::CASTER_LANDED, landed);

        Estimate {
            header: Header::new(Estimate::VERSION, s.header.tick, s.header.stamp_ns),
            slope_rad: slope,
            slope_raw_rad: y1,
            accel_mps2: accel,
            speed_mps: v,
            position_m: x,
            yaw_rad: yaw,
            yaw_rate_radps: yaw_rate,
            slope_check_rad: th2,
            slope_kf_rad: th_kf,
            pitch_rad: pitch,
            flags,
            _reserved: 0,
        }
    }

    /// The road and the frame's pitch told apart (`road_pitch`), with
    /// what could lift the front: the hands alone by the road as last told
    /// (the motors never do, by the anti-tip rule), the torque on the
    /// wheels lately and now, and the grade the rear wheels roll on.
    fn road_and_pitch(&mut self, i: &PitchInput) -> RoadAndPitch {
        // By the road as last told and this tick's speed: the hands
        // alone lift the front (the motors never do, by the anti-tip
        // rule).
        let road = self.road_pitch.road_rad().unwrap_or(i.slope_rad);
        if caster_load_n(
            &self.chair,
            self.chair.setup.com_ahead_of_axle_m,
            road,
            i.speed_mps,
            i.tau_h_total_nm,
        ) < 0.0
        {
            self.road_pitch.expect_lift(i.speed_mps);
        }
        // The torque on the wheels, the drives' with the rims': could
        // it have lifted the front lately, could it hold it up now at
        // the pitch seen, were the setup as far behind the measured
        // one as it may be?
        let (tau_total, v) = (i.tau_total_nm, i.speed_mps);
        self.recent_torque_nm[self.recent_next] = tau_total;
        self.recent_next = (self.recent_next + 1) % self.recent_torque_nm.len();
        let lately = self
            .recent_torque_nm
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let d = self.setup_low_m;
        let pitch_seen = (i.slope_rad - road).max(0.0);
        // Within the anti-tip margin of it counts (the chair's own
        // acceleration and the model's error; a torque not known is
        // one that could lift and hold it).
        let near = -self.lift_margin_nm;
        let torque = if tau_total.is_finite() && lately.is_finite() {
            LiftTorque {
                could_lift: lift_moment_nm(&self.chair, d, road, 0.0, v, lately) >= near,
                holds: lift_moment_nm(&self.chair, d, road, pitch_seen, v, tau_total) >= near,
            }
        } else {
            LiftTorque::ANY
        };
        // The grade the rear wheels roll on by eq. (2): rolling back
        // they meet a new grade before the frame does, so the road is
        // never above it (a lift at a ramp's foot, rolling back onto
        // the level, reads as a steeper ramp otherwise).
        // (Its rolling friction is weighed as on the level: the
        // slope is what is being told.)
        let rear = self
            .rear_grade
            .step(
                &self.chair,
                tau_total,
                v,
                i.accel_enc_mps2,
                1.0,
                i.inputs_trusted && !i.settling,
            )
            .filter(|_| v < -REAR_GRADE_BACK_MPS)
            .map(f64::asin);
        self.road_pitch.step(
            i.slope_rad,
            i.position_m,
            i.yaw_rad,
            i.settling,
            torque,
            rear,
        )
    }

    /// The wheels' counters this sample: used when present and plausible.
    /// Encoders back after more than one period without them restart the
    /// filters: where the chair went meanwhile is no motion to filter.
    fn odometry_step(
        &mut self,
        s: &SensorSample,
        periods: u64,
        flags: &mut EstimateFlags,
    ) -> Wheels {
        let raw = [s.encoder_left_counts, s.encoder_right_counts];
        let encoders = SensorStatus::ENCODER_LEFT | SensorStatus::ENCODER_RIGHT;
        let gap_periods = self.odometry.elapse(periods);
        let counts = if !s.status.contains(encoders) {
            None
        } else if self.odometry.plausible(raw, self.max_counts_per_tick) {
            Some(self.odometry.update(raw))
        } else {
            // A jump no wheel can make (a corrupted frame): not used, flagged.
            flags.insert(EstimateFlags::IMPLAUSIBLE);
            None
        };
        if counts.is_some() && gap_periods > 2 && self.ticks > 0 {
            self.ticks = 0;
        }
        // Without a usable reading, the motion filters predict (the chair
        // rolls on), and the slope filters see the predicted position.
        let (position, heading) = match counts {
            Some(c) => {
                let wheel = c.map(|c| c as f64 * self.metres_per_count);
                (
                    0.5 * (wheel[0] + wheel[1]),
                    (wheel[1] - wheel[0]) / self.track_width_m,
                )
            }
            None => (self.forward.position(), self.yaw.position()),
        };
        Wheels {
            counts,
            position,
            heading,
            gap_periods,
        }
    }

    /// Power-on: every filter as if at rest. After a gap the chair may be
    /// rolling: at the gap's mean speed, as far as the encoders tell.
    fn restart_filters(&mut self, [y1, y2]: [f64; 2], w: &Wheels, power_on: bool) {
        let (position, heading) = (w.position, w.heading);
        if !power_on {
            let (speed, yaw_rate) = match (w.counts, self.last_pose) {
                (Some(_), Some((x0, h0))) => {
                    let dt = w.gap_periods.max(1) as f64 * self.t_s;
                    ((position - x0) / dt, (heading - h0) / dt)
                }
                _ => (0.0, 0.0),
            };
            // As of one period ago: this tick's step predicts to now.
            let t = self.t_s;
            self.forward.restart(position - speed * t, speed);
            self.yaw.restart(heading - yaw_rate * t, yaw_rate);
            self.comp[0].settle_rolling(y1, position, speed * t);
            self.comp[1].settle_rolling(y2, position, speed * t);
        } else {
            self.forward.reset(position);
            self.yaw.reset(heading);
            self.comp[0].settle(y1, position);
            self.comp[1].settle(y2, position);
        }
        self.kalman.reset(position, y1);
        self.wheel_scale.restart();
        self.road_pitch.restart();
        self.pitch_after_ticks =
            self.warmup_ticks + if power_on { 0 } else { self.pitch_settle_ticks };
        if let Some(ts) = &mut self.two_sensor {
            ts.settle(y1, y2, y1);
        }
    }

    /// The redundancy check, which needs two live sensors. While they
    /// disagree nobody knows which is right: the slope they last agreed on is
    /// held (degraded), and after `disagree_s` the estimator gives up (a fault).
    fn redundancy_check(
        &mut self,
        [th1, th2]: [f64; 2],
        [ok1, ok2]: [bool; 2],
        slope: f64,
        flags: &mut EstimateFlags,
    ) -> f64 {
        let disagree = ok1 && ok2 && (th1 - th2).abs() > self.disagree_rad;
        if disagree {
            self.disagree_count = self.disagree_count.saturating_add(1);
        } else if ok1 && ok2 {
            self.disagree_count = 0;
        }
        flags.set(
            EstimateFlags::INCL_DISAGREE,
            self.disagree_count > self.disagree_ticks,
        );
        if disagree {
            flags.insert(EstimateFlags::INCL_SUSPECT);
            self.agreed_slope
        } else {
            self.agreed_slope = slope;
            slope
        }
    }
}

/// It bounds the road rolling back faster than this only: a descent, or a
/// rollback under way (slower, a hold's stop and start make eq. (2)'s
/// acceleration the brake's and the motors' steps). Forwards the casters
/// meet a grade first and the frame leads the rear wheels.
const REAR_GRADE_BACK_MPS: f64 = 0.3;

/// This sample's wheel odometry.
struct Wheels {
    /// The accepted counters, or none (missing or implausible).
    counts: Option<[i64; 2]>,
    /// Measured, or predicted when there is no reading.
    position: f64,
    heading: f64,
    /// Periods since the previous accepted reading.
    gap_periods: u64,
}

#[cfg(test)]
mod tests;
