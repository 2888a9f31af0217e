//! `[robot.model]` and `[robot] model_file`: an identified model replaces the nominal one of
//! `[robot.mass]` in `CellConfig::model`, and a bad one is refused by file, key and range.

use delta_config::{CellConfig, ConfigError};
use delta_robot::{Geometry, MassParams, ModelParams, Vector3};
use std::path::{Path, PathBuf};

fn shipped_text() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
    std::fs::read_to_string(path).unwrap()
}

struct Dir(PathBuf);
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn dir(name: &str) -> Dir {
    let d = std::env::temp_dir().join(format!("delta-config-model-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Dir(d)
}

const MODEL: &str = "[robot.model]\narm_inertia_kgm2 = 1.1\narm_static_moment_kgm = 1.36\n\
platform_mass_kg = 5.57\ncoulomb_friction_nm = [3.0, 3.0, 3.0]\n\
viscous_friction_nms_per_rad = [2.0, 2.0, 2.0]\ncoulomb_smoothing_radps = 0.01\n\
torque_offset_nm = [0.0, 0.0, 0.0]\n";

/// The shipped file with `line` added to `[robot]`.
fn with_robot_line(line: &str) -> String {
    shipped_text().replacen(
        "[robot.geometry]",
        &format!("[robot]\n{line}\n\n[robot.geometry]"),
        1,
    )
}

#[test]
fn without_a_model_the_cell_uses_the_nominal_one() {
    let c = CellConfig::from_toml_str(&shipped_text(), Path::new("cell.toml")).unwrap();
    assert_eq!(c.robot.model, None);
    assert_eq!(
        c.model_params(),
        ModelParams::nominal(&Geometry::RL5, &MassParams::RL5)
    );
}

#[test]
fn a_model_file_replaces_the_nominal_model() {
    let d = dir("file");
    std::fs::write(d.0.join("model.toml"), format!("# identified\n{MODEL}")).unwrap();
    let cfg = d.0.join("cell.toml");
    std::fs::write(&cfg, with_robot_line("model_file = \"model.toml\"")).unwrap();
    let c = CellConfig::load(&cfg).unwrap();
    let m = c.robot.model.unwrap();
    assert_eq!(m.platform_mass_kg, 5.57);
    let model = c.model(0.5);
    assert_eq!(model.lumped().m_p, 5.57 + 0.5);
    assert_eq!(model.lumped().i_arm, 1.1);
    let q = c
        .model(0.0)
        .kinematics()
        .ik(&Vector3::new(0.0, 0.0, -1.0))
        .unwrap();
    assert!(c.model(0.0).gravity(&q).is_ok());
    // Inline, the same.
    let inline = shipped_text().replacen("[robot.limits]", &format!("{MODEL}\n[robot.limits]"), 1);
    let c2 = CellConfig::from_toml_str(&inline, Path::new("cell.toml")).unwrap();
    assert_eq!(c2.robot.model, Some(m));
}

#[test]
fn a_bad_model_is_refused_by_file_key_and_range() {
    let bad = MODEL.replace("platform_mass_kg = 5.57", "platform_mass_kg = -1.0");
    let inline = shipped_text().replacen("[robot.limits]", &format!("{bad}\n[robot.limits]"), 1);
    let e = CellConfig::from_toml_str(&inline, Path::new("cell.toml")).unwrap_err();
    match &e {
        ConfigError::Invalid { key, value, .. } => {
            assert_eq!(
                (key.as_str(), value.as_str()),
                ("robot.model.platform_mass_kg", "-1")
            )
        }
        other => panic!("{other}"),
    }
    let d = dir("missing");
    let cfg = d.0.join("cell.toml");
    std::fs::write(&cfg, with_robot_line("model_file = \"nowhere.toml\"")).unwrap();
    let e = CellConfig::load(&cfg).unwrap_err();
    assert!(
        matches!(&e, ConfigError::Io { path, .. } if path.ends_with("nowhere.toml")),
        "{e}"
    );
    // An unknown key in the model file names that file.
    std::fs::write(
        d.0.join("m.toml"),
        MODEL.replace("platform_mass_kg", "plate_kg"),
    )
    .unwrap();
    std::fs::write(&cfg, with_robot_line("model_file = \"m.toml\"")).unwrap();
    let e = CellConfig::load(&cfg).unwrap_err().to_string();
    assert!(e.contains("m.toml") && e.contains("plate_kg"), "{e}");
    // Both forms at once: refused.
    let both = with_robot_line("model_file = \"m.toml\"").replacen(
        "[robot.limits]",
        &format!("{MODEL}\n[robot.limits]"),
        1,
    );
    let e = CellConfig::from_toml_str(&both, Path::new("cell.toml")).unwrap_err();
    assert!(e.to_string().contains("robot.model_file"), "{e}");
}
