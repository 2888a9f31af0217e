//! `delta-rt-bench`: the real-time latency benchmark of a delta-rt cell, measured against the
//! machine's own floor in the same run. One subcommand per measurement:
//!
//! - `before-after`:
//!   1. Machine floor: cyclictest-like threads on the controller's core (and the I/O core),
//!      SCHED_FIFO, at the cell's rate, before (and after) the cell runs, in the doctor's
//!      wake-up latency loop.
//!   2. Raw iceoryx2 ping-pong between two pinned, busy-polling processes (this binary
//!      re-executed with its hidden `role` subcommand).
//!   3. The cell: `deltactl run --clock realtime ... --json` once per wake mode, and the
//!      summaries its processes write.
//!   4. A report: text on stdout, JSON (`--json-out`), Markdown (`--md-out`).
//! - `interleave`: rounds of alternating windows with and without the cell, probes in all of
//!   them, so that the machine's drift cancels (`interleave.rs`).
//! - `kill-campaign`: each process of a realtime cell SIGKILLed at random moments, and what the
//!   plant needs checked after each (`kill.rs`).
//! - `summarize`: the JSON of several runs as the spread table for BENCHMARKS.md.
//!
//! This is a measurement, never a test: nothing here asserts a latency.

mod cell;
mod floor;
mod interleave;
mod kill;
mod machine;
mod pingpong;
mod report;
mod sandbox;
mod stats;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use delta_config::WakeMode;
use delta_service::WARM_UP_CYCLES;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use floor::FloorThread;
use report::{Params, Report};

#[derive(Parser, Debug)]
#[command(
    name = "delta-rt-bench",
    version,
    about = "Real-time latency of a delta-rt cell against the machine's own floor (cyclictest-like \
             thread, raw iceoryx2 ping-pong), in one run"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The machine floor before (and after) the cells, the raw iceoryx2 ping-pong, and the cell
    /// once per wake mode (optionally again with observers attaching throughout).
    BeforeAfter(BeforeAfterArgs),
    /// Rounds of alternating windows (floor, then each wake mode; the order reversed every other
    /// round), with probe threads in every window, so that the machine's drift cancels out of
    /// the wake-up ratio.
    Interleave(InterleaveArgs),
    /// N rounds per process (planner, controller, I/O, logger, monitor) of a realtime cell in
    /// which that process is SIGKILLed at a random moment, each checked for the safe state,
    /// finite torque, logs the standard reader opens, the run's report and a clean restart (a
    /// table on stdout, `--md-out`, `--json-out`).
    KillCampaign(KillCampaignArgs),
    /// Measure nothing: read the JSON reports of earlier `before-after` or `interleave` runs and
    /// print their spread (Markdown) and each run's section.
    Summarize(SummarizeArgs),
    /// One side of the ping-pong (this binary re-executed by itself).
    #[command(hide = true)]
    Role(RoleArgs),
}

/// Where a measurement reads its configuration and writes its results.
#[derive(clap::Args, Debug)]
struct Files {
    /// Cell configuration (default: config/delta-rt.toml of the checkout, or $DELTA_RT_CONFIG).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Directory for the cell runs' logs and summaries (default: a new directory under runs/).
    #[arg(long, value_name = "DIR")]
    out_dir: Option<PathBuf>,
    /// Write the whole report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json_out: Option<PathBuf>,
    /// Write the report as a Markdown section to FILE.
    #[arg(long, value_name = "FILE")]
    md_out: Option<PathBuf>,
}

impl Files {
    fn config(&self) -> PathBuf {
        self.config
            .clone()
            .unwrap_or_else(delta_config::CellConfig::default_path)
    }

    /// `--out-dir`, or `runs/<what>-<started_unix_s>`.
    fn out_dir(&self, what: &str, started_unix_s: u64) -> PathBuf {
        self.out_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(format!("{what}-{started_unix_s}")))
    }
}

