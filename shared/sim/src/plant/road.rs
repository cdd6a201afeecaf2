//! The road as built: its grade against distance (rounded transitions, or
//! creases where two grades meet at one point), lips and thresholds across
//! it, its fall across (cross slope) and the roughness of its surface. The
//! road is a height profile along its axis, a polyline in the vertical plane
//! (`x` the horizontal distance, `z` the height), on which the chair's
//! wheels stand (`stance`).

use super::roughness::{RoughnessParams, Surface};
use serde::{Deserialize, Serialize};

/// The road of a scenario (`[road]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadParams {
    /// `[distance_m, slope_deg]` pairs: the grade against horizontal distance
    /// along the road (uphill positive), linear between points (a rounded
    /// transition), constant beyond the ends. Distances never decrease; two
    /// points at one distance are a crease, where the grade breaks at once.
    pub points: Vec<[f64; 2]>,
    /// `[distance_m, rise_m]`: a lip or threshold across the road, a step up
    /// (positive) or down; a door threshold is a rise and a fall a few
    /// centimetres apart.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lips: Vec<[f64; 2]>,
    /// `[distance_m, cross_slope_deg]` pairs: the road's fall across its
    /// axis (positive: its left side, +y, higher), linear between points.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cross_slope: Vec<[f64; 2]>,
    /// A rough surface over a stretch of the road (ISO 8608's profiles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roughness: Option<RoughnessParams>,
}

impl RoadParams {
    /// A road of grades only (no lip, no cross slope, smooth).
    pub fn grades(points: Vec<[f64; 2]>) -> Self {
        Self {
            points,
            lips: Vec::new(),
            cross_slope: Vec::new(),
            roughness: None,
        }
    }
}

/// The steepest grade a road may have (degrees).
pub const MAX_GRADE_DEG: f64 = 30.0;
/// The highest lip a road may have (m): above a caster's radius it is a
/// kerb the chair cannot roll over, not a lip.
pub const MAX_LIP_M: f64 = 0.05;
/// The steepest cross slope a road may have (degrees).
pub const MAX_CROSS_SLOPE_DEG: f64 = 15.0;
/// How far a road may reach (m): its profile is held in memory.
pub const MAX_ROAD_M: f64 = 100_000.0;

/// Why a road profile cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub enum RoadError {
    Empty,
    NotFinite(usize),
    NotIncreasing(usize),
    TooSteep(usize),
    /// A third point at one distance (a crease is two).
    ThreePointsAtOneDistance(usize),
    TooFar(usize),
    Lip(usize, &'static str),
    CrossSlope(usize, &'static str),
    Roughness(String),
}

impl std::fmt::Display for RoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Empty => write!(f, "needs at least one [distance_m, slope_deg] point"),
            Self::NotFinite(i) => write!(f, "point {i} is not a finite number"),
            Self::NotIncreasing(i) => {
                write!(f, "point {i}: distances must not decrease")
            }
            Self::TooSteep(i) => write!(
                f,
                "point {i}: slope must lie within +-{MAX_GRADE_DEG} degrees"
            ),
            Self::ThreePointsAtOneDistance(i) => write!(
                f,
                "point {i}: at most two points at one distance (a crease)"
            ),
            Self::TooFar(i) => write!(f, "point {i}: distances must lie within +-{MAX_ROAD_M} m"),
            Self::Lip(i, why) => write!(f, "lips[{i}]: {why}"),
            Self::CrossSlope(i, why) => write!(f, "cross_slope[{i}]: {why}"),
            Self::Roughness(why) => write!(f, "roughness: {why}"),
        }
    }
}
impl std::error::Error for RoadError {}

/// A transition is followed by vertices this far apart (m): the chord's
/// error on the steepest transition allowed is a few micrometres.
const TRANSITION_STEP_M: f64 = 0.02;

/// The profile reaches this far beyond its first and last point, on the
/// grades there (m).
const BEYOND_M: f64 = 2.0 * MAX_ROAD_M;

/// The road: a height profile along its axis and its fall across it.
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    /// The profile's vertices: `x` never decreasing (two at one `x` are a
    /// lip's step), `z` the height.
    x: Vec<f64>,
    z: Vec<f64>,
    /// `[x, tan(cross slope)]`, linear between points (empty: none).
    cross: Vec<[f64; 2]>,
}

