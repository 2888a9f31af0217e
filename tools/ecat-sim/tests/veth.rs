//! End to end over a real Ethernet link, as root: a veth pair between two network namespaces,
//! `delta-ecat-sim` on one end, `deltactl run --io ethercat` (controller, planner,
//! `delta-ethercat-io` with ethercrab's raw-socket TX/RX) on the other, ABF-NTSMC tracking the
//! door path. The median over the cycles of its tracking error's norm (the logged `ctrl/status`)
//! must be within a factor `WHOLE_RUN_SPREAD` of the same configuration on `delta-sim-io` in
//! realtime over the whole run, and `REALTIME_SPREAD` after the start (`SETTLE_S`), where the two
//! I/O processes' first cycles differ (both keep the brakes in until the first fresh torque, but a
//! drive takes a few cycles to reach operation). The segment is mixed: joints 0 and 1 on drives of
//! the flexible PDO profile (mapped by the MainDevice), joint 2 on one of the fixed profile
//! (another layout, velocity in 0.1 rpm, read back only); a last run has a drive on the bus that is
//! not the profile the configuration names, which delta-ethercat-io refuses, naming it.
//!
//! Skips (with the reason printed) when not root, without `ip`, when network namespaces cannot
//! be made, in a debug build, or when the workspace's binaries are not built (`cargo test
//! --workspace --release` builds them). The namespaces and the emulator are removed even when
//! the test fails.

mod netns;

use netns::{Guard, Netns};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BINARIES: [&str; 7] = [
    "deltactl",
    "delta-controller",
    "delta-planner",
    "delta-logger",
    "delta-sim-io",
    "delta-ethercat-io",
    "delta-ecat-sim",
];

/// Run time of each cell [s].
const DURATION_S: f64 = 6.0;
/// How far apart the RMS errors of two realtime runs of the same cell may be on a shared VM.
const REALTIME_SPREAD: f64 = 2.0;
/// The same over the whole run, start included.
const WHOLE_RUN_SPREAD: f64 = 5.0;
/// Start transient left out of the comparison [s].
const SETTLE_S: f64 = 0.25;
/// The drives' sync-manager watchdog in these runs [ms]: longer than this VM's stalls, and than
/// the sync error fault of a lost MainDevice under [`LOSS_SYNC_ERROR_LIMIT`].
const SM_WATCHDOG_MS: u64 = 1000;
/// `[ethercat].sync_error_limit` in the tracking runs, raised from the drives' 4 to the most
/// 0x10F1:02 holds, because this VM has no real-time kernel: with a cargo build beside it the I/O
/// process misses 15-25 % of its 2 kHz cycles (measured with the emulator's counters), and past a
/// quarter the counter (+3 a miss, -1 a good frame) climbs for as long as that lasts. These runs
/// prove tracking over DC EtherCAT; the counting is proved on the lockstep clock (tests/dc.rs) and
/// by the deliberate stall and the lost MainDevice below.
const TRACKING_SYNC_ERROR_LIMIT: u32 = 65_535;
/// The limit of the run that loses its MainDevice: it rides out a stall of up to 1000 SYNC0
/// cycles (500 ms at 2 kHz) and a miss rate under 37 % for the 2 s before the loss, and faults the
/// drives (0x8700) within 1001 cycles of it: before the sync-manager watchdog, which takes them
/// out of OP.
const LOSS_SYNC_ERROR_LIMIT: u32 = 3000;
/// SYNC0 cycles a drive goes without outputs, from a counter at 0, before it faults.
const LOSS_SYNC_ERRORS_TO_FAULT: u64 = (LOSS_SYNC_ERROR_LIMIT as u64 + 1).div_ceil(3);
/// How long after the clock starts a run's fault, stall or stop is made [s]: the drives are
/// enabled by then, however long the bring-up took.
const INTO_THE_RUN_S: u64 = 2;
/// The deliberate stall of the I/O process in the tracking run [ms] (SIGSTOP, then SIGCONT).
const STALL_MS: u64 = 10;
/// The bus cycle of the shipped configuration [ms].
const CYCLE_MS: f64 = 0.5;

fn skip(reason: &str) {
    println!("SKIPPED veth end-to-end test: {reason}");
    eprintln!("SKIPPED veth end-to-end test: {reason}");
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `target/<profile>`: the test executable sits in its `deps`.
fn bin_dir() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?.parent()?.to_path_buf();
    BINARIES
        .iter()
        .all(|b| dir.join(b).is_file())
        .then_some(dir)
}

/// A private iceoryx2 world and output directory; removed on drop.
struct Sandbox {
    prefix: String,
    root: PathBuf,
    out: PathBuf,
}

impl Sandbox {
    fn new(tag: &str) -> Sandbox {
        let id = std::process::id();
        let s = Sandbox {
            prefix: format!("de{id}{tag}_"),
            root: PathBuf::from(format!("/tmp/de-{id}-{tag}/")),
            out: std::env::temp_dir().join(format!("delta-ecat-e2e-{id}-{tag}")),
        };
        std::fs::create_dir_all(&s.out).unwrap();
        s
    }
}

