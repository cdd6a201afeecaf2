//! Faults a scenario can schedule (`[[faults]]`) or `chair fault` can inject
//! into a running set, and the devices' side of them: what a faulty sensor or
//! CAN node does to the frames the simulated chair sends. Process faults
//! (kill, stall) are carried out by the supervisor in `chair`; everything else
//! by the simulated devices, on simulated time, so it is deterministic.

mod device;

pub use device::DeviceFaults;

use crate::sensors::SensorReading;
use serde::{Deserialize, Serialize};

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// SIGKILL of a service (restarted by its policy).
    Kill,
    /// SIGSTOP for `duration_s`, then SIGCONT.
    Stall,
    /// The target's CAN frames are not sent.
    CanDrop,
    /// One bit of each of the target's frames is flipped (payload or length).
    CanCorrupt,
    /// The target's frames go out one cycle late.
    CanDelay,
    /// The target floods the bus with `magnitude` junk frames per cycle.
    CanBabble,
    /// The sensor keeps sending the value it had when the fault began.
    SensorStuck,
    /// `magnitude` (degrees or N m) is added to the sensor's reading.
    SensorBias,
    /// Gaussian noise of standard deviation `magnitude` is added.
    NoiseBurst,
    /// A push-rim torque sensor stuck at `magnitude` N m (or, if zero, its value at the start).
    TorqueStuck,
    /// The inclinometer's frames stop (a cut cable).
    InclDisconnect,
    /// A CANopen device falls silent, heartbeat and all, and takes no
    /// frame (its cable cut); it comes back operational. A silent drive
    /// gives no torque (its RPDO timeout), a silent brake holds.
    NodeSilent,
    /// A CANopen device restarts (a power glitch): its dictionary back to
    /// its description's values, pre-operational, a drive switch on
    /// disabled; io boots it again alone.
    NodeReset,
    /// A drive goes to Fault with the emergency 0x2310 (continuous
    /// over-current); while the cause lasts a fault reset does not take.
    DriveOvercurrent,
    /// As `drive-overcurrent`, with 0x4310 (excess temperature).
    DriveOvertemp,
    /// io's CAN controller goes bus-off (its error frame) for `duration_s`,
    /// then restarts: nothing it sends arrives, nothing reaches it.
    BusOff,
}

impl FaultKind {
    pub const ALL: [Self; 16] = [
        Self::Kill,
        Self::Stall,
        Self::CanDrop,
        Self::CanCorrupt,
        Self::CanDelay,
        Self::CanBabble,
        Self::SensorStuck,
        Self::SensorBias,
        Self::NoiseBurst,
        Self::TorqueStuck,
        Self::InclDisconnect,
        Self::NodeSilent,
        Self::DriveOvercurrent,
        Self::DriveOvertemp,
        Self::NodeReset,
        Self::BusOff,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Kill => "kill",
            Self::Stall => "stall",
            Self::CanDrop => "can-drop",
            Self::CanCorrupt => "can-corrupt",
            Self::CanDelay => "can-delay",
            Self::CanBabble => "can-babble",
            Self::SensorStuck => "sensor-stuck",
            Self::SensorBias => "sensor-bias",
            Self::NoiseBurst => "noise-burst",
            Self::TorqueStuck => "torque-stuck",
            Self::InclDisconnect => "incl-disconnect",
            Self::NodeSilent => "node-silent",
            Self::NodeReset => "node-reset",
            Self::BusOff => "bus-off",
            Self::DriveOvercurrent => "drive-overcurrent",
            Self::DriveOvertemp => "drive-overtemp",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// Carried out by the supervisor on a process, not by a device.
    pub fn is_process_fault(self) -> bool {
        matches!(self, Self::Kill | Self::Stall)
    }

    /// The targets this kind applies to.
    pub fn targets(self) -> &'static [FaultTarget] {
        use FaultTarget::*;
        match self {
            // The plant is the simulated world, not a part of the chair: killing
            // it would stop physics rather than test the chair.
            Self::Kill | Self::Stall => &[Io, Estimator, Controller, Logger, Viewer],
            Self::CanDrop | Self::CanCorrupt | Self::CanDelay => &[
                TorqueLeft,
                TorqueRight,
                EncoderLeft,
                EncoderRight,
                Incl1,
                Incl2,
            ],
            Self::CanBabble | Self::BusOff => &[Bus],
            Self::SensorStuck | Self::SensorBias | Self::NoiseBurst => {
                &[TorqueLeft, TorqueRight, Incl1, Incl2]
            }
            Self::TorqueStuck => &[TorqueLeft, TorqueRight],
            Self::InclDisconnect => &[Incl1, Incl2],
            Self::NodeSilent | Self::NodeReset => &[
                TorqueLeft,
                TorqueRight,
                DriveLeft,
                DriveRight,
                Incl1,
                Incl2,
                Brake,
            ],
            Self::DriveOvercurrent | Self::DriveOvertemp => &[DriveLeft, DriveRight],
        }
    }

