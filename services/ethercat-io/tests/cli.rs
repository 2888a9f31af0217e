//! The binary's start-up errors name their cause (no bus needed).

use std::process::Command;

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_delta-ethercat-io"))
        .args(args)
        .output()
        .expect("delta-ethercat-io runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_missing_interface_is_named_with_the_capability_hint() {
    let (ok, err) = run(&["--interface", "nosuchif0", "--duration", "1"]);
    assert!(!ok);
    assert!(err.contains("raw socket on \"nosuchif0\""), "{err}");
    assert!(err.contains("CAP_NET_RAW"), "{err}");
}

#[test]
fn bad_options_are_refused() {
    let (ok, err) = run(&["--interface", "a/b"]);
    assert!(!ok);
    assert!(err.contains("--interface \"a/b\""), "{err}");
    let (ok, err) = run(&["--clock", "lockstep"]);
    assert!(!ok);
    assert!(err.contains("lockstep"), "{err}");
    let (ok, err) = run(&["--duration", "-1"]);
    assert!(!ok);
    assert!(err.contains("--duration -1"), "{err}");
}
