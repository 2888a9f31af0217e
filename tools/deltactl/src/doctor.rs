//! `deltactl doctor`: does this machine fit the cell? The checks of `delta-doctor`, then the
//! wake-up latency probe on the controller's core; a table or `--json`; exit code 0 fit,
//! 1 degraded, 2 unfit.

use anyhow::{Result, bail};
use clap::Args;
use delta_doctor::{Check, LatencyOptions, Report, SystemView, Target, Verdict, checks, latency};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct DoctorArgs {
    /// One JSON object: `verdict`, `exit_code` and a `checks` array with one entry per check.
    #[arg(long)]
    json: bool,
    /// Skip the wake-up latency probe (it runs a SCHED_FIFO thread on the controller's core).
    #[arg(long)]
    no_latency: bool,
    /// How long the latency probe runs [s]; 0.1..60.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 5.0,
        allow_negative_numbers = true
    )]
    latency_duration: f64,
    /// The EtherCAT NIC to check (the cell config has none yet); without it the NIC checks
    /// report "not configured".
    #[arg(long, value_name = "IF")]
    interface: Option<String>,
    /// The user the cell's services run as (owner of the iceoryx2 root path); default: the user
    /// running deltactl.
    #[arg(long, value_name = "NAME")]
    user: Option<String>,
    /// Read /proc, /sys and /dev below DIR instead of / (fixture trees in tests).
    #[arg(long, value_name = "DIR", hide = true)]
    root: Option<PathBuf>,
}

/// `deltactl doctor --json`.
#[derive(Serialize)]
struct DoctorReport<'a> {
    verdict: Verdict,
    exit_code: u8,
    config: &'a Path,
    cell: &'a str,
    /// The process the limits and capabilities were read from.
    checked_as: String,
    service_user: Option<&'a str>,
    checks: &'a [Check],
}

pub fn run(config_path: &Path, args: &DoctorArgs) -> Result<ExitCode> {
    let config = delta_config::CellConfig::load(config_path)?;
    let (lo, hi) = latency::DURATION_RANGE_S;
    let duration_ok =
        args.latency_duration.is_finite() && (lo..=hi).contains(&args.latency_duration);
    if !args.no_latency && !duration_ok {
        bail!(
            "--latency-duration {}: allowed {lo} <= duration <= {hi} s (or --no-latency)",
            args.latency_duration
        );
    }
    let view = match &args.root {
        Some(root) => SystemView::new(root, Box::new(delta_doctor::HostProbe)),
        None => SystemView::host(),
    };
    let mut target = Target::from_config(&config);
    target.service_user = args.user.clone();
    target.interface = args.interface.clone();

    let mut report = delta_doctor::run_fast_checks(&view, &target);
    report.push(latency_check(&view, &target, args));

    let probe = view.probe();
    let uid = probe.effective_uid();
    let checked_as = match probe.user_by_uid(uid) {
        Ok(Some(u)) => format!("uid {uid} ({})", u.name),
        _ => format!("uid {uid}"),
    };
    if args.json {
        let doc = DoctorReport {
            verdict: report.verdict,
            exit_code: report.verdict.exit_code(),
            config: config_path,
            cell: &config.cell.name,
            checked_as,
            service_user: args.user.as_deref(),
            checks: &report.checks,
        };
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print_table(&report, config_path, &config.cell.name, &checked_as, args);
    }
    Ok(ExitCode::from(report.verdict.exit_code()))
}

fn latency_check(view: &SystemView, target: &Target, args: &DoctorArgs) -> Check {
    if args.no_latency {
        return latency::skipped("--no-latency");
    }
    let core = target.controller.core;
    if let Some(pid) = checks::running_process(view, "delta-controller") {
        return latency::skipped(&format!(
            "delta-controller (pid {pid}) is running; the probe would compete with it for core \
             {core}: stop the cell first, or pass --no-latency"
        ));
    }
    let opts = LatencyOptions {
        core,
        fifo_priority: target.controller.fifo_priority,
        period: Duration::from_secs_f64(target.control_period_s),
        duration: Duration::from_secs_f64(args.latency_duration),
    };
    eprintln!(
        "deltactl doctor: measuring wake-up latency on core {core} for {} s (--no-latency skips it)",
        args.latency_duration
    );
    match latency::measure(&opts) {
        Ok(m) => latency::check(&m),
        Err(e) => latency::failed(&e),
    }
}

fn label(v: Verdict) -> &'static str {
    match v {
        Verdict::Ok => "ok",
        Verdict::Degraded => "DEGRADED",
        Verdict::Unfit => "UNFIT",
    }
}

fn print_table(report: &Report, config: &Path, cell: &str, checked_as: &str, args: &DoctorArgs) {
    println!(
        "deltactl doctor: cell {cell}, config {}, limits and capabilities of this process ({checked_as}){}",
        config.display(),
        args.user
            .as_deref()
            .map(|u| format!(", service user {u}"))
            .unwrap_or_default()
    );
    println!();
    let width = report
        .checks
        .iter()
        .map(|c| c.name.len())
        .max()
        .unwrap_or(0);
    for c in &report.checks {
        println!(
            "  {:<8}  {:<width$}  {}",
            label(c.verdict),
            c.name,
            c.measured
        );
        if c.verdict != Verdict::Ok {
            let pad = " ".repeat(width + 12);
            println!("{pad}expected: {}", c.expected);
            if let Some(fix) = &c.fix {
                println!("{pad}fix: {fix}");
            }
        }
    }
    if let Some(bins) = report.get(latency::NAME).and_then(|c| c.histogram.as_ref()) {
        let total: u64 = bins.iter().map(|b| b.count).sum();
        let top = bins.iter().map(|b| b.count).max().unwrap_or(0).max(1);
        println!();
        println!("  wake-up latency histogram ({total} wake-ups):");
        for b in bins {
            let range = match b.hi_us {
                Some(hi) => format!("{:>6} - {:>6} µs", b.lo_us, hi),
                None => format!("{:>6} µs and more", b.lo_us),
            };
            // A logarithmic bar, so the tail stays visible next to the bulk.
            let bar = if b.count == 0 {
                0
            } else {
                1 + ((b.count as f64).ln() / (top as f64).ln().max(1.0) * 39.0) as usize
            };
            println!("    {range:<20} {:>9}  {}", b.count, "#".repeat(bar));
        }
    }
    println!();
    let not_ok = report.not_ok();
    if not_ok.is_empty() {
        println!("verdict: ok (exit 0): this machine fits the cell");
    } else {
        println!(
            "verdict: {} (exit {}): {}",
            label(report.verdict),
            report.verdict.exit_code(),
            not_ok.join(", ")
        );
    }
    if args.interface.is_none() {
        println!(
            "note: no --interface: the EtherCAT NIC is not checked (the cell config has no NIC yet)"
        );
    }
}
