//! Every verdict path of every fast check, on fixture trees of /proc and /sys
//! (`tests/fixtures/<case>/`) and a probe with injected limits, file-system space, ownership,
//! users and NIC coalescing. Nothing here is timed.
//!
//! | case | machine |
//! |---|---|
//! | `tuned` | 4-core industrial PC, PREEMPT_RT, cores 2-3 isolated, EtherCAT NIC `enp3s0` up, IRQ on the I/O core |
//! | `stock` | 8-thread desktop, PREEMPT_DYNAMIC, SMT, powersave, IRQs everywhere, NIC down, no capabilities |
//! | `vm` | 2-vCPU cloud VM: no cpufreq, no isolation, root |
//! | `broken` | files missing or garbled: every check that reads one says "unknown" |

use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};

use delta_config::{RealtimePlacement, RealtimeRequirement};
use delta_doctor::{
    Check, CheckedProcess, Coalescing, FileMeta, FsSpace, Probe, Report, Resource, Rlimit,
    SystemView, Target, UserInfo, Verdict, checks, run_fast_checks, shm,
};

const MIB: u64 = 1 << 20;

fn fixture(case: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(case)
}

/// Injected answers for what is not a file.
#[derive(Clone)]
struct Fake {
    rtprio: Result<Rlimit, io::ErrorKind>,
    memlock: Result<Rlimit, io::ErrorKind>,
    shm: Result<FsSpace, io::ErrorKind>,
    /// Keyed by the path as the machine names it (`/run/delta-rt`).
    meta: BTreeMap<PathBuf, FileMeta>,
    meta_error: bool,
    euid: u32,
    users: Vec<UserInfo>,
    user_lookup_fails: bool,
    coalescing: Result<Option<Coalescing>, io::ErrorKind>,
    root: PathBuf,
}

fn unlimited() -> Rlimit {
    Rlimit {
        soft: None,
        hard: None,
    }
}

fn limit(v: u64) -> Rlimit {
    Rlimit {
        soft: Some(v),
        hard: Some(v),
    }
}

fn dir(uid: u32, mode: u32) -> FileMeta {
    FileMeta {
        uid,
        gid: uid,
        mode,
        is_dir: true,
    }
}

impl Fake {
    /// A service user `delta` (uid 998) with the generated units' limits, a roomy /dev/shm and a
    /// private root path /run/delta-rt owned by delta.
    fn good(case: &str) -> Self {
        let mut meta = BTreeMap::new();
        meta.insert(PathBuf::from("/run/delta-rt"), dir(998, 0o700));
        meta.insert(PathBuf::from("/run"), dir(0, 0o755));
        meta.insert(PathBuf::from("/tmp"), dir(0, 0o1777));
        Self {
            rtprio: Ok(limit(85)),
            memlock: Ok(unlimited()),
            shm: Ok(FsSpace {
                total_bytes: 4096 * MIB,
                available_bytes: 4000 * MIB,
            }),
            meta,
            meta_error: false,
            euid: 998,
            users: vec![
                UserInfo {
                    name: "root".into(),
                    uid: 0,
                    gid: 0,
                },
                UserInfo {
                    name: "delta".into(),
                    uid: 998,
                    gid: 998,
                },
                UserInfo {
                    name: "alice".into(),
                    uid: 1000,
                    gid: 1000,
                },
            ],
            user_lookup_fails: false,
            coalescing: Ok(Some(Coalescing::default())),
            root: fixture(case),
        }
    }

    fn unmap(&self, path: &Path) -> PathBuf {
        Path::new("/").join(path.strip_prefix(&self.root).unwrap_or(path))
    }
}

