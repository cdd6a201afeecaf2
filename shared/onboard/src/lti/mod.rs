//! Linear time-invariant blocks: continuous transfer functions, their Tustin
//! (bilinear) discretisation as direct-form-II-transposed filters, and exact
//! zero-order-hold discretisation of their state-space realisation.
//!
//! Everything is fixed-size (order at most [`MAX_ORDER`]) so that stepping a
//! block never allocates.

use nalgebra::{Complex, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Highest order of a transfer function handled here.
pub const MAX_ORDER: usize = 4;
const N1: usize = MAX_ORDER + 1;

/// Why a transfer function cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub enum LtiError {
    Empty,
    NotFinite,
    LeadingZeroDenominator,
    /// Numerator degree above denominator degree.
    Improper {
        num_degree: usize,
        den_degree: usize,
    },
    /// Order above [`MAX_ORDER`].
    TooHighOrder(usize),
    BadPeriod,
}

impl std::fmt::Display for LtiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Empty => write!(f, "numerator and denominator need at least one coefficient"),
            Self::NotFinite => write!(f, "coefficients must be finite numbers"),
            Self::LeadingZeroDenominator => {
                write!(f, "the denominator's leading coefficient must not be zero")
            }
            Self::Improper {
                num_degree,
                den_degree,
            } => write!(
                f,
                "improper: numerator degree {num_degree} exceeds denominator degree {den_degree}"
            ),
            Self::TooHighOrder(n) => write!(f, "order {n} exceeds the maximum {MAX_ORDER}"),
            Self::BadPeriod => write!(f, "the sample period must be positive and finite"),
        }
    }
}
impl std::error::Error for LtiError {}

/// Coefficients as written in config: highest power of `s` first, like MATLAB's `tf`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TfSpec {
    pub num: Vec<f64>,
    pub den: Vec<f64>,
}

impl TfSpec {
    pub fn build(&self) -> Result<ContinuousTf, LtiError> {
        ContinuousTf::new(&self.num, &self.den)
    }
}

/// H(s) = num(s) / den(s), coefficients stored lowest power first, den monic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousTf {
    num: [f64; N1],
    den: [f64; N1],
    order: usize,
}

fn trim_leading_zeros(c: &[f64]) -> &[f64] {
    let first = c.iter().position(|v| *v != 0.0).unwrap_or(c.len());
    &c[first..]
}

impl ContinuousTf {
    /// From coefficients, highest power first.
    pub fn new(num_desc: &[f64], den_desc: &[f64]) -> Result<Self, LtiError> {
        if num_desc.is_empty() || den_desc.is_empty() {
            return Err(LtiError::Empty);
        }
        if num_desc.iter().chain(den_desc).any(|v| !v.is_finite()) {
            return Err(LtiError::NotFinite);
        }
        if den_desc[0] == 0.0 {
            return Err(LtiError::LeadingZeroDenominator);
        }
        let num_desc = trim_leading_zeros(num_desc);
        let order = den_desc.len() - 1;
        let num_degree = num_desc.len().saturating_sub(1);
        if order > MAX_ORDER {
            return Err(LtiError::TooHighOrder(order));
        }
        if num_degree > order {
            return Err(LtiError::Improper {
                num_degree,
                den_degree: order,
            });
        }
        let lead = den_desc[0];
        let mut num = [0.0; N1];
        let mut den = [0.0; N1];
        for (i, c) in den_desc.iter().rev().enumerate() {
            den[i] = c / lead;
        }
        for (i, c) in num_desc.iter().rev().enumerate() {
            num[i] = c / lead;
        }
        Ok(Self { num, den, order })
    }

    /// First-order low-pass `w / (s + w)`.
    pub fn first_order_low_pass(w: f64) -> Result<Self, LtiError> {
        Self::new(&[w], &[1.0, w])
    }

