//! `deltactl reset`: after a fault, asks the I/O process to release the drives. It does so only
//! while a controller commands fresh torque (released without one, the arms would fall).

use anyhow::{Result, anyhow, bail};
use clap::Args;
use delta_protocol::registry::{IO_RESET, IO_STATUS};
use delta_protocol::services;
use delta_protocol::{IoStatus, WatchdogState};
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
    let node = cell.node("reset")?;
    let status_sub = services::io_status(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .map_err(|e| anyhow!("{} subscriber: {e:?}", IO_STATUS.leaf))?;
    let newest = || -> Result<Option<IoStatus>> {
        let mut last = None;
        while let Some(s) = status_sub
            .receive()
            .map_err(|e| anyhow!("{}: {e:?}", IO_STATUS.leaf))?
        {
            last = Some(*s.payload());
        }
        Ok(last)
    };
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
    // The torque watchdog (delta-sim-io) or any other latched fault (delta-ethercat-io's bus
    // and drive faults leave the watchdog armed).
    let latched = |s: &IoStatus| s.watchdog() == Ok(WatchdogState::Tripped) || s.fault.is_fault();
    if !latched(&before) {
        println!("cell '{}': no latched fault, nothing to reset", cell.name);
        return Ok(ExitCode::SUCCESS);
    }
    let notifier = services::io_reset(&node, &cell.name)?
        .notifier_builder()
        .default_event_id(services::RESET_REQUEST)
        .create()
        .map_err(|e| anyhow!("{} notifier: {e:?}", IO_RESET.leaf))?;
    notifier
        .notify()
        .map_err(|e| anyhow!("{} notify: {e:?}", IO_RESET.leaf))?;
    let start = Instant::now();
    loop {
        if let Some(s) = newest()?
            && !latched(&s)
        {
            println!(
                "cell '{}': fault cleared at cycle {}, drives released",
                cell.name, s.header.cycle
            );
            return Ok(ExitCode::SUCCESS);
        }
        if start.elapsed() > RESET_TIMEOUT {
            bail!(
                "the I/O process of cell '{}' kept its fault: it releases the drives only while a \
                 controller commands fresh torque (is delta-controller running? see `deltactl status`)",
                cell.name
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
