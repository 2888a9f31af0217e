//! Setpoints indexed by cycle, fed by planner chunks ahead of time.

use delta_protocol::{BeltRide, JointSetpoint, SetpointChunk};

/// Cycles the ring holds: the largest planner look-ahead (4096) plus a chunk, rounded up.
pub const RING_CAPACITY: usize = 8192;

/// The controller's verdict on one chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkVerdict {
    Accepted,
    /// Its first cycle is past the end of the buffered stream: a hole.
    Gap {
        expected: u64,
        first: u64,
    },
    /// Its cycles are already consumed.
    Late {
        first: u64,
        next_needed: u64,
    },
    /// It reaches further ahead than the ring holds.
    TooFarAhead {
        end: u64,
        limit: u64,
    },
}

/// A contiguous run of setpoints `[start, end)` in a fixed ring; `next_needed` is the first cycle
/// not yet consumed by the controller.
pub struct SetpointRing {
    points: Box<[JointSetpoint]>,
    /// How each point rides a conveyor, `rides[i]` with `points[i]`.
    rides: Box<[BeltRide]>,
    start: u64,
    end: u64,
    next_needed: u64,
}

impl Default for SetpointRing {
    fn default() -> Self {
        Self::new()
    }
}

impl SetpointRing {
    /// Allocates the ring once; nothing allocates afterwards.
    pub fn new() -> Self {
        Self {
            points: vec![JointSetpoint::ZERO; RING_CAPACITY].into_boxed_slice(),
            rides: vec![BeltRide::NONE; RING_CAPACITY].into_boxed_slice(),
            start: 0,
            end: 0,
            next_needed: 0,
        }
    }

