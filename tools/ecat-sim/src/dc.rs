//! The distributed-clock unit of an emulated ESC (ETG.1000.4 §6.8, the ESC datasheet's DC
//! chapter), as far as a MainDevice's DC initialisation and cyclic sync use it, and the drive's
//! check that process data comes within a window of SYNC0.
//!
//! - A local clock per ESC: its power-on count and a rate error in ppm against the segment's
//!   time (wall time, or a [`LockstepClock`] in tests), plus the corrections of the time
//!   control loop.
//! - A write to 0x0900 latches the receive times: 0x0900/0x0904 (ports 0 and 1, 32 bit),
//!   0x0918 (the processing unit, 64 bit), from the time the frame passed this ESC on its way
//!   out and on its way back.
//! - 0x0910 reads the system time (local + offset 0x0920); a write to it is compared with the
//!   ESC's own system time less the transmission delay 0x0928, and the difference (0x092C) is
//!   corrected at once: an ideal time control loop (a real one slews over some thousand frames;
//!   the static drift compensation is what gives it those frames).
//! - 0x0981 (activation), 0x0990 (start time of SYNC0) and 0x09A0 (SYNC0 cycle) start the SYNC0
//!   events on the grid `start + n·cycle` of the system time.
//!
//! The drive side ([`SyncSupervisor`]): outputs must reach the drive at least
//! [`SYNC_GUARD_CYCLE_FRACTION`] of a cycle before the SYNC0 that takes them. Each frame that
//! does not, and each SYNC0 that goes by without outputs while the drive is in operation enabled
//! (a disabled drive has no setpoint to miss), adds 3 to the sync error counter; each good frame
//! takes 1 off (ETG.1020's SM-event-missed counter). Past the limit (the drive's object
//! 0x10F1:02, which the MainDevice sets) the drive faults with [`ERROR_SYNC`]. A SYNC0 without
//! outputs counts when it fires, as on a drive, not when the next frame comes: a MainDevice that
//! is gone for good faults the drives within the limit's cycles.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// DC registers (ETG.1000.4 Table 60 and the ESC datasheet).
pub mod reg {
    pub const RECEIVE_TIME_PORT0: u16 = 0x0900;
    pub const RECEIVE_TIME_PORT1: u16 = 0x0904;
    pub const SYSTEM_TIME: u16 = 0x0910;
    pub const RECEIVE_TIME_UNIT: u16 = 0x0918;
    pub const SYSTEM_TIME_OFFSET: u16 = 0x0920;
    pub const TRANSMISSION_DELAY: u16 = 0x0928;
    pub const SYSTEM_TIME_DIFFERENCE: u16 = 0x092C;
    pub const CYCLIC_UNIT_CONTROL: u16 = 0x0980;
    pub const ACTIVATION: u16 = 0x0981;
    pub const SYNC0_START_TIME: u16 = 0x0990;
    pub const SYNC0_CYCLE: u16 = 0x09A0;
}

/// ESC features (0x0008): DC available, 64-bit DC, enhanced DC sync activation.
pub const FEATURES_DC: u16 = 0x0004 | 0x0008 | 0x0100;
/// 0x0981 bits: cyclic operation and SYNC0 enabled.
pub const ACTIVATE_CYCLIC: u8 = 0x01;
pub const ACTIVATE_SYNC0: u8 = 0x02;

/// CiA 402 error code of a sync error (0x8700, "sync controller").
pub const ERROR_SYNC: u16 = 0x8700;
/// Outputs must come this fraction of a cycle before the SYNC0 that takes them.
pub const SYNC_GUARD_CYCLE_FRACTION: f64 = 0.1;
/// What a sync error event adds to the counter, and a good frame takes off.
pub const SYNC_ERROR_STEP: u32 = 3;
/// The counter's limit as drives ship it (0x10F1:02): two errors in a row fault the drive, a
/// single one is forgiven after three good frames.
pub const SYNC_ERROR_LIMIT: u16 = 4;
/// Time for a frame to pass one ESC [ns] (its forwarding delay in the emulated line).
pub const HOP_NS: u64 = 500;

