//! `delta-rt-bench kill-campaign --rounds N`: N rounds per process of a realtime cell in which
//! one process (planner, controller, I/O, logger or monitor, in turn) is SIGKILLed at a random
//! moment, each checked for what a plant needs after a crash:
//!
//! - the drives reached the safe state: the I/O watchdog tripped (controller killed), the
//!   controller stopped commanding (I/O killed), or the controller held the robot until a new
//!   planner took over (planner killed); an observer's death stops nothing;
//! - no non-finite value reached the plant: the I/O process rejected no torque, and every torque
//!   in the controller's trace and in the log is finite;
//! - every log file opens with the standard reader (Python `mcap`'s `make_reader`), after
//!   `deltactl export --repair` where the logger was the one killed;
//! - `deltactl run` printed its report (the JSON, with `failed_process`);
//! - a new cell starts clean on the same iceoryx2 root and prefix.
//!
//! A measurement, not a test: it prints the table for BENCHMARKS.md and the failures in words.

use crate::cell::find_deltactl;
use crate::sandbox::Sandbox;
use anyhow::{Context, Result, bail};
use delta_service::ServiceArgs;
use deltactl::run_args::RunArgs;
use deltactl::run_report::RunReport;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The processes a round may kill, in turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Victim {
    Planner,
    Controller,
    Io,
    Logger,
    Monitor,
}

impl Victim {
    pub const ALL: [Victim; 5] = [
        Victim::Planner,
        Victim::Controller,
        Victim::Io,
        Victim::Logger,
        Victim::Monitor,
    ];

    fn binary(self) -> &'static str {
        match self {
            Victim::Planner => "delta-planner",
            Victim::Controller => "delta-controller",
            Victim::Io => "delta-sim-io",
            Victim::Logger => "delta-logger",
            Victim::Monitor => "delta-monitor",
        }
    }
}

pub struct CampaignSpec {
    pub rounds_per_process: usize,
    /// Length of each cell run [s].
    pub duration_s: f64,
    pub seed: u64,
    pub config: PathBuf,
    pub out_dir: PathBuf,
}

/// What one round found.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    pub victim: Victim,
    /// When the victim was killed, after the cell's start [s].
    pub killed_at_s: f64,
    pub safe_state: Check,
    pub finite_torque: Check,
    pub logs_open: Check,
    pub report_printed: Check,
    pub restarts_clean: Check,
    pub out_dir: PathBuf,
}

#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub ok: bool,
    /// What was seen (or why it failed).
    pub seen: String,
}

impl Check {
    fn pass(seen: impl Into<String>) -> Check {
        Check {
            ok: true,
            seen: seen.into(),
        }
    }
    fn fail(seen: impl Into<String>) -> Check {
        Check {
            ok: false,
            seen: seen.into(),
        }
    }
    fn of(ok: bool, seen: impl Into<String>) -> Check {
        Check {
            ok,
            seen: seen.into(),
        }
    }
}

