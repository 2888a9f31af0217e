//! Pinning the calling thread to one core.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum AffinityError {
    #[error(
        "core {core} is not available to this thread (its affinity mask allows {available:?}); pick one of those in the cell config"
    )]
    NoSuchCore { core: usize, available: Vec<usize> },
    #[error(
        "the kernel refused to pin this thread to core {core} (cpuset or container restriction?)"
    )]
    Refused { core: usize },
    #[error("cannot read this thread's affinity mask")]
    Unknown,
}

impl AffinityError {
    /// True when the environment forbids pinning (as opposed to a wrong core number).
    pub fn is_not_permitted(&self) -> bool {
        matches!(self, AffinityError::Refused { .. })
    }
}

/// Cores the calling thread may run on (its current affinity mask). After
/// [`pin_current_thread`] that is the one core.
pub fn available_cores() -> Result<Vec<usize>, AffinityError> {
    core_affinity::get_core_ids()
        .map(|ids| ids.into_iter().map(|c| c.id).collect())
        .ok_or(AffinityError::Unknown)
}

/// Pins the calling thread (not the process) to `core`. `core` must be in the thread's current
/// affinity mask, so pin before narrowing the mask any other way.
pub fn pin_current_thread(core: usize) -> Result<(), AffinityError> {
    let available = available_cores()?;
    if !available.contains(&core) {
        return Err(AffinityError::NoSuchCore { core, available });
    }
    if core_affinity::set_for_current(core_affinity::CoreId { id: core }) {
        tracing::debug!(core, "thread pinned");
        Ok(())
    } else {
        Err(AffinityError::Refused { core })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pins_a_thread_to_an_available_core() {
        let cores = available_cores().unwrap();
        assert!(!cores.is_empty());
        let last = *cores.last().unwrap();
        std::thread::spawn(move || {
            pin_current_thread(last).unwrap();
            assert_eq!(available_cores().unwrap(), vec![last]);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn refuses_a_core_that_does_not_exist() {
        match pin_current_thread(100_000) {
            Err(e @ AffinityError::NoSuchCore { core: 100_000, .. }) => {
                assert!(!e.is_not_permitted());
            }
            other => panic!("{other:?}"),
        }
    }
}
