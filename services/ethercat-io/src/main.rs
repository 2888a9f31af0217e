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
use delta_config::ClockMode;
use delta_ethercat_io::bus::{self, Storage};
use delta_ethercat_io::engine::{Engine, Measured};
use delta_io::{ClockFigures, IoPorts, IoSummary};
use delta_protocol::{BackendKind, Epoch, Header, IoStatus, JointState};
use delta_rt_support::{Histogram, PeriodicTimer, monotonic_ns, shutdown};
use delta_service::{
    AllocationWindow, Cell, ClockSteadyState, CommonArgs, LatencyUs, WARM_UP_CYCLES,
    realtime_config, write_summary,
};
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use serde::Serialize;
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// The PDU frames of the MainDevice (split once).
static PDU_STORAGE: Storage = Storage::new();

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
    clock: ClockMode,
    /// Cycle rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Run this long [s], then stop; 0 runs until SIGINT/SIGTERM.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    duration: f64,
}

#[derive(Serialize)]
struct Summary {
    backend: &'static str,
    interface: String,
    #[serde(flatten)]
    io: IoSummary,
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
    /// Time of the EtherCAT exchange (outputs sent to inputs back) [µs].
    exchange_us: LatencyUs,
    /// `dc` or `free-run`.
    sync: &'static str,
    /// With DC: |phase error| of the frame to SYNC0 + shift at the reference clock, from the
    /// cycle after the phase was acquired [µs], and how often it was acquired.
    phase_error_us: Option<LatencyUs>,
    phase_acquisitions: Option<u64>,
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
    if args.clock != ClockMode::Realtime {
        bail!(
            "--clock {}: allowed only realtime (a bus cycles on wall time; lockstep is \
             delta-sim-io's)",
            args.clock.cli_name()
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
        if let Err(rule) = delta_config::InterfaceName::new(i) {
            bail!("--interface {i:?}: allowed {rule}");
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
        delta_service::wire::clock_kind(args.clock),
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
    let ports = IoPorts::open(&node, &cell.name)?;
    // The clock starts once a controller has announced itself; the bus keeps cycling meanwhile
    // (drives out of operation).
    let started = ports.wait_for_controller(&cell.name, || {
        if let Err(e) = block_on(engine.idle()) {
            tracing::warn!("bus while waiting for the controller: {e}");
        }
    })?;
    if !started {
        return Ok(());
    }
    tracing::info!(cycles = total_cycles, interface = %ecat.interface, "controller present: starting the clock");

    let rt = realtime_config(&cfg.runtime.io.placement, false)
        .apply()
        .context("real-time setup of the I/O thread ([io] in the config)")?;
    let mut timer = PeriodicTimer::new(Duration::from_secs_f64(period_s), None)?;
    let mut wake_hist = Histogram::new();
    let mut steady = ClockSteadyState::new(WARM_UP_CYCLES);
    let mut exchange_hist = Histogram::new();
    let mut rejected_torques: u64 = 0;
    let mut cycles_without_state: u64 = 0;
    let mut allocations = AllocationWindow::new();
    let mut k: u64 = 0;

    while total_cycles == 0 || k < total_cycles {
        if shutdown::requested() {
            break;
        }
        let wake = timer.wait();
        wake_hist.record(wake.latency_ns);
        steady.record(wake.latency_ns);
        let newest = ports.newest_torque(epoch, &mut rejected_torques)?;
        let reset = ports.reset_requested()?;
        let before = monotonic_ns();
        let measured = block_on(engine.cycle(k, newest, reset));
        exchange_hist.record(monotonic_ns().saturating_sub(before));
        timer.shift(engine.take_clock_correction_ns());
        match measured {
            Measured::State(fb) => ports.publish_state(&JointState::new(
                Header::new(k, monotonic_ns(), epoch),
                fb.q,
                fb.qdot,
                fb.tau,
            ))?,
            Measured::Nothing => cycles_without_state += 1,
        }
        let mut status = *engine.status();
        status.header = Header::new(k, monotonic_ns(), epoch);
        status.overruns = timer.overruns();
        status.wake_latency_ns = wake.latency_ns;
        ports.publish_status(&status)?;
        ports.connect_new_subscribers();
        // In the slack too: a drive's emergency latches a fault seen from the next cycle on.
        block_on(engine.poll_mailbox(k));
        k += 1;
        if allocations.after_cycle(k) {
            steady.start();
        }
    }
    let allocations = allocations.close(k);
    // Dropping the ports' state notifier tells the controller the clock stopped.
    drop(ports);
    // Leave the drives out of operation.
    for _ in 0..10 {
        let _ = block_on(engine.stop());
        std::thread::sleep(Duration::from_millis(1));
    }
    let c = engine.counters;
    let fault = engine.policy().last_fault();
    let fault_text = fault.is_fault().then(|| {
        let mut text = fault.to_string();
        if fault.fault_code() == Some(delta_protocol::FaultCode::DriveFault) {
            text.push_str(&format!(", drive error code {:#06x}", fault.value as u16));
        }
        if let Some(e) = engine.last_error() {
            text.push_str(&format!(" (last bus error: {e})"));
        }
        text
    });
    let io = IoSummary::new(
        ClockFigures {
            clock: args.clock.cli_name(),
            cycles: k,
            overruns: timer.overruns(),
            rejected_torques,
            wake: &wake_hist,
            allocations,
            realtime_degraded: rt.is_degraded(),
            debug_build,
            steady_state_histograms: steady.finish(),
        },
        engine.policy(),
        fault_text,
    );
    let summary = Summary {
        backend: "ethercat",
        interface: ecat.interface.clone(),
        io,
        bus_errors: engine.status().bus_errors,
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
        exchange_us: exchange_hist.summary().into(),
        sync: ecat.sync.name(),
        phase_error_us: engine.phase_lock().map(|p| p.errors().summary().into()),
        phase_acquisitions: engine.phase_lock().map(|p| p.acquisitions()),
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    tracing::info!(cycles = k, "clock stopped");
    Ok(())
}