impl Probe for Fake {
    fn rlimit(&self, resource: Resource) -> io::Result<Rlimit> {
        match resource {
            Resource::RtPrio => self.rtprio.map_err(io::Error::from),
            Resource::MemLock => self.memlock.map_err(io::Error::from),
        }
    }
    fn fs_space(&self, path: &Path) -> io::Result<FsSpace> {
        assert_eq!(self.unmap(path), Path::new("/dev/shm"));
        self.shm.map_err(io::Error::from)
    }
    fn metadata(&self, path: &Path) -> io::Result<Option<FileMeta>> {
        if self.meta_error {
            return Err(io::Error::from(io::ErrorKind::PermissionDenied));
        }
        Ok(self.meta.get(&self.unmap(path)).copied())
    }
    fn effective_uid(&self) -> u32 {
        self.euid
    }
    fn user_by_name(&self, name: &str) -> io::Result<Option<UserInfo>> {
        if self.user_lookup_fails {
            return Err(io::Error::other("nss down"));
        }
        Ok(self.users.iter().find(|u| u.name == name).cloned())
    }
    fn user_by_uid(&self, uid: u32) -> io::Result<Option<UserInfo>> {
        Ok(self.users.iter().find(|u| u.uid == uid).cloned())
    }
    fn coalescing(&self, _interface: &str) -> io::Result<Option<Coalescing>> {
        self.coalescing.map_err(io::Error::from)
    }
}

fn placement(core: usize, fifo_priority: i32) -> RealtimePlacement {
    RealtimePlacement {
        core,
        fifo_priority,
        realtime: RealtimeRequirement::Required,
    }
}

/// The tuned cell: controller on 3 (priority 80), I/O on 2 (85), user delta, NIC enp3s0.
fn target() -> Target {
    Target {
        process: CheckedProcess::Cell,
        controller: placement(3, 80),
        io: placement(2, 85),
        ipc_root: PathBuf::from("/run/delta-rt/"),
        control_period_s: 0.0005,
        service_user: Some("delta".into()),
        interface: Some("enp3s0".into()),
        shm_demand_bytes: shm::cell_demand_bytes(),
        spin_lead_us: None,
    }
}

fn view(case: &str, fake: Fake) -> SystemView {
    SystemView::new(fixture(case), Box::new(fake))
}

fn run(case: &str, fake: Fake, target: &Target) -> Report {
    run_fast_checks(&view(case, fake), target)
}

/// Asserts the verdict of `check` and that a non-ok check carries a fix and an ok one none;
/// returns it for more assertions.
fn expect(check: Check, verdict: Verdict) -> Check {
    assert_eq!(check.verdict, verdict, "{}: {check:#?}", check.name);
    assert_eq!(
        check.fix.is_some(),
        verdict != Verdict::Ok,
        "{}: fix only when not ok: {check:#?}",
        check.name
    );
    assert!(!check.measured.is_empty() && !check.expected.is_empty());
    check
}

fn has(check: &Check, text: &str) {
    let all = format!(
        "{} | {} | {}",
        check.measured,
        check.expected,
        check.fix.as_deref().unwrap_or("")
    );
    assert!(
        all.contains(text),
        "{}: {text:?} not in {all:?}",
        check.name
    );
}

const ALL: [&str; 14] = [
    "kernel",
    "sched-fifo",
    "memlock",
    "cpu-cores",
    "core-isolation",
    "cpu-governor",
    "smt",
    "irq-affinity",
    "rt-throttling",
    "dev-shm",
    "ipc-root",
    "nic-link",
    "nic-cap-net-raw",
    "nic-coalescing",
];

// --- whole machines -------------------------------------------------------------------------

#[test]
fn a_tuned_machine_is_fit() {
    let report = run("tuned", Fake::good("tuned"), &target());
    let names: Vec<&str> = report.checks.iter().map(|c| c.name).collect();
    assert_eq!(names, ALL);
    for c in &report.checks {
        expect(c.clone(), Verdict::Ok);
    }
    assert_eq!(report.verdict, Verdict::Ok);
    assert_eq!(report.verdict.exit_code(), 0);
    // The NIC's own IRQ on the I/O core is where it belongs.
    has(
        report.get("irq-affinity").unwrap(),
        "NIC IRQ 25 on the I/O core",
    );
}

