//! What other programs use of deltactl: the arguments of `deltactl run`, parsed and built back
//! into its command line.

pub mod run_args;
