//! The controller: a level-ground reference driven by the measured rim
//! torques; on the common (forward) mode the adaptive law of eqs. (7)-(8), or
//! a baseline (torque-proportional assist, no assist); on the difference of the
//! wheels its own level-ground yaw reference, so the assist never fights the
//! user's steering; and the safety layer around all of it. On a degraded
//! input the adaptive mode assists in proportion to the rim torque instead.

mod adaptive;
mod identifier;
mod pairing;
mod reference;
mod safety;

pub use adaptive::{AdaptiveController, AdaptiveOutput};
pub use identifier::{IDENTIFIED_K, IDENTIFIED_M, IDENTIFIED_MU_M, Identifier, PeriodInput};
pub use pairing::{EstimateSource, Paired, Pairing, step_paired};
pub use reference::{Desired, LevelGroundReference};
pub use safety::{SafetyInput, SafetyLayer, SafetyOutput, fallback_brake, stop_keep_n};

use crate::params::{AdaptationLaw, ControlModeParam, OnboardParams};
use msgs::{
    ControlMode, ControllerTelemetry, Estimate, EstimateFlags, Header, Message, MotorCommand,
    SafetyReason, SafetyState, SensorSample, SensorStatus,
};

/// How far the reference may run ahead of (or behind) the chair before it
/// follows it: a push's withheld assist is under 0.1 m (`uphill-effort`,
/// an active setup the anti-tip rule cuts at every push's peak, leads by
/// 8 cm at most); a lead of metres is a wound-up law.
const REFERENCE_LEAD_MAX_M: f64 = 0.5;

pub struct Controller {
    mode: ControlModeParam,
    t_s: f64,
    wheel_radius_m: f64,
    track_width_m: f64,
    /// Nominal yaw model of the chair (geometry, known).
    yaw_inertia_kgm2: f64,
    yaw_damping_nms: f64,
    yaw_k_p: f64,
    yaw_k_d: f64,
    proportional_gain: f64,
    hands_off_nm: f64,
    still_speed_mps: f64,
    reference: LevelGroundReference,
    law: AdaptationLaw,
    adaptive: AdaptiveController,
    identifier: Identifier,
    /// The motor torque (both wheels) commanded last tick, and whether it
    /// drove the chair as eq. (2) says (brake open, the law's own command).
    last_drive: Option<(f64, bool)>,
    safety: SafetyLayer,
    /// Tick of the last step (`None` before the first).
    last_tick: Option<u64>,
    /// The last command was not what the control law asked (torque limit or
    /// speed governor): its tracking error says nothing about phi_hat.
    last_limited: bool,
    max_gap_ticks: u64,
    /// What went to the motors last tick: held through an estimate held
    /// over (`step_with_estimate_age`).
    last_command_nm: [f64; 2],
}

impl Controller {
    pub fn new(cfg: OnboardParams<'_>) -> Self {
        let c = &cfg.control;
        let ch = &cfg.chair;
        Self {
            mode: c.mode,
            t_s: cfg.period_s(),
            wheel_radius_m: ch.wheel_radius_m,
            track_width_m: ch.track_width_m,
            yaw_inertia_kgm2: ch.yaw_inertia_kgm2,
            yaw_damping_nms: ch.yaw_damping_nms,
            yaw_k_p: c.yaw.k_p,
            yaw_k_d: c.yaw.k_d,
            proportional_gain: c.proportional_gain,
            hands_off_nm: cfg.safety.hands_off_nm,
            still_speed_mps: cfg.safety.still_speed_mps,
            reference: LevelGroundReference::new(
                &c.reference.dynamics(ch.mass_kg),
                ch.wheel_radius_m,
                ch.track_width_m,
                ch.gravity_mps2,
                cfg.safety.speed_soft_mps,
            ),
            law: c.law,
            adaptive: AdaptiveController::new(c, ch.wheel_radius_m, ch.gravity_mps2),
            identifier: Identifier::new(
                &c.identifier,
                c.phi_hat_0,
                c.phi_min,
                c.phi_max,
                ch.wheel_radius_m,
                ch.gravity_mps2,
                cfg.period_s(),
            ),
            last_drive: None,
            safety: SafetyLayer::new(cfg.safety, ch, cfg.period_s()),
            last_tick: None,
            last_limited: false,
            max_gap_ticks: u64::from(cfg.safety.estimate_max_age_ticks).max(1),
            last_command_nm: [0.0; 2],
        }
    }

