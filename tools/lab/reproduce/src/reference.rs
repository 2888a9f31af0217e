//! Published numbers the measured ones are set beside: the paper's Table 2 and the independent
//! reference implementation of CONTROL.md §10.

use super::Combo;
use delta_config::CellConfig;
use delta_control::ControllerKind;
use delta_trajectory::{DoorPath, Trajectory};

/// One row of the paper's Table 2 (its error column says "m"; the values are radians,
/// CONTROL.md §12.19).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperRow {
    pub controller: ControllerKind,
    /// RMS joint tracking error, joints 1#, 2#, 3# [rad].
    pub rms_error_rad: [f64; 3],
    /// RMS joint torque [N·m] (not comparable with any gravity-loaded Delta robot,
    /// CONTROL.md §12.19).
    pub rms_torque_nm: [f64; 3],
}

/// Table 2 of Zhu, He & Li (2024), in its row order.
pub const PAPER_TABLE2: [PaperRow; 4] = [
    PaperRow {
        controller: ControllerKind::Pid,
        rms_error_rad: [0.0043, 0.0010, 0.0032],
        rms_torque_nm: [0.0098, 0.0085, 0.0063],
    },
    PaperRow {
        controller: ControllerKind::Instsmc,
        rms_error_rad: [0.0025, 0.0015, 0.0021],
        rms_torque_nm: [0.0093, 0.0053, 0.0083],
    },
    PaperRow {
        controller: ControllerKind::Fopid,
        rms_error_rad: [0.0016, 0.0018, 0.0013],
        rms_torque_nm: [0.0123, 0.0054, 0.0120],
    },
    PaperRow {
        controller: ControllerKind::AbfNtsmc,
        rms_error_rad: [0.0013, 0.0010, 0.0005],
        rms_torque_nm: [0.0039, 0.0020, 0.0036],
    },
];

pub fn paper_row(controller: ControllerKind) -> &'static PaperRow {
    PAPER_TABLE2
        .iter()
        .find(|r| r.controller == controller)
        .unwrap_or(&PAPER_TABLE2[0])
}

/// The paper's Table 2 order from the largest to the smallest mean RMS error.
pub fn paper_error_ranking() -> Vec<ControllerKind> {
    let mut rows = PAPER_TABLE2.to_vec();
    rows.sort_by(|a, b| mean(&b.rms_error_rad).total_cmp(&mean(&a.rms_error_rad)));
    rows.iter().map(|r| r.controller).collect()
}

pub fn mean(v: &[f64; 3]) -> f64 {
    (v[0] + v[1] + v[2]) / 3.0
}

/// Chattering index as CONTROL.md §10 gives it: per joint, or one value for all joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RefCi {
    PerJoint([f64; 3]),
    Overall(f64),
}

/// One row of CONTROL.md §10 (door path, 10 s, the shipped robot, cell and profiles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecRow {
    pub scenario: &'static str,
    pub profile: &'static str,
    pub controller: ControllerKind,
    pub rms_error_rad: [f64; 3],
    pub rms_torque_nm: Option<[f64; 3]>,
    pub ci: RefCi,
}

const fn row(
    scenario: &'static str,
    profile: &'static str,
    controller: ControllerKind,
    rms_error_rad: [f64; 3],
    rms_torque_nm: Option<[f64; 3]>,
    ci: RefCi,
) -> SpecRow {
    SpecRow {
        scenario,
        profile,
        controller,
        rms_error_rad,
        rms_torque_nm,
        ci,
    }
}

use ControllerKind::{AbfNtsmc, Fopid, Instsmc, Pid};
use RefCi::{Overall, PerJoint};

