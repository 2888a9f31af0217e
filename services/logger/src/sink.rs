//! The MCAP files: one channel per service with its JSON schema, chunked and indexed, rotated by
//! size or time, each file finalised (summary, indexes, footer) when it is closed.
//!
//! Crash safety: chunks are built in memory and reach the file whole (`disable_seeking` with
//! `NoSeek`, so no placeholder chunk header is ever on disk), and every finished chunk is flushed
//! to the kernel at once. A chunk is closed when it holds `chunk_size` bytes of messages or
//! `flush_interval` after its first message, whichever comes first. A process killed with SIGKILL
//! thus leaves a file that ends with its last complete chunk (plus, at most, a torn record after
//! it); a reader that does not insist on the footer (`LinearReaderOptions::with_skip_end_magic`)
//! yields every message up to there. The page cache survives the process, so no `fsync` is needed
//! for that; a finished file is `fsync`ed once when it is closed. Each file is locked (`flock`)
//! while it is written; [`crate::repair`] finalises a file whose writer died (the kernel released
//! the lock) and leaves a locked one alone.
//!
//! A full disk: before each chunk reaches the file, the free space of the directory's filesystem
//! is read (`statvfs`, once per chunk, and once a second while stopped). When writing this chunk,
//! one more and the file's summary section would leave less than `[logger].min_free_mib`, the
//! file is finalised (so the chunk, summary and footer still fit above the limit) and nothing is
//! written until the free space is back above the limit by four chunks; the next file then
//! starts. A write the kernel refuses with ENOSPC (another process filled the disk) poisons the
//! file: nothing more is written into it, it is left unfinished for [`crate::repair`] (`deltactl
//! export --repair`), and the sink waits for room the same way. Each stop is in
//! [`Sink::disk_full`]; while stopped [`Counters::disk_full`] is set for the status.
//!
//! Retention ([`crate::retention`]): after each chunk and each closed file, the oldest of the
//! logger's own closed files are deleted to keep within `[logger].max_total_mib` and
//! `[logger].max_age_h`.
//!
//! Time: `log_time` and `publish_time` of a message are the sample's `header.stamp_ns`, the
//! producer's CLOCK_MONOTONIC in ns (time since boot, comparable between the processes of one
//! machine), not wall time. Each file's `delta-rt` metadata record holds the wall-clock offset
//! (`realtime_minus_monotonic_ns`) measured when the file was opened.

use crate::json::{Channel, MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::repair;
use crate::retention::{Deletion, Retention};
use delta_config::{LogCompression, LoggerSection};
use delta_protocol::json;
use delta_protocol::{
    CameraStatus, CellName, ControllerStatus, DetectedItem, IoStatus, JointState, SetpointChunk,
    TorqueCommand,
};
use mcap::records::{MessageHeader, Metadata};
use mcap::write::NoSeek;
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime};
use thiserror::Error;

/// One received sample, as the drain loop hands it to the writer.
#[derive(Debug, Clone)]
pub enum Item {
    State(JointState),
    Torque(TorqueCommand),
    Setpoints(Box<SetpointChunk>),
    CtrlStatus(ControllerStatus),
    IoStatus(IoStatus),
    VisionItem(DetectedItem),
    CameraStatus(CameraStatus),
    /// A message already in its channel's JSON, with its `header.stamp_ns` (a remote logger's,
    /// as the bridge sent it: the same bytes a local logger writes).
    Encoded {
        channel: Channel,
        stamp_ns: u64,
        json: Vec<u8>,
    },
}

impl Item {
    pub fn channel(&self) -> Channel {
        match self {
            Item::State(_) => Channel::IoState,
            Item::Torque(_) => Channel::CtrlTorque,
            Item::Setpoints(_) => Channel::PlanSetpoints,
            Item::CtrlStatus(_) => Channel::CtrlStatus,
            Item::IoStatus(_) => Channel::IoStatus,
            Item::VisionItem(_) => Channel::VisionItems,
            Item::CameraStatus(_) => Channel::VisionStatus,
            Item::Encoded { channel, .. } => *channel,
        }
    }

    /// The sample's `header.stamp_ns`: the message's log and publish time.
    pub fn stamp_ns(&self) -> u64 {
        match self {
            Item::State(s) => s.header.stamp_ns,
            Item::Torque(t) => t.header.stamp_ns,
            Item::Setpoints(c) => c.header.stamp_ns,
            Item::CtrlStatus(s) => s.header.stamp_ns,
            Item::IoStatus(s) => s.header.stamp_ns,
            Item::VisionItem(d) => d.header.stamp_ns,
            Item::CameraStatus(c) => c.header.stamp_ns,
            Item::Encoded { stamp_ns, .. } => *stamp_ns,
        }
    }

