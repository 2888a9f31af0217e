//! `delta-monitor`: attaches to a running cell and shows it live.
//!
//! - default: a terminal UI (per joint q, q_d, error and torque with sparklines; controller cycle
//!   timing, misses, mode and faults; planner verdict, epoch and setpoints; I/O watchdog and
//!   faults; the cell's processes); `q` (or Esc, Ctrl-C) detaches;
//! - `--json`: one JSON snapshot per `--interval` on stdout, one per line, until SIGINT/SIGTERM;
//! - `--once`: one snapshot (JSON with `--json`, else text) once the cell's status has arrived or
//!   `--wait` has passed, then exit;
//! - `--foxglove [ADDR]`: also serve the cell's channels over the Foxglove WebSocket protocol
//!   (with any of the above);
//! - `--summary FILE`: the last snapshot, as JSON, when the monitor ends;
//! - `--zenoh ENDPOINT`: the cells behind a bridge on another machine instead (see `remote`):
//!   the same terminal UI, fed over Zenoh (Tab switches between cells), or the remote view with
//!   `--once`/`--json`.
//!
//! A plain subscriber: no publisher or notifier anywhere, services opened only once the cell has
//! created them, safe overflow (see `delta_monitor::attach`). When the cell's processes have all
//! gone it drops its subscribers, says "cell absent" and waits; when they come back it attaches
//! again. Not real-time: it polls every 10 ms, sleeping.

mod remote;

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_monitor::args::{Args, FOXGLOVE_DEFAULT};
use delta_monitor::attach::Ports;
use delta_monitor::fox::Bridge;
use delta_monitor::model::{CellState, Model, Snapshot};
use delta_monitor::{cell_nodes, tui};
use delta_rt_support::shutdown;
use delta_service::Cell;
use std::io::IsTerminal;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// How often the subscribers are drained.
const POLL: Duration = Duration::from_millis(10);
/// How often the cell's nodes are listed (presence, processes) and missing services retried.
const PRESENCE: Duration = Duration::from_millis(250);
/// How often the sparklines take a point and the screen is redrawn.
const TICK: Duration = Duration::from_millis(100);

const INTERVAL_RANGE: (f64, f64) = (0.05, 3600.0);
const WAIT_RANGE: (f64, f64) = (0.1, 60.0);
const HISTORY_RANGE: (usize, usize) = (10, 10_000);

fn seconds(option: &str, value: f64, (lo, hi): (f64, f64)) -> Result<Duration> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(Duration::from_secs_f64(value))
    } else {
        bail!("{option} {value}: allowed {lo} <= seconds <= {hi}")
    }
}

/// The checked options.
struct Options {
    interval: Duration,
    wait: Duration,
    history: usize,
    foxglove: Option<SocketAddr>,
}

fn check(args: &Args) -> Result<Options> {
    let (lo, hi) = HISTORY_RANGE;
    if !(lo..=hi).contains(&args.history) {
        bail!("--history {}: allowed {lo} <= points <= {hi}", args.history);
    }
    let foxglove = match &args.foxglove {
        None => None,
        Some(text) => Some(text.parse::<SocketAddr>().map_err(|e| {
            anyhow::anyhow!(
                "--foxglove {text:?}: {e}; allowed: IP:PORT, e.g. {FOXGLOVE_DEFAULT} (port 0 to 65535)"
            )
        })?),
    };
    Ok(Options {
        interval: seconds("--interval", args.interval, INTERVAL_RANGE)?,
        wait: seconds("--wait", args.wait, WAIT_RANGE)?,
        history: args.history,
        foxglove,
    })
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let tui_mode = !args.json && !args.once;
    if !tui_mode {
        // In the terminal UI the log would write over the screen; there it is off.
        delta_service::init_tracing();
    }
    delta_service::exit_code("delta-monitor", run(args, tui_mode))
}

/// The monitor's state over the loop.
struct Monitor {
    cell: Cell,
    node: delta_protocol::services::IpcNode,
    ports: Ports,
    model: Model,
    bridge: Option<Bridge>,
    alive: bool,
    processes: Vec<delta_service::NodeEntry>,
    errors: Vec<String>,
    next_presence: Instant,
    next_tick: Instant,
}

