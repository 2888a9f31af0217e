//! Zero-phase low-pass filtering: a 2nd-order Butterworth section run forward and then backward
//! (the magnitude squared, no phase lag), and central differences of the filtered signal.
//!
//! A lag between the filtered torque and the filtered motion would read as a model error; run
//! both ways, the filter delays neither. The ends are padded with the signal's odd reflection
//! about its end value (as `filtfilt` does) so that the filter starts on a continuation of the
//! signal instead of a step; the first and last samples are still the least trustworthy and the
//! fit leaves them out.

use std::f64::consts::{PI, SQRT_2};

/// A 2nd-order Butterworth low-pass (bilinear transform, cutoff pre-warped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth2 {
    b: [f64; 3],
    a: [f64; 2],
    /// Samples over which the filter's response has settled, what the ends are padded with.
    settle: usize,
}

impl Butterworth2 {
    /// The low-pass of cutoff `cutoff_hz` for samples `period_s` apart; `None` unless
    /// 0 < cutoff < Nyquist.
    pub fn new(cutoff_hz: f64, period_s: f64) -> Option<Self> {
        let nyquist = 0.5 / period_s;
        if !(cutoff_hz > 0.0 && cutoff_hz < nyquist && period_s > 0.0) {
            return None;
        }
        let k = (PI * cutoff_hz * period_s).tan();
        let norm = 1.0 / (1.0 + SQRT_2 * k + k * k);
        let b0 = k * k * norm;
        Some(Self {
            b: [b0, 2.0 * b0, b0],
            a: [
                2.0 * (k * k - 1.0) * norm,
                (1.0 - SQRT_2 * k + k * k) * norm,
            ],
            // Ten periods of the cutoff's angular frequency, 1/(2π f_c) each, in samples: the
            // pole pair's transient (time constant √2/(2π f_c)) has decayed to under 1e-3 there.
            settle: (10.0 / (2.0 * PI * cutoff_hz * period_s)).ceil() as usize + 1,
        })
    }

    /// Samples the ends are padded with.
    pub fn settle_samples(&self) -> usize {
        self.settle
    }

    /// One pass over `x` in place (transposed direct form II), started at rest on `x[0]`.
    fn pass(&self, x: &mut [f64]) {
        let Some(&x0) = x.first() else {
            return;
        };
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        // The state at rest on x0 (the DC gain is 1).
        let (mut z1, mut z2) = ((1.0 - b0) * x0, (b2 - a2) * x0);
        for v in x.iter_mut() {
            let input = *v;
            let y = b0 * input + z1;
            z1 = b1 * input - a1 * y + z2;
            z2 = b2 * input - a2 * y;
            *v = y;
        }
    }

    /// The zero-phase filtered `x` (forward, then backward), padded at both ends.
    pub fn filtfilt(&self, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        if n < 2 {
            return x.to_vec();
        }
        let pad = self.settle.min(n - 1);
        let mut padded = Vec::with_capacity(n + 2 * pad);
        let (first, last) = (x[0], x[n - 1]);
        padded.extend((1..=pad).rev().map(|i| 2.0 * first - x[i]));
        padded.extend_from_slice(x);
        padded.extend((1..=pad).map(|i| 2.0 * last - x[n - 1 - i]));
        self.pass(&mut padded);
        padded.reverse();
        self.pass(&mut padded);
        padded.reverse();
        padded[pad..pad + n].to_vec()
    }
}

/// Central differences of `x` sampled `period_s` apart (one-sided at the ends).
pub fn derivative(x: &[f64], period_s: f64) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|k| match k {
            _ if n < 2 => 0.0,
            0 => (x[1] - x[0]) / period_s,
            k if k == n - 1 => (x[k] - x[k - 1]) / period_s,
            k => (x[k + 1] - x[k - 1]) / (2.0 * period_s),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cutoff_is_half_power_after_both_passes_squared() {
        // Forward-backward: the gain at the cutoff is |H|² = 1/2; far below it 1, far above ≈ 0.
        let period = 0.0005;
        let f = Butterworth2::new(20.0, period).unwrap();
        let gain = |hz: f64| {
            let n = 40_000;
            let x: Vec<f64> = (0..n)
                .map(|k| (2.0 * PI * hz * k as f64 * period).sin())
                .collect();
            let y = f.filtfilt(&x);
            // Amplitude in the middle, away from the ends.
            let mid = &y[n / 4..3 * n / 4];
            mid.iter().fold(0.0f64, |m, v| m.max(v.abs()))
        };
        assert!((gain(1.0) - 1.0).abs() < 1e-3, "{}", gain(1.0));
        assert!((gain(20.0) - 0.5).abs() < 0.01, "{}", gain(20.0));
        assert!(gain(200.0) < 1e-3, "{}", gain(200.0));
    }

    #[test]
    fn zero_phase_keeps_a_peak_where_it_is_and_a_ramp_exact() {
        let period = 0.001;
        let f = Butterworth2::new(10.0, period).unwrap();
        let n = 2001;
        let x: Vec<f64> = (0..n)
            .map(|k| (-((k as f64 - 1000.0) * period / 0.05).powi(2)).exp())
            .collect();
        let y = f.filtfilt(&x);
        let peak = (0..n).max_by(|&a, &b| y[a].total_cmp(&y[b])).unwrap();
        assert_eq!(peak, 1000, "no lag");
        // The odd reflection continues a ramp: away from the ends (the samples the fit keeps),
        // the filtered ramp is the ramp, the forward lag undone by the backward pass.
        let ramp: Vec<f64> = (0..1000).map(|k| 3.0 + 0.01 * k as f64).collect();
        let filtered = f.filtfilt(&ramp);
        let settle = f.settle_samples();
        for (a, b) in ramp
            .iter()
            .zip(&filtered)
            .skip(settle)
            .take(1000 - 2 * settle)
        {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        let d = derivative(&ramp, 0.5);
        assert!(d.iter().all(|v| (v - 0.02).abs() < 1e-12));
    }

    #[test]
    fn a_cutoff_at_or_over_nyquist_is_refused() {
        assert!(Butterworth2::new(1000.0, 0.0005).is_none());
        assert!(Butterworth2::new(0.0, 0.0005).is_none());
        assert!(Butterworth2::new(999.0, 0.0005).is_some());
    }
}
