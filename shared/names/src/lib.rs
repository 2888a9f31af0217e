//! The names of a cell and the rules on them, in one place for the configuration (which refuses a
//! bad name with its field) and the protocol (which builds the service names and the iceoryx2
//! configuration from them): the cell name, and the iceoryx2 prefix and root path.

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

    /// `<role>.<cell>`: the iceoryx2 node name of the cell's process of `role`.
    pub fn node_name(&self, role: Role) -> String {
        format!("{}.{}", role.name(), self.0)
    }

    /// The role of a node of this cell named by [`CellName::node_name`]; `None` for another
    /// cell's node or a name that is no such node name.
    pub fn role_of<'n>(&self, node_name: &'n str) -> Option<&'n str> {
        node_name
            .strip_suffix(self.0.as_str())?
            .strip_suffix('.')
            .filter(|role| !role.is_empty())
    }
}

/// What a process is to a cell: the first part of its iceoryx2 node name, `<role>.<cell>`
/// ([`CellName::node_name`]). Every process of the project names its node with one of these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    Controller,
    Planner,
    SimIo,
    EthercatIo,
    Logger,
    Monitor,
    Bridge,
    /// `delta-camera-sim`, a simulated camera over a conveyor.
    CameraSim,
    /// `deltactl status`.
    Status,
    /// `deltactl reset`.
    Reset,
    /// `deltactl snapshot`.
    Snapshot,
    /// `deltactl swap-planner`'s hand-over.
    Deltactl,
    /// `deltactl run`, reading the I/O status while a dead controller's watchdog trips.
    Run,
}

impl Role {
    pub const ALL: [Role; 13] = [
        Role::Controller,
        Role::Planner,
        Role::SimIo,
        Role::EthercatIo,
        Role::Logger,
        Role::Monitor,
        Role::Bridge,
        Role::CameraSim,
        Role::Status,
        Role::Reset,
        Role::Snapshot,
        Role::Deltactl,
        Role::Run,
    ];

    /// The role's part of the node name.
    pub const fn name(self) -> &'static str {
        match self {
            Role::Controller => "controller",
            Role::Planner => "planner",
            Role::SimIo => "sim-io",
            Role::EthercatIo => "ethercat-io",
            Role::Logger => "logger",
            Role::Monitor => "monitor",
            Role::Bridge => "bridge",
            Role::CameraSim => "camera-sim",
            Role::Status => "status",
            Role::Reset => "reset",
            Role::Snapshot => "snapshot",
            Role::Deltactl => "deltactl",
            Role::Run => "run",
        }
    }

    /// The role a node name's role part names, if any.
    pub fn from_name(name: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == name)
    }

    /// Watches or serves a cell but is not part of it: its node alone does not make a cell
    /// present.
    pub const fn is_observer(self) -> bool {
        !matches!(
            self,
            Role::Controller | Role::Planner | Role::SimIo | Role::EthercatIo
        )
    }

    /// Serves a cycle thread: its node gets the short creation timeout of
    /// `[ipc].cycle_creation_timeout_ms`.
    pub const fn runs_the_cycle(self) -> bool {
        matches!(self, Role::Controller | Role::SimIo | Role::EthercatIo)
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

/// Longest iceoryx2 prefix accepted (iceoryx2 prepends it to every file name it creates).
pub const MAX_PREFIX_LEN: usize = 32;

/// Longest root path (with its trailing `/`) plus prefix accepted. An event listener of iceoryx2
/// 0.9.3 is a Unix datagram socket at `<root><prefix><listener id><.event>`: the listener id is a
/// `u128` in decimal (up to 39 digits), and a socket address holds 107 bytes plus a NUL, so
/// 107 - 39 - 6 = 62. A longer path fails only when the first listener is created, with a bare
/// `ResourceCreationFailed`; this check says why, up front.
pub const MAX_ROOT_AND_PREFIX_LEN: usize = 62;

/// An iceoryx2 prefix or root path the cell cannot use.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum IpcNameError {
    #[error(
        "iceoryx2 prefix {prefix:?} is invalid: 1 to {MAX_PREFIX_LEN} characters of A-Z, a-z, 0-9, '_', '-'"
    )]
    InvalidPrefix { prefix: String },
    #[error(
        "iceoryx2 root path {root:?} ({root_len} bytes with its trailing '/') and prefix {prefix:?} ({prefix_len} bytes) are too long together: at most {MAX_ROOT_AND_PREFIX_LEN} bytes, or the event sockets' paths exceed the 108 bytes of a Unix socket address and creating a listener fails"
    )]
    TooLong {
        root: String,
        root_len: usize,
        prefix: String,
        prefix_len: usize,
    },
}

