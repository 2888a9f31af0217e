//! The SDO information service (ETG.1000.6 §5.6.3, CoE service 8) over the object dictionary
//! of [`crate::od`]: the object lists, an object's description and an entry's description, in
//! as many fragments as the input mailbox needs, or an SDO information error with an abort code.
//!
//! ```text
//! bytes 6..8    CoE header, service 8
//! byte  8       op code (bits 0..7) | incomplete (bit 7: more fragments follow)
//! bytes 10..12  fragments left
//! bytes 12..    the op code's data
//! ```

use crate::coe::coe_frame;
use crate::esc::MBX_LEN;
use crate::od::{self, Access, DICTIONARY, Pdo, abort};

/// CoE service of the SDO information.
pub const SERVICE_SDO_INFO: u16 = 8;

/// Op codes (ETG.1000.6 Table 43).
pub mod op {
    pub const OD_LIST_REQUEST: u8 = 1;
    pub const OD_LIST_RESPONSE: u8 = 2;
    pub const OBJECT_DESCRIPTION_REQUEST: u8 = 3;
    pub const OBJECT_DESCRIPTION_RESPONSE: u8 = 4;
    pub const ENTRY_DESCRIPTION_REQUEST: u8 = 5;
    pub const ENTRY_DESCRIPTION_RESPONSE: u8 = 6;
    pub const ERROR: u8 = 7;
}

/// OD list types (ETG.1000.6 Table 45).
pub mod list {
    pub const LENGTHS: u16 = 0;
    pub const ALL: u16 = 1;
    pub const RX_PDO_MAPPABLE: u16 = 2;
    pub const TX_PDO_MAPPABLE: u16 = 3;
    pub const BACKUP: u16 = 4;
    pub const STARTUP: u16 = 5;
}

/// Data bytes of one fragment: the input mailbox less the mailbox, CoE and information
/// headers.
const FRAGMENT_DATA: usize = MBX_LEN as usize - 6 - 2 - 4;

/// The objects of OD list `kind` of a drive without the objects `missing` and with the objects
/// `read_only` not writable (`None`: no such list).
pub fn od_list(kind: u16, missing: &[u16], read_only: &[u16]) -> Option<Vec<u16>> {
    let objects = || DICTIONARY.iter().filter(|o| !missing.contains(&o.index));
    let with = |pdo: Pdo| -> Vec<u16> {
        objects()
            .filter(|o| o.subs.iter().any(|s| s.pdo == pdo))
            .map(|o| o.index)
            .collect()
    };
    Some(match kind {
        list::ALL => objects().map(|o| o.index).collect(),
        list::RX_PDO_MAPPABLE => with(Pdo::Rx),
        list::TX_PDO_MAPPABLE => with(Pdo::Tx),
        // Nothing to back up: the drive keeps no settings over a power cycle; the start-up
        // parameters are the ones written in PRE-OP.
        list::BACKUP => Vec::new(),
        list::STARTUP => objects()
            .filter(|o| !read_only.contains(&o.index))
            .filter(|o| o.subs.iter().any(|s| s.access == Access::ReadWritePreOp))
            .map(|o| o.index)
            .collect(),
        _ => return None,
    })
}

/// ETG.1000.6 Table 49 object access bits of a sub-index.
pub fn access_bits(s: &od::Sub) -> u16 {
    let read = 0x0007;
    let write = match s.access {
        Access::ReadOnly => 0,
        Access::ReadWrite => 0x0038,
        Access::ReadWritePreOp => 0x0008,
    };
    let pdo = match s.pdo {
        Pdo::No => 0,
        Pdo::Rx => 0x0040,
        Pdo::Tx => 0x0080,
    };
    read | write | pdo
}