    /// The emergency code a drive fault of this kind sends.
    pub fn emergency_code(self) -> Option<u16> {
        match self {
            Self::DriveOvercurrent => Some(0x2310),
            Self::DriveOvertemp => Some(0x4310),
            _ => None,
        }
    }

    /// Whether `duration_s` means something for this kind (a kill is instantaneous).
    pub fn has_duration(self) -> bool {
        !matches!(self, Self::Kill | Self::NodeReset)
    }
}

/// Where it goes wrong: a service, a sensor (its readings and its CAN
/// frames), a CANopen device (a drive, the brake; a sensor's device is the
/// sensor's target: a drive's encoder is its status PDO) or the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultTarget {
    Io,
    Estimator,
    Controller,
    Logger,
    Viewer,
    TorqueLeft,
    TorqueRight,
    EncoderLeft,
    EncoderRight,
    Incl1,
    Incl2,
    Bus,
    DriveLeft,
    DriveRight,
    Brake,
}

impl FaultTarget {
    pub const ALL: [Self; 15] = [
        Self::Io,
        Self::Estimator,
        Self::Controller,
        Self::Logger,
        Self::Viewer,
        Self::TorqueLeft,
        Self::TorqueRight,
        Self::EncoderLeft,
        Self::EncoderRight,
        Self::Incl1,
        Self::Incl2,
        Self::Bus,
        Self::DriveLeft,
        Self::DriveRight,
        Self::Brake,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Io => "io",
            Self::Estimator => "estimator",
            Self::Controller => "controller",
            Self::Logger => "logger",
            Self::Viewer => "viewer",
            Self::TorqueLeft => "torque-left",
            Self::TorqueRight => "torque-right",
            Self::EncoderLeft => "encoder-left",
            Self::EncoderRight => "encoder-right",
            Self::Incl1 => "incl1",
            Self::Incl2 => "incl2",
            Self::Bus => "bus",
            Self::DriveLeft => "drive-left",
            Self::DriveRight => "drive-right",
            Self::Brake => "brake",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }

    /// The process this target is, if it is one.
    pub fn service(self) -> Option<msgs::ServiceId> {
        use msgs::ServiceId as S;
        Some(match self {
            Self::Io => S::Io,
            Self::Estimator => S::Estimator,
            Self::Controller => S::Controller,
            Self::Logger => S::Logger,
            Self::Viewer => S::Viewer,
            _ => return None,
        })
    }

    /// The sensor reading this target is, if it is a sensor.
    fn reading(self) -> Option<SensorReading> {
        Some(match self {
            Self::TorqueLeft => SensorReading::TorqueLeft,
            Self::TorqueRight => SensorReading::TorqueRight,
            Self::EncoderLeft => SensorReading::EncoderLeft,
            Self::EncoderRight => SensorReading::EncoderRight,
            Self::Incl1 => SensorReading::Incl1,
            Self::Incl2 => SensorReading::Incl2,
            _ => return None,
        })
    }
}