#[test]
fn a_stock_desktop_is_unfit_and_says_why() {
    let mut fake = Fake::good("stock");
    fake.euid = 1000;
    fake.rtprio = Ok(limit(0));
    fake.memlock = Ok(limit(8 * MIB));
    let report = run("stock", fake, &target());
    let verdicts: BTreeMap<&str, Verdict> =
        report.checks.iter().map(|c| (c.name, c.verdict)).collect();
    let want = [
        ("kernel", Verdict::Degraded),
        ("sched-fifo", Verdict::Unfit),
        ("memlock", Verdict::Unfit),
        ("cpu-cores", Verdict::Ok),
        ("core-isolation", Verdict::Degraded),
        ("cpu-governor", Verdict::Degraded),
        ("smt", Verdict::Degraded),
        ("irq-affinity", Verdict::Degraded),
        ("rt-throttling", Verdict::Ok),
        ("dev-shm", Verdict::Ok),
        ("ipc-root", Verdict::Ok),
        ("nic-link", Verdict::Unfit),
        ("nic-cap-net-raw", Verdict::Unfit),
        ("nic-coalescing", Verdict::Ok),
    ];
    assert_eq!(verdicts, want.into_iter().collect());
    assert_eq!(report.verdict, Verdict::Unfit);
    assert_eq!(report.verdict.exit_code(), 2);
    assert_eq!(
        report.not_ok(),
        [
            "kernel",
            "sched-fifo",
            "memlock",
            "core-isolation",
            "cpu-governor",
            "smt",
            "irq-affinity",
            "nic-link",
            "nic-cap-net-raw"
        ]
    );
}

#[test]
fn a_development_vm_is_degraded() {
    // Root, so SCHED_FIFO and mlockall are permitted; nothing is isolated.
    let mut fake = Fake::good("vm");
    fake.euid = 0;
    fake.rtprio = Ok(limit(0));
    fake.memlock = Ok(limit(8 * MIB));
    fake.meta
        .insert(PathBuf::from("/tmp/delta-rt"), dir(0, 0o700));
    let t = Target {
        controller: placement(1, 80),
        io: placement(0, 85),
        ipc_root: PathBuf::from("/tmp/delta-rt/"),
        service_user: None,
        interface: None,
        ..target()
    };
    let report = run("vm", fake, &t);
    assert_eq!(report.verdict, Verdict::Degraded);
    assert_eq!(report.verdict.exit_code(), 1);
    assert_eq!(
        report.not_ok(),
        ["kernel", "core-isolation", "irq-affinity", "ipc-root"]
    );
    has(
        report.get("sched-fifo").unwrap(),
        "CAP_SYS_NICE (uid 0 (root))",
    );
    has(report.get("memlock").unwrap(), "CAP_IPC_LOCK");
    has(report.get("cpu-governor").unwrap(), "no cpufreq");
    has(report.get("smt").unwrap(), "smt/control = notsupported");
    let iso = report.get("core-isolation").unwrap();
    // Two cores, both pinned: nothing left for housekeeping, and core 0 is pinned.
    has(iso, "no core left for housekeeping");
    has(iso, "keep core 0 for housekeeping");
    has(report.get("ipc-root").unwrap(), "below world-writable /tmp");
    for nic in ["nic-link", "nic-cap-net-raw", "nic-coalescing"] {
        has(report.get(nic).unwrap(), "not configured");
    }
}

#[test]
fn unreadable_inputs_are_unknown_never_ok() {
    let mut fake = Fake::good("broken");
    fake.rtprio = Err(io::ErrorKind::PermissionDenied);
    fake.memlock = Err(io::ErrorKind::PermissionDenied);
    fake.meta_error = true;
    fake.coalescing = Err(io::ErrorKind::NotFound);
    let t = Target {
        controller: placement(1, 80),
        io: placement(0, 85),
        ..target()
    };
    let report = run("broken", fake, &t);
    for name in [
        "kernel",
        "sched-fifo",
        "memlock",
        "cpu-cores",
        "core-isolation",
        "cpu-governor",
        "smt",
        "irq-affinity",
        "ipc-root",
        "nic-link",
        "nic-coalescing",
    ] {
        let c = expect(report.get(name).unwrap().clone(), Verdict::Degraded);
        has(&c, "unknown");
    }
    // No CapEff line: the capability is not there for the NIC.
    has(report.get("nic-cap-net-raw").unwrap(), "unknown");
    has(
        report.get("core-isolation").unwrap(),
        "\"x\" is not a CPU number",
    );
    has(
        report.get("cpu-cores").unwrap(),
        "/sys/devices/system/cpu/online",
    );
    has(report.get("smt").unwrap(), "thread_siblings_list");
}

