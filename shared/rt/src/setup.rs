//! The real-time setup of a loop thread in one call: pin, lock memory and prefault the stack,
//! then SCHED_FIFO, each step under a [`Requirement`].
//!
//! Only a missing *permission* can be downgraded to a warning. A wrong core number or priority
//! is a configuration error and always fails: running on the wrong core "for now" hides it.

use thiserror::Error;

use crate::affinity::{self, AffinityError};
use crate::memory::{self, MemLockError};
use crate::sched::{self, SchedError};

/// What to do when the system does not permit a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Requirement {
    /// Refuse to run: production, where timing without real-time rights is a lie.
    Required,
    /// Warn loudly and continue without it: development machines, CI, lockstep runs.
    BestEffort,
}

/// What the thread asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeConfig {
    /// Core to pin to; `None` leaves the affinity alone.
    pub core: Option<usize>,
    /// SCHED_FIFO priority (1..=99); `None` stays SCHED_OTHER.
    pub fifo_priority: Option<i32>,
    /// SCHED_RESET_ON_FORK with SCHED_FIFO, so spawned children start as SCHED_OTHER.
    pub reset_on_fork: bool,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: bool,
    /// Stack bytes to prefault (0: none).
    pub prefault_stack_bytes: usize,
    pub requirement: Requirement,
}

impl RealtimeConfig {
    /// Nothing real-time: for lockstep runs and tests.
    pub const NONE: Self = Self {
        core: None,
        fifo_priority: None,
        reset_on_fork: true,
        lock_memory: false,
        prefault_stack_bytes: 0,
        requirement: Requirement::BestEffort,
    };
}

/// The result of one step.
#[derive(Debug)]
pub enum Outcome<E> {
    Applied,
    /// Not asked for.
    Skipped,
    /// Not permitted, tolerated under [`Requirement::BestEffort`]; the reason is kept.
    Degraded(E),
}

impl<E> Outcome<E> {
    pub fn is_degraded(&self) -> bool {
        matches!(self, Outcome::Degraded(_))
    }
}

/// What [`RealtimeConfig::apply`] achieved.
#[derive(Debug)]
pub struct RealtimeReport {
    pub affinity: Outcome<AffinityError>,
    pub memory: Outcome<MemLockError>,
    pub fifo: Outcome<SchedError>,
}

impl RealtimeReport {
    /// True when any step was degraded: timing figures of this run are not representative.
    pub fn is_degraded(&self) -> bool {
        self.affinity.is_degraded() || self.memory.is_degraded() || self.fifo.is_degraded()
    }
}

