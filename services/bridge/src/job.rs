//! `delta/<cell>/job`: a line controller hands the cell its next job.
//!
//! A query's payload is a job file (TOML). With `[bridge].accept_jobs = true` the job is saved
//! under `--jobs-dir` and handed to the planner by `delta_handover::swap_planner`, the code path
//! of `deltactl swap-planner --job`: validated and planned first (a job that cannot be done is
//! refused with every violation), then a successor planner takes the running stream over. With
//! `accept_jobs = false` every job is refused, saying so. The reply is a `delta_fleet::JobReply`.
//!
//! Queries are answered one at a time on a thread of their own, so a hand-over (up to 10 s)
//! never holds the drain loop.

use anyhow::{Result, anyhow};
use delta_bridge::JobCounts;
use delta_fleet::{JobReply, zenoh};
use delta_handover::{CellOptions, Successor, SwapPlan};
use delta_service::{Cell, CommonArgs};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use zenoh::Wait;

/// Largest job file accepted over the network.
pub const MAX_JOB_BYTES: usize = 64 * 1024;

#[derive(Default)]
struct Counters {
    accepted: AtomicU64,
    refused: AtomicU64,
}

pub struct JobDesk {
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl JobDesk {
    /// Declares the queryable and starts the thread answering it.
    pub fn declare(
        session: &zenoh::Session,
        cell: &Cell,
        common: &CommonArgs,
        jobs_dir: PathBuf,
        accept: bool,
    ) -> Result<JobDesk> {
        let key = delta_fleet::job_key(&cell.name);
        let queryable = session
            .declare_queryable(key.clone())
            .wait()
            .map_err(|e| anyhow!("Zenoh queryable {key}: {e}"))?;
        // The desk's own view of the cell: the configuration as this bridge loaded it.
        let desk_cell = Cell {
            config: cell.config.clone(),
            config_path: cell.config_path.clone(),
            name: cell.name.clone(),
            ipc: cell.ipc.clone(),
        };
        let options = CellOptions {
            config: cell.config_path.clone(),
            ipc_root: common.ipc_root.clone(),
            ipc_prefix: common.ipc_prefix.clone(),
            cell: common.cell.clone(),
        };
        let counters = Arc::new(Counters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (c, s) = (counters.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("job-desk".into())
            .spawn(move || {
                let mut desk = Desk {
                    cell: desk_cell,
                    options,
                    jobs_dir,
                    accept,
                    successors: Vec::new(),
                    n: 0,
                };
                while !s.load(Ordering::Relaxed) {
                    desk.reap();
                    let Ok(Some(query)) = queryable.recv_timeout(Duration::from_millis(200)) else {
                        continue;
                    };
                    let reply = desk.answer(&query);
                    match reply.accepted {
                        true => c.accepted.fetch_add(1, Ordering::Relaxed),
                        false => c.refused.fetch_add(1, Ordering::Relaxed),
                    };
                    let text = serde_json::to_string(&reply).unwrap_or_default();
                    if let Err(e) = query
                        .reply(query.key_expr().clone(), text)
                        .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                        .wait()
                    {
                        tracing::warn!("job reply: {e}");
                    }
                }
            })?;
        Ok(JobDesk {
            counters,
            stop,
            thread: Some(thread),
        })
    }

    pub fn counts(&self) -> JobCounts {
        JobCounts {
            accepted: self.counters.accepted.load(Ordering::Relaxed),
            refused: self.counters.refused.load(Ordering::Relaxed),
        }
    }
}

impl Drop for JobDesk {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::warn!("the job thread panicked");
        }
    }
}

struct Desk {
    cell: Cell,
    options: CellOptions,
    jobs_dir: PathBuf,
    accept: bool,
    /// Successor planners started here, reaped once they end.
    successors: Vec<std::process::Child>,
    n: u64,
}

impl Desk {
    fn reap(&mut self) {
        self.successors
            .retain_mut(|c| matches!(c.try_wait(), Ok(None)));
    }

    fn answer(&mut self, query: &zenoh::query::Query) -> JobReply {
        let reply = self.handle(query);
        match &reply.accepted {
            true => tracing::info!(detail = reply.detail, "job accepted"),
            false => tracing::warn!(reason = reply.reason, "job refused"),
        }
        reply
    }

    fn handle(&mut self, query: &zenoh::query::Query) -> JobReply {
        if !self.accept {
            return JobReply::refused(format!(
                "cell '{}' takes no jobs over the network: [bridge].accept_jobs = false in {}",
                self.cell.name,
                self.cell.config_path.display()
            ));
        }
        let Some(payload) = query.payload() else {
            return JobReply::refused(
                "the query carries no job file (send its TOML text as the payload)",
            );
        };
        let bytes = payload.to_bytes();
        if bytes.len() > MAX_JOB_BYTES {
            return JobReply::refused(format!(
                "the job file has {} bytes (allowed: at most {MAX_JOB_BYTES})",
                bytes.len()
            ));
        }
        let Ok(text) = std::str::from_utf8(&bytes) else {
            return JobReply::refused("the job file is not UTF-8 text");
        };
        self.n += 1;
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        let stem = format!("job-{stamp}-{}-{}", std::process::id(), self.n);
        let file = self.jobs_dir.join(format!("{stem}.toml"));
        if let Err(e) =
            std::fs::create_dir_all(&self.jobs_dir).and_then(|()| std::fs::write(&file, text))
        {
            return JobReply::refused(format!("cannot save the job as {}: {e}", file.display()));
        }
        let plan = SwapPlan {
            successor: Successor::Job(file),
            rate: None,
            log: self.jobs_dir.join(format!("{stem}.planner.log")),
        };
        match delta_handover::swap_planner(
            &self.cell,
            &self.options,
            &plan,
            delta_service::Role::Bridge,
        ) {
            Ok(swapped) => {
                let detail = swapped.to_string();
                self.successors.push(swapped.process);
                JobReply::accepted(detail)
            }
            Err(e) => JobReply::refused(e.to_string()),
        }
    }
}
