//! The bench's report: what was run on which machine, the floor, the ping-pong, the cell runs
//! and the two targets, as JSON (everything), as text for the terminal, and as Markdown
//! for BENCHMARKS.md (one run, or the spread over several).

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::PathBuf;

use crate::cell::{CellRun, P50P99Max};
use crate::floor::FloorCore;
use crate::machine::{Machine, PhaseLoad};
use crate::pingpong::PingPong;
use crate::stats::{Latency, fmt_us};

/// "The controller adds ≤ 10 % to the machine's own wake-up p99."
pub const WAKE_RATIO_LIMIT: f64 = 1.10;
/// "State-to-torque p50 stays within raw iceoryx2 round trip + compute + 1 µs."
pub const S2T_SLACK_US: f64 = 1.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Params {
    pub config: PathBuf,
    pub rate_hz: f64,
    pub duration_s: f64,
    pub round_trips: u64,
    pub warm_up: u64,
    pub controller: String,
    pub controller_core: usize,
    pub controller_priority: i32,
    pub io_core: usize,
    pub io_priority: i32,
    pub wake_modes: Vec<String>,
    pub floor_after: bool,
    /// `[controller].spin_lead_us` of the config (0: a spinning controller polls all cycle).
    #[serde(default)]
    pub spin_lead_us: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub bench_version: String,
    pub started_unix_s: u64,
    pub command: String,
    /// `git rev-parse --short HEAD` of the checkout the bench ran in, and whether it was dirty.
    #[serde(default)]
    pub source_revision: Option<String>,
    pub out_dir: PathBuf,
    pub machine: Machine,
    pub params: Params,
    /// `mlockall` of the bench process during the floor measurement.
    pub memory_locked: String,
    pub floor_before: Vec<FloorCore>,
    /// Empty when the floor was measured only before the cells.
    pub floor_after: Vec<FloorCore>,
    /// Before and after together, per core: the reference of the wake-up ratio.
    pub floor: Vec<FloorCore>,
    pub pingpong: Option<PingPong>,
    pub pingpong_error: Option<String>,
    pub cells: Vec<CellRun>,
    pub targets: Vec<CellTargets>,
    /// CPU used by everything else on the machine during each phase.
    #[serde(default)]
    pub load: Vec<PhaseLoad>,
    pub loadavg_at_end: String,
    pub wall_s: f64,
}

/// Target 1 against the floor of one core.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WakeTarget {
    pub floor_core: usize,
    pub floor_p99_us: f64,
    pub io_clock_p99_us: f64,
    /// `io_clock_p99 / floor_p99`; the target holds at or below [`WAKE_RATIO_LIMIT`].
    pub ratio: f64,
    pub met: bool,
}

/// Target 2 against one transport reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct S2tTarget {
    pub reference: String,
    pub reference_us: f64,
    pub compute_p50_us: f64,
    /// `reference + compute p50 + 1 µs`.
    pub bound_us: f64,
    pub state_to_torque_p50_us: f64,
    pub met: bool,
}

/// Both targets for one cell run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellTargets {
    pub wake: String,
    /// Against the floor on the controller's core (the machine floor).
    pub wake_vs_controller_core: Option<WakeTarget>,
    /// Against the floor on the sim-io clock thread's own core (like for like).
    pub wake_vs_io_core: Option<WakeTarget>,
    /// State-to-torque p50 against raw round trip p50 + compute p50 + 1 µs (the literal target).
    pub literal: Option<S2tTarget>,
    /// State-to-torque p50 against the raw one-way hop p50 + compute p50 + 1 µs: state-to-torque
    /// has one hop in it, not two.
    pub one_way: Option<S2tTarget>,
    /// The controller's own wake p99 over the floor p99 of its core (not a target: the
    /// controller's wake starts at the state's stamp, the floor's at a timer deadline).
    pub controller_wake_p99_over_floor: Option<f64>,
}

fn wake_target(floor: &[FloorCore], core: usize, io_p99: f64) -> Option<WakeTarget> {
    let f = floor.iter().find(|f| f.rt.core == core)?;
    let floor_p99 = f.wake_latency_us.p99;
    if floor_p99 <= 0.0 {
        return None;
    }
    let ratio = io_p99 / floor_p99;
    Some(WakeTarget {
        floor_core: core,
        floor_p99_us: floor_p99,
        io_clock_p99_us: io_p99,
        ratio,
        met: ratio <= WAKE_RATIO_LIMIT,
    })
}

pub fn s2t_target(reference: &str, reference_us: f64, compute: f64, s2t: f64) -> S2tTarget {
    let bound = reference_us + compute + S2T_SLACK_US;
    S2tTarget {
        reference: reference.into(),
        reference_us,
        compute_p50_us: compute,
        bound_us: bound,
        state_to_torque_p50_us: s2t,
        met: s2t <= bound,
    }
}

/// Evaluates both targets for every cell run that has figures.
/// One wake mode with and without observers (each pair: without, with).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttachComparison {
    pub wake: String,
    pub events: u64,
    pub compute_p99_us: (f64, f64),
    pub compute_max_us: (f64, f64),
    pub misses: (u64, u64),
    pub cycles: (u64, u64),
    /// with ÷ without.
    pub compute_p99_ratio: Option<f64>,
    /// with ÷ without; `None` when there were none without.
    pub miss_ratio: Option<f64>,
}

pub fn evaluate(
    floor: &[FloorCore],
    pingpong: Option<&PingPong>,
    cells: &[CellRun],
    controller_core: usize,
    io_core: usize,
) -> Vec<CellTargets> {
    cells
        .iter()
        .filter(|c| c.attach_events.is_none())
        .filter_map(|c| {
            let f = c.figures.as_ref()?;
            let io_p99 = f.io_wake_us.p99;
            let s2t = f.state_to_torque_us.p50;
            let compute = f.compute_us.p50;
            let rtt = pingpong.and_then(|p| p.round_trip()).map(|l| l.p50);
            let fwd = pingpong.and_then(|p| p.forward()).map(|l| l.p50);
            let ctrl_floor = floor
                .iter()
                .find(|x| x.rt.core == controller_core)
                .map(|x| x.wake_latency_us.p99)
                .filter(|&p| p > 0.0);
            Some(CellTargets {
                wake: c.wake.clone(),
                wake_vs_controller_core: wake_target(floor, controller_core, io_p99),
                wake_vs_io_core: wake_target(floor, io_core, io_p99),
                literal: rtt.map(|r| s2t_target("raw iceoryx2 round trip p50", r, compute, s2t)),
                one_way: fwd
                    .map(|r| s2t_target("raw iceoryx2 one-way (ping→pong) p50", r, compute, s2t)),
                controller_wake_p99_over_floor: ctrl_floor.map(|fl| f.controller_wake_us.p99 / fl),
            })
        })
        .collect()
}

/// Merges the before and after floors core by core (percentiles over both phases).
pub fn merge_floor(
    before: &[(FloorCore, crate::stats::Recorder)],
    after: &[(FloorCore, crate::stats::Recorder)],
) -> Vec<FloorCore> {
    before
        .iter()
        .map(|(b, rb)| {
            let mut rec = rb.clone();
            let mut merged = b.clone();
            if let Some((a, ra)) = after.iter().find(|(a, _)| a.rt.core == b.rt.core) {
                rec.merge(ra);
                merged.deadlines += a.deadlines;
                merged.wakes += a.wakes;
                merged.overruns += a.overruns;
            }
            merged.wake_latency_us = rec.latency();
            merged
        })
        .collect()
}