impl Road {
    pub fn flat() -> Self {
        Self::new(&RoadParams::grades(vec![[0.0, 0.0]])).expect("a flat road")
    }

    pub fn new(p: &RoadParams) -> Result<Self, RoadError> {
        validate(p)?;
        let (mut x, mut z) = grade_profile(&p.points);
        add_lips(&mut x, &mut z, &p.lips);
        if let Some(r) = &p.roughness {
            let surface = Surface::new(r).map_err(RoadError::Roughness)?;
            surface.apply(&mut x, &mut z);
        }
        Ok(Self {
            x,
            z,
            cross: p
                .cross_slope
                .iter()
                .map(|[d, c]| [*d, c.to_radians().tan()])
                .collect(),
        })
    }

    /// The number of the profile's vertices.
    pub fn vertices(&self) -> usize {
        self.x.len()
    }

    /// The vertex `i`: `(x, z)`.
    pub fn vertex(&self, i: usize) -> (f64, f64) {
        (self.x[i], self.z[i])
    }

    /// The first vertex at or beyond `x`, and the first beyond it.
    pub fn vertex_range(&self, lo: f64, hi: f64) -> (usize, usize) {
        (
            self.x.partition_point(|v| *v < lo),
            self.x.partition_point(|v| *v <= hi),
        )
    }

    /// The road's height at `x` (on a lip's step, its top).
    pub fn height_at(&self, x: f64) -> f64 {
        let x = x.clamp(self.x[0], self.x[self.x.len() - 1]);
        let i = self
            .x
            .partition_point(|v| *v <= x)
            .clamp(1, self.x.len() - 1);
        let (x0, x1, z0, z1) = (self.x[i - 1], self.x[i], self.z[i - 1], self.z[i]);
        if x1 <= x0 {
            return z1;
        }
        z0 + (z1 - z0) * (x - x0) / (x1 - x0)
    }

    /// The grade (rad) of the surface under `x` (the segment's there).
    pub fn grade_at(&self, x: f64) -> f64 {
        let x = x.clamp(self.x[0], self.x[self.x.len() - 1]);
        let mut i = self
            .x
            .partition_point(|v| *v <= x)
            .clamp(1, self.x.len() - 1);
        // On a lip's step, the surface beyond it.
        while i + 1 < self.x.len() && self.x[i] <= self.x[i - 1] {
            i += 1;
        }
        ((self.z[i] - self.z[i - 1]) / (self.x[i] - self.x[i - 1]).max(1e-12)).atan()
    }

    /// `tan` of the cross slope at `x` (positive: the left side higher).
    pub fn cross_tan_at(&self, x: f64) -> f64 {
        let c = &self.cross;
        match c.len() {
            0 => 0.0,
            1 => c[0][1],
            n => {
                if x <= c[0][0] || !x.is_finite() {
                    return c[0][1];
                }
                if x >= c[n - 1][0] {
                    return c[n - 1][1];
                }
                let i = c.partition_point(|p| p[0] <= x);
                let ([d0, t0], [d1, t1]) = (c[i - 1], c[i]);
                if d1 <= d0 {
                    return t1;
                }
                t0 + (t1 - t0) * (x - d0) / (d1 - d0)
            }
        }
    }

    /// Whether the road has a cross slope anywhere.
    pub fn has_cross_slope(&self) -> bool {
        self.cross.iter().any(|c| c[1] != 0.0)
    }
}

