//! Issue 34: what a strict device ([`Slave`], as strict as CANopenNode's
//! `CO_SYNC.c` and `CO_PDO.c`) refuses or needs, one deviation of the old
//! master at a time, frame by frame. Each of these failed before.

use super::*;
use crate::cob;

fn o(index: u16, sub: u8) -> Object {
    Object { index, sub }
}

impl Bench {
    /// The chair with `node`'s description (the master's and the device's)
    /// replaced by the shipped `file` as `edit` changes it.
    fn with(node: u8, file: &str, edit: &dyn Fn(String) -> String) -> Self {
        let changed = Device::parse(file, &edit(text(file)), id(node)).unwrap();
        let mut configs = configs();
        for c in configs.iter_mut().filter(|c| c.node == id(node)) {
            c.device = changed.clone();
        }
        let mut b = Self::chair();
        b.boot = Boot::new(configs, TIMES, 0.0, &mut |_| {});
        b.bus.clear();
        b.bus
            .push_back((true, nmt::command(nmt::Command::ResetCommunication, None)));
        b.device(node).slave = Slave::new(&changed, id(node));
        b
    }

    fn booted(&self) {
        if let Some(e) = self.boot.first_error() {
            panic!("{e}");
        }
        assert!(self.boot.finished());
    }

    fn report(&self, name: &str) -> NodeReport {
        self.boot
            .reports()
            .into_iter()
            .find(|r| r.name == name)
            .unwrap()
    }
}

/// Deviation 1: Every SYNC carries a counter, so every device is told it will
/// (0x1019); a strict device left at 0x1019 = 0 drops such a SYNC with
/// EMCY 0x8240, and would never send a PDO.
#[test]
fn every_device_is_told_the_sync_counter_it_will_get() {
    let mut b = Bench::chair();
    b.run();
    b.booted();
    let now = b.now_s;
    for d in &mut b.devices {
        assert_eq!(d.slave.get(o(0x1019, 0)), Some(240), "{}", d.slave.node());
        let mut out = Vec::new();
        let sync = CanFrame::new(cob::SYNC, &[1]);
        assert_eq!(
            d.slave.on_frame(&sync, now, &mut |f| out.push(f)),
            Some(Event::Sync { counter: Some(1) })
        );
        assert!(out.is_empty(), "no EMCY 0x8240: {out:?}");
    }
}

/// Deviation 2: A vendor's TPDO COB-ID with bit 30 (no RTR), as python-canopen's
/// e35.eds ships it: written back with its flag, its frames matched on the
/// 11-bit id. The old master kept bit 30 in the id it matched frames on,
/// and the device read as silent.
#[test]
fn a_cob_id_with_its_flag_bits_is_kept_and_its_frames_matched_on_11_bits() {
    let mut b = Bench::with(0x11, "inclinometer.eds", &|t| {
        t.replace(
            "DefaultValue=$NODEID+0x180",
            "DefaultValue=$NODEID+0x40000180",
        )
    });
    b.run();
    b.booted();
    let incl = b.device(0x11);
    assert_eq!(incl.slave.get(o(0x1800, 1)), Some(0x4000_0191));
    let mut frames = Vec::new();
    incl.slave
        .on_frame(&CanFrame::new(cob::SYNC, &[1]), 0.0, &mut |_| {});
    incl.slave.sync_frames(&mut |f| frames.push(f));
    assert_eq!(frames.len(), 1);
    assert_eq!(frames[0].id, 0x191);
    let cfg = configs().into_iter().find(|c| c.name == "incl1").unwrap();
    let file = text("inclinometer.eds").replace(
        "DefaultValue=$NODEID+0x180",
        "DefaultValue=$NODEID+0x40000180",
    );
    let d = Device::parse("incl.eds", &file, cfg.node).unwrap();
    let p = Pdo::of(&d, cfg.node, true, 1).unwrap().unwrap();
    assert_eq!((p.cob_id, p.cob_word), (0x191, 0x4000_0191));
    assert_eq!(p.matches(&frames[0]), Ok(true));
}

