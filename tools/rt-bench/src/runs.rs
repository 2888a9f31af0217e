//! What each subcommand runs, once its arguments have been checked: the set-up both latency
//! measurements share, `before-after`, `interleave`, `kill-campaign`, `summarize` and the hidden
//! ping-pong `role`.

use crate::floor::FloorThread;
use crate::report::{Params, Report};
use crate::{
    BeforeAfterArgs, Files, InterleaveArgs, KillCampaignArgs, PingPongArgs, RoleArgs,
    SummarizeArgs, cache_line, cell, check_before_after, check_interleave, floor, interleave, kill,
    machine, pingpong, report, stats,
};
use anyhow::{Context, Result, bail};
use delta_service::WARM_UP_CYCLES;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Round trips of the cache-line measurement at most (a fraction of a second on any machine).
const CACHE_LINE_ROUND_TRIPS: u64 = 100_000;

fn unix_now_s() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

pub(crate) fn kill_campaign(a: &KillCampaignArgs) -> Result<()> {
    if a.rounds == 0 {
        bail!("--rounds 0: allowed at least 1");
    }
    let spec = kill::CampaignSpec {
        rounds_per_process: a.rounds,
        duration_s: a.duration,
        seed: a.seed,
        config: a.files.config(),
        out_dir: a.files.out_dir("kill-campaign", unix_now_s()),
    };
    let rounds = kill::run(&spec)?;
    let md = kill::markdown(&rounds, &spec);
    print!("{md}");
    if let Some(p) = &a.files.md_out {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &a.files.json_out {
        std::fs::write(p, serde_json::to_string_pretty(&rounds)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

pub(crate) fn run_role(a: &RoleArgs) -> Result<()> {
    let spec = pingpong::RoleSpec {
        role: a.role,
        core: a.core,
        fifo_priority: a.priority,
        root: a.root.clone(),
        prefix: a.prefix.clone(),
        round_trips: a.round_trips,
        warm_up: a.warm_up,
        budget: Duration::from_secs_f64(a.budget_s),
        result: a.result.clone(),
    };
    pingpong::run_role(&spec)
}

pub(crate) fn summarize(a: &SummarizeArgs) -> Result<()> {
    let texts: Vec<(PathBuf, serde_json::Value)> = a
        .reports
        .iter()
        .map(|p| {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let v =
                serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
            Ok((p.clone(), v))
        })
        .collect::<Result<_>>()?;
    let interleaved = texts
        .iter()
        .filter(|(_, v)| v.get("windows").is_some())
        .count();
    if interleaved > 0 && interleaved < texts.len() {
        bail!(
            "summarize: give either interleaved reports (interleave) or plain ones (before-after), \
             not both"
        );
    }
    let md = if interleaved > 0 {
        spread_and_sections(
            texts,
            interleave::markdown_spread,
            |r: &interleave::InterleavedReport, i| {
                r.markdown(&format!("Interleaved run {i} in detail"))
            },
        )?
    } else {
        spread_and_sections(texts, report::markdown_spread, |r: &Report, i| {
            r.markdown(&format!("Run {i} in detail"))
        })?
    };
    print!("{md}");
    if let Some(p) = &a.md_out {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// The reports `texts` read as `R`: their spread table, then each run's section (numbered from 1).
fn spread_and_sections<R: serde::de::DeserializeOwned>(
    texts: Vec<(PathBuf, serde_json::Value)>,
    spread: fn(&[R]) -> String,
    section: impl Fn(&R, usize) -> String,
) -> Result<String> {
    let runs: Vec<R> = texts
        .into_iter()
        .map(|(p, v)| serde_json::from_value(v).with_context(|| format!("parsing {}", p.display())))
        .collect::<Result<_>>()?;
    let mut md = spread(&runs);
    for (i, r) in runs.iter().enumerate() {
        md.push('\n');
        md.push_str(&section(r, i + 1));
    }
    Ok(md)
}

/// What both latency measurements set up first.
struct Setup {
    started: Instant,
    started_unix_s: u64,
    config_path: PathBuf,
    config: delta_config::CellConfig,
    out_dir: PathBuf,
    exe: PathBuf,
    machine: machine::Machine,
}

impl Setup {
    /// After the arguments were checked.
    fn new(files: &Files) -> Result<Setup> {
        let started = Instant::now();
        let started_unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)?
            .as_secs();
        let config_path = files.config();
        let config = delta_config::CellConfig::load(&config_path)?;
        if delta_rt_support::warn_if_debug_build("delta-rt-bench") {
            eprintln!("delta-rt-bench: DEBUG BUILD: the figures mean nothing; use --release");
        }
        let out_dir = files.out_dir("rt-bench", started_unix_s);
        std::fs::create_dir_all(&out_dir)
            .with_context(|| format!("creating {}", out_dir.display()))?;
        let exe = std::env::current_exe().context("locating this executable")?;
        eprintln!("delta-rt-bench: probing the machine (1 s of load sampling)");
        let machine = machine::Machine::probe();
        eprintln!("delta-rt-bench: {}", machine.one_line());
        Ok(Setup {
            started,
            started_unix_s,
            config_path,
            config,
            out_dir,
            exe,
            machine,
        })
    }

    /// The raw iceoryx2 ping-pong (unless `--no-pingpong`), ping on the I/O core and pong on
    /// the controller's, at their priorities; its load goes into `load`. After a ping-pong that
    /// ran, the cache-line round trip between the same two cores goes into its result.
    fn pingpong(
        &self,
        a: &PingPongArgs,
        load: &mut Vec<machine::PhaseLoad>,
    ) -> (Option<pingpong::PingPong>, Option<String>) {
        if a.no_pingpong {
            return (None, None);
        }
        eprintln!(
            "delta-rt-bench: raw iceoryx2 ping-pong, {} round trips after {} warm-up",
            a.round_trips, a.warm_up
        );
        let (ctrl, io) = (
            self.config.runtime.controller.placement,
            self.config.runtime.io.placement,
        );
        let placement = pingpong::Placement {
            ping_core: io.core,
            ping_priority: io.fifo_priority,
            pong_core: ctrl.core,
            pong_priority: ctrl.fifo_priority,
        };
        let meter = machine::CpuMeter::start("ping-pong");
        let r = pingpong::run(
            &self.exe,
            &placement,
            a.round_trips,
            a.warm_up,
            Duration::from_secs_f64(a.pingpong_timeout),
            &self.out_dir,
            "p",
        );
        load.push(meter.stop(self.machine.nproc));
        match r {
            Ok(mut p) => {
                let round_trips = a.round_trips.min(CACHE_LINE_ROUND_TRIPS);
                let thread = |placement: delta_config::RealtimePlacement| FloorThread {
                    core: placement.core,
                    fifo_priority: placement.fifo_priority,
                };
                let measured = cache_line::measure(
                    thread(io),
                    thread(ctrl),
                    round_trips,
                    round_trips / 10,
                    Duration::from_secs_f64(a.pingpong_timeout),
                );
                match measured {
                    Ok(line) => p.cache_line = Some(line),
                    Err(e) => {
                        let e = delta_rt_support::log::error_line(e.as_ref());
                        eprintln!("delta-rt-bench: cache-line round trip failed: {e}");
                        p.cache_line_error = Some(e);
                    }
                }
                (Some(p), None)
            }
            Err(e) => {
                eprintln!(
                    "delta-rt-bench: ping-pong failed: {}",
                    delta_rt_support::log::error_line(e.as_ref())
                );
                (None, Some(delta_rt_support::log::error_line(e.as_ref())))
            }
        }
    }

    /// Writes the JSON and Markdown reports (`--json-out`, `--md-out`, else into the out dir).
    fn write_reports(
        &self,
        files: &Files,
        json: &impl serde::Serialize,
        markdown: &str,
    ) -> Result<()> {
        let json_path = files
            .json_out
            .clone()
            .unwrap_or_else(|| self.out_dir.join("rt-bench.json"));
        write(&json_path, &serde_json::to_string_pretty(json)?)?;
        let md_path = files
            .md_out
            .clone()
            .unwrap_or_else(|| self.out_dir.join("rt-bench.md"));
        write(&md_path, markdown)?;
        eprintln!(
            "delta-rt-bench: report in {} and {}",
            json_path.display(),
            md_path.display()
        );
        Ok(())
    }
}

pub(crate) fn interleaved(a: &InterleaveArgs) -> Result<()> {
    check_interleave(a)?;
    let setup = Setup::new(&a.files)?;
    let (config_path, config) = (&setup.config_path, &setup.config);
    let ctrl = config.runtime.controller.placement;
    let io = config.runtime.io.placement;
    if a.probe_priority <= ctrl.fifo_priority.max(io.fifo_priority) {
        eprintln!(
            "delta-rt-bench: warning: probe priority {} is not above the cell's ({} / {}): the \
             probes then wait for the cell and measure it, not the machine",
            a.probe_priority, ctrl.fifo_priority, io.fifo_priority
        );
    }
    let deltactl = cell::find_deltactl()?;
    let mut load = Vec::new();
    let (pingpong, pingpong_error) = setup.pingpong(&a.pingpong, &mut load);

    let mut probes = vec![FloorThread {
        core: ctrl.core,
        fifo_priority: a.probe_priority,
    }];
    if io.core != ctrl.core {
        probes.push(FloorThread {
            core: io.core,
            fifo_priority: a.probe_priority,
        });
    }
    let probe_period_us = a.probe_period_us.unwrap_or(1e6 / a.cell.rate + 7.0);
    let warm_up_s = WARM_UP_CYCLES as f64 / a.cell.rate;
    let locked = delta_rt_support::lock_all();
    let memory_locked = match &locked {
        Ok(()) => "yes (mlockall MCL_CURRENT|MCL_FUTURE)".to_string(),
        Err(e) => format!("no: {e}"),
    };
    let spec = interleave::Spec {
        cell: cell::CellSpec {
            deltactl: &deltactl,
            config: config_path,
            controller: a.cell.controller,
            rate_hz: a.cell.rate,
            duration_s: a.window,
        },
        rounds: a.rounds,
        wake_modes: a.cell.wake.clone(),
        probes,
        probe_period: Duration::from_secs_f64(probe_period_us / 1e6),
        warm_up_s,
        out_dir: &setup.out_dir,
        nproc: setup.machine.nproc,
        started: setup.started,
    };
    let result = interleave::run(&spec);
    if locked.is_ok() {
        let _ = delta_rt_support::unlock_all();
    }
    let interleave::Measured {
        windows,
        material,
        load: window_load,
        probe_rt,
    } = result?;
    load.extend(window_load);
    let params = interleave::Params {
        config: config_path.clone(),
        rate_hz: a.cell.rate,
        window_s: a.window,
        rounds: a.rounds,
        warm_up_s,
        controller: a.cell.controller.cli_name().to_string(),
        controller_core: ctrl.core,
        controller_priority: ctrl.fifo_priority,
        io_core: io.core,
        io_priority: io.fifo_priority,
        probe_priority: a.probe_priority,
        probe_period_us,
        wake_modes: a
            .cell
            .wake
            .iter()
            .map(|w| w.cli_name().to_string())
            .collect(),
        spin_lead_us: config.runtime.controller.spin_lead_us,
        resamples: interleave::RESAMPLES,
    };
    let interleave::Pooled {
        floor_us,
        floor_drift_p99_us,
        modes,
    } = interleave::evaluate(&params, &windows, &material, pingpong.as_ref());
    let report = interleave::InterleavedReport {
        bench_version: env!("CARGO_PKG_VERSION").into(),
        started_unix_s: setup.started_unix_s,
        command: command_line(),
        source_revision: machine::source_revision(),
        out_dir: setup.out_dir.clone(),
        machine: setup.machine.clone(),
        params,
        memory_locked,
        probe_rt,
        pingpong,
        pingpong_error,
        floor_us,
        floor_drift_p99_us,
        windows,
        modes,
        load,
        loadavg_at_end: machine::loadavg(),
        wall_s: setup.started.elapsed().as_secs_f64(),
    };
    print!("{}", report.text());
    setup.write_reports(&a.files, &report, &report.markdown("One interleaved run"))
}

pub(crate) fn before_after(a: &BeforeAfterArgs) -> Result<()> {
    check_before_after(a)?;
    let setup = Setup::new(&a.files)?;
    let (config_path, config) = (&setup.config_path, &setup.config);
    let ctrl = config.runtime.controller.placement;
    let io = config.runtime.io.placement;
    let out_dir = &setup.out_dir;
    let deltactl = if a.cell.wake.is_empty() {
        None
    } else {
        Some(cell::find_deltactl()?)
    };

    let mut threads = vec![FloorThread {
        core: ctrl.core,
        fifo_priority: ctrl.fifo_priority,
    }];
    if io.core != ctrl.core {
        threads.push(FloorThread {
            core: io.core,
            fifo_priority: io.fifo_priority,
        });
    }
    let duration = Duration::from_secs_f64(a.duration);
    // Memory is locked process-wide only while a floor phase runs: the children spawned later
    // lock their own.
    let floor_phase = |label: &str| -> Result<(Vec<(floor::FloorCore, stats::Recorder)>, String)> {
        eprintln!(
            "delta-rt-bench: machine floor {label}: {} thread(s), {} Hz, {} s",
            threads.len(),
            a.cell.rate,
            a.duration
        );
        let locked = delta_rt_support::lock_all();
        let r = floor::measure(&threads, a.cell.rate, duration);
        let status = match &locked {
            Ok(()) => {
                let _ = delta_rt_support::unlock_all();
                "yes (mlockall MCL_CURRENT|MCL_FUTURE)".to_string()
            }
            Err(e) => format!("no: {e}"),
        };
        Ok((r?, status))
    };
    let nproc = setup.machine.nproc;
    let mut load = Vec::new();
    let meter = machine::CpuMeter::start("floor before");
    let (before, memory_locked) = floor_phase("before the cells")?;
    load.push(meter.stop(nproc));

    let (pingpong, pingpong_error) = setup.pingpong(&a.pingpong, &mut load);

    let mut cells = Vec::new();
    if let Some(deltactl) = &deltactl {
        let spec = cell::CellSpec {
            deltactl,
            config: config_path,
            controller: a.cell.controller,
            rate_hz: a.cell.rate,
            duration_s: a.duration,
        };
        for w in &a.cell.wake {
            eprintln!(
                "delta-rt-bench: the cell, --wake {}, {} s at {} Hz",
                w.cli_name(),
                a.duration,
                a.cell.rate
            );
            for attach in [false, true].into_iter().filter(|&x| !x || a.attach) {
                let name = match attach {
                    false => format!("cell-{}", w.cli_name()),
                    true => format!("cell-{}-attach", w.cli_name()),
                };
                let tag = format!("{}{}", &w.cli_name()[..1], if attach { "a" } else { "" });
                let meter = machine::CpuMeter::start(&format!(
                    "cell --wake {}{}",
                    w.cli_name(),
                    if attach { " with observers" } else { "" }
                ));
                let run = cell::run(&spec, *w, &out_dir.join(name), &tag, attach)?;
                load.push(meter.stop(nproc));
                if let Some(e) = &run.error {
                    eprintln!("delta-rt-bench: cell --wake {}: {e}", w.cli_name());
                }
                cells.push(run);
            }
        }
    }

    let after = if a.no_floor_after {
        Vec::new()
    } else {
        let meter = machine::CpuMeter::start("floor after");
        let r = floor_phase("after the cells")?.0;
        load.push(meter.stop(nproc));
        r
    };
    let floor = report::merge_floor(&before, &after);
    let targets = report::evaluate(&floor, pingpong.as_ref(), &cells, ctrl.core, io.core);
    let report = Report {
        bench_version: env!("CARGO_PKG_VERSION").into(),
        started_unix_s: setup.started_unix_s,
        command: command_line(),
        source_revision: machine::source_revision(),
        out_dir: out_dir.clone(),
        machine: setup.machine.clone(),
        params: Params {
            config: config_path.clone(),
            rate_hz: a.cell.rate,
            duration_s: a.duration,
            round_trips: a.pingpong.round_trips,
            warm_up: a.pingpong.warm_up,
            controller: a.cell.controller.cli_name().to_string(),
            controller_core: ctrl.core,
            controller_priority: ctrl.fifo_priority,
            io_core: io.core,
            io_priority: io.fifo_priority,
            wake_modes: a
                .cell
                .wake
                .iter()
                .map(|w| w.cli_name().to_string())
                .collect(),
            spin_lead_us: config.runtime.controller.spin_lead_us,
            floor_after: !a.no_floor_after,
        },
        memory_locked,
        floor_before: before.into_iter().map(|(f, _)| f).collect(),
        floor_after: after.into_iter().map(|(f, _)| f).collect(),
        floor,
        pingpong,
        pingpong_error,
        cells,
        targets,
        load,
        loadavg_at_end: machine::loadavg(),
        wall_s: setup.started.elapsed().as_secs_f64(),
    };
    print!("{}", report.text());
    setup.write_reports(&a.files, &report, &report.markdown("One run"))
}

fn write(path: &Path, text: &str) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// This process's command line, as run (program name without its directory).
fn command_line() -> String {
    let mut args = std::env::args();
    let prog = args
        .next()
        .map(|p| {
            Path::new(&p)
                .file_name()
                .map_or(p.clone(), |n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "delta-rt-bench".into());
    std::iter::once(prog)
        .chain(args)
        .collect::<Vec<_>>()
        .join(" ")
}
