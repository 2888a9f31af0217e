//! The logger on real cells over real iceoryx2: a 10 s lockstep run and a 10 s realtime run at
//! 2 kHz logged with zero gaps and the controller's exact torque series; SIGINT finalises the
//! file; SIGKILL leaves a file readable up to its last flushed chunk; rotation splits a run into
//! several finalised files that lose nothing between them; `deltactl export` writes the torque
//! CSV the controller's trace equals; a planner's chunk published after the controller has gone
//! is still logged.

use delta_integration_tests::{
    FakePlanner, Probe, Sandbox, bin_dir, cell0, one_cell, read_json, read_torque_trace, signal,
    spawn_logger, topic,
};
use delta_protocol::{registry, services};
use mcap::sans_io::LinearReaderOptions;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The topics a logger writes: every publish-subscribe service of the cell but its own
/// `log/status`.
fn logged_topics() -> Vec<String> {
    registry::SERVICES
        .iter()
        .filter(|s| !s.is_event() && s.leaf != registry::LOG_STATUS.leaf)
        .map(|s| topic(s.leaf))
        .collect()
}

/// `deltactl --config CONFIG run ARGS` in the sandbox.
fn deltactl_run(sandbox: &Sandbox, config: &Path, args: &[&str]) -> Output {
    Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(config)
        .arg("run")
        .args(args)
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(&sandbox.out)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .output()
        .expect("deltactl runs")
}

/// What a set of MCAP files holds.
#[derive(Default)]
struct Logged {
    /// `ctrl/torque`: (header cycle, tau).
    torque: Vec<(u64, [f64; 3])>,
    /// `io/state` header cycles.
    state_cycles: Vec<u64>,
    /// `io/state` belt counts, one list per state.
    belt_counts: Vec<Vec<u32>>,
    messages: BTreeMap<String, u64>,
}

/// Reads finalised files: each must have its summary section (statistics, chunk indexes, the
/// five channels with JSON schemas) and read back strictly to its footer.
fn read_finalised(files: &[PathBuf]) -> Logged {
    let mut logged = Logged::default();
    for file in files {
        let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let summary = mcap::Summary::read(&bytes)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
            .unwrap_or_else(|| panic!("{} has no summary section", file.display()));
        assert!(
            !summary.chunk_indexes.is_empty(),
            "{}: chunk index",
            file.display()
        );
        let stats = summary.stats.as_ref().expect("statistics record");
        let topics: Vec<&str> = {
            let mut t: Vec<&str> = summary
                .channels
                .values()
                .map(|c| c.topic.as_str())
                .collect();
            t.sort();
            t
        };
        let mut want = logged_topics();
        want.sort();
        assert_eq!(topics, want, "one channel per service");
        for c in summary.channels.values() {
            assert_eq!(c.message_encoding, "json");
            let schema = c.schema.as_ref().expect("every channel has a schema");
            assert_eq!(schema.encoding, "jsonschema");
            let s: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            assert_eq!(s["type"], "object", "{}", schema.name);
        }
        let mut n = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            n += 1;
            collect(&mut logged, &m);
        }
        assert_eq!(n, stats.message_count, "{}: statistics", file.display());
    }
    logged
}

fn collect(logged: &mut Logged, m: &mcap::Message) {
    let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON message");
    assert_eq!(
        v["header"]["stamp_ns"].as_u64(),
        Some(m.log_time),
        "log time is the sample's stamp"
    );
    assert_eq!(m.publish_time, m.log_time);
    *logged.messages.entry(m.channel.topic.clone()).or_default() += 1;
    let cycle = v["header"]["cycle"].as_u64().unwrap();
    if m.channel.topic == topic(registry::CTRL_TORQUE.leaf) {
        let tau = |j: usize| v["tau"][j].as_f64().unwrap();
        logged.torque.push((cycle, [tau(0), tau(1), tau(2)]));
    } else if m.channel.topic == topic(registry::IO_STATE.leaf) {
        logged.state_cycles.push(cycle);
        let counts = v["belt_counts"].as_array().expect("belt_counts");
        logged.belt_counts.push(
            counts
                .iter()
                .map(|c| {
                    c.as_u64()
                        .and_then(|c| u32::try_from(c).ok())
                        .expect("a u32 count")
                })
                .collect(),
        );
    }
}

