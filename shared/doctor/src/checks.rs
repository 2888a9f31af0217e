//! The fast checks: everything but the latency probe. Each reads the machine through a
//! [`SystemView`] and never fails: what cannot be read is reported as "unknown" (degraded).

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use delta_config::{CellConfig, RealtimePlacement};

use crate::parse::{self, CAP_IPC_LOCK, CAP_NET_RAW, CAP_SYS_NICE, bytes, format_cpus};
use crate::system::{Resource, SystemView, UserInfo};
use crate::{Check, Report, Verdict};

/// A finite RLIMIT_MEMLOCK at least this large is degraded rather than unfit: `mlockall` may
/// succeed, until a later mapping pushes the process over it.
pub const MEMLOCK_DEGRADED_MIN_BYTES: u64 = 256 << 20;

/// Whose real-time rights the `sched-fifo` check asks for: the limits are those of the process
/// running the check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckedProcess {
    /// `deltactl doctor` for the whole cell: the highest of the controller's and the I/O's priority.
    Cell,
    /// The controller checking itself at start: its own priority (its unit's `LimitRTPRIO`).
    Controller,
}

/// What the cell asks of the machine.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// Whose SCHED_FIFO priority `sched-fifo` checks against.
    pub process: CheckedProcess,
    /// `[controller]`: core and SCHED_FIFO priority of the cycle thread.
    pub controller: RealtimePlacement,
    /// `[io]`: core and SCHED_FIFO priority of the I/O cycle thread.
    pub io: RealtimePlacement,
    /// `[ipc].root_path`.
    pub ipc_root: PathBuf,
    /// `[cell].control_period_s` [s].
    pub control_period_s: f64,
    /// The user the cell's services run as; `None`: the user running the check.
    pub service_user: Option<String>,
    /// The EtherCAT NIC; `None`: not configured (the NIC checks pass as "not configured").
    pub interface: Option<String>,
    /// Bytes of `/dev/shm` the cell's services take ([`crate::shm::cell_demand_bytes`]).
    pub shm_demand_bytes: u64,
    /// `[controller].wake = "spin"`: its `spin_lead_us`; `None` for `wake = "event"`.
    pub spin_lead_us: Option<u32>,
}

impl Target {
    /// What `config` asks for, checked for the user running the check, no NIC.
    pub fn from_config(config: &CellConfig) -> Self {
        Self {
            process: CheckedProcess::Cell,
            controller: config.runtime.controller.placement,
            io: config.runtime.io.placement,
            ipc_root: config.runtime.ipc.root_path.clone(),
            control_period_s: config.cell.control_period_s,
            service_user: None,
            interface: None,
            shm_demand_bytes: crate::shm::cell_demand_bytes(),
            spin_lead_us: match config.runtime.controller.wake {
                delta_config::WakeMode::Event => None,
                delta_config::WakeMode::Spin => Some(config.runtime.controller.spin_lead_us),
            },
        }
    }

    /// What `config` asks of the controller process checking itself at start.
    pub fn for_controller(config: &CellConfig) -> Self {
        Self {
            process: CheckedProcess::Controller,
            ..Self::from_config(config)
        }
    }

    /// The pinned cores with their roles, controller first; one entry per distinct core.
    pub fn pinned(&self) -> Vec<(usize, &'static str)> {
        if self.controller.core == self.io.core {
            vec![(self.controller.core, "controller and I/O")]
        } else {
            vec![(self.controller.core, "controller"), (self.io.core, "I/O")]
        }
    }

    fn pinned_set(&self) -> BTreeSet<usize> {
        [self.controller.core, self.io.core].into_iter().collect()
    }
}

/// All checks except the latency probe, in a fixed order. Reads a few hundred small files; no
/// timing, no privileges needed.
pub fn run_fast_checks(view: &SystemView, target: &Target) -> Report {
    Report::new(vec![
        kernel(view),
        sched_fifo(view, target),
        memlock(view),
        cpu_cores(view, target),
        core_isolation(view, target),
        cpu_governor(view, target),
        smt(view, target),
        irq_affinity(view, target),
        rt_throttling(view, target),
        dev_shm(view, target),
        ipc_root(view, target),
        nic_link(view, target),
        nic_cap_net_raw(view, target),
        nic_coalescing(view, target),
    ])
}

fn unknown(name: &'static str, what: impl std::fmt::Display, expected: &str) -> Check {
    Check::not_ok(
        name,
        Verdict::Degraded,
        format!("unknown: {what}"),
        expected,
        "run `deltactl doctor` on the target machine itself, with /proc and /sys mounted",
    )
}

/// The online CPUs (`/sys/devices/system/cpu/online`).
pub fn online_cpus(view: &SystemView) -> Result<BTreeSet<usize>, String> {
    let text = view
        .read("/sys/devices/system/cpu/online")
        .map_err(|e| e.to_string())?;
    parse::cpu_list(&text, None).map_err(|e| format!("/sys/devices/system/cpu/online: {e}"))
}

