//! The job file: serde shapes and the value checks.

use crate::{Job, JobError};
use delta_config::{
    CellConfig, ConfigError, PlannerLimits, derived_float, parse_document, toml_float,
};
use delta_robot::{DeltaKinematics, LimitViolation, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Longest job or station name [characters].
pub const NAME_MAX_LEN: usize = 64;
/// Fewest and most stations of a job.
pub const STATIONS_RANGE: (usize, usize) = (2, 64);
/// Highest lift [m].
pub const LIFT_MAX_M: f64 = 0.5;
/// Heaviest payload [kg].
pub const PAYLOAD_MAX_KG: f64 = 50.0;
/// Longest dwell [s].
pub const DWELL_MAX_S: f64 = 60.0;

/// What happens at a station.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// The payload is taken: the transfers up to the next place station carry it.
    Pick,
    /// The payload is put down.
    Place,
    /// Nothing: the robot only passes through at rest.
    #[default]
    None,
}

/// One station of a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Station {
    /// Name, unique in the job.
    pub name: String,
    /// Platform centre at the station [m].
    pub xyz_m: [f64; 3],
    /// Time at rest on the station after arriving [s].
    pub dwell_s: f64,
    /// `pick`, `place` or `none` (default).
    #[serde(default)]
    pub action: Action,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JobFile {
    job: RawJob,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJob {
    name: String,
    cycles: u32,
    lift_m: f64,
    blend_radius_m: f64,
    #[serde(default)]
    payload_kg: f64,
    #[serde(default)]
    limits: RawLimits,
    stations: Vec<Station>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawLimits {
    tcp_speed_mps: Option<f64>,
    tcp_accel_mps2: Option<f64>,
    tcp_jerk_mps3: Option<f64>,
    torque_fraction: Option<f64>,
}

impl RawLimits {
    /// `[job.limits]` with the cell configuration's `[planner]` defaults filled in, checked.
    pub fn with_defaults(
        &self,
        cell: &CellConfig,
        origin: &Path,
    ) -> Result<PlannerLimits, JobError> {
        let defaults = cell.runtime.planner.limits;
        let limits = PlannerLimits {
            tcp_speed_mps: self.tcp_speed_mps.unwrap_or(defaults.tcp_speed_mps),
            tcp_accel_mps2: self.tcp_accel_mps2.unwrap_or(defaults.tcp_accel_mps2),
            tcp_jerk_mps3: self.tcp_jerk_mps3.unwrap_or(defaults.tcp_jerk_mps3),
            torque_fraction: self.torque_fraction.unwrap_or(defaults.torque_fraction),
        };
        limits.validate("job.limits", origin)?;
        Ok(limits)
    }
}

/// `[x, y, z]` as TOML writes it.
pub(crate) fn xyz_text(xyz: &[f64; 3]) -> String {
    format!(
        "[{}, {}, {}]",
        toml_float(xyz[0]),
        toml_float(xyz[1]),
        toml_float(xyz[2])
    )
}

pub(crate) struct Checker<'a> {
    pub file: &'a Path,
}

impl Checker<'_> {
    pub fn invalid(&self, key: impl Into<String>, value: String, allowed: String) -> JobError {
        JobError::Config(ConfigError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            value,
            allowed,
        })
    }

    /// `lo <= v <= hi` (or `lo < v` when `open_lo`), finite.
    pub fn float(
        &self,
        key: &str,
        v: f64,
        lo: f64,
        open_lo: bool,
        hi: f64,
    ) -> Result<(), JobError> {
        let above = if open_lo { v > lo } else { v >= lo };
        if v.is_finite() && above && v <= hi {
            return Ok(());
        }
        let name = key.rsplit('.').next().unwrap_or(key);
        let name = name.split('[').next().unwrap_or(name);
        let op = if open_lo { "<" } else { "<=" };
        Err(self.invalid(
            key,
            toml_float(v),
            format!("{} {op} {name} <= {}", toml_float(lo), toml_float(hi)),
        ))
    }

    pub fn name(&self, key: &str, name: &str) -> Result<(), JobError> {
        let length = name.chars().count();
        if name.trim().is_empty() || length > NAME_MAX_LEN || name.chars().any(char::is_control) {
            return Err(self.invalid(
                key,
                format!("{name:?}"),
                format!("1 to {NAME_MAX_LEN} printable characters, not blank"),
            ));
        }
        Ok(())
    }
}

