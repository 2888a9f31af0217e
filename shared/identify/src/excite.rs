//! An exciting motion for identification, as a pick-and-place job the cell runs (`deltactl
//! identify --excite`).
//!
//! The job visits stations spread over the workspace at several heights, at rest between
//! transfers of different lengths: the joints reverse and run at many speeds (Coulomb against
//! viscous friction), accelerate hard (I_arm and m_P) and hold at several poses (k_arm against
//! m_P through gravity). Candidate station sets are drawn from a deterministic sequence; each is
//! planned by the cell's own job planner (`delta_job`: joint, TCP and torque limits, every
//! control period checked) and scored by the condition number of the regressor along its
//! reference; the best one is kept. Being a job, it runs as every job does (`deltactl run
//! --job`), and the planner refuses it on a cell where it would break a limit.

use crate::fit::spectrum;
use crate::regressor::{Regressor, regressor};
use delta_config::CellConfig;
use delta_job::{Job, JobError, JobPlan};
use delta_robot::DeltaKinematics;
use std::path::Path;
use thiserror::Error;

/// The excitation's TCP acceleration limit [m/s²].
pub const EXCITE_TCP_ACCEL_MPS2: f64 = 30.0;
/// The excitation's planned torque, as a share of the cell's torque limit.
pub const EXCITE_TORQUE_FRACTION: f64 = 0.5;
/// Period the candidates are planned and scored at (the chosen one is planned at the cell's) [s].
const SCORE_PERIOD_S: f64 = 0.002;

/// How the excitation is searched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExciteOptions {
    /// Stations per round trip.
    pub stations: usize,
    /// Candidate station sets planned and scored.
    pub candidates: usize,
    /// Seed of the candidates' sequence (the same seed gives the same job).
    pub seed: u64,
    /// Shortest run the job lasts (its round trips are repeated up to it) [s].
    pub duration_s: f64,
    /// Half-width of the square the stations are drawn in, about the base axis [m].
    pub reach_xy_m: f64,
    /// Lowest and highest station [m] (z, negative below the base).
    pub z_range_m: (f64, f64),
    /// Coulomb smoothing the score's regressor uses [rad/s].
    pub coulomb_smoothing_radps: f64,
}

impl Default for ExciteOptions {
    fn default() -> Self {
        Self {
            stations: 10,
            candidates: 12,
            seed: 1,
            duration_s: 20.0,
            reach_xy_m: 0.25,
            z_range_m: (-1.15, -0.9),
            coulomb_smoothing_radps: 0.01,
        }
    }
}

#[derive(Debug, Error)]
pub enum ExciteError {
    #[error(
        "none of the {candidates} candidate excitation jobs can be done on this cell; the last: {last}"
    )]
    NoneFeasible {
        candidates: usize,
        last: Box<JobError>,
    },
    #[error("excitation option {name} = {value} is out of range (allowed: {allowed})")]
    Option {
        name: &'static str,
        value: String,
        allowed: &'static str,
    },
}

/// The excitation job chosen.
#[derive(Debug, Clone)]
pub struct Excitation {
    /// The job file's text.
    pub toml: String,
    pub job: Job,
    pub plan: JobPlan,
    /// Condition number of the column-normalised regressor along one round trip of the
    /// reference (what the identification of a run of it will see, before noise).
    pub condition_number: f64,
}

/// Deterministic uniform numbers in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The job file of `stations`, repeated `cycles` times.
fn job_text(stations: &[[f64; 3]], cycles: u32, lift_m: f64, blend_m: f64) -> String {
    let (accel, fraction) = (EXCITE_TCP_ACCEL_MPS2, EXCITE_TORQUE_FRACTION);
    let mut text = format!(
        "# An excitation job for `deltactl identify` (written by `deltactl identify --excite`):\n\
         # stations over the workspace at several heights, visited at the planner's limits.\n\
         # Run it (the logger is on by default), then identify from its log:\n\
         # `deltactl run --job THIS --duration S --out RUN`, `deltactl identify RUN/*.mcap --out DIR`.\n\n\
         [job]\nname = \"excite\"\ncycles = {cycles}\nlift_m = {lift_m}\nblend_radius_m = {blend_m}\n\
         payload_kg = 0.0\n\n\
         [job.limits]                 # gentler than the [planner] defaults: a plant heavier than\n\
         # its model (what identification is for) still stays off the torque limit\n\
         tcp_accel_mps2 = {accel}\ntorque_fraction = {fraction}\n"
    );
    for (i, p) in stations.iter().enumerate() {
        text.push_str(&format!(
            "\n[[job.stations]]\nname = \"s{}\"\nxyz_m = [{:.4}, {:.4}, {:.4}]\ndwell_s = 0.0\n",
            i + 1,
            p[0],
            p[1],
            p[2]
        ));
    }
    text
}

