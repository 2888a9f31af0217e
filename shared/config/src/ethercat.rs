//! `[ethercat]`: the EtherCAT segment of `delta-ethercat-io` (and of the emulator
//! `delta-ecat-sim`, which models the same drives): the interface, the bus timeouts and one
//! `[[ethercat.drives]]` entry per joint with the drive's identity, its bus position and the unit
//! conversion between the drive's counts and per-mille and the joint's rad and N·m.
//!
//! The section is optional (a cell on `delta-sim-io` needs none); `delta-ethercat-io` refuses to
//! start without it.

use crate::conveyor::{CONVEYORS_MAX, ConveyorSection};
use crate::error::ConfigError;
use crate::ethercat_profile::{self, PdoProfile};
use crate::validate::toml_float;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Drives a cell has: one per joint.
pub const ETHERCAT_DRIVES: usize = 3;
/// Longest interface name (Linux IFNAMSIZ − 1).
pub const INTERFACE_MAX_LEN: usize = 15;

/// A network interface name as the kernel takes one (the one rule every command line, the
/// configuration and the machine checks apply).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InterfaceName(String);

impl InterfaceName {
    /// What a name may be, for error messages.
    pub const RULE: &'static str = "1 to 15 printable ASCII characters without '/' or ':' (a \
                                    network interface name)";

    /// The name if it follows [`InterfaceName::RULE`]; otherwise the rule, to name in an error.
    pub fn new(name: &str) -> Result<InterfaceName, &'static str> {
        let ok = !name.is_empty()
            && name.len() <= INTERFACE_MAX_LEN
            && name
                .chars()
                .all(|c| c.is_ascii_graphic() && c != '/' && c != ':');
        match ok {
            true => Ok(InterfaceName(name.to_owned())),
            false => Err(Self::RULE),
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}
/// PDU timeout range [s].
pub const PDU_TIMEOUT_RANGE_S: (f64, f64) = (0.000_1, 10.0);
/// Most retries of a PDU.
pub const PDU_RETRIES_MAX: u32 = 100;
/// State transition timeout range [s].
pub const STATE_TIMEOUT_RANGE_S: (f64, f64) = (0.01, 60.0);
/// Re-initialisation interval range after a lost segment [s].
pub const REINIT_INTERVAL_RANGE_S: (f64, f64) = (0.01, 60.0);
/// Sync-manager watchdog range [ms]: the ESC counts it in 100 µs steps in a 16-bit register.
pub const SM_WATCHDOG_RANGE_MS: (f64, f64) = (1.0, 6553.5);
/// The sync-manager watchdog must span at least this many bus cycles (one late frame must not
/// stop the drives).
pub const SM_WATCHDOG_MIN_CYCLES: f64 = 3.0;
/// How far into the SYNC0 cycle the MainDevice sends its frame, as a fraction of the bus cycle at
/// most: the rest is the margin for a late wake-up before the drives' next SYNC0.
pub const SYNC0_SHIFT_MAX_CYCLE_FRACTION: f64 = 0.5;
/// Most FRMW datagrams of the static drift compensation during the bring-up (ETG.1020 recommends
/// 15000).
pub const DC_STATIC_SYNC_ITERATIONS_MAX: u32 = 100_000;
/// Sync error counter limit (object 0x10F1:02, UINT16) accepted: each SYNC0 a drive misses adds
/// 3 to its counter, each good frame takes 1 off, and the drive faults past the limit.
pub const SYNC_ERROR_LIMIT_RANGE: (u32, u32) = (1, u16::MAX as u32);
/// Highest bus position (a segment has at most this many SubDevices before the drives).
pub const MAX_BUS_POSITION: u16 = 255;
/// Encoder counts per motor revolution accepted.
pub const COUNTS_PER_REV_RANGE: (u32, u32) = (4, 1 << 30);
/// Gear ratio (motor revolutions per joint revolution) accepted.
pub const GEAR_RATIO_RANGE: (f64, f64) = (0.01, 1000.0);
/// Rated motor torque (object 0x6076) accepted [N·m].
pub const RATED_TORQUE_RANGE_NM: (f64, f64) = (0.001, 10_000.0);
/// Largest target torque a drive takes (object 0x6071, INT16, per mille of rated torque).
pub const MAX_TORQUE_PERMILLE: f64 = i16::MAX as f64;

/// `[ethercat]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EthercatSection {
    /// Network interface of the segment (`--interface` overrides).
    pub interface: String,
    /// How long a PDU may take to come back before it counts as lost [s].
    pub pdu_timeout_s: f64,
    /// How often a lost PDU is sent again before the cycle fails.
    pub pdu_retries: u32,
    /// Longest wait for an EtherCAT state transition (INIT → PRE-OP → SAFE-OP → OP) [s].
    pub state_transition_timeout_s: f64,
    /// After a lost segment: how often re-initialisation is tried [s].
    pub reinit_interval_s: f64,
    /// Sync-manager watchdog of every drive, written during the bring-up [ms]: a drive whose
    /// outputs have not been written for this long puts them in the safe state by itself (a
    /// frozen MainDevice).
    #[serde(default = "EthercatSection::default_sm_watchdog_ms")]
    pub sm_watchdog_ms: f64,
    /// How the drives take the process data: `dc`, on their SYNC0 event of the distributed
    /// clocks, or `free-run`, on the frame's arrival.
    #[serde(default)]
    pub sync: SyncMode,
    /// With `sync = "dc"`: the MainDevice's frame passes the drives this long after their SYNC0
    /// event [µs]; the outputs it brings are taken at the next SYNC0.
    #[serde(default = "EthercatSection::default_sync0_shift_us")]
    pub sync0_shift_us: f64,
    /// With `sync = "dc"`: FRMW datagrams of the static drift compensation during the bring-up
    /// (the drives' clocks settle on the reference clock before SYNC0 starts).
    #[serde(default = "EthercatSection::default_dc_static_sync_iterations")]
    pub dc_static_sync_iterations: u32,
    /// Every drive's sync error counter limit (object 0x10F1:02), written during the bring-up:
    /// each SYNC0 a drive goes without outputs adds 3 to its counter, each good frame takes 1
    /// off, and past the limit the drive faults (0x8700). 4, what drives ship with, faults them
    /// on two missed cycles in a row; a larger limit rides out longer stalls of the MainDevice
    /// and takes as much longer to stop the drives when it is really gone.
    #[serde(default = "EthercatSection::default_sync_error_limit")]
    pub sync_error_limit: u32,
    /// PDO profiles of the cell's drives besides the built-in ones
    /// ([`PdoProfile::BUILTIN`]).
    #[serde(default)]
    pub profiles: Vec<PdoProfile>,
    /// One entry per joint.
    pub drives: Vec<DriveEntry>,
}