    /// Appends the message's JSON to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        match self {
            Item::State(s) => json::encode(s, out),
            Item::Torque(t) => json::encode(t, out),
            Item::Setpoints(c) => json::encode(c.as_ref(), out),
            Item::CtrlStatus(s) => json::encode(s, out),
            Item::IoStatus(s) => json::encode(s, out),
            Item::VisionItem(d) => json::encode(d, out),
            Item::CameraStatus(c) => json::encode(c, out),
            Item::Encoded { json, .. } => {
                out.extend_from_slice(json);
                Ok(())
            }
        }
    }
}

#[derive(Debug, Error)]
pub enum SinkError {
    #[error("cannot create the log directory {path}: {source}")]
    Directory {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot create the log file {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing the log file {path} failed: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("writing the log file {path} failed: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the filesystem of the log file {path} is full (ENOSPC): {source}")]
    DiskFull {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("encoding a {channel} message as JSON failed: {source}")]
    Encode {
        channel: String,
        source: serde_json::Error,
    },
}

/// How the files are written (the `[logger]` section, resolved).
#[derive(Debug, Clone)]
pub struct SinkOptions {
    pub directory: PathBuf,
    /// File names are `<base_name>-<NNN>.mcap`, NNN counting the files of one run from 000.
    pub base_name: String,
    /// Close the file and start the next one at this many bytes.
    pub rotate_size_bytes: Option<u64>,
    /// Close the file and start the next one after this long.
    pub rotate_interval: Option<Duration>,
    /// Close a chunk at this many bytes of (uncompressed) records.
    pub chunk_size_bytes: u64,
    /// Close a chunk at the latest this long after its first message.
    pub flush_interval: Duration,
    pub compression: LogCompression,
    pub cell: CellName,
    /// Written into every file's `delta-rt` metadata record, besides the time base.
    pub metadata: BTreeMap<String, String>,
    /// Retention: the logger's closed files and the open one stay within this many bytes.
    pub max_total_bytes: Option<u64>,
    /// Retention: the logger's files closed longer ago than this are deleted.
    pub max_age: Option<Duration>,
    /// The disk-full guard: free space the file system keeps.
    pub min_free_bytes: Option<u64>,
}

impl SinkOptions {
    /// The files of `cell` as `[logger]` says (a size or interval of 0: never rotate), named
    /// `delta-<cell>-<UTC start time>Z<name_suffix>-NNN.mcap`, with the metadata every delta-rt
    /// log carries (the configuration file, the protocol version, `logger`, its pid) and `extra`.
    pub fn from_section(
        section: &LoggerSection,
        cell: &CellName,
        config_path: &Path,
        logger: String,
        name_suffix: &str,
        extra: impl IntoIterator<Item = (String, String)>,
    ) -> SinkOptions {
        let started_unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs() as i64)
            .unwrap_or(0);
        let mut metadata = BTreeMap::from([
            ("config".to_string(), config_path.display().to_string()),
            (
                "protocol_version".to_string(),
                delta_protocol::PROTOCOL_VERSION.to_string(),
            ),
            ("logger".to_string(), logger),
            ("logger_pid".to_string(), std::process::id().to_string()),
        ]);
        metadata.extend(extra);
        SinkOptions {
            directory: section.directory.clone(),
            base_name: format!(
                "delta-{cell}-{}Z{name_suffix}",
                utc_string(started_unix, "", "", "T")
            ),
            rotate_size_bytes: (section.rotate_size_mib > 0)
                .then_some(section.rotate_size_mib << 20),
            rotate_interval: (section.rotate_interval_s > 0.0)
                .then(|| Duration::from_secs_f64(section.rotate_interval_s)),
            chunk_size_bytes: section.chunk_size_kib << 10,
            flush_interval: Duration::from_secs_f64(section.flush_interval_s),
            compression: section.compression,
            cell: cell.clone(),
            metadata,
            max_total_bytes: (section.max_total_mib > 0).then_some(section.max_total_mib << 20),
            max_age: (section.max_age_h > 0.0)
                .then(|| Duration::from_secs_f64(section.max_age_h * 3600.0)),
            min_free_bytes: (section.min_free_mib > 0).then_some(section.min_free_mib << 20),
        }
    }
}

/// Counters the drain loop reads for its status (the writer runs on its own thread).
#[derive(Debug, Default)]
pub struct Counters {
    /// Bytes handed to the kernel, all files.
    pub bytes_written: AtomicU64,
    /// Files started.
    pub files: AtomicU64,
    /// Messages written into chunks.
    pub messages: AtomicU64,
    /// Messages in chunks that reached the kernel: what a SIGKILL cannot take away.
    pub messages_flushed: AtomicU64,
    /// Messages received while the disk was full, in no file.
    pub messages_not_written: AtomicU64,
    /// Not writing: the disk is full ([`Sink::disk_full`] says why).
    pub disk_full: AtomicBool,
    /// Files retention deleted.
    pub deleted_files: AtomicU64,
}

