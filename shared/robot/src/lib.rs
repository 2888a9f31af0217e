//! Delta robot math of `docs/CONTROL.md` §2 and §3: geometry, kinematics, the lumped-mass
//! dynamics model and the simulated plant.
//!
//! Everything here is plain functions over plain data: no I/O, no clocks, no allocation. The offline
//! simulation and the real-time services call the very same code.

pub mod dynamics;
pub mod elementary;
pub mod geometry;
pub mod kinematics;
pub mod plant;

pub use dynamics::{DeltaModel, MassParams, ModelNeeds, ModelParams, ModelTerms};
pub use geometry::Geometry;
pub use kinematics::{
    DeltaKinematics, JacobianTerms, KinematicsError, LimitViolation, Singularity, WorkspaceLimits,
};
pub use plant::{Plant, PlantError, PlantKnobs, PlantState};

pub use nalgebra::{Matrix3, Vector3};

/// Standard gravity used throughout CONTROL.md (§2.1) [m/s²].
pub const GRAVITY_MPS2: f64 = 9.81;

/// Joint-space reference at one control sample: q_d, q̇_d, q̈_d.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointReference {
    pub q: Vector3<f64>,
    pub qdot: Vector3<f64>,
    pub qddot: Vector3<f64>,
}
