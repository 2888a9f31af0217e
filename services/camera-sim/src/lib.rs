//! What starts the simulated camera process and what it reports: its command line ([`Args`])
//! and its `--summary` ([`Summary`]), shared with whoever starts one or reads its summary.

use clap::Parser;
use delta_protocol::Role;
use delta_service::{CommandLine, CommonArgs, ServiceArgs};
use serde::{Deserialize, Serialize};

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "delta-camera-sim",
    version,
    about = "delta-rt simulated camera: products on a conveyor, published as detected items"
)]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Draws the products' arrivals, places, misses and measurement noise: the same seed, the same
    /// products. Camera `i` of `[[cameras]]` draws from `seed + i`.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
}

/// `--seed` unless told otherwise: the simulated belts' default too.
pub const DEFAULT_SEED: u64 = delta_config::DEFAULT_BELT_SEED;

impl ServiceArgs for Args {
    const ROLE: Role = Role::CameraSim;
    const BINARY: &'static str = "delta-camera-sim";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    fn push_own(&self, line: &mut CommandLine) {
        if self.seed != DEFAULT_SEED {
            line.value("--seed", self.seed.to_string());
        }
    }
}

/// One simulated camera's account.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraAccount {
    /// The `[[cameras]]` name.
    pub camera: String,
    /// The `[[conveyors]]` name of the belt it sees.
    pub conveyor: String,
    /// Products that landed on the belt upstream of it.
    pub products_landed: u64,
    pub images: u64,
    /// Detections published (a product is usually seen in two overlapping images).
    pub detections: u64,
    /// Sightings missed by the miss rate.
    pub missed: u64,
}

/// `--summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub seed: u64,
    /// The I/O cycles whose belt counts were looked at, first and last.
    pub first_cycle: Option<u64>,
    pub last_cycle: Option<u64>,
    pub cameras: Vec<CameraAccount>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        for seed in [DEFAULT_SEED, 42] {
            let args = Args {
                common: CommonArgs::example("delta-camera-sim"),
                seed,
            };
            let mut argv = vec![std::ffi::OsString::from("delta-camera-sim")];
            argv.extend(args.to_args());
            assert_eq!(Args::try_parse_from(argv).unwrap(), args);
        }
    }
}