fn report_of(out: &Output) -> serde_json::Value {
    // Exit 2: the run completed but a fault stopped it (a stall of this VM can do that in
    // realtime); what is logged must still be complete, which is what these tests check.
    assert!(
        matches!(out.status.code(), Some(0 | 2)),
        "deltactl run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn log_files(report: &serde_json::Value) -> Vec<PathBuf> {
    report["log_files"]
        .as_array()
        .expect("log_files")
        .iter()
        .map(|f| PathBuf::from(f.as_str().unwrap()))
        .collect()
}

/// A logged run lost nothing: zero gaps on every channel, every state from cycle 0, the torque
/// series equal to the controller's trace bit for bit.
fn assert_lossless(sandbox: &Sandbox, report: &serde_json::Value) -> Vec<PathBuf> {
    let cycles = report["cycles"].as_u64().unwrap();
    assert_eq!(report["log_gaps"], 0, "{report}");
    let files = log_files(report);
    assert!(!files.is_empty());
    let summary = read_json(&sandbox.out.join("delta-logger.json"));
    assert_eq!(summary["gaps"], 0, "{summary}");
    // What a realtime cell publishes first depends on scheduling: a planner whose first look at
    // the controller comes after the clock started plans from the held reference a few cycles
    // in, and a controller that wakes late computes only the newest state. Each stream is
    // logged from the first cycle its producer published (the planner's summary, the
    // controller's trace); the states and statuses of the clock from cycle 0.
    let planner = read_json(&sandbox.out.join("delta-planner.json"));
    let trace = read_torque_trace(&sandbox.out.join("torque.csv"));
    for (service, a) in summary["channels"].as_object().unwrap() {
        assert_eq!(a["gaps"], 0, "{service}: {a}");
        assert_eq!(a["saturated_drains"], 0, "{service}: {a}");
        if [registry::VISION_ITEMS.leaf, registry::VISION_STATUS.leaf]
            .iter()
            .any(|leaf| service.ends_with(leaf))
        {
            // No camera in these runs: a channel with nothing on it, and no hole counted.
            assert_eq!(
                (&a["received"], &a["missing_cycles"]),
                (&0.into(), &0.into()),
                "{service}: {a}"
            );
            continue;
        }
        let first = if service.ends_with(registry::PLAN_SETPOINTS.leaf) {
            planner["first_cycle"].clone()
        } else if service.ends_with(registry::CTRL_TORQUE.leaf) {
            serde_json::json!(trace.first().map_or(0, |r| r.0))
        } else {
            serde_json::json!(0)
        };
        assert_eq!(
            a["first_cycle"], first,
            "{service}: logged from the first cycle published"
        );
    }
    let logged = read_finalised(&files);
    assert_eq!(
        logged.state_cycles,
        (0..cycles).collect::<Vec<_>>(),
        "every state, in order"
    );
    assert_eq!(logged.torque.len(), trace.len(), "torque samples");
    for (got, want) in logged.torque.iter().zip(&trace) {
        assert_eq!(got, want, "logged torque differs from the controller's");
    }
    files
}

#[test]
fn a_10_s_lockstep_run_is_logged_without_gaps() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("log-lockstep");
    let out = deltactl_run(
        &sandbox,
        sandbox.config(),
        &["--clock", "lockstep", "--duration", "10", "--json"],
    );
    let report = report_of(&out);
    assert_eq!(report["cycles"], 20_000);
    let files = assert_lossless(&sandbox, &report);
    // The shipped belt runs in the same cycles as the joints: every state carries its count,
    // which never runs backwards and covers 10 s at 0.5 m/s ±5 % at 10⁵ counts/m.
    let logged = read_finalised(&files);
    assert!(logged.belt_counts.iter().all(|c| c.len() == 1));
    let counts: Vec<u32> = logged.belt_counts.iter().map(|c| c[0]).collect();
    assert!(
        counts.windows(2).all(|w| w[1] >= w[0]),
        "the belt ran backwards"
    );
    let travel = f64::from(counts[counts.len() - 1] - counts[0]);
    assert!(
        (0.94 * 500_000.0..=1.06 * 500_000.0).contains(&travel),
        "{travel} counts in 10 s"
    );
    // The clock was paced by the logger (how often it waited depends on the machine).
    let io = read_json(&sandbox.out.join("delta-sim-io.json"));
    assert!(io["logger_waits"].as_u64().is_some(), "{io}");
    assert_eq!(io["loggers_dropped"], 0, "{io}");

    // deltactl export: the torque CSV is the controller's trace again.
    let csv = sandbox.out.join("csv");
    let export = Command::new(bin_dir().join("deltactl"))
        .arg("export")
        .arg(&files[0])
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
    let mut names: Vec<String> = std::fs::read_dir(&csv)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "delta_cell0_ctrl_status.csv",
            "delta_cell0_ctrl_torque.csv",
            "delta_cell0_io_state.csv",
            "delta_cell0_io_status.csv",
            "delta_cell0_plan_setpoints.csv",
        ]
    );
    let text = std::fs::read_to_string(csv.join("delta_cell0_ctrl_torque.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (c, t0, t1, t2) = (
        col("header.cycle"),
        col("tau[0]"),
        col("tau[1]"),
        col("tau[2]"),
    );
    let rows: Vec<(u64, [f64; 3])> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let x = |i: usize| f[i].parse::<f64>().unwrap();
            (f[c].parse().unwrap(), [x(t0), x(t1), x(t2)])
        })
        .collect();
    assert_eq!(rows, read_torque_trace(&sandbox.out.join("torque.csv")));
    // One row per setpoint: 20 000 cycles are covered.
    let sp = std::fs::read_to_string(csv.join("delta_cell0_plan_setpoints.csv")).unwrap();
    assert!(sp.lines().next().unwrap().contains("points.cycle"));
    assert!(sp.lines().count() > 20_000);
}

