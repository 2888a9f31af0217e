//! The tracking buffer: the items seen on the belts of a cell, each stored with the encoder count
//! latched when its image was taken, so that where it is now follows from the count now.
//!
//! A detection is refused, with its reason, when it cannot be right: a value that is not finite,
//! a place off the belt's width or out of the height range, a conveyor the cell does not have, a
//! latched count ahead of the belt (from the future) or too far behind it. A refusal is counted
//! and never becomes an item, so it never moves the robot. A detection within the duplicate
//! tolerance of a queued item on the same belt (overlapping snaps, a vision system that reports
//! twice) is that item, and is counted as a duplicate.
//!
//! An item the robot has claimed stays in the buffer until it is taken (picked) or expired, and an
//! item that left the buffer is remembered among the last [`RETIRED_KEPT`], so that a later image
//! of it (the robot plans ahead, while the item may still be under the camera) is a duplicate, not
//! a new item.
//!
//! The buffer holds at most its capacity, reserved when it is built: offering, claiming, taking
//! and expiring never allocate.

use crate::belt::{Belt, BeltPoint, EncoderCount};

/// One detection as a camera reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The camera's identifier of the item.
    pub id: u64,
    /// The belt's index in the cell's conveyors.
    pub conveyor: u16,
    /// The camera that saw it.
    pub camera: u16,
    /// Where it was on the belt when the image was taken; its height is that of its top.
    pub at_latch: BeltPoint,
    /// Its orientation about the vertical, when the camera gives one [rad].
    pub yaw_rad: Option<f64>,
    /// The belt's encoder count latched with the image.
    pub latched: EncoderCount,
}

/// Items that left the buffer kept for the duplicate rule.
pub const RETIRED_KEPT: usize = 64;

/// An item in the buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedItem {
    pub id: u64,
    pub conveyor: u16,
    pub camera: u16,
    pub at_latch: BeltPoint,
    pub yaw_rad: Option<f64>,
    pub latched: EncoderCount,
    /// A robot is picking it.
    pub claimed: bool,
}

impl TrackedItem {
    fn from(d: &Detection) -> TrackedItem {
        TrackedItem {
            id: d.id,
            conveyor: d.conveyor,
            camera: d.camera,
            at_latch: d.at_latch,
            yaw_rad: d.yaw_rad,
            latched: d.latched,
            claimed: false,
        }
    }

    /// Where the item is on its belt when the belt's count reads `now`.
    pub fn on_belt(&self, belt: &Belt, now: EncoderCount) -> BeltPoint {
        belt.carried(self.at_latch, self.latched, now)
    }
}

/// Why a detection was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RefusalKind {
    NotFinite,
    OffBelt,
    Height,
    UnknownConveyor,
    FromTheFuture,
    TooOld,
    /// The buffer holds its capacity: the items already queued are not dropped for a new one.
    Full,
}

impl RefusalKind {
    pub const ALL: [RefusalKind; 7] = [
        RefusalKind::NotFinite,
        RefusalKind::OffBelt,
        RefusalKind::Height,
        RefusalKind::UnknownConveyor,
        RefusalKind::FromTheFuture,
        RefusalKind::TooOld,
        RefusalKind::Full,
    ];

    /// The name reports and logs use.
    pub const fn name(self) -> &'static str {
        match self {
            RefusalKind::NotFinite => "not_finite",
            RefusalKind::OffBelt => "off_belt",
            RefusalKind::Height => "height",
            RefusalKind::UnknownConveyor => "unknown_conveyor",
            RefusalKind::FromTheFuture => "from_the_future",
            RefusalKind::TooOld => "too_old",
            RefusalKind::Full => "full",
        }
    }

    const fn index(self) -> usize {
        self as usize
    }
}

/// A refused detection: the reason, the field, its value and what is allowed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("item {id}: {field} = {value} is refused ({}; allowed: {allowed})", .kind.name())]
pub struct Refusal {
    pub id: u64,
    pub kind: RefusalKind,
    pub field: &'static str,
    pub value: f64,
    pub allowed: &'static str,
}

/// What became of an offered detection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    /// A new item.
    Queued,
    /// The item `of`, seen again.
    Duplicate { of: u64 },
}

/// When two detections are one item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DuplicateRule {
    /// Largest distance on the belt's plane between the two, carried to the same count [m].
    pub tolerance_m: f64,
}

/// The limits a detection's latched count is held to, in metres of belt travel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatchWindow {
    /// How far the latch may be ahead of the newest count the buffer was given: the camera and
    /// the planner read the belt's count from different samples [m].
    pub ahead_m: f64,
    /// How far behind the newest count a latch may be [m]: an older image is stale.
    pub behind_m: f64,
}

