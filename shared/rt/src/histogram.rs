//! Fixed-memory histograms of nanosecond durations, log-linear like HdrHistogram: values below
//! 64 ns exactly, above that 32 buckets per power of two, so a reported percentile is within
//! 1/32 (3.1 %) of the truth. Range up to 2^40 ns (18 min); larger values land in the last
//! bucket and are counted as saturated. The exact minimum and maximum are kept beside the buckets.
//!
//! Recording is O(1), allocation-free and branch-light: fit for the real-time loop. The buckets
//! are inline (9 KiB per histogram), so construct once, before the loop.

/// Linear sub-buckets per power of two: 2^5.
const SUB_BITS: u32 = 5;
const SUB: usize = 1 << SUB_BITS;
/// Values below 2^40 ns are resolved.
const MAX_BITS: u32 = 40;
/// Buckets: 64 exact ones, then 32 per power of two from 2^6 to 2^39.
pub const BUCKETS: usize = (MAX_BITS - SUB_BITS + 1) as usize * SUB;
/// Largest value resolved by a bucket of its own.
pub const MAX_TRACKABLE: u64 = (1 << MAX_BITS) - 1;

#[derive(Clone)]
pub struct Histogram {
    counts: [u64; BUCKETS],
    count: u64,
    saturated: u64,
    min: u64,
    max: u64,
    sum: u128,
}

/// Percentiles of one histogram (ns). All zero for an empty one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Summary {
    pub count: u64,
    pub min: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
    pub mean: u64,
}

/// Bucket of `v` (for `v <= MAX_TRACKABLE`).
fn index_of(v: u64) -> usize {
    if v < 2 * SUB as u64 {
        return v as usize;
    }
    // v >= 64: e = floor(log2 v) >= 6, shift >= 1, and v >> shift lies in [32, 64).
    let e = 63 - v.leading_zeros();
    let shift = e - SUB_BITS;
    shift as usize * SUB + (v >> shift) as usize
}

/// Smallest and largest value of bucket `i`.
fn bounds_of(i: usize) -> (u64, u64) {
    if i < 2 * SUB {
        return (i as u64, i as u64);
    }
    let shift = (i / SUB - 1) as u32;
    let mantissa = (i % SUB + SUB) as u64;
    let lo = mantissa << shift;
    (lo, lo + (1 << shift) - 1)
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    pub const fn new() -> Self {
        Self {
            counts: [0; BUCKETS],
            count: 0,
            saturated: 0,
            min: u64::MAX,
            max: 0,
            sum: 0,
        }
    }

    pub fn record(&mut self, value_ns: u64) {
        let i = if value_ns > MAX_TRACKABLE {
            self.saturated += 1;
            BUCKETS - 1
        } else {
            index_of(value_ns)
        };
        self.counts[i] += 1;
        self.count += 1;
        self.sum += u128::from(value_ns);
        self.min = self.min.min(value_ns);
        self.max = self.max.max(value_ns);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// Values above [`MAX_TRACKABLE`] (their percentiles read as the exact maximum).
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    pub fn min(&self) -> Option<u64> {
        (self.count > 0).then_some(self.min)
    }

    pub fn max(&self) -> Option<u64> {
        (self.count > 0).then_some(self.max)
    }

    pub fn mean(&self) -> Option<u64> {
        (self.count > 0).then(|| (self.sum / u128::from(self.count)) as u64)
    }

    /// The value at quantile `q` (0..=1): the upper edge of the bucket holding the
    /// `ceil(q * count)`-th smallest value, clamped to the exact minimum and maximum, so it is
    /// never below the true quantile and at most 3.1 % above it. `None` when empty.
    pub fn value_at_quantile(&self, q: f64) -> Option<u64> {
        if self.count == 0 {
            return None;
        }
        let q = if q.is_nan() { 1.0 } else { q.clamp(0.0, 1.0) };
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let upper = if i == BUCKETS - 1 {
                    self.max
                } else {
                    bounds_of(i).1
                };
                return Some(upper.clamp(self.min, self.max));
            }
        }
        Some(self.max)
    }

    pub fn summary(&self) -> Summary {
        if self.count == 0 {
            return Summary::default();
        }
        let at = |q| self.value_at_quantile(q).unwrap_or(0);
        Summary {
            count: self.count,
            min: self.min,
            p50: at(0.5),
            p90: at(0.9),
            p99: at(0.99),
            p999: at(0.999),
            max: self.max,
            mean: self.mean().unwrap_or(0),
        }
    }

    /// Adds `other`'s counts to this one (e.g. per-thread histograms into a report).
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.count += other.count;
        self.saturated += other.saturated;
        self.sum += other.sum;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
    }

    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// The non-empty buckets as (smallest value, largest value, count), in order.
    pub fn buckets(&self) -> impl Iterator<Item = (u64, u64, u64)> + '_ {
        self.counts
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0)
            .map(|(i, &c)| {
                let (lo, hi) = bounds_of(i);
                (lo, hi, c)
            })
    }
}