/// A number of µs for a table: 2 decimals below 10, 1 below 1000, none above.
pub fn num(us: f64) -> String {
    if us.is_nan() {
        "–".into()
    } else if us.abs() < 10.0 {
        format!("{us:.2}")
    } else if us.abs() < 1000.0 {
        format!("{us:.1}")
    } else {
        format!("{us:.0}")
    }
}

fn trio(l: &P50P99Max) -> String {
    format!("{} / {} / {}", num(l.p50), num(l.p99), num(l.max))
}

/// " every 1.00 s" when the long gaps come at a regular spacing, else "".
fn spacing_text(g: &crate::cell::Gaps, rate_hz: f64) -> String {
    let sp = g.long_gap_spacing();
    if sp.len() < 2 {
        return String::new();
    }
    let mean = sp.iter().sum::<u64>() as f64 / sp.len() as f64;
    let regular = sp.iter().all(|&x| (x as f64 - mean).abs() <= 0.02 * mean);
    if regular {
        format!(", one every {:.3} s", mean / rate_hz)
    } else {
        String::new()
    }
}

fn met(b: bool) -> &'static str {
    if b { "met" } else { "NOT met" }
}

fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

impl Report {
    fn floor_phase(&self, core: usize, after: bool) -> Option<&FloorCore> {
        let phase = if after {
            &self.floor_after
        } else {
            &self.floor_before
        };
        phase.iter().find(|f| f.rt.core == core)
    }

    fn floor_of(&self, core: usize) -> Option<&FloorCore> {
        self.floor.iter().find(|f| f.rt.core == core)
    }

    fn cell(&self, wake: &str) -> Option<&CellRun> {
        self.cells
            .iter()
            .find(|c| c.wake == wake && c.attach_events.is_none())
    }

    /// Each wake mode's run with observers against the one without: compute p99 and misses, and
    /// their ratio (`--attach`). Empty when no run had observers.
    pub fn attach_comparison(&self) -> Vec<AttachComparison> {
        self.cells
            .iter()
            .filter_map(|with| {
                let events = with.attach_events?;
                let without = self.cell(&with.wake)?;
                let (a, b) = (without.figures.as_ref()?, with.figures.as_ref()?);
                let ratio = |x: f64, y: f64| (x > 0.0).then(|| y / x);
                Some(AttachComparison {
                    wake: with.wake.clone(),
                    events,
                    compute_p99_us: (a.compute_us.p99, b.compute_us.p99),
                    compute_max_us: (a.compute_us.max, b.compute_us.max),
                    misses: (a.deadline_misses, b.deadline_misses),
                    cycles: (a.cycles, b.cycles),
                    compute_p99_ratio: ratio(a.compute_us.p99, b.compute_us.p99),
                    miss_ratio: ratio(a.deadline_misses as f64, b.deadline_misses as f64),
                })
            })
            .collect()
    }

    fn attach_markdown(&self, s: &mut String) {
        let rows = self.attach_comparison();
        if rows.is_empty() {
            return;
        }
        let _ = writeln!(
            s,
            "Live attach (`--attach`): the same cell again while `deltactl status --watch` \
             subscribers attach and detach or are SIGKILLed every few hundred ms, and every fourth \
             round a `delta-logger` attaches and is stopped (SIGTERM or SIGKILL).\n"
        );
        let _ = writeln!(
            s,
            "| wake | attach events | compute p99 without → with [µs] | ratio | compute max without → with [µs] | misses without → with (of cycles) | ratio |\n|---|---:|---:|---:|---:|---:|---:|"
        );
        for r in rows {
            let _ = writeln!(
                s,
                "| `{}` | {} | {} → {} | {} | {} → {} | {} → {} (of {} / {}) | {} |",
                r.wake,
                r.events,
                num(r.compute_p99_us.0),
                num(r.compute_p99_us.1),
                r.compute_p99_ratio
                    .map_or("–".into(), |x| format!("{x:.2}")),
                num(r.compute_max_us.0),
                num(r.compute_max_us.1),
                r.misses.0,
                r.misses.1,
                r.cycles.0,
                r.cycles.1,
                r.miss_ratio
                    .map_or("– (none without)".into(), |x| format!("{x:.2}")),
            );
        }
        let _ = writeln!(s);
    }

    fn target(&self, wake: &str) -> Option<&CellTargets> {
        self.targets.iter().find(|t| t.wake == wake)
    }

    /// What the reader must know to read the figures of this machine.
    pub fn notes(&self) -> Vec<String> {
        let mut notes = Vec::new();
        let spin = self.cells.iter().any(|c| c.wake == "spin");
        let period_us = 1e6 / self.params.rate_hz;
        let lead = f64::from(self.params.spin_lead_us);
        if let Some(rt) = self.machine.sched_rt_runtime_us
            && rt >= 0
            && spin
            && lead > 0.0
            && lead < period_us
        {
            notes.push(format!(
                "RT throttling is on (kernel.sched_rt_runtime_us = {rt} per 1 s period), but \
                 `--wake spin` polls only the last {lead:.0} µs before each state is due \
                 (`spin_lead_us`, {:.0} % of the {period_us:.0} µs period) and sleeps otherwise, \
                 so throttling does not take the controller off its core",
                100.0 * lead / period_us
            ));
        } else if let Some(rt) = self.machine.sched_rt_runtime_us
            && rt >= 0
            && spin
        {
            notes.push(format!(
                "RT throttling is on (kernel.sched_rt_runtime_us = {rt} per 1 s period): a \
                 SCHED_FIFO thread that busy-polls for longer than that is taken off its core for \
                 the rest of each period ({:.0} ms per second); `--wake spin` runs the controller \
                 at 100 % of its core, so it loses about {:.0} cycles per second at {} Hz, which \
                 show as cycles without fresh torque, not as controller deadline misses",
                (1_000_000 - rt).max(0) as f64 / 1000.0,
                (1_000_000 - rt).max(0) as f64 * 1e-6 * self.params.rate_hz,
                self.params.rate_hz
            ));
        }
        if !self.machine.preempt_rt {
            notes.push(
                "not a PREEMPT_RT kernel: wake-up tails of hundreds of µs to ms are expected"
                    .into(),
            );
        }
        if self
            .cells
            .iter()
            .any(|c| c.figures.as_ref().is_some_and(|f| f.debug_build))
        {
            notes.push("DEBUG BUILD: the figures mean nothing".into());
        }
        notes
    }

