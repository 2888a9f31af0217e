//! Offline closed-loop simulation (CONTROL.md §5.1, §10) and the metrics of CONTROL.md §9.
//!
//! The loop below is the reference semantics of one control cycle: measure at t_k, compute with
//! the reference at t_k, saturate, post-update, step the plant over [t_k, t_{k+1}). The real-time
//! services split exactly these calls between processes, which is why a lockstep run reproduces
//! this simulation bit for bit. The controller publishes the torque between `compute` (the O(1)
//! heads of the fractional sums) and `post_update` (the GL push, which sums the tails of the next
//! sample); the arithmetic is the same whichever side of the publish each call runs on.

pub mod metrics;

pub use metrics::{Metrics, MetricsAccumulator, TrackingStats};

use delta_control::{ControlError, ControlLaw, Controller, ControllerKind, GainProfile};
use delta_robot::{
    DeltaModel, Geometry, JointReference, KinematicsError, MassParams, PlantError, PlantKnobs,
    PlantState, Vector3, plant::Plant,
};
use delta_trajectory::{CartesianReference, Trajectory};
use thiserror::Error;

/// Everything one closed-loop run needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSetup {
    pub geometry: Geometry,
    pub mass: MassParams,
    pub knobs: PlantKnobs,
    pub gains: GainProfile,
    pub controller: ControllerKind,
    pub trajectory: Trajectory,
    pub period_s: f64,
    pub torque_limit_nm: f64,
    pub duration_s: f64,
}

impl SimSetup {
    /// Number of control samples N = round(duration / Ts).
    pub fn cycles(&self) -> u64 {
        (self.duration_s / self.period_s).round() as u64
    }

    /// The nominal model the controllers use (payload 0, no friction).
    pub fn nominal_model(&self) -> DeltaModel {
        DeltaModel::new(self.geometry, &self.mass, 0.0)
    }

    pub fn build_controller(&self) -> Controller {
        Controller::new(
            self.controller,
            &self.gains,
            self.nominal_model(),
            self.period_s,
        )
    }

    /// The plant at t = 0: q(0) = q_d(0) + offset, q̇(0) = 0.
    pub fn build_plant(&self) -> Result<Plant, SimError> {
        self.build_plant_for(&self.mass, &self.trajectory)
    }

