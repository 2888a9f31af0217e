pub mod account;
pub mod args;
pub mod decode;
pub mod json;
pub mod read;
pub mod repair;
pub mod retention;
pub mod sink;
