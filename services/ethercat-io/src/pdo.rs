//! The process data of one drive: where its PDO profile (`[[ethercat.drives]].profile`, see
//! [`delta_config::PdoProfile`]) puts each object the cycle uses in the process image, and
//! packing to and from it.
//!
//! The cycle writes controlword 0x6040, target torque 0x6071 and, when mapped, mode 0x6060; it
//! reads statusword 0x6041, position 0x6064, velocity 0x606C, torque 0x6077 and, when mapped, mode
//! display 0x6061, error code 0x603F (a fault's code then arrives with the statusword, without
//! SDO traffic while the drive faults) and additional position actual value 0x60E4:01 (a belt
//! encoder on the drive's auxiliary encoder input). Other mapped objects are skipped. All
//! little-endian, byte-aligned (the profile's validation makes it so).

pub use delta_config::PdoEntry as Entry;
use delta_config::PdoProfile;
use delta_config::ethercat_profile::BELT_ENCODER;
use delta_config::ethercat_profile::object::*;
use thiserror::Error;

/// RxPDO mapping object (outputs) of the built-in profiles.
pub const RX_PDO: u16 = delta_config::ethercat_profile::object::RX_PDO;
/// TxPDO mapping object (inputs) of the built-in profiles.
pub const TX_PDO: u16 = delta_config::ethercat_profile::object::TX_PDO;
/// Sync manager 2 PDO assignment (outputs).
pub const SM2_ASSIGN: u16 = 0x1C12;
/// Sync manager 3 PDO assignment (inputs).
pub const SM3_ASSIGN: u16 = 0x1C13;

/// A process image of the wrong size (the mapping on the drive is not this one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("{what} process image is {len} bytes, the mapping needs {expected}")]
pub struct LayoutError {
    pub what: &'static str,
    pub len: usize,
    pub expected: usize,
}

/// A profile without an object the cycle needs (a profile that bypassed the configuration's
/// validation).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("PDO profile {profile:?} does not map the {what} {index:#06x} (bits {bits})")]
pub struct ProfileError {
    pub profile: String,
    pub what: &'static str,
    pub index: u16,
    pub bits: u8,
}

/// Byte offsets of the cycle's objects in one drive's process image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub output_len: usize,
    pub controlword: usize,
    pub mode: Option<usize>,
    pub target_torque: usize,
    pub input_len: usize,
    pub statusword: usize,
    pub mode_display: Option<usize>,
    pub position: usize,
    pub velocity: usize,
    pub torque: usize,
    pub error_code: Option<usize>,
    /// 0x60E4:01, when mapped.
    pub belt: Option<usize>,
}

/// The byte offset of entry `want` (index, sub-index and bit length) in `entries`.
fn offset_of(entries: &[Entry], want: Entry) -> Option<usize> {
    let mut at = 0;
    for e in entries {
        if *e == want {
            return Some(at);
        }
        at += usize::from(e.bits) / 8;
    }
    None
}

/// The byte offset of object `index` (sub-index 0, `bits` long) in `entries`.
fn offset(entries: &[Entry], index: u16, bits: u8) -> Option<usize> {
    offset_of(entries, Entry::new(index, 0, bits))
}

impl Layout {
    /// The layout of `profile`, or the first object the cycle needs that it does not map.
    pub fn of(profile: &PdoProfile) -> Result<Layout, ProfileError> {
        let need = |entries: &[Entry], index: u16, bits: u8, what: &'static str| {
            offset(entries, index, bits).ok_or_else(|| ProfileError {
                profile: profile.name.clone(),
                what,
                index,
                bits,
            })
        };
        let (o, i) = (&profile.outputs[..], &profile.inputs[..]);
        Ok(Layout {
            output_len: profile.bytes(true),
            controlword: need(o, CONTROLWORD, 16, "controlword")?,
            mode: offset(o, MODES_OF_OPERATION, 8),
            target_torque: need(o, TARGET_TORQUE, 16, "target torque")?,
            input_len: profile.bytes(false),
            statusword: need(i, STATUSWORD, 16, "statusword")?,
            mode_display: offset(i, MODES_OF_OPERATION_DISPLAY, 8),
            position: need(i, POSITION_ACTUAL, 32, "position actual value")?,
            velocity: need(i, VELOCITY_ACTUAL, 32, "velocity actual value")?,
            torque: need(i, TORQUE_ACTUAL, 16, "torque actual value")?,
            error_code: offset(i, ERROR_CODE, 16),
            belt: offset_of(i, BELT_ENCODER),
        })
    }
}

