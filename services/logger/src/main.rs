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
//! SIGINT/SIGTERM, or (unless `--keep-running`) by itself once the I/O process it saw has gone, the
//! controller after it and the planners after that (each within a grace), and then finalises the file (summary section, indexes, footer).
//!
//! In flight mode (`[logger].mode = "flight"`, `delta_logger::flight`) the drain thread also
//! keeps every sample in the flight recorder's rings, sends the writer only the
//! `[logger.decimation]` of each service, and hands each snapshot (a fault, or a request on
//! `log/snapshot`) to a third thread that writes it into a file of its own; `log/status` counts
//! the snapshots written.
//!
//! At start it finalises, on a thread of its own, the files in its directory that a killed logger
//! left unfinished (`delta_logger::repair`); files another live logger is writing are left alone.

mod remote;
mod repairs;
mod subscriptions;

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_config::{LogCompression, LoggerMode, LoggerSection};
use delta_logger::account::ChannelAccount;
use delta_logger::args::{Args, CompressionArg, Summary};
use delta_logger::flight::{self, FlightRecorder, FlightSizes, Snapshot, SnapshotRecord};
use delta_logger::json::Channel;
use delta_logger::repair;
use delta_logger::sink::{Counters, Item, Sink, SinkOptions, SinkSummary};
use delta_protocol::registry::{LOG_SNAPSHOT, LOG_STATUS};
use delta_protocol::samples::LOGGED_CHANNELS;
use delta_protocol::services::MAX_LOGGERS;
use delta_protocol::{CellName, Epoch, Header, LoggerState, LoggerStatus};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::AtService;
use delta_service::{Cell, publish, write_summary};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::ipc;
use repairs::{REPAIR_GRACE, Repairer};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use subscriptions::Subscriptions;

/// After the I/O process has gone, how long to wait for the controller to go too before the last
/// drain (its final torque and status follow the last state).
const CONTROLLER_GRACE: Duration = Duration::from_secs(2);

/// After the controller has gone, how long to wait for the planners to go before the last drain.
/// A planner still publishes its answer to the controller's last statuses (the chunks that keep
/// its lookahead); that takes one planner poll, far below this even on a stalled VM. A planner
/// nobody stops gives up on its own only after seconds without a status: it is not waited for.
const PLANNER_GRACE: Duration = Duration::from_secs(1);

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    delta_service::exit_code("delta-logger", run(Args::parse()))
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

    let node = cell.node(delta_service::Role::Logger)?;
    let name = &cell.name;
    let mut subscriptions = Subscriptions::open(&node, name, &lc)?;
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
    let accounts: Arc<Mutex<[ChannelAccount; LOGGED_CHANNELS]>> =
        Arc::new(Mutex::new(Default::default()));
    let closing = {
        let accounts = accounts.clone();
        let cell = name.clone();
        Box::new(move || closing_metadata(&accounts, &cell))
    };
    let opts = SinkOptions::from_section(
        &lc,
        name,
        &cell.config_path,
        format!("delta-logger {}", env!("CARGO_PKG_VERSION")),
        "",
        [],
    );
    let snapshot_opts = opts.clone();
    let sink = Sink::new(opts, counters.clone(), closing).context("[logger] output")?;
    let repairer = Repairer::start(unfinished)?;
    let first_file = sink.current_path().map(PathBuf::from).unwrap_or_default();
    let (tx, rx) = mpsc::sync_channel::<Item>(WRITER_QUEUE_ITEMS);
    let writer = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || write_loop(sink, rx))
        .context("starting the writer thread")?;
    let mut flight = match lc.mode {
        LoggerMode::Continuous => None,
        LoggerMode::Flight => Some(Flight::start(&cell, &node, &lc, snapshot_opts)?),
    };
    let flight_ring_bytes = flight
        .as_ref()
        .map_or(0, |f| f.recorder.ring_bytes() as u64);

    // Announce: subscribed everywhere, so a pacing lockstep clock may start.
    let epoch = Epoch::generate();
    let status = LoggerStatus::new(Header::new(0, monotonic_ns(), epoch), args.pace);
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

    let drained = DrainLoop {
        subscriptions: &mut subscriptions,
        flight: flight.as_mut(),
        status_pub: &status_pub,
        accounts: &accounts,
        counters: &counters,
        tx: &tx,
        writer: &writer,
        poll: Duration::from_secs_f64(lc.poll_interval_s),
        keep_running: args.keep_running,
    }
    .run(status, epoch)?;
    drop(tx);
    let written: SinkSummary = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    let snapshots = match flight {
        Some(f) => f.finish()?,
        None => Vec::new(),
    };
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
        messages_not_written = written.messages_not_written,
        deleted_files = written.deleted.len(),
        snapshots = snapshots.len(),
        gaps,
        missing_cycles = missing,
        stopped_by = drained.stopped_by,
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
        rounds: drained.rounds,
        max_round_interval_ms: drained.max_round.as_secs_f64() * 1e3,
        max_queued: drained.max_queued,
        pace: args.pace,
        stopped_by: drained.stopped_by,
        debug_build,
        repairs,
        messages_not_written: written.messages_not_written,
        deleted: written.deleted,
        disk_full: written.disk_full,
        mode: lc.mode,
        flight_ring_bytes,
        snapshots,
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    if summary.messages == 0 && summary.files.is_empty() {
        bail!("nothing was written");
    }
    Ok(())
}

