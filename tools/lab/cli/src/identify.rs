//! `identify`: the lumped dynamics model of the robot from logged runs (`delta_identify`), or
//! with `--excite` the job to log for it.
//!
//! `identify LOG.mcap… [--out DIR] [--json]` reads the joint states of delta-logger's files (the
//! `io/state` channel: q, q̇ and the applied torque `tau_measured`), fits the model and writes
//! `DIR/model.toml` (a `[robot.model]` block the cell configuration takes, inline or through
//! `[robot] model_file`), `DIR/report.json`, `DIR/REPORT.md` and `DIR/torque.png` (measured against
//! predicted torque per joint).
//!
//! `identify --excite [--out FILE.toml]` writes the excitation job (`delta_identify::excite`).

use anyhow::{Context, Result, bail};
use clap::Args;
use delta_config::CellConfig;
use delta_identify::{
    ExciteOptions, Identification, Options, PARAMETER_NAMES, Segment, design, identify,
};
use delta_logger::decode::{Decoded, decode};
use delta_logger::json::Channel;
use delta_plot::figure::{JOINT_COLORS, Line, register_font};
use delta_robot::{DeltaKinematics, ModelParams};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct IdentifyArgs {
    /// MCAP files of delta-logger (one run, or several runs of the same robot).
    #[arg(value_name = "LOG.mcap", required_unless_present = "excite")]
    logs: Vec<PathBuf>,
    /// Write the excitation job instead (a pick-and-place job over the workspace, chosen for the
    /// regressor's condition number, within the cell's limits).
    #[arg(long, conflicts_with = "logs")]
    excite: bool,
    /// Identification: the directory of model.toml, report.json, REPORT.md and torque.png
    /// (default: identify-<first log's name>). `--excite`: the job file (default: excite.toml).
    #[arg(long, value_name = "PATH")]
    out: Option<PathBuf>,
    /// Print one JSON object (the report) instead of the table.
    #[arg(long)]
    json: bool,
    /// Cutoff of the zero-phase low-pass on q, q̇ and τ [Hz].
    #[arg(long, default_value_t = 25.0, value_name = "HZ")]
    cutoff_hz: f64,
    /// v_s of the Coulomb term F_c tanh(q̇/v_s) [rad/s].
    #[arg(long, default_value_t = 0.01, value_name = "RADPS")]
    coulomb_smoothing: f64,
    /// Largest condition number of the normalised regressor accepted.
    #[arg(long, default_value_t = delta_identify::MAX_CONDITION_NUMBER)]
    max_condition: f64,
    /// `--excite`: shortest duration of the job [s] (its round trips repeat up to it).
    #[arg(long, default_value_t = 20.0, value_name = "S")]
    duration: f64,
    /// `--excite`: seed of the candidate station sets.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// `--excite`: candidate station sets planned and scored.
    #[arg(long, default_value_t = 12)]
    candidates: usize,
}

