//! Picking from a moving belt: the move that meets an item where it will be, the ride with the belt
//! while the gripper closes, and the carry to a place station.
//!
//! The planner forecasts the belt at the speed it last measured ([`BeltEstimate`]). The approach
//! is a jerk-limited move ([`Transition::to_state`]) that ends above the item at the instant the
//! item is there, at the belt's velocity; the arrival time is the smallest `T` at which the move's
//! own minimum time fits (`T − start ≥ D(T)`), found by iterating `T ← start + D(T)`, which
//! converges while the belt is slower than the robot (`dD/dT < 1`). The ride then lowers the
//! gripper onto the item, dwells, and lifts it, all in the belt's frame. Every sample says how far
//! it is attached to the belt (`belt_weight`: rising from 0 to 1 over the approach, 1 on the ride,
//! falling back to 0 over the carry) and which belt travel it assumed, so that whoever turns the
//! samples into a reference can replace the forecast by the belt's measured travel.

use delta_conveyor::{BeltPoint, EncoderCount, TrackedItem};
use delta_robot::{DeltaModel, Geometry, LimitViolation, Vector3, WorkspaceLimits};
use delta_trajectory::joint_reference;
use delta_trajectory::smoothstep::transition;
use delta_trajectory::{CartesianSample, MotionLimits, Transition, TransitionError};
use thiserror::Error;

pub use delta_conveyor::Belt;

/// The belt as the planner knows it: its count at plan time `time_s`, and its speed then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeltEstimate {
    pub belt: Belt,
    pub count: EncoderCount,
    pub time_s: f64,
    pub speed_mps: f64,
}

impl BeltEstimate {
    /// The forecast travel from `time_s` to `t`, at constant speed [m].
    pub fn travel_m(&self, t: f64) -> f64 {
        self.speed_mps * (t - self.time_s)
    }

    /// Where `item` is forecast to be at `t`.
    pub fn item_at(&self, item: &TrackedItem, t: f64) -> BeltPoint {
        let mut p = item.on_belt(&self.belt, self.count);
        p.along_m += self.travel_m(t);
        p
    }

    /// When `item` is forecast to reach `along_m`, if the belt runs towards it.
    fn reaches(&self, item: &TrackedItem, along_m: f64) -> Option<f64> {
        let now = item.on_belt(&self.belt, self.count).along_m;
        if now >= along_m {
            return Some(self.time_s);
        }
        (self.speed_mps > 0.0).then(|| self.time_s + (along_m - now) / self.speed_mps)
    }
}

/// The stretch of belt a cell picks from, along the belt's frame [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickZone {
    pub upstream_m: f64,
    pub downstream_m: f64,
}

/// How a pick moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickMotion {
    /// Height above the item's top where the approach ends and the descent starts, and above a
    /// place station where the carry ends [m].
    pub lift_m: f64,
    /// Time on the item while the gripper closes [s].
    pub grip_dwell_s: f64,
    /// Time on the place station while the gripper opens [s].
    pub place_dwell_s: f64,
    /// TCP limits of every move, each a bound on a vector's norm.
    pub limits: MotionLimits,
}

/// Where in a pick cycle a sample is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Approach,
    Descend,
    Grip,
    Ascend,
    Carry,
    Lower,
    Release,
    Raise,
}

impl Phase {
    /// Whether the gripper holds the item.
    pub fn carries(self) -> bool {
        matches!(
            self,
            Phase::Ascend | Phase::Carry | Phase::Lower | Phase::Release
        )
    }
}

/// A planned sample of a pick cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeltSample {
    /// The TCP state on the forecast belt.
    pub tcp: CartesianSample,
    pub phase: Phase,
    /// How much of the belt's deviation from the forecast the TCP follows: 0 fixed in the base
    /// frame, 1 riding with the belt.
    pub belt_weight: f64,
    /// Its rate [1/s].
    pub belt_weight_rate: f64,
    /// The belt travel the sample assumes, from the estimate's count [m].
    pub forecast_travel_m: f64,
    /// The belt's count the sample assumes: the estimate's count advanced by the forecast travel.
    pub forecast_count: EncoderCount,
    /// The belt speed the sample assumes [m/s].
    pub forecast_speed_mps: f64,
}

