//! `deltactl run`: the main job. Starts a cell's processes as separate OS processes (controller,
//! planner, simulated I/O), runs for the duration, stops them in order (also on Ctrl-C) and prints
//! the summary.

use crate::cell::{BRIDGE, CAMERA_SIM, CONTROLLER, CellOptions, LOGGER, PLANNER, Process, failed};
use anyhow::{Context, Result, bail};
use delta_config::{ClockMode, IoBackend};
use delta_service::LatencyUs;
use deltactl::run_args::RunArgs;
use deltactl::run_report::{
    Allocations, JobRunReport, NotWrittenReport, ProcessEnd, RunReport, SwapReport,
};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The arguments of the cell's I/O process, one backend's.
enum IoArgs {
    Sim(delta_sim_io::Args),
    Ethercat(delta_ethercat_io::Args),
}

/// Grace period for the processes to stop after the clock stops or a signal.
const STOP_GRACE: Duration = Duration::from_secs(10);
/// Planner restarts one run allows (as the installed unit's `StartLimitBurst`); one more death
/// ends the run.
const PLANNER_RESTART_LIMIT: u32 = 5;
/// Pause before a died planner is started again (the installed unit's `RestartSec` is 1 s; the
/// controller holds meanwhile).
const PLANNER_RESTART_DELAY: Duration = Duration::from_millis(200);

/// Beyond `[io].watchdog_s`, the longest a clock whose controller died keeps running while the
/// run waits for the I/O process to report its watchdog tripped. The watchdog counts I/O cycles,
/// and a machine that stalls runs them late: the run waits for the I/O's word, not a wall time.
const WATCHDOG_WAIT_LIMIT: Duration = Duration::from_secs(5);

/// Exit codes of `deltactl run`, most severe first.
pub mod exit {
    /// Bad input, or a process of the cell (controller, I/O, a planner past its restarts) failed.
    pub const FAILED: u8 = 1;
    /// The run completed, but a fault stopped the controller or tripped the I/O watchdog.
    pub const FAULTED: u8 = 2;
    /// The run completed clean, but a planner was restarted, an observer died or an output could
    /// not be written (a full disk).
    pub const INCIDENTS: u8 = 3;
}

