//! The simulated plant of CONTROL.md §3.2: the lumped-mass model with the plant's own parameters
//! and model-error knobs, integrated by RK4 with four sub-steps per control period under a
//! zero-order-held, saturated torque.

use crate::dynamics::{DeltaModel, MassParams};
use crate::geometry::Geometry;
use crate::kinematics::KinematicsError;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

/// RK4 sub-steps per control period (CONTROL.md §3.2).
pub const RK4_SUBSTEPS: u32 = 4;

/// Longest transport delay the plant models, in control samples.
pub const MAX_TRANSPORT_DELAY: usize = 15;

/// Amplitude of the paper's disturbance before its gain k_d [N·m].
pub const DISTURBANCE_AMPLITUDE_NM: f64 = 0.002;

/// The plant's model-error knobs (CONTROL.md §3.2), unknown to the controllers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantKnobs {
    /// Extra payload on the platform, Δm [kg].
    pub extra_payload_kg: f64,
    /// Viscous friction per joint, b [N·m·s/rad].
    pub viscous_friction_nms_per_rad: f64,
    /// Coulomb friction per joint, F_c [N·m].
    pub coulomb_friction_nm: f64,
    /// Smoothing velocity of the Coulomb term, v_s [rad/s].
    pub coulomb_smoothing_radps: f64,
    /// Gain k_d on the paper's disturbance d(t).
    pub disturbance_gain: f64,
    /// Samples between the torque computed at t_k and its application.
    pub transport_delay_samples: usize,
    /// Encoder counts per joint revolution; 0 measures q exactly.
    pub encoder_counts_per_rev: u64,
    /// Initial joint offset from q_d(0) [rad].
    pub initial_offset_rad: [f64; 3],
    /// Factor on the upper arms' mass and inertia about their centre of mass (the plant's arms
    /// against the configured ones).
    pub upper_arm_mass_scale: f64,
    /// Factor on the forearm pairs' mass.
    pub forearm_mass_scale: f64,
    /// Factor on the travelling plate's mass.
    pub plate_mass_scale: f64,
    /// Start of an external force on the platform, a collision [s].
    #[serde(default)]
    pub collision_time_s: f64,
    /// That force in the base frame [N]; zero (the default): no collision.
    #[serde(default)]
    pub collision_force_n: [f64; 3],
    /// How long the force acts from `collision_time_s` [s]; 0 (the default): no collision.
    #[serde(default)]
    pub collision_duration_s: f64,
    /// Where the force acts: only while the platform is inside this box, its lowest and highest
    /// corners in the base frame [m]; absent: wherever the platform is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision_zone_m: Option<[[f64; 3]; 2]>,
}

impl PlantKnobs {
    /// The "paper" scenario: nominal plant plus the paper's disturbance.
    pub const PAPER: PlantKnobs = PlantKnobs {
        extra_payload_kg: 0.0,
        viscous_friction_nms_per_rad: 0.0,
        coulomb_friction_nm: 0.0,
        coulomb_smoothing_radps: 0.01,
        disturbance_gain: 1.0,
        transport_delay_samples: 0,
        encoder_counts_per_rev: 0,
        initial_offset_rad: [0.0; 3],
        upper_arm_mass_scale: 1.0,
        forearm_mass_scale: 1.0,
        plate_mass_scale: 1.0,
        collision_time_s: 0.0,
        collision_force_n: [0.0; 3],
        collision_duration_s: 0.0,
        collision_zone_m: None,
    };
    /// The "robust" scenario: +2 kg, friction and a 2 N·m disturbance.
    pub const ROBUST: PlantKnobs = PlantKnobs {
        extra_payload_kg: 2.0,
        viscous_friction_nms_per_rad: 2.0,
        coulomb_friction_nm: 3.0,
        coulomb_smoothing_radps: 0.01,
        disturbance_gain: 1000.0,
        transport_delay_samples: 0,
        encoder_counts_per_rev: 0,
        initial_offset_rad: [0.0; 3],
        upper_arm_mass_scale: 1.0,
        forearm_mass_scale: 1.0,
        plate_mass_scale: 1.0,
        collision_time_s: 0.0,
        collision_force_n: [0.0; 3],
        collision_duration_s: 0.0,
        collision_zone_m: None,
    };

