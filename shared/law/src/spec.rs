//! Each law's gains, declared once: the TOML key, the shape, the unit and meaning, the range the
//! configuration allows and, for the gains `deltactl tune` searches, the default search bounds.
//!
//! Everything else reads these declarations: `delta-config` validates a profile by walking them (so
//! a declaration's order is the order of the checks, and the first breach reported), the tuner
//! builds its search space and sets a gain through them, and a test of the tuner holds
//! docs/TUNING.md's table of ranges to them. The defaults are the [`GainProfile`] constants.
//!
//! A gain is reached through plain function pointers into a [`GainProfile`], made from the
//! field's path by one macro, so the key and the field cannot differ and nothing is looked up by a
//! hand-written string.

use crate::range::{Allowed, Bound};
use crate::{ControllerKind, GainProfile};

/// Largest Grünwald–Letnikov memory accepted [samples] (FOPID and ABF-NTSMC keep this many past
/// samples; the bound keeps a typo from allocating gigabytes).
pub const GL_MEMORY_MAX_SAMPLES: usize = 100_000;

/// Where a gain is in a [`GainProfile`], which gives its shape: a getter and a setter.
#[derive(Clone, Copy)]
pub enum Access {
    /// One value per joint (the diagonal of the paper's gain matrix).
    Joints(
        fn(&GainProfile) -> &[f64; 3],
        fn(&mut GainProfile) -> &mut [f64; 3],
    ),
    /// One value for all joints.
    Scalar(fn(&GainProfile) -> &f64, fn(&mut GainProfile) -> &mut f64),
    /// A number of samples.
    Samples(
        fn(&GainProfile) -> &usize,
        fn(&mut GainProfile) -> &mut usize,
    ),
    /// On or off.
    Switch(fn(&GainProfile) -> &bool, fn(&mut GainProfile) -> &mut bool),
}

/// The shape of a gain, as [`Access`] gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    Joints,
    Scalar,
    Samples,
    Switch,
}

/// How the tuner maps the unit interval onto a coordinate's bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Equal steps of the value.
    Linear,
    /// Equal steps of its logarithm (for gains that span decades).
    Log,
}

/// The default search bounds of a tuned gain: one value for all joints in `lo ..= hi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    pub lo: f64,
    pub hi: f64,
    pub scale: Scale,
    /// Why these bounds (docs/TUNING.md prints it).
    pub source: &'static str,
}

impl Tuning {
    pub const fn log(lo: f64, hi: f64, source: &'static str) -> Tuning {
        Tuning {
            lo,
            hi,
            scale: Scale::Log,
            source,
        }
    }

    pub const fn linear(lo: f64, hi: f64, source: &'static str) -> Tuning {
        Tuning {
            lo,
            hi,
            scale: Scale::Linear,
            source,
        }
    }
}

/// An inclusive upper bound given by another, scalar, gain of the same law (`b_max`).
#[derive(Clone, Copy)]
pub struct KeyBound {
    pub name: &'static str,
    pub get: fn(&GainProfile) -> &f64,
}

/// One gain of one law.
#[derive(Clone, Copy)]
pub struct GainSpec {
    /// The TOML key in `[profiles.<name>.<law>]`, the field's name.
    pub name: &'static str,
    /// The unit, `-` for none (as the shipped file's comments write it, `[unit]`).
    pub unit: &'static str,
    /// What it is, in one line (its symbol in docs/CONTROL.md §7 included).
    pub meaning: &'static str,
    pub access: Access,
    /// The range the configuration allows; `None` for a switch.
    pub allowed: Option<Allowed>,
    /// Another gain that bounds this one from above, inclusive; it is declared (so checked)
    /// before this one.
    pub at_most: Option<KeyBound>,
    /// The tuner's default search bounds, for the gains it searches.
    pub tuning: Option<Tuning>,
}

/// A [`GainSpec`] whose key is the field `law.key` of a [`GainProfile`] (`pid.kp`).
macro_rules! gain {
    ($shape:ident, $law:ident . $key:ident, $unit:expr, $meaning:expr, $allowed:expr) => {
        GainSpec {
            name: stringify!($key),
            unit: $unit,
            meaning: $meaning,
            access: Access::$shape(|g| &g.$law.$key, |g| &mut g.$law.$key),
            allowed: $allowed,
            at_most: None,
            tuning: None,
        }
    };
}

impl GainSpec {
    /// The same gain, searched by the tuner within `tuning` by default.
    const fn tuned(self, tuning: Tuning) -> GainSpec {
        GainSpec {
            tuning: Some(tuning),
            ..self
        }
    }