fn last_cpu(view: &SystemView) -> Option<usize> {
    online_cpus(view)
        .ok()
        .and_then(|s| s.iter().next_back().copied())
}

/// "uid 0 (root)" for the process running the check.
fn this_process(view: &SystemView) -> String {
    let uid = view.probe().effective_uid();
    match view.probe().user_by_uid(uid) {
        Ok(Some(u)) => format!("uid {uid} ({})", u.name),
        _ => format!("uid {uid}"),
    }
}

/// The effective capabilities of this process, from `/proc/self/status`.
fn capabilities(view: &SystemView) -> Result<u64, String> {
    let status = view.read("/proc/self/status").map_err(|e| e.to_string())?;
    parse::effective_capabilities(&status)
        .ok_or_else(|| "/proc/self/status has no readable CapEff line".to_string())
}

// --- kernel ---------------------------------------------------------------------------------

pub fn kernel(view: &SystemView) -> Check {
    const NAME: &str = "kernel";
    const EXPECTED: &str = "a PREEMPT_RT kernel (/sys/kernel/realtime = 1)";
    let realtime = view.read_optional("/sys/kernel/realtime");
    let version = view.read_optional("/proc/sys/kernel/version");
    let release = view.read_optional("/proc/sys/kernel/osrelease");
    let (realtime, version) = match (realtime, version) {
        (Ok(r), Ok(v)) => (r, v),
        (Err(e), _) | (_, Err(e)) => return unknown(NAME, e, EXPECTED),
    };
    let release = release.ok().flatten().unwrap_or_else(|| "?".into());
    let rt_flag = realtime.as_deref() == Some("1");
    let Some(version) = version.or_else(|| rt_flag.then(String::new)) else {
        return unknown(
            NAME,
            "neither /sys/kernel/realtime nor /proc/sys/kernel/version exists",
            EXPECTED,
        );
    };
    let model = preemption_model(rt_flag, &version);
    let measured = format!("{release}, {model}");
    if model == PREEMPT_RT {
        return Check::ok(NAME, measured, EXPECTED);
    }
    let preempt = view
        .read("/proc/cmdline")
        .ok()
        .and_then(|c| parse::cmdline(&c).remove("preempt").flatten());
    let measured = match preempt {
        Some(p) => format!("{measured} with preempt={p} (not PREEMPT_RT)"),
        None => format!("{measured} (not PREEMPT_RT)"),
    };
    Check::not_ok(
        NAME,
        Verdict::Degraded,
        measured,
        EXPECTED,
        "boot a PREEMPT_RT kernel (Debian: `apt install linux-image-rt-amd64`, or -rt-arm64) and \
         reboot into it; a stock kernel's worst-case wake-up latency is in the hundreds of µs to ms",
    )
}

/// The name [`preemption_model`] gives a PREEMPT_RT kernel.
pub const PREEMPT_RT: &str = "PREEMPT_RT";

/// The kernel's preemption model, from whether `/sys/kernel/realtime` is 1 and the version
/// string (`/proc/sys/kernel/version`, `uname -v`).
pub fn preemption_model(realtime_flag: bool, version: &str) -> &'static str {
    if realtime_flag || version.contains("PREEMPT_RT") || version.contains("PREEMPT RT") {
        PREEMPT_RT
    } else if version.contains("PREEMPT_DYNAMIC") {
        "PREEMPT_DYNAMIC"
    } else if version.contains("PREEMPT") {
        "PREEMPT (low-latency desktop)"
    } else {
        "no forced preemption (server)"
    }
}

// --- real-time rights -----------------------------------------------------------------------

pub fn sched_fifo(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "sched-fifo";
    let (need, expected) = match target.process {
        CheckedProcess::Cell => {
            let need = target.controller.fifo_priority.max(target.io.fifo_priority);
            let expected = format!(
                "CAP_SYS_NICE, or RLIMIT_RTPRIO >= {need} ([controller].fifo_priority {}, \
                 [io].fifo_priority {})",
                target.controller.fifo_priority, target.io.fifo_priority
            );
            (need, expected)
        }
        CheckedProcess::Controller => {
            let need = target.controller.fifo_priority;
            let expected =
                format!("CAP_SYS_NICE, or RLIMIT_RTPRIO >= {need} ([controller].fifo_priority)");
            (need, expected)
        }
    };
    let who = this_process(view);
    let caps = capabilities(view);
    if let Ok(mask) = caps
        && parse::has_capability(mask, CAP_SYS_NICE)
    {
        return Check::ok(NAME, format!("CAP_SYS_NICE ({who})"), expected);
    }
    let lim = match view.probe().rlimit(Resource::RtPrio) {
        Ok(l) => l,
        Err(e) => return unknown(NAME, format!("getrlimit(RLIMIT_RTPRIO): {e}"), &expected),
    };
    let show = |v: Option<u64>| v.map_or("unlimited".to_string(), |v| v.to_string());
    let caps_note = match &caps {
        Ok(_) => "no CAP_SYS_NICE".to_string(),
        Err(e) => format!("capabilities unknown ({e})"),
    };
    let measured = format!(
        "RLIMIT_RTPRIO soft {} hard {}, {caps_note} ({who})",
        show(lim.soft),
        show(lim.hard)
    );
    let need_u = need.max(0) as u64;
    if lim.soft.is_none_or(|s| s >= need_u) {
        return Check::ok(NAME, measured, expected);
    }
    Check::not_ok(
        NAME,
        Verdict::Unfit,
        measured,
        expected,
        format!(
            "SCHED_FIFO {need} is refused: the generated units set LimitRTPRIO={need}; for a shell \
             session add `<user> - rtprio {need}` to /etc/security/limits.d/delta-rt.conf and log in \
             again (or run as root)"
        ),
    )
}

