//! What the machine is: CPU, kernel, preemption model, real-time rights and the load it carried
//! when the bench started. Read from /proc and /sys through the doctor's view of the machine
//! ([`delta_doctor::SystemView`], its kernel probe and its preemption model); anything unreadable
//! is reported as unknown.

use delta_doctor::checks::{PREEMPT_RT, preemption_model};
use delta_doctor::{Resource, SystemView};
use serde::{Deserialize, Serialize};
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    pub hostname: String,
    /// Online CPUs (`nproc`).
    pub nproc: usize,
    pub cpu_model: String,
    /// `uname -r`.
    pub kernel_release: String,
    /// `uname -v` (carries `PREEMPT_RT` / `PREEMPT_DYNAMIC`).
    pub kernel_version: String,
    /// `/sys/kernel/realtime` is 1, or the version string says `PREEMPT_RT`.
    pub preempt_rt: bool,
    /// `/sys/kernel/debug/sched/preempt` when readable, e.g. `none voluntary (full) lazy`.
    pub preempt_mode: Option<String>,
    pub clocksource: Option<String>,
    /// `/sys/devices/system/cpu/isolated` (empty: no isolcpus).
    pub isolated_cpus: Option<String>,
    /// `/proc/sys/kernel/sched_rt_runtime_us` (-1: no RT throttling).
    pub sched_rt_runtime_us: Option<i64>,
    pub uid: u32,
    /// Soft RLIMIT_RTPRIO (`None`: unlimited). Root is not bound by it.
    pub rlimit_rtprio: Option<u64>,
    /// `/proc/loadavg` when the bench started.
    pub loadavg_at_start: String,
    /// Share of CPU time busy over one second before the bench started, all CPUs together.
    pub cpu_busy_before: Option<f64>,
}

fn read(host: &SystemView, path: &str) -> Option<String> {
    host.read(path).ok().map(|s| s.trim().to_string())
}

/// Jiffies of all CPUs together, from the first line of /proc/stat.
#[derive(Debug, Clone, Copy)]
struct Jiffies {
    /// user + nice + system + irq + softirq.
    busy: u64,
    /// Everything but guest time (already inside user).
    total: u64,
    /// Time the hypervisor ran something else while this VM's vCPU wanted to run.
    steal: u64,
}

fn cpu_jiffies() -> Option<Jiffies> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().next()?;
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    let f = |i: usize| v.get(i).copied().unwrap_or(0);
    if v.len() < 4 {
        return None;
    }
    // user nice system idle iowait irq softirq steal
    let busy = f(0) + f(1) + f(2) + f(5) + f(6);
    Some(Jiffies {
        busy,
        total: busy + f(3) + f(4) + f(7),
        steal: f(7),
    })
}

/// The git revision of the working directory's checkout, with a note when it has uncommitted
/// changes; `None` outside a checkout or without git.
pub fn source_revision() -> Option<String> {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let rev = git(&["rev-parse", "--short", "HEAD"])?;
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
        .map(|s| s.lines().count())
        .unwrap_or(0);
    Some(if dirty > 0 {
        format!("{rev} + uncommitted changes in {dirty} tracked file(s)")
    } else {
        rev
    })
}

/// CPU time used by everything on the machine that is *not* this process or a child it has
/// waited for, over a phase of the bench: the load other users put on the machine meanwhile
/// (plus kernel threads and interrupts, which are small here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseLoad {
    pub phase: String,
    pub wall_s: f64,
    /// CPU seconds of everything else during the phase.
    pub other_cpu_s: f64,
    /// `other_cpu_s / (wall_s × nproc)`: share of the whole machine.
    pub other_share: f64,
    /// CPU seconds the hypervisor stole from this VM during the phase (steal time; 0 where
    /// the hypervisor does not report it).
    pub steal_s: f64,
}

/// A running [`PhaseLoad`] measurement.
pub struct CpuMeter {
    phase: String,
    started: std::time::Instant,
    machine: Option<Jiffies>,
    own: Option<u64>,
}

/// utime + stime + cutime + cstime of this process, in clock ticks.
fn own_ticks() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may hold spaces) start at field 3.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime is field 14 of the file, i.e. index 11 here.
    let n = |i: usize| f.get(i).and_then(|x| x.parse::<i64>().ok());
    Some((n(11)? + n(12)? + n(13)? + n(14)?).max(0) as u64)
}

impl CpuMeter {
    pub fn start(phase: &str) -> Self {
        Self {
            phase: phase.into(),
            started: std::time::Instant::now(),
            machine: cpu_jiffies(),
            own: own_ticks(),
        }
    }

