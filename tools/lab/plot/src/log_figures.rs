//! `delta-lab plot FILE.mcap [FILE.mcap ...] [--out DIR]` (what `deltactl plot` runs): PNG figures
//! of a `delta-logger` run.
//!
//! Reads the file, or all the files of a rotated log, linearly with the logger's reader
//! ([`delta_logger::read`], the one `deltactl export` uses: a file whose logger was killed is read
//! up to its last complete chunk), decodes each message of the cell's channels into its typed
//! sample through the samples' one JSON definition ([`delta_logger::decode`]; a message that does
//! not decode stops the plot, naming the file, topic, message and field) and draws:
//!
//! * `joints.png`: per joint the measured angle q (`io/state`) over the reference q_ref
//!   (`ctrl/status` `reference.q`), and the tracking error e = q - q_ref (`ctrl/status` `error`,
//!   [`delta_protocol::ControllerStatus::ERROR_DEFINITION`]);
//! * `torque.png`: per joint the commanded torque (`ctrl/torque` `tau`);
//! * `sliding.png`: per joint the law's sliding variable, and the adaptive estimates B̂0 and B̂1
//!   (`ctrl/status`; zero for the laws without them);
//! * `timing.png`: histograms of the controller's wake latency and compute time, and of its slack
//!   (`ctrl/status`), with the deadline misses in the caption.
//!
//! Time on the x axes is the cycle times the bus period (`io/status` `bus_period_ns`; the sample
//! stamps when the file has no I/O status), so a lockstep run is drawn on the simulated time
//! axis it computed, not on the wall time it happened to take. Only the first producer epoch of
//! each channel is drawn (a restarted process starts its cycles anew); the others are counted and
//! reported. Long signals are reduced to a min/max envelope per horizontal pixel bucket, which
//! keeps every extreme.

use crate::figure::{self, Area, FONT, JOINT_COLORS, Line, PanelStyle, register_font};
use anyhow::{Context, Result, bail};
use clap::Args;
use delta_logger::decode::{Decoded, decode};
use delta_logger::json::Channel;
use delta_protocol::ControllerMode;
use delta_protocol::json::JsonSample;
use delta_protocol::registry::{CTRL_STATUS, CTRL_TORQUE, IO_STATE};
use plotters::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Size of every figure [px].
pub const FIGURE_SIZE: (u32, u32) = (1600, 1200);
/// The figures `plot` writes, in this order.
pub const FIGURES: [&str; 4] = ["joints.png", "torque.png", "sliding.png", "timing.png"];
/// Bins of each timing histogram.
const HISTOGRAM_BINS: usize = 60;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// The MCAP file written by delta-logger (finalised, or cut short by a crash); for a rotated
    /// log, all its files.
    #[arg(required = true, num_args = 1.., value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Directory for the PNG files (created if missing; default: the first file's directory).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

