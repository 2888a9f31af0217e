//! The logger binary against samples this test publishes itself: producer skips are told apart
//! from losses, a deliberate overflow is reported as gaps (never silently), the status on
//! `log/status` says the same, the file is finalised on SIGTERM, and the logger stops by itself
//! when the I/O process goes. Bad options are refused naming the key, the value and the range.

use delta_protocol::registry::{CTRL_TORQUE, IO_STATE, LOG_STATUS};
use delta_protocol::services::IpcNode;
use delta_protocol::{
    CellName, Epoch, Header, JointState, LoggerState, LoggerStatus, TorqueCommand,
};
use iceoryx2::prelude::SignalHandlingMode;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml")
}

/// A private iceoryx2 world and output directory, removed afterwards (with /dev/shm files).
struct World {
    prefix: String,
    root: PathBuf,
    out: PathBuf,
    ipc: iceoryx2::config::Config,
}

impl World {
    fn new() -> World {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let prefix = format!("dlg{}x{n}_", std::process::id());
        let root = PathBuf::from(format!("/tmp/dlg-{}-{n}/", std::process::id()));
        let out = std::env::temp_dir().join(format!("delta-logger-it-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&out).unwrap();
        delta_protocol::ipc_config::prepare_root_dir(&root).unwrap();
        let ipc = delta_protocol::ipc_config(&root, &prefix).unwrap();
        World {
            prefix,
            root,
            out,
            ipc,
        }
    }

    fn node(&self, name: &str) -> IpcNode {
        delta_service::node::create_node(name, &self.ipc, SignalHandlingMode::Disabled).unwrap()
    }

    fn logger(&self, extra: &[&str]) -> Child {
        Command::new(env!("CARGO_BIN_EXE_delta-logger"))
            .arg("--config")
            .arg(config())
            .arg("--ipc-root")
            .arg(&self.root)
            .arg("--ipc-prefix")
            .arg(&self.prefix)
            .arg("--out-dir")
            .arg(self.out.join("log"))
            .arg("--summary")
            .arg(self.out.join("logger.json"))
            .arg("--ready-file")
            .arg(self.out.join("ready"))
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("delta-logger starts")
    }

    fn wait_ready(&self, child: &mut Child) -> PathBuf {
        let start = Instant::now();
        loop {
            if let Ok(t) = std::fs::read_to_string(self.out.join("ready")) {
                return PathBuf::from(t.trim());
            }
            assert!(
                child.try_wait().unwrap().is_none(),
                "the logger ended early"
            );
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "logger not ready"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn summary(&self) -> serde_json::Value {
        let text = std::fs::read_to_string(self.out.join("logger.json")).expect("summary");
        serde_json::from_str(&text).unwrap()
    }
}

impl Drop for World {
    fn drop(&mut self) {
        if let Ok(d) = std::fs::read_dir("/dev/shm") {
            for e in d.flatten() {
                if e.file_name().to_string_lossy().starts_with(&self.prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.root);
        let _ = std::fs::remove_dir_all(&self.out);
    }
}

fn terminate(child: Child) -> std::process::Output {
    // SAFETY: the pid is our own child's, not reaped yet.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    child.wait_with_output().expect("logger ends")
}

fn state(k: u64, epoch: Epoch) -> JointState {
    JointState::new(
        Header::new(k, 1_000_000 + k, epoch),
        [0.1; 3],
        [0.0; 3],
        [0.0; 3],
    )
}

/// The cycles of the `io/state` messages in the finalised file.
fn logged_state_cycles(file: &Path) -> Vec<u64> {
    let bytes = std::fs::read(file).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "the file is finalised"
    );
    let topic = format!("/{}", IO_STATE.name(&CellName::new("cell0").unwrap()));
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(v["header"]["stamp_ns"].as_u64(), Some(m.log_time));
            v["header"]["cycle"].as_u64().unwrap()
        })
        .collect()
}

#[test]
fn producer_skips_are_not_gaps_and_an_overflow_is() {
    let w = World::new();
    let mut logger = w.logger(&["--keep-running"]);
    let file = w.wait_ready(&mut logger);
    let cell = CellName::new("cell0").unwrap();
    let node = w.node("test-io");
    let publisher = IO_STATE
        .open(&node, &cell)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let status_sub = LOG_STATUS
        .open(&node, &cell)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let epoch = Epoch::generate();
    let send = |k: u64| {
        let sample = publisher.loan_uninit().unwrap();
        sample.write_payload(state(k, epoch)).send().unwrap();
    };
    // 0..100, then the producer skips 100..110 (as a timer overrun would), then 110..200: slow
    // enough that the logger's buffer never fills.
    for k in (0..100).chain(110..200) {
        send(k);
        std::thread::sleep(Duration::from_micros(200));
    }
    // Wait for the logger to report 199, then a burst far faster than its drains: its 256-sample
    // buffer overflows.
    let newest_status = |until: &dyn Fn(&LoggerStatus) -> bool| -> LoggerStatus {
        let start = Instant::now();
        loop {
            while let Some(s) = status_sub.receive().unwrap() {
                let s = *s.payload();
                if until(&s) {
                    return s;
                }
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no such status");
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    let s = newest_status(&|s| s.channels[0].last_cycle == 199);
    assert_eq!(s.validate(), Ok(()));
    assert_eq!(s.logger_state(), Ok(LoggerState::Logging));
    assert!(!s.paces());
    assert_eq!((s.channels[0].missing_cycles, s.channels[0].gaps), (10, 0));
    const BURST: u64 = 20_000;
    for k in 200..200 + BURST {
        send(k);
    }
    let last = 200 + BURST - 1;
    let s = newest_status(&|s| s.channels[0].last_cycle == last);
    assert!(
        s.channels[0].gaps > 0,
        "the overflow is reported: {:?}",
        s.channels[0]
    );
    assert!(s.channels[0].saturated_drains > 0);

    let out = terminate(logger);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = w.summary();
    let a = &summary["channels"][IO_STATE.name(&cell)];
    let received = a["received"].as_u64().unwrap();
    let missing = a["missing_cycles"].as_u64().unwrap();
    let gaps = a["gaps"].as_u64().unwrap();
    // Every cycle is either logged or counted missing; the producer's 10 are not gaps.
    assert_eq!(received + missing, last + 1, "{a}");
    assert_eq!(missing, 10 + gaps, "{a}");
    assert!(gaps > 0 && gaps == summary["gaps"].as_u64().unwrap());
    assert_eq!(summary["stopped_by"], "SIGTERM");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("possibly lost"),
        "the loss is said on exit: {stderr}"
    );
    // The file holds exactly what was received, in order.
    let cycles = logged_state_cycles(&file);
    assert_eq!(cycles.len() as u64, received);
    assert!(cycles.windows(2).all(|p| p[0] < p[1]));
    assert_eq!(&cycles[..100], &(0..100).collect::<Vec<_>>()[..]);
    assert_eq!(cycles[100], 110);
}

#[test]
fn the_logger_stops_by_itself_when_the_io_process_goes() {
    let w = World::new();
    let mut logger = w.logger(&[]);
    let file = w.wait_ready(&mut logger);
    let cell = CellName::new("cell0").unwrap();
    {
        let node = w.node("test-io");
        let state_pub = IO_STATE
            .open(&node, &cell)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        let torque_pub = CTRL_TORQUE
            .open(&node, &cell)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        let epoch = Epoch::generate();
        for k in 0..50 {
            let s = state_pub.loan_uninit().unwrap();
            s.write_payload(state(k, epoch)).send().unwrap();
            let t = torque_pub.loan_uninit().unwrap();
            t.write_payload(TorqueCommand::new(
                Header::new(k, 2_000_000 + k, epoch),
                epoch.raw(),
                [k as f64; 3],
            ))
            .send()
            .unwrap();
            std::thread::sleep(Duration::from_micros(500));
        }
        // The publishers go: the samples still buffered must be logged all the same.
    }
    let start = Instant::now();
    while logger.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the logger did not stop when the I/O process went"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = logger.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = w.summary();
    assert_eq!(summary["stopped_by"], "the I/O process stopped");
    assert_eq!(summary["gaps"], 0);
    assert_eq!(logged_state_cycles(&file), (0..50).collect::<Vec<_>>());
    assert_eq!(summary["channels"][CTRL_TORQUE.name(&cell)]["received"], 50);
}

#[test]
fn bad_options_are_refused_with_key_value_and_range() {
    let w = World::new();
    let out = w
        .logger(&["--rotate-interval", "0.5"])
        .wait_with_output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("logger.rotate_interval_s = 0.5")
            && err.contains("0 (off) or 1 <= rotate_interval_s <= 604800"),
        "{err}"
    );
    let out = w
        .logger(&["--compression", "lz77"])
        .wait_with_output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("lz77") && err.contains("zstd"), "{err}");
}