    /// Second-order low-pass `k w^2 / (s^2 + 2 zeta w s + w^2)`.
    pub fn second_order_low_pass(k: f64, w: f64, zeta: f64) -> Result<Self, LtiError> {
        Self::new(&[k * w * w], &[1.0, 2.0 * zeta * w, w * w])
    }

    pub fn order(&self) -> usize {
        self.order
    }

    /// Relative degree (denominator minus numerator degree).
    pub fn relative_degree(&self) -> usize {
        let num_degree = (0..=self.order)
            .rev()
            .find(|&i| self.num[i] != 0.0)
            .unwrap_or(0);
        self.order - num_degree
    }

    /// Product of two transfer functions.
    pub fn mul(&self, other: &Self) -> Result<Self, LtiError> {
        let order = self.order + other.order;
        if order > MAX_ORDER {
            return Err(LtiError::TooHighOrder(order));
        }
        let mut num = [0.0; N1];
        let mut den = [0.0; N1];
        for i in 0..=self.order {
            for j in 0..=other.order {
                num[i + j] += self.num[i] * other.num[j];
                den[i + j] += self.den[i] * other.den[j];
            }
        }
        Ok(Self { num, den, order })
    }

    /// Inverse `den / num`, where `num` must have full degree (biproper result)
    /// or the caller multiplies by a filter before discretising.
    pub fn inverse_times(&self, filter: &Self) -> Result<Self, LtiError> {
        // filter * den(self) / num(self); the product's properness is checked.
        let num_degree = (0..=self.order).rev().find(|&i| self.num[i] != 0.0);
        let Some(num_degree) = num_degree else {
            return Err(LtiError::Empty);
        };
        let order = num_degree + filter.order;
        let num_deg_out = self.order
            + (0..=filter.order)
                .rev()
                .find(|&i| filter.num[i] != 0.0)
                .unwrap_or(0);
        if order > MAX_ORDER {
            return Err(LtiError::TooHighOrder(order));
        }
        if num_deg_out > order {
            return Err(LtiError::Improper {
                num_degree: num_deg_out,
                den_degree: order,
            });
        }
        let mut num = [0.0; N1];
        let mut den = [0.0; N1];
        for i in 0..=self.order {
            for j in 0..=filter.order {
                num[i + j] += self.den[i] * filter.num[j];
            }
        }
        for i in 0..=num_degree {
            for j in 0..=filter.order {
                den[i + j] += self.num[i] * filter.den[j];
            }
        }
        let lead = den[order];
        for c in num.iter_mut().chain(den.iter_mut()) {
            *c /= lead;
        }
        Ok(Self { num, den, order })
    }

    /// Multiply by `s^k` (a differentiator chain); stays proper or errors.
    pub fn times_s_pow(&self, k: usize) -> Result<Self, LtiError> {
        if self.relative_degree() < k {
            return Err(LtiError::Improper {
                num_degree: self.order - self.relative_degree() + k,
                den_degree: self.order,
            });
        }
        let mut num = [0.0; N1];
        num[k..=self.order].copy_from_slice(&self.num[..=self.order - k]);
        Ok(Self { num, ..*self })
    }

    pub fn eval(&self, s: Complex<f64>) -> Complex<f64> {
        let horner = |c: &[f64; N1]| {
            (0..=self.order)
                .rev()
                .fold(Complex::new(0.0, 0.0), |acc, i| acc * s + c[i])
        };
        horner(&self.num) / horner(&self.den)
    }

    /// Frequency response at `w` rad/s.
    pub fn freq_response(&self, w: f64) -> Complex<f64> {
        self.eval(Complex::new(0.0, w))
    }

    pub fn dc_gain(&self) -> f64 {
        self.num[0] / self.den[0]
    }

