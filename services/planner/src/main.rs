//! `delta-planner`: turns a motion (a reference path of the configuration, or a pick-and-place
//! job) into joint setpoints (spec §4.4) and publishes them in chunks ahead of the cycle the
//! controller is at. Not real-time: it plans first, then publishes, and stays
//! `lookahead_cycles` ahead, so its own scheduling hiccups never reach the loop.

mod plan;

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_protocol::registry::{CTRL_STATUS, PLAN_SETPOINTS, PLAN_SETPOINTS_READY};
use delta_protocol::services::SETPOINTS_READY;
use delta_protocol::{
    ControllerMode, ControllerStatus, Epoch, Header, SETPOINT_CHUNK_LEN, SetpointChunk,
};
use delta_robot::{DeltaKinematics, DeltaModel};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::AtService;
use delta_service::{Cell, CommonArgs, publish};
use delta_trajectory::{CartesianReference, MotionLimits};
use plan::{Plan, Transfer, TransferBounds, plan_transfer, reference_of};
use serde::Serialize;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(name = "delta-planner", version, about = "delta-rt planner process")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Trajectory from the configuration.
    #[arg(long, default_value = "door")]
    trajectory: String,
    /// A pick-and-place job file (see README, "Jobs") instead of a trajectory: planned and
    /// checked in full before anything is published.
    #[arg(long, value_name = "FILE")]
    job: Option<std::path::PathBuf>,
    /// Cycle rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Hand-over: continue the running planner's stream (same motion, same time base) from
    /// the last cycle it published, so the controller never holds. `deltactl swap-planner` uses it.
    #[arg(long = "continue", conflicts_with = "take_over")]
    continue_stream: bool,
    /// Hand-over to another motion while the robot moves: take the running stream over at a cycle
    /// ahead of the controller with a jerk-limited move from its position, velocity and
    /// acceleration there into this planner's motion. `deltactl swap-planner --job` uses it.
    #[arg(long)]
    take_over: bool,
    /// Start the trajectory a few cycles ahead without the transfer move from the current
    /// reference (the controller refuses it unless the robot already is at the start pose).
    #[arg(long)]
    no_transfer: bool,
}

/// Cycles between the status a planner plans from and its first setpoint.
const LEAD_CYCLES: u64 = 40;
/// How long a planner waits for a controller before giving up.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);
/// A planner whose controller has published nothing for this long ends by itself.
const CELL_GONE: Duration = Duration::from_secs(5);
/// How long a successor waits to see its predecessor's stream.
const HANDOVER_TIMEOUT: Duration = Duration::from_secs(5);
/// How long a planner keeps planning its take-over from newer chunks of the running stream.
const TAKE_OVER_BUDGET: Duration = Duration::from_secs(5);
/// How often the planner tops up its look-ahead.
const TOP_UP_INTERVAL: Duration = Duration::from_millis(1);

/// How this planner's stream begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
enum Start {
    /// A fresh cell: the robot stands at the motion's start.
    Fresh,
    /// `--continue`: the same motion, from where the predecessor's stream ends.
    Continue,
    /// `--take-over`: a transition from the predecessor's moving stream into this motion.
    TakeOver,
    /// A holding cell (its planner died): a transfer from the held reference.
    FromHold,
}

