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
use delta_protocol::services::{self, CTRL_DEAD, CTRL_STOPPED, STATE_READY, TORQUE_READY};
use delta_protocol::{
    BackendKind, ClockKind, ControllerStatus, Epoch, FaultCode, FaultRecord, Header, IoStatus,
    JointState, TorqueCommand, WatchdogState,
};
use delta_robot::{PlantState, Vector3, plant::Plant};
use delta_rt_support::{Histogram, PeriodicTimer, monotonic_ns, shutdown};
use delta_service::{
    Cell, ClockSteadyState, ClockSteadyStateSummary, CommonArgs, LatencyUs,
    connect_new_subscribers, publish, realtime_config, wait_event, write_summary,
};
use serde::Serialize;
use std::time::{Duration, Instant};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// How long to wait for a controller before the first cycle.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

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
    clock: ClockArg,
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

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum ClockArg {
    Realtime,
    Lockstep,
}

#[derive(Serialize)]
struct Summary {
    clock: &'static str,
    cycles: u64,
    /// Timer periods slept through and skipped (the plant was not stepped through them).
    overruns: u64,
    /// Cycles whose applied torque was not the one computed from the previous state.
    late_torque_cycles: u64,
    rejected_torques: u64,
    /// `--pace-logger`: cycles that waited for a logger, the total wait, loggers given up on.
    logger_waits: u64,
    logger_wait_s: f64,
    loggers_dropped: u64,
    watchdog_tripped: bool,
    /// Watchdog trips, and the operator's resets that cleared one.
    watchdog_trips: u64,
    resets: u64,
    wake_latency_us: LatencyUs,
    steady_state_allocations: u64,
    counted_cycles: u64,
    /// Connections to new subscribers that failed (the sample went to the others).
    connection_failures: u64,
    /// The longest `connect_new_subscribers` call (bounded by `[ipc].cycle_creation_timeout_ms`
    /// per broken subscriber) [µs].
    longest_connection_update_us: f64,
    realtime_degraded: bool,
    debug_build: bool,
    /// The fault latched last in the run, also one a reset cleared since.
    fault: Option<String>,
    /// Whether an operator's reset cleared that fault (the cell ran on after it).
    fault_cleared: bool,
    /// The clock thread's wake latency after the warm-up, bucket by bucket, so that short runs
    /// can be pooled afterwards (`delta-rt-bench --interleave`).
    steady_state_histograms: ClockSteadyStateSummary,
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
    if args.pace_logger && args.clock != ClockArg::Lockstep {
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
    let state_service = services::joint_state(&node, &cell.name)?;
    let state_publisher = state_service
        .publisher_builder()
        .set_degradation_handler(delta_service::count_failed_connections);
    let state_pub = state_publisher.create().map_err(|e| {
        anyhow::anyhow!(
            "cannot publish on {}: {e:?}; another I/O process of cell '{}' owns the clock",
            cell.name.io_state(),
            cell.name
        )
    })?;
    let state_ready = services::state_ready(&node, &cell.name)?
        .notifier_builder()
        .default_event_id(STATE_READY)
        .create()
        .map_err(|e| anyhow::anyhow!("io/state_ready notifier: {e:?}"))?;
    let torque_sub = services::torque_command(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(4)
        .create()
        .map_err(|e| anyhow::anyhow!("ctrl/torque subscriber: {e:?}"))?;
    let lockstep = args.clock == ClockArg::Lockstep;
    // Realtime drives start disarmed, their holding brakes in until the first fresh torque (the
    // lockstep clock applies the torque of every cycle and has no watchdog).
    plant.set_brakes(!lockstep);
    // Only lockstep waits for torque; an undrained listener would make every notify fail.
    let torque_ready = match lockstep {
        true => Some(
            services::torque_ready(&node, &cell.name)?
                .listener_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("ctrl/torque_ready listener: {e:?}"))?,
        ),
        false => None,
    };
    let ctrl_status_sub = services::controller_status(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .map_err(|e| anyhow::anyhow!("ctrl/status subscriber: {e:?}"))?;
    let status_pub = services::io_status(&node, &cell.name)?
        .publisher_builder()
        .set_degradation_handler(delta_service::count_failed_connections)
        .create()
        .map_err(|e| anyhow::anyhow!("io/status publisher: {e:?}"))?;
    let reset_requests = services::io_reset(&node, &cell.name)?
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("io/reset listener: {e:?}"))?;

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
    let waited = Instant::now();
    loop {
        let announced: Option<ControllerStatus> = ctrl_status_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("ctrl/status: {e:?}"))?
            .map(|s| *s.payload());
        if announced.is_some() {
            break;
        }
        if shutdown::requested() {
            return Ok(());
        }
        if waited.elapsed() > STARTUP_TIMEOUT {
            bail!(
                "no controller of cell '{}' announced itself within {STARTUP_TIMEOUT:?}",
                cell.name
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    if let Some(p) = pacer.as_mut() {
        p.wait_for_logger(STARTUP_TIMEOUT, &cell.name)?;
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
    let mut steady = ClockSteadyState::new(delta_service::WARM_UP_CYCLES);
    let mut status = IoStatus::new(
        Header::new(0, monotonic_ns(), epoch),
        BackendKind::Simulation,
        if lockstep {
            ClockKind::Lockstep
        } else {
            ClockKind::Realtime
        },
        (period_s * 1e9).round() as u64,
    );
    let mut held = Vector3::zeros();
    let mut late_torque_cycles: u64 = 0;
    let mut trips: u64 = 0;
    let mut resets: u64 = 0;
    let mut rejected_torques: u64 = 0;
    let mut fault = FaultRecord::NONE;
    let mut stop_reason: Option<String> = None;
    let mut allocations = delta_service::AllocationWindow::new();
    let mut k: u64 = 0;

    while total_cycles == 0 || k < total_cycles {
        if shutdown::requested() {
            break;
        }
        if !lockstep {
            let wake = timer.wait();
            wake_hist.record(wake.latency_ns);
            steady.record(wake.latency_ns);
            status.wake_latency_ns = wake.latency_ns;
            // Periods this thread slept through are skipped, not stepped: the simulated drives
            // stall with the process (the plant's time is the cycle count), so a stall of the
            // host never runs the robot open-loop on a stale torque. They are counted as overruns.
            // The newest torque; fresh when computed from the previous cycle's state.
            let mut fresh = false;
            while let Some(s) = torque_sub
                .receive()
                .map_err(|e| anyhow::anyhow!("ctrl/torque: {e:?}"))?
            {
                let t: TorqueCommand = *s.payload();
                if t.validate().is_err() || t.state_epoch != epoch.raw() {
                    rejected_torques += 1;
                    continue;
                }
                // Never go back to an older command than the one applied.
                let newer = status.applied_torque_cycle == u64::MAX
                    || t.header.cycle > status.applied_torque_cycle;
                if newer && t.header.cycle < k {
                    held = t.tau.into();
                    status.applied_torque_cycle = t.header.cycle;
                    fresh = t.header.cycle + 1 == k;
                }
            }
            if fresh {
                status.cycles_without_torque = 0;
                if status.watchdog == WatchdogState::Disarmed as u8 {
                    // The first fresh torque (at start or after a reset) releases the brakes.
                    status.watchdog = WatchdogState::Armed as u8;
                    plant.set_brakes(false);
                }
            } else if k > 0 {
                late_torque_cycles += 1;
                status.cycles_without_torque = status.cycles_without_torque.saturating_add(1);
            }
            // The watchdog counts this process's cycles, so only a controller that falls
            // behind trips it, not a stall of this thread.
            let stale_s = f64::from(status.cycles_without_torque) * period_s;
            if status.watchdog == WatchdogState::Armed as u8 && stale_s > cfg.runtime.io.watchdog_s
            {
                fault = FaultRecord::new(
                    FaultCode::TorqueTimeout,
                    k,
                    None,
                    stale_s,
                    cfg.runtime.io.watchdog_s,
                );
                status.fault = fault;
                status.watchdog = WatchdogState::Tripped as u8;
                // Safe state: zero torque and the brakes in, until an explicit reset.
                plant.set_brakes(true);
                held = Vector3::zeros();
                trips += 1;
            }
            // Only an operator's reset (`deltactl reset`) clears the latch, into Disarmed: the
            // brakes stay in until a controller's first fresh torque (a frozen controller resumes
            // once it sees the fault cleared), so the arms never hang on zero torque.
            while let Some(id) = reset_requests
                .try_wait_one()
                .map_err(|e| anyhow::anyhow!("io/reset: {e:?}"))?
            {
                if id == services::RESET_REQUEST && status.watchdog == WatchdogState::Tripped as u8
                {
                    status.fault = FaultRecord::NONE;
                    status.watchdog = WatchdogState::Disarmed as u8;
                    status.cycles_without_torque = 0;
                    resets += 1;
                    tracing::warn!(
                        cycle = k,
                        "reset: fault cleared, brakes in until fresh torque"
                    );
                }
            }
        }

        if let Some(p) = pacer.as_mut() {
            p.before_cycle(k)?;
        }
        let measured = plant.measure();
        let state = JointState::new(
            Header::new(k, monotonic_ns(), epoch),
            measured.q.into(),
            measured.qdot.into(),
            (*plant.last_applied()).into(),
        );
        publish(&state_pub, &state)?;
        state_ready
            .notify()
            .map_err(|e| anyhow::anyhow!("io/state_ready notify: {e:?}"))?;

        if let Some(torque_ready) = &torque_ready {
            match wait_for_torque(
                &torque_sub,
                torque_ready,
                k,
                epoch,
                lockstep_timeout,
                &mut rejected_torques,
            )? {
                Some(tau) => {
                    held = tau;
                    status.applied_torque_cycle = k;
                }
                None => {
                    stop_reason = Some(format!(
                        "lockstep: no torque for cycle {k} within {lockstep_timeout:?}"
                    ));
                    break;
                }
            }
        }
        plant.step(&held)?;
        status.header = Header::new(k, monotonic_ns(), epoch);
        status.overruns = timer.overruns();
        publish(&status_pub, &status)?;
        // New subscribers (a logger, a monitor) are connected here, in the slack, rather than in
        // the next cycle's state send on which the controller waits.
        connect_new_subscribers(&state_pub);
        connect_new_subscribers(&status_pub);
        k += 1;
        if allocations.after_cycle(k) {
            steady.start();
        }
    }
    let (steady_state_allocations, counted_cycles) = allocations.close(k);
    // Dropping the notifier tells the controller the clock stopped (IO_STOPPED).
    drop(state_ready);
    let summary = Summary {
        clock: if lockstep { "lockstep" } else { "realtime" },
        cycles: k,
        overruns: timer.overruns(),
        late_torque_cycles,
        rejected_torques,
        logger_waits: pacer.as_ref().map_or(0, |p| p.waits),
        logger_wait_s: pacer.as_ref().map_or(0.0, |p| p.waited.as_secs_f64()),
        loggers_dropped: pacer.as_ref().map_or(0, |p| p.dropped),
        watchdog_tripped: trips > 0,
        watchdog_trips: trips,
        resets,
        wake_latency_us: wake_hist.summary().into(),
        steady_state_allocations,
        counted_cycles,
        connection_failures: delta_service::connection_failures(),
        longest_connection_update_us: delta_service::longest_connection_update_us(),
        realtime_degraded: rt.is_degraded(),
        debug_build,
        fault_cleared: fault.is_fault() && !status.fault.is_fault(),
        fault: fault
            .is_fault()
            .then(|| fault.to_string())
            .or(stop_reason.clone()),
        steady_state_histograms: steady.finish(),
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
        while let Some(s) = torque_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("ctrl/torque: {e:?}"))?
        {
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
        match wait_event(torque_ready, left).context("waiting on ctrl/torque_ready")? {
            Some(id) if id == CTRL_STOPPED || id == CTRL_DEAD => return Ok(None),
            Some(id) if id == TORQUE_READY => {}
            _ => {}
        }
    }
}
