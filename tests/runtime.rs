//! The multi-process runtime on real processes over real iceoryx2 shared memory: determinism of
//! the lockstep clock against the offline simulation, allocation-free cycles, the single torque
//! publisher, a realtime run that completes and reports its misses, and the one-line error of a
//! process that cannot start.

use delta_control::ControllerKind;
use delta_integration_tests::{Sandbox, bin_dir, offline, one_cell, read_json, read_torque_trace};
use std::process::{Command, Stdio};
use std::time::Duration;

fn assert_clean(sandbox: &Sandbox) {
    let left = sandbox.shm_leftovers();
    // iceoryx2 keeps one 16-byte management file per prefix; segments of the services must be gone.
    assert!(
        left.iter().all(|n| n.ends_with(".global_mgmt")),
        "segments left in /dev/shm: {left:?}"
    );
}

#[test]
fn lockstep_reproduces_the_offline_simulation_bit_for_bit() {
    let _cell = one_cell();
    for (law, cli) in [
        (ControllerKind::Pid, "pid"),
        (ControllerKind::Fopid, "fopid"),
        (ControllerKind::Instsmc, "instsmc"),
        (ControllerKind::AbfNtsmc, "abf-ntsmc"),
    ] {
        let sandbox = Sandbox::new("determinism");
        let out = sandbox.deltactl_run(&[
            "--clock",
            "lockstep",
            "--controller",
            cli,
            "--profile",
            "table1",
            "--scenario",
            "paper",
            "--duration",
            "1",
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{cli}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: serde_json::Value =
            serde_json::from_slice(&out.stdout).expect("one JSON object");
        let trace = read_torque_trace(&sandbox.out.join("torque.csv"));
        let (reference, metrics) = offline(law, "table1", "paper", 1.0);
        assert_eq!(trace.len(), reference.len(), "{cli}: cycles");
        for (k, ((cycle, tau), want)) in trace.iter().zip(&reference).enumerate() {
            assert_eq!(*cycle, k as u64, "{cli}: cycle order");
            assert_eq!(tau, want, "{cli}: torque differs at cycle {k}");
        }
        for j in 0..3 {
            assert_eq!(
                report["rms_error_rad"][j].as_f64().unwrap(),
                metrics.rms_error_rad[j],
                "{cli}: RMS error"
            );
            assert_eq!(
                report["rms_torque_nm"][j].as_f64().unwrap(),
                metrics.rms_torque_nm[j],
                "{cli}: RMS torque"
            );
        }
        assert_eq!(report["cycles"], 2000);
        assert_clean(&sandbox);
    }
}

#[test]
fn cycles_allocate_nothing_in_steady_state() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("alloc");
    // 6 s at 2 kHz: 11 000 cycles after the 1 000-cycle warm-up.
    let out = sandbox.deltactl_run(&["--clock", "lockstep", "--duration", "6", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in ["delta-controller", "delta-sim-io"] {
        let s = read_json(&sandbox.out.join(format!("{name}.json")));
        assert!(
            s["counted_cycles"].as_u64().unwrap() >= 10_000,
            "{name}: {s}"
        );
        assert_eq!(
            s["steady_state_allocations"], 0,
            "{name} allocated in its cycle: {s}"
        );
    }
    // The steady-state histograms cover exactly the counted cycles, and read back (the bench
    // pools them over short runs).
    let histogram = |s: &serde_json::Value, key: &str| {
        let record: delta_rt_support::HistogramRecord =
            serde_json::from_value(s["steady_state_histograms"][key].clone())
                .unwrap_or_else(|e| panic!("steady_state_histograms.{key}: {e}: {s}"));
        delta_rt_support::Histogram::from_record(&record).expect("a valid histogram")
    };
    let c = read_json(&sandbox.out.join("delta-controller.json"));
    for key in ["wake_latency", "compute", "state_to_torque"] {
        assert_eq!(
            histogram(&c, key).count(),
            c["counted_cycles"].as_u64().unwrap(),
            "controller {key}"
        );
    }
    let io = read_json(&sandbox.out.join("delta-sim-io.json"));
    // In lockstep the clock thread never sleeps on a timer: nothing to record, but the span is.
    assert_eq!(histogram(&io, "wake_latency").count(), 0);
    let span = &io["steady_state_histograms"];
    assert!(
        span["from_ns"].as_u64().unwrap() > 0
            && span["until_ns"].as_u64().unwrap() > span["from_ns"].as_u64().unwrap(),
        "{span}"
    );
    assert_clean(&sandbox);
}

#[test]
fn a_second_controller_is_refused() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("second");
    let spawn = || {
        Command::new(bin_dir().join("delta-controller"))
            .arg("--config")
            .arg(sandbox.config())
            .args(sandbox.ipc_args())
            .arg("--clock")
            .arg("lockstep")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("controller starts")
    };
    let mut first = spawn();
    // The first one announces itself on ctrl/status only after it opened its torque publisher.
    std::fs::create_dir_all(&sandbox.root).unwrap();
    {
        let mut status = sandbox.controller_status();
        status.wait_for(
            "the first controller's announcement",
            Duration::from_secs(20),
            |_| true,
        );
    }
    let second = spawn().wait_with_output().expect("second controller ends");
    // SAFETY-free cleanup of the first: SIGTERM lets it remove its resources.
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(first.id().to_string())
        .status();
    let first_status = first.wait().expect("first controller ends");
    assert!(
        !second.status.success(),
        "a second controller must not start"
    );
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("exactly one publisher") && err.contains("another controller"),
        "the refusal must say why: {err}"
    );
    assert!(
        first_status.success(),
        "the first controller stops cleanly on SIGTERM"
    );
    assert_clean(&sandbox);
}

#[test]
fn a_realtime_run_completes_and_reports_its_misses() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("realtime");
    let out = sandbox.deltactl_run(&["--clock", "realtime", "--duration", "1", "--json"]);
    // 0, or 2 when a stall of this VM made a fault (then the report must name it, below).
    assert!(
        matches!(out.status.code(), Some(0 | 2)),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let faulted = !r["faults"].as_array().unwrap().is_empty() || r["watchdog_tripped"] == true;
    assert_eq!(
        out.status.code() == Some(2),
        faulted,
        "exit code 2 if and only if a fault: {r}"
    );
    for key in [
        "cycles",
        "rms_error_rad",
        "max_error_rad",
        "rms_torque_nm",
        "deadline_misses",
        "wake_latency_us",
        "compute_us",
        "publish_us",
    ] {
        assert!(r.get(key).is_some(), "missing {key}: {r}");
    }
    for key in ["p50", "p99", "max"] {
        let of = |figure: &str| {
            r[figure][key]
                .as_f64()
                .unwrap_or_else(|| panic!("{figure}.{key}: {r}"))
        };
        of("wake_latency_us");
        // The send is part of each cycle's compute: so is every quantile of it.
        assert!(of("publish_us") <= of("compute_us"), "{key}: {r}");
    }
    // The clock ran its 2000 cycles whatever the machine did; misses are counted, not asserted.
    assert_eq!(r["cycles"], 2000);
    assert!(r["deadline_misses"].as_u64().is_some());
    // Tracking works with the one-cycle transport delay of a real bus, unless a stall of this VM
    // starved the controller long enough to trip the I/O watchdog; then that must be reported.
    if r["watchdog_tripped"] == true {
        assert!(r["faults"].to_string().contains("TorqueTimeout"), "{r}");
    } else {
        assert!(r["rms_error_rad"][0].as_f64().unwrap() < 1e-2, "{r}");
    }
    assert_clean(&sandbox);
}

#[test]
fn a_failed_process_makes_run_fail() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("fail");
    let out = sandbox.deltactl_run(&["--profile", "nonexistent", "--duration", "1"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--profile") && err.contains("nonexistent"),
        "{err}"
    );
}

#[test]
fn after_kill_9_of_every_process_a_new_run_starts_cleanly() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("kill9");
    let mut run = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(sandbox.config())
        .args(["run", "--no-log", "--clock", "realtime", "--duration", "30"])
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(sandbox.out.join("first"))
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the three processes are up, then kill every one of them, supervisor included.
    let status = || {
        let out = Command::new(bin_dir().join("deltactl"))
            .arg("--config")
            .arg(sandbox.config())
            .args(["status", "--json"])
            .args(sandbox.ipc_args())
            .output()
            .unwrap();
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap_or_default()
    };
    let start = std::time::Instant::now();
    let pids: Vec<i64> = loop {
        let s = status();
        let alive: Vec<i64> = s["processes"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter(|p| p["state"] == "alive")
                    .filter_map(|p| p["pid"].as_i64())
                    .collect()
            })
            .unwrap_or_default();
        if alive.len() == 3 && s["controller"]["mode"] == "Tracking" {
            // The machine check of the controller's start is on the bus, not only in its log.
            let machine = s["controller"]["machine"]
                .as_str()
                .unwrap_or_default()
                .to_string();
            assert!(
                ["fit", "degraded", "unfit"].contains(&machine.as_str()),
                "{s}"
            );
            break alive;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "cell did not come up: {s}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let _ = Command::new("kill")
        .arg("-KILL")
        .arg(run.id().to_string())
        .status();
    let _ = run.wait();
    for pid in &pids {
        let _ = Command::new("kill")
            .arg("-KILL")
            .arg(pid.to_string())
            .status();
    }
    // The dead nodes are visible as dead until the next process cleans them up.
    let killed_at = std::time::Instant::now();
    loop {
        let s = status();
        if s["processes"]
            .as_array()
            .is_some_and(|a| a.iter().all(|p| p["state"] != "alive"))
        {
            break;
        }
        assert!(
            killed_at.elapsed() < Duration::from_secs(20),
            "still alive 20 s after kill -9: {s}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = sandbox.deltactl_run(&[
        "--no-log",
        "--clock",
        "lockstep",
        "--duration",
        "1",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "a new run after kill -9: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["cycles"], 2000);
    let s = status();
    assert!(
        s["processes"].as_array().is_some_and(|a| a.is_empty()),
        "dead nodes were cleaned up: {s}"
    );
}

#[test]
fn a_torque_limit_breach_is_a_controlled_stop_with_the_reason_published() {
    let _cell = one_cell();
    // A torque limit below the gravity load (≈ 18 N·m) keeps the command saturated: after
    // [controller].max_saturated_cycles the controller stops, and the I/O watchdog brakes.
    let sandbox = Sandbox::new("torque-limit");
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    let weak = text.replacen("torque_limit_nm = 100.0", "torque_limit_nm = 10.0", 1);
    assert_ne!(
        weak, text,
        "the shipped config sets torque_limit_nm = 100.0"
    );
    let config = sandbox.out.join("weak.toml");
    std::fs::write(&config, weak).unwrap();
    let out = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(&config)
        .args([
            "run",
            "--no-log",
            "--clock",
            "realtime",
            "--duration",
            "1",
            "--json",
        ])
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(sandbox.out.join("run"))
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "a run stopped by a fault exits 2: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let faults = r["faults"].to_string();
    assert!(
        faults.contains("TorqueLimit"),
        "the stop names its reason: {r}"
    );
    assert_eq!(
        r["watchdog_tripped"], true,
        "no torque after the stop: the drives brake: {r}"
    );
    let c = read_json(&sandbox.out.join("run/delta-controller.json"));
    assert!(c["fault"].as_str().unwrap().contains("TorqueLimit"), "{c}");
}

/// Every process refuses a configuration file that is not there with one line on stderr: its
/// name, the path, and the operating system's reason once.
#[test]
fn a_missing_configuration_file_is_one_line_naming_the_path_and_the_reason_once() {
    let _cell = one_cell();
    let missing = std::env::temp_dir().join(format!("delta-rt-none-{}.toml", std::process::id()));
    let processes: [(&str, &[&str]); 8] = [
        ("delta-controller", &[]),
        ("delta-planner", &[]),
        ("delta-sim-io", &[]),
        ("delta-ethercat-io", &[]),
        ("delta-logger", &[]),
        ("delta-monitor", &["--once"]),
        ("delta-bridge", &[]),
        ("deltactl", &["status"]),
    ];
    for (process, args) in processes {
        let out = Command::new(bin_dir().join(process))
            .arg("--config")
            .arg(&missing)
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("{process}: {e}"));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{process}: {stderr}");
        let line = stderr
            .lines()
            .find(|l| l.starts_with(&format!("{process}: ")))
            .unwrap_or_else(|| panic!("{process}: no error line in {stderr}"));
        assert!(line.contains(&missing.display().to_string()), "{line}");
        assert_eq!(
            line.matches("No such file or directory").count(),
            1,
            "{line}"
        );
    }
}
