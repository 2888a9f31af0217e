//! Planning a job: the transfers' paths, their timing, the per-sample checks, the comparisons
//! and the resulting [`JobPlan`].

use crate::path::{PathPoint, TransferPath};
use crate::timing::{
    Constraint, NotHoldable, PhaseLimits, Profile, jerk_limited, phase_plane_bound, topp_ra,
    trapezoid,
};
use crate::{Job, JobError};
use delta_config::{CellConfig, ConfigError, toml_float};
use delta_robot::{DeltaModel, LimitViolation, Vector3};
use delta_trajectory::{CartesianSample, joint_reference};
use serde::Serialize;
use std::fmt;

/// Grid spacing of the planner along the path [m] (at most; finer for small blends).
const GRID_STEP_M: f64 = 2.5e-4;
/// The phase-plane bound's grid is this much finer than the planner's.
const BOUND_REFINEMENT: usize = 8;
/// The planner plans within this share of the TCP acceleration and torque limits: the
/// constraints hold at the grid points, the margin covers the samples between them.
const PLAN_MARGIN: f64 = 0.998;
/// Share of the jerk limit given to each of the two curvature terms of the TCP jerk
/// (3 p'' ṡ s̈ and p''' ṡ³) when the speed and acceleration along the path are capped.
const CURVATURE_JERK_SHARE: f64 = 0.7;
/// Attempts at lowering the speed where a sample breaks a limit before the job is refused.
const MAX_REFINEMENTS: usize = 100;
/// Each attempt lowers ṡ² around a breaching sample by this factor ...
const REFINE_FACTOR: f64 = 0.93;
/// ... within this distance along the path [m]; a breach of the acceleration or torque limit
/// lowers the limits planned with at the grid points next to it by this factor.
const SHRINK_FACTOR: f64 = 0.995;
const REFINE_WINDOW_M: f64 = 0.012;
/// Relative slack of the sample checks (rounding only).
const CHECK_SLACK: f64 = 1e-9;

/// How to plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanOptions {
    /// Limit the TCP jerk (`tcp_jerk_mps3`); off gives the jerk-free time-optimal plan.
    pub jerk_limit: bool,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions { jerk_limit: true }
    }
}

/// One limit a job breaks, where, by how much.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// The station (at rest there), when it is about one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub station: Option<String>,
    /// The transfer `from -> to`, when it is about one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub segment: Option<String>,
    /// Which limit: `tcp speed`, `joint 2 torque`, `joint 1 angle`, `reach`, ...
    pub limit: String,
    /// The worst value found (None where there is no number, as for an unreachable point).
    pub value: Option<f64>,
    /// The allowed range, with its unit.
    pub allowed: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.station, &self.segment) {
            (Some(station), _) => write!(f, "station \"{station}\": ")?,
            (None, Some(segment)) => write!(f, "segment {segment}: ")?,
            (None, None) => {}
        }
        match self.value {
            Some(value) => write!(
                f,
                "{} {} (allowed: {})",
                self.limit,
                significant(value),
                self.allowed
            ),
            None => write!(f, "{} (allowed: {})", self.limit, self.allowed),
        }
    }
}

/// 6 significant digits, as TOML writes the result.
fn significant(v: f64) -> String {
    toml_float(format!("{v:.5e}").parse().unwrap_or(v))
}