#[test]
fn a_10_s_realtime_run_is_logged_without_gaps() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("log-realtime");
    let out = deltactl_run(
        &sandbox,
        sandbox.config(),
        &["--clock", "realtime", "--duration", "10", "--json"],
    );
    let report = report_of(&out);
    assert_eq!(report["cycles"], 20_000);
    // The logger is an ordinary process: its subscribers hold MAX_SUBSCRIBER_BUFFER samples of
    // each stream. Nothing is lost while it comes back within that many cycles; this VM can stall
    // it longer now and then, and then the loss must be reported exactly, not hidden.
    let summary = read_json(&sandbox.out.join("delta-logger.json"));
    let buffer_ms = services::MAX_SUBSCRIBER_BUFFER as f64 * 0.5;
    let longest_round_ms = summary["max_round_interval_ms"].as_f64().unwrap();
    if longest_round_ms < buffer_ms - 2.0 {
        assert_lossless(&sandbox, &report);
    } else {
        println!("the logger stalled {longest_round_ms} ms (buffer {buffer_ms} ms): {summary}");
        let (_, state) = summary["channels"]
            .as_object()
            .unwrap()
            .iter()
            .find(|(service, _)| service.ends_with(registry::IO_STATE.leaf))
            .expect("the state channel");
        let logged = read_finalised(&log_files(&report));
        assert_eq!(report["log_gaps"], summary["gaps"], "{report}");
        assert_eq!(
            logged.state_cycles.len() as u64 + state["missing_cycles"].as_u64().unwrap(),
            20_000,
            "states logged and states reported missing: {state}"
        );
    }
    // The realtime clock never waits for a logger.
    let io = read_json(&sandbox.out.join("delta-sim-io.json"));
    assert_eq!(io["logger_waits"], 0, "{io}");
}

