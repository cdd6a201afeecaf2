//! Sensor models: push-rim torque sensors, wheel encoders and the noise, bias,
//! quantisation and range of the inclinometers (their dynamics live in the
//! plant, as physics). All randomness comes from one seeded generator, drawn in
//! a fixed order, so a run is reproducible bit for bit.

use crate::plant::Plant;
use msgs::{Header, Message, SensorSample, SensorStatus};
use onboard::params::{InclinometerParams, SensorParams};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Round to the sensor's resolution (no rounding when the resolution is zero).
pub fn quantise(v: f64, resolution: f64) -> f64 {
    if resolution > 0.0 {
        (v / resolution).round() * resolution
    } else {
        v
    }
}

#[derive(Debug, Clone, Copy)]
struct Incl {
    noise: f64,
    bias: f64,
    resolution: f64,
    range: f64,
}

impl Incl {
    fn new(p: &InclinometerParams) -> Self {
        Self {
            noise: p.noise_deg.to_radians(),
            bias: p.bias_deg.to_radians(),
            resolution: p.resolution_deg.to_radians(),
            range: p.range_deg.to_radians(),
        }
    }
}

/// Turns the plant's true state into one cycle's [`SensorSample`].
pub struct Sensors {
    p: SensorParams,
    incl: [Incl; 2],
    metres_per_count: f64,
    track_width_m: f64,
    rng: ChaCha8Rng,
}

impl Sensors {
    pub fn new(p: &SensorParams, wheel_radius_m: f64, track_width_m: f64, seed: u64) -> Self {
        Self {
            incl: [Incl::new(&p.incl1), Incl::new(&p.incl2)],
            metres_per_count: p.encoder.metres_per_count(wheel_radius_m),
            track_width_m,
            p: p.clone(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    pub fn metres_per_count(&self) -> f64 {
        self.metres_per_count
    }

    fn gaussian(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    pub fn sample(&mut self, tick: u64, stamp_ns: u64, plant: &Plant) -> SensorSample {
        let s = plant.state();
        let t = self.p.torque;
        let mut torque = [0.0; 2];
        for (out, truth) in torque.iter_mut().zip(s.tau_h_nm) {
            let n = self.gaussian();
            let v = truth + t.bias_nm + t.noise_nm * n;
            *out = quantise(v.clamp(-t.range_nm, t.range_nm), t.resolution_nm);
        }
        let y = plant.inclinometer_outputs();
        let mut incl = [0.0; 2];
        for i in 0..2 {
            let n = self.gaussian();
            let m = self.incl[i];
            let v = y[i] + m.bias + m.noise * n;
            incl[i] = quantise(v.clamp(-m.range, m.range), m.resolution);
        }
        let travel = s.wheel_travel_m(self.track_width_m);
        // Encoders count whole increments and wrap like the 32-bit hardware counter.
        let counts = travel.map(|d| (d / self.metres_per_count).floor() as i64 as i32);
        SensorSample {
            header: Header::new(SensorSample::VERSION, tick, stamp_ns),
            tau_h_left_nm: torque[0],
            tau_h_right_nm: torque[1],
            incl1_rad: incl[0],
            incl2_rad: incl[1],
            encoder_left_counts: counts[0],
            encoder_right_counts: counts[1],
            status: SensorStatus::HEALTHY,
            _reserved: 0,
            // What the drives applied over the last period.
            tau_m_left_nm: s.tau_m_nm[0],
            tau_m_right_nm: s.tau_m_nm[1],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantise_rounds_to_the_nearest_step() {
        assert_eq!(quantise(0.26, 0.1), 0.30000000000000004);
        assert_eq!(quantise(-0.24, 0.1), -0.2);
        assert_eq!(quantise(0.123, 0.0), 0.123);
    }
}

/// One reading of a [`SensorSample`], for what faults do to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorReading {
    TorqueLeft,
    TorqueRight,
    EncoderLeft,
    EncoderRight,
    Incl1,
    Incl2,
}

impl SensorReading {
    pub fn is_inclinometer(self) -> bool {
        matches!(self, Self::Incl1 | Self::Incl2)
    }

    pub fn get(self, s: &SensorSample) -> f64 {
        match self {
            Self::TorqueLeft => s.tau_h_left_nm,
            Self::TorqueRight => s.tau_h_right_nm,
            Self::EncoderLeft => f64::from(s.encoder_left_counts),
            Self::EncoderRight => f64::from(s.encoder_right_counts),
            Self::Incl1 => s.incl1_rad,
            Self::Incl2 => s.incl2_rad,
        }
    }

    pub fn set(self, s: &mut SensorSample, v: f64) {
        match self {
            Self::TorqueLeft => s.tau_h_left_nm = v,
            Self::TorqueRight => s.tau_h_right_nm = v,
            Self::EncoderLeft => s.encoder_left_counts = v as i32,
            Self::EncoderRight => s.encoder_right_counts = v as i32,
            Self::Incl1 => s.incl1_rad = v,
            Self::Incl2 => s.incl2_rad = v,
        }
    }
}
