//! `deltactl run`: the main job. Starts a cell's processes as separate OS processes (controller,
//! planner, simulated I/O), runs for the duration, stops them in order (also on Ctrl-C) and prints
//! the summary.

use crate::cell::{CONTROLLER, CellOptions, ETHERCAT_IO, PLANNER, Process, SIM_IO};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct RunArgs {
    #[arg(long, value_enum, default_value = "abf-ntsmc")]
    controller: Law,
    #[arg(long, default_value = "recommended")]
    profile: String,
    #[arg(long, default_value = "paper")]
    scenario: String,
    #[arg(long, default_value = "door")]
    trajectory: String,
    /// `realtime`: absolute-deadline cycles; `lockstep`: deterministic, as fast as the processes go.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: Clock,
    /// Cycle rate [Hz] (default: 1 / [cell].control_period_s).
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    rate: Option<f64>,
    /// Run time [s].
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    duration: f64,
    /// One JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Directory for the processes' logs, summaries and the torque trace (default: runs/run-<time>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// iceoryx2 root path override (tests give every run its own).
    #[arg(long, value_name = "DIR")]
    ipc_root: Option<PathBuf>,
    /// iceoryx2 prefix override.
    #[arg(long, value_name = "PREFIX")]
    ipc_prefix: Option<String>,
    /// Cell name override.
    #[arg(long, value_name = "NAME")]
    cell: Option<String>,
    /// Controller wake-up, passed on as its `--wake`: `event` or `spin` (default: [controller].wake).
    #[arg(long, value_enum)]
    wake: Option<Wake>,
    /// Do not start the logger (by default `delta-logger` writes MCAP files into the run directory).
    #[arg(long)]
    no_log: bool,
    /// The I/O process: `sim` (delta-sim-io, the plant) or `ethercat` (delta-ethercat-io, CiA 402
    /// drives on the EtherCAT segment of [ethercat]; realtime clock only).
    #[arg(long, value_enum, default_value = "sim")]
    io: Io,
    /// `--io ethercat`: the segment's network interface (overrides [ethercat].interface).
    #[arg(long, value_name = "IF")]
    interface: Option<String>,
}

/// `--io`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Io {
    Sim,
    Ethercat,
}

/// How the report names the I/O process.
fn io_label(io: Io) -> &'static str {
    match io {
        Io::Sim => "sim-io",
        Io::Ethercat => "ethercat-io",
    }
}

/// `--wake` of the controller.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Wake {
    Event,
    Spin,
}

impl Wake {
    fn arg(self) -> &'static str {
        match self {
            Wake::Event => "event",
            Wake::Spin => "spin",
        }
    }
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Law {
    Pid,
    Fopid,
    Instsmc,
    AbfNtsmc,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum Clock {
    Realtime,
    Lockstep,
}

impl Law {
    fn arg(self) -> &'static str {
        match self {
            Law::Pid => "pid",
            Law::Fopid => "fopid",
            Law::Instsmc => "instsmc",
            Law::AbfNtsmc => "abf-ntsmc",
        }
    }
}

impl Clock {
    fn arg(self) -> &'static str {
        match self {
            Clock::Realtime => "realtime",
            Clock::Lockstep => "lockstep",
        }
    }
}

/// `deltactl run --json`.
#[derive(Serialize)]
struct RunReport {
    controller: String,
    profile: String,
    scenario: String,
    trajectory: String,
    clock: &'static str,
    cycles: u64,
    rms_error_rad: serde_json::Value,
    max_error_rad: serde_json::Value,
    rms_torque_nm: serde_json::Value,
    deadline_misses: u64,
    late_torque_cycles: u64,
    /// The I/O watchdog tripped (zero torque, brakes in): the rest of the run did not track.
    watchdog_tripped: bool,
    faults: Vec<String>,
    wake_latency_us: serde_json::Value,
    compute_us: serde_json::Value,
    steady_state_allocations: serde_json::Value,
    out_dir: PathBuf,
    /// The logger's MCAP files (none with `--no-log`) and the cycles it may have lost.
    log_files: Vec<PathBuf>,
    log_gaps: Option<u64>,
}