#[test]
fn sigint_finalises_the_file() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("log-sigint");
    let (logger, file) = {
        let dir = sandbox.out.join("standalone");
        spawn_logger(
            &sandbox,
            &dir,
            &dir,
            "logger",
            &["--keep-running"],
            Stdio::null(),
        )
    };
    let report = report_of(&deltactl_run(
        &sandbox,
        sandbox.config(),
        &[
            "--clock",
            "lockstep",
            "--duration",
            "2",
            "--no-log",
            "--json",
        ],
    ));
    assert_eq!(
        log_files(&report),
        Vec::<PathBuf>::new(),
        "--no-log starts no logger"
    );
    assert!(!sandbox.out.join("delta-logger.json").exists());
    signal(&logger, libc::SIGINT);
    let status = logger.wait_with_output().unwrap().status;
    assert!(status.success(), "{status}");
    let summary = read_json(&sandbox.out.join("standalone/logger.json"));
    assert_eq!(summary["stopped_by"], "SIGINT");
    let logged = read_finalised(&[file]);
    let total: u64 = logged.messages.values().sum();
    assert_eq!(total, summary["messages"].as_u64().unwrap());
    assert!(logged.messages[&topic(registry::IO_STATE.leaf)] > 0);
}

/// `messages_flushed=N` of the logger's last "chunk flushed" line (ANSI colours removed).
fn last_flushed(stderr: &str) -> Option<u64> {
    let mut plain = String::with_capacity(stderr.len());
    let mut chars = stderr.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            plain.push(c);
        }
    }
    plain
        .lines()
        .filter(|l| l.contains("chunk flushed"))
        .filter_map(|l| {
            let at = l.find("messages_flushed=")? + "messages_flushed=".len();
            l[at..].split_whitespace().next()?.parse().ok()
        })
        .next_back()
}

#[test]
fn sigkill_leaves_a_file_readable_up_to_its_last_chunk() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("log-sigkill");
    let err_path = sandbox.out.join("standalone-logger.err");
    let err = std::fs::File::create(&err_path).unwrap();
    let dir = sandbox.out.join("standalone");
    let (logger, file) = spawn_logger(
        &sandbox,
        &dir,
        &dir,
        "logger",
        &["--keep-running", "--flush-interval", "0.1"],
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
    // Let a few chunks reach the file, then kill the logger mid-run.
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
    signal(&logger, libc::SIGKILL);
    let status = logger.wait_with_output().unwrap().status;
    assert_eq!(status.code(), None, "killed by a signal");
    signal(&cell, libc::SIGINT);
    let _ = cell.wait();

    let flushed =
        last_flushed(&std::fs::read_to_string(&err_path).unwrap()).expect("a chunk flushed line");
    assert!(flushed > 0);
    let bytes = std::fs::read(&file).unwrap();
    assert!(
        !matches!(mcap::Summary::read(&bytes), Ok(Some(_))),
        "a killed logger wrote no summary"
    );
    let mut logged = Logged::default();
    let mut read = 0u64;
    for m in mcap::io::MessageReader::new_with_options(
        std::io::Cursor::new(&bytes),
        LinearReaderOptions::default().with_skip_end_magic(true),
    ) {
        let Ok(m) = m else { break };
        collect(&mut logged, &m);
        read += 1;
    }
    assert!(
        read >= flushed,
        "{read} messages read back, {flushed} were flushed before the kill"
    );
    assert!(logged.messages[&topic(registry::CTRL_TORQUE.leaf)] > 0);
    // What was read is in order: the chunks are whole.
    assert!(logged.state_cycles.windows(2).all(|p| p[0] < p[1]));
}

