//! The fixed-size samples every process of the chair exchanges.
//!
//! Each message is `#[repr(C)]`, `Copy`, carries a [`Header`] (message version,
//! cycle `tick`, monotonic `stamp_ns` of the acquisition of that cycle) and
//! derives iceoryx2's `ZeroCopySend` with an explicit, crate-path-free type name
//! so that publisher and subscriber agree whatever crate they were built in
//! (feature `iceoryx2`, which the transport layer `bus` turns on: the pure
//! algorithms that read these messages do not link iceoryx2).
//! Sizes are asserted at compile time: a change of layout is a change of the
//! message version.
//!
//! Units are SI and in the field names (`_nm` newton-metres, `_rad`, `_mps`,
//! `_mps2`, `_m`, `_counts`).

use bytemuck::{Pod, Zeroable};
#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

mod flags;
pub use flags::{EstimateFlags, SafetyReason, SensorStatus};

/// Common first field of every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Pod, Zeroable)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name("chair::Header"))]
pub struct Header {
    /// Cycle number, counted by the clock master from 0.
    pub tick: u64,
    /// Monotonic time (ns) at which the cycle's sensor data were acquired.
    pub stamp_ns: u64,
    /// Layout version of the message that carries this header.
    pub version: u16,
    pub _reserved: [u8; 6],
}

impl Header {
    pub const fn new(version: u16, tick: u64, stamp_ns: u64) -> Self {
        Self {
            tick,
            stamp_ns,
            version,
            _reserved: [0; 6],
        }
    }
}

/// A message type: its layout version, checked by receivers.
pub trait Message: Copy {
    const VERSION: u16;
    fn header(&self) -> &Header;
    /// True when the sample was written with the layout this build expects.
    fn has_current_version(&self) -> bool {
        self.header().version == Self::VERSION
    }
}

macro_rules! message {
    ($ty:ty, $version:expr, $size:expr) => {
        impl Message for $ty {
            const VERSION: u16 = $version;
            fn header(&self) -> &Header {
                &self.header
            }
        }
        const _: () = assert!(core::mem::size_of::<$ty>() == $size);
    };
}

/// Control law selected for the forward (common) mode.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControlMode {
    /// No motor torque: the chair is a manual wheelchair.
    None = 0,
    /// Motor torque proportional to push-rim torque, like commercial chairs.
    Proportional = 1,
    /// The paper's adaptive controller, eqs. (7)-(8), tracking a level-ground reference.
    #[default]
    Adaptive = 2,
}

impl ControlMode {
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::None),
            1 => Some(Self::Proportional),
            2 => Some(Self::Adaptive),
            _ => None,
        }
    }
    pub const fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Proportional => "proportional",
            Self::Adaptive => "adaptive",
        }
    }
}

/// State of the safety layer that wraps every control mode.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SafetyState {
    /// Normal assist.
    #[default]
    Assist = 0,
    /// Assist limited (speed governor or downhill limiting active).
    Limited = 1,
    /// Chair held on a slope by the parking brake (hill hold).
    Hold = 2,
    /// Safe state: zero drive torque; brake when slow or on a slope.
    SafeStop = 3,
    /// Assisting with reduced torque and frozen adaptation: an input is
    /// degraded (one inclinometer lost, an estimate held over, warming up).
    Degraded = 4,
}

impl SafetyState {
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Assist),
            1 => Some(Self::Limited),
            2 => Some(Self::Hold),
            3 => Some(Self::SafeStop),
            4 => Some(Self::Degraded),
            _ => None,
        }
    }
    pub const fn name(self) -> &'static str {
        match self {
            Self::Assist => "assist",
            Self::Limited => "limited",
            Self::Hold => "hold",
            Self::SafeStop => "safe-stop",
            Self::Degraded => "degraded",
        }
    }
}

