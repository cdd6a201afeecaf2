use super::*;
use msgs::{CanFrame, MotorCommand, SensorSample, SensorStatus};
use proptest::prelude::*;

/// The shipped `[can]` of `config/chair.toml` (never a copy).
fn params() -> CanParams {
    #[derive(serde::Deserialize)]
    struct Shipped {
        can: CanParams,
    }
    let shipped: Shipped = toml::from_str(include_str!("../../../config/chair.toml"))
        .expect("config/chair.toml has a [can] table");
    shipped.can
}

/// The shipped bus's codec at 100 Hz for a controller sending up to 40 N m.
fn codec() -> Codec {
    Codec::new(shipped_bus(), &params(), 100.0, 40.0).expect("the shipped bus fits")
}

#[test]
fn every_signal_round_trips_at_the_buses_resolution() {
    let c = codec();
    let signals = [
        Signal::Sync { counter: 240 },
        Signal::Time { tick: 123_456_789 },
        Signal::TorqueLeft { nm: -12.34 },
        Signal::TorqueRight { nm: 149.99 },
        Signal::DriveLeft {
            statusword: 0x0027,
            torque_nm: -39.99,
            counts: -7,
        },
        Signal::DriveRight {
            statusword: 0x0008,
            torque_nm: 50.0,
            counts: i32::MAX,
        },
        Signal::VelocityLeft {
            counts_per_s: -3000,
        },
        Signal::Incl1 {
            rad: 4.0f64.to_radians(),
        },
        Signal::Incl2 {
            rad: -0.5f64.to_radians(),
        },
        Signal::CommandLeft {
            controlword: 0x000F,
            nm: 39.99,
        },
        Signal::CommandRight {
            controlword: 0x0002,
            nm: -40.0,
        },
        Signal::Brake { engaged: true },
        Signal::Brake { engaged: false },
    ];
    for s in signals {
        let f = c.encode(&s).unwrap();
        let back = c.decode(&f).unwrap();
        match (s, back) {
            (Signal::Incl1 { rad: a }, Signal::Incl1 { rad: b })
            | (Signal::Incl2 { rad: a }, Signal::Incl2 { rad: b }) => {
                assert!((a - b).abs() < 1e-9)
            }
            (Signal::TorqueLeft { nm: a }, Signal::TorqueLeft { nm: b })
            | (Signal::TorqueRight { nm: a }, Signal::TorqueRight { nm: b }) => {
                assert!((a - b).abs() <= 0.005 + 1e-12)
            }
            (a, b) => assert_eq!(a, b),
        }
    }
}

/// The bytes on the wire, as the descriptions map them.
#[test]
fn frames_are_the_pdos_the_descriptions_map() {
    let c = codec();
    let f = c
        .encode(&Signal::CommandLeft {
            controlword: 0x000F,
            nm: 12.34,
        })
        .unwrap();
    assert_eq!(
        (f.id, f.payload()),
        (0x201, &[0x0F, 0x00, 0xD2, 0x04][..]),
        "RPDO 1 of node 1: controlword, 1234 per mille of 10 N m"
    );
    let f = c.encode(&Signal::Brake { engaged: true }).unwrap();
    assert_eq!(
        (f.id, f.payload()),
        (0x231, &[0x00][..]),
        "output off: engaged"
    );
    let f = c
        .encode(&Signal::DriveRight {
            statusword: 0x0027,
            torque_nm: -1.0,
            counts: 256,
        })
        .unwrap();
    assert_eq!(
        (f.id, f.payload()),
        (0x182, &[0x27, 0x00, 0x9C, 0xFF, 0x00, 0x01, 0x00, 0x00][..])
    );
    let f = c
        .encode(&Signal::Incl2 {
            rad: 2.5f64.to_radians(),
        })
        .unwrap();
    assert_eq!(
        (f.id, f.payload()),
        (0x192, &[0xFA, 0x00][..]),
        "250 x 0.01 deg"
    );
    let f = c.encode(&Signal::TorqueLeft { nm: -5.67 }).unwrap();
    assert_eq!((f.id, f.payload()), (0x1A1, &(-567i16).to_le_bytes()[..]));
    // SYNC with its counter, TIME as ms after midnight and days.
    assert_eq!(
        c.encode(&Signal::Sync { counter: 7 }).unwrap().payload(),
        [7]
    );
    // A day and 10 ms in: 10 ms after midnight of day 1.
    let f = c.encode(&Signal::Time { tick: 8_640_001 }).unwrap();
    assert_eq!((f.id, f.payload()), (0x100, &[10, 0, 0, 0, 1, 0][..]));
    assert_eq!(sync_counter(0, 240), 1);
    assert_eq!(sync_counter(239, 240), 240);
    assert_eq!(sync_counter(240, 240), 1);
    assert_eq!(sync_counter(240, 0), 0, "no counter");
}

