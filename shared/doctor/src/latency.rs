//! The wake-up latency probe: a cyclictest-like thread on the controller's core.
//!
//! A thread pinned to the core, at the controller's SCHED_FIFO priority where permitted, sleeps to
//! absolute deadlines on CLOCK_MONOTONIC ([`delta_rt_support::PeriodicTimer`]) at the cell's
//! control period, and records how late it woke. It takes the whole duration (seconds), so it is
//! not part of [`crate::run_fast_checks`], and tests never call [`measure`]; [`check`] (the
//! verdict from a measurement) is pure and tested.
//!
//! Verdict, relative to the control period `Ts` (a controller woken late has that much less of its
//! period left): max ≤ Ts/10 ok, max ≤ Ts/2 degraded, more unfit. A probe that could not get
//! SCHED_FIFO is at best degraded: its figures are those of an ordinary thread.

use std::ops::ControlFlow;
use std::time::Duration;

use delta_rt_support::{
    AffinityError, Histogram, PeriodicTimer, SchedError, Summary, TimerError, Wake,
    pin_current_thread, prefault_stack, set_fifo,
};
use serde::Serialize;
use thiserror::Error;

use crate::{Check, Verdict};

pub const NAME: &str = "wake-latency";
/// Allowed probe durations [s].
pub const DURATION_RANGE_S: (f64, f64) = (0.1, 60.0);
/// Allowed probe periods [s] (the range of `[cell].control_period_s`).
pub const PERIOD_RANGE_S: (f64, f64) = (1e-5, 0.01);
/// Upper edges of the histogram bins [µs]; a last bin takes the rest.
pub const BIN_EDGES_US: [u64; 11] = [5, 10, 20, 50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000];

/// What to measure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyOptions {
    /// Core to pin the probe to (the controller's).
    pub core: usize,
    /// SCHED_FIFO priority of the probe (the controller's).
    pub fifo_priority: i32,
    /// Wake-up period (the control period).
    pub period: Duration,
    /// How long to measure.
    pub duration: Duration,
}

#[derive(Debug, Error)]
pub enum LatencyError {
    #[error(
        "latency probe duration {value_s} s is out of range (allowed: {} <= duration <= {} s)",
        DURATION_RANGE_S.0, DURATION_RANGE_S.1
    )]
    Duration { value_s: f64 },
    #[error(
        "latency probe period {value_s} s is out of range (allowed: {} <= period <= {} s)",
        PERIOD_RANGE_S.0, PERIOD_RANGE_S.1
    )]
    Period { value_s: f64 },
    #[error("cannot pin the latency probe to core {core} ([controller].core): {source}")]
    Pin { core: usize, source: AffinityError },
    #[error("cannot run the latency probe at SCHED_FIFO {priority}: {source}")]
    Sched { priority: i32, source: SchedError },
    #[error("latency probe timer: {0}")]
    Timer(#[from] TimerError),
    #[error("cannot start the latency probe thread: {0}")]
    Spawn(std::io::Error),
    #[error("the latency probe thread panicked")]
    Panicked,
}

impl LatencyOptions {
    pub fn validate(&self) -> Result<(), LatencyError> {
        let d = self.duration.as_secs_f64();
        if !(DURATION_RANGE_S.0..=DURATION_RANGE_S.1).contains(&d) {
            return Err(LatencyError::Duration { value_s: d });
        }
        let p = self.period.as_secs_f64();
        if !(PERIOD_RANGE_S.0..=PERIOD_RANGE_S.1).contains(&p) {
            return Err(LatencyError::Period { value_s: p });
        }
        Ok(())
    }
}

/// One bin of the histogram: wake-ups with `lo_us <= latency < hi_us` (`hi_us` `None`: no bound).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct LatencyBin {
    pub lo_us: u64,
    pub hi_us: Option<u64>,
    pub count: u64,
}

/// What the probe measured.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyMeasurement {
    pub core: usize,
    pub period_ns: u64,
    /// Whether the probe ran SCHED_FIFO (else: not permitted, and the reason).
    pub fifo: Result<i32, String>,
    /// Wake-ups recorded.
    pub wakes: u64,
    /// Deadlines skipped because a wake-up came later than a whole period.
    pub overruns: u64,
    /// Wake-up latency percentiles [ns].
    pub summary: Summary,
    pub bins: Vec<LatencyBin>,
}

fn empty_bins() -> Vec<LatencyBin> {
    let mut lo = 0;
    let mut bins: Vec<LatencyBin> = BIN_EDGES_US
        .iter()
        .map(|&hi| {
            let b = LatencyBin {
                lo_us: lo,
                hi_us: Some(hi),
                count: 0,
            };
            lo = hi;
            b
        })
        .collect();
    bins.push(LatencyBin {
        lo_us: lo,
        hi_us: None,
        count: 0,
    });
    bins
}

