//! Distributed clocks in the same process, on the lockstep clock: the segment's time is moved to
//! each of the I/O cycle's deadlines, and the deadlines follow the engine's phase corrections, as
//! the I/O process's timer does. Every DC time is then deterministic: the phase error, the
//! drives' check of the process data against SYNC0 and the sync error are asserted exactly, with
//! no wall-time race.

mod common;

use common::{PERIOD_S, status};
use delta_config::{EthercatSection, SyncMode};
use delta_ecat_sim::dc::{ERROR_SYNC, HOP_NS};
use delta_ecat_sim::inprocess::InProcess;
use delta_ecat_sim::{LockstepClock, Segment};
use delta_ethercat_io::bus::{self, BringUpError, Drives, Storage};
use delta_ethercat_io::cia402::State;
use delta_ethercat_io::engine::{Engine, Measured, TorqueIn};
use delta_protocol::FaultCode;
use delta_robot::Vector3;
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use std::sync::{Arc, Mutex};

const PERIOD_NS: u64 = 500_000;
/// Segment time when the MainDevice starts [ns].
const START_NS: u64 = 3_000_000_000;

fn config() -> EthercatSection {
    EthercatSection {
        pdu_timeout_s: 0.2,
        pdu_retries: 1,
        // The watchdog counts wall time; the lockstep cycles take their own.
        sm_watchdog_ms: 3000.0,
        dc_static_sync_iterations: 300,
        ..EthercatSection::shipped()
    }
}

/// The I/O cycle on the lockstep clock, with gravity compensation from the emulated plant's
/// model as the controller (fresh torque every cycle).
struct Lockstep<'e, 'md> {
    engine: &'e mut Engine<'md>,
    segment: Arc<Mutex<Segment>>,
    clock: LockstepClock,
    deadline_ns: u64,
    k: u64,
    last: Option<[f64; 3]>,
}

impl<'e, 'md> Lockstep<'e, 'md> {
    /// The cycle from the MainDevice's start (segment time [`START_NS`]), cycle 0.
    fn new(
        engine: &'e mut Engine<'md>,
        segment: Arc<Mutex<Segment>>,
        clock: LockstepClock,
    ) -> Self {
        Self {
            engine,
            segment,
            clock,
            deadline_ns: START_NS,
            k: 0,
            last: None,
        }
    }

    async fn step(&mut self) -> Measured {
        self.clock.set_ns(self.deadline_ns);
        let newest = self.last.map(|tau| TorqueIn {
            cycle: self.k - 1,
            tau,
        });
        let m = self.engine.cycle(self.k, newest, false).await;
        let correction = self.engine.take_clock_correction_ns();
        self.deadline_ns = (self.deadline_ns + PERIOD_NS).saturating_add_signed(correction);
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
}

fn lockstep_segment(cfg: &EthercatSection) -> (Arc<Mutex<Segment>>, LockstepClock) {
    let seg = common::segment(cfg);
    let clock = LockstepClock::new();
    clock.set_ns(START_NS);
    seg.lock().unwrap().set_lockstep_clock(clock.clone());
    (seg, clock)
}

#[test]
fn dc_bring_up_reaches_op_with_sync0_on_the_cycle_and_the_phase_error_bounded() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let (seg, clock) = lockstep_segment(&cfg);
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .expect("DC bring-up to OP");
        let sync0 = {
            let s = seg.lock().unwrap();
            let first = s.esc(0).unwrap().sync0().expect("SYNC0 programmed");
            for i in 0..3 {
                let esc = s.esc(i).unwrap();
                assert_eq!(esc.al_state(), 8, "drive {i} in OP");
                assert_eq!(esc.sync0(), Some(first), "drive {i}: the same SYNC0");
            }
            assert_eq!(first.cycle, PERIOD_NS, "SYNC0 at the bus cycle");
            assert_eq!(first.start % PERIOD_NS, 0, "on the cycle grid");
            first
        };
        let mut lp = Lockstep::new(&mut engine, Arc::clone(&seg), clock);
        // 1.5 s: SYNC0 starts 0.1 s in, the drives enable, the controller holds the arms.
        let mut enabled = false;
        for _ in 0..3000 {
            if let Measured::State(fb) = lp.step().await {
                enabled |= fb.all_enabled();
            }
        }
        assert!(enabled, "drives enabled");
        assert!(
            !lp.engine.fault().is_fault(),
            "no fault: {:?}",
            lp.engine.fault()
        );
        let t = lp.deadline_ns;
        drop(lp);

