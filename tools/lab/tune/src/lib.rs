//! `delta-lab tune` (what `deltactl tune` runs): the gains of one law searched offline, in the
//! simulation of this robot, for the worst case over a set of plants, and written as a gain
//! profile the cell accepts.
//!
//! * [`space`]: the coordinates per law, their bounds and scales, a bounds file;
//! * [`objective`]: the scenario set and the robust score of a profile ([`delta_sim::run_with`],
//!   the real-time services' loop and law code);
//! * [`optimise`]: CMA-ES over the unit cube, a generation evaluated in parallel, deterministic
//!   for a seed;
//! * [`output`]: `DIR/profile.toml`, the convergence figure and the report's pieces.
//!
//! The objective also runs the jobs [`TRAINING_JOBS`] on the heaviest plants, where they
//! overload the drives, so that the search sees saturation (the door path never reaches the
//! limit).
//!
//! After the search, the starting and the tuned profile are compared on every scenario over the
//! 10 s horizon of CONTROL.md §10, and on hold-out paths the search never saw (the circle and a
//! pick-and-place job) against the `recommended` profile.

mod objective;
mod optimise;
mod output;
mod space;

use anyhow::{Context, Result, bail};
use clap::Args;
use delta_config::CellConfig;
use delta_control::{ControllerKind, GainProfile};
use delta_trajectory::{CartesianReference, Trajectory};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use objective::{Bench, Evaluation, PerfectTracking, RunLimits, RunScore};
use serde::Serialize;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Largest `--budget` [objective evaluations].
pub const BUDGET_MAX: usize = 100_000;
/// Largest `--threads`.
pub const THREADS_MAX: usize = 256;
/// The goal of the issue for ABF-NTSMC in the robust scenario [rad RMS per joint].
pub const GOAL_RMS_RAD: f64 = 1.0e-4;
/// The job of the hold-out check, relative to the configuration file's directory.
pub const HOLDOUT_JOB: &str = "jobs/adept-25-305-25.toml";
/// The jobs of the overload training runs, relative to the configuration file's directory:
/// other jobs than the hold-out's, so that the hold-out stays unseen.
pub const TRAINING_JOBS: [&str; 1] = ["jobs/four-heights.toml"];
/// The training path (a trajectory of the configuration).
pub const TRAINING_PATH: &str = "door";
/// The hold-out trajectory.
pub const HOLDOUT_PATH: &str = "circle";

#[derive(Args, Debug)]
pub struct TuneArgs {
    /// The law whose gains are searched.
    #[arg(long, value_enum)]
    controller: ControllerKind,
    /// Objective evaluations the search may spend (each one simulation per scenario), at least
    /// one generation (CMA-ES's population: 7 for PID, 8 for FOPID, 9 for INSTSMC, 11 for
    /// ABF-NTSMC), at most 100000.
    #[arg(long, value_name = "N", default_value_t = 300, value_parser = parse_budget, allow_hyphen_values = true)]
    budget: usize,
    /// Seed of the search: the same seed gives the same profile, bit for bit.
    #[arg(long, value_name = "S", default_value_t = 1, value_parser = parse_seed, allow_hyphen_values = true)]
    seed: u64,
    /// Output directory: profile.toml, REPORT.md, convergence.png, result.json (created if
    /// missing; files of the same name are overwritten). Default: runs/tune-<law>.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The profile the search starts from; the other three laws are copied from it.
    #[arg(long, value_name = "PROFILE", default_value = "recommended")]
    from: String,
    /// The name of the emitted profile (default: tuned-<law>); a name the configuration does
    /// not define yet.
    #[arg(long, value_name = "NAME")]
    name: Option<String>,
    /// A TOML file of search bounds, `[<law>] key = [lo, hi]`, replacing the defaults
    /// (docs/TUNING.md lists the keys).
    #[arg(long, value_name = "FILE")]
    bounds: Option<PathBuf>,
    /// Simulated horizon of each training run [s] on the door path, 0 < S <= 60 (two door
    /// cycles: 5).
    #[arg(long, value_name = "S", default_value_t = 5.0, value_parser = parse_duration, allow_hyphen_values = true)]
    duration: f64,
    /// Simulated horizon of the before/after comparison and of the hold-out check [s],
    /// 0 < S <= 60 (the paper's: 10).
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = parse_duration, allow_hyphen_values = true)]
    check_duration: f64,
    /// Pick-and-place job of the hold-out check (default: config/jobs/adept-25-305-25.toml
    /// next to the configuration file).
    #[arg(long, value_name = "FILE")]
    job: Option<PathBuf>,
    /// Evaluation threads, 1..=256 (default: the CPUs this process may use). The result does
    /// not depend on it.
    #[arg(long, value_name = "N", value_parser = parse_threads, allow_hyphen_values = true)]
    threads: Option<usize>,
    /// Print one JSON object (no progress bar).
    #[arg(long)]
    json: bool,
}

