//! `delta-rt-bench`: the real-time latency benchmark of a delta-rt cell, measured against the
//! machine's own floor in the same run. One subcommand per measurement:
//!
//! - `before-after`:
//!   1. Machine floor: cyclictest-like threads on the controller's core (and the I/O core),
//!      SCHED_FIFO, at the cell's rate, before (and after) the cell runs, in the doctor's
//!      wake-up latency loop.
//!   2. Raw iceoryx2 ping-pong between two pinned, busy-polling processes (this binary
//!      re-executed with its hidden `role` subcommand).
//!   3. The cell: `deltactl run --clock realtime ... --json` once per wake mode, and the
//!      summaries its processes write.
//!   4. A report: text on stdout, JSON (`--json-out`), Markdown (`--md-out`).
//! - `interleave`: rounds of alternating windows with and without the cell, probes in all of
//!   them, so that the machine's drift cancels (`interleave.rs`).
//! - `kill-campaign`: each process of a realtime cell SIGKILLed at random moments, and what the
//!   plant needs checked after each (`kill.rs`).
//! - `summarize`: the JSON of several runs as the spread table for BENCHMARKS.md.
//!
//! This is a measurement, never a test: nothing here asserts a latency.

mod cache_line;
mod cell;
mod floor;
mod interleave;
mod kill;
mod machine;
mod pingpong;
mod report;
mod runs;
mod sandbox;
mod stats;

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};
use delta_config::WakeMode;
use delta_law::ControllerKind;
use delta_service::WARM_UP_CYCLES;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "delta-rt-bench",
    version,
    about = "Real-time latency of a delta-rt cell against the machine's own floor (cyclictest-like \
             thread, raw iceoryx2 ping-pong), in one run"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The machine floor before (and after) the cells, the raw iceoryx2 ping-pong, and the cell
    /// once per wake mode (optionally again with observers attaching throughout).
    BeforeAfter(BeforeAfterArgs),
    /// Rounds of alternating windows (floor, then each wake mode; the order reversed every other
    /// round), with probe threads in every window, so that the machine's drift cancels out of
    /// the wake-up ratio.
    Interleave(InterleaveArgs),
    /// N rounds per process (planner, controller, I/O, logger, monitor) of a realtime cell in
    /// which that process is SIGKILLed at a random moment, each checked for the safe state,
    /// finite torque, logs the standard reader opens, the run's report and a clean restart (a
    /// table on stdout, `--md-out`, `--json-out`).
    KillCampaign(KillCampaignArgs),
    /// Measure nothing: read the JSON reports of earlier `before-after` or `interleave` runs and
    /// print their spread (Markdown) and each run's section.
    Summarize(SummarizeArgs),
    /// One side of the ping-pong (this binary re-executed by itself).
    #[command(hide = true)]
    Role(RoleArgs),
}

/// Where a measurement reads its configuration and writes its results.
#[derive(clap::Args, Debug)]
struct Files {
    /// Cell configuration (default: config/delta-rt.toml of the checkout, or $DELTA_RT_CONFIG).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Directory for the cell runs' logs and summaries (default: a new directory under runs/).
    #[arg(long, value_name = "DIR")]
    out_dir: Option<PathBuf>,
    /// Write the whole report as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json_out: Option<PathBuf>,
    /// Write the report as a Markdown section to FILE.
    #[arg(long, value_name = "FILE")]
    md_out: Option<PathBuf>,
}

impl Files {
    fn config(&self) -> PathBuf {
        self.config
            .clone()
            .unwrap_or_else(delta_config::CellConfig::default_path)
    }

    /// `--out-dir`, or `runs/<what>-<started_unix_s>`.
    fn out_dir(&self, what: &str, started_unix_s: u64) -> PathBuf {
        self.out_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(format!("{what}-{started_unix_s}")))
    }
}

/// The cells the latency measurements run.
#[derive(clap::Args, Debug)]
struct CellArgs {
    /// Cycle rate of the floor threads and of the cell [Hz].
    #[arg(long, default_value_t = 2000.0, value_name = "HZ")]
    rate: f64,
    /// Control law of the cell.
    #[arg(long, value_enum, default_value = "abf-ntsmc")]
    controller: ControllerKind,
    /// Wake modes of the controller to run the cell with, in order.
    #[arg(long, value_delimiter = ',', default_value = "event,spin")]
    wake: Vec<WakeMode>,
}

