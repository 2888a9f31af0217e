//! `delta-monitor` on real (realtime) cells over real iceoryx2: `--once --json` shows the cell's processes
//! and a plausible controller status; a `--json --interval` monitor survives its cell being
//! killed (it says "absent") and attaches to the next cell on the same prefix; `--foxglove` serves the
//! channels over the Foxglove WebSocket protocol and a client receives decoded samples; bad
//! options are refused by name.

use delta_integration_tests::{Sandbox, bin_dir, one_cell, topic};
use delta_protocol::registry;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Generous: the machine stalls, lockstep start-up takes a while under load.
const TIMEOUT: Duration = Duration::from_secs(60);

fn monitor_bin() -> PathBuf {
    let p = bin_dir().join("delta-monitor");
    assert!(
        p.is_file(),
        "delta-monitor is not built in {}: build the workspace first",
        bin_dir().display()
    );
    p
}

/// A child process that is stopped (SIGINT, then SIGKILL) and reaped when dropped, also when the
/// test fails.
struct Guard {
    child: Option<Child>,
    what: &'static str,
}

impl Guard {
    fn new(child: Child, what: &'static str) -> Guard {
        Guard {
            child: Some(child),
            what,
        }
    }

    fn child(&mut self) -> &mut Child {
        self.child.as_mut().expect("running")
    }

    fn alive(&mut self) -> bool {
        matches!(self.child().try_wait(), Ok(None))
    }

    /// SIGKILL and reap.
    fn kill(&mut self) {
        let mut child = self.child.take().expect("running");
        let _ = child.kill();
        let _ = child.wait();
    }

