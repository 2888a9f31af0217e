//! One emulated EtherCAT SubDevice controller (ESC): its register and process memory, the
//! datagram commands it answers, the SII EEPROM interface, the sync managers with the CoE
//! mailbox, the FMMUs and the AL state machine, around one [`DriveApp`].
//!
//! Enough of ETG.1000.4 for an unmodified MainDevice (measured against ethercrab 0.7.1):
//! distributed clocks when the ESC has a [`DcUnit`] (see `crate::dc`; without one, registers
//! 0x09xx do not count in the working counter and the feature register says so), no EoE/FoE
//! (a mailbox error answers them), SDO in one frame (`crate::coe`), a mailbox that is shut in
//! INIT, completes a write on its last byte, queues what the drive sends (one frame in SM1 at a
//! time, its "full" flag cleared when its last byte is read) and repeats the last frame on
//! request.

use crate::dc::{self, Arrival, DcUnit, Sync0};
use crate::drive::{DriveApp, REVISION, SyncState};
use delta_ethercat_io::bus::watchdog;
use delta_ethercat_io::emergency::Emergency;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Bytes of register and process memory (8 KiB, as a small ESC).
pub const MEM_LEN: usize = 0x2000;
/// Mailbox sync managers: SM0 MainDevice → drive, SM1 drive → MainDevice.
pub const MBX_OUT_ADDR: u16 = 0x1000;
pub const MBX_IN_ADDR: u16 = 0x1080;
pub const MBX_LEN: u16 = 128;
/// Process data sync managers: SM2 outputs, SM3 inputs.
pub const PD_OUT_ADDR: u16 = 0x1100;
pub const PD_IN_ADDR: u16 = 0x1180;
/// Sync manager control bytes (ETG.1000.4 Table 58): mailbox write/read, 3-buffer outputs
/// with the watchdog, 3-buffer inputs.
pub const SM_CONTROL_MBX_OUT: u8 = 0x26;
pub const SM_CONTROL_MBX_IN: u8 = 0x22;
pub const SM_CONTROL_OUTPUTS: u8 = 0x64;
pub const SM_CONTROL_INPUTS: u8 = 0x20;

/// Registers used here (ETG.1000.4).
pub mod reg {
    pub const TYPE: u16 = 0x0000;
    pub const FEATURES: u16 = 0x0008;
    pub const STATION_ADDRESS: u16 = 0x0010;
    pub const DL_STATUS: u16 = 0x0110;
    pub const AL_CONTROL: u16 = 0x0120;
    pub const AL_STATUS: u16 = 0x0130;
    pub const AL_STATUS_CODE: u16 = 0x0134;
    pub const SII_CONTROL: u16 = 0x0502;
    pub const SII_ADDRESS: u16 = 0x0504;
    pub const SII_DATA: u16 = 0x0508;
    pub const FMMU: u16 = 0x0600;
    pub const SM: u16 = 0x0800;
    pub const DC_FIRST: u16 = 0x0900;
    pub const DC_END: u16 = 0x0A00;
}

/// Datagram commands (ETG.1000.4 Table 12).
pub mod cmd {
    pub const NOP: u8 = 0;
    pub const APRD: u8 = 1;
    pub const APWR: u8 = 2;
    pub const APRW: u8 = 3;
    pub const FPRD: u8 = 4;
    pub const FPWR: u8 = 5;
    pub const FPRW: u8 = 6;
    pub const BRD: u8 = 7;
    pub const BWR: u8 = 8;
    pub const BRW: u8 = 9;
    pub const LRD: u8 = 10;
    pub const LWR: u8 = 11;
    pub const LRW: u8 = 12;
    pub const ARMW: u8 = 13;
    pub const FRMW: u8 = 14;
}

/// AL states.
pub mod al {
    pub const INIT: u8 = 1;
    pub const PRE_OP: u8 = 2;
    pub const BOOT: u8 = 3;
    pub const SAFE_OP: u8 = 4;
    pub const OP: u8 = 8;
    /// AL status codes (ETG.1000.6 Table 11).
    pub const INVALID_STATE_CHANGE: u16 = 0x0011;
    pub const UNKNOWN_STATE: u16 = 0x0012;
    pub const BOOTSTRAP_NOT_SUPPORTED: u16 = 0x0013;
    pub const INVALID_MAILBOX_CONFIG: u16 = 0x0016;
    pub const INVALID_OUTPUT_CONFIG: u16 = 0x001D;
    pub const INVALID_INPUT_CONFIG: u16 = 0x001E;
    pub const SYNC_MANAGER_WATCHDOG: u16 = 0x001B;
}

/// Vendor-independent identity of the emulated ESC in the type register.
const ESC_TYPE: u8 = 0xDE;

/// One SubDevice.
#[derive(Debug, Clone)]
pub struct Esc {
    mem: Vec<u8>,
    sii: Vec<u8>,
    /// Internal copy of the sync manager status bytes (read-only for the MainDevice).
    sm_status: [u8; 8],
    al_state: u8,
    al_error: bool,
    al_code: u16,
    last_in_chain: bool,
    pub app: DriveApp,
    /// Process data was exchanged in the frame being processed.
    pub(crate) pd_touched: bool,
    /// Raised when the drive executes its next SDO request (a drive faulting during
    /// configuration): queued ahead of that request's response.
    emergency_for_sdo: Option<Emergency>,
    /// Mailbox frames waiting for an empty input mailbox, oldest first (their counter is set
    /// when they go in).
    outbox: VecDeque<Vec<u8>>,
    /// The frame last put into the input mailbox, for a repeat request.
    last_sent: Option<Vec<u8>>,
    /// Counter of the mailbox frames this ESC sends (1..=7).
    mailbox_counter: u8,
    /// Counter of the last mailbox request taken (0: none since INIT).
    last_request_counter: u8,
    /// The repeat request bit of SM1 (0x080E bit 1) last seen, and the repeat ack (0x080F
    /// bit 1) that answers it.
    repeat_request: bool,
    repeat_ack: bool,
    /// Knob: a request of this AL state is refused with this AL status code.
    refusal: Option<(u8, u16)>,
    /// The shaft state last latched (q, q̇, applied torque), latched again when the inputs
    /// become valid in SAFE-OP.
    shaft: (f64, f64, f64),
    /// Outputs (sync manager 2) were written in the frame being processed.
    pub(crate) outputs_written: bool,
    /// When the outputs were last written in OP (the sync-manager watchdog counts from here).
    last_outputs_at: Option<Instant>,
    /// Sync-manager watchdog expiries: when each would have been due (last outputs + time).
    watchdog_expiries: Vec<Instant>,
    /// The distributed clock, if the ESC has one.
    dc: Option<DcUnit>,
    /// Segment time at which the frame being processed passes this ESC on its way out, and on
    /// its way back (port 1) [ns].
    pub(crate) frame_ns: u64,
    pub(crate) return_ns: u64,
}

