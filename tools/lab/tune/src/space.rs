//! The search space of `deltactl tune`: per law, the gains searched, each with its lower and upper
//! bound and its scale, and the map between a point of the unit cube and a gain profile.
//!
//! Which gains are searched, within which default bounds and on which scale, is part of each
//! law's gain declaration (`delta_law::spec`); a gain is set through that declaration too. Only
//! the derived coordinates below are declared here.
//!
//! One value per gain for all three joints: the three arms of a Delta robot are identical and
//! placed at 120°, so any asymmetry between the joints' gains would be fitted to the training
//! path, not to the robot. The GL memories, the gravity feed-forward switches and every gain
//! without search bounds keep the starting profile's values.
//!
//! The derived coordinates are not configuration keys. Two are the stability conditions of the
//! boundary layers (CONTROL.md §7.3, §7.4): the per-sample loop gain of the layer, which must stay
//! below 2. Searching the loop gain instead of φ keeps every candidate inside that condition. The
//! shares put the initial estimates of ABF-NTSMC inside their bound B_max whatever B_max is.

use anyhow::{Context, Result, anyhow, bail};
use delta_config::CellConfig;
use delta_control::{ControllerKind, GainProfile};
use delta_law::spec::{Access, GainSpec};
use delta_law::{Allowed, Scale};
use std::collections::BTreeMap;
use std::path::Path;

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
    /// The coordinate of a declared gain with its default bounds, if the tuner searches it.
    fn of_gain(spec: &GainSpec) -> Option<Param> {
        let t = spec.tuning?;
        Some(Param::new(spec.name, t.lo, t.hi, t.scale, t.source))
    }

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

/// A coordinate of `law` that is not a gain, with the range it must stay in and its default
/// bounds. The profile it maps to is computed in [`Space::profile`] and back in
/// [`Space::unit_point`].
struct Derived {
    law: ControllerKind,
    allowed: Allowed,
    param: Param,
}

impl Derived {
    /// The per-sample loop gain of a boundary layer, Ts ε / φ (CONTROL.md §7.3) or
    /// (B_max/φ) Ts/λ_min (§7.4): no limit cycle below 2, searched up to 1.6.
    const fn loop_gain(law: ControllerKind, source: &'static str) -> Derived {
        Derived {
            law,
            allowed: Allowed::open(0.0, 2.0),
            param: Param::new("layer_loop_gain", 0.01, 1.6, Scale::Log, source),
        }
    }

    /// An initial estimate of ABF-NTSMC as a share of B_max: inside the projection bound
    /// whatever B_max is.
    const fn share(name: &'static str, source: &'static str) -> Derived {
        Derived {
            law: ControllerKind::AbfNtsmc,
            allowed: Allowed::closed(0.0, 1.0),
            param: Param::new(name, 0.0, 1.0, Scale::Linear, source),
        }
    }
}

/// Each law's derived coordinates, searched after its gains.
static DERIVED: [Derived; 4] = [
    Derived::loop_gain(
        ControllerKind::Instsmc,
        "docs/CONTROL.md §7.3: Ts ε/φ < 2 (φ = Ts ε / this)",
    ),
    Derived::loop_gain(
        ControllerKind::AbfNtsmc,
        "docs/CONTROL.md §7.4: (B_max/φ) Ts/λ_min(M̂) < 2 (φ = B_max Ts / (this · λ_min)); s_dz = φ",
    ),
    Derived::share(
        "b0_share",
        "B̂0(0) = this · B_max (config: 0 ≤ B̂0(0) ≤ B_max)",
    ),
    Derived::share(
        "b1_share",
        "B̂1(0) = this · B_max (config: 0 ≤ B̂1(0) ≤ B_max)",
    ),
];

fn derived(law: ControllerKind, name: &str) -> Option<&'static Derived> {
    DERIVED
        .iter()
        .find(|d| d.law == law && d.param.name == name)
}

