//! The robust objective of `deltactl tune`: one candidate profile simulated on every scenario of
//! the set with [`delta_sim::run_with`] (the loop and law code of the real-time services), each
//! run's worst-joint RMS error, chattering and saturation measured, and the candidate scored by
//! the worst of each over the scenarios.
//!
//! The scenarios of a set run in parallel on the rayon pool the caller installs; their results
//! are collected in the set's order and reduced in that order, so a score does not depend on the
//! number of threads.
//!
//! The training path never comes near the torque limit, so besides it the objective runs a
//! pick-and-place job on the heaviest plants of the set, where following it takes more torque
//! than the drives have ([`OverloadRun`]). No controller follows the job there; a candidate is
//! penalised where it handles that overload worse than the `recommended` profile does.
//!
//! Saturation is charged to a law only beyond what the path forces on the plant: the cycles in
//! which following the path exactly would take more than the torque limit ([`RunLimits`]) are
//! the plant's demand, and every controller that follows the path saturates in them. On a plant
//! that can follow the path that count is zero and the penalty is on every saturated cycle.

use anyhow::Result;
use delta_config::CellConfig;
use delta_control::{ControllerKind, GainProfile};
use delta_job::JobPlan;
use delta_robot::{DeltaModel, MassParams, PlantKnobs, Vector3};
use delta_sim::{Metrics, SimSetup};
use delta_trajectory::{CartesianReference, Trajectory};
use rayon::prelude::*;

/// Chattering index above which a run is penalised (the issue's bound), unless the plant's own
/// perfect-tracking index ([`Bench::perfect_tracking`]) is higher: then above that.
pub const CI_LIMIT: f64 = 1.2;
/// Penalty factor per unit of chattering index above the limit: CI 1.3 doubles the score.
pub const CI_WEIGHT: f64 = 10.0;
/// Penalty factor per saturated share of the cycles: saturating 1 % of the cycles doubles it.
pub const SATURATION_WEIGHT: f64 = 100.0;
/// The score of a run that failed (the plant left the workspace, a law returned an error): worse
/// than any run that finished, and finite so that the optimiser can rank it.
pub const FAILED_SCORE: f64 = 1.0e6;
/// Model mass errors of the set: the plant's link masses and inertias scaled by these.
pub const MASS_ERRORS: [f64; 2] = [1.1, 0.9];
/// Penalty factor per relative excess of an overload run's score over that of the `recommended`
/// profile: 10 % worse doubles the objective.
pub const OVERLOAD_WEIGHT: f64 = 10.0;
/// The scenarios the overload path runs on: the heaviest plants of the set.
pub const OVERLOAD_SCENARIOS: [&str; 2] = ["robust", "mass+10%"];
/// Payloads of the set besides the robust scenario's own [kg].
pub const EXTRA_PAYLOADS_KG: [f64; 2] = [0.0, 1.0];

/// One plant of the scenario set.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    /// What it is, in words (for the report).
    pub description: String,
    pub knobs: PlantKnobs,
    /// The plant's masses (the controllers always use the configured, nominal ones).
    pub plant_mass: MassParams,
}

/// The link masses and inertias of `mass` times `factor` (gear ratio, gearbox and rotor inertia
/// and the geometry of the masses unchanged: the drive train is known from its data sheet).
pub fn scaled_links(mass: &MassParams, factor: f64) -> MassParams {
    MassParams {
        upper_arm_mass_kg: mass.upper_arm_mass_kg * factor,
        upper_arm_inertia_kgm2: mass.upper_arm_inertia_kgm2 * factor,
        elbow_mass_kg: mass.elbow_mass_kg * factor,
        forearm_pair_mass_kg: mass.forearm_pair_mass_kg * factor,
        plate_mass_kg: mass.plate_mass_kg * factor,
        ..*mass
    }
}

