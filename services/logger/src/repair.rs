//! Finalising MCAP files that a killed writer left unfinished, so that the readers that insist on
//! the footer (the Python `mcap` package's `make_reader`, Foxglove, indexed readers) open them.
//!
//! A file cut short by a SIGKILL of the logger ends with its last complete chunk, plus at most a
//! torn record after it (see [`crate::sink`]). The repair reads its records in order (each chunk
//! decoded and its CRC checked) and writes them again through the `mcap` crate's writer with the
//! logger's own options ([`sink::write_options`]), one chunk for each complete chunk of the file,
//! so the result has what a finished logger writes: message indexes after each chunk, then the
//! summary section (schemas, channels, statistics, chunk and metadata indexes), the footer and the
//! end magic. The first record that is cut short or does not decode ends the data: it and
//! everything after it are dropped, and counted. A `delta-logger-repair` metadata record in the
//! repaired file says what was kept and dropped.
//!
//! The repair cannot lose what it started with: it writes `.<name>.repair.tmp` in the same
//! directory, `fsync`s it, renames it over the original and `fsync`s the directory.
//!
//! Who is writing a file: the logger holds an exclusive advisory lock (`flock`, [`try_lock`]) on
//! every file it writes, from creating it until it is finalised. The kernel releases the lock when
//! the process dies, SIGKILL included. A file whose lock another process holds is being written and
//! is left alone.

use crate::sink;
use mcap::records::{self, ChunkHeader, Record};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use thiserror::Error;

/// The name of the metadata record a repair adds to the file.
pub const REPAIR_METADATA: &str = "delta-logger-repair";

/// What [`repair_file`] did with one file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    /// It ends with a footer and the end magic: left as it is.
    Finalised,
    /// Rewritten with its summary section and footer.
    Repaired(Repaired),
    /// Another process holds the writer's lock on it: it is being written, left alone.
    InUse,
    /// It does not start with the MCAP magic: left alone.
    NotMcap,
}

/// What a repair kept and dropped.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Repaired {
    /// Messages in the repaired file.
    pub messages_kept: u64,
    /// Complete chunks of the original, one chunk each in the repaired file.
    pub chunks_kept: u64,
    /// Bytes of the original up to the end of its last complete record.
    pub bytes_kept: u64,
    /// Bytes of the original after that: the first record cut short or not decodable, and
    /// everything after it.
    pub bytes_dropped: u64,
    /// Whole messages that could still be read in the dropped bytes: a chunk cut short holds
    /// some, but its CRC cannot be checked, so they are not kept. (The messages of a chunk that
    /// never reached the file are not counted anywhere.)
    pub messages_dropped: u64,
    /// What the dropped bytes were; `None` when nothing was dropped.
    pub dropped: Option<String>,
    /// Size of the original and of the repaired file.
    pub original_bytes: u64,
    pub repaired_bytes: u64,
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Outcome::Finalised => f.write_str("finalised already, left as it is"),
            Outcome::InUse => f.write_str(
                "being written by another process (it holds the writer's lock), left alone",
            ),
            Outcome::NotMcap => {
                f.write_str("not an MCAP file (it does not start with the MCAP magic), left alone")
            }
            Outcome::Repaired(r) => {
                write!(
                    f,
                    "repaired: kept {} messages in {} chunks ({} of {} bytes), dropped {} \
                     messages and {} bytes",
                    r.messages_kept,
                    r.chunks_kept,
                    r.bytes_kept,
                    r.original_bytes,
                    r.messages_dropped,
                    r.bytes_dropped
                )?;
                if let Some(why) = &r.dropped {
                    write!(f, " ({why})")?;
                }
                Ok(())
            }
        }
    }
}

#[derive(Debug, Error)]
pub enum RepairError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: rewriting it failed: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error(
        "{path}: the chunk at byte {offset} is compressed with {compression:?}, which this build \
         cannot read (zstd and uncompressed only); the file is left as it is"
    )]
    UnsupportedCompression {
        path: PathBuf,
        offset: u64,
        compression: String,
    },
    #[error("{path}: it was replaced while being opened, again and again; left alone")]
    Unstable { path: PathBuf },
    #[error("{path}: the repair was stopped before it was done; the file is left as it was")]
    Stopped { path: PathBuf },
}

/// One file of a directory and what its repair did (or why it failed; the file is then unchanged).
#[derive(Debug)]
pub struct FileRepair {
    pub file: PathBuf,
    pub result: Result<Outcome, RepairError>,
}