/// The layout a [`HistogramRecord`]'s bucket indices refer to: 64 exact buckets, then
/// 2^5 per power of two up to 2^40 ns.
pub const RECORD_LAYOUT: &str = "log-linear/sub-bits=5/max-bits=40";

/// A [`Histogram`] as it goes into a file (a process summary): the non-empty buckets as
/// `(index, count)` in index order, plus the exact extremes and sum. Reading it back with
/// [`Histogram::from_record`] gives the same histogram, so runs can be pooled after the fact.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct HistogramRecord {
    /// Always [`RECORD_LAYOUT`]; a record of another layout is refused on reading.
    pub layout: String,
    pub count: u64,
    pub saturated: u64,
    /// Exact minimum and maximum (0 and 0 when empty).
    pub min_ns: u64,
    pub max_ns: u64,
    /// Read through `deserialize_any`, so that a record inside a summary with a flattened part
    /// reads back too (serde buffers such a summary, and its buffer has no 128-bit integers).
    #[serde(deserialize_with = "sum_ns_any")]
    pub sum_ns: u128,
    pub buckets: Vec<(u32, u64)>,
}

/// A sum of nanoseconds given as any non-negative integer the format has.
fn sum_ns_any<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<u128, D::Error> {
    struct Sum;
    impl serde::de::Visitor<'_> for Sum {
        type Value = u128;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a non-negative integer number of nanoseconds")
        }
        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<u128, E> {
            Ok(u128::from(v))
        }
        fn visit_u128<E: serde::de::Error>(self, v: u128) -> Result<u128, E> {
            Ok(v)
        }
        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<u128, E> {
            u128::try_from(v).map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
        }
    }
    deserializer.deserialize_any(Sum)
}

/// Why a [`HistogramRecord`] does not describe a histogram.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HistogramRecordError {
    #[error("histogram layout {found:?}: allowed only {RECORD_LAYOUT:?}")]
    Layout { found: String },
    #[error("histogram bucket index {index}: allowed 0..={max}, strictly increasing")]
    Index { index: u32, max: usize },
    #[error("histogram bucket {index} has count 0: only non-empty buckets are listed")]
    EmptyBucket { index: u32 },
    #[error("histogram count {count}: the buckets hold {buckets}")]
    Count { count: u64, buckets: u64 },
    #[error("histogram saturated {saturated}: allowed at most the last bucket's {last}")]
    Saturated { saturated: u64, last: u64 },
    #[error(
        "histogram min_ns {min_ns} / max_ns {max_ns}: must lie in the first ({first_lo}..={first_hi}) \
         and last ({last_lo}..) non-empty bucket"
    )]
    Extremes {
        min_ns: u64,
        max_ns: u64,
        first_lo: u64,
        first_hi: u64,
        last_lo: u64,
    },
}

