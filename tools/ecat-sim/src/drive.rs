//! The application of one emulated drive: its CoE object dictionary (identity, PDO mapping and
//! assignment, the CiA 402 objects), the drive-side 402 state machine, and the process data
//! through whatever mapping the MainDevice wrote (a flexible profile) or the drive's own (a
//! fixed one).

use delta_config::{DriveEntry, MappingKind, OptionalObject, PdoProfile};
use delta_ethercat_io::cia402::{self, DriveStateMachine, State};
use delta_ethercat_io::dc::{ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT};
use delta_ethercat_io::pdo::{Entry, RX_PDO, SM2_ASSIGN, SM3_ASSIGN, TX_PDO};
use delta_ethercat_io::units::Scaling;

pub use crate::od::abort;
use crate::od::{self, sm_parameter};
use delta_ethercat_io::emergency::Emergency;

/// CiA 402 device type (0x1000): servo drive profile 402.
pub const DEVICE_TYPE: u32 = 0x0002_0192;
/// Revision number (0x1018:03, the SII's word 0x0C, the ESI's `RevisionNo`).
pub const REVISION: u32 = 1;
/// Mapping entries a PDO holds.
pub const MAX_MAPPING: usize = od::MAX_MAPPING as usize;
/// 0x6007 as shipped: a connection abort (the sync-manager watchdog) is a drive fault.
pub const ABORT_CONNECTION_FAULT: i16 = 1;
/// 0x605A: quick stop on the quick stop ramp, then stay in quick stop active (the state
/// machine of `cia402::DriveStateMachine`).
pub const QUICK_STOP_OPTION: i16 = 6;
/// 0x6072 as shipped: 300 % of the rated torque [per mille].
pub const MAX_TORQUE_PERMILLE: u16 = 3000;
/// 0x6502: cyclic synchronous torque (bit 9) only.
pub const SUPPORTED_DRIVE_MODES: u32 = 1 << 9;
/// 0x1C32:05 / 0x1C33:05: the shortest cycle the drive runs [ns].
pub const MINIMUM_CYCLE_NS: u32 = 125_000;
/// Error code a drive latches when the sync-manager watchdog expires with 0x6007 = 1
/// (CiA 301 "life guard error": the MainDevice's process data stopped).
pub const ERROR_WATCHDOG: u16 = 0x8130;

/// What the ESC knows of the synchronisation, for 0x1C32/0x1C33.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SyncState {
    /// The ESC has distributed clocks.
    pub dc: bool,
    /// SYNC0 cycle [ns] while SYNC0 runs (the drive is in DC mode), else `None` (free run).
    pub sync0_cycle_ns: Option<u32>,
    /// The guard before SYNC0 within which outputs come too late [ns].
    pub guard_ns: u32,
    /// SYNC0 events without outputs, and frames too late for their SYNC0.
    pub missed: u64,
    pub late: u64,
    /// The sync error counter went past its limit since SYNC0 started.
    pub error: bool,
}
/// Error code a drive latches when the plant fails (left the workspace): "device specific".
pub const ERROR_PLANT: u16 = 0xFF00;

/// One mapping object (0x1600 or 0x1A00).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Mapping {
    count: u8,
    entries: [u32; MAX_MAPPING],
}

impl Mapping {
    fn of(entries: &[Entry]) -> Self {
        let mut m = Mapping {
            count: entries.len() as u8,
            entries: [0; MAX_MAPPING],
        };
        for (slot, e) in m.entries.iter_mut().zip(entries) {
            *slot = e.raw();
        }
        m
    }

    fn active(&self) -> impl Iterator<Item = Entry> + '_ {
        // Fixed arrays: iterating allocates nothing (this runs in the plant step).
        self.entries[..usize::from(self.count)]
            .iter()
            .map(|&r| Entry::from_raw(r))
    }

    fn bytes(&self) -> usize {
        self.active()
            .map(|e| usize::from(e.bits))
            .sum::<usize>()
            .div_ceil(8)
    }
}

/// A PDO assignment (0x1C12 or 0x1C13): at most one PDO here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Assign {
    count: u8,
    pdo: u16,
}