/// The raw iceoryx2 ping-pong of the latency measurements.
#[derive(clap::Args, Debug)]
struct PingPongArgs {
    /// Ping-pong round trips measured after the warm-up.
    #[arg(long, default_value_t = 200_000, value_name = "N")]
    round_trips: u64,
    /// Ping-pong round trips before measuring (connect, caches, branch predictors).
    #[arg(long, default_value_t = 10_000, value_name = "N")]
    warm_up: u64,
    /// The ping-pong is killed after this long [s].
    #[arg(long, default_value_t = 60.0, value_name = "S")]
    pingpong_timeout: f64,
    /// Skip the ping-pong.
    #[arg(long)]
    no_pingpong: bool,
}

#[derive(clap::Args, Debug)]
struct BeforeAfterArgs {
    #[command(flatten)]
    files: Files,
    #[command(flatten)]
    cell: CellArgs,
    #[command(flatten)]
    pingpong: PingPongArgs,
    /// Length of each floor phase and of each cell run [s].
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    duration: f64,
    /// Measure the floor only before the cells (default: before and after, merged).
    #[arg(long)]
    no_floor_after: bool,
    /// Run every cell a second time with observers (`deltactl status --watch`, `delta-logger`)
    /// attaching, detaching and being killed throughout, and compare.
    #[arg(long)]
    attach: bool,
}

#[derive(clap::Args, Debug)]
struct InterleaveArgs {
    #[command(flatten)]
    files: Files,
    #[command(flatten)]
    cell: CellArgs,
    #[command(flatten)]
    pingpong: PingPongArgs,
    /// Rounds of windows: an even number of at least 2 (the order reverses every round, so a
    /// linear drift cancels over pairs of rounds).
    #[arg(long, default_value_t = 10, value_name = "N")]
    rounds: usize,
    /// Length of each window [s].
    #[arg(long, default_value_t = 4.0, value_name = "S")]
    window: f64,
    /// SCHED_FIFO priority of the probe threads (above every thread of the cell).
    #[arg(long, default_value_t = 90, value_name = "PRIO")]
    probe_priority: i32,
    /// Probe period [µs] (default: the cell's period + 7 µs, so the probe's phase sweeps the
    /// cell's cycle instead of sitting at one point of it).
    #[arg(long, value_name = "US")]
    probe_period_us: Option<f64>,
}

#[derive(clap::Args, Debug)]
struct KillCampaignArgs {
    #[command(flatten)]
    files: Files,
    /// Rounds per process.
    #[arg(long, value_name = "N")]
    rounds: usize,
    /// Length of each cell run [s].
    #[arg(long, default_value_t = 3.0, value_name = "S")]
    duration: f64,
    /// Seed of the kill moments.
    #[arg(long, default_value_t = 1, value_name = "SEED")]
    seed: u64,
}

