//! Fault handling of delta-ethercat-io's cycle policy (`Engine`) against the in-process
//! emulator: a drive fault ends in the safe state with the drive's error code in the fault
//! record; an unplugged segment gives a timeout, the safe state, and re-initialisation (mapping
//! redone) once it is plugged in again; a reset clears the latch and fresh torque then enables
//! the drives.

use delta_config::{EthercatSection, SyncMode};
use delta_ecat_sim::Segment;
use delta_ecat_sim::drive::ERROR_WATCHDOG;
use delta_ecat_sim::inprocess::InProcess;
use delta_ethercat_io::bus::{self, CycleError, Storage};
use delta_ethercat_io::cia402::State;
use delta_ethercat_io::engine::{Engine, Measured, TorqueIn};
use delta_protocol::{FaultCode, WatchdogState};
use delta_robot::Vector3;
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod common;

use common::{PERIOD_S, status};

fn segment() -> Arc<Mutex<Segment>> {
    common::segment(&config())
}

fn config() -> EthercatSection {
    EthercatSection {
        // Generous for a loaded VM, short enough for the test.
        pdu_timeout_s: 0.15,
        pdu_retries: 1,
        reinit_interval_s: 0.05,
        // Longer than the test's own pauses (and this VM's stalls): the watchdog has its test.
        sm_watchdog_ms: 3000.0,
        // Cycles as fast as the test runs them, on no clock (distributed clocks: tests/dc.rs).
        sync: SyncMode::FreeRun,
        ..EthercatSection::shipped()
    }
}

/// A controller stand-in: gravity compensation from the emulated plant's model at the measured
/// state, answering every state (fresh torque every cycle).
struct Loop<'e, 'md> {
    engine: &'e mut Engine<'md>,
    segment: Arc<Mutex<Segment>>,
    k: u64,
    last: Option<[f64; 3]>,
}

impl Loop<'_, '_> {
    async fn step(&mut self, reset: bool) -> Measured {
        let newest = self.last.map(|tau| TorqueIn {
            cycle: self.k - 1,
            tau,
        });
        let m = self.engine.cycle(self.k, newest, reset).await;
        self.last = match m {
            Measured::State(fb) => {
                let seg = self.segment.lock().unwrap();
                let q = Vector3::from(fb.q);
                let g = seg
                    .plant()
                    .model()
                    .terms(&q, &Vector3::zeros())
                    .unwrap()
                    .gravity;
                Some([g[0], g[1], g[2]])
            }
            Measured::Nothing => None,
        };
        self.k += 1;
        m
    }

    /// Steps until all drives are enabled.
    async fn enable(&mut self) {
        for _ in 0..50 {
            if let Measured::State(fb) = self.step(false).await
                && fb.all_enabled()
            {
                return;
            }
        }
        panic!("drives not enabled; fault {:?}", self.engine.fault());
    }
}

#[test]
fn drive_fault_ends_in_the_safe_state_with_the_drive_error_code() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .unwrap();
        let mut lp = Loop {
            engine: &mut engine,
            segment: Arc::clone(&seg),
            k: 0,
            last: None,
        };
        lp.enable().await;
        assert_eq!(lp.engine.status().watchdog, WatchdogState::Armed as u8);
        assert!(!seg.lock().unwrap().plant().brakes_engaged());

        seg.lock().unwrap().fault_drive(1, 0x7500).unwrap();
        let mut fb = None;
        for _ in 0..5 {
            if let Measured::State(f) = lp.step(false).await {
                fb = Some(f);
            }
        }
        let fault = lp.engine.fault();
        assert_eq!(fault.fault_code(), Some(FaultCode::DriveFault));
        assert_eq!(fault.joint, 1, "drive at position 1 moves joint 1");
        assert_eq!(fault.value, f64::from(0x7500u16), "the drive's error code");
        let fb = fb.unwrap();
        assert_eq!(fb.enabled, 0, "all drives out of operation");
        assert_eq!(fb.states[1], Some(State::Fault));
        assert_eq!(fb.states[0], Some(State::QuickStopActive));
        assert_eq!(lp.engine.status().drives_enabled, 0);
        // The safe state: the arms are held, the controller's torque is not applied.
        let held = seg.lock().unwrap().plant().state().q;
        for _ in 0..20 {
            lp.step(false).await;
        }
        assert!(seg.lock().unwrap().plant().brakes_engaged());
        assert_eq!(seg.lock().unwrap().plant().state().q, held);
        assert_eq!(
            lp.engine.fault().fault_code(),
            Some(FaultCode::DriveFault),
            "latched"
        );

        // A reset clears the latch; the fresh torque that follows resets the drive fault and
        // re-enables.
        lp.step(true).await;
        assert!(!lp.engine.fault().is_fault());
        lp.enable().await;
        let s = seg.lock().unwrap();
        assert_eq!(
            s.esc(1).unwrap().app.error_code(),
            0,
            "fault reset clears 0x603F"
        );
        assert!(!s.plant().brakes_engaged());
    });
}

