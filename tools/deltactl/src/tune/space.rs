//! The search space of `deltactl tune`: per law, the gains searched, each with its lower and upper
//! bound and its scale, and the map between a point of the unit cube and a gain profile.
//!
//! One value per gain for all three joints: the three arms of a Delta robot are identical and
//! placed at 120°, so any asymmetry between the joints' gains would be fitted to the training
//! path, not to the robot. The GL memories, the gravity feed-forward switches and everything not
//! listed here keep the starting profile's values.
//!
//! Two coordinates are not configuration keys but the stability conditions of the boundary layers
//! (CONTROL.md §7.3, §7.4): the per-sample loop gain of the layer, which must stay below 2.
//! Searching the loop gain instead of φ keeps every candidate inside that condition.

use anyhow::{Context, Result, anyhow, bail};
use delta_control::{ControllerKind, GainProfile};
use std::collections::BTreeMap;
use std::path::Path;

/// How a coordinate maps the unit interval onto its bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Equal steps of the value.
    Linear,
    /// Equal steps of its logarithm (for gains that span decades).
    Log,
}

/// One searched coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    /// The key: a gain of `[profiles.P.<law>]`, or a derived coordinate (`layer_loop_gain`, ...).
    pub name: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub scale: Scale,
    /// Where the default bounds come from (docs/TUNING.md prints these).
    pub source: &'static str,
}

impl Param {
    const fn new(
        name: &'static str,
        lo: f64,
        hi: f64,
        scale: Scale,
        source: &'static str,
    ) -> Param {
        Param {
            name,
            lo,
            hi,
            scale,
            source,
        }
    }

    /// The value at `u` in [0, 1] (clamped into it).
    pub fn value(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self.scale {
            Scale::Linear => self.lo + u * (self.hi - self.lo),
            Scale::Log => (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp(),
        }
    }

    /// The unit coordinate of `v`, clamped into [0, 1].
    pub fn unit(&self, v: f64) -> f64 {
        let u = match self.scale {
            Scale::Linear => (v - self.lo) / (self.hi - self.lo),
            Scale::Log => (v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln()),
        };
        if u.is_nan() { 0.5 } else { u.clamp(0.0, 1.0) }
    }
}

/// A derived coordinate and the range its condition allows: `lo < v < hi`, or with `closed`
/// `lo <= v <= hi`.
struct Derived {
    name: &'static str,
    lo: f64,
    hi: f64,
    closed: bool,
}

impl Derived {
    fn admits(&self, v: f64) -> bool {
        if self.closed {
            v >= self.lo && v <= self.hi
        } else {
            v > self.lo && v < self.hi
        }
    }