impl Histogram {
    pub fn to_record(&self) -> HistogramRecord {
        HistogramRecord {
            layout: RECORD_LAYOUT.into(),
            count: self.count,
            saturated: self.saturated,
            min_ns: self.min().unwrap_or(0),
            max_ns: self.max().unwrap_or(0),
            sum_ns: self.sum,
            buckets: self
                .counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0)
                .map(|(i, &c)| (i as u32, c))
                .collect(),
        }
    }

    /// The histogram a record describes, after checking that it is one.
    pub fn from_record(r: &HistogramRecord) -> Result<Histogram, HistogramRecordError> {
        if r.layout != RECORD_LAYOUT {
            return Err(HistogramRecordError::Layout {
                found: r.layout.clone(),
            });
        }
        let mut h = Histogram::new();
        let mut previous: Option<u32> = None;
        for &(index, count) in &r.buckets {
            if index as usize >= BUCKETS || previous.is_some_and(|p| index <= p) {
                return Err(HistogramRecordError::Index {
                    index,
                    max: BUCKETS - 1,
                });
            }
            if count == 0 {
                return Err(HistogramRecordError::EmptyBucket { index });
            }
            h.counts[index as usize] = count;
            h.count = h.count.saturating_add(count);
            previous = Some(index);
        }
        if h.count != r.count {
            return Err(HistogramRecordError::Count {
                count: r.count,
                buckets: h.count,
            });
        }
        let last = h.counts[BUCKETS - 1];
        if r.saturated > last {
            return Err(HistogramRecordError::Saturated {
                saturated: r.saturated,
                last,
            });
        }
        if let (Some(&(first, _)), Some(&(final_index, _))) = (r.buckets.first(), r.buckets.last())
        {
            let (first_lo, first_hi) = bounds_of(first as usize);
            let (last_lo, last_hi) = bounds_of(final_index as usize);
            let max_fits = if final_index as usize == BUCKETS - 1 {
                r.max_ns >= last_lo
            } else {
                r.max_ns >= last_lo && r.max_ns <= last_hi
            };
            if !(first_lo..=first_hi).contains(&r.min_ns) || !max_fits {
                return Err(HistogramRecordError::Extremes {
                    min_ns: r.min_ns,
                    max_ns: r.max_ns,
                    first_lo,
                    first_hi,
                    last_lo,
                });
            }
            h.min = r.min_ns;
            h.max = r.max_ns;
        }
        h.saturated = r.saturated;
        h.sum = r.sum_ns;
        Ok(h)
    }
}

impl std::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Histogram")
            .field("summary", &self.summary())
            .field("saturated", &self.saturated)
            .finish()
    }
}

/// The per-cycle timing of a real-time loop: wake latency, compute time, slack.
///
/// Slack (time left before the deadline) is negative on a miss: the histogram records
/// `max(slack, 0)`, misses are counted apart, and the smallest slack is kept exactly. Its
/// telling percentile is the low one (`slack.value_at_quantile(0.01)`).
#[derive(Debug, Clone, Default)]
pub struct CycleStats {
    pub wake_latency: Histogram,
    pub compute: Histogram,
    pub slack: Histogram,
    pub misses: u64,
    min_slack_ns: Option<i64>,
}

/// A [`CycleStats`] in numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CycleSummary {
    pub wake_latency: Summary,
    pub compute: Summary,
    pub slack: Summary,
    /// The 1st percentile of slack (the tight end) (ns).
    pub slack_p1: u64,
    /// Smallest slack, negative on a miss (ns).
    pub min_slack_ns: i64,
    pub misses: u64,
}

impl CycleStats {
    pub const fn new() -> Self {
        Self {
            wake_latency: Histogram::new(),
            compute: Histogram::new(),
            slack: Histogram::new(),
            misses: 0,
            min_slack_ns: None,
        }
    }

