//! The lockstep clock: state k is published, then the process waits for torque k and applies
//! it, so a run reproduces the offline simulation bit for bit. A simulation's clock only: a bus
//! cycles on wall time.

use crate::drives::SimDrives;
use crate::pace::LoggerPacer;
use delta_io::{ClockRecorder, ClockRun, IoPorts};
use delta_protocol::registry::{CTRL_TORQUE, CTRL_TORQUE_READY};
use delta_protocol::services::{CTRL_DEAD, CTRL_STOPPED, TORQUE_READY};
use delta_protocol::{Epoch, Header, TorqueCommand};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::{AtService, wait_event};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use std::time::{Duration, Instant};

/// How a lockstep run ended.
pub struct LockstepRun {
    pub clock: ClockRun,
    /// Why the clock stopped before its last cycle (no torque in time), if it did.
    pub stopped: Option<String>,
}

/// Runs `total_cycles` (0: until SIGINT/SIGTERM) in lockstep with the controller, waiting at most
/// `timeout` for each torque; `pacer` keeps the run within reach of pacing loggers.
pub fn run(
    ports: &mut IoPorts,
    torque_ready: &Listener<ipc::Service>,
    drives: &mut SimDrives,
    epoch: Epoch,
    timeout: Duration,
    mut pacer: Option<&mut LoggerPacer>,
    total_cycles: u64,
) -> anyhow::Result<LockstepRun> {
    let mut clock = ClockRecorder::new();
    let mut stopped = None;
    while clock.go_on(total_cycles) {
        let k = clock.cycle();
        if let Some(p) = pacer.as_deref_mut() {
            p.before_cycle(k)?;
        }
        let m = drives.measure();
        ports.publish_state(&m.state(Header::new(k, monotonic_ns(), epoch)))?;
        let torque = wait_for_torque(
            ports,
            torque_ready,
            k,
            epoch,
            timeout,
            clock.rejected_torques(),
        )?;
        let Some(tau) = torque else {
            stopped = Some(format!(
                "lockstep: no torque for cycle {k} within {timeout:?}"
            ));
            break;
        };
        drives.apply_lockstep(k, tau)?;
        clock.publish_status(ports, epoch, delta_io::Drives::policy(drives).status(), 0)?;
        ports.prepare_next_cycle()?;
        clock.cycle_done();
    }
    Ok(LockstepRun {
        clock: clock.finish(0),
        stopped,
    })
}

/// Longest wait for a torque between two looks for new subscribers.
const CONNECT_SLICE: Duration = Duration::from_millis(20);

/// Waits until torque `k` (computed from this process's state) arrives; `None` when the
/// controller stopped, shutdown was requested or `timeout` passed.
fn wait_for_torque(
    ports: &IoPorts,
    torque_ready: &Listener<ipc::Service>,
    k: u64,
    epoch: Epoch,
    timeout: Duration,
    rejected: &mut u64,
) -> anyhow::Result<Option<[f64; 3]>> {
    let deadline = Instant::now() + timeout;
    let torque_sub = ports.torque_subscriber();
    loop {
        while let Some(s) = torque_sub.receive().at(CTRL_TORQUE.leaf)? {
            let t: TorqueCommand = *s.payload();
            if t.validate().is_err() || t.state_epoch != epoch.raw() {
                *rejected += 1;
                continue;
            }
            if t.header.cycle == k {
                return Ok(Some(t.tau));
            }
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() || shutdown::requested() {
            return Ok(None);
        }
        // In slices: a subscriber that joins while the clock waits gets the state waited on.
        ports.connect_new_subscribers();
        match wait_event(torque_ready, left.min(CONNECT_SLICE)).at(CTRL_TORQUE_READY.leaf)? {
            Some(id) if id == CTRL_STOPPED || id == CTRL_DEAD => return Ok(None),
            Some(id) if id == TORQUE_READY => {}
            _ => {}
        }
    }
}
