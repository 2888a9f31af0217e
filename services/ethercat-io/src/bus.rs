//! The drives on an ethercrab MainDevice: bring-up (identity check against `[ethercat]`, the
//! PDO mapping of each drive's profile by SDO in PRE-OP (written for a flexible mapping, and
//! read back and compared for both kinds), CST mode, SAFE-OP, OP) and the cycle (outputs packed, one
//! `tx_rx`, working counter and AL states checked, inputs unpacked and converted, the CiA 402
//! sequencer advanced).
//!
//! With `[ethercat] sync = "dc"` the bring-up also configures the distributed clocks: ethercrab
//! measures the propagation delays, writes the offsets and runs the static drift compensation
//! in `init_single_group`; here every drive gets SYNC0 at the bus cycle, and every cycle's frame
//! carries the FRMW that keeps the drives' clocks on the reference clock and tells the I/O
//! process the DC time (see `crate::dc`).
//!
//! The cycle allocates nothing: errors of the cycle are `Copy` values, the process image is the
//! group's own, and the future is polled by a caller's `block_on`.

use crate::cia402::{self, Goal, Sequencer, State};
use crate::emergency::{self, Emergency};
use crate::pdo::{self, Inputs, Layout, Outputs};
use crate::units::{Scaling, UnitError};
use delta_config::{
    ETHERCAT_DRIVES, EthercatSection, MappingKind, OptionalObject, PdoProfile, SyncMode,
};
use ethercrab::subdevice_group::{DcConfiguration, HasDc, HasPdi, Op};
use ethercrab::{
    DcSync, DefaultLock, MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, SubDeviceGroup,
    SubDevicePdi, SubDeviceRef, SubDeviceState, Timeouts,
};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Most SubDevices on the segment.
pub const MAX_SUBDEVICES: usize = 16;
/// Process image bytes of the group.
pub const MAX_PDI: usize = 512;
/// Frames in flight.
pub const MAX_FRAMES: usize = 16;
/// Bytes of one frame's PDU storage.
pub const MAX_PDU_DATA: usize = PduStorage::element_size(1100);

/// The PDU storage a process needs (a `static`, split once).
pub type Storage = PduStorage<MAX_FRAMES, MAX_PDU_DATA>;
/// The drives' group in OP, free-running.
pub type OpGroup = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, DefaultLock, Op>;
/// The drives' group in OP, on distributed clocks.
pub type DcOpGroup = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, DefaultLock, Op, HasDc>;

/// How long after the DC configuration the drives' first SYNC0 comes: time for the MainDevice
/// to reach SAFE-OP and OP first.
pub const SYNC0_START_DELAY: Duration = Duration::from_millis(100);

/// The process data of drive `d` (the PDO profile it names, with the belt encoder entry when it
/// reads a belt), or the error naming the drive and the profiles defined.
fn profile_of(
    cfg: &EthercatSection,
    d: &delta_config::DriveEntry,
) -> Result<PdoProfile, BringUpError> {
    cfg.drive_profile(d)
        .ok_or_else(|| BringUpError::UnknownProfile {
            position: d.position,
            joint: d.joint,
            profile: d.profile.clone(),
            defined: cfg.profile_names(),
        })
}

/// ethercrab's timeouts from `[ethercat]`.
pub fn timeouts(cfg: &EthercatSection) -> Timeouts {
    let pdu = Duration::from_secs_f64(cfg.pdu_timeout_s);
    Timeouts {
        state_transition: Duration::from_secs_f64(cfg.state_transition_timeout_s),
        pdu,
        eeprom: Duration::from_millis(100).max(pdu),
        wait_loop_delay: Duration::from_millis(1),
        mailbox_echo: Duration::from_millis(500).max(pdu),
        mailbox_response: Duration::from_millis(1000).max(pdu * 2),
    }
}

/// ethercrab's MainDevice configuration from `[ethercat]`: the static drift compensation only
/// with `sync = "dc"` (free-running drives do not use their clocks).
pub fn maindevice_config(cfg: &EthercatSection) -> MainDeviceConfig {
    MainDeviceConfig {
        retry_behaviour: if cfg.pdu_retries == 0 {
            RetryBehaviour::None
        } else {
            RetryBehaviour::Count(cfg.pdu_retries as usize)
        },
        dc_static_sync_iterations: match cfg.sync {
            SyncMode::Dc => cfg.dc_static_sync_iterations,
            SyncMode::FreeRun => 0,
        },
    }
}

/// The SYNC0 configuration of `[ethercat]` for a bus cycle of `period_s`.
pub fn dc_configuration(cfg: &EthercatSection, period_s: f64) -> DcConfiguration {
    DcConfiguration {
        start_delay: SYNC0_START_DELAY,
        sync0_period: Duration::from_secs_f64(period_s),
        sync0_shift: Duration::from_secs_f64(cfg.sync0_shift_us * 1e-6),
    }
}