/// One scheduled fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// Scenario time at which it begins.
    pub at_s: f64,
    pub target: FaultTarget,
    pub kind: FaultKind,
    /// How long it lasts (ignored by `kill`).
    #[serde(default)]
    pub duration_s: f64,
    /// Bias (deg or N m), noise standard deviation (deg or N m), stuck torque
    /// (N m) or babbling frames per cycle, by kind.
    #[serde(default)]
    pub magnitude: f64,
}

impl FaultSpec {
    /// Why this fault cannot be carried out, if it cannot.
    pub fn problem(&self) -> Option<String> {
        if !self.at_s.is_finite() || self.at_s < 0.0 {
            return Some(format!("at_s = {} must be a time >= 0", self.at_s));
        }
        if !self.duration_s.is_finite() || self.duration_s < 0.0 {
            return Some(format!("duration_s = {} must be >= 0", self.duration_s));
        }
        if self.kind.has_duration() && self.duration_s == 0.0 {
            return Some(format!("{} needs a duration_s > 0", self.kind.name()));
        }
        if !self.magnitude.is_finite() {
            return Some(format!("magnitude = {} must be finite", self.magnitude));
        }
        if self.kind == FaultKind::CanBabble && !(1.0..=64.0).contains(&self.magnitude) {
            return Some(format!(
                "can-babble needs magnitude = frames per cycle in 1..=64, not {}",
                self.magnitude
            ));
        }
        if !self.kind.targets().contains(&self.target) {
            let names: Vec<_> = self.kind.targets().iter().map(|t| t.name()).collect();
            return Some(format!(
                "{} does not apply to {} (it applies to {})",
                self.kind.name(),
                self.target.name(),
                names.join(", ")
            ));
        }
        None
    }

    /// The fault a `chair fault` request asks for, starting now (`at_s` 0),
    /// if the request names a valid one.
    pub fn from_request(r: &msgs::FaultRequest) -> Option<Self> {
        let spec = Self {
            at_s: 0.0,
            target: *FaultTarget::ALL.get(usize::from(r.target))?,
            kind: *FaultKind::ALL.get(usize::from(r.kind))?,
            duration_s: r.duration_s,
            magnitude: r.magnitude,
        };
        spec.problem().is_none().then_some(spec)
    }

