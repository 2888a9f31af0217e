//! `delta-ethercat-io`'s library: the pure parts that need no bus (the CiA 402 state machine, the
//! unit conversion, the PDO layout), and `bus`, the drives on an ethercrab MainDevice.

pub mod bus;
pub mod cia402;
pub mod dc;
pub mod drives;
pub mod emergency;
pub mod engine;
pub mod pdo;
pub mod units;