    pub fn mode(&self) -> ControlModeParam {
        self.mode
    }

    pub fn phi_hat(&self) -> [f64; 3] {
        self.adaptive.phi_hat()
    }

    pub fn safe_state_entries(&self) -> u32 {
        self.safety.safe_state_entries()
    }

    /// After a restart: carry on from the parameter estimates the previous
    /// controller last published (projected onto their bounds).
    pub fn resume(&mut self, phi_hat: [f64; 3]) {
        self.adaptive.set_phi_hat(phi_hat);
        self.identifier.set_phi_hat(phi_hat);
    }

    /// The identifier's view of the excitation so far (its covariance).
    pub fn identifier(&self) -> &Identifier {
        &self.identifier
    }

    /// One cycle: this tick's sensors and estimate in, this tick's command out.
    pub fn step(
        &mut self,
        s: &SensorSample,
        est: &Estimate,
    ) -> (MotorCommand, ControllerTelemetry) {
        self.step_with_estimate_age(s, est, 0)
    }

    /// One cycle with an estimate `estimate_age_ticks` older than the sensors
    /// (0: of the same tick); beyond the safety bound it is not used at all.
    /// Its stages, in order: the reference readied, stepped by the hands,
    /// the control law's request, the safety layer, what the next tick needs
    /// kept, the reference brought back to the chair, the messages.
    pub fn step_with_estimate_age(
        &mut self,
        s: &SensorSample,
        est: &Estimate,
        estimate_age_ticks: u64,
    ) -> (MotorCommand, ControllerTelemetry) {
        let tau_h = [s.tau_h_left_nm, s.tau_h_right_nm];
        let previous_tick = self.ready_the_reference(s.header.tick, est, tau_h);
        // Adapt only while the motors give what the law asks: a tracking
        // error imposed by saturation or the governor would wind phi_hat up
        // (25 degrees down with the motors at their limit: M_hat 86 -> 206 kg
        // in 0.8 s).
        let engaged = matches!(
            self.safety.state(),
            SafetyState::Assist | SafetyState::Limited
        ) && !self.last_limited;
        let d = self.reference.step(
            if tau_h.iter().all(|t| t.is_finite()) {
                tau_h
            } else {
                [0.0; 2]
            },
            self.t_s,
        );
        // On a degraded input (an estimate held over, warming up after a restart,
        // one inclinometer lost) the slope is not trusted: the assist falls back
        // to the rim torque alone, which never opposes the user's push.
        let degraded = est.flags.intersects(EstimateFlags::DEGRADING) || estimate_age_ticks > 0;
        let (request, out) = self.request(
            s,
            est,
            &d,
            previous_tick,
            estimate_age_ticks,
            degraded,
            engaged,
        );
        let safe = self
            .safety
            .step(&safety_input(s, est, request, estimate_age_ticks));
        self.keep(&safe, degraded);
        self.follow_the_chair(&safe, &d, est);
        self.messages(s, &d, &out, &safe, estimate_age_ticks)
    }

    /// At the start, and after an outage of io (ticks skipped), the
    /// reference restarts from the chair instead of chasing where it would
    /// have gone meanwhile; with the hands off it rests where the chair
    /// stops. The tick before this one, if any.
    fn ready_the_reference(&mut self, tick: u64, est: &Estimate, tau_h: [f64; 2]) -> Option<u64> {
        let resumed = self
            .last_tick
            .is_none_or(|last| tick.saturating_sub(last) > self.max_gap_ticks);
        // Out of a safe stop the chair may be coasting: the reference starts
        // from this tick's estimate (the one the safety layer now judges),
        // never from one it rejected.
        let after_safe_stop = self.safety.state() == SafetyState::SafeStop;
        if (resumed || after_safe_stop) && est.speed_mps.is_finite() {
            self.reference.resync(
                est.position_m,
                est.speed_mps,
                est.yaw_rad,
                est.yaw_rate_radps,
            );
        }
        let previous_tick = self.last_tick.replace(tick);
        if (tau_h[0] + tau_h[1]).abs() < self.hands_off_nm {
            self.reference.rest_where_the_chair_stops(
                est.position_m,
                est.speed_mps.abs() < self.still_speed_mps,
            );
        }
        previous_tick
    }

