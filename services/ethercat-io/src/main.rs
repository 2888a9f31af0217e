//! `delta-ethercat-io`: the cell's I/O process on real CiA 402 drives, in place of
//! `delta-sim-io` (same samples, same clock role). It owns the cycle: in cycle k it takes the
//! newest torque (computed from state k−1), sends it to the drives in one EtherCAT exchange
//! that also brings back state k, publishes state k with `io/state_ready`, and `io/status`.
//!
//! Realtime clock only (a bus has no lockstep). Bring-up (identity check against `[ethercat]`,
//! PDO mapping by SDO, CST, OP) happens before the controller is awaited, so a mismatch with the
//! bus is an error at start. The fault policy is in `delta_ethercat_io::engine`.

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use delta_alloc_counter::CountingAllocator;
use delta_ethercat_io::bus::{self, Storage};
use delta_ethercat_io::engine::{Engine, Measured, TorqueIn};
use delta_protocol::services::{self, STATE_READY};
use delta_protocol::{
    BackendKind, ClockKind, ControllerStatus, Epoch, Header, IoStatus, JointState, TorqueCommand,
};
use delta_rt_support::{Histogram, PeriodicTimer, monotonic_ns, shutdown};
use delta_service::{
    Cell, ClockSteadyState, ClockSteadyStateSummary, CommonArgs, LatencyUs,
    connect_new_subscribers, publish, realtime_config, write_summary,
};
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use serde::Serialize;
use std::time::{Duration, Instant};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// The PDU frames of the MainDevice (split once).
static PDU_STORAGE: Storage = Storage::new();

/// How long to wait for a controller before the first cycle.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

#[derive(Parser, Debug)]
#[command(
    name = "delta-ethercat-io",
    version,
    about = "delta-rt EtherCAT I/O process (CiA 402 drives through ethercrab)"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Network interface of the EtherCAT segment; overrides [ethercat].interface.
    #[arg(long, value_name = "IF")]
    interface: Option<String>,
    /// Only `realtime`: a bus cycle runs on wall time (accepted for the same command line as
    /// delta-sim-io).
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockArg,
    /// Cycle rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Run this long [s], then stop; 0 runs until SIGINT/SIGTERM.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    duration: f64,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
enum ClockArg {
    Realtime,
}