/// Rate error of the clock of the drive at bus position `i` [ppm] (distinct per drive, within
/// the ±100 ppm of an ESC's quartz).
pub fn default_ppm(i: usize) -> f64 {
    ((i * 37) % 80) as f64 - 40.0
}

/// Segment time under the test's control [ns]: in-process tests move it in lockstep with the
/// MainDevice's cycles, so that every DC time is deterministic.
#[derive(Debug, Clone, Default)]
pub struct LockstepClock(Arc<AtomicU64>);

impl LockstepClock {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn now_ns(&self) -> u64 {
        self.0.load(Ordering::Acquire)
    }

    pub fn set_ns(&self, t: u64) {
        self.0.store(t, Ordering::Release);
    }
}

/// One ESC's clock and SYNC0 unit.
#[derive(Debug, Clone)]
pub struct DcUnit {
    /// Local time at segment time 0 [ns].
    local_at_zero: u64,
    ppm: f64,
    /// Time control loop corrections [ns].
    adjust: i64,
    /// Knob: this drive's SYNC0 fires this much after the programmed grid [ns] (a drive with a
    /// wrong shift, or a segment whose frames are late to this drive).
    pub sync0_offset_ns: i64,
    pub supervisor: SyncSupervisor,
}

fn wrapping_add_signed(a: u64, b: i64) -> u64 {
    a.wrapping_add(b as u64)
}

impl DcUnit {
    pub fn new(local_at_zero: u64, ppm: f64) -> Self {
        Self {
            local_at_zero,
            ppm,
            adjust: 0,
            sync0_offset_ns: 0,
            supervisor: SyncSupervisor::new(),
        }
    }

    /// Local time at segment time `t_ns`.
    pub fn local(&self, t_ns: u64) -> u64 {
        let drift = (t_ns as f64 * self.ppm * 1e-6).round() as i64;
        wrapping_add_signed(
            self.local_at_zero.wrapping_add(t_ns),
            drift.wrapping_add(self.adjust),
        )
    }

    /// System time at segment time `t_ns`, with the offset register's value.
    pub fn system(&self, t_ns: u64, offset: u64) -> u64 {
        self.local(t_ns).wrapping_add(offset)
    }

    /// A system time written at `t_ns`: the time control loop takes out the difference to
    /// `written + delay`; returns 0x092C's value (bit 31: own time was smaller).
    pub fn compare(&mut self, t_ns: u64, offset: u64, delay: u32, written: u64) -> u32 {
        let own = self.system(t_ns, offset);
        let diff = own.wrapping_sub(written.wrapping_add(u64::from(delay))) as i64;
        self.adjust = self.adjust.wrapping_sub(diff);
        let magnitude = diff.unsigned_abs().min(0x7FFF_FFFF) as u32;
        if diff < 0 {
            magnitude | 0x8000_0000
        } else {
            magnitude
        }
    }
}

/// SYNC0 as programmed: start, cycle, active.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sync0 {
    pub start: u64,
    pub cycle: u64,
}

impl Sync0 {
    /// From the activation, start and cycle registers.
    pub fn from_registers(activation: u8, start: u64, cycle: u32) -> Option<Self> {
        let on = ACTIVATE_CYCLIC | ACTIVATE_SYNC0;
        (activation & on == on && cycle > 0).then_some(Sync0 {
            start,
            cycle: u64::from(cycle),
        })
    }

    /// Time since the first SYNC0 [ns] at system time `system`, for a drive whose SYNC0 is
    /// `offset` after the grid; `None` before it.
    pub fn since_start(self, system: u64, offset: i64) -> Option<u64> {
        let rel = i128::from(system) - i128::from(self.start) - i128::from(offset);
        u64::try_from(rel).ok()
    }
}

/// Where a process data frame fell relative to SYNC0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// Before the first SYNC0: not checked.
    BeforeStart,
    /// In time for SYNC0 number `event`, `phase` ns after the one before it.
    InWindow { event: u64, phase: u64 },
    /// In the guard before SYNC0 number `event`: too late for it.
    Late { event: u64, phase: u64 },
}

