//! Pick-and-place jobs in a running cell: the shipped 25/305/25 job tracked to its stations in
//! lockstep, and a hand-over from one job to another while the robot moves.

use delta_integration_tests::{
    Sandbox, bin_dir, one_cell, read_json, read_torque_trace, run_report, workspace_root,
};
use delta_protocol::ControllerMode;
use std::process::Command;
use std::time::Duration;

fn job(name: &str) -> String {
    workspace_root()
        .join("config/jobs")
        .join(name)
        .display()
        .to_string()
}

fn max_step(series: &[[f64; 3]]) -> f64 {
    series
        .windows(2)
        .flat_map(|w| (0..3).map(move |j| (w[1][j] - w[0][j]).abs()))
        .fold(0.0, f64::max)
}

fn torques(path: &std::path::Path) -> Vec<[f64; 3]> {
    read_torque_trace(path)
        .into_iter()
        .map(|(_, t)| t)
        .collect()
}

/// A lockstep run of `job_file` under `deltactl run --json`: its report and torque series.
fn lockstep_job(
    sandbox: &Sandbox,
    job_file: &str,
    duration_s: &str,
) -> (serde_json::Value, Vec<[f64; 3]>) {
    let out = sandbox.deltactl_run(&[
        "--job",
        job_file,
        "--clock",
        "lockstep",
        "--controller",
        "abf-ntsmc",
        "--scenario",
        "paper",
        "--duration",
        duration_s,
        "--no-log",
        "--json",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "deltactl run --job {job_file}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    (report, torques(&sandbox.out.join("torque.csv")))
}

#[test]
fn the_adept_job_reaches_every_station_within_five_hundredths_of_a_millimetre_without_saturating() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("job-adept");
    let (r, tau) = lockstep_job(&sandbox, &job("adept-25-305-25.toml"), "6");
    let j = &r["job"];
    assert_eq!(j["name"], "adept-25-305-25", "{r}");
    assert!(j["cycles_completed"].as_u64().unwrap() >= 5, "{j}");
    assert_eq!(j["stations"], serde_json::json!(["pick", "place"]));
    for (i, e) in j["station_error_mm"].as_array().unwrap().iter().enumerate() {
        let e = e
            .as_f64()
            .unwrap_or_else(|| panic!("station {i} never reached: {j}"));
        assert!(e <= 0.05, "station {i}: {e} mm at arrival: {j}");
    }
    // The measured cycle time is the plan's (the stream is followed cycle by cycle).
    let plan = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(sandbox.config())
        .args(["plan", "--job", &job("adept-25-305-25.toml"), "--json"])
        .output()
        .unwrap();
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let planned = plan["cycle_time_s"].as_f64().unwrap();
    let measured = j["cycle_time_s"].as_f64().unwrap();
    assert!(
        (measured - planned).abs() <= 0.0005 + 1e-9,
        "{measured} vs {planned}"
    );
    let limit = delta_integration_tests::shipped_config()
        .cell
        .torque_limit_nm;
    let peak = tau.iter().flatten().fold(0.0f64, |m, t| m.max(t.abs()));
    assert!(peak < limit, "the torque saturated: {peak} N·m");
    assert_eq!(r["faults"], serde_json::json!([]), "{r}");
}

#[test]
fn a_swap_to_another_job_while_the_robot_moves_holds_no_cycle_and_steps_the_torque_no_more_than_either_job()
 {
    let _cell = one_cell();
    let (_, alone_a) = lockstep_job(&Sandbox::new("job-a"), &job("adept-25-305-25.toml"), "6");
    let (_, alone_b) = lockstep_job(&Sandbox::new("job-b"), &job("four-heights.toml"), "6");

    let sandbox = Sandbox::new("job-swap");
    let summary = sandbox.out.join("ctrl.json");
    let trace = sandbox.out.join("torque.csv");
    let a = job("adept-25-305-25.toml");
    let mut status = sandbox.controller_status();
    let mut controller = sandbox.spawn(
        "delta-controller",
        &[
            "--clock",
            "lockstep",
            "--summary",
            summary.to_str().unwrap(),
            "--trace",
            trace.to_str().unwrap(),
        ],
    );
    let mut planner = sandbox.spawn("delta-planner", &["--job", &a]);
    let mut io = sandbox.spawn(
        "delta-sim-io",
        &["--clock", "lockstep", "--duration", "30", "--job", &a],
    );
    // The hand-over is of a running job: swap once the controller tracks the first planner's.
    status.wait_for("tracking", Duration::from_secs(20), |s| {
        s.mode == ControllerMode::Tracking as u8
    });
    let (swap, successor) = sandbox.swap_planner(&["--job", &job("four-heights.toml")]);
    let swapped = String::from_utf8_lossy(&swap.stdout).into_owned();
    let io_status = io.wait().unwrap();
    let ctrl_status = controller.wait().unwrap();
    let _ = planner.wait();
    if let Some(pid) = successor {
        let _ = Command::new("kill").arg("-TERM").arg(pid).status();
    }
    // The successor writes where it took over and how long its transition is when it ends.
    let successor_summary = sandbox.out.join("successor.json");
    let waited = std::time::Instant::now();
    while !successor_summary.is_file() && waited.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = read_json(&successor_summary);
    assert_eq!(s["start"], "take-over", "{s}");
    assert!(
        swap.status.success(),
        "swap-planner: {swapped}{}",
        String::from_utf8_lossy(&swap.stderr)
    );
    assert!(io_status.success() && ctrl_status.success());
    let c = read_json(&summary);
    assert_eq!(c["handovers"], 1, "{c}");
    assert_eq!(c["hold_cycles"], 0, "no hold cycle at all: {c}");
    assert_eq!(c["fault"], serde_json::Value::Null, "{c}");
    // Across the swap: from the last cycle of the old job to the new job's start, the transition.
    let (takeover, origin) = (
        s["first_cycle"].as_u64().unwrap(),
        s["origin"].as_u64().unwrap(),
    );
    assert!(origin > takeover, "{s}");
    let swap_window: Vec<[f64; 3]> = read_torque_trace(&trace)
        .into_iter()
        .filter(|(k, _)| (takeover - 1..=origin).contains(k))
        .map(|(_, t)| t)
        .collect();
    assert_eq!(
        swap_window.len() as u64,
        origin - takeover + 2,
        "every cycle computed"
    );
    let across = max_step(&swap_window);
    let within = max_step(&alone_a).max(max_step(&alone_b));
    assert!(
        across <= within,
        "largest torque step {across} N·m across the swap, {within} N·m within either job alone"
    );
}

#[test]
fn the_run_report_names_every_job_it_ran_in_order_and_the_swap_between_them() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("job-swap-report");
    let run = sandbox.spawn_deltactl_run(&[
        "--job",
        &job("adept-25-305-25.toml"),
        "--duration",
        "10",
        "--no-log",
    ]);
    let mut status = sandbox.controller_status();
    // Two seconds of the first job (at 2 kHz) before the swap: a few of its 0.9 s round trips,
    // and the rest of the run for the second job's 2 s ones.
    status.wait_for(
        "the first job's round trips",
        Duration::from_secs(30),
        |s| s.mode == ControllerMode::Tracking as u8 && s.header.cycle > 4000,
    );
    let (swap, _) = sandbox.swap_planner(&["--job", &job("four-heights.toml")]);
    assert!(
        swap.status.success(),
        "swap-planner: {}{}",
        String::from_utf8_lossy(&swap.stdout),
        String::from_utf8_lossy(&swap.stderr)
    );
    let (code, r) = run_report(run);
    assert_eq!(code, Some(0), "{r}");

    let jobs = r["jobs"]
        .as_array()
        .unwrap_or_else(|| panic!("no jobs: {r}"));
    let names: Vec<&str> = jobs.iter().filter_map(|j| j["name"].as_str()).collect();
    assert_eq!(names, ["adept-25-305-25", "four-heights"], "{r}");
    assert_eq!(r["job"], jobs[0], "`job` is the first job: {r}");
    for j in jobs {
        assert!(j["cycles_completed"].as_u64().unwrap() >= 1, "{j}");
        assert!(
            j["cycle_time_s"].as_f64().is_some_and(f64::is_finite),
            "{j}"
        );
        let errors = j["station_error_mm"].as_array().unwrap();
        assert_eq!(errors.len(), j["stations"].as_array().unwrap().len(), "{j}");
        for e in errors {
            assert!(e.as_f64().is_some_and(|e| e.is_finite() && e >= 0.0), "{j}");
        }
    }
    assert_eq!(jobs[1]["stations"].as_array().unwrap().len(), 4, "{r}");

    let swaps = r["swaps"]
        .as_array()
        .unwrap_or_else(|| panic!("no swaps: {r}"));
    assert_eq!(swaps.len(), 1, "{r}");
    let s = &swaps[0];
    assert_eq!(s["to"], "job:four-heights", "{s}");
    assert_eq!(s["start"], "take-over", "{s}");
    assert!(s["cycle"].as_u64().unwrap() > 4000, "{s}");
    assert!(
        s["transition_s"]
            .as_f64()
            .is_some_and(|t| t.is_finite() && t > 0.0),
        "{s}"
    );
    assert!(
        s["max_torque_step_nm"]
            .as_f64()
            .is_some_and(|t| t.is_finite() && t >= 0.0),
        "{s}"
    );
}