    /// SIGINT, then waits up to `timeout` (SIGKILL after it).
    fn stop(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let mut child = self.child.take().expect("running");
        if matches!(child.try_wait(), Ok(None)) {
            // SAFETY: the pid is our own child's, not reaped yet (try_wait saw it running).
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
        }
        let start = Instant::now();
        loop {
            if let Some(s) = child.try_wait().expect("wait") {
                return s;
            }
            if start.elapsed() > timeout {
                eprintln!("{}: no exit after SIGINT, killing it", self.what);
                let _ = child.kill();
                return child.wait().expect("wait");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if self.child.is_some() {
            self.stop(Duration::from_secs(10));
        }
    }
}

/// `deltactl run` of a realtime cell for ten minutes, in the background (stopped by its guard).
/// Realtime, not lockstep: a lockstep cell without a pacing logger runs tens of times faster than
/// its simulated time, so no duration keeps it up for long.
fn start_cell(sandbox: &Sandbox, out: &str) -> Guard {
    let dir = sandbox.out.join(out);
    std::fs::create_dir_all(&dir).unwrap();
    let child = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(sandbox.config())
        .args([
            "run",
            "--clock",
            "realtime",
            "--duration",
            "600",
            "--no-log",
        ])
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(&dir)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("deltactl run starts");
    Guard::new(child, "deltactl run")
}

fn monitor(sandbox: &Sandbox, args: &[&str]) -> Command {
    let mut cmd = Command::new(monitor_bin());
    cmd.arg("--config")
        .arg(sandbox.config())
        .args(sandbox.ipc_args())
        .args(args)
        .stdin(Stdio::null());
    cmd
}

/// One `--once --json` snapshot.
fn once(sandbox: &Sandbox) -> Value {
    let out = monitor(sandbox, &["--once", "--json", "--wait", "5"])
        .output()
        .expect("delta-monitor runs");
    assert!(
        out.status.success(),
        "delta-monitor --once failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "not one JSON object ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn process_roles(snap: &Value) -> Vec<String> {
    let mut roles: Vec<String> = snap["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["state"] == "alive")
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect();
    roles.sort();
    roles
}

/// The cell is tracking, and the monitor's node list (refreshed every 250 ms, so a little behind
/// the samples) shows its three processes.
fn tracking(snap: &Value) -> bool {
    let roles = process_roles(snap);
    snap["state"] == "running"
        && snap["controller"]["mode"] == "Tracking"
        && snap["planner"]["verdict"] == "Accepted"
        && snap["io"]["watchdog"] == "Armed"
        && ["controller.cell0", "planner.cell0", "sim-io.cell0"]
            .iter()
            .all(|r| roles.iter().any(|x| x == r))
}

fn assert_plausible(snap: &Value) {
    let roles = process_roles(snap);
    for role in ["controller.cell0", "planner.cell0", "sim-io.cell0"] {
        assert!(roles.iter().any(|r| r == role), "{role} in {roles:?}");
    }
    assert!(
        !roles.iter().any(|r| r.starts_with("monitor.")),
        "its own node is not listed: {roles:?}"
    );
    let c = &snap["controller"];
    assert_eq!(c["law"], "AbfNtsmc", "{c}");
    assert!(c["cycle"].as_u64().unwrap() > 0, "{c}");
    assert_eq!(c["fault"], Value::Null, "{c}");
    let compute = &c["compute_us"];
    let (p50, max) = (
        compute["p50"].as_f64().unwrap(),
        compute["max"].as_f64().unwrap(),
    );
    assert!(p50 > 0.0 && p50 <= max, "{compute}");
    assert!(c["timing_cycles"].as_u64().unwrap() > 0);
    assert_eq!(snap["io"]["clock"], "Realtime");
    assert_eq!(snap["io"]["bus_period_us"], 500.0);
    let p = &snap["planner"];
    assert!(
        p["setpoints_end"].as_u64().unwrap() >= c["cycle"].as_u64().unwrap(),
        "{p}"
    );
    for j in snap["joints"].as_array().unwrap() {
        let (q, q_d, e) = (
            j["q"].as_f64().unwrap(),
            j["q_d"].as_f64().unwrap(),
            j["error"].as_f64().unwrap(),
        );
        // Angles of a reachable pose, an error of a tracking controller.
        assert!(q.abs() < 3.2 && q_d.abs() < 3.2, "{j}");
        assert!(e.abs() < 0.1, "{j}");
        assert!(j["torque"].as_f64().unwrap().is_finite(), "{j}");
    }
    let attached = snap["attached"].as_array().unwrap();
    assert!(attached.len() >= 5, "{attached:?}");
}

#[test]
fn once_json_shows_the_cell_and_a_plausible_controller_status() {
    let _one = one_cell();
    let sandbox = Sandbox::new("monitor-once");
    // Absent before the cell starts: the monitor says so and creates nothing.
    let snap = once(&sandbox);
    assert_eq!(snap["state"], "absent", "{snap}");
    assert_eq!(snap["attached"], serde_json::json!([]));
    assert!(snap["controller"].is_null());

    let mut cell = start_cell(&sandbox, "cell");
    let start = Instant::now();
    let snap = loop {
        let snap = once(&sandbox);
        if tracking(&snap) {
            break snap;
        }
        assert!(cell.alive(), "the cell ended early");
        assert!(start.elapsed() < TIMEOUT, "never tracking: {snap}");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_plausible(&snap);
    // A second look sees the controller further on.
    let later = once(&sandbox);
    assert!(
        later["controller"]["cycle"].as_u64() > snap["controller"]["cycle"].as_u64(),
        "{later}"
    );
    let status = cell.stop(Duration::from_secs(30));
    assert!(
        status.success(),
        "the cell with monitors attached: {status}"
    );
}

/// Reads a `--json` monitor's lines into a channel.
fn lines_of(guard: &mut Guard) -> mpsc::Receiver<Value> {
    let stdout = guard.child().stdout.take().expect("piped stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let v: Value = serde_json::from_str(&line)
                .unwrap_or_else(|e| panic!("not a JSON line ({e}): {line}"));
            if tx.send(v).is_err() {
                break;
            }
        }
    });
    rx
}

/// The first snapshot satisfying `want`, within [`TIMEOUT`].
fn wait_for(rx: &mpsc::Receiver<Value>, what: &str, want: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    let mut last = Value::Null;
    while start.elapsed() < TIMEOUT {
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok(v) if want(&v) => return v,
            Ok(v) => last = v,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                panic!("the monitor stopped while waiting for {what}; last: {last}")
            }
        }
    }
    panic!("no snapshot with {what} within {TIMEOUT:?}; last: {last}")
}

#[test]
fn the_monitor_survives_the_cell_going_away_and_coming_back() {
    let _one = one_cell();
    let sandbox = Sandbox::new("monitor-reattach");
    let summary = sandbox.out.join("monitor.json");
    let mut mon = Guard::new(
        monitor(&sandbox, &["--json", "--interval", "0.2", "--summary"])
            .arg(&summary)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("delta-monitor starts"),
        "delta-monitor",
    );
    let rx = lines_of(&mut mon);
    wait_for(&rx, "state absent before the cell", |v| {
        v["state"] == "absent"
    });

    let mut first = start_cell(&sandbox, "first");
    let seen = wait_for(&rx, "the first cell tracking", tracking);
    let first_epoch = seen["controller"]["epoch"].as_str().unwrap().to_string();
    assert_plausible(&seen);
    // The first cell dies without cleaning up: SIGKILL for deltactl and for each process the
    // monitor lists (their pids are the monitor's own report).
    first.kill();
    let pids: Vec<i32> = seen["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["state"] == "alive")
        .map(|p| p["pid"].as_i64().unwrap() as i32)
        .collect();
    assert_eq!(pids.len(), 3, "{seen}");
    for pid in &pids {
        // SAFETY: plain kill(2) on a pid of the cell that was alive a moment ago (the grandchild
        // of this test; the pid space is not recycled within a second).
        unsafe { libc::kill(*pid, libc::SIGKILL) };
    }
    let gone = wait_for(&rx, "state absent after the kill", |v| {
        v["state"] == "absent"
    });
    assert_eq!(gone["attached"], serde_json::json!([]), "detached: {gone}");
    assert!(
        gone["processes"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p["state"] != "alive"),
        "killed nodes are not alive: {gone}"
    );
    assert!(mon.alive(), "the monitor outlives its cell");

    let mut second = start_cell(&sandbox, "second");
    let back = wait_for(&rx, "the second cell tracking", |v| {
        tracking(v) && v["controller"]["epoch"].as_str() != Some(first_epoch.as_str())
    });
    assert_plausible(&back);
    let status = second.stop(Duration::from_secs(30));
    assert!(status.success(), "the second cell: {status}");
    wait_for(&rx, "state absent after the second cell", |v| {
        v["state"] == "absent"
    });
    assert!(
        mon.stop(Duration::from_secs(10)).success(),
        "SIGINT ends the monitor cleanly"
    );
    // Its summary is its last snapshot: the cell gone again.
    let last: delta_monitor::model::Snapshot = delta_integration_tests::read_summary(&summary);
    assert_eq!(last.cell, "cell0", "{last:?}");
    assert_eq!(
        last.state,
        delta_monitor::model::CellState::Absent,
        "{last:?}"
    );
}

/// A free TCP port on the loopback (bound, then released for the monitor).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn foxglove_clients_receive_decoded_samples() {
    use tungstenite::Message;
    use tungstenite::client::IntoClientRequest;

    let _one = one_cell();
    let sandbox = Sandbox::new("monitor-foxglove");
    let mut cell = start_cell(&sandbox, "cell");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let _mon = Guard::new(
        monitor(
            &sandbox,
            &["--json", "--interval", "1", "--foxglove", &addr],
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("delta-monitor starts"),
        "delta-monitor",
    );
    // Connect (the server may take a moment to listen).
    let start = Instant::now();
    let mut ws = loop {
        let mut request = format!("ws://{addr}/").into_client_request().unwrap();
        request
            .headers_mut()
            .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
        match tungstenite::connect(request) {
            Ok((ws, response)) => {
                assert_eq!(
                    response.headers()["sec-websocket-protocol"],
                    "foxglove.sdk.v1"
                );
                break ws;
            }
            Err(e) => {
                assert!(start.elapsed() < TIMEOUT, "cannot connect to {addr}: {e}");
                assert!(cell.alive(), "the cell ended early");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    };
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    // The advertisement: the logged channels with their JSON schemas, and the monitor's own.
    let mut channel_id = None;
    let mut topics = Vec::new();
    let mut ops = Vec::new();
    let mut monitor_id = None;
    while channel_id.is_none() {
        assert!(start.elapsed() < TIMEOUT, "no advertise message: {ops:?}");
        let message = ws
            .read()
            .unwrap_or_else(|e| panic!("reading the advertisement ({e}); received {ops:?}"));
        let Message::Text(text) = message else {
            ops.push(format!("{message:?}"));
            continue;
        };
        let v: Value = serde_json::from_str(&text).unwrap();
        ops.push(v["op"].to_string());
        if v["op"] != "advertise" {
            continue;
        }
        for ch in v["channels"].as_array().unwrap() {
            topics.push(ch["topic"].as_str().unwrap().to_string());
            if ch["topic"] == topic("monitor") {
                monitor_id = ch["id"].as_u64();
            }
            assert_eq!(ch["encoding"], "json", "{ch}");
            assert_eq!(ch["schemaEncoding"], "jsonschema", "{ch}");
            if ch["topic"] == topic(registry::CTRL_STATUS.leaf) {
                let schema: Value = serde_json::from_str(ch["schema"].as_str().unwrap()).unwrap();
                assert_eq!(schema["title"], "delta.ControllerStatus");
                channel_id = ch["id"].as_u64();
            }
        }
    }
    topics.sort();
    // The logger's channels (every data service but `log/status`) and the monitor's own.
    let mut want: Vec<String> = registry::SERVICES
        .iter()
        .filter(|s| !s.is_event() && s.leaf != registry::LOG_STATUS.leaf)
        .map(|s| topic(s.leaf))
        .chain([topic("monitor")])
        .collect();
    want.sort();
    assert_eq!(topics, want);
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{ "id": 7, "channelId": channel_id.unwrap() }],
    });
    ws.send(Message::Text(subscribe.to_string().into()))
        .unwrap();
    // Message data frames: opcode 1, subscription id (u32 LE), log time (u64 LE), JSON.
    let mut cycles = Vec::new();
    while cycles.len() < 50 {
        assert!(
            start.elapsed() < TIMEOUT,
            "{} samples received",
            cycles.len()
        );
        let Message::Binary(frame) = ws.read().expect("a server message") else {
            continue;
        };
        assert_eq!(frame[0], 1, "message data opcode");
        assert_eq!(u32::from_le_bytes(frame[1..5].try_into().unwrap()), 7);
        let log_time = u64::from_le_bytes(frame[5..13].try_into().unwrap());
        let v: Value = serde_json::from_slice(&frame[13..]).expect("a JSON payload");
        assert_eq!(v["law"], "AbfNtsmc", "{v}");
        assert!(v["mode"].is_string() && v["mode_code"].is_u64(), "{v}");
        assert!(v["error"].as_array().unwrap().len() == 3, "{v}");
        // The log time is wall time (the stamp moved by the monotonic offset): after 2020.
        assert!(log_time > 1_577_836_800_000_000_000, "log time {log_time}");
        cycles.push(v["header"]["cycle"].as_u64().unwrap());
    }
    // In order (a controller re-announces cycle 0 while it waits for the first state).
    assert!(
        cycles.windows(2).all(|w| w[0] <= w[1]) && cycles[0] < cycles[cycles.len() - 1],
        "cycles in order: {cycles:?}"
    );
    // The monitor's snapshot channel: the cell as the monitor sees it.
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{ "id": 8, "channelId": monitor_id.expect("a monitor channel") }],
    });
    ws.send(Message::Text(subscribe.to_string().into()))
        .unwrap();
    loop {
        assert!(start.elapsed() < TIMEOUT, "no monitor snapshot");
        let Message::Binary(frame) = ws.read().expect("a server message") else {
            continue;
        };
        if u32::from_le_bytes(frame[1..5].try_into().unwrap()) != 8 {
            continue;
        }
        let v: Value = serde_json::from_slice(&frame[13..]).expect("a JSON payload");
        if v["state"] == "running" {
            assert!(
                process_roles(&v).iter().any(|r| r == "controller.cell0"),
                "{v}"
            );
            break;
        }
    }
    let _ = ws.close(None);
    let status = cell.stop(Duration::from_secs(30));
    assert!(
        status.success(),
        "the cell with a Foxglove client: {status}"
    );
}