/// How the drives synchronise to the bus cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SyncMode {
    /// Distributed clocks: the drives apply outputs and latch inputs on SYNC0, and the
    /// MainDevice keeps its cycle at a fixed phase to SYNC0.
    #[default]
    Dc,
    /// No distributed clocks: the drives act on the frame's arrival.
    FreeRun,
}

impl SyncMode {
    /// The name in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            SyncMode::Dc => "dc",
            SyncMode::FreeRun => "free-run",
        }
    }
}

/// Rotation sense of a drive relative to its joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriveDirection {
    /// Positive counts and torque turn the joint positively.
    Positive,
    /// Counts and torque are negated.
    Negative,
}

impl DriveDirection {
    pub fn sign(self) -> f64 {
        match self {
            DriveDirection::Positive => 1.0,
            DriveDirection::Negative => -1.0,
        }
    }
}

/// `[[ethercat.drives]]`: one CiA 402 drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveEntry {
    /// Joint index 0..2 this drive moves.
    pub joint: u8,
    /// Position on the bus: 0 is the first SubDevice after the MainDevice.
    pub position: u16,
    /// Expected vendor id (SII EEPROM word 0x08).
    pub vendor_id: u32,
    /// Expected product code (SII EEPROM word 0x0A).
    pub product_id: u32,
    /// Encoder counts per motor revolution (object 0x6064 is in these counts).
    pub encoder_counts_per_rev: u32,
    /// Motor revolutions per joint revolution.
    pub gear_ratio: f64,
    /// Rated motor torque, object 0x6076 [N·m]: 1000 ‰ of target torque 0x6071.
    pub rated_torque_nm: f64,
    /// `positive` or `negative`.
    pub direction: DriveDirection,
    /// Encoder count at joint angle 0.
    pub zero_offset_counts: i64,
    /// The drive's PDO profile: a built-in one or one of `[[ethercat.profiles]]`.
    #[serde(default = "DriveEntry::default_profile")]
    pub profile: String,
    /// The `[[conveyors]]` name of the belt whose encoder is wired to this drive's auxiliary
    /// encoder input: the drive reports its count in 0x60E4:01 (additional position actual
    /// value), which its PDO profile must map ([`ethercat_profile::BELT_ENCODER`]; the built-in
    /// `delta-flexible` maps it for such a drive). One drive per conveyor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub belt_encoder: Option<String>,
}

impl DriveEntry {
    /// The emulated drive's profile.
    pub fn default_profile() -> String {
        ethercat_profile::FLEXIBLE.into()
    }
}