impl Arrival {
    /// A frame at system time `system`, for a drive whose SYNC0 is `offset` after `sync0`'s grid.
    pub fn of(sync0: Sync0, system: u64, offset: i64) -> Self {
        let Some(rel) = sync0.since_start(system, offset) else {
            return Arrival::BeforeStart;
        };
        let rel = u128::from(rel);
        let cycle = u128::from(sync0.cycle);
        let phase = (rel % cycle) as u64;
        // The frame after SYNC0 number n is for SYNC0 number n + 1.
        let event = (rel / cycle) as u64 + 1;
        let guard = (SYNC_GUARD_CYCLE_FRACTION * sync0.cycle as f64) as u64;
        if phase + guard >= sync0.cycle {
            Arrival::Late { event, phase }
        } else {
            Arrival::InWindow { event, phase }
        }
    }
}

/// The drive's sync error counter and what it saw. The limit is the drive's object 0x10F1:02,
/// passed in at each check (the object dictionary owns it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SyncSupervisor {
    counter: u32,
    /// The highest the counter went since SYNC0 started.
    pub peak: u32,
    /// The last SYNC0 event accounted for: served by outputs, or counted as missed.
    last_event: Option<u64>,
    /// The last SYNC0 event outputs came in time for.
    last_served: Option<u64>,
    /// Frames in the window, late frames, SYNC0 events without outputs (while enabled).
    pub in_window: u64,
    pub late: u64,
    pub missed: u64,
    /// Phase of the last frame after its SYNC0 [ns].
    pub last_phase_ns: Option<u64>,
    /// SYNC0 events missed in a row, since the last one served, when the counter last went
    /// past its limit.
    pub fault_after_events: Option<u64>,
    /// SYNC0 events that went by while the emulator itself was late with a reply (not counted).
    pub excused: u64,
}

impl SyncSupervisor {
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts over (SYNC0 activated anew, the drive left OP).
    pub fn restart(&mut self) {
        *self = Self::new();
    }

    /// The counter starts over (the drive latched its sync error), the statistics stay.
    pub fn restart_counter(&mut self) {
        self.counter = 0;
    }

    pub fn counter(&self) -> u32 {
        self.counter
    }

    /// Adds `errors` sync errors, or takes one off for none; whether the counter is past `limit`.
    /// `outage`: the SYNC0 events missed in a row up to now.
    fn count(&mut self, errors: u64, outage: Option<u64>, limit: u16) -> bool {
        if errors > 0 {
            let add = u32::try_from(errors)
                .unwrap_or(u32::MAX)
                .saturating_mul(SYNC_ERROR_STEP);
            self.counter = self.counter.saturating_add(add);
            self.peak = self.peak.max(self.counter);
        } else {
            self.counter = self.counter.saturating_sub(1);
        }
        let past = self.counter > u32::from(limit);
        if past {
            self.fault_after_events = outage;
        }
        past
    }

    /// Outputs arrived as `arrival`; `enabled`: the drive is in operation enabled (SYNC0
    /// events without outputs count). Returns whether the counter went past `limit`.
    pub fn outputs(&mut self, arrival: Arrival, enabled: bool, limit: u16) -> bool {
        let (event, late) = match arrival {
            Arrival::BeforeStart => return false,
            Arrival::InWindow { event, phase } => {
                self.last_phase_ns = Some(phase);
                (event, false)
            }
            Arrival::Late { event, phase } => {
                self.last_phase_ns = Some(phase);
                (event, true)
            }
        };
        // A late frame serves the SYNC0 after the one it missed.
        let served = if late { event + 1 } else { event };
        let missed = match self.last_event {
            Some(last) if enabled && served > last + 1 => served - last - 1 - u64::from(late),
            _ => 0,
        };
        self.missed += missed;
        if late {
            self.late += 1;
        } else {
            self.in_window += 1;
        }
        self.last_event = Some(self.last_event.map_or(served, |l| l.max(served)));
        let outage = self.last_served.map(|s| served.saturating_sub(s + 1));
        self.last_served = Some(self.last_served.map_or(served, |l| l.max(served)));
        self.count(missed + u64::from(late), outage, limit)
    }

