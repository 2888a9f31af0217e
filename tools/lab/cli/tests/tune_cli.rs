//! `delta-lab tune` as a user runs it (and `deltactl tune` runs it): the real binary, the shipped
//! configuration, a tiny budget and short horizons (one generation, 1 s training runs, 0.5 s
//! checks) so that each test takes seconds. The emitted profile is appended to a copy of the
//! configuration and run by a lockstep cell, which must reproduce the offline simulation of the
//! same gains bit for bit.

use delta_control::ControllerKind;
use delta_integration_tests::Sandbox;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../..")
}

fn shipped_config() -> PathBuf {
    workspace_root().join("config/delta-rt.toml")
}

/// A directory under the system temp dir, removed when dropped (also when a test fails).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir =
            std::env::temp_dir().join(format!("delta-lab-tune-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        TempDir(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn delta_lab(config: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_delta-lab"))
        .arg("--config")
        .arg(config)
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("delta-lab runs")
}

/// A short tune of `law` into `out`: one generation of 1 s runs, 0.5 s checks.
fn tune(out: &Path, law: &str, budget: &str, extra: &[&str]) -> Output {
    let out = out.to_string_lossy().into_owned();
    let mut args = vec![
        "tune",
        "--controller",
        law,
        "--budget",
        budget,
        "--duration",
        "1",
        "--check-duration",
        "0.5",
        "--json",
        "--out",
        out.as_str(),
    ];
    args.extend_from_slice(extra);
    delta_lab(&shipped_config(), &args)
}

fn succeed(output: Output) -> Value {
    assert!(
        output.status.success(),
        "delta-lab tune failed: {}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("one JSON object on stdout")
}

fn refused(output: &Output) -> String {
    assert!(
        !output.status.success(),
        "accepted: {}",
        String::from_utf8_lossy(&output.stdout)
    );
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn a_tiny_budget_improves_on_its_start_and_is_deterministic_across_thread_counts() {
    let one = TempDir::new("det1");
    let two = TempDir::new("det2");
    // Two generations: the overload runs refuse most first steps away from `recommended`.
    let a = succeed(tune(
        one.path(),
        "abf-ntsmc",
        "22",
        &["--seed", "3", "--threads", "1"],
    ));
    let b = succeed(tune(
        two.path(),
        "abf-ntsmc",
        "22",
        &["--seed", "3", "--threads", "2"],
    ));
    let keys: Vec<&String> = a.as_object().unwrap().keys().collect();
    assert_eq!(
        keys,
        [
            "evaluations",
            "objective_after",
            "objective_before",
            "profile",
            "profile_file",
            "scenarios",
            "wall_s"
        ]
    );
    assert_eq!(a["profile"], "tuned-abf-ntsmc");
    assert_eq!(a["evaluations"], 22);
    let before = a["objective_before"].as_f64().unwrap();
    let after = a["objective_after"].as_f64().unwrap();
    assert!(after < before, "no improvement: {before:e} -> {after:e}");
    for key in [
        "objective_before",
        "objective_after",
        "scenarios",
        "evaluations",
    ] {
        assert_eq!(a[key], b[key], "{key} differs between 1 and 2 threads");
    }
    let scenarios = a["scenarios"].as_array().unwrap();
    let names: Vec<&str> = scenarios
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "paper",
            "robust",
            "payload-0kg",
            "payload-1kg",
            "mass+10%",
            "mass-10%",
            "disturbance"
        ]
    );
    for s in scenarios {
        for key in [
            "rms_error_rad_before",
            "rms_error_rad_after",
            "ci_before",
            "ci_after",
        ] {
            assert_eq!(s[key].as_array().map(Vec::len), Some(3), "{key}: {s}");
        }
    }
    let profile = |dir: &Path| std::fs::read_to_string(dir.join("profile.toml")).unwrap();
    assert_eq!(
        profile(one.path()),
        profile(two.path()),
        "profile.toml differs"
    );
    for file in ["REPORT.md", "convergence.png", "result.json"] {
        assert!(one.path().join(file).is_file(), "{file} missing");
    }
    let report = std::fs::read_to_string(one.path().join("REPORT.md")).unwrap();
    assert!(
        report.contains("## Hold-out") && report.contains("| job |"),
        "{report}"
    );
    assert!(
        report.contains("## Overload training runs")
            && report.contains("four-heights.toml on robust")
            && report.contains("four-heights.toml on mass+10%"),
        "{report}"
    );
    assert!(report.contains("![convergence](convergence.png)"));
}