impl EthercatSection {
    /// The shipped section: three identical drives at bus positions 0, 1, 2 (the emulator's
    /// identity).
    pub fn shipped() -> Self {
        let drive = |joint: u8| DriveEntry {
            joint,
            position: u16::from(joint),
            vendor_id: 0x0000_0de1,
            product_id: 0x0000_0402,
            encoder_counts_per_rev: 1 << 20,
            gear_ratio: 20.0,
            rated_torque_nm: 2.0,
            direction: DriveDirection::Positive,
            zero_offset_counts: 0,
            profile: DriveEntry::default_profile(),
            // The shipped belt's encoder is on the first drive's auxiliary input.
            belt_encoder: (joint == 0).then(|| "infeed".to_string()),
        };
        Self {
            interface: "eth1".into(),
            pdu_timeout_s: 0.2,
            pdu_retries: 2,
            state_transition_timeout_s: 5.0,
            reinit_interval_s: 0.5,
            sm_watchdog_ms: Self::default_sm_watchdog_ms(),
            sync: SyncMode::Dc,
            sync0_shift_us: Self::default_sync0_shift_us(),
            dc_static_sync_iterations: Self::default_dc_static_sync_iterations(),
            sync_error_limit: Self::default_sync_error_limit(),
            profiles: Vec::new(),
            drives: vec![drive(0), drive(1), drive(2)],
        }
    }

    /// 100 ms, the ESC's own default (divider 2498, 1000 steps of 100 µs).
    pub fn default_sm_watchdog_ms() -> f64 {
        100.0
    }

    /// 50 µs: a tenth of the shipped 2 kHz cycle, which leaves the rest for a late wake-up.
    pub fn default_sync0_shift_us() -> f64 {
        50.0
    }

    /// 10000, ethercrab's default (about a second on a 100 Mbit/s segment).
    pub fn default_dc_static_sync_iterations() -> u32 {
        10_000
    }

    /// 4, what drives ship with (ETG.1020): two missed SYNC0 events in a row fault a drive.
    pub fn default_sync_error_limit() -> u32 {
        4
    }

    /// The sync error counter limit as object 0x10F1:02 holds it (validated to fit).
    pub fn sync_error_limit_object(&self) -> u16 {
        u16::try_from(self.sync_error_limit).unwrap_or(u16::MAX)
    }

    /// SYNC0 events a drive goes without outputs, from a counter at 0, before it faults.
    pub fn sync_errors_to_fault(&self) -> u32 {
        (self.sync_error_limit + 1).div_ceil(3)
    }

    /// The profile `name`: a built-in one, else one of `[[ethercat.profiles]]`.
    pub fn profile(&self, name: &str) -> Option<PdoProfile> {
        ethercat_profile::resolve(name, &self.profiles)
    }

    /// The process data of drive `d`: the profile it names, with the belt encoder entry when it
    /// reads a belt and its profile is `delta-flexible` (see [`ethercat_profile::of_drive`]).
    /// Both the MainDevice and the emulator take a drive's PDOs from here.
    pub fn drive_profile(&self, d: &DriveEntry) -> Option<PdoProfile> {
        ethercat_profile::of_drive(&d.profile, d.belt_encoder.is_some(), &self.profiles)
    }

    /// For each of `conveyors` (`[[conveyors]]` order): the joint whose drive reads its belt
    /// encoder, if one does (`belt_encoder`). Conveyors beyond [`CONVEYORS_MAX`] are not
    /// carried (the configuration refuses them).
    pub fn belt_encoder_joints(
        &self,
        conveyors: &[ConveyorSection],
    ) -> [Option<u8>; CONVEYORS_MAX] {
        let mut joints = [None; CONVEYORS_MAX];
        for (slot, c) in joints.iter_mut().zip(conveyors) {
            *slot = self
                .drives
                .iter()
                .find(|d| d.belt_encoder.as_deref() == Some(c.name.as_str()))
                .map(|d| d.joint);
        }
        joints
    }

    /// The names of every profile a drive may name.
    pub fn profile_names(&self) -> Vec<String> {
        PdoProfile::BUILTIN
            .iter()
            .map(|n| n.to_string())
            .chain(self.profiles.iter().map(|p| p.name.clone()))
            .collect()
    }

    /// The drive of joint `j`.
    pub fn drive_of_joint(&self, j: usize) -> Option<&DriveEntry> {
        self.drives.iter().find(|d| usize::from(d.joint) == j)
    }
}

fn invalid(file: &Path, key: String, value: String, allowed: String) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        key,
        value,
        allowed,
    }
}

fn float_in(file: &Path, key: &str, v: f64, (lo, hi): (f64, f64)) -> Result<(), ConfigError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        return Ok(());
    }
    let leaf = key.rsplit('.').next().unwrap_or(key);
    Err(invalid(
        file,
        key.into(),
        toml_float(v),
        format!("{} <= {leaf} <= {}", toml_float(lo), toml_float(hi)),
    ))
}

