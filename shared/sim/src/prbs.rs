//! Maximum-length pseudo-random binary sequences (the paper's identification
//! input), from a Galois LFSR: period `2^order - 1` bits, each bit held for
//! `hold` samples, values `+-amplitude`. Allocation-free per sample, so the
//! plant can drive its identification rig with it.

/// Feedback masks of primitive polynomials, for orders 2..=16.
const MASKS: [u32; 15] = [
    0x3, 0x6, 0xC, 0x14, 0x30, 0x60, 0xB8, 0x110, 0x240, 0x500, 0xE08, 0x1C80, 0x3802, 0x6000,
    0xD008,
];

/// The sequence, one sample per [`Prbs::next_sample`].
#[derive(Debug, Clone)]
pub struct Prbs {
    mask: u32,
    state: u32,
    amplitude: f64,
    hold: usize,
    /// Samples of the current bit still to give.
    left: usize,
    value: f64,
}

impl Prbs {
    pub fn new(order: u32, amplitude: f64, hold: usize) -> Result<Self, String> {
        if !(2..=16).contains(&order) {
            return Err(format!("PRBS order {order} is not within 2..=16"));
        }
        if hold == 0 || !amplitude.is_finite() {
            return Err("hold must be at least 1 and the amplitude finite".into());
        }
        Ok(Self {
            mask: MASKS[(order - 2) as usize],
            state: 1, // any non-zero seed
            amplitude,
            hold,
            left: 0,
            value: 0.0,
        })
    }

    pub fn next_sample(&mut self) -> f64 {
        if self.left == 0 {
            let bit = self.state & 1;
            self.value = if bit == 1 {
                self.amplitude
            } else {
                -self.amplitude
            };
            self.state >>= 1;
            if bit == 1 {
                self.state ^= self.mask;
            }
            self.left = self.hold;
        }
        self.left -= 1;
        self.value
    }
}

/// `samples` samples of the sequence.
pub fn prbs(order: u32, amplitude: f64, samples: usize, hold: usize) -> Result<Vec<f64>, String> {
    let mut g = Prbs::new(order, amplitude, hold)?;
    Ok((0..samples).map(|_| g.next_sample()).collect())
}
