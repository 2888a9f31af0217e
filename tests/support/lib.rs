//! Helpers shared by the workspace-level integration tests.

pub mod python;
pub mod tmpfs;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

/// One cell at a time in a test binary (`cargo test` runs a binary's tests two at a time): two
/// cells on this 2-core VM, realtime or lockstep, late each other's cycles far beyond the VM's own
/// stalls (as root both controllers get SCHED_FIFO on the same core). Every test that starts
/// cell processes holds this guard.
pub fn one_cell() -> std::sync::MutexGuard<'static, ()> {
    static ONE_CELL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE_CELL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The workspace root (this crate lives in `<root>/tests`).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shipped cell configuration file.
pub fn config_path() -> PathBuf {
    workspace_root().join("config/delta-rt.toml")
}

/// The shipped cell configuration.
pub fn shipped_config() -> delta_config::CellConfig {
    delta_config::CellConfig::load(&config_path()).unwrap_or_else(|e| panic!("shipped config: {e}"))
}

/// The directory holding the workspace's binaries of the profile these tests were built with
/// (`target/<profile>`; the test executable itself sits in `target/<profile>/deps`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf();
    for name in [
        "deltactl",
        "delta-controller",
        "delta-sim-io",
        "delta-planner",
        "delta-logger",
    ] {
        assert!(
            dir.join(name).is_file(),
            "{name} is not built in {}: build the workspace first (`cargo build --release --workspace && cargo test --workspace --release`)",
            dir.display()
        );
    }
    dir
}

/// A private iceoryx2 world for one test: its own prefix and root directory, removed (with the
/// prefix's files in /dev/shm) when dropped, also when the test fails.
pub struct Sandbox {
    pub prefix: String,
    pub root: PathBuf,
    pub out: PathBuf,
    config: PathBuf,
}

/// The timeouts a test cell runs with instead of the shipped 50 ms ones: these shared 2-core VMs
/// stall a process for up to ~100 ms, which is a fault on a tuned machine but must not fail a test
/// that asserts something else. Tests that exercise a timeout still see it trip, 0.5 s later.
pub const TEST_TIMEOUT_S: f64 = 0.5;

/// The shipped configuration with the stall-sensitive timeouts raised to [`TEST_TIMEOUT_S`].
pub fn stall_tolerant_config_text() -> String {
    let text = std::fs::read_to_string(config_path()).expect("shipped config");
    let mut tolerant = text.clone();
    for key in ["stale_state_timeout_s", "watchdog_s"] {
        let shipped = format!("{key} = 0.05 ");
        assert_eq!(
            tolerant.matches(&shipped).count(),
            1,
            "the shipped config sets `{shipped}` once"
        );
        tolerant = tolerant.replacen(&shipped, &format!("{key} = {TEST_TIMEOUT_S} "), 1);
    }
    tolerant
}

