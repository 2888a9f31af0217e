//! Gains of the four laws (CONTROL.md §7), loaded from `config/` and validated there. Per-joint
//! gains are 3-arrays (the diagonal of the paper's gain matrices). Each field's unit, meaning and
//! allowed range, and the tuner's bounds, are declared once in [`crate::spec`].

use serde::{Deserialize, Serialize};

/// PID (CONTROL.md §7.1), declared in [`crate::spec::PID`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    pub kp: [f64; 3],
    pub ki: [f64; 3],
    pub kd: [f64; 3],
    pub gravity_ff: bool,
}

/// Fractional-order PID, PI^λ D^μ (CONTROL.md §7.2), declared in [`crate::spec::FOPID`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FopidGains {
    pub kp: [f64; 3],
    pub ki: [f64; 3],
    pub kd: [f64; 3],
    pub integral_order: f64,
    pub derivative_order: f64,
    pub memory_samples: usize,
    pub gravity_ff: bool,
}

/// Integral non-singular terminal sliding-mode control (CONTROL.md §7.3, paper eqs. 6–9), declared
/// in [`crate::spec::INSTSMC`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstsmcGains {
    pub lambda1: [f64; 3],
    pub lambda2: [f64; 3],
    pub omega1: f64,
    pub c: [f64; 3],
    pub kv: [f64; 3],
    pub epsilon: [f64; 3],
    pub boundary_layer: f64,
}

/// Adaptive backstepping fractional-order non-singular terminal sliding-mode control
/// (CONTROL.md §7.4, paper eqs. 25–34), declared in [`crate::spec::ABF_NTSMC`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AbfNtsmcGains {
    pub k1: [f64; 3],
    pub h: [f64; 3],
    pub chi1: [f64; 3],
    pub alpha: f64,
    pub gamma_over_beta: f64,
    pub mu: f64,
    pub gamma0: f64,
    pub gamma1: f64,
    pub b0_initial: f64,
    pub b1_initial: f64,
    pub b_max: f64,
    pub boundary_layer: f64,
    pub adaptation_dead_zone: f64,
    pub memory_samples: usize,
}

/// One gain profile: the gains of all four laws.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainProfile {
    pub pid: PidGains,
    pub fopid: FopidGains,
    pub instsmc: InstsmcGains,
    pub abf_ntsmc: AbfNtsmcGains,
}

impl GainProfile {
    /// "table1": the paper's Table 1 plus the documented values for what it omits.
    pub const TABLE1: GainProfile = GainProfile {
        pid: PidGains {
            kp: [400.0; 3],
            ki: [10.0; 3],
            kd: [15.0; 3],
            gravity_ff: false,
        },
        fopid: FopidGains {
            kp: [600.0; 3],
            ki: [10.0, 20.0, 10.0],
            kd: [15.0, 10.0, 15.0],
            integral_order: 0.8,
            derivative_order: 0.7,
            memory_samples: 4000,
            gravity_ff: false,
        },
        instsmc: InstsmcGains {
            lambda1: [1.2; 3],
            lambda2: [1.3; 3],
            omega1: 5.0 / 3.0,
            c: [15.0; 3],
            kv: [0.913; 3],
            epsilon: [0.351, 0.351, 0.531],
            boundary_layer: 0.0,
        },
        abf_ntsmc: AbfNtsmcGains {
            k1: [25.0, 25.0, 50.0],
            h: [45.0, 45.0, 50.0],
            chi1: [4.0, 3.0, 5.0],
            alpha: 0.8,
            gamma_over_beta: 5.0 / 3.0,
            mu: 0.7,
            gamma0: 200.0,
            gamma1: 200.0,
            b0_initial: 0.0,
            b1_initial: 0.0,
            b_max: 50.0,
            boundary_layer: 0.0,
            adaptation_dead_zone: 0.002,
            memory_samples: 4000,
        },
    };

    /// "recommended": gains sized for this plant at 2 kHz (CONTROL.md §5.3, §7).
    pub const RECOMMENDED: GainProfile = GainProfile {
        pid: PidGains {
            kp: [3750.0; 3],
            ki: [31250.0; 3],
            kd: [150.0; 3],
            gravity_ff: true,
        },
        fopid: FopidGains {
            kp: [3750.0; 3],
            ki: [16415.79877752355; 3], // 31250 · ω_c^(λ−1), ω_c = 25
            kd: [393.9791706605651; 3], // 150 · ω_c^(1−μ)
            integral_order: 0.8,
            derivative_order: 0.7,
            memory_samples: 4000,
            gravity_ff: true,
        },
        instsmc: InstsmcGains {
            lambda1: [1.2; 3],
            lambda2: [1.3; 3],
            omega1: 5.0 / 3.0,
            c: [15.0; 3],
            kv: [20.0; 3],
            epsilon: [10.0; 3],
            boundary_layer: 0.01,
        },
        abf_ntsmc: AbfNtsmcGains {
            k1: [25.0, 25.0, 50.0],
            h: [45.0, 45.0, 50.0],
            chi1: [4.0, 3.0, 5.0],
            alpha: 0.8,
            gamma_over_beta: 5.0 / 3.0,
            mu: 0.7,
            gamma0: 200.0,
            gamma1: 200.0,
            b0_initial: 0.0,
            b1_initial: 0.0,
            b_max: 20.0,
            boundary_layer: 0.01,
            adaptation_dead_zone: 0.01,
            memory_samples: 4000,
        },
    };
}
