//! `delta-controller`: wakes on fresh joint state, runs one control law, publishes torque and
//! status every cycle, and counts a miss whenever the torque is late for its cycle.
//!
//! Open ports → configure the real-time thread → loop { wait for state k → drain setpoints →
//! model and limit check → the law's torque → publish torque k → finish the step (the law's
//! post_update with the GL tails of k + 1, statistics) → publish status } → summary.

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_alloc_counter::CountingAllocator;
use delta_config::WakeMode;
use delta_control::{Controller, ControllerKind};
use delta_controller::{
    ChunkVerdict, ControllerCore, HandoverLimits, Offer, ReferenceSource, SpinSchedule,
    checked_model,
};
use delta_protocol::services::{self, IO_DEAD, IO_STOPPED, STATE_READY, TORQUE_READY};
use delta_protocol::{
    ControlLaw as WireLaw, ControllerMode, ControllerStatus, Epoch, FaultCode, FaultRecord, Header,
    IoStatus, JointSetpoint, JointState, PlannerVerdict, TorqueCommand,
};
use delta_robot::{DeltaModel, PlantState};
use delta_rt_support::{CycleStats, Histogram, HistogramRecord, monotonic_ns, shutdown};
use delta_service::{
    AllocationWindow, Cell, CommonArgs, LatencyUs, connect_new_subscribers, publish,
    realtime_config, wait_event, write_summary,
};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// While a lockstep controller waits for setpoints it re-publishes its status this often.
const STATUS_REPUBLISH: Duration = Duration::from_millis(50);

