//! The belt of a simulated cell: a nominal speed with a seeded variation, scripted stops and
//! restarts, a bounded acceleration (a real belt does not stop in a cycle), and an encoder that
//! counts whole counts of the travel.

use crate::belt::EncoderCount;
use crate::rng::SplitMix64;
use thiserror::Error;

/// How the speed varies about the nominal one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Variation {
    /// Always the nominal speed.
    Steady,
    /// `nominal · (1 + fraction · sin(2π t / period_s + φ))`, φ drawn from the seed.
    Sine { fraction: f64, period_s: f64 },
    /// `nominal · (1 + w(t))`: w an Ornstein–Uhlenbeck walk of time constant `time_constant_s`
    /// whose standard deviation is `fraction / 2`, kept within ±`fraction`.
    RandomWalk { fraction: f64, time_constant_s: f64 },
}

/// The belt's drive is stopped from `at_s` for `for_s` seconds (then restarts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeltStop {
    pub at_s: f64,
    pub for_s: f64,
}

/// What the simulated belt does.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedProfile {
    /// Speed with no variation [m/s].
    pub nominal_mps: f64,
    pub variation: Variation,
    /// Highest acceleration of the belt, at stops, restarts and in the variation [m/s²].
    pub accel_mps2: f64,
    /// In time order, none overlapping the next.
    pub stops: Vec<BeltStop>,
}

/// Why a speed profile was refused: the field, its value and what is allowed.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value} is not allowed (allowed: {allowed})")]
pub struct MotionError {
    pub field: String,
    pub value: String,
    pub allowed: &'static str,
}

impl SpeedProfile {
    /// Fastest belt accepted [m/s].
    pub const SPEED_MAX_MPS: f64 = 5.0;
    /// Largest variation, as a fraction of the nominal speed.
    pub const FRACTION_MAX: f64 = 0.5;
    /// Most scripted stops.
    pub const STOPS_MAX: usize = 1000;

    /// A belt whose drive is off: it never moves.
    pub fn standing() -> SpeedProfile {
        SpeedProfile {
            nominal_mps: 0.0,
            variation: Variation::Steady,
            accel_mps2: 1.0,
            stops: Vec::new(),
        }
    }

    /// The checks of every field; the first breach is returned.
    pub fn validate(&self) -> Result<(), MotionError> {
        fn bad(field: impl Into<String>, value: f64, allowed: &'static str) -> MotionError {
            MotionError {
                field: field.into(),
                value: value.to_string(),
                allowed,
            }
        }
        let v = self.nominal_mps;
        if !(v.is_finite() && (0.0..=Self::SPEED_MAX_MPS).contains(&v)) {
            return Err(bad("nominal_mps", v, "0 <= nominal_mps <= 5"));
        }
        let a = self.accel_mps2;
        if !(a.is_finite() && a > 0.0 && a <= 100.0) {
            return Err(bad("accel_mps2", a, "0 < accel_mps2 <= 100"));
        }
        let (fraction, time) = match self.variation {
            Variation::Steady => (0.0, 1.0),
            Variation::Sine { fraction, period_s } => (fraction, period_s),
            Variation::RandomWalk {
                fraction,
                time_constant_s,
            } => (fraction, time_constant_s),
        };
        if !(fraction.is_finite() && (0.0..=Self::FRACTION_MAX).contains(&fraction)) {
            return Err(bad("variation.fraction", fraction, "0 <= fraction <= 0.5"));
        }
        if !(time.is_finite() && (0.01..=3600.0).contains(&time)) {
            let field = match self.variation {
                Variation::RandomWalk { .. } => "variation.time_constant_s",
                _ => "variation.period_s",
            };
            return Err(bad(field, time, "0.01 <= s <= 3600"));
        }
        if self.stops.len() > Self::STOPS_MAX {
            return Err(bad("stops", self.stops.len() as f64, "at most 1000 stops"));
        }
        let mut free_from = 0.0;
        for (i, s) in self.stops.iter().enumerate() {
            if !(s.at_s.is_finite() && s.at_s >= free_from) {
                return Err(bad(
                    format!("stops[{i}].at_s"),
                    s.at_s,
                    "finite, >= 0 and after the end of the stop before",
                ));
            }
            if !(s.for_s.is_finite() && s.for_s > 0.0 && s.for_s <= 86_400.0) {
                return Err(bad(
                    format!("stops[{i}].for_s"),
                    s.for_s,
                    "0 < for_s <= 86400",
                ));
            }
            free_from = s.at_s + s.for_s;
        }
        Ok(())
    }
}

