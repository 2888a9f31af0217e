//! The real-time hot path over iceoryx2 allocates nothing once connected: loan, write, send,
//! receive, validate, drop, plus the state-ready event. Proven with the counting allocator over
//! 10 000 steady-state cycles.
//!
//! Measured with this test: iceoryx2 0.9.3 makes 0 allocations per cycle; 0.10.0 makes one per
//! `loan_uninit()` (the `Rc`/`Arc` of the sample's shared state, `ChunkMutSharedState::new`),
//! which is why the workspace pins 0.9.3.

mod common;

use common::IpcSandbox;
use delta_alloc_counter::{CountingAllocator, count_allocations};
use delta_protocol::registry::{CTRL_TORQUE, IO_STATE, IO_STATE_READY, PLAN_SETPOINTS};
use delta_protocol::services::STATE_READY;
use delta_protocol::{
    CellName, Epoch, Header, JointSetpoint, JointState, SETPOINT_CHUNK_LEN, SetpointChunk,
    TorqueCommand,
};
use iceoryx2::prelude::SignalHandlingMode;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const WARM_UP: u64 = 100;
const CYCLES: u64 = 10_000;

#[test]
fn steady_state_cycle_does_not_allocate() {
    let sandbox = IpcSandbox::new("al");
    let cell = CellName::new("alloc").unwrap();
    let node = delta_service::node::create_node(
        "alloc-test",
        &sandbox.config,
        SignalHandlingMode::Disabled,
    )
    .expect("node");

    let state = IO_STATE.open(&node, &cell).unwrap();
    let torque = CTRL_TORQUE.open(&node, &cell).unwrap();
    let setpoints = PLAN_SETPOINTS.open(&node, &cell).unwrap();
    let ready = IO_STATE_READY.open(&node, &cell).unwrap();

    let state_pub = state.publisher_builder().create().unwrap();
    let state_sub = state.subscriber_builder().buffer_size(4).create().unwrap();
    let torque_pub = torque.publisher_builder().create().unwrap();
    let torque_sub = torque.subscriber_builder().buffer_size(4).create().unwrap();
    let setpoint_pub = setpoints.publisher_builder().create().unwrap();
    let setpoint_sub = setpoints
        .subscriber_builder()
        .buffer_size(4)
        .create()
        .unwrap();
    let notifier = ready
        .notifier_builder()
        .default_event_id(STATE_READY)
        .create()
        .unwrap();
    let listener = ready.listener_builder().create().unwrap();

    let io_epoch = Epoch::generate();
    let ctrl_epoch = Epoch::generate();
    let mut checksum = 0.0;

    // One cycle of the whole loop, as the I/O process, controller and planner would run it.
    let mut cycle = |k: u64| -> u64 {
        let mut received = 0;
        // Planner: one chunk every 32 cycles.
        if k.is_multiple_of(SETPOINT_CHUNK_LEN as u64) {
            let mut chunk = SetpointChunk::empty(Header::new(k, k, ctrl_epoch), k + 64);
            chunk.count = SETPOINT_CHUNK_LEN as u32;
            chunk.points = [JointSetpoint::at_rest([0.1, 0.2, 0.3]); SETPOINT_CHUNK_LEN];
            setpoint_pub
                .loan_uninit()
                .unwrap()
                .write_payload(chunk)
                .send()
                .unwrap();
        }
        // I/O: publish state k, wake the controller.
        let js = JointState::new(
            Header::new(k, k, io_epoch),
            [0.1, 0.2, 0.3],
            [0.0; 3],
            [0.0; 3],
        );
        state_pub
            .loan_uninit()
            .unwrap()
            .write_payload(js)
            .send()
            .unwrap();
        notifier.notify().unwrap();
        // Controller: wake, read state, answer with torque k.
        while let Some(id) = listener.try_wait_one().unwrap() {
            assert_eq!(id, STATE_READY);
        }
        while let Some(s) = setpoint_sub.receive().unwrap() {
            s.payload().validate().unwrap();
            received += 1;
        }
        while let Some(s) = state_sub.receive().unwrap() {
            let p = s.payload();
            p.validate().unwrap();
            let tau = [-p.q[0], -p.q[1], -p.q[2]];
            let cmd = TorqueCommand::new(
                Header::new(p.header.cycle, k, ctrl_epoch),
                p.header.epoch,
                tau,
            );
            torque_pub
                .loan_uninit()
                .unwrap()
                .write_payload(cmd)
                .send()
                .unwrap();
            received += 1;
        }
        // I/O: apply torque k at k + 1.
        while let Some(t) = torque_sub.receive().unwrap() {
            t.payload().validate().unwrap();
            checksum += t.payload().tau[0];
            received += 1;
        }
        received
    };

    // Warm-up: the first send/receive of each port connects to its peers (that allocates).
    // Counted too, as a check that the counting allocator is live in this binary.
    let (warm, warm_up_allocations) =
        count_allocations(|| (0..WARM_UP).map(&mut cycle).sum::<u64>());
    assert!(warm > 0, "nothing arrived during warm-up");
    assert!(
        warm_up_allocations > 0,
        "connecting allocates: is the counting allocator installed?"
    );

    let (received, allocations) = count_allocations(|| {
        let mut n = 0;
        for k in WARM_UP..WARM_UP + CYCLES {
            n += cycle(k);
        }
        n
    });
    eprintln!(
        "iceoryx2 hot path: warm-up {warm_up_allocations} allocations over {WARM_UP} cycles; \
         steady state {allocations} allocations over {CYCLES} cycles ({received} samples received)"
    );
    let chunks = (WARM_UP..WARM_UP + CYCLES)
        .filter(|k| k.is_multiple_of(SETPOINT_CHUNK_LEN as u64))
        .count();
    assert_eq!(
        received,
        2 * CYCLES + chunks as u64,
        "every sample sent must arrive"
    );
    assert!(checksum < 0.0);
    assert_eq!(
        allocations, 0,
        "the steady-state loan/write/send/receive cycle allocated"
    );
}
