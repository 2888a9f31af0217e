//! The timer and the cycle statistics allocate nothing per cycle.

use std::time::Duration;

use delta_alloc_counter::{CountingAllocator, count_allocations};
use delta_rt_support::{CycleStats, PeriodicTimer, monotonic_ns};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn timer_and_stats_do_not_allocate() {
    let mut timer = PeriodicTimer::new(Duration::from_micros(200), None).unwrap();
    let mut stats = Box::new(CycleStats::new());
    let (_, allocations) = count_allocations(|| {
        for _ in 0..200 {
            let wake = timer.wait();
            let compute_start = monotonic_ns();
            let done = monotonic_ns();
            let deadline = wake.deadline_ns + timer.period_ns();
            stats.record(
                wake.latency_ns,
                done - compute_start,
                deadline as i64 - done as i64,
            );
        }
        stats.summary()
    });
    assert_eq!(allocations, 0);
    assert_eq!(stats.wake_latency.count(), 200);
}