/// One cycle's raw sensor readings, as decoded from the CAN frames of that cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::SensorSample")
)]
pub struct SensorSample {
    pub header: Header,
    /// Push-rim (human) torque, left wheel, forward positive.
    pub tau_h_left_nm: f64,
    pub tau_h_right_nm: f64,
    /// Inclinometer outputs (apparent pitch), nose-up positive.
    pub incl1_rad: f64,
    pub incl2_rad: f64,
    /// Wheel encoder counts (wrapping), forward positive.
    pub encoder_left_counts: i32,
    pub encoder_right_counts: i32,
    /// Which readings of this cycle arrived and were valid, and which
    /// actuators can act (version 2: before, the readings only).
    pub status: SensorStatus,
    pub _reserved: u32,
    /// The torque each drive applied over the last period (its torque
    /// actual, CiA 402 0x6077), forward positive (version 3): what the
    /// estimator judges a lift of the front by, with the rims' torque.
    pub tau_m_left_nm: f64,
    pub tau_m_right_nm: f64,
}
message!(SensorSample, 3, 88);

/// What the estimator knows of the chair's motion and the road.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::Estimate")
)]
pub struct Estimate {
    pub header: Header,
    /// Slope estimate theta_E of the configured mode (eq. (5)).
    pub slope_rad: f64,
    /// Uncompensated inclinometer 1 reading, for comparison.
    pub slope_raw_rad: f64,
    /// Forward acceleration estimate x''_E.
    pub accel_mps2: f64,
    pub speed_mps: f64,
    pub position_m: f64,
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
    /// Slope from the second inclinometer, compensated the same way (redundancy check).
    pub slope_check_rad: f64,
    /// Slope from the Kalman-filter baseline, for comparison.
    pub slope_kf_rad: f64,
    /// The frame's pitch off the road, as far as the estimator tells it
    /// from the slope (`CASTER_LIFT` when the front is up).
    pub pitch_rad: f64,
    pub flags: EstimateFlags,
    pub _reserved: u32,
}
message!(Estimate, 2, 112);

/// The controller's command to the motor driver.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::MotorCommand")
)]
pub struct MotorCommand {
    pub header: Header,
    pub tau_m_left_nm: f64,
    pub tau_m_right_nm: f64,
    /// 1: parking brake engaged.
    pub brake: u8,
    /// [`ControlMode`] as u8.
    pub mode: u8,
    /// [`SafetyState`] as u8.
    pub safety: u8,
    pub _reserved: [u8; 5],
}
message!(MotorCommand, 1, 48);

impl MotorCommand {
    pub fn brake_engaged(&self) -> bool {
        self.brake != 0
    }
}

/// The controller's internal signals, for telemetry and evaluation.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::ControllerTelemetry")
)]
pub struct ControllerTelemetry {
    pub header: Header,
    /// Level-ground reference: position, speed, acceleration.
    pub x_d_m: f64,
    pub xd_dot_mps: f64,
    pub xd_ddot_mps2: f64,
    /// Tracking error e = x - x_d and its rate.
    pub e_m: f64,
    pub e_dot_mps: f64,
    /// Sliding variable S = e' + lambda e.
    pub s_mps: f64,
    /// Parameter estimates phi_hat = [M (kg), K (N s/m), mu M (kg)].
    pub phi_hat: [f64; 3],
    /// Total forward torque tau of eq. (7), before the safety layer.
    pub tau_total_nm: f64,
    /// Yaw reference heading and rate (differential mode).
    pub yaw_d_rad: f64,
    pub yaw_rate_d_radps: f64,
    pub reasons: SafetyReason,
    pub mode: u8,
    pub safety: u8,
    /// The parameters identified so far: bit 0 M, bit 1 K, bit 2 mu M
    /// (`onboard::control::IDENTIFIED_*`); 0 under the gradient law.
    pub identified: u8,
    /// Age of the estimate this command used, in ticks: 0 its own tick's,
    /// 1-254 an older one reused, 255 none (a replay pairs the same way).
    pub estimate_age_ticks: u8,
    /// The front casters' load the anti-tip rule predicts with this command,
    /// over its margin (N; NaN with the rule off), and the common-mode motor
    /// torque it took off the law's (N m, >= 0).
    pub tip_margin_n: f64,
    pub tip_given_up_nm: f64,
    /// The centre of mass ahead of the rear axle the rule assumes (m):
    /// `chair.setup`'s, lower after a lift it did not predict.
    pub tip_com_ahead_m: f64,
}
message!(ControllerTelemetry, 3, 152);

