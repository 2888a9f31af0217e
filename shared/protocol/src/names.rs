//! The cell name and the service names under `delta/<cell>/...`.

use thiserror::Error;

/// Longest cell name accepted.
pub const MAX_CELL_NAME_LEN: usize = 32;

/// The name of one robot cell: 1 to 32 characters of `a-z`, `0-9`, `-`, `_`, starting with a
/// letter or digit. Every service of the cell lives under `delta/<cell>/`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct CellName(String);

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CellNameError {
    #[error("cell name is empty; use e.g. \"cell0\"")]
    Empty,
    #[error("cell name {name:?} is {len} characters long, at most {MAX_CELL_NAME_LEN} allowed")]
    TooLong { name: String, len: usize },
    #[error(
        "cell name {name:?} has {bad:?} at position {position}; allowed are a-z, 0-9, '-', '_' (not first)"
    )]
    InvalidCharacter {
        name: String,
        bad: char,
        position: usize,
    },
}

impl CellName {
    pub fn new(name: &str) -> Result<Self, CellNameError> {
        if name.is_empty() {
            return Err(CellNameError::Empty);
        }
        let len = name.chars().count();
        if len > MAX_CELL_NAME_LEN {
            return Err(CellNameError::TooLong {
                name: name.to_owned(),
                len,
            });
        }
        for (position, c) in name.chars().enumerate() {
            let ok = c.is_ascii_lowercase()
                || c.is_ascii_digit()
                || (position > 0 && (c == '-' || c == '_'));
            if !ok {
                return Err(CellNameError::InvalidCharacter {
                    name: name.to_owned(),
                    bad: c,
                    position,
                });
            }
        }
        Ok(Self(name.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `delta/<cell>/<leaf>`: the iceoryx2 name of the cell's service `leaf` (one of the
    /// [`registry`]'s leaf names).
    pub fn service(&self, leaf: &str) -> String {
        format!("delta/{}/{leaf}", self.0)
    }
}

impl std::fmt::Display for CellName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for CellName {
    type Err = CellNameError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry;

    #[test]
    fn service_names() {
        let c = CellName::new("cell0").unwrap();
        let names: Vec<String> = registry::SERVICES.iter().map(|s| s.name(&c)).collect();
        assert_eq!(
            names,
            [
                "delta/cell0/io/state",
                "delta/cell0/ctrl/torque",
                "delta/cell0/plan/setpoints",
                "delta/cell0/ctrl/status",
                "delta/cell0/io/status",
                "delta/cell0/log/status",
                "delta/cell0/io/state_ready",
                "delta/cell0/ctrl/torque_ready",
                "delta/cell0/plan/setpoints_ready",
                "delta/cell0/io/reset",
            ]
        );
    }

    #[test]
    fn cell_name_rules() {
        assert!(CellName::new("a").is_ok());
        assert!(CellName::new("line-2_b").is_ok());
        assert_eq!(CellName::new(""), Err(CellNameError::Empty));
        assert!(matches!(
            CellName::new("-a"),
            Err(CellNameError::InvalidCharacter { position: 0, .. })
        ));
        assert!(matches!(
            CellName::new("a/b"),
            Err(CellNameError::InvalidCharacter {
                bad: '/',
                position: 1,
                ..
            })
        ));
        assert!(matches!(
            CellName::new("Cell"),
            Err(CellNameError::InvalidCharacter { .. })
        ));
        assert!(matches!(
            CellName::new(&"x".repeat(33)),
            Err(CellNameError::TooLong { len: 33, .. })
        ));
        assert_eq!("cell0".parse::<CellName>().unwrap().as_str(), "cell0");
    }
}
