//! The grades under the chair: what its rear wheels and its casters stand
//! on where the frame's slope (the chord of the wheelbase) says less.
//!
//! A ramp as built meets the floor at a crease; over one the rear wheels
//! and the casters stand on different grades, and the frame is tilted
//! beyond the grade its rear wheels roll on (issue 33). Two readings of
//! that, from what the estimator trusts only: the rear wheels' grade by
//! eq. (2) while rolling, and the frame's slope remembered along the path
//! (where it rises along the path the rear wheels stand below the chord).
//! The anti-tip rule subtracts what they take off the casters
//! (`shortfall_n`); the rim torque's motion check stands aside across a
//! grade change (`across_grade_change`).

use super::{Recent, SafetyInput};
use crate::dynamics::WheelGrade;
use crate::params::ChairParams;
use msgs::EstimateFlags;
use std::f64::consts::{PI, TAU};

/// The frame's slope is remembered along the path this finely (m), over
/// `GRADES_KEPT` samples (more than a wheelbase either way).
const GRADE_SAMPLE_M: f64 = 0.02;
const GRADES_KEPT: usize = 128;

/// The frame's slopes are along the heading: those remembered facing more
/// than this away from where the chair faces now are not of its path (a
/// chair stuck on a ramp turned 60 degrees and back on the spot, and the
/// slopes it showed turning back, 5 to 11 degrees over 0.2 m, read as a
/// crease under it: the hold braked its rollback for 40 N on the casters
/// that were not missing, 5 cm past the stop, ramps trial).
const SAME_HEADING_DEG: f64 = 10.0;

/// A change of the frame's slope beyond this within a wheelbase of the
/// chair is a grade change under it: the road's curvature there, not a
/// rounded ramp's (degrees).
const GRADE_CHANGE_DEG: f64 = 1.0;

/// The rear wheels' grade read rolling is kept for the chair slowing to
/// rest within this of where it was last read (m): eq. (2) is blind
/// below `WheelGrade::FROM_MPS`, and a 152 kg chair rolling back off a
/// ramp's foot, its rear wheels on the level, was braked as on the ramp
/// once slower than that (its motors' 80 N m lifted the front, ramps
/// trial run 469). Half a wheelbase's tenth: a crease passes under the
/// wheels in no less.
const KEEP_GRADE_M: f64 = 0.02;

/// An estimate whose slope and acceleration the grade rules do not follow:
/// the estimator converging after a start, or its inclinometers lost or
/// suspect.
const UNTRUSTED_SLOPE: EstimateFlags = EstimateFlags::WARMING_UP
    .union(EstimateFlags::INCL_LOST)
    .union(EstimateFlags::INCL_SUSPECT);

/// The frame's slope along the path and the rear wheels' grade by eq. (2).
#[derive(Debug, Clone)]
pub(super) struct RoadUnder {
    chair: ChairParams,
    /// The grade the rear wheels roll on by eq. (2).
    wheel_grade: WheelGrade,
    /// Its last reading and where the chair was then (`[sin, position]`),
    /// kept within `KEEP_GRADE_M` of there.
    wheel_grade_kept: Option<[f64; 2]>,
    /// The last `shortfall_n` asked and what it gave (`[speed, slope,
    /// position, yaw, rollback speed]`'s bits): the anti-tip rule asks it
    /// of one tick's input several times, and it reads every slope kept.
    /// Forgotten by `observe`, which changes what it reads.
    last_shortfall: std::cell::Cell<Option<([u64; 5], f64)>>,
    /// The frame's slope where the chair was, sampled every
    /// `GRADE_SAMPLE_M` of travel (`[position, slope, heading]`, a ring).
    grades: Recent<[f64; 3]>,
}

impl RoadUnder {
    pub(super) fn new(chair: &ChairParams, t_s: f64) -> Self {
        Self {
            chair: chair.clone(),
            wheel_grade: WheelGrade::new(t_s),
            wheel_grade_kept: None,
            last_shortfall: std::cell::Cell::new(None),
            grades: Recent {
                values: vec![[f64::NAN; 3]; GRADES_KEPT],
                next: 0,
            },
        }
    }

    /// Follow this tick's estimate (`braked`: the brake was commanded).
    pub(super) fn observe(&mut self, i: &SafetyInput, braked: bool) {
        self.last_shortfall.set(None);
        self.follow_wheel_grade(i, braked);
        self.remember_grade(i);
    }

    /// The frame's slope along the path, a sample each `GRADE_SAMPLE_M`.
    /// Only trusted slopes: an estimator starting over (restarted, or its
    /// inclinometers lost or suspect) forgets the path, whose slopes while
    /// it converged would read as a grade change; one merely late or held
    /// over a lift adds nothing.
    fn remember_grade(&mut self, i: &SafetyInput) {
        if i.flags.intersects(UNTRUSTED_SLOPE) {
            self.grades.fill([f64::NAN; 3]);
            return;
        }
        let held = i.flags.contains(EstimateFlags::CASTER_LIFT) || i.estimate_age_ticks > 0;
        if held || !(i.position_m.is_finite() && i.slope_rad.is_finite()) {
            return;
        }
        let last = self.grades.values[(self.grades.next + GRADES_KEPT - 1) % GRADES_KEPT];
        if !last[0].is_finite() || (i.position_m - last[0]).abs() >= GRADE_SAMPLE_M {
            self.grades.push([i.position_m, i.slope_rad, i.yaw_rad]);
        }
    }

