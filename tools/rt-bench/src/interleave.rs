//! `delta-rt-bench interleave`: the wake-up target measured so that the machine's own drift
//! cancels.
//!
//! On a shared VM the wake-up p99 of an idle timer thread drifts by 2× within a minute, so a
//! floor measured before (or after) the cell cannot tell a 10 % effect. Here one probe thread
//! per core (cyclictest-like, SCHED_FIFO above every thread of the cell) runs in every window,
//! and windows *with* the cell and *without* it alternate, the order reversed every round
//! (F E S | S E F | …) so that a linear drift falls equally on every kind. The probe's wake-ups
//! are kept only inside the cell's steady state (the span its sim-io summary reports), and the
//! floor windows drop the same warm-up. Each kind's histograms are pooled over the rounds; a
//! ratio's 90 % interval comes from resampling whole rounds (bootstrap), and the verdict is
//! "met" only when the whole interval is at or below the limit, "not met" when it is above,
//! "undecided" otherwise.

use anyhow::{Context, Result};
use delta_config::WakeMode;
use delta_rt_support::{Histogram, HistogramRecord, monotonic_ns};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::cell::{self, CellRun, CellSpec};
use crate::floor::{self, FloorThread, ProbeTrace, RtStatus};
use crate::machine::{self, Machine, PhaseLoad};
use crate::pingpong::PingPong;
use crate::report::{S2tTarget, WAKE_RATIO_LIMIT, num, s2t_target};
use crate::stats::{Latency, Recorder};

/// Resamples of the bootstrap; the interval is the 5th to 95th percentile of the ratio.
pub const RESAMPLES: usize = 2000;
/// Fewer complete rounds than this give no verdict: resampling a handful of rounds gives a
/// handful of distinct pools, and an interval that looks tighter than the truth.
pub const MIN_ROUNDS_FOR_VERDICT: usize = 6;
/// Fixed, so that the same windows give the same interval.
const SEED: u64 = 0x0DE1_7A2B_E4C4;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Params {
    pub config: PathBuf,
    pub rate_hz: f64,
    pub window_s: f64,
    pub rounds: usize,
    /// Warm-up left out of every window [s] (the cell's 1000 cycles at the rate).
    pub warm_up_s: f64,
    pub controller: String,
    pub controller_core: usize,
    pub controller_priority: i32,
    pub io_core: usize,
    pub io_priority: i32,
    pub probe_priority: i32,
    pub probe_period_us: f64,
    pub wake_modes: Vec<String>,
    pub spin_lead_us: u32,
    pub resamples: usize,
}

/// One window of the schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Window {
    pub round: usize,
    /// "floor", or the cell's wake mode.
    pub kind: String,
    /// Since the bench started [s].
    pub started_s: f64,
    /// The span the probes were kept over [s].
    pub span_s: f64,
    pub probes: Vec<ProbeRow>,
    pub io_clock_p99_us: Option<f64>,
    pub controller_wake_p99_us: Option<f64>,
    /// The cell run (cell windows).
    pub cell: Option<CellRun>,
    /// Why the window is left out of the pools.
    pub error: Option<String>,
}

/// One probe's share of a window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbeRow {
    pub core: usize,
    /// Wake-ups inside the window's span.
    pub wakes: u64,
    pub p99_us: f64,
    /// Deadlines skipped inside the span.
    pub skipped: u64,
}

/// A pooled p99 ratio with its bootstrap interval.
#[derive(Debug, Clone, PartialEq)]
pub struct RatioEstimate {
    pub numerator_p99_us: f64,
    pub denominator_p99_us: f64,
    pub ratio: f64,
    pub ci90: (f64, f64),
    pub per_round: Vec<f64>,
}

/// Everything [`evaluate`] pools.
pub struct Pooled {
    pub floor_us: Vec<(usize, Latency)>,
    pub floor_drift_p99_us: Vec<(usize, f64, f64)>,
    pub modes: Vec<ModeResult>,
}

/// The histograms of one window, pooled later (not in the report; opaque outside this module).
#[derive(Clone, Default)]
pub struct Material {
    probes: Vec<(usize, Histogram)>,
    io_clock: Option<Histogram>,
    controller_wake: Option<Histogram>,
    compute: Option<Histogram>,
    state_to_torque: Option<Histogram>,
}

impl Material {
    fn probe(&self, core: usize) -> Option<&Histogram> {
        self.probes.iter().find(|(c, _)| *c == core).map(|(_, h)| h)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Met,
    NotMet,
    Undecided,
}

impl Verdict {
    /// From the interval of a ratio over `rounds` complete rounds.
    pub fn of(ci90: (f64, f64), limit: f64, rounds: usize) -> Verdict {
        if rounds < MIN_ROUNDS_FOR_VERDICT {
            Verdict::Undecided
        } else if ci90.1 <= limit {
            Verdict::Met
        } else if ci90.0 > limit {
            Verdict::NotMet
        } else {
            Verdict::Undecided
        }
    }

