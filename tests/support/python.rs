//! A Python with the packages of `tests/python-requirements.txt`: a virtual environment under
//! `target/`, made on first use and remade when the pins change, shared by every test process
//! (a file lock keeps two from building it at once). A newcomer's `cargo test` then needs no
//! `pip install` of its own.

use std::collections::BTreeMap;
use std::io::Write;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Why there is no such Python.
#[derive(Debug)]
pub enum PythonError {
    /// The machine lacks what a virtual environment needs (Debian packages `python3` and
    /// `python3-venv`): the tests that need it skip, saying so.
    Missing(String),
    /// The environment could not be made (pip could not install the pins): a failure.
    Install(String),
}

impl std::fmt::Display for PythonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PythonError::Missing(m) | PythonError::Install(m) => f.write_str(m),
        }
    }
}

/// The pinned requirements.
pub fn requirements_path() -> PathBuf {
    crate::workspace_root().join("tests/python-requirements.txt")
}

/// `target/` of the test executable (`target/<profile>/deps/<test>`).
fn target_dir() -> PathBuf {
    crate::bin_dir()
        .parent()
        .expect("target/<profile> has a parent")
        .to_path_buf()
}

/// The virtual environment's interpreter, made or remade as needed.
pub fn python() -> Result<PathBuf, PythonError> {
    let requirements = requirements_path();
    let pins = std::fs::read_to_string(&requirements)
        .map_err(|e| PythonError::Install(format!("{}: {e}", requirements.display())))?;
    let target = target_dir();
    let venv = target.join("test-python");
    let interpreter = venv.join("bin/python3");
    let stamp = venv.join("delta-rt-requirements.txt");
    let lock = std::fs::File::create(target.join("test-python.lock"))
        .map_err(|e| PythonError::Install(format!("{}: {e}", target.display())))?;
    // SAFETY: flock on the open descriptor of `lock`, which outlives the call; released when the
    // file is closed at the end of this function.
    if unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) } != 0 {
        return Err(PythonError::Install(format!(
            "lock {}: {}",
            target.join("test-python.lock").display(),
            std::io::Error::last_os_error()
        )));
    }
    if std::fs::read_to_string(&stamp).is_ok_and(|s| s == pins) && interpreter.is_file() {
        return Ok(interpreter);
    }
    let _ = std::fs::remove_dir_all(&venv);
    let made = run(Command::new("python3").args(["-m", "venv"]).arg(&venv));
    if let Err(e) = made {
        let _ = std::fs::remove_dir_all(&venv);
        return Err(PythonError::Missing(format!(
            "`python3 -m venv` failed (Debian packages python3 and python3-venv): {e}"
        )));
    }
    let installed = run(Command::new(&interpreter)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
        ])
        .arg(&requirements));
    if let Err(e) = installed {
        let _ = std::fs::remove_dir_all(&venv);
        return Err(PythonError::Install(format!(
            "pip could not install {} into {}: {e}",
            requirements.display(),
            venv.display()
        )));
    }
    std::fs::File::create(&stamp)
        .and_then(|mut f| f.write_all(pins.as_bytes()))
        .map_err(|e| PythonError::Install(format!("{}: {e}", stamp.display())))?;
    Ok(interpreter)
}

/// Runs `cmd`; its stderr's last lines on failure.
fn run(cmd: &mut Command) -> Result<(), String> {
    match cmd.output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            let tail: Vec<&str> = err.trim().lines().rev().take(3).collect();
            Err(format!(
                "{}: {}",
                o.status,
                tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
            ))
        }
        Err(e) => Err(e.to_string()),
    }
}

/// The interpreter, or `None` after printing why the part that needs it is skipped. A failed
/// install is a test failure, not a skip: the machine has Python, so the test can run.
pub fn python_or_skip(part: &str) -> Option<PathBuf> {
    match python() {
        Ok(p) => Some(p),
        Err(PythonError::Missing(why)) => {
            println!("SKIPPED {part}: {why}");
            eprintln!("SKIPPED {part}: {why}");
            None
        }
        Err(e @ PythonError::Install(_)) => panic!("{part}: {e}"),
    }
}

/// Reads FILE with `make_reader(f).iter_messages()`; prints the messages per topic and the
/// summary's message count as JSON, or exits 2 naming the exception the reader raised.
const READ_WITH_PYTHON_MCAP: &str = r#"
import json, sys
try:
    from mcap.reader import make_reader
except ImportError as e:
    print(f"the Python mcap package is missing: {e}", file=sys.stderr)
    sys.exit(3)
counts = {}
try:
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        for _schema, channel, _message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        statistics = reader.get_summary().statistics
except Exception as e:
    print(f"{type(e).__name__}: {e}", file=sys.stderr)
    sys.exit(2)
print(json.dumps({"counts": counts, "message_count": statistics.message_count}))
"#;

/// What the standard reader made of a file.
pub enum PythonRead {
    Read {
        counts: BTreeMap<String, u64>,
        message_count: u64,
    },
    /// The reader raised this exception.
    Refused(String),
}

/// Reads `file` with the Python `mcap` package's `make_reader(f).iter_messages()` (which needs
/// the footer and summary), in the interpreter `python`.
pub fn read_mcap(python: &Path, file: &Path) -> PythonRead {
    let out = Command::new(python)
        .arg("-c")
        .arg(READ_WITH_PYTHON_MCAP)
        .arg(file)
        .output()
        .unwrap_or_else(|e| panic!("{} does not run: {e}", python.display()));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    match out.status.code() {
        Some(0) => {
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
            PythonRead::Read {
                counts: v["counts"]
                    .as_object()
                    .unwrap()
                    .iter()
                    .map(|(k, n)| (k.clone(), n.as_u64().unwrap()))
                    .collect(),
                message_count: v["message_count"].as_u64().unwrap(),
            }
        }
        Some(2) => PythonRead::Refused(stderr),
        Some(3) => panic!(
            "{stderr}: {} installs it into {}",
            requirements_path().display(),
            python.display()
        ),
        _ => panic!("the Python reader failed: {}\n{stderr}", out.status),
    }
}
