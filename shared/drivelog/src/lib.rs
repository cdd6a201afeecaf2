//! The drive log: every sample the control chain exchanged, byte for byte,
//! written beside each recording so a drive replays through new code
//! (`chair replay`). The Rerun recording is for people to look at; this is
//! for the machine to re-run: the messages as their publishers sent them
//! (fixed-size plain old data, so every float round-trips exactly), after a
//! header with what the replay must know of the drive.
//!
//! ```text
//! "CHAIRLOG" | format u16 | header length u32 | header (JSON) | header crc32
//! entry*:  kind u8 | length u16 | payload (the message's bytes) | crc32 of all three
//! ```
//!
//! Everything little-endian. A log cut by a crash or with corrupted bytes
//! reads up to the first entry that is not whole and intact, and says where.

use msgs::{ControllerTelemetry, Estimate, Message, MotorCommand, PlantTruth, SensorSample};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;

pub const MAGIC: &[u8; 8] = b"CHAIRLOG";
pub const FORMAT: u16 = 1;
/// What the logger names the drive log of `recording.rrd`: `recording.drive`.
pub const EXTENSION: &str = "drive";

/// The version of the build that wrote a log (`git describe` at build time).
pub const BUILD: &str = env!("CHAIR_BUILD");

/// What a replay must know of the drive beyond its samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    /// The recording build's version ([`BUILD`]).
    pub build: String,
    /// The resolved chair.toml the services ran with (every override applied).
    pub chair_toml: String,
    /// The scenario file of a simulated drive (none on the chair).
    pub scenario_toml: Option<String>,
    /// Where the drive was: lockstep, real time, or the chair's hardware.
    pub how: String,
    pub started_unix_s: u64,
}

/// One message of the chain, as its publisher sent it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Entry {
    Truth(PlantTruth),
    Sensors(SensorSample),
    Estimate(Estimate),
    Command(MotorCommand),
    Control(ControllerTelemetry),
}

impl Entry {
    pub fn kind(&self) -> u8 {
        match self {
            Self::Truth(_) => 1,
            Self::Sensors(_) => 2,
            Self::Estimate(_) => 3,
            Self::Command(_) => 4,
            Self::Control(_) => 5,
        }
    }

    fn bytes(&self) -> &[u8] {
        match self {
            Self::Truth(m) => bytemuck::bytes_of(m),
            Self::Sensors(m) => bytemuck::bytes_of(m),
            Self::Estimate(m) => bytemuck::bytes_of(m),
            Self::Command(m) => bytemuck::bytes_of(m),
            Self::Control(m) => bytemuck::bytes_of(m),
        }
    }

    fn from_bytes(kind: u8, b: &[u8]) -> Option<Self> {
        fn read<T: bytemuck::Pod>(b: &[u8]) -> Option<T> {
            (b.len() == size_of::<T>()).then(|| bytemuck::pod_read_unaligned(b))
        }
        Some(match kind {
            1 => Self::Truth(read(b)?),
            2 => Self::Sensors(read(b)?),
            3 => Self::Estimate(read(b)?),
            4 => Self::Command(read(b)?),
            5 => Self::Control(read(b)?),
            _ => return None,
        })
    }

    /// The message's layout version as recorded, and the one this build reads.
    pub fn versions(&self) -> (u16, u16) {
        match self {
            Self::Truth(m) => (m.header.version, PlantTruth::VERSION),
            Self::Sensors(m) => (m.header.version, SensorSample::VERSION),
            Self::Estimate(m) => (m.header.version, Estimate::VERSION),
            Self::Command(m) => (m.header.version, MotorCommand::VERSION),
            Self::Control(m) => (m.header.version, ControllerTelemetry::VERSION),
        }
    }

    pub fn tick(&self) -> u64 {
        match self {
            Self::Truth(m) => m.header.tick,
            Self::Sensors(m) => m.header.tick,
            Self::Estimate(m) => m.header.tick,
            Self::Command(m) => m.header.tick,
            Self::Control(m) => m.header.tick,
        }
    }
}

/// Writes a drive log; every entry is whole once `flush` returns.
pub struct LogWriter<W: Write> {
    w: W,
}