impl Drop for Sandbox {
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

/// The drive of joint 2 is of this PDO profile in every run (joints 0 and 1: the shipped one).
const JOINT_2_PROFILE: &str = "delta-fixed";

/// The shipped configuration with stall-tolerant timeouts (this VM stalls up to ~100 ms), the
/// segment on `interface`, the drives' sync error counter limit `sync_error_limit`, and joint 2
/// on a drive of [`JOINT_2_PROFILE`].
fn config_text(interface: &str, sync_error_limit: u32) -> String {
    let text = std::fs::read_to_string(workspace_root().join("config/delta-rt.toml")).unwrap();
    let mut t = text;
    let shipped_profile = "profile = \"delta-flexible\" ";
    assert_eq!(t.matches(shipped_profile).count(), 3, "{shipped_profile}");
    let last = t.rfind(shipped_profile).unwrap();
    t.replace_range(
        last..last + shipped_profile.len(),
        &format!("profile = \"{JOINT_2_PROFILE}\" "),
    );
    for key in ["stale_state_timeout_s", "watchdog_s"] {
        let shipped = format!("{key} = 0.05 ");
        assert_eq!(t.matches(&shipped).count(), 1, "{shipped}");
        t = t.replacen(&shipped, &format!("{key} = 0.5 "), 1);
    }
    let shipped_wd = "sm_watchdog_ms = 100.0 ";
    assert_eq!(t.matches(shipped_wd).count(), 1, "{shipped_wd}");
    t = t.replacen(
        shipped_wd,
        &format!("sm_watchdog_ms = {SM_WATCHDOG_MS} "),
        1,
    );
    let shipped_limit = "sync_error_limit = 4 ";
    assert_eq!(t.matches(shipped_limit).count(), 1, "{shipped_limit}");
    t = t.replacen(
        shipped_limit,
        &format!("sync_error_limit = {sync_error_limit} "),
        1,
    );
    let shipped_if = "interface = \"eth1\" ";
    assert_eq!(t.matches(shipped_if).count(), 1);
    t.replacen(shipped_if, &format!("interface = \"{interface}\" "), 1)
}

/// `deltactl run --json` in namespace `ns` (none: this one); the report. `faulted`: the run is
/// expected to end with a fault (deltactl's exit code 2, the report still printed).
fn deltactl_run(
    bins: &Path,
    ns: Option<&str>,
    config: &Path,
    sandbox: &Sandbox,
    extra: &[&str],
    faulted: bool,
) -> Result<serde_json::Value, String> {
    let deltactl = bins.join("deltactl");
    let mut cmd = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(&deltactl);
            c
        }
        None => Command::new(&deltactl),
    };
    cmd.arg("--config")
        .arg(config)
        .args([
            "run",
            "--controller",
            "abf-ntsmc",
            "--trajectory",
            "door",
            "--scenario",
            "paper",
            "--json",
            "--duration",
            &DURATION_S.to_string(),
        ])
        .args(extra)
        .arg("--ipc-root")
        .arg(&sandbox.root)
        .arg("--ipc-prefix")
        .arg(&sandbox.prefix)
        .arg("--out")
        .arg(&sandbox.out)
        .env("DELTA_RT_BIN_DIR", bins);
    let out = cmd.output().map_err(|e| format!("deltactl: {e}"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let expected = if faulted { Some(2) } else { Some(0) };
    if out.status.code() != expected {
        let logs: String = [
            "delta-ethercat-io.log",
            "delta-controller.log",
            "delta-sim-io.log",
        ]
        .iter()
        .filter_map(|f| std::fs::read_to_string(sandbox.out.join(f)).ok())
        .collect::<Vec<_>>()
        .join("\n---\n");
        return Err(format!(
            "deltactl run failed ({}):\n{stdout}\n{}\n{logs}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let line = stdout.lines().last().unwrap_or("");
    serde_json::from_str(line).map_err(|e| format!("report {line:?}: {e}"))
}

fn rms(report: &serde_json::Value) -> [f64; 3] {
    let a = report["rms_error_rad"].as_array().expect("rms_error_rad");
    [0, 1, 2].map(|j| a[j].as_f64().expect("finite rms"))
}

/// RMS of the tracking error `ctrl/status.error` from the run's MCAP log, over the cycles from
/// `from_cycle` on (exported with `deltactl export`).
/// The tracking error the controller published (`ctrl/status`), from `from_cycle` on: the RMS of
/// each joint (for information) and the median over the cycles of the error's norm.
fn logged_error(
    bins: &Path,
    report: &serde_json::Value,
    from_cycle: u64,
    dir: &Path,
) -> ([f64; 3], f64) {
    let files = report["log_files"].as_array().expect("log_files");
    assert_eq!(files.len(), 1, "one MCAP file: {report}");
    let mcap = files[0].as_str().unwrap();
    let out = Command::new(bins.join("deltactl"))
        .args(["export", mcap, "--csv"])
        .arg(dir)
        .output()
        .expect("deltactl export");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.contains("ctrl") && n.contains("status")
        })
        .expect("ctrl/status CSV");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {head:?}"))
    };
    let (cycle, err) = (
        col("header.cycle"),
        [col("error[0]"), col("error[1]"), col("error[2]")],
    );
    let mut sum = [0.0; 3];
    let mut norms = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[cycle].parse::<u64>().unwrap() < from_cycle {
            continue;
        }
        let e: [f64; 3] = err.map(|c| f[c].parse().unwrap());
        for j in 0..3 {
            sum[j] += e[j] * e[j];
        }
        norms.push(e.iter().map(|x| x * x).sum::<f64>().sqrt());
    }
    let n = norms.len();
    assert!(n > 1000, "{n} logged cycles after the start");
    norms.sort_by(f64::total_cmp);
    (sum.map(|s| (s / n as f64).sqrt()), norms[n / 2])
}

