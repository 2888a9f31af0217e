//! The two reference paths of CONTROL.md §4.2 and §4.3.

use crate::smoothstep::transition;
use delta_robot::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Platform position, velocity and acceleration at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CartesianSample {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
}

/// Door-shaped pick-and-place path (CONTROL.md §4.2): lift, transfer and descent overlap in time
/// so the corners are rounded and the path is C² everywhere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoorPath {
    /// Pick point Pa [m].
    pub start_m: [f64; 3],
    /// Place point Pb [m].
    pub end_m: [f64; 3],
    /// Lift height H [m].
    pub lift_m: f64,
    /// Duration of one move T_move [s].
    pub move_s: f64,
    /// Dwell at each end T_dwell [s].
    pub dwell_s: f64,
}

impl DoorPath {
    /// The default path of CONTROL.md §4.2.
    pub const SPEC: DoorPath = DoorPath {
        start_m: [-0.15, -0.05, -1.0],
        end_m: [0.15, 0.05, -1.0],
        lift_m: 0.06,
        move_s: 1.0,
        dwell_s: 0.25,
    };

    /// One back-and-forth cycle T_c = 2 (T_move + T_dwell) [s].
    pub fn cycle_s(&self) -> f64 {
        2.0 * (self.move_s + self.dwell_s)
    }

    pub fn sample(&self, t: f64) -> CartesianSample {
        let half = self.move_s + self.dwell_s;
        let tau_c = t.rem_euclid(self.cycle_s());
        let (a, b) = (Vector3::from(self.start_m), Vector3::from(self.end_m));
        let (start, end, tau) = if tau_c < half {
            (a, b, tau_c)
        } else {
            (b, a, tau_c - half)
        };
        let tm = self.move_s;
        let lift = transition(tau, 0.0, 0.4 * tm);
        let transfer = transition(tau, 0.2 * tm, 0.6 * tm);
        let descent = transition(tau, 0.6 * tm, 0.4 * tm);
        let span = end - start;
        let up = Vector3::z() * self.lift_m;
        CartesianSample {
            p: start + span * transfer.0 + up * (lift.0 - descent.0),
            v: span * transfer.1 + up * (lift.1 - descent.1),
            a: span * transfer.2 + up * (lift.2 - descent.2),
        }
    }
}

/// Horizontal circle started from rest with a cosine ramp of the angular rate (CONTROL.md §4.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CirclePath {
    /// Centre P_c [m].
    pub centre_m: [f64; 3],
    /// Radius r_c [m].
    pub radius_m: f64,
    /// Final angular rate ω [rad/s].
    pub rate_radps: f64,
    /// Ramp duration T_r [s].
    pub ramp_s: f64,
}

impl CirclePath {
    /// The circle of CONTROL.md §4.3.
    pub const SPEC: CirclePath = CirclePath {
        centre_m: [0.0, 0.0, -1.0],
        radius_m: 0.15,
        rate_radps: PI,
        ramp_s: 1.0,
    };

    pub fn sample(&self, t: f64) -> CartesianSample {
        let (w, tr) = (self.rate_radps, self.ramp_s);
        let (psi, psi_d, psi_dd) = if t < tr {
            let x = PI * t / tr;
            (
                w * (t / 2.0 - tr / (2.0 * PI) * x.sin()),
                w / 2.0 * (1.0 - x.cos()),
                w * PI / (2.0 * tr) * x.sin(),
            )
        } else {
            (w * tr / 2.0 + w * (t - tr), w, 0.0)
        };
        let (s, c) = psi.sin_cos();
        let radial = Vector3::new(c, s, 0.0);
        let tangent = Vector3::new(-s, c, 0.0);
        let r = self.radius_m;
        CartesianSample {
            p: Vector3::from(self.centre_m) + radial * r,
            v: tangent * (r * psi_d),
            a: tangent * (r * psi_dd) - radial * (r * psi_d * psi_d),
        }
    }
}

/// One of the reference paths.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trajectory {
    Door(DoorPath),
    Circle(CirclePath),
}

impl Trajectory {
    pub fn sample(&self, t: f64) -> CartesianSample {
        match self {
            Trajectory::Door(d) => d.sample(t),
            Trajectory::Circle(c) => c.sample(t),
        }
    }

    /// Horizon over which every distinct sample has been seen once.
    pub fn check_horizon_s(&self) -> f64 {
        match self {
            Trajectory::Door(d) => d.cycle_s(),
            Trajectory::Circle(c) => c.ramp_s + 2.0 * PI / c.rate_radps,
        }
    }
}