/// The scenario set, built from the configuration's `paper` and `robust` scenarios: paper,
/// robust, robust with the other payloads (0 and 1 kg besides robust's own), robust with the
/// plant's link masses ±10 % off the model, and the nominal plant with robust's disturbance.
pub fn scenario_set(config: &CellConfig) -> Result<Vec<Scenario>> {
    let paper = *config.scenario("paper")?;
    let robust = *config.scenario("robust")?;
    let nominal = config.robot.mass;
    let mut set = vec![
        Scenario {
            name: "paper".into(),
            description: "`[scenarios.paper]`: the nominal plant with the paper's disturbance"
                .into(),
            knobs: paper,
            plant_mass: nominal,
        },
        Scenario {
            name: "robust".into(),
            description: format!(
                "`[scenarios.robust]`: +{} kg payload, friction, disturbance gain {}",
                robust.extra_payload_kg, robust.disturbance_gain
            ),
            knobs: robust,
            plant_mass: nominal,
        },
    ];
    for payload in EXTRA_PAYLOADS_KG {
        if payload != robust.extra_payload_kg {
            set.push(Scenario {
                name: format!("payload-{payload}kg"),
                description: format!("robust with a {payload} kg payload instead"),
                knobs: PlantKnobs {
                    extra_payload_kg: payload,
                    ..robust
                },
                plant_mass: nominal,
            });
        }
    }
    for factor in MASS_ERRORS {
        let percent = ((factor - 1.0) * 100.0).round();
        set.push(Scenario {
            name: format!("mass{percent:+}%"),
            description: format!(
                "robust with the plant's link masses and inertias {percent:+} % off the model"
            ),
            knobs: robust,
            plant_mass: scaled_links(&nominal, factor),
        });
    }
    set.push(Scenario {
        name: "disturbance".into(),
        description: format!(
            "the nominal plant with robust's disturbance (gain {})",
            robust.disturbance_gain
        ),
        knobs: PlantKnobs {
            disturbance_gain: robust.disturbance_gain,
            ..paper
        },
        plant_mass: nominal,
    });
    Ok(set)
}

/// What a run is measured against, from the plant's perfect tracking of the same path and
/// horizon ([`Bench::run_limits`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunLimits {
    /// Per joint, the chattering index above which the run is penalised: [`CI_LIMIT`], or the
    /// perfect-tracking CI where that is higher.
    pub ci: [f64; 3],
    /// The cycles in which perfect tracking needs more than the torque limit: saturation the
    /// path forces on the plant, not charged to the law.
    pub forced_saturation_cycles: u64,
}

impl RunLimits {
    /// [`CI_LIMIT`] on every joint and no forced saturation.
    pub const PLAIN: RunLimits = RunLimits {
        ci: [CI_LIMIT; 3],
        forced_saturation_cycles: 0,
    };

    /// The limits a run is measured against where perfect tracking takes `need`.
    pub fn from_need(need: Option<&PerfectTracking>) -> RunLimits {
        let Some(need) = need else {
            return RunLimits::PLAIN;
        };
        RunLimits {
            ci: need.ci.map(|f| {
                if f.is_finite() {
                    f.max(CI_LIMIT)
                } else {
                    CI_LIMIT
                }
            }),
            forced_saturation_cycles: need.overloaded_cycles,
        }
    }
}

/// What every simulation of a tune shares.
#[derive(Debug, Clone)]
pub struct Bench {
    pub config: CellConfig,
    pub law: ControllerKind,
    pub scenarios: Vec<Scenario>,
    /// The training path.
    pub trajectory: Trajectory,
    pub duration_s: f64,
    /// Per scenario, what the training runs are measured against ([`Bench::run_limits`] of the
    /// training path).
    pub training_limits: Vec<RunLimits>,
    /// The paths of the overload runs (planned jobs, each with its name) and the runs.
    pub overload_paths: Vec<(String, JobPlan)>,
    /// The horizon of the overload runs [s].
    pub overload_duration_s: f64,
    pub overload: Vec<OverloadRun>,
}