/// The application of one drive.
#[derive(Debug, Clone)]
pub struct DriveApp {
    entry: DriveEntry,
    /// The PDO profile the drive is: its mapping (flexible or fixed), units, optional objects.
    profile: PdoProfile,
    /// Objects read-only in this drive beyond the dictionary's rule (a fixed mapping's).
    read_only: Vec<u16>,
    scaling: Scaling,
    serial: u32,
    machine: DriveStateMachine,
    rx: Mapping,
    tx: Mapping,
    rx_assign: Assign,
    tx_assign: Assign,
    controlword: u16,
    mode: i8,
    target_torque: i16,
    position: i32,
    velocity: i32,
    torque_actual: i16,
    error_code: u16,
    /// 0x60E4:01, the auxiliary encoder input: a belt encoder's count when one is wired (the
    /// segment sets it each cycle), else 0.
    additional_position: i32,
    /// 0x10F1:02: past this the sync error counter faults the drive.
    sync_error_limit: u16,
    /// The largest 0x10F1:02 this drive takes, and what it does with a larger one.
    sync_error_limit_ceiling: Option<(u16, OverCeiling)>,
    /// 0x6007, 0x6072.
    abort_connection_option: i16,
    max_torque: u16,
    /// The synchronisation as the ESC last reported it.
    sync: SyncState,
    /// Faults not yet sent as an emergency (the ESC takes them).
    faults_to_report: Vec<u16>,
    /// Objects of the dictionary this drive does not have (a drive without an optional one).
    missing: Vec<u16>,
    /// The most entries a mapping object keeps; a larger count is silently cut to it.
    mapping_cap: Option<u8>,
}

/// What a drive with a ceiling on its sync error counter limit does with a write above it: real
/// drives differ, and the MainDevice must catch both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverCeiling {
    /// Refuses it with SDO abort 0x06090031 (value too high).
    Abort,
    /// Takes the ceiling instead, without a word: only a read-back shows it.
    Clamp,
}

impl DriveApp {
    /// A powered-on drive of `profile` with its sync error counter limit as shipped,
    /// `sync_error_limit`. With a flexible profile its default mapping is deliberately not the
    /// profile's (controlword only; statusword and position), so a MainDevice that forgets to
    /// map after a power cycle gets the wrong process image; with a fixed one it is the
    /// profile's, and the mapping and assignment objects are read-only. An optional object the
    /// profile does not list is absent. `profile` must map through 0x1600/0x1A00, the mapping
    /// objects of the dictionary ([`crate::Segment`] checks it).
    pub fn new(entry: DriveEntry, profile: PdoProfile, serial: u32, sync_error_limit: u16) -> Self {
        let fixed = profile.mapping == MappingKind::Fixed;
        let (rx, tx) = if fixed {
            (Mapping::of(&profile.outputs), Mapping::of(&profile.inputs))
        } else {
            (
                Mapping::of(&[Entry::new(cia402::CONTROLWORD, 0, 16)]),
                Mapping::of(&[
                    Entry::new(cia402::STATUSWORD, 0, 16),
                    Entry::new(cia402::POSITION_ACTUAL, 0, 32),
                ]),
            )
        };
        let mut missing = Vec::new();
        for o in [OptionalObject::MaxTorque, OptionalObject::SyncErrorLimit] {
            if !profile.has(o) {
                missing.push(o.object().0);
            }
        }
        Self {
            scaling: Scaling::new(&entry, &profile),
            read_only: if fixed {
                vec![RX_PDO, TX_PDO, SM2_ASSIGN, SM3_ASSIGN]
            } else {
                Vec::new()
            },
            profile,
            entry,
            serial,
            machine: DriveStateMachine::new(),
            rx,
            tx,
            rx_assign: Assign {
                count: 1,
                pdo: RX_PDO,
            },
            tx_assign: Assign {
                count: 1,
                pdo: TX_PDO,
            },
            controlword: 0,
            mode: 0,
            target_torque: 0,
            position: 0,
            velocity: 0,
            torque_actual: 0,
            error_code: 0,
            additional_position: 0,
            sync_error_limit,
            sync_error_limit_ceiling: None,
            abort_connection_option: ABORT_CONNECTION_FAULT,
            max_torque: MAX_TORQUE_PERMILLE,
            sync: SyncState::default(),
            faults_to_report: Vec::new(),
            missing,
            mapping_cap: None,
        }
        .powered_up()
    }

    /// After its self-test a drive leaves "not ready to switch on" by itself, whatever the
    /// MainDevice does: its statusword shows "switch on disabled" (0x0240) from the start.
    fn powered_up(mut self) -> Self {
        self.position = self.entry.zero_offset_counts as i32;
        self.machine.update(cia402::command::DISABLE_VOLTAGE);
        self
    }

