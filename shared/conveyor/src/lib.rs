//! Conveyor tracking: the belt frame and its encoder, a simulated belt, and the tracking buffer of
//! the items seen on it.
//!
//! A belt is a straight, level line in the robot's base frame ([`Belt`]): an origin on its
//! surface, a direction of travel, and the encoder scale that turns counts into metres. Where an
//! item is now follows from where it was when its image was taken and the counts the belt has
//! run since ([`EncoderCount::since`], which crosses the counter's wrap):
//!
//! ```text
//! p(now) = p(image) + direction · (count(now) − count(image)) / counts_per_m
//! ```
//!
//! [`BeltMotion`] is the belt of a simulated cell: a nominal speed with a seeded variation, stops
//! and restarts at a bounded acceleration, quantised to encoder counts. [`TrackingBuffer`] is the
//! queue of detected items a planner picks from: it refuses detections that cannot be right (not
//! finite, off the belt, an unknown conveyor, a count from the future or far in the past), queues
//! an item seen twice once, and never allocates after it is built. [`CameraSim`] stands in for a
//! vision system: products arriving at a seeded rate and place, seen by an encoder-triggered
//! camera with overlapping images, misses and measurement noise.

mod belt;
mod camera;
mod items;
mod motion;
mod rng;
mod speed;

pub use belt::{Belt, BeltError, BeltPoint, EncoderCount};
pub use camera::{CameraError, CameraModel, CameraSim};
pub use items::{
    Detection, DuplicateRule, LatchWindow, Offer, Refusal, RefusalKind, TrackedItem, TrackingBuffer,
};
pub use motion::{BeltMotion, BeltStop, MotionError, SpeedProfile, Variation};
pub use rng::SplitMix64;
pub use speed::{SPEED_WINDOW, SpeedEstimator};

/// Most belts one cell tracks: the belt counts each cycle's state carries.
pub const CONVEYORS_MAX: usize = 4;
