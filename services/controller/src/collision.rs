//! Collision detection from the model: a generalised-momentum observer (De Luca's residual) per
//! joint, run in the slack of every cycle (after the torque is published), and the threshold
//! that makes a residual a controlled stop (`FaultCode::Collision`). Not a safety function: the
//! residual is every torque the controller's model does not explain, and a stop on it is a
//! controlled stop of this process, not a certified safe stop (docs/CONTROL.md §8.5).

pub use delta_config::CollisionSection;
use delta_protocol::{FaultCode, FaultRecord};
use delta_robot::{DeltaModel, JacobianTerms, Vector3};

/// The observer r = K_O (p(t) − ∫₀ᵗ (τ + Cᵀq̇ − G + r) ds − p(0)), p = M q̇, discretised on the
/// control period. τ is the torque the drives report as applied over [t_k−1, t_k) (a state's
/// `tau_measured`; the simulated drives' exact applied torque), not the one commanded: it stays
/// right when a command was late, delayed on the bus, or saturated by the drive. The model terms
/// Cᵀq̇ − G are integrated by the trapezoid between two cycles, r by the step. Without an
/// external torque and with an exact model r stays at 0; a constant external torque τ_ext drives
/// r to τ_ext as the first-order lag r_k = (1 − K_O·Ts) r_k−1 + K_O·Ts·τ_ext.
#[derive(Debug, Clone, Copy)]
pub struct MomentumObserver {
    gain_per_s: f64,
    period_s: f64,
    /// p(0) + ∫ (τ + Cᵀq̇ − G + r) up to the last cycle.
    integral: Vector3<f64>,
    residual: Vector3<f64>,
    last: Option<LastCycle>,
}

/// What the next cycle's update needs of the last one.
#[derive(Debug, Clone, Copy)]
struct LastCycle {
    cycle: u64,
    /// Cᵀq̇ − G at that cycle's state.
    model_torque: Vector3<f64>,
}

impl MomentumObserver {
    pub fn new(gain_per_s: f64, period_s: f64) -> Self {
        Self {
            gain_per_s,
            period_s,
            integral: Vector3::zeros(),
            residual: Vector3::zeros(),
            last: None,
        }
    }

    /// Starts again at the next update (r = 0 there): after a freeze, when no torque was
    /// applied for a while, the integral no longer describes the robot.
    pub fn reset(&mut self) {
        self.last = None;
        self.residual = Vector3::zeros();
    }

    /// The residual of the last update [N·m].
    pub fn residual(&self) -> &Vector3<f64> {
        &self.residual
    }

    /// Cycle `k`: the momentum p_k = M q̇, the model's torque Cᵀq̇ − G (minus its friction,
    /// when the model has one) at the state of k, and the torque `applied` over [t_k−1, t_k).
    /// A cycle that does not follow the last one (skipped states) starts the observer again
    /// from this state.
    pub fn update(
        &mut self,
        k: u64,
        momentum: &Vector3<f64>,
        model_torque: &Vector3<f64>,
        applied: &Vector3<f64>,
    ) -> &Vector3<f64> {
        match self.last {
            Some(last) if last.cycle + 1 == k => {
                let ts = self.period_s;
                self.integral +=
                    (applied + (last.model_torque + model_torque) * 0.5 + self.residual) * ts;
                self.residual = (momentum - self.integral) * self.gain_per_s;
            }
            _ => {
                self.integral = *momentum;
                self.residual = Vector3::zeros();
            }
        }
        self.last = Some(LastCycle {
            cycle: k,
            model_torque: *model_torque,
        });
        &self.residual
    }
}

/// The observer on the controller's model with `[controller.collision]`'s thresholds.
#[derive(Debug, Clone, Copy)]
pub struct CollisionMonitor {
    observer: MomentumObserver,
    threshold_nm: [f64; 3],
    /// The largest |r_i| seen per joint since the start [N·m]: the margin a run kept.
    peak_nm: [f64; 3],
}