        // The I/O side: acquired once, then within a microsecond of SYNC0 + shift.
        let lock = engine.phase_lock().expect("DC");
        assert_eq!(lock.acquisitions(), 1);
        assert_eq!(lock.errors().count(), 2999);
        let worst = lock.errors().max().unwrap();
        assert!(worst <= 1_000, "phase error up to {worst} ns");
        let last = lock.last_error_ns().unwrap();
        println!("phase error after acquisition: max {worst} ns, last {last} ns");
        assert!(last.abs() <= 10, "settled phase error {last} ns");

        // The drives' side: their clocks agree (the delay measurement and the cyclic FRMW), and
        // every frame since SYNC0 started came in its window, at the shift after SYNC0.
        let s = seg.lock().unwrap();
        let reference = s.esc(0).unwrap().system_time_at(t).unwrap();
        for i in 0..3 {
            let esc = s.esc(i).unwrap();
            let own = esc.system_time_at(t).unwrap();
            let off = own as i64 - reference as i64;
            // One cycle of their rate difference since the last FRMW (74 ppm at most: 37 ns).
            assert!(
                off.abs() <= 100,
                "drive {i}: {off} ns off the reference clock"
            );
            let sup = esc.dc().unwrap().supervisor;
            assert_eq!((sup.late, sup.missed), (0, 0), "drive {i}");
            let expected = (own - sync0.start) / PERIOD_NS;
            assert!(
                sup.in_window + 2 >= expected,
                "drive {i}: {} frames in the window of {expected} SYNC0 cycles",
                sup.in_window
            );
            let phase = sup.last_phase_ns.unwrap() as i64;
            let want = (cfg.sync0_shift_us * 1e3) as i64 + i as i64 * HOP_NS as i64;
            assert!(
                (phase - want).abs() <= 100,
                "drive {i}: frame {phase} ns after SYNC0, wanted {want}"
            );
            assert_eq!(esc.app.error_code(), 0);
        }
    });
}

#[test]
fn process_data_outside_the_sync0_window_latches_a_sync_error_as_a_drive_fault() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let (seg, clock) = lockstep_segment(&cfg);
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .unwrap();
        let mut lp = Lockstep::new(&mut engine, Arc::clone(&seg), clock);
        // Past SYNC0's start, enabled, in sync.
        for _ in 0..400 {
            lp.step().await;
        }
        assert!(!lp.engine.fault().is_fault());
        let in_window = seg.lock().unwrap().esc(1).unwrap().dc().unwrap().supervisor;
        assert!(in_window.in_window > 100 && in_window.late == 0);

        // Drive 1's SYNC0 comes 80 µs after the grid: the frames, 50 µs after it, reach the
        // drive 30 µs before its SYNC0, inside the 50 µs guard.
        seg.lock().unwrap().shift_sync0(1, 80_000).unwrap();
        let mut fb = None;
        for _ in 0..5 {
            if let Measured::State(f) = lp.step().await {
                fb = Some(f);
            }
        }
        let fault = lp.engine.fault();
        assert_eq!(fault.fault_code(), Some(FaultCode::DriveFault));
        assert_eq!(fault.joint, 1);
        assert_eq!(fault.value, f64::from(ERROR_SYNC), "the sync error's code");
        let fb = fb.unwrap();
        assert_eq!(fb.states[1], Some(State::Fault));
        assert_eq!(fb.error_codes[1], ERROR_SYNC, "0x603F");
        let s = seg.lock().unwrap();
        let sup = s.esc(1).unwrap().dc().unwrap().supervisor;
        assert!(sup.late >= 2, "{sup:?}");
        for i in [0, 2] {
            let other = s.esc(i).unwrap().dc().unwrap().supervisor;
            assert_eq!(other.late, 0, "drive {i} stays in sync");
        }
    });
}

