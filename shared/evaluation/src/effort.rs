//! Effort per push stroke, judged as the paper judges it (its EMG evaluation):
//! sigma_RMS of an effort signal over the propulsion phase of each stroke, the
//! first stroke of a condition dropped (the user starts it from rest) and the
//! next four kept, conditions compared by their mean.
//!
//! One method for both sides: `chair-emg` applies it to the triceps EMG with
//! the phases found from the grip channel; the run's metrics apply it to the
//! simulated push-rim torque with the phases of the simulated hand contact. So
//! a simulation and an experiment are judged alike.

use serde::Serialize;

pub use sim::scenario::Selection;

/// One propulsion phase: first and last sample index, both included.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Phase {
    pub first: usize,
    pub last: usize,
}

/// sigma_RMS of `effort - offset` over `phase` (NaN for a phase outside `effort`).
pub fn sigma_rms(effort: &[f64], phase: Phase, offset: f64) -> f64 {
    let Some(seg) = effort.get(phase.first..=phase.last) else {
        return f64::NAN;
    };
    (seg.iter().map(|v| (v - offset).powi(2)).sum::<f64>() / seg.len() as f64).sqrt()
}

/// The phases where `contact` holds: each maximal run of true samples.
pub fn contact_phases(contact: impl IntoIterator<Item = bool>) -> Vec<Phase> {
    let mut out = Vec::new();
    let mut start = None;
    let mut n = 0;
    for (i, on) in contact.into_iter().enumerate() {
        match (on, start) {
            (true, None) => start = Some(i),
            (false, Some(first)) => {
                out.push(Phase { first, last: i - 1 });
                start = None;
            }
            _ => {}
        }
        n = i + 1;
    }
    if let Some(first) = start {
        out.push(Phase { first, last: n - 1 });
    }
    out
}

/// One condition's verdict: the kept strokes' sigma_RMS, their mean and sample SD.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Condition {
    pub strokes: Vec<f64>,
    pub mean: f64,
    pub sd: f64,
}

impl Condition {
    /// The condition of every stroke's sigma_RMS `all` (in order), `None` when
    /// the selection keeps nothing.
    pub fn of(all: &[f64], selection: &Selection) -> Option<Self> {
        let strokes = selection.apply(all);
        let (mean, sd) = mean_sd(&strokes)?;
        Some(Self { strokes, mean, sd })
    }
}

/// Mean and sample standard deviation (0 for one value, `None` for none).
pub fn mean_sd(v: &[f64]) -> Option<(f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    Some((m, sd))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_phases_are_the_runs_of_contact_including_one_at_the_end() {
        let c = [false, true, true, false, false, true, false, true, true];
        assert_eq!(
            contact_phases(c),
            vec![
                Phase { first: 1, last: 2 },
                Phase { first: 5, last: 5 },
                Phase { first: 7, last: 8 },
            ]
        );
        assert!(contact_phases([false; 4]).is_empty());
        assert!(contact_phases(std::iter::empty()).is_empty());
    }

    #[test]
    fn sigma_rms_is_the_rms_about_the_offset_over_the_phase_only() {
        let e = [100.0, 3.0, -3.0, 3.0, 100.0];
        let p = Phase { first: 1, last: 3 };
        assert_eq!(sigma_rms(&e, p, 0.0), 3.0);
        assert_eq!(sigma_rms(&e, Phase { first: 1, last: 1 }, 1.0), 2.0);
        assert!(sigma_rms(&e, Phase { first: 3, last: 9 }, 0.0).is_nan());
    }

    #[test]
    fn the_papers_selection_drops_the_first_stroke_and_keeps_four() {
        let all = [9.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let c = Condition::of(&all, &Selection::default()).unwrap();
        assert_eq!(c.strokes, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(c.mean, 2.5);
        assert!((c.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(Condition::of(&[9.0], &Selection::default()), None);
    }
}
