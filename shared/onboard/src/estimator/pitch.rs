//! A lifted front told from a change of road (issue 17) and from a road as
//! built (issue 33). The inclinometers sit on the frame, so with the front
//! casters up they read road + pitch: taken for road, the lift would ask
//! the controller for more uphill torque, which lifts the front further.
//! The road's slope changes only as the chair travels along it (at most
//! `road_curvature` per metre) or turns on it (at most `tan(turn_slope)`
//! per radian of heading), the frame's pitch also at rest: the slope
//! estimate is followed at that rate, and what it moves beyond is the
//! frame's pitch. Past `lift` the front is up: the road is held until the
//! pitch falls back to half of it (the casters landed: the lift was one),
//! or for at most `lift_max_s`. While the hands' torque alone lifts the
//! front from rest (by the setup: `expect_lift`), and for the frame's time
//! to land after, the road is held even rolling. The slope reported is the
//! reading itself unless the road is held: the follower's lag never reaches
//! the controller.
//!
//! A road as built breaks its grade at a crease: the casters roll onto the
//! ramp first and the frame turns by the break over the wheelbase, faster
//! per metre than a rounded road (a 15 degree break over 0.42 m is 36
//! degrees per metre), and a lip under the casters pitches the frame by
//! its rise over the wheelbase within centimetres. Such a rise is taken for
//! a lift at first; but a front that is up falls back within a fraction of
//! a second unless the hands hold it up (the motors give nothing forward
//! while it is seen up). So a lift the hands could not hold up, even with
//! the setup `setup_error_m` behind the measured one (`front_held`), that
//! has not landed within `land_s` and the readings' lag is the road after
//! all: the reading is taken for road at once, and the road follows a
//! grade break's rate (`max_break` over the wheelbase) for the next
//! wheelbase travelled, the rest of the break. Only a lift that landed
//! soon, before the chair had travelled half a wheelbase (a lip pitches the
//! frame until the rear wheels reach it, a wheelbase on), is told as one
//! (`landed`): what the safety layer may learn the setup from.

use crate::params::PitchParams;

/// The road under the chair and the frame's pitch off it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadAndPitch {
    /// The slope to report: the reading as it is, or while the front is up
    /// (or expected up) the road held from before.
    pub slope_rad: f64,
    /// The road followed along the path (rate-limited: for the detection).
    pub road_rad: f64,
    pub pitch_rad: f64,
    pub lifted: bool,
    /// A lift ended this tick with the casters landing soon after it
    /// began: it was one (`RoadPitch`'s doc).
    pub landed: bool,
}

/// What the torque on the wheels says of a lift (`RoadPitch::step`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiftTorque {
    /// The torque of the last `LIFT_SHOWS_WITHIN_S` could have lifted the
    /// front (a rise seen now may be a lift).
    pub could_lift: bool,
    /// The torque now could hold a lifted front up at the pitch seen.
    pub holds: bool,
}

impl LiftTorque {
    /// Either way: a lift is possible and held (the rules of a rounded
    /// road alone).
    pub const ANY: Self = Self {
        could_lift: true,
        holds: true,
    };
}

/// A lift being seen: since when, from where, and for how many of its
/// ticks nothing the hands did explained it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lift {
    ticks: u32,
    onset_m: f64,
    unexplained_ticks: u32,
    /// Told by the rear wheels' grade (eq. (2)) rather than by the road's
    /// rate: never taught from.
    by_rear_grade: bool,
}

impl Lift {
    /// A lift seen first this tick at `onset_m`.
    fn begun(onset_m: f64, by_rear_grade: bool) -> Self {
        Self {
            ticks: 1,
            onset_m,
            unexplained_ticks: 0,
            by_rear_grade,
        }
    }
}

