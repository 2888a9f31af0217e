//! `deltactl reset`: after a fault, asks the I/O process to clear its latch. The drives stay in
//! the safe state (brakes in, out of operation) until the controller, frozen while the fault was
//! latched, sees it cleared and commands fresh torque from the pose where the robot stands.

use anyhow::{Result, bail};
use clap::Args;
use delta_protocol::IoStatus;
use delta_protocol::registry::IO_RESET;
use delta_protocol::services;
use delta_service::AtService;
use delta_service::Cell;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
pub struct ResetArgs {
    #[command(flatten)]
    target: crate::cell::CellTarget,
}

const RESET_TIMEOUT: Duration = Duration::from_secs(2);

pub fn run(config_path: &Path, args: &ResetArgs) -> Result<ExitCode> {
    let common = args.target.common(config_path);
    let cell = Cell::open(&common)?;
    let status = crate::cell::IoStatusReader::open(&cell, delta_service::Role::Reset)?;
    let newest = || status.newest();
    let start = Instant::now();
    let before = loop {
        if let Some(s) = newest()? {
            break s;
        }
        if start.elapsed() > RESET_TIMEOUT {
            bail!(
                "no I/O process of cell '{}' publishes a status: nothing to reset",
                cell.name
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let latched = |s: &IoStatus| s.latched_fault().is_some();
    if !latched(&before) {
        println!("cell '{}': no latched fault, nothing to reset", cell.name);
        return Ok(ExitCode::SUCCESS);
    }
    let notifier = IO_RESET
        .open(status.node(), &cell.name)?
        .notifier_builder()
        .default_event_id(services::RESET_REQUEST)
        .create()
        .at(IO_RESET.leaf)?;
    notifier.notify().at(IO_RESET.leaf)?;
    let start = Instant::now();
    loop {
        if let Some(s) = newest()?
            && !latched(&s)
        {
            println!(
                "cell '{}': fault cleared at cycle {}; the drives are enabled with the \
                 controller's first torque",
                cell.name, s.header.cycle
            );
            return Ok(ExitCode::SUCCESS);
        }
        if start.elapsed() > RESET_TIMEOUT {
            bail!(
                "the I/O process of cell '{}' kept its fault: an EtherCAT segment that does not \
                 answer is reset only once it is back (see the I/O log and `deltactl status`)",
                cell.name
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