/// What was written, when the sink is finished.
#[derive(Debug, Clone)]
pub struct SinkSummary {
    pub files: Vec<PathBuf>,
    pub messages: u64,
    pub bytes_written: u64,
    pub messages_not_written: u64,
    pub deleted: Vec<Deletion>,
    pub disk_full: Vec<DiskFull>,
}

/// A stop of the writing for a full disk.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DiskFull {
    /// The file closed (finalised) before the limit, or left unfinished by ENOSPC.
    pub file: PathBuf,
    /// `min_free_mib`, or the kernel's error (`ENOSPC: ...`).
    pub cause: String,
    /// Free space of the filesystem when the writing stopped, and the limit [bytes].
    pub free_bytes: u64,
    pub min_free_bytes: u64,
    /// When it stopped [ms since the Unix epoch].
    pub stopped_unix_ms: u64,
    /// The file the writing resumed in (`null`: it had not when the logger stopped).
    pub resumed_in: Option<PathBuf>,
}

/// Free bytes of the filesystem of `dir` for an unprivileged writer (`statvfs` `f_bavail`).
pub fn free_bytes(dir: &Path) -> std::io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).map_err(std::io::Error::other)?;
    // SAFETY: an all-zero statvfs is a valid value of the plain C struct.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: the path is NUL-terminated and `s` is a valid statvfs to write into.
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(s.f_bavail as u64 * s.f_frsize as u64)
}

/// Whether an error is the kernel's ENOSPC.
fn is_enospc(e: &std::io::Error) -> bool {
    e.raw_os_error() == Some(libc::ENOSPC)
}

impl SinkError {
    /// The ENOSPC under this error, if it is one.
    fn enospc(&self) -> Option<&std::io::Error> {
        match self {
            SinkError::DiskFull { source, .. } => Some(source),
            SinkError::Create { source, .. } | SinkError::Io { source, .. }
                if is_enospc(source) =>
            {
                Some(source)
            }
            SinkError::Mcap {
                source: mcap::McapError::Io(e),
                ..
            } if is_enospc(e) => Some(e),
            _ => None,
        }
    }
}

/// Bytes that reached the file, counted for rotation and the status. After an ENOSPC it refuses
/// every write without touching the file: what the kernel took stays as it is, and dropping the
/// writer (whose drop would finish the file) adds nothing a repair would have to cut.
struct CountingFile {
    file: std::fs::File,
    written: u64,
    total: Arc<Counters>,
    poisoned: bool,
}

impl Write for CountingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.poisoned {
            return Err(std::io::Error::from_raw_os_error(libc::ENOSPC));
        }
        let n = self.file.write(buf).inspect_err(|e| {
            if is_enospc(e) {
                self.poisoned = true;
            }
        })?;
        self.written += n as u64;
        self.total
            .bytes_written
            .fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

type McapWriter = mcap::Writer<NoSeek<BufWriter<CountingFile>>>;

struct OpenFile {
    writer: McapWriter,
    path: PathBuf,
    channel_ids: [u16; Channel::ALL.len()],
    sequence: [u32; Channel::ALL.len()],
    opened: Instant,
    /// Bytes of records in the open chunk, and when its first message came.
    chunk_bytes: u64,
    chunk_started: Option<Instant>,
    messages: u64,
    /// Chunks written into the file (each adds to its summary section).
    chunks: u64,
}

/// Room the summary section of a file takes: statistics, schemas, channels, metadata indexes,
/// plus a chunk index and message indexes per chunk.
const SUMMARY_BASE_BYTES: u64 = 64 * 1024;
const SUMMARY_BYTES_PER_CHUNK: u64 = 256;
/// While stopped for a full disk, how often the free space is read.
const FREE_CHECK_INTERVAL: Duration = Duration::from_secs(1);
/// How often retention looks at the files' ages.
const AGE_CHECK_INTERVAL: Duration = Duration::from_secs(10);

/// The writing stopped for a full disk.
struct Stopped {
    checked: Instant,
}

/// The writer of a run's MCAP files.
pub struct Sink {
    opts: SinkOptions,
    current: Option<OpenFile>,
    files: Vec<PathBuf>,
    /// `Counters::bytes_written` when the current file was opened.
    bytes_at_open: u64,
    counters: Arc<Counters>,
    closing: Box<dyn FnMut() -> BTreeMap<String, String> + Send>,
    scratch: Vec<u8>,
    retention: Option<Retention>,
    age_checked: Instant,
    stopped: Option<Stopped>,
    disk_full: Vec<DiskFull>,
}

/// Record overhead of one message inside a chunk: opcode, length, channel, sequence, two times.
const MESSAGE_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