#[derive(Debug, Clone)]
pub struct RoadPitch {
    curvature_rad_per_m: f64,
    turn_rad_per_rad: f64,
    drift_rad_per_tick: f64,
    lift_rad: f64,
    lift_max_ticks: u32,
    /// A grade break's rate over the wheelbase (rad/m), and the wheelbase.
    break_rad_per_m: f64,
    base_m: f64,
    /// Road slope, odometry position and heading of the last step (None:
    /// restart).
    last: Option<(f64, f64, f64)>,
    lift: Option<Lift>,
    /// Ticks left in which the hands may hold the front up (`expect_lift`).
    expected_ticks: u32,
    land_ticks: u32,
    /// Ticks the lift has been expected without a break, whether the
    /// reading rose off the road in them, and how long a rise may take to
    /// show (the inclinometers' and the slope filter's lag).
    expected_for_ticks: u32,
    rise_seen: bool,
    confirm_ticks: u32,
    /// A lift nothing explains for this long is the road's; one that lands
    /// within `lands_within_ticks` was one.
    unexplained_max_ticks: u32,
    lands_within_ticks: u32,
    /// Travel left over which the road follows a grade break's rate (m).
    break_left_m: f64,
    /// How far the rear wheels' grade by eq. (2) may be off (rad).
    rear_error_rad: f64,
}

/// The rear wheels' grade by eq. (2) is good to this (degrees): the
/// acceleration's noise, a mass 10 % off at 1 m/s^2 (0.6 degree), the
/// resistance's error and the lag of the filtered acceleration behind a
/// grade break (an assumption, set between 2.0, which reads a ramp's foot
/// as a lift on tip-iso-12-standard, and 3.0, which lets a lift on
/// tip-iso-12-active pass as road).
const REAR_GRADE_ERROR_DEG: f64 = 2.5;

/// A lift by hand is expected only from below this speed (`expect_lift`).
const EXPECT_BELOW_MPS: f64 = 0.3;

/// A lift shows on the slope estimate within this long (its lag behind the
/// frame: the inclinometers' dynamics and F_theta, about 0.15 s).
pub const LIFT_SHOWS_WITHIN_S: f64 = 0.25;

/// A lift that lands is told as one only if it lands within this long of
/// its onset (a real lift the hands do not hold falls in a fraction of a
/// second; one held longer is held by hand: no question of the setup).
const LANDS_WITHIN_S: f64 = 1.0;

impl RoadPitch {
    /// `land_s`: after the hands stop lifting the front (by the
    /// prediction), the frame's time to land. `base_m`: the wheelbase.
    pub fn new(p: &PitchParams, land_s: f64, t_s: f64, base_m: f64) -> Self {
        Self {
            curvature_rad_per_m: p.road_curvature_deg_per_m.to_radians(),
            turn_rad_per_rad: p.turn_slope_deg.to_radians().tan(),
            drift_rad_per_tick: p.drift_dps.to_radians() * t_s,
            lift_rad: p.lift_deg.to_radians(),
            lift_max_ticks: (p.lift_max_s / t_s).ceil() as u32,
            break_rad_per_m: p.max_break_deg.to_radians() / base_m.max(0.05),
            base_m,
            last: None,
            lift: None,
            expected_ticks: 0,
            land_ticks: (land_s / t_s).ceil() as u32,
            expected_for_ticks: 0,
            rise_seen: false,
            confirm_ticks: (LIFT_SHOWS_WITHIN_S / t_s).ceil() as u32,
            unexplained_max_ticks: ((land_s + LIFT_SHOWS_WITHIN_S) / t_s).ceil() as u32,
            lands_within_ticks: (LANDS_WITHIN_S / t_s).ceil() as u32,
            break_left_m: 0.0,
            rear_error_rad: REAR_GRADE_ERROR_DEG.to_radians(),
        }
    }

    /// The hands' torque alone lifts the front this tick, by the chair's
    /// setup (`dynamics::caster_load_n`): a rise of the inclinometers until
    /// it has landed is the frame's, not the road's, however fast the chair
    /// rolls (a wheelie rolls forward as it comes up).
    /// A lift by hand begins from rest or a crawl (a wheelie, a hard push
    /// off uphill): rolling faster than `EXPECT_BELOW_MPS`, a hard stroke
    /// is taken for one that does not lift (the user leans into it), and a
    /// ramp met then stays the road's.
    pub fn expect_lift(&mut self, speed_mps: f64) {
        if self.expected_ticks > 0 || speed_mps.abs() < EXPECT_BELOW_MPS {
            self.expected_ticks = self.land_ticks.max(1);
        }
    }

