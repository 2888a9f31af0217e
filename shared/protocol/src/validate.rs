//! Checks a consumer runs on every received sample, and the error that names the offending field.
//!
//! The ranges here are *plausibility* bounds: values no Delta robot can produce, so seeing one
//! means corruption or a bug upstream. They are not safety limits; joint, velocity and torque
//! limits come from the cell's configuration and breaching them is a controlled stop.

use std::fmt;

use thiserror::Error;

use crate::JOINTS;

/// Plausibility bound on a joint angle and on an angle error (rad): a Delta robot's upper arm
/// cannot turn a full revolution.
pub const MAX_ABS_ANGLE: f64 = 2.0 * std::f64::consts::PI;
/// Plausibility bound on a joint velocity (rad/s).
pub const MAX_ABS_VELOCITY: f64 = 1.0e3;
/// Plausibility bound on a joint acceleration (rad/s²).
pub const MAX_ABS_ACCELERATION: f64 = 1.0e6;
/// Plausibility bound on a joint torque (N·m).
pub const MAX_ABS_TORQUE: f64 = 1.0e4;
/// Plausibility bound on a conveyor belt's speed (m/s).
pub const MAX_ABS_BELT_SPEED: f64 = 100.0;
/// Plausibility bound on how fast a belt weight changes (1/s): from 0 to 1 within 1 ms.
pub const MAX_ABS_BELT_WEIGHT_RATE: f64 = 1.0e3;

/// Names a field of a sample, down to the joint (`q[1]`) and, in a setpoint chunk, the point
/// (`points[3].qdot[0]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    /// Index into `SetpointChunk::points`, where the field is inside one.
    pub point: Option<u16>,
    /// Joint index, for per-joint arrays.
    pub joint: Option<u8>,
}

impl Field {
    pub const fn scalar(name: &'static str) -> Self {
        Self {
            name,
            point: None,
            joint: None,
        }
    }

    pub const fn joint(name: &'static str, joint: u8) -> Self {
        Self {
            name,
            point: None,
            joint: Some(joint),
        }
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(p) = self.point {
            write!(f, "points[{p}].")?;
        }
        f.write_str(self.name)?;
        if let Some(j) = self.joint {
            write!(f, "[{j}]")?;
        }
        Ok(())
    }
}

/// Why a received sample was rejected. `Copy`, no allocation: it is built on the real-time path.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ValidationError {
    #[error(
        "{sample}.{field} = {value} is not finite; the producer is broken, do not use this sample"
    )]
    NonFinite {
        sample: &'static str,
        field: Field,
        value: f64,
    },
    #[error(
        "{sample}.{field} = {value} is outside the plausible range ±{bound}; the producer is broken or the sample corrupt"
    )]
    OutOfRange {
        sample: &'static str,
        field: Field,
        value: f64,
        bound: f64,
    },
    #[error(
        "{sample}.{field} carries unknown code {code}; is the producer built from another protocol version?"
    )]
    UnknownCode {
        sample: &'static str,
        field: &'static str,
        code: u32,
    },
    #[error(
        "{sample}: protocol version {found}, this build speaks {expected}; rebuild both sides from one tree"
    )]
    ProtocolVersion {
        sample: &'static str,
        found: u32,
        expected: u32,
    },
    #[error("{sample}: producer epoch is 0 (unset); the producer did not fill the header")]
    MissingEpoch { sample: &'static str },
    #[error(
        "{sample}.{field} = {value} is outside {min}..={max}; the producer is broken or the sample corrupt"
    )]
    OutOfInterval {
        sample: &'static str,
        field: Field,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error(
        "{sample}.{field} = {value} is not below {limit}; the producer is broken or the sample corrupt"
    )]
    IndexTooLarge {
        sample: &'static str,
        field: Field,
        value: u32,
        limit: u32,
    },
    #[error("SetpointChunk.count = {count}, expected 1..={max}")]
    SetpointCount { count: u32, max: u32 },
    #[error("SetpointChunk: first_cycle {first_cycle} + count {count} overflows the cycle counter")]
    CycleOverflow { first_cycle: u64, count: u32 },
    #[error("{sample}.{field} = {value:#x} has bits outside {allowed:#x}")]
    InvalidBits {
        sample: &'static str,
        field: &'static str,
        value: u32,
        allowed: u32,
    },
}

/// `value` must be finite and within ±`bound`.
pub(crate) fn check_bounded(
    sample: &'static str,
    field: Field,
    value: f64,
    bound: f64,
) -> Result<(), ValidationError> {
    if !value.is_finite() {
        return Err(ValidationError::NonFinite {
            sample,
            field,
            value,
        });
    }
    if value.abs() > bound {
        return Err(ValidationError::OutOfRange {
            sample,
            field,
            value,
            bound,
        });
    }
    Ok(())
}

/// `value` must be finite (any magnitude).
pub(crate) fn check_finite(
    sample: &'static str,
    field: Field,
    value: f64,
) -> Result<(), ValidationError> {
    check_bounded(sample, field, value, f64::MAX)
}

/// Every element of a per-joint array within ±`bound`.
pub(crate) fn check_joints(
    sample: &'static str,
    name: &'static str,
    point: Option<u16>,
    values: &[f64; JOINTS],
    bound: f64,
) -> Result<(), ValidationError> {
    for (j, &v) in values.iter().enumerate() {
        // JOINTS is 3: the index always fits a u8.
        let field = Field {
            name,
            point,
            joint: Some(j as u8),
        };
        check_bounded(sample, field, v, bound)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_display() {
        assert_eq!(Field::scalar("b0").to_string(), "b0");
        assert_eq!(Field::joint("q", 2).to_string(), "q[2]");
        assert_eq!(
            Field {
                name: "qdot",
                point: Some(3),
                joint: Some(0)
            }
            .to_string(),
            "points[3].qdot[0]"
        );
    }

    #[test]
    fn bounds() {
        assert!(check_bounded("S", Field::scalar("x"), 1.0, 1.0).is_ok());
        assert!(matches!(
            check_bounded("S", Field::scalar("x"), -1.5, 1.0),
            Err(ValidationError::OutOfRange {
                value: -1.5,
                bound: 1.0,
                ..
            })
        ));
        assert!(matches!(
            check_finite("S", Field::scalar("x"), f64::INFINITY),
            Err(ValidationError::NonFinite { .. })
        ));
        assert!(matches!(
            check_finite("S", Field::scalar("x"), f64::NAN),
            Err(ValidationError::NonFinite { .. })
        ));
        assert!(check_finite("S", Field::scalar("x"), 1e300).is_ok());
        let err = check_joints("JointState", "q", None, &[0.0, f64::NAN, 0.0], 1.0).unwrap_err();
        assert_eq!(
            err.to_string(),
            "JointState.q[1] = NaN is not finite; the producer is broken, do not use this sample"
        );
    }
}
