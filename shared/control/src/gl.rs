//! Grünwald–Letnikov fractional differ-integral of CONTROL.md §6, two orders over one 3-channel
//! signal.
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
//!   `m = min(k + 1, Nm)` fall out without a branch;
//! * every ring and table starts on a 64-byte boundary (one cache line, one AVX-512 vector), the
//!   tables have `WEIGHT_PAD` zeros on either side and the rings `BLOCK` zeros past their end.
//!   The window moves by one sample per step, so at most one of the two operands of the dot
//!   product can be aligned; a load that straddles two cache lines costs about as much as two, and
//!   at Nm = 4000 the straddling loads made the step 25–50 % slower (measured, see
//!   [`GlKernel::Avx512F`]). The AVX-512 kernel therefore reads the history in aligned blocks from
//!   the cache line the window starts in, masks the lanes outside the window, and shifts the
//!   aligned weight vectors into place in registers (`valignq`), which is what the padding is for.
//!   The scalar and AVX2 kernels see the same two slices as before and ignore the padding.
//!
//! The sum is split where the new sample enters: `GL_a(x)_k = Ts^(−a) (x_k + T_k)` (w_0 = 1) with
//! the tail `T_k = Σ_{j=1}^{m−1} w_j x_{k−j}`, which depends only on samples already pushed.
//! [`DualOrderGl::push`] appends `x_k` and sums `T_{k+1}` at once (the whole O(Nm) pass above);
//! [`DualOrderGl::eval`] is the O(1) head. A controller evaluates the head between the state and
//! the torque and pushes after the torque is out, in the slack; the offline simulation runs the
//! same two calls, so both round identically (`x_k + T_k` is one addition after the tail's own
//! summation order, which differs from a single sum over all Nm lags).
//!
//! The Ts^(−a) factor is applied after the sum, as the formula is written.

use delta_robot::Vector3;
use std::fmt;
use thiserror::Error;

/// Channels of the signal (one per joint).
pub const CHANNELS: usize = 3;

/// `f64` per AVX-512 vector and per cache line: the unit the AVX-512 kernel reads the history in.
const BLOCK: usize = 8;

/// Zeros before and after each weight table. The AVX-512 kernel reads the weights as aligned
/// vectors around the window's lags: up to one vector before the table and 14 values past its end.
const WEIGHT_PAD: usize = 2 * BLOCK;

/// The implementation of the fused dot product. Chosen once, at construction, and kept: the
/// choice changes rounding (FMA, order of the partial sums), and the offline simulation and the
/// real-time controller must run the same path to match bit for bit. Every kernel's rounding
/// depends only on the data and on the ring position, never on where the allocator put the
/// buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GlKernel {
    /// Portable code, plain multiply and add.
    Scalar,
    /// x86-64 AVX2 with fused multiply-add.
    Avx2Fma,
    /// x86-64 AVX-512F (512-bit vectors; fused multiply-add is part of AVX-512F), history read in
    /// aligned blocks with the weights realigned in registers.
    ///
    /// Measured on the 2-vCPU Xeon KVM guest of BENCHMARKS.md, one `push_and_eval` at Nm = 4000 (one fused pass over all Nm lags),
    /// quiet machine, medians: `Avx2Fma` 1.82 µs on the old unaligned tables and 1.65–1.82 µs on
    /// the aligned ones; this kernel 1.20–1.34 µs (criterion, three runs). In a stand-alone loop
    /// over the same layout: a plain AVX-512 version of the AVX2 kernel (unaligned loads, 12
    /// accumulators) 1.39 µs, this kernel 1.16 µs, the same five streams only loaded, aligned,
    /// 1.0 µs, which is the floor for a direct sum. With the tables deliberately misaligned by 8
    /// or 16 bytes this kernel drops to 1.75–1.84 µs, hence `CacheAligned`. It is the fastest
    /// of the three, so `best_available` picks it where the CPU has it.
    Avx512F,
}

impl GlKernel {
    /// The fastest kernel this CPU supports: `Avx512F`, else `Avx2Fma`, else `Scalar`.
    pub fn best_available() -> GlKernel {
        [GlKernel::Avx512F, GlKernel::Avx2Fma]
            .into_iter()
            .find(|kernel| kernel.is_available())
            .unwrap_or(GlKernel::Scalar)
    }

