//! SCHED_FIFO for the calling thread, with SCHED_RESET_ON_FORK.
//!
//! Linux applies `sched_setscheduler(0, ..)` to the calling thread only. SCHED_RESET_ON_FORK
//! makes a child created by `fork`/`posix_spawn` (and threads spawned later) start as
//! SCHED_OTHER: a SCHED_FIFO parent otherwise hands its policy to a spawned planner, which then
//! starves the machine.

use std::io;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum SchedError {
    #[error(
        "SCHED_FIFO priority {priority} is not permitted (RLIMIT_RTPRIO is {rtprio_limit}); run as root, grant CAP_SYS_NICE, or set LimitRTPRIO={priority} in the systemd unit"
    )]
    NotPermitted { priority: i32, rtprio_limit: u64 },
    #[error("SCHED_FIFO priority {priority} is outside {min}..={max}; fix the cell config")]
    InvalidPriority { priority: i32, min: i32, max: i32 },
    #[error("{call} failed: {source}")]
    Os {
        call: &'static str,
        source: io::Error,
    },
}

impl SchedError {
    /// True when the system forbids it (a caller may warn and run without real-time priority),
    /// false for a configuration error or an unexpected failure.
    pub fn is_not_permitted(&self) -> bool {
        matches!(self, SchedError::NotPermitted { .. })
    }
}

/// A thread's scheduling policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    Other,
    Fifo,
    RoundRobin,
    Batch,
    Idle,
    Deadline,
    Unknown(i32),
}

impl Policy {
    fn from_raw(raw: i32) -> Self {
        match raw {
            libc::SCHED_OTHER => Policy::Other,
            libc::SCHED_FIFO => Policy::Fifo,
            libc::SCHED_RR => Policy::RoundRobin,
            libc::SCHED_BATCH => Policy::Batch,
            libc::SCHED_IDLE => Policy::Idle,
            6 => Policy::Deadline, // SCHED_DEADLINE
            other => Policy::Unknown(other),
        }
    }
}

/// The calling thread's scheduling, as the kernel reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scheduling {
    pub policy: Policy,
    pub priority: i32,
    pub reset_on_fork: bool,
}

/// The valid SCHED_FIFO priorities (1..=99 on Linux).
pub fn fifo_priority_range() -> (i32, i32) {
    // SAFETY: plain queries with a valid policy constant; no memory is passed.
    let (min, max) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    (min, max)
}

/// The soft RLIMIT_RTPRIO of this process (`u64::MAX` for unlimited).
pub fn rtprio_limit() -> u64 {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid, writable rlimit; RLIMIT_RTPRIO is a valid resource.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_RTPRIO, &mut lim) };
    if rc != 0 {
        return 0;
    }
    if lim.rlim_cur == libc::RLIM_INFINITY {
        u64::MAX
    } else {
        lim.rlim_cur
    }
}

/// Puts the calling thread under SCHED_FIFO at `priority`, with SCHED_RESET_ON_FORK when
/// `reset_on_fork`. Fails with [`SchedError::NotPermitted`] when the process lacks the right.
pub fn set_fifo(priority: i32, reset_on_fork: bool) -> Result<(), SchedError> {
    let (min, max) = fifo_priority_range();
    if priority < min || priority > max {
        return Err(SchedError::InvalidPriority { priority, min, max });
    }
    let policy = libc::SCHED_FIFO
        | if reset_on_fork {
            libc::SCHED_RESET_ON_FORK
        } else {
            0
        };
    set_scheduler(policy, priority)?;
    tracing::info!(priority, reset_on_fork, "thread runs SCHED_FIFO");
    Ok(())
}

/// Adds SCHED_RESET_ON_FORK to the calling thread's current policy, for a thread that stays
/// SCHED_OTHER but must not hand a raised priority or nice value to children.
pub fn set_reset_on_fork() -> Result<(), SchedError> {
    let current = current_scheduling()?;
    // SAFETY: a plain query, no memory passed.
    let raw = unsafe { libc::sched_getscheduler(0) };
    if raw < 0 {
        return Err(os_error("sched_getscheduler"));
    }
    set_scheduler(
        (raw & !libc::SCHED_RESET_ON_FORK) | libc::SCHED_RESET_ON_FORK,
        current.priority,
    )
}

fn set_scheduler(policy: i32, priority: i32) -> Result<(), SchedError> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param that outlives the call.
    let rc = unsafe { libc::sched_setscheduler(0, policy, &param) };
    if rc == 0 {
        return Ok(());
    }
    let err = io::Error::last_os_error();
    match err.raw_os_error() {
        Some(libc::EPERM) => Err(SchedError::NotPermitted {
            priority,
            rtprio_limit: rtprio_limit(),
        }),
        _ => Err(SchedError::Os {
            call: "sched_setscheduler",
            source: err,
        }),
    }
}

/// The calling thread's policy, priority and reset-on-fork flag.
pub fn current_scheduling() -> Result<Scheduling, SchedError> {
    // SAFETY: a plain query, no memory passed.
    let raw = unsafe { libc::sched_getscheduler(0) };
    if raw < 0 {
        return Err(os_error("sched_getscheduler"));
    }
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid, writable sched_param; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_getparam(0, &mut param) };
    if rc != 0 {
        return Err(os_error("sched_getparam"));
    }
    Ok(Scheduling {
        policy: Policy::from_raw(raw & !libc::SCHED_RESET_ON_FORK),
        priority: param.sched_priority,
        reset_on_fork: raw & libc::SCHED_RESET_ON_FORK != 0,
    })
}

fn os_error(call: &'static str) -> SchedError {
    SchedError::Os {
        call,
        source: io::Error::last_os_error(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_priorities_outside_the_range() {
        let (min, max) = fifo_priority_range();
        assert!(min >= 1 && max > min);
        for p in [0, -5, max + 1] {
            match set_fifo(p, true) {
                Err(e @ SchedError::InvalidPriority { .. }) => assert!(!e.is_not_permitted()),
                other => panic!("priority {p}: {other:?}"),
            }
        }
    }

    /// Runs on a thread of its own that ends right after, so the test harness never runs
    /// SCHED_FIFO. Where the process may not (no root, RLIMIT_RTPRIO 0), the error must say
    /// "not permitted" so callers can fall back.
    #[test]
    fn fifo_applies_or_says_not_permitted() {
        std::thread::spawn(|| {
            let before = current_scheduling().unwrap();
            assert_eq!(before.policy, Policy::Other);
            match set_fifo(1, true) {
                Ok(()) => {
                    let now = current_scheduling().unwrap();
                    assert_eq!(
                        now,
                        Scheduling {
                            policy: Policy::Fifo,
                            priority: 1,
                            reset_on_fork: true
                        }
                    );
                    // A thread spawned from here starts as SCHED_OTHER.
                    let child = std::thread::spawn(|| current_scheduling().unwrap())
                        .join()
                        .unwrap();
                    assert_eq!(child.policy, Policy::Other);
                    assert_eq!(child.priority, 0);
                }
                Err(e) => assert!(e.is_not_permitted(), "{e}"),
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn reset_on_fork_keeps_the_policy() {
        std::thread::spawn(|| {
            set_reset_on_fork().unwrap();
            let s = current_scheduling().unwrap();
            assert_eq!(s.policy, Policy::Other);
            assert!(s.reset_on_fork);
        })
        .join()
        .unwrap();
    }
}
