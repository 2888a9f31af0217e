//! CoE SDO abort codes (ETG.1000.6 Table 41, CiA 301 §7.2.4.3.17) and what each means, once:
//! the emulator answers with them, `delta-ethercat-io` names them in its errors.

pub const TOGGLE_BIT: u32 = 0x0503_0000;
pub const TIMEOUT: u32 = 0x0504_0000;
pub const INVALID_COMMAND: u32 = 0x0504_0001;
pub const OUT_OF_MEMORY: u32 = 0x0504_0005;
pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
pub const WRITE_ONLY: u32 = 0x0601_0001;
pub const READ_ONLY: u32 = 0x0601_0002;
pub const SUB_INDEX_NOT_WRITABLE_NOW: u32 = 0x0601_0003;
pub const NO_COMPLETE_ACCESS: u32 = 0x0601_0004;
pub const OBJECT_TOO_LONG: u32 = 0x0601_0005;
pub const MAPPED_TO_RX_PDO: u32 = 0x0601_0006;
pub const NO_OBJECT: u32 = 0x0602_0000;
pub const CANNOT_MAP: u32 = 0x0604_0041;
pub const PDO_TOO_LONG: u32 = 0x0604_0042;
pub const INCOMPATIBLE: u32 = 0x0604_0043;
pub const INTERNAL_INCOMPATIBILITY: u32 = 0x0604_0047;
pub const HARDWARE: u32 = 0x0606_0000;
pub const LENGTH_MISMATCH: u32 = 0x0607_0010;
pub const LENGTH_TOO_HIGH: u32 = 0x0607_0012;
pub const LENGTH_TOO_LOW: u32 = 0x0607_0013;
pub const NO_SUB_INDEX: u32 = 0x0609_0011;
pub const VALUE_RANGE: u32 = 0x0609_0030;
pub const VALUE_TOO_HIGH: u32 = 0x0609_0031;
pub const VALUE_TOO_LOW: u32 = 0x0609_0032;
pub const MAX_BELOW_MIN: u32 = 0x0609_0036;
pub const GENERAL: u32 = 0x0800_0000;
pub const CANNOT_STORE: u32 = 0x0800_0020;
pub const LOCAL_CONTROL: u32 = 0x0800_0021;
pub const WRONG_STATE: u32 = 0x0800_0022;
pub const NO_DICTIONARY: u32 = 0x0800_0023;

/// What abort code `code` means (CiA 301's wording, shortened).
pub fn meaning(code: u32) -> &'static str {
    match code {
        TOGGLE_BIT => "toggle bit not alternated",
        TIMEOUT => "SDO protocol timed out",
        INVALID_COMMAND => "command specifier not valid or unknown",
        OUT_OF_MEMORY => "out of memory",
        UNSUPPORTED_ACCESS => "unsupported access to the object",
        WRITE_ONLY => "the object is write-only: it cannot be read",
        READ_ONLY => "the object is read-only: it cannot be written",
        SUB_INDEX_NOT_WRITABLE_NOW => "sub-index 0 must be 0 before the entries are written",
        NO_COMPLETE_ACCESS => "complete access is not supported",
        OBJECT_TOO_LONG => "the object is longer than the mailbox",
        MAPPED_TO_RX_PDO => "the object is mapped to the RxPDO: no SDO download",
        NO_OBJECT => "the object does not exist in the drive's object dictionary",
        CANNOT_MAP => "the object cannot be mapped into the PDO",
        PDO_TOO_LONG => "the mapped objects would exceed the PDO length",
        INCOMPATIBLE => "general parameter incompatibility",
        INTERNAL_INCOMPATIBILITY => "general internal incompatibility in the device",
        HARDWARE => "access failed due to a hardware error",
        LENGTH_MISMATCH => "data type does not match: length of the value does not match",
        LENGTH_TOO_HIGH => "data type does not match: the value is too long",
        LENGTH_TOO_LOW => "data type does not match: the value is too short",
        NO_SUB_INDEX => "the sub-index does not exist",
        VALUE_RANGE => "the value is out of the parameter's range",
        VALUE_TOO_HIGH => "the value is too high",
        VALUE_TOO_LOW => "the value is too low",
        MAX_BELOW_MIN => "the maximum value is less than the minimum value",
        GENERAL => "general error",
        CANNOT_STORE => "the data cannot be transferred or stored to the application",
        LOCAL_CONTROL => "the data cannot be stored because of local control",
        WRONG_STATE => "not in this state: the data cannot be stored in the present EtherCAT state",
        NO_DICTIONARY => "no object dictionary is present",
        _ => "an abort code CiA 301 does not define (see the drive's manual)",
    }
}
