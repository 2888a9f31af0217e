//! The iceoryx2 configuration of a cell, built from the project's own settings.
//!
//! Every process of a cell must use the same root path and prefix, or they do not see each other.
//! Building the [`Config`] here, from values in the cell's configuration, keeps iceoryx2 from
//! falling back to its defaults (`/tmp/iceoryx2/`, prefix `iox2_`) or to an `iceoryx2.toml` found
//! in the working directory.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};
use thiserror::Error;

/// Longest prefix accepted (iceoryx2 prepends it to every file name it creates).
pub const MAX_PREFIX_LEN: usize = 32;

#[derive(Debug, Error)]
pub enum IpcConfigError {
    #[error(
        "iceoryx2 root path {path:?} is not absolute; give an absolute path in the cell config"
    )]
    RootNotAbsolute { path: PathBuf },
    #[error("iceoryx2 root path {path:?} is not valid UTF-8")]
    RootNotUtf8 { path: PathBuf },
    #[error("iceoryx2 root path {path:?} is not accepted by iceoryx2: {source}")]
    InvalidRoot {
        path: PathBuf,
        source: iceoryx2::prelude::SemanticStringError,
    },
    #[error(
        "iceoryx2 root path {path:?} ({root_len} bytes with its trailing '/') and prefix {prefix:?} ({prefix_len} bytes) are too long together: at most {MAX_ROOT_AND_PREFIX_LEN} bytes, or the event sockets' paths exceed the 108 bytes of a Unix socket address and creating a listener fails"
    )]
    TooLong {
        path: PathBuf,
        root_len: usize,
        prefix: String,
        prefix_len: usize,
    },
    #[error(
        "iceoryx2 prefix {prefix:?} is invalid: 1 to {MAX_PREFIX_LEN} characters of A-Z, a-z, 0-9, '_', '-', '.'"
    )]
    InvalidPrefix { prefix: String },
    #[error("cannot create iceoryx2 root directory {path:?}: {source}")]
    CreateRoot {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "iceoryx2 root directory {path:?} has mode {mode:o}: group or others can write into it; make it 0700 (chmod 700)"
    )]
    RootNotPrivate { path: PathBuf, mode: u32 },
}

/// Longest root path (with its trailing `/`) plus prefix accepted. An event listener of iceoryx2
/// 0.9.3 is a Unix datagram socket at `<root><prefix><listener id><.event>`: the listener id is a
/// `u128` in decimal (up to 39 digits), and a socket address holds 107 bytes plus a NUL, so
/// 107 - 39 - 6 = 62. A longer path fails only when the first listener is created, with a bare
/// `ResourceCreationFailed`; this check says why, up front.
pub const MAX_ROOT_AND_PREFIX_LEN: usize = 62;

/// Builds the iceoryx2 configuration for a cell: iceoryx2's built-in defaults with the root path
/// (where static service and node files live) and the prefix (of every file and shared-memory
/// segment) replaced. Touches no file: see [`prepare_root_dir`].
pub fn ipc_config(root: &Path, prefix: &str) -> Result<Config, IpcConfigError> {
    if !root.is_absolute() {
        return Err(IpcConfigError::RootNotAbsolute {
            path: root.to_owned(),
        });
    }
    let Some(root_str) = root.to_str() else {
        return Err(IpcConfigError::RootNotUtf8 {
            path: root.to_owned(),
        });
    };
    let invalid_root = |source| IpcConfigError::InvalidRoot {
        path: root.to_owned(),
        source,
    };
    // iceoryx2 treats the root as a directory; the trailing slash keeps it from being read as
    // a file name.
    let mut root_bytes = root_str.as_bytes().to_vec();
    if root_bytes.last() != Some(&b'/') {
        root_bytes.push(b'/');
    }
    let root_path = iceoryx2::prelude::Path::new(&root_bytes).map_err(invalid_root)?;

    let prefix_ok = !prefix.is_empty()
        && prefix.len() <= MAX_PREFIX_LEN
        && prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
        && prefix != "."
        && prefix != "..";
    let invalid_prefix = || IpcConfigError::InvalidPrefix {
        prefix: prefix.to_owned(),
    };
    if !prefix_ok {
        return Err(invalid_prefix());
    }
    let prefix_name = FileName::new(prefix.as_bytes()).map_err(|_| invalid_prefix())?;
    if root_bytes.len() + prefix.len() > MAX_ROOT_AND_PREFIX_LEN {
        return Err(IpcConfigError::TooLong {
            path: root.to_owned(),
            root_len: root_bytes.len(),
            prefix: prefix.to_owned(),
            prefix_len: prefix.len(),
        });
    }

    let mut config = Config::default();
    config.global.set_root_path(&root_path);
    config.global.prefix = prefix_name;
    Ok(config)
}

/// Creates the root directory (and its parents) with mode 0700 if missing, and refuses one that
/// group or others can write into: any process that can write there can tamper with the cell.
pub fn prepare_root_dir(root: &Path) -> Result<(), IpcConfigError> {
    if !root.exists() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(root)
            .map_err(|source| IpcConfigError::CreateRoot {
                path: root.to_owned(),
                source,
            })?;
        // `mode` is filtered by the umask; set it exactly.
        std::fs::set_permissions(root, std::fs::Permissions::from_mode(0o700)).map_err(
            |source| IpcConfigError::CreateRoot {
                path: root.to_owned(),
                source,
            },
        )?;
    }
    let meta = std::fs::metadata(root).map_err(|source| IpcConfigError::CreateRoot {
        path: root.to_owned(),
        source,
    })?;
    let mode = meta.mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(IpcConfigError::RootNotPrivate {
            path: root.to_owned(),
            mode,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_config_with_root_and_prefix() {
        let cfg = ipc_config(Path::new("/var/lib/delta/iox2"), "dlt_cell0_").unwrap();
        assert_eq!(cfg.global.root_path().to_string(), "/var/lib/delta/iox2/");
        assert_eq!(cfg.global.prefix.to_string(), "dlt_cell0_");
        let cfg = ipc_config(Path::new("/run/delta/"), "p").unwrap();
        assert_eq!(cfg.global.root_path().to_string(), "/run/delta/");
    }

    #[test]
    fn rejects_bad_inputs() {
        assert!(matches!(
            ipc_config(Path::new("relative/dir"), "p"),
            Err(IpcConfigError::RootNotAbsolute { .. })
        ));
        for bad in ["", "a/b", "sp ace", ".", "..", &"x".repeat(33)] {
            assert!(
                matches!(
                    ipc_config(Path::new("/r"), bad),
                    Err(IpcConfigError::InvalidPrefix { .. })
                ),
                "{bad:?} accepted"
            );
        }
        // 61 bytes of root (with the slash) + 1 of prefix is the longest accepted.
        let root = format!("/{}", "d".repeat(59));
        assert!(ipc_config(Path::new(&root), "p").is_ok());
        assert!(matches!(
            ipc_config(Path::new(&root), "pp"),
            Err(IpcConfigError::TooLong {
                root_len: 61,
                prefix_len: 2,
                ..
            })
        ));
    }

    #[test]
    fn prepares_private_root() {
        let base = std::env::temp_dir().join(format!("delta-protocol-root-{}", std::process::id()));
        let root = base.join("a/b");
        prepare_root_dir(&root).unwrap();
        let mode = std::fs::metadata(&root).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o700);
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o777)).unwrap();
        assert!(matches!(
            prepare_root_dir(&root),
            Err(IpcConfigError::RootNotPrivate { .. })
        ));
        std::fs::remove_dir_all(&base).unwrap();
    }
}