/// Bring-up failed.
#[derive(Debug, Error)]
pub enum BringUpError {
    #[error("EtherCAT {step}: {source}")]
    Bus {
        step: &'static str,
        source: ethercrab::error::Error,
    },
    #[error(
        "found {found} SubDevice(s) on the segment; [ethercat].drives[{entry}] expects a drive at \
         bus position {position}"
    )]
    Missing {
        found: usize,
        entry: usize,
        position: u16,
    },
    #[error(
        "SubDevice at bus position {position} ({name}) is vendor {vendor:#010x} product \
         {product:#010x}; [ethercat].drives[{entry}] expects vendor {want_vendor:#010x} product \
         {want_product:#010x}"
    )]
    Identity {
        position: u16,
        entry: usize,
        name: String,
        vendor: u32,
        product: u32,
        want_vendor: u32,
        want_product: u32,
    },
    #[error("drive at bus position {position}: {source} (the PDO mapping did not take)")]
    Layout {
        position: u16,
        source: pdo::LayoutError,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) answered the {step} with CoE emergency \
         {code:#06x} (error register {register:#04x}): the drive reports an error; clear its \
         cause (see the drive's manual for the code) and start again"
    )]
    Emergency {
        step: &'static str,
        position: u16,
        joint: u8,
        code: u16,
        register: u8,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) aborted the SDO {access} of \
         {index:#06x}:{sub:02} in the {step}: abort code {code:#010x}, {}",
        crate::sdo_abort::meaning(*code)
    )]
    SdoAbort {
        step: &'static str,
        position: u16,
        joint: u8,
        /// "download" (a write) or "upload" (a read).
        access: &'static str,
        index: u16,
        sub: u8,
        code: u32,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) refused {step}: it stays in {} with \
         AL status code {code}",
        al_state_name(*state)
    )]
    Refused {
        step: &'static str,
        position: u16,
        joint: u8,
        /// The AL state it is in (AL status bits 0..4).
        state: u8,
        /// The AL status code (0x0134) and its meaning.
        code: ethercrab::AlStatusCode,
    },
    #[error("drive at bus position {position} (joint {joint}): {step}: {source}")]
    Sdo {
        step: &'static str,
        position: u16,
        joint: u8,
        source: ethercrab::error::Error,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) holds {got} in its sync error counter \
         limit (0x10F1:02) after [ethercat].sync_error_limit = {want} was written: the drive does \
         not take the limit"
    )]
    SyncErrorLimit {
        position: u16,
        joint: u8,
        want: u16,
        got: u16,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) limits its torque to {max_permille} ‰ \
         of its rated torque (0x6072), {max_nm:.1} N·m at the joint, below [cell].torque_limit_nm \
         = {limit_nm}: raise the drive's 0x6072 to at least {need_permille} ‰, or lower the \
         torque limit"
    )]
    MaxTorque {
        position: u16,
        joint: u8,
        max_permille: u16,
        max_nm: f64,
        limit_nm: f64,
        need_permille: u32,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) names PDO profile {profile:?}, which \
         [ethercat] does not define (defined: {defined:?})"
    )]
    UnknownProfile {
        position: u16,
        joint: u8,
        profile: String,
        defined: Vec<String>,
    },
    #[error("drive at bus position {position} (joint {joint}): {source}")]
    Profile {
        position: u16,
        joint: u8,
        source: pdo::ProfileError,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) holds {index:#06x}:{sub:02} = {got:#x} \
         where its {kind} PDO profile {profile:?} needs {want:#x}: {hint}"
    )]
    Mapping {
        position: u16,
        joint: u8,
        profile: String,
        kind: &'static str,
        index: u16,
        sub: u8,
        want: u32,
        got: u32,
        hint: &'static str,
    },
    #[error(
        "drive at bus position {position} (joint {joint}) shows mode {got} in 0x6061 after mode \
         {want} (cyclic synchronous torque) was written to 0x6060: the drive does not run CST"
    )]
    Mode {
        position: u16,
        joint: u8,
        want: i8,
        got: i8,
    },
    #[error("[ethercat] has no drive for joint {0}")]
    NoDriveForJoint(usize),
    #[error(
        "sync = \"dc\", but no SubDevice on the segment has distributed clocks (set [ethercat] \
         sync = \"free-run\" for drives without DC)"
    )]
    NoDcReference,
}

/// The name of AL state `state` (ETG.1000.6 Table 9).
pub fn al_state_name(state: u8) -> &'static str {
    match state {
        1 => "INIT",
        2 => "PRE-OP",
        3 => "BOOT",
        4 => "SAFE-OP",
        8 => "OP",
        _ => "an undefined AL state",
    }
}

/// AL status register bit: the last state change failed (the code is in 0x0134).
const AL_STATUS_ERROR: u16 = 0x0010;

/// The station address of each configured drive: (position, joint, address).
type Stations = [(u16, u8, u16); ETHERCAT_DRIVES];

