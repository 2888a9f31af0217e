//! The shipped `config/delta-rt.toml` holds exactly the values of docs/CONTROL.md.

use delta_config::{CellConfig, ConfigError, DEFAULT_RELATIVE_PATH, trajectory_kind};
use delta_law::GainProfile;
use delta_robot::{Geometry, MassParams, PlantKnobs, WorkspaceLimits};
use delta_trajectory::{CirclePath, DoorPath, Trajectory};
use std::path::{Path, PathBuf};

fn shipped_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(DEFAULT_RELATIVE_PATH)
}

fn shipped() -> CellConfig {
    CellConfig::load(&shipped_path()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn cell_section_is_the_spec() {
    let c = shipped();
    assert_eq!(c.cell.name, "cell0");
    assert_eq!(c.cell.control_period_s, 0.0005);
    assert_eq!(c.cell.torque_limit_nm, 100.0);
}

#[test]
fn robot_is_the_rl5() {
    let r = shipped().robot;
    assert_eq!(r.geometry, Geometry::RL5);
    assert_eq!(r.mass, MassParams::RL5);
    assert_eq!(r.limits, WorkspaceLimits::SPEC);
    // Field by field, so a mismatch names the field.
    let (g, m) = (r.geometry, r.mass);
    assert_eq!(g.base_radius_m, Geometry::RL5.base_radius_m);
    assert_eq!(g.platform_radius_m, Geometry::RL5.platform_radius_m);
    assert_eq!(g.upper_arm_m, Geometry::RL5.upper_arm_m);
    assert_eq!(g.forearm_m, Geometry::RL5.forearm_m);
    assert_eq!(m.upper_arm_mass_kg, MassParams::RL5.upper_arm_mass_kg);
    assert_eq!(m.upper_arm_com_m, MassParams::RL5.upper_arm_com_m);
    assert_eq!(
        m.upper_arm_com_offset_m,
        MassParams::RL5.upper_arm_com_offset_m
    );
    assert_eq!(
        m.upper_arm_inertia_kgm2,
        MassParams::RL5.upper_arm_inertia_kgm2
    );
    assert_eq!(m.gear_ratio, MassParams::RL5.gear_ratio);
    assert_eq!(m.gearbox_inertia_kgm2, MassParams::RL5.gearbox_inertia_kgm2);
    assert_eq!(m.rotor_inertia_kgm2, MassParams::RL5.rotor_inertia_kgm2);
    assert_eq!(m.elbow_mass_kg, MassParams::RL5.elbow_mass_kg);
    assert_eq!(m.forearm_pair_mass_kg, MassParams::RL5.forearm_pair_mass_kg);
    assert_eq!(m.plate_mass_kg, MassParams::RL5.plate_mass_kg);
    assert_eq!(m.forearm_elbow_share, 2.0 / 3.0);
}

#[test]
fn scenarios_are_the_spec() {
    let c = shipped();
    assert_eq!(c.scenarios.len(), 2);
    assert_eq!(*c.scenario("paper").unwrap(), PlantKnobs::PAPER);
    assert_eq!(*c.scenario("robust").unwrap(), PlantKnobs::ROBUST);
}

#[test]
fn profiles_are_the_spec() {
    let c = shipped();
    assert_eq!(c.profiles.len(), 2);
    for (name, want) in [
        ("table1", GainProfile::TABLE1),
        ("recommended", GainProfile::RECOMMENDED),
    ] {
        let got = c.profile(name).unwrap();
        assert_eq!(got.pid, want.pid, "{name}.pid");
        assert_eq!(got.fopid, want.fopid, "{name}.fopid");
        assert_eq!(got.instsmc, want.instsmc, "{name}.instsmc");
        assert_eq!(got.abf_ntsmc, want.abf_ntsmc, "{name}.abf_ntsmc");
        assert_eq!(*got, want, "{name}");
    }
    // The values most easily mistyped, bit for bit.
    let rec = c.profile("recommended").unwrap();
    assert_eq!(rec.fopid.ki, [16415.79877752355; 3]);
    assert_eq!(rec.fopid.kd, [393.9791706605651; 3]);
    let t1 = c.profile("table1").unwrap();
    assert_eq!(t1.instsmc.omega1, 5.0 / 3.0);
    assert_eq!(t1.abf_ntsmc.gamma_over_beta, 5.0 / 3.0);
    assert_eq!(t1.instsmc.epsilon, [0.351, 0.351, 0.531]);
}

#[test]
fn trajectories_are_the_spec() {
    let c = shipped();
    assert_eq!(c.trajectories.len(), 2);
    assert_eq!(
        *c.trajectory("door").unwrap(),
        Trajectory::Door(DoorPath::SPEC)
    );
    assert_eq!(
        *c.trajectory("circle").unwrap(),
        Trajectory::Circle(CirclePath::SPEC)
    );
    assert_eq!(trajectory_kind(c.trajectory("door").unwrap()), "door");
    assert_eq!(trajectory_kind(c.trajectory("circle").unwrap()), "circle");
}

#[test]
fn shipped_file_equals_the_spec_constructor() {
    assert_eq!(shipped(), CellConfig::spec());
    CellConfig::spec().validate(Path::new("(spec)")).unwrap();
}

#[test]
fn every_key_has_a_comment() {
    let text = std::fs::read_to_string(shipped_path()).unwrap();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') || t.starts_with('[') {
            continue;
        }
        let comment = t.split_once('#').map(|(_, c)| c.trim()).unwrap_or("");
        assert!(
            comment.len() > 10,
            "line {}: key without a comment: {line}",
            i + 1
        );
    }
}

#[test]
fn default_path_finds_the_shipped_file() {
    // cargo runs tests in the package directory, inside the workspace.
    let found = CellConfig::default_path();
    assert_eq!(
        found.canonicalize().unwrap(),
        shipped_path().canonicalize().unwrap()
    );
}

#[test]
fn lookups_list_what_is_there() {
    let c = shipped();
    let e = c.profile("tabel1").unwrap_err();
    assert!(
        matches!(&e, ConfigError::UnknownName { kind: "profile", name, .. } if name == "tabel1")
    );
    assert_eq!(
        e.to_string(),
        "no profile named `tabel1` in the configuration (available: recommended, table1)"
    );
    let e = c.scenario("nominal").unwrap_err().to_string();
    assert!(
        e.contains("scenario") && e.contains("`nominal`") && e.contains("paper, robust"),
        "{e}"
    );
    let e = c.trajectory("square").unwrap_err().to_string();
    assert!(
        e.contains("trajectory") && e.contains("circle, door"),
        "{e}"
    );
}

#[test]
fn a_missing_file_is_an_io_error_naming_it() {
    let path = Path::new("/nonexistent/delta-rt.toml");
    let e = CellConfig::load(path).unwrap_err();
    assert!(matches!(&e, ConfigError::Io { path: p, .. } if p == path));
    assert!(
        e.to_string()
            .starts_with("/nonexistent/delta-rt.toml: cannot read"),
        "{e}"
    );
}

#[test]
fn logger_section_is_shipped() {
    let l = shipped().runtime.logger;
    assert_eq!(l.directory, Path::new("runs/logs"));
    assert_eq!((l.rotate_size_mib, l.rotate_interval_s), (0, 0.0));
    assert_eq!(l.chunk_size_kib, 1024);
    assert_eq!(l.flush_interval_s, 1.0);
    assert_eq!(l.compression, delta_config::LogCompression::Zstd);
    assert_eq!(l.poll_interval_s, 0.001);
}
