//! From logged samples to an identified model: filter, build the regressor, check the excitation,
//! fit with bounds, and the statistics of the fit.

use crate::filter::{Butterworth2, derivative};
use crate::regressor::{
    ARM_INERTIA, ARM_STATIC_MOMENT, COULOMB, PARAMETER_NAMES, PARAMETERS, PLATFORM_MASS, Regressor,
    Theta, VISCOUS, model_of, regressor,
};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use delta_robot::{DeltaKinematics, ModelParams, Vector3};
use nalgebra::{SMatrix, SymmetricEigen};
use thiserror::Error;

type Normal = SMatrix<f64, PARAMETERS, PARAMETERS>;

/// Largest condition number of the column-normalised regressor accepted by default: above it the
/// log does not excite the model enough for its parameters to mean anything (a parameter's
/// error is amplified up to this factor over the torque noise).
pub const MAX_CONDITION_NUMBER: f64 = 200.0;
/// Fewest seconds of usable samples (after the ends and the saturated samples are left out).
pub const MIN_USABLE_S: f64 = 2.0;
/// A singular value of the normalised regressor below this share of the largest is a direction
/// the log does not determine at all (reported as an unidentifiable combination).
pub const RANK_TOLERANCE: f64 = 1e-7;

/// One contiguous stretch of logged samples, `period_s` apart.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Segment {
    /// Measured joint angles [rad].
    pub q: Vec<[f64; 3]>,
    /// Measured joint rates [rad/s].
    pub qdot: Vec<[f64; 3]>,
    /// `tau[k]`: the torque applied over the period that ends at sample k (what the I/O process
    /// reports with state k) [N·m].
    pub tau: Vec<[f64; 3]>,
}

impl Segment {
    pub fn len(&self) -> usize {
        self.q.len()
    }

    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }

    pub fn push(&mut self, q: [f64; 3], qdot: [f64; 3], tau: [f64; 3]) {
        self.q.push(q);
        self.qdot.push(qdot);
        self.tau.push(tau);
    }
}

/// How a log is turned into a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Sample period of the log [s].
    pub period_s: f64,
    /// Cutoff of the zero-phase Butterworth filter on q̇ and τ [Hz].
    pub cutoff_hz: f64,
    /// The drives' torque limit: samples near a saturated one are left out [N·m].
    pub torque_limit_nm: f64,
    /// v_s of the Coulomb term tanh(q̇/v_s) [rad/s].
    pub coulomb_smoothing_radps: f64,
    /// Gravity [m/s²].
    pub gravity: f64,
    /// Largest condition number accepted ([`MAX_CONDITION_NUMBER`] by default).
    pub max_condition_number: f64,
}

impl Options {
    /// The defaults for a log of `period_s` from drives limited to `torque_limit_nm`.
    pub fn new(period_s: f64, torque_limit_nm: f64) -> Self {
        Self {
            period_s,
            cutoff_hz: 25.0,
            torque_limit_nm,
            coulomb_smoothing_radps: 0.01,
            gravity: delta_robot::GRAVITY_MPS2,
            max_condition_number: MAX_CONDITION_NUMBER,
        }
    }
}

/// Why a log gives no model.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum IdentifyError {
    #[error(
        "the filter cutoff {cutoff_hz} Hz is out of range (allowed: 0 < cutoff < {nyquist_hz} Hz, \
         the Nyquist frequency of the {period_s} s sample period)"
    )]
    Cutoff {
        cutoff_hz: f64,
        nyquist_hz: f64,
        period_s: f64,
    },
    #[error("sample {sample} of segment {segment} is not finite ({channel})")]
    NotFinite {
        segment: usize,
        sample: usize,
        channel: &'static str,
    },
    #[error(
        "the log is too short: {usable_s:.3} s of usable samples ({total_s:.3} s logged, \
         {saturated} samples at the torque limit left out), at least {required_s} s are needed"
    )]
    TooShort {
        usable_s: f64,
        total_s: f64,
        saturated: usize,
        required_s: f64,
    },
    #[error(
        "the log does not excite the model enough: the regressor's condition number is \
         {condition_number:.4e} (allowed: <= {limit}); least determined: {weakest}"
    )]
    NotExciting {
        condition_number: f64,
        limit: f64,
        weakest: String,
    },
    #[error("the bounded least-squares fit did not converge (solver status {status})")]
    Solver { status: String },
}

