//! `deltactl plan`: checks and times a pick-and-place job without a cell; for a conveyor job, runs
//! the line against the simulated belt and camera with an ideal robot (its capacity).

use crate::EXIT_INVALID_INPUT;
use anyhow::{Context, Result, bail};
use clap::Args;
use delta_job::line::LineReport;
use delta_job::{ConveyorJob, Job, JobError, PlanOptions, PlanReport};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The job file (config/jobs/*.toml).
    #[arg(long, value_name = "FILE")]
    job: PathBuf,
    /// One JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Time without the TCP jerk limit (the jerk-free time-optimal plan, for comparison).
    #[arg(long)]
    no_jerk_limit: bool,
    /// Plan with this payload instead of the file's `payload_kg` [kg] (same rules).
    #[arg(long, value_name = "KG")]
    payload_kg: Option<f64>,
    /// Conveyor job: seed of the simulated belt's variation and the camera's products.
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// Conveyor job: simulated time [s], 1..86400.
    #[arg(long, value_name = "S", default_value_t = 120.0)]
    duration: f64,
    /// Conveyor job: the camera sees this many items a minute instead of `[cameras.sim]`'s
    /// `items_per_min` (same range).
    #[arg(long, value_name = "RATE")]
    items_per_min: Option<f64>,
}

pub fn run(config_path: &Path, args: &PlanArgs) -> Result<ExitCode> {
    // The errors already name the file, key, value and allowed range.
    let cell = delta_config::CellConfig::load(config_path)?;
    let text = std::fs::read_to_string(&args.job)
        .with_context(|| format!("cannot read the job file {}", args.job.display()))?;
    if delta_job::is_conveyor_job(&text) {
        return line(cell, config_path, args, &text);
    }
    for (flag, given) in [("--items-per-min", args.items_per_min.is_some())] {
        if given {
            bail!(
                "{flag}: only for a conveyor job ({} is a station job)",
                args.job.display()
            );
        }
    }
    let torque_limit = |job: Option<&Job>| {
        job.map_or(cell.runtime.planner.limits.torque_fraction, |j| {
            j.limits.torque_fraction
        }) * cell.cell.torque_limit_nm
    };
    let loaded = Job::load(&args.job, &cell).and_then(|job| match args.payload_kg {
        Some(kg) => job.with_payload(kg),
        None => Ok(job),
    });
    let job = match loaded {
        Ok(job) => job,
        Err(e) => return refused(args, &e, torque_limit(None)),
    };
    let options = PlanOptions {
        jerk_limit: !args.no_jerk_limit,
    };
    match job.plan_with(&cell, cell.cell.control_period_s, options) {
        Ok(plan) => {
            let report = plan.report();
            if args.json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print_table(&job, &report, plan.peak_tcp_jerk_mps3(), options);
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => refused(args, &e, torque_limit(Some(&job))),
    }
}

/// An infeasible or unreachable job: its violations in words (and the JSON), exit 2. Any other
/// error (not a job file, a value out of range) is an ordinary failure.
fn refused(args: &PlanArgs, error: &JobError, torque_limit_nm: f64) -> Result<ExitCode> {
    let Some(violations) = error.violations() else {
        // The error already names the file, key, value and allowed range.
        return Err(anyhow::anyhow!("{error}"));
    };
    eprintln!(
        "deltactl plan: {}: the job cannot be done ({} violation{}):",
        args.job.display(),
        violations.len(),
        if violations.len() == 1 { "" } else { "s" }
    );
    if let JobError::Unreachable { .. } = error {
        eprintln!("  {error}");
    } else {
        for v in &violations {
            eprintln!("  {v}");
        }
    }
    if args.json {
        let report = PlanReport::refused(violations, torque_limit_nm);
        println!("{}", serde_json::to_string(&report)?);
    }
    Ok(ExitCode::from(EXIT_INVALID_INPUT))
}

fn print_table(job: &Job, r: &PlanReport, peak_jerk: f64, options: PlanOptions) {
    let num = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    let jerk = if options.jerk_limit {
        format!("jerk <= {} m/s³", job.limits.tcp_jerk_mps3)
    } else {
        "no jerk limit".into()
    };
    println!(
        "job {:?}: {} stations, payload {} kg, {jerk}",
        job.name,
        job.stations().len(),
        job.payload_kg
    );
    println!("{:<34}{:>12}", "feasible", r.feasible);
    println!("{:<34}{:>12}   s", "cycle time", num(r.cycle_time_s));
    println!("{:<34}{:>12}", "cycles per minute", num(r.cycles_per_min));
    println!(
        "{:<34}{:>12}   s",
        "trapezoidal baseline",
        num(r.baseline_cycle_time_s)
    );
    println!(
        "{:<34}{:>12}   s",
        "bound (no jerk limit)",
        num(r.bound_cycle_time_s)
    );
    if let Some(t) = r.peak_torque_nm {
        println!(
            "{:<34}{:>12.3} {:>8.3} {:>8.3}   N·m (allowed {:.3})",
            "peak |torque| per joint", t[0], t[1], t[2], r.torque_limit_nm
        );
    }
    println!(
        "{:<34}{:>12}   m/s (allowed {})",
        "peak TCP speed",
        num(r.peak_tcp_speed_mps),
        job.limits.tcp_speed_mps
    );
    println!(
        "{:<34}{:>12}   m/s² (allowed {})",
        "peak TCP acceleration",
        num(r.peak_tcp_accel_mps2),
        job.limits.tcp_accel_mps2
    );
    println!(
        "{:<34}{:>12.1}   m/s³ (control-period differences)",
        "peak TCP jerk", peak_jerk
    );
    println!("{:<34}{:>12}", "min mu_II", num(r.min_mu_ii));
    println!("{:<34}{:>12}", "max cond(J)", num(r.max_cond_j));
}

/// A conveyor job: the line's capacity against the simulated belt and camera.
fn line(
    mut cell: delta_config::CellConfig,
    config_path: &Path,
    args: &PlanArgs,
    text: &str,
) -> Result<ExitCode> {
    if args.no_jerk_limit {
        bail!(
            "--no-jerk-limit: only for a station job ({} is a conveyor job)",
            args.job.display()
        );
    }
    if !(args.duration.is_finite() && (1.0..=86_400.0).contains(&args.duration)) {
        bail!(
            "--duration {}: allowed 1 <= duration <= 86400 s",
            args.duration
        );
    }
    let mut job = ConveyorJob::from_toml(text, &args.job, &cell)?;
    if let Some(kg) = args.payload_kg {
        if !(kg.is_finite() && (0.0..=delta_job::PAYLOAD_MAX_KG).contains(&kg)) {
            bail!(
                "--payload-kg {kg}: allowed 0 <= payload_kg <= {}",
                delta_job::PAYLOAD_MAX_KG
            );
        }
        job.payload_kg = kg;
    }
    if let Some(rate) = args.items_per_min {
        let camera = cell
            .cameras
            .iter_mut()
            .find(|c| c.conveyor == job.conveyor_name && c.sim.is_some())
            .with_context(|| {
                format!(
                    "--items-per-min: no [[cameras]] with [cameras.sim] over conveyor \"{}\"",
                    job.conveyor_name
                )
            })?;
        if let Some(sim) = camera.sim.as_mut() {
            sim.items_per_min = rate;
        }
        cell.validate(config_path)
            .map_err(|e| anyhow::anyhow!("--items-per-min {rate}: {e}"))?;
    }
    let report = delta_job::line::simulate(
        &job,
        &cell,
        args.seed,
        args.duration,
        cell.cell.control_period_s,
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_line(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_line(r: &LineReport) {
    let a = &r.account;
    println!(
        "conveyor job {:?}: {} s simulated, seed {}, ideal robot",
        r.job, r.duration_s, r.seed
    );
    println!("{:<34}{:>12}", "items landed on the belt", r.items_landed);
    println!("{:<34}{:>12}", "items seen", a.items_seen);
    println!("{:<34}{:>12}", "detections refused", a.items_refused);
    println!("{:<34}{:>12}", "duplicate detections", r.duplicates);
    println!("{:<34}{:>12}", "items picked", a.items_picked);
    println!("{:<34}{:>12}", "items passed", a.items_passed);
    println!("{:<34}{:>12}", "items pending at the end", a.items_pending);
    println!("{:<34}{:>12.1}", "picks per minute", r.picks_per_min);
    println!(
        "{:<34}{:>11.1}%",
        "picked of those settled",
        100.0 * r.picked_share
    );
    println!(
        "{:<34}{:>12}",
        "picks slowed for the torque", r.slowed_picks
    );
}