/// Purpose code of the belt's generator stream (`SplitMix64::stream`).
const BELT_STREAM: u64 = 0xBE17;

/// A simulated belt, stepped once a cycle.
#[derive(Debug, Clone)]
pub struct BeltMotion {
    profile: SpeedProfile,
    counts_per_m: f64,
    period_s: f64,
    rng: SplitMix64,
    phase: f64,
    cycle: u64,
    walk: f64,
    speed_mps: f64,
    position_m: f64,
    start: EncoderCount,
    next_stop: usize,
}

impl BeltMotion {
    /// A belt running `profile` (already validated), its encoder at `start` at time 0, stepped
    /// every `period_s`; `seed` draws the variation.
    pub fn new(
        profile: SpeedProfile,
        counts_per_m: f64,
        period_s: f64,
        seed: u64,
        start: EncoderCount,
    ) -> BeltMotion {
        let mut rng = SplitMix64::stream(seed, BELT_STREAM);
        let phase = rng.between(0.0, std::f64::consts::TAU);
        let mut belt = BeltMotion {
            profile,
            counts_per_m,
            period_s,
            rng,
            phase,
            cycle: 0,
            walk: 0.0,
            speed_mps: 0.0,
            position_m: 0.0,
            start,
            next_stop: 0,
        };
        belt.speed_mps = belt.target_speed(0.0);
        belt
    }

    /// Time since the start [s].
    pub fn time_s(&self) -> f64 {
        self.cycle as f64 * self.period_s
    }

    /// The belt's speed now [m/s].
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// The belt's travel since the start, not quantised [m]: the truth a test holds the encoder to.
    pub fn position_m(&self) -> f64 {
        self.position_m
    }

    /// The encoder's count now: the whole counts of the travel.
    pub fn count(&self) -> EncoderCount {
        self.start
            .advanced((self.position_m * self.counts_per_m).floor() as i64)
    }

    fn stopped_at(&mut self, t: f64) -> bool {
        while let Some(s) = self.profile.stops.get(self.next_stop) {
            if t < s.at_s {
                return false;
            }
            if t < s.at_s + s.for_s {
                return true;
            }
            self.next_stop += 1;
        }
        false
    }

    fn target_speed(&mut self, t: f64) -> f64 {
        if self.stopped_at(t) {
            return 0.0;
        }
        let factor = match self.profile.variation {
            Variation::Steady => 1.0,
            Variation::Sine { fraction, period_s } => {
                1.0 + fraction * (std::f64::consts::TAU * t / period_s + self.phase).sin()
            }
            Variation::RandomWalk { .. } => 1.0 + self.walk,
        };
        self.profile.nominal_mps * factor
    }

    fn step_walk(&mut self) {
        if let Variation::RandomWalk {
            fraction,
            time_constant_s,
        } = self.profile.variation
        {
            let sigma = 0.5 * fraction;
            let a = (-self.period_s / time_constant_s).exp();
            let w = a * self.walk + sigma * (1.0 - a * a).sqrt() * self.rng.normal();
            // Reflect at the bounds: the walk stays a walk, within the profile's ± fraction.
            self.walk = if w > fraction {
                2.0 * fraction - w
            } else if w < -fraction {
                -2.0 * fraction - w
            } else {
                w
            }
            .clamp(-fraction, fraction);
        }
    }