/// One parameter as identified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub value: f64,
    /// Standard deviation from the residual variance, σ² (WᵀW)⁻¹. The filtered samples are not
    /// independent, so it is a lower bound of the real uncertainty.
    pub std: f64,
}

/// Measured and predicted torque along the usable samples, for the report's figure.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// Time of each sample from its segment's start [s] plus the segments before it.
    pub t_s: Vec<f64>,
    /// Filtered measured torque [N·m].
    pub measured: Vec<[f64; 3]>,
    /// The identified model's torque at the filtered motion [N·m].
    pub predicted: Vec<[f64; 3]>,
}

/// An identified model and what the fit says about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// The model (its Coulomb smoothing the options').
    pub model: ModelParams,
    /// θ in the order of [`PARAMETER_NAMES`], each with its standard deviation.
    pub estimates: [Estimate; PARAMETERS],
    /// cond₂ of the regressor with its columns scaled to unit norm (scaling removes the units'
    /// share of the condition number, what is left is the excitation's).
    pub condition_number: f64,
    /// Singular values of that regressor, largest first.
    pub singular_values: Vec<f64>,
    /// Parameter combinations the log does not determine (singular value under
    /// [`RANK_TOLERANCE`] of the largest), e.g. `0.71 platform_mass_kg - 0.70 arm_inertia_kgm2`.
    pub unidentifiable: Vec<String>,
    /// Parameters that ended on their bound (the unconstrained optimum was not physical).
    pub at_bound: Vec<&'static str>,
    /// RMS of measured minus predicted torque per joint [N·m].
    pub residual_rms_nm: [f64; 3],
    /// Samples fitted, and samples left out (the ends, and near the torque limit).
    pub samples_used: usize,
    pub samples_trimmed: usize,
    pub samples_saturated: usize,
    pub trace: Trace,
}

/// Lower bound of each parameter: the masses and inertias positive, the friction not negative,
/// the offsets free.
fn lower_bound(index: usize) -> Option<f64> {
    match index {
        ARM_INERTIA | ARM_STATIC_MOMENT | PLATFORM_MASS => Some(1e-6),
        i if (COULOMB..VISCOUS + 3).contains(&i) => Some(0.0),
        _ => None,
    }
}

/// One usable sample: the regressor and the torque it is fitted to.
struct Row {
    t_s: f64,
    phi: Regressor,
    tau: Vector3<f64>,
}