    /// The "identify" scenario: a robot unlike its nominal model (the robust payload and friction,
    /// the arms 10 % heavier, the forearms and the plate 10 % lighter), measured through 20-bit
    /// encoders, with a tenth of the robust disturbance (0.2 N·m): what `deltactl identify` has to
    /// recover. (The robust 2 N·m at 0.4-0.5 Hz, slower than the poses change, trades k_arm
    /// against the torque offsets by up to 15 % in a 20 s log; docs/TUNING.md.)
    pub const IDENTIFY: PlantKnobs = PlantKnobs {
        disturbance_gain: 100.0,
        encoder_counts_per_rev: 1 << 20,
        upper_arm_mass_scale: 1.1,
        forearm_mass_scale: 0.9,
        plate_mass_scale: 0.9,
        ..PlantKnobs::ROBUST
    };

    /// The plant's true mass properties: `mass` with the knobs' mass scales applied.
    pub fn true_mass(&self, mass: &MassParams) -> MassParams {
        MassParams {
            upper_arm_mass_kg: mass.upper_arm_mass_kg * self.upper_arm_mass_scale,
            upper_arm_inertia_kgm2: mass.upper_arm_inertia_kgm2 * self.upper_arm_mass_scale,
            forearm_pair_mass_kg: mass.forearm_pair_mass_kg * self.forearm_mass_scale,
            plate_mass_kg: mass.plate_mass_kg * self.plate_mass_scale,
            ..*mass
        }
    }

    /// The paper's disturbance d(t) with this gain [N·m].
    pub fn disturbance(&self, t: f64) -> Vector3<f64> {
        Vector3::new((PI * t).cos(), (0.9 * PI * t).cos(), (0.8 * PI * t).cos())
            * (self.disturbance_gain * DISTURBANCE_AMPLITUDE_NM)
    }

    /// Whether the collision's time window holds `t`: from `collision_time_s` for
    /// `collision_duration_s`, and only with a non-zero force.
    pub fn collision_window(&self, t: f64) -> bool {
        self.collision_duration_s > 0.0
            && self.collision_force_n != [0.0; 3]
            && t >= self.collision_time_s
            && t < self.collision_time_s + self.collision_duration_s
    }

    /// The external force on the platform at `t` with the platform at `platform` [N]: the
    /// collision's force inside its window (and zone, if one is set), else none.
    pub fn collision_force(&self, t: f64, platform: &Vector3<f64>) -> Option<Vector3<f64>> {
        if !self.collision_window(t) {
            return None;
        }
        if let Some([lo, hi]) = self.collision_zone_m
            && !(0..3).all(|i| platform[i] >= lo[i] && platform[i] <= hi[i])
        {
            return None;
        }
        Some(Vector3::from(self.collision_force_n))
    }

    /// Viscous plus smoothed Coulomb friction torque at joint rates q̇ [N·m].
    pub fn friction(&self, qdot: &Vector3<f64>) -> Vector3<f64> {
        qdot.map(|w| {
            let coulomb = if self.coulomb_friction_nm == 0.0 {
                0.0
            } else {
                self.coulomb_friction_nm * (w / self.coulomb_smoothing_radps).tanh()
            };
            self.viscous_friction_nms_per_rad * w + coulomb
        })
    }
}

/// Joint angles and rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    pub q: Vector3<f64>,
    pub qdot: Vector3<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum PlantError {
    #[error("torque command for joint {} is not finite ({value}) at cycle {cycle}", .joint + 1)]
    NonFiniteTorque {
        cycle: u64,
        joint: usize,
        value: f64,
    },
    #[error("plant left the assemblable workspace at cycle {cycle}: {source}")]
    Kinematics { cycle: u64, source: KinematicsError },
    #[error("plant mass matrix is not positive definite at cycle {cycle}")]
    MassMatrix { cycle: u64 },
    #[error("transport delay {value} samples exceeds the supported {max}")]
    DelayTooLong { value: usize, max: usize },
}