#[derive(clap::Args, Debug)]
struct SummarizeArgs {
    /// JSON reports (`--json-out`) of earlier runs: all of `before-after`, or all of
    /// `interleave`.
    #[arg(required = true, num_args = 1.., value_name = "FILE")]
    reports: Vec<PathBuf>,
    /// Write the Markdown to FILE as well.
    #[arg(long, value_name = "FILE")]
    md_out: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct RoleArgs {
    #[arg(value_enum)]
    role: pingpong::Role,
    #[arg(long, default_value_t = 0)]
    core: usize,
    #[arg(long, default_value_t = 80)]
    priority: i32,
    #[arg(long)]
    root: PathBuf,
    #[arg(long)]
    prefix: String,
    #[arg(long, default_value_t = 50.0)]
    budget_s: f64,
    #[arg(long)]
    result: PathBuf,
    #[arg(long)]
    round_trips: u64,
    #[arg(long)]
    warm_up: u64,
}

fn main() -> ExitCode {
    delta_service::init_tracing();
    let result = match Cli::parse().command {
        Command::BeforeAfter(a) => runs::before_after(&a),
        Command::Interleave(a) => runs::interleaved(&a),
        Command::KillCampaign(a) => runs::kill_campaign(&a),
        Command::Summarize(a) => runs::summarize(&a),
        Command::Role(a) => runs::run_role(&a),
    };
    delta_service::exit_code("delta-rt-bench", result)
}

/// Validates the numbers both latency measurements share before anything runs.
fn check_cell_and_pingpong(cell: &CellArgs, pingpong: &PingPongArgs) -> Result<()> {
    if !(cell.rate.is_finite()
        && (delta_service::RATE_RANGE_HZ.0..=delta_service::RATE_RANGE_HZ.1).contains(&cell.rate))
    {
        bail!("--rate {}: allowed 100 <= rate <= 100000 Hz", cell.rate);
    }
    if pingpong.round_trips == 0 {
        bail!("--round-trips 0: allowed at least 1");
    }
    if !(pingpong.pingpong_timeout.is_finite() && pingpong.pingpong_timeout >= 2.0) {
        bail!(
            "--pingpong-timeout {}: allowed at least 2 s",
            pingpong.pingpong_timeout
        );
    }
    Ok(())
}

fn check_before_after(a: &BeforeAfterArgs) -> Result<()> {
    check_cell_and_pingpong(&a.cell, &a.pingpong)?;
    if !(a.duration.is_finite() && a.duration > 0.0 && a.duration <= 3600.0) {
        bail!("--duration {}: allowed 0 < duration <= 3600 s", a.duration);
    }
    Ok(())
}

fn check_interleave(a: &InterleaveArgs) -> Result<()> {
    check_cell_and_pingpong(&a.cell, &a.pingpong)?;
    if a.rounds < 2 || a.rounds % 2 == 1 || a.rounds > 1000 {
        bail!(
            "--rounds {}: allowed an even number from 2 to 1000 (the order reverses every \
             round, so a linear drift cancels over pairs of rounds)",
            a.rounds
        );
    }
    let warm_up_s = WARM_UP_CYCLES as f64 / a.cell.rate;
    if !(a.window.is_finite() && a.window >= warm_up_s + 1.0 && a.window <= 600.0) {
        bail!(
            "--window {}: allowed {:.2} (the warm-up of {WARM_UP_CYCLES} cycles + 1 s) to 600 s",
            a.window,
            warm_up_s + 1.0
        );
    }
    if !(1..=99).contains(&a.probe_priority) {
        bail!("--probe-priority {}: allowed 1 to 99", a.probe_priority);
    }
    if let Some(p) = a.probe_period_us
        && !(p.is_finite() && (10.0..=100_000.0).contains(&p))
    {
        bail!("--probe-period-us {p}: allowed 10 to 100000 µs");
    }
    if a.cell.wake.is_empty() {
        bail!("interleave needs at least one --wake mode");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use std::time::Duration;

    fn parse(args: &[&str]) -> Result<Command, clap::Error> {
        Cli::try_parse_from(std::iter::once("delta-rt-bench").chain(args.iter().copied()))
            .map(|c| c.command)
    }

    fn before_after_of(args: &[&str]) -> BeforeAfterArgs {
        match parse(args).unwrap() {
            Command::BeforeAfter(a) => a,
            other => panic!("{args:?}: {other:?}"),
        }
    }

    fn interleave_of(args: &[&str]) -> InterleaveArgs {
        match parse(args).unwrap() {
            Command::Interleave(a) => a,
            other => panic!("{args:?}: {other:?}"),
        }
    }

    #[test]
    fn defaults_follow_the_issue() {
        let a = before_after_of(&["before-after"]);
        assert_eq!(a.cell.rate, 2000.0);
        assert_eq!(a.duration, 10.0);
        assert_eq!(a.pingpong.round_trips, 200_000);
        assert_eq!(a.cell.wake, vec![WakeMode::Event, WakeMode::Spin]);
        assert_eq!(a.cell.controller, ControllerKind::AbfNtsmc);
        assert!(!a.attach && !a.no_floor_after);
        check_before_after(&a).unwrap();
        let i = interleave_of(&["interleave"]);
        assert_eq!((i.rounds, i.window), (10, 4.0));
        assert_eq!((i.probe_priority, i.probe_period_us), (90, None));
        check_interleave(&i).unwrap();
    }

    #[test]
    fn a_mode_is_a_subcommand_and_takes_only_its_own_flags() {
        // No mode, or an old mode flag: refused.
        assert!(parse(&[]).is_err());
        assert!(parse(&["--interleave", "10"]).is_err());
        assert!(parse(&["--kill-campaign", "2"]).is_err());
        // Each mode's flags belong to it.
        assert!(parse(&["before-after", "--window", "4"]).is_err());
        assert!(parse(&["interleave", "--attach"]).is_err());
        assert!(parse(&["kill-campaign", "--rounds", "2", "--wake", "spin"]).is_err());
        // kill-campaign needs its rounds; summarize its files.
        assert!(parse(&["kill-campaign"]).is_err());
        assert!(parse(&["summarize"]).is_err());
        match parse(&[
            "kill-campaign",
            "--rounds",
            "20",
            "--duration",
            "3",
            "--seed",
            "7",
            "--out-dir",
            "runs/kill",
        ])
        .unwrap()
        {
            Command::KillCampaign(k) => {
                assert_eq!((k.rounds, k.duration, k.seed), (20, 3.0, 7));
                assert_eq!(k.files.out_dir("x", 0), Path::new("runs/kill"));
            }
            other => panic!("{other:?}"),
        }
        match parse(&["summarize", "a.json", "b.json"]).unwrap() {
            Command::Summarize(s) => assert_eq!(s.reports.len(), 2),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn parses_options_and_rejects_bad_numbers() {
        let a = before_after_of(&[
            "before-after",
            "--rate",
            "1000",
            "--duration",
            "2",
            "--wake",
            "spin",
            "--json-out",
            "/tmp/x.json",
        ]);
        assert_eq!(a.cell.wake, vec![WakeMode::Spin]);
        assert_eq!(a.files.json_out.as_deref(), Some(Path::new("/tmp/x.json")));
        assert_eq!(a.files.out_dir("rt-bench", 7), Path::new("runs/rt-bench-7"));
        check_before_after(&a).unwrap();
        for (bad, says) in [
            (vec!["before-after", "--rate", "50"], "--rate 50"),
            (vec!["before-after", "--duration", "0"], "--duration 0"),
            (
                vec!["before-after", "--round-trips", "0"],
                "--round-trips 0",
            ),
            (
                vec!["before-after", "--pingpong-timeout", "1"],
                "--pingpong-timeout 1",
            ),
        ] {
            let a = before_after_of(&bad);
            let e = check_before_after(&a).unwrap_err().to_string();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
        assert!(parse(&["before-after", "--wake", "nap"]).is_err());
    }

    #[test]
    fn interleave_options_are_checked() {
        check_interleave(&interleave_of(&[
            "interleave",
            "--rounds",
            "10",
            "--window",
            "4",
        ]))
        .unwrap();
        for (bad, says) in [
            (vec!["--rounds", "3"], "--rounds 3: allowed an even number"),
            (vec!["--rounds", "1"], "--rounds 1: allowed an even number"),
            (
                vec!["--rounds", "2", "--window", "1"],
                "--window 1: allowed 1.50",
            ),
            (vec!["--probe-priority", "0"], "--probe-priority 0"),
            (vec!["--probe-period-us", "5"], "--probe-period-us 5"),
            (vec!["--rate", "50"], "--rate 50"),
        ] {
            let a = interleave_of(&[&["interleave"], bad.as_slice()].concat());
            let e = check_interleave(&a).unwrap_err().to_string();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
    }

    #[test]
    fn the_hidden_role_parses_what_the_ping_pong_passes() {
        let spec = pingpong::RoleSpec {
            role: pingpong::Role::Pong,
            core: 1,
            fifo_priority: 85,
            root: PathBuf::from("/tmp/drb1p/"),
            prefix: "drb1p_".into(),
            round_trips: 10,
            warm_up: 2,
            budget: Duration::from_secs_f64(12.5),
            result: PathBuf::from("/tmp/r.json"),
        };
        let args = pingpong::role_arguments(&spec);
        let parsed = Cli::try_parse_from(std::iter::once("delta-rt-bench".into()).chain(args))
            .unwrap()
            .command;
        let Command::Role(r) = parsed else {
            panic!("{parsed:?}");
        };
        assert_eq!(r.role, spec.role);
        assert_eq!((r.core, r.priority), (spec.core, spec.fifo_priority));
        assert_eq!((&r.root, &r.prefix), (&spec.root, &spec.prefix));
        assert_eq!((r.round_trips, r.warm_up), (spec.round_trips, spec.warm_up));
        assert_eq!(r.budget_s, 12.5);
        assert_eq!(r.result, spec.result);
    }
}