#[derive(Debug, Error)]
pub enum RealtimeError {
    #[error("cannot pin the real-time thread: {0}")]
    Affinity(#[from] AffinityError),
    #[error("cannot lock memory: {0}")]
    MemLock(#[from] MemLockError),
    #[error("cannot make the thread real-time: {0}")]
    Sched(#[from] SchedError),
}

/// Applies one step's result under `requirement`: a not-permitted error becomes
/// [`Outcome::Degraded`] (logged as a warning) when best effort is enough; anything else fails.
pub fn tolerate<E: std::fmt::Display>(
    step: &'static str,
    result: Result<(), E>,
    not_permitted: impl FnOnce(&E) -> bool,
    requirement: Requirement,
) -> Result<Outcome<E>, E> {
    match result {
        Ok(()) => Ok(Outcome::Applied),
        Err(e) if requirement == Requirement::BestEffort && not_permitted(&e) => {
            tracing::warn!(step, error = %e, "real-time step not permitted; continuing without it");
            Ok(Outcome::Degraded(e))
        }
        Err(e) => Err(e),
    }
}

impl RealtimeConfig {
    /// Applies the configuration to the calling thread (memory locking is process-wide): pin,
    /// lock and prefault, then SCHED_FIFO last so the setup itself does not run at real-time
    /// priority.
    pub fn apply(&self) -> Result<RealtimeReport, RealtimeError> {
        let req = self.requirement;
        let affinity = match self.core {
            None => Outcome::Skipped,
            Some(core) => tolerate(
                "pin",
                affinity::pin_current_thread(core),
                AffinityError::is_not_permitted,
                req,
            )?,
        };
        let memory = if self.lock_memory {
            tolerate(
                "mlockall",
                memory::lock_all(),
                MemLockError::is_not_permitted,
                req,
            )?
        } else {
            Outcome::Skipped
        };
        if self.prefault_stack_bytes > 0 {
            memory::prefault_stack(self.prefault_stack_bytes);
        }
        let fifo = match self.fifo_priority {
            None => Outcome::Skipped,
            Some(p) => tolerate(
                "SCHED_FIFO",
                sched::set_fifo(p, self.reset_on_fork),
                SchedError::is_not_permitted,
                req,
            )?,
        };
        Ok(RealtimeReport {
            affinity,
            memory,
            fifo,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn not_permitted() -> SchedError {
        SchedError::NotPermitted {
            priority: 80,
            rtprio_limit: 0,
        }
    }

    #[test]
    fn best_effort_tolerates_only_missing_permission() {
        let r = tolerate(
            "t",
            Err(not_permitted()),
            SchedError::is_not_permitted,
            Requirement::BestEffort,
        );
        assert!(matches!(
            r,
            Ok(Outcome::Degraded(SchedError::NotPermitted {
                priority: 80,
                ..
            }))
        ));

        let config_error = SchedError::InvalidPriority {
            priority: 0,
            min: 1,
            max: 99,
        };
        let r = tolerate(
            "t",
            Err(config_error),
            SchedError::is_not_permitted,
            Requirement::BestEffort,
        );
        assert!(matches!(r, Err(SchedError::InvalidPriority { .. })));
    }

    #[test]
    fn required_refuses_missing_permission() {
        let r = tolerate(
            "t",
            Err(not_permitted()),
            SchedError::is_not_permitted,
            Requirement::Required,
        );
        assert!(matches!(r, Err(SchedError::NotPermitted { .. })));
        let ok = tolerate::<SchedError>(
            "t",
            Ok(()),
            SchedError::is_not_permitted,
            Requirement::Required,
        );
        assert!(matches!(ok, Ok(Outcome::Applied)));
    }

    #[test]
    fn memlock_limit_counts_as_not_permitted() {
        let e = MemLockError::LimitExceeded {
            memlock_limit: 8 << 20,
        };
        let r = tolerate(
            "m",
            Err(e),
            MemLockError::is_not_permitted,
            Requirement::BestEffort,
        );
        assert!(matches!(r, Ok(Outcome::Degraded(_))));
    }

    #[test]
    fn nothing_asked_nothing_done() {
        let report = RealtimeConfig::NONE.apply().unwrap();
        assert!(matches!(report.affinity, Outcome::Skipped));
        assert!(matches!(report.memory, Outcome::Skipped));
        assert!(matches!(report.fifo, Outcome::Skipped));
        assert!(!report.is_degraded());
    }

    #[test]
    fn configuration_errors_fail_even_best_effort() {
        let cfg = RealtimeConfig {
            core: Some(100_000),
            ..RealtimeConfig::NONE
        };
        assert!(matches!(
            cfg.apply(),
            Err(RealtimeError::Affinity(AffinityError::NoSuchCore { .. }))
        ));
        let cfg = RealtimeConfig {
            fifo_priority: Some(0),
            ..RealtimeConfig::NONE
        };
        assert!(matches!(
            cfg.apply(),
            Err(RealtimeError::Sched(SchedError::InvalidPriority { .. }))
        ));
    }

    #[test]
    fn full_setup_on_a_thread_of_its_own() {
        std::thread::spawn(|| {
            let cfg = RealtimeConfig {
                core: Some(*crate::affinity::available_cores().unwrap().last().unwrap()),
                fifo_priority: Some(1),
                reset_on_fork: true,
                lock_memory: false,
                prefault_stack_bytes: 64 * 1024,
                requirement: Requirement::BestEffort,
            };
            let report = cfg.apply().unwrap();
            assert!(matches!(report.affinity, Outcome::Applied));
            assert!(matches!(
                report.fifo,
                Outcome::Applied | Outcome::Degraded(_)
            ));
        })
        .join()
        .unwrap();
    }
}
