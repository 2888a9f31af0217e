//! The application of one emulated drive: its CoE object dictionary (identity, PDO mapping and
//! assignment, the CiA 402 objects), the drive-side 402 state machine, and the process data
//! through whatever mapping the MainDevice wrote.

use delta_config::DriveEntry;
use delta_ethercat_io::cia402::{self, DriveStateMachine, State};
use delta_ethercat_io::dc::{ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT};
use delta_ethercat_io::pdo::{Entry, RX_PDO, SM2_ASSIGN, SM3_ASSIGN, TX_PDO};
use delta_ethercat_io::units::Scaling;

/// CoE SDO abort codes (ETG.1000.6 Table 41) the emulator answers with.
pub mod abort {
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    pub const READ_ONLY: u32 = 0x0601_0002;
    pub const SUB_INDEX_NOT_WRITABLE_NOW: u32 = 0x0601_0003;
    pub const NO_OBJECT: u32 = 0x0602_0000;
    pub const CANNOT_MAP: u32 = 0x0604_0041;
    pub const LENGTH_MISMATCH: u32 = 0x0607_0010;
    pub const NO_SUB_INDEX: u32 = 0x0609_0011;
    pub const VALUE_RANGE: u32 = 0x0609_0030;
    pub const VALUE_TOO_HIGH: u32 = 0x0609_0031;
    pub const VALUE_TOO_LOW: u32 = 0x0609_0032;
    pub const WRONG_STATE: u32 = 0x0800_0022;
}