/// Checks `[ethercat]`; `torque_limit_nm` is `[cell].torque_limit_nm`, which every drive must be
/// able to command within the INT16 range of its target torque; `control_period_s` is
/// `[cell].control_period_s`, the bus cycle the sync-manager watchdog must span; `conveyors`
/// are `[[conveyors]]`, the belts a drive's `belt_encoder` may name.
pub(crate) fn validate(
    s: &EthercatSection,
    torque_limit_nm: f64,
    control_period_s: f64,
    conveyors: &[ConveyorSection],
    file: &Path,
) -> Result<(), ConfigError> {
    if let Err(rule) = InterfaceName::new(&s.interface) {
        return Err(invalid(
            file,
            "ethercat.interface".into(),
            format!("{:?}", s.interface),
            rule.into(),
        ));
    }
    float_in(
        file,
        "ethercat.pdu_timeout_s",
        s.pdu_timeout_s,
        PDU_TIMEOUT_RANGE_S,
    )?;
    if s.pdu_retries > PDU_RETRIES_MAX {
        return Err(invalid(
            file,
            "ethercat.pdu_retries".into(),
            s.pdu_retries.to_string(),
            format!("0 <= pdu_retries <= {PDU_RETRIES_MAX}"),
        ));
    }
    float_in(
        file,
        "ethercat.state_transition_timeout_s",
        s.state_transition_timeout_s,
        STATE_TIMEOUT_RANGE_S,
    )?;
    float_in(
        file,
        "ethercat.reinit_interval_s",
        s.reinit_interval_s,
        REINIT_INTERVAL_RANGE_S,
    )?;
    float_in(
        file,
        "ethercat.sm_watchdog_ms",
        s.sm_watchdog_ms,
        SM_WATCHDOG_RANGE_MS,
    )?;
    let min_ms = SM_WATCHDOG_MIN_CYCLES * control_period_s * 1000.0;
    if s.sm_watchdog_ms < min_ms {
        return Err(invalid(
            file,
            "ethercat.sm_watchdog_ms".into(),
            toml_float(s.sm_watchdog_ms),
            format!(
                "sm_watchdog_ms >= {} ({SM_WATCHDOG_MIN_CYCLES} bus cycles of \
                 cell.control_period_s = {})",
                toml_float(min_ms),
                toml_float(control_period_s)
            ),
        ));
    }
    let shift_max_us = SYNC0_SHIFT_MAX_CYCLE_FRACTION * control_period_s * 1e6;
    if !(s.sync0_shift_us.is_finite() && (0.0..=shift_max_us).contains(&s.sync0_shift_us)) {
        return Err(invalid(
            file,
            "ethercat.sync0_shift_us".into(),
            toml_float(s.sync0_shift_us),
            format!(
                "0 <= sync0_shift_us <= {} (half the bus cycle cell.control_period_s = {}: the \
                 rest is the margin for a late frame before the next SYNC0)",
                toml_float(shift_max_us),
                toml_float(control_period_s)
            ),
        ));
    }
    if s.dc_static_sync_iterations > DC_STATIC_SYNC_ITERATIONS_MAX {
        return Err(invalid(
            file,
            "ethercat.dc_static_sync_iterations".into(),
            s.dc_static_sync_iterations.to_string(),
            format!("0 <= dc_static_sync_iterations <= {DC_STATIC_SYNC_ITERATIONS_MAX}"),
        ));
    }
    let (lo, hi) = SYNC_ERROR_LIMIT_RANGE;
    if !(lo..=hi).contains(&s.sync_error_limit) {
        return Err(invalid(
            file,
            "ethercat.sync_error_limit".into(),
            s.sync_error_limit.to_string(),
            format!("{lo} <= sync_error_limit <= {hi} (object 0x10F1:02 is a UINT16)"),
        ));
    }
    for (i, p) in s.profiles.iter().enumerate() {
        let key = format!("ethercat.profiles[{i}]");
        ethercat_profile::validate(p, &key, file)?;
        if let Some(j) = s.profiles[..i].iter().position(|o| o.name == p.name) {
            return Err(invalid(
                file,
                format!("{key}.name"),
                format!("{:?}", p.name),
                format!("a distinct name (profiles[{j}] is {:?})", p.name),
            ));
        }
    }
    if s.drives.len() != ETHERCAT_DRIVES {
        return Err(invalid(
            file,
            "ethercat.drives".into(),
            format!("{} entries", s.drives.len()),
            format!("exactly {ETHERCAT_DRIVES} entries, one per joint"),
        ));
    }
    for (i, d) in s.drives.iter().enumerate() {
        let key = |leaf: &str| format!("ethercat.drives[{i}].{leaf}");
        if usize::from(d.joint) >= ETHERCAT_DRIVES {
            return Err(invalid(
                file,
                key("joint"),
                d.joint.to_string(),
                format!("0 <= joint <= {}", ETHERCAT_DRIVES - 1),
            ));
        }
        if let Some(other) = s.drives[..i].iter().position(|o| o.joint == d.joint) {
            return Err(invalid(
                file,
                key("joint"),
                d.joint.to_string(),
                format!(
                    "each joint once (drives[{other}] already moves joint {})",
                    d.joint
                ),
            ));
        }
        if d.position > MAX_BUS_POSITION {
            return Err(invalid(
                file,
                key("position"),
                d.position.to_string(),
                format!("0 <= position <= {MAX_BUS_POSITION}"),
            ));
        }
        if let Some(other) = s.drives[..i].iter().position(|o| o.position == d.position) {
            return Err(invalid(
                file,
                key("position"),
                d.position.to_string(),
                format!(
                    "a distinct bus position (drives[{other}] is at {})",
                    d.position
                ),
            ));
        }
        let (lo, hi) = COUNTS_PER_REV_RANGE;
        if !(lo..=hi).contains(&d.encoder_counts_per_rev) {
            return Err(invalid(
                file,
                key("encoder_counts_per_rev"),
                d.encoder_counts_per_rev.to_string(),
                format!("{lo} <= encoder_counts_per_rev <= {hi}"),
            ));
        }
        float_in(file, &key("gear_ratio"), d.gear_ratio, GEAR_RATIO_RANGE)?;
        float_in(
            file,
            &key("rated_torque_nm"),
            d.rated_torque_nm,
            RATED_TORQUE_RANGE_NM,
        )?;
        if !(i64::from(i32::MIN)..=i64::from(i32::MAX)).contains(&d.zero_offset_counts) {
            return Err(invalid(
                file,
                key("zero_offset_counts"),
                d.zero_offset_counts.to_string(),
                format!("{} <= zero_offset_counts <= {}", i32::MIN, i32::MAX),
            ));
        }
        let Some(profile) = s.profile(&d.profile) else {
            return Err(invalid(
                file,
                key("profile"),
                format!("{:?}", d.profile),
                format!("one of the profiles {:?}", s.profile_names()),
            ));
        };
        // The torque limit must be commandable: τ_max / (gear · rated) · 1000 ≤ 32767 units of
        // the profile's torque unit.
        let units = torque_limit_nm / (d.gear_ratio * d.rated_torque_nm) * 1000.0
            / profile.torque_unit_permille;
        if units > MAX_TORQUE_PERMILLE {
            return Err(invalid(
                file,
                key("rated_torque_nm"),
                toml_float(d.rated_torque_nm),
                format!(
                    "gear_ratio * rated_torque_nm >= {} N·m, so that cell.torque_limit_nm = {} \
                     fits the drive's INT16 target torque in per mille",
                    toml_float(
                        torque_limit_nm * 1000.0
                            / (MAX_TORQUE_PERMILLE * profile.torque_unit_permille)
                    ),
                    toml_float(torque_limit_nm)
                ),
            ));
        }
        if let Some(belt) = &d.belt_encoder {
            check_belt_encoder(s, i, belt, conveyors, file)?;
        }
    }
    Ok(())
}

