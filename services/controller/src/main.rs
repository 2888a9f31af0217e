//! `delta-controller`: wakes on fresh joint state, runs one control law, publishes torque and
//! status every cycle, and counts a miss whenever the torque is late for its cycle.
//!
//! Parse the arguments → open the ports → configure the real-time thread → loop { wait for
//! state k → receive the states into the cycle ([`ControllerCycle`]), and the setpoints only if
//! the ring lacks k's → publish torque k into the sample loaned ahead → the cycle's slack work →
//! publish the status → receive the setpoints and I/O statuses, loan the next torque sample } →
//! write the summary. What the cycle decides (the fault policy included) is in the library.

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_alloc_counter::CountingAllocator;
use delta_config::{ClockMode, WakeMode};
use delta_control::Controller;
use delta_controller::{
    Args, BeltFollower, ControllerCore, ControllerCycle, CycleSetup, FaultPolicy, HandoverLimits,
    Intake, RunFacts, Sent, SpinSchedule, Torque,
};
use delta_protocol::registry::{
    CTRL_STATUS, CTRL_TORQUE, CTRL_TORQUE_READY, IO_STATE, IO_STATE_READY, IO_STATUS,
    PLAN_SETPOINTS, PLAN_SETPOINTS_READY,
};
use delta_protocol::services::{self, IO_DEAD, IO_STOPPED, STATE_READY, TORQUE_READY};
use delta_protocol::{
    ControllerStatus, Epoch, Header, IoStatus, JointState, SetpointChunk, TorqueCommand,
};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::AtService;
use delta_service::{
    AllocationWindow, Cell, LoanAhead, connect_new_subscribers, publish, realtime_config,
    wait_event, write_summary,
};
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// While a lockstep controller waits for setpoints it re-publishes its status this often.
const STATUS_REPUBLISH: Duration = Duration::from_millis(50);

type Ipc = iceoryx2::prelude::ipc::Service;
type Subscriber<T> = iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>;
type Publisher<T> = iceoryx2::port::publisher::Publisher<Ipc, T, ()>;
type Listener = iceoryx2::port::listener::Listener<Ipc>;

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    delta_service::exit_code("delta-controller", run(Args::parse()))
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let period_s = cell.period_s(args.rate)?;
    let period_ns = (period_s * 1e9).round() as u64;
    let lockstep = args.clock == ClockMode::Lockstep;
    let wake = wake_mode(&args, &cell, period_ns)?;
    let gains = cfg.profile(&args.profile).context("--profile")?;
    let model = cfg.model(0.0);
    let law = Controller::new(args.controller, gains, model, period_s);
    let limits = HandoverLimits::from_config(&cfg.runtime.controller);
    let belts = cfg
        .conveyors
        .iter()
        .map(|c| {
            c.belt()
                .with_context(|| format!("[[conveyors]] {}", c.name))
        })
        .collect::<Result<Vec<_>>>()?;
    let core = ControllerCore::new(law, period_s, cfg.cell.torque_limit_nm, limits)
        .with_belts(BeltFollower::new(&belts));
    let debug_build = delta_rt_support::warn_if_debug_build("delta-controller");
    // The fast checks of `deltactl doctor` (no latency probe): a degraded machine is logged and
    // reported in the summary and in `ControllerStatus.machine_verdict`, never silent.
    let machine = delta_doctor::run_fast_checks(
        &delta_doctor::SystemView::host(),
        &delta_doctor::Target::for_controller(cfg),
    );
    machine.log("delta-controller", !lockstep);
    let machine_verdict = machine.verdict.machine_verdict().code();

    let mut ports = Ports::open(&cell, lockstep)?;
    let setup = CycleSetup {
        law: args.controller,
        epoch: Epoch::generate(),
        machine_verdict,
        lockstep,
        period_ns,
        trace_cycles: args.trace.as_ref().map(|_| args.trace_cycles),
        clock: monotonic_ns,
    };
    let mut cycle = ControllerCycle::new(core, FaultPolicy::from_config(cfg), setup);
    let rt = realtime_config(&cfg.runtime.controller.placement, lockstep)
        .apply()
        .context("real-time setup of the controller thread ([controller] in the config)")?;
    // Announce readiness: the I/O process starts cycling once it sees a controller status.
    publish(&ports.status, cycle.status()).at(CTRL_STATUS.leaf)?;
    tracing::info!(law = args.controller.display_name(), profile = %args.profile, clock = ?args.clock, "controller ready");

    let spin = SpinSchedule::new(
        period_ns,
        u64::from(cfg.runtime.controller.spin_lead_us) * 1000,
    );
    let mut allocations = AllocationWindow::new();
    let stop_reason = ports.run_cycles(&mut cycle, wake, spin, &mut allocations)?;
    let (steady_state_allocations, counted_cycles) = allocations.close(cycle.counts().cycles);
    if let Some(reason) = &stop_reason {
        tracing::warn!("{reason}");
    }
    // A trace the disk refuses costs the trace (a cut one would read as a shorter run), not the
    // summary.
    let trace_not_written = match (cycle.trace(), &args.trace) {
        (Some(trace), Some(path)) => trace.write(path).err().map(|e| {
            let _ = std::fs::remove_file(path);
            delta_service::NotWritten::tell("the torque trace", path, e)
        }),
        _ => None,
    };
    let summary = cycle.summary(RunFacts {
        controller: args.controller.display_name(),
        profile: args.profile.clone(),
        steady_state_allocations,
        counted_cycles,
        connection_failures: delta_service::connection_failures(),
        longest_connection_update_us: delta_service::longest_connection_update_us(),
        realtime_degraded: rt.is_degraded(),
        debug_build,
        machine_verdict: machine.verdict,
        machine_issues: machine.not_ok(),
        stop_reason: stop_reason.clone(),
    });
    if let Some(path) = &args.common.summary {
        write_summary(path, &summary)?;
    }
    tracing::info!(
        cycles = summary.cycles,
        misses = summary.deadline_misses,
        "controller stopped"
    );
    if let Some(reason) = stop_reason {
        bail!(reason);
    }
    if let Some(e) = trace_not_written {
        return Err(e.into());
    }
    Ok(())
}

