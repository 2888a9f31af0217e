//! Processes killed with SIGKILL leave their iceoryx2 nodes behind. `deltactl status` removes
//! them, says which it removed (by role for a node of the cell), and lists them no more; a node
//! whose details file went with a kill during its own removal is removed in the cell's iceoryx2
//! world too, without iceoryx2's warning about a missing config file.

use delta_integration_tests::{Sandbox, bin_dir};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// How long a spawned observer may take to show up as a node.
const APPEAR: Duration = Duration::from_secs(20);

/// The sandbox's nodes as the test process sees them, without creating a node of its own (a
/// node's creation removes dead nodes).
fn nodes(sandbox: &Sandbox) -> Vec<delta_service::NodeEntry> {
    let ipc = delta_protocol::ipc_config(&sandbox.root, &sandbox.prefix).unwrap();
    delta_service::list_nodes(&ipc).unwrap()
}

/// Starts `n` monitors of the sandbox's cell and waits until each one's node is alive.
fn observers(sandbox: &Sandbox, n: usize) -> Vec<std::process::Child> {
    let children: Vec<_> = (0..n)
        .map(|_| sandbox.spawn("delta-monitor", &["--json", "--interval", "0.5"]))
        .collect();
    let pids: Vec<i32> = children.iter().map(|c| c.id() as i32).collect();
    let start = Instant::now();
    while !pids.iter().all(|p| {
        nodes(sandbox)
            .iter()
            .any(|e| e.pid == *p && e.state == delta_service::NodeLiveness::Alive)
    }) {
        assert!(
            start.elapsed() < APPEAR,
            "the monitors' nodes did not appear"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    children
}

/// SIGKILLs each child and reaps it: its node stays behind, dead.
fn kill(children: Vec<std::process::Child>) -> Vec<i32> {
    children
        .into_iter()
        .map(|mut c| {
            c.kill().unwrap();
            c.wait().unwrap();
            c.id() as i32
        })
        .collect()
}

/// Removes one dead node's details file, as a kill while iceoryx2 removed that node leaves it:
/// iceoryx2 then knows neither its name nor its configuration.
fn drop_one_details_file(sandbox: &Sandbox) {
    let nodes_dir = sandbox.root.join("nodes");
    let details = std::fs::read_dir(&nodes_dir)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| e.path().join(format!("{}node.details", sandbox.prefix)))
        .find(|p| p.is_file())
        .expect("a node details file");
    std::fs::remove_file(details).unwrap();
}

fn status(sandbox: &Sandbox) -> (Value, String) {
    let out: Output = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(sandbox.config())
        .args(["status", "--json"])
        .args(sandbox.ipc_args())
        .env_remove(delta_rt_support::log::LOG_FILTER_ENV)
        .env_remove("IOX2_LOG_LEVEL")
        .output()
        .expect("deltactl status runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "deltactl status: {stderr}");
    let report = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)));
    (report, stderr)
}

fn pids(list: &Value) -> Vec<i32> {
    let mut p: Vec<i32> = list
        .as_array()
        .expect("a list")
        .iter()
        .map(|e| e["pid"].as_i64().unwrap() as i32)
        .collect();
    p.sort();
    p
}

#[test]
fn status_removes_the_nodes_of_killed_processes_and_names_them_by_role() {
    let sandbox = Sandbox::new("stale-nodes");
    let mut killed = kill(observers(&sandbox, 2));
    killed.sort();
    drop_one_details_file(&sandbox);
    let dead: Vec<i32> = nodes(&sandbox)
        .iter()
        .filter(|n| n.state == delta_service::NodeLiveness::Dead)
        .map(|n| n.pid)
        .collect();
    assert_eq!(dead.len(), 2, "both killed monitors left a dead node");

    let (report, _) = status(&sandbox);
    assert_eq!(pids(&report["removed"]), killed, "{report}");
    let removed = report["removed"].as_array().unwrap();
    assert!(removed.iter().all(|r| r["failure"].is_null()), "{report}");
    let roles: Vec<&Value> = removed.iter().map(|r| &r["role"]).collect();
    assert!(roles.contains(&&Value::from("monitor")), "{report}");
    assert!(
        roles.contains(&&Value::Null),
        "the one without details has no name: {report}"
    );
    let listed = pids(&report["processes"]);
    assert!(killed.iter().all(|p| !listed.contains(p)), "{report}");

    // Gone for good: the next status has nothing to remove, and iceoryx2 lists nothing dead.
    let (again, _) = status(&sandbox);
    assert_eq!(pids(&again["removed"]), Vec::<i32>::new(), "{again}");
    assert!(
        nodes(&sandbox).iter().all(|n| !killed.contains(&n.pid)),
        "{:?}",
        nodes(&sandbox)
    );
    assert!(Path::new(&sandbox.root).join("nodes").is_dir());
}

#[test]
fn an_observer_prints_no_iceoryx2_config_warning() {
    let sandbox = Sandbox::new("no-config-warning");
    kill(observers(&sandbox, 1));
    // The dead node iceoryx2 cleans up with its global configuration.
    drop_one_details_file(&sandbox);
    let (report, stderr) = status(&sandbox);
    assert!(
        !stderr.contains("No config file was loaded"),
        "deltactl status warned about iceoryx2's config file:\n{stderr}"
    );
    assert_eq!(
        report["removed"].as_array().map(Vec::len),
        Some(1),
        "{report}"
    );
}
