//! Tracking and torque metrics of spec §6, accumulated sample by sample in fixed memory.

use crate::CycleRecord;
use delta_robot::{DeltaKinematics, Vector3};
use serde::Serialize;

/// Every how many samples the Cartesian error is evaluated (spec §6: every 10th is enough).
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

/// Streaming accumulator behind [`Metrics`].
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    kinematics: DeltaKinematics,
    n: u64,
    sq_error: Vector3<f64>,
    max_error: Vector3<f64>,
    sq_torque: Vector3<f64>,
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
            n: 0,
            sq_error: Vector3::zeros(),
            max_error: Vector3::zeros(),
            sq_torque: Vector3::zeros(),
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
        self.n += 1;
        self.sq_error += e.component_mul(&e);
        self.max_error = self.max_error.sup(&e.abs());
        self.sq_torque += r.tau.component_mul(&r.tau);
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
        let n = self.n.max(1) as f64;
        let rms = |v: &Vector3<f64>| -> [f64; 3] { (v / n).map(f64::sqrt).into() };
        let ci = self.tv.component_div(&self.tv_id);
        Metrics {
            cycles: self.n,
            rms_error_rad: rms(&self.sq_error),
            max_error_rad: self.max_error.into(),
            rms_torque_nm: rms(&self.sq_torque),
            rms_correction_nm: rms(&self.sq_correction),
            tv_nm: self.tv.into(),
            tv_id_nm: self.tv_id.into(),
            ci: ci.into(),
            cart_rms_mm: 1000.0 * (self.sq_cart / self.n_cart.max(1) as f64).sqrt(),
            cart_failures: self.cart_failures,
            all_finite: self.all_finite,
        }
    }
}
