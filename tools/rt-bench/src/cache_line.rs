//! One cache line bounced between the I/O core and the controller's core: the floor beneath
//! every hop of a cell. Two threads of this process, each pinned to its core, take turns writing
//! a counter on a line of its own; each turn moves the line from one core's cache to the other's.
//! A publish and the receive that takes it move several such lines (the connection's queue
//! slot, the sample, the queue that returns it), so a hop costs a few of these transfers at
//! least, whatever the transport does on top.
//!
//! Both threads busy-poll for the measurement's tens of milliseconds, like the ping-pong, and
//! every wait is bounded by the time budget: a peer that does not answer ends the run with an
//! error. Each round trip is timed with two clock reads, included in the figure.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::floor::{self, FloorThread, RtStatus};
use crate::stats::{Latency, Recorder};

/// Turns between two looks at the clock while a thread waits for its peer.
const SPINS_PER_CLOCK_READ: u32 = 1024;

/// Round trips of one cache line between two cores, as the report shows them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CacheLine {
    /// The measuring thread (the I/O core).
    pub initiator: RtStatus,
    /// The answering thread (the controller's core).
    pub responder: RtStatus,
    pub round_trips: u64,
    pub warm_up: u64,
    /// Writer to writer and back: two transfers of the line.
    pub round_trip_us: Latency,
}

impl CacheLine {
    /// One transfer: half the round trip's median.
    pub fn one_transfer_p50_us(&self) -> f64 {
        self.round_trip_us.p50 / 2.0
    }
}

/// The counter, alone on its line (and the line after it, which the adjacent-line prefetcher
/// would otherwise pull along).
#[repr(align(128))]
struct Line(AtomicU64);

/// `round_trips` round trips after `warm_up`, the initiator and the responder each on its core
/// at its priority (SCHED_FIFO, best effort), within `budget`.
pub fn measure(
    initiator: FloorThread,
    responder: FloorThread,
    round_trips: u64,
    warm_up: u64,
    budget: Duration,
) -> Result<CacheLine> {
    if initiator.core == responder.core {
        bail!(
            "the cache-line round trip needs two cores; the I/O and the controller share core {}",
            initiator.core
        );
    }
    let line = Arc::new(Line(AtomicU64::new(0)));
    let gave_up = Arc::new(AtomicBool::new(false));
    let deadline = Instant::now() + budget;
    let total = warm_up + round_trips;
    let answering = {
        let (line, gave_up) = (Arc::clone(&line), Arc::clone(&gave_up));
        std::thread::Builder::new()
            .name(format!("line-cpu{}", responder.core))
            .spawn(move || -> Result<RtStatus> {
                let rt = setup(responder, &gave_up)?;
                // The initiator writes odd values, the responder answers with the next even one.
                for turn in 0..total {
                    let odd = 2 * turn + 1;
                    if !wait_for(&line.0, odd, deadline, &gave_up) {
                        bail!("no turn {turn} from the initiator within the time budget");
                    }
                    line.0.store(odd + 1, Ordering::Release);
                }
                Ok(rt)
            })
            .context("spawning the responder thread")?
    };
    let initiating = {
        let (line, peer_gave_up) = (Arc::clone(&line), Arc::clone(&gave_up));
        let spawned = std::thread::Builder::new()
            .name(format!("line-cpu{}", initiator.core))
            .spawn(move || -> Result<(RtStatus, Recorder)> {
                let rt = setup(initiator, &peer_gave_up)?;
                let mut rec = Recorder::new();
                for turn in 0..total {
                    let odd = 2 * turn + 1;
                    let sent = Instant::now();
                    line.0.store(odd, Ordering::Release);
                    if !wait_for(&line.0, odd + 1, deadline, &peer_gave_up) {
                        bail!("no answer to turn {turn} from the responder within the time budget");
                    }
                    if turn >= warm_up {
                        rec.record(sent.elapsed().as_nanos() as u64);
                    }
                }
                Ok((rt, rec))
            });
        match spawned {
            Ok(handle) => handle,
            Err(e) => {
                // The responder would otherwise poll until the budget ends.
                gave_up.store(true, Ordering::Relaxed);
                let _ = answering.join();
                return Err(e).context("spawning the initiator thread");
            }
        }
    };
    let initiated = initiating.join();
    let answered = answering.join();
    let (initiator_rt, rec) = initiated
        .map_err(|_| anyhow::anyhow!("the initiator thread panicked"))?
        .context("cache-line initiator")?;
    let responder_rt = answered
        .map_err(|_| anyhow::anyhow!("the responder thread panicked"))?
        .context("cache-line responder")?;
    Ok(CacheLine {
        initiator: initiator_rt,
        responder: responder_rt,
        round_trips,
        warm_up,
        round_trip_us: rec.latency(),
    })
}

/// The thread on its core, as the floor's threads are; on failure tells the peer, so that it
/// does not wait for this side.
fn setup(t: FloorThread, gave_up: &AtomicBool) -> Result<RtStatus> {
    floor::pin_thread(t, "cache-line").inspect_err(|_| gave_up.store(true, Ordering::Relaxed))
}

/// Spins until `line` holds `value` (true), or until `deadline` passes or the peer gave up
/// (false; this side then gives up too, so that the peer does not wait for it either).
fn wait_for(line: &AtomicU64, value: u64, deadline: Instant, gave_up: &AtomicBool) -> bool {
    loop {
        for _ in 0..SPINS_PER_CLOCK_READ {
            if line.load(Ordering::Acquire) == value {
                return true;
            }
            std::hint::spin_loop();
        }
        if gave_up.load(Ordering::Relaxed) || Instant::now() > deadline {
            gave_up.store(true, Ordering::Relaxed);
            return false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_ends_when_the_value_comes_at_the_deadline_or_when_the_peer_gave_up() {
        let (line, gave_up) = (AtomicU64::new(3), AtomicBool::new(false));
        let far = Instant::now() + Duration::from_secs(60);
        assert!(wait_for(&line, 3, far, &gave_up));
        let started = Instant::now();
        assert!(!wait_for(
            &line,
            4,
            started + Duration::from_millis(20),
            &gave_up
        ));
        assert!(started.elapsed() >= Duration::from_millis(20));
        assert!(gave_up.load(Ordering::Relaxed), "the peer is told");
        // The peer gave up: no wait for the deadline.
        let started = Instant::now();
        assert!(!wait_for(&line, 4, far, &gave_up));
        assert!(started.elapsed() < Duration::from_secs(30));
    }

    #[test]
    fn one_core_for_both_is_refused_with_the_core_named() {
        let t = FloorThread {
            core: 0,
            fifo_priority: 1,
        };
        let e = measure(t, t, 10, 0, Duration::from_secs(1)).unwrap_err();
        assert!(format!("{e}").contains("share core 0"), "{e}");
    }
}