/// After a failed AL transition `step`: the first drive that reports a refused state change
/// with its AL status code, or the bus error as it came when none does.
async fn refused<'m>(
    md: &'m MainDevice<'m>,
    stations: &Stations,
    step: &'static str,
    source: ethercrab::error::Error,
) -> BringUpError {
    for &(position, joint, address) in stations {
        let status = ethercrab::Command::fprd(address, ethercrab::RegisterAddress::AlStatus.into())
            .receive::<u16>(md)
            .await;
        let Ok(status) = status else { continue };
        if status & AL_STATUS_ERROR == 0 {
            continue;
        }
        let code =
            ethercrab::Command::fprd(address, ethercrab::RegisterAddress::AlStatusCode.into())
                .receive::<ethercrab::AlStatusCode>(md)
                .await
                .unwrap_or(ethercrab::AlStatusCode::UnspecifiedError);
        return BringUpError::Refused {
            step,
            position,
            joint,
            state: (status & 0x0F) as u8,
            code,
        };
    }
    BringUpError::Bus { step, source }
}

/// A mailbox error of drive `d` in `step`, named with the drive (an emergency with its code,
/// an abort with the object and the code's meaning).
fn mailbox_error(
    step: &'static str,
    d: &delta_config::DriveEntry,
    access: &'static str,
) -> impl Fn(ethercrab::error::Error) -> BringUpError {
    move |source| match source {
        ethercrab::error::Error::Mailbox(ethercrab::error::MailboxError::Aborted {
            code,
            address,
            sub_index,
        }) => BringUpError::SdoAbort {
            step,
            position: d.position,
            joint: d.joint,
            access,
            index: address,
            sub: sub_index,
            code: u32::from(code),
        },
        ethercrab::error::Error::Mailbox(ethercrab::error::MailboxError::Emergency {
            error_code,
            error_register,
        }) => BringUpError::Emergency {
            step,
            position: d.position,
            joint: d.joint,
            code: error_code,
            register: error_register,
        },
        source => BringUpError::Sdo {
            step,
            position: d.position,
            joint: d.joint,
            source,
        },
    }
}

/// An emergency a drive sent in OP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveEmergency {
    /// Bus position of the drive.
    pub position: u16,
    pub joint: usize,
    pub emergency: Emergency,
}

/// A failed cycle. `Copy`, so that reporting it allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum CycleError {
    #[error("EtherCAT exchange: {0}")]
    Bus(ethercrab::error::Error),
    #[error("working counter {got}, expected {expected}")]
    WorkingCounter { got: u16, expected: u16 },
    #[error("SubDevice {index} of the group is in {state}, not OP")]
    NotOp { index: usize, state: SubDeviceState },
    #[error("process image: {0}")]
    Layout(pdo::LayoutError),
    #[error(transparent)]
    Units(UnitError),
}

impl CycleError {
    /// A value for `FaultRecord::value`: the working counter, the AL state, else 0.
    pub fn value(&self) -> f64 {
        match self {
            CycleError::WorkingCounter { got, .. } => f64::from(*got),
            CycleError::NotOp { state, .. } => f64::from(u8::from(*state)),
            _ => 0.0,
        }
    }
}

/// What the drives report in one cycle, in joint units and joint order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedback {
    pub q: [f64; ETHERCAT_DRIVES],
    pub qdot: [f64; ETHERCAT_DRIVES],
    pub tau: [f64; ETHERCAT_DRIVES],
    pub states: [Option<State>; ETHERCAT_DRIVES],
    /// Drive error codes (0x603F).
    pub error_codes: [u16; ETHERCAT_DRIVES],
    /// Bit j: joint j's drive is in operation enabled, in CST.
    pub enabled: u8,
    /// With distributed clocks: the reference clock's system time when the frame passed it [ns].
    pub dc_time_ns: Option<u64>,
    /// Per joint: the count of the belt encoder on the drive's auxiliary input (0x60E4:01),
    /// latched with its position, when its process data carries one.
    pub belt_counts: [Option<u32>; ETHERCAT_DRIVES],
}

impl Feedback {
    /// The first joint whose drive is in fault, with its error code.
    pub fn fault(&self) -> Option<(usize, u16)> {
        (0..ETHERCAT_DRIVES).find_map(|j| {
            self.states[j]
                .is_some_and(State::is_fault)
                .then_some((j, self.error_codes[j]))
        })
    }

    pub fn all_enabled(&self) -> bool {
        self.enabled == (1 << ETHERCAT_DRIVES) - 1
    }
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    /// Index in the group (the bus position).
    index: usize,
    scaling: Scaling,
    sequencer: Sequencer,
    state: Option<State>,
    mode: i8,
    /// The drive's input mailbox (sync manager 1): start address and length.
    mailbox_in: (u16, u16),
    /// The drive's max torque 0x6072 [‰ of rated torque], if its profile has the object.
    max_torque: Option<u16>,
    /// Where the profile puts the cycle's objects.
    layout: Layout,
    /// The mode read by SDO at bring-up, for a profile without 0x6061 in its inputs.
    mode_by_sdo: i8,
}