    pub fn text(self) -> &'static str {
        match self {
            Verdict::Met => "met",
            Verdict::NotMet => "NOT met",
            Verdict::Undecided => "undecided",
        }
    }
}

/// A p99 ratio over the pooled rounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ratio {
    pub name: String,
    pub numerator: String,
    pub denominator: String,
    pub numerator_p99_us: f64,
    pub denominator_p99_us: f64,
    pub ratio: f64,
    /// 5th and 95th percentile of the ratio over resampled rounds.
    pub ci90: (f64, f64),
    pub limit: f64,
    pub verdict: Verdict,
    /// The ratio of each round on its own (rounds with both windows).
    pub per_round: Vec<f64>,
    /// Whether this ratio is the target (the others are context).
    pub target: bool,
}

/// One wake mode, pooled over its windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeResult {
    pub wake: String,
    pub windows: usize,
    pub windows_used: usize,
    pub cycles: u64,
    pub deadline_misses: u64,
    pub late_torque_cycles: u64,
    pub watchdog_trips: u64,
    pub faults: Vec<String>,
    /// (core, probe wake latency with the cell running).
    pub probes_us: Vec<(usize, Latency)>,
    pub io_clock_us: Option<Latency>,
    pub controller_wake_us: Option<Latency>,
    pub compute_us: Option<Latency>,
    pub state_to_torque_us: Option<Latency>,
    pub ratios: Vec<Ratio>,
    pub s2t: Vec<S2tTarget>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InterleavedReport {
    pub bench_version: String,
    pub started_unix_s: u64,
    pub command: String,
    pub source_revision: Option<String>,
    pub out_dir: PathBuf,
    pub machine: Machine,
    pub params: Params,
    pub memory_locked: String,
    /// What the probe threads' real-time setup achieved (first window).
    #[serde(default)]
    pub probe_rt: Vec<RtStatus>,
    pub pingpong: Option<PingPong>,
    pub pingpong_error: Option<String>,
    /// (core, probe wake latency without the cell), pooled over the floor windows.
    pub floor_us: Vec<(usize, Latency)>,
    /// (core, p99 of the floor windows of the first half of the rounds, of the second half)
    /// [µs]: the drift the interleaving cancels.
    pub floor_drift_p99_us: Vec<(usize, f64, f64)>,
    pub windows: Vec<Window>,
    pub modes: Vec<ModeResult>,
    pub load: Vec<PhaseLoad>,
    pub loadavg_at_end: String,
    pub wall_s: f64,
}

/// What the interleaved measurement needs.
pub struct Spec<'a> {
    pub cell: CellSpec<'a>,
    pub rounds: usize,
    pub wake_modes: Vec<WakeMode>,
    pub probes: Vec<FloorThread>,
    pub probe_period: Duration,
    pub warm_up_s: f64,
    pub out_dir: &'a Path,
    pub nproc: usize,
    pub started: Instant,
}

/// What one window measures: the machine alone, or a cell whose controller wakes one way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindowKind {
    Floor,
    Cell(WakeMode),
}

impl WindowKind {
    /// The window's name in the report: `floor`, or the wake mode's.
    pub fn name(self) -> &'static str {
        match self {
            WindowKind::Floor => "floor",
            WindowKind::Cell(wake) => wake.cli_name(),
        }
    }
}

/// The kinds of the windows of round `round`: the floor first in even rounds, last in odd ones.
pub fn round_order(round: usize, modes: &[WakeMode]) -> Vec<WindowKind> {
    let mut order = vec![WindowKind::Floor];
    order.extend(modes.iter().map(|&w| WindowKind::Cell(w)));
    if round % 2 == 1 {
        order.reverse();
    }
    order
}

/// What [`run`] measured.
pub struct Measured {
    pub windows: Vec<Window>,
    pub material: Vec<Material>,
    pub load: Vec<PhaseLoad>,
    pub probe_rt: Vec<RtStatus>,
}

