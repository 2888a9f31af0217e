//! `delta-ethercat-io`'s library: what starts the process and what it reports ([`Args`],
//! [`Summary`]), the pure parts that need no bus (the CiA 402 state machine, the unit
//! conversion, the PDO layout), and with the `bus` feature the drives on an ethercrab
//! MainDevice.

pub mod args;
#[cfg(feature = "bus")]
pub mod bus;
pub mod cia402;
#[cfg(feature = "bus")]
pub mod dc;
#[cfg(feature = "bus")]
pub mod drives;
pub mod emergency;
#[cfg(feature = "bus")]
pub mod engine;
pub mod pdo;
pub mod sdo_abort;
pub mod units;
pub use args::{Args, Summary};