/// CiA 402 device type (0x1000): servo drive profile 402.
pub const DEVICE_TYPE: u32 = 0x0002_0192;
/// Mapping entries a PDO holds.
pub const MAX_MAPPING: usize = 8;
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
    /// 0x10F1:02: past this the sync error counter faults the drive.
    sync_error_limit: u16,
    /// The largest 0x10F1:02 this drive takes, and what it does with a larger one.
    sync_error_limit_ceiling: Option<(u16, OverCeiling)>,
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
    /// A powered-on drive with its sync error counter limit as shipped, `sync_error_limit`.
    /// Its default mapping is deliberately not the one delta-ethercat-io needs (controlword
    /// only; statusword and position), so a MainDevice that forgets to map after a power cycle
    /// gets the wrong process image.
    pub fn new(entry: DriveEntry, serial: u32, sync_error_limit: u16) -> Self {
        Self {
            entry,
            scaling: Scaling::new(&entry),
            serial,
            machine: DriveStateMachine::new(),
            rx: Mapping::of(&[Entry::new(cia402::CONTROLWORD, 0, 16)]),
            tx: Mapping::of(&[
                Entry::new(cia402::STATUSWORD, 0, 16),
                Entry::new(cia402::POSITION_ACTUAL, 0, 32),
            ]),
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
            position: entry.zero_offset_counts as i32,
            velocity: 0,
            torque_actual: 0,
            error_code: 0,
            sync_error_limit,
            sync_error_limit_ceiling: None,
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
    pub fn fault(&mut self, code: u16) {
        self.machine.fault();
        self.error_code = code;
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

    fn object_len(index: u16) -> Option<usize> {
        use cia402::*;
        Some(match index {
            CONTROLWORD | STATUSWORD | TARGET_TORQUE | TORQUE_ACTUAL | ERROR_CODE => 2,
            MODES_OF_OPERATION | MODES_OF_OPERATION_DISPLAY => 1,
            POSITION_ACTUAL | VELOCITY_ACTUAL | MOTOR_RATED_TORQUE => 4,
            _ => return None,
        })
    }

    fn rx_mappable(index: u16) -> bool {
        use cia402::*;
        matches!(index, CONTROLWORD | MODES_OF_OPERATION | TARGET_TORQUE)
    }

    fn tx_mappable(index: u16) -> bool {
        use cia402::*;
        matches!(
            index,
            STATUSWORD
                | MODES_OF_OPERATION_DISPLAY
                | POSITION_ACTUAL
                | VELOCITY_ACTUAL
                | TORQUE_ACTUAL
                | ERROR_CODE
        )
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

    /// SDO upload: the value and its length in bytes (1, 2 or 4), or an abort code.
    pub fn sdo_read(&self, index: u16, sub: u8) -> Result<(u32, usize), u32> {
        let sub_of = |n: u8, max: usize| -> Result<usize, u32> {
            if usize::from(n) <= max {
                Ok(usize::from(n))
            } else {
                Err(abort::NO_SUB_INDEX)
            }
        };
        match index {
            0x1000 if sub == 0 => Ok((DEVICE_TYPE, 4)),
            0x1018 => match sub {
                0 => Ok((4, 1)),
                1 => Ok((self.entry.vendor_id, 4)),
                2 => Ok((self.entry.product_id, 4)),
                3 => Ok((1, 4)),
                4 => Ok((self.serial, 4)),
                _ => Err(abort::NO_SUB_INDEX),
            },
            0x1C00 => match sub_of(sub, 4)? {
                0 => Ok((4, 1)),
                n => Ok((n as u32, 1)),
            },
            // The local error reaction (sub-index 1) is the drive's own: 0.
            ERROR_SETTINGS => match sub {
                0 => Ok((u32::from(SYNC_ERROR_COUNTER_LIMIT), 1)),
                1 => Ok((0, 4)),
                SYNC_ERROR_COUNTER_LIMIT => Ok((u32::from(self.sync_error_limit), 2)),
                _ => Err(abort::NO_SUB_INDEX),
            },
            RX_PDO | TX_PDO => {
                let m = if index == RX_PDO { &self.rx } else { &self.tx };
                match sub_of(sub, MAX_MAPPING)? {
                    0 => Ok((u32::from(m.count), 1)),
                    n => Ok((m.entries[n - 1], 4)),
                }
            }
            SM2_ASSIGN | SM3_ASSIGN => {
                let a = if index == SM2_ASSIGN {
                    &self.rx_assign
                } else {
                    &self.tx_assign
                };
                match sub_of(sub, 1)? {
                    0 => Ok((u32::from(a.count), 1)),
                    _ => Ok((u32::from(a.pdo), 2)),
                }
            }
            _ => match Self::object_len(index) {
                Some(len) if sub == 0 => Ok((self.value_402(index), len)),
                Some(_) => Err(abort::NO_SUB_INDEX),
                None => Err(abort::NO_OBJECT),
            },
        }
    }

    /// SDO download of `len` bytes; `pre_op`: the EtherCAT state is PRE-OP (mapping objects are
    /// writable only there).
    pub fn sdo_write(
        &mut self,
        index: u16,
        sub: u8,
        value: u32,
        len: usize,
        pre_op: bool,
    ) -> Result<(), u32> {
        match index {
            RX_PDO | TX_PDO => {
                if !pre_op {
                    return Err(abort::WRONG_STATE);
                }
                let rx = index == RX_PDO;
                let m = if rx { &mut self.rx } else { &mut self.tx };
                match usize::from(sub) {
                    0 => {
                        if value as usize > MAX_MAPPING {
                            return Err(abort::VALUE_TOO_HIGH);
                        }
                        m.count = value as u8;
                        Ok(())
                    }
                    n if n <= MAX_MAPPING => {
                        if m.count != 0 {
                            return Err(abort::SUB_INDEX_NOT_WRITABLE_NOW);
                        }
                        if len != 4 {
                            return Err(abort::LENGTH_MISMATCH);
                        }
                        let e = Entry::from_raw(value);
                        let mappable = if rx {
                            Self::rx_mappable(e.index)
                        } else {
                            Self::tx_mappable(e.index)
                        };
                        let fits =
                            Self::object_len(e.index).map(|l| l * 8) == Some(usize::from(e.bits));
                        if !mappable || e.sub_index != 0 || !fits {
                            return Err(abort::CANNOT_MAP);
                        }
                        m.entries[n - 1] = value;
                        Ok(())
                    }
                    _ => Err(abort::NO_SUB_INDEX),
                }
            }
            SM2_ASSIGN | SM3_ASSIGN => {
                if !pre_op {
                    return Err(abort::WRONG_STATE);
                }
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
                    1 if a.count != 0 => Err(abort::SUB_INDEX_NOT_WRITABLE_NOW),
                    1 if value == u32::from(pdo) => {
                        a.pdo = pdo;
                        Ok(())
                    }
                    1 => Err(abort::VALUE_RANGE),
                    _ => Err(abort::NO_SUB_INDEX),
                }
            }
            cia402::CONTROLWORD if sub == 0 => {
                self.controlword = value as u16;
                Ok(())
            }
            cia402::MODES_OF_OPERATION if sub == 0 => {
                self.mode = value as u8 as i8;
                Ok(())
            }
            cia402::TARGET_TORQUE if sub == 0 => {
                self.target_torque = value as u16 as i16;
                Ok(())
            }
            ERROR_SETTINGS => match sub {
                SYNC_ERROR_COUNTER_LIMIT if !pre_op => Err(abort::WRONG_STATE),
                SYNC_ERROR_COUNTER_LIMIT if len != 2 => Err(abort::LENGTH_MISMATCH),
                SYNC_ERROR_COUNTER_LIMIT if value == 0 => Err(abort::VALUE_TOO_LOW),
                SYNC_ERROR_COUNTER_LIMIT => match self.sync_error_limit_ceiling {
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
                },
                0 | 1 => Err(abort::READ_ONLY),
                _ => Err(abort::NO_SUB_INDEX),
            },
            0x1000 | 0x1018 | 0x1C00 => Err(abort::READ_ONLY),
            _ => match Self::object_len(index) {
                Some(_) if sub == 0 => Err(abort::READ_ONLY),
                Some(_) => Err(abort::NO_SUB_INDEX),
                None => Err(abort::NO_OBJECT),
            },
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
        (state.is_enabled() && self.mode == cia402::MODE_CST)
            .then(|| self.scaling.torque_nm(self.target_torque))
    }

    /// Latches the shaft's state into the input objects and writes the sync manager 3 image.
    /// A position beyond the INT32 counts is a drive fault.
    pub fn latch_inputs(&mut self, q: f64, qdot: f64, applied_nm: f64, image: &mut [u8]) {
        match self.scaling.position_counts(q) {
            Ok(c) => self.position = c,
            Err(_) => self.fault(ERROR_PLANT),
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
            out.copy_from_slice(&self.value_402(e.index).to_le_bytes()[..n]);
            at += n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::EthercatSection;
    use delta_ethercat_io::pdo::{INPUT_ENTRIES, INPUT_LEN, OUTPUT_ENTRIES, OUTPUT_LEN};

    fn drive() -> DriveApp {
        DriveApp::new(
            EthercatSection::shipped().drives[0],
            1,
            crate::dc::SYNC_ERROR_LIMIT,
        )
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
    fn mapping_is_written_by_sdo_in_pre_op_only() {
        let mut d = drive();
        assert_eq!(d.output_len(), 2);
        assert_eq!(d.input_len(), 6);
        map(&mut d, RX_PDO, &OUTPUT_ENTRIES);
        map(&mut d, TX_PDO, &INPUT_ENTRIES);
        assert_eq!(d.output_len(), OUTPUT_LEN);
        assert_eq!(d.input_len(), INPUT_LEN);
        assert_eq!(d.sdo_read(TX_PDO, 3), Ok((INPUT_ENTRIES[2].raw(), 4)));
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
            (40, 4, true, abort::LENGTH_MISMATCH),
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
        map(&mut d, RX_PDO, &OUTPUT_ENTRIES);
        map(&mut d, TX_PDO, &INPUT_ENTRIES);
        let mut seq = cia402::Sequencer::new();
        let mut torque = None;
        for _ in 0..8 {
            let cw = seq.controlword(Some(d.state()), cia402::Goal::Enable);
            let out = delta_ethercat_io::pdo::Outputs {
                controlword: cw,
                mode: cia402::MODE_CST,
                target_torque: 250,
            };
            let mut img = [0u8; OUTPUT_LEN];
            out.pack(&mut img).unwrap();
            torque = d.take_outputs(&img, true);
        }
        // 250 ‰ of 2 N·m at the motor, times gear 20.
        assert_eq!(torque, Some(10.0));
        let mut img = [0u8; INPUT_LEN];
        d.latch_inputs(0.5, -1.0, 10.0, &mut img);
        let i = delta_ethercat_io::pdo::Inputs::unpack(&img).unwrap();
        assert_eq!(
            State::from_statusword(i.statusword),
            Some(State::OperationEnabled)
        );
        assert_eq!(i.torque, 250);
        assert_eq!(i.mode_display, cia402::MODE_CST);
        // Leaving OP switches the drive off.
        assert_eq!(d.take_outputs(&[0; OUTPUT_LEN], false), None);
        assert_eq!(d.state(), State::SwitchOnDisabled);
        d.fault(0x7500);
        d.latch_inputs(0.5, 0.0, 0.0, &mut img);
        let i = delta_ethercat_io::pdo::Inputs::unpack(&img).unwrap();
        assert_eq!(State::from_statusword(i.statusword), Some(State::Fault));
        assert_eq!(i.error_code, 0x7500);
    }
}
