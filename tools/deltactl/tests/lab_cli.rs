//! `deltactl reproduce|tune|plot` run `delta-lab` (found like the service binaries): its output,
//! files and exit code are what the user gets, under deltactl's name; without it, the error says
//! where deltactl looked and how to get it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// target/<profile>, where the workspace's binaries are (this test runs from its deps/).
fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf();
    assert!(
        dir.join("delta-lab").is_file(),
        "delta-lab is not built in {}: build the workspace first (`cargo build --release --workspace`)",
        dir.display()
    );
    dir
}

/// A directory under the system temp dir, removed when dropped (also when a test fails).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("deltactl-lab-{name}-{}", std::process::id()));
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

fn deltactl(bins: &Path, args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deltactl"))
        .args(args)
        .env("DELTA_RT_BIN_DIR", bins)
        .current_dir(workspace_root())
        .output()
        .expect("deltactl runs")
}

fn os<'a>(args: &[&'a str]) -> Vec<&'a std::ffi::OsStr> {
    args.iter().map(|a| std::ffi::OsStr::new(*a)).collect()
}

#[test]
fn reproduce_and_plot_run_delta_lab_with_the_arguments_config_and_exit_code() {
    let bins = bin_dir();
    let out = TempDir::new("reproduce");
    let config = workspace_root().join("config/delta-rt.toml");
    let mut args = vec![std::ffi::OsStr::new("--config"), config.as_os_str()];
    args.extend(os(&[
        "reproduce",
        "--scenario",
        "paper",
        "--profile",
        "table1",
        "--duration",
        "0.5",
        "--out",
    ]));
    args.push(out.path().as_os_str());
    let o = deltactl(&bins, &args);
    assert!(
        o.status.success(),
        "deltactl reproduce failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("deltactl reproduce: 4 runs"), "{stdout}");
    assert!(
        stdout.contains(&config.display().to_string()),
        "--config not passed on: {stdout}"
    );
    let results = std::fs::read_to_string(out.path().join("results.json")).expect("results.json");
    let runs: serde_json::Value = serde_json::from_str(&results).expect("JSON");
    assert_eq!(runs.as_array().map(Vec::len), Some(4), "{runs}");

    // The lab's own refusals come back as they are: a usage error (exit 2), and a run-time error
    // (exit 1) on deltactl's error line.
    let o = deltactl(&bins, &os(&["reproduce", "--duration", "-1"]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("0 < S <= 60"), "{err}");

    let not_mcap = out.path().join("notes.mcap");
    std::fs::write(&not_mcap, "not a log").unwrap();
    let mut args = os(&["plot"]);
    args.push(not_mcap.as_os_str());
    let o = deltactl(&bins, &args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with("deltactl: ") && err.contains("notes.mcap is not an MCAP file"),
        "{err}"
    );

    // `--help` after the command is the lab's help of that command.
    let o = deltactl(&bins, &os(&["tune", "--help"]));
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        help.contains("Usage: deltactl tune") && help.contains("--budget"),
        "{help}"
    );
}

#[test]
fn without_delta_lab_the_error_says_where_deltactl_looked_and_how_to_get_it() {
    let empty = TempDir::new("empty");
    for command in ["reproduce", "tune", "plot"] {
        let o = deltactl(empty.path(), &os(&[command, "x.mcap"]));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{command}: {err}");
        for needle in [
            "delta-lab is not in DELTA_RT_BIN_DIR=",
            &empty.path().display().to_string(),
            "cargo build --release --workspace",
            "a cell PC does not have it",
        ] {
            assert!(err.contains(needle), "{command}: {needle:?} not in: {err}");
        }
    }
}

#[test]
fn the_lab_commands_are_listed_by_deltactl_help() {
    let o = Command::new(env!("CARGO_BIN_EXE_deltactl"))
        .arg("--help")
        .output()
        .expect("deltactl runs");
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    for command in ["reproduce", "tune", "plot"] {
        let line = help
            .lines()
            .find(|l| l.trim_start().starts_with(command))
            .unwrap_or_else(|| panic!("{command} not listed: {help}"));
        assert!(line.contains("delta-lab"), "{line}");
    }
}