/// One training run along the overload path, on a plant that cannot follow it within the torque
/// limit. Its score is compared with that of the `recommended` profile on the same run.
#[derive(Debug, Clone)]
pub struct OverloadRun {
    /// Index into [`Bench::overload_paths`].
    pub path: usize,
    /// Index into [`Bench::scenarios`].
    pub scenario: usize,
    pub limits: RunLimits,
    /// The peak torque perfect tracking of the path needs on this plant [N·m].
    pub peak_torque_nm: f64,
    /// The `recommended` profile's score on this run.
    pub reference_score: f64,
}

/// The factor the overload runs put on the objective: per run, 1 + [`OVERLOAD_WEIGHT`] · the
/// relative excess of its score over the reference's (1 where it is no worse).
pub fn overload_factor(runs: &[RunScore], overload: &[OverloadRun]) -> f64 {
    runs.iter()
        .zip(overload)
        .map(|(run, o)| {
            let excess = (run.score / o.reference_score - 1.0).max(0.0);
            if excess.is_finite() {
                1.0 + OVERLOAD_WEIGHT * excess
            } else {
                FAILED_SCORE
            }
        })
        .product()
}

/// The three factors of a run's score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terms {
    /// The worst joint's RMS error [rad].
    pub error_rad: f64,
    /// The largest excess of a joint's CI over its threshold (0: none).
    pub ci_excess: f64,
    /// The share of the cycles with a saturated command beyond those the path forces
    /// ([`RunLimits::forced_saturation_cycles`]).
    pub saturated_share: f64,
}

impl Terms {
    /// error × (1 + CI_WEIGHT · CI excess) × (1 + SATURATION_WEIGHT · saturated share), at most
    /// [`FAILED_SCORE`].
    pub fn score(&self) -> f64 {
        let s = self.error_rad
            * (1.0 + CI_WEIGHT * self.ci_excess)
            * (1.0 + SATURATION_WEIGHT * self.saturated_share);
        if s.is_finite() {
            s.min(FAILED_SCORE)
        } else {
            FAILED_SCORE
        }
    }
}

/// One simulated run, scored.
#[derive(Debug, Clone)]
pub struct RunScore {
    /// The metrics, or why the run stopped.
    pub outcome: Result<Metrics, String>,
    /// Cycles in which the command of any joint exceeded the torque limit.
    pub saturated_cycles: u64,
    /// The factors of its score; `None` for a run that failed or was not finite.
    pub terms: Option<Terms>,
    /// [`Terms::score`], [`FAILED_SCORE`] without terms.
    pub score: f64,
}

impl RunScore {
    pub fn metrics(&self) -> Option<&Metrics> {
        self.outcome.as_ref().ok()
    }
}

/// What perfect tracking of a reference takes on one plant ([`Bench::perfect_tracking`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerfectTracking {
    /// Its chattering index per joint.
    pub ci: [f64; 3],
    /// The largest torque of any joint [N·m].
    pub peak_torque_nm: f64,
    /// The cycles in which a joint needs more than the torque limit.
    pub overloaded_cycles: u64,
}

/// A candidate's runs, in the order of the scenario set, and its objective.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub runs: Vec<RunScore>,
    /// The overload runs, in the order of [`Bench::overload`] (empty off the training path).
    pub overload: Vec<RunScore>,
    pub objective: f64,
}

/// The factors of one run's score: the worst joint's RMS error, the largest excess of a joint's
/// CI over its threshold, the share of the cycles saturated beyond those the path forces;
/// `None` if a value was not finite.
pub fn terms(metrics: &Metrics, saturated_cycles: u64, limits: &RunLimits) -> Option<Terms> {
    if !metrics.all_finite || metrics.cycles == 0 {
        return None;
    }
    let error_rad = metrics.rms_error_rad.iter().copied().fold(0.0, f64::max);
    let ci_excess = metrics
        .ci
        .iter()
        .zip(&limits.ci)
        .map(|(ci, limit)| (ci - limit).max(0.0))
        .fold(0.0, f64::max);
    let t = Terms {
        error_rad,
        ci_excess,
        saturated_share: saturated_cycles.saturating_sub(limits.forced_saturation_cycles) as f64
            / metrics.cycles as f64,
    };
    (t.error_rad.is_finite() && metrics.ci.iter().all(|c| c.is_finite())).then_some(t)
}

