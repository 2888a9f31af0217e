//! The iceoryx2 configuration of a cell, built from the project's own settings.
//!
//! Every process of a cell must use the same root path and prefix, or they do not see each other.
//! Building the [`Config`] here, from values in the cell's configuration, keeps iceoryx2 from
//! falling back to its defaults (`/tmp/iceoryx2/`, prefix `iox2_`) or to an `iceoryx2.toml` found
//! in the working directory.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use delta_names::IpcNameError;
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};
use thiserror::Error;

pub use delta_names::{MAX_PREFIX_LEN, MAX_ROOT_AND_PREFIX_LEN};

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
    #[error(transparent)]
    Name(#[from] IpcNameError),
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

    delta_names::check_ipc_prefix(prefix)?;
    let root_with_slash = std::str::from_utf8(&root_bytes).unwrap_or(root_str);
    delta_names::check_root_and_prefix_len(root_with_slash, prefix)?;
    // Checked above: a file-name part.
    let prefix_name =
        FileName::new(prefix.as_bytes()).map_err(|_| IpcNameError::InvalidPrefix {
            prefix: prefix.to_owned(),
        })?;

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
                    Err(IpcConfigError::Name(IpcNameError::InvalidPrefix { .. }))
                ),
                "{bad:?} accepted"
            );
        }
        // 61 bytes of root (with the slash) + 1 of prefix is the longest accepted.
        let root = format!("/{}", "d".repeat(59));
        assert!(ipc_config(Path::new(&root), "p").is_ok());
        assert!(matches!(
            ipc_config(Path::new(&root), "pp"),
            Err(IpcConfigError::Name(IpcNameError::TooLong {
                root_len: 61,
                prefix_len: 2,
                ..
            }))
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