pub fn memlock(view: &SystemView) -> Check {
    const NAME: &str = "memlock";
    const EXPECTED: &str = "RLIMIT_MEMLOCK unlimited, or CAP_IPC_LOCK (mlockall(MCL_CURRENT | \
                            MCL_FUTURE) locks every mapping, iceoryx2 segments included)";
    let who = this_process(view);
    let caps = capabilities(view);
    if let Ok(mask) = caps
        && parse::has_capability(mask, CAP_IPC_LOCK)
    {
        return Check::ok(NAME, format!("CAP_IPC_LOCK ({who})"), EXPECTED);
    }
    let lim = match view.probe().rlimit(Resource::MemLock) {
        Ok(l) => l,
        Err(e) => return unknown(NAME, format!("getrlimit(RLIMIT_MEMLOCK): {e}"), EXPECTED),
    };
    let caps_note = match &caps {
        Ok(_) => "no CAP_IPC_LOCK".to_string(),
        Err(e) => format!("capabilities unknown ({e})"),
    };
    let Some(soft) = lim.soft else {
        return Check::ok(
            NAME,
            format!("RLIMIT_MEMLOCK unlimited, {caps_note} ({who})"),
            EXPECTED,
        );
    };
    let measured = format!("RLIMIT_MEMLOCK {}, {caps_note} ({who})", bytes(soft));
    let fix = "set LimitMEMLOCK=infinity (the generated units do); for a shell session add \
               `<user> - memlock unlimited` to /etc/security/limits.d/delta-rt.conf";
    let verdict = if soft >= MEMLOCK_DEGRADED_MIN_BYTES {
        Verdict::Degraded
    } else {
        Verdict::Unfit
    };
    Check::not_ok(NAME, verdict, measured, EXPECTED, fix)
}

// --- cores ----------------------------------------------------------------------------------

pub fn cpu_cores(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "cpu-cores";
    let expected = format!(
        "[controller].core {} and [io].core {} online and distinct",
        target.controller.core, target.io.core
    );
    let online = match online_cpus(view) {
        Ok(o) => o,
        Err(e) => return unknown(NAME, e, &expected),
    };
    let missing: Vec<String> = target
        .pinned()
        .into_iter()
        .filter(|(c, _)| !online.contains(c))
        .map(|(c, role)| format!("core {c} ({role})"))
        .collect();
    let measured = format!(
        "online CPUs {}; controller on {}, I/O on {}",
        format_cpus(&online),
        target.controller.core,
        target.io.core
    );
    if !missing.is_empty() {
        return Check::not_ok(
            NAME,
            Verdict::Unfit,
            format!("{measured}; not online: {}", missing.join(", ")),
            expected,
            format!(
                "set [controller].core and [io].core in the cell config to online CPUs ({})",
                format_cpus(&online)
            ),
        );
    }
    if target.controller.core == target.io.core {
        return Check::not_ok(
            NAME,
            Verdict::Degraded,
            format!("{measured}: one core for both"),
            expected,
            "give the controller and the I/O process a core each: the I/O thread (higher \
             priority) preempts the controller on a shared core every cycle",
        );
    }
    Check::ok(NAME, measured, expected)
}

