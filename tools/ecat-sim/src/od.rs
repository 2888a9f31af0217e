//! The object dictionary of the emulated drive, once: which objects and sub-indices exist, their
//! names, data types, access and PDO mapping. The drive application ([`crate::drive`]) answers
//! SDOs through it (missing object or sub-index, read-only, length and state checks are made
//! here before a value is touched), the SDO information service lists it, and the ESI file
//! ([`crate::esi`]) is written from it.

use delta_ethercat_io::cia402;
use delta_ethercat_io::dc::{ERROR_SETTINGS, SYNC_ERROR_COUNTER_LIMIT};
use delta_ethercat_io::pdo::{RX_PDO, SM2_ASSIGN, SM3_ASSIGN, TX_PDO};

/// CoE SDO abort codes (ETG.1000.6 Table 41), as `delta-ethercat-io` names them.
pub use delta_ethercat_io::sdo_abort as abort;

/// The device name: SII string 1, object 0x1008, the ESI's `Type` and `Name`.
pub const DEVICE_NAME: &str = "DELTA-ECAT-DRIVE";

/// CoE data types (ETG.1000.6 Table 63).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    Bool,
    Int8,
    Int16,
    Int32,
    Uint8,
    Uint16,
    Uint32,
    /// A VISIBLE_STRING of this many bytes.
    String(u16),
}

impl DataType {
    /// The data type index of ETG.1000.6 Table 63.
    pub fn code(self) -> u16 {
        match self {
            DataType::Bool => 0x0001,
            DataType::Int8 => 0x0002,
            DataType::Int16 => 0x0003,
            DataType::Int32 => 0x0004,
            DataType::Uint8 => 0x0005,
            DataType::Uint16 => 0x0006,
            DataType::Uint32 => 0x0007,
            DataType::String(_) => 0x0009,
        }
    }

    pub fn bits(self) -> u16 {
        match self {
            DataType::Bool => 1,
            DataType::Int8 | DataType::Uint8 => 8,
            DataType::Int16 | DataType::Uint16 => 16,
            DataType::Int32 | DataType::Uint32 => 32,
            DataType::String(n) => 8 * n,
        }
    }

    /// Bytes an SDO of this type carries.
    pub fn bytes(self) -> usize {
        usize::from(self.bits()).div_ceil(8)
    }

    /// The name ETG.2000 uses in an ESI file.
    pub fn esi_name(self) -> String {
        match self {
            DataType::Bool => "BOOL".into(),
            DataType::Int8 => "SINT".into(),
            DataType::Int16 => "INT".into(),
            DataType::Int32 => "DINT".into(),
            DataType::Uint8 => "USINT".into(),
            DataType::Uint16 => "UINT".into(),
            DataType::Uint32 => "UDINT".into(),
            DataType::String(n) => format!("STRING({n})"),
        }
    }
}

/// Who may write a sub-index, and when.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    /// Writable in PRE-OP, SAFE-OP and OP.
    ReadWrite,
    /// Writable in PRE-OP only (the configuration of the process data and its supervision).
    ReadWritePreOp,
}

/// Whether a sub-index can be mapped into a PDO, and into which direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pdo {
    No,
    /// Into the RxPDO (outputs, MainDevice → drive).
    Rx,
    /// Into the TxPDO (inputs, drive → MainDevice).
    Tx,
}

/// Object codes (ETG.1000.6 Table 62).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectCode {
    Var = 7,
    Array = 8,
    Record = 9,
}

/// One sub-index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sub {
    pub sub: u8,
    pub name: &'static str,
    pub data_type: DataType,
    pub access: Access,
    pub pdo: Pdo,
}

/// One object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Object {
    pub index: u16,
    pub name: &'static str,
    pub code: ObjectCode,
    pub subs: &'static [Sub],
}

impl Object {
    pub fn sub(&self, sub: u8) -> Option<&'static Sub> {
        self.subs.iter().find(|s| s.sub == sub)
    }
}

const fn sub(sub: u8, name: &'static str, data_type: DataType, access: Access) -> Sub {
    Sub {
        sub,
        name,
        data_type,
        access,
        pdo: Pdo::No,
    }
}