    /// The same gain, at most the value of `bound` (a scalar: anything else does not compile,
    /// the panic being evaluated with the declaration).
    const fn at_most(self, bound: GainSpec) -> GainSpec {
        let Access::Scalar(get, _) = bound.access else {
            panic!("a gain is bounded by a scalar gain only");
        };
        GainSpec {
            at_most: Some(KeyBound {
                name: bound.name,
                get,
            }),
            ..self
        }
    }

    pub fn shape(&self) -> Shape {
        match self.access {
            Access::Joints(..) => Shape::Joints,
            Access::Scalar(..) => Shape::Scalar,
            Access::Samples(..) => Shape::Samples,
            Access::Switch(..) => Shape::Switch,
        }
    }

    /// The range the value must lie in within profile `g`: the declared one, with the upper bound
    /// taken from `g` where another gain gives it. `None` for a switch.
    pub fn allowed_in(&self, g: &GainProfile) -> Option<Allowed> {
        let mut allowed = self.allowed?;
        if let Some(bound) = self.at_most {
            allowed.hi = Bound::ClosedKey(*(bound.get)(g), bound.name);
        }
        Some(allowed)
    }

    /// The values of a per-joint or scalar gain in `g` (one per joint, or the one); `None` for a
    /// count or a switch.
    pub fn values<'a>(&self, g: &'a GainProfile) -> Option<&'a [f64]> {
        match self.access {
            Access::Joints(get, _) => Some(&get(g)[..]),
            Access::Scalar(get, _) => Some(std::slice::from_ref(get(g))),
            Access::Samples(..) | Access::Switch(..) => None,
        }
    }

    /// Sets a per-joint gain on every joint, or a scalar gain, to `v`. Counts and switches are
    /// not real numbers and are left as they are; no declaration gives them search bounds (a
    /// test checks it), so the tuner never sets one.
    pub fn set_all(&self, g: &mut GainProfile, v: f64) {
        match self.access {
            Access::Joints(_, set) => *set(g) = [v; 3],
            Access::Scalar(_, set) => *set(g) = v,
            Access::Samples(..) | Access::Switch(..) => {}
        }
    }
}

// The PID and FOPID gains share their bounds: FOPID's `recommended` is PID's, matched in magnitude.
const KP: Tuning = Tuning::log(
    100.0,
    1.0e5,
    "docs/CONTROL.md §7.1: about ×/÷ 10 around the triple-pole design (Kp = 3750)",
);
const KI: Tuning = Tuning::log(100.0, 1.0e6, "as for `kp` (Ki = 31250)");
const KD: Tuning = Tuning::log(
    5.0,
    4000.0,
    "as for `kp` (Kd = 150); Kd Ts / J_n < 2 (J_n = 2 kg·m²) caps it at 8000",
);
const MARGIN: &str = "the allowed range with 5 % margin";
const DECADES: &str = "four decades around `table1`";
// The two fractional orders of FOPID: the same range (docs/CONTROL.md §7.2), the same bounds.
const ORDER: Allowed = Allowed::open(0.0, 2.0);
const ORDER_BOUNDS: Tuning = Tuning::linear(0.1, 1.9, MARGIN);
// The terminal exponents of the sliding-mode laws, both in (1, 2): INSTSMC's ω1 (ω2 = ω1/(2 − ω1)
// needs ω1 < 2, docs/CONTROL.md §7.3) and ABF-NTSMC's γ/β (§7.4, §12.9).
const EXPONENT: Allowed = Allowed::open(1.0, 2.0);
const EXPONENT_BOUNDS: Tuning = Tuning::linear(1.05, 1.95, MARGIN);
const MEMORY: Allowed = Allowed::closed(1.0, GL_MEMORY_MAX_SAMPLES as f64);
const GRAVITY: &str = "add the nominal gravity torque Ĝ(q)";

