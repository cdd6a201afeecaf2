use super::*;
use crate::scenario::RoadParams;
use crate::testutil::chair_config;
use crate::user::NoUser;

/// A constant push on both rims.
struct Push(f64);
impl Human for Push {
    fn torque(&mut self, _t: f64, _v: f64) -> [f64; 2] {
        [self.0 / 2.0; 2]
    }
    fn hands_on(&self) -> bool {
        self.0 != 0.0
    }
}

fn plant(points: Vec<[f64; 2]>) -> Plant {
    let cfg = chair_config();
    Plant::new(
        &cfg.chair,
        [&cfg.sensors.incl1, &cfg.sensors.incl2],
        Road::new(&RoadParams::grades(points)).unwrap(),
        0.01,
    )
    .unwrap()
}

fn run(p: &mut Plant, human: &mut dyn Human, input: DriveInput, seconds: f64) {
    p.start(human);
    for _ in 0..(seconds * 100.0).round() as usize {
        p.advance(input, human);
    }
}

#[test]
fn steady_speed_on_level_ground_follows_eq_2() {
    let mut p = plant(vec![[0.0, 0.0]]);
    // tau = K R v + M R g mu at steady state.
    let tau = 40.0;
    // Twenty time constants M/K of the shipped chair.
    let c = chair_config().chair;
    run(
        &mut p,
        &mut Push(tau),
        DriveInput::default(),
        20.0 * c.mass_kg / c.viscous_nspm,
    );
    let expected =
        (tau / c.wheel_radius_m - c.mass_kg * c.gravity_mps2 * c.rolling_mu) / c.viscous_nspm;
    assert!(
        (p.state().v_mps - expected).abs() < 1e-6,
        "{}",
        p.state().v_mps
    );
}

#[test]
fn motor_torque_adds_to_human_torque() {
    let mut a = plant(vec![[0.0, 0.0]]);
    let mut b = plant(vec![[0.0, 0.0]]);
    run(&mut a, &mut Push(40.0), DriveInput::default(), 3.0);
    let half = DriveInput {
        tau_m_nm: [10.0, 10.0],
        brake: false,
    };
    run(&mut b, &mut Push(20.0), half, 3.0);
    assert!((a.state().x_m - b.state().x_m).abs() < 1e-9);
}

#[test]
fn on_a_slope_without_torque_the_chair_rolls_down_at_the_predicted_rate() {
    let mut p = plant(vec![[0.0, 4.0]]);
    run(&mut p, &mut NoUser, DriveInput::default(), 0.1);
    let th = 4f64.to_radians();
    let a0 = -9.81 * (th.sin() - 0.01 * th.cos());
    // Over 0.1 s viscous friction barely acts: v ~ a0 t.
    assert!(
        (p.state().v_mps - a0 * 0.1).abs() < 0.01 * a0.abs(),
        "{}",
        p.state().v_mps
    );
}

#[test]
fn rolling_friction_holds_a_stopped_chair_and_never_pushes_it_backwards() {
    // 0.3 degrees: gravity below rolling friction (mu = 0.01 ~ 0.57 degrees).
    let mut p = plant(vec![[0.0, 0.3]]);
    run(&mut p, &mut NoUser, DriveInput::default(), 5.0);
    assert_eq!(p.state().x_m, 0.0);
    // A coasting chair on level ground stops and stays stopped.
    let mut p = plant(vec![[0.0, 0.0]]);
    run(&mut p, &mut Push(60.0), DriveInput::default(), 2.0);
    let mut min_v = f64::MAX;
    let mut none = NoUser;
    for _ in 0..1000 {
        p.advance(DriveInput::default(), &mut none);
        min_v = min_v.min(p.state().v_mps);
    }
    assert_eq!(p.state().v_mps, 0.0);
    assert!(min_v >= 0.0);
}

#[test]
fn the_brake_holds_on_a_slope_and_cuts_motor_torque() {
    let mut p = plant(vec![[0.0, 6.0]]);
    let input = DriveInput {
        tau_m_nm: [30.0, 30.0],
        brake: true,
    };
    run(&mut p, &mut NoUser, input, 3.0);
    assert_eq!(p.state().x_m, 0.0);
    assert_eq!(p.state().tau_m_nm, [0.0, 0.0]);
    // A non-finite command is treated as garbage: brake, no torque.
    let garbage = DriveInput {
        tau_m_nm: [f64::NAN, 1.0],
        brake: false,
    };
    p.advance(garbage, &mut NoUser);
    assert!(p.state().brake);
    assert_eq!(p.state().tau_m_nm, [0.0, 0.0]);
}