#[test]
fn unplugged_segment_times_out_to_the_safe_state_and_is_reinitialised_when_plugged_in() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .unwrap();
        let mut lp = Loop {
            engine: &mut engine,
            segment: Arc::clone(&seg),
            k: 0,
            last: None,
        };
        lp.enable().await;

        seg.lock().unwrap().unplug();
        let first = lp.step(false).await;
        assert_eq!(first, Measured::Nothing);
        assert!(
            matches!(
                lp.engine.last_error(),
                Some(CycleError::Bus(ethercrab::error::Error::Timeout(_)))
            ),
            "{:?}",
            lp.engine.last_error()
        );
        let fault = lp.engine.fault();
        assert_eq!(fault.fault_code(), Some(FaultCode::BusError));
        assert_eq!(fault.joint, delta_protocol::samples::NO_JOINT);
        assert_eq!(lp.engine.status().drives_enabled, 0);
        for _ in 0..2 {
            lp.step(false).await;
        }
        assert!(lp.engine.is_lost(), "lost after 3 failed cycles");
        let deadline = Instant::now() + Duration::from_secs(30);
        while lp.engine.counters.reinit_attempts < 2 {
            assert!(Instant::now() < deadline, "no re-initialisation attempt");
            lp.step(false).await;
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(lp.engine.counters.reinits, 0);
        // A reset is refused while the segment does not answer.
        lp.step(true).await;
        assert!(lp.engine.fault().is_fault());

        seg.lock().unwrap().plug();
        let deadline = Instant::now() + Duration::from_secs(30);
        while lp.engine.is_lost() {
            assert!(Instant::now() < deadline, "not re-initialised");
            lp.step(false).await;
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(lp.engine.counters.reinits, 1);
        {
            let s = seg.lock().unwrap();
            for i in 0..3 {
                let esc = s.esc(i).unwrap();
                assert_eq!(esc.al_state(), 8, "drive {i} back in OP");
                assert_eq!(
                    esc.app.input_len(),
                    // Drive 0's with the belt encoder it reads.
                    cfg.drive_profile(&cfg.drives[i]).unwrap().bytes(false),
                    "mapping redone after the power cycle"
                );
            }
        }
        // Still latched: the drives stay out of operation until a reset.
        for _ in 0..10 {
            if let Measured::State(fb) = lp.step(false).await {
                assert_eq!(fb.enabled, 0);
            }
        }
        assert_eq!(lp.engine.fault().fault_code(), Some(FaultCode::BusError));
        lp.step(true).await;
        assert!(!lp.engine.fault().is_fault(), "reset cleared the latch");
        lp.enable().await;
        assert!(lp.engine.counters.segment_lost == 1);
    });
}