pub fn run(config_path: &Path, args: &RunArgs) -> Result<ExitCode> {
    // Validate what the processes will be given, so a mistake is reported once, here.
    let config = delta_config::CellConfig::load(config_path)?;
    config.profile(&args.profile).context("--profile")?;
    config.scenario(&args.scenario).context("--scenario")?;
    config
        .trajectory(&args.trajectory)
        .context("--trajectory")?;
    let period_s = match args.rate {
        Some(hz) => 1.0 / hz,
        None => config.cell.control_period_s,
    };
    // A job is planned and checked in full here, so an infeasible one is refused before any
    // process starts (the planner plans it again, identically).
    let any_job = match &args.job {
        Some(path) => {
            let job = delta_job::AnyJob::load(path, &config)?;
            if let delta_job::AnyJob::Stations(j) = &job {
                j.plan(&config, period_s)?;
            }
            Some(job)
        }
        None => None,
    };
    let job = match &any_job {
        Some(delta_job::AnyJob::Stations(j)) => Some(j.clone()),
        _ => None,
    };
    // A conveyor job on simulated I/O sees its items through the simulated cameras of its belt.
    let simulated_cameras = match &any_job {
        Some(delta_job::AnyJob::Conveyor(j)) if args.io == IoBackend::Sim => {
            let belt = &config.conveyors[j.conveyor].name;
            if !config
                .cameras
                .iter()
                .any(|c| &c.conveyor == belt && c.sim.is_some())
            {
                bail!(
                    "--job {}: conveyor {belt:?} has no [[cameras]] entry with [cameras.sim] in \
                     {}: on simulated I/O nothing would see its items",
                    j.origin().display(),
                    config_path.display()
                );
            }
            true
        }
        _ => false,
    };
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
    delta_rt_support::shutdown::install().context("installing the Ctrl-C handler")?;
    // Before the cell starts, so that its first process does not do it without a word.
    let ipc_cell = delta_service::Cell::open(&cell.common_args())?;
    let cleanup = delta_service::remove_dead_nodes(&ipc_cell.ipc)?;
    if !args.json {
        for n in &cleanup.removed {
            eprintln!(
                "deltactl run: removed what a dead process left behind: {} (pid {})",
                if n.name.is_empty() {
                    "unnamed"
                } else {
                    &n.name
                },
                n.pid
            );
        }
    }
    for (n, why) in &cleanup.failed {
        eprintln!(
            "deltactl run: cannot remove the dead node {:?} (pid {}): {why}",
            n.name, n.pid
        );
    }

    let trace = out.join("torque.csv");
    let cycles_hint = ((args.duration * args.rate.unwrap_or(1.0 / config.cell.control_period_s))
        .ceil() as usize)
        + 16;
    let controller_args = delta_controller::Args {
        common: cell.common_args(),
        controller: args.controller,
        profile: args.profile.clone(),
        clock: args.clock,
        rate: args.rate,
        trace: Some(trace.clone()),
        wake: args.wake,
        trace_cycles: cycles_hint,
    };
    let motion = match &args.job {
        Some(path) => delta_planner::Motion::Job(path.clone()),
        None => delta_planner::Motion::Trajectory(args.trajectory.clone()),
    };
    let planner_args = delta_planner::Args {
        rate: args.rate,
        ..delta_planner::Args::new(cell.common_args(), motion)
    };
    if args.interface.is_some() && args.io != IoBackend::Ethercat {
        bail!("--interface: only with --io ethercat");
    }
    if let Some(i) = &args.interface
        && let Err(rule) = delta_config::InterfaceName::new(i)
    {
        bail!("--interface {i:?}: allowed {rule}");
    }
    let timing = delta_io::ClockArgs {
        clock: args.clock,
        rate: args.rate,
        duration: args.duration,
    };
    let mut io_args = match args.io {
        IoBackend::Sim => IoArgs::Sim(delta_sim_io::Args {
            common: cell.common_args(),
            scenario: args.scenario.clone(),
            trajectory: args.trajectory.clone(),
            job: args.job.clone(),
            timing,
            pace_logger: false,
            belt_seed: args.seed,
        }),
        IoBackend::Ethercat => {
            if args.clock != ClockMode::Realtime {
                bail!("--io ethercat: only --clock realtime (a bus has no lockstep)");
            }
            if config.ethercat.is_none() {
                bail!(
                    "--io ethercat: {} has no [ethercat] section",
                    config_path.display()
                );
            }
            IoArgs::Ethercat(delta_ethercat_io::Args {
                common: cell.common_args(),
                interface: args.interface.clone(),
                timing,
            })
        }
    };

    // The logger before everything (subscribed before the first sample; in lockstep it paces the
    // clock), then the controller (the others wait for its announcement), planner, the clock.
    let lockstep = args.clock == ClockMode::Lockstep;
    let mut bridge = match args.bridge {
        true => Some(start_bridge(&cell, &out, lockstep)?),
        false => None,
    };
    let logger = match args.no_log {
        true => None,
        false => Some(crate::runlog::start(&cell, &out, lockstep)?),
    };
    // In lockstep the clock waits for the logger and the bridge (`--pace`), never in realtime.
    if let IoArgs::Sim(sim) = &mut io_args {
        sim.pace_logger = lockstep && (logger.is_some() || bridge.is_some());
    }
    let io_text = match args.io {
        IoBackend::Sim => "simulated I/O".to_string(),
        IoBackend::Ethercat => format!(
            "EtherCAT on {}",
            args.interface
                .as_deref()
                .or(config.ethercat.as_ref().map(|e| e.interface.as_str()))
                .unwrap_or("?")
        ),
    };
    // Before the I/O process: it sees the belt from its first count.
    let mut camera_sim = match simulated_cameras {
        true => Some(Process::spawn(
            &delta_camera_sim::Args {
                common: cell.common_args(),
                seed: args.seed,
            },
            &out,
        )?),
        false => None,
    };
    let mut running = RunningCell {
        controller: Process::spawn(&controller_args, &out)?,
        planner: Process::spawn(&planner_args, &out)?,
        io: match &io_args {
            IoArgs::Sim(a) => Process::spawn(a, &out)?,
            IoArgs::Ethercat(a) => Process::spawn(a, &out)?,
        },
        logger,
        cell_options: cell,
        planner_args,
        out: out.clone(),
        retired_planners: Vec::new(),
        ipc_cell,
        swapped_in: Vec::new(),
        swaps_looked_at: None,
    };
    if !args.json {
        eprintln!(
            "deltactl run: {} / {} / {} / {} on {io_text}, {} clock, {} s (logs in {})",
            args.controller.cli_name(),
            args.profile,
            args.scenario,
            any_job
                .as_ref()
                .map_or(args.trajectory.clone(), |j| format!("job {}", j.name())),
            args.clock.cli_name(),
            args.duration,
            out.display()
        );
        if let Some(l) = &running.logger {
            eprintln!("deltactl run: logging to {}", l.first_file.display());
        }
    }

    // A controller that dies leaves the drives to the I/O watchdog, as on a real cell: the
    // clock is stopped only once the I/O reports its fault latched (or at the wait's limit).
    let watchdog_wait = match args.clock {
        ClockMode::Realtime => {
            Some(Duration::from_secs_f64(config.runtime.io.watchdog_s) + WATCHDOG_WAIT_LIMIT)
        }
        ClockMode::Lockstep => None,
    };
    let outcome = supervise(&mut running, watchdog_wait, args.json)?;
    let log = running.logger.as_mut().map(|l| l.stop()).transpose()?;
    let mut observer_failures = outcome.observer_failures.clone();
    if let Some(b) = bridge.as_mut() {
        b.signal(libc::SIGTERM);
        let status = b.wait_or_kill(STOP_GRACE)?;
        if failed(status) {
            if !args.json {
                eprintln!(
                    "deltactl run: {BRIDGE} ended ({status}):\n{}",
                    b.log_tail(10)
                );
            }
            observer_failures.push(ProcessEnd {
                process: BRIDGE.into(),
                ended: ended(Some(status)),
            });
        }
    }
    if let Some(cam) = camera_sim.as_mut() {
        cam.signal(libc::SIGTERM);
        let status = cam.wait_or_kill(STOP_GRACE)?;
        if failed(status) {
            if !args.json {
                eprintln!(
                    "deltactl run: {CAMERA_SIM} ended ({status}):\n{}",
                    cam.log_tail(10)
                );
            }
            observer_failures.push(ProcessEnd {
                process: CAMERA_SIM.into(),
                ended: ended(Some(status)),
            });
        }
    }
    // After the bridge: a successor it started is its child until it exits. One look first, for
    // a successor that took over since the last one.
    running.look_for_swaps();
    let swapped_in = stop_swapped_in_planners(&running.cell_options);
    if let Some(reason) = log.as_ref().and_then(|l| l.failure.as_ref()) {
        if !args.json {
            eprintln!("deltactl run: {LOGGER} failed: {reason}");
        }
        if !observer_failures.iter().any(|o| o.process == LOGGER) {
            observer_failures.push(ProcessEnd {
                process: LOGGER.into(),
                ended: reason.lines().next().unwrap_or_default().to_string(),
            });
        }
    }
    if let Some(name) = outcome.failed {
        let p = running.process(name);
        eprintln!(
            "deltactl run: {name} failed ({}):\n{}",
            ended(p.status),
            p.log_tail(15)
        );
    }
    // Whatever ended the run, the summaries that were written are read; a process that died
    // wrote none, and its figures are null.
    // Both I/O backends' summaries begin with the same figures (`delta_io::IoSummary`).
    let c: Option<delta_controller::Summary> = running.controller.read_summary().ok();
    let i: Option<delta_io::IoSummary> = running.io.read_summary().ok();
    let mut not_written: Vec<NotWrittenReport> = log
        .as_ref()
        .map(|l| l.not_written.clone())
        .unwrap_or_default();
    for p in [
        &mut running.controller,
        &mut running.planner,
        &mut running.io,
    ]
    .into_iter()
    .chain(running.retired_planners.iter_mut())
    .chain(bridge.as_mut())
    {
        let name = p.name;
        not_written.extend(p.not_written().into_iter().map(|(what, path, error)| {
            NotWrittenReport {
                process: name.to_string(),
                what,
                path,
                error,
            }
        }));
    }
    if !args.json {
        for n in &not_written {
            eprintln!(
                "deltactl run: {} could not write {} {}: {}",
                n.process,
                n.what,
                n.path.display(),
                n.error
            );
        }
    }
    let rows = match trace.is_file() {
        true => Some(crate::jobrun::read_trace(&trace)?),
        // A controller that dies writes no trace.
        false => None,
    };
    let conveyor = running
        .planner
        .read_summary::<delta_planner::Summary>()
        .ok()
        .and_then(|p| p.conveyor)
        .map(|line| {
            crate::linerun::measure(
                &line,
                &delta_robot::DeltaKinematics::new(config.robot.geometry),
                rows.as_deref().unwrap_or_default(),
                args.duration,
            )
        });
    let (jobs, swaps) = match trace.is_file() {
        true => jobs_and_swaps(
            job.as_ref(),
            &running.swapped_in,
            &config,
            &crate::jobrun::read_trace(&trace)?,
            period_s,
        )?,
        // A controller that dies writes no trace.
        false => (Vec::new(), Vec::new()),
    };
    let processes = [&running.controller, &running.planner, &running.io]
        .into_iter()
        .chain(running.retired_planners.iter())
        .map(|p| ProcessEnd {
            process: p.name.to_string(),
            ended: ended(p.status),
        })
        .chain(swapped_in)
        .collect();
    let report = RunReport {
        controller: c
            .as_ref()
            .map_or(args.controller.cli_name(), |c| c.controller.as_str())
            .to_string(),
        profile: args.profile.clone(),
        scenario: args.scenario.clone(),
        trajectory: any_job.is_none().then(|| args.trajectory.clone()),
        clock: args.clock.cli_name().to_string(),
        cycles: i.as_ref().map(|i| i.cycles),
        rms_error_rad: c.as_ref().map(|c| c.rms_error_rad),
        max_error_rad: c.as_ref().map(|c| c.max_error_rad),
        rms_torque_nm: c.as_ref().map(|c| c.rms_torque_nm),
        deadline_misses: c.as_ref().map(|c| c.deadline_misses),
        late_torque_cycles: i.as_ref().map(|i| i.late_torque_cycles),
        watchdog_tripped: i.as_ref().is_some_and(|i| i.watchdog_tripped),
        faults: [
            ("controller", c.as_ref().and_then(|c| c.fault.as_ref())),
            (
                args.io.process_name(),
                i.as_ref().and_then(|i| i.fault.as_ref()),
            ),
        ]
        .iter()
        .filter_map(|(who, fault)| fault.map(|f| format!("{who}: {f}")))
        .collect(),
        wake_latency_us: c.as_ref().map(|c| c.wake_latency_us),
        compute_us: c.as_ref().map(|c| c.compute_us),
        publish_us: c.as_ref().map(|c| c.publish_us),
        steady_state_allocations: Allocations {
            controller: c.as_ref().map(|c| c.steady_state_allocations),
            sim_io: i.as_ref().map(|i| i.steady_state_allocations),
        },
        failed_process: outcome.failed.map(str::to_string),
        processes,
        planner_restarts: outcome.planner_restarts,
        observer_failures,
        not_written,
        out_dir: out.clone(),
        log_files: log.as_ref().map(|l| l.files.clone()).unwrap_or_default(),
        log_gaps: log.as_ref().map(|l| l.gaps),
        job: jobs.first().filter(|_| job.is_some()).cloned(),
        jobs,
        conveyor,
        swaps,
        removed_dead_nodes: cleanup.removed,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report, c.as_ref(), i.as_ref());
    }
    let code = if report.failed_process.is_some() {
        exit::FAILED
    } else if !report.faults.is_empty() || report.watchdog_tripped {
        // A run that ended because a fault stopped it is not a success, even though every
        // process did what it had to: scripts must not read it as a clean run.
        exit::FAULTED
    } else if report.planner_restarts > 0
        || !report.observer_failures.is_empty()
        || !report.not_written.is_empty()
    {
        exit::INCIDENTS
    } else {
        0
    };
    Ok(ExitCode::from(code))
}