fn put16(buf: &mut [u8], at: usize, v: u16) {
    buf[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

fn put32(buf: &mut [u8], at: usize, v: u32) {
    buf[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn get16(buf: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([buf[at], buf[at + 1]])
}

fn get32(buf: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([buf[at], buf[at + 1], buf[at + 2], buf[at + 3]])
}

/// SII version (word 0x3F).
pub const SII_VERSION: u16 = 1;

/// The checksum of the SII's ESC configuration area (ETG.2010 §2.2): CRC-8 with polynomial
/// 0x07 (x⁸ + x² + x + 1), initial value 0xFF, over the bytes of words 0..7, MSB first.
pub fn sii_checksum(bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// The SII EEPROM image of a drive (ETG.2010): identity, the standard mailbox, and the strings,
/// general, FMMU and sync manager categories.
pub fn sii_image(vendor: u32, product: u32, serial: u32, name: &str) -> Vec<u8> {
    let mut e = vec![0u8; 0x80];
    // Words 0..7, the ESC configuration area, end with their checksum.
    e[0x07 * 2] = sii_checksum(&e[..0x07 * 2]);
    put32(&mut e, 0x08 * 2, vendor);
    put32(&mut e, 0x0A * 2, product);
    put32(&mut e, 0x0C * 2, REVISION);
    put32(&mut e, 0x0E * 2, serial);
    put16(&mut e, 0x18 * 2, MBX_OUT_ADDR);
    put16(&mut e, 0x19 * 2, MBX_LEN);
    put16(&mut e, 0x1A * 2, MBX_IN_ADDR);
    put16(&mut e, 0x1B * 2, MBX_LEN);
    put16(&mut e, 0x1C * 2, 0x0004); // CoE
    put16(&mut e, 0x3E * 2, 3); // 4 kbit
    put16(&mut e, 0x3F * 2, SII_VERSION);
    let category = |e: &mut Vec<u8>, kind: u16, mut data: Vec<u8>| {
        if data.len() % 2 == 1 {
            data.push(0);
        }
        e.extend_from_slice(&kind.to_le_bytes());
        e.extend_from_slice(&((data.len() / 2) as u16).to_le_bytes());
        e.extend_from_slice(&data);
    };
    // Strings (10): one string, the device name.
    let mut strings = vec![1u8, name.len() as u8];
    strings.extend_from_slice(name.as_bytes());
    category(&mut e, 10, strings);
    // General (30): order and name string 1; CoE with SDO, PDO assign and PDO configuration.
    let mut general = vec![0u8; 32];
    general[2] = 1;
    general[3] = 1;
    general[5] = 0x01 | 0x04 | 0x08;
    category(&mut e, 30, general);
    // FMMU (40): FMMU0 outputs, FMMU1 inputs.
    category(&mut e, 40, vec![0x01, 0x02]);
    // Sync managers (41): start, length, control, status, enable, type.
    let mut sms = Vec::new();
    for (start, len, control, kind) in [
        (MBX_OUT_ADDR, MBX_LEN, SM_CONTROL_MBX_OUT, 1u8),
        (MBX_IN_ADDR, MBX_LEN, SM_CONTROL_MBX_IN, 2),
        (PD_OUT_ADDR, 0, SM_CONTROL_OUTPUTS, 3),
        (PD_IN_ADDR, 0, SM_CONTROL_INPUTS, 4),
    ] {
        sms.extend_from_slice(&start.to_le_bytes());
        sms.extend_from_slice(&len.to_le_bytes());
        sms.extend_from_slice(&[control, 0, 0x01, kind]);
    }
    category(&mut e, 41, sms);
    e.extend_from_slice(&[0xFF, 0xFF, 0x00, 0x00]);
    e.resize(512, 0xFF);
    e
}

impl Esc {
    /// A powered-on ESC (INIT, no station address) of `app`; `last_in_chain`: port 1 is open;
    /// `dc`: its distributed clock, if it has one.
    pub fn new(app: DriveApp, serial: u32, last_in_chain: bool, dc: Option<DcUnit>) -> Self {
        let (vendor_id, product_id) = (app.entry().vendor_id, app.entry().product_id);
        let mut esc = Self {
            mem: vec![0; MEM_LEN],
            sii: sii_image(vendor_id, product_id, serial, crate::od::DEVICE_NAME),
            sm_status: [0; 8],
            al_state: al::INIT,
            al_error: false,
            al_code: 0,
            last_in_chain,
            app,
            pd_touched: false,
            emergency_for_sdo: None,
            outbox: VecDeque::new(),
            last_sent: None,
            mailbox_counter: 0,
            last_request_counter: 0,
            repeat_request: false,
            repeat_ack: false,
            shaft: (0.0, 0.0, 0.0),
            refusal: None,
            outputs_written: false,
            last_outputs_at: None,
            watchdog_expiries: Vec::new(),
            dc,
            frame_ns: 0,
            return_ns: 0,
        };
        esc.mem[usize::from(reg::TYPE)] = ESC_TYPE;
        esc.mem[0x0001] = 1; // revision
        esc.mem[0x0004] = 8; // FMMUs
        esc.mem[0x0005] = 8; // sync managers
        esc.mem[0x0006] = (MEM_LEN / 1024) as u8; // process RAM [KiB]
        esc.mem[0x0007] = 0x0F; // ports 0 and 1: MII
        let features = if esc.dc.is_some() { dc::FEATURES_DC } else { 0 };
        put16(&mut esc.mem, usize::from(reg::FEATURES), features);
        // Watchdog reset values: 100 µs steps, 1000 of them for the process data.
        put16(
            &mut esc.mem,
            usize::from(watchdog::DIVIDER),
            watchdog::DIVIDER_100US,
        );
        put16(&mut esc.mem, usize::from(watchdog::SM_TIME), 1000);
        // DL status: PDI operational, watchdog ok, link and communication on port 0; port 1
        // linked unless last in the chain (then its loop is closed); ports 2, 3 closed.
        let mut dl: u16 = 0x0001 | 0x0002 | 0x0010 | 0x0200 | 0x1000 | 0x4000;
        if last_in_chain {
            dl |= 0x0400;
        } else {
            dl |= 0x0020 | 0x0800;
        }
        put16(&mut esc.mem, usize::from(reg::DL_STATUS), dl);
        esc.sync_al_status();
        esc
    }

    /// Requests of AL state `state` are refused with AL status code `code` (`None`: taken).
    pub fn set_refusal(&mut self, refusal: Option<(u8, u16)>) {
        self.refusal = refusal;
    }

    pub fn al_state(&self) -> u8 {
        self.al_state
    }

    pub fn station_address(&self) -> u16 {
        get16(&self.mem, usize::from(reg::STATION_ADDRESS))
    }

    pub fn last_in_chain(&self) -> bool {
        self.last_in_chain
    }

    fn sync_al_status(&mut self) {
        let status = u16::from(self.al_state) | if self.al_error { 0x10 } else { 0 };
        put16(&mut self.mem, usize::from(reg::AL_STATUS), status);
        put16(
            &mut self.mem,
            usize::from(reg::AL_STATUS_CODE),
            self.al_code,
        );
    }

    /// Sync manager `n` as the MainDevice configured it: (start, length, control byte,
    /// enabled).
    pub fn sync_manager(&self, n: usize) -> (u16, u16, u8, bool) {
        let (start, len, on) = self.sm(n);
        (start, len, self.mem[usize::from(reg::SM) + 8 * n + 4], on)
    }

    /// The DC activation register 0x0981 as the MainDevice wrote it.
    pub fn dc_activation(&self) -> u8 {
        self.mem[usize::from(dc::reg::ACTIVATION)]
    }

    /// Sync manager `n`: (start, length, enabled).
    fn sm(&self, n: usize) -> (u16, u16, bool) {
        let base = usize::from(reg::SM) + 8 * n;
        (
            get16(&self.mem, base),
            get16(&self.mem, base + 2),
            self.mem[base + 6] & 0x01 != 0,
        )
    }

    fn set_sm_status(&mut self, n: usize, full: bool) {
        if full {
            self.sm_status[n] |= 0x08;
        } else {
            self.sm_status[n] &= !0x08;
        }
        self.mem[usize::from(reg::SM) + 8 * n + 5] = self.sm_status[n];
    }

    fn request_state(&mut self, control: u16) {
        let requested = (control & 0x0F) as u8;
        let ack = control & 0x10 != 0;
        if self.al_error && !ack && requested != al::INIT {
            return;
        }
        if ack {
            self.al_error = false;
            self.al_code = 0;
        }
        let fail = |s: &mut Self, code: u16| {
            s.al_error = true;
            s.al_code = code;
        };
        if let Some((state, code)) = self.refusal
            && requested == state
            && self.al_state != state
        {
            fail(self, code);
            self.sync_al_status();
            return;
        }
        match requested {
            al::INIT => {
                self.al_state = al::INIT;
                self.al_error = false;
                self.al_code = 0;
                self.reset_mailbox();
            }
            al::PRE_OP => match self.al_state {
                al::INIT => {
                    let (out_start, out_len, out_on) = self.sm(0);
                    let (in_start, in_len, in_on) = self.sm(1);
                    if out_on
                        && in_on
                        && out_start == MBX_OUT_ADDR
                        && in_start == MBX_IN_ADDR
                        && out_len == MBX_LEN
                        && in_len == MBX_LEN
                    {
                        self.al_state = al::PRE_OP;
                    } else {
                        fail(self, al::INVALID_MAILBOX_CONFIG);
                    }
                }
                _ => self.al_state = al::PRE_OP,
            },
            al::SAFE_OP => match self.al_state {
                al::PRE_OP => {
                    let (_, out_len, out_on) = self.sm(2);
                    let (_, in_len, in_on) = self.sm(3);
                    let out_ok =
                        usize::from(out_len) == self.app.output_len() && (out_on || out_len == 0);
                    let in_ok =
                        usize::from(in_len) == self.app.input_len() && (in_on || in_len == 0);
                    if !out_ok {
                        fail(self, al::INVALID_OUTPUT_CONFIG);
                    } else if !in_ok {
                        fail(self, al::INVALID_INPUT_CONFIG);
                    } else {
                        self.al_state = al::SAFE_OP;
                        // The inputs are valid from the first SAFE-OP frame on.
                        let (q, qdot, applied) = self.shaft;
                        self.latch_inputs(q, qdot, applied);
                    }
                }
                al::SAFE_OP | al::OP => self.al_state = al::SAFE_OP,
                _ => fail(self, al::INVALID_STATE_CHANGE),
            },
            al::OP => match self.al_state {
                al::SAFE_OP => {
                    self.al_state = al::OP;
                    self.last_outputs_at = None;
                }
                al::OP => {}
                _ => fail(self, al::INVALID_STATE_CHANGE),
            },
            al::BOOT => fail(self, al::BOOTSTRAP_NOT_SUPPORTED),
            _ => fail(self, al::UNKNOWN_STATE),
        }
        self.sync_al_status();
    }

    fn sii_command(&mut self) {
        let control = usize::from(reg::SII_CONTROL);
        if self.mem[control + 1] & 0x01 != 0 {
            let word = usize::from(get16(&self.mem, usize::from(reg::SII_ADDRESS)));
            for i in 0..8 {
                self.mem[usize::from(reg::SII_DATA) + i] =
                    self.sii.get(word * 2 + i).copied().unwrap_or(0xFF);
            }
        }
        // Done, not busy; reads deliver 8 bytes.
        self.mem[control] = 0x40;
        self.mem[control + 1] = 0x00;
    }

    /// The synchronisation as the drive reports it in 0x1C32/0x1C33.
    fn sync_state(&self) -> SyncState {
        let sync0 = self.sync0();
        let supervisor = self.dc.as_ref().map(|d| d.supervisor).unwrap_or_default();
        SyncState {
            dc: self.dc.is_some(),
            sync0_cycle_ns: sync0.map(|s| u32::try_from(s.cycle).unwrap_or(u32::MAX)),
            guard_ns: sync0.map_or(0, |s| {
                (s.cycle as f64 * dc::SYNC_GUARD_CYCLE_FRACTION).round() as u32
            }),
            missed: supervisor.missed,
            late: supervisor.late,
            error: supervisor.fault_after_events.is_some(),
        }
    }

    /// The mailbox as after INIT: nothing queued, counters from the start.
    fn reset_mailbox(&mut self) {
        self.outbox.clear();
        self.last_sent = None;
        self.mailbox_counter = 0;
        self.last_request_counter = 0;
        self.repeat_request = false;
        self.repeat_ack = false;
    }

    /// A complete mailbox request in SM0: executed, its answer queued for SM1.
    fn mailbox(&mut self) {
        let (start, len, _) = self.sm(0);
        let start = usize::from(start);
        let req = self.mem[start..start + usize::from(len)].to_vec();
        self.set_sm_status(0, false);
        // ETG.1000.4 §5.6: a write with the counter of the previous one is the MainDevice
        // repeating a write whose working counter it lost; it is not executed twice.
        let counter = (req[5] >> 4) & 0x07;
        if counter != 0 && counter == self.last_request_counter {
            tracing::debug!(counter, "repeated mailbox write ignored");
            return;
        }
        self.last_request_counter = counter;
        if let Some(e) = self.emergency_for_sdo.take() {
            tracing::warn!(
                code = format_args!("{:#06x}", e.code),
                "emergency raised by the SDO request"
            );
            self.outbox.push_back(e.encode(0).to_vec());
        }
        let pre_op = self.al_state == al::PRE_OP;
        let sync = self.sync_state();
        self.app.set_sync_state(sync);
        self.outbox
            .extend(crate::coe::answer(&req, &mut self.app, pre_op));
        self.deliver();
    }

    /// Reads `out.len()` bytes at `addr` with the side effects of a read.
    fn read(&mut self, addr: u16, out: &mut [u8], or: bool) {
        let a = usize::from(addr);
        let system = usize::from(dc::reg::SYSTEM_TIME);
        if a < system + 8
            && a + out.len() > system
            && let Some(t) = self.system_time()
        {
            self.mem[system..system + 8].copy_from_slice(&t.to_le_bytes());
        }
        for (i, b) in out.iter_mut().enumerate() {
            let v = self.mem.get(a + i).copied().unwrap_or(0);
            if or {
                *b |= v;
            } else {
                *b = v;
            }
        }
        // Reading the last byte of a full SM1 mailbox empties it.
        let (start, len, on) = self.sm(1);
        let last = usize::from(start) + usize::from(len);
        if on && len > 0 && a < last && a + out.len() >= last && self.sm_status[1] & 0x08 != 0 {
            self.set_sm_status(1, false);
            self.deliver();
        }
    }

    /// A CoE emergency with `code`: before SAFE-OP (configuration) it is raised by the next SDO
    /// request, queued ahead of its response; from SAFE-OP on it is queued for the input
    /// mailbox at once, where the MainDevice finds it when it polls.
    pub fn emergency(&mut self, code: u16) {
        let e = Emergency::of_code(code);
        if self.al_state >= al::SAFE_OP {
            self.outbox.push_back(e.encode(0).to_vec());
            self.deliver();
        } else {
            self.emergency_for_sdo = Some(e);
        }
    }

    /// Every drive fault since the last call is sent as an emergency with its error code and
    /// error register, once the mailbox runs (PRE-OP and up; in INIT there is no mailbox).
    pub(crate) fn report_faults(&mut self) {
        let running = self.al_state >= al::PRE_OP && self.al_state != al::BOOT;
        let codes: Vec<u16> = self.app.take_faults().collect();
        if !running {
            return;
        }
        for code in codes {
            self.outbox
                .push_back(Emergency::of_code(code).encode(0).to_vec());
        }
        self.deliver();
    }

    /// Emergencies not yet in the input mailbox (waiting for an SDO request or for the
    /// mailbox to be read).
    pub fn emergencies_waiting(&self) -> usize {
        let queued = self
            .outbox
            .iter()
            .filter(|f| Emergency::decode(f).is_some())
            .count();
        queued + usize::from(self.emergency_for_sdo.is_some())
    }

    /// The input mailbox (SM1) holds a frame the MainDevice has not read.
    pub fn input_mailbox_full(&self) -> bool {
        self.sm_status[1] & 0x08 != 0
    }

    /// The frame in the input mailbox (SM1), if it is full.
    pub fn input_mailbox(&self) -> Option<&[u8]> {
        let (start, len, _) = self.sm(1);
        let s = usize::from(start);
        self.input_mailbox_full()
            .then(|| &self.mem[s..(s + usize::from(len)).min(MEM_LEN)])
    }

    /// Puts the oldest queued frame into SM1 when it is empty, with the next mailbox counter.
    fn deliver(&mut self) {
        let (start, len, on) = self.sm(1);
        if !on || self.input_mailbox_full() {
            return;
        }
        let Some(mut frame) = self.outbox.pop_front() else {
            return;
        };
        if frame.len() > usize::from(len) {
            tracing::error!(
                bytes = frame.len(),
                mailbox = len,
                "mailbox frame longer than the input mailbox: dropped"
            );
            return;
        }
        self.mailbox_counter = self.mailbox_counter % 7 + 1;
        frame[5] = (frame[5] & 0x8F) | (self.mailbox_counter << 4);
        self.put_in_mailbox(start, len, &frame);
        self.last_sent = Some(frame);
    }

    fn put_in_mailbox(&mut self, start: u16, len: u16, frame: &[u8]) {
        let start = usize::from(start);
        let area = &mut self.mem[start..start + usize::from(len)];
        area.fill(0);
        area[..frame.len()].copy_from_slice(frame);
        self.set_sm_status(1, true);
    }

    /// The MainDevice toggled SM1's repeat request (it lost the last frame read): the frame goes
    /// into the mailbox again, with its counter, and the repeat ack follows the request.
    fn repeat_requested(&mut self) {
        let at = usize::from(reg::SM) + 8 + 6;
        let request = self.mem[at] & 0x02 != 0;
        if request != self.repeat_request {
            self.repeat_request = request;
            let (start, len, on) = self.sm(1);
            if on
                && !self.input_mailbox_full()
                && let Some(frame) = self.last_sent.clone()
            {
                self.put_in_mailbox(start, len, &frame);
            }
            self.repeat_ack = request;
        }
        let ack = usize::from(reg::SM) + 8 + 7;
        self.mem[ack] = (self.mem[ack] & !0x02) | if self.repeat_ack { 0x02 } else { 0 };
    }

    /// Writes `data` at `addr` with the side effects of a write.
    fn write(&mut self, addr: u16, data: &[u8]) {
        let a = usize::from(addr);
        let end = (a + data.len()).min(MEM_LEN);
        if a >= MEM_LEN {
            return;
        }
        self.mem[a..end].copy_from_slice(&data[..end - a]);
        let touches = |lo: u16, hi: u16| a < usize::from(hi) && end > usize::from(lo);
        // Status registers are read-only for the MainDevice.
        if touches(reg::AL_STATUS, reg::AL_STATUS_CODE + 2) {
            self.sync_al_status();
        }
        if touches(reg::SM, reg::SM + 8 * 8) {
            for n in 0..8 {
                self.mem[usize::from(reg::SM) + 8 * n + 5] = self.sm_status[n];
                if !self.sm(n).2 {
                    self.set_sm_status(n, false);
                }
            }
            self.repeat_requested();
        }
        if touches(reg::AL_CONTROL, reg::AL_CONTROL + 1) {
            let control = get16(&self.mem, usize::from(reg::AL_CONTROL));
            self.request_state(control);
        }
        if touches(reg::SII_CONTROL + 1, reg::SII_CONTROL + 2) {
            self.sii_command();
        }
        if self.dc.is_some() {
            self.dc_write(&touches);
        }
        let (start, len, on) = self.sm(0);
        let last = usize::from(start) + usize::from(len);
        if on && len > 0 && a < last && end >= last && self.al_state != al::BOOT {
            self.set_sm_status(0, true);
            self.mailbox();
        }
    }

    fn get64(&self, at: u16) -> u64 {
        let a = usize::from(at);
        u64::from_le_bytes(self.mem[a..a + 8].try_into().unwrap_or([0; 8]))
    }

    /// The system time now (as the frame passes), if the ESC has a clock.
    fn system_time(&self) -> Option<u64> {
        let offset = self.get64(dc::reg::SYSTEM_TIME_OFFSET);
        self.dc.as_ref().map(|d| d.system(self.frame_ns, offset))
    }

    /// The system time this ESC's clock shows at segment time `t_ns`, if it has a clock.
    pub fn system_time_at(&self, t_ns: u64) -> Option<u64> {
        let offset = self.get64(dc::reg::SYSTEM_TIME_OFFSET);
        self.dc.as_ref().map(|d| d.system(t_ns, offset))
    }

    /// SYNC0 as the registers program it.
    pub fn sync0(&self) -> Option<Sync0> {
        self.dc.as_ref()?;
        Sync0::from_registers(
            self.mem[usize::from(dc::reg::ACTIVATION)],
            self.get64(dc::reg::SYNC0_START_TIME),
            get32(&self.mem, usize::from(dc::reg::SYNC0_CYCLE)),
        )
    }

    /// The distributed clock, if the ESC has one.
    pub fn dc(&self) -> Option<&DcUnit> {
        self.dc.as_ref()
    }

    pub fn dc_mut(&mut self) -> Option<&mut DcUnit> {
        self.dc.as_mut()
    }

    /// The side effects of a write to the DC registers.
    fn dc_write(&mut self, touches: &dyn Fn(u16, u16) -> bool) {
        let (frame_ns, return_ns, last) = (self.frame_ns, self.return_ns, self.last_in_chain);
        let offset = self.get64(dc::reg::SYSTEM_TIME_OFFSET);
        let delay = get32(&self.mem, usize::from(dc::reg::TRANSMISSION_DELAY));
        let written = self.get64(dc::reg::SYSTEM_TIME);
        let Some(unit) = self.dc.as_mut() else {
            return;
        };
        if touches(dc::reg::RECEIVE_TIME_PORT0, dc::reg::RECEIVE_TIME_PORT0 + 4) {
            let out = unit.local(frame_ns);
            // Port 1 sees the frame come back from the rest of the line; closed at the end.
            let back = if last {
                0
            } else {
                unit.local(return_ns) as u32
            };
            put32(
                &mut self.mem,
                usize::from(dc::reg::RECEIVE_TIME_PORT0),
                out as u32,
            );
            put32(
                &mut self.mem,
                usize::from(dc::reg::RECEIVE_TIME_PORT1),
                back,
            );
            put32(
                &mut self.mem,
                usize::from(dc::reg::RECEIVE_TIME_PORT1) + 4,
                0,
            );
            put32(
                &mut self.mem,
                usize::from(dc::reg::RECEIVE_TIME_PORT1) + 8,
                0,
            );
            let unit_at = usize::from(dc::reg::RECEIVE_TIME_UNIT);
            self.mem[unit_at..unit_at + 8].copy_from_slice(&out.to_le_bytes());
        }
        if touches(dc::reg::SYSTEM_TIME, dc::reg::SYSTEM_TIME + 8) {
            let difference = unit.compare(frame_ns, offset, delay, written);
            put32(
                &mut self.mem,
                usize::from(dc::reg::SYSTEM_TIME_DIFFERENCE),
                difference,
            );
        }
        if touches(dc::reg::ACTIVATION, dc::reg::ACTIVATION + 1) {
            unit.supervisor.restart();
        }
    }

    /// Outputs arrived in OP: the drive's check against SYNC0. Past the sync error counter's
    /// limit the drive faults with [`dc::ERROR_SYNC`]; returns whether it did.
    pub(crate) fn check_sync(&mut self) -> bool {
        if self.al_state != al::OP {
            return false;
        }
        let (Some(sync0), Some(system)) = (self.sync0(), self.system_time()) else {
            return false;
        };
        let enabled = self.app.state().is_enabled();
        let Some(unit) = self.dc.as_mut() else {
            return false;
        };
        let arrival = Arrival::of(sync0, system, unit.sync0_offset_ns);
        if !unit
            .supervisor
            .outputs(arrival, enabled, self.app.sync_error_limit())
        {
            return false;
        }
        self.latch_sync_error()
    }

    /// The drive latches its sync error (its counter starts over); whether it faulted now.
    fn latch_sync_error(&mut self) -> bool {
        if let Some(unit) = self.dc.as_mut() {
            unit.supervisor.restart_counter();
        }
        if self.app.state().is_fault() {
            return false;
        }
        self.app.fault(dc::ERROR_SYNC);
        true
    }

    /// The SYNC0 events fired by segment time `t_ns` without outputs count now, as a drive
    /// counts them on its SYNC0 interrupt (in OP, while enabled). Returns whether the drive
    /// faulted.
    pub(crate) fn check_sync_at(&mut self, t_ns: u64) -> bool {
        let Some((fired, _)) = self.sync0_fired_at(t_ns) else {
            return false;
        };
        let enabled = self.app.state().is_enabled();
        let limit = self.app.sync_error_limit();
        let Some(unit) = self.dc.as_mut() else {
            return false;
        };
        if !unit.supervisor.elapse(fired, enabled, limit) {
            return false;
        }
        self.latch_sync_error()
    }

    /// The emulator answered a frame only at segment time `t_ns`: the SYNC0 events fired by then
    /// are not counted against the MainDevice (see [`dc::SyncSupervisor::excuse`]).
    pub(crate) fn excuse_sync_until(&mut self, t_ns: u64) {
        if let Some((fired, _)) = self.sync0_fired_at(t_ns)
            && let Some(unit) = self.dc.as_mut()
        {
            unit.supervisor.excuse(fired);
        }
    }

    /// The segment time after which, without outputs, this drive's sync error counter passes
    /// its limit (in OP with SYNC0 running, while enabled), seen from segment time `t_ns`.
    pub fn sync_fault_due_ns(&self, t_ns: u64) -> Option<u64> {
        if !self.app.state().is_enabled() {
            return None;
        }
        let (fired, rel) = self.sync0_fired_at(t_ns)?;
        let sync0 = self.sync0()?;
        let due = self
            .dc
            .as_ref()?
            .supervisor
            .fault_event(self.app.sync_error_limit())?;
        // SYNC0 number `due` fires at rel = due · cycle; the clocks run within 100 ppm of the
        // segment's time, so the wake-up may come a little early and is then simply repeated.
        let ahead = due.saturating_sub(fired).saturating_mul(sync0.cycle);
        let into_cycle = rel % sync0.cycle;
        Some(t_ns + ahead.saturating_sub(into_cycle))
    }

    /// The number of the last SYNC0 fired by segment time `t_ns` and the time since the first
    /// [ns], in OP with SYNC0 running.
    fn sync0_fired_at(&self, t_ns: u64) -> Option<(u64, u64)> {
        if self.al_state != al::OP {
            return None;
        }
        let sync0 = self.sync0()?;
        let system = self.system_time_at(t_ns)?;
        let rel = sync0.since_start(system, self.dc.as_ref()?.sync0_offset_ns)?;
        Some((rel / sync0.cycle, rel))
    }

    /// `len` bytes at `ado` touch a mailbox that is not open yet (INIT, BOOT).
    fn mailbox_closed(&self, ado: u16, len: usize) -> bool {
        if self.al_state != al::INIT && self.al_state != al::BOOT {
            return false;
        }
        let (a, end) = (usize::from(ado), usize::from(ado) + len);
        (0..2).any(|n| {
            let (start, sm_len, on) = self.sm(n);
            let (s, e) = (usize::from(start), usize::from(start) + usize::from(sm_len));
            on && sm_len > 0 && a < e && end > s
        })
    }

    fn is_dc_register(ado: u16, len: usize) -> bool {
        let end = usize::from(ado) + len;
        usize::from(ado) < usize::from(reg::DC_END) && end > usize::from(reg::DC_FIRST)
    }

    /// A register datagram addressed to this ESC.
    fn register(&mut self, command: u8, ado: u16, data: &mut [u8], wkc: &mut u16) {
        if self.dc.is_none() && Self::is_dc_register(ado, data.len()) {
            // No DC unit: not addressed.
            return;
        }
        if self.mailbox_closed(ado, data.len()) {
            // The application opens the mailbox in PRE-OP: before, its sync managers do not
            // take a datagram.
            return;
        }
        match command {
            cmd::APRD | cmd::FPRD => {
                self.read(ado, data, false);
                *wkc += 1;
            }
            cmd::BRD => {
                self.read(ado, data, true);
                *wkc += 1;
            }
            cmd::APWR | cmd::FPWR | cmd::BWR => {
                self.write(ado, data);
                *wkc += 1;
            }
            cmd::APRW | cmd::FPRW | cmd::BRW => {
                let written = data.to_vec();
                self.read(ado, data, command == cmd::BRW);
                self.write(ado, &written);
                *wkc += 3;
            }
            _ => {}
        }
    }

    /// Logical datagram: the FMMUs map the logical address range onto physical memory.
    fn logical(&mut self, command: u8, address: u32, data: &mut [u8], wkc: &mut u16) {
        if self.al_state < al::SAFE_OP {
            return;
        }
        let (mut read, mut written) = (false, false);
        for n in 0..8 {
            let base = usize::from(reg::FMMU) + 16 * n;
            if self.mem[base + 12] & 0x01 == 0 {
                continue;
            }
            let log = get32(&self.mem, base);
            let len = u32::from(get16(&self.mem, base + 4));
            let phys = u32::from(get16(&self.mem, base + 8));
            let kind = self.mem[base + 11];
            let dg_end = address as u64 + data.len() as u64;
            let lo = u64::from(log).max(u64::from(address));
            let hi = (u64::from(log) + u64::from(len)).min(dg_end);
            if lo >= hi {
                continue;
            }
            let frame_at = (lo - u64::from(address)) as usize;
            let phys_at = (u64::from(phys) + lo - u64::from(log)) as usize;
            let n_bytes = (hi - lo) as usize;
            if phys_at + n_bytes > MEM_LEN {
                continue;
            }
            let is_read = kind & 0x01 != 0 && command != cmd::LWR;
            let is_write = kind & 0x02 != 0 && command != cmd::LRD;
            if is_read {
                let src = &self.mem[phys_at..phys_at + n_bytes];
                data[frame_at..frame_at + n_bytes].copy_from_slice(src);
                read = true;
            }
            if is_write {
                let src = &data[frame_at..frame_at + n_bytes];
                self.mem[phys_at..phys_at + n_bytes].copy_from_slice(src);
                written = true;
                let (sm2, sm2_len, _) = self.sm(2);
                let sm2 = usize::from(sm2);
                if phys_at < sm2 + usize::from(sm2_len) && phys_at + n_bytes > sm2 {
                    self.outputs_written = true;
                }
            }
        }
        if read {
            *wkc += 1;
        }
        if written {
            *wkc += 2;
        }
        if read || written {
            self.pd_touched = true;
        }
    }

    /// One datagram passing this ESC; `adp` is incremented as by a real ESC where the
    /// addressing mode says so.
    pub fn datagram(
        &mut self,
        command: u8,
        adp: &mut u16,
        ado: u16,
        data: &mut [u8],
        wkc: &mut u16,
    ) {
        match command {
            cmd::APRD | cmd::APWR | cmd::APRW => {
                if *adp == 0 {
                    self.register(command, ado, data, wkc);
                }
                *adp = adp.wrapping_add(1);
            }
            cmd::FPRD | cmd::FPWR | cmd::FPRW if *adp == self.station_address() => {
                self.register(command, ado, data, wkc);
            }
            cmd::BRD | cmd::BWR | cmd::BRW => {
                self.register(command, ado, data, wkc);
                *adp = adp.wrapping_add(1);
            }
            cmd::LRD | cmd::LWR | cmd::LRW => {
                let address = u32::from(*adp) | (u32::from(ado) << 16);
                self.logical(command, address, data, wkc);
            }
            cmd::ARMW => {
                if *adp == 0 {
                    self.register(cmd::APRD, ado, data, wkc);
                } else {
                    self.register(cmd::APWR, ado, data, wkc);
                }
                *adp = adp.wrapping_add(1);
            }
            cmd::FRMW => {
                if *adp == self.station_address() {
                    self.register(cmd::FPRD, ado, data, wkc);
                } else {
                    self.register(cmd::BWR, ado, data, wkc);
                }
            }
            _ => {}
        }
    }

    /// The sync-manager watchdog time (registers 0x0400 and 0x0420), when it is enabled for the
    /// outputs (sync manager 2 control bit 6) and not 0.
    pub fn sm_watchdog(&self) -> Option<Duration> {
        let divider = get16(&self.mem, usize::from(watchdog::DIVIDER));
        let steps = get16(&self.mem, usize::from(watchdog::SM_TIME));
        let enabled = self.mem[usize::from(reg::SM) + 8 * 2 + 4] & 0x40 != 0;
        (enabled && steps != 0)
            .then(|| Duration::from_nanos(watchdog::step_ns(divider) * u64::from(steps)))
    }

    /// When the sync-manager watchdog expires unless outputs come (OP, after the first outputs).
    pub fn watchdog_deadline(&self) -> Option<Instant> {
        if self.al_state != al::OP {
            return None;
        }
        Some(self.last_outputs_at? + self.sm_watchdog()?)
    }

    /// Outputs arrived at `now` (in OP): the watchdog starts again.
    pub(crate) fn outputs_arrived(&mut self, now: Instant) {
        if self.al_state == al::OP {
            self.last_outputs_at = Some(now);
        }
    }

    /// At `now`, past the watchdog deadline: the outputs go to the safe state (the drive
    /// switches off, as when it leaves OP) and the ESC to SAFE-OP with AL status code 0x001B,
    /// latched until the MainDevice acknowledges it. Returns whether it expired.
    pub(crate) fn check_watchdog(&mut self, now: Instant) -> bool {
        let Some(due) = self.watchdog_deadline() else {
            return false;
        };
        if now < due {
            return false;
        }
        self.watchdog_expiries.push(due);
        self.al_state = al::SAFE_OP;
        self.al_error = true;
        self.al_code = al::SYNC_MANAGER_WATCHDOG;
        self.sync_al_status();
        self.last_outputs_at = None;
        self.app.connection_lost();
        true
    }

    /// When the sync-manager watchdog expired (the deadline, i.e. last outputs + watchdog time),
    /// every time it did.
    pub fn watchdog_expiries(&self) -> &[Instant] {
        &self.watchdog_expiries
    }

    pub fn al_status_code(&self) -> u16 {
        self.al_code
    }

    /// The sync manager 2 (outputs) image, as the application sees it.
    pub fn output_image(&self) -> &[u8] {
        let (start, len, _) = self.sm(2);
        let s = usize::from(start).min(MEM_LEN);
        &self.mem[s..(s + usize::from(len)).min(MEM_LEN)]
    }

    /// Runs the application over one bus cycle: outputs in, shaft state latched into inputs.
    pub(crate) fn take_outputs(&mut self) -> Option<f64> {
        let operational = self.al_state == al::OP;
        let (start, len, _) = self.sm(2);
        let s = usize::from(start).min(MEM_LEN);
        let e = (s + usize::from(len)).min(MEM_LEN);
        let (app, mem) = (&mut self.app, &self.mem);
        app.take_outputs(&mem[s..e], operational)
    }

    pub(crate) fn latch_inputs(&mut self, q: f64, qdot: f64, applied: f64) {
        self.shaft = (q, qdot, applied);
        let (start, len, _) = self.sm(3);
        let s = usize::from(start).min(MEM_LEN);
        let e = (s + usize::from(len)).min(MEM_LEN);
        let (app, mem) = (&mut self.app, &mut self.mem);
        app.latch_inputs(q, qdot, applied, &mut mem[s..e]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::od::abort;
    use delta_config::EthercatSection;

    fn esc() -> Esc {
        let app = DriveApp::new(
            EthercatSection::shipped().drives[0].clone(),
            delta_config::PdoProfile::builtin(delta_config::ethercat_profile::FLEXIBLE).unwrap(),
            1,
            4,
        );
        Esc::new(app, 1, true, Some(DcUnit::new(0, 0.0)))
    }

    /// One auto-increment datagram to the first ESC; returns the data and working counter.
    fn datagram(e: &mut Esc, command: u8, ado: u16, data: &[u8]) -> (Vec<u8>, u16) {
        let (mut d, mut adp, mut wkc) = (data.to_vec(), 0u16, 0u16);
        e.datagram(command, &mut adp, ado, &mut d, &mut wkc);
        (d, wkc)
    }

    /// Sync managers 0 and 1 as the SII describes them.
    fn configure_mailbox(e: &mut Esc) {
        for (n, start, control) in [
            (0u16, MBX_OUT_ADDR, SM_CONTROL_MBX_OUT),
            (1, MBX_IN_ADDR, SM_CONTROL_MBX_IN),
        ] {
            let mut sm = start.to_le_bytes().to_vec();
            sm.extend_from_slice(&MBX_LEN.to_le_bytes());
            sm.extend_from_slice(&[control, 0, 0x01, 0]);
            datagram(e, cmd::APWR, reg::SM + 8 * n, &sm);
        }
    }

    fn request_state(e: &mut Esc, state: u8) {
        datagram(e, cmd::APWR, reg::AL_CONTROL, &[state, 0]);
    }

    /// Writes a mailbox frame into SM0 (padded to the mailbox); the working counter.
    fn send(e: &mut Esc, frame: &[u8]) -> u16 {
        let mut f = frame.to_vec();
        f.resize(usize::from(MBX_LEN), 0);
        datagram(e, cmd::APWR, MBX_OUT_ADDR, &f).1
    }

    /// The frame in SM1 if it is full, read as a MainDevice reads it (which empties it).
    fn receive(e: &mut Esc) -> Option<Vec<u8>> {
        let (status, _) = datagram(e, cmd::APRD, reg::SM + 8 + 5, &[0]);
        if status[0] & 0x08 == 0 {
            return None;
        }
        let (frame, _) = datagram(e, cmd::APRD, MBX_IN_ADDR, &[0; MBX_LEN as usize]);
        Some(frame)
    }

    fn upload(index: u16, sub: u8, counter: u8) -> Vec<u8> {
        let mut body = vec![0x40];
        body.extend_from_slice(&index.to_le_bytes());
        body.extend_from_slice(&[sub, 0, 0, 0, 0]);
        let mut f = crate::coe::coe_frame(crate::coe::SERVICE_SDO_REQUEST, &body);
        f[5] |= counter << 4;
        f
    }

    fn service(frame: &[u8]) -> u16 {
        get16(frame, 6) >> 12
    }

    fn counter(frame: &[u8]) -> u8 {
        (frame[5] >> 4) & 0x07
    }

    #[test]
    fn the_mailbox_opens_in_pre_op_and_an_abort_is_an_sdo_request() {
        let mut e = esc();
        configure_mailbox(&mut e);
        assert_eq!(send(&mut e, &upload(0x6041, 0, 1)), 0, "INIT: no mailbox");
        assert_eq!(receive(&mut e), None);
        request_state(&mut e, al::PRE_OP);
        assert_eq!(e.al_state(), al::PRE_OP);
        assert_eq!(send(&mut e, &upload(0x6041, 0, 1)), 1);
        let r = receive(&mut e).expect("a response");
        assert_eq!(service(&r), crate::coe::SERVICE_SDO_RESPONSE);
        assert_eq!(get16(&r, 12), 0x0240, "switch on disabled, by itself");
        assert_eq!(send(&mut e, &upload(0x2FFF, 0, 2)), 1);
        let r = receive(&mut e).expect("an abort");
        assert_eq!(service(&r), crate::coe::SERVICE_SDO_REQUEST);
        assert_eq!((r[8], get32(&r, 12)), (0x80, abort::NO_OBJECT));
    }

    #[test]
    fn an_emergency_is_a_frame_of_its_own_behind_the_pending_response_and_can_be_repeated() {
        let mut e = esc();
        configure_mailbox(&mut e);
        request_state(&mut e, al::PRE_OP);
        send(&mut e, &upload(0x1001, 0, 1));
        // The drive faults while its response waits in SM1.
        e.app.fault(0x7500);
        e.report_faults();
        assert_eq!(e.emergencies_waiting(), 1);
        let response = receive(&mut e).expect("the response first");
        assert_eq!(service(&response), crate::coe::SERVICE_SDO_RESPONSE);
        assert_eq!(response[12], 0, "no error when it was answered");
        let emergency = receive(&mut e).expect("then the emergency");
        let decoded = Emergency::decode(&emergency).expect("an emergency");
        assert_eq!((decoded.code, decoded.register), (0x7500, 0x01));
        assert_eq!(counter(&emergency), counter(&response) % 7 + 1);
        assert_eq!(receive(&mut e), None);
        // The MainDevice lost it: it toggles the repeat request, the drive puts it in again
        // (same counter) and toggles the repeat ack.
        datagram(&mut e, cmd::APWR, reg::SM + 8 + 6, &[0x03]);
        let (pdi, _) = datagram(&mut e, cmd::APRD, reg::SM + 8 + 7, &[0]);
        assert_eq!(pdi[0] & 0x02, 0x02, "repeat ack");
        assert_eq!(receive(&mut e), Some(emergency));
        // 0x1001 holds the error register now.
        send(&mut e, &upload(0x1001, 0, 2));
        assert_eq!(receive(&mut e).expect("a response")[12], 0x01);
        // A write with the counter of the previous one is a repeated write: not executed again.
        send(&mut e, &upload(0x1001, 0, 2));
        assert_eq!(receive(&mut e), None);
        send(&mut e, &upload(0x1001, 0, 3));
        assert!(receive(&mut e).is_some());
    }

    #[test]
    fn sync_manager_parameters_report_dc_sync0_and_its_cycle() {
        let mut e = esc();
        configure_mailbox(&mut e);
        request_state(&mut e, al::PRE_OP);
        let read = |e: &mut Esc, sub: u8, counter: u8| {
            send(e, &upload(crate::od::SM_OUTPUT_PARAMETER, sub, counter));
            get32(&receive(e).expect("a response"), 12)
        };
        assert_eq!(read(&mut e, 1, 1), 0, "free run before SYNC0 is programmed");
        assert_eq!(
            read(&mut e, 4, 2),
            0x0005,
            "free run and DC SYNC0 supported"
        );
        datagram(
            &mut e,
            cmd::APWR,
            dc::reg::SYNC0_CYCLE,
            &500_000u32.to_le_bytes(),
        );
        datagram(&mut e, cmd::APWR, dc::reg::ACTIVATION, &[0x03]);
        assert_eq!(read(&mut e, 1, 3), 2, "DC SYNC0");
        assert_eq!(read(&mut e, 2, 4), 500_000);
        assert_eq!(read(&mut e, 6, 5), 50_000, "the guard before SYNC0");
        assert_eq!(read(&mut e, 32, 6), 0, "no sync error");
    }

    #[test]
    fn the_sii_carries_its_checksum_and_version() {
        let sii = sii_image(0x0de1, 0x0402, 7, crate::od::DEVICE_NAME);
        // A CRC over its data followed by the CRC is 0.
        assert_eq!(sii_checksum(&sii[..15]), 0);
        assert_eq!(sii[15], 0);
        assert_ne!(sii[14], 0, "not left empty");
        assert_eq!(get16(&sii, 0x3F * 2), SII_VERSION);
        assert_eq!(get32(&sii, 0x0C * 2), REVISION);
        // A changed configuration word no longer matches.
        let mut bad = sii.clone();
        bad[4] ^= 0x01;
        assert_ne!(sii_checksum(&bad[..15]), 0);
    }
}
