//! Kalman filters: a constant-acceleration filter on encoder position (speed and
//! acceleration for the controller) and the slope baseline with a static
//! inclinometer model (`y = th + x''/g`), the classical approach the paper
//! compares against.

use nalgebra::{Matrix1x3, Matrix2, Matrix2x4, Matrix3, Matrix4, Vector2, Vector3, Vector4};

/// Process noise of a constant-acceleration model driven by white jerk.
fn jerk_noise(t: f64, psd: f64) -> Matrix3<f64> {
    let (t2, t3) = (t * t, t * t * t);
    let (t4, t5) = (t3 * t, t3 * t2);
    Matrix3::new(
        t5 / 20.0,
        t4 / 8.0,
        t3 / 6.0,
        t4 / 8.0,
        t3 / 3.0,
        t2 / 2.0,
        t3 / 6.0,
        t2 / 2.0,
        t,
    ) * psd
}

fn ca_transition(t: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, t, 0.5 * t * t, 0.0, 1.0, t, 0.0, 0.0, 1.0)
}

/// [x, v, a] from noisy position.
#[derive(Debug, Clone, Copy)]
pub struct MotionFilter {
    x: Vector3<f64>,
    p: Matrix3<f64>,
    f: Matrix3<f64>,
    q: Matrix3<f64>,
    r: f64,
}

impl MotionFilter {
    /// `position_noise` is the standard deviation of one position measurement.
    pub fn new(t_s: f64, jerk_psd: f64, position_noise: f64) -> Self {
        Self {
            x: Vector3::zeros(),
            p: Matrix3::identity() * 1e-6,
            f: ca_transition(t_s),
            q: jerk_noise(t_s, jerk_psd),
            r: position_noise * position_noise,
        }
    }

    pub fn reset(&mut self, position: f64) {
        self.x = Vector3::new(position, 0.0, 0.0);
        self.p = Matrix3::identity() * 1e-6;
    }

    /// Start over at `position` after a gap, rolling at about `speed` (the
    /// gap's mean) with an unknown acceleration: the next positions decide.
    pub fn restart(&mut self, position: f64, speed: f64) {
        self.x = Vector3::new(position, speed, 0.0);
        self.p = Matrix3::from_diagonal(&Vector3::new(1e-6, 0.25, 25.0));
    }

    /// The position estimate.
    pub fn position(&self) -> f64 {
        self.x[0]
    }

    /// Predict to this sample without a measurement (the encoders' frames
    /// are missing); returns [x, v, a].
    pub fn predict(&mut self) -> [f64; 3] {
        self.x = self.f * self.x;
        self.p = self.f * self.p * self.f.transpose() + self.q;
        [self.x[0], self.x[1], self.x[2]]
    }

    /// Predict to this sample and correct with its position; returns [x, v, a].
    pub fn step(&mut self, position: f64) -> [f64; 3] {
        self.x = self.f * self.x;
        self.p = self.f * self.p * self.f.transpose() + self.q;
        let h = Matrix1x3::new(1.0, 0.0, 0.0);
        let s = (h * self.p * h.transpose())[0] + self.r;
        let k = self.p * h.transpose() / s;
        let innovation = position - self.x[0];
        self.x += k * innovation;
        self.p = (Matrix3::identity() - k * h) * self.p;
        [self.x[0], self.x[1], self.x[2]]
    }
}

/// Slope baseline: states [x, v, a, th]; measures encoder position and
/// `y1 = th + a/g` (no sensor dynamics).
#[derive(Debug, Clone, Copy)]
pub struct SlopeKalman {
    x: Vector4<f64>,
    p: Matrix4<f64>,
    f: Matrix4<f64>,
    q: Matrix4<f64>,
    h: Matrix2x4<f64>,
    r: Matrix2<f64>,
}

impl SlopeKalman {
    pub fn new(
        t_s: f64,
        jerk_psd: f64,
        slope_psd: f64,
        position_noise: f64,
        incl_noise_rad: f64,
        gravity: f64,
    ) -> Self {
        let mut f = Matrix4::identity();
        f.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&ca_transition(t_s));
        let mut q = Matrix4::zeros();
        q.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&jerk_noise(t_s, jerk_psd));
        q[(3, 3)] = slope_psd * t_s;
        Self {
            x: Vector4::zeros(),
            p: Matrix4::identity() * 1e-6,
            f,
            q,
            h: Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0 / gravity, 1.0),
            r: Matrix2::new(
                position_noise * position_noise,
                0.0,
                0.0,
                incl_noise_rad * incl_noise_rad,
            ),
        }
    }

    pub fn reset(&mut self, position: f64, slope: f64) {
        self.x = Vector4::new(position, 0.0, 0.0, slope);
        self.p = Matrix4::identity() * 1e-6;
    }

    /// Returns the slope estimate.
    pub fn step(&mut self, position: f64, y1: f64) -> f64 {
        self.x = self.f * self.x;
        self.p = self.f * self.p * self.f.transpose() + self.q;
        let s = self.h * self.p * self.h.transpose() + self.r;
        let Some(s_inv) = s.try_inverse() else {
            return self.x[3];
        };
        let k = self.p * self.h.transpose() * s_inv;
        let innovation = Vector2::new(position, y1) - self.h * self.x;
        self.x += k * innovation;
        self.p = (Matrix4::identity() - k * self.h) * self.p;
        self.x[3]
    }
}