    /// The slopes remembered facing as the chair does now (within
    /// `SAME_HEADING_DEG`), `[position, slope]`.
    fn along_heading(&self, i: &SafetyInput) -> impl Iterator<Item = [f64; 2]> + '_ {
        let heading = i.yaw_rad;
        let same = SAME_HEADING_DEG.to_radians();
        self.grades.iter().filter_map(move |&[x, th, yaw]| {
            let turned = (yaw - heading + PI).rem_euclid(TAU) - PI;
            (!heading.is_finite() || turned.abs() <= same).then_some([x, th])
        })
    }

    /// The frame's slope changed by more than `GRADE_CHANGE_DEG` over the
    /// path within a wheelbase of where the chair is: its rear wheels and
    /// its casters may stand on different grades.
    pub(super) fn across_grade_change(&self, i: &SafetyInput) -> bool {
        let base = self.chair.setup.caster_base_m;
        let (lo, hi) = self
            .along_heading(i)
            .filter(|[x, _]| (x - i.position_m).abs() <= base)
            .fold((i.slope_rad, i.slope_rad), |(lo, hi), [_, th]| {
                (lo.min(th), hi.max(th))
            });
        hi - lo > GRADE_CHANGE_DEG.to_radians()
    }

    /// The grade the rear wheels roll on by eq. (2): what the wheels got
    /// (the hands', the drives' applied torque) against the chair's
    /// acceleration and resistance. Read only rolling with the brake open
    /// (at rest the friction holds what it holds), and kept while the chair
    /// slows to rest within `KEEP_GRADE_M` (the grade under it is the same).
    fn follow_wheel_grade(&mut self, i: &SafetyInput, braked: bool) {
        let tau = i.tau_h_nm[0] + i.tau_h_nm[1] + i.tau_m_applied_nm;
        let usable = !braked && !i.flags.intersects(UNTRUSTED_SLOPE);
        let read = self.wheel_grade.step(
            &self.chair,
            tau,
            i.speed_mps,
            i.accel_mps2,
            i.slope_rad.cos(),
            usable,
        );
        self.wheel_grade_kept = match (read, self.wheel_grade_kept) {
            (Some(sin), _) => Some([sin, i.position_m]),
            (None, Some([sin, at])) if usable && (i.position_m - at).abs() <= KEEP_GRADE_M => {
                Some([sin, at])
            }
            _ => None,
        };
    }

    /// What the casters carry less when the frame is tilted further back
    /// than the grade its rear wheels roll on (N): the weight's share along
    /// the frame that no deceleration balances, `M g (sin th - sin th_w)`,
    /// at the centre of mass's height, beyond the model's error. Onto a
    /// ramp the casters tilt the frame before the rear wheels climb; at a
    /// ramp's foot the rear wheels roll onto the level first: braking a
    /// chair rolling back there as on the ramp lifted its front (issue 33).
    pub(super) fn shortfall_n(&self, i: &SafetyInput, rollback_speed_mps: f64) -> f64 {
        let key = [
            i.speed_mps,
            i.slope_rad,
            i.position_m,
            i.yaw_rad,
            rollback_speed_mps,
        ]
        .map(f64::to_bits);
        if let Some((k, v)) = self.last_shortfall.get()
            && k == key
        {
            return v;
        }
        let v = self.shortfall_now_n(i, rollback_speed_mps);
        self.last_shortfall.set(Some((key, v)));
        v
    }

    fn shortfall_now_n(&self, i: &SafetyInput, rollback_speed_mps: f64) -> f64 {
        let c = &self.chair;
        let weight = c.mass_kg * c.gravity_mps2;
        let l = c.setup.caster_base_m;
        // By eq. (2), beyond the model's error (assumptions, as the rim
        // torque's motion check has them: rolling resistance 0.006 of the
        // weight, viscous 10 N s/m, acceleration 0.1 m/s^2).
        let dynamic = self.wheel_grade_kept.map_or(0.0, |[wheels, _]| {
            let error_n = 0.006 * weight + 10.0 * i.speed_mps.abs() + 0.1 * c.mass_kg;
            (weight * (i.slope_rad.sin() - wheels) - error_n).max(0.0)
        });
        // By the road the frame has shown along the path: the frame's slope
        // is the mean grade under the wheelbase, so where it rises along
        // the path the rear wheels stand on a grade about `L/2 dth/ds`
        // below it. (At rest what holds the chair is what its wheels'
        // grade asks: no deceleration goes unbalanced.)
        let geometric = if i.speed_mps.abs() > rollback_speed_mps {
            self.gradient_per_m(i).map_or(0.0, |rise| {
                weight * i.slope_rad.cos() * 0.5 * l * rise.max(0.0)
            })
        } else {
            0.0
        };
        dynamic.max(geometric) * c.setup.com_above_axle_m / l
    }

    /// How fast the frame's slope rises along the path where the chair is
    /// (rad/m): a line through the slopes remembered within half a
    /// wheelbase either side (`None`: too few of them, or too close).
    fn gradient_per_m(&self, i: &SafetyInput) -> Option<f64> {
        let half = 0.5 * self.chair.setup.caster_base_m;
        let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for [x, th] in self.along_heading(i) {
            let dx = x - i.position_m;
            if dx.abs() > half || !th.is_finite() {
                continue;
            }
            n += 1.0;
            sx += dx;
            sy += th;
            sxx += dx * dx;
            sxy += dx * th;
            lo = lo.min(dx);
            hi = hi.max(dx);
        }
        let den = n * sxx - sx * sx;
        (n >= 5.0 && hi - lo >= 0.5 * half && den > 0.0).then(|| (n * sxy - sx * sy) / den)
    }
}