/// PID (docs/CONTROL.md §7.1).
pub const PID: &[GainSpec] = &[
    gain!(
        Joints,
        pid.kp,
        "N·m/rad",
        "proportional gain Kp",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(KP),
    gain!(
        Joints,
        pid.ki,
        "N·m/(rad·s)",
        "integral gain Ki",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(KI),
    gain!(
        Joints,
        pid.kd,
        "N·m·s/rad",
        "derivative gain Kd, on the measured rate",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(KD),
    gain!(Switch, pid.gravity_ff, "-", GRAVITY, None),
];

/// Fractional-order PID, PI^λ D^μ (docs/CONTROL.md §7.2).
pub const FOPID: &[GainSpec] = &[
    gain!(
        Joints,
        fopid.kp,
        "N·m/rad",
        "proportional gain Kp",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(KP),
    gain!(
        Joints,
        fopid.ki,
        "N·m/(rad·s^λ)",
        "fractional integral gain Ki",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(KI),
    gain!(
        Joints,
        fopid.kd,
        "N·m·s^μ/rad",
        "fractional derivative gain Kd",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(KD),
    gain!(
        Scalar,
        fopid.integral_order,
        "-",
        "integral order λ (paper λ_FO), operator GL_{−λ}",
        Some(ORDER)
    )
    .tuned(ORDER_BOUNDS),
    gain!(
        Scalar,
        fopid.derivative_order,
        "-",
        "derivative order μ (paper μ_FO), operator GL_μ",
        Some(ORDER)
    )
    .tuned(ORDER_BOUNDS),
    gain!(
        Samples,
        fopid.memory_samples,
        "samples",
        "Grünwald–Letnikov memory Nm",
        Some(MEMORY)
    ),
    gain!(Switch, fopid.gravity_ff, "-", GRAVITY, None),
];

/// Integral non-singular terminal sliding-mode control (docs/CONTROL.md §7.3, paper eqs. 6–9).
pub const INSTSMC: &[GainSpec] = &[
    gain!(
        Joints,
        instsmc.lambda1,
        "(rad/s)^(1-ω1)",
        "λ1 (paper χ1), gain on sig^ω1(ė)",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(Tuning::log(0.01, 100.0, DECADES)),
    gain!(
        Joints,
        instsmc.lambda2,
        "rad^(1-ω2)/s",
        "λ2 (paper χ2), gain on sig^ω2(e)",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(Tuning::log(0.01, 100.0, DECADES)),
    gain!(
        Scalar,
        instsmc.omega1,
        "-",
        "exponent ω1; ω2 = ω1/(2 − ω1)",
        Some(EXPONENT)
    )
    .tuned(EXPONENT_BOUNDS),
    gain!(
        Joints,
        instsmc.c,
        "1/s",
        "c (paper λ), σ = ṡ + c s",
        Some(Allowed::POSITIVE)
    )
    .tuned(Tuning::log(1.0, 500.0, "Ts c ≤ 0.25")),
    gain!(
        Joints,
        instsmc.kv,
        "1/s",
        "linear reaching gain kv (paper v)",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(Tuning::log(0.1, 1000.0, "Ts kv ≤ 0.5")),
    gain!(
        Joints,
        instsmc.epsilon,
        "rad/s²",
        "switching gain ε",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(Tuning::log(
        0.1,
        1000.0,
        "docs/CONTROL.md §7.3: ε > ‖M̂⁻¹F̄‖∞ ≈ 8 rad/s² on `robust`, two decades either side",
    )),
    gain!(
        Scalar,
        instsmc.boundary_layer,
        "rad/s",
        "boundary layer φ on σ, 0 = pure sign",
        Some(Allowed::NON_NEGATIVE)
    ),
];

// The two adaptation rates of ABF-NTSMC.
const ADAPTATION: Tuning = Tuning::log(1.0, 1.0e4, "two decades around `table1`");

/// B_max bounds the initial estimates, so it is declared (and checked) before them.
const B_MAX: GainSpec = gain!(
    Scalar,
    abf_ntsmc.b_max,
    "N·m",
    "projection bound B_max on both estimates",
    Some(Allowed::POSITIVE)
)
.tuned(Tuning::log(
    1.0,
    100.0,
    "at most the torque limit (100 N·m); `deltactl tune` caps it at the torque margin",
));

/// Adaptive backstepping fractional-order non-singular terminal sliding-mode control
/// (docs/CONTROL.md §7.4, paper eqs. 25–34).
pub const ABF_NTSMC: &[GainSpec] = &[
    gain!(
        Joints,
        abf_ntsmc.k1,
        "1/s",
        "backstepping gain K1",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(Tuning::log(
        1.0,
        500.0,
        "positive for the backstepping step; Ts K1 ≤ 0.25",
    )),
    gain!(
        Joints,
        abf_ntsmc.h,
        "1/s",
        "reaching gain h on s and sig^μ(s)",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(Tuning::log(
        1.0,
        1000.0,
        "positive; Ts h ≤ 0.5 (the discrete reaching law)",
    )),
    gain!(
        Joints,
        abf_ntsmc.chi1,
        "-",
        "χ1 (paper η1), gain of the fractional surface term",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(Tuning::log(0.01, 100.0, DECADES)),
    gain!(
        Scalar,
        abf_ntsmc.alpha,
        "-",
        "fractional order α of the surface term D^(α−1)",
        Some(Allowed::UNIT_OPEN)
    )
    .tuned(Tuning::linear(0.05, 0.95, MARGIN)),
    gain!(
        Scalar,
        abf_ntsmc.gamma_over_beta,
        "-",
        "terminal exponent γ/β, odd/odd",
        Some(EXPONENT)
    )
    .tuned(EXPONENT_BOUNDS),
    gain!(
        Scalar,
        abf_ntsmc.mu,
        "-",
        "reaching exponent μ",
        Some(Allowed::UNIT_OPEN)
    )
    .tuned(Tuning::linear(
        0.5,
        0.95,
        "docs/CONTROL.md §7.4: μ ≥ 0.5 keeps the period-2 orbit (Ts h/2)^(1/(1−μ)) small",
    )),
    gain!(
        Scalar,
        abf_ntsmc.gamma0,
        "N·m/(s·|s|)",
        "adaptation rate γ0 = 1/δ0 of B̂0",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(ADAPTATION),
    gain!(
        Scalar,
        abf_ntsmc.gamma1,
        "N·m/(s·|s|·rad)",
        "adaptation rate γ1 = 1/δ1 of B̂1",
        Some(Allowed::NON_NEGATIVE)
    )
    .tuned(ADAPTATION),
    B_MAX,
    gain!(
        Scalar,
        abf_ntsmc.b0_initial,
        "N·m",
        "initial estimate B̂0(0)",
        Some(Allowed::NON_NEGATIVE)
    )
    .at_most(B_MAX),
    gain!(
        Scalar,
        abf_ntsmc.b1_initial,
        "N·m/rad",
        "initial estimate B̂1(0)",
        Some(Allowed::NON_NEGATIVE)
    )
    .at_most(B_MAX),
    gain!(
        Scalar,
        abf_ntsmc.boundary_layer,
        "unit of s",
        "boundary layer φ on s, 0 = pure sign",
        Some(Allowed::NON_NEGATIVE)
    ),
    gain!(
        Scalar,
        abf_ntsmc.adaptation_dead_zone,
        "unit of s",
        "dead-zone s_dz: no adaptation while ‖s‖ ≤ s_dz",
        Some(Allowed::NON_NEGATIVE)
    ),
    gain!(
        Samples,
        abf_ntsmc.memory_samples,
        "samples",
        "Grünwald–Letnikov memory Nm",
        Some(MEMORY)
    ),
];

impl ControllerKind {
    /// The law's gains as declared, in the order the configuration checks them.
    pub fn gains(self) -> &'static [GainSpec] {
        match self {
            ControllerKind::Pid => PID,
            ControllerKind::Fopid => FOPID,
            ControllerKind::Instsmc => INSTSMC,
            ControllerKind::AbfNtsmc => ABF_NTSMC,
        }
    }

    /// The declared gain named `name`, if the law has one.
    pub fn gain(self, name: &str) -> Option<&'static GainSpec> {
        self.gains().iter().find(|s| s.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    /// The keys of `[profiles.<name>.<law>]` as serde writes them, with their values.
    fn section(g: &GainProfile, law: ControllerKind) -> serde_json::Map<String, Value> {
        let Value::Object(mut laws) = serde_json::to_value(g).unwrap() else {
            panic!("a profile is a table");
        };
        let Some(Value::Object(keys)) = laws.remove(law.section()) else {
            panic!("no section {}", law.section());
        };
        keys
    }

    /// A profile in which every declared gain has a value no other gain has, set through its
    /// declaration.
    fn distinct() -> GainProfile {
        let mut g = GainProfile::TABLE1;
        let mut next = 1.0;
        for law in ControllerKind::ALL {
            for spec in law.gains() {
                match spec.access {
                    Access::Joints(_, set) => *set(&mut g) = [next, next + 0.25, next + 0.5],
                    Access::Scalar(_, set) => *set(&mut g) = next,
                    Access::Samples(_, set) => *set(&mut g) = next as usize,
                    Access::Switch(_, set) => {
                        let on = set(&mut g);
                        *on = !*on;
                    }
                }
                next += 1.0;
            }
        }
        g
    }

    #[test]
    fn every_field_of_every_law_is_declared_once_and_its_accessors_reach_that_field() {
        let g = distinct();
        for law in ControllerKind::ALL {
            let keys = section(&g, law);
            let declared: Vec<&str> = law.gains().iter().map(|s| s.name).collect();
            let mut sorted = declared.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(
                sorted.len(),
                declared.len(),
                "{law:?}: a key declared twice"
            );
            let mut fields: Vec<&str> = keys.keys().map(String::as_str).collect();
            fields.sort_unstable();
            assert_eq!(
                sorted, fields,
                "{law:?}: declared keys vs the struct's fields"
            );
            for spec in law.gains() {
                let read = match spec.access {
                    Access::Joints(get, _) => serde_json::to_value(get(&g)),
                    Access::Scalar(get, _) => serde_json::to_value(get(&g)),
                    Access::Samples(get, _) => serde_json::to_value(get(&g)),
                    Access::Switch(get, _) => serde_json::to_value(get(&g)),
                }
                .unwrap();
                assert_eq!(read, keys[spec.name], "{law:?}.{}", spec.name);
            }
        }
    }

    #[test]
    fn the_section_names_are_the_profile_fields() {
        let Value::Object(laws) = serde_json::to_value(GainProfile::TABLE1).unwrap() else {
            panic!("a profile is a table");
        };
        let mut sections: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.section()).collect();
        let mut fields: Vec<&str> = laws.keys().map(String::as_str).collect();
        sections.sort_unstable();
        fields.sort_unstable();
        assert_eq!(sections, fields);
    }

    #[test]
    fn switches_alone_have_no_range_and_only_real_gains_are_tuned() {
        for law in ControllerKind::ALL {
            for spec in law.gains() {
                let shape = spec.shape();
                assert_eq!(
                    spec.allowed.is_none(),
                    shape == Shape::Switch,
                    "{law:?}.{}",
                    spec.name
                );
                if spec.tuning.is_some() {
                    assert!(
                        matches!(shape, Shape::Joints | Shape::Scalar),
                        "{law:?}.{}",
                        spec.name
                    );
                }
            }
        }
    }

    #[test]
    fn a_gain_bounded_by_another_is_declared_after_it() {
        let mut bounded = 0;
        for law in ControllerKind::ALL {
            let gains = law.gains();
            for (i, spec) in gains.iter().enumerate() {
                if let Some(bound) = spec.at_most {
                    bounded += 1;
                    let at = gains.iter().position(|s| s.name == bound.name);
                    assert!(at.is_some_and(|at| at < i), "{law:?}.{}", spec.name);
                }
            }
        }
        assert_eq!(bounded, 2, "b0_initial and b1_initial, by b_max");
    }

    #[test]
    fn the_search_bounds_lie_inside_the_allowed_range() {
        for law in ControllerKind::ALL {
            for spec in law.gains() {
                let Some(t) = spec.tuning else { continue };
                let allowed = spec.allowed_in(&GainProfile::RECOMMENDED).unwrap();
                assert!(t.lo < t.hi, "{law:?}.{}", spec.name);
                assert!(
                    t.scale == Scale::Linear || t.lo > 0.0,
                    "{law:?}.{}",
                    spec.name
                );
                for v in [t.lo, t.hi] {
                    assert!(
                        allowed.admits(v),
                        "{law:?}.{} bound {v}: allowed {}",
                        spec.name,
                        allowed.describe(spec.name)
                    );
                }
            }
        }
    }

    #[test]
    fn the_defaults_lie_inside_the_allowed_ranges() {
        for g in [GainProfile::TABLE1, GainProfile::RECOMMENDED] {
            for law in ControllerKind::ALL {
                for spec in law.gains() {
                    let Some(allowed) = spec.allowed_in(&g) else {
                        continue;
                    };
                    let values: Vec<f64> = match spec.access {
                        Access::Samples(get, _) => vec![*get(&g) as f64],
                        _ => spec.values(&g).unwrap().to_vec(),
                    };
                    for v in values {
                        assert!(allowed.admits(v), "{law:?}.{} = {v}", spec.name);
                    }
                }
            }
        }
    }

    #[test]
    fn set_all_sets_every_joint_and_bounded_keys_take_their_bound_from_the_profile() {
        let mut g = GainProfile::TABLE1;
        let kp = ControllerKind::Pid.gain("kp").unwrap();
        kp.set_all(&mut g, 7.0);
        assert_eq!(g.pid.kp, [7.0; 3]);
        assert_eq!(kp.values(&g), Some(&[7.0, 7.0, 7.0][..]));
        let b0 = ControllerKind::AbfNtsmc.gain("b0_initial").unwrap();
        assert_eq!(
            b0.allowed_in(&g).unwrap().describe(b0.name),
            "0 <= b0_initial <= b_max (50)"
        );
        assert_eq!(ControllerKind::Pid.gain("b0_initial").map(|s| s.name), None);
    }
}
