//! A periodic timer with absolute deadlines on CLOCK_MONOTONIC.
//!
//! Deadline `n` is `start + n * period`, whatever happened before: lateness never accumulates
//! into drift. The thread sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, until the
//! deadline or, with a spin tail, until `deadline - spin` and then polls the clock up to the
//! deadline (for sub-100 µs jitter on a core of its own; it burns that core).
//!
//! When a wake comes so late that later deadlines have passed too, those periods are skipped
//! (the next deadline is the first one still ahead), reported in [`Wake::missed`] and counted in
//! [`PeriodicTimer::overruns`]: every lateness is counted, never hidden. Not for tests with wall
//! time assertions: this machine stalls for 100 ms at times.

use std::time::Duration;

use thiserror::Error;

use crate::clock::{monotonic_ns, to_timespec};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum TimerError {
    #[error("timer period must be positive")]
    ZeroPeriod,
    #[error("spin tail {spin_ns} ns must be shorter than the period {period_ns} ns")]
    SpinTooLong { spin_ns: u64, period_ns: u64 },
    #[error("period {0:?} does not fit in 64-bit nanoseconds")]
    PeriodTooLong(Duration),
}

/// One wake-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// Index of the deadline woken for (`start + cycle * period`); jumps by `1 + missed`.
    pub cycle: u64,
    pub deadline_ns: u64,
    /// CLOCK_MONOTONIC when the thread ran again.
    pub woke_ns: u64,
    /// `woke_ns - deadline_ns` (never negative: the sleep is absolute).
    pub latency_ns: u64,
    /// Deadlines after this one that had already passed on waking, and are skipped.
    pub missed: u64,
}

#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    period_ns: u64,
    spin_ns: u64,
    start_ns: u64,
    next_cycle: u64,
    overruns: u64,
}

impl PeriodicTimer {
    /// First deadline one period from now.
    pub fn new(period: Duration, spin_tail: Option<Duration>) -> Result<Self, TimerError> {
        let period_ns = to_ns(period)?;
        Self::starting_at(monotonic_ns().saturating_add(period_ns), period, spin_tail)
    }

    /// First deadline at `first_deadline_ns` (CLOCK_MONOTONIC), e.g. to align processes.
    pub fn starting_at(
        first_deadline_ns: u64,
        period: Duration,
        spin_tail: Option<Duration>,
    ) -> Result<Self, TimerError> {
        let period_ns = to_ns(period)?;
        if period_ns == 0 {
            return Err(TimerError::ZeroPeriod);
        }
        let spin_ns = match spin_tail {
            Some(s) => to_ns(s)?,
            None => 0,
        };
        if spin_ns >= period_ns {
            return Err(TimerError::SpinTooLong { spin_ns, period_ns });
        }
        Ok(Self {
            period_ns,
            spin_ns,
            start_ns: first_deadline_ns,
            next_cycle: 0,
            overruns: 0,
        })
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline [`wait`](Self::wait) sleeps until next.
    pub fn next_deadline_ns(&self) -> u64 {
        self.deadline_of(self.next_cycle)
    }

    /// Moves the next deadline and every later one by `delta_ns` (later when positive), e.g. to
    /// keep the cycle at a fixed phase to a clock the timer does not follow (the distributed
    /// clocks of an EtherCAT segment). A deadline moved into the past is woken for at once.
    pub fn shift(&mut self, delta_ns: i64) {
        self.start_ns = self.start_ns.saturating_add_signed(delta_ns);
    }

    /// Deadlines skipped since start.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    fn deadline_of(&self, cycle: u64) -> u64 {
        self.start_ns
            .saturating_add(cycle.saturating_mul(self.period_ns))
    }

    /// Sleeps until the next deadline and reports how late the thread ran.
    pub fn wait(&mut self) -> Wake {
        let cycle = self.next_cycle;
        let deadline_ns = self.deadline_of(cycle);
        if self.spin_ns > 0 {
            sleep_until(deadline_ns - self.spin_ns.min(deadline_ns));
            while monotonic_ns() < deadline_ns {
                std::hint::spin_loop();
            }
        } else {
            sleep_until(deadline_ns);
        }
        let woke_ns = monotonic_ns();
        let latency_ns = woke_ns.saturating_sub(deadline_ns);
        // Deadlines `cycle + 1 ..= cycle + missed` are already past.
        let missed = latency_ns / self.period_ns;
        self.overruns += missed;
        self.next_cycle = cycle + 1 + missed;
        Wake {
            cycle,
            deadline_ns,
            woke_ns,
            latency_ns,
            missed,
        }
    }
}