#[test]
fn the_report_serialises_with_one_entry_per_check() {
    let report = run("stock", Fake::good("stock"), &target());
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["verdict"], "unfit");
    let checks = json["checks"].as_array().unwrap();
    assert_eq!(checks.len(), ALL.len());
    for (c, name) in checks.iter().zip(ALL) {
        assert_eq!(c["name"], name);
        assert!(["ok", "degraded", "unfit"].contains(&c["verdict"].as_str().unwrap()));
        for key in ["measured", "expected"] {
            assert!(c[key].is_string(), "{name}.{key}");
        }
        assert_eq!(c["fix"].is_string(), c["verdict"] != "ok", "{name}");
        assert!(c.get("histogram").is_none());
    }
}

// --- one check at a time --------------------------------------------------------------------

#[test]
fn kernel_verdicts() {
    let rt = checks::kernel(&view("tuned", Fake::good("tuned")));
    has(&expect(rt, Verdict::Ok), "6.1.0-27-rt-amd64, PREEMPT_RT");
    let stock = checks::kernel(&view("stock", Fake::good("stock")));
    has(
        &expect(stock, Verdict::Degraded),
        "PREEMPT_DYNAMIC with preempt=full",
    );
    let gone = checks::kernel(&view("broken", Fake::good("broken")));
    has(&expect(gone, Verdict::Degraded), "unknown");
}

#[test]
fn sched_fifo_verdicts() {
    let t = target();
    // CAP_SYS_NICE is enough whatever the limit.
    let mut root = Fake::good("vm");
    root.rtprio = Ok(limit(0));
    expect(checks::sched_fifo(&view("vm", root), &t), Verdict::Ok);
    // No capability: RLIMIT_RTPRIO decides, against the highest configured priority (85).
    for (lim, verdict) in [
        (Some(85), Verdict::Ok),
        (None, Verdict::Ok),
        (Some(99), Verdict::Ok),
        (Some(84), Verdict::Unfit),
        (Some(0), Verdict::Unfit),
    ] {
        let mut f = Fake::good("stock");
        f.euid = 1000;
        f.rtprio = Ok(Rlimit {
            soft: lim,
            hard: lim,
        });
        let c = expect(checks::sched_fifo(&view("stock", f), &t), verdict);
        has(&c, ">= 85");
        if verdict == Verdict::Unfit {
            has(&c, "LimitRTPRIO=85");
            has(&c, "uid 1000 (alice)");
        }
    }
    // The controller checking itself needs only its own priority (its unit's LimitRTPRIO=80).
    let own = Target {
        process: CheckedProcess::Controller,
        ..target()
    };
    for (lim, verdict) in [(80, Verdict::Ok), (79, Verdict::Unfit)] {
        let mut f = Fake::good("stock");
        f.rtprio = Ok(limit(lim));
        let c = expect(checks::sched_fifo(&view("stock", f), &own), verdict);
        has(&c, ">= 80 ([controller].fifo_priority)");
    }
}

#[test]
fn memlock_verdicts() {
    expect(checks::memlock(&view("vm", Fake::good("vm"))), Verdict::Ok);
    for (lim, verdict) in [
        (None, Verdict::Ok),
        (Some(1 << 40), Verdict::Degraded),
        (Some(256 * MIB), Verdict::Degraded),
        (Some(256 * MIB - 1), Verdict::Unfit),
        (Some(8 * MIB), Verdict::Unfit),
    ] {
        let mut f = Fake::good("stock");
        f.memlock = Ok(Rlimit {
            soft: lim,
            hard: lim,
        });
        let c = expect(checks::memlock(&view("stock", f)), verdict);
        if verdict != Verdict::Ok {
            has(&c, "LimitMEMLOCK=infinity");
        }
    }
}

#[test]
fn cpu_core_verdicts() {
    let v = view("tuned", Fake::good("tuned"));
    expect(checks::cpu_cores(&v, &target()), Verdict::Ok);
    let shared = Target {
        io: placement(3, 85),
        ..target()
    };
    has(
        &expect(checks::cpu_cores(&v, &shared), Verdict::Degraded),
        "one core for both",
    );
    let offline = Target {
        controller: placement(7, 80),
        ..target()
    };
    let c = expect(checks::cpu_cores(&v, &offline), Verdict::Unfit);
    has(&c, "not online: core 7 (controller)");
    has(&c, "online CPUs (0-3)");
}