    /// Bilinear (Tustin) discretisation with sample period `t_s`.
    pub fn tustin(&self, t_s: f64) -> Result<DiscreteTf, LtiError> {
        if !(t_s > 0.0 && t_s.is_finite()) {
            return Err(LtiError::BadPeriod);
        }
        let n = self.order;
        let c = 2.0 / t_s;
        // Substitute s = c (z - 1)/(z + 1) and multiply by (z + 1)^n:
        // s^k -> c^k (z - 1)^k (z + 1)^(n - k); polynomials in z, lowest power first.
        let mut bz = [0.0; N1];
        let mut az = [0.0; N1];
        for k in 0..=n {
            let term = binomial_product(k, n - k);
            let ck = c.powi(k as i32);
            for (i, t) in term.iter().enumerate().take(n + 1) {
                bz[i] += self.num[k] * ck * t;
                az[i] += self.den[k] * ck * t;
            }
        }
        // Divide by z^n: coefficient of z^-i is that of z^(n-i).
        let a0 = az[n];
        let mut b = [0.0; N1];
        let mut a = [0.0; N1];
        for i in 0..=n {
            b[i] = bz[n - i] / a0;
            a[i] = az[n - i] / a0;
        }
        Ok(DiscreteTf {
            b,
            a,
            order: n,
            state: [0.0; MAX_ORDER],
        })
    }

    /// Controllable canonical state-space realisation (A, B, C, D), padded to
    /// [`MAX_ORDER`] states; the padding states have no input and no output.
    pub fn state_space(&self) -> StateSpace {
        let n = self.order;
        let mut a = SMatrix::<f64, MAX_ORDER, MAX_ORDER>::zeros();
        let mut b = SVector::<f64, MAX_ORDER>::zeros();
        let mut c = SMatrix::<f64, 1, MAX_ORDER>::zeros();
        let d = self.num[n];
        if n > 0 {
            for i in 0..n - 1 {
                a[(i, i + 1)] = 1.0;
            }
            for j in 0..n {
                a[(n - 1, j)] = -self.den[j];
                c[(0, j)] = self.num[j] - self.den[j] * d;
            }
            b[n - 1] = 1.0;
        }
        StateSpace { a, b, c, d }
    }

    /// Exact discretisation for a piecewise-constant input held over `h`.
    pub fn zoh(&self, h: f64) -> Result<ZohSystem, LtiError> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(LtiError::BadPeriod);
        }
        let ss = self.state_space();
        let ah = ss.a * h;
        let ad = ah.exp();
        // Bd = (sum_k (A h)^k / (k+1)!) h B, a series that converges fast for |A h| < 1.
        let mut term = SMatrix::<f64, MAX_ORDER, MAX_ORDER>::identity();
        let mut sum = term;
        for k in 1..40 {
            term = term * ah / (k as f64 + 1.0);
            sum += term;
        }
        let bd = sum * ss.b * h;
        Ok(ZohSystem {
            ad,
            bd,
            c: ss.c,
            d: ss.d,
            x: SVector::zeros(),
            order: self.order,
        })
    }
}

/// Coefficients (lowest power first) of (z - 1)^k (z + 1)^m.
fn binomial_product(k: usize, m: usize) -> [f64; N1] {
    let mut p = [0.0; N1];
    p[0] = 1.0;
    let factors = std::iter::repeat_n(-1.0, k).chain(std::iter::repeat_n(1.0, m));
    for (deg, factor) in factors.enumerate() {
        // multiply by (z + factor)
        for i in (0..=deg + 1).rev() {
            let shifted = if i > 0 { p[i - 1] } else { 0.0 };
            p[i] = shifted + factor * p[i];
        }
    }
    p
}

/// A continuous state-space model (padded to [`MAX_ORDER`] states).
#[derive(Debug, Clone, Copy)]
pub struct StateSpace {
    pub a: SMatrix<f64, MAX_ORDER, MAX_ORDER>,
    pub b: SVector<f64, MAX_ORDER>,
    pub c: SMatrix<f64, 1, MAX_ORDER>,
    pub d: f64,
}