pub(crate) fn list_violations(violations: &[Violation]) -> String {
    violations
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

impl Violation {
    /// A workspace limit breached at a station or on a segment.
    pub(crate) fn from_limit(
        station: Option<String>,
        segment: Option<String>,
        reason: &LimitViolation,
    ) -> Violation {
        let (limit, value, allowed) = match reason {
            LimitViolation::JointPosition {
                joint,
                value,
                min,
                max,
            } => (
                format!("joint {} angle [rad]", joint + 1),
                Some(*value),
                format!("{} <= q <= {}", toml_float(*min), toml_float(*max)),
            ),
            LimitViolation::JointRate { joint, value, max } => (
                format!("joint {} rate [rad/s]", joint + 1),
                Some(*value),
                format!("|q̇| <= {}", toml_float(*max)),
            ),
            LimitViolation::SerialMeasure { value, min } => (
                "mu_I".into(),
                Some(*value),
                format!("mu_I >= {}", toml_float(*min)),
            ),
            LimitViolation::ParallelMeasure { value, min } => (
                "mu_II".into(),
                Some(*value),
                format!("mu_II >= {}", toml_float(*min)),
            ),
            LimitViolation::Condition { value, max } => (
                "cond(J)".into(),
                Some(*value),
                format!("cond(J) <= {}", toml_float(*max)),
            ),
            LimitViolation::Kinematics(e) => ("reach".into(), None, format!("within reach ({e})")),
        };
        Violation {
            station,
            segment,
            limit,
            value,
            allowed,
        }
    }
}

/// The JSON of `deltactl plan` (and its text table).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanReport {
    pub feasible: bool,
    /// One round trip through all stations, dwells included [s].
    pub cycle_time_s: Option<f64>,
    pub cycles_per_min: Option<f64>,
    /// Largest |τ| per joint over the round trip [N·m].
    pub peak_torque_nm: Option<[f64; 3]>,
    /// `torque_fraction × [cell].torque_limit_nm` [N·m].
    pub torque_limit_nm: f64,
    pub peak_tcp_speed_mps: Option<f64>,
    pub peak_tcp_accel_mps2: Option<f64>,
    #[serde(rename = "min_mu_II")]
    pub min_mu_ii: Option<f64>,
    #[serde(rename = "max_cond_J")]
    pub max_cond_j: Option<f64>,
    /// The same path on a trapezoidal velocity profile in s with the same limits [s].
    pub baseline_cycle_time_s: Option<f64>,
    /// The speed-, acceleration- and torque-limited minimum without a jerk limit, by phase-plane
    /// integration on a finer grid [s].
    pub bound_cycle_time_s: Option<f64>,
    pub violations: Vec<Violation>,
}

impl PlanReport {
    /// The report of a refused job.
    pub fn refused(violations: Vec<Violation>, torque_limit_nm: f64) -> PlanReport {
        PlanReport {
            feasible: false,
            cycle_time_s: None,
            cycles_per_min: None,
            peak_torque_nm: None,
            torque_limit_nm,
            peak_tcp_speed_mps: None,
            peak_tcp_accel_mps2: None,
            min_mu_ii: None,
            max_cond_j: None,
            baseline_cycle_time_s: None,
            bound_cycle_time_s: None,
            violations,
        }
    }
}

/// One planned transfer.
#[derive(Debug, Clone)]
struct Transfer {
    to: usize,
    path: TransferPath,
    profile: Profile,
    /// Departure, from the start of the round trip [s].
    start_s: f64,
}

/// A planned job: what the planner samples.
#[derive(Debug, Clone)]
pub struct JobPlan {
    cycles: u32,
    home: Vector3<f64>,
    stations: Vec<Vector3<f64>>,
    transfers: Vec<Transfer>,
    /// Departure times of the transfers (for the binary search in `sample`).
    starts: Vec<f64>,
    cycle_time_s: f64,
    report: PlanReport,
    /// Peak TCP jerk over the control-period samples [m/s³].
    peak_jerk_mps3: f64,
}

impl delta_trajectory::CartesianReference for JobPlan {
    fn sample(&self, t: f64) -> CartesianSample {
        JobPlan::sample(self, t)
    }
}

impl JobPlan {
    /// Platform position, velocity, acceleration at t [s] from the job's start (t = 0 at rest on
    /// the first station, departing). t < 0: at rest on the first station. After `cycles` round
    /// trips (if cycles > 0): at rest on the first station for ever.
    pub fn sample(&self, t: f64) -> CartesianSample {
        let rest = |p: Vector3<f64>| CartesianSample {
            p,
            v: Vector3::zeros(),
            a: Vector3::zeros(),
        };
        if t.is_nan() || t <= 0.0 || self.end_s().is_some_and(|end| t >= end) {
            return rest(self.home);
        }
        let tau = t.rem_euclid(self.cycle_time_s);
        let i = self.starts.partition_point(|&s| s <= tau).max(1) - 1;
        let transfer = &self.transfers[i];
        let local = tau - transfer.start_s;
        if local >= transfer.profile.duration() {
            return rest(self.stations[transfer.to]);
        }
        let (s, sd, sdd) = transfer.profile.at(local);
        cartesian(&transfer.path.at(s), sd, sdd)
    }

