//! A private iceoryx2 world for one part of the bench: its own short root directory under /tmp
//! (0700) and its own prefix; on drop, the root and every `/dev/shm/<prefix>*` are removed.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

pub struct Sandbox {
    /// With a trailing '/', as the cell configuration wants it.
    pub root: PathBuf,
    pub prefix: String,
}

/// Root and prefix of sandbox `tag` of process `pid`: `/tmp/drb<pid><tag>/`, `drb<pid><tag>_`.
pub fn names(pid: u32, tag: &str) -> (PathBuf, String) {
    let base = format!("drb{pid}{tag}");
    (PathBuf::from(format!("/tmp/{base}/")), format!("{base}_"))
}

impl Sandbox {
    /// `tag`: a letter or two naming the part (`p` ping-pong, `e`/`s` the cell runs).
    pub fn new(tag: &str) -> Result<Sandbox> {
        let (root, prefix) = names(std::process::id(), tag);
        // Leftovers of an earlier run of the same pid would be reused: start clean.
        remove(&root, &prefix);
        delta_protocol::ipc_config::prepare_root_dir(&root)
            .with_context(|| format!("preparing the iceoryx2 root {}", root.display()))?;
        // Checks the length limit of root + prefix up front.
        delta_protocol::ipc_config(&root, &prefix).context("iceoryx2 config of the sandbox")?;
        Ok(Sandbox { root, prefix })
    }
}

fn remove(root: &Path, prefix: &str) {
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for entry in entries.flatten() {
            if entry.file_name().to_string_lossy().starts_with(prefix) {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    let _ = std::fs::remove_dir_all(root);
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        remove(&self.root, &self.prefix);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_short_and_valid() {
        let (root, prefix) = names(4_194_304, "e");
        assert_eq!(root, PathBuf::from("/tmp/drb4194304e/"));
        assert_eq!(prefix, "drb4194304e_");
        // Within the iceoryx2 socket-path limit, and accepted as a config.
        assert!(
            root.as_os_str().len() + prefix.len()
                <= delta_protocol::ipc_config::MAX_ROOT_AND_PREFIX_LEN
        );
        assert!(delta_protocol::ipc_config(&root, &prefix).is_ok());
    }
}