/// The ESC's watchdog registers (ETG.1000.4 §6.3): the divider (ESC-wide) and the process data
/// (sync manager) watchdog time, in divider steps.
pub mod watchdog {
    pub const DIVIDER: u16 = 0x0400;
    pub const SM_TIME: u16 = 0x0420;
    /// (2498 + 2) · 40 ns = 100 µs per step, the ESC's reset value.
    pub const DIVIDER_100US: u16 = 2498;
    /// Nanoseconds of one step of `divider`.
    pub fn step_ns(divider: u16) -> u64 {
        (u64::from(divider) + 2) * 40
    }
    /// The steps of 100 µs for `ms` (delta-config validates 1..=6553.5 ms: 10..=65535 steps).
    pub fn steps_100us(ms: f64) -> u16 {
        (ms * 10.0).round() as u16
    }
}

/// Sync manager 1 (the input mailbox): its registers and the status bit "mailbox full".
const SM1_REGISTERS: u16 = 0x0808;
const SM1_STATUS: u16 = SM1_REGISTERS + 5;
const SM_STATUS_FULL: u8 = 0x08;

/// The group in OP, in either sync mode.
enum Group {
    FreeRun(OpGroup),
    Dc(DcOpGroup),
}

type Pdi<'g> = SubDevicePdi<'g, MAX_PDI, DefaultLock>;

/// What one exchange brought back.
struct Exchange {
    working_counter: u16,
    /// The first SubDevice not in OP, and its state.
    not_op: Option<(usize, SubDeviceState)>,
    /// The reference clock's DC system time when the frame passed it (DC only) [ns].
    dc_time_ns: Option<u64>,
}

impl Group {
    fn subdevice<'m, 'g>(
        &'g self,
        md: &'m MainDevice<'m>,
        index: usize,
    ) -> Result<SubDeviceRef<'m, Pdi<'g>>, ethercrab::error::Error> {
        match self {
            Group::FreeRun(g) => g.subdevice(md, index),
            Group::Dc(g) => g.subdevice(md, index),
        }
    }

    fn expected_working_counter<'m>(&self, md: &'m MainDevice<'m>) -> u16 {
        let count = |ios: &mut dyn Iterator<Item = (bool, bool)>| {
            ios.map(|(i, o)| u16::from(i) + 2 * u16::from(o)).sum()
        };
        let io = |sd: SubDeviceRef<'_, Pdi<'_>>| {
            let io = sd.io_raw();
            (!io.inputs().is_empty(), !io.outputs().is_empty())
        };
        match self {
            Group::FreeRun(g) => count(&mut g.iter(md).map(io)),
            Group::Dc(g) => count(&mut g.iter(md).map(io)),
        }
    }

    async fn exchange<'m>(
        &self,
        md: &'m MainDevice<'m>,
    ) -> Result<Exchange, ethercrab::error::Error> {
        let first_not_op = |states: &[SubDeviceState]| {
            states
                .iter()
                .enumerate()
                .find(|(_, s)| **s != SubDeviceState::Op)
                .map(|(i, s)| (i, *s))
        };
        Ok(match self {
            Group::FreeRun(g) => {
                let r = g.tx_rx(md).await?;
                Exchange {
                    working_counter: r.working_counter,
                    not_op: first_not_op(&r.subdevice_states),
                    dc_time_ns: None,
                }
            }
            Group::Dc(g) => {
                let r = g.tx_rx_dc(md).await?;
                Exchange {
                    working_counter: r.working_counter,
                    not_op: first_not_op(&r.subdevice_states),
                    dc_time_ns: Some(r.extra.dc_system_time),
                }
            }
        })
    }
}

/// The drives of the cell, in OP.
pub struct Drives<'md> {
    md: &'md MainDevice<'md>,
    group: Group,
    /// Per joint.
    slots: [Slot; ETHERCAT_DRIVES],
    expected_wkc: u16,
    /// The joint whose mailbox the next poll reads.
    next_poll: usize,
}

/// Writes the mapping of a flexible profile (PRE-OP, by SDO): assignments off, the mapping
/// objects, the assignments of the profile's PDOs.
async fn write_mapping<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    p: &PdoProfile,
) -> Result<(), ethercrab::error::Error>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    sd.sdo_write(pdo::SM2_ASSIGN, 0, 0u8).await?;
    sd.sdo_write(pdo::SM3_ASSIGN, 0, 0u8).await?;
    for (pdo, entries) in [(p.rx_pdo, &p.outputs), (p.tx_pdo, &p.inputs)] {
        sd.sdo_write(pdo, 0, 0u8).await?;
        for (k, e) in entries.iter().enumerate() {
            sd.sdo_write(pdo, k as u8 + 1, e.raw()).await?;
        }
        sd.sdo_write(pdo, 0, entries.len() as u8).await?;
    }
    sd.sdo_write_array(pdo::SM2_ASSIGN, [p.rx_pdo]).await?;
    sd.sdo_write_array(pdo::SM3_ASSIGN, [p.tx_pdo]).await?;
    Ok(())
}