impl<W: Write> LogWriter<W> {
    pub fn create(mut w: W, header: &LogHeader) -> std::io::Result<Self> {
        let json = serde_json::to_vec(header).map_err(std::io::Error::other)?;
        let len = u32::try_from(json.len()).map_err(std::io::Error::other)?;
        w.write_all(MAGIC)?;
        w.write_all(&FORMAT.to_le_bytes())?;
        w.write_all(&len.to_le_bytes())?;
        w.write_all(&json)?;
        w.write_all(&crc32fast::hash(&json).to_le_bytes())?;
        Ok(Self { w })
    }

    pub fn write(&mut self, e: &Entry) -> std::io::Result<()> {
        let payload = e.bytes();
        let len = u16::try_from(payload.len()).map_err(std::io::Error::other)?;
        let mut frame = Vec::with_capacity(3 + payload.len() + 4);
        frame.push(e.kind());
        frame.extend_from_slice(&len.to_le_bytes());
        frame.extend_from_slice(payload);
        let crc = crc32fast::hash(&frame);
        frame.extend_from_slice(&crc.to_le_bytes());
        self.w.write_all(&frame)
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush()
    }

    pub fn into_inner(self) -> W {
        self.w
    }
}

/// A file that is not a drive log, or one this build cannot read at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LogError {
    #[error("not a drive log (it does not start with CHAIRLOG)")]
    NotALog,
    #[error("drive log format {0}; this build reads format {FORMAT}")]
    Format(u16),
    #[error("the drive log's header is damaged ({0}): nothing can be replayed")]
    Header(String),
}

/// Where a damaged log stops being readable.
#[derive(Debug, Clone, PartialEq)]
pub struct Damage {
    /// Byte offset of the first entry that is not whole and intact.
    pub offset: usize,
    /// The last tick read before it (none if no entry was).
    pub last_tick: Option<u64>,
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} at byte {}", self.what, self.offset)?;
        match self.last_tick {
            Some(t) => write!(f, ", after tick {t}"),
            None => write!(f, ", before any entry"),
        }
    }
}

/// Whole, intact entries this build cannot read as one of its messages
/// (another build's layout, or a kind it does not know): left out, counted.
#[derive(Debug, Clone, PartialEq)]
pub struct Foreign {
    pub kind: u8,
    pub length: usize,
    pub count: u64,
}

/// A drive log as read: everything up to the damage, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveLog {
    pub header: LogHeader,
    pub entries: Vec<Entry>,
    pub foreign: Vec<Foreign>,
    pub damage: Option<Damage>,
}

/// The size this build's message of `kind` has.
pub fn this_builds_size(kind: u8) -> Option<usize> {
    Some(match kind {
        1 => size_of::<PlantTruth>(),
        2 => size_of::<SensorSample>(),
        3 => size_of::<Estimate>(),
        4 => size_of::<MotorCommand>(),
        5 => size_of::<ControllerTelemetry>(),
        _ => return None,
    })
}

/// The name of an entry kind, for messages.
pub fn kind_name(kind: u8) -> &'static str {
    match kind {
        1 => "PlantTruth",
        2 => "SensorSample",
        3 => "Estimate",
        4 => "MotorCommand",
        5 => "ControllerTelemetry",
        _ => "unknown",
    }
}

impl DriveLog {
    pub fn read(bytes: &[u8]) -> Result<Self, LogError> {
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(LogError::NotALog);
        }
        let at = |o: usize, n: usize| bytes.get(o..o + n);
        let format = at(8, 2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .ok_or_else(|| LogError::Header("cut before its format".into()))?;
        if format != FORMAT {
            return Err(LogError::Format(format));
        }
        let len = at(10, 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| LogError::Header("cut before its length".into()))?;
        let json = at(14, len).ok_or_else(|| LogError::Header("cut within it".into()))?;
        let crc = at(14 + len, 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| LogError::Header("cut before its checksum".into()))?;
        if crc32fast::hash(json) != crc {
            return Err(LogError::Header("checksum mismatch".into()));
        }
        let header: LogHeader =
            serde_json::from_slice(json).map_err(|e| LogError::Header(e.to_string()))?;
        let mut offset = 14 + len + 4;
        let mut entries = Vec::new();
        let mut foreign: Vec<Foreign> = Vec::new();
        let mut damage = None;
        while offset < bytes.len() {
            let last_tick = entries.last().map(Entry::tick);
            let hurt = |what: &str| Damage {
                offset,
                last_tick,
                what: what.to_string(),
            };
            let Some(head) = at(offset, 3) else {
                damage = Some(hurt("an entry cut short"));
                break;
            };
            let n = usize::from(u16::from_le_bytes([head[1], head[2]]));
            let (Some(frame), Some(crc)) = (at(offset, 3 + n), at(offset + 3 + n, 4)) else {
                damage = Some(hurt("an entry cut short"));
                break;
            };
            if crc32fast::hash(frame).to_le_bytes() != crc {
                damage = Some(hurt("a corrupted entry (checksum mismatch)"));
                break;
            }
            match Entry::from_bytes(head[0], &frame[3..]) {
                Some(e) => entries.push(e),
                None => match foreign
                    .iter_mut()
                    .find(|f: &&mut Foreign| f.kind == head[0] && f.length == n)
                {
                    Some(f) => f.count += 1,
                    None => foreign.push(Foreign {
                        kind: head[0],
                        length: n,
                        count: 1,
                    }),
                },
            }
            offset += 3 + n + 4;
        }
        Ok(Self {
            header,
            entries,
            foreign,
            damage,
        })
    }
}

