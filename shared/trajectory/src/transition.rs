//! A jerk-limited move of the platform from any state (position, velocity, acceleration) to rest
//! at a point: what a planner that takes over a moving robot, or starts on a held one, publishes
//! before its own motion begins. The same move to a moving state ([`Transition::to_state`]), taking
//! at least a given time, is how a pick from a belt meets its item: it arrives where the item will
//! be, at the belt's velocity, at the instant the item is there.
//!
//! The move is Ruckig's (through `rsruckig`): time-optimal per axis under velocity, acceleration
//! and jerk limits, and time-synchronised so that the three axes arrive together. Ruckig limits
//! each axis; a vector limit `L` holds for the whole vector when every axis stays within `L/√3`,
//! so the axes get that share. Starting states beyond those limits (a robot moving fast along one
//! axis) are brought back within them first, which Ruckig does itself.

use crate::path::CartesianSample;
use delta_robot::Vector3;
use rsruckig::prelude::*;
use thiserror::Error;

/// TCP limits of a move [m/s, m/s², m/s³], each a bound on the norm of the vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub jerk_mps3: f64,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum TransitionError {
    #[error("transition limits: {name} = {value} (allowed: finite and > 0)")]
    Limit { name: &'static str, value: f64 },
    #[error("transition state: {name} = {value:?} is not finite")]
    State { name: &'static str, value: [f64; 3] },
    #[error("no jerk-limited move from {from:?} m to {to:?} m: {reason}")]
    Unsolvable {
        from: [f64; 3],
        to: [f64; 3],
        reason: String,
    },
}

/// The planned move; `sample(t)` for t in [0, duration], and after it the target state carried on
/// at its velocity (at rest on the target for a move to rest).
pub struct Transition {
    trajectory: Trajectory<3>,
    to: Vector3<f64>,
    to_velocity: Vector3<f64>,
}

impl std::fmt::Debug for Transition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transition")
            .field("to", &self.to)
            .field("duration_s", &self.duration_s())
            .finish()
    }
}

impl Transition {
    /// Plans the move from `from` to rest at `to` within `limits`.
    pub fn plan(
        from: &CartesianSample,
        to: Vector3<f64>,
        limits: &MotionLimits,
    ) -> Result<Transition, TransitionError> {
        Self::to_state(from, to, Vector3::zeros(), limits, None)
    }