impl Round {
    fn checks(&self) -> [(&'static str, &Check); 5] {
        [
            ("safe state", &self.safe_state),
            ("finite torque", &self.finite_torque),
            ("logs open", &self.logs_open),
            ("report printed", &self.report_printed),
            ("restarts clean", &self.restarts_clean),
        ]
    }
}

/// splitmix64: reproducible kill moments for a seed, without a dependency.
struct Moments(u64);

impl Moments {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub fn run(spec: &CampaignSpec) -> Result<Vec<Round>> {
    if !(spec.duration_s.is_finite() && spec.duration_s >= 2.0) {
        bail!("--duration {}: allowed at least 2 s", spec.duration_s);
    }
    let deltactl = find_deltactl()?;
    std::fs::create_dir_all(&spec.out_dir)
        .with_context(|| format!("creating {}", spec.out_dir.display()))?;
    let mut moments = Moments(spec.seed);
    let mut rounds = Vec::new();
    for n in 0..spec.rounds_per_process * Victim::ALL.len() {
        let victim = Victim::ALL[n % Victim::ALL.len()];
        // Between 0.3 s after the start and 0.7 s before the end: the cell is running.
        let at = 0.3 + moments.next_unit() * (spec.duration_s - 1.0);
        let round = one_round(spec, &deltactl, n, victim, at)?;
        let failed: Vec<&str> = round
            .checks()
            .iter()
            .filter(|(_, c)| !c.ok)
            .map(|(name, _)| *name)
            .collect();
        eprintln!(
            "round {n:3}: {:<10} killed at {at:5.2} s: {}",
            victim.binary(),
            if failed.is_empty() {
                "all checks passed".to_string()
            } else {
                format!("FAILED {}", failed.join(", "))
            }
        );
        rounds.push(round);
    }
    Ok(rounds)
}

fn one_round(
    spec: &CampaignSpec,
    deltactl: &Path,
    n: usize,
    victim: Victim,
    at_s: f64,
) -> Result<Round> {
    let sandbox = Sandbox::new(&format!("k{n}"))?;
    let out = spec
        .out_dir
        .join(format!("round-{n:03}-{}", victim.binary()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out)?;
    let monitor_args = delta_monitor::args::Args {
        json: true,
        interval: 0.2,
        ..delta_monitor::args::Args::new(delta_service::CommonArgs {
            config: Some(spec.config.clone()),
            ipc_root: Some(sandbox.root.clone()),
            ipc_prefix: Some(sandbox.prefix.clone()),
            ..delta_service::CommonArgs::default()
        })
    };
    let monitor_bin = deltactl.with_file_name(<delta_monitor::args::Args as ServiceArgs>::BINARY);
    let mut monitor = Command::new(&monitor_bin)
        .args(monitor_args.to_args())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(out.join("monitor.jsonl"))?)
        .stderr(std::fs::File::create(out.join("monitor.log"))?)
        .spawn()
        .with_context(|| format!("starting {}", monitor_bin.display()))?;
    let run_out = out.join("run");
    let run_args = RunArgs {
        duration: spec.duration_s,
        json: true,
        ipc_root: Some(sandbox.root.clone()),
        ipc_prefix: Some(sandbox.prefix.clone()),
        out: Some(run_out.clone()),
        ..RunArgs::default()
    };
    let mut run = Command::new(deltactl)
        .args(run_args.command_line(Some(&spec.config)))
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(out.join("deltactl.stdout"))?)
        .stderr(std::fs::File::create(out.join("deltactl.stderr"))?)
        .spawn()
        .context("starting deltactl run")?;

    // The clock starts once the I/O process runs; the moment counts from there.
    let started = wait_for_process("delta-sim-io", &sandbox.prefix, Duration::from_secs(30))
        .context("the cell's I/O process did not start")?;
    let _ = started;
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(at_s));
    let killed = match find_pid(victim.binary(), &sandbox.prefix) {
        Some(pid) => {
            // SAFETY: `kill` on a pid read from /proc a moment ago whose command line names this
            // round's unique iceoryx2 prefix: it is one of this round's processes.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            Some(t0.elapsed().as_secs_f64())
        }
        None => None,
    };
    let status = wait_timeout(&mut run, Duration::from_secs_f64(spec.duration_s + 60.0))?;
    stop(&mut monitor);

    let stdout = std::fs::read_to_string(out.join("deltactl.stdout")).unwrap_or_default();
    let parsed = serde_json::from_str::<RunReport>(stdout.trim());
    let report = parsed.as_ref().ok().cloned();
    let report_printed = match (&report, status) {
        (Some(r), Some(s)) => Check::pass(format!(
            "exit {}, failed_process {:?}",
            s.code().map_or("by signal".into(), |c| c.to_string()),
            r.failed_process
        )),
        (_, None) => Check::fail("deltactl run did not end within its time: killed"),
        _ => Check::fail(format!(
            "no JSON report ({}); stdout {:?}",
            parsed.err().map_or(String::new(), |e| e.to_string()),
            stdout.trim()
        )),
    };
    let controller: Option<delta_controller::Summary> =
        crate::cell::read_summary(&run_out.join("delta-controller.json"), "controller").ok();
    let io: Option<delta_io::IoSummary> =
        crate::cell::read_summary(&run_out.join("delta-sim-io.json"), "sim-io").ok();
    let safe_state = safe_state(victim, killed, &report, &controller, &io);
    let logs = mcap_files(&run_out);
    let repaired = if victim == Victim::Logger {
        repair(deltactl, &logs)
    } else {
        Ok(())
    };
    let (logs_open, logged_finite) = match repaired {
        Err(e) => (
            Check::fail(format!(
                "repair: {}",
                delta_rt_support::log::error_line(e.as_ref())
            )),
            None,
        ),
        Ok(()) => read_with_python(&logs),
    };
    let finite_torque = finite_torque(&io, &run_out.join("torque.csv"), logged_finite);
    let restarts_clean = restart_clean(deltactl, spec, &sandbox, &out);
    Ok(Round {
        victim,
        killed_at_s: killed.unwrap_or(f64::NAN),
        safe_state,
        finite_torque,
        logs_open,
        report_printed,
        restarts_clean,
        out_dir: out,
    })
}

