//! `--pace-logger` (lockstep only): the clock stays within [`LOGGER_PACE_WINDOW`] cycles of the
//! slowest logger that asked to be waited for, so a logger's subscriber buffers (256 samples)
//! never overflow however fast the lockstep loop runs and however long the logger is descheduled.
//!
//! Loggers register by publishing `LoggerStatus` with `pace = 1` on `log/status` (`delta-logger
//! --pace`); one that publishes `Closing` is let go. Before publishing state `k`, the clock waits
//! (sleeping, never spinning) until every registered logger reports `drained_cycle + WINDOW >= k`.
//! A logger that makes the clock wait longer than the patience (half of
//! `[io].lockstep_timeout_s`, so the controller's own lockstep wait never runs out first) is
//! dropped with a warning: a killed logger stalls the cell once, not for ever.
//!
//! Determinism: the wait only delays cycles; nothing that is computed depends on when a cycle
//! runs. The realtime clock never creates a pacer.

use anyhow::{Result, bail};
use delta_protocol::registry::LOG_STATUS;
use delta_protocol::services::{self, IpcNode, MAX_LOGGERS};
use delta_protocol::{CellName, LOGGER_PACE_WINDOW, LoggerState, LoggerStatus};
use delta_rt_support::shutdown;
use delta_service::AtService;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use std::time::{Duration, Instant};

/// How often a waiting clock looks at the loggers' status again.
const PACE_POLL: Duration = Duration::from_micros(200);

#[derive(Debug, Clone, Copy)]
struct Paced {
    epoch: u64,
    /// `LoggerStatus::drained_cycle` (`u64::MAX`: nothing yet).
    drained: u64,
}

impl Paced {
    /// Whether state `k` would run more than the window ahead of this logger (the first window
    /// of cycles is free: nothing has been drained before the first state).
    fn lags(&self, k: u64) -> bool {
        k >= LOGGER_PACE_WINDOW
            && (self.drained == u64::MAX || self.drained.saturating_add(LOGGER_PACE_WINDOW) < k)
    }
}

pub struct LoggerPacer {
    sub: Subscriber<ipc::Service, LoggerStatus, ()>,
    loggers: [Option<Paced>; MAX_LOGGERS],
    patience: Duration,
    /// Cycles that waited for a logger, and how long they waited in total.
    pub waits: u64,
    pub waited: Duration,
    /// Loggers dropped for making the clock wait longer than the patience.
    pub dropped: u64,
}

impl LoggerPacer {
    pub fn new(node: &IpcNode, cell: &CellName, patience: Duration) -> Result<LoggerPacer> {
        let sub = LOG_STATUS
            .open(node, cell)?
            .subscriber_builder()
            .buffer_size(services::LOGGER_STATUS_QOS.subscriber_max_buffer_size)
            .create()
            .at(LOG_STATUS.leaf)?;
        Ok(LoggerPacer {
            sub,
            loggers: [None; MAX_LOGGERS],
            patience,
            waits: 0,
            waited: Duration::ZERO,
            dropped: 0,
        })
    }

    /// Takes the loggers' newest status (allocation-free: it runs inside the cycle).
    fn update(&mut self) -> Result<()> {
        while let Some(sample) = self.sub.receive().at(LOG_STATUS.leaf)? {
            let s = *sample.payload();
            drop(sample);
            if s.validate().is_err() || !s.paces() {
                continue;
            }
            let epoch = s.header.epoch;
            let closing = s.state == LoggerState::Closing as u8;
            let known = self
                .loggers
                .iter()
                .position(|l| l.is_some_and(|l| l.epoch == epoch));
            match (known, closing) {
                (Some(i), true) => self.loggers[i] = None,
                (Some(i), false) => {
                    self.loggers[i] = Some(Paced {
                        epoch,
                        drained: s.drained_cycle,
                    })
                }
                (None, false) => {
                    if let Some(i) = self.loggers.iter().position(Option::is_none) {
                        self.loggers[i] = Some(Paced {
                            epoch,
                            drained: s.drained_cycle,
                        });
                    }
                }
                (None, true) => {}
            }
        }
        Ok(())
    }

    /// Before the clock starts: waits for a pacing logger to announce itself.
    pub fn wait_for_logger(&mut self, timeout: Duration, cell: &CellName) -> Result<()> {
        let start = Instant::now();
        loop {
            self.update()?;
            if self.loggers.iter().any(Option::is_some) || shutdown::requested() {
                return Ok(());
            }
            if start.elapsed() > timeout {
                bail!(
                    "--pace-logger: no logger of cell '{cell}' asked to be waited for within \
                     {timeout:?} (start `delta-logger --pace` first, or drop --pace-logger)"
                );
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Before state `k` is published: waits until every registered logger has drained through
    /// `k - LOGGER_PACE_WINDOW`.
    pub fn before_cycle(&mut self, k: u64) -> Result<()> {
        self.update()?;
        let mut started: Option<Instant> = None;
        loop {
            if !self.loggers.iter().flatten().any(|l| l.lags(k)) || shutdown::requested() {
                break;
            }
            let t0 = *started.get_or_insert_with(Instant::now);
            if t0.elapsed() > self.patience {
                for slot in &mut self.loggers {
                    if let Some(l) = slot.filter(|l| l.lags(k)) {
                        tracing::warn!(
                            cycle = k,
                            logger_epoch = %format!("{:016x}", l.epoch),
                            "a pacing logger made the clock wait longer than {:?}: no longer \
                             waiting for it (killed or stuck)",
                            self.patience
                        );
                        *slot = None;
                        self.dropped += 1;
                    }
                }
                break;
            }
            std::thread::sleep(PACE_POLL);
            self.update()?;
        }
        if let Some(t0) = started {
            self.waits += 1;
            self.waited += t0.elapsed();
        }
        Ok(())
    }
}
