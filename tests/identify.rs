//! `deltactl identify` end to end: the excitation job written by `--excite`, run by a lockstep
//! cell on the `identify` plant with the logger on, identified from the MCAP files, and the
//! identified model loaded by the configuration (`[robot] model_file`) and run by a lockstep cell.
//! Needs the lab's binary (`cargo build --release -p delta-lab`) next to deltactl.

use delta_integration_tests::{Sandbox, bin_dir, one_cell, run_report, shipped_config};
use delta_robot::dynamics::LumpedParams;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn deltactl(config: &Path, args: &[&str]) -> Output {
    Command::new(bin_dir().join("deltactl"))
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .arg("--config")
        .arg(config)
        .args(args)
        .output()
        .expect("deltactl runs")
}

fn ok(what: &str, out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{what}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            found.extend(mcap_files(&path));
        } else if path.extension().is_some_and(|e| e == "mcap") {
            found.push(path);
        }
    }
    found.sort();
    found
}

fn value(report: &Value, key: &str) -> f64 {
    report["parameters"][key]["value"].as_f64().unwrap()
}

#[test]
fn an_excitation_run_is_identified_and_its_model_runs_a_lockstep_cell() {
    let _cell = one_cell();
    let sandbox = Sandbox::new("identify");
    let job = sandbox.out.join("excite.toml");
    let job_arg = job.display().to_string();
    ok(
        "identify --excite",
        &deltactl(
            sandbox.config(),
            &["identify", "--excite", "--out", &job_arg],
        ),
    );
    let run = sandbox.deltactl_run(&[
        "--job",
        &job_arg,
        "--clock",
        "lockstep",
        "--scenario",
        "identify",
        "--duration",
        "21",
        "--json",
    ]);
    ok("deltactl run --job excite.toml", &run);
    let logs = mcap_files(&sandbox.out);
    assert!(
        !logs.is_empty(),
        "no MCAP file under {}",
        sandbox.out.display()
    );
    let model_dir = sandbox.out.join("model");
    let mut args = vec!["identify".to_string()];
    args.extend(logs.iter().map(|p| p.display().to_string()));
    args.extend([
        "--out".into(),
        model_dir.display().to_string(),
        "--json".into(),
    ]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let stdout = ok("identify LOGS", &deltactl(sandbox.config(), &args));
    let report: Value = serde_json::from_str(stdout.trim()).unwrap();
    let cell = shipped_config();
    let knobs = *cell.scenario("identify").unwrap();
    let truth = LumpedParams::new(
        &cell.robot.geometry,
        &knobs.true_mass(&cell.robot.mass),
        knobs.extra_payload_kg,
    );
    for (key, want) in [
        ("platform_mass_kg", truth.m_p),
        ("arm_inertia_kgm2", truth.i_arm),
        ("arm_static_moment_kgm", truth.k_arm),
    ] {
        let got = value(&report, key);
        assert!(
            (got - want).abs() < 0.03 * want,
            "{key}: {got} against {want}"
        );
        assert!(report["parameters"][key]["std"].as_f64().unwrap() >= 0.0);
    }
    for j in 0..3 {
        let coulomb = report["parameters"]["coulomb_friction_nm"][j]["value"]
            .as_f64()
            .unwrap();
        let viscous = report["parameters"]["viscous_friction_nms_per_rad"][j]["value"]
            .as_f64()
            .unwrap();
        assert!((coulomb - 3.0).abs() < 0.3, "joint {j}: F_c {coulomb}");
        assert!((viscous - 2.0).abs() < 0.2, "joint {j}: F_v {viscous}");
    }
    assert!(report["condition_number"].as_f64().unwrap() <= 200.0);
    assert_eq!(report["residual_rms_nm"].as_array().unwrap().len(), 3);
    let model_file = PathBuf::from(report["model_file"].as_str().unwrap());
    assert!(model_file.is_file());
    assert!(model_dir.join("torque.png").is_file());

    // The configuration takes the model, and a lockstep cell runs on it.
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    let with_model = text.replacen(
        "[robot.geometry]",
        &format!(
            "[robot]\nmodel_file = {:?}\n\n[robot.geometry]",
            model_file.display().to_string()
        ),
        1,
    );
    let identified = sandbox.out.join("identified.toml");
    std::fs::write(&identified, with_model).unwrap();
    let loaded = delta_config::CellConfig::load(&identified).unwrap();
    assert_eq!(
        loaded.model(0.0).lumped().m_p,
        value(&report, "platform_mass_kg")
    );
    let mut run = Command::new(bin_dir().join("deltactl"));
    run.env("DELTA_RT_BIN_DIR", bin_dir())
        .arg("--config")
        .arg(&identified)
        .args([
            "run",
            "--clock",
            "lockstep",
            "--scenario",
            "identify",
            "--duration",
            "2",
        ])
        .args(["--no-log", "--json", "--out"])
        .arg(sandbox.out.join("on-model"))
        .args(sandbox.ipc_args());
    let stdout = ok("run on the identified model", &run.output().unwrap());
    let report: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(
        report["faults"].as_array().map(Vec::len),
        Some(0),
        "{report}"
    );

    // A log too short to identify from is refused, by its reason.
    let short = sandbox.out.join("short");
    std::fs::create_dir_all(&short).unwrap();
    let child = sandbox.spawn_deltactl_run_in(
        &short,
        &[
            "--job",
            &job_arg,
            "--clock",
            "lockstep",
            "--scenario",
            "identify",
            "--duration",
            "1",
        ],
    );
    let (code, _) = run_report(child);
    assert_eq!(code, Some(0), "a 1 s run");
    let mut args = vec!["identify".to_string()];
    args.extend(mcap_files(&short).iter().map(|p| p.display().to_string()));
    args.extend(["--out".into(), short.join("model").display().to_string()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = deltactl(sandbox.config(), &args);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("too short"), "{stderr}");
}
