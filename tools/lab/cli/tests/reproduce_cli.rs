//! `delta-lab reproduce` as a user runs it (and `deltactl reproduce` runs it): the real binary,
//! the shipped config, a temporary output directory. The claims asserted are those that
//! CONTROL.md §10 says carry over to this plant; one door cycle (2.5 s) is enough for each of them
//! and keeps the file fast.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../..")
}

fn config() -> String {
    workspace_root()
        .join("config/delta-rt.toml")
        .to_string_lossy()
        .into_owned()
}

/// A directory under the system temp dir, removed when dropped (also when a test fails).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir =
            std::env::temp_dir().join(format!("delta-lab-reproduce-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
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

fn reproduce(out: &Path, args: &[&str]) -> Output {
    let config = config();
    let out = out.to_string_lossy().into_owned();
    let mut all = vec![
        "--config",
        config.as_str(),
        "reproduce",
        "--out",
        out.as_str(),
    ];
    all.extend_from_slice(args);
    Command::new(env!("CARGO_BIN_EXE_delta-lab"))
        .args(&all)
        .current_dir(workspace_root())
        .output()
        .expect("delta-lab runs")
}

fn succeed(out: &Path, args: &[&str]) -> (String, Vec<Value>) {
    let o = reproduce(out, args);
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "delta-lab reproduce {args:?} failed\nstdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(out.join("results.json")).expect("results.json written");
    let v: Value = serde_json::from_str(&text).expect("results.json is JSON");
    (stdout, v.as_array().expect("an array of runs").clone())
}

const LAWS: [&str; 4] = ["PID", "FOPID", "INSTSMC", "ABF-NTSMC"];
const ARRAYS: [&str; 6] = [
    "rms_error_rad",
    "max_error_rad",
    "rms_torque_nm",
    "rms_correction_nm",
    "tv_nm",
    "ci",
];

fn triple(run: &Value, key: &str) -> [f64; 3] {
    let a = run[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is not an array in {run}"));
    assert_eq!(a.len(), 3, "{key} has 3 entries");
    [0, 1, 2].map(|j| {
        a[j].as_f64()
            .unwrap_or_else(|| panic!("{key}[{j}] is not a finite number in {run}"))
    })
}

fn run_of<'a>(runs: &'a [Value], law: &str) -> &'a Value {
    runs.iter()
        .find(|r| r["controller"] == law)
        .unwrap_or_else(|| panic!("no {law} run"))
}

/// Every run has the documented keys with the documented types, all values finite.
fn check_schema(runs: &[Value], scenario: &str, profile: &str) {
    assert_eq!(runs.len(), 4, "one run per law");
    for law in LAWS {
        let r = run_of(runs, law);
        assert_eq!(r["scenario"], scenario);
        assert_eq!(r["path"], "door");
        assert_eq!(r["profile"], profile);
        for key in ARRAYS {
            for x in triple(r, key) {
                assert!(x.is_finite() && x >= 0.0, "{law} {key} = {x}");
            }
        }
        let cart = r["cart_rms_mm"].as_f64().expect("cart_rms_mm is a number");
        assert!(cart.is_finite() && cart >= 0.0);
        let wall = r["wall_s"].as_f64().expect("wall_s is a number");
        assert!(wall > 0.0 && wall < 60.0, "{law} wall_s = {wall}");
        assert_eq!(r["all_finite"], true, "{law}: a non-finite value");
        assert!(r["error"].is_null(), "{law}: {}", r["error"]);
    }
}

/// The CSV, PNG and REPORT files exist, are non-empty and look like what they claim to be.
fn check_files(out: &Path, runs: &[Value], samples: usize) {
    for r in runs {
        let csv = out.join(r["csv"].as_str().expect("csv path"));
        let text = std::fs::read_to_string(&csv).unwrap_or_else(|e| panic!("{csv:?}: {e}"));
        let mut lines = text.lines();
        let header = lines.next().expect("a header");
        for col in [
            "t", "q_d1", "q_d3", "q1", "e2", "tau3", "qdot1", "tau_id2", "s1", "b0", "b1",
        ] {
            assert!(header.split(',').any(|c| c == col), "{csv:?} lacks {col}");
        }
        let width = header.split(',').count();
        assert_eq!(
            lines.clone().count(),
            samples,
            "{csv:?}: one row per sample"
        );
        let last = lines.last().expect("a data row");
        assert_eq!(last.split(',').count(), width);
        assert!(
            last.split(',')
                .all(|x| x.parse::<f64>().is_ok_and(f64::is_finite)),
            "{last}"
        );
    }
    let figures: Vec<PathBuf> = std::fs::read_dir(out.join("figures"))
        .expect("figures/")
        .map(|e| e.unwrap().path())
        .collect();
    for kind in ["joints", "torque", "cartesian"] {
        assert!(
            figures
                .iter()
                .any(|p| p.to_string_lossy().ends_with(&format!("_{kind}.png"))),
            "no {kind} figure in {figures:?}"
        );
    }
    assert!(figures.len() >= 4, "{figures:?}");
    for png in &figures {
        let bytes = std::fs::read(png).unwrap();
        assert!(bytes.len() > 10_000, "{png:?} is {} bytes", bytes.len());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{png:?} is not a PNG");
    }
    let report = std::fs::read_to_string(out.join("REPORT.md")).expect("REPORT.md");
    assert!(report.len() > 1000);
    for png in &figures {
        let name = png.file_name().unwrap().to_string_lossy();
        assert!(
            report.contains(&format!("](figures/{name})")),
            "REPORT.md does not embed {name}"
        );
    }
}

#[test]
fn paper_gains_on_the_nominal_plant_abf_ntsmc_wins_and_instsmc_chatters() {
    let dir = TempDir::new("paper");
    let (stdout, runs) = succeed(
        dir.path(),
        &[
            "--scenario",
            "paper",
            "--profile",
            "table1",
            "--duration",
            "2.5",
        ],
    );
    check_schema(&runs, "paper", "table1");
    check_files(dir.path(), &runs, 5000);

    // CONTROL.md §10: with the paper's gains the proposed law has the smallest error on every
    // joint, and it is chattering-free where INSTSMC chatters.
    let abf = run_of(&runs, "ABF-NTSMC");
    let e_abf = triple(abf, "rms_error_rad");
    for law in ["PID", "FOPID", "INSTSMC"] {
        let e = triple(run_of(&runs, law), "rms_error_rad");
        for j in 0..3 {
            assert!(
                e_abf[j] < e[j],
                "joint {}: ABF-NTSMC {} not below {law} {}",
                j + 1,
                e_abf[j],
                e[j]
            );
        }
    }
    for (j, ci) in triple(abf, "ci").iter().enumerate() {
        assert!(*ci <= 1.5, "ABF-NTSMC CI joint {} = {ci}", j + 1);
    }
    for (j, ci) in triple(run_of(&runs, "INSTSMC"), "ci").iter().enumerate() {
        assert!(*ci >= 10.0, "INSTSMC CI joint {} = {ci}", j + 1);
    }

    // The table carries the paper's Table 2 beside the measurements, and every run reports its
    // speed.
    for paper_value in ["0.0043", "0.0013", "0.0039", "0.0123"] {
        assert!(
            stdout.contains(paper_value),
            "{paper_value} missing:\n{stdout}"
        );
    }
    assert_eq!(stdout.matches("sim-s per wall-s").count(), 4, "{stdout}");
    let report = std::fs::read_to_string(dir.path().join("REPORT.md")).unwrap();
    assert!(report.contains("INSTSMC chatters while ABF-NTSMC does not"));
    assert!(report.contains("**holds**"));
}

#[test]
fn recommended_gains_on_the_robust_plant_keep_every_law_below_5e_3_rad() {
    let dir = TempDir::new("robust");
    let (_, runs) = succeed(
        dir.path(),
        &[
            "--scenario",
            "robust",
            "--profile",
            "recommended",
            "--duration",
            "2.5",
        ],
    );
    // check_schema also asserts that no run produced a non-finite value.
    check_schema(&runs, "robust", "recommended");
    for law in LAWS {
        for (j, e) in triple(run_of(&runs, law), "rms_error_rad")
            .iter()
            .enumerate()
        {
            assert!(*e < 5e-3, "{law} joint {} RMS error {e} rad", j + 1);
        }
    }
    check_files(dir.path(), &runs, 5000);
}

#[test]
fn bad_arguments_name_the_flag_the_value_and_what_is_allowed() {
    let cases: [(&[&str], &[&str]); 7] = [
        (&["--duration", "-1"], &["--duration", "-1", "0 < S <= 60"]),
        (&["--duration", "0"], &["--duration", "0", "0 < S <= 60"]),
        (&["--duration", "nan"], &["--duration", "0 < S <= 60"]),
        (
            &["--duration", "ten"],
            &["--duration", "ten", "0 < S <= 60"],
        ),
        (&["--path", "foo"], &["--path", "foo", "door, circle, all"]),
        (
            &["--scenario", "lab"],
            &["--scenario", "lab", "paper, robust, identify, all"],
        ),
        (
            &["--profile", "fast"],
            &["--profile", "fast", "table1, recommended, all"],
        ),
    ];
    for (n, (args, needles)) in cases.iter().enumerate() {
        let dir = TempDir::new(&format!("bad{n}"));
        let o = reproduce(dir.path(), args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted");
        for needle in *needles {
            assert!(err.contains(needle), "{args:?}: {needle:?} not in: {err}");
        }
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            !dir.path().exists(),
            "{args:?}: output written before the arguments were checked"
        );
    }
}
