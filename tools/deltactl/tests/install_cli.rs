//! `deltactl install` into a temporary prefix, with stand-in binaries (`DELTA_RT_BIN_DIR`), and
//! the generated units checked by `systemd-analyze verify` where it is installed.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

const BINARIES: [&str; 7] = [
    "deltactl",
    "delta-sim-io",
    "delta-ethercat-io",
    "delta-controller",
    "delta-planner",
    "delta-logger",
    "delta-bridge",
];
const UNITS: [&str; 7] = [
    "delta-sim-io.service",
    "delta-controller.service",
    "delta-planner.service",
    "delta-logger.service",
    "delta-bridge.service",
    "delta-cell.target",
    "delta-doctor.service",
];

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A scratch directory removed on drop.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "deltactl-install-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    /// Stand-ins for the release binaries: executable shell scripts.
    fn bin_dir(&self) -> PathBuf {
        let d = self.0.join("release");
        std::fs::create_dir_all(&d).unwrap();
        for b in BINARIES {
            let p = d.join(b);
            std::fs::write(&p, format!("#!/bin/sh\n# stand-in for {b}\nexit 0\n")).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        d
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn install(bin_dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deltactl"))
        .arg("install")
        .args(args)
        .env("DELTA_RT_BIN_DIR", bin_dir)
        .current_dir(workspace_root())
        .output()
        .expect("deltactl runs")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\n{}\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The non-comment lines of a unit file.
fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(str::to_string)
        .collect()
}

fn has(lines: &[String], want: &str, unit: &str) {
    assert!(
        lines.iter().any(|l| l == want),
        "{unit} lacks {want:?}:\n{}",
        lines.join("\n")
    );
}

#[test]
fn installs_binaries_config_and_units() {
    let s = Scratch::new("full");
    let bins = s.bin_dir();
    let prefix = s.0.join("prefix");
    let p = prefix.display().to_string();
    let stdout = ok(&install(&bins, &["--prefix", &p, "--user", "delta"]));
    assert!(stdout.contains("systemctl daemon-reload"), "{stdout}");

    for b in BINARIES {
        let dest = prefix.join("bin").join(b);
        let mode = std::fs::metadata(&dest).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o755, "{b}");
        assert_eq!(
            std::fs::read(&dest).unwrap(),
            std::fs::read(bins.join(b)).unwrap()
        );
    }
    let config = prefix.join("etc/delta-rt/delta-rt.toml");
    assert_eq!(
        std::fs::read(&config).unwrap(),
        std::fs::read(workspace_root().join("config/delta-rt.toml")).unwrap()
    );
    let sysusers = std::fs::read_to_string(prefix.join("lib/sysusers.d/delta-rt.conf")).unwrap();
    assert!(sysusers.contains("u delta - "), "{sysusers}");

    let units = prefix.join("lib/systemd/system");
    let bin = prefix.join("bin").display().to_string();
    let cfg = config.display().to_string();
    // The shipped config: controller on core 1 at 80, I/O on core 0 at 85.
    let io = lines(&units.join("delta-sim-io.service"));
    for want in [
        "CPUAffinity=0",
        "CPUSchedulingPolicy=fifo",
        "CPUSchedulingPriority=85",
        "LimitRTPRIO=85",
        "LimitMEMLOCK=infinity",
        "RemoveIPC=no",
        "User=delta",
        "Group=delta",
        "Restart=no",
        "PartOf=delta-cell.target",
        &format!(
            "ExecStart={bin}/delta-sim-io --config {cfg} --scenario paper --trajectory door --clock realtime --duration 0"
        ),
    ] {
        has(&io, want, "I/O");
    }
    let ctrl = lines(&units.join("delta-controller.service"));
    for want in [
        "CPUAffinity=1",
        "CPUSchedulingPolicy=fifo",
        "CPUSchedulingPriority=80",
        "LimitRTPRIO=80",
        "LimitMEMLOCK=infinity",
        "RemoveIPC=no",
        "User=delta",
        "Restart=no",
        "After=delta-sim-io.service",
        "BindsTo=delta-sim-io.service",
        &format!(
            "ExecStart={bin}/delta-controller --config {cfg} --controller abf-ntsmc --profile recommended --clock realtime"
        ),
    ] {
        has(&ctrl, want, "controller");
    }
    let planner = lines(&units.join("delta-planner.service"));
    for want in [
        "Restart=on-failure",
        "After=delta-controller.service delta-sim-io.service",
        "BindsTo=delta-controller.service",
        "CPUSchedulingPolicy=other",
        "LimitRTPRIO=0",
        "RemoveIPC=no",
        "User=delta",
    ] {
        has(&planner, want, "planner");
    }
    let target = lines(&units.join("delta-cell.target"));
    has(
        &target,
        "Wants=delta-logger.service delta-sim-io.service delta-controller.service delta-planner.service",
        "target",
    );
    has(&target, "WantedBy=multi-user.target", "target");
    let doctor = lines(&units.join("delta-doctor.service"));
    has(&doctor, "Type=oneshot", "doctor");
    has(
        &doctor,
        &format!("ExecStart={bin}/deltactl --config {cfg} doctor --user delta"),
        "doctor",
    );
    // Without --interface nobody gets CAP_NET_RAW.
    for u in UNITS {
        let text = std::fs::read_to_string(units.join(u)).unwrap();
        assert!(!text.contains("AmbientCapabilities"), "{u}");
    }

    verify(&units);

    // Installing again with another config keeps the previous one beside it.
    let other = s.0.join("other.toml");
    let text = std::fs::read_to_string(workspace_root().join("config/delta-rt.toml")).unwrap();
    std::fs::write(&other, text.replace("core = 1 ", "core = 0 ")).unwrap();
    let o = other.display().to_string();
    let stdout = ok(&install(
        &bins,
        &["--prefix", &p, "--config", &o, "--interface", "enp3s0"],
    ));
    assert!(stdout.contains("delta-rt.toml.old"), "{stdout}");
    assert_eq!(
        std::fs::read_to_string(config.with_extension("toml.old")).unwrap(),
        text
    );
    let ctrl = lines(&units.join("delta-controller.service"));
    has(&ctrl, "CPUAffinity=0", "controller from the new config");
    let io = lines(&units.join("delta-sim-io.service"));
    has(
        &io,
        "AmbientCapabilities=CAP_NET_RAW",
        "I/O with --interface",
    );
    verify(&units);
}

/// `systemd-analyze verify` on the generated units: skipped, saying so, only where the tool is
/// absent. It exits 0 on parse warnings, so its output about our units must be empty too.
fn verify(units: &Path) {
    let probe = Command::new("systemd-analyze").arg("--version").output();
    if probe.is_err() {
        eprintln!(
            "SKIPPED systemd-analyze verify: systemd-analyze is not installed (Debian package \
             systemd); the unit contents were still checked"
        );
        return;
    }
    let paths: Vec<PathBuf> = UNITS.iter().map(|u| units.join(u)).collect();
    let out = Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .args(&paths)
        .output()
        .expect("systemd-analyze runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let ours: Vec<&str> = stderr
        .lines()
        .chain(stdout.lines())
        .filter(|l| l.contains("delta-") || l.contains(&*units.to_string_lossy()))
        .collect();
    assert!(
        out.status.success() && ours.is_empty(),
        "systemd-analyze verify (exit {:?}):\n{stdout}\n{stderr}",
        out.status.code()
    );
}

#[test]
fn dry_run_prints_the_units_and_writes_nothing() {
    let s = Scratch::new("dry");
    let bins = s.bin_dir();
    let prefix = s.0.join("prefix");
    let p = prefix.display().to_string();
    let stdout = ok(&install(
        &bins,
        &["--prefix", &p, "--dry-run", "--user", "cell"],
    ));
    for u in UNITS {
        assert!(
            stdout.contains(&format!("lib/systemd/system/{u}")),
            "{u}:\n{stdout}"
        );
    }
    assert!(stdout.contains("User=cell"));
    assert!(stdout.contains("# would copy"));
    assert!(!prefix.exists(), "a dry run wrote {}", prefix.display());
}

#[test]
fn io_ethercat_installs_the_ethercat_unit_on_the_configured_nic() {
    let s = Scratch::new("ecat");
    let bins = s.bin_dir();
    let p = s.0.join("prefix").display().to_string();
    let stdout = ok(&install(
        &bins,
        &["--prefix", &p, "--dry-run", "--io", "ethercat"],
    ));
    assert!(
        stdout.contains("lib/systemd/system/delta-ethercat-io.service"),
        "{stdout}"
    );
    assert!(
        !stdout.contains("lib/systemd/system/delta-sim-io.service"),
        "{stdout}"
    );
    // The shipped config's [ethercat].interface, unless --interface names another.
    assert!(stdout.contains("delta-ethercat-io --config"), "{stdout}");
    assert!(
        stdout.contains("--interface eth1 --clock realtime --duration 0"),
        "{stdout}"
    );
    let other = ok(&install(
        &bins,
        &[
            "--prefix",
            &p,
            "--dry-run",
            "--io",
            "ethercat",
            "--interface",
            "enp2s0",
        ],
    ));
    assert!(
        other.contains("--interface enp2s0 --clock realtime"),
        "{other}"
    );
}

#[test]
fn bad_arguments_name_the_value_and_what_is_allowed() {
    let s = Scratch::new("bad");
    let bins = s.bin_dir();
    let prefix = s.0.join("prefix").display().to_string();
    for (args, want) in [
        (
            vec!["--prefix", &prefix, "--user", "Delta User"],
            "--user \"Delta User\": allowed",
        ),
        (vec!["--prefix", &prefix, "--user", "root"], "--user root"),
        (
            vec!["--prefix", "/opt/my delta"],
            "--prefix \"/opt/my delta\": allowed",
        ),
        (
            vec!["--prefix", &prefix, "--interface", "eth0;x"],
            "--interface \"eth0;x\": allowed",
        ),
        (vec!["--prefix", &prefix, "--profile", "nope"], "--profile"),
    ] {
        let out = install(&bins, &args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
    // Binaries missing from the source directory.
    let empty = s.0.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = install(&empty, &["--prefix", &prefix]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains(
            "deltactl, delta-sim-io, delta-ethercat-io, delta-controller, delta-planner, \
             delta-logger, delta-bridge not found"
        ),
        "{err}"
    );
    assert!(!Path::new(&prefix).exists());
}