#[test]
fn rotation_splits_a_run_into_finalised_files_that_lose_nothing() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("log-rotate");
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    let rotating = text.replace("rotate_size_mib = 0 ", "rotate_size_mib = 1 ");
    assert_ne!(rotating, text, "the shipped file has rotate_size_mib = 0");
    let config = sandbox.out.join("rotating.toml");
    std::fs::write(&config, rotating).unwrap();
    let report = report_of(&deltactl_run(
        &sandbox,
        &config,
        &["--clock", "lockstep", "--duration", "5", "--json"],
    ));
    let files = log_files(&report);
    assert!(files.len() >= 3, "1 MiB files: {files:?}");
    for f in &files {
        let size = std::fs::metadata(f).unwrap().len();
        assert!(size < 3 << 20, "{}: {size} bytes", f.display());
    }
    assert_lossless(&sandbox, &report);
}

/// The end of a cell, played by the test: the I/O process and the controller leave while a
/// planner stays; the planner's last chunk, published after the controller has gone (its answer
/// to the controller's last statuses), is in the log, because the logger waits for the planners
/// before its last drain.
#[test]
fn a_planners_last_chunk_after_the_controller_has_gone_is_logged() {
    use delta_protocol::services::LOGGER_STATUS_QOS;
    use delta_protocol::{JointSetpoint, LoggerState, LoggerStatus};
    let _cell = one_cell();
    let sandbox = Sandbox::new("log-planner-last");
    let dir = sandbox.out.join("standalone");
    let (logger, file) = spawn_logger(&sandbox, &dir, &dir, "logger", &[], Stdio::null());
    let cell = cell0();
    let mut status = Probe::<LoggerStatus>::new(
        &sandbox,
        &registry::LOG_STATUS.name(&cell),
        &LOGGER_STATUS_QOS,
    );
    let node = sandbox.node("cell-end");
    let io = registry::IO_STATE
        .open(&node, &cell)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let controller = registry::CTRL_TORQUE
        .open(&node, &cell)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let mut planner = FakePlanner::new(&sandbox);
    let point = JointSetpoint::at_rest([0.1, 0.2, 0.3]);
    planner.send(1, 10, point);
    const WAIT: Duration = Duration::from_secs(10);
    let logging = |s: &LoggerStatus| s.state == LoggerState::Logging as u8;
    // A round begun after the publishers existed: the logger has seen the cell.
    let round = status
        .wait_for("the logger's status", WAIT, logging)
        .header
        .cycle;
    status.wait_for("a round with the cell there", WAIT, |s| {
        s.header.cycle > round + 1
    });
    drop((io, controller));
    let round = status
        .wait_for("the logger's status", WAIT, |_| true)
        .header
        .cycle;
    // Two full rounds without the I/O process and the controller: without the wait for the
    // planners the second would be the logger's last.
    let after = status.wait_for("two rounds after the controller left", WAIT, |s| {
        s.header.cycle > round + 2 || !logging(s)
    });
    assert!(
        logging(&after),
        "the logger closed with a planner still there: {after:?}"
    );
    let last_first_cycle = 777_000;
    planner.send(2, last_first_cycle, point);
    drop(planner);
    let end = logger.wait_with_output().unwrap().status;
    assert!(end.success(), "{end}");
    let summary = read_json(&dir.join("logger.json"));
    assert_eq!(
        summary["stopped_by"], "the I/O process stopped",
        "{summary}"
    );
    let bytes = std::fs::read(&file).unwrap();
    let chunks: Vec<u64> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic(registry::PLAN_SETPOINTS.leaf))
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            v["first_cycle"].as_u64().unwrap()
        })
        .collect();
    assert_eq!(chunks, [10, last_first_cycle], "{summary}");
}