/// The simulated drives and robot.
#[derive(Debug, Clone)]
pub struct Plant {
    model: DeltaModel,
    knobs: PlantKnobs,
    torque_limit_nm: f64,
    period_s: f64,
    state: PlantState,
    cycle: u64,
    delay_line: [Vector3<f64>; MAX_TRANSPORT_DELAY + 1],
    delay_head: usize,
    last_applied: Vector3<f64>,
    brakes: bool,
}

impl Plant {
    /// The plant of a robot with the given knobs (the mass scales applied to `mass`, the extra
    /// payload added to the platform).
    pub fn new(
        geometry: Geometry,
        mass: &MassParams,
        knobs: PlantKnobs,
        torque_limit_nm: f64,
        period_s: f64,
        initial: PlantState,
    ) -> Result<Self, PlantError> {
        let model = DeltaModel::new(geometry, &knobs.true_mass(mass), knobs.extra_payload_kg);
        Self::from_model(model, knobs, torque_limit_nm, period_s, initial)
    }

    /// The plant of an explicit model; `knobs.extra_payload_kg` and the mass scales are not
    /// applied again.
    pub fn from_model(
        model: DeltaModel,
        knobs: PlantKnobs,
        torque_limit_nm: f64,
        period_s: f64,
        initial: PlantState,
    ) -> Result<Self, PlantError> {
        if knobs.transport_delay_samples > MAX_TRANSPORT_DELAY {
            return Err(PlantError::DelayTooLong {
                value: knobs.transport_delay_samples,
                max: MAX_TRANSPORT_DELAY,
            });
        }
        Ok(Self {
            model,
            knobs,
            torque_limit_nm,
            period_s,
            state: initial,
            cycle: 0,
            delay_line: [Vector3::zeros(); MAX_TRANSPORT_DELAY + 1],
            delay_head: 0,
            last_applied: Vector3::zeros(),
            brakes: false,
        })
    }

    pub fn model(&self) -> &DeltaModel {
        &self.model
    }

    /// Exact state at t_k.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Current cycle k (the state is at t_k = k·Ts).
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    pub fn time(&self) -> f64 {
        self.cycle as f64 * self.period_s
    }

    /// Torque applied over the last period (after saturation and delay) [N·m].
    pub fn last_applied(&self) -> &Vector3<f64> {
        &self.last_applied
    }

    /// What the encoders report at t_k: q quantised when counts per revolution are set, exact q̇.
    pub fn measure(&self) -> PlantState {
        let counts = self.knobs.encoder_counts_per_rev;
        let q = if counts == 0 {
            self.state.q
        } else {
            let quantum = 2.0 * PI / counts as f64;
            self.state.q.map(|x| (x / quantum).round() * quantum)
        };
        PlantState {
            q,
            qdot: self.state.qdot,
        }
    }

    /// Saturates a torque command to ±τ_max; a non-finite command is an error, never applied.
    pub fn saturate(&self, tau_cmd: &Vector3<f64>) -> Result<Vector3<f64>, PlantError> {
        let mut out = *tau_cmd;
        for (joint, v) in out.iter_mut().enumerate() {
            if !v.is_finite() {
                return Err(PlantError::NonFiniteTorque {
                    cycle: self.cycle,
                    joint,
                    value: *v,
                });
            }
            *v = v.clamp(-self.torque_limit_nm, self.torque_limit_nm);
        }
        Ok(out)
    }

