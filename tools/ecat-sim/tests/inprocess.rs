//! Unmodified ethercrab against three emulated drives in the same process (no sockets, no
//! privileges): bring-up to OP with the PDO mapping of each drive's profile (two drives of the
//! flexible profile, mapped by SDO; one of the fixed profile, only read back), CiA 402 enable,
//! and a torque command that moves the emulated plant exactly as the plant model stepped directly
//! predicts, through either profile's layout and units.

use delta_config::ethercat_profile::{BELT_ENCODER, FIXED};
use delta_config::{CellConfig, ConveyorSection};
use delta_config::{DriveDirection, EthercatSection, SyncMode};
use delta_conveyor::{BeltMotion, EncoderCount};
use delta_ecat_sim::Segment;
use delta_ecat_sim::inprocess::InProcess;
use delta_ethercat_io::bus::{self, Drives, Storage};
use delta_ethercat_io::cia402::{Goal, State};
use delta_robot::plant::{Plant, PlantKnobs, PlantState};
use delta_robot::{DeltaKinematics, Geometry, MassParams, Vector3};
use ethercrab::MainDevice;
use futures_lite::future::block_on;
use std::sync::{Arc, Mutex};

const PERIOD_S: f64 = 0.0005;

/// Drives with different directions and offsets, so the conversion is exercised.
fn config() -> EthercatSection {
    let mut cfg = EthercatSection::shipped();
    // Longer than this VM's stalls between the test's cycles.
    cfg.sm_watchdog_ms = 3000.0;
    // Cycles as fast as the test runs them, on no clock (distributed clocks: tests/dc.rs).
    cfg.sync = SyncMode::FreeRun;
    cfg.drives[1].direction = DriveDirection::Negative;
    cfg.drives[1].zero_offset_counts = 123_456_789;
    cfg.drives[2].zero_offset_counts = -4_321;
    // A drive with a fixed mapping of another layout, without the mode in its process data and
    // with its velocity in 0.1 rpm.
    cfg.drives[1].profile = FIXED.into();
    cfg
}

fn knobs() -> PlantKnobs {
    // No time-dependent disturbance: the emulated plant's clock started before the reference's.
    PlantKnobs {
        disturbance_gain: 0.0,
        ..PlantKnobs::PAPER
    }
}

fn plant(initial: PlantState) -> Plant {
    Plant::new(
        Geometry::RL5,
        &MassParams::RL5,
        knobs(),
        100.0,
        PERIOD_S,
        initial,
    )
    .unwrap()
}

fn home() -> PlantState {
    let q = DeltaKinematics::new(Geometry::RL5)
        .ik(&Vector3::new(0.02, -0.01, -0.9))
        .unwrap();
    PlantState {
        q,
        qdot: Vector3::zeros(),
    }
}

#[test]
fn three_drives_to_op_enabled_and_torque_moves_the_plant_as_the_model_predicts() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let segment = Arc::new(Mutex::new(
        Segment::new(&cfg.drives, &cfg.profiles, plant(home()), PERIOD_S).unwrap(),
    ));
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&segment));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));

    block_on(async {
        let mut drives = Drives::bring_up(&md, &cfg, PERIOD_S)
            .await
            .expect("bring-up to OP");
        assert_eq!(
            drives.expected_working_counter(),
            9,
            "3 drives × (1 in + 2 out)"
        );
        {
            let seg = segment.lock().unwrap();
            for i in 0..3 {
                assert_eq!(seg.esc(i).unwrap().al_state(), 8, "drive {i} in OP");
                assert_eq!(seg.esc(i).unwrap().app.mode_display(), 10, "CST");
            }
            // The flexible drives took the profile's mapping; the fixed one kept its own.
            let app = |i: usize| &seg.esc(i).unwrap().app;
            // Drive 0 reads the shipped belt's encoder: 0x60E4:01 after the profile's six.
            assert_eq!(app(0).sdo_read(0x1A00, 0), Ok((7, 1)));
            assert_eq!(app(0).sdo_read(0x1A00, 7), Ok((BELT_ENCODER.raw(), 4)));
            assert_eq!(app(2).sdo_read(0x1A00, 0), Ok((6, 1)));
            assert_eq!(app(1).sdo_read(0x1A00, 0), Ok((4, 1)));
            assert_eq!((app(1).output_len(), app(1).input_len()), (4, 12));
        }
        // Walk the drives up through CiA 402; the brakes hold the arms meanwhile.
        let mut fb = drives.cycle(None, Goal::Enable).await.unwrap();
        let mut cycles = 0;
        while !fb.all_enabled() {
            fb = drives.cycle(None, Goal::Enable).await.unwrap();
            cycles += 1;
            assert!(cycles < 20, "drives not enabled: {:?}", fb.states);
        }
        assert_eq!(fb.states, [Some(State::OperationEnabled); 3]);

        // From the exact emulated state on, the reference plant is stepped with the same torque.
        let start = *segment.lock().unwrap().plant().state();
        let mut reference = plant(start);
        let hold = reference
            .model()
            .terms(&start.q, &Vector3::zeros())
            .unwrap()
            .gravity;
        let tau = [hold[0] + 3.0, hold[1] - 2.0, hold[2] + 1.0];
        // The drives take torque in per mille: the reference gets the quantised torque.
        let quantised = Vector3::from_fn(|j, _| {
            let s = drives.scaling(j);
            s.torque_nm(s.torque_permille(tau[j]).unwrap())
        });
        let rad_per_count = drives.scaling(0).rad_per_count();
        for k in 0..400 {
            let fb = drives.cycle(Some(&tau), Goal::Enable).await.unwrap();
            assert!(fb.all_enabled(), "cycle {k}: {:?}", fb.states);
            // The reply of cycle k carries the state before its torque: the reference after k
            // steps, measured in counts.
            for j in 0..3 {
                let err = (fb.q[j] - reference.state().q[j]).abs();
                assert!(
                    err <= rad_per_count,
                    "cycle {k} joint {j}: bus {} vs model {} ({err} rad)",
                    fb.q[j],
                    reference.state().q[j]
                );
            }
            for j in 0..3 {
                // The velocity within half the profile's unit (0.1 rpm for the fixed drive).
                let err = (fb.qdot[j] - reference.state().qdot[j]).abs();
                let quantum = drives.scaling(j).radps_per_velocity_unit();
                assert!(
                    err <= quantum / 2.0 + 1e-12,
                    "cycle {k} joint {j}: velocity {} vs model {} (unit {quantum} rad/s)",
                    fb.qdot[j],
                    reference.state().qdot[j]
                );
            }
            if k > 0 {
                for j in 0..3 {
                    assert!((fb.tau[j] - quantised[j]).abs() < 1e-9, "torque actual");
                }
            }
            reference.step(&quantised).unwrap();
            // Same torque, same model, same state: the emulated plant is the reference, exactly.
            let emulated = *segment.lock().unwrap().plant().state();
            assert_eq!(emulated, *reference.state(), "cycle {k}");
        }
        let moved = (reference.state().q - start.q).amax();
        assert!(moved > 1e-3, "the torque moved the robot ({moved} rad)");

        // A quick stop takes the drives out of operation and the brakes hold the arms.
        for _ in 0..3 {
            fb = drives.cycle(Some(&tau), Goal::QuickStop).await.unwrap();
        }
        assert_eq!(fb.enabled, 0);
        let held = *segment.lock().unwrap().plant().state();
        for _ in 0..10 {
            drives.cycle(Some(&tau), Goal::QuickStop).await.unwrap();
        }
        assert_eq!(segment.lock().unwrap().plant().state().q, held.q);
    });
}

