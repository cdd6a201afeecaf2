//! What a run records of each tick, and the hash of its command stream: the
//! one format `chair sim`, the process set and the evaluation share.

use msgs::{ControllerTelemetry, Estimate, MotorCommand, PlantTruth, SensorSample};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Every signal of one tick, flat, for `ticks.csv` (angles in degrees for reading).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    pub tick: u64,
    pub t_s: f64,
    // Truth.
    pub x_m: f64,
    pub v_mps: f64,
    pub a_mps2: f64,
    pub slope_deg: f64,
    /// The frame's pitch off the road (front up), the casters' load, and
    /// what they would carry without the motors' torque (NaN: not known).
    pub pitch_deg: f64,
    pub caster_load_n: f64,
    pub caster_load_without_motors_n: f64,
    pub yaw_deg: f64,
    pub world_x_m: f64,
    pub world_y_m: f64,
    pub tau_h_left_nm: f64,
    pub tau_h_right_nm: f64,
    pub hands_on: u8,
    // Sensors.
    pub meas_tau_h_left_nm: f64,
    pub meas_tau_h_right_nm: f64,
    pub encoder_left_counts: i32,
    pub encoder_right_counts: i32,
    pub incl1_deg: f64,
    pub incl2_deg: f64,
    // Estimate.
    pub slope_est_deg: f64,
    pub slope_raw_deg: f64,
    pub slope_check_deg: f64,
    pub slope_kf_deg: f64,
    pub pitch_est_deg: f64,
    pub accel_est_mps2: f64,
    pub speed_est_mps: f64,
    pub position_est_m: f64,
    pub yaw_est_deg: f64,
    pub estimate_flags: u32,
    // Controller.
    pub x_d_m: f64,
    pub xd_dot_mps: f64,
    pub xd_ddot_mps2: f64,
    pub e_m: f64,
    pub e_dot_mps: f64,
    pub s_mps: f64,
    pub m_hat_kg: f64,
    pub k_hat_nspm: f64,
    pub mu_m_hat_kg: f64,
    /// Parameters identified so far (bits: 1 M, 2 K, 4 mu M; 0 under the gradient law).
    pub identified: u8,
    pub tau_total_nm: f64,
    pub yaw_d_deg: f64,
    pub safety_reasons: u32,
    /// The anti-tip rule: predicted caster load over its margin, torque given up.
    pub tip_margin_n: f64,
    pub tip_given_up_nm: f64,
    pub tip_com_ahead_m: f64,
    // Command (what the controller sent) and what the motors applied.
    pub cmd_tau_m_left_nm: f64,
    pub cmd_tau_m_right_nm: f64,
    pub cmd_brake: u8,
    pub safety_state: u8,
    pub mode: u8,
    // What the motor driver applied (truth) over the period before this tick.
    pub applied_tau_m_left_nm: f64,
    pub applied_tau_m_right_nm: f64,
    pub applied_brake: u8,
    /// Parts of the tick that were never published (a fault): see [`Missing`].
    pub missing: u8,
}

/// Bits of [`TickRecord::missing`].
pub struct Missing;
impl Missing {
    pub const SENSORS: u8 = 1;
    pub const ESTIMATE: u8 = 2;
    pub const COMMAND: u8 = 4;
    pub const CONTROL: u8 = 8;
}

impl TickRecord {
    pub fn new(
        t_s: f64,
        truth: &PlantTruth,
        s: &SensorSample,
        e: &Estimate,
        c: &MotorCommand,
        tel: &ControllerTelemetry,
    ) -> Self {
        Self::partial(t_s, truth, Some(s), Some(e), Some(c), Some(tel))
    }

