//! Collision detection in a running cell: a lockstep `deltactl run` of the shipped job whose plant
//! is pushed on the platform stops with `Collision` naming the joint; the same job without the
//! push raises none.

use delta_integration_tests::{Sandbox, one_cell, workspace_root};

/// The impact's start [s] and the control period [s] of the shipped config.
const IMPACT_S: f64 = 1.0;
const PERIOD_S: f64 = 0.0005;

/// The sandbox's config with the collision observer on and a scenario `hit`: the `paper` plant,
/// pushed with 50 N along +x on the platform from [`IMPACT_S`] for 0.5 s.
fn with_hit_scenario(sandbox: &Sandbox) -> std::path::PathBuf {
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    let start = text.find("[scenarios.paper]").expect("a paper scenario");
    let end = start + text[start..].find("\n[").expect("a table after it");
    let hit = text[start..end]
        .replacen("[scenarios.paper]", "[scenarios.hit]", 1)
        .replacen(
            "collision_time_s = 0.0 ",
            &format!("collision_time_s = {IMPACT_S:?} "),
            1,
        )
        .replacen(
            "collision_force_n = [0.0, 0.0, 0.0]",
            "collision_force_n = [50.0, 0.0, 0.0]",
            1,
        )
        .replacen(
            "collision_duration_s = 0.0 ",
            "collision_duration_s = 0.5 ",
            1,
        );
    assert!(
        hit.contains("[50.0, 0.0, 0.0]") && hit.contains("= 0.5 "),
        "{hit}"
    );
    // The observer is off as shipped (the nominal model leaves a payload in its residual): on
    // here, on the nominal plant its model describes.
    let off = "enabled = false                # watch the residual";
    assert_eq!(
        text.matches(off).count(),
        1,
        "the shipped observer is off once"
    );
    let text = text.replacen(
        off,
        "enabled = true                 # watch the residual",
        1,
    );
    let path = sandbox.out.join("hit.toml");
    std::fs::write(&path, format!("{text}\n{hit}\n")).unwrap();
    path
}

/// `deltactl --config CONFIG run` of the shipped job in lockstep for 3 s on `scenario`: its
/// exit code and report.
fn run_job(
    sandbox: &Sandbox,
    config: &std::path::Path,
    scenario: &str,
) -> (Option<i32>, serde_json::Value) {
    let job = workspace_root().join("config/jobs/adept-25-305-25.toml");
    let out = std::process::Command::new(delta_integration_tests::bin_dir().join("deltactl"))
        .arg("--config")
        .arg(config)
        .arg("run")
        .args(["--job", job.to_str().unwrap()])
        .args(["--clock", "lockstep", "--controller", "abf-ntsmc"])
        .args([
            "--scenario",
            scenario,
            "--duration",
            "3",
            "--no-log",
            "--json",
        ])
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(sandbox.out.join(scenario))
        .env("DELTA_RT_BIN_DIR", delta_integration_tests::bin_dir())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!(
            "no report ({e}): {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.code(), report)
}

#[test]
fn a_push_on_the_platform_stops_the_cell_with_collision_and_a_clean_job_raises_none() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("collision");
    let config = with_hit_scenario(&sandbox);

    let (code, clean) = run_job(&sandbox, &config, "paper");
    assert_eq!(clean["faults"], serde_json::json!([]), "{clean}");
    assert_eq!(code, Some(0), "{clean}");
    assert!(
        clean["job"]["cycles_completed"].as_u64().unwrap() >= 2,
        "the job ran: {clean}"
    );

    let (code, hit) = run_job(&sandbox, &config, "hit");
    // Not a clean run: in lockstep the I/O clock then waits for a torque that never comes and
    // fails on its timeout (exit 1), the controller's stop named in `faults` all the same.
    assert_ne!(code, Some(0), "a run a fault stopped is not clean: {hit}");
    let faults: Vec<&str> = hit["faults"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    let collision = faults
        .iter()
        .find_map(|f| f.strip_prefix("controller: Collision at cycle "))
        .unwrap_or_else(|| panic!("the stop names Collision: {hit}"));
    // "N on joint J: value R, limit T". A push along +x loads joint 1 most (J's first row).
    let (cycle, rest) = collision.split_once(' ').unwrap();
    let cycle: u64 = cycle.parse().unwrap();
    assert!(rest.starts_with("on joint 1: value "), "{collision}");
    let impact = (IMPACT_S / PERIOD_S).round() as u64;
    assert!(cycle > impact, "not before the push: {collision}");
    // The lockstep cycles are the plant's time: detected within 10 ms of the impact.
    assert!(
        cycle <= impact + (0.010 / PERIOD_S) as u64,
        "detected {} ms after the impact: {collision}",
        (cycle - impact) as f64 * PERIOD_S * 1e3
    );
}
