//! A rough surface: a random height profile with the displacement power
//! spectral density of ISO 8608 (2016), `Gd(n) = Gd(n0) (n / n0)^-2` with
//! `n0 = 0.1` cycles/m, its class A to E the geometric means 16, 64, 256,
//! 1024 and 4096 x 10^-6 m^3 (A: a very good surface; C: an average one;
//! D-E: poor ones, gravel). The standard covers wavelengths from about
//! 0.3 m up; carried down to `shortest_m` (5 cm by default: paving joints
//! and gravel under a caster) it is an assumption (docs/ARCHITECTURE.md,
//! "Ramps as built"). Realised as a sum of sinusoids, log-spaced in
//! spatial frequency with seeded phases: the same seed, the same surface.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// ISO 8608's road classes, by their PSD at `n0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RoughnessClass {
    A,
    B,
    C,
    D,
    E,
}

impl RoughnessClass {
    /// `Gd(n0)` (m^3), the class's geometric mean.
    pub fn psd_m3(self) -> f64 {
        1e-6 * match self {
            Self::A => 16.0,
            Self::B => 64.0,
            Self::C => 256.0,
            Self::D => 1024.0,
            Self::E => 4096.0,
        }
    }
}

/// A scenario's `[road.roughness]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoughnessParams {
    pub class: RoughnessClass,
    /// The rough stretch (m along the road); it fades in and out over
    /// half a metre at each end.
    pub from_m: f64,
    pub to_m: f64,
    #[serde(default)]
    pub seed: u64,
    /// The shortest and the longest wavelength of the profile (m).
    #[serde(default = "RoughnessParams::default_shortest_m")]
    pub shortest_m: f64,
    #[serde(default = "RoughnessParams::default_longest_m")]
    pub longest_m: f64,
}

impl RoughnessParams {
    fn default_shortest_m() -> f64 {
        0.05
    }
    fn default_longest_m() -> f64 {
        10.0
    }
}

/// ISO 8608's reference spatial frequency (cycles/m).
const N0_CYCLES_PER_M: f64 = 0.1;
/// Sinusoids in the sum.
const COMPONENTS: usize = 160;
/// The profile is sampled this finely (m): a fifth of the shortest
/// wavelength at most.
const SAMPLE_M: f64 = 0.01;
/// The longest rough stretch (m): its samples are held in memory.
pub const MAX_ROUGH_M: f64 = 2000.0;
/// The rough stretch fades in and out over this long (m).
const FADE_M: f64 = 0.5;

/// The surface's heights over its stretch.
#[derive(Debug, Clone)]
pub struct Surface {
    from_m: f64,
    to_m: f64,
    /// `[amplitude m, spatial frequency rad/m, phase rad]`.
    waves: Vec<[f64; 3]>,
}

