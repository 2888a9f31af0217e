//! The key expressions of a cell on Zenoh. A sample's key is the iceoryx2 name of its service
//! (`CellName::service`), so the one naming rule holds on both sides of the bridge.

use crate::FleetError;
use delta_protocol::CellName;
use delta_protocol::registry::{SERVICES, ServiceEntry};

/// The leaf of the liveliness token under `delta/<cell>/`.
const ALIVE: &str = "alive";
/// The leaf of the job queryable under `delta/<cell>/`.
const JOB: &str = "job";
/// The prefix of the schema queryables under `delta/<cell>/`.
const SCHEMA: &str = "schema";
/// The leaf under `delta/<cell>/` where a real vision system puts its detections (JSON, one
/// object per detection) for the bridge's vision input. Not a service of the cell: the bridge
/// forwards what it accepts onto `vision/items`.
pub const VISION_DETECTIONS: &str = "vision/detections";

/// Which cells a remote observer reads: one by name, or every cell it sees (`*`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CellSelector {
    One(CellName),
    All,
}

impl CellSelector {
    /// The key chunk that selects the cells.
    fn chunk(&self) -> &str {
        match self {
            CellSelector::One(c) => c.as_str(),
            CellSelector::All => "*",
        }
    }
}

impl std::str::FromStr for CellSelector {
    type Err = FleetError;
    fn from_str(s: &str) -> Result<CellSelector, FleetError> {
        if s == "*" {
            return Ok(CellSelector::All);
        }
        CellName::new(s)
            .map(CellSelector::One)
            .map_err(|e| FleetError::CellSelector {
                value: s.to_string(),
                reason: format!("{e} (or `*` for every cell)"),
            })
    }
}

/// `delta/<cell>/<leaf>`: where the bridge publishes the service `leaf`.
pub fn sample_key(cell: &CellName, leaf: &str) -> String {
    cell.service(leaf)
}

/// `delta/<cell or *>/<leaf>`.
pub fn sample_selector(cells: &CellSelector, leaf: &str) -> String {
    format!("delta/{}/{leaf}", cells.chunk())
}

/// `delta/<cell>/alive`.
pub fn alive_key(cell: &CellName) -> String {
    cell.service(ALIVE)
}

/// `delta/<cell or *>/alive`.
pub fn alive_selector(cells: &CellSelector) -> String {
    sample_selector(cells, ALIVE)
}

/// `delta/<cell>/job`.
pub fn job_key(cell: &CellName) -> String {
    cell.service(JOB)
}

/// `delta/<cell>/vision/detections`: where a vision system puts its detections.
pub fn vision_detections_key(cell: &CellName) -> String {
    cell.service(VISION_DETECTIONS)
}

/// `delta/<cell>/schema/<leaf>`.
pub fn schema_key(cell: &CellName, leaf: &str) -> String {
    cell.service(&format!("{SCHEMA}/{leaf}"))
}

/// The cell and the service of a sample's key; `None` for a key that is not one.
pub fn parse_sample_key(key: &str) -> Option<(CellName, &'static ServiceEntry)> {
    let rest = key.strip_prefix("delta/")?;
    let (cell, leaf) = rest.split_once('/')?;
    let entry = SERVICES.iter().find(|s| s.leaf == leaf)?;
    Some((CellName::new(cell).ok()?, entry))
}

/// The cell of a liveliness token's key.
pub fn parse_alive_key(key: &str) -> Option<CellName> {
    let cell = key
        .strip_prefix("delta/")?
        .strip_suffix(ALIVE)?
        .strip_suffix('/')?;
    CellName::new(cell).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_the_service_names() {
        let c = CellName::new("cell7").unwrap();
        for s in &SERVICES {
            let key = sample_key(&c, s.leaf);
            assert_eq!(key, s.name(&c));
            let (cell, entry) = parse_sample_key(&key).unwrap();
            assert_eq!((cell.as_str(), entry.leaf), ("cell7", s.leaf));
            zenoh::key_expr::KeyExpr::try_from(key).expect("a valid key expression");
        }
        assert_eq!(alive_key(&c), "delta/cell7/alive");
        assert_eq!(parse_alive_key("delta/cell7/alive"), Some(c.clone()));
        assert_eq!(parse_alive_key("delta/cell7/io/state"), None);
        assert_eq!(job_key(&c), "delta/cell7/job");
        assert_eq!(schema_key(&c, "io/state"), "delta/cell7/schema/io/state");
        assert!(parse_sample_key("delta/cell7/nope").is_none());
        let detections = vision_detections_key(&c);
        assert_eq!(detections, "delta/cell7/vision/detections");
        assert!(
            parse_sample_key(&detections).is_none(),
            "an input, not a sample"
        );
        zenoh::key_expr::KeyExpr::try_from(detections).expect("a valid key expression");
        assert!(parse_sample_key("other/cell7/io/state").is_none());
    }

    #[test]
    fn selectors_pick_one_cell_or_all() {
        let all: CellSelector = "*".parse().unwrap();
        assert_eq!(sample_selector(&all, "io/state"), "delta/*/io/state");
        assert_eq!(alive_selector(&all), "delta/*/alive");
        let one: CellSelector = "cell0".parse().unwrap();
        assert_eq!(
            sample_selector(&one, "ctrl/status"),
            "delta/cell0/ctrl/status"
        );
        let bad = "cell/0".parse::<CellSelector>().unwrap_err().to_string();
        assert!(bad.contains("\"cell/0\"") && bad.contains('*'), "{bad}");
        for s in [all, one] {
            zenoh::key_expr::KeyExpr::try_from(sample_selector(&s, "io/state")).unwrap();
        }
    }
}