/// Condition number of the normalised regressor along one round trip of `plan`, sampled every
/// `step_s`.
fn score(kin: &DeltaKinematics, plan: &JobPlan, step_s: f64, smoothing: f64) -> f64 {
    let round = plan.cycle_time_s();
    let n = (round / step_s).ceil() as usize;
    let mut rows: Vec<Regressor> = Vec::with_capacity(n);
    for k in 0..n {
        let sample = plan.sample(k as f64 * step_s + 1e-9);
        let Ok(reference) = delta_trajectory::joint_reference(kin, &sample) else {
            return f64::INFINITY;
        };
        if let Ok(phi) = regressor(
            kin,
            delta_robot::GRAVITY_MPS2,
            smoothing,
            &reference.q,
            &reference.qdot,
            &reference.qddot,
        ) {
            rows.push(phi);
        }
    }
    spectrum(rows.iter()).map_or(f64::INFINITY, |s| s.condition_number)
}

/// Searches the excitation job for `cell` (its limits, its planner's defaults).
pub fn design(cell: &CellConfig, options: &ExciteOptions) -> Result<Excitation, ExciteError> {
    if !(2..=64).contains(&options.stations) {
        return Err(ExciteError::Option {
            name: "stations",
            value: options.stations.to_string(),
            allowed: "2 to 64",
        });
    }
    if options.candidates == 0 {
        return Err(ExciteError::Option {
            name: "candidates",
            value: "0".into(),
            allowed: ">= 1",
        });
    }
    if !(options.duration_s > 0.0 && options.duration_s <= 3600.0) {
        return Err(ExciteError::Option {
            name: "duration_s",
            value: options.duration_s.to_string(),
            allowed: "0 < duration_s <= 3600",
        });
    }
    let kin = DeltaKinematics::new(cell.robot.geometry);
    let period = cell.cell.control_period_s;
    let origin = Path::new("excite.toml");
    let (lift, blend) = (0.03, 0.01);
    let mut rng = Lcg(options.seed);
    let mut best: Option<Excitation> = None;
    let mut last_error = None;
    for _ in 0..options.candidates {
        // Stations far enough apart horizontally for both corner blends of each transfer.
        let mut stations: Vec<[f64; 3]> = Vec::with_capacity(options.stations);
        let mut draws = 0;
        while stations.len() < options.stations && draws < 10_000 {
            draws += 1;
            let r = options.reach_xy_m;
            let (z_lo, z_hi) = options.z_range_m;
            // Low and high stations in turn: every transfer changes the arms' gravity term, faster
            // than a slow unmodelled torque (a drift, a cable's pull) changes, so that the fit
            // does not trade k_arm for the offsets.
            let band = 0.3 * (z_hi - z_lo) * rng.next();
            let z = if stations.len().is_multiple_of(2) {
                z_lo + band
            } else {
                z_hi - band
            };
            let p = [
                (2.0 * rng.next() - 1.0) * r,
                (2.0 * rng.next() - 1.0) * r,
                z,
            ];
            let apart = |a: &[f64; 3]| ((a[0] - p[0]).powi(2) + (a[1] - p[1]).powi(2)).sqrt();
            if stations.last().is_some_and(|a| apart(a) < 4.0 * blend)
                || (stations.len() + 1 == options.stations
                    && stations.first().is_some_and(|a| apart(a) < 4.0 * blend))
            {
                continue;
            }
            stations.push(p);
        }
        let one = job_text(&stations, 1, lift, blend);
        let candidate = Job::from_toml(&one, origin, cell)
            .and_then(|job| job.plan(cell, SCORE_PERIOD_S.max(period)));
        let plan = match candidate {
            Ok(plan) => plan,
            Err(e) => {
                last_error = Some(Box::new(e));
                continue;
            }
        };
        let condition_number = score(&kin, &plan, SCORE_PERIOD_S, options.coulomb_smoothing_radps);
        if best
            .as_ref()
            .is_some_and(|b| b.condition_number <= condition_number)
        {
            continue;
        }
        let cycles = (options.duration_s / plan.cycle_time_s()).ceil().max(1.0) as u32;
        let toml = job_text(&stations, cycles, lift, blend);
        let full = Job::from_toml(&toml, origin, cell).and_then(|job| {
            let plan = job.plan(cell, period)?;
            Ok((job, plan))
        });
        match full {
            Ok((job, plan)) => {
                best = Some(Excitation {
                    toml,
                    job,
                    plan,
                    condition_number,
                })
            }
            Err(e) => last_error = Some(Box::new(e)),
        }
    }
    match (best, last_error) {
        (Some(best), _) => Ok(best),
        (None, Some(last)) => Err(ExciteError::NoneFeasible {
            candidates: options.candidates,
            last,
        }),
        // Every candidate either is kept or leaves its error: not reached with candidates >= 1.
        (None, None) => Err(ExciteError::Option {
            name: "candidates",
            value: options.candidates.to_string(),
            allowed: ">= 1",
        }),
    }
}
