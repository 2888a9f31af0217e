//! `deltactl status`: the cell as it is now. Its processes (alive or dead), its services with
//! their publishers and subscribers, and the controller's and I/O process's newest status.

use anyhow::Result;
use clap::Args;
use delta_protocol::registry::{
    CTRL_STATUS, CTRL_TORQUE, IO_STATE, IO_STATUS, PLAN_SETPOINTS, Payload, PubSub, SERVICES,
    ServiceKind, VISION_ITEMS, VISION_STATUS,
};
use delta_protocol::services::{self, IpcNode};
use delta_protocol::{FaultRecord, MachineVerdict, WatchdogState};
use delta_service::AtService;
use delta_service::{Cell, DeadNodeCleanup, NodeEntry, remove_dead_nodes};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct StatusArgs {
    /// One JSON object instead of the text.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    target: crate::cell::CellTarget,
    /// Keep attached and report every SECONDS until Ctrl-C (a live subscriber of the cell).
    #[arg(long, value_name = "SECONDS")]
    watch: Option<f64>,
    /// The cells behind the bridge (or router) at this Zenoh endpoint (tcp/HOST:PORT) instead of
    /// this machine's: --cell NAME, or every cell seen.
    #[arg(long, value_name = "ENDPOINT")]
    zenoh: Option<delta_fleet::Endpoint>,
}

/// How long to wait for the newest status samples (they come every cycle while the cell runs).
const SAMPLE_WAIT: Duration = Duration::from_millis(300);

#[derive(Serialize)]
struct ServiceReport {
    name: String,
    publishers: usize,
    subscribers: usize,
}

#[derive(Serialize)]
struct ControllerReport {
    cycle: u64,
    law: String,
    mode: String,
    deadline_misses: u64,
    consecutive_misses: u32,
    planner_epoch: String,
    planner_verdict: String,
    setpoints_end: u64,
    /// The controller's machine check at start: a [`MachineVerdict::text`].
    machine: &'static str,
    fault: Option<String>,
}

#[derive(Serialize)]
struct IoReport {
    cycle: u64,
    clock: String,
    watchdog: String,
    overruns: u64,
    cycles_without_torque: u32,
    fault: Option<String>,
}

/// A dead node whose remains this status removed.
#[derive(Serialize)]
struct RemovedReport {
    /// Empty when iceoryx2 could not read the name (the node's details were gone).
    name: String,
    /// Its role, for a node of this cell.
    role: Option<String>,
    pid: i32,
    /// `null`: removed; else why iceoryx2 could not remove it (it stays listed).
    failure: Option<String>,
}

#[derive(Serialize)]
struct StatusReport {
    cell: String,
    ipc_root: PathBuf,
    ipc_prefix: String,
    /// The dead nodes found in the cell's iceoryx2 world before listing (of any cell of its
    /// root path and prefix), removed unless `failure` says otherwise.
    removed: Vec<RemovedReport>,
    /// The cell's processes (nodes named `<role>.<cell>`), without this status's own.
    processes: Vec<NodeEntry>,
    services: Vec<ServiceReport>,
    controller: Option<ControllerReport>,
    io: Option<IoReport>,
}

fn fault_text(f: &FaultRecord) -> Option<String> {
    f.is_fault().then(|| f.to_string())
}

