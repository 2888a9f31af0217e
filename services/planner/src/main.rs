//! `delta-planner`: turns a motion (a reference path of the configuration, or a pick-and-place
//! job) into joint setpoints (CONTROL.md §4.4) and publishes them in chunks ahead of the cycle the
//! controller is at. Not real-time: it plans first, then publishes, and stays
//! `lookahead_cycles` ahead, so its own scheduling hiccups never reach the loop.
//!
//! Parse the arguments and plan the motion → open the ports → wait for the controller's first
//! status → begin the stream as the arguments and that status say ([`Start`]) → keep it ahead
//! of the controller until shutdown or the cell stops → write the summary.

mod line;
mod plan;
mod stream;

use anyhow::{Context, Result};
use clap::Parser;
use delta_planner::{Args, Start, Summary};
use delta_robot::DeltaKinematics;
use delta_service::Cell;
use delta_trajectory::{CartesianReference, MotionLimits};
use plan::TransferBounds;
use stream::{Planning, Ports, Stream};

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    delta_service::exit_code("delta-planner", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.rate)?;
    if let Some(path) = &args.job
        && let delta_job::AnyJob::Conveyor(job) = delta_job::AnyJob::load(path, cfg)?
    {
        return run_line(&args, &cell, &job, period_s);
    }
    let Motion {
        reference: motion,
        name: motion_name,
        limits: planner_limits,
        payload_kg,
    } = motion(&args, cfg, period_s)?;
    // A transfer may start with the payload on board: its torque is planned with it.
    let model = cfg.model(payload_kg);
    let planning = Planning {
        kin: DeltaKinematics::new(cfg.robot.geometry),
        limits: MotionLimits {
            speed_mps: planner_limits.tcp_speed_mps,
            accel_mps2: planner_limits.tcp_accel_mps2,
            jerk_mps3: planner_limits.tcp_jerk_mps3,
        },
        bounds: TransferBounds {
            geometry: &cfg.robot.geometry,
            limits: &cfg.robot.limits,
            model: &model,
            torque_nm: planner_limits.torque_fraction * cfg.cell.torque_limit_nm,
        },
        period_s,
    };
    let ports = Ports::open(&cell)?;
    // Publish only once a controller listens: setpoints have no history.
    let Some(mut status) = ports.first_status()? else {
        return Ok(());
    };
    let start = Start::of(&args, &status);
    let mut stream = match start {
        Start::Fresh => Stream::fresh(motion, &status),
        Start::Continue => Stream::continuing(motion, &ports.newest_chunk()?),
        Start::TakeOver => Stream::taking_over(motion, &ports, &planning, &mut status)?,
        Start::FromHold => {
            Stream::from_hold(motion, &ports, &planning, &mut status, args.no_transfer)?
        }
    };
    let first_cycle = stream.first_cycle();
    let transfer_cycles = stream
        .plan
        .transfer
        .as_ref()
        .map_or(0, |t| t.cycles(period_s));
    let lookahead = cfg.runtime.planner.lookahead_cycles;
    tracing::info!(motion = %motion_name, lookahead, origin = stream.plan.origin, first = stream.next, "planner running");
    stream.keep_ahead(&ports, &planning, status, lookahead)?;
    tracing::info!(published_through = stream.next, "planner stopped");
    if let Some(path) = &args.common.summary {
        delta_service::write_summary(
            path,
            &Summary {
                motion: motion_name,
                start,
                epoch: stream.epoch.to_string(),
                origin: stream.plan.origin,
                first_cycle,
                transfer_cycles,
                published_through: stream.next,
                conveyor: None,
            },
        )?;
    }
    Ok(())
}

/// What the planner publishes after its transfer, and the limits its moves keep.
struct Motion {
    reference: Box<dyn CartesianReference>,
    /// For the logs and the summary: the trajectory's name, or `job:<name>`.
    name: String,
    /// The job's limits, or the cell's `[planner]` defaults for a trajectory.
    limits: delta_config::PlannerLimits,
    payload_kg: f64,
}

fn motion(args: &Args, cfg: &delta_config::CellConfig, period_s: f64) -> Result<Motion> {
    match &args.job {
        Some(path) => {
            let job = delta_job::Job::load(path, cfg)?;
            let plan = job.plan(cfg, period_s)?;
            tracing::info!(
                job = %job.name,
                cycle_time_s = plan.cycle_time_s(),
                "job planned"
            );
            Ok(Motion {
                reference: Box::new(plan),
                name: format!("job:{}", job.name),
                limits: job.limits,
                payload_kg: job.payload_kg,
            })
        }
        None => {
            let trajectory = *cfg.trajectory(&args.trajectory).context("--trajectory")?;
            Ok(Motion {
                reference: Box::new(trajectory),
                name: args.trajectory.clone(),
                limits: cfg.runtime.planner.limits,
                payload_kg: 0.0,
            })
        }
    }
}

/// A conveyor job: picks planned as the items come, from the belt as measured ([`line`]).
fn run_line(args: &Args, cell: &Cell, job: &delta_job::ConveyorJob, period_s: f64) -> Result<()> {
    let ports = Ports::open(cell)?;
    let line_ports = line::LinePorts::open(&ports, cell)?;
    let Some(status) = ports.first_status()? else {
        return Ok(());
    };
    let start = Start::of(args, &status);
    if start != Start::Fresh {
        anyhow::bail!(
            "conveyor job {}: a conveyor job starts a fresh stream only (the controller is in \
             mode code {}; --continue, --take-over and a restart from a hold are for station \
             jobs and trajectories)",
            job.name,
            status.mode
        );
    }
    let mut stream = line::LineStream::fresh(job, cell, &status, period_s)?;
    let kin = DeltaKinematics::new(cell.config.robot.geometry);
    let lookahead = cell.config.runtime.planner.lookahead_cycles;
    tracing::info!(job = %job.name, lookahead, origin = stream.origin, "planner running a conveyor job");
    stream.keep_ahead(&ports, &line_ports, &kin, status, lookahead)?;
    let line = stream.summary();
    tracing::info!(
        published_through = stream.next,
        seen = line.account.items_seen,
        picked = line.account.items_picked,
        passed = line.account.items_passed,
        "planner stopped"
    );
    if let Some(path) = &args.common.summary {
        delta_service::write_summary(
            path,
            &Summary {
                motion: format!("job:{}", job.name),
                start,
                epoch: stream.epoch.to_string(),
                origin: stream.origin,
                first_cycle: stream.origin,
                transfer_cycles: 0,
                published_through: stream.next,
                conveyor: Some(line),
            },
        )?;
    }
    Ok(())
}
