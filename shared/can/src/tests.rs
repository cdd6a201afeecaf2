use super::*;
use msgs::{MotorCommand, SensorSample, SensorStatus};
use proptest::prelude::*;

/// The shipped CAN table of `config/chair.toml` (never a copy).
pub(crate) fn table() -> FrameTable {
    #[derive(serde::Deserialize)]
    struct Shipped {
        can: CanParams,
    }
    let shipped: Shipped = toml::from_str(include_str!("../../../config/chair.toml"))
        .expect("config/chair.toml has a [can] table");
    shipped.can.frames
}

#[test]
fn every_signal_round_trips_at_the_table_resolution() {
    let c = Codec::new(&table());
    let signals = [
        Signal::Sync { tick: 123_456 },
        Signal::TorqueLeft { nm: -12.34 },
        Signal::TorqueRight { nm: 149.99 },
        Signal::EncoderLeft { counts: -7 },
        Signal::EncoderRight { counts: i32::MAX },
        Signal::Incl1 {
            rad: 4.0f64.to_radians(),
        },
        Signal::Incl2 {
            rad: -0.5f64.to_radians(),
        },
        Signal::MotorLeft {
            nm: 39.99,
            tick: 65535,
        },
        Signal::MotorRight { nm: -40.0, tick: 1 },
        Signal::Brake {
            engaged: true,
            tick: 9,
        },
        Signal::MotorStatus {
            flags: 3,
            errors: 200,
            tick: 4,
        },
    ];
    for s in signals {
        let f = c.encode(&s).unwrap();
        let back = c.decode(&f).unwrap();
        match (s, back) {
            (Signal::Incl1 { rad: a }, Signal::Incl1 { rad: b }) => assert!((a - b).abs() < 1e-9),
            (Signal::Incl2 { rad: a }, Signal::Incl2 { rad: b }) => assert!((a - b).abs() < 1e-9),
            (Signal::TorqueLeft { nm: a }, Signal::TorqueLeft { nm: b })
            | (Signal::TorqueRight { nm: a }, Signal::TorqueRight { nm: b }) => {
                assert!((a - b).abs() <= 0.005 + 1e-12)
            }
            (a, b) => assert_eq!(a, b),
        }
    }
}

#[test]
fn decoding_is_strict() {
    let c = Codec::new(&table());
    assert_eq!(
        c.decode(&CanFrame::new(0x7FF, &[0; 2])),
        Err(DecodeError::UnknownId { id: 0x7FF })
    );
    assert_eq!(
        c.decode(&CanFrame::new(0x181, &[0; 3])),
        Err(DecodeError::WrongDlc {
            id: 0x181,
            expected: 2,
            got: 3
        })
    );
    // 200 N m on a 150 N m sensor.
    let raw = 20_000i16.to_le_bytes();
    assert!(matches!(
        c.decode(&CanFrame::new(0x181, &raw)),
        Err(DecodeError::OutOfRange { id: 0x181, .. })
    ));
    assert!(matches!(
        c.decode(&CanFrame::new(0x210, &[7, 0, 0])),
        Err(DecodeError::OutOfRange { .. })
    ));
    let mut bad = CanFrame::new(0x181, &[0; 2]);
    bad.dlc = 15;
    assert!(matches!(c.decode(&bad), Err(DecodeError::WrongDlc { .. })));
    let mut n = ErrorCounters::default();
    n.count(&c.decode(&bad).unwrap_err());
    n.count(&c.decode(&CanFrame::new(0x7FF, &[])).unwrap_err());
    assert_eq!((n.wrong_dlc, n.unknown_id, n.total()), (1, 1, 2));
}

#[test]
fn unencodable_values_are_refused() {
    let c = Codec::new(&table());
    assert_eq!(
        c.encode(&Signal::TorqueLeft { nm: f64::NAN }),
        Err(EncodeError::NonFinite)
    );
    assert!(matches!(
        c.encode(&Signal::MotorLeft { nm: 1e6, tick: 0 }),
        Err(EncodeError::OutOfRange { .. })
    ));
}

#[test]
fn a_bad_command_becomes_the_safe_command() {
    let c = Codec::new(&table());
    let mut e = ErrorCounters::default();
    let cmd = MotorCommand {
        tau_m_left_nm: f64::INFINITY,
        tau_m_right_nm: 5.0,
        ..Default::default()
    };
    let mut a = CommandAssembler::default();
    for f in command_frames(&c, &cmd, &mut e) {
        assert!(a.accept(&c.decode(&f).unwrap()));
    }
    let d = a.take().unwrap();
    assert_eq!((d.tau_nm, d.brake), ([0.0, 0.0], true));
    assert_eq!(e.unencodable, 1);
}