/// The frames of one response `op_code` with `data`, fragmented to the mailbox.
fn fragments(op_code: u8, data: &[u8]) -> Vec<Vec<u8>> {
    let chunks: Vec<&[u8]> = if data.is_empty() {
        vec![data]
    } else {
        data.chunks(FRAGMENT_DATA).collect()
    };
    let n = chunks.len();
    chunks
        .iter()
        .enumerate()
        .map(|(i, chunk)| {
            let left = (n - 1 - i) as u16;
            let mut body = vec![op_code | if left > 0 { 0x80 } else { 0 }, 0];
            body.extend_from_slice(&left.to_le_bytes());
            body.extend_from_slice(chunk);
            coe_frame(SERVICE_SDO_INFO, &body)
        })
        .collect()
}

fn error(code: u32) -> Vec<Vec<u8>> {
    fragments(op::ERROR, &code.to_le_bytes())
}

/// The response frames to the SDO information request `req` (a complete mailbox frame) of a
/// drive without the objects `missing` and with the objects `read_only` not writable (a fixed
/// mapping).
pub fn answer(req: &[u8], missing: &[u16], read_only: &[u16]) -> Vec<Vec<u8>> {
    let object = |index: u16| od::object(index).filter(|_| !missing.contains(&index));
    if req.len() < 14 {
        return error(abort::INVALID_COMMAND);
    }
    let get16 = |at: usize| u16::from_le_bytes([req[at], req[at + 1]]);
    match req[8] & 0x7F {
        op::OD_LIST_REQUEST => {
            let kind = get16(12);
            let mut data = kind.to_le_bytes().to_vec();
            if kind == list::LENGTHS {
                for k in list::ALL..=list::STARTUP {
                    let n = od_list(k, missing, read_only).map_or(0, |l| l.len()) as u16;
                    data.extend_from_slice(&n.to_le_bytes());
                }
            } else {
                let Some(objects) = od_list(kind, missing, read_only) else {
                    return error(abort::VALUE_RANGE);
                };
                for index in objects {
                    data.extend_from_slice(&index.to_le_bytes());
                }
            }
            fragments(op::OD_LIST_RESPONSE, &data)
        }
        op::OBJECT_DESCRIPTION_REQUEST => {
            let index = get16(12);
            let Some(o) = object(index) else {
                return error(abort::NO_OBJECT);
            };
            let first = o.subs[0];
            let (data_type, max_sub) = match o.code {
                od::ObjectCode::Var => (first.data_type.code(), 0),
                // A record's or array's entries: the largest sub-index.
                _ => (
                    o.subs.get(1).map_or(0, |s| s.data_type.code()),
                    o.subs.iter().map(|s| s.sub).max().unwrap_or(0),
                ),
            };
            let mut data = index.to_le_bytes().to_vec();
            data.extend_from_slice(&data_type.to_le_bytes());
            data.push(max_sub);
            data.push(o.code as u8);
            data.extend_from_slice(o.name.as_bytes());
            fragments(op::OBJECT_DESCRIPTION_RESPONSE, &data)
        }
        op::ENTRY_DESCRIPTION_REQUEST if req.len() >= 16 => {
            let index = get16(12);
            let sub = req[14];
            let s = match object(index)
                .ok_or(abort::NO_OBJECT)
                .and_then(|o| o.sub(sub).ok_or(abort::NO_SUB_INDEX))
            {
                Ok(s) => s,
                Err(code) => return error(code),
            };
            let mut data = index.to_le_bytes().to_vec();
            // No unit, default, minimum or maximum values are given (value info 0).
            data.extend_from_slice(&[sub, 0]);
            data.extend_from_slice(&s.data_type.code().to_le_bytes());
            data.extend_from_slice(&s.data_type.bits().to_le_bytes());
            let s = if read_only.contains(&index) {
                &od::Sub {
                    access: Access::ReadOnly,
                    ..*s
                }
            } else {
                s
            };
            data.extend_from_slice(&access_bits(s).to_le_bytes());
            data.extend_from_slice(s.name.as_bytes());
            fragments(op::ENTRY_DESCRIPTION_RESPONSE, &data)
        }
        _ => error(abort::INVALID_COMMAND),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(op_code: u8, data: &[u8]) -> Vec<u8> {
        let mut body = vec![op_code, 0, 0, 0];
        body.extend_from_slice(data);
        coe_frame(SERVICE_SDO_INFO, &body)
    }

    /// The data of a response's fragments, joined; checks op code and the fragment count.
    fn data_of(frames: &[Vec<u8>], op_code: u8) -> Vec<u8> {
        let mut out = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            let left = (frames.len() - 1 - i) as u16;
            assert_eq!(f[8] & 0x7F, op_code);
            assert_eq!(f[8] & 0x80 != 0, left > 0, "incomplete flag");
            assert_eq!(u16::from_le_bytes([f[10], f[11]]), left);
            assert!(f.len() <= usize::from(MBX_LEN));
            let len = usize::from(u16::from_le_bytes([f[0], f[1]]));
            assert_eq!(len + 6, f.len(), "mailbox length");
            out.extend_from_slice(&f[12..]);
        }
        out
    }

    #[test]
    fn the_object_list_names_every_object_and_the_mappable_ones() {
        let d = data_of(
            &answer(&request(1, &[1, 0]), &[], &[]),
            op::OD_LIST_RESPONSE,
        );
        let listed: Vec<u16> = d[2..]
            .chunks(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        let all: Vec<u16> = DICTIONARY.iter().map(|o| o.index).collect();
        assert_eq!(listed, all);
        let counts = data_of(
            &answer(&request(1, &[0, 0]), &[], &[]),
            op::OD_LIST_RESPONSE,
        );
        let count = |k: usize| u16::from_le_bytes([counts[2 + 2 * k], counts[3 + 2 * k]]);
        assert_eq!(usize::from(count(0)), DICTIONARY.len());
        assert_eq!(count(1), 3, "controlword, mode, target torque");
        assert_eq!(
            count(2),
            7,
            "the six inputs of delta-ethercat-io's TxPDO, and the belt encoder 0x60E4"
        );
        let e = answer(&request(1, &[9, 0]), &[], &[]);
        assert_eq!(data_of(&e, op::ERROR), abort::VALUE_RANGE.to_le_bytes());
    }

    #[test]
    fn descriptions_of_objects_and_entries_and_the_error_for_a_missing_one() {
        let d = data_of(
            &answer(&request(3, &[0x32, 0x1C]), &[], &[]),
            op::OBJECT_DESCRIPTION_RESPONSE,
        );
        assert_eq!(
            &d[..4],
            &[0x32, 0x1C, 0x06, 0x00],
            "index, UNSIGNED16 entries"
        );
        assert_eq!((d[4], d[5]), (32, 9), "sub-indices up to 32, RECORD");
        assert_eq!(&d[6..], b"SM output parameter");
        let d = data_of(
            &answer(&request(5, &[0x71, 0x60, 0, 0]), &[], &[]),
            op::ENTRY_DESCRIPTION_RESPONSE,
        );
        assert_eq!(&d[..4], &[0x71, 0x60, 0, 0]);
        assert_eq!(u16::from_le_bytes([d[4], d[5]]), 0x0003, "INTEGER16");
        assert_eq!(u16::from_le_bytes([d[6], d[7]]), 16);
        assert_eq!(
            u16::from_le_bytes([d[8], d[9]]),
            0x007F,
            "rw, RxPDO mappable"
        );
        assert_eq!(&d[10..], b"Target torque");
        let e = answer(&request(3, &[0xFF, 0x2F]), &[], &[]);
        assert_eq!(data_of(&e, op::ERROR), abort::NO_OBJECT.to_le_bytes());
        let e = answer(&request(5, &[0x18, 0x10, 9, 0]), &[], &[]);
        assert_eq!(data_of(&e, op::ERROR), abort::NO_SUB_INDEX.to_le_bytes());
    }
}
