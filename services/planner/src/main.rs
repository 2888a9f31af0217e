//! `delta-planner`: turns a trajectory into joint setpoints (spec §4.4) and publishes them in
//! chunks ahead of the cycle the controller is at. Not real-time: it stays `lookahead_cycles`
//! ahead, so its own scheduling hiccups never reach the loop.

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_protocol::services::{self, SETPOINTS_READY};
use delta_protocol::{
    ControllerMode, ControllerStatus, Epoch, Header, JointSetpoint, SETPOINT_CHUNK_LEN,
    SetpointChunk,
};
use delta_robot::{DeltaKinematics, Vector3};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::{Cell, CommonArgs, publish};
use delta_trajectory::Trajectory;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(name = "delta-planner", version, about = "delta-rt planner process")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Trajectory from the configuration.
    #[arg(long, default_value = "door")]
    trajectory: String,
    /// Cycle rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Hand-over: continue the running planner's stream (same trajectory, same time base) from
    /// the last cycle it published, so the controller never holds. `deltactl swap-planner` uses it.
    #[arg(long = "continue")]
    continue_stream: bool,
    /// Start the trajectory a few cycles ahead without the transfer move from the current
    /// reference (the controller refuses it unless the robot already is at the start pose).
    #[arg(long)]
    no_transfer: bool,
}

/// Cycles between the status a planner plans from and its first setpoint.
const LEAD_CYCLES: u64 = 40;
/// Peak joint speed of the transfer move from the current reference to the trajectory's start.
const TRANSFER_SPEED_RADPS: f64 = 1.0;
/// Shortest transfer move [s].
const TRANSFER_MIN_S: f64 = 0.5;
/// How long a planner waits for a controller before giving up.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);
/// A planner whose controller has published nothing for this long ends by itself.
const CELL_GONE: Duration = Duration::from_secs(5);
/// How long a successor waits to see its predecessor's stream.
const HANDOVER_TIMEOUT: Duration = Duration::from_secs(5);

/// What the planner publishes: an optional transfer move in joint space from where the
/// controller's reference is to the trajectory's start, then the trajectory, whose t = 0 is cycle
/// `origin`. The origin travels in every chunk's header, so a successor can continue the stream.
struct Plan {
    origin: u64,
    transfer: Option<Transfer>,
}

struct Transfer {
    from: Vector3<f64>,
    to: Vector3<f64>,
    start: u64,
    cycles: u64,
}

impl Plan {
    fn setpoint(
        &self,
        trajectory: &Trajectory,
        kin: &DeltaKinematics,
        k: u64,
        period_s: f64,
    ) -> Result<JointSetpoint> {
        if let Some(t) = self.transfer.as_ref().filter(|_| k < self.origin) {
            let dur = t.cycles as f64 * period_s;
            let (s, ds, dds) = delta_trajectory::smoothstep::transition(
                (k.saturating_sub(t.start)) as f64 * period_s,
                0.0,
                dur,
            );
            let span = t.to - t.from;
            return Ok(JointSetpoint {
                q: (t.from + span * s).into(),
                qdot: (span * ds).into(),
                qddot: (span * dds).into(),
            });
        }
        let r = trajectory
            .joint_reference(kin, k.saturating_sub(self.origin) as f64 * period_s)
            .with_context(|| format!("setpoint of cycle {k}"))?;
        Ok(JointSetpoint {
            q: r.q.into(),
            qdot: r.qdot.into(),
            qddot: r.qddot.into(),
        })
    }
}