    /// SYNC0 events up to number `fired` have fired (no outputs came for those not yet
    /// accounted for); `enabled` as for [`SyncSupervisor::outputs`]. Returns whether the
    /// counter went past `limit`.
    pub fn elapse(&mut self, fired: u64, enabled: bool, limit: u16) -> bool {
        let Some(last) = self.last_event else {
            return false;
        };
        if !enabled || fired <= last {
            return false;
        }
        // A drive counts each SYNC0 as it fires: it faults at the first one past the limit,
        // however late this check comes.
        let upto = self
            .fault_event(limit)
            .filter(|&e| e <= fired)
            .unwrap_or(fired);
        let missed = upto - last;
        self.missed += missed;
        self.last_event = Some(upto);
        let outage = self.last_served.map(|s| upto - s);
        self.count(missed, outage, limit)
    }

    /// SYNC0 events up to number `fired` went by while the emulator was late answering the
    /// MainDevice's last frame: a MainDevice waits for the reply before it sends the next cycle's,
    /// and a drive's ESC answers within microseconds, so they are not the MainDevice's misses.
    pub fn excuse(&mut self, fired: u64) {
        let Some(last) = self.last_event else {
            return;
        };
        if fired > last {
            self.excused += fired - last;
            self.last_event = Some(fired);
            self.last_served = Some(fired);
        }
    }