    /// The PDO profile the drive is.
    pub fn profile(&self) -> &PdoProfile {
        &self.profile
    }

    /// Objects this drive has read-only although the dictionary lets a drive write them (the
    /// mapping and assignment of a fixed profile).
    pub fn read_only_objects(&self) -> &[u16] {
        &self.read_only
    }

    /// The drive does not have object `index` (an optional one): SDOs to it are aborted with
    /// 0x06020000, it cannot be mapped, and the SDO information does not list it.
    pub fn remove_object(&mut self, index: u16) {
        if !self.missing.contains(&index) {
            self.missing.push(index);
        }
    }

    /// The mapping objects keep at most `cap` entries (`None`: all [`MAX_MAPPING`]); a larger
    /// count written to sub-index 0 is taken as `cap` without an abort.
    pub fn cap_mapping(&mut self, cap: Option<u8>) {
        self.mapping_cap = cap;
    }

    /// The objects of the dictionary this drive does not have.
    pub fn missing_objects(&self) -> &[u16] {
        &self.missing
    }

    /// The sub-index of an object this drive has.
    fn od_entry(&self, index: u16, sub: u8) -> Result<&'static od::Sub, u32> {
        if self.missing.contains(&index) {
            return Err(abort::NO_OBJECT);
        }
        od::entry(index, sub)
    }

    /// The synchronisation the ESC runs (read in 0x1C32/0x1C33).
    pub fn set_sync_state(&mut self, sync: SyncState) {
        self.sync = sync;
    }

    /// The error codes of the faults since the last call, oldest first: each is sent as an
    /// emergency.
    pub fn take_faults(&mut self) -> std::vec::Drain<'_, u16> {
        self.faults_to_report.drain(..)
    }

    /// The sync-manager watchdog expired (the MainDevice's connection is lost): the outputs go
    /// to their safe state, and the drive reacts as 0x6007 says (1: a fault with
    /// [`ERROR_WATCHDOG`], latched until a fault reset; otherwise it switches off).
    pub fn connection_lost(&mut self) {
        self.take_outputs(&[], false);
        if self.abort_connection_option == ABORT_CONNECTION_FAULT && !self.state().is_fault() {
            self.fault(ERROR_WATCHDOG);
        }
    }

    pub fn entry(&self) -> &DriveEntry {
        &self.entry
    }

    pub fn state(&self) -> State {
        self.machine.state()
    }

    pub fn error_code(&self) -> u16 {
        self.error_code
    }

    /// The count at the auxiliary encoder input (0x60E4:01) now: a 32-bit counter that wraps,
    /// which the INT32 object holds bit for bit.
    pub fn set_additional_position(&mut self, count: u32) {
        self.additional_position = count as i32;
    }

    /// 0x60E4:01 as the wrapping counter it is.
    pub fn additional_position(&self) -> u32 {
        self.additional_position as u32
    }

    /// The sync error counter limit (0x10F1:02).
    pub fn sync_error_limit(&self) -> u16 {
        self.sync_error_limit
    }

    /// Sets 0x10F1:02 from outside the mailbox (the emulator's start-up value).
    pub fn set_sync_error_limit(&mut self, limit: u16) {
        self.sync_error_limit = limit;
    }

    /// Makes 0x10F1:02 take at most `ceiling`, a larger write meeting `over` (`None`: any
    /// non-zero value).
    pub fn set_sync_error_limit_ceiling(&mut self, ceiling: Option<(u16, OverCeiling)>) {
        self.sync_error_limit_ceiling = ceiling;
    }

    /// The mode the drive runs (0x6061 follows 0x6060 at once).
    pub fn mode_display(&self) -> i8 {
        self.mode
    }

    /// A drive fault with its error code (0x603F).
    /// The drive sends an emergency with the code and its error register (0x1001).
    pub fn fault(&mut self, code: u16) {
        self.machine.fault();
        self.error_code = code;
        self.faults_to_report.push(code);
    }

    /// The error register (0x1001): the class bits of the error code while one is set.
    pub fn error_register(&self) -> u8 {
        if self.error_code == 0 {
            0
        } else {
            Emergency::of_code(self.error_code).register
        }
    }

    /// Output bytes of the assigned mapping (what sync manager 2 must hold).
    pub fn output_len(&self) -> usize {
        if self.rx_assign.count == 0 {
            0
        } else {
            self.rx.bytes()
        }
    }

    /// Input bytes of the assigned mapping (what sync manager 3 must hold).
    pub fn input_len(&self) -> usize {
        if self.tx_assign.count == 0 {
            0
        } else {
            self.tx.bytes()
        }
    }

    /// The value of a mapped entry (a sub-index of 0x60E4, else a CiA 402 VAR).
    fn pdo_value(&self, e: Entry) -> u32 {
        match (e.index, e.sub) {
            (od::ADDITIONAL_POSITION_ACTUAL, 0) => 1,
            (od::ADDITIONAL_POSITION_ACTUAL, _) => self.additional_position as u32,
            _ => self.value_402(e.index),
        }
    }

    fn value_402(&self, index: u16) -> u32 {
        use cia402::*;
        match index {
            CONTROLWORD => u32::from(self.controlword),
            STATUSWORD => u32::from(self.machine.statusword()),
            MODES_OF_OPERATION => self.mode as u8 as u32,
            MODES_OF_OPERATION_DISPLAY => self.mode as u8 as u32,
            POSITION_ACTUAL => self.position as u32,
            VELOCITY_ACTUAL => self.velocity as u32,
            TARGET_TORQUE => self.target_torque as u16 as u32,
            TORQUE_ACTUAL => self.torque_actual as u16 as u32,
            MOTOR_RATED_TORQUE => (self.entry.rated_torque_nm * 1000.0).round() as u32,
            ERROR_CODE => u32::from(self.error_code),
            _ => 0,
        }
    }

    /// SDO upload of a numeric sub-index: the value and its length in bytes (1, 2 or 4), or an
    /// abort code.
    pub fn sdo_read(&self, index: u16, sub: u8) -> Result<(u32, usize), u32> {
        let e = self.od_entry(index, sub)?;
        let len = e.data_type.bytes();
        let sync = |sub: u8| -> u32 {
            use sm_parameter::*;
            let s = self.sync;
            let count = |n: u64| n.min(u64::from(u16::MAX)) as u32;
            match sub {
                SYNC_MODE => s.sync0_cycle_ns.map_or(0, |_| 2),
                CYCLE_TIME => s.sync0_cycle_ns.unwrap_or(0),
                SYNC_MODES_SUPPORTED => 0x0001 | if s.dc { 0x0004 } else { 0 },
                MINIMUM_CYCLE_TIME => MINIMUM_CYCLE_NS,
                CALC_AND_COPY_TIME => s.sync0_cycle_ns.map_or(0, |_| s.guard_ns),
                SM_EVENT_MISSED => count(s.missed),
                CYCLE_TIME_TOO_SMALL => count(s.late),
                SYNC_ERROR => u32::from(s.error),
                // Shift and delay time: outputs act and inputs latch at SYNC0.
                _ => 0,
            }
        };
        let value = match index {
            od::DEVICE_TYPE => DEVICE_TYPE,
            od::ERROR_REGISTER => u32::from(self.error_register()),
            od::MANUFACTURER_DEVICE_NAME => return Err(abort::UNSUPPORTED_ACCESS),
            od::IDENTITY => match sub {
                0 => 4,
                1 => self.entry.vendor_id,
                2 => self.entry.product_id,
                3 => REVISION,
                _ => self.serial,
            },
            od::SM_COMMUNICATION_TYPE => match sub {
                0 => 4,
                n => u32::from(n),
            },
            ERROR_SETTINGS => match sub {
                0 => u32::from(SYNC_ERROR_COUNTER_LIMIT),
                SYNC_ERROR_COUNTER_LIMIT => u32::from(self.sync_error_limit),
                // The local error reaction is the drive's own: 0.
                _ => 0,
            },
            RX_PDO | TX_PDO => {
                let m = if index == RX_PDO { &self.rx } else { &self.tx };
                match usize::from(sub) {
                    0 => u32::from(m.count),
                    n => m.entries[n - 1],
                }
            }
            SM2_ASSIGN | SM3_ASSIGN => {
                let a = if index == SM2_ASSIGN {
                    &self.rx_assign
                } else {
                    &self.tx_assign
                };
                match sub {
                    0 => u32::from(a.count),
                    _ => u32::from(a.pdo),
                }
            }
            od::SM_OUTPUT_PARAMETER | od::SM_INPUT_PARAMETER => match sub {
                0 => u32::from(sm_parameter::SYNC_ERROR),
                n => sync(n),
            },
            od::ABORT_CONNECTION_OPTION => self.abort_connection_option as u16 as u32,
            od::QUICK_STOP_OPTION => QUICK_STOP_OPTION as u16 as u32,
            od::MAX_TORQUE => u32::from(self.max_torque),
            od::SUPPORTED_DRIVE_MODES => SUPPORTED_DRIVE_MODES,
            od::ADDITIONAL_POSITION_ACTUAL => self.pdo_value(Entry::new(index, sub, 32)),
            _ => self.value_402(index),
        };
        Ok((value, len))
    }

    /// SDO upload of any sub-index as its bytes (little-endian numbers, or a string).
    pub fn sdo_read_bytes(&self, index: u16, sub: u8) -> Result<Vec<u8>, u32> {
        if index == od::MANUFACTURER_DEVICE_NAME && sub == 0 && self.od_entry(index, sub).is_ok() {
            return Ok(od::DEVICE_NAME.as_bytes().to_vec());
        }
        let (value, len) = self.sdo_read(index, sub)?;
        Ok(value.to_le_bytes()[..len].to_vec())
    }

    /// SDO download of `len` bytes; `pre_op`: the EtherCAT state is PRE-OP (the process data
    /// configuration is writable only there).
    pub fn sdo_write(
        &mut self,
        index: u16,
        sub: u8,
        value: u32,
        len: usize,
        pre_op: bool,
    ) -> Result<(), u32> {
        self.od_entry(index, sub)?;
        if self.read_only.contains(&index) {
            return Err(abort::READ_ONLY);
        }
        od::check_download(index, sub, len, pre_op)?;
        match index {
            RX_PDO | TX_PDO => {
                let rx = index == RX_PDO;
                // What may be mapped, decided before the mapping is borrowed.
                let mappable = |entry: Entry| {
                    let direction = if rx { od::Pdo::Rx } else { od::Pdo::Tx };
                    self.od_entry(entry.index, entry.sub).is_ok_and(|s| {
                        s.pdo == direction && s.data_type.bits() == u16::from(entry.bits)
                    })
                };
                let fits = mappable(Entry::from_raw(value));
                let m = if rx { &mut self.rx } else { &mut self.tx };
                match usize::from(sub) {
                    0 => {
                        if value as usize > MAX_MAPPING {
                            return Err(abort::VALUE_TOO_HIGH);
                        }
                        m.count = self.mapping_cap.map_or(value as u8, |c| c.min(value as u8));
                        Ok(())
                    }
                    n => {
                        if m.count != 0 {
                            return Err(abort::SUB_INDEX_NOT_WRITABLE_NOW);
                        }
                        if !fits {
                            return Err(abort::CANNOT_MAP);
                        }
                        m.entries[n - 1] = value;
                        Ok(())
                    }
                }
            }
            SM2_ASSIGN | SM3_ASSIGN => {
                let (a, pdo) = if index == SM2_ASSIGN {
                    (&mut self.rx_assign, RX_PDO)
                } else {
                    (&mut self.tx_assign, TX_PDO)
                };
                match sub {
                    0 if value <= 1 => {
                        a.count = value as u8;
                        Ok(())
                    }
                    0 => Err(abort::VALUE_TOO_HIGH),
                    _ if a.count != 0 => Err(abort::SUB_INDEX_NOT_WRITABLE_NOW),
                    _ if value == u32::from(pdo) => {
                        a.pdo = pdo;
                        Ok(())
                    }
                    _ => Err(abort::VALUE_RANGE),
                }
            }
            cia402::CONTROLWORD => {
                self.controlword = value as u16;
                Ok(())
            }
            cia402::MODES_OF_OPERATION => {
                let mode = value as u8 as i8;
                // No mode (0), or one of 0x6502's.
                if mode != 0 && mode != cia402::MODE_CST {
                    return Err(abort::VALUE_RANGE);
                }
                self.mode = mode;
                Ok(())
            }
            cia402::TARGET_TORQUE => {
                self.target_torque = value as u16 as i16;
                Ok(())
            }
            od::MAX_TORQUE => {
                if value > i16::MAX as u32 {
                    return Err(abort::VALUE_TOO_HIGH);
                }
                self.max_torque = value as u16;
                Ok(())
            }
            od::ABORT_CONNECTION_OPTION => {
                let option = value as u16 as i16;
                if !(0..=3).contains(&option) {
                    return Err(abort::VALUE_RANGE);
                }
                self.abort_connection_option = option;
                Ok(())
            }
            // 0x10F1:02, the one other writable sub-index.
            _ => {
                if value == 0 {
                    return Err(abort::VALUE_TOO_LOW);
                }
                match self.sync_error_limit_ceiling {
                    Some((ceiling, OverCeiling::Abort)) if value > u32::from(ceiling) => {
                        Err(abort::VALUE_TOO_HIGH)
                    }
                    Some((ceiling, OverCeiling::Clamp)) if value > u32::from(ceiling) => {
                        self.sync_error_limit = ceiling;
                        Ok(())
                    }
                    _ => {
                        self.sync_error_limit = value as u16;
                        Ok(())
                    }
                }
            }
        }
    }

    /// Takes the outputs of one bus cycle (the sync manager 2 image) and runs the state machine.
    /// `operational`: the EtherCAT state is OP (otherwise the outputs are not valid and an
    /// enabled drive switches off). Returns the joint torque to apply [N·m], `None` when the
    /// drive is not in operation enabled in cyclic synchronous torque mode.
    pub fn take_outputs(&mut self, image: &[u8], operational: bool) -> Option<f64> {
        if !operational {
            if self.machine.state().is_enabled() || self.machine.state() == State::QuickStopActive {
                self.machine.update(cia402::command::DISABLE_VOLTAGE);
            }
            return None;
        }
        if self.rx_assign.count != 0 {
            let mut at = 0;
            let rx = self.rx;
            for e in rx.active() {
                let n = usize::from(e.bits) / 8;
                let Some(bytes) = image.get(at..at + n) else {
                    break;
                };
                let mut v = [0u8; 4];
                v[..n].copy_from_slice(bytes);
                let value = u32::from_le_bytes(v);
                // Mapped objects are writable ones (checked when mapped).
                let _ = self.sdo_write(e.index, 0, value, n, false);
                at += n;
            }
        }
        let before = self.machine.state();
        let state = self.machine.update(self.controlword);
        if before == State::Fault && state != State::Fault {
            // Fault reset clears the error code.
            self.error_code = 0;
        }
        // The drive limits the torque to 0x6072.
        let limit = self.max_torque.min(i16::MAX as u16) as i16;
        let torque = self.target_torque.clamp(-limit, limit);
        (state.is_enabled() && self.mode == cia402::MODE_CST)
            .then(|| self.scaling.torque_nm(torque))
    }

    /// Latches the shaft's state into the input objects and writes the sync manager 3 image.
    /// A position beyond the INT32 counts is a drive fault.
    pub fn latch_inputs(&mut self, q: f64, qdot: f64, applied_nm: f64, image: &mut [u8]) {
        match self.scaling.position_counts(q) {
            Ok(c) => self.position = c,
            Err(_) if self.error_code != ERROR_PLANT => self.fault(ERROR_PLANT),
            Err(_) => {}
        }
        self.velocity = self.scaling.velocity_counts(qdot).unwrap_or(0);
        self.torque_actual = self.scaling.torque_permille(applied_nm).unwrap_or(0);
        if self.tx_assign.count == 0 {
            return;
        }
        let mut at = 0;
        for e in self.tx.active() {
            let n = usize::from(e.bits) / 8;
            let Some(out) = image.get_mut(at..at + n) else {
                break;
            };
            out.copy_from_slice(&self.pdo_value(e).to_le_bytes()[..n]);
            at += n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::EthercatSection;
    use delta_config::ethercat_profile::{FIXED, FLEXIBLE};
    use delta_ethercat_io::pdo::Layout;

    fn drive_of(profile: &str) -> DriveApp {
        DriveApp::new(
            EthercatSection::shipped().drives[0].clone(),
            PdoProfile::builtin(profile).unwrap(),
            1,
            crate::dc::SYNC_ERROR_LIMIT,
        )
    }

    fn drive() -> DriveApp {
        drive_of(FLEXIBLE)
    }

    fn flexible() -> PdoProfile {
        PdoProfile::builtin(FLEXIBLE).unwrap()
    }

    #[test]
    fn a_fixed_drive_has_its_profiles_mapping_read_only_and_lacks_the_objects_it_does_not_list() {
        let mut d = drive_of(FIXED);
        let p = PdoProfile::builtin(FIXED).unwrap();
        assert_eq!((d.output_len(), d.input_len()), (4, 12));
        assert_eq!(d.sdo_read(TX_PDO, 0), Ok((4, 1)));
        assert_eq!(d.sdo_read(TX_PDO, 3), Ok((p.inputs[2].raw(), 4)));
        assert_eq!(d.sdo_read(SM3_ASSIGN, 1), Ok((u32::from(TX_PDO), 2)));
        for (index, sub, value, len) in [
            (SM2_ASSIGN, 0, 0, 1),
            (RX_PDO, 0, 0, 1),
            (TX_PDO, 1, 0x6061_0008, 4),
        ] {
            assert_eq!(
                d.sdo_write(index, sub, value, len, true),
                Err(abort::READ_ONLY),
                "{index:#06x}:{sub}"
            );
        }
        assert_eq!(d.sdo_read(cia402::MAX_TORQUE, 0), Err(abort::NO_OBJECT));
        assert!(d.sdo_read(ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT).is_ok());
        // Velocity in 0.1 rpm of the motor: 1 rad/s at the joint is 20 rad/s at the motor.
        let l = Layout::of(&p).unwrap();
        let mut img = [0u8; 12];
        d.latch_inputs(0.1, 1.0, 0.0, &mut img);
        let i = delta_ethercat_io::pdo::Inputs::unpack(&l, &img).unwrap();
        let rpm_tenths = (20.0 * 60.0 / std::f64::consts::TAU * 10.0_f64).round() as i32;
        assert_eq!(i.velocity, rpm_tenths);
        assert_eq!(i.mode_display, None);
    }

    fn map(d: &mut DriveApp, index: u16, entries: &[Entry]) {
        d.sdo_write(index, 0, 0, 1, true).unwrap();
        for (i, e) in entries.iter().enumerate() {
            d.sdo_write(index, i as u8 + 1, e.raw(), 4, true).unwrap();
        }
        d.sdo_write(index, 0, entries.len() as u32, 1, true)
            .unwrap();
    }

    #[test]
    fn the_auxiliary_encoder_is_0x60e4_01_read_by_sdo_and_mapped_into_the_txpdo() {
        use delta_config::ethercat_profile::{BELT_ENCODER, of_drive};
        let mut d = drive();
        assert_eq!(d.sdo_read(0x60E4, 0), Ok((1, 1)), "one additional encoder");
        assert_eq!(d.sdo_read(0x60E4, 1), Ok((0, 4)), "nothing wired: 0");
        assert_eq!(d.sdo_read(0x60E4, 2), Err(abort::NO_SUB_INDEX));
        assert_eq!(
            d.sdo_write(0x60E4, 1, 5, 4, true),
            Err(abort::READ_ONLY),
            "an input"
        );
        let p = of_drive(FLEXIBLE, true, &[]).unwrap();
        map(&mut d, RX_PDO, &p.outputs);
        map(&mut d, TX_PDO, &p.inputs);
        assert_eq!(d.input_len(), 19);
        assert_eq!(d.sdo_read(TX_PDO, 7), Ok((BELT_ENCODER.raw(), 4)));
        // Not into the RxPDO, and not at another length.
        d.sdo_write(RX_PDO, 0, 0, 1, true).unwrap();
        assert_eq!(
            d.sdo_write(RX_PDO, 1, BELT_ENCODER.raw(), 4, true),
            Err(abort::CANNOT_MAP)
        );
        assert_eq!(
            d.sdo_write(RX_PDO, 1, 0x60E4_0110, 4, true),
            Err(abort::CANNOT_MAP)
        );
        map(&mut d, RX_PDO, &p.outputs);
        // The count crosses the INT32's top and the u32's as the wrapping counter it is.
        let l = Layout::of(&p).unwrap();
        for count in [25u32, i32::MAX as u32 + 3, u32::MAX] {
            d.set_additional_position(count);
            let mut img = [0u8; 19];
            d.latch_inputs(0.1, 0.0, 0.0, &mut img);
            let i = delta_ethercat_io::pdo::Inputs::unpack(&l, &img).unwrap();
            assert_eq!(i.belt_count, Some(count));
            assert_eq!(d.sdo_read(0x60E4, 1), Ok((count, 4)));
        }
    }

    #[test]
    fn mapping_is_written_by_sdo_in_pre_op_only() {
        let mut d = drive();
        assert_eq!(d.output_len(), 2);
        assert_eq!(d.input_len(), 6);
        let p = flexible();
        map(&mut d, RX_PDO, &p.outputs);
        map(&mut d, TX_PDO, &p.inputs);
        assert_eq!(d.output_len(), p.bytes(true));
        assert_eq!(d.input_len(), p.bytes(false));
        assert_eq!(d.sdo_read(TX_PDO, 3), Ok((p.inputs[2].raw(), 4)));
        assert_eq!(d.sdo_write(RX_PDO, 0, 0, 1, false), Err(abort::WRONG_STATE));
        // Entries only while sub 0 is 0, and only mappable objects of the right length.
        assert_eq!(
            d.sdo_write(RX_PDO, 1, 0x6040_0010, 4, true),
            Err(abort::SUB_INDEX_NOT_WRITABLE_NOW)
        );
        d.sdo_write(RX_PDO, 0, 0, 1, true).unwrap();
        assert_eq!(
            d.sdo_write(RX_PDO, 1, 0x6041_0010, 4, true),
            Err(abort::CANNOT_MAP)
        );
        assert_eq!(
            d.sdo_write(RX_PDO, 1, 0x6040_0020, 4, true),
            Err(abort::CANNOT_MAP)
        );
        assert_eq!(d.sdo_read(0x2000, 0), Err(abort::NO_OBJECT));
        assert_eq!(d.sdo_read(0x1018, 1), Ok((0x0de1, 4)));
    }

    #[test]
    fn the_sync_error_counter_limit_is_object_0x10f1_02_written_in_pre_op() {
        let mut d = drive();
        let limit = (ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT);
        assert_eq!(d.sdo_read(limit.0, limit.1), Ok((4, 2)), "as shipped");
        assert_eq!(d.sdo_read(ERROR_SETTINGS, 0), Ok((2, 1)));
        d.sdo_write(limit.0, limit.1, 1500, 2, true).unwrap();
        assert_eq!(d.sdo_read(limit.0, limit.1), Ok((1500, 2)));
        assert_eq!(d.sync_error_limit(), 1500);
        for (value, len, pre_op, code) in [
            (40, 2, false, abort::WRONG_STATE),
            (40, 4, true, abort::LENGTH_TOO_HIGH),
            (0, 2, true, abort::VALUE_TOO_LOW),
        ] {
            assert_eq!(
                d.sdo_write(limit.0, limit.1, value, len, pre_op),
                Err(code),
                "{value} in {len} bytes, PRE-OP {pre_op}"
            );
        }
        assert_eq!(
            d.sync_error_limit(),
            1500,
            "a refused write changes nothing"
        );
        assert_eq!(
            d.sdo_write(ERROR_SETTINGS, 0, 3, 1, true),
            Err(abort::READ_ONLY)
        );
        assert_eq!(d.sdo_read(ERROR_SETTINGS, 3), Err(abort::NO_SUB_INDEX));
    }

    #[test]
    fn enabled_in_cst_the_target_torque_comes_out_in_joint_units() {
        let mut d = drive();
        let p = flexible();
        let l = Layout::of(&p).unwrap();
        map(&mut d, RX_PDO, &p.outputs);
        map(&mut d, TX_PDO, &p.inputs);
        let mut seq = cia402::Sequencer::new();
        let mut torque = None;
        for _ in 0..8 {
            let cw = seq.controlword(Some(d.state()), cia402::Goal::Enable);
            let out = delta_ethercat_io::pdo::Outputs {
                controlword: cw,
                mode: cia402::MODE_CST,
                target_torque: 250,
            };
            let mut img = [0u8; 5];
            out.pack(&l, &mut img).unwrap();
            torque = d.take_outputs(&img, true);
        }
        // 250 ‰ of 2 N·m at the motor, times gear 20.
        assert_eq!(torque, Some(10.0));
        let mut img = [0u8; 15];
        d.latch_inputs(0.5, -1.0, 10.0, &mut img);
        let i = delta_ethercat_io::pdo::Inputs::unpack(&l, &img).unwrap();
        assert_eq!(
            State::from_statusword(i.statusword),
            Some(State::OperationEnabled)
        );
        assert_eq!(i.torque, 250);
        assert_eq!(i.mode_display, Some(cia402::MODE_CST));
        // Leaving OP switches the drive off.
        assert_eq!(d.take_outputs(&[0; 5], false), None);
        assert_eq!(d.state(), State::SwitchOnDisabled);
        d.fault(0x7500);
        d.latch_inputs(0.5, 0.0, 0.0, &mut img);
        let i = delta_ethercat_io::pdo::Inputs::unpack(&l, &img).unwrap();
        assert_eq!(State::from_statusword(i.statusword), Some(State::Fault));
        assert_eq!(i.error_code, Some(0x7500));
    }
}