fn bin_of(latency_ns: u64) -> usize {
    let us = latency_ns / 1000;
    BIN_EDGES_US
        .iter()
        .position(|&hi| us < hi)
        .unwrap_or(BIN_EDGES_US.len())
}

/// Bins `latencies_ns` as [`measure`] does (for tests and reports).
pub fn bin(latencies_ns: impl IntoIterator<Item = u64>) -> Vec<LatencyBin> {
    let mut bins = empty_bins();
    for l in latencies_ns {
        bins[bin_of(l)].count += 1;
    }
    bins
}

/// Runs the probe for `opts.duration` on a thread of its own (the calling thread is untouched).
/// Blocks for that long.
pub fn measure(opts: &LatencyOptions) -> Result<LatencyMeasurement, LatencyError> {
    opts.validate()?;
    let opts = *opts;
    let handle = std::thread::Builder::new()
        .name("doctor-latency".into())
        .spawn(move || probe_thread(&opts))
        .map_err(LatencyError::Spawn)?;
    handle.join().map_err(|_| LatencyError::Panicked)?
}

fn probe_thread(opts: &LatencyOptions) -> Result<LatencyMeasurement, LatencyError> {
    pin_current_thread(opts.core).map_err(|source| LatencyError::Pin {
        core: opts.core,
        source,
    })?;
    let fifo = match set_fifo(opts.fifo_priority, true) {
        Ok(()) => Ok(opts.fifo_priority),
        Err(e) if e.is_not_permitted() => Err(e.to_string()),
        Err(source) => {
            return Err(LatencyError::Sched {
                priority: opts.fifo_priority,
                source,
            });
        }
    };
    prefault_stack(64 * 1024);
    let mut hist = Histogram::new();
    let mut bins = empty_bins();
    let duration_ns = u64::try_from(opts.duration.as_nanos()).unwrap_or(u64::MAX);
    let mut wakes = 0u64;
    let timed = wake_up_loop(opts.period, |w, period_ns| {
        hist.record(w.latency_ns);
        bins[bin_of(w.latency_ns)].count += 1;
        wakes += 1;
        if w.cycle.saturating_mul(period_ns) >= duration_ns {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })?;
    Ok(LatencyMeasurement {
        core: opts.core,
        period_ns: timed.period_ns,
        fifo,
        wakes,
        overruns: timed.overruns,
        summary: hist.summary(),
        bins,
    })
}

/// What [`wake_up_loop`] timed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WakeUpLoop {
    pub period_ns: u64,
    /// Deadlines skipped because a wake-up came later than a whole period.
    pub overruns: u64,
}

/// The probe's loop, on the calling thread (pinned and prioritised by the caller): sleeps to
/// absolute deadlines on CLOCK_MONOTONIC every `period`, the first one period from now, and hands
/// every wake-up and the period [ns] to `on_wake` until it breaks.
pub fn wake_up_loop(
    period: Duration,
    mut on_wake: impl FnMut(&Wake, u64) -> ControlFlow<()>,
) -> Result<WakeUpLoop, TimerError> {
    let mut timer = PeriodicTimer::new(period, None)?;
    let period_ns = timer.period_ns();
    while on_wake(&timer.wait(), period_ns).is_continue() {}
    Ok(WakeUpLoop {
        period_ns,
        overruns: timer.overruns(),
    })
}

fn us(ns: u64) -> String {
    if ns >= 10_000_000 {
        format!("{:.0} ms", ns as f64 / 1e6)
    } else if ns >= 1_000_000 {
        format!("{:.2} ms", ns as f64 / 1e6)
    } else {
        format!("{:.1} µs", ns as f64 / 1e3)
    }
}

/// The verdict on a measurement.
pub fn check(m: &LatencyMeasurement) -> Check {
    let s = &m.summary;
    let period = m.period_ns;
    let sched = match &m.fifo {
        Ok(p) => format!("SCHED_FIFO {p}"),
        Err(_) => "SCHED_OTHER (SCHED_FIFO not permitted)".to_string(),
    };
    let measured = format!(
        "p50 {}, p99 {}, p99.9 {}, max {} over {} wake-ups at {} on core {} ({sched}); {} \
         periods overrun",
        us(s.p50),
        us(s.p99),
        us(s.p999),
        us(s.max),
        m.wakes,
        us(period),
        m.core,
        m.overruns
    );
    let expected = format!(
        "max <= {} (a tenth of the control period {}); tuned PREEMPT_RT machines reach 10-50 µs",
        us(period / 10),
        us(period)
    );
    let mut verdict = if s.max <= period / 10 {
        Verdict::Ok
    } else if s.max <= period / 2 {
        Verdict::Degraded
    } else {
        Verdict::Unfit
    };
    if m.fifo.is_err() {
        verdict = verdict.max(Verdict::Degraded);
    }
    let mut out = if verdict == Verdict::Ok {
        Check::ok(NAME, measured, expected)
    } else {
        let mut fix = "work down the other checks first (PREEMPT_RT, isolcpus/nohz_full/rcu_nocbs, \
                       IRQs off the core, performance governor, no SMT sibling), then the BIOS: \
                       disable C-states deeper than C1, turbo and SMI sources (see docs/DEPLOY.md); \
                       a VM's hypervisor steals the vCPU and cannot reach these figures"
            .to_string();
        if let Err(reason) = &m.fifo {
            fix = format!("{reason}; then {fix}");
        }
        Check::not_ok(NAME, verdict, measured, expected, fix)
    };
    out.histogram = Some(m.bins.clone());
    out
}