/// Reads the drive's PDO assignment and mapping back (PRE-OP, by SDO) and compares every
/// sub-index with the profile: the first difference is the error, naming the object and both
/// values.
async fn verify_mapping<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    d: &delta_config::DriveEntry,
    p: &PdoProfile,
) -> Result<(), BringUpError>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    let read = mailbox_error("PDO mapping read-back by SDO (PRE-OP)", d, "upload");
    let mismatch = |index: u16, sub: u8, want: u32, got: u32| BringUpError::Mapping {
        position: d.position,
        joint: d.joint,
        profile: p.name.clone(),
        kind: p.mapping.name(),
        index,
        sub,
        want,
        got,
        hint: match p.mapping {
            MappingKind::Fixed => {
                "the drive's fixed mapping is not the profile's; name the profile of this drive \
                 model in [[ethercat.drives]].profile (docs/ETHERCAT.md, PDO profiles)"
            }
            MappingKind::Flexible => {
                "the drive did not take the mapping written to it; it may have a fixed mapping \
                 (then give it a fixed profile) or limits of its own (see its manual)"
            }
        },
    };
    for (assign, pdo, entries) in [
        (pdo::SM2_ASSIGN, p.rx_pdo, &p.outputs),
        (pdo::SM3_ASSIGN, p.tx_pdo, &p.inputs),
    ] {
        let count: u8 = sd.sdo_read(assign, 0).await.map_err(&read)?;
        if count != 1 {
            return Err(mismatch(assign, 0, 1, u32::from(count)));
        }
        let assigned: u16 = sd.sdo_read(assign, 1).await.map_err(&read)?;
        if assigned != pdo {
            return Err(mismatch(assign, 1, u32::from(pdo), u32::from(assigned)));
        }
        let count: u8 = sd.sdo_read(pdo, 0).await.map_err(&read)?;
        if usize::from(count) != entries.len() {
            return Err(mismatch(pdo, 0, entries.len() as u32, u32::from(count)));
        }
        for (k, e) in entries.iter().enumerate() {
            let sub = k as u8 + 1;
            let got: u32 = sd.sdo_read(pdo, sub).await.map_err(&read)?;
            if got != e.raw() {
                return Err(mismatch(pdo, sub, e.raw(), got));
            }
        }
    }
    Ok(())
}

/// Configures the drive's process data from its profile and selects CST (PRE-OP, by SDO): a
/// flexible mapping is written, either kind is read back and compared; the mode is written to
/// 0x6060, and read back from 0x6061 when the profile does not map it. Returns that mode.
async fn configure_drive<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    d: &delta_config::DriveEntry,
    p: &PdoProfile,
) -> Result<i8, BringUpError>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    if p.mapping == MappingKind::Flexible {
        write_mapping(sd, p).await.map_err(mailbox_error(
            "PDO mapping by SDO (PRE-OP)",
            d,
            "download",
        ))?;
    }
    verify_mapping(sd, d, p).await?;
    let step = "CST mode 0x6060 by SDO (PRE-OP)";
    sd.sdo_write(cia402::MODES_OF_OPERATION, 0, cia402::MODE_CST)
        .await
        .map_err(mailbox_error(step, d, "download"))?;
    sd.sdo_write(cia402::TARGET_TORQUE, 0, 0i16)
        .await
        .map_err(mailbox_error(
            "target torque 0x6071 by SDO (PRE-OP)",
            d,
            "download",
        ))?;
    if p.find(false, cia402::MODES_OF_OPERATION_DISPLAY).is_some() {
        return Ok(cia402::MODE_CST);
    }
    let mode: i8 = sd
        .sdo_read(cia402::MODES_OF_OPERATION_DISPLAY, 0)
        .await
        .map_err(mailbox_error(
            "mode display 0x6061 by SDO (PRE-OP)",
            d,
            "upload",
        ))?;
    if mode != cia402::MODE_CST {
        return Err(BringUpError::Mode {
            position: d.position,
            joint: d.joint,
            want: cia402::MODE_CST,
            got: mode,
        });
    }
    Ok(mode)
}

/// Writes the drive's sync error counter limit (PRE-OP, by SDO) and reads it back.
async fn set_sync_error_limit<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    d: &delta_config::DriveEntry,
    limit: u16,
) -> Result<(), BringUpError>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    use crate::dc::{ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT};
    let step = "sync error counter limit 0x10F1:02 by SDO (PRE-OP)";
    sd.sdo_write(ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT, limit)
        .await
        .map_err(mailbox_error(step, d, "download"))?;
    let got: u16 = sd
        .sdo_read(ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT)
        .await
        .map_err(mailbox_error(step, d, "upload"))?;
    if got != limit {
        return Err(BringUpError::SyncErrorLimit {
            position: d.position,
            joint: d.joint,
            want: limit,
            got,
        });
    }
    Ok(())
}

