//! The EtherCAT segment as the I/O processes' realtime clock sees it ([`delta_io::Drives`]), and
//! where each conveyor's belt count comes from on it ([`BeltRoute`]).

use crate::bus::Feedback;
use crate::engine::{Engine, Measured};
use delta_config::{ConveyorSection, ETHERCAT_DRIVES, EthercatSection};
use delta_io::{DrivePolicy, Drives, Measurement, TorqueIn};
use delta_protocol::CONVEYORS_MAX;
use delta_rt_support::{Histogram, monotonic_ns};
use futures_lite::future::block_on;
use std::convert::Infallible;

/// For each conveyor of the cell (`[[conveyors]]` order), the joint whose drive reads its belt
/// encoder (`[[ethercat.drives]].belt_encoder`). A state carries the counts of the leading
/// conveyors that have one (`JointState::belts` counts a prefix): a conveyor without an encoder
/// on the bus, and every one after it, is not measured, and a setpoint riding it stops the
/// controller with `BeltNotMeasured`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BeltRoute {
    joints: [Option<usize>; CONVEYORS_MAX],
    conveyors: usize,
}

impl BeltRoute {
    /// The route of `conveyors` on the drives of `cfg`.
    pub fn new(cfg: &EthercatSection, conveyors: &[ConveyorSection]) -> Self {
        Self {
            joints: cfg
                .belt_encoder_joints(conveyors)
                .map(|j| j.map(usize::from).filter(|&j| j < ETHERCAT_DRIVES)),
            conveyors: conveyors.len().min(CONVEYORS_MAX),
        }
    }

    /// How many conveyors each state carries: the leading ones with an encoder on the bus.
    pub fn carried(&self) -> usize {
        self.joints[..self.conveyors]
            .iter()
            .take_while(|j| j.is_some())
            .count()
    }

    /// The joint whose drive reads conveyor `c`, if one does.
    pub fn joint_of(&self, c: usize) -> Option<usize> {
        self.joints.get(c).copied().flatten()
    }

    /// The belt counts of the cycle of `fb`, and how many of them the state carries: up to the
    /// first conveyor whose drive brought no count. Allocates nothing (the I/O cycle).
    pub fn counts(&self, fb: &Feedback) -> ([u32; CONVEYORS_MAX], u32) {
        let mut counts = [0; CONVEYORS_MAX];
        let mut carried = 0u32;
        for (count, joint) in counts.iter_mut().zip(&self.joints[..self.conveyors]) {
            match joint.and_then(|j| fb.belt_counts[j]) {
                Some(n) => *count = n,
                None => break,
            }
            carried += 1;
        }
        (counts, carried)
    }
}

/// The engine driven from the clock thread, with the time of each bus exchange (outputs sent to
/// inputs back). A bus fault is latched by the engine, never an error of the loop.
pub struct BusDrives<'md> {
    pub engine: Engine<'md>,
    pub exchange: Histogram,
    belts: BeltRoute,
}

impl<'md> BusDrives<'md> {
    /// `belts`: where the cell's conveyor counts come from on the segment.
    pub fn new(engine: Engine<'md>, belts: BeltRoute) -> Self {
        Self {
            engine,
            exchange: Histogram::new(),
            belts,
        }
    }
}

impl Drives for BusDrives<'_> {
    type Error = Infallible;

    fn policy(&self) -> &DrivePolicy {
        self.engine.policy()
    }

    fn cycle(
        &mut self,
        k: u64,
        newest: Option<TorqueIn>,
        reset: bool,
    ) -> Result<Option<Measurement>, Infallible> {
        let before = monotonic_ns();
        let measured = block_on(self.engine.cycle(k, newest, reset));
        self.exchange.record(monotonic_ns().saturating_sub(before));
        Ok(match measured {
            // The belt counts came in the same frame as the joints: latched by the drives at
            // the same instant (SYNC0 with distributed clocks).
            Measured::State(fb) => {
                let (belt_counts, belts) = self.belts.counts(&fb);
                Some(Measurement {
                    q: fb.q,
                    qdot: fb.qdot,
                    tau: fb.tau,
                    belt_counts,
                    belts,
                })
            }
            Measured::Nothing => None,
        })
    }

    /// With distributed clocks: the phase lock's correction, so the I/O timer keeps its phase to
    /// SYNC0.
    fn take_clock_correction_ns(&mut self) -> i64 {
        self.engine.take_clock_correction_ns()
    }

    /// A drive's emergency read here latches a fault seen from the next cycle on.
    fn after_cycle(&mut self, k: u64) -> Result<(), Infallible> {
        block_on(self.engine.poll_mailbox(k));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::CellConfig;

    fn feedback(belt_counts: [Option<u32>; ETHERCAT_DRIVES]) -> Feedback {
        Feedback {
            q: [0.0; 3],
            qdot: [0.0; 3],
            tau: [0.0; 3],
            states: [None; 3],
            error_codes: [0; 3],
            enabled: 0,
            dc_time_ns: None,
            belt_counts,
        }
    }

    fn conveyor(name: &str) -> ConveyorSection {
        ConveyorSection {
            name: name.into(),
            ..ConveyorSection::shipped()
        }
    }

    #[test]
    fn each_conveyor_takes_the_count_of_the_drive_that_reads_it() {
        let cfg = CellConfig::spec();
        let ecat = cfg.ethercat.as_ref().unwrap();
        let route = BeltRoute::new(ecat, &cfg.conveyors);
        assert_eq!((route.carried(), route.joint_of(0)), (1, Some(0)));
        let (counts, belts) = route.counts(&feedback([Some(u32::MAX), Some(7), None]));
        assert_eq!((counts, belts), ([u32::MAX, 0, 0, 0], 1));
        // Two belts, read by joints 2 and 0, in [[conveyors]] order.
        let mut ecat = ecat.clone();
        ecat.drives[0].belt_encoder = Some("outfeed".into());
        ecat.drives[2].belt_encoder = Some("infeed".into());
        let belts = [conveyor("infeed"), conveyor("outfeed")];
        let route = BeltRoute::new(&ecat, &belts);
        assert_eq!(route.carried(), 2);
        let (counts, n) = route.counts(&feedback([Some(11), None, Some(22)]));
        assert_eq!((counts, n), ([22, 11, 0, 0], 2));
        // A drive that brought no count ends what the state carries there.
        let (counts, n) = route.counts(&feedback([Some(11), None, None]));
        assert_eq!((counts, n), ([0; 4], 0));
    }

    #[test]
    fn a_conveyor_without_an_encoder_on_the_bus_ends_the_carried_ones() {
        let cfg = CellConfig::spec();
        let mut ecat = cfg.ethercat.clone().unwrap();
        ecat.drives[0].belt_encoder = Some("outfeed".into());
        let belts = [conveyor("infeed"), conveyor("outfeed")];
        let route = BeltRoute::new(&ecat, &belts);
        assert_eq!(
            (route.carried(), route.joint_of(0), route.joint_of(1)),
            (0, None, Some(0))
        );
        assert_eq!(route.counts(&feedback([Some(5), None, None])).1, 0);
        // No conveyors, nothing carried, whatever the drives bring.
        let route = BeltRoute::new(&ecat, &[]);
        assert_eq!(
            route.counts(&feedback([Some(5), Some(6), Some(7)])),
            ([0; 4], 0)
        );
    }
}
