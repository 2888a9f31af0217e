//! The I/O cycle at a fixed phase to the drives' SYNC0 (distributed clocks).
//!
//! Each DC cycle's frame carries an FRMW of the reference clock's system time: the DC time at
//! which the frame passed the first drive. SYNC0 fires on the grid `start + n·cycle` of that
//! time, with `start` a whole number of cycles (ethercrab rounds it), so the frame's phase in the
//! SYNC0 cycle is `time mod cycle`. The wanted phase is the configured SYNC0 shift; the phase
//! error is the difference, wrapped into half a cycle either way.
//!
//! The I/O process's timer runs on CLOCK_MONOTONIC, the reference clock on its own quartz: the
//! two drift apart (tens of ppm). [`PhaseLock`] moves the timer's deadlines to follow the
//! reference clock: once by the whole error when it first measures (acquisition), then by a
//! proportional-integral correction limited to [`MAX_STEP_CYCLE_FRACTION`] of a cycle per cycle,
//! so that one late wake-up moves the schedule a little, not by its lateness. The integral takes
//! up the constant drift, so the error settles at zero, not at drift / gain.
//!
//! Everything here is arithmetic on integers and floats: no allocation, no formatting.

use delta_rt_support::Histogram;

/// A drive's error settings (ETG.1020 object 0x10F1).
pub const ERROR_SETTINGS: u16 = delta_config::ethercat_profile::object::ERROR_SETTINGS;
/// Its sub-index of the sync error counter limit (UINT16).
pub const SYNC_ERROR_COUNTER_LIMIT: u8 =
    delta_config::ethercat_profile::object::SYNC_ERROR_COUNTER_LIMIT;

/// Proportional gain of the phase correction (per cycle).
pub const PHASE_GAIN_P: f64 = 0.1;
/// Integral gain of the phase correction (per cycle). With [`PHASE_GAIN_P`] the closed loop's
/// poles are at |z| = 0.95: a disturbance decays to a tenth in about 45 cycles, without
/// oscillation worth the name.
pub const PHASE_GAIN_I: f64 = 0.005;
/// Largest correction of one cycle after acquisition, as a fraction of the cycle.
pub const MAX_STEP_CYCLE_FRACTION: f64 = 0.05;
/// An error beyond this fraction of a cycle for [`RELOCK_AFTER_CYCLES`] cycles in a row means
/// the phase was lost (a new SYNC0 start after re-initialisation): it is acquired again.
pub const LOST_PHASE_CYCLE_FRACTION: f64 = 0.25;
pub const RELOCK_AFTER_CYCLES: u32 = 20;

/// The phase controller and its measurement.
#[derive(Clone)]
pub struct PhaseLock {
    period_ns: u64,
    shift_ns: u64,
    integral_ns: f64,
    acquired: bool,
    far_cycles: u32,
    /// Correction not yet taken by the timer [ns].
    pending_ns: i64,
    last_error_ns: Option<i64>,
    /// |phase error| of every cycle after acquisition [ns].
    errors: Histogram,
    acquisitions: u64,
}