/// Deviation 3: A PDO shipped disabled stays disabled, and one that maps nothing is
/// never enabled: a strict device refuses that (abort 0x06090030), and the
/// old master's boot failed there.
#[test]
fn pdos_shipped_disabled_or_empty_are_left_disabled() {
    let empty_rpdo_2 = "[1401]\nParameterName=RPDO 2 communication parameter\nObjectType=0x9\nSubNumber=2\n\n\
[1401sub0]\nParameterName=Highest sub-index supported\nObjectType=0x7\nDataType=0x0005\nAccessType=ro\nDefaultValue=2\nPDOMapping=0\n\n\
[1401sub1]\nParameterName=COB-ID used by RPDO\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=$NODEID+0x300\nPDOMapping=0\n\n\
[1401sub2]\nParameterName=Transmission type\nObjectType=0x7\nDataType=0x0005\nAccessType=rw\nDefaultValue=1\nPDOMapping=0\n\n\
[1601]\nParameterName=RPDO 2 mapping parameter\nObjectType=0x9\nSubNumber=2\n\n\
[1601sub0]\nParameterName=Number of mapped objects\nObjectType=0x7\nDataType=0x0005\nAccessType=rw\nDefaultValue=0\nPDOMapping=0\n\n\
[1601sub1]\nParameterName=Mapping entry 1\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x60710010\nPDOMapping=0\n\n";
    let mut b = Bench::with(0x01, "hub-drive.eds", &|t| {
        t.replace(
            "DefaultValue=$NODEID+0x280",
            "DefaultValue=$NODEID+0x80000280",
        ) + "\n"
            + empty_rpdo_2
    });
    b.run();
    b.booted();
    let drive = b.device(0x01);
    assert_eq!(drive.slave.get(o(0x1801, 1)), Some(0x8000_0281));
    assert_eq!(drive.slave.get(o(0x1401, 1)), Some(0x8000_0301));
    assert_eq!(drive.slave.rpdos().len(), 1, "RPDO 1 only");
    let mut frames = Vec::new();
    for _ in 0..10 {
        drive
            .slave
            .on_frame(&CanFrame::new(cob::SYNC, &[1]), 0.0, &mut |_| {});
        drive.slave.sync_frames(&mut |f| frames.push(f.id));
    }
    assert!(
        frames.iter().all(|&id| id == 0x181),
        "no TPDO 2: {frames:x?}"
    );
}

/// Deviation 4: A drive takes its time for each CiA 402 transition: the master reads
/// the statusword again until it shows the state, up to a deadline. The
/// old master read it once at once, and failed any real drive.
#[test]
fn each_drive_transition_is_awaited_until_its_deadline() {
    let mut b = Bench::chair();
    for n in [0x01, 0x02] {
        b.device(n).transition_s = 0.05;
    }
    b.run();
    b.booted();
    let t = b.report("drive_left").outcome.unwrap();
    assert!(t > 0.2, "four transitions of 50 ms: {t} s");
    assert!(b.device(0x01).drive.unwrap().enabled());
    // One that never gets there is told, with the state it was asked for.
    let mut b = Bench::chair();
    b.device(0x02).transition_s = 0.8;
    b.run();
    assert_eq!(
        b.error(),
        format!(
            "drive_right (node 2), object 0x6041sub0: statusword not a statusword of SwitchOnDisabled within {DRIVE_TRANSITION_S:.2} s"
        )
    );
}

/// A drive's CiA 402 state outlives the master: `systemctl stop` leaves it
/// in Quick stop active (the safe stop), a lost master's heartbeat in
/// Fault, a killed io enabled. The boot brings it to Switch on disabled
/// first, from each; the old boot's Shutdown left Quick stop active and
/// Fault where they were, and a chair stopped and started again could not
/// boot its drives (found by the board test, issue 40).
#[test]
fn a_drive_left_in_any_state_by_the_last_run_is_booted() {
    use cia402::controlword::*;
    const ENABLED: [u16; 3] = [SHUTDOWN, SWITCH_ON, ENABLE_OPERATION];
    // (the state, the controlwords that lead there, then a fault of its own)
    let left_by: [(&str, &[u16], bool); 4] = [
        ("switch on disabled", &[], false),
        ("operation enabled", &ENABLED, false),
        (
            "quick stop active",
            &[SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, QUICK_STOP],
            false,
        ),
        ("fault", &ENABLED, true),
    ];
    for (state, words, fault) in left_by {
        let mut b = Bench::chair();
        for n in [0x01, 0x02] {
            let drive = b.device(n).drive.as_mut().unwrap();
            for &w in words {
                drive.controlword(w);
            }
            if fault {
                drive.fault();
            }
            assert_eq!(
                format!("{:?}", drive.state()).to_lowercase(),
                state.replace(' ', "")
            );
        }
        b.run();
        b.booted();
        for n in [0x01, 0x02] {
            assert!(
                b.device(n).drive.unwrap().enabled(),
                "a drive left in {state} is not enabled"
            );
        }
    }
}