/// The regressor rows of every usable sample, and the counts of those left out.
fn rows(
    kinematics: &DeltaKinematics,
    segments: &[Segment],
    options: &Options,
    filter: &Butterworth2,
) -> Result<(Vec<Row>, usize, usize, usize), IdentifyError> {
    let mut out = Vec::new();
    let (mut trimmed, mut saturated, mut total) = (0, 0, 0);
    let mut t_offset = 0.0;
    // Saturated samples spread over the filter's settling time on both sides: those are left out
    // too, as are the ends of each segment.
    let margin = filter.settle_samples();
    let limit = options.torque_limit_nm * (1.0 - 1e-9);
    for (s, segment) in segments.iter().enumerate() {
        let n = segment.len();
        total += n;
        for (k, ((q, w), tau)) in segment
            .q
            .iter()
            .zip(&segment.qdot)
            .zip(&segment.tau)
            .enumerate()
        {
            for (values, channel) in [(q, "q"), (w, "qdot"), (tau, "tau")] {
                if values.iter().any(|v| !v.is_finite()) {
                    return Err(IdentifyError::NotFinite {
                        segment: s,
                        sample: k,
                        channel,
                    });
                }
            }
        }
        let channel = |get: &dyn Fn(usize) -> f64| -> Vec<f64> {
            filter.filtfilt(&(0..n).map(get).collect::<Vec<_>>())
        };
        let mut q = [Vec::new(), Vec::new(), Vec::new()];
        let mut qdot = [Vec::new(), Vec::new(), Vec::new()];
        let mut qddot = [Vec::new(), Vec::new(), Vec::new()];
        let mut tau = [Vec::new(), Vec::new(), Vec::new()];
        let mut coulomb = [Vec::new(), Vec::new(), Vec::new()];
        for j in 0..3 {
            // The Coulomb column switches within v_s of a reversal, faster than the filter: it is
            // formed from the logged rates and then filtered like the torque it explains (Φθ is
            // linear in θ, so filtering Φ's column is filtering that share of τ). The smooth
            // columns are formed from the filtered motion.
            let smoothing = options.coulomb_smoothing_radps;
            coulomb[j] = channel(&|k| (segment.qdot[k][j] / smoothing).tanh());
            q[j] = channel(&|k| segment.q[k][j]);
            qdot[j] = channel(&|k| segment.qdot[k][j]);
            qddot[j] = derivative(&qdot[j], options.period_s);
            // The mean torque over the two periods around sample k, the window of the central
            // difference: τ[k] ends at t_k, τ[k+1] starts there.
            tau[j] = channel(&|k| {
                let next = segment.tau[(k + 1).min(n - 1)][j];
                0.5 * (segment.tau[k][j] + next)
            });
        }
        let mut blocked = vec![false; n];
        for k in 0..n {
            let at_limit = segment.tau[k].iter().any(|v| v.abs() >= limit);
            // A braked robot (every torque exactly 0) holds against gravity without the drives.
            let held = segment.tau[k].iter().all(|v| *v == 0.0);
            if at_limit || held {
                saturated += 1;
                for b in &mut blocked[k.saturating_sub(margin)..(k + margin + 1).min(n)] {
                    *b = true;
                }
            }
        }
        for k in 0..n {
            if k < margin || k + margin >= n {
                trimmed += 1;
                continue;
            }
            if blocked[k] {
                continue;
            }
            let at = |x: &[Vec<f64>; 3]| Vector3::new(x[0][k], x[1][k], x[2][k]);
            // A sample where the filtered pose does not assemble carries nothing to fit.
            let Ok(phi) = regressor(
                kinematics,
                options.gravity,
                options.coulomb_smoothing_radps,
                &at(&q),
                &at(&qdot),
                &at(&qddot),
            ) else {
                continue;
            };
            let mut phi = phi;
            for j in 0..3 {
                phi[(j, COULOMB + j)] = coulomb[j][k];
            }
            out.push(Row {
                t_s: t_offset + k as f64 * options.period_s,
                phi,
                tau: at(&tau),
            });
        }
        t_offset += n as f64 * options.period_s;
    }
    Ok((out, trimmed, saturated, total))
}

/// `0.71 platform_mass_kg - 0.70 arm_inertia_kgm2`: the parameters of a direction of θ, largest
/// share first.
fn combination(direction: &Theta) -> String {
    let mut terms: Vec<(usize, f64)> = direction
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, c)| c.abs() >= 0.1)
        .collect();
    terms.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
    let sign = terms.first().map_or(1.0, |t| t.1.signum());
    let mut out = String::new();
    for (n, (i, c)) in terms.iter().enumerate() {
        let c = c * sign;
        if n == 0 {
            out.push_str(&format!("{c:.2} {}", PARAMETER_NAMES[*i]));
        } else {
            let op = if c < 0.0 { '-' } else { '+' };
            out.push_str(&format!(" {op} {:.2} {}", c.abs(), PARAMETER_NAMES[*i]));
        }
    }
    out
}

/// The singular values of the column-normalised regressor and what follows from them.
pub(crate) struct Spectrum {
    pub condition_number: f64,
    pub singular_values: Vec<f64>,
    pub unidentifiable: Vec<String>,
    /// The least determined combination.
    pub weakest: String,
    /// A parameter whose column is zero (the log does not move it at all), if any.
    pub zero_column: Option<usize>,
    /// Column norms D of W.
    pub scale: Theta,
    /// D⁻¹ WᵀW D⁻¹.
    pub scaled: Normal,
    /// Its pseudo-inverse (nothing along an undetermined direction).
    pub inverse: Normal,
}

