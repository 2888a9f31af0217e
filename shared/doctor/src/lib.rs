//! Does this machine fit a delta-rt cell? `deltactl doctor` and the controller's start-up check.
//!
//! Every check reads the machine through a [`SystemView`]: files under `/proc`, `/sys` and
//! `/dev` are read below its root directory (`/` on the real machine, a fixture tree in tests),
//! and what is not a file (resource limits, file-system space, file ownership, users, the NIC's
//! interrupt coalescing) goes through the [`Probe`] trait, which tests replace. Each check gives
//! a [`Check`]: a [`Verdict`], what was measured, what was expected and how to fix it.
//!
//! | check | ok | degraded | unfit |
//! |---|---|---|---|
//! | `kernel` | PREEMPT_RT | any other preemption model | |
//! | `sched-fifo` | CAP_SYS_NICE, or RLIMIT_RTPRIO ≥ the highest configured priority | | neither |
//! | `memlock` | CAP_IPC_LOCK or RLIMIT_MEMLOCK unlimited | a finite limit ≥ 256 MiB | smaller |
//! | `cpu-cores` | pinned cores online, distinct | controller and I/O share a core | a pinned core is not online |
//! | `core-isolation` | pinned cores in `isolcpus`, `nohz_full`, `rcu_nocbs` | missing from one | |
//! | `cpu-governor` | `performance`, or no cpufreq | another governor | |
//! | `smt` | no sibling thread on a pinned core | a sibling | |
//! | `irq-affinity` | no IRQ may run on a pinned core | some may | |
//! | `dev-shm` | ≥ 2× what the cell needs free | ≥ 1× | less, or no /dev/shm |
//! | `ipc-root` | a 0700 directory of the service user, parent not world-writable | missing, group/other-readable, or under a world-writable parent | not a directory, other owner, group/other-writable, unknown user |
//! | `nic-link` | not configured, or present with link up | | absent or link down |
//! | `nic-cap-net-raw` | not configured, or CAP_NET_RAW | | no CAP_NET_RAW |
//! | `nic-coalescing` | not configured, not supported, or off | rx-usecs > 0 or adaptive | |
//! | `wake-latency` | max ≤ period / 10 | max ≤ period / 2 | more |
//!
//! A check whose input cannot be read is degraded ("unknown"), never ok. The overall verdict is
//! the worst one; [`Verdict::exit_code`] maps it to 0, 1, 2.
//!
//! The wake-up latency probe ([`latency::measure`]) is kept apart: it takes seconds and runs a
//! SCHED_FIFO thread on the controller's core, so the controller's start-up check
//! ([`run_fast_checks`]) leaves it out, and tests never call it.

pub mod checks;
pub mod latency;
pub mod parse;
pub mod shm;
pub mod system;

pub use checks::{CheckedProcess, Target, run_fast_checks};
pub use latency::{LatencyBin, LatencyError, LatencyMeasurement, LatencyOptions};
pub use system::{
    Coalescing, FileMeta, FsSpace, HostProbe, Probe, Resource, Rlimit, SystemView, UserInfo,
};

use serde::{Deserialize, Serialize};

/// How well the machine fits, for one check or the whole machine. Ordered: `Ok < Degraded <
/// Unfit`, so the overall verdict is the maximum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Fit for real-time control.
    Ok,
    /// Runs, with more jitter or less margin than it should have.
    Degraded,
    /// The cell cannot run in real time as configured.
    Unfit,
}

impl Verdict {
    /// `deltactl doctor`'s exit code: 0 fit, 1 degraded, 2 unfit.
    pub fn exit_code(self) -> u8 {
        match self {
            Verdict::Ok => 0,
            Verdict::Degraded => 1,
            Verdict::Unfit => 2,
        }
    }

    /// The code `ControllerStatus::machine_verdict` carries for a controller that ran the check.
    pub const fn machine_verdict(self) -> delta_protocol::MachineVerdict {
        match self {
            Verdict::Ok => delta_protocol::MachineVerdict::Fit,
            Verdict::Degraded => delta_protocol::MachineVerdict::Degraded,
            Verdict::Unfit => delta_protocol::MachineVerdict::Unfit,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Degraded => "degraded",
            Verdict::Unfit => "unfit",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The result of one check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// Stable, kebab-case name (`core-isolation`).
    pub name: &'static str,
    pub verdict: Verdict,
    /// What the machine has, in words and numbers.
    pub measured: String,
    /// What a fit machine has.
    pub expected: String,
    /// How to get from `measured` to `expected`; `None` when the check is ok.
    pub fix: Option<String>,
    /// The wake-up latency histogram (only the `wake-latency` check has one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub histogram: Option<Vec<LatencyBin>>,
}

impl Check {
    pub fn ok(
        name: &'static str,
        measured: impl Into<String>,
        expected: impl Into<String>,
    ) -> Self {
        Self {
            name,
            verdict: Verdict::Ok,
            measured: measured.into(),
            expected: expected.into(),
            fix: None,
            histogram: None,
        }
    }

    pub fn not_ok(
        name: &'static str,
        verdict: Verdict,
        measured: impl Into<String>,
        expected: impl Into<String>,
        fix: impl Into<String>,
    ) -> Self {
        Self {
            name,
            verdict,
            measured: measured.into(),
            expected: expected.into(),
            fix: Some(fix.into()),
            histogram: None,
        }
    }
}

/// All checks of one run and the overall verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The worst verdict of `checks` (`ok` when there are none).
    pub verdict: Verdict,
    pub checks: Vec<Check>,
}

impl Report {
    pub fn new(checks: Vec<Check>) -> Self {
        let verdict = worst(&checks);
        Self { verdict, checks }
    }

