//! `delta-monitor --zenoh ENDPOINT`: watches cells from another machine through their bridges
//! (`delta_fleet::watch`): which cells are alive, and per service the samples that came, their
//! cycles (first, newest, smallest and largest step), samples out of order or lost, and the
//! newest message in the logger's JSON.
//!
//! `--cell NAME` watches one cell, otherwise every cell it hears of. `--once` prints one view
//! once every watched cell's controller and I/O status has arrived (or `--wait` has passed);
//! `--json` prints JSON, one view per `--interval` without `--once`.
//!
//! Without either, the terminal UI of a local monitor, drawn from `delta_monitor::feed`: one
//! cell at a time, the cells heard of listed on the title line, Tab (→) and Shift-Tab (←)
//! switching between them.

use anyhow::Result;
use delta_fleet::watch::{CellView, Watcher};
use delta_fleet::{CellSelector, Endpoint};
use delta_monitor::FleetView;
use delta_monitor::feed::Feed;
use delta_protocol::registry::{CTRL_STATUS, IO_STATUS};
use delta_rt_support::shutdown;
use std::time::{Duration, Instant};

/// How often the view is looked at.
const POLL: Duration = Duration::from_millis(20);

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
    let view = FleetView {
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

/// The terminal UI's view of the remote cells.
struct RemoteScreen {
    source: String,
    feed: Feed,
    /// The cell shown; the first heard of until one is chosen.
    shown: Option<String>,
    next_tick: Instant,
}

impl crate::Screen for RemoteScreen {
    fn step(&mut self, now: Instant) -> Result<()> {
        self.feed.drain(now);
        if self.shown.is_none() {
            self.shown = self.feed.cells().into_iter().next();
        }
        if now >= self.next_tick {
            self.next_tick = now + crate::TICK;
            self.feed.tick();
        }
        Ok(())
    }

    fn draw(&self, frame: &mut ratatui::Frame, now: Instant) {
        let cells = self.feed.cells();
        let shown = self.shown.clone().unwrap_or_else(|| "(none yet)".into());
        let list = cells
            .iter()
            .map(|c| match *c == shown {
                true => format!("[{c}]"),
                false => c.clone(),
            })
            .collect::<Vec<_>>()
            .join(" ");
        let mut note = format!("{}  cells: {list}", self.source);
        if cells.len() > 1 {
            note.push_str("  Tab: next cell");
        }
        let snap = self.feed.snapshot(&shown, now);
        let empty;
        let model = match self.feed.model(&shown) {
            Some(m) => m,
            None => {
                empty = delta_monitor::model::Model::new(1);
                &empty
            }
        };
        delta_monitor::tui::draw(frame, &snap, model, Some(&note));
    }

    fn switch_cell(&mut self, forward: bool) {
        let cells = self.feed.cells();
        if cells.is_empty() {
            return;
        }
        let at = self
            .shown
            .as_ref()
            .and_then(|s| cells.iter().position(|c| c == s))
            .unwrap_or(0);
        let n = cells.len();
        let next = match forward {
            true => (at + 1) % n,
            false => (at + n - 1) % n,
        };
        self.shown = Some(cells[next].clone());
    }
}

/// The terminal UI over Zenoh; `history`: points per sparkline.
pub fn run_tui(opts: Options, history: usize) -> Result<()> {
    shutdown::install()?;
    let session = delta_fleet::open_observer(&opts.endpoint)?;
    let feed = Feed::start(&session, &opts.cells, history)?;
    let mut screen = RemoteScreen {
        source: format!("zenoh {}", opts.endpoint),
        feed,
        shown: match &opts.cells {
            CellSelector::One(c) => Some(c.to_string()),
            CellSelector::All => None,
        },
        next_tick: Instant::now(),
    };
    let result = crate::run_tui(&mut screen);
    drop(screen);
    let _ = delta_fleet::zenoh::Wait::wait(session.close());
    result
}