/// `--wake` or `[controller].wake`; lockstep never spins: nothing there is timed, and spinning
/// would take a core from the others. A spin lead must leave time to poll in the cycle.
fn wake_mode(args: &Args, cell: &Cell, period_ns: u64) -> Result<WakeMode> {
    let c = &cell.config.runtime.controller;
    let wake = match args.clock {
        ClockMode::Lockstep => WakeMode::Event,
        ClockMode::Realtime => args.wake.unwrap_or(c.wake),
    };
    let spin_lead_ns = u64::from(c.spin_lead_us) * 1000;
    if wake == WakeMode::Spin && spin_lead_ns >= period_ns {
        bail!(
            "[controller].spin_lead_us = {} in {} is not below the cycle period of {} µs: \
             allowed 0 (poll the whole cycle) up to {} µs at this rate",
            c.spin_lead_us,
            cell.config_path.display(),
            period_ns / 1000,
            period_ns / 1000 - 1
        );
    }
    Ok(wake)
}

/// The controller's ports on the cell's services.
struct Ports {
    state: Subscriber<JointState>,
    state_ready: Listener,
    /// The I/O process's latched faults: while one holds the drives, the law is frozen.
    io_status: Subscriber<IoStatus>,
    setpoints: Subscriber<SetpointChunk>,
    /// Lockstep only: a listener nobody drains would fill its socket and make every planner
    /// notification fail.
    setpoints_ready: Option<Listener>,
    /// Its next sample is loaned in the slack.
    torque: LoanAhead<TorqueCommand>,
    torque_ready: iceoryx2::port::notifier::Notifier<Ipc>,
    status: Publisher<ControllerStatus>,
    /// Declared last: dropped after the ports.
    _node: services::IpcNode,
}