/// Why an item cannot be picked.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PickError {
    /// The item leaves the pick zone before a pick of it could end.
    #[error(
        "item {item}: not in time: a pick arriving at {arrive_s:.3} s ends with the item at \
         {along_end_m:.3} m, past the pick zone's downstream limit {downstream_m} m"
    )]
    NotInTime {
        item: u64,
        arrive_s: f64,
        along_end_m: f64,
        downstream_m: f64,
    },
    /// The belt does not bring the item into the pick zone (stopped or running away from it).
    #[error(
        "item {item}: at {along_m:.3} m and the belt at {speed_mps} m/s does not bring it to the pick zone"
    )]
    NeverInZone {
        item: u64,
        along_m: f64,
        speed_mps: f64,
    },
    /// The arrival time did not settle (the belt faster than the robot can follow).
    #[error(
        "item {item}: no arrival time found in {iterations} steps (the belt outruns the approach)"
    )]
    NoArrival { item: u64, iterations: usize },
    /// Every plan of the pick broke a limit of the robot (the slowest one tried is named).
    #[error("item {item}: no pick within the robot's limits: {breach}")]
    Limits { item: u64, breach: String },
    #[error(transparent)]
    Motion(#[from] TransitionError),
}

/// Most steps of the arrival-time iteration.
const ARRIVAL_ITERATIONS: usize = 40;
/// The arrival time is settled when the move's minimum time is this close to the time left [s].
const ARRIVAL_TOLERANCE_S: f64 = 1e-5;

/// A vertical jerk-limited move of `lift_m`, down; the way up is its time reverse. Only one axis
/// moves, so that axis has the whole of each vector limit: [`Transition`] gives each axis its
/// 1/√3 share, which is scaled back here.
fn vertical(lift_m: f64, limits: &MotionLimits) -> Result<Transition, TransitionError> {
    let whole = 3f64.sqrt();
    let one_axis = MotionLimits {
        speed_mps: limits.speed_mps * whole,
        accel_mps2: limits.accel_mps2 * whole,
        jerk_mps3: limits.jerk_mps3 * whole,
    };
    Transition::plan(
        &CartesianSample::default(),
        Vector3::new(0.0, 0.0, -lift_m),
        &one_axis,
    )
}

/// The height above the bottom of a descend–dwell–ascend of `lift_m` at `tau` from its start:
/// (z, ż, z̈) and the phase.
fn lower_dwell_raise(
    down: &Transition,
    lift_m: f64,
    dwell_s: f64,
    tau: f64,
    phases: (Phase, Phase, Phase),
) -> ((f64, f64, f64), Phase) {
    let d = down.duration_s();
    if tau < d {
        let s = down.sample(tau);
        ((lift_m + s.p.z, s.v.z, s.a.z), phases.0)
    } else if tau < d + dwell_s {
        ((0.0, 0.0, 0.0), phases.1)
    } else {
        let s = down.sample((2.0 * d + dwell_s - tau).max(0.0));
        ((lift_m + s.p.z, -s.v.z, s.a.z), phases.2)
    }
}

/// One pick from the belt and its carry to a place station.
#[derive(Debug)]
pub struct BeltPick {
    item: TrackedItem,
    estimate: BeltEstimate,
    motion: PickMotion,
    start_s: f64,
    approach: Transition,
    vertical: Transition,
    carry: Transition,
    carry_start_s: f64,
    place: Vector3<f64>,
}

