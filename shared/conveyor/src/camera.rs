//! A simulated line-scan of products: products arrive on the belt at a seeded pitch and place, and
//! a camera above the belt takes an image each time the belt has run a fixed distance (an
//! encoder-triggered camera, as on a real line), latching the count with the image.
//!
//! Products land at a pitch along the belt, not at a rate in time: the machine that feeds a belt
//! places products on it as it runs, so a stopped belt receives none and a faster belt carries
//! them further apart. The pitch is the one that gives the model's rate at the belt's nominal
//! speed.
//!
//! The images overlap, so a product is usually seen in two of them (the tracking buffer queues it
//! once); each sighting is missed with a seeded probability, and its position carries a seeded
//! measurement error. What the camera reports is what a vision system would: a detection with the
//! latched count, never the product's true place.

use crate::belt::{BeltPoint, EncoderCount};
use crate::items::Detection;
use crate::rng::SplitMix64;
use thiserror::Error;

/// How products arrive and how the camera sees them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Mean arrival rate at the belt's nominal speed [items/min].
    pub items_per_min: f64,
    /// Spread of the landing places about the regular pitch, as a fraction of it (0: a product
    /// every pitch exactly; 1: uniform over the whole pitch).
    pub spacing_jitter: f64,
    /// Products land within ±this of the belt's centre line [m].
    pub across_spread_m: f64,
    /// Height of the products' tops above the belt [m].
    pub item_height_m: f64,
    /// The camera's field of view along the belt, from and to [m of the belt frame].
    pub view_from_m: f64,
    pub view_to_m: f64,
    /// Belt travel between two images [m]; less than the view's length, so images overlap.
    pub trigger_every_m: f64,
    /// Probability that one sighting of a product in one image is missed.
    pub miss_rate: f64,
    /// Standard deviation of the measured position, along and across [m].
    pub position_noise_m: f64,
}

/// Why a camera model was refused: the field, its value and what is allowed.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value} is not allowed (allowed: {allowed})")]
pub struct CameraError {
    pub field: &'static str,
    pub value: f64,
    pub allowed: &'static str,
}

impl CameraModel {
    /// Highest arrival rate accepted [items/min].
    pub const RATE_MAX_PER_MIN: f64 = 1000.0;

    /// The checks of every field; the first breach is returned.
    pub fn validate(&self) -> Result<(), CameraError> {
        let check = |field, value: f64, ok: bool, allowed| match ok && value.is_finite() {
            true => Ok(()),
            false => Err(CameraError {
                field,
                value,
                allowed,
            }),
        };
        let m = self;
        check(
            "items_per_min",
            m.items_per_min,
            m.items_per_min > 0.0 && m.items_per_min <= Self::RATE_MAX_PER_MIN,
            "0 < items_per_min <= 1000",
        )?;
        check(
            "spacing_jitter",
            m.spacing_jitter,
            (0.0..=1.0).contains(&m.spacing_jitter),
            "0 <= spacing_jitter <= 1",
        )?;
        check(
            "across_spread_m",
            m.across_spread_m,
            (0.0..=5.0).contains(&m.across_spread_m),
            "0 <= across_spread_m <= 5",
        )?;
        check(
            "item_height_m",
            m.item_height_m,
            (0.0..=1.0).contains(&m.item_height_m),
            "0 <= item_height_m <= 1",
        )?;
        check(
            "view_from_m",
            m.view_from_m,
            m.view_from_m.abs() <= 100.0,
            "|view_from_m| <= 100",
        )?;
        check(
            "view_to_m",
            m.view_to_m,
            m.view_to_m > m.view_from_m && m.view_to_m - m.view_from_m <= 10.0,
            "view_from_m < view_to_m <= view_from_m + 10",
        )?;
        check(
            "trigger_every_m",
            m.trigger_every_m,
            m.trigger_every_m > 0.0 && m.trigger_every_m < m.view_to_m - m.view_from_m,
            "0 < trigger_every_m < the view's length (view_to_m - view_from_m)",
        )?;
        check(
            "miss_rate",
            m.miss_rate,
            (0.0..1.0).contains(&m.miss_rate),
            "0 <= miss_rate < 1",
        )?;
        check(
            "position_noise_m",
            m.position_noise_m,
            (0.0..=0.05).contains(&m.position_noise_m),
            "0 <= position_noise_m <= 0.05",
        )
    }
}

/// A product on the simulated belt: where it is in belt-fixed terms.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Product {
    id: u64,
    /// Belt travel [m] at which the product was at along = 0 (it landed there).
    landed_at_travel_m: f64,
    across_m: f64,
    yaw_rad: f64,
}

/// Purpose code of the camera's generator stream (`SplitMix64::stream`).
const CAMERA_STREAM: u64 = 0xCA3E;

