//! Latency recording for the bench: the project's log-linear [`Histogram`] (percentiles within
//! 3.1 %, exact min and max) plus a coarse band count (1-2-5 steps from 1 µs to 100 ms) so a
//! report can show the shape of the distribution, not only its percentiles.

use delta_rt_support::Histogram;
use serde::{Deserialize, Serialize};

/// Upper edges of the bands [ns]; one more band holds everything above the last edge.
pub const BAND_EDGES_NS: [u64; 16] = [
    1_000,
    2_000,
    5_000,
    10_000,
    20_000,
    50_000,
    100_000,
    200_000,
    500_000,
    1_000_000,
    2_000_000,
    5_000_000,
    10_000_000,
    20_000_000,
    50_000_000,
    100_000_000,
];

/// A histogram and the band counts, recorded together. O(1) and allocation-free per value.
#[derive(Clone)]
pub struct Recorder {
    pub hist: Histogram,
    bands: [u64; BAND_EDGES_NS.len() + 1],
}

impl Default for Recorder {
    fn default() -> Self {
        Self::new()
    }
}

impl Recorder {
    pub const fn new() -> Self {
        Self {
            hist: Histogram::new(),
            bands: [0; BAND_EDGES_NS.len() + 1],
        }
    }

    /// A recorder holding what `hist` holds. The bands are filled bucket by bucket, each bucket
    /// placed by its smallest value (a bucket straddling a band edge goes wholly below it).
    pub fn from_histogram(hist: &Histogram) -> Self {
        let mut bands = [0; BAND_EDGES_NS.len() + 1];
        for (lo, _, count) in hist.buckets() {
            bands[band_of(lo)] += count;
        }
        Self {
            hist: hist.clone(),
            bands,
        }
    }

    pub fn record(&mut self, ns: u64) {
        self.hist.record(ns);
        self.bands[band_of(ns)] += 1;
    }

    pub fn merge(&mut self, other: &Recorder) {
        self.hist.merge(&other.hist);
        for (a, b) in self.bands.iter_mut().zip(other.bands.iter()) {
            *a += b;
        }
    }

    pub fn count(&self) -> u64 {
        self.hist.count()
    }

    /// Percentiles and bands in µs, for the report.
    pub fn latency(&self) -> Latency {
        let us = |ns: u64| ns as f64 / 1000.0;
        let at = |q: f64| us(self.hist.value_at_quantile(q).unwrap_or(0));
        let s = self.hist.summary();
        let bands = self
            .bands
            .iter()
            .enumerate()
            .map(|(i, &count)| Band {
                from_us: if i == 0 {
                    0.0
                } else {
                    us(BAND_EDGES_NS[i - 1])
                },
                to_us: BAND_EDGES_NS.get(i).map(|&e| us(e)),
                count,
            })
            .collect();
        Latency {
            count: s.count,
            min: us(s.min),
            p50: us(s.p50),
            p90: us(s.p90),
            p99: us(s.p99),
            p999: us(s.p999),
            p9999: at(0.9999),
            max: us(s.max),
            mean: us(s.mean),
            bands,
        }
    }
}

/// The band of `ns`: the first whose upper edge is above it.
pub fn band_of(ns: u64) -> usize {
    BAND_EDGES_NS
        .iter()
        .position(|&edge| ns < edge)
        .unwrap_or(BAND_EDGES_NS.len())
}

/// One band: values in `[from_us, to_us)`; `to_us` is `None` for the last, open band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Band {
    pub from_us: f64,
    pub to_us: Option<f64>,
    pub count: u64,
}

/// A latency distribution in µs. Percentiles are the upper edge of the histogram bucket holding
/// them (never below the truth, at most 3.1 % above); min and max are exact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    pub count: u64,
    pub min: f64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub p9999: f64,
    pub max: f64,
    pub mean: f64,
    pub bands: Vec<Band>,
}

/// A duration in µs, with a unit that keeps it short: `850 ns`, `12.3 µs`, `4.56 ms`.
pub fn fmt_us(us: f64) -> String {
    if us == 0.0 {
        "0".into()
    } else if us < 1.0 {
        format!("{:.0} ns", us * 1000.0)
    } else if us < 1000.0 {
        let prec = if us < 10.0 { 2 } else { 1 };
        format!("{us:.prec$} µs")
    } else {
        format!("{:.2} ms", us / 1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_split_at_their_edges() {
        assert_eq!(band_of(0), 0);
        assert_eq!(band_of(999), 0);
        assert_eq!(band_of(1_000), 1);
        assert_eq!(band_of(49_999), 5);
        assert_eq!(band_of(50_000), 6);
        assert_eq!(band_of(99_999_999), 15);
        assert_eq!(band_of(100_000_000), 16);
        assert_eq!(band_of(u64::MAX), 16);
    }

    #[test]
    fn latency_reports_percentiles_and_bands() {
        let mut r = Recorder::new();
        for _ in 0..990 {
            r.record(30_000);
        }
        for _ in 0..9 {
            r.record(300_000);
        }
        r.record(120_000_000);
        let l = r.latency();
        assert_eq!(l.count, 1000);
        assert_eq!(l.min, 30.0);
        assert_eq!(l.max, 120_000.0);
        assert!(l.p50 >= 30.0 && l.p50 <= 30.0 * 33.0 / 32.0);
        assert!(l.p99 >= 30.0 && l.p99 <= 31.0);
        assert!(l.p999 >= 300.0 && l.p999 <= 310.0);
        let rows: Vec<(f64, Option<f64>, u64)> = l
            .bands
            .iter()
            .filter(|b| b.count > 0)
            .map(|b| (b.from_us, b.to_us, b.count))
            .collect();
        assert_eq!(
            rows,
            vec![
                (20.0, Some(50.0), 990),
                (200.0, Some(500.0), 9),
                (100_000.0, None, 1)
            ]
        );
    }

    #[test]
    fn merge_adds_bands_and_counts() {
        let (mut a, mut b) = (Recorder::new(), Recorder::new());
        a.record(1_500);
        b.record(1_600);
        b.record(7_000_000);
        a.merge(&b);
        let l = a.latency();
        assert_eq!(l.count, 3);
        assert_eq!(l.bands[1].count, 2);
        assert_eq!(l.bands[12].count, 1);
    }

    #[test]
    fn formats_durations() {
        assert_eq!(fmt_us(0.0), "0");
        assert_eq!(fmt_us(0.75), "750 ns");
        assert_eq!(fmt_us(1.234), "1.23 µs");
        assert_eq!(fmt_us(33.04), "33.0 µs");
        assert_eq!(fmt_us(189_000.0), "189.00 ms");
    }
}