    fn describe(&self) -> String {
        let op = if self.closed { "<=" } else { "<" };
        format!("{} {op} {} {op} {}", self.lo, self.name, self.hi)
    }
}

const DERIVED: [Derived; 3] = [
    // Ts ε / φ (CONTROL.md §7.3) and (B_max/φ) Ts/λ_min (§7.4): no limit cycle below 2.
    Derived {
        name: "layer_loop_gain",
        lo: 0.0,
        hi: 2.0,
        closed: false,
    },
    // B̂0(0) / B_max and B̂1(0) / B_max: the initial estimates within the projection bound.
    Derived {
        name: "b0_share",
        lo: 0.0,
        hi: 1.0,
        closed: true,
    },
    Derived {
        name: "b1_share",
        lo: 0.0,
        hi: 1.0,
        closed: true,
    },
];

const LOG: Scale = Scale::Log;
const LIN: Scale = Scale::Linear;

const PID_BOUNDS: &str =
    "CONTROL.md §7.1: recommended ×/÷ 10 around the triple-pole design; Kd Ts/J_n < 2";
const ORDER: &str = "config range (0, 2) with 5 % margin";

/// The default coordinates of each law.
pub fn default_params(law: ControllerKind) -> Vec<Param> {
    match law {
        ControllerKind::Pid => vec![
            Param::new("kp", 100.0, 1.0e5, LOG, PID_BOUNDS),
            Param::new("ki", 100.0, 1.0e6, LOG, PID_BOUNDS),
            Param::new("kd", 5.0, 4000.0, LOG, PID_BOUNDS),
        ],
        ControllerKind::Fopid => vec![
            Param::new("kp", 100.0, 1.0e5, LOG, PID_BOUNDS),
            Param::new("ki", 100.0, 1.0e6, LOG, PID_BOUNDS),
            Param::new("kd", 5.0, 4000.0, LOG, PID_BOUNDS),
            Param::new("integral_order", 0.1, 1.9, LIN, ORDER),
            Param::new("derivative_order", 0.1, 1.9, LIN, ORDER),
        ],
        ControllerKind::Instsmc => vec![
            Param::new(
                "lambda1",
                0.01,
                100.0,
                LOG,
                "≥ 0 (config); four decades around table1",
            ),
            Param::new(
                "lambda2",
                0.01,
                100.0,
                LOG,
                "≥ 0 (config); four decades around table1",
            ),
            Param::new(
                "omega1",
                1.05,
                1.95,
                LIN,
                "config range (1, 2) with 5 % margin",
            ),
            Param::new("c", 1.0, 500.0, LOG, "> 0 (config); Ts c ≤ 0.25"),
            Param::new("kv", 0.1, 1000.0, LOG, "≥ 0 (config); Ts kv ≤ 0.5"),
            Param::new(
                "epsilon",
                0.1,
                1000.0,
                LOG,
                "CONTROL.md §7.3: ε > ‖M̂⁻¹F̄‖∞ ≈ 8 rad/s² in the robust scenario, two decades either side",
            ),
            Param::new(
                "layer_loop_gain",
                0.01,
                1.6,
                LOG,
                "CONTROL.md §7.3: Ts ε/φ < 2 (φ = Ts ε / this)",
            ),
        ],
        ControllerKind::AbfNtsmc => vec![
            Param::new(
                "k1",
                1.0,
                500.0,
                LOG,
                "> 0 for the backstepping step; Ts K1 ≤ 0.25",
            ),
            Param::new(
                "h",
                1.0,
                1000.0,
                LOG,
                "> 0; Ts h ≤ 0.5 (the discrete reaching law)",
            ),
            Param::new(
                "chi1",
                0.01,
                100.0,
                LOG,
                "≥ 0 (config); four decades around table1",
            ),
            Param::new(
                "alpha",
                0.05,
                0.95,
                LIN,
                "config range (0, 1) with 5 % margin",
            ),
            Param::new(
                "gamma_over_beta",
                1.05,
                1.95,
                LIN,
                "config range (1, 2) with 5 % margin",
            ),
            Param::new(
                "mu",
                0.5,
                0.95,
                LIN,
                "CONTROL.md §7.4: μ ≥ 0.5 keeps the period-2 orbit |s*| = (Ts h/2)^(1/(1-μ)) small",
            ),
            Param::new(
                "gamma0",
                1.0,
                1.0e4,
                LOG,
                "≥ 0 (config); two decades around table1",
            ),
            Param::new(
                "gamma1",
                1.0,
                1.0e4,
                LOG,
                "≥ 0 (config); two decades around table1",
            ),
            Param::new(
                "b_max",
                1.0,
                100.0,
                LOG,
                "> 0 (config); at most the torque limit (100 N·m)",
            ),
            Param::new(
                "layer_loop_gain",
                0.01,
                1.6,
                LOG,
                "CONTROL.md §7.4: (B_max/φ) Ts/λ_min(M̂) < 2 (φ = B_max Ts / (this · λ_min)); s_dz = φ",
            ),
            Param::new(
                "b0_share",
                0.0,
                1.0,
                LIN,
                "B̂0(0) = this · B_max (config: 0 ≤ B̂0(0) ≤ B_max)",
            ),
            Param::new(
                "b1_share",
                0.0,
                1.0,
                LIN,
                "B̂1(0) = this · B_max (config: 0 ≤ B̂1(0) ≤ B_max)",
            ),
        ],
    }
}

/// The torque a planned path leaves the controller, and the switching gain it caps.
///
/// A job is planned so that its feed-forward torque stays within `[planner] torque_fraction` of
/// the torque limit; the rest is the controller's. An adaptive switching gain that may grow
/// beyond that margin can by itself drive a planned path into the limit, and it grows exactly
/// while the drives saturate (the sliding variable stays large). So ABF-NTSMC's projection bound
/// B_max (B̂0 and B̂1 are torques) is kept within the margin. INSTSMC's ε is not capped: the
/// margin over M̂ is below the sliding condition ε > ‖M̂⁻¹F̄‖∞ on the robust plant
/// (CONTROL.md §7.3, docs/TUNING.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueMargin {
    /// (1 − torque_fraction) × torque limit [N·m].
    pub margin_nm: f64,
}