/// The items seen on a cell's belts, oldest first.
#[derive(Debug, Clone)]
pub struct TrackingBuffer {
    belts: Vec<Belt>,
    items: Vec<TrackedItem>,
    capacity: usize,
    retired: [Option<TrackedItem>; RETIRED_KEPT],
    next_retired: usize,
    duplicates: DuplicateRule,
    window: LatchWindow,
    height_max_m: f64,
    queued: u64,
    duplicated: u64,
    refused: [u64; RefusalKind::ALL.len()],
}

impl TrackingBuffer {
    /// A buffer for `belts` (indexed by a detection's `conveyor`) holding at most `capacity`
    /// items; items are at most `height_max_m` tall.
    pub fn new(
        belts: Vec<Belt>,
        capacity: usize,
        duplicates: DuplicateRule,
        window: LatchWindow,
        height_max_m: f64,
    ) -> TrackingBuffer {
        TrackingBuffer {
            belts,
            items: Vec::with_capacity(capacity),
            capacity,
            retired: [None; RETIRED_KEPT],
            next_retired: 0,
            duplicates,
            window,
            height_max_m,
            queued: 0,
            duplicated: 0,
            refused: [0; RefusalKind::ALL.len()],
        }
    }

    pub fn belts(&self) -> &[Belt] {
        &self.belts
    }

    /// The queued items, oldest first.
    pub fn items(&self) -> &[TrackedItem] {
        &self.items
    }

    /// Items queued since the start (each once, duplicates not counted).
    pub fn queued(&self) -> u64 {
        self.queued
    }

    /// Detections that were an item already queued.
    pub fn duplicated(&self) -> u64 {
        self.duplicated
    }

    /// Detections refused for `kind`.
    pub fn refused(&self, kind: RefusalKind) -> u64 {
        self.refused[kind.index()]
    }

    /// Detections refused for any reason.
    pub fn refused_total(&self) -> u64 {
        self.refused.iter().sum()
    }

    /// Checks `d` against the belts and the newest counts `now` (one per belt), then queues it
    /// or names the item it duplicates.
    pub fn offer(&mut self, d: &Detection, now: &[EncoderCount]) -> Result<Offer, Refusal> {
        match self.admit(d, now) {
            Ok(offer) => {
                match offer {
                    Offer::Queued => {
                        self.items.push(TrackedItem::from(d));
                        self.queued += 1;
                    }
                    Offer::Duplicate { .. } => self.duplicated += 1,
                }
                Ok(offer)
            }
            Err(r) => {
                self.refused[r.kind.index()] += 1;
                Err(r)
            }
        }
    }

    fn admit(&self, d: &Detection, now: &[EncoderCount]) -> Result<Offer, Refusal> {
        let refuse = |kind, field, value, allowed| Refusal {
            id: d.id,
            kind,
            field,
            value,
            allowed,
        };
        let p = d.at_latch;
        for (field, v) in [
            ("along_m", p.along_m),
            ("across_m", p.across_m),
            ("height_m", p.height_m),
            ("yaw_rad", d.yaw_rad.unwrap_or(0.0)),
        ] {
            if !v.is_finite() {
                return Err(refuse(RefusalKind::NotFinite, field, v, "a finite number"));
            }
        }
        let (Some(belt), Some(&count)) = (
            self.belts.get(d.conveyor as usize),
            now.get(d.conveyor as usize),
        ) else {
            return Err(refuse(
                RefusalKind::UnknownConveyor,
                "conveyor",
                f64::from(d.conveyor),
                "the index of one of the cell's conveyors",
            ));
        };
        if !belt.spans(p.across_m) {
            return Err(refuse(
                RefusalKind::OffBelt,
                "across_m",
                p.across_m,
                "within half the belt's width of its centre line",
            ));
        }
        if !(0.0..=self.height_max_m).contains(&p.height_m) {
            return Err(refuse(
                RefusalKind::Height,
                "height_m",
                p.height_m,
                "0 <= height_m <= the conveyor's item height limit",
            ));
        }
        let behind_m = belt.travel_m(d.latched, count);
        if behind_m < -self.window.ahead_m {
            return Err(refuse(
                RefusalKind::FromTheFuture,
                "latched",
                -behind_m,
                "a count at most the latch window's ahead_m of belt ahead of the belt's count",
            ));
        }
        if behind_m > self.window.behind_m {
            return Err(refuse(
                RefusalKind::TooOld,
                "latched",
                behind_m,
                "a count at most the latch window's behind_m of belt behind the belt's count",
            ));
        }
        let tolerance2 = self.duplicates.tolerance_m * self.duplicates.tolerance_m;
        let retired = self.retired.iter().flatten();
        let twin = self.items.iter().chain(retired).find(|i| {
            i.conveyor == d.conveyor && {
                let q = i.on_belt(belt, d.latched);
                let (da, dc) = (q.along_m - p.along_m, q.across_m - p.across_m);
                da * da + dc * dc <= tolerance2
            }
        });
        if let Some(twin) = twin {
            return Ok(Offer::Duplicate { of: twin.id });
        }
        if self.items.len() >= self.capacity {
            return Err(refuse(
                RefusalKind::Full,
                "queue",
                self.items.len() as f64,
                "fewer items queued than the buffer's capacity",
            ));
        }
        Ok(Offer::Queued)
    }