/// The objective of a candidate: each factor at its worst over the scenarios, multiplied as in
/// [`Terms::score`] (the worst scenario's error, weighted with the worst chattering and the worst
/// saturation of any scenario, so that chattering on a plant with a small error is not free);
/// [`FAILED_SCORE`] if any run failed.
pub fn objective(runs: &[RunScore]) -> f64 {
    let mut worst = Terms {
        error_rad: 0.0,
        ci_excess: 0.0,
        saturated_share: 0.0,
    };
    for run in runs {
        let Some(t) = run.terms else {
            return FAILED_SCORE;
        };
        worst.error_rad = worst.error_rad.max(t.error_rad);
        worst.ci_excess = worst.ci_excess.max(t.ci_excess);
        worst.saturated_share = worst.saturated_share.max(t.saturated_share);
    }
    worst.score()
}

impl Bench {
    /// The simulation setup of `gains` for this bench's law and `scenario`, over `duration_s`.
    pub fn setup(&self, gains: &GainProfile, scenario: &Scenario, duration_s: f64) -> SimSetup {
        SimSetup {
            geometry: self.config.robot.geometry,
            mass: self.config.robot.mass,
            knobs: scenario.knobs,
            gains: *gains,
            controller: self.law,
            trajectory: self.trajectory,
            period_s: self.config.cell.control_period_s,
            torque_limit_nm: self.config.cell.torque_limit_nm,
            duration_s,
        }
    }

    /// One run of `gains` on `scenario` along `reference`, measured against `limits`.
    pub fn run(
        &self,
        gains: &GainProfile,
        scenario: &Scenario,
        reference: &dyn CartesianReference,
        duration_s: f64,
        limits: &RunLimits,
    ) -> RunScore {
        let setup = self.setup(gains, scenario, duration_s);
        let mut saturated_cycles = 0u64;
        let outcome = delta_sim::run_with(&setup, &scenario.plant_mass, reference, |rec| {
            if rec.tau_cmd != rec.tau {
                saturated_cycles += 1;
            }
        })
        .map_err(|e| e.to_string());
        let terms = outcome
            .as_ref()
            .ok()
            .and_then(|m| terms(m, saturated_cycles, limits));
        RunScore {
            outcome,
            saturated_cycles,
            score: terms.map_or(FAILED_SCORE, |t| t.score()),
            terms,
        }
    }

    /// `gains` on every scenario along `reference`, in parallel, reduced in the set's order;
    /// `limits` as [`Bench::run_limits`] gives them for that path and horizon.
    pub fn evaluate_on(
        &self,
        gains: &GainProfile,
        reference: &(dyn CartesianReference + Sync),
        duration_s: f64,
        limits: &[RunLimits],
    ) -> Evaluation {
        let runs: Vec<RunScore> = self
            .scenarios
            .par_iter()
            .zip(limits)
            .map(|(s, limit)| self.run(gains, s, reference, duration_s, limit))
            .collect();
        let objective = objective(&runs);
        Evaluation {
            runs,
            overload: Vec::new(),
            objective,
        }
    }

    /// `gains` on the training path and on the overload runs over the tuning horizon: the
    /// objective the optimiser sees, the training path's multiplied by [`overload_factor`].
    pub fn evaluate(&self, gains: &GainProfile) -> Evaluation {
        let (mut evaluation, overload) = rayon::join(
            || {
                self.evaluate_on(
                    gains,
                    &self.trajectory,
                    self.duration_s,
                    &self.training_limits,
                )
            },
            || self.overload_runs(gains),
        );
        let factor = overload_factor(&overload, &self.overload);
        evaluation.objective = (evaluation.objective * factor).min(FAILED_SCORE);
        evaluation.overload = overload;
        evaluation
    }

