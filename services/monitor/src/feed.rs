//! The monitor's [`Model`] fed over Zenoh: what `delta-monitor --zenoh` draws in its terminal UI.
//!
//! A [`Feed`] subscribes to the published services of the selected cells (`delta/<cell>/…`, see
//! `delta_fleet`) and to their liveliness tokens (with history: cells already up are seen at
//! once). Zenoh's threads decode each sample ([`sample_of`]: the encoding version checked, the
//! logger's JSON back into the protocol's sample) and hand it over through a bounded queue
//! ([`QUEUE_SAMPLES`]; a sample that finds it full is counted, never waited for). The monitor's
//! loop drains the queue into one [`Model`] per cell, the very model a local monitor fills from
//! shared memory, so the terminal UI draws a remote cell exactly as a local one.
//!
//! A cell is present while its bridge holds its token; the processes of a remote cell are not
//! visible (the [`Snapshot`] lists none), its subscribed keys are.

use crate::model::{Model, Sample, Snapshot};
use delta_fleet::zenoh::Wait;
use delta_fleet::zenoh::sample::SampleKind;
use delta_fleet::{CellSelector, FleetError, check_encoding, parse_alive_key, parse_sample_key};
use delta_logger::decode::{Decoded, decode};
use delta_logger::json::Channel;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Instant;

/// Samples queued between Zenoh's threads and the monitor's loop at most (about 3 s of a cell
/// at 2 kHz with the shipped decimation).
pub const QUEUE_SAMPLES: usize = 16_384;

/// The typed sample of a message received on `channel`, or why it is not one.
pub fn sample_of(
    channel: Channel,
    encoding: &delta_fleet::zenoh::bytes::Encoding,
    payload: &[u8],
) -> Result<Sample, String> {
    check_encoding(encoding, &channel.schema_name()).map_err(|e| e.to_string())?;
    Ok(match decode(channel, payload).map_err(|e| e.to_string())? {
        Decoded::JointState(s) => Sample::State(s),
        Decoded::Torque(t) => Sample::Torque(t),
        Decoded::Setpoints(c) => Sample::Setpoints(c),
        Decoded::ControllerStatus(s) => Sample::Controller(s),
        Decoded::IoStatus(s) => Sample::Io(s),
        Decoded::VisionItem(s) => Sample::Item(s),
        Decoded::CameraStatus(s) => Sample::Camera(s),
    })
}

/// What Zenoh's threads hand to the loop.
enum Incoming {
    Sample {
        cell: String,
        key: String,
        seq: Option<u64>,
        /// Boxed: a sample is large beside the liveliness variant.
        sample: Result<Box<Sample>, String>,
    },
    Alive {
        cell: String,
        up: bool,
    },
}

/// One remote cell.
struct RemoteCell {
    alive: bool,
    model: Model,
    /// Per key: the next sequence number expected from the bridge.
    next_seq: BTreeMap<String, u64>,
    /// Samples the bridge sent that did not arrive.
    lost: u64,
    /// The newest sample refused (another encoding version, not the service's JSON).
    refused: Option<String>,
}

impl RemoteCell {
    fn new(history: usize) -> RemoteCell {
        RemoteCell {
            alive: false,
            model: Model::new(history),
            next_seq: BTreeMap::new(),
            lost: 0,
            refused: None,
        }
    }
}

/// The remote cells, each with its model.
pub struct Feed {
    history: usize,
    rx: mpsc::Receiver<Incoming>,
    cells: BTreeMap<String, RemoteCell>,
    dropped: Arc<AtomicU64>,
    _subscribers: Vec<delta_fleet::zenoh::pubsub::Subscriber<()>>,
}

