//! A segment of emulated drives: the frames' path through the ESCs in bus order, the shafts (the
//! Delta plant of CONTROL.md §3.2 for joints 0–2, a plain inertia for any further drive), and the
//! fault knobs (drop or delay replies, a drive fault with an error code, unplug and re-plug).
//!
//! Distributed clocks: every drive has a clock (see `crate::dc`) unless the segment is made
//! without ([`Segment::set_distributed_clocks`]). The segment's time is wall time since the
//! segment was made, or a [`LockstepClock`] the test moves. A frame passes drive i
//! [`HOP_NS`]·i after it entered the segment, and comes back through it on its way out again.
//! With SYNC0 programmed, each drive checks that outputs come within its window of SYNC0 and
//! faults with a sync error ([`crate::dc::ERROR_SYNC`]) when they do not.
//!
//! Clocking: every frame whose logical datagram exchanged process data with a drive is one bus
//! cycle. The reply carries the inputs latched at the end of the previous cycle (the state at
//! t_k); the outputs it brought are then applied over [t_k, t_{k+1}): the plant is stepped once,
//! and the new state is latched for the next frame. A stalled MainDevice thus pauses the
//! emulated drives, like `delta-sim-io`'s plant.
//!
//! Belts: a drive whose auxiliary encoder input reads a conveyor ([`Segment::set_belt`]) has
//! that conveyor's simulated belt (`delta_conveyor::BeltMotion`, as `delta-sim-io` runs it),
//! stepped with the plant on the same bus cycles; its count is latched with the shafts into
//! 0x60E4:01, so the frame that brings state k brings the belt count of t_k too.

use crate::dc::{self, DcUnit, HOP_NS, LockstepClock};
use crate::drive::{DriveApp, ERROR_PLANT, OverCeiling};
use crate::esc::Esc;
use crate::od;
use delta_config::{DriveEntry, PdoProfile, ethercat_profile};
use delta_conveyor::BeltMotion;
use delta_ethercat_io::pdo::{RX_PDO, TX_PDO};
use delta_robot::Vector3;
use delta_robot::plant::Plant;
use std::time::{Duration, Instant};
use thiserror::Error;

/// EtherCAT's EtherType.
pub const ETHERTYPE: u16 = 0x88A4;
/// Inertia of a drive beyond the three joints (a free rotor) [kg·m²].
pub const FREE_ROTOR_INERTIA: f64 = 0.01;

#[derive(Debug, Error)]
pub enum SegmentError {
    #[error("a segment needs 1 to 16 drives, got {0}")]
    DriveCount(usize),
    #[error("drive {index}: no such drive (the segment has {count})")]
    NoSuchDrive { index: usize, count: usize },
    #[error(
        "drive {index}: PDO profile {profile:?} is not defined (defined: the built-in {:?} and \
         [[ethercat.profiles]])",
        PdoProfile::BUILTIN
    )]
    UnknownProfile { index: usize, profile: String },
    #[error(
        "PDO profile {profile:?}: {what} = {value:#x} is not one the emulated drive serves \
         (allowed: {allowed})"
    )]
    Unservable {
        profile: String,
        what: String,
        value: u32,
        allowed: &'static str,
    },
}

/// Whether the emulated drive can be a drive of `p`: its PDOs are the dictionary's mapping
/// objects, and every entry is an object of the dictionary, mappable that way, of its length.
pub fn check_profile(p: &PdoProfile) -> Result<(), SegmentError> {
    let unservable = |what: String, value: u32, allowed| SegmentError::Unservable {
        profile: p.name.clone(),
        what,
        value,
        allowed,
    };
    if p.rx_pdo != RX_PDO {
        return Err(unservable("rx_pdo".into(), u32::from(p.rx_pdo), "0x1600"));
    }
    if p.tx_pdo != TX_PDO {
        return Err(unservable("tx_pdo".into(), u32::from(p.tx_pdo), "0x1a00"));
    }
    for (leaf, list, direction) in [
        ("outputs", &p.outputs, od::Pdo::Rx),
        ("inputs", &p.inputs, od::Pdo::Tx),
    ] {
        for (i, e) in list.iter().enumerate() {
            let ok = od::entry(e.index, e.sub)
                .is_ok_and(|s| s.pdo == direction && s.data_type.bits() == u16::from(e.bits));
            if !ok {
                return Err(unservable(
                    format!("{leaf}[{i}]"),
                    e.raw(),
                    "objects of the emulator's dictionary mappable in that direction, at their \
                     bit length (`delta-ecat-esi` lists them)",
                ));
            }
        }
    }
    Ok(())
}