/// The prefix of every file and shared-memory segment of the cell's iceoryx2 world: 1 to
/// [`MAX_PREFIX_LEN`] characters of `A-Z a-z 0-9 _ -` (a file-name part, never `.` or `..`).
pub fn check_ipc_prefix(prefix: &str) -> Result<(), IpcNameError> {
    let ok = (1..=MAX_PREFIX_LEN).contains(&prefix.len())
        && prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-'));
    match ok {
        true => Ok(()),
        false => Err(IpcNameError::InvalidPrefix {
            prefix: prefix.to_owned(),
        }),
    }
}

/// The root path `root` (ending in `/`) and `prefix` together fit an event socket's address.
pub fn check_root_and_prefix_len(root: &str, prefix: &str) -> Result<(), IpcNameError> {
    if root.len() + prefix.len() > MAX_ROOT_AND_PREFIX_LEN {
        return Err(IpcNameError::TooLong {
            root: root.to_owned(),
            root_len: root.len(),
            prefix: prefix.to_owned(),
            prefix_len: prefix.len(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_service_name_is_the_cell_and_the_leaf() {
        let c = CellName::new("cell0").unwrap();
        assert_eq!(c.service("io/state"), "delta/cell0/io/state");
    }

    #[test]
    fn a_node_name_gives_back_its_role_in_its_own_cell_only() {
        let c = CellName::new("cell0").unwrap();
        assert_eq!(c.node_name(Role::Controller), "controller.cell0");
        assert_eq!(c.role_of(&c.node_name(Role::SimIo)), Some("sim-io"));
        for other in [
            "controller.cell01",
            "controller.xcell0",
            ".cell0",
            "cell0",
            "",
        ] {
            assert_eq!(c.role_of(other), None, "{other:?}");
        }
    }

    #[test]
    fn every_role_has_its_own_name_and_only_the_cell_proper_is_no_observer() {
        for role in Role::ALL {
            assert_eq!(Role::from_name(role.name()), Some(role));
        }
        assert_eq!(Role::from_name("fake-io"), None);
        let proper: Vec<Role> = Role::ALL.into_iter().filter(|r| !r.is_observer()).collect();
        assert_eq!(
            proper,
            [
                Role::Controller,
                Role::Planner,
                Role::SimIo,
                Role::EthercatIo
            ]
        );
        assert!(
            Role::ALL
                .iter()
                .all(|r| !r.runs_the_cycle() || !r.is_observer())
        );
    }

    #[test]
    fn ipc_prefix_rules() {
        assert!(check_ipc_prefix("dt_run-1").is_ok());
        for bad in ["", "a/b", "sp ace", ".", "..", "a.b", &"x".repeat(33)] {
            assert!(
                matches!(
                    check_ipc_prefix(bad),
                    Err(IpcNameError::InvalidPrefix { .. })
                ),
                "{bad:?} accepted"
            );
        }
        // 61 bytes of root (with the slash) + 1 of prefix is the longest accepted.
        let root = format!("/{}/", "d".repeat(59));
        assert_eq!(root.len(), 61);
        assert!(check_root_and_prefix_len(&root, "p").is_ok());
        assert!(matches!(
            check_root_and_prefix_len(&root, "pp"),
            Err(IpcNameError::TooLong {
                root_len: 61,
                prefix_len: 2,
                ..
            })
        ));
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