pub fn run(args: &PlotArgs) -> Result<ExitCode> {
    let out = match &args.out {
        Some(d) => d.clone(),
        None => args.files[0]
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
    };
    let report = plot(&args.files, &out)?;
    for f in &report.figures {
        println!("{}", f.display());
    }
    println!(
        "plotted {} controller statuses, {} joint states and {} torque commands from {} file(s)",
        report.statuses,
        report.states,
        report.torques,
        args.files.len()
    );
    for (topic, n) in &report.other_epochs {
        eprintln!(
            "deltactl plot: {topic}: {n} messages of a later producer epoch (a restarted process) \
             not drawn"
        );
    }
    for (file, why) in &report.truncated {
        eprintln!(
            "deltactl plot: {} is not finalised ({why}): plotted up to its last complete chunk",
            file.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// What one `plot` wrote.
#[derive(Debug)]
pub struct PlotReport {
    pub figures: Vec<PathBuf>,
    /// Per topic, messages of producer epochs other than the first (not drawn).
    pub other_epochs: BTreeMap<String, u64>,
    /// The files that ended early (no footer), and why.
    pub truncated: Vec<(PathBuf, String)>,
    /// Messages drawn: `ctrl/status`, `io/state`, `ctrl/torque`.
    pub statuses: usize,
    pub states: usize,
    pub torques: usize,
}

/// The signals the figures need, read from the files of one run.
#[derive(Debug, Default)]
struct Log {
    /// `ctrl/status`: cycle, stamp, reference q, error, sliding, b0, b1, wake, compute, slack.
    status: Vec<StatusRow>,
    /// `io/state`: cycle, stamp, q.
    state: Vec<(u64, u64, [f64; 3])>,
    /// `ctrl/torque`: cycle, stamp, tau.
    torque: Vec<(u64, u64, [f64; 3])>,
    bus_period_ns: Option<u64>,
    deadline_misses: u64,
    law: Option<String>,
    cell: Option<String>,
    /// The first producer epoch of each channel: the one drawn.
    epochs: HashMap<Channel, u64>,
    other_epochs: BTreeMap<String, u64>,
    truncated: Vec<(PathBuf, String)>,
}

#[derive(Debug, Clone, Copy)]
struct StatusRow {
    cycle: u64,
    stamp_ns: u64,
    q_d: [f64; 3],
    error: [f64; 3],
    sliding: [f64; 3],
    b0: f64,
    b1: f64,
    wake_ns: u64,
    compute_ns: u64,
    slack_ns: i64,
    /// Whether the controller was tracking a reference (not `Starting`, whose reference is zero).
    referenced: bool,
}

/// Reads the channels the figures need from `file` into `log`. Each message of them is decoded
/// into its sample through the samples' JSON definition ([`delta_logger::decode`]); one that does
/// not decode stops the plot with the decode error (the field, its value and what is allowed) and
/// the message's place in the file.
fn read(file: &Path, log: &mut Log) -> Result<()> {
    let reader = delta_logger::read::read_messages(file)?;
    for message in reader {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                log.truncated.push((file.to_path_buf(), e.to_string()));
                break;
            }
        };
        let ch = &message.channel;
        let Some((cell, channel)) = Channel::of_topic(&ch.topic) else {
            continue;
        };
        let drawn = [
            Channel::CtrlStatus,
            Channel::IoState,
            Channel::CtrlTorque,
            Channel::IoStatus,
        ];
        if !drawn.contains(&channel) || ch.message_encoding != "json" {
            continue;
        }
        if log.cell.as_deref().is_some_and(|c| c != cell) {
            // A file holds one cell; a foreign topic is not drawn.
            continue;
        }
        let sample = decode(channel, &message.data).with_context(|| {
            format!(
                "{}: {} message {} (log time {})",
                file.display(),
                ch.topic,
                message.sequence,
                message.log_time
            )
        })?;
        let header = match &sample {
            Decoded::ControllerStatus(s) => s.header,
            Decoded::JointState(s) => s.header,
            Decoded::Torque(s) => s.header,
            Decoded::IoStatus(s) => s.header,
            Decoded::Setpoints(s) => s.header,
            Decoded::VisionItem(s) => s.header,
            Decoded::CameraStatus(s) => s.header,
        };
        match log.epochs.get(&channel) {
            None => {
                log.epochs.insert(channel, header.epoch);
            }
            Some(&first) if first != header.epoch => {
                *log.other_epochs.entry(ch.topic.clone()).or_default() += 1;
                continue;
            }
            Some(_) => {}
        }
        log.cell.get_or_insert_with(|| cell.to_string());
        let (cycle, stamp) = (header.cycle, header.stamp_ns);
        match sample {
            Decoded::ControllerStatus(s) => {
                log.status.push(StatusRow {
                    cycle,
                    stamp_ns: stamp,
                    q_d: s.reference.q,
                    error: s.error,
                    sliding: s.sliding,
                    b0: s.b0,
                    b1: s.b1,
                    wake_ns: s.wake_latency_ns,
                    compute_ns: s.compute_ns,
                    slack_ns: s.slack_ns,
                    referenced: s.mode != ControllerMode::Starting as u8,
                });
                log.deadline_misses = log.deadline_misses.max(s.deadline_misses);
                // The law's name as the message states it (`unknown(<code>)` for a code this
                // build does not know).
                log.law.get_or_insert_with(|| s.to_json().law);
            }
            Decoded::JointState(s) => log.state.push((cycle, stamp, s.q)),
            Decoded::Torque(s) => log.torque.push((cycle, stamp, s.tau)),
            Decoded::IoStatus(s) => {
                if log.bus_period_ns.is_none() {
                    log.bus_period_ns = Some(s.bus_period_ns).filter(|&p| p > 0);
                }
            }
            Decoded::Setpoints(_) | Decoded::VisionItem(_) | Decoded::CameraStatus(_) => {}
        }
    }
    Ok(())
}

/// Reads `files` (one run: one file, or the files of a rotated log) and writes the figures into
/// `out`.
pub fn plot(files: &[PathBuf], out: &Path) -> Result<PlotReport> {
    let Some(first) = files.first() else {
        bail!("no MCAP file given");
    };
    let mut log = Log::default();
    for file in files {
        read(file, &mut log)?;
    }
    let named = if files.len() == 1 {
        first.display().to_string()
    } else {
        format!("{} (and {} more files)", first.display(), files.len() - 1)
    };
    let mut missing = Vec::new();
    if log.status.is_empty() {
        missing.push(format!(
            "{} (reference, error, sliding variable, estimates, timing)",
            CTRL_STATUS.leaf
        ));
    }
    if log.state.is_empty() {
        missing.push(format!("{} (measured joint angles)", IO_STATE.leaf));
    }
    if log.torque.is_empty() {
        missing.push(format!("{} (commanded torque)", CTRL_TORQUE.leaf));
    }
    if !missing.is_empty() {
        bail!(
            "{named} has no messages on {}: is it a delta-logger file of a cell that ran?",
            missing.join(", ")
        );
    }
    register_font()?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let clock = Clock::of(&log);
    let more = if files.len() > 1 {
        format!(" + {} files", files.len() - 1)
    } else {
        String::new()
    };
    let title = format!(
        "{}{more} — cell {}, {}",
        first
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        log.cell.as_deref().unwrap_or("?"),
        log.law.as_deref().unwrap_or("unknown law"),
    );
    let mut figures = Vec::new();
    for name in FIGURES {
        let path = out.join(name);
        let drawn = match name {
            "joints.png" => joints(&path, &title, &log, &clock),
            "torque.png" => torque(&path, &title, &log, &clock),
            "sliding.png" => sliding(&path, &title, &log, &clock),
            _ => timing(&path, &title, &log),
        };
        drawn.with_context(|| format!("drawing {}", path.display()))?;
        figures.push(path);
    }
    Ok(PlotReport {
        figures,
        statuses: log.status.len(),
        states: log.state.len(),
        torques: log.torque.len(),
        other_epochs: log.other_epochs,
        truncated: log.truncated,
    })
}

/// Cycle (or stamp) to seconds since the start of the file.
struct Clock {
    period_s: Option<f64>,
    first_cycle: u64,
    first_stamp: u64,
    x_desc: &'static str,
}

impl Clock {
    fn of(log: &Log) -> Clock {
        let first_cycle = log
            .status
            .iter()
            .map(|r| r.cycle)
            .chain(log.state.iter().map(|s| s.0))
            .chain(log.torque.iter().map(|s| s.0))
            .min()
            .unwrap_or(0);
        let first_stamp = log
            .status
            .iter()
            .map(|r| r.stamp_ns)
            .chain(log.state.iter().map(|s| s.1))
            .chain(log.torque.iter().map(|s| s.1))
            .min()
            .unwrap_or(0);
        let period_s = log.bus_period_ns.map(|p| p as f64 * 1e-9);
        Clock {
            period_s,
            first_cycle,
            first_stamp,
            x_desc: if period_s.is_some() {
                "t = cycle × bus period [s]"
            } else {
                "t (sample stamps) [s]"
            },
        }
    }

    fn t(&self, cycle: u64, stamp_ns: u64) -> f64 {
        match self.period_s {
            Some(p) => cycle.saturating_sub(self.first_cycle) as f64 * p,
            None => stamp_ns.saturating_sub(self.first_stamp) as f64 * 1e-9,
        }
    }
}

const REFERENCE: RGBColor = RGBColor(120, 120, 120);
const ESTIMATE: RGBColor = RGBColor(214, 39, 40);
/// The panels of every figure.
/// The title of joint `j`'s error panel: the error as the controller forms it.
fn error_title(j: usize) -> String {
    format!(
        "joint {}: error e = {}",
        j + 1,
        delta_protocol::ControllerStatus::ERROR_DEFINITION
    )
}

const PANEL: PanelStyle = PanelStyle {
    caption: 18,
    margin: 8,
    margin_right: 16,
    x_label_area: 40,
    y_label_area: 80,
    tick_label: 13,
    axis_desc: 14,
    legend_label: 13,
    legend_margin: 10,
};

/// The points (x, y) sorted by x, reduced to their [`figure::envelope`] over `buckets`;
/// non-finite values are dropped.
fn envelope(mut points: Vec<(f64, f64)>, buckets: usize) -> Vec<(f64, f64)> {
    points.retain(|(x, y)| x.is_finite() && y.is_finite());
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    figure::envelope(0..points.len(), buckets, |i| points[i])
}

fn range_of(values: impl Iterator<Item = f64>) -> Range<f64> {
    let Some((lo, hi)) = figure::finite_bounds(values) else {
        return -1.0..1.0;
    };
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.05 * span
    } else {
        (0.05 * lo.abs()).max(1e-9)
    };
    (lo - pad)..(hi + pad)
}

