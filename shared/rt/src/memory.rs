//! Locking the process's memory and prefaulting the stack, so that no page fault lands in a
//! real-time cycle.
//!
//! `mlockall` is process-wide. With `MCL_FUTURE`, every later mapping is locked too, and counts
//! against RLIMIT_MEMLOCK for an unprivileged process (8 MiB here): a later `mmap` (a new thread
//! stack, an iceoryx2 segment) beyond the limit then fails. Open every port before locking, or
//! run with CAP_IPC_LOCK / `LimitMEMLOCK=infinity`.

use std::io;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum MemLockError {
    #[error(
        "mlockall is not permitted (RLIMIT_MEMLOCK is {memlock_limit} bytes); run as root, grant CAP_IPC_LOCK, or set LimitMEMLOCK=infinity in the systemd unit"
    )]
    NotPermitted { memlock_limit: u64 },
    #[error(
        "mlockall: the process maps more than RLIMIT_MEMLOCK ({memlock_limit} bytes) allows; raise LimitMEMLOCK or grant CAP_IPC_LOCK"
    )]
    LimitExceeded { memlock_limit: u64 },
    #[error("{call} failed: {source}")]
    Os {
        call: &'static str,
        source: io::Error,
    },
}

impl MemLockError {
    /// True when the system forbids locking (a caller may warn and continue unlocked).
    pub fn is_not_permitted(&self) -> bool {
        matches!(
            self,
            MemLockError::NotPermitted { .. } | MemLockError::LimitExceeded { .. }
        )
    }
}

/// The soft RLIMIT_MEMLOCK in bytes (`u64::MAX` for unlimited).
pub fn memlock_limit() -> u64 {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid, writable rlimit; RLIMIT_MEMLOCK is a valid resource.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) };
    if rc != 0 {
        return 0;
    }
    if lim.rlim_cur == libc::RLIM_INFINITY {
        u64::MAX
    } else {
        lim.rlim_cur
    }
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`: every page mapped now and later stays resident.
pub fn lock_all() -> Result<(), MemLockError> {
    // SAFETY: mlockall takes only flags and touches no memory of ours.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        tracing::info!("memory locked (MCL_CURRENT | MCL_FUTURE)");
        return Ok(());
    }
    let err = io::Error::last_os_error();
    match err.raw_os_error() {
        Some(libc::EPERM) => Err(MemLockError::NotPermitted {
            memlock_limit: memlock_limit(),
        }),
        Some(libc::ENOMEM) => Err(MemLockError::LimitExceeded {
            memlock_limit: memlock_limit(),
        }),
        _ => Err(MemLockError::Os {
            call: "mlockall",
            source: err,
        }),
    }
}

/// `munlockall()`: undoes [`lock_all`].
pub fn unlock_all() -> Result<(), MemLockError> {
    // SAFETY: munlockall takes no arguments and touches no memory of ours.
    let rc = unsafe { libc::munlockall() };
    if rc == 0 {
        Ok(())
    } else {
        Err(MemLockError::Os {
            call: "munlockall",
            source: io::Error::last_os_error(),
        })
    }
}

/// Bytes of stack touched per frame by [`prefault_stack`].
const FRAME: usize = 16 * 1024;
const PAGE: usize = 4096;

/// Touches `bytes` of the calling thread's stack below the current frame, one write per page,
/// so those pages are mapped (and, after [`lock_all`], locked) before the loop needs them.
/// `bytes` must stay well below the thread's stack size (8 MiB for `main`, 2 MiB by default for
/// spawned threads), or this overflows the stack.
pub fn prefault_stack(bytes: usize) {
    touch_frames(bytes.div_ceil(FRAME));
}

#[inline(never)]
fn touch_frames(frames: usize) {
    if frames == 0 {
        return;
    }
    let mut buf = [0u8; FRAME];
    for b in buf.iter_mut().step_by(PAGE) {
        *b = 1;
    }
    touch_frames(frames - 1);
    // Keeps `buf` (and so this frame) alive across the recursion, and its writes real.
    std::hint::black_box(&mut buf);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefaults_within_a_small_stack() {
        // 256 KiB of prefault on a 1 MiB thread stack.
        std::thread::Builder::new()
            .stack_size(1024 * 1024)
            .spawn(|| prefault_stack(256 * 1024))
            .unwrap()
            .join()
            .unwrap();
        prefault_stack(0);
    }

    #[test]
    fn locks_or_says_not_permitted() {
        match lock_all() {
            Ok(()) => unlock_all().unwrap(),
            Err(e) => assert!(e.is_not_permitted(), "{e}"),
        }
    }
}
