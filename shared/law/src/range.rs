//! The range a value must lie in, and how a value and a range are printed in the errors of a
//! file. One definition, here beside the gains: the configuration checks every key with it, the
//! gain declarations ([`crate::spec`]) state their ranges with it, and the tuner checks its derived
//! coordinates with it.

/// A float the way TOML writes it, as every error message of a file prints values (`nan`, `inf`,
/// `-inf`, else Rust's shortest round-trip form, with an exponent for very large or very small
/// magnitudes).
pub fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else if v != 0.0 && (v.abs() >= 1e9 || v.abs() < 1e-5) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// One side of a range: its value and, for a bound set by another key, that key's name.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    None,
    Open(f64),
    Closed(f64),
    /// A strict bound given by another key (`joint_min_rad`).
    OpenKey(f64, &'static str),
    /// An inclusive bound given by another key (`b_max`).
    ClosedKey(f64, &'static str),
}

impl Bound {
    fn admits_from_below(self, v: f64) -> bool {
        match self {
            Bound::None => true,
            Bound::Open(b) | Bound::OpenKey(b, _) => v > b,
            Bound::Closed(b) | Bound::ClosedKey(b, _) => v >= b,
        }
    }

    fn admits_from_above(self, v: f64) -> bool {
        match self {
            Bound::None => true,
            Bound::Open(b) | Bound::OpenKey(b, _) => v < b,
            Bound::Closed(b) | Bound::ClosedKey(b, _) => v <= b,
        }
    }

    fn text(self) -> Option<String> {
        match self {
            Bound::None => None,
            Bound::Open(b) | Bound::Closed(b) => Some(toml_float(b)),
            Bound::OpenKey(b, key) | Bound::ClosedKey(b, key) => {
                Some(format!("{key} ({})", toml_float(b)))
            }
        }
    }

    fn strict(self) -> bool {
        matches!(self, Bound::Open(_) | Bound::OpenKey(..))
    }
}

/// A range of allowed values; every value must also be finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allowed {
    pub lo: Bound,
    pub hi: Bound,
}

impl Allowed {
    pub const FINITE: Allowed = Allowed {
        lo: Bound::None,
        hi: Bound::None,
    };
    pub const POSITIVE: Allowed = Allowed::above(0.0);
    pub const NON_NEGATIVE: Allowed = Allowed {
        lo: Bound::Closed(0.0),
        hi: Bound::None,
    };
    pub const UNIT_OPEN: Allowed = Allowed::open(0.0, 1.0);

    /// `lo < v < hi`.
    pub const fn open(lo: f64, hi: f64) -> Self {
        Allowed {
            lo: Bound::Open(lo),
            hi: Bound::Open(hi),
        }
    }

    /// `lo <= v <= hi`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Allowed {
            lo: Bound::Closed(lo),
            hi: Bound::Closed(hi),
        }
    }

    /// `v > lo`.
    pub const fn above(lo: f64) -> Self {
        Allowed {
            lo: Bound::Open(lo),
            hi: Bound::None,
        }
    }

    pub fn admits(&self, v: f64) -> bool {
        v.is_finite() && self.lo.admits_from_below(v) && self.hi.admits_from_above(v)
    }

    /// `1 < omega1 < 2`, `kp >= 0 and finite`, `any finite number`.
    pub fn describe(&self, name: &str) -> String {
        let op = |strict: bool| if strict { "<" } else { "<=" };
        match (self.lo.text(), self.hi.text()) {
            (Some(lo), Some(hi)) => {
                format!(
                    "{lo} {} {name} {} {hi}",
                    op(self.lo.strict()),
                    op(self.hi.strict())
                )
            }
            (Some(lo), None) => {
                format!(
                    "{name} {} {lo} and finite",
                    if self.lo.strict() { ">" } else { ">=" }
                )
            }
            (None, Some(hi)) => format!("{name} {} {hi} and finite", op(self.hi.strict())),
            (None, None) => format!("{name} finite"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_print_as_toml_writes_them() {
        assert_eq!(toml_float(f64::NAN), "nan");
        assert_eq!(toml_float(f64::INFINITY), "inf");
        assert_eq!(toml_float(f64::NEG_INFINITY), "-inf");
        assert_eq!(toml_float(2.5), "2.5");
        assert_eq!(toml_float(0.0005), "0.0005");
        assert_eq!(toml_float(-0.42), "-0.42");
        assert_eq!(toml_float(2.07e-6), "2.07e-6");
        assert_eq!(toml_float(0.0), "0");
    }

    #[test]
    fn ranges_describe_themselves() {
        assert_eq!(Allowed::open(1.0, 2.0).describe("omega1"), "1 < omega1 < 2");
        assert_eq!(Allowed::NON_NEGATIVE.describe("kp"), "kp >= 0 and finite");
        assert_eq!(Allowed::FINITE.describe("start_m"), "start_m finite");
        let b = Allowed {
            lo: Bound::Closed(0.0),
            hi: Bound::ClosedKey(50.0, "b_max"),
        };
        assert_eq!(b.describe("b0_initial"), "0 <= b0_initial <= b_max (50)");
        assert!(!b.admits(50.5) && b.admits(50.0) && !b.admits(f64::NAN));
        assert!(!Allowed::FINITE.admits(f64::INFINITY));
    }
}