/// The cells the latency measurements run.
#[derive(clap::Args, Debug)]
struct CellArgs {
    /// Cycle rate of the floor threads and of the cell [Hz].
    #[arg(long, default_value_t = 2000.0, value_name = "HZ")]
    rate: f64,
    /// Control law of the cell.
    #[arg(long, default_value = "abf-ntsmc")]
    controller: String,
    /// Wake modes of the controller to run the cell with, in order.
    #[arg(long, value_delimiter = ',', default_value = "event,spin")]
    wake: Vec<WakeMode>,
}

/// The raw iceoryx2 ping-pong of the latency measurements.
#[derive(clap::Args, Debug)]
struct PingPongArgs {
    /// Ping-pong round trips measured after the warm-up.
    #[arg(long, default_value_t = 200_000, value_name = "N")]
    round_trips: u64,
    /// Ping-pong round trips before measuring (connect, caches, branch predictors).
    #[arg(long, default_value_t = 10_000, value_name = "N")]
    warm_up: u64,
    /// The ping-pong is killed after this long [s].
    #[arg(long, default_value_t = 60.0, value_name = "S")]
    pingpong_timeout: f64,
    /// Skip the ping-pong.
    #[arg(long)]
    no_pingpong: bool,
}

#[derive(clap::Args, Debug)]
struct BeforeAfterArgs {
    #[command(flatten)]
    files: Files,
    #[command(flatten)]
    cell: CellArgs,
    #[command(flatten)]
    pingpong: PingPongArgs,
    /// Length of each floor phase and of each cell run [s].
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    duration: f64,
    /// Measure the floor only before the cells (default: before and after, merged).
    #[arg(long)]
    no_floor_after: bool,
    /// Run every cell a second time with observers (`deltactl status --watch`, `delta-logger`)
    /// attaching, detaching and being killed throughout, and compare.
    #[arg(long)]
    attach: bool,
}

#[derive(clap::Args, Debug)]
struct InterleaveArgs {
    #[command(flatten)]
    files: Files,
    #[command(flatten)]
    cell: CellArgs,
    #[command(flatten)]
    pingpong: PingPongArgs,
    /// Rounds of windows: an even number of at least 2 (the order reverses every round, so a
    /// linear drift cancels over pairs of rounds).
    #[arg(long, default_value_t = 10, value_name = "N")]
    rounds: usize,
    /// Length of each window [s].
    #[arg(long, default_value_t = 4.0, value_name = "S")]
    window: f64,
    /// SCHED_FIFO priority of the probe threads (above every thread of the cell).
    #[arg(long, default_value_t = 90, value_name = "PRIO")]
    probe_priority: i32,
    /// Probe period [µs] (default: the cell's period + 7 µs, so the probe's phase sweeps the
    /// cell's cycle instead of sitting at one point of it).
    #[arg(long, value_name = "US")]
    probe_period_us: Option<f64>,
}

#[derive(clap::Args, Debug)]
struct KillCampaignArgs {
    #[command(flatten)]
    files: Files,
    /// Rounds per process.
    #[arg(long, value_name = "N")]
    rounds: usize,
    /// Length of each cell run [s].
    #[arg(long, default_value_t = 3.0, value_name = "S")]
    duration: f64,
    /// Seed of the kill moments.
    #[arg(long, default_value_t = 1, value_name = "SEED")]
    seed: u64,
}

