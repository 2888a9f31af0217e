//! `deltactl export FILE.mcap --csv DIR`: the messages of an MCAP log as one CSV file per channel.
//!
//! Each message of a JSON channel becomes one row, `log_time_ns,publish_time_ns,sequence` and then
//! the message's fields flattened in the order the message has them (`header.cycle`, `q[0]`,
//! `fault.code`, ...). A message of a cell's channel (its schema named `delta.<sample>`, what
//! `delta-logger` writes) is first decoded into its sample through the samples' one JSON
//! definition (`delta_logger::decode`), and its row is that sample's encoding: a message that is
//! not its sample's stops the export, naming the field, the value and what is allowed. A channel
//! of another schema (another tool's, in the same file) is flattened as its messages are. A message with an array of
//! objects (the `points` of a setpoint chunk) becomes one row per element instead, the element's
//! fields under the array's name (`points.cycle`, `points.q[0]`, ...), the other fields repeated.
//! The columns are those of a channel's first message; a later message without one of them leaves
//! the cell empty, one with a field the first did not have is counted and reported.
//!
//! A file whose writer was killed (no summary, no footer) is read up to its last complete chunk;
//! the export says so. Channels in another encoding are skipped and named.
//!
//! `deltactl export --repair FILE [FILE ...]` finalises such files in place with the logger's own
//! repair (`delta_logger::repair`, what a starting logger does to its directory): afterwards every
//! MCAP reader opens them, and an export reads them whole.

use anyhow::{Context, Result, bail};
use clap::Args;
use delta_logger::decode::decode;
use delta_logger::json::Channel;
use delta_logger::read::read_messages;
use delta_logger::repair::Outcome;
use serde::de::{self, Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use std::collections::BTreeMap;
use std::fmt;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The MCAP file (finalised, or cut short by a crash: read up to its last complete chunk).
    /// With `--repair`, one or more files.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Directory for the CSV files, one per channel (created if missing).
    #[arg(long, value_name = "DIR", required_unless_present = "repair")]
    csv: Option<PathBuf>,
    /// Finalise each file that a killed logger left unfinished (complete chunks kept, summary,
    /// indexes and footer written) so that every MCAP reader opens it, and say what was done
    /// per file; with `--csv`, export the repaired file afterwards.
    #[arg(long)]
    repair: bool,
}

pub fn run(args: &ExportArgs) -> Result<ExitCode> {
    let mut code = ExitCode::SUCCESS;
    if args.repair && !repair(&args.files) {
        code = ExitCode::FAILURE;
    }
    let Some(csv) = &args.csv else {
        return Ok(code);
    };
    let [file] = &args.files[..] else {
        bail!(
            "--csv exports one file, {} were given (repair them with --repair alone, then \
             export each)",
            args.files.len()
        );
    };
    let report = export(file, csv)?;
    for c in &report.channels {
        println!(
            "{}: {} rows from {} messages -> {}",
            c.topic,
            c.rows,
            c.messages,
            c.path.display()
        );
        if c.extra_fields > 0 {
            eprintln!(
                "deltactl export: {}: {} values dropped (fields that the channel's first message \
                 did not have)",
                c.topic, c.extra_fields
            );
        }
    }
    for (topic, encoding) in &report.skipped {
        eprintln!("deltactl export: {topic}: skipped, message encoding {encoding:?} is not json");
    }
    if let Some(why) = &report.truncated {
        eprintln!(
            "deltactl export: {} is not finalised ({why}): exported the {} messages up to its \
             last complete chunk (`deltactl export --repair` finalises it)",
            file.display(),
            report.messages
        );
    }
    Ok(code)
}

/// Repairs `files` (the logger's repair, `delta_logger::repair`), one line each on stdout;
/// `false` if any of them is left unreadable for a reader that needs the footer.
fn repair(files: &[PathBuf]) -> bool {
    let mut all_readable = true;
    for file in files {
        match delta_logger::repair::repair_file(file) {
            Ok(outcome) => {
                println!("{}: {outcome}", file.display());
                all_readable &= matches!(outcome, Outcome::Finalised | Outcome::Repaired(_));
            }
            Err(e) => {
                eprintln!("deltactl export: {e}");
                all_readable = false;
            }
        }
    }
    all_readable
}