impl TorqueMargin {
    /// The upper bound the margin puts on coordinate `name` of `law`, if any.
    pub fn cap(&self, law: ControllerKind, name: &str) -> Option<f64> {
        match (law, name) {
            (ControllerKind::AbfNtsmc, "b_max") => Some(self.margin_nm),
            _ => None,
        }
    }

    fn describe(&self) -> String {
        format!(
            "the torque margin (1 − torque_fraction) × torque limit = {} N·m",
            self.margin_nm
        )
    }
}

/// The search space of one law around a starting profile.
#[derive(Debug, Clone)]
pub struct Space {
    pub law: ControllerKind,
    pub params: Vec<Param>,
    /// The profile candidates start from: everything not searched keeps its values.
    pub base: GainProfile,
    pub period_s: f64,
    /// Smallest eigenvalue of the nominal M̂ along the training path [kg·m²] (ABF-NTSMC's
    /// boundary-layer condition).
    pub lambda_min_m: f64,
}

/// The config section name of a law (`abf_ntsmc`).
pub fn section(law: ControllerKind) -> &'static str {
    match law {
        ControllerKind::Pid => "pid",
        ControllerKind::Fopid => "fopid",
        ControllerKind::Instsmc => "instsmc",
        ControllerKind::AbfNtsmc => "abf_ntsmc",
    }
}

fn mean(values: &[f64; 3], scale: Scale) -> f64 {
    match scale {
        Scale::Linear => values.iter().sum::<f64>() / 3.0,
        Scale::Log => (values.iter().map(|v| v.ln()).sum::<f64>() / 3.0).exp(),
    }
}

impl Space {
    pub fn dim(&self) -> usize {
        self.params.len()
    }

    fn value_of(&self, name: &str, values: &[f64]) -> f64 {
        let i = self
            .params
            .iter()
            .position(|p| p.name == name)
            .expect("every law's coordinates are listed");
        values[i]
    }

    /// The profile at the unit point `u` (each coordinate clamped into [0, 1]).
    pub fn profile(&self, u: &[f64]) -> GainProfile {
        let values: Vec<f64> = self
            .params
            .iter()
            .zip(u)
            .map(|(p, u)| p.value(*u))
            .collect();
        let v = |name: &str| self.value_of(name, &values);
        let all = |name: &str| [v(name); 3];
        let mut g = self.base;
        match self.law {
            ControllerKind::Pid => {
                g.pid.kp = all("kp");
                g.pid.ki = all("ki");
                g.pid.kd = all("kd");
            }
            ControllerKind::Fopid => {
                g.fopid.kp = all("kp");
                g.fopid.ki = all("ki");
                g.fopid.kd = all("kd");
                g.fopid.integral_order = v("integral_order");
                g.fopid.derivative_order = v("derivative_order");
            }
            ControllerKind::Instsmc => {
                let s = &mut g.instsmc;
                s.lambda1 = all("lambda1");
                s.lambda2 = all("lambda2");
                s.omega1 = v("omega1");
                s.c = all("c");
                s.kv = all("kv");
                s.epsilon = all("epsilon");
                s.boundary_layer = self.period_s * v("epsilon") / v("layer_loop_gain");
            }
            ControllerKind::AbfNtsmc => {
                let a = &mut g.abf_ntsmc;
                a.k1 = all("k1");
                a.h = all("h");
                a.chi1 = all("chi1");
                a.alpha = v("alpha");
                a.gamma_over_beta = v("gamma_over_beta");
                a.mu = v("mu");
                a.gamma0 = v("gamma0");
                a.gamma1 = v("gamma1");
                a.b_max = v("b_max");
                a.boundary_layer =
                    v("b_max") * self.period_s / (v("layer_loop_gain") * self.lambda_min_m);
                a.adaptation_dead_zone = a.boundary_layer;
                a.b0_initial = (v("b0_share") * a.b_max).min(a.b_max);
                a.b1_initial = (v("b1_share") * a.b_max).min(a.b_max);
            }
        }
        g
    }