impl Sink {
    /// Creates the directory if needed and opens the first file. `closing` is called whenever a
    /// file is closed; what it returns goes into that file's `delta-logger` metadata record (the
    /// accounting at that point).
    pub fn new(
        opts: SinkOptions,
        counters: Arc<Counters>,
        closing: Box<dyn FnMut() -> BTreeMap<String, String> + Send>,
    ) -> Result<Sink, SinkError> {
        std::fs::create_dir_all(&opts.directory).map_err(|source| SinkError::Directory {
            path: opts.directory.clone(),
            source,
        })?;
        let retention = Retention::open(
            &opts.directory,
            opts.cell.as_str(),
            opts.max_total_bytes,
            opts.max_age,
        );
        let mut sink = Sink {
            opts,
            current: None,
            files: Vec::new(),
            bytes_at_open: 0,
            retention,
            counters,
            closing,
            scratch: Vec::with_capacity(8192),
            age_checked: Instant::now(),
            stopped: None,
            disk_full: Vec::new(),
        };
        if let Some(r) = sink.retention.as_mut() {
            let n = r.enforce(0, SystemTime::now());
            sink.counters
                .deleted_files
                .fetch_add(n as u64, Ordering::Relaxed);
        }
        sink.open_next()?;
        Ok(sink)
    }

    /// The stops for a full disk so far.
    pub fn disk_full(&self) -> &[DiskFull] {
        &self.disk_full
    }

    /// The most a chunk adds to the file: a full chunk, one more message, compression's worst.
    fn chunk_bound(&self) -> u64 {
        self.opts.chunk_size_bytes + self.opts.chunk_size_bytes / 64 + 128 * 1024
    }

    /// Whether this chunk, one more and the summary section leave `min_free_bytes` free; the free
    /// space read, when the guard is on.
    fn room_for_chunk(&self) -> Result<Option<u64>, SinkError> {
        let (Some(min_free), Some(f)) = (self.opts.min_free_bytes, self.current.as_ref()) else {
            return Ok(None);
        };
        let free = free_bytes(&self.opts.directory).map_err(|source| SinkError::Io {
            path: self.opts.directory.clone(),
            source,
        })?;
        let need =
            2 * self.chunk_bound() + SUMMARY_BASE_BYTES + SUMMARY_BYTES_PER_CHUNK * (f.chunks + 2);
        Ok((free < min_free.saturating_add(need)).then_some(free))
    }

