//! The cell under test: `deltactl run --clock realtime ... --json` with one wake mode, and the
//! figures its processes write into their summaries.

use anyhow::{Context, Result, bail};
use delta_config::{ClockMode, WakeMode};
use delta_law::ControllerKind;
use deltactl::run_args::RunArgs;
use deltactl::run_report::RunReport;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::sandbox::Sandbox;

/// p50 / p99 / max in µs, as the process summaries give them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct P50P99Max {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl From<delta_service::LatencyUs> for P50P99Max {
    fn from(v: delta_service::LatencyUs) -> Self {
        Self {
            p50: v.p50,
            p99: v.p99,
            max: v.max,
        }
    }
}

/// The figures of one cell run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellFigures {
    /// Cycles the controller computed (it never sees a state that was overwritten while it
    /// did not run: those show only in `late_torque_cycles`).
    pub cycles: u64,
    /// Cycles of the I/O clock (skipped periods included).
    #[serde(default)]
    pub io_cycles: u64,
    /// The controller's fault or stop reason, if it stopped commanding.
    #[serde(default)]
    pub controller_fault: Option<String>,
    /// Controller: from the state's stamp (sim-io, just before publishing) to the controller
    /// holding the sample: one hop plus the wake-up.
    pub controller_wake_us: P50P99Max,
    /// Controller: from holding the sample to the torque's send returned: the law and the
    /// publish.
    pub compute_us: P50P99Max,
    /// Of `compute_us`, the torque's send: the iceoryx2 delivery to every subscriber.
    #[serde(default)]
    pub publish_us: Option<P50P99Max>,
    /// From the state's stamp to the torque being published.
    pub state_to_torque_us: P50P99Max,
    pub deadline_misses: u64,
    pub slack_min_us: Option<f64>,
    pub controller_realtime_degraded: bool,
    pub controller_allocations: Option<u64>,
    /// The I/O clock thread's wake latency (absolute-deadline timer, like the floor thread).
    pub io_wake_us: P50P99Max,
    pub io_overruns: u64,
    pub late_torque_cycles: u64,
    pub watchdog_tripped: bool,
    #[serde(default)]
    pub watchdog_trips: Option<u64>,
    pub io_realtime_degraded: bool,
    pub io_allocations: Option<u64>,
    pub debug_build: bool,
    /// Holes in the controller's torque trace: cycles it computed no torque for.
    #[serde(default)]
    pub gaps: Option<Gaps>,
}

/// Runs of consecutive cycles without a computed torque, from the controller's torque trace
/// (`torque.csv`, one row per computed cycle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gaps {
    pub first_cycle: u64,
    pub last_cycle: u64,
    /// Cycles between the first and the last computed one that were not computed.
    pub missing: u64,
    pub gaps: u64,
    pub longest: u64,
    /// Gaps of 10 cycles or more: (first missing cycle, length).
    pub long_gaps: Vec<(u64, u64)>,
}

impl Gaps {
    /// From the computed cycles, in order.
    pub fn of(cycles: &[u64]) -> Option<Gaps> {
        let (&first, &last) = (cycles.first()?, cycles.last()?);
        let mut g = Gaps {
            first_cycle: first,
            last_cycle: last,
            missing: 0,
            gaps: 0,
            longest: 0,
            long_gaps: Vec::new(),
        };
        for w in cycles.windows(2) {
            let hole = w[1].saturating_sub(w[0]).saturating_sub(1);
            if hole > 0 {
                g.missing += hole;
                g.gaps += 1;
                g.longest = g.longest.max(hole);
                if hole >= 10 {
                    g.long_gaps.push((w[0] + 1, hole));
                }
            }
        }
        Some(g)
    }

    /// Reads the cycle column of a torque trace.
    pub fn read(path: &Path) -> Result<Option<Gaps>> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let cycles: Vec<u64> = text
            .lines()
            .skip(1)
            .filter_map(|l| l.split(',').next()?.parse().ok())
            .collect();
        Ok(Gaps::of(&cycles))
    }

    /// Spacing of the long gaps in cycles (periodic gaps point at RT throttling).
    pub fn long_gap_spacing(&self) -> Vec<u64> {
        self.long_gaps.windows(2).map(|w| w[1].0 - w[0].0).collect()
    }
}

/// One cell run: what was run, whether it completed, and its figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellRun {
    pub wake: String,
    pub command: String,
    pub out_dir: PathBuf,
    pub exit_ok: bool,
    /// Why the run has no figures, or what went wrong.
    pub error: Option<String>,
    pub figures: Option<CellFigures>,
    pub wall_s: f64,
    /// The faults `deltactl run --json` listed (its `faults`), as it printed them.
    #[serde(default)]
    pub deltactl_faults: Vec<String>,
    /// `Some(n)`: observers attached and detached or were killed `n` times during the run.
    #[serde(default)]
    pub attach_events: Option<u64>,
}