/// MainDevice → drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Outputs {
    pub controlword: u16,
    /// Sent when the profile maps 0x6060 (otherwise it was written by SDO at bring-up).
    pub mode: i8,
    pub target_torque: i16,
}

/// Drive → MainDevice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Inputs {
    pub statusword: u16,
    /// `None` when the profile does not map 0x6061.
    pub mode_display: Option<i8>,
    pub position: i32,
    pub velocity: i32,
    pub torque: i16,
    /// `None` when the profile does not map 0x603F.
    pub error_code: Option<u16>,
    /// The belt encoder's count (0x60E4:01, an INT32 taken as the wrapping 32-bit counter it
    /// is); `None` when the profile does not map it.
    pub belt_count: Option<u32>,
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

fn put(out: &mut [u8], at: usize, bytes: &[u8]) {
    out[at..at + bytes.len()].copy_from_slice(bytes);
}

fn get<const N: usize>(data: &[u8], at: usize) -> [u8; N] {
    let mut b = [0u8; N];
    b.copy_from_slice(&data[at..at + N]);
    b
}

impl Outputs {
    /// Writes the outputs into an image of `layout`. Entries the cycle does not use are zero.
    pub fn pack(&self, layout: &Layout, out: &mut [u8]) -> Result<(), LayoutError> {
        check("output", out.len(), layout.output_len)?;
        out.fill(0);
        put(out, layout.controlword, &self.controlword.to_le_bytes());
        if let Some(at) = layout.mode {
            out[at] = self.mode as u8;
        }
        put(out, layout.target_torque, &self.target_torque.to_le_bytes());
        Ok(())
    }

    /// The outputs of an image of `layout` (a mode not mapped reads 0).
    pub fn unpack(layout: &Layout, data: &[u8]) -> Result<Self, LayoutError> {
        check("output", data.len(), layout.output_len)?;
        Ok(Self {
            controlword: u16::from_le_bytes(get(data, layout.controlword)),
            mode: layout.mode.map_or(0, |at| data[at] as i8),
            target_torque: i16::from_le_bytes(get(data, layout.target_torque)),
        })
    }
}

impl Inputs {
    /// Writes the inputs into an image of `layout` (what a drive does; for tests).
    pub fn pack(&self, layout: &Layout, out: &mut [u8]) -> Result<(), LayoutError> {
        check("input", out.len(), layout.input_len)?;
        out.fill(0);
        put(out, layout.statusword, &self.statusword.to_le_bytes());
        if let (Some(at), Some(m)) = (layout.mode_display, self.mode_display) {
            out[at] = m as u8;
        }
        put(out, layout.position, &self.position.to_le_bytes());
        put(out, layout.velocity, &self.velocity.to_le_bytes());
        put(out, layout.torque, &self.torque.to_le_bytes());
        if let (Some(at), Some(c)) = (layout.error_code, self.error_code) {
            put(out, at, &c.to_le_bytes());
        }
        if let (Some(at), Some(c)) = (layout.belt, self.belt_count) {
            put(out, at, &(c as i32).to_le_bytes());
        }
        Ok(())
    }