fn validate(p: &RoadParams) -> Result<(), RoadError> {
    if p.points.is_empty() {
        return Err(RoadError::Empty);
    }
    for (i, [d, s]) in p.points.iter().enumerate() {
        if !d.is_finite() || !s.is_finite() {
            return Err(RoadError::NotFinite(i));
        }
        if d.abs() > MAX_ROAD_M {
            return Err(RoadError::TooFar(i));
        }
        if s.abs() > MAX_GRADE_DEG {
            return Err(RoadError::TooSteep(i));
        }
        if i > 0 && *d < p.points[i - 1][0] {
            return Err(RoadError::NotIncreasing(i));
        }
        if i > 1 && *d == p.points[i - 1][0] && *d == p.points[i - 2][0] {
            return Err(RoadError::ThreePointsAtOneDistance(i));
        }
    }
    for (i, [d, rise]) in p.lips.iter().enumerate() {
        if !d.is_finite() || !rise.is_finite() {
            return Err(RoadError::Lip(i, "is not a finite number"));
        }
        if d.abs() > MAX_ROAD_M {
            return Err(RoadError::Lip(i, "lies beyond +-100000 m"));
        }
        if rise.abs() > MAX_LIP_M {
            return Err(RoadError::Lip(
                i,
                "a rise must lie within +-0.05 m (higher is a kerb, not a lip)",
            ));
        }
    }
    for (i, [d, c]) in p.cross_slope.iter().enumerate() {
        if !d.is_finite() || !c.is_finite() {
            return Err(RoadError::CrossSlope(i, "is not a finite number"));
        }
        if c.abs() > MAX_CROSS_SLOPE_DEG {
            return Err(RoadError::CrossSlope(i, "must lie within +-15 degrees"));
        }
        if i > 0 && *d < p.cross_slope[i - 1][0] {
            return Err(RoadError::CrossSlope(i, "distances must not decrease"));
        }
    }
    Ok(())
}

/// The height profile of the grades: exact between points (the grade
/// linear in distance, `z' = tan(grade)`), a vertex every
/// `TRANSITION_STEP_M` along a transition, and one beyond each end.
fn grade_profile(points: &[[f64; 2]]) -> (Vec<f64>, Vec<f64>) {
    let first = points[0];
    let last = points[points.len() - 1];
    let mut x = vec![first[0] - BEYOND_M, first[0]];
    let mut z = vec![-BEYOND_M * first[1].to_radians().tan(), 0.0];
    for pair in points.windows(2) {
        let ([d0, s0], [d1, s1]) = (pair[0], pair[1]);
        if d1 <= d0 {
            continue; // a crease: the grade breaks at the vertex
        }
        let (s0, s1) = (s0.to_radians(), s1.to_radians());
        let z0 = z[z.len() - 1];
        let pieces = if s0 == s1 {
            1
        } else {
            ((d1 - d0) / TRANSITION_STEP_M).ceil().max(1.0) as usize
        };
        let k = (s1 - s0) / (d1 - d0);
        for j in 1..=pieces {
            let u = (d1 - d0) * j as f64 / pieces as f64;
            // The integral of tan(s0 + k u): -ln(cos(s0 + k u) / cos s0) / k.
            let rise = if k == 0.0 {
                u * s0.tan()
            } else {
                -((s0 + k * u).cos() / s0.cos()).ln() / k
            };
            x.push(if j == pieces { d1 } else { d0 + u });
            z.push(z0 + rise);
        }
    }
    let z_end = z[z.len() - 1];
    x.push(last[0] + BEYOND_M);
    z.push(z_end + BEYOND_M * last[1].to_radians().tan());
    (x, z)
}

