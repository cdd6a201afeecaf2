//! How the chair stands on the road: its rear wheels and its casters, rigid
//! discs on the road's profile, joined by the frame. Each wheel's axle
//! rides on the profile's envelope at the wheel's radius (on a crease the
//! axle's path kinks, over a lip it pivots about the edge), the casters'
//! axle a wheelbase ahead of the rear one, so that the frame's pitch
//! follows where both stand: the casters roll onto a ramp first and the
//! frame turns over the wheelbase, not at a point. Seen along the chair's
//! heading (a chair crossing the road obliquely sees its grades
//! stretched), with the road's cross slope.

use super::road::Road;

/// The frame's wheels: the rear wheels' and the casters' radius and the
/// wheelbase between their contacts on level ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wheelbase {
    pub rear_radius_m: f64,
    pub caster_radius_m: f64,
    pub base_m: f64,
}

/// Where the chair stands now.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stance {
    /// The frame's pitch with its casters down (rad, nose up; 0 on level
    /// ground): the chord from the rear axle to the casters' axle.
    pub frame_rad: f64,
    /// The rear axle's path (rad): the grade the rear wheels climb.
    pub path_rad: f64,
    /// How fast the frame turns per metre the rear axle travels (rad/m).
    pub frame_per_m: f64,
    /// The road's tilt across the chair (rad, its left side higher).
    pub roll_rad: f64,
}

/// A point of the road and the chair's heading: what is seen along it.
#[derive(Debug, Clone, Copy)]
struct Sight {
    x: f64,
    y: f64,
    cos: f64,
    sin: f64,
}

/// How far either side of the caster's axle its tyre's contact spans (m),
/// and the points of the rigid disc's path averaged over it.
const ENVELOP_M: f64 = 0.076;
const ENVELOP_POINTS: usize = 9;

/// The vertices a caster's nine discs see, seen once each (a rounded
/// ramp's 2 cm vertices under its 0.3 m span are fewer; a rough road's
/// 1 cm samples may be more: those are seen as they are needed).
const SEEN_KEPT: usize = 64;

/// The profile's vertices `from..to` seen along a sight, kept.
struct SeenBuffer {
    from: usize,
    count: usize,
    seen: [(f64, f64); SEEN_KEPT],
}

impl SeenBuffer {
    fn new(road: &Road, s: &Sight, from: usize, to: usize) -> Self {
        let to = to.min(road.vertices());
        let count = to.saturating_sub(from);
        let mut seen = [(0.0, 0.0); SEEN_KEPT];
        let count = if count <= SEEN_KEPT {
            for (k, v) in seen.iter_mut().take(count).enumerate() {
                *v = road.seen(s, from + k);
            }
            count
        } else {
            0
        };
        Self { from, count, seen }
    }

    fn get(&self, road: &Road, s: &Sight, i: usize) -> (f64, f64) {
        match i.checked_sub(self.from) {
            Some(k) if k < self.count => self.seen[k],
            _ => road.seen(s, i),
        }
    }
}

/// Below this the chair crosses the road along its contour: the profile
/// along its heading is the road's local plane.
const ALONG_CONTOUR_COS: f64 = 1e-6;

