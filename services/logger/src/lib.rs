pub mod account;
pub mod json;
pub mod sink;
