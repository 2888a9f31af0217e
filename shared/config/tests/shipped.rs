//! The shipped `config/delta-rt.toml` holds exactly the values of docs/CONTROL.md.

use delta_config::{CellConfig, ConfigError, DEFAULT_RELATIVE_PATH, trajectory_kind};
use delta_law::{Bound, ControllerKind, GainProfile, GainSpec, Shape, toml_float};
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
    assert_eq!(c.scenarios.len(), 3);
    assert_eq!(*c.scenario("paper").unwrap(), PlantKnobs::PAPER);
    assert_eq!(*c.scenario("robust").unwrap(), PlantKnobs::ROBUST);
    assert_eq!(*c.scenario("identify").unwrap(), PlantKnobs::IDENTIFY);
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

/// A declared range in the short form the shipped file's comments write it, `_` standing for the
/// symbol: `>= 0`, `0 < _ < 2`, `0 <= _ <= b_max`, `1..100000` for a count.
fn short_form(spec: &GainSpec) -> String {
    let allowed = spec
        .allowed_in(&GainProfile::TABLE1)
        .expect("a number has a range");
    let side = |b: Bound| match b {
        Bound::None => None,
        Bound::Open(v) => Some(("<", toml_float(v))),
        Bound::Closed(v) => Some(("<=", toml_float(v))),
        Bound::OpenKey(_, key) => Some(("<", key.to_string())),
        Bound::ClosedKey(_, key) => Some(("<=", key.to_string())),
    };
    match (side(allowed.lo), side(allowed.hi)) {
        (Some((_, lo)), Some((_, hi))) if spec.shape() == Shape::Samples => format!("{lo}..{hi}"),
        (Some((op, lo)), None) => format!("{} {lo}", op.replace('<', ">")),
        (Some((lo_op, lo)), Some((hi_op, hi))) => format!("{lo} {lo_op} _ {hi_op} {hi}"),
        (None, hi) => panic!("{}: no lower bound ({hi:?})", spec.name),
    }
}

/// The unit and the range in the comment of every gain of the shipped profiles are the declared
/// ones (delta_law::spec), the range after the last `;`, with the key's symbol in place of its
/// name (`0 < λ < 2`); a switch states no range.
#[test]
fn gain_comments_state_the_declared_unit_and_range() {
    let text = std::fs::read_to_string(shipped_path()).unwrap();
    let mut law = None;
    let mut seen = 0;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        if let Some(header) = t.strip_prefix('[') {
            let header = header.split(']').next().unwrap_or("");
            law = header
                .strip_prefix("profiles.")
                .and_then(|rest| rest.rsplit_once('.'))
                .and_then(|(_, section)| {
                    ControllerKind::ALL
                        .into_iter()
                        .find(|k| k.section() == section)
                });
            continue;
        }
        let (Some(law), Some((assignment, comment))) = (law, t.split_once('#')) else {
            continue;
        };
        let key = assignment.split('=').next().unwrap_or("").trim();
        let at = format!("line {}: {key}", i + 1);
        let spec = law
            .gain(key)
            .unwrap_or_else(|| panic!("{at} is not a declared gain of {law:?}"));
        let comment = comment.trim();
        seen += 1;
        if spec.shape() == Shape::Switch {
            assert!(!comment.contains(';'), "{at}: a switch has no range");
            continue;
        }
        assert!(
            comment.contains(&format!("[{}]", spec.unit)),
            "{at}: the comment does not give the unit [{}]: {comment}",
            spec.unit
        );
        let (_, range) = comment
            .rsplit_once(';')
            .unwrap_or_else(|| panic!("{at}: no range after a `;`: {comment}"));
        let mut tokens: Vec<&str> = range.split_whitespace().collect();
        if tokens.len() == 5 {
            tokens[2] = "_";
        }
        assert_eq!(
            tokens.join(" ").to_lowercase(),
            short_form(spec),
            "{at}: the comment's range is not the declared one"
        );
    }
    let per_profile: usize = ControllerKind::ALL.iter().map(|k| k.gains().len()).sum();
    assert_eq!(seen, 2 * per_profile, "every gain of both profiles");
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
