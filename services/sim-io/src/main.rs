//! `delta-sim-io`: the plant of spec §3.2 in place of the drives. It owns the cell's clock, as an
//! EtherCAT bus cycle does: in cycle k it takes the newest torque, publishes state k, and steps
//! the plant over [t_k, t_{k+1}).
//!
//! - `realtime`: absolute-deadline ticks; the torque computed from state k−1 is applied in cycle
//!   k (one-cycle transport delay, as on a real bus). Late torque is counted; the last one is held
//!   up to the watchdog time, then zero torque and a latched fault.
//! - `lockstep`: state k is published, then the process waits for torque k and applies it, so a
//!   run reproduces the offline simulation bit for bit. With `--pace-logger` it also stays within
//!   128 cycles of the slowest pacing logger (see `pace`), which only delays cycles.

mod pace;

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_alloc_counter::CountingAllocator;
use delta_config::ClockMode;
use delta_io::{ClockFigures, DriveCommand, DrivePolicy, IoPorts, IoSummary};
use delta_protocol::registry::{CTRL_TORQUE, CTRL_TORQUE_READY};
use delta_protocol::services::{CTRL_DEAD, CTRL_STOPPED, TORQUE_READY};
use delta_protocol::{BackendKind, Epoch, Header, IoStatus, JointState, TorqueCommand};
use delta_robot::{PlantState, Vector3, plant::Plant};
use delta_rt_support::{Histogram, PeriodicTimer, monotonic_ns, shutdown};
use delta_service::AtService;
use delta_service::{
    AllocationWindow, Cell, ClockSteadyState, CommonArgs, WARM_UP_CYCLES, realtime_config,
    wait_event, write_summary,
};
use serde::Serialize;
use std::time::{Duration, Instant};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[derive(Parser, Debug)]
#[command(
    name = "delta-sim-io",
    version,
    about = "delta-rt simulated I/O process (the plant)"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Plant scenario from the configuration.
    #[arg(long, default_value = "paper")]
    scenario: String,
    /// Trajectory whose start pose the robot is placed at.
    #[arg(long, default_value = "door")]
    trajectory: String,
    /// A pick-and-place job file instead: the robot is placed on its first station.
    #[arg(long, value_name = "FILE")]
    job: Option<std::path::PathBuf>,
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockMode,
    /// Cycle rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Run this long [s], then stop; 0 runs until SIGINT/SIGTERM.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    duration: f64,
    /// Lockstep only: wait for a logger started with `delta-logger --pace`, and never run more
    /// than 128 cycles ahead of the slowest such logger (lossless logging at any speed).
    #[arg(long)]
    pace_logger: bool,
}