#[test]
fn torque_watchdog_trips_to_zero_torque_and_quick_stop() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.01, 100.0, status())
            .await
            .unwrap();
        let mut lp = Loop {
            engine: &mut engine,
            segment: Arc::clone(&seg),
            k: 0,
            last: None,
        };
        lp.enable().await;
        // The controller goes silent: 0.01 s is 20 cycles.
        let mut k = lp.k;
        for _ in 0..19 {
            lp.engine.cycle(k, None, false).await;
            k += 1;
        }
        assert!(
            !lp.engine.fault().is_fault(),
            "held within the watchdog time"
        );
        assert_eq!(lp.engine.status().drives_enabled, 0b111);
        for _ in 0..5 {
            lp.engine.cycle(k, None, false).await;
            k += 1;
        }
        assert_eq!(
            lp.engine.fault().fault_code(),
            Some(FaultCode::TorqueTimeout)
        );
        assert_eq!(lp.engine.status().watchdog, WatchdogState::Tripped as u8);
        assert_eq!(lp.engine.status().drives_enabled, 0);
        assert!(seg.lock().unwrap().plant().brakes_engaged());
        // A reset clears the latch even while no torque comes (a frozen controller waits for
        // that), but the drives stay out of operation and braked until fresh torque arrives.
        lp.engine.cycle(k, None, true).await;
        k += 1;
        assert!(!lp.engine.fault().is_fault(), "reset cleared the latch");
        assert_eq!(lp.engine.status().watchdog, WatchdogState::Disarmed as u8);
        assert_eq!(lp.engine.policy().counters().resets, 1);
        for _ in 0..100 {
            lp.engine.cycle(k, None, false).await;
            k += 1;
        }
        assert_eq!(
            lp.engine.status().watchdog,
            WatchdogState::Disarmed as u8,
            "a disarmed watchdog does not trip"
        );
        assert_eq!(lp.engine.status().drives_enabled, 0);
        assert!(seg.lock().unwrap().plant().brakes_engaged());
        // The controller's first fresh torque arms the watchdog and enables the drives.
        lp.k = k;
        lp.last = None;
        lp.step(false).await;
        lp.enable().await;
        assert_eq!(lp.engine.status().watchdog, WatchdogState::Armed as u8);
        assert!(!seg.lock().unwrap().plant().brakes_engaged());
    });
}

#[test]
fn dropped_replies_are_retried_and_too_many_or_too_late_are_a_bus_error() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.5, 100.0, status())
            .await
            .unwrap();
        let mut lp = Loop {
            engine: &mut engine,
            segment: Arc::clone(&seg),
            k: 0,
            last: None,
        };
        lp.enable().await;
        // One lost reply: the retry (pdu_retries = 1) brings the cycle through.
        seg.lock().unwrap().knobs.drop_replies = 1;
        assert!(matches!(lp.step(false).await, Measured::State(_)));
        assert!(!lp.engine.fault().is_fault());
        assert_eq!(seg.lock().unwrap().stats().dropped, 1);
        // A reply later than the PDU timeout (0.15 s) on every attempt: a bus error.
        seg.lock().unwrap().knobs.reply_delay = Duration::from_millis(20);
        assert!(
            matches!(lp.step(false).await, Measured::State(_)),
            "20 ms is in time"
        );
        assert!(!lp.engine.fault().is_fault());
        seg.lock().unwrap().knobs.reply_delay = Duration::from_millis(400);
        assert_eq!(lp.step(false).await, Measured::Nothing);
        assert_eq!(lp.engine.fault().fault_code(), Some(FaultCode::BusError));
        seg.lock().unwrap().knobs.reply_delay = Duration::ZERO;
        // Two lost replies in a row: retries exhausted, also a bus error (already latched).
        std::thread::sleep(Duration::from_millis(500));
        seg.lock().unwrap().knobs.drop_replies = 2;
        assert_eq!(lp.step(false).await, Measured::Nothing);
        assert_eq!(lp.engine.status().bus_errors, 2);
        // The bus answers again: the drives report, out of operation (latched).
        let mut answered = false;
        for _ in 0..10 {
            if let Measured::State(fb) = lp.step(false).await {
                assert_eq!(fb.enabled, 0);
                answered = true;
            }
        }
        assert!(answered, "the segment answers again");
        assert!(!lp.engine.is_lost());
    });
}

