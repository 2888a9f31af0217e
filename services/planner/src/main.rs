//! `delta-planner`: turns a trajectory into joint setpoints (spec §4.4) and publishes them in
//! chunks ahead of the cycle the controller is at. Not real-time: it stays `lookahead_cycles`
//! ahead, so its own scheduling hiccups never reach the loop.

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_protocol::services::{self, SETPOINTS_READY};
use delta_protocol::{Epoch, Header, JointSetpoint, SETPOINT_CHUNK_LEN, SetpointChunk};
use delta_robot::DeltaKinematics;
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::{Cell, CommonArgs, publish};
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
    let period_s = match args.rate {
        Some(hz) if hz.is_finite() && (100.0..=100_000.0).contains(&hz) => 1.0 / hz,
        Some(hz) => bail!("--rate {hz}: allowed 100 <= rate <= 100000 Hz"),
        None => cfg.cell.control_period_s,
    };
    let trajectory = *cfg.trajectory(&args.trajectory).context("--trajectory")?;
    let kin = DeltaKinematics::new(cfg.robot.geometry);
    let lookahead = cfg.runtime.planner.lookahead_cycles;

    let node = cell.node("planner")?;
    let chunk_pub = services::setpoints(&node, &cell.name)?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("cannot publish on {}: {e:?}", cell.name.plan_setpoints()))?;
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
    let mut current: Option<u64> = None;
    while current.is_none() {
        while let Some(s) = status_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("ctrl/status: {e:?}"))?
        {
            current = Some(s.payload().header.cycle);
        }
        if shutdown::requested() {
            return Ok(());
        }
        std::thread::sleep(TOP_UP_INTERVAL);
    }
    let mut current = current.unwrap_or(0);
    let epoch = Epoch::generate();
    let mut next: u64 = current;
    tracing::info!(trajectory = %args.trajectory, lookahead, "planner running");
    while !shutdown::requested() {
        while let Some(s) = status_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("ctrl/status: {e:?}"))?
        {
            current = current.max(s.payload().header.cycle);
        }
        let mut published = false;
        while next < current + lookahead {
            let mut chunk = SetpointChunk::empty(Header::new(next, monotonic_ns(), epoch), next);
            for (i, point) in chunk.points.iter_mut().enumerate() {
                let k = next + i as u64;
                let r = trajectory
                    .joint_reference(&kin, k as f64 * period_s)
                    .with_context(|| format!("setpoint of cycle {k}"))?;
                *point = JointSetpoint {
                    q: r.q.into(),
                    qdot: r.qdot.into(),
                    qddot: r.qddot.into(),
                };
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