/// [`Spectrum`] of the regressor stacked from `rows`, through the normal matrix WᵀW summed over
/// them (W never formed whole); None without rows.
pub(crate) fn spectrum<'a>(rows: impl Iterator<Item = &'a Regressor>) -> Option<Spectrum> {
    let mut normal = Normal::zeros();
    let mut any = false;
    for phi in rows {
        normal += phi.tr_mul(phi);
        any = true;
    }
    if !any {
        return None;
    }
    let zero_column = (0..PARAMETERS).find(|&i| normal[(i, i)] <= 0.0);
    let scale = Theta::from_fn(|i, _| normal[(i, i)].sqrt().max(f64::MIN_POSITIVE));
    let scaled = Normal::from_fn(|i, j| normal[(i, j)] / (scale[i] * scale[j]));
    let eigen = SymmetricEigen::new(scaled);
    let mut order: Vec<usize> = (0..PARAMETERS).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let singular_values: Vec<f64> = order
        .iter()
        .map(|&i| eigen.eigenvalues[i].max(0.0).sqrt())
        .collect();
    let largest = singular_values[0];
    let smallest = singular_values[PARAMETERS - 1];
    let condition_number = if smallest > 0.0 && zero_column.is_none() {
        largest / smallest
    } else {
        f64::INFINITY
    };
    let direction = |i: usize| combination(&eigen.eigenvectors.column(i).into_owned());
    let unidentifiable = order
        .iter()
        .zip(&singular_values)
        .filter(|(_, s)| **s < RANK_TOLERANCE * largest)
        .map(|(&i, _)| direction(i))
        .collect();
    let weakest = direction(order[PARAMETERS - 1]);
    let inverse_eigen = eigen
        .eigenvalues
        .map(|l| if l > 0.0 { 1.0 / l } else { 0.0 });
    let inverse =
        eigen.eigenvectors * Normal::from_diagonal(&inverse_eigen) * eigen.eigenvectors.transpose();
    Some(Spectrum {
        condition_number,
        singular_values,
        unidentifiable,
        weakest,
        zero_column,
        scale,
        scaled,
        inverse,
    })
}

