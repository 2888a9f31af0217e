//! `delta-lab reproduce` (what `deltactl reproduce` runs): the closed-loop comparison of Zhu, He &
//! Li (2024) between PID, FOPID, INSTSMC and ABF-NTSMC, re-run offline on the configured plant
//! (CONTROL.md §10).
//!
//! Every selected (scenario, path, profile) combination is run with all four laws through
//! [`delta_sim::run`], the very loop and law code the real-time services execute. The runs are
//! independent and go to a pool of `available_parallelism()` workers pulling from one shared
//! queue; each streams its samples to a buffered CSV file and keeps what the figures need in
//! memory. Then, in this order:
//!
//! * `DIR/results.json`: one object per run (schema in [`results::RunResult`]);
//! * a Table-2-style table per combination on stdout, the paper's values beside it;
//! * PNG figures per combination (rendered on the same pool) in `DIR/figures/`;
//! * `DIR/REPORT.md`: the tables, the figures and which of the paper's claims hold on this
//!   plant, worded from the measured numbers.
//!
//! A run that fails (a reference out of reach, a plant that cannot be assembled any more) is
//! reported in all of these, and makes the command exit with an error after writing them.

mod figures;
mod pool;
mod reference;
mod report;
mod results;
mod table;

use anyhow::{Context, Result, bail};
use clap::Args;
use delta_config::CellConfig;
use delta_control::{ControllerKind, GainProfile};
use delta_robot::PlantKnobs;
use delta_sim::{Metrics, SimSetup};
use delta_trajectory::Trajectory;
use figures::Series;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Longest horizon `--duration` accepts [s] (the configuration's trajectory limit).
pub const DURATION_MAX_S: f64 = delta_config::TRAJECTORY_DURATION_MAX_S;

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Output directory: results.json, REPORT.md, csv/ and figures/ (created if missing; files
    /// of the same name are overwritten).
    #[arg(long, value_name = "DIR", default_value = "runs/reproduce")]
    out: PathBuf,
    /// Reference path: a trajectory of the configuration (door, circle) or `all`.
    #[arg(long, value_name = "NAME", default_value = "door")]
    path: String,
    /// Plant scenario: a scenario of the configuration (paper, robust) or `all`.
    #[arg(long, value_name = "NAME", default_value = "all")]
    scenario: String,
    /// Gain profile: a profile of the configuration (table1, recommended) or `all`.
    #[arg(long, value_name = "NAME", default_value = "all")]
    profile: String,
    /// Simulated horizon of every run [s], 0 < S <= 60 (the paper's: 10).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 10.0,
        value_parser = parse_duration,
        allow_hyphen_values = true
    )]
    duration: f64,
}

fn parse_duration(text: &str) -> Result<f64, String> {
    let allowed = format!("allowed: a number of seconds S with 0 < S <= {DURATION_MAX_S}");
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a number ({allowed})"))?;
    if !(v.is_finite() && v > 0.0 && v <= DURATION_MAX_S) {
        return Err(format!("{v} s is out of range ({allowed})"));
    }
    Ok(v)
}

/// One (scenario, path, profile) combination: four runs, one per law.
#[derive(Debug, Clone)]
pub struct Combo {
    pub scenario: String,
    pub path: String,
    pub profile: String,
    pub knobs: PlantKnobs,
    pub trajectory: Trajectory,
    pub gains: GainProfile,
}

impl Combo {
    /// `scenario / path / profile`, for tables and headings.
    pub fn label(&self) -> String {
        format!("{} / {} / {}", self.scenario, self.path, self.profile)
    }

    /// `scenario_path_profile`, the stem of its file names.
    pub fn stem(&self) -> String {
        format!(
            "{}_{}_{}",
            file_safe(&self.scenario),
            file_safe(&self.path),
            file_safe(&self.profile)
        )
    }
}

/// Configuration names may hold any character; file names get only `A-Z a-z 0-9 _ -`.
fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// What the whole invocation shares: the configuration and the chosen horizon.
pub struct Session {
    pub config: CellConfig,
    pub config_path: PathBuf,
    pub duration_s: f64,
    pub out: PathBuf,
    pub combos: Vec<Combo>,
    pub workers: usize,
}

/// One closed-loop run.
#[derive(Debug, Clone, Copy)]
struct Job {
    combo: usize,
    controller: ControllerKind,
}

/// One finished (or failed) run.
pub struct Run {
    pub combo: usize,
    pub controller: ControllerKind,
    /// The metrics, or why the run stopped.
    pub outcome: Result<Metrics, String>,
    /// Simulated time actually covered [s] (the horizon unless the run failed).
    pub simulated_s: f64,
    /// Wall time of the run, CSV streaming included [s].
    pub wall_s: f64,
    /// The CSV file, relative to the output directory.
    pub csv: PathBuf,
    pub series: Series,
}

impl Run {
    pub fn metrics(&self) -> Option<&Metrics> {
        self.outcome.as_ref().ok()
    }
}

