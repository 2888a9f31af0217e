//! Raw iceoryx2 ping-pong: the transport floor of a cell. Two processes (this binary re-executed
//! with its hidden `role` subcommand), each pinned to a core with SCHED_FIFO (best effort),
//! busy-polling, send a [`JointState`] back and forth over two publish-subscribe services opened
//! with the cell's own QoS (`JOINT_STATE_QOS`) and published the way the cell publishes
//! (`delta_service::publish`).
//!
//! `ping` (on the I/O core, like delta-sim-io) stamps and sends, waits for the echo and records
//! the round trip and the return hop; `pong` (on the controller's core) records the forward hop
//! (its receive time minus the ping's stamp: CLOCK_MONOTONIC is one clock for the whole machine)
//! and echoes at once. Every wait is bounded: a lost peer ends the role with an error, and the
//! parent kills both after a time budget.

use anyhow::{Context, Result, bail};
use delta_protocol::services::{self, IpcNode, JOINT_STATE_QOS, PubSubService};
use delta_protocol::{Epoch, Header, JointState};
use delta_rt_support::{RealtimeConfig, Requirement, monotonic_ns};
use iceoryx2::prelude::{SignalHandlingMode, ipc};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::cache_line::CacheLine;
use crate::floor::RtStatus;
use crate::sandbox::Sandbox;
use crate::stats::{Latency, Recorder};

const PING_SERVICE: &str = "delta/rtbench/ping";
const PONG_SERVICE: &str = "delta/rtbench/pong";
/// Cycle number of the connection handshake.
const HELLO: u64 = u64::MAX - 1;
/// Cycle number that ends the pong.
const STOP: u64 = u64::MAX;
/// How long the ping offers the handshake before giving up.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// A round trip not back within this is counted as lost (the sample is then ignored).
const TRIP_TIMEOUT_NS: u64 = 1_000_000_000;
/// The pong gives up after this long without any sample.
const PONG_IDLE_TIMEOUT_NS: u64 = 15_000_000_000;

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Ping,
    Pong,
}

/// What one role is asked to do (the hidden command-line arguments).
#[derive(Debug, Clone)]
pub struct RoleSpec {
    pub role: Role,
    pub core: usize,
    pub fifo_priority: i32,
    pub root: PathBuf,
    pub prefix: String,
    pub round_trips: u64,
    pub warm_up: u64,
    /// Stop measuring after this long, whatever the count (ping).
    pub budget: Duration,
    pub result: PathBuf,
}

/// What a role writes into its result file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoleResult {
    pub role: Role,
    pub rt: RtStatus,
    /// ping: round trips measured (after the warm-up); pong: samples echoed.
    pub count: u64,
    /// ping: round trips not back within 1 s.
    pub lost: u64,
    /// ping: the time budget ended the measurement before the count was reached.
    pub budget_exhausted: bool,
    pub elapsed_s: f64,
    /// ping: round trip; pong: none.
    pub round_trip_us: Option<Latency>,
    /// ping: pong's receive → ping's receive; pong: ping's stamp → pong's receive.
    pub one_way_us: Option<Latency>,
}

/// The transport floor as the report shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PingPong {
    pub round_trips: u64,
    pub warm_up: u64,
    pub payload: String,
    pub payload_bytes: usize,
    pub ping: RoleResult,
    pub pong: RoleResult,
    /// One cache line bounced between the same two cores, right after the ping-pong.
    #[serde(default)]
    pub cache_line: Option<CacheLine>,
    #[serde(default)]
    pub cache_line_error: Option<String>,
}

