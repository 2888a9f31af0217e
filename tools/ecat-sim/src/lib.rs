//! `delta-ecat-sim`: an emulator of CiA 402 EtherCAT drives, good enough for an unmodified
//! ethercrab MainDevice, whose shafts are the Delta plant of CONTROL.md §3.2: torque in,
//! motion out.
//!
//! - [`esc`]: one SubDevice controller (registers, SII EEPROM, sync managers and the mailbox
//!   queue, FMMUs, AL states); [`coe`]: its CoE SDO server; [`sdo_info`]: the SDO
//!   information service;
//! - [`dc`]: the distributed clock of each ESC (receive times, system time, SYNC0) and the
//!   drive's check of the process data against SYNC0;
//! - [`od`]: the object dictionary (objects, types, access, PDO mapping), once;
//! - [`drive`]: the drive application (the objects' values, PDO mapping, CiA 402, CST);
//! - [`esi`]: the ESI file (ETG.2000) written from the same dictionary and SII;
//! - [`segment`]: the drives in bus order, the plant, the fault knobs;
//! - [`inprocess`]: the segment behind ethercrab's `PduTx`/`PduRx` in the same process (tests,
//!   no privileges); [`raw`]: the segment on an `AF_PACKET` socket (the `delta-ecat-sim` binary);
//! - [`knobs`]: the text commands that turn the fault knobs.

pub mod coe;
pub mod dc;
pub mod drive;
pub mod esc;
pub mod esi;
pub mod inprocess;
pub mod knobs;
pub mod od;
pub mod raw;
pub mod sdo_info;
pub mod segment;

pub use dc::LockstepClock;
pub use segment::{Knobs, Outcome, Segment, SegmentError, Stats};