/// The jobs and swaps of the run from the controller's trace and the swapped-in planners'
/// summaries: the trace is cut at each take-over; the run's own job is measured up to the first,
/// each successor's job from its motion's start (after its transition) to the next take-over.
/// A successor that wrote no summary (killed) is not known to have taken over and is left out.
fn jobs_and_swaps(
    own: Option<&delta_job::Job>,
    swapped_in: &[SwappedIn],
    config: &delta_config::CellConfig,
    rows: &[crate::jobrun::TraceRow],
    period_s: f64,
) -> Result<(Vec<JobRunReport>, Vec<SwapReport>)> {
    struct Part {
        job: Option<delta_job::Job>,
        from: u64,
        takeover: Option<(u64, delta_planner::Summary)>,
    }
    let mut parts = vec![Part {
        job: own.cloned(),
        from: 0,
        takeover: None,
    }];
    let mut successors: Vec<(u64, &SwappedIn, delta_planner::Summary)> = swapped_in
        .iter()
        .filter_map(|s| {
            let text = std::fs::read_to_string(s.summary.as_ref()?).ok()?;
            let summary: delta_planner::Summary = serde_json::from_str(&text).ok()?;
            Some((summary.first_cycle, s, summary))
        })
        .collect();
    successors.sort_by_key(|(first, _, _)| *first);
    for (first, s, v) in successors {
        let job = s
            .job
            .as_ref()
            .map(|p| delta_job::Job::load(p, config))
            .transpose()
            .with_context(|| format!("the job of the planner swapped in at cycle {first}"))?;
        let origin = v.origin.max(first);
        parts.push(Part {
            job,
            from: origin,
            takeover: Some((first, v)),
        });
    }
    let kin = delta_robot::DeltaKinematics::new(config.robot.geometry);
    let mut jobs = Vec::new();
    let mut swaps = Vec::new();
    for (i, part) in parts.iter().enumerate() {
        let until = parts
            .get(i + 1)
            .and_then(|next| next.takeover.as_ref())
            .map_or(u64::MAX, |(first, _)| *first);
        if let Some((first, v)) = &part.takeover {
            let across: Vec<_> = rows
                .iter()
                .filter(|r| (first.saturating_sub(1)..=part.from).contains(&r.cycle))
                .copied()
                .collect();
            swaps.push(SwapReport {
                cycle: *first,
                to: v.motion.clone(),
                start: v.start.name().to_string(),
                transition_s: v.transfer_cycles as f64 * period_s,
                max_torque_step_nm: crate::jobrun::max_torque_step(&across),
            });
        }
        let Some(job) = &part.job else { continue };
        let stations: Vec<crate::jobrun::StationPose> = job
            .stations()
            .iter()
            .map(|s| crate::jobrun::StationPose {
                name: s.name.clone(),
                xyz_m: s.xyz_m.into(),
            })
            .collect();
        let own_rows: Vec<_> = rows
            .iter()
            .filter(|r| (part.from..until).contains(&r.cycle))
            .copied()
            .collect();
        jobs.push(crate::jobrun::measure(
            &job.name, &stations, &kin, &own_rows, period_s,
        )?);
    }
    Ok((jobs, swaps))
}

