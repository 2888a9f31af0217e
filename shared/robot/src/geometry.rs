//! Geometry of a symmetric 3-DoF Delta robot (CONTROL.md §2.1, §2.2).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Link lengths of the robot. Arms sit at azimuths 0°, 120° and 240° about the base centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// Base centre to shoulder axis, R [m].
    pub base_radius_m: f64,
    /// Platform centre to lower forearm joint, r [m].
    pub platform_radius_m: f64,
    /// Upper arm length, L [m].
    pub upper_arm_m: f64,
    /// Forearm (parallelogram) length, l [m].
    pub forearm_m: f64,
}

impl Geometry {
    /// The Autonox24 RL5-1450-6kg robot of CONTROL.md §2.2.
    pub const RL5: Geometry = Geometry {
        base_radius_m: 0.330,
        platform_radius_m: 0.125,
        upper_arm_m: 0.420,
        forearm_m: 1.055,
    };
}

/// Arm azimuths φ_i [rad].
pub const ARM_AZIMUTHS_RAD: [f64; 3] = [
    0.0,
    2.0 * std::f64::consts::PI / 3.0,
    4.0 * std::f64::consts::PI / 3.0,
];

/// Radial unit vector u_i and shoulder axis direction v_i = e_z × u_i of each arm.
pub(crate) fn arm_frames() -> ([Vector3<f64>; 3], [Vector3<f64>; 3]) {
    let mut u = [Vector3::zeros(); 3];
    let mut v = [Vector3::zeros(); 3];
    for (i, phi) in ARM_AZIMUTHS_RAD.iter().enumerate() {
        let (s, c) = phi.sin_cos();
        u[i] = Vector3::new(c, s, 0.0);
        v[i] = Vector3::new(-s, c, 0.0);
    }
    (u, v)
}