/// How often the planner tops up its look-ahead.
const TOP_UP_INTERVAL: Duration = Duration::from_millis(1);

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
    let trajectory = *cfg.trajectory(&args.trajectory).context("--trajectory")?;
    let kin = DeltaKinematics::new(cfg.robot.geometry);
    let lookahead = cfg.runtime.planner.lookahead_cycles;

    let node = cell.node("planner")?;
    let chunk_pub = services::setpoints(&node, &cell.name)?
        .publisher_builder()
        .create()
        .map_err(|e| {
            anyhow::anyhow!(
                "cannot publish on {}: {e:?}. It admits two planners, the running one and its \
                 successor during a hand-over (`deltactl swap-planner`); two are running in cell \
                 '{}' (see `deltactl status`)",
                cell.name.plan_setpoints(),
                cell.name
            )
        })?;
    let ready = services::setpoints_ready(&node, &cell.name)?
        .notifier_builder()
        .default_event_id(SETPOINTS_READY)
        .create()
        .map_err(|e| anyhow::anyhow!("plan/setpoints_ready notifier: {e:?}"))?;
    let status_sub = services::controller_status(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(256)
        .create()
        .map_err(|e| anyhow::anyhow!("ctrl/status subscriber: {e:?}"))?;

    // Publish only once a controller listens: setpoints have no history.
    let mut status: Option<ControllerStatus> = None;
    let waited = std::time::Instant::now();
    while status.is_none() {
        if waited.elapsed() > STARTUP_TIMEOUT {
            bail!(
                "no controller of cell '{}' published a status within {STARTUP_TIMEOUT:?}",
                cell.name
            );
        }
        while let Some(s) = status_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("ctrl/status: {e:?}"))?
        {
            status = Some(*s.payload());
        }
        if shutdown::requested() {
            return Ok(());
        }
        std::thread::sleep(TOP_UP_INTERVAL);
    }
    let mut status = status.expect("a status was received");
    let newest = |status: &mut ControllerStatus| -> Result<()> {
        while let Some(s) = status_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("ctrl/status: {e:?}"))?
        {
            *status = *s.payload();
        }
        Ok(())
    };
    let start_pose = trajectory
        .joint_reference(&kin, 0.0)
        .context("start pose of the trajectory")?;
    let (plan, mut next) = if args.continue_stream {
        // Learn the running stream's time base and end from the predecessor's own chunks.
        let chunk_sub = services::setpoints(&node, &cell.name)?
            .subscriber_builder()
            .buffer_size(16)
            .create()
            .map_err(|e| anyhow::anyhow!("plan/setpoints subscriber: {e:?}"))?;
        let waited = std::time::Instant::now();
        let seen = loop {
            let mut last = None;
            while let Some(c) = chunk_sub
                .receive()
                .map_err(|e| anyhow::anyhow!("plan/setpoints: {e:?}"))?
            {
                last = Some(*c.payload());
            }
            if let Some(c) = last {
                break c;
            }
            if waited.elapsed() > HANDOVER_TIMEOUT || shutdown::requested() {
                bail!(
                    "--continue: no running planner published setpoints within {HANDOVER_TIMEOUT:?}; start a planner without --continue"
                );
            }
            std::thread::sleep(TOP_UP_INTERVAL);
        };
        tracing::info!(
            origin = seen.header.cycle,
            from = seen.end_cycle(),
            "continuing the running stream"
        );
        (
            Plan {
                origin: seen.header.cycle,
                transfer: None,
            },
            seen.end_cycle(),
        )
    } else if status.mode == ControllerMode::Starting as u8 {
        // A fresh cell: the robot stands at the trajectory's start (the I/O process put it there).
        (
            Plan {
                origin: status.header.cycle,
                transfer: None,
            },
            status.header.cycle,
        )
    } else {
        // A running cell: wait until the controller has brought its reference to rest, then move
        // from there to the trajectory's start.
        let waited = std::time::Instant::now();
        while status.mode != ControllerMode::Holding as u8 {
            if waited.elapsed() > HANDOVER_TIMEOUT || shutdown::requested() {
                bail!(
                    "the controller is not holding (mode code {}): another planner is running; use --continue (deltactl swap-planner) to take over",
                    status.mode
                );
            }
            std::thread::sleep(TOP_UP_INTERVAL);
            newest(&mut status)?;
        }
        let begin = status.header.cycle + LEAD_CYCLES;
        let from = Vector3::from(status.reference.q);
        if args.no_transfer {
            (
                Plan {
                    origin: begin,
                    transfer: None,
                },
                begin,
            )
        } else {
            let distance = (start_pose.q - from).amax();
            let secs = (1.875 * distance / TRANSFER_SPEED_RADPS).max(TRANSFER_MIN_S);
            let cycles = (secs / period_s).ceil() as u64;
            tracing::info!(from = ?status.reference.q, cycles, "planning a transfer move from the current reference");
            (
                Plan {
                    origin: begin + cycles,
                    transfer: Some(Transfer {
                        from,
                        to: start_pose.q,
                        start: begin,
                        cycles,
                    }),
                },
                begin,
            )
        }
    };
    let mut current = status.header.cycle;
    let mut last_stamp = status.header.stamp_ns;
    let mut last_progress = std::time::Instant::now();
    let epoch = Epoch::generate();
    tracing::info!(trajectory = %args.trajectory, lookahead, origin = plan.origin, first = next, "planner running");
    while !shutdown::requested() {
        newest(&mut status)?;
        if status.header.cycle > current || status.header.stamp_ns != last_stamp {
            last_stamp = status.header.stamp_ns;
            last_progress = std::time::Instant::now();
        } else if last_progress.elapsed() > CELL_GONE {
            tracing::info!("no controller status for {CELL_GONE:?}: the cell stopped");
            break;
        }
        current = current.max(status.header.cycle);
        let mut published = false;
        while next < current + lookahead {
            // The header's cycle carries the plan's origin (t = 0 of the trajectory).
            let mut chunk =
                SetpointChunk::empty(Header::new(plan.origin, monotonic_ns(), epoch), next);
            for (i, point) in chunk.points.iter_mut().enumerate() {
                *point = plan.setpoint(&trajectory, &kin, next + i as u64, period_s)?;
            }
            chunk.count = SETPOINT_CHUNK_LEN as u32;
            chunk
                .validate()
                .with_context(|| format!("setpoints from cycle {next}"))?;
            publish(&chunk_pub, &chunk)?;
            next += SETPOINT_CHUNK_LEN as u64;
            published = true;
        }
        if published {
            ready
                .notify()
                .map_err(|e| anyhow::anyhow!("plan/setpoints_ready notify: {e:?}"))?;
        }
        std::thread::sleep(TOP_UP_INTERVAL);
    }
    tracing::info!(published_through = next, "planner stopped");
    Ok(())
}