/// A VAR object: its one sub-index 0 carries the object's name and type.
macro_rules! var {
    ($index:expr, $name:expr, $ty:expr, $access:expr, $pdo:expr $(,)?) => {
        Object {
            index: $index,
            name: $name,
            code: ObjectCode::Var,
            subs: &[Sub {
                sub: 0,
                name: $name,
                data_type: $ty,
                access: $access,
                pdo: $pdo,
            }],
        }
    };
}

use Access::*;
use DataType::{Bool, Int8, Int16, Int32, Uint8, Uint16, Uint32};

/// Mapping entries a PDO mapping object holds.
pub const MAX_MAPPING: u8 = 8;

const MAPPING: &[Sub] = &[
    sub(0, "Number of entries", Uint8, ReadWritePreOp),
    sub(1, "Entry 1", Uint32, ReadWritePreOp),
    sub(2, "Entry 2", Uint32, ReadWritePreOp),
    sub(3, "Entry 3", Uint32, ReadWritePreOp),
    sub(4, "Entry 4", Uint32, ReadWritePreOp),
    sub(5, "Entry 5", Uint32, ReadWritePreOp),
    sub(6, "Entry 6", Uint32, ReadWritePreOp),
    sub(7, "Entry 7", Uint32, ReadWritePreOp),
    sub(8, "Entry 8", Uint32, ReadWritePreOp),
];

const ASSIGN: &[Sub] = &[
    sub(0, "Number of assigned PDOs", Uint8, ReadWritePreOp),
    sub(1, "PDO 1", Uint16, ReadWritePreOp),
];

/// 0x1C32/0x1C33, the sync manager parameters of ETG.1020 §21.2 (the sub-indices a drive with
/// free run and DC SYNC0 fills).
const SM_PARAMETER: &[Sub] = &[
    sub(0, "Number of entries", Uint8, ReadOnly),
    sub(1, "Sync mode", Uint16, ReadOnly),
    sub(2, "Cycle time", Uint32, ReadOnly),
    sub(3, "Shift time", Uint32, ReadOnly),
    sub(4, "Sync modes supported", Uint16, ReadOnly),
    sub(5, "Minimum cycle time", Uint32, ReadOnly),
    sub(6, "Calc and copy time", Uint32, ReadOnly),
    sub(9, "Delay time", Uint32, ReadOnly),
    sub(11, "SM event missed counter", Uint16, ReadOnly),
    sub(12, "Cycle time too small counter", Uint16, ReadOnly),
    sub(32, "Sync error", Bool, ReadOnly),
];

/// Sub-indices of the sync manager parameter objects.
pub mod sm_parameter {
    pub const SYNC_MODE: u8 = 1;
    pub const CYCLE_TIME: u8 = 2;
    pub const SHIFT_TIME: u8 = 3;
    pub const SYNC_MODES_SUPPORTED: u8 = 4;
    pub const MINIMUM_CYCLE_TIME: u8 = 5;
    pub const CALC_AND_COPY_TIME: u8 = 6;
    pub const DELAY_TIME: u8 = 9;
    pub const SM_EVENT_MISSED: u8 = 11;
    pub const CYCLE_TIME_TOO_SMALL: u8 = 12;
    pub const SYNC_ERROR: u8 = 32;
}

pub const DEVICE_TYPE: u16 = 0x1000;
pub const ERROR_REGISTER: u16 = 0x1001;
pub const MANUFACTURER_DEVICE_NAME: u16 = 0x1008;
pub const IDENTITY: u16 = 0x1018;
pub const SM_COMMUNICATION_TYPE: u16 = 0x1C00;
pub const SM_OUTPUT_PARAMETER: u16 = 0x1C32;
pub const SM_INPUT_PARAMETER: u16 = 0x1C33;
pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;
pub const QUICK_STOP_OPTION: u16 = 0x605A;
pub const MAX_TORQUE: u16 = cia402::MAX_TORQUE;
pub const SUPPORTED_DRIVE_MODES: u16 = 0x6502;
/// CiA 402 additional position actual value: sub-index 1 is the auxiliary encoder input (a
/// belt encoder wired to the drive).
pub const ADDITIONAL_POSITION_ACTUAL: u16 =
    delta_config::ethercat_profile::object::ADDITIONAL_POSITION_ACTUAL;

