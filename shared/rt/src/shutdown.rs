//! SIGINT/SIGTERM as a flag the cycle loops poll: an orderly stop (final summary, notifier
//! dropped so peers learn it) instead of dying mid-cycle. Polling a relaxed atomic costs nothing
//! on the real-time path.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(signal: libc::c_int) {
    // Only async-signal-safe work here: two atomic stores.
    SIGNAL.store(signal, Ordering::Relaxed);
    REQUESTED.store(true, Ordering::Relaxed);
}

/// Installs the handler for SIGINT and SIGTERM (idempotent).
pub fn install() -> std::io::Result<()> {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: `sigaction` is given a fully initialised struct whose handler is an
        // `extern "C" fn(c_int)` doing only atomic stores, which is async-signal-safe; no
        // SA_SIGINFO, so the one-argument form is the right one.
        let rc = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = libc::SA_RESTART;
            libc::sigaction(signal, &action, std::ptr::null_mut())
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Whether SIGINT or SIGTERM arrived (or [`request`] was called).
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// The signal that asked for the stop, if any.
pub fn signal() -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

/// What asked for the stop, as a summary's `stopped_by` says it: `SIGINT`, `SIGTERM`,
/// `signal N`, or `request` (from inside the process).
pub fn cause() -> String {
    match signal() {
        Some(libc::SIGINT) => "SIGINT".to_string(),
        Some(libc::SIGTERM) => "SIGTERM".to_string(),
        Some(s) => format!("signal {s}"),
        None => "request".to_string(),
    }
}

/// Asks for a stop from inside the process.
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_raised_signal_sets_the_flag() {
        super::install().unwrap();
        assert!(!super::requested());
        // SAFETY: raising SIGTERM in this process runs the handler installed above, which only
        // stores to atomics; the default action (termination) is replaced.
        unsafe { libc::raise(libc::SIGTERM) };
        assert!(super::requested());
        assert_eq!(super::signal(), Some(libc::SIGTERM));
    }
}