#[test]
fn a_harder_left_push_turns_the_chair_right() {
    let mut p = plant(vec![[0.0, 0.0]]);
    struct Left;
    impl Human for Left {
        fn torque(&mut self, _t: f64, _v: f64) -> [f64; 2] {
            [25.0, 15.0]
        }
        fn hands_on(&self) -> bool {
            true
        }
    }
    run(&mut p, &mut Left, DriveInput::default(), 5.0);
    let s = p.state();
    assert!(s.yaw_rad < -0.1, "yaw {}", s.yaw_rad);
    assert!(s.world_y_m < 0.0);
    // Steady yaw rate: D w = (W/2) (tau_R - tau_L) / R.
    let expected = 0.28 * (15.0 - 25.0) / 0.3 / 10.0;
    assert!((s.yaw_rate_radps - expected).abs() < 1e-3);
}

#[test]
fn the_chair_pitches_with_the_road_and_with_its_heading() {
    let mut p = plant(vec![[0.0, 0.0], [1.0, 0.0], [1.5, 4.0]]);
    run(&mut p, &mut Push(60.0), DriveInput::default(), 6.0);
    assert!(p.state().world_x_m > 1.5);
    assert!((p.state().slope_rad - 4f64.to_radians()).abs() < 1e-9);
}

#[test]
fn inclinometer_reads_the_slope_at_rest() {
    let p = plant(vec![[0.0, 3.0]]);
    let y = p.inclinometer_outputs();
    assert!((y[0] - 3f64.to_radians()).abs() < 1e-9);
    assert!((y[1] - 3f64.to_radians()).abs() < 1e-9);
}

#[test]
fn longitudinal_step_is_exact_for_constant_force_and_stops_at_zero() {
    // m v' = f - k v from rest: v(t) = f/k (1 - e^{-k t/m}).
    let s = longitudinal_step(90.0, 120.0, 100.0, 0.0, 0.0, 0.5);
    assert!((s.v - 100.0 / 120.0 * (1.0 - (-120.0f64 * 0.5 / 90.0).exp())).abs() < 1e-12);
    // A slow chair braking hard stops at zero rather than reversing.
    let s = longitudinal_step(90.0, 120.0, 0.0, 500.0, 0.01, 0.01);
    assert_eq!(s.v, 0.0);
    assert!(s.dx >= 0.0);
    // A speed of numerical noise the wrong way does not cost a strong push
    // its step (the reference after a resync lost a whole tick of it).
    let from_rest = longitudinal_step(90.0, 120.0, 233.0, 8.8, 0.0, 0.01);
    let s = longitudinal_step(90.0, 120.0, 233.0, 8.8, -2e-14, 0.01);
    assert!(from_rest.v > 0.02);
    assert!(
        (s.v - from_rest.v).abs() < 1e-9,
        "{} vs {}",
        s.v,
        from_rest.v
    );
}

/// The largest pitch of an active setup's frame (d 0.108 m) rolling over
/// a lip of `rise_m` pushed by `push_nm`, and its speed on reaching it.
fn over_a_lip(rise_m: f64, push_nm: f64) -> (f64, f64) {
    let cfg = chair_config();
    let mut road = RoadParams::grades(vec![[0.0, 0.0]]);
    road.lips = vec![[5.0, rise_m]];
    let mut chair = cfg.chair.clone();
    chair.setup.com_ahead_of_axle_m = 0.108;
    let mut p = Plant::new(
        &chair,
        [&cfg.sensors.incl1, &cfg.sensors.incl2],
        Road::new(&road).unwrap(),
        0.01,
    )
    .unwrap()
    .with_tip(&chair.setup);
    p.start(&mut Push(push_nm));
    let (mut v, mut highest) = (0.0, 0.0f64);
    while p.state().world_x_m < 6.0 {
        p.advance(DriveInput::default(), &mut Push(push_nm));
        let s = p.state();
        if s.world_x_m < 4.5 {
            v = s.v_mps;
        }
        highest = highest.max(s.pitch_rad.to_degrees());
    }
    (highest, v)
}

#[test]
fn a_lip_at_walking_speed_bumps_the_front_and_it_lands() {
    // 2 cm at 1 m/s: a bump of a fraction of a degree (a rigid disc on
    // the edge would throw the frame up at 1 rad/s: over, for this setup).
    let (walking, v) = over_a_lip(0.02, 12.0);
    assert!((0.9..1.2).contains(&v), "{v}");
    assert!(walking > 0.05 && walking < 1.0, "{walking} deg");
    // Twice as fast, a bigger bump; it still lands.
    let (fast, v) = over_a_lip(0.02, 25.0);
    assert!(v > 1.8, "{v}");
    assert!(fast > walking && fast < 10.0, "{fast} deg");
    // Half a centimetre at a slow push: hardly anything.
    let (slow, v) = over_a_lip(0.005, 8.0);
    assert!(v < 0.7, "{v}");
    assert!(slow < 0.1, "{slow} deg");
}