#[test]
fn core_isolation_verdicts() {
    let v = view("tuned", Fake::good("tuned"));
    expect(checks::core_isolation(&v, &target()), Verdict::Ok);
    // Core 1 is a housekeeping core there.
    let t = Target {
        controller: placement(1, 80),
        ..target()
    };
    let c = expect(checks::core_isolation(&v, &t), Verdict::Degraded);
    has(
        &c,
        "core 1 (controller) not in isolcpus, nohz_full, rcu_nocbs",
    );
    has(&c, "irqaffinity=0,3");
    let stock = checks::core_isolation(&view("stock", Fake::good("stock")), &target());
    let c = expect(stock, Verdict::Degraded);
    has(&c, "no isolcpus, no nohz_full, no rcu_nocbs");
    has(
        &c,
        "isolcpus=managed_irq,domain,2-3 nohz_full=2-3 rcu_nocbs=2-3",
    );
}

#[test]
fn governor_verdicts() {
    expect(
        checks::cpu_governor(&view("tuned", Fake::good("tuned")), &target()),
        Verdict::Ok,
    );
    let c = checks::cpu_governor(&view("stock", Fake::good("stock")), &target());
    let c = expect(c, Verdict::Degraded);
    has(&c, "core 3: powersave, core 2: schedutil");
    has(&c, "cpufreq/scaling_governor");
    let vm = Target {
        controller: placement(1, 80),
        io: placement(0, 85),
        ..target()
    };
    has(
        &expect(
            checks::cpu_governor(&view("vm", Fake::good("vm")), &vm),
            Verdict::Ok,
        ),
        "no cpufreq",
    );
}

#[test]
fn smt_verdicts() {
    expect(
        checks::smt(&view("tuned", Fake::good("tuned")), &target()),
        Verdict::Ok,
    );
    let c = expect(
        checks::smt(&view("stock", Fake::good("stock")), &target()),
        Verdict::Degraded,
    );
    has(
        &c,
        "core 3 (controller) shares its physical core with CPU 7",
    );
    has(&c, "core 2 (I/O) shares its physical core with CPU 6");
}

#[test]
fn irq_affinity_verdicts() {
    expect(
        checks::irq_affinity(&view("tuned", Fake::good("tuned")), &target()),
        Verdict::Ok,
    );
    // Without a configured NIC, its IRQ on the I/O core counts against the core.
    let no_nic = Target {
        interface: None,
        ..target()
    };
    let c = expect(
        checks::irq_affinity(&view("tuned", Fake::good("tuned")), &no_nic),
        Verdict::Degraded,
    );
    has(
        &c,
        "core 2: 1 of 7 IRQs may run there: 25 enp3s0 (9876543 there)",
    );
    let c = expect(
        checks::irq_affinity(&view("stock", Fake::good("stock")), &target()),
        Verdict::Degraded,
    );
    has(&c, "core 2: 5 of 6 IRQs");
    has(&c, "core 3: 6 of 6 IRQs");
    has(&c, "120 nvme0q1 (331 there)");
    has(&c, "irqaffinity=0-1,4-7");
    // The NIC's IRQ is only excused on the I/O core, not on the controller's.
    has(&c, "121 enp3s0 (556677 there)");
}

#[test]
fn dev_shm_verdicts() {
    let need = shm::cell_demand_bytes();
    let t = target();
    for (avail, verdict) in [
        (Ok(2 * need), Verdict::Ok),
        (Ok(2 * need - 1), Verdict::Degraded),
        (Ok(need), Verdict::Degraded),
        (Ok(need - 1), Verdict::Unfit),
        (Ok(0), Verdict::Unfit),
        (Err(io::ErrorKind::NotFound), Verdict::Unfit),
    ] {
        let mut f = Fake::good("tuned");
        f.shm = avail.map(|a| FsSpace {
            total_bytes: 64 * MIB,
            available_bytes: a,
        });
        let c = expect(checks::dev_shm(&view("tuned", f), &t), verdict);
        if verdict != Verdict::Ok {
            has(&c, "/dev/shm");
        }
    }
}

