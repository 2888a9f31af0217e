//! The bridge's way onto the network: a bounded queue between the drain (which takes samples off
//! the cell's shared memory) and one sender thread (which puts them on Zenoh).
//!
//! A Zenoh put of a sample waits when the link, or a router or peer down the line, does not take
//! it (the publishers use `CongestionControl::Block`, so that a reader that keeps up gets every
//! sample). Only the sender thread ever waits: the drain hands each sample over with `try_send`
//! and, when the queue is full, drops it and counts it (`dropped` in the bridge's summary). So a
//! stalled network never holds the drain, and the drain never holds the cell (iceoryx2's safe
//! overflow would anyway); a lockstep run paced by the bridge (`--pace`) is paced by what was put
//! on the network ([`Progress::pace_cycle`]), so the queue never overflows there.
//!
//! Samples leave in the order they were queued, all services through the one queue; each
//! carries its sequence number on its key, given when it is queued (a dropped sample's number is
//! skipped, so a reader sees the drop as a sample lost).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// Samples the queue holds at most: about two seconds of the shipped `[bridge.publish]` at
/// 2 kHz (4 460 samples/s), and far more than a paced lockstep run has in flight (a window of
/// 128 cycles).
pub const OUTBOX_SAMPLES: usize = 8192;

/// What the sender thread reports of one service, read by the drain for pacing and by the summary.
#[derive(Debug, Default)]
pub struct Progress {
    /// Samples queued (accepted by the queue).
    queued: AtomicU64,
    /// Samples put on the network (`put` returned, successfully or not).
    sent: AtomicU64,
    /// Samples whose put failed.
    send_errors: AtomicU64,
    /// Cycle through which this service has been handled once the newest sent sample is out
    /// (`u64::MAX`: none yet).
    sent_through: AtomicU64,
}

impl Progress {
    pub fn new() -> Arc<Progress> {
        Arc::new(Progress {
            sent_through: AtomicU64::new(u64::MAX),
            ..Progress::default()
        })
    }

    pub fn sent(&self) -> u64 {
        self.sent.load(Ordering::Acquire)
    }

    pub fn send_errors(&self) -> u64 {
        self.send_errors.load(Ordering::Relaxed)
    }

    /// The cycle through which this service is out on the network, given `drained` (the newest
    /// cycle taken off the cell): `drained` when nothing of it waits in the queue, otherwise the
    /// cycle of the newest sample sent.
    pub fn pace_cycle(&self, drained: Option<u64>) -> Option<u64> {
        // `sent` is stored after `sent_through`: equal counts mean the last queued one is out.
        let sent = self.sent.load(Ordering::Acquire);
        if sent == self.queued.load(Ordering::Acquire) {
            return drained;
        }
        match self.sent_through.load(Ordering::Acquire) {
            u64::MAX => None,
            k => Some(k),
        }
    }
}

/// One sample on its way out.
struct Outgoing {
    /// Index of the service's publisher.
    port: usize,
    payload: Vec<u8>,
    seq: u64,
    /// The service's newest drained cycle once this sample was taken.
    through: u64,
}

/// The drain's end of the queue.
pub struct Outbox {
    tx: Option<mpsc::SyncSender<Outgoing>>,
    done: mpsc::Receiver<()>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// One service's handle on the queue.
pub struct Lane {
    port: usize,
    /// `None` once closed.
    tx: Option<mpsc::SyncSender<Outgoing>>,
    progress: Arc<Progress>,
    /// The next sequence number on this service's key.
    seq: u64,
    /// Samples the full queue refused.
    dropped: u64,
}

impl Lane {
    /// Queues `payload`; `false` (counted) when the queue is full. `through` is the service's
    /// newest drained cycle.
    pub fn offer(&mut self, payload: Vec<u8>, through: u64) -> bool {
        let item = Outgoing {
            port: self.port,
            payload,
            seq: self.seq,
            through,
        };
        self.seq += 1;
        // Counted before the send: the sender may put it before `try_send` returns.
        self.progress.queued.fetch_add(1, Ordering::AcqRel);
        match self.tx.as_ref().map(|tx| tx.try_send(item)) {
            Some(Ok(())) => true,
            _ => {
                self.progress.queued.fetch_sub(1, Ordering::AcqRel);
                self.dropped += 1;
                false
            }
        }
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Offers nothing more: once every lane is closed, the sender ends when the queue is empty.
    pub fn close(&mut self) {
        self.tx = None;
    }

    pub fn progress(&self) -> &Progress {
        &self.progress
    }
}

/// Puts samples on the network: the sender thread's side of a service.
pub trait Sender: Send {
    /// Puts one sample; the error text when Zenoh refuses it.
    fn put(&self, payload: Vec<u8>, seq: u64) -> Result<(), String>;
    fn key(&self) -> String;
}

impl Sender for delta_fleet::zenoh::pubsub::Publisher<'static> {
    fn put(&self, payload: Vec<u8>, seq: u64) -> Result<(), String> {
        use delta_fleet::zenoh::Wait;
        delta_fleet::zenoh::pubsub::Publisher::put(self, payload)
            .attachment(delta_fleet::sequence_attachment(seq).to_vec())
            .wait()
            .map_err(|e| e.to_string())
    }
    fn key(&self) -> String {
        self.key_expr().to_string()
    }
}

/// The lanes of an outbox being built, before its sender thread starts.
pub struct OutboxBuilder {
    tx: mpsc::SyncSender<Outgoing>,
    rx: mpsc::Receiver<Outgoing>,
    senders: Vec<(Box<dyn Sender>, Arc<Progress>)>,
}

impl OutboxBuilder {
    pub fn new(capacity: usize) -> OutboxBuilder {
        let (tx, rx) = mpsc::sync_channel(capacity);
        OutboxBuilder {
            tx,
            rx,
            senders: Vec::new(),
        }
    }