    /// Whether this CPU can run the kernel.
    pub fn is_available(self) -> bool {
        match self {
            GlKernel::Scalar => true,
            GlKernel::Avx2Fma => avx2_fma_detected(),
            GlKernel::Avx512F => avx512f_detected(),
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

#[cfg(target_arch = "x86_64")]
fn avx512f_detected() -> bool {
    is_x86_feature_detected!("avx512f")
}

#[cfg(not(target_arch = "x86_64"))]
fn avx512f_detected() -> bool {
    false
}

/// A kernel was requested that this CPU cannot run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("the {kernel:?} Grünwald–Letnikov kernel is not supported by this CPU")]
pub struct KernelUnavailable {
    pub kernel: GlKernel,
}

/// The first `count` Grünwald–Letnikov weights `w_0 … w_{count−1}` of order `order`, by the
/// recursion of CONTROL.md §6.1 (which is exactly how the reference implementation of §10
/// computes them).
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

/// A zero-initialised heap array of `f64` that starts on a 64-byte boundary whenever the allocator
/// leaves room for it (it always does: the slack is seven elements). Only speed depends on the
/// alignment, never correctness or rounding: the kernels use unaligned-load instructions, which
/// cost nothing extra on aligned addresses, and split the sums by index, not by address. Cloning
/// aligns the copy afresh (a derived `Clone` would keep the old offset into a new allocation).
struct CacheAligned {
    storage: Box<[f64]>,
    start: usize,
    len: usize,
}

impl CacheAligned {
    const ALIGN_BYTES: usize = 64;

    fn zeros(len: usize) -> CacheAligned {
        let slack = Self::ALIGN_BYTES / std::mem::size_of::<f64>() - 1;
        let storage = vec![0.0; len + slack].into_boxed_slice();
        // `align_offset` may answer "impossible" (usize::MAX); then the array is merely unaligned.
        let start = match storage.as_ptr().align_offset(Self::ALIGN_BYTES) {
            offset if offset <= slack => offset,
            _ => 0,
        };
        CacheAligned {
            storage,
            start,
            len,
        }
    }

    fn as_slice(&self) -> &[f64] {
        &self.storage[self.start..self.start + self.len]
    }

    fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.storage[self.start..self.start + self.len]
    }
}

impl Clone for CacheAligned {
    fn clone(&self) -> CacheAligned {
        let mut copy = CacheAligned::zeros(self.len);
        copy.as_mut_slice().copy_from_slice(self.as_slice());
        copy
    }
}

/// GL_{a}(x) and GL_{b}(x) of one 3-channel signal x with memory Nm.
#[derive(Clone)]
pub struct DualOrderGl {
    orders: [f64; 2],
    period_s: f64,
    memory: usize,
    /// `Ts^(−a)` per order.
    scales: [f64; 2],
    /// Per order, [`WEIGHT_PAD`] zeros, `w_{Nm−1}, …, w_0`, [`WEIGHT_PAD`] zeros: the middle part
    /// is aligned element by element with the history window.
    padded_weights: [CacheAligned; 2],
    /// Per channel, the mirrored ring of 2·Nm samples described in the module docs, then
    /// [`BLOCK`] zeros so that the AVX-512 kernel's last block is in bounds.
    history: [CacheAligned; CHANNELS],
    /// Where the next sample goes, in `0..Nm`.
    next_slot: usize,
    /// Per order and channel, the unscaled tail `Σ_{j≥1} w_j x_{k−j}` of the next sample k.
    tail: [[f64; CHANNELS]; 2],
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
        let table = |order: f64| -> CacheAligned {
            let mut padded = CacheAligned::zeros(WEIGHT_PAD + memory + WEIGHT_PAD);
            let table = &mut padded.as_mut_slice()[WEIGHT_PAD..WEIGHT_PAD + memory];
            table.copy_from_slice(&grunwald_letnikov_weights(order, memory));
            table.reverse();
            padded
        };
        let ring = || CacheAligned::zeros(2 * memory + BLOCK);
        DualOrderGl {
            orders,
            period_s,
            memory,
            scales: orders.map(|a| period_s.powf(-a)),
            padded_weights: [table(orders[0]), table(orders[1])],
            history: [ring(), ring(), ring()],
            next_slot: 0,
            tail: [[0.0; CHANNELS]; 2],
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

    /// `w_{Nm−1}, …, w_0` of order `orders[order_index]`.
    fn weights_oldest_lag_first(&self, order_index: usize) -> &[f64] {
        &self.padded_weights[order_index].as_slice()[WEIGHT_PAD..WEIGHT_PAD + self.memory]
    }

    /// Weight `w_lag` of order `orders[order_index]`; `None` past the memory or for an index
    /// other than 0 or 1.
    pub fn weight(&self, order_index: usize, lag: usize) -> Option<f64> {
        if order_index >= self.padded_weights.len() {
            return None;
        }
        let index = self.memory.checked_sub(1)?.checked_sub(lag)?;
        self.weights_oldest_lag_first(order_index)
            .get(index)
            .copied()
    }

    /// `[GL_{orders[0]}(x)_k, GL_{orders[1]}(x)_k]` for the sample `x_k` that follows the
    /// history: `Ts^(−a) (w_0 x_k + T_k)` with `w_0 = 1` and the tail `T_k = Σ_{j≥1} w_j x_{k−j}`
    /// that [`DualOrderGl::push`] summed when `x_{k−1}` went in. O(1): six additions and six
    /// multiplications on values held in the operator itself, so it touches neither the history
    /// nor the weight tables (cold in a controller that slept between samples). Changes nothing.
    #[inline]
    pub fn eval(&self, x: &Vector3<f64>) -> [Vector3<f64>; 2] {
        if self.memory == 0 {
            // m = min(k + 1, 0) = 0: the sum is empty.
            return [Vector3::zeros(); 2];
        }
        let [first, second] = self.tail;
        [
            (x + Vector3::from(first)) * self.scales[0],
            (x + Vector3::from(second)) * self.scales[1],
        ]
    }

    /// Appends `x_k` to the history and sums the tail `T_{k+1} = Σ_{j=1}^{Nm−1} w_j x_{k+1−j}`
    /// of the next sample's [`DualOrderGl::eval`]: the O(Nm) part of the operator, which a
    /// controller runs after it has published the torque of sample k. Allocates nothing.
    pub fn push(&mut self, x: &Vector3<f64>) {
        let memory = self.memory;
        if memory == 0 {
            return;
        }
        let slot = self.next_slot;
        for (channel, ring) in self.history.iter_mut().enumerate() {
            let ring = ring.as_mut_slice();
            ring[slot] = x[channel];
            ring[slot + memory] = x[channel];
        }
        let next = if slot + 1 == memory { 0 } else { slot + 1 };
        self.next_slot = next;
        // The next window is `next + 1 ..= next + Nm`; its newest lag (w_0, at `next + Nm`) is the
        // sample still to come, so the tail is the Nm − 1 lags before it, paired with
        // `w_{Nm−1}, …, w_1`. The newest sample pushed, x_k, sits at `next + Nm − 1` (the mirror
        // of `slot`), the oldest one kept at `next + 1`.
        let lags = memory - 1;
        if lags == 0 {
            return;
        }
        let window_start = next + 1;
        self.tail = match self.kernel {
            #[cfg(target_arch = "x86_64")]
            GlKernel::Avx512F => {
                // From the start of the block the window starts in to the end of the block it
                // ends in: at most 2·Nm − 1 + 7 < 2·Nm + BLOCK, the ring's length.
                let lead = window_start % BLOCK;
                let blocks = window_start - lead..(window_start + lags).next_multiple_of(BLOCK);
                let history = self
                    .history
                    .each_ref()
                    .map(|ring| &ring.as_slice()[blocks.clone()]);
                // Each table without w_0: the padding around `w_{Nm−1}, …, w_1` is then the
                // front padding and w_0 followed by the back padding, which the kernel reads but
                // masks.
                let weights = self
                    .padded_weights
                    .each_ref()
                    .map(|table| &table.as_slice()[..WEIGHT_PAD + lags + WEIGHT_PAD]);
                // SAFETY: the kernel is `Avx512F` only if `with_kernel`/`new` saw the CPU report
                // AVX-512F (`GlKernel::is_available`), and the field is private and never changed
                // after construction.
                unsafe { fused_dot_avx512f(weights, history, lead) }
            }
            kernel => {
                let window = window_start..window_start + lags;
                let history = self
                    .history
                    .each_ref()
                    .map(|ring| &ring.as_slice()[window.clone()]);
                let weights = [
                    &self.weights_oldest_lag_first(0)[..lags],
                    &self.weights_oldest_lag_first(1)[..lags],
                ];
                match kernel {
                    #[cfg(target_arch = "x86_64")]
                    GlKernel::Avx2Fma => {
                        // SAFETY: the kernel is `Avx2Fma` only if `with_kernel`/`new` saw the CPU
                        // report both AVX2 and FMA (`GlKernel::is_available`), and the field is
                        // private and never changed after construction.
                        unsafe { fused_dot_avx2_fma(weights, history) }
                    }
                    _ => fused_dot_scalar(weights, history),
                }
            }
        };
    }

    /// [`DualOrderGl::eval`] of `x_k`, then [`DualOrderGl::push`] of it: the value of sample k,
    /// with the history advanced to k. The very same arithmetic as calling the two apart.
    pub fn push_and_eval(&mut self, x: &Vector3<f64>) -> [Vector3<f64>; 2] {
        let value = self.eval(x);
        self.push(x);
        value
    }

    /// Back to k = 0: an all-zero history.
    pub fn reset(&mut self) {
        for ring in &mut self.history {
            ring.as_mut_slice().fill(0.0);
        }
        self.next_slot = 0;
        self.tail = [[0.0; CHANNELS]; 2];
    }
}

/// The six dot products `weights[order] · history[channel]`, portable code: plain multiply and
/// add, two partial sums per product to break the add dependency chain. This is the fallback for
/// CPUs without AVX2 + FMA, not the hot path on ours: a step at Nm = 4000 takes 2.4 µs here
/// against 1.2 µs for the AVX-512 kernel. (It took 5.8 µs before the AVX-512 kernel was added,
/// with the same source: LLVM then paired the two orders in one register with shuffles. Its
/// rounding is the same either way, since the vectoriser never reassociates.) Never inlined, so
/// that its code depends on the caller as little as possible.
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

/// The six dot products with AVX-512F, read in aligned blocks.
///
/// `history[channel]` is a run of whole blocks of [`BLOCK`] samples holding the window (Nm
/// samples, oldest first) at `lead .. lead + Nm`, `lead < BLOCK`; when the ring is aligned, each
/// block is one cache line. `padded_weights[order]` is the table `w_{Nm−1}, …, w_0` with
/// [`WEIGHT_PAD`] values on either side. Lag i of the window is lane `(lead + i) % 8` of block
/// `(lead + i) / 8`, so block t pairs with the weights `lead` places before the aligned weight
/// vector t; one `valignq` cuts that vector out of the two aligned ones it straddles (none when
/// `lead` is 0). Lanes outside the window, in the first and the last block, are set to zero in
/// both operands: the sum is over exactly the Nm lags, whatever the ring and the padding hold
/// there (an infinite sample gives ±∞ as in the other kernels, not ∞ · 0 = NaN).
///
/// Per block: 2 weight loads, 3 history loads, 2 shuffles and 6 FMAs into 6 accumulators, with
/// even and odd blocks in separate sets (12 accumulators) to cover the FMA latency. The loop is
/// bound by the L2 bandwidth. The order of the additions depends on `lead` (the ring position)
/// and Nm only, never on addresses, so equal inputs round equally in every process.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fused_dot_avx512f(
    padded_weights: [&[f64]; 2],
    history: [&[f64]; CHANNELS],
    lead: usize,
) -> [[f64; CHANNELS]; 2] {
    assert!(lead < BLOCK, "the window must start in the first block");
    // As in `common_len`: the lengths the loads below rely on are taken from the slices.
    let table_len = padded_weights
        .iter()
        .map(|table| table.len())
        .min()
        .unwrap_or(0)
        .saturating_sub(2 * WEIGHT_PAD);
    let whole_blocks = history.iter().map(|ring| ring.len()).min().unwrap_or(0) / BLOCK;
    let len = table_len.min((whole_blocks * BLOCK).saturating_sub(lead));
    if len == 0 {
        return [[0.0; CHANNELS]; 2];
    }
    let w = padded_weights.map(<[f64]>::as_ptr);
    let x = history.map(<[f64]>::as_ptr);
    // SAFETY: `lead < BLOCK`; `lead + len <= whole_blocks · BLOCK`, so the
    // `(lead + len).div_ceil(BLOCK)` blocks read from every history slice are in it; every weight
    // slice holds `2 · WEIGHT_PAD + len` values. That is the contract of `avx512_blocks`, and this
    // function's own precondition is that the CPU supports AVX-512F.
    unsafe {
        match lead {
            0 => avx512_blocks::<0>(w, x, len),
            1 => avx512_blocks::<1>(w, x, len),
            2 => avx512_blocks::<2>(w, x, len),
            3 => avx512_blocks::<3>(w, x, len),
            4 => avx512_blocks::<4>(w, x, len),
            5 => avx512_blocks::<5>(w, x, len),
            6 => avx512_blocks::<6>(w, x, len),
            _ => avx512_blocks::<7>(w, x, len),
        }
    }
}

/// The loop of [`fused_dot_avx512f`] for one `lead`, which fixes the shuffle.
///
/// # Safety
/// The CPU supports AVX-512F; `len > 0`; every `x[channel]` is valid for reading
/// `(LEAD + len).div_ceil(BLOCK) · BLOCK` values and every `w[order]` for
/// `2 · WEIGHT_PAD + len` values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512_blocks<const LEAD: usize>(
    w: [*const f64; 2],
    x: [*const f64; CHANNELS],
    len: usize,
) -> [[f64; CHANNELS]; 2] {
    use std::arch::x86_64::{
        _mm512_add_pd, _mm512_loadu_pd, _mm512_reduce_add_pd, _mm512_setzero_pd,
    };

    let last = (LEAD + len).div_ceil(BLOCK) - 1;
    let mut even = [[_mm512_setzero_pd(); CHANNELS]; 2];
    let mut odd = [[_mm512_setzero_pd(); CHANNELS]; 2];
    // SAFETY: WEIGHT_PAD − BLOCK .. WEIGHT_PAD is the front padding of each weight table, which
    // the caller guarantees readable.
    let mut below = unsafe {
        [
            _mm512_loadu_pd(w[0].add(WEIGHT_PAD - BLOCK)),
            _mm512_loadu_pd(w[1].add(WEIGHT_PAD - BLOCK)),
        ]
    };
    // SAFETY: every call is for a block in 0 ..= last, and (last + 1) · BLOCK =
    // (LEAD + len).div_ceil(BLOCK) · BLOCK values of each history are readable (the caller's
    // guarantee); (last + 1) · BLOCK <= LEAD + len + 7 <= len + WEIGHT_PAD, so the
    // WEIGHT_PAD + (last + 1) · BLOCK values `avx512_block` reads from a weight table are within
    // its 2 · WEIGHT_PAD + len. The caller guarantees AVX-512F.
    unsafe {
        avx512_block::<LEAD>(&mut even, &mut below, w, x, 0, window_lanes(0, LEAD, len));
        let mut block = 1;
        while block + 1 < last {
            avx512_block::<LEAD>(&mut odd, &mut below, w, x, block, ALL_LANES);
            avx512_block::<LEAD>(&mut even, &mut below, w, x, block + 1, ALL_LANES);
            block += 2;
        }
        if block < last {
            avx512_block::<LEAD>(&mut odd, &mut below, w, x, block, ALL_LANES);
        }
        if last > 0 {
            avx512_block::<LEAD>(
                &mut odd,
                &mut below,
                w,
                x,
                last,
                window_lanes(last, LEAD, len),
            );
        }
    }
    let mut sums = [[0.0; CHANNELS]; 2];
    for (order, per_order) in sums.iter_mut().enumerate() {
        for (channel, sum) in per_order.iter_mut().enumerate() {
            *sum = _mm512_reduce_add_pd(_mm512_add_pd(even[order][channel], odd[order][channel]));
        }
    }
    sums
}

/// All eight lanes of a block.
#[cfg(target_arch = "x86_64")]
const ALL_LANES: std::arch::x86_64::__mmask8 = 0xff;

/// The lanes of block `block` that hold lags of a window at `lead .. lead + len`.
#[cfg(target_arch = "x86_64")]
fn window_lanes(block: usize, lead: usize, len: usize) -> std::arch::x86_64::__mmask8 {
    let first = block * BLOCK;
    let below = |end: usize| -> u16 { (1 << end.saturating_sub(first).min(BLOCK)) - 1 };
    // Lanes below the window's end that are not below its start; the result fits in 8 bits.
    (below(lead + len) & !below(lead)) as std::arch::x86_64::__mmask8
}

/// Block `block` of [`avx512_blocks`]: `acc[order][channel] += weights · x[channel][block]`, lanes
/// outside `lanes` zero in both operands. `below[order]` holds the aligned weight vector just
/// below this block's and is moved on to this block's.
///
/// # Safety
/// The CPU supports AVX-512F; `x[channel]` is valid for reading block `block`, and `w[order]` for
/// reading `WEIGHT_PAD + (block + 1) · BLOCK` values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn avx512_block<const LEAD: usize>(
    acc: &mut [[std::arch::x86_64::__m512d; CHANNELS]; 2],
    below: &mut [std::arch::x86_64::__m512d; 2],
    w: [*const f64; 2],
    x: [*const f64; CHANNELS],
    block: usize,
    lanes: std::arch::x86_64::__mmask8,
) {
    use std::arch::x86_64::{
        _mm512_fmadd_pd, _mm512_loadu_pd, _mm512_maskz_loadu_pd, _mm512_maskz_mov_pd,
        _mm512_setzero_pd,
    };
    let offset = block * BLOCK;
    let mut weights = [_mm512_setzero_pd(); 2];
    for ((weight, below), table) in weights.iter_mut().zip(below.iter_mut()).zip(w) {
        // SAFETY: WEIGHT_PAD + offset + BLOCK values are readable (the caller's guarantee).
        let aligned = unsafe { _mm512_loadu_pd(table.add(WEIGHT_PAD + offset)) };
        let shifted = realign::<LEAD>(aligned, *below);
        *below = aligned;
        *weight = if lanes == ALL_LANES {
            shifted
        } else {
            _mm512_maskz_mov_pd(lanes, shifted)
        };
    }
    let [acc_a, acc_b] = acc;
    for ((sum_a, sum_b), channel) in acc_a.iter_mut().zip(acc_b.iter_mut()).zip(x) {
        // SAFETY: block `block` of this channel is readable (the caller's guarantee); `loadu`
        // has no alignment requirement and the masked load reads a subset of the same values.
        let xv = unsafe {
            if lanes == ALL_LANES {
                _mm512_loadu_pd(channel.add(offset))
            } else {
                _mm512_maskz_loadu_pd(lanes, channel.add(offset))
            }
        };
        *sum_a = _mm512_fmadd_pd(weights[0], xv, *sum_a);
        *sum_b = _mm512_fmadd_pd(weights[1], xv, *sum_b);
    }
}