pub fn run(config_path: &Path, args: &IdentifyArgs) -> Result<ExitCode> {
    let cell = CellConfig::load(config_path)?;
    if args.excite {
        return excite(&cell, args);
    }
    let segments = read_logs(&args.logs)?;
    let mut options = Options::new(cell.cell.control_period_s, cell.cell.torque_limit_nm);
    options.cutoff_hz = args.cutoff_hz;
    options.coulomb_smoothing_radps = args.coulomb_smoothing;
    options.max_condition_number = args.max_condition;
    let kinematics = DeltaKinematics::new(cell.robot.geometry);
    let id = identify(&kinematics, &segments, &options).with_context(|| {
        format!(
            "identifying from {}",
            args.logs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.logs[0]
            .file_stem()
            .map_or_else(|| "log".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from(format!("identify-{stem}"))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let model_file = out.join("model.toml");
    std::fs::write(&model_file, model_toml(&id, &args.logs))
        .with_context(|| format!("writing {}", model_file.display()))?;
    let report = report_json(&id, &model_file);
    let report_file = out.join("report.json");
    std::fs::write(&report_file, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", report_file.display()))?;
    let figure = out.join("torque.png");
    draw(&figure, &id).with_context(|| format!("drawing {}", figure.display()))?;
    let markdown = out.join("REPORT.md");
    std::fs::write(&markdown, report_markdown(&id, &args.logs))
        .with_context(|| format!("writing {}", markdown.display()))?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", table(&id));
        println!(
            "wrote {}, {}, {} and {}",
            model_file.display(),
            report_file.display(),
            markdown.display(),
            figure.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn excite(cell: &CellConfig, args: &IdentifyArgs) -> Result<ExitCode> {
    let options = ExciteOptions {
        duration_s: args.duration,
        seed: args.seed,
        candidates: args.candidates,
        coulomb_smoothing_radps: args.coulomb_smoothing,
        ..ExciteOptions::default()
    };
    let excitation = design(cell, &options)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("excite.toml"));
    std::fs::write(&out, &excitation.toml).with_context(|| format!("writing {}", out.display()))?;
    let round = excitation.plan.cycle_time_s();
    let total = excitation.plan.end_s().unwrap_or(round);
    if args.json {
        println!(
            "{}",
            json!({
                "job_file": out,
                "condition_number": excitation.condition_number,
                "round_trip_s": round,
                "duration_s": total,
                "cycles": excitation.job.cycles,
            })
        );
    } else {
        println!(
            "{}: {} round trips of {round:.3} s ({total:.1} s), regressor condition number {:.1} \
             along the reference\nrun it with a log, then identify: deltactl run --job {} \
             --duration {:.0} ...; deltactl identify RUN/*.mcap --out DIR",
            out.display(),
            excitation.job.cycles,
            excitation.condition_number,
            out.display(),
            total.ceil()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// q, q̇ and the applied torque of one cycle.
type JointSample = ([f64; 3], [f64; 3], [f64; 3]);

/// The joint states of `files`, one segment per run of consecutive cycles (a gap, a restarted
/// I/O process or another file starts a new one).
fn read_logs(files: &[PathBuf]) -> Result<Vec<Segment>> {
    let mut segments = Vec::new();
    for file in files {
        // (epoch, cycle) → (q, q̇, τ); ordered, so that the runs of consecutive cycles follow.
        let mut states: BTreeMap<(u64, u64), JointSample> = BTreeMap::new();
        let reader = delta_logger::read::read_messages(file)?;
        for message in reader {
            let Ok(message) = message else {
                // A file a killed logger left: read up to its last complete chunk.
                break;
            };
            let ch = &message.channel;
            if Channel::of_topic(&ch.topic).map(|(_, c)| c) != Some(Channel::IoState)
                || ch.message_encoding != "json"
            {
                continue;
            }
            let sample = decode(Channel::IoState, &message.data).with_context(|| {
                format!(
                    "{}: {} message {}",
                    file.display(),
                    ch.topic,
                    message.sequence
                )
            })?;
            if let Decoded::JointState(s) = sample {
                states.insert(
                    (s.header.epoch, s.header.cycle),
                    (s.q, s.qdot, s.tau_measured),
                );
            }
        }
        if states.is_empty() {
            bail!(
                "{}: no joint states: identification needs the channel {} (q, qdot and \
                 tau_measured of each cycle); was the logger running, with io/state logged?",
                file.display(),
                Channel::IoState.entry().leaf
            );
        }
        let mut current = Segment::default();
        let mut last: Option<(u64, u64)> = None;
        for (&(epoch, cycle), &(q, qdot, tau)) in &states {
            if last.is_some_and(|(e, c)| e != epoch || c + 1 != cycle) && !current.is_empty() {
                segments.push(std::mem::take(&mut current));
            }
            current.push(q, qdot, tau);
            last = Some((epoch, cycle));
        }
        segments.push(current);
    }
    Ok(segments)
}

fn estimate(id: &Identification, i: usize) -> Value {
    json!({"value": id.estimates[i].value, "std": id.estimates[i].std})
}

fn per_joint(id: &Identification, first: usize) -> Value {
    Value::Array((first..first + 3).map(|i| estimate(id, i)).collect())
}

/// The report: `parameters` (each `{value, std}`), `condition_number`, `residual_rms_nm`,
/// `model_file`, and what the fit says besides.
fn report_json(id: &Identification, model_file: &Path) -> Value {
    use delta_identify::regressor::{
        ARM_INERTIA, ARM_STATIC_MOMENT, COULOMB, OFFSET, PLATFORM_MASS, VISCOUS,
    };
    json!({
        "parameters": {
            "platform_mass_kg": estimate(id, PLATFORM_MASS),
            "arm_inertia_kgm2": estimate(id, ARM_INERTIA),
            "arm_static_moment_kgm": estimate(id, ARM_STATIC_MOMENT),
            "coulomb_friction_nm": per_joint(id, COULOMB),
            "viscous_friction_nms_per_rad": per_joint(id, VISCOUS),
            "torque_offset_nm": per_joint(id, OFFSET),
        },
        "coulomb_smoothing_radps": id.model.coulomb_smoothing_radps,
        "condition_number": id.condition_number,
        "singular_values": id.singular_values,
        "unidentifiable": id.unidentifiable,
        "at_bound": id.at_bound,
        "not_separable": delta_identify::NOT_SEPARABLE,
        "residual_rms_nm": id.residual_rms_nm,
        "samples_used": id.samples_used,
        "samples_trimmed": id.samples_trimmed,
        "samples_saturated": id.samples_saturated,
        "model_file": model_file,
    })
}

/// `model.toml`: the `[robot.model]` block, commented with where it came from.
fn model_toml(id: &Identification, logs: &[PathBuf]) -> String {
    #[derive(serde::Serialize)]
    struct Robot<'a> {
        model: &'a ModelParams,
    }
    #[derive(serde::Serialize)]
    struct File<'a> {
        robot: Robot<'a>,
    }
    let body = toml::to_string(&File {
        robot: Robot { model: &id.model },
    })
    .unwrap_or_default();
    let logs: Vec<String> = logs.iter().map(|p| p.display().to_string()).collect();
    format!(
        "# The robot's lumped dynamics model identified by `deltactl identify` from {}.\n\
         # Regressor condition number {:.1}; residual torque RMS {:.3} / {:.3} / {:.3} N·m.\n\
         # Use it in the cell configuration: `model_file = \"<this file>\"` under [robot], or\n\
         # this [robot.model] table pasted into the file.\n\n{body}",
        logs.join(", "),
        id.condition_number,
        id.residual_rms_nm[0],
        id.residual_rms_nm[1],
        id.residual_rms_nm[2],
    )
}

fn table(id: &Identification) -> String {
    let mut out = String::new();
    for (i, name) in PARAMETER_NAMES.iter().enumerate() {
        let e = id.estimates[i];
        out.push_str(&format!("{name:<34} {:>12.5} ± {:.5}\n", e.value, e.std));
    }
    out.push_str(&format!(
        "condition number {:.1}; residual RMS [N·m] {:.3} {:.3} {:.3}; {} samples used, {} near \
         the torque limit or braked, {} at the ends\n",
        id.condition_number,
        id.residual_rms_nm[0],
        id.residual_rms_nm[1],
        id.residual_rms_nm[2],
        id.samples_used,
        id.samples_saturated,
        id.samples_trimmed
    ));
    for c in &id.unidentifiable {
        out.push_str(&format!("not determined by the log: {c}\n"));
    }
    for p in &id.at_bound {
        out.push_str(&format!(
            "at its bound (the unconstrained fit was not physical): {p}\n"
        ));
    }
    out
}

fn report_markdown(id: &Identification, logs: &[PathBuf]) -> String {
    let mut out = String::from("# Identified model\n\n");
    out.push_str(&format!(
        "From {}. `model.toml` is the model, `report.json` these figures, `torque.png` the \
         measured (filtered) against the predicted torque.\n\n| parameter | value | std |\n|---|---|---|\n",
        logs.iter()
            .map(|p| format!("`{}`", p.display()))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    for (i, name) in PARAMETER_NAMES.iter().enumerate() {
        let e = id.estimates[i];
        out.push_str(&format!("| `{name}` | {:.5} | {:.5} |\n", e.value, e.std));
    }
    out.push_str(&format!(
        "\nCondition number of the column-normalised regressor: {:.1}. Residual torque RMS per \
         joint: {:.3}, {:.3}, {:.3} N·m.\n\n{}\n",
        id.condition_number,
        id.residual_rms_nm[0],
        id.residual_rms_nm[1],
        id.residual_rms_nm[2],
        delta_identify::NOT_SEPARABLE
    ));
    out
}

/// torque.png: per joint, the filtered measured torque and the model's.
fn draw(file: &Path, id: &Identification) -> Result<()> {
    register_font()?;
    let root = delta_plot::root(file, "deltactl identify", "Measured and predicted torque")?;
    let areas = root.split_evenly((3, 1));
    let t = &id.trace.t_s;
    for (j, area) in areas.iter().enumerate() {
        let measured = t
            .iter()
            .zip(&id.trace.measured)
            .map(|(t, m)| (*t, m[j]))
            .collect();
        let predicted = t
            .iter()
            .zip(&id.trace.predicted)
            .map(|(t, p)| (*t, p[j]))
            .collect();
        delta_plot::panel(
            area,
            &format!(
                "joint {}: residual RMS {:.3} N m",
                j + 1,
                id.residual_rms_nm[j]
            ),
            "time of the samples used [s]",
            "torque [N m]",
            &[
                Line::new(JOINT_COLORS[j], 1, measured).labelled("measured (filtered)"),
                Line::new(plotters::style::RGBColor(40, 40, 40), 1, predicted)
                    .labelled("identified model"),
            ],
        )?;
    }
    root.present()?;
    Ok(())
}
