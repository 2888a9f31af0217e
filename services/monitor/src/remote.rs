//! `delta-monitor --zenoh ENDPOINT`: watches cells from another machine through their bridges
//! (`delta_fleet::watch`): which cells are alive, and per service the samples that came, their
//! cycles (first, newest, smallest and largest step), samples out of order or lost, and the
//! newest message in the logger's JSON.
//!
//! `--cell NAME` watches one cell, otherwise every cell it hears of. `--once` prints one view
//! once every watched cell's controller and I/O status has arrived (or `--wait` has passed);
//! `--json` prints JSON, one view per `--interval` without `--once`.

use anyhow::Result;
use delta_fleet::watch::{CellView, Watcher};
use delta_fleet::{CellSelector, Endpoint};
use delta_protocol::registry::{CTRL_STATUS, IO_STATUS};
use delta_rt_support::shutdown;
use serde::Serialize;
use std::time::{Duration, Instant};

/// How often the view is looked at.
const POLL: Duration = Duration::from_millis(20);

#[derive(Serialize)]
struct View {
    source: String,
    cells: Vec<CellView>,
}

pub struct Options {
    pub endpoint: Endpoint,
    pub cells: CellSelector,
    pub once: bool,
    pub json: bool,
    pub interval: Duration,
    pub wait: Duration,
}

fn settled(cells: &[CellView]) -> bool {
    let alive: Vec<&CellView> = cells.iter().filter(|c| c.alive).collect();
    !alive.is_empty()
        && alive
            .iter()
            .all(|c| c.latest(CTRL_STATUS.leaf).is_some() && c.latest(IO_STATUS.leaf).is_some())
}

fn print(opts: &Options, cells: Vec<CellView>) -> Result<()> {
    let view = View {
        source: format!("zenoh {}", opts.endpoint),
        cells,
    };
    if opts.json {
        println!("{}", serde_json::to_string(&view)?);
        return Ok(());
    }
    println!("{}: {} cells", view.source, view.cells.len());
    for c in &view.cells {
        println!(
            "cell {}: {}",
            c.cell,
            if c.alive {
                "bridge alive"
            } else {
                "bridge gone"
            }
        );
        for (leaf, s) in &c.services {
            println!(
                "  {leaf:<16} {:>8} samples, cycles {}..{}, lost {}, out of order {}",
                s.received,
                s.first_cycle.map_or("-".into(), |k| k.to_string()),
                s.last_cycle.map_or("-".into(), |k| k.to_string()),
                s.lost,
                s.out_of_order
            );
        }
    }
    Ok(())
}

pub fn run(opts: Options) -> Result<()> {
    shutdown::install()?;
    let session = delta_fleet::open_observer(&opts.endpoint)?;
    let watcher = Watcher::start(&session, &opts.cells)?;
    if opts.once {
        let until = Instant::now() + opts.wait;
        while !settled(&watcher.cells()) && Instant::now() < until && !shutdown::requested() {
            std::thread::sleep(POLL);
        }
        return print(&opts, watcher.cells());
    }
    let mut next = Instant::now();
    while !shutdown::requested() {
        if Instant::now() >= next {
            next += opts.interval;
            print(&opts, watcher.cells())?;
        }
        std::thread::sleep(POLL);
    }
    Ok(())
}
