//! `delta-logger`: subscribes to every service of a cell and writes MCAP files that Foxglove and
//! PlotJuggler open as they are (see `delta_logger` for the format and the accounting).
//!
//! Two threads. The drain thread (this one) owns the iceoryx2 subscribers: every
//! `[logger].poll_interval_s` it takes everything buffered on each service, accounts for the
//! cycles (holes, possible losses), hands the samples to the writer thread through a bounded
//! queue ([`WRITER_QUEUE_ITEMS`]; a sample that finds it full is counted lost, in `gaps`), and publishes a `LoggerStatus` on `log/status`. It never touches the disk, so a slow
//! disk or a compression burst cannot make a subscriber buffer overflow. The writer thread encodes
//! JSON, fills chunks, writes, rotates and finalises files.
//!
//! Not real-time: no pinning, no SCHED_FIFO, it sleeps between drains and never spins. It stops on
//! SIGINT/SIGTERM, or (unless `--keep-running`) by itself once the I/O process it saw has gone and
//! the controller after it, and then finalises the file (summary section, indexes, footer).
//!
//! At start it finalises, on a thread of its own, the files in its directory that a killed logger
//! left unfinished (`delta_logger::repair`); files another live logger is writing are left alone.

mod remote;

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_config::{LogCompression, LoggerSection};
use delta_logger::account::{ChannelAccount, drained_cycle};
use delta_logger::json::Channel;
use delta_logger::repair::{self, Outcome};
use delta_logger::sink::{Counters, Item, Sink, SinkOptions, SinkSummary, utc_string};
use delta_protocol::registry::LOG_STATUS;
use delta_protocol::registry::{CTRL_STATUS, CTRL_TORQUE, IO_STATE, IO_STATUS, PLAN_SETPOINTS};
use delta_protocol::services::{self, MAX_LOGGERS, MAX_SUBSCRIBER_BUFFER, PubSubService};
use delta_protocol::{
    CellName, ControllerStatus, Epoch, Header, IoStatus, JointState, LoggerState, LoggerStatus,
    SetpointChunk, TorqueCommand,
};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::AtService;
use delta_service::{Cell, CommonArgs, publish, write_summary};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{PortFactory as _, ZeroCopySend, ipc};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// After the I/O process has gone, how long to wait for the controller to go too before the last
/// drain (its final torque and status follow the last state).
const CONTROLLER_GRACE: Duration = Duration::from_secs(2);

#[derive(Parser, Debug)]
#[command(
    name = "delta-logger",
    version,
    about = "delta-rt logger: every service of a cell to MCAP files"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Override [logger].directory: where the MCAP files go.
    #[arg(long, value_name = "DIR")]
    out_dir: Option<PathBuf>,
    /// Override [logger].rotate_size_mib (0: never).
    #[arg(long, value_name = "MIB")]
    rotate_size_mib: Option<u64>,
    /// Override [logger].rotate_interval_s (0: never).
    #[arg(long, value_name = "S")]
    rotate_interval: Option<f64>,
    /// Override [logger].chunk_size_kib.
    #[arg(long, value_name = "KIB")]
    chunk_size_kib: Option<u64>,
    /// Override [logger].flush_interval_s.
    #[arg(long, value_name = "S")]
    flush_interval: Option<f64>,
    /// Override [logger].compression.
    #[arg(long, value_enum)]
    compression: Option<CompressionArg>,
    /// Ask a lockstep clock started with `--pace-logger` to stay within 128 cycles of this
    /// logger, so that nothing overflows however slow the logger is.
    #[arg(long)]
    pace: bool,
    /// Once subscribed to every service, write the path of the first log file to FILE.
    #[arg(long, value_name = "FILE")]
    ready_file: Option<PathBuf>,
    /// Keep logging when the I/O process stops (default: stop once it and the controller have
    /// gone).
    #[arg(long)]
    keep_running: bool,
    /// Record over Zenoh from the bridge (or router) at ENDPOINT (tcp/HOST:PORT) instead of this
    /// machine's shared memory; --cell NAME or --cell '*' chooses the cells.
    #[arg(long, value_name = "ENDPOINT", conflicts_with_all = ["pace", "keep_running"])]
    zenoh: Option<delta_fleet::Endpoint>,
    /// With --zenoh: stop once samples have come and none has for S seconds.
    #[arg(long, value_name = "S", requires = "zenoh")]
    idle_stop: Option<f64>,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy)]
enum CompressionArg {
    Zstd,
    None,
}