/// "exit code N" or "signal N (NAME)".
fn ended(status: Option<std::process::ExitStatus>) -> String {
    use std::os::unix::process::ExitStatusExt;
    match status {
        None => "still running".into(),
        Some(s) => match (s.code(), s.signal()) {
            (Some(c), _) => format!("exit code {c}"),
            (None, Some(sig)) => format!("signal {sig} ({})", signal_name(sig)),
            (None, None) => s.to_string(),
        },
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGHUP => "SIGHUP",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGFPE => "SIGFPE",
        libc::SIGPIPE => "SIGPIPE",
        _ => "other",
    }
}

/// The processes of one `deltactl run`.
struct RunningCell {
    controller: Process,
    planner: Process,
    io: Process,
    logger: Option<crate::runlog::RunLogger>,
    cell_options: CellOptions,
    planner_args: delta_planner::Args,
    out: PathBuf,
    /// Planners that died and were replaced, in order.
    retired_planners: Vec<Process>,
    /// The cell as its processes see it: its nodes and services.
    ipc_cell: delta_service::Cell,
    /// Planners a swap started in the cell, as first seen alive.
    swapped_in: Vec<SwappedIn>,
    swaps_looked_at: Option<Instant>,
}

/// A planner that another process (`deltactl swap-planner`, the bridge) started in the run's
/// cell: what its command line says it runs and where its summary goes, so that the report can
/// name its job and read where it took over once it has ended.
#[derive(Debug, Clone)]
struct SwappedIn {
    pid: i32,
    job: Option<PathBuf>,
    summary: Option<PathBuf>,
}