fn safe_state(
    victim: Victim,
    killed: Option<f64>,
    report: &Option<RunReport>,
    controller: &Option<delta_controller::Summary>,
    io: &Option<delta_io::IoSummary>,
) -> Check {
    if killed.is_none() {
        return Check::fail(format!("{} was not running", victim.binary()));
    }
    let controller_fault = controller.as_ref().and_then(|c| c.fault.clone());
    let io_fault = io.as_ref().and_then(|i| i.fault.clone());
    match victim {
        Victim::Controller => {
            let tripped = io.as_ref().map(|i| i.watchdog_tripped);
            Check::of(
                tripped == Some(true),
                format!("I/O watchdog tripped: {tripped:?}, fault {io_fault:?}"),
            )
        }
        Victim::Io => {
            let f = controller_fault;
            Check::of(
                f.as_deref().is_some_and(|f| f.contains("StaleState")),
                format!("controller: {f:?}"),
            )
        }
        Victim::Planner => {
            let restarts = report.as_ref().map(|r| r.planner_restarts);
            let held = controller.as_ref().map(|c| c.hold_cycles);
            Check::of(
                restarts >= Some(1) && held > Some(0) && controller_fault.is_none(),
                format!(
                    "held {held:?} cycles, planner restarts {restarts:?}, fault {controller_fault:?}"
                ),
            )
        }
        Victim::Logger | Victim::Monitor => {
            let failed = report.as_ref().map(|r| r.failed_process.clone());
            Check::of(
                failed == Some(None) && controller_fault.is_none() && io_fault.is_none(),
                format!("the cell ran on: failed_process {failed:?}"),
            )
        }
    }
}