    /// What the mode's law asks of the motors, [left, right], and the
    /// adaptive law's view (default outside it).
    #[allow(clippy::too_many_arguments)]
    fn request(
        &mut self,
        s: &SensorSample,
        est: &Estimate,
        d: &Desired,
        previous_tick: Option<u64>,
        estimate_age_ticks: u64,
        degraded: bool,
        engaged: bool,
    ) -> ([f64; 2], AdaptiveOutput) {
        let tau_h = [s.tau_h_left_nm, s.tau_h_right_nm];
        // An estimate held over (a tick or three late, trusted otherwise):
        // the law's last command holds, as over any missed sample. The rim
        // torque alone gives nothing to a chair the motors hold on a slope
        // with the hands off: three ticks of it on 10 degrees let the chair
        // roll back at 4.7 cm/s, and the safe stop's brake jolted its front
        // up 0.8 degrees.
        let held_over = estimate_age_ticks > 0 && !est.flags.intersects(EstimateFlags::DEGRADING);
        let none = AdaptiveOutput::default();
        match self.mode {
            ControlModeParam::None => ([0.0; 2], none),
            ControlModeParam::Proportional => (tau_h.map(|t| self.proportional_gain * t), none),
            ControlModeParam::Adaptive if held_over => (self.last_command_nm, none),
            ControlModeParam::Adaptive if degraded => (
                tau_h.map(|t| {
                    if t.is_finite() {
                        self.proportional_gain * t
                    } else {
                        0.0
                    }
                }),
                none,
            ),
            ControlModeParam::Adaptive => {
                self.identify(s, est, tau_h, previous_tick);
                let out = self.adaptive.step(
                    est.position_m,
                    est.speed_mps,
                    d.x_m,
                    d.v_mps,
                    d.a_mps2,
                    est.slope_rad,
                    self.t_s,
                    engaged && self.law != AdaptationLaw::LeastSquares,
                );
                (self.split_by_yaw(est, d, tau_h, out.tau_nm), out)
            }
        }
    }

    /// The adaptive law's total torque on the wheels as each motor's share:
    /// the common mode less the hands', and the differential that tracks,
    /// by PD, the yaw the level-ground chair would have.
    fn split_by_yaw(&self, est: &Estimate, d: &Desired, tau_h: [f64; 2], tau_nm: f64) -> [f64; 2] {
        let (r, w) = (self.wheel_radius_m, self.track_width_m);
        let tau_m_common = tau_nm - (tau_h[0] + tau_h[1]);
        let e_yaw = est.yaw_rad - d.yaw_rad;
        let e_yaw_rate = est.yaw_rate_radps - d.yaw_rate_radps;
        let tau_diff = 2.0 * r / w
            * (self.yaw_inertia_kgm2 * d.yaw_accel_radps2
                + self.yaw_damping_nms * d.yaw_rate_radps)
            - self.yaw_k_p * e_yaw
            - self.yaw_k_d * e_yaw_rate;
        let tau_m_diff = tau_diff - (tau_h[1] - tau_h[0]);
        [
            0.5 * (tau_m_common - tau_m_diff),
            0.5 * (tau_m_common + tau_m_diff),
        ]
    }

    /// What the next tick needs of this one's output.
    fn keep(&mut self, safe: &SafetyOutput, degraded: bool) {
        // What drives the chair over the coming period, for the identifier:
        // eq. (2) holds with the brake open, and the command is known exactly
        // whatever limited it (torque limit, governor) unless it stopped the law.
        let law_drives = matches!(safe.state, SafetyState::Assist | SafetyState::Limited)
            && !safe.brake
            && !degraded;
        self.last_drive = Some((safe.tau_m_nm[0] + safe.tau_m_nm[1], law_drives));
        // Zero with the brake closed (the safety layer never drives against it).
        self.last_command_nm = safe.tau_m_nm;
        self.last_limited = safe.reasons.intersects(
            SafetyReason::TORQUE_LIMIT
                | SafetyReason::SPEED_LIMIT
                | SafetyReason::DOWNHILL_LIMIT
                | SafetyReason::TIP_LIMIT,
        );
    }

