//! The value checks run after serde: every float finite and in its range, the cross-key rules, the
//! geometry closure and the workspace of every trajectory. The first breach is returned as one
//! error naming the key path, the value and the allowed range.

use crate::error::ConfigError;
use crate::{
    CellConfig, CellSection, REQUIRED_PROFILES, REQUIRED_SCENARIOS, REQUIRED_TRAJECTORIES,
};
use delta_law::spec::Access;
use delta_law::{Allowed, Bound, ControllerKind, GainProfile};
use delta_robot::plant::MAX_TRANSPORT_DELAY;
use delta_robot::{
    DeltaKinematics, Geometry, MassParams, ModelParams, PlantKnobs, Vector3, WorkspaceLimits,
};
use delta_trajectory::{CirclePath, DoorPath, Trajectory};
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::Path;

/// Longest cell name [characters].
pub const CELL_NAME_MAX_LEN: usize = delta_names::MAX_CELL_NAME_LEN;
/// Shortest control period accepted [s] (100 kHz; bounds the cost of the workspace check).
pub const CONTROL_PERIOD_MIN_S: f64 = 1e-5;
/// Longest control period accepted [s].
pub const CONTROL_PERIOD_MAX_S: f64 = 0.01;
/// The gains' own bound, declared with them in delta-law.
pub use delta_law::GL_MEMORY_MAX_SAMPLES;
/// Smallest and largest factor a scenario puts on a mass of the robot (`*_mass_scale`).
pub const MASS_SCALE_RANGE: (f64, f64) = (0.5, 2.0);
/// Largest initial joint offset of a scenario [rad].
pub const INITIAL_OFFSET_MAX_RAD: f64 = 0.25;
/// Largest component of a scenario's collision force [N] (a plant of this size stalls well below).
pub const COLLISION_FORCE_MAX_N: f64 = 10_000.0;
/// `[controller.collision].observer_gain_per_s` [1/s].
pub const COLLISION_GAIN_RANGE_PER_S: Allowed = Allowed::closed(1.0, 1000.0);
/// Largest observer gain times control period (see `Checker::collision`).
pub const COLLISION_GAIN_PERIOD_MAX: f64 = 0.5;
/// Longest move, dwell or ramp of a trajectory [s] (bounds the cost of the workspace check).
pub const TRAJECTORY_DURATION_MAX_S: f64 = 60.0;
/// Slowest and fastest final rate of a circle [rad/s].
pub const CIRCLE_RATE_RANGE_RADPS: (f64, f64) = (0.1, 100.0);
/// Shortest and longest `[ipc].cycle_creation_timeout_ms` [ms]. iceoryx2 retries every 1 ms, so
/// 1 ms is one retry; above 1 s a broken peer would stall a cycle past any watchdog.
pub const CYCLE_CREATION_TIMEOUT_RANGE_MS: (u32, u32) = (1, 1000);

/// How every error message of a file prints a float; defined with the ranges, in delta-law.
pub use delta_law::toml_float;

/// A value computed from others, rounded to 12 significant digits so that `0.33 - 0.125` prints
/// as `0.205`.
pub fn derived_float(v: f64) -> String {
    toml_float(format!("{v:.11e}").parse().unwrap_or(v))
}

/// The checks of one file.
struct Checker<'a> {
    file: &'a Path,
}

/// The last segment of a key path without an index: `kp` for `profiles.table1.pid.kp[2]`.
fn leaf(key: &str) -> &str {
    let last = key.rsplit('.').next().unwrap_or(key);
    last.split('[').next().unwrap_or(last)
}

