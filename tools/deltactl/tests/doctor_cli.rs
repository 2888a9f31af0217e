//! `deltactl doctor` as a user runs it, on the fixture trees of `shared/doctor/tests/fixtures`
//! (`--root`), always with `--no-latency`: nothing here is timed. The limits, capabilities and
//! /dev/shm space come from this machine, so only what the fixtures decide is asserted exactly.

use std::path::PathBuf;
use std::process::{Command, Output};

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixture(case: &str) -> String {
    workspace_root()
        .join("shared/doctor/tests/fixtures")
        .join(case)
        .display()
        .to_string()
}

fn deltactl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deltactl"))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("deltactl runs")
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "not one JSON object ({e}): {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn check<'a>(v: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("no check {name}"))
}

#[test]
fn json_has_one_entry_per_check_and_the_exit_code_is_the_verdict() {
    let root = fixture("stock");
    let out = deltactl(&[
        "doctor",
        "--json",
        "--no-latency",
        "--root",
        &root,
        "--interface",
        "enp3s0",
    ]);
    let v = json(&out);
    let names: Vec<&str> = v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "kernel",
            "sched-fifo",
            "memlock",
            "cpu-cores",
            "core-isolation",
            "cpu-governor",
            "smt",
            "irq-affinity",
            "rt-throttling",
            "dev-shm",
            "ipc-root",
            "nic-link",
            "nic-cap-net-raw",
            "nic-coalescing",
            "wake-latency"
        ]
    );
    for c in v["checks"].as_array().unwrap() {
        for key in ["name", "verdict", "measured", "expected", "fix"] {
            assert!(c.get(key).is_some(), "{} lacks {key}", c["name"]);
        }
    }
    // The fixture's NIC is down: unfit, exit 2, whatever this machine's limits are.
    assert_eq!(check(&v, "nic-link")["verdict"], "unfit");
    assert_eq!(check(&v, "kernel")["verdict"], "degraded");
    assert_eq!(check(&v, "smt")["verdict"], "degraded");
    assert_eq!(v["verdict"], "unfit");
    assert_eq!(v["exit_code"], 2);
    assert_eq!(out.status.code(), Some(2));
    let lat = check(&v, "wake-latency");
    assert_eq!(lat["verdict"], "ok");
    assert_eq!(lat["measured"], "not measured: --no-latency");
}

#[test]
fn exit_code_follows_the_json_verdict_on_every_fixture() {
    for case in ["tuned", "stock", "vm", "broken"] {
        let root = fixture(case);
        let out = deltactl(&["doctor", "--json", "--no-latency", "--root", &root]);
        let v = json(&out);
        let code = match v["verdict"].as_str().unwrap() {
            "ok" => 0,
            "degraded" => 1,
            "unfit" => 2,
            other => panic!("verdict {other}"),
        };
        assert_eq!(out.status.code(), Some(code), "{case}");
        assert_eq!(v["exit_code"], code, "{case}");
        // Without --interface the NIC is "not configured", never a failure.
        assert_eq!(check(&v, "nic-link")["verdict"], "ok", "{case}");
    }
}

#[test]
fn the_table_names_every_check_and_the_verdict() {
    let root = fixture("vm");
    let out = deltactl(&["doctor", "--no-latency", "--root", &root]);
    let text = String::from_utf8_lossy(&out.stdout);
    for name in ["kernel", "core-isolation", "irq-affinity", "wake-latency"] {
        assert!(text.contains(name), "{name} missing:\n{text}");
    }
    assert!(text.contains("fix: "), "{text}");
    assert!(text.lines().any(|l| l.starts_with("verdict: ")), "{text}");
    assert!(matches!(out.status.code(), Some(1 | 2)), "{text}");
}

#[test]
fn a_bad_latency_duration_names_the_flag_and_the_range() {
    let out = deltactl(&["doctor", "--latency-duration", "100"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--latency-duration 100") && err.contains("0.1 <= duration <= 60"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}