fn parse_budget(text: &str) -> Result<usize, String> {
    let allowed = format!(
        "allowed: an integer N with 1 <= N <= {BUDGET_MAX}, and at least one generation of the law"
    );
    match text.trim().parse::<i128>() {
        Ok(n) if (1..=BUDGET_MAX as i128).contains(&n) => Ok(n as usize),
        Ok(n) => Err(format!("{n} is out of range ({allowed})")),
        Err(_) => Err(format!("'{text}' is not an integer ({allowed})")),
    }
}

fn parse_seed(text: &str) -> Result<u64, String> {
    text.trim().parse::<u64>().map_err(|_| {
        format!(
            "'{text}' is not a seed (allowed: an integer S with 0 <= S <= {})",
            u64::MAX
        )
    })
}

fn parse_threads(text: &str) -> Result<usize, String> {
    let allowed = format!("allowed: an integer N with 1 <= N <= {THREADS_MAX}");
    match text.trim().parse::<i128>() {
        Ok(n) if (1..=THREADS_MAX as i128).contains(&n) => Ok(n as usize),
        Ok(n) => Err(format!("{n} is out of range ({allowed})")),
        Err(_) => Err(format!("'{text}' is not an integer ({allowed})")),
    }
}

fn parse_duration(text: &str) -> Result<f64, String> {
    let max = delta_config::TRAJECTORY_DURATION_MAX_S;
    let allowed = format!("allowed: a number of seconds S with 0 < S <= {max}");
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a number ({allowed})"))?;
    if !(v.is_finite() && v > 0.0 && v <= max) {
        return Err(format!("{v} s is out of range ({allowed})"));
    }
    Ok(v)
}

