//! `delta-sim-io`: the plant of CONTROL.md §3.2 in place of the drives. It owns the cell's clock,
//! as an EtherCAT bus cycle does: in cycle k it takes the newest torque, publishes state k, and
//! steps the plant over [t_k, t_{k+1}).
//!
//! The cell's conveyors run beside the robot (`[conveyors.sim]`, varied by `--belt-seed`), stepped
//! on the same cycle count; each state carries their encoder counts of that cycle.
//!
//! - `realtime`: the I/O processes' one clock loop (`delta_io::run_realtime`) over the plant
//!   (`drives`): the torque computed from state k−1 is applied in cycle k (one-cycle transport
//!   delay, as on a real bus). Late torque is counted; the last one is held up to the watchdog
//!   time, then zero torque and a latched fault.
//! - `lockstep` (`lockstep`): state k is published, then the process waits for torque k and
//!   applies it, so a run reproduces the offline simulation bit for bit. With `--pace-logger` it
//!   also stays within 128 cycles of the slowest pacing logger (see `pace`), which only delays
//!   cycles.

mod drives;
mod lockstep;
mod pace;

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_alloc_counter::CountingAllocator;
use delta_config::{ClockMode, IoBackend};
use delta_conveyor::BeltMotion;
use delta_io::{ClockFigures, DrivePolicy, Drives, IoPorts, IoSummary};
use delta_protocol::registry::CTRL_TORQUE_READY;
use delta_protocol::{Epoch, Header, IoStatus};
use delta_robot::{PlantState, Vector3, plant::Plant};
use delta_rt_support::{PeriodicTimer, monotonic_ns, shutdown};
use delta_service::{AtService, Cell, realtime_config, write_summary};
use delta_sim_io::{Args, Summary};
use drives::SimDrives;
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    delta_service::exit_code("delta-sim-io", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.timing.rate)?;
    if args.pace_logger && args.timing.clock != ClockMode::Lockstep {
        bail!(
            "--pace-logger: allowed only with --clock lockstep (a realtime clock never waits for \
             a logger)"
        );
    }
    let total_cycles = args.timing.cycles(period_s)?;
    let knobs = *cfg.scenario(&args.scenario).context("--scenario")?;
    let kin = delta_robot::DeltaKinematics::new(cfg.robot.geometry);
    let start = match &args.job {
        Some(path) => {
            let job = delta_job::AnyJob::load(path, cfg)?;
            let q = kin
                .ik(&Vector3::from(job.start_xyz_m()))
                .with_context(|| format!("the start pose of job {}", job.name()))?;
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
    let plant = Plant::new(
        cfg.robot.geometry,
        &cfg.robot.mass,
        knobs,
        cfg.cell.torque_limit_nm,
        period_s,
        initial,
    )?;
    let belts = simulated_belts(&cfg.conveyors, period_s, args.belt_seed)?;
    let debug_build = delta_rt_support::warn_if_debug_build("delta-sim-io");

    let node = cell.node(delta_service::Role::SimIo)?;
    let mut ports = IoPorts::open(&node, &cell.name)?;
    let lockstep = args.timing.clock == ClockMode::Lockstep;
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
    tracing::info!(clock = ?args.timing.clock, cycles = total_cycles, pace_logger = args.pace_logger, "controller present: starting the clock");

    let epoch = Epoch::generate();
    let rt = realtime_config(&cfg.runtime.io.placement, lockstep)
        .apply()
        .context("real-time setup of the I/O thread ([io] in the config)")?;
    let policy = DrivePolicy::new(
        IoStatus::new(
            Header::new(0, monotonic_ns(), epoch),
            delta_service::wire::backend_kind(IoBackend::Sim),
            delta_service::wire::clock_kind(args.timing.clock),
            (period_s * 1e9).round() as u64,
        ),
        period_s,
        cfg.runtime.io.watchdog_s,
    );
    let mut drives = SimDrives::new(plant, policy, belts);
    let (run, stopped) = match &torque_ready {
        Some(torque_ready) => {
            let r = lockstep::run(
                &mut ports,
                torque_ready,
                &mut drives,
                epoch,
                lockstep_timeout,
                pacer.as_mut(),
                total_cycles,
            )?;
            (r.clock, r.stopped)
        }
        None => {
            let mut timer = PeriodicTimer::new(Duration::from_secs_f64(period_s), None)?;
            let run =
                delta_io::run_realtime(&mut ports, &mut drives, epoch, &mut timer, total_cycles)?;
            (run, None)
        }
    };
    // Dropping the ports' state notifier tells the controller the clock stopped (IO_STOPPED).
    drop(ports);
    let io = IoSummary::new(
        ClockFigures {
            clock: args.timing.clock,
            run: &run,
            realtime_degraded: rt.is_degraded(),
            debug_build,
        },
        drives.policy(),
        None,
    );
    let summary = Summary {
        io: IoSummary {
            fault: io.fault.clone().or(stopped.clone()),
            ..io
        },
        logger_waits: pacer.as_ref().map_or(0, |p| p.waits),
        logger_wait_s: pacer.as_ref().map_or(0.0, |p| p.waited.as_secs_f64()),
        loggers_dropped: pacer.as_ref().map_or(0, |p| p.dropped),
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    tracing::info!(cycles = run.cycles, "clock stopped");
    if let Some(reason) = stopped {
        bail!(reason);
    }
    Ok(())
}

/// The belts of `[[conveyors]]` as their `[conveyors.sim]` describes them (the one rule of
/// `ConveyorSection::simulated_belt`). A conveyor without `[conveyors.sim]` stands still (and
/// says so): its count never moves, as a real belt's whose drive is off.
fn simulated_belts(
    conveyors: &[delta_config::ConveyorSection],
    period_s: f64,
    seed: u64,
) -> Result<Vec<BeltMotion>> {
    conveyors
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if c.sim.is_none() {
                tracing::warn!(
                    conveyor = c.name,
                    "no [conveyors.sim]: the simulated belt stands still"
                );
            }
            c.simulated_belt(i, period_s, seed)
                .with_context(|| format!("[[conveyors]] {} ([conveyors.sim])", c.name))
        })
        .collect()
}
