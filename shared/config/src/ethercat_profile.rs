//! PDO profiles of `[[ethercat.drives]]`: what process data a drive exchanges, whether the
//! MainDevice may choose it (flexible mapping) or only find it (fixed mapping), the units of its
//! torque and velocity objects, and which optional objects it has.
//!
//! One definition serves both sides: `delta-ethercat-io` configures and verifies each drive from
//! its profile, and the emulator `delta-ecat-sim` serves a drive from the same profile. Two
//! profiles are built in ([`FLEXIBLE`], [`FIXED`], the two the emulator's drives come as);
//! `[[ethercat.profiles]]` adds a real drive's.

use crate::error::ConfigError;
use crate::validate::toml_float;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The CiA 402 objects the I/O cycle reads and writes (index, and the bit length a PDO maps).
pub mod object {
    pub const ERROR_CODE: u16 = 0x603F;
    pub const CONTROLWORD: u16 = 0x6040;
    pub const STATUSWORD: u16 = 0x6041;
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;
    pub const POSITION_ACTUAL: u16 = 0x6064;
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    pub const TARGET_TORQUE: u16 = 0x6071;
    pub const MAX_TORQUE: u16 = 0x6072;
    pub const TORQUE_ACTUAL: u16 = 0x6077;
    /// ETG.1020 error settings; sub-index 2 is the sync error counter limit.
    pub const ERROR_SETTINGS: u16 = 0x10F1;
    /// The sync error counter limit's sub-index of 0x10F1 (UINT16).
    pub const SYNC_ERROR_COUNTER_LIMIT: u8 = 2;
    /// CiA 402 additional position actual value (an ARRAY of INT32): sub-index 1 is the
    /// drive's auxiliary encoder input, where a conveyor's belt encoder is wired.
    pub const ADDITIONAL_POSITION_ACTUAL: u16 = 0x60E4;
    /// The sub-index of 0x60E4 a belt encoder is read from.
    pub const ADDITIONAL_POSITION_ACTUAL_1: u8 = 1;
    /// The default RxPDO and TxPDO mapping objects.
    pub const RX_PDO: u16 = 0x1600;
    pub const TX_PDO: u16 = 0x1A00;

    /// The objects of the cycle: (index, bits, name, outputs: true / inputs: false, required).
    pub const CYCLE: [(u16, u8, &str, bool, bool); 9] = [
        (CONTROLWORD, 16, "controlword", true, true),
        (MODES_OF_OPERATION, 8, "modes of operation", true, false),
        (TARGET_TORQUE, 16, "target torque", true, true),
        (STATUSWORD, 16, "statusword", false, true),
        (
            MODES_OF_OPERATION_DISPLAY,
            8,
            "modes of operation display",
            false,
            false,
        ),
        (POSITION_ACTUAL, 32, "position actual value", false, true),
        (VELOCITY_ACTUAL, 32, "velocity actual value", false, true),
        (TORQUE_ACTUAL, 16, "torque actual value", false, true),
        (ERROR_CODE, 16, "error code", false, false),
    ];
}

/// The TxPDO entry a drive reads a belt encoder through (`[[ethercat.drives]].belt_encoder`):
/// 0x60E4:01, additional position actual value 1, INT32.
pub const BELT_ENCODER: PdoEntry = PdoEntry::new(
    object::ADDITIONAL_POSITION_ACTUAL,
    object::ADDITIONAL_POSITION_ACTUAL_1,
    32,
);

/// Most entries of one PDO in a profile.
pub const PROFILE_MAX_ENTRIES: usize = 8;
/// Longest profile name.
pub const PROFILE_NAME_MAX_LEN: usize = 32;
/// Range of the torque unit [‰ of rated torque per unit of 0x6071/0x6077].
pub const TORQUE_UNIT_RANGE_PERMILLE: (f64, f64) = (0.001, 1000.0);
/// Range of a velocity unit in motor rpm per unit of 0x606C.
pub const VELOCITY_UNIT_RANGE_RPM: (f64, f64) = (1e-6, 1000.0);