/// Grace period for the processes to stop after the clock stops or a signal.
const STOP_GRACE: Duration = Duration::from_secs(10);

pub fn run(config_path: &Path, args: &RunArgs) -> Result<ExitCode> {
    // Validate what the processes will be given, so a mistake is reported once, here.
    let config = delta_config::CellConfig::load(config_path)?;
    config.profile(&args.profile).context("--profile")?;
    config.scenario(&args.scenario).context("--scenario")?;
    config
        .trajectory(&args.trajectory)
        .context("--trajectory")?;
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 86_400.0) {
        bail!(
            "--duration {}: allowed 0 < duration <= 86400 s",
            args.duration
        );
    }
    if let Some(hz) = args.rate
        && !(hz.is_finite() && (100.0..=100_000.0).contains(&hz))
    {
        bail!("--rate {hz}: allowed 100 <= rate <= 100000 Hz");
    }
    let out = match &args.out {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!(
            "run-{}",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)?
                .as_secs()
        )),
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let cell = CellOptions {
        config: config_path.to_path_buf(),
        ipc_root: args.ipc_root.clone(),
        ipc_prefix: args.ipc_prefix.clone(),
        cell: args.cell.clone(),
    };
    let rate: Vec<String> = args
        .rate
        .map(|hz| vec!["--rate".into(), hz.to_string()])
        .unwrap_or_default();
    delta_rt_support::shutdown::install().context("installing the Ctrl-C handler")?;

    let trace = out.join("torque.csv");
    let cycles_hint = ((args.duration * args.rate.unwrap_or(1.0 / config.cell.control_period_s))
        .ceil() as usize)
        + 16;
    let mut controller_args: Vec<String> = vec![
        "--controller".into(),
        args.controller.arg().into(),
        "--profile".into(),
        args.profile.clone(),
        "--clock".into(),
        args.clock.arg().into(),
        "--trace".into(),
        trace.display().to_string(),
        "--trace-cycles".into(),
        cycles_hint.to_string(),
    ];
    controller_args.extend(rate.iter().cloned());
    if let Some(w) = args.wake {
        controller_args.extend(["--wake".into(), w.arg().into()]);
    }
    let mut planner_args: Vec<String> = vec!["--trajectory".into(), args.trajectory.clone()];
    planner_args.extend(rate.iter().cloned());
    if args.interface.is_some() && args.io != Io::Ethercat {
        bail!("--interface: only with --io ethercat");
    }
    let mut io_args: Vec<String> = match args.io {
        Io::Sim => vec![
            "--scenario".into(),
            args.scenario.clone(),
            "--trajectory".into(),
            args.trajectory.clone(),
        ],
        Io::Ethercat => {
            if args.clock != Clock::Realtime {
                bail!("--io ethercat: only --clock realtime (a bus has no lockstep)");
            }
            if config.ethercat.is_none() {
                bail!(
                    "--io ethercat: {} has no [ethercat] section",
                    config_path.display()
                );
            }
            let mut a = Vec::new();
            if let Some(i) = &args.interface {
                a.extend(["--interface".into(), i.clone()]);
            }
            a
        }
    };
    io_args.extend([
        "--clock".into(),
        args.clock.arg().into(),
        "--duration".into(),
        args.duration.to_string(),
    ]);
    io_args.extend(rate.iter().cloned());

    // The logger before everything (subscribed before the first sample; in lockstep it paces the
    // clock), then the controller (the others wait for its announcement), planner, the clock.
    let lockstep = args.clock == Clock::Lockstep;
    let mut logger = match args.no_log {
        true => None,
        false => Some(crate::runlog::start(&cell, &out, lockstep)?),
    };
    if logger.is_some() {
        io_args.extend(crate::runlog::clock_args(lockstep));
    }
    let mut procs = vec![Process::spawn(CONTROLLER, &cell, &controller_args, &out)?];
    procs.push(Process::spawn(PLANNER, &cell, &planner_args, &out)?);
    let (io_name, io_text) = match args.io {
        Io::Sim => (SIM_IO, "simulated I/O".to_string()),
        Io::Ethercat => (
            ETHERCAT_IO,
            format!(
                "EtherCAT on {}",
                args.interface
                    .as_deref()
                    .or(config.ethercat.as_ref().map(|e| e.interface.as_str()))
                    .unwrap_or("?")
            ),
        ),
    };
    procs.push(Process::spawn(io_name, &cell, &io_args, &out)?);
    if !args.json {
        eprintln!(
            "deltactl run: {} / {} / {} / {} on {io_text}, {} clock, {} s (logs in {})",
            args.controller.arg(),
            args.profile,
            args.scenario,
            args.trajectory,
            args.clock.arg(),
            args.duration,
            out.display()
        );
        if let Some(l) = &logger {
            eprintln!("deltactl run: logging to {}", l.first_file.display());
        }
    }

    let failed = supervise(&mut procs)?;
    let log = logger.as_mut().map(|l| l.stop()).transpose()?;
    let [controller, _planner, io] = &procs[..] else {
        unreachable!("three processes")
    };
    if let Some(name) = failed {
        let p = procs
            .iter()
            .find(|p| p.name == name)
            .expect("a failed process is one of ours");
        eprintln!(
            "deltactl run: {name} failed ({}):\n{}",
            p.status.map_or("killed".into(), |s| s.to_string()),
            p.log_tail(15)
        );
        for p in &procs {
            if p.name != name && !p.status.is_some_and(|s| s.success()) {
                eprintln!(
                    "deltactl run: {} ended with {}",
                    p.name,
                    p.status.map_or("no status".into(), |s| s.to_string())
                );
            }
        }
        return Ok(ExitCode::FAILURE);
    }
    if let Some(reason) = log.as_ref().and_then(|l| l.failure.as_ref()) {
        eprintln!("deltactl run: {} failed: {reason}", crate::cell::LOGGER);
        return Ok(ExitCode::FAILURE);
    }
    let c = controller.read_summary()?;
    let i = io.read_summary()?;
    let report = RunReport {
        controller: c["controller"].as_str().unwrap_or_default().to_string(),
        profile: args.profile.clone(),
        scenario: args.scenario.clone(),
        trajectory: args.trajectory.clone(),
        clock: args.clock.arg(),
        cycles: i["cycles"].as_u64().unwrap_or(0),
        rms_error_rad: c["rms_error_rad"].clone(),
        max_error_rad: c["max_error_rad"].clone(),
        rms_torque_nm: c["rms_torque_nm"].clone(),
        deadline_misses: c["deadline_misses"].as_u64().unwrap_or(0),
        late_torque_cycles: i["late_torque_cycles"].as_u64().unwrap_or(0),
        watchdog_tripped: i["watchdog_tripped"].as_bool().unwrap_or(false),
        faults: [("controller", &c), (io_label(args.io), &i)]
            .iter()
            .filter_map(|(who, s)| s["fault"].as_str().map(|f| format!("{who}: {f}")))
            .collect(),
        wake_latency_us: c["wake_latency_us"].clone(),
        compute_us: c["compute_us"].clone(),
        steady_state_allocations: serde_json::json!({
            "controller": c["steady_state_allocations"],
            "sim_io": i["steady_state_allocations"],
        }),
        out_dir: out.clone(),
        log_files: log.as_ref().map(|l| l.files.clone()).unwrap_or_default(),
        log_gaps: log.as_ref().map(|l| l.gaps),
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report, &c, &i);
    }
    // A run that ended because a fault stopped it is not a success, even though every process
    // did what it had to: scripts must not read it as a clean run.
    if !report.faults.is_empty() || report.watchdog_tripped {
        return Ok(ExitCode::from(RUN_FAULTED));
    }
    Ok(ExitCode::SUCCESS)
}

