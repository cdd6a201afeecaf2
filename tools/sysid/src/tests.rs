use super::*;
use crate::experiment::{Experiment, run_experiment};

fn repo_config() -> chair_config::ConfigDir {
    chair_config::ConfigDir(std::path::PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config"
    )))
}

#[test]
fn prbs_is_maximum_length_for_every_order() {
    for order in 2..=16u32 {
        let period = (1usize << order) - 1;
        let s = prbs(order, 1.0, 2 * period, 1).unwrap();
        assert_eq!(
            &s[..period],
            &s[period..],
            "order {order} repeats after 2^n - 1"
        );
        // No shorter period, and one more +1 than -1 per period.
        for p in 1..period {
            if period.is_multiple_of(p) {
                assert_ne!(
                    &s[..period - p],
                    &s[p..period],
                    "order {order} has period {p}"
                );
            }
        }
        let ones = s[..period].iter().filter(|v| **v > 0.0).count();
        assert_eq!(ones, period.div_ceil(2), "order {order} is balanced");
    }
    assert!(prbs(1, 1.0, 10, 1).is_err());
    assert_eq!(prbs(5, 2.0, 9, 3).unwrap().len(), 9);
}

/// Noise-free data of a known ARX model: AIC picks its orders and delay, and
/// the coefficients come back to 1e-6.
#[test]
fn aic_picks_the_true_order_on_noise_free_arx_data_and_the_coefficients_match() {
    let (a, b) = ([-1.5, 0.7], [0.5, 0.3]);
    let u = prbs(10, 1.0, 2000, 1).unwrap();
    let mut y = vec![0.0; u.len()];
    for k in 3..u.len() {
        y[k] = -a[0] * y[k - 1] - a[1] * y[k - 2] + b[0] * u[k - 1] + b[1] * u[k - 2];
    }
    let best = &aic_grid(&u, &y, 4, 4, 3)[0];
    assert_eq!((best.na, best.nb, best.nk), (2, 2, 1), "{best:?}");
    for (got, want) in best.a.iter().zip(a).chain(best.b.iter().zip(b)) {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
}

/// The paper's rotary experiment on the simulated UV-1W (noise, bias and
/// quantisation of chair.toml): G_theta's pole within 5 % of 13.2 rad/s.
#[test]
fn the_rotary_experiment_identifies_g_theta_within_5_percent() {
    let data = run_experiment(
        &repo_config(),
        "incl1",
        Experiment::Rotary,
        5.0,
        12,
        4096,
        4,
        1,
    )
    .unwrap();
    let best = &aic_grid(&data.u, &data.y, 4, 4, 3)[0];
    let c = reduce(best, data.t_s, None).unwrap();
    assert_eq!(c.poles.len(), 1, "{c:?} from {best:?}");
    let pole = -c.poles[0].re;
    assert!((pole - 13.2).abs() / 13.2 < 0.05, "pole {pole} rad/s");
    assert!((c.dc_gain - 1.0).abs() < 0.05, "DC gain {}", c.dc_gain);
}

/// The translational experiment: G_A's DC gain and poles within 10 % of the
/// configured `(1/g) 144 / (s^2 + 16.8 s + 144)`.
#[test]
fn the_translational_experiment_identifies_g_a_within_10_percent() {
    let data = run_experiment(
        &repo_config(),
        "incl1",
        Experiment::Translational,
        1.0,
        12,
        4096,
        4,
        2,
    )
    .unwrap();
    let best = &aic_grid(&data.u, &data.y, 4, 4, 3)[0];
    let c = reduce(best, data.t_s, Some(2)).unwrap();
    let want_gain = 1.0 / 9.81;
    assert!(
        (c.dc_gain - want_gain).abs() / want_gain < 0.10,
        "DC gain {}",
        c.dc_gain
    );
    let want = Complex::new(-8.4, (144.0f64 - 8.4 * 8.4).sqrt());
    for p in &c.poles {
        let p = if p.im < 0.0 { p.conj() } else { *p };
        assert!((p - want).norm() / want.norm() < 0.10, "pole {p} vs {want}");
    }
}

/// A rig scenario run on the plant, through the CAN codec like every run:
/// (u, y) in radians / m/s^2 from the PRBS's start on.
fn rig_run(scenario: &str, u: fn(&sim::TickRecord) -> f64) -> (Vec<f64>, Vec<f64>, f64) {
    let run = sim::load::load_run(&repo_config(), scenario, &[]).unwrap();
    let mode = run.scenario.modes[0];
    let sim = sim::run::run(&run.chair, &run.scenario, mode).unwrap();
    let from = run.scenario.rig.as_ref().unwrap().start_s;
    let kept: Vec<_> = sim.records.iter().filter(|r| r.t_s >= from).collect();
    (
        kept.iter().map(|r| u(r)).collect(),
        kept.iter().map(|r| r.incl1_deg.to_radians()).collect(),
        run.chair.period_s(),
    )
}

/// The same experiments as scenarios the plant runs (`sysid-rotary`,
/// `sysid-translational`): the sensor inside the whole simulated chair.
#[test]
fn the_rig_scenarios_identify_both_transfer_functions() {
    let (u, y, t_s) = rig_run("sysid-rotary", |r| r.slope_deg.to_radians());
    let c = reduce(&aic_grid(&u, &y, 4, 4, 3)[0], t_s, Some(1)).unwrap();
    let pole = -c.poles[0].re;
    assert!((pole - 13.2).abs() / 13.2 < 0.05, "pole {pole} rad/s");

    let (u, y, t_s) = rig_run("sysid-translational", |r| r.a_mps2);
    let c = reduce(&aic_grid(&u, &y, 4, 4, 3)[0], t_s, Some(2)).unwrap();
    let want_gain = 14.678899 / 144.0;
    assert!(
        (c.dc_gain - want_gain).abs() / want_gain < 0.10,
        "DC gain {}",
        c.dc_gain
    );
    let want = Complex::new(-8.4, (144.0f64 - 8.4 * 8.4).sqrt());
    for p in &c.poles {
        let p = if p.im < 0.0 { p.conj() } else { *p };
        assert!((p - want).norm() / want.norm() < 0.10, "pole {p} vs {want}");
    }
}

#[test]
fn the_continuous_model_writes_as_chair_toml_does() {
    let c = Continuous {
        dc_gain: 1.0,
        poles: vec![Complex::new(-13.2, 0.0)],
    };
    assert_eq!(
        c.toml(),
        "{ num = [13.200000], den = [1.000000, 13.200000] }"
    );
    let pair = Continuous {
        dc_gain: 0.5,
        poles: vec![Complex::new(-3.0, 4.0), Complex::new(-3.0, -4.0)],
    };
    assert_eq!(pair.den(), vec![1.0, 6.0, 25.0]);
    assert_eq!(pair.num(), 12.5);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    assert!(fit_arx(&[1.0; 5], &[1.0; 4], 1, 1, 0).is_err());
    assert!(
        fit_arx(&[1.0; 5], &[1.0; 5], 2, 2, 1).is_err(),
        "too few samples"
    );
    assert!(fit_arx(&[1.0; 50], &[1.0; 50], 1, 0, 0).is_err());
}