fn finite_torque(io: &Option<delta_io::IoSummary>, trace: &Path, logged: Option<bool>) -> Check {
    let rejected = io.as_ref().map(|i| i.rejected_torques);
    let traced = std::fs::read_to_string(trace).ok().map(|t| {
        t.lines().skip(1).all(|l| {
            l.split(',')
                .skip(1)
                .take(3)
                .all(|v| v.parse::<f64>().is_ok_and(f64::is_finite))
        })
    });
    // A killed I/O process or controller writes no summary or trace: what exists is checked.
    let ok = rejected.unwrap_or(0) == 0 && traced != Some(false) && logged != Some(false);
    Check::of(
        ok,
        format!("I/O rejected {rejected:?}; trace finite {traced:?}; log finite {logged:?}"),
    )
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

fn repair(deltactl: &Path, files: &[PathBuf]) -> Result<()> {
    if files.is_empty() {
        return Ok(());
    }
    let out = Command::new(deltactl)
        .args(["export", "--repair"])
        .args(files)
        .output()
        .context("deltactl export --repair")?;
    if !out.status.success() {
        bail!(
            "deltactl export --repair: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// Opens every file with Python `mcap`'s `make_reader` (the summary-first reader that refuses
/// an unfinished file) and checks every torque it logged is finite.
const PY_READ: &str = r#"
import json, math, sys
from mcap.reader import make_reader
messages = 0
finite = True
for path in sys.argv[1:]:
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            messages += 1
            if channel.topic.endswith("/ctrl/torque"):
                tau = json.loads(message.data).get("tau", [])
                finite = finite and all(isinstance(x, (int, float)) and math.isfinite(x) for x in tau)
print(json.dumps({"messages": messages, "finite": finite}))
"#;

fn read_with_python(files: &[PathBuf]) -> (Check, Option<bool>) {
    if files.is_empty() {
        return (Check::fail("no MCAP file in the run directory"), None);
    }
    let out = match Command::new("python3")
        .arg("-c")
        .arg(PY_READ)
        .args(files)
        .output()
    {
        Ok(o) => o,
        Err(e) => return (Check::fail(format!("python3: {e}")), None),
    };
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.trim().lines().last().unwrap_or_default().to_string();
        return (Check::fail(format!("make_reader: {last}")), None);
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    (
        Check::pass(format!(
            "{} file(s), {} messages",
            files.len(),
            v["messages"]
        )),
        v["finite"].as_bool(),
    )
}

fn restart_clean(deltactl: &Path, spec: &CampaignSpec, sandbox: &Sandbox, out: &Path) -> Check {
    let result = Command::new(deltactl)
        .arg("--config")
        .arg(&spec.config)
        .args([
            "run",
            "--duration",
            "0.5",
            "--clock",
            "lockstep",
            "--no-log",
            "--json",
            "--ipc-root",
        ])
        .arg(&sandbox.root)
        .arg("--ipc-prefix")
        .arg(&sandbox.prefix)
        .arg("--out")
        .arg(out.join("restart"))
        .stdin(Stdio::null())
        .output();
    match result {
        Ok(o) if o.status.success() => Check::pass("a lockstep cell ran 0.5 s clean"),
        Ok(o) => Check::fail(format!(
            "exit {:?}: {}",
            o.status.code(),
            String::from_utf8_lossy(&o.stderr)
                .trim()
                .lines()
                .last()
                .unwrap_or_default()
        )),
        Err(e) => Check::fail(e.to_string()),
    }
}

/// The pid of a process running `binary` whose command line names `prefix`.
fn find_pid(binary: &str, prefix: &str) -> Option<libc::pid_t> {
    let entries = std::fs::read_dir("/proc").ok()?;
    for e in entries.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
        let exe_matches = args
            .first()
            .and_then(|a| std::str::from_utf8(a).ok())
            .is_some_and(|a| Path::new(a).file_name().is_some_and(|f| f == binary));
        let names_prefix = args
            .windows(2)
            .any(|w| w[0] == b"--ipc-prefix" && w[1] == prefix.as_bytes());
        if exe_matches && names_prefix {
            return Some(pid);
        }
    }
    None
}

fn wait_for_process(binary: &str, prefix: &str, timeout: Duration) -> Result<libc::pid_t> {
    let start = Instant::now();
    loop {
        if let Some(pid) = find_pid(binary, prefix) {
            return Ok(pid);
        }
        if start.elapsed() > timeout {
            bail!("no {binary} with prefix {prefix} within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn wait_timeout(child: &mut Child, timeout: Duration) -> Result<Option<std::process::ExitStatus>> {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait()? {
            return Ok(Some(s));
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn stop(child: &mut Child) {
    if let Ok(None) = child.try_wait() {
        // SAFETY: signalling a child this process spawned and has not reaped.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        if wait_timeout(child, Duration::from_secs(5))
            .ok()
            .flatten()
            .is_none()
        {
            let _ = child.kill();
        }
    }
}

/// The Markdown table: per process, how many rounds passed each check.
pub fn markdown(rounds: &[Round], spec: &CampaignSpec) -> String {
    let mut md = String::new();
    md.push_str(
        "| killed process | rounds | safe state | finite torque | logs open (Python `mcap`) | report printed | new cell clean |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for v in Victim::ALL {
        let of: Vec<&Round> = rounds.iter().filter(|r| r.victim == v).collect();
        if of.is_empty() {
            continue;
        }
        let count = |f: fn(&Round) -> &Check| of.iter().filter(|r| f(r).ok).count();
        md.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} | {} |\n",
            v.binary(),
            of.len(),
            count(|r| &r.safe_state),
            count(|r| &r.finite_torque),
            count(|r| &r.logs_open),
            count(|r| &r.report_printed),
            count(|r| &r.restarts_clean),
        ));
    }
    md.push_str(&format!(
        "\n{} s realtime runs at the configured rate, seed {}; the kill moment uniform in [0.3, {:.1}] s after the clock started.\n",
        spec.duration_s,
        spec.seed,
        spec.duration_s - 0.7
    ));
    let failures: Vec<String> = rounds
        .iter()
        .flat_map(|r| {
            r.checks()
                .into_iter()
                .filter(|(_, c)| !c.ok)
                .map(move |(name, c)| {
                    format!(
                        "- {} killed at {:.2} s: {name}: {} ({})",
                        r.victim.binary(),
                        r.killed_at_s,
                        c.seen,
                        r.out_dir.display()
                    )
                })
        })
        .collect();
    if !failures.is_empty() {
        md.push_str("\nFailed checks:\n");
        md.push_str(&failures.join("\n"));
        md.push('\n');
    }
    md
}