    /// The SYNC0 event at which the counter goes past `limit` if no outputs come, while
    /// enabled; `None` before the first outputs.
    pub fn fault_event(&self, limit: u16) -> Option<u64> {
        let last = self.last_event?;
        let room = (u32::from(limit) + 1).saturating_sub(self.counter);
        Some(last + u64::from(room.div_ceil(SYNC_ERROR_STEP).max(1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Sync0 = Sync0 {
        start: 1_000_000,
        cycle: 500_000,
    };

    #[test]
    fn the_window_ends_a_guard_before_sync0() {
        assert_eq!(Arrival::of(S, 999_999, 0), Arrival::BeforeStart);
        assert_eq!(
            Arrival::of(S, 1_050_000, 0),
            Arrival::InWindow {
                event: 1,
                phase: 50_000
            }
        );
        assert_eq!(
            Arrival::of(S, 1_449_999, 0),
            Arrival::InWindow {
                event: 1,
                phase: 449_999
            }
        );
        assert_eq!(
            Arrival::of(S, 1_450_000, 0),
            Arrival::Late {
                event: 1,
                phase: 450_000
            }
        );
        // A drive whose SYNC0 fires 80 µs after the grid sees a frame 50 µs after the grid
        // 30 µs before its SYNC0: late.
        assert!(matches!(
            Arrival::of(S, 2_050_000, 80_000),
            Arrival::Late { .. }
        ));
    }

    #[test]
    fn the_counter_forgives_one_error_and_faults_on_two_in_a_row() {
        let mut s = SyncSupervisor::new();
        let l = SYNC_ERROR_LIMIT;
        let at = |event: u64| Arrival::InWindow { event, phase: 1 };
        let late = |event: u64| Arrival::Late { event, phase: 1 };
        for e in 1..10 {
            assert!(!s.outputs(at(e), true, l));
        }
        assert!(!s.outputs(late(10), true, l));
        assert_eq!(s.counter(), 3);
        for e in 12..15 {
            assert!(!s.outputs(at(e), true, l));
        }
        assert_eq!(s.counter(), 0);
        // Event 15 and 16 go by without outputs: 6 > 4.
        assert!(s.outputs(at(17), true, l));
        assert_eq!(s.missed, 2);
        assert_eq!(s.fault_after_events, Some(2));
        assert_eq!(s.peak, 6);
    }

    #[test]
    fn a_disabled_drive_does_not_count_missing_outputs() {
        let mut s = SyncSupervisor::new();
        let l = SYNC_ERROR_LIMIT;
        assert!(!s.outputs(Arrival::InWindow { event: 1, phase: 1 }, false, l));
        assert!(!s.outputs(Arrival::InWindow { event: 9, phase: 1 }, false, l));
        assert!(!s.elapse(20, false, l));
        assert_eq!(s.missed, 0);
    }

    #[test]
    fn missing_sync0_events_count_as_they_fire_and_fault_at_the_limit() {
        let mut s = SyncSupervisor::new();
        let limit = 30;
        assert!(
            !s.elapse(5, true, limit),
            "nothing counts before the first outputs"
        );
        assert_eq!(s.fault_event(limit), None);
        for e in 1..=10 {
            assert!(!s.outputs(Arrival::InWindow { event: e, phase: 1 }, true, limit));
        }
        // 31 > 30 after 11 events without outputs (33), not after 10 (30).
        assert_eq!(s.fault_event(limit), Some(21));
        assert!(!s.elapse(15, true, limit));
        assert_eq!((s.counter(), s.missed), (15, 5));
        assert!(!s.elapse(15, true, limit), "an event counts once");
        assert!(!s.elapse(20, true, limit));
        // Checked late: the fault is at the event that passed the limit.
        assert!(s.elapse(40, true, limit));
        assert_eq!(s.fault_after_events, Some(11));
        assert_eq!(s.peak, 33);
        // Outputs for event 22 after the events counted as they fired: nothing counts twice.
        assert!(s.outputs(
            Arrival::InWindow {
                event: 22,
                phase: 1
            },
            true,
            limit
        ));
        assert_eq!(s.missed, 11);
    }

    #[test]
    fn the_emulators_own_late_reply_is_not_a_miss_of_the_maindevice() {
        let mut s = SyncSupervisor::new();
        let l = SYNC_ERROR_LIMIT;
        for e in 1..=10 {
            assert!(!s.outputs(Arrival::InWindow { event: e, phase: 1 }, true, l));
        }
        // The reply to event 10's frame went out after SYNC0 300: the MainDevice could send
        // nothing in between, so its next frame, for 301, is in time.
        s.excuse(300);
        assert!(!s.outputs(
            Arrival::InWindow {
                event: 301,
                phase: 1
            },
            true,
            l
        ));
        assert_eq!((s.missed, s.counter(), s.excused), (0, 0, 290));
        // Excusing what was already served changes nothing; a real gap after it still counts.
        s.excuse(250);
        assert_eq!(s.excused, 290);
        assert!(s.outputs(
            Arrival::InWindow {
                event: 304,
                phase: 1
            },
            true,
            l
        ));
        assert_eq!(s.missed, 2);
    }

    #[test]
    fn a_stall_under_a_raised_limit_is_counted_and_forgiven() {
        let mut s = SyncSupervisor::new();
        let limit = 1500;
        for e in 1..=10 {
            assert!(!s.outputs(Arrival::InWindow { event: e, phase: 1 }, true, limit));
        }
        // 40 events (20 ms at 2 kHz) without outputs, counted partly as they fire.
        assert!(!s.elapse(30, true, limit));
        assert!(!s.outputs(
            Arrival::InWindow {
                event: 51,
                phase: 1
            },
            true,
            limit
        ));
        assert_eq!(s.missed, 40);
        assert_eq!(s.peak, 120);
        for e in 52..=171 {
            assert!(!s.outputs(Arrival::InWindow { event: e, phase: 1 }, true, limit));
        }
        assert_eq!(s.counter(), 0);
        assert_eq!(s.fault_after_events, None);
    }

    #[test]
    fn the_time_control_loop_takes_out_the_difference() {
        let mut u = DcUnit::new(123_456, 40.0);
        let offset = 1_000_000_000u64;
        let t = 10_000_000;
        let reference = 5_000_000_000;
        let d = u.compare(t, offset, 700, reference);
        assert_ne!(d, 0);
        assert_eq!(u.system(t, offset), reference + 700);
        // 40 ppm over the next 1 ms: 40 ns.
        assert_eq!(u.system(t + 1_000_000, offset), reference + 700 + 1_000_040);
    }
}