/// `ethercat.drives[i].belt_encoder = belt`: the conveyor exists, no other drive reads it, and
/// the drive's process data carries 0x60E4:01.
fn check_belt_encoder(
    s: &EthercatSection,
    i: usize,
    belt: &str,
    conveyors: &[ConveyorSection],
    file: &Path,
) -> Result<(), ConfigError> {
    let d = &s.drives[i];
    let key = format!("ethercat.drives[{i}].belt_encoder");
    if !conveyors.iter().any(|c| c.name == belt) {
        let names: Vec<&str> = conveyors.iter().map(|c| c.name.as_str()).collect();
        return Err(invalid(
            file,
            key,
            format!("{belt:?}"),
            format!("the name of one of the [[conveyors]]: {names:?}"),
        ));
    }
    if let Some(j) = s.drives[..i]
        .iter()
        .position(|o| o.belt_encoder.as_deref() == Some(belt))
    {
        return Err(invalid(
            file,
            key,
            format!("{belt:?}"),
            format!("one drive per conveyor (drives[{j}] already reads {belt:?})"),
        ));
    }
    let maps = s.drive_profile(d).is_some_and(|p| p.maps_belt_encoder());
    if !maps {
        let e = ethercat_profile::BELT_ENCODER;
        return Err(invalid(
            file,
            key,
            format!("{belt:?}"),
            format!(
                "a drive whose PDO profile maps {:#06X}:{:02} (additional position actual \
                 value, INT32, {} bits) in its inputs; the drive at bus position {} (joint {}) \
                 is of profile {:?}, which does not: name a profile that maps it \
                 (\"{}\" does, a fixed one only if the drive's own mapping has it)",
                e.index,
                e.sub,
                e.bits,
                d.position,
                d.joint,
                d.profile,
                ethercat_profile::FLEXIBLE
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_interface_name_is_what_the_kernel_takes() {
        for ok in ["eth1", "enp3s0", "veth-sim.7", "a23456789012345"] {
            assert_eq!(InterfaceName::new(ok).unwrap().as_str(), ok);
        }
        for bad in ["", "a234567890123456", "a/b", "eth:1", "eth 1", "ethé"] {
            assert_eq!(InterfaceName::new(bad), Err(InterfaceName::RULE), "{bad:?}");
        }
    }

    fn check(s: &EthercatSection) -> Result<(), String> {
        validate(
            s,
            100.0,
            0.0005,
            &[ConveyorSection::shipped()],
            Path::new("cell.toml"),
        )
        .map_err(|e| e.to_string())
    }

    fn load_with(from: &str, to: &str) -> String {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
        let text = std::fs::read_to_string(path).unwrap();
        assert!(text.contains(from), "{from}");
        let text = text.replacen(from, to, 1);
        crate::CellConfig::from_toml_str(&text, Path::new("cell.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    #[test]
    fn the_file_loader_names_the_ethercat_key() {
        let e = load_with("direction = \"positive\"", "direction = \"up\"");
        assert!(e.contains("ethercat.drives[0].direction"), "{e}");
        let e = load_with("gear_ratio = 20.0 ", "gear_ratio = 0.0 ");
        assert!(
            e.starts_with("cell.toml: ethercat.drives[0].gear_ratio = 0 is out of range"),
            "{e}"
        );
        let e = load_with("pdu_retries = 2 ", "pdu_retry = 2 ");
        assert!(e.contains("pdu_retry"), "{e}");
        let e = load_with("sm_watchdog_ms = 100.0 ", "sm_watchdog_ms = \"fast\" ");
        assert!(e.contains("sm_watchdog_ms"), "{e}");
    }

    #[test]
    fn the_sm_watchdog_is_in_the_esc_range_and_spans_three_bus_cycles() {
        let mut s = EthercatSection::shipped();
        s.sm_watchdog_ms = 7000.0;
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.sm_watchdog_ms = 7000 is out of range (allowed: 1 <= \
             sm_watchdog_ms <= 6553.5)"
        );
        s.sm_watchdog_ms = f64::NAN;
        assert!(check(&s).unwrap_err().contains("sm_watchdog_ms = nan"));
        s.sm_watchdog_ms = 1.2;
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.sm_watchdog_ms = 1.2 is out of range (allowed: sm_watchdog_ms \
             >= 1.5 (3 bus cycles of cell.control_period_s = 0.0005))"
        );
        s.sm_watchdog_ms = 1.5;
        check(&s).unwrap();
        // A configuration without the key gets the ESC's default.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let line = text
            .lines()
            .find(|l| l.starts_with("sm_watchdog_ms"))
            .expect("shipped key");
        let text = text.replacen(line, "", 1);
        let cfg = crate::CellConfig::from_toml_str(&text, Path::new("cell.toml")).unwrap();
        assert_eq!(cfg.ethercat.unwrap().sm_watchdog_ms, 100.0);
    }

    #[test]
    fn the_sync_error_limit_fits_object_0x10f1_and_defaults_to_what_drives_ship_with() {
        let mut s = EthercatSection::shipped();
        assert_eq!(s.sync_error_limit, 4);
        assert_eq!(s.sync_errors_to_fault(), 2, "two missed SYNC0 in a row");
        for bad in [0, 65_536] {
            s.sync_error_limit = bad;
            assert_eq!(
                check(&s).unwrap_err(),
                format!(
                    "cell.toml: ethercat.sync_error_limit = {bad} is out of range (allowed: 1 <= \
                     sync_error_limit <= 65535 (object 0x10F1:02 is a UINT16))"
                )
            );
        }
        s.sync_error_limit = 1500;
        check(&s).unwrap();
        assert_eq!(
            (s.sync_error_limit_object(), s.sync_errors_to_fault()),
            (1500, 501)
        );
        let e = load_with("sync_error_limit = 4 ", "sync_error_limit = -3 ");
        assert!(e.contains("sync_error_limit"), "{e}");
        // A configuration without the key gets the drives' own default.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let line = text
            .lines()
            .find(|l| l.starts_with("sync_error_limit"))
            .expect("shipped key");
        let text = text.replacen(line, "", 1);
        let cfg = crate::CellConfig::from_toml_str(&text, Path::new("cell.toml")).unwrap();
        assert_eq!(cfg.ethercat.unwrap().sync_error_limit, 4);
    }

    #[test]
    fn the_sync_mode_and_the_sync0_shift_are_checked() {
        let mut s = EthercatSection::shipped();
        assert_eq!(s.sync, SyncMode::Dc);
        s.sync0_shift_us = 250.0;
        check(&s).unwrap();
        s.sync0_shift_us = 250.5;
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.sync0_shift_us = 250.5 is out of range (allowed: 0 <= \
             sync0_shift_us <= 250 (half the bus cycle cell.control_period_s = 0.0005: the rest \
             is the margin for a late frame before the next SYNC0))"
        );
        s.sync0_shift_us = -1.0;
        assert!(check(&s).unwrap_err().contains("sync0_shift_us = -1 "));
        s.sync0_shift_us = f64::NAN;
        assert!(check(&s).unwrap_err().contains("sync0_shift_us = nan"));
        let mut s = EthercatSection::shipped();
        s.dc_static_sync_iterations = 100_001;
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.dc_static_sync_iterations = 100001 is out of range (allowed: 0 \
             <= dc_static_sync_iterations <= 100000)"
        );
        let e = load_with("sync = \"dc\"", "sync = \"dcx\"");
        assert!(e.contains("ethercat.sync"), "{e}");
        let e = load_with("sync = \"dc\"", "sync = \"free-run\"");
        assert_eq!(e, "", "free-run is a mode");
        // Without the keys: DC, with the defaults.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let text: String = text
            .lines()
            .filter(|l| {
                !l.starts_with("sync ")
                    && !l.starts_with("sync0_shift_us")
                    && !l.starts_with("dc_static_sync_iterations")
            })
            .map(|l| format!("{l}\n"))
            .collect();
        let cfg = crate::CellConfig::from_toml_str(&text, Path::new("cell.toml")).unwrap();
        let e = cfg.ethercat.unwrap();
        assert_eq!(e.sync, SyncMode::Dc);
        assert_eq!(e.sync0_shift_us, 50.0);
        assert_eq!(e.dc_static_sync_iterations, 10_000);
    }

    #[test]
    fn a_drive_names_a_built_in_or_a_configured_profile() {
        let e = load_with("profile = \"delta-flexible\"", "profile = \"sv660n\"");
        assert_eq!(
            e,
            "cell.toml: ethercat.drives[0].profile = \"sv660n\" is out of range (allowed: one \
             of the profiles [\"delta-flexible\", \"delta-fixed\"])"
        );
        let e = load_with("profile = \"delta-flexible\"", "profile = \"delta-fixed\"");
        assert!(
            e.contains("drives[0].belt_encoder"),
            "delta-fixed has no belt encoder: {e}"
        );
        let e = load_with(
            "profile = \"delta-flexible\"     # PDO profile: \"delta-flexible\", \"delta-fixed\" \
             or a [[ethercat.profiles]] name\nbelt_encoder = \"infeed\"",
            "profile = \"delta-fixed\"\n",
        );
        assert_eq!(e, "", "the fixed built-in profile");
        let table = "[[ethercat.profiles]]\nname = \"sv660n\"\nmapping = \"fixed\"\n\
                     rx_pdo = 0x1701\ntx_pdo = 0x1B01\n\
                     outputs = [{ index = 0x6040, bits = 16 }, { index = 0x6071, bits = 16 }]\n\
                     inputs = [{ index = 0x6041, bits = 16 }, { index = 0x6064, bits = 32 }, \
                     { index = 0x606C, bits = 32 }, { index = 0x6077, bits = 16 }, \
                     { index = 0x60FD, bits = 32 }]\n\
                     torque_unit_permille = 0.1\nvelocity_unit = { rpm = 0.1 }\n\
                     objects = [\"max-torque\"]\n\n";
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let text = text
            .replacen(
                "# One [[ethercat.drives]] entry per joint.\n",
                &format!("{table}# One [[ethercat.drives]] entry per joint.\n"),
                1,
            )
            .replacen("profile = \"delta-flexible\"", "profile = \"sv660n\"", 1)
            // The drive reads no belt: this profile has no 0x60E4.
            .replacen("belt_encoder = \"infeed\"", "", 1);
        let cfg = crate::CellConfig::from_toml_str(&text, Path::new("cell.toml")).unwrap();
        let ecat = cfg.ethercat.unwrap();
        let p = ecat.profile(&ecat.drives[0].profile).unwrap();
        assert_eq!(p.mapping, crate::MappingKind::Fixed);
        assert_eq!((p.rx_pdo, p.tx_pdo, p.bytes(false)), (0x1701, 0x1B01, 16));
        assert_eq!(p.velocity_unit, crate::VelocityUnit::Rpm(0.1));
        assert!(p.has(crate::OptionalObject::MaxTorque));
        // The torque unit enters the check that the torque limit is commandable: 0.1 ‰ per
        // unit needs ten times the rated torque of 1 ‰ per unit.
        let mut s = ecat.clone();
        s.drives[0].rated_torque_nm = 1.0;
        assert!(
            check(&s)
                .unwrap_err()
                .contains("gear_ratio * rated_torque_nm >= 30.518"),
            "{}",
            check(&s).unwrap_err()
        );
        let mut s = ecat;
        s.profiles.push(s.profiles[0].clone());
        assert!(check(&s).unwrap_err().contains(
            "ethercat.profiles[1].name = \"sv660n\" is out of range (allowed: a distinct name"
        ));
    }

    #[test]
    fn a_belt_encoder_names_a_conveyor_once_on_a_drive_whose_profile_maps_0x60e4() {
        let s = EthercatSection::shipped();
        assert_eq!(s.drives[0].belt_encoder.as_deref(), Some("infeed"));
        let p = s.drive_profile(&s.drives[0]).unwrap();
        assert!(p.maps_belt_encoder());
        assert!(!s.drive_profile(&s.drives[1]).unwrap().maps_belt_encoder());
        assert_eq!(
            s.belt_encoder_joints(&[ConveyorSection::shipped()]),
            [Some(0), None, None, None]
        );
        let mut s = EthercatSection::shipped();
        s.drives[0].belt_encoder = Some("outfeed".into());
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.drives[0].belt_encoder = \"outfeed\" is out of range (allowed: \
             the name of one of the [[conveyors]]: [\"infeed\"])"
        );
        let mut s = EthercatSection::shipped();
        s.drives[2].belt_encoder = Some("infeed".into());
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.drives[2].belt_encoder = \"infeed\" is out of range (allowed: \
             one drive per conveyor (drives[0] already reads \"infeed\"))"
        );
        let mut s = EthercatSection::shipped();
        s.drives[0].profile = ethercat_profile::FIXED.into();
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.drives[0].belt_encoder = \"infeed\" is out of range (allowed: \
             a drive whose PDO profile maps 0x60E4:01 (additional position actual value, \
             INT32, 32 bits) in its inputs; the drive at bus position 0 (joint 0) is of \
             profile \"delta-fixed\", which does not: name a profile that maps it \
             (\"delta-flexible\" does, a fixed one only if the drive's own mapping has it))"
        );
        // A fixed profile of a drive whose own mapping has the encoder is accepted.
        let mut mine = PdoProfile::builtin(ethercat_profile::FIXED).unwrap();
        mine.name = "fixed-with-encoder".into();
        mine.inputs.push(ethercat_profile::BELT_ENCODER);
        s.profiles.push(mine);
        s.drives[0].profile = "fixed-with-encoder".into();
        check(&s).unwrap();
        // No conveyors: nothing to read.
        let s = EthercatSection::shipped();
        assert!(
            validate(&s, 100.0, 0.0005, &[], Path::new("cell.toml"))
                .unwrap_err()
                .to_string()
                .contains("belt_encoder = \"infeed\"")
        );
        // From the file: the key is read, and a typo names it.
        let e = load_with("belt_encoder = \"infeed\"", "belt_encoder = \"infed\"");
        assert!(
            e.contains("ethercat.drives[0].belt_encoder = \"infed\""),
            "{e}"
        );
    }

    #[test]
    fn shipped_section_is_valid() {
        check(&EthercatSection::shipped()).unwrap();
    }

    #[test]
    fn errors_name_file_key_value_and_range() {
        let mut s = EthercatSection::shipped();
        s.pdu_timeout_s = 0.0;
        assert_eq!(
            check(&s).unwrap_err(),
            "cell.toml: ethercat.pdu_timeout_s = 0 is out of range (allowed: 0.0001 <= \
             pdu_timeout_s <= 10)"
        );
        let mut s = EthercatSection::shipped();
        s.drives[2].joint = 0;
        let e = check(&s).unwrap_err();
        assert!(e.contains("ethercat.drives[2].joint = 0"), "{e}");
        let mut s = EthercatSection::shipped();
        s.drives[1].position = 0;
        assert!(check(&s).unwrap_err().contains("drives[1].position"));
        let mut s = EthercatSection::shipped();
        s.drives.pop();
        assert!(check(&s).unwrap_err().contains("exactly 3 entries"));
        let mut s = EthercatSection::shipped();
        s.interface = "a/b".into();
        assert!(check(&s).unwrap_err().contains("ethercat.interface"));
        let mut s = EthercatSection::shipped();
        s.drives[0].rated_torque_nm = 0.1;
        s.drives[0].gear_ratio = 1.0;
        let e = check(&s).unwrap_err();
        assert!(e.contains("drives[0].rated_torque_nm = 0.1"), "{e}");
        let mut s = EthercatSection::shipped();
        s.drives[0].zero_offset_counts = i64::from(i32::MAX) + 1;
        assert!(check(&s).unwrap_err().contains("zero_offset_counts"));
        let mut s = EthercatSection::shipped();
        s.drives[0].encoder_counts_per_rev = 1;
        assert!(
            check(&s)
                .unwrap_err()
                .contains("encoder_counts_per_rev = 1")
        );
    }
}
