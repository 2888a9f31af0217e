//! Per-channel accounting: what arrived, which cycles are missing, and which of those the logger
//! may have lost.
//!
//! iceoryx2 tells a subscriber nothing when its buffer overflows (safe overflow drops the oldest
//! sample inside the publisher's `send()`), and a producer may legitimately skip cycles (a timer
//! overrun in the I/O process, a controller that took only the newest of two states). A hole in
//! the cycle sequence alone therefore does not say whether a sample was lost. What does: an
//! overflow can only happen while the buffer is full, and the logger drains each subscriber until
//! it is empty. If one drain takes fewer samples than the buffer holds, the buffer was never full
//! since the previous drain emptied it (it only grows between drains, and everything in it at any
//! moment is taken by the drain), so nothing was dropped and every hole found in that drain is the
//! producer's. A drain that takes a full buffer or more may have followed an overflow: its holes
//! are counted as `gaps`, cycles possibly lost. Zero gaps is therefore a proof that everything
//! published while the logger was subscribed was logged, not an estimate.

use serde::{Deserialize, Serialize};

/// Producer epochs tracked per channel at once (a planner hand-over interleaves two).
const MAX_TRACKED_EPOCHS: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Track {
    epoch: u64,
    /// The cycle after the newest one seen.
    next: u64,
    /// Drain counter value when last used (least recently used is evicted).
    used: u64,
}

/// The accounting of one channel.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ChannelAccount {
    /// Samples received.
    pub received: u64,
    /// Of those, samples that failed `validate()` (logged all the same).
    pub invalid: u64,
    /// First cycle received.
    pub first_cycle: Option<u64>,
    /// Newest cycle received, in the newest sample's producer epoch.
    pub last_cycle: Option<u64>,
    /// Cycles missing between received ones of one producer epoch, whatever the cause.
    pub missing_cycles: u64,
    /// Of those, cycles possibly lost by the logger (missing across a saturated drain).
    pub gaps: u64,
    /// Drains that took at least a full buffer.
    pub saturated_drains: u64,
    /// Samples that covered only cycles already seen (a re-announcement, a status repeated while
    /// stopped).
    pub repeats: u64,
    /// Producer epochs seen (a new one per producer start).
    pub epochs: u64,
    /// Most samples taken in one drain.
    pub max_drain: u64,
    /// Samples dropped because the writer's queue was full (a disk or compression stall of
    /// seconds); their cycles are in `gaps` too.
    pub writer_drops: u64,
    #[serde(skip)]
    tracks: Vec<Track>,
    #[serde(skip)]
    drain_received: u64,
    #[serde(skip)]
    drain_holes: u64,
    #[serde(skip)]
    drains: u64,
}

impl ChannelAccount {
    /// One received sample from producer `epoch` covering cycles `first..end` (`end > first`:
    /// one cycle for per-cycle samples, `count` for setpoint chunks).
    pub fn record(&mut self, epoch: u64, first: u64, end: u64, valid: bool) {
        self.record_as(epoch, first, end, valid, true);
    }

    /// One received sample of a sporadic service (`Channel::sporadic`: a detection, a camera's
    /// report) from producer `epoch` at `cycle`. Its cycles are not a sequence: a hole between two
    /// is no loss and a cycle seen again (two items in one image) no repeat, so neither is
    /// counted; only saturated drains say that samples may have been lost.
    pub fn record_sporadic(&mut self, epoch: u64, cycle: u64, valid: bool) {
        self.record_as(epoch, cycle, cycle.saturating_add(1), valid, false);
    }

    fn record_as(&mut self, epoch: u64, first: u64, end: u64, valid: bool, sequence: bool) {
        let end = end.max(first.saturating_add(1));
        self.received += 1;
        self.drain_received += 1;
        if !valid {
            self.invalid += 1;
        }
        if self.first_cycle.is_none() {
            self.first_cycle = Some(first);
        }
        let drains = self.drains;
        let track = match self.tracks.iter_mut().find(|t| t.epoch == epoch) {
            Some(t) => t,
            None => {
                self.epochs += 1;
                if self.tracks.len() == MAX_TRACKED_EPOCHS
                    && let Some(oldest) =
                        (0..self.tracks.len()).min_by_key(|&i| self.tracks[i].used)
                {
                    self.tracks.swap_remove(oldest);
                }
                self.tracks.push(Track {
                    epoch,
                    next: first,
                    used: drains,
                });
                self.tracks.last_mut().expect("just pushed")
            }
        };
        track.used = drains;
        if sequence {
            if first > track.next {
                self.drain_holes += first - track.next;
            } else if end <= track.next {
                self.repeats += 1;
            }
        }
        track.next = track.next.max(end);
        self.last_cycle = Some(track.next - 1);
    }