    pub fn record(&mut self, wake_latency_ns: u64, compute_ns: u64, slack_ns: i64) {
        self.wake_latency.record(wake_latency_ns);
        self.compute.record(compute_ns);
        if slack_ns < 0 {
            self.misses += 1;
        }
        self.slack.record(slack_ns.max(0) as u64);
        self.min_slack_ns = Some(self.min_slack_ns.map_or(slack_ns, |m| m.min(slack_ns)));
    }

    pub fn summary(&self) -> CycleSummary {
        CycleSummary {
            wake_latency: self.wake_latency.summary(),
            compute: self.compute.summary(),
            slack: self.slack.summary(),
            slack_p1: self.slack.value_at_quantile(0.01).unwrap_or(0),
            min_slack_ns: self.min_slack_ns.unwrap_or(0),
            misses: self.misses,
        }
    }

    pub fn reset(&mut self) {
        *self = Self::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_tile_the_range() {
        // Every bucket starts right after the previous one ends.
        let mut next = 0;
        for i in 0..BUCKETS {
            let (lo, hi) = bounds_of(i);
            assert_eq!(lo, next, "bucket {i}");
            assert!(hi >= lo);
            next = hi + 1;
        }
        assert_eq!(next, MAX_TRACKABLE + 1);
    }

    #[test]
    fn values_land_in_their_bucket() {
        let mut v = 0u64;
        while v <= MAX_TRACKABLE {
            for x in [v, v.saturating_sub(1), v + 1] {
                if x > MAX_TRACKABLE {
                    continue;
                }
                let (lo, hi) = bounds_of(index_of(x));
                assert!(lo <= x && x <= hi, "{x} not in [{lo}, {hi}]");
                // Relative width of a bucket: at most 1/32.
                assert!(
                    (hi - lo) as f64 <= lo as f64 / 32.0 + 1.0,
                    "{x}: [{lo}, {hi}]"
                );
            }
            v = v * 3 / 2 + 1;
        }
        assert_eq!(index_of(MAX_TRACKABLE), BUCKETS - 1);
    }

    #[test]
    fn a_record_reads_back_as_the_same_histogram() {
        let mut h = Histogram::new();
        for v in [
            3u64,
            40,
            64,
            1000,
            1001,
            51_234,
            9_000_000,
            MAX_TRACKABLE + 5,
        ] {
            h.record(v);
        }
        let r = h.to_record();
        let json = serde_json::to_string(&r).unwrap();
        let back = Histogram::from_record(&serde_json::from_str(&json).unwrap()).unwrap();
        assert_eq!(back.summary(), h.summary());
        assert_eq!((back.saturated(), back.counts), (1, h.counts));
        let empty = Histogram::from_record(&Histogram::new().to_record()).unwrap();
        assert_eq!(empty.summary(), Summary::default());
    }

    #[test]
    fn a_broken_record_is_refused_naming_what_is_wrong() {
        let mut h = Histogram::new();
        for v in [100u64, 2000, 3000] {
            h.record(v);
        }
        let good = h.to_record();
        let broken = |f: &dyn Fn(&mut HistogramRecord)| {
            let mut r = good.clone();
            f(&mut r);
            Histogram::from_record(&r).unwrap_err().to_string()
        };
        assert!(broken(&|r| r.layout = "hdr".into()).contains("layout \"hdr\""));
        assert!(broken(&|r| r.count = 4).contains("count 4: the buckets hold 3"));
        assert!(broken(&|r| r.buckets.swap(0, 1)).contains("strictly increasing"));
        assert!(broken(&|r| r.buckets[0].0 = BUCKETS as u32).contains("allowed 0..="));
        assert!(broken(&|r| r.buckets[0].1 = 0).contains("count 0"));
        assert!(broken(&|r| r.min_ns = 5000).contains("min_ns 5000"));
        assert!(broken(&|r| r.max_ns = 99).contains("max_ns 99"));
        assert!(broken(&|r| r.saturated = 1).contains("saturated 1"));
    }

    #[test]
    fn empty_histogram() {
        let h = Histogram::new();
        assert_eq!(h.value_at_quantile(0.5), None);
        assert_eq!(h.min(), None);
        assert_eq!(h.summary(), Summary::default());
    }

    #[test]
    fn exact_below_64() {
        let mut h = Histogram::new();
        for v in 1..=50 {
            h.record(v);
        }
        assert_eq!(h.value_at_quantile(0.5), Some(25));
        assert_eq!(h.value_at_quantile(0.99), Some(50));
        assert_eq!(h.value_at_quantile(0.0), Some(1));
        assert_eq!(h.value_at_quantile(1.0), Some(50));
        assert_eq!(h.mean(), Some(25));
    }

    #[test]
    fn percentiles_within_bucket_error() {
        // 1..=100_000 ns uniformly: the true p-quantile is p * 100_000.
        let mut h = Histogram::new();
        for v in 1..=100_000u64 {
            h.record(v);
        }
        for (q, truth) in [
            (0.5, 50_000u64),
            (0.9, 90_000),
            (0.99, 99_000),
            (0.999, 99_900),
        ] {
            let got = h.value_at_quantile(q).unwrap();
            assert!(got >= truth, "q={q}: {got} < {truth}");
            assert!(
                got as f64 <= truth as f64 * (1.0 + 1.0 / 32.0),
                "q={q}: {got} vs {truth}"
            );
        }
        let s = h.summary();
        assert_eq!((s.count, s.min, s.max), (100_000, 1, 100_000));
        assert_eq!(s.mean, 50_000);
        assert!(s.p50 <= s.p90 && s.p90 <= s.p99 && s.p99 <= s.p999 && s.p999 <= s.max);
    }

    #[test]
    fn a_single_outlier_is_the_max_not_the_p99() {
        let mut h = Histogram::new();
        for _ in 0..999 {
            h.record(20_000);
        }
        h.record(150_000_000); // a 150 ms hypervisor stall
        let s = h.summary();
        assert_eq!(s.max, 150_000_000);
        assert!(s.p99 >= 20_000 && s.p99 <= 20_000 * 33 / 32);
        assert_eq!(h.value_at_quantile(1.0), Some(150_000_000));
    }

    #[test]
    fn saturation_keeps_the_exact_max() {
        let mut h = Histogram::new();
        h.record(10);
        h.record(u64::MAX);
        assert_eq!(h.saturated(), 1);
        assert_eq!(h.max(), Some(u64::MAX));
        assert_eq!(h.value_at_quantile(1.0), Some(u64::MAX));
        assert_eq!(h.value_at_quantile(0.5), Some(10));
    }

    #[test]
    fn merge_equals_recording_together() {
        let (mut a, mut b, mut both) = (Histogram::new(), Histogram::new(), Histogram::new());
        for v in 0..5_000u64 {
            let x = v * v % 1_000_003;
            if v % 2 == 0 {
                a.record(x)
            } else {
                b.record(x)
            }
            both.record(x);
        }
        a.merge(&b);
        assert_eq!(a.summary(), both.summary());
        a.reset();
        assert_eq!(a.count(), 0);
    }

    #[test]
    fn cycle_stats_count_misses_and_keep_min_slack() {
        let mut s = CycleStats::new();
        s.record(10_000, 50_000, 190_000);
        s.record(12_000, 60_000, 180_000);
        s.record(300_000, 90_000, -40_000);
        let sum = s.summary();
        assert_eq!(sum.misses, 1);
        assert_eq!(sum.min_slack_ns, -40_000);
        assert_eq!(sum.wake_latency.max, 300_000);
        assert_eq!(sum.compute.count, 3);
        assert_eq!(sum.slack.min, 0);
        assert_eq!(sum.slack_p1, 0);
    }
}
