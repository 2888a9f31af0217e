//! Real-time support for the delta-rt processes: put a thread on a core, give it SCHED_FIFO,
//! lock its memory, wake it at absolute deadlines, and measure how late it ran.
//!
//! - [`affinity`]: pin the calling thread to one core.
//! - [`sched`]: SCHED_FIFO at a priority, with SCHED_RESET_ON_FORK so a spawned child does not
//!   inherit it; "not permitted" is an error of its own, so a caller can warn and continue.
//! - [`memory`]: `mlockall(MCL_CURRENT | MCL_FUTURE)` and stack prefaulting.
//! - [`setup`]: the three above in order, under a [`Requirement`] that decides whether a missing
//!   permission is fatal or a warning.
//! - [`timer`]: a periodic timer on CLOCK_MONOTONIC with absolute deadlines
//!   (`clock_nanosleep(TIMER_ABSTIME)`) and an optional spin tail; reports wake latency and counts
//!   overruns.
//! - [`histogram`]: fixed-memory log-linear histograms (p50/p99/max) for wake latency, compute
//!   time and slack.
//! - [`log`]: the processes' log to stderr, filtered by `DELTA_LOG`.
//! - [`warn_if_debug_build`]: timing figures from a debug build mean nothing; say so loudly.
//!
//! Everything here is thread-level: call it on the thread that runs the loop.

pub mod affinity;
pub mod clock;
pub mod histogram;
pub mod log;
pub mod memory;
pub mod sched;
pub mod setup;
pub mod shutdown;
pub mod timer;

pub use affinity::{AffinityError, pin_current_thread};
pub use clock::monotonic_ns;
pub use histogram::{
    CycleStats, CycleSummary, Histogram, HistogramRecord, HistogramRecordError, Summary,
};
pub use memory::{MemLockError, lock_all, prefault_stack, unlock_all};
pub use sched::{SchedError, Scheduling, current_scheduling, set_fifo};
pub use setup::{Outcome, RealtimeConfig, RealtimeError, RealtimeReport, Requirement};
pub use timer::{PeriodicTimer, TimerError, Wake, sleep_until};

/// Logs a loud warning when this is a debug build (`debug_assertions` on), and returns whether
/// it did. Timing from an unoptimised build is several times slower and its latency figures are
/// meaningless. `cfg!(debug_assertions)` is evaluated in this crate; cargo builds every crate of
/// a workspace with the same profile unless a `[profile.*.package]` override says otherwise.
pub fn warn_if_debug_build(process: &str) -> bool {
    let debug = cfg!(debug_assertions);
    if debug {
        tracing::warn!(
            process,
            "THIS IS A DEBUG BUILD: real-time timing, deadline misses and latency histograms are \
             meaningless; build with `cargo build --release` for any real run"
        );
    }
    debug
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};
    use tracing::field::{Field, Visit};
    use tracing::span::{Attributes, Id, Record};
    use tracing::{Event, Level, Metadata};

    /// Every event logged while it is the default subscriber: its level and `process` field.
    #[derive(Clone, Default)]
    struct Events(Arc<Mutex<Vec<(Level, String)>>>);

    struct ProcessField(String);

    impl Visit for ProcessField {
        fn record_str(&mut self, field: &Field, value: &str) {
            if field.name() == "process" {
                self.0 = value.to_string();
            }
        }

        fn record_debug(&mut self, _: &Field, _: &dyn std::fmt::Debug) {}
    }

    impl tracing::Subscriber for Events {
        fn enabled(&self, _: &Metadata<'_>) -> bool {
            true
        }

        fn new_span(&self, _: &Attributes<'_>) -> Id {
            Id::from_u64(1)
        }

        fn record(&self, _: &Id, _: &Record<'_>) {}

        fn record_follows_from(&self, _: &Id, _: &Id) {}

        fn event(&self, event: &Event<'_>) {
            let mut process = ProcessField(String::new());
            event.record(&mut process);
            self.0
                .lock()
                .unwrap()
                .push((*event.metadata().level(), process.0));
        }

        fn enter(&self, _: &Id) {}

        fn exit(&self, _: &Id) {}
    }

    #[test]
    fn a_debug_build_warns_naming_the_process_and_a_release_build_logs_nothing() {
        let events = Events::default();
        let warned = tracing::subscriber::with_default(events.clone(), || {
            super::warn_if_debug_build("delta-test")
        });
        let logged = events.0.lock().unwrap().clone();
        if cfg!(debug_assertions) {
            assert!(warned);
            assert_eq!(logged, [(Level::WARN, "delta-test".to_string())]);
        } else {
            assert!(!warned);
            assert!(logged.is_empty(), "{logged:?}");
        }
    }
}
