//! One strict codec over the cyclic frames of the chair's CANopen bus: the
//! PDOs the devices' descriptions map, scaled as the descriptions say.

use crate::CanParams;
use canopen::bus::Bus;
use canopen::eds::Device;
use canopen::master::NodeConfig;
use canopen::pdo::{Field, Pdo};
use canopen::sdo::Object;
use msgs::CanFrame;

/// The TIME object's COB-ID (CiA 301, 7.2.6): io's time before a SYNC after a gap.
pub const TIME_COB_ID: u32 = 0x100;
/// The SYNC object's COB-ID.
pub const SYNC_COB_ID: u32 = canopen::cob::SYNC;
const MS_PER_DAY: u64 = 86_400_000;

/// The SYNC counter of `tick` for a counter that overflows at `overflow`
/// (CiA 301 0x1019: 1..=overflow); 0, no counter, where `overflow` is 0.
pub fn sync_counter(tick: u64, overflow: u8) -> u8 {
    if overflow == 0 {
        0
    } else {
        (tick % u64::from(overflow)) as u8 + 1
    }
}

/// A decoded frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Signal {
    /// A SYNC; `counter` 0 where the bus's SYNCs carry none.
    Sync {
        counter: u8,
    },
    /// The time of `tick` since the run's start (the TIME object).
    Time {
        tick: u64,
    },
    TorqueLeft {
        nm: f64,
    },
    TorqueRight {
        nm: f64,
    },
    /// A drive's status PDO: its CiA 402 statusword, its torque and its
    /// position (the wheel encoder).
    DriveLeft {
        statusword: u16,
        torque_nm: f64,
        counts: i32,
    },
    DriveRight {
        statusword: u16,
        torque_nm: f64,
        counts: i32,
    },
    VelocityLeft {
        counts_per_s: i32,
    },
    VelocityRight {
        counts_per_s: i32,
    },
    Incl1 {
        rad: f64,
    },
    Incl2 {
        rad: f64,
    },
    CommandLeft {
        controlword: u16,
        nm: f64,
    },
    CommandRight {
        controlword: u16,
        nm: f64,
    },
    Brake {
        engaged: bool,
    },
    /// A CANopen service frame of a device or the master (NMT, EMCY, SDO,
    /// heartbeat or boot-up): no cyclic data, and no error either.
    Service {
        id: u32,
    },
}

/// Whether `id` is one of CiA 301's service COB-IDs (NMT 0x000, EMCY
/// 0x081..=0x0FF, SDO 0x581..=0x67F, heartbeat 0x701..=0x77F).
pub fn is_service(id: u32) -> bool {
    matches!(id, 0x000 | 0x081..=0x0FF | 0x581..=0x5FF | 0x601..=0x67F | 0x701..=0x77F)
}

mod errors;
pub use errors::{DecodeError, EncodeError, ErrorCounters};

/// A scaled value in one PDO (a torque sensor's, an inclinometer's).
#[derive(Debug, Clone)]
struct Scaled {
    pdo: Pdo,
    field: Field,
    /// Physical units per count (N m, degrees).
    step: f64,
    /// Largest magnitude accepted (physical units).
    range: f64,
}

#[derive(Debug, Clone)]
struct Drive {
    status: Pdo,
    statusword: Field,
    torque: Field,
    position: Field,
    velocity: Option<(Pdo, Field)>,
    command: Pdo,
    controlword: Field,
    target: Field,
    /// N m per per mille of the rated torque.
    step_nm: f64,
    /// The drive's max torque (N m): what it accepts and reports.
    max_nm: f64,
}

#[derive(Debug, Clone)]
struct Brake {
    pdo: Pdo,
    field: Field,
}

/// Encodes and decodes every cyclic frame of the bus.
#[derive(Debug, Clone)]
pub struct Codec {
    period_ms: f64,
    /// The SYNC counter's overflow (0: SYNCs without a counter).
    sync_overflow: u8,
    /// What it was made with, to be made again with what the devices said
    /// at boot ([`Self::rescaled`]).
    params: CanParams,
    rate_hz: f64,
    commanded_max_nm: f64,
    /// Where the drives and the brake are among them.
    drive_at: [usize; 2],
    brake_at: usize,
    heartbeat_lost_s: f64,
    /// The bus's devices as the master boots them, for one that restarts.
    configs: Vec<NodeConfig>,
    times: canopen::master::BootTimes,
    torque: [Scaled; 2],
    drive: [Drive; 2],
    incl: [Scaled; 2],
    brake: Brake,
}

