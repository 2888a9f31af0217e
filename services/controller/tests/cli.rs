//! The controller binary refuses bad input with a message naming the option, the value and what
//! is allowed, before it touches any shared memory.

use std::process::Command;

fn controller(args: &[&str]) -> (bool, String) {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/delta-rt.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_delta-controller"))
        .arg("--config")
        .arg(config)
        .args(args)
        .output()
        .expect("delta-controller runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn unknown_profile_is_named_with_the_choices() {
    let (ok, err) = controller(&["--profile", "fast", "--ipc-prefix", "ctlcli1_"]);
    assert!(!ok);
    assert!(
        err.contains("--profile") && err.contains("fast") && err.contains("recommended"),
        "{err}"
    );
}

#[test]
fn out_of_range_rate_is_refused() {
    let (ok, err) = controller(&["--rate", "50", "--ipc-prefix", "ctlcli2_"]);
    assert!(!ok);
    assert!(
        err.contains("--rate 50") && err.contains("100 <= rate <= 100000"),
        "{err}"
    );
}

#[test]
fn unknown_law_is_refused_by_the_parser() {
    let (ok, err) = controller(&["--controller", "lqr"]);
    assert!(!ok);
    assert!(err.contains("lqr") && err.contains("abf-ntsmc"), "{err}");
}