/// The default coordinates of each law: its declared gains that have search bounds, in their
/// declaration's order, then its derived coordinates.
pub fn default_params(law: ControllerKind) -> Vec<Param> {
    law.gains()
        .iter()
        .filter_map(Param::of_gain)
        .chain(DERIVED.iter().filter(|d| d.law == law).map(|d| d.param))
        .collect()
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
    /// The margin of a configuration: what its planner leaves of its torque limit.
    pub fn of(config: &CellConfig) -> TorqueMargin {
        TorqueMargin {
            margin_nm: (1.0 - config.runtime.planner.limits.torque_fraction)
                * config.cell.torque_limit_nm,
        }
    }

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
        let mut g = self.base;
        for (p, value) in self.params.iter().zip(&values) {
            if let Some(spec) = self.law.gain(p.name) {
                spec.set_all(&mut g, *value);
            }
        }
        match self.law {
            ControllerKind::Pid | ControllerKind::Fopid => {}
            ControllerKind::Instsmc => {
                g.instsmc.boundary_layer = self.period_s * v("epsilon") / v("layer_loop_gain");
            }
            ControllerKind::AbfNtsmc => {
                let a = &mut g.abf_ntsmc;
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
                let value = match self.law.gain(p.name).map(|spec| spec.access) {
                    Some(Access::Joints(get, _)) => mean(get(profile), p.scale),
                    Some(Access::Scalar(get, _)) => *get(profile),
                    Some(_) => f64::NAN,
                    None => match (self.law, p.name) {
                        (ControllerKind::Instsmc, "layer_loop_gain") => {
                            let s = &profile.instsmc;
                            ts * mean(&s.epsilon, Scale::Log) / s.boundary_layer
                        }
                        (ControllerKind::AbfNtsmc, name) => {
                            let a = &profile.abf_ntsmc;
                            match name {
                                "layer_loop_gain" => {
                                    a.b_max * ts / (a.boundary_layer * self.lambda_min_m)
                                }
                                "b0_share" => a.b0_initial / a.b_max,
                                _ => a.b1_initial / a.b_max,
                            }
                        }
                        _ => f64::NAN,
                    },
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
    let laws: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.section()).collect();
    for (name, entries) in &table {
        let Some(kind) = ControllerKind::ALL.iter().find(|k| k.section() == name) else {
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
            if let Some(derived) = derived(law, p.name) {
                for v in [lo, hi] {
                    if !derived.allowed.admits(v) {
                        bail!(
                            "{}: {key} bound {v} is out of range (allowed: {}; {})",
                            file.display(),
                            derived.allowed.describe(p.name),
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

/// Sets gain `name` of `law` to `v` on all joints (for checking a bound). The gains it bounds
/// are lowered to it where they exceed it (`b0_initial <= b_max`), so that the check judges the
/// probed gain alone.
fn set_direct(g: &mut GainProfile, law: ControllerKind, name: &str, v: f64) {
    let Some(spec) = law.gain(name) else {
        return;
    };
    spec.set_all(g, v);
    for bounded in law.gains() {
        if bounded.at_most.is_some_and(|b| b.name == name)
            && let Some(&[x]) = bounded.values(g)
        {
            bounded.set_all(g, x.min(v));
        }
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
    fn the_derived_coordinates_search_inside_their_conditions() {
        for d in &DERIVED {
            let p = d.param;
            assert!(p.lo < p.hi, "{}", p.name);
            for v in [p.lo, p.hi] {
                assert!(d.allowed.admits(v), "{:?}.{} bound {v}", d.law, p.name);
            }
            assert!(
                d.law.gain(p.name).is_none(),
                "{} is a gain, not a derived coordinate",
                p.name
            );
        }
    }

    fn workspace_root() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../..")
    }

    /// docs/TUNING.md's table of the search space as the declarations give it: every coordinate
    /// of every law with the range the configuration allows and the default bounds, capped by
    /// the shipped configuration's torque margin as `deltactl tune` caps them.
    fn search_space_table() -> String {
        let config = CellConfig::load(&workspace_root().join("config/delta-rt.toml")).unwrap();
        let margin = TorqueMargin::of(&config);
        let base = config.profile("recommended").unwrap();
        let cell = |text: &str| text.replace('|', "\\|");
        let mut table = String::from(
            "| law | coordinate | allowed | bounds | scale | source of the bounds |\n\
             |---|---|---|---|---|---|\n",
        );
        for law in ControllerKind::ALL {
            let params = params_with_bounds(law, None, base, &margin).unwrap();
            for (i, p) in params.iter().enumerate() {
                let allowed = match law.gain(p.name) {
                    Some(spec) => spec.allowed_in(base).expect("a tuned gain has a range"),
                    None => derived(law, p.name).expect("declared here").allowed,
                };
                let scale = match p.scale {
                    Scale::Linear => "linear",
                    Scale::Log => "log",
                };
                let law_cell = if i == 0 {
                    format!(" {} ", law.display_name())
                } else {
                    " ".to_string()
                };
                // The cap is computed ((1 − 0.8) × 100 is 19.999999999999996): printed rounded.
                table.push_str(&format!(
                    "|{law_cell}| `{}` | `{}` | {} … {} | {scale} | {} |\n",
                    p.name,
                    cell(&allowed.describe(p.name)),
                    delta_config::derived_float(p.lo),
                    delta_config::derived_float(p.hi),
                    cell(p.source)
                ));
            }
        }
        table
    }

    #[test]
    fn the_tuning_doc_table_is_the_declared_search_space() {
        let doc = std::fs::read_to_string(workspace_root().join("docs/TUNING.md")).unwrap();
        let start = doc
            .find("| law | coordinate |")
            .expect("docs/TUNING.md has the search-space table");
        let written: String = doc[start..]
            .lines()
            .take_while(|l| l.starts_with('|'))
            .map(|l| format!("{l}\n"))
            .collect();
        let declared = search_space_table();
        assert!(
            written == declared,
            "docs/TUNING.md's search-space table is not the declared one \
             (delta_law::spec, DERIVED here); the declared table:\n{declared}"
        );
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
