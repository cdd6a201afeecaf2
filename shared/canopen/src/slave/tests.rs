use super::*;

fn drive() -> Slave {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/canopen/hub-drive.eds");
    let text = std::fs::read_to_string(path).unwrap();
    let node = NodeId::new(1).unwrap();
    Slave::new(&Device::parse("hub-drive.eds", &text, node).unwrap(), node)
}

/// One SDO request's answer (cs, data bytes 4..8).
fn ask(s: &mut Slave, req: [u8; 8]) -> (u8, u32) {
    let mut got = Vec::new();
    s.on_frame(&CanFrame::new(0x601, &req), 0.0, &mut |f| got.push(f));
    assert_eq!(got.len(), 1, "one answer");
    let p = got[0].payload();
    assert_eq!((got[0].id, &p[1..4]), (0x581, &req[1..4]), "on its object");
    (p[0], u32::from_le_bytes([p[4], p[5], p[6], p[7]]))
}

#[test]
fn the_sdo_server_answers_reads_and_writes_and_aborts_as_cia_301_says() {
    let mut s = drive();
    let mut frames = Vec::new();
    s.boot(true, 0.0, &mut |f| frames.push(f));
    assert_eq!(frames[0].payload(), [0x00], "boot-up");
    // Read the rated torque (UNSIGNED32): four bytes indicated.
    assert_eq!(
        ask(&mut s, [0x40, 0x76, 0x60, 0, 0, 0, 0, 0]),
        (0x43, 10_000)
    );
    // Read-only, missing object, missing sub, wrong length.
    let write_u16 = |index: u16, sub| {
        let i = index.to_le_bytes();
        [0x2B, i[0], i[1], sub, 1, 0, 0, 0]
    };
    assert_eq!(ask(&mut s, write_u16(0x6041, 0)), (0x80, abort::READ_ONLY));
    assert_eq!(ask(&mut s, write_u16(0x2000, 0)), (0x80, abort::NO_OBJECT));
    assert_eq!(ask(&mut s, write_u16(0x1018, 7)), (0x80, abort::NO_SUB));
    assert_eq!(
        ask(&mut s, [0x2F, 0x40, 0x60, 0, 6, 0, 0, 0]),
        (0x80, abort::LENGTH_MISMATCH),
        "one byte to a 16-bit controlword"
    );
    assert_eq!(ask(&mut s, write_u16(0x6040, 0)), (0x60, 0));
    assert_eq!(s.get(o(0x6040, 0)), Some(1));
    // A mapping is changed only while its PDO is disabled.
    assert_eq!(
        ask(&mut s, [0x2F, 0x00, 0x1A, 0, 0, 0, 0, 0]),
        (0x80, abort::UNSUPPORTED_ACCESS)
    );
    let disable = 0x8000_0181u32.to_le_bytes();
    let req = [
        0x23, 0x00, 0x18, 1, disable[0], disable[1], disable[2], disable[3],
    ];
    assert_eq!(ask(&mut s, req), (0x60, 0));
    assert_eq!(ask(&mut s, [0x2F, 0x00, 0x1A, 0, 0, 0, 0, 0]).0, 0x60);
    // Two 64-bit-long entries: too long; an unmappable object refused.
    let entry = |raw: u32| {
        let b = raw.to_le_bytes();
        [0x23, 0x00, 0x1A, 1, b[0], b[1], b[2], b[3]]
    };
    assert_eq!(
        ask(&mut s, entry(0x6076_0020)),
        (0x80, abort::NOT_MAPPABLE),
        "the rated torque is not mappable: refused as the entry is written"
    );
    assert_eq!(
        ask(&mut s, entry(0x6064_0028)),
        (0x80, abort::NOT_MAPPABLE),
        "40 bits of a 32-bit object"
    );
}

fn write(s: &mut Slave, index: u16, sub: u8, value: u32, bytes: u8) -> (u8, u32) {
    let i = index.to_le_bytes();
    let v = value.to_le_bytes();
    let cs = 0x23 | ((4 - bytes) << 2);
    ask(s, [cs, i[0], i[1], sub, v[0], v[1], v[2], v[3]])
}

/// What CANopenNode refuses, this device refuses (issue 34).
#[test]
fn a_strict_device_refuses_what_canopennode_refuses() {
    let mut s = drive();
    s.boot(true, 0.0, &mut |_| {});
    // 0x1019: 0 or 2..=240, and only while 0x1006 is 0.
    assert_eq!(write(&mut s, 0x1019, 0, 1, 1), (0x80, abort::INVALID_VALUE));
    assert_eq!(
        write(&mut s, 0x1019, 0, 241, 1),
        (0x80, abort::INVALID_VALUE)
    );
    assert_eq!(write(&mut s, 0x1019, 0, 240, 1).0, 0x60);
    // A PDO's COB-ID: no bits 11..=29, no reserved id, no new CAN id
    // while valid, not enabled with nothing mapped.
    assert_eq!(
        write(&mut s, 0x1800, 1, 0x0000_0981, 4),
        (0x80, abort::INVALID_VALUE),
        "bit 11"
    );
    assert_eq!(
        write(&mut s, 0x1800, 1, 0x0000_0182, 4),
        (0x80, abort::INVALID_VALUE),
        "a new CAN id while valid"
    );
    assert_eq!(
        write(&mut s, 0x1800, 1, 0x4000_0181, 4).0,
        0x60,
        "bit 30 is kept"
    );
    assert_eq!(write(&mut s, 0x1800, 1, 0x8000_0181, 4).0, 0x60, "disabled");
    assert_eq!(
        write(&mut s, 0x1800, 1, 0x0000_0701, 4),
        (0x80, abort::INVALID_VALUE),
        "a heartbeat's id"
    );
    assert_eq!(write(&mut s, 0x1A00, 0, 0, 1).0, 0x60);
    assert_eq!(
        write(&mut s, 0x1800, 1, 0x0000_0182, 4),
        (0x80, abort::INVALID_VALUE),
        "nothing mapped"
    );
    assert_eq!(
        write(&mut s, 0x1A00, 0, 1, 1).0,
        0x60,
        "its first entry, still there, maps the statusword"
    );
    assert_eq!(
        write(&mut s, 0x1800, 1, 0x0000_0182, 4).0,
        0x60,
        "a new id, enabled"
    );
    assert_eq!(s.tpdos[0].cob_id, 0x182);
}

