//! CoE emergencies against the in-process emulator: a drive that answers an SDO of the PDO
//! mapping with an emergency gives a start-up error naming the drive and the code (ethercrab
//! 0.7.1 unpatched panics on `assert_ne!(.., CoeService::Emergency)` or fails to decode, see
//! third_party/PATCHES.md); an emergency in OP is read from the mailbox, latches a `DriveFault`
//! with its code and puts the drives in the safe state.

use delta_config::{EthercatSection, SyncMode};
use delta_ecat_sim::inprocess::InProcess;
use delta_ethercat_io::bus::{self, BringUpError, Storage};
use delta_ethercat_io::engine::{Engine, MAILBOX_POLL_CYCLES, Measured, TorqueIn};
use delta_protocol::FaultCode;
use delta_robot::Vector3;
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use std::sync::Arc;

mod common;

use common::{PERIOD_S, status};

fn segment() -> std::sync::Arc<std::sync::Mutex<delta_ecat_sim::Segment>> {
    common::segment(&config())
}

fn config() -> EthercatSection {
    EthercatSection {
        pdu_timeout_s: 0.15,
        pdu_retries: 1,
        // Longer than this VM's stalls between the test's cycles.
        sm_watchdog_ms: 3000.0,
        // Cycles as fast as the test runs them, on no clock (distributed clocks: tests/dc.rs).
        sync: SyncMode::FreeRun,
        ..EthercatSection::shipped()
    }
}

#[test]
fn an_emergency_answering_the_pdo_mapping_is_a_start_up_error_naming_drive_and_code() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    // 0x8611 (following error) has a low byte whose top bits are no SDO command (unpatched:
    // `Wire(InvalidValue)`); 0x3220 (DC link undervoltage) has one (unpatched: the panic).
    for (drive, code, register) in [(0usize, 0x8611u16, 0x11u8), (2, 0x3220, 0x05)] {
        seg.lock().unwrap().emergency(drive, code).unwrap();
        let e = block_on(Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status()))
            .err()
            .expect("the emergency fails the bring-up");
        match e {
            BringUpError::Emergency {
                position,
                joint,
                code: got,
                register: reg,
                ..
            } => {
                assert_eq!((usize::from(position), usize::from(joint)), (drive, drive));
                assert_eq!((got, reg), (code, register));
            }
            other => panic!("not an emergency error: {other}"),
        }
        assert_eq!(
            e.to_string(),
            format!(
                "drive at bus position {drive} (joint {drive}) answered the PDO mapping by SDO \
                 (PRE-OP) with CoE emergency {code:#06x} (error register {register:#04x}): the \
                 drive reports an error; clear its cause (see the drive's manual for the code) \
                 and start again"
            )
        );
        assert_eq!(
            seg.lock()
                .unwrap()
                .esc(drive)
                .unwrap()
                .emergencies_waiting(),
            0
        );
    }
    // The emergency was answered once: the next bring-up on the same MainDevice succeeds.
    block_on(Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())).expect("bring-up");
}

#[test]
fn an_emergency_in_op_latches_a_drive_fault_with_its_code_and_the_safe_state() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    {
        let mut engine =
            block_on(Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())).unwrap();
        // Gravity compensation from the emulated plant's model, fresh every cycle.
        let mut last: Option<[f64; 3]> = None;
        let mut k = 0u64;
        let mut step = |engine: &mut Engine<'_>, k: &mut u64| {
            let newest = last.map(|tau| TorqueIn { cycle: *k - 1, tau });
            let m = block_on(engine.cycle(*k, newest, false));
            block_on(engine.poll_mailbox(*k));
            last = match m {
                Measured::State(fb) => {
                    let s = seg.lock().unwrap();
                    let g = s
                        .plant()
                        .model()
                        .terms(&Vector3::from(fb.q), &Vector3::zeros())
                        .unwrap()
                        .gravity;
                    Some([g[0], g[1], g[2]])
                }
                Measured::Nothing => None,
            };
            *k += 1;
            m
        };
        let mut enabled = false;
        for _ in 0..50 {
            if let Measured::State(fb) = step(&mut engine, &mut k)
                && fb.all_enabled()
            {
                enabled = true;
                break;
            }
        }
        assert!(enabled, "drives enabled; fault {:?}", engine.fault());
        assert!(!seg.lock().unwrap().plant().brakes_engaged());

        seg.lock().unwrap().emergency(1, 0x4310).unwrap();
        assert!(seg.lock().unwrap().esc(1).unwrap().input_mailbox_full());
        // Every drive's mailbox is read within three polls.
        for _ in 0..3 * MAILBOX_POLL_CYCLES + 1 {
            step(&mut engine, &mut k);
        }
        assert!(
            !seg.lock().unwrap().esc(1).unwrap().input_mailbox_full(),
            "the mailbox was read and handed back"
        );
        let fault = engine.fault();
        assert_eq!(fault.fault_code(), Some(FaultCode::DriveFault));
        assert_eq!(fault.joint, 1);
        assert_eq!(fault.value, f64::from(0x4310u16), "the emergency's code");
        let e = engine.last_emergency().expect("the emergency is kept");
        assert_eq!((e.position, e.joint), (1, 1));
        assert_eq!(e.emergency.register, 0x09, "generic + temperature");
        assert_eq!(engine.counters.emergencies, 1);
        // The safe state: out of operation, the brakes hold the arms.
        for _ in 0..5 {
            step(&mut engine, &mut k);
        }
        assert_eq!(engine.status().drives_enabled, 0);
        assert!(seg.lock().unwrap().plant().brakes_engaged());
        let held = seg.lock().unwrap().plant().state().q;
        for _ in 0..10 {
            step(&mut engine, &mut k);
        }
        assert_eq!(seg.lock().unwrap().plant().state().q, held);
    }
}