/// Runs the schedule.
pub fn run(spec: &Spec) -> Result<Measured> {
    let mut probe_rt = Vec::new();
    let mut windows = Vec::new();
    let mut material = Vec::new();
    let mut load = Vec::new();
    let window_s = spec.cell.duration_s;
    // Probe wake-ups of one window, with room for the cell's start and stop.
    let capacity = ((window_s + 60.0) / spec.probe_period.as_secs_f64()).ceil() as usize;
    for round in 0..spec.rounds {
        for window in round_order(round, &spec.wake_modes) {
            let kind = window.name();
            eprintln!(
                "delta-rt-bench: round {}/{}: {kind} window, {window_s} s",
                round + 1,
                spec.rounds
            );
            let started_s = spec.started.elapsed().as_secs_f64();
            let meter = machine::CpuMeter::start(&format!("round {} {kind}", round + 1));
            let stop = Arc::new(AtomicBool::new(false));
            let t0 = monotonic_ns();
            let handles = floor::probe(&spec.probes, spec.probe_period, capacity, &stop)?;
            let cell_run = match window {
                WindowKind::Floor => {
                    std::thread::sleep(Duration::from_secs_f64(window_s));
                    None
                }
                WindowKind::Cell(wake) => {
                    let dir = spec.out_dir.join(format!("round{}-{kind}", round + 1));
                    let tag = format!("i{round}{}", &kind[..1]);
                    Some(cell::run(&spec.cell, wake, &dir, &tag, false))
                }
            };
            let t1 = monotonic_ns();
            stop.store(true, Ordering::Relaxed);
            let traces: Vec<ProbeTrace> = handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .map_err(|_| anyhow::anyhow!("a probe thread panicked"))?
                })
                .collect::<Result<_>>()?;
            load.push(meter.stop(spec.nproc));
            if probe_rt.is_empty() {
                probe_rt = traces.iter().map(|t| t.rt.clone()).collect();
            }
            let (w, m) = match cell_run {
                None => {
                    let from = t0 + (spec.warm_up_s * 1e9) as u64;
                    floor_window(round, started_s, &traces, from, t1)
                }
                Some(r) => cell_window(round, kind, started_s, &traces, r),
            };
            if let Some(e) = &w.error {
                eprintln!("delta-rt-bench: round {} {kind}: {e}", round + 1);
            }
            windows.push(w);
            material.push(m);
        }
    }
    Ok(Measured {
        windows,
        material,
        load,
        probe_rt,
    })
}

type ProbeHistograms = Vec<(usize, Histogram)>;

fn probe_rows(traces: &[ProbeTrace], from: u64, until: u64) -> (ProbeHistograms, Vec<ProbeRow>) {
    let mut hists = Vec::new();
    let mut rows = Vec::new();
    for t in traces {
        let (rec, skipped) = t.window(from, until);
        rows.push(ProbeRow {
            core: t.rt.core,
            wakes: rec.count(),
            p99_us: rec.latency().p99,
            skipped,
        });
        hists.push((t.rt.core, rec.hist));
    }
    (hists, rows)
}

fn floor_window(
    round: usize,
    started_s: f64,
    traces: &[ProbeTrace],
    from: u64,
    until: u64,
) -> (Window, Material) {
    let (hists, rows) = probe_rows(traces, from, until);
    let error = traces
        .iter()
        .find(|t| t.dropped > 0)
        .map(|t| format!("probe on core {} dropped {} wake-ups", t.rt.core, t.dropped));
    (
        Window {
            round,
            kind: "floor".into(),
            started_s,
            span_s: until.saturating_sub(from) as f64 / 1e9,
            probes: rows,
            io_clock_p99_us: None,
            controller_wake_p99_us: None,
            cell: None,
            error,
        },
        Material {
            probes: hists,
            ..Material::default()
        },
    )
}

/// The steady-state parts of the two summaries a cell run wrote.
struct Steady {
    from_ns: u64,
    until_ns: u64,
    io_clock: Histogram,
    controller_wake: Histogram,
    compute: Histogram,
    state_to_torque: Histogram,
}

fn read_steady(out_dir: &Path) -> Result<Steady> {
    let (c, i) = cell::read_summaries(out_dir)?;
    let hist = |r: &HistogramRecord, who: &str, key: &str| -> Result<Histogram> {
        Histogram::from_record(r).with_context(|| format!("{who} steady_state_histograms.{key}"))
    };
    let (ch, ih) = (&c.steady_state_histograms, &i.steady_state_histograms);
    Ok(Steady {
        from_ns: ih.from_ns,
        until_ns: ih.until_ns,
        io_clock: hist(&ih.wake_latency, "sim-io", "wake_latency")?,
        controller_wake: hist(&ch.wake_latency, "controller", "wake_latency")?,
        compute: hist(&ch.compute, "controller", "compute")?,
        state_to_torque: hist(&ch.state_to_torque, "controller", "state_to_torque")?,
    })
}