    /// Call after every child of the phase has been waited for.
    pub fn stop(self, nproc: usize) -> PhaseLoad {
        let wall_s = self.started.elapsed().as_secs_f64();
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
        let end = cpu_jiffies();
        let other = match (self.machine, end, self.own, own_ticks()) {
            (Some(j0), Some(j1), Some(o0), Some(o1)) => {
                (j1.busy.saturating_sub(j0.busy) as f64 - o1.saturating_sub(o0) as f64).max(0.0)
                    / hz
            }
            _ => f64::NAN,
        };
        let steal_s = match (self.machine, end) {
            (Some(j0), Some(j1)) => j1.steal.saturating_sub(j0.steal) as f64 / hz,
            _ => f64::NAN,
        };
        PhaseLoad {
            phase: self.phase,
            wall_s,
            other_cpu_s: other,
            other_share: other / (wall_s * nproc.max(1) as f64),
            steal_s,
        }
    }
}

/// `/proc/loadavg`, trimmed ("" where there is none).
pub fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// Parses the `model name` line of /proc/cpuinfo.
pub fn cpu_model_of(cpuinfo: &str) -> Option<String> {
    cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

impl Machine {
    /// Probes the machine; takes one second to sample the CPU load.
    pub fn probe() -> Machine {
        let host = SystemView::host();
        let read = |path: &str| read(&host, path);
        let loadavg_at_start = read("/proc/loadavg").unwrap_or_default();
        let busy = cpu_jiffies().and_then(|j0| {
            std::thread::sleep(Duration::from_secs(1));
            let j1 = cpu_jiffies()?;
            (j1.total > j0.total).then(|| (j1.busy - j0.busy) as f64 / (j1.total - j0.total) as f64)
        });
        let kernel_version = read("/proc/sys/kernel/version").unwrap_or_default();
        let realtime_flag = read("/sys/kernel/realtime").as_deref() == Some("1");
        let rlimit_rtprio = match host.probe().rlimit(Resource::RtPrio) {
            Ok(limit) => limit.soft,
            Err(_) => Some(0),
        };
        Machine {
            hostname: read("/proc/sys/kernel/hostname").unwrap_or_default(),
            nproc: std::thread::available_parallelism().map_or(0, |n| n.get()),
            cpu_model: read("/proc/cpuinfo")
                .and_then(|c| cpu_model_of(&c))
                .unwrap_or_else(|| "unknown".into()),
            kernel_release: read("/proc/sys/kernel/osrelease").unwrap_or_default(),
            preempt_rt: preemption_model(realtime_flag, &kernel_version) == PREEMPT_RT,
            kernel_version,
            preempt_mode: read("/sys/kernel/debug/sched/preempt"),
            clocksource: read("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
            isolated_cpus: read("/sys/devices/system/cpu/isolated"),
            sched_rt_runtime_us: read("/proc/sys/kernel/sched_rt_runtime_us")
                .and_then(|s| s.parse().ok()),
            uid: host.probe().effective_uid(),
            rlimit_rtprio,
            loadavg_at_start,
            cpu_busy_before: busy,
        }
    }

    /// One line: `2 × Intel Xeon, Linux 6.18 (PREEMPT_DYNAMIC, not PREEMPT_RT)`.
    pub fn one_line(&self) -> String {
        let model = preemption_model(self.preempt_rt, &self.kernel_version);
        let not_rt = if model == PREEMPT_RT {
            ""
        } else {
            ", not PREEMPT_RT"
        };
        format!(
            "{} × {}, Linux {} ({model}{not_rt})",
            self.nproc, self.cpu_model, self.kernel_release,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cpu_model() {
        let info =
            "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Xeon(R) Processor\n";
        assert_eq!(
            cpu_model_of(info).as_deref(),
            Some("Intel(R) Xeon(R) Processor")
        );
        assert_eq!(cpu_model_of("processor : 0\n"), None);
    }

    #[test]
    fn one_line_names_the_preemption_model() {
        let mut m = Machine {
            hostname: "h".into(),
            nproc: 2,
            cpu_model: "Xeon".into(),
            kernel_release: "6.18".into(),
            kernel_version: "#1 SMP PREEMPT_DYNAMIC".into(),
            preempt_rt: false,
            preempt_mode: None,
            clocksource: None,
            isolated_cpus: None,
            sched_rt_runtime_us: None,
            uid: 0,
            rlimit_rtprio: None,
            loadavg_at_start: String::new(),
            cpu_busy_before: None,
        };
        assert_eq!(
            m.one_line(),
            "2 × Xeon, Linux 6.18 (PREEMPT_DYNAMIC, not PREEMPT_RT)"
        );
        m.preempt_rt = true;
        assert_eq!(m.one_line(), "2 × Xeon, Linux 6.18 (PREEMPT_RT)");
    }
}