impl BeltPick {
    /// Plans the pick of `item` from the TCP state `from` at plan time `start_s`, on the belt as
    /// `estimate` forecasts it, within `zone`, then the carry to `place` (a point the robot
    /// reaches at rest; the gripper lowers onto it from `lift_m` above).
    pub fn plan(
        from: &CartesianSample,
        start_s: f64,
        item: &TrackedItem,
        estimate: &BeltEstimate,
        zone: &PickZone,
        motion: &PickMotion,
        place: Vector3<f64>,
    ) -> Result<BeltPick, PickError> {
        let vertical = vertical(motion.lift_m, &motion.limits)?;
        let ride_s = 2.0 * vertical.duration_s() + motion.grip_dwell_s;
        let belt_velocity = estimate.belt.velocity(estimate.speed_mps);
        let above = |t: f64| {
            estimate.belt.to_base(estimate.item_at(item, t)) + Vector3::z() * motion.lift_m
        };
        let Some(enters_s) = estimate.reaches(item, zone.upstream_m) else {
            return Err(PickError::NeverInZone {
                item: item.id,
                along_m: item.on_belt(&estimate.belt, estimate.count).along_m,
                speed_mps: estimate.speed_mps,
            });
        };
        let not_in_time = |arrive_s: f64| PickError::NotInTime {
            item: item.id,
            arrive_s,
            along_end_m: estimate.item_at(item, arrive_s + ride_s).along_m,
            downstream_m: zone.downstream_m,
        };
        let in_time =
            |arrive_s: f64| estimate.item_at(item, arrive_s + ride_s).along_m <= zone.downstream_m;
        let mut arrive_s = enters_s.max(start_s);
        let mut settled = None;
        for _ in 0..ARRIVAL_ITERATIONS {
            if !in_time(arrive_s) {
                return Err(not_in_time(arrive_s));
            }
            let fastest =
                Transition::to_state(from, above(arrive_s), belt_velocity, &motion.limits, None)?;
            let earliest = start_s + fastest.duration_s();
            if earliest <= arrive_s + ARRIVAL_TOLERANCE_S {
                // Ruckig stretches the move to the time left where it can; where a stretched
                // move is blocked it takes longer, and the arrival moves to that time.
                let timed = Transition::to_state(
                    from,
                    above(arrive_s),
                    belt_velocity,
                    &motion.limits,
                    Some(arrive_s - start_s),
                )?;
                let ends = start_s + timed.duration_s();
                if (ends - arrive_s).abs() <= ARRIVAL_TOLERANCE_S {
                    settled = Some(timed);
                    break;
                }
                arrive_s = ends;
            } else {
                arrive_s = earliest;
            }
        }
        let Some(approach) = settled else {
            return Err(PickError::NoArrival {
                item: item.id,
                iterations: ARRIVAL_ITERATIONS,
            });
        };
        let mut pick = BeltPick {
            item: *item,
            estimate: *estimate,
            motion: *motion,
            start_s,
            approach,
            carry: Transition::plan(from, place, &motion.limits)?,
            vertical,
            carry_start_s: 0.0,
            place,
        };
        pick.carry_start_s = pick.ride_end_s();
        let lifted = pick.riding(pick.carry_start_s, motion.lift_m, 0.0, 0.0);
        pick.carry = Transition::plan(
            &lifted,
            place + Vector3::z() * motion.lift_m,
            &motion.limits,
        )?;
        Ok(pick)
    }

    pub fn item(&self) -> &TrackedItem {
        &self.item
    }

    pub fn start_s(&self) -> f64 {
        self.start_s
    }

    /// When the approach ends above the item and the descent starts.
    pub fn arrive_s(&self) -> f64 {
        self.start_s + self.approach.duration_s()
    }

    /// When the gripper is on the item: from, to.
    pub fn grip_s(&self) -> (f64, f64) {
        let from = self.arrive_s() + self.vertical.duration_s();
        (from, from + self.motion.grip_dwell_s)
    }

    /// When the item is lifted off and the carry starts.
    pub fn ride_end_s(&self) -> f64 {
        self.grip_s().1 + self.vertical.duration_s()
    }