    /// [`SimSetup::build_plant`] for a plant whose masses are `plant_mass` (the controllers keep
    /// `self.mass`: a model mass error) starting on `reference` at t = 0.
    pub fn build_plant_for(
        &self,
        plant_mass: &MassParams,
        reference: &dyn CartesianReference,
    ) -> Result<Plant, SimError> {
        let kin = *self.nominal_model().kinematics();
        let start = delta_trajectory::joint_reference(&kin, &reference.sample(0.0))
            .map_err(SimError::Reference0)?;
        let offset = Vector3::from(self.knobs.initial_offset_rad);
        let initial = PlantState {
            q: start.q + offset,
            qdot: Vector3::zeros(),
        };
        Ok(Plant::new(
            self.geometry,
            plant_mass,
            self.knobs,
            self.torque_limit_nm,
            self.period_s,
            initial,
        )?)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum SimError {
    #[error("trajectory start is not reachable: {0}")]
    Reference0(KinematicsError),
    #[error("reference at cycle {cycle} is not reachable: {source}")]
    Reference { cycle: u64, source: KinematicsError },
    #[error("controller failed at cycle {cycle}: {source}")]
    Control { cycle: u64, source: ControlError },
    #[error(transparent)]
    Plant(#[from] PlantError),
}

/// One control cycle as recorded (a row of the CSV files of `deltactl reproduce`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleRecord {
    pub cycle: u64,
    pub t: f64,
    pub reference: JointReference,
    /// Measured state at t_k.
    pub measured: PlantState,
    /// Controller output before saturation.
    pub tau_cmd: Vector3<f64>,
    /// Saturated command, applied over [t_k, t_{k+1}) (after the plant's transport delay, if any).
    pub tau: Vector3<f64>,
    /// Nominal inverse-dynamics torque along the reference.
    pub tau_id: Vector3<f64>,
    /// Platform reference P_d.
    pub p_d: Vector3<f64>,
    pub sliding: Vector3<f64>,
    pub b0: f64,
    pub b1: f64,
}

/// Nominal inverse-dynamics torque M q̈_d + C q̇_d + G along a reference.
pub fn inverse_dynamics_along(
    model: &DeltaModel,
    reference: &JointReference,
    p_d: &Vector3<f64>,
) -> Result<Vector3<f64>, KinematicsError> {
    let jac = model.kinematics().terms_at(&reference.q, p_d)?;
    Ok(model
        .terms_from(&jac, &reference.qdot)
        .inverse_dynamics(&reference.qddot))
}

/// Runs the closed loop for `setup.cycles()` samples, calling `record` once per cycle, and
/// returns the metrics.
pub fn run(setup: &SimSetup, record: impl FnMut(&CycleRecord)) -> Result<Metrics, SimError> {
    run_with(setup, &setup.mass, &setup.trajectory, record)
}

/// [`run`] on a plant whose masses are `plant_mass` while the controllers' nominal model keeps
/// `setup.mass` (a model mass error; `&setup.mass` for none), tracking `reference` instead of
/// `setup.trajectory` (a planned pick-and-place job, for instance).
pub fn run_with(
    setup: &SimSetup,
    plant_mass: &MassParams,
    reference: &dyn CartesianReference,
    mut record: impl FnMut(&CycleRecord),
) -> Result<Metrics, SimError> {
    let model = setup.nominal_model();
    let kin = *model.kinematics();
    let mut plant = setup.build_plant_for(plant_mass, reference)?;
    let mut controller = setup.build_controller();
    let mut metrics = MetricsAccumulator::new(kin);
    for cycle in 0..setup.cycles() {
        let t = cycle as f64 * setup.period_s;
        let sample = reference.sample(t);
        let reference = delta_trajectory::joint_reference(&kin, &sample)
            .map_err(|source| SimError::Reference { cycle, source })?;
        let measured = plant.measure();
        let step = controller
            .open_step(&measured, &reference, None, setup.torque_limit_nm)
            .map_err(|source| SimError::Control { cycle, source })?;
        // The drive's own limit is the controller's here: this clamps nothing more.
        let tau = plant.saturate(&step.tau)?;
        let tau_cmd = step.tau_cmd;
        controller.close_step(step);
        let tau_id = inverse_dynamics_along(&model, &reference, &sample.p)
            .map_err(|source| SimError::Reference { cycle, source })?;
        let diag = controller.diagnostics();
        let rec = CycleRecord {
            cycle,
            t,
            reference,
            measured,
            tau_cmd,
            tau,
            tau_id,
            p_d: sample.p,
            sliding: diag.sliding,
            b0: diag.b0,
            b1: diag.b1,
        };
        metrics.add(&rec);
        record(&rec);
        plant.step(&tau)?;
    }
    Ok(metrics.finish())
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_trajectory::{CartesianSample, DoorPath};

    fn setup() -> SimSetup {
        SimSetup {
            geometry: Geometry::RL5,
            mass: MassParams::RL5,
            knobs: PlantKnobs::ROBUST,
            gains: GainProfile::RECOMMENDED,
            controller: ControllerKind::AbfNtsmc,
            trajectory: Trajectory::Door(DoorPath::SPEC),
            period_s: 0.0005,
            torque_limit_nm: 100.0,
            duration_s: 0.3,
        }
    }

    /// A reference given as a closure, to show `run_with` follows it rather than the setup's.
    struct Sampled<F: Fn(f64) -> CartesianSample>(F);

    impl<F: Fn(f64) -> CartesianSample> CartesianReference for Sampled<F> {
        fn sample(&self, t: f64) -> CartesianSample {
            (self.0)(t)
        }
    }

    #[test]
    fn run_with_the_setup_s_own_plant_and_path_is_run() {
        let s = setup();
        let door = Sampled(|t| s.trajectory.sample(t));
        assert_eq!(
            run(&s, |_| {}).unwrap(),
            run_with(&s, &s.mass, &door, |_| {}).unwrap()
        );
    }

    #[test]
    fn a_heavier_plant_than_the_model_tracks_worse_and_the_reference_is_the_given_one() {
        let s = setup();
        let nominal = run(&s, |_| {}).unwrap();
        let heavy = MassParams {
            plate_mass_kg: s.mass.plate_mass_kg * 1.5,
            ..s.mass
        };
        let mismatched = run_with(&s, &heavy, &s.trajectory, |_| {}).unwrap();
        assert!(mismatched.rms_error_rad[0] > nominal.rms_error_rad[0]);
        let start = s.trajectory.sample(0.0);
        let still = Sampled(move |_| CartesianSample {
            p: start.p,
            v: Vector3::zeros(),
            a: Vector3::zeros(),
        });
        let mut references = Vec::new();
        run_with(&s, &s.mass, &still, |r| references.push(r.p_d)).unwrap();
        assert!(references.iter().all(|p| *p == start.p));
    }
}
