//! `deltactl model` as a user runs it: the real binary, the shipped config.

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

#[test]
fn home_pose_json_matches_spec() {
    let out = deltactl(&["model", "--xyz", "0,0,-1", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for key in [
        "q", "xyz", "J", "Jdot", "M", "C_qdot", "G", "mu_I", "mu_II", "cond_J",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    let num = |x: &serde_json::Value| x.as_f64().unwrap();
    for i in 0..3 {
        assert!((num(&v["q"][i]) - 0.325430).abs() < 5e-7);
        assert!((num(&v["G"][i]) + 18.45).abs() < 5e-3);
        assert!((num(&v["M"][i][i]) - 2.066).abs() < 5e-4);
        assert_eq!(num(&v["C_qdot"][i]), 0.0);
    }
    assert!((num(&v["M"][0][1]) + 0.332).abs() < 5e-4);
    let j_spec = [
        [-0.47044, 0.23522, 0.23522],
        [0.0, -0.40741, 0.40741],
        [-0.16383; 3],
    ];
    for (r, row) in j_spec.iter().enumerate() {
        for (c, want) in row.iter().enumerate() {
            assert!((num(&v["J"][r][c]) - want).abs() < 5e-6, "J[{r}][{c}]");
        }
    }
}

#[test]
fn forward_kinematics_from_q_and_rates() {
    let out = deltactl(&[
        "model",
        "--q",
        "0.325430,0.325430,0.325430",
        "--qdot",
        "1,-1,0.5",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["xyz"][2].as_f64().unwrap() + 1.0).abs() < 1e-5);
    assert!(v["C_qdot"][0].as_f64().unwrap() != 0.0);
}

#[test]
fn table_output_is_readable() {
    let out = deltactl(&["model", "--xyz", "0,0,-1"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("joint angles q") && text.contains("0.325430") && text.contains("rad"));
}

#[test]
fn unreachable_point_exits_2_with_reason() {
    let out = deltactl(&["model", "--xyz", "0,0,-3"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "one-line reason: {err}");
    assert!(
        err.contains("--xyz 0,0,-3") && err.contains("out of reach"),
        "{err}"
    );
}

#[test]
fn non_assemblable_q_exits_2_with_reason() {
    let out = deltactl(&["model", "--q", "3,0,0"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("--q 3,0,0") && err.contains("cannot be assembled"),
        "{err}"
    );
}

#[test]
fn malformed_input_is_rejected_with_the_field() {
    let out = deltactl(&["model", "--xyz", "0,0"]);
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("--xyz") && err.contains("three"), "{err}");
}

#[test]
fn bad_config_names_the_file_and_fails() {
    let dir = std::env::temp_dir().join(format!("deltactl-bad-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(workspace_root().join("config/delta-rt.toml")).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        good.replacen("upper_arm_m = 0.42", "upper_arm_m = -0.42", 1),
    )
    .unwrap();
    let out = deltactl(&[
        "--config",
        bad.to_str().unwrap(),
        "model",
        "--xyz",
        "0,0,-1",
    ]);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("bad.toml") && err.contains("upper_arm_m") && err.contains("-0.42"),
        "{err}"
    );
}