    /// The unit point nearest to `profile` (per-joint gains by their mean in the coordinate's
    /// scale; a pure-sign law, φ = 0, at the highest loop gain): where the search starts.
    pub fn unit_point(&self, profile: &GainProfile) -> Vec<f64> {
        let ts = self.period_s;
        self.params
            .iter()
            .map(|p| {
                let value = match (self.law, p.name) {
                    (ControllerKind::Pid, "kp") => mean(&profile.pid.kp, p.scale),
                    (ControllerKind::Pid, "ki") => mean(&profile.pid.ki, p.scale),
                    (ControllerKind::Pid, "kd") => mean(&profile.pid.kd, p.scale),
                    (ControllerKind::Fopid, "kp") => mean(&profile.fopid.kp, p.scale),
                    (ControllerKind::Fopid, "ki") => mean(&profile.fopid.ki, p.scale),
                    (ControllerKind::Fopid, "kd") => mean(&profile.fopid.kd, p.scale),
                    (ControllerKind::Fopid, "integral_order") => profile.fopid.integral_order,
                    (ControllerKind::Fopid, "derivative_order") => profile.fopid.derivative_order,
                    (ControllerKind::Instsmc, name) => {
                        let s = &profile.instsmc;
                        match name {
                            "lambda1" => mean(&s.lambda1, p.scale),
                            "lambda2" => mean(&s.lambda2, p.scale),
                            "omega1" => s.omega1,
                            "c" => mean(&s.c, p.scale),
                            "kv" => mean(&s.kv, p.scale),
                            "epsilon" => mean(&s.epsilon, p.scale),
                            _ => ts * mean(&s.epsilon, Scale::Log) / s.boundary_layer,
                        }
                    }
                    (ControllerKind::AbfNtsmc, name) => {
                        let a = &profile.abf_ntsmc;
                        match name {
                            "k1" => mean(&a.k1, p.scale),
                            "h" => mean(&a.h, p.scale),
                            "chi1" => mean(&a.chi1, p.scale),
                            "alpha" => a.alpha,
                            "gamma_over_beta" => a.gamma_over_beta,
                            "mu" => a.mu,
                            "gamma0" => a.gamma0,
                            "gamma1" => a.gamma1,
                            "b_max" => a.b_max,
                            "layer_loop_gain" => {
                                a.b_max * ts / (a.boundary_layer * self.lambda_min_m)
                            }
                            "b0_share" => a.b0_initial / a.b_max,
                            _ => a.b1_initial / a.b_max,
                        }
                    }
                    _ => f64::NAN,
                };
                p.unit(value)
            })
            .collect()
    }
}

/// The coordinates of `law` with the bounds of `file` (if any) in place of the defaults.
///
/// The file is TOML with one table per law and `key = [lo, hi]` entries:
///
/// ```toml
/// [abf_ntsmc]
/// k1 = [5.0, 200.0]
/// ```
///
/// An unknown law or key, a pair that is not two finite numbers with lo < hi, a log-scaled
/// coordinate with lo <= 0, and a bound the configuration would refuse for that gain (checked by
/// `delta_config::validate_profile`, the loader's own rule) are refused, naming the file, the key,
/// the value and the allowed range.
pub fn params_with_bounds(
    law: ControllerKind,
    file: Option<&Path>,
    base: &GainProfile,
    margin: &TorqueMargin,
) -> Result<Vec<Param>> {
    let mut params = default_params(law);
    for p in &mut params {
        if let Some(cap) = margin.cap(law, p.name) {
            if !(cap.is_finite() && cap > p.lo) {
                bail!(
                    "{}: the cap {cap} from {} is not above the lower bound {}; allowed: a torque margin that leaves room to search",
                    p.name,
                    margin.describe(),
                    p.lo
                );
            }
            p.hi = p.hi.min(cap);
        }
    }
    let Some(file) = file else {
        return Ok(params);
    };
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("--bounds {}: cannot read the file", file.display()))?;
    let table: BTreeMap<String, toml::Value> =
        toml::from_str(&text).map_err(|e| anyhow!("{}: not a bounds file: {e}", file.display()))?;
    let laws: Vec<&str> = ControllerKind::ALL.iter().map(|k| section(*k)).collect();
    for (name, entries) in &table {
        let Some(kind) = ControllerKind::ALL.iter().find(|k| section(**k) == name) else {
            bail!(
                "{}: [{name}] is not a law; allowed: {}",
                file.display(),
                laws.join(", ")
            );
        };
        let Some(entries) = entries.as_table() else {
            bail!(
                "{}: {name} must be a table of `key = [lo, hi]`",
                file.display()
            );
        };
        let known: Vec<&str> = default_params(*kind).iter().map(|p| p.name).collect();
        for key in entries.keys() {
            if !known.contains(&key.as_str()) {
                bail!(
                    "{}: {name}.{key} is not a searched coordinate of {}; allowed: {}",
                    file.display(),
                    kind.display_name(),
                    known.join(", ")
                );
            }
        }
        if *kind != law {
            continue;
        }
        for p in &mut params {
            let Some(value) = entries.get(p.name) else {
                continue;
            };
            let key = format!("{name}.{}", p.name);
            let pair = value
                .as_array()
                .filter(|a| a.len() == 2)
                .and_then(|a| Some([number(&a[0])?, number(&a[1])?]))
                .ok_or_else(|| {
                    anyhow!(
                        "{}: {key} = {value}: allowed: [lo, hi], two finite numbers with lo < hi",
                        file.display()
                    )
                })?;
            let [lo, hi] = pair;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                bail!(
                    "{}: {key} = [{lo}, {hi}]: allowed: two finite numbers with lo < hi",
                    file.display()
                );
            }
            if p.scale == Scale::Log && lo <= 0.0 {
                bail!(
                    "{}: {key} = [{lo}, {hi}]: {} is searched on a log scale; allowed: 0 < lo < hi",
                    file.display(),
                    p.name
                );
            }
            if let Some(cap) = margin.cap(law, p.name)
                && hi > cap
            {
                bail!(
                    "{}: {key} = [{lo}, {hi}]: above the cap {cap:.4} from {}; allowed: hi <= {cap:.4}",
                    file.display(),
                    margin.describe()
                );
            }
            if let Some(derived) = DERIVED.iter().find(|d| d.name == p.name) {
                for v in [lo, hi] {
                    if !derived.admits(v) {
                        bail!(
                            "{}: {key} bound {v} is out of range (allowed: {}; {})",
                            file.display(),
                            derived.describe(),
                            p.source
                        );
                    }
                }
            } else {
                for v in [lo, hi] {
                    let mut probe = *base;
                    set_direct(&mut probe, law, p.name, v);
                    delta_config::validate_profile("bounds", &probe, file).map_err(|e| {
                        anyhow!("--bounds: {key} bound {v} is not a value the configuration accepts: {e}")
                    })?;
                }
            }
            p.lo = lo;
            p.hi = hi;
        }
    }
    Ok(params)
}