    /// The road under the chair as of the last step.
    pub fn road_rad(&self) -> Option<f64> {
        self.last.map(|(road, _, _)| road)
    }

    /// Forget the road (a filter restart: the slope estimate starts over).
    pub fn restart(&mut self) {
        self.last = None;
        self.lift = None;
        self.expected_ticks = 0;
        self.expected_for_ticks = 0;
        self.rise_seen = false;
        self.break_left_m = 0.0;
    }

    /// One tick: `slope_rad` the compensated slope (road + pitch),
    /// `position_m` and `heading_rad` the odometry. While `settling` (the
    /// estimator warming up) the slope is taken for road as it is.
    /// `torque`: whether the torque on the wheels lately could have lifted
    /// the front, and whether the torque now could hold a lifted front up
    /// (both by the setup's lower bound).
    /// `rear_grade_rad`: rolling back, the grade the rear wheels roll on
    /// (eq. (2)): the road is never above it by more than its error.
    pub fn step(
        &mut self,
        slope_rad: f64,
        position_m: f64,
        heading_rad: f64,
        settling: bool,
        torque: LiftTorque,
        rear_grade_rad: Option<f64>,
    ) -> RoadAndPitch {
        let mut landed = false;
        let front_held = torque.holds;
        let (road, holding) = match self.last {
            Some((road, last_position, last_heading)) if !settling => {
                let travelled = (position_m - last_position).abs();
                let turned = (heading_rad - last_heading).abs();
                // A rise nothing could have lifted the front by is the
                // road's at a grade break's rate; so is the rest of a
                // break after a lift taken for road.
                let on_break = if torque.could_lift {
                    travelled.min(self.break_left_m)
                } else {
                    travelled
                };
                self.break_left_m = (self.break_left_m - travelled).max(0.0);
                let allowed = self.curvature_rad_per_m * travelled
                    + self.break_rad_per_m * on_break
                    + self.turn_rad_per_rad * turned
                    + self.drift_rad_per_tick;
                let (road, holding) = self.follow(
                    road,
                    slope_rad,
                    allowed,
                    position_m,
                    front_held,
                    &mut landed,
                );
                match rear_grade_rad {
                    // Above what the rear wheels roll on: the frame pitched
                    // up off the road (rolling back, the rear wheels lead).
                    Some(rear) if road > rear + self.rear_error_rad => {
                        let road = rear + self.rear_error_rad;
                        if slope_rad - road > self.lift_rad && self.lift.is_none() {
                            self.lift = Some(Lift::begun(position_m, true));
                        }
                        (road, holding || self.lift.is_some())
                    }
                    _ => (road, holding),
                }
            }
            _ => {
                self.lift = None;
                (slope_rad, false)
            }
        };
        self.last = Some((road, position_m, heading_rad));
        RoadAndPitch {
            slope_rad: if holding { road } else { slope_rad },
            road_rad: road,
            pitch_rad: slope_rad - road,
            lifted: self.lift.is_some(),
            landed,
        }
    }

