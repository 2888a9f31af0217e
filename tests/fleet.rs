//! A cell over Zenoh, across a real link: two network namespaces joined by a veth pair
//! (198.18.7.1 and 198.18.7.2, RFC 2544's benchmarking range, inside namespaces this test makes;
//! nothing else is sent to), the cell and `delta-bridge` in one, the remote logger, the remote
//! monitor, `deltactl status --zenoh` and two job submissions in the other.
//!
//! The cell runs a job on the lockstep clock, paced by the local logger and by the bridge, so the
//! run is deterministic and nothing overflows. Asserted: the remote monitor sees the cell alive
//! and its samples decode; every sample the bridge published arrived, in order, with every cycle
//! of the status services; the remote MCAP log equals the local one message for message (topic,
//! log time, sequence, bytes); a job that cannot be done is refused over the network with the
//! job's own reason, and a valid one is handed to the planner (a successor takes over).
//!
//! Skips (with the reason printed) when not root, without `ip`, or when network namespaces cannot
//! be made, as the EtherCAT veth test does. The namespaces and every process are removed even when
//! the test fails. Two more tests, on loopback and without root: a read-only bridge refuses jobs
//! with its reason and bad endpoints are refused on the command line; `deltactl run --bridge`
//! starts the bridge before the cell and stops it after, nothing lost.

use delta_integration_tests::{
    Sandbox, bin_dir, read_json, stall_tolerant_config_text, workspace_root,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const CELL_ADDR: &str = "198.18.7.1";
const REMOTE_ADDR: &str = "198.18.7.2";
/// Cell time of the run [s]: long enough for the remote side to see it and hand it a job.
const DURATION_S: &str = "30";

fn skip(reason: &str) {
    println!("SKIPPED fleet veth test: {reason}");
    eprintln!("SKIPPED fleet veth test: {reason}");
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    match out.status.success() {
        true => Ok(()),
        false => Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        )),
    }
}

/// Two namespaces joined by a veth pair; deleted on drop (which deletes the pair too).
struct Netns {
    cell: String,
    remote: String,
    cell_if: String,
}

impl Netns {
    fn create() -> Result<Netns, String> {
        let id = std::process::id();
        let n = Netns {
            cell: format!("dflc{id}"),
            remote: format!("dflr{id}"),
            cell_if: format!("vflc{id}"),
        };
        let remote_if = format!("vflr{id}");
        ip(&["netns", "add", &n.cell])?;
        ip(&["netns", "add", &n.remote])?;
        ip(&[
            "link", "add", &n.cell_if, "type", "veth", "peer", "name", &remote_if,
        ])?;
        ip(&["link", "set", &n.cell_if, "netns", &n.cell])?;
        ip(&["link", "set", &remote_if, "netns", &n.remote])?;
        let cell_cidr = format!("{CELL_ADDR}/24");
        let remote_cidr = format!("{REMOTE_ADDR}/24");
        ip(&["-n", &n.cell, "addr", "add", &cell_cidr, "dev", &n.cell_if])?;
        ip(&[
            "-n",
            &n.remote,
            "addr",
            "add",
            &remote_cidr,
            "dev",
            &remote_if,
        ])?;
        for (ns, dev) in [
            (&n.cell, n.cell_if.as_str()),
            (&n.remote, remote_if.as_str()),
        ] {
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(n)
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.cell]);
        let _ = ip(&["netns", "del", &self.remote]);
        let _ = ip(&["link", "del", &self.cell_if]);
    }
}

/// A child stopped (SIGTERM, then SIGKILL) on drop.
struct Guard(Option<Child>);

impl Guard {
    fn signal(&self, sig: i32) {
        if let Some(c) = &self.0 {
            // SAFETY: the pid is our own child's, not reaped yet (the Child is still held).
            unsafe { libc::kill(c.id() as libc::pid_t, sig) };
        }
    }