#[derive(clap::Args, Debug)]
struct SummarizeArgs {
    /// JSON reports (`--json-out`) of earlier runs: all of `before-after`, or all of
    /// `interleave`.
    #[arg(required = true, num_args = 1.., value_name = "FILE")]
    reports: Vec<PathBuf>,
    /// Write the Markdown to FILE as well.
    #[arg(long, value_name = "FILE")]
    md_out: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct RoleArgs {
    #[arg(value_enum)]
    role: pingpong::Role,
    #[arg(long, default_value_t = 0)]
    core: usize,
    #[arg(long, default_value_t = 80)]
    priority: i32,
    #[arg(long)]
    root: PathBuf,
    #[arg(long)]
    prefix: String,
    #[arg(long, default_value_t = 50.0)]
    budget_s: f64,
    #[arg(long)]
    result: PathBuf,
    #[arg(long)]
    round_trips: u64,
    #[arg(long)]
    warm_up: u64,
}

fn main() -> ExitCode {
    delta_service::init_tracing();
    let result = match Cli::parse().command {
        Command::BeforeAfter(a) => before_after(&a),
        Command::Interleave(a) => interleaved(&a),
        Command::KillCampaign(a) => kill_campaign(&a),
        Command::Summarize(a) => summarize(&a),
        Command::Role(a) => run_role(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("delta-rt-bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn unix_now_s() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

fn kill_campaign(a: &KillCampaignArgs) -> Result<()> {
    if a.rounds == 0 {
        bail!("--rounds 0: allowed at least 1");
    }
    let spec = kill::CampaignSpec {
        rounds_per_process: a.rounds,
        duration_s: a.duration,
        seed: a.seed,
        config: a.files.config(),
        out_dir: a.files.out_dir("kill-campaign", unix_now_s()),
    };
    let rounds = kill::run(&spec)?;
    let md = kill::markdown(&rounds, &spec);
    print!("{md}");
    if let Some(p) = &a.files.md_out {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &a.files.json_out {
        std::fs::write(p, serde_json::to_string_pretty(&rounds)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

fn run_role(a: &RoleArgs) -> Result<()> {
    let spec = pingpong::RoleSpec {
        role: a.role,
        core: a.core,
        fifo_priority: a.priority,
        root: a.root.clone(),
        prefix: a.prefix.clone(),
        round_trips: a.round_trips,
        warm_up: a.warm_up,
        budget: Duration::from_secs_f64(a.budget_s),
        result: a.result.clone(),
    };
    pingpong::run_role(&spec)
}

fn summarize(a: &SummarizeArgs) -> Result<()> {
    let texts: Vec<(PathBuf, serde_json::Value)> = a
        .reports
        .iter()
        .map(|p| {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let v =
                serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
            Ok((p.clone(), v))
        })
        .collect::<Result<_>>()?;
    let interleaved = texts
        .iter()
        .filter(|(_, v)| v.get("windows").is_some())
        .count();
    if interleaved > 0 && interleaved < texts.len() {
        bail!(
            "summarize: give either interleaved reports (interleave) or plain ones (before-after), \
             not both"
        );
    }
    let md = if interleaved > 0 {
        spread_and_sections(
            texts,
            interleave::markdown_spread,
            |r: &interleave::InterleavedReport, i| {
                r.markdown(&format!("Interleaved run {i} in detail"))
            },
        )?
    } else {
        spread_and_sections(texts, report::markdown_spread, |r: &Report, i| {
            r.markdown(&format!("Run {i} in detail"))
        })?
    };
    print!("{md}");
    if let Some(p) = &a.md_out {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// The reports `texts` read as `R`: their spread table, then each run's section (numbered from 1).
fn spread_and_sections<R: serde::de::DeserializeOwned>(
    texts: Vec<(PathBuf, serde_json::Value)>,
    spread: fn(&[R]) -> String,
    section: impl Fn(&R, usize) -> String,
) -> Result<String> {
    let runs: Vec<R> = texts
        .into_iter()
        .map(|(p, v)| serde_json::from_value(v).with_context(|| format!("parsing {}", p.display())))
        .collect::<Result<_>>()?;
    let mut md = spread(&runs);
    for (i, r) in runs.iter().enumerate() {
        md.push('\n');
        md.push_str(&section(r, i + 1));
    }
    Ok(md)
}

/// Validates the numbers both latency measurements share before anything runs.
fn check_cell_and_pingpong(cell: &CellArgs, pingpong: &PingPongArgs) -> Result<()> {
    if !(cell.rate.is_finite() && (100.0..=100_000.0).contains(&cell.rate)) {
        bail!("--rate {}: allowed 100 <= rate <= 100000 Hz", cell.rate);
    }
    if pingpong.round_trips == 0 {
        bail!("--round-trips 0: allowed at least 1");
    }
    if !(pingpong.pingpong_timeout.is_finite() && pingpong.pingpong_timeout >= 2.0) {
        bail!(
            "--pingpong-timeout {}: allowed at least 2 s",
            pingpong.pingpong_timeout
        );
    }
    Ok(())
}

fn check_before_after(a: &BeforeAfterArgs) -> Result<()> {
    check_cell_and_pingpong(&a.cell, &a.pingpong)?;
    if !(a.duration.is_finite() && a.duration > 0.0 && a.duration <= 3600.0) {
        bail!("--duration {}: allowed 0 < duration <= 3600 s", a.duration);
    }
    Ok(())
}

fn check_interleave(a: &InterleaveArgs) -> Result<()> {
    check_cell_and_pingpong(&a.cell, &a.pingpong)?;
    if a.rounds < 2 || a.rounds % 2 == 1 || a.rounds > 1000 {
        bail!(
            "--rounds {}: allowed an even number from 2 to 1000 (the order reverses every \
             round, so a linear drift cancels over pairs of rounds)",
            a.rounds
        );
    }
    let warm_up_s = WARM_UP_CYCLES as f64 / a.cell.rate;
    if !(a.window.is_finite() && a.window >= warm_up_s + 1.0 && a.window <= 600.0) {
        bail!(
            "--window {}: allowed {:.2} (the warm-up of {WARM_UP_CYCLES} cycles + 1 s) to 600 s",
            a.window,
            warm_up_s + 1.0
        );
    }
    if !(1..=99).contains(&a.probe_priority) {
        bail!("--probe-priority {}: allowed 1 to 99", a.probe_priority);
    }
    if let Some(p) = a.probe_period_us
        && !(p.is_finite() && (10.0..=100_000.0).contains(&p))
    {
        bail!("--probe-period-us {p}: allowed 10 to 100000 µs");
    }
    if a.cell.wake.is_empty() {
        bail!("interleave needs at least one --wake mode");
    }
    Ok(())
}

/// What both latency measurements set up first.
struct Setup {
    started: Instant,
    started_unix_s: u64,
    config_path: PathBuf,
    config: delta_config::CellConfig,
    out_dir: PathBuf,
    exe: PathBuf,
    machine: machine::Machine,
}

impl Setup {
    /// After the arguments were checked.
    fn new(files: &Files) -> Result<Setup> {
        let started = Instant::now();
        let started_unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)?
            .as_secs();
        let config_path = files.config();
        let config = delta_config::CellConfig::load(&config_path)?;
        if delta_rt_support::warn_if_debug_build("delta-rt-bench") {
            eprintln!("delta-rt-bench: DEBUG BUILD: the figures mean nothing; use --release");
        }
        let out_dir = files.out_dir("rt-bench", started_unix_s);
        std::fs::create_dir_all(&out_dir)
            .with_context(|| format!("creating {}", out_dir.display()))?;
        let exe = std::env::current_exe().context("locating this executable")?;
        eprintln!("delta-rt-bench: probing the machine (1 s of load sampling)");
        let machine = machine::Machine::probe();
        eprintln!("delta-rt-bench: {}", machine.one_line());
        Ok(Setup {
            started,
            started_unix_s,
            config_path,
            config,
            out_dir,
            exe,
            machine,
        })
    }

    /// The raw iceoryx2 ping-pong (unless `--no-pingpong`), ping on the I/O core and pong on
    /// the controller's, at their priorities; its load goes into `load`.
    fn pingpong(
        &self,
        a: &PingPongArgs,
        load: &mut Vec<machine::PhaseLoad>,
    ) -> (Option<pingpong::PingPong>, Option<String>) {
        if a.no_pingpong {
            return (None, None);
        }
        eprintln!(
            "delta-rt-bench: raw iceoryx2 ping-pong, {} round trips after {} warm-up",
            a.round_trips, a.warm_up
        );
        let (ctrl, io) = (
            self.config.runtime.controller.placement,
            self.config.runtime.io.placement,
        );
        let placement = pingpong::Placement {
            ping_core: io.core,
            ping_priority: io.fifo_priority,
            pong_core: ctrl.core,
            pong_priority: ctrl.fifo_priority,
        };
        let meter = machine::CpuMeter::start("ping-pong");
        let r = pingpong::run(
            &self.exe,
            &placement,
            a.round_trips,
            a.warm_up,
            Duration::from_secs_f64(a.pingpong_timeout),
            &self.out_dir,
            "p",
        );
        load.push(meter.stop(self.machine.nproc));
        match r {
            Ok(p) => (Some(p), None),
            Err(e) => {
                eprintln!("delta-rt-bench: ping-pong failed: {e:#}");
                (None, Some(format!("{e:#}")))
            }
        }
    }

    /// Writes the JSON and Markdown reports (`--json-out`, `--md-out`, else into the out dir).
    fn write_reports(
        &self,
        files: &Files,
        json: &impl serde::Serialize,
        markdown: &str,
    ) -> Result<()> {
        let json_path = files
            .json_out
            .clone()
            .unwrap_or_else(|| self.out_dir.join("rt-bench.json"));
        write(&json_path, &serde_json::to_string_pretty(json)?)?;
        let md_path = files
            .md_out
            .clone()
            .unwrap_or_else(|| self.out_dir.join("rt-bench.md"));
        write(&md_path, markdown)?;
        eprintln!(
            "delta-rt-bench: report in {} and {}",
            json_path.display(),
            md_path.display()
        );
        Ok(())
    }
}

fn interleaved(a: &InterleaveArgs) -> Result<()> {
    check_interleave(a)?;
    let setup = Setup::new(&a.files)?;
    let (config_path, config) = (&setup.config_path, &setup.config);
    let ctrl = config.runtime.controller.placement;
    let io = config.runtime.io.placement;
    if a.probe_priority <= ctrl.fifo_priority.max(io.fifo_priority) {
        eprintln!(
            "delta-rt-bench: warning: probe priority {} is not above the cell's ({} / {}): the \
             probes then wait for the cell and measure it, not the machine",
            a.probe_priority, ctrl.fifo_priority, io.fifo_priority
        );
    }
    let deltactl = cell::find_deltactl()?;
    let mut load = Vec::new();
    let (pingpong, pingpong_error) = setup.pingpong(&a.pingpong, &mut load);

    let mut probes = vec![FloorThread {
        core: ctrl.core,
        fifo_priority: a.probe_priority,
    }];
    if io.core != ctrl.core {
        probes.push(FloorThread {
            core: io.core,
            fifo_priority: a.probe_priority,
        });
    }
    let probe_period_us = a.probe_period_us.unwrap_or(1e6 / a.cell.rate + 7.0);
    let warm_up_s = WARM_UP_CYCLES as f64 / a.cell.rate;
    let locked = delta_rt_support::lock_all();
    let memory_locked = match &locked {
        Ok(()) => "yes (mlockall MCL_CURRENT|MCL_FUTURE)".to_string(),
        Err(e) => format!("no: {e}"),
    };
    let spec = interleave::Spec {
        cell: cell::CellSpec {
            deltactl: &deltactl,
            config: config_path,
            controller: &a.cell.controller,
            rate_hz: a.cell.rate,
            duration_s: a.window,
        },
        rounds: a.rounds,
        wake_modes: a.cell.wake.iter().map(|w| w.cli_name()).collect(),
        probes,
        probe_period: Duration::from_secs_f64(probe_period_us / 1e6),
        warm_up_s,
        out_dir: &setup.out_dir,
        nproc: setup.machine.nproc,
        started: setup.started,
    };
    let result = interleave::run(&spec);
    if locked.is_ok() {
        let _ = delta_rt_support::unlock_all();
    }
    let interleave::Measured {
        windows,
        material,
        load: window_load,
        probe_rt,
    } = result?;
    load.extend(window_load);
    let params = interleave::Params {
        config: config_path.clone(),
        rate_hz: a.cell.rate,
        window_s: a.window,
        rounds: a.rounds,
        warm_up_s,
        controller: a.cell.controller.clone(),
        controller_core: ctrl.core,
        controller_priority: ctrl.fifo_priority,
        io_core: io.core,
        io_priority: io.fifo_priority,
        probe_priority: a.probe_priority,
        probe_period_us,
        wake_modes: a
            .cell
            .wake
            .iter()
            .map(|w| w.cli_name().to_string())
            .collect(),
        spin_lead_us: config.runtime.controller.spin_lead_us,
        resamples: interleave::RESAMPLES,
    };
    let interleave::Pooled {
        floor_us,
        floor_drift_p99_us,
        modes,
    } = interleave::evaluate(&params, &windows, &material, pingpong.as_ref());
    let report = interleave::InterleavedReport {
        bench_version: env!("CARGO_PKG_VERSION").into(),
        started_unix_s: setup.started_unix_s,
        command: command_line(),
        source_revision: machine::source_revision(),
        out_dir: setup.out_dir.clone(),
        machine: setup.machine.clone(),
        params,
        memory_locked,
        probe_rt,
        pingpong,
        pingpong_error,
        floor_us,
        floor_drift_p99_us,
        windows,
        modes,
        load,
        loadavg_at_end: machine::loadavg(),
        wall_s: setup.started.elapsed().as_secs_f64(),
    };
    print!("{}", report.text());
    setup.write_reports(&a.files, &report, &report.markdown("One interleaved run"))
}

fn before_after(a: &BeforeAfterArgs) -> Result<()> {
    check_before_after(a)?;
    let setup = Setup::new(&a.files)?;
    let (config_path, config) = (&setup.config_path, &setup.config);
    let ctrl = config.runtime.controller.placement;
    let io = config.runtime.io.placement;
    let out_dir = &setup.out_dir;
    let deltactl = if a.cell.wake.is_empty() {
        None
    } else {
        Some(cell::find_deltactl()?)
    };

    let mut threads = vec![FloorThread {
        core: ctrl.core,
        fifo_priority: ctrl.fifo_priority,
    }];
    if io.core != ctrl.core {
        threads.push(FloorThread {
            core: io.core,
            fifo_priority: io.fifo_priority,
        });
    }
    let duration = Duration::from_secs_f64(a.duration);
    // Memory is locked process-wide only while a floor phase runs: the children spawned later
    // lock their own.
    let floor_phase = |label: &str| -> Result<(Vec<(floor::FloorCore, stats::Recorder)>, String)> {
        eprintln!(
            "delta-rt-bench: machine floor {label}: {} thread(s), {} Hz, {} s",
            threads.len(),
            a.cell.rate,
            a.duration
        );
        let locked = delta_rt_support::lock_all();
        let r = floor::measure(&threads, a.cell.rate, duration);
        let status = match &locked {
            Ok(()) => {
                let _ = delta_rt_support::unlock_all();
                "yes (mlockall MCL_CURRENT|MCL_FUTURE)".to_string()
            }
            Err(e) => format!("no: {e}"),
        };
        Ok((r?, status))
    };
    let nproc = setup.machine.nproc;
    let mut load = Vec::new();
    let meter = machine::CpuMeter::start("floor before");
    let (before, memory_locked) = floor_phase("before the cells")?;
    load.push(meter.stop(nproc));

    let (pingpong, pingpong_error) = setup.pingpong(&a.pingpong, &mut load);

    let mut cells = Vec::new();
    if let Some(deltactl) = &deltactl {
        let spec = cell::CellSpec {
            deltactl,
            config: config_path,
            controller: &a.cell.controller,
            rate_hz: a.cell.rate,
            duration_s: a.duration,
        };
        for w in &a.cell.wake {
            eprintln!(
                "delta-rt-bench: the cell, --wake {}, {} s at {} Hz",
                w.cli_name(),
                a.duration,
                a.cell.rate
            );
            for attach in [false, true].into_iter().filter(|&x| !x || a.attach) {
                let name = match attach {
                    false => format!("cell-{}", w.cli_name()),
                    true => format!("cell-{}-attach", w.cli_name()),
                };
                let tag = format!("{}{}", &w.cli_name()[..1], if attach { "a" } else { "" });
                let meter = machine::CpuMeter::start(&format!(
                    "cell --wake {}{}",
                    w.cli_name(),
                    if attach { " with observers" } else { "" }
                ));
                let run = cell::run(&spec, w.cli_name(), &out_dir.join(name), &tag, attach)?;
                load.push(meter.stop(nproc));
                if let Some(e) = &run.error {
                    eprintln!("delta-rt-bench: cell --wake {}: {e}", w.cli_name());
                }
                cells.push(run);
            }
        }
    }

    let after = if a.no_floor_after {
        Vec::new()
    } else {
        let meter = machine::CpuMeter::start("floor after");
        let r = floor_phase("after the cells")?.0;
        load.push(meter.stop(nproc));
        r
    };
    let floor = report::merge_floor(&before, &after);
    let targets = report::evaluate(&floor, pingpong.as_ref(), &cells, ctrl.core, io.core);
    let report = Report {
        bench_version: env!("CARGO_PKG_VERSION").into(),
        started_unix_s: setup.started_unix_s,
        command: command_line(),
        source_revision: machine::source_revision(),
        out_dir: out_dir.clone(),
        machine: setup.machine.clone(),
        params: Params {
            config: config_path.clone(),
            rate_hz: a.cell.rate,
            duration_s: a.duration,
            round_trips: a.pingpong.round_trips,
            warm_up: a.pingpong.warm_up,
            controller: a.cell.controller.clone(),
            controller_core: ctrl.core,
            controller_priority: ctrl.fifo_priority,
            io_core: io.core,
            io_priority: io.fifo_priority,
            wake_modes: a
                .cell
                .wake
                .iter()
                .map(|w| w.cli_name().to_string())
                .collect(),
            spin_lead_us: config.runtime.controller.spin_lead_us,
            floor_after: !a.no_floor_after,
        },
        memory_locked,
        floor_before: before.into_iter().map(|(f, _)| f).collect(),
        floor_after: after.into_iter().map(|(f, _)| f).collect(),
        floor,
        pingpong,
        pingpong_error,
        cells,
        targets,
        load,
        loadavg_at_end: machine::loadavg(),
        wall_s: setup.started.elapsed().as_secs_f64(),
    };
    print!("{}", report.text());
    setup.write_reports(&a.files, &report, &report.markdown("One run"))
}

fn write(path: &Path, text: &str) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// This process's command line, as run (program name without its directory).
fn command_line() -> String {
    let mut args = std::env::args();
    let prog = args
        .next()
        .map(|p| {
            Path::new(&p)
                .file_name()
                .map_or(p.clone(), |n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "delta-rt-bench".into());
    std::iter::once(prog)
        .chain(args)
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Command, clap::Error> {
        Cli::try_parse_from(std::iter::once("delta-rt-bench").chain(args.iter().copied()))
            .map(|c| c.command)
    }

    fn before_after_of(args: &[&str]) -> BeforeAfterArgs {
        match parse(args).unwrap() {
            Command::BeforeAfter(a) => a,
            other => panic!("{args:?}: {other:?}"),
        }
    }

    fn interleave_of(args: &[&str]) -> InterleaveArgs {
        match parse(args).unwrap() {
            Command::Interleave(a) => a,
            other => panic!("{args:?}: {other:?}"),
        }
    }

    #[test]
    fn defaults_follow_the_issue() {
        let a = before_after_of(&["before-after"]);
        assert_eq!(a.cell.rate, 2000.0);
        assert_eq!(a.duration, 10.0);
        assert_eq!(a.pingpong.round_trips, 200_000);
        assert_eq!(a.cell.wake, vec![WakeMode::Event, WakeMode::Spin]);
        assert_eq!(a.cell.controller, "abf-ntsmc");
        assert!(!a.attach && !a.no_floor_after);
        check_before_after(&a).unwrap();
        let i = interleave_of(&["interleave"]);
        assert_eq!((i.rounds, i.window), (10, 4.0));
        assert_eq!((i.probe_priority, i.probe_period_us), (90, None));
        check_interleave(&i).unwrap();
    }

    #[test]
    fn a_mode_is_a_subcommand_and_takes_only_its_own_flags() {
        // No mode, or an old mode flag: refused.
        assert!(parse(&[]).is_err());
        assert!(parse(&["--interleave", "10"]).is_err());
        assert!(parse(&["--kill-campaign", "2"]).is_err());
        // Each mode's flags belong to it.
        assert!(parse(&["before-after", "--window", "4"]).is_err());
        assert!(parse(&["interleave", "--attach"]).is_err());
        assert!(parse(&["kill-campaign", "--rounds", "2", "--wake", "spin"]).is_err());
        // kill-campaign needs its rounds; summarize its files.
        assert!(parse(&["kill-campaign"]).is_err());
        assert!(parse(&["summarize"]).is_err());
        match parse(&[
            "kill-campaign",
            "--rounds",
            "20",
            "--duration",
            "3",
            "--seed",
            "7",
            "--out-dir",
            "runs/kill",
        ])
        .unwrap()
        {
            Command::KillCampaign(k) => {
                assert_eq!((k.rounds, k.duration, k.seed), (20, 3.0, 7));
                assert_eq!(k.files.out_dir("x", 0), Path::new("runs/kill"));
            }
            other => panic!("{other:?}"),
        }
        match parse(&["summarize", "a.json", "b.json"]).unwrap() {
            Command::Summarize(s) => assert_eq!(s.reports.len(), 2),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn parses_options_and_rejects_bad_numbers() {
        let a = before_after_of(&[
            "before-after",
            "--rate",
            "1000",
            "--duration",
            "2",
            "--wake",
            "spin",
            "--json-out",
            "/tmp/x.json",
        ]);
        assert_eq!(a.cell.wake, vec![WakeMode::Spin]);
        assert_eq!(a.files.json_out.as_deref(), Some(Path::new("/tmp/x.json")));
        assert_eq!(a.files.out_dir("rt-bench", 7), Path::new("runs/rt-bench-7"));
        check_before_after(&a).unwrap();
        for (bad, says) in [
            (vec!["before-after", "--rate", "50"], "--rate 50"),
            (vec!["before-after", "--duration", "0"], "--duration 0"),
            (
                vec!["before-after", "--round-trips", "0"],
                "--round-trips 0",
            ),
            (
                vec!["before-after", "--pingpong-timeout", "1"],
                "--pingpong-timeout 1",
            ),
        ] {
            let a = before_after_of(&bad);
            let e = check_before_after(&a).unwrap_err().to_string();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
        assert!(parse(&["before-after", "--wake", "nap"]).is_err());
    }

    #[test]
    fn interleave_options_are_checked() {
        check_interleave(&interleave_of(&[
            "interleave",
            "--rounds",
            "10",
            "--window",
            "4",
        ]))
        .unwrap();
        for (bad, says) in [
            (vec!["--rounds", "3"], "--rounds 3: allowed an even number"),
            (vec!["--rounds", "1"], "--rounds 1: allowed an even number"),
            (
                vec!["--rounds", "2", "--window", "1"],
                "--window 1: allowed 1.50",
            ),
            (vec!["--probe-priority", "0"], "--probe-priority 0"),
            (vec!["--probe-period-us", "5"], "--probe-period-us 5"),
            (vec!["--rate", "50"], "--rate 50"),
        ] {
            let a = interleave_of(&[&["interleave"], bad.as_slice()].concat());
            let e = check_interleave(&a).unwrap_err().to_string();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
    }

    #[test]
    fn the_hidden_role_parses_what_the_ping_pong_passes() {
        let spec = pingpong::RoleSpec {
            role: pingpong::Role::Pong,
            core: 1,
            fifo_priority: 85,
            root: PathBuf::from("/tmp/drb1p/"),
            prefix: "drb1p_".into(),
            round_trips: 10,
            warm_up: 2,
            budget: Duration::from_secs_f64(12.5),
            result: PathBuf::from("/tmp/r.json"),
        };
        let args = pingpong::role_arguments(&spec);
        let parsed = Cli::try_parse_from(std::iter::once("delta-rt-bench".into()).chain(args))
            .unwrap()
            .command;
        let Command::Role(r) = parsed else {
            panic!("{parsed:?}");
        };
        assert_eq!(r.role, spec.role);
        assert_eq!((r.core, r.priority), (spec.core, spec.fifo_priority));
        assert_eq!((&r.root, &r.prefix), (&spec.root, &spec.prefix));
        assert_eq!((r.round_trips, r.warm_up), (spec.round_trips, spec.warm_up));
        assert_eq!(r.budget_s, 12.5);
        assert_eq!(r.result, spec.result);
    }
}