impl SwappedIn {
    /// From `/proc/<pid>`; relative paths are the process's own, resolved against its working
    /// directory. None once it has ended.
    fn of(pid: i32) -> Option<SwappedIn> {
        let proc = PathBuf::from(format!("/proc/{pid}"));
        let cmdline = std::fs::read(proc.join("cmdline")).ok()?;
        let cwd = std::fs::read_link(proc.join("cwd")).ok()?;
        // Every argument ends with a NUL, the last one too.
        let args: Vec<String> = cmdline
            .strip_suffix(b"\0")
            .unwrap_or(&cmdline)
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        // A command line the planner's own parser does not take is no planner of this build's:
        // nothing is known of its job or summary.
        let parsed = <delta_planner::Args as clap::Parser>::try_parse_from(&args).ok();
        Some(SwappedIn {
            pid,
            job: parsed
                .as_ref()
                .and_then(|a| a.job.as_ref())
                .map(|p| cwd.join(p)),
            summary: parsed
                .as_ref()
                .and_then(|a| a.common.summary.as_ref())
                .map(|p| cwd.join(p)),
        })
    }
}

/// How often supervision looks for swapped-in planners: a successor lives far longer (a swap
/// waits for the controller to take its stream).
const SWAP_LOOK_INTERVAL: Duration = Duration::from_millis(200);

impl RunningCell {
    /// Notes every planner alive in the cell that this run did not start. A failed look is not
    /// the cell's failure: the next one retries.
    fn look_for_swaps(&mut self) {
        self.swaps_looked_at = Some(Instant::now());
        let Ok(pids) = delta_handover::live_planners(&self.ipc_cell) else {
            return;
        };
        let own: Vec<i32> = std::iter::once(&self.planner)
            .chain(self.retired_planners.iter())
            .map(|p| p.child.id() as i32)
            .collect();
        for pid in pids {
            if own.contains(&pid) || self.swapped_in.iter().any(|s| s.pid == pid) {
                continue;
            }
            if let Some(s) = SwappedIn::of(pid) {
                self.swapped_in.push(s);
            }
        }
    }

    fn process(&self, name: &str) -> &Process {
        [&self.controller, &self.planner, &self.io]
            .into_iter()
            .find(|p| p.name == name)
            .expect("a failed process is one of the cell's")
    }