impl Road {
    /// The chair with its rear axle above `(x, y)` facing `yaw_rad`.
    pub fn stance(&self, w: &Wheelbase, x: f64, y: f64, yaw_rad: f64) -> Stance {
        let sight = Sight {
            x,
            y,
            cos: yaw_rad.cos(),
            sin: yaw_rad.sin(),
        };
        let (z_rear, m_rear) = self.axle(&sight, 0.0, w.rear_radius_m);
        // The casters' axle: as far from the rear one as on level ground.
        let dz0 = w.caster_radius_m - w.rear_radius_m;
        let mut ahead = w.base_m;
        // Newton's method on |chord|^2 = base^2 + dz0^2 (written so that
        // level ground gives 0 exactly).
        // The casters' axle where the last step was taken from: a step too
        // small to move `ahead` (most solves end so) leaves it as it was.
        let mut last = (f64::NAN, 0.0, 0.0);
        for _ in 0..8 {
            let (z_caster, m_caster) = self.caster_axle(&sight, ahead, w.caster_radius_m);
            last = (ahead, z_caster, m_caster);
            let dz = z_caster - z_rear;
            let f = (ahead - w.base_m) * (ahead + w.base_m) + (dz - dz0) * (dz + dz0);
            let step = f / (2.0 * (ahead + dz * m_caster));
            ahead -= step;
            if step.abs() < 1e-13 {
                break;
            }
        }
        let (z_caster, m_caster) = if last.0.to_bits() == ahead.to_bits() {
            (last.1, last.2)
        } else {
            self.caster_axle(&sight, ahead, w.caster_radius_m)
        };
        let dz = z_caster - z_rear;
        // The chord's angle against its angle on level ground.
        let (cross, dot) = (w.base_m * dz - dz0 * ahead, w.base_m * ahead + dz0 * dz);
        let frame_rad = cross.atan2(dot);
        // The casters' axle moves with the rear one (the wheelbase's
        // constraint differentiated), and the chord turns.
        let caster_per_rear = (ahead + dz * m_rear) / (ahead + dz * m_caster);
        let chord2 = ahead * ahead + dz * dz;
        let frame_per_w =
            (ahead * (m_caster * caster_per_rear - m_rear) - dz * (caster_per_rear - 1.0)) / chord2;
        let path_rad = m_rear.atan();
        let mid = Sight {
            x: x + 0.5 * ahead * sight.cos,
            y: y + 0.5 * ahead * sight.sin,
            ..sight
        };
        Stance {
            frame_rad,
            path_rad,
            frame_per_m: frame_per_w * path_rad.cos(),
            roll_rad: self.roll(&mid),
        }
    }

    /// The road's tilt across a chair seen at `s` (rad, left side up).
    fn roll(&self, s: &Sight) -> f64 {
        let grade = self.grade_at(s.x).tan();
        (-grade * s.sin + self.cross_tan_at(s.x) * s.cos).atan()
    }

    /// The profile's vertex `i` seen along the heading: its distance ahead
    /// of the sight's point and its height (with the cross slope at it).
    fn seen(&self, s: &Sight, i: usize) -> (f64, f64) {
        let (x, z) = self.vertex(i);
        let ahead = (x - s.x) / s.cos;
        (ahead, z + (s.y + ahead * s.sin) * self.cross_tan_at(x))
    }

    /// The casters' axle: a small solid tyre envelops an edge (its tread
    /// deforms over it) rather than riding on it as a rigid disc would, so
    /// its axle follows the rigid disc's path averaged over its contact
    /// (`ENVELOP_M` either side).
    fn caster_axle(&self, s: &Sight, ahead: f64, radius: f64) -> (f64, f64) {
        // Off every vertex the path is straight: its mean is its middle.
        let reach = ENVELOP_M + radius;
        let (a, b) = (s.x + s.cos * (ahead - reach), s.x + s.cos * (ahead + reach));
        let (first, end) = self.vertex_range(a.min(b), a.max(b));
        if first >= end || s.cos.abs() < ALONG_CONTOUR_COS {
            return self.axle(s, ahead, radius);
        }
        // The nine discs see the same vertices: each seen once.
        let buffer = SeenBuffer::new(self, s, first.saturating_sub(1), end + 1);
        let seen = |i: usize| buffer.get(self, s, i);
        let mut z = 0.0;
        let mut m = 0.0;
        for k in 0..ENVELOP_POINTS {
            let u = (k as f64 / (ENVELOP_POINTS - 1) as f64 - 0.5) * 2.0 * ENVELOP_M;
            let (zk, mk) = self.axle_by(s, ahead + u, radius, &seen);
            z += zk;
            m += mk;
        }
        let n = ENVELOP_POINTS as f64;
        (z / n, m / n)
    }

    /// The height of the axle of a wheel of `radius` standing `ahead` of
    /// the sight's point, and the slope of the axle's path there (the
    /// profile's envelope: the highest the disc can sit touching it).
    fn axle(&self, s: &Sight, ahead: f64, radius: f64) -> (f64, f64) {
        self.axle_by(s, ahead, radius, &|i| self.seen(s, i))
    }

