//! SOEM, an independent master (PyPI `pysoem` 1.1.13), against `delta-ecat-sim` over a veth pair
//! between two network namespaces: the error paths of the emulated drives as SOEM sees them. SOEM
//! recognises an SDO abort only in a CoE service-2 frame, so each abort must arrive with its CiA
//! 301 code; the standard objects, the statusword before any cycle, the SDO information and the
//! PDO assignment's refusal in SAFE-OP are read as SOEM reads them.
//!
//! Skips (with the reason printed) when not root, without `ip`, when network namespaces cannot
//! be made, or without `python3 -m venv`; pysoem is installed into `target/<profile>/../
//! ecat-soem-python` from `tests/soem-requirements.txt` on first use.

mod netns;

use netns::{Guard, Netns};
use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn skip(reason: &str) {
    println!("SKIPPED SOEM test: {reason}");
    eprintln!("SKIPPED SOEM test: {reason}");
}

fn here() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests")
}

/// A Python with pysoem, made on first use and remade when the pin changes; `Err` with why not.
fn python() -> Result<PathBuf, String> {
    let requirements = here().join("soem-requirements.txt");
    let pins = std::fs::read_to_string(&requirements).map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let target = exe
        .parent()
        .and_then(Path::parent)
        .and_then(Path::parent)
        .ok_or("no target directory")?;
    let venv = target.join("ecat-soem-python");
    let interpreter = venv.join("bin/python3");
    let stamp = venv.join("requirements.txt");
    if std::fs::read_to_string(&stamp).is_ok_and(|s| s == pins) && interpreter.is_file() {
        return Ok(interpreter);
    }
    let _ = std::fs::remove_dir_all(&venv);
    let made = Command::new("python3")
        .args(["-m", "venv"])
        .arg(&venv)
        .status();
    if !made.is_ok_and(|s| s.success()) {
        return Err("`python3 -m venv` failed (Debian packages python3, python3-venv)".into());
    }
    let installed = Command::new(&interpreter)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
        ])
        .arg(&requirements)
        .output()
        .map_err(|e| e.to_string())?;
    assert!(
        installed.status.success(),
        "pip could not install {}: {}",
        requirements.display(),
        String::from_utf8_lossy(&installed.stderr)
    );
    std::fs::File::create(&stamp)
        .and_then(|mut f| f.write_all(pins.as_bytes()))
        .map_err(|e| e.to_string())?;
    Ok(interpreter)
}

#[test]
fn soem_sees_the_abort_codes_the_standard_objects_and_the_sdo_information() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return skip("not root (needs network namespaces and raw sockets)");
    }
    if Command::new("ip").arg("-V").output().is_err() {
        return skip("no `ip` (Debian package iproute2)");
    }
    let python = match python() {
        Ok(p) => p,
        Err(why) => return skip(&why),
    };
    let netns = match Netns::create("dsoem", "vs") {
        Ok(n) => n,
        Err(e) => return skip(&format!("cannot make network namespaces: {e}")),
    };
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
    let log = std::env::temp_dir().join(format!("delta-ecat-sim-soem-{}.log", std::process::id()));
    let sim = Command::new("ip")
        .args([
            "netns",
            "exec",
            &netns.sim,
            env!("CARGO_BIN_EXE_delta-ecat-sim"),
        ])
        .args(["--interface", &netns.sim_if, "--no-knobs", "--config"])
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("delta-ecat-sim starts");
    let _sim = Guard(sim);
    // The emulator logs when it serves.
    let deadline = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(&log).is_ok_and(|l| l.contains("serving")) {
        assert!(Instant::now() < deadline, "delta-ecat-sim did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = Command::new("ip")
        .args(["netns", "exec", &netns.main])
        .arg(&python)
        .arg(here().join("soem_error_paths.py"))
        .arg(&netns.main_if)
        .output()
        .expect("python runs");
    let log_text = std::fs::read_to_string(&log).unwrap_or_default();
    let _ = std::fs::remove_file(&log);
    assert!(
        out.status.success(),
        "SOEM script failed: {}\n{}\nemulator log:\n{log_text}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let r: Value = serde_json::from_str(stdout.trim().lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("{e}: {stdout}"));
    println!("SOEM: {r}");
    use delta_ecat_sim::od::{DEVICE_NAME, DICTIONARY, abort};
    assert_eq!(r["found"], 3);
    assert_eq!(
        r["identity"],
        serde_json::json!([DEVICE_NAME, 0x0de1, 0x0402, 1])
    );
    for (key, code) in [
        ("write_0x6041", abort::READ_ONLY),
        ("read_0x2fff", abort::NO_OBJECT),
        ("read_0x1018_09", abort::NO_SUB_INDEX),
        ("write_2_bytes_0x6060", abort::LENGTH_TOO_HIGH),
        ("write_0x1c12_safe_op", abort::WRONG_STATE),
    ] {
        assert_eq!(r[key], code, "{key}: SOEM sees the abort with its code");
    }
    assert_eq!(r["device_name"], DEVICE_NAME);
    assert_eq!(r["max_torque"], 3000);
    assert_eq!(r["supported_modes"], 0x200);
    assert_eq!(r["statusword_pre_op"], 0x0240);
    assert_eq!(r["safe_op"], 4, "SOEM's mapping took the drives to SAFE-OP");
    let want: Vec<u16> = DICTIONARY.iter().map(|o| o.index).collect();
    assert_eq!(r["objects"], serde_json::json!(want));
    assert_eq!(
        r["object_0x1c32"],
        serde_json::json!(["SM output parameter"])
    );
}
