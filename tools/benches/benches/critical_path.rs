//! The controller's cycle split at the torque, per law, in steady state (GL history full,
//! Nm = 4000, a planner stream in the ring):
//!
//! * `critical_path/<law>`: what lies between the state in hand and the torque ready to publish,
//!   as the controller's loop runs it through `ControllerCycle`: the state copied out of its
//!   sample and validated (`receive_state`), taken up at the wake-up time (`take_state`), the
//!   model evaluated and the limits checked on it, the reference looked up, the law's torque and
//!   the torque sample filled in (`compute_torque`). Hot: the rest of the cycle ran just before.
//!   Flushed (`<law>/flushed`): a 4 MiB buffer, larger than the L2 cache, is swept before every
//!   iteration, as if the controller had slept.
//! * `slack/<law>`: what the loop does after the publish, `ControllerCycle::finish_cycle` (the
//!   law's post_update with the GL push and the tails of the next cycle, the statistics, the
//!   miss accounting, the status).
//! * `critical_path/<law>/ride`: the same with every setpoint riding a conveyor (weight 1, the
//!   belt 1 mm ahead of the plan's forecast): the reference moved with the belt of the state's
//!   count (`delta_controller::belt`, one FK, one IK, two Jacobian terms) on top.
//! * `critical_path/clock-only`: two `Instant::now()` around nothing, the timer's own share of
//!   every timed iteration above (each is timed on its own, because the untimed rest of the
//!   cycle runs between them).
//!
//! `cargo bench -p delta-benches --bench critical_path -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use delta_control::{Controller, ControllerKind, GainProfile};
use delta_controller::{
    BeltFollower, ControllerCore, ControllerCycle, CycleSetup, FaultPolicy, HandoverLimits, Intake,
    Sent, Torque,
};
use delta_conveyor::Belt;
use delta_protocol::{
    BeltRide, Epoch, Header, JointSetpoint, JointState, SETPOINT_CHUNK_LEN, SetpointChunk,
    TorqueCommand,
};
use delta_robot::{DeltaModel, Geometry, MassParams, WorkspaceLimits};
use delta_rt_support::monotonic_ns;
use std::hint::black_box;
use std::time::{Duration, Instant};

const TS: f64 = 0.5e-3;
const TAU_MAX: f64 = 100.0;
/// Larger than the L2 cache of the machines this runs on (BENCHMARKS.md).
const FLUSH_BYTES: usize = 4 << 20;
const CACHE_LINE: usize = 64;
const LIMITS: HandoverLimits = HandoverLimits {
    deceleration_radps2: 20.0,
    position_tolerance_rad: 1e-3,
    velocity_tolerance_radps: 1e-2,
};

/// Reference and measurement of cycle k: a joint sinusoid around home, the measurement lagging.
fn sample(k: u64) -> (JointSetpoint, [f64; 3], [f64; 3]) {
    let t = k as f64 * TS;
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let angle = [w * t, w * t + 2.1, w * t + 4.2];
    let setpoint = JointSetpoint {
        q: angle.map(|a| 0.325430 + 0.12 * a.sin()),
        qdot: angle.map(|a| 0.12 * w * a.cos()),
        qddot: angle.map(|a| -0.12 * w * w * a.sin()),
    };
    let q = std::array::from_fn(|i| setpoint.q[i] + 1e-3 * (angle[i] + 0.4).cos());
    let qdot = std::array::from_fn(|i| setpoint.qdot[i] + 1e-2 * (3.0 * angle[i]).sin());
    (setpoint, q, qdot)
}

/// Encoder counts per metre of the riding benchmark's belt, and counts per cycle (0.5 m/s).
const COUNTS_PER_M: f64 = 100_000.0;
const COUNTS_PER_CYCLE: u32 = 25;
/// How far the belt runs ahead of the plan's forecast in the riding benchmark (1 mm).
const AHEAD_COUNTS: u32 = 100;

/// The belt count of cycle k.
fn belt_count(k: u64) -> u32 {
    (k as u32).wrapping_mul(COUNTS_PER_CYCLE)
}

/// A controller cell without the IPC: the cycle, the states the I/O process would send, and a
/// planner keeping the ring a chunk ahead.
struct Cell {
    cycle: ControllerCycle,
    epoch: Epoch,
    k: u64,
    planned_until: u64,
    /// Every setpoint rides the belt.
    riding: bool,
}

