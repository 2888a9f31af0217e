//! A log cut short by a SIGKILLed logger, read with the standard third-party reader (the Python
//! `mcap` package, `make_reader(...).iter_messages()`, which needs the footer): it refuses the
//! file as the killed logger left it; a logger started next in the same directory repairs it, and
//! then it reads every message that the project's own reader finds in the complete chunks. A
//! second logger started while the first is alive leaves the first one's file alone, and
//! `deltactl export --repair` repairs a copy of the file the same way on demand.

use delta_integration_tests::python::{PythonRead, read_mcap as read_with_python};
use delta_integration_tests::{Sandbox, bin_dir, python, read_json, signal, spawn_logger, topic};
use delta_protocol::registry;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The standalone loggers here outlive their cell and flush often, so a SIGKILL leaves chunks.
const KEEP_RUNNING: [&str; 3] = ["--keep-running", "--flush-interval", "0.1"];

/// Stops a logger with SIGINT and returns its summary.
fn stop_logger(sandbox: &Sandbox, logger: Child, name: &str) -> serde_json::Value {
    signal(&logger, libc::SIGINT);
    let status = logger.wait_with_output().unwrap().status;
    assert!(status.success(), "logger {name}: {status}");
    read_json(&sandbox.out.join(format!("{name}.json")))
}

/// The repairs a logger's summary lists, by file.
fn repairs(summary: &serde_json::Value) -> BTreeMap<PathBuf, serde_json::Value> {
    summary["repairs"]
        .as_array()
        .unwrap_or_else(|| panic!("no repairs in {summary}"))
        .iter()
        .map(|r| (PathBuf::from(r["file"].as_str().unwrap()), r.clone()))
        .collect()
}

