//! The simulated drives: the plant of CONTROL.md §3.2 under the shared drive policy, and the
//! cell's simulated conveyors, whose encoders are read in the same cycle as the joints.

use delta_conveyor::BeltMotion;
use delta_io::{DriveCommand, DrivePolicy, Drives, Measurement, TorqueIn};
use delta_protocol::CONVEYORS_MAX;
use delta_robot::Vector3;
use delta_robot::plant::{Plant, PlantError};

/// The plant behind the drive policy. The plant's time is the cycle count: the step of cycle k
/// runs after state k is out, with the command of cycle k, so a stall of the host stalls the
/// simulated drives too and never runs the robot open-loop on a stale torque. The belts run on
/// the same count: a stalled host stalls them too, and the robot never sees a belt that ran on
/// while its own time stood still.
pub struct SimDrives {
    plant: Plant,
    policy: DrivePolicy,
    command: DriveCommand,
    /// `[[conveyors]]` order; at most [`CONVEYORS_MAX`] (the configuration refuses more).
    belts: Vec<BeltMotion>,
}

impl SimDrives {
    /// `belts` beyond [`CONVEYORS_MAX`] are not simulated (the configuration refuses them).
    pub fn new(plant: Plant, policy: DrivePolicy, mut belts: Vec<BeltMotion>) -> Self {
        belts.truncate(CONVEYORS_MAX);
        Self {
            plant,
            policy,
            command: DriveCommand::Ready,
            belts,
        }
    }

    /// State k, before cycle k's command is applied (the torque: the one applied in cycle k−1),
    /// with the belts' counts at t_k.
    pub fn measure(&self) -> Measurement {
        let m = self.plant.measure();
        let mut belt_counts = [0; CONVEYORS_MAX];
        for (count, belt) in belt_counts.iter_mut().zip(&self.belts) {
            *count = belt.count().0;
        }
        Measurement {
            q: m.q.into(),
            qdot: m.qdot.into(),
            tau: (*self.plant.last_applied()).into(),
            belt_counts,
            // At most CONVEYORS_MAX = 4 (truncated in `new`): fits a u32.
            belts: self.belts.len() as u32,
        }
    }

    /// Lockstep: torque k, computed from state k, is applied in cycle k (no watchdog there).
    pub fn apply_lockstep(&mut self, k: u64, tau: [f64; 3]) -> Result<(), PlantError> {
        self.policy.applied_in_lockstep(k);
        self.command = DriveCommand::Torque(tau);
        self.step()
    }

    /// The simulated drives over [t_k, t_{k+1}): in operation with the torque, or braked (quick
    /// stop) at zero.
    fn step(&mut self) -> Result<(), PlantError> {
        for belt in &mut self.belts {
            belt.step();
        }
        match self.command {
            DriveCommand::Torque(tau) => {
                self.plant.set_brakes(false);
                self.plant.step(&tau.into())
            }
            DriveCommand::Ready | DriveCommand::SafeState => {
                self.plant.set_brakes(true);
                self.plant.step(&Vector3::zeros())
            }
        }
    }
}

impl Drives for SimDrives {
    type Error = PlantError;

    fn policy(&self) -> &DrivePolicy {
        &self.policy
    }

    fn cycle(
        &mut self,
        k: u64,
        newest: Option<TorqueIn>,
        reset: bool,
    ) -> Result<Option<Measurement>, PlantError> {
        self.command = self.policy.cycle(k, newest, reset, true).command;
        Ok(Some(self.measure()))
    }

    fn after_cycle(&mut self, _k: u64) -> Result<(), PlantError> {
        self.step()
    }
}