/// Identifies the lumped model of a robot of `kinematics` from `segments` of its log.
pub fn identify(
    kinematics: &DeltaKinematics,
    segments: &[Segment],
    options: &Options,
) -> Result<Identification, IdentifyError> {
    let filter =
        Butterworth2::new(options.cutoff_hz, options.period_s).ok_or(IdentifyError::Cutoff {
            cutoff_hz: options.cutoff_hz,
            nyquist_hz: 0.5 / options.period_s,
            period_s: options.period_s,
        })?;
    let (rows, trimmed, saturated, total) = rows(kinematics, segments, options, &filter)?;
    let usable_s = rows.len() as f64 * options.period_s;
    if usable_s < MIN_USABLE_S || rows.len() <= PARAMETERS {
        return Err(IdentifyError::TooShort {
            usable_s,
            total_s: total as f64 * options.period_s,
            saturated,
            required_s: MIN_USABLE_S,
        });
    }
    let Some(spectrum) = spectrum(rows.iter().map(|r| &r.phi)) else {
        return Err(IdentifyError::TooShort {
            usable_s,
            total_s: total as f64 * options.period_s,
            saturated,
            required_s: MIN_USABLE_S,
        });
    };
    if let Some(i) = spectrum.zero_column {
        return Err(IdentifyError::NotExciting {
            condition_number: f64::INFINITY,
            limit: options.max_condition_number,
            weakest: format!("{} (its regressor column is zero)", PARAMETER_NAMES[i]),
        });
    }
    let Spectrum {
        condition_number,
        singular_values,
        unidentifiable,
        weakest,
        scale,
        scaled,
        inverse,
        ..
    } = spectrum;
    // NaN (a degenerate log) is refused with the rest.
    if condition_number.is_nan() || condition_number > options.max_condition_number {
        return Err(IdentifyError::NotExciting {
            condition_number,
            limit: options.max_condition_number,
            weakest,
        });
    }
    let mut rhs = Theta::zeros();
    for row in &rows {
        rhs += row.phi.tr_mul(&row.tau);
    }
    let scaled_rhs = Theta::from_fn(|i, _| rhs[i] / scale[i]);
    let x = bounded_least_squares(&scaled, &scaled_rhs, &scale)?;
    let theta = Theta::from_fn(|i, _| x[i] / scale[i]);
    let at_bound: Vec<&'static str> = (0..PARAMETERS)
        .filter(|&i| lower_bound(i).is_some_and(|lo| theta[i] <= lo + 1e-9 * scale[i].recip()))
        .map(|i| PARAMETER_NAMES[i])
        .collect();
    // Residuals, per joint and in all.
    let mut trace = Trace::default();
    let mut squares = [0.0; 3];
    for row in &rows {
        let predicted = row.phi * theta;
        for j in 0..3 {
            squares[j] += (row.tau[j] - predicted[j]).powi(2);
        }
        trace.t_s.push(row.t_s);
        trace.measured.push(row.tau.into());
        trace.predicted.push(predicted.into());
    }
    let n = rows.len() as f64;
    let residual_rms_nm = squares.map(|s| (s / n).sqrt());
    let dof = (3 * rows.len() - PARAMETERS) as f64;
    let variance = squares.iter().sum::<f64>() / dof;
    // cov θ = σ² D⁻¹ (D⁻¹WᵀWD⁻¹)⁻¹ D⁻¹.
    let mut estimates = [Estimate {
        value: 0.0,
        std: 0.0,
    }; PARAMETERS];
    for (i, e) in estimates.iter_mut().enumerate() {
        e.value = theta[i];
        e.std = (variance * inverse[(i, i)]).sqrt() / scale[i];
    }
    Ok(Identification {
        model: model_of(&theta, options.coulomb_smoothing_radps),
        estimates,
        condition_number,
        singular_values,
        unidentifiable,
        at_bound,
        residual_rms_nm,
        samples_used: rows.len(),
        samples_trimmed: trimmed,
        samples_saturated: saturated,
        trace,
    })
}

/// min ½ xᵀ P x − qᵀ x subject to x_i ≥ lb_i · scale_i (the bounds of θ in the scaled unknowns):
/// Clarabel's QP, `A x + s = b, s ≥ 0` with A = −I on the bounded rows.
fn bounded_least_squares(p: &Normal, q: &Theta, scale: &Theta) -> Result<Theta, IdentifyError> {
    let dense: Vec<Vec<f64>> = (0..PARAMETERS)
        .map(|i| (0..PARAMETERS).map(|j| p[(i, j)]).collect())
        .collect();
    let p_csc = CscMatrix::from(&dense);
    let linear: Vec<f64> = q.iter().map(|v| -v).collect();
    let bounded: Vec<(usize, f64)> = (0..PARAMETERS)
        .filter_map(|i| lower_bound(i).map(|lo| (i, lo * scale[i])))
        .collect();
    let a_rows: Vec<Vec<f64>> = bounded
        .iter()
        .map(|&(i, _)| {
            (0..PARAMETERS)
                .map(|j| if j == i { -1.0 } else { 0.0 })
                .collect()
        })
        .collect();
    let a = CscMatrix::from(&a_rows);
    let b: Vec<f64> = bounded.iter().map(|&(_, lo)| -lo).collect();
    let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(bounded.len())];
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&p_csc, &linear, &a, &b, &cones, settings).map_err(|e| {
            IdentifyError::Solver {
                status: e.to_string(),
            }
        })?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Ok(Theta::from_iterator(solver.solution.x.iter().copied()))
        }
        status => Err(IdentifyError::Solver {
            status: format!("{status:?}"),
        }),
    }
}