    /// Waits for the end, at most `timeout`; the exit status.
    fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let child = self.0.as_mut()?;
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(s)) = child.try_wait() {
                self.0 = None;
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        self.signal(libc::SIGTERM);
        if self.wait(Duration::from_secs(5)).is_none()
            && let Some(mut c) = self.0.take()
        {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `ip netns exec NS <bin> ARGS`, output into `out/<log>.log`.
fn spawn_in<S: AsRef<std::ffi::OsStr>>(
    ns: Option<&str>,
    bin: &str,
    args: &[S],
    out: &Path,
    log: &str,
) -> Guard {
    let file = std::fs::File::create(out.join(format!("{log}.log"))).unwrap();
    let mut cmd = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(bin_dir().join(bin));
            c
        }
        None => Command::new(bin_dir().join(bin)),
    };
    let child = cmd
        .args(args)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .stdin(Stdio::null())
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .spawn()
        .unwrap_or_else(|e| panic!("{bin}: {e}"));
    Guard(Some(child))
}

/// `ip netns exec NS <bin> ARGS`, waited for.
fn run_in(ns: &str, bin: &str, args: &[&str]) -> Output {
    Command::new("ip")
        .args(["netns", "exec", ns])
        .arg(bin_dir().join(bin))
        .args(args)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .output()
        .unwrap_or_else(|e| panic!("{bin}: {e}"))
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "{what} not within {timeout:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// The services a bridge publishes and a logger writes.
fn leaves() -> Vec<&'static str> {
    delta_config::BridgeSection::publishable().collect()
}

/// The shipped configuration (stall-tolerant) with the bridge on `listen`, every service at
/// full rate, and jobs accepted or not.
fn fleet_config(listen: &str, accept_jobs: bool) -> String {
    let mut text = stall_tolerant_config_text();
    let replace = |text: &mut String, from: &str, to: &str| {
        assert_eq!(
            text.matches(from).count(),
            1,
            "the shipped config has `{from}` once"
        );
        *text = text.replacen(from, to, 1);
    };
    replace(
        &mut text,
        "listen = [\"tcp/0.0.0.0:7447\"]",
        &format!("listen = [\"{listen}\"]"),
    );
    replace(
        &mut text,
        "accept_jobs = false",
        &format!("accept_jobs = {accept_jobs}"),
    );
    replace(&mut text, "\"io/state\" = 10", "\"io/state\" = 1");
    replace(&mut text, "\"ctrl/torque\" = 10", "\"ctrl/torque\" = 1");
    text
}

/// Every message of the MCAP files in `dir`, per topic: (log time, publish time, sequence, data).
type Messages = BTreeMap<String, Vec<(u64, u64, u32, Vec<u8>)>>;

fn read_log(dir: &Path) -> Messages {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no MCAP file in {}", dir.display());
    let mut out = Messages::new();
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            out.entry(m.channel.topic.clone()).or_default().push((
                m.log_time,
                m.publish_time,
                m.sequence,
                m.data.into_owned(),
            ));
        }
    }
    out
}

