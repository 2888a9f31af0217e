//! The configuration of one delta-rt cell: `config/delta-rt.toml`.
//!
//! One TOML file holds the cell (name, control period, torque limit), the robot (geometry, mass
//! properties, workspace limits), the plant scenarios, the controller gain profiles and the
//! reference trajectories. [`CellConfig::load`] reads, parses and validates it; the result holds
//! the parameter structs of `delta-robot`, `delta-law` and `delta-trajectory` as they are, so
//! a tool passes them on without conversion.
//!
//! Validation (after serde, which already rejects unknown keys, missing keys and wrong types):
//! every float finite and inside its documented range, the cross-key rules (`joint_min_rad <
//! joint_max_rad`, initial adaptive estimates within `b_max`, ...), a geometry that closes, the
//! required map entries, and every trajectory inside the workspace at every control period. The
//! ranges are written next to each key in the shipped file. A gain's range is its declaration's
//! (`delta_law::spec`), which this check walks; a test holds the file's comments to it. The first
//! breach is returned as one [`ConfigError`] whose text names the file, the key path, the value
//! and the allowed range:
//!
//! ```text
//! config/delta-rt.toml: profiles.table1.instsmc.omega1 = 2.5 is out of range (allowed: 1 < omega1 < 2)
//! ```
//!
//! Geometry rule: all lengths positive, the forearm longer than the radial gap `|R − r|`, and the
//! platform straight below the base centre at `z = −l` (forearm length) reachable by the knee-out
//! inverse kinematics with a regular Jacobian. Each trajectory is then checked sample by sample by
//! [`Trajectory::check_workspace`] (reach, joint position and rate limits, singularity thresholds),
//! which covers its start pose.

mod belt_sim;
mod bridge;
mod conveyor;
mod decimation;
mod error;
mod ethercat;
pub mod ethercat_profile;
mod parse;
mod runtime;
mod validate;

pub use belt_sim::{DEFAULT_BELT_SEED, belt_seed};
pub use bridge::{
    BRIDGE_DECIMATION_MAX, BRIDGE_ENDPOINTS_MAX, BridgeMode, BridgeSection, Endpoint,
    validate_endpoints,
};
pub use conveyor::{
    BeltSimSection, CAMERAS_MAX, CONVEYOR_NAME_MAX_LEN, CONVEYORS_MAX, CameraSection,
    CameraSimSection, ConveyorSection, StopEntry, VariationKind,
};
pub use decimation::{
    DECIMATION_MAX, Decimation, decimated_services, decimation_due, decimation_table,
};
pub use error::{ConfigError, Location};
pub use ethercat::{
    DriveDirection, DriveEntry, ETHERCAT_DRIVES, EthercatSection, InterfaceName, SyncMode,
};
pub use ethercat_profile::{MappingKind, OptionalObject, PdoEntry, PdoProfile, VelocityUnit};
pub use parse::{parse_document, trajectory_kind};
pub use runtime::{
    ClockMode, CollisionSection, ControllerSection, IoBackend, IoSection, IpcSection,
    LogCompression, LoggerMode, LoggerSection, PlannerLimits, PlannerSection, RealtimePlacement,
    RealtimeRequirement, RuntimeSections, WakeMode,
};
pub use validate::{
    CELL_NAME_MAX_LEN, CIRCLE_RATE_RANGE_RADPS, CONTROL_PERIOD_MAX_S, CONTROL_PERIOD_MIN_S,
    CYCLE_CREATION_TIMEOUT_RANGE_MS, GL_MEMORY_MAX_SAMPLES, INITIAL_OFFSET_MAX_RAD,
    TRAJECTORY_DURATION_MAX_S, derived_float, toml_float, validate_profile,
};