pub fn core_isolation(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "core-isolation";
    let pinned = target.pinned_set();
    let list = format_cpus(&pinned);
    let expected = format!("pinned cores {list} in isolcpus, nohz_full and rcu_nocbs");
    let cmdline = match view.read("/proc/cmdline") {
        Ok(c) => parse::cmdline(&c),
        Err(e) => return unknown(NAME, e, &expected),
    };
    let last = last_cpu(view);
    let param = |key: &str| -> Result<BTreeSet<usize>, String> {
        match cmdline.get(key) {
            None | Some(None) => Ok(BTreeSet::new()),
            Some(Some(v)) if key == "isolcpus" => parse::isolcpus(v, last)
                .map(|(c, _)| c)
                .map_err(|e| format!("isolcpus: {e}")),
            Some(Some(v)) => parse::cpu_list(v, last).map_err(|e| format!("{key}: {e}")),
        }
    };
    let (isol, nohz, nocbs) = match (param("isolcpus"), param("nohz_full"), param("rcu_nocbs")) {
        (Ok(a), Ok(b), Ok(c)) => (a, b, c),
        (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => return unknown(NAME, e, &expected),
    };
    // nohz_full CPUs are RCU-offloaded as well.
    let nocbs_eff: BTreeSet<usize> = nocbs.union(&nohz).copied().collect();
    let shown = |key: &str| match cmdline.get(key) {
        Some(Some(v)) => format!("{key}={v}"),
        Some(None) => key.to_string(),
        None => format!("no {key}"),
    };
    let params = format!(
        "{}, {}, {}",
        shown("isolcpus"),
        shown("nohz_full"),
        shown("rcu_nocbs")
    );
    let mut gaps = Vec::new();
    for (core, role) in target.pinned() {
        let missing: Vec<&str> = [
            ("isolcpus", &isol),
            ("nohz_full", &nohz),
            ("rcu_nocbs", &nocbs_eff),
        ]
        .into_iter()
        .filter(|(_, set)| !set.contains(&core))
        .map(|(k, _)| k)
        .collect();
        if !missing.is_empty() {
            gaps.push(format!(
                "core {core} ({role}) not in {}",
                missing.join(", ")
            ));
        }
    }
    if gaps.is_empty() {
        return Check::ok(
            NAME,
            format!("{params}; pinned cores {list} isolated"),
            expected,
        );
    }
    let housekeeping = online_cpus(view)
        .ok()
        .map(|o| o.difference(&pinned).copied().collect::<BTreeSet<usize>>());
    let mut fix = format!(
        "add `isolcpus=managed_irq,domain,{list} nohz_full={list} rcu_nocbs={list}` to the kernel \
         command line (GRUB_CMDLINE_LINUX in /etc/default/grub, `update-grub`, reboot)"
    );
    match &housekeeping {
        Some(h) if h.is_empty() => fix.push_str(
            "; this machine has no core left for housekeeping (the kernel needs one that is not \
             isolated): use a machine with more cores",
        ),
        Some(h) => fix.push_str(&format!(
            ", plus `irqaffinity={}` to keep interrupts on the housekeeping cores",
            format_cpus(h)
        )),
        None => {}
    }
    if pinned.contains(&0) {
        fix.push_str("; keep core 0 for housekeeping: pin the controller and the I/O elsewhere");
    }
    Check::not_ok(
        NAME,
        Verdict::Degraded,
        format!("{params}; {}", gaps.join("; ")),
        expected,
        fix,
    )
}

/// RT throttling against a spinning controller: the kernel takes SCHED_FIFO threads off their
/// core for the rest of each `sched_rt_period_us` once they used `sched_rt_runtime_us` of it.
pub fn rt_throttling(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "rt-throttling";
    const EXPECTED: &str = "a spinning controller polls less of each cycle than the RT budget \
                            (kernel.sched_rt_runtime_us / sched_rt_period_us), or throttling off";
    let Some(lead_us) = target.spin_lead_us else {
        return Check::ok(
            NAME,
            "wake = \"event\": the controller sleeps between cycles",
            EXPECTED,
        );
    };
    let number = |path: &str| -> Result<i64, String> {
        let text = view.read(path).map_err(|e| e.to_string())?;
        text.trim()
            .parse::<i64>()
            .map_err(|e| format!("{path}: {e} ({:?})", text.trim()))
    };
    let (runtime, period) = match (
        number("/proc/sys/kernel/sched_rt_runtime_us"),
        number("/proc/sys/kernel/sched_rt_period_us"),
    ) {
        (Ok(r), Ok(p)) if p > 0 => (r, p),
        (Err(e), _) | (_, Err(e)) => return unknown(NAME, e, EXPECTED),
        (Ok(_), Ok(p)) => return unknown(NAME, format!("sched_rt_period_us = {p}"), EXPECTED),
    };
    let cycle_us = target.control_period_s * 1e6;
    let polls = if lead_us == 0 {
        1.0
    } else {
        (f64::from(lead_us) / cycle_us).min(1.0)
    };
    let how = if lead_us == 0 {
        "spin_lead_us = 0: the controller polls its whole core".to_string()
    } else {
        format!(
            "spin_lead_us = {lead_us}: the controller polls {:.0} % of each {cycle_us:.0} µs cycle",
            100.0 * polls
        )
    };
    if runtime < 0 {
        return Check::ok(NAME, format!("{how}; RT throttling off (-1)"), EXPECTED);
    }
    let budget = runtime as f64 / period as f64;
    let measured = format!(
        "{how}; RT budget {runtime} of {period} µs ({:.0} %)",
        100.0 * budget
    );
    if polls < budget {
        return Check::ok(NAME, measured, EXPECTED);
    }
    Check::not_ok(
        NAME,
        Verdict::Degraded,
        format!(
            "{measured}: taken off its core for {} ms of every {} ms",
            (period - runtime) / 1000,
            period / 1000
        ),
        EXPECTED,
        "set [controller].spin_lead_us so the controller sleeps until shortly before each state \
         (e.g. 200 at 2 kHz), or `sysctl kernel.sched_rt_runtime_us=-1`, only where a \
         housekeeping core runs everything else",
    )
}

pub fn cpu_governor(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "cpu-governor";
    const EXPECTED: &str = "cpufreq governor `performance` on the pinned cores (or no cpufreq)";
    let mut seen = Vec::new();
    let mut bad = Vec::new();
    for (core, _) in target.pinned() {
        if !view.exists(format!("/sys/devices/system/cpu/cpu{core}")) {
            return unknown(
                NAME,
                format!("/sys/devices/system/cpu/cpu{core} does not exist"),
                EXPECTED,
            );
        }
        let path = format!("/sys/devices/system/cpu/cpu{core}/cpufreq/scaling_governor");
        match view.read_optional(&path) {
            Ok(None) => seen.push(format!("core {core}: no cpufreq")),
            Ok(Some(g)) => {
                seen.push(format!("core {core}: {g}"));
                if g != "performance" {
                    bad.push(core);
                }
            }
            Err(e) => return unknown(NAME, e, EXPECTED),
        }
    }
    let measured = seen.join(", ");
    if bad.is_empty() {
        let note = if measured.contains("no cpufreq") {
            " (the kernel does not set the clock: check the BIOS for P-states and turbo)"
        } else {
            ""
        };
        return Check::ok(NAME, format!("{measured}{note}"), EXPECTED);
    }
    let first = bad[0];
    Check::not_ok(
        NAME,
        Verdict::Degraded,
        measured,
        EXPECTED,
        format!(
            "`cpupower frequency-set -g performance` (package linux-cpupower), or `echo performance \
             > /sys/devices/system/cpu/cpu{first}/cpufreq/scaling_governor` for each pinned core; \
             persist it with `cpufreq.default_governor=performance` on the kernel command line"
        ),
    )
}

pub fn smt(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "smt";
    const EXPECTED: &str = "no SMT sibling on the pinned cores (one hardware thread per core)";
    let mut seen = Vec::new();
    let mut shared = Vec::new();
    for (core, role) in target.pinned() {
        let path = format!("/sys/devices/system/cpu/cpu{core}/topology/thread_siblings_list");
        let siblings = match view.read(&path) {
            Ok(t) => match parse::cpu_list(&t, None) {
                Ok(s) => s,
                Err(e) => return unknown(NAME, format!("{path}: {e}"), EXPECTED),
            },
            Err(e) => return unknown(NAME, e, EXPECTED),
        };
        let others: BTreeSet<usize> = siblings.into_iter().filter(|&c| c != core).collect();
        if others.is_empty() {
            seen.push(format!("core {core}: no sibling"));
        } else {
            seen.push(format!(
                "core {core} ({role}) shares its physical core with CPU {}",
                format_cpus(&others)
            ));
            shared.push(core);
        }
    }
    let control = view
        .read_optional("/sys/devices/system/cpu/smt/control")
        .ok()
        .flatten()
        .map(|c| format!("; smt/control = {c}"))
        .unwrap_or_default();
    let measured = format!("{}{control}", seen.join(", "));
    if shared.is_empty() {
        return Check::ok(NAME, measured, EXPECTED);
    }
    Check::not_ok(
        NAME,
        Verdict::Degraded,
        measured,
        EXPECTED,
        "disable SMT (Hyper-Threading) in the BIOS, or boot with `nosmt` (at run time: `echo off > \
         /sys/devices/system/cpu/smt/control`); at least isolate the sibling too and run nothing there",
    )
}

pub fn irq_affinity(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "irq-affinity";
    let pinned = target.pinned_set();
    let expected = format!(
        "no IRQ may run on the pinned cores {} (the EtherCAT NIC's on the I/O core excepted)",
        format_cpus(&pinned)
    );
    let entries = match view.list("/proc/irq") {
        Ok(e) => e,
        Err(e) => return unknown(NAME, e, &expected),
    };
    let last = last_cpu(view);
    let names: BTreeMap<u32, parse::IrqLine> = view
        .read("/proc/interrupts")
        .map(|t| parse::interrupts(&t))
        .unwrap_or_default();
    let mut irqs = 0usize;
    let mut unreadable = 0usize;
    // core -> [(irq, name, count on that core)]
    let mut on_core: BTreeMap<usize, Vec<(u32, String, Option<u64>)>> = BTreeMap::new();
    let mut nic_on_io = Vec::new();
    for entry in entries {
        let Ok(irq) = entry.parse::<u32>() else {
            continue;
        };
        irqs += 1;
        let Ok(text) = view.read(format!("/proc/irq/{irq}/smp_affinity_list")) else {
            unreadable += 1;
            continue;
        };
        let Ok(cpus) = parse::cpu_list(&text, last) else {
            unreadable += 1;
            continue;
        };
        let line = names.get(&irq);
        let name = line.map(|l| l.name.clone()).unwrap_or_default();
        for &core in cpus.intersection(&pinned) {
            let is_nic = target
                .interface
                .as_deref()
                .is_some_and(|i| !name.is_empty() && name.starts_with(i));
            if is_nic && core == target.io.core {
                nic_on_io.push(irq);
                continue;
            }
            let count = line.and_then(|l| l.counts.get(core).copied());
            on_core
                .entry(core)
                .or_default()
                .push((irq, name.clone(), count));
        }
    }
    let mut notes = Vec::new();
    if unreadable > 0 {
        notes.push(format!("{unreadable} affinity lists unreadable"));
    }
    if !nic_on_io.is_empty() {
        notes.push(format!(
            "NIC IRQ {} on the I/O core (as it should be)",
            nic_on_io
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(",")
        ));
    }
    let notes = if notes.is_empty() {
        String::new()
    } else {
        format!(" ({})", notes.join("; "))
    };
    if on_core.is_empty() {
        return Check::ok(
            NAME,
            format!(
                "{irqs} IRQs, none may run on cores {}{notes}",
                format_cpus(&pinned)
            ),
            expected,
        );
    }
    const SHOWN: usize = 6;
    let per_core: Vec<String> = on_core
        .iter()
        .map(|(core, list)| {
            let shown: Vec<String> = list
                .iter()
                .take(SHOWN)
                .map(|(irq, name, count)| {
                    let name = if name.is_empty() {
                        String::new()
                    } else {
                        format!(" {name}")
                    };
                    match count {
                        Some(n) => format!("{irq}{name} ({n} there)"),
                        None => format!("{irq}{name}"),
                    }
                })
                .collect();
            let more = if list.len() > SHOWN {
                format!(", +{} more", list.len() - SHOWN)
            } else {
                String::new()
            };
            format!(
                "core {core}: {} of {irqs} IRQs may run there: {}{more}",
                list.len(),
                shown.join(", ")
            )
        })
        .collect();
    let housekeeping = online_cpus(view)
        .ok()
        .map(|o| format_cpus(&o.difference(&pinned).copied().collect()))
        .filter(|h| h != "-")
        .unwrap_or_else(|| "<housekeeping cores>".into());
    let example = on_core.values().next().and_then(|l| l.first()).map(|x| x.0);
    Check::not_ok(
        NAME,
        Verdict::Degraded,
        format!("{}{notes}", per_core.join("; ")),
        expected,
        format!(
            "boot with `irqaffinity={housekeeping}` and `isolcpus=managed_irq,...`, stop irqbalance \
             (`systemctl disable --now irqbalance`), or move each one: `echo {housekeeping} > \
             /proc/irq/{}/smp_affinity_list`",
            example.unwrap_or(0)
        ),
    )
}

// --- IPC ------------------------------------------------------------------------------------

pub fn dev_shm(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "dev-shm";
    let need = target.shm_demand_bytes;
    let expected = format!(
        ">= {} free in /dev/shm (2 × the ~{} the cell's services take: a killed process's \
         segments stay until cleaned up)",
        bytes(need.saturating_mul(2)),
        bytes(need)
    );
    let fix = "enlarge it: `mount -o remount,size=256M /dev/shm` (persist in /etc/fstab: `tmpfs \
               /dev/shm tmpfs defaults,size=256M 0 0`; in a container `--shm-size=256m`), and \
               remove segments of dead cells (`ls /dev/shm`)";
    let space = match view.fs_space("/dev/shm") {
        Ok(s) => s,
        Err(e) => {
            return Check::not_ok(
                NAME,
                Verdict::Unfit,
                format!("statvfs(/dev/shm) failed: {e}"),
                expected,
                "mount a tmpfs on /dev/shm: iceoryx2 keeps every segment there",
            );
        }
    };
    let measured = format!(
        "{} free of {}",
        bytes(space.available_bytes),
        bytes(space.total_bytes)
    );
    if space.available_bytes < need {
        Check::not_ok(NAME, Verdict::Unfit, measured, expected, fix)
    } else if space.available_bytes < need.saturating_mul(2) {
        Check::not_ok(NAME, Verdict::Degraded, measured, expected, fix)
    } else {
        Check::ok(NAME, measured, expected)
    }
}

/// The service user: `--user NAME`, or the user running the check.
fn service_user(view: &SystemView, target: &Target) -> Result<UserInfo, (Verdict, String, String)> {
    match &target.service_user {
        Some(name) => match view.probe().user_by_name(name) {
            Ok(Some(u)) => Ok(u),
            Ok(None) => Err((
                Verdict::Unfit,
                format!("service user {name:?} does not exist"),
                format!(
                    "create it: `systemd-sysusers` (deltactl install writes \
                     lib/sysusers.d/delta-rt.conf) or `useradd --system --no-create-home --shell \
                     /usr/sbin/nologin {name}`"
                ),
            )),
            Err(e) => Err((
                Verdict::Degraded,
                format!("unknown: cannot look up user {name:?}: {e}"),
                "check the name service (getent passwd)".into(),
            )),
        },
        None => {
            let uid = view.probe().effective_uid();
            Ok(view
                .probe()
                .user_by_uid(uid)
                .ok()
                .flatten()
                .unwrap_or(UserInfo {
                    name: format!("uid {uid}"),
                    uid,
                    gid: uid,
                }))
        }
    }
}

pub fn ipc_root(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "ipc-root";
    let root = target.ipc_root.display().to_string();
    let user = match service_user(view, target) {
        Ok(u) => u,
        Err((verdict, measured, fix)) => {
            return Check::not_ok(
                NAME,
                verdict,
                measured,
                format!("{root}: a 0700 directory owned by the service user"),
                fix,
            );
        }
    };
    let expected = format!(
        "{root}: a directory owned by {} (uid {}), mode 0700, not below a world-writable directory",
        user.name, user.uid
    );
    let chown = format!(
        "`install -d -m 0700 -o {0} -g {0} {root}` (or [ipc].root_path = \"/run/delta-rt/\", which \
         the generated units create with RuntimeDirectory=)",
        user.name
    );
    let meta = match view.metadata(&target.ipc_root) {
        Ok(m) => m,
        Err(e) => return unknown(NAME, format!("stat {root}: {e}"), &expected),
    };
    let Some(meta) = meta else {
        return Check::not_ok(
            NAME,
            Verdict::Degraded,
            format!("{root} does not exist (the first process creates it 0700 as its own user)"),
            expected,
            format!("create it before the cell starts: {chown}"),
        );
    };
    let owner = match view.probe().user_by_uid(meta.uid) {
        Ok(Some(u)) => format!("{} (uid {})", u.name, meta.uid),
        _ => format!("uid {}", meta.uid),
    };
    let measured = format!(
        "{root}: {}, owner {owner}, mode {:04o}",
        if meta.is_dir {
            "directory"
        } else {
            "not a directory"
        },
        meta.mode
    );
    if !meta.is_dir {
        return Check::not_ok(
            NAME,
            Verdict::Unfit,
            measured,
            expected,
            format!("remove the file and create the directory: {chown}"),
        );
    }
    if meta.uid != user.uid {
        return Check::not_ok(
            NAME,
            Verdict::Unfit,
            measured,
            expected,
            format!(
                "`chown {0}: {root}`: another user's directory lets that user tamper with the cell, \
                 and the service user cannot create its files there",
                user.name
            ),
        );
    }
    if meta.mode & 0o022 != 0 {
        return Check::not_ok(
            NAME,
            Verdict::Unfit,
            measured,
            expected,
            format!(
                "`chmod 0700 {root}`: the processes refuse a root path that group or others can \
                 write"
            ),
        );
    }
    if meta.mode & 0o700 != 0o700 {
        return Check::not_ok(
            NAME,
            Verdict::Unfit,
            measured,
            expected,
            format!("`chmod 0700 {root}`: the owner needs rwx to create the cell's files"),
        );
    }
    if meta.mode & 0o077 != 0 {
        return Check::not_ok(
            NAME,
            Verdict::Degraded,
            measured,
            expected,
            format!("`chmod 0700 {root}`: other users can read the cell's service files"),
        );
    }
    let parent = target
        .ipc_root
        .components()
        .as_path()
        .parent()
        .map(PathBuf::from);
    if let Some(parent) = parent
        && let Ok(Some(pm)) = view.metadata(&parent)
        && pm.mode & 0o002 != 0
    {
        return Check::not_ok(
            NAME,
            Verdict::Degraded,
            format!(
                "{measured}; below world-writable {} (mode {:04o})",
                parent.display(),
                pm.mode
            ),
            expected,
            "set [ipc].root_path = \"/run/delta-rt/\" (the generated units create it with \
             RuntimeDirectory=): in a world-writable directory another user can create the path \
             first, and tmp cleaners may remove the cell's files while it runs",
        );
    }
    Check::ok(NAME, measured, expected)
}

// --- EtherCAT NIC ---------------------------------------------------------------------------

const NOT_CONFIGURED: &str =
    "not configured (no --interface; the cell config has no EtherCAT interface yet)";

pub fn nic_link(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "nic-link";
    let Some(nic) = target.interface.as_deref() else {
        return Check::ok(
            NAME,
            NOT_CONFIGURED,
            "the EtherCAT NIC present with link up",
        );
    };
    let expected = format!("{nic} present with link up (operstate up)");
    let valid = !nic.is_empty() && nic.len() < 16 && !nic.contains(['/', '\0', ' ']);
    let dir = format!("/sys/class/net/{nic}");
    if !valid || !view.exists(&dir) {
        let have = view
            .list("/sys/class/net")
            .map(|l| l.join(", "))
            .unwrap_or_else(|_| "?".into());
        return Check::not_ok(
            NAME,
            Verdict::Unfit,
            format!("no interface {nic:?} (present: {have})"),
            expected,
            "name the EtherCAT NIC with --interface (see `ip link`); use a NIC of its own for the \
             bus, without an IP configuration",
        );
    }
    let oper = match view.read(format!("{dir}/operstate")) {
        Ok(o) => o,
        Err(e) => return unknown(NAME, e, &expected),
    };
    let carrier = view
        .read(format!("{dir}/carrier"))
        .map(|c| format!(", carrier {c}"))
        .unwrap_or_default();
    let measured = format!("{nic}: operstate {oper}{carrier}");
    if oper == "up" {
        return Check::ok(NAME, measured, expected);
    }
    Check::not_ok(
        NAME,
        Verdict::Unfit,
        measured,
        expected,
        format!(
            "`ip link set {nic} up` and check the cable to the first EtherCAT device (link needs a \
             powered device at the other end)"
        ),
    )
}

pub fn nic_cap_net_raw(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "nic-cap-net-raw";
    const EXPECTED: &str = "CAP_NET_RAW for the I/O process (raw Ethernet frames)";
    if target.interface.is_none() {
        return Check::ok(NAME, NOT_CONFIGURED, EXPECTED);
    }
    let who = this_process(view);
    match capabilities(view) {
        Ok(mask) if parse::has_capability(mask, CAP_NET_RAW) => {
            Check::ok(NAME, format!("CAP_NET_RAW ({who})"), EXPECTED)
        }
        Ok(mask) => Check::not_ok(
            NAME,
            Verdict::Unfit,
            format!("no CAP_NET_RAW (CapEff {mask:016x}, {who})"),
            EXPECTED,
            "run the I/O process with AmbientCapabilities=CAP_NET_RAW (`deltactl install \
             --interface IF` writes it into the I/O unit), or `setcap cap_net_raw+ep` on its binary; \
             check it as the service does: `systemctl start delta-doctor.service`",
        ),
        Err(e) => unknown(NAME, e, EXPECTED),
    }
}

pub fn nic_coalescing(view: &SystemView, target: &Target) -> Check {
    const NAME: &str = "nic-coalescing";
    const EXPECTED: &str = "interrupt coalescing off (rx-usecs 0, rx-frames <= 1, adaptive-rx off)";
    let Some(nic) = target.interface.as_deref() else {
        return Check::ok(NAME, NOT_CONFIGURED, EXPECTED);
    };
    match view.probe().coalescing(nic) {
        Ok(None) => Check::ok(
            NAME,
            format!("{nic}: the driver does not report coalescing"),
            EXPECTED,
        ),
        Ok(Some(c)) => {
            let measured = format!(
                "{nic}: rx-usecs {}, rx-frames {}, tx-usecs {}, adaptive-rx {}, adaptive-tx {}",
                c.rx_usecs,
                c.rx_frames,
                c.tx_usecs,
                on_off(c.adaptive_rx),
                on_off(c.adaptive_tx)
            );
            if c.rx_usecs == 0 && c.rx_frames <= 1 && !c.adaptive_rx {
                Check::ok(NAME, measured, EXPECTED)
            } else {
                Check::not_ok(
                    NAME,
                    Verdict::Degraded,
                    measured,
                    EXPECTED,
                    format!(
                        "`ethtool -C {nic} adaptive-rx off rx-usecs 0 rx-frames 1`: every returning \
                         EtherCAT frame otherwise waits up to rx-usecs for its interrupt; persist \
                         it in a systemd .link file or udev rule"
                    ),
                )
            }
        }
        Err(e) => unknown(NAME, format!("ethtool -c {nic}: {e}"), EXPECTED),
    }
}

fn on_off(b: bool) -> &'static str {
    if b { "on" } else { "off" }
}