/// Starts `delta-ecat-sim` in the namespace's far end and waits until it serves.
fn start_emulator(bins: &Path, netns: &Netns, config: &Path, log_path: &Path) -> Guard {
    start_emulator_with(bins, netns, config, log_path, &[])
}

/// Starts `delta-ecat-sim` with `early_knobs` written to its stdin at once (before it serves),
/// and waits until it serves.
fn start_emulator_with(
    bins: &Path,
    netns: &Netns,
    config: &Path,
    log_path: &Path,
    early_knobs: &[&str],
) -> Guard {
    start_emulator_with_args(bins, netns, config, log_path, early_knobs, &[])
}

/// [`start_emulator_with`] with `args` added to the emulator's command line.
fn start_emulator_with_args(
    bins: &Path,
    netns: &Netns,
    config: &Path,
    log_path: &Path,
    early_knobs: &[&str],
    args: &[&str],
) -> Guard {
    let log = std::fs::File::create(log_path).unwrap();
    let child = Command::new("ip")
        .args(["netns", "exec", &netns.sim])
        .arg(bins.join("delta-ecat-sim"))
        .args([
            "--interface",
            &netns.sim_if,
            "--trajectory",
            "door",
            "--scenario",
            "paper",
        ])
        .arg("--config")
        .arg(config)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .expect("delta-ecat-sim starts");
    let mut sim = Guard(child);
    if let Some(stdin) = sim.0.stdin.as_mut() {
        for line in early_knobs {
            writeln!(stdin, "{line}").expect("early knob written");
        }
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    while !std::fs::read_to_string(log_path)
        .unwrap_or_default()
        .contains("serving the emulated segment")
    {
        if let Ok(Some(s)) = sim.0.try_wait() {
            panic!(
                "delta-ecat-sim ended ({s}): {}",
                std::fs::read_to_string(log_path).unwrap_or_default()
            );
        }
        assert!(Instant::now() < deadline, "delta-ecat-sim did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    sim
}

#[test]
fn abf_ntsmc_tracks_the_door_path_over_a_veth_segment_like_on_sim_io() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return skip("not root (needs network namespaces and raw sockets)");
    }
    if Command::new("ip").arg("-V").output().is_err() {
        return skip("no `ip` (Debian package iproute2)");
    }
    if cfg!(debug_assertions) {
        return skip("debug build: realtime tracking is only comparable with --release");
    }
    let Some(bins) = bin_dir() else {
        return skip(
            "the workspace's binaries are not built next to this test (cargo test --workspace --release)",
        );
    };
    let netns = match Netns::create("decat", "ve") {
        Ok(n) => n,
        Err(e) => return skip(&format!("cannot make network namespaces: {e}")),
    };
    let sandbox = Sandbox::new("e");
    let config = sandbox.out.join("cell.toml");
    std::fs::write(
        &config,
        config_text(&netns.main_if, TRACKING_SYNC_ERROR_LIMIT),
    )
    .unwrap();
    let loss_config = sandbox.out.join("cell-loss.toml");
    std::fs::write(
        &loss_config,
        config_text(&netns.main_if, LOSS_SYNC_ERROR_LIMIT),
    )
    .unwrap();

    // The emulator on the far end, its knobs on stdin (kept open, unused here).
    let sim_log = sandbox.out.join("delta-ecat-sim.log");
    let mut sim = start_emulator(&bins, &netns, &config, &sim_log);
    // The frames on the wire, for tshark's EtherCAT dissector afterwards.
    let pcap = sandbox.out.join("segment.pcapng");
    let capture = start_capture(&netns, &pcap);

    // A deliberate stall of the MainDevice into the run: the drives count the SYNC0 events it
    // misses and, under the raised limit, ride it out.
    let stall_prefix = sandbox.prefix.clone();
    let stall_out = sandbox.out.clone();
    let staller = std::thread::spawn(move || {
        let io_pid = wait_for_process("delta-ethercat-io", &stall_prefix);
        wait_for_clock_start(&stall_out);
        std::thread::sleep(Duration::from_secs(INTO_THE_RUN_S));
        // SAFETY: `io_pid` is the I/O process this test's deltactl started (found by the
        // sandbox's unique IPC prefix on its command line).
        assert_eq!(unsafe { libc::kill(io_pid, libc::SIGSTOP) }, 0);
        std::thread::sleep(Duration::from_millis(STALL_MS));
        // SAFETY: as above.
        assert_eq!(unsafe { libc::kill(io_pid, libc::SIGCONT) }, 0);
    });
    let ecat = deltactl_run(
        &bins,
        Some(&netns.main),
        &config,
        &sandbox,
        &["--io", "ethercat"],
        false,
    )
    .unwrap_or_else(|e| {
        panic!(
            "{e}\nemulator log:\n{}",
            std::fs::read_to_string(&sim_log).unwrap_or_default()
        )
    });
    staller.join().expect("the stall was made");
    if let Some(stdin) = sim.0.stdin.as_mut() {
        let _ = writeln!(stdin, "status");
    }
    // Distributed clocks: every drive has SYNC0 at the bus cycle; frames came in its window
    // (how many depends on this VM's stalls, so only that there were).
    let status = wait_for_line(&sim_log, "sync0=");
    println!("emulator after the run: {status}");
    // Both profiles ran: the flexible drives with the mapping delta-ethercat-io wrote (15 input
    // bytes, and 4 more on drive 0, which reads the belt encoder), the fixed one with its own
    // (12).
    assert!(
        status.contains(
            "profiles=[\"delta-flexible/19\", \"delta-flexible/15\", \"delta-fixed/12\"]"
        ),
        "{status}"
    );
    // The stall was counted: at least the SYNC0 events of STALL_MS (less one at either end) went
    // by without outputs, 3 each on the counter; the limit is the one delta-ethercat-io wrote.
    // Every other miss comes from this VM's own stalls, so the counts have a floor, not a value.
    let stalled_cycles = (STALL_MS as f64 / CYCLE_MS) as u64 - 2;
    for (i, (missed, (peak, limit))) in field(&status, "sync0")
        .iter()
        .map(|d| d[3])
        .zip(field(&status, "sync_errors").iter().map(|d| (d[1], d[2])))
        .enumerate()
    {
        assert_eq!(
            limit,
            u64::from(TRACKING_SYNC_ERROR_LIMIT),
            "drive {i}'s 0x10F1:02: {status}"
        );
        assert!(
            missed >= stalled_cycles,
            "drive {i} missed {missed} SYNC0: {status}"
        );
        assert!(
            peak >= 3 * stalled_cycles,
            "drive {i}'s counter peaked at {peak}: {status}"
        );
    }
    let sync0 = status
        .split("sync0=[")
        .nth(1)
        .and_then(|r| r.split(']').next())
        .unwrap_or_default()
        .to_string();
    let drives: Vec<Vec<u64>> = sync0
        .split(", ")
        .map(|d| {
            d.trim_matches('"')
                .split('/')
                .map(|n| n.parse().unwrap_or(0))
                .collect()
        })
        .collect();
    assert_eq!(drives.len(), 3, "{status}");
    for (i, d) in drives.iter().enumerate() {
        assert_eq!(d.len(), 4, "drive {i}: {status}");
        assert_eq!(
            d[0], 500_000,
            "drive {i}: SYNC0 at the 2 kHz cycle: {status}"
        );
        assert!(d[1] > 0, "drive {i}: frames in the SYNC0 window: {status}");
    }
    if let Some(capture) = capture {
        check_capture(capture, &pcap);
    }
    let sim_sandbox = Sandbox::new("s");
    let reference = deltactl_run(&bins, None, &config, &sim_sandbox, &["--io", "sim"], false)
        .unwrap_or_else(|e| panic!("{e}"));

    println!("ethercat: {ecat}");
    println!("sim-io:   {reference}");
    assert!(
        ecat["faults"].as_array().is_some_and(|f| f.is_empty()),
        "{ecat}"
    );
    assert_eq!(ecat["watchdog_tripped"], false, "{ecat}");
    // deltactl reports the I/O process's count under `sim_io` whichever it runs.
    assert_eq!(
        ecat["steady_state_allocations"]["sim_io"], 0,
        "delta-ethercat-io's cycle allocates nothing: {ecat}"
    );
    // Its steady-state histogram covers the counted cycles and a span of time (the bench
    // pools these).
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(sandbox.out.join("delta-ethercat-io.json"))
            .expect("delta-ethercat-io.json"),
    )
    .expect("a JSON summary");
    assert_eq!(summary["sync"], "dc", "{summary}");
    assert!(
        summary["phase_acquisitions"]
            .as_u64()
            .is_some_and(|n| n >= 1),
        "the phase to SYNC0 was acquired: {summary}"
    );
    assert!(summary["phase_error_us"]["max"].is_number(), "{summary}");
    let steady = &summary["steady_state_histograms"];
    let record: delta_rt_support::HistogramRecord =
        serde_json::from_value(steady["wake_latency"].clone()).expect("a histogram record");
    let wake = delta_rt_support::Histogram::from_record(&record).expect("a valid histogram");
    assert_eq!(
        wake.count(),
        summary["counted_cycles"].as_u64().unwrap(),
        "{steady}"
    );
    assert!(
        steady["until_ns"].as_u64().unwrap() > steady["from_ns"].as_u64().unwrap(),
        "{steady}"
    );
    // Both runs are realtime on a shared VM, whose stalls of up to ~200 ms weigh on the RMS
    // of a run of a few seconds (one stall mid-move can multiply it). The comparison is on the
    // median over the cycles of the error's norm, which a stall of well under 1 % of the cycles
    // does not move, while a wrong unit, gear ratio, direction or zero offset on the bus moves
    // every cycle's error, by orders of magnitude. The whole run adds the start, where the
    // drives take a few cycles to reach operation.
    println!(
        "whole-run RMS: ethercat {:?}, sim-io {:?}",
        rms(&ecat),
        rms(&reference)
    );
    let ecat_csv = sandbox.out.join("csv");
    let sim_csv = sim_sandbox.out.join("csv");
    let (_, e) = logged_error(&bins, &ecat, 0, &ecat_csv);
    let (_, s) = logged_error(&bins, &reference, 0, &sim_csv);
    check_belt(&ecat_csv);
    println!("whole-run median |e|: ethercat {e:.3e}, sim-io {s:.3e}");
    assert!(
        e <= WHOLE_RUN_SPREAD * s,
        "median tracking error over EtherCAT {e:.3e} vs sim-io {s:.3e}: more than \
         {WHOLE_RUN_SPREAD} times worse"
    );
    let settle = (SETTLE_S / 0.0005) as u64;
    let (e_rms, e) = logged_error(&bins, &ecat, settle, &ecat_csv);
    let (s_rms, s) = logged_error(&bins, &reference, settle, &sim_csv);
    println!(
        "after {SETTLE_S} s: median |e| ethercat {e:.3e}, sim-io {s:.3e}; RMS ethercat \
         {e_rms:?}, sim-io {s_rms:?}"
    );
    assert!(
        e <= REALTIME_SPREAD * s && s <= REALTIME_SPREAD * e,
        "median tracking error after {SETTLE_S} s over EtherCAT {e:.3e} vs sim-io {s:.3e}: more \
         than a factor {REALTIME_SPREAD} apart"
    );
    drop(sim);

    // A drive fault injected mid-run over the emulator's knobs: the I/O process latches it with
    // the drive's error code and the controller freezes its law. Two seconds later the operator
    // resets: the controller resumes, its first torque resets the drive's fault and enables the
    // drives again. deltactl reports the fault (exit code 2) and that a reset cleared it.
    let sim_log = sandbox.out.join("delta-ecat-sim-fault.log");
    let mut sim = start_emulator(&bins, &netns, &config, &sim_log);
    let mut knobs = sim.0.stdin.take().expect("emulator stdin");
    let fault_sandbox = Sandbox::new("f");
    let mut reset = Command::new(bins.join("deltactl"));
    reset
        .arg("--config")
        .arg(&config)
        .arg("reset")
        .arg("--ipc-root")
        .arg(&fault_sandbox.root)
        .arg("--ipc-prefix")
        .arg(&fault_sandbox.prefix)
        .env("DELTA_RT_BIN_DIR", &bins);
    let fault_out = fault_sandbox.out.clone();
    let injector = std::thread::spawn(move || {
        wait_for_clock_start(&fault_out);
        std::thread::sleep(Duration::from_secs(INTO_THE_RUN_S));
        writeln!(knobs, "fault 1 0x7500").expect("knob written");
        std::thread::sleep(Duration::from_secs(2));
        let out = reset.output().expect("deltactl reset runs");
        (knobs, out)
    });
    let faulted = deltactl_run(
        &bins,
        Some(&netns.main),
        &config,
        &fault_sandbox,
        &["--io", "ethercat", "--no-log"],
        true,
    )
    .unwrap_or_else(|e| {
        panic!(
            "{e}\nemulator log:\n{}",
            std::fs::read_to_string(&sim_log).unwrap_or_default()
        )
    });
    let (_knobs, reset) = injector.join().unwrap();
    println!("faulted: {faulted}");
    assert!(
        reset.status.success(),
        "deltactl reset: {}{}",
        String::from_utf8_lossy(&reset.stdout),
        String::from_utf8_lossy(&reset.stderr)
    );
    assert_drive_fault(&faulted, "on joint 2", "drive error code 0x7500");
    let io = read_summary(&fault_sandbox, "delta-ethercat-io");
    assert_eq!(io["fault_cleared"], true, "{io}");
    assert_eq!(io["resets"], 1, "{io}");
    let ctrl = read_summary(&fault_sandbox, "delta-controller");
    assert_eq!(
        ctrl["freezes"], 1,
        "frozen once, at the drive fault: {ctrl}"
    );
    assert_eq!(
        ctrl["fault"],
        serde_json::Value::Null,
        "no fault of its own (no TorqueLimit against the braked joints): {ctrl}"
    );
    drop(sim);

    // A CoE emergency of drive 2 in OP, queued in its mailbox: polled, reported with its code
    // in io/status, the cell stopped.
    let sim_log = sandbox.out.join("delta-ecat-sim-emergency.log");
    let mut sim = start_emulator(&bins, &netns, &config, &sim_log);
    let mut knobs = sim.0.stdin.take().expect("emulator stdin");
    let emergency_sandbox = Sandbox::new("m");
    let emergency_out = emergency_sandbox.out.clone();
    let injector = std::thread::spawn(move || {
        wait_for_clock_start(&emergency_out);
        std::thread::sleep(Duration::from_secs(INTO_THE_RUN_S));
        writeln!(knobs, "emergency 2 0x4310").expect("knob written");
        knobs
    });
    let stopped = deltactl_run(
        &bins,
        Some(&netns.main),
        &config,
        &emergency_sandbox,
        &["--io", "ethercat", "--no-log"],
        true,
    )
    .unwrap_or_else(|e| {
        panic!(
            "{e}\nemulator log:\n{}",
            std::fs::read_to_string(&sim_log).unwrap_or_default()
        )
    });
    let _knobs = injector.join().unwrap();
    println!("emergency in OP: {stopped}");
    assert_drive_fault(&stopped, "on joint 3", "drive error code 0x4310");
    drop(sim);

    // SIGSTOP of delta-ethercat-io mid-run: the emulated drives stop by their sync-manager
    // watchdog within SM_WATCHDOG_MS of the last outputs; after SIGCONT the I/O process finds
    // them out of OP, latches the fault, re-initialises the segment and keeps the fault.
    let sim_log = sandbox.out.join("delta-ecat-sim-sigstop.log");
    let mut sim = start_emulator(&bins, &netns, &loss_config, &sim_log);
    let stop_sandbox = Sandbox::new("w");
    let run = spawn_deltactl_run(&bins, &netns.main, &loss_config, &stop_sandbox);
    let io_pid = wait_for_process("delta-ethercat-io", &stop_sandbox.prefix);
    wait_for_clock_start(&stop_sandbox.out);
    std::thread::sleep(Duration::from_secs(INTO_THE_RUN_S));
    // SAFETY: `io_pid` is the I/O process this test's deltactl started (found by the
    // sandbox's unique IPC prefix on its command line).
    assert_eq!(unsafe { libc::kill(io_pid, libc::SIGSTOP) }, 0);
    let stopped_at = Instant::now();
    std::thread::sleep(Duration::from_millis(3 * SM_WATCHDOG_MS));
    let knobs = sim.0.stdin.as_mut().expect("emulator stdin");
    let asked_at = Instant::now();
    writeln!(knobs, "status").expect("status knob");
    let status = wait_for_line(&sim_log, "sm_watchdog_expired_ms_ago=");
    // SAFETY: as above.
    assert_eq!(unsafe { libc::kill(io_pid, libc::SIGCONT) }, 0);
    println!("emulator while delta-ethercat-io was stopped: {status}");
    assert!(
        status.contains(r#"al=["4/0x001b", "4/0x001b", "4/0x001b"]"#)
            && status.contains("brakes=true"),
        "all drives in SAFE-OP with the sync-manager watchdog code, the brakes in: {status}"
    );
    // Before the watchdog, the lost MainDevice faulted every drive with a sync error, within
    // the limit's cycles of its last outputs.
    assert!(
        status.contains(r#"error_codes=["0x8700", "0x8700", "0x8700"]"#),
        "every drive latched the sync error: {status}"
    );
    for (i, after) in field(&status, "sync_fault_after_events").iter().enumerate() {
        assert!(
            (1..=LOSS_SYNC_ERRORS_TO_FAULT).contains(&after[0]),
            "drive {i} faulted {} SYNC0 cycles after its last outputs, limit's cycles \
             {LOSS_SYNC_ERRORS_TO_FAULT}: {status}",
            after[0]
        );
    }
    // Expired at `due` ≤ last outputs + watchdog ≤ stop + watchdog: the status was asked
    // `asked_at - stopped_at` after the stop, so every expiry is at least that minus the
    // watchdog old (5 ms for the stop signal to land).
    let ago = status
        .split("sm_watchdog_expired_ms_ago=[")
        .nth(1)
        .and_then(|r| r.split(']').next())
        .expect("expiries");
    let bound = (asked_at - stopped_at).as_millis() as i64 - SM_WATCHDOG_MS as i64 - 5;
    for a in ago.split(", ") {
        let a: i64 = a.parse().expect("ms");
        assert!(
            a >= bound,
            "a drive stopped {a} ms before the status, later than {SM_WATCHDOG_MS} ms after the \
             SIGSTOP (bound {bound} ms): {status}"
        );
    }
    let out = run.wait_with_output().expect("deltactl run");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "faulted run: {stdout}");
    let report: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or("")).expect("report");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(stop_sandbox.out.join("delta-ethercat-io.json"))
            .expect("delta-ethercat-io.json"),
    )
    .expect("a JSON summary");
    println!("after SIGCONT: {report}\n{summary}");
    let io_log =
        std::fs::read_to_string(stop_sandbox.out.join("delta-ethercat-io.log")).unwrap_or_default();
    // After SIGCONT the I/O process meets both of what the loss did to the drives: out of OP (the
    // watchdog) and in fault with the sync error. Which it reads first depends on where it was
    // stopped; either is latched to the end.
    assert!(
        summary["fault"]
            .as_str()
            .is_some_and(|f| f.contains("BusError")
                || (f.contains("DriveFault") && f.contains("drive error code 0x8700"))),
        "the fault stayed latched to the end (no reset): {summary}\n{io_log}"
    );
    assert!(
        summary["reinits"].as_u64().unwrap() >= 1,
        "re-initialised after SIGCONT: {summary}\n{io_log}"
    );
    drop(sim);

    // An emergency already on the emulator's stdin when the MainDevice starts answers the first
    // SDO of drive 0: delta-ethercat-io refuses to start, naming the drive and the code.
    let sim_log = sandbox.out.join("delta-ecat-sim-early.log");
    let sim = start_emulator_with(&bins, &netns, &config, &sim_log, &["emergency 0 0x8611"]);
    let early_sandbox = Sandbox::new("b");
    let out = Command::new("ip")
        .args(["netns", "exec", &netns.main])
        .arg(bins.join("delta-ethercat-io"))
        .arg("--config")
        .arg(&config)
        .arg("--ipc-root")
        .arg(&early_sandbox.root)
        .arg("--ipc-prefix")
        .arg(&early_sandbox.prefix)
        .args(["--duration", "1"])
        .output()
        .expect("delta-ethercat-io runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(
            "drive at bus position 0 (joint 0) answered the PDO mapping by SDO (PRE-OP) with CoE \
             emergency 0x8611 (error register 0x11)"
        ),
        "a clear start-up error: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    drop(sim);

    // The drive at bus position 2 is a flexible one where the configuration names the fixed
    // profile: delta-ethercat-io writes nothing to it, reads its mapping back and refuses to
    // start, naming the drive, the object and both values.
    let sim_log = sandbox.out.join("delta-ecat-sim-mismatch.log");
    let sim = start_emulator_with_args(
        &bins,
        &netns,
        &config,
        &sim_log,
        &[],
        &["--profile", "2=delta-flexible"],
    );
    let mismatch_sandbox = Sandbox::new("p");
    let out = Command::new("ip")
        .args(["netns", "exec", &netns.main])
        .arg(bins.join("delta-ethercat-io"))
        .arg("--config")
        .arg(&config)
        .arg("--ipc-root")
        .arg(&mismatch_sandbox.root)
        .arg("--ipc-prefix")
        .arg(&mismatch_sandbox.prefix)
        .args(["--duration", "1"])
        .output()
        .expect("delta-ethercat-io runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(
            "drive at bus position 2 (joint 2) holds 0x1600:00 = 0x1 where its fixed PDO profile \
             \"delta-fixed\" needs 0x2"
        ),
        "a clear start-up error naming drive, object and both values: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    // The drives end out of operation: none reached OP, none is enabled.
    let sim = {
        let mut sim = sim;
        if let Some(stdin) = sim.0.stdin.as_mut() {
            let _ = writeln!(stdin, "status");
        }
        let status = wait_for_line(&sim_log, "sync0=");
        assert!(!status.contains("\"8/0x"), "no drive in OP: {status}");
        assert!(status.contains("brakes=true"), "{status}");
        sim
    };
    drop(sim);
    drop(netns);
}

