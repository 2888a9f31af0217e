//! What the in-process EtherCAT tests share: the emulated segment with the plant behind it, and
//! the I/O status the engine starts from.

use delta_config::EthercatSection;
use delta_ecat_sim::Segment;
use delta_protocol::{BackendKind, ClockKind, Epoch, Header, IoStatus};
use delta_robot::plant::{Plant, PlantKnobs, PlantState};
use delta_robot::{DeltaKinematics, Geometry, MassParams, Vector3};
use std::sync::{Arc, Mutex};

pub const PERIOD_S: f64 = 0.0005;

/// The drives of `config` with the paper plant at rest 0.9 m below the base.
pub fn segment(config: &EthercatSection) -> Arc<Mutex<Segment>> {
    let q = DeltaKinematics::new(Geometry::RL5)
        .ik(&Vector3::new(0.0, 0.0, -0.9))
        .unwrap();
    let plant = Plant::new(
        Geometry::RL5,
        &MassParams::RL5,
        PlantKnobs::PAPER,
        100.0,
        PERIOD_S,
        PlantState {
            q,
            qdot: Vector3::zeros(),
        },
    )
    .unwrap();
    Arc::new(Mutex::new(
        Segment::new(&config.drives, &config.profiles, plant, PERIOD_S).unwrap(),
    ))
}

/// A fresh status of an EtherCAT I/O process on the realtime clock at 2 kHz.
pub fn status() -> IoStatus {
    IoStatus::new(
        Header::new(0, 0, Epoch::generate()),
        BackendKind::EtherCat,
        ClockKind::Realtime,
        500_000,
    )
}