    pub fn unpack(layout: &Layout, data: &[u8]) -> Result<Self, LayoutError> {
        check("input", data.len(), layout.input_len)?;
        Ok(Self {
            statusword: u16::from_le_bytes(get(data, layout.statusword)),
            mode_display: layout.mode_display.map(|at| data[at] as i8),
            position: i32::from_le_bytes(get(data, layout.position)),
            velocity: i32::from_le_bytes(get(data, layout.velocity)),
            torque: i16::from_le_bytes(get(data, layout.torque)),
            error_code: layout
                .error_code
                .map(|at| u16::from_le_bytes(get(data, at))),
            // The encoder counts on through the INT32's sign: the same 32 bits, unsigned.
            belt_count: layout
                .belt
                .map(|at| i32::from_le_bytes(get(data, at)) as u32),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cia402::MODE_CST;
    use delta_config::ethercat_profile::{FIXED, FLEXIBLE};

    fn layout(name: &str) -> Layout {
        Layout::of(&PdoProfile::builtin(name).unwrap()).unwrap()
    }

    #[test]
    fn the_layout_follows_the_profile() {
        let f = layout(FLEXIBLE);
        assert_eq!((f.output_len, f.input_len), (5, 15));
        assert_eq!((f.mode, f.target_torque), (Some(2), 3));
        assert_eq!((f.position, f.error_code), (3, Some(13)));
        let x = layout(FIXED);
        assert_eq!((x.output_len, x.input_len), (4, 12));
        assert_eq!((x.mode, x.target_torque), (None, 2));
        assert_eq!((x.position, x.torque, x.velocity), (2, 6, 8));
        assert_eq!((x.mode_display, x.error_code), (None, None));
        // A vendor object in between moves what follows it.
        let mut p = PdoProfile::builtin(FIXED).unwrap();
        p.inputs.insert(1, Entry::new(0x60FD, 0, 32));
        let l = Layout::of(&p).unwrap();
        assert_eq!((l.input_len, l.position), (16, 6));
        p.inputs.retain(|e| e.index != TORQUE_ACTUAL);
        assert_eq!(
            Layout::of(&p).unwrap_err().to_string(),
            "PDO profile \"delta-fixed\" does not map the torque actual value 0x6077 (bits 16)"
        );
    }

    #[test]
    fn a_belt_encoder_is_read_as_the_wrapping_counter_its_int32_holds() {
        let p = delta_config::ethercat_profile::of_drive(FLEXIBLE, true, &[]).unwrap();
        let l = Layout::of(&p).unwrap();
        assert_eq!((l.input_len, l.belt), (19, Some(15)));
        assert_eq!(layout(FLEXIBLE).belt, None);
        assert_eq!(layout(FIXED).belt, None);
        // An INT32 past its top is negative on the wire; the count goes on upward.
        for count in [0u32, 25, i32::MAX as u32, i32::MAX as u32 + 1, u32::MAX] {
            let i = Inputs {
                belt_count: Some(count),
                ..Inputs::default()
            };
            let mut buf = [0u8; 19];
            i.pack(&l, &mut buf).unwrap();
            assert_eq!(&buf[15..], &(count as i32).to_le_bytes());
            assert_eq!(Inputs::unpack(&l, &buf).unwrap().belt_count, Some(count));
        }
        let mut buf = [0u8; 19];
        buf[15..].copy_from_slice(&(-1i32).to_le_bytes());
        let before = Inputs::unpack(&l, &buf).unwrap().belt_count.unwrap();
        buf[15..].copy_from_slice(&i32::MIN.to_le_bytes());
        let at_min = Inputs::unpack(&l, &buf).unwrap().belt_count.unwrap();
        buf[15..].copy_from_slice(&(i32::MIN + 24).to_le_bytes());
        let after = Inputs::unpack(&l, &buf).unwrap().belt_count.unwrap();
        // Across both wraps (INT32 and u32) the differences are the belt's travel.
        assert_eq!(before, u32::MAX);
        assert_eq!(after.wrapping_sub(at_min), 24);
        assert_eq!(0u32.wrapping_sub(before), 1);
        // A 15-byte image is not this drive's.
        assert!(Inputs::unpack(&l, &buf[..15]).is_err());
    }

    #[test]
    fn images_round_trip() {
        let l = layout(FLEXIBLE);
        let o = Outputs {
            controlword: 0x000F,
            mode: MODE_CST,
            target_torque: -1234,
        };
        let mut buf = [0u8; 5];
        o.pack(&l, &mut buf).unwrap();
        assert_eq!(buf, [0x0F, 0, 10, 0x2E, 0xFB]);
        assert_eq!(Outputs::unpack(&l, &buf).unwrap(), o);
        let i = Inputs {
            statusword: 0x0237,
            mode_display: Some(MODE_CST),
            position: -5_000_000,
            velocity: 123_456,
            torque: 321,
            error_code: Some(0x7500),
            belt_count: None,
        };
        let mut buf = [0u8; 15];
        i.pack(&l, &mut buf).unwrap();
        assert_eq!(Inputs::unpack(&l, &buf).unwrap(), i);
        assert_eq!(
            Inputs::unpack(&l, &buf[..12]).unwrap_err(),
            LayoutError {
                what: "input",
                len: 12,
                expected: 15
            }
        );
        // The fixed profile: no mode, no error code, torque before velocity.
        let x = layout(FIXED);
        let mut buf = [0u8; 4];
        o.pack(&x, &mut buf).unwrap();
        assert_eq!(buf, [0x0F, 0, 0x2E, 0xFB]);
        let i = Inputs {
            mode_display: None,
            error_code: None,
            ..i
        };
        let mut buf = [0u8; 12];
        i.pack(&x, &mut buf).unwrap();
        assert_eq!(&buf[6..8], &321i16.to_le_bytes());
        assert_eq!(Inputs::unpack(&x, &buf).unwrap(), i);
    }
}