/// The weights `LEAD` places before the aligned vector `aligned`: the top `LEAD` lanes of `below`
/// (the aligned vector before it), then the bottom `8 − LEAD` lanes of `aligned`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
fn realign<const LEAD: usize>(
    aligned: std::arch::x86_64::__m512d,
    below: std::arch::x86_64::__m512d,
) -> std::arch::x86_64::__m512d {
    use std::arch::x86_64::{_mm512_alignr_epi64, _mm512_castpd_si512, _mm512_castsi512_pd};
    const { assert!(LEAD < BLOCK) };
    let (high, low) = (_mm512_castpd_si512(aligned), _mm512_castpd_si512(below));
    // valignq(high, low, n) is lanes n..8 of `low` followed by lanes 0..n of `high`.
    let shifted = match LEAD {
        0 => return aligned,
        1 => _mm512_alignr_epi64::<7>(high, low),
        2 => _mm512_alignr_epi64::<6>(high, low),
        3 => _mm512_alignr_epi64::<5>(high, low),
        4 => _mm512_alignr_epi64::<4>(high, low),
        5 => _mm512_alignr_epi64::<3>(high, low),
        6 => _mm512_alignr_epi64::<2>(high, low),
        7 => _mm512_alignr_epi64::<1>(high, low),
        _ => unreachable!("LEAD < BLOCK is asserted at compile time"),
    };
    _mm512_castsi512_pd(shifted)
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

    /// Every kernel this CPU can run, the scalar reference first.
    fn available_kernels() -> Vec<GlKernel> {
        [GlKernel::Scalar, GlKernel::Avx2Fma, GlKernel::Avx512F]
            .into_iter()
            .filter(|kernel| kernel.is_available())
            .collect()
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
        for kernel in available_kernels() {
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

    /// Memories that are and are not multiples of the SIMD steps (4 lags for AVX2, blocks of 8
    /// and pairs of blocks for AVX-512), each run past several wraps so that the window starts at
    /// every position in a block.
    fn check_through_the_wrap(kernel: GlKernel) {
        for memory in [1, 2, 3, 7, 8, 9, 15, 16, 17, 23, 24, 25, 64, 101] {
            compare_with_reference(kernel, [-0.8, 0.7], memory, 4 * memory + 13);
        }
        compare_with_reference(kernel, [-0.2, 0.8], 257, 700);
    }

    fn check_steady_state_against_scalar(kernel: GlKernel) {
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
                        "{kernel:?} k {k} order {o} ch {c}: {error:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn kernels_match_the_formula_through_the_wrap() {
        for kernel in available_kernels() {
            check_through_the_wrap(kernel);
        }
    }

    #[test]
    fn kernels_match_the_formula_at_full_memory() {
        for kernel in available_kernels() {
            compare_with_reference(kernel, [-0.8, 0.7], 4000, 4100);
        }
    }

    #[test]
    fn fast_kernels_match_scalar_kernel_in_steady_state() {
        for kernel in available_kernels() {
            check_steady_state_against_scalar(kernel);
        }
    }

    /// The AVX-512 kernel by name, so that a run on a CPU without it says so instead of passing
    /// by testing nothing: there it must be reported unavailable and refused.
    #[test]
    fn avx512_kernel_matches_the_formula_or_is_refused() {
        let kernel = GlKernel::Avx512F;
        if !kernel.is_available() {
            eprintln!("AVX-512F not available on this CPU: checking that it is refused");
            assert_ne!(GlKernel::best_available(), kernel);
            assert_eq!(
                DualOrderGl::with_kernel([-0.8, 0.7], 4000, TS, kernel).unwrap_err(),
                KernelUnavailable { kernel }
            );
            return;
        }
        check_through_the_wrap(kernel);
        compare_with_reference(kernel, [-0.8, 0.7], 4000, 4100);
        compare_with_reference(kernel, [-0.2, 0.8], 4000, 2 * 4000 + 37);
        check_steady_state_against_scalar(kernel);
    }

    #[test]
    fn best_available_is_the_widest_kernel_present() {
        let expected = if GlKernel::Avx512F.is_available() {
            GlKernel::Avx512F
        } else if GlKernel::Avx2Fma.is_available() {
            GlKernel::Avx2Fma
        } else {
            GlKernel::Scalar
        };
        assert_eq!(GlKernel::best_available(), expected);
        assert_eq!(DualOrderGl::new([-0.8, 0.7], 10, TS).kernel(), expected);
    }

    /// The AVX-512 kernel splits the sums by ring position, not by address: the same data at
    /// every alignment gives the same bits. (Otherwise two processes whose allocator placed the
    /// tables differently would not match bit for bit.)
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx512_rounding_does_not_depend_on_addresses() {
        if !GlKernel::Avx512F.is_available() {
            eprintln!("AVX-512F not available on this CPU: nothing to check");
            return;
        }
        let memory = 203;
        let mut gl = DualOrderGl::with_kernel([-0.8, 0.7], memory, TS, GlKernel::Avx512F).unwrap();
        for k in 0..memory + 50 {
            gl.push_and_eval(&test_signal(k));
        }
        let weights: Vec<Vec<f64>> = gl
            .padded_weights
            .iter()
            .map(|table| table.as_slice().to_vec())
            .collect();
        let history: Vec<Vec<f64>> = gl
            .history
            .iter()
            .map(|ring| ring.as_slice().to_vec())
            .collect();
        for window_start in [1, 5, 8, 9, 100, memory] {
            let lead = window_start % BLOCK;
            let blocks = window_start - lead..(window_start + memory).next_multiple_of(BLOCK);
            let mut results = Vec::new();
            for shift in 0..BLOCK {
                // Copies of the tables starting `shift` elements into fresh buffers.
                let place = |data: &[f64]| {
                    let mut buffer = vec![f64::NAN; shift];
                    buffer.extend_from_slice(data);
                    buffer
                };
                let w: Vec<Vec<f64>> = weights.iter().map(|t| place(t)).collect();
                let x: Vec<Vec<f64>> = history.iter().map(|r| place(&r[blocks.clone()])).collect();
                // SAFETY: this branch runs only where AVX-512F is available (checked above).
                let sums = unsafe {
                    fused_dot_avx512f(
                        [&w[0][shift..], &w[1][shift..]],
                        [&x[0][shift..], &x[1][shift..], &x[2][shift..]],
                        lead,
                    )
                };
                results.push(sums.map(|per_order| per_order.map(f64::to_bits)));
            }
            assert!(
                results.iter().all(|r| *r == results[0]),
                "window start {window_start}: {results:?}"
            );
        }
    }

    /// Lanes outside the window are masked, not multiplied by a zero weight: an infinite sample
    /// gives the infinity the scalar formula gives, not ∞ · 0 = NaN.
    #[test]
    fn an_infinite_sample_gives_the_same_infinity_in_every_kernel() {
        for memory in [5, 12, 40] {
            let outputs: Vec<_> = available_kernels()
                .into_iter()
                .map(|kernel| {
                    let mut gl = DualOrderGl::with_kernel([-0.8, 0.7], memory, TS, kernel).unwrap();
                    let mut out = Vec::new();
                    for k in 0..3 * memory {
                        let mut x = test_signal(k);
                        if k == memory + 2 {
                            x[1] = f64::INFINITY;
                        }
                        out.push(gl.push_and_eval(&x));
                    }
                    out
                })
                .collect();
            for (k, scalar) in outputs[0].iter().enumerate() {
                for other in &outputs[1..] {
                    for o in 0..2 {
                        for c in 0..CHANNELS {
                            let (a, b) = (scalar[o][c], other[k][o][c]);
                            assert_eq!(
                                (
                                    a.is_nan(),
                                    a.is_infinite(),
                                    a.is_sign_positive() || a.is_nan()
                                ),
                                (
                                    b.is_nan(),
                                    b.is_infinite(),
                                    b.is_sign_positive() || b.is_nan()
                                ),
                                "Nm {memory} k {k} order {o} ch {c}: {a} vs {b}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn clones_continue_identically() {
        for kernel in available_kernels() {
            let mut gl = DualOrderGl::with_kernel([-0.8, 0.7], 333, TS, kernel).unwrap();
            for k in 0..500 {
                gl.push_and_eval(&test_signal(k));
            }
            let mut copy = gl.clone();
            for k in 500..1200 {
                let x = test_signal(k);
                assert_eq!(
                    gl.push_and_eval(&x),
                    copy.push_and_eval(&x),
                    "{kernel:?} k {k}"
                );
            }
        }
    }

    /// `eval` is a pure function of the operator and the sample: evaluating any number of
    /// candidate samples between two pushes changes no later value, bit for bit.
    #[test]
    fn eval_changes_nothing() {
        for kernel in available_kernels() {
            let mut plain = DualOrderGl::with_kernel([-0.8, 0.7], 57, TS, kernel).unwrap();
            let mut probed = plain.clone();
            for k in 0..300 {
                let x = test_signal(k);
                let first = probed.eval(&(x * 3.0));
                assert_eq!(probed.eval(&(x * 3.0)), first, "{kernel:?} k {k}");
                assert_eq!(probed.eval(&x), plain.eval(&x), "{kernel:?} k {k}");
                assert_eq!(
                    plain.push_and_eval(&x),
                    probed.push_and_eval(&x),
                    "{kernel:?} k {k}"
                );
            }
        }
    }

    /// Memory 1 has no tail: the value is Ts^(−a) x_k whatever came before.
    #[test]
    fn memory_one_is_the_scaled_sample() {
        for kernel in available_kernels() {
            let mut gl = DualOrderGl::with_kernel([-0.8, 0.7], 1, TS, kernel).unwrap();
            for k in 0..20 {
                let x = test_signal(k);
                let [a, b] = gl.push_and_eval(&x);
                assert_eq!(a, x * TS.powf(0.8), "{kernel:?} k {k}");
                assert_eq!(b, x * TS.powf(-0.7), "{kernel:?} k {k}");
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
        for kernel in [GlKernel::Avx2Fma, GlKernel::Avx512F] {
            let built = DualOrderGl::with_kernel([0.5, -0.5], 10, TS, kernel);
            if kernel.is_available() {
                assert_eq!(built.unwrap().kernel(), kernel);
            } else {
                assert_eq!(built.unwrap_err(), KernelUnavailable { kernel });
            }
        }
        assert!(DualOrderGl::with_kernel([0.5, -0.5], 10, TS, GlKernel::Scalar).is_ok());
    }
}