    /// The reference brought back to the chair where it must not lead it.
    fn follow_the_chair(&mut self, safe: &SafetyOutput, d: &Desired, est: &Estimate) {
        // Held below the reference by the speed governor: the reference
        // follows the chair. Left to run ahead (a light reference chair
        // downhill at its cruise), it wound the tracking error up and the
        // chair kept the governed speed after the hands came off instead of
        // coasting to rest: a trial run ran 1.5 m past the reference's coast
        // on 4.4 degrees. Held back long (the anti-tip rule at the casters'
        // margin up an 8 degree ramp for 20 s), the reference ran 25 m
        // ahead, and where the ramp eased the motors drove the chair, hands
        // off, at their limit to 1.6 m/s to catch it up (steep trial run
        // 5892): beyond `REFERENCE_LEAD_MAX_M` it follows the chair. (Not at
        // every cut: the assist a push's peak was denied is the reference's
        // to deliver after it, or pushing uphill with an active setup costs
        // a quarter more effort.)
        let governed = safe.state == SafetyState::Limited
            && safe
                .reasons
                .intersects(SafetyReason::SPEED_LIMIT | SafetyReason::DOWNHILL_LIMIT)
            && d.v_mps > est.speed_mps;
        let wound_up = (d.x_m - est.position_m).abs() > REFERENCE_LEAD_MAX_M;
        match safe.state {
            SafetyState::Assist | SafetyState::Limited
                if (governed || wound_up) && est.speed_mps.is_finite() =>
            {
                self.reference.resync(
                    est.position_m,
                    est.speed_mps,
                    est.yaw_rad,
                    est.yaw_rate_radps,
                )
            }
            SafetyState::Assist | SafetyState::Limited => {}
            // Degraded: the reference follows the chair, so full assist resumes without a jolt.
            SafetyState::Degraded if est.speed_mps.is_finite() => self.reference.resync(
                est.position_m,
                est.speed_mps,
                est.yaw_rad,
                est.yaw_rate_radps,
            ),
            // Stopped: the reference restarts from where the chair is, and
            // from its speed when assist resumes (above).
            _ => self.reference.resync(est.position_m, 0.0, est.yaw_rad, 0.0),
        }
    }

    /// The tick's command and telemetry.
    fn messages(
        &self,
        s: &SensorSample,
        d: &Desired,
        out: &AdaptiveOutput,
        safe: &SafetyOutput,
        estimate_age_ticks: u64,
    ) -> (MotorCommand, ControllerTelemetry) {
        let header = Header::new(MotorCommand::VERSION, s.header.tick, s.header.stamp_ns);
        let mode: ControlMode = self.mode.to_msg();
        let cmd = MotorCommand {
            header,
            tau_m_left_nm: safe.tau_m_nm[0],
            tau_m_right_nm: safe.tau_m_nm[1],
            brake: u8::from(safe.brake),
            mode: mode as u8,
            safety: safe.state as u8,
            _reserved: [0; 5],
        };
        let telemetry = ControllerTelemetry {
            header: Header::new(
                ControllerTelemetry::VERSION,
                s.header.tick,
                s.header.stamp_ns,
            ),
            x_d_m: d.x_m,
            xd_dot_mps: d.v_mps,
            xd_ddot_mps2: d.a_mps2,
            e_m: out.e_m,
            e_dot_mps: out.e_dot_mps,
            s_mps: out.s_mps,
            phi_hat: self.adaptive.phi_hat(),
            tau_total_nm: out.tau_nm,
            yaw_d_rad: d.yaw_rad,
            yaw_rate_d_radps: d.yaw_rate_radps,
            reasons: safe.reasons,
            mode: mode as u8,
            safety: safe.state as u8,
            identified: if self.law == AdaptationLaw::Gradient {
                0
            } else {
                self.identifier.identified()
            },
            estimate_age_ticks: u8::try_from(estimate_age_ticks.min(254)).unwrap_or(254)
                | if estimate_age_ticks == u64::MAX {
                    255
                } else {
                    0
                },
            tip_margin_n: safe.tip.margin_n,
            tip_given_up_nm: safe.tip.given_up_nm,
            tip_com_ahead_m: safe.tip.com_ahead_m,
        };
        (cmd, telemetry)
    }