/// `deltactl ARGS`: exit status, stdout, stderr.
fn deltactl(args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let out = Command::new(bin_dir().join("deltactl"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// What the project's own reader (`deltactl export`, which reads up to the last complete chunk)
/// finds in `file`: messages per topic, and whether it said the file is not finalised.
fn exported(file: &Path, csv: &Path) -> (BTreeMap<String, u64>, bool) {
    let (ok, stdout, stderr) = deltactl(&[
        "export".as_ref(),
        file.as_os_str(),
        "--csv".as_ref(),
        csv.as_os_str(),
    ]);
    assert!(ok, "deltactl export: {stderr}");
    // `<topic>: <rows> rows from <messages> messages -> <csv>`
    let counts = stdout
        .lines()
        .map(|l| {
            let (topic, rest) = l.split_once(": ").unwrap();
            let messages = rest.split_whitespace().nth(3).unwrap().parse().unwrap();
            (topic.to_string(), messages)
        })
        .collect();
    (counts, stderr.contains("is not finalised"))
}

#[test]
fn a_killed_loggers_file_opens_with_the_standard_reader_once_a_new_logger_started() {
    let Some(python) = python::python_or_skip("the standard MCAP reader test") else {
        return;
    };
    // Fail here, with the fix, rather than deep in the test.
    let _ = read_with_python(&python, Path::new("/dev/null"));
    let sandbox = Sandbox::new("mcap-repair");
    let dir = sandbox.out.join("logs");
    let err_path = sandbox.out.join("first-logger.err");
    let err = std::fs::File::create(&err_path).unwrap();
    let (first, file) = spawn_logger(
        &sandbox,
        &dir,
        &sandbox.out,
        "first",
        &KEEP_RUNNING,
        Stdio::from(err),
    );
    let mut cell = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(sandbox.config())
        .args(["run", "--clock", "lockstep", "--duration", "60", "--no-log"])
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(&sandbox.out)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        let text = std::fs::read_to_string(&err_path).unwrap_or_default();
        if text.matches("chunk flushed").count() >= 5 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no chunks flushed: {text}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }

    // A second logger in the same directory while the first writes: the first one's file is left
    // alone (its writer holds the lock).
    let (second, second_file) = spawn_logger(
        &sandbox,
        &dir,
        &sandbox.out,
        "second",
        &KEEP_RUNNING,
        Stdio::null(),
    );
    assert!(first_alive(&first));

    // Then the first logger dies with the cell running.
    signal(&first, libc::SIGKILL);
    assert!(
        cell.try_wait().unwrap().is_none(),
        "the cell runs while its logger is killed"
    );
    let status = first.wait_with_output().unwrap().status;
    assert_eq!(status.code(), None, "killed by a signal");
    signal(&cell, libc::SIGINT);
    let _ = cell.wait();
    let summary = stop_logger(&sandbox, second, "second");
    let seen = repairs(&summary);
    assert_eq!(
        seen.get(&file).map(|r| r["outcome"].clone()),
        Some("in_use".into()),
        "{summary}"
    );
    assert!(!seen.contains_key(&second_file));

    // As the killed logger left it: the project's reader gets the complete chunks, the standard
    // reader refuses the file.
    let unfinished = std::fs::read(&file).unwrap();
    assert!(
        !matches!(mcap::Summary::read(&unfinished), Ok(Some(_))),
        "a killed logger wrote no summary"
    );
    let in_chunks = in_complete_chunks(&unfinished);
    let total: u64 = in_chunks.values().sum();
    assert!(
        in_chunks
            .get(&topic(registry::CTRL_TORQUE.leaf))
            .is_some_and(|n| *n > 0),
        "{in_chunks:?}"
    );
    let (exported_before, said_unfinished) = exported(&file, &sandbox.out.join("csv-before"));
    assert!(
        said_unfinished,
        "deltactl export says the file is not finalised"
    );
    match read_with_python(&python, &file) {
        PythonRead::Refused(why) => assert!(!why.is_empty()),
        PythonRead::Read { message_count, .. } => {
            panic!("make_reader read an unfinished file ({message_count} messages)")
        }
    }

    // A new logger in that directory repairs it before it logs.
    let (third, third_file) = spawn_logger(
        &sandbox,
        &dir,
        &sandbox.out,
        "third",
        &KEEP_RUNNING,
        Stdio::null(),
    );
    assert_ne!(third_file, file);
    // It repairs on a thread of its own, without delaying its start.
    let start = Instant::now();
    while !matches!(
        mcap::Summary::read(&std::fs::read(&file).unwrap()),
        Ok(Some(_))
    ) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "not repaired within 60 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let summary = stop_logger(&sandbox, third, "third");
    let seen = repairs(&summary);
    let repair = seen.get(&file).unwrap_or_else(|| panic!("{summary}"));
    assert_eq!(repair["outcome"], "repaired", "{repair}");
    assert_eq!(repair["messages_kept"], total, "{repair}");
    // deltactl export also reads the messages of a torn last chunk that still decode: what the
    // repair counts as dropped (a torn chunk's CRC cannot be checked).
    assert_eq!(
        exported_before.values().sum::<u64>(),
        total + repair["messages_dropped"].as_u64().unwrap(),
        "{repair}"
    );
    assert_eq!(
        repair["original_bytes"].as_u64(),
        Some(unfinished.len() as u64)
    );
    assert_eq!(
        seen.len(),
        1,
        "the second logger's file was finalised by SIGINT: {summary}"
    );
    match read_with_python(&python, &file) {
        PythonRead::Read {
            counts,
            message_count,
        } => {
            assert_eq!(counts, in_chunks, "every message of the complete chunks");
            assert_eq!(message_count, total, "the summary's statistics");
        }
        PythonRead::Refused(why) => panic!("the repaired file is refused: {why}"),
    }
    let (after, said_unfinished) = exported(&file, &sandbox.out.join("csv-after"));
    assert!(!said_unfinished, "read whole");
    assert_eq!(
        after, in_chunks,
        "deltactl export reads the repaired file whole"
    );
    for finalised in [&second_file, &third_file] {
        assert!(
            matches!(
                read_with_python(&python, finalised),
                PythonRead::Read { .. }
            ),
            "{}",
            finalised.display()
        );
    }

    // On demand: `deltactl export --repair` on a copy of the file as the killed logger left it.
    let copy = sandbox.out.join("copy.mcap");
    std::fs::write(&copy, &unfinished).unwrap();
    let text = sandbox.out.join("notes.mcap");
    std::fs::write(&text, "not a log\n").unwrap();
    let (ok, stdout, _) = deltactl(&[
        "export".as_ref(),
        "--repair".as_ref(),
        copy.as_os_str(),
        text.as_os_str(),
    ]);
    assert!(!ok, "one of the files is not an MCAP: {stdout}");
    let line = |f: &Path| {
        let prefix = format!("{}: ", f.display());
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(&prefix).map(str::to_string))
            .unwrap_or_else(|| panic!("no line for {}: {stdout}", f.display()))
    };
    assert!(
        line(&copy).starts_with(&format!("repaired: kept {total} messages")),
        "{stdout}"
    );
    assert!(line(&text).contains("not an MCAP file"), "{stdout}");
    assert_eq!(std::fs::read_to_string(&text).unwrap(), "not a log\n");
    match read_with_python(&python, &copy) {
        PythonRead::Read { counts, .. } => assert_eq!(counts, in_chunks),
        PythonRead::Refused(why) => panic!("the repaired copy is refused: {why}"),
    }
}

/// Messages per topic in the complete chunks of an unfinished file, read with the `mcap` crate:
/// its records in order up to the first that is cut short, each chunk whole and its CRC checked.
fn in_complete_chunks(bytes: &[u8]) -> BTreeMap<String, u64> {
    use mcap::records::Record;
    let mut topics = BTreeMap::new();
    let mut counts = BTreeMap::new();
    let records = mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .unwrap();
    for record in records {
        let Ok(Record::Chunk { header, data }) = record else {
            if record.is_err() {
                break;
            }
            continue;
        };
        let inner: Vec<Record> = mcap::read::ChunkReader::new(header, &data)
            .unwrap()
            .collect::<Result<_, _>>()
            .expect("a complete chunk decodes");
        for r in inner {
            match r {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic);
                }
                Record::Message { header, .. } => {
                    *counts
                        .entry(topics[&header.channel_id].clone())
                        .or_insert(0) += 1;
                }
                _ => {}
            }
        }
    }
    counts
}

fn first_alive(child: &Child) -> bool {
    // SAFETY: signal 0 only checks that our own, not yet reaped child exists.
    unsafe { libc::kill(child.id() as libc::pid_t, 0) == 0 }
}
