//! Decimation per service: `service leaf = N`, one sample in N kept (every Nth cycle of a
//! per-cycle service, every Nth chunk of `plan/setpoints`). One definition for the two tables
//! that use it: `[bridge.publish]` (what goes on the network) and `[logger.decimation]` (what a
//! flight-mode logger keeps in its continuous log).

use crate::error::ConfigError;
use delta_protocol::registry::{self, SERVICES};
use std::collections::BTreeMap;
use std::path::Path;

/// Service leaf (`io/state`) → decimation. A service not listed is not kept.
pub type Decimation = BTreeMap<String, u32>;

/// Largest decimation of a service (one sample in this many cycles or chunks).
pub const DECIMATION_MAX: u32 = 100_000;

/// The leaf names a decimation table accepts: every publish-subscribe service of the registry but
/// `log/status` (a logger's own report, which has no JSON encoding).
pub fn decimated_services() -> impl Iterator<Item = &'static str> {
    SERVICES
        .iter()
        .filter(|s| !s.is_event() && s.leaf != registry::LOG_STATUS.leaf)
        .map(|s| s.leaf)
}

/// A table from `(leaf, decimation)` pairs.
pub fn decimation_table(entries: &[(&str, u32)]) -> Decimation {
    entries
        .iter()
        .map(|&(leaf, n)| (leaf.to_string(), n))
        .collect()
}

/// Whether the sample is kept: a per-cycle sample whose cycle is a multiple of `decimation`, or
/// the `received`-th sample of another service (a setpoint chunk, a detection, a camera report;
/// counted from 0) when `received` is a multiple of it. Cycles rather than a count for per-cycle
/// services, so that every observer keeps the same cycles.
pub const fn decimation_due(per_cycle: bool, first_cycle: u64, received: u64, n: u32) -> bool {
    let n = n as u64;
    match per_cycle {
        true => first_cycle.is_multiple_of(n),
        false => received.is_multiple_of(n),
    }
}

/// Checks a table `table` (`bridge.publish`, `logger.decimation`): known services, 1..=max.
pub(crate) fn validate_decimation(
    file: &Path,
    table: &str,
    map: &Decimation,
) -> Result<(), ConfigError> {
    let allowed: Vec<&str> = decimated_services().collect();
    for (leaf, n) in map {
        let key = crate::entry_key(table, leaf);
        if !allowed.contains(&leaf.as_str()) {
            return Err(ConfigError::Invalid {
                file: file.to_path_buf(),
                key,
                value: n.to_string(),
                allowed: format!("a service among {}", allowed.join(", ")),
            });
        }
        if !(1..=DECIMATION_MAX).contains(n) {
            return Err(ConfigError::Invalid {
                file: file.to_path_buf(),
                key,
                value: n.to_string(),
                allowed: format!("1 <= decimation <= {DECIMATION_MAX}"),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_cycle_services_keep_cycles_chunks_keep_a_count() {
        let kept: Vec<u64> = (0..25)
            .filter(|&k| decimation_due(true, k, 99, 10))
            .collect();
        assert_eq!(kept, [0, 10, 20]);
        let kept: Vec<u64> = (0..7).filter(|&i| decimation_due(false, 5, i, 3)).collect();
        assert_eq!(kept, [0, 3, 6]);
        assert!((0..5).all(|k| decimation_due(true, k, k, 1)));
    }

    #[test]
    fn a_table_names_the_bad_entry() {
        let file = Path::new("cell.toml");
        let table = decimation_table(&[("io/state", 10), ("plan/setpoints", 1)]);
        assert!(validate_decimation(file, "logger.decimation", &table).is_ok());
        let mut bad = table;
        bad.insert("io/state".into(), 0);
        let e = validate_decimation(file, "logger.decimation", &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("logger.decimation.\"io/state\"") || e.contains("logger.decimation"));
        assert!(e.contains("1 <= decimation <= 100000"), "{e}");
        let mut unknown = Decimation::new();
        unknown.insert("log/status".into(), 1);
        let e = validate_decimation(file, "bridge.publish", &unknown)
            .unwrap_err()
            .to_string();
        assert!(e.contains("a service among io/state"), "{e}");
    }
}
