//! `deltactl plan` as a user runs it: the JSON keys, the exit codes, the violations in words.

use std::path::PathBuf;
use std::process::{Command, Output};

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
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

/// A job file of the test's own, removed when dropped.
struct TempJob(PathBuf);

impl Drop for TempJob {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
        if let Some(dir) = self.0.parent() {
            // Removed by the last test to finish with it.
            let _ = std::fs::remove_dir(dir);
        }
    }
}

/// A copy of the adept job with one edit, in a file of its own.
fn edited_job(name: &str, from: &str, to: &str) -> TempJob {
    let text =
        std::fs::read_to_string(workspace_root().join("config/jobs/adept-25-305-25.toml")).unwrap();
    assert_eq!(text.matches(from).count(), 1, "{from:?}");
    let dir = std::env::temp_dir().join(format!("deltactl-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text.replace(from, to)).unwrap();
    TempJob(path)
}

const KEYS: [&str; 12] = [
    "feasible",
    "cycle_time_s",
    "cycles_per_min",
    "peak_torque_nm",
    "torque_limit_nm",
    "peak_tcp_speed_mps",
    "peak_tcp_accel_mps2",
    "min_mu_II",
    "max_cond_J",
    "baseline_cycle_time_s",
    "bound_cycle_time_s",
    "violations",
];

#[test]
fn a_feasible_job_reports_exactly_the_documented_keys() {
    let out = deltactl(&[
        "plan",
        "--job",
        "config/jobs/adept-25-305-25.toml",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut want = KEYS.to_vec();
    want.sort_unstable();
    assert_eq!(keys, want);
    assert_eq!(v["feasible"], true);
    assert_eq!(v["violations"].as_array().unwrap().len(), 0);
    let cycle = v["cycle_time_s"].as_f64().unwrap();
    assert!((v["cycles_per_min"].as_f64().unwrap() - 60.0 / cycle).abs() < 1e-9);
    let bound = v["bound_cycle_time_s"].as_f64().unwrap();
    let baseline = v["baseline_cycle_time_s"].as_f64().unwrap();
    assert!(
        bound < cycle && cycle < baseline,
        "{bound} {cycle} {baseline}"
    );
    assert_eq!(v["torque_limit_nm"].as_f64(), Some(80.0));
    for t in v["peak_torque_nm"].as_array().unwrap() {
        assert!(t.as_f64().unwrap() <= 80.0 * (1.0 + 1e-9));
    }
    assert!(v["peak_tcp_speed_mps"].as_f64().unwrap() <= 4.0);
    assert!(v["peak_tcp_accel_mps2"].as_f64().unwrap() <= 50.0);
    assert!(v["min_mu_II"].as_f64().unwrap() >= 0.05);
    assert!(v["max_cond_J"].as_f64().unwrap() <= 100.0);

    // Without the jerk limit: faster, same bound; a heavier payload: slower.
    let free = json(&deltactl(&[
        "plan",
        "--job",
        "config/jobs/adept-25-305-25.toml",
        "--json",
        "--no-jerk-limit",
    ]));
    assert!(free["cycle_time_s"].as_f64().unwrap() < cycle);
    assert_eq!(free["bound_cycle_time_s"], v["bound_cycle_time_s"]);
    let heavy = json(&deltactl(&[
        "plan",
        "--job",
        "config/jobs/adept-25-305-25.toml",
        "--json",
        "--payload-kg",
        "2",
    ]));
    assert!(heavy["cycle_time_s"].as_f64().unwrap() > cycle);
}

#[test]
fn the_text_table_names_each_figure() {
    let out = deltactl(&["plan", "--job", "config/jobs/four-heights.toml"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for label in [
        "feasible",
        "cycle time",
        "cycles per minute",
        "trapezoidal baseline",
        "bound (no jerk limit)",
        "peak |torque| per joint",
        "peak TCP jerk",
    ] {
        assert!(text.contains(label), "{label}: {text}");
    }
}

#[test]
fn an_infeasible_job_exits_2_and_lists_each_violation() {
    let job = edited_job("weak", "torque_fraction = 0.8 ", "torque_fraction = 0.1 ");
    let path = job.0.to_str().unwrap();
    let out = deltactl(&["plan", "--job", path]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("the job cannot be done (6 violations)"),
        "{stderr}"
    );
    assert!(
        stderr.contains(
            "  segment pick -> place: joint 1 torque at rest [N·m] -21.6677 (allowed: |τ| <= 10)"
        ),
        "{stderr}"
    );
    let v = json(&deltactl(&["plan", "--job", path, "--json"]));
    assert_eq!(v["feasible"], false);
    assert!(v["cycle_time_s"].is_null());
    let violations = v["violations"].as_array().unwrap();
    assert_eq!(violations.len(), 6);
    assert_eq!(violations[0]["segment"], "pick -> place");
    assert_eq!(violations[0]["limit"], "joint 1 torque at rest [N·m]");
    assert_eq!(violations[0]["allowed"], "|τ| <= 10");
    assert!(violations[0]["value"].as_f64().unwrap() < -10.0);
    assert!(violations[0].get("station").is_none());
}

#[test]
fn an_unreachable_station_exits_2_naming_it() {
    let path = edited_job(
        "far",
        "xyz_m = [0.1525, 0.0, -1.0]",
        "xyz_m = [0.9, 0.0, -1.0]",
    );
    let out = deltactl(&["plan", "--job", path.0.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("job.stations[1]: station \"place\" at [0.9, 0, -1] m is unreachable"),
        "{stderr}"
    );
    let v = json(&out);
    assert_eq!(v["feasible"], false);
    assert_eq!(v["violations"][0]["station"], "place");
    assert_eq!(v["violations"][0]["limit"], "reach");
}

#[test]
fn a_bad_file_fails_with_the_key_and_exit_1() {
    let job = edited_job("typo", "lift_m = 0.025 ", "lift_m = -0.025 ");
    let out = deltactl(&["plan", "--job", job.0.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(": job.lift_m = -0.025 is out of range (allowed: 0 < lift_m <= 0.5)"),
        "{stderr}"
    );
    let out = deltactl(&["plan", "--job", "config/jobs/no-such-job.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read the job file"));
}

#[test]
fn a_conveyor_job_runs_the_simulated_line_and_accounts_for_every_item() {
    let job = "config/jobs/conveyor.toml";
    let run = |extra: &[&str]| {
        let mut args = vec!["plan", "--job", job, "--json", "--duration", "30"];
        args.extend_from_slice(extra);
        let out = deltactl(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        json(&out)
    };
    let within = run(&["--items-per-min", "20"]);
    let n = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k}: {v}"));
    for v in [&within, &run(&["--items-per-min", "200", "--seed", "3"])] {
        assert_eq!(
            n(v, "items_seen"),
            n(v, "items_picked") + n(v, "items_passed") + n(v, "items_pending"),
            "{v}"
        );
    }
    assert_eq!(n(&within, "items_passed"), 0, "{within}");
    assert!(n(&within, "items_picked") >= 8, "{within}");
    // The same seed is the same line.
    assert_eq!(within, run(&["--items-per-min", "20"]));

    let out = deltactl(&["plan", "--job", job, "--items-per-min", "5000"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cameras[0].sim.items_per_min = 5000") && err.contains("config/delta-rt.toml"),
        "{err}"
    );
    let out = deltactl(&[
        "plan",
        "--job",
        "config/jobs/adept-25-305-25.toml",
        "--items-per-min",
        "5",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("only for a conveyor job"));
}