    /// Ends one drain of the subscriber, whose buffer holds `capacity` samples per publisher.
    /// A received sample covering `cycles` cycles could not be queued for writing: lost.
    pub fn lost_to_backlog(&mut self, cycles: u64) {
        self.writer_drops += 1;
        self.gaps += cycles;
    }

    pub fn finish_drain(&mut self, capacity: usize) {
        if self.drain_received >= capacity as u64 {
            self.saturated_drains += 1;
            self.gaps += self.drain_holes;
        }
        self.missing_cycles += self.drain_holes;
        self.max_drain = self.max_drain.max(self.drain_received);
        self.drain_received = 0;
        self.drain_holes = 0;
        self.drains += 1;
    }

    /// The status form of this account.
    pub fn status(&self) -> delta_protocol::LoggerChannelStatus {
        delta_protocol::LoggerChannelStatus {
            received: self.received,
            last_cycle: self.last_cycle.unwrap_or(u64::MAX),
            missing_cycles: self.missing_cycles,
            gaps: self.gaps,
            saturated_drains: self.saturated_drains,
        }
    }
}

/// The newest cycle through which every per-cycle channel has been received: the minimum of their
/// newest cycles (`None` until each has received something).
pub fn drained_cycle<'a>(per_cycle: impl IntoIterator<Item = &'a ChannelAccount>) -> Option<u64> {
    let mut min: Option<u64> = None;
    for a in per_cycle {
        let last = a.last_cycle?;
        min = Some(min.map_or(last, |m: u64| m.min(last)));
    }
    min
}

/// The accounting of one service of one cell as a remote logger receives it over Zenoh.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RemoteAccount {
    pub received: u64,
    /// Samples the bridge sent that never arrived (gaps in its sequence numbers).
    pub lost: u64,
    /// Samples whose cycle is before the previous one's (same producer epoch).
    pub out_of_order: u64,
    /// Samples of the previous one's cycle again (a status repeated while the cell waits).
    pub repeats: u64,
    pub first_cycle: Option<u64>,
    pub last_cycle: Option<u64>,
    #[serde(skip)]
    next_seq: Option<u64>,
    #[serde(skip)]
    epoch: String,
}