/// Each lip a vertical step in the profile: the road beyond it raised (or
/// lowered) by its rise.
fn add_lips(x: &mut Vec<f64>, z: &mut Vec<f64>, lips: &[[f64; 2]]) {
    let mut lips = lips.to_vec();
    lips.sort_by(|a, b| a[0].total_cmp(&b[0]));
    for [at, rise] in lips {
        if rise == 0.0 {
            continue;
        }
        // The last vertex at or before the lip, and the height there.
        let i = x.partition_point(|v| *v <= at);
        let (x0, x1, z0, z1) = (x[i - 1], x[i], z[i - 1], z[i]);
        let foot = if x0 == at {
            z0
        } else {
            z0 + (z1 - z0) * (at - x0) / (x1 - x0)
        };
        z[i..].iter_mut().for_each(|v| *v += rise);
        if x0 == at {
            // A vertex there already: the step rises from it.
            x.insert(i, at);
            z.insert(i, foot + rise);
        } else {
            x.splice(i..i, [at, at]);
            z.splice(i..i, [foot, foot + rise]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn road(points: Vec<[f64; 2]>) -> Road {
        Road::new(&RoadParams::grades(points)).unwrap()
    }

    #[test]
    fn a_transition_rises_as_its_grade_integrates_and_holds_beyond_the_ends() {
        let r = road(vec![[0.0, 0.0], [10.0, 0.0], [11.0, 4.0]]);
        assert_eq!(r.height_at(-5.0), 0.0);
        assert_eq!(r.height_at(5.0), 0.0);
        assert!((r.grade_at(10.51) - 2.04f64.to_radians()).abs() < 0.01f64.to_radians());
        assert!((r.grade_at(100.0) - 4f64.to_radians()).abs() < 1e-12);
        // Over the transition the mean grade is 2 degrees: 1 m * tan(~2 deg).
        let rise = r.height_at(11.0);
        assert!((rise - 2f64.to_radians().tan()).abs() < 1e-4, "{rise}");
        let beyond = r.height_at(21.0) - rise;
        assert!((beyond - 10.0 * 4f64.to_radians().tan()).abs() < 1e-9);
    }

    #[test]
    fn two_points_at_one_distance_are_a_crease() {
        let r = road(vec![[0.0, 0.0], [5.0, 0.0], [5.0, 8.0]]);
        assert_eq!(r.grade_at(4.999), 0.0);
        assert!((r.grade_at(5.001) - 8f64.to_radians()).abs() < 1e-12);
        assert!((r.height_at(6.0) - 8f64.to_radians().tan()).abs() < 1e-12);
    }

    #[test]
    fn a_lip_is_a_step_and_the_road_goes_on_above_it() {
        let mut p = RoadParams::grades(vec![[0.0, 0.0], [5.0, 0.0], [5.0, 6.0]]);
        p.lips = vec![[5.0, 0.02], [2.0, 0.013], [2.05, -0.013]];
        let r = Road::new(&p).unwrap();
        assert_eq!(r.height_at(1.9), 0.0);
        assert!((r.height_at(2.02) - 0.013).abs() < 1e-12);
        assert!(r.height_at(2.1).abs() < 1e-12);
        assert!((r.height_at(5.0) - 0.02).abs() < 1e-12);
        let on = r.height_at(6.0) - 0.02;
        assert!((on - 6f64.to_radians().tan()).abs() < 1e-12, "{on}");
    }

    #[test]
    fn bad_profiles_are_refused() {
        let bad = |points: Vec<[f64; 2]>| Road::new(&RoadParams::grades(points)).unwrap_err();
        assert_eq!(bad(vec![]), RoadError::Empty);
        assert_eq!(
            bad(vec![[1.0, 0.0], [0.0, 1.0]]),
            RoadError::NotIncreasing(1)
        );
        assert_eq!(
            bad(vec![[0.0, 0.0], [0.0, 1.0], [0.0, 2.0]]),
            RoadError::ThreePointsAtOneDistance(2)
        );
        assert_eq!(bad(vec![[0.0, f64::NAN]]), RoadError::NotFinite(0));
        assert_eq!(bad(vec![[0.0, 45.0]]), RoadError::TooSteep(0));
        assert_eq!(bad(vec![[1e9, 0.0]]), RoadError::TooFar(0));
        let mut p = RoadParams::grades(vec![[0.0, 0.0]]);
        p.lips = vec![[1.0, 0.2]];
        assert!(matches!(Road::new(&p), Err(RoadError::Lip(0, _))));
        p.lips.clear();
        p.cross_slope = vec![[0.0, 20.0]];
        assert!(matches!(Road::new(&p), Err(RoadError::CrossSlope(0, _))));
    }

    #[test]
    fn the_cross_slope_is_linear_between_its_points() {
        let mut p = RoadParams::grades(vec![[0.0, 0.0]]);
        p.cross_slope = vec![[0.0, 0.0], [10.0, 2.0]];
        let r = Road::new(&p).unwrap();
        assert_eq!(r.cross_tan_at(-1.0), 0.0);
        assert!((r.cross_tan_at(5.0) - 0.5 * 2f64.to_radians().tan()).abs() < 1e-12);
        assert!((r.cross_tan_at(20.0) - 2f64.to_radians().tan()).abs() < 1e-12);
        assert!(r.has_cross_slope());
    }
}