impl Surface {
    pub fn new(p: &RoughnessParams) -> Result<Self, String> {
        let finite = [p.from_m, p.to_m, p.shortest_m, p.longest_m]
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            return Err("every distance must be a finite number".into());
        }
        if p.to_m <= p.from_m || p.to_m - p.from_m > MAX_ROUGH_M {
            return Err(format!(
                "from_m {} to to_m {}: the stretch must be 0 to {MAX_ROUGH_M} m long",
                p.from_m, p.to_m
            ));
        }
        if !(5.0 * SAMPLE_M..=100.0).contains(&p.shortest_m) || p.longest_m <= p.shortest_m {
            return Err(format!(
                "wavelengths {} to {} m: shortest_m must be 0.05 to 100 m and longest_m above it",
                p.shortest_m, p.longest_m
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
        let (n_lo, n_hi) = (1.0 / p.longest_m, 1.0 / p.shortest_m);
        let ratio = (n_hi / n_lo).ln() / COMPONENTS as f64;
        let gd0 = p.class.psd_m3();
        let waves = (0..COMPONENTS)
            .map(|k| {
                // The band k covers [n_lo e^(k r), n_lo e^((k+1) r)].
                let lo = n_lo * (k as f64 * ratio).exp();
                let hi = lo * ratio.exp();
                let n = (lo * hi).sqrt();
                let gd = gd0 * (n / N0_CYCLES_PER_M).powi(-2);
                let amplitude = (2.0 * gd * (hi - lo)).sqrt();
                let phase = std::f64::consts::TAU * rng.random::<f64>();
                [amplitude, std::f64::consts::TAU * n, phase]
            })
            .collect();
        Ok(Self {
            from_m: p.from_m,
            to_m: p.to_m,
            waves,
        })
    }

    /// The surface's height at `x` (m; 0 outside its stretch).
    pub fn height(&self, x: f64) -> f64 {
        if x <= self.from_m || x >= self.to_m {
            return 0.0;
        }
        let fade = ((x - self.from_m).min(self.to_m - x) / FADE_M).min(1.0);
        fade * self
            .waves
            .iter()
            .map(|[a, k, phase]| a * (k * x + phase).cos())
            .sum::<f64>()
    }

    /// Lay the surface on a profile: a vertex every `SAMPLE_M` over the
    /// stretch, every vertex there raised by the surface's height.
    pub fn apply(&self, x: &mut Vec<f64>, z: &mut Vec<f64>) {
        let samples = ((self.to_m - self.from_m) / SAMPLE_M).ceil() as usize;
        let mut xs = Vec::with_capacity(x.len() + samples);
        let mut zs = Vec::with_capacity(x.len() + samples);
        let mut grid = (1..samples)
            .map(|k| self.from_m + k as f64 * SAMPLE_M)
            .peekable();
        for i in 0..x.len() {
            // Grid points before this vertex, on the segment that ends here.
            while let Some(&g) = grid.peek() {
                if g >= x[i] {
                    break;
                }
                grid.next();
                if i > 0 && x[i] > x[i - 1] && g > x[i - 1] {
                    let u = (g - x[i - 1]) / (x[i] - x[i - 1]);
                    xs.push(g);
                    zs.push(z[i - 1] + u * (z[i] - z[i - 1]));
                }
            }
            if grid.peek() == Some(&x[i]) {
                grid.next();
            }
            xs.push(x[i]);
            zs.push(z[i]);
        }
        for (xv, zv) in xs.iter().zip(zs.iter_mut()) {
            *zv += self.height(*xv);
        }
        *x = xs;
        *z = zs;
    }

    /// The surface's RMS height over its stretch, sampled (m).
    #[cfg(test)]
    pub fn rms_m(&self) -> f64 {
        let n = ((self.to_m - self.from_m) / SAMPLE_M) as usize;
        let sum: f64 = (0..n)
            .map(|k| {
                self.height(self.from_m + (k as f64 + 0.5) * SAMPLE_M)
                    .powi(2)
            })
            .sum();
        (sum / n.max(1) as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(class: RoughnessClass) -> RoughnessParams {
        RoughnessParams {
            class,
            from_m: 0.0,
            to_m: 400.0,
            seed: 7,
            shortest_m: 0.05,
            longest_m: 10.0,
        }
    }

    #[test]
    fn the_rms_height_is_the_spectrum_integrated() {
        // RMS^2 = Gd(n0) n0^2 (1/n_lo - 1/n_hi) = Gd(n0) 0.01 (10 - 0.05).
        for class in [RoughnessClass::A, RoughnessClass::C] {
            let s = Surface::new(&params(class)).unwrap();
            let expected = (class.psd_m3() * 0.01 * 9.95).sqrt();
            let rms = s.rms_m();
            assert!(
                (rms / expected - 1.0).abs() < 0.25,
                "{class:?}: {rms} against {expected}"
            );
        }
    }

    #[test]
    fn the_same_seed_is_the_same_surface_and_it_fades_in() {
        let a = Surface::new(&params(RoughnessClass::B)).unwrap();
        let b = Surface::new(&params(RoughnessClass::B)).unwrap();
        assert_eq!(a.height(12.345), b.height(12.345));
        assert_eq!(a.height(0.0), 0.0);
        assert!(a.height(0.01).abs() < 0.1 * a.rms_m());
    }

    #[test]
    fn bad_stretches_and_wavelengths_are_refused() {
        let mut p = params(RoughnessClass::A);
        p.to_m = -1.0;
        assert!(Surface::new(&p).unwrap_err().contains("stretch"));
        let mut p = params(RoughnessClass::A);
        p.shortest_m = 0.001;
        assert!(Surface::new(&p).unwrap_err().contains("shortest_m"));
    }
}
