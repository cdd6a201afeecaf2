//! A figure's spread over the population: p5, p50, p95 and max by nearest
//! rank, from a column read again and again ([`spread_in_passes`]: exact,
//! in memory that does not grow with the number of runs, what `chair trial`
//! and `chair trial merge` of 10^5 or 10^6 people use), checked against
//! the sort of the values in memory.

use serde::Serialize;

/// p5, p50, p95 and max of the finite values (nearest rank), and how many.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    pub n: usize,
    pub p5: f64,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
}

/// The quantiles a spread gives, in `Spread`'s order.
const QUANTILES: [f64; 3] = [0.05, 0.5, 0.95];

/// The nearest rank of quantile `q` among `n` values (1-based).
fn rank(q: f64, n: usize) -> usize {
    ((q * n as f64).ceil() as usize).clamp(1, n)
}

/// The spread by sorting the values in memory: what [`spread_in_passes`]
/// is checked against, bit for bit.
#[cfg(test)]
pub(crate) fn spread(values: &[f64]) -> Option<Spread> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[rank(q, v.len()) - 1];
    Some(Spread {
        n: v.len(),
        p5: at(QUANTILES[0]),
        p50: at(QUANTILES[1]),
        p95: at(QUANTILES[2]),
        max: v[v.len() - 1],
    })
}

/// A key whose unsigned order is `f64::total_cmp`'s.
fn key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 { !b } else { b | 1 << 63 }
}

fn value(k: u64) -> f64 {
    f64::from_bits(if k >> 63 == 1 { k & !(1 << 63) } else { !k })
}

/// The key is found `DIGIT_BITS` at a time: `64 / DIGIT_BITS` passes.
const DIGIT_BITS: u32 = 16;
const PASSES: u32 = 64 / DIGIT_BITS;

/// [`spread`] of a column that `read` feeds, every value once a call
/// (`read` is called `PASSES` = 4 times: a file's column read again).
/// Exact, the same bits as [`spread`]: a radix selection of each rank,
/// 16 bits of its key a pass, in three histograms of 2^16 counts (1.5 MiB)
/// whatever the number of values. A column that reads differently from one
/// pass to the next is an error.
pub fn spread_in_passes(
    mut read: impl FnMut(&mut dyn FnMut(f64)) -> Result<(), String>,
) -> Result<Option<Spread>, String> {
    const BUCKETS: usize = 1 << DIGIT_BITS;
    // Per quantile: the key's digits found so far, and the rank still to
    // go among the values that share them.
    let mut prefix = [0u64; 3];
    let mut left = [0usize; 3];
    let mut counts = vec![[0u32; 3]; BUCKETS];
    let mut n_first = None;
    let mut max = f64::NEG_INFINITY;
    for pass in 0..PASSES {
        let known = pass * DIGIT_BITS;
        let shift = 64 - known - DIGIT_BITS;
        counts.iter_mut().for_each(|c| *c = [0; 3]);
        let mut n = 0usize;
        read(&mut |x: f64| {
            if !x.is_finite() {
                return;
            }
            n += 1;
            if pass == 0 {
                max = max.max(x);
            }
            let k = key(x);
            let digit = ((k >> shift) as usize) & (BUCKETS - 1);
            for q in 0..3 {
                // `checked_shr`: no digits are known in the first pass.
                if k.checked_shr(64 - known).unwrap_or(0) == prefix[q] {
                    counts[digit][q] = counts[digit][q].saturating_add(1);
                }
            }
        })?;
        match n_first {
            None if n == 0 => return Ok(None),
            None => {
                n_first = Some(n);
                for (q, l) in left.iter_mut().enumerate() {
                    *l = rank(QUANTILES[q], n);
                }
            }
            Some(first) if first != n => {
                return Err(format!("the column read {first} values, then {n}"));
            }
            Some(_) => {}
        }
        for q in 0..3 {
            let mut below = 0usize;
            let digit = (0..BUCKETS)
                .find(|&d| {
                    let c = counts[d][q] as usize;
                    if below + c >= left[q] {
                        true
                    } else {
                        below += c;
                        false
                    }
                })
                .ok_or_else(|| "the column changed between passes".to_string())?;
            left[q] -= below;
            prefix[q] = (prefix[q] << DIGIT_BITS) | digit as u64;
        }
    }
    Ok(Some(Spread {
        n: n_first.unwrap_or(0),
        p5: value(prefix[0]),
        p50: value(prefix[1]),
        p95: value(prefix[2]),
        max,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn in_passes(values: &[f64]) -> Option<Spread> {
        spread_in_passes(|feed| {
            values.iter().for_each(|v| feed(*v));
            Ok(())
        })
        .unwrap()
    }

    fn same_bits(a: Option<Spread>, b: Option<Spread>) -> bool {
        match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => {
                a.n == b.n
                    && [a.p5, a.p50, a.p95, a.max]
                        .iter()
                        .zip([b.p5, b.p50, b.p95, b.max])
                        .all(|(x, y)| x.to_bits() == y.to_bits())
            }
            _ => false,
        }
    }

    #[test]
    fn the_keys_order_is_total_cmps() {
        let xs = [-f64::MAX, -1.5, -0.0, 0.0, 1e-300, 2.0, f64::MAX];
        for w in xs.windows(2) {
            assert!(key(w[0]) < key(w[1]), "{} < {}", w[0], w[1]);
        }
        for x in xs {
            assert_eq!(value(key(x)).to_bits(), x.to_bits());
        }
    }

    #[test]
    fn passes_give_the_sorts_spread_on_ties_signs_and_gaps() {
        let cases: [&[f64]; 6] = [
            &[],
            &[f64::NAN, f64::INFINITY],
            &[0.0; 1000],
            &[-0.0, 0.0, -0.0, 1.0],
            &[3.0, -2.0, 1e-310, 7.5, 7.5, f64::NAN, -1e300],
            &[1.0, 1.0 + f64::EPSILON, 1.0 + 2.0 * f64::EPSILON],
        ];
        for values in cases {
            assert!(
                same_bits(in_passes(values), spread(values)),
                "{values:?}: {:?} vs {:?}",
                in_passes(values),
                spread(values)
            );
        }
    }

    #[test]
    fn a_column_that_changes_between_passes_is_refused() {
        let mut call = 0;
        let r = spread_in_passes(|feed| {
            call += 1;
            (0..10 + call).for_each(|v| feed(v as f64));
            Ok(())
        });
        assert!(r.unwrap_err().contains("then"));
    }

    proptest! {
        #[test]
        fn passes_give_the_sorts_spread(values in proptest::collection::vec(
            prop_oneof![any::<f64>(), (0u8..4).prop_map(f64::from), -1e3f64..1e3], 0..300)) {
            prop_assert!(same_bits(in_passes(&values), spread(&values)));
        }
    }
}
