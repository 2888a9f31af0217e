//! Drive units ↔ joint units: encoder counts (motor side, with a zero offset) ↔ rad, the
//! velocity unit of the drive's PDO profile (counts/s, or a fraction of a motor rpm) ↔ rad/s, the
//! profile's torque unit (per mille of the rated motor torque, or a fraction of it) ↔ joint N·m,
//! each through the gear ratio and the direction of `[[ethercat.drives]]`.

use delta_config::{DriveEntry, PdoProfile};
use std::f64::consts::TAU;
use thiserror::Error;

/// A value that does not fit the drive's object.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum UnitError {
    #[error("joint {joint}: {quantity} {value} is not finite")]
    NotFinite {
        joint: u8,
        quantity: &'static str,
        value: f64,
    },
    #[error("joint {joint}: {quantity} {value} is beyond the drive's range ±{limit}")]
    OutOfRange {
        joint: u8,
        quantity: &'static str,
        value: f64,
        limit: f64,
    },
}

/// The conversion of one drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    joint: u8,
    /// Counts per joint radian, signed by the direction.
    counts_per_rad: f64,
    zero_offset_counts: i64,
    /// Velocity units of 0x606C per joint rad/s, signed by the direction.
    velocity_units_per_radps: f64,
    /// Joint N·m per unit of 0x6071/0x6077, signed by the direction.
    nm_per_permille: f64,
}

impl Scaling {
    /// The conversion of drive `d` with its profile `p`.
    pub fn new(d: &DriveEntry, p: &PdoProfile) -> Self {
        let sign = d.direction.sign();
        let counts_per_rad = sign * f64::from(d.encoder_counts_per_rev) * d.gear_ratio / TAU;
        Self {
            joint: d.joint,
            counts_per_rad,
            zero_offset_counts: d.zero_offset_counts,
            velocity_units_per_radps: counts_per_rad
                / p.counts_per_s_per_velocity_unit(d.encoder_counts_per_rev),
            nm_per_permille: sign * d.gear_ratio * d.rated_torque_nm / 1000.0
                * p.torque_unit_permille,
        }
    }

    pub fn joint(&self) -> u8 {
        self.joint
    }

    /// One count in joint radians (the encoder's quantum).
    pub fn rad_per_count(&self) -> f64 {
        1.0 / self.counts_per_rad.abs()
    }

    /// One unit of 0x606C in joint rad/s.
    pub fn radps_per_velocity_unit(&self) -> f64 {
        1.0 / self.velocity_units_per_radps.abs()
    }

    /// One unit of torque (‰ with the built-in profiles) in joint N·m.
    pub fn nm_per_permille(&self) -> f64 {
        self.nm_per_permille.abs()
    }

    /// Position actual value 0x6064 → joint angle [rad].
    pub fn position_rad(&self, counts: i32) -> f64 {
        (i64::from(counts) - self.zero_offset_counts) as f64 / self.counts_per_rad
    }

    /// Joint angle → position counts (what an encoder reports there, rounded).
    pub fn position_counts(&self, q: f64) -> Result<i32, UnitError> {
        self.finite("position", q)?;
        let c = (q * self.counts_per_rad).round() + self.zero_offset_counts as f64;
        self.fit_i32("position", q, c, |lim| {
            (lim - self.zero_offset_counts as f64) / self.counts_per_rad.abs()
        })
    }

    /// Velocity actual value 0x606C [the profile's unit] → joint rate [rad/s].
    pub fn velocity_radps(&self, units: i32) -> f64 {
        f64::from(units) / self.velocity_units_per_radps
    }

    /// Joint rate → 0x606C in the profile's unit.
    pub fn velocity_counts(&self, qdot: f64) -> Result<i32, UnitError> {
        self.finite("velocity", qdot)?;
        let c = (qdot * self.velocity_units_per_radps).round();
        self.fit_i32("velocity", qdot, c, |lim| {
            lim / self.velocity_units_per_radps.abs()
        })
    }

    /// Joint torque [N·m] → target torque 0x6071 [‰ of rated, rounded].
    pub fn torque_permille(&self, tau: f64) -> Result<i16, UnitError> {
        self.finite("torque", tau)?;
        let p = (tau / self.nm_per_permille).round();
        let limit = f64::from(i16::MAX);
        if p.abs() > limit {
            return Err(UnitError::OutOfRange {
                joint: self.joint,
                quantity: "torque",
                value: tau,
                limit: limit * self.nm_per_permille.abs(),
            });
        }
        Ok(p as i16)
    }

    /// Torque 0x6071/0x6077 [‰] → joint torque [N·m].
    pub fn torque_nm(&self, permille: i16) -> f64 {
        f64::from(permille) * self.nm_per_permille
    }

