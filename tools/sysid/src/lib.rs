//! System identification of the inclinometers as the paper did it: a
//! maximum-length PRBS input, least-squares ARX fits over a grid of orders and
//! delays chosen by AIC, reduction to the dominant poles, and conversion to a
//! continuous-time transfer function `config/chair.toml` accepts.
//!
//! ARX model: `y(k) + a1 y(k-1) + ... + a_na y(k-na) = b1 u(k-nk) + ... + b_nb u(k-nk-nb+1) + e(k)`.

pub mod experiment;

pub use nalgebra::Complex;
use nalgebra::{DMatrix, DVector};

pub use sim::prbs::prbs;

/// An ARX fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Arx {
    pub na: usize,
    pub nb: usize,
    pub nk: usize,
    /// `[a1 .. a_na]`.
    pub a: Vec<f64>,
    /// `[b1 .. b_nb]`.
    pub b: Vec<f64>,
    /// Mean squared residual.
    pub loss: f64,
    pub aic: f64,
    /// Samples in the regression.
    pub n: usize,
}

/// Residual variance below this share of the output's variance counts as an
/// exact fit, so that among exact fits AIC's penalty alone decides.
const EXACT_FIT: f64 = 1e-20;

/// Least-squares ARX fit of orders `na`, `nb` and delay `nk`.
pub fn fit_arx(u: &[f64], y: &[f64], na: usize, nb: usize, nk: usize) -> Result<Arx, String> {
    fit_arx_from(u, y, na, nb, nk, 0)
}

/// The same, with the regression beginning no earlier than sample `first`
/// (a grid uses one range for every model, so their AICs compare).
fn fit_arx_from(
    u: &[f64],
    y: &[f64],
    na: usize,
    nb: usize,
    nk: usize,
    first: usize,
) -> Result<Arx, String> {
    if u.len() != y.len() {
        return Err("u and y differ in length".into());
    }
    if nb == 0 {
        return Err("nb must be at least 1".into());
    }
    let start = na.max(nk + nb - 1).max(first);
    let d = na + nb;
    if y.len() < start + 2 * d + 1 {
        return Err(format!(
            "{} samples are too few for na={na}, nb={nb}, nk={nk}",
            y.len()
        ));
    }
    let n = y.len() - start;
    let phi = DMatrix::from_fn(n, d, |r, c| {
        let k = start + r;
        if c < na {
            -y[k - 1 - c]
        } else {
            u[k - nk - (c - na)]
        }
    });
    let target = DVector::from_iterator(n, y[start..].iter().copied());
    let theta = phi
        .clone()
        .svd(true, true)
        .solve(&target, 1e-12)
        .map_err(|e| format!("least squares: {e}"))?;
    let resid = &target - &phi * &theta;
    let loss = resid.norm_squared() / n as f64;
    let mean = target.mean();
    let var_y = target.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
    let floor = (EXACT_FIT * var_y).max(f64::MIN_POSITIVE);
    let aic = n as f64 * loss.max(floor).ln() + 2.0 * d as f64;
    Ok(Arx {
        na,
        nb,
        nk,
        a: theta.rows(0, na).iter().copied().collect(),
        b: theta.rows(na, nb).iter().copied().collect(),
        loss,
        aic,
        n,
    })
}

/// Every fit of the grid `na in 1..=max_na`, `nb in 1..=max_nb`, `nk in
/// 0..=max_nk`, best (lowest AIC) first; ties go to the fewer parameters.
pub fn aic_grid(u: &[f64], y: &[f64], max_na: usize, max_nb: usize, max_nk: usize) -> Vec<Arx> {
    let mut fits = Vec::new();
    let first = max_na.max(max_nk + max_nb.max(1) - 1);
    for na in 1..=max_na {
        for nb in 1..=max_nb {
            for nk in 0..=max_nk {
                if let Ok(f) = fit_arx_from(u, y, na, nb, nk, first) {
                    fits.push(f);
                }
            }
        }
    }
    fits.sort_by(|x, y| {
        x.aic
            .total_cmp(&y.aic)
            .then((x.na + x.nb).cmp(&(y.na + y.nb)))
            .then(x.nk.cmp(&y.nk))
    });
    fits
}

impl Arx {
    /// Poles: the roots of `z^na + a1 z^(na-1) + ... + a_na`.
    pub fn poles(&self) -> Vec<Complex<f64>> {
        let n = self.na;
        let companion = DMatrix::from_fn(n, n, |r, c| {
            if r == 0 {
                -self.a[c]
            } else if c + 1 == r {
                1.0
            } else {
                0.0
            }
        });
        companion.complex_eigenvalues().iter().copied().collect()
    }

    /// Steady-state gain `B(1) / A(1)`.
    pub fn dc_gain(&self) -> f64 {
        self.b.iter().sum::<f64>() / (1.0 + self.a.iter().sum::<f64>())
    }
}

/// A continuous-time all-pole model `K prod(-p_i) / prod(s - p_i)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Continuous {
    pub dc_gain: f64,
    /// Poles in rad/s (complex ones in conjugate pairs).
    pub poles: Vec<Complex<f64>>,
}

impl Continuous {
    /// Denominator coefficients, highest power first (monic), as `chair.toml` writes them.
    pub fn den(&self) -> Vec<f64> {
        let mut c = vec![Complex::new(1.0, 0.0)];
        for p in &self.poles {
            let mut next = vec![Complex::new(0.0, 0.0); c.len() + 1];
            for (i, ci) in c.iter().enumerate() {
                next[i] += ci;
                next[i + 1] -= ci * p;
            }
            c = next;
        }
        c.iter().map(|v| v.re).collect()
    }

    /// Numerator: the constant that gives the DC gain.
    pub fn num(&self) -> f64 {
        self.dc_gain * self.den().last().copied().unwrap_or(1.0)
    }

    /// `{ num = [..], den = [..] }` for a `g_theta` or `g_accel` key.
    pub fn toml(&self) -> String {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.6}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "{{ num = [{}], den = [{}] }}",
            list(&[self.num()]),
            list(&self.den())
        )
    }
}

/// The dominant poles of a fit: those slower than `min_abs` in |z| with a
/// positive real part (faster or oscillating-at-Nyquist poles are noise or
/// dynamics beyond the sampling rate), or the `keep` slowest if given;
/// converted by `s = ln(z) / T`, with the fit's DC gain kept.
pub fn reduce(fit: &Arx, t_s: f64, keep: Option<usize>) -> Result<Continuous, String> {
    let mut poles = fit.poles();
    poles.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    let chosen: Vec<Complex<f64>> = match keep {
        Some(n) => poles.into_iter().take(n).collect(),
        None => poles
            .into_iter()
            .filter(|z| z.norm() > 0.3 && z.re > 0.0)
            .collect(),
    };
    if chosen.is_empty() {
        return Err("no dominant pole: every pole is faster than the sampling can show".into());
    }
    // Complex poles must come in pairs for a real model.
    let complex = chosen.iter().filter(|z| z.im.abs() > 1e-9).count();
    if complex % 2 == 1 {
        return Err("the dominant poles split a complex pair; choose --keep".into());
    }
    if chosen.iter().any(|z| z.norm() >= 1.0) {
        return Err("the fit is unstable (a pole on or outside the unit circle)".into());
    }
    Ok(Continuous {
        dc_gain: fit.dc_gain(),
        poles: chosen.iter().map(|z| z.ln() / t_s).collect(),
    })
}

#[cfg(test)]
mod tests;
