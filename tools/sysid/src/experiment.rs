//! The paper's two identification experiments on a simulated inclinometer
//! (its transfer functions, noise, bias, quantisation and range from
//! `config/chair.toml`): rotary (a PRBS slope, no acceleration: `G_theta`) and
//! translational (a PRBS acceleration on level ground: `G_A`). Each input is
//! held over a sample period, so the exact (zero-order-hold) discretisation
//! of the models is the physics.

use crate::prbs;
use chair_config::ConfigDir;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use sim::sensors::quantise;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Experiment {
    /// Slope input (rad), zero acceleration.
    Rotary,
    /// Acceleration input (m/s^2), zero slope.
    Translational,
}

/// Samples of one experiment: time, input, inclinometer output (rad).
pub struct Data {
    pub t_s: f64,
    pub time_s: Vec<f64>,
    pub u: Vec<f64>,
    pub y: Vec<f64>,
}

/// Run `experiment` on `sensor` (`incl1` or `incl2`) of the chair in `dir`
/// with a PRBS of `amplitude` (degrees of slope, or m/s^2), `order`,
/// `samples`, each bit held `hold` samples; noise drawn from `seed`.
#[allow(clippy::too_many_arguments)]
pub fn run_experiment(
    dir: &ConfigDir,
    sensor: &str,
    experiment: Experiment,
    amplitude: f64,
    order: u32,
    samples: usize,
    hold: usize,
    seed: u64,
) -> Result<Data, String> {
    let cfg = chair_config::load_chair(&dir.chair_file(), &[]).map_err(|e| e.to_string())?;
    let p = match sensor {
        "incl1" => &cfg.sensors.incl1,
        "incl2" => &cfg.sensors.incl2,
        other => return Err(format!("unknown sensor {other:?}: incl1 or incl2")),
    };
    let t_s = cfg.period_s();
    let zoh = |spec: &onboard::lti::TfSpec| {
        spec.build()
            .and_then(|tf| tf.zoh(t_s))
            .map_err(|e| e.to_string())
    };
    let mut g_theta = zoh(&p.g_theta)?;
    let mut g_accel = zoh(&p.g_accel)?;
    let input = match experiment {
        Experiment::Rotary => prbs(order, amplitude.to_radians(), samples, hold)?,
        Experiment::Translational => prbs(order, amplitude, samples, hold)?,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (noise, bias) = (p.noise_deg.to_radians(), p.bias_deg.to_radians());
    let (resolution, range) = (p.resolution_deg.to_radians(), p.range_deg.to_radians());
    let mut y = Vec::with_capacity(samples);
    for &u in &input {
        let (theta, accel) = match experiment {
            Experiment::Rotary => (u, 0.0),
            Experiment::Translational => (0.0, u),
        };
        let n: f64 = StandardNormal.sample(&mut rng);
        let v = g_theta.output(theta) + g_accel.output(accel) + bias + noise * n;
        y.push(quantise(v.clamp(-range, range), resolution));
        g_theta.advance(theta);
        g_accel.advance(accel);
    }
    Ok(Data {
        t_s,
        time_s: (0..samples).map(|k| k as f64 * t_s).collect(),
        u: input,
        y,
    })
}