pub fn run(config_path: &Path, args: &StatusArgs) -> Result<ExitCode> {
    if let Some(endpoint) = &args.zenoh {
        return remote(endpoint, args);
    }
    let common = args.target.common(config_path);
    let cell = Cell::open(&common)?;
    // Before this status's node exists: its creation would remove them without a word.
    let mut cleanup = Some(remove_dead_nodes(&cell.ipc)?);
    let node = cell.node(delta_service::Role::Status)?;
    let interval = match args.watch {
        None => None,
        Some(s) if s.is_finite() && (0.05..=3600.0).contains(&s) => {
            Some(Duration::from_secs_f64(s))
        }
        Some(s) => anyhow::bail!("--watch {s}: allowed 0.05 <= seconds <= 3600"),
    };
    loop {
        let cleanup = match cleanup.take() {
            Some(c) => c,
            None => remove_dead_nodes(&cell.ipc)?,
        };
        let report = report(&cell, &node, cleanup)?;
        if args.json {
            println!("{}", serde_json::to_string(&report)?);
        } else {
            print(&report);
        }
        let Some(every) = interval else { break };
        let until = Instant::now() + every;
        while Instant::now() < until {
            if delta_rt_support::shutdown::requested() {
                return Ok(ExitCode::SUCCESS);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if !args.json {
            println!();
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn report(cell: &Cell, node: &IpcNode, cleanup: DeadNodeCleanup) -> Result<StatusReport> {
    let own = std::process::id() as i32;
    let processes: Vec<NodeEntry> = cell.nodes()?.into_iter().filter(|n| n.pid != own).collect();
    let removed_report = |n: delta_service::RemovedNode, failure| RemovedReport {
        role: cell.name.role_of(&n.name).map(str::to_string),
        name: n.name,
        pid: n.pid,
        failure,
    };
    let removed = cleanup
        .removed
        .into_iter()
        .map(|n| removed_report(n, None))
        .chain(
            cleanup
                .failed
                .into_iter()
                .map(|(n, why)| removed_report(n, Some(why))),
        )
        .collect();
    let services = service_counts(node, cell)?;
    let controller = newest(node, cell, &CTRL_STATUS)?.map(|s| ControllerReport {
        cycle: s.header.cycle,
        law: s.law().map_or("unknown".into(), |l| format!("{l:?}")),
        mode: s
            .mode()
            .map_or(format!("unknown ({})", s.mode), |m| format!("{m:?}")),
        deadline_misses: s.deadline_misses,
        consecutive_misses: s.consecutive_misses,
        planner_epoch: format!("{:#x}", s.planner_epoch),
        planner_verdict: s
            .planner_verdict()
            .map_or("unknown".into(), |v| format!("{v:?}")),
        setpoints_end: s.setpoints_end,
        machine: s.machine_verdict().map_or("unknown", MachineVerdict::text),
        fault: fault_text(&s.fault),
    });
    let io = newest(node, cell, &IO_STATUS)?.map(|s| IoReport {
        cycle: s.header.cycle,
        clock: s.clock().map_or("unknown".into(), |c| format!("{c:?}")),
        watchdog: s
            .watchdog()
            .map_or("unknown".into(), |w: WatchdogState| format!("{w:?}")),
        overruns: s.overruns,
        cycles_without_torque: s.cycles_without_torque,
        fault: fault_text(&s.fault),
    });
    Ok(StatusReport {
        cell: cell.name.to_string(),
        ipc_root: cell.config.runtime.ipc.root_path.clone(),
        ipc_prefix: cell.config.runtime.ipc.prefix.clone(),
        removed,
        processes,
        services,
        controller,
        io,
    })
}

/// The newest sample of a status service, waiting briefly for its history.
fn newest<T: Payload>(node: &IpcNode, cell: &Cell, spec: &PubSub<T>) -> Result<Option<T>> {
    let sub = spec
        .open(node, &cell.name)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .at(spec.leaf)?;
    let start = Instant::now();
    let mut last = None;
    while start.elapsed() < SAMPLE_WAIT {
        while let Some(s) = sub.receive().at(spec.leaf)? {
            last = Some(*s.payload());
        }
        if last.is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(last)
}

/// The publishers and subscribers of a data service (opened, created if absent).
fn data_ports<T: Payload>(node: &IpcNode, cell: &Cell, spec: &PubSub<T>) -> Result<ServiceReport> {
    use iceoryx2::prelude::PortFactory;
    let s = spec.open(node, &cell.name)?;
    Ok(ServiceReport {
        name: spec.name(&cell.name),
        publishers: s.dynamic_config().number_of_publishers(),
        subscribers: s.dynamic_config().number_of_subscribers(),
    })
}

fn service_counts(node: &IpcNode, cell: &Cell) -> Result<Vec<ServiceReport>> {
    use iceoryx2::prelude::PortFactory;
    let mut out = vec![
        data_ports(node, cell, &IO_STATE)?,
        data_ports(node, cell, &CTRL_TORQUE)?,
        data_ports(node, cell, &PLAN_SETPOINTS)?,
        data_ports(node, cell, &CTRL_STATUS)?,
        data_ports(node, cell, &IO_STATUS)?,
        data_ports(node, cell, &VISION_ITEMS)?,
        data_ports(node, cell, &VISION_STATUS)?,
    ];
    // Every event service of the registry, as notifiers and listeners.
    for entry in &SERVICES {
        let ServiceKind::Event { qos, .. } = entry.kind else {
            continue;
        };
        let name = entry.name(&cell.name);
        let e = services::open_event(node, &name, &qos)?;
        out.push(ServiceReport {
            name,
            publishers: e.dynamic_config().number_of_notifiers(),
            subscribers: e.dynamic_config().number_of_listeners(),
        });
    }
    Ok(out)
}

fn print(r: &StatusReport) {
    println!(
        "cell {} (iceoryx2 root {}, prefix {})",
        r.cell,
        r.ipc_root.display(),
        r.ipc_prefix
    );
    for d in &r.removed {
        let who = match (&d.role, d.name.as_str()) {
            (Some(role), _) => role.clone(),
            (None, "") => "a process that left no name".into(),
            (None, name) => name.to_string(),
        };
        match &d.failure {
            None => println!(
                "removed: {who} (pid {}), killed without cleaning up: its remains are gone",
                d.pid
            ),
            Some(why) => println!("cannot remove: {who} (pid {}), dead: {why}", d.pid),
        }
    }
    println!("processes:");
    if r.processes.is_empty() {
        println!("  none");
    }
    for p in &r.processes {
        let note = if p.state == delta_service::NodeLiveness::Dead {
            " (killed without cleaning up; removed by the next `deltactl status` or start)"
        } else {
            ""
        };
        println!(
            "  {:<24} pid {:<8} {}{note}",
            p.role.as_deref().unwrap_or(&p.name),
            p.pid,
            p.state
        );
    }
    println!("services:{:>36}{:>13}", "publishers", "subscribers");
    for s in &r.services {
        println!("  {:<36}{:>8}{:>13}", s.name, s.publishers, s.subscribers);
    }
    match &r.controller {
        Some(c) => println!(
            "controller: cycle {}, {} {}, deadline misses {} ({} in a row), planner {} ({}), setpoints to cycle {}, machine {}, fault {}",
            c.cycle,
            c.law,
            c.mode,
            c.deadline_misses,
            c.consecutive_misses,
            c.planner_epoch,
            c.planner_verdict,
            c.setpoints_end,
            c.machine,
            c.fault.as_deref().unwrap_or("none")
        ),
        None => println!("controller: no status (not running)"),
    }
    match &r.io {
        Some(i) => println!(
            "I/O: cycle {}, {} clock, watchdog {}, overruns {}, cycles without torque {}, fault {}",
            i.cycle,
            i.clock,
            i.watchdog,
            i.overruns,
            i.cycles_without_torque,
            i.fault.as_deref().unwrap_or("none")
        ),
        None => println!("I/O: no status (not running)"),
    }
}

/// How long `--zenoh` waits for the cells' controller and I/O status.
const REMOTE_WAIT: Duration = Duration::from_secs(3);

#[derive(Serialize)]
struct RemoteCell {
    cell: String,
    /// Whether the cell's bridge holds its liveliness token.
    alive: bool,
    /// The newest `ctrl/status` and `io/status`, in the logger's JSON.
    controller: Option<serde_json::Value>,
    io: Option<serde_json::Value>,
}

/// `--zenoh`: the cells a bridge or router knows of, with their newest status.
fn remote(endpoint: &delta_fleet::Endpoint, args: &StatusArgs) -> Result<ExitCode> {
    if args.watch.is_some() {
        anyhow::bail!("--watch: not with --zenoh (use delta-monitor --zenoh --json)");
    }
    let cells = match &args.target.cell {
        Some(c) => c.parse()?,
        None => delta_fleet::CellSelector::All,
    };
    let session = delta_fleet::open_observer(endpoint)?;
    let watcher = delta_fleet::watch::Watcher::start(&session, &cells)?;
    let until = Instant::now() + REMOTE_WAIT;
    let settled = |v: &[delta_fleet::watch::CellView]| {
        !v.is_empty()
            && v.iter().all(|c| {
                !c.alive
                    || (c.latest(CTRL_STATUS.leaf).is_some() && c.latest(IO_STATUS.leaf).is_some())
            })
    };
    while !settled(&watcher.cells()) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    let report: Vec<RemoteCell> = watcher
        .cells()
        .into_iter()
        .map(|c| RemoteCell {
            controller: c.latest(CTRL_STATUS.leaf).cloned(),
            io: c.latest(IO_STATUS.leaf).cloned(),
            alive: c.alive,
            cell: c.cell,
        })
        .collect();
    drop(watcher);
    use delta_fleet::zenoh::Wait;
    let _ = session.close().wait();
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(ExitCode::SUCCESS);
    }
    if report.is_empty() {
        println!("no cell seen at {endpoint} within {REMOTE_WAIT:?}");
    }
    for c in &report {
        let text = |v: &Option<serde_json::Value>, key: &str| {
            v.as_ref()
                .map(|v| v[key].to_string().trim_matches('"').to_string())
                .unwrap_or_else(|| "-".into())
        };
        let cycle = |v: &Option<serde_json::Value>| {
            v.as_ref()
                .map(|v| v["header"]["cycle"].to_string())
                .unwrap_or_else(|| "-".into())
        };
        println!(
            "cell {}: bridge {}",
            c.cell,
            if c.alive { "alive" } else { "gone" }
        );
        println!(
            "  controller: cycle {} {} {}, deadline misses {}, machine {}, fault {}",
            cycle(&c.controller),
            text(&c.controller, "law"),
            text(&c.controller, "mode"),
            text(&c.controller, "deadline_misses"),
            // As the local status says it.
            c.controller.as_ref().map_or("-", |v| {
                v["machine_verdict_code"]
                    .as_u64()
                    .and_then(|k| u8::try_from(k).ok())
                    .and_then(MachineVerdict::from_code)
                    .map_or("unknown", MachineVerdict::text)
            }),
            c.controller
                .as_ref()
                .map_or("-".into(), |v| v["fault"]["code"]
                    .to_string()
                    .trim_matches('"')
                    .to_string())
        );
        println!(
            "  I/O: cycle {} {} watchdog {}, fault {}",
            cycle(&c.io),
            text(&c.io, "clock"),
            text(&c.io, "watchdog"),
            c.io.as_ref().map_or("-".into(), |v| v["fault"]["code"]
                .to_string()
                .trim_matches('"')
                .to_string())
        );
    }
    Ok(ExitCode::SUCCESS)
}
