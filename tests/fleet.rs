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
//! A second veth test runs the fleet layout of docs/DEPLOY.md: two cells whose bridges are Zenoh
//! clients of a router (Zenoh's own, `support/zenoh_router.rs`) on the remote side, where a logger
//! of every cell, the monitor and a Python client (`fleet_client.py`, Eclipse Zenoh's binding)
//! connect to the router only; each cell's remote log equals its local one.
//!
//! Skips (with the reason printed) when not root, without `ip`, or when network namespaces cannot
//! be made, as the EtherCAT veth test does. The namespaces and every process are removed even when
//! the test fails. Three more tests, on loopback and without root: a read-only bridge refuses
//! jobs with its reason and bad endpoints are refused on the command line; `deltactl run
//! --bridge` starts the bridge before the cell and stops it after, nothing lost; a remote
//! recording with `--idle-stop` outlasts a stalled cell and ends once its bridge has gone.

use delta_bridge::{JobCounts, Summary as BridgeSummary};
use delta_integration_tests::{
    Sandbox, bin_dir, python, read_summary, stall_tolerant_config_text, workspace_root,
};
use delta_logger::args::RemoteSummary;
use delta_monitor::FleetView;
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

/// A pair of namespaces, or `None` (said why) where this machine cannot make one.
fn netns_or_skip(tag: char) -> Option<Netns> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        skip("not root (needs network namespaces)");
        return None;
    }
    if Command::new("ip").arg("-V").output().is_err() {
        skip("no `ip` (Debian package iproute2)");
        return None;
    }
    match Netns::create(tag) {
        Ok(n) => Some(n),
        Err(e) => {
            skip(&format!("cannot make network namespaces: {e}"));
            None
        }
    }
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
    /// `tag` tells apart the pairs of the tests of one process (they run in parallel).
    fn create(tag: char) -> Result<Netns, String> {
        let id = std::process::id();
        let n = Netns {
            cell: format!("dfc{tag}{id}"),
            remote: format!("dfr{tag}{id}"),
            cell_if: format!("vfc{tag}{id}"),
        };
        let remote_if = format!("vfr{tag}{id}");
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

    /// SIGTERM, and a clean exit within 20 s.
    fn stop(&mut self, what: &str) {
        self.signal(libc::SIGTERM);
        assert!(
            self.wait(Duration::from_secs(20))
                .is_some_and(|s| s.success()),
            "{what} did not stop cleanly on SIGTERM"
        );
    }

    /// Waits for the end, at most `timeout` (zero: looks once); the exit status.
    fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let child = self.0.as_mut()?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Ok(Some(s)) = child.try_wait() {
                self.0 = None;
                return Some(s);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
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

/// `delta-logger --zenoh ENDPOINT --cell CELLS` in namespace `ns`, into `out/remote`, its summary
/// `out/remote-logger.json`; stops 3 s after the last sample once the cells' bridges have gone.
/// Returned once it is ready.
fn start_remote_logger(ns: &str, config: &str, endpoint: &str, cells: &str, out: &Path) -> Guard {
    let p = |name: &str| out.join(name).display().to_string();
    let logger = spawn_in(
        Some(ns),
        "delta-logger",
        &[
            "--config",
            config,
            "--zenoh",
            endpoint,
            "--cell",
            cells,
            "--out-dir",
            &p("remote"),
            "--summary",
            &p("remote-logger.json"),
            "--ready-file",
            &p("remote-logger.ready"),
            "--idle-stop",
            "3",
        ],
        out,
        "remote-logger",
    );
    wait_for("the remote logger", Duration::from_secs(20), || {
        out.join("remote-logger.ready").is_file()
    });
    logger
}

/// The remote logger's end, at most 30 s after its cells' bridges have gone, and its summary.
fn remote_logger_summary(remote_logger: &mut Guard, out: &Path) -> RemoteSummary {
    let end = remote_logger
        .wait(Duration::from_secs(30))
        .expect("the remote logger stops once its cells' bridges have gone and it is idle");
    assert!(
        end.success(),
        "remote logger: {}",
        read(&out.join("remote-logger.log"))
    );
    read_summary(&out.join("remote-logger.json"))
}

/// Between the bridges and the remote logger nothing was lost, dropped or refused.
fn assert_nothing_refused_or_lost(r: &RemoteSummary) {
    let counts = [r.lost, r.dropped, r.bad_encoding, r.bad_key, r.bad_json];
    assert_eq!(
        counts, [0; 5],
        "lost, dropped, bad encoding, key, JSON: {r:?}"
    );
}

/// Waits until the bridge's log `bridge_log` says each of `cell`'s services has a remote
/// subscriber matching it: only then does a remote logger receive all of them.
fn wait_for_remote_subscribers(bridge_log: &Path, cell: &str) {
    wait_for(
        &format!("the remote subscriptions at {cell}'s bridge"),
        Duration::from_secs(20),
        || {
            let log = read(bridge_log);
            leaves().iter().all(|leaf| {
                log.contains(&format!(
                    "delta/{cell}/{leaf}: remote subscribers matching: true"
                ))
            })
        },
    );
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// The services a bridge publishes and a logger writes.
fn leaves() -> Vec<&'static str> {
    delta_config::BridgeSection::publishable().collect()
}

/// Of [`leaves`], those a cell without a camera or a vision input has samples on: the vision
/// services carry a sample only when an item is seen.
fn sampled_leaves() -> Vec<&'static str> {
    use delta_protocol::registry::{VISION_ITEMS, VISION_STATUS};
    leaves()
        .into_iter()
        .filter(|l| *l != VISION_ITEMS.leaf && *l != VISION_STATUS.leaf)
        .collect()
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
    let Some(netns) = netns_or_skip('a') else {
        return;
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
    let mut remote_logger = start_remote_logger(&netns.remote, &config_s, &endpoint, "cell0", &out);
    wait_for_remote_subscribers(&out.join("bridge.log"), "cell0");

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
    let view: FleetView = serde_json::from_str(text.trim()).expect("one JSON view");
    let cell = &view.cells[0];
    assert_eq!(cell.cell, "cell0", "{view:?}");
    assert!(cell.alive, "{view:?}");
    for leaf in ["ctrl/status", "io/status"] {
        let s = &cell.services[leaf];
        assert!(s.received > 0, "{leaf}: {s:?}");
        let latest = s.latest.as_ref().expect("the newest message");
        assert!(latest["header"]["cycle"].is_u64(), "{leaf}: {s:?}");
        assert_eq!(s.out_of_order, 0, "{leaf}: {s:?}");
        assert_eq!(s.lost, 0, "{leaf}: {s:?}");
        assert_eq!(s.refused, 0, "{leaf}: {s:?}");
        // Full rate: consecutive cycles only. A repeat (the controller's status of a cycle it
        // still waits in) is no step; every other sample after the first is one.
        let steps = s.received - 1 - s.repeats;
        if steps > 0 {
            assert_eq!(s.cycle_step_max, Some(1), "{leaf}: {s:?}");
        }
    }
    let io_status = cell.services["io/status"].latest.as_ref();
    assert_eq!(
        io_status.map(|m| &m["clock"]),
        Some(&serde_json::json!("Lockstep")),
        "{view:?}"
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
    bridge.stop("the bridge");
    let r = remote_logger_summary(&mut remote_logger, &out);

    // The bridge lost nothing and published every sample (all at full rate).
    let b: BridgeSummary = read_summary(&out.join("bridge.json"));
    assert_eq!(b.gaps, 0, "{b:?}");
    assert_eq!(
        b.jobs,
        JobCounts {
            accepted: 1,
            refused: 1
        },
        "{b:?}"
    );
    for leaf in sampled_leaves() {
        let s = &b.services[&format!("delta/cell0/{leaf}")];
        assert_eq!(s.published, s.account.received, "{leaf}: {s:?}");
        assert_eq!(s.send_errors, 0, "{leaf}: {s:?}");
    }
    // Everything published arrived, in order.
    assert_nothing_refused_or_lost(&r);
    for leaf in sampled_leaves() {
        let key = format!("delta/cell0/{leaf}");
        let c = &r.channels[&key];
        assert_eq!(c.out_of_order, 0, "{key}: {c:?}");
        assert_eq!(c.received, b.services[&key].published, "{key}: {c:?}");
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
    assert!(want == got, "{setpoints}: a planner's chunks differ");
    // The controller followed two streams: the first planner's, then the job's successor's.
    // A successor whose transition the fast lockstep controller passed by plans it again under
    // a new epoch; each such attempt left its single first chunk in the log, and nothing more.
    let mut followed: Vec<String> = Vec::new();
    for (_, _, _, data) in &local["/delta/cell0/ctrl/status"] {
        let v: serde_json::Value = serde_json::from_slice(data).unwrap();
        let epoch = v["planner_epoch"].as_str().unwrap().to_string();
        if epoch != "0000000000000000" && followed.last() != Some(&epoch) {
            followed.push(epoch);
        }
    }
    assert_eq!(
        followed.len(),
        2,
        "the first planner and the job's successor: {followed:?}"
    );
    for (epoch, chunks) in &want {
        assert!(
            followed.contains(epoch) || chunks.len() == 1,
            "stream {epoch}: {} chunks, yet the controller never followed it",
            chunks.len()
        );
    }
    assert!(
        followed.iter().all(|e| want.contains_key(e)),
        "{followed:?}"
    );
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

/// A remote recording with `--idle-stop` must not end while a cell stalls: the cell's bridge
/// is still up. It ends once the bridge has gone and the samples have stopped.
#[test]
fn a_remote_recording_outlasts_a_stalled_cell_and_ends_once_its_bridge_has_gone() {
    let bins = bin_dir();
    assert!(
        bins.join("delta-bridge").is_file(),
        "delta-bridge is not built"
    );
    let sandbox = Sandbox::new("fleet-stall");
    let out = sandbox.out.clone();
    // A loopback port of its own per test process, apart from the read-only bridge test's.
    let endpoint = format!(
        "tcp/127.0.0.1:{}",
        20_000 + (std::process::id() + 10_000) % 20_000
    );
    let config = out.join("stall.toml");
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
    let p = |name: &str| out.join(name).display().to_string();
    let idle_stop = Duration::from_secs(1);
    let mut remote_logger = spawn_in(
        None,
        "delta-logger",
        &[
            "--config",
            &config_s,
            "--zenoh",
            &endpoint,
            "--cell",
            "cell0",
            "--out-dir",
            &p("remote"),
            "--summary",
            &p("remote-logger.json"),
            "--ready-file",
            &p("remote-logger.ready"),
            "--idle-stop",
            &idle_stop.as_secs_f64().to_string(),
        ],
        &out,
        "remote-logger",
    );
    wait_for("the remote logger", Duration::from_secs(20), || {
        out.join("remote-logger.ready").is_file()
    });
    wait_for_remote_subscribers(&out.join("bridge.log"), "cell0");

    // The cell's I/O process, played by the test: a few states, then nothing.
    let node = sandbox.node("fake-io");
    let states = delta_protocol::registry::IO_STATE
        .open(&node, &delta_integration_tests::cell0())
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let epoch = delta_protocol::Epoch::generate();
    let sent = 20;
    for k in 0..sent {
        let header = delta_protocol::Header::new(k, delta_rt_support::monotonic_ns(), epoch);
        states
            .send_copy(delta_protocol::JointState::new(
                header, [0.3; 3], [0.0; 3], [0.0; 3],
            ))
            .unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    let received = |log: &str| log.contains("recording");
    wait_for(
        "the first samples at the remote logger",
        Duration::from_secs(20),
        || received(&read(&out.join("remote-logger.log"))),
    );
    // Stalled for three times the idle stop: the logger still records, its bridge is up.
    std::thread::sleep(3 * idle_stop);
    assert!(
        remote_logger.wait(Duration::ZERO).is_none(),
        "the recording ended while the cell's bridge was up: {}",
        read(&out.join("remote-logger.log"))
    );

    bridge.stop("the bridge");
    let r = remote_logger_summary(&mut remote_logger, &out);
    assert!(r.stopped_by.contains("no bridge of the cells up"), "{r:?}");
    let states = &r.channels["delta/cell0/io/state"];
    assert_eq!(states.received, sent, "{r:?}");
    assert_eq!(states.lost, 0, "{r:?}");
    drop(node);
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
    bridge.stop("the bridge");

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
    let b: BridgeSummary = read_summary(&out.join("delta-bridge.json"));
    assert_eq!(b.stopped_by, "SIGTERM", "{b:?}");
    assert_eq!(b.gaps, 0, "{b:?}");
    let io = &b.services["delta/cell0/io/status"];
    assert!(io.account.received >= 2000, "{b:?}");
    assert_eq!(io.published, io.account.received, "{b:?}");
}

/// Per MCAP file, per topic: the schema's name, encoding and data.
type SchemasByFile = BTreeMap<String, BTreeMap<String, (String, String, Vec<u8>)>>;

/// The MCAP files of `dir`, each with its topics and their schemas (name, encoding, data).
fn read_schemas(dir: &Path) -> SchemasByFile {
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|x| x != "mcap") {
            continue;
        }
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .unwrap_or_else(|| panic!("{}: no summary", path.display()));
        let topics = summary
            .channels
            .values()
            .map(|c| {
                let s = c.schema.as_ref().expect("every channel has a schema");
                (
                    c.topic.clone(),
                    (s.name.clone(), s.encoding.clone(), s.data.to_vec()),
                )
            })
            .collect();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        out.insert(name, topics);
    }
    out
}

/// The fleet layout of docs/DEPLOY.md: every bridge a Zenoh client of the plant's router at
/// `router`, listening on nothing.
fn router_fleet_config(router: &str) -> String {
    let text = fleet_config("tcp/0.0.0.0:7447", false);
    let (listen, mode) = ("listen = [\"tcp/0.0.0.0:7447\"]", "mode = \"peer\"");
    assert_eq!(text.matches(listen).count(), 1);
    assert_eq!(text.matches(mode).count(), 1);
    text.replacen(listen, "listen = []", 1)
        .replacen(mode, "mode = \"client\"", 1)
        .replacen("connect = []", &format!("connect = [\"{router}\"]"), 1)
}

#[test]
fn two_cells_are_listed_logged_and_read_by_a_python_client_across_a_veth_link() {
    let Some(netns) = netns_or_skip('b') else {
        return;
    };
    let python = python::python_or_skip("the Python Zenoh client part");
    // Two cells, each in its own iceoryx2 world (prefix and root) and with its own name; their
    // bridges in one namespace, Zenoh clients of a router (Zenoh's own) on the plant-server side
    // of the link, where every remote tool connects to the router only.
    let north_box = Sandbox::new("fleet-north");
    let south_box = Sandbox::new("fleet-south");
    let out = north_box.out.clone();
    let router_ep = format!("tcp/{REMOTE_ADDR}:7447");
    let config = out.join("fleet.toml");
    std::fs::write(&config, router_fleet_config(&router_ep)).unwrap();
    let config_s = config.display().to_string();
    let p = |name: &str| out.join(name).display().to_string();
    let cells = [("north", &north_box), ("south", &south_box)];
    let with = |cell: &str, sandbox: &Sandbox, args: &[&str]| -> Vec<String> {
        let mut v = vec![
            "--config".to_string(),
            config_s.clone(),
            "--cell".into(),
            cell.into(),
        ];
        v.extend(sandbox.ipc_args());
        v.extend(args.iter().map(|s| s.to_string()));
        v
    };
    let cell_ns = Some(netns.cell.as_str());
    let router_file = std::fs::File::create(out.join("router.log")).unwrap();
    let _router = Guard(Some(
        Command::new("ip")
            .args(["netns", "exec", &netns.remote])
            .arg(env!("CARGO_BIN_EXE_zenoh-router"))
            .args(["--listen", &router_ep, "--ready-file", &p("router.ready")])
            .stdin(Stdio::null())
            .stdout(router_file.try_clone().unwrap())
            .stderr(router_file)
            .spawn()
            .expect("zenoh-router"),
    ));
    wait_for("the router", Duration::from_secs(20), || {
        out.join("router.ready").is_file()
    });
    let mut bridges = Vec::new();
    for (cell, sandbox) in cells {
        let summary = p(&format!("bridge-{cell}.json"));
        let ready = p(&format!("bridge-{cell}.ready"));
        let args = ["--pace", "--summary", &summary, "--ready-file", &ready];
        let bridge_args = with(cell, sandbox, &args);
        let log = format!("bridge-{cell}");
        bridges.push(spawn_in(cell_ns, "delta-bridge", &bridge_args, &out, &log));
        wait_for(&log, Duration::from_secs(20), || {
            out.join(format!("{log}.ready")).is_file()
        });
    }

    // The remote side: a logger of every cell, the Python client on north's I/O status.
    let remote_dir = out.join("remote");
    let mut remote_logger = start_remote_logger(&netns.remote, &config_s, &router_ep, "*", &out);
    let client_script = workspace_root().join("tests/fleet_client.py");
    let mut client = python.as_ref().map(|python| {
        let file = std::fs::File::create(out.join("python-client.json")).unwrap();
        let child = Command::new("ip")
            .args(["netns", "exec", &netns.remote])
            .arg(python)
            .arg(&client_script)
            .args([router_ep.as_str(), "north", "io/status"])
            .arg(p("python.ready"))
            .args(["3", "240"])
            .stdin(Stdio::null())
            .stdout(file)
            .stderr(std::fs::File::create(out.join("python-client.log")).unwrap())
            .spawn()
            .expect("the Python Zenoh client starts");
        Guard(Some(child))
    });
    if client.is_some() {
        wait_for("the Python client", Duration::from_secs(30), || {
            out.join("python.ready").is_file()
        });
    }
    // Both bridges see the remote logger's subscriptions, through the router.
    for (cell, _) in cells {
        wait_for_remote_subscribers(&out.join(format!("bridge-{cell}.log")), cell);
    }

    // Each cell has a local logger too: its remote log is compared with it.
    let mut local_loggers = Vec::new();
    for (cell, sandbox) in cells {
        let dir = out.join(format!("local-{cell}")).display().to_string();
        let ready = p(&format!("local-logger-{cell}.ready"));
        let args = ["--pace", "--out-dir", &dir, "--ready-file", &ready];
        let log = format!("local-logger-{cell}");
        local_loggers.push(spawn_in(
            cell_ns,
            "delta-logger",
            &with(cell, sandbox, &args),
            &out,
            &log,
        ));
        wait_for(&log, Duration::from_secs(20), || {
            Path::new(&ready).is_file()
        });
    }
    let job = job_file("adept-25-305-25.toml");
    let mut running = Vec::new();
    for (cell, sandbox) in cells {
        let ctrl = with(cell, sandbox, &["--clock", "lockstep"]);
        running.push(spawn_in(
            cell_ns,
            "delta-controller",
            &ctrl,
            &out,
            &format!("controller-{cell}"),
        ));
        let planner = with(cell, sandbox, &["--job", &job]);
        running.push(spawn_in(
            cell_ns,
            "delta-planner",
            &planner,
            &out,
            &format!("planner-{cell}"),
        ));
    }
    let mut clocks = Vec::new();
    for (cell, sandbox) in cells {
        let io = with(
            cell,
            sandbox,
            &[
                "--clock",
                "lockstep",
                "--duration",
                "3",
                "--job",
                &job,
                "--pace-logger",
            ],
        );
        clocks.push(spawn_in(
            cell_ns,
            "delta-sim-io",
            &io,
            &out,
            &format!("io-{cell}"),
        ));
    }

    // The remote monitor without --cell lists both cells, alive, their status decoded.
    let started = Instant::now();
    let view = loop {
        let monitor = run_in(
            &netns.remote,
            "delta-monitor",
            &[
                "--config", &config_s, "--zenoh", &router_ep, "--once", "--json", "--wait", "30",
            ],
        );
        let text = String::from_utf8_lossy(&monitor.stdout);
        assert!(
            monitor.status.success(),
            "remote monitor: {text}{}",
            String::from_utf8_lossy(&monitor.stderr)
        );
        let view: serde_json::Value = serde_json::from_str(text.trim()).expect("one JSON view");
        if view["cells"].as_array().is_some_and(|c| c.len() == 2) {
            break view;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "not both cells: {view}"
        );
    };
    for (i, cell) in ["north", "south"].iter().enumerate() {
        let c = &view["cells"][i];
        assert_eq!(c["cell"], *cell, "{view}");
        assert_eq!(c["alive"], true, "{view}");
        for leaf in ["ctrl/status", "io/status"] {
            let s = &c["services"][leaf];
            assert!(s["received"].as_u64().unwrap() > 0, "{cell} {leaf}: {s}");
            assert_eq!(s["lost"], 0, "{cell} {leaf}: {s}");
            assert_eq!(s["refused"], 0, "{cell} {leaf}: {s}");
        }
        // The machine verdict crosses the network as name and code, as a local status has it.
        let ctrl = &c["services"]["ctrl/status"]["latest"];
        let code = ctrl["machine_verdict_code"].as_u64().expect("a code") as u8;
        let verdict = delta_protocol::MachineVerdict::from_code(code).expect("a verdict");
        assert_eq!(ctrl["machine_verdict"], format!("{verdict:?}"), "{ctrl}");
    }

    for (i, clock) in clocks.iter_mut().enumerate() {
        let end = clock
            .wait(Duration::from_secs(300))
            .expect("the clock ends");
        assert!(
            end.success(),
            "sim-io {i}: {}",
            read(&out.join(format!("io-{}.log", cells[i].0)))
        );
    }
    for p in &mut running {
        p.wait(Duration::from_secs(30));
    }
    for (l, (cell, _)) in local_loggers.iter_mut().zip(cells) {
        let end = l
            .wait(Duration::from_secs(30))
            .expect("the local logger ends");
        assert!(
            end.success(),
            "{}",
            read(&out.join(format!("local-logger-{cell}.log")))
        );
    }
    for b in &mut bridges {
        b.stop("a bridge");
    }
    let r = remote_logger_summary(&mut remote_logger, &out);

    // Every sample both bridges published arrived at the one remote logger.
    assert_nothing_refused_or_lost(&r);
    for (cell, _) in cells {
        let b: BridgeSummary = read_summary(&out.join(format!("bridge-{cell}.json")));
        assert_eq!(b.gaps, 0, "{cell}: {b:?}");
        assert_eq!(b.dropped, 0, "{cell}: {b:?}");
        assert!(b.flushed, "{cell}: {b:?}");
        for leaf in sampled_leaves() {
            let key = format!("delta/{cell}/{leaf}");
            let published = b.services[&key].published;
            assert!(published > 0, "{key}: {b:?}");
            assert_eq!(r.channels[&key].received, published, "{key}: {r:?}");
            assert_eq!(r.channels[&key].out_of_order, 0, "{key}: {r:?}");
        }
    }
    // One set of files per cell, each with its cell's channels only, under the topics and with
    // the schemas of the cell's local log.
    let remote_files = read_schemas(&remote_dir);
    let remote_msgs = read_log(&remote_dir);
    for cell in ["north", "south"] {
        let local_dir = out.join(format!("local-{cell}"));
        let local = read_schemas(&local_dir);
        let local_topics = local.values().next().expect("a local file");
        let files: Vec<_> = remote_files
            .iter()
            .filter(|(name, _)| name.starts_with(&format!("delta-{cell}-")))
            .collect();
        assert!(
            !files.is_empty(),
            "no remote file of {cell}: {remote_files:?}"
        );
        for (name, topics) in files {
            let mut got: Vec<&String> = topics.keys().collect();
            got.sort();
            let mut want: Vec<String> = leaves()
                .iter()
                .map(|l| format!("/delta/{cell}/{l}"))
                .collect();
            want.sort();
            assert_eq!(got, want.iter().collect::<Vec<_>>(), "{name}");
            for (topic, schema) in topics {
                assert!(
                    schema == &local_topics[topic],
                    "{name} {topic}: the schema of the local log"
                );
            }
        }
        // The remote log is the cell's local one, message for message (topic, log and publish
        // time, sequence, bytes: one planner, no hand-over), so cycle by cycle.
        let local_msgs = read_log(&local_dir);
        assert_eq!(
            local_msgs.len(),
            sampled_leaves().len(),
            "{cell}: {:?}",
            local_msgs.keys()
        );
        for (topic, want) in &local_msgs {
            assert_eq!(
                remote_msgs[topic].len(),
                want.len(),
                "{topic}: message count"
            );
            assert!(
                remote_msgs[topic] == *want,
                "{topic}: the remote log differs"
            );
        }
        // The status services at full rate: every cycle, in order.
        let io: Vec<u64> = remote_msgs[&format!("/delta/{cell}/io/status")]
            .iter()
            .map(|(_, _, _, d)| {
                serde_json::from_slice::<serde_json::Value>(d).unwrap()["header"]["cycle"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert!(io.len() > 1000, "{} {cell} io/status", io.len());
        assert!(
            io.windows(2).all(|w| w[1] == w[0] + 1),
            "{cell} io/status: a gap"
        );
    }

    // The Python client: every sample in order, every cycle, each as the schema it queried says.
    if let Some(c) = client.as_mut() {
        let end = c
            .wait(Duration::from_secs(60))
            .expect("the Python client ends");
        let text = read(&out.join("python-client.json"));
        assert!(
            end.success(),
            "python client: {text}{}",
            read(&out.join("python-client.log"))
        );
        let v: serde_json::Value = serde_json::from_str(text.trim()).expect("one JSON line");
        assert_eq!(v["schema_title"], "delta.IoStatus", "{v}");
        assert_eq!(
            v["keys"],
            serde_json::json!(["delta/north/io/status"]),
            "{v}"
        );
        assert_eq!(
            v["encodings"],
            serde_json::json!(["application/json;delta.IoStatus;v=1"]),
            "{v}"
        );
        assert_eq!(v["schema_errors"], serde_json::json!([]), "{v}");
        assert_eq!(
            v["cycle_steps"],
            serde_json::json!([1]),
            "in order, no gap: {v}"
        );
        assert_eq!(
            v["sequence_steps"],
            serde_json::json!([1]),
            "nothing lost: {v}"
        );
        assert!(v["received"].as_u64().unwrap() > 1000, "{v}");
        let north_io = &remote_msgs["/delta/north/io/status"];
        let last: serde_json::Value = serde_json::from_slice(&north_io.last().unwrap().3).unwrap();
        assert_eq!(v["last_cycle"], last["header"]["cycle"], "to the end: {v}");
    }
    drop(netns);
}

/// A bridge of `sandbox`'s cell on a loopback `endpoint`, with `config_text`, up.
fn loopback_bridge(sandbox: &Sandbox, config_text: &str, extra: &[&str], log: &str) -> Guard {
    let out = &sandbox.out;
    let config = out.join(format!("{log}.toml"));
    std::fs::write(&config, config_text).unwrap();
    let ready = out.join(format!("{log}.ready"));
    let _ = std::fs::remove_file(&ready);
    let mut args = vec![
        "--config".to_string(),
        config.display().to_string(),
        "--ready-file".into(),
        ready.display().to_string(),
        "--summary".into(),
        out.join(format!("{log}.json")).display().to_string(),
        // Jobs it receives are kept in the test's directory, not the working directory's runs/.
        "--jobs-dir".into(),
        out.join(format!("{log}-jobs")).display().to_string(),
    ];
    args.extend(sandbox.ipc_args());
    args.extend(extra.iter().map(|s| s.to_string()));
    let bridge = spawn_in(None, "delta-bridge", &args, out, log);
    wait_for(log, Duration::from_secs(20), || ready.is_file());
    bridge
}

/// A loopback port of its own for each test of this process.
fn loopback_endpoint(offset: u32) -> String {
    format!(
        "tcp/127.0.0.1:{}",
        20_000 + (std::process::id() + offset) % 20_000
    )
}

#[test]
fn the_schema_queryables_answer_the_json_schema_of_each_published_service() {
    use delta_fleet::zenoh::Wait;
    let sandbox = Sandbox::new("fleet-schema");
    let endpoint = loopback_endpoint(13);
    // io/state is not published here: it has no schema queryable either.
    let text = fleet_config(&endpoint, false).replacen("\"io/state\" = 1 ", "# ", 1);
    let mut bridge = loopback_bridge(&sandbox, &text, &[], "bridge");
    let session = delta_fleet::open_observer(&endpoint.parse().unwrap()).unwrap();
    let cell = delta_protocol::CellName::new("cell0").unwrap();
    let replies = session
        .get("delta/cell0/schema/**")
        .timeout(Duration::from_secs(10))
        .wait()
        .unwrap();
    let mut got = BTreeMap::new();
    while let Ok(reply) = replies.recv() {
        let sample = reply.result().expect("a schema, not an error");
        assert_eq!(
            *sample.encoding(),
            delta_fleet::zenoh::bytes::Encoding::APPLICATION_JSON
        );
        let schema: serde_json::Value =
            serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
        got.insert(sample.key_expr().as_str().to_string(), schema);
    }
    let published: Vec<delta_logger::json::Channel> = delta_logger::json::Channel::ALL
        .into_iter()
        .filter(|c| c.leaf() != "io/state")
        .collect();
    let want: BTreeMap<String, serde_json::Value> = published
        .iter()
        .map(|c| (delta_fleet::schema_key(&cell, c.leaf()), c.schema()))
        .collect();
    assert_eq!(
        got, want,
        "one schema per published service, the logger's own"
    );
    for c in &published {
        assert_eq!(
            got[&delta_fleet::schema_key(&cell, c.leaf())]["title"],
            c.schema_name()
        );
    }
    // A schema a sample's encoding names is the one its key's queryable answers.
    let one = session
        .get(delta_fleet::schema_key(&cell, "ctrl/status"))
        .wait()
        .unwrap();
    let first = one.recv().unwrap().into_result().unwrap();
    assert_eq!(first.key_expr().as_str(), "delta/cell0/schema/ctrl/status");
    assert!(one.recv().is_err(), "one bridge, one reply");
    let _ = session.close().wait();
    bridge.stop("the bridge");
}

#[test]
fn zenoh_access_control_from_the_bridges_zenoh_config_keeps_job_queries_out() {
    let bins = bin_dir();
    let sandbox = Sandbox::new("fleet-acl");
    let out = sandbox.out.clone();
    let endpoint = loopback_endpoint(29);
    let text = fleet_config(&endpoint, true);
    let submit = || {
        Command::new(bins.join("deltactl"))
            .arg("--config")
            .arg(out.join("open.toml"))
            .args(["swap-planner", "--job"])
            .arg(job_file("four-heights.toml"))
            .args(["--zenoh", &endpoint])
            .output()
            .unwrap()
    };
    // Without access control the job reaches the bridge (which accepts jobs) and is refused by
    // the cell: no planner runs in it.
    let mut open = loopback_bridge(&sandbox, &text, &[], "open");
    let answer = submit();
    let err = String::from_utf8_lossy(&answer.stderr);
    assert!(
        err.contains("job refused by cell 'cell0'") && err.contains("no planner is running"),
        "{err}"
    );
    open.signal(libc::SIGTERM);
    assert!(
        open.wait(Duration::from_secs(20))
            .is_some_and(|s| s.success())
    );
    // The example of docs/DEPLOY.md: queries on delta/*/job denied, everything else allowed.
    let acl = workspace_root().join("config/zenoh-acl-no-jobs.json5");
    let acl_s = acl.display().to_string();
    let mut guarded = loopback_bridge(&sandbox, &text, &["--zenoh-config", &acl_s], "guarded");
    let started = Instant::now();
    let answer = submit();
    let err = String::from_utf8_lossy(&answer.stderr);
    assert!(!answer.status.success(), "a denied job was answered: {err}");
    assert!(
        err.contains("no bridge of cell 'cell0' answered on delta/cell0/job"),
        "{err}"
    );
    println!("denied job query refused after {:?}", started.elapsed());
    // The rest stays readable: the bridge's liveliness still reaches a remote monitor.
    let status = Command::new(bins.join("delta-monitor"))
        .args(["--config", &out.join("guarded.toml").display().to_string()])
        .args(["--zenoh", &endpoint, "--once", "--json", "--wait", "2"])
        .output()
        .unwrap();
    let view: FleetView = serde_json::from_slice(&status.stdout).expect("the monitor's view");
    assert!(view.cells[0].alive, "{view:?}");
    guarded.signal(libc::SIGTERM);
    assert!(
        guarded
            .wait(Duration::from_secs(20))
            .is_some_and(|s| s.success())
    );
    let summary: BridgeSummary = read_summary(&out.join("guarded.json"));
    assert_eq!(
        summary.jobs,
        JobCounts::default(),
        "the job never reached it: {summary:?}"
    );
}

/// The detections a vision system puts in the vision input test: three good, seven bad (one
/// line, one put each).
const DETECTIONS: &str = r#"{"id": 1, "conveyor": "infeed", "camera": 0, "along_m": 0.125, "across_m": -0.05, "height_m": 0.02, "yaw_rad": 0.5, "latched_count": 1000}
not json at all
{"id": 2, "conveyor": 0, "camera": 3, "along_m": 0.25, "across_m": 0.08, "height_m": 0.03, "latched_count": 4294967295}
{"id": 4, "conveyor": "infeed", "camera": 0, "along_m": 0.1, "across_m": 0.0, "height_m": 0.02}
{"id": 5, "conveyor": "infeed", "camera": 0, "along_m": null, "across_m": 0.0, "height_m": 0.02, "latched_count": 7}
{"id": 6, "conveyor": "infeed", "camera": 0, "along_m": NaN, "across_m": 0.0, "height_m": 0.02, "latched_count": 7}
{"id": 7, "conveyor": "outfeed", "camera": 0, "along_m": 0.1, "across_m": 0.0, "height_m": 0.02, "latched_count": 7}
{"id": 8, "conveyor": 3, "camera": 0, "along_m": 0.1, "across_m": 0.0, "height_m": 0.02, "latched_count": 7}
{"id": 9, "conveyor": "infeed", "camera": 0, "along_m": 0.1, "across_m": 0.0, "height_m": 0.02, "latched_count": 7, "score": 0.97}
{"id": 3, "conveyor": "infeed", "camera": 1, "along_m": -0.5, "across_m": 0.1, "height_m": 0.0, "yaw_rad": -3.0, "latched_count": 0}
"#;

#[test]
fn a_vision_system_over_zenoh_puts_detections_that_the_bridge_checks_and_forwards() {
    use delta_integration_tests::python::{PythonRead, read_mcap};
    use delta_integration_tests::{signal, spawn_logger};
    let Some(python) = python::python_or_skip("the vision input test") else {
        return;
    };
    let sandbox = Sandbox::new("fleet-vision");
    let out = sandbox.out.clone();
    let p = |name: &str| out.join(name).display().to_string();
    let endpoint = loopback_endpoint(41);
    let text =
        fleet_config(&endpoint, false).replacen("vision_input = false", "vision_input = true", 1);
    // The logger first: subscribed before anything is published on vision/items.
    let (mut logger, log_file) = spawn_logger(
        &sandbox,
        &out.join("log"),
        &out,
        "delta-logger",
        &[],
        Stdio::null(),
    );
    let mut bridge = loopback_bridge(&sandbox, &text, &[], "bridge");
    std::fs::write(out.join("detections.jsonl"), DETECTIONS).unwrap();
    let client = Command::new(&python)
        .arg(workspace_root().join("tests/vision_client.py"))
        .args([
            &endpoint,
            "cell0",
            &p("detections.jsonl"),
            &p("client.ready"),
        ])
        .args([&p("client.go"), "3", "30"])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(out.join("vision-client.log")).unwrap())
        .spawn()
        .expect("the Python vision client starts");
    wait_for("the Python vision client", Duration::from_secs(30), || {
        out.join("client.ready").is_file()
    });
    // The bridge sees the client's subscriber before the client puts: nothing forwarded is lost.
    wait_for(
        "the client's subscription at the bridge",
        Duration::from_secs(20),
        || {
            read(&out.join("bridge.log"))
                .contains("delta/cell0/vision/items: remote subscribers matching: true")
        },
    );
    std::fs::write(out.join("client.go"), "go\n").unwrap();
    let answer = client.wait_with_output().unwrap();
    assert!(
        answer.status.success(),
        "{}",
        read(&out.join("vision-client.log"))
    );
    let got: serde_json::Value = serde_json::from_slice(&answer.stdout).expect("the client's JSON");
    assert_eq!(got["put"], 10, "{got}");
    bridge.stop("the bridge");
    let summary: BridgeSummary = read_summary(&out.join("bridge.json"));
    let refused: BTreeMap<&str, u64> = [
        ("not_json", 1),
        ("missing_field", 1),
        ("unknown_field", 1),
        ("wrong_type", 0),
        ("not_finite", 2),
        ("out_of_range", 0),
        ("unknown_conveyor", 2),
    ]
    .into_iter()
    .collect();
    let summary_refused: BTreeMap<&str, u64> = summary
        .vision_refused
        .iter()
        .map(|(k, v)| (k.as_str(), *v))
        .collect();
    assert_eq!(summary_refused, refused, "{summary:?}");
    assert_eq!(
        (summary.vision_forwarded, summary.vision_dropped),
        (3, 0),
        "{summary:?}"
    );
    let log = read(&out.join("bridge.log"));
    for named in [
        "not_finite: along_m = NaN: allowed a finite number",
        "unknown_conveyor: conveyor = \"outfeed\": allowed a [[conveyors]] name (\"infeed\")",
        "unknown_field: score = 0.97",
        "missing_field: latched_count = absent",
    ] {
        assert!(
            log.contains(&format!("vision detection refused: {named}")),
            "the refusal names {named}: {log}"
        );
    }
    // The good ones, in the order put, with their fields; header: no I/O yet (cycle 0), the
    // bridge's epoch.
    let items = got["items"].as_array().expect("items");
    assert_eq!(items.len(), 3, "{got}");
    let want = [
        (1, 0, 0, 0.125, -0.05, 0.02, Some(0.5), 1000u64),
        (2, 0, 3, 0.25, 0.08, 0.03, None, 4_294_967_295),
        (3, 0, 1, -0.5, 0.1, 0.0, Some(-3.0), 0),
    ];
    for (item, (id, conveyor, camera, along, across, height, yaw, count)) in items.iter().zip(want)
    {
        assert_eq!(item["key"], "delta/cell0/vision/items");
        assert_eq!(
            item["encoding"], "application/json;delta.DetectedItem;v=1",
            "{item}"
        );
        let m = &item["message"];
        assert_eq!(m["id"], id, "{m}");
        assert_eq!(
            (&m["conveyor"], &m["camera"]),
            (&conveyor.into(), &camera.into()),
            "{m}"
        );
        assert_eq!(m["along_m"].as_f64(), Some(along), "{m}");
        assert_eq!(m["across_m"].as_f64(), Some(across), "{m}");
        assert_eq!(m["height_m"].as_f64(), Some(height), "{m}");
        assert_eq!(m["has_yaw"], yaw.is_some(), "{m}");
        assert_eq!(m["yaw_rad"].as_f64(), Some(yaw.unwrap_or(0.0)), "{m}");
        assert_eq!(m["latched_count"], count, "{m}");
        assert_eq!(m["header"]["cycle"], 0, "no I/O state seen: {m}");
        assert_eq!(m["header"]["epoch"], items[0]["message"]["header"]["epoch"]);
    }
    // The cell's logger recorded them, and the standard Python reader reads the file.
    signal(&logger, libc::SIGINT);
    assert!(logger.wait().unwrap().success(), "the logger stops cleanly");
    let logged: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("delta-logger.json")).unwrap()).unwrap();
    let a = &logged["channels"]["delta/cell0/vision/items"];
    assert_eq!(
        (&a["received"], &a["missing_cycles"], &a["gaps"]),
        (&3.into(), &0.into(), &0.into()),
        "{a}"
    );
    match read_mcap(&python, &log_file) {
        PythonRead::Read { counts, .. } => {
            assert_eq!(
                counts.get("/delta/cell0/vision/items"),
                Some(&3),
                "{counts:?}"
            )
        }
        PythonRead::Refused(e) => {
            panic!("the Python mcap reader refused {}: {e}", log_file.display())
        }
    }
}