impl Sandbox {
    pub fn new(test: &str) -> Sandbox {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let prefix = format!("dt{}x{n}_", std::process::id());
        // Short root path: iceoryx2 puts Unix sockets under it (108-byte path limit).
        let root = PathBuf::from(format!("/tmp/dt-{}-{n}/", std::process::id()));
        let out =
            std::env::temp_dir().join(format!("delta-rt-test-{test}-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&out).expect("test output directory");
        let config = out.join("cell.toml");
        std::fs::write(&config, stall_tolerant_config_text()).expect("test config");
        Sandbox {
            prefix,
            root,
            out,
            config,
        }
    }

    /// This sandbox's cell configuration: the shipped one with [`TEST_TIMEOUT_S`] timeouts.
    pub fn config(&self) -> &Path {
        &self.config
    }

    /// An iceoryx2 node of this test process in the sandbox's cell, named `<role><pid>.cell0`.
    pub fn node(&self, role: &str) -> delta_protocol::services::IpcNode {
        let ipc = delta_protocol::ipc_config(&self.root, &self.prefix).unwrap();
        delta_service::node::create_node(
            &format!("{role}{}.cell0", std::process::id()),
            &ipc,
            iceoryx2::prelude::SignalHandlingMode::Disabled,
        )
        .unwrap()
    }

    /// `--ipc-root R --ipc-prefix P` for a process of this sandbox.
    pub fn ipc_args(&self) -> Vec<String> {
        vec![
            "--ipc-root".into(),
            self.root.display().to_string(),
            "--ipc-prefix".into(),
            self.prefix.clone(),
        ]
    }

    /// `deltactl --config <shipped> run ARGS --ipc-root .. --ipc-prefix .. --out <sandbox>`.
    fn deltactl_run_command(&self, args: &[&str]) -> Command {
        self.deltactl_run_command_in(&self.out, args)
    }

    /// [`Self::deltactl_run_command`] with its run directory `out`.
    fn deltactl_run_command_in(&self, out: &Path, args: &[&str]) -> Command {
        let mut cmd = Command::new(bin_dir().join("deltactl"));
        cmd.arg("--config")
            .arg(self.config())
            .arg("run")
            .args(args)
            .args(self.ipc_args());
        cmd.arg("--out").arg(out);
        cmd.env("DELTA_RT_BIN_DIR", bin_dir());
        cmd
    }

    /// Runs `deltactl run ARGS` on this sandbox to its end.
    pub fn deltactl_run(&self, args: &[&str]) -> Output {
        self.deltactl_run_command(args)
            .output()
            .expect("deltactl runs")
    }

    /// Starts `deltactl run ARGS --json` on this sandbox in the background; [`run_report`]
    /// waits for it.
    pub fn spawn_deltactl_run(&self, args: &[&str]) -> Child {
        self.deltactl_run_command(args)
            .arg("--json")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("deltactl runs")
    }

    /// [`Self::spawn_deltactl_run`] with its run directory `out` instead of the sandbox's.
    pub fn spawn_deltactl_run_in(&self, out: &Path, args: &[&str]) -> Child {
        self.deltactl_run_command_in(out, args)
            .arg("--json")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("deltactl runs")
    }

    /// A probe on the controller status of this sandbox's cell.
    pub fn controller_status(&self) -> Probe<delta_protocol::ControllerStatus> {
        let cell = delta_protocol::CellName::new("cell0").unwrap();
        Probe::new(
            self,
            &delta_protocol::registry::CTRL_STATUS.name(&cell),
            &delta_protocol::services::CONTROLLER_STATUS_QOS,
        )
    }

    /// Runs `deltactl reset` on this sandbox's running cell and asserts that it succeeded.
    pub fn deltactl_reset(&self) -> Output {
        let out = Command::new(bin_dir().join("deltactl"))
            .arg("--config")
            .arg(self.config())
            .arg("reset")
            .args(self.ipc_args())
            .output()
            .expect("deltactl runs");
        assert!(
            out.status.success(),
            "deltactl reset: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        out
    }

    /// Starts the workspace binary `name` of this sandbox's cell with `args`, its output in
    /// `out/<name>-<n>.log` (one log per process started: a restarted one does not overwrite its
    /// predecessor's).
    pub fn spawn(&self, name: &str, args: &[&str]) -> std::process::Child {
        static STARTED: AtomicU32 = AtomicU32::new(0);
        let n = STARTED.fetch_add(1, Ordering::Relaxed);
        let log = std::fs::File::create(self.out.join(format!("{name}-{n}.log"))).unwrap();
        Command::new(bin_dir().join(name))
            .arg("--config")
            .arg(self.config())
            .args(self.ipc_args())
            .args(args)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    /// Runs `deltactl swap-planner ARGS` on this sandbox's cell (the successor's log in
    /// `out/successor.log`) and returns its output and the successor's pid, which outlives the
    /// command and which the caller stops once the cell is gone.
    pub fn swap_planner(&self, args: &[&str]) -> (Output, Option<String>) {
        let out = Command::new(bin_dir().join("deltactl"))
            .arg("--config")
            .arg(self.config())
            .arg("swap-planner")
            .args(args)
            .args(self.ipc_args())
            .arg("--log")
            .arg(self.out.join("successor.log"))
            .env("DELTA_RT_BIN_DIR", bin_dir())
            .output()
            .expect("deltactl swap-planner runs");
        let successor = String::from_utf8_lossy(&out.stdout)
            .split("→ pid ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .map(str::to_string);
        (out, successor)
    }

    /// Files of this sandbox's prefix left in /dev/shm.
    pub fn shm_leftovers(&self) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&self.prefix))
                    .collect()
            })
            .unwrap_or_default()
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        // A failing test shows what its processes said before their logs go with the sandbox.
        if std::thread::panicking() {
            print_logs(&self.out);
        }
        for name in self.shm_leftovers() {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(name));
        }
        let _ = std::fs::remove_dir_all(&self.root);
        let _ = std::fs::remove_dir_all(&self.out);
    }
}

