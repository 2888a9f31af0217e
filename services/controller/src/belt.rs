//! Riding a conveyor. A planner plans a pick on a moving belt on its forecast of the belt (the
//! count and speed it expects at each cycle, `BeltRide`); the belt then runs as it does, faster,
//! slower, or not at all. The controller moves each riding setpoint by the difference between the
//! belt as measured in the same cycle's state and the forecast, `weight` of it
//! (docs/CONTROL.md §5.1.1):
//!
//! ```text
//! Δs  = (count(k) − ride.count) / counts_per_m        measured minus forecast travel [m]
//! Δṡ  = v(k) − ride.speed_mps                          measured minus forecast speed [m/s]
//! p'  = FK(q_ref) + w · Δs · d                         d: the belt's direction of travel
//! ṗ'  = J(q_ref) q̇_ref + (w · Δṡ + ẇ · Δs) · d
//! q'  = IK(p'),  q̇' = J(q')⁻¹ ṗ',  q̈' = q̈_ref
//! ```
//!
//! The position is exact (inverse kinematics of the shifted point); the velocity maps the shifted
//! platform velocity through the Jacobian at the shifted pose; the acceleration is the plan's
//! (the belt's own acceleration and the Jacobian's change over the shift are left to the law's
//! feedback: both are small beside the pick's own acceleration). A setpoint that does not ride
//! (`weight = ẇ = 0`) is used as planned, at no cost.

use delta_conveyor::{Belt, EncoderCount, SpeedEstimator};
use delta_protocol::{BeltRide, CONVEYORS_MAX, JointState};
use delta_robot::{DeltaKinematics, JointReference, KinematicsError, Vector3};
use thiserror::Error;

/// The conveyors' counts one state carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BeltCounts {
    pub counts: [u32; CONVEYORS_MAX],
    /// How many of `counts` were read.
    pub belts: u32,
}

impl BeltCounts {
    /// No conveyor read.
    pub const NONE: BeltCounts = BeltCounts {
        counts: [0; CONVEYORS_MAX],
        belts: 0,
    };

    pub fn of(state: &JointState) -> BeltCounts {
        BeltCounts {
            counts: state.belt_counts,
            belts: state.belts,
        }
    }
}

/// Why a riding setpoint could not be moved with its belt.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum RideError {
    #[error(
        "a setpoint rides conveyor {conveyor}, but the state carries {belts} belt counts (is the \
         I/O process reading that conveyor's encoder?)"
    )]
    NotMeasured { conveyor: u32, belts: u32 },
    #[error(
        "a setpoint rides conveyor {conveyor}, but the controller's configuration has {configured} \
         [[conveyors]]"
    )]
    UnknownConveyor { conveyor: u32, configured: u32 },
    #[error("the setpoint moved {shift_m:.4} m with the belt is out of reach: {source}")]
    OutOfReach {
        shift_m: f64,
        #[source]
        source: KinematicsError,
    },
}

/// The belts as the controller follows them: each one's direction and scale from the
/// configuration, and its speed from the counts of the last cycles. Allocation-free after
/// construction.
#[derive(Debug, Clone)]
pub struct BeltFollower {
    /// Direction of travel in the base frame, and encoder counts per metre.
    frames: [(Vector3<f64>, f64); CONVEYORS_MAX],
    configured: u32,
    speeds: [SpeedEstimator; CONVEYORS_MAX],
    latest: BeltCounts,
}

impl BeltFollower {
    /// The belts of `[[conveyors]]`, in order; past [`CONVEYORS_MAX`] (which the configuration
    /// refuses) they are not followed.
    pub fn new(belts: &[Belt]) -> BeltFollower {
        let mut frames = [(Vector3::zeros(), 1.0); CONVEYORS_MAX];
        for (frame, belt) in frames.iter_mut().zip(belts) {
            *frame = (belt.along(), belt.counts_per_m());
        }
        BeltFollower {
            frames,
            // At most CONVEYORS_MAX = 4: fits a u32.
            configured: belts.len().min(CONVEYORS_MAX) as u32,
            speeds: std::array::from_fn(|i| SpeedEstimator::new(frames[i].1)),
            latest: BeltCounts::NONE,
        }
    }