    /// [`Self::axle`] with the vertices as `seen` gives them (the same as
    /// [`Self::seen`]'s, perhaps kept from an earlier call).
    fn axle_by(
        &self,
        s: &Sight,
        ahead: f64,
        radius: f64,
        seen: &dyn Fn(usize) -> (f64, f64),
    ) -> (f64, f64) {
        if s.cos.abs() < ALONG_CONTOUR_COS {
            // Along the contour: the road's plane across the heading.
            let slope = self.cross_tan_at(s.x) * s.sin;
            let z = self.height_at(s.x) + s.y * self.cross_tan_at(s.x) + slope * ahead;
            return (z + radius * (1.0 + slope * slope).sqrt(), slope);
        }
        let (a, b) = (
            s.x + s.cos * (ahead - radius),
            s.x + s.cos * (ahead + radius),
        );
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let (first, end) = self.vertex_range(lo, hi);
        let n = self.vertices();
        let mut best = (f64::NEG_INFINITY, 0.0);
        let mut consider = |z: f64, slope: f64| {
            if z > best.0 {
                best = (z, slope);
            }
        };
        // The segments that reach into the disc's span: from the one
        // before the first vertex in it to the one after the last.
        let seg_from = first.saturating_sub(1);
        let seg_to = end.min(n - 1);
        for j in seg_from..seg_to {
            let (w0, z0) = seen(j);
            let (w1, z1) = seen(j + 1);
            let dw = w1 - w0;
            if dw.abs() < 1e-12 {
                continue; // a lip's step: its edge is a vertex
            }
            let m = (z1 - z0) / dw;
            let norm = (1.0 + m * m).sqrt();
            // Where the disc resting on the line would touch it.
            let touch = ahead + radius * m / norm;
            if touch >= w0.min(w1) && touch <= w0.max(w1) {
                consider(z0 + m * (ahead - w0) + radius * norm, m);
            }
        }
        // The vertices within the disc's span: a disc on an edge.
        for i in first..end {
            let (w, z) = seen(i);
            let reach2 = radius * radius - (w - ahead) * (w - ahead);
            if reach2 >= 0.0 {
                let up = reach2.sqrt();
                consider(z + up, ((w - ahead) / up.max(1e-9)).clamp(-10.0, 10.0));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::super::road::RoadParams;
    use super::*;

    const CHAIR: Wheelbase = Wheelbase {
        rear_radius_m: 0.3,
        caster_radius_m: 0.076,
        base_m: 0.42,
    };

    fn road(points: Vec<[f64; 2]>, lips: Vec<[f64; 2]>) -> Road {
        let mut p = RoadParams::grades(points);
        p.lips = lips;
        Road::new(&p).unwrap()
    }

    #[test]
    fn on_level_ground_the_frame_is_level_exactly() {
        let s = road(vec![[0.0, 0.0]], vec![]).stance(&CHAIR, 3.0, 0.0, 0.0);
        assert_eq!(s, Stance::default());
    }

    #[test]
    fn on_a_plane_the_frame_is_at_its_grade_whichever_way_it_faces() {
        let r = road(vec![[0.0, 8.0]], vec![]);
        let th = 8f64.to_radians();
        let s = r.stance(&CHAIR, 3.0, 0.0, 0.0);
        assert!((s.frame_rad - th).abs() < 1e-12, "{s:?}");
        assert!((s.path_rad - th).abs() < 1e-12, "{s:?}");
        assert!(s.frame_per_m.abs() < 1e-12, "{s:?}");
        // Facing 60 degrees off the fall line: atan(tan th cos 60).
        let s = r.stance(&CHAIR, 3.0, 1.0, 60f64.to_radians());
        let seen = (th.tan() * 0.5).atan();
        assert!((s.frame_rad - seen).abs() < 1e-12, "{s:?}");
        assert!((s.roll_rad + (th.tan() * 0.75f64.sqrt()).atan()).abs() < 1e-12);
    }

    #[test]
    fn onto_a_crease_the_frame_turns_over_the_wheelbase_casters_first() {
        // A 12 degree crease at 5 m: the casters meet it first, the frame
        // turns as they climb, and it is at the grade once the rear wheels
        // are on it too.
        let r = road(vec![[0.0, 0.0], [5.0, 0.0], [5.0, 12.0]], vec![]);
        let th = 12f64.to_radians();
        let at = |x: f64| r.stance(&CHAIR, x, 0.0, 0.0);
        // Rear axle 0.6 m before: the casters' contact 0.18 m before it.
        assert_eq!(at(4.4).frame_rad, 0.0);
        let mut last = 0.0;
        let mut fastest: f64 = 0.0;
        for k in 0..=70 {
            let x = 4.4 + 0.01 * f64::from(k);
            let s = at(x);
            assert!(s.frame_rad >= last - 1e-12, "{x}: {s:?}");
            fastest = fastest.max((s.frame_rad - last) / 0.01);
            last = s.frame_rad;
        }
        assert!((at(5.2).frame_rad - th).abs() < 1e-9);
        // About as fast as the break over the wheelbase (a little faster
        // where the wheels round it).
        assert!(fastest < 1.15 * th / 0.42, "{} rad/m", fastest);
        assert!(fastest > 0.9 * th / 0.42, "{} rad/m", fastest);
        // The rear axle's path kinks where the wheel meets the ramp.
        assert_eq!(at(4.9).path_rad, 0.0);
        assert!((at(5.1).path_rad - th).abs() < 1e-12);
    }

    #[test]
    fn over_a_lip_the_casters_climb_first_and_the_rear_wheels_a_wheelbase_later() {
        let r = road(vec![[0.0, 0.0]], vec![[5.0, 0.02]]);
        let at = |x: f64| r.stance(&CHAIR, x, 0.0, 0.0);
        // The caster touches the edge where its axle is sqrt(2 r h - h^2) short.
        // The caster's tread meets the edge a radius and a half before its
        // axle would (it envelops the edge, `ENVELOP_M`).
        let reach = ENVELOP_M + (2.0 * 0.076 * 0.02 - 0.02f64.powi(2)).sqrt();
        assert_eq!(at(5.0 - 0.42 - reach - 0.001).frame_rad, 0.0);
        let up = at(5.0 - 0.42 - reach + 0.01);
        assert!(up.frame_rad > 0.0 && up.frame_per_m > 0.05, "{up:?}");
        // On top: the frame pitched by the rise over the wheelbase.
        let on = at(4.8);
        assert!(
            (on.frame_rad - (0.02f64 / 0.42).asin()).abs() < 2e-3,
            "{on:?}"
        );
        // The rear wheel climbs: its path as steep as the edge makes it.
        let rear_reach = (2.0 * 0.3 * 0.02 - 0.02f64.powi(2)).sqrt();
        let climbing = at(5.0 - rear_reach + 0.001);
        assert!(climbing.path_rad > 20f64.to_radians(), "{climbing:?}");
        assert!(climbing.frame_per_m < 0.0, "{climbing:?}");
        let beyond = at(5.5);
        assert!(beyond.frame_rad.abs() < 1e-12 && beyond.path_rad.abs() < 1e-12);
    }

    #[test]
    fn a_cross_slope_tilts_the_chair_and_pitches_it_when_turned() {
        let mut p = RoadParams::grades(vec![[0.0, 0.0]]);
        p.cross_slope = vec![[0.0, 2.0]];
        let r = Road::new(&p).unwrap();
        let c = 2f64.to_radians();
        let along = r.stance(&CHAIR, 3.0, 0.0, 0.0);
        assert!(along.frame_rad.abs() < 1e-12);
        assert!((along.roll_rad - c).abs() < 1e-12);
        // Turned left 90 degrees it faces up the cross slope.
        let up = r.stance(&CHAIR, 3.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((up.frame_rad - c).abs() < 1e-9, "{up:?}");
        assert!(up.roll_rad.abs() < 1e-9, "{up:?}");
    }
}