    /// q̈ at (q, q̇) under `drive`, the applied torque plus the disturbance at that time, and
    /// under the collision's force on the platform, τ_ext = Jᵀ F, while it acts. `sub_start`:
    /// the start of the RK4 sub-step, which decides whether the collision's window holds: the
    /// force is held over whole sub-steps, so that a step is never integrated across the force's
    /// jump (an end stage seeing it would push the step before its start).
    fn acceleration(
        &self,
        sub_start: f64,
        drive: &Vector3<f64>,
        q: &Vector3<f64>,
        qdot: &Vector3<f64>,
    ) -> Result<Vector3<f64>, PlantError> {
        let cycle = self.cycle;
        let kinematics = |source| PlantError::Kinematics { cycle, source };
        // Outside the collision's window the plant evaluates no more than it always did.
        let ((mass, coriolis_qdot, gravity), external) = if self.knobs.collision_window(sub_start) {
            let (dynamics, j, platform) = self
                .model
                .dynamics_with_jacobian(q, qdot)
                .map_err(kinematics)?;
            let external = self
                .knobs
                .collision_force(sub_start, &platform)
                .map_or_else(Vector3::zeros, |f| j.tr_mul(&f));
            (dynamics, external)
        } else {
            let dynamics = self.model.dynamics(q, qdot).map_err(kinematics)?;
            (dynamics, Vector3::zeros())
        };
        let rhs = drive + external - self.knobs.friction(qdot) - coriolis_qdot - gravity;
        let chol = mass.cholesky().ok_or(PlantError::MassMatrix { cycle })?;
        Ok(chol.solve(&rhs))
    }

    /// Engages or releases the joint brakes. With the brakes in, the joints are held where they
    /// are (rates zero) and no torque is applied: the drives' safe state after a quick stop.
    pub fn set_brakes(&mut self, engaged: bool) {
        self.brakes = engaged;
        if engaged {
            self.state.qdot = Vector3::zeros();
        }
    }

    pub fn brakes_engaged(&self) -> bool {
        self.brakes
    }

