//! This process's iceoryx2 node, and the removal of the shared-memory segments a killed process
//! left half-created, which has to happen before any node of the cell is created.

use delta_protocol::services::{IpcNode, while_in_creation};
use iceoryx2::config::Config;
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::prelude::{NodeBuilder, NodeName, SemanticStringError, SignalHandlingMode, ipc};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum NodeError {
    #[error("invalid iceoryx2 node name {name:?}: {source}")]
    InvalidName {
        name: String,
        source: SemanticStringError,
    },
    #[error(
        "cannot create iceoryx2 node {name:?}: {source:?}; check the root path's permissions and that every process of the cell runs the same iceoryx2 version"
    )]
    Create {
        name: String,
        source: NodeCreationFailure,
    },
    #[error(
        "cannot make the cell's iceoryx2 configuration the global one through {path}: {reason}"
    )]
    GlobalConfig {
        path: std::path::PathBuf,
        reason: String,
    },
    #[error("cannot list the cell's iceoryx2 nodes: {0:?}")]
    List(iceoryx2::node::NodeListFailure),
}

/// Where iceoryx2 0.9.3 keeps a cell's POSIX shared-memory segments.
const SHM_DIR: &str = "/dev/shm";

/// A segment still half-created after this long, or this old, has lost its creator: a live
/// one finishes in microseconds. A creator stalled exactly there for longer gets an error
/// instead of a service; without the removal, every later process would hang.
pub const HALF_CREATED_SETTLE: std::time::Duration = std::time::Duration::from_millis(250);