    fn finite(&self, quantity: &'static str, v: f64) -> Result<(), UnitError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(UnitError::NotFinite {
                joint: self.joint,
                quantity,
                value: v,
            })
        }
    }

    fn fit_i32(
        &self,
        quantity: &'static str,
        value: f64,
        counts: f64,
        limit_in_units: impl Fn(f64) -> f64,
    ) -> Result<i32, UnitError> {
        if counts >= f64::from(i32::MIN) && counts <= f64::from(i32::MAX) {
            Ok(counts as i32)
        } else {
            Err(UnitError::OutOfRange {
                joint: self.joint,
                quantity,
                value,
                limit: limit_in_units(f64::from(i32::MAX)),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::ethercat_profile::{FIXED, FLEXIBLE};
    use delta_config::{DriveDirection, EthercatSection};

    fn drive(direction: DriveDirection, offset: i64) -> Scaling {
        let mut d = EthercatSection::shipped().drives[1].clone();
        d.direction = direction;
        d.zero_offset_counts = offset;
        Scaling::new(&d, &PdoProfile::builtin(FLEXIBLE).unwrap())
    }

    #[test]
    fn the_profile_sets_the_velocity_and_torque_units() {
        let d = EthercatSection::shipped().drives[0].clone();
        let mut p = PdoProfile::builtin(FIXED).unwrap();
        let s = Scaling::new(&d, &p);
        // 0.1 rpm at the motor is 1/200 rpm at the joint through gear 20.
        let one_unit = TAU / 60.0 / 200.0;
        assert!((s.velocity_radps(1) - one_unit).abs() < 1e-15);
        assert_eq!(s.velocity_counts(100.0 * one_unit).unwrap(), 100);
        assert_eq!(s.torque_permille(4.0).unwrap(), 100, "1 ‰ per unit");
        p.torque_unit_permille = 0.1;
        let s = Scaling::new(&d, &p);
        assert_eq!(s.torque_permille(4.0).unwrap(), 1000, "0.1 ‰ per unit");
        assert_eq!(s.torque_nm(1000), 4.0);
    }

    #[test]
    fn position_round_trips_within_one_count() {
        for dir in [DriveDirection::Positive, DriveDirection::Negative] {
            for offset in [0, 123_456, -98_765_432] {
                let s = drive(dir, offset);
                for q in [-1.3, -0.2, 0.0, 1e-7, 0.7, 1.57] {
                    let c = s.position_counts(q).unwrap();
                    assert!((s.position_rad(c) - q).abs() <= s.rad_per_count() / 2.0 + 1e-15);
                    // And counts → rad → counts is exact.
                    assert_eq!(s.position_counts(s.position_rad(c)).unwrap(), c);
                }
            }
        }
    }

    #[test]
    fn direction_and_offset() {
        let pos = drive(DriveDirection::Positive, 1000);
        let neg = drive(DriveDirection::Negative, 1000);
        assert_eq!(pos.position_counts(0.0).unwrap(), 1000);
        assert_eq!(neg.position_counts(0.0).unwrap(), 1000);
        let one_rev = (1u64 << 20) as f64 * 20.0;
        assert_eq!(
            pos.position_counts(TAU).unwrap(),
            1000 + one_rev as i32,
            "a joint revolution is gear · counts"
        );
        assert_eq!(neg.position_counts(TAU).unwrap(), 1000 - one_rev as i32);
        assert_eq!(
            pos.torque_permille(4.0).unwrap(),
            100,
            "4 N·m = 100 ‰ of 20 · 2 N·m"
        );
        assert_eq!(neg.torque_permille(4.0).unwrap(), -100);
        assert_eq!(neg.torque_nm(-100), 4.0);
        assert_eq!(
            pos.velocity_counts(1.0).unwrap(),
            (one_rev / TAU).round() as i32
        );
        assert_eq!(
            neg.velocity_radps(neg.velocity_counts(1.0).unwrap()),
            1.0 * {
                let c = (one_rev / TAU).round();
                c / (one_rev / TAU)
            }
        );
    }

    #[test]
    fn torque_round_trips_within_half_a_permille() {
        for dir in [DriveDirection::Positive, DriveDirection::Negative] {
            let s = drive(dir, 0);
            for tau in [-100.0, -33.3, -0.01, 0.0, 0.021, 17.5, 100.0] {
                let p = s.torque_permille(tau).unwrap();
                assert!((s.torque_nm(p) - tau).abs() <= s.nm_per_permille() / 2.0 + 1e-12);
                assert_eq!(s.torque_permille(s.torque_nm(p)).unwrap(), p);
            }
        }
    }

    #[test]
    fn range_errors() {
        let s = drive(DriveDirection::Positive, 0);
        let e = s.torque_permille(2000.0).unwrap_err();
        assert!(
            matches!(
                e,
                UnitError::OutOfRange {
                    quantity: "torque",
                    ..
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string().contains("beyond the drive's range ±1310.68"),
            "{e}"
        );
        assert!(matches!(
            s.torque_permille(f64::NAN),
            Err(UnitError::NotFinite { .. })
        ));
        // ±102 joint revolutions fit INT32 at 2^20 · 20 counts per revolution; 200 do not.
        assert!(s.position_counts(100.0 * TAU).is_ok());
        assert!(s.position_counts(200.0 * TAU).is_err());
        let near_max = drive(DriveDirection::Positive, i64::from(i32::MAX) - 10);
        assert!(near_max.position_counts(0.0).is_ok());
        assert!(near_max.position_counts(1.0).is_err());
        assert!(s.velocity_counts(f64::INFINITY).is_err());
        assert!(s.velocity_counts(1e6).is_err());
    }
}