    /// Starts a new planner in place of one that died; it plans its transfer from the reference
    /// the controller holds. Its log and summary get the restart's number.
    fn restart_planner(&mut self, restart: u32) -> Result<()> {
        let successor = Process::spawn_numbered(restart, &self.planner_args, &self.out)?;
        let died = std::mem::replace(&mut self.planner, successor);
        self.retired_planners.push(died);
        Ok(())
    }
}

/// Stops the planners a swap started in this cell (`delta_handover::live_planners`): they run
/// in their own process groups, are no children of this run, and one left behind would go on
/// planning for a cell that is gone. SIGTERM, then SIGKILL at the end of [`STOP_GRACE`]; each
/// one is reported, and so is a failure to look for them (the run's report is printed anyway).
fn stop_swapped_in_planners(options: &CellOptions) -> Vec<ProcessEnd> {
    let pids = match delta_service::Cell::open(&options.common_args())
        .and_then(|cell| delta_handover::live_planners(&cell))
    {
        Ok(pids) => pids,
        Err(e) => {
            return vec![ProcessEnd {
                process: format!("{PLANNER} (swapped in)"),
                ended: format!("not looked for: {e}"),
            }];
        }
    };
    for pid in &pids {
        // SAFETY: `kill` on a planner node iceoryx2 lists as alive in this cell a moment ago.
        unsafe { libc::kill(*pid, libc::SIGTERM) };
    }
    let deadline = Instant::now() + STOP_GRACE;
    pids.into_iter()
        .map(|pid| {
            while runs(pid) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            let ended = if runs(pid) {
                // SAFETY: as above; it outlived the grace.
                unsafe { libc::kill(pid, libc::SIGKILL) };
                "still running (killed at the end of the grace)"
            } else {
                "stopped with the cell"
            };
            ProcessEnd {
                process: format!("{PLANNER} (swapped in, pid {pid})"),
                ended: ended.into(),
            }
        })
        .collect()
}

/// Whether process `pid` exists and has not ended: a zombie (ended, its parent not yet told) does
/// not run.
fn runs(pid: i32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // "pid (comm) S ...": the state follows the command name's closing parenthesis.
    let state = stat
        .rsplit_once(") ")
        .and_then(|(_, rest)| rest.bytes().next());
    matches!(state, Some(s) if s != b'Z' && s != b'X')
}