/// The pid of a running process called `name` (its `/proc/PID/comm`: the first 15 bytes of the
/// name), other than this process.
pub fn running_process(view: &SystemView, name: &str) -> Option<u32> {
    let comm = &name.as_bytes()[..name.len().min(15)];
    let own = std::process::id();
    view.list("/proc")
        .ok()?
        .into_iter()
        .filter_map(|e| e.parse::<u32>().ok())
        .filter(|&pid| pid != own)
        .find(|pid| {
            view.read(format!("/proc/{pid}/comm"))
                .is_ok_and(|c| c.as_bytes() == comm)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_preemption_model_comes_from_the_flag_or_the_version() {
        assert_eq!(preemption_model(true, "#1 SMP PREEMPT_DYNAMIC"), PREEMPT_RT);
        assert_eq!(preemption_model(false, "#1 SMP PREEMPT_RT Thu"), PREEMPT_RT);
        assert_eq!(preemption_model(false, "#1 SMP PREEMPT RT"), PREEMPT_RT);
        assert_eq!(
            preemption_model(false, "#1 SMP PREEMPT_DYNAMIC @0"),
            "PREEMPT_DYNAMIC"
        );
        assert_eq!(
            preemption_model(false, "#1 SMP PREEMPT"),
            "PREEMPT (low-latency desktop)"
        );
        assert_eq!(
            preemption_model(false, "#1 SMP"),
            "no forced preemption (server)"
        );
    }
}