#[test]
fn a_drive_other_than_configured_is_an_error_at_start() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let mut cfg = config();
    cfg.drives[2].product_id = 0x0000_1234;
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let e = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .err()
            .expect("identity mismatch");
        assert_eq!(
            e.to_string(),
            "SubDevice at bus position 2 (DELTA-ECAT-DRIVE) is vendor 0x00000de1 product \
             0x00000402; [ethercat].drives[2] expects vendor 0x00000de1 product 0x00001234"
        );
        let mut cfg = config();
        cfg.drives[0].position = 5;
        let e = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .err()
            .expect("no drive at position 5");
        assert_eq!(
            e.to_string(),
            "found 3 SubDevice(s) on the segment; [ethercat].drives[0] expects a drive at bus \
             position 5"
        );
        // The right configuration still comes up on the same MainDevice.
        Engine::start(&md, &config(), PERIOD_S, 0.05, 100.0, status())
            .await
            .expect("bring-up");
    });
}

#[test]
fn a_frozen_maindevice_trips_the_sm_watchdog_and_the_fault_stays_latched_until_a_reset() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = EthercatSection {
        // Longer than this VM's stalls between cycles, short for the test.
        sm_watchdog_ms: 400.0,
        ..config()
    };
    let seg = segment();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .unwrap();
        for i in 0..3 {
            assert_eq!(
                seg.lock().unwrap().esc(i).unwrap().sm_watchdog(),
                Some(Duration::from_millis(400)),
                "drive {i}: written during the bring-up"
            );
        }
        let mut lp = Loop {
            engine: &mut engine,
            segment: Arc::clone(&seg),
            k: 0,
            last: None,
        };
        lp.enable().await;
        // The MainDevice freezes: no frame for a second.
        let frozen_at = Instant::now();
        let q = seg.lock().unwrap().plant().state().q;
        std::thread::sleep(Duration::from_millis(1000));
        {
            let s = seg.lock().unwrap();
            for i in 0..3 {
                let esc = s.esc(i).unwrap();
                assert_eq!(esc.al_state(), 4, "drive {i} dropped to SAFE-OP");
                assert_eq!(esc.al_status_code(), 0x001B, "sync-manager watchdog");
                let expiries = esc.watchdog_expiries();
                assert_eq!(expiries.len(), 1, "drive {i}");
                assert!(
                    expiries[0] <= frozen_at + Duration::from_millis(400),
                    "drive {i} stopped within sm_watchdog_ms of the last outputs"
                );
                // 0x6007 = 1 as shipped: the lost connection is a fault the drive latches.
                assert_eq!(esc.app.state(), State::Fault, "drive {i} latched a fault");
                assert_eq!(esc.app.error_code(), ERROR_WATCHDOG, "drive {i}");
            }
            assert!(s.plant().brakes_engaged());
            assert_eq!(s.plant().state().q, q, "the arms held");
        }
        // The MainDevice resumes: the drives are out of OP, a bus error is latched.
        assert_eq!(lp.step(false).await, Measured::Nothing);
        assert_eq!(lp.engine.fault().fault_code(), Some(FaultCode::BusError));
        assert!(
            matches!(lp.engine.last_error(), Some(CycleError::NotOp { .. })),
            "{:?}",
            lp.engine.last_error()
        );
        let deadline = Instant::now() + Duration::from_secs(30);
        while lp.engine.is_lost() || lp.engine.counters.reinits == 0 {
            assert!(Instant::now() < deadline, "not re-initialised");
            lp.step(false).await;
            std::thread::sleep(Duration::from_millis(5));
        }
        // Back in OP, still latched: out of operation until a reset.
        for _ in 0..10 {
            if let Measured::State(fb) = lp.step(false).await {
                assert_eq!(fb.enabled, 0);
            }
        }
        assert_eq!(lp.engine.fault().fault_code(), Some(FaultCode::BusError));
        assert!(seg.lock().unwrap().plant().brakes_engaged());
        lp.step(true).await;
        assert!(!lp.engine.fault().is_fault(), "reset cleared the latch");
        lp.enable().await;
        assert!(!seg.lock().unwrap().plant().brakes_engaged());
    });
}
