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

/// Creates the node of one process, with the cell's iceoryx2 configuration (see
/// [`ipc_config`](crate::ipc_config())). Half-created segments of the cell's prefix are
/// removed first ([`remove_half_created_segments`]): the node's creation cleans up dead nodes.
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