/// The built-in profile of a drive whose PDOs the MainDevice maps (the emulator's default).
pub const FLEXIBLE: &str = "delta-flexible";
/// The built-in profile of a drive with a fixed PDO assignment and its own velocity unit.
pub const FIXED: &str = "delta-fixed";

/// Who decides the process data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MappingKind {
    /// The MainDevice writes the mapping (0x1600/0x1A00) and the assignment (0x1C12/0x1C13)
    /// in PRE-OP.
    Flexible,
    /// The drive has one mapping: the MainDevice writes nothing and only checks it.
    Fixed,
}

impl MappingKind {
    pub fn name(self) -> &'static str {
        match self {
            MappingKind::Flexible => "flexible",
            MappingKind::Fixed => "fixed",
        }
    }
}

/// One mapping entry: object, sub-index, bit length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoEntry {
    pub index: u16,
    #[serde(default)]
    pub sub: u8,
    pub bits: u8,
}

impl PdoEntry {
    pub const fn new(index: u16, sub: u8, bits: u8) -> Self {
        Self { index, sub, bits }
    }

    /// The UNSIGNED32 of a mapping object's entry: index << 16 | sub-index << 8 | bit length.
    pub const fn raw(self) -> u32 {
        (self.index as u32) << 16 | (self.sub as u32) << 8 | self.bits as u32
    }

    pub const fn from_raw(raw: u32) -> Self {
        Self {
            index: (raw >> 16) as u16,
            sub: (raw >> 8) as u8,
            bits: raw as u8,
        }
    }
}

/// The unit of velocity actual value 0x606C.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityUnit {
    /// Position units (encoder counts) per second, CiA 402's default.
    CountsPerS,
    /// This many motor revolutions per minute per unit (e.g. 0.1).
    Rpm(f64),
}

/// Optional objects the MainDevice uses when the drive has them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OptionalObject {
    /// 0x6072 max torque: read at bring-up and checked against `[cell].torque_limit_nm`.
    MaxTorque,
    /// 0x10F1:02 sync error counter limit: written with `[ethercat].sync_error_limit`.
    SyncErrorLimit,
}

impl OptionalObject {
    /// The object (index, sub-index) it is.
    pub fn object(self) -> (u16, u8) {
        match self {
            OptionalObject::MaxTorque => (object::MAX_TORQUE, 0),
            OptionalObject::SyncErrorLimit => {
                (object::ERROR_SETTINGS, object::SYNC_ERROR_COUNTER_LIMIT)
            }
        }
    }
}

/// `[[ethercat.profiles]]`: the process data and objects of one kind of drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoProfile {
    /// What `[[ethercat.drives]].profile` names it by.
    pub name: String,
    pub mapping: MappingKind,
    /// The RxPDO assigned to sync manager 2 (0x1C12:01).
    #[serde(default = "PdoProfile::default_rx_pdo")]
    pub rx_pdo: u16,
    /// The TxPDO assigned to sync manager 3 (0x1C13:01).
    #[serde(default = "PdoProfile::default_tx_pdo")]
    pub tx_pdo: u16,
    /// RxPDO entries in order (MainDevice → drive).
    pub outputs: Vec<PdoEntry>,
    /// TxPDO entries in order (drive → MainDevice).
    pub inputs: Vec<PdoEntry>,
    /// ‰ of the rated torque per unit of target torque 0x6071 and torque actual 0x6077.
    #[serde(default = "PdoProfile::default_torque_unit")]
    pub torque_unit_permille: f64,
    #[serde(default = "PdoProfile::default_velocity_unit")]
    pub velocity_unit: VelocityUnit,
    /// The optional objects the drive has.
    #[serde(default)]
    pub objects: Vec<OptionalObject>,
}

impl PdoProfile {
    fn default_rx_pdo() -> u16 {
        object::RX_PDO
    }
    fn default_tx_pdo() -> u16 {
        object::TX_PDO
    }
    fn default_torque_unit() -> f64 {
        1.0
    }
    fn default_velocity_unit() -> VelocityUnit {
        VelocityUnit::CountsPerS
    }