/// A SYNC of the length 0x1019 does not ask for is dropped and told
/// once by EMCY 0x8240 (CO_SYNC.c).
#[test]
fn a_sync_of_the_wrong_length_is_dropped_and_told_once() {
    let mut s = drive();
    s.boot(true, 0.0, &mut |_| {});
    s.on_frame(&CanFrame::new(0, &[0x01, 0x01]), 0.0, &mut |_| {});
    let mut out = Vec::new();
    let with_counter = CanFrame::new(0x080, &[7]);
    assert_eq!(s.on_frame(&with_counter, 0.01, &mut |f| out.push(f)), None);
    assert_eq!(s.on_frame(&with_counter, 0.02, &mut |f| out.push(f)), None);
    assert_eq!(out.len(), 1, "told once");
    let e = Emergency::parse(&out[0], s.node()).unwrap();
    assert_eq!((e.code, e.vendor[0]), (EMCY_SYNC_LENGTH, 1));
    let plain = CanFrame::new(0x080, &[]);
    assert_eq!(
        s.on_frame(&plain, 0.03, &mut |_| {}),
        Some(Event::Sync { counter: None })
    );
    // With 0x1019 = 240 (written in pre-operational) only a counter does.
    s.on_frame(&CanFrame::new(0, &[0x80, 0x01]), 0.04, &mut |_| {});
    write(&mut s, 0x1019, 0, 240, 1);
    s.on_frame(&CanFrame::new(0, &[0x01, 0x01]), 0.05, &mut |_| {});
    out.clear();
    assert_eq!(s.on_frame(&plain, 0.06, &mut |f| out.push(f)), None);
    assert_eq!(out.len(), 1, "told again after a right one");
    assert_eq!(
        s.on_frame(&with_counter, 0.07, &mut |_| {}),
        Some(Event::Sync { counter: Some(7) })
    );
}

#[test]
fn pdos_flow_only_when_operational_and_heartbeats_keep_their_period() {
    let mut s = drive();
    let mut frames = Vec::new();
    s.boot(true, 0.0, &mut |f| frames.push(f));
    s.set(o(0x1017, 0), 100);
    s.schedule_heartbeat(0.0);
    let sync = CanFrame::new(0x080, &[]);
    assert_eq!(
        s.on_frame(&sync, 0.01, &mut |_| {}),
        None,
        "pre-operational"
    );
    s.on_frame(&CanFrame::new(0, &[0x01, 0x01]), 0.02, &mut |_| {});
    assert_eq!(s.state(), Some(State::Operational));
    assert_eq!(
        s.on_frame(&sync, 0.03, &mut |_| {}),
        Some(Event::Sync { counter: None })
    );
    s.set(o(0x6041, 0), 0x27);
    frames.clear();
    s.sync_frames(&mut |f| frames.push(f));
    assert_eq!(
        frames.len(),
        1,
        "TPDO 1 each SYNC; TPDO 2 not mapped for SYNC 1"
    );
    assert_eq!((frames[0].id, frames[0].payload()[0]), (0x181, 0x27));
    let rpdo = CanFrame::new(0x201, &[0x0F, 0, 0xE8, 0x03]);
    assert_eq!(s.on_frame(&rpdo, 0.04, &mut |_| {}), Some(Event::Rpdo(1)));
    assert_eq!(s.get(o(0x6071, 0)), Some(1000));
    // A stopped node takes no PDO and answers no SDO; it tells its new
    // state at once, then every period from then.
    frames.clear();
    s.on_frame(&CanFrame::new(0, &[0x02, 0x00]), 0.05, &mut |f| {
        frames.push(f)
    });
    assert_eq!(frames.len(), 1);
    assert_eq!((frames[0].id, frames[0].payload()), (0x701, &[0x04][..]));
    assert_eq!(s.on_frame(&rpdo, 0.06, &mut |_| {}), None);
    frames.clear();
    s.on_frame(&CanFrame::new(0, &[0x02, 0x00]), 0.07, &mut |f| {
        frames.push(f)
    });
    assert!(frames.is_empty(), "stopped already: no news");
    for ms in [100, 150, 200, 260, 350] {
        s.poll(f64::from(ms) * 1e-3, &mut |f| frames.push(f));
    }
    let beats: Vec<_> = frames.iter().map(|f| (f.id, f.payload()[0])).collect();
    assert_eq!(
        beats,
        [(0x701, 0x04), (0x701, 0x04), (0x701, 0x04)],
        "stopped, at 0.15, 0.25 and 0.35 s"
    );
}