pub(crate) fn parse(text: &str, origin: &Path, cell: &CellConfig) -> Result<Job, JobError> {
    let raw: JobFile = parse_document(text, origin)?;
    let raw = raw.job;
    let check = Checker { file: origin };
    check.name("job.name", &raw.name)?;
    check.float("job.lift_m", raw.lift_m, 0.0, true, LIFT_MAX_M)?;
    check
        .float(
            "job.blend_radius_m",
            raw.blend_radius_m,
            0.0,
            true,
            raw.lift_m,
        )
        .map_err(|_| {
            check.invalid(
                "job.blend_radius_m",
                toml_float(raw.blend_radius_m),
                format!(
                    "0 < blend_radius_m <= lift_m ({}), the shortest vertical leg",
                    toml_float(raw.lift_m)
                ),
            )
        })?;

    let limits = raw.limits.with_defaults(cell, origin)?;

    let (lo, hi) = STATIONS_RANGE;
    let count = raw.stations.len();
    if !(lo..=hi).contains(&count) {
        return Err(check.invalid(
            "job.stations",
            format!("{count} stations"),
            format!("{lo} to {hi} stations"),
        ));
    }
    for (i, station) in raw.stations.iter().enumerate() {
        let key = format!("job.stations[{i}]");
        check.name(&format!("{key}.name"), &station.name)?;
        if let Some(first) = raw.stations[..i]
            .iter()
            .position(|s| s.name == station.name)
        {
            return Err(check.invalid(
                format!("{key}.name"),
                format!("{:?}", station.name),
                format!("a name no other station has (job.stations[{first}] has it)"),
            ));
        }
        for (axis, v) in station.xyz_m.iter().enumerate() {
            if !v.is_finite() {
                return Err(check.invalid(
                    format!("{key}.xyz_m[{axis}]"),
                    toml_float(*v),
                    "xyz_m finite".into(),
                ));
            }
        }
        check.float(
            &format!("{key}.dwell_s"),
            station.dwell_s,
            0.0,
            false,
            DWELL_MAX_S,
        )?;
    }
    // The horizontal leg of every transfer must hold both corner blends.
    for i in 0..count {
        let (a, b) = (&raw.stations[i], &raw.stations[(i + 1) % count]);
        let across = ((b.xyz_m[0] - a.xyz_m[0]).powi(2) + (b.xyz_m[1] - a.xyz_m[1]).powi(2)).sqrt();
        if 2.0 * raw.blend_radius_m > across {
            return Err(check.invalid(
                "job.blend_radius_m",
                toml_float(raw.blend_radius_m),
                format!(
                    "blend_radius_m <= half the horizontal leg from station \"{}\" to \"{}\" ({} m)",
                    a.name,
                    b.name,
                    derived_float(across / 2.0)
                ),
            ));
        }
    }
    check_payload(raw.payload_kg, &raw.stations, origin)?;

    let kinematics = DeltaKinematics::new(cell.robot.geometry);
    for (i, station) in raw.stations.iter().enumerate() {
        if let Err(reason) = reachable_at_rest(&kinematics, cell, &station.xyz_m) {
            return Err(JobError::Unreachable {
                file: origin.to_path_buf(),
                key: format!("job.stations[{i}]"),
                station: station.name.clone(),
                xyz_m: station.xyz_m,
                reason: Box::new(reason),
            });
        }
    }
    Ok(Job {
        name: raw.name,
        cycles: raw.cycles,
        lift_m: raw.lift_m,
        blend_radius_m: raw.blend_radius_m,
        payload_kg: raw.payload_kg,
        limits,
        stations: raw.stations,
        origin: origin.to_path_buf(),
    })
}

/// `job.payload_kg`: within its range, and 0 unless some station picks and some station places.
pub(crate) fn check_payload(
    payload_kg: f64,
    stations: &[Station],
    origin: &Path,
) -> Result<(), JobError> {
    let check = Checker { file: origin };
    check.float("job.payload_kg", payload_kg, 0.0, false, PAYLOAD_MAX_KG)?;
    let picks = stations.iter().any(|s| s.action == Action::Pick);
    let places = stations.iter().any(|s| s.action == Action::Place);
    if payload_kg > 0.0 && !(picks && places) {
        return Err(check.invalid(
            "job.payload_kg",
            toml_float(payload_kg),
            "payload_kg = 0 unless a station has action = \"pick\" and one has action = \"place\""
                .into(),
        ));
    }
    Ok(())
}

/// Reach, joint position limits and singularity thresholds at rest at `xyz`.
pub(crate) fn reachable_at_rest(
    kinematics: &DeltaKinematics,
    cell: &CellConfig,
    xyz: &[f64; 3],
) -> Result<(), LimitViolation> {
    let p = Vector3::from(*xyz);
    let q = kinematics.ik(&p)?;
    let terms = kinematics.terms_at(&q, &p)?;
    cell.robot
        .limits
        .check(&terms, &Vector3::zeros(), &cell.robot.geometry)?;
    Ok(())
}
