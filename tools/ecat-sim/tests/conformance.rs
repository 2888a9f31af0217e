//! What a MainDevice sees of the emulated drives' CoE, through unmodified ethercrab code paths
//! in-process: SDO aborts arrive as aborts with their CiA 301 codes, the standard objects of a
//! CST drive are there, the SDO information service lists the dictionary, the statusword is
//! "switch on disabled" before any cycle, and the inputs are valid in the first SAFE-OP frame.
//! And the MainDevice's side: an SDO abort, a missing optional object, a refused AL transition
//! and a PDO mapping that is not the drive's profile's each stop the bring-up with one error
//! naming the drive, the object or state and what the code means (or both values), with the
//! drives out of operation.

use delta_config::ethercat_profile::{FIXED, FLEXIBLE};
use delta_config::{EthercatSection, PdoProfile, SyncMode};
use delta_ecat_sim::inprocess::InProcess;
use delta_ecat_sim::od::{self, DICTIONARY};
use delta_ethercat_io::bus::{self, BringUpError, MAX_PDI, MAX_SUBDEVICES, Storage};
use delta_ethercat_io::engine::Engine;
use delta_ethercat_io::units::Scaling;
use ethercrab::error::{Error, MailboxError};
use ethercrab::{MainDevice, ObjectDescriptionListQuery};
use futures_lite::future::block_on;
use std::sync::Arc;

mod common;

use common::{PERIOD_S, status};

fn config() -> EthercatSection {
    EthercatSection {
        pdu_timeout_s: 0.2,
        pdu_retries: 2,
        sync: SyncMode::FreeRun,
        ..EthercatSection::shipped()
    }
}

/// The abort code, index and sub-index of an SDO that must have been aborted.
fn aborted<T: std::fmt::Debug>(r: Result<T, Error>) -> (u32, u16, u8) {
    match r {
        Err(Error::Mailbox(MailboxError::Aborted {
            code,
            address,
            sub_index,
        })) => (u32::from(code), address, sub_index),
        other => panic!("not an SDO abort: {other:?}"),
    }
}