/// The check when the probe was not run: ok, with the reason (`--no-latency`, a live controller).
pub fn skipped(reason: &str) -> Check {
    Check::ok(
        NAME,
        format!("not measured: {reason}"),
        "max wake-up latency <= a tenth of the control period",
    )
}

/// The check when the probe could not run.
pub fn failed(error: &LatencyError) -> Check {
    let verdict = match error {
        LatencyError::Duration { .. } | LatencyError::Period { .. } => Verdict::Degraded,
        _ => Verdict::Unfit,
    };
    Check::not_ok(
        NAME,
        verdict,
        format!("the probe could not run: {error}"),
        "a thread pinned to the controller's core wakes within a tenth of the control period",
        "fix the cause above (an offline core, a cpuset that excludes it) and run `deltactl doctor` \
         again",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measurement(max_ns: u64, fifo: bool) -> LatencyMeasurement {
        LatencyMeasurement {
            core: 1,
            period_ns: 500_000,
            fifo: if fifo {
                Ok(80)
            } else {
                Err("not permitted".into())
            },
            wakes: 10_000,
            overruns: 0,
            summary: Summary {
                count: 10_000,
                min: 1_000,
                p50: 2_000,
                p90: 3_000,
                p99: 4_000,
                p999: 5_000,
                max: max_ns,
                mean: 2_100,
            },
            bins: bin([1_000, 2_000, max_ns]),
        }
    }

    #[test]
    fn verdict_follows_the_period() {
        // Ts = 500 µs: ok up to 50 µs, degraded up to 250 µs, unfit beyond.
        assert_eq!(check(&measurement(50_000, true)).verdict, Verdict::Ok);
        assert_eq!(check(&measurement(50_001, true)).verdict, Verdict::Degraded);
        assert_eq!(
            check(&measurement(250_000, true)).verdict,
            Verdict::Degraded
        );
        assert_eq!(check(&measurement(250_001, true)).verdict, Verdict::Unfit);
        // Without SCHED_FIFO, never ok.
        let c = check(&measurement(10_000, false));
        assert_eq!(c.verdict, Verdict::Degraded);
        assert!(c.measured.contains("SCHED_OTHER"), "{}", c.measured);
        assert!(c.fix.unwrap().starts_with("not permitted"));
        assert_eq!(check(&measurement(300_000, false)).verdict, Verdict::Unfit);
        let ok = check(&measurement(20_000, true));
        assert!(ok.fix.is_none());
        assert_eq!(
            ok.histogram.unwrap().iter().map(|b| b.count).sum::<u64>(),
            3
        );
    }

    #[test]
    fn bins_cover_everything() {
        let b = bin([0, 4_999, 5_000, 9_999_999, 10_000_000, u64::MAX]);
        assert_eq!(b.len(), BIN_EDGES_US.len() + 1);
        assert_eq!(b[0].count, 2); // < 5 µs
        assert_eq!(b[1].count, 1); // 5..10 µs
        assert_eq!(b[10].count, 1); // 5..10 ms
        assert_eq!(
            b[11],
            LatencyBin {
                lo_us: 10_000,
                hi_us: None,
                count: 2
            }
        );
        for w in b.windows(2) {
            assert_eq!(w[0].hi_us, Some(w[1].lo_us));
        }
    }

    #[test]
    fn options_are_range_checked() {
        let ok = LatencyOptions {
            core: 0,
            fifo_priority: 80,
            period: Duration::from_micros(500),
            duration: Duration::from_secs(5),
        };
        ok.validate().unwrap();
        let e = LatencyOptions {
            duration: Duration::from_secs(61),
            ..ok
        }
        .validate()
        .unwrap_err();
        assert!(
            e.to_string().contains("61 s") && e.to_string().contains("60"),
            "{e}"
        );
        let e = LatencyOptions {
            period: Duration::from_secs(1),
            ..ok
        }
        .validate()
        .unwrap_err();
        assert!(matches!(e, LatencyError::Period { .. }));
        // An invalid option is reported, not measured.
        assert!(matches!(
            measure(&LatencyOptions {
                duration: Duration::ZERO,
                ..ok
            }),
            Err(LatencyError::Duration { .. })
        ));
        assert_eq!(failed(&e).verdict, Verdict::Degraded);
        assert_eq!(skipped("--no-latency").verdict, Verdict::Ok);
    }
}