#[derive(Parser, Debug)]
#[command(
    name = "delta-controller",
    version,
    about = "delta-rt controller process"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Control law.
    #[arg(long, value_enum, default_value = "abf-ntsmc")]
    controller: LawArg,
    /// Gain profile from the configuration.
    #[arg(long, default_value = "recommended")]
    profile: String,
    /// `lockstep` waits for the setpoint of every cycle instead of holding; no real-time setup.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockArg,
    /// Control rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Write the torque, the measured position and the reference of every cycle to FILE (CSV) when
    /// the controller ends.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// Override [controller].wake: `event` or `spin`.
    #[arg(long, value_enum)]
    wake: Option<WakeArg>,
    /// Cycles the torque trace holds (preallocated).
    #[arg(long, default_value_t = 200_000)]
    trace_cycles: usize,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum LawArg {
    Pid,
    Fopid,
    Instsmc,
    AbfNtsmc,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum WakeArg {
    Event,
    Spin,
}

impl From<WakeArg> for WakeMode {
    fn from(w: WakeArg) -> Self {
        match w {
            WakeArg::Event => WakeMode::Event,
            WakeArg::Spin => WakeMode::Spin,
        }
    }
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum ClockArg {
    Realtime,
    Lockstep,
}

impl LawArg {
    fn kind(self) -> ControllerKind {
        match self {
            LawArg::Pid => ControllerKind::Pid,
            LawArg::Fopid => ControllerKind::Fopid,
            LawArg::Instsmc => ControllerKind::Instsmc,
            LawArg::AbfNtsmc => ControllerKind::AbfNtsmc,
        }
    }
    fn wire(self) -> WireLaw {
        match self {
            LawArg::Pid => WireLaw::Pid,
            LawArg::Fopid => WireLaw::Fopid,
            LawArg::Instsmc => WireLaw::Instsmc,
            LawArg::AbfNtsmc => WireLaw::AbfNtsmc,
        }
    }
}

/// What the controller reports when it ends.
#[derive(Serialize)]
struct Summary {
    controller: &'static str,
    profile: String,
    clock: &'static str,
    cycles: u64,
    rms_error_rad: [f64; 3],
    max_error_rad: [f64; 3],
    rms_torque_nm: [f64; 3],
    deadline_misses: u64,
    hold_cycles: u64,
    rejected_states: u64,
    rejected_chunks: u64,
    /// New planner streams refused because they did not start where the reference was.
    refused_streams: u64,
    /// Planner hand-overs (a successor continuing the stream).
    handovers: u64,
    /// Times the law was frozen because the I/O process latched a fault, and the cycles it
    /// stayed frozen (no torque, no step).
    freezes: u64,
    frozen_cycles: u64,
    wake_latency_us: LatencyUs,
    compute_us: LatencyUs,
    /// From the I/O process publishing state k to this process publishing torque k.
    state_to_torque_us: LatencyUs,
    slack_min_us: f64,
    /// Heap allocations on the cycle thread after the warm-up, and over how many cycles.
    steady_state_allocations: u64,
    counted_cycles: u64,
    /// Connections to new subscribers that failed (the sample went to the others).
    connection_failures: u64,
    /// The longest `connect_new_subscribers` call (bounded by `[ipc].cycle_creation_timeout_ms`
    /// per broken subscriber) [µs].
    longest_connection_update_us: f64,
    /// States never computed (overwritten while the controller was late, or rejected); part of
    /// `deadline_misses`.
    skipped_cycles: u64,
    realtime_degraded: bool,
    debug_build: bool,
    /// `deltactl doctor`'s verdict on this machine at start (fast checks, no latency probe).
    machine_verdict: delta_doctor::Verdict,
    /// Names of the machine checks that were not ok.
    machine_issues: Vec<String>,
    fault: Option<String>,
    /// The three latency distributions of the cycles after the warm-up, bucket by bucket, so
    /// that short runs can be pooled afterwards (`delta-rt-bench --interleave`).
    steady_state_histograms: SteadyStateHistograms,
}

/// Latency histograms recorded only once the warm-up is over (the allocation count's window).
#[derive(Serialize)]
struct SteadyStateHistograms {
    /// Computed cycles before the first one recorded here.
    warm_up_cycles: u64,
    wake_latency: HistogramRecord,
    compute: HistogramRecord,
    state_to_torque: HistogramRecord,
}

/// Preallocated cycle trace: the cycle loop writes into it, the file is written at the end.
/// One row per computed cycle: the torque, the measured position and the reference (position
/// and rate), which is what `deltactl run` needs to find station arrivals and their errors.
struct Trace {
    rows: Vec<TraceRow>,
}

#[derive(Clone, Copy)]
struct TraceRow {
    cycle: u64,
    tau: [f64; 3],
    q: [f64; 3],
    q_ref: [f64; 3],
    qdot_ref: [f64; 3],
}

impl Trace {
    fn with_capacity(n: usize) -> Self {
        Self {
            rows: Vec::with_capacity(n),
        }
    }
    fn record(&mut self, row: TraceRow) {
        if self.rows.len() < self.rows.capacity() {
            self.rows.push(row);
        }
    }
    fn write(&self, path: &std::path::Path) -> Result<()> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("creating the torque trace {}", path.display()))?;
        let mut w = std::io::BufWriter::new(file);
        writeln!(
            w,
            "cycle,tau1,tau2,tau3,q1,q2,q3,q_ref1,q_ref2,q_ref3,qdot_ref1,qdot_ref2,qdot_ref3"
        )?;
        for r in &self.rows {
            // `{:?}` prints the shortest representation that reads back to the same f64.
            write!(w, "{}", r.cycle)?;
            for v in r.tau.iter().chain(&r.q).chain(&r.q_ref).chain(&r.qdot_ref) {
                write!(w, ",{v:?}")?;
            }
            writeln!(w)?;
        }
        w.flush()?;
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("delta-controller: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.rate)?;
    let gains = cfg.profile(&args.profile).context("--profile")?;
    let model = DeltaModel::new(cfg.robot.geometry, &cfg.robot.mass, 0.0);
    let law = Controller::new(args.controller.kind(), gains, model, period_s);
    let c = &cfg.runtime.controller;
    let limits = HandoverLimits {
        deceleration_radps2: c.hold_deceleration_radps2,
        position_tolerance_rad: c.continuity_position_rad,
        velocity_tolerance_radps: c.continuity_velocity_radps,
    };
    let mut core = ControllerCore::new(law, period_s, cfg.cell.torque_limit_nm, limits);
    let debug_build = delta_rt_support::warn_if_debug_build("delta-controller");
    // The fast checks of `deltactl doctor` (no latency probe): a degraded machine is logged and
    // reported in the summary and in `ControllerStatus.machine_verdict`, never silent.
    let machine = delta_doctor::run_fast_checks(
        &delta_doctor::SystemView::host(),
        &delta_doctor::Target::for_controller(cfg),
    );
    machine.log("delta-controller", args.clock != ClockArg::Lockstep);
    let machine_code = machine.verdict.machine_verdict().code();

    let node = cell.node("controller")?;
    // Room for a stall of a few cycles: every state that arrives is validated and counted.
    let state_sub = services::joint_state(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .map_err(|e| anyhow::anyhow!("io/state subscriber: {e:?}"))?;
    let state_ready = services::state_ready(&node, &cell.name)?
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("io/state_ready listener: {e:?}"))?;
    // The I/O process's latched faults: while one holds the drives, the law is frozen.
    let io_status_sub = services::io_status(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .map_err(|e| anyhow::anyhow!("io/status subscriber: {e:?}"))?;
    let setpoint_sub = services::setpoints(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(64)
        .create()
        .map_err(|e| anyhow::anyhow!("plan/setpoints subscriber: {e:?}"))?;
    let lockstep = args.clock == ClockArg::Lockstep;
    // Only a lockstep controller waits for setpoints; a listener nobody drains would fill its
    // socket and make every planner notification fail.
    let setpoints_ready = match lockstep {
        true => Some(
            services::setpoints_ready(&node, &cell.name)?
                .listener_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("plan/setpoints_ready listener: {e:?}"))?,
        ),
        false => None,
    };
    let torque_service = services::torque_command(&node, &cell.name)?;
    let torque_publisher = torque_service
        .publisher_builder()
        .set_degradation_handler(delta_service::count_failed_connections);
    let torque_pub = torque_publisher.create().map_err(|e| {
        anyhow::anyhow!(
            "cannot publish on {}: {e:?}. The torque service admits exactly one publisher: another \
             controller of cell '{}' is running (see `deltactl status`); stop it first",
            cell.name.ctrl_torque(),
            cell.name
        )
    })?;
    let torque_ready = services::torque_ready(&node, &cell.name)?
        .notifier_builder()
        .default_event_id(TORQUE_READY)
        .create()
        .map_err(|e| anyhow::anyhow!("ctrl/torque_ready notifier: {e:?}"))?;
    let status_pub = services::controller_status(&node, &cell.name)?
        .publisher_builder()
        .set_degradation_handler(delta_service::count_failed_connections)
        .create()
        .map_err(|e| anyhow::anyhow!("ctrl/status publisher: {e:?}"))?;

    let epoch = Epoch::generate();
    let mut trace = args
        .trace
        .as_ref()
        .map(|_| Trace::with_capacity(args.trace_cycles));
    let rt = realtime_config(&cfg.runtime.controller.placement, lockstep)
        .apply()
        .context("real-time setup of the controller thread ([controller] in the config)")?;
    let wire_law = args.controller.wire();
    let stale_timeout = Duration::from_secs_f64(cfg.runtime.controller.stale_state_timeout_s);
    let lockstep_timeout = Duration::from_secs_f64(cfg.runtime.io.lockstep_timeout_s);
    let max_misses = cfg.runtime.controller.max_consecutive_misses;
    // Lockstep never spins: nothing there is timed, and spinning would take a core from the others.
    let wake = match (
        lockstep,
        args.wake
            .map(WakeMode::from)
            .unwrap_or(cfg.runtime.controller.wake),
    ) {
        (true, _) => WakeMode::Event,
        (false, w) => w,
    };
    let period_ns = (period_s * 1e9).round() as u64;
    let spin_lead_ns = u64::from(cfg.runtime.controller.spin_lead_us) * 1000;
    if wake == WakeMode::Spin && spin_lead_ns >= period_ns {
        anyhow::bail!(
            "[controller].spin_lead_us = {} in {} is not below the cycle period of {} µs: \
             allowed 0 (poll the whole cycle) up to {} µs at this rate",
            cfg.runtime.controller.spin_lead_us,
            cell.config_path.display(),
            period_ns / 1000,
            period_ns / 1000 - 1
        );
    }
    let mut spin_schedule = SpinSchedule::new(period_ns, spin_lead_ns);
    let mut last_state_stamp: Option<u64> = None;
    let mut state_was_waiting = false;

    // Announce readiness: the I/O process starts cycling once it sees a controller status.
    let mut status = ControllerStatus::new(
        Header::new(0, monotonic_ns(), epoch),
        wire_law,
        ControllerMode::Starting,
    );
    status.machine_verdict = machine_code;
    publish(&status_pub, &status)?;
    tracing::info!(law = args.controller.kind().display_name(), profile = %args.profile, clock = ?args.clock, "controller ready");

    let mut stats = CycleStats::new();
    let mut state_to_torque = Histogram::new();
    let (mut steady_wake, mut steady_compute, mut steady_state_to_torque) =
        (Histogram::new(), Histogram::new(), Histogram::new());
    let mut cycles: u64 = 0;
    let mut hold_cycles: u64 = 0;
    let mut rejected_states: u64 = 0;
    let mut rejected_chunks: u64 = 0;
    let mut refused_streams: u64 = 0;
    let mut handovers: u64 = 0;
    let mut freezes: u64 = 0;
    let mut frozen_cycles: u64 = 0;
    let mut io_latched: Option<FaultRecord> = None;
    let mut waited_for_setpoints = Duration::ZERO;
    let mut bad_in_a_row: u32 = 0;
    let mut bad_chunks_in_a_row: u32 = 0;
    let mut saturated_in_a_row: u32 = 0;
    let max_bad = cfg.runtime.controller.max_consecutive_bad_samples;
    let max_saturated = cfg.runtime.controller.max_saturated_cycles;
    let limits_cfg = cfg.robot.limits;
    let mut consecutive_misses: u32 = 0;
    let mut last_cycle: Option<u64> = None;
    let mut skipped_cycles: u64 = 0;
    let mut fault = FaultRecord::NONE;
    let mut verdict = PlannerVerdict::NoPlanner;
    let mut planner_epoch: u64 = 0;
    let mut allocations = AllocationWindow::new();
    let mut stop_reason: Option<String> = None;

    'cycles: loop {
        if shutdown::requested() {
            break;
        }
        // Wait for the state of the next cycle. A running lockstep clock may pause (waiting for a
        // pacing logger): wall time between its cycles means nothing, so only its own timeout
        // counts there; before the first cycle the short wait paces the re-announcements.
        let state_timeout = match lockstep && cycles > 0 {
            true => lockstep_timeout,
            false => stale_timeout,
        };
        let event = match wake {
            WakeMode::Event => {
                wait_event(&state_ready, state_timeout).context("waiting on io/state_ready")?
            }
            WakeMode::Spin => {
                let poll_from = last_state_stamp.and_then(|t| spin_schedule.poll_from(t));
                let (event, waiting) =
                    spin_for_state(&state_sub, &state_ready, stale_timeout, poll_from, || {
                        connect_new_subscribers(&torque_pub);
                        connect_new_subscribers(&status_pub);
                    })?;
                state_was_waiting = waiting;
                event
            }
        };
        match event {
            Some(id) if id == IO_STOPPED => break,
            Some(id) if id == IO_DEAD => {
                stop_reason = Some("the I/O process died".into());
                break;
            }
            Some(id) if id == STATE_READY => {}
            Some(_) => continue,
            None => {
                if cycles == 0 {
                    // Not started yet: re-announce, so an I/O process or planner that subscribed
                    // after the first announcement sees it (status history reaches a new
                    // subscriber only with the next send).
                    status.header = Header::new(0, monotonic_ns(), epoch);
                    publish(&status_pub, &status)?;
                    continue;
                }
                if !fault.is_fault() {
                    fault = FaultRecord::new(
                        FaultCode::StaleState,
                        status.header.cycle,
                        None,
                        state_timeout.as_secs_f64(),
                        state_timeout.as_secs_f64(),
                    );
                    status.fault = fault;
                    status.mode = ControllerMode::Stopped as u8;
                    publish(&status_pub, &status)?;
                    tracing::error!(
                        "no fresh joint state for {state_timeout:?}: stopped commanding"
                    );
                }
                continue;
            }
        }
        // Every state is checked as it arrived, also one a newer state superseded, so a run of
        // bad samples counts in full, not only where the controller happened to look. The
        // newest decides: if it is bad, this wake-up computes nothing.
        let mut newest: Option<JointState> = None;
        let mut received = false;
        while let Some(s) = state_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("io/state receive: {e:?}"))?
        {
            received = true;
            let sample = *s.payload();
            if sample.validate().is_err() {
                rejected_states += 1;
                bad_in_a_row += 1;
                newest = None;
            } else {
                bad_in_a_row = 0;
                newest = Some(sample);
            }
        }
        if !received {
            continue;
        }
        let wake_ns = monotonic_ns();
        if bad_in_a_row >= max_bad && !fault.is_fault() {
            fault = FaultRecord::new(
                FaultCode::InvalidSample,
                status.header.cycle,
                None,
                f64::NAN,
                f64::from(max_bad),
            );
            stop(&mut status, fault, "invalid joint state samples in a row");
            publish(&status_pub, &status)?;
        }
        let Some(state) = newest else { continue };
        spin_schedule.observe(state.header.stamp_ns, state_was_waiting);
        last_state_stamp = Some(state.header.stamp_ns);
        let k = state.header.cycle;
        // States this controller never computed (overwritten while it was late, or rejected):
        // their cycles got no torque, each one a deadline miss.
        let skipped_now = match last_cycle {
            Some(prev) if k > prev + 1 && !fault.is_fault() => k - prev - 1,
            _ => 0,
        };
        skipped_cycles += skipped_now;
        last_cycle = Some(k);

        // Setpoints: everything published so far; in lockstep, wait for the one of this cycle.
        if let Some(l) = &setpoints_ready {
            while l
                .try_wait_one()
                .map_err(|e| anyhow::anyhow!("plan/setpoints_ready: {e:?}"))?
                .is_some()
            {}
        }
        loop {
            while let Some(chunk) = setpoint_sub
                .receive()
                .map_err(|e| anyhow::anyhow!("plan/setpoints receive: {e:?}"))?
            {
                let chunk = *chunk.payload();
                if chunk.validate().is_err() {
                    rejected_chunks += 1;
                    verdict = PlannerVerdict::RejectedInvalid;
                    bad_chunks_in_a_row += 1;
                    if bad_chunks_in_a_row >= max_bad && !fault.is_fault() {
                        fault = FaultRecord::new(
                            FaultCode::InvalidSample,
                            k,
                            None,
                            f64::NAN,
                            f64::from(max_bad),
                        );
                        stop(&mut status, fault, "invalid setpoint chunks in a row");
                    }
                    continue;
                }
                bad_chunks_in_a_row = 0;
                match core.offer(&chunk) {
                    Offer::Accepted { handover } => {
                        verdict = PlannerVerdict::Accepted;
                        planner_epoch = chunk.header.epoch;
                        handovers += u64::from(handover);
                    }
                    Offer::Ignored => {}
                    Offer::Discontinuous(_) => {
                        rejected_chunks += 1;
                        verdict = PlannerVerdict::RejectedDiscontinuous;
                    }
                    Offer::Rejected(ChunkVerdict::Gap { .. }) => {
                        rejected_chunks += 1;
                        verdict = PlannerVerdict::RejectedGap;
                    }
                    Offer::Rejected(_) => {
                        rejected_chunks += 1;
                        verdict = PlannerVerdict::RejectedLate;
                    }
                }
            }
            let Some(listener) = setpoints_ready
                .as_ref()
                .filter(|_| core.ring().get(k).is_none())
            else {
                break;
            };
            // Wait in short slices and re-publish the status meanwhile, so that a planner started
            // now (a successor or a replacement) sees where the controller is.
            match wait_event(listener, STATUS_REPUBLISH)
                .context("waiting on plan/setpoints_ready")?
            {
                Some(_) => waited_for_setpoints = Duration::ZERO,
                None => {
                    waited_for_setpoints += STATUS_REPUBLISH;
                    publish(&status_pub, &status)?;
                    if waited_for_setpoints >= lockstep_timeout {
                        stop_reason = Some(format!(
                            "lockstep: no setpoint for cycle {k} within {lockstep_timeout:?}"
                        ));
                        break 'cycles;
                    }
                }
            }
            if shutdown::requested() {
                break 'cycles;
            }
        }

        if fault.is_fault() {
            // Stopped: no torque any more; the I/O watchdog drives the robot to its safe state.
            publish(&status_pub, &status)?;
            continue;
        }
        let measured = PlantState {
            q: state.q.into(),
            qdot: state.qdot.into(),
        };
        // The I/O status of the last cycle (published before this state): while it holds the
        // drives in a latched fault (brakes in, quick stop) the law is frozen and no torque goes
        // out, so nothing winds up against braked joints; the operator's reset ends it.
        while let Some(s) = io_status_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("io/status receive: {e:?}"))?
        {
            let s: IoStatus = *s.payload();
            if s.header.epoch == state.header.epoch && s.validate().is_ok() {
                io_latched = s.latched_fault();
            }
        }
        if let Some(why) = io_latched {
            if !core.is_frozen() {
                core.freeze();
                freezes += 1;
                tracing::warn!(cycle = k, code = ?why.fault_code(), "the I/O process latched a fault: law frozen, no torque until a reset");
            }
            frozen_cycles += 1;
            consecutive_misses = 0;
            status.header = Header::new(k, monotonic_ns(), epoch);
            status.mode = ControllerMode::Frozen as u8;
            status.fault = why;
            let rest = ControllerCore::rest_at(&measured);
            status.reference = JointSetpoint {
                q: rest.q.into(),
                qdot: rest.qdot.into(),
                qddot: rest.qddot.into(),
            };
            status.error = [0.0; 3];
            status.planner_verdict = verdict as u8;
            publish(&status_pub, &status)?;
            connect_new_subscribers(&torque_pub);
            connect_new_subscribers(&status_pub);
            continue;
        }
        // Limits are a controlled stop with the reason published, never a silent clamp. The
        // model is evaluated once per cycle, for the limit check and the law.
        let terms = match checked_model(core.model(), &limits_cfg, &measured, k) {
            Ok(terms) => terms,
            Err(f) => {
                fault = f;
                stop(
                    &mut status,
                    fault,
                    "a joint or singularity limit was breached",
                );
                publish(&status_pub, &status)?;
                continue;
            }
        };
        if core.is_frozen() {
            // Reset: on from the measured pose at rest, the law commanding its holding torque.
            core.resume(k, &measured, &terms.gravity);
            status.fault = FaultRecord::NONE;
            tracing::warn!(
                cycle = k,
                "the I/O process reset its fault: resumed at rest on the measured pose"
            );
        }
        let out = match core.compute_torque(k, &measured, &terms) {
            Ok(o) => o,
            Err(e) => {
                fault = FaultRecord::new(FaultCode::NonFiniteInput, k, None, f64::NAN, 0.0);
                status.fault = fault;
                status.mode = ControllerMode::Stopped as u8;
                publish(&status_pub, &status)?;
                tracing::error!(cycle = k, error = %e, "control step failed: stopped commanding");
                continue;
            }
        };
        saturated_in_a_row = if out.saturated {
            saturated_in_a_row + 1
        } else {
            0
        };
        if saturated_in_a_row >= max_saturated {
            let peak = (0..3).map(|j| out.tau[j].abs()).fold(0.0, f64::max);
            fault = FaultRecord::new(
                FaultCode::TorqueLimit,
                k,
                None,
                peak,
                cfg.cell.torque_limit_nm,
            );
            stop(
                &mut status,
                fault,
                "the torque command stayed at the torque limit",
            );
            publish(&status_pub, &status)?;
            continue;
        }
        let torque = TorqueCommand::new(
            Header::new(k, monotonic_ns(), epoch),
            state.header.epoch,
            out.tau.into(),
        );
        publish(&torque_pub, &torque)?;
        let done_ns = monotonic_ns();
        let state_to_torque_ns = done_ns.saturating_sub(state.header.stamp_ns);
        state_to_torque.record(state_to_torque_ns);
        // Only the lockstep clock waits for this notification (a socket send); a real-time I/O
        // process reads the torque at its own cycle.
        if lockstep {
            torque_ready
                .notify()
                .map_err(|e| anyhow::anyhow!("ctrl/torque_ready notify: {e:?}"))?;
        }
        // The slack: the law's post_update (adaptation, the GL push with the tails of cycle
        // k + 1) and the tracking statistics.
        let diagnostics = core.finish_step();

        // The torque must reach the I/O process before its next cycle.
        let wake_latency = wake_ns.saturating_sub(state.header.stamp_ns);
        let compute = done_ns.saturating_sub(wake_ns);
        let slack = (state.header.stamp_ns + period_ns) as i64 - done_ns as i64;
        // The run of misses this cycle ends or extends: the states skipped before it (their
        // torque never came), and this one if late.
        let mut miss_run = 0;
        if !lockstep {
            stats.record(wake_latency, compute, slack);
            stats.misses += skipped_now;
            consecutive_misses = consecutive_misses
                .saturating_add(u32::try_from(skipped_now).unwrap_or(u32::MAX))
                .saturating_add(u32::from(slack < 0));
            miss_run = consecutive_misses;
            if slack >= 0 {
                consecutive_misses = 0;
            }
        } else {
            stats.record(wake_latency, compute, 0);
        }
        if allocations.is_open() {
            steady_wake.record(wake_latency);
            steady_compute.record(compute);
            steady_state_to_torque.record(state_to_torque_ns);
        }
        if out.source != ReferenceSource::Planner {
            hold_cycles += 1;
        }
        if let Some(t) = trace.as_mut() {
            t.record(TraceRow {
                cycle: k,
                tau: out.tau.into(),
                q: measured.q.into(),
                q_ref: out.reference.q.into(),
                qdot_ref: out.reference.qdot.into(),
            });
        }
        cycles += 1;

        status.header = Header::new(k, done_ns, epoch);
        status.reference = JointSetpoint {
            q: out.reference.q.into(),
            qdot: out.reference.qdot.into(),
            qddot: out.reference.qddot.into(),
        };
        status.error = (measured.q - out.reference.q).into();
        status.sliding = diagnostics.sliding.into();
        status.b0 = diagnostics.b0;
        status.b1 = diagnostics.b1;
        status.wake_latency_ns = wake_latency;
        status.compute_ns = compute;
        status.slack_ns = slack;
        status.deadline_misses = stats.misses;
        status.consecutive_misses = consecutive_misses;
        status.planner_epoch = planner_epoch;
        status.setpoints_end = core.ring().end();
        if let Some(d) = core.refused().filter(|d| d.cycle == k) {
            // A new stream did not start where the reference is: refused in this very cycle's
            // status, the robot keeps coming to rest. Logged once, with the jump.
            verdict = PlannerVerdict::RejectedDiscontinuous;
            refused_streams += 1;
            tracing::warn!(
                cycle = k,
                joint = d.joint,
                jump = d.jump,
                tolerance = d.tolerance,
                velocity = d.is_velocity,
                "planner stream refused: it does not start where the reference is"
            );
        }
        status.planner_verdict = verdict as u8;
        status.mode = match out.source {
            ReferenceSource::Planner => ControllerMode::Tracking,
            ReferenceSource::RunningOut => ControllerMode::RunningOut,
            ReferenceSource::Hold => ControllerMode::Holding,
        } as u8;
        if max_misses > 0 && miss_run >= max_misses {
            fault = FaultRecord::new(
                FaultCode::DeadlineMiss,
                k,
                None,
                f64::from(miss_run),
                f64::from(max_misses),
            );
            status.fault = fault;
            status.mode = ControllerMode::Stopped as u8;
        }
        publish(&status_pub, &status)?;
        // Subscribers that attached during this cycle are connected here, in the slack, not in
        // the next cycle's torque send (in spin mode the idle poll does it as well).
        connect_new_subscribers(&torque_pub);
        connect_new_subscribers(&status_pub);

        // Count allocations on this thread once the peers are connected.
        allocations.after_cycle(cycles);
    }
    let (steady_state_allocations, counted_cycles) = allocations.close(cycles);
    if let Some(reason) = &stop_reason {
        tracing::warn!("{reason}");
    }
    if let (Some(t), Some(path)) = (&trace, &args.trace) {
        t.write(path)?;
    }
    let s = stats.summary();
    let tracking = core.stats();
    let summary = Summary {
        controller: args.controller.kind().display_name(),
        profile: args.profile.clone(),
        clock: if lockstep { "lockstep" } else { "realtime" },
        cycles,
        rms_error_rad: tracking.rms_error_rad(),
        max_error_rad: tracking.max_error_rad(),
        rms_torque_nm: tracking.rms_torque_nm(),
        deadline_misses: s.misses,
        hold_cycles,
        rejected_states,
        rejected_chunks,
        refused_streams,
        handovers,
        freezes,
        frozen_cycles,
        wake_latency_us: s.wake_latency.into(),
        compute_us: s.compute.into(),
        state_to_torque_us: state_to_torque.summary().into(),
        slack_min_us: s.min_slack_ns as f64 / 1000.0,
        steady_state_allocations,
        counted_cycles,
        connection_failures: delta_service::connection_failures(),
        longest_connection_update_us: delta_service::longest_connection_update_us(),
        skipped_cycles,
        realtime_degraded: rt.is_degraded(),
        debug_build,
        machine_verdict: machine.verdict,
        machine_issues: machine.not_ok(),
        fault: fault
            .is_fault()
            .then(|| fault.to_string())
            .or(stop_reason.clone()),
        steady_state_histograms: SteadyStateHistograms {
            warm_up_cycles: delta_service::WARM_UP_CYCLES,
            wake_latency: steady_wake.to_record(),
            compute: steady_compute.to_record(),
            state_to_torque: steady_state_to_torque.to_record(),
        },
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    tracing::info!(cycles, misses = s.misses, "controller stopped");
    if let Some(reason) = stop_reason {
        bail!(reason);
    }
    Ok(())
}

/// Sleeps until `poll_from` (see [`SpinSchedule`]), then busy-polls the state subscriber until a
/// sample is there: returns at once, without a syscall, so the state reaches the law as soon as
/// it is in shared memory; also whether the sample was already waiting when polling began. The event socket
/// (which the I/O process notifies after every state) is drained while idle instead, every
/// [`SPIN_IDLE_EVERY`] polls, together with `idle` (connecting new subscribers); an event other
/// than [`STATE_READY`] (the I/O process stopped or died) is returned from there.
fn spin_for_state(
    state_sub: &iceoryx2::port::subscriber::Subscriber<
        iceoryx2::prelude::ipc::Service,
        JointState,
        (),
    >,
    state_ready: &iceoryx2::port::listener::Listener<iceoryx2::prelude::ipc::Service>,
    timeout: Duration,
    poll_from: Option<u64>,
    idle: impl Fn(),
) -> Result<(Option<iceoryx2::prelude::EventId>, bool)> {
    let give_up = monotonic_ns() + timeout.as_nanos() as u64;
    let has_samples = || {
        state_sub
            .has_samples()
            .map_err(|e| anyhow::anyhow!("io/state: {e:?}"))
    };
    if has_samples()? {
        return Ok((Some(STATE_READY), true));
    }
    if let Some(t) = poll_from.filter(|&t| t > monotonic_ns()) {
        delta_rt_support::sleep_until(t);
        if has_samples()? {
            return Ok((Some(STATE_READY), true));
        }
    }
    let mut polls: u32 = 0;
    loop {
        if has_samples()? {
            return Ok((Some(STATE_READY), false));
        }
        polls = polls.wrapping_add(1);
        if polls.is_multiple_of(SPIN_IDLE_EVERY) {
            while let Some(id) = state_ready
                .try_wait_one()
                .map_err(|e| anyhow::anyhow!("io/state_ready: {e:?}"))?
            {
                if id != STATE_READY {
                    return Ok((Some(id), false));
                }
            }
            idle();
            if monotonic_ns() > give_up || shutdown::requested() {
                return Ok((None, false));
            }
        }
        std::hint::spin_loop();
    }
}

/// Polls between two idle tasks of [`spin_for_state`] (event drain, new connections): a few
/// microseconds of polling, so the syscall rarely overlaps the arrival of a state.
const SPIN_IDLE_EVERY: u32 = 256;

/// A controlled stop: no torque from now on (the I/O watchdog then brings the drives to their
/// safe state), the reason in the status. Logged once; never reached in a healthy cycle.
fn stop(status: &mut ControllerStatus, fault: FaultRecord, why: &str) {
    status.fault = fault;
    status.mode = ControllerMode::Stopped as u8;
    tracing::error!(cycle = fault.cycle, code = ?fault.fault_code(), value = fault.value, limit = fault.limit, "controlled stop: {why}");
}
