//! When a spinning controller starts to poll: shortly before the next state is due, not for the
//! whole cycle.
//!
//! Busy-polling the whole cycle takes a core at 100 %, which on a kernel with RT throttling
//! (`sched_rt_runtime_us` < period) is taken off the core for the rest of each throttling period
//! (50 ms per second by default), and which starves everything else on a small machine. The I/O
//! process ticks on absolute deadlines `t0 + n·T` (skipped periods keep that grid), so the
//! arrival of the next state is predictable: the controller sleeps until `lead` before it and
//! polls from there. `lead` covers the I/O process's wake-up jitter and the controller's own.

/// The arrival grid of joint states, learnt from their stamps.
#[derive(Debug, Clone, Copy)]
pub struct SpinSchedule {
    period_ns: u64,
    lead_ns: u64,
    /// A stamp on the grid: a tick plus the smallest wake latency of the I/O process seen.
    anchor: Option<u64>,
}

impl SpinSchedule {
    /// `lead_ns` = 0: poll the whole cycle. `lead_ns` must be below `period_ns`.
    pub fn new(period_ns: u64, lead_ns: u64) -> SpinSchedule {
        SpinSchedule {
            period_ns,
            lead_ns,
            anchor: None,
        }
    }

    /// A state stamped `stamp_ns` arrived; `was_waiting`: it was there already when polling
    /// began (the grid is late, or the controller was).
    ///
    /// The grid moves only earlier, never later on its own: a late state (the I/O process woke
    /// late) says nothing about the ticks, while an early one shows the grid is late. A state
    /// found waiting re-anchors the grid on it, which corrects a late anchor within a cycle.
    pub fn observe(&mut self, stamp_ns: u64, was_waiting: bool) {
        let Some(anchor) = self.anchor else {
            self.anchor = Some(stamp_ns);
            return;
        };
        let period = i128::from(self.period_ns);
        let behind = (i128::from(stamp_ns) - i128::from(anchor)).rem_euclid(period);
        // Within a quarter period before a grid point: the grid is that much late.
        if was_waiting || behind > period - period / 4 {
            self.anchor = Some(stamp_ns);
        }
    }

    /// When to start polling for the state after the one stamped `last_stamp_ns` (already
    /// [`observe`](Self::observe)d); `None`: now (no grid yet, or polling the whole cycle).
    pub fn poll_from(&self, last_stamp_ns: u64) -> Option<u64> {
        let anchor = i128::from(self.anchor?);
        if self.lead_ns == 0 {
            return None;
        }
        let period = i128::from(self.period_ns);
        // The last state's own grid point is the last one at or before its stamp (observed
        // first, so a stamp ahead of the grid has moved it); the next state's is one later.
        let n = (i128::from(last_stamp_ns) - anchor).div_euclid(period) + 1;
        u64::try_from(anchor + n * period - i128::from(self.lead_ns)).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 500_000;
    const LEAD: u64 = 100_000;

    fn tick(n: u64) -> u64 {
        10_000_000 + n * T
    }

    #[test]
    fn without_a_grid_or_with_zero_lead_it_polls_now() {
        let mut s = SpinSchedule::new(T, 0);
        assert_eq!(s.poll_from(1_000_000), None);
        s.observe(1_000_000, false);
        assert_eq!(s.poll_from(1_000_000), None, "lead 0 polls the whole cycle");
        assert_eq!(SpinSchedule::new(T, LEAD).poll_from(5), None);
    }

    #[test]
    fn polls_lead_before_the_next_tick_plus_the_smallest_latency() {
        let mut s = SpinSchedule::new(T, LEAD);
        for (n, latency) in [(0, 40_000), (1, 25_000), (2, 60_000), (3, 30_000)] {
            s.observe(tick(n) + latency, false);
        }
        assert_eq!(s.poll_from(tick(3) + 30_000), Some(tick(4) + 25_000 - LEAD));
    }

    #[test]
    fn skipped_periods_keep_the_grid() {
        let mut s = SpinSchedule::new(T, LEAD);
        s.observe(tick(0) + 30_000, false);
        // The I/O process slept through ticks 1..=6 (a stall) and woke late for tick 7.
        s.observe(tick(7) + 200_000, false);
        assert_eq!(
            s.poll_from(tick(7) + 200_000),
            Some(tick(8) + 30_000 - LEAD)
        );
    }

    #[test]
    fn a_late_state_does_not_move_the_grid() {
        let mut s = SpinSchedule::new(T, LEAD);
        s.observe(tick(0) + 20_000, false);
        // 240 µs and 330 µs late: the next states are still due at their ticks + 20 µs.
        s.observe(tick(1) + 240_000, false);
        assert_eq!(
            s.poll_from(tick(1) + 240_000),
            Some(tick(2) + 20_000 - LEAD)
        );
        s.observe(tick(2) + 330_000, false);
        assert_eq!(
            s.poll_from(tick(2) + 330_000),
            Some(tick(3) + 20_000 - LEAD)
        );
    }

    #[test]
    fn a_late_first_stamp_is_corrected_by_the_first_state_found_waiting() {
        let mut s = SpinSchedule::new(T, LEAD);
        // The first state came 400 µs after its tick; the grid is then late by 370 µs.
        s.observe(tick(0) + 400_000, false);
        assert_eq!(
            s.poll_from(tick(0) + 400_000),
            Some(tick(1) + 400_000 - LEAD)
        );
        // Polling began at tick 1 + 300 µs and state 1 (stamped tick 1 + 30 µs) was there.
        s.observe(tick(1) + 30_000, true);
        assert_eq!(s.poll_from(tick(1) + 30_000), Some(tick(2) + 30_000 - LEAD));
    }
}