impl CollisionMonitor {
    /// The monitor of `[controller.collision]`, `None` when it is disabled.
    pub fn from_config(c: &CollisionSection, period_s: f64) -> Option<Self> {
        c.enabled
            .then(|| Self::new(c.observer_gain_per_s, c.threshold_nm, period_s))
    }

    pub fn new(gain_per_s: f64, threshold_nm: [f64; 3], period_s: f64) -> Self {
        Self {
            observer: MomentumObserver::new(gain_per_s, period_s),
            threshold_nm,
            peak_nm: [0.0; 3],
        }
    }

    pub fn reset(&mut self) {
        self.observer.reset();
    }

    pub fn residual(&self) -> &Vector3<f64> {
        self.observer.residual()
    }

    /// The largest |r_i| per joint so far [N·m].
    pub fn peak_nm(&self) -> [f64; 3] {
        self.peak_nm
    }

    /// Cycle `k` on `model` at the Jacobian terms of its measured state, with its rates `qdot`,
    /// its gravity torque and the torque applied up to it (the state's `tau_measured`): the
    /// collision's fault record when a residual exceeds its threshold (the joint with the
    /// largest excess), else `None`.
    pub fn update(
        &mut self,
        model: &DeltaModel,
        k: u64,
        jacobian: &JacobianTerms,
        qdot: &Vector3<f64>,
        gravity: &Vector3<f64>,
        applied: &Vector3<f64>,
    ) -> Option<FaultRecord> {
        let (momentum, coriolis_t_qdot) = model.momentum_terms(jacobian, qdot);
        // The nominal model has no friction: friction is part of the residual (the threshold
        // sits above it, docs/CONTROL.md §8.5).
        let model_torque = coriolis_t_qdot - gravity;
        let r = *self.observer.update(k, &momentum, &model_torque, applied);
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..3 {
            let size = r[i].abs();
            self.peak_nm[i] = self.peak_nm[i].max(size);
            let excess = size / self.threshold_nm[i];
            if size > self.threshold_nm[i] && worst.is_none_or(|(_, e)| excess > e) {
                worst = Some((i, excess));
            }
        }
        worst.map(|(i, _)| {
            FaultRecord::new(
                FaultCode::Collision,
                k,
                Some(i as u8),
                r[i],
                self.threshold_nm[i],
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_robot::{Geometry, MassParams, Plant, PlantKnobs, PlantState};

    const TS: f64 = 0.0005;

    fn home() -> PlantState {
        let q = delta_robot::DeltaKinematics::new(Geometry::RL5)
            .ik(&Vector3::new(0.05, -0.03, -1.0))
            .unwrap();
        PlantState {
            q,
            qdot: Vector3::zeros(),
        }
    }

    /// The plant under a PD hold (so it keeps moving a little), watched by the observer on the
    /// plant's own model; `knobs` may push on the platform. The residual of every cycle.
    fn watch(knobs: PlantKnobs, cycles: usize) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let model = delta_robot::DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let start = home();
        let mut plant = Plant::from_model(model, knobs, 100.0, TS, start).unwrap();
        let mut monitor = CollisionMonitor::new(100.0, [1e9; 3], TS);
        let (mut residuals, mut external) = (Vec::new(), Vec::new());
        for k in 0..cycles {
            let s = *plant.state();
            let terms = model.terms(&s.q, &s.qdot).unwrap();
            let applied = *plant.last_applied();
            assert!(
                monitor
                    .update(
                        &model,
                        k as u64,
                        &terms.jacobian,
                        &s.qdot,
                        &terms.gravity,
                        &applied
                    )
                    .is_none()
            );
            // A slow sway about the start so that q̇, M and C change while it is watched.
            let target = start.q + Vector3::repeat(0.05 * (k as f64 * TS * 6.0).sin());
            let tau = terms.gravity + (target - s.q) * 400.0 - s.qdot * 20.0;
            residuals.push(*monitor.residual());
            let f = knobs
                .collision_force(k as f64 * TS, &terms.jacobian.p)
                .unwrap_or_else(Vector3::zeros);
            external.push(terms.jacobian.jacobian().tr_mul(&f));
            plant.step(&tau).unwrap();
        }
        (residuals, external)
    }

    fn quiet() -> PlantKnobs {
        PlantKnobs {
            disturbance_gain: 0.0,
            ..PlantKnobs::PAPER
        }
    }

    #[test]
    fn with_an_exact_model_and_no_external_force_the_residual_stays_near_zero() {
        let (r, _) = watch(quiet(), 4000);
        let worst = r.iter().map(|r| r.amax()).fold(0.0, f64::max);
        assert!(worst < 0.05, "largest residual {worst} N·m");
    }

    /// A constant force on the platform: the residual converges to Jᵀ F (the external joint
    /// torque), with the observer's time constant 1/K_O = 10 ms.
    #[test]
    fn a_known_external_torque_drives_the_residual_to_it() {
        let knobs = PlantKnobs {
            collision_time_s: 0.5,
            collision_force_n: [40.0, -25.0, 50.0],
            collision_duration_s: 1.0,
            ..quiet()
        };
        let (r, external) = watch(knobs, 2000);
        let start = (0.5 / TS) as usize;
        assert!(r[start - 1].amax() < 0.05, "{}", r[start - 1]);
        // Five time constants on: within 1 % of the external torque (the pose keeps moving, so
        // does Jᵀ F).
        for k in start + 100..2000 {
            let e = external[k];
            assert!(e.amax() > 5.0, "a torque worth detecting: {e}");
            assert!(
                (r[k] - e).amax() < 0.01 * e.amax() + 0.05,
                "cycle {k}: r {} vs Jᵀ F {}",
                r[k],
                e
            );
        }
        // One time constant after the start: about 1 − 1/e of it.
        let one = r[start + 20].component_div(&external[start + 20]);
        for i in 0..3 {
            assert!((one[i] - 0.632).abs() < 0.05, "{one}");
        }
    }

    #[test]
    fn a_residual_above_its_threshold_is_a_collision_on_that_joint() {
        let model = delta_robot::DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let s = home();
        let terms = model.terms(&s.q, &s.qdot).unwrap();
        let mut monitor = CollisionMonitor::new(100.0, [5.0, 1e9, 5.0], TS);
        let mut hit = None;
        // The commanded torque exceeds gravity by 20 N·m on joint 3 (index 2), but the robot
        // does not move: held by something the model does not know.
        let tau = terms.gravity + Vector3::new(0.0, 0.0, 20.0);
        for k in 0..200 {
            if let Some(f) =
                monitor.update(&model, k, &terms.jacobian, &s.qdot, &terms.gravity, &tau)
            {
                hit = Some(f);
                break;
            }
        }
        let f = hit.expect("detected");
        assert_eq!(f.fault_code(), Some(FaultCode::Collision));
        assert_eq!(f.joint, 2);
        assert!(f.value < -5.0, "the residual is −20 N·m's lag: {}", f.value);
        assert_eq!(f.limit, 5.0);
        assert!(monitor.peak_nm()[2] > 5.0 && monitor.peak_nm()[0] < 1e-9);
    }

    #[test]
    fn a_gap_in_the_cycles_starts_the_observer_again() {
        let mut o = MomentumObserver::new(100.0, TS);
        let (p, m, tau) = (Vector3::zeros(), Vector3::zeros(), Vector3::repeat(10.0));
        o.update(0, &p, &m, &tau);
        assert!(o.update(1, &p, &m, &tau).amax() > 0.0);
        assert_eq!(*o.update(5, &p, &m, &tau), Vector3::zeros());
        o.reset();
        assert_eq!(*o.residual(), Vector3::zeros());
    }
}