#[test]
fn decoding_is_strict() {
    let c = codec();
    let wrong = CanFrame::new(0x1A1, &[0, 0, 0]);
    assert!(matches!(
        c.decode(&wrong),
        Err(DecodeError::WrongDlc {
            expected: 2,
            got: 3,
            ..
        })
    ));
    let beyond = CanFrame::new(0x1A1, &20_000i16.to_le_bytes());
    assert!(
        matches!(c.decode(&beyond), Err(DecodeError::OutOfRange { .. })),
        "200 N m"
    );
    let steep = CanFrame::new(0x191, &5_000i16.to_le_bytes());
    assert!(
        matches!(c.decode(&steep), Err(DecodeError::OutOfRange { .. })),
        "50 deg"
    );
    assert!(matches!(
        c.decode(&CanFrame::new(0x080, &[0])),
        Err(DecodeError::OutOfRange { .. })
    ));
    assert!(matches!(
        c.decode(&CanFrame::new(0x080, &[241])),
        Err(DecodeError::OutOfRange { .. })
    ));
    assert!(matches!(
        c.decode(&CanFrame::new(0x080, &[])),
        Err(DecodeError::WrongDlc { .. })
    ));
    assert!(matches!(
        c.decode(&CanFrame::new(0x231, &[2])),
        Err(DecodeError::OutOfRange { .. })
    ));
    assert!(matches!(
        c.decode(&CanFrame::new(0x7FF, &[])),
        Err(DecodeError::UnknownId { id: 0x7FF })
    ));
    // A device's heartbeat, an EMCY, an SDO answer: the stack's, not errors.
    for id in [0x711, 0x081, 0x5A1] {
        assert_eq!(
            c.decode(&CanFrame::new(id, &[5])),
            Ok(Signal::Service { id })
        );
    }
    assert!(
        matches!(
            c.decode(&CanFrame::new(0x001, &[0; 8])),
            Err(DecodeError::UnknownId { .. })
        ),
        "a babbling node's frames are no service"
    );
    // The drives accept at most their max torque (0x6072: 50 N m).
    let over = CanFrame::new(0x201, &[0x0F, 0, 0x89, 0x13]);
    assert!(
        matches!(c.decode(&over), Err(DecodeError::OutOfRange { .. })),
        "50.01 N m"
    );
}

#[test]
fn unencodable_values_are_refused() {
    let c = codec();
    assert_eq!(
        c.encode(&Signal::TorqueLeft { nm: f64::NAN }),
        Err(EncodeError::NonFinite)
    );
    assert!(matches!(
        c.encode(&Signal::CommandLeft {
            controlword: 0x0F,
            nm: 50.5
        }),
        Err(EncodeError::OutOfRange { .. })
    ));
}

#[test]
fn a_bad_command_becomes_the_safe_command() {
    let c = codec();
    let mut e = ErrorCounters::default();
    let cmd = MotorCommand {
        tau_m_left_nm: f64::INFINITY,
        tau_m_right_nm: 5.0,
        ..Default::default()
    };
    let mut a = CommandAssembler::default();
    for f in command_frames(&c, &cmd, [0x0F; 2], &mut e) {
        assert!(a.accept(&c.decode(&f).unwrap()));
    }
    let d = a.take().unwrap();
    assert_eq!((d.tau_nm, d.brake), ([0.0, 0.0], true));
    assert_eq!(e.unencodable, 1);
}

#[test]
fn sensor_frames_assemble_into_the_same_sample() {
    let c = codec();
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
    for f in sensor_frames(&c, &s, Default::default(), &mut e)
        .into_iter()
        .flatten()
    {
        assert!(a.accept(&c.decode(&f).unwrap()));
        assert!(!a.accept(&Signal::Sync { counter: 1 }));
    }
    assert!(a.is_complete());
    let out = a.sample();
    assert_eq!(out.header.tick, 5);
    assert_eq!(out.encoder_right_counts, -1000);
    assert!((out.incl1_rad - s.incl1_rad).abs() < 1e-9);
    // Next cycle with the right inclinometer lost: it keeps its value, its bit is clear.
    a.begin(6, 60);
    let frames = sensor_frames(&c, &s, Default::default(), &mut e);
    for f in frames.iter().take(5).flatten() {
        a.accept(&c.decode(f).unwrap());
    }
    assert!(!a.is_complete());
    assert!(!a.sample().status.contains(SensorStatus::INCL2));
    assert_eq!(a.sample().incl2_rad, out.incl2_rad);
}