/// Takes the exclusive advisory lock that marks a file as being written; `false` if another
/// process holds it. The lock lasts as long as `file` is open.
pub fn try_lock(file: &File) -> std::io::Result<bool> {
    match file.try_lock() {
        Ok(()) => Ok(true),
        Err(std::fs::TryLockError::WouldBlock) => Ok(false),
        Err(std::fs::TryLockError::Error(e)) => Err(e),
    }
}

/// Whether `path` still names the file that `file` was opened on (a repair renames a new file
/// over the old name).
pub fn names_file(path: &Path, file: &File) -> std::io::Result<bool> {
    let (a, b) = (std::fs::metadata(path)?, file.metadata()?);
    Ok(a.dev() == b.dev() && a.ino() == b.ino())
}

/// The `*.mcap` files in `dir`, in name order (none if it does not exist).
pub fn mcap_files(dir: &Path) -> Result<Vec<PathBuf>, RepairError> {
    let io_err = |source| RepairError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err(e)),
    };
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(io_err)?;
        let path = entry.path();
        let is_file = entry.file_type().map_err(io_err)?.is_file();
        if is_file && path.extension().is_some_and(|x| x == "mcap") {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Repairs every `*.mcap` file in `dir` that a killed writer left unfinished (in name order).
pub fn repair_directory(dir: &Path) -> Result<Vec<FileRepair>, RepairError> {
    Ok(mcap_files(dir)?
        .into_iter()
        .map(|file| FileRepair {
            result: repair_file(&file),
            file,
        })
        .collect())
}

/// Finalises `path` if a killed writer left it unfinished (see the module documentation).
pub fn repair_file(path: &Path) -> Result<Outcome, RepairError> {
    repair_file_unless(path, &AtomicBool::new(false))
}

/// [`repair_file`], given up as soon as `stop` is set ([`RepairError::Stopped`]; the file is
/// unchanged and the temporary file removed).
pub fn repair_file_unless(path: &Path, stop: &AtomicBool) -> Result<Outcome, RepairError> {
    let io_err = |source| RepairError::Io {
        path: path.to_path_buf(),
        source,
    };
    // A repair that renamed its result over the name between our open and our lock leaves us
    // holding the old file: open the name again.
    for _ in 0..3 {
        let file = File::open(path).map_err(io_err)?;
        if !try_lock(&file).map_err(io_err)? {
            return Ok(Outcome::InUse);
        }
        if names_file(path, &file).map_err(io_err)? {
            return repair_locked(path, file, stop);
        }
    }
    Err(RepairError::Unstable {
        path: path.to_path_buf(),
    })
}

/// Footer record (opcode, length, three fields) and end magic: the last 37 bytes of a finalised file.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 20 + 8;
/// Opcode and length of a record.
const RECORD_PREFIX: u64 = 1 + 8;

/// Whether the file ends with a footer record and the end magic: its writer finished it.
pub fn is_finalised(path: &Path) -> Result<bool, RepairError> {
    let io_err = |source| RepairError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = File::open(path).map_err(io_err)?;
    let len = file.metadata().map_err(io_err)?.len();
    ends_with_footer(&mut file, len).map_err(io_err)
}

fn ends_with_footer(input: &mut (impl Read + Seek), len: u64) -> std::io::Result<bool> {
    if len < mcap::MAGIC.len() as u64 + FOOTER_AND_MAGIC {
        return Ok(false);
    }
    let mut tail = [0u8; FOOTER_AND_MAGIC as usize];
    input.seek(SeekFrom::Start(len - FOOTER_AND_MAGIC))?;
    input.read_exact(&mut tail)?;
    let footer_len = u64::from_le_bytes(tail[1..9].try_into().expect("8 bytes"));
    Ok(tail[0] == records::op::FOOTER && footer_len == 20 && tail[29..] == *mcap::MAGIC)
}

fn repair_locked(path: &Path, file: File, stop: &AtomicBool) -> Result<Outcome, RepairError> {
    let io_err = |source| RepairError::Io {
        path: path.to_path_buf(),
        source,
    };
    let len = file.metadata().map_err(io_err)?.len();
    let mut input = BufReader::with_capacity(1 << 20, file);
    let magic_len = len.min(mcap::MAGIC.len() as u64) as usize;
    let mut magic = [0u8; 8];
    input.read_exact(&mut magic[..magic_len]).map_err(io_err)?;
    if magic[..magic_len] != mcap::MAGIC[..magic_len] {
        return Ok(Outcome::NotMcap);
    }
    if magic_len == mcap::MAGIC.len() {
        if ends_with_footer(&mut input, len).map_err(io_err)? {
            return Ok(Outcome::Finalised);
        }
        input
            .seek(SeekFrom::Start(magic_len as u64))
            .map_err(io_err)?;
    }

    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.repair.tmp"));
    let mut out = Output {
        path: path.to_path_buf(),
        tmp: tmp.clone(),
        header: None,
        pending: Vec::new(),
        writer: None,
    };
    let result = copy_records(&mut input, len, magic_len as u64, &mut out, stop);
    let written = result.and_then(|summary| out.finish(summary, len));
    match written {
        Ok((repaired, file)) => {
            // The original's permissions, then the durable swap.
            let mode = input.get_ref().metadata().map_err(io_err)?.permissions();
            std::fs::set_permissions(&tmp, mode).map_err(io_err)?;
            drop(file);
            std::fs::rename(&tmp, path).map_err(io_err)?;
            if let Some(dir) = path.parent() {
                let dir = if dir.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    dir
                };
                File::open(dir).and_then(|d| d.sync_all()).map_err(io_err)?;
            }
            Ok(Outcome::Repaired(repaired))
        }
        Err(e) => {
            drop(out);
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

type McapWriter = mcap::Writer<mcap::write::NoSeek<BufWriter<File>>>;

/// The repaired file being written. The writer is made at the first chunk (its compression is the
/// repaired file's); the records before it wait in `pending`.
struct Output {
    path: PathBuf,
    tmp: PathBuf,
    header: Option<records::Header>,
    pending: Vec<Record<'static>>,
    writer: Option<McapWriter>,
}

/// What the walk over the original found.
#[derive(Default)]
struct Walk {
    messages_kept: u64,
    chunks_kept: u64,
    bytes_kept: u64,
    messages_dropped: u64,
    dropped: Option<String>,
}

impl Output {
    fn mcap_err(&self) -> impl Fn(mcap::McapError) -> RepairError + '_ {
        |source| RepairError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn writer(
        &mut self,
        compression: Option<mcap::Compression>,
    ) -> Result<&mut McapWriter, RepairError> {
        if self.writer.is_none() {
            let file = File::create(&self.tmp).map_err(|source| RepairError::Io {
                path: self.tmp.clone(),
                source,
            })?;
            let header = self.header.clone().unwrap_or(records::Header {
                profile: String::new(),
                library: String::new(),
            });
            let mut writer = sink::write_options(compression)
                .profile(header.profile)
                .library(header.library)
                .create(mcap::write::NoSeek::new(BufWriter::with_capacity(
                    1 << 20,
                    file,
                )))
                .map_err(self.mcap_err())?;
            for record in std::mem::take(&mut self.pending) {
                put(&mut writer, &record).map_err(self.mcap_err())?;
            }
            self.writer = Some(writer);
        }
        Ok(self.writer.as_mut().expect("made above"))
    }

    /// A record outside any chunk.
    fn top_level(&mut self, record: Record<'_>) -> Result<u64, RepairError> {
        match &mut self.writer {
            Some(w) => put(w, &record).map_err(|source| RepairError::Mcap {
                path: self.path.clone(),
                source,
            }),
            None => {
                let messages = u64::from(matches!(record, Record::Message { .. }));
                self.pending.push(record.into_owned());
                Ok(messages)
            }
        }
    }

    /// Writes the repair's metadata record, the summary section and the footer; fsyncs the file.
    fn finish(&mut self, walk: Walk, original_bytes: u64) -> Result<(Repaired, File), RepairError> {
        let bytes_dropped = original_bytes - walk.bytes_kept;
        let metadata = BTreeMap::from([
            (
                "repaired_by".to_string(),
                format!("delta-logger {}", env!("CARGO_PKG_VERSION")),
            ),
            ("original_bytes".to_string(), original_bytes.to_string()),
            ("bytes_kept".to_string(), walk.bytes_kept.to_string()),
            ("bytes_dropped".to_string(), bytes_dropped.to_string()),
            ("messages_kept".to_string(), walk.messages_kept.to_string()),
            ("chunks_kept".to_string(), walk.chunks_kept.to_string()),
            (
                "messages_dropped".to_string(),
                walk.messages_dropped.to_string(),
            ),
            (
                "dropped".to_string(),
                walk.dropped.clone().unwrap_or_default(),
            ),
        ]);
        let mut writer = match self.writer.take() {
            Some(w) => w,
            None => {
                self.writer(None)?;
                self.writer.take().expect("made above")
            }
        };
        let mcap_err = |source| RepairError::Mcap {
            path: self.path.clone(),
            source,
        };
        writer
            .write_metadata(&records::Metadata {
                name: REPAIR_METADATA.into(),
                metadata,
            })
            .map_err(mcap_err)?;
        writer.finish().map_err(mcap_err)?;
        let io_err = |source| RepairError::Io {
            path: self.tmp.clone(),
            source,
        };
        let file = writer
            .into_inner()
            .into_inner()
            .into_inner()
            .map_err(|e| io_err(e.into_error()))?;
        file.sync_all().map_err(io_err)?;
        let repaired_bytes = file.metadata().map_err(io_err)?.len();
        Ok((
            Repaired {
                messages_kept: walk.messages_kept,
                chunks_kept: walk.chunks_kept,
                bytes_kept: walk.bytes_kept,
                bytes_dropped,
                messages_dropped: walk.messages_dropped,
                dropped: walk.dropped,
                original_bytes,
                repaired_bytes,
            },
            file,
        ))
    }
}

/// Writes one schema, channel, message, metadata, attachment or private record; returns the
/// messages written (0 or 1). Message indexes and summary records are the writer's own.
fn put(w: &mut McapWriter, record: &Record<'_>) -> mcap::McapResult<u64> {
    match record {
        Record::Schema { header, data } if header.id != 0 => {
            w.add_schema_with_id(header.id, &header.name, &header.encoding, data)?;
        }
        Record::Channel(c) => {
            w.add_channel_with_id(
                c.id,
                c.schema_id,
                &c.topic,
                &c.message_encoding,
                &c.metadata,
            )?;
        }
        Record::Message { header, data } => {
            w.write_to_known_channel(header, data)?;
            return Ok(1);
        }
        Record::Metadata(m) => w.write_metadata(m)?,
        Record::Attachment { header, data, .. } => w.attach(&mcap::Attachment {
            log_time: header.log_time,
            create_time: header.create_time,
            name: header.name.clone(),
            media_type: header.media_type.clone(),
            data: Cow::Borrowed(data),
        })?,
        Record::Unknown { opcode, data } if *opcode >= 0x80 => {
            w.write_private_record(*opcode, data, Default::default())?
        }
        _ => {}
    }
    Ok(0)
}

fn compression_of(
    path: &Path,
    offset: u64,
    name: &str,
) -> Result<Option<mcap::Compression>, RepairError> {
    match name {
        "" => Ok(None),
        "zstd" => Ok(Some(mcap::Compression::Zstd)),
        other => Err(RepairError::UnsupportedCompression {
            path: path.to_path_buf(),
            offset,
            compression: other.to_string(),
        }),
    }
}

/// Walks the records of the original from `start` (after its magic) and writes what is complete.
fn copy_records(
    input: &mut BufReader<File>,
    len: u64,
    start: u64,
    out: &mut Output,
    stop: &AtomicBool,
) -> Result<Walk, RepairError> {
    let path = out.path.clone();
    let io_err = |source| RepairError::Io {
        path: path.clone(),
        source,
    };
    let mcap_err = |source| RepairError::Mcap {
        path: path.clone(),
        source,
    };
    let mut walk = Walk {
        bytes_kept: start,
        ..Walk::default()
    };
    if start < mcap::MAGIC.len() as u64 {
        walk.bytes_kept = 0;
        walk.dropped = Some(format!(
            "the file ends inside its magic, after {start} bytes"
        ));
        return Ok(walk);
    }
    let mut pos = start;
    let mut body = Vec::new();
    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(RepairError::Stopped { path });
        }
        let remaining = len - pos;
        if remaining == 0 {
            break;
        }
        if remaining < RECORD_PREFIX {
            walk.dropped = Some(format!(
                "a record header at byte {pos} cut short: {remaining} of {RECORD_PREFIX} bytes"
            ));
            break;
        }
        let mut prefix = [0u8; RECORD_PREFIX as usize];
        input.read_exact(&mut prefix).map_err(io_err)?;
        let opcode = prefix[0];
        let record_len = u64::from_le_bytes(prefix[1..].try_into().expect("8 bytes"));
        if opcode == 0 {
            walk.dropped = Some(format!(
                "bytes from byte {pos} on that are not a record (opcode 0)"
            ));
            break;
        }
        let available = remaining - RECORD_PREFIX;
        if record_len > available {
            body.clear();
            input.read_to_end(&mut body).map_err(io_err)?;
            if opcode == records::op::CHUNK {
                walk.messages_dropped = readable_messages_of_cut_chunk(&body);
            }
            walk.dropped = Some(format!(
                "{} at byte {pos} cut short: {available} of {record_len} bytes",
                record_name(opcode)
            ));
            break;
        }
        body.resize(record_len as usize, 0);
        input.read_exact(&mut body).map_err(io_err)?;
        let record = match mcap::read::parse_record(opcode, &body) {
            Ok(r) => r,
            Err(e) => {
                walk.dropped = Some(format!(
                    "{} at byte {pos} that does not decode: {e}",
                    record_name(opcode)
                ));
                break;
            }
        };
        match record {
            Record::Header(h) => {
                if out.header.is_none() && out.writer.is_none() {
                    out.header = Some(h);
                }
            }
            Record::Chunk { header, data } => {
                let compression = compression_of(&path, pos, &header.compression)?;
                // Decoded whole before any of it is written: a chunk that fails its CRC or does
                // not decompress is dropped whole.
                let mut inner = Vec::new();
                let mut failure = None;
                match mcap::read::ChunkReader::new(header, &data) {
                    Ok(reader) => {
                        for r in reader {
                            match r {
                                Ok(r) => inner.push(r),
                                Err(e) => {
                                    failure = Some(e);
                                    break;
                                }
                            }
                        }
                    }
                    Err(e) => failure = Some(e),
                }
                if let Some(e) = failure {
                    walk.messages_dropped = inner
                        .iter()
                        .filter(|r| matches!(r, Record::Message { .. }))
                        .count() as u64;
                    walk.dropped = Some(format!("the chunk at byte {pos} does not decode: {e}"));
                    break;
                }
                let w = out.writer(compression)?;
                for r in &inner {
                    walk.messages_kept += put(w, r).map_err(mcap_err)?;
                }
                // One chunk for the chunk of the original.
                w.flush().map_err(mcap_err)?;
                walk.chunks_kept += 1;
            }
            Record::MessageIndex(_) => {}
            Record::DataEnd(_)
            | Record::Footer(_)
            | Record::ChunkIndex(_)
            | Record::AttachmentIndex(_)
            | Record::Statistics(_)
            | Record::MetadataIndex(_)
            | Record::SummaryOffset(_) => {
                walk.dropped = Some(format!("an unfinished summary section from byte {pos} on"));
                break;
            }
            other => walk.messages_kept += out.top_level(other)?,
        }
        pos += RECORD_PREFIX + record_len;
        walk.bytes_kept = pos;
    }
    Ok(walk)
}

fn record_name(opcode: u8) -> &'static str {
    use records::op;
    match opcode {
        op::HEADER => "a header record",
        op::SCHEMA => "a schema record",
        op::CHANNEL => "a channel record",
        op::MESSAGE => "a message record",
        op::CHUNK => "a chunk",
        op::MESSAGE_INDEX => "a message index",
        op::METADATA => "a metadata record",
        op::ATTACHMENT => "an attachment",
        _ => "a record",
    }
}