/// The fault knobs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Knobs {
    /// Replies still to drop (the frame is processed, its reply lost).
    pub drop_replies: u64,
    /// Every reply is held this long before it is sent.
    pub reply_delay: Duration,
}

/// What happened to one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Not an EtherCAT frame, or one of our own replies.
    Ignored,
    /// Unplugged: the frame went nowhere.
    Lost,
    /// Processed; the reply was dropped by the knob.
    Dropped,
    /// Processed; the reply is in the buffer.
    Reply,
}

/// Counters of a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    pub frames: u64,
    pub replies: u64,
    pub dropped: u64,
    pub lost: u64,
    /// Bus cycles (frames that exchanged process data).
    pub cycles: u64,
}

/// A free rotor (drives beyond the plant's three joints).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Rotor {
    q: f64,
    qdot: f64,
    applied: f64,
}

/// N drives in a line, and their shafts.
#[derive(Debug)]
pub struct Segment {
    escs: Vec<Esc>,
    entries: Vec<DriveEntry>,
    plant: Plant,
    period_s: f64,
    rotors: Vec<Rotor>,
    plugged: bool,
    pub knobs: Knobs,
    stats: Stats,
    plant_fault: Option<String>,
    /// Wall time zero of the segment's time.
    epoch: Instant,
    lockstep: Option<LockstepClock>,
    distributed_clocks: bool,
    /// Every drive's sync error counter limit (0x10F1:02) at power-on.
    sync_error_limit: u16,
    /// Per drive: the SYNC0 offset knob [ns] (kept over power cycles).
    sync0_offsets: Vec<i64>,
    /// Per drive: the ceiling of its 0x10F1:02 (kept over power cycles).
    sync_error_limit_ceilings: Vec<Option<(u16, OverCeiling)>>,
    /// Per drive: the AL state it refuses and the AL status code it refuses it with, and the
    /// objects it does not have (kept over power cycles).
    refusals: Vec<Option<(u8, u16)>>,
    missing_objects: Vec<Vec<u16>>,
    /// Per drive: the PDO profile it is (kept over power cycles).
    profiles: Vec<PdoProfile>,
    /// Per drive: the most entries its mapping objects keep (kept over power cycles).
    mapping_caps: Vec<Option<u8>>,
    /// Per drive: the belt whose encoder is wired to its auxiliary input. The belt runs on
    /// through a power cycle of the drives (only the bus cycles step it).
    belts: Vec<Option<BeltMotion>>,
}

impl Segment {
    /// `drives[i]` is the drive at bus position i (its `joint` names the plant joint; drives
    /// beyond the third are free rotors), of the PDO profile its entry names: a built-in one or
    /// one of `profiles` (`[[ethercat.profiles]]`). `plant` is stepped once per bus cycle of
    /// `period_s`.
    pub fn new(
        drives: &[DriveEntry],
        profiles: &[PdoProfile],
        plant: Plant,
        period_s: f64,
    ) -> Result<Self, SegmentError> {
        if drives.is_empty() || drives.len() > 16 {
            return Err(SegmentError::DriveCount(drives.len()));
        }
        let profiles = drives
            .iter()
            .enumerate()
            .map(|(index, d)| {
                let p = ethercat_profile::of_drive(&d.profile, d.belt_encoder.is_some(), profiles)
                    .ok_or_else(|| SegmentError::UnknownProfile {
                        index,
                        profile: d.profile.clone(),
                    })?;
                check_profile(&p)?;
                Ok(p)
            })
            .collect::<Result<Vec<_>, SegmentError>>()?;
        let mut s = Self {
            escs: Vec::new(),
            entries: drives.to_vec(),
            plant,
            period_s,
            rotors: vec![Rotor::default(); drives.len()],
            plugged: true,
            knobs: Knobs::default(),
            stats: Stats::default(),
            plant_fault: None,
            epoch: Instant::now(),
            lockstep: None,
            distributed_clocks: true,
            sync_error_limit: dc::SYNC_ERROR_LIMIT,
            sync0_offsets: vec![0; drives.len()],
            sync_error_limit_ceilings: vec![None; drives.len()],
            refusals: vec![None; drives.len()],
            missing_objects: vec![Vec::new(); drives.len()],
            profiles,
            mapping_caps: vec![None; drives.len()],
            belts: vec![None; drives.len()],
        };
        s.power_on();
        Ok(s)
    }