    /// The other load of each phase, in one line.
    pub fn load_line(&self) -> String {
        if self.load.is_empty() {
            return "not measured".into();
        }
        self.load
            .iter()
            .map(|l| {
                let steal = if l.steal_s > 0.0 {
                    format!(", steal {:.2} s", l.steal_s)
                } else {
                    String::new()
                };
                format!(
                    "{} {:.1} % ({:.2} CPU-s in {:.1} s{steal})",
                    l.phase,
                    l.other_share * 100.0,
                    l.other_cpu_s,
                    l.wall_s
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// The largest other-load share of any phase.
    pub fn max_other_share(&self) -> Option<f64> {
        self.load
            .iter()
            .map(|l| l.other_share)
            .filter(|x| x.is_finite())
            .reduce(f64::max)
    }

    /// Who got SCHED_FIFO, in one line.
    pub fn fifo_line(&self) -> String {
        let mut parts = Vec::new();
        for f in &self.floor_before {
            parts.push(format!(
                "floor core {} (prio {}): {}",
                f.rt.core, f.rt.fifo_priority, f.rt.sched_fifo
            ));
        }
        if let Some(p) = &self.pingpong {
            for r in [&p.ping, &p.pong] {
                parts.push(format!(
                    "{:?} core {} (prio {}): {}",
                    r.role, r.rt.core, r.rt.fifo_priority, r.rt.sched_fifo
                ));
            }
        }
        for c in &self.cells {
            if let Some(f) = &c.figures {
                parts.push(format!(
                    "cell/{} controller: {}, sim-io: {}",
                    c.wake,
                    if f.controller_realtime_degraded {
                        "degraded"
                    } else {
                        "yes"
                    },
                    if f.io_realtime_degraded {
                        "degraded"
                    } else {
                        "yes"
                    }
                ));
            }
        }
        parts.join("; ")
    }

    fn machine_lines(&self) -> Vec<String> {
        let m = &self.machine;
        vec![
            m.one_line(),
            format!(
                "kernel version `{}`; preempt mode {}; clocksource {}; isolated CPUs {}; \
                 sched_rt_runtime_us {}",
                m.kernel_version,
                m.preempt_mode
                    .as_deref()
                    .unwrap_or("unknown (debugfs not readable)"),
                m.clocksource.as_deref().unwrap_or("unknown"),
                match m.isolated_cpus.as_deref() {
                    None => "unknown",
                    Some("") => "none",
                    Some(s) => s,
                },
                m.sched_rt_runtime_us
                    .map_or("unknown".into(), |v| v.to_string()),
            ),
            format!(
                "uid {}; RLIMIT_RTPRIO {}; load at start: loadavg {}, CPU busy {} over the \
                 second before; loadavg at end {}",
                m.uid,
                m.rlimit_rtprio
                    .map_or("unlimited".into(), |v| v.to_string()),
                m.loadavg_at_start,
                m.cpu_busy_before
                    .map_or("unknown".into(), |b| format!("{:.0} %", b * 100.0)),
                self.loadavg_at_end,
            ),
        ]
    }

    /// The report for the terminal.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let p = &self.params;
        let _ = writeln!(
            s,
            "delta-rt-bench {} (source {})",
            self.bench_version,
            self.source_revision.as_deref().unwrap_or("unknown")
        );
        for l in self.machine_lines() {
            let _ = writeln!(s, "  {l}");
        }
        let _ = writeln!(s, "  SCHED_FIFO: {}", self.fifo_line());
        let _ = writeln!(s, "  memory locked (floor): {}", self.memory_locked);
        let _ = writeln!(s, "  other load during the phases: {}", self.load_line());
        let _ = writeln!(
            s,
            "\n1. Machine floor: PeriodicTimer threads, {} Hz, {} s{}",
            p.rate_hz,
            p.duration_s,
            if p.floor_after {
                " before and again after the cells"
            } else {
                " before the cells"
            }
        );
        let _ = writeln!(
            s,
            "   {:<22}{:>8}{:>6} {:>8} {:>8} {:>8} {:>8} {:>9} {:>10}",
            "core (prio) phase", "wakes", "ovr", "p50", "p90", "p99", "p99.9", "p99.99", "max [µs]"
        );
        for (label, list) in [
            ("before", &self.floor_before),
            ("after", &self.floor_after),
            ("both", &self.floor),
        ] {
            for f in list {
                let l = &f.wake_latency_us;
                let _ = writeln!(
                    s,
                    "   {:<22}{:>8}{:>6} {:>8} {:>8} {:>8} {:>8} {:>9} {:>10}",
                    format!("{} ({}) {label}", f.rt.core, f.rt.fifo_priority),
                    f.wakes,
                    f.overruns,
                    num(l.p50),
                    num(l.p90),
                    num(l.p99),
                    num(l.p999),
                    num(l.p9999),
                    num(l.max)
                );
            }
        }
        let _ = writeln!(s, "\n2. Raw iceoryx2 ping-pong (busy-polling, pinned)");
        match (&self.pingpong, &self.pingpong_error) {
            (Some(pp), _) => {
                let _ = writeln!(
                    s,
                    "   {} round trips after {} warm-up, {} ({} B); ping core {}, pong core {}; lost {}{}",
                    pp.ping.count,
                    pp.warm_up,
                    pp.payload,
                    pp.payload_bytes,
                    pp.ping.rt.core,
                    pp.pong.rt.core,
                    pp.ping.lost,
                    if pp.ping.budget_exhausted {
                        "; TIME BUDGET ENDED IT EARLY"
                    } else {
                        ""
                    }
                );
                for (label, l) in pp.figures() {
                    if let Some(l) = l {
                        let _ = writeln!(
                            s,
                            "   {:<22} p50 {:>7}  p90 {:>7}  p99 {:>7}  p99.9 {:>7}  max {:>9} µs",
                            label,
                            num(l.p50),
                            num(l.p90),
                            num(l.p99),
                            num(l.p999),
                            num(l.max)
                        );
                    }
                }
                if let Some(e) = &pp.cache_line_error {
                    let _ = writeln!(s, "   cache-line round trip FAILED: {e}");
                }
            }
            (None, Some(e)) => {
                let _ = writeln!(s, "   FAILED: {e}");
            }
            (None, None) => {
                let _ = writeln!(s, "   skipped");
            }
        }
        let _ = writeln!(
            s,
            "\n3. The cell: deltactl run --clock realtime --rate {} --duration {} --controller {}",
            p.rate_hz, p.duration_s, p.controller
        );
        for c in &self.cells {
            let _ = writeln!(
                s,
                "   --wake {}{}: {} in {:.1} s{}",
                c.wake,
                if c.attach_events.is_some() {
                    " with observers"
                } else {
                    ""
                },
                if c.exit_ok { "completed" } else { "FAILED" },
                c.wall_s,
                c.error
                    .as_ref()
                    .map(|e| format!(" ({e})"))
                    .unwrap_or_default()
            );
            if let Some(f) = &c.figures {
                let _ = writeln!(
                    s,
                    "     cycles: clock {}, computed by the controller {}; deadline misses {} (late or never computed); \
                     cycles without fresh torque {}; timer overruns {}; watchdog {}",
                    f.io_cycles,
                    f.cycles,
                    f.deadline_misses,
                    f.late_torque_cycles,
                    f.io_overruns,
                    if f.watchdog_tripped {
                        format!("TRIPPED ({} trips)", f.watchdog_trips.unwrap_or(1))
                    } else {
                        "ok".into()
                    }
                );
                if let Some(g) = &f.gaps {
                    let _ = writeln!(
                        s,
                        "     torque trace: {} cycles not computed in {} gaps, longest {} cycles ({:.1} ms); gaps ≥ 10 cycles: {}{}",
                        g.missing,
                        g.gaps,
                        g.longest,
                        g.longest as f64 * 1000.0 / self.params.rate_hz,
                        g.long_gaps.len(),
                        spacing_text(g, self.params.rate_hz)
                    );
                }
                if let Some(fault) = &f.controller_fault {
                    let _ = writeln!(s, "     CONTROLLER STOPPED COMMANDING: {fault}");
                }
                if !c.deltactl_faults.is_empty() {
                    let _ = writeln!(
                        s,
                        "     deltactl reports faults: {}",
                        c.deltactl_faults.join("; ")
                    );
                }
                let _ = writeln!(
                    s,
                    "     sim-io clock wake    p50/p99/max {} µs",
                    trio(&f.io_wake_us)
                );
                let _ = writeln!(
                    s,
                    "     controller wake      p50/p99/max {} µs",
                    trio(&f.controller_wake_us)
                );
                let _ = writeln!(
                    s,
                    "     controller compute   p50/p99/max {} µs",
                    trio(&f.compute_us)
                );
                if let Some(p) = &f.publish_us {
                    let _ = writeln!(s, "       of which the send  p50/p99/max {} µs", trio(p));
                }
                let _ = writeln!(
                    s,
                    "     state-to-torque      p50/p99/max {} µs",
                    trio(&f.state_to_torque_us)
                );
            }
        }
        let _ = writeln!(s, "\n4. Targets");
        for t in &self.targets {
            let _ = writeln!(s, "   --wake {}:", t.wake);
            for w in [&t.wake_vs_controller_core, &t.wake_vs_io_core]
                .into_iter()
                .flatten()
            {
                let _ = writeln!(
                    s,
                    "     wake-up p99 with the cell / floor p99 (core {}): {} / {} = {:.2} (≤ {:.2}: {})",
                    w.floor_core,
                    num(w.io_clock_p99_us),
                    num(w.floor_p99_us),
                    w.ratio,
                    WAKE_RATIO_LIMIT,
                    met(w.met)
                );
            }
            for x in [&t.literal, &t.one_way].into_iter().flatten() {
                let _ = writeln!(
                    s,
                    "     state-to-torque p50 {} ≤ {} {} + compute {} + 1 = {}: {}",
                    num(x.state_to_torque_p50_us),
                    x.reference,
                    num(x.reference_us),
                    num(x.compute_p50_us),
                    num(x.bound_us),
                    met(x.met)
                );
            }
        }
        for r in self.attach_comparison() {
            let _ = writeln!(
                s,
                "\nlive attach, --wake {}: {} events; compute p99 {} → {} µs (×{}), max {} → {} µs, misses {} → {}",
                r.wake,
                r.events,
                num(r.compute_p99_us.0),
                num(r.compute_p99_us.1),
                r.compute_p99_ratio
                    .map_or("–".into(), |x| format!("{x:.2}")),
                num(r.compute_max_us.0),
                num(r.compute_max_us.1),
                r.misses.0,
                r.misses.1
            );
        }
        for n in self.notes() {
            let _ = writeln!(s, "\nnote: {n}");
        }
        let _ = writeln!(
            s,
            "\nlogs and summaries: {} (wall time {:.0} s)",
            self.out_dir.display(),
            self.wall_s
        );
        s
    }

    /// One run as a Markdown section (`###` level).
    pub fn markdown(&self, title: &str) -> String {
        let mut s = String::new();
        let p = &self.params;
        let _ = writeln!(s, "### {title}\n");
        let _ = writeln!(s, "Command: `{}`\n", self.command);
        if let Some(rev) = &self.source_revision {
            let _ = writeln!(s, "Source: {rev}\n");
        }
        for l in self.machine_lines() {
            let _ = writeln!(s, "- {l}");
        }
        let _ = writeln!(s, "- SCHED_FIFO: {}", self.fifo_line());
        let _ = writeln!(
            s,
            "- bench memory locked during the floor: {}",
            self.memory_locked
        );
        let _ = writeln!(
            s,
            "- CPU used by everything else on the machine (other users' processes, kernel \
             threads) during each phase, share of both cores: {}\n",
            self.load_line()
        );

        let _ = writeln!(
            s,
            "Machine floor: one `PeriodicTimer` thread per core, pinned, SCHED_FIFO at the priority \
             of the cell's thread on that core, {} Hz, {} s{}.\n",
            p.rate_hz,
            p.duration_s,
            if p.floor_after {
                " before and again after the cells"
            } else {
                " before the cells"
            }
        );
        let _ = writeln!(
            s,
            "| core (prio) | phase | wakes | overruns | p50 | p90 | p99 | p99.9 | p99.99 | max |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        for (label, list) in [
            ("before", &self.floor_before),
            ("after", &self.floor_after),
            ("both", &self.floor),
        ] {
            for f in list {
                let l = &f.wake_latency_us;
                let _ = writeln!(
                    s,
                    "| {} ({}) | {label} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    f.rt.core,
                    f.rt.fifo_priority,
                    f.wakes,
                    f.overruns,
                    num(l.p50),
                    num(l.p90),
                    num(l.p99),
                    num(l.p999),
                    num(l.p9999),
                    num(l.max)
                );
            }
        }
        let _ = writeln!(s, "\n(µs.)\n");

        match (&self.pingpong, &self.pingpong_error) {
            (Some(pp), _) => {
                let _ = writeln!(
                    s,
                    "Raw iceoryx2 ping-pong: `{}` ({} B) over two publish-subscribe services with \
                     the cell's QoS, ping on core {} (prio {}), pong on core {} (prio {}), both \
                     busy-polling; {} round trips after {} warm-up; lost {}{}.\n",
                    pp.payload,
                    pp.payload_bytes,
                    pp.ping.rt.core,
                    pp.ping.rt.fifo_priority,
                    pp.pong.rt.core,
                    pp.pong.rt.fifo_priority,
                    pp.ping.count,
                    pp.warm_up,
                    pp.ping.lost,
                    if pp.ping.budget_exhausted {
                        "; the time budget ended it early"
                    } else {
                        ""
                    }
                );
                let _ = writeln!(s, "| | p50 | p90 | p99 | p99.9 | p99.99 | max |");
                let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|");
                for (label, l) in pp.figures() {
                    if let Some(l) = l {
                        let _ = writeln!(
                            s,
                            "| {label} | {} | {} | {} | {} | {} | {} |",
                            num(l.p50),
                            num(l.p90),
                            num(l.p99),
                            num(l.p999),
                            num(l.p9999),
                            num(l.max)
                        );
                    }
                }
                let _ = writeln!(s, "\n(µs.)\n");
                match (&pp.cache_line, &pp.cache_line_error) {
                    (Some(c), _) => {
                        let _ = writeln!(
                            s,
                            "Cache-line round trip: one 8-byte counter on a line of its own, \
                             written in turn by two threads of the bench on core {} and core {} \
                             (busy-polling, prio {} and {}), {} round trips after {} warm-up: \
                             two transfers of the line between the cores, {} each at the median. \
                             A hop moves several such lines.\n",
                            c.initiator.core,
                            c.responder.core,
                            c.initiator.fifo_priority,
                            c.responder.fifo_priority,
                            c.round_trips,
                            c.warm_up,
                            fmt_us(c.one_transfer_p50_us())
                        );
                    }
                    (None, Some(e)) => {
                        let _ = writeln!(s, "Cache-line round trip FAILED: {e}\n");
                    }
                    (None, None) => {}
                }
            }
            (None, Some(e)) => {
                let _ = writeln!(s, "Raw iceoryx2 ping-pong FAILED: {e}\n");
            }
            (None, None) => {}
        }

        let _ = self.markdown_bands(&mut s);

        let _ = writeln!(
            s,
            "The cell: `deltactl run --clock realtime --rate {} --duration {} --controller {} --wake <mode>`.\n",
            p.rate_hz, p.duration_s, p.controller
        );
        let modes: Vec<&CellRun> = self.cells.iter().collect();
        let _ = write!(s, "| |");
        for c in &modes {
            let observers = if c.attach_events.is_some() {
                " + observers"
            } else {
                ""
            };
            let _ = write!(s, " `--wake {}`{observers} |", c.wake);
        }
        let _ = write!(s, "\n|---|");
        for _ in &modes {
            let _ = write!(s, "---:|");
        }
        let _ = writeln!(s);
        let row = |s: &mut String, label: &str, f: &dyn Fn(&CellRun) -> String| {
            let _ = write!(s, "| {label} |");
            for c in &modes {
                let _ = write!(s, " {} |", f(c));
            }
            let _ = writeln!(s);
        };
        let fig = |c: &CellRun, g: &dyn Fn(&crate::cell::CellFigures) -> String| {
            c.figures.as_ref().map_or("–".into(), g)
        };
        row(&mut s, "completed", &|c| {
            if c.exit_ok {
                "yes".into()
            } else {
                format!("NO: {}", c.error.as_deref().unwrap_or("?"))
            }
        });
        row(&mut s, "cycles of the I/O clock", &|c| {
            fig(c, &|f| f.io_cycles.to_string())
        });
        row(&mut s, "cycles computed by the controller", &|c| {
            fig(c, &|f| f.cycles.to_string())
        });
        row(&mut s, "controller stopped commanding", &|c| {
            fig(c, &|f| {
                f.controller_fault.clone().unwrap_or_else(|| "no".into())
            })
        });
        row(&mut s, "faults reported by `deltactl run`", &|c| {
            if c.deltactl_faults.is_empty() {
                "none".into()
            } else {
                c.deltactl_faults.join("; ")
            }
        });
        row(
            &mut s,
            "deadline misses (controller: late, or state never computed)",
            &|c| fig(c, &|f| f.deadline_misses.to_string()),
        );
        row(
            &mut s,
            "cycles without fresh torque (sim-io `late_torque_cycles`)",
            &|c| fig(c, &|f| f.late_torque_cycles.to_string()),
        );
        row(&mut s, "timer overruns (sim-io)", &|c| {
            fig(c, &|f| f.io_overruns.to_string())
        });
        row(
            &mut s,
            "torque trace: cycles not computed / longest gap",
            &|c| {
                fig(c, &|f| {
                    f.gaps.as_ref().map_or("–".into(), |g| {
                        format!(
                            "{} / {} cycles ({:.1} ms){}",
                            g.missing,
                            g.longest,
                            g.longest as f64 * 1000.0 / p.rate_hz,
                            spacing_text(g, p.rate_hz).replace(", one", "; gaps ≥ 10 cycles: one")
                        )
                    })
                })
            },
        );
        row(&mut s, "watchdog tripped", &|c| {
            fig(c, &|f| match (f.watchdog_tripped, f.watchdog_trips) {
                (false, _) => "no".into(),
                (true, Some(n)) => format!("YES ({n}×)"),
                (true, None) => "YES".into(),
            })
        });
        row(&mut s, "sim-io clock wake p50 / p99 / max", &|c| {
            fig(c, &|f| trio(&f.io_wake_us))
        });
        row(
            &mut s,
            "controller wake (state stamp → sample in hand)",
            &|c| fig(c, &|f| trio(&f.controller_wake_us)),
        );
        row(
            &mut s,
            "controller compute (sample → torque sent)",
            &|c| fig(c, &|f| trio(&f.compute_us)),
        );
        row(&mut s, "of which the torque's send", &|c| {
            fig(c, &|f| f.publish_us.as_ref().map_or("–".into(), trio))
        });
        row(
            &mut s,
            "state-to-torque (state stamp → torque sent)",
            &|c| fig(c, &|f| trio(&f.state_to_torque_us)),
        );
        row(&mut s, "min slack", &|c| {
            fig(c, &|f| f.slack_min_us.map_or("–".into(), num))
        });
        row(&mut s, "cycle allocations controller / sim-io", &|c| {
            fig(c, &|f| {
                format!(
                    "{} / {}",
                    f.controller_allocations
                        .map_or("–".into(), |v| v.to_string()),
                    f.io_allocations.map_or("–".into(), |v| v.to_string())
                )
            })
        });
        let _ = writeln!(s, "\n(latencies in µs.)\n");
        self.attach_markdown(&mut s);

        let _ = writeln!(s, "Targets:\n");
        let _ = write!(s, "| target |");
        for t in &self.targets {
            let _ = write!(s, " `--wake {}` |", t.wake);
        }
        let _ = write!(s, "\n|---|");
        for _ in &self.targets {
            let _ = write!(s, "---|");
        }
        let _ = writeln!(s);
        let trow = |s: &mut String, label: &str, f: &dyn Fn(&CellTargets) -> String| {
            let _ = write!(s, "| {label} |");
            for t in &self.targets {
                let _ = write!(s, " {} |", f(t));
            }
            let _ = writeln!(s);
        };
        let wake_cell = |w: &Option<WakeTarget>| {
            w.as_ref().map_or("–".into(), |w| {
                format!(
                    "{} / {} = **{:.2}**: {}",
                    num(w.io_clock_p99_us),
                    num(w.floor_p99_us),
                    w.ratio,
                    met(w.met)
                )
            })
        };
        let s2t_cell = |x: &Option<S2tTarget>| {
            x.as_ref().map_or("–".into(), |x| {
                format!(
                    "{} ≤ {} + {} + 1 = {}: **{}**",
                    num(x.state_to_torque_p50_us),
                    num(x.reference_us),
                    num(x.compute_p50_us),
                    num(x.bound_us),
                    met(x.met)
                )
            })
        };
        trow(
            &mut s,
            &format!(
                "wake-up p99 with the cell ÷ floor p99, core {} (controller's core) ≤ {WAKE_RATIO_LIMIT:.2}",
                p.controller_core
            ),
            &|t| wake_cell(&t.wake_vs_controller_core),
        );
        trow(
            &mut s,
            &format!(
                "wake-up p99 with the cell ÷ floor p99, core {} (sim-io clock's own core) ≤ {WAKE_RATIO_LIMIT:.2}",
                p.io_core
            ),
            &|t| wake_cell(&t.wake_vs_io_core),
        );
        trow(
            &mut s,
            "state-to-torque p50 ≤ RTT p50 + compute p50 + 1 µs (literal)",
            &|t| s2t_cell(&t.literal),
        );
        trow(
            &mut s,
            "state-to-torque p50 ≤ one-way p50 + compute p50 + 1 µs (one hop)",
            &|t| s2t_cell(&t.one_way),
        );
        trow(
            &mut s,
            "(info) controller wake p99 ÷ floor p99 of its core",
            &|t| {
                t.controller_wake_p99_over_floor
                    .map_or("–".into(), |r| format!("{r:.2}"))
            },
        );
        let notes = self.notes();
        if !notes.is_empty() {
            let _ = writeln!(s);
            for n in notes {
                let _ = writeln!(s, "Note: {n}.\n");
            }
        }
        s
    }

    /// Band tables of the floor (both phases) and of the round trip.
    fn markdown_bands(&self, s: &mut String) -> std::fmt::Result {
        let mut cols: Vec<(String, &Latency)> = self
            .floor
            .iter()
            .map(|f| (format!("floor core {}", f.rt.core), &f.wake_latency_us))
            .collect();
        if let Some(pp) = &self.pingpong
            && let Some(l) = pp.round_trip()
        {
            cols.push(("ping-pong RTT".into(), l));
        }
        if cols.is_empty() {
            return Ok(());
        }
        writeln!(s, "Histograms (counts per latency band):\n")?;
        write!(s, "| band |")?;
        for (name, _) in &cols {
            write!(s, " {name} |")?;
        }
        write!(s, "\n|---|")?;
        for _ in &cols {
            write!(s, "---:|")?;
        }
        writeln!(s)?;
        let bands = cols[0].1.bands.len();
        for i in 0..bands {
            if cols
                .iter()
                .all(|(_, l)| l.bands.get(i).is_none_or(|b| b.count == 0))
            {
                continue;
            }
            let b = &cols[0].1.bands[i];
            let range = match b.to_us {
                Some(to) => format!("{} – {}", fmt_us(b.from_us), fmt_us(to)),
                None => format!("≥ {}", fmt_us(b.from_us)),
            };
            write!(s, "| {range} |")?;
            for (_, l) in &cols {
                let n = l.bands.get(i).map_or(0, |b| b.count);
                if n == 0 {
                    write!(s, " |")?;
                } else {
                    write!(s, " {n} |")?;
                }
            }
            writeln!(s)?;
        }
        writeln!(s)
    }
}

/// The spread over several runs, as a Markdown table: one column per run, then min – max.
pub fn markdown_spread(runs: &[Report]) -> String {
    let mut s = String::new();
    let _ = write!(s, "| figure |");
    for i in 0..runs.len() {
        let _ = write!(s, " run {} |", i + 1);
    }
    let _ = writeln!(s, " spread (min – max) |");
    let _ = write!(s, "|---|");
    for _ in runs {
        let _ = write!(s, "---:|");
    }
    let _ = writeln!(s, "---:|");
    let row = |s: &mut String, label: &str, f: &dyn Fn(&Report) -> Option<f64>| {
        // Counts print without decimals.
        let num = |v: f64| {
            // Figures with a unit or ratios print with decimals, counts without.
            if label.contains('[') || label.contains('÷') {
                num(v)
            } else {
                format!("{v:.0}")
            }
        };
        let vals: Vec<Option<f64>> = runs.iter().map(f).collect();
        if vals.iter().all(Option::is_none) {
            return;
        }
        let _ = write!(s, "| {label} |");
        for v in &vals {
            let _ = write!(s, " {} |", v.map_or("–".into(), num));
        }
        let present: Vec<f64> = vals.iter().flatten().copied().collect();
        let lo = present.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = present.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(s, " {} – {} |", num(lo), num(hi));
    };
    let text_row = |s: &mut String, label: &str, f: &dyn Fn(&Report) -> String| {
        let _ = write!(s, "| {label} |");
        for r in runs {
            let _ = write!(s, " {} |", f(r));
        }
        let _ = writeln!(s, " |");
    };
    let Some(first) = runs.first() else {
        return s;
    };
    let (cc, ic) = (first.params.controller_core, first.params.io_core);
    row(
        &mut s,
        "other load, busiest phase [% of the machine]",
        &|r| r.max_other_share().map(|x| x * 100.0),
    );
    for core in [cc, ic] {
        row(&mut s, &format!("floor core {core} p50 [µs]"), &|r| {
            r.floor_of(core).map(|f| f.wake_latency_us.p50)
        });
        row(&mut s, &format!("floor core {core} p99 [µs]"), &|r| {
            r.floor_of(core).map(|f| f.wake_latency_us.p99)
        });
        row(
            &mut s,
            &format!("floor core {core} p99, before only [µs]"),
            &|r| r.floor_phase(core, false).map(|f| f.wake_latency_us.p99),
        );
        row(
            &mut s,
            &format!("floor core {core} p99, after only [µs]"),
            &|r| r.floor_phase(core, true).map(|f| f.wake_latency_us.p99),
        );
        row(&mut s, &format!("floor core {core} max [µs]"), &|r| {
            r.floor_of(core).map(|f| f.wake_latency_us.max)
        });
    }
    row(&mut s, "ping-pong RTT p50 [µs]", &|r| {
        r.pingpong.as_ref()?.round_trip().map(|l| l.p50)
    });
    row(&mut s, "ping-pong RTT p99 [µs]", &|r| {
        r.pingpong.as_ref()?.round_trip().map(|l| l.p99)
    });
    row(&mut s, "ping-pong RTT max [µs]", &|r| {
        r.pingpong.as_ref()?.round_trip().map(|l| l.max)
    });
    row(&mut s, "one-way ping→pong p50 [µs]", &|r| {
        r.pingpong.as_ref()?.forward().map(|l| l.p50)
    });
    row(&mut s, "cache-line round trip p50 [µs]", &|r| {
        r.pingpong.as_ref()?.cache_line_round_trip().map(|l| l.p50)
    });
    let wakes: Vec<String> = first.params.wake_modes.clone();
    for w in &wakes {
        let w = w.as_str();
        let f = |r: &Report| r.cell(w).and_then(|c| c.figures.clone());
        text_row(&mut s, &format!("**`--wake {w}`** completed"), &|r| {
            r.cell(w).map_or("–".into(), |c| yes_no(c.exit_ok).into())
        });
        text_row(
            &mut s,
            &format!("{w}: controller stopped commanding"),
            &|r| {
                f(r).map_or("–".into(), |x| {
                    x.controller_fault.unwrap_or_else(|| "no".into())
                })
            },
        );
        row(
            &mut s,
            &format!("{w}: cycles computed by the controller"),
            &|r| f(r).map(|x| x.cycles as f64),
        );
        row(
            &mut s,
            &format!("{w}: deadline misses (late or never computed)"),
            &|r| f(r).map(|x| x.deadline_misses as f64),
        );
        row(&mut s, &format!("{w}: cycles without fresh torque"), &|r| {
            f(r).map(|x| x.late_torque_cycles as f64)
        });
        row(&mut s, &format!("{w}: longest torque gap (cycles)"), &|r| {
            f(r).and_then(|x| x.gaps.map(|g| g.longest as f64))
        });
        row(&mut s, &format!("{w}: watchdog trips"), &|r| {
            f(r).map(|x| x.watchdog_trips.unwrap_or(u64::from(x.watchdog_tripped)) as f64)
        });
        row(&mut s, &format!("{w}: sim-io timer overruns"), &|r| {
            f(r).map(|x| x.io_overruns as f64)
        });
        row(&mut s, &format!("{w}: sim-io clock wake p99 [µs]"), &|r| {
            f(r).map(|x| x.io_wake_us.p99)
        });
        row(&mut s, &format!("{w}: ÷ floor p99 core {cc}"), &|r| {
            r.target(w)?
                .wake_vs_controller_core
                .as_ref()
                .map(|t| t.ratio)
        });
        row(&mut s, &format!("{w}: ÷ floor p99 core {ic}"), &|r| {
            r.target(w)?.wake_vs_io_core.as_ref().map(|t| t.ratio)
        });
        row(&mut s, &format!("{w}: controller wake p50 [µs]"), &|r| {
            f(r).map(|x| x.controller_wake_us.p50)
        });
        row(&mut s, &format!("{w}: controller wake p99 [µs]"), &|r| {
            f(r).map(|x| x.controller_wake_us.p99)
        });
        row(&mut s, &format!("{w}: compute p50 [µs]"), &|r| {
            f(r).map(|x| x.compute_us.p50)
        });
        row(&mut s, &format!("{w}: state-to-torque p50 [µs]"), &|r| {
            f(r).map(|x| x.state_to_torque_us.p50)
        });
        row(&mut s, &format!("{w}: state-to-torque p99 [µs]"), &|r| {
            f(r).map(|x| x.state_to_torque_us.p99)
        });
        row(
            &mut s,
            &format!("{w}: bound RTT + compute + 1 [µs]"),
            &|r| r.target(w)?.literal.as_ref().map(|t| t.bound_us),
        );
        row(
            &mut s,
            &format!("{w}: bound one-way + compute + 1 [µs]"),
            &|r| r.target(w)?.one_way.as_ref().map(|t| t.bound_us),
        );
        text_row(
            &mut s,
            &format!("{w}: targets (wake core {cc} / core {ic} / s2t literal / s2t one-way)"),
            &|r| {
                let Some(t) = r.target(w) else {
                    return "–".into();
                };
                let m = |b: Option<bool>| b.map_or("–", |b| if b { "met" } else { "not met" });
                format!(
                    "{} / {} / {} / {}",
                    m(t.wake_vs_controller_core.as_ref().map(|x| x.met)),
                    m(t.wake_vs_io_core.as_ref().map(|x| x.met)),
                    m(t.literal.as_ref().map(|x| x.met)),
                    m(t.one_way.as_ref().map(|x| x.met))
                )
            },
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::CellFigures;
    use crate::floor::RtStatus;
    use crate::pingpong::{Role, RoleResult};
    use crate::stats::Recorder;

    fn latency(values_ns: &[u64]) -> Latency {
        let mut r = Recorder::new();
        for &v in values_ns {
            r.record(v);
        }
        r.latency()
    }

    fn rt(core: usize, prio: i32) -> RtStatus {
        RtStatus {
            core,
            fifo_priority: prio,
            pinned: "yes".into(),
            sched_fifo: "yes".into(),
            memory_locked: "yes".into(),
        }
    }

    fn floor(core: usize, p99_ns: u64) -> FloorCore {
        // 100 values, the top 3 at `p99_ns`: the 99th smallest is one of them.
        let mut v = vec![30_000u64; 97];
        v.extend([p99_ns; 3]);
        FloorCore {
            rt: rt(core, 80),
            deadlines: 100,
            wakes: 100,
            overruns: 0,
            wake_latency_us: latency(&v),
        }
    }

    fn figures(io_p99: f64, s2t_p50: f64, compute_p50: f64) -> CellFigures {
        let t = |p50, p99| P50P99Max {
            p50,
            p99,
            max: p99 * 10.0,
        };
        CellFigures {
            cycles: 20_000,
            io_cycles: 20_000,
            controller_fault: None,
            controller_wake_us: t(4.0, 40.0),
            compute_us: t(compute_p50, 20.0),
            publish_us: Some(t(compute_p50 / 3.0, 10.0)),
            state_to_torque_us: t(s2t_p50, 60.0),
            deadline_misses: 2,
            slack_min_us: Some(-50.0),
            controller_realtime_degraded: false,
            controller_allocations: Some(0),
            io_wake_us: t(30.0, io_p99),
            io_overruns: 1,
            late_torque_cycles: 3,
            watchdog_tripped: false,
            watchdog_trips: Some(0),
            io_realtime_degraded: false,
            io_allocations: Some(0),
            debug_build: false,
            gaps: None,
        }
    }

    fn pingpong() -> PingPong {
        let role = |role, core, rtt: Option<Latency>, one: Latency| RoleResult {
            role,
            rt: rt(core, 80),
            count: 3,
            lost: 0,
            budget_exhausted: false,
            elapsed_s: 0.5,
            round_trip_us: rtt,
            one_way_us: Some(one),
        };
        PingPong {
            round_trips: 3,
            warm_up: 1,
            payload: "delta::JointState/v2".into(),
            payload_bytes: 128,
            ping: role(
                Role::Ping,
                0,
                Some(latency(&[1_300, 1_300, 1_300])),
                latency(&[650, 650, 650]),
            ),
            pong: role(Role::Pong, 1, None, latency(&[640, 640, 640])),
            cache_line: None,
            cache_line_error: None,
        }
    }

    fn cell(wake: &str, f: CellFigures) -> CellRun {
        CellRun {
            wake: wake.into(),
            command: "deltactl run".into(),
            out_dir: PathBuf::from("/tmp/x"),
            exit_ok: true,
            error: None,
            figures: Some(f),
            wall_s: 11.0,
            deltactl_faults: Vec::new(),
            attach_events: None,
        }
    }

    #[test]
    fn targets_follow_the_numbers() {
        let fl = vec![floor(1, 200_000), floor(0, 300_000)];
        let pp = pingpong();
        let cells = vec![
            cell("event", figures(250.0, 60.0, 5.0)),
            cell("spin", figures(205.0, 6.8, 5.0)),
        ];
        let t = evaluate(&fl, Some(&pp), &cells, 1, 0);
        assert_eq!(t.len(), 2);
        let ev = &t[0];
        let w = ev.wake_vs_controller_core.as_ref().unwrap();
        assert_eq!(w.floor_core, 1);
        assert!((w.ratio - 250.0 / w.floor_p99_us).abs() < 1e-12);
        assert!(!w.met, "250 over a ~200 floor is more than 10 %");
        assert!(ev.wake_vs_io_core.as_ref().unwrap().met, "250 over ~300");
        let lit = ev.literal.as_ref().unwrap();
        assert!((lit.bound_us - (lit.reference_us + 5.0 + 1.0)).abs() < 1e-12);
        assert!(!lit.met);
        let sp = &t[1];
        assert!(sp.literal.as_ref().unwrap().met, "6.8 ≤ 1.3 + 5 + 1");
        let one = sp.one_way.as_ref().unwrap();
        assert!(one.reference_us < 0.7 && !one.met, "6.8 > 0.64 + 5 + 1");
    }

    #[test]
    fn a_failed_cell_has_no_targets() {
        let mut c = cell("event", figures(1.0, 1.0, 1.0));
        c.figures = None;
        c.exit_ok = false;
        assert!(evaluate(&[floor(1, 100_000)], None, &[c], 1, 0).is_empty());
    }

    fn report() -> Report {
        let fl = vec![floor(1, 200_000), floor(0, 300_000)];
        let pp = pingpong();
        let cells = vec![
            cell("event", figures(250.0, 60.0, 5.0)),
            cell("spin", figures(205.0, 6.8, 5.0)),
        ];
        let targets = evaluate(&fl, Some(&pp), &cells, 1, 0);
        Report {
            bench_version: "0.1.0".into(),
            started_unix_s: 0,
            command: "delta-rt-bench".into(),
            source_revision: Some("abc1234".into()),
            out_dir: PathBuf::from("runs/x"),
            machine: Machine {
                hostname: "vm".into(),
                nproc: 2,
                cpu_model: "Intel(R) Xeon(R) Processor".into(),
                kernel_release: "6.18.44".into(),
                kernel_version: "#1 SMP PREEMPT_DYNAMIC".into(),
                preempt_rt: false,
                preempt_mode: None,
                clocksource: Some("kvm-clock".into()),
                isolated_cpus: Some(String::new()),
                sched_rt_runtime_us: Some(950_000),
                uid: 0,
                rlimit_rtprio: Some(0),
                loadavg_at_start: "0.10 0.20 0.30 1/80 1".into(),
                cpu_busy_before: Some(0.02),
            },
            params: Params {
                config: PathBuf::from("config/delta-rt.toml"),
                rate_hz: 2000.0,
                duration_s: 10.0,
                round_trips: 3,
                warm_up: 1,
                controller: "abf-ntsmc".into(),
                controller_core: 1,
                controller_priority: 80,
                io_core: 0,
                io_priority: 85,
                wake_modes: vec!["event".into(), "spin".into()],
                floor_after: true,
                spin_lead_us: 0,
            },
            memory_locked: "yes".into(),
            floor_before: fl.clone(),
            floor_after: fl.clone(),
            floor: fl,
            pingpong: Some(pp),
            pingpong_error: None,
            cells,
            targets,
            load: vec![PhaseLoad {
                phase: "floor before".into(),
                wall_s: 10.0,
                other_cpu_s: 0.2,
                other_share: 0.01,
                steal_s: 0.0,
            }],
            loadavg_at_end: "1.0 0.5 0.3 1/80 1".into(),
            wall_s: 50.0,
        }
    }

    #[test]
    fn text_and_markdown_carry_the_verdicts() {
        let r = report();
        let text = r.text();
        assert!(text.contains("not PREEMPT_RT"), "{text}");
        assert!(text.contains("NOT met") && text.contains(": met"), "{text}");
        assert!(text.contains("--wake spin: completed"), "{text}");
        assert!(text.contains("RT throttling is on"), "{text}");
        assert!(text.contains("about 100 cycles per second"), "{text}");
        let mut led = r.clone();
        led.params.spin_lead_us = 200;
        let text = led.text();
        assert!(
            text.contains("polls only the last 200 µs before each state is due")
                && text.contains("40 %"),
            "{text}"
        );
        let md = r.markdown("Run 1");
        assert!(md.starts_with("### Run 1\n"));
        assert!(
            md.contains("during each phase, share of both cores: floor before 1.0 %"),
            "{md}"
        );
        assert!(
            md.contains("| `--wake event` | `--wake spin` |") || md.contains("`--wake event` |")
        );
        assert!(md.contains("**NOT met**") && md.contains("**met**"), "{md}");
        assert!(
            md.contains("| faults reported by `deltactl run` | none | none |"),
            "{md}"
        );
        assert!(md.contains("| 20.0 µs – 50.0 µs |"), "{md}");
        // Tables are well formed: every row of a table has the header's number of cells.
        for table in md.split("\n\n").filter(|b| b.starts_with('|')) {
            let widths: Vec<usize> = table.lines().map(|l| l.matches('|').count()).collect();
            assert!(widths.iter().all(|&w| w == widths[0]), "{table}");
        }
    }

    #[test]
    fn the_cache_line_round_trip_is_reported_beside_the_ping_pong_or_its_failure_is() {
        let mut r = report();
        let pp = r.pingpong.as_mut().unwrap();
        pp.cache_line = Some(crate::cache_line::CacheLine {
            initiator: rt(0, 85),
            responder: rt(1, 80),
            round_trips: 3,
            warm_up: 1,
            round_trip_us: latency(&[140, 140, 160]),
        });
        let (text, md) = (r.text(), r.markdown("Run 1"));
        assert!(
            text.contains("cache-line round trip  p50    0.14"),
            "{text}"
        );
        assert!(md.contains("| cache-line round trip | 0.14 |"), "{md}");
        assert!(
            md.contains("core 0 and core 1") && md.contains("72 ns each"),
            "{md}"
        );
        let spread = markdown_spread(&[r.clone(), r.clone()]);
        assert!(
            spread.contains("| cache-line round trip p50 [µs] | 0.14 | 0.14 |"),
            "{spread}"
        );

        let pp = r.pingpong.as_mut().unwrap();
        pp.cache_line = None;
        pp.cache_line_error = Some("the I/O and the controller share core 1".into());
        let (text, md) = (r.text(), r.markdown("Run 1"));
        assert!(
            text.contains("cache-line round trip FAILED: the I/O"),
            "{text}"
        );
        assert!(md.contains("Cache-line round trip FAILED: the I/O"), "{md}");

        // A report written before the measurement existed still reads.
        let mut json = serde_json::to_value(report()).unwrap();
        let pp = json["pingpong"].as_object_mut().unwrap();
        pp.remove("cache_line");
        pp.remove("cache_line_error");
        let back: Report = serde_json::from_value(json).unwrap();
        assert_eq!(back.pingpong.unwrap().cache_line, None);
    }

    #[test]
    fn spread_spans_the_runs() {
        let a = report();
        let mut b = report();
        b.cells[0].figures.as_mut().unwrap().deadline_misses = 9;
        let md = markdown_spread(&[a.clone(), b]);
        assert!(
            md.contains("| event: deadline misses (late or never computed) | 2 | 9 | 2 – 9 |"),
            "{md}"
        );
        assert!(md.contains("| run 1 | run 2 |"));
        let widths: Vec<usize> = md.lines().map(|l| l.matches('|').count()).collect();
        assert!(widths.iter().all(|&w| w == widths[0]), "{md}");
        // A report survives its own JSON.
        let json = serde_json::to_string(&a).unwrap();
        let back: Report = serde_json::from_str(&json).unwrap();
        assert_eq!(back, a);
    }

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(1.234), "1.23");
        assert_eq!(num(33.04), "33.0");
        assert_eq!(num(189_000.4), "189000");
        assert_eq!(num(f64::NAN), "–");
    }

    #[test]
    fn attached_runs_are_compared_with_their_plain_twin_and_kept_out_of_the_targets() {
        let mut r = report();
        let plain = r.cells.len();
        let mut attached = r.cells[0].clone();
        attached.attach_events = Some(40);
        let f = attached.figures.as_mut().unwrap();
        f.compute_us.p99 *= 2.0;
        f.deadline_misses = 3;
        r.cells.push(attached);
        let c = r.attach_comparison();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].events, 40);
        assert!((c[0].compute_p99_ratio.unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(c[0].misses.1, 3);
        assert!(r.markdown("t").contains("Live attach"));
        assert!(r.text().contains("live attach, --wake"));
        assert_eq!(evaluate(&[], None, &r.cells, 1, 0).len(), plain);
    }
}