    /// The built-in profile `name`.
    pub fn builtin(name: &str) -> Option<PdoProfile> {
        use object::*;
        let e = PdoEntry::new;
        match name {
            FLEXIBLE => Some(PdoProfile {
                name: FLEXIBLE.into(),
                mapping: MappingKind::Flexible,
                rx_pdo: RX_PDO,
                tx_pdo: TX_PDO,
                outputs: vec![
                    e(CONTROLWORD, 0, 16),
                    e(MODES_OF_OPERATION, 0, 8),
                    e(TARGET_TORQUE, 0, 16),
                ],
                // The error code with the statusword: a fault's code arrives without SDO
                // traffic while the drive faults.
                inputs: vec![
                    e(STATUSWORD, 0, 16),
                    e(MODES_OF_OPERATION_DISPLAY, 0, 8),
                    e(POSITION_ACTUAL, 0, 32),
                    e(VELOCITY_ACTUAL, 0, 32),
                    e(TORQUE_ACTUAL, 0, 16),
                    e(ERROR_CODE, 0, 16),
                ],
                torque_unit_permille: 1.0,
                velocity_unit: VelocityUnit::CountsPerS,
                objects: vec![OptionalObject::MaxTorque, OptionalObject::SyncErrorLimit],
            }),
            // Like many low-cost drives: the mode only by SDO, no error code in the PDO (the
            // code comes with the emergency), velocity in 0.1 rpm, no max torque object.
            FIXED => Some(PdoProfile {
                name: FIXED.into(),
                mapping: MappingKind::Fixed,
                rx_pdo: RX_PDO,
                tx_pdo: TX_PDO,
                outputs: vec![e(CONTROLWORD, 0, 16), e(TARGET_TORQUE, 0, 16)],
                inputs: vec![
                    e(STATUSWORD, 0, 16),
                    e(POSITION_ACTUAL, 0, 32),
                    e(TORQUE_ACTUAL, 0, 16),
                    e(VELOCITY_ACTUAL, 0, 32),
                ],
                torque_unit_permille: 1.0,
                velocity_unit: VelocityUnit::Rpm(0.1),
                objects: vec![OptionalObject::SyncErrorLimit],
            }),
            _ => None,
        }
    }

    /// The built-in profiles' names.
    pub const BUILTIN: [&'static str; 2] = [FLEXIBLE, FIXED];

    /// Whether the drive has optional object `o`.
    pub fn has(&self, o: OptionalObject) -> bool {
        self.objects.contains(&o)
    }

    /// The entry of object `index` in the outputs (true) or inputs, if mapped.
    pub fn find(&self, outputs: bool, index: u16) -> Option<PdoEntry> {
        let list = if outputs { &self.outputs } else { &self.inputs };
        list.iter().copied().find(|e| e.index == index)
    }

    /// Whether the inputs map the belt encoder entry [`BELT_ENCODER`] (0x60E4:01, 32 bits).
    pub fn maps_belt_encoder(&self) -> bool {
        self.inputs.contains(&BELT_ENCODER)
    }

    /// Bytes of the outputs (true) or inputs.
    pub fn bytes(&self, outputs: bool) -> usize {
        let list = if outputs { &self.outputs } else { &self.inputs };
        list.iter()
            .map(|e| usize::from(e.bits))
            .sum::<usize>()
            .div_ceil(8)
    }

    /// One unit of 0x606C in encoder counts per second, for a drive of `counts_per_rev`.
    pub fn counts_per_s_per_velocity_unit(&self, counts_per_rev: u32) -> f64 {
        match self.velocity_unit {
            VelocityUnit::CountsPerS => 1.0,
            VelocityUnit::Rpm(rpm) => rpm * f64::from(counts_per_rev) / 60.0,
        }
    }
}

/// The profile `name`: a built-in one, else the one of `profiles` (`[[ethercat.profiles]]`).
pub fn resolve(name: &str, profiles: &[PdoProfile]) -> Option<PdoProfile> {
    PdoProfile::builtin(name).or_else(|| profiles.iter().find(|p| p.name == name).cloned())
}

/// The process data of one drive: the profile it names, with the belt encoder entry
/// [`BELT_ENCODER`] appended to the inputs of the built-in [`FLEXIBLE`] profile when the drive
/// reads a belt (`belt_encoder`). Any other profile is taken as it is: a fixed one cannot be
/// changed, and a `[[ethercat.profiles]]` one describes a real drive, whose auxiliary encoder
/// object only its own entry can say. `None`: no such profile.
pub fn of_drive(name: &str, reads_belt: bool, profiles: &[PdoProfile]) -> Option<PdoProfile> {
    let mut p = resolve(name, profiles)?;
    if reads_belt && p.name == FLEXIBLE && !p.maps_belt_encoder() {
        p.inputs.push(BELT_ENCODER);
    }
    Some(p)
}

fn invalid(file: &Path, key: String, value: String, allowed: String) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        key,
        value,
        allowed,
    }
}