/// A profile name the emitted block can carry: 1 to 64 of `A-Z a-z 0-9 _ -` (a bare TOML key).
fn check_name(name: &str, config: &CellConfig, config_path: &Path) -> Result<()> {
    let ok = (1..=64).contains(&name.len())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if !ok {
        bail!("--name {name:?}: allowed: 1 to 64 characters from A-Z a-z 0-9 _ -");
    }
    if config.profiles.contains_key(name) {
        bail!(
            "--name {name:?}: {} already defines [profiles.{name}]; allowed: a new name (defined: {})",
            config_path.display(),
            config
                .profiles
                .keys()
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

/// Per scenario, the figures of the JSON.
#[derive(Serialize)]
struct ScenarioJson {
    name: String,
    rms_error_rad_before: Option<[f64; 3]>,
    rms_error_rad_after: Option<[f64; 3]>,
    ci_before: Option<[f64; 3]>,
    ci_after: Option<[f64; 3]>,
}

#[derive(Serialize)]
struct TuneJson {
    profile: String,
    profile_file: PathBuf,
    evaluations: usize,
    wall_s: f64,
    objective_before: f64,
    objective_after: f64,
    scenarios: Vec<ScenarioJson>,
}

/// One hold-out path: recommended against tuned, every scenario.
struct Holdout {
    path: String,
    recommended: Evaluation,
    tuned: Evaluation,
    /// Per scenario, what perfect tracking of the path takes.
    needs: Vec<Option<PerfectTracking>>,
    /// The objectives over the scenarios whose plant can follow the path within the torque
    /// limit (recommended, tuned), `None` if there is none.
    feasible: Option<(f64, f64)>,
    limit_nm: f64,
}

impl Holdout {
    /// `recommended` against `tuned` on every scenario along `reference` over `duration_s`, each
    /// run measured against the plant's perfect tracking of the path.
    fn check(
        bench: &Bench,
        path: &str,
        reference: &(dyn CartesianReference + Sync),
        recommended: &GainProfile,
        tuned: &GainProfile,
        duration_s: f64,
    ) -> Holdout {
        let needs: Vec<Option<PerfectTracking>> = bench
            .scenarios
            .iter()
            .map(|s| bench.perfect_tracking(s, reference, duration_s))
            .collect();
        let limits: Vec<RunLimits> = needs
            .iter()
            .map(|n| RunLimits::from_need(n.as_ref()))
            .collect();
        Holdout::new(
            bench,
            path,
            bench.evaluate_on(recommended, reference, duration_s, &limits),
            bench.evaluate_on(tuned, reference, duration_s, &limits),
            needs,
        )
    }

    fn new(
        bench: &Bench,
        path: &str,
        recommended: Evaluation,
        tuned: Evaluation,
        needs: Vec<Option<PerfectTracking>>,
    ) -> Holdout {
        let limit = bench.config.cell.torque_limit_nm;
        let within = |e: &Evaluation| -> Vec<RunScore> {
            e.runs
                .iter()
                .zip(&needs)
                .filter(|(_, n)| n.is_some_and(|n| n.peak_torque_nm <= limit))
                .map(|(r, _)| r.clone())
                .collect()
        };
        let (r, t) = (within(&recommended), within(&tuned));
        let feasible =
            (!r.is_empty()).then(|| (objective::objective(&r), objective::objective(&t)));
        Holdout {
            path: path.to_string(),
            recommended,
            tuned,
            needs,
            feasible,
            limit_nm: limit,
        }
    }

    /// The verdict: the tuned objective no worse over all plants, and no worse over the plants
    /// that can follow the path within the torque limit. Over all plants alone, the overloaded
    /// ones (errors 100 times those of tracking) decide, and a profile that tracks worse
    /// wherever tracking is possible passes as long as it saturates gently.
    fn no_worse(&self) -> bool {
        self.tuned.objective <= self.recommended.objective
            && self.feasible.is_none_or(|(r, t)| t <= r)
    }

    /// The scenarios whose plant can follow the path within the torque limit.
    fn feasible_count(&self) -> usize {
        self.needs
            .iter()
            .filter(|n| n.is_some_and(|n| n.peak_torque_nm <= self.limit_nm))
            .count()
    }

    fn verdict(&self) -> String {
        let word = |worse: bool| if worse { "WORSE" } else { "no worse" };
        let mut v = format!(
            "objective recommended {:.4e}, tuned {:.4e}: {}",
            self.recommended.objective,
            self.tuned.objective,
            word(!self.no_worse())
        );
        let within = self.feasible_count();
        if let Some((r, t)) = self.feasible
            && within < self.needs.len()
        {
            let _ = write!(
                v,
                "; on the {within} of {} plants that can follow it within the torque limit: recommended {r:.4e}, tuned {t:.4e}: {}",
                self.needs.len(),
                word(t > r)
            );
        }
        v
    }
}

/// Whether two paths name the same file (compared as given where either cannot be resolved).
fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// Smallest eigenvalue of the nominal mass matrix along `trajectory`, every 10 ms of one door
/// cycle and more (the boundary-layer condition of CONTROL.md §7.4 needs it).
fn lambda_min_mass(config: &CellConfig, trajectory: &Trajectory, duration_s: f64) -> Result<f64> {
    let model = config.model(0.0);
    let kin = *model.kinematics();
    let mut lambda = f64::INFINITY;
    let steps = (duration_s / 0.01).ceil() as usize;
    for i in 0..=steps {
        let t = i as f64 * 0.01;
        let sample = trajectory.sample(t);
        let r = delta_trajectory::joint_reference(&kin, &sample)
            .with_context(|| format!("the training path is not reachable at t = {t} s"))?;
        let terms = model
            .terms(&r.q, &r.qdot)
            .with_context(|| format!("the training path cannot be assembled at t = {t} s"))?;
        let eig = terms.mass.symmetric_eigenvalues();
        lambda = lambda.min(eig.min());
    }
    Ok(lambda)
}

pub fn run(config_path: &Path, args: &TuneArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let config = CellConfig::load(config_path)?;
    let law = args.controller;
    let start = *config
        .profile(&args.from)
        .map_err(|e| anyhow::anyhow!("--from {:?}: {e}", args.from))?;
    let recommended = *config.profile("recommended")?;
    let name = args
        .name
        .clone()
        .unwrap_or_else(|| format!("tuned-{}", law.cli_name()));
    check_name(&name, &config, config_path)?;
    let period = config.cell.control_period_s;
    for (flag, value) in [
        ("--duration", args.duration),
        ("--check-duration", args.check_duration),
    ] {
        if value < period {
            bail!(
                "{flag} {value}: shorter than one control period; allowed: {period} <= S <= {}",
                delta_config::TRAJECTORY_DURATION_MAX_S
            );
        }
    }
    let check_s = args.check_duration;
    let trajectory = *config.trajectory(TRAINING_PATH)?;
    let holdout_trajectory = *config.trajectory(HOLDOUT_PATH)?;
    let job_path = args.job.clone().unwrap_or_else(|| {
        config_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(HOLDOUT_JOB)
    });
    let config_dir = config_path.parent().unwrap_or(Path::new("."));
    for training in TRAINING_JOBS {
        if same_file(&job_path, &config_dir.join(training)) {
            bail!(
                "--job {}: that is a job the search trains on ({}); allowed: any other job file",
                job_path.display(),
                TRAINING_JOBS.join(", ")
            );
        }
    }
    let plan = |path: &Path, what: &str| {
        delta_job::Job::load(path, &config)
            .and_then(|job| job.plan(&config, period))
            .with_context(|| format!("{what} {}", path.display()))
    };
    let job_plan = plan(&job_path, "hold-out job")?;
    let training_jobs = TRAINING_JOBS
        .iter()
        .map(|name| {
            let path = config_dir.join(name);
            plan(&path, "overload training job").map(|p| (*name, path, p))
        })
        .collect::<Result<Vec<_>>>()?;
    let lambda_min_m = lambda_min_mass(&config, &trajectory, args.duration.max(2.5))?;
    let margin = space::TorqueMargin::of(&config);
    let params = space::params_with_bounds(law, args.bounds.as_deref(), &start, &margin)?;
    let space = space::Space {
        law,
        params,
        base: start,
        period_s: period,
        lambda_min_m,
    };
    let lambda = optimise::population(space.dim());
    if args.budget < lambda {
        bail!(
            "--budget {}: less than one generation of {} ({lambda} evaluations for its {} coordinates); allowed: {lambda} <= N <= {BUDGET_MAX}",
            args.budget,
            law.display_name(),
            space.dim()
        );
    }
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/tune-{}", law.cli_name())));
    std::fs::create_dir_all(&out)
        .with_context(|| format!("--out {}: cannot create the directory", out.display()))?;
    let mut bench = Bench {
        scenarios: objective::scenario_set(&config)?,
        config,
        law,
        trajectory,
        duration_s: args.duration,
        training_limits: Vec::new(),
        overload_paths: Vec::new(),
        overload_duration_s: args.duration,
        overload: Vec::new(),
    };
    bench.training_limits = bench.run_limits(&trajectory, args.duration);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the evaluation threads")?;
    for (name, path, job) in training_jobs {
        pool.install(|| bench.add_overload_path(name, job, &recommended))
            .with_context(|| format!("overload training job {}", path.display()))?;
    }

    // --- Search -------------------------------------------------------------------------------
    let start_point = space.unit_point(&start);
    let before = pool.install(|| bench.evaluate(&start));
    let generations = args.budget / lambda;
    if !args.json {
        println!(
            "deltactl tune: {} from profile {:?}, {} coordinates, {generations} generation(s) of {lambda} ({} evaluations), {} scenarios x {} s on the {TRAINING_PATH} path, {threads} thread(s), seed {}",
            law.display_name(),
            args.from,
            space.dim(),
            generations * lambda,
            bench.scenarios.len(),
            args.duration,
            args.seed
        );
        println!(
            "objective of the starting profile: {:.4e}",
            before.objective
        );
    }
    let bar = if args.json || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::with_draw_target(
            Some((generations * lambda) as u64),
            ProgressDrawTarget::stderr(),
        );
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} evaluations  best {msg}  (eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar.set_message(format!("{:.4e}", before.objective));
        bar
    };
    let search_started = Instant::now();
    let found = pool.install(|| {
        optimise::search(
            &bench,
            &space,
            &start_point,
            before.objective,
            args.budget,
            args.seed,
            &|g| {
                bar.set_position(g.evaluations as u64);
                bar.set_message(format!("{:.4e}", g.best_so_far));
            },
        )
    })?;
    bar.finish_and_clear();
    let search_s = search_started.elapsed().as_secs_f64();
    let improved = found.objective < before.objective;
    let tuned_law = if improved {
        space.profile(&found.point)
    } else {
        start
    };
    let mut tuned = start;
    match law {
        ControllerKind::Pid => tuned.pid = tuned_law.pid,
        ControllerKind::Fopid => tuned.fopid = tuned_law.fopid,
        ControllerKind::Instsmc => tuned.instsmc = tuned_law.instsmc,
        ControllerKind::AbfNtsmc => tuned.abf_ntsmc = tuned_law.abf_ntsmc,
    }
    delta_config::validate_profile(&name, &tuned, &out.join("profile.toml")).context(
        "the tuned profile breaks a rule of the configuration (a defect of the search space)",
    )?;
    let after_objective = if improved {
        found.objective
    } else {
        before.objective
    };

    // --- Comparison and hold-out --------------------------------------------------------------
    let (before_full, after_full, holdouts, floors, tuned_overload) = pool.install(|| {
        let limits = bench.run_limits(&trajectory, check_s);
        let b = bench.evaluate_on(&start, &trajectory, check_s, &limits);
        let a = bench.evaluate_on(&tuned, &trajectory, check_s, &limits);
        let paths: [(&str, &(dyn CartesianReference + Sync)); 2] =
            [(HOLDOUT_PATH, &holdout_trajectory), ("job", &job_plan)];
        let holdouts: Vec<Holdout> = paths
            .iter()
            .map(|(path, reference)| {
                Holdout::check(&bench, path, *reference, &recommended, &tuned, check_s)
            })
            .collect();
        let floors: Vec<Option<PerfectTracking>> = bench
            .scenarios
            .iter()
            .map(|s| bench.perfect_tracking(s, &trajectory, check_s))
            .collect();
        (b, a, holdouts, floors, bench.evaluate(&tuned).overload)
    });
    let wall_s = started.elapsed().as_secs_f64();

    // --- Files --------------------------------------------------------------------------------
    let profile_file = out.join("profile.toml");
    let header = format!(
        "deltactl tune --controller {} --budget {} --seed {} --from {} --duration {}\n\
         {} gains searched ({} evaluations); the other laws are profile {:?}'s.\n\
         Objective (worst case over the scenarios, {} s door path, times the overload factor of {}): {:.4e} -> {:.4e}.\n\
         Append this block to a copy of config/delta-rt.toml and run it with --profile {name}.",
        law.cli_name(),
        args.budget,
        args.seed,
        args.from,
        args.duration,
        law.display_name(),
        found.evaluations,
        args.from,
        args.duration,
        TRAINING_JOBS.join(", "),
        before.objective,
        after_objective
    );
    std::fs::write(&profile_file, output::profile_toml(&name, &tuned, &header)?)
        .with_context(|| format!("cannot write {}", profile_file.display()))?;
    let png = out.join("convergence.png");
    output::convergence_png(
        &png,
        &format!(
            "deltactl tune --controller {} --budget {} --seed {}",
            law.cli_name(),
            args.budget,
            args.seed
        ),
        before.objective,
        &found.history,
    )
    .with_context(|| format!("cannot render {}", png.display()))?;
    let json = TuneJson {
        profile: name.clone(),
        profile_file: profile_file.clone(),
        evaluations: found.evaluations,
        wall_s,
        objective_before: before.objective,
        objective_after: after_objective,
        scenarios: bench
            .scenarios
            .iter()
            .zip(before_full.runs.iter().zip(&after_full.runs))
            .map(|(s, (b, a))| ScenarioJson {
                name: s.name.clone(),
                rms_error_rad_before: b.metrics().map(|m| m.rms_error_rad),
                rms_error_rad_after: a.metrics().map(|m| m.rms_error_rad),
                ci_before: b.metrics().map(|m| m.ci),
                ci_after: a.metrics().map(|m| m.ci),
            })
            .collect(),
    };
    let json_text = serde_json::to_string_pretty(&json)?;
    let json_file = out.join("result.json");
    std::fs::write(&json_file, &json_text)
        .with_context(|| format!("cannot write {}", json_file.display()))?;
    let report = Report {
        args,
        name: &name,
        law,
        bench: &bench,
        space: &space,
        found: &found,
        improved,
        before_objective: before.objective,
        after_objective,
        before: &before_full,
        after: &after_full,
        holdouts: &holdouts,
        floors: &floors,
        tuned_overload: &tuned_overload,
        search_s,
        wall_s,
        threads,
        job_path: &job_path,
    };
    let report_file = out.join("REPORT.md");
    std::fs::write(&report_file, report.markdown())
        .with_context(|| format!("cannot write {}", report_file.display()))?;

    if args.json {
        println!("{json_text}");
    } else {
        println!(
            "search: {} evaluations in {search_s:.1} s ({}); objective {:.4e} -> {:.4e}{}",
            found.evaluations,
            found.stopped_because,
            before.objective,
            after_objective,
            if improved {
                ""
            } else {
                " (nothing beat the starting profile: it is emitted unchanged)"
            }
        );
        print!("{}", report.scenario_table());
        print!("{}", report.overload_table());
        for h in &holdouts {
            println!("hold-out {}: {}", h.path, h.verdict());
        }
        println!(
            "wrote {}, {}, {} and {}; total {wall_s:.1} s wall",
            profile_file.display(),
            report_file.display(),
            png.display(),
            json_file.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Everything the report is written from.
struct Report<'a> {
    args: &'a TuneArgs,
    name: &'a str,
    law: ControllerKind,
    bench: &'a Bench,
    space: &'a space::Space,
    found: &'a optimise::Found,
    improved: bool,
    before_objective: f64,
    after_objective: f64,
    before: &'a Evaluation,
    after: &'a Evaluation,
    holdouts: &'a [Holdout],
    floors: &'a [Option<PerfectTracking>],
    /// The tuned profile's overload runs, in the order of [`Bench::overload`].
    tuned_overload: &'a [RunScore],
    search_s: f64,
    wall_s: f64,
    threads: usize,
    job_path: &'a Path,
}

impl Report<'_> {
    fn scenario_table(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(
            t,
            "| scenario | RMS e before [rad] | RMS e after [rad] | CI before | CI after | saturated cycles before / after | CI of perfect tracking |"
        );
        let _ = writeln!(t, "|---|---|---|---|---|---|---|");
        for (i, s) in self.bench.scenarios.iter().enumerate() {
            let (b, a) = (&self.before.runs[i], &self.after.runs[i]);
            let floor = self.floors[i]
                .map(|f| {
                    f.ci.iter()
                        .map(|v| format!("{v:.2}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_else(|| "–".into());
            let _ = writeln!(
                t,
                "| {} | {} | {} | {} | {} | {} / {} | {floor} |",
                s.name,
                output::errors_cell(b),
                output::errors_cell(a),
                output::ci_cell(b),
                output::ci_cell(a),
                b.saturated_cycles,
                a.saturated_cycles
            );
        }
        t
    }

    fn overload_table(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(
            t,
            "| overload run | peak torque of perfect tracking [N·m] | RMS e tuned [rad] | saturated cycles tuned | score recommended | score tuned |"
        );
        let _ = writeln!(t, "|---|---|---|---|---|---|");
        for (o, run) in self.bench.overload.iter().zip(self.tuned_overload) {
            let _ = writeln!(
                t,
                "| {} on {} | {:.1} | {} | {} | {:.3e} | {:.3e} |",
                self.bench.overload_paths[o.path].0,
                self.bench.scenarios[o.scenario].name,
                o.peak_torque_nm,
                output::errors_cell(run),
                run.saturated_cycles,
                o.reference_score,
                run.score
            );
        }
        t
    }

    fn holdout_table(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(
            t,
            "| path | scenario | peak torque of perfect tracking [N·m] | cycles perfect tracking is over the limit | RMS e recommended [rad] | RMS e tuned [rad] | CI recommended | CI tuned | saturated cycles recommended / tuned | score recommended | score tuned |"
        );
        let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|---|---|");
        for h in self.holdouts {
            for (i, s) in self.bench.scenarios.iter().enumerate() {
                let (r, n): (&RunScore, &RunScore) = (&h.recommended.runs[i], &h.tuned.runs[i]);
                let peak = h.needs[i].map_or("–".into(), |p| format!("{:.1}", p.peak_torque_nm));
                let forced = h.needs[i].map_or("–".into(), |p| p.overloaded_cycles.to_string());
                let _ = writeln!(
                    t,
                    "| {} | {} | {peak} | {forced} | {} | {} | {} | {} | {} / {} | {:.3e} | {:.3e} |",
                    h.path,
                    s.name,
                    output::errors_cell(r),
                    output::errors_cell(n),
                    output::ci_cell(r),
                    output::ci_cell(n),
                    r.saturated_cycles,
                    n.saturated_cycles,
                    r.score,
                    n.score
                );
            }
        }
        t
    }

    fn markdown(&self) -> String {
        let a = self.args;
        let mut m = String::new();
        let _ = writeln!(
            m,
            "# deltactl tune: {} → profile `{}`\n",
            self.law.display_name(),
            self.name
        );
        let _ = writeln!(
            m,
            "`deltactl tune --controller {} --budget {} --seed {} --from {} --duration {}` \
             ({} thread(s)): {} evaluations in {:.1} s, {:.1} s wall in all; the search stopped \
             because {}.\n",
            self.law.cli_name(),
            a.budget,
            a.seed,
            a.from,
            a.duration,
            self.threads,
            self.found.evaluations,
            self.search_s,
            self.wall_s,
            self.found.stopped_because
        );
        let _ = writeln!(
            m,
            "Objective ({} s of the `{TRAINING_PATH}` path: the largest worst-joint RMS error of \
             any scenario × (1 + {} · the largest CI excess of any scenario and joint over {}, or \
             over the plant's perfect-tracking CI where that is higher) × (1 + {} · the largest \
             saturated share of the cycles), times the overload factor of the overload training \
             runs (below)): **{:.4e} → {:.4e}**{}.\n",
            a.duration,
            objective::CI_WEIGHT,
            objective::CI_LIMIT,
            objective::SATURATION_WEIGHT,
            self.before_objective,
            self.after_objective,
            if self.improved {
                ""
            } else {
                " (nothing beat the starting profile, which is emitted unchanged)"
            }
        );
        let _ = writeln!(m, "![convergence](convergence.png)\n");
        let _ = writeln!(m, "## Scenario set\n");
        for s in &self.bench.scenarios {
            let _ = writeln!(m, "- `{}`: {}", s.name, s.description);
        }
        let _ = writeln!(m, "\n## Gains\n");
        let _ = writeln!(m, "| coordinate | bounds | scale | start | tuned |");
        let _ = writeln!(m, "|---|---|---|---|---|");
        let start_u = self.space.unit_point(&self.space.base);
        for (i, p) in self.space.params.iter().enumerate() {
            let tuned = if self.improved {
                p.value(self.found.point[i])
            } else {
                p.value(start_u[i])
            };
            let _ = writeln!(
                m,
                "| `{}` | {:.4e} … {:.4e} | {:?} | {:.4e} | {:.4e} |",
                p.name,
                p.lo,
                p.hi,
                p.scale,
                p.value(start_u[i]),
                tuned
            );
        }
        let _ = writeln!(
            m,
            "\n## Overload training runs, {} s\n\nThe jobs {} on the heaviest plants, where \
             following them takes more than the torque limit ({} N·m). The objective above is \
             the door path's times 1 + {} · the relative excess of each run's score over the \
             `recommended` profile's. Saturation is charged only beyond the cycles in which \
             perfect tracking needs more than the limit.\n",
            a.duration,
            TRAINING_JOBS
                .iter()
                .map(|j| format!("`{j}`"))
                .collect::<Vec<_>>()
                .join(" and "),
            self.bench.config.cell.torque_limit_nm,
            objective::OVERLOAD_WEIGHT
        );
        m.push_str(&self.overload_table());
        let _ = writeln!(
            m,
            "\n## Before and after, {} s of the `{TRAINING_PATH}` path\n",
            a.check_duration
        );
        let _ = writeln!(
            m,
            "Before: profile `{}`; after: `{}`. The last column is the chattering index the plant's \
             own inverse dynamics would give (perfect tracking): no controller that tracks goes below it.\n",
            a.from, self.name
        );
        m.push_str(&self.scenario_table());
        let robust = self.bench.scenarios.iter().position(|s| s.name == "robust");
        if let Some(i) = robust {
            let run = &self.after.runs[i];
            let need = self.floors[i].as_ref();
            let over_need = output::ci_over_need_cell(run, need);
            let _ = writeln!(
                m,
                "\nGoal (robust scenario: ≤ {GOAL_RMS_RAD:e} rad RMS on every joint, no saturation, \
                 and chattering ≤ {limit} against what the plant needs: the CI over the CI of \
                 perfect tracking, since perfect tracking on this plant has a CI above 1 and no \
                 controller that tracks gets below it): **{}** ({}; CI {}, over perfect tracking \
                 {over_need}; {} saturated cycles).",
                if output::meets_goal(run, need, GOAL_RMS_RAD) {
                    "met"
                } else {
                    "not met"
                },
                output::errors_cell(run),
                output::ci_cell(run),
                run.saturated_cycles,
                limit = objective::CI_LIMIT,
            );
        }
        let _ = writeln!(
            m,
            "\n## Hold-out: paths the search never saw, {} s\n",
            a.check_duration
        );
        let _ = writeln!(
            m,
            "`{HOLDOUT_PATH}` and the job `{}`, on every scenario, the `recommended` profile against `{}`. \
             Where the peak torque perfect tracking needs exceeds the torque limit ({} N·m), no \
             controller can follow the path on that plant: those rows measure how a law behaves in \
             saturation, which the training path never reaches.\n",
            self.job_path.display(),
            self.name,
            self.bench.config.cell.torque_limit_nm
        );
        m.push_str(&self.holdout_table());
        m.push('\n');
        for h in self.holdouts {
            let _ = writeln!(
                m,
                "- `{}`: objective recommended {:.4e}, tuned {:.4e}: **{}**",
                h.path,
                h.recommended.objective,
                h.tuned.objective,
                if h.no_worse() { "no worse" } else { "worse" }
            );
        }
        let _ = writeln!(
            m,
            "\nThe profile is `profile.toml`: append it to a copy of the configuration and use \
             `--profile {}` with `deltactl run` or `deltactl reproduce`.",
            self.name
        );
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_config() -> CellConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/delta-rt.toml");
        CellConfig::load(&path).expect("the shipped configuration loads")
    }

    fn bench(config: CellConfig) -> Bench {
        let trajectory = *config.trajectory(TRAINING_PATH).unwrap();
        Bench {
            scenarios: objective::scenario_set(&config).unwrap(),
            config,
            law: ControllerKind::AbfNtsmc,
            trajectory,
            duration_s: 1.0,
            training_limits: Vec::new(),
            overload_paths: Vec::new(),
            overload_duration_s: 1.0,
            overload: Vec::new(),
        }
    }

    /// The job hold-out, with its overloaded plants, still tells a worse profile from its
    /// reference: not charging the saturation the path forces does not make it unable to fail.
    #[test]
    fn the_job_hold_out_fails_for_a_profile_that_handles_the_job_worse() {
        let config = shipped_config();
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config");
        let period = config.cell.control_period_s;
        let job = delta_job::Job::load(&dir.join(HOLDOUT_JOB), &config)
            .and_then(|job| job.plan(&config, period))
            .unwrap();
        let recommended = *config.profile("recommended").unwrap();
        let mut sluggish = recommended;
        let a = &mut sluggish.abf_ntsmc;
        a.k1 = a.k1.map(|k| k / 5.0);
        a.h = a.h.map(|h| h / 5.0);
        let bench = bench(config);
        let duration_s = 3.0;

        let same = Holdout::check(&bench, "job", &job, &recommended, &recommended, duration_s);
        assert!(
            same.feasible_count() < bench.scenarios.len() && same.feasible_count() > 0,
            "the horizon must hold plants that can and plants that cannot follow the job: {}",
            same.feasible_count()
        );
        assert!(same.no_worse(), "{}", same.verdict());

        // The sluggish gains track 10 times worse where the job can be followed, and saturate
        // more gently where it cannot: better over all plants (measured), worse where tracking
        // is possible, so the verdict fails.
        let worse = Holdout::check(&bench, "job", &job, &recommended, &sluggish, duration_s);
        let (r, t) = worse.feasible.unwrap();
        assert!(t > r, "{}", worse.verdict());
        assert!(!worse.no_worse(), "{}", worse.verdict());
        // And the other way round: worse over all plants fails too.
        let reversed = Holdout::check(&bench, "job", &job, &sluggish, &recommended, duration_s);
        assert!(
            reversed.tuned.objective > reversed.recommended.objective,
            "{}",
            reversed.verdict()
        );
        assert!(!reversed.no_worse(), "{}", reversed.verdict());
    }
}