impl RemoteAccount {
    /// One sample: its bridge sequence number (`None`: the bridge gave none), its producer
    /// epoch and its cycle.
    pub fn record(&mut self, seq: Option<u64>, epoch: &str, cycle: u64) {
        self.received += 1;
        if let Some(seq) = seq {
            if let Some(next) = self.next_seq
                && seq > next
            {
                self.lost += seq - next;
            }
            self.next_seq = Some(seq + 1);
        }
        if self.epoch == epoch
            && let Some(last) = self.last_cycle
        {
            match cycle.cmp(&last) {
                std::cmp::Ordering::Less => self.out_of_order += 1,
                std::cmp::Ordering::Equal => self.repeats += 1,
                std::cmp::Ordering::Greater => {}
            }
        }
        self.epoch = epoch.to_string();
        self.first_cycle.get_or_insert(cycle);
        self.last_cycle = Some(cycle);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drain(a: &mut ChannelAccount, epoch: u64, cycles: &[u64], capacity: usize) {
        for &k in cycles {
            a.record(epoch, k, k + 1, true);
        }
        a.finish_drain(capacity);
    }

    #[test]
    fn contiguous_cycles_have_no_holes() {
        let mut a = ChannelAccount::default();
        drain(&mut a, 1, &[0, 1, 2], 8);
        drain(&mut a, 1, &[3, 4], 8);
        assert_eq!((a.received, a.missing_cycles, a.gaps), (5, 0, 0));
        assert_eq!((a.first_cycle, a.last_cycle), (Some(0), Some(4)));
        assert_eq!(a.max_drain, 3);
    }

    #[test]
    fn holes_in_an_unsaturated_drain_are_the_producers() {
        let mut a = ChannelAccount::default();
        drain(&mut a, 1, &[0, 1], 8);
        // Cycles 2..5 never published (timer overrun): the drain took 3 < 8.
        drain(&mut a, 1, &[5, 6, 7], 8);
        assert_eq!((a.missing_cycles, a.gaps, a.saturated_drains), (3, 0, 0));
    }

    #[test]
    fn holes_in_a_saturated_drain_are_possible_losses() {
        let mut a = ChannelAccount::default();
        drain(&mut a, 1, &[0, 1], 4);
        // The buffer of 4 overflowed: 2..6 dropped, the newest four kept.
        drain(&mut a, 1, &[6, 7, 8, 9], 4);
        assert_eq!((a.missing_cycles, a.gaps, a.saturated_drains), (4, 4, 1));
        // A full drain without holes loses nothing.
        drain(&mut a, 1, &[10, 11, 12, 13], 4);
        assert_eq!((a.gaps, a.saturated_drains), (4, 2));
    }

    #[test]
    fn repeats_and_epochs() {
        let mut a = ChannelAccount::default();
        drain(&mut a, 1, &[0, 0, 0, 1], 8);
        assert_eq!((a.repeats, a.missing_cycles), (2, 0));
        // A new producer restarts at cycle 0: no hole, no repeat.
        drain(&mut a, 2, &[0, 1], 8);
        assert_eq!((a.epochs, a.repeats, a.missing_cycles), (2, 2, 0));
        assert_eq!(a.last_cycle, Some(1));
        // Interleaved producers keep their own sequences.
        drain(&mut a, 1, &[2], 8);
        drain(&mut a, 2, &[2], 8);
        assert_eq!((a.missing_cycles, a.repeats), (0, 2));
    }

    #[test]
    fn sporadic_samples_leave_no_holes_and_no_repeats() {
        let mut a = ChannelAccount::default();
        // Two items in the image of cycle 40, one at 900, one latched before the newest.
        for k in [40, 40, 900, 850] {
            a.record_sporadic(3, k, true);
        }
        a.finish_drain(8);
        assert_eq!(
            (a.received, a.missing_cycles, a.gaps, a.repeats),
            (4, 0, 0, 0)
        );
        assert_eq!((a.first_cycle, a.last_cycle), (Some(40), Some(900)));
        // A full buffer still says that samples may have been lost.
        for k in 901..909 {
            a.record_sporadic(3, k * 10, true);
        }
        a.finish_drain(8);
        assert_eq!((a.gaps, a.saturated_drains), (0, 1));
    }

    #[test]
    fn chunks_cover_ranges() {
        let mut a = ChannelAccount::default();
        a.record(7, 0, 32, true);
        a.record(7, 32, 64, true);
        a.record(7, 96, 128, false);
        a.finish_drain(64);
        assert_eq!((a.missing_cycles, a.gaps, a.invalid), (32, 0, 1));
        assert_eq!(a.last_cycle, Some(127));
    }

    #[test]
    fn drained_cycle_is_the_slowest_channel() {
        let mut s = ChannelAccount::default();
        let mut t = ChannelAccount::default();
        assert_eq!(drained_cycle([&s, &t]), None);
        drain(&mut s, 1, &[0, 1, 2], 8);
        assert_eq!(drained_cycle([&s, &t]), None, "torque not yet");
        drain(&mut t, 2, &[0, 1], 8);
        assert_eq!(drained_cycle([&s, &t]), Some(1));
    }

    #[test]
    fn samples_lost_to_a_full_writer_queue_are_gaps() {
        let mut a = ChannelAccount::default();
        a.record(7, 10, 11, true);
        a.lost_to_backlog(1);
        a.record(7, 11, 43, true);
        a.lost_to_backlog(32);
        assert_eq!(a.writer_drops, 2);
        assert_eq!(
            a.gaps, 33,
            "every cycle of a dropped sample counts as a gap"
        );
    }
}
