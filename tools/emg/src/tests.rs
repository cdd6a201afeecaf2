use super::*;
use crate::synthetic::{Synthetic, recording};

fn synthetic(seed: u64) -> Synthetic {
    recording(seed, &[0.8, 1.0, 0.6, 1.2, 0.9, 0.7])
}

fn rms(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

#[test]
fn every_stroke_is_found_within_20_ms_and_its_rms_within_2_percent() {
    for seed in 1..=5 {
        let s = synthetic(seed);
        let found = strokes(&s.time_s, &s.grip, &s.effort, &Params::default()).unwrap();
        assert_eq!(found.len(), s.truth.len(), "seed {seed}: {found:?}");
        for (f, &(tg, tr)) in found.iter().zip(&s.truth) {
            assert!(
                (f.grip_s - tg).abs() <= 0.020,
                "seed {seed}: grip {} vs {tg}",
                f.grip_s
            );
            assert!(
                (f.release_s - tr).abs() <= 0.020,
                "seed {seed}: release {} vs {tr}",
                f.release_s
            );
            // Against the RMS of the triceps samples of the true phase.
            let (a, b) = ((tg * 1000.0) as usize, (tr * 1000.0) as usize);
            let want = rms(&s.effort[a..b]);
            assert!(
                (f.rms - want).abs() / want < 0.02,
                "seed {seed}: rms {} vs {want}",
                f.rms
            );
        }
    }
}

#[test]
fn the_first_stroke_is_dropped_and_the_next_four_kept() {
    let s = synthetic(9);
    let p = Params::default();
    let all = strokes(&s.time_s, &s.grip, &s.effort, &p).unwrap();
    let k = kept(&all, &p);
    assert_eq!(k.len(), 4);
    assert_eq!(k[0], all[1]);
    assert_eq!(k[3], all[4]);
}

#[test]
fn bad_recordings_are_errors() {
    let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.001).collect();
    let flat = vec![0.0; 100];
    assert!(
        strokes(&t, &flat, &flat, &Params::default()).is_err(),
        "no bursts"
    );
    assert!(
        strokes(&t[..50], &flat, &flat, &Params::default()).is_err(),
        "lengths"
    );
    let back: Vec<f64> = t.iter().rev().copied().collect();
    assert!(
        strokes(&back, &flat, &flat, &Params::default()).is_err(),
        "time runs back"
    );
}

#[test]
fn iemg_of_a_constant_amplitude_square_wave_is_its_amplitude() {
    let x: Vec<f64> = (0..1000)
        .map(|i| if i % 2 == 0 { 2.0 } else { -2.0 })
        .collect();
    let e = iemg(&x, 50);
    assert!(e.iter().all(|v| (v - 2.0).abs() < 1e-12));
    assert_eq!(mean_sd(&[1.0, 3.0]), Some((2.0, 2f64.sqrt())));
}
