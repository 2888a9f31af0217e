//! The vision input's plumbing (`[bridge].vision_input = true`): a Zenoh subscriber on
//! `delta/<cell>/vision/detections` hands each put's payload through a bounded queue to the drain
//! loop, which checks it (`delta_bridge::vision`) and publishes what it accepts on the cell's
//! `vision/items`. Zenoh's callback thread only queues (the iceoryx2 publisher is the drain
//! loop's); a detection that finds the queue full is dropped and counted.
//!
//! Header of a published item: cycle = the newest `io/state` cycle the bridge has seen (0 before
//! the first), stamp = now, epoch = the bridge's.

use anyhow::{Context, Result, anyhow};
use delta_bridge::vision::{self, Refusal};
use delta_fleet::zenoh::{self, Wait};
use delta_protocol::registry::{IO_STATE, VISION_ITEMS};
use delta_protocol::services::IpcNode;
use delta_protocol::{CellName, DetectedItem, Epoch, Header, JointState};
use delta_rt_support::monotonic_ns;
use delta_service::AtService;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;

/// Detections queued between Zenoh's thread and the drain loop: a second of a fast vision system
/// at a 1 ms drain is a few hundred.
const QUEUE: usize = 4096;
/// Refusals of one reason logged one by one before only every [`WARN_EVERY`]th is.
const WARN_FIRST: u64 = 16;
const WARN_EVERY: u64 = 1000;

pub struct VisionInput {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    rx: mpsc::Receiver<Vec<u8>>,
    queue_full: Arc<AtomicU64>,
    states: Subscriber<ipc::Service, JointState, ()>,
    publisher: Publisher<ipc::Service, DetectedItem, ()>,
    conveyors: Vec<String>,
    epoch: Epoch,
    newest_cycle: u64,
    forwarded: u64,
    publish_failures: u64,
    refused: BTreeMap<Refusal, u64>,
}

impl VisionInput {
    pub fn declare(
        session: &zenoh::Session,
        node: &IpcNode,
        cell: &CellName,
        conveyors: Vec<String>,
        epoch: Epoch,
    ) -> Result<VisionInput> {
        let publisher = VISION_ITEMS
            .open(node, cell)?
            .publisher_builder()
            .create()
            .with_context(|| {
                format!(
                    "cannot publish on {} (at most {} vision publishers per cell)",
                    VISION_ITEMS.name(cell),
                    delta_protocol::services::MAX_VISION_PUBLISHERS
                )
            })?;
        // The newest state is all it needs: a buffer of one keeps the newest (safe overflow).
        let states = IO_STATE
            .open(node, cell)?
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .with_context(|| format!("cannot subscribe to {}", IO_STATE.name(cell)))?;
        let (tx, rx) = mpsc::sync_channel::<Vec<u8>>(QUEUE);
        let queue_full = Arc::new(AtomicU64::new(0));
        let full = queue_full.clone();
        let key = delta_fleet::vision_detections_key(cell);
        let subscriber = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                if tx
                    .try_send(sample.payload().to_bytes().into_owned())
                    .is_err()
                {
                    full.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| anyhow!("Zenoh subscriber {key}: {e}"))?;
        tracing::info!(%key, conveyors = ?conveyors, "vision input on");
        Ok(VisionInput {
            _subscriber: subscriber,
            rx,
            queue_full,
            states,
            publisher,
            conveyors,
            epoch,
            newest_cycle: 0,
            forwarded: 0,
            publish_failures: 0,
            refused: Refusal::ALL.iter().map(|&r| (r, 0)).collect(),
        })
    }

    /// Takes the newest state's cycle and every queued detection: checked, published or refused.
    pub fn drain(&mut self) -> Result<()> {
        while let Some(state) = self.states.receive().at(IO_STATE.leaf)? {
            self.newest_cycle = state.payload().header.cycle;
        }
        while let Ok(payload) = self.rx.try_recv() {
            match vision::parse(&payload, &self.conveyors) {
                Ok(d) => {
                    let header = Header::new(self.newest_cycle, monotonic_ns(), self.epoch);
                    match delta_service::publish(&self.publisher, &d.item(header)) {
                        Ok(()) => self.forwarded += 1,
                        Err(e) => {
                            if self.publish_failures == 0 {
                                tracing::warn!(
                                    service = VISION_ITEMS.leaf,
                                    "cannot publish a detection: {e}"
                                );
                            }
                            self.publish_failures += 1;
                        }
                    }
                }
                Err(e) => {
                    let n = self.refused.entry(e.reason).or_default();
                    *n += 1;
                    if *n <= WARN_FIRST || n.is_multiple_of(WARN_EVERY) {
                        tracing::warn!(
                            reason = e.reason.name(),
                            field = %e.field,
                            value = %e.value,
                            refused = *n,
                            "vision detection refused: {e}"
                        );
                    }
                }
            }
        }
        Ok(())
    }

    pub fn forwarded(&self) -> u64 {
        self.forwarded
    }

    /// By reason, every reason listed.
    pub fn refused(&self) -> BTreeMap<String, u64> {
        self.refused
            .iter()
            .map(|(r, n)| (r.name().to_string(), *n))
            .collect()
    }

    pub fn dropped(&self) -> u64 {
        self.queue_full.load(Ordering::Relaxed) + self.publish_failures
    }
}