/// Tick labels for an axis over `range`: values within a millionth of the span of zero are 0.
fn ticker(range: &Range<f64>) -> impl Fn(&f64) -> String + use<> {
    let span = (range.end - range.start).abs();
    move |v: &f64| {
        if v.abs() < span * 1e-6 {
            "0".into()
        } else {
            tick(v)
        }
    }
}

fn tick(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let digits = if a >= 1.0 { 2 } else { 4 };
        let text = format!("{v:.digits$}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A line chart of `lines` over `x` on `area`.
/// One panel of lines (each reduced to its envelope at the panel's width), legend included.
pub fn panel(area: &Area, caption: &str, x_desc: &str, y_desc: &str, lines: &[Line]) -> Result<()> {
    let (w, _) = area.dim_in_pixel();
    let lines: Vec<Line> = lines
        .iter()
        .map(|l| Line {
            label: l.label.clone(),
            color: l.color,
            width: l.width,
            points: envelope(l.points.clone(), (w as usize).max(50)),
        })
        .collect();
    let x = range_of(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)));
    let y = range_of(lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)));
    let (x_fmt, y_fmt) = (ticker(&x), ticker(&y));
    let mut chart = PANEL.chart(area, caption).build_cartesian_2d(x, y)?;
    PANEL
        .mesh(&mut chart.configure_mesh())
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_labels(8)
        .y_labels(6)
        .draw()?;
    for line in &lines {
        let color = line.color;
        let style = color.stroke_width(line.width);
        let series = chart.draw_series(LineSeries::new(line.points.iter().copied(), style))?;
        if let Some(label) = &line.label {
            series.label(label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
        }
    }
    PANEL.legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// A blank figure of [`FIGURE_SIZE`] titled `what — title`.
pub fn root<'a>(file: &'a Path, title: &str, what: &str) -> Result<Area<'a>> {
    Ok(figure::blank(file, FIGURE_SIZE)?
        .margin(8, 4, 4, 4)
        .titled(&format!("{what} — {title}"), (FONT, 22))?)
}