#[test]
fn a_fourth_subdevice_on_the_segment_counts_in_the_working_counter() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    // Bus order: the three joint drives, then a free rotor the cell does not use (left with its
    // default mapping).
    let mut drives = cfg.drives.clone();
    let mut extra = drives[0].clone();
    extra.joint = 3;
    extra.position = 3;
    drives.push(extra);
    let segment = Arc::new(Mutex::new(
        Segment::new(&drives, &[], plant(home()), PERIOD_S).unwrap(),
    ));
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&segment));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let mut drives = Drives::bring_up(&md, &cfg, PERIOD_S)
            .await
            .expect("bring-up to OP");
        assert_eq!(drives.expected_working_counter(), 12);
        let mut fb = drives.cycle(None, Goal::Enable).await.unwrap();
        for _ in 0..10 {
            fb = drives.cycle(None, Goal::Enable).await.unwrap();
        }
        assert!(fb.all_enabled());
        let s = segment.lock().unwrap();
        assert_eq!(s.esc(3).unwrap().al_state(), 8);
        assert_eq!(s.esc(3).unwrap().app.input_len(), 6, "default mapping kept");
    });
}

#[test]
fn the_belt_count_comes_with_the_joints_from_the_drive_that_reads_it_across_the_wrap() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    assert_eq!(cfg.drives[0].belt_encoder.as_deref(), Some("infeed"));
    let segment = Arc::new(Mutex::new(
        Segment::new(&cfg.drives, &cfg.profiles, plant(home()), PERIOD_S).unwrap(),
    ));
    // The shipped belt, its encoder a little short of the 32-bit wrap.
    let conveyor = ConveyorSection::shipped();
    let start = EncoderCount(u32::MAX - 20_000);
    let profile = conveyor.sim_profile();
    let belt = BeltMotion::new(profile, conveyor.counts_per_m, PERIOD_S, 1, start);
    segment.lock().unwrap().set_belt(0, belt).unwrap();
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&segment));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    let route = delta_ethercat_io::drives::BeltRoute::new(&cfg, &CellConfig::spec().conveyors);
    block_on(async {
        let mut drives = Drives::bring_up(&md, &cfg, PERIOD_S)
            .await
            .expect("bring-up to OP");
        let mut first = None;
        let mut last: Option<u32> = None;
        let mut advanced = 0u64;
        for k in 0..3000 {
            let before = segment.lock().unwrap().belt(0).unwrap().count();
            let fb = drives.cycle(None, Goal::Ready).await.unwrap();
            // The count the drive latched at t_k, with the joints of t_k; the belt has since
            // run one cycle on.
            assert_eq!(fb.belt_counts, [Some(before.0), None, None], "cycle {k}");
            let (counts, belts) = route.counts(&fb);
            assert_eq!((counts[0], belts), (before.0, 1));
            if let Some(last) = last {
                let step = before.0.wrapping_sub(last);
                // Whole counts of one cycle at up to 0.525 m/s: 0 to 27.
                assert!(step <= 27, "cycle {k}: the count moved {step}");
                advanced += u64::from(step);
            }
            first.get_or_insert(before.0);
            last = Some(before.0);
        }
        // Through the wrap: the count started below u32::MAX and is past 0 again; the travel
        // summed cycle by cycle is the counters' wrapping difference.
        let (first, now) = (first.unwrap(), last.unwrap());
        assert!(first > u32::MAX - 20_001, "{first}");
        assert!(now < 1_000_000, "wrapped to {now}");
        assert_eq!(advanced, u64::from(now.wrapping_sub(first)));
        assert!(advanced > 40_000, "the belt ran: {advanced} counts");
    });
}
