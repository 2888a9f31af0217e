//! The conveyor job file: pick items off a belt within a pick zone and place each on a station.
//!
//! ```toml
//! [job]
//! name = "conveyor"
//! items = 0                       # items to pick; 0 = until stopped
//! lift_m = 0.05
//! payload_kg = 0.2
//!
//! [job.pick]
//! conveyor = "infeed"             # a [[conveyors]] name of the cell configuration
//! upstream_m = 0.35               # the pick zone along the belt's frame [m]
//! downstream_m = 0.85
//! dwell_s = 0.05                  # on the item while the gripper closes
//! order = "first-in"              # or "soonest"
//!
//! [job.place]
//! xyz_m = [0.0, 0.3, -1.0]
//! dwell_s = 0.05
//! ```
//!
//! Checked like a station job: unknown keys refused, every error naming the file, the key, the
//! value and the allowed range; the pick zone's corners (the belt's surface and `lift_m` above
//! its tallest item) and the place station (and `lift_m` above it) reachable at rest.

use crate::JobError;
use crate::file::{Checker, DWELL_MAX_S, LIFT_MAX_M, PAYLOAD_MAX_KG, RawLimits, reachable_at_rest};
use crate::intercept::{PickMotion, PickZone};
use delta_config::{CellConfig, PlannerLimits, parse_document, toml_float};
use delta_robot::DeltaKinematics;
use delta_trajectory::MotionLimits;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which queued item the robot takes next.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PickOrder {
    /// The item that came first (furthest downstream) that can still be picked.
    FirstIn,
    /// The item the robot can reach soonest.
    Soonest,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ConveyorJobFile {
    job: RawConveyorJob,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConveyorJob {
    name: String,
    items: u32,
    lift_m: f64,
    #[serde(default)]
    payload_kg: f64,
    #[serde(default)]
    limits: RawLimits,
    pick: RawPick,
    place: RawPlace,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPick {
    conveyor: String,
    upstream_m: f64,
    downstream_m: f64,
    dwell_s: f64,
    order: PickOrder,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlace {
    xyz_m: [f64; 3],
    dwell_s: f64,
}

/// Farthest pick-zone limit from the belt's origin [m].
pub const ZONE_MAX_M: f64 = 100.0;

/// A validated conveyor job.
#[derive(Debug, Clone, PartialEq)]
pub struct ConveyorJob {
    pub name: String,
    /// Items to pick; 0 = until stopped.
    pub items: u32,
    pub lift_m: f64,
    /// Mass of one item, carried from the grip to the place [kg].
    pub payload_kg: f64,
    /// `[job.limits]` with the cell configuration's `[planner]` defaults filled in.
    pub limits: PlannerLimits,
    /// The belt's index in the cell's `[[conveyors]]` (the place of its count in each cycle).
    pub conveyor: usize,
    pub conveyor_name: String,
    pub zone: PickZone,
    pub grip_dwell_s: f64,
    pub order: PickOrder,
    pub place_xyz_m: [f64; 3],
    pub place_dwell_s: f64,
    origin: PathBuf,
}

/// Whether a job file's text is a conveyor job (it has `[job.pick]`) rather than a station job.
pub fn is_conveyor_job(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| t.get("job")?.as_table()?.get("pick").cloned())
        .is_some()
}

impl ConveyorJob {
    /// Parses and validates; the zone and the place reachability included.
    pub fn load(path: &Path, cell: &CellConfig) -> Result<ConveyorJob, JobError> {
        let text = std::fs::read_to_string(path).map_err(|source| JobError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path, cell)
    }

    /// Parses and validates TOML text; `origin` is the file name the errors carry.
    pub fn from_toml(
        text: &str,
        origin: &Path,
        cell: &CellConfig,
    ) -> Result<ConveyorJob, JobError> {
        let raw: ConveyorJobFile = parse_document(text, origin)?;
        let raw = raw.job;
        let check = Checker { file: origin };
        check.name("job.name", &raw.name)?;
        check.float("job.lift_m", raw.lift_m, 0.0, true, LIFT_MAX_M)?;
        check.float("job.payload_kg", raw.payload_kg, 0.0, false, PAYLOAD_MAX_KG)?;
        let limits = raw.limits.with_defaults(cell, origin)?;
        let pick = &raw.pick;
        let (conveyor, section) = cell.conveyor(&pick.conveyor).map_err(|_| {
            let names: Vec<&str> = cell.conveyors.iter().map(|c| c.name.as_str()).collect();
            check.invalid(
                "job.pick.conveyor",
                format!("{:?}", pick.conveyor),
                format!("the name of one of the cell's [[conveyors]]: {names:?}"),
            )
        })?;
        check.float(
            "job.pick.upstream_m",
            pick.upstream_m,
            -ZONE_MAX_M,
            false,
            ZONE_MAX_M,
        )?;
        if !(pick.downstream_m.is_finite()
            && pick.downstream_m > pick.upstream_m
            && pick.downstream_m <= ZONE_MAX_M)
        {
            return Err(check.invalid(
                "job.pick.downstream_m",
                toml_float(pick.downstream_m),
                format!(
                    "upstream_m ({}) < downstream_m <= {}",
                    toml_float(pick.upstream_m),
                    toml_float(ZONE_MAX_M)
                ),
            ));
        }
        check.float("job.pick.dwell_s", pick.dwell_s, 0.0, false, DWELL_MAX_S)?;
        let place = &raw.place;
        for (axis, v) in place.xyz_m.iter().enumerate() {
            if !v.is_finite() {
                return Err(check.invalid(
                    format!("job.place.xyz_m[{axis}]"),
                    toml_float(*v),
                    "xyz_m finite".into(),
                ));
            }
        }
        check.float("job.place.dwell_s", place.dwell_s, 0.0, false, DWELL_MAX_S)?;

        let belt = section.belt().map_err(|e| {
            check.invalid(
                format!("conveyors[{conveyor}].{}", e.field),
                e.value,
                e.allowed.into(),
            )
        })?;
        let kinematics = DeltaKinematics::new(cell.robot.geometry);
        let top = section.item_height_max_m + raw.lift_m;
        let half = 0.5 * section.width_m;
        for (key, along) in [
            ("job.pick.upstream_m", pick.upstream_m),
            ("job.pick.downstream_m", pick.downstream_m),
        ] {
            for across in [-half, half] {
                for height in [0.0, top] {
                    let p = belt.to_base(delta_conveyor::BeltPoint {
                        along_m: along,
                        across_m: across,
                        height_m: height,
                    });
                    let xyz: [f64; 3] = p.into();
                    if let Err(reason) = reachable_at_rest(&kinematics, cell, &xyz) {
                        return Err(JobError::Unreachable {
                            file: origin.to_path_buf(),
                            key: key.into(),
                            station: format!(
                                "pick zone corner (along {}, across {}, height {})",
                                toml_float(along),
                                toml_float(across),
                                toml_float(height)
                            ),
                            xyz_m: xyz,
                            reason: Box::new(reason),
                        });
                    }
                }
            }
        }
        for (what, z) in [("place", 0.0), ("above the place", raw.lift_m)] {
            let xyz = [place.xyz_m[0], place.xyz_m[1], place.xyz_m[2] + z];
            if let Err(reason) = reachable_at_rest(&kinematics, cell, &xyz) {
                return Err(JobError::Unreachable {
                    file: origin.to_path_buf(),
                    key: "job.place.xyz_m".into(),
                    station: what.into(),
                    xyz_m: xyz,
                    reason: Box::new(reason),
                });
            }
        }
        Ok(ConveyorJob {
            name: raw.name,
            items: raw.items,
            lift_m: raw.lift_m,
            payload_kg: raw.payload_kg,
            limits,
            conveyor,
            conveyor_name: pick.conveyor.clone(),
            zone: PickZone {
                upstream_m: pick.upstream_m,
                downstream_m: pick.downstream_m,
            },
            grip_dwell_s: pick.dwell_s,
            order: pick.order,
            place_xyz_m: place.xyz_m,
            place_dwell_s: place.dwell_s,
            origin: origin.to_path_buf(),
        })
    }

    /// The file the job came from.
    pub fn origin(&self) -> &Path {
        &self.origin
    }

    /// How each pick moves: the job's lift and dwells, within its TCP limits.
    pub fn motion(&self) -> PickMotion {
        PickMotion {
            lift_m: self.lift_m,
            grip_dwell_s: self.grip_dwell_s,
            place_dwell_s: self.place_dwell_s,
            limits: MotionLimits {
                speed_mps: self.limits.tcp_speed_mps,
                accel_mps2: self.limits.tcp_accel_mps2,
                jerk_mps3: self.limits.tcp_jerk_mps3,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell() -> CellConfig {
        CellConfig::load(&CellConfig::default_path()).unwrap()
    }

    fn shipped() -> String {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        std::fs::read_to_string(root.join("config/jobs/conveyor.toml")).unwrap()
    }

    fn load(text: &str) -> Result<ConveyorJob, JobError> {
        ConveyorJob::from_toml(text, Path::new("config/jobs/conveyor.toml"), &cell())
    }

    #[test]
    fn the_shipped_conveyor_job_loads_and_is_told_from_a_station_job() {
        let text = shipped();
        assert!(is_conveyor_job(&text));
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let stations =
            std::fs::read_to_string(root.join("config/jobs/adept-25-305-25.toml")).unwrap();
        assert!(!is_conveyor_job(&stations));
        let job = load(&text).unwrap();
        assert_eq!((job.conveyor, job.order), (0, PickOrder::FirstIn));
        assert_eq!(
            job.zone,
            PickZone {
                upstream_m: 0.35,
                downstream_m: 0.85
            }
        );
        assert_eq!(job.motion().limits.accel_mps2, 20.0);
    }

    fn invalid(text: &str) -> (String, String, String) {
        match load(text) {
            Err(JobError::Config(delta_config::ConfigError::Invalid {
                key,
                value,
                allowed,
                ..
            })) => (key, value, allowed),
            other => panic!("expected an invalid value, got {other:?}"),
        }
    }

    #[test]
    fn bad_values_are_named_with_their_key_value_and_range() {
        let text = shipped();
        let cases = [
            (
                "conveyor = \"infeed\"",
                "conveyor = \"outfeed\"",
                "job.pick.conveyor",
                "\"outfeed\"",
            ),
            (
                "downstream_m = 0.85",
                "downstream_m = 0.3",
                "job.pick.downstream_m",
                "0.3",
            ),
            ("lift_m = 0.03", "lift_m = 0.0", "job.lift_m", "0"),
        ];
        for (from, to, key, value) in cases {
            assert!(text.contains(from), "{from}");
            let (k, v, allowed) = invalid(&text.replacen(from, to, 1));
            assert_eq!((k.as_str(), v.as_str()), (key, value), "{allowed}");
        }
        let (_, _, allowed) =
            invalid(&text.replacen("downstream_m = 0.85", "downstream_m = 0.3", 1));
        assert_eq!(allowed, "upstream_m (0.35) < downstream_m <= 100");
        let (_, _, allowed) =
            invalid(&text.replacen("conveyor = \"infeed\"", "conveyor = \"x\"", 1));
        assert_eq!(
            allowed,
            "the name of one of the cell's [[conveyors]]: [\"infeed\"]"
        );
    }

    #[test]
    fn an_unreachable_zone_or_place_is_refused_naming_it() {
        let text = shipped().replacen("downstream_m = 0.85", "downstream_m = 3.0", 1);
        match load(&text) {
            Err(JobError::Unreachable { key, station, .. }) => {
                assert_eq!(key, "job.pick.downstream_m");
                assert!(
                    station.starts_with("pick zone corner (along 3"),
                    "{station}"
                );
            }
            other => panic!("{other:?}"),
        }
        let text = shipped().replacen("xyz_m = [0.0, 0.3, -1.0]", "xyz_m = [0.0, 2.0, -1.0]", 1);
        assert!(
            matches!(load(&text), Err(JobError::Unreachable { key, .. }) if key == "job.place.xyz_m")
        );
        let text = shipped().replacen("order = \"first-in\"", "order = \"random\"", 1);
        assert!(matches!(
            load(&text),
            Err(JobError::Config(delta_config::ConfigError::Parse { .. }))
        ));
    }
}
