//! `deltactl run --io`: the choice of I/O process and what it refuses, before anything starts.

use std::path::PathBuf;
use std::process::{Command, Output};

fn deltactl(args: &[&str]) -> Output {
    let out = std::env::temp_dir().join(format!("deltactl-io-cli-{}", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_deltactl"))
        .args(args)
        .arg("--out")
        .arg(&out)
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."))
        .output()
        .expect("deltactl runs");
    let _ = std::fs::remove_dir_all(&out);
    o
}

fn refused(args: &[&str], why: &str) {
    let o = deltactl(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} ran");
    assert!(err.contains(why), "{args:?}: {err}");
}

#[test]
fn ethercat_io_is_realtime_only_and_the_interface_needs_it() {
    refused(
        &["run", "--io", "ethercat", "--clock", "lockstep"],
        "--io ethercat: only --clock realtime",
    );
    refused(
        &["run", "--interface", "eth9"],
        "--interface: only with --io ethercat",
    );
    refused(&["run", "--io", "profibus"], "invalid value 'profibus'");
}