    /// Marks the item `id` as being picked; false if it is not queued.
    pub fn claim(&mut self, id: u64) -> bool {
        match self.items.iter_mut().find(|i| i.id == id) {
            Some(i) => {
                i.claimed = true;
                true
            }
            None => false,
        }
    }

    /// Removes the item `id` (picked, or handed to the next cell) and returns it.
    pub fn take(&mut self, id: u64) -> Option<TrackedItem> {
        let at = self.items.iter().position(|i| i.id == id)?;
        let item = self.items.remove(at);
        self.retire(item);
        Some(item)
    }

    fn retire(&mut self, item: TrackedItem) {
        self.retired[self.next_retired] = Some(item);
        self.next_retired = (self.next_retired + 1) % RETIRED_KEPT;
    }

    /// Removes every unclaimed item of belt `conveyor` that is past `along_limit_m` at the count
    /// `now`, oldest first, handing each to `passed`.
    pub fn expire_past(
        &mut self,
        conveyor: u16,
        along_limit_m: f64,
        now: EncoderCount,
        mut passed: impl FnMut(TrackedItem),
    ) {
        let Some(belt) = self.belts.get(conveyor as usize).copied() else {
            return;
        };
        let mut at = 0;
        while at < self.items.len() {
            let i = self.items[at];
            let gone = i.conveyor == conveyor
                && !i.claimed
                && i.on_belt(&belt, now).along_m > along_limit_m;
            if gone {
                self.items.remove(at);
                self.retire(i);
                passed(i);
            } else {
                at += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULE: DuplicateRule = DuplicateRule { tolerance_m: 0.01 };
    const WINDOW: LatchWindow = LatchWindow {
        ahead_m: 0.005,
        behind_m: 2.0,
    };

    fn buffer(capacity: usize) -> TrackingBuffer {
        let belt = Belt::new([-0.8, 0.0, -1.05], [1.0, 0.0], 10_000.0, 0.4).unwrap();
        TrackingBuffer::new(vec![belt], capacity, RULE, WINDOW, 0.2)
    }

    fn seen(id: u64, along_m: f64, across_m: f64, latched: u32) -> Detection {
        Detection {
            id,
            conveyor: 0,
            camera: 1,
            at_latch: BeltPoint {
                along_m,
                across_m,
                height_m: 0.03,
            },
            yaw_rad: None,
            latched: EncoderCount(latched),
        }
    }

    #[test]
    fn a_second_snap_of_an_item_is_the_same_item() {
        let mut b = buffer(8);
        let now = [EncoderCount(5_000)];
        assert_eq!(
            b.offer(&seen(1, 0.10, 0.02, 1_000), &now),
            Ok(Offer::Queued)
        );
        // 0.2 m of belt later the item is 0.2 m further on: the next snap sees it at 0.30.
        assert_eq!(
            b.offer(&seen(2, 0.304, 0.02, 3_000), &now),
            Ok(Offer::Duplicate { of: 1 })
        );
        // 2 cm away is another item.
        assert_eq!(
            b.offer(&seen(3, 0.32, 0.02, 3_000), &now),
            Ok(Offer::Queued)
        );
        assert_eq!((b.queued(), b.duplicated(), b.items().len()), (2, 1, 2));
    }

    #[test]
    fn bad_detections_are_refused_counted_and_never_queued() {
        let mut b = buffer(8);
        let now = [EncoderCount(50_000)];
        let mut nan = seen(1, f64::NAN, 0.0, 50_000);
        let cases = [
            (
                {
                    nan.id = 1;
                    nan
                },
                RefusalKind::NotFinite,
                "along_m",
            ),
            (seen(2, 0.1, 0.25, 50_000), RefusalKind::OffBelt, "across_m"),
            (
                Detection {
                    conveyor: 3,
                    ..seen(3, 0.1, 0.0, 50_000)
                },
                RefusalKind::UnknownConveyor,
                "conveyor",
            ),
            (
                seen(4, 0.1, 0.0, 50_100),
                RefusalKind::FromTheFuture,
                "latched",
            ),
            (seen(5, 0.1, 0.0, 29_000), RefusalKind::TooOld, "latched"),
            (
                Detection {
                    at_latch: BeltPoint {
                        along_m: 0.1,
                        across_m: 0.0,
                        height_m: -0.01,
                    },
                    ..seen(6, 0.0, 0.0, 50_000)
                },
                RefusalKind::Height,
                "height_m",
            ),
        ];
        for (d, kind, field) in cases {
            let r = b.offer(&d, &now).unwrap_err();
            assert_eq!((r.kind, r.field, r.id), (kind, field, d.id), "{r}");
        }
        assert_eq!(b.items().len(), 0);
        assert_eq!(b.refused_total(), 6);
        assert_eq!(b.refused(RefusalKind::TooOld), 1);
        // Within the window ahead: a count the planner has not read yet is still accepted.
        assert_eq!(b.offer(&seen(7, 0.1, 0.0, 50_040), &now), Ok(Offer::Queued));
        let e = b.offer(&seen(8, 0.1, 0.0, 50_100), &now).unwrap_err();
        assert_eq!(
            e.to_string(),
            "item 8: latched = 0.01 is refused (from_the_future; allowed: a count at most the latch \
             window's ahead_m of belt ahead of the belt's count)"
        );
    }

    #[test]
    fn counts_across_the_wrap_are_neither_old_nor_future() {
        let mut b = buffer(8);
        let now = [EncoderCount(200)];
        let latched = EncoderCount(200).advanced(-1_000).0; // before the wrap
        assert_eq!(
            b.offer(&seen(1, 0.0, 0.0, latched), &now),
            Ok(Offer::Queued)
        );
        let along = b.items()[0].on_belt(&b.belts()[0], now[0]).along_m;
        assert!((along - 0.1).abs() < 1e-12, "{along}");
    }

    #[test]
    fn a_full_buffer_refuses_rather_than_drops() {
        let mut b = buffer(2);
        let now = [EncoderCount(0)];
        b.offer(&seen(1, 0.0, 0.0, 0), &now).unwrap();
        b.offer(&seen(2, 0.1, 0.0, 0), &now).unwrap();
        let r = b.offer(&seen(3, 0.2, 0.0, 0), &now).unwrap_err();
        assert_eq!(r.kind, RefusalKind::Full);
        assert_eq!(b.items().iter().map(|i| i.id).collect::<Vec<_>>(), [1, 2]);
        // A duplicate of a queued item is still recognised when full.
        assert_eq!(
            b.offer(&seen(4, 0.001, 0.0, 0), &now),
            Ok(Offer::Duplicate { of: 1 })
        );
    }

    #[test]
    fn an_item_seen_again_after_it_left_the_buffer_is_a_duplicate_not_a_new_item() {
        let mut b = buffer(8);
        let now = [EncoderCount(5_000)];
        b.offer(&seen(1, 0.10, 0.0, 1_000), &now).unwrap();
        assert!(b.claim(1) && !b.claim(9));
        b.expire_past(0, 0.0, now[0], |_| panic!("a claimed item does not expire"));
        assert_eq!(b.take(1).map(|i| i.id), Some(1));
        assert_eq!(
            b.offer(&seen(2, 0.30, 0.0, 3_000), &now),
            Ok(Offer::Duplicate { of: 1 })
        );
        assert_eq!((b.queued(), b.items().len()), (1, 0));
    }

    #[test]
    fn items_past_the_limit_expire_oldest_first_and_taken_ones_leave() {
        let mut b = buffer(8);
        let now = [EncoderCount(0)];
        for (id, along) in [(1, 0.3), (2, 0.2), (3, 0.1)] {
            b.offer(&seen(id, along, 0.0, 0), &now).unwrap();
        }
        assert_eq!(b.take(2).map(|i| i.id), Some(2));
        assert_eq!(b.take(2), None);
        let mut passed = Vec::new();
        // 0.25 m of belt later item 1 is at 0.55 and item 3 at 0.35.
        b.expire_past(0, 0.5, EncoderCount(2_500), |i| passed.push(i.id));
        assert_eq!(passed, [1]);
        assert_eq!(b.items().iter().map(|i| i.id).collect::<Vec<_>>(), [3]);
    }
}
