//! The segment in the MainDevice's own process: a thread takes ethercrab's sendable frames
//! (`PduTx::next_sendable_frame`, `SendableFrame::send_blocking`), passes them through the
//! segment and hands the replies back (`PduRx::receive_frame`), after the knob's delay. No
//! socket, no privileges.

use crate::segment::{Outcome, Segment};
use ethercrab::{PduRx, PduTx};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::task::{Wake, Waker};
use std::thread::{JoinHandle, Thread};
use std::time::{Duration, Instant};

/// Longest sleep of the loop when nothing is due (the MainDevice's waker cuts it short).
const IDLE: Duration = Duration::from_millis(1);

struct Unpark(Thread);

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }
}

/// The running loop; dropping it stops and joins the thread.
pub struct InProcess {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl InProcess {
    /// Starts the loop on its own thread.
    pub fn spawn(tx: PduTx<'static>, rx: PduRx<'static>, segment: Arc<Mutex<Segment>>) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("ecat-sim".into())
            .spawn(move || run(tx, rx, &segment, &flag))
            .ok();
        Self { stop, thread }
    }
}

impl Drop for InProcess {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

fn run(
    mut tx: PduTx<'static>,
    mut rx: PduRx<'static>,
    segment: &Mutex<Segment>,
    stop: &AtomicBool,
) {
    let waker = Waker::from(Arc::new(Unpark(std::thread::current())));
    let mut pending: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
    let mut reply = Vec::with_capacity(1600);
    while !stop.load(Ordering::Acquire) && !tx.should_exit() {
        tx.replace_waker(&waker);
        while let Some(frame) = tx.next_sendable_frame() {
            let sent = frame.send_blocking(|bytes| {
                let mut seg = segment.lock().unwrap_or_else(PoisonError::into_inner);
                if seg.process(bytes, &mut reply) == Outcome::Reply {
                    pending.push_back((Instant::now() + seg.knobs.reply_delay, reply.clone()));
                }
                Ok(bytes.len())
            });
            if let Err(e) = sent {
                tracing::error!("in-process send: {e}");
            }
        }
        let now = Instant::now();
        {
            let mut seg = segment.lock().unwrap_or_else(PoisonError::into_inner);
            seg.check_watchdogs(now);
            seg.check_sync_errors(now);
        }
        while pending.front().is_some_and(|(due, _)| *due <= now) {
            if let Some((_, frame)) = pending.pop_front() {
                // A reply to a frame the MainDevice gave up on (timed out) is refused: fine.
                if let Err(e) = rx.receive_frame(&frame) {
                    tracing::debug!("reply not taken: {e}");
                }
            }
        }
        let sleep = pending.front().map_or(IDLE, |(due, _)| {
            due.saturating_duration_since(now).min(IDLE)
        });
        std::thread::park_timeout(sleep);
    }
}
