//! The machine's floor: cyclictest-like threads, one per measured core, each pinned, SCHED_FIFO
//! (best effort), waking at absolute deadlines in the doctor's wake-up latency loop
//! ([`delta_doctor::latency::wake_up_loop`], the same `PeriodicTimer` the I/O process uses), at
//! the cell's rate. Nothing else of the bench runs meanwhile; the threads start together.

use anyhow::{Context, Result};
use delta_doctor::latency::wake_up_loop;
use delta_rt_support::{Outcome, RealtimeConfig, RealtimeReport, Requirement};
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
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

/// Pins the calling thread and gives it SCHED_FIFO, best effort; says what it got. A floor
/// thread's memory is locked process-wide by the caller, once.
fn setup_thread(t: FloorThread, what: &str) -> Result<RtStatus> {
    let mut status = pin_thread(t, what)?;
    status.memory_locked = "process-wide, see the run".into();
    Ok(status)
}

/// Pins the calling thread and gives it SCHED_FIFO, best effort, without locking memory; says
/// what it got. `what` names the thread in the error.
pub(crate) fn pin_thread(t: FloorThread, what: &str) -> Result<RtStatus> {
    let rt = RealtimeConfig {
        core: Some(t.core),
        fifo_priority: Some(t.fifo_priority),
        reset_on_fork: true,
        lock_memory: false,
        prefault_stack_bytes: 64 * 1024,
        requirement: Requirement::BestEffort,
    }
    .apply()
    .with_context(|| format!("real-time setup of the {what} thread on core {}", t.core))?;
    Ok(RtStatus::from_report(t.core, t.fifo_priority, &rt))
}

fn run_thread(
    t: FloorThread,
    period: Duration,
    deadlines: u64,
    start: &Barrier,
) -> Result<(FloorCore, Recorder)> {
    let status = setup_thread(t, "floor")?;
    let mut rec = Recorder::new();
    start.wait();
    let mut wakes = 0;
    // The deadlines woken for or skipped so far reach `deadlines`.
    let timed = wake_up_loop(period, |w, _| {
        rec.record(w.latency_ns);
        wakes += 1;
        if w.cycle + 1 + w.missed >= deadlines {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .context("floor timer")?;
    Ok((
        FloorCore {
            rt: status,
            deadlines,
            wakes,
            overruns: timed.overruns,
            wake_latency_us: rec.latency(),
        },
        rec,
    ))
}

/// One probe thread's record: every wake-up as (CLOCK_MONOTONIC at waking, latency) [ns], so a
/// caller can keep only the wake-ups inside a span it learns afterwards (a cell's steady state).
#[derive(Debug, Clone)]
pub struct ProbeTrace {
    pub rt: RtStatus,
    pub wakes: Vec<(u64, u64)>,
    /// Wake times of the wake-ups after which deadlines were skipped, and how many.
    pub overruns: Vec<(u64, u64)>,
    /// Wake-ups not recorded because the trace was full.
    pub dropped: u64,
}

impl ProbeTrace {
    /// The wake-ups with `from_ns <= woke < until_ns`: their histogram, count and skipped
    /// deadlines.
    pub fn window(&self, from_ns: u64, until_ns: u64) -> (Recorder, u64) {
        let mut rec = Recorder::new();
        for &(woke, latency) in &self.wakes {
            if (from_ns..until_ns).contains(&woke) {
                rec.record(latency);
            }
        }
        let skipped = self
            .overruns
            .iter()
            .filter(|(woke, _)| (from_ns..until_ns).contains(woke))
            .map(|(_, n)| n)
            .sum();
        (rec, skipped)
    }
}

/// Runs one timer thread per entry of `threads` with `period` until `stop` is set, recording
/// every wake-up (at most `capacity` each, allocated before the first).
pub fn probe(
    threads: &[FloorThread],
    period: Duration,
    capacity: usize,
    stop: &Arc<std::sync::atomic::AtomicBool>,
) -> Result<Vec<std::thread::JoinHandle<Result<ProbeTrace>>>> {
    let start = Arc::new(Barrier::new(threads.len()));
    threads
        .iter()
        .map(|&t| {
            let start = Arc::clone(&start);
            let stop = Arc::clone(stop);
            std::thread::Builder::new()
                .name(format!("probe-cpu{}", t.core))
                .spawn(move || run_probe(t, period, capacity, &start, &stop))
                .context("spawning a probe thread")
        })
        .collect()
}

fn run_probe(
    t: FloorThread,
    period: Duration,
    capacity: usize,
    start: &Barrier,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<ProbeTrace> {
    let status = setup_thread(t, "probe")?;
    let mut trace = ProbeTrace {
        rt: status,
        wakes: Vec::with_capacity(capacity),
        overruns: Vec::with_capacity(capacity / 16),
        dropped: 0,
    };
    start.wait();
    wake_up_loop(period, |w, _| {
        if trace.wakes.len() < trace.wakes.capacity() {
            trace.wakes.push((w.woke_ns, w.latency_ns));
        } else {
            trace.dropped += 1;
        }
        if w.missed > 0 && trace.overruns.len() < trace.overruns.capacity() {
            trace.overruns.push((w.woke_ns, w.missed));
        }
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .context("probe timer")?;
    Ok(trace)
}