use delta_law::GainProfile;
use delta_robot::{DeltaModel, Geometry, MassParams, ModelParams, PlantKnobs, WorkspaceLimits};
use delta_trajectory::{CirclePath, DoorPath, Trajectory};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The default file, relative to the workspace root.
pub const DEFAULT_RELATIVE_PATH: &str = "config/delta-rt.toml";
/// Environment variable naming the configuration file when no workspace is found.
pub const CONFIG_ENV_VAR: &str = "DELTA_RT_CONFIG";
/// The system-wide file, the last resort.
pub const SYSTEM_PATH: &str = "/etc/delta-rt/delta-rt.toml";

/// Scenarios every configuration defines (CONTROL.md §3.2).
pub const REQUIRED_SCENARIOS: [&str; 2] = ["paper", "robust"];
/// Gain profiles every configuration defines (CONTROL.md §5.3).
pub const REQUIRED_PROFILES: [&str; 2] = ["table1", "recommended"];
/// Trajectories every configuration defines (CONTROL.md §4).
pub const REQUIRED_TRAJECTORIES: [&str; 2] = ["door", "circle"];

/// `[cell]`: what the processes of one cell share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellSection {
    /// Cell name, the prefix of the cell's IPC services (`delta/<name>/...`): 1 to 64 characters
    /// from `A-Z a-z 0-9 _ -`.
    pub name: String,
    /// Control period Ts [s], 1e-5 ≤ Ts ≤ 0.01 (CONTROL.md §5.1: 0.0005).
    pub control_period_s: f64,
    /// Torque saturation τ_max per joint, output side [N·m] (CONTROL.md §8.1: 100).
    pub torque_limit_nm: f64,
}

/// `[robot]`: the robot's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// `[robot.geometry]` (CONTROL.md §2.2).
    pub geometry: Geometry,
    /// `[robot.mass]` (CONTROL.md §3.3).
    pub mass: MassParams,
    /// `[robot.limits]` (CONTROL.md §2.6).
    pub limits: WorkspaceLimits,
    /// `[robot.model]`, or the `[robot.model]` of the file `[robot] model_file` names (relative
    /// to the configuration's directory): the lumped model the cell's controllers, planner and
    /// tools use instead of the one of `[robot.mass]` (`deltactl identify` writes it). None: the
    /// nominal model of `[robot.mass]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelParams>,
}

/// A validated cell configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct CellConfig {
    pub cell: CellSection,
    pub robot: RobotSection,
    /// `[scenarios.NAME]`: plant model-error knobs; `paper` and `robust` always present.
    pub scenarios: BTreeMap<String, PlantKnobs>,
    /// `[profiles.NAME]`: gains of the four laws; `table1` and `recommended` always present.
    pub profiles: BTreeMap<String, GainProfile>,
    /// `[trajectories.NAME]` with `kind = "door" | "circle"`; `door` and `circle` always present.
    pub trajectories: BTreeMap<String, Trajectory>,
    /// `[ipc]`, `[controller]`, `[io]`, `[planner]`, `[logger]`: how the processes run.
    pub runtime: RuntimeSections,
    /// `[ethercat]`: the drives of `delta-ethercat-io` (optional).
    pub ethercat: Option<EthercatSection>,
    /// `[bridge]`: the cell over Zenoh, for `delta-bridge` (optional).
    pub bridge: Option<BridgeSection>,
    /// `[[conveyors]]`: the belts under the robot, in the order their counts travel (none for a
    /// cell that only visits stations).
    pub conveyors: Vec<ConveyorSection>,
    /// `[[cameras]]`: the cameras that see items on the belts.
    pub cameras: Vec<CameraSection>,
}

/// `section.name`, quoting a name that is not a bare TOML key.
pub(crate) fn entry_key(section: &str, name: &str) -> String {
    if !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        format!("{section}.{name}")
    } else {
        format!("{section}.{name:?}")
    }
}

