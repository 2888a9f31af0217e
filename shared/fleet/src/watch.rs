//! A remote view of cells: what `delta-monitor --zenoh` and `deltactl status --zenoh` show.
//!
//! A [`Watcher`] subscribes to every publish-subscribe service of the selected cells and to their
//! liveliness tokens (with history, so cells already up are seen at once). Per cell it keeps
//! whether the bridge is alive and, per service, how many samples came, the first and newest
//! cycle, the smallest and largest step between two cycles (1 and 1: every cycle, in order),
//! samples out of order or repeated, samples lost between bridge and watcher (the bridge's sequence numbers)
//! and the newest message as JSON (the logger's encoding, decoded).

use crate::{CellSelector, FleetError, check_encoding, parse_alive_key, parse_sample_key};
use delta_protocol::registry::{self, SERVICES};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use zenoh::Wait;
use zenoh::sample::SampleKind;

/// One service of one cell as seen remotely.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ServiceView {
    pub received: u64,
    pub first_cycle: Option<u64>,
    pub last_cycle: Option<u64>,
    /// Smallest and largest step between the cycles of two samples in a row (same producer).
    pub cycle_step_min: Option<u64>,
    pub cycle_step_max: Option<u64>,
    /// Samples whose cycle is before the previous one's.
    pub out_of_order: u64,
    /// Samples of the previous one's cycle again (a status repeated while the cell waits).
    pub repeats: u64,
    /// Samples the bridge sent that did not arrive.
    pub lost: u64,
    /// Samples refused: another encoding version, or not the service's JSON.
    pub refused: u64,
    /// The newest message.
    pub latest: Option<Value>,
    #[serde(skip)]
    next_seq: Option<u64>,
    #[serde(skip)]
    epoch: Option<String>,
}

impl ServiceView {
    fn record(&mut self, seq: Option<u64>, message: Value) {
        let header = &message["header"];
        let (Some(cycle), Some(epoch)) = (header["cycle"].as_u64(), header["epoch"].as_str())
        else {
            self.refused += 1;
            return;
        };
        self.received += 1;
        if let Some(seq) = seq {
            if let Some(next) = self.next_seq
                && seq > next
            {
                self.lost += seq - next;
            }
            self.next_seq = Some(seq + 1);
        }
        if self.epoch.as_deref() == Some(epoch)
            && let Some(last) = self.last_cycle
        {
            match cycle.checked_sub(last) {
                Some(0) => self.repeats += 1,
                Some(step) => {
                    self.cycle_step_min = Some(self.cycle_step_min.map_or(step, |m| m.min(step)));
                    self.cycle_step_max = Some(self.cycle_step_max.map_or(step, |m| m.max(step)));
                }
                None => self.out_of_order += 1,
            }
        }
        self.epoch = Some(epoch.to_string());
        self.first_cycle.get_or_insert(cycle);
        self.last_cycle = Some(cycle);
        self.latest = Some(message);
    }
}

/// One cell as seen remotely.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CellView {
    pub cell: String,
    /// Whether the cell's bridge holds its liveliness token.
    pub alive: bool,
    /// Per service leaf (`ctrl/status`).
    pub services: BTreeMap<String, ServiceView>,
}

impl CellView {
    /// The newest message of `leaf`, if one came.
    pub fn latest(&self, leaf: &str) -> Option<&Value> {
        self.services.get(leaf)?.latest.as_ref()
    }
}

type Views = Arc<Mutex<BTreeMap<String, CellView>>>;

/// Subscriptions that keep [`CellView`]s up to date.
pub struct Watcher {
    views: Views,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn with_cell(views: &Views, cell: &str, f: impl FnOnce(&mut CellView)) {
    if let Ok(mut v) = views.lock() {
        let view = v.entry(cell.to_string()).or_insert_with(|| CellView {
            cell: cell.to_string(),
            ..CellView::default()
        });
        f(view);
    }
}

impl Watcher {
    pub fn start(session: &zenoh::Session, cells: &CellSelector) -> Result<Watcher, FleetError> {
        let views: Views = Arc::default();
        let mut subscribers = Vec::new();
        let err = |what: String| move |source| FleetError::Session { what, source };
        let alive_views = views.clone();
        let alive = session
            .liveliness()
            .declare_subscriber(crate::alive_selector(cells))
            .history(true)
            .callback(move |s| {
                if let Some(cell) = parse_alive_key(s.key_expr().as_str()) {
                    let up = s.kind() == SampleKind::Put;
                    with_cell(&alive_views, cell.as_str(), |v| v.alive = up);
                }
            })
            .wait()
            .map_err(err(crate::alive_selector(cells)))?;
        subscribers.push(alive);
        let published = SERVICES
            .iter()
            .filter(|s| !s.is_event() && s.leaf != registry::LOG_STATUS.leaf);
        for service in published {
            let selector = crate::sample_selector(cells, service.leaf);
            let views = views.clone();
            let schema = format!(
                "delta.{}",
                service.payload().map(|p| p.name).unwrap_or_default()
            );
            let sub = session
                .declare_subscriber(selector.clone())
                .callback(move |s| {
                    let Some((cell, entry)) = parse_sample_key(s.key_expr().as_str()) else {
                        return;
                    };
                    let seq = crate::sequence_of(&s);
                    let message = check_encoding(s.encoding(), &schema).ok().and_then(|()| {
                        serde_json::from_slice::<Value>(&s.payload().to_bytes()).ok()
                    });
                    with_cell(&views, cell.as_str(), |v| {
                        let view = v.services.entry(entry.leaf.to_string()).or_default();
                        match message {
                            Some(m) => view.record(seq, m),
                            None => view.refused += 1,
                        }
                    });
                })
                .wait()
                .map_err(err(selector))?;
            subscribers.push(sub);
        }
        Ok(Watcher {
            views,
            _subscribers: subscribers,
        })
    }

    /// The cells seen so far, by name.
    pub fn cells(&self) -> Vec<CellView> {
        self.views
            .lock()
            .map(|v| v.values().cloned().collect())
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn message(cycle: u64, epoch: &str) -> Value {
        json!({"header": {"cycle": cycle, "epoch": epoch, "stamp_ns": 1, "protocol_version": 1}})
    }

    #[test]
    fn a_view_counts_steps_order_and_losses() {
        let mut v = ServiceView::default();
        for (seq, cycle) in [(0, 10), (1, 11), (2, 12), (4, 14), (5, 13), (6, 13)] {
            v.record(Some(seq), message(cycle, "a"));
        }
        assert_eq!(v.received, 6);
        assert_eq!(v.repeats, 1);
        assert_eq!(v.lost, 1);
        assert_eq!((v.cycle_step_min, v.cycle_step_max), (Some(1), Some(2)));
        assert_eq!(v.out_of_order, 1);
        assert_eq!((v.first_cycle, v.last_cycle), (Some(10), Some(13)));
        // A new producer epoch starts its own sequence of cycles.
        v.record(Some(7), message(0, "b"));
        assert_eq!(v.out_of_order, 1);
        v.record(Some(8), json!({"no": "header"}));
        assert_eq!(v.refused, 1);
    }
}