impl Ports {
    fn open(cell: &Cell, lockstep: bool) -> Result<Ports> {
        let node = cell.node(delta_service::Role::Controller)?;
        // Room for a stall of a few cycles: every state that arrives is validated and counted.
        let state = IO_STATE
            .open(&node, &cell.name)?
            .subscriber_builder()
            .buffer_size(16)
            .create()
            .at(IO_STATE.leaf)?;
        let state_ready = IO_STATE_READY
            .open(&node, &cell.name)?
            .listener_builder()
            .create()
            .at(IO_STATE_READY.leaf)?;
        let io_status = IO_STATUS
            .open(&node, &cell.name)?
            .subscriber_builder()
            .buffer_size(16)
            .create()
            .at(IO_STATUS.leaf)?;
        let setpoints = PLAN_SETPOINTS
            .open(&node, &cell.name)?
            .subscriber_builder()
            .buffer_size(64)
            .create()
            .at(PLAN_SETPOINTS.leaf)?;
        let setpoints_ready = match lockstep {
            true => Some(
                PLAN_SETPOINTS_READY
                    .open(&node, &cell.name)?
                    .listener_builder()
                    .create()
                    .at(PLAN_SETPOINTS_READY.leaf)?,
            ),
            false => None,
        };
        let torque = CTRL_TORQUE
            .open(&node, &cell.name)?
            .publisher_builder()
            .set_degradation_handler(delta_service::count_failed_connections)
            .create()
            .with_context(|| {
                format!(
                    "cannot publish on {}. The torque service admits exactly one publisher: \
                     another controller of cell '{}' is running (see `deltactl status`); stop it \
                     first",
                    CTRL_TORQUE.name(&cell.name),
                    cell.name
                )
            })?;
        let torque_ready = CTRL_TORQUE_READY
            .open(&node, &cell.name)?
            .notifier_builder()
            .default_event_id(TORQUE_READY)
            .create()
            .at(CTRL_TORQUE_READY.leaf)?;
        let status = CTRL_STATUS
            .open(&node, &cell.name)?
            .publisher_builder()
            .set_degradation_handler(delta_service::count_failed_connections)
            .create()
            .at(CTRL_STATUS.leaf)?;
        Ok(Ports {
            state,
            state_ready,
            io_status,
            setpoints,
            setpoints_ready,
            torque: LoanAhead::new(torque, TorqueCommand::new(Header::ZERO, 0, [0.0; 3])),
            torque_ready,
            status,
            _node: node,
        })
    }

    /// Subscribers that attached since are connected here, in the slack, not in the next
    /// cycle's torque send (in spin mode the idle poll does it as well).
    fn connect_new_subscribers(&self) {
        connect_new_subscribers(self.torque.publisher());
        connect_new_subscribers(&self.status);
    }

    fn receive_setpoints(&self, cycle: &mut ControllerCycle) -> Result<()> {
        while let Some(chunk) = self.setpoints.receive().at(PLAN_SETPOINTS.leaf)? {
            cycle.receive_chunk(chunk.payload());
        }
        Ok(())
    }

    /// The slack after a cycle's sends: what the next torque needs and can be had now, so that
    /// the critical path does not wait for it (the setpoints published so far, the I/O
    /// statuses, the next torque sample), then the subscribers that attached.
    fn between_cycles(&mut self, cycle: &mut ControllerCycle) -> Result<()> {
        self.receive_setpoints(cycle)?;
        while let Some(s) = self.io_status.receive().at(IO_STATUS.leaf)? {
            cycle.receive_io_status(s.payload());
        }
        self.torque.loan_next().at(CTRL_TORQUE.leaf)?;
        self.connect_new_subscribers();
        Ok(())
    }

