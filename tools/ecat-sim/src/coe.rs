//! The mailbox frames of the drive's CoE server (ETG.1000.6 §5.6): SDO download and upload,
//! expedited and normal (in one frame), SDO abort transfer, and the mailbox error reply to a
//! protocol it does not speak.
//!
//! ```text
//! bytes 0..6   mailbox header: length (of what follows), address, channel/priority,
//!              type (3 = CoE) | counter << 4 (the counter is set when the frame is sent)
//! bytes 6..8   CoE header: number (9 bits), reserved, service in the top 4 bits
//!              (1 emergency, 2 SDO request, 3 SDO response, 8 SDO information)
//! byte  8      SDO command specifier
//! bytes 9..12  index, sub-index
//! bytes 12..16 expedited data, or the complete size of a normal transfer (its data follow)
//! ```
//!
//! An abort is an SDO *request* (service 2) with command specifier 4 and the abort code in
//! bytes 12..16, in either direction (ETG.1000.6 §5.6.2.7.1): a MainDevice that looks at the
//! service, as SOEM and IgH do, sees no abort in a service-3 frame.

use crate::drive::DriveApp;
use crate::od::abort;

/// Mailbox types (ETG.1000.4 Table 29).
pub const MAILBOX_ERROR: u8 = 0x00;
pub const MAILBOX_COE: u8 = 0x03;
/// CoE services (ETG.1000.6 Table 29).
pub const SERVICE_SDO_REQUEST: u16 = 2;
pub const SERVICE_SDO_RESPONSE: u16 = 3;
/// Mailbox error detail "unsupported protocol" (ETG.1000.4 Table 30).
pub const MAILBOX_ERROR_UNSUPPORTED_PROTOCOL: u16 = 0x0002;

/// SDO command specifiers (bits 5..8 of byte 8).
mod cs {
    pub const DOWNLOAD_REQUEST: u8 = 1;
    pub const UPLOAD_REQUEST: u8 = 2;
    pub const UPLOAD_RESPONSE: u8 = 2;
    pub const DOWNLOAD_RESPONSE: u8 = 3;
    pub const ABORT: u8 = 4;
}

fn get16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn get32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// A CoE frame of `service` whose body (after the CoE header) is `body`.
pub fn coe_frame(service: u16, body: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(8 + body.len());
    f.extend_from_slice(&((2 + body.len()) as u16).to_le_bytes());
    f.extend_from_slice(&[0, 0, 0, MAILBOX_COE]);
    f.extend_from_slice(&(service << 12).to_le_bytes());
    f.extend_from_slice(body);
    f
}

/// The abort transfer of `index:sub` with `code`.
pub fn abort_frame(index: u16, sub: u8, code: u32) -> Vec<u8> {
    let mut body = vec![cs::ABORT << 5];
    body.extend_from_slice(&index.to_le_bytes());
    body.push(sub);
    body.extend_from_slice(&code.to_le_bytes());
    coe_frame(SERVICE_SDO_REQUEST, &body)
}

/// The mailbox error reply with `detail`.
pub fn mailbox_error(detail: u16) -> Vec<u8> {
    let mut f = vec![4, 0, 0, 0, 0, MAILBOX_ERROR];
    f.extend_from_slice(&0x0001u16.to_le_bytes());
    f.extend_from_slice(&detail.to_le_bytes());
    f
}

/// The reply frames of the drive `app` to the mailbox request `req` (one complete SM0 frame);
/// `pre_op`: the EtherCAT state is PRE-OP.
pub fn answer(req: &[u8], app: &mut DriveApp, pre_op: bool) -> Vec<Vec<u8>> {
    if req.len() < 12 || req[5] & 0x0F != MAILBOX_COE {
        return vec![mailbox_error(MAILBOX_ERROR_UNSUPPORTED_PROTOCOL)];
    }
    match get16(req, 6) >> 12 {
        crate::sdo_info::SERVICE_SDO_INFO => {
            crate::sdo_info::answer(req, app.missing_objects(), app.read_only_objects())
        }
        SERVICE_SDO_REQUEST if req.len() >= 16 => vec![sdo(req, app, pre_op)],
        _ => vec![mailbox_error(MAILBOX_ERROR_UNSUPPORTED_PROTOCOL)],
    }
}