fn joints(file: &Path, title: &str, log: &Log, clock: &Clock) -> Result<()> {
    let root = root(file, title, "Joint tracking and error")?;
    let areas = root.split_evenly((3, 2));
    for j in 0..3 {
        let q: Vec<(f64, f64)> = log
            .state
            .iter()
            .map(|&(k, s, q)| (clock.t(k, s), q[j]))
            .collect();
        let q_d: Vec<(f64, f64)> = log
            .status
            .iter()
            .filter(|r| r.referenced)
            .map(|r| (clock.t(r.cycle, r.stamp_ns), r.q_d[j]))
            .collect();
        panel(
            &areas[2 * j],
            &format!("joint {}: q and q_ref", j + 1),
            clock.x_desc,
            "angle [rad]",
            &[
                Line::new(REFERENCE, 3, q_d).labelled("q_ref (reference)"),
                Line::new(JOINT_COLORS[j], 1, q).labelled("q (measured)"),
            ],
        )?;
        let e: Vec<(f64, f64)> = log
            .status
            .iter()
            .filter(|r| r.referenced)
            .map(|r| (clock.t(r.cycle, r.stamp_ns), r.error[j]))
            .collect();
        panel(
            &areas[2 * j + 1],
            &error_title(j),
            clock.x_desc,
            "error [rad]",
            &[Line::new(JOINT_COLORS[j], 1, e).labelled(format!("e{}", j + 1))],
        )?;
    }
    root.present()?;
    Ok(())
}

