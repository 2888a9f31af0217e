//! Which control law a cell runs, and the gains of each: plain data that the configuration, the
//! wire and the command lines share, apart from the laws' math (`delta-control`), so that a
//! process that does not control links no law. Each law's gains are declared once ([`spec`]):
//! key, shape, unit, allowed range ([`range`]) and the tuner's bounds.

pub mod gains;
pub mod range;
pub mod spec;

pub use gains::{AbfNtsmcGains, FopidGains, GainProfile, InstsmcGains, PidGains};
pub use range::{Allowed, Bound, toml_float};
pub use spec::{GL_MEMORY_MAX_SAMPLES, GainSpec, Scale, Shape, Tuning};

use serde::{Deserialize, Serialize};

/// Which law: the one enum every command line (`clap`), file (`serde`) and sample
/// (`ControllerStatus::law`, whose code is the discriminant) names a law with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
#[repr(u8)]
pub enum ControllerKind {
    Pid = 1,
    Fopid = 2,
    Instsmc = 3,
    AbfNtsmc = 4,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::Pid,
        ControllerKind::Fopid,
        ControllerKind::Instsmc,
        ControllerKind::AbfNtsmc,
    ];

    /// The law's code on the wire (`ControllerStatus::law`): its discriminant.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The law of a wire code, if it names one.
    pub const fn from_code(code: u8) -> Option<ControllerKind> {
        match code {
            1 => Some(ControllerKind::Pid),
            2 => Some(ControllerKind::Fopid),
            3 => Some(ControllerKind::Instsmc),
            4 => Some(ControllerKind::AbfNtsmc),
            _ => None,
        }
    }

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

    /// The law's section of a gain profile, `[profiles.<name>.<section>]` (`abf_ntsmc`): the
    /// field of [`GainProfile`] that holds its gains.
    pub fn section(self) -> &'static str {
        match self {
            ControllerKind::Pid => "pid",
            ControllerKind::Fopid => "fopid",
            ControllerKind::Instsmc => "instsmc",
            ControllerKind::AbfNtsmc => "abf_ntsmc",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_names_its_law_and_no_other_code_names_one() {
        for law in ControllerKind::ALL {
            assert_eq!(ControllerKind::from_code(law.code()), Some(law));
        }
        let named = (0..=u8::MAX)
            .filter(|c| ControllerKind::from_code(*c).is_some())
            .count();
        assert_eq!(named, ControllerKind::ALL.len());
    }

    #[test]
    fn the_file_names_are_the_command_line_names() {
        for law in ControllerKind::ALL {
            let toml_name = serde_json::to_string(&law).unwrap();
            assert_eq!(toml_name, format!("\"{}\"", law.cli_name()));
        }
    }
}