/// The flight recorder of a flight-mode logger: its rings, the listener of `log/snapshot`, and
/// the thread that writes the snapshots.
struct Flight {
    recorder: FlightRecorder,
    requests: Listener<ipc::Service>,
    jobs: Option<mpsc::SyncSender<(u32, Snapshot)>>,
    thread: std::thread::JoinHandle<Vec<SnapshotRecord>>,
    /// Snapshots handed to the thread, and written by it.
    taken: u32,
    written: Arc<AtomicU32>,
}

impl Flight {
    fn start(
        cell: &Cell,
        node: &delta_protocol::services::IpcNode,
        lc: &LoggerSection,
        opts: delta_logger::sink::SinkOptions,
    ) -> Result<Flight> {
        let sizes = FlightSizes::new(
            lc.flight_seconds,
            cell.config.cell.control_period_s,
            cell.config.runtime.planner.lookahead_cycles,
        );
        let recorder = FlightRecorder::new(sizes);
        let requests = LOG_SNAPSHOT
            .open(node, &cell.name)?
            .listener_builder()
            .create()
            .with_context(|| {
                format!(
                    "cannot listen on {}: at most {MAX_LOGGERS} loggers per cell",
                    LOG_SNAPSHOT.name(&cell.name)
                )
            })?;
        // Two snapshots may wait while one is written; one more is dropped, and logged (faults
        // that come while one is pending are in that one anyway).
        let (jobs, rx) = mpsc::sync_channel::<(u32, Snapshot)>(2);
        let written = Arc::new(AtomicU32::new(0));
        let thread = {
            let written = written.clone();
            std::thread::Builder::new()
                .name("flight-writer".into())
                .spawn(move || {
                    let mut records = Vec::new();
                    for (number, snapshot) in rx {
                        let r = flight::write_snapshot(&opts, number, &snapshot);
                        match (&r.file, &r.error) {
                            (Some(file), None) => {
                                tracing::warn!(
                                    file = %file.display(),
                                    source = r.source.name(),
                                    fault = r.fault.as_deref().unwrap_or("none"),
                                    cycles = %format!("{}..={}", r.from_cycle, r.to_cycle),
                                    messages = r.messages,
                                    "flight recorder snapshot written"
                                );
                                written.fetch_add(1, Ordering::Relaxed);
                            }
                            (_, error) => tracing::error!(
                                snapshot = number,
                                error = error.as_deref().unwrap_or("no file"),
                                "the flight recorder snapshot could not be written"
                            ),
                        }
                        records.push(r);
                    }
                    records
                })
                .context("starting the flight recorder's writer thread")?
        };
        tracing::info!(
            flight_seconds = lc.flight_seconds,
            pre_cycles = sizes.pre_cycles,
            post_cycles = sizes.post_cycles,
            ring_bytes = recorder.ring_bytes(),
            "flight recorder ready"
        );
        Ok(Flight {
            recorder,
            requests,
            jobs: Some(jobs),
            thread,
            taken: 0,
            written,
        })
    }

    /// After a drain: takes the operator's requests, hands a due snapshot to the writer thread
    /// (every pending one when `closing`).
    fn after_drain(&mut self, closing: bool) -> Result<()> {
        while let Some(id) = self.requests.try_wait_one().at(LOG_SNAPSHOT.leaf)? {
            if id == delta_protocol::services::SNAPSHOT_REQUEST {
                self.recorder.request();
            }
        }
        let Some(jobs) = self.jobs.as_ref() else {
            return Ok(());
        };
        if let Some(snapshot) = self.recorder.take_due(Instant::now(), closing) {
            self.taken += 1;
            match jobs.try_send((self.taken, snapshot)) {
                Ok(()) => {}
                Err(mpsc::TrySendError::Full((n, _))) => {
                    tracing::error!(
                        snapshot = n,
                        "flight recorder snapshot dropped: two are still being written"
                    );
                }
                Err(mpsc::TrySendError::Disconnected(_)) => {
                    bail!("the flight recorder's writer thread has stopped")
                }
            }
        }
        Ok(())
    }