/// `deltactl run --clock lockstep --profile NAME` on the shipped configuration plus the emitted
/// block: the cell's errors equal the offline simulation of the same gains to the bit, and
/// `delta-lab reproduce` takes the profile too.
#[test]
fn the_emitted_profile_loads_and_runs_in_a_lockstep_cell() {
    let out = TempDir::new("cell");
    let json = succeed(tune(out.path(), "abf-ntsmc", "22", &["--seed", "3"]));
    let name = json["profile"].as_str().unwrap().to_string();
    let block = std::fs::read_to_string(out.path().join("profile.toml")).unwrap();

    let sandbox = Sandbox::new("tune-profile");
    let mut config = std::fs::read_to_string(sandbox.config()).unwrap();
    config.push('\n');
    config.push_str(&block);
    std::fs::write(sandbox.config(), &config).unwrap();
    let cfg =
        delta_config::CellConfig::load(sandbox.config()).expect("the copy with the block loads");
    let gains = *cfg.profile(&name).unwrap();
    let shipped = delta_config::CellConfig::load(&shipped_config()).unwrap();
    let recommended = shipped.profile("recommended").unwrap();
    assert_ne!(
        gains.abf_ntsmc, recommended.abf_ntsmc,
        "the tuned law kept its start"
    );
    assert_eq!(
        gains.instsmc, recommended.instsmc,
        "the other laws are the start's"
    );

    let run = sandbox.deltactl_run(&[
        "--clock",
        "lockstep",
        "--controller",
        "abf-ntsmc",
        "--profile",
        &name,
        "--scenario",
        "robust",
        "--duration",
        "1",
        "--no-log",
        "--json",
    ]);
    assert!(
        run.status.success(),
        "deltactl run --profile {name}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report: Value = serde_json::from_slice(&run.stdout).expect("one JSON object");
    let setup = delta_sim::SimSetup {
        geometry: cfg.robot.geometry,
        mass: cfg.robot.mass,
        knobs: *cfg.scenario("robust").unwrap(),
        gains,
        controller: ControllerKind::AbfNtsmc,
        trajectory: *cfg.trajectory("door").unwrap(),
        period_s: cfg.cell.control_period_s,
        torque_limit_nm: cfg.cell.torque_limit_nm,
        duration_s: 1.0,
    };
    let offline = delta_sim::run(&setup, |_| {}).unwrap();
    for j in 0..3 {
        assert_eq!(
            report["rms_error_rad"][j].as_f64().unwrap(),
            offline.rms_error_rad[j],
            "joint {j}: the cell does not reproduce the offline run of the tuned gains"
        );
    }

    let reproduced = TempDir::new("reproduce");
    let r = delta_lab(
        sandbox.config(),
        &[
            "reproduce",
            "--profile",
            &name,
            "--scenario",
            "robust",
            "--path",
            "door",
            "--duration",
            "0.5",
            "--out",
            &reproduced.path().to_string_lossy(),
        ],
    );
    assert!(
        r.status.success(),
        "delta-lab reproduce --profile {name}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
}

#[test]
fn bad_budgets_seeds_and_threads_are_refused_with_the_range() {
    let out = TempDir::new("bad-args");
    for (args, expect) in [
        (
            vec!["--budget", "0"],
            "0 is out of range (allowed: an integer N with 1 <= N <= 100000",
        ),
        (vec!["--budget", "abc"], "'abc' is not an integer"),
        (vec!["--budget", "100001"], "100001 is out of range"),
        (
            vec!["--seed", "-1"],
            "'-1' is not a seed (allowed: an integer S with 0 <= S <= 18446744073709551615)",
        ),
        (
            vec!["--threads", "0"],
            "0 is out of range (allowed: an integer N with 1 <= N <= 256)",
        ),
        (
            vec!["--duration", "0"],
            "0 s is out of range (allowed: a number of seconds S with 0 < S <= 60)",
        ),
    ] {
        let mut all = vec!["tune", "--controller", "abf-ntsmc", "--out"];
        let dir = out.path().to_string_lossy().into_owned();
        all.push(&dir);
        all.extend(args.iter().copied());
        let e = refused(&delta_lab(&shipped_config(), &all));
        assert!(e.contains(expect), "{args:?}: {e}");
    }
    // Fewer evaluations than one generation of the law.
    let e = refused(&tune(out.path(), "abf-ntsmc", "10", &[]));
    assert!(
        e.contains("--budget 10: less than one generation of ABF-NTSMC")
            && e.contains("allowed: 11 <= N <= 100000"),
        "{e}"
    );
    // A profile name the configuration already defines.
    let e = refused(&tune(out.path(), "pid", "7", &["--name", "table1"]));
    assert!(
        e.contains("--name \"table1\"") && e.contains("allowed: a new name"),
        "{e}"
    );
    // A job the search trains on cannot be the hold-out job.
    let training_job = workspace_root().join("config/jobs/four-heights.toml");
    let training_job = training_job.to_string_lossy().into_owned();
    let e = refused(&tune(out.path(), "pid", "7", &["--job", &training_job]));
    assert!(
        e.contains("a job the search trains on") && e.contains("allowed: any other job file"),
        "{e}"
    );
    // A switching gain above the torque margin the planner leaves the controller.
    let bounds = out.path().join("above-margin.toml");
    std::fs::write(&bounds, "[abf_ntsmc]\nb_max = [1.0, 50.0]\n").unwrap();
    let bounds = bounds.to_string_lossy().into_owned();
    let e = refused(&tune(out.path(), "abf-ntsmc", "11", &["--bounds", &bounds]));
    assert!(
        e.contains("abf_ntsmc.b_max = [1, 50]")
            && e.contains("torque margin")
            && e.contains("allowed: hi <= 20"),
        "{e}"
    );
}

#[test]
fn bad_bounds_files_are_refused_naming_the_key_value_and_range() {
    let out = TempDir::new("bad-bounds");
    for (body, expect) in [
        (
            "[abf_ntsmc]\nk1 = [50.0, 5.0]\n",
            "abf_ntsmc.k1 = [50, 5]: allowed: two finite numbers with lo < hi",
        ),
        (
            "[abf_ntsmc]\nk1 = [0.0, 5.0]\n",
            "abf_ntsmc.k1 = [0, 5]: k1 is searched on a log scale; allowed: 0 < lo < hi",
        ),
        (
            "[abf_ntsmc]\nk1 = 5.0\n",
            "abf_ntsmc.k1 = 5.0: allowed: [lo, hi]",
        ),
        (
            "[abf_ntsmc]\nkp = [1.0, 5.0]\n",
            "abf_ntsmc.kp is not a searched coordinate of ABF-NTSMC; allowed: k1, h, chi1",
        ),
        (
            "[lqr]\nk = [1.0, 5.0]\n",
            "[lqr] is not a law; allowed: pid, fopid, instsmc, abf_ntsmc",
        ),
        (
            "[abf_ntsmc]\nalpha = [0.5, 1.5]\n",
            "profiles.bounds.abf_ntsmc.alpha = 1.5 is out of range (allowed: 0 < alpha < 1)",
        ),
        (
            "[abf_ntsmc]\nlayer_loop_gain = [0.1, 3.0]\n",
            "abf_ntsmc.layer_loop_gain bound 3 is out of range (allowed: 0 < layer_loop_gain < 2",
        ),
        (
            "[abf_ntsmc]\nb0_share = [0.0, 1.5]\n",
            "abf_ntsmc.b0_share bound 1.5 is out of range (allowed: 0 <= b0_share <= 1",
        ),
        ("[abf_ntsmc\n", "not a bounds file"),
    ] {
        let file = out.path().join("bounds.toml");
        std::fs::write(&file, body).unwrap();
        let e = refused(&tune(
            out.path(),
            "abf-ntsmc",
            "11",
            &["--bounds", &file.to_string_lossy()],
        ));
        assert!(e.contains(expect), "{body}: {e}");
    }
    let e = refused(&tune(
        out.path(),
        "abf-ntsmc",
        "11",
        &["--bounds", "/nonexistent/bounds.toml"],
    ));
    assert!(
        e.contains("--bounds /nonexistent/bounds.toml: cannot read the file"),
        "{e}"
    );
}
