use super::*;

const T: f64 = 0.01;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn zoh_first_order_step_matches_the_analytic_response_at_every_sample() {
    let a = 13.2;
    let mut sys = ContinuousTf::first_order_low_pass(a)
        .unwrap()
        .zoh(T)
        .unwrap();
    for k in 0..200 {
        let t = k as f64 * T;
        let expected = 1.0 - (-a * t).exp();
        assert!(close(sys.output(1.0), expected, 1e-12), "k={k}");
        sys.advance(1.0);
    }
}

#[test]
fn zoh_second_order_step_matches_the_underdamped_analytic_response() {
    let (w, zeta) = (12.0, 0.5);
    let mut sys = ContinuousTf::second_order_low_pass(1.0, w, zeta)
        .unwrap()
        .zoh(T)
        .unwrap();
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let phi = (zeta / (1.0 - zeta * zeta).sqrt()).atan();
    for k in 0..300 {
        let t = k as f64 * T;
        // 1 - e^{-zeta w t} cos(wd t - phi) / sqrt(1 - zeta^2)
        let expected =
            1.0 - (-zeta * w * t).exp() * (wd * t - phi).cos() / (1.0 - zeta * zeta).sqrt();
        assert!(close(sys.output(1.0), expected, 1e-10), "k={k}");
        sys.advance(1.0);
    }
}

#[test]
fn tustin_frequency_response_equals_the_continuous_one_at_the_warped_frequency() {
    let g = ContinuousTf::second_order_low_pass(1.0 / 9.81, 12.0, 0.7).unwrap();
    let d = g.tustin(T).unwrap();
    for w in [0.1, 1.0, 5.0, 20.0, 100.0, 250.0] {
        let warped = 2.0 / T * (w * T / 2.0).tan();
        let hd = d.freq_response(w, T);
        let hc = g.freq_response(warped);
        assert!((hd - hc).norm() < 1e-12 * (1.0 + hc.norm()), "w={w}");
    }
}

#[test]
fn tustin_keeps_the_dc_gain_and_settles_on_a_step() {
    let g = ContinuousTf::first_order_low_pass(13.2).unwrap();
    let mut d = g.tustin(T).unwrap();
    assert!(close(d.dc_gain(), 1.0, 1e-12));
    let mut y = 0.0;
    for _ in 0..500 {
        y = d.step(2.0);
    }
    assert!(close(y, 2.0, 1e-9));
    // Tustin's step response tracks the analytic one closely at 100 Hz.
    let mut d = g.tustin(T).unwrap();
    let mut worst: f64 = 0.0;
    for k in 0..100 {
        let y = d.step(1.0);
        let t = k as f64 * T;
        // Tustin responds to the step as if it arrived half a sample earlier.
        let analytic = 1.0 - (-13.2 * (t + T / 2.0)).exp();
        worst = worst.max((y - analytic).abs());
    }
    assert!(worst < 0.01, "worst {worst}");
}

#[test]
fn settle_at_removes_the_start_up_transient() {
    let g = ContinuousTf::second_order_low_pass(1.0, 20.0, 0.707).unwrap();
    let mut d = g.tustin(T).unwrap();
    d.settle_at(0.07);
    for _ in 0..10 {
        assert!(close(d.step(0.07), 0.07, 1e-12));
    }
    let mut z = g.zoh(T).unwrap();
    z.settle_at(0.07);
    for _ in 0..10 {
        assert!(close(z.output(0.07), 0.07, 1e-12));
        z.advance(0.07);
    }
}

#[test]
fn inverse_times_filter_is_g_inverse_f() {
    let g = ContinuousTf::first_order_low_pass(13.2).unwrap();
    let f = ContinuousTf::second_order_low_pass(1.0, 25.0, 0.707).unwrap();
    let p = g.inverse_times(&f).unwrap();
    assert_eq!(p.order(), 2);
    for w in [0.0, 1.0, 13.2, 40.0] {
        let expected = f.freq_response(w) / g.freq_response(w);
        assert!((p.freq_response(w) - expected).norm() < 1e-12);
    }
    // Inverting a strictly proper system without a filter is refused.
    let one = ContinuousTf::new(&[1.0], &[1.0]).unwrap();
    assert!(matches!(
        g.inverse_times(&one),
        Err(LtiError::Improper { .. })
    ));
}

#[test]
fn times_s_pow_differentiates_and_refuses_improper_results() {
    let ga = ContinuousTf::second_order_low_pass(1.0, 12.0, 0.7).unwrap();
    let s2ga = ga.times_s_pow(2).unwrap();
    let w = 3.0;
    let expected = ga.freq_response(w) * Complex::new(-w * w, 0.0);
    assert!((s2ga.freq_response(w) - expected).norm() < 1e-12);
    assert!(s2ga.times_s_pow(1).is_err());
}

#[test]
fn bad_coefficients_are_refused_with_a_reason() {
    assert_eq!(ContinuousTf::new(&[], &[1.0]), Err(LtiError::Empty));
    assert_eq!(
        ContinuousTf::new(&[1.0], &[0.0, 1.0]),
        Err(LtiError::LeadingZeroDenominator)
    );
    assert_eq!(
        ContinuousTf::new(&[f64::NAN], &[1.0, 1.0]),
        Err(LtiError::NotFinite)
    );
    assert!(matches!(
        ContinuousTf::new(&[1.0, 0.0, 0.0], &[1.0, 1.0]),
        Err(LtiError::Improper { .. })
    ));
    assert_eq!(
        ContinuousTf::new(&[1.0], &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]),
        Err(LtiError::TooHighOrder(5))
    );
    let g = ContinuousTf::first_order_low_pass(1.0).unwrap();
    assert_eq!(g.tustin(0.0), Err(LtiError::BadPeriod));
}

#[test]
fn state_space_realisation_has_the_same_frequency_response() {
    let g = ContinuousTf::new(&[2.0, 3.0, 5.0], &[1.0, 4.0, 7.0]).unwrap();
    let ss = g.state_space();
    for w in [0.0, 0.5, 3.0, 30.0] {
        let s = Complex::new(0.0, w);
        let a = ss.a.map(|v| Complex::new(v, 0.0));
        let si_a = SMatrix::<Complex<f64>, MAX_ORDER, MAX_ORDER>::identity() * s - a;
        // Only the first `order` states are live; solve on that block.
        let n = g.order();
        let block = si_a.view((0, 0), (n, n)).clone_owned();
        let b = ss.b.map(|v| Complex::new(v, 0.0)).rows(0, n).clone_owned();
        let c =
            ss.c.map(|v| Complex::new(v, 0.0))
                .columns(0, n)
                .clone_owned();
        let x = block.lu().solve(&b).unwrap();
        let h = (c * x)[0] + ss.d;
        assert!((h - g.freq_response(w)).norm() < 1e-12, "w={w}");
    }
}