fn torque(file: &Path, title: &str, log: &Log, clock: &Clock) -> Result<()> {
    let root = root(file, title, "Commanded torque")?;
    let areas = root.split_evenly((3, 1));
    for (j, area) in areas.iter().enumerate() {
        let tau: Vec<(f64, f64)> = log
            .torque
            .iter()
            .map(|&(k, s, t)| (clock.t(k, s), t[j]))
            .collect();
        panel(
            area,
            &format!("joint {}: torque τ", j + 1),
            clock.x_desc,
            "torque [N m]",
            &[Line::new(JOINT_COLORS[j], 1, tau).labelled(format!("τ{}", j + 1))],
        )?;
    }
    root.present()?;
    Ok(())
}

fn sliding(file: &Path, title: &str, log: &Log, clock: &Clock) -> Result<()> {
    let root = root(file, title, "Sliding variable and adaptive estimates")?;
    let (top, bottom) = root.split_vertically(FIGURE_SIZE.1 * 3 / 5);
    let s: Vec<Line> = (0..3)
        .map(|j| {
            Line::new(
                JOINT_COLORS[j],
                1,
                log.status
                    .iter()
                    .map(|r| (clock.t(r.cycle, r.stamp_ns), r.sliding[j]))
                    .collect(),
            )
            .labelled(format!("s{}", j + 1))
        })
        .collect();
    panel(
        &top,
        "sliding variable s (zero for PID and FOPID)",
        clock.x_desc,
        "s",
        &s,
    )?;
    let halves = bottom.split_evenly((1, 2));
    for (area, (name, unit, get)) in halves.iter().zip([
        (
            "B̂0",
            "B̂0 [N m]",
            (|r: &StatusRow| r.b0) as fn(&StatusRow) -> f64,
        ),
        ("B̂1", "B̂1", |r: &StatusRow| r.b1),
    ]) {
        panel(
            area,
            &format!("adaptive estimate {name} (ABF-NTSMC; zero otherwise)"),
            clock.x_desc,
            unit,
            &[Line::new(
                ESTIMATE,
                1,
                log.status
                    .iter()
                    .map(|r| (clock.t(r.cycle, r.stamp_ns), get(r)))
                    .collect(),
            )
            .labelled(name)],
        )?;
    }
    root.present()?;
    Ok(())
}