/// What every cell run gets.
pub struct CellSpec<'a> {
    pub deltactl: &'a Path,
    pub config: &'a Path,
    pub controller: ControllerKind,
    pub rate_hz: f64,
    pub duration_s: f64,
}

/// Where `deltactl` is: `$DELTA_RT_BIN_DIR`, else next to this executable (or one level up, for
/// `target/<profile>/deps`).
pub fn find_deltactl() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("DELTA_RT_BIN_DIR") {
        let p = Path::new(&dir).join("deltactl");
        if p.is_file() {
            return Ok(p);
        }
        bail!(
            "deltactl is not in DELTA_RT_BIN_DIR={}",
            Path::new(&dir).display()
        );
    }
    let exe = std::env::current_exe().context("locating this executable")?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    for d in [dir.to_path_buf(), dir.join("..")] {
        let p = d.join("deltactl");
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!(
        "cannot find deltactl next to {} or in DELTA_RT_BIN_DIR: build the workspace first \
         (`cargo build --release --workspace`)",
        exe.display()
    )
}

/// Runs the cell once with `wake` (`event` or `spin`), output under `out_dir`.
pub fn run(
    spec: &CellSpec,
    wake: WakeMode,
    out_dir: &Path,
    tag: &str,
    attach: bool,
) -> Result<CellRun> {
    let sandbox = Sandbox::new(tag)?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let args = RunArgs {
        controller: spec.controller,
        clock: ClockMode::Realtime,
        rate: Some(spec.rate_hz),
        duration: spec.duration_s,
        wake: Some(wake),
        json: true,
        out: Some(out_dir.to_path_buf()),
        ipc_prefix: Some(sandbox.prefix.clone()),
        ipc_root: Some(sandbox.root.clone()),
        ..RunArgs::default()
    }
    .command_line(Some(spec.config));
    let command = std::iter::once(spec.deltactl.as_os_str())
        .chain(args.iter().map(|a| a.as_os_str()))
        .map(|a| a.to_string_lossy())
        .collect::<Vec<_>>()
        .join(" ");
    let stdout_path = out_dir.join("deltactl.stdout");
    let stderr_path = out_dir.join("deltactl.stderr");
    let stdout = std::fs::File::create(&stdout_path)?;
    let stderr = std::fs::File::create(&stderr_path)?;
    let started = Instant::now();
    let mut child = Command::new(spec.deltactl)
        .args(&args)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(stderr)
        .spawn()
        .with_context(|| format!("starting {}", spec.deltactl.display()))?;
    let stop_attaching = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let attacher = attach.then(|| {
        let observer = Observers {
            deltactl: spec.deltactl.to_path_buf(),
            config: spec.config.to_path_buf(),
            ipc: vec![
                "--ipc-prefix".into(),
                sandbox.prefix.clone(),
                "--ipc-root".into(),
                sandbox.root.display().to_string(),
            ],
            logger: delta_logger::args::Args {
                out_dir: Some(out_dir.join("attached-logs")),
                ..delta_logger::args::Args::new(delta_service::CommonArgs {
                    config: Some(spec.config.to_path_buf()),
                    ipc_root: Some(sandbox.root.clone()),
                    ipc_prefix: Some(sandbox.prefix.clone()),
                    ..delta_service::CommonArgs::default()
                })
            },
            log_dir: out_dir.join("attached-logs"),
            until: spec.duration_s - 1.0,
        };
        let stop = stop_attaching.clone();
        std::thread::spawn(move || observer.run(&stop))
    });
    // deltactl stops its cell itself; this is only the last resort against a hang.
    let timeout = Duration::from_secs_f64(spec.duration_s + 60.0);
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break Some(s);
        }
        if started.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let wall_s = started.elapsed().as_secs_f64();
    stop_attaching.store(true, std::sync::atomic::Ordering::Relaxed);
    let attach_events = attacher.map(|t| t.join().unwrap_or(0));
    drop(sandbox);
    let exit_ok = status.is_some_and(|s| s.success());
    let mut error = match status {
        None => Some(format!("deltactl did not end within {timeout:?}: killed")),
        Some(s) if !s.success() => Some(format!(
            "deltactl exited with {s}: {}",
            tail(&stderr_path, 12)
        )),
        Some(_) => None,
    };
    let figures = match read_figures(out_dir) {
        Ok(f) => Some(f),
        Err(e) => {
            error.get_or_insert_with(|| delta_rt_support::log::error_line(e.as_ref()));
            None
        }
    };
    let deltactl_faults = std::fs::read_to_string(&stdout_path)
        .ok()
        .and_then(|t| {
            let line = t
                .lines()
                .rev()
                .find(|l| l.trim_start().starts_with('{'))?
                .to_string();
            serde_json::from_str::<RunReport>(&line).ok()
        })
        .map(|r| r.faults)
        .unwrap_or_default();
    Ok(CellRun {
        deltactl_faults,
        attach_events,
        wake: wake.cli_name().into(),
        command,
        out_dir: out_dir.to_path_buf(),
        exit_ok,
        error,
        figures,
        wall_s,
    })
}