    /// A cell without conveyors.
    pub fn none() -> BeltFollower {
        BeltFollower::new(&[])
    }

    /// Takes the counts of the state of time `time_s` (its cycle times the period).
    pub fn observe(&mut self, time_s: f64, counts: &BeltCounts) {
        let read = (counts.belts.min(self.configured) as usize).min(CONVEYORS_MAX);
        for (speed, count) in self.speeds.iter_mut().zip(&counts.counts).take(read) {
            speed.push(time_s, EncoderCount(*count));
        }
        self.latest = *counts;
    }

    /// `reference` moved with its belt as `ride` says, on the counts last observed.
    pub fn ride(
        &self,
        kinematics: &DeltaKinematics,
        reference: &JointReference,
        ride: &BeltRide,
    ) -> Result<JointReference, RideError> {
        if !ride.rides() {
            return Ok(*reference);
        }
        let conveyor = ride.conveyor;
        if conveyor >= self.configured {
            return Err(RideError::UnknownConveyor {
                conveyor,
                configured: self.configured,
            });
        }
        if conveyor >= self.latest.belts {
            return Err(RideError::NotMeasured {
                conveyor,
                belts: self.latest.belts,
            });
        }
        let i = conveyor as usize;
        let (along, counts_per_m) = self.frames[i];
        let measured = EncoderCount(self.latest.counts[i]);
        let ds = measured.since(EncoderCount(ride.count)) as f64 / counts_per_m;
        let dv = self.speeds[i].speed_mps() - ride.speed_mps;
        let shift = along * (ride.weight * ds);
        let out_of_reach = |source| RideError::OutOfReach {
            shift_m: ride.weight * ds,
            source,
        };
        let p_ref = kinematics.fk(&reference.q).map_err(out_of_reach)?;
        let at_ref = kinematics
            .terms_at(&reference.q, &p_ref)
            .map_err(out_of_reach)?;
        let p = p_ref + shift;
        let q = kinematics.ik(&p).map_err(out_of_reach)?;
        let at = kinematics.terms_at(&q, &p).map_err(out_of_reach)?;
        let pdot = at_ref.platform_velocity(&reference.qdot)
            + along * (ride.weight * dv + ride.weight_rate * ds);
        Ok(JointReference {
            q,
            qdot: at.joint_rates(&pdot),
            qddot: reference.qddot,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_robot::Geometry;

    const CPM: f64 = 100_000.0;
    const TS: f64 = 0.0005;

    fn belt() -> Belt {
        Belt::new([-0.6, 0.0, -1.05], [1.0, 0.0], CPM, 0.4).unwrap()
    }

    fn kinematics() -> DeltaKinematics {
        DeltaKinematics::new(Geometry::RL5)
    }

    /// A reference at platform `p`, moving at `v` [m/s].
    fn reference_at(kin: &DeltaKinematics, p: Vector3<f64>, v: Vector3<f64>) -> JointReference {
        let q = kin.ik(&p).unwrap();
        let terms = kin.terms_at(&q, &p).unwrap();
        JointReference {
            q,
            qdot: terms.joint_rates(&v),
            qddot: Vector3::zeros(),
        }
    }

    /// A follower that saw the belt at 0.5 m/s for 40 cycles, ending at `count`.
    fn follower_at(count: u32) -> BeltFollower {
        let mut f = BeltFollower::new(&[belt()]);
        for k in 0..40u32 {
            let back = ((39 - k) as f64 * TS * 0.5 * CPM) as i64;
            let c = EncoderCount(count).advanced(-back);
            f.observe(
                k as f64 * TS,
                &BeltCounts {
                    counts: [c.0, 0, 0, 0],
                    belts: 1,
                },
            );
        }
        f
    }

    fn ride(weight: f64, count: u32, speed_mps: f64) -> BeltRide {
        BeltRide {
            weight,
            weight_rate: 0.0,
            speed_mps,
            count,
            conveyor: 0,
        }
    }

    #[test]
    fn a_setpoint_that_does_not_ride_is_used_as_planned() {
        let kin = kinematics();
        let r = reference_at(&kin, Vector3::new(0.05, 0.0, -1.0), Vector3::zeros());
        let f = BeltFollower::none();
        assert_eq!(f.ride(&kin, &r, &BeltRide::NONE), Ok(r));
    }

    #[test]
    fn a_belt_ahead_of_its_forecast_moves_the_reference_that_far_along_it() {
        let kin = kinematics();
        let p = Vector3::new(0.05, 0.02, -1.0);
        let r = reference_at(&kin, p, Vector3::new(0.5, 0.0, 0.0));
        // The belt is 3 mm (300 counts) ahead of the plan, through the counter's wrap.
        let measured = 150u32;
        let forecast = EncoderCount(measured).advanced(-300).0;
        let f = follower_at(measured);
        let moved = f.ride(&kin, &r, &ride(1.0, forecast, 0.5)).unwrap();
        let p_moved = kin.fk(&moved.q).unwrap();
        assert!(
            (p_moved - (p + Vector3::new(0.003, 0.0, 0.0))).norm() < 1e-9,
            "{p_moved:?}"
        );
        // The measured speed is the forecast: the platform velocity is the plan's.
        let v = kin
            .terms_at(&moved.q, &p_moved)
            .unwrap()
            .platform_velocity(&moved.qdot);
        assert!((v - Vector3::new(0.5, 0.0, 0.0)).norm() < 2e-3, "{v:?}");
        // Half the weight, half the shift.
        let half = f.ride(&kin, &r, &ride(0.5, forecast, 0.5)).unwrap();
        let p_half = kin.fk(&half.q).unwrap();
        assert!((p_half - (p + Vector3::new(0.0015, 0.0, 0.0))).norm() < 1e-9);
    }

    #[test]
    fn a_belt_slower_than_its_forecast_slows_the_reference_with_it() {
        let kin = kinematics();
        let p = Vector3::new(0.0, 0.0, -1.0);
        let r = reference_at(&kin, p, Vector3::new(0.8, 0.0, 0.0));
        let f = follower_at(10_000);
        // Forecast 0.8 m/s, measured 0.5 m/s: the reference runs 0.3 m/s slower along the belt.
        let moved = f.ride(&kin, &r, &ride(1.0, 10_000, 0.8)).unwrap();
        let v = kin
            .terms_at(&moved.q, &p)
            .unwrap()
            .platform_velocity(&moved.qdot);
        assert!((v - Vector3::new(0.5, 0.0, 0.0)).norm() < 2e-3, "{v:?}");
    }

    #[test]
    fn a_ride_on_a_belt_the_state_does_not_carry_is_refused_by_name() {
        let kin = kinematics();
        let r = reference_at(&kin, Vector3::new(0.0, 0.0, -1.0), Vector3::zeros());
        let mut f = BeltFollower::new(&[belt()]);
        f.observe(0.0, &BeltCounts::NONE);
        assert_eq!(
            f.ride(&kin, &r, &ride(1.0, 0, 0.5)),
            Err(RideError::NotMeasured {
                conveyor: 0,
                belts: 0
            })
        );
        let other = BeltRide {
            conveyor: 2,
            ..ride(1.0, 0, 0.5)
        };
        assert_eq!(
            f.ride(&kin, &r, &other),
            Err(RideError::UnknownConveyor {
                conveyor: 2,
                configured: 1
            })
        );
    }

    #[test]
    fn a_shift_out_of_reach_is_an_error_not_a_nan() {
        let kin = kinematics();
        let r = reference_at(&kin, Vector3::new(0.0, 0.0, -1.0), Vector3::zeros());
        let f = follower_at(0);
        // The plan expected the belt 20 m further on.
        let far = EncoderCount(0).advanced(20 * CPM as i64).0;
        assert!(matches!(
            f.ride(&kin, &r, &ride(1.0, far, 0.5)),
            Err(RideError::OutOfReach { .. })
        ));
    }
}