const fn o(index: u16, sub: u8) -> Object {
    Object { index, sub }
}

fn node<'a>(bus: &'a Bus, name: &str) -> Result<&'a NodeConfig, String> {
    bus.node(name)
        .ok_or_else(|| format!("the bus has no device {name} (the chair needs it)"))
}

/// The PDO of `n` (transmit or receive) that maps `object`, and its field.
fn mapped(
    n: &NodeConfig,
    transmit: bool,
    object: Object,
    what: &str,
) -> Result<(Pdo, Field), String> {
    // A PDO that cannot be used matters only if nothing else maps it.
    let mut unusable = Vec::new();
    for k in Pdo::numbers(&n.device, transmit) {
        match Pdo::of(&n.device, n.node, transmit, k) {
            Ok(Some(p)) if p.valid => {
                if let Some(f) = p.field(object).copied() {
                    return Ok((p, f));
                }
            }
            Ok(_) => {}
            Err(e) => unusable.push(e.to_string()),
        }
    }
    let mut e = format!(
        "{}: object {object} ({what}) is mapped on no enabled {}PDO",
        n.name,
        if transmit { "T" } else { "R" }
    );
    if !unusable.is_empty() {
        e += &format!(" (unusable: {})", unusable.join("; "));
    }
    Err(e)
}

/// What `object` holds: as read from the device at boot, a DCF's value,
/// else its file's default.
fn value_of(d: &Device, object: Object, what: &str) -> Result<i64, String> {
    d.value(object)
        .ok_or_else(|| format!("{}: object {object} ({what}) has no value", d.file))
}

fn field_max(f: &Field) -> f64 {
    if f.signed {
        ((1i64 << (f.bits - 1)) - 1) as f64
    } else {
        ((1i64 << f.bits) - 1) as f64
    }
}

fn scaled(
    n: &NodeConfig,
    object: Object,
    what: &str,
    step: f64,
    range: f64,
    key: &str,
) -> Result<Scaled, String> {
    let (pdo, field) = mapped(n, true, object, what)?;
    if !(step.is_finite() && step > 0.0) {
        return Err(format!("{}: {what}: a step of {step} per count", n.name));
    }
    if !(range.is_finite() && range > 0.0) {
        return Err(format!("can.{key} = {range} must be positive"));
    }
    let max = field_max(&field) * step;
    if range > max {
        return Err(format!(
            "can.{key} = {range} exceeds what {} carries ({max})",
            n.name
        ));
    }
    Ok(Scaled {
        pdo,
        field,
        step,
        range,
    })
}

fn drive(n: &NodeConfig) -> Result<Drive, String> {
    let (status, statusword) = mapped(n, true, o(0x6041, 0), "statusword")?;
    let torque = status.field(o(0x6077, 0)).copied().ok_or_else(|| {
        format!(
            "{}: torque actual 0x6077 is not in the statusword's PDO",
            n.name
        )
    })?;
    let position = status.field(o(0x6064, 0)).copied().ok_or_else(|| {
        format!(
            "{}: position actual 0x6064 is not in the statusword's PDO",
            n.name
        )
    })?;
    let velocity = mapped(n, true, o(0x606C, 0), "velocity actual").ok();
    let (command, controlword) = mapped(n, false, o(0x6040, 0), "controlword")?;
    let target = command.field(o(0x6071, 0)).copied().ok_or_else(|| {
        format!(
            "{}: target torque 0x6071 is not in the controlword's PDO",
            n.name
        )
    })?;
    let rated_mnm = value_of(&n.device, o(0x6076, 0), "motor rated torque")?;
    let step_nm = rated_mnm as f64 / 1e6;
    let max_per_mille = n
        .device
        .value(o(0x6072, 0))
        .map_or(field_max(&target), |v| v as f64);
    let max_nm = max_per_mille * step_nm;
    if max_nm.is_nan() || max_nm <= 0.0 || max_per_mille > field_max(&target) {
        return Err(format!(
            "{}: max torque 0x6072 = {max_per_mille} per mille is not what target torque carries",
            n.name
        ));
    }
    Ok(Drive {
        status,
        statusword,
        torque,
        position,
        velocity,
        command,
        controlword,
        target,
        step_nm,
        max_nm,
    })
}

fn raw_scaled(value: f64, step: f64, range: f64) -> Result<i64, EncodeError> {
    if !value.is_finite() {
        return Err(EncodeError::NonFinite);
    }
    if value.abs() > range {
        return Err(EncodeError::OutOfRange { value, range });
    }
    Ok((value / step).round() as i64)
}