/// Observers that come and go while a cell runs: `deltactl status --watch` subscribers that
/// detach or are SIGKILLed, and now and then a `delta-logger` stopped with SIGTERM or SIGKILL.
struct Observers {
    deltactl: PathBuf,
    config: PathBuf,
    ipc: Vec<String>,
    /// The attaching logger's command line: the cell's, logging to `log_dir`.
    logger: delta_logger::args::Args,
    log_dir: PathBuf,
    /// Seconds after the start; none attaches later (the cell is about to end).
    until: f64,
}

impl Observers {
    /// Attaches and detaches until `stop` or `until`; returns the number of events.
    fn run(&self, stop: &std::sync::atomic::AtomicBool) -> u64 {
        let started = Instant::now();
        let quiet = |d: Duration| {
            std::thread::sleep(d);
            !stop.load(std::sync::atomic::Ordering::Relaxed)
                && started.elapsed().as_secs_f64() < self.until
        };
        let mut events = 0;
        // The first second runs without observers (warm-up).
        if !quiet(Duration::from_secs(1)) {
            return 0;
        }
        let logger = self
            .deltactl
            .with_file_name(<delta_logger::args::Args as delta_service::ServiceArgs>::BINARY);
        let _ = std::fs::create_dir_all(&self.log_dir);
        for i in 0u64.. {
            let watcher = Command::new(&self.deltactl)
                .arg("--config")
                .arg(&self.config)
                .args(["status", "--watch", "0.05"])
                .args(&self.ipc)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn();
            let logging = (i % 4 == 0)
                .then(|| {
                    Command::new(&logger)
                        .args(delta_service::ServiceArgs::to_args(&self.logger))
                        .stdin(Stdio::null())
                        .stdout(Stdio::null())
                        .stderr(Stdio::null())
                        .spawn()
                        .ok()
                })
                .flatten();
            let go_on = quiet(Duration::from_millis(150 + 50 * (i % 5)));
            let signal = if i % 2 == 0 { "-KILL" } else { "-TERM" };
            for mut child in watcher.ok().into_iter().chain(logging) {
                let _ = Command::new("kill")
                    .arg(signal)
                    .arg(child.id().to_string())
                    .status();
                let _ = child.wait();
                events += 2;
            }
            if !go_on || !quiet(Duration::from_millis(100)) {
                break;
            }
        }
        events
    }
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// A process's summary as its own type; `who` names the process in the error.
pub fn read_summary<T: serde::de::DeserializeOwned>(path: &Path, who: &str) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{who} summary {}", path.display()))
}

/// The controller's and the simulated I/O's summaries of a run directory.
pub fn read_summaries(out_dir: &Path) -> Result<(delta_controller::Summary, delta_io::IoSummary)> {
    Ok((
        read_summary(&out_dir.join("delta-controller.json"), "controller")?,
        read_summary(&out_dir.join("delta-sim-io.json"), "sim-io")?,
    ))
}

/// Reads `delta-controller.json` and `delta-sim-io.json` of a run directory.
pub fn read_figures(out_dir: &Path) -> Result<CellFigures> {
    let (c, i) = read_summaries(out_dir)?;
    let mut f = figures_of(&c, &i);
    // A missing or unreadable trace only loses the gap analysis.
    f.gaps = Gaps::read(&out_dir.join("torque.csv")).ok().flatten();
    Ok(f)
}