    pub fn active_at(&self, t_s: f64) -> bool {
        t_s >= self.at_s && t_s < self.at_s + self.duration_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::{CanFrame, SensorSample};

    fn spec(target: FaultTarget, kind: FaultKind, magnitude: f64) -> FaultSpec {
        FaultSpec {
            at_s: 1.0,
            target,
            kind,
            duration_s: 0.5,
            magnitude,
        }
    }

    #[test]
    fn every_kind_names_and_parses_back_and_has_targets() {
        for k in FaultKind::ALL {
            assert_eq!(FaultKind::parse(k.name()), Some(k));
            assert!(!k.targets().is_empty());
        }
        for t in FaultTarget::ALL {
            assert_eq!(FaultTarget::parse(t.name()), Some(t));
        }
        assert_eq!(FaultKind::parse("explode"), None);
    }

    /// A supervisor decodes process faults by msgs' codes, without this module.
    #[test]
    fn process_fault_codes_agree_with_what_a_supervisor_reads() {
        assert_eq!(
            FaultKind::ALL[usize::from(msgs::FaultRequest::KILL)],
            FaultKind::Kill
        );
        assert_eq!(
            FaultKind::ALL[usize::from(msgs::FaultRequest::STALL)],
            FaultKind::Stall
        );
        for (code, service) in msgs::FaultRequest::SERVICES.iter().enumerate() {
            assert_eq!(FaultTarget::ALL[code].service(), Some(*service));
        }
    }

    #[test]
    fn problems_are_named() {
        let mut s = spec(FaultTarget::Controller, FaultKind::SensorBias, 1.0);
        assert!(
            s.problem()
                .unwrap()
                .contains("does not apply to controller")
        );
        s = spec(FaultTarget::Controller, FaultKind::Stall, 0.0);
        s.duration_s = 0.0;
        assert!(s.problem().unwrap().contains("needs a duration_s"));
        s = spec(FaultTarget::Bus, FaultKind::CanBabble, 0.0);
        assert!(s.problem().unwrap().contains("frames per cycle"));
        s = spec(FaultTarget::Controller, FaultKind::Kill, 0.0);
        s.duration_s = 0.0;
        assert_eq!(s.problem(), None);
    }

    #[test]
    fn readings_change_only_while_the_fault_is_active() {
        let mut d = DeviceFaults::new(
            &[
                spec(FaultTarget::Incl1, FaultKind::SensorBias, 2.0),
                spec(FaultTarget::TorqueLeft, FaultKind::TorqueStuck, 15.0),
                spec(FaultTarget::Incl2, FaultKind::SensorStuck, 0.0),
            ],
            1,
        );
        let sample = |v: f64| SensorSample {
            incl1_rad: v,
            incl2_rad: v,
            tau_h_left_nm: v,
            ..Default::default()
        };
        let mut s = sample(0.1);
        d.on_readings(0.99, &mut s);
        assert_eq!(s, sample(0.1));
        d.on_readings(1.0, &mut s);
        assert!((s.incl1_rad - (0.1 + 2f64.to_radians())).abs() < 1e-12);
        assert_eq!(s.tau_h_left_nm, 15.0);
        assert_eq!(s.incl2_rad, 0.1);
        let mut s = sample(0.3);
        d.on_readings(1.2, &mut s);
        assert_eq!(s.incl2_rad, 0.1, "stuck at the value it had when it began");
        let mut s = sample(0.3);
        d.on_readings(1.5, &mut s);
        assert_eq!(s, sample(0.3), "over at at_s + duration_s");
    }

    #[test]
    fn frames_are_dropped_corrupted_delayed_and_babbled() {
        let id = |r: SensorReading| match r {
            SensorReading::Incl1 => 0x1A1,
            SensorReading::Incl2 => 0x1A2,
            SensorReading::TorqueLeft => 0x181,
            _ => 0x7FF,
        };
        let frames = || {
            vec![
                CanFrame::new(0x1A1, &[1, 2]),
                CanFrame::new(0x1A2, &[3, 4]),
                CanFrame::new(0x181, &[5, 6]),
            ]
        };
        let mut d = DeviceFaults::new(
            &[
                spec(FaultTarget::Incl1, FaultKind::CanDrop, 0.0),
                spec(FaultTarget::Incl2, FaultKind::CanDelay, 0.0),
                spec(FaultTarget::TorqueLeft, FaultKind::CanCorrupt, 0.0),
                spec(FaultTarget::Bus, FaultKind::CanBabble, 3.0),
            ],
            7,
        );
        let mut f = frames();
        d.on_frames(1.0, &mut f, &id);
        assert!(f.iter().all(|f| f.id != 0x1A1 && f.id != 0x1A2));
        let torque = f.iter().find(|f| f.id == 0x181).unwrap();
        assert_ne!(*torque, CanFrame::new(0x181, &[5, 6]), "one bit flipped");
        assert_eq!(f.iter().filter(|f| f.id == 0x001).count(), 3);
        // After the fault, the delayed frame comes first, a cycle late.
        let mut f = frames();
        d.on_frames(2.0, &mut f, &id);
        assert_eq!(f[0], CanFrame::new(0x1A2, &[3, 4]));
        assert_eq!(&f[1..], &frames()[..]);
    }

    #[test]
    fn process_faults_are_not_the_devices_business() {
        let d = DeviceFaults::new(&[spec(FaultTarget::Io, FaultKind::Stall, 0.0)], 1);
        assert!(d.is_empty());
    }
}