fn cell_window(
    round: usize,
    kind: &str,
    started_s: f64,
    traces: &[ProbeTrace],
    run: Result<CellRun>,
) -> (Window, Material) {
    let mut w = Window {
        round,
        kind: kind.into(),
        started_s,
        span_s: 0.0,
        probes: Vec::new(),
        io_clock_p99_us: None,
        controller_wake_p99_us: None,
        cell: None,
        error: None,
    };
    let run = match run {
        Ok(r) => r,
        Err(e) => {
            w.error = Some(delta_rt_support::log::error_line(e.as_ref()));
            return (w, Material::default());
        }
    };
    let steady = read_steady(&run.out_dir);
    w.error = run.error.clone();
    w.cell = Some(run);
    let s = match steady {
        Ok(s) if s.from_ns > 0 && s.until_ns > s.from_ns => s,
        Ok(_) => {
            w.error
                .get_or_insert_with(|| "the cell never left its warm-up".into());
            return (w, Material::default());
        }
        Err(e) => {
            w.error
                .get_or_insert_with(|| delta_rt_support::log::error_line(e.as_ref()));
            return (w, Material::default());
        }
    };
    let (hists, rows) = probe_rows(traces, s.from_ns, s.until_ns);
    if let Some(t) = traces.iter().find(|t| t.dropped > 0) {
        w.error.get_or_insert_with(|| {
            format!("probe on core {} dropped {} wake-ups", t.rt.core, t.dropped)
        });
    }
    w.span_s = (s.until_ns - s.from_ns) as f64 / 1e9;
    w.probes = rows;
    w.io_clock_p99_us = p99_us(&s.io_clock);
    w.controller_wake_p99_us = p99_us(&s.controller_wake);
    (
        w,
        Material {
            probes: hists,
            io_clock: Some(s.io_clock),
            controller_wake: Some(s.controller_wake),
            compute: Some(s.compute),
            state_to_torque: Some(s.state_to_torque),
        },
    )
}

/// splitmix64: a small deterministic generator for the resampling.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn p99_us(h: &Histogram) -> Option<f64> {
    h.value_at_quantile(0.99).map(|v| v as f64 / 1000.0)
}

fn pooled<'a>(hists: impl Iterator<Item = &'a Histogram>) -> Histogram {
    let mut all = Histogram::new();
    for h in hists {
        all.merge(h);
    }
    all
}