fn job_file(name: &str) -> String {
    workspace_root()
        .join("config/jobs")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn a_cell_is_watched_logged_and_given_jobs_across_a_veth_link() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return skip("not root (needs network namespaces)");
    }
    if Command::new("ip").arg("-V").output().is_err() {
        return skip("no `ip` (Debian package iproute2)");
    }
    let netns = match Netns::create() {
        Ok(n) => n,
        Err(e) => return skip(&format!("cannot make network namespaces: {e}")),
    };
    let bins = bin_dir();
    assert!(
        ["delta-bridge", "delta-monitor"]
            .iter()
            .all(|b| bins.join(b).is_file()),
        "delta-bridge and delta-monitor are not built in {}",
        bins.display()
    );
    let sandbox = Sandbox::new("fleet");
    let out = sandbox.out.clone();
    let endpoint = format!("tcp/{CELL_ADDR}:7447");
    let config = out.join("fleet.toml");
    std::fs::write(&config, fleet_config(&endpoint, true)).unwrap();
    let config_s = config.display().to_string();
    let ipc = sandbox.ipc_args();
    let ipc: Vec<&str> = ipc.iter().map(String::as_str).collect();
    let with = |args: &[&str]| -> Vec<String> {
        let mut v = vec!["--config".to_string(), config_s.clone()];
        v.extend(ipc.iter().map(|s| s.to_string()));
        v.extend(args.iter().map(|s| s.to_string()));
        v
    };
    let cell_ns = Some(netns.cell.as_str());
    let p = |name: &str| out.join(name).display().to_string();

    // The bridge first (subscribed before the cell's first sample), then the remote logger.
    let bridge_args = with(&[
        "--pace",
        "--summary",
        &p("bridge.json"),
        "--jobs-dir",
        &p("jobs"),
        "--ready-file",
        &p("bridge.ready"),
    ]);
    let mut bridge = spawn_in(cell_ns, "delta-bridge", &bridge_args, &out, "bridge");
    wait_for("the bridge", Duration::from_secs(20), || {
        out.join("bridge.ready").is_file()
    });
    let remote_dir = out.join("remote");
    let mut remote_logger = spawn_in(
        Some(&netns.remote),
        "delta-logger",
        &[
            "--config",
            &config_s,
            "--zenoh",
            &endpoint,
            "--cell",
            "cell0",
            "--out-dir",
            &remote_dir.display().to_string(),
            "--summary",
            &p("remote-logger.json"),
            "--ready-file",
            &p("remote-logger.ready"),
            "--idle-stop",
            "3",
        ],
        &out,
        "remote-logger",
    );
    wait_for("the remote logger", Duration::from_secs(20), || {
        out.join("remote-logger.ready").is_file()
    });
    // Its subscriptions have reached the bridge once the bridge sees them match.
    wait_for(
        "the remote logger's subscriptions at the bridge",
        Duration::from_secs(20),
        || {
            let log = read(&out.join("bridge.log"));
            leaves().iter().all(|leaf| {
                log.contains(&format!(
                    "delta/cell0/{leaf}: remote subscribers matching: true"
                ))
            })
        },
    );

    // The cell: a local logger (pacing), controller, planner on a job, the lockstep clock.
    let local_dir = out.join("local");
    let local_args = with(&[
        "--pace",
        "--out-dir",
        &local_dir.display().to_string(),
        "--summary",
        &p("local-logger.json"),
        "--ready-file",
        &p("local-logger.ready"),
    ]);
    let mut local_logger = spawn_in(cell_ns, "delta-logger", &local_args, &out, "local-logger");
    wait_for("the local logger", Duration::from_secs(20), || {
        out.join("local-logger.ready").is_file()
    });
    let job_a = job_file("adept-25-305-25.toml");
    let ctrl_args = with(&["--clock", "lockstep", "--summary", &p("ctrl.json")]);
    let mut controller = spawn_in(cell_ns, "delta-controller", &ctrl_args, &out, "controller");
    let planner_args = with(&["--job", &job_a]);
    let mut planner = spawn_in(cell_ns, "delta-planner", &planner_args, &out, "planner");
    let io_args = with(&[
        "--clock",
        "lockstep",
        "--duration",
        DURATION_S,
        "--job",
        &job_a,
        "--pace-logger",
        "--summary",
        &p("io.json"),
    ]);
    let mut io = spawn_in(cell_ns, "delta-sim-io", &io_args, &out, "io");

    // The remote monitor sees the cell alive, its status decoded.
    let monitor = run_in(
        &netns.remote,
        "delta-monitor",
        &[
            "--config", &config_s, "--zenoh", &endpoint, "--cell", "cell0", "--once", "--json",
            "--wait", "30",
        ],
    );
    let text = String::from_utf8_lossy(&monitor.stdout);
    assert!(
        monitor.status.success(),
        "remote monitor: {text}{}",
        String::from_utf8_lossy(&monitor.stderr)
    );
    let view: serde_json::Value = serde_json::from_str(text.trim()).expect("one JSON view");
    let cell = &view["cells"][0];
    assert_eq!(cell["cell"], "cell0", "{view}");
    assert_eq!(cell["alive"], true, "{view}");
    for leaf in ["ctrl/status", "io/status"] {
        let s = &cell["services"][leaf];
        assert!(s["received"].as_u64().unwrap() > 0, "{leaf}: {s}");
        assert!(s["latest"]["header"]["cycle"].is_u64(), "{leaf}: {s}");
        assert_eq!(s["out_of_order"], 0, "{leaf}: {s}");
        assert_eq!(s["lost"], 0, "{leaf}: {s}");
        assert_eq!(s["refused"], 0, "{leaf}: {s}");
        // Full rate: consecutive cycles only.
        if s["received"].as_u64().unwrap() > 1 {
            assert_eq!(s["cycle_step_max"], 1, "{leaf}: {s}");
        }
    }
    assert_eq!(
        cell["services"]["io/status"]["latest"]["clock"], "Lockstep",
        "{view}"
    );

    // deltactl status --zenoh: the same cell, its controller's newest status.
    let status = run_in(
        &netns.remote,
        "deltactl",
        &[
            "--config", &config_s, "status", "--zenoh", &endpoint, "--json",
        ],
    );
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success(), "deltactl status --zenoh: {text}");
    let report: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    assert_eq!(report[0]["cell"], "cell0", "{report}");
    assert_eq!(report[0]["alive"], true, "{report}");
    assert!(
        report[0]["controller"]["header"]["cycle"].is_u64(),
        "{report}"
    );

    // A job that cannot be done is refused over the network, with the job's own reason.
    let bad_job = out.join("unreachable.toml");
    let text = std::fs::read_to_string(job_file("four-heights.toml")).unwrap();
    let first_station = "xyz_m = [-0.15, -0.1, -1.05]";
    assert_eq!(text.matches(first_station).count(), 1);
    std::fs::write(
        &bad_job,
        text.replacen(first_station, "xyz_m = [-0.15, -0.1, -3.0]", 1),
    )
    .unwrap();
    let submit = |job: &str| {
        run_in(
            &netns.remote,
            "deltactl",
            &[
                "--config",
                &config_s,
                "swap-planner",
                "--job",
                job,
                "--zenoh",
                &endpoint,
                "--cell",
                "cell0",
            ],
        )
    };
    let refused = submit(&bad_job.display().to_string());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success(),
        "an unreachable job was accepted: {err}"
    );
    assert!(err.contains("job refused by cell 'cell0'"), "{err}");
    assert!(
        err.contains("station \"conveyor\"") && err.contains("unreachable"),
        "{err}"
    );
    // A valid one is handed to the planner: a successor takes the stream over.
    let accepted = submit(&job_file("four-heights.toml"));
    let said = String::from_utf8_lossy(&accepted.stdout).into_owned();
    assert!(
        accepted.status.success(),
        "a valid job was refused: {said}{}",
        String::from_utf8_lossy(&accepted.stderr)
    );
    assert!(said.contains("job accepted by cell 'cell0'"), "{said}");
    assert!(said.contains("planner swapped in cell 'cell0'"), "{said}");
    let successor: Option<i32> = said
        .split("→ pid ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok());

    // The run ends: the clock, the controller; the first planner was retired by the swap.
    let io_end = io.wait(Duration::from_secs(300)).expect("the clock ends");
    assert!(io_end.success(), "sim-io: {}", read(&out.join("io.log")));
    let ctrl_end = controller
        .wait(Duration::from_secs(30))
        .expect("the controller ends");
    assert!(
        ctrl_end.success(),
        "controller: {}",
        read(&out.join("controller.log"))
    );
    assert!(
        planner.wait(Duration::from_secs(10)).is_some(),
        "the swap retired the first planner"
    );
    if let Some(pid) = successor {
        // SAFETY: a planner of this test's cell, started by the bridge for the job.
        unsafe { libc::kill(pid, libc::SIGTERM) };
    }
    let local_end = local_logger
        .wait(Duration::from_secs(30))
        .expect("the local logger ends");
    assert!(
        local_end.success(),
        "local logger: {}",
        read(&out.join("local-logger.log"))
    );
    // Everything the bridge took from the cell is published by now (it drained as it paced).
    bridge.signal(libc::SIGTERM);
    assert!(
        bridge
            .wait(Duration::from_secs(20))
            .is_some_and(|s| s.success())
    );
    let remote_end = remote_logger
        .wait(Duration::from_secs(30))
        .expect("the remote logger stops once idle");
    assert!(
        remote_end.success(),
        "remote logger: {}",
        read(&out.join("remote-logger.log"))
    );

    // The bridge lost nothing and published every sample (all at full rate).
    let b = read_json(&out.join("bridge.json"));
    assert_eq!(b["gaps"], 0, "{b}");
    assert_eq!(b["jobs"]["accepted"], 1, "{b}");
    assert_eq!(b["jobs"]["refused"], 1, "{b}");
    for leaf in leaves() {
        let s = &b["services"][format!("delta/cell0/{leaf}")];
        assert_eq!(s["published"], s["account"]["received"], "{leaf}: {s}");
        assert_eq!(s["send_errors"], 0, "{leaf}: {s}");
    }
    // Everything published arrived, in order.
    let r = read_json(&out.join("remote-logger.json"));
    for key in ["lost", "dropped", "bad_encoding", "bad_key", "bad_json"] {
        assert_eq!(r[key], 0, "{key}: {r}");
    }
    for leaf in leaves() {
        let key = format!("delta/cell0/{leaf}");
        let c = &r["channels"][&key];
        assert_eq!(c["out_of_order"], 0, "{key}: {c}");
        assert_eq!(
            c["received"], b["services"][&key]["published"],
            "{key}: {c}"
        );
    }

    // The remote log is the local one, message for message. Each service has one publisher but
    // the setpoints, where predecessor and successor planner overlap in the hand-over: two
    // subscribers may take their chunks interleaved differently, so those are compared per
    // planner (producer epoch), in order, without the file's arrival sequence number.
    let local = read_log(&local_dir);
    let remote = read_log(&remote_dir);
    assert_eq!(
        local.keys().collect::<Vec<_>>(),
        remote.keys().collect::<Vec<_>>()
    );
    let setpoints = "/delta/cell0/plan/setpoints";
    for (topic, want) in &local {
        let got = &remote[topic];
        assert_eq!(got.len(), want.len(), "{topic}: message count");
        if topic == setpoints {
            continue;
        }
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(g == w, "{topic}: message {i} differs");
        }
    }
    let per_planner = |log: &Messages| {
        let mut by_epoch: BTreeMap<String, Vec<(u64, u64, Vec<u8>)>> = BTreeMap::new();
        for (log_time, publish_time, _, data) in &log[setpoints] {
            let v: serde_json::Value = serde_json::from_slice(data).unwrap();
            let epoch = v["header"]["epoch"].as_str().unwrap().to_string();
            by_epoch
                .entry(epoch)
                .or_default()
                .push((*log_time, *publish_time, data.clone()));
        }
        by_epoch
    };
    let (want, got) = (per_planner(&local), per_planner(&remote));
    assert_eq!(want.len(), 2, "the first planner and the job's successor");
    assert!(want == got, "{setpoints}: a planner's chunks differ");
    // The status services have every cycle of the run, in order.
    let cycles = |topic: &str| -> Vec<u64> {
        remote[topic]
            .iter()
            .map(|(_, _, _, data)| {
                let v: serde_json::Value = serde_json::from_slice(data).unwrap();
                v["header"]["cycle"].as_u64().unwrap()
            })
            .collect()
    };
    let io_cycles = cycles("/delta/cell0/io/status");
    assert!(
        io_cycles.len() > 1000,
        "{} io/status samples",
        io_cycles.len()
    );
    assert!(
        io_cycles.windows(2).all(|w| w[1] == w[0] + 1),
        "io/status: a cycle missing or out of order"
    );
    // The controller repeats its status while it waits for the clock.
    let ctrl_cycles = cycles("/delta/cell0/ctrl/status");
    assert!(
        ctrl_cycles
            .windows(2)
            .all(|w| w[1] == w[0] || w[1] == w[0] + 1),
        "ctrl/status: a cycle missing or out of order"
    );
    assert!(
        ctrl_cycles.len() > 1000,
        "{} ctrl/status samples",
        ctrl_cycles.len()
    );
    drop(netns);
}

