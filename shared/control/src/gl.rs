//! Grünwald–Letnikov fractional differ-integral of spec §5.1, two orders over one 3-channel signal.
//!
//! ```text
//! w_0 = 1,   w_j = w_{j−1} (1 − (a + 1)/j),   j = 1 … Nm−1
//! GL_a(x)_k = Ts^(−a) Σ_{j=0}^{m−1} w_j x_{k−j},   m = min(k + 1, Nm)
//! ```
//!
//! Both laws that use it need two orders of the *same* signal (FOPID: −λ and μ of e; ABF-NTSMC:
//! α−1 and α of z), so one operator holds one history and two weight tables and evaluates all six
//! sums in a single pass over memory. That pass is load-bound (it streams 5 × Nm doubles per step,
//! about 160 KB at Nm = 4000, from L2), so the layout is chosen to make it one straight run:
//!
//! * each channel's history is a *mirrored ring*: every sample is written at `slot` and at
//!   `slot + Nm`, so the last Nm samples, oldest first, are always the one contiguous slice
//!   `history[slot + 1 ..= slot + Nm]`;
//! * the weights are stored oldest-lag first (`w_{Nm−1}, …, w_1, w_0`), so the sum is a plain dot
//!   product of that table with that slice;
//! * samples before k = 0 are the zeros the history starts with, which is what makes
//!   `m = min(k + 1, Nm)` fall out without a branch.
//!
//! The Ts^(−a) factor is applied after the sum, as the formula is written.

use delta_robot::Vector3;
use std::fmt;
use thiserror::Error;

/// Channels of the signal (one per joint).
pub const CHANNELS: usize = 3;

/// The implementation of the fused dot product. Chosen once, at construction, and kept: the
/// choice changes rounding (FMA), and the offline simulation and the real-time controller must run
/// the same path to match bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GlKernel {
    /// Portable code, plain multiply and add.
    Scalar,
    /// x86-64 AVX2 with fused multiply-add.
    Avx2Fma,
}

impl GlKernel {
    /// The fastest kernel this CPU supports.
    pub fn best_available() -> GlKernel {
        if GlKernel::Avx2Fma.is_available() {
            GlKernel::Avx2Fma
        } else {
            GlKernel::Scalar
        }
    }