impl Monitor {
    /// Lists the nodes, attaches or detaches, drains, ticks: one step of the loop.
    fn step(&mut self, now: Instant) -> Result<()> {
        if now >= self.next_presence {
            self.next_presence = now + PRESENCE;
            let own = std::process::id() as i32;
            let (processes, alive) = cell_nodes(self.cell.nodes()?, own);
            self.processes = processes;
            if alive && !self.ports.complete() {
                self.errors = self
                    .ports
                    .attach(&self.node, &self.cell.name)
                    .iter()
                    .map(ToString::to_string)
                    .collect();
            } else if !alive && self.alive {
                tracing::info!(cell = %self.cell.name, "cell absent: detached, waiting for it");
                self.ports.detach();
                self.model.cell_gone();
                self.errors.clear();
            }
            if alive && !self.alive {
                tracing::info!(cell = %self.cell.name, "cell present: attaching");
            }
            self.alive = alive;
        }
        let (model, bridge) = (&mut self.model, &mut self.bridge);
        let drained = self.ports.drain(&mut |s| {
            model.ingest(&s, now);
            if let Some(b) = bridge.as_mut() {
                b.forward(&s);
            }
        });
        if let Err(e) = drained {
            tracing::warn!("{e}; detaching, attaching again when the services are back");
            self.errors = vec![e.to_string()];
            self.ports.detach();
        }
        if now >= self.next_tick {
            self.next_tick = now + TICK;
            self.model.tick();
            if self.bridge.is_some() {
                let snap = self.snapshot(now);
                if let Some(b) = self.bridge.as_mut() {
                    b.snapshot(&snap);
                }
            }
        }
        Ok(())
    }

    fn snapshot(&self, now: Instant) -> Snapshot {
        self.model.snapshot(
            self.cell.name.as_str(),
            self.alive,
            self.processes.clone(),
            self.ports.attached(),
            self.errors.clone(),
            now,
        )
    }

    /// Whether a `--once` snapshot has what it waits for.
    fn settled(&self, now: Instant) -> bool {
        let s = self.snapshot(now);
        s.state == CellState::Absent
            || (self.ports.cell_complete() && s.controller.is_some() && s.io.is_some())
    }
}

fn run(args: Args, tui_mode: bool) -> Result<()> {
    let opts = check(&args)?;
    if tui_mode && !std::io::stdout().is_terminal() {
        bail!("the terminal UI needs a terminal on stdout; use --json (or --once) for scripts");
    }
    if let Some(endpoint) = args.zenoh.clone() {
        if opts.foxglove.is_some() {
            bail!("--zenoh: --foxglove serves the local cell only");
        }
        let options = remote::Options {
            endpoint,
            cells: match &args.common.cell {
                Some(c) => c.parse()?,
                None => delta_fleet::CellSelector::All,
            },
            once: args.once,
            json: args.json,
            interval: opts.interval,
            wait: opts.wait,
        };
        return match tui_mode {
            true => remote::run_tui(options, opts.history),
            false => remote::run(options),
        };
    }
    let cell = Cell::open(&args.common)?;
    let node = cell.node(delta_service::Role::Monitor)?;
    let bridge = match opts.foxglove {
        None => None,
        Some(addr) => {
            let b = Bridge::start(addr, &cell.name).context("--foxglove")?;
            // For scripts (and the tests) on stderr, whatever the log level.
            eprintln!("delta-monitor: Foxglove WebSocket on ws://{}", b.addr);
            Some(b)
        }
    };
    let now = Instant::now();
    let mut m = Monitor {
        cell,
        node,
        ports: Ports::default(),
        model: Model::new(opts.history),
        bridge,
        alive: false,
        processes: Vec::new(),
        errors: Vec::new(),
        next_presence: now,
        next_tick: now,
    };
    let result = if args.once {
        run_once(&mut m, &opts, args.json)
    } else if args.json {
        run_json(&mut m, &opts)
    } else {
        run_tui(&mut m)
    };
    // The summary is the last snapshot, also after an error.
    if let Some(path) = &args.common.summary {
        delta_service::write_summary(path, &m.snapshot(Instant::now()))?;
    }
    result
}