/// The last lines of every `*.log` under `dir`, on stderr.
fn print_logs(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.is_dir() {
            print_logs(&path);
        } else if path.extension().is_some_and(|x| x == "log") {
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            let tail = &lines[lines.len().saturating_sub(30)..];
            eprintln!(
                "--- {} (last {} lines)\n{}",
                path.display(),
                tail.len(),
                tail.join("\n")
            );
        }
    }
}

/// Reads the controller's torque trace (`cycle,tau1,tau2,tau3`).
pub fn read_torque_trace(path: &Path) -> Vec<(u64, [f64; 3])> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let t = |i: usize| f[i].parse::<f64>().expect("torque value");
            (f[0].parse().expect("cycle"), [t(1), t(2), t(3)])
        })
        .collect()
}

/// The summary a process wrote, read through its service's own summary type.
pub fn read_summary<T: serde::de::DeserializeOwned>(path: &Path) -> T {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The JSON summary a process wrote.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("summary JSON")
}

/// The offline simulation of the shipped configuration on the door path: the torque series and
/// the metrics a multi-process run must reproduce.
pub fn offline(
    controller: delta_control::ControllerKind,
    profile: &str,
    scenario: &str,
    duration_s: f64,
) -> (Vec<[f64; 3]>, delta_sim::Metrics) {
    let cfg = shipped_config();
    let setup = delta_sim::SimSetup {
        geometry: cfg.robot.geometry,
        mass: cfg.robot.mass,
        knobs: *cfg.scenario(scenario).unwrap(),
        gains: *cfg.profile(profile).unwrap(),
        controller,
        trajectory: *cfg.trajectory("door").unwrap(),
        period_s: cfg.cell.control_period_s,
        torque_limit_nm: cfg.cell.torque_limit_nm,
        duration_s,
    };
    let mut torques = Vec::new();
    let metrics = delta_sim::run(&setup, |r| torques.push(r.tau.into())).unwrap();
    (torques, metrics)
}

/// The newest sample of any status-like service, through this test's own node.
pub struct Probe<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static> {
    _node: delta_protocol::services::IpcNode,
    sub: iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, T, ()>,
    last: Option<T>,
}

impl<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static> Probe<T> {
    pub fn new(
        sandbox: &Sandbox,
        service: &str,
        qos: &delta_protocol::services::PubSubQos,
    ) -> Self {
        let node = sandbox.node("probe");
        let sub = delta_protocol::services::open_pub_sub::<T>(&node, service, qos)
            .unwrap()
            .subscriber_builder()
            .buffer_size(16)
            .create()
            .unwrap();
        Probe {
            _node: node,
            sub,
            last: None,
        }
    }