impl PingPong {
    pub fn round_trip(&self) -> Option<&Latency> {
        self.ping.round_trip_us.as_ref()
    }
    /// ping → pong, measured by the pong.
    pub fn forward(&self) -> Option<&Latency> {
        self.pong.one_way_us.as_ref()
    }
    /// pong → ping, measured by the ping.
    pub fn back(&self) -> Option<&Latency> {
        self.ping.one_way_us.as_ref()
    }
    /// One cache line between the same two cores and back, measured by the bench's threads.
    pub fn cache_line_round_trip(&self) -> Option<&Latency> {
        self.cache_line.as_ref().map(|c| &c.round_trip_us)
    }
    /// Every latency of the transport floor with its label, in the reports' order.
    pub fn figures(&self) -> [(&'static str, Option<&Latency>); 4] {
        [
            ("round trip", self.round_trip()),
            ("one-way ping→pong", self.forward()),
            ("one-way pong→ping", self.back()),
            ("cache-line round trip", self.cache_line_round_trip()),
        ]
    }
}

/// Runs both roles as child processes of `exe` and collects their results, killing both when
/// `timeout` passes.
pub struct Placement {
    pub ping_core: usize,
    pub ping_priority: i32,
    pub pong_core: usize,
    pub pong_priority: i32,
}

pub fn run(
    exe: &Path,
    placement: &Placement,
    round_trips: u64,
    warm_up: u64,
    timeout: Duration,
    out_dir: &Path,
    tag: &str,
) -> Result<PingPong> {
    let sandbox = Sandbox::new(tag)?;
    let budget = timeout
        .saturating_sub(Duration::from_secs(5))
        .max(Duration::from_secs(1));
    let spec = |role: Role, core: usize, fifo_priority: i32| RoleSpec {
        role,
        core,
        fifo_priority,
        root: sandbox.root.clone(),
        prefix: sandbox.prefix.clone(),
        round_trips,
        warm_up,
        budget,
        result: out_dir.join(format!("pingpong-{}.json", role_name(role))),
    };
    let pong_spec = spec(Role::Pong, placement.pong_core, placement.pong_priority);
    let ping_spec = spec(Role::Ping, placement.ping_core, placement.ping_priority);
    for s in [&pong_spec, &ping_spec] {
        let _ = std::fs::remove_file(&s.result);
    }
    let mut pong = spawn_role(exe, &pong_spec, out_dir)?;
    let mut ping = match spawn_role(exe, &ping_spec, out_dir) {
        Ok(c) => c,
        Err(e) => {
            let _ = pong.kill();
            let _ = pong.wait();
            return Err(e);
        }
    };
    let started = Instant::now();
    let (mut ping_status, mut pong_status) = (None, None);
    loop {
        if ping_status.is_none() {
            ping_status = ping.try_wait()?;
        }
        if pong_status.is_none() {
            pong_status = pong.try_wait()?;
        }
        if ping_status.is_some() && pong_status.is_some() {
            break;
        }
        if started.elapsed() > timeout {
            for c in [&mut ping, &mut pong] {
                let _ = c.kill();
                let _ = c.wait();
            }
            bail!(
                "the ping-pong did not finish within {timeout:?}; logs in {}",
                out_dir.display()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let read = |s: &RoleSpec, status: Option<std::process::ExitStatus>| -> Result<RoleResult> {
        let status = status.expect("waited for");
        if !status.success() {
            let log = std::fs::read_to_string(log_path(out_dir, s.role)).unwrap_or_default();
            bail!(
                "ping-pong {} failed ({status}):\n{}",
                role_name(s.role),
                log.lines()
                    .rev()
                    .take(10)
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .collect::<Vec<_>>()
                    .join("\n")
            );
        }
        let text = std::fs::read_to_string(&s.result)
            .with_context(|| format!("reading {}", s.result.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", s.result.display()))
    };
    let ping_result = read(&ping_spec, ping_status)?;
    let pong_result = read(&pong_spec, pong_status)?;
    drop(sandbox);
    Ok(PingPong {
        round_trips,
        warm_up,
        payload: delta_protocol::registry::IO_STATE
            .payload()
            .type_name()
            .into(),
        payload_bytes: std::mem::size_of::<JointState>(),
        ping: ping_result,
        pong: pong_result,
        cache_line: None,
        cache_line_error: None,
    })
}

fn role_name(r: Role) -> &'static str {
    match r {
        Role::Ping => "ping",
        Role::Pong => "pong",
    }
}

fn log_path(out_dir: &Path, role: Role) -> PathBuf {
    out_dir.join(format!("pingpong-{}.log", role_name(role)))
}

/// The arguments that re-execute this binary as the role `s` (its hidden `role` subcommand).
pub fn role_arguments(s: &RoleSpec) -> Vec<std::ffi::OsString> {
    let mut args: Vec<std::ffi::OsString> = vec!["role".into(), role_name(s.role).into()];
    for (flag, value) in [
        ("--core", s.core.to_string().into()),
        ("--priority", s.fifo_priority.to_string().into()),
        ("--root", s.root.clone().into_os_string()),
        ("--prefix", s.prefix.clone().into()),
        ("--round-trips", s.round_trips.to_string().into()),
        ("--warm-up", s.warm_up.to_string().into()),
        ("--budget-s", s.budget.as_secs_f64().to_string().into()),
        ("--result", s.result.clone().into_os_string()),
    ] {
        args.push(flag.into());
        args.push(value);
    }
    args
}

fn spawn_role(exe: &Path, s: &RoleSpec, out_dir: &Path) -> Result<Child> {
    let log = std::fs::File::create(log_path(out_dir, s.role))
        .with_context(|| format!("creating the {} log", role_name(s.role)))?;
    let mut cmd = Command::new(exe);
    cmd.args(role_arguments(s))
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    cmd.spawn().with_context(|| {
        format!(
            "starting {} for the {} role",
            exe.display(),
            role_name(s.role)
        )
    })
}

type Pub = iceoryx2::port::publisher::Publisher<ipc::Service, JointState, ()>;
type Sub = iceoryx2::port::subscriber::Subscriber<ipc::Service, JointState, ()>;

/// Opens a service, retrying briefly: the two roles create the services at the same moment.
fn open(node: &IpcNode, name: &str) -> Result<PubSubService<JointState>> {
    let mut last = None;
    for _ in 0..100 {
        match services::open_pub_sub::<JointState>(node, name, &JOINT_STATE_QOS) {
            Ok(s) => return Ok(s),
            Err(e) => last = Some(e),
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Err(last.expect("at least one attempt")).with_context(|| format!("opening {name}"))
}

/// The body of a role process.
pub fn run_role(s: &RoleSpec) -> Result<()> {
    let config =
        delta_protocol::ipc_config(&s.root, &s.prefix).context("iceoryx2 config of the role")?;
    let node = delta_service::node::create_node(
        &format!("rtbench-{}", role_name(s.role)),
        &config,
        SignalHandlingMode::Disabled,
    )?;
    let ping_service = open(&node, PING_SERVICE)?;
    let pong_service = open(&node, PONG_SERVICE)?;
    let (tx, rx) = match s.role {
        Role::Ping => (&ping_service, &pong_service),
        Role::Pong => (&pong_service, &ping_service),
    };
    let publisher = tx
        .publisher_builder()
        .create()
        .context("ping-pong publisher")?;
    let subscriber = rx
        .subscriber_builder()
        .buffer_size(4)
        .create()
        .context("ping-pong subscriber")?;
    let rt = RealtimeConfig {
        core: Some(s.core),
        fifo_priority: Some(s.fifo_priority),
        reset_on_fork: true,
        lock_memory: true,
        prefault_stack_bytes: 256 * 1024,
        requirement: Requirement::BestEffort,
    }
    .apply()
    .with_context(|| format!("real-time setup of the {} role", role_name(s.role)))?;
    let rt = RtStatus::from_report(s.core, s.fifo_priority, &rt);
    let started = Instant::now();
    let mut result = match s.role {
        Role::Ping => ping(&publisher, &subscriber, s)?,
        Role::Pong => pong(&publisher, &subscriber, s)?,
    };
    result.rt = rt;
    result.elapsed_s = started.elapsed().as_secs_f64();
    let text = serde_json::to_string_pretty(&result)?;
    std::fs::write(&s.result, text).with_context(|| format!("writing {}", s.result.display()))
}

fn sample(cycle: u64, stamp_ns: u64, epoch: Epoch) -> JointState {
    JointState::new(
        Header::new(cycle, stamp_ns, epoch),
        [0.1, 0.2, 0.3],
        [0.0; 3],
        [0.0; 3],
    )
}

fn send(publisher: &Pub, value: &JointState) -> Result<()> {
    delta_service::publish(publisher, value).map_err(anyhow::Error::from)
}

fn empty_result(role: Role, s: &RoleSpec) -> RoleResult {
    RoleResult {
        role,
        rt: RtStatus {
            core: s.core,
            fifo_priority: s.fifo_priority,
            pinned: String::new(),
            sched_fifo: String::new(),
            memory_locked: String::new(),
        },
        count: 0,
        lost: 0,
        budget_exhausted: false,
        elapsed_s: 0.0,
        round_trip_us: None,
        one_way_us: None,
    }
}

fn ping(publisher: &Pub, subscriber: &Sub, s: &RoleSpec) -> Result<RoleResult> {
    let epoch = Epoch::generate();
    let recv = |sub: &Sub| -> Result<Option<Header>> {
        Ok(sub
            .receive()
            .context("ping-pong receive")?
            .map(|x| x.payload().header))
    };
    // Handshake: offer HELLO every millisecond until the pong echoes one (a sample sent before
    // the pong's subscriber is connected is lost: the services keep no history).
    let t0 = Instant::now();
    'connect: loop {
        send(publisher, &sample(HELLO, monotonic_ns(), epoch))?;
        let until = monotonic_ns() + 1_000_000;
        while monotonic_ns() < until {
            if let Some(h) = recv(subscriber)?
                && h.cycle == HELLO
            {
                break 'connect;
            }
            std::hint::spin_loop();
        }
        if t0.elapsed() > CONNECT_TIMEOUT {
            bail!("the pong did not answer within {CONNECT_TIMEOUT:?}");
        }
    }
    // Let the echoes of the other HELLOs arrive, then drop them.
    std::thread::sleep(Duration::from_millis(20));
    while recv(subscriber)?.is_some() {}

    let mut rtt = Recorder::new();
    let mut back = Recorder::new();
    let mut lost = 0;
    let mut budget_exhausted = false;
    let budget_end = monotonic_ns() + s.budget.as_nanos() as u64;
    let total = s.warm_up + s.round_trips;
    for i in 0..total {
        let stamp = monotonic_ns();
        send(publisher, &sample(i, stamp, epoch))?;
        loop {
            if let Some(h) = recv(subscriber)? {
                if h.cycle != i {
                    continue; // a late echo of a lost trip
                }
                let now = monotonic_ns();
                if i >= s.warm_up {
                    rtt.record(now - stamp);
                    back.record(now.saturating_sub(h.stamp_ns));
                }
                break;
            }
            if monotonic_ns() - stamp > TRIP_TIMEOUT_NS {
                lost += 1;
                break;
            }
            std::hint::spin_loop();
        }
        if monotonic_ns() > budget_end {
            budget_exhausted = true;
            break;
        }
    }
    for _ in 0..3 {
        send(publisher, &sample(STOP, monotonic_ns(), epoch))?;
    }
    let mut r = empty_result(Role::Ping, s);
    r.count = rtt.count();
    r.lost = lost;
    r.budget_exhausted = budget_exhausted;
    r.round_trip_us = Some(rtt.latency());
    r.one_way_us = Some(back.latency());
    Ok(r)
}

fn pong(publisher: &Pub, subscriber: &Sub, s: &RoleSpec) -> Result<RoleResult> {
    let epoch = Epoch::generate();
    let mut forward = Recorder::new();
    let mut echoed = 0;
    let mut last_rx = monotonic_ns();
    loop {
        let got = subscriber
            .receive()
            .context("ping-pong receive")?
            .map(|x| x.payload().header);
        match got {
            Some(h) => {
                let now = monotonic_ns();
                if h.cycle == STOP {
                    break;
                }
                send(publisher, &sample(h.cycle, now, epoch))?;
                if h.cycle != HELLO && h.cycle >= s.warm_up {
                    forward.record(now.saturating_sub(h.stamp_ns));
                }
                echoed += 1;
                last_rx = now;
            }
            None => {
                if monotonic_ns() - last_rx > PONG_IDLE_TIMEOUT_NS {
                    bail!(
                        "no sample from the ping for {} s",
                        PONG_IDLE_TIMEOUT_NS / 1_000_000_000
                    );
                }
                std::hint::spin_loop();
            }
        }
    }
    let mut r = empty_result(Role::Pong, s);
    r.count = echoed;
    r.one_way_us = Some(forward.latency());
    Ok(r)
}