/// Every object the drive has, by index.
pub static DICTIONARY: &[Object] = &[
    var!(DEVICE_TYPE, "Device type", Uint32, ReadOnly, Pdo::No),
    var!(ERROR_REGISTER, "Error register", Uint8, ReadOnly, Pdo::No),
    var!(
        MANUFACTURER_DEVICE_NAME,
        "Manufacturer device name",
        DataType::String(DEVICE_NAME.len() as u16),
        ReadOnly,
        Pdo::No,
    ),
    Object {
        index: IDENTITY,
        name: "Identity",
        code: ObjectCode::Record,
        subs: &[
            sub(0, "Number of entries", Uint8, ReadOnly),
            sub(1, "Vendor ID", Uint32, ReadOnly),
            sub(2, "Product code", Uint32, ReadOnly),
            sub(3, "Revision", Uint32, ReadOnly),
            sub(4, "Serial number", Uint32, ReadOnly),
        ],
    },
    Object {
        index: ERROR_SETTINGS,
        name: "Error settings",
        code: ObjectCode::Record,
        subs: &[
            sub(0, "Number of entries", Uint8, ReadOnly),
            sub(1, "Local error reaction", Uint32, ReadOnly),
            sub(
                SYNC_ERROR_COUNTER_LIMIT,
                "Sync error counter limit",
                Uint16,
                ReadWritePreOp,
            ),
        ],
    },
    Object {
        index: RX_PDO,
        name: "RxPDO mapping",
        code: ObjectCode::Record,
        subs: MAPPING,
    },
    Object {
        index: TX_PDO,
        name: "TxPDO mapping",
        code: ObjectCode::Record,
        subs: MAPPING,
    },
    Object {
        index: SM_COMMUNICATION_TYPE,
        name: "Sync manager communication type",
        code: ObjectCode::Array,
        subs: &[
            sub(0, "Number of sync managers", Uint8, ReadOnly),
            sub(1, "SM 0", Uint8, ReadOnly),
            sub(2, "SM 1", Uint8, ReadOnly),
            sub(3, "SM 2", Uint8, ReadOnly),
            sub(4, "SM 3", Uint8, ReadOnly),
        ],
    },
    Object {
        index: SM2_ASSIGN,
        name: "RxPDO assign",
        code: ObjectCode::Array,
        subs: ASSIGN,
    },
    Object {
        index: SM3_ASSIGN,
        name: "TxPDO assign",
        code: ObjectCode::Array,
        subs: ASSIGN,
    },
    Object {
        index: SM_OUTPUT_PARAMETER,
        name: "SM output parameter",
        code: ObjectCode::Record,
        subs: SM_PARAMETER,
    },
    Object {
        index: SM_INPUT_PARAMETER,
        name: "SM input parameter",
        code: ObjectCode::Record,
        subs: SM_PARAMETER,
    },
    var!(
        ABORT_CONNECTION_OPTION,
        "Abort connection option code",
        Int16,
        ReadWrite,
        Pdo::No,
    ),
    var!(cia402::ERROR_CODE, "Error code", Uint16, ReadOnly, Pdo::Tx,),
    var!(
        cia402::CONTROLWORD,
        "Controlword",
        Uint16,
        ReadWrite,
        Pdo::Rx
    ),
    var!(cia402::STATUSWORD, "Statusword", Uint16, ReadOnly, Pdo::Tx),
    var!(
        QUICK_STOP_OPTION,
        "Quick stop option code",
        Int16,
        ReadOnly,
        Pdo::No,
    ),
    var!(
        cia402::MODES_OF_OPERATION,
        "Modes of operation",
        Int8,
        ReadWrite,
        Pdo::Rx,
    ),
    var!(
        cia402::MODES_OF_OPERATION_DISPLAY,
        "Modes of operation display",
        Int8,
        ReadOnly,
        Pdo::Tx,
    ),
    var!(
        cia402::POSITION_ACTUAL,
        "Position actual value",
        Int32,
        ReadOnly,
        Pdo::Tx,
    ),
    var!(
        cia402::VELOCITY_ACTUAL,
        "Velocity actual value",
        Int32,
        ReadOnly,
        Pdo::Tx,
    ),
    var!(
        cia402::TARGET_TORQUE,
        "Target torque",
        Int16,
        ReadWrite,
        Pdo::Rx,
    ),
    var!(MAX_TORQUE, "Max torque", Uint16, ReadWrite, Pdo::No),
    var!(
        cia402::MOTOR_RATED_TORQUE,
        "Motor rated torque",
        Uint32,
        ReadOnly,
        Pdo::No,
    ),
    var!(
        cia402::TORQUE_ACTUAL,
        "Torque actual value",
        Int16,
        ReadOnly,
        Pdo::Tx,
    ),
    Object {
        index: ADDITIONAL_POSITION_ACTUAL,
        name: "Additional position actual value",
        code: ObjectCode::Array,
        subs: &[
            sub(0, "Number of entries", Uint8, ReadOnly),
            Sub {
                sub: delta_config::ethercat_profile::object::ADDITIONAL_POSITION_ACTUAL_1,
                name: "Additional position actual value 1",
                data_type: Int32,
                access: ReadOnly,
                pdo: Pdo::Tx,
            },
        ],
    },
    var!(
        SUPPORTED_DRIVE_MODES,
        "Supported drive modes",
        Uint32,
        ReadOnly,
        Pdo::No,
    ),
];