/// Whole messages at the start of a chunk record cut short (its data decompressed as far as it
/// goes).
fn readable_messages_of_cut_chunk(body: &[u8]) -> u64 {
    // start time, end time, uncompressed size, CRC, compression string length.
    const FIXED: usize = 8 + 8 + 8 + 4 + 4;
    if body.len() < FIXED {
        return 0;
    }
    let u64_at = |at: usize| u64::from_le_bytes(body[at..at + 8].try_into().expect("8 bytes"));
    let name_len = u32::from_le_bytes(body[28..32].try_into().expect("4 bytes")) as usize;
    let data_at = FIXED.saturating_add(name_len).saturating_add(8);
    if body.len() < data_at {
        return 0;
    }
    let Ok(compression) = std::str::from_utf8(&body[FIXED..FIXED + name_len]) else {
        return 0;
    };
    let data = &body[data_at..];
    let header = ChunkHeader {
        message_start_time: 0,
        message_end_time: 0,
        uncompressed_size: if compression.is_empty() {
            data.len() as u64
        } else {
            u64_at(16)
        },
        // No CRC check: the chunk is known to be incomplete.
        uncompressed_crc: 0,
        compression: compression.to_string(),
        compressed_size: data.len() as u64,
    };
    let Ok(reader) = mcap::read::ChunkReader::new(header, data) else {
        return 0;
    };
    reader
        .map_while(Result::ok)
        .filter(|r| matches!(r, Record::Message { .. }))
        .count() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sink::{Counters, Item, Sink, SinkOptions};
    use delta_config::LogCompression;
    use delta_protocol::{CellName, Epoch, Header, TorqueCommand};
    use std::sync::Arc;
    use std::time::Duration;

    fn tmp(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("delta-logger-repair-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn sink(dir: &Path, compression: LogCompression) -> Sink {
        let opts = SinkOptions {
            directory: dir.join("sink"),
            base_name: "unit".into(),
            rotate_size_bytes: None,
            rotate_interval: None,
            chunk_size_bytes: 16 * 1024,
            flush_interval: Duration::from_secs(60),
            compression,
            cell: CellName::new("cell0").unwrap(),
            metadata: BTreeMap::new(),
            max_total_bytes: None,
            max_age: None,
            min_free_bytes: None,
        };
        Sink::new(opts, Arc::new(Counters::default()), Box::new(BTreeMap::new)).unwrap()
    }

    fn torque(k: u64) -> Item {
        Item::Torque(TorqueCommand::new(
            Header::new(k, 1_000 + k, Epoch::from_raw(5).unwrap()),
            9,
            [k as f64, 0.5, -0.25],
        ))
    }

    /// A finalised file of `n` torque messages in 16 KiB chunks.
    fn finalised(dir: &Path, n: u64, compression: LogCompression) -> Vec<u8> {
        let mut s = sink(dir, compression);
        for k in 0..n {
            s.write(&torque(k)).unwrap();
        }
        let files = s.finish().unwrap().files;
        std::fs::read(&files[0]).unwrap()
    }

    /// The chunks of a finalised file: (start offset, messages in it), in file order.
    fn chunks(bytes: &[u8]) -> Vec<(u64, u64)> {
        let summary = mcap::Summary::read(bytes).unwrap().unwrap();
        let mut out: Vec<(u64, u64)> = summary
            .chunk_indexes
            .iter()
            .map(|c| {
                let n = summary.stream_chunk(bytes, c).unwrap().count() as u64;
                (c.chunk_start_offset, n)
            })
            .collect();
        out.sort();
        out
    }

    /// Reads a repaired file the strict way (summary, footer, end magic) and returns its
    /// messages' header cycles.
    fn read_strictly(path: &Path) -> (mcap::Summary, Vec<u64>) {
        let bytes = std::fs::read(path).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("a summary section");
        let cycles = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let v: serde_json::Value = serde_json::from_slice(&m.unwrap().data).unwrap();
                v["header"]["cycle"].as_u64().unwrap()
            })
            .collect();
        (summary, cycles)
    }

    fn repaired(outcome: Outcome) -> Repaired {
        match outcome {
            Outcome::Repaired(r) => r,
            other => panic!("not repaired: {other:?}"),
        }
    }

    fn no_temporary_left(dir: &Path) {
        let names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(names.is_empty(), "{names:?}");
    }

    #[test]
    fn a_cut_inside_a_chunk_keeps_the_chunks_before_it() {
        let dir = tmp("in-chunk");
        let bytes = finalised(&dir, 2000, LogCompression::None);
        let chunks = chunks(&bytes);
        assert!(chunks.len() > 4, "{chunks:?}");
        // Cut in the middle of the fourth chunk (the first holds the schemas and channels).
        let (start, n) = chunks[3];
        let next = chunks[4].0;
        let cut = (start + next) / 2;
        let file = dir.join("cut.mcap");
        std::fs::write(&file, &bytes[..cut as usize]).unwrap();
        let before: u64 = chunks[..3].iter().map(|c| c.1).sum();

        let r = repaired(repair_file(&file).unwrap());
        assert_eq!(r.messages_kept, before);
        assert_eq!(r.chunks_kept, 3);
        assert_eq!(r.bytes_kept + r.bytes_dropped, cut);
        assert_eq!(r.original_bytes, cut);
        assert!(r.bytes_kept <= start && r.bytes_kept > chunks[2].0, "{r:?}");
        assert!(
            r.messages_dropped > 0 && r.messages_dropped < n,
            "the first half of an uncompressed chunk holds some whole messages: {r:?}"
        );
        assert!(
            r.dropped.as_deref().unwrap().contains("a chunk at byte"),
            "{r:?}"
        );
        let (summary, cycles) = read_strictly(&file);
        assert_eq!(cycles, (0..before).collect::<Vec<_>>());
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, before);
        assert_eq!(summary.chunk_indexes.len(), 3);
        assert!(
            summary.chunk_indexes[1..]
                .iter()
                .all(|c| !c.message_index_offsets.is_empty()),
            "message indexes after each chunk of messages"
        );
        // One channel and one schema per logged service.
        let services = crate::json::Channel::ALL.len();
        assert_eq!(summary.channels.len(), services);
        assert_eq!(summary.schemas.len(), services);
        let names: Vec<&str> = summary
            .metadata_indexes
            .iter()
            .map(|m| m.name.as_str())
            .collect();
        assert_eq!(names, ["delta-rt", REPAIR_METADATA]);
        let bytes = std::fs::read(&file).unwrap();
        let note = mcap::read::metadata(&bytes, &summary.metadata_indexes[1]).unwrap();
        assert_eq!(note.metadata["messages_kept"], before.to_string());
        assert_eq!(note.metadata["bytes_dropped"], r.bytes_dropped.to_string());
        // Once repaired, it is finalised.
        assert_eq!(repair_file(&file).unwrap(), Outcome::Finalised);
        no_temporary_left(&dir);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_cut_inside_a_record_header_keeps_everything_before_it() {
        let dir = tmp("in-header");
        let bytes = finalised(&dir, 2000, LogCompression::Zstd);
        let chunks = chunks(&bytes);
        let (start, _) = chunks[2];
        let file = dir.join("cut.mcap");
        std::fs::write(&file, &bytes[..start as usize + 4]).unwrap();
        let r = repaired(repair_file(&file).unwrap());
        let before = chunks[0].1 + chunks[1].1;
        assert_eq!(r.messages_kept, before);
        assert_eq!(r.bytes_kept, start, "up to the record whose header is cut");
        assert_eq!(r.bytes_dropped, 4);
        assert_eq!(r.messages_dropped, 0);
        assert!(
            r.dropped.as_deref().unwrap().contains("record header"),
            "{r:?}"
        );
        let (summary, cycles) = read_strictly(&file);
        assert_eq!(cycles, (0..before).collect::<Vec<_>>());
        assert_eq!(summary.stats.unwrap().message_count, before);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn what_a_sigkill_leaves_is_repaired_whole() {
        let dir = tmp("killed");
        let mut s = sink(&dir, LogCompression::Zstd);
        for k in 0..500 {
            s.write(&torque(k)).unwrap();
        }
        s.flush().unwrap();
        for k in 500..520 {
            s.write(&torque(k)).unwrap();
        }
        // While the sink writes it, the file is locked: left alone.
        let live = s.current_path().unwrap().to_path_buf();
        let before = std::fs::read(&live).unwrap();
        assert_eq!(repair_file(&live).unwrap(), Outcome::InUse);
        assert_eq!(std::fs::read(&live).unwrap(), before, "untouched");
        // What a SIGKILL leaves: the file as the kernel has it, the open chunk never written.
        let file = dir.join("killed.mcap");
        std::fs::write(&file, &before).unwrap();
        let r = repaired(repair_file(&file).unwrap());
        assert_eq!(r.messages_kept, 500);
        assert_eq!(r.bytes_dropped, 0);
        assert_eq!(r.dropped, None);
        let (summary, cycles) = read_strictly(&file);
        assert_eq!(cycles, (0..500).collect::<Vec<_>>());
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(
            (stats.message_start_time, stats.message_end_time),
            (1_000, 1_499)
        );
        let bytes = std::fs::read(&file).unwrap();
        let header = mcap::read::LinearReader::new(&bytes)
            .unwrap()
            .next()
            .unwrap()
            .unwrap();
        let Record::Header(header) = header else {
            panic!("{header:?}")
        };
        assert!(header.library.starts_with("delta-logger "), "{header:?}");
        // The chunks are compressed as the logger's were.
        assert!(
            summary
                .chunk_indexes
                .iter()
                .all(|c| c.compression == "zstd"),
            "{:?}",
            summary.chunk_indexes
        );
        drop(s);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_stopped_repair_leaves_the_file_as_it_was() {
        let dir = tmp("stopped");
        let bytes = finalised(&dir, 300, LogCompression::Zstd);
        let file = dir.join("cut.mcap");
        let cut = &bytes[..bytes.len() - 50];
        std::fs::write(&file, cut).unwrap();
        let e = repair_file_unless(&file, &AtomicBool::new(true)).unwrap_err();
        assert!(matches!(e, RepairError::Stopped { .. }), "{e}");
        assert_eq!(std::fs::read(&file).unwrap(), cut);
        no_temporary_left(&dir);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_file_cut_right_after_its_magic_becomes_an_empty_mcap() {
        let dir = tmp("magic");
        let file = dir.join("m.mcap");
        std::fs::write(&file, mcap::MAGIC).unwrap();
        let r = repaired(repair_file(&file).unwrap());
        assert_eq!((r.messages_kept, r.bytes_kept, r.bytes_dropped), (0, 8, 0));
        let (summary, cycles) = read_strictly(&file);
        assert!(cycles.is_empty());
        assert_eq!(summary.stats.unwrap().message_count, 0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_empty_file_becomes_an_empty_mcap() {
        let dir = tmp("empty");
        let file = dir.join("e.mcap");
        std::fs::write(&file, b"").unwrap();
        let r = repaired(repair_file(&file).unwrap());
        assert_eq!((r.messages_kept, r.bytes_kept, r.bytes_dropped), (0, 0, 0));
        assert!(r.dropped.unwrap().contains("magic"));
        read_strictly(&file);
        // A file cut inside its magic likewise.
        std::fs::write(&file, &mcap::MAGIC[..3]).unwrap();
        let r = repaired(repair_file(&file).unwrap());
        assert_eq!((r.bytes_kept, r.bytes_dropped), (0, 3));
        read_strictly(&file);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_file_that_is_not_mcap_is_left_alone() {
        let dir = tmp("not-mcap");
        let file = dir.join("x.mcap");
        std::fs::write(&file, "cycle,tau\n1,2\n").unwrap();
        assert_eq!(repair_file(&file).unwrap(), Outcome::NotMcap);
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "cycle,tau\n1,2\n");
        let short = dir.join("y.mcap");
        std::fs::write(&short, b"\x89MX").unwrap();
        assert_eq!(repair_file(&short).unwrap(), Outcome::NotMcap);
        assert!(
            Outcome::NotMcap.to_string().contains("not an MCAP file"),
            "{}",
            Outcome::NotMcap
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_chunk_that_fails_its_crc_is_dropped_with_what_follows() {
        let dir = tmp("crc");
        let mut bytes = finalised(&dir, 2000, LogCompression::None);
        let chunks = chunks(&bytes);
        // Flip a byte inside the third chunk's records (well past its header).
        let at = (chunks[2].0 + 200) as usize;
        bytes[at] ^= 0x55;
        // No footer: as a killed writer leaves it.
        let end = chunks[4].0 as usize;
        let file = dir.join("bad.mcap");
        std::fs::write(&file, &bytes[..end]).unwrap();
        let r = repaired(repair_file(&file).unwrap());
        assert_eq!(r.messages_kept, chunks[0].1 + chunks[1].1);
        assert_eq!(r.bytes_kept, chunks[2].0);
        assert!(
            r.dropped.as_deref().unwrap().contains("does not decode"),
            "{r:?}"
        );
        read_strictly(&file);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_directory_is_repaired_file_by_file() {
        let dir = tmp("dir");
        let bytes = finalised(&dir, 300, LogCompression::Zstd);
        std::fs::write(dir.join("a-finished.mcap"), &bytes).unwrap();
        std::fs::write(dir.join("b-cut.mcap"), &bytes[..bytes.len() - 100]).unwrap();
        std::fs::write(dir.join("c-text.mcap"), "hello").unwrap();
        std::fs::write(dir.join("d-other.csv"), &bytes[..100]).unwrap();
        let results = repair_directory(&dir).unwrap();
        let got: Vec<(String, String)> = results
            .iter()
            .map(|r| {
                let name = r.file.file_name().unwrap().to_string_lossy().into_owned();
                let outcome = match r.result.as_ref().unwrap() {
                    Outcome::Repaired(_) => "repaired",
                    Outcome::Finalised => "finalised",
                    Outcome::NotMcap => "not_mcap",
                    Outcome::InUse => "in_use",
                };
                (name, outcome.to_string())
            })
            .collect();
        let want = [
            ("a-finished.mcap", "finalised"),
            ("b-cut.mcap", "repaired"),
            ("c-text.mcap", "not_mcap"),
        ]
        .map(|(a, b)| (a.to_string(), b.to_string()));
        assert_eq!(got, want);
        let (_, cycles) = read_strictly(&dir.join("b-cut.mcap"));
        assert_eq!(
            cycles,
            (0..300).collect::<Vec<_>>(),
            "only the summary was cut"
        );
        assert!(repair_directory(&dir.join("missing")).unwrap().is_empty());
        no_temporary_left(&dir);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