    /// Adds a check and updates the overall verdict.
    pub fn push(&mut self, check: Check) {
        self.verdict = self.verdict.max(check.verdict);
        self.checks.push(check);
    }

    /// The check called `name`.
    pub fn get(&self, name: &str) -> Option<&Check> {
        self.checks.iter().find(|c| c.name == name)
    }

    /// Names of the checks that are not ok, in order.
    pub fn not_ok(&self) -> Vec<String> {
        self.checks
            .iter()
            .filter(|c| c.verdict != Verdict::Ok)
            .map(|c| c.name.to_string())
            .collect()
    }

    /// Logs the report for a process that starts on this machine: one line per check that is not
    /// ok and one with the overall verdict, at `warn` (degraded) or `error` (unfit). When timing
    /// does not matter (a lockstep run), everything is logged at `info`.
    pub fn log(&self, process: &str, timing_matters: bool) {
        for c in self.checks.iter().filter(|c| c.verdict != Verdict::Ok) {
            let fix = c.fix.as_deref().unwrap_or("");
            match (timing_matters, c.verdict) {
                (true, Verdict::Unfit) => tracing::error!(
                    process, check = c.name, verdict = %c.verdict, measured = %c.measured,
                    expected = %c.expected, fix, "machine check failed"
                ),
                (true, _) => tracing::warn!(
                    process, check = c.name, verdict = %c.verdict, measured = %c.measured,
                    expected = %c.expected, fix, "machine check degraded"
                ),
                (false, _) => tracing::info!(
                    process, check = c.name, verdict = %c.verdict, measured = %c.measured,
                    "machine check (lockstep: timing does not depend on it)"
                ),
            }
        }
        let not_ok = self.not_ok().join(", ");
        match (timing_matters, self.verdict) {
            (_, Verdict::Ok) => {
                tracing::info!(process, verdict = %self.verdict, "machine fits the cell")
            }
            (true, Verdict::Degraded) => tracing::warn!(
                process, verdict = %self.verdict, not_ok = %not_ok,
                "machine is DEGRADED for real-time control: expect more jitter; run `deltactl doctor`"
            ),
            (true, Verdict::Unfit) => tracing::error!(
                process, verdict = %self.verdict, not_ok = %not_ok,
                "machine is UNFIT for real-time control as configured; run `deltactl doctor`"
            ),
            (false, _) => tracing::info!(process, verdict = %self.verdict, not_ok = %not_ok,
                "machine check (lockstep run)"),
        }
    }
}

/// The worst verdict of `checks`, `Ok` for none.
pub fn worst(checks: &[Check]) -> Verdict {
    checks
        .iter()
        .map(|c| c.verdict)
        .max()
        .unwrap_or(Verdict::Ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdicts_order_and_map_to_exit_codes() {
        assert!(Verdict::Ok < Verdict::Degraded && Verdict::Degraded < Verdict::Unfit);
        assert_eq!(
            [Verdict::Ok, Verdict::Degraded, Verdict::Unfit].map(Verdict::exit_code),
            [0, 1, 2]
        );
        assert_eq!(serde_json_string(Verdict::Degraded), "\"degraded\"");
    }

    #[test]
    fn verdicts_map_to_the_wire_codes() {
        // 0 is `NotRun`: a controller that ran the check never reports it.
        assert_eq!(
            [Verdict::Ok, Verdict::Degraded, Verdict::Unfit].map(|v| v.machine_verdict().code()),
            [1, 2, 3]
        );
    }

    fn serde_json_string(v: Verdict) -> String {
        serde_json::to_string(&v).unwrap()
    }

    #[test]
    fn overall_is_the_worst() {
        let mut r = Report::new(vec![]);
        assert_eq!(r.verdict, Verdict::Ok);
        r.push(Check::ok("a", "x", "x"));
        assert_eq!(r.verdict, Verdict::Ok);
        r.push(Check::not_ok("b", Verdict::Unfit, "x", "y", "z"));
        r.push(Check::not_ok("c", Verdict::Degraded, "x", "y", "z"));
        assert_eq!(r.verdict, Verdict::Unfit);
        assert_eq!(r.not_ok(), ["b", "c"]);
        assert_eq!(Report::new(r.checks.clone()).verdict, Verdict::Unfit);
        assert!(r.get("c").is_some() && r.get("d").is_none());
    }
}
