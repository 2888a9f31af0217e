//! The belt frame: where a point on the belt is in the robot's base frame, and how far the belt has
//! run between two encoder counts.

use nalgebra::Vector3;
use thiserror::Error;

/// A count as the belt's encoder counter holds it. The counter wraps: a 32-bit counter here; an
/// I/O unit whose counter is narrower extends it to 32 bits before it publishes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct EncoderCount(pub u32);

impl EncoderCount {
    /// Counts run from `earlier` to `self`, negative when the belt ran backwards. Wrapping
    /// arithmetic crosses the counter's wrap; the answer is right while the belt runs fewer than
    /// 2³¹ counts between the two readings (at 10⁵ counts/m and 2 m/s, three hours).
    pub const fn since(self, earlier: EncoderCount) -> i64 {
        self.0.wrapping_sub(earlier.0) as i32 as i64
    }

    /// The count `counts` further on, through the wrap.
    pub const fn advanced(self, counts: i64) -> EncoderCount {
        EncoderCount(self.0.wrapping_add(counts as u32))
    }
}

/// A point in the belt's own frame: along the travel from the belt's origin, across it (positive
/// to the left of the travel, seen from above), and above its surface [m].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BeltPoint {
    pub along_m: f64,
    pub across_m: f64,
    pub height_m: f64,
}

/// Why a belt's description was refused: the field, its value and what is allowed.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value} is not allowed (allowed: {allowed})")]
pub struct BeltError {
    pub field: &'static str,
    pub value: String,
    pub allowed: &'static str,
}

/// A straight, level belt in the robot's base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Belt {
    origin: Vector3<f64>,
    along: Vector3<f64>,
    across: Vector3<f64>,
    counts_per_m: f64,
    width_m: f64,
}

impl Belt {
    /// Most encoder counts per metre accepted (10 µm resolution at 10⁸; beyond it a 32-bit counter
    /// wraps in under 43 m of belt).
    pub const COUNTS_PER_M_MAX: f64 = 1e8;
    /// Widest belt accepted [m].
    pub const WIDTH_MAX_M: f64 = 10.0;
    /// Farthest belt origin from the robot's base accepted [m].
    pub const ORIGIN_MAX_M: f64 = 100.0;

