//! `delta-bridge`: takes a cell onto a Zenoh network, as one more observer of its shared memory.
//!
//! - It subscribes like the logger: every `[bridge].poll_interval_s` it drains the services of
//!   `[bridge.publish]` (safe overflow: a bridge that stalls loses its oldest samples, counted in
//!   `gaps`, and never slows a publisher), and publishes every Nth cycle of each (every Nth chunk
//!   of the setpoints) on `delta/<cell>/<service>`, in the logger's JSON (`delta_fleet` documents
//!   the keys and the encoding). A slow network holds only the bridge's sender thread: the drain
//!   hands samples over through a bounded queue (`outbox`) and drops, counted, what it refuses.
//! - It declares the liveliness token `delta/<cell>/alive` while it runs, and a queryable per
//!   published service answering its JSON Schema (`delta/<cell>/schema/<service>`).
//! - It answers `delta/<cell>/job` (see `job`): with `[bridge].accept_jobs = true` a job is
//!   validated and handed to the planner exactly as `deltactl swap-planner --job` does it;
//!   otherwise every job is refused, with that reason.
//! - With `[bridge].vision_input = true` it takes a real vision system's detections, JSON on
//!   `delta/<cell>/vision/detections`, checks each (`delta_bridge::vision`: the schema, the
//!   refusals by reason) and publishes the good ones on the cell's `vision/items`
//!   (`vision_input`).
//! - With `--pace` it asks a lockstep clock started with `--pace-logger` to wait for it, like
//!   `delta-logger --pace` (it reports on `log/status` the cycle through which every per-cycle
//!   service is on the network), so a lockstep run is published whole.
//!
//! Not real-time: no pinning, no SCHED_FIFO, it sleeps between drains. It stops on SIGINT or
//! SIGTERM, and writes its summary (`--summary`).

mod job;
mod outbox;
mod port;
mod vision_input;

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_bridge::{Args, PortSummary, Summary};
use delta_fleet::zenoh::Wait;
use delta_fleet::{Endpoint, SessionOptions};
use delta_logger::json::Channel;
use delta_protocol::services::MAX_LOGGERS;
use delta_protocol::{Epoch, Header, LoggerState, LoggerStatus};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::{Cell, publish, write_summary};
use std::collections::BTreeMap;
use std::time::Duration;