/// `--summary`.
#[derive(Serialize)]
struct Summary {
    motion: String,
    start: Start,
    epoch: String,
    /// The cycle of the motion's t = 0.
    origin: u64,
    /// The first cycle this planner published.
    first_cycle: u64,
    /// Cycles of the transfer or transition before the motion (0: none).
    transfer_cycles: u64,
    /// Cycles published, from `first_cycle`.
    published_through: u64,
}

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("delta-planner: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.rate)?;
    let Motion {
        reference: motion,
        name: motion_name,
        limits: planner_limits,
        payload_kg,
    } = motion(&args, cfg, period_s)?;
    // A transfer may start with the payload on board: its torque is planned with it.
    let model = DeltaModel::new(cfg.robot.geometry, &cfg.robot.mass, payload_kg);
    let kin = DeltaKinematics::new(cfg.robot.geometry);
    let limits = MotionLimits {
        speed_mps: planner_limits.tcp_speed_mps,
        accel_mps2: planner_limits.tcp_accel_mps2,
        jerk_mps3: planner_limits.tcp_jerk_mps3,
    };
    let bounds = TransferBounds {
        geometry: &cfg.robot.geometry,
        limits: &cfg.robot.limits,
        model: &model,
        torque_nm: planner_limits.torque_fraction * cfg.cell.torque_limit_nm,
    };
    let lookahead = cfg.runtime.planner.lookahead_cycles;

    let node = cell.node(delta_service::PLANNER_ROLE)?;
    let chunk_pub = PLAN_SETPOINTS
        .open(&node, &cell.name)?
        .publisher_builder()
        .create()
        .with_context(|| {
            format!(
                "cannot publish on {}. It admits two planners, the running one and its successor \
                 during a hand-over (`deltactl swap-planner`); two are running in cell '{}' (see \
                 `deltactl status`)",
                PLAN_SETPOINTS.name(&cell.name),
                cell.name
            )
        })?;
    let ready = PLAN_SETPOINTS_READY
        .open(&node, &cell.name)?
        .notifier_builder()
        .default_event_id(SETPOINTS_READY)
        .create()
        .at(PLAN_SETPOINTS_READY.leaf)?;
    let status_sub = CTRL_STATUS
        .open(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(256)
        .create()
        .at(CTRL_STATUS.leaf)?;
    let newest = |status: &mut Option<ControllerStatus>| -> Result<()> {
        while let Some(s) = status_sub.receive().at(CTRL_STATUS.leaf)? {
            *status = Some(*s.payload());
        }
        Ok(())
    };

    // Publish only once a controller listens: setpoints have no history.
    let mut status: Option<ControllerStatus> = None;
    let waited = Instant::now();
    while status.is_none() {
        if waited.elapsed() > STARTUP_TIMEOUT {
            bail!(
                "no controller of cell '{}' published a status within {STARTUP_TIMEOUT:?}",
                cell.name
            );
        }
        newest(&mut status)?;
        if shutdown::requested() {
            return Ok(());
        }
        std::thread::sleep(TOP_UP_INTERVAL);
    }
    let mut status = status.expect("a status was received");

    let start = if args.continue_stream {
        Start::Continue
    } else if args.take_over {
        Start::TakeOver
    } else if status.mode() == Ok(ControllerMode::Starting) {
        Start::Fresh
    } else {
        Start::FromHold
    };
    let mut epoch = Epoch::generate();
    let (plan, mut next) = match start {
        Start::Fresh => (
            // The I/O process placed the robot at the motion's start.
            Plan {
                origin: status.header.cycle,
                transfer: None,
                motion,
            },
            status.header.cycle,
        ),
        Start::Continue | Start::TakeOver => {
            // The running stream's time base, end and setpoints, from the predecessor's chunks.
            let seen = newest_chunk(&node, &cell)?;
            if start == Start::Continue {
                tracing::info!(
                    origin = seen.header.cycle,
                    from = seen.end_cycle(),
                    "continuing the running stream"
                );
                (
                    Plan {
                        origin: seen.header.cycle,
                        transfer: None,
                        motion,
                    },
                    seen.end_cycle(),
                )
            } else {
                let mut plan = Plan {
                    origin: 0,
                    transfer: None,
                    motion,
                };
                let mut seen = seen;
                // Not every state of the running stream can be left for the new motion: braking
                // from full speed can carry the robot out of the workspace, and a fast lockstep
                // controller can pass the takeover cycle before the first chunk is in. Either way
                // the take-over is planned again from a newer chunk, until `TAKE_OVER_BUDGET`
                // (longer than a job's round trip, which rests on every station).
                let began = Instant::now();
                let mut attempts = 0;
                loop {
                    attempts += 1;
                    let give_up = began.elapsed() > TAKE_OVER_BUDGET || shutdown::requested();
                    let next =
                        match prepare_take_over(&mut plan, &seen, &kin, &limits, &bounds, period_s)
                        {
                            Ok(next) => next,
                            Err(e) if give_up => {
                                return Err(e.context(format!(
                                    "--take-over: no transition from the running stream within \
                                 {TAKE_OVER_BUDGET:?} ({attempts} attempts)"
                                )));
                            }
                            Err(e) => {
                                tracing::debug!(
                                    "take-over at cycle {} refused: {e:#}",
                                    seen.first_cycle
                                );
                                seen = newer_chunk(&node, &cell, seen.first_cycle)?;
                                continue;
                            }
                        };
                    // The first chunk alone, then wait for the controller's word.
                    let chunk = chunk_of(&plan, &kin, next, epoch, period_s)?;
                    publish(&chunk_pub, &chunk).at(PLAN_SETPOINTS.leaf)?;
                    ready.notify().at(PLAN_SETPOINTS_READY.leaf)?;
                    let waited = Instant::now();
                    let taken = loop {
                        let mut now = Some(status);
                        newest(&mut now)?;
                        status = now.expect("kept");
                        if status.planner_epoch == epoch.raw() {
                            break true;
                        }
                        if status.header.cycle >= next || waited.elapsed() > HANDOVER_TIMEOUT {
                            break false;
                        }
                        std::thread::sleep(Duration::from_micros(200));
                    };
                    if taken {
                        break (plan, next + SETPOINT_CHUNK_LEN as u64);
                    }
                    if give_up {
                        bail!(
                            "--take-over: the controller did not take the transition in \
                             {attempts} attempts (it is at cycle {}, mode code {})",
                            status.header.cycle,
                            status.mode
                        );
                    }
                    epoch = Epoch::generate();
                    seen = newer_chunk(&node, &cell, seen.first_cycle)?;
                }
            }
        }
        Start::FromHold => {
            // Wait until the controller has brought its reference to rest, then move from there
            // to the motion's start.
            let waited = Instant::now();
            while status.mode != ControllerMode::Holding as u8 {
                if waited.elapsed() > HANDOVER_TIMEOUT || shutdown::requested() {
                    bail!(
                        "the controller is not holding (mode code {}): another planner is \
                         running; use --continue or --take-over (deltactl swap-planner) to take over",
                        status.mode
                    );
                }
                std::thread::sleep(TOP_UP_INTERVAL);
                let mut now = Some(status);
                newest(&mut now)?;
                status = now.expect("kept");
            }
            let begin = status.header.cycle + LEAD_CYCLES;
            if args.no_transfer {
                (
                    Plan {
                        origin: begin,
                        transfer: None,
                        motion,
                    },
                    begin,
                )
            } else {
                let held =
                    delta_trajectory::cartesian_state(&kin, &reference_of(&status.reference))
                        .context("the held reference")?;
                let transition =
                    plan_transfer(&held, motion.sample(0.0).p, &limits, &bounds, period_s)
                        .context("planning the transfer from the held reference")?;
                let transfer = Transfer {
                    start: begin,
                    transition,
                };
                tracing::info!(from = ?status.reference.q, cycles = transfer.cycles(period_s), "planning a transfer move from the held reference");
                (
                    Plan {
                        origin: begin + transfer.cycles(period_s),
                        transfer: Some(transfer),
                        motion,
                    },
                    begin,
                )
            }
        }
    };
    let first_cycle = plan.transfer.as_ref().map_or(next, |t| t.start.min(next));
    let transfer_cycles = plan.transfer.as_ref().map_or(0, |t| t.cycles(period_s));
    let mut current = status.header.cycle;
    let mut last_stamp = status.header.stamp_ns;
    let mut last_progress = Instant::now();
    tracing::info!(motion = %motion_name, lookahead, origin = plan.origin, first = next, "planner running");
    while !shutdown::requested() {
        let mut now = Some(status);
        newest(&mut now)?;
        status = now.expect("kept");
        if status.header.cycle > current || status.header.stamp_ns != last_stamp {
            last_stamp = status.header.stamp_ns;
            last_progress = Instant::now();
        } else if last_progress.elapsed() > CELL_GONE {
            tracing::info!("no controller status for {CELL_GONE:?}: the cell stopped");
            break;
        }
        current = current.max(status.header.cycle);
        let mut published = false;
        while next < current + lookahead {
            publish(&chunk_pub, &chunk_of(&plan, &kin, next, epoch, period_s)?)
                .at(PLAN_SETPOINTS.leaf)?;
            next += SETPOINT_CHUNK_LEN as u64;
            published = true;
        }
        if published {
            ready.notify().at(PLAN_SETPOINTS_READY.leaf)?;
        }
        std::thread::sleep(TOP_UP_INTERVAL);
    }
    tracing::info!(published_through = next, "planner stopped");
    if let Some(path) = &args.common.summary {
        delta_service::write_summary(
            path,
            &Summary {
                motion: motion_name,
                start,
                epoch: epoch.to_string(),
                origin: plan.origin,
                first_cycle,
                transfer_cycles,
                published_through: next,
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

/// The chunk of the 32 setpoints from cycle `first`; the header's cycle carries the plan's origin
/// (t = 0 of the motion).
fn chunk_of(
    plan: &Plan,
    kin: &DeltaKinematics,
    first: u64,
    epoch: Epoch,
    period_s: f64,
) -> Result<SetpointChunk> {
    let mut chunk = SetpointChunk::empty(Header::new(plan.origin, monotonic_ns(), epoch), first);
    for (i, point) in chunk.points.iter_mut().enumerate() {
        *point = plan.setpoint(kin, first + i as u64, period_s)?;
    }
    chunk.count = SETPOINT_CHUNK_LEN as u32;
    chunk
        .validate()
        .with_context(|| format!("setpoints from cycle {first}"))?;
    Ok(chunk)
}

/// Plans the take-over of the running stream at the first cycle of its newest chunk `seen`
/// (still about `lookahead_cycles` ahead of the controller): a transition from the predecessor's
/// very state there into the motion, so that the controller sees one continuous stream. Returns
/// the takeover cycle.
fn prepare_take_over(
    plan: &mut Plan,
    seen: &SetpointChunk,
    kin: &DeltaKinematics,
    limits: &MotionLimits,
    bounds: &TransferBounds<'_>,
    period_s: f64,
) -> Result<u64> {
    let takeover = seen.first_cycle;
    let from = delta_trajectory::cartesian_state(kin, &reference_of(&seen.points[0]))
        .context("the running stream's state at the takeover cycle")?;
    let to = plan.motion.sample(0.0).p;
    let transition = plan_transfer(&from, to, limits, bounds, period_s)
        .context("planning the transition into the new motion")?;
    let transfer = Transfer {
        start: takeover,
        transition,
    };
    tracing::info!(
        takeover,
        cycles = transfer.cycles(period_s),
        "taking the running stream over"
    );
    plan.origin = takeover + transfer.cycles(period_s);
    plan.transfer = Some(transfer);
    Ok(takeover)
}

/// The newest chunk of the running stream that starts after cycle `after`.
fn newer_chunk(
    node: &delta_protocol::services::IpcNode,
    cell: &Cell,
    after: u64,
) -> Result<SetpointChunk> {
    loop {
        let c = newest_chunk(node, cell)?;
        if c.first_cycle > after {
            return Ok(c);
        }
        std::thread::sleep(TOP_UP_INTERVAL);
    }
}

/// The newest chunk of the running stream (the predecessor's), waited for up to
/// `HANDOVER_TIMEOUT`.
fn newest_chunk(node: &delta_protocol::services::IpcNode, cell: &Cell) -> Result<SetpointChunk> {
    let chunk_sub = PLAN_SETPOINTS
        .open(node, &cell.name)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .at(PLAN_SETPOINTS.leaf)?;
    let waited = Instant::now();
    loop {
        let mut last = None;
        while let Some(c) = chunk_sub.receive().at(PLAN_SETPOINTS.leaf)? {
            last = Some(*c.payload());
        }
        if let Some(c) = last {
            return Ok(c);
        }
        if waited.elapsed() > HANDOVER_TIMEOUT || shutdown::requested() {
            bail!(
                "no running planner published setpoints within {HANDOVER_TIMEOUT:?}; start a \
                 planner without --continue or --take-over"
            );
        }
        std::thread::sleep(TOP_UP_INTERVAL);
    }
}