    /// Advances from t_k to t_{k+1} under the torque command computed at t_k.
    pub fn step(&mut self, tau_cmd: &Vector3<f64>) -> Result<(), PlantError> {
        let saturated = self.saturate(tau_cmd)?;
        if self.brakes {
            self.last_applied = Vector3::zeros();
            self.cycle += 1;
            return Ok(());
        }
        let delay = self.knobs.transport_delay_samples;
        let applied = if delay == 0 {
            saturated
        } else {
            // The line holds the last `delay` commands; the oldest leaves as the newest enters.
            let oldest = self.delay_line[self.delay_head];
            self.delay_line[self.delay_head] = saturated;
            self.delay_head = (self.delay_head + 1) % delay;
            oldest
        };
        let h = self.period_s / f64::from(RK4_SUBSTEPS);
        let t0 = self.time();
        let (mut q, mut w) = (self.state.q, self.state.qdot);
        // The torque plus the disturbance d(t); the two midpoint stages share one evaluation.
        let drive = |t: f64| applied + self.knobs.disturbance(t);
        for sub in 0..RK4_SUBSTEPS {
            let t = t0 + f64::from(sub) * h;
            let midpoint_drive = drive(t + h / 2.0);
            let k1q = w;
            let k1w = self.acceleration(t, &drive(t), &q, &w)?;
            let q2 = q + k1q * (h / 2.0);
            let w2 = w + k1w * (h / 2.0);
            let k2w = self.acceleration(t, &midpoint_drive, &q2, &w2)?;
            let q3 = q + w2 * (h / 2.0);
            let w3 = w + k2w * (h / 2.0);
            let k3w = self.acceleration(t, &midpoint_drive, &q3, &w3)?;
            let q4 = q + w3 * h;
            let w4 = w + k3w * h;
            let k4w = self.acceleration(t, &drive(t + h), &q4, &w4)?;
            q += (k1q + w2 * 2.0 + w3 * 2.0 + w4) * (h / 6.0);
            w += (k1w + k2w * 2.0 + k3w * 2.0 + k4w) * (h / 6.0);
        }
        self.state = PlantState { q, qdot: w };
        self.last_applied = applied;
        self.cycle += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::DeltaKinematics;

    fn home_state() -> PlantState {
        let q = DeltaKinematics::new(Geometry::RL5)
            .ik(&Vector3::new(0.0, 0.0, -1.0))
            .unwrap();
        PlantState {
            q,
            qdot: Vector3::zeros(),
        }
    }

    fn plant(knobs: PlantKnobs) -> Plant {
        Plant::new(
            Geometry::RL5,
            &MassParams::RL5,
            knobs,
            100.0,
            0.0005,
            home_state(),
        )
        .unwrap()
    }

    fn gravity_hold(p: &Plant) -> Vector3<f64> {
        let s = p.state();
        p.model().terms(&s.q, &s.qdot).unwrap().gravity
    }

    #[test]
    fn gravity_torque_holds_the_robot_still() {
        let mut p = plant(PlantKnobs {
            disturbance_gain: 0.0,
            ..PlantKnobs::PAPER
        });
        let hold = gravity_hold(&p);
        let q0 = p.state().q;
        for _ in 0..200 {
            p.step(&hold).unwrap();
        }
        assert!(
            (p.state().q - q0).amax() < 1e-12,
            "drifted {}",
            p.state().q - q0
        );
        assert_eq!(p.cycle(), 200);
    }

    fn collision(time_s: f64, force_n: [f64; 3], duration_s: f64) -> PlantKnobs {
        PlantKnobs {
            disturbance_gain: 0.0,
            collision_time_s: time_s,
            collision_force_n: force_n,
            collision_duration_s: duration_s,
            ..PlantKnobs::PAPER
        }
    }

    /// Held by its gravity torque, the robot stays put until the force starts; over its first
    /// period it accelerates as M⁻¹ Jᵀ F, and it feels nothing once the window is over.
    #[test]
    fn a_collision_force_acts_as_jacobian_transpose_torque_in_its_window() {
        let force = [30.0, -20.0, 50.0];
        // Cycle 10 starts the window (t = 5 ms); it lasts two periods.
        let mut p = plant(collision(0.005, force, 0.001));
        let hold = gravity_hold(&p);
        let q0 = p.state().q;
        for _ in 0..10 {
            p.step(&hold).unwrap();
        }
        assert!((p.state().q - q0).amax() < 1e-12, "moved before the force");
        let terms = p.model().terms(&q0, &Vector3::zeros()).unwrap();
        let expected = terms
            .mass
            .cholesky()
            .unwrap()
            .solve(&terms.jacobian.jacobian().tr_mul(&Vector3::from(force)));
        p.step(&hold).unwrap();
        let qddot = p.state().qdot / 0.0005;
        assert!(
            (qddot - expected).amax() < 1e-3 * expected.amax(),
            "q̈ {qddot} vs M⁻¹JᵀF {expected}"
        );
        p.step(&hold).unwrap();
        let after = p.state().qdot;
        for _ in 0..5 {
            p.step(&hold).unwrap();
        }
        // Out of the window the only torques are the hold and the (changing) gravity: the rate
        // changes by far less than during the impact.
        assert!(
            (p.state().qdot - after).amax() < 0.1 * after.amax(),
            "{} then {}",
            after,
            p.state().qdot
        );
    }

    #[test]
    fn a_collision_zone_confines_the_force_to_the_box() {
        let force = [0.0, 0.0, 50.0];
        let mut knobs = collision(0.0, force, 1.0);
        // The platform stands at z = -1.0: a box below it never holds it.
        knobs.collision_zone_m = Some([[-1.0, -1.0, -1.3], [1.0, 1.0, -1.1]]);
        let mut away = plant(knobs);
        knobs.collision_zone_m = Some([[-1.0, -1.0, -1.1], [1.0, 1.0, -0.9]]);
        let mut inside = plant(knobs);
        let hold = gravity_hold(&away);
        let q0 = away.state().q;
        for _ in 0..20 {
            away.step(&hold).unwrap();
            inside.step(&hold).unwrap();
        }
        assert!((away.state().q - q0).amax() < 1e-12);
        assert!((inside.state().q - q0).amax() > 1e-6);
    }

    #[test]
    fn no_force_or_no_duration_is_no_collision() {
        assert!(!PlantKnobs::PAPER.collision_window(0.0));
        assert!(!collision(0.0, [0.0; 3], 1.0).collision_window(0.5));
        assert!(!collision(0.0, [1.0, 0.0, 0.0], 0.0).collision_window(0.0));
        let k = collision(1.0, [1.0, 0.0, 0.0], 0.5);
        assert!(!k.collision_window(0.999));
        assert!(k.collision_window(1.0));
        assert!(!k.collision_window(1.5));
    }

    #[test]
    fn transport_delay_shifts_the_applied_torque() {
        let knobs = PlantKnobs {
            transport_delay_samples: 3,
            ..PlantKnobs::PAPER
        };
        let mut p = plant(knobs);
        let commands: Vec<Vector3<f64>> = (0..8)
            .map(|k| Vector3::new(-18.0 - k as f64, -18.0, -18.0))
            .collect();
        for (k, c) in commands.iter().enumerate() {
            p.step(c).unwrap();
            let want = if k < 3 {
                Vector3::zeros()
            } else {
                commands[k - 3]
            };
            assert_eq!(*p.last_applied(), want, "cycle {k}");
        }
    }

    #[test]
    fn saturation_clamps_and_rejects_non_finite() {
        let mut p = plant(PlantKnobs::PAPER);
        p.step(&Vector3::new(500.0, -500.0, 3.0)).unwrap();
        assert_eq!(*p.last_applied(), Vector3::new(100.0, -100.0, 3.0));
        let err = p.step(&Vector3::new(0.0, f64::NAN, 0.0)).unwrap_err();
        assert!(
            matches!(
                err,
                PlantError::NonFiniteTorque {
                    joint: 1,
                    cycle: 1,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(
            p.cycle(),
            1,
            "a rejected command does not advance the plant"
        );
    }

    #[test]
    fn brakes_hold_the_joints_and_apply_no_torque() {
        let mut p = plant(PlantKnobs::PAPER);
        for _ in 0..50 {
            p.step(&Vector3::zeros()).unwrap();
        }
        assert!(p.state().qdot.norm() > 0.0, "falling without torque");
        p.set_brakes(true);
        let q = p.state().q;
        for _ in 0..50 {
            p.step(&Vector3::new(100.0, 100.0, 100.0)).unwrap();
        }
        assert_eq!(p.state().q, q);
        assert_eq!(p.state().qdot, Vector3::zeros());
        assert_eq!(*p.last_applied(), Vector3::zeros());
        assert_eq!(p.cycle(), 100);
        p.set_brakes(false);
        p.step(&Vector3::zeros()).unwrap();
        assert!(p.state().qdot.norm() > 0.0);
    }

    #[test]
    fn encoder_quantisation_rounds_to_counts() {
        let counts = 1 << 20;
        let p = plant(PlantKnobs {
            encoder_counts_per_rev: counts,
            ..PlantKnobs::PAPER
        });
        let quantum = 2.0 * PI / counts as f64;
        let m = p.measure();
        for i in 0..3 {
            let n = m.q[i] / quantum;
            assert!((n - n.round()).abs() < 1e-6);
            assert!((m.q[i] - p.state().q[i]).abs() <= quantum / 2.0);
        }
    }

    #[test]
    fn disturbance_and_friction_follow_the_spec() {
        let d = PlantKnobs::ROBUST.disturbance(1.0);
        assert!((d[0] - 2.0 * (PI).cos()).abs() < 1e-12);
        assert!((d[1] - 2.0 * (0.9 * PI).cos()).abs() < 1e-12);
        let f = PlantKnobs::ROBUST.friction(&Vector3::new(1.0, -1.0, 0.0));
        assert!((f[0] - (2.0 + 3.0 * (100.0f64).tanh())).abs() < 1e-12);
        assert!((f[1] + f[0]).abs() < 1e-12);
        assert_eq!(f[2], 0.0);
        assert!(
            Plant::new(
                Geometry::RL5,
                &MassParams::RL5,
                PlantKnobs {
                    transport_delay_samples: 16,
                    ..PlantKnobs::PAPER
                },
                100.0,
                0.0005,
                home_state()
            )
            .is_err()
        );
    }
}
