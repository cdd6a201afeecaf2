//! Road slope against distance.

use serde::{Deserialize, Serialize};

/// Slope of the road against distance along the road (+X, uphill positive),
/// piecewise linear between points, constant beyond the ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadParams {
    /// `[distance_m, slope_deg]` pairs, distances strictly increasing.
    pub points: Vec<[f64; 2]>,
}

/// Slope (rad) against distance along the road (m), piecewise linear.
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    distance_m: Vec<f64>,
    slope_rad: Vec<f64>,
}

/// Why a road profile cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub enum RoadError {
    Empty,
    NotFinite(usize),
    NotIncreasing(usize),
    TooSteep(usize),
}

impl std::fmt::Display for RoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Empty => write!(f, "needs at least one [distance_m, slope_deg] point"),
            Self::NotFinite(i) => write!(f, "point {i} is not a finite number"),
            Self::NotIncreasing(i) => {
                write!(f, "point {i}: distances must be strictly increasing")
            }
            Self::TooSteep(i) => write!(f, "point {i}: slope must lie within +-30 degrees"),
        }
    }
}
impl std::error::Error for RoadError {}

impl Road {
    pub fn flat() -> Self {
        Self {
            distance_m: vec![0.0],
            slope_rad: vec![0.0],
        }
    }

    pub fn new(p: &RoadParams) -> Result<Self, RoadError> {
        if p.points.is_empty() {
            return Err(RoadError::Empty);
        }
        for (i, [d, s]) in p.points.iter().enumerate() {
            if !d.is_finite() || !s.is_finite() {
                return Err(RoadError::NotFinite(i));
            }
            if s.abs() > 30.0 {
                return Err(RoadError::TooSteep(i));
            }
            if i > 0 && *d <= p.points[i - 1][0] {
                return Err(RoadError::NotIncreasing(i));
            }
        }
        Ok(Self {
            distance_m: p.points.iter().map(|p| p[0]).collect(),
            slope_rad: p.points.iter().map(|p| p[1].to_radians()).collect(),
        })
    }

    pub fn slope_at(&self, distance_m: f64) -> f64 {
        let d = &self.distance_m;
        let n = d.len();
        if distance_m <= d[0] || !distance_m.is_finite() {
            return self.slope_rad[0];
        }
        if distance_m >= d[n - 1] {
            return self.slope_rad[n - 1];
        }
        let i = d.partition_point(|x| *x <= distance_m);
        let (d0, d1) = (d[i - 1], d[i]);
        let (s0, s1) = (self.slope_rad[i - 1], self.slope_rad[i]);
        s0 + (s1 - s0) * (distance_m - d0) / (d1 - d0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_points_and_holds_beyond_the_ends() {
        let r = Road::new(&RoadParams {
            points: vec![[0.0, 0.0], [10.0, 0.0], [11.0, 4.0]],
        })
        .unwrap();
        assert_eq!(r.slope_at(-5.0), 0.0);
        assert_eq!(r.slope_at(5.0), 0.0);
        assert!((r.slope_at(10.5) - 2f64.to_radians()).abs() < 1e-12);
        assert!((r.slope_at(100.0) - 4f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn bad_profiles_are_refused() {
        let bad = |points: Vec<[f64; 2]>| Road::new(&RoadParams { points }).unwrap_err();
        assert_eq!(bad(vec![]), RoadError::Empty);
        assert_eq!(
            bad(vec![[0.0, 0.0], [0.0, 1.0]]),
            RoadError::NotIncreasing(1)
        );
        assert_eq!(bad(vec![[0.0, f64::NAN]]), RoadError::NotFinite(0));
        assert_eq!(bad(vec![[0.0, 45.0]]), RoadError::TooSteep(0));
    }
}