/// The object at `index`.
pub fn object(index: u16) -> Option<&'static Object> {
    DICTIONARY.iter().find(|o| o.index == index)
}

/// The sub-index `sub` of object `index`, or the abort code of its absence.
pub fn entry(index: u16, sub: u8) -> Result<&'static Sub, u32> {
    object(index)
        .ok_or(abort::NO_OBJECT)?
        .sub(sub)
        .ok_or(abort::NO_SUB_INDEX)
}

/// The checks of an SDO download of `len` bytes before its value is looked at: the sub-index
/// exists, is writable, in this state (`pre_op`: the EtherCAT state is PRE-OP), and `len` is
/// its type's length.
pub fn check_download(index: u16, sub: u8, len: usize, pre_op: bool) -> Result<&'static Sub, u32> {
    let e = entry(index, sub)?;
    match e.access {
        ReadOnly => return Err(abort::READ_ONLY),
        ReadWritePreOp if !pre_op => return Err(abort::WRONG_STATE),
        _ => {}
    }
    let want = e.data_type.bytes();
    if len > want {
        Err(abort::LENGTH_TOO_HIGH)
    } else if len < want {
        Err(abort::LENGTH_TOO_LOW)
    } else {
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dictionary_is_sorted_and_every_object_has_its_sub_index_0() {
        for w in DICTIONARY.windows(2) {
            assert!(
                w[0].index < w[1].index,
                "{:#06x} before {:#06x}",
                w[0].index,
                w[1].index
            );
        }
        for o in DICTIONARY {
            let s0 = o
                .sub(0)
                .unwrap_or_else(|| panic!("{:#06x} has no sub-index 0", o.index));
            if o.code != ObjectCode::Var {
                assert_eq!(
                    s0.data_type, Uint8,
                    "{:#06x}:00 is the entry count",
                    o.index
                );
            }
        }
    }

    #[test]
    fn downloads_are_checked_for_existence_access_state_and_length() {
        use cia402::*;
        assert_eq!(entry(0x2FFF, 0), Err(abort::NO_OBJECT));
        assert_eq!(entry(IDENTITY, 9), Err(abort::NO_SUB_INDEX));
        assert_eq!(
            check_download(STATUSWORD, 0, 2, true),
            Err(abort::READ_ONLY)
        );
        assert_eq!(
            check_download(SM2_ASSIGN, 0, 1, false),
            Err(abort::WRONG_STATE)
        );
        assert_eq!(
            check_download(MODES_OF_OPERATION, 0, 2, true),
            Err(abort::LENGTH_TOO_HIGH),
            "an 8-bit object refuses 2 bytes"
        );
        assert_eq!(
            check_download(CONTROLWORD, 0, 1, true),
            Err(abort::LENGTH_TOO_LOW)
        );
        assert!(check_download(MODES_OF_OPERATION, 0, 1, false).is_ok());
    }
}