/// Everything recorded of one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RecordedTick {
    pub tick: u64,
    pub truth: Option<PlantTruth>,
    pub sensors: Option<SensorSample>,
    pub estimate: Option<Estimate>,
    pub command: Option<MotorCommand>,
    pub control: Option<ControllerTelemetry>,
}

/// A drive log's entries by tick (replay, in one process or fed by io); a message of another layout version than
/// this build's cannot be read as this build's and is counted, not used.
pub fn by_tick(entries: &[Entry]) -> (Vec<RecordedTick>, Vec<String>) {
    let mut ticks: BTreeMap<u64, RecordedTick> = BTreeMap::new();
    let mut other_versions: BTreeMap<&'static str, (u16, u16, u64)> = BTreeMap::new();
    for e in entries {
        let (recorded, ours) = e.versions();
        let t = ticks.entry(e.tick()).or_insert_with(|| RecordedTick {
            tick: e.tick(),
            ..RecordedTick::default()
        });
        if recorded != ours {
            other_versions
                .entry(kind_name(e.kind()))
                .or_insert((recorded, ours, 0))
                .2 += 1;
            continue;
        }
        match *e {
            Entry::Truth(m) => t.truth = Some(m),
            Entry::Sensors(m) => t.sensors = Some(m),
            Entry::Estimate(m) => t.estimate = Some(m),
            Entry::Command(m) => t.command = Some(m),
            Entry::Control(m) => t.control = Some(m),
        }
    }
    let notes = other_versions
        .into_iter()
        .map(|(name, (rec, ours, n))| {
            format!(
                "{n} {name} messages of layout version {rec} (this build reads {ours}) left out"
            )
        })
        .collect();
    (ticks.into_values().collect(), notes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::Header;

    fn header() -> LogHeader {
        LogHeader {
            build: BUILD.into(),
            chair_toml: "rate_hz = 100.0\n".into(),
            scenario_toml: None,
            how: "lockstep".into(),
            started_unix_s: 1,
        }
    }

    fn log(ticks: u64) -> Vec<u8> {
        let mut w = LogWriter::create(Vec::new(), &header()).unwrap();
        for t in 0..ticks {
            let s = SensorSample {
                header: Header::new(SensorSample::VERSION, t, t * 10_000_000),
                tau_h_left_nm: 0.1 + t as f64 * 1e-17,
                incl1_rad: -f64::MIN_POSITIVE,
                ..SensorSample::default()
            };
            w.write(&Entry::Sensors(s)).unwrap();
            let c = MotorCommand {
                header: Header::new(MotorCommand::VERSION, t, 0),
                tau_m_left_nm: f64::from_bits(0x3FB9_9999_9999_999A + t),
                ..MotorCommand::default()
            };
            w.write(&Entry::Command(c)).unwrap();
        }
        w.into_inner()
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(35), ..Default::default() })]

        /// Issue 35: any bytes give a log (up to its damage) or an error,
        /// never a panic; what is read is no more than the bytes hold.
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600)) {
            if let Ok(d) = DriveLog::read(&bytes) {
                proptest::prop_assert!(d.entries.len() <= bytes.len() / 7);
            }
            let mut with_magic = MAGIC.to_vec();
            with_magic.extend_from_slice(&bytes);
            let _ = DriveLog::read(&with_magic);
        }

        /// A real log with a byte changed or cut anywhere: read up to the
        /// damage, or an error.
        #[test]
        fn a_log_changed_anywhere_never_panics(at in 0usize..4000, to in proptest::prelude::any::<u8>(), cut in 0usize..4000) {
            let mut bytes = log(20);
            let i = at % bytes.len();
            bytes[i] = to;
            bytes.truncate(bytes.len() - cut % bytes.len());
            if let Ok(d) = DriveLog::read(&bytes) {
                proptest::prop_assert!(d.entries.len() <= 40);
            }
        }
    }

    #[test]
    fn every_bit_of_every_message_round_trips() {
        let bytes = log(50);
        let d = DriveLog::read(&bytes).unwrap();
        assert_eq!(d.header, header());
        assert_eq!(d.damage, None);
        assert_eq!(d.entries.len(), 100);
        let Entry::Command(c) = d.entries[7] else {
            panic!("{:?}", d.entries[7])
        };
        assert_eq!(c.tau_m_left_nm.to_bits(), 0x3FB9_9999_9999_999A + 3);
        assert_eq!(
            d.entries[7].versions(),
            (MotorCommand::VERSION, MotorCommand::VERSION)
        );
    }

    #[test]
    fn a_log_cut_or_corrupted_reads_up_to_the_damage_and_says_where() {
        let bytes = log(50);
        let whole = DriveLog::read(&bytes).unwrap();
        // Cut in the middle of an entry.
        let cut = DriveLog::read(&bytes[..bytes.len() - 30]).unwrap();
        let damage = cut.damage.clone().unwrap();
        assert_eq!(cut.entries[..], whole.entries[..cut.entries.len()]);
        assert_eq!(cut.entries.len(), 99);
        assert!(damage.to_string().contains("cut short"), "{damage}");
        assert_eq!(damage.last_tick, Some(49));
        // One byte flipped in the 11th entry: the first 10 survive.
        let mut bad = bytes.clone();
        let json_len = u32::from_le_bytes(bytes[10..14].try_into().unwrap()) as usize;
        let entries_start = 14 + json_len + 4;
        let pair = (3 + size_of::<SensorSample>() + 4) + (3 + size_of::<MotorCommand>() + 4);
        let eleventh = entries_start + 5 * pair;
        bad[eleventh + 12] ^= 0x40;
        let d = DriveLog::read(&bad).unwrap();
        assert_eq!(d.entries.len(), 10);
        let damage = d.damage.unwrap();
        assert_eq!(damage.offset, eleventh);
        assert!(damage.what.contains("checksum"), "{damage}");
    }

    #[test]
    fn entries_of_another_layout_are_left_out_and_counted_not_taken_for_damage() {
        let mut w = LogWriter::create(Vec::new(), &header()).unwrap();
        w.write(&Entry::Command(MotorCommand::default())).unwrap();
        let mut bytes = w.into_inner();
        // An older build's 128-byte truth, whole and checksummed.
        let mut frame = vec![1u8];
        frame.extend_from_slice(&128u16.to_le_bytes());
        frame.extend_from_slice(&[0u8; 128]);
        let crc = crc32fast::hash(&frame);
        frame.extend_from_slice(&crc.to_le_bytes());
        bytes.extend_from_slice(&frame);
        bytes.extend_from_slice(&frame);
        let mut w = LogWriter { w: Vec::new() };
        w.write(&Entry::Command(MotorCommand::default())).unwrap();
        bytes.extend_from_slice(&w.into_inner());
        let d = DriveLog::read(&bytes).unwrap();
        assert_eq!(d.damage, None);
        assert_eq!(d.entries.len(), 2);
        assert_eq!(
            d.foreign,
            vec![Foreign {
                kind: 1,
                length: 128,
                count: 2
            }]
        );
        assert_eq!(kind_name(1), "PlantTruth");
    }

    #[test]
    fn what_is_not_a_drive_log_is_refused_clearly() {
        assert_eq!(DriveLog::read(b"RRF2 something"), Err(LogError::NotALog));
        assert_eq!(DriveLog::read(b""), Err(LogError::NotALog));
        let mut other = log(1);
        other[8] = 9;
        assert_eq!(DriveLog::read(&other), Err(LogError::Format(9)));
        let mut hurt = log(1);
        hurt[16] ^= 1;
        assert!(matches!(DriveLog::read(&hurt), Err(LogError::Header(_))));
        assert!(matches!(
            DriveLog::read(&log(1)[..20]),
            Err(LogError::Header(_))
        ));
    }
}