/// An SDO upload of `index:sub` through drive `position`'s mailbox by register access, as any
/// MainDevice does it: the request written into sync manager 0, the response read out of sync
/// manager 1 (an emergency queued before it is read and passed over). The engine holds the
/// group, so ethercrab's own SDO API is out of reach here; the wire is the same.
async fn sdo_upload(md: &MainDevice<'_>, position: u16, index: u16, sub: u8) -> Vec<u8> {
    use ethercrab::Command;
    // ethercrab's station addresses: 0x1000 + bus position.
    let station = 0x1000 + position;
    let sm = |n: u16| 0x0800 + 8 * n;
    let area = |r: [u8; 4]| {
        (
            u16::from_le_bytes([r[0], r[1]]),
            u16::from_le_bytes([r[2], r[3]]),
        )
    };
    let (out_start, out_len) = area(Command::fprd(station, sm(0)).receive(md).await.unwrap());
    let (in_start, in_len) = area(Command::fprd(station, sm(1)).receive(md).await.unwrap());
    // Mailbox header (length, address, channel, type CoE with counter 0: not a repeat), CoE
    // header (service 2: SDO request), SDO upload initiate.
    let mut req = vec![0u8; usize::from(out_len)];
    req[0..2].copy_from_slice(&10u16.to_le_bytes());
    req[5] = 0x03;
    req[6..8].copy_from_slice(&(2u16 << 12).to_le_bytes());
    req[8] = 0x40;
    req[9..11].copy_from_slice(&index.to_le_bytes());
    req[11] = sub;
    Command::fpwr(station, out_start)
        .send(md, &req[..])
        .await
        .unwrap();
    for _ in 0..1000 {
        let status: u8 = Command::fprd(station, sm(1) + 5).receive(md).await.unwrap();
        if status & 0x08 == 0 {
            std::thread::sleep(std::time::Duration::from_millis(1));
            continue;
        }
        let frame = Command::fprd(station, in_start)
            .receive_slice(md, in_len)
            .await
            .unwrap()
            .to_vec();
        let service = frame[7] >> 4;
        if service == 1 {
            continue; // an emergency
        }
        assert_eq!(service, 3, "an SDO response: {frame:02x?}");
        let cmd = frame[8];
        assert_eq!(
            cmd >> 5,
            2,
            "{index:#06x}:{sub:02}: an upload response: {frame:02x?}"
        );
        assert_eq!(cmd & 0x03, 0x03, "expedited, size indicated");
        let len = 4 - usize::from((cmd >> 2) & 0x03);
        return frame[12..12 + len].to_vec();
    }
    panic!("no SDO response from drive {position}");
}

fn le(bytes: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    b[..bytes.len()].copy_from_slice(bytes);
    u32::from_le_bytes(b)
}