    /// Whether this CPU can run the kernel.
    pub fn is_available(self) -> bool {
        match self {
            GlKernel::Scalar => true,
            GlKernel::Avx2Fma => avx2_fma_detected(),
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn avx2_fma_detected() -> bool {
    is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn avx2_fma_detected() -> bool {
    false
}

/// A kernel was requested that this CPU cannot run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("the {kernel:?} Grünwald–Letnikov kernel is not supported by this CPU")]
pub struct KernelUnavailable {
    pub kernel: GlKernel,
}

/// The first `count` Grünwald–Letnikov weights `w_0 … w_{count−1}` of order `order`, by the
/// recursion of spec §5.1 (which is exactly how the reference computes them).
pub fn grunwald_letnikov_weights(order: f64, count: usize) -> Vec<f64> {
    let mut weights = Vec::with_capacity(count);
    let mut previous = 1.0;
    for j in 0..count {
        if j > 0 {
            previous *= 1.0 - (order + 1.0) / j as f64;
        }
        weights.push(previous);
    }
    weights
}

/// GL_{a}(x) and GL_{b}(x) of one 3-channel signal x with memory Nm.
#[derive(Clone)]
pub struct DualOrderGl {
    orders: [f64; 2],
    period_s: f64,
    memory: usize,
    /// `Ts^(−a)` per order.
    scales: [f64; 2],
    /// Per order, `w_{Nm−1}, …, w_0`: aligned element by element with the history window.
    weights_oldest_lag_first: [Box<[f64]>; 2],
    /// Per channel, 2·Nm samples: the mirrored ring described in the module docs.
    history: [Box<[f64]>; CHANNELS],
    /// Where the next sample goes, in `0..Nm`.
    next_slot: usize,
    kernel: GlKernel,
}

impl fmt::Debug for DualOrderGl {
    // The tables are 6·Nm numbers; printing them helps nobody.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DualOrderGl")
            .field("orders", &self.orders)
            .field("period_s", &self.period_s)
            .field("memory", &self.memory)
            .field("next_slot", &self.next_slot)
            .field("kernel", &self.kernel)
            .finish_non_exhaustive()
    }
}

impl DualOrderGl {
    /// Operator of orders `orders` (a > 0 derivative, a < 0 integral) with memory `memory`
    /// samples and sample period `period_s`, on the fastest kernel available. All of the
    /// operator's memory is allocated here.
    pub fn new(orders: [f64; 2], memory: usize, period_s: f64) -> DualOrderGl {
        Self::build(orders, memory, period_s, GlKernel::best_available())
    }

    /// Same as [`DualOrderGl::new`] on an explicitly chosen kernel (to pin the scalar path, or to
    /// test both).
    pub fn with_kernel(
        orders: [f64; 2],
        memory: usize,
        period_s: f64,
        kernel: GlKernel,
    ) -> Result<DualOrderGl, KernelUnavailable> {
        if kernel.is_available() {
            Ok(Self::build(orders, memory, period_s, kernel))
        } else {
            Err(KernelUnavailable { kernel })
        }
    }

    fn build(orders: [f64; 2], memory: usize, period_s: f64, kernel: GlKernel) -> DualOrderGl {
        let table = |order: f64| -> Box<[f64]> {
            let mut weights = grunwald_letnikov_weights(order, memory);
            weights.reverse();
            weights.into_boxed_slice()
        };
        let ring = || vec![0.0; 2 * memory].into_boxed_slice();
        DualOrderGl {
            orders,
            period_s,
            memory,
            scales: orders.map(|a| period_s.powf(-a)),
            weights_oldest_lag_first: [table(orders[0]), table(orders[1])],
            history: [ring(), ring(), ring()],
            next_slot: 0,
            kernel,
        }
    }

    pub fn orders(&self) -> [f64; 2] {
        self.orders
    }

    /// Memory Nm [samples].
    pub fn memory(&self) -> usize {
        self.memory
    }

    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    pub fn kernel(&self) -> GlKernel {
        self.kernel
    }

    /// Weight `w_lag` of order `orders[order_index]`; `None` past the memory or for an index
    /// other than 0 or 1.
    pub fn weight(&self, order_index: usize, lag: usize) -> Option<f64> {
        let table = self.weights_oldest_lag_first.get(order_index)?;
        let index = self.memory.checked_sub(1)?.checked_sub(lag)?;
        table.get(index).copied()
    }

    /// Appends `x_k` to the history and returns `[GL_{orders[0]}(x)_k, GL_{orders[1]}(x)_k]`.
    /// The sample is pushed first, so it enters its own sum with weight `w_0`. Allocates nothing.
    pub fn push_and_eval(&mut self, x: &Vector3<f64>) -> [Vector3<f64>; 2] {
        let memory = self.memory;
        if memory == 0 {
            // m = min(k + 1, 0) = 0: the sum is empty.
            return [Vector3::zeros(); 2];
        }
        let slot = self.next_slot;
        for (channel, ring) in self.history.iter_mut().enumerate() {
            ring[slot] = x[channel];
            ring[slot + memory] = x[channel];
        }
        self.next_slot = if slot + 1 == memory { 0 } else { slot + 1 };

        // The newest sample sits at slot + memory (its mirror), the oldest kept one at slot + 1.
        let window = slot + 1..slot + 1 + memory;
        let history = [
            &self.history[0][window.clone()],
            &self.history[1][window.clone()],
            &self.history[2][window],
        ];
        let weights = [
            &*self.weights_oldest_lag_first[0],
            &*self.weights_oldest_lag_first[1],
        ];
        let sums = match self.kernel {
            #[cfg(target_arch = "x86_64")]
            GlKernel::Avx2Fma => {
                // SAFETY: the kernel is `Avx2Fma` only if `with_kernel`/`new` saw the CPU report
                // both AVX2 and FMA (`GlKernel::is_available`), and the field is private and never
                // changed after construction.
                unsafe { fused_dot_avx2_fma(weights, history) }
            }
            _ => fused_dot_scalar(weights, history),
        };
        let [first, second] = sums;
        [
            Vector3::from(first) * self.scales[0],
            Vector3::from(second) * self.scales[1],
        ]
    }

    /// Back to k = 0: an all-zero history.
    pub fn reset(&mut self) {
        for ring in &mut self.history {
            ring.fill(0.0);
        }
        self.next_slot = 0;
    }
}

/// The six dot products `weights[order] · history[channel]`, portable code: plain multiply and
/// add, two partial sums per product to break the add dependency chain. This is the fallback for
/// CPUs without AVX2 + FMA, not the hot path on ours: the compiler's vectoriser pairs the two
/// orders in one register with shuffles, and a step at Nm = 4000 takes about 6 µs here against
/// 1.8 µs for the AVX2 kernel. Never inlined, so that its code (and speed) does not depend on the
/// caller.
#[inline(never)]
fn fused_dot_scalar(weights: [&[f64]; 2], history: [&[f64]; CHANNELS]) -> [[f64; CHANNELS]; 2] {
    const LANES: usize = 2;
    let len = common_len(weights, history);
    let full = len - len % LANES;
    let mut partial = [[[0.0f64; LANES]; CHANNELS]; 2];
    let chunks = weights[0][..full]
        .chunks_exact(LANES)
        .zip(weights[1][..full].chunks_exact(LANES))
        .zip(history[0][..full].chunks_exact(LANES))
        .zip(history[1][..full].chunks_exact(LANES))
        .zip(history[2][..full].chunks_exact(LANES));
    let [partial_a, partial_b] = &mut partial;
    for ((((wa, wb), x0), x1), x2) in chunks {
        for (x, (sum_a, sum_b)) in [x0, x1, x2]
            .into_iter()
            .zip(partial_a.iter_mut().zip(partial_b.iter_mut()))
        {
            // One product's lanes together, then the other's: interleaving them invites the
            // vectoriser to pair the two orders in a register, which needs shuffles.
            for lane in 0..LANES {
                sum_a[lane] += wa[lane] * x[lane];
            }
            for lane in 0..LANES {
                sum_b[lane] += wb[lane] * x[lane];
            }
        }
    }
    let mut sums = partial.map(|per_channel| per_channel.map(|lanes| lanes.iter().sum::<f64>()));
    for i in full..len {
        for (channel, x) in history.iter().enumerate() {
            sums[0][channel] += weights[0][i] * x[i];
            sums[1][channel] += weights[1][i] * x[i];
        }
    }
    sums
}

/// The shortest of the five slices (they are all Nm long; taking the minimum is what makes the
/// raw loads of the AVX kernel provably in bounds without trusting the caller).
fn common_len(weights: [&[f64]; 2], history: [&[f64]; CHANNELS]) -> usize {
    weights
        .iter()
        .chain(history.iter())
        .map(|s| s.len())
        .min()
        .unwrap_or(0)
}

/// The six dot products with AVX2 + FMA: per 8 lags, 4 weight loads and 6 history loads feed 12
/// FMAs into 12 independent accumulators (3 channels × 2 orders × 2 halves), enough to cover the
/// FMA latency; the loop is then bound by loads, as measured (notes/compute.md).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn fused_dot_avx2_fma(weights: [&[f64]; 2], history: [&[f64]; CHANNELS]) -> [[f64; CHANNELS]; 2] {
    use std::arch::x86_64::{_mm256_add_pd, _mm256_setzero_pd};

    const STEP: usize = 8;
    let len = common_len(weights, history);
    let full = len - len % STEP;
    let w = weights.map(<[f64]>::as_ptr);
    let x = history.map(<[f64]>::as_ptr);
    let mut low = [[_mm256_setzero_pd(); CHANNELS]; 2];
    let mut high = [[_mm256_setzero_pd(); CHANNELS]; 2];
    let mut i = 0;
    while i < full {
        // SAFETY: i + 8 <= full <= len and all five slices hold at least `len` elements
        // (`common_len`), so the four lags at i and the four at i + 4 are in bounds of every
        // slice; the caller of this function already guarantees AVX2 and FMA.
        unsafe {
            fma_four_lags(&mut low, w, x, i);
            fma_four_lags(&mut high, w, x, i + 4);
        }
        i += STEP;
    }
    let mut sums = [[0.0; CHANNELS]; 2];
    for (order, per_order) in sums.iter_mut().enumerate() {
        for (channel, sum) in per_order.iter_mut().enumerate() {
            let mut total =
                horizontal_sum(_mm256_add_pd(low[order][channel], high[order][channel]));
            for lag_index in full..len {
                total = weights[order][lag_index].mul_add(history[channel][lag_index], total);
            }
            *sum = total;
        }
    }
    sums
}

/// `acc[order][channel] += w[order][offset..offset + 4] * x[channel][offset..offset + 4]`.
///
/// # Safety
/// Every pointer must be valid for reading four `f64` from `offset` on, and the CPU must support
/// AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn fma_four_lags(
    acc: &mut [[std::arch::x86_64::__m256d; CHANNELS]; 2],
    w: [*const f64; 2],
    x: [*const f64; CHANNELS],
    offset: usize,
) {
    use std::arch::x86_64::{_mm256_fmadd_pd, _mm256_loadu_pd};
    // SAFETY: the caller guarantees four readable doubles at `offset` behind every pointer;
    // `loadu` has no alignment requirement.
    let (wa, wb) = unsafe {
        (
            _mm256_loadu_pd(w[0].add(offset)),
            _mm256_loadu_pd(w[1].add(offset)),
        )
    };
    let [acc_a, acc_b] = acc;
    for ((sum_a, sum_b), &channel) in acc_a.iter_mut().zip(acc_b.iter_mut()).zip(x.iter()) {
        // SAFETY: as above, for this channel's pointer.
        let xv = unsafe { _mm256_loadu_pd(channel.add(offset)) };
        *sum_a = _mm256_fmadd_pd(wa, xv, *sum_a);
        *sum_b = _mm256_fmadd_pd(wb, xv, *sum_b);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn horizontal_sum(v: std::arch::x86_64::__m256d) -> f64 {
    use std::arch::x86_64::{
        _mm_add_pd, _mm_add_sd, _mm_cvtsd_f64, _mm_unpackhi_pd, _mm256_castpd256_pd128,
        _mm256_extractf128_pd,
    };
    let pair = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
    _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TS: f64 = 0.5e-3;

    /// GL straight from the formula: a growing list of all samples, weights by the recursion,
    /// the sum over j = 0 … m−1 with m = min(k + 1, Nm), one term at a time.
    struct ReferenceGl {
        order: f64,
        memory: usize,
        samples: Vec<f64>,
    }

    impl ReferenceGl {
        fn push(&mut self, x: f64) {
            self.samples.push(x);
        }

        /// The value at the newest sample, and `Ts^-a Σ |w_j x_{k−j}|`, the scale its rounding error is relative to
        /// (a derivative sum cancels, so its value alone can be far smaller than its terms).
        fn eval(&self) -> (f64, f64) {
            let k = self.samples.len() - 1;
            let m = (k + 1).min(self.memory);
            let mut w = 1.0;
            let mut sum = 0.0;
            let mut magnitude = 0.0;
            for j in 0..m {
                if j > 0 {
                    w *= 1.0 - (self.order + 1.0) / j as f64;
                }
                sum += w * self.samples[k - j];
                magnitude += (w * self.samples[k - j]).abs();
            }
            let scale = TS.powf(-self.order);
            (scale * sum, scale * magnitude)
        }
    }

    fn test_signal(k: usize) -> Vector3<f64> {
        let t = k as f64 * TS;
        Vector3::new(
            (3.0 * t).sin() + 0.1 * (47.0 * t).cos(),
            0.02 * t - (1.7 * t).cos() * 1e-3,
            if k.is_multiple_of(7) {
                0.5
            } else {
                -0.25 * (t * 11.0).sin()
            },
        )
    }

    fn assert_close(actual: f64, expected: f64, relative: f64, context: &str) {
        let scale = expected.abs().max(1e-300);
        assert!(
            (actual - expected).abs() <= relative * scale,
            "{context}: {actual:e} vs {expected:e} (rel {:e})",
            (actual - expected).abs() / scale
        );
    }

    fn compare_with_reference(kernel: GlKernel, orders: [f64; 2], memory: usize, steps: usize) {
        let mut gl = DualOrderGl::with_kernel(orders, memory, TS, kernel).unwrap();
        let mut reference: Vec<[ReferenceGl; 2]> = (0..CHANNELS)
            .map(|_| {
                orders.map(|order| ReferenceGl {
                    order,
                    memory,
                    samples: Vec::new(),
                })
            })
            .collect();
        for k in 0..steps {
            let x = test_signal(k);
            let out = gl.push_and_eval(&x);
            // The reference costs O(Nm) per sample; with a long memory, check the start, both
            // sides of the first wrap, a sparse sample of the rest and the end.
            let checked = memory <= 300
                || k < 50
                || k.abs_diff(memory) < 50
                || k.is_multiple_of(97)
                || k + 50 > steps;
            for (channel, refs) in reference.iter_mut().enumerate() {
                for (o, r) in refs.iter_mut().enumerate() {
                    r.push(x[channel]);
                    if !checked {
                        continue;
                    }
                    let (expected, magnitude) = r.eval();
                    // The fused kernels sum in another order (and the AVX one with FMA), so they
                    // agree to rounding relative to the size of the terms summed.
                    let error = (out[o][channel] - expected).abs();
                    assert!(
                        error <= 1e-12 * expected.abs().max(magnitude),
                        "{kernel:?} order {} Nm {memory} k {k} ch {channel}: {:e} vs {expected:e}",
                        orders[o],
                        out[o][channel],
                    );
                }
            }
        }
    }

    #[test]
    fn weights_follow_the_recursion() {
        for order in [-1.2, -0.8, -0.2, 0.3, 0.7, 1.0, 1.5] {
            let w = grunwald_letnikov_weights(order, 50);
            assert_eq!(w[0], 1.0);
            assert_close(w[1], -order, 1e-15, "w_1 = −a");
            assert_close(w[2], order * (order - 1.0) / 2.0, 1e-14, "w_2 = a(a−1)/2");
            for j in 1..50 {
                assert_close(
                    w[j],
                    w[j - 1] * (1.0 - (order + 1.0) / j as f64),
                    0.0,
                    "recursion",
                );
            }
            // w_j = (−1)^j binom(a, j)
            let mut binom = 1.0;
            for (j, wj) in w.iter().enumerate().take(20).skip(1) {
                binom *= (order - (j as f64 - 1.0)) / j as f64;
                let expected = if j % 2 == 0 { binom } else { -binom };
                assert_close(*wj, expected, 1e-12, "binomial form");
            }
        }
    }

    #[test]
    fn stored_weights_are_the_recursion_reversed() {
        let gl = DualOrderGl::new([-0.8, 0.7], 100, TS);
        let a = grunwald_letnikov_weights(-0.8, 100);
        let b = grunwald_letnikov_weights(0.7, 100);
        for j in 0..100 {
            assert_eq!(gl.weight(0, j), Some(a[j]));
            assert_eq!(gl.weight(1, j), Some(b[j]));
        }
        assert_eq!(gl.weight(0, 100), None);
        assert_eq!(gl.weight(2, 0), None);
    }

    #[test]
    fn order_one_is_the_first_difference() {
        let w = grunwald_letnikov_weights(1.0, 10);
        assert_eq!(&w[..3], &[1.0, -1.0, 0.0]);
        assert!(w[3..].iter().all(|&v| v == 0.0));
        for kernel in [GlKernel::Scalar, GlKernel::best_available()] {
            let mut gl = DualOrderGl::with_kernel([1.0, -1.0], 37, TS, kernel).unwrap();
            let mut previous = Vector3::zeros();
            let mut window = std::collections::VecDeque::new();
            for k in 0..200 {
                let x = test_signal(k);
                let [difference, integral] = gl.push_and_eval(&x);
                let expected_difference = (x - previous) / TS;
                window.push_back(x);
                if window.len() > 37 {
                    window.pop_front();
                }
                let expected_integral: Vector3<f64> = window.iter().sum::<Vector3<f64>>() * TS;
                for c in 0..CHANNELS {
                    assert_close(difference[c], expected_difference[c], 1e-12, "order 1");
                    assert_close(integral[c], expected_integral[c], 1e-12, "order −1");
                }
                previous = x;
            }
        }
    }

    #[test]
    fn order_minus_one_weights_are_all_one() {
        assert!(
            grunwald_letnikov_weights(-1.0, 4000)
                .iter()
                .all(|&w| w == 1.0)
        );
    }

    #[test]
    fn first_samples_by_hand() {
        // k = 0: Ts^-a x_0. k = 1: Ts^-a (x_1 − a x_0). k = 2: Ts^-a (x_2 − a x_1 + a(a−1)/2 x_0).
        let a = 0.7;
        let mut gl = DualOrderGl::new([a, -a], 4000, TS);
        let xs = [
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(0.5, 0.0, -0.4),
            Vector3::new(-1.0, 2.0, 0.25),
        ];
        let out: Vec<_> = xs.iter().map(|x| gl.push_and_eval(x)).collect();
        for c in 0..CHANNELS {
            let (x0, x1, x2) = (xs[0][c], xs[1][c], xs[2][c]);
            assert_close(out[0][0][c], TS.powf(-a) * x0, 1e-14, "k0 derivative");
            assert_close(
                out[1][0][c],
                TS.powf(-a) * (x1 - a * x0),
                1e-14,
                "k1 derivative",
            );
            let expected = TS.powf(-a) * (x2 - a * x1 + a * (a - 1.0) / 2.0 * x0);
            assert_close(out[2][0][c], expected, 1e-13, "k2 derivative");
            assert_close(out[0][1][c], TS.powf(a) * x0, 1e-14, "k0 integral");
            assert_close(
                out[1][1][c],
                TS.powf(a) * (x1 + a * x0),
                1e-14,
                "k1 integral",
            );
        }
    }

    #[test]
    fn kernels_match_the_formula_through_the_wrap() {
        for kernel in [GlKernel::Scalar, GlKernel::best_available()] {
            // Memories that are and are not multiples of the SIMD step; runs past several wraps.
            for memory in [1, 2, 3, 7, 8, 9, 64, 101] {
                compare_with_reference(kernel, [-0.8, 0.7], memory, 4 * memory + 13);
            }
            compare_with_reference(kernel, [-0.2, 0.8], 257, 700);
        }
    }

    #[test]
    fn kernels_match_the_formula_at_full_memory() {
        for kernel in [GlKernel::Scalar, GlKernel::best_available()] {
            compare_with_reference(kernel, [-0.8, 0.7], 4000, 4100);
        }
    }

    #[test]
    fn fast_kernel_matches_scalar_kernel_in_steady_state() {
        let kernel = GlKernel::best_available();
        let mut fast = DualOrderGl::with_kernel([-0.2, 0.8], 4000, TS, kernel).unwrap();
        let mut scalar = DualOrderGl::with_kernel([-0.2, 0.8], 4000, TS, GlKernel::Scalar).unwrap();
        // Bound on Ts^-a Σ|w_j x_{k−j}|: |x| ≤ 1.1, Σ|w_j| ≤ 2 for the derivative and
        // ≈ Nm^0.2/Γ(1.2) < 6 for the integral.
        let magnitude = [TS.powf(0.2) * 6.0 * 1.1, TS.powf(-0.8) * 2.0 * 1.1];
        for k in 0..9000 {
            let x = test_signal(k);
            let a = fast.push_and_eval(&x);
            let b = scalar.push_and_eval(&x);
            for o in 0..2 {
                for c in 0..CHANNELS {
                    let error = (a[o][c] - b[o][c]).abs();
                    assert!(
                        error <= 1e-12 * magnitude[o],
                        "k {k} order {o} ch {c}: {error:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn zero_memory_gives_zero() {
        let mut gl = DualOrderGl::new([-0.8, 0.7], 0, TS);
        assert_eq!(
            gl.push_and_eval(&Vector3::new(1.0, 2.0, 3.0)),
            [Vector3::zeros(); 2]
        );
    }

    #[test]
    fn reset_replays_identically() {
        let mut gl = DualOrderGl::new([-0.8, 0.7], 50, TS);
        let first: Vec<_> = (0..120)
            .map(|k| gl.push_and_eval(&test_signal(k)))
            .collect();
        gl.reset();
        let second: Vec<_> = (0..120)
            .map(|k| gl.push_and_eval(&test_signal(k)))
            .collect();
        assert_eq!(first, second);
    }

    #[test]
    fn unavailable_kernel_is_an_error_not_a_fallback() {
        if !GlKernel::Avx2Fma.is_available() {
            assert!(DualOrderGl::with_kernel([0.5, -0.5], 10, TS, GlKernel::Avx2Fma).is_err());
        }
        assert!(DualOrderGl::with_kernel([0.5, -0.5], 10, TS, GlKernel::Scalar).is_ok());
    }
}