/// Removes the dynamic-storage segments (a service's `.dynamic` config, a port-to-port
/// `.connection`) under `dir` whose names start with `prefix` and that a process killed while
/// creating one left half-made (empty, or still write-only, the
/// state iceoryx2 keeps a segment in until it is initialised). One that is younger than
/// `settle` is watched until it is complete (kept) or `settle` has passed (removed). Returns
/// the names removed.
///
/// Why: iceoryx2 0.9.3 waits *forever* on an empty dynamic segment (`open_impl` retries on
/// `MappingSizeIsZero` without its timeout), and every new node's dead-node cleanup opens the
/// segments of the dead node's services. One observer SIGKILLed while creating a service thus
/// hung every later process of the cell at start-up (seen in the live-attach test). Without the
/// segment, the cleanup finds the service corrupted and removes its remains, as designed.
pub fn remove_half_created_segments(
    dir: &std::path::Path,
    prefix: &str,
    settle: std::time::Duration,
) -> Vec<String> {
    let watching = std::time::Instant::now();
    loop {
        let half = half_created_segments(dir, prefix);
        let waited = watching.elapsed();
        if half
            .iter()
            .all(|(_, age)| *age >= settle || waited >= settle)
        {
            let mut removed = Vec::new();
            for (name, _) in half {
                if std::fs::remove_file(dir.join(&name)).is_ok() {
                    tracing::warn!(
                        segment = %name,
                        "removed a service segment a killed process left half-created"
                    );
                    removed.push(name);
                }
            }
            return removed;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// The half-created `.dynamic` and `.connection` segments of `prefix` under `dir`, with their
/// age.
fn half_created_segments(
    dir: &std::path::Path,
    prefix: &str,
) -> Vec<(String, std::time::Duration)> {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            // The two kinds iceoryx2 keeps in its dynamic storage: a service's dynamic config
            // and a port-to-port connection.
            let dynamic = name.ends_with(".dynamic") || name.ends_with(".connection");
            if !name.starts_with(prefix) || !dynamic {
                return None;
            }
            let meta = entry.metadata().ok()?;
            let readable = meta.permissions().mode() & 0o400 != 0;
            if meta.len() > 0 && readable {
                return None;
            }
            let age = meta.modified().ok()?.elapsed().unwrap_or_default();
            Some((name, age))
        })
        .collect()
}

/// Makes `config` iceoryx2's global configuration, once per process (later calls change
/// nothing).
///
/// Why: iceoryx2 0.9.3 falls back to its global configuration where it has no other, when it
/// removes a dead node whose details file is gone (a process killed while its node was being
/// dropped: the details go first, the node's monitor token last). Unset, that configuration is
/// looked up in files (`iceoryx2.toml` of the working directory, the user's, `/etc`) and, with
/// none found, iceoryx2's defaults are taken with a warning: a cleanup in the wrong root path
/// and prefix, so such a dead node stayed listed for ever and every process warned about a
/// missing file. iceoryx2 sets the global configuration only from a file, so the cell's is
/// written to a file of its own in the cell's private root directory, loaded and removed.
///
/// A process serves one cell's iceoryx2 world: the first configuration is the one kept.
pub fn install_global_config(config: &Config) -> Result<(), NodeError> {
    static INSTALLED: std::sync::Mutex<bool> = std::sync::Mutex::new(false);
    let mut installed = INSTALLED.lock().unwrap_or_else(|e| e.into_inner());
    if *installed {
        return Ok(());
    }
    let fail = |path: &std::path::Path, reason: String| NodeError::GlobalConfig {
        path: path.to_path_buf(),
        reason,
    };
    let root = std::path::PathBuf::from(config.global.root_path().to_string());
    let path = root.join(format!(
        "{}global-config.{}.toml",
        config.global.prefix,
        std::process::id()
    ));
    use iceoryx2_cal::serialize::Serialize as _;
    let text = iceoryx2_cal::serialize::toml::Toml::serialize(config)
        .map_err(|e| fail(&path, format!("cannot serialise the configuration: {e:?}")))?;
    std::fs::create_dir_all(&root).map_err(|e| fail(&root, e.to_string()))?;
    let _ = std::fs::remove_file(&path);
    {
        use std::io::Write as _;
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| fail(&path, e.to_string()))?;
        file.write_all(&text)
            .map_err(|e| fail(&path, e.to_string()))?;
    }
    use iceoryx2::prelude::SemanticString as _;
    let file_path = iceoryx2::prelude::FilePath::new(path.as_os_str().as_encoded_bytes())
        .map_err(|e| fail(&path, format!("not an iceoryx2 file path: {e:?}")));
    let loaded = file_path.and_then(|p| {
        Config::setup_global_config_from_file(&p)
            .map(|_| ())
            .map_err(|e| fail(&path, format!("iceoryx2 cannot load it: {e:?}")))
    });
    let _ = std::fs::remove_file(&path);
    loaded?;
    *installed = true;
    Ok(())
}

/// A dead node (its process ended without removing it) whose remains were removed.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RemovedNode {
    /// Node name, `<role>.<cell>` for delta-rt processes; empty when iceoryx2 could not read it
    /// (its details file was gone).
    pub name: String,
    pub pid: i32,
}

/// What [`remove_dead_nodes`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct DeadNodeCleanup {
    pub removed: Vec<RemovedNode>,
    /// Dead nodes that are still there, each with iceoryx2's reason (another process cleaning
    /// it up at the same moment is not one).
    pub failed: Vec<(RemovedNode, String)>,
}