#[test]
fn the_sm_parameters_report_dc_mode_cycle_shift_counters_and_the_sync_error_flag_over_the_mailbox()
{
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let (seg, clock) = lockstep_segment(&cfg);
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .unwrap();
        let mut lp = Lockstep::new(&mut engine, Arc::clone(&seg), clock);
        for _ in 0..400 {
            lp.step().await;
        }
        assert!(!lp.engine.fault().is_fault());
        use delta_ecat_sim::od::sm_parameter::*;
        for position in 0..3 {
            for index in [0x1C32, 0x1C33] {
                let read = |sub| sdo_upload(&md, position, index, sub);
                assert_eq!(le(&read(SYNC_MODE).await), 2, "DC SYNC0");
                assert_eq!(
                    le(&read(CYCLE_TIME).await),
                    PERIOD_NS as u32,
                    "the bus cycle"
                );
                assert_eq!(
                    le(&read(SHIFT_TIME).await),
                    0,
                    "outputs act, inputs latch at SYNC0"
                );
                assert_eq!(le(&read(SYNC_MODES_SUPPORTED).await), 0x0005);
                assert_eq!(
                    read(SYNC_ERROR).await,
                    [0],
                    "drive {position}: no sync error"
                );
                assert_eq!(le(&read(CYCLE_TIME_TOO_SMALL).await), 0);
            }
            let limit = sdo_upload(&md, position, 0x10F1, 2).await;
            assert_eq!(le(&limit), cfg.sync_error_limit, "0x10F1:02 as written");
        }

        // Drive 1's SYNC0 moves so that every frame comes inside its guard: too late for it.
        seg.lock().unwrap().shift_sync0(1, 80_000).unwrap();
        for _ in 0..5 {
            lp.step().await;
        }
        assert_eq!(lp.engine.fault().joint, 1, "{:?}", lp.engine.fault());
        let flag = sdo_upload(&md, 1, 0x1C32, SYNC_ERROR).await;
        assert_eq!(flag, [1], "the sync error flag of drive 1");
        let late = le(&sdo_upload(&md, 1, 0x1C32, CYCLE_TIME_TOO_SMALL).await);
        assert!(late >= 2, "frames too late for SYNC0 counted: {late}");
        assert_eq!(sdo_upload(&md, 1, 0x1C33, SYNC_ERROR).await, [1]);
        for position in [0, 2] {
            let flag = sdo_upload(&md, position, 0x1C32, SYNC_ERROR).await;
            assert_eq!(flag, [0], "drive {position} stays in sync");
        }
    });
}

#[test]
fn the_sync_error_limit_is_written_at_bring_up_a_stall_under_it_is_counted_and_a_lost_maindevice_faults_the_drives_at_it()
 {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = EthercatSection {
        sync_error_limit: 30,
        ..config()
    };
    let (seg, clock) = lockstep_segment(&cfg);
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut engine = Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status())
            .await
            .unwrap();
        for i in 0..3 {
            let limit = seg.lock().unwrap().esc(i).unwrap().app.sync_error_limit();
            assert_eq!(limit, 30, "drive {i}: 0x10F1:02 as [ethercat] sets it");
        }
        let mut lp = Lockstep::new(&mut engine, Arc::clone(&seg), clock);
        for _ in 0..400 {
            lp.step().await;
        }
        let supervisors = |seg: &Mutex<Segment>| -> Vec<_> {
            let s = seg.lock().unwrap();
            (0..3)
                .map(|i| s.esc(i).unwrap().dc().unwrap().supervisor)
                .collect()
        };
        for (i, sup) in supervisors(&seg).iter().enumerate() {
            assert_eq!((sup.missed, sup.peak), (0, 0), "drive {i} in sync: {sup:?}");
        }

        // The MainDevice stalls for 9 cycles: 27 on the counter, under 30. Counted, survived,
        // and worked off by the good frames after it.
        lp.deadline_ns += 9 * PERIOD_NS;
        lp.k += 9;
        for _ in 0..100 {
            lp.step().await;
        }
        assert!(!lp.engine.fault().is_fault(), "{:?}", lp.engine.fault());
        for (i, sup) in supervisors(&seg).iter().enumerate() {
            assert_eq!((sup.missed, sup.peak), (9, 27), "drive {i}: {sup:?}");
            assert_eq!(sup.counter(), 0, "drive {i}: worked off");
            assert_eq!(sup.fault_after_events, None, "drive {i}");
        }

        // The MainDevice is gone: 50 cycles later every drive has faulted, at the SYNC0 that
        // took its counter past 30 (the 11th without outputs), however late it was looked at.
        lp.clock.set_ns(lp.deadline_ns + 50 * PERIOD_NS);
        seg.lock()
            .unwrap()
            .check_sync_errors(std::time::Instant::now());
        assert_eq!(cfg.sync_errors_to_fault(), 11);
        {
            let s = seg.lock().unwrap();
            for i in 0..3 {
                let esc = s.esc(i).unwrap();
                assert_eq!(esc.app.error_code(), ERROR_SYNC, "drive {i}");
                assert_eq!(esc.app.state(), State::Fault, "drive {i}");
                let sup = esc.dc().unwrap().supervisor;
                assert_eq!(sup.fault_after_events, Some(11), "drive {i}: {sup:?}");
            }
        }
        // The MainDevice comes back to drives in fault with the sync error's code.
        lp.deadline_ns += 50 * PERIOD_NS;
        lp.k += 50;
        lp.step().await;
        lp.step().await;
        let fault = lp.engine.fault();
        assert_eq!(fault.fault_code(), Some(FaultCode::DriveFault), "{fault:?}");
        assert_eq!(fault.value, f64::from(ERROR_SYNC), "{fault:?}");
    });
}