/// Counts of `values` in `bins` equal bins over their range: (bin start, bin end, count).
fn histogram(values: &[f64], bins: usize) -> Vec<(f64, f64, u64)> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let Some(lo) = finite.iter().copied().reduce(f64::min) else {
        return Vec::new();
    };
    let hi = finite.iter().copied().fold(lo, f64::max);
    let width = if hi > lo {
        (hi - lo) / bins as f64
    } else {
        1.0
    };
    let mut counts = vec![0u64; bins];
    for v in finite {
        let i = (((v - lo) / width) as usize).min(bins - 1);
        counts[i] += 1;
    }
    counts
        .into_iter()
        .enumerate()
        .map(|(i, c)| (lo + i as f64 * width, lo + (i + 1) as f64 * width, c))
        .collect()
}

/// p-quantile (0..=1) of `values`.
fn quantile(values: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i.min(v.len() - 1)]
}

fn histogram_panel(area: &Area, caption: &str, x_desc: &str, values: &[f64]) -> Result<()> {
    let bins = histogram(values, HISTOGRAM_BINS);
    let x = match (bins.first(), bins.last()) {
        (Some(a), Some(b)) => a.0..b.1,
        _ => 0.0..1.0,
    };
    let top = bins.iter().map(|b| b.2).max().unwrap_or(1).max(1);
    let caption = format!(
        "{caption}: p50 {} p99 {} max {} ({} cycles)",
        tick(&quantile(values, 0.5)),
        tick(&quantile(values, 0.99)),
        tick(&quantile(values, 1.0)),
        values.len()
    );
    let mut chart = PANEL
        .chart(area, &caption)
        .build_cartesian_2d(x, (0.5f64..(top as f64) * 2.0).log_scale())?;
    PANEL
        .mesh(&mut chart.configure_mesh())
        .x_desc(x_desc)
        .y_desc("cycles (log)")
        .x_label_formatter(&tick)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_labels(10)
        .draw()?;
    chart.draw_series(
        bins.iter()
            .filter(|b| b.2 > 0)
            .map(|&(a, b, c)| Rectangle::new([(a, 0.5), (b, c as f64)], JOINT_COLORS[0].filled())),
    )?;
    Ok(())
}