    /// One round trip, dwells included [s].
    pub fn cycle_time_s(&self) -> f64 {
        self.cycle_time_s
    }

    /// End of the job [s] (`cycles` round trips), None for cycles = 0.
    pub fn end_s(&self) -> Option<f64> {
        (self.cycles > 0).then_some(self.cycles as f64 * self.cycle_time_s)
    }

    /// Within one round trip: (station index, time of arrival at rest), in visiting order,
    /// starting with station 1; the last entry is the arrival back at station 0, at
    /// cycle_time_s − its dwell. Round trip k adds k × cycle_time_s.
    pub fn arrivals(&self) -> Vec<(usize, f64)> {
        self.transfers
            .iter()
            .map(|t| (t.to, t.start_s + t.profile.duration()))
            .collect()
    }

    /// The figures of the plan (the JSON of `deltactl plan`).
    pub fn report(&self) -> PlanReport {
        self.report.clone()
    }

    /// Largest TCP jerk over the control-period samples (finite differences of the
    /// acceleration) [m/s³].
    pub fn peak_tcp_jerk_mps3(&self) -> f64 {
        self.peak_jerk_mps3
    }
}

fn cartesian(point: &PathPoint, sd: f64, sdd: f64) -> CartesianSample {
    CartesianSample {
        p: point.p,
        v: point.tangent * sd,
        a: point.tangent * sdd + point.curvature * (sd * sd),
    }
}

/// Extremes over the checked samples.
#[derive(Debug, Clone, Copy)]
struct Peaks {
    torque: [f64; 3],
    speed: f64,
    accel: f64,
    jerk: f64,
    mu_ii: f64,
    cond_j: f64,
}

impl Peaks {
    fn new() -> Peaks {
        Peaks {
            torque: [0.0; 3],
            speed: 0.0,
            accel: 0.0,
            jerk: 0.0,
            mu_ii: f64::INFINITY,
            cond_j: 0.0,
        }
    }
    fn merge(&mut self, o: &Peaks) {
        for j in 0..3 {
            self.torque[j] = self.torque[j].max(o.torque[j]);
        }
        self.speed = self.speed.max(o.speed);
        self.accel = self.accel.max(o.accel);
        self.jerk = self.jerk.max(o.jerk);
        self.mu_ii = self.mu_ii.min(o.mu_ii);
        self.cond_j = self.cond_j.max(o.cond_j);
    }
}

/// What one transfer is checked against.
struct Limits {
    speed: f64,
    accel: f64,
    jerk: Option<f64>,
    torque: f64,
}

/// The worst breach of each limit on one transfer, and where along the path breaches were.
#[derive(Default)]
struct Breaches {
    worst: Vec<Violation>,
    /// (s, None when lowering the speed there is the remedy, else Some(limit / value): the
    /// planned acceleration and torque are brought down by that ratio).
    at_s: Vec<(f64, Option<f64>)>,
}

impl Breaches {
    fn add(&mut self, segment: &str, s: f64, limit: String, value: f64, allowed: String) {
        self.add_with_ratio(segment, s, limit, value, allowed, None);
    }

    fn add_with_ratio(
        &mut self,
        segment: &str,
        s: f64,
        limit: String,
        value: f64,
        allowed: String,
        ratio: Option<f64>,
    ) {
        self.at_s.push((s, ratio));
        // NaN: a breach without a number (out of reach).
        let value = (!value.is_nan()).then_some(value);
        match self.worst.iter_mut().find(|v| v.limit == limit) {
            Some(v) => {
                if let (Some(new), Some(old)) = (value, v.value)
                    && new.abs() > old.abs()
                {
                    v.value = Some(new);
                }
            }
            None => self.worst.push(Violation {
                station: None,
                segment: Some(segment.to_string()),
                limit,
                value,
                allowed,
            }),
        }
    }
}