    /// The road followed one tick, and whether it holds the slope (the
    /// front up, or expected up).
    fn follow(
        &mut self,
        road: f64,
        slope_rad: f64,
        allowed_rad: f64,
        position_m: f64,
        front_held: bool,
        landed: &mut bool,
    ) -> (f64, bool) {
        if let Some(lift) = &mut self.lift {
            if slope_rad - road < 0.5 * self.lift_rad {
                *landed = !lift.by_rear_grade
                    && lift.ticks <= self.lands_within_ticks
                    && (position_m - lift.onset_m).abs() < 0.5 * self.base_m;
                self.lift = None;
                return (slope_rad, false);
            }
            // Counted over the whole lift, not since the hands last held
            // it: a crease under the casters read as a lift while pushing
            // was held across the strokes that followed, each of which
            // could have held a front up, and the hold gave nothing while
            // the chair rolled back 11 cm between them (ramps trial).
            if !front_held {
                lift.unexplained_ticks += 1;
            }
            if lift.unexplained_ticks >= self.unexplained_max_ticks {
                // Nothing holds it up and it has not come down: the road
                // rose under the casters (a crease, a lip). The rest of the
                // break follows at its rate.
                self.lift = None;
                self.break_left_m = self.base_m;
                return (slope_rad, false);
            }
            if lift.ticks >= self.lift_max_ticks {
                self.lift = None;
                return (slope_rad, false);
            }
            lift.ticks += 1;
            return (road, true);
        }
        // Expected up: the road holds. A push the prediction got wrong (a
        // user leaning forward, a setup more stable than configured) shows
        // no rise off the road within the readings' lag, and from then on
        // the road follows as ever.
        let expected = self.expected_ticks > 0;
        self.expected_ticks = self.expected_ticks.saturating_sub(1);
        if expected {
            self.expected_for_ticks += 1;
            self.rise_seen |= slope_rad - road > 0.25 * self.lift_rad;
        } else {
            self.expected_for_ticks = 0;
            self.rise_seen = false;
        }
        let hold = expected && (self.rise_seen || self.expected_for_ticks <= self.confirm_ticks);
        let allowed = if hold {
            self.drift_rad_per_tick
        } else {
            allowed_rad
        };
        let road = road + (slope_rad - road).clamp(-allowed, allowed);
        if slope_rad - road > self.lift_rad {
            self.lift = Some(Lift::begun(position_m, false));
        }
        (road, hold || self.lift.is_some())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> PitchParams {
        PitchParams {
            road_curvature_deg_per_m: 20.0,
            turn_slope_deg: 12.0,
            drift_dps: 0.5,
            lift_deg: 1.0,
            lift_max_s: 3.0,
            max_break_deg: 15.0,
        }
    }

    #[test]
    fn a_ramp_driven_onto_is_road_and_a_wheelie_at_rest_is_pitch() {
        let t_s = 0.01;
        let mut r = RoadPitch::new(&params(), 0.5, t_s, 0.42);
        r.step(0.0, 0.0, 0.0, true, LiftTorque::ANY, None);
        // Onto 8 deg over 0.5 m at 0.8 m/s: 16 deg/m, within the allowance.
        let mut x = 0.0;
        let mut last = r.step(0.0, x, 0.0, false, LiftTorque::ANY, None);
        for _ in 0..200 {
            x += 0.8 * t_s;
            let road = (16.0 * x).min(8.0).to_radians();
            last = r.step(road, x, 0.0, false, LiftTorque::ANY, None);
            assert!(!last.lifted, "{x} m: {last:?}");
            assert!(last.pitch_rad.abs() < 0.1f64.to_radians(), "{last:?}");
        }
        assert!((last.road_rad - 8f64.to_radians()).abs() < 1e-9);
        // At rest on it, the front comes up 10 deg in 0.4 s, held 2 s.
        let mut seen = 0;
        for k in 1..=240 {
            let pitch = (10.0 * (f64::from(k) / 40.0).min(1.0)).to_radians();
            last = r.step(
                8f64.to_radians() + pitch,
                x,
                0.0,
                false,
                LiftTorque::ANY,
                None,
            );
            seen += u32::from(last.lifted);
            // Reported: the road once the lift is seen, before that at most
            // the detection threshold off it.
            let off: f64 = if last.lifted { 0.05 } else { 1.0 };
            assert!(
                (last.slope_rad - 8f64.to_radians()).abs() <= off.to_radians(),
                "tick {k}: {last:?}"
            );
        }
        assert!(seen >= 230, "lifted {seen} of 240 ticks");
        assert!((last.pitch_rad - 10f64.to_radians()).abs() < 0.05f64.to_radians());
        // It lands: down again at once.
        last = r.step(8f64.to_radians(), x, 0.0, false, LiftTorque::ANY, None);
        assert!(!last.lifted, "{last:?}");
    }

    /// A crease under the casters taken for a lift while pushing: each
    /// later stroke could hold a front up, but only while it lasts. The
    /// ticks between strokes that nothing held it count together, and
    /// once they exceed the frame's time to land and the readings' lag the
    /// rise is the road's, though no one gap is that long.
    #[test]
    fn a_lift_nothing_holds_between_strokes_is_the_road_after_all() {
        let t_s = 0.01;
        let land_s = 0.25;
        let mut r = RoadPitch::new(&params(), land_s, t_s, 0.42);
        r.step(0.0, 0.0, 0.0, true, LiftTorque::ANY, None);
        let held = LiftTorque::ANY;
        let free = LiftTorque {
            could_lift: true,
            holds: false,
        };
        let rise = 3f64.to_radians();
        let last = r.step(rise, 0.0, 0.0, false, held, None);
        assert!(last.lifted);
        // Strokes of 0.3 s, gaps of 0.3 s (each shorter than land_s plus
        // the lag, 0.5 s), the chair at rest.
        let mut gone_at = None;
        for k in 0..300 {
            let torque = if (k / 30) % 2 == 0 { free } else { held };
            let last = r.step(rise, 0.0, 0.0, false, torque, None);
            if !last.lifted {
                gone_at = Some(k);
                break;
            }
        }
        let k = gone_at.expect("taken for road");
        let unexplained_ticks = ((land_s + LIFT_SHOWS_WITHIN_S) / t_s).ceil() as usize;
        // The first gap and most of the second.
        assert!(k < 2 * unexplained_ticks, "tick {k}");
    }

    #[test]
    fn a_lift_held_beyond_its_longest_is_taken_for_road() {
        let t_s = 0.01;
        let mut r = RoadPitch::new(&params(), 0.5, t_s, 0.42);
        r.step(0.0, 0.0, 0.0, true, LiftTorque::ANY, None);
        let step = 5f64.to_radians();
        let mut last = r.step(step, 0.0, 0.0, false, LiftTorque::ANY, None);
        assert!(last.lifted);
        for _ in 0..300 {
            last = r.step(step, 0.0, 0.0, false, LiftTorque::ANY, None);
        }
        assert!(!last.lifted, "{last:?}");
        assert_eq!(last.road_rad, step);
    }

    #[test]
    fn a_wheelie_rolling_forward_is_pitch_while_the_hands_lift() {
        let t_s = 0.01;
        let mut r = RoadPitch::new(&params(), 0.5, t_s, 0.42);
        r.step(4f64.to_radians(), 0.0, 0.0, true, LiftTorque::ANY, None);
        // From rest up 5 deg in 0.4 s, rolling on to 0.5 m/s: the road's
        // allowance would have taken most of it.
        let mut x = 0.0;
        let mut last = None;
        for k in 1..=40 {
            let v = 0.5 * f64::from(k) / 40.0;
            x += v * t_s;
            r.expect_lift(v);
            let pitch = (5.0 * f64::from(k) / 40.0).to_radians();
            last = Some(r.step(
                4f64.to_radians() + pitch,
                x,
                0.0,
                false,
                LiftTorque::ANY,
                None,
            ));
        }
        let last = last.unwrap();
        assert!(last.lifted, "{last:?}");
        assert!((last.slope_rad - 4f64.to_radians()).abs() < 0.05f64.to_radians());
        // Without the hands' prediction the same rise is mostly taken for road.
        let mut r = RoadPitch::new(&params(), 0.5, t_s, 0.42);
        r.step(4f64.to_radians(), 0.0, 0.0, true, LiftTorque::ANY, None);
        let mut x = 0.0;
        let mut road = 0.0;
        for k in 1..=40 {
            x += 0.5 * t_s;
            let pitch = (5.0 * f64::from(k) / 40.0).to_radians();
            road = r
                .step(
                    4f64.to_radians() + pitch,
                    x,
                    0.0,
                    false,
                    LiftTorque::ANY,
                    None,
                )
                .road_rad;
        }
        assert!(road > 6f64.to_radians(), "{}", road.to_degrees());
        // Predicted while rolling onto a ramp (a user leaning into hard
        // strokes): the road's.
        let mut r = RoadPitch::new(&params(), 0.5, t_s, 0.42);
        r.step(0.0, 0.0, 0.0, true, LiftTorque::ANY, None);
        let mut x = 0.0;
        let mut last = None;
        for _ in 0..100 {
            x += 0.5 * t_s;
            r.expect_lift(0.5);
            last = Some(r.step(
                (16.0 * x).min(8.0).to_radians(),
                x,
                0.0,
                false,
                LiftTorque::ANY,
                None,
            ));
        }
        let last = last.unwrap();
        assert!(!last.lifted, "{last:?}");
        assert!(last.pitch_rad.abs() < 0.5f64.to_radians(), "{last:?}");
    }

    #[test]
    fn a_dip_of_the_reading_at_rest_never_leaves_the_slope_reported_low() {
        // A chair held on 4 deg; a transient (a filter restart, a bad frame)
        // pulls the reading down 6 deg for 0.2 s, then it is back.
        let t_s = 0.01;
        let mut r = RoadPitch::new(&params(), 0.5, t_s, 0.42);
        let on = 4f64.to_radians();
        r.step(on, 0.0, 0.0, true, LiftTorque::ANY, None);
        for k in 0..100 {
            let reading = if (10..30).contains(&k) {
                on - 6f64.to_radians()
            } else {
                on
            };
            let e = r.step(reading, 0.0, 0.0, false, LiftTorque::ANY, None);
            if reading == on {
                assert!(
                    (e.slope_rad - on).abs() < 0.2f64.to_radians(),
                    "tick {k}: {e:?}"
                );
            }
        }
    }

    #[test]
    fn turning_on_the_spot_on_a_slope_is_road_and_a_lift_while_turning_is_pitch() {
        // On a 7 deg plane, facing 37 deg off its fall line, the chair turns
        // on the spot towards it at 27 deg/s: the slope ahead rises 0.5 deg
        // in 0.5 s without a metre travelled (trial steep, run 226).
        let t_s = 0.01;
        let mut r = RoadPitch::new(&params(), 0.5, t_s, 0.42);
        let plane = 7f64.to_radians();
        let ahead = |heading: f64| (plane.tan() * heading.cos()).atan();
        let mut heading = 37f64.to_radians();
        r.step(ahead(heading), 0.0, heading, true, LiftTorque::ANY, None);
        for _ in 0..100 {
            heading -= 27f64.to_radians() * t_s;
            let e = r.step(ahead(heading), 0.0, heading, false, LiftTorque::ANY, None);
            assert!(!e.lifted, "{e:?}");
            assert!((e.slope_rad - ahead(heading)).abs() < 1e-9, "{e:?}");
        }
        // Still turning, the front comes up 10 deg in 0.4 s: seen.
        let mut seen = false;
        for k in 1..=40 {
            heading -= 27f64.to_radians() * t_s;
            let pitch = (10.0 * f64::from(k) / 40.0).to_radians();
            seen |= r
                .step(
                    ahead(heading) + pitch,
                    0.0,
                    heading,
                    false,
                    LiftTorque::ANY,
                    None,
                )
                .lifted;
        }
        assert!(seen);
    }

    /// The frame's slope rolling at `v` onto a crease of `break_deg` (the
    /// frame turns by it over the 0.42 m wheelbase), from level ground.
    fn onto_a_crease(
        r: &mut RoadPitch,
        v: f64,
        break_deg: f64,
        torque: LiftTorque,
    ) -> (Vec<RoadAndPitch>, f64) {
        let t_s = 0.01;
        r.step(0.0, 0.0, 0.0, true, torque, None);
        let mut x = 0.0;
        let mut out = Vec::new();
        for _ in 0..300 {
            x += v * t_s;
            let frame = (break_deg * ((x - 0.5) / 0.42).clamp(0.0, 1.0)).to_radians();
            out.push(r.step(frame, x, 0.0, false, torque, None));
        }
        (out, x)
    }

    const NOTHING_LIFTS: LiftTorque = LiftTorque {
        could_lift: false,
        holds: false,
    };

    #[test]
    fn a_crease_nothing_could_lift_the_front_by_is_road() {
        // 15 degrees over the wheelbase is 36 degrees per metre, past the
        // 20 a rounded road may turn: at 1.4 m/s the torque on the wheels
        // could not have lifted the front, so the break's rate applies.
        let mut r = RoadPitch::new(&params(), 0.25, 0.01, 0.42);
        let (out, _) = onto_a_crease(&mut r, 1.4, 15.0, NOTHING_LIFTS);
        assert!(out.iter().all(|e| !e.lifted), "a lift seen on a crease");
        let last = out.last().unwrap();
        assert!((last.slope_rad - 15f64.to_radians()).abs() < 1e-9);
        // Where the torque could have lifted it, the same crease is first
        // taken for a lift: a rise a rounded road cannot make.
        let mut r = RoadPitch::new(&params(), 0.25, 0.01, 0.42);
        let (out, _) = onto_a_crease(&mut r, 1.4, 15.0, LiftTorque::ANY);
        assert!(out.iter().any(|e| e.lifted));
    }

    #[test]
    fn a_lift_nothing_holds_up_that_does_not_come_down_is_the_road_and_teaches_nothing() {
        // The torque could have lifted it (the motors near the margin), but
        // once it is seen up the motors give nothing and the hands cannot
        // hold it up: a real lift would have landed within land_s and the
        // readings' lag. It stays: the road rose under the casters.
        let torque = LiftTorque {
            could_lift: true,
            holds: false,
        };
        let mut r = RoadPitch::new(&params(), 0.25, 0.01, 0.42);
        let (out, _) = onto_a_crease(&mut r, 1.0, 12.0, torque);
        let lifted = out.iter().filter(|e| e.lifted).count();
        assert!(lifted > 0 && lifted <= 55, "seen up {lifted} ticks");
        assert!(out.iter().all(|e| !e.landed), "a crease taught a lift");
        let last = out.last().unwrap();
        assert!(!last.lifted && (last.slope_rad - 12f64.to_radians()).abs() < 1e-9);
        // The hands holding it up (a wheelie rolling on): still a lift.
        let mut r = RoadPitch::new(&params(), 0.25, 0.01, 0.42);
        let (out, _) = onto_a_crease(&mut r, 1.0, 12.0, LiftTorque::ANY);
        let lifted = out.iter().filter(|e| e.lifted).count();
        assert!(lifted > 100, "seen up {lifted} ticks");
    }

    #[test]
    fn a_lift_that_lands_soon_is_told_as_one_and_a_lip_a_wheelbase_long_is_not() {
        let t_s = 0.01;
        // At rest on level ground the front comes up 3 degrees and lands
        // after 0.3 s: a lift, told when it lands.
        let mut r = RoadPitch::new(&params(), 0.25, t_s, 0.42);
        r.step(0.0, 0.0, 0.0, true, LiftTorque::ANY, None);
        let mut landed = 0;
        for k in 0..100 {
            let pitch = if (10..40).contains(&k) { 3.0 } else { 0.0 };
            let e = r.step(
                f64::to_radians(pitch),
                0.0,
                0.0,
                false,
                LiftTorque::ANY,
                None,
            );
            landed += u32::from(e.landed);
        }
        assert_eq!(landed, 1);
        // Rolling at 1 m/s, a 2 cm lip under the casters pitches the frame
        // 2.7 degrees until the rear wheels climb it 0.42 m on: not told as
        // a lift even if it was seen as one all along.
        let mut r = RoadPitch::new(&params(), 0.25, t_s, 0.42);
        r.step(0.0, 0.0, 0.0, true, LiftTorque::ANY, None);
        let mut x = 0.0;
        for _ in 0..100 {
            x += 0.01;
            let on_lip = (0.2..0.62).contains(&x);
            let frame = if on_lip { 2.7f64.to_radians() } else { 0.0 };
            let e = r.step(frame, x, 0.0, false, LiftTorque::ANY, None);
            assert!(!e.landed, "{x} m: {e:?}");
        }
    }
}