/// The figures from the two summaries.
pub fn figures_of(c: &delta_controller::Summary, i: &delta_io::IoSummary) -> CellFigures {
    CellFigures {
        cycles: c.cycles,
        io_cycles: i.cycles,
        controller_fault: c.fault.clone(),
        controller_wake_us: c.wake_latency_us.into(),
        compute_us: c.compute_us.into(),
        publish_us: Some(c.publish_us.into()),
        state_to_torque_us: c.state_to_torque_us.into(),
        deadline_misses: c.deadline_misses,
        slack_min_us: Some(c.slack_min_us),
        controller_realtime_degraded: c.realtime_degraded,
        controller_allocations: Some(c.steady_state_allocations),
        io_wake_us: i.wake_latency_us.into(),
        io_overruns: i.overruns,
        late_torque_cycles: i.late_torque_cycles,
        watchdog_tripped: i.watchdog_tripped,
        watchdog_trips: Some(i.watchdog_trips),
        io_realtime_degraded: i.realtime_degraded,
        io_allocations: Some(i.steady_state_allocations),
        debug_build: c.debug_build || i.debug_build,
        gaps: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// The summaries as the processes write them, with the figures the bench reads.
    fn summaries() -> (serde_json::Value, serde_json::Value) {
        let lat = |p50: f64, p99: f64, max: f64| json!({"p50": p50, "p99": p99, "max": max});
        let hist = serde_json::to_value(delta_rt_support::Histogram::new().to_record()).unwrap();
        let c = json!({
            "controller": "ABF-NTSMC", "profile": "recommended", "clock": "realtime",
            "cycles": 20000, "rms_error_rad": [0.0, 0.0, 0.0], "max_error_rad": [0.0, 0.0, 0.0],
            "rms_torque_nm": [0.0, 0.0, 0.0], "deadline_misses": 3, "hold_cycles": 0,
            "rejected_states": 0, "rejected_chunks": 0, "refused_streams": 0, "handovers": 0,
            "freezes": 0, "frozen_cycles": 0,
            "wake_latency_us": lat(50.0, 300.0, 9000.0),
            "compute_us": lat(6.0, 20.0, 400.0),
            "publish_us": lat(1.0, 2.0, 3.0),
            "state_to_torque_us": lat(55.0, 310.0, 9100.0),
            "slack_min_us": -120.5, "steady_state_allocations": 0, "counted_cycles": 19000,
            "connection_failures": 0, "longest_connection_update_us": 0.0, "skipped_cycles": 0,
            "realtime_degraded": false, "debug_build": false, "machine_verdict": "ok",
            "machine_issues": [], "fault": null,
            "steady_state_histograms": {
                "warm_up_cycles": 1000, "wake_latency": hist, "compute": hist,
                "publish": hist, "state_to_torque": hist
            }
        });
        let i = json!({
            "clock": "realtime", "cycles": 20000, "overruns": 4, "late_torque_cycles": 9,
            "rejected_torques": 0, "watchdog_tripped": false, "watchdog_trips": 0,
            "resets": 0, "resets_refused": 0,
            "wake_latency_us": lat(30.0, 280.0, 100000.0),
            "steady_state_allocations": 0, "counted_cycles": 19000, "connection_failures": 0,
            "longest_connection_update_us": 0.0, "realtime_degraded": false,
            "debug_build": false, "fault": null, "fault_cleared": false,
            "steady_state_histograms": {
                "warm_up_cycles": 1000, "from_ns": 1, "until_ns": 2, "wake_latency": hist
            },
            "logger_waits": 0, "logger_wait_s": 0.0, "loggers_dropped": 0
        });
        (c, i)
    }

    #[test]
    fn reads_the_summaries() {
        let (c, i) = summaries();
        let c: delta_controller::Summary = serde_json::from_value(c).unwrap();
        let i: delta_io::IoSummary = serde_json::from_value(i).unwrap();
        let f = figures_of(&c, &i);
        assert_eq!(f.cycles, 20000);
        assert_eq!(f.deadline_misses, 3);
        assert_eq!(f.state_to_torque_us.p50, 55.0);
        assert_eq!(f.io_wake_us.p99, 280.0);
        assert_eq!((f.io_overruns, f.late_torque_cycles), (4, 9));
        assert!(!f.controller_realtime_degraded && !f.debug_build);
        assert_eq!(
            (f.io_cycles, f.controller_fault.clone(), f.watchdog_trips),
            (20000, None, Some(0))
        );
    }

    #[test]
    fn gaps_are_found_and_measured() {
        let mut cycles: Vec<u64> = (0..100).collect();
        cycles.retain(|k| !(20..32).contains(k) && *k != 50 && !(70..81).contains(k));
        let g = Gaps::of(&cycles).unwrap();
        assert_eq!((g.first_cycle, g.last_cycle), (0, 99));
        assert_eq!((g.missing, g.gaps, g.longest), (12 + 1 + 11, 3, 12));
        assert_eq!(g.long_gaps, vec![(20, 12), (70, 11)]);
        assert_eq!(g.long_gap_spacing(), vec![50]);
        assert_eq!(Gaps::of(&[]), None);
    }

    #[test]
    fn a_missing_figure_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("rt-bench-summaries-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (mut c, i) = summaries();
        c.as_object_mut().unwrap().remove("wake_latency_us");
        std::fs::write(dir.join("delta-controller.json"), c.to_string()).unwrap();
        std::fs::write(dir.join("delta-sim-io.json"), i.to_string()).unwrap();
        let e = read_figures(&dir).unwrap_err();
        let line = delta_rt_support::log::error_line(e.as_ref());
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            line.contains("controller summary") && line.contains("wake_latency_us"),
            "{line}"
        );
    }
}