    /// One period on: the belt's speed moves toward its target at most by the acceleration
    /// limit, and its travel integrates the speed (trapezoidal). Returns the new count.
    pub fn step(&mut self) -> EncoderCount {
        self.cycle += 1;
        self.step_walk();
        let target = self.target_speed(self.time_s());
        let dv = self.profile.accel_mps2 * self.period_s;
        let before = self.speed_mps;
        self.speed_mps = target.clamp(before - dv, before + dv);
        self.position_m += 0.5 * (before + self.speed_mps) * self.period_s;
        self.count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TS: f64 = 0.0005;

    fn profile(variation: Variation, stops: Vec<BeltStop>) -> SpeedProfile {
        SpeedProfile {
            nominal_mps: 0.5,
            variation,
            accel_mps2: 2.0,
            stops,
        }
    }

    fn run(p: &SpeedProfile, seed: u64, seconds: f64) -> (BeltMotion, f64, f64) {
        let mut b = BeltMotion::new(p.clone(), 100_000.0, TS, seed, EncoderCount(u32::MAX - 5));
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for _ in 0..(seconds / TS).round() as usize {
            b.step();
            lo = lo.min(b.speed_mps());
            hi = hi.max(b.speed_mps());
        }
        (b, lo, hi)
    }

    #[test]
    fn the_encoder_counts_the_travel_through_its_wrap() {
        let (b, lo, hi) = run(&profile(Variation::Steady, vec![]), 1, 2.0);
        assert_eq!((lo, hi), (0.5, 0.5));
        assert!((b.position_m() - 1.0).abs() < 1e-9);
        let counts = b.count().since(EncoderCount(u32::MAX - 5));
        assert!((counts - 100_000).abs() <= 1, "{counts}");
    }

    #[test]
    fn the_variation_stays_within_its_band_and_uses_it() {
        for v in [
            Variation::Sine {
                fraction: 0.05,
                period_s: 2.0,
            },
            Variation::RandomWalk {
                fraction: 0.05,
                time_constant_s: 0.5,
            },
        ] {
            let (_, lo, hi) = run(&profile(v, vec![]), 9, 20.0);
            assert!(
                lo >= 0.475 - 1e-12 && hi <= 0.525 + 1e-12,
                "{v:?}: {lo}..{hi}"
            );
            assert!(hi - lo > 0.03, "{v:?} hardly varies: {lo}..{hi}");
        }
    }

    #[test]
    fn a_seed_repeats_its_belt_and_another_seed_does_not() {
        let p = profile(
            Variation::RandomWalk {
                fraction: 0.05,
                time_constant_s: 0.5,
            },
            vec![],
        );
        let (a, ..) = run(&p, 3, 1.0);
        let (b, ..) = run(&p, 3, 1.0);
        let (c, ..) = run(&p, 4, 1.0);
        assert_eq!(a.position_m().to_bits(), b.position_m().to_bits());
        assert_ne!(a.count(), c.count());
    }

    #[test]
    fn a_stop_brakes_at_the_acceleration_limit_holds_and_restarts() {
        let stop = BeltStop {
            at_s: 1.0,
            for_s: 1.0,
        };
        let p = profile(Variation::Steady, vec![stop]);
        let mut b = BeltMotion::new(p, 100_000.0, TS, 0, EncoderCount(0));
        let at = |b: &mut BeltMotion, t: f64| {
            while b.time_s() < t - 1e-9 {
                b.step();
            }
            (b.speed_mps(), b.count())
        };
        assert_eq!(at(&mut b, 0.99).0, 0.5);
        // 0.5 m/s at 2 m/s² brakes in 0.25 s (one cycle's step of 1 mm/s either way).
        assert!((at(&mut b, 1.125).0 - 0.25).abs() <= 0.001 + 1e-12);
        let (v, held) = at(&mut b, 1.3);
        assert_eq!(v, 0.0);
        assert_eq!(at(&mut b, 1.99).1, held, "a stopped belt does not count");
        assert!((at(&mut b, 2.25).0 - 0.5).abs() <= 0.001 + 1e-12);
    }

    #[test]
    fn a_bad_profile_names_its_field() {
        let mut p = profile(Variation::Steady, vec![]);
        p.nominal_mps = f64::NAN;
        assert_eq!(p.validate().unwrap_err().field, "nominal_mps");
        let p = profile(
            Variation::Sine {
                fraction: 0.8,
                period_s: 1.0,
            },
            vec![],
        );
        assert_eq!(p.validate().unwrap_err().field, "variation.fraction");
        let p = profile(
            Variation::Steady,
            vec![
                BeltStop {
                    at_s: 2.0,
                    for_s: 1.0,
                },
                BeltStop {
                    at_s: 2.5,
                    for_s: 1.0,
                },
            ],
        );
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "stops[1].at_s");
        assert!(
            e.to_string().contains("after the end of the stop before"),
            "{e}"
        );
        assert!(profile(Variation::Steady, vec![]).validate().is_ok());
    }
}