const FLUSH_TIMEOUT: Duration = Duration::from_secs(10);

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    delta_service::exit_code("delta-bridge", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let Some(section) = cell.config.bridge.clone() else {
        bail!(
            "{}: no [bridge] section: delta-bridge needs one (see config/delta-rt.toml)",
            cell.config_path.display()
        );
    };
    let mut options = SessionOptions::from_config(&section, &args.listen, &args.connect)?;
    options.config_file = args.zenoh_config.clone();
    let node = cell.node(delta_service::Role::Bridge)?;
    let name = cell.name.clone();

    let session = delta_fleet::open_session(&options)?;
    let mut ports: Vec<Box<dyn port::Bridged>> = Vec::new();
    let mut outbox = outbox::OutboxBuilder::new(outbox::OUTBOX_SAMPLES);
    for channel in Channel::ALL {
        if let Some(&decimation) = section.publish.get(channel.leaf()) {
            ports.push(port::open(
                &node,
                &name,
                &session,
                &mut outbox,
                channel,
                decimation,
            )?);
        }
    }
    let outbox = outbox.start().context("starting the Zenoh sender thread")?;
    if ports.is_empty() {
        tracing::warn!("[bridge.publish] lists no service: only liveliness and jobs");
    }
    let alive = session
        .liveliness()
        .declare_token(delta_fleet::alive_key(&name))
        .wait()
        .map_err(|e| anyhow::anyhow!("liveliness token {}: {e}", delta_fleet::alive_key(&name)))?;
    let jobs = job::JobDesk::declare(
        &session,
        &cell,
        &args.common,
        args.jobs_dir.clone(),
        section.accept_jobs,
    )?;

    let pacing = match args.pace {
        true => Some(
            delta_protocol::registry::LOG_STATUS
                .open(&node, &name)?
                .publisher_builder()
                .create()
                .with_context(|| {
                    format!(
                        "cannot publish on {}: at most {MAX_LOGGERS} pacing observers per cell",
                        delta_protocol::registry::LOG_STATUS.name(&name)
                    )
                })?,
        ),
        false => None,
    };
    let epoch = Epoch::generate();
    let mut vision = match section.vision_input {
        true => Some(vision_input::VisionInput::declare(
            &session,
            &node,
            &name,
            cell.config
                .conveyors
                .iter()
                .map(|c| c.name.clone())
                .collect(),
            epoch,
        )?),
        false => None,
    };
    let mut status = LoggerStatus::new(Header::new(0, monotonic_ns(), epoch), args.pace);
    if let Some(p) = &pacing {
        publish(p, &status)?;
    }
    if let Some(ready) = &args.ready_file {
        let tmp = ready.with_extension("tmp");
        std::fs::write(&tmp, "ready\n")
            .and_then(|()| std::fs::rename(&tmp, ready))
            .with_context(|| format!("--ready-file {}", ready.display()))?;
    }
    tracing::info!(
        cell = %name,
        zid = %session.zid(),
        listen = ?options.listen.iter().map(Endpoint::as_str).collect::<Vec<_>>(),
        connect = ?options.connect.iter().map(Endpoint::as_str).collect::<Vec<_>>(),
        services = ?ports.iter().map(|p| p.leaf()).collect::<Vec<_>>(),
        accept_jobs = section.accept_jobs,
        vision_input = section.vision_input,
        "bridge up"
    );

    let poll = Duration::from_secs_f64(section.poll_interval_s);
    let mut rounds: u64 = 0;
    let mut closing = false;
    let mut stopped_by = String::new();
    loop {
        rounds += 1;
        // Detections first: what the vision input publishes is bridged in the same round.
        if let Some(v) = &mut vision {
            v.drain()?;
        }
        for p in &mut ports {
            p.drain()?;
        }
        if let Some(publisher) = &pacing {
            // The slowest per-cycle service, counted to what is on the network.
            status.drained_cycle = ports
                .iter()
                .filter(|p| p.channel().per_cycle())
                .map(|p| p.pace_cycle())
                .try_fold(u64::MAX, |min, c| c.map(|c| min.min(c)))
                .unwrap_or(u64::MAX);
            for p in &ports {
                status.channels[p.channel().index()] = p.account().status();
            }
            status.header = Header::new(rounds, monotonic_ns(), epoch);
            if closing {
                status.state = LoggerState::Closing as u8;
            }
            publish(publisher, &status)?;
        }
        if closing {
            break;
        }
        if shutdown::requested() {
            stopped_by = shutdown::cause();
            closing = true;
            continue;
        }
        std::thread::sleep(poll);
    }

    // What is queued goes out before the summary counts it.
    for p in &mut ports {
        p.close();
    }
    let flushed = outbox.finish(FLUSH_TIMEOUT);
    if !flushed {
        tracing::warn!("the network took not everything queued within {FLUSH_TIMEOUT:?}");
    }
    let services: BTreeMap<String, PortSummary> = ports
        .iter()
        .map(|p| (p.channel().service(&name), p.summary()))
        .collect();
    let gaps = services.values().map(|s| s.account.gaps).sum();
    let dropped = services.values().map(|s| s.dropped).sum();
    tracing::info!(gaps, dropped, flushed, stopped_by, "bridge stopped");
    let summary = Summary {
        cell: name.to_string(),
        listen: options.listen.iter().map(ToString::to_string).collect(),
        connect: options.connect.iter().map(ToString::to_string).collect(),
        services,
        gaps,
        dropped,
        flushed,
        rounds,
        jobs: jobs.counts(),
        vision_forwarded: vision.as_ref().map_or(0, |v| v.forwarded()),
        vision_refused: vision.as_ref().map(|v| v.refused()).unwrap_or_default(),
        vision_dropped: vision.as_ref().map_or(0, |v| v.dropped()),
        stopped_by,
    };
    // Every declaration goes before the session closes.
    drop((ports, jobs, alive, vision));
    if let Err(e) = session.close().wait() {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    Ok(())
}
