//! What other programs use of deltactl: the arguments of `deltactl run`, parsed and built back
//! into its command line, and the report it prints.

pub mod run_args;
pub mod run_report;
