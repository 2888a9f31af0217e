//! The machine's floor: cyclictest-like threads, one per measured core, each pinned, SCHED_FIFO
//! (best effort), waking at absolute deadlines with the same [`PeriodicTimer`] the I/O process
//! uses, at the cell's rate. Nothing else of the bench runs meanwhile; the threads start together.

use anyhow::{Context, Result};
use delta_rt_support::{Outcome, PeriodicTimer, RealtimeConfig, RealtimeReport, Requirement};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Barrier};
use std::time::Duration;

use crate::stats::{Latency, Recorder};

/// What the real-time setup of a measuring thread achieved, as text for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RtStatus {
    pub core: usize,
    pub fifo_priority: i32,
    /// "yes", or "no: <reason>".
    pub pinned: String,
    pub sched_fifo: String,
    pub memory_locked: String,
}

impl RtStatus {
    pub fn from_report(core: usize, fifo_priority: i32, r: &RealtimeReport) -> Self {
        fn text<E: std::fmt::Display>(o: &Outcome<E>) -> String {
            match o {
                Outcome::Applied => "yes".into(),
                Outcome::Skipped => "not asked".into(),
                Outcome::Degraded(e) => format!("no: {e}"),
            }
        }
        Self {
            core,
            fifo_priority,
            pinned: text(&r.affinity),
            sched_fifo: text(&r.fifo),
            memory_locked: text(&r.memory),
        }
    }
}

/// The floor of one core in one measurement phase.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloorCore {
    pub rt: RtStatus,
    /// Deadlines of the run (duration × rate).
    pub deadlines: u64,
    /// Wake-ups (deadlines minus the skipped ones).
    pub wakes: u64,
    /// Deadlines that had passed already on waking, skipped.
    pub overruns: u64,
    pub wake_latency_us: Latency,
}

/// One thread to run: core and priority.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FloorThread {
    pub core: usize,
    pub fifo_priority: i32,
}

/// Runs one timer thread per entry of `threads`, all at once, for `duration` at `rate_hz`;
/// returns their results (in the order given) and the recorders (for merging phases).
pub fn measure(
    threads: &[FloorThread],
    rate_hz: f64,
    duration: Duration,
) -> Result<Vec<(FloorCore, Recorder)>> {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let deadlines = (duration.as_secs_f64() * rate_hz).round() as u64;
    let start = Arc::new(Barrier::new(threads.len()));
    let handles: Vec<_> = threads
        .iter()
        .map(|&t| {
            let start = Arc::clone(&start);
            std::thread::Builder::new()
                .name(format!("floor-cpu{}", t.core))
                .spawn(move || run_thread(t, period, deadlines, &start))
                .context("spawning a floor thread")
        })
        .collect::<Result<_>>()?;
    handles
        .into_iter()
        .map(|h| {
            h.join()
                .map_err(|_| anyhow::anyhow!("a floor thread panicked"))?
        })
        .collect()
}

fn run_thread(
    t: FloorThread,
    period: Duration,
    deadlines: u64,
    start: &Barrier,
) -> Result<(FloorCore, Recorder)> {
    let rt = RealtimeConfig {
        core: Some(t.core),
        fifo_priority: Some(t.fifo_priority),
        reset_on_fork: true,
        // Memory is locked process-wide by the caller, once.
        lock_memory: false,
        prefault_stack_bytes: 64 * 1024,
        requirement: Requirement::BestEffort,
    }
    .apply()
    .with_context(|| format!("real-time setup of the floor thread on core {}", t.core))?;
    let mut status = RtStatus::from_report(t.core, t.fifo_priority, &rt);
    status.memory_locked = "process-wide, see the run".into();
    let mut rec = Recorder::new();
    start.wait();
    let mut timer = PeriodicTimer::new(period, None).context("floor timer")?;
    let mut done = 0;
    let mut wakes = 0;
    while done < deadlines {
        let w = timer.wait();
        rec.record(w.latency_ns);
        wakes += 1;
        done = w.cycle + 1 + w.missed;
    }
    Ok((
        FloorCore {
            rt: status,
            deadlines,
            wakes,
            overruns: timer.overruns(),
            wake_latency_us: rec.latency(),
        },
        rec,
    ))
}
