//! The process data of one drive: what is mapped (objects, sub-indices, bit lengths, in
//! order), the byte layout that mapping gives, and packing to and from the process image.
//!
//! Outputs (RxPDO 0x1600, sync manager 2): controlword 0x6040, mode 0x6060, target torque 0x6071.
//! Inputs (TxPDO 0x1A00, sync manager 3): statusword 0x6041, mode display 0x6061, position 0x6064,
//! velocity 0x606C, torque 0x6077, error code 0x603F (so a drive fault's code arrives with the
//! statusword, without SDO traffic while the drive faults). All little-endian, byte-aligned.

use crate::cia402::*;
use thiserror::Error;

/// RxPDO mapping object (outputs).
pub const RX_PDO: u16 = 0x1600;
/// TxPDO mapping object (inputs).
pub const TX_PDO: u16 = 0x1A00;
/// Sync manager 2 PDO assignment (outputs).
pub const SM2_ASSIGN: u16 = 0x1C12;
/// Sync manager 3 PDO assignment (inputs).
pub const SM3_ASSIGN: u16 = 0x1C13;

/// One mapping entry as written to 0x1600:n / 0x1A00:n: index, sub-index, bit length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Entry {
    pub index: u16,
    pub sub_index: u8,
    pub bits: u8,
}

impl Entry {
    pub const fn new(index: u16, sub_index: u8, bits: u8) -> Self {
        Self {
            index,
            sub_index,
            bits,
        }
    }

    /// The UNSIGNED32 of the mapping object: index << 16 | sub-index << 8 | bit length.
    pub const fn raw(self) -> u32 {
        (self.index as u32) << 16 | (self.sub_index as u32) << 8 | self.bits as u32
    }

    pub const fn from_raw(raw: u32) -> Self {
        Self {
            index: (raw >> 16) as u16,
            sub_index: (raw >> 8) as u8,
            bits: raw as u8,
        }
    }
}

/// The output mapping, in order.
pub const OUTPUT_ENTRIES: [Entry; 3] = [
    Entry::new(CONTROLWORD, 0, 16),
    Entry::new(MODES_OF_OPERATION, 0, 8),
    Entry::new(TARGET_TORQUE, 0, 16),
];

/// The input mapping, in order.
pub const INPUT_ENTRIES: [Entry; 6] = [
    Entry::new(STATUSWORD, 0, 16),
    Entry::new(MODES_OF_OPERATION_DISPLAY, 0, 8),
    Entry::new(POSITION_ACTUAL, 0, 32),
    Entry::new(VELOCITY_ACTUAL, 0, 32),
    Entry::new(TORQUE_ACTUAL, 0, 16),
    Entry::new(ERROR_CODE, 0, 16),
];

const fn bytes_of(entries: &[Entry]) -> usize {
    let mut bits = 0usize;
    let mut i = 0;
    while i < entries.len() {
        bits += entries[i].bits as usize;
        i += 1;
    }
    bits.div_ceil(8)
}

/// Output bytes per drive.
pub const OUTPUT_LEN: usize = bytes_of(&OUTPUT_ENTRIES);
/// Input bytes per drive.
pub const INPUT_LEN: usize = bytes_of(&INPUT_ENTRIES);

/// A process image of the wrong size (the mapping on the drive is not this one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("{what} process image is {len} bytes, the mapping needs {expected}")]
pub struct LayoutError {
    pub what: &'static str,
    pub len: usize,
    pub expected: usize,
}

/// MainDevice → drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Outputs {
    pub controlword: u16,
    pub mode: i8,
    pub target_torque: i16,
}

/// Drive → MainDevice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Inputs {
    pub statusword: u16,
    pub mode_display: i8,
    pub position: i32,
    pub velocity: i32,
    pub torque: i16,
    pub error_code: u16,
}

fn check(what: &'static str, len: usize, expected: usize) -> Result<(), LayoutError> {
    if len == expected {
        Ok(())
    } else {
        Err(LayoutError {
            what,
            len,
            expected,
        })
    }
}

impl Outputs {
    pub fn pack(&self, out: &mut [u8]) -> Result<(), LayoutError> {
        check("output", out.len(), OUTPUT_LEN)?;
        out[0..2].copy_from_slice(&self.controlword.to_le_bytes());
        out[2] = self.mode as u8;
        out[3..5].copy_from_slice(&self.target_torque.to_le_bytes());
        Ok(())
    }

    pub fn unpack(data: &[u8]) -> Result<Self, LayoutError> {
        check("output", data.len(), OUTPUT_LEN)?;
        Ok(Self {
            controlword: u16::from_le_bytes([data[0], data[1]]),
            mode: data[2] as i8,
            target_torque: i16::from_le_bytes([data[3], data[4]]),
        })
    }
}

impl Inputs {
    pub fn pack(&self, out: &mut [u8]) -> Result<(), LayoutError> {
        check("input", out.len(), INPUT_LEN)?;
        out[0..2].copy_from_slice(&self.statusword.to_le_bytes());
        out[2] = self.mode_display as u8;
        out[3..7].copy_from_slice(&self.position.to_le_bytes());
        out[7..11].copy_from_slice(&self.velocity.to_le_bytes());
        out[11..13].copy_from_slice(&self.torque.to_le_bytes());
        out[13..15].copy_from_slice(&self.error_code.to_le_bytes());
        Ok(())
    }

    pub fn unpack(data: &[u8]) -> Result<Self, LayoutError> {
        check("input", data.len(), INPUT_LEN)?;
        let i32_at =
            |o: usize| i32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]]);
        Ok(Self {
            statusword: u16::from_le_bytes([data[0], data[1]]),
            mode_display: data[2] as i8,
            position: i32_at(3),
            velocity: i32_at(7),
            torque: i16::from_le_bytes([data[11], data[12]]),
            error_code: u16::from_le_bytes([data[13], data[14]]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_sizes() {
        assert_eq!(OUTPUT_LEN, 5);
        assert_eq!(INPUT_LEN, 15);
    }

    #[test]
    fn entries_pack_as_the_standard_says() {
        assert_eq!(OUTPUT_ENTRIES[0].raw(), 0x6040_0010);
        assert_eq!(INPUT_ENTRIES[2].raw(), 0x6064_0020);
        for e in OUTPUT_ENTRIES.iter().chain(&INPUT_ENTRIES) {
            assert_eq!(Entry::from_raw(e.raw()), *e);
        }
    }

    #[test]
    fn images_round_trip() {
        let o = Outputs {
            controlword: 0x000F,
            mode: MODE_CST,
            target_torque: -1234,
        };
        let mut buf = [0u8; OUTPUT_LEN];
        o.pack(&mut buf).unwrap();
        assert_eq!(buf, [0x0F, 0, 10, 0x2E, 0xFB]);
        assert_eq!(Outputs::unpack(&buf).unwrap(), o);
        let i = Inputs {
            statusword: 0x0237,
            mode_display: MODE_CST,
            position: -5_000_000,
            velocity: 123_456,
            torque: 321,
            error_code: 0x7500,
        };
        let mut buf = [0u8; INPUT_LEN];
        i.pack(&mut buf).unwrap();
        assert_eq!(Inputs::unpack(&buf).unwrap(), i);
        assert_eq!(
            Inputs::unpack(&buf[..12]).unwrap_err(),
            LayoutError {
                what: "input",
                len: 12,
                expected: 15
            }
        );
    }
}