    /// `gains` on each overload run, in parallel, in the order of [`Bench::overload`].
    fn overload_runs(&self, gains: &GainProfile) -> Vec<RunScore> {
        self.overload
            .par_iter()
            .map(|o| {
                self.run(
                    gains,
                    &self.scenarios[o.scenario],
                    &self.overload_paths[o.path].1,
                    self.overload_duration_s,
                    &o.limits,
                )
            })
            .collect()
    }

    /// Adds the overload runs of `path` (named `path_name`) on the [`OVERLOAD_SCENARIOS`], each
    /// with the score of `reference` there; an error if a scenario is missing or its plant can
    /// follow the path within the torque limit (the run would not train saturation).
    pub fn add_overload_path(
        &mut self,
        path_name: &str,
        path: JobPlan,
        reference: &GainProfile,
    ) -> Result<()> {
        let limit = self.config.cell.torque_limit_nm;
        let index = self.overload_paths.len();
        let mut runs = Vec::new();
        for name in OVERLOAD_SCENARIOS {
            let scenario = self
                .scenarios
                .iter()
                .position(|s| s.name == name)
                .ok_or_else(|| anyhow::anyhow!("the scenario set has no {name:?}"))?;
            let s = &self.scenarios[scenario];
            let need = self
                .perfect_tracking(s, &path, self.overload_duration_s)
                .ok_or_else(|| anyhow::anyhow!("the overload path leaves the workspace"))?;
            if need.peak_torque_nm <= limit {
                anyhow::bail!(
                    "the overload path needs at most {:.1} N·m on {name:?}, within the torque limit {limit} N·m: it would not train saturation",
                    need.peak_torque_nm
                );
            }
            let limits = RunLimits::from_need(Some(&need));
            let reference_score = self
                .run(reference, s, &path, self.overload_duration_s, &limits)
                .score;
            runs.push(OverloadRun {
                path: index,
                scenario,
                limits,
                peak_torque_nm: need.peak_torque_nm,
                reference_score,
            });
        }
        self.overload_paths.push((path_name.to_string(), path));
        self.overload.extend(runs);
        Ok(())
    }

    /// Per scenario, what a run along `reference` is measured against: its CI above
    /// [`CI_LIMIT`], or above the plant's perfect-tracking index where that is higher (the part
    /// of the torque activity that tracking itself needs is not chattering), and its saturation
    /// beyond the cycles in which perfect tracking needs more than the torque limit.
    pub fn run_limits(
        &self,
        reference: &dyn CartesianReference,
        duration_s: f64,
    ) -> Vec<RunLimits> {
        self.scenarios
            .iter()
            .map(|s| RunLimits::from_need(self.perfect_tracking(s, reference, duration_s).as_ref()))
            .collect()
    }