impl PhaseLock {
    /// For a SYNC0 cycle of `period_ns` (> 0) and the frame wanted `shift_ns` after SYNC0.
    pub fn new(period_ns: u64, shift_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            shift_ns: shift_ns % period_ns.max(1),
            integral_ns: 0.0,
            acquired: false,
            far_cycles: 0,
            pending_ns: 0,
            last_error_ns: None,
            errors: Histogram::new(),
            acquisitions: 0,
        }
    }

    /// The phase error of a frame that passed the reference clock at DC time `dc_time_ns`:
    /// positive when the frame is late, in `[-cycle/2, cycle/2)`.
    pub fn phase_error_ns(&self, dc_time_ns: u64) -> i64 {
        let p = self.period_ns as i64;
        let phase = (dc_time_ns % self.period_ns) as i64;
        (phase - self.shift_ns as i64 + p + p / 2).rem_euclid(p) - p / 2
    }

    /// One cycle's measurement: records the error (after acquisition) and adds the correction
    /// of the next deadlines to what [`take_correction_ns`](Self::take_correction_ns) returns.
    pub fn update(&mut self, dc_time_ns: u64) {
        let e = self.phase_error_ns(dc_time_ns);
        self.last_error_ns = Some(e);
        let p = self.period_ns as f64;
        if self.acquired && (e.unsigned_abs() as f64) > LOST_PHASE_CYCLE_FRACTION * p {
            self.far_cycles += 1;
            if self.far_cycles >= RELOCK_AFTER_CYCLES {
                self.acquired = false;
            }
        } else {
            self.far_cycles = 0;
        }
        if !self.acquired {
            self.acquired = true;
            self.acquisitions += 1;
            self.integral_ns = 0.0;
            self.far_cycles = 0;
            self.pending_ns = self.pending_ns.saturating_sub(e);
            return;
        }
        self.errors.record(e.unsigned_abs());
        let max_step = MAX_STEP_CYCLE_FRACTION * p;
        let ef = e as f64;
        let wanted = PHASE_GAIN_P * ef + PHASE_GAIN_I * (self.integral_ns + ef);
        // Anti-windup: the integral grows only while the correction is not limited.
        if wanted.abs() <= max_step {
            self.integral_ns += ef;
        }
        let step = wanted.clamp(-max_step, max_step);
        self.pending_ns = self.pending_ns.saturating_sub(step.round() as i64);
    }

    /// Acquires the phase again at the next measurement (SYNC0 was started anew).
    pub fn reacquire(&mut self) {
        self.acquired = false;
    }

    /// The correction of the next deadline and all later ones since the last call [ns]:
    /// negative moves them earlier.
    pub fn take_correction_ns(&mut self) -> i64 {
        std::mem::take(&mut self.pending_ns)
    }

    /// The phase error of the last measured cycle [ns].
    pub fn last_error_ns(&self) -> Option<i64> {
        self.last_error_ns
    }

    /// |phase error| of the cycles after the phase was acquired [ns].
    pub fn errors(&self) -> &Histogram {
        &self.errors
    }

    /// How often the phase was acquired (1 after a clean start; more after lost phase).
    pub fn acquisitions(&self) -> u64 {
        self.acquisitions
    }

    /// The next SYNC0 + shift after DC time `dc_now_ns`, as a wait from then [ns].
    pub fn wait_to_next_slot_ns(&self, dc_now_ns: u64) -> u64 {
        let e = self.phase_error_ns(dc_now_ns);
        // Late by e: the slot is `period - e` away (or `-e` when early or on it).
        if e <= 0 {
            e.unsigned_abs()
        } else {
            self.period_ns - e as u64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 500_000;

    #[test]
    fn the_phase_error_is_wrapped_into_half_a_cycle() {
        let lock = PhaseLock::new(P, 50_000);
        assert_eq!(lock.phase_error_ns(7 * P + 50_000), 0);
        assert_eq!(lock.phase_error_ns(7 * P + 51_000), 1_000);
        assert_eq!(lock.phase_error_ns(7 * P + 49_000), -1_000);
        assert_eq!(lock.phase_error_ns(7 * P + 300_000), -250_000);
        assert_eq!(lock.phase_error_ns(7 * P + 299_999), 249_999);
        assert_eq!(lock.phase_error_ns(7 * P), -50_000);
        assert_eq!(lock.wait_to_next_slot_ns(7 * P + 49_000), 1_000);
        assert_eq!(lock.wait_to_next_slot_ns(7 * P + 51_000), P - 1_000);
    }

    /// A reference clock `ppm` fast against the timer: the frames' DC times, the timer moved by
    /// the lock's corrections. Returns the errors of every cycle.
    fn run(ppm: f64, start_phase_ns: u64, cycles: usize) -> (PhaseLock, Vec<i64>) {
        let mut lock = PhaseLock::new(P, 50_000);
        let mut deadline: i64 = 0;
        let mut errors = Vec::new();
        for k in 0..cycles {
            let dc = 1_000 * P + start_phase_ns + (deadline as f64 * (1.0 + ppm * 1e-6)) as u64;
            lock.update(dc);
            errors.push(lock.last_error_ns().unwrap());
            deadline += P as i64 + lock.take_correction_ns();
            let _ = k;
        }
        (lock, errors)
    }

    #[test]
    fn the_lock_acquires_at_once_and_takes_up_the_drift() {
        for (ppm, start) in [(100.0, 400_000), (-100.0, 10_000), (0.0, 250_000)] {
            let (lock, errors) = run(ppm, start, 3000);
            assert_eq!(lock.acquisitions(), 1);
            // Drift of 100 ppm is 50 ns per cycle: after the jump the error stays within a few
            // cycles' drift, and the integral brings it to the rounding of the corrections.
            let worst = errors[1..].iter().map(|e| e.abs()).max().unwrap();
            assert!(worst <= 600, "{ppm} ppm: worst {worst} ns");
            let settled = errors[500..].iter().map(|e| e.abs()).max().unwrap();
            assert!(settled <= 2, "{ppm} ppm: settled {settled} ns");
            assert_eq!(lock.errors().count(), 2999);
        }
    }

    #[test]
    fn one_late_frame_moves_the_schedule_by_one_limited_step() {
        let mut lock = PhaseLock::new(P, 50_000);
        lock.update(1_000 * P + 50_000);
        assert_eq!(lock.take_correction_ns(), 0);
        // 240 µs late (a stalled wake-up): 0.1 · 240 + 0.005 · 240 µs is more than 5 % of the
        // cycle, so the schedule moves by that, and the integral is left alone.
        lock.update(1_001 * P + 290_000);
        assert_eq!(lock.take_correction_ns(), -25_000);
        // 20 µs late: 0.1 · 20 + 0.005 · 20 µs, the late frame not in the sum.
        lock.update(1_002 * P + 70_000);
        assert_eq!(lock.take_correction_ns(), -2_100);
        assert_eq!(lock.acquisitions(), 1);
    }

    #[test]
    fn a_phase_lost_for_good_is_acquired_again() {
        let mut lock = PhaseLock::new(P, 50_000);
        lock.update(50_000);
        for k in 0..RELOCK_AFTER_CYCLES {
            lock.update(u64::from(k + 1) * P + 300_000);
            lock.take_correction_ns();
        }
        assert_eq!(lock.acquisitions(), 2);
    }
}