/// What one export wrote.
#[derive(Debug)]
pub struct ExportReport {
    pub messages: u64,
    pub channels: Vec<ChannelReport>,
    /// Channels not exported: topic and message encoding.
    pub skipped: Vec<(String, String)>,
    /// Why the file ended early (no footer), if it did.
    pub truncated: Option<String>,
}

#[derive(Debug)]
pub struct ChannelReport {
    pub topic: String,
    pub path: PathBuf,
    pub messages: u64,
    pub rows: u64,
    pub extra_fields: u64,
}

struct ChannelCsv {
    report: ChannelReport,
    out: BufWriter<std::fs::File>,
    columns: Option<Vec<String>>,
}

/// Exports `file` into `dir`.
pub fn export(file: &Path, dir: &Path) -> Result<ExportReport> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let reader = read_messages(file)?;
    let mut channels: BTreeMap<u16, ChannelCsv> = BTreeMap::new();
    let mut skipped: BTreeMap<u16, (String, String)> = BTreeMap::new();
    let mut used_names: std::collections::BTreeSet<String> = Default::default();
    let mut messages = 0u64;
    let mut truncated = None;
    for message in reader {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                truncated = Some(e.to_string());
                break;
            }
        };
        let ch = &message.channel;
        if ch.message_encoding != "json" {
            skipped
                .entry(ch.id)
                .or_insert_with(|| (ch.topic.clone(), ch.message_encoding.clone()));
            continue;
        }
        messages += 1;
        let csv = match channels.entry(ch.id) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let mut name = file_name(&ch.topic);
                if used_names.contains(&name) {
                    name = format!("{}-{}", name.trim_end_matches(".csv"), ch.id) + ".csv";
                }
                used_names.insert(name.clone());
                let path = dir.join(&name);
                let out = std::fs::File::create(&path)
                    .with_context(|| format!("creating {}", path.display()))?;
                e.insert(ChannelCsv {
                    report: ChannelReport {
                        topic: ch.topic.clone(),
                        path,
                        messages: 0,
                        rows: 0,
                        extra_fields: 0,
                    },
                    out: BufWriter::new(out),
                    columns: None,
                })
            }
        };
        let known = ch
            .schema
            .as_ref()
            .and_then(|s| Channel::of_schema_name(&s.name));
        let value: Ordered = match known {
            Some(channel) => {
                let sample = decode(channel, &message.data).with_context(|| {
                    format!(
                        "{}: {} message {} (log time {})",
                        file.display(),
                        ch.topic,
                        message.sequence,
                        message.log_time
                    )
                })?;
                serde_json::from_slice(&sample.encode())
                    .expect("a sample's encoding is one JSON value")
            }
            None => serde_json::from_slice(&message.data).with_context(|| {
                format!(
                    "{}: message {} (log time {}) is not valid JSON",
                    ch.topic, message.sequence, message.log_time
                )
            })?,
        };
        let prefix = [
            ("log_time_ns".to_string(), message.log_time.to_string()),
            (
                "publish_time_ns".to_string(),
                message.publish_time.to_string(),
            ),
            ("sequence".to_string(), message.sequence.to_string()),
        ];
        csv.report.messages += 1;
        for row in rows(&value) {
            let mut cells: Vec<(String, String)> = prefix.to_vec();
            cells.extend(row);
            write_row(csv, cells)
                .with_context(|| format!("writing {}", csv.report.path.display()))?;
        }
    }
    if truncated.is_none() && !delta_logger::repair::is_finalised(file)? {
        // Cut right after a complete chunk: nothing torn, but no footer either.
        truncated = Some("it has no footer".to_string());
    }
    let mut reports = Vec::new();
    for (_, mut c) in channels {
        c.out
            .flush()
            .with_context(|| format!("writing {}", c.report.path.display()))?;
        reports.push(c.report);
    }
    Ok(ExportReport {
        messages,
        channels: reports,
        skipped: skipped.into_values().collect(),
        truncated,
    })
}