    fn power_on(&mut self) {
        let n = self.entries.len();
        self.escs = self
            .entries
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let serial = i as u32 + 1;
                let clock = self.distributed_clocks.then(|| {
                    // Each ESC's clock counts from its own power-on value.
                    let mut u = DcUnit::new(u64::from(serial) * 1_000_000_007, dc::default_ppm(i));
                    u.sync0_offset_ns = self.sync0_offsets[i];
                    u
                });
                let mut app = DriveApp::new(
                    e.clone(),
                    self.profiles[i].clone(),
                    serial,
                    self.sync_error_limit,
                );
                app.set_sync_error_limit_ceiling(self.sync_error_limit_ceilings[i]);
                for &index in &self.missing_objects[i] {
                    app.remove_object(index);
                }
                app.cap_mapping(self.mapping_caps[i]);
                let mut esc = Esc::new(app, serial, i + 1 == n, clock);
                esc.set_refusal(self.refusals[i]);
                esc
            })
            .collect();
        self.plant.set_brakes(true);
        self.latch_all();
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn drives(&self) -> usize {
        self.escs.len()
    }

    pub fn esc(&self, i: usize) -> Option<&Esc> {
        self.escs.get(i)
    }

    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// Why the plant stopped (it left the workspace), if it did.
    pub fn plant_fault(&self) -> Option<&str> {
        self.plant_fault.as_deref()
    }

    /// Puts drive `index` (bus position) into fault with `code` (0x603F).
    pub fn fault_drive(&mut self, index: usize, code: u16) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        esc.app.fault(code);
        esc.report_faults();
        tracing::warn!(
            drive = index,
            code = format_args!("{code:#06x}"),
            "drive fault injected"
        );
        Ok(())
    }

    /// Drive `index` (bus position) sends a CoE emergency with `code`: raised by its next SDO
    /// request while it is being configured (queued ahead of the response), queued for its
    /// input mailbox at once in SAFE-OP and OP.
    pub fn emergency(&mut self, index: usize, code: u16) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        esc.emergency(code);
        tracing::warn!(
            drive = index,
            code = format_args!("{code:#06x}"),
            "CoE emergency injected"
        );
        Ok(())
    }

    /// Drive `index` (bus position) becomes a drive of PDO `profile` (the MainDevice may expect
    /// another: a mismatch), kept across power cycles. The segment is powered on anew, as after
    /// swapping the drive: for before a MainDevice starts.
    pub fn serve_profile(&mut self, index: usize, profile: PdoProfile) -> Result<(), SegmentError> {
        let count = self.escs.len();
        if index >= count {
            return Err(SegmentError::NoSuchDrive { index, count });
        }
        check_profile(&profile)?;
        tracing::info!(drive = index, profile = %profile.name, "PDO profile");
        self.profiles[index] = profile;
        self.power_on();
        Ok(())
    }

    /// The encoder of `belt` is wired to the auxiliary input of drive `index` (bus position):
    /// the belt is stepped every bus cycle from now on, and its count is the drive's 0x60E4:01.
    pub fn set_belt(&mut self, index: usize, belt: BeltMotion) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let slot = self
            .belts
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        *slot = Some(belt);
        self.latch_all();
        Ok(())
    }

    /// The belt at drive `index`'s auxiliary input, if one is wired.
    pub fn belt(&self, index: usize) -> Option<&BeltMotion> {
        self.belts.get(index).and_then(Option::as_ref)
    }

    /// The PDO profile of drive `index` (bus position).
    pub fn profile(&self, index: usize) -> Option<&PdoProfile> {
        self.profiles.get(index)
    }

    /// Drive `index` (bus position) takes at most `ceiling` into its sync error counter limit
    /// (0x10F1:02), a larger write meeting `over`; kept across power cycles.
    pub fn cap_sync_error_limit(
        &mut self,
        index: usize,
        ceiling: u16,
        over: OverCeiling,
    ) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        esc.app.set_sync_error_limit_ceiling(Some((ceiling, over)));
        self.sync_error_limit_ceilings[index] = Some((ceiling, over));
        Ok(())
    }

    /// Drive `index` (bus position) refuses every request of AL state `state` with AL status
    /// code `code` (a drive whose configuration does not fit it); kept across power cycles.
    pub fn refuse_state(&mut self, index: usize, state: u8, code: u16) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        esc.set_refusal(Some((state, code)));
        self.refusals[index] = Some((state, code));
        tracing::warn!(
            drive = index,
            state,
            code = format_args!("{code:#06x}"),
            "AL state refused"
        );
        Ok(())
    }

    /// Drive `index` (bus position) does not have object `object` (an optional one); kept
    /// across power cycles.
    pub fn remove_object(&mut self, index: usize, object: u16) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        esc.app.remove_object(object);
        self.missing_objects[index].push(object);
        tracing::warn!(
            drive = index,
            object = format_args!("{object:#06x}"),
            "object removed"
        );
        Ok(())
    }

    /// Drive `index` (bus position) keeps at most `entries` in each mapping object: a larger
    /// count written to sub-index 0 is taken as `entries`, without an abort (some drives do
    /// that; only a read-back shows it). Kept across power cycles.
    pub fn cap_mapping(&mut self, index: usize, entries: u8) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        esc.app.cap_mapping(Some(entries));
        self.mapping_caps[index] = Some(entries);
        Ok(())
    }

    /// Drive `index` (bus position) holds `permille` in its max torque 0x6072 (as its own
    /// configuration tool would have set it), until it is power-cycled.
    pub fn set_max_torque(&mut self, index: usize, permille: u16) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        let _ = esc
            .app
            .sdo_write(crate::od::MAX_TORQUE, 0, u32::from(permille), 2, true);
        Ok(())
    }

    /// Drives with (default) or without distributed clocks; the drives are power-cycled.
    pub fn set_distributed_clocks(&mut self, on: bool) {
        self.distributed_clocks = on;
        self.power_on();
    }

    /// The segment's time follows `clock` instead of wall time.
    pub fn set_lockstep_clock(&mut self, clock: LockstepClock) {
        self.lockstep = Some(clock);
    }

    /// The sync error counter limit of every drive (a drive's 0x10F1:02), now and after a
    /// power cycle (the value the drives ship with; a MainDevice may write another by SDO).
    pub fn set_sync_error_limit(&mut self, limit: u16) {
        self.sync_error_limit = limit;
        for esc in &mut self.escs {
            esc.app.set_sync_error_limit(limit);
        }
    }

    /// When, without process data, the first drive's sync error counter passes its limit.
    pub fn next_sync_fault_due(&self, now: Instant) -> Option<Instant> {
        let t = self.time_ns(now);
        let due = self
            .escs
            .iter()
            .filter_map(|e| e.sync_fault_due_ns(t))
            .min()?;
        Some(now + Duration::from_nanos(due.saturating_sub(t)))
    }

    /// The reply to a frame that arrived at `arrived` went out only at `answered` (this process
    /// was not scheduled in between): the SYNC0 events of that delay are the emulator's, not the
    /// MainDevice's, which waits for the reply before its next cycle.
    pub fn answered_late(&mut self, arrived: Instant, answered: Instant) {
        if answered <= arrived {
            return;
        }
        let t = self.time_ns(answered);
        for esc in &mut self.escs {
            esc.excuse_sync_until(t);
        }
    }

    /// Counts the SYNC0 events that fired by `now` without process data, as the drives do on
    /// their SYNC0 interrupt: a drive past its limit faults with [`dc::ERROR_SYNC`]. Returns how
    /// many faulted.
    pub fn check_sync_errors(&mut self, now: Instant) -> usize {
        let t = self.time_ns(now);
        let mut faulted = 0;
        for (i, esc) in self.escs.iter_mut().enumerate() {
            if esc.check_sync_at(t) {
                faulted += 1;
                tracing::warn!(
                    drive = i,
                    code = format_args!("{:#06x}", dc::ERROR_SYNC),
                    "sync error: SYNC0 events without process data past the limit; drive fault"
                );
            }
        }
        self.report_faults();
        faulted
    }

    /// Every drive sends the emergencies of its new faults.
    fn report_faults(&mut self) {
        for esc in &mut self.escs {
            esc.report_faults();
        }
    }

    /// Drive `index` (bus position) fires its SYNC0 `offset_ns` after the programmed grid.
    pub fn shift_sync0(&mut self, index: usize, offset_ns: i64) -> Result<(), SegmentError> {
        let count = self.escs.len();
        let esc = self
            .escs
            .get_mut(index)
            .ok_or(SegmentError::NoSuchDrive { index, count })?;
        self.sync0_offsets[index] = offset_ns;
        if let Some(u) = esc.dc_mut() {
            u.sync0_offset_ns = offset_ns;
        }
        tracing::warn!(drive = index, offset_ns, "SYNC0 of the drive shifted");
        Ok(())
    }

    /// The segment's time at wall time `now` [ns].
    pub fn time_ns(&self, now: Instant) -> u64 {
        match &self.lockstep {
            Some(c) => c.now_ns(),
            None => now.saturating_duration_since(self.epoch).as_nanos() as u64,
        }
    }

    /// Pulls the cable: frames go nowhere.
    pub fn unplug(&mut self) {
        self.plugged = false;
        tracing::warn!("segment unplugged");
    }

    /// Plugs the cable back in. The drives were without power meanwhile: they come back as at
    /// power-on (INIT, no station address, default mapping, CiA 402 switch on disabled); the
    /// arms stayed on their brakes.
    pub fn plug(&mut self) {
        if !self.plugged {
            self.power_on();
            self.plugged = true;
            tracing::warn!("segment plugged in again (drives power-cycled)");
        }
    }

    pub fn is_plugged(&self) -> bool {
        self.plugged
    }

    fn latch_all(&mut self) {
        // The belts' counts at t_k into 0x60E4:01, beside the shafts' state of t_k.
        for (esc, belt) in self.escs.iter_mut().zip(&self.belts) {
            if let Some(b) = belt {
                esc.app.set_additional_position(b.count().0);
            }
        }
        let s = self.plant.measure();
        let applied = *self.plant.last_applied();
        for (i, esc) in self.escs.iter_mut().enumerate() {
            let j = usize::from(self.entries[i].joint);
            let (q, qdot, tau) = if i < 3 && j < 3 {
                (s.q[j], s.qdot[j], applied[j])
            } else {
                let r = self.rotors[i];
                (r.q, r.qdot, r.applied)
            };
            esc.latch_inputs(q, qdot, tau);
        }
    }

    /// One bus cycle of the drives' applications and shafts.
    fn cycle(&mut self) {
        self.stats.cycles += 1;
        let mut tau = Vector3::zeros();
        let mut joints_enabled = 0usize;
        for i in 0..self.escs.len() {
            let cmd = self.escs[i].take_outputs();
            let j = usize::from(self.entries[i].joint);
            if i < 3 && j < 3 {
                if let Some(t) = cmd {
                    tau[j] = t;
                    joints_enabled += 1;
                }
            } else {
                let r = &mut self.rotors[i];
                r.applied = cmd.unwrap_or(0.0);
                if cmd.is_none() {
                    r.qdot = 0.0;
                }
                r.qdot += r.applied / FREE_ROTOR_INERTIA * self.period_s;
                r.q += r.qdot * self.period_s;
            }
        }
        // The belts run whatever the drives do (their motors are the conveyors' own).
        for belt in self.belts.iter_mut().flatten() {
            belt.step();
        }
        // The plant's brakes are one: released only while all three joints' drives are enabled.
        self.plant.set_brakes(joints_enabled < 3);
        if self.plant_fault.is_none()
            && let Err(e) = self.plant.step(&tau)
        {
            tracing::error!("plant: {e}; all drives fault");
            self.plant_fault = Some(e.to_string());
        }
        if self.plant_fault.is_some() {
            self.plant.set_brakes(true);
            for esc in &mut self.escs {
                if !esc.app.state().is_fault() {
                    esc.app.fault(ERROR_PLANT);
                }
            }
        }
        self.latch_all();
    }

    /// The earliest sync-manager watchdog deadline of the drives (when outputs must come).
    pub fn next_watchdog_deadline(&self) -> Option<Instant> {
        self.escs.iter().filter_map(Esc::watchdog_deadline).min()
    }

    /// Expires the sync-manager watchdogs due at `now`: those drives switch off, and the brakes
    /// hold the arms. Returns how many expired.
    pub fn check_watchdogs(&mut self, now: Instant) -> usize {
        let mut expired = 0;
        for (i, esc) in self.escs.iter_mut().enumerate() {
            if esc.check_watchdog(now) {
                expired += 1;
                tracing::warn!(
                    drive = i,
                    "sync-manager watchdog expired: outputs in the safe state, SAFE-OP (0x001b)"
                );
            }
        }
        if expired > 0 {
            self.plant.set_brakes(true);
            self.report_faults();
        }
        expired
    }

    /// Processes one Ethernet frame now; the reply (when there is one) is written to `reply`.
    pub fn process(&mut self, frame: &[u8], reply: &mut Vec<u8>) -> Outcome {
        self.process_at(frame, reply, Instant::now())
    }

    /// Processes one Ethernet frame arriving at `now` (the watchdogs due by then expire first).
    pub fn process_at(&mut self, frame: &[u8], reply: &mut Vec<u8>, now: Instant) -> Outcome {
        if frame.len() < 16 || u16::from_be_bytes([frame[12], frame[13]]) != ETHERTYPE {
            return Outcome::Ignored;
        }
        // Our own replies carry the locally administered bit in the source address.
        if frame[6] & 0x02 != 0 {
            return Outcome::Ignored;
        }
        self.stats.frames += 1;
        if !self.plugged {
            self.stats.lost += 1;
            return Outcome::Lost;
        }
        reply.clear();
        reply.extend_from_slice(frame);
        reply[6] |= 0x02;
        let header = u16::from_le_bytes([reply[14], reply[15]]);
        let payload_len = usize::from(header & 0x07FF);
        let kind = header >> 12;
        if kind != 1 || 16 + payload_len > reply.len() {
            return Outcome::Ignored;
        }
        self.check_watchdogs(now);
        self.check_sync_errors(now);
        let t = self.time_ns(now);
        let last = self.escs.len() as u64 - 1;
        for (i, esc) in self.escs.iter_mut().enumerate() {
            esc.pd_touched = false;
            esc.outputs_written = false;
            let i = i as u64;
            esc.frame_ns = t + i * HOP_NS;
            // Out to the end of the line and back through the drives after this one.
            esc.return_ns = t + (2 * last - i) * HOP_NS;
        }
        let mut at = 16;
        let end = 16 + payload_len;
        while at + 12 <= end {
            let command = reply[at];
            let mut adp = u16::from_le_bytes([reply[at + 2], reply[at + 3]]);
            let ado = u16::from_le_bytes([reply[at + 4], reply[at + 5]]);
            let flags = u16::from_le_bytes([reply[at + 6], reply[at + 7]]);
            let len = usize::from(flags & 0x07FF);
            let more = flags & 0x8000 != 0;
            let data_at = at + 10;
            if data_at + len + 2 > end {
                break;
            }
            let mut wkc = u16::from_le_bytes([reply[data_at + len], reply[data_at + len + 1]]);
            {
                let (_, rest) = reply.split_at_mut(data_at);
                let data = &mut rest[..len];
                for esc in &mut self.escs {
                    esc.datagram(command, &mut adp, ado, data, &mut wkc);
                }
            }
            reply[at + 2..at + 4].copy_from_slice(&adp.to_le_bytes());
            reply[data_at + len..data_at + len + 2].copy_from_slice(&wkc.to_le_bytes());
            at = data_at + len + 2;
            if !more {
                break;
            }
        }
        for (i, esc) in self.escs.iter_mut().enumerate() {
            if esc.outputs_written {
                esc.outputs_arrived(now);
                if esc.check_sync() {
                    tracing::warn!(
                        drive = i,
                        code = format_args!("{:#06x}", dc::ERROR_SYNC),
                        "sync error: process data outside the SYNC0 window; drive fault"
                    );
                }
            }
        }
        if self.escs.iter().any(|e| e.pd_touched) {
            self.cycle();
        }
        self.report_faults();
        if self.knobs.drop_replies > 0 {
            self.knobs.drop_replies -= 1;
            self.stats.dropped += 1;
            return Outcome::Dropped;
        }
        self.stats.replies += 1;
        Outcome::Reply
    }
}