/// Samples a timed transfer every `period_s` and checks every sample: reach, joint position and
/// rate limits, singularity thresholds, joint torque, TCP speed, acceleration and (when limited)
/// jerk.
fn check_transfer(
    segment: &str,
    path: &TransferPath,
    profile: &Profile,
    model: &DeltaModel,
    cell: &CellConfig,
    limits: &Limits,
    period_s: f64,
) -> (Breaches, Peaks) {
    let kinematics = model.kinematics();
    let mut breaches = Breaches::default();
    let mut peaks = Peaks::new();
    let steps = (profile.duration() / period_s).ceil() as usize;
    let mut last_accel: Option<Vector3<f64>> = None;
    let over = |value: f64, limit: f64| value > limit * (1.0 + CHECK_SLACK);
    for k in 0..=steps {
        let t = (k as f64 * period_s).min(profile.duration());
        let (s, sd, sdd) = profile.at(t);
        let sample = cartesian(&path.at(s), sd, sdd);
        let reference = match joint_reference(kinematics, &sample) {
            Ok(r) => r,
            Err(e) => {
                let v = Violation::from_limit(None, None, &LimitViolation::Kinematics(e));
                breaches.add(segment, s, v.limit, f64::NAN, v.allowed);
                continue;
            }
        };
        let terms = match kinematics.terms_at(&reference.q, &sample.p) {
            Ok(terms) => terms,
            Err(e) => {
                let v = Violation::from_limit(None, None, &LimitViolation::Kinematics(e));
                breaches.add(segment, s, v.limit, f64::NAN, v.allowed);
                continue;
            }
        };
        match cell
            .robot
            .limits
            .check(&terms, &reference.qdot, &cell.robot.geometry)
        {
            Ok(m) => {
                peaks.mu_ii = peaks.mu_ii.min(m.mu_ii);
                peaks.cond_j = peaks.cond_j.max(m.cond_j);
            }
            Err(reason) => {
                let v = Violation::from_limit(None, None, &reason);
                breaches.add(segment, s, v.limit, v.value.unwrap_or(f64::NAN), v.allowed);
            }
        }
        let torque = model
            .terms_from(&terms, &reference.qdot)
            .inverse_dynamics(&reference.qddot);
        for j in 0..3 {
            peaks.torque[j] = peaks.torque[j].max(torque[j].abs());
            if over(torque[j].abs(), limits.torque) {
                breaches.add_with_ratio(
                    segment,
                    s,
                    format!("joint {} torque [N·m]", j + 1),
                    torque[j],
                    format!("|τ| <= {}", significant(limits.torque)),
                    Some(limits.torque / torque[j].abs()),
                );
            }
        }
        let (speed, accel) = (sample.v.norm(), sample.a.norm());
        peaks.speed = peaks.speed.max(speed);
        peaks.accel = peaks.accel.max(accel);
        if over(speed, limits.speed) {
            let allowed = format!("<= {}", significant(limits.speed));
            breaches.add(segment, s, "tcp speed [m/s]".into(), speed, allowed);
        }
        if over(accel, limits.accel) {
            let allowed = format!("<= {}", significant(limits.accel));
            let ratio = Some(limits.accel / accel);
            let limit = "tcp acceleration [m/s²]".into();
            breaches.add_with_ratio(segment, s, limit, accel, allowed, ratio);
        }
        if let Some(previous) = last_accel {
            let dt = period_s.min(profile.duration() - (k - 1) as f64 * period_s);
            if dt > 0.0 {
                let jerk = (sample.a - previous).norm() / dt;
                peaks.jerk = peaks.jerk.max(jerk);
                if let Some(limit) = limits.jerk
                    && over(jerk, limit)
                {
                    let allowed = format!("<= {}", significant(limit));
                    breaches.add(segment, s, "tcp jerk [m/s³]".into(), jerk, allowed);
                }
            }
        }
        last_accel = Some(sample.a);
    }
    (breaches, peaks)
}