#[test]
fn sensor_frames_assemble_into_the_same_sample() {
    let c = Codec::new(&table());
    let s = SensorSample {
        tau_h_left_nm: 12.35,
        tau_h_right_nm: -3.2,
        incl1_rad: 4.01f64.to_radians(),
        incl2_rad: 3.99f64.to_radians(),
        encoder_left_counts: 1000,
        encoder_right_counts: -1000,
        status: SensorStatus::ALL,
        ..Default::default()
    };
    let mut e = ErrorCounters::default();
    let mut a = SensorAssembler::default();
    a.begin(5, 50);
    for f in sensor_frames(&c, &s, &mut e).into_iter().flatten() {
        assert!(a.accept(&c.decode(&f).unwrap()));
        assert!(!a.accept(&Signal::Sync { tick: 0 }));
    }
    assert!(a.is_complete());
    let out = a.sample();
    assert_eq!(out.header.tick, 5);
    assert_eq!(out.encoder_right_counts, -1000);
    assert!((out.incl1_rad - s.incl1_rad).abs() < 1e-9);
    // Next cycle with the right inclinometer lost: it keeps its value, its bit is clear.
    a.begin(6, 60);
    let frames = sensor_frames(&c, &s, &mut e);
    for f in frames.iter().take(5).flatten() {
        a.accept(&c.decode(f).unwrap());
    }
    assert!(!a.is_complete());
    assert!(!a.sample().status.contains(SensorStatus::INCL2));
    assert_eq!(a.sample().incl2_rad, out.incl2_rad);
}

#[test]
fn a_late_sensor_frame_is_recognised_and_never_enters_the_next_cycle() {
    let c = Codec::new(&table());
    let s = SensorSample {
        tau_h_left_nm: 12.35,
        status: SensorStatus::ALL,
        ..Default::default()
    };
    let mut e = ErrorCounters::default();
    let frames = sensor_frames(&c, &s, &mut e);
    let mut g = Gateway::new(c);
    let _ = g.sync(7, 70);
    let late = frames.iter().flatten().next().unwrap();
    assert!(g.on_late_frame(late), "a torque frame is a sensor frame");
    let sync = c.encode(&Signal::Sync { tick: 8 }).unwrap();
    assert!(!g.on_late_frame(&sync), "SYNC is not");
    let junk = CanFrame::new(0x7FF, &[0; 8]);
    assert!(!g.on_late_frame(&junk));
    assert_eq!(g.errors().total(), 1, "a bad late frame is still counted");
    // The cycle that follows starts empty: nothing late was taken for it.
    let _ = g.sync(9, 90);
    assert!(g.sample().status.is_empty());
}

#[test]
fn command_frames_of_different_ticks_do_not_combine() {
    let mut a = CommandAssembler::default();
    a.accept(&Signal::MotorLeft { nm: 1.0, tick: 1 });
    a.accept(&Signal::MotorRight { nm: 1.0, tick: 2 });
    a.accept(&Signal::Brake {
        engaged: false,
        tick: 2,
    });
    assert_eq!(a.take(), None);
    a.accept(&Signal::MotorLeft { nm: 1.0, tick: 2 });
    assert_eq!(a.take().map(|d| d.tick), Some(2));
}

#[test]
fn table_validation_names_the_frame_at_fault() {
    let mut t = table();
    t.incl2.id = t.incl1.id;
    assert_eq!(t.validate().unwrap_err().0, "can.frames.incl2.id");
    let mut t = table();
    t.brake.dlc = 8;
    assert_eq!(t.validate().unwrap_err().0, "can.frames.brake.dlc");
    let mut t = table();
    t.torque_left.range = 400.0;
    assert_eq!(t.validate().unwrap_err().0, "can.frames.torque_left.range");
    assert!(table().validate().is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

    /// Any frame whatever: decoded or rejected, never a panic; and a decoded
    /// frame re-encodes to the same bytes.
    #[test]
    fn any_frame_decodes_or_is_rejected(id in prop_oneof![0u32..0x800, Just(0x181u32), Just(0x210u32), any::<u32>()],
                                        dlc in 0u8..=255, data in any::<[u8; 8]>()) {
        let c = Codec::new(&table());
        let f = CanFrame { id, dlc, _reserved: [0; 3], data };
        if let Ok(sig) = c.decode(&f) {
            let again = c.encode(&sig).unwrap();
            prop_assert_eq!(again.payload(), f.payload());
        }
    }
}