    /// A tick of a faulty run: what was not published reads as NaN (numbers)
    /// or 0 (counters, flags) and is marked in `missing`.
    pub fn partial(
        t_s: f64,
        truth: &PlantTruth,
        s: Option<&SensorSample>,
        e: Option<&Estimate>,
        c: Option<&MotorCommand>,
        tel: Option<&ControllerTelemetry>,
    ) -> Self {
        let bit = |absent: bool, b: u8| if absent { b } else { 0 };
        let missing = bit(s.is_none(), Missing::SENSORS)
            | bit(e.is_none(), Missing::ESTIMATE)
            | bit(c.is_none(), Missing::COMMAND)
            | bit(tel.is_none(), Missing::CONTROL);
        let nan_sample = SensorSample {
            tau_h_left_nm: f64::NAN,
            tau_h_right_nm: f64::NAN,
            incl1_rad: f64::NAN,
            incl2_rad: f64::NAN,
            ..SensorSample::default()
        };
        let nan_estimate = Estimate {
            slope_rad: f64::NAN,
            slope_raw_rad: f64::NAN,
            accel_mps2: f64::NAN,
            speed_mps: f64::NAN,
            position_m: f64::NAN,
            yaw_rad: f64::NAN,
            yaw_rate_radps: f64::NAN,
            slope_check_rad: f64::NAN,
            slope_kf_rad: f64::NAN,
            pitch_rad: f64::NAN,
            ..Estimate::default()
        };
        let nan_command = MotorCommand {
            tau_m_left_nm: f64::NAN,
            tau_m_right_nm: f64::NAN,
            safety: u8::MAX,
            mode: u8::MAX,
            ..MotorCommand::default()
        };
        let nan_control = ControllerTelemetry {
            x_d_m: f64::NAN,
            xd_dot_mps: f64::NAN,
            xd_ddot_mps2: f64::NAN,
            e_m: f64::NAN,
            e_dot_mps: f64::NAN,
            s_mps: f64::NAN,
            phi_hat: [f64::NAN; 3],
            tau_total_nm: f64::NAN,
            yaw_d_rad: f64::NAN,
            yaw_rate_d_radps: f64::NAN,
            tip_margin_n: f64::NAN,
            tip_given_up_nm: f64::NAN,
            tip_com_ahead_m: f64::NAN,
            ..ControllerTelemetry::default()
        };
        let s = s.unwrap_or(&nan_sample);
        let e = e.unwrap_or(&nan_estimate);
        let c = c.unwrap_or(&nan_command);
        let tel = tel.unwrap_or(&nan_control);
        let deg = f64::to_degrees;
        Self {
            tick: truth.header.tick,
            t_s,
            x_m: truth.x_m,
            v_mps: truth.v_mps,
            a_mps2: truth.a_mps2,
            slope_deg: deg(truth.slope_rad),
            pitch_deg: deg(truth.pitch_rad),
            caster_load_n: truth.caster_load_n,
            caster_load_without_motors_n: truth.caster_load_without_motors_n,
            yaw_deg: deg(truth.yaw_rad),
            world_x_m: truth.world_x_m,
            world_y_m: truth.world_y_m,
            tau_h_left_nm: truth.tau_h_left_nm,
            tau_h_right_nm: truth.tau_h_right_nm,
            hands_on: truth.hands_on,
            meas_tau_h_left_nm: s.tau_h_left_nm,
            meas_tau_h_right_nm: s.tau_h_right_nm,
            encoder_left_counts: s.encoder_left_counts,
            encoder_right_counts: s.encoder_right_counts,
            incl1_deg: deg(s.incl1_rad),
            incl2_deg: deg(s.incl2_rad),
            slope_est_deg: deg(e.slope_rad),
            slope_raw_deg: deg(e.slope_raw_rad),
            slope_check_deg: deg(e.slope_check_rad),
            slope_kf_deg: deg(e.slope_kf_rad),
            pitch_est_deg: deg(e.pitch_rad),
            accel_est_mps2: e.accel_mps2,
            speed_est_mps: e.speed_mps,
            position_est_m: e.position_m,
            yaw_est_deg: deg(e.yaw_rad),
            estimate_flags: e.flags.bits,
            x_d_m: tel.x_d_m,
            xd_dot_mps: tel.xd_dot_mps,
            xd_ddot_mps2: tel.xd_ddot_mps2,
            e_m: tel.e_m,
            e_dot_mps: tel.e_dot_mps,
            s_mps: tel.s_mps,
            m_hat_kg: tel.phi_hat[0],
            k_hat_nspm: tel.phi_hat[1],
            mu_m_hat_kg: tel.phi_hat[2],
            identified: tel.identified,
            tau_total_nm: tel.tau_total_nm,
            yaw_d_deg: deg(tel.yaw_d_rad),
            safety_reasons: tel.reasons.bits,
            tip_margin_n: tel.tip_margin_n,
            tip_given_up_nm: tel.tip_given_up_nm,
            tip_com_ahead_m: tel.tip_com_ahead_m,
            cmd_tau_m_left_nm: c.tau_m_left_nm,
            cmd_tau_m_right_nm: c.tau_m_right_nm,
            cmd_brake: c.brake,
            safety_state: c.safety,
            mode: c.mode,
            applied_tau_m_left_nm: truth.tau_m_left_nm,
            applied_tau_m_right_nm: truth.tau_m_right_nm,
            applied_brake: truth.brake,
            missing,
        }
    }
}

/// Hash of a command stream: every tick's command, field by field, little-endian.
#[derive(Clone, Default)]
pub struct CommandHasher(Sha256);

impl CommandHasher {
    pub fn add(&mut self, tick: u64, tau_m_nm: [f64; 2], brake: u8, mode: u8, safety: u8) {
        self.0.update(tick.to_le_bytes());
        self.0.update(tau_m_nm[0].to_le_bytes());
        self.0.update(tau_m_nm[1].to_le_bytes());
        self.0.update([brake, mode, safety]);
    }
    pub fn hex(self) -> String {
        self.0
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}