/// `/delta/cell0/io/state` → `delta_cell0_io_state.csv`.
fn file_name(topic: &str) -> String {
    let stem: String = topic
        .trim_start_matches('/')
        .chars()
        .map(|c| match c {
            'a'..='z' | 'A'..='Z' | '0'..='9' | '-' | '.' => c,
            _ => '_',
        })
        .collect();
    let stem = if stem.is_empty() {
        "channel".into()
    } else {
        stem
    };
    format!("{stem}.csv")
}

fn write_row(csv: &mut ChannelCsv, cells: Vec<(String, String)>) -> std::io::Result<()> {
    let columns = match &csv.columns {
        Some(c) => c,
        None => {
            let names: Vec<String> = cells.iter().map(|(k, _)| k.clone()).collect();
            let line: Vec<String> = names.iter().map(|n| quote(n)).collect();
            writeln!(csv.out, "{}", line.join(","))?;
            csv.columns.insert(names)
        }
    };
    let mut by_name: BTreeMap<&str, &str> = BTreeMap::new();
    for (k, v) in &cells {
        by_name.insert(k, v);
    }
    let line: Vec<String> = columns
        .iter()
        .map(|c| by_name.remove(c.as_str()).map(quote).unwrap_or_default())
        .collect();
    csv.report.extra_fields += by_name.len() as u64;
    csv.report.rows += 1;
    writeln!(csv.out, "{}", line.join(","))
}