#[derive(Serialize)]
struct Summary {
    #[serde(flatten)]
    io: IoSummary,
    /// `--pace-logger`: cycles that waited for a logger, the total wait, loggers given up on.
    logger_waits: u64,
    logger_wait_s: f64,
    loggers_dropped: u64,
}

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("delta-sim-io: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.rate)?;
    if !(args.duration.is_finite() && args.duration >= 0.0) {
        bail!(
            "--duration {}: allowed a finite number of seconds >= 0",
            args.duration
        );
    }
    if args.pace_logger && args.clock != ClockMode::Lockstep {
        bail!(
            "--pace-logger: allowed only with --clock lockstep (a realtime clock never waits for \
             a logger)"
        );
    }
    let total_cycles = (args.duration / period_s).round() as u64;
    let knobs = *cfg.scenario(&args.scenario).context("--scenario")?;
    let kin = delta_robot::DeltaKinematics::new(cfg.robot.geometry);
    let start = match &args.job {
        Some(path) => {
            let job = delta_job::Job::load(path, cfg)?;
            let first = &job.stations()[0];
            let q = kin
                .ik(&Vector3::from(first.xyz_m))
                .with_context(|| format!("station {} of job {}", first.name, job.name))?;
            delta_robot::JointReference {
                q,
                qdot: Vector3::zeros(),
                qddot: Vector3::zeros(),
            }
        }
        None => cfg
            .trajectory(&args.trajectory)
            .context("--trajectory")?
            .joint_reference(&kin, 0.0)
            .context("start pose of the trajectory")?,
    };
    let initial = PlantState {
        q: start.q + Vector3::from(knobs.initial_offset_rad),
        qdot: Vector3::zeros(),
    };
    let mut plant = Plant::new(
        cfg.robot.geometry,
        &cfg.robot.mass,
        knobs,
        cfg.cell.torque_limit_nm,
        period_s,
        initial,
    )?;
    let debug_build = delta_rt_support::warn_if_debug_build("delta-sim-io");

    let node = cell.node("sim-io")?;
    let ports = IoPorts::open(&node, &cell.name)?;
    let lockstep = args.clock == ClockMode::Lockstep;
    // Only lockstep waits for torque; an undrained listener would make every notify fail.
    let torque_ready = match lockstep {
        true => Some(
            CTRL_TORQUE_READY
                .open(&node, &cell.name)?
                .listener_builder()
                .create()
                .at(CTRL_TORQUE_READY.leaf)?,
        ),
        false => None,
    };

    let lockstep_timeout = Duration::from_secs_f64(cfg.runtime.io.lockstep_timeout_s);
    let mut pacer = match args.pace_logger {
        true => Some(pace::LoggerPacer::new(
            &node,
            &cell.name,
            lockstep_timeout / 2,
        )?),
        false => None,
    };

    // The clock starts once a controller has announced itself.
    if !ports.wait_for_controller(&cell.name, || {})? {
        return Ok(());
    }
    if let Some(p) = pacer.as_mut() {
        p.wait_for_logger(delta_io::STARTUP_TIMEOUT, &cell.name)?;
        if shutdown::requested() {
            return Ok(());
        }
    }
    tracing::info!(clock = ?args.clock, cycles = total_cycles, pace_logger = args.pace_logger, "controller present: starting the clock");

    let epoch = Epoch::generate();
    let rt = realtime_config(&cfg.runtime.io.placement, lockstep)
        .apply()
        .context("real-time setup of the I/O thread ([io] in the config)")?;
    let period = Duration::from_secs_f64(period_s);
    let mut timer = PeriodicTimer::new(period, None)?;
    let mut wake_hist = Histogram::new();
    let mut steady = ClockSteadyState::new(WARM_UP_CYCLES);
    let mut policy = DrivePolicy::new(
        IoStatus::new(
            Header::new(0, monotonic_ns(), epoch),
            BackendKind::Simulation,
            delta_service::wire::clock_kind(args.clock),
            (period_s * 1e9).round() as u64,
        ),
        period_s,
        cfg.runtime.io.watchdog_s,
    );
    let mut rejected_torques: u64 = 0;
    let mut stop_reason: Option<String> = None;
    let mut allocations = AllocationWindow::new();
    let mut wake_latency_ns = 0;
    let mut k: u64 = 0;

    while total_cycles == 0 || k < total_cycles {
        if shutdown::requested() {
            break;
        }
        // Realtime: the newest torque, the watchdog and the reset gate decide what the drives
        // get. Periods this thread slept through are skipped, not stepped: the simulated drives
        // stall with the process (the plant's time is the cycle count), so a stall of the host
        // never runs the robot open-loop on a stale torque. They are counted as overruns.
        let mut command = DriveCommand::Ready;
        if !lockstep {
            let wake = timer.wait();
            wake_hist.record(wake.latency_ns);
            steady.record(wake.latency_ns);
            wake_latency_ns = wake.latency_ns;
            let newest = ports.newest_torque(epoch, &mut rejected_torques)?;
            let reset = ports.reset_requested()?;
            command = policy.cycle(k, newest, reset, true).command;
        }
        if let Some(p) = pacer.as_mut() {
            p.before_cycle(k)?;
        }
        let measured = plant.measure();
        ports.publish_state(&JointState::new(
            Header::new(k, monotonic_ns(), epoch),
            measured.q.into(),
            measured.qdot.into(),
            (*plant.last_applied()).into(),
        ))?;
        if let Some(torque_ready) = &torque_ready {
            match wait_for_torque(
                ports.torque_subscriber(),
                torque_ready,
                k,
                epoch,
                lockstep_timeout,
                &mut rejected_torques,
            )? {
                Some(tau) => {
                    command = DriveCommand::Torque(tau.into());
                    policy.applied_in_lockstep(k);
                }
                None => {
                    stop_reason = Some(format!(
                        "lockstep: no torque for cycle {k} within {lockstep_timeout:?}"
                    ));
                    break;
                }
            }
        }
        // The simulated drives: in operation with the torque, or braked (quick stop) at zero.
        match command {
            DriveCommand::Torque(tau) => {
                plant.set_brakes(false);
                plant.step(&tau.into())?;
            }
            DriveCommand::Ready | DriveCommand::SafeState => {
                plant.set_brakes(true);
                plant.step(&Vector3::zeros())?;
            }
        }
        let mut status = *policy.status();
        status.header = Header::new(k, monotonic_ns(), epoch);
        status.overruns = timer.overruns();
        status.wake_latency_ns = wake_latency_ns;
        ports.publish_status(&status)?;
        ports.connect_new_subscribers();
        k += 1;
        if allocations.after_cycle(k) {
            steady.start();
        }
    }
    let allocations = allocations.close(k);
    // Dropping the ports' state notifier tells the controller the clock stopped (IO_STOPPED).
    drop(ports);
    let io = IoSummary::new(
        ClockFigures {
            clock: args.clock.cli_name(),
            cycles: k,
            overruns: timer.overruns(),
            rejected_torques,
            wake: &wake_hist,
            allocations,
            realtime_degraded: rt.is_degraded(),
            debug_build,
            steady_state_histograms: steady.finish(),
        },
        &policy,
        None,
    );
    let summary = Summary {
        io: IoSummary {
            fault: io.fault.clone().or(stop_reason.clone()),
            ..io
        },
        logger_waits: pacer.as_ref().map_or(0, |p| p.waits),
        logger_wait_s: pacer.as_ref().map_or(0.0, |p| p.waited.as_secs_f64()),
        loggers_dropped: pacer.as_ref().map_or(0, |p| p.dropped),
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    tracing::info!(cycles = k, "clock stopped");
    if let Some(reason) = stop_reason {
        bail!(reason);
    }
    Ok(())
}

/// Lockstep: waits until torque `k` (computed from this process's state) arrives.
fn wait_for_torque(
    torque_sub: &iceoryx2::port::subscriber::Subscriber<
        iceoryx2::prelude::ipc::Service,
        TorqueCommand,
        (),
    >,
    torque_ready: &iceoryx2::port::listener::Listener<iceoryx2::prelude::ipc::Service>,
    k: u64,
    epoch: Epoch,
    timeout: Duration,
    rejected: &mut u64,
) -> Result<Option<Vector3<f64>>> {
    let deadline = Instant::now() + timeout;
    loop {
        while let Some(s) = torque_sub.receive().at(CTRL_TORQUE.leaf)? {
            let t: TorqueCommand = *s.payload();
            if t.validate().is_err() || t.state_epoch != epoch.raw() {
                *rejected += 1;
                continue;
            }
            if t.header.cycle == k {
                return Ok(Some(t.tau.into()));
            }
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() || shutdown::requested() {
            return Ok(None);
        }
        match wait_event(torque_ready, left).at(CTRL_TORQUE_READY.leaf)? {
            Some(id) if id == CTRL_STOPPED || id == CTRL_DEAD => return Ok(None),
            Some(id) if id == TORQUE_READY => {}
            _ => {}
        }
    }
}
