//! Soak: 200 observers attach to a realtime cell, each SIGKILLed at a random moment (0–30 ms after
//! it was started, seeded) of its creation, and leave dead nodes and whatever they had half made
//! behind. The cell runs its 20 s to the end without a watchdog trip, and no connection update of
//! the controller or the I/O process took longer than the bound of [`longest_update_bound_us`].
//! An observer alone attaches about 10 ms after its start here, so the kills cover its whole
//! creation; where each lands depends on scheduling, so the test prints how many had attached
//! instead of asserting it. `half_created_segments.rs` makes the leftovers deterministically.

use delta_integration_tests::{Sandbox, bin_dir, read_json};
use delta_protocol::registry::{CTRL_STATUS, CTRL_TORQUE, IO_STATE, IO_STATUS};
use delta_protocol::{ControllerMode, services};
use iceoryx2::prelude::SignalHandlingMode;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const OBSERVERS: u32 = 200;
const RUN_S: u32 = 20;
/// Latest kill after an observer's start.
const KILL_WITHIN_MS: u64 = 30;
const SEED: u64 = 0x0b5e_4e45_2026_1217;
/// Environment variable that makes [`observer_process`] an observer of a cell.
const OBSERVER_ENV: &str = "DELTA_OBSERVER_OF";

/// A deterministic xorshift64* stream: the same kill moments on every run.
struct Seeded(u64);

impl Seeded {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) % n
    }
}

/// What `deltactl status --watch` opens: a node and a subscriber on each service a person watches.
#[test]
#[ignore = "child process of observers_killed_while_attaching_never_stall_the_cell"]
fn observer_process() {
    let Ok(spec) = std::env::var(OBSERVER_ENV) else {
        return;
    };
    let (root, prefix) = spec.split_once('|').unwrap();
    let ipc = delta_protocol::ipc_config(Path::new(root), prefix).unwrap();
    let cell = delta_protocol::CellName::new("cell0").unwrap();
    let name = format!("observer{}.cell0", std::process::id());
    let node = delta_service::node::create_node(&name, &ipc, SignalHandlingMode::Disabled).unwrap();
    let _state = IO_STATE
        .open(&node, &cell)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let _torque = CTRL_TORQUE
        .open(&node, &cell)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let _ctrl = CTRL_STATUS
        .open(&node, &cell)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let _io = IO_STATUS
        .open(&node, &cell)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    println!("attached");
    std::thread::sleep(Duration::from_secs(5));
}

/// The cycle processes' `[ipc].cycle_creation_timeout_ms` in the sandbox's configuration.
fn cycle_timeout_ms(sandbox: &Sandbox) -> u64 {
    let config = delta_config::CellConfig::load(sandbox.config()).unwrap();
    u64::from(config.runtime.ipc.cycle_creation_timeout_ms)
}

/// How long one `connect_new_subscribers` may take. A publisher gives up on each half-created
/// connection after the timeout (iceoryx2 retries every 1 ms, so it returns just after it), and one
/// update can meet the connections of several killed observers that were not cleaned up yet (at
/// most one per subscriber slot). The margin is for this shared VM's stalls, which reach ~190 ms
/// (cyclictest's maximum here); with iceoryx2's own 500 ms timeout, or with the unpatched crate
/// (which waits for ever on an empty segment), one hit still exceeds the bound.
fn longest_update_bound_us(timeout_ms: u64) -> f64 {
    const STALL_MARGIN_MS: u64 = 250;
    ((timeout_ms + 1) * services::MAX_SUBSCRIBERS as u64 + STALL_MARGIN_MS) as f64 * 1000.0
}

#[test]
fn observers_killed_while_attaching_never_stall_the_cell() {
    let sandbox = Sandbox::new("observer-kills");
    let timeout_ms = cycle_timeout_ms(&sandbox);
    let run = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(sandbox.config())
        .arg("run")
        .args(["--clock", "realtime", "--duration", &RUN_S.to_string()])
        .arg("--json")
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(&sandbox.out)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deltactl = run.id();
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = done_tx.send(run.wait_with_output());
    });

    // Let the cell come up (the probe detaches before the observers start), then spread the
    // observers over the rest of the run.
    {
        let mut status = sandbox.controller_status();
        status.wait_for("tracking", Duration::from_secs(20), |s| {
            s.mode == ControllerMode::Tracking as u8
        });
    }
    let spacing = Duration::from_millis(u64::from(RUN_S - 4) * 1000 / u64::from(OBSERVERS));
    let mut rng = Seeded(SEED);
    let spec = format!("{}|{}", sandbox.root.display(), sandbox.prefix);
    let (mut failed_before_kill, mut attached_before_kill) = (0, 0);
    for _ in 0..OBSERVERS {
        let started = Instant::now();
        let kill_after = Duration::from_millis(rng.below(KILL_WITHIN_MS + 1));
        let mut observer = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "observer_process", "--ignored", "--nocapture"])
            .env(OBSERVER_ENV, &spec)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(kill_after);
        // An observer that ended by itself could not attach (all subscriber slots taken by
        // killed ones not cleaned up yet, say): reported, not asserted.
        if observer.try_wait().unwrap().is_some() {
            failed_before_kill += 1;
        }
        let _ = observer.kill();
        let said = observer.wait_with_output().unwrap().stdout;
        if String::from_utf8_lossy(&said).contains("attached") {
            attached_before_kill += 1;
        }
        std::thread::sleep(spacing.saturating_sub(started.elapsed()));
    }

    let output = match done_rx.recv_timeout(Duration::from_secs(u64::from(RUN_S) + 20)) {
        Ok(output) => output.unwrap(),
        Err(_) => {
            // SAFETY: plain kill(2) of the deltactl this test started; it ends its cell.
            unsafe { libc::kill(deltactl as i32, libc::SIGTERM) };
            panic!("the cell did not end within {RUN_S} s + 20 s: a process hangs");
        }
    };
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "deltactl run: {stderr}");
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(report["watchdog_tripped"], false, "{report}");
    let bound_us = longest_update_bound_us(timeout_ms);
    for process in ["delta-controller", "delta-sim-io"] {
        let summary = read_json(&sandbox.out.join(format!("{process}.json")));
        let longest_us = summary["longest_connection_update_us"]
            .as_f64()
            .unwrap_or_else(|| panic!("{process}: no longest_connection_update_us: {summary}"));
        eprintln!(
            "{process}: longest connection update {longest_us:.0} µs, {} failed connections",
            summary["connection_failures"]
        );
        assert!(
            longest_us < bound_us,
            "{process}: a connection update took {longest_us} µs (bound {bound_us} µs with \
             cycle_creation_timeout_ms = {timeout_ms})"
        );
    }
    eprintln!(
        "of {OBSERVERS} observers, {attached_before_kill} had attached and \
         {failed_before_kill} had failed before their kill"
    );
}
