//! The cell name and the service names under `delta/<cell>/...`.

use thiserror::Error;

use crate::registry;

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

    /// [`IO_STATE`](registry::IO_STATE): [`JointState`](crate::JointState), I/O → controller.
    pub fn io_state(&self) -> String {
        registry::IO_STATE.name(self)
    }

    /// [`CTRL_TORQUE`](registry::CTRL_TORQUE): [`TorqueCommand`](crate::TorqueCommand),
    /// controller → I/O.
    pub fn ctrl_torque(&self) -> String {
        registry::CTRL_TORQUE.name(self)
    }

    /// [`PLAN_SETPOINTS`](registry::PLAN_SETPOINTS): [`SetpointChunk`](crate::SetpointChunk),
    /// planner → controller.
    pub fn plan_setpoints(&self) -> String {
        registry::PLAN_SETPOINTS.name(self)
    }

    /// [`CTRL_STATUS`](registry::CTRL_STATUS): [`ControllerStatus`](crate::ControllerStatus).
    pub fn ctrl_status(&self) -> String {
        registry::CTRL_STATUS.name(self)
    }

    /// [`IO_STATUS`](registry::IO_STATUS): [`IoStatus`](crate::IoStatus).
    pub fn io_status(&self) -> String {
        registry::IO_STATUS.name(self)
    }

    /// [`LOG_STATUS`](registry::LOG_STATUS): [`LoggerStatus`](crate::LoggerStatus), each
    /// logger's report.
    pub fn log_status(&self) -> String {
        registry::LOG_STATUS.name(self)
    }

    /// [`IO_STATE_READY`](registry::IO_STATE_READY): event service, the I/O process wakes the
    /// controller when state `k` is published.
    pub fn io_state_ready(&self) -> String {
        registry::IO_STATE_READY.name(self)
    }

    /// [`CTRL_TORQUE_READY`](registry::CTRL_TORQUE_READY): event service, the controller wakes a
    /// lockstep I/O process when torque `k` is published.
    pub fn ctrl_torque_ready(&self) -> String {
        registry::CTRL_TORQUE_READY.name(self)
    }

    /// [`PLAN_SETPOINTS_READY`](registry::PLAN_SETPOINTS_READY): event service, a planner wakes
    /// the controller when a chunk is published.
    pub fn plan_setpoints_ready(&self) -> String {
        registry::PLAN_SETPOINTS_READY.name(self)
    }

    /// [`IO_RESET`](registry::IO_RESET): event service, an operator asks the I/O process to
    /// clear its latched fault.
    pub fn io_reset(&self) -> String {
        registry::IO_RESET.name(self)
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

    #[test]
    fn service_names() {
        let c = CellName::new("cell0").unwrap();
        let by_method = [
            c.io_state(),
            c.ctrl_torque(),
            c.plan_setpoints(),
            c.ctrl_status(),
            c.io_status(),
            c.log_status(),
            c.io_state_ready(),
            c.ctrl_torque_ready(),
            c.plan_setpoints_ready(),
            c.io_reset(),
        ];
        let by_table: Vec<String> = registry::SERVICES.iter().map(|s| s.name(&c)).collect();
        assert_eq!(by_method.as_slice(), by_table.as_slice());
        assert_eq!(c.io_state(), "delta/cell0/io/state");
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