#[test]
fn a_read_only_bridge_refuses_jobs_over_the_network_and_bad_endpoints_are_refused() {
    let bins = bin_dir();
    if !bins.join("delta-bridge").is_file() {
        panic!("delta-bridge is not built in {}", bins.display());
    }
    let sandbox = Sandbox::new("fleet-ro");
    let out = sandbox.out.clone();
    // A loopback port of its own per test process.
    let endpoint = format!("tcp/127.0.0.1:{}", 20_000 + std::process::id() % 20_000);
    let config = out.join("ro.toml");
    std::fs::write(&config, fleet_config(&endpoint, false)).unwrap();
    let config_s = config.display().to_string();
    let ipc = sandbox.ipc_args();
    let mut args = vec!["--config", config_s.as_str()];
    args.extend(ipc.iter().map(String::as_str));
    let ready = out.join("bridge.ready").display().to_string();
    args.extend(["--ready-file", ready.as_str()]);
    let mut bridge = spawn_in(None, "delta-bridge", &args, &out, "bridge");
    wait_for("the bridge", Duration::from_secs(20), || {
        Path::new(&ready).is_file()
    });
    let submit = Command::new(bins.join("deltactl"))
        .args(["--config", &config_s, "swap-planner", "--job"])
        .arg(job_file("four-heights.toml"))
        .args(["--zenoh", &endpoint])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&submit.stderr);
    assert!(
        !submit.status.success(),
        "a read-only bridge accepted a job"
    );
    assert!(
        err.contains("job refused by cell 'cell0'")
            && err.contains("takes no jobs over the network: [bridge].accept_jobs = false"),
        "{err}"
    );
    bridge.signal(libc::SIGTERM);
    assert!(
        bridge
            .wait(Duration::from_secs(20))
            .is_some_and(|s| s.success())
    );

    // Endpoints are checked before anything opens.
    let bad = Command::new(bins.join("delta-bridge"))
        .args(["--config", &config_s, "--listen", "udp/127.0.0.1:7447"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert!(
        err.contains("\"udp/127.0.0.1:7447\"") && err.contains("tcp/HOST:PORT"),
        "{err}"
    );
    let nowhere = Command::new(bins.join("delta-monitor"))
        .args([
            "--config",
            &config_s,
            "--zenoh",
            "tcp/127.0.0.1:9",
            "--once",
            "--json",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&nowhere.stderr);
    assert!(!nowhere.status.success(), "nothing listens on port 9");
    assert!(err.contains("tcp/127.0.0.1:9"), "{err}");
}

#[test]
fn deltactl_run_with_bridge_starts_the_bridge_before_the_cell_and_stops_it_after() {
    let bins = bin_dir();
    let sandbox = Sandbox::new("fleet-run");
    let out = sandbox.out.clone();
    let endpoint = format!(
        "tcp/127.0.0.1:{}",
        20_000 + (std::process::id() + 7) % 20_000
    );
    let config = out.join("run.toml");
    std::fs::write(&config, fleet_config(&endpoint, false)).unwrap();
    let run = Command::new(bins.join("deltactl"))
        .arg("--config")
        .arg(&config)
        .args([
            "run",
            "--clock",
            "lockstep",
            "--duration",
            "1",
            "--bridge",
            "--json",
        ])
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(&out)
        .env("DELTA_RT_BIN_DIR", &bins)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "deltactl run --bridge: {}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    // Subscribed before the first cycle and paced by the clock: every sample published.
    let b = read_json(&out.join("delta-bridge.json"));
    assert_eq!(b["stopped_by"], "SIGTERM", "{b}");
    assert_eq!(b["gaps"], 0, "{b}");
    let io = &b["services"]["delta/cell0/io/status"];
    assert!(io["account"]["received"].as_u64().unwrap() >= 2000, "{b}");
    assert_eq!(io["published"], io["account"]["received"], "{b}");
}