    /// A lane for a service whose samples `sender` puts.
    pub fn lane(&mut self, sender: Box<dyn Sender>) -> Lane {
        let progress = Progress::new();
        self.senders.push((sender, progress.clone()));
        Lane {
            port: self.senders.len() - 1,
            tx: Some(self.tx.clone()),
            progress,
            seq: 0,
            dropped: 0,
        }
    }

    /// Starts the sender thread.
    pub fn start(self) -> std::io::Result<Outbox> {
        let OutboxBuilder { tx, rx, senders } = self;
        let (done_tx, done) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("zenoh-sender".into())
            .spawn(move || {
                let mut warned = vec![false; senders.len()];
                // Ends once every lane and the outbox's own end are dropped and the queue is empty.
                for item in rx {
                    let (sender, progress) = &senders[item.port];
                    if let Err(e) = sender.put(item.payload, item.seq) {
                        progress.send_errors.fetch_add(1, Ordering::Relaxed);
                        if !warned[item.port] {
                            warned[item.port] = true;
                            tracing::warn!(key = %sender.key(), "cannot publish: {e}");
                        }
                    }
                    progress.sent_through.store(item.through, Ordering::Release);
                    progress.sent.fetch_add(1, Ordering::AcqRel);
                }
                drop(senders);
                let _ = done_tx.send(());
            })?;
        Ok(Outbox {
            tx: Some(tx),
            done,
            thread: Some(thread),
        })
    }
}

impl Outbox {
    /// Lets the sender put what is queued (the lanes must be closed first), for at most
    /// `timeout`; whether it finished (if not, the rest is left to the session's close).
    pub fn finish(mut self, timeout: Duration) -> bool {
        self.tx = None;
        let finished = self.done.recv_timeout(timeout).is_ok();
        if finished && let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        finished
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// What a network got: (sequence number, payload).
    type Got = Arc<Mutex<Vec<(u64, Vec<u8>)>>>;

    /// A network that takes samples only when let through, recording what it got.
    struct Gate {
        open: Arc<Mutex<bool>>,
        got: Got,
    }

    impl Sender for Gate {
        fn put(&self, payload: Vec<u8>, seq: u64) -> Result<(), String> {
            while !*self.open.lock().unwrap() {
                std::thread::sleep(Duration::from_millis(1));
            }
            self.got.lock().unwrap().push((seq, payload));
            Ok(())
        }
        fn key(&self) -> String {
            "gate".into()
        }
    }

    #[test]
    fn a_blocked_network_never_blocks_the_drain_and_drops_are_counted_and_numbered() {
        let open = Arc::new(Mutex::new(false));
        let got: Got = Arc::default();
        let mut builder = OutboxBuilder::new(4);
        let mut lane = builder.lane(Box::new(Gate {
            open: open.clone(),
            got: got.clone(),
        }));
        let outbox = builder.start().unwrap();
        // The sender holds one sample at the closed gate, the queue four more; the rest is
        // refused at once (this loop would hang if offering waited).
        let accepted = (0..20u64).filter(|&k| lane.offer(vec![k as u8], k)).count();
        assert!((4..=5).contains(&accepted), "{accepted} accepted");
        assert_eq!(lane.dropped(), 20 - accepted as u64);
        assert_eq!(
            lane.progress().pace_cycle(Some(19)),
            None,
            "nothing out yet"
        );
        *open.lock().unwrap() = true;
        lane.close();
        assert!(!lane.offer(vec![99], 99), "a closed lane takes nothing");
        assert!(outbox.finish(Duration::from_secs(10)));
        let got = got.lock().unwrap();
        assert_eq!(got.len(), accepted);
        // In order, numbered from 0; the refused ones' numbers are skipped, not reused.
        assert!(got.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 < w[1].1));
        assert_eq!(got[0].0, 0);
    }

    #[test]
    fn pacing_follows_what_was_sent() {
        let open = Arc::new(Mutex::new(true));
        let got: Got = Arc::default();
        let mut builder = OutboxBuilder::new(16);
        let mut lane = builder.lane(Box::new(Gate {
            open: open.clone(),
            got: got.clone(),
        }));
        let outbox = builder.start().unwrap();
        assert_eq!(lane.progress().pace_cycle(None), None);
        assert_eq!(
            lane.progress().pace_cycle(Some(3)),
            Some(3),
            "nothing queued: the drained cycle"
        );
        *open.lock().unwrap() = false;
        assert!(lane.offer(vec![1], 10));
        assert!(lane.offer(vec![2], 11));
        // Nothing of cycles 10 and 11 is out: pacing holds at what was.
        assert_eq!(lane.progress().pace_cycle(Some(11)), None);
        *open.lock().unwrap() = true;
        let start = std::time::Instant::now();
        while lane.progress().sent() < 2 {
            assert!(start.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(lane.progress().pace_cycle(Some(11)), Some(11));
        drop(lane);
        assert!(outbox.finish(Duration::from_secs(10)));
    }
}