/// Starts `delta-bridge` and waits until it is subscribed and on the network.
fn start_bridge(cell: &CellOptions, out: &Path, lockstep: bool) -> Result<Process> {
    let ready = out.join("delta-bridge.ready");
    let args = delta_bridge::Args {
        ready_file: Some(ready.clone()),
        pace: lockstep,
        ..delta_bridge::Args::new(cell.common_args(), out.join("jobs"))
    };
    let mut bridge = Process::spawn(&args, out)?;
    let start = Instant::now();
    while !ready.is_file() {
        if let Some(status) = bridge.poll()? {
            bail!(
                "{BRIDGE} ended ({status}) before it was up:\n{}",
                bridge.log_tail(10)
            );
        }
        if start.elapsed() > BRIDGE_START_TIMEOUT {
            bridge.signal(libc::SIGKILL);
            bail!(
                "{BRIDGE} was not up within {BRIDGE_START_TIMEOUT:?}:\n{}",
                bridge.log_tail(10)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(bridge)
}

/// How long `--bridge` waits for the bridge to be up.
const BRIDGE_START_TIMEOUT: Duration = Duration::from_secs(20);

/// How supervision ended.
struct Outcome {
    /// The cell process whose death or failure ended the run.
    failed: Option<&'static str>,
    planner_restarts: u32,
    observer_failures: Vec<ProcessEnd>,
}

/// Waits for the clock to end, then the controller, then stops the planner; forwards Ctrl-C to
/// the clock, which stops the cell in order. A planner that dies while the cell runs is started
/// again (the controller holds meanwhile), up to `PLANNER_RESTART_LIMIT` times; an observer that
/// dies is reported and the run goes on; the controller's or the I/O process's end stops the
/// cell.
/// Whether the clock may be stopped after the controller's death: once the I/O reports a latched
/// fault, or at the end of `wait`; at once in lockstep (`wait` is `None`: the clock waits for
/// torque, and only the realtime clock runs the watchdog on).
struct AfterControllerDeath {
    wait: Option<Duration>,
    watch: LatchState,
}

enum LatchState {
    NotWatched,
    /// The I/O status is read until it shows a latched fault (its watchdog tripped, or a drive
    /// fault before it): the drives are then in their safe state.
    Watching(crate::cell::IoStatusReader),
    /// The I/O status could not be read: the clock stops at the end of the wait.
    Unreadable,
    Latched,
}

impl AfterControllerDeath {
    fn clock_may_stop(&mut self, cell: &delta_service::Cell, since: Duration, quiet: bool) -> bool {
        let Some(wait) = self.wait else {
            return true;
        };
        if since >= wait {
            return true;
        }
        if matches!(self.watch, LatchState::NotWatched) {
            self.watch = match crate::cell::IoStatusReader::open(cell, delta_service::Role::Run) {
                Ok(w) => LatchState::Watching(w),
                Err(e) => {
                    if !quiet {
                        eprintln!(
                            "deltactl run: cannot read the I/O status ({e:#}); the clock stops \
                             {wait:?} after the controller's death"
                        );
                    }
                    LatchState::Unreadable
                }
            };
        }
        if let LatchState::Watching(w) = &self.watch {
            match w.newest() {
                Ok(Some(s)) if s.latched_fault().is_some() => self.watch = LatchState::Latched,
                Ok(_) => {}
                Err(e) => {
                    if !quiet {
                        eprintln!(
                            "deltactl run: reading the I/O status failed ({e:#}); the clock stops \
                             {wait:?} after the controller's death"
                        );
                    }
                    self.watch = LatchState::Unreadable;
                }
            }
        }
        matches!(self.watch, LatchState::Latched)
    }
}

fn supervise(
    cell: &mut RunningCell,
    watchdog_wait: Option<Duration>,
    quiet: bool,
) -> Result<Outcome> {
    let mut after_death = AfterControllerDeath {
        wait: watchdog_wait,
        watch: LatchState::NotWatched,
    };
    let mut stopping_since: Option<Instant> = None;
    let mut clock_stopped_at: Option<Instant> = None;
    let mut outcome = Outcome {
        failed: None,
        planner_restarts: 0,
        observer_failures: Vec::new(),
    };
    let mut planner_died_at: Option<Instant> = None;
    loop {
        if cell
            .swaps_looked_at
            .is_none_or(|t| t.elapsed() >= SWAP_LOOK_INTERVAL)
        {
            cell.look_for_swaps();
        }
        let controller = cell.controller.poll()?;
        let io = cell.io.poll()?;
        let planner = cell.planner.poll()?;
        if let Some(logger) = cell.logger.as_mut()
            && let Some(status) = logger.poll()?
            && failed(status)
            && outcome.observer_failures.is_empty()
        {
            let end = ProcessEnd {
                process: LOGGER.into(),
                ended: ended(Some(status)),
            };
            if !quiet {
                eprintln!(
                    "deltactl run: {LOGGER} ended ({}); the cell runs on without a log",
                    end.ended
                );
            }
            outcome.observer_failures.push(end);
        }
        let stopping = stopping_since.is_some() || delta_rt_support::shutdown::requested();
        for (name, status) in [(CONTROLLER, controller), (cell.io.name, io)] {
            if let Some(s) = status
                && failed(s)
                && outcome.failed.is_none()
                && !stopping
            {
                outcome.failed = Some(name);
            }
        }
        if let Some(s) = planner
            && failed(s)
            && !stopping
            && controller.is_none()
            && io.is_none()
        {
            let since = *planner_died_at.get_or_insert_with(Instant::now);
            if outcome.planner_restarts >= PLANNER_RESTART_LIMIT {
                outcome.failed = outcome.failed.or(Some(PLANNER));
            } else if since.elapsed() >= PLANNER_RESTART_DELAY {
                outcome.planner_restarts += 1;
                if !quiet {
                    eprintln!(
                        "deltactl run: {PLANNER} ended ({}); starting it again ({} of at most \
                         {PLANNER_RESTART_LIMIT})",
                        ended(Some(s)),
                        outcome.planner_restarts
                    );
                }
                cell.restart_planner(outcome.planner_restarts)?;
                planner_died_at = None;
                continue;
            }
        }
        let io_done = io.is_some();
        let controller_done = controller.is_some();
        if outcome.failed.is_some()
            || io_done
            || controller_done
            || delta_rt_support::shutdown::requested()
        {
            let since = *stopping_since.get_or_insert_with(Instant::now);
            // Stopping the clock stops the controller (it sees IO_STOPPED); the planner is told.
            // After a controller's death the clock runs on until its watchdog has tripped.
            let controller_died = outcome.failed == Some(CONTROLLER);
            if !controller_died
                || after_death.clock_may_stop(&cell.ipc_cell, since.elapsed(), quiet)
            {
                cell.io.signal(libc::SIGTERM);
                clock_stopped_at.get_or_insert_with(Instant::now);
            }
            if io_done {
                clock_stopped_at.get_or_insert_with(Instant::now);
                // A dead clock sends no IO_STOPPED: the controller is told directly.
                cell.controller.signal(libc::SIGTERM);
            }
            if io_done && controller_done {
                cell.planner.signal(libc::SIGTERM);
            }
            let all_done = [&cell.controller, &cell.planner, &cell.io]
                .iter()
                .all(|p| p.status.is_some());
            if all_done {
                return Ok(outcome);
            }
            // The grace counts from the clock's stop: the wait for the watchdog comes before it.
            if clock_stopped_at.is_some_and(|t| t.elapsed() > STOP_GRACE) {
                for p in [&mut cell.controller, &mut cell.planner, &mut cell.io] {
                    if p.status.is_none() {
                        outcome.failed = outcome.failed.or(Some(p.name));
                    }
                    p.wait_or_kill(Duration::ZERO)?;
                }
                return Ok(outcome);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn print_report(
    r: &RunReport,
    c: Option<&delta_controller::Summary>,
    i: Option<&delta_io::IoSummary>,
) {
    let joints = |v: &Option<[f64; 3]>, scale: f64, prec: usize| -> String {
        (0..3)
            .map(|j| format!("{:>12.prec$e}", v.map_or(f64::NAN, |v| v[j]) * scale))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let lat = |v: &Option<LatencyUs>| {
        let v = v.unwrap_or(LatencyUs {
            p50: 0.0,
            p99: 0.0,
            max: 0.0,
        });
        format!(
            "p50 {:>8.1}  p99 {:>8.1}  max {:>9.1} µs",
            v.p50, v.p99, v.max
        )
    };
    // As the JSON report writes them: `null` for a process that wrote no summary.
    let or_null = |v: Option<u64>| v.map_or("null".to_string(), |n| n.to_string());
    let motion = match &r.job {
        Some(j) => format!("job {}", j.name),
        None => r.trajectory.clone().unwrap_or_default(),
    };
    println!(
        "{} / {} / {} / {motion}, {} clock",
        r.controller, r.profile, r.scenario, r.clock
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
    let count = |v: Option<u64>| v.map_or("unknown".to_string(), |n| n.to_string());
    println!("{:<26}{}", "cycles", count(r.cycles));
    println!(
        "{:<26}{} (late torque applied in {} cycles, {} timer overruns)",
        "deadline misses",
        count(r.deadline_misses),
        count(r.late_torque_cycles),
        count(i.map(|i| i.overruns))
    );
    println!(
        "{:<26}{}",
        "controller wake latency",
        lat(&r.wake_latency_us)
    );
    println!("{:<26}{}", "controller compute", lat(&r.compute_us));
    println!("{:<26}{}", "  of which torque send", lat(&r.publish_us));
    println!(
        "{:<26}controller {}, sim-io {} (after warm-up)",
        "heap allocations",
        or_null(r.steady_state_allocations.controller),
        or_null(r.steady_state_allocations.sim_io)
    );
    for f in &r.faults {
        println!("{:<26}{f}", "fault");
    }
    for s in &r.swaps {
        println!(
            "{:<26}cycle {} to {} ({}), {:.3} s transition, largest torque step {:.3} N m",
            "swap", s.cycle, s.to, s.start, s.transition_s, s.max_torque_step_nm
        );
    }
    for j in &r.jobs {
        println!(
            "{:<26}{} round trips, {}",
            format!("job {}", j.name),
            j.cycles_completed,
            j.cycle_time_s
                .map_or("no station reached twice".into(), |t| format!(
                    "{t:.3} s each ({:.1} per minute)",
                    60.0 / t
                ))
        );
        for (i, name) in j.stations.iter().enumerate() {
            println!(
                "{:<26}{:>3} arrivals, largest error {}",
                format!("  station {name}"),
                j.arrivals[i],
                j.station_error_mm[i].map_or("-".into(), |e| format!("{e:.4} mm"))
            );
        }
    }
    if let Some(p) = &r.failed_process {
        let how = r
            .processes
            .iter()
            .find(|e| &e.process == p)
            .map_or("?", |e| e.ended.as_str());
        println!(
            "{:<26}{p} ({how}): the figures are those up to its end",
            "FAILED"
        );
    }
    if r.planner_restarts > 0 {
        println!(
            "{:<26}{} (the controller held the robot meanwhile)",
            "planner restarts", r.planner_restarts
        );
    }
    for o in &r.observer_failures {
        println!(
            "{:<26}{} ({}); the cell ran on",
            "observer died", o.process, o.ended
        );
    }
    for n in &r.not_written {
        println!(
            "{:<26}{}: {} {} ({})",
            "NOT WRITTEN",
            n.process,
            n.what,
            n.path.display(),
            n.error
        );
    }
    if c.is_some_and(|c| c.realtime_degraded) || i.is_some_and(|i| i.realtime_degraded) {
        println!(
            "note: real-time setup was degraded (no SCHED_FIFO or pinning permitted): timing is not representative"
        );
    }
    if c.is_some_and(|c| c.debug_build) {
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