/// Removes what every dead node of the iceoryx2 world `config` (root path + prefix) left
/// behind: its ports in the services, its service and port tags, its details and monitor. The
/// same cleanup iceoryx2 does silently when a node is created, done first so that the caller
/// can say what was removed.
pub fn remove_dead_nodes(config: &Config) -> Result<DeadNodeCleanup, NodeError> {
    use iceoryx2::node::{NodeCleanupFailure, NodeState, NodeView};
    use iceoryx2::prelude::{CallbackProgression, Node};
    // A dead node without details is removed with the global configuration.
    install_global_config(config)?;
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(config, |node| {
        if let NodeState::Dead(view) = node {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(NodeError::List)?;
    let mut cleanup = DeadNodeCleanup::default();
    for view in dead {
        let node = RemovedNode {
            name: view
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default(),
            pid: view.id().pid().value(),
        };
        match view.try_remove_stale_resources() {
            Ok(()) => {
                tracing::info!(
                    node = %node.name,
                    pid = node.pid,
                    "removed what a dead process left in the cell's iceoryx2 world"
                );
                cleanup.removed.push(node);
            }
            Err(
                NodeCleanupFailure::ResourcesAlreadyCleanedUp
                | NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode,
            ) => {}
            Err(e) => cleanup.failed.push((node, format!("{e:?}"))),
        }
    }
    Ok(cleanup)
}

/// Creates the node of one process, with the cell's iceoryx2 configuration (see
/// [`ipc_config`](crate::ipc_config())). Half-created segments of the cell's prefix are
/// removed first ([`remove_half_created_segments`]): the node's creation cleans up dead nodes.
/// The dead nodes are removed before, and logged ([`remove_dead_nodes`]).
pub fn create_node(
    name: &str,
    config: &Config,
    signals: SignalHandlingMode,
) -> Result<IpcNode, NodeError> {
    remove_half_created_segments(
        std::path::Path::new(SHM_DIR),
        &config.global.prefix.to_string(),
        HALF_CREATED_SETTLE,
    );
    for (node, reason) in remove_dead_nodes(config)?.failed {
        tracing::warn!(node = %node.name, pid = node.pid, reason, "cannot remove a dead node");
    }
    let node_name = NodeName::new(name).map_err(|source| NodeError::InvalidName {
        name: name.to_owned(),
        source,
    })?;
    // A cycle process's short creation timeout also bounds its wait for the prefix's management
    // segment that the cell's first processes race to create: a creator descheduled for a few
    // milliseconds fails the node with `InternalError`, which the creation then no longer is.
    while_in_creation(
        || {
            NodeBuilder::new()
                .name(&node_name)
                .config(config)
                .signal_handling_mode(signals)
                .create::<ipc::Service>()
        },
        |e| matches!(e, NodeCreationFailure::InternalError),
    )
    .map_err(|source| NodeError::Create {
        name: name.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn half_created_dynamic_segments_of_the_prefix_are_removed_and_nothing_else() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("delta-half-created-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = |name: &str, bytes: usize, mode: u32| {
            let p = dir.join(name);
            std::fs::write(&p, vec![0u8; bytes]).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        };
        file("cellA_1111.dynamic", 0, 0o200); // killed before sizing it
        file("cellA_2222.dynamic", 64, 0o200); // killed before initialising it
        file("cellA_7777.connection", 0, 0o200); // a connection killed half-way
        file("cellA_3333.dynamic", 64, 0o600); // a live service
        file("cellA_4444.data", 0, 0o200); // not a dynamic segment
        file("cellB_5555.dynamic", 0, 0o200); // another cell's
        // One being created right now: sized and made readable 30 ms later, it is kept.
        let live = dir.join("cellA_6666.dynamic");
        std::fs::write(&live, b"").unwrap();
        std::fs::set_permissions(&live, std::fs::Permissions::from_mode(0o200)).unwrap();
        let creator = {
            let live = live.clone();
            std::thread::spawn(move || {
                std::thread::sleep(std::time::Duration::from_millis(30));
                std::fs::set_permissions(&live, std::fs::Permissions::from_mode(0o600)).unwrap();
                std::fs::write(&live, vec![0u8; 64]).unwrap();
            })
        };
        // The orphans are young too: they are removed once they stayed half-made for `settle`.
        let mut removed = super::remove_half_created_segments(
            &dir,
            "cellA_",
            std::time::Duration::from_millis(300),
        );
        creator.join().unwrap();
        removed.sort();
        assert_eq!(
            removed,
            [
                "cellA_1111.dynamic",
                "cellA_2222.dynamic",
                "cellA_7777.connection"
            ]
        );
        for kept in [
            "cellA_3333.dynamic",
            "cellA_4444.data",
            "cellB_5555.dynamic",
        ] {
            assert!(dir.join(kept).exists(), "{kept} was removed");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