    /// The cycles, until shutdown, the I/O process's end or a lockstep timeout; the reason when
    /// the process must fail.
    fn run_cycles(
        &mut self,
        cycle: &mut ControllerCycle,
        wake: WakeMode,
        mut spin: SpinSchedule,
        allocations: &mut AllocationWindow,
    ) -> Result<Option<String>> {
        let lockstep = self.setpoints_ready.is_some();
        let mut last_state_stamp: Option<u64> = None;
        let mut waited_for_setpoints = Duration::ZERO;
        loop {
            if shutdown::requested() {
                return Ok(None);
            }
            let timeout = cycle.state_timeout();
            let mut state_was_waiting = false;
            let event = match wake {
                WakeMode::Event => wait_event(&self.state_ready, timeout).at(IO_STATE_READY.leaf)?,
                WakeMode::Spin => {
                    let poll_from = last_state_stamp.and_then(|t| spin.poll_from(t));
                    let (event, waiting) =
                        spin_for_state(&self.state, &self.state_ready, timeout, poll_from, || {
                            self.connect_new_subscribers()
                        })?;
                    state_was_waiting = waiting;
                    event
                }
            };
            match event {
                Some(id) if id == IO_STOPPED => return Ok(None),
                Some(id) if id == IO_DEAD => return Ok(Some("the I/O process died".into())),
                Some(id) if id == STATE_READY => {}
                Some(_) => continue,
                None => {
                    if let Some(status) = cycle.state_timed_out() {
                        publish(&self.status, status).at(CTRL_STATUS.leaf)?;
                    }
                    continue;
                }
            }
            while let Some(s) = self.state.receive().at(IO_STATE.leaf)? {
                cycle.receive_state(*s.payload());
            }
            let header = match cycle.take_state(monotonic_ns()) {
                Intake::Nothing => continue,
                Intake::Stopped(status) => {
                    publish(&self.status, status).at(CTRL_STATUS.leaf)?;
                    continue;
                }
                Intake::State(header) => header,
            };
            spin.observe(header.stamp_ns, state_was_waiting);
            last_state_stamp = Some(header.stamp_ns);

            // Setpoints arrive in the slack; only a state they do not cover yet receives them
            // here, and in lockstep waits for the one of this cycle.
            if cycle.lacks_setpoint() {
                if let Some(l) = &self.setpoints_ready {
                    while l.try_wait_one().at(PLAN_SETPOINTS_READY.leaf)?.is_some() {}
                }
                loop {
                    self.receive_setpoints(cycle)?;
                    let Some(listener) = self
                        .setpoints_ready
                        .as_ref()
                        .filter(|_| cycle.awaits_setpoint())
                    else {
                        break;
                    };
                    // Wait in short slices and re-publish the status meanwhile, so that a planner
                    // started now (a successor or a replacement) sees where the controller is.
                    match wait_event(listener, STATUS_REPUBLISH).at(PLAN_SETPOINTS_READY.leaf)? {
                        Some(_) => waited_for_setpoints = Duration::ZERO,
                        None => {
                            waited_for_setpoints += STATUS_REPUBLISH;
                            publish(&self.status, cycle.status()).at(CTRL_STATUS.leaf)?;
                            let limit = cycle.policy().lockstep_timeout;
                            if waited_for_setpoints >= limit {
                                return Ok(Some(format!(
                                    "lockstep: no setpoint for cycle {} within {limit:?}",
                                    header.cycle
                                )));
                            }
                        }
                    }
                    if shutdown::requested() {
                        return Ok(None);
                    }
                }
            }

            let computed_ns = match cycle.compute_torque() {
                Torque::Publish(torque) => {
                    let computed_ns = monotonic_ns();
                    self.torque.publish(&torque).at(CTRL_TORQUE.leaf)?;
                    computed_ns
                }
                Torque::Withheld(status) => {
                    publish(&self.status, status).at(CTRL_STATUS.leaf)?;
                    self.between_cycles(cycle)?;
                    continue;
                }
            };
            let sent = Sent {
                computed_ns,
                sent_ns: monotonic_ns(),
            };
            // Only the lockstep clock waits for this notification (a socket send); a real-time
            // I/O process reads the torque at its own cycle.
            if lockstep {
                self.torque_ready.notify().at(CTRL_TORQUE_READY.leaf)?;
            }
            let status = cycle.finish_cycle(sent, allocations.is_open());
            publish(&self.status, status).at(CTRL_STATUS.leaf)?;
            self.between_cycles(cycle)?;
            // Count allocations on this thread once the peers are connected.
            allocations.after_cycle(cycle.counts().cycles);
        }
    }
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
    let has_samples = || state_sub.has_samples().at(IO_STATE.leaf);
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
            while let Some(id) = state_ready.try_wait_one().at(IO_STATE_READY.leaf)? {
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