#[test]
fn ipc_root_verdicts() {
    let t = target();
    let check = |f: Fake, t: &Target| checks::ipc_root(&view("tuned", f), t);
    let with = |m: Option<FileMeta>| {
        let mut f = Fake::good("tuned");
        match m {
            Some(m) => f.meta.insert(PathBuf::from("/run/delta-rt"), m),
            None => f.meta.remove(Path::new("/run/delta-rt")),
        };
        f
    };
    has(
        &expect(check(Fake::good("tuned"), &t), Verdict::Ok),
        "directory, owner delta (uid 998), mode 0700",
    );
    // Missing: the first process creates it, but the operator should.
    has(
        &expect(check(with(None), &t), Verdict::Degraded),
        "install -d -m 0700 -o delta -g delta /run/delta-rt/",
    );
    // Readable by others.
    expect(check(with(Some(dir(998, 0o750))), &t), Verdict::Degraded);
    expect(check(with(Some(dir(998, 0o755))), &t), Verdict::Degraded);
    // Writable by others: the processes refuse it.
    has(
        &expect(check(with(Some(dir(998, 0o770))), &t), Verdict::Unfit),
        "refuse",
    );
    expect(check(with(Some(dir(998, 0o1777))), &t), Verdict::Unfit);
    // The owner cannot write.
    expect(check(with(Some(dir(998, 0o500))), &t), Verdict::Unfit);
    // Another user's.
    has(
        &expect(check(with(Some(dir(0, 0o700))), &t), Verdict::Unfit),
        "owner root (uid 0)",
    );
    // A file.
    let file = FileMeta {
        is_dir: false,
        ..dir(998, 0o600)
    };
    has(
        &expect(check(with(Some(file)), &t), Verdict::Unfit),
        "not a directory",
    );
    // Under world-writable /tmp.
    let tmp = Target {
        ipc_root: PathBuf::from("/tmp/delta-rt/"),
        ..target()
    };
    let mut f = Fake::good("tuned");
    f.meta
        .insert(PathBuf::from("/tmp/delta-rt"), dir(998, 0o700));
    has(
        &expect(check(f, &tmp), Verdict::Degraded),
        "root_path = \"/run/delta-rt/\"",
    );
    // The service user does not exist, or cannot be looked up.
    let nobody = Target {
        service_user: Some("nobody-here".into()),
        ..target()
    };
    has(
        &expect(check(Fake::good("tuned"), &nobody), Verdict::Unfit),
        "does not exist",
    );
    let mut f = Fake::good("tuned");
    f.user_lookup_fails = true;
    has(&expect(check(f, &t), Verdict::Degraded), "unknown");
    // No --user: the user running the check is the service user.
    let me = Target {
        service_user: None,
        ..target()
    };
    let mut f = Fake::good("tuned");
    f.euid = 1000;
    has(
        &expect(check(f, &me), Verdict::Unfit),
        "owned by alice (uid 1000)",
    );
}

