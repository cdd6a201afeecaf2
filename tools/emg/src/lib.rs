//! The paper's EMG evaluation: the effort of a push stroke is the RMS of the
//! triceps EMG over its propulsion phase, and the propulsion phases come from
//! the adductor pollicis (grip) channel.
//!
//! - **iEMG**: the signal less its mean, rectified, and averaged over a
//!   centred moving window of `window_s` (default 50 ms).
//! - **Propulsion phase**: the grip iEMG rises above `baseline + 0.5 (p99 -
//!   baseline)` (a burst); the grip is at the burst's iEMG peak (the apex of
//!   a parabola fitted over one window either side of its largest sample), the release
//!   where the iEMG falls back within `release_fraction` (10 %) of the
//!   peak's height above baseline. The baseline is the 10th percentile of the
//!   grip iEMG.
//! - **sigma_RMS** of a stroke: the RMS of the effort channel (less its mean)
//!   from grip to release. The first stroke is dropped (the user starts from
//!   rest) and the next `keep` (4) are kept.
//!
//! sigma_RMS, the selection and the comparison of conditions are
//! [`evaluation::effort`]'s, the same code that judges a simulated run's
//! `effort.*` from its rim torque.

pub use evaluation::effort::{Condition, Phase, Selection, mean_sd, sigma_rms};

pub mod synthetic;

/// How strokes are found and kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub window_s: f64,
    pub release_fraction: f64,
    /// Which strokes count (the paper's: the first dropped, four kept).
    pub selection: Selection,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            window_s: 0.05,
            release_fraction: 0.1,
            selection: Selection::default(),
        }
    }
}

/// One propulsion phase, in seconds and sample indices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    pub grip_s: f64,
    pub release_s: f64,
    pub grip: usize,
    pub release: usize,
    /// sigma_RMS of the effort channel over the phase.
    pub rms: f64,
}

/// Rectified, mean-removed signal averaged over a centred window of `n` samples.
pub fn iemg(x: &[f64], n: usize) -> Vec<f64> {
    let mean = x.iter().sum::<f64>() / x.len().max(1) as f64;
    let rect: Vec<f64> = x.iter().map(|v| (v - mean).abs()).collect();
    let n = n.max(1);
    let half = n / 2;
    let mut prefix = Vec::with_capacity(rect.len() + 1);
    prefix.push(0.0);
    for v in &rect {
        prefix.push(prefix.last().unwrap() + v);
    }
    (0..rect.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + n - half).min(rect.len());
            (prefix[hi] - prefix[lo]) / (hi - lo) as f64
        })
        .collect()
}

fn percentile(x: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The apex of a least-squares parabola through `g` over one window either
/// side of its largest sample `top`: the noise of single samples averages out.
fn refine_peak(g: &[f64], top: usize, window: usize) -> usize {
    let lo = top.saturating_sub(window);
    let hi = (top + window).min(g.len() - 1);
    if hi - lo < 3 {
        return top;
    }
    // Fit g = c0 + c1 x + c2 x^2 with x centred on `top`.
    let (mut s, mut sx, mut sx2, mut sx3, mut sx4) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut sy, mut sxy, mut sx2y) = (0.0, 0.0, 0.0);
    for (k, &y) in g.iter().enumerate().take(hi + 1).skip(lo) {
        let x = k as f64 - top as f64;
        s += 1.0;
        sx += x;
        sx2 += x * x;
        sx3 += x * x * x;
        sx4 += x * x * x * x;
        sy += y;
        sxy += x * y;
        sx2y += x * x * y;
    }
    let m = nalgebra_free_solve3(
        [[s, sx, sx2], [sx, sx2, sx3], [sx2, sx3, sx4]],
        [sy, sxy, sx2y],
    );
    match m {
        Some([_, c1, c2]) if c2 < 0.0 => {
            let apex = top as f64 - c1 / (2.0 * c2);
            (apex.round().max(lo as f64).min(hi as f64)) as usize
        }
        _ => top,
    }
}

/// Cramer's rule for a 3x3 system (None when singular).
fn nalgebra_free_solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d.abs() < 1e-300 {
        return None;
    }
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][c] = b[r];
        }
        *o = det(m) / d;
    }
    Some(out)
}

/// Every propulsion phase of the recording, with the effort RMS of each.
pub fn strokes(
    time_s: &[f64],
    grip: &[f64],
    effort: &[f64],
    p: &Params,
) -> Result<Vec<Stroke>, String> {
    let n = time_s.len();
    if grip.len() != n || effort.len() != n || n < 10 {
        return Err("time, grip and effort must have the same length, at least 10 samples".into());
    }
    let dt = (time_s[n - 1] - time_s[0]) / (n - 1) as f64;
    if dt.is_nan() || dt <= 0.0 {
        return Err("time must increase".into());
    }
    let window = ((p.window_s / dt).round() as usize).max(1);
    let g = iemg(grip, window);
    let baseline = percentile(&g, 0.10);
    let high = percentile(&g, 0.99);
    if high.is_nan() || high <= baseline {
        return Err("the grip channel has no bursts".into());
    }
    let threshold = baseline + 0.5 * (high - baseline);
    let effort_mean = effort.iter().sum::<f64>() / n as f64;
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        if g[i] <= threshold {
            i += 1;
            continue;
        }
        // A burst: from here until the iEMG falls below the threshold.
        let start = i;
        while i < n && g[i] > threshold {
            i += 1;
        }
        let top = (start..i)
            .max_by(|a, b| g[*a].total_cmp(&g[*b]))
            .expect("a burst has samples");
        let peak = refine_peak(&g, top, window);
        let back = baseline + p.release_fraction * (g[peak] - baseline);
        let release = (peak..n).find(|&k| g[k] <= back).unwrap_or(n - 1);
        let rms = sigma_rms(
            effort,
            Phase {
                first: peak,
                last: release,
            },
            effort_mean,
        );
        out.push(Stroke {
            grip_s: time_s[peak],
            release_s: time_s[release],
            grip: peak,
            release,
            rms,
        });
        i = i.max(release + 1);
    }
    Ok(out)
}

/// The strokes that count: the first `skip` dropped, the next `keep` kept.
pub fn kept(all: &[Stroke], p: &Params) -> Vec<Stroke> {
    p.selection.apply(all)
}

#[cfg(test)]
mod tests;