#[test]
fn dc_without_a_dc_drive_is_a_start_up_error_and_free_run_leaves_sync0_off() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = common::segment(&cfg);
    seg.lock().unwrap().set_distributed_clocks(false);
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let e = Drives::bring_up(&md, &cfg, PERIOD_S)
            .await
            .err()
            .expect("no DC on the segment");
        assert!(matches!(e, BringUpError::NoDcReference), "{e}");
        assert!(e.to_string().contains("sync = \"free-run\""), "{e}");

        // Drives with clocks, free-running: SYNC0 stays off, the frames carry no FRMW.
        seg.lock().unwrap().set_distributed_clocks(true);
        let free = EthercatSection {
            sync: SyncMode::FreeRun,
            ..cfg.clone()
        };
        let mut drives = Drives::bring_up(&md, &free, PERIOD_S).await.unwrap();
        let fb = drives
            .cycle(None, delta_ethercat_io::cia402::Goal::Ready)
            .await
            .unwrap();
        assert_eq!(fb.dc_time_ns, None);
        let s = seg.lock().unwrap();
        for i in 0..3 {
            assert_eq!(s.esc(i).unwrap().sync0(), None, "drive {i}");
        }
    });
}

/// A drive that does not take the configured sync error counter limit stops the bring-up, and
/// the error names it: one that refuses the value (SDO abort), and one that silently holds
/// another (only the read-back shows it).
#[test]
fn a_drive_that_does_not_take_the_sync_error_limit_is_named_at_bring_up() {
    use delta_ecat_sim::drive::OverCeiling;
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = EthercatSection {
        sync_error_limit: 30,
        ..config()
    };
    let (seg, _clock) = lockstep_segment(&cfg);
    let joint = cfg.drives[1].joint;
    seg.lock()
        .unwrap()
        .cap_sync_error_limit(1, 20, OverCeiling::Abort)
        .unwrap();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let e = Drives::bring_up(&md, &cfg, PERIOD_S)
            .await
            .err()
            .expect("drive 1 refuses a limit of 30");
        assert!(
            matches!(
                e,
                BringUpError::SdoAbort {
                    position: 1,
                    step,
                    code: delta_ethercat_io::sdo_abort::VALUE_TOO_HIGH,
                    ..
                } if step.contains("0x10F1:02")
            ),
            "{e}"
        );
        assert!(e.to_string().contains("bus position 1"), "{e}");

        seg.lock()
            .unwrap()
            .cap_sync_error_limit(1, 20, OverCeiling::Clamp)
            .unwrap();
        let e = Drives::bring_up(&md, &cfg, PERIOD_S)
            .await
            .err()
            .expect("drive 1 holds 20, not 30");
        assert!(
            matches!(
                e,
                BringUpError::SyncErrorLimit {
                    position: 1,
                    joint: j,
                    want: 30,
                    got: 20,
                } if j == joint
            ),
            "{e}"
        );
        assert!(e.to_string().contains("bus position 1"), "{e}");
    });
}