    /// End (exclusive) of the buffered stream.
    pub fn end(&self) -> u64 {
        self.end
    }

    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }

    /// Adds a validated chunk. The first chunk may start anywhere; later ones must continue or
    /// overlap the stream (an overlap rewrites the cycles not yet consumed).
    pub fn insert(&mut self, chunk: &SetpointChunk) -> ChunkVerdict {
        let first = chunk.first_cycle;
        let end = chunk.end_cycle();
        if end <= self.next_needed && !self.is_empty() {
            return ChunkVerdict::Late {
                first,
                next_needed: self.next_needed,
            };
        }
        // Nothing may overwrite a cycle not yet consumed.
        let base = if self.is_empty() {
            first.max(self.next_needed)
        } else {
            self.next_needed
        };
        let limit = base + RING_CAPACITY as u64;
        if end > limit {
            return ChunkVerdict::TooFarAhead { end, limit };
        }
        if self.is_empty() {
            self.start = first.max(self.next_needed);
            self.end = self.start;
        } else if first > self.end {
            return ChunkVerdict::Gap {
                expected: self.end,
                first,
            };
        }
        for (i, (p, ride)) in chunk.valid_points().iter().zip(&chunk.rides).enumerate() {
            let k = first + i as u64;
            if k >= self.next_needed {
                let slot = (k % RING_CAPACITY as u64) as usize;
                self.points[slot] = *p;
                self.rides[slot] = *ride;
            }
        }
        self.end = self.end.max(end);
        ChunkVerdict::Accepted
    }

    /// Adds the first chunk of a stream that takes the buffered one over at the chunk's first
    /// cycle. What the retired stream had buffered beyond the chunk is dropped: the controller
    /// then waits for (lockstep) or runs out towards the new stream's next chunk, and never goes
    /// back from the new stream to the old one.
    pub fn take_over(&mut self, chunk: &SetpointChunk) -> ChunkVerdict {
        let verdict = self.insert(chunk);
        if verdict == ChunkVerdict::Accepted {
            // Accepted means first ≥ start, so the end stays at or after the start.
            self.end = chunk.end_cycle().max(self.start);
        }
        verdict
    }

    /// The setpoint of cycle `k`, if buffered.
    pub fn get(&self, k: u64) -> Option<&JointSetpoint> {
        (k >= self.start && k < self.end).then(|| &self.points[(k % RING_CAPACITY as u64) as usize])
    }

    /// How the setpoint of cycle `k` rides a conveyor ([`BeltRide::NONE`] if not buffered).
    pub fn ride(&self, k: u64) -> BeltRide {
        match k >= self.start && k < self.end {
            true => self.rides[(k % RING_CAPACITY as u64) as usize],
            false => BeltRide::NONE,
        }
    }

    /// Discards everything buffered from cycle `k` on (a refused stream).
    pub fn clear_from(&mut self, k: u64) {
        self.next_needed = self.next_needed.max(k);
        self.start = self.next_needed;
        self.end = self.next_needed;
    }

    /// Cycle `k` has been used; earlier ones may be overwritten.
    pub fn consumed_through(&mut self, k: u64) {
        self.next_needed = self.next_needed.max(k + 1);
        if self.start < self.next_needed.min(self.end) {
            self.start = self.next_needed.min(self.end);
        }
        if self.next_needed > self.end {
            // The stream ran out: a later chunk may start afresh.
            self.start = self.next_needed;
            self.end = self.next_needed;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{Epoch, Header};

    fn chunk(first: u64, count: u32) -> SetpointChunk {
        let mut c = SetpointChunk::empty(Header::new(0, 1, Epoch::from_raw(7).unwrap()), first);
        c.count = count;
        for i in 0..count as usize {
            c.points[i] = JointSetpoint::at_rest([(first + i as u64) as f64, 0.0, 0.0]);
        }
        c
    }

    #[test]
    fn contiguous_chunks_fill_and_drain() {
        let mut r = SetpointRing::new();
        assert_eq!(r.insert(&chunk(0, 32)), ChunkVerdict::Accepted);
        assert_eq!(r.insert(&chunk(32, 32)), ChunkVerdict::Accepted);
        assert_eq!(r.end(), 64);
        for k in 0..64 {
            assert_eq!(r.get(k).unwrap().q[0], k as f64);
            r.consumed_through(k);
        }
        assert!(r.get(64).is_none());
    }

    #[test]
    fn gaps_late_and_far_chunks_are_refused() {
        let mut r = SetpointRing::new();
        r.insert(&chunk(0, 32));
        assert_eq!(
            r.insert(&chunk(40, 8)),
            ChunkVerdict::Gap {
                expected: 32,
                first: 40
            }
        );
        for k in 0..20 {
            r.consumed_through(k);
        }
        assert!(matches!(r.insert(&chunk(0, 16)), ChunkVerdict::Late { .. }));
        let far = RING_CAPACITY as u64 + 100;
        assert!(matches!(
            r.insert(&chunk(far, 8)),
            ChunkVerdict::TooFarAhead { .. }
        ));
        // Overlap rewrites what is not yet consumed.
        let mut c = chunk(24, 16);
        c.points[0].q[0] = -1.0;
        assert_eq!(r.insert(&c), ChunkVerdict::Accepted);
        assert_eq!(r.get(24).unwrap().q[0], -1.0);
        assert_eq!(r.end(), 40);
        // Contiguous chunks are accepted up to one ring ahead of the controller, no further.
        let mut first = 40;
        let verdict = loop {
            let v = r.insert(&chunk(first, 32));
            if v != ChunkVerdict::Accepted {
                break v;
            }
            first += 32;
        };
        let want = 20 + RING_CAPACITY as u64;
        assert!(
            matches!(verdict, ChunkVerdict::TooFarAhead { limit, .. } if limit == want),
            "{verdict:?}"
        );
        assert!(r.end() <= want);
    }

    #[test]
    fn a_take_over_drops_what_the_retired_stream_buffered_beyond_it() {
        let mut ring = SetpointRing::new();
        for first in [0, 32, 64] {
            assert_eq!(ring.insert(&chunk(first, 32)), ChunkVerdict::Accepted);
        }
        ring.consumed_through(9);
        let mut successor = chunk(32, 32);
        successor.points[0].q[1] = 1.0;
        assert_eq!(ring.take_over(&successor), ChunkVerdict::Accepted);
        assert_eq!(ring.end(), 64);
        assert_eq!(ring.get(32).unwrap().q[1], 1.0);
        assert!(
            ring.get(64).is_none(),
            "the retired stream's cycles 64.. are gone"
        );
        // The new stream continues where its chunk ended.
        assert_eq!(ring.insert(&chunk(64, 32)), ChunkVerdict::Accepted);
        assert_eq!(ring.end(), 96);
        // A refused take-over leaves the ring as it was.
        assert!(matches!(
            ring.take_over(&chunk(200, 32)),
            ChunkVerdict::Gap { .. }
        ));
        assert_eq!(ring.end(), 96);
    }

    #[test]
    fn a_stream_that_ran_out_restarts_where_the_controller_is() {
        let mut r = SetpointRing::new();
        r.insert(&chunk(0, 8));
        for k in 0..20 {
            r.consumed_through(k);
        }
        assert!(r.get(20).is_none());
        assert_eq!(r.insert(&chunk(20, 8)), ChunkVerdict::Accepted);
        assert_eq!(r.get(20).unwrap().q[0], 20.0);
    }
}