    /// Plans the move from `from` to position `to` at velocity `to_velocity` with no
    /// acceleration, within `limits`, taking at least `at_least_s` when given (the move is then
    /// synchronised to that time where Ruckig can; [`Transition::duration_s`] says what it took).
    pub fn to_state(
        from: &CartesianSample,
        to: Vector3<f64>,
        to_velocity: Vector3<f64>,
        limits: &MotionLimits,
        at_least_s: Option<f64>,
    ) -> Result<Transition, TransitionError> {
        for (name, value) in [
            ("speed_mps", limits.speed_mps),
            ("accel_mps2", limits.accel_mps2),
            ("jerk_mps3", limits.jerk_mps3),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(TransitionError::Limit { name, value });
            }
        }
        for (name, value) in [
            ("position", from.p),
            ("velocity", from.v),
            ("acceleration", from.a),
            ("target", to),
            ("target velocity", to_velocity),
        ] {
            if !value.iter().all(|x| x.is_finite()) {
                return Err(TransitionError::State {
                    name,
                    value: value.into(),
                });
            }
        }
        if let Some(t) = at_least_s.filter(|t| !(t.is_finite() && *t >= 0.0)) {
            return Err(TransitionError::Limit {
                name: "at_least_s",
                value: t,
            });
        }
        let share = 1.0 / 3f64.sqrt();
        let mut input = InputParameter::<3>::new(None);
        for axis in 0..3 {
            input.current_position[axis] = from.p[axis];
            input.current_velocity[axis] = from.v[axis];
            input.current_acceleration[axis] = from.a[axis];
            input.target_position[axis] = to[axis];
            input.target_velocity[axis] = to_velocity[axis];
            input.target_acceleration[axis] = 0.0;
            input.max_velocity[axis] = limits.speed_mps * share;
            input.max_acceleration[axis] = limits.accel_mps2 * share;
            input.max_jerk[axis] = limits.jerk_mps3 * share;
        }
        input.minimum_duration = at_least_s;
        let unsolvable = |reason: String| TransitionError::Unsolvable {
            from: from.p.into(),
            to: to.into(),
            reason,
        };
        let mut otg = Ruckig::<3, ThrowErrorHandler>::new(None, 1e-3);
        let mut trajectory = Trajectory::<3>::new(None);
        match otg.calculate(&input, &mut trajectory) {
            Ok(RuckigResult::Working) | Ok(RuckigResult::Finished) => {}
            Ok(other) => return Err(unsolvable(format!("{other:?}"))),
            Err(e) => return Err(unsolvable(e.to_string())),
        }
        if !(trajectory.get_duration().is_finite() && trajectory.get_duration() >= 0.0) {
            return Err(unsolvable(format!(
                "duration {} s",
                trajectory.get_duration()
            )));
        }
        Ok(Transition {
            trajectory,
            to,
            to_velocity,
        })
    }

    pub fn duration_s(&self) -> f64 {
        self.trajectory.get_duration()
    }

    /// Position, velocity and acceleration at `t` after the start; before the start, the start.
    pub fn sample(&self, t: f64) -> CartesianSample {
        if t >= self.duration_s() {
            return CartesianSample {
                p: self.to + self.to_velocity * (t - self.duration_s()),
                v: self.to_velocity,
                a: Vector3::zeros(),
            };
        }
        let mut p = DataArrayOrVec::<f64, 3>::new(None, 0.0);
        let mut v = DataArrayOrVec::<f64, 3>::new(None, 0.0);
        let mut a = DataArrayOrVec::<f64, 3>::new(None, 0.0);
        self.trajectory.at_time(
            t.max(0.0),
            &mut Some(&mut p),
            &mut Some(&mut v),
            &mut Some(&mut a),
            &mut None,
            &mut None,
        );
        let vec = |d: &DataArrayOrVec<f64, 3>| Vector3::new(d[0], d[1], d[2]);
        CartesianSample {
            p: vec(&p),
            v: vec(&v),
            a: vec(&a),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: MotionLimits = MotionLimits {
        speed_mps: 2.0,
        accel_mps2: 20.0,
        jerk_mps3: 500.0,
    };

    fn moving() -> CartesianSample {
        CartesianSample {
            p: Vector3::new(0.1, -0.05, -1.0),
            v: Vector3::new(1.5, 0.2, 0.3),
            a: Vector3::new(-5.0, 3.0, 1.0),
        }
    }

    #[test]
    fn starts_exactly_in_the_given_state_and_ends_at_rest_on_the_target() {
        let from = moving();
        let to = Vector3::new(-0.15, 0.0, -0.95);
        let t = Transition::plan(&from, to, &LIMITS).unwrap();
        let s0 = t.sample(0.0);
        assert!((s0.p - from.p).amax() < 1e-12, "{:?}", s0.p);
        assert!((s0.v - from.v).amax() < 1e-12, "{:?}", s0.v);
        assert!((s0.a - from.a).amax() < 1e-9, "{:?}", s0.a);
        let end = t.sample(t.duration_s());
        assert_eq!(end.p, to);
        assert_eq!(end.v, Vector3::zeros());
        let near_end = t.sample(t.duration_s() - 1e-9);
        assert!((near_end.p - to).amax() < 1e-9);
        assert!(near_end.v.amax() < 1e-6);
    }

    #[test]
    fn keeps_speed_acceleration_and_jerk_within_the_vector_limits() {
        let from = CartesianSample {
            p: Vector3::new(0.0, 0.0, -1.0),
            ..Default::default()
        };
        let to = Vector3::new(0.2, -0.15, -0.9);
        let t = Transition::plan(&from, to, &LIMITS).unwrap();
        let dt = 1e-4;
        let steps = (t.duration_s() / dt).ceil() as usize;
        let mut prev = t.sample(0.0);
        for i in 1..=steps {
            let s = t.sample(i as f64 * dt);
            assert!(
                s.v.norm() <= LIMITS.speed_mps * (1.0 + 1e-9),
                "speed {}",
                s.v.norm()
            );
            assert!(
                s.a.norm() <= LIMITS.accel_mps2 * (1.0 + 1e-9),
                "accel {}",
                s.a.norm()
            );
            let jerk = (s.a - prev.a).norm() / dt;
            assert!(jerk <= LIMITS.jerk_mps3 * (1.0 + 1e-6), "jerk {jerk}");
            prev = s;
        }
    }

    #[test]
    fn meets_a_moving_target_at_the_time_asked_for() {
        let from = CartesianSample {
            p: Vector3::new(0.15, 0.0, -1.0),
            ..Default::default()
        };
        let belt = Vector3::new(0.5, 0.0, 0.0);
        let to = Vector3::new(-0.1, 0.05, -1.02);
        let fastest = Transition::to_state(&from, to, belt, &LIMITS, None).unwrap();
        let later = fastest.duration_s() + 0.2;
        let t = Transition::to_state(&from, to, belt, &LIMITS, Some(later)).unwrap();
        assert!((t.duration_s() - later).abs() < 1e-9, "{}", t.duration_s());
        let end = t.sample(t.duration_s() - 1e-9);
        assert!((end.p - to).amax() < 1e-6 && (end.v - belt).amax() < 1e-6);
        // After the move it rides on with the target's velocity.
        let after = t.sample(t.duration_s() + 0.1);
        assert!((after.p - (to + belt * 0.1)).amax() < 1e-12);
        assert_eq!(after.v, belt);
        let e = Transition::to_state(&from, to, belt, &LIMITS, Some(f64::NAN)).unwrap_err();
        assert!(e.to_string().contains("at_least_s"), "{e}");
    }

    #[test]
    fn refuses_bad_limits_and_states_naming_them() {
        let bad = MotionLimits {
            jerk_mps3: 0.0,
            ..LIMITS
        };
        let e = Transition::plan(&moving(), Vector3::zeros(), &bad).unwrap_err();
        assert_eq!(
            e.to_string(),
            "transition limits: jerk_mps3 = 0 (allowed: finite and > 0)"
        );
        let mut from = moving();
        from.v.x = f64::NAN;
        let e = Transition::plan(&from, Vector3::zeros(), &LIMITS).unwrap_err();
        assert!(
            e.to_string().starts_with("transition state: velocity"),
            "{e}"
        );
    }
}