    /// What following `reference` exactly on `scenario` takes: the torque the plant needs (its
    /// own masses and payload, friction, minus the disturbance). Its chattering index (total
    /// variation over that of the nominal inverse dynamics) is the floor no controller that
    /// tracks goes below; where it exceeds [`CI_LIMIT`], the limit cannot be met on that plant.
    /// Its peak above the torque limit means no controller can follow the reference there.
    /// `None` if the reference leaves the workspace.
    pub fn perfect_tracking(
        &self,
        scenario: &Scenario,
        reference: &dyn CartesianReference,
        duration_s: f64,
    ) -> Option<PerfectTracking> {
        let setup = self.setup(&self.config.profiles["recommended"], scenario, duration_s);
        let nominal = setup.nominal_model();
        let plant = DeltaModel::new(
            setup.geometry,
            &scenario.knobs.true_mass(&scenario.plant_mass),
            scenario.knobs.extra_payload_kg,
        );
        let kin = *nominal.kinematics();
        let mut previous: Option<(Vector3<f64>, Vector3<f64>)> = None;
        let (mut tv_needed, mut tv_nominal) = (Vector3::zeros(), Vector3::zeros());
        let mut peak_torque_nm: f64 = 0.0;
        let mut overloaded_cycles = 0u64;
        for cycle in 0..setup.cycles() {
            let t = cycle as f64 * setup.period_s;
            let sample = reference.sample(t);
            let r = delta_trajectory::joint_reference(&kin, &sample).ok()?;
            let nominal_tau = delta_sim::inverse_dynamics_along(&nominal, &r, &sample.p).ok()?;
            let needed = delta_sim::inverse_dynamics_along(&plant, &r, &sample.p).ok()?
                + scenario.knobs.friction(&r.qdot)
                - scenario.knobs.disturbance(t);
            peak_torque_nm = peak_torque_nm.max(needed.amax());
            if needed.amax() > setup.torque_limit_nm {
                overloaded_cycles += 1;
            }
            if let Some((n0, p0)) = previous {
                tv_needed += (needed - n0).abs();
                tv_nominal += (nominal_tau - p0).abs();
            }
            previous = Some((needed, nominal_tau));
        }
        Some(PerfectTracking {
            ci: tv_needed.component_div(&tv_nominal).into(),
            peak_torque_nm,
            overloaded_cycles,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(error: f64, ci: f64) -> Metrics {
        Metrics {
            cycles: 1000,
            rms_error_rad: [error / 2.0, error, error / 3.0],
            max_error_rad: [0.0; 3],
            rms_torque_nm: [0.0; 3],
            rms_correction_nm: [0.0; 3],
            tv_nm: [0.0; 3],
            tv_id_nm: [0.0; 3],
            ci: [1.0, ci, 1.0],
            cart_rms_mm: 0.0,
            cart_failures: 0,
            all_finite: true,
        }
    }

    fn run(m: Metrics, saturated_cycles: u64, ci: &[f64; 3]) -> RunScore {
        run_forced(m, saturated_cycles, ci, 0)
    }

    fn run_forced(m: Metrics, saturated_cycles: u64, ci: &[f64; 3], forced: u64) -> RunScore {
        let limits = RunLimits {
            ci: *ci,
            forced_saturation_cycles: forced,
        };
        let terms = terms(&m, saturated_cycles, &limits);
        RunScore {
            outcome: Ok(m),
            saturated_cycles,
            score: terms.map_or(FAILED_SCORE, |t| t.score()),
            terms,
        }
    }

    #[test]
    fn the_score_weighs_the_worst_joint_with_chattering_and_saturation() {
        let limit = [CI_LIMIT; 3];
        assert_eq!(run(metrics(1e-4, 1.1), 0, &limit).score, 1e-4);
        let chattering = run(metrics(1e-4, 1.3), 0, &limit).score;
        assert!((chattering - 2e-4).abs() < 1e-15, "{chattering}");
        // Above the plant's own floor only.
        assert_eq!(run(metrics(1e-4, 1.3), 0, &[1.0, 1.3, 1.0]).score, 1e-4);
        let saturated = run(metrics(1e-4, 1.0), 10, &limit).score;
        assert!((saturated - 2e-4).abs() < 1e-15, "{saturated}");
        let mut broken = metrics(1e-4, 1.0);
        broken.all_finite = false;
        assert_eq!(run(broken, 0, &limit).score, FAILED_SCORE);
        assert_eq!(run(metrics(1e-4, f64::NAN), 0, &limit).score, FAILED_SCORE);
    }

    #[test]
    fn saturation_the_path_forces_is_not_charged_but_any_beyond_it_is() {
        let limit = [CI_LIMIT; 3];
        // 1000 cycles, 10 of which perfect tracking needs more than the limit.
        assert_eq!(run_forced(metrics(1e-4, 1.0), 10, &limit, 10).score, 1e-4);
        assert_eq!(run_forced(metrics(1e-4, 1.0), 4, &limit, 10).score, 1e-4);
        let beyond = run_forced(metrics(1e-4, 1.0), 20, &limit, 10).score;
        assert!((beyond - 2e-4).abs() < 1e-15, "{beyond}");
        // The error still counts in full where the plant cannot follow.
        assert_eq!(run_forced(metrics(3e-4, 1.0), 10, &limit, 10).score, 3e-4);
    }

    #[test]
    fn limits_come_from_the_plant_s_perfect_tracking() {
        let need = PerfectTracking {
            ci: [1.1, 1.3, f64::NAN],
            peak_torque_nm: 112.0,
            overloaded_cycles: 42,
        };
        let l = RunLimits::from_need(Some(&need));
        assert_eq!(l.ci, [CI_LIMIT, 1.3, CI_LIMIT]);
        assert_eq!(l.forced_saturation_cycles, 42);
        assert_eq!(RunLimits::from_need(None), RunLimits::PLAIN);
    }

    #[test]
    fn the_objective_takes_each_factor_at_its_worst_scenario() {
        let limit = [CI_LIMIT; 3];
        // A large error without chattering and chattering at a tiny error: both count.
        let runs = [
            run(metrics(1e-4, 1.0), 0, &limit),
            run(metrics(1e-8, 2.2), 0, &limit),
        ];
        assert!((objective(&runs) - 1e-4 * 11.0).abs() < 1e-15);
        let failed = RunScore {
            outcome: Err("left the workspace".into()),
            saturated_cycles: 0,
            terms: None,
            score: FAILED_SCORE,
        };
        assert_eq!(objective(&[runs[0].clone(), failed]), FAILED_SCORE);
    }

    #[test]
    fn an_overload_run_worse_than_the_reference_scales_the_objective() {
        let limit = [CI_LIMIT; 3];
        let reference = |score| OverloadRun {
            path: 0,
            scenario: 0,
            limits: RunLimits::PLAIN,
            peak_torque_nm: 110.0,
            reference_score: score,
        };
        let runs = [
            run(metrics(1e-2, 1.0), 0, &limit),
            run(metrics(1e-2, 1.0), 0, &limit),
        ];
        // No worse than the reference: no penalty; 10 % worse: doubled; both: quadrupled.
        assert_eq!(
            overload_factor(&runs, &[reference(1e-2), reference(2e-2)]),
            1.0
        );
        let once = overload_factor(&runs, &[reference(1e-2 / 1.1), reference(1e-2)]);
        assert!((once - 2.0).abs() < 1e-9, "{once}");
        let twice = overload_factor(&runs, &[reference(1e-2 / 1.1), reference(1e-2 / 1.1)]);
        assert!((twice - 4.0).abs() < 1e-9, "{twice}");
        let failed = RunScore {
            outcome: Err("left the workspace".into()),
            saturated_cycles: 0,
            terms: None,
            score: FAILED_SCORE,
        };
        assert!(overload_factor(&[failed], &[reference(1e-2)]) >= 1e6);
    }

    #[test]
    fn the_set_holds_the_issue_s_plants() {
        let config = CellConfig::spec();
        let set = scenario_set(&config).unwrap();
        let names: Vec<&str> = set.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "paper",
                "robust",
                "payload-0kg",
                "payload-1kg",
                "mass+10%",
                "mass-10%",
                "disturbance"
            ]
        );
        assert_eq!(set[3].knobs.extra_payload_kg, 1.0);
        assert_eq!(
            set[3].knobs.coulomb_friction_nm,
            config.scenarios["robust"].coulomb_friction_nm
        );
        let heavy = &set[4].plant_mass;
        assert!((heavy.plate_mass_kg / config.robot.mass.plate_mass_kg - 1.1).abs() < 1e-12);
        assert_eq!(heavy.gear_ratio, config.robot.mass.gear_ratio);
        assert_eq!(set[6].knobs.extra_payload_kg, 0.0);
        assert_eq!(
            set[6].knobs.disturbance_gain,
            config.scenarios["robust"].disturbance_gain
        );
    }
}