/// What the logger reports when it ends.
#[derive(Serialize)]
struct Summary {
    files: Vec<PathBuf>,
    messages: u64,
    bytes_written: u64,
    /// Per service: received, missing cycles, gaps (possibly lost), ...
    channels: BTreeMap<String, ChannelAccount>,
    /// Cycles possibly lost, all services: zero means nothing was lost.
    gaps: u64,
    /// Cycles missing for any reason (producer skips included), all services.
    missing_cycles: u64,
    /// Drain rounds, and the longest time between two drain starts [ms].
    rounds: u64,
    max_round_interval_ms: f64,
    /// Most samples waiting for the writer at once.
    max_queued: u64,
    pace: bool,
    stopped_by: String,
    debug_build: bool,
    /// Files of the directory that a killed logger had left unfinished, and what the repair
    /// started with the logger did with each (finalised files are not listed).
    repairs: Vec<RepairLine>,
}

/// One file the repair at start found unfinished, or could not read.
#[derive(Serialize)]
struct RepairLine {
    file: PathBuf,
    #[serde(flatten)]
    outcome: Option<Outcome>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// Finalises, on a thread of its own, the files a killed logger left in the directory (see
/// `delta_logger::repair`), so that a long repair never delays this logger's start. `files` were
/// listed before this logger opened its own. Each result is logged and added to the list as it
/// comes. A repair still running [`REPAIR_GRACE`] after the logger has finalised its own file is
/// stopped (the file stays as it was) and the next start does it.
struct Repairer {
    done: Arc<Mutex<Vec<RepairLine>>>,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<()>,
}

impl Repairer {
    fn start(files: Vec<PathBuf>) -> Result<Repairer> {
        let done = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (results, stopped) = (done.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("mcap-repair".into())
            .spawn(move || {
                for file in files {
                    let result = repair::repair_file_unless(&file, &stopped);
                    let shown = file.display().to_string();
                    match &result {
                        Ok(Outcome::Finalised) => continue,
                        Err(e @ repair::RepairError::Stopped { .. }) => {
                            tracing::info!("{e}; the next start repairs it");
                            break;
                        }
                        Ok(done @ Outcome::Repaired(_)) => tracing::info!(file = shown, "{done}"),
                        Ok(other) => tracing::warn!(file = shown, "{other}"),
                        Err(e) => tracing::warn!("{e}"),
                    }
                    let line = RepairLine {
                        error: result.as_ref().err().map(ToString::to_string),
                        outcome: result.ok(),
                        file,
                    };
                    if let Ok(mut d) = results.lock() {
                        d.push(line);
                    }
                }
            })
            .context("starting the repair thread")?;
        Ok(Repairer { done, stop, thread })
    }

    /// What was done, waiting up to `grace` for the rest before stopping it.
    fn finish(self, grace: Duration) -> Vec<RepairLine> {
        let start = Instant::now();
        while !self.thread.is_finished() && start.elapsed() < grace {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.stop.store(true, Ordering::Relaxed);
        if self.thread.join().is_err() {
            tracing::warn!("the repair thread panicked");
        }
        std::mem::take(&mut *self.done.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

/// How long a stopping logger waits for the repair of the files it found unfinished.
const REPAIR_GRACE: Duration = Duration::from_secs(5);

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("delta-logger: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// One subscribed service and its accounting.
struct Port<T: std::fmt::Debug + ZeroCopySend + 'static> {
    channel: Channel,
    service: PubSubService<T>,
    sub: Subscriber<ipc::Service, T, ()>,
    capacity: usize,
}

impl<T: std::fmt::Debug + Copy + ZeroCopySend + 'static> Port<T> {
    fn open(
        cell: &CellName,
        channel: Channel,
        service: PubSubService<T>,
        buffer: usize,
    ) -> Result<Port<T>> {
        let sub = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .with_context(|| {
                format!(
                    "cannot subscribe to {} (a service admits {} subscribers)",
                    channel.service(cell),
                    services::MAX_SUBSCRIBERS
                )
            })?;
        let capacity = sub.buffer_size();
        Ok(Port {
            channel,
            service,
            sub,
            capacity,
        })
    }

    /// Takes everything buffered; `cycles` gives a sample's epoch, cycle range and validity.
    fn drain(
        &self,
        account: &mut ChannelAccount,
        cycles: impl Fn(&T) -> (u64, u64, u64, bool),
        item: impl Fn(T) -> Item,
        tx: &mpsc::SyncSender<Item>,
    ) -> Result<u64> {
        let mut n = 0;
        while let Some(sample) = self.sub.receive().at(self.channel.leaf())? {
            let value = *sample.payload();
            drop(sample);
            let (epoch, first, end, valid) = cycles(&value);
            account.record(epoch, first, end, valid);
            match tx.try_send(item(value)) {
                Ok(()) => {}
                Err(mpsc::TrySendError::Full(_)) => account.lost_to_backlog(end - first),
                Err(mpsc::TrySendError::Disconnected(_)) => bail!("the writer thread has stopped"),
            }
            n += 1;
        }
        account.finish_drain(self.capacity);
        Ok(n)
    }

    fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }
}

fn per_cycle(h: &Header, valid: bool) -> (u64, u64, u64, bool) {
    (h.epoch, h.cycle, h.cycle.saturating_add(1), valid)
}

fn apply_overrides(args: &Args, l: &mut LoggerSection) {
    if let Some(d) = &args.out_dir {
        l.directory = d.clone();
    }
    if let Some(v) = args.rotate_size_mib {
        l.rotate_size_mib = v;
    }
    if let Some(v) = args.rotate_interval {
        l.rotate_interval_s = v;
    }
    if let Some(v) = args.chunk_size_kib {
        l.chunk_size_kib = v;
    }
    if let Some(v) = args.flush_interval {
        l.flush_interval_s = v;
    }
    if let Some(c) = args.compression {
        l.compression = match c {
            CompressionArg::Zstd => LogCompression::Zstd,
            CompressionArg::None => LogCompression::None,
        };
    }
}

fn run(args: Args) -> Result<()> {
    if let Some(endpoint) = args.zenoh.clone() {
        return run_remote(&args, endpoint);
    }
    let mut cell = Cell::open(&args.common)?;
    apply_overrides(&args, &mut cell.config.runtime.logger);
    // The overrides go through the checks of the file (the error names the [logger] key).
    cell.config
        .validate(&cell.config_path)
        .context("the [logger] options given on the command line")?;
    let lc = cell.config.runtime.logger.clone();
    let debug_build = delta_rt_support::warn_if_debug_build("delta-logger");
    // Listed before this logger's own file exists.
    let unfinished = repair::mcap_files(&lc.directory).unwrap_or_else(|e| {
        tracing::warn!("not looking for unfinished logs to repair: {e}");
        Vec::new()
    });

    let node = cell.node("logger")?;
    let name = &cell.name;
    let hot = MAX_SUBSCRIBER_BUFFER;
    let setpoints_buffer = services::SETPOINTS_QOS.subscriber_max_buffer_size;
    let state = Port::open(name, Channel::IoState, IO_STATE.open(&node, name)?, hot)?;
    let torque = Port::open(
        name,
        Channel::CtrlTorque,
        CTRL_TORQUE.open(&node, name)?,
        hot,
    )?;
    let setpoints = Port::open(
        name,
        Channel::PlanSetpoints,
        PLAN_SETPOINTS.open(&node, name)?,
        setpoints_buffer,
    )?;
    let ctrl_status = Port::open(
        name,
        Channel::CtrlStatus,
        CTRL_STATUS.open(&node, name)?,
        hot,
    )?;
    let io_status = Port::open(name, Channel::IoStatus, IO_STATUS.open(&node, name)?, hot)?;
    let status_pub = LOG_STATUS
        .open(&node, name)?
        .publisher_builder()
        .create()
        .with_context(|| {
            format!(
                "cannot publish on {}: at most {MAX_LOGGERS} loggers per cell",
                LOG_STATUS.name(name)
            )
        })?;

    // The files.
    let counters = Arc::new(Counters::default());
    let accounts: Arc<Mutex<[ChannelAccount; 5]>> = Arc::new(Mutex::new(Default::default()));
    let closing = {
        let accounts = accounts.clone();
        let cell = name.clone();
        Box::new(move || closing_metadata(&accounts, &cell))
    };
    let started_unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let opts = SinkOptions {
        directory: lc.directory.clone(),
        base_name: format!(
            "delta-{name}-{}",
            utc_string(started_unix, "", "", "T") + "Z"
        ),
        rotate_size_bytes: (lc.rotate_size_mib > 0).then_some(lc.rotate_size_mib << 20),
        rotate_interval: (lc.rotate_interval_s > 0.0)
            .then(|| Duration::from_secs_f64(lc.rotate_interval_s)),
        chunk_size_bytes: lc.chunk_size_kib << 10,
        flush_interval: Duration::from_secs_f64(lc.flush_interval_s),
        compression: lc.compression,
        cell: name.clone(),
        metadata: BTreeMap::from([
            ("config".to_string(), cell.config_path.display().to_string()),
            (
                "protocol_version".to_string(),
                delta_protocol::PROTOCOL_VERSION.to_string(),
            ),
            (
                "logger".to_string(),
                format!("delta-logger {}", env!("CARGO_PKG_VERSION")),
            ),
            ("logger_pid".to_string(), std::process::id().to_string()),
        ]),
    };
    let sink = Sink::new(opts, counters.clone(), closing).context("[logger] output")?;
    let repairer = Repairer::start(unfinished)?;
    let first_file = sink.current_path().map(PathBuf::from).unwrap_or_default();
    let (tx, rx) = mpsc::sync_channel::<Item>(WRITER_QUEUE_ITEMS);
    let writer = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || write_loop(sink, rx))
        .context("starting the writer thread")?;

    // Announce: subscribed everywhere, so a pacing lockstep clock may start.
    let epoch = Epoch::generate();
    let mut status = LoggerStatus::new(Header::new(0, monotonic_ns(), epoch), args.pace);
    publish(&status_pub, &status).at(LOG_STATUS.leaf)?;
    if let Some(ready) = &args.ready_file {
        let tmp = ready.with_extension("tmp");
        std::fs::write(&tmp, format!("{}\n", first_file.display()))
            .and_then(|()| std::fs::rename(&tmp, ready))
            .with_context(|| format!("--ready-file {}", ready.display()))?;
    }
    tracing::info!(
        cell = %name,
        file = %first_file.display(),
        pace = args.pace,
        "subscribed to every service of the cell"
    );

    let poll = Duration::from_secs_f64(lc.poll_interval_s);
    let mut rounds: u64 = 0;
    let mut sent: u64 = 0;
    let mut max_queued: u64 = 0;
    let mut last_round: Option<Instant> = None;
    let mut max_round = Duration::ZERO;
    let mut io_seen = false;
    let mut io_gone: Option<Instant> = None;
    let mut final_round = false;
    let mut stopped_by = String::new();
    loop {
        let now = Instant::now();
        if let Some(t) = last_round {
            max_round = max_round.max(now - t);
        }
        last_round = Some(now);
        rounds += 1;
        {
            let mut a = accounts
                .lock()
                .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
            let [a_state, a_torque, a_setpoints, a_ctrl, a_io] = &mut *a;
            sent += state.drain(
                a_state,
                |s: &JointState| per_cycle(&s.header, s.validate().is_ok()),
                Item::State,
                &tx,
            )?;
            sent += torque.drain(
                a_torque,
                |t: &TorqueCommand| per_cycle(&t.header, t.validate().is_ok()),
                Item::Torque,
                &tx,
            )?;
            sent += setpoints.drain(
                a_setpoints,
                |c: &SetpointChunk| {
                    (
                        c.header.epoch,
                        c.first_cycle,
                        c.end_cycle(),
                        c.validate().is_ok(),
                    )
                },
                |c| Item::Setpoints(Box::new(c)),
                &tx,
            )?;
            sent += ctrl_status.drain(
                a_ctrl,
                |s: &ControllerStatus| per_cycle(&s.header, s.validate().is_ok()),
                Item::CtrlStatus,
                &tx,
            )?;
            sent += io_status.drain(
                a_io,
                |s: &IoStatus| per_cycle(&s.header, s.validate().is_ok()),
                Item::IoStatus,
                &tx,
            )?;
            status.drained_cycle =
                drained_cycle([&*a_state, &*a_torque, &*a_ctrl, &*a_io]).unwrap_or(u64::MAX);
            for (i, acc) in a.iter().enumerate() {
                status.channels[i] = acc.status();
            }
        }
        max_queued = max_queued.max(sent.saturating_sub(counters.messages.load(Ordering::Relaxed)));
        status.header = Header::new(rounds, monotonic_ns(), epoch);
        status.bytes_written = counters.bytes_written.load(Ordering::Relaxed);
        status.files = counters.files.load(Ordering::Relaxed) as u32;
        if final_round {
            status.state = LoggerState::Closing as u8;
            publish(&status_pub, &status).at(LOG_STATUS.leaf)?;
            break;
        }
        publish(&status_pub, &status).at(LOG_STATUS.leaf)?;

        if shutdown::requested() {
            stopped_by = shutdown::cause();
            final_round = true;
            continue;
        }
        if writer.is_finished() {
            // It only ends early on an error, which join() below reports.
            stopped_by = "writer failure".to_string();
            break;
        }
        if !args.keep_running {
            let io_publishers = state.publishers();
            if io_publishers > 0 {
                io_seen = true;
                io_gone = None;
            } else if io_seen && io_gone.is_none() {
                io_gone = Some(Instant::now());
            }
            if let Some(t) = io_gone
                && (torque.publishers() == 0 || t.elapsed() > CONTROLLER_GRACE)
            {
                stopped_by = "the I/O process stopped".to_string();
                final_round = true;
                continue;
            }
        }
        std::thread::sleep(poll);
    }
    drop(tx);
    let written: SinkSummary = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    let repairs = repairer.finish(REPAIR_GRACE);

    let accounts = accounts
        .lock()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?
        .clone();
    let gaps: u64 = accounts.iter().map(|a| a.gaps).sum();
    let missing: u64 = accounts.iter().map(|a| a.missing_cycles).sum();
    for (channel, a) in Channel::ALL.iter().zip(&accounts) {
        if a.gaps > 0 {
            tracing::warn!(
                service = %channel.service(name),
                gaps = a.gaps,
                saturated_drains = a.saturated_drains,
                "cycles possibly lost: the subscriber's buffer overflowed"
            );
        }
    }
    tracing::info!(
        messages = written.messages,
        files = written.files.len(),
        gaps,
        missing_cycles = missing,
        stopped_by,
        "logger stopped"
    );
    let summary = Summary {
        files: written.files.clone(),
        messages: written.messages,
        bytes_written: written.bytes_written,
        channels: Channel::ALL
            .iter()
            .zip(accounts)
            .map(|(c, a)| (c.service(name), a))
            .collect(),
        gaps,
        missing_cycles: missing,
        rounds,
        max_round_interval_ms: max_round.as_secs_f64() * 1e3,
        max_queued,
        pace: args.pace,
        stopped_by,
        debug_build,
        repairs,
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    if summary.messages == 0 && summary.files.is_empty() {
        bail!("nothing was written");
    }
    Ok(())
}

/// `--zenoh`: the configuration's `[logger]` with the command line's overrides, then
/// `remote::run`.
fn run_remote(args: &Args, endpoint: delta_fleet::Endpoint) -> Result<()> {
    let config_path = args
        .common
        .config
        .clone()
        .unwrap_or_else(delta_config::CellConfig::default_path);
    let mut config = delta_config::CellConfig::load(&config_path)?;
    apply_overrides(args, &mut config.runtime.logger);
    config
        .validate(&config_path)
        .context("the [logger] options given on the command line")?;
    let cells = match &args.common.cell {
        Some(c) => c.parse()?,
        None => delta_fleet::CellSelector::One(CellName::new(&config.cell.name)?),
    };
    let idle_stop = match args.idle_stop {
        Some(s) if s.is_finite() && s > 0.0 && s <= 3600.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => bail!("--idle-stop {s}: allowed 0 < S <= 3600"),
        None => None,
    };
    remote::run(remote::Options {
        endpoint,
        cells,
        logger: config.runtime.logger,
        config_path,
        summary: args.common.summary.clone(),
        ready_file: args.ready_file.clone(),
        idle_stop,
    })
}

/// Samples queued for the writer at most: about 8 s of a 2 kHz cell (four per cycle plus the
/// setpoint chunks), 17 MiB. A longer disk stall loses samples, counted, instead of memory
/// growing without bound.
const WRITER_QUEUE_ITEMS: usize = 65_536;

/// The writer thread: encodes and writes what the drain loop sends, closes chunks on time, and
/// finalises the last file when the queue closes.
fn write_loop(mut sink: Sink, rx: mpsc::Receiver<Item>) -> Result<SinkSummary, anyhow::Error> {
    loop {
        let wait = sink
            .next_deadline()
            .map(|d| d.saturating_duration_since(Instant::now()))
            .unwrap_or(Duration::from_secs(1));
        match rx.recv_timeout(wait) {
            Ok(item) => {
                sink.write(&item)?;
                // Whatever else is queued, then the clock.
                while let Ok(item) = rx.try_recv() {
                    sink.write(&item)?;
                    if sink.next_deadline().is_some_and(|d| Instant::now() >= d) {
                        sink.tick(Instant::now())?;
                    }
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        sink.tick(Instant::now())?;
    }
    Ok(sink.finish()?)
}

/// The `delta-logger` metadata record of a file being closed: the accounting so far.
fn closing_metadata(
    accounts: &Mutex<[ChannelAccount; 5]>,
    cell: &CellName,
) -> BTreeMap<String, String> {
    let Ok(a) = accounts.lock() else {
        return BTreeMap::new();
    };
    let mut out = BTreeMap::new();
    let mut gaps = 0;
    for (channel, acc) in Channel::ALL.iter().zip(a.iter()) {
        gaps += acc.gaps;
        out.insert(
            channel.service(cell),
            serde_json::to_string(acc).unwrap_or_default(),
        );
    }
    out.insert("gaps".into(), gaps.to_string());
    out.insert("closed_monotonic_ns".into(), monotonic_ns().to_string());
    out
}