/// A CSV cell: quoted when it holds a comma, a quote or a line break.
fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A JSON value that keeps the order of object keys (serde_json's own map sorts them).
#[derive(Debug, Clone, PartialEq)]
enum Ordered {
    Null,
    Bool(bool),
    Number(String),
    String(String),
    Array(Vec<Ordered>),
    Object(Vec<(String, Ordered)>),
}

impl<'de> Deserialize<'de> for Ordered {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Ordered;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a JSON value")
            }
            fn visit_unit<E: de::Error>(self) -> Result<Ordered, E> {
                Ok(Ordered::Null)
            }
            fn visit_none<E: de::Error>(self) -> Result<Ordered, E> {
                Ok(Ordered::Null)
            }
            fn visit_bool<E: de::Error>(self, v: bool) -> Result<Ordered, E> {
                Ok(Ordered::Bool(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Ordered, E> {
                Ok(Ordered::Number(v.to_string()))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Ordered, E> {
                Ok(Ordered::Number(v.to_string()))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Ordered, E> {
                // Debug prints the shortest text that reads back to the same f64.
                Ok(Ordered::Number(format!("{v:?}")))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Ordered, E> {
                Ok(Ordered::String(v.to_string()))
            }
            fn visit_string<E: de::Error>(self, v: String) -> Result<Ordered, E> {
                Ok(Ordered::String(v))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Ordered, A::Error> {
                let mut items = Vec::new();
                while let Some(v) = seq.next_element()? {
                    items.push(v);
                }
                Ok(Ordered::Array(items))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Ordered, A::Error> {
                let mut fields = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, Ordered>()? {
                    fields.push((k, v));
                }
                Ok(Ordered::Object(fields))
            }
        }
        d.deserialize_any(V)
    }
}

fn is_object_array(v: &Ordered) -> bool {
    matches!(v, Ordered::Array(items) if !items.is_empty() && items.iter().all(|i| matches!(i, Ordered::Object(_))))
}

/// Flattens `v` under `prefix` into `(column, cell)` pairs.
fn flatten(v: &Ordered, prefix: &str, out: &mut Vec<(String, String)>) {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        Ordered::Object(fields) => {
            for (k, f) in fields {
                flatten(f, &key(k), out);
            }
        }
        Ordered::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                flatten(item, &format!("{prefix}[{i}]"), out);
            }
        }
        Ordered::Null => out.push((prefix.to_string(), String::new())),
        Ordered::Bool(b) => out.push((prefix.to_string(), b.to_string())),
        Ordered::Number(n) => out.push((prefix.to_string(), n.clone())),
        Ordered::String(s) => out.push((prefix.to_string(), s.clone())),
    }
}

/// The rows of one message: one, or one per element of its first top-level array of objects.
fn rows(v: &Ordered) -> Vec<Vec<(String, String)>> {
    let Ordered::Object(fields) = v else {
        let mut row = Vec::new();
        flatten(v, "value", &mut row);
        return vec![row];
    };
    let exploded = fields.iter().position(|(_, f)| is_object_array(f));
    let Some(at) = exploded else {
        let mut row = Vec::new();
        flatten(v, "", &mut row);
        return vec![row];
    };
    let (name, Ordered::Array(items)) = &fields[at] else {
        unreachable!("is_object_array checked it")
    };
    items
        .iter()
        .map(|item| {
            let mut row = Vec::new();
            for (i, (k, f)) in fields.iter().enumerate() {
                if i == at {
                    flatten(item, name, &mut row);
                } else {
                    flatten(f, k, &mut row);
                }
            }
            row
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn parse(s: &str) -> Ordered {
        serde_json::from_str(s).unwrap()
    }

    #[test]
    fn flattening_keeps_the_message_order() {
        let v = parse(
            r#"{"header":{"cycle":3,"stamp_ns":9},"tau":[0.1,-2.5,1e-300],"mode":"A,B","x":null}"#,
        );
        let r = rows(&v);
        assert_eq!(r.len(), 1);
        let cols: Vec<&str> = r[0].iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(
            cols,
            [
                "header.cycle",
                "header.stamp_ns",
                "tau[0]",
                "tau[1]",
                "tau[2]",
                "mode",
                "x"
            ]
        );
        assert_eq!(r[0][2].1, "0.1");
        assert_eq!(r[0][4].1, "1e-300");
        assert_eq!(quote(&r[0][5].1), "\"A,B\"");
        assert_eq!(r[0][6].1, "");
    }

    #[test]
    fn an_array_of_objects_becomes_rows() {
        let v = parse(
            r#"{"first_cycle":10,"points":[{"cycle":10,"q":[1,2,3]},{"cycle":11,"q":[4,5,6]}],"count":2}"#,
        );
        let r = rows(&v);
        assert_eq!(r.len(), 2);
        let cols: Vec<&str> = r[1].iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(
            cols,
            [
                "first_cycle",
                "points.cycle",
                "points.q[0]",
                "points.q[1]",
                "points.q[2]",
                "count"
            ]
        );
        assert_eq!(r[1][1].1, "11");
        assert_eq!(r[1][4].1, "6");
    }

    #[test]
    fn names_and_quotes() {
        assert_eq!(
            file_name("/delta/cell0/io/state"),
            "delta_cell0_io_state.csv"
        );
        assert_eq!(quote("say \"hi\""), "\"say \"\"hi\"\"\"");
    }

    fn write_file(path: &Path) {
        let f = std::fs::File::create(path).unwrap();
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(None)
            .create(std::io::BufWriter::new(f))
            .unwrap();
        let schema = w.add_schema("t", "jsonschema", b"{}").unwrap();
        let ch = w
            .add_channel(schema, "/delta/c/ctrl/torque", "json", &BTreeMap::new())
            .unwrap();
        let other = w.add_channel(0, "/raw", "cbor", &BTreeMap::new()).unwrap();
        for k in 0..10u64 {
            let data = format!(r#"{{"header":{{"cycle":{k}}},"tau":[{k}.5,0,1]}}"#);
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: 100 + k,
                publish_time: 100 + k,
            };
            w.write_to_known_channel(&header, data.as_bytes()).unwrap();
            let header = mcap::records::MessageHeader {
                channel_id: other,
                ..header
            };
            w.write_to_known_channel(&header, b"\x01").unwrap();
            if k == 5 {
                // Two chunks: cycles 0..=5 and 6..=9.
                w.flush().unwrap();
            }
        }
        w.finish().unwrap();
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("deltactl-export-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn exports_one_csv_per_json_channel() {
        let d = tmp("full");
        let file = d.join("a.mcap");
        write_file(&file);
        let r = export(&file, &d.join("csv")).unwrap();
        assert!(r.truncated.is_none());
        assert_eq!(r.messages, 10);
        assert_eq!(r.skipped, [("/raw".to_string(), "cbor".to_string())]);
        let text = std::fs::read_to_string(d.join("csv/delta_c_ctrl_torque.csv")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "log_time_ns,publish_time_ns,sequence,header.cycle,tau[0],tau[1],tau[2]"
        );
        assert_eq!(lines[10], "109,109,9,9,9.5,0,1");
        assert_eq!(lines.len(), 11);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_cut_file_exports_up_to_its_last_chunk() {
        let d = tmp("cut");
        let file = d.join("a.mcap");
        write_file(&file);
        // Cut the finalised file in the middle of its second chunk.
        let bytes = std::fs::read(&file).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let second = &summary.chunk_indexes[1];
        let cut = second.chunk_start_offset as usize + second.chunk_length as usize / 2;
        std::fs::write(&file, &bytes[..cut]).unwrap();
        let r = export(&file, &d.join("csv")).unwrap();
        assert!(r.truncated.is_some());
        assert_eq!(r.messages, 6, "the first chunk: cycles 0..=5");
        let text = std::fs::read_to_string(d.join("csv/delta_c_ctrl_torque.csv")).unwrap();
        assert_eq!(text.lines().count(), 7);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_repaired_file_exports_whole() {
        let d = tmp("repair");
        let file = d.join("a.mcap");
        write_file(&file);
        let bytes = std::fs::read(&file).unwrap();
        // Cut just before the summary section: both chunks are complete, the footer is gone.
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let last = summary.chunk_indexes.last().unwrap();
        let cut = (last.chunk_start_offset + last.chunk_length) as usize;
        std::fs::write(&file, &bytes[..cut]).unwrap();
        let cli = |args: &[&str]| {
            #[derive(clap::Parser)]
            struct Cli {
                #[command(flatten)]
                export: ExportArgs,
            }
            <Cli as clap::Parser>::try_parse_from(
                std::iter::once("export").chain(args.iter().copied()),
            )
            .map(|c| c.export)
        };
        let path = file.to_str().unwrap();
        assert!(cli(&[path]).is_err(), "--csv or --repair is needed");
        let csv = d.join("csv");
        let before = export(&file, &csv).unwrap();
        assert_eq!(before.messages, 10, "nothing is torn");
        assert_eq!(before.truncated.as_deref(), Some("it has no footer"));
        let two = cli(&["--repair", path, path, "--csv", csv.to_str().unwrap()]).unwrap();
        let e = run(&two).unwrap_err().to_string();
        assert!(e.contains("--csv exports one file, 2 were given"), "{e}");
        let repair = cli(&["--repair", path]).unwrap();
        assert_eq!(run(&repair).unwrap(), ExitCode::SUCCESS);
        assert!(
            mcap::Summary::read(&std::fs::read(&file).unwrap())
                .unwrap()
                .is_some()
        );
        let r = export(&file, &csv).unwrap();
        assert!(r.truncated.is_none(), "{:?}", r.truncated);
        assert_eq!(r.messages, 10);
        // Not an MCAP: said so, and the exit code says it.
        let text = d.join("x.mcap");
        std::fs::write(&text, "cycle\n").unwrap();
        let bad = cli(&["--repair", path, text.to_str().unwrap()]).unwrap();
        assert_eq!(run(&bad).unwrap(), ExitCode::FAILURE);
        assert_eq!(std::fs::read_to_string(&text).unwrap(), "cycle\n");
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A file with one channel of schema `schema` on `topic`, holding `messages`.
    fn write_channel(path: &Path, schema: &str, topic: &str, messages: &[Vec<u8>]) {
        let f = std::fs::File::create(path).unwrap();
        let mut w = mcap::WriteOptions::new()
            .create(std::io::BufWriter::new(f))
            .unwrap();
        let schema = w.add_schema(schema, "jsonschema", b"{}").unwrap();
        let ch = w
            .add_channel(schema, topic, "json", &BTreeMap::new())
            .unwrap();
        for (k, data) in messages.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: 100 + k as u64,
                publish_time: 100 + k as u64,
            };
            w.write_to_known_channel(&header, data).unwrap();
        }
        w.finish().unwrap();
    }

    fn status_message() -> Vec<u8> {
        use delta_protocol::{ControllerKind, ControllerMode, ControllerStatus, Epoch, Header};
        let epoch = Epoch::from_raw(0x0123_4567_89ab_cdef).unwrap();
        let mut s = ControllerStatus::new(
            Header::new(7, 1_000, epoch),
            ControllerKind::AbfNtsmc,
            ControllerMode::Tracking,
        );
        s.wake_latency_ns = 4321;
        s.error = [0.1 + 0.2, -1e-300, f64::NAN];
        let mut out = Vec::new();
        delta_protocol::json::encode(&s, &mut out).unwrap();
        out
    }

    #[test]
    fn a_cells_channel_is_written_from_its_decoded_samples() {
        let d = tmp("typed");
        let file = d.join("a.mcap");
        let good = status_message();
        write_channel(
            &file,
            "delta.ControllerStatus",
            "/delta/c/ctrl/status",
            &[good.clone(), good.clone()],
        );
        let r = export(&file, &d.join("csv")).unwrap();
        assert_eq!(r.messages, 2);
        let text = std::fs::read_to_string(d.join("csv/delta_c_ctrl_status.csv")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        // The columns and cells are the message's own, field for field.
        let flat = &rows(&serde_json::from_slice(&good).unwrap())[0];
        let names: Vec<&str> = flat.iter().map(|(k, _)| k.as_str()).collect();
        let cells: Vec<String> = flat.iter().map(|(_, v)| quote(v)).collect();
        assert_eq!(
            lines[0],
            format!("log_time_ns,publish_time_ns,sequence,{}", names.join(","))
        );
        assert_eq!(lines[2], format!("101,101,1,{}", cells.join(",")));
        assert!(lines[0].contains(",wake_latency_ns,") && lines[2].contains(",4321,"));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_message_that_is_not_its_sample_is_refused_naming_the_field() {
        let d = tmp("typed-bad");
        let good = String::from_utf8(status_message()).unwrap();
        let cases = delta_logger::decode::malformed_status_cases(&good);
        for (i, (bad, said)) in cases.iter().enumerate() {
            assert_ne!(*bad, good, "case {i} changes the message");
            let file = d.join(format!("bad-{i}.mcap"));
            write_channel(
                &file,
                "delta.ControllerStatus",
                "/delta/c/ctrl/status",
                &[good.clone().into_bytes(), bad.clone().into_bytes()],
            );
            let e = format!("{:#}", export(&file, &d.join("csv")).unwrap_err());
            assert!(
                e.contains(&format!("bad-{i}.mcap: /delta/c/ctrl/status message 1"))
                    && e.contains(&format!("delta.ControllerStatus: {said}")),
                "{e}"
            );
        }
        // Another tool's schema on the same topic is flattened as it is.
        let file = d.join("other.mcap");
        let odd = br#"{"wake_latency_ns":"fast"}"#.to_vec();
        write_channel(&file, "acme.Status", "/delta/c/ctrl/status", &[odd]);
        export(&file, &d.join("csv")).unwrap();
        let text = std::fs::read_to_string(d.join("csv/delta_c_ctrl_status.csv")).unwrap();
        assert_eq!(
            text,
            "log_time_ns,publish_time_ns,sequence,wake_latency_ns\n100,100,0,fast\n"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn not_an_mcap_file_is_refused() {
        let d = tmp("bad");
        let file = d.join("x.mcap");
        std::fs::write(&file, "cycle,tau\n").unwrap();
        let e = export(&file, &d.join("csv")).unwrap_err().to_string();
        assert!(
            e.contains("x.mcap") && e.contains("not an MCAP file"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