impl Cell {
    fn new(kind: ControllerKind, riding: bool) -> Cell {
        let model = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
        let law = Controller::new(kind, &GainProfile::RECOMMENDED, model, TS);
        let policy = FaultPolicy {
            workspace: WorkspaceLimits::SPEC,
            stale_state_timeout: Duration::from_millis(50),
            lockstep_timeout: Duration::from_secs(5),
            max_consecutive_bad_samples: 3,
            max_saturated_cycles: u32::MAX,
            max_consecutive_misses: 0,
            // The bench's states are not a physical motion (the observer would see a collision
            // in them), and the observer runs after the publish, outside the path measured here.
            collision: delta_controller::collision::CollisionSection {
                enabled: false,
                observer_gain_per_s: 100.0,
                threshold_nm: [10.0; 3],
            },
        };
        let epoch = Epoch::from_raw(7).expect("non-zero");
        let setup = CycleSetup {
            // The status's law code: not looked at here.
            law: ControllerKind::Pid,
            epoch,
            machine_verdict: 0,
            lockstep: false,
            period_ns: (TS * 1e9) as u64,
            trace_cycles: None,
            clock: monotonic_ns,
        };
        let belt = Belt::new([-0.6, 0.0, -1.05], [1.0, 0.0], COUNTS_PER_M, 0.4).expect("a belt");
        let core =
            ControllerCore::new(law, TS, TAU_MAX, LIMITS).with_belts(BeltFollower::new(&[belt]));
        let mut cell = Cell {
            cycle: ControllerCycle::new(core, policy, setup),
            epoch,
            k: 0,
            planned_until: 0,
            riding,
        };
        // Fill the GL history (Nm = 4000) so that every push sums all the lags.
        for _ in 0..5000 {
            cell.plan_ahead();
            let state = cell.state();
            black_box(cell.critical(&state));
            cell.slack();
        }
        cell
    }

    /// The planner's side: chunks up to two ahead of the next cycle (not part of either figure).
    fn plan_ahead(&mut self) {
        while self.planned_until < self.k + 2 * SETPOINT_CHUNK_LEN as u64 {
            let first = self.planned_until;
            let mut chunk = SetpointChunk::empty(Header::new(first, 1, self.epoch), first);
            chunk.count = SETPOINT_CHUNK_LEN as u32;
            for (i, (point, ride)) in chunk.points.iter_mut().zip(&mut chunk.rides).enumerate() {
                let k = first + i as u64;
                *point = sample(k).0;
                if self.riding {
                    *ride = BeltRide {
                        weight: 1.0,
                        weight_rate: 0.0,
                        speed_mps: 0.5,
                        count: belt_count(k).wrapping_sub(AHEAD_COUNTS),
                        conveyor: 0,
                    };
                }
            }
            self.cycle.receive_chunk(&chunk);
            self.planned_until += SETPOINT_CHUNK_LEN as u64;
        }
    }

    /// The state of the next cycle, as the I/O process publishes it.
    fn state(&self) -> JointState {
        let (_, q, qdot) = sample(self.k);
        JointState::new(
            Header::new(self.k, monotonic_ns(), self.epoch),
            q,
            qdot,
            [0.0; 3],
        )
        .with_belts(&[belt_count(self.k)])
    }

    /// State in hand → torque ready to publish.
    #[inline(never)]
    fn critical(&mut self, sample: &JointState) -> TorqueCommand {
        self.cycle.receive_state(*black_box(sample));
        let Intake::State(_) = self.cycle.take_state(monotonic_ns()) else {
            panic!("a valid state is taken up");
        };
        let torque = match self.cycle.compute_torque() {
            Torque::Publish(torque) => torque,
            Torque::Withheld(status) => panic!("no torque: {status:?}"),
        };
        self.k += 1;
        torque
    }

    /// After the publish: the rest of the cycle.
    #[inline(never)]
    fn slack(&mut self) {
        let now = monotonic_ns();
        let sent = Sent {
            computed_ns: now,
            sent_ns: now,
        };
        black_box(self.cycle.finish_cycle(sent, true));
    }
}

/// Reads and writes one byte per cache line of `buffer`: afterwards the caches hold it, not
/// what the controller touched.
fn flush(buffer: &mut [u8]) {
    for line in buffer.chunks_exact_mut(CACHE_LINE) {
        line[0] = line[0].wrapping_add(1);
    }
    black_box(buffer);
}

fn bench_critical_path(c: &mut Criterion) {
    let mut buffer = vec![0u8; FLUSH_BYTES];
    let mut group = c.benchmark_group("critical_path");
    group.bench_function("clock-only", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let start = Instant::now();
                total += black_box(start).elapsed();
            }
            total
        })
    });
    for kind in ControllerKind::ALL {
        for (flushed, riding) in [(false, false), (true, false), (false, true)] {
            // Built when its benchmark runs, so that a filtered run (callgrind) runs one law only.
            let mut cell = None;
            let name = match (flushed, riding) {
                (false, false) => kind.cli_name().to_string(),
                (true, _) => format!("{}/flushed", kind.cli_name()),
                (false, true) => format!("{}/ride", kind.cli_name()),
            };
            group.bench_function(name, |b| {
                let cell = cell.get_or_insert_with(|| Cell::new(kind, riding));
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        cell.plan_ahead();
                        let state = cell.state();
                        if flushed {
                            flush(&mut buffer);
                        }
                        let start = Instant::now();
                        let torque = cell.critical(&state);
                        total += start.elapsed();
                        black_box(torque);
                        cell.slack();
                    }
                    total
                })
            });
        }
    }
    group.finish();

    let mut group = c.benchmark_group("slack");
    for kind in ControllerKind::ALL {
        let mut cell = None;
        group.bench_function(kind.cli_name(), |b| {
            let cell = cell.get_or_insert_with(|| Cell::new(kind, false));
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    cell.plan_ahead();
                    let state = cell.state();
                    black_box(cell.critical(&state));
                    let start = Instant::now();
                    cell.slack();
                    total += start.elapsed();
                }
                total
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_critical_path);
criterion_main!(benches);