/// The response to the SDO request `req`, or its abort.
fn sdo(req: &[u8], app: &mut DriveApp, pre_op: bool) -> Vec<u8> {
    let command = req[8];
    let index = get16(req, 9);
    let sub = req[11];
    let complete_access = command & 0x10 != 0;
    match command >> 5 {
        _ if complete_access => abort_frame(index, sub, abort::NO_COMPLETE_ACCESS),
        cs::DOWNLOAD_REQUEST => {
            let expedited = command & 0x02 != 0;
            let size_given = command & 0x01 != 0;
            let (value, len) = if expedited {
                let n = if size_given {
                    4 - usize::from((command >> 2) & 0x03)
                } else {
                    4
                };
                (get32(req, 12), n)
            } else {
                // Normal transfer in one frame: the size, then the data.
                let declared = get32(req, 12) as usize;
                let mailbox_len = usize::from(get16(req, 0));
                if !size_given || 16 + declared > req.len() || 10 + declared > mailbox_len {
                    return abort_frame(index, sub, abort::LENGTH_MISMATCH);
                }
                let mut v = [0u8; 4];
                let n = declared.min(4);
                v[..n].copy_from_slice(&req[16..16 + n]);
                (u32::from_le_bytes(v), declared)
            };
            let value = if len >= 4 {
                value
            } else {
                value & ((1u32 << (8 * len)) - 1)
            };
            match app.sdo_write(index, sub, value, len, pre_op) {
                Ok(()) => {
                    let mut body = vec![cs::DOWNLOAD_RESPONSE << 5];
                    body.extend_from_slice(&index.to_le_bytes());
                    body.extend_from_slice(&[sub, 0, 0, 0, 0]);
                    coe_frame(SERVICE_SDO_RESPONSE, &body)
                }
                Err(code) => abort_frame(index, sub, code),
            }
        }
        cs::UPLOAD_REQUEST => match app.sdo_read_bytes(index, sub) {
            Ok(data) if data.len() <= 4 => {
                let unused = (4 - data.len()) as u8;
                let mut body = vec![(cs::UPLOAD_RESPONSE << 5) | (unused << 2) | 0x02 | 0x01];
                body.extend_from_slice(&index.to_le_bytes());
                body.push(sub);
                let mut v = [0u8; 4];
                v[..data.len()].copy_from_slice(&data);
                body.extend_from_slice(&v);
                coe_frame(SERVICE_SDO_RESPONSE, &body)
            }
            Ok(data) => {
                let mut body = vec![(cs::UPLOAD_RESPONSE << 5) | 0x01];
                body.extend_from_slice(&index.to_le_bytes());
                body.push(sub);
                body.extend_from_slice(&(data.len() as u32).to_le_bytes());
                body.extend_from_slice(&data);
                coe_frame(SERVICE_SDO_RESPONSE, &body)
            }
            Err(code) => abort_frame(index, sub, code),
        },
        _ => abort_frame(index, sub, abort::INVALID_COMMAND),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::EthercatSection;

    fn drive() -> DriveApp {
        DriveApp::new(
            EthercatSection::shipped().drives[0].clone(),
            delta_config::PdoProfile::builtin(delta_config::ethercat_profile::FLEXIBLE).unwrap(),
            1,
            4,
        )
    }

    fn request(command: u8, index: u16, sub: u8, data: u32) -> Vec<u8> {
        let mut body = vec![command];
        body.extend_from_slice(&index.to_le_bytes());
        body.push(sub);
        body.extend_from_slice(&data.to_le_bytes());
        let mut f = coe_frame(SERVICE_SDO_REQUEST, &body);
        f[5] |= 1 << 4;
        f
    }

    /// The abort code of `reply`, checked to be an abort as ETG.1000.6 encodes one.
    fn abort_code(reply: &[u8]) -> Option<u32> {
        (reply[5] & 0x0F == MAILBOX_COE
            && get16(reply, 6) >> 12 == SERVICE_SDO_REQUEST
            && reply[8] == 0x80)
            .then(|| get32(reply, 12))
    }

    #[test]
    fn aborts_are_sdo_requests_with_the_cia_301_code() {
        let mut d = drive();
        let upload = |d: &mut DriveApp, index, sub| sdo(&request(0x40, index, sub, 0), d, true);
        // Read-only 0x6041, expedited download of 2 bytes.
        let write_sw = request(0x2B, 0x6041, 0, 0x000F);
        assert_eq!(
            abort_code(&sdo(&write_sw, &mut d, true)),
            Some(abort::READ_ONLY)
        );
        assert_eq!(
            abort_code(&upload(&mut d, 0x2FFF, 0)),
            Some(abort::NO_OBJECT)
        );
        assert_eq!(
            abort_code(&upload(&mut d, 0x1018, 9)),
            Some(abort::NO_SUB_INDEX)
        );
        // 0x1C12:00 outside PRE-OP.
        let assign = request(0x2F, 0x1C12, 0, 0);
        assert_eq!(
            abort_code(&sdo(&assign, &mut d, false)),
            Some(abort::WRONG_STATE)
        );
        // A 2-byte download to the 8-bit 0x6060.
        let mode = request(0x2B, 0x6060, 0, 10);
        assert_eq!(
            abort_code(&sdo(&mode, &mut d, true)),
            Some(abort::LENGTH_TOO_HIGH)
        );
        let mode = request(0x2F, 0x6060, 0, 7);
        assert_eq!(
            abort_code(&sdo(&mode, &mut d, true)),
            Some(abort::VALUE_RANGE)
        );
        // A good upload is a service-3 response with the value.
        let ok = upload(&mut d, 0x6502, 0);
        assert_eq!(get16(&ok, 6) >> 12, SERVICE_SDO_RESPONSE);
        assert_eq!((ok[8], get32(&ok, 12)), (0x43, 0x200));
        let ok = sdo(&request(0x2F, 0x6060, 0, 10), &mut d, true);
        assert_eq!((get16(&ok, 6) >> 12, ok[8]), (SERVICE_SDO_RESPONSE, 0x60));
        assert_eq!(d.mode_display(), 10);
    }

    #[test]
    fn the_device_name_is_a_normal_upload_and_other_protocols_get_a_mailbox_error() {
        let mut d = drive();
        let r = sdo(&request(0x40, 0x1008, 0, 0), &mut d, true);
        let name = crate::od::DEVICE_NAME.as_bytes();
        assert_eq!(r[8], 0x41, "normal upload, size indicated");
        assert_eq!(get32(&r, 12) as usize, name.len());
        assert_eq!(&r[16..], name);
        assert_eq!(usize::from(get16(&r, 0)), 10 + name.len());
        let mut eoe = request(0x40, 0x1008, 0, 0);
        eoe[5] = (eoe[5] & 0xF0) | 0x02;
        let e = &answer(&eoe, &mut d, true)[0];
        assert_eq!(e[5] & 0x0F, MAILBOX_ERROR);
        assert_eq!(get16(e, 8), MAILBOX_ERROR_UNSUPPORTED_PROTOCOL);
    }
}