    /// The identifier learns from the period that ends now; under the
    /// least-squares and composite laws its estimates become phi_hat.
    fn identify(
        &mut self,
        s: &SensorSample,
        est: &Estimate,
        tau_h: [f64; 2],
        previous_tick: Option<u64>,
    ) {
        if self.law == AdaptationLaw::Gradient {
            return;
        }
        // The tick before this one drove the period that ends now (none after a gap).
        let previous = previous_tick
            .filter(|&t| s.header.tick == t + 1)
            .and(self.last_drive);
        let (tau_m_total_nm, usable) = previous.unwrap_or((f64::NAN, false));
        if self.law == AdaptationLaw::Composite {
            self.identifier.set_phi_hat(self.adaptive.phi_hat());
        }
        self.identifier.step(&PeriodInput {
            position_m: est.position_m,
            speed_mps: est.speed_mps,
            slope_rad: est.slope_rad,
            tau_h_total_nm: tau_h[0] + tau_h[1],
            tau_m_total_nm,
            usable: usable && !est.flags.intersects(EstimateFlags::DEGRADING),
        });
        self.adaptive.set_phi_hat(self.identifier.phi_hat());
    }
}

/// What the safety layer is given of this tick.
fn safety_input(
    s: &SensorSample,
    est: &Estimate,
    request: [f64; 2],
    estimate_age_ticks: u64,
) -> SafetyInput {
    SafetyInput {
        tau_m_request_nm: request,
        tau_h_nm: [s.tau_h_left_nm, s.tau_h_right_nm],
        speed_mps: est.speed_mps,
        position_m: est.position_m,
        slope_rad: est.slope_rad,
        yaw_rad: est.yaw_rad,
        flags: est.flags,
        rim_torque_present: s
            .status
            .contains(SensorStatus::TORQUE_LEFT | SensorStatus::TORQUE_RIGHT),
        encoders_present: s
            .status
            .contains(SensorStatus::ENCODER_LEFT | SensorStatus::ENCODER_RIGHT),
        actuators_ready: s.status.contains(SensorStatus::ACTUATORS),
        estimate_age_ticks,
        accel_mps2: est.accel_mps2,
        tau_m_applied_nm: s.tau_m_left_nm + s.tau_m_right_nm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::chair_config;

    /// Scenario with fake time: the adaptive law holds a hands-off chair at
    /// rest on 10 degrees (before the hill hold's wait is over); the
    /// estimator stalls. Through the estimates held over the motors keep the
    /// torque that held it (the rim torque alone gave nothing: it rolled
    /// back and the safe stop's brake jolted an active setup's front up),
    /// and when the estimate goes stale the brake closes on a chair at rest.
    #[test]
    fn a_chair_held_by_the_law_keeps_its_torque_through_a_held_over_estimate() {
        let cfg = chair_config();
        let max_age = u64::from(cfg.safety.estimate_max_age_ticks);
        let mut ctl = Controller::new(cfg.onboard());
        let sample = |tick: u64| SensorSample {
            header: Header::new(SensorSample::VERSION, tick, 0),
            status: SensorStatus::HEALTHY,
            ..Default::default()
        };
        let estimate = Estimate {
            header: Header::new(Estimate::VERSION, 0, 0),
            slope_rad: 10f64.to_radians(),
            ..Default::default()
        };
        let mut last = MotorCommand::default();
        for tick in 0..50 {
            let e = Estimate {
                header: Header::new(Estimate::VERSION, tick, 0),
                ..estimate
            };
            last = ctl.step(&sample(tick), &e).0;
        }
        assert_eq!(last.brake, 0);
        assert!(
            last.tau_m_left_nm > 10.0 && last.tau_m_right_nm > 10.0,
            "the law holds the chair: {last:?}"
        );
        for age in 1..=max_age {
            let (c, _) = ctl.step_with_estimate_age(&sample(49 + age), &estimate, age);
            assert_eq!(c.safety, SafetyState::Degraded as u8, "age {age}");
            assert_eq!(c.brake, 0, "age {age}");
            assert_eq!(
                (c.tau_m_left_nm, c.tau_m_right_nm),
                (last.tau_m_left_nm, last.tau_m_right_nm),
                "age {age}: the held command"
            );
        }
        let (c, _) = ctl.step_with_estimate_age(&sample(50 + max_age), &estimate, max_age + 1);
        assert_eq!(c.safety, SafetyState::SafeStop as u8);
        assert_eq!(c.brake, 1);
        assert_eq!((c.tau_m_left_nm, c.tau_m_right_nm), (0.0, 0.0));
    }
}