    pub fn wait_for(
        &mut self,
        what: &str,
        timeout: std::time::Duration,
        pred: impl Fn(&T) -> bool,
    ) -> T {
        let start = std::time::Instant::now();
        loop {
            while let Some(s) = self.sub.receive().unwrap() {
                self.last = Some(*s.payload());
            }
            if let Some(s) = self.last.filter(|s| pred(s)) {
                return s;
            }
            assert!(
                start.elapsed() < timeout,
                "{what} not reached within {timeout:?}; last {:?}",
                self.last
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
}

/// A planner played by a test: publishes whatever chunks the test makes, with its own epoch.
pub struct FakePlanner {
    setpoints: iceoryx2::port::publisher::Publisher<
        iceoryx2::prelude::ipc::Service,
        delta_protocol::SetpointChunk,
        (),
    >,
    epoch: delta_protocol::Epoch,
    _node: delta_protocol::services::IpcNode,
}

impl FakePlanner {
    pub fn new(sandbox: &Sandbox) -> FakePlanner {
        let cell = delta_protocol::CellName::new("cell0").unwrap();
        let node = sandbox.node("fake-planner");
        let setpoints = delta_protocol::registry::PLAN_SETPOINTS
            .open(&node, &cell)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
        FakePlanner {
            setpoints,
            epoch: delta_protocol::Epoch::generate(),
            _node: node,
        }
    }

    /// A full chunk of `point` from `first_cycle` on.
    pub fn send(&mut self, seen: u64, first_cycle: u64, point: delta_protocol::JointSetpoint) {
        let mut chunk = delta_protocol::SetpointChunk::empty(
            delta_protocol::Header::new(seen, delta_rt_support::monotonic_ns(), self.epoch),
            first_cycle,
        );
        chunk.count = delta_protocol::SETPOINT_CHUNK_LEN as u32;
        chunk.points = [point; delta_protocol::SETPOINT_CHUNK_LEN];
        self.setpoints.send_copy(chunk).unwrap();
    }
}

/// The cell of the shipped configuration.
pub fn cell0() -> delta_protocol::CellName {
    delta_protocol::CellName::new("cell0").unwrap()
}

/// The MCAP topic and Foxglove channel of a service of `cell0`, as the logger and the monitor
/// name them: the service name with a leading `/` (`/delta/cell0/io/state`).
pub fn topic(leaf: &str) -> String {
    format!("/{}", cell0().service(leaf))
}

/// A `delta-logger` of the sandbox's cell (not `deltactl`'s), writing its files into `dir`, its
/// summary `<reports>/<name>.json`, with the arguments `extra`; returns once it is subscribed to
/// every service, with the file it writes. Its stderr goes to `stderr`, its log at
/// `delta_logger=debug`.
pub fn spawn_logger(
    sandbox: &Sandbox,
    dir: &Path,
    reports: &Path,
    name: &str,
    extra: &[&str],
    stderr: Stdio,
) -> (Child, PathBuf) {
    std::fs::create_dir_all(dir).unwrap();
    let ready = reports.join(format!("{name}.ready"));
    let mut child = Command::new(bin_dir().join("delta-logger"))
        .arg("--config")
        .arg(sandbox.config())
        .args(sandbox.ipc_args())
        .arg("--out-dir")
        .arg(dir)
        .arg("--summary")
        .arg(reports.join(format!("{name}.json")))
        .arg("--ready-file")
        .arg(&ready)
        .args(extra)
        .env("DELTA_LOG", "info,delta_logger=debug")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("delta-logger starts");
    let start = std::time::Instant::now();
    let file = loop {
        if let Ok(t) = std::fs::read_to_string(&ready) {
            break PathBuf::from(t.trim());
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "logger {name} ended early"
        );
        assert!(
            start.elapsed() < std::time::Duration::from_secs(30),
            "logger {name} not ready"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    (child, file)
}

/// Sends `sig` to the test's own child process.
pub fn signal(child: &Child, sig: i32) {
    // SAFETY: the pid is that of our own child, which has not been reaped yet.
    unsafe { libc::kill(child.id() as libc::pid_t, sig) };
}

/// Waits for a [`Sandbox::spawn_deltactl_run`] and returns its exit code and JSON report.
pub fn run_report(run: Child) -> (Option<i32>, serde_json::Value) {
    let out = run.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!(
            "no JSON report ({e}): {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.code(), report)
}