/// Deviation 5: Reset communication keeps a drive's 0x6000 range, its last target
/// torque too: booted again after a restart, it is given 0 before it is
/// enabled. The old master enabled it with its last command.
#[test]
fn a_drive_booted_again_is_enabled_with_a_target_torque_of_zero() {
    let mut b = Bench::chair();
    b.run();
    b.booted();
    let now = b.now_s;
    b.device(0x01).slave.set(o(0x6071, 0), 1234);
    let left = configs()
        .into_iter()
        .find(|c| c.name == "drive_left")
        .unwrap();
    let mut sent = Vec::new();
    b.boot = Boot::node(left, TIMES, now, &mut |f| sent.push(f));
    b.bus.extend(sent.into_iter().map(|f| (true, f)));
    b.log.clear();
    b.run();
    b.booted();
    assert_eq!(b.device(0x01).slave.get(o(0x6071, 0)), Some(0));
    let sdo = |f: &CanFrame, index: u16| f.id == 0x601 && f.payload()[1..3] == index.to_le_bytes();
    let zero_at = b.log.iter().position(|(_, f)| sdo(f, 0x6071)).unwrap();
    let enable_at = b.log.iter().rposition(|(_, f)| sdo(f, 0x6040)).unwrap();
    assert!(zero_at < enable_at, "0 first, then Enable operation");
    assert_eq!(
        b.log[enable_at].1.payload()[4..6],
        cia402::controlword::ENABLE_OPERATION.to_le_bytes()
    );
}

/// Deviation 6: A drive rated otherwise than its file says is computed with as it
/// says: its rated and max torque are read at boot and reported. The old
/// master took the file's word for them.
#[test]
fn a_drives_torque_scale_is_read_from_the_drive() {
    let mut b = Chair::rated_otherwise();
    b.run();
    b.booted();
    let read = b.report("drive_right").read;
    assert_eq!(read.get(&o(0x6076, 0)), Some(&20_000), "20 N m rated");
    assert_eq!(read.get(&o(0x6072, 0)), Some(&2_500), "250 % of it");
    assert_eq!(
        b.report("drive_left").read.get(&o(0x6076, 0)),
        Some(&10_000)
    );
}

struct Chair;

impl Chair {
    /// drive_right rated 20 N m with a max of 2500 per mille, its file
    /// saying 10 N m and 5000.
    fn rated_otherwise() -> Bench {
        let mut b = Bench::chair();
        let theirs = text("hub-drive.eds")
            .replace("DefaultValue=10000", "DefaultValue=20000")
            .replace("DefaultValue=5000", "DefaultValue=2500");
        let d = Device::parse("theirs.eds", &theirs, id(0x02)).unwrap();
        b.device(0x02).slave = Slave::new(&d, id(0x02));
        b
    }
}

/// A DCF's values (`ParameterValue`) are written at boot, as
/// python-canopen's `load_configuration` writes them.
#[test]
fn a_dcfs_values_are_written_at_boot() {
    let mut b = Bench::with(0x01, "hub-drive.eds", &|t| {
        t.replace(
            "ParameterName=Abort connection option code\nObjectType=0x7\nDataType=0x0003\nAccessType=rw\nDefaultValue=3",
            "ParameterName=Abort connection option code\nObjectType=0x7\nDataType=0x0003\nAccessType=rw\nDefaultValue=3\nParameterValue=2",
        )
    });
    b.run();
    b.booted();
    assert_eq!(b.device(0x01).slave.get(o(0x6007, 0)), Some(2));
    assert_eq!(b.device(0x02).slave.get(o(0x6007, 0)), Some(3));
}
