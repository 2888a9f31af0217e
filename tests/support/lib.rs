//! Helpers shared by the workspace-level integration tests.

use std::path::PathBuf;

/// The workspace root (this crate lives in `<root>/tests`).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shipped cell configuration.
pub fn shipped_config() -> delta_config::CellConfig {
    let path = workspace_root().join("config/delta-rt.toml");
    delta_config::CellConfig::load(&path).unwrap_or_else(|e| panic!("shipped config: {e}"))
}