impl CellConfig {
    /// Reads, parses and validates the file at `path`.
    pub fn load(path: &Path) -> Result<CellConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates TOML text; `origin` is the file name the errors carry.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<CellConfig, ConfigError> {
        let parsed = parse::parse(text, origin)?;
        let robot = parse::resolve_robot(parsed.raw.robot, origin)?;
        let config = CellConfig {
            cell: parsed.raw.cell,
            robot,
            scenarios: parsed.raw.scenarios,
            profiles: parsed.raw.profiles,
            trajectories: parsed.trajectories,
            runtime: RuntimeSections {
                ipc: parsed.raw.ipc,
                controller: parsed.raw.controller,
                io: parsed.raw.io,
                planner: parsed.raw.planner,
                logger: parsed.raw.logger,
            },
            ethercat: parsed.raw.ethercat,
            bridge: parsed.raw.bridge,
            conveyors: parsed.raw.conveyors,
            cameras: parsed.raw.cameras,
        };
        config.validate(origin)?;
        Ok(config)
    }

    /// Runs the load-time checks on a configuration built in code; `origin` names it in errors.
    pub fn validate(&self, origin: &Path) -> Result<(), ConfigError> {
        validate::validate(self, origin)
    }

    /// The configuration docs/CONTROL.md describes, from the crates' constants: what the shipped
    /// `config/delta-rt.toml` holds (a test keeps the two equal).
    pub fn spec() -> CellConfig {
        fn map<V: Copy>(entries: &[(&str, V)]) -> BTreeMap<String, V> {
            entries.iter().map(|(k, v)| (k.to_string(), *v)).collect()
        }
        CellConfig {
            cell: CellSection {
                name: "cell0".into(),
                control_period_s: 0.0005,
                torque_limit_nm: 100.0,
            },
            robot: RobotSection {
                geometry: Geometry::RL5,
                mass: MassParams::RL5,
                limits: WorkspaceLimits::SPEC,
                model: None,
            },
            scenarios: map(&[
                ("paper", PlantKnobs::PAPER),
                ("robust", PlantKnobs::ROBUST),
                ("identify", PlantKnobs::IDENTIFY),
            ]),
            profiles: map(&[
                ("table1", GainProfile::TABLE1),
                ("recommended", GainProfile::RECOMMENDED),
            ]),
            trajectories: map(&[
                ("door", Trajectory::Door(DoorPath::SPEC)),
                ("circle", Trajectory::Circle(CirclePath::SPEC)),
            ]),
            runtime: RuntimeSections::shipped(),
            ethercat: Some(EthercatSection::shipped()),
            bridge: Some(BridgeSection::shipped()),
            conveyors: vec![ConveyorSection::shipped()],
            cameras: vec![CameraSection::shipped()],
        }
    }

    /// The configuration file to use when none is given, first match wins:
    ///
    /// 1. the file named by `$DELTA_RT_CONFIG`, when set and not empty (an explicit choice wins);
    /// 2. `config/delta-rt.toml` under the workspace root found by walking up from the current
    ///    directory: the first ancestor (the current directory included) that has both a
    ///    `Cargo.toml` with a `[workspace]` table and that file;
    /// 3. `/etc/delta-rt/delta-rt.toml` (an installed cell).
    ///
    /// Only case 2 checks that the file exists; the others are returned as they are, so a missing
    /// file is reported by [`CellConfig::load`] with its path.
    pub fn default_path() -> PathBuf {
        let cwd = std::env::current_dir().ok();
        let env = std::env::var_os(CONFIG_ENV_VAR);
        default_path_from(cwd.as_deref(), env.as_deref())
    }

    /// The lumped model of the cell: `[robot.model]` (identified) when given, else the nominal
    /// one of `[robot.mass]`.
    pub fn model_params(&self) -> ModelParams {
        self.robot
            .model
            .unwrap_or_else(|| ModelParams::nominal(&self.robot.geometry, &self.robot.mass))
    }

