//! `delta-ethercat-io`: the cell's I/O process on real CiA 402 drives, in place of
//! `delta-sim-io` (same samples, same clock role). It owns the cycle: in cycle k it takes the
//! newest torque (computed from state k−1), sends it to the drives in one EtherCAT exchange
//! that also brings back state k, publishes state k with `io/state_ready`, and `io/status`: the
//! I/O processes' one clock loop (`delta_io::run_realtime`) over the segment
//! (`delta_ethercat_io::drives`).
//!
//! Realtime clock only (a bus has no lockstep). Bring-up (identity check against `[ethercat]`,
//! PDO mapping by SDO, CST, OP) happens before the controller is awaited, so a mismatch with the
//! bus is an error at start. The fault policy is in `delta_ethercat_io::engine`.

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use delta_alloc_counter::CountingAllocator;
use delta_config::{ClockMode, IoBackend};
use delta_ethercat_io::bus::{self, Storage};
use delta_ethercat_io::drives::{BeltRoute, BusDrives};
use delta_ethercat_io::engine::Engine;
use delta_ethercat_io::{Args, Summary};
use delta_io::{ClockFigures, IoPorts, IoSummary};
use delta_protocol::{Epoch, Header, IoStatus};
use delta_rt_support::{PeriodicTimer, monotonic_ns};
use delta_service::{Cell, realtime_config, write_summary};
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// The PDU frames of the MainDevice (split once).
static PDU_STORAGE: Storage = Storage::new();

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    delta_service::exit_code("delta-ethercat-io", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.timing.rate)?;
    if args.timing.clock != ClockMode::Realtime {
        bail!(
            "--clock {}: allowed only realtime (a bus cycles on wall time; lockstep is \
             delta-sim-io's)",
            args.timing.clock.cli_name()
        );
    }
    let total_cycles = args.timing.cycles(period_s)?;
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
        delta_service::wire::backend_kind(IoBackend::Ethercat),
        delta_service::wire::clock_kind(args.timing.clock),
        (period_s * 1e9).round() as u64,
    );
    let engine = block_on(Engine::start(
        &md,
        &ecat,
        period_s,
        cfg.runtime.io.watchdog_s,
        cfg.cell.torque_limit_nm,
        template,
    ))
    .with_context(|| format!("EtherCAT bring-up on {}", ecat.interface))?;
    let expected_wkc = engine.expected_working_counter();
    let belts = BeltRoute::new(&ecat, &cfg.conveyors);
    for (c, conveyor) in cfg.conveyors.iter().enumerate() {
        match (c < belts.carried(), belts.joint_of(c)) {
            (true, Some(joint)) => tracing::info!(
                conveyor = conveyor.name,
                joint,
                "belt encoder read from the drive's 0x60E4:01"
            ),
            _ => tracing::warn!(
                conveyor = conveyor.name,
                "belt not measured on the bus (no [[ethercat.drives]].belt_encoder for it, or \
                 for a conveyor before it): a setpoint riding it stops with BeltNotMeasured"
            ),
        }
    }
    let mut drives = BusDrives::new(engine, belts);

    let node = cell.node(delta_service::Role::EthercatIo)?;
    let mut ports = IoPorts::open(&node, &cell.name)?;
    // The clock starts once a controller has announced itself; the bus keeps cycling meanwhile
    // (drives out of operation).
    let started = ports.wait_for_controller(&cell.name, || {
        if let Err(e) = block_on(drives.engine.idle()) {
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
    let run = delta_io::run_realtime(&mut ports, &mut drives, epoch, &mut timer, total_cycles)?;
    // Dropping the ports' state notifier tells the controller the clock stopped.
    drop(ports);
    let engine = &mut drives.engine;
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
            clock: args.timing.clock,
            run: &run,
            realtime_degraded: rt.is_degraded(),
            debug_build,
        },
        engine.policy(),
        fault_text,
    );
    let summary = Summary {
        backend: IoBackend::Ethercat,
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
        cycles_without_state: run.cycles_without_state,
        expected_working_counter: expected_wkc,
        exchange_us: drives.exchange.summary().into(),
        sync: ecat.sync,
        phase_error_us: engine.phase_lock().map(|p| p.errors().summary().into()),
        phase_acquisitions: engine.phase_lock().map(|p| p.acquisitions()),
    };
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    tracing::info!(cycles = run.cycles, "clock stopped");
    Ok(())
}