impl Feed {
    /// Subscribes to the `cells` on `session`; `history`: points per sparkline.
    pub fn start(
        session: &delta_fleet::zenoh::Session,
        cells: &CellSelector,
        history: usize,
    ) -> Result<Feed, FleetError> {
        let (tx, rx) = mpsc::sync_channel(QUEUE_SAMPLES);
        let dropped = Arc::new(AtomicU64::new(0));
        let err = |what: String| move |source| FleetError::Session { what, source };
        let mut subscribers = Vec::new();
        let (alive_tx, alive_dropped) = (tx.clone(), dropped.clone());
        let alive = session
            .liveliness()
            .declare_subscriber(delta_fleet::alive_selector(cells))
            .history(true)
            .callback(move |s| {
                if let Some(cell) = parse_alive_key(s.key_expr().as_str()) {
                    let up = s.kind() == SampleKind::Put;
                    let incoming = Incoming::Alive {
                        cell: cell.to_string(),
                        up,
                    };
                    if alive_tx.try_send(incoming).is_err() {
                        alive_dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
            })
            .wait()
            .map_err(err(delta_fleet::alive_selector(cells)))?;
        subscribers.push(alive);
        for channel in Channel::ALL {
            let selector = delta_fleet::sample_selector(cells, channel.leaf());
            let (tx, dropped) = (tx.clone(), dropped.clone());
            let sub = session
                .declare_subscriber(selector.clone())
                .callback(move |s| {
                    let key = s.key_expr().as_str();
                    let Some((cell, _)) =
                        parse_sample_key(key).filter(|(_, e)| e.leaf == channel.leaf())
                    else {
                        return;
                    };
                    let incoming = Incoming::Sample {
                        cell: cell.to_string(),
                        key: key.to_string(),
                        seq: delta_fleet::sequence_of(&s),
                        sample: sample_of(channel, s.encoding(), &s.payload().to_bytes())
                            .map(Box::new),
                    };
                    if tx.try_send(incoming).is_err() {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(err(selector))?;
            subscribers.push(sub);
        }
        Ok(Feed {
            history,
            rx,
            cells: BTreeMap::new(),
            dropped,
            _subscribers: subscribers,
        })
    }

    /// Takes everything queued into the cells' models.
    pub fn drain(&mut self, now: Instant) {
        while let Ok(incoming) = self.rx.try_recv() {
            let history = self.history;
            match incoming {
                Incoming::Alive { cell, up } => {
                    let c = self
                        .cells
                        .entry(cell)
                        .or_insert_with(|| RemoteCell::new(history));
                    if c.alive && !up {
                        c.model.cell_gone();
                    }
                    c.alive = up;
                }
                Incoming::Sample {
                    cell,
                    key,
                    seq,
                    sample,
                } => {
                    let c = self
                        .cells
                        .entry(cell)
                        .or_insert_with(|| RemoteCell::new(history));
                    if let Some(seq) = seq {
                        let next = c.next_seq.entry(key).or_insert(seq);
                        // A bridge that started again counts from 0: not a loss.
                        c.lost += seq.saturating_sub(*next);
                        *next = seq + 1;
                    }
                    match sample {
                        Ok(s) => c.model.ingest(&s, now),
                        Err(e) => c.refused = Some(e),
                    }
                }
            }
        }
    }

    /// Appends a point to every cell's sparklines.
    pub fn tick(&mut self) {
        for c in self.cells.values_mut() {
            c.model.tick();
        }
    }

    /// The cells heard of, by name.
    pub fn cells(&self) -> Vec<String> {
        self.cells.keys().cloned().collect()
    }

    /// The model of `cell`, if it was heard of.
    pub fn model(&self, cell: &str) -> Option<&Model> {
        self.cells.get(cell).map(|c| &c.model)
    }

    /// Samples dropped because the loop fell behind, all cells.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The picture of `cell` at `now` (an absent, empty one for a cell not heard of).
    pub fn snapshot(&self, cell: &str, now: Instant) -> Snapshot {
        let Some(c) = self.cells.get(cell) else {
            return Model::new(1).snapshot(cell, false, vec![], vec![], vec![], now);
        };
        let attached = c.next_seq.keys().map(|k| format!("zenoh {k}")).collect();
        let mut errors = Vec::new();
        if c.lost > 0 {
            errors.push(format!(
                "{} samples sent by the bridge did not arrive",
                c.lost
            ));
        }
        let dropped = self.dropped();
        if dropped > 0 {
            errors.push(format!(
                "{dropped} samples dropped: the monitor fell behind"
            ));
        }
        if let Some(r) = &c.refused {
            errors.push(format!("refused: {r}"));
        }
        c.model
            .snapshot(cell, c.alive, Vec::new(), attached, errors, now)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_protocol::{
        ControllerKind, ControllerMode, ControllerStatus, Epoch, Header, IoStatus, JointState,
    };

    fn json_of<S: delta_protocol::json::JsonSample>(sample: &S) -> Vec<u8> {
        let mut out = Vec::new();
        delta_protocol::json::encode(sample, &mut out).unwrap();
        out
    }

    #[test]
    fn a_remote_message_becomes_the_sample_a_local_subscriber_gets() {
        let h = Header::new(5, 9, Epoch::from_raw(77).unwrap());
        let state = JointState::new(h, [0.1, 0.2, 0.3], [0.0; 3], [1.0; 3]);
        let enc = delta_fleet::sample_encoding(&Channel::IoState.schema_name());
        let payload = json_of(&state);
        let Ok(Sample::State(got)) = sample_of(Channel::IoState, &enc, &payload) else {
            panic!("a joint state");
        };
        assert_eq!(got, state);
        // Another encoding version, or the JSON of another service, is refused with the reason.
        let old = delta_fleet::zenoh::bytes::Encoding::APPLICATION_JSON
            .with_schema("delta.JointState;v=0");
        let e = sample_of(Channel::IoState, &old, &payload).unwrap_err();
        assert!(e.contains("v=0") && e.contains("v=1"), "{e}");
        let status = delta_fleet::sample_encoding(&Channel::CtrlStatus.schema_name());
        let e = sample_of(Channel::CtrlStatus, &status, &payload).unwrap_err();
        assert!(e.contains("delta.ControllerStatus"), "{e}");
    }

    #[test]
    fn the_feed_fills_one_model_per_cell_and_counts_losses() {
        let (tx, rx) = mpsc::sync_channel(64);
        let mut feed = Feed {
            history: 10,
            rx,
            cells: BTreeMap::new(),
            dropped: Arc::default(),
            _subscribers: Vec::new(),
        };
        let now = Instant::now();
        let epoch = Epoch::from_raw(3).unwrap();
        for cell in ["a", "b"] {
            tx.send(Incoming::Alive {
                cell: cell.into(),
                up: true,
            })
            .unwrap();
        }
        for (seq, k) in [(0, 1), (1, 2), (3, 4)] {
            let c = ControllerStatus::new(
                Header::new(k, 1, epoch),
                ControllerKind::Pid,
                ControllerMode::Tracking,
            );
            tx.send(Incoming::Sample {
                cell: "a".into(),
                key: "delta/a/ctrl/status".into(),
                seq: Some(seq),
                sample: Ok(Box::new(Sample::Controller(c))),
            })
            .unwrap();
        }
        let io = IoStatus::new(
            Header::new(8, 1, epoch),
            delta_protocol::BackendKind::Simulation,
            delta_protocol::ClockKind::Lockstep,
            500_000,
        );
        tx.send(Incoming::Sample {
            cell: "b".into(),
            key: "delta/b/io/status".into(),
            seq: Some(0),
            sample: Ok(Box::new(Sample::Io(io))),
        })
        .unwrap();
        feed.drain(now);
        assert_eq!(feed.cells(), ["a", "b"]);
        let a = feed.snapshot("a", now);
        assert_eq!(a.controller.as_ref().map(|c| c.cycle), Some(4));
        assert!(a.io.is_none(), "cell b's status is not cell a's");
        assert_eq!(a.attached, ["zenoh delta/a/ctrl/status"]);
        assert_eq!(
            a.errors,
            ["1 samples sent by the bridge did not arrive"],
            "seq 2 missing"
        );
        let b = feed.snapshot("b", now);
        assert_eq!(b.io.map(|i| i.cycle), Some(8));
        assert_eq!(b.state, crate::model::CellState::Running);
        tx.send(Incoming::Alive {
            cell: "b".into(),
            up: false,
        })
        .unwrap();
        feed.drain(now);
        assert_eq!(
            feed.snapshot("b", now).state,
            crate::model::CellState::Absent
        );
        assert_eq!(
            feed.snapshot("nobody", now).state,
            crate::model::CellState::Absent
        );
    }
}