#[test]
fn a_late_sensor_frame_is_recognised_and_never_enters_the_next_cycle() {
    let c = codec();
    let s = SensorSample {
        tau_h_left_nm: 12.35,
        status: SensorStatus::ALL,
        ..Default::default()
    };
    let mut e = ErrorCounters::default();
    let frames = sensor_frames(&c, &s, Default::default(), &mut e);
    let mut g = Gateway::new(c.clone());
    let _ = g.sync(7, 70);
    let late = frames.iter().flatten().next().unwrap();
    assert!(g.on_late_frame(late), "a torque PDO is a sensor frame");
    let sync = c.encode(&Signal::Sync { counter: 9 }).unwrap();
    assert!(!g.on_late_frame(&sync), "SYNC is not");
    let junk = CanFrame::new(0x7FF, &[0; 8]);
    assert!(!g.on_late_frame(&junk));
    assert_eq!(g.errors().total(), 1, "a bad late frame is still counted");
    // The cycle that follows starts empty: nothing late was taken for it.
    let _ = g.sync(8, 80);
    assert!(!g.sample().status.intersects(SensorStatus::ALL));
}

/// io's side of a drive fault: the statusword says Fault, so the command's
/// torque does not go out (zero, the brake as io decides), the other drive
/// is quick stopped, and the sample tells which actuators cannot act.
#[test]
fn the_gateway_drives_only_while_every_actuator_can_act() {
    use canopen::cia402::{State, controlword as cw};
    let c = codec();
    let mut g = Gateway::new(c.clone());
    let mut e = ErrorCounters::default();
    let cmd = MotorCommand {
        tau_m_left_nm: 5.0,
        tau_m_right_nm: 6.0,
        ..Default::default()
    };
    let decoded = |frames: [CanFrame; 3]| frames.map(|f| c.decode(&f).unwrap());
    let mut cycle = |g: &mut Gateway, tick: u64, left: State| {
        let _ = g.sync(tick, tick * 10_000_000);
        let s = SensorSample {
            status: SensorStatus::ALL,
            ..Default::default()
        };
        let drives = [left, State::OperationEnabled].map(|st| DriveStatus {
            statusword: st.statusword(),
            torque_nm: 0.0,
        });
        for f in sensor_frames(&c, &s, drives, &mut e).into_iter().flatten() {
            g.on_frame(&f);
        }
        let sample = g.sample();
        (sample, decoded(g.command_frames(Some(&cmd), false, false)))
    };
    let (sample, frames) = cycle(&mut g, 1, State::OperationEnabled);
    assert!(sample.status.contains(SensorStatus::HEALTHY));
    assert_eq!(
        frames[0],
        Signal::CommandLeft {
            controlword: cw::ENABLE_OPERATION,
            nm: 5.0
        }
    );
    let (sample, frames) = cycle(&mut g, 2, State::Fault);
    assert!(!sample.status.contains(SensorStatus::DRIVE_LEFT));
    assert!(sample.status.contains(SensorStatus::DRIVE_RIGHT));
    assert_eq!(
        frames,
        [
            Signal::CommandLeft {
                controlword: cw::DISABLE_VOLTAGE,
                nm: 0.0
            },
            Signal::CommandRight {
                controlword: cw::QUICK_STOP,
                nm: 0.0
            },
            Signal::Brake { engaged: false },
        ],
        "moving on level ground: io's fallback coasts"
    );
    assert_eq!(
        g.take_events()
            .iter()
            .map(|e| e.to_string())
            .collect::<Vec<_>>(),
        ["drive_left: drive in Fault"]
    );
}

#[test]
fn the_gateway_sends_time_before_a_sync_only_where_the_ticks_do_not_follow_on() {
    let c = codec();
    let mut g = Gateway::new(c.clone());
    let kinds = |frames: [Option<CanFrame>; 2]| -> Vec<Signal> {
        frames
            .iter()
            .flatten()
            .map(|f| c.decode(f).unwrap())
            .collect()
    };
    assert_eq!(
        kinds(g.sync(500, 0)),
        [Signal::Time { tick: 500 }, Signal::Sync { counter: 21 }],
        "io's first cycle"
    );
    assert_eq!(kinds(g.sync(501, 0)), [Signal::Sync { counter: 22 }]);
    assert_eq!(
        kinds(g.sync(900, 0)),
        [Signal::Time { tick: 900 }, Signal::Sync { counter: 181 }],
        "skipped ticks"
    );
}

#[test]
fn command_pdos_combine_within_a_period_only() {
    let mut a = CommandAssembler::default();
    a.accept(&Signal::CommandLeft {
        controlword: 0x0F,
        nm: 1.0,
    });
    a.accept(&Signal::Brake { engaged: false });
    a.on_sync();
    a.accept(&Signal::CommandRight {
        controlword: 0x0F,
        nm: 2.0,
    });
    assert_eq!(a.take(), None, "the left one was the last period's");
    a.accept(&Signal::CommandLeft {
        controlword: 0x0F,
        nm: 3.0,
    });
    a.accept(&Signal::Brake { engaged: true });
    assert_eq!(
        a.take(),
        Some(DriveCommand {
            tau_nm: [3.0, 2.0],
            brake: true
        })
    );
}