/// Ground truth of the simulated chair (simulation only).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::PlantTruth")
)]
pub struct PlantTruth {
    pub header: Header,
    /// Distance travelled along the path, forward speed and acceleration.
    pub x_m: f64,
    pub v_mps: f64,
    pub a_mps2: f64,
    /// Pitch of the chair from the road under it.
    pub slope_rad: f64,
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
    /// Position in the world plane (road uphill along +X).
    pub world_x_m: f64,
    pub world_y_m: f64,
    /// True human torque on each push rim.
    pub tau_h_left_nm: f64,
    pub tau_h_right_nm: f64,
    /// Motor torque applied by the driver (after its own watchdog and limits).
    pub tau_m_left_nm: f64,
    pub tau_m_right_nm: f64,
    pub brake: u8,
    /// 1 while the simulated user's hands are on the rims.
    pub hands_on: u8,
    pub _reserved: [u8; 6],
    /// The frame's pitch off the road (front up) and the casters' load (0
    /// while lifted; NaN where nothing is known: a replay, the chair).
    pub pitch_rad: f64,
    pub caster_load_n: f64,
    /// What the casters would carry without the motors' torque, at this
    /// pitch (negative: the hands alone lift or keep up the front).
    pub caster_load_without_motors_n: f64,
}
message!(PlantTruth, 3, 152);

impl PlantTruth {
    /// Nothing known of the world: a drive on the chair, or devices that
    /// are not the lab's plant (NaN where a number would be read as true).
    pub fn unknown(tick: u64, stamp_ns: u64) -> Self {
        Self {
            header: Header::new(Self::VERSION, tick, stamp_ns),
            x_m: f64::NAN,
            v_mps: f64::NAN,
            a_mps2: f64::NAN,
            slope_rad: f64::NAN,
            pitch_rad: f64::NAN,
            caster_load_n: f64::NAN,
            caster_load_without_motors_n: f64::NAN,
            ..Self::default()
        }
    }
}

/// Liveness and counters of one service.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Pod, Zeroable)]
#[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name("chair::Health"))]
pub struct Health {
    pub header: Header,
    /// Monotonically increasing heartbeat counter.
    pub heartbeat: u64,
    /// Cycles in which an input was missing or stale.
    pub stale_inputs: u64,
    /// Cycles that finished after their deadline.
    pub deadline_misses: u64,
    /// Service identity (index in the service table).
    pub service: u8,
    /// 0 starting, 1 ready, 2 degraded, 3 stopping.
    pub state: u8,
    pub _reserved: [u8; 6],
}
message!(Health, 1, 56);

/// How one cycle kept time, published by io after the cycle's motor frames.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::CycleTiming")
)]
pub struct CycleTiming {
    pub header: Header,
    /// From SYNC sent to the motor frames sent.
    pub latency_us: f64,
    /// 1 when the cycle overran its deadline (real time only).
    pub deadline_missed: u8,
    /// 1 when no command came in time and the safe frames were sent.
    pub command_missing: u8,
    pub _reserved: [u8; 6],
}
message!(CycleTiming, 1, 40);

/// A classic CAN 2.0 frame (11-bit or 29-bit identifier, up to 8 data bytes),
/// as carried by the simulated bus.
/// A change of the safety state, with its reasons (the `mode` topic):
/// published by the controller when the state changes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::ModeChange")
)]
pub struct ModeChange {
    pub header: Header,
    pub reasons: SafetyReason,
    /// Estimate flags of the tick, for the record of why.
    pub estimate_flags: EstimateFlags,
    /// [`SafetyState`] before and after.
    pub from: u8,
    pub to: u8,
    pub mode: u8,
    pub _reserved: [u8; 5],
}
message!(ModeChange, 1, 40);

/// A fault to inject into a running set (`chair fault`), only heard when
/// fault injection is enabled in the configuration. Target and kind are the
/// indices of `sim::faults::FaultTarget::ALL` and `FaultKind::ALL`; the
/// process faults' codes, which a supervisor reads without the simulated
/// world, are [`FaultRequest::KILL`], [`FaultRequest::STALL`] and
/// [`FaultRequest::SERVICES`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::FaultRequest")
)]
pub struct FaultRequest {
    pub header: Header,
    pub duration_s: f64,
    pub magnitude: f64,
    pub target: u8,
    pub kind: u8,
    pub _reserved: [u8; 6],
}
message!(FaultRequest, 1, 48);