pub fn run(config_path: &Path, args: &ReproduceArgs) -> Result<ExitCode> {
    let total_start = Instant::now();
    let config = CellConfig::load(config_path)?;
    let period = config.cell.control_period_s;
    if args.duration < period {
        bail!(
            "--duration {}: shorter than one control period ({period} s, {}); allowed: {period} <= S <= {DURATION_MAX_S}",
            args.duration,
            config_path.display()
        );
    }
    let scenarios = select(
        "--scenario",
        &args.scenario,
        config.scenarios.keys(),
        &delta_config::REQUIRED_SCENARIOS,
        config_path,
    )?;
    let paths = select(
        "--path",
        &args.path,
        config.trajectories.keys(),
        &delta_config::REQUIRED_TRAJECTORIES,
        config_path,
    )?;
    let profiles = select(
        "--profile",
        &args.profile,
        config.profiles.keys(),
        &delta_config::REQUIRED_PROFILES,
        config_path,
    )?;
    let mut combos = Vec::new();
    for scenario in &scenarios {
        for path in &paths {
            for profile in &profiles {
                combos.push(Combo {
                    knobs: *config.scenario(scenario)?,
                    trajectory: *config.trajectory(path)?,
                    gains: *config.profile(profile)?,
                    scenario: scenario.clone(),
                    path: path.clone(),
                    profile: profile.clone(),
                });
            }
        }
    }
    let out = args.out.clone();
    for dir in [out.join("csv"), out.join("figures")] {
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("--out {}: cannot create {}", out.display(), dir.display()))?;
    }
    let ctx = Session {
        config,
        config_path: config_path.to_path_buf(),
        duration_s: args.duration,
        out,
        combos,
        workers: pool::workers(),
    };

    // --- Simulation ---------------------------------------------------------------------------
    let mut jobs: Vec<Job> = (0..ctx.combos.len())
        .flat_map(|combo| {
            ControllerKind::ALL
                .into_iter()
                .map(move |controller| Job { combo, controller })
        })
        .collect();
    // The fractional laws cost several times the others (their GL sums); starting them first
    // keeps the workers busy until the end.
    jobs.sort_by_key(|job| {
        !matches!(
            job.controller,
            ControllerKind::Fopid | ControllerKind::AbfNtsmc
        )
    });
    println!(
        "deltactl reproduce: {} runs ({} combination(s) x 4 laws) of {} s at Ts = {} s on {} worker(s), config {}",
        jobs.len(),
        ctx.combos.len(),
        ctx.duration_s,
        period,
        ctx.workers,
        ctx.config_path.display()
    );
    let sim_start = Instant::now();
    let done = AtomicUsize::new(0);
    let stdout = Mutex::new(());
    let mut runs = pool::parallel_map(&jobs, ctx.workers, |job| {
        let run = execute(&ctx, job);
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        let _guard = stdout.lock();
        print_progress(&ctx, &run, n, jobs.len());
        run
    });
    let sim_wall = sim_start.elapsed().as_secs_f64();
    runs.sort_by_key(|r| {
        (
            r.combo,
            ControllerKind::ALL.iter().position(|k| *k == r.controller),
        )
    });
    let cpu_s: f64 = runs.iter().map(|r| r.wall_s).sum();
    println!(
        "simulation: {} runs in {sim_wall:.2} s wall ({cpu_s:.2} s of run time summed over the workers)",
        runs.len()
    );

    // --- Results and tables -------------------------------------------------------------------
    let json_path = ctx.out.join("results.json");
    results::write_json(&json_path, &ctx, &runs)
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    for (i, combo) in ctx.combos.iter().enumerate() {
        let combo_runs: Vec<&Run> = runs.iter().filter(|r| r.combo == i).collect();
        println!();
        print!("{}", table::console(&ctx, combo, &combo_runs));
    }
    println!();

    // --- Figures ------------------------------------------------------------------------------
    let fig_start = Instant::now();
    let tasks = figures::tasks(&ctx);
    let rendered = pool::parallel_map(&tasks, ctx.workers, |task| {
        figures::render(&ctx, &runs, task)
    });
    let mut figure_files = Vec::new();
    for (task, result) in tasks.iter().zip(rendered) {
        let file = result.with_context(|| {
            format!(
                "cannot render {}",
                ctx.out.join(task.relative_path(&ctx)).display()
            )
        })?;
        figure_files.push((*task, file));
    }
    let fig_wall = fig_start.elapsed().as_secs_f64();
    println!(
        "figures: {} PNG files in {fig_wall:.2} s wall",
        figure_files.len()
    );

    // --- Report -------------------------------------------------------------------------------
    let report_path = ctx.out.join("REPORT.md");
    let timing = report::Timing {
        simulation_wall_s: sim_wall,
        simulation_summed_s: cpu_s,
        figures_wall_s: fig_wall,
        total_wall_s: total_start.elapsed().as_secs_f64(),
    };
    let text = report::markdown(&ctx, &runs, &figure_files, &timing);
    std::fs::write(&report_path, text)
        .with_context(|| format!("cannot write {}", report_path.display()))?;
    println!(
        "wrote {}, {} and {} CSV files; total {:.2} s wall",
        json_path.display(),
        report_path.display(),
        runs.len(),
        total_start.elapsed().as_secs_f64()
    );
    std::io::stdout().flush().ok();

    let failed: Vec<String> = runs
        .iter()
        .filter_map(|r| {
            r.outcome.as_ref().err().map(|e| {
                format!(
                    "{} {}: {e}",
                    ctx.combos[r.combo].label(),
                    r.controller.display_name()
                )
            })
        })
        .collect();
    if !failed.is_empty() {
        bail!(
            "{} of {} runs failed: {}",
            failed.len(),
            runs.len(),
            failed.join("; ")
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The names `value` selects among `available`: itself, or all of them for `all` (the required
/// ones first, in the documented order, then the others).
fn select<'a>(
    flag: &str,
    value: &str,
    available: impl Iterator<Item = &'a String>,
    required_order: &[&str],
    config_path: &Path,
) -> Result<Vec<String>> {
    let available: Vec<&String> = available.collect();
    let mut ordered: Vec<String> = required_order
        .iter()
        .filter(|r| available.iter().any(|a| a == *r))
        .map(|r| r.to_string())
        .collect();
    for name in &available {
        if !ordered.contains(name) {
            ordered.push((*name).clone());
        }
    }
    if value == "all" {
        return Ok(ordered);
    }
    if ordered.iter().any(|n| n == value) {
        return Ok(vec![value.to_string()]);
    }
    bail!(
        "{flag} {value:?}: not defined in {}; allowed: {}, all",
        config_path.display(),
        ordered.join(", ")
    )
}

fn print_progress(ctx: &Session, run: &Run, n: usize, total: usize) {
    let combo = &ctx.combos[run.combo];
    let rate = if run.wall_s > 0.0 {
        run.simulated_s / run.wall_s
    } else {
        f64::INFINITY
    };
    let status = match &run.outcome {
        Ok(_) => String::new(),
        Err(e) => format!("  FAILED: {e}"),
    };
    println!(
        "[{n:>2}/{total}] {:<34} {:<9} {:>6.2} s simulated in {:>6.3} s wall = {:>6.1} sim-s per wall-s{status}",
        combo.label(),
        run.controller.display_name(),
        run.simulated_s,
        run.wall_s,
        rate
    );
}

fn execute(ctx: &Session, job: &Job) -> Run {
    let combo = &ctx.combos[job.combo];
    let setup = SimSetup {
        geometry: ctx.config.robot.geometry,
        mass: ctx.config.robot.mass,
        knobs: combo.knobs,
        gains: combo.gains,
        controller: job.controller,
        trajectory: combo.trajectory,
        period_s: ctx.config.cell.control_period_s,
        torque_limit_nm: ctx.config.cell.torque_limit_nm,
        duration_s: ctx.duration_s,
    };
    let csv = PathBuf::from("csv").join(format!(
        "{}_{}.csv",
        combo.stem(),
        job.controller.cli_name()
    ));
    let kinematics = *setup.nominal_model().kinematics();
    let mut series = Series::with_capacity(setup.cycles() as usize);
    let start = Instant::now();
    let outcome = (|| -> Result<Metrics, String> {
        let file = ctx.out.join(&csv);
        let mut writer = results::CsvWriter::create(&file)
            .map_err(|e| format!("cannot create {}: {e}", file.display()))?;
        let result = delta_sim::run(&setup, |rec| {
            writer.row(rec);
            series.push(rec, &kinematics);
        });
        writer
            .finish()
            .map_err(|e| format!("cannot write {}: {e}", file.display()))?;
        result.map_err(|e| e.to_string())
    })();
    let wall_s = start.elapsed().as_secs_f64();
    let simulated_s = series
        .t
        .last()
        .map_or(0.0, |t| t + ctx.config.cell.control_period_s);
    Run {
        combo: job.combo,
        controller: job.controller,
        outcome,
        simulated_s,
        wall_s,
        csv,
        series,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duration_parser_names_the_range() {
        assert_eq!(parse_duration("2.5"), Ok(2.5));
        for bad in ["-1", "0", "nan", "inf", "61", "x"] {
            let e = parse_duration(bad).unwrap_err();
            assert!(e.contains("0 < S <= 60"), "{bad}: {e}");
        }
    }

    #[test]
    fn select_all_puts_the_required_names_first() {
        let names: Vec<String> = ["circle", "door", "zigzag"].map(String::from).into();
        let got = select(
            "--path",
            "all",
            names.iter(),
            &["door", "circle"],
            Path::new("c.toml"),
        )
        .unwrap();
        assert_eq!(got, ["door", "circle", "zigzag"]);
        let e = select(
            "--path",
            "foo",
            names.iter(),
            &["door", "circle"],
            Path::new("c.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("--path \"foo\"") && e.contains("door, circle, zigzag, all"));
    }

    #[test]
    fn file_names_are_safe() {
        assert_eq!(file_safe("my scen/ario"), "my_scen_ario");
    }
}
