//! The header every sample starts with.

use std::collections::hash_map::RandomState;
use std::hash::{BuildHasher, Hasher};

use iceoryx2::prelude::ZeroCopySend;

use crate::validate::ValidationError;

/// Version of the whole protocol. Bump it together with the `/vN` of any type name whose layout or
/// meaning changes.
pub const PROTOCOL_VERSION: u32 = 3;

/// A random identifier drawn once per process start. Consumers compare it to tell a producer's
/// restart (new epoch) from a gap in its cycles (same epoch), and one planner from its successor.
/// Never zero: zero means "unset" and is rejected by `validate()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Epoch(u64);

impl Epoch {
    /// Draws a fresh epoch from the operating system's randomness (through std's `RandomState`,
    /// which seeds its keys from the OS), mixed with the process id and the wall time.
    pub fn generate() -> Self {
        let mut hasher = RandomState::new().build_hasher();
        hasher.write_u32(std::process::id());
        if let Ok(t) = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH) {
            hasher.write_u128(t.as_nanos());
        }
        match hasher.finish() {
            0 => Self(1),
            v => Self(v),
        }
    }

    /// Wraps a known value, e.g. one read from a received header. `None` for zero.
    pub const fn from_raw(raw: u64) -> Option<Self> {
        if raw == 0 { None } else { Some(Self(raw)) }
    }

    pub const fn raw(self) -> u64 {
        self.0
    }
}

impl std::fmt::Display for Epoch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

/// Common header of every sample (32 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("delta::Header/v1")]
pub struct Header {
    /// Cycle index `k` the sample belongs to (see each sample for what `k` means there).
    pub cycle: u64,
    /// Producer's CLOCK_MONOTONIC when the sample was written (ns). Comparable between processes
    /// of one machine only.
    pub stamp_ns: u64,
    /// The producer's [`Epoch`].
    pub epoch: u64,
    /// [`PROTOCOL_VERSION`] of the producer.
    pub protocol_version: u32,
    /// Always zero; keeps the layout free of implicit padding.
    pub reserved: u32,
}

impl Header {
    /// All zero: not a valid header (epoch 0, version 0); a placeholder before the first write.
    pub const ZERO: Self = Self {
        cycle: 0,
        stamp_ns: 0,
        epoch: 0,
        protocol_version: 0,
        reserved: 0,
    };

    pub const fn new(cycle: u64, stamp_ns: u64, epoch: Epoch) -> Self {
        Self {
            cycle,
            stamp_ns,
            epoch: epoch.0,
            protocol_version: PROTOCOL_VERSION,
            reserved: 0,
        }
    }

    /// The producer's epoch, `None` when unset.
    pub const fn epoch(&self) -> Option<Epoch> {
        Epoch::from_raw(self.epoch)
    }

    /// Checks the protocol version and that the epoch is set.
    pub fn validate(&self, sample: &'static str) -> Result<(), ValidationError> {
        if self.protocol_version != PROTOCOL_VERSION {
            return Err(ValidationError::ProtocolVersion {
                sample,
                found: self.protocol_version,
                expected: PROTOCOL_VERSION,
            });
        }
        if self.epoch == 0 {
            return Err(ValidationError::MissingEpoch { sample });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epochs_are_nonzero_and_differ() {
        let a = Epoch::generate();
        let b = Epoch::generate();
        assert_ne!(a.raw(), 0);
        assert_ne!(a, b, "two draws in one process should differ");
        assert_eq!(Epoch::from_raw(0), None);
        assert_eq!(Epoch::from_raw(a.raw()), Some(a));
    }

    #[test]
    fn header_validation() {
        let e = Epoch::generate();
        assert!(Header::new(7, 1, e).validate("T").is_ok());
        assert_eq!(
            Header::ZERO.validate("T"),
            Err(ValidationError::ProtocolVersion {
                sample: "T",
                found: 0,
                expected: PROTOCOL_VERSION
            })
        );
        let mut h = Header::new(7, 1, e);
        h.epoch = 0;
        assert_eq!(
            h.validate("T"),
            Err(ValidationError::MissingEpoch { sample: "T" })
        );
    }
}