/// Exact (zero-order-hold) discretisation of a continuous system.
#[derive(Debug, Clone, Copy)]
pub struct ZohSystem {
    ad: SMatrix<f64, MAX_ORDER, MAX_ORDER>,
    bd: SVector<f64, MAX_ORDER>,
    c: SMatrix<f64, 1, MAX_ORDER>,
    d: f64,
    x: SVector<f64, MAX_ORDER>,
    /// Live states; the rest is padding.
    order: usize,
}

impl ZohSystem {
    /// Output for input `u` at the current instant (before [`Self::advance`]).
    pub fn output(&self, u: f64) -> f64 {
        (self.c * self.x)[0] + self.d * u
    }
    /// Hold `u` over one step.
    pub fn advance(&mut self, u: f64) {
        self.x = self.ad * self.x + self.bd * u;
    }
    /// Put the system at rest with constant input `u` (its steady state).
    pub fn settle_at(&mut self, u: f64) {
        // x = (I - Ad)^-1 Bd u on the live states; padding states stay 0.
        let n = self.order;
        self.x = SVector::zeros();
        if n == 0 {
            return;
        }
        let m = (SMatrix::<f64, MAX_ORDER, MAX_ORDER>::identity() - self.ad)
            .view((0, 0), (n, n))
            .clone_owned();
        let rhs = (self.bd * u).rows(0, n).clone_owned();
        if let Some(x) = m.lu().solve(&rhs) {
            for i in 0..n {
                self.x[i] = if x[i].is_finite() { x[i] } else { 0.0 };
            }
        }
    }
}

/// A discrete transfer function b(z^-1)/a(z^-1), a[0] = 1, in direct form II transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteTf {
    b: [f64; N1],
    a: [f64; N1],
    order: usize,
    state: [f64; MAX_ORDER],
}

impl DiscreteTf {
    /// Direct feed-through: `y[k] = b0 u[k] + free_response()`.
    pub fn b0(&self) -> f64 {
        self.b[0]
    }
    /// The part of the next output that does not depend on the next input.
    pub fn free_response(&self) -> f64 {
        if self.order == 0 { 0.0 } else { self.state[0] }
    }
    pub fn step(&mut self, u: f64) -> f64 {
        let y = self.b[0] * u + self.free_response();
        let n = self.order;
        for i in 0..n {
            let next = if i + 1 < n { self.state[i + 1] } else { 0.0 };
            self.state[i] = self.b[i + 1] * u - self.a[i + 1] * y + next;
        }
        y
    }
    /// DC gain of the discrete filter (z = 1).
    pub fn dc_gain(&self) -> f64 {
        let n = self.order;
        self.b[..=n].iter().sum::<f64>() / self.a[..=n].iter().sum::<f64>()
    }
    /// Set the internal state to the steady state for a constant input `u`,
    /// so that a filter started on a running signal shows no start-up transient.
    pub fn settle_at(&mut self, u: f64) {
        let y = self.dc_gain() * u;
        let n = self.order;
        // From the DF2T recursion at steady state, solved from the last state up.
        let mut next = 0.0;
        for i in (0..n).rev() {
            self.state[i] = self.b[i + 1] * u - self.a[i + 1] * y + next;
            next = self.state[i];
        }
    }
    pub fn reset(&mut self) {
        self.state = [0.0; MAX_ORDER];
    }
    /// Frequency response at `w` rad/s for sample period `t_s`.
    pub fn freq_response(&self, w: f64, t_s: f64) -> Complex<f64> {
        let zinv = Complex::from_polar(1.0, -w * t_s);
        let n = self.order;
        let poly = |c: &[f64; N1]| {
            (0..=n)
                .rev()
                .fold(Complex::new(0.0, 0.0), |acc, i| acc * zinv + c[i])
        };
        poly(&self.b) / poly(&self.a)
    }
}

#[cfg(test)]
mod tests;