#[test]
fn aborts_standard_objects_sdo_information_and_valid_inputs_from_the_first_safe_op_frame() {
    static STORAGE: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let cfg = config();
    let seg = common::segment(&cfg);
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(async {
        let group = md
            .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
            .await
            .expect("PRE-OP");
        let sd = group.subdevice(&md, 0).expect("drive 0");
        // The cases, each an abort with its code, naming the object.
        assert_eq!(
            aborted(sd.sdo_write(0x6041, 0, 0x000Fu16).await),
            (od::abort::READ_ONLY, 0x6041, 0)
        );
        for (index, sub, code) in [
            (0x2FFF, 0, od::abort::NO_OBJECT),
            (0x1018, 9, od::abort::NO_SUB_INDEX),
        ] {
            assert_eq!(
                aborted(sd.sdo_read::<u32>(index, sub).await),
                (code, index, sub)
            );
        }
        assert_eq!(
            aborted(sd.sdo_write(0x6060, 0, 10u16).await),
            (od::abort::LENGTH_TOO_HIGH, 0x6060, 0),
            "a 2-byte download to the 8-bit mode"
        );
        assert_eq!(
            aborted(sd.sdo_write(0x6060, 0, 7i8).await),
            (od::abort::VALUE_RANGE, 0x6060, 0),
            "a mode 0x6502 does not list"
        );
        // Before any cycle the drive is in "switch on disabled".
        assert_eq!(sd.sdo_read::<u16>(0x6041, 0).await.unwrap(), 0x0240);
        // The standard objects of a CST servo drive.
        let name: [u8; od::DEVICE_NAME.len()] = sd.sdo_read(0x1008, 0).await.unwrap();
        assert_eq!(&name, od::DEVICE_NAME.as_bytes());
        assert_eq!(sd.name(), od::DEVICE_NAME, "SII string and 0x1008 agree");
        assert_eq!(sd.sdo_read::<u32>(0x6502, 0).await.unwrap(), 1 << 9, "CST");
        assert_eq!(sd.sdo_read::<u16>(0x6072, 0).await.unwrap(), 3000);
        assert_eq!(sd.sdo_read::<i16>(0x605A, 0).await.unwrap(), 6);
        assert_eq!(sd.sdo_read::<i16>(0x6007, 0).await.unwrap(), 1);
        assert_eq!(sd.sdo_read::<u8>(0x1001, 0).await.unwrap(), 0);
        assert_eq!(sd.sdo_read::<u16>(0x1C32, 4).await.unwrap(), 0x0005);
        assert_eq!(sd.sdo_read::<u16>(0x1C33, 1).await.unwrap(), 0, "free run");
        assert_eq!(sd.sdo_read::<u16>(0x10F1, 2).await.unwrap(), 4);
        // The SDO information service lists the dictionary the drive serves.
        let all = sd
            .sdo_info_object_description_list(ObjectDescriptionListQuery::All)
            .await
            .unwrap()
            .expect("a CoE drive");
        let want: Vec<u16> = DICTIONARY.iter().map(|o| o.index).collect();
        assert_eq!(all.as_slice(), want.as_slice());
        let tx = sd
            .sdo_info_object_description_list(ObjectDescriptionListQuery::TxPdoMappable)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(
            tx.as_slice(),
            &[0x603F, 0x6041, 0x6061, 0x6064, 0x606C, 0x6077, 0x60E4]
        );
        let counts = sd.sdo_info_object_quantities().await.unwrap().unwrap();
        assert_eq!(usize::from(counts.all), DICTIONARY.len());
        assert_eq!(counts.rx_pdo_mappable, 3);

        // SAFE-OP with the drive's default mapping: statusword and position.
        let group = group.into_safe_op(&md).await.expect("SAFE-OP");
        let sd = group.subdevice(&md, 0).unwrap();
        assert_eq!(
            aborted(sd.sdo_write(0x1C12, 0, 0u8).await),
            (od::abort::WRONG_STATE, 0x1C12, 0),
            "the PDO assignment outside PRE-OP"
        );
        group.tx_rx(&md).await.expect("the first SAFE-OP frame");
        let inputs = group.subdevice(&md, 0).unwrap().io_raw().inputs().to_vec();
        assert_eq!(u16::from_le_bytes([inputs[0], inputs[1]]), 0x0240);
        let q = seg.lock().unwrap().plant().state().q[0];
        let counts = Scaling::new(
            &cfg.drives[0],
            &cfg.profile(&cfg.drives[0].profile).unwrap(),
        )
        .position_counts(q)
        .unwrap();
        assert_ne!(counts, 0, "the arm is not at the encoder's zero");
        assert_eq!(
            i32::from_le_bytes(inputs[2..6].try_into().unwrap()),
            counts,
            "the position in the first frame"
        );
    });
}

/// Starts `delta-ethercat-io`'s engine against a segment `prepare` set up; the error it fails
/// with, after checking that no drive was left in operation and the brakes hold.
fn start_fails(
    storage: &'static Storage,
    prepare: impl Fn(&mut delta_ecat_sim::Segment),
) -> BringUpError {
    start_fails_with(storage, config(), prepare)
}

/// [`start_fails`] with the MainDevice's configuration `cfg` (the emulator's drives are those
/// of `cfg` before `prepare`).
fn start_fails_with(
    storage: &'static Storage,
    cfg: EthercatSection,
    prepare: impl Fn(&mut delta_ecat_sim::Segment),
) -> BringUpError {
    let (tx, rx, pdu_loop) = storage.try_split().expect("split once");
    let seg = common::segment(&cfg);
    prepare(&mut seg.lock().unwrap());
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    let e = block_on(Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status()))
        .err()
        .expect("the bring-up fails");
    let s = seg.lock().unwrap();
    for i in 0..s.drives() {
        assert!(
            !s.esc(i).unwrap().app.state().is_enabled(),
            "drive {i} not in operation"
        );
    }
    assert!(s.plant().brakes_engaged());
    e
}

