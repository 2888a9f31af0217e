//! What starts a planner and what it reports: its command line ([`Args`]) and its `--summary`
//! ([`Summary`]), shared with whoever starts one (`deltactl run`, the hand-over) or reads its
//! summary.

use clap::Parser;
use delta_protocol::{ControllerMode, ControllerStatus, Role};
use delta_service::{CommandLine, CommonArgs, ServiceArgs};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Parser, Debug, Clone, PartialEq)]
#[command(name = "delta-planner", version, about = "delta-rt planner process")]
pub struct Args {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Trajectory from the configuration.
    #[arg(long, default_value = "door")]
    pub trajectory: String,
    /// A pick-and-place job file (see README, "Jobs") instead of a trajectory: planned and
    /// checked in full before anything is published.
    #[arg(long, value_name = "FILE")]
    pub job: Option<PathBuf>,
    /// Cycle rate [Hz]; overrides [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Hand-over: continue the running planner's stream (same motion, same time base) from
    /// the last cycle it published, so the controller never holds. `deltactl swap-planner` uses it.
    #[arg(long = "continue", conflicts_with = "take_over")]
    pub continue_stream: bool,
    /// Hand-over to another motion while the robot moves: take the running stream over at a cycle
    /// ahead of the controller with a jerk-limited move from its position, velocity and
    /// acceleration there into this planner's motion. `deltactl swap-planner --job` uses it.
    #[arg(long)]
    pub take_over: bool,
    /// Start the trajectory a few cycles ahead without the transfer move from the current
    /// reference (the controller refuses it unless the robot already is at the start pose).
    #[arg(long)]
    pub no_transfer: bool,
}

impl Args {
    /// A planner of `motion` with every other option at its default.
    pub fn new(common: CommonArgs, motion: Motion) -> Args {
        let (trajectory, job) = match motion {
            Motion::Trajectory(name) => (name, None),
            Motion::Job(path) => ("door".to_string(), Some(path)),
        };
        Args {
            common,
            trajectory,
            job,
            rate: None,
            continue_stream: false,
            take_over: false,
            no_transfer: false,
        }
    }
}

/// What a planner plans: a trajectory of the configuration or a job file.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    Trajectory(String),
    Job(PathBuf),
}

impl ServiceArgs for Args {
    const ROLE: Role = Role::Planner;
    const BINARY: &'static str = "delta-planner";

    fn common(&self) -> &CommonArgs {
        &self.common
    }

    fn common_mut(&mut self) -> &mut CommonArgs {
        &mut self.common
    }

    /// `--trajectory` is left out with `--job`, which replaces it.
    fn push_own(&self, line: &mut CommandLine) {
        match &self.job {
            Some(job) => line.value("--job", job),
            None => line.value("--trajectory", &self.trajectory),
        };
        line.option("--rate", self.rate.map(|hz| hz.to_string()))
            .flag("--continue", self.continue_stream)
            .flag("--take-over", self.take_over)
            .flag("--no-transfer", self.no_transfer);
    }
}

/// How a planner's stream begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Start {
    /// A fresh cell: the robot stands at the motion's start.
    Fresh,
    /// `--continue`: the same motion, from where the predecessor's stream ends.
    Continue,
    /// `--take-over`: a transition from the predecessor's moving stream into this motion.
    TakeOver,
    /// A holding cell (its planner died): a transfer from the held reference.
    FromHold,
}

impl Start {
    /// A hand-over as the arguments ask, else what the controller's first status says.
    pub fn of(args: &Args, status: &ControllerStatus) -> Start {
        if args.continue_stream {
            Start::Continue
        } else if args.take_over {
            Start::TakeOver
        } else if status.mode() == Ok(ControllerMode::Starting) {
            Start::Fresh
        } else {
            Start::FromHold
        }
    }

    /// The name the summary gives it.
    pub fn name(self) -> &'static str {
        match self {
            Start::Fresh => "fresh",
            Start::Continue => "continue",
            Start::TakeOver => "take-over",
            Start::FromHold => "from-hold",
        }
    }
}

/// `--summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The trajectory's name, or `job:<name>`.
    pub motion: String,
    pub start: Start,
    pub epoch: String,
    /// The cycle of the motion's t = 0.
    pub origin: u64,
    /// The first cycle this planner published.
    pub first_cycle: u64,
    /// Cycles of the transfer or transition before the motion (0: none).
    pub transfer_cycles: u64,
    /// Cycles published, from `first_cycle`.
    pub published_through: u64,
    /// A conveyor job's items and picks; absent for a trajectory or a station job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conveyor: Option<LineSummary>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parsed(args: &Args) -> Args {
        let mut argv = vec![std::ffi::OsString::from("delta-planner")];
        argv.extend(args.to_args());
        Args::try_parse_from(argv).unwrap()
    }

    fn common() -> CommonArgs {
        CommonArgs::example("delta-planner")
    }

    #[test]
    fn the_command_line_parses_back_to_the_same_arguments() {
        let trajectory = Args {
            common: common(),
            trajectory: "square".into(),
            job: None,
            rate: Some(1500.0),
            continue_stream: true,
            take_over: false,
            no_transfer: true,
        };
        let job = Args {
            job: Some("config/jobs/four heights.toml".into()),
            trajectory: "door".into(),
            continue_stream: false,
            take_over: true,
            ..trajectory.clone()
        };
        for args in [trajectory, job] {
            assert_eq!(parsed(&args), args);
        }
    }

    #[test]
    fn the_summary_reads_back() {
        let summary = Summary {
            motion: "job:four-heights".into(),
            start: Start::TakeOver,
            epoch: "3".into(),
            origin: 120,
            first_cycle: 100,
            transfer_cycles: 20,
            published_through: 4000,
            conveyor: None,
        };
        let text = serde_json::to_string(&summary).unwrap();
        assert!(text.contains(r#""start":"take-over""#), "{text}");
        assert_eq!(serde_json::from_str::<Summary>(&text).unwrap(), summary);
        for s in [
            Start::Fresh,
            Start::Continue,
            Start::TakeOver,
            Start::FromHold,
        ] {
            assert_eq!(serde_json::to_value(s).unwrap(), s.name());
        }
    }
}

/// One pick as planned, in controller cycles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PickCycles {
    pub item: u64,
    /// The approach ends above the item: the ride with the belt begins.
    pub arrive_cycle: u64,
    /// The gripper is on the item, riding with the belt.
    pub grip_from_cycle: u64,
    pub grip_to_cycle: u64,
    /// The item is lifted off: the ride ends, the carry begins.
    pub ride_end_cycle: u64,
}

/// What a conveyor job did, in the planner's `--summary`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineSummary {
    pub conveyor: String,
    /// The belt lag `D`: chunk `k` is planned from the belt as measured at cycle `k − D`.
    pub belt_lag_cycles: u64,
    #[serde(flatten)]
    pub account: delta_job::line::ItemAccount,
    /// Detections that were an item already queued (overlapping images).
    pub duplicates: u64,
    /// Refused detections by reason (`delta_conveyor::RefusalKind::name`).
    pub refused: std::collections::BTreeMap<String, u64>,
    /// Picks planned again at slower limits to keep the torque limit.
    pub slowed_picks: u64,
    /// Every pick planned, in order.
    pub picks: Vec<PickCycles>,
    /// Items passed on (past the zone, or not pickable in time), and the cycle they were.
    pub passed: Vec<(u64, u64)>,
    /// The last cycle planned: the account holds through it.
    pub planned_through_cycle: u64,
}