    /// Snapshots written so far, as `LoggerStatus::snapshots` counts them.
    fn written(&self) -> u16 {
        self.written.load(Ordering::Relaxed) as u16
    }

    /// Waits for the snapshots handed over to be written.
    fn finish(mut self) -> Result<Vec<SnapshotRecord>> {
        self.jobs = None;
        self.thread
            .join()
            .map_err(|_| anyhow::anyhow!("the flight recorder's writer thread panicked"))
    }
}

/// What the drain thread works with from the announcement to the last drain.
struct DrainLoop<'a> {
    subscriptions: &'a mut Subscriptions,
    flight: Option<&'a mut Flight>,
    status_pub: &'a Publisher<ipc::Service, LoggerStatus, ()>,
    accounts: &'a Mutex<[ChannelAccount; LOGGED_CHANNELS]>,
    counters: &'a Counters,
    tx: &'a mpsc::SyncSender<Item>,
    writer: &'a std::thread::JoinHandle<Result<SinkSummary>>,
    poll: Duration,
    keep_running: bool,
}

/// How the drain loop went.
struct Drained {
    rounds: u64,
    /// The longest time between two drain starts.
    max_round: Duration,
    /// Most samples waiting for the writer at once.
    max_queued: u64,
    stopped_by: String,
}

impl DrainLoop<'_> {
    /// Drains every service each `poll` and publishes the logger's status, until shutdown, a
    /// writer failure or (unless `keep_running`) the cell's end; the last round's status says
    /// `Closing`.
    fn run(mut self, mut status: LoggerStatus, epoch: Epoch) -> Result<Drained> {
        let mut rounds: u64 = 0;
        let mut sent: u64 = 0;
        let mut max_queued: u64 = 0;
        let mut last_round: Option<Instant> = None;
        let mut max_round = Duration::ZERO;
        let mut io_seen = false;
        let mut io_gone: Option<Instant> = None;
        let mut controller_gone: Option<Instant> = None;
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
                let mut a = self
                    .accounts
                    .lock()
                    .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
                let recorder = self.flight.as_deref_mut().map(|f| &mut f.recorder);
                sent += self
                    .subscriptions
                    .drain(&mut a, self.tx, &mut status, recorder)?;
            }
            if let Some(f) = self.flight.as_deref_mut() {
                f.after_drain(final_round)?;
                status.snapshots = f.written();
            }
            max_queued =
                max_queued.max(sent.saturating_sub(self.counters.messages.load(Ordering::Relaxed)));
            status.header = Header::new(rounds, monotonic_ns(), epoch);
            status.bytes_written = self.counters.bytes_written.load(Ordering::Relaxed);
            status.files = self.counters.files.load(Ordering::Relaxed) as u32;
            status.state = match self.counters.disk_full.load(Ordering::Relaxed) {
                true => LoggerState::DiskFull as u8,
                false => LoggerState::Logging as u8,
            };
            if final_round {
                status.state = LoggerState::Closing as u8;
                publish(self.status_pub, &status).at(LOG_STATUS.leaf)?;
                break;
            }
            publish(self.status_pub, &status).at(LOG_STATUS.leaf)?;

            if shutdown::requested() {
                stopped_by = shutdown::cause();
                final_round = true;
                continue;
            }
            if self.writer.is_finished() {
                // It only ends early on an error, which its join reports.
                stopped_by = "writer failure".to_string();
                break;
            }
            if !self.keep_running {
                let io_publishers = self.subscriptions.io_publishers();
                if io_publishers > 0 {
                    io_seen = true;
                    io_gone = None;
                    controller_gone = None;
                } else if io_seen && io_gone.is_none() {
                    io_gone = Some(Instant::now());
                }
                if let Some(t) = io_gone
                    && (self.subscriptions.controller_publishers() == 0
                        || t.elapsed() > CONTROLLER_GRACE)
                {
                    let since = *controller_gone.get_or_insert_with(Instant::now);
                    if self.subscriptions.planner_publishers() == 0
                        || since.elapsed() > PLANNER_GRACE
                    {
                        stopped_by = "the I/O process stopped".to_string();
                        final_round = true;
                        continue;
                    }
                }
            }
            std::thread::sleep(self.poll);
        }
        Ok(Drained {
            rounds,
            max_round,
            max_queued,
            stopped_by,
        })
    }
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
    if config.runtime.logger.mode == LoggerMode::Flight {
        tracing::warn!(
            "[logger].mode = \"flight\" is for the logger of this machine's cell: a remote \
             logger records every sample the bridges send"
        );
    }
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
    accounts: &Mutex<[ChannelAccount; LOGGED_CHANNELS]>,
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