#[test]
fn a_missing_optional_object_is_an_error_naming_drive_object_and_code() {
    static STORAGE: Storage = Storage::new();
    let e = start_fails(&STORAGE, |s| s.remove_object(1, 0x10F1).unwrap());
    assert!(
        matches!(
            e,
            BringUpError::SdoAbort { position: 1, joint: 1, index: 0x10F1, sub: 2, code, .. }
                if code == od::abort::NO_OBJECT
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "drive at bus position 1 (joint 1) aborted the SDO download of 0x10f1:02 in the sync \
         error counter limit 0x10F1:02 by SDO (PRE-OP): abort code 0x06020000, the object does \
         not exist in the drive's object dictionary"
    );
}

#[test]
fn an_sdo_abort_of_the_mapping_is_an_error_naming_drive_object_and_code() {
    static STORAGE: Storage = Storage::new();
    // A drive without torque actual value cannot map the TxPDO's fifth entry.
    let e = start_fails(&STORAGE, |s| s.remove_object(2, 0x6077).unwrap());
    assert_eq!(
        e.to_string(),
        "drive at bus position 2 (joint 2) aborted the SDO download of 0x1a00:05 in the PDO \
         mapping by SDO (PRE-OP): abort code 0x06040041, the object cannot be mapped into the PDO"
    );
}

#[test]
fn a_refused_al_transition_is_an_error_naming_drive_state_and_al_status_code() {
    static STORAGE: Storage = Storage::new();
    let e = start_fails(&STORAGE, |s| s.refuse_state(2, 8, 0x001D).unwrap());
    assert!(
        matches!(
            e,
            BringUpError::Refused {
                position: 2,
                joint: 2,
                state: 4,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "drive at bus position 2 (joint 2) refused SAFE-OP -> OP: it stays in SAFE-OP with AL \
         status code 0x001d: Invalid Output Configuration"
    );
}

#[test]
fn a_drive_whose_max_torque_is_below_the_torque_limit_is_an_error_naming_it() {
    static STORAGE: Storage = Storage::new();
    // 2000 ‰ of 2 N·m through gear 20: 80 N·m at the joint, the cell's limit is 100.
    let e = start_fails(&STORAGE, |s| s.set_max_torque(1, 2000).unwrap());
    assert_eq!(
        e.to_string(),
        "drive at bus position 1 (joint 1) limits its torque to 2000 ‰ of its rated torque \
         (0x6072), 80.0 N·m at the joint, below [cell].torque_limit_nm = 100: raise the drive's \
         0x6072 to at least 2500 ‰, or lower the torque limit"
    );
    // A drive whose profile lists 0x6072 but that lacks it: the error names the object.
    static STORAGE_2: Storage = Storage::new();
    let e = start_fails(&STORAGE_2, |s| s.remove_object(1, 0x6072).unwrap());
    assert_eq!(
        e.to_string(),
        "drive at bus position 1 (joint 1) aborted the SDO upload of 0x6072:00 in the max torque \
         0x6072 by SDO (PRE-OP): abort code 0x06020000, the object does not exist in the drive's \
         object dictionary"
    );
    // A drive whose profile has no 0x6072 (the fixed one): nothing to check against.
    static STORAGE_3: Storage = Storage::new();
    let (tx, rx, pdu_loop) = STORAGE_3.try_split().expect("split once");
    let mut cfg = config();
    cfg.drives[1].profile = FIXED.into();
    let seg = common::segment(&cfg);
    assert_eq!(
        seg.lock().unwrap().esc(1).unwrap().app.sdo_read(0x6072, 0),
        Err(od::abort::NO_OBJECT)
    );
    let _sim = InProcess::spawn(tx, rx, Arc::clone(&seg));
    let md = MainDevice::new(pdu_loop, bus::timeouts(&cfg), bus::maindevice_config(&cfg));
    block_on(Engine::start(&md, &cfg, PERIOD_S, 0.05, 100.0, status()))
        .expect("a drive of a profile without 0x6072 starts");
}

#[test]
fn a_fixed_drive_whose_mapping_is_not_its_profiles_is_an_error_naming_drive_object_and_both_values()
{
    static STORAGE: Storage = Storage::new();
    // [ethercat] says drive 2 has the fixed profile; the drive on the bus is a flexible one
    // with its power-on mapping (controlword only). Nothing is written to it, the read-back
    // finds the difference.
    let mut cfg = config();
    cfg.drives[2].profile = FIXED.into();
    let e = start_fails_with(&STORAGE, cfg, |s| {
        s.serve_profile(2, PdoProfile::builtin(FLEXIBLE).unwrap())
            .unwrap()
    });
    assert!(
        matches!(
            &e,
            BringUpError::Mapping {
                position: 2,
                joint: 2,
                index: 0x1600,
                sub: 0,
                want: 2,
                got: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "drive at bus position 2 (joint 2) holds 0x1600:00 = 0x1 where its fixed PDO profile \
         \"delta-fixed\" needs 0x2: the drive's fixed mapping is not the profile's; name the \
         profile of this drive model in [[ethercat.drives]].profile (docs/ETHERCAT.md, PDO \
         profiles)"
    );

    // The same profile on the drive but another entry in it: the entry is named.
    static STORAGE_2: Storage = Storage::new();
    let mut cfg = config();
    cfg.drives[2].profile = FIXED.into();
    let e = start_fails_with(&STORAGE_2, cfg, |s| {
        let mut other = PdoProfile::builtin(FIXED).unwrap();
        other.inputs.swap(2, 3);
        s.serve_profile(2, other).unwrap()
    });
    assert_eq!(
        e.to_string(),
        "drive at bus position 2 (joint 2) holds 0x1a00:03 = 0x606c0020 where its fixed PDO \
         profile \"delta-fixed\" needs 0x60770010: the drive's fixed mapping is not the \
         profile's; name the profile of this drive model in [[ethercat.drives]].profile \
         (docs/ETHERCAT.md, PDO profiles)"
    );
}

#[test]
fn a_flexible_drive_that_does_not_keep_the_mapping_written_is_an_error_naming_object_and_values() {
    static STORAGE: Storage = Storage::new();
    // Drive 0 takes every write but keeps 4 entries of a PDO: only the read-back shows it (it
    // needs 7 in its TxPDO: the profile's six and the belt encoder it reads).
    let e = start_fails(&STORAGE, |s| s.cap_mapping(0, 4).unwrap());
    assert_eq!(
        e.to_string(),
        "drive at bus position 0 (joint 0) holds 0x1a00:00 = 0x4 where its flexible PDO profile \
         \"delta-flexible\" needs 0x7: the drive did not take the mapping written to it; it may \
         have a fixed mapping (then give it a fixed profile) or limits of its own (see its \
         manual)"
    );
}

#[test]
fn a_flexible_profile_on_a_drive_with_a_fixed_mapping_is_the_drives_abort_naming_the_object() {
    static STORAGE: Storage = Storage::new();
    let e = start_fails(&STORAGE, |s| {
        s.serve_profile(1, PdoProfile::builtin(FIXED).unwrap())
            .unwrap()
    });
    assert_eq!(
        e.to_string(),
        "drive at bus position 1 (joint 1) aborted the SDO download of 0x1c12:00 in the PDO \
         mapping by SDO (PRE-OP): abort code 0x06010002, the object is read-only: it cannot be \
         written"
    );
}