    /// When the cycle ends at rest, `lift_m` above the place station, the item placed.
    pub fn end_s(&self) -> f64 {
        self.carry_start_s
            + self.carry.duration_s()
            + 2.0 * self.vertical.duration_s()
            + self.motion.place_dwell_s
    }

    /// The item's place on the belt at `t`, as forecast.
    pub fn item_at(&self, t: f64) -> BeltPoint {
        self.estimate.item_at(&self.item, t)
    }

    /// The TCP on the forecast belt above the item at `t`, `z` above its top with the vertical
    /// rate `vz` and acceleration `az`.
    fn riding(&self, t: f64, z: f64, vz: f64, az: f64) -> CartesianSample {
        let belt = &self.estimate.belt;
        CartesianSample {
            p: belt.to_base(self.item_at(t)) + Vector3::z() * z,
            v: belt.velocity(self.estimate.speed_mps) + Vector3::z() * vz,
            a: Vector3::z() * az,
        }
    }

    /// The planned sample at plan time `t` (clamped to the cycle).
    pub fn sample(&self, t: f64) -> BeltSample {
        let t = t.clamp(self.start_s, self.end_s());
        let forecast_travel_m = self.estimate.travel_m(t);
        let forecast_count = self
            .estimate
            .count
            .advanced((forecast_travel_m * self.estimate.belt.counts_per_m()).round() as i64);
        let forecast_speed_mps = self.estimate.speed_mps;
        let arrive_s = self.arrive_s();
        if t < arrive_s {
            let (w, dw, _) = transition(t, self.start_s, self.approach.duration_s());
            return BeltSample {
                tcp: self.approach.sample(t - self.start_s),
                phase: Phase::Approach,
                belt_weight: w,
                belt_weight_rate: dw,
                forecast_travel_m,
                forecast_count,
                forecast_speed_mps,
            };
        }
        if t < self.carry_start_s {
            let ((z, vz, az), phase) = lower_dwell_raise(
                &self.vertical,
                self.motion.lift_m,
                self.motion.grip_dwell_s,
                t - arrive_s,
                (Phase::Descend, Phase::Grip, Phase::Ascend),
            );
            return BeltSample {
                tcp: self.riding(t, z, vz, az),
                phase,
                belt_weight: 1.0,
                belt_weight_rate: 0.0,
                forecast_travel_m,
                forecast_count,
                forecast_speed_mps,
            };
        }
        let carry_s = self.carry.duration_s();
        if t < self.carry_start_s + carry_s {
            let (w, dw, _) = transition(t, self.carry_start_s, carry_s);
            return BeltSample {
                tcp: self.carry.sample(t - self.carry_start_s),
                phase: Phase::Carry,
                belt_weight: 1.0 - w,
                belt_weight_rate: -dw,
                forecast_travel_m,
                forecast_count,
                forecast_speed_mps,
            };
        }
        let ((z, vz, az), phase) = lower_dwell_raise(
            &self.vertical,
            self.motion.lift_m,
            self.motion.place_dwell_s,
            t - self.carry_start_s - carry_s,
            (Phase::Lower, Phase::Release, Phase::Raise),
        );
        BeltSample {
            tcp: CartesianSample {
                p: self.place + Vector3::z() * z,
                v: Vector3::z() * vz,
                a: Vector3::z() * az,
            },
            phase,
            belt_weight: 0.0,
            belt_weight_rate: 0.0,
            forecast_travel_m,
            forecast_count,
            forecast_speed_mps,
        }
    }
}

/// The highest torque of each joint over a planned cycle and the first sample that breaks a
/// limit.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleCheck {
    pub peak_torque_nm: [f64; 3],
    pub breach: Option<CycleBreach>,
}

/// A sample of a planned cycle that breaks a limit.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("at {t_s:.4} s ({phase:?}): {what}")]
pub struct CycleBreach {
    pub t_s: f64,
    pub phase: Phase,
    pub what: String,
}