#[test]
fn a_bus_that_does_not_fit_the_chair_is_told_why() {
    let p = params();
    let mut bus = shipped_bus().clone();
    bus.nodes.retain(|n| n.name != "incl2");
    assert_eq!(
        Codec::new(&bus, &p, 100.0, 40.0).unwrap_err(),
        "the bus has no device incl2 (the chair needs it)"
    );
    let wide = CanParams {
        torque_range_nm: 400.0,
        ..p.clone()
    };
    assert_eq!(
        Codec::new(shipped_bus(), &wide, 100.0, 40.0).unwrap_err(),
        "can.torque_range_nm = 400 exceeds what torque_left carries (327.67)"
    );
    assert_eq!(
        Codec::new(shipped_bus(), &p, 100.0, 60.0).unwrap_err(),
        "safety.motor_torque_max_nm = 60 exceeds what drive_left accepts (max torque 0x6072: 50 N m)"
    );
}

/// Issue 34, deviation 6: the torque scale the drive said at boot (0x6076,
/// 0x6072 read over SDO) is the one commands are sent in, not its file's.
#[test]
fn commands_go_in_the_scale_the_drive_said_at_boot() {
    let c = codec();
    let command = |c: &Codec| {
        let f = c
            .encode(&Signal::CommandRight {
                controlword: 0x0F,
                nm: 10.0,
            })
            .unwrap();
        i16::from_le_bytes([f.payload()[2], f.payload()[3]])
    };
    assert_eq!(command(&c), 1000, "10 N m at the file's 0.01 N m per mille");
    let mut bus = shipped_bus().clone();
    let o = |index| canopen::sdo::Object { index, sub: 0 };
    let right = bus
        .nodes
        .iter_mut()
        .find(|n| n.name == "drive_right")
        .unwrap();
    right.device.set_read(o(0x6076), 20_000).unwrap();
    right.device.set_read(o(0x6072), 2_500).unwrap();
    let rescaled = c.rescaled(&bus).unwrap();
    assert_eq!(
        command(&rescaled),
        500,
        "a 20 N m rated drive: 0.02 N m per mille"
    );
    // Its max torque then 50 N m still; at 1500 per mille 30 N m: below
    // what the controller sends, refused.
    let right = bus
        .nodes
        .iter_mut()
        .find(|n| n.name == "drive_right")
        .unwrap();
    right.device.set_read(o(0x6072), 1_500).unwrap();
    assert_eq!(
        c.rescaled(&bus).unwrap_err(),
        "safety.motor_torque_max_nm = 40 exceeds what drive_right accepts (max torque 0x6072: 30 N m)"
    );
}

/// Issue 34, deviation 1: a bus whose SYNCs carry no counter (its devices
/// have no 0x1019) sends and takes SYNCs of no bytes.
#[test]
fn a_bus_without_a_sync_counter_sends_empty_syncs() {
    let mut bus = shipped_bus().clone();
    bus.sync_counter_overflow = 0;
    let c = Codec::new(&bus, &params(), 100.0, 40.0).unwrap();
    assert_eq!(c.sync_counter(17), 0);
    let f = c.encode(&Signal::Sync { counter: 0 }).unwrap();
    assert_eq!((f.id, f.dlc), (0x080, 0));
    assert_eq!(c.decode(&f), Ok(Signal::Sync { counter: 0 }));
    assert!(c.decode(&CanFrame::new(0x080, &[1])).is_err());
    assert!(c.encode(&Signal::Sync { counter: 3 }).is_err());
    assert!(codec().decode(&f).is_err(), "the shipped bus has a counter");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

    /// Any frame whatever: decoded or rejected, never a panic; and a decoded
    /// frame (but TIME, whose ms are rounded to the tick) re-encodes to the same bytes.
    #[test]
    fn any_frame_decodes_or_is_rejected(id in prop_oneof![0u32..0x800, Just(0x181u32), Just(0x201u32), Just(0x231u32), any::<u32>()],
                                        dlc in 0u8..=255, data in any::<[u8; 8]>()) {
        let c = codec();
        let f = CanFrame { id, dlc, _reserved: [0; 3], data };
        if let Ok(sig) = c.decode(&f)
            && !matches!(sig, Signal::Time { .. } | Signal::Service { .. })
        {
            let again = c.encode(&sig).unwrap();
            prop_assert_eq!(again.payload(), f.payload());
        }
    }
}
