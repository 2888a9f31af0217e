//! The simulated belt of one `[[conveyors]]` entry, as every process that stands in for a real
//! belt runs it (the emulated drive of `delta-ecat-sim` that reads a belt encoder): the speed
//! profile of `[conveyors.sim]` (a conveyor without one stands still), the encoder at 0 when the
//! simulation starts, one cycle per step, and one seeded stream per belt, so that two belts of
//! one seed do not vary alike. `delta-sim-io` runs its belts by the same rule (its
//! `--belt-seed`).

use crate::conveyor::ConveyorSection;
use delta_conveyor::{BeltMotion, EncoderCount, MotionError, SpeedProfile};

/// The seed of the simulated belts unless told otherwise (`--belt-seed`).
pub const DEFAULT_BELT_SEED: u64 = 1;

/// The seed of the belt of the conveyor at `index` (`[[conveyors]]` order) in a run of `seed`.
pub fn belt_seed(seed: u64, index: usize) -> u64 {
    seed.wrapping_add(index as u64)
}

impl ConveyorSection {
    /// The speed profile its simulated belt runs: `[conveyors.sim]`'s, or standing still.
    pub fn sim_profile(&self) -> SpeedProfile {
        match &self.sim {
            Some(sim) => sim.profile(),
            None => SpeedProfile::standing(),
        }
    }

    /// Its simulated belt as the conveyor at `index` of the cell, stepped every `period_s`, in a
    /// run of `seed`. The profile of a loaded configuration is valid; one that is not is the
    /// error.
    pub fn simulated_belt(
        &self,
        index: usize,
        period_s: f64,
        seed: u64,
    ) -> Result<BeltMotion, MotionError> {
        let profile = self.sim_profile();
        profile.validate()?;
        Ok(BeltMotion::new(
            profile,
            self.counts_per_m,
            period_s,
            belt_seed(seed, index),
            EncoderCount(0),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_belt_runs_its_profile_from_0_and_its_seed_is_its_own() {
        let c = ConveyorSection::shipped();
        let period = 0.0005;
        let mut a = c.simulated_belt(0, period, DEFAULT_BELT_SEED).unwrap();
        let mut b = c.simulated_belt(1, period, DEFAULT_BELT_SEED).unwrap();
        let mut again = c.simulated_belt(0, period, DEFAULT_BELT_SEED).unwrap();
        assert_eq!(a.count(), EncoderCount(0));
        // 7 s: not a whole period of the shipped 10 s sine, over which two phases travel alike.
        for _ in 0..14_000 {
            a.step();
            b.step();
            again.step();
        }
        assert_eq!(a.count(), again.count(), "the same seed, the same belt");
        assert_ne!(a.count(), b.count(), "another belt, another stream");
        // 7 s at 0.5 m/s ± 5 %, 100 000 counts per metre (less the start from rest).
        let travelled = f64::from(a.count().0) / c.counts_per_m;
        assert!((3.2..=3.7).contains(&travelled), "{travelled} m");
        let mut standing = c.clone();
        standing.sim = None;
        let mut s = standing.simulated_belt(0, period, 3).unwrap();
        for _ in 0..1000 {
            s.step();
        }
        assert_eq!(s.count(), EncoderCount(0));
        let mut bad = c;
        if let Some(sim) = bad.sim.as_mut() {
            sim.nominal_mps = 9.0;
        }
        assert_eq!(
            bad.simulated_belt(0, period, 1).unwrap_err().field,
            "nominal_mps"
        );
    }
}