/// The constraints along one transfer on a uniform grid of `n` intervals, and the workspace
/// breaches found at rest on the grid points (the path itself out of reach).
struct Grid {
    ds: f64,
    constraints: Vec<Constraint>,
    breaches: Vec<(f64, LimitViolation)>,
}

fn grid(
    path: &TransferPath,
    model: &DeltaModel,
    cell: &CellConfig,
    speed_mps: f64,
    jerk: Option<f64>,
    n: usize,
) -> Grid {
    let kinematics = model.kinematics();
    let ds = path.length() / n as f64;
    let points: Vec<PathPoint> = (0..=n).map(|i| path.at(i as f64 * ds)).collect();
    let mut constraints = Vec::with_capacity(n + 1);
    let mut breaches = Vec::new();
    let rate_max = cell.robot.limits.joint_rate_max_radps;
    for (i, point) in points.iter().enumerate() {
        let s = i as f64 * ds;
        let terms = kinematics
            .ik(&point.p)
            .and_then(|q| kinematics.terms_at(&q, &point.p));
        let terms = match terms {
            Ok(terms) => terms,
            Err(e) => {
                breaches.push((s, LimitViolation::Kinematics(e)));
                continue;
            }
        };
        if let Err(reason) =
            cell.robot
                .limits
                .check(&terms, &Vector3::zeros(), &cell.robot.geometry)
        {
            breaches.push((s, reason));
        }
        // q' = J⁻¹ p', q'' = J⁻¹ (p'' − J̇(q') q').
        let q1 = terms.joint_rates(&point.tangent);
        let q2 = terms.joint_rates(&(point.curvature - terms.jdot_qdot(&q1)));
        let dynamics = model.terms_from(&terms, &q1);
        let a = dynamics.mass * q1;
        let b = dynamics.mass * q2 + dynamics.coriolis_qdot;
        let c = dynamics.gravity;
        let kappa = point.curvature.norm();
        let mut x_cap = speed_mps * speed_mps;
        let rate = q1.amax();
        if rate > 0.0 {
            x_cap = x_cap.min((rate_max / rate).powi(2));
        }
        let mut u_sqrt_x_max = f64::INFINITY;
        if let Some(jerk) = jerk {
            // p''' ṡ³ ≤ share × j, with p''' from the neighbouring grid points.
            let (before, after) = (i.saturating_sub(1), (i + 1).min(n));
            let third = (points[after].curvature - points[before].curvature).norm()
                / ((after - before) as f64 * ds);
            if third > 0.0 {
                x_cap = x_cap.min((CURVATURE_JERK_SHARE * jerk / third).powf(2.0 / 3.0));
            }
            if kappa > 0.0 {
                u_sqrt_x_max = CURVATURE_JERK_SHARE * jerk / (3.0 * kappa);
            }
        }
        constraints.push(Constraint {
            x_cap,
            kappa,
            u_sqrt_x_max,
            shrink: 1.0,
            torque_a: a.into(),
            torque_b: b.into(),
            torque_c: c.into(),
        });
    }
    Grid {
        ds,
        constraints,
        breaches,
    }
}

/// The static-torque violations of grid points that cannot be held at rest.
fn not_holdable(segment: &str, grid: &Grid, bad: &NotHoldable, torque: f64) -> Vec<Violation> {
    let mut worst = [0.0_f64; 3];
    for &i in &bad.0 {
        for (j, w) in worst.iter_mut().enumerate() {
            let g = grid.constraints[i].torque_c[j];
            if g.abs() > w.abs() {
                *w = g;
            }
        }
    }
    (0..3)
        .filter(|&j| worst[j].abs() > torque)
        .map(|j| Violation {
            station: None,
            segment: Some(segment.to_string()),
            limit: format!("joint {} torque at rest [N·m]", j + 1),
            value: Some(worst[j]),
            allowed: format!("|τ| <= {}", significant(torque)),
        })
        .collect()
}