fn timing(file: &Path, title: &str, log: &Log) -> Result<()> {
    let root = root(
        file,
        title,
        &format!(
            "Controller cycle timing ({} deadline misses)",
            log.deadline_misses
        ),
    )?;
    let areas = root.split_evenly((3, 1));
    let us = |f: fn(&StatusRow) -> f64| -> Vec<f64> { log.status.iter().map(f).collect() };
    histogram_panel(
        &areas[0],
        "wake latency",
        "wake latency [µs]",
        &us(|r| r.wake_ns as f64 / 1e3),
    )?;
    histogram_panel(
        &areas[1],
        "compute time",
        "compute time [µs]",
        &us(|r| r.compute_ns as f64 / 1e3),
    )?;
    histogram_panel(
        &areas[2],
        "slack before the deadline (negative: a miss)",
        "slack [µs]",
        &us(|r| r.slack_ns as f64 / 1e3),
    )?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("deltactl-plot-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_error_panel_states_the_sign_the_controller_publishes() {
        assert_eq!(error_title(1), "joint 2: error e = q - q_ref");
        assert!(error_title(0).ends_with(delta_protocol::ControllerStatus::ERROR_DEFINITION));
    }

    #[test]
    fn envelope_keeps_extremes_and_drops_non_finite() {
        let pts: Vec<(f64, f64)> = (0..1000)
            .map(|i| (i as f64, if i == 501 { 9.0 } else { (i % 7) as f64 }))
            .chain([(1000.0, f64::NAN)])
            .collect();
        let e = envelope(pts, 10);
        assert!(e.len() <= 20);
        assert!(e.iter().any(|p| p.1 == 9.0));
        assert!(e.iter().all(|p| p.1.is_finite()));
        assert!(e.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    #[test]
    fn histogram_counts_everything() {
        let v: Vec<f64> = (0..100).map(f64::from).collect();
        let h = histogram(&v, 10);
        assert_eq!(h.len(), 10);
        assert_eq!(h.iter().map(|b| b.2).sum::<u64>(), 100);
        assert_eq!(
            histogram(&[3.0, 3.0], 5).iter().map(|b| b.2).sum::<u64>(),
            2
        );
        assert!(histogram(&[], 5).is_empty());
        assert_eq!(quantile(&v, 0.5), 50.0);
    }

    fn status_message(cycle: u64) -> Vec<u8> {
        use delta_protocol::{ControllerKind, ControllerStatus, Epoch, Header};
        let epoch = Epoch::from_raw(0x0123_4567_89ab_cdef).unwrap();
        let mut s = ControllerStatus::new(
            Header::new(cycle, 1_000 + cycle, epoch),
            ControllerKind::Pid,
            ControllerMode::Tracking,
        );
        s.wake_latency_ns = 4321;
        let mut out = Vec::new();
        delta_protocol::json::encode(&s, &mut out).unwrap();
        out
    }

    /// A file with the cell's controller statuses `messages`.
    fn status_file(path: &Path, messages: &[Vec<u8>]) {
        let f = std::fs::File::create(path).unwrap();
        let mut w = mcap::WriteOptions::new()
            .create(std::io::BufWriter::new(f))
            .unwrap();
        let schema = w
            .add_schema("delta.ControllerStatus", "jsonschema", b"{}")
            .unwrap();
        let ch = w
            .add_channel(schema, "/delta/c/ctrl/status", "json", &BTreeMap::new())
            .unwrap();
        for (k, data) in messages.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: 1 + k as u64,
                publish_time: 1 + k as u64,
            };
            w.write_to_known_channel(&header, data).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn a_message_that_is_not_its_sample_is_refused_naming_the_field() {
        let d = tmp("typed");
        let good = String::from_utf8(status_message(1)).unwrap();
        let cases = delta_logger::decode::malformed_status_cases(&good);
        for (i, (bad, said)) in cases.iter().enumerate() {
            assert_ne!(*bad, good, "case {i} changes the message");
            let file = d.join(format!("bad-{i}.mcap"));
            status_file(&file, &[status_message(0), bad.clone().into_bytes()]);
            let e = format!("{:#}", plot(std::slice::from_ref(&file), &d).unwrap_err());
            assert!(
                e.contains(&format!("bad-{i}.mcap: /delta/c/ctrl/status message 1"))
                    && e.contains(&format!("delta.ControllerStatus: {said}")),
                "{e}"
            );
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn missing_and_foreign_files_are_named() {
        let d = tmp("bad");
        let e = plot(&[d.join("nope.mcap")], &d).unwrap_err();
        assert!(format!("{e:#}").contains("nope.mcap"), "{e:#}");
        let text = d.join("x.mcap");
        std::fs::write(&text, "cycle,tau\n").unwrap();
        let e = plot(std::slice::from_ref(&text), &d)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.mcap") && e.contains("not an MCAP file"),
            "{e}"
        );
        // An MCAP file without the cell's channels.
        let empty = d.join("empty.mcap");
        let f = std::fs::File::create(&empty).unwrap();
        let mut w = mcap::WriteOptions::new()
            .create(std::io::BufWriter::new(f))
            .unwrap();
        let ch = w
            .add_channel(0, "/other", "json", &BTreeMap::new())
            .unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&header, b"{}").unwrap();
        w.finish().unwrap();
        drop(w);
        let e = plot(std::slice::from_ref(&empty), &d)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("empty.mcap") && e.contains(CTRL_STATUS.leaf) && e.contains(IO_STATE.leaf),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
