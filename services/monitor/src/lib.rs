//! `delta-monitor`: a live view of a running cell. See `main.rs` for the modes.
//!
//! - [`args`]: the command line, parsed and built back;
//! - [`attach`]: subscribers only, opened on services the cell created, dropped when it goes;
//! - [`model`]: the newest samples, sparkline histories, timing window and the [`model::Snapshot`];
//! - [`fox`]: the same channels over the Foxglove WebSocket protocol;
//! - [`feed`]: the model fed over Zenoh from a cell's bridge (`--zenoh`);
//! - [`tui`]: the terminal UI.

pub mod args;
pub mod attach;
pub mod feed;
pub mod fox;
pub mod model;
pub mod tui;

use delta_fleet::watch::CellView;
use delta_service::{NodeEntry, NodeLiveness, Role};
use serde::{Deserialize, Serialize};

/// What `delta-monitor --zenoh ENDPOINT --json` prints: the cells heard of through their bridges.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FleetView {
    /// `zenoh <endpoint>`.
    pub source: String,
    pub cells: Vec<CellView>,
}

/// The cell's nodes ([`delta_service::Cell::nodes`]) without this process's own; and whether a
/// process of the cell proper (controller, I/O, planner, ...) is alive. A role no process of
/// the project has counts as the cell's: only a known observer is not.
pub fn cell_nodes(nodes: Vec<NodeEntry>, own_pid: i32) -> (Vec<NodeEntry>, bool) {
    let mine: Vec<NodeEntry> = nodes.into_iter().filter(|n| n.pid != own_pid).collect();
    let alive = mine.iter().any(|n| {
        n.state == NodeLiveness::Alive
            && n.role
                .as_deref()
                .is_some_and(|role| Role::from_name(role).is_none_or(|r| !r.is_observer()))
    });
    (mine, alive)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(role: &str, pid: i32, state: NodeLiveness) -> NodeEntry {
        NodeEntry {
            name: format!("{role}.cell0"),
            role: Some(role.into()),
            pid,
            state,
        }
    }

    #[test]
    fn only_the_cell_proper_makes_it_present() {
        let nodes = vec![
            node("monitor", 1, NodeLiveness::Alive),
            node("logger", 2, NodeLiveness::Alive),
            node("run", 3, NodeLiveness::Alive),
            node("controller", 4, NodeLiveness::Dead),
        ];
        let (mine, alive) = cell_nodes(nodes.clone(), 1);
        assert!(!alive, "observers and dead nodes are not the cell");
        assert_eq!(mine.len(), 3, "own node is left out");
        let mut more = nodes;
        more.push(node("sim-io", 5, NodeLiveness::Alive));
        assert!(cell_nodes(more, 1).1);
    }
}