/// Checks one profile; `key` is where it is (`ethercat.profiles[2]`).
pub(crate) fn validate(p: &PdoProfile, key: &str, file: &Path) -> Result<(), ConfigError> {
    let k = |leaf: &str| format!("{key}.{leaf}");
    let name_ok = !p.name.is_empty()
        && p.name.len() <= PROFILE_NAME_MAX_LEN
        && p.name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if !name_ok {
        return Err(invalid(
            file,
            k("name"),
            format!("{:?}", p.name),
            format!("1 to {PROFILE_NAME_MAX_LEN} of A-Z a-z 0-9 _ -"),
        ));
    }
    if PdoProfile::BUILTIN.contains(&p.name.as_str()) {
        return Err(invalid(
            file,
            k("name"),
            format!("{:?}", p.name),
            format!(
                "a name other than the built-in profiles {:?} (they cannot be redefined)",
                PdoProfile::BUILTIN
            ),
        ));
    }
    for (leaf, pdo, range) in [
        ("rx_pdo", p.rx_pdo, 0x1600..=0x17FF),
        ("tx_pdo", p.tx_pdo, 0x1A00..=0x1BFF),
    ] {
        if !range.contains(&pdo) {
            return Err(invalid(
                file,
                k(leaf),
                format!("{pdo:#06x}"),
                format!(
                    "{:#06x} <= {leaf} <= {:#06x} (ETG.1000.6 PDO mapping objects)",
                    range.start(),
                    range.end()
                ),
            ));
        }
    }
    for (leaf, outputs) in [("outputs", true), ("inputs", false)] {
        let list = if outputs { &p.outputs } else { &p.inputs };
        if list.len() > PROFILE_MAX_ENTRIES {
            return Err(invalid(
                file,
                k(leaf),
                format!("{} entries", list.len()),
                format!("at most {PROFILE_MAX_ENTRIES} entries"),
            ));
        }
        for (i, e) in list.iter().enumerate() {
            let ek = |f: &str| format!("{key}.{leaf}[{i}].{f}");
            if e.bits == 0 || e.bits % 8 != 0 || e.bits > 32 {
                return Err(invalid(
                    file,
                    ek("bits"),
                    e.bits.to_string(),
                    "8, 16, 24 or 32 (byte-aligned entries)".into(),
                ));
            }
            if let Some(j) = list[..i]
                .iter()
                .position(|o| o.index == e.index && o.sub == e.sub)
            {
                return Err(invalid(
                    file,
                    ek("index"),
                    format!("{:#06x}", e.index),
                    format!("each object once ({leaf}[{j}] already maps it)"),
                ));
            }
            if e.index == BELT_ENCODER.index && e.sub == BELT_ENCODER.sub {
                if outputs {
                    return Err(invalid(
                        file,
                        ek("index"),
                        format!("{:#06x}", e.index),
                        "0x60E4:01 (additional position actual value, a belt encoder) in the \
                         inputs (it is drive → MainDevice)"
                            .into(),
                    ));
                }
                if e.bits != BELT_ENCODER.bits {
                    return Err(invalid(
                        file,
                        ek("bits"),
                        e.bits.to_string(),
                        "32 (the additional position actual value 0x60E4:01, INT32)".into(),
                    ));
                }
            }
            if let Some(&(_, bits, name, out, _)) =
                object::CYCLE.iter().find(|c| c.0 == e.index && e.sub == 0)
            {
                if out != outputs {
                    return Err(invalid(
                        file,
                        ek("index"),
                        format!("{:#06x}", e.index),
                        format!(
                            "the {name} in the {} (it is {})",
                            if out { "outputs" } else { "inputs" },
                            if out {
                                "MainDevice → drive"
                            } else {
                                "drive → MainDevice"
                            }
                        ),
                    ));
                }
                if bits != e.bits {
                    return Err(invalid(
                        file,
                        ek("bits"),
                        e.bits.to_string(),
                        format!("{bits} (the {name} {:#06x})", e.index),
                    ));
                }
            }
        }
        for &(index, _, name, out, required) in &object::CYCLE {
            if out == outputs && required && !list.iter().any(|e| e.index == index && e.sub == 0) {
                return Err(invalid(
                    file,
                    k(leaf),
                    format!("{} entries without {index:#06x}", list.len()),
                    format!("{leaf} that map the {name} {index:#06x}"),
                ));
            }
        }
    }
    let (lo, hi) = TORQUE_UNIT_RANGE_PERMILLE;
    if !(p.torque_unit_permille.is_finite() && (lo..=hi).contains(&p.torque_unit_permille)) {
        return Err(invalid(
            file,
            k("torque_unit_permille"),
            toml_float(p.torque_unit_permille),
            format!(
                "{} <= torque_unit_permille <= {}",
                toml_float(lo),
                toml_float(hi)
            ),
        ));
    }
    if let VelocityUnit::Rpm(rpm) = p.velocity_unit {
        let (lo, hi) = VELOCITY_UNIT_RANGE_RPM;
        if !(rpm.is_finite() && (lo..=hi).contains(&rpm)) {
            return Err(invalid(
                file,
                k("velocity_unit.rpm"),
                toml_float(rpm),
                format!("{} <= rpm <= {}", toml_float(lo), toml_float(hi)),
            ));
        }
    }
    for (i, o) in p.objects.iter().enumerate() {
        if p.objects[..i].contains(o) {
            return Err(invalid(
                file,
                format!("{key}.objects[{i}]"),
                format!("{o:?}"),
                "each optional object once".into(),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(p: &PdoProfile) -> Result<(), String> {
        validate(p, "ethercat.profiles[0]", Path::new("cell.toml")).map_err(|e| e.to_string())
    }

    fn user() -> PdoProfile {
        PdoProfile {
            name: "my-drive".into(),
            ..PdoProfile::builtin(FIXED).unwrap()
        }
    }

    #[test]
    fn the_built_in_profiles_are_valid_and_cannot_be_redefined() {
        for name in PdoProfile::BUILTIN {
            let p = PdoProfile::builtin(name).unwrap();
            assert_eq!(p.name, name);
            assert_eq!(
                check(&p).unwrap_err(),
                format!(
                    "cell.toml: ethercat.profiles[0].name = {name:?} is out of range (allowed: a \
                     name other than the built-in profiles [\"delta-flexible\", \"delta-fixed\"] \
                     (they cannot be redefined))"
                )
            );
            check(&PdoProfile {
                name: "x".into(),
                ..p
            })
            .unwrap();
        }
        assert_eq!(PdoProfile::builtin("nope"), None);
        let f = PdoProfile::builtin(FLEXIBLE).unwrap();
        assert_eq!((f.bytes(true), f.bytes(false)), (5, 15));
        let x = PdoProfile::builtin(FIXED).unwrap();
        assert_eq!((x.bytes(true), x.bytes(false)), (4, 12));
        assert_eq!(x.counts_per_s_per_velocity_unit(600), 1.0);
        assert!(!x.has(OptionalObject::MaxTorque));
    }

    #[test]
    fn a_profile_is_checked_entry_by_entry_naming_field_value_and_rule() {
        let mut p = user();
        p.inputs.retain(|e| e.index != object::POSITION_ACTUAL);
        assert_eq!(
            check(&p).unwrap_err(),
            "cell.toml: ethercat.profiles[0].inputs = 3 entries without 0x6064 is out of range \
             (allowed: inputs that map the position actual value 0x6064)"
        );
        let mut p = user();
        p.outputs[1].bits = 32;
        assert_eq!(
            check(&p).unwrap_err(),
            "cell.toml: ethercat.profiles[0].outputs[1].bits = 32 is out of range (allowed: 16 \
             (the target torque 0x6071))"
        );
        let mut p = user();
        p.outputs.push(PdoEntry::new(object::STATUSWORD, 0, 16));
        assert!(check(&p).unwrap_err().contains(
            "outputs[2].index = 0x6041 is out of range (allowed: the statusword in the inputs"
        ));
        let mut p = user();
        p.inputs.push(PdoEntry::new(0x60FD, 0, 12));
        assert!(check(&p).unwrap_err().contains("inputs[4].bits = 12"));
        // A vendor object the cycle does not use is allowed (the MainDevice skips it).
        p.inputs[4].bits = 32;
        check(&p).unwrap();
        p.inputs.push(PdoEntry::new(0x60FD, 0, 32));
        assert!(
            check(&p)
                .unwrap_err()
                .contains("each object once (inputs[4]")
        );
        let mut p = user();
        p.rx_pdo = 0x1A00;
        assert!(check(&p).unwrap_err().contains("rx_pdo = 0x1a00"));
        let mut p = user();
        p.velocity_unit = VelocityUnit::Rpm(0.0);
        assert!(check(&p).unwrap_err().contains("velocity_unit.rpm = 0 "));
        let mut p = user();
        p.torque_unit_permille = f64::NAN;
        assert!(
            check(&p)
                .unwrap_err()
                .contains("torque_unit_permille = nan")
        );
        let mut p = user();
        p.name = "a b".into();
        assert!(check(&p).unwrap_err().contains("name = \"a b\""));
        let mut p = user();
        p.objects.push(OptionalObject::SyncErrorLimit);
        assert!(check(&p).unwrap_err().contains("objects[1]"));
    }

    #[test]
    fn the_flexible_profile_maps_the_belt_encoder_only_for_a_drive_that_reads_a_belt() {
        let plain = of_drive(FLEXIBLE, false, &[]).unwrap();
        assert!(!plain.maps_belt_encoder());
        assert_eq!(plain.bytes(false), 15);
        let belt = of_drive(FLEXIBLE, true, &[]).unwrap();
        assert!(belt.maps_belt_encoder());
        assert_eq!(belt.inputs.last(), Some(&BELT_ENCODER));
        assert_eq!(belt.bytes(false), 19, "four bytes more");
        assert_eq!(BELT_ENCODER.raw(), 0x60E4_0120);
        // A fixed profile and a user's are what they say.
        assert!(!of_drive(FIXED, true, &[]).unwrap().maps_belt_encoder());
        let mut mine = user();
        mine.mapping = MappingKind::Flexible;
        let got = of_drive("my-drive", true, std::slice::from_ref(&mine)).unwrap();
        assert_eq!(got, mine);
        assert_eq!(of_drive("nope", true, &[]), None);
    }

    #[test]
    fn the_belt_encoder_entry_is_an_input_of_32_bits() {
        let mut p = user();
        p.inputs.push(PdoEntry::new(0x60E4, 1, 16));
        assert_eq!(
            check(&p).unwrap_err(),
            "cell.toml: ethercat.profiles[0].inputs[4].bits = 16 is out of range (allowed: 32 \
             (the additional position actual value 0x60E4:01, INT32))"
        );
        p.inputs[4].bits = 32;
        check(&p).unwrap();
        assert!(p.maps_belt_encoder());
        let mut p = user();
        p.outputs.push(BELT_ENCODER);
        assert!(
            check(&p)
                .unwrap_err()
                .contains("outputs[2].index = 0x60e4 is out of range (allowed: 0x60E4:01"),
            "{}",
            check(&p).unwrap_err()
        );
    }

    #[test]
    fn entries_pack_as_the_standard_says() {
        let e = PdoEntry::new(object::POSITION_ACTUAL, 0, 32);
        assert_eq!(e.raw(), 0x6064_0020);
        assert_eq!(
            PdoEntry::from_raw(0x6071_0010),
            PdoEntry::new(0x6071, 0, 16)
        );
    }
}