impl FaultRequest {
    /// `kind`: SIGKILL of the target service.
    pub const KILL: u8 = 0;
    /// `kind`: SIGSTOP of the target service for `duration_s`, then SIGCONT.
    pub const STALL: u8 = 1;
    /// `target`: the services, by their code (the first targets).
    pub const SERVICES: [ServiceId; 5] = [
        ServiceId::Io,
        ServiceId::Estimator,
        ServiceId::Controller,
        ServiceId::Logger,
        ServiceId::Viewer,
    ];
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("chair::CanFrame")
)]
pub struct CanFrame {
    pub id: u32,
    /// Data length code: number of valid bytes in `data` (0..=8).
    pub dlc: u8,
    pub _reserved: [u8; 3],
    pub data: [u8; 8],
}
const _: () = assert!(core::mem::size_of::<CanFrame>() == 16);

impl CanFrame {
    pub fn new(id: u32, payload: &[u8]) -> Self {
        let mut data = [0u8; 8];
        let n = payload.len().min(8);
        data[..n].copy_from_slice(&payload[..n]);
        Self {
            id,
            dlc: n as u8,
            _reserved: [0; 3],
            data,
        }
    }
    /// The valid data bytes (empty for a DLC above 8).
    pub fn payload(&self) -> &[u8] {
        self.data.get(..usize::from(self.dlc)).unwrap_or(&[])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(feature = "iceoryx2")]
    #[test]
    fn type_names_do_not_depend_on_the_crate_path() {
        use iceoryx2::prelude::ZeroCopySend;
        assert_eq!(unsafe { SensorSample::type_name() }, "chair::SensorSample");
        assert_eq!(unsafe { Estimate::type_name() }, "chair::Estimate");
        assert_eq!(unsafe { MotorCommand::type_name() }, "chair::MotorCommand");
        assert_eq!(
            unsafe { ControllerTelemetry::type_name() },
            "chair::ControllerTelemetry"
        );
        assert_eq!(unsafe { PlantTruth::type_name() }, "chair::PlantTruth");
        assert_eq!(unsafe { Health::type_name() }, "chair::Health");
    }

    #[test]
    fn enums_round_trip_through_u8_and_reject_unknown_values() {
        for m in [
            ControlMode::None,
            ControlMode::Proportional,
            ControlMode::Adaptive,
        ] {
            assert_eq!(ControlMode::from_u8(m as u8), Some(m));
        }
        assert_eq!(ControlMode::from_u8(3), None);
        for s in [
            SafetyState::Assist,
            SafetyState::Limited,
            SafetyState::Hold,
            SafetyState::SafeStop,
            SafetyState::Degraded,
        ] {
            assert_eq!(SafetyState::from_u8(s as u8), Some(s));
        }
        assert_eq!(SafetyState::from_u8(200), None);
    }

    #[test]
    fn version_is_checked_from_the_header() {
        let mut s = SensorSample {
            header: Header::new(SensorSample::VERSION, 7, 70),
            ..Default::default()
        };
        assert!(s.has_current_version());
        s.header.version = 99;
        assert!(!s.has_current_version());
    }
}

/// Which process a health sample is from.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ServiceId {
    Io = 0,
    Estimator = 1,
    Controller = 2,
    Plant = 3,
    Logger = 4,
    Viewer = 5,
    Chair = 6,
}

impl ServiceId {
    pub const ALL: [Self; 7] = [
        Self::Io,
        Self::Estimator,
        Self::Controller,
        Self::Plant,
        Self::Logger,
        Self::Viewer,
        Self::Chair,
    ];

    /// The service of a name (`"io"`, ...).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The service of a `Health::service` value.
    pub fn from_u8(id: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u8 == id)
    }

    pub const fn name(self) -> &'static str {
        match self {
            Self::Io => "io",
            Self::Estimator => "estimator",
            Self::Controller => "controller",
            Self::Plant => "plant",
            Self::Logger => "logger",
            Self::Viewer => "viewer",
            Self::Chair => "chair",
        }
    }
}