fn frame_of(pdo: &Pdo, fields: &[(Field, i64)]) -> CanFrame {
    let mut data = [0u8; 8];
    for (f, v) in fields {
        f.write(&mut data, *v);
    }
    CanFrame::new(pdo.cob_id, &data[..usize::from(pdo.dlc())])
}

impl Codec {
    /// The codec of `bus` for the chair's devices (drive_left/right,
    /// torque_left/right, incl1/2, brake) at `rate_hz`, with `p`'s
    /// plausibility ranges; `commanded_max_nm` is the most the controller
    /// sends, which the drives must carry ([`Self::fits`]).
    pub fn new(
        bus: &Bus,
        p: &CanParams,
        rate_hz: f64,
        commanded_max_nm: f64,
    ) -> Result<Self, String> {
        let c = Self::before_boot(bus, p, rate_hz, commanded_max_nm)?;
        c.fits()?;
        Ok(c)
    }

    /// Whether the drives carry what the controller sends: their max torque
    /// (0x6072 of their rated torque 0x6076) at least `commanded_max_nm`.
    pub fn fits(&self) -> Result<(), String> {
        for (d, name) in self.drive.iter().zip(["drive_left", "drive_right"]) {
            if self.commanded_max_nm > d.max_nm {
                return Err(format!(
                    "safety.motor_torque_max_nm = {} exceeds what {name} accepts (max torque 0x6072: {} N m)",
                    self.commanded_max_nm, d.max_nm
                ));
            }
        }
        Ok(())
    }