/// The p99 ratio numerator ÷ denominator over rounds, each round a (numerator, denominator)
/// pair of histograms; `None` without any complete round.
pub fn ratio_of(pairs: &[(&Histogram, &Histogram)], resamples: usize) -> Option<RatioEstimate> {
    if pairs.is_empty() {
        return None;
    }
    let num = pooled(pairs.iter().map(|p| p.0));
    let den = pooled(pairs.iter().map(|p| p.1));
    let (n, d) = (p99_us(&num)?, p99_us(&den)?);
    if d <= 0.0 {
        return None;
    }
    let per_round = pairs
        .iter()
        .filter_map(|(a, b)| Some(p99_us(a)? / p99_us(b)?.max(f64::MIN_POSITIVE)))
        .collect();
    let mut rng = SplitMix(SEED);
    let mut ratios: Vec<f64> = (0..resamples)
        .filter_map(|_| {
            let picks: Vec<usize> = (0..pairs.len()).map(|_| rng.below(pairs.len())).collect();
            let n = p99_us(&pooled(picks.iter().map(|&i| pairs[i].0)))?;
            let d = p99_us(&pooled(picks.iter().map(|&i| pairs[i].1)))?;
            (d > 0.0).then_some(n / d)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let at = |q: f64| {
        if ratios.is_empty() {
            f64::NAN
        } else {
            ratios[((q * (ratios.len() - 1) as f64).round() as usize).min(ratios.len() - 1)]
        }
    };
    Some(RatioEstimate {
        numerator_p99_us: n,
        denominator_p99_us: d,
        ratio: n / d,
        ci90: (at(0.05), at(0.95)),
        per_round,
    })
}

/// Pools the windows: the floor per core and every wake mode with its ratios.
pub fn evaluate(
    params: &Params,
    windows: &[Window],
    material: &[Material],
    pingpong: Option<&PingPong>,
) -> Pooled {
    let used = |i: usize| windows[i].error.is_none();
    let floor_of = |round: usize| {
        (0..windows.len())
            .find(|&i| windows[i].round == round && windows[i].kind == "floor" && used(i))
            .map(|i| &material[i])
    };
    let cores = [params.controller_core, params.io_core];
    let cores: Vec<usize> = cores
        .iter()
        .enumerate()
        .filter(|(i, c)| *i == 0 || **c != cores[0])
        .map(|(_, c)| *c)
        .collect();
    let latency = |h: &Histogram| Recorder::from_histogram(h).latency();
    let floor_us = cores
        .iter()
        .map(|&c| {
            let h = pooled((0..params.rounds).filter_map(|r| floor_of(r)?.probe(c)));
            (c, latency(&h))
        })
        .collect();
    let half = params.rounds / 2;
    let drift = cores
        .iter()
        .map(|&c| {
            let p = |rs: std::ops::Range<usize>| {
                p99_us(&pooled(rs.filter_map(|r| floor_of(r)?.probe(c)))).unwrap_or(f64::NAN)
            };
            (c, p(0..half), p(half..params.rounds))
        })
        .collect();
    let modes = params
        .wake_modes
        .iter()
        .map(|wake| {
            let mine: Vec<usize> = (0..windows.len())
                .filter(|&i| &windows[i].kind == wake)
                .collect();
            let ok: Vec<usize> = mine.iter().copied().filter(|&i| used(i)).collect();
            let figures = || mine.iter().filter_map(|&i| windows[i].cell.as_ref()?.figures.as_ref());
            let mut faults: Vec<String> = mine
                .iter()
                .filter_map(|&i| windows[i].cell.as_ref())
                .flat_map(|c| c.deltactl_faults.iter().cloned())
                .collect();
            faults.dedup();
            let m = |i: usize| &material[i];
            let pool = |f: &dyn Fn(&Material) -> Option<&Histogram>| {
                let hs: Vec<&Histogram> = ok.iter().filter_map(|&i| f(m(i))).collect();
                (!hs.is_empty()).then(|| pooled(hs.into_iter()))
            };
            let probes_us = cores
                .iter()
                .filter_map(|&c| Some((c, latency(&pool(&|x| x.probe(c))?))))
                .collect();
            let ratio = |name: &str,
                         numerator: &str,
                         denominator: &str,
                         target: bool,
                         num_of: &dyn Fn(&Material) -> Option<&Histogram>,
                         den_core: usize| {
                let pairs: Vec<(&Histogram, &Histogram)> = ok
                    .iter()
                    .filter_map(|&i| {
                        Some((num_of(m(i))?, floor_of(windows[i].round)?.probe(den_core)?))
                    })
                    .collect();
                let e = ratio_of(&pairs, params.resamples)?;
                Some(Ratio {
                    name: name.into(),
                    numerator: numerator.into(),
                    denominator: denominator.into(),
                    numerator_p99_us: e.numerator_p99_us,
                    denominator_p99_us: e.denominator_p99_us,
                    ratio: e.ratio,
                    ci90: e.ci90,
                    limit: WAKE_RATIO_LIMIT,
                    verdict: Verdict::of(e.ci90, WAKE_RATIO_LIMIT, pairs.len()),
                    per_round: e.per_round,
                    target,
                })
            };
            let (cc, ic) = (params.controller_core, params.io_core);
            let mut ratios = Vec::new();
            ratios.extend(ratio(
                &format!("probe on the controller's core {cc}: with the cell ÷ without"),
                &format!("probe core {cc}, cell running"),
                &format!("probe core {cc}, no cell"),
                true,
                &|x| x.probe(cc),
                cc,
            ));
            if ic != cc {
                ratios.extend(ratio(
                    &format!("probe on the I/O core {ic}: with the cell ÷ without"),
                    &format!("probe core {ic}, cell running"),
                    &format!("probe core {ic}, no cell"),
                    false,
                    &|x| x.probe(ic),
                    ic,
                ));
            }
            ratios.extend(ratio(
                &format!("sim-io clock thread (core {ic}) ÷ probe core {ic} without the cell"),
                "sim-io clock wake, cell running",
                &format!("probe core {ic}, no cell"),
                false,
                &|x| x.io_clock.as_ref(),
                ic,
            ));
            ratios.extend(ratio(
                &format!("controller wake (state stamp → sample in hand) ÷ probe core {cc} without the cell"),
                "controller wake",
                &format!("probe core {cc}, no cell"),
                false,
                &|x| x.controller_wake.as_ref(),
                cc,
            ));
            let compute = pool(&|x| x.compute.as_ref());
            let s2t_h = pool(&|x| x.state_to_torque.as_ref());
            let mut s2t = Vec::new();
            if let (Some(c), Some(t)) = (&compute, &s2t_h) {
                let (c50, t50) = (latency(c).p50, latency(t).p50);
                if let Some(r) = pingpong.and_then(|p| p.round_trip()) {
                    s2t.push(s2t_target("raw iceoryx2 round trip p50", r.p50, c50, t50));
                }
                if let Some(r) = pingpong.and_then(|p| p.forward()) {
                    s2t.push(s2t_target("raw iceoryx2 one-way (ping→pong) p50", r.p50, c50, t50));
                }
            }
            ModeResult {
                wake: wake.clone(),
                windows: mine.len(),
                windows_used: ok.len(),
                cycles: figures().map(|f| f.cycles).sum(),
                deadline_misses: figures().map(|f| f.deadline_misses).sum(),
                late_torque_cycles: figures().map(|f| f.late_torque_cycles).sum(),
                watchdog_trips: figures()
                    .map(|f| f.watchdog_trips.unwrap_or(u64::from(f.watchdog_tripped)))
                    .sum(),
                faults,
                probes_us,
                io_clock_us: pool(&|x| x.io_clock.as_ref()).map(|h| latency(&h)),
                controller_wake_us: pool(&|x| x.controller_wake.as_ref()).map(|h| latency(&h)),
                compute_us: compute.as_ref().map(latency),
                state_to_torque_us: s2t_h.as_ref().map(latency),
                ratios,
                s2t,
            }
        })
        .collect();
    Pooled {
        floor_us,
        floor_drift_p99_us: drift,
        modes,
    }
}

fn ci(r: &Ratio) -> String {
    format!("{:.2} – {:.2}", r.ci90.0, r.ci90.1)
}

impl InterleavedReport {
    /// Whether every measuring thread got what it asked for: the probes pinned and SCHED_FIFO,
    /// and no cell process degraded.
    pub fn realtime_line(&self) -> String {
        let mut parts: Vec<String> = self
            .probe_rt
            .iter()
            .map(|r| {
                format!(
                    "probe core {}: pinned {}, SCHED_FIFO {} {}",
                    r.core, r.pinned, r.fifo_priority, r.sched_fifo
                )
            })
            .collect();
        let figures: Vec<&crate::cell::CellFigures> = self
            .windows
            .iter()
            .filter_map(|w| w.cell.as_ref()?.figures.as_ref())
            .collect();
        let degraded =
            |f: &dyn Fn(&crate::cell::CellFigures) -> bool| figures.iter().filter(|x| f(x)).count();
        parts.push(format!(
            "cell windows with a degraded controller: {} of {}, with a degraded sim-io: {}",
            degraded(&|f| f.controller_realtime_degraded),
            figures.len(),
            degraded(&|f| f.io_realtime_degraded)
        ));
        if figures.iter().any(|f| f.debug_build) {
            parts.push("DEBUG BUILD in a cell: the figures mean nothing".into());
        }
        parts.join("; ")
    }

    pub fn text(&self) -> String {
        let mut s = String::new();
        let p = &self.params;
        let _ = writeln!(
            s,
            "\ndelta-rt-bench interleave: {} rounds of {} s windows (floor, {}), warm-up {} s left out",
            p.rounds,
            p.window_s,
            p.wake_modes.join(", "),
            p.warm_up_s
        );
        let _ = writeln!(s, "machine: {}", self.machine.one_line());
        let _ = writeln!(s, "real-time: {}", self.realtime_line());
        let _ = writeln!(s, "memory locked (probes): {}", self.memory_locked);
        for (core, l) in &self.floor_us {
            let _ = writeln!(
                s,
                "floor (probe, no cell) core {core}: p50 {} p99 {} max {} over {} wake-ups",
                num(l.p50),
                num(l.p99),
                num(l.max),
                l.count
            );
        }
        for (core, a, b) in &self.floor_drift_p99_us {
            let _ = writeln!(
                s,
                "floor drift core {core}: p99 {} µs in the first half of the rounds, {} µs in the second",
                num(*a),
                num(*b)
            );
        }
        for m in &self.modes {
            let _ = writeln!(
                s,
                "--wake {}: {}/{} windows used, {} cycles, {} deadline misses, {} cycles without fresh torque, {} watchdog trips",
                m.wake,
                m.windows_used,
                m.windows,
                m.cycles,
                m.deadline_misses,
                m.late_torque_cycles,
                m.watchdog_trips
            );
            for r in &m.ratios {
                let _ = writeln!(
                    s,
                    "  {}{}: {} / {} µs = {:.3} (90 % interval {}): {}",
                    if r.target { "TARGET " } else { "" },
                    r.name,
                    num(r.numerator_p99_us),
                    num(r.denominator_p99_us),
                    r.ratio,
                    ci(r),
                    r.verdict.text()
                );
            }
            for t in &m.s2t {
                let _ = writeln!(
                    s,
                    "  state-to-torque p50 {} µs vs {} {} + compute {} + 1 = {} µs: {}",
                    num(t.state_to_torque_p50_us),
                    t.reference,
                    num(t.reference_us),
                    num(t.compute_p50_us),
                    num(t.bound_us),
                    if t.met { "met" } else { "NOT met" }
                );
            }
        }
        let failed: Vec<&Window> = self.windows.iter().filter(|w| w.error.is_some()).collect();
        for w in failed {
            let _ = writeln!(
                s,
                "left out: round {} {}: {}",
                w.round + 1,
                w.kind,
                w.error.as_deref().unwrap_or("")
            );
        }
        s
    }

    pub fn markdown(&self, title: &str) -> String {
        let mut s = String::new();
        let p = &self.params;
        let _ = writeln!(s, "#### {title}\n");
        let _ = writeln!(
            s,
            "`{}`; source {}; {} rounds × (floor + {}) windows of {} s, warm-up {} s left out; probes \
             SCHED_FIFO {} every {} µs on cores {} and {}; controller core {} (FIFO {}), I/O core {} (FIFO {}); \
             {} resamples; wall {:.0} s; load average at the end {}.\n",
            self.command,
            self.source_revision.as_deref().unwrap_or("unknown"),
            p.rounds,
            p.wake_modes.join(" + "),
            p.window_s,
            p.warm_up_s,
            p.probe_priority,
            p.probe_period_us,
            p.controller_core,
            p.io_core,
            p.controller_core,
            p.controller_priority,
            p.io_core,
            p.io_priority,
            p.resamples,
            self.wall_s,
            self.loadavg_at_end
        );
        let busiest = self
            .load
            .iter()
            .map(|l| l.other_share)
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max);
        let _ = writeln!(
            s,
            "Real-time: {}; memory locked (probes): {}.\n\nOther load, busiest window: {:.1} % of the machine. Floor drift (p99 of the floor \
             windows, first half of the rounds → second half): {}.\n",
            self.realtime_line(),
            self.memory_locked,
            busiest * 100.0,
            self.floor_drift_p99_us
                .iter()
                .map(|(c, a, b)| format!("core {c} {} → {} µs", num(*a), num(*b)))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(
            s,
            "| wake | ratio of p99s | numerator [µs] | denominator [µs] | ratio | 90 % interval | rounds alone (min – max) | verdict (≤ {:.2}) |",
            WAKE_RATIO_LIMIT
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---|");
        for m in &self.modes {
            for r in &m.ratios {
                let lo = r.per_round.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = r
                    .per_round
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max);
                let _ = writeln!(
                    s,
                    "| {} | {}{} | {} | {} | {:.3} | {} | {:.2} – {:.2} | {} |",
                    m.wake,
                    if r.target { "**target**: " } else { "" },
                    r.name,
                    num(r.numerator_p99_us),
                    num(r.denominator_p99_us),
                    r.ratio,
                    ci(r),
                    lo,
                    hi,
                    r.verdict.text()
                );
            }
        }
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "| wake | windows used | cycles | deadline misses | without fresh torque | watchdog trips | controller wake p50 / p99 [µs] | compute p50 / p99 [µs] | state-to-torque p50 / p99 [µs] |"
        );
        let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        let pair = |l: &Option<Latency>| {
            l.as_ref()
                .map_or("–".into(), |l| format!("{} / {}", num(l.p50), num(l.p99)))
        };
        for m in &self.modes {
            let _ = writeln!(
                s,
                "| {} | {}/{} | {} | {} | {} | {} | {} | {} | {} |",
                m.wake,
                m.windows_used,
                m.windows,
                m.cycles,
                m.deadline_misses,
                m.late_torque_cycles,
                m.watchdog_trips,
                pair(&m.controller_wake_us),
                pair(&m.compute_us),
                pair(&m.state_to_torque_us)
            );
        }
        let _ = writeln!(s);
        for m in &self.modes {
            for t in &m.s2t {
                let _ = writeln!(
                    s,
                    "- `--wake {}`: state-to-torque p50 {} µs against {} {} + compute p50 {} + 1 = {} µs: {}.",
                    m.wake,
                    num(t.state_to_torque_p50_us),
                    t.reference,
                    num(t.reference_us),
                    num(t.compute_p50_us),
                    num(t.bound_us),
                    if t.met { "met" } else { "not met" }
                );
            }
        }
        let left_out: Vec<String> = self
            .windows
            .iter()
            .filter_map(|w| {
                Some(format!(
                    "round {} {}: {}",
                    w.round + 1,
                    w.kind,
                    w.error.as_ref()?
                ))
            })
            .collect();
        if !left_out.is_empty() {
            let _ = writeln!(s, "\nLeft out of the pools: {}.", left_out.join("; "));
        }
        s
    }
}

/// The spread of the target ratios over several interleaved runs, as Markdown.
pub fn markdown_spread(runs: &[InterleavedReport]) -> String {
    let mut s = String::new();
    let _ = write!(s, "| wake | ratio of p99s |");
    for i in 0..runs.len() {
        let _ = write!(s, " run {} |", i + 1);
    }
    let _ = writeln!(s);
    let _ = write!(s, "|---|---|");
    for _ in runs {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s);
    let Some(first) = runs.first() else {
        return s;
    };
    for m in &first.modes {
        for (k, r) in m.ratios.iter().enumerate() {
            let _ = write!(
                s,
                "| {} | {}{} |",
                m.wake,
                if r.target { "**target**: " } else { "" },
                r.name
            );
            for run in runs {
                let cell = run
                    .modes
                    .iter()
                    .find(|x| x.wake == m.wake)
                    .and_then(|x| x.ratios.get(k))
                    .map_or("–".into(), |r| {
                        format!("{:.2} ({}) {}", r.ratio, ci(r), r.verdict.text())
                    });
                let _ = write!(s, " {cell} |");
            }
            let _ = writeln!(s);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hist(values: impl IntoIterator<Item = u64>) -> Histogram {
        let mut h = Histogram::new();
        for v in values {
            h.record(v);
        }
        h
    }

    #[test]
    fn the_order_reverses_every_round() {
        let modes = [WakeMode::Event, WakeMode::Spin];
        let names = |round| -> Vec<&str> {
            round_order(round, &modes)
                .into_iter()
                .map(WindowKind::name)
                .collect()
        };
        assert_eq!(names(0), ["floor", "event", "spin"]);
        assert_eq!(names(1), ["spin", "event", "floor"]);
        assert_eq!(names(2), ["floor", "event", "spin"]);
    }

    #[test]
    fn verdicts_need_the_whole_interval_on_one_side() {
        assert_eq!(Verdict::of((0.9, 1.09), 1.1, 6), Verdict::Met);
        assert_eq!(Verdict::of((0.9, 1.2), 1.1, 6), Verdict::Undecided);
        assert_eq!(Verdict::of((1.11, 1.2), 1.1, 6), Verdict::NotMet);
        // Too few rounds for the interval to mean anything.
        assert_eq!(Verdict::of((0.9, 1.09), 1.1, 5), Verdict::Undecided);
        assert_eq!(Verdict::of((1.11, 1.2), 1.1, 2), Verdict::Undecided);
    }

    #[test]
    fn equal_rounds_give_a_ratio_of_one_and_a_tight_interval() {
        let a = hist(1_000..=100_000);
        let pairs: Vec<(&Histogram, &Histogram)> = (0..8).map(|_| (&a, &a)).collect();
        let e = ratio_of(&pairs, 500).unwrap();
        assert_eq!(e.numerator_p99_us, e.denominator_p99_us);
        assert_eq!((e.ratio, e.ci90), (1.0, (1.0, 1.0)));
        assert_eq!(e.per_round, vec![1.0; 8]);
    }

    #[test]
    fn a_drift_shared_by_both_sides_cancels_and_a_real_effect_shows() {
        // The machine's p99 doubles from the first round to the last; the numerator is the
        // same machine plus 30 %.
        let rounds: Vec<(Histogram, Histogram)> = (0..8u64)
            .map(|r| {
                let scale = 100 + r * 100 / 7;
                let base = hist((1..=10_000u64).map(|v| v * scale));
                let more = hist((1..=10_000u64).map(|v| v * scale * 13 / 10));
                (more, base)
            })
            .collect();
        let pairs: Vec<(&Histogram, &Histogram)> = rounds.iter().map(|(a, b)| (a, b)).collect();
        let e = ratio_of(&pairs, 500).unwrap();
        assert!((e.ratio - 1.3).abs() < 0.05, "{}", e.ratio);
        assert!(e.ci90.0 > 1.2 && e.ci90.1 < 1.4, "{:?}", e.ci90);
        assert!(e.per_round.iter().all(|x| (x - 1.3).abs() < 0.05));
        assert_eq!(Verdict::of(e.ci90, WAKE_RATIO_LIMIT, 8), Verdict::NotMet);
        // Without the effect, the same drift leaves the ratio at 1.
        let same: Vec<(&Histogram, &Histogram)> = rounds.iter().map(|(_, b)| (b, b)).collect();
        let e = ratio_of(&same, 500).unwrap();
        assert_eq!((e.ratio, e.ci90), (1.0, (1.0, 1.0)));
        assert_eq!(ratio_of(&[], 10), None);
    }

    #[test]
    fn a_probe_trace_keeps_only_its_window() {
        let t = ProbeTrace {
            rt: crate::floor::RtStatus {
                core: 1,
                fifo_priority: 90,
                pinned: "yes".into(),
                sched_fifo: "yes".into(),
                memory_locked: "yes".into(),
            },
            wakes: vec![(100, 5), (200, 7), (300, 9), (400, 11)],
            overruns: vec![(200, 2), (400, 1)],
            dropped: 0,
        };
        let (rec, skipped) = t.window(200, 400);
        assert_eq!((rec.count(), skipped), (2, 2));
        assert_eq!(rec.latency().max, 0.009);
    }
}