/// Exit code of a run that completed but was stopped by a fault or tripped the I/O watchdog.
pub const RUN_FAULTED: u8 = 2;

/// Waits for the clock (sim-io) to end, then the controller, then stops the planner. Forwards
/// Ctrl-C to the clock, which stops the cell in order. Returns the first process that failed.
fn supervise(procs: &mut [Process]) -> Result<Option<&'static str>> {
    let mut stopping_since: Option<Instant> = None;
    loop {
        let mut failed = None;
        for p in procs.iter_mut() {
            if let Some(s) = p.poll()?
                && !s.success()
                && failed.is_none()
            {
                failed = Some(p.name);
            }
        }
        let io_done = procs[2].status.is_some();
        let controller_done = procs[0].status.is_some();
        if failed.is_some() || io_done || controller_done || delta_rt_support::shutdown::requested()
        {
            if stopping_since.is_none() {
                stopping_since = Some(Instant::now());
                // Stopping the clock stops the controller (it sees IO_STOPPED); the planner is told.
                procs[2].signal(libc::SIGTERM);
            }
            if procs[2].status.is_some() && controller_done {
                procs[1].signal(libc::SIGTERM);
            }
            if procs.iter().all(|p| p.status.is_some()) {
                return Ok(failed.or_else(|| {
                    procs
                        .iter()
                        .find(|p| !p.status.is_some_and(|s| s.success()))
                        .map(|p| p.name)
                }));
            }
            if stopping_since.is_some_and(|t| t.elapsed() > STOP_GRACE) {
                for p in procs.iter_mut() {
                    p.wait_or_kill(Duration::ZERO)?;
                }
                return Ok(Some(failed.unwrap_or(procs[0].name)));
            }
            if controller_done && !io_done {
                procs[2].signal(libc::SIGTERM);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn print_report(r: &RunReport, c: &serde_json::Value, i: &serde_json::Value) {
    let joints = |v: &serde_json::Value, scale: f64, prec: usize| -> String {
        (0..3)
            .map(|j| format!("{:>12.prec$e}", v[j].as_f64().unwrap_or(f64::NAN) * scale))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let lat = |v: &serde_json::Value| {
        format!(
            "p50 {:>8.1}  p99 {:>8.1}  max {:>9.1} µs",
            v["p50"].as_f64().unwrap_or(0.0),
            v["p99"].as_f64().unwrap_or(0.0),
            v["max"].as_f64().unwrap_or(0.0)
        )
    };
    println!(
        "{} / {} / {} / {}, {} clock",
        r.controller, r.profile, r.scenario, r.trajectory, r.clock
    );
    println!(
        "{:<26}{:>12} {:>12} {:>12}",
        "", "joint 1", "joint 2", "joint 3"
    );
    println!(
        "{:<26}{}",
        "RMS error [rad]",
        joints(&r.rms_error_rad, 1.0, 3)
    );
    println!(
        "{:<26}{}",
        "max error [rad]",
        joints(&r.max_error_rad, 1.0, 3)
    );
    println!(
        "{:<26}{}",
        "RMS torque [N m]",
        joints(&r.rms_torque_nm, 1.0, 3)
    );
    println!("{:<26}{}", "cycles", r.cycles);
    println!(
        "{:<26}{} (late torque applied in {} cycles, {} timer overruns)",
        "deadline misses",
        r.deadline_misses,
        r.late_torque_cycles,
        i["overruns"].as_u64().unwrap_or(0)
    );
    println!(
        "{:<26}{}",
        "controller wake latency",
        lat(&r.wake_latency_us)
    );
    println!("{:<26}{}", "controller compute", lat(&r.compute_us));
    println!(
        "{:<26}controller {}, sim-io {} (after warm-up)",
        "heap allocations", c["steady_state_allocations"], i["steady_state_allocations"]
    );
    if c["realtime_degraded"].as_bool() == Some(true)
        || i["realtime_degraded"].as_bool() == Some(true)
    {
        println!(
            "note: real-time setup was degraded (no SCHED_FIFO or pinning permitted): timing is not representative"
        );
    }
    if c["debug_build"].as_bool() == Some(true) {
        println!("note: DEBUG BUILD: timing is meaningless; use --release");
    }
    println!(
        "logs, summaries and the torque trace: {}",
        r.out_dir.display()
    );
    for f in &r.log_files {
        println!(
            "MCAP log (Foxglove, PlotJuggler, `deltactl export`): {}",
            f.display()
        );
    }
    if let Some(gaps) = r.log_gaps.filter(|&g| g > 0) {
        println!("note: the logger may have lost {gaps} cycles (see delta-logger.json)");
    }
}
