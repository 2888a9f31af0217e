//! `delta-logger --zenoh ENDPOINT`: records cells from another machine, through their bridges
//! (`delta-bridge`), into MCAP files with the same channels, schemas and messages as a local log.
//!
//! The bridge sends each sample in the logger's own JSON (`delta_fleet` documents the encoding);
//! those bytes go into the file as they came (`Item::Encoded`), with the sample's `stamp_ns` as
//! log and publish time, so a remote log holds what a local one does, message for message, for
//! every sample the bridge published (its `[bridge.publish]` decimation decides which).
//!
//! `--cell NAME` records one cell, `--cell '*'` every cell heard of; each cell gets its own files
//! (`delta-<cell>-<time>Z-zenoh-NNN.mcap`). Zenoh delivers on its own threads into a bounded
//! queue ([`QUEUE_ITEMS`]); a sample that finds it full is counted `dropped`, never waited for.
//! The bridge's sequence numbers show samples lost between bridge and logger (`lost`).

use anyhow::{Context, Result, anyhow, bail};
use delta_config::LoggerSection;
use delta_fleet::zenoh::{self, Wait};
use delta_fleet::{CellSelector, Endpoint};
use delta_logger::account::RemoteAccount;
use delta_logger::args::RemoteSummary;
use delta_logger::json::Channel;
use delta_logger::sink::{Counters, Item, Sink, SinkOptions};
use delta_protocol::CellName;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

/// Samples queued between Zenoh's threads and the writer at most.
pub const QUEUE_ITEMS: usize = 65_536;

/// What `delta-logger --zenoh` was asked to do.
pub struct Options {
    pub endpoint: Endpoint,
    pub cells: CellSelector,
    pub logger: LoggerSection,
    pub config_path: PathBuf,
    pub summary: Option<PathBuf>,
    pub ready_file: Option<PathBuf>,
    /// Stop once samples have come, no bridge of the chosen cells is on the network any more,
    /// and no sample has come for this long.
    pub idle_stop: Option<Duration>,
}

