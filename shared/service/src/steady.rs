//! The steady state of a cycle thread: the cycles after the warm-up, in which its allocations are
//! counted (the summaries' `steady_state_allocations` over `counted_cycles`) and its latency
//! histograms recorded.

/// Cycles after the first before the steady state begins: the first sends and receives connect
/// to their peers, which allocates inside iceoryx2.
pub const WARM_UP_CYCLES: u64 = 1000;

/// Counts the heap allocations of the calling (cycle) thread from the end of the warm-up on.
#[derive(Debug, Default)]
pub struct AllocationWindow {
    /// Allocations so far and cycles done when the window opened.
    opened_at: Option<(u64, u64)>,
}

impl AllocationWindow {
    pub const fn new() -> Self {
        Self { opened_at: None }
    }

    /// Call once per cycle with the cycles done so far: opens the window (and returns true) when
    /// they reach [`WARM_UP_CYCLES`].
    pub fn after_cycle(&mut self, cycles_done: u64) -> bool {
        if cycles_done != WARM_UP_CYCLES || self.opened_at.is_some() {
            return false;
        }
        self.opened_at = Some((delta_alloc_counter::allocations(), cycles_done));
        delta_alloc_counter::set_counting(true);
        true
    }

    /// Whether the warm-up is over.
    pub fn is_open(&self) -> bool {
        self.opened_at.is_some()
    }

    /// Stops counting: the allocations in the window and the cycles it covered (both 0 when the
    /// thread never got past the warm-up).
    pub fn close(&mut self, cycles_done: u64) -> (u64, u64) {
        delta_alloc_counter::set_counting(false);
        match self.opened_at {
            Some((before, at)) => (
                delta_alloc_counter::allocations() - before,
                cycles_done - at,
            ),
            None => (0, 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_opens_at_the_end_of_the_warm_up_and_covers_the_cycles_after_it() {
        let mut w = AllocationWindow::new();
        for k in 1..WARM_UP_CYCLES {
            assert!(!w.after_cycle(k));
        }
        assert!(!w.is_open());
        assert!(w.after_cycle(WARM_UP_CYCLES));
        assert!(w.is_open());
        assert!(!w.after_cycle(WARM_UP_CYCLES), "opens once");
        let (_, counted) = w.close(WARM_UP_CYCLES + 250);
        assert_eq!(counted, 250);
    }

    #[test]
    fn a_thread_that_never_warmed_up_counted_nothing() {
        let mut w = AllocationWindow::new();
        w.after_cycle(10);
        assert_eq!(w.close(10), (0, 0));
    }
}