/// `deltactl run --io ethercat` in namespace `ns`, started and left running (--no-log).
fn spawn_deltactl_run(bins: &Path, ns: &str, config: &Path, sandbox: &Sandbox) -> Child {
    Command::new("ip")
        .args(["netns", "exec", ns])
        .arg(bins.join("deltactl"))
        .arg("--config")
        .arg(config)
        .args([
            "run",
            "--controller",
            "abf-ntsmc",
            "--trajectory",
            "door",
            "--scenario",
            "paper",
            "--json",
            "--duration",
            "9",
            "--io",
            "ethercat",
            "--no-log",
        ])
        .arg("--ipc-root")
        .arg(&sandbox.root)
        .arg("--ipc-prefix")
        .arg(&sandbox.prefix)
        .arg("--out")
        .arg(&sandbox.out)
        .env("DELTA_RT_BIN_DIR", bins)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("deltactl run starts")
}

/// The pid of the process running `binary` with `prefix` (a sandbox's unique IPC prefix) on its
/// command line.
fn wait_for_process(binary: &str, prefix: &str) -> libc::pid_t {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        for e in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<libc::pid_t>() else {
                continue;
            };
            let cmdline = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
            let args: Vec<String> = cmdline
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            if args.first().is_some_and(|a| a.ends_with(binary)) && args.iter().any(|a| a == prefix)
            {
                return pid;
            }
        }
        assert!(
            Instant::now() < deadline,
            "{binary} of {prefix} did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until the run's `delta-ethercat-io` (logging into `out`) has brought the drives up and
/// started its clock: a slow bring-up on a loaded machine then moves nothing the test times.
fn wait_for_clock_start(out: &Path) {
    let log = out.join("delta-ethercat-io.log");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !std::fs::read_to_string(&log)
        .unwrap_or_default()
        .contains("starting the clock")
    {
        assert!(
            Instant::now() < deadline,
            "{}: the clock did not start",
            log.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The per-drive values of `name=["a/b/c", …]` in an emulator status line, each split at '/'.
fn field(status: &str, name: &str) -> Vec<Vec<u64>> {
    let list = status
        .split(&format!(" {name}=["))
        .nth(1)
        .and_then(|r| r.split(']').next())
        .unwrap_or_else(|| panic!("no {name} in {status}"));
    list.split(", ")
        .map(|d| {
            d.trim_matches('"')
                .split('/')
                .map(|n| n.parse().unwrap_or_else(|_| panic!("{name}: {d}")))
                .collect()
        })
        .collect()
}

/// The first line of the file at `path` containing `needle`, waited for.
/// tshark capturing the EtherCAT frames on the emulator's end of the veth pair into `pcap`;
/// `None` (with a printed reason) when tshark is not installed.
fn start_capture(netns: &Netns, pcap: &Path) -> Option<Guard> {
    if Command::new("tshark").arg("--version").output().is_err() {
        skip("the capture part: no tshark (Debian package tshark)");
        return None;
    }
    let log = pcap.with_extension("log");
    let child = Command::new("ip")
        .args([
            "netns",
            "exec",
            &netns.sim,
            "tshark",
            "-q",
            "-i",
            &netns.sim_if,
        ])
        .args(["-f", "ether proto 0x88a4", "-w"])
        .arg(pcap)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("tshark starts");
    let guard = Guard(child);
    // tshark says "Capturing on" once it listens.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !std::fs::read_to_string(&log)
        .unwrap_or_default()
        .contains("Capturing on")
    {
        assert!(
            Instant::now() < deadline,
            "tshark did not start: {}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    Some(guard)
}

/// The shipped belt (`[conveyors.sim]`): nominal speed [m/s], its largest variation (a fraction
/// of it) and the encoder's counts per metre.
const BELT_NOMINAL_MPS: f64 = 0.5;
const BELT_VARIATION: f64 = 0.05;
const BELT_COUNTS_PER_M: f64 = 100_000.0;
/// Logged cycles left out at the start of the belt check: the emulated belt starts from rest
/// with the emulator (0.25 s to speed at 2 m/s²), whose frames may have run it for less than
/// that before the controller came [cycles].
const BELT_SETTLE_CYCLES: u64 = 2000;

/// The belt encoder read over the bus (drive 0's 0x60E4:01, the emulator's belt): every logged
/// `io/state` carries one count, it never runs backwards (wrapping 32-bit differences), and
/// between two states of consecutive cycles, each one bus exchange and one step of the emulated
/// belt, it advances by the belt's travel in a cycle: the median and the mean of those steps
/// after the start are within the belt's variation (±1 count of quantisation) of
/// nominal · counts_per_m · cycle. Pairs across a missed cycle (this VM's stalls) are left out,
/// so nothing here depends on the scheduling.
fn check_belt(csv_dir: &Path) {
    let csv = std::fs::read_dir(csv_dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .ends_with("io_state.csv")
        })
        .expect("io/state CSV");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {head:?}"))
    };
    let (cycle, count) = (col("header.cycle"), col("belt_counts[0]"));
    let mut states: Vec<(u64, u32)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = f[count]
                .parse::<u32>()
                .unwrap_or_else(|e| panic!("belt_counts[0] {:?}: {e}", f[count]));
            (f[cycle].parse::<u64>().unwrap(), n)
        })
        .collect();
    states.sort_by_key(|s| s.0);
    assert!(states.len() > 4000, "{} logged states", states.len());
    let start = states[0].0 + BELT_SETTLE_CYCLES;
    let mut steps = Vec::new();
    for w in states.windows(2) {
        let ((k0, c0), (k1, c1)) = (w[0], w[1]);
        let step = c1.wrapping_sub(c0);
        assert!(
            step < 1 << 31,
            "the belt count ran backwards from {c0} (cycle {k0}) to {c1} (cycle {k1})"
        );
        if k1 == k0 + 1 && k0 >= start {
            steps.push(f64::from(step));
        }
    }
    assert!(steps.len() > 2000, "{} consecutive cycles", steps.len());
    let per_cycle = BELT_NOMINAL_MPS * BELT_COUNTS_PER_M * CYCLE_MS / 1000.0;
    let (lo, hi) = (
        per_cycle * (1.0 - BELT_VARIATION) - 1.0,
        per_cycle * (1.0 + BELT_VARIATION) + 1.0,
    );
    let mean = steps.iter().sum::<f64>() / steps.len() as f64;
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    println!(
        "belt over the bus: {} consecutive cycles, median {median} counts/cycle, mean {mean:.3} \
         (nominal {per_cycle}, allowed {lo}..{hi})",
        steps.len()
    );
    assert!((lo..=hi).contains(&median), "median {median} counts/cycle");
    assert!((lo..=hi).contains(&mean), "mean {mean} counts/cycle");
}

/// Stops the capture and reads it with tshark's EtherCAT dissector: the cycle's frames carry the
/// DC sync datagram (FRMW, command 14) beside the process data (LRW, command 12), in that order.
fn check_capture(capture: Guard, pcap: &Path) {
    drop(capture);
    let out = Command::new("tshark")
        .arg("-r")
        .arg(pcap)
        .args(["-Y", "ecat", "-T", "fields", "-e", "ecat.cmd"])
        .output()
        .expect("tshark reads the capture");
    assert!(
        out.status.success(),
        "tshark -r: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let frames: Vec<Vec<u32>> = text
        .lines()
        .map(|l| {
            l.split(',')
                .filter_map(|c| {
                    let c = c.trim();
                    match c.strip_prefix("0x") {
                        Some(h) => u32::from_str_radix(h, 16).ok(),
                        None => c.parse().ok(),
                    }
                })
                .collect()
        })
        .collect();
    let cycles = frames
        .iter()
        .filter(|cmds| cmds.len() >= 2 && cmds[0] == 14 && cmds[1] == 12)
        .count();
    println!(
        "capture: {} EtherCAT frames, {cycles} with FRMW then LRW",
        frames.len()
    );
    assert!(
        cycles >= 100,
        "FRMW beside LRW in the dissected frames ({cycles} of {}); first frames: {:?}",
        frames.len(),
        &frames[..frames.len().min(5)]
    );
}

fn wait_for_line(path: &Path, needle: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        if let Some(line) = text.lines().find(|l| l.contains(needle)) {
            return line.to_string();
        }
        assert!(
            Instant::now() < deadline,
            "no {needle:?} in {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The summary `process` wrote into the run's output directory.
fn read_summary(sandbox: &Sandbox, process: &str) -> serde_json::Value {
    let path = sandbox.out.join(format!("{process}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The run's report has a `DriveFault` of the I/O process on `joint` with `code`.
fn assert_drive_fault(report: &serde_json::Value, joint: &str, code: &str) {
    let faults: Vec<&str> = report["faults"]
        .as_array()
        .expect("faults")
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    assert!(
        faults.iter().any(|f| f.starts_with("ethercat-io: ")
            && f.contains("DriveFault")
            && f.contains(joint)
            && f.contains(code)),
        "the I/O process reports the drive fault {joint} with {code}: {faults:?}"
    );
}