    /// The cell's dynamics model carrying `payload_kg` more than the model's platform: the one
    /// place a controller, the planner, a job's plan and the lab's tools get it from.
    pub fn model(&self, payload_kg: f64) -> DeltaModel {
        DeltaModel::from_params(self.robot.geometry, &self.model_params(), payload_kg)
    }

    /// The scenario `name`; the error lists the names available.
    pub fn scenario(&self, name: &str) -> Result<&PlantKnobs, ConfigError> {
        lookup(&self.scenarios, "scenario", name)
    }

    /// The gain profile `name`; the error lists the names available.
    pub fn profile(&self, name: &str) -> Result<&GainProfile, ConfigError> {
        lookup(&self.profiles, "profile", name)
    }

    /// The conveyor `name` and its index (the place of its count in each cycle's state); the
    /// error lists the names available.
    pub fn conveyor(&self, name: &str) -> Result<(usize, &ConveyorSection), ConfigError> {
        self.conveyors
            .iter()
            .enumerate()
            .find(|(_, c)| c.name == name)
            .ok_or_else(|| ConfigError::UnknownName {
                kind: "conveyor",
                name: name.to_string(),
                available: self.conveyors.iter().map(|c| c.name.clone()).collect(),
            })
    }

    /// The trajectory `name`; the error lists the names available.
    pub fn trajectory(&self, name: &str) -> Result<&Trajectory, ConfigError> {
        lookup(&self.trajectories, "trajectory", name)
    }
}

fn lookup<'a, V>(
    map: &'a BTreeMap<String, V>,
    kind: &'static str,
    name: &str,
) -> Result<&'a V, ConfigError> {
    map.get(name).ok_or_else(|| ConfigError::UnknownName {
        kind,
        name: name.to_string(),
        available: map.keys().cloned().collect(),
    })
}

/// Whether `dir` is a Cargo workspace root (its `Cargo.toml` has a `[workspace]` table).
fn is_workspace_root(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("Cargo.toml"))
        .map(|text| text.lines().any(|line| line.trim() == "[workspace]"))
        .unwrap_or(false)
}

/// [`CellConfig::default_path`] with its inputs explicit.
fn default_path_from(cwd: Option<&Path>, env: Option<&std::ffi::OsStr>) -> PathBuf {
    if let Some(path) = env.filter(|p| !p.is_empty()) {
        return PathBuf::from(path);
    }
    if let Some(cwd) = cwd {
        for dir in cwd.ancestors() {
            let candidate = dir.join(DEFAULT_RELATIVE_PATH);
            if candidate.is_file() && is_workspace_root(dir) {
                return candidate;
            }
        }
    }
    PathBuf::from(SYSTEM_PATH)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_path_order() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let root = root.canonicalize().unwrap();
        let inside = root.join("shared/config/src");
        let env = std::ffi::OsStr::new("/somewhere/cell.toml");
        // 1. the variable wins, even inside the workspace
        assert_eq!(
            default_path_from(Some(&inside), Some(env)),
            PathBuf::from("/somewhere/cell.toml")
        );
        // 2. the workspace's file, from anywhere inside the workspace
        assert_eq!(
            default_path_from(Some(&inside), None),
            root.join(DEFAULT_RELATIVE_PATH)
        );
        assert_eq!(
            default_path_from(Some(&root), None),
            root.join(DEFAULT_RELATIVE_PATH)
        );
        // 3. neither: the system file (an empty variable counts as unset)
        assert_eq!(
            default_path_from(Some(Path::new("/")), Some(std::ffi::OsStr::new(""))),
            PathBuf::from(SYSTEM_PATH)
        );
        assert_eq!(default_path_from(None, None), PathBuf::from(SYSTEM_PATH));
    }

    #[test]
    fn entry_keys_quote_odd_names() {
        assert_eq!(entry_key("profiles", "table1"), "profiles.table1");
        assert_eq!(entry_key("profiles", "my gains"), "profiles.\"my gains\"");
    }
}