/// The drive's max torque 0x6072 [‰] (PRE-OP, by SDO), which its profile says it has: a
/// drive without it is an error naming the object.
async fn read_max_torque<S>(
    sd: &ethercrab::SubDeviceRef<'_, S>,
    d: &delta_config::DriveEntry,
) -> Result<u16, BringUpError>
where
    S: std::ops::Deref<Target = ethercrab::SubDevice>,
{
    sd.sdo_read::<u16>(cia402::MAX_TORQUE, 0)
        .await
        .map_err(mailbox_error(
            "max torque 0x6072 by SDO (PRE-OP)",
            d,
            "upload",
        ))
}

/// In SAFE-OP: every drive's process image has the layout of the mapping (ethercrab sized it
/// from the mapping the drive reports).
fn check_layout<'m, S: HasPdi, Dc>(
    group: &SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, DefaultLock, S, Dc>,
    md: &'m MainDevice<'m>,
    cfg: &EthercatSection,
    layouts: &[Layout],
) -> Result<(), BringUpError> {
    for (d, l) in cfg.drives.iter().zip(layouts) {
        let sd = group
            .subdevice(md, usize::from(d.position))
            .map_err(|source| BringUpError::Bus {
                step: "process image",
                source,
            })?;
        let io = sd.io_raw();
        let layout = |what, len, expected| {
            (len != expected).then_some(BringUpError::Layout {
                position: d.position,
                source: pdo::LayoutError {
                    what,
                    len,
                    expected,
                },
            })
        };
        if let Some(e) = layout("input", io.inputs().len(), l.input_len)
            .or_else(|| layout("output", io.outputs().len(), l.output_len))
        {
            return Err(e);
        }
    }
    Ok(())
}