pub(crate) fn plan(
    job: &Job,
    cell: &CellConfig,
    period_s: f64,
    options: PlanOptions,
) -> Result<JobPlan, JobError> {
    if !(period_s.is_finite()
        && (delta_config::CONTROL_PERIOD_MIN_S..=delta_config::CONTROL_PERIOD_MAX_S)
            .contains(&period_s))
    {
        return Err(JobError::Config(ConfigError::Invalid {
            file: job.origin().to_path_buf(),
            key: "(control period)".into(),
            value: toml_float(period_s),
            allowed: format!(
                "{} <= period_s <= {}",
                toml_float(delta_config::CONTROL_PERIOD_MIN_S),
                toml_float(delta_config::CONTROL_PERIOD_MAX_S)
            ),
        }));
    }
    let stations = job.stations();
    let n = stations.len();
    let torque = job.limits.torque_fraction * cell.cell.torque_limit_nm;
    let jerk = options.jerk_limit.then_some(job.limits.tcp_jerk_mps3);
    let check_limits = Limits {
        speed: job.limits.tcp_speed_mps,
        accel: job.limits.tcp_accel_mps2,
        jerk,
        torque,
    };
    let plan_limits = PhaseLimits {
        accel: job.limits.tcp_accel_mps2 * PLAN_MARGIN,
        torque: torque * PLAN_MARGIN,
    };
    let exact_limits = PhaseLimits {
        accel: job.limits.tcp_accel_mps2,
        torque,
    };
    let empty = cell.model(0.0);
    let loaded = cell.model(job.payload_kg);

    let mut violations = Vec::new();
    let mut transfers = Vec::with_capacity(n);
    let mut peaks = Peaks::new();
    let (mut bound_total, mut baseline_total) = (0.0, Some(0.0));
    for i in 0..n {
        let (a, b) = (&stations[i], &stations[(i + 1) % n]);
        let segment = format!("{} -> {}", a.name, b.name);
        let top_z = a.xyz_m[2].max(b.xyz_m[2]) + job.lift_m;
        let path = TransferPath::new(
            Vector3::from(a.xyz_m),
            Vector3::from(b.xyz_m),
            top_z,
            job.blend_radius_m,
        );
        let model = if job.carries(i) { &loaded } else { &empty };
        let step = GRID_STEP_M.min(job.blend_radius_m / 20.0);
        let intervals = ((path.length() / step).ceil() as usize).max(64);
        let planning = grid(
            &path,
            model,
            cell,
            job.limits.tcp_speed_mps,
            jerk,
            intervals,
        );
        if !planning.breaches.is_empty() {
            // The path itself leaves the workspace: one violation per limit, the first breach.
            let mut seen: Vec<String> = Vec::new();
            for (_, reason) in &planning.breaches {
                let v = Violation::from_limit(None, Some(segment.clone()), reason);
                if !seen.contains(&v.limit) {
                    seen.push(v.limit.clone());
                    violations.push(v);
                }
            }
            continue;
        }
        let base = trapezoid(
            &grid(
                &path,
                model,
                cell,
                job.limits.tcp_speed_mps,
                None,
                intervals,
            )
            .constraints,
            planning.ds,
            &exact_limits,
        );
        // The bound: its own, finer grid, no jerk caps, the exact limits.
        let fine = grid(
            &path,
            model,
            cell,
            job.limits.tcp_speed_mps,
            None,
            intervals * BOUND_REFINEMENT,
        );
        match phase_plane_bound(&fine.constraints, fine.ds, &exact_limits) {
            Ok(t) => bound_total += t,
            Err(bad) => {
                violations.extend(not_holdable(&segment, &fine, &bad, torque));
                continue;
            }
        }
        baseline_total = baseline_total.zip(base).map(|(total, t)| total + t);

        // Time, check every sample, lower the speed where a sample breaks a limit, again.
        let mut constraints = planning.constraints.clone();
        let mut last_breaches = Vec::new();
        let mut outcome = None;
        for _ in 0..MAX_REFINEMENTS {
            let x = match topp_ra(&constraints, planning.ds, &plan_limits) {
                Ok(x) => x,
                Err(bad) => {
                    last_breaches = not_holdable(&segment, &planning, &bad, torque);
                    break;
                }
            };
            let profile = Profile::from_grid(&x, planning.ds);
            let profile = match jerk {
                Some(j) => jerk_limited(&profile, period_s / 2.0, j),
                None => profile,
            };
            let (breaches, transfer_peaks) = check_transfer(
                &segment,
                &path,
                &profile,
                model,
                cell,
                &check_limits,
                period_s,
            );
            if breaches.worst.is_empty() {
                outcome = Some((profile, transfer_peaks));
                break;
            }
            // The jerk-limited profile mixes the plan over the box: remedies spread as wide.
            let window = if jerk.is_some() {
                REFINE_WINDOW_M
            } else {
                4.0 * planning.ds
            };
            let mut speed_lowered = vec![false; constraints.len()];
            let mut shrink = vec![1.0_f64; constraints.len()];
            for &(s, ratio) in &breaches.at_s {
                let lo = ((s - window) / planning.ds).floor().max(0.0) as usize;
                let hi = (((s + window) / planning.ds).ceil() as usize).min(constraints.len() - 1);
                let planned = x_at(&x, lo, hi);
                for k in lo..=hi {
                    match ratio {
                        None if !speed_lowered[k] => {
                            speed_lowered[k] = true;
                            let c = &mut constraints[k];
                            c.x_cap = c.x_cap.min(planned) * REFINE_FACTOR;
                        }
                        None => {}
                        Some(r) => shrink[k] = shrink[k].min(r * SHRINK_FACTOR),
                    }
                }
            }
            for (c, f) in constraints.iter_mut().zip(shrink) {
                c.shrink *= f;
            }
            last_breaches = breaches.worst;
        }
        match outcome {
            Some((profile, transfer_peaks)) => {
                peaks.merge(&transfer_peaks);
                transfers.push(Transfer {
                    to: (i + 1) % n,
                    path,
                    profile,
                    start_s: 0.0,
                });
            }
            None => violations.extend(last_breaches),
        }
    }
    if !violations.is_empty() {
        return Err(JobError::Infeasible {
            file: job.origin().to_path_buf(),
            name: job.name.clone(),
            violations,
        });
    }
    let mut t = 0.0;
    let mut dwell_total = 0.0;
    for transfer in &mut transfers {
        transfer.start_s = t;
        let dwell = stations[transfer.to].dwell_s;
        dwell_total += dwell;
        t += transfer.profile.duration() + dwell;
    }
    let cycle_time_s = t;
    let report = PlanReport {
        feasible: true,
        cycle_time_s: Some(cycle_time_s),
        cycles_per_min: Some(60.0 / cycle_time_s),
        peak_torque_nm: Some(peaks.torque),
        torque_limit_nm: torque,
        peak_tcp_speed_mps: Some(peaks.speed),
        peak_tcp_accel_mps2: Some(peaks.accel),
        min_mu_ii: Some(peaks.mu_ii),
        max_cond_j: Some(peaks.cond_j),
        baseline_cycle_time_s: baseline_total.map(|b| b + dwell_total),
        bound_cycle_time_s: Some(bound_total + dwell_total),
        violations: Vec::new(),
    };
    Ok(JobPlan {
        cycles: job.cycles,
        home: Vector3::from(stations[0].xyz_m),
        stations: stations.iter().map(|s| Vector3::from(s.xyz_m)).collect(),
        starts: transfers.iter().map(|t| t.start_s).collect(),
        transfers,
        cycle_time_s,
        report,
        peak_jerk_mps3: peaks.jerk,
    })
}

/// The largest planned ṡ² on grid points lo..=hi.
fn x_at(x: &[f64], lo: usize, hi: usize) -> f64 {
    x[lo..=hi].iter().fold(0.0, |m, v| m.max(*v))
}
