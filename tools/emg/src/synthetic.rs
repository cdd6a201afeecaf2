//! Synthetic surface EMG with known bursts, for the tests and for trying the
//! tool without a recording.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Synthetic surface EMG at 1 kHz with known bursts: per stroke, the grip
/// channel's envelope rises for 50 ms to its peak (the grip), falls as
/// steeply to a holding level of 30 %, and falls back to baseline within
/// 40 ms (the release); the triceps fires from grip to release with a known
/// amplitude.
pub struct Synthetic {
    pub time_s: Vec<f64>,
    pub grip: Vec<f64>,
    pub effort: Vec<f64>,
    /// (grip, release) of each stroke.
    pub truth: Vec<(f64, f64)>,
}

/// A recording of `amplitudes.len()` strokes, 2 s apart; the triceps fires
/// with `amplitudes[k]` (standard deviation) in stroke k.
pub fn recording(seed: u64, amplitudes: &[f64]) -> Synthetic {
    let fs = 1000.0;
    let n = ((2.0 * amplitudes.len() as f64 + 1.0) * fs) as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
    let truth: Vec<(f64, f64)> = (0..amplitudes.len())
        .map(|k| {
            let grip = 0.6 + 2.0 * k as f64;
            (grip, grip + 0.7 + 0.05 * k as f64)
        })
        .collect();
    let mut time_s = Vec::with_capacity(n);
    let (mut grip, mut effort) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let t = i as f64 / fs;
        let mut env = 0.05; // baseline
        let mut tri = 0.02;
        for (k, &(tg, tr)) in truth.iter().enumerate() {
            if t >= tg - 0.05 && t < tg {
                env += (t - (tg - 0.05)) / 0.05;
            } else if t >= tg && t < tg + 0.035 {
                env += 1.0 - 0.7 * (t - tg) / 0.035;
            } else if t >= tg + 0.035 && t < tr - 0.04 {
                env += 0.3;
            } else if t >= tr - 0.04 && t < tr {
                env += 0.3 * (tr - t) / 0.04;
            }
            if t >= tg && t < tr {
                tri = amplitudes[k];
            }
        }
        time_s.push(t);
        grip.push(env * g());
        effort.push(tri * g());
    }
    Synthetic {
        time_s,
        grip,
        effort,
        truth,
    }
}
