//! The planner binary refuses bad input with the option, the value and what is allowed.

use std::process::Command;

#[test]
fn unknown_trajectory_lists_the_choices() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/delta-rt.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_delta-planner"))
        .args([
            "--config",
            config,
            "--trajectory",
            "zigzag",
            "--ipc-prefix",
            "plcli1_",
        ])
        .output()
        .expect("delta-planner runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("zigzag") && err.contains("door") && err.contains("circle"),
        "{err}"
    );
}
