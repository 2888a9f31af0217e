//! The four joint-space control laws of spec §5 behind one trait, and the Grünwald–Letnikov
//! fractional operator they share.
//!
//! A law is plain data plus a `compute`/`post_update` pair: no allocation after construction, no
//! I/O, no clocks. The offline simulation and the real-time controller run exactly this code.

pub mod gains;

pub use gains::{AbfNtsmcGains, FopidGains, GainProfile, InstsmcGains, PidGains};

use delta_robot::{JointReference, KinematicsError, PlantState, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Which law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    Pid,
    Fopid,
    Instsmc,
    AbfNtsmc,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::Pid,
        ControllerKind::Fopid,
        ControllerKind::Instsmc,
        ControllerKind::AbfNtsmc,
    ];

    /// The name used in tables and result files (`PID`, `FOPID`, `INSTSMC`, `ABF-NTSMC`).
    pub fn display_name(self) -> &'static str {
        match self {
            ControllerKind::Pid => "PID",
            ControllerKind::Fopid => "FOPID",
            ControllerKind::Instsmc => "INSTSMC",
            ControllerKind::AbfNtsmc => "ABF-NTSMC",
        }
    }

    /// The name used on command lines and in config (`pid`, `fopid`, `instsmc`, `abf-ntsmc`).
    pub fn cli_name(self) -> &'static str {
        match self {
            ControllerKind::Pid => "pid",
            ControllerKind::Fopid => "fopid",
            ControllerKind::Instsmc => "instsmc",
            ControllerKind::AbfNtsmc => "abf-ntsmc",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ControlError {
    #[error("measured {what} is not finite: ({:.6}, {:.6}, {:.6})", .value[0], .value[1], .value[2])]
    NonFiniteMeasurement { what: &'static str, value: [f64; 3] },
    #[error("reference {what} is not finite: ({:.6}, {:.6}, {:.6})", .value[0], .value[1], .value[2])]
    NonFiniteReference { what: &'static str, value: [f64; 3] },
    #[error("nominal model cannot be evaluated at the measured state: {0}")]
    Model(#[from] KinematicsError),
}

/// Internal signals worth publishing and logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    /// The law's sliding variable (s for ABF-NTSMC, σ for INSTSMC; zero for PID and FOPID).
    pub sliding: Vector3<f64>,
    /// Adaptive estimate B̂0 (ABF-NTSMC only) [N·m].
    pub b0: f64,
    /// Adaptive estimate B̂1 (ABF-NTSMC only).
    pub b1: f64,
}