/// Checks `pick` every `step_s` against the workspace limits and the torque limit of the
/// models: `empty` before the grip, `loaded` from it (the payload's mass is in it).
pub fn check_cycle(
    pick: &BeltPick,
    empty: &DeltaModel,
    loaded: &DeltaModel,
    geometry: &Geometry,
    workspace: &WorkspaceLimits,
    torque_limit_nm: f64,
    step_s: f64,
) -> CycleCheck {
    let mut peak = [0.0f64; 3];
    let steps = ((pick.end_s() - pick.start_s()) / step_s).ceil() as usize;
    for k in 0..=steps {
        let t = (pick.start_s() + k as f64 * step_s).min(pick.end_s());
        let s = pick.sample(t);
        let breach = |what: String, peak: [f64; 3]| CycleCheck {
            peak_torque_nm: peak,
            breach: Some(CycleBreach {
                t_s: t,
                phase: s.phase,
                what,
            }),
        };
        let model = if s.phase.carries() { loaded } else { empty };
        let kinematics = model.kinematics();
        let reference = match joint_reference(kinematics, &s.tcp) {
            Ok(r) => r,
            Err(e) => return breach(LimitViolation::Kinematics(e).to_string(), peak),
        };
        let terms = match kinematics.terms_at(&reference.q, &s.tcp.p) {
            Ok(terms) => terms,
            Err(e) => return breach(LimitViolation::Kinematics(e).to_string(), peak),
        };
        if let Err(v) = workspace.check(&terms, &reference.qdot, geometry) {
            return breach(v.to_string(), peak);
        }
        let torque = model
            .terms_from(&terms, &reference.qdot)
            .inverse_dynamics(&reference.qddot);
        for j in 0..3 {
            peak[j] = peak[j].max(torque[j].abs());
            if torque[j].abs() > torque_limit_nm {
                let what = format!(
                    "joint {} torque {:.2} N·m, allowed |τ| <= {torque_limit_nm} N·m",
                    j + 1,
                    torque[j]
                );
                return breach(what, peak);
            }
        }
    }
    CycleCheck {
        peak_torque_nm: peak,
        breach: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_conveyor::BeltPoint;
    use delta_robot::{Geometry, MassParams, WorkspaceLimits};

    const LIMITS: MotionLimits = MotionLimits {
        speed_mps: 3.0,
        accel_mps2: 20.0,
        jerk_mps3: 1000.0,
    };
    const MOTION: PickMotion = PickMotion {
        lift_m: 0.05,
        grip_dwell_s: 0.05,
        place_dwell_s: 0.05,
        limits: LIMITS,
    };
    const ZONE: PickZone = PickZone {
        upstream_m: 0.35,
        downstream_m: 0.85,
    };
    const COUNTS_PER_M: f64 = 100_000.0;

    fn estimate(speed_mps: f64) -> BeltEstimate {
        BeltEstimate {
            belt: Belt::new([-0.6, 0.0, -1.05], [1.0, 0.0], COUNTS_PER_M, 0.4).unwrap(),
            count: EncoderCount(u32::MAX - 20_000),
            time_s: 10.0,
            speed_mps,
        }
    }

    fn item(along_m: f64, across_m: f64, estimate: &BeltEstimate) -> TrackedItem {
        TrackedItem {
            id: 7,
            conveyor: 0,
            camera: 0,
            at_latch: BeltPoint {
                along_m,
                across_m,
                height_m: 0.03,
            },
            yaw_rad: None,
            latched: estimate.count,
            claimed: false,
        }
    }

    fn place() -> Vector3<f64> {
        Vector3::new(0.0, 0.3, -1.0)
    }

    fn at_rest(p: Vector3<f64>) -> CartesianSample {
        CartesianSample {
            p,
            ..Default::default()
        }
    }

    fn plan(along_m: f64, speed_mps: f64) -> Result<BeltPick, PickError> {
        let e = estimate(speed_mps);
        let i = item(along_m, 0.08, &e);
        BeltPick::plan(
            &at_rest(place() + Vector3::z() * MOTION.lift_m),
            10.0,
            &i,
            &e,
            &ZONE,
            &MOTION,
            place(),
        )
    }

    #[test]
    fn the_approach_meets_the_item_above_it_at_the_belts_velocity() {
        let pick = plan(0.1, 0.5).unwrap();
        let e = estimate(0.5);
        let arrive = pick.arrive_s();
        let at = pick.sample(arrive);
        let item = e.belt.to_base(pick.item_at(arrive));
        assert!(
            (at.tcp.p - (item + Vector3::z() * 0.05)).amax() < 1e-6,
            "{at:?}"
        );
        assert!((at.tcp.v - Vector3::new(0.5, 0.0, 0.0)).amax() < 1e-6);
        assert!(pick.item_at(arrive).along_m >= ZONE.upstream_m - 1e-9);
        // The robot could not have arrived sooner: the move to the item takes all the time.
        let early = Transition::to_state(
            &at_rest(place() + Vector3::z() * 0.05),
            item + Vector3::z() * 0.05,
            Vector3::new(0.5, 0.0, 0.0),
            &LIMITS,
            None,
        )
        .unwrap();
        assert!(
            (arrive - 10.0 - early.duration_s()).abs() < 1e-3
                || pick.item_at(arrive).along_m <= ZONE.upstream_m + 1e-6,
            "arrives at {arrive} s, the fastest move takes {} s",
            early.duration_s()
        );
    }

    #[test]
    fn the_gripper_rides_on_the_item_through_the_grip() {
        let pick = plan(0.1, 0.5).unwrap();
        let e = estimate(0.5);
        let (from, to) = pick.grip_s();
        for k in 0..=10 {
            let t = from + 1e-9 + (to - from - 2e-9) * k as f64 / 10.0;
            let s = pick.sample(t);
            assert_eq!(s.phase, Phase::Grip);
            let item_top = e.belt.to_base(pick.item_at(t));
            assert!(
                (s.tcp.p - item_top).amax() < 1e-9,
                "{:?} vs {item_top:?}",
                s.tcp.p
            );
            assert!((s.tcp.v - Vector3::new(0.5, 0.0, 0.0)).amax() < 1e-9);
            assert_eq!(s.belt_weight, 1.0);
        }
        let done = pick.item_at(pick.ride_end_s()).along_m;
        assert!(done <= ZONE.downstream_m, "{done}");
    }

    #[test]
    fn a_cycle_is_continuous_and_within_its_limits() {
        let pick = plan(0.0, 0.5).unwrap();
        let dt = 1e-4;
        let n = ((pick.end_s() - pick.start_s()) / dt) as usize;
        let mut prev = pick.sample(pick.start_s());
        let mut phases = vec![prev.phase];
        for k in 1..=n {
            let s = pick.sample(pick.start_s() + k as f64 * dt);
            let dp = (s.tcp.p - prev.tcp.p).norm();
            let dv = (s.tcp.v - prev.tcp.v).norm();
            assert!(
                dp <= LIMITS.speed_mps * dt * 1.01,
                "position jumps {dp} m at step {k}"
            );
            assert!(
                dv <= LIMITS.accel_mps2 * dt * 1.01,
                "velocity jumps {dv} m/s at step {k}"
            );
            assert!(s.tcp.v.norm() <= LIMITS.speed_mps * (1.0 + 1e-9));
            assert!(
                (s.belt_weight - prev.belt_weight).abs() <= s.belt_weight_rate.abs() * dt + 1e-3
            );
            if *phases.last().unwrap() != s.phase {
                phases.push(s.phase);
            }
            prev = s;
        }
        use Phase::*;
        assert_eq!(
            phases,
            [
                Approach, Descend, Grip, Ascend, Carry, Lower, Release, Raise
            ]
        );
        let end = pick.sample(pick.end_s());
        assert!((end.tcp.p - (place() + Vector3::z() * 0.05)).amax() < 1e-9);
        assert!(end.tcp.v.amax() < 1e-9 && end.belt_weight == 0.0);
    }

    #[test]
    fn the_belt_weight_rises_over_the_approach_and_falls_over_the_carry() {
        let pick = plan(0.1, 0.5).unwrap();
        assert_eq!(pick.sample(pick.start_s()).belt_weight, 0.0);
        let mid = 0.5 * (pick.start_s() + pick.arrive_s());
        let w = pick.sample(mid);
        assert!((w.belt_weight - 0.5).abs() < 1e-12 && w.belt_weight_rate > 0.0);
        assert_eq!(pick.sample(pick.arrive_s()).belt_weight, 1.0);
        assert_eq!(pick.sample(pick.ride_end_s()).belt_weight, 1.0);
        let carry = pick.sample(pick.ride_end_s() + 1e-3);
        assert!(carry.belt_weight < 1.0 && carry.belt_weight_rate < 0.0);
        // The forecast travel the samples assume is the estimate's.
        let t = pick.grip_s().0;
        assert!((pick.sample(t).forecast_travel_m - 0.5 * (t - 10.0)).abs() < 1e-12);
    }

    #[test]
    fn an_item_waits_for_the_zone_and_a_stopped_belt_is_picked_where_it_is() {
        // Upstream of the zone on a slow belt: the robot arrives as the item enters the zone.
        let pick = plan(-0.2, 0.1).unwrap();
        let along = pick.item_at(pick.arrive_s()).along_m;
        assert!((along - ZONE.upstream_m).abs() < 1e-6, "{along}");
        // In the zone on a stopped belt.
        let pick = plan(0.5, 0.0).unwrap();
        assert!((pick.item_at(pick.grip_s().0).along_m - 0.5).abs() < 1e-12);
    }

    #[test]
    fn an_item_that_cannot_be_reached_in_time_is_refused_with_the_numbers() {
        let e = plan(0.84, 0.5).unwrap_err();
        assert!(matches!(e, PickError::NotInTime { item: 7, .. }), "{e}");
        assert!(e.to_string().contains("downstream limit 0.85 m"), "{e}");
        let e = plan(0.1, 0.0).unwrap_err();
        assert!(matches!(e, PickError::NeverInZone { .. }), "{e}");
        let e = plan(0.2, -0.3).unwrap_err();
        assert!(matches!(e, PickError::NeverInZone { .. }), "{e}");
    }

    #[test]
    fn the_cycle_check_holds_torques_and_names_a_breach() {
        let e = estimate(0.5);
        let gentle = PickMotion {
            limits: MotionLimits {
                speed_mps: 2.0,
                accel_mps2: 8.0,
                jerk_mps3: 400.0,
            },
            ..MOTION
        };
        let from = at_rest(place() + Vector3::z() * MOTION.lift_m);
        let pick = BeltPick::plan(
            &from,
            10.0,
            &item(0.1, 0.08, &e),
            &e,
            &ZONE,
            &gentle,
            place(),
        )
        .unwrap();
        let empty = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let loaded = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 1.0);
        let g = Geometry::RL5;
        let w = WorkspaceLimits::SPEC;
        let ok = check_cycle(&pick, &empty, &loaded, &g, &w, 100.0, 0.002);
        assert_eq!(ok.breach, None);
        assert!(
            ok.peak_torque_nm.iter().all(|t| *t > 1.0),
            "{:?}",
            ok.peak_torque_nm
        );
        let tight = ok.peak_torque_nm.iter().cloned().fold(0.0, f64::max) * 0.9;
        let bad = check_cycle(&pick, &empty, &loaded, &g, &w, tight, 0.002);
        let breach = bad.breach.expect("a limit below the peak is breached");
        assert!(breach.what.contains("torque"), "{breach}");
    }
}