#[test]
fn nic_verdicts() {
    let t = target();
    let tuned = || view("tuned", Fake::good("tuned"));
    has(
        &expect(checks::nic_link(&tuned(), &t), Verdict::Ok),
        "enp3s0: operstate up, carrier 1",
    );
    has(
        &expect(checks::nic_cap_net_raw(&tuned(), &t), Verdict::Ok),
        "CAP_NET_RAW (uid 998 (delta))",
    );
    expect(checks::nic_coalescing(&tuned(), &t), Verdict::Ok);

    // Absent, and a name that cannot be one.
    for name in ["eth9", "../../etc", ""] {
        let absent = Target {
            interface: Some(name.into()),
            ..target()
        };
        let c = expect(checks::nic_link(&tuned(), &absent), Verdict::Unfit);
        has(&c, "present: enp3s0, enp4s0, lo");
    }
    // Link down, no capability.
    let stock = view("stock", Fake::good("stock"));
    has(
        &expect(checks::nic_link(&stock, &t), Verdict::Unfit),
        "operstate down, carrier 0",
    );
    has(
        &expect(checks::nic_cap_net_raw(&stock, &t), Verdict::Unfit),
        "AmbientCapabilities=CAP_NET_RAW",
    );

    // Coalescing: off, unsupported, on, adaptive, frames, unreadable.
    let coal = |c: Result<Option<Coalescing>, io::ErrorKind>| {
        let mut f = Fake::good("tuned");
        f.coalescing = c;
        checks::nic_coalescing(&view("tuned", f), &t)
    };
    has(
        &expect(coal(Ok(None)), Verdict::Ok),
        "does not report coalescing",
    );
    let on = Coalescing {
        rx_usecs: 50,
        ..Default::default()
    };
    has(
        &expect(coal(Ok(Some(on))), Verdict::Degraded),
        "ethtool -C enp3s0 adaptive-rx off rx-usecs 0 rx-frames 1",
    );
    let adaptive = Coalescing {
        adaptive_rx: true,
        ..Default::default()
    };
    expect(coal(Ok(Some(adaptive))), Verdict::Degraded);
    let frames = Coalescing {
        rx_frames: 8,
        ..Default::default()
    };
    expect(coal(Ok(Some(frames))), Verdict::Degraded);
    let one_frame = Coalescing {
        rx_frames: 1,
        tx_usecs: 25,
        ..Default::default()
    };
    expect(coal(Ok(Some(one_frame))), Verdict::Ok);
    has(
        &expect(
            coal(Err(io::ErrorKind::PermissionDenied)),
            Verdict::Degraded,
        ),
        "unknown",
    );

    // Not configured: all three ok, and say so.
    let none = Target {
        interface: None,
        ..target()
    };
    let v = view("stock", Fake::good("stock"));
    for c in [
        checks::nic_link(&v, &none),
        checks::nic_cap_net_raw(&v, &none),
        checks::nic_coalescing(&v, &none),
    ] {
        has(&expect(c, Verdict::Ok), "not configured");
    }
}

#[test]
fn a_running_controller_is_found_by_its_name() {
    let v = view("tuned", Fake::good("tuned"));
    assert_eq!(checks::running_process(&v, "delta-controller"), Some(4242));
    assert_eq!(checks::running_process(&v, "delta-sim-io"), Some(4243));
    assert_eq!(checks::running_process(&v, "delta-planner"), None);
    assert_eq!(checks::running_process(&v, "delta-sim"), None);
}

#[test]
fn the_target_follows_the_config() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/delta-rt.toml");
    let cfg = delta_config::CellConfig::load(&path).unwrap();
    let t = Target::from_config(&cfg);
    assert_eq!(t.process, CheckedProcess::Cell);
    assert_eq!(
        Target::for_controller(&cfg),
        Target {
            process: CheckedProcess::Controller,
            ..t.clone()
        }
    );
    assert_eq!(t.controller.core, cfg.runtime.controller.placement.core);
    assert_eq!(t.io.fifo_priority, cfg.runtime.io.placement.fifo_priority);
    assert_eq!(t.ipc_root, cfg.runtime.ipc.root_path);
    assert_eq!(t.control_period_s, cfg.cell.control_period_s);
    assert_eq!(t.service_user, None);
    assert_eq!(t.interface, None);
    assert_eq!(t.shm_demand_bytes, shm::cell_demand_bytes());
}

#[test]
fn rt_throttling_verdicts() {
    let v = view("vm", Fake::good("vm"));
    // event wake: nothing spins.
    expect(checks::rt_throttling(&v, &target()), Verdict::Ok);
    let spin = |lead: u32| Target {
        spin_lead_us: Some(lead),
        ..target()
    };
    // The VM: throttling at 950000 of 1000000 µs.
    let whole = expect(checks::rt_throttling(&v, &spin(0)), Verdict::Degraded);
    has(&whole, "polls its whole core");
    has(&whole, "taken off its core for 50 ms of every 1000 ms");
    has(&whole, "spin_lead_us");
    let led = expect(checks::rt_throttling(&v, &spin(200)), Verdict::Ok);
    has(&led, "polls 40 % of each 500 µs cycle");
    expect(checks::rt_throttling(&v, &spin(480)), Verdict::Degraded);
    // Tuned: throttling off.
    let t = view("tuned", Fake::good("tuned"));
    has(
        &expect(checks::rt_throttling(&t, &spin(0)), Verdict::Ok),
        "RT throttling off (-1)",
    );
    // Unreadable: unknown, never ok.
    let b = view("broken", Fake::good("broken"));
    expect(checks::rt_throttling(&b, &spin(200)), Verdict::Degraded);
}