fn run_once(m: &mut Monitor, opts: &Options, json: bool) -> Result<()> {
    let until = Instant::now() + opts.wait;
    loop {
        let now = Instant::now();
        m.step(now)?;
        if m.settled(now) || now >= until || shutdown::requested() {
            break;
        }
        std::thread::sleep(POLL);
    }
    let snap = m.snapshot(Instant::now());
    if json {
        println!("{}", serde_json::to_string(&snap)?);
    } else {
        print_text(&snap);
    }
    Ok(())
}

fn run_json(m: &mut Monitor, opts: &Options) -> Result<()> {
    let mut next = Instant::now();
    while !shutdown::requested() {
        let now = Instant::now();
        m.step(now)?;
        if now >= next {
            next = now + opts.interval;
            println!("{}", serde_json::to_string(&m.snapshot(now))?);
        }
        std::thread::sleep(POLL);
    }
    Ok(())
}

/// What the terminal UI shows: the local cell, or the remote cells of `--zenoh`.
trait Screen {
    /// One step of the loop: take what came, tick.
    fn step(&mut self, now: Instant) -> Result<()>;
    fn draw(&self, frame: &mut ratatui::Frame, now: Instant);
    /// Tab, → (`forward`) or Shift-Tab, ←: show the next or previous cell, where there are several.
    fn switch_cell(&mut self, _forward: bool) {}
}

impl Screen for Monitor {
    fn step(&mut self, now: Instant) -> Result<()> {
        Monitor::step(self, now)
    }

    fn draw(&self, frame: &mut ratatui::Frame, now: Instant) {
        let note = self
            .bridge
            .as_ref()
            .map(|b| format!("foxglove ws://{} ({} clients)", b.addr, b.clients()));
        tui::draw(frame, &self.snapshot(now), &self.model, note.as_deref());
    }
}

fn run_tui(screen: &mut impl Screen) -> Result<()> {
    use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
    let mut terminal = ratatui::try_init().context("setting up the terminal")?;
    let result = (|| -> Result<()> {
        let mut next_draw = Instant::now();
        loop {
            if shutdown::requested() {
                return Ok(());
            }
            let now = Instant::now();
            screen.step(now)?;
            if now >= next_draw {
                next_draw = now + TICK;
                terminal
                    .draw(|frame| screen.draw(frame, now))
                    .context("drawing")?;
            }
            // Waiting for a key is the loop's sleep.
            if event::poll(POLL).context("reading the terminal")?
                && let Event::Key(k) = event::read().context("reading the terminal")?
                && k.kind == KeyEventKind::Press
            {
                let ctrl_c =
                    k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                match k.code {
                    KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
                    _ if ctrl_c => return Ok(()),
                    KeyCode::Tab | KeyCode::Right => screen.switch_cell(true),
                    KeyCode::BackTab | KeyCode::Left => screen.switch_cell(false),
                    _ => {}
                }
                // Drawn at once, not at the next tick.
                next_draw = Instant::now();
            }
        }
    })();
    ratatui::try_restore().context("restoring the terminal")?;
    result
}

fn print_text(s: &Snapshot) {
    println!("cell {}: {}", s.cell, s.state.text());
    for p in &s.processes {
        println!("  {:<28} pid {:<8} {}", p.name, p.pid, p.state);
    }
    for j in &s.joints {
        let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:+.6}"));
        println!(
            "joint {}: q {} q_d {} error {} torque {}",
            j.joint,
            f(j.q),
            f(j.q_d),
            f(j.error),
            f(j.torque)
        );
    }
    if let Some(c) = &s.controller {
        println!(
            "controller: cycle {} {} {}, deadline misses {}, fault {}",
            c.cycle,
            c.law,
            c.mode,
            c.deadline_misses,
            c.fault.as_deref().unwrap_or("none")
        );
    }
    if let Some(p) = &s.planner {
        println!(
            "planner: {} epoch {} setpoints to {}",
            p.verdict, p.epoch, p.setpoints_end
        );
    }
    if let Some(i) = &s.io {
        println!(
            "I/O: cycle {} {} watchdog {}, fault {}",
            i.cycle,
            i.clock,
            i.watchdog,
            i.fault.as_deref().unwrap_or("none")
        );
    }
}