impl<'md> Drives<'md> {
    /// Initialises the segment from scratch (also after a lost segment: the drives may have
    /// been power-cycled, so identity and mapping are done again), and brings it to OP. The
    /// drives stay in "switch on disabled" until cycles with [`Goal::Enable`] walk them up.
    pub async fn bring_up(
        md: &'md MainDevice<'md>,
        cfg: &EthercatSection,
        period_s: f64,
    ) -> Result<Self, BringUpError> {
        let bus = |step| move |source| BringUpError::Bus { step, source };
        let mut group = md
            .init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now)
            .await
            .map_err(bus("init (INIT -> PRE-OP)"))?;
        let found = group.len();
        let mut stations: Stations = [(0, 0, 0); ETHERCAT_DRIVES];
        let mut max_torques = vec![None; cfg.drives.len()];
        let mut modes = vec![0i8; cfg.drives.len()];
        let mut layouts = Vec::with_capacity(cfg.drives.len());
        for (entry, d) in cfg.drives.iter().enumerate() {
            let profile = profile_of(cfg, d)?;
            layouts.push(
                Layout::of(&profile).map_err(|source| BringUpError::Profile {
                    position: d.position,
                    joint: d.joint,
                    source,
                })?,
            );
            let index = usize::from(d.position);
            let Ok(sd) = group.subdevice(md, index) else {
                return Err(BringUpError::Missing {
                    found,
                    entry,
                    position: d.position,
                });
            };
            if let Some(s) = stations.get_mut(entry) {
                *s = (d.position, d.joint, sd.configured_address());
            }
            let id = sd.identity();
            if id.vendor_id != d.vendor_id || id.product_id != d.product_id {
                return Err(BringUpError::Identity {
                    position: d.position,
                    entry,
                    name: sd.name().to_string(),
                    vendor: id.vendor_id,
                    product: id.product_id,
                    want_vendor: d.vendor_id,
                    want_product: d.product_id,
                });
            }
            modes[entry] = configure_drive(&sd, d, &profile).await?;
            if profile.has(OptionalObject::SyncErrorLimit) {
                set_sync_error_limit(&sd, d, cfg.sync_error_limit_object()).await?;
            } else if cfg.sync == SyncMode::Dc {
                tracing::warn!(
                    position = d.position,
                    profile = %profile.name,
                    "the drive's profile has no sync error counter limit 0x10F1:02: the drive \
                     keeps its own, [ethercat].sync_error_limit does not reach it"
                );
            }
            if profile.has(OptionalObject::MaxTorque) {
                max_torques[entry] = Some(read_max_torque(&sd, d).await?);
            }
            // Whatever the drive's default: a frozen MainDevice stops it within sm_watchdog_ms.
            sd.register_write(watchdog::DIVIDER, watchdog::DIVIDER_100US)
                .await
                .map_err(bus("watchdog divider (0x0400)"))?;
            sd.register_write(watchdog::SM_TIME, watchdog::steps_100us(cfg.sm_watchdog_ms))
                .await
                .map_err(bus("sync-manager watchdog (0x0420)"))?;
        }
        let group = match cfg.sync {
            SyncMode::FreeRun => {
                let step = "PRE-OP -> SAFE-OP";
                let group = match group.into_safe_op(md).await {
                    Ok(g) => g,
                    Err(e) => return Err(refused(md, &stations, step, e).await),
                };
                check_layout(&group, md, cfg, &layouts)?;
                let step = "SAFE-OP -> OP";
                match group.into_op(md).await {
                    Ok(g) => Group::FreeRun(g),
                    Err(e) => return Err(refused(md, &stations, step, e).await),
                }
            }
            SyncMode::Dc => {
                if group.iter(md).all(|sd| !sd.dc_support().any()) {
                    return Err(BringUpError::NoDcReference);
                }
                for mut sd in group.iter_mut(md) {
                    if sd.dc_support().enhanced() {
                        sd.set_dc_sync(DcSync::Sync0);
                    }
                }
                let group = group
                    .into_pre_op_pdi(md)
                    .await
                    .map_err(bus("process image (PRE-OP)"))?
                    .configure_dc_sync(md, dc_configuration(cfg, period_s))
                    .await
                    .map_err(bus("distributed clocks: SYNC0 (PRE-OP)"))?;
                let step = "PRE-OP -> SAFE-OP";
                let group = match group.into_safe_op(md).await {
                    Ok(g) => g,
                    Err(e) => return Err(refused(md, &stations, step, e).await),
                };
                check_layout(&group, md, cfg, &layouts)?;
                // Real drives on DC take OP only once process data comes on SYNC0: the group is
                // asked for OP and cycled at the SYNC0 phase until all of it is there.
                let step = "SAFE-OP -> OP";
                let group = match group.request_into_op(md).await {
                    Ok(g) => g,
                    Err(e) => return Err(refused(md, &stations, step, e).await),
                };
                let step = "SAFE-OP -> OP (process data on SYNC0)";
                let give_up =
                    Instant::now() + Duration::from_secs_f64(cfg.state_transition_timeout_s);
                loop {
                    let r = group.tx_rx_dc(md).await.map_err(bus(step))?;
                    if r.all_op() {
                        break;
                    }
                    if Instant::now() > give_up {
                        let timeout = ethercrab::error::Error::Timeout(
                            ethercrab::error::TimeoutError::StateTransition,
                        );
                        return Err(refused(md, &stations, step, timeout).await);
                    }
                    std::thread::sleep(r.extra.next_cycle_wait);
                }
                Group::Dc(group)
            }
        };
        let expected_wkc = group.expected_working_counter(md);
        let mut slots = [None; ETHERCAT_DRIVES];
        for (j, slot) in slots.iter_mut().enumerate() {
            let d = cfg
                .drive_of_joint(j)
                .ok_or(BringUpError::NoDriveForJoint(j))?;
            let sd = group
                .subdevice(md, usize::from(d.position))
                .map_err(bus("process image"))?;
            let [s0, s1, l0, l1] = sd
                .register_read::<[u8; 4]>(SM1_REGISTERS)
                .await
                .map_err(bus("input mailbox address (SM1)"))?;
            let entry = cfg
                .drives
                .iter()
                .position(|e| e.joint == d.joint)
                .ok_or(BringUpError::NoDriveForJoint(j))?;
            let profile = profile_of(cfg, d)?;
            *slot = Some(Slot {
                index: usize::from(d.position),
                scaling: Scaling::new(d, &profile),
                sequencer: Sequencer::new(),
                state: None,
                mode: 0,
                mailbox_in: (u16::from_le_bytes([s0, s1]), u16::from_le_bytes([l0, l1])),
                max_torque: max_torques[entry],
                layout: layouts[entry],
                mode_by_sdo: modes[entry],
            });
        }
        let slots = slots.map(|s| s.expect("every joint was given a slot above"));
        tracing::info!(subdevices = found, expected_wkc, "EtherCAT segment in OP");
        Ok(Self {
            md,
            group,
            slots,
            expected_wkc,
            next_poll: 0,
        })
    }

    /// Polls one drive's input mailbox (the drives in turn, one per call) for an emergency: one
    /// register read of the sync manager status, and when the mailbox is full, its frame (the
    /// head, then the last byte, which hands the mailbox back to the drive). A frame that is no
    /// emergency is read and dropped (nothing else is expected in OP).
    pub async fn poll_emergency(&mut self) -> Result<Option<DriveEmergency>, CycleError> {
        let joint = self.next_poll;
        self.next_poll = (joint + 1) % ETHERCAT_DRIVES;
        let slot = &self.slots[joint];
        let sd = self
            .group
            .subdevice(self.md, slot.index)
            .map_err(CycleError::Bus)?;
        let status = sd
            .register_read::<u8>(SM1_STATUS)
            .await
            .map_err(CycleError::Bus)?;
        if status & SM_STATUS_FULL == 0 {
            return Ok(None);
        }
        let (start, len) = slot.mailbox_in;
        let head = sd
            .register_read::<[u8; emergency::FRAME_LEN]>(start)
            .await
            .map_err(CycleError::Bus)?;
        if usize::from(len) > emergency::FRAME_LEN {
            sd.register_read::<u8>(start + len - 1)
                .await
                .map_err(CycleError::Bus)?;
        }
        Ok(Emergency::decode(&head).map(|emergency| DriveEmergency {
            position: slot.index as u16,
            joint,
            emergency,
        }))
    }

    /// Every drive can apply `torque_limit_nm` at its joint within its max torque (0x6072), or
    /// the error naming the first that cannot.
    pub fn check_torque_limit(&self, torque_limit_nm: f64) -> Result<(), BringUpError> {
        for (joint, slot) in self.slots.iter().enumerate() {
            let Some(max) = slot.max_torque else {
                continue;
            };
            let max_permille = max.min(i16::MAX as u16);
            let max_nm = slot.scaling.torque_nm(max_permille as i16);
            if max_nm < torque_limit_nm {
                let need = (torque_limit_nm / slot.scaling.torque_nm(1)).ceil() as u32;
                return Err(BringUpError::MaxTorque {
                    position: slot.index as u16,
                    joint: joint as u8,
                    max_permille: max,
                    max_nm,
                    limit_nm: torque_limit_nm,
                    need_permille: need,
                });
            }
        }
        Ok(())
    }

    pub fn scaling(&self, joint: usize) -> &Scaling {
        &self.slots[joint].scaling
    }

    pub fn expected_working_counter(&self) -> u16 {
        self.expected_wkc
    }

    /// One bus cycle. `tau`: joint torques to command [N·m], sent only with `Goal::Enable` to
    /// drives in operation enabled or about to enter it (switched on, enabled by this cycle's
    /// controlword); `None` commands zero torque. `Goal::Ready` and `Goal::QuickStop` send zero
    /// torque (and a quick stop).
    pub async fn cycle(
        &mut self,
        tau: Option<&[f64; ETHERCAT_DRIVES]>,
        goal: Goal,
    ) -> Result<Feedback, CycleError> {
        for (j, slot) in self.slots.iter_mut().enumerate() {
            let cw = slot.sequencer.controlword(slot.state, goal);
            // The torque goes out with the controlword that enables operation too: the drive
            // takes both in the same cycle, so the first torque is not a cycle late.
            let enabled = matches!(
                slot.state,
                Some(State::OperationEnabled | State::SwitchedOn)
            ) && slot.mode == cia402::MODE_CST;
            let target_torque = match (goal, tau, enabled) {
                (Goal::Enable, Some(t), true) => slot
                    .scaling
                    .torque_permille(t[j])
                    .map_err(CycleError::Units)?,
                _ => 0,
            };
            let out = Outputs {
                controlword: cw,
                mode: cia402::MODE_CST,
                target_torque,
            };
            let sd = self
                .group
                .subdevice(self.md, slot.index)
                .map_err(CycleError::Bus)?;
            let mut io = sd.io_raw_mut();
            out.pack(&slot.layout, io.outputs())
                .map_err(CycleError::Layout)?;
        }
        let response = self
            .group
            .exchange(self.md)
            .await
            .map_err(CycleError::Bus)?;
        if response.working_counter != self.expected_wkc {
            return Err(CycleError::WorkingCounter {
                got: response.working_counter,
                expected: self.expected_wkc,
            });
        }
        if let Some((index, state)) = response.not_op {
            return Err(CycleError::NotOp { index, state });
        }
        let mut fb = Feedback {
            q: [0.0; ETHERCAT_DRIVES],
            qdot: [0.0; ETHERCAT_DRIVES],
            tau: [0.0; ETHERCAT_DRIVES],
            states: [None; ETHERCAT_DRIVES],
            error_codes: [0; ETHERCAT_DRIVES],
            enabled: 0,
            dc_time_ns: response.dc_time_ns,
            belt_counts: [None; ETHERCAT_DRIVES],
        };
        for (j, slot) in self.slots.iter_mut().enumerate() {
            let sd = self
                .group
                .subdevice(self.md, slot.index)
                .map_err(CycleError::Bus)?;
            let io = sd.io_raw();
            let i = Inputs::unpack(&slot.layout, io.inputs()).map_err(CycleError::Layout)?;
            slot.state = State::from_statusword(i.statusword);
            slot.mode = i.mode_display.unwrap_or(slot.mode_by_sdo);
            fb.q[j] = slot.scaling.position_rad(i.position);
            fb.qdot[j] = slot.scaling.velocity_radps(i.velocity);
            fb.tau[j] = slot.scaling.torque_nm(i.torque);
            fb.states[j] = slot.state;
            // Without 0x603F in the inputs the code arrives with the drive's emergency.
            fb.error_codes[j] = i.error_code.unwrap_or(0);
            fb.belt_counts[j] = i.belt_count;
            if slot.state.is_some_and(State::is_enabled) && slot.mode == cia402::MODE_CST {
                fb.enabled |= 1 << j;
            }
        }
        Ok(fb)
    }
}