fn number(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// Sets a configuration key of `law` to `v` on all joints (for checking a bound).
fn set_direct(g: &mut GainProfile, law: ControllerKind, name: &str, v: f64) {
    let all = [v; 3];
    match (law, name) {
        (ControllerKind::Pid, "kp") => g.pid.kp = all,
        (ControllerKind::Pid, "ki") => g.pid.ki = all,
        (ControllerKind::Pid, "kd") => g.pid.kd = all,
        (ControllerKind::Fopid, "kp") => g.fopid.kp = all,
        (ControllerKind::Fopid, "ki") => g.fopid.ki = all,
        (ControllerKind::Fopid, "kd") => g.fopid.kd = all,
        (ControllerKind::Fopid, "integral_order") => g.fopid.integral_order = v,
        (ControllerKind::Fopid, "derivative_order") => g.fopid.derivative_order = v,
        (ControllerKind::Instsmc, "lambda1") => g.instsmc.lambda1 = all,
        (ControllerKind::Instsmc, "lambda2") => g.instsmc.lambda2 = all,
        (ControllerKind::Instsmc, "omega1") => g.instsmc.omega1 = v,
        (ControllerKind::Instsmc, "c") => g.instsmc.c = all,
        (ControllerKind::Instsmc, "kv") => g.instsmc.kv = all,
        (ControllerKind::Instsmc, "epsilon") => g.instsmc.epsilon = all,
        (ControllerKind::AbfNtsmc, "k1") => g.abf_ntsmc.k1 = all,
        (ControllerKind::AbfNtsmc, "h") => g.abf_ntsmc.h = all,
        (ControllerKind::AbfNtsmc, "chi1") => g.abf_ntsmc.chi1 = all,
        (ControllerKind::AbfNtsmc, "alpha") => g.abf_ntsmc.alpha = v,
        (ControllerKind::AbfNtsmc, "gamma_over_beta") => g.abf_ntsmc.gamma_over_beta = v,
        (ControllerKind::AbfNtsmc, "mu") => g.abf_ntsmc.mu = v,
        (ControllerKind::AbfNtsmc, "gamma0") => g.abf_ntsmc.gamma0 = v,
        (ControllerKind::AbfNtsmc, "gamma1") => g.abf_ntsmc.gamma1 = v,
        (ControllerKind::AbfNtsmc, "b_max") => {
            g.abf_ntsmc.b_max = v;
            g.abf_ntsmc.b0_initial = g.abf_ntsmc.b0_initial.min(v);
            g.abf_ntsmc.b1_initial = g.abf_ntsmc.b1_initial.min(v);
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space(law: ControllerKind) -> Space {
        Space {
            law,
            params: default_params(law),
            base: GainProfile::RECOMMENDED,
            period_s: 0.0005,
            lambda_min_m: 1.2,
        }
    }

    #[test]
    fn every_corner_and_the_centre_of_the_box_is_a_profile_the_configuration_accepts() {
        for law in ControllerKind::ALL {
            let s = space(law);
            for u in [0.0, 0.5, 1.0] {
                let g = s.profile(&vec![u; s.dim()]);
                delta_config::validate_profile("t", &g, Path::new("t.toml"))
                    .unwrap_or_else(|e| panic!("{law:?} at u = {u}: {e}"));
            }
        }
    }

    #[test]
    fn unit_points_and_profiles_are_inverse() {
        for law in ControllerKind::ALL {
            let s = space(law);
            let u: Vec<f64> = (0..s.dim())
                .map(|i| 0.1 + 0.8 * i as f64 / s.dim() as f64)
                .collect();
            let back = s.unit_point(&s.profile(&u));
            for (a, b) in u.iter().zip(&back) {
                assert!((a - b).abs() < 1e-9, "{law:?}: {u:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn the_boundary_layers_keep_their_stability_condition() {
        let s = space(ControllerKind::AbfNtsmc);
        let g = s.profile(&vec![1.0; s.dim()]).abf_ntsmc;
        let loop_gain = g.b_max * s.period_s / (g.boundary_layer * s.lambda_min_m);
        assert!((loop_gain - 1.6).abs() < 1e-12 && g.adaptation_dead_zone == g.boundary_layer);
        assert!(g.b0_initial <= g.b_max && g.b1_initial <= g.b_max);
        let s = space(ControllerKind::Instsmc);
        let g = s.profile(&vec![1.0; s.dim()]).instsmc;
        assert!((s.period_s * g.epsilon[0] / g.boundary_layer - 1.6).abs() < 1e-12);
    }

    #[test]
    fn the_torque_margin_caps_the_switching_gains() {
        let margin = TorqueMargin { margin_nm: 20.0 };
        let base = GainProfile::RECOMMENDED;
        let abf = params_with_bounds(ControllerKind::AbfNtsmc, None, &base, &margin).unwrap();
        let b_max = abf.iter().find(|p| p.name == "b_max").unwrap();
        assert_eq!((b_max.lo, b_max.hi), (1.0, 20.0));
        // Other coordinates and laws keep their defaults.
        let k1 = abf.iter().find(|p| p.name == "k1").unwrap();
        assert_eq!(k1.hi, 500.0);
        for law in [ControllerKind::Fopid, ControllerKind::Instsmc] {
            assert_eq!(
                params_with_bounds(law, None, &base, &margin).unwrap(),
                default_params(law)
            );
        }
        // A bounds file above the cap is refused, naming the cap; within it, taken.
        let dir = std::env::temp_dir().join(format!("tune-caps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("bounds.toml");
        std::fs::write(&file, "[abf_ntsmc]\nb_max = [2.0, 40.0]\n").unwrap();
        let e = params_with_bounds(ControllerKind::AbfNtsmc, Some(&file), &base, &margin)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("b_max") && e.contains("40") && e.contains("20"),
            "{e}"
        );
        std::fs::write(&file, "[abf_ntsmc]\nb_max = [2.0, 15.0]\n").unwrap();
        let p = params_with_bounds(ControllerKind::AbfNtsmc, Some(&file), &base, &margin).unwrap();
        assert_eq!(p.iter().find(|p| p.name == "b_max").unwrap().hi, 15.0);
        // A margin that leaves nothing to search is an error, not an empty box.
        let none = TorqueMargin { margin_nm: 0.5 };
        assert!(params_with_bounds(ControllerKind::AbfNtsmc, None, &base, &none).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn log_coordinates_step_by_decades() {
        let p = Param::new("k", 1.0, 1000.0, Scale::Log, "");
        assert!((p.value(1.0 / 3.0) - 10.0).abs() < 1e-9);
        assert_eq!(p.unit(1e6), 1.0);
        assert_eq!(p.unit(0.5), 0.0);
        assert_eq!(p.value(-3.0), 1.0);
    }
}