impl Checker<'_> {
    fn invalid(
        &self,
        key: impl Into<String>,
        value: impl Into<String>,
        allowed: impl Into<String>,
    ) -> ConfigError {
        ConfigError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            value: value.into(),
            allowed: allowed.into(),
        }
    }

    fn float(&self, key: &str, v: f64, allowed: Allowed) -> Result<(), ConfigError> {
        if allowed.admits(v) {
            Ok(())
        } else {
            Err(self.invalid(key, toml_float(v), allowed.describe(leaf(key))))
        }
    }

    /// A per-joint array: the error names the index (`kp[2]`).
    fn joints(&self, key: &str, v: &[f64; 3], allowed: Allowed) -> Result<(), ConfigError> {
        for (i, x) in v.iter().enumerate() {
            self.float(&format!("{key}[{i}]"), *x, allowed)?;
        }
        Ok(())
    }

    fn count(&self, key: &str, v: usize, lo: usize, hi: usize) -> Result<(), ConfigError> {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(key, v.to_string(), format!("{lo} <= {} <= {hi}", leaf(key))))
        }
    }

    /// A count against a declared range (printed as the integer it is).
    fn samples(&self, key: &str, v: usize, allowed: Allowed) -> Result<(), ConfigError> {
        if allowed.admits(v as f64) {
            Ok(())
        } else {
            Err(self.invalid(key, v.to_string(), allowed.describe(leaf(key))))
        }
    }

    fn cell(&self, cell: &CellSection) -> Result<(), ConfigError> {
        // delta-names owns the rule: the name becomes a segment of every service name.
        if delta_names::CellName::new(&cell.name).is_err() {
            return Err(self.invalid(
                "cell.name",
                format!("{:?}", cell.name),
                format!(
                    "1 to {CELL_NAME_MAX_LEN} characters from a-z 0-9 _ -, not starting with _ or -"
                ),
            ));
        }
        self.float(
            "cell.control_period_s",
            cell.control_period_s,
            Allowed::closed(CONTROL_PERIOD_MIN_S, CONTROL_PERIOD_MAX_S),
        )?;
        self.float(
            "cell.torque_limit_nm",
            cell.torque_limit_nm,
            Allowed::POSITIVE,
        )
    }

    /// Lengths positive; the forearm longer than the radial gap |R − r| (so the platform can hang
    /// below the elbows); and the platform straight below the base centre at z = −l reachable by
    /// the knee-out inverse kinematics with a regular Jacobian.
    fn geometry(&self, g: &Geometry) -> Result<(), ConfigError> {
        let p = "robot.geometry";
        self.float(
            &format!("{p}.base_radius_m"),
            g.base_radius_m,
            Allowed::POSITIVE,
        )?;
        self.float(
            &format!("{p}.platform_radius_m"),
            g.platform_radius_m,
            Allowed::POSITIVE,
        )?;
        self.float(
            &format!("{p}.upper_arm_m"),
            g.upper_arm_m,
            Allowed::POSITIVE,
        )?;
        self.float(&format!("{p}.forearm_m"), g.forearm_m, Allowed::POSITIVE)?;
        let gap = (g.base_radius_m - g.platform_radius_m).abs();
        if g.forearm_m <= gap {
            return Err(self.invalid(
                format!("{p}.forearm_m"),
                toml_float(g.forearm_m),
                format!(
                    "forearm_m > |base_radius_m - platform_radius_m| ({})",
                    derived_float(gap)
                ),
            ));
        }
        let kinematics = DeltaKinematics::new(*g);
        let hang = Vector3::new(0.0, 0.0, -g.forearm_m);
        let closes = kinematics
            .ik(&hang)
            .and_then(|q| kinematics.terms_at(&q, &hang));
        if let Err(e) = closes {
            return Err(self.invalid(
                p,
                format!(
                    "{{ base_radius_m = {}, platform_radius_m = {}, upper_arm_m = {}, forearm_m = {} }}",
                    toml_float(g.base_radius_m),
                    toml_float(g.platform_radius_m),
                    toml_float(g.upper_arm_m),
                    toml_float(g.forearm_m)
                ),
                format!("the platform reachable at (0, 0, -forearm_m), straight below the base: {e}"),
            ));
        }
        Ok(())
    }

    fn mass(&self, m: &MassParams, g: &Geometry) -> Result<(), ConfigError> {
        let p = "robot.mass";
        let k = |name: &str| format!("{p}.{name}");
        self.float(
            &k("upper_arm_mass_kg"),
            m.upper_arm_mass_kg,
            Allowed::POSITIVE,
        )?;
        self.float(
            &k("upper_arm_com_m"),
            m.upper_arm_com_m,
            Allowed {
                lo: Bound::Closed(0.0),
                hi: Bound::ClosedKey(g.upper_arm_m, "upper_arm_m"),
            },
        )?;
        self.float(
            &k("upper_arm_com_offset_m"),
            m.upper_arm_com_offset_m,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(
            &k("upper_arm_inertia_kgm2"),
            m.upper_arm_inertia_kgm2,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(&k("gear_ratio"), m.gear_ratio, Allowed::POSITIVE)?;
        self.float(
            &k("gearbox_inertia_kgm2"),
            m.gearbox_inertia_kgm2,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(
            &k("rotor_inertia_kgm2"),
            m.rotor_inertia_kgm2,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(&k("elbow_mass_kg"), m.elbow_mass_kg, Allowed::NON_NEGATIVE)?;
        self.float(
            &k("forearm_pair_mass_kg"),
            m.forearm_pair_mass_kg,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(&k("plate_mass_kg"), m.plate_mass_kg, Allowed::POSITIVE)?;
        self.float(
            &k("forearm_elbow_share"),
            m.forearm_elbow_share,
            Allowed::closed(0.0, 1.0),
        )
    }

    /// `[robot.model]`: masses and inertia positive, friction not negative, offsets finite.
    fn model(&self, m: &ModelParams) -> Result<(), ConfigError> {
        let k = |name: &str| format!("robot.model.{name}");
        self.float(
            &k("arm_inertia_kgm2"),
            m.arm_inertia_kgm2,
            Allowed::POSITIVE,
        )?;
        self.float(
            &k("arm_static_moment_kgm"),
            m.arm_static_moment_kgm,
            Allowed::POSITIVE,
        )?;
        self.float(
            &k("platform_mass_kg"),
            m.platform_mass_kg,
            Allowed::POSITIVE,
        )?;
        self.joints(
            &k("coulomb_friction_nm"),
            &m.coulomb_friction_nm,
            Allowed::NON_NEGATIVE,
        )?;
        self.joints(
            &k("viscous_friction_nms_per_rad"),
            &m.viscous_friction_nms_per_rad,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(
            &k("coulomb_smoothing_radps"),
            m.coulomb_smoothing_radps,
            Allowed::POSITIVE,
        )?;
        self.joints(&k("torque_offset_nm"), &m.torque_offset_nm, Allowed::FINITE)
    }

    fn limits(&self, l: &WorkspaceLimits) -> Result<(), ConfigError> {
        let p = "robot.limits";
        self.float(
            &format!("{p}.joint_min_rad"),
            l.joint_min_rad,
            Allowed::closed(-PI, PI),
        )?;
        self.float(
            &format!("{p}.joint_max_rad"),
            l.joint_max_rad,
            Allowed {
                lo: Bound::OpenKey(l.joint_min_rad, "joint_min_rad"),
                hi: Bound::Closed(PI),
            },
        )?;
        self.float(
            &format!("{p}.joint_rate_max_radps"),
            l.joint_rate_max_radps,
            Allowed::POSITIVE,
        )?;
        self.float(&format!("{p}.min_mu_i"), l.min_mu_i, Allowed::UNIT_OPEN)?;
        self.float(&format!("{p}.min_mu_ii"), l.min_mu_ii, Allowed::UNIT_OPEN)?;
        self.float(
            &format!("{p}.max_cond_j"),
            l.max_cond_j,
            Allowed::above(1.0),
        )
    }

    fn scenario(&self, p: &str, s: &PlantKnobs) -> Result<(), ConfigError> {
        let k = |name: &str| format!("{p}.{name}");
        self.float(
            &k("extra_payload_kg"),
            s.extra_payload_kg,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(
            &k("viscous_friction_nms_per_rad"),
            s.viscous_friction_nms_per_rad,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(
            &k("coulomb_friction_nm"),
            s.coulomb_friction_nm,
            Allowed::NON_NEGATIVE,
        )?;
        self.float(
            &k("coulomb_smoothing_radps"),
            s.coulomb_smoothing_radps,
            Allowed::POSITIVE,
        )?;
        self.float(
            &k("disturbance_gain"),
            s.disturbance_gain,
            Allowed::NON_NEGATIVE,
        )?;
        self.count(
            &k("transport_delay_samples"),
            s.transport_delay_samples,
            0,
            MAX_TRANSPORT_DELAY,
        )?;
        self.joints(
            &k("initial_offset_rad"),
            &s.initial_offset_rad,
            Allowed::closed(-INITIAL_OFFSET_MAX_RAD, INITIAL_OFFSET_MAX_RAD),
        )?;
        for (name, value) in [
            ("upper_arm_mass_scale", s.upper_arm_mass_scale),
            ("forearm_mass_scale", s.forearm_mass_scale),
            ("plate_mass_scale", s.plate_mass_scale),
        ] {
            self.float(
                &k(name),
                value,
                Allowed::closed(MASS_SCALE_RANGE.0, MASS_SCALE_RANGE.1),
            )?;
        }
        self.float(
            &k("collision_time_s"),
            s.collision_time_s,
            Allowed::NON_NEGATIVE,
        )?;
        self.joints(
            &k("collision_force_n"),
            &s.collision_force_n,
            Allowed::closed(-COLLISION_FORCE_MAX_N, COLLISION_FORCE_MAX_N),
        )?;
        self.float(
            &k("collision_duration_s"),
            s.collision_duration_s,
            Allowed::NON_NEGATIVE,
        )?;
        if let Some([lo, hi]) = &s.collision_zone_m {
            self.joints(&k("collision_zone_m[0]"), lo, Allowed::FINITE)?;
            self.joints(&k("collision_zone_m[1]"), hi, Allowed::FINITE)?;
            if let Some(axis) = (0..3).find(|&i| lo[i] >= hi[i]) {
                return Err(self.invalid(
                    format!("{p}.collision_zone_m[1][{axis}]"),
                    toml_float(hi[axis]),
                    format!(
                        "collision_zone_m[1][{axis}] > collision_zone_m[0][{axis}] ({})",
                        toml_float(lo[axis])
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The gains of `law` in the order of its declaration, each against its declared range.
    fn gains(&self, p: &str, law: ControllerKind, g: &GainProfile) -> Result<(), ConfigError> {
        for spec in law.gains() {
            let Some(allowed) = spec.allowed_in(g) else {
                continue;
            };
            let key = format!("{p}.{}", spec.name);
            match spec.access {
                Access::Joints(get, _) => self.joints(&key, get(g), allowed)?,
                Access::Scalar(get, _) => self.float(&key, *get(g), allowed)?,
                Access::Samples(get, _) => self.samples(&key, *get(g), allowed)?,
                Access::Switch(..) => {}
            }
        }
        Ok(())
    }

    fn profile(&self, p: &str, g: &GainProfile) -> Result<(), ConfigError> {
        for law in ControllerKind::ALL {
            self.gains(&format!("{p}.{}", law.section()), law, g)?;
        }
        Ok(())
    }

    fn door(&self, p: &str, d: &DoorPath) -> Result<(), ConfigError> {
        self.joints(&format!("{p}.start_m"), &d.start_m, Allowed::FINITE)?;
        self.joints(&format!("{p}.end_m"), &d.end_m, Allowed::FINITE)?;
        self.float(&format!("{p}.lift_m"), d.lift_m, Allowed::NON_NEGATIVE)?;
        self.float(
            &format!("{p}.move_s"),
            d.move_s,
            Allowed {
                lo: Bound::Open(0.0),
                hi: Bound::Closed(TRAJECTORY_DURATION_MAX_S),
            },
        )?;
        self.float(
            &format!("{p}.dwell_s"),
            d.dwell_s,
            Allowed::closed(0.0, TRAJECTORY_DURATION_MAX_S),
        )
    }

    fn circle(&self, p: &str, c: &CirclePath) -> Result<(), ConfigError> {
        self.joints(&format!("{p}.centre_m"), &c.centre_m, Allowed::FINITE)?;
        self.float(&format!("{p}.radius_m"), c.radius_m, Allowed::POSITIVE)?;
        let (lo, hi) = CIRCLE_RATE_RANGE_RADPS;
        self.float(
            &format!("{p}.rate_radps"),
            c.rate_radps,
            Allowed::closed(lo, hi),
        )?;
        self.float(
            &format!("{p}.ramp_s"),
            c.ramp_s,
            Allowed {
                lo: Bound::Open(0.0),
                hi: Bound::Closed(TRAJECTORY_DURATION_MAX_S),
            },
        )
    }

    fn trajectory(&self, p: &str, t: &Trajectory) -> Result<(), ConfigError> {
        match t {
            Trajectory::Door(d) => self.door(p, d),
            Trajectory::Circle(c) => self.circle(p, c),
        }
    }

    /// `[controller.collision]`. The observer is a discrete first-order lag with pole
    /// 1 − K_O·Ts: K_O·Ts is kept at most [`COLLISION_GAIN_PERIOD_MAX`] so that it follows the
    /// torque smoothly (at 1 it would jump, above 2 diverge).
    fn collision(
        &self,
        c: &crate::CollisionSection,
        period_s: f64,
        torque_limit_nm: f64,
    ) -> Result<(), ConfigError> {
        let gain_key = "controller.collision.observer_gain_per_s";
        self.float(gain_key, c.observer_gain_per_s, COLLISION_GAIN_RANGE_PER_S)?;
        let product = c.observer_gain_per_s * period_s;
        if product > COLLISION_GAIN_PERIOD_MAX {
            return Err(self.invalid(
                gain_key,
                toml_float(c.observer_gain_per_s),
                format!(
                    "observer_gain_per_s × cell.control_period_s <= {COLLISION_GAIN_PERIOD_MAX} \
                     (observer_gain_per_s <= {} at {} s)",
                    derived_float(COLLISION_GAIN_PERIOD_MAX / period_s),
                    toml_float(period_s)
                ),
            ));
        }
        self.joints(
            "controller.collision.threshold_nm",
            &c.threshold_nm,
            Allowed::open(0.0, torque_limit_nm),
        )
    }

    fn required<V>(
        &self,
        section: &str,
        map: &BTreeMap<String, V>,
        names: &[&str],
    ) -> Result<(), ConfigError> {
        for name in names {
            if !map.contains_key(*name) {
                let all: Vec<String> = names.iter().map(|n| format!("[{section}.{n}]")).collect();
                return Err(ConfigError::Missing {
                    file: self.file.to_path_buf(),
                    key: format!("{section}.{name}"),
                    required: all.join(" and "),
                });
            }
        }
        Ok(())
    }
}

impl Checker<'_> {
    fn placement(&self, section: &str, p: &crate::RealtimePlacement) -> Result<(), ConfigError> {
        self.count(&format!("{section}.core"), p.core, 0, MAX_CORE_INDEX)?;
        let prio = p.fifo_priority;
        if !(1..=99).contains(&prio) {
            return Err(self.invalid(
                format!("{section}.fifo_priority"),
                prio.to_string(),
                "1 <= fifo_priority <= 99",
            ));
        }
        Ok(())
    }

    fn runtime(&self, r: &crate::RuntimeSections) -> Result<(), ConfigError> {
        let root = r.ipc.root_path.to_string_lossy();
        if !r.ipc.root_path.is_absolute() || !root.ends_with('/') {
            return Err(self.invalid(
                "ipc.root_path",
                format!("{root:?}"),
                "an absolute directory path ending in '/'",
            ));
        }
        if delta_names::check_ipc_prefix(&r.ipc.prefix).is_err() {
            return Err(self.invalid(
                "ipc.prefix",
                format!("{:?}", r.ipc.prefix),
                format!(
                    "1 to {} characters from A-Z a-z 0-9 _ -",
                    delta_names::MAX_PREFIX_LEN
                ),
            ));
        }
        if delta_names::check_root_and_prefix_len(&root, &r.ipc.prefix).is_err() {
            return Err(self.invalid(
                "ipc.root_path",
                format!("{root:?}"),
                format!(
                    "root_path and prefix together at most {} bytes (a Unix socket path limit); \
                     they are {}",
                    delta_names::MAX_ROOT_AND_PREFIX_LEN,
                    root.len() + r.ipc.prefix.len()
                ),
            ));
        }
        let (lo, hi) = CYCLE_CREATION_TIMEOUT_RANGE_MS;
        if !(lo..=hi).contains(&r.ipc.cycle_creation_timeout_ms) {
            return Err(self.invalid(
                "ipc.cycle_creation_timeout_ms",
                r.ipc.cycle_creation_timeout_ms.to_string(),
                format!("{lo} <= cycle_creation_timeout_ms <= {hi}"),
            ));
        }
        self.placement("controller", &r.controller.placement)?;
        self.float(
            "controller.stale_state_timeout_s",
            r.controller.stale_state_timeout_s,
            Allowed::closed(0.001, 10.0),
        )?;
        self.float(
            "controller.hold_deceleration_radps2",
            r.controller.hold_deceleration_radps2,
            Allowed::closed(0.1, 1000.0),
        )?;
        self.float(
            "controller.continuity_position_rad",
            r.controller.continuity_position_rad,
            Allowed::closed(1e-9, 0.1),
        )?;
        self.float(
            "controller.continuity_velocity_radps",
            r.controller.continuity_velocity_radps,
            Allowed::closed(1e-9, 1.0),
        )?;
        let c = &r.controller;
        if c.spin_lead_us > 100_000 {
            return Err(self.invalid(
                "controller.spin_lead_us",
                c.spin_lead_us.to_string(),
                "0 <= spin_lead_us <= 100000 (and below the cycle period)",
            ));
        }
        if !(1..=1000).contains(&c.max_consecutive_bad_samples) {
            return Err(self.invalid(
                "controller.max_consecutive_bad_samples",
                c.max_consecutive_bad_samples.to_string(),
                "1 <= max_consecutive_bad_samples <= 1000",
            ));
        }
        if !(1..=100_000).contains(&c.max_saturated_cycles) {
            return Err(self.invalid(
                "controller.max_saturated_cycles",
                c.max_saturated_cycles.to_string(),
                "1 <= max_saturated_cycles <= 100000",
            ));
        }
        self.placement("io", &r.io.placement)?;
        self.float(
            "io.watchdog_s",
            r.io.watchdog_s,
            Allowed::closed(0.001, 10.0),
        )?;
        self.float(
            "io.lockstep_timeout_s",
            r.io.lockstep_timeout_s,
            Allowed::closed(0.01, 600.0),
        )?;
        if r.planner.lookahead_cycles < 1 || r.planner.lookahead_cycles > PLANNER_LOOKAHEAD_MAX {
            return Err(self.invalid(
                "planner.lookahead_cycles",
                r.planner.lookahead_cycles.to_string(),
                format!("1 <= lookahead_cycles <= {PLANNER_LOOKAHEAD_MAX}"),
            ));
        }
        r.planner.limits.validate("planner", self.file)
    }
}

impl Checker<'_> {
    /// A value that is 0 (off) or inside `lo..=hi`.
    fn off_or_float(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if v == 0.0 || (v.is_finite() && (lo..=hi).contains(&v)) {
            return Ok(());
        }
        let name = leaf(key);
        Err(self.invalid(
            key,
            toml_float(v),
            format!(
                "{name} = 0 (off) or {} <= {name} <= {}",
                toml_float(lo),
                toml_float(hi)
            ),
        ))
    }

    fn logger(&self, l: &crate::LoggerSection, control_period_s: f64) -> Result<(), ConfigError> {
        if l.directory.as_os_str().is_empty() {
            return Err(self.invalid("logger.directory", "\"\"", "a non-empty directory path"));
        }
        if l.rotate_size_mib != 0 && !(1..=LOG_ROTATE_SIZE_MAX_MIB).contains(&l.rotate_size_mib) {
            return Err(self.invalid(
                "logger.rotate_size_mib",
                l.rotate_size_mib.to_string(),
                format!(
                    "rotate_size_mib = 0 (off) or 1 <= rotate_size_mib <= {LOG_ROTATE_SIZE_MAX_MIB}"
                ),
            ));
        }
        self.off_or_float(
            "logger.rotate_interval_s",
            l.rotate_interval_s,
            1.0,
            LOG_ROTATE_INTERVAL_MAX_S,
        )?;
        if !(LOG_CHUNK_MIN_KIB..=LOG_CHUNK_MAX_KIB).contains(&l.chunk_size_kib) {
            return Err(self.invalid(
                "logger.chunk_size_kib",
                l.chunk_size_kib.to_string(),
                format!("{LOG_CHUNK_MIN_KIB} <= chunk_size_kib <= {LOG_CHUNK_MAX_KIB}"),
            ));
        }
        self.float(
            "logger.flush_interval_s",
            l.flush_interval_s,
            Allowed::closed(0.05, 60.0),
        )?;
        poll_interval(
            self.file,
            "logger.poll_interval_s",
            l.poll_interval_s,
            control_period_s,
        )?;
        if l.max_total_mib != 0 {
            // The open file counts too: at most half the total, so that a closed one can stay.
            let hi = LOG_MAX_TOTAL_MAX_MIB;
            if !(2..=hi).contains(&l.max_total_mib) {
                return Err(self.invalid(
                    "logger.max_total_mib",
                    l.max_total_mib.to_string(),
                    format!("max_total_mib = 0 (unbounded) or 2 <= max_total_mib <= {hi}"),
                ));
            }
            if l.rotate_size_mib == 0 || l.rotate_size_mib > l.max_total_mib / 2 {
                return Err(self.invalid(
                    "logger.rotate_size_mib",
                    l.rotate_size_mib.to_string(),
                    format!(
                        "1 <= rotate_size_mib <= max_total_mib / 2 = {} (with logger.max_total_mib \
                         = {}, the open file counts too)",
                        l.max_total_mib / 2,
                        l.max_total_mib
                    ),
                ));
            }
        }
        self.off_or_float(
            "logger.max_age_h",
            l.max_age_h,
            LOG_MAX_AGE_MIN_H,
            LOG_MAX_AGE_MAX_H,
        )?;
        if l.max_age_h != 0.0
            && !(l.rotate_interval_s > 0.0 && l.rotate_interval_s <= l.max_age_h * 3600.0)
        {
            return Err(self.invalid(
                "logger.rotate_interval_s",
                toml_float(l.rotate_interval_s),
                format!(
                    "0 < rotate_interval_s <= max_age_h × 3600 = {} (with logger.max_age_h = {}, \
                     a file must close to grow old)",
                    derived_float(l.max_age_h * 3600.0),
                    toml_float(l.max_age_h)
                ),
            ));
        }
        if l.min_free_mib > LOG_MIN_FREE_MAX_MIB {
            return Err(self.invalid(
                "logger.min_free_mib",
                l.min_free_mib.to_string(),
                format!("min_free_mib = 0 (off) or 1 <= min_free_mib <= {LOG_MIN_FREE_MAX_MIB}"),
            ));
        }
        // Checked in either mode: a file switched to `flight` later must not start to fail.
        let (lo, hi) = LOG_FLIGHT_SECONDS_RANGE;
        self.float(
            "logger.flight_seconds",
            l.flight_seconds,
            Allowed::closed(lo, hi),
        )?;
        crate::decimation::validate_decimation(self.file, "logger.decimation", &l.decimation)
    }
}

/// Shortest and longest `logger.flight_seconds`: the ring holds 1.5 times this of every service
/// at full rate (BENCHMARKS.md has its memory per second).
pub const LOG_FLIGHT_SECONDS_RANGE: (f64, f64) = (0.1, 300.0);

/// The rule of an observer's drain interval (`logger.poll_interval_s`,
/// `bridge.poll_interval_s`): a subscriber holds MAX_SUBSCRIBER_BUFFER samples of a per-cycle
/// service, and draining at least four times per buffer's worth of cycles leaves room for a
/// stalled drain.
pub(crate) fn poll_interval(
    file: &Path,
    key: &str,
    v: f64,
    control_period_s: f64,
) -> Result<(), ConfigError> {
    let buffer = delta_protocol::services::MAX_SUBSCRIBER_BUFFER as f64;
    let hi = LOG_POLL_MAX_S.min(buffer / 4.0 * control_period_s);
    if !(v.is_finite() && (LOG_POLL_MIN_S..=hi).contains(&v)) {
        return Err(ConfigError::Invalid {
            file: file.to_path_buf(),
            key: key.to_string(),
            value: toml_float(v),
            allowed: format!(
                "{} <= {} <= {} (the smaller of {} s and {} control periods of \
                 cell.control_period_s = {}: a subscriber buffers {buffer} samples)",
                toml_float(LOG_POLL_MIN_S),
                leaf(key),
                derived_float(hi),
                toml_float(LOG_POLL_MAX_S),
                buffer / 4.0,
                toml_float(control_period_s)
            ),
        });
    }
    Ok(())
}

/// Largest `logger.max_total_mib` (16 TiB).
pub const LOG_MAX_TOTAL_MAX_MIB: u64 = 1 << 24;
/// Shortest and longest `logger.max_age_h` (3.6 s, ten years).
pub const LOG_MAX_AGE_MIN_H: f64 = 0.001;
pub const LOG_MAX_AGE_MAX_H: f64 = 87_600.0;
/// Largest `logger.min_free_mib` (1 TiB).
pub const LOG_MIN_FREE_MAX_MIB: u64 = 1 << 20;
/// Largest `logger.rotate_size_mib` (1 TiB).
pub const LOG_ROTATE_SIZE_MAX_MIB: u64 = 1 << 20;
/// Longest `logger.rotate_interval_s` (one week).
pub const LOG_ROTATE_INTERVAL_MAX_S: f64 = 604_800.0;
/// Smallest and largest `logger.chunk_size_kib`.
pub const LOG_CHUNK_MIN_KIB: u64 = 16;
pub const LOG_CHUNK_MAX_KIB: u64 = 65_536;
/// Shortest and longest `logger.poll_interval_s` (the longest also bounded by the control period).
pub const LOG_POLL_MIN_S: f64 = 0.0002;
pub const LOG_POLL_MAX_S: f64 = 0.02;

/// Highest CPU core index accepted in `core` keys.
pub const MAX_CORE_INDEX: usize = 1023;
/// Most cycles a planner may publish ahead (the controller's setpoint ring holds this many).
pub const PLANNER_LOOKAHEAD_MAX: u64 = 4096;

/// Checks the gains of one profile as loading `[profiles.<name>]` of `file` does; the first
/// breach names `profiles.<name>.<law>.<key>`, the value and the allowed range.
pub fn validate_profile(name: &str, profile: &GainProfile, file: &Path) -> Result<(), ConfigError> {
    Checker { file }.profile(&crate::entry_key("profiles", name), profile)
}

/// Runs every check in file order; returns the first breach.
pub(crate) fn validate(config: &CellConfig, file: &Path) -> Result<(), ConfigError> {
    let check = Checker { file };
    check.cell(&config.cell)?;
    check.geometry(&config.robot.geometry)?;
    check.mass(&config.robot.mass, &config.robot.geometry)?;
    check.limits(&config.robot.limits)?;
    if let Some(model) = &config.robot.model {
        check.model(model)?;
    }
    check.required("scenarios", &config.scenarios, &REQUIRED_SCENARIOS)?;
    for (name, scenario) in &config.scenarios {
        check.scenario(&crate::entry_key("scenarios", name), scenario)?;
    }
    check.required("profiles", &config.profiles, &REQUIRED_PROFILES)?;
    for (name, profile) in &config.profiles {
        check.profile(&crate::entry_key("profiles", name), profile)?;
    }
    check.required("trajectories", &config.trajectories, &REQUIRED_TRAJECTORIES)?;
    for (name, trajectory) in &config.trajectories {
        let key = crate::entry_key("trajectories", name);
        check.trajectory(&key, trajectory)?;
        trajectory
            .check_workspace(
                &config.robot.geometry,
                &config.robot.limits,
                config.cell.control_period_s,
            )
            .map_err(|source| ConfigError::Workspace {
                file: file.to_path_buf(),
                key,
                source,
            })?;
    }
    check.runtime(&config.runtime)?;
    check.logger(&config.runtime.logger, config.cell.control_period_s)?;
    check.collision(
        &config.runtime.controller.collision,
        config.cell.control_period_s,
        config.cell.torque_limit_nm,
    )?;
    crate::conveyor::validate(&config.conveyors, &config.cameras, file)?;
    // After the conveyors: a drive's `belt_encoder` names one of them, the bridge's vision input
    // needs one.
    if let Some(ethercat) = &config.ethercat {
        crate::ethercat::validate(
            ethercat,
            config.cell.torque_limit_nm,
            config.cell.control_period_s,
            &config.conveyors,
            file,
        )?;
    }
    if let Some(bridge) = &config.bridge {
        crate::bridge::validate(
            bridge,
            config.cell.control_period_s,
            config.conveyors.len(),
            file,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_floats_are_rounded_to_12_digits() {
        assert_eq!(derived_float(0.33 - 0.125), "0.205");
    }

    /// Every gain a law declares is checked, under its own key path: a gain the declaration gets
    /// and config forgets cannot be.
    #[test]
    fn every_declared_gain_is_checked_under_its_key_path() {
        let mut checked = 0;
        for law in ControllerKind::ALL {
            for spec in law.gains() {
                let mut g = GainProfile::RECOMMENDED;
                let path = format!("profiles.t.{}.{}", law.section(), spec.name);
                let key = match spec.access {
                    Access::Joints(_, set) => {
                        set(&mut g)[1] = f64::NAN;
                        format!("{path}[1]")
                    }
                    Access::Scalar(_, set) => {
                        *set(&mut g) = f64::NAN;
                        path
                    }
                    Access::Samples(_, set) => {
                        *set(&mut g) = usize::MAX;
                        path
                    }
                    Access::Switch(..) => continue,
                };
                match validate_profile("t", &g, Path::new("t.toml")) {
                    Err(ConfigError::Invalid { key: got, .. }) => assert_eq!(got, key),
                    other => panic!("{key}: {other:?}"),
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 3 + 6 + 7 + 14);
    }

    #[test]
    fn leaf_strips_path_and_index() {
        assert_eq!(leaf("profiles.table1.pid.kp[2]"), "kp");
        assert_eq!(leaf("cell.name"), "name");
    }
}