#[derive(Serialize)]
struct Summary {
    clock: &'static str,
    backend: &'static str,
    interface: String,
    cycles: u64,
    overruns: u64,
    late_torque_cycles: u64,
    rejected_torques: u64,
    watchdog_tripped: bool,
    watchdog_trips: u64,
    resets: u64,
    resets_refused: u64,
    bus_errors: u64,
    drive_faults: u64,
    segment_lost: u64,
    reinit_attempts: u64,
    reinits: u64,
    /// CoE emergencies read from the drives' mailboxes in OP, and the last one.
    emergencies: u64,
    last_emergency: Option<String>,
    mailbox_poll_errors: u64,
    /// Cycles without a measurement (bus error, lost segment).
    cycles_without_state: u64,
    expected_working_counter: Option<u16>,
    wake_latency_us: LatencyUs,
    /// Time of the EtherCAT exchange (outputs sent to inputs back) [µs].
    exchange_us: LatencyUs,
    steady_state_allocations: u64,
    counted_cycles: u64,
    /// Connections to new subscribers that failed (the sample went to the others).
    connection_failures: u64,
    /// The longest `connect_new_subscribers` call (bounded by `[ipc].cycle_creation_timeout_ms`
    /// per broken subscriber) [µs].
    longest_connection_update_us: f64,
    realtime_degraded: bool,
    debug_build: bool,
    /// The fault latched last in the run, also one a reset cleared since.
    fault: Option<String>,
    /// Whether an operator's reset cleared that fault (the cell ran on after it).
    fault_cleared: bool,
    /// The clock thread's wake latency after the warm-up, bucket by bucket, so that short runs
    /// can be pooled afterwards (`delta-rt-bench --interleave`).
    steady_state_histograms: ClockSteadyStateSummary,
}

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("delta-ethercat-io: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.rate)?;
    if !(args.duration.is_finite() && args.duration >= 0.0) {
        bail!(
            "--duration {}: allowed a finite number of seconds >= 0",
            args.duration
        );
    }
    let total_cycles = (args.duration / period_s).round() as u64;
    let mut ecat = cfg.ethercat.clone().with_context(|| {
        format!(
            "{}: delta-ethercat-io needs an [ethercat] section (interface and drives)",
            cell.config_path.display()
        )
    })?;
    if let Some(i) = &args.interface {
        if i.is_empty() || i.len() > 15 || i.contains('/') {
            bail!("--interface {i:?}: allowed a network interface name (1..15 characters, no '/')");
        }
        ecat.interface = i.clone();
    }
    let debug_build = delta_rt_support::warn_if_debug_build("delta-ethercat-io");

    // The MainDevice and its TX/RX thread on the raw socket.
    let (tx, rx, pdu_loop) = PDU_STORAGE
        .try_split()
        .map_err(|()| anyhow!("PDU storage split twice"))?;
    let task = ethercrab::std::tx_rx_task(&ecat.interface, tx, rx).with_context(|| {
        format!(
            "raw socket on {:?} (needs root or CAP_NET_RAW: `setcap cap_net_raw,cap_net_admin+ep \
             delta-ethercat-io`)",
            ecat.interface
        )
    })?;
    // The TX/RX thread gets the I/O thread's placement (same core, same priority): the I/O
    // thread sleeps while a frame is out, so the two never compete.
    let placement = cfg.runtime.io.placement;
    std::thread::Builder::new()
        .name("ecat-txrx".into())
        .spawn(move || {
            match realtime_config(&placement, false).apply() {
                Ok(r) if r.is_degraded() => {
                    tracing::warn!("EtherCAT TX/RX thread runs without full real-time setup")
                }
                Ok(_) => {}
                Err(e) => tracing::error!("EtherCAT TX/RX thread real-time setup: {e}"),
            }
            if let Err(e) = block_on(task) {
                tracing::error!("EtherCAT TX/RX task ended: {e}");
            }
        })
        .context("EtherCAT TX/RX thread")?;
    let md = MainDevice::new(
        pdu_loop,
        bus::timeouts(&ecat),
        bus::maindevice_config(&ecat),
    );
    let epoch = Epoch::generate();
    let template = IoStatus::new(
        Header::new(0, monotonic_ns(), epoch),
        BackendKind::EtherCat,
        ClockKind::Realtime,
        (period_s * 1e9).round() as u64,
    );
    let mut engine = block_on(Engine::start(
        &md,
        &ecat,
        period_s,
        cfg.runtime.io.watchdog_s,
        cfg.cell.torque_limit_nm,
        template,
    ))
    .with_context(|| format!("EtherCAT bring-up on {}", ecat.interface))?;
    let expected_wkc = engine.expected_working_counter();

    let node = cell.node("ethercat-io")?;
    let state_service = services::joint_state(&node, &cell.name)?;
    let state_publisher = state_service
        .publisher_builder()
        .set_degradation_handler(delta_service::count_failed_connections);
    let state_pub = state_publisher.create().map_err(|e| {
        anyhow!(
            "cannot publish on {}: {e:?}; another I/O process of cell '{}' owns the clock",
            cell.name.io_state(),
            cell.name
        )
    })?;
    let state_ready = services::state_ready(&node, &cell.name)?
        .notifier_builder()
        .default_event_id(STATE_READY)
        .create()
        .map_err(|e| anyhow!("io/state_ready notifier: {e:?}"))?;
    let torque_sub = services::torque_command(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(4)
        .create()
        .map_err(|e| anyhow!("ctrl/torque subscriber: {e:?}"))?;
    let ctrl_status_sub = services::controller_status(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .map_err(|e| anyhow!("ctrl/status subscriber: {e:?}"))?;
    let status_pub = services::io_status(&node, &cell.name)?
        .publisher_builder()
        .set_degradation_handler(delta_service::count_failed_connections)
        .create()
        .map_err(|e| anyhow!("io/status publisher: {e:?}"))?;
    let reset_requests = services::io_reset(&node, &cell.name)?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("io/reset listener: {e:?}"))?;

    // The clock starts once a controller has announced itself; the bus keeps cycling meanwhile
    // (drives out of operation).
    let waited = Instant::now();
    loop {
        let announced: Option<ControllerStatus> = ctrl_status_sub
            .receive()
            .map_err(|e| anyhow!("ctrl/status: {e:?}"))?
            .map(|s| *s.payload());
        if announced.is_some() {
            break;
        }
        if shutdown::requested() {
            return Ok(());
        }
        if waited.elapsed() > STARTUP_TIMEOUT {
            bail!(
                "no controller of cell '{}' announced itself within {STARTUP_TIMEOUT:?}",
                cell.name
            );
        }
        if let Err(e) = block_on(engine.idle()) {
            tracing::warn!("bus while waiting for the controller: {e}");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    tracing::info!(cycles = total_cycles, interface = %ecat.interface, "controller present: starting the clock");

    let rt = realtime_config(&cfg.runtime.io.placement, false)
        .apply()
        .context("real-time setup of the I/O thread ([io] in the config)")?;
    let mut timer = PeriodicTimer::new(Duration::from_secs_f64(period_s), None)?;
    let mut wake_hist = Histogram::new();
    let mut steady = ClockSteadyState::new(delta_service::WARM_UP_CYCLES);
    let mut exchange_hist = Histogram::new();
    let mut rejected_torques: u64 = 0;
    let mut cycles_without_state: u64 = 0;
    let mut allocations = delta_service::AllocationWindow::new();
    let mut k: u64 = 0;

    while total_cycles == 0 || k < total_cycles {
        if shutdown::requested() {
            break;
        }
        let wake = timer.wait();
        wake_hist.record(wake.latency_ns);
        steady.record(wake.latency_ns);
        // The newest valid torque of this process's epoch.
        let mut newest: Option<TorqueIn> = None;
        while let Some(s) = torque_sub
            .receive()
            .map_err(|e| anyhow!("ctrl/torque: {e:?}"))?
        {
            let t: TorqueCommand = *s.payload();
            if t.validate().is_err() || t.state_epoch != epoch.raw() {
                rejected_torques += 1;
                continue;
            }
            if newest.is_none_or(|n| t.header.cycle > n.cycle) {
                newest = Some(TorqueIn {
                    cycle: t.header.cycle,
                    tau: t.tau,
                });
            }
        }
        let mut reset = false;
        while let Some(id) = reset_requests
            .try_wait_one()
            .map_err(|e| anyhow!("io/reset: {e:?}"))?
        {
            reset |= id == services::RESET_REQUEST;
        }
        let before = monotonic_ns();
        let measured = block_on(engine.cycle(k, newest, reset));
        exchange_hist.record(monotonic_ns().saturating_sub(before));
        match measured {
            Measured::State(fb) => {
                let state =
                    JointState::new(Header::new(k, monotonic_ns(), epoch), fb.q, fb.qdot, fb.tau);
                publish(&state_pub, &state)?;
                state_ready
                    .notify()
                    .map_err(|e| anyhow!("io/state_ready notify: {e:?}"))?;
            }
            Measured::Nothing => cycles_without_state += 1,
        }
        let mut status = engine.status;
        status.header = Header::new(k, monotonic_ns(), epoch);
        status.overruns = timer.overruns();
        status.wake_latency_ns = wake.latency_ns;
        publish(&status_pub, &status)?;
        // New subscribers (a logger, a monitor) are connected here, in the slack, rather than in
        // the next cycle's state send on which the controller waits.
        connect_new_subscribers(&state_pub);
        connect_new_subscribers(&status_pub);
        // In the slack too: a drive's emergency latches a fault seen from the next cycle on.
        block_on(engine.poll_mailbox(k));
        k += 1;
        if allocations.after_cycle(k) {
            steady.start();
        }
    }
    let (steady_state_allocations, counted_cycles) = allocations.close(k);
    // Dropping the notifier tells the controller the clock stopped.
    drop(state_ready);
    // Leave the drives out of operation.
    for _ in 0..10 {
        let _ = block_on(engine.stop());
        std::thread::sleep(Duration::from_millis(1));
    }
    let c = engine.counters;
    let fault = engine.last_fault();
    let summary = Summary {
        clock: "realtime",
        backend: "ethercat",
        interface: ecat.interface.clone(),
        cycles: k,
        overruns: timer.overruns(),
        late_torque_cycles: c.late_torque_cycles,
        rejected_torques,
        watchdog_tripped: c.watchdog_trips > 0,
        watchdog_trips: c.watchdog_trips,
        resets: c.resets,
        resets_refused: c.resets_refused,
        bus_errors: engine.status.bus_errors,
        drive_faults: c.drive_faults,
        segment_lost: c.segment_lost,
        reinit_attempts: c.reinit_attempts,
        reinits: c.reinits,
        emergencies: c.emergencies,
        last_emergency: engine.last_emergency().map(|e| {
            format!(
                "drive at bus position {} (joint {}): code {:#06x}, error register {:#04x}",
                e.position, e.joint, e.emergency.code, e.emergency.register
            )
        }),
        mailbox_poll_errors: c.mailbox_poll_errors,
        cycles_without_state,
        expected_working_counter: expected_wkc,
        wake_latency_us: wake_hist.summary().into(),
        exchange_us: exchange_hist.summary().into(),
        steady_state_allocations,
        counted_cycles,
        connection_failures: delta_service::connection_failures(),
        longest_connection_update_us: delta_service::longest_connection_update_us(),
        realtime_degraded: rt.is_degraded(),
        debug_build,
        fault_cleared: fault.is_fault() && !engine.fault().is_fault(),
        fault: fault.is_fault().then(|| {
            let mut text = fault.to_string();
            if fault.fault_code() == Some(delta_protocol::FaultCode::DriveFault) {
                text.push_str(&format!(", drive error code {:#06x}", fault.value as u16));
            }
            if let Some(e) = engine.last_error() {
                text.push_str(&format!(" (last bus error: {e})"));
            }
            text
        }),
        steady_state_histograms: steady.finish(),
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    tracing::info!(cycles = k, "clock stopped");
    Ok(())
}