fn to_ns(d: Duration) -> Result<u64, TimerError> {
    u64::try_from(d.as_nanos()).map_err(|_| TimerError::PeriodTooLong(d))
}

/// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` until `deadline_ns`, resumed after signals.
pub fn sleep_until(deadline_ns: u64) {
    let ts = to_timespec(deadline_ns);
    loop {
        // SAFETY: `ts` is a valid timespec that outlives the call; with TIMER_ABSTIME the
        // remaining-time pointer is unused and may be null.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        // clock_nanosleep returns the error number itself; EINTR: a signal, sleep on.
        if rc != libc::EINTR {
            debug_assert_eq!(rc, 0, "clock_nanosleep failed");
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: Duration = Duration::from_millis(1);

    #[test]
    fn rejects_bad_periods() {
        assert_eq!(
            PeriodicTimer::new(Duration::ZERO, None).unwrap_err(),
            TimerError::ZeroPeriod
        );
        assert!(matches!(
            PeriodicTimer::new(PERIOD, Some(PERIOD)),
            Err(TimerError::SpinTooLong { .. })
        ));
        assert!(matches!(
            PeriodicTimer::new(Duration::MAX, None),
            Err(TimerError::PeriodTooLong(_))
        ));
    }

    #[test]
    fn a_shift_moves_the_next_deadline_and_all_later_ones() {
        let mut timer = PeriodicTimer::starting_at(1_000_000, PERIOD, None).unwrap();
        let period = timer.period_ns();
        timer.shift(-3_000);
        assert_eq!(timer.next_deadline_ns(), 1_000_000 - 3_000);
        timer.shift(10_000);
        assert_eq!(timer.next_deadline_ns(), 1_000_000 + 7_000);
        assert_eq!(timer.deadline_of(2), 1_000_000 + 7_000 + 2 * period);
    }

    /// Only logical properties: deadlines on the period grid, wake never before the deadline,
    /// every skipped deadline accounted for. No absolute latency.
    fn check_progression(spin: Option<Duration>) {
        let mut timer = PeriodicTimer::new(PERIOD, spin).unwrap();
        let first = timer.next_deadline_ns();
        let mut last: Option<Wake> = None;
        let mut missed = 0;
        for _ in 0..50 {
            let w = timer.wait();
            assert_eq!(w.deadline_ns, first + w.cycle * timer.period_ns());
            assert!(w.woke_ns >= w.deadline_ns);
            assert_eq!(w.latency_ns, w.woke_ns - w.deadline_ns);
            assert_eq!(w.missed, w.latency_ns / timer.period_ns());
            if let Some(prev) = last {
                assert_eq!(w.cycle, prev.cycle + 1 + prev.missed);
                assert!(w.woke_ns >= prev.woke_ns);
            }
            missed += w.missed;
            last = Some(w);
        }
        assert_eq!(timer.overruns(), missed);
        assert!(timer.next_deadline_ns() > last.unwrap().woke_ns);
    }

    #[test]
    fn deadlines_progress_on_the_grid() {
        check_progression(None);
    }

    #[test]
    fn spin_tail_keeps_the_grid() {
        check_progression(Some(Duration::from_micros(100)));
    }

    #[test]
    fn an_overrun_is_counted_and_skipped() {
        let mut timer = PeriodicTimer::new(PERIOD, None).unwrap();
        let w0 = timer.wait();
        // Work far longer than a period: at least 4 deadlines pass.
        std::thread::sleep(PERIOD * 5);
        let w1 = timer.wait();
        assert!(w1.woke_ns >= w0.deadline_ns + 5 * timer.period_ns());
        assert!(w1.cycle == w0.cycle + 1 + w0.missed);
        assert!(w1.missed >= 4, "{w1:?}");
        assert_eq!(timer.overruns(), w0.missed + w1.missed);
        assert!(timer.next_deadline_ns() > w1.woke_ns);
    }

    #[test]
    fn a_deadline_in_the_past_returns_at_once() {
        let now = monotonic_ns();
        let mut timer =
            PeriodicTimer::starting_at(now.saturating_sub(10_000_000), PERIOD, None).unwrap();
        let w = timer.wait();
        assert_eq!(w.cycle, 0);
        assert!(w.missed >= 10, "{w:?}");
    }
}
