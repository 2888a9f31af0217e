//! CLOCK_MONOTONIC in nanoseconds, the one time base of a cell's processes.

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// CLOCK_MONOTONIC now (ns). The same clock in every process of the machine, so timestamps in
/// sample headers compare across processes.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux, so the
    // call cannot fail (and a zero timespec would be the harmless result if it did).
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0, "clock_gettime(CLOCK_MONOTONIC) failed");
    from_timespec(&ts)
}

pub(crate) fn from_timespec(ts: &libc::timespec) -> u64 {
    // CLOCK_MONOTONIC is never negative.
    (ts.tv_sec as u64) * NS_PER_S + ts.tv_nsec as u64
}

pub(crate) fn to_timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / NS_PER_S) as libc::time_t,
        tv_nsec: (ns % NS_PER_S) as libc::c_long,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_never_goes_back() {
        let mut last = monotonic_ns();
        for _ in 0..1000 {
            let now = monotonic_ns();
            assert!(now >= last);
            last = now;
        }
    }

    #[test]
    fn timespec_round_trip() {
        for ns in [0, 1, 999_999_999, 1_000_000_000, 123_456_789_012_345] {
            assert_eq!(from_timespec(&to_timespec(ns)), ns);
        }
    }
}