    /// [`Self::new`] before the devices have said their scale: whether the
    /// drives carry what is sent is known only from what they say at boot
    /// (a drive's file may rate it otherwise; [`Self::fits`] then, through
    /// [`Self::rescaled`]).
    pub fn before_boot(
        bus: &Bus,
        p: &CanParams,
        rate_hz: f64,
        commanded_max_nm: f64,
    ) -> Result<Self, String> {
        let torque_sensor = |name| -> Result<Scaled, String> {
            let n = node(bus, name)?;
            let digits = value_of(&n.device, o(0x6132, 1), "AI decimal digits PV")?;
            scaled(
                n,
                o(0x7130, 1),
                "AI input PV",
                10f64.powi(-(digits as i32)),
                p.torque_range_nm,
                "torque_range_nm",
            )
        };
        let inclinometer = |name| -> Result<Scaled, String> {
            let n = node(bus, name)?;
            let resolution = value_of(&n.device, o(0x6000, 0), "resolution")?;
            scaled(
                n,
                o(0x6010, 0),
                "slope long16",
                resolution as f64 / 1000.0,
                p.incl_range_deg,
                "incl_range_deg",
            )
        };
        let drives = [
            drive(node(bus, "drive_left")?)?,
            drive(node(bus, "drive_right")?)?,
        ];
        let b = node(bus, "brake")?;
        let (pdo, field) = mapped(b, false, o(0x6200, 1), "write output")?;
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 1000.0) {
            return Err(format!(
                "rate_hz = {rate_hz}: the TIME object counts ms, so at most 1000 Hz"
            ));
        }
        let at = |name: &str| bus.nodes.iter().position(|n| n.name == name).unwrap_or(0);
        Ok(Self {
            period_ms: 1000.0 / rate_hz,
            sync_overflow: bus.sync_counter_overflow,
            params: p.clone(),
            rate_hz,
            commanded_max_nm,
            drive_at: [at("drive_left"), at("drive_right")],
            brake_at: at("brake"),
            heartbeat_lost_s: bus.heartbeat_lost_s,
            configs: bus.nodes.clone(),
            times: bus.times,
            torque: [
                torque_sensor("torque_left")?,
                torque_sensor("torque_right")?,
            ],
            drive: drives,
            incl: [inclinometer("incl1")?, inclinometer("incl2")?],
            brake: Brake { pdo, field },
        })
    }

    /// The codec of `bus` as its devices' boot found them (the scaling
    /// objects they hold, where they differ from their files).
    pub fn rescaled(&self, bus: &Bus) -> Result<Self, String> {
        Self::new(bus, &self.params, self.rate_hz, self.commanded_max_nm)
    }

    /// The counter of the SYNC of `tick` (0 where SYNCs carry none).
    pub fn sync_counter(&self, tick: u64) -> u8 {
        sync_counter(tick, self.sync_overflow)
    }

    /// The SYNC counter's overflow (0: none).
    pub fn sync_overflow(&self) -> u8 {
        self.sync_overflow
    }

    /// io's watch over the bus's devices in operation: the CiA 301
    /// master's (booting a restarted device again, asking a lost one) and
    /// the chair's drives and brake.
    pub fn monitor(&self) -> crate::BusMonitor {
        crate::BusMonitor::booting(
            self.configs.clone(),
            self.times,
            self.drive_at,
            self.brake_at,
            self.heartbeat_lost_s,
        )
    }

    /// COB-IDs of the sensor PDOs, for fault injection: rim torque, drive
    /// status (the encoder), inclinometer; `[left, right]` or `[1, 2]`.
    pub fn torque_cob_ids(&self) -> [u32; 2] {
        self.torque.each_ref().map(|s| s.pdo.cob_id)
    }
    pub fn drive_status_cob_ids(&self) -> [u32; 2] {
        self.drive.each_ref().map(|d| d.status.cob_id)
    }
    pub fn incl_cob_ids(&self) -> [u32; 2] {
        self.incl.each_ref().map(|s| s.pdo.cob_id)
    }

    /// Whether a drive's velocity PDO is due after SYNC `counter` (its
    /// transmission type: every n-th SYNC).
    pub fn velocity_due(&self, counter: u8) -> bool {
        self.drive[0].velocity.as_ref().is_some_and(|(p, _)| {
            let n = u64::from(p.transmission_type.clamp(1, 240));
            u64::from(counter).is_multiple_of(n)
        })
    }

    pub fn encode(&self, s: &Signal) -> Result<CanFrame, EncodeError> {
        let value = |sc: &Scaled, v: f64| -> Result<CanFrame, EncodeError> {
            let raw = raw_scaled(v, sc.step, sc.range)?;
            Ok(frame_of(&sc.pdo, &[(sc.field, raw)]))
        };
        let status = |d: &Drive, sw: u16, nm: f64, counts: i32| -> Result<CanFrame, EncodeError> {
            let t = raw_scaled(nm, d.step_nm, d.max_nm)?;
            Ok(frame_of(
                &d.status,
                &[
                    (d.statusword, i64::from(sw)),
                    (d.torque, t),
                    (d.position, i64::from(counts)),
                ],
            ))
        };
        let command = |d: &Drive, cw: u16, nm: f64| -> Result<CanFrame, EncodeError> {
            let t = raw_scaled(nm, d.step_nm, d.max_nm)?;
            Ok(frame_of(
                &d.command,
                &[(d.controlword, i64::from(cw)), (d.target, t)],
            ))
        };
        let velocity = |d: &Drive, v: i32| -> Result<CanFrame, EncodeError> {
            let (p, f) = d.velocity.as_ref().ok_or(EncodeError::NonFinite)?;
            Ok(frame_of(p, &[(*f, i64::from(v))]))
        };
        match *s {
            Signal::Sync { counter } => match (self.sync_overflow, counter) {
                (0, 0) => Ok(CanFrame::new(SYNC_COB_ID, &[])),
                (n, c) if n != 0 && (1..=n).contains(&c) => {
                    Ok(CanFrame::new(SYNC_COB_ID, &[counter]))
                }
                (n, c) => Err(EncodeError::OutOfRange {
                    value: f64::from(c),
                    range: f64::from(n),
                }),
            },
            Signal::Time { tick } => {
                let total_ms = (tick as f64 * self.period_ms).round() as u64;
                let ms = ((total_ms % MS_PER_DAY) as u32).to_le_bytes();
                let days = ((total_ms / MS_PER_DAY) as u16).to_le_bytes();
                Ok(CanFrame::new(
                    TIME_COB_ID,
                    &[ms[0], ms[1], ms[2], ms[3], days[0], days[1]],
                ))
            }
            Signal::TorqueLeft { nm } => value(&self.torque[0], nm),
            Signal::TorqueRight { nm } => value(&self.torque[1], nm),
            Signal::DriveLeft {
                statusword,
                torque_nm,
                counts,
            } => status(&self.drive[0], statusword, torque_nm, counts),
            Signal::DriveRight {
                statusword,
                torque_nm,
                counts,
            } => status(&self.drive[1], statusword, torque_nm, counts),
            Signal::VelocityLeft { counts_per_s } => velocity(&self.drive[0], counts_per_s),
            Signal::VelocityRight { counts_per_s } => velocity(&self.drive[1], counts_per_s),
            Signal::Incl1 { rad } => value(&self.incl[0], rad.to_degrees()),
            Signal::Incl2 { rad } => value(&self.incl[1], rad.to_degrees()),
            Signal::CommandLeft { controlword, nm } => command(&self.drive[0], controlword, nm),
            Signal::CommandRight { controlword, nm } => command(&self.drive[1], controlword, nm),
            Signal::Brake { engaged } => Ok(frame_of(
                &self.brake.pdo,
                &[(self.brake.field, i64::from(!engaged))],
            )),
            Signal::Service { .. } => Err(EncodeError::NotCyclic),
        }
    }

    /// Decode one frame; anything that is not exactly a frame of the bus is rejected.
    pub fn decode(&self, f: &CanFrame) -> Result<Signal, DecodeError> {
        let id = f.id;
        let dlc = |expected: u8| {
            if f.dlc == expected {
                Ok(())
            } else {
                Err(DecodeError::WrongDlc {
                    id,
                    expected,
                    got: f.dlc,
                })
            }
        };
        let d = f.payload();
        let ranged = |value: f64, range: f64| {
            if value.abs() > range {
                Err(DecodeError::OutOfRange { id, value })
            } else {
                Ok(value)
            }
        };
        let value = |sc: &Scaled| -> Result<f64, DecodeError> {
            dlc(sc.pdo.dlc())?;
            ranged(sc.field.read(d) as f64 * sc.step, sc.range)
        };
        if id == SYNC_COB_ID {
            if self.sync_overflow == 0 {
                dlc(0)?;
                return Ok(Signal::Sync { counter: 0 });
            }
            dlc(1)?;
            let counter = d[0];
            if !(1..=self.sync_overflow).contains(&counter) {
                return Err(DecodeError::OutOfRange {
                    id,
                    value: f64::from(counter),
                });
            }
            return Ok(Signal::Sync { counter });
        }
        if id == TIME_COB_ID {
            dlc(6)?;
            let ms = u32::from_le_bytes([d[0], d[1], d[2], d[3]]) & 0x0FFF_FFFF;
            let days = u16::from_le_bytes([d[4], d[5]]);
            let total_ms = u64::from(days) * MS_PER_DAY + u64::from(ms);
            return Ok(Signal::Time {
                tick: (total_ms as f64 / self.period_ms).round() as u64,
            });
        }
        for (i, sc) in self.torque.iter().enumerate() {
            if id == sc.pdo.cob_id {
                let nm = value(sc)?;
                return Ok(if i == 0 {
                    Signal::TorqueLeft { nm }
                } else {
                    Signal::TorqueRight { nm }
                });
            }
        }
        for (i, sc) in self.incl.iter().enumerate() {
            if id == sc.pdo.cob_id {
                let rad = value(sc)?.to_radians();
                return Ok(if i == 0 {
                    Signal::Incl1 { rad }
                } else {
                    Signal::Incl2 { rad }
                });
            }
        }
        for (i, dr) in self.drive.iter().enumerate() {
            if id == dr.status.cob_id {
                dlc(dr.status.dlc())?;
                let statusword = dr.statusword.read(d) as u16;
                let torque_nm = ranged(dr.torque.read(d) as f64 * dr.step_nm, dr.max_nm)?;
                let counts = dr.position.read(d) as i32;
                return Ok(if i == 0 {
                    Signal::DriveLeft {
                        statusword,
                        torque_nm,
                        counts,
                    }
                } else {
                    Signal::DriveRight {
                        statusword,
                        torque_nm,
                        counts,
                    }
                });
            }
            if id == dr.command.cob_id {
                dlc(dr.command.dlc())?;
                let controlword = dr.controlword.read(d) as u16;
                let nm = ranged(dr.target.read(d) as f64 * dr.step_nm, dr.max_nm)?;
                return Ok(if i == 0 {
                    Signal::CommandLeft { controlword, nm }
                } else {
                    Signal::CommandRight { controlword, nm }
                });
            }
            if let Some((p, field)) = &dr.velocity
                && id == p.cob_id
            {
                dlc(p.dlc())?;
                let counts_per_s = field.read(d) as i32;
                return Ok(if i == 0 {
                    Signal::VelocityLeft { counts_per_s }
                } else {
                    Signal::VelocityRight { counts_per_s }
                });
            }
        }
        if id == self.brake.pdo.cob_id {
            dlc(self.brake.pdo.dlc())?;
            return match self.brake.field.read(d) {
                0 => Ok(Signal::Brake { engaged: true }),
                1 => Ok(Signal::Brake { engaged: false }),
                other => Err(DecodeError::OutOfRange {
                    id,
                    value: other as f64,
                }),
            };
        }
        if is_service(id) {
            return Ok(Signal::Service { id });
        }
        Err(DecodeError::UnknownId { id })
    }
}
