//! Pick-and-place jobs: a job file (`config/jobs/*.toml`), its path and its timing.
//!
//! [`Job::load`] parses and validates a job file with the rules of the cell configuration
//! (`delta-config`): unknown keys refused, every error one line naming the file, the key path,
//! the value and the allowed range, and every station reachable at rest. [`Job::plan`] builds
//! the path of every transfer (lift → across → lower, corners blended G², see [`path`]), times
//! it time-optimally within the TCP speed, acceleration and jerk limits and the joint torques of
//! the inverse dynamics (see [`timing`]), and checks every control-period sample against the
//! robot's workspace limits, the torque and the TCP limits. A job that cannot be done is refused
//! with every violation listed; nothing is clamped.

pub mod conveyor;
mod file;
pub mod intercept;
pub mod line;
pub mod path;
mod plan;
pub mod timing;

pub use conveyor::{ConveyorJob, PickOrder, is_conveyor_job};
pub use file::{Action, PAYLOAD_MAX_KG, Station};
pub use plan::{JobPlan, PlanOptions, PlanReport, Violation};

use delta_config::{CellConfig, ConfigError, PlannerLimits};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A validated job.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// `job.name`.
    pub name: String,
    /// Round trips through all stations; 0 = until stopped.
    pub cycles: u32,
    /// Rise above the higher station of each transfer [m].
    pub lift_m: f64,
    /// Distance from each corner at which its blend starts [m].
    pub blend_radius_m: f64,
    /// Mass carried from a pick station to the next place station [kg].
    pub payload_kg: f64,
    /// `[job.limits]` with the cell configuration's `[planner]` defaults filled in.
    pub limits: PlannerLimits,
    stations: Vec<Station>,
    origin: PathBuf,
}

/// Why a job was refused.
#[derive(Debug, Error)]
pub enum JobError {
    /// The file could not be read.
    #[error("{}: cannot read the job file: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not a job file (TOML syntax, unknown or missing key, wrong type) or a value out of its
    /// range: the cell configuration's error, naming file, key path, value and allowed range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A station the robot cannot reach at rest.
    #[error(
        "{}: {key}: station \"{station}\" at {} m is unreachable: {reason}",
        .file.display(),
        file::xyz_text(.xyz_m)
    )]
    Unreachable {
        file: PathBuf,
        key: String,
        station: String,
        xyz_m: [f64; 3],
        reason: Box<delta_robot::LimitViolation>,
    },
    /// The job cannot be done within the limits; every violation found.
    #[error(
        "{}: job \"{name}\" cannot be done within the limits: {}",
        .file.display(),
        plan::list_violations(.violations)
    )]
    Infeasible {
        file: PathBuf,
        name: String,
        violations: Vec<Violation>,
    },
}

impl JobError {
    /// The violations of an infeasible or unreachable job (what `deltactl plan` reports), None
    /// for a file that is not a valid job.
    pub fn violations(&self) -> Option<Vec<Violation>> {
        match self {
            JobError::Infeasible { violations, .. } => Some(violations.clone()),
            JobError::Unreachable {
                station, reason, ..
            } => Some(vec![Violation::from_limit(
                Some(station.clone()),
                None,
                reason,
            )]),
            _ => None,
        }
    }
}

impl Job {
    /// Parses and validates; station reachability included.
    pub fn load(path: &Path, cell: &CellConfig) -> Result<Job, JobError> {
        let text = std::fs::read_to_string(path).map_err(|source| JobError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path, cell)
    }

    /// Parses and validates TOML text; `origin` is the file name the errors carry.
    pub fn from_toml(text: &str, origin: &Path, cell: &CellConfig) -> Result<Job, JobError> {
        file::parse(text, origin, cell)
    }

    /// Times and checks the job at the control period, jerk limit on; Err lists every
    /// violation.
    pub fn plan(&self, cell: &CellConfig, period_s: f64) -> Result<JobPlan, JobError> {
        self.plan_with(cell, period_s, PlanOptions::default())
    }

    /// [`Job::plan`] with options (the jerk limit off, for comparison).
    pub fn plan_with(
        &self,
        cell: &CellConfig,
        period_s: f64,
        options: PlanOptions,
    ) -> Result<JobPlan, JobError> {
        plan::plan(self, cell, period_s, options)
    }

    /// The same job with another payload, checked as `job.payload_kg` is in the file.
    pub fn with_payload(&self, payload_kg: f64) -> Result<Job, JobError> {
        file::check_payload(payload_kg, &self.stations, &self.origin)?;
        Ok(Job {
            payload_kg,
            ..self.clone()
        })
    }

    /// The stations in visiting order.
    pub fn stations(&self) -> &[Station] {
        &self.stations
    }

    /// The file the job came from.
    pub fn origin(&self) -> &Path {
        &self.origin
    }

    /// Whether the transfer from station `i` to the next one carries the payload: after a pick
    /// station and before the next place station (going round the cycle).
    pub fn carries(&self, i: usize) -> bool {
        let n = self.stations.len();
        (0..n)
            .map(|back| &self.stations[(i + n - back) % n].action)
            .find(|a| **a != Action::None)
            .is_some_and(|a| *a == Action::Pick)
    }
}

/// A job file of either kind: stations visited in turn, or items picked off a conveyor.
#[derive(Debug, Clone)]
pub enum AnyJob {
    Stations(Job),
    Conveyor(ConveyorJob),
}

impl AnyJob {
    /// Reads the file and checks it as the kind it is (a conveyor job has `[job.pick]`).
    pub fn load(path: &Path, cell: &CellConfig) -> Result<AnyJob, JobError> {
        let text = std::fs::read_to_string(path).map_err(|source| JobError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        match is_conveyor_job(&text) {
            true => Ok(AnyJob::Conveyor(ConveyorJob::from_toml(&text, path, cell)?)),
            false => Ok(AnyJob::Stations(Job::from_toml(&text, path, cell)?)),
        }
    }

    pub fn name(&self) -> &str {
        match self {
            AnyJob::Stations(j) => &j.name,
            AnyJob::Conveyor(j) => &j.name,
        }
    }

    /// Where the robot starts, at rest: the first station, or `lift_m` above the place station
    /// of a conveyor job (where its picks start and end).
    pub fn start_xyz_m(&self) -> [f64; 3] {
        match self {
            AnyJob::Stations(j) => j.stations()[0].xyz_m,
            AnyJob::Conveyor(j) => {
                let [x, y, z] = j.place_xyz_m;
                [x, y, z + j.lift_m]
            }
        }
    }
}