/// The simulated products and camera of one belt.
#[derive(Debug, Clone)]
pub struct CameraSim {
    model: CameraModel,
    conveyor: u16,
    camera: u16,
    counts_per_m: f64,
    rng: SplitMix64,
    products: Vec<Product>,
    next_id: u64,
    pitch_m: f64,
    next_landing_m: f64,
    slot: u64,
    next_trigger_m: f64,
    start: EncoderCount,
    missed: u64,
}

impl CameraSim {
    /// The camera `camera` over belt `conveyor` (its encoder `counts_per_m`, reading `start` at
    /// time 0, its nominal speed `nominal_mps`), `model` already validated; `seed` draws
    /// landings, places, misses and noise.
    pub fn new(
        model: CameraModel,
        conveyor: u16,
        camera: u16,
        counts_per_m: f64,
        nominal_mps: f64,
        seed: u64,
        start: EncoderCount,
    ) -> CameraSim {
        let mut sim = CameraSim {
            model,
            conveyor,
            camera,
            counts_per_m,
            rng: SplitMix64::stream(seed, CAMERA_STREAM),
            products: Vec::with_capacity(64),
            next_id: 1,
            // A belt with no nominal speed is fed nothing.
            pitch_m: match nominal_mps > 0.0 {
                true => nominal_mps * 60.0 / model.items_per_min,
                false => f64::INFINITY,
            },
            next_landing_m: 0.0,
            slot: 0,
            next_trigger_m: 0.0,
            start,
            missed: 0,
        };
        sim.next_landing_m = sim.landing_in_slot(0);
        sim
    }

    /// Products landed so far.
    pub fn landed(&self) -> u64 {
        self.next_id - 1
    }

    /// Sightings missed so far (the model's miss rate).
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// Products land one per slot of the pitch, at a jittered place within it, so the pitch is
    /// the model's exactly over any long run and two products never swap order.
    fn landing_in_slot(&mut self, slot: u64) -> f64 {
        let jitter = self.model.spacing_jitter * self.rng.between(-0.5, 0.5);
        (slot as f64 + 0.5 + jitter) * self.pitch_m
    }

    /// Advances to the belt's count `count`: takes an image at each trigger the belt has run
    /// past since the last call, each latched at the trigger's own count (as an
    /// encoder-triggered camera latches it), and hands each sighting to `seen` (image by image,
    /// in order along the belt, upstream first); lands the products due by then. What is seen
    /// depends on the counts alone, not on how often this is called.
    pub fn advance(&mut self, count: EncoderCount, mut seen: impl FnMut(Detection)) {
        let travel_m = count.since(self.start) as f64 / self.counts_per_m;
        while self.next_trigger_m <= travel_m {
            let at_m = self.next_trigger_m;
            self.land_until(at_m);
            let latched = self
                .start
                .advanced((at_m * self.counts_per_m).round() as i64);
            self.image(at_m, latched, &mut seen);
            self.next_trigger_m += self.model.trigger_every_m;
        }
        self.land_until(travel_m);
    }

    /// Lands the products due by belt travel `travel_m`.
    fn land_until(&mut self, travel_m: f64) {
        while self.next_landing_m <= travel_m {
            let half = self.model.across_spread_m;
            let product = Product {
                id: self.next_id,
                landed_at_travel_m: self.next_landing_m,
                across_m: self.rng.between(-half, half),
                yaw_rad: self
                    .rng
                    .between(-std::f64::consts::PI, std::f64::consts::PI),
            };
            self.products.push(product);
            self.next_id += 1;
            self.slot += 1;
            self.next_landing_m = self.landing_in_slot(self.slot);
        }
    }

