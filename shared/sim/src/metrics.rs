//! Tracking and torque metrics of CONTROL.md §9, accumulated sample by sample in fixed memory.

use crate::CycleRecord;
use delta_robot::{DeltaKinematics, Vector3};
use serde::Serialize;

/// Every how many samples the Cartesian error is evaluated (CONTROL.md §9: every 10th).
pub const CARTESIAN_STRIDE: u64 = 10;

/// Summary metrics of one run, per joint where an array.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    pub cycles: u64,
    pub rms_error_rad: [f64; 3],
    pub max_error_rad: [f64; 3],
    pub rms_torque_nm: [f64; 3],
    pub rms_correction_nm: [f64; 3],
    /// Total variation of the applied torque Σ|τ_k − τ_{k−1}| [N·m].
    pub tv_nm: [f64; 3],
    /// Total variation of the inverse-dynamics torque along the reference [N·m].
    pub tv_id_nm: [f64; 3],
    /// Chattering index TV(τ)/TV(τ_id).
    pub ci: [f64; 3],
    /// RMS of |FK(q_k) − P_d,k| [mm].
    pub cart_rms_mm: f64,
    /// Cartesian samples whose measured q could not be assembled (counted, not hidden).
    pub cart_failures: u64,
    /// Whether every recorded value was finite.
    pub all_finite: bool,
}

/// Tracking error and torque statistics: the part of the metrics a real-time controller keeps
/// too. One implementation for both, so a lockstep run and the offline run agree to the bit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingStats {
    n: u64,
    sq_error: Vector3<f64>,
    max_error: Vector3<f64>,
    sq_torque: Vector3<f64>,
}

impl TrackingStats {
    pub const fn new() -> Self {
        Self {
            n: 0,
            sq_error: Vector3::new(0.0, 0.0, 0.0),
            max_error: Vector3::new(0.0, 0.0, 0.0),
            sq_torque: Vector3::new(0.0, 0.0, 0.0),
        }
    }

    /// One sample: tracking error e = q − q_d and applied torque.
    pub fn add(&mut self, error: &Vector3<f64>, torque: &Vector3<f64>) {
        self.n += 1;
        self.sq_error += error.component_mul(error);
        self.max_error = self.max_error.sup(&error.abs());
        self.sq_torque += torque.component_mul(torque);
    }

    pub fn samples(&self) -> u64 {
        self.n
    }

    fn rms(&self, v: &Vector3<f64>) -> [f64; 3] {
        (v / self.n.max(1) as f64).map(f64::sqrt).into()
    }

    pub fn rms_error_rad(&self) -> [f64; 3] {
        self.rms(&self.sq_error)
    }

    pub fn max_error_rad(&self) -> [f64; 3] {
        self.max_error.into()
    }

    pub fn rms_torque_nm(&self) -> [f64; 3] {
        self.rms(&self.sq_torque)
    }
}

/// Streaming accumulator behind [`Metrics`].
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    kinematics: DeltaKinematics,
    tracking: TrackingStats,
    sq_correction: Vector3<f64>,
    tv: Vector3<f64>,
    tv_id: Vector3<f64>,
    previous: Option<(Vector3<f64>, Vector3<f64>)>,
    sq_cart: f64,
    n_cart: u64,
    cart_failures: u64,
    all_finite: bool,
}

impl MetricsAccumulator {
    pub fn new(kinematics: DeltaKinematics) -> Self {
        Self {
            kinematics,
            tracking: TrackingStats::new(),
            sq_correction: Vector3::zeros(),
            tv: Vector3::zeros(),
            tv_id: Vector3::zeros(),
            previous: None,
            sq_cart: 0.0,
            n_cart: 0,
            cart_failures: 0,
            all_finite: true,
        }
    }

    pub fn add(&mut self, r: &CycleRecord) {
        let e = r.measured.q - r.reference.q;
        let finite = e
            .iter()
            .chain(r.tau.iter())
            .chain(r.measured.qdot.iter())
            .all(|x| x.is_finite());
        self.all_finite &= finite;
        self.tracking.add(&e, &r.tau);
        let corr = r.tau - r.tau_id;
        self.sq_correction += corr.component_mul(&corr);
        if let Some((tau_prev, id_prev)) = self.previous {
            self.tv += (r.tau - tau_prev).abs();
            self.tv_id += (r.tau_id - id_prev).abs();
        }
        self.previous = Some((r.tau, r.tau_id));
        if r.cycle.is_multiple_of(CARTESIAN_STRIDE) {
            match self.kinematics.fk(&r.measured.q) {
                Ok(p) => {
                    self.sq_cart += (p - r.p_d).norm_squared();
                    self.n_cart += 1;
                }
                Err(_) => self.cart_failures += 1,
            }
        }
    }

    pub fn finish(&self) -> Metrics {
        let t = &self.tracking;
        let ci = self.tv.component_div(&self.tv_id);
        Metrics {
            cycles: t.samples(),
            rms_error_rad: t.rms_error_rad(),
            max_error_rad: t.max_error_rad(),
            rms_torque_nm: t.rms_torque_nm(),
            rms_correction_nm: t.rms(&self.sq_correction),
            tv_nm: self.tv.into(),
            tv_id_nm: self.tv_id.into(),
            ci: ci.into(),
            cart_rms_mm: 1000.0 * (self.sq_cart / self.n_cart.max(1) as f64).sqrt(),
            cart_failures: self.cart_failures,
            all_finite: self.all_finite,
        }
    }
}