/// CONTROL.md §10, as printed (2 to 3 significant digits).
pub const SPEC_SECTION7: [SpecRow; 12] = [
    row(
        "paper",
        "table1",
        Pid,
        [5.28e-2, 4.28e-2, 4.92e-2],
        Some([23.5, 19.3, 22.0]),
        PerJoint([2.0, 1.7, 1.9]),
    ),
    row(
        "paper",
        "table1",
        Fopid,
        [3.74e-2, 3.13e-2, 3.49e-2],
        Some([23.5, 19.9, 21.9]),
        PerJoint([2.2, 2.5, 2.0]),
    ),
    row(
        "paper",
        "table1",
        Instsmc,
        [1.10e-6, 1.17e-6, 1.47e-6],
        Some([20.1, 18.8, 19.6]),
        PerJoint([37.0, 73.0, 67.0]),
    ),
    row(
        "paper",
        "table1",
        AbfNtsmc,
        [2.85e-7, 1.49e-7, 1.15e-7],
        Some([20.1, 18.8, 19.6]),
        PerJoint([1.0, 1.0, 1.0]),
    ),
    row(
        "robust",
        "table1",
        Pid,
        [6.3e-2, 5.2e-2, 5.9e-2],
        None,
        PerJoint([2.0, 1.6, 1.9]),
    ),
    row(
        "robust",
        "table1",
        Fopid,
        [4.9e-2, 3.8e-2, 4.4e-2],
        None,
        PerJoint([3.1, 2.7, 2.8]),
    ),
    row(
        "robust",
        "table1",
        Instsmc,
        [9.5e-2, 9.0e-2, 8.2e-2],
        None,
        Overall(1.1),
    ),
    row(
        "robust",
        "table1",
        AbfNtsmc,
        [2.1e-4, 1.9e-4, 9.7e-5],
        None,
        PerJoint([272.0, 534.0, 337.0]),
    ),
    row(
        "robust",
        "recommended",
        Pid,
        [2.8e-3, 1.2e-3, 2.3e-3],
        None,
        Overall(1.4),
    ),
    row(
        "robust",
        "recommended",
        Fopid,
        [2.0e-3, 1.0e-3, 1.6e-3],
        None,
        Overall(1.5),
    ),
    row(
        "robust",
        "recommended",
        Instsmc,
        [2.1e-4, 2.1e-4, 2.1e-4],
        None,
        Overall(1.3),
    ),
    row(
        "robust",
        "recommended",
        AbfNtsmc,
        [2.5e-4, 2.4e-4, 1.2e-4],
        None,
        Overall(1.3),
    ),
];

/// Relative deviation above which a measured value is flagged against CONTROL.md §10.
pub const SPEC_TOLERANCE: f64 = 0.05;

/// Horizon of the CONTROL.md §10 runs [s].
pub const SPEC_DURATION_S: f64 = 10.0;

/// The CONTROL.md §10 row for a run, when the run is the one §10 describes: the shipped robot and
/// cell, the door path of §4.2, 10 s, and the named scenario and profile holding the documented
/// values.
pub fn spec_row(
    config: &CellConfig,
    duration_s: f64,
    combo: &Combo,
    controller: ControllerKind,
) -> Option<&'static SpecRow> {
    let spec = CellConfig::spec();
    let same_cell = config.robot.geometry == spec.robot.geometry
        && config.robot.mass == spec.robot.mass
        && config.cell.control_period_s == spec.cell.control_period_s
        && config.cell.torque_limit_nm == spec.cell.torque_limit_nm;
    let same_run = (duration_s - SPEC_DURATION_S).abs() < 1e-9
        && combo.trajectory == Trajectory::Door(DoorPath::SPEC)
        && spec.scenarios.get(&combo.scenario) == Some(&combo.knobs)
        && spec.profiles.get(&combo.profile) == Some(&combo.gains);
    if !(same_cell && same_run) {
        return None;
    }
    SPEC_SECTION7.iter().find(|r| {
        r.scenario == combo.scenario && r.profile == combo.profile && r.controller == controller
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_control::GainProfile;
    use delta_robot::PlantKnobs;

    #[test]
    fn paper_ranking_is_pid_instsmc_fopid_abf() {
        assert_eq!(paper_error_ranking(), [Pid, Instsmc, Fopid, AbfNtsmc]);
    }

    #[test]
    fn spec_rows_apply_only_to_the_spec_run() {
        let c = CellConfig::spec();
        let combo = |scenario: &str, knobs, profile: &str, gains| Combo {
            scenario: scenario.into(),
            path: "door".into(),
            profile: profile.into(),
            knobs,
            trajectory: Trajectory::Door(DoorPath::SPEC),
            gains,
        };
        let t1 = GainProfile::TABLE1;
        let paper = combo("paper", PlantKnobs::PAPER, "table1", t1);
        let hit = spec_row(&c, 10.0, &paper, Pid);
        assert_eq!(hit.map(|r| r.rms_error_rad[0]), Some(5.28e-2));
        assert!(spec_row(&c, 2.5, &paper, Pid).is_none());
        let relabelled = combo("paper", PlantKnobs::ROBUST, "table1", t1);
        assert!(spec_row(&c, 10.0, &relabelled, Pid).is_none());
        // CONTROL.md §10 has no row for the paper scenario with the recommended profile.
        let rec = combo(
            "paper",
            PlantKnobs::PAPER,
            "recommended",
            GainProfile::RECOMMENDED,
        );
        assert!(spec_row(&c, 10.0, &rec, Pid).is_none());
    }
}
