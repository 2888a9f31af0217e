//! The belt's speed from its counts: the counts run over a fixed window of cycles, divided by the
//! window's time. A window, not one cycle, because one cycle holds few counts (25 at 0.5 m/s,
//! 10⁵ counts/m, 2 kHz) and a count more or less is a 4 % step.

use crate::belt::EncoderCount;

/// Cycles in the window.
pub const SPEED_WINDOW: usize = 32;

/// The speed of one belt from the counts of successive cycles.
#[derive(Debug, Clone)]
pub struct SpeedEstimator {
    counts: [EncoderCount; SPEED_WINDOW],
    times: [f64; SPEED_WINDOW],
    next: usize,
    filled: usize,
    counts_per_m: f64,
}

impl SpeedEstimator {
    pub fn new(counts_per_m: f64) -> SpeedEstimator {
        SpeedEstimator {
            counts: [EncoderCount(0); SPEED_WINDOW],
            times: [0.0; SPEED_WINDOW],
            next: 0,
            filled: 0,
            counts_per_m,
        }
    }

    /// Adds the count read at `time_s`; returns the speed over the window [m/s] (0 until two
    /// readings are in).
    pub fn push(&mut self, time_s: f64, count: EncoderCount) -> f64 {
        self.counts[self.next] = count;
        self.times[self.next] = time_s;
        self.next = (self.next + 1) % SPEED_WINDOW;
        self.filled = (self.filled + 1).min(SPEED_WINDOW);
        self.speed_mps()
    }

    /// The speed over the readings in the window [m/s].
    pub fn speed_mps(&self) -> f64 {
        if self.filled < 2 {
            return 0.0;
        }
        let newest = (self.next + SPEED_WINDOW - 1) % SPEED_WINDOW;
        let oldest = (self.next + SPEED_WINDOW - self.filled) % SPEED_WINDOW;
        let dt = self.times[newest] - self.times[oldest];
        if dt <= 0.0 {
            return 0.0;
        }
        self.counts[newest].since(self.counts[oldest]) as f64 / self.counts_per_m / dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_steady_belt_reads_its_speed_through_the_wrap_within_a_count() {
        let mut e = SpeedEstimator::new(100_000.0);
        let start = EncoderCount(u32::MAX - 300);
        let mut v = 0.0;
        for k in 0..200 {
            let t = k as f64 * 0.0005;
            v = e.push(t, start.advanced((0.5 * t * 100_000.0).floor() as i64));
        }
        // One count over the 31-cycle window: 1e-5 m / 15.5 ms.
        assert!((v - 0.5).abs() <= 1e-5 / 0.0155 + 1e-12, "{v}");
    }

    #[test]
    fn a_stopped_belt_reads_zero_and_one_reading_is_no_speed() {
        let mut e = SpeedEstimator::new(1000.0);
        assert_eq!(e.push(0.0, EncoderCount(5)), 0.0);
        for k in 1..40 {
            e.push(k as f64 * 0.001, EncoderCount(5));
        }
        assert_eq!(e.speed_mps(), 0.0);
    }
}