    /// One image at belt travel `travel_m`, the count `latched`.
    fn image(&mut self, travel_m: f64, latched: EncoderCount, seen: &mut impl FnMut(Detection)) {
        let (from, to) = (self.model.view_from_m, self.model.view_to_m);
        let noise = self.model.position_noise_m;
        // Past the view: never seen again by this camera.
        self.products
            .retain(|p| travel_m - p.landed_at_travel_m <= to);
        for i in (0..self.products.len()).rev() {
            let p = self.products[i];
            let along_m = travel_m - p.landed_at_travel_m;
            if along_m < from {
                continue;
            }
            let missed = self.rng.chance(self.model.miss_rate);
            let (e_along, e_across) = (noise * self.rng.normal(), noise * self.rng.normal());
            if missed {
                self.missed += 1;
                continue;
            }
            seen(Detection {
                id: p.id,
                conveyor: self.conveyor,
                camera: self.camera,
                at_latch: BeltPoint {
                    along_m: along_m + e_along,
                    across_m: p.across_m + e_across,
                    height_m: self.model.item_height_m,
                },
                yaw_rad: Some(p.yaw_rad),
                latched,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belt::Belt;
    use crate::items::{DuplicateRule, LatchWindow, TrackingBuffer};

    const MODEL: CameraModel = CameraModel {
        items_per_min: 60.0,
        spacing_jitter: 0.5,
        across_spread_m: 0.1,
        item_height_m: 0.03,
        view_from_m: 0.0,
        view_to_m: 0.3,
        trigger_every_m: 0.2,
        miss_rate: 0.0,
        position_noise_m: 0.0005,
    };

    /// A belt at 0.5 m/s for `seconds`, every sighting offered to a tracking buffer.
    fn watch(model: CameraModel, seed: u64, seconds: f64) -> (CameraSim, TrackingBuffer, u64) {
        let counts_per_m = 10_000.0;
        let belt = Belt::new([-0.8, 0.0, -1.05], [1.0, 0.0], counts_per_m, 0.4).unwrap();
        let mut buffer = TrackingBuffer::new(
            vec![belt],
            1024,
            DuplicateRule { tolerance_m: 0.01 },
            LatchWindow {
                ahead_m: 0.0,
                behind_m: 1.0,
            },
            0.2,
        );
        let start = EncoderCount(7);
        let mut cam = CameraSim::new(model, 0, 1, counts_per_m, 0.5, seed, start);
        let ts = 0.0005;
        let mut sightings = 0;
        for k in 1..=(seconds / ts) as u64 {
            let t = k as f64 * ts;
            let count = start.advanced((0.5 * t * counts_per_m).floor() as i64);
            cam.advance(count, |d| {
                sightings += 1;
                buffer.offer(&d, &[count]).unwrap();
            });
        }
        (cam, buffer, sightings)
    }

    #[test]
    fn overlapping_images_see_most_products_twice_and_the_buffer_queues_each_once() {
        let (cam, buffer, sightings) = watch(MODEL, 1, 60.0);
        // 60 items/min for a minute; the last few have not reached the camera's view end.
        assert!((59..=60).contains(&cam.landed()), "{}", cam.landed());
        let queued = buffer.queued();
        assert!(queued + 2 >= cam.landed(), "{queued} of {}", cam.landed());
        assert!(
            buffer.duplicated() > queued / 3,
            "images overlap by a third"
        );
        assert_eq!(sightings, queued + buffer.duplicated());
        // Every queued item is where its product is, within the noise.
        for item in buffer.items() {
            assert!(item.at_latch.across_m.abs() <= 0.1 + 0.003);
        }
    }

    #[test]
    fn a_miss_rate_loses_sightings_not_items_seen_twice() {
        let lossy = CameraModel {
            miss_rate: 0.2,
            ..MODEL
        };
        let (_, clean, _) = watch(MODEL, 2, 60.0);
        let (_, lossy, _) = watch(lossy, 2, 60.0);
        assert!(lossy.duplicated() < clean.duplicated());
        assert!(lossy.queued() >= clean.queued() * 8 / 10);
    }

    #[test]
    fn a_seed_repeats_its_products() {
        let (_, a, _) = watch(MODEL, 5, 10.0);
        let (_, b, _) = watch(MODEL, 5, 10.0);
        let (_, c, _) = watch(MODEL, 6, 10.0);
        assert_eq!(a.items(), b.items());
        assert_ne!(a.items(), c.items());
    }

    #[test]
    fn a_bad_model_names_its_field() {
        let m = CameraModel {
            trigger_every_m: 0.3,
            ..MODEL
        };
        let e = m.validate().unwrap_err();
        assert_eq!(e.field, "trigger_every_m");
        assert!(MODEL.validate().is_ok());
        let m = CameraModel {
            miss_rate: f64::NAN,
            ..MODEL
        };
        assert_eq!(m.validate().unwrap_err().field, "miss_rate");
    }

    #[test]
    fn duplicates_are_queued_once_even_with_noise() {
        let (_, buffer, _) = watch(MODEL, 3, 30.0);
        let mut ids: Vec<u64> = buffer.items().iter().map(|i| i.id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), buffer.items().len());
    }

    #[test]
    fn what_is_seen_depends_on_the_counts_not_on_how_often_they_are_read() {
        let start = EncoderCount(u32::MAX - 5_000);
        let run = |every: u64| {
            let mut cam = CameraSim::new(MODEL, 0, 0, 10_000.0, 0.5, 3, start);
            let mut seen = Vec::new();
            for k in (0..400_000u64).step_by(every as usize) {
                cam.advance(start.advanced((k / 4) as i64), |d| seen.push(d));
            }
            cam.advance(start.advanced(100_000), |d| seen.push(d));
            seen
        };
        let each_cycle = run(1);
        assert!(each_cycle.len() > 10, "{}", each_cycle.len());
        assert_eq!(each_cycle, run(97));
        // Every image is latched at its trigger: a multiple of trigger_every_m from the start.
        for d in &each_cycle {
            assert_eq!(d.latched.since(start) % 2_000, 0, "{d:?}");
        }
    }
}