/// The chosen cells whose bridge holds its liveliness token (`delta/<cell>/alive`), kept by a
/// liveliness subscriber that also learns of the bridges up already.
struct BridgesUp {
    up: Arc<Mutex<std::collections::BTreeSet<String>>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl BridgesUp {
    fn watch(session: &zenoh::Session, cells: &CellSelector) -> Result<BridgesUp> {
        let up: Arc<Mutex<std::collections::BTreeSet<String>>> = Arc::default();
        let seen = up.clone();
        let selector = delta_fleet::alive_selector(cells);
        let subscriber = session
            .liveliness()
            .declare_subscriber(selector.clone())
            .history(true)
            .callback(move |sample| {
                let Some(cell) = delta_fleet::parse_alive_key(sample.key_expr().as_str()) else {
                    return;
                };
                if let Ok(mut up) = seen.lock() {
                    match sample.kind() {
                        zenoh::sample::SampleKind::Put => up.insert(cell.to_string()),
                        zenoh::sample::SampleKind::Delete => up.remove(cell.as_str()),
                    };
                }
            })
            .wait()
            .map_err(|e| anyhow!("Zenoh liveliness subscriber {selector}: {e}"))?;
        Ok(BridgesUp {
            up,
            _subscriber: subscriber,
        })
    }

    /// Whether a bridge of the chosen cells is up (a poisoned set counts as up: never stop on
    /// a doubt).
    fn any(&self) -> bool {
        self.up.lock().map_or(true, |up| !up.is_empty())
    }
}

/// One sample off the network.
struct Received {
    cell: CellName,
    channel: Channel,
    seq: Option<u64>,
    stamp_ns: u64,
    cycle: u64,
    epoch: String,
    json: Vec<u8>,
}

#[derive(Deserialize)]
struct HeaderOnly {
    header: HeaderFields,
}

#[derive(Deserialize)]
struct HeaderFields {
    cycle: u64,
    stamp_ns: u64,
    epoch: String,
}

#[derive(Default)]
struct Refused {
    dropped: AtomicU64,
    bad_encoding: AtomicU64,
    bad_key: AtomicU64,
    bad_json: AtomicU64,
}

type Accounts = Arc<Mutex<BTreeMap<String, RemoteAccount>>>;

fn decode(sample: &zenoh::sample::Sample, channel: Channel, refused: &Refused) -> Option<Received> {
    let Some((cell, _)) = delta_fleet::parse_sample_key(sample.key_expr().as_str())
        .filter(|(_, e)| e.leaf == channel.leaf())
    else {
        refused.bad_key.fetch_add(1, Ordering::Relaxed);
        return None;
    };
    if delta_fleet::check_encoding(sample.encoding(), &channel.schema_name()).is_err() {
        refused.bad_encoding.fetch_add(1, Ordering::Relaxed);
        return None;
    }
    let json = sample.payload().to_bytes().into_owned();
    let Ok(head) = serde_json::from_slice::<HeaderOnly>(&json) else {
        refused.bad_json.fetch_add(1, Ordering::Relaxed);
        return None;
    };
    Some(Received {
        cell,
        channel,
        seq: delta_fleet::sequence_of(sample),
        stamp_ns: head.header.stamp_ns,
        cycle: head.header.cycle,
        epoch: head.header.epoch,
        json,
    })
}

fn sink_for(
    opts: &Options,
    cell: &CellName,
    counters: &Arc<Counters>,
    accounts: &Accounts,
) -> Result<Sink> {
    let so = SinkOptions::from_section(
        &opts.logger,
        cell,
        &opts.config_path,
        format!("delta-logger {} (remote)", env!("CARGO_PKG_VERSION")),
        "-zenoh",
        [
            ("source".to_string(), format!("zenoh {}", opts.endpoint)),
            (
                "fleet_encoding_version".to_string(),
                delta_fleet::ENCODING_VERSION.to_string(),
            ),
        ],
    );
    let (accounts, prefix) = (accounts.clone(), format!("delta/{cell}/"));
    let closing = Box::new(move || {
        let Ok(a) = accounts.lock() else {
            return BTreeMap::new();
        };
        a.iter()
            .filter(|(k, _)| k.starts_with(&prefix))
            .map(|(k, v)| (k.clone(), serde_json::to_string(v).unwrap_or_default()))
            .collect()
    });
    Sink::new(so, counters.clone(), closing).context("[logger] output")
}

pub fn run(opts: Options) -> Result<()> {
    delta_rt_support::shutdown::install().context("installing the SIGINT/SIGTERM handler")?;
    let session = delta_fleet::open_observer(&opts.endpoint)?;
    let refused = Arc::new(Refused::default());
    let (tx, rx) = mpsc::sync_channel::<Received>(QUEUE_ITEMS);
    let mut subscribers = Vec::new();
    for channel in Channel::ALL {
        let selector = delta_fleet::sample_selector(&opts.cells, channel.leaf());
        let (tx, refused) = (tx.clone(), refused.clone());
        let sub = session
            .declare_subscriber(selector.clone())
            .callback(move |sample| {
                if let Some(r) = decode(&sample, channel, &refused)
                    && tx.try_send(r).is_err()
                {
                    refused.dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| anyhow!("Zenoh subscriber {selector}: {e}"))?;
        subscribers.push(sub);
    }
    drop(tx);
    let bridges = BridgesUp::watch(&session, &opts.cells)?;
    if let Some(ready) = &opts.ready_file {
        let tmp = ready.with_extension("tmp");
        std::fs::write(&tmp, "ready\n")
            .and_then(|()| std::fs::rename(&tmp, ready))
            .with_context(|| format!("--ready-file {}", ready.display()))?;
    }
    tracing::info!(endpoint = %opts.endpoint, cells = ?opts.cells, "subscribed over Zenoh");

    let counters = Arc::new(Counters::default());
    let accounts: Accounts = Arc::default();
    let mut sinks: BTreeMap<String, Sink> = BTreeMap::new();
    let mut last_sample: Option<Instant> = None;
    let record = |r: Received, sinks: &mut BTreeMap<String, Sink>| -> Result<()> {
        let key = r.channel.service(&r.cell);
        accounts
            .lock()
            .map_err(|_| anyhow!("accounting poisoned"))?
            .entry(key)
            .or_default()
            .record(r.seq, &r.epoch, r.cycle);
        let sink = match sinks.entry(r.cell.to_string()) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let sink = sink_for(&opts, &r.cell, &counters, &accounts)?;
                tracing::info!(cell = %r.cell, file = ?sink.current_path(), "recording");
                e.insert(sink)
            }
        };
        sink.write(&Item::Encoded {
            channel: r.channel,
            stamp_ns: r.stamp_ns,
            json: r.json,
        })?;
        Ok(())
    };
    let stopped_by = loop {
        let deadline = sinks.values().filter_map(Sink::next_deadline).min();
        let wait = deadline
            .map(|d| d.saturating_duration_since(Instant::now()))
            .unwrap_or(Duration::from_millis(100))
            .min(Duration::from_millis(100));
        match rx.recv_timeout(wait) {
            Ok(r) => {
                last_sample = Some(Instant::now());
                record(r, &mut sinks)?;
            }
            // Only with nothing queued: a stop never leaves received samples behind.
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if delta_rt_support::shutdown::requested() {
                    break delta_rt_support::shutdown::cause();
                }
                // A cell that stalls is not one that ended: its bridge is still there.
                if let (Some(idle), Some(t)) = (opts.idle_stop, last_sample)
                    && t.elapsed() > idle
                    && !bridges.any()
                {
                    break format!("no sample for {idle:?} and no bridge of the cells up");
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => bail!("the Zenoh subscribers closed"),
        }
        let now = Instant::now();
        for sink in sinks.values_mut() {
            sink.tick(now)?;
        }
    };
    drop(subscribers);
    // What Zenoh delivered while the subscribers closed.
    while let Ok(r) = rx.try_recv() {
        record(r, &mut sinks)?;
    }
    drop(bridges);
    let mut files = Vec::new();
    let (mut messages, mut bytes, mut not_written) = (0, 0, 0);
    let (mut deleted, mut disk_full) = (Vec::new(), Vec::new());
    for (_, sink) in std::mem::take(&mut sinks) {
        let s = sink.finish()?;
        files.extend(s.files);
        messages += s.messages;
        bytes += s.bytes_written;
        not_written += s.messages_not_written;
        deleted.extend(s.deleted);
        disk_full.extend(s.disk_full);
    }
    let _ = session.close().wait();
    let channels = accounts
        .lock()
        .map_err(|_| anyhow!("accounting poisoned"))?
        .clone();
    let summary = RemoteSummary {
        source: format!("zenoh {}", opts.endpoint),
        files,
        messages,
        bytes_written: bytes,
        lost: channels.values().map(|a| a.lost).sum(),
        channels,
        dropped: refused.dropped.load(Ordering::Relaxed),
        bad_encoding: refused.bad_encoding.load(Ordering::Relaxed),
        bad_key: refused.bad_key.load(Ordering::Relaxed),
        bad_json: refused.bad_json.load(Ordering::Relaxed),
        stopped_by,
        messages_not_written: not_written,
        deleted,
        disk_full,
    };
    tracing::info!(
        messages = summary.messages,
        files = summary.files.len(),
        lost = summary.lost,
        dropped = summary.dropped,
        stopped_by = summary.stopped_by,
        "remote logger stopped"
    );
    if let Some(path) = &opts.summary {
        delta_service::write_summary(path, &summary)?;
    }
    if summary.files.is_empty() {
        bail!("nothing was received from {}", opts.endpoint);
    }
    Ok(())
}
