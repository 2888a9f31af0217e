//! The simulated I/O binary refuses bad input with the option, the value and what is allowed.

use std::process::Command;

fn sim_io(args: &[&str]) -> (bool, String) {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/delta-rt.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_delta-sim-io"))
        .arg("--config")
        .arg(config)
        .args(args)
        .output()
        .expect("delta-sim-io runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn negative_duration_is_refused() {
    let (ok, err) = sim_io(&["--duration", "-1", "--ipc-prefix", "iocli1_"]);
    assert!(!ok);
    assert!(
        err.contains("--duration -1") && err.contains(">= 0"),
        "{err}"
    );
}

#[test]
fn unknown_scenario_lists_the_choices() {
    let (ok, err) = sim_io(&["--scenario", "windy", "--ipc-prefix", "iocli2_"]);
    assert!(!ok);
    assert!(
        err.contains("windy") && err.contains("paper") && err.contains("robust"),
        "{err}"
    );
}

#[test]
fn pace_logger_is_refused_with_the_realtime_clock() {
    let (ok, err) = sim_io(&[
        "--clock",
        "realtime",
        "--pace-logger",
        "--ipc-prefix",
        "iocli3_",
    ]);
    assert!(!ok);
    assert!(
        err.contains("--pace-logger") && err.contains("only with --clock lockstep"),
        "{err}"
    );
}