    /// A belt whose surface passes through `origin_m` (base frame, [m]), running along the
    /// horizontal direction `direction_xy` (any length but zero), with `counts_per_m` encoder
    /// counts per metre of travel (the count rises as the belt runs along the direction) and
    /// `width_m` of usable width centred on the origin.
    pub fn new(
        origin_m: [f64; 3],
        direction_xy: [f64; 2],
        counts_per_m: f64,
        width_m: f64,
    ) -> Result<Belt, BeltError> {
        for (i, v) in origin_m.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= Self::ORIGIN_MAX_M) {
                return Err(BeltError {
                    field: ["origin_m[0]", "origin_m[1]", "origin_m[2]"][i],
                    value: v.to_string(),
                    allowed: "a finite number, |x| <= 100 m",
                });
            }
        }
        let norm = direction_xy[0].hypot(direction_xy[1]);
        if !(norm.is_finite() && norm > 1e-9) {
            return Err(BeltError {
                field: "direction_xy",
                value: format!("{direction_xy:?}"),
                allowed: "a finite horizontal direction [x, y] that is not zero",
            });
        }
        if !(counts_per_m.is_finite() && (1.0..=Self::COUNTS_PER_M_MAX).contains(&counts_per_m)) {
            return Err(BeltError {
                field: "counts_per_m",
                value: counts_per_m.to_string(),
                allowed: "1 <= counts_per_m <= 1e8",
            });
        }
        if !(width_m.is_finite() && width_m > 0.0 && width_m <= Self::WIDTH_MAX_M) {
            return Err(BeltError {
                field: "width_m",
                value: width_m.to_string(),
                allowed: "0 < width_m <= 10",
            });
        }
        let along = Vector3::new(direction_xy[0] / norm, direction_xy[1] / norm, 0.0);
        Ok(Belt {
            origin: Vector3::from(origin_m),
            along,
            across: Vector3::new(-along.y, along.x, 0.0),
            counts_per_m,
            width_m,
        })
    }

    /// The unit direction of travel in the base frame.
    pub fn along(&self) -> Vector3<f64> {
        self.along
    }

    /// The unit direction across the belt, to the left of the travel.
    pub fn across(&self) -> Vector3<f64> {
        self.across
    }

    pub fn counts_per_m(&self) -> f64 {
        self.counts_per_m
    }

    pub fn width_m(&self) -> f64 {
        self.width_m
    }

    /// Metres the belt ran from `earlier` to `later`.
    pub fn travel_m(&self, earlier: EncoderCount, later: EncoderCount) -> f64 {
        later.since(earlier) as f64 / self.counts_per_m
    }

    /// Whether a point `across_m` from the centre line is on the usable width.
    pub fn spans(&self, across_m: f64) -> bool {
        across_m.abs() <= 0.5 * self.width_m
    }

    /// The base-frame position of a point of the belt frame.
    pub fn to_base(&self, p: BeltPoint) -> Vector3<f64> {
        self.origin + self.along * p.along_m + self.across * p.across_m + Vector3::z() * p.height_m
    }

    /// The belt-frame point of a base-frame position.
    pub fn to_belt(&self, p: Vector3<f64>) -> BeltPoint {
        let d = p - self.origin;
        BeltPoint {
            along_m: d.dot(&self.along),
            across_m: d.dot(&self.across),
            height_m: d.z,
        }
    }

    /// Where a point that was at `at_latch` when the count read `latched` is when it reads `now`:
    /// it has moved with the belt.
    pub fn carried(
        &self,
        at_latch: BeltPoint,
        latched: EncoderCount,
        now: EncoderCount,
    ) -> BeltPoint {
        BeltPoint {
            along_m: at_latch.along_m + self.travel_m(latched, now),
            ..at_latch
        }
    }

    /// The base-frame velocity of a point riding on the belt at `speed_mps`.
    pub fn velocity(&self, speed_mps: f64) -> Vector3<f64> {
        self.along * speed_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn belt() -> Belt {
        Belt::new([-0.6, 0.2, -1.05], [1.0, 0.0], 100_000.0, 0.4).unwrap()
    }

    #[test]
    fn counts_cross_the_wrap_both_ways() {
        let before = EncoderCount(u32::MAX - 9);
        let after = before.advanced(25);
        assert_eq!(after, EncoderCount(15));
        assert_eq!(after.since(before), 25);
        assert_eq!(before.since(after), -25);
        assert_eq!(EncoderCount(3).advanced(-5), EncoderCount(u32::MAX - 1));
    }

    #[test]
    fn an_item_moves_with_the_belt_through_a_wrap() {
        let b = belt();
        let seen = BeltPoint {
            along_m: 0.1,
            across_m: -0.05,
            height_m: 0.03,
        };
        let latched = EncoderCount(u32::MAX - 1000);
        let now = latched.advanced(30_000); // 0.3 m later, past the wrap
        let p = b.to_base(b.carried(seen, latched, now));
        assert!(
            (p - Vector3::new(-0.6 + 0.4, 0.2 - 0.05, -1.02)).norm() < 1e-12,
            "{p}"
        );
    }

    #[test]
    fn the_frames_are_inverse_and_across_is_left_of_the_travel() {
        let b = Belt::new([0.0, 0.0, -1.0], [0.0, 2.0], 1000.0, 0.5).unwrap();
        assert!((b.across() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
        let p = Vector3::new(0.12, -0.3, -0.95);
        let back = b.to_base(b.to_belt(p));
        assert!((back - p).norm() < 1e-15);
        assert!(b.spans(0.25) && !b.spans(0.2501));
    }

    #[test]
    fn a_bad_belt_is_refused_with_the_field_and_range() {
        let e = Belt::new([0.0, f64::NAN, 0.0], [1.0, 0.0], 1e5, 0.4).unwrap_err();
        assert_eq!(e.field, "origin_m[1]");
        let e = Belt::new([0.0; 3], [0.0, 0.0], 1e5, 0.4).unwrap_err();
        assert_eq!(e.field, "direction_xy");
        let e = Belt::new([0.0; 3], [1.0, 0.0], 0.5, 0.4).unwrap_err();
        assert_eq!(
            e.to_string(),
            "counts_per_m = 0.5 is not allowed (allowed: 1 <= counts_per_m <= 1e8)"
        );
        let e = Belt::new([0.0; 3], [1.0, 0.0], 1e5, 0.0).unwrap_err();
        assert_eq!(e.field, "width_m");
    }
}