    /// Stops writing: the open file is finalised (`free` was read before) or, after an ENOSPC,
    /// dropped as the kernel left it.
    fn stop_writing(&mut self, cause: String, free: Option<u64>, finalise: bool) {
        let file = self.files.last().cloned().unwrap_or_default();
        if finalise {
            if let Err(e) = self.close_current() {
                tracing::error!("{e}");
            }
        } else {
            // Its CountingFile refuses every write now: the drop adds nothing to the file.
            self.current = None;
        }
        let free = free.unwrap_or_else(|| free_bytes(&self.opts.directory).unwrap_or(0));
        let min_free = self.opts.min_free_bytes.unwrap_or(0);
        tracing::error!(
            file = %file.display(),
            free_bytes = free,
            min_free_bytes = min_free,
            cause = %cause,
            finalised = finalise,
            "the log directory's disk is full: not writing until there is room"
        );
        self.disk_full.push(DiskFull {
            file,
            cause,
            free_bytes: free,
            min_free_bytes: min_free,
            stopped_unix_ms: SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_millis() as u64),
            resumed_in: None,
        });
        self.stopped = Some(Stopped {
            checked: Instant::now(),
        });
        self.counters.disk_full.store(true, Ordering::Relaxed);
    }

    /// An error of the open file: an ENOSPC stops the writing (the file is left for a repair),
    /// anything else is returned.
    fn on_error(&mut self, e: SinkError) -> Result<(), SinkError> {
        let Some(source) = e.enospc() else {
            return Err(e);
        };
        // The file being written is the last one started (a failed close has let go of it).
        let path = self.files.last().cloned().unwrap_or_default();
        let cause = SinkError::DiskFull {
            path: path.clone(),
            source: std::io::Error::from_raw_os_error(
                source.raw_os_error().unwrap_or(libc::ENOSPC),
            ),
        }
        .to_string();
        tracing::error!(
            file = %path.display(),
            "{cause}; the file is left unfinished (`deltactl export --repair` finalises it)"
        );
        self.stop_writing(cause, None, false);
        Ok(())
    }

    /// While stopped: once a second, whether there is room again (four chunks and a summary above
    /// the limit), and then the next file.
    fn resume_if_room(&mut self, now: Instant) -> Result<(), SinkError> {
        let Some(s) = self.stopped.as_mut() else {
            return Ok(());
        };
        if now.duration_since(s.checked) < FREE_CHECK_INTERVAL {
            return Ok(());
        }
        s.checked = now;
        let free = free_bytes(&self.opts.directory).unwrap_or(0);
        let need =
            self.opts.min_free_bytes.unwrap_or(0) + 4 * self.chunk_bound() + SUMMARY_BASE_BYTES;
        if free < need {
            return Ok(());
        }
        self.stopped = None;
        self.counters.disk_full.store(false, Ordering::Relaxed);
        match self.open_next() {
            Ok(()) => {
                let path = self.current_path().map(Path::to_path_buf);
                tracing::info!(file = ?path, free_bytes = free, "room on the disk again: writing");
                if let Some(d) = self.disk_full.last_mut() {
                    d.resumed_in = path;
                }
                Ok(())
            }
            Err(e) => self.on_error(e),
        }
    }

    /// Retention after a chunk or a file.
    fn enforce_retention(&mut self) {
        let open = self.current.as_ref().map_or(0, |_| self.file_bytes());
        if let Some(r) = self.retention.as_mut() {
            let n = r.enforce(open, SystemTime::now());
            self.counters
                .deleted_files
                .fetch_add(n as u64, Ordering::Relaxed);
        }
    }

    /// The file being written.
    pub fn current_path(&self) -> Option<&Path> {
        self.current.as_ref().map(|f| f.path.as_path())
    }

    /// Every file started so far.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    fn file_bytes(&self) -> u64 {
        self.counters
            .bytes_written
            .load(Ordering::Relaxed)
            .saturating_sub(self.bytes_at_open)
    }

    fn open_next(&mut self) -> Result<(), SinkError> {
        let index = self.files.len();
        let mut path = self
            .opts
            .directory
            .join(format!("{}-{index:03}.mcap", self.opts.base_name));
        let mut attempt = 0;
        let file = loop {
            let taken = match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                // Locked for as long as it is written, so that a repair leaves it alone. A repair
                // that took the lock first (it found the file empty) or renamed a file over the
                // name in between makes this name taken too.
                Ok(f) => match repair::try_lock(&f)
                    .and_then(|locked| Ok(locked && repair::names_file(&path, &f)?))
                {
                    Ok(true) => break f,
                    Ok(false) => true,
                    Err(source) => return Err(SinkError::Create { path, source }),
                },
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => true,
                Err(source) => return Err(SinkError::Create { path, source }),
            };
            if taken && attempt < 100 {
                attempt += 1;
                path = self
                    .opts
                    .directory
                    .join(format!("{}-{index:03}-{attempt}.mcap", self.opts.base_name));
            } else {
                return Err(SinkError::Create {
                    path,
                    source: std::io::ErrorKind::AlreadyExists.into(),
                });
            }
        };
        self.bytes_at_open = self.counters.bytes_written.load(Ordering::Relaxed);
        let counting = CountingFile {
            file,
            written: 0,
            total: self.counters.clone(),
            poisoned: false,
        };
        match self.write_header(counting, &path, index) {
            Ok((writer, channel_ids)) => {
                tracing::info!(file = %path.display(), "logging to");
                self.files.push(path.clone());
                self.counters.files.fetch_add(1, Ordering::Relaxed);
                self.current = Some(OpenFile {
                    writer,
                    path,
                    channel_ids,
                    sequence: [0; Channel::ALL.len()],
                    opened: Instant::now(),
                    chunk_bytes: 0,
                    chunk_started: None,
                    messages: 0,
                    chunks: 0,
                });
                Ok(())
            }
            Err(e) => {
                // A file that holds no message yet: nothing is lost with it.
                let _ = std::fs::remove_file(&path);
                Err(e)
            }
        }
    }

    /// The header, schemas, channels and `delta-rt` metadata of a file, flushed to it.
    fn write_header(
        &mut self,
        counting: CountingFile,
        path: &Path,
        index: usize,
    ) -> Result<(McapWriter, [u16; Channel::ALL.len()]), SinkError> {
        let mcap_err = |source| SinkError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let compression = match self.opts.compression {
            LogCompression::Zstd => Some(mcap::Compression::Zstd),
            LogCompression::None => None,
        };
        let options = write_options(compression)
            .library(format!("delta-logger {}", env!("CARGO_PKG_VERSION")));
        let mut writer = options
            .create(NoSeek::new(BufWriter::with_capacity(256 * 1024, counting)))
            .map_err(mcap_err)?;
        let mut channel_ids = [0u16; Channel::ALL.len()];
        for channel in Channel::ALL {
            let schema =
                serde_json::to_vec(&channel.schema()).map_err(|source| SinkError::Encode {
                    channel: channel.schema_name(),
                    source,
                })?;
            let schema_id = writer
                .add_schema(&channel.schema_name(), SCHEMA_ENCODING, &schema)
                .map_err(mcap_err)?;
            let metadata = BTreeMap::from([
                ("service".to_string(), channel.service(&self.opts.cell)),
                ("iceoryx2_type".to_string(), channel.type_name().to_string()),
                ("cycle".to_string(), channel.cycle_meaning().to_string()),
                (
                    "time".to_string(),
                    "log_time = publish_time = header.stamp_ns (CLOCK_MONOTONIC ns)".to_string(),
                ),
            ]);
            channel_ids[channel.index()] = writer
                .add_channel(
                    schema_id,
                    &channel.topic(&self.opts.cell),
                    MESSAGE_ENCODING,
                    &metadata,
                )
                .map_err(mcap_err)?;
        }
        let mut metadata = self.opts.metadata.clone();
        metadata.extend(time_base());
        metadata.insert("cell".into(), self.opts.cell.to_string());
        metadata.insert("file_index".into(), index.to_string());
        if let Some(previous) = self.files.last() {
            metadata.insert("previous_file".into(), previous.display().to_string());
        }
        writer
            .write_metadata(&Metadata {
                name: "delta-rt".into(),
                metadata,
            })
            .map_err(mcap_err)?;
        // The header, schemas, channels and metadata reach the file at once: even a file killed
        // before its first chunk says what it is.
        writer.flush().map_err(mcap_err)?;
        Ok((writer, channel_ids))
    }

    /// Writes one sample as a message of its channel; closes the chunk when it is full and
    /// rotates the file when it is due.
    pub fn write(&mut self, item: &Item) -> Result<(), SinkError> {
        let channel = item.channel();
        self.scratch.clear();
        item.encode(&mut self.scratch)
            .map_err(|source| SinkError::Encode {
                channel: channel.schema_name(),
                source,
            })?;
        let Some(f) = self.current.as_mut() else {
            // Stopped for a full disk.
            self.counters
                .messages_not_written
                .fetch_add(1, Ordering::Relaxed);
            return Ok(());
        };
        let i = channel.index();
        let stamp = item.stamp_ns();
        let header = MessageHeader {
            channel_id: f.channel_ids[i],
            sequence: f.sequence[i],
            log_time: stamp,
            publish_time: stamp,
        };
        f.sequence[i] = f.sequence[i].wrapping_add(1);
        f.writer
            .write_to_known_channel(&header, &self.scratch)
            .map_err(|source| SinkError::Mcap {
                path: f.path.clone(),
                source,
            })?;
        f.messages += 1;
        f.chunk_bytes += self.scratch.len() as u64 + MESSAGE_OVERHEAD;
        if f.chunk_started.is_none() {
            f.chunk_started = Some(Instant::now());
        }
        self.counters.messages.fetch_add(1, Ordering::Relaxed);
        if f.chunk_bytes >= self.opts.chunk_size_bytes {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk (compress, write, index) and hands it to the kernel; first stops
    /// writing if the disk-full guard says so.
    pub fn flush(&mut self) -> Result<(), SinkError> {
        let r = self.flush_chunk();
        r.or_else(|e| self.on_error(e))
    }

    fn flush_chunk(&mut self) -> Result<(), SinkError> {
        if self
            .current
            .as_ref()
            .is_none_or(|f| f.chunk_started.is_none())
        {
            return Ok(());
        }
        if let Some(free) = self.room_for_chunk()? {
            let min = self.opts.min_free_bytes.unwrap_or(0);
            self.stop_writing(
                format!(
                    "min_free_mib: {free} bytes free, {min} to keep, less than two chunks and a \
                     summary between them"
                ),
                Some(free),
                true,
            );
            return Ok(());
        }
        let Some(f) = self.current.as_mut() else {
            return Ok(());
        };
        f.writer.flush().map_err(|source| SinkError::Mcap {
            path: f.path.clone(),
            source,
        })?;
        f.chunk_bytes = 0;
        f.chunk_started = None;
        f.chunks += 1;
        let total = self.counters.messages.load(Ordering::Relaxed);
        self.counters
            .messages_flushed
            .store(total, Ordering::Relaxed);
        tracing::debug!(
            messages_flushed = total,
            file = %f.path.display(),
            "chunk flushed"
        );
        self.enforce_retention();
        self.rotate_if_due()
    }

    /// When the open chunk must be closed or the file rotated at the latest (while stopped for a
    /// full disk: when to look at the free space again).
    pub fn next_deadline(&self) -> Option<Instant> {
        if let Some(s) = &self.stopped {
            return Some(s.checked + FREE_CHECK_INTERVAL);
        }
        let f = self.current.as_ref()?;
        let flush = f.chunk_started.map(|t| t + self.opts.flush_interval);
        let rotate = self.opts.rotate_interval.map(|d| f.opened + d);
        match (flush, rotate) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Closes the chunk or rotates the file if its time has come; applies the age limit; while
    /// stopped for a full disk, resumes once there is room.
    pub fn tick(&mut self, now: Instant) -> Result<(), SinkError> {
        if now.duration_since(self.age_checked) >= AGE_CHECK_INTERVAL {
            self.age_checked = now;
            self.enforce_retention();
        }
        self.resume_if_room(now)?;
        let Some(f) = self.current.as_ref() else {
            return Ok(());
        };
        if f.chunk_started
            .is_some_and(|t| now.duration_since(t) >= self.opts.flush_interval)
        {
            self.flush()?;
        }
        let r = self.rotate_if_due();
        r.or_else(|e| self.on_error(e))
    }

    fn rotate_if_due(&mut self) -> Result<(), SinkError> {
        let Some(f) = self.current.as_ref() else {
            return Ok(());
        };
        let by_size = self
            .opts
            .rotate_size_bytes
            .is_some_and(|limit| self.file_bytes() >= limit);
        let by_time = self
            .opts
            .rotate_interval
            .is_some_and(|d| f.opened.elapsed() >= d);
        if (by_size || by_time) && f.messages > 0 {
            self.close_current()?;
            self.open_next()?;
        }
        Ok(())
    }

    fn close_current(&mut self) -> Result<(), SinkError> {
        let Some(mut f) = self.current.take() else {
            return Ok(());
        };
        let path = f.path.clone();
        let mcap_err = |source| SinkError::Mcap {
            path: path.clone(),
            source,
        };
        let closing = (self.closing)();
        f.writer
            .write_metadata(&Metadata {
                name: "delta-logger".into(),
                metadata: closing,
            })
            .map_err(mcap_err)?;
        f.writer.finish().map_err(mcap_err)?;
        let io_err = |source| SinkError::Io {
            path: path.clone(),
            source,
        };
        let buffered = f.writer.into_inner().into_inner();
        let counting = buffered.into_inner().map_err(|e| io_err(e.into_error()))?;
        counting.file.sync_all().map_err(io_err)?;
        let total = self.counters.messages.load(Ordering::Relaxed);
        self.counters
            .messages_flushed
            .store(total, Ordering::Relaxed);
        tracing::info!(
            file = %path.display(),
            messages = f.messages,
            bytes = counting.written,
            "log file finalised"
        );
        if let Some(r) = self.retention.as_mut() {
            r.closed(&path);
        }
        self.enforce_retention();
        Ok(())
    }

    /// Finalises the open file and returns what was written. A disk that refuses the last file
    /// leaves it unfinished (for a repair) and is in [`SinkSummary::disk_full`], not an error.
    pub fn finish(mut self) -> Result<SinkSummary, SinkError> {
        let r = self.close_current();
        r.or_else(|e| self.on_error(e))?;
        Ok(SinkSummary {
            files: self.files.clone(),
            messages: self.counters.messages.load(Ordering::Relaxed),
            bytes_written: self.counters.bytes_written.load(Ordering::Relaxed),
            messages_not_written: self.counters.messages_not_written.load(Ordering::Relaxed),
            deleted: self
                .retention
                .as_ref()
                .map(|r| r.deletions().to_vec())
                .unwrap_or_default(),
            disk_full: self.disk_full.clone(),
        })
    }
}

/// How the logger writes MCAP: chunks built in memory and written whole (`disable_seeking`, for
/// a `NoSeek` output), closed only when the caller flushes, compressed on the writing thread. The
/// sink and the repair of an unfinished file ([`crate::repair`]) both write with these.
pub fn write_options(compression: Option<mcap::Compression>) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(compression)
        .compression_threads(0)
        .chunk_size(None)
        .disable_seeking(true)
}

/// CLOCK_REALTIME and CLOCK_MONOTONIC read back to back, and the offset between them.
fn time_base() -> BTreeMap<String, String> {
    let mono = delta_rt_support::monotonic_ns();
    let real = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let offset = real as i128 - i128::from(mono);
    BTreeMap::from([
        (
            "time_base".to_string(),
            "message log_time and publish_time are the sample's header.stamp_ns: the producer's \
             CLOCK_MONOTONIC in ns (time since boot), not wall time; wall time = stamp + \
             realtime_minus_monotonic_ns"
                .to_string(),
        ),
        ("opened_monotonic_ns".to_string(), mono.to_string()),
        ("opened_realtime_ns".to_string(), real.to_string()),
        (
            "opened_utc".to_string(),
            utc_string((real / 1_000_000_000) as i64, "-", ":", " "),
        ),
        (
            "realtime_minus_monotonic_ns".to_string(),
            offset.to_string(),
        ),
    ])
}

/// `YYYY<d>MM<d>DD<sep>hh<t>mm<t>ss` (UTC) of a Unix time in seconds.
pub fn utc_string(unix_s: i64, date_sep: &str, time_sep: &str, sep: &str) -> String {
    let days = unix_s.div_euclid(86_400);
    let secs = unix_s.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{date_sep}{month:02}{date_sep}{day:02}{sep}{:02}{time_sep}{:02}{time_sep}{:02}",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{Epoch, Header};
    use mcap::sans_io::LinearReaderOptions;

    fn options(dir: &Path) -> SinkOptions {
        SinkOptions {
            directory: dir.to_path_buf(),
            base_name: "unit".into(),
            rotate_size_bytes: None,
            rotate_interval: None,
            chunk_size_bytes: 16 * 1024,
            flush_interval: Duration::from_secs(60),
            compression: LogCompression::Zstd,
            cell: CellName::new("cell0").unwrap(),
            metadata: BTreeMap::new(),
            max_total_bytes: None,
            max_age: None,
            min_free_bytes: None,
        }
    }

    fn torque(k: u64) -> Item {
        Item::Torque(TorqueCommand::new(
            Header::new(k, 1_000 + k, Epoch::from_raw(5).unwrap()),
            9,
            [k as f64, 0.5, -0.25],
        ))
    }

    fn tmp(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("delta-logger-unit-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn sink(opts: SinkOptions) -> Sink {
        Sink::new(
            opts,
            Arc::new(Counters::default()),
            Box::new(|| BTreeMap::from([("gaps".to_string(), "0".to_string())])),
        )
        .unwrap()
    }

    #[test]
    fn utc_dates() {
        assert_eq!(utc_string(0, "-", ":", " "), "1970-01-01 00:00:00");
        assert_eq!(utc_string(951_782_400, "", "", "T"), "20000229T000000");
        assert_eq!(
            utc_string(1_778_567_040, "-", ":", " "),
            "2026-05-12 06:24:00"
        );
    }

    #[test]
    fn a_finished_file_has_summary_channels_and_messages() {
        let dir = tmp("finish");
        let mut s = sink(options(&dir));
        for k in 0..1000 {
            s.write(&torque(k)).unwrap();
        }
        let summary = s.finish().unwrap();
        assert_eq!(summary.files.len(), 1);
        let bytes = std::fs::read(&summary.files[0]).unwrap();
        let index = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("summary section");
        assert!(index.chunk_indexes.len() > 1, "16 KiB chunks");
        assert_eq!(
            index.channels.len(),
            Channel::ALL.len(),
            "every service has its channel"
        );
        assert_eq!(index.stats.as_ref().unwrap().message_count, 1000);
        let mut k = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(
                m.channel.topic,
                Channel::CtrlTorque.topic(&options(&dir).cell)
            );
            assert_eq!(m.log_time, 1_000 + k);
            assert_eq!(m.publish_time, m.log_time);
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(v["tau"][0].as_f64().unwrap(), k as f64);
            k += 1;
        }
        assert_eq!(k, 1000);
        let meta: Vec<String> = index
            .metadata_indexes
            .iter()
            .map(|m| m.name.clone())
            .collect();
        assert_eq!(meta, ["delta-rt", "delta-logger"]);
        let rt = mcap::read::metadata(&bytes, &index.metadata_indexes[0]).unwrap();
        assert!(rt.metadata["time_base"].contains("CLOCK_MONOTONIC"));
        assert!(
            rt.metadata["realtime_minus_monotonic_ns"]
                .parse::<i128>()
                .is_ok()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_unfinished_file_reads_up_to_its_last_chunk() {
        let dir = tmp("unfinished");
        let mut s = sink(options(&dir));
        for k in 0..500 {
            s.write(&torque(k)).unwrap();
        }
        s.flush().unwrap();
        let flushed = s.counters.messages_flushed.load(Ordering::Relaxed);
        for k in 500..520 {
            s.write(&torque(k)).unwrap();
        }
        let path = s.current_path().unwrap().to_path_buf();
        // What a SIGKILL leaves: the file as the kernel has it, the open chunk never written.
        let bytes = std::fs::read(&path).unwrap();
        drop(s);
        assert!(
            mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none()
        );
        let n = mcap::io::MessageReader::new_with_options(
            std::io::Cursor::new(&bytes),
            LinearReaderOptions::default().with_skip_end_magic(true),
        )
        .take_while(Result::is_ok)
        .count() as u64;
        assert_eq!(n, flushed);
        assert_eq!(n, 500);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rotation_by_size_finalises_every_file() {
        let dir = tmp("rotate");
        let mut o = options(&dir);
        o.rotate_size_bytes = Some(20_000);
        o.compression = LogCompression::None;
        let mut s = sink(o);
        for k in 0..3000 {
            s.write(&torque(k)).unwrap();
        }
        let summary = s.finish().unwrap();
        assert!(summary.files.len() >= 3, "{:?}", summary.files);
        let mut next = 0;
        for f in &summary.files {
            let bytes = std::fs::read(f).unwrap();
            assert!(
                mcap::Summary::read(&bytes).unwrap().is_some(),
                "{f:?} finalised"
            );
            for m in mcap::MessageStream::new(&bytes).unwrap() {
                let v: serde_json::Value = serde_json::from_slice(&m.unwrap().data).unwrap();
                assert_eq!(
                    v["header"]["cycle"], next,
                    "nothing lost or repeated at a rotation"
                );
                next += 1;
            }
        }
        assert_eq!(next, 3000);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