#[test]
fn bad_options_are_refused_by_name() {
    let sandbox = Sandbox::new("monitor-cli");
    for (args, wants) in [
        (
            vec!["--once", "--json", "--interval", "0"],
            vec!["--interval 0", "0.05", "3600"],
        ),
        (
            vec!["--once", "--json", "--wait", "100"],
            vec!["--wait 100", "0.1", "60"],
        ),
        (
            vec!["--once", "--json", "--history", "5"],
            vec!["--history 5", "10", "10000"],
        ),
        (
            vec!["--once", "--json", "--foxglove", "localhost"],
            vec!["--foxglove \"localhost\"", "IP:PORT"],
        ),
    ] {
        let out = monitor(&sandbox, &args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        for w in wants {
            assert!(err.contains(w), "{args:?}: {err}");
        }
    }
    // The terminal UI refuses a stdout that is not a terminal.
    let out = monitor(&sandbox, &[]).output().unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--json"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_monitor_attached_to_a_lockstep_cell_changes_no_torque() {
    let _one = one_cell();
    let sandbox = Sandbox::new("monitor-lockstep");
    let mut mon = Guard::new(
        monitor(&sandbox, &["--json", "--interval", "0.05"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("delta-monitor starts"),
        "delta-monitor",
    );
    let rx = lines_of(&mut mon);
    wait_for(&rx, "state absent before the cell", |v| {
        v["state"] == "absent"
    });
    // Lockstep runs far faster than its simulated time: 60 s take a few seconds here, long
    // enough for the monitor to attach mid-run.
    let out = sandbox.deltactl_run(&[
        "--clock",
        "lockstep",
        "--controller",
        "abf-ntsmc",
        "--profile",
        "table1",
        "--scenario",
        "paper",
        "--duration",
        "60",
        "--no-log",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    // Snapshots printed while the cell ran, read by now.
    let attached = rx.try_iter().any(|v| {
        v["controller"]["cycle"].as_u64().is_some_and(|k| k > 0)
            && v["attached"].as_array().is_some_and(|a| a.len() >= 5)
    });
    assert!(attached, "the monitor never attached to the running cell");
    let trace = delta_integration_tests::read_torque_trace(&sandbox.out.join("torque.csv"));
    let (reference, _) = delta_integration_tests::offline(
        delta_control::ControllerKind::AbfNtsmc,
        "table1",
        "paper",
        60.0,
    );
    assert_eq!(report["cycles"], 120_000);
    assert_eq!(trace.len(), reference.len(), "cycles");
    for (k, ((cycle, tau), want)) in trace.iter().zip(&reference).enumerate() {
        assert_eq!(*cycle, k as u64, "cycle order");
        assert_eq!(
            tau, want,
            "torque differs at cycle {k} with a monitor attached"
        );
    }
}
