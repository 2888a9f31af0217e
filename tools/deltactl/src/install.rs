//! `deltactl install`: the release binaries, the cell config and systemd units generated from it.
//!
//! Layout under `--prefix DIR`:
//!
//! | what | where |
//! |---|---|
//! | `deltactl`, `delta-sim-io`, `delta-controller`, `delta-planner` | `DIR/bin/` |
//! | the cell config | `DIR/etc/delta-rt/delta-rt.toml` (`/etc/delta-rt/` for `/usr` and `/`) |
//! | `delta-sim-io.service`, `delta-controller.service`, `delta-planner.service`, `delta-cell.target`, `delta-doctor.service` | `DIR/lib/systemd/system/` |
//! | the service user for systemd-sysusers | `DIR/lib/sysusers.d/delta-rt.conf` |
//!
//! Restart policies follow the roles: the I/O process and the controller never restart on their
//! own (a restart would command torque again with nobody watching; the I/O watchdog has put the
//! drives in their safe state and latched the fault), the planner restarts on failure (the
//! controller holds the reference meanwhile). Order: I/O, then controller, then planner; stopping
//! the target stops them in reverse.

use anyhow::{Context, Result, bail};
use clap::Args;
use delta_config::{CellConfig, ClockMode, IoBackend, RealtimePlacement};
use delta_service::ServiceArgs;
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The binaries installed.
pub const BINARIES: [&str; 7] = [
    "deltactl",
    "delta-sim-io",
    "delta-ethercat-io",
    "delta-controller",
    "delta-planner",
    "delta-logger",
    "delta-bridge",
];
/// The I/O unit with simulated drives (`--io sim`).
pub const IO_UNIT: &str = "delta-sim-io.service";
/// The I/O unit on EtherCAT drives (`--io ethercat`).
pub const ETHERCAT_IO_UNIT: &str = "delta-ethercat-io.service";
pub const LOGGER_UNIT: &str = "delta-logger.service";
/// The cell on Zenoh; installed, started only once enabled (`systemctl enable delta-bridge`).
pub const BRIDGE_UNIT: &str = "delta-bridge.service";
pub const CONTROLLER_UNIT: &str = "delta-controller.service";
pub const PLANNER_UNIT: &str = "delta-planner.service";
pub const DOCTOR_UNIT: &str = "delta-doctor.service";
pub const TARGET_UNIT: &str = "delta-cell.target";

#[derive(Args, Debug)]
pub struct InstallArgs {
    /// Install prefix: binaries in DIR/bin, the config in DIR/etc/delta-rt (/etc/delta-rt for
    /// /usr and /), units in DIR/lib/systemd/system.
    #[arg(long, value_name = "DIR")]
    prefix: PathBuf,
    /// The user the services run as (created by systemd-sysusers from lib/sysusers.d).
    #[arg(long, value_name = "NAME", default_value = "delta")]
    user: String,
    /// Print the files that would be written, write nothing.
    #[arg(long)]
    dry_run: bool,
    /// The EtherCAT NIC: the I/O unit gets CAP_NET_RAW and the doctor unit checks the NIC
    /// (default with `--io ethercat`: `[ethercat].interface`).
    #[arg(long, value_name = "IF")]
    interface: Option<String>,
    /// The I/O process the cell runs: simulated drives, or CiA 402 drives over EtherCAT.
    #[arg(long, value_enum, default_value = "sim")]
    io: IoBackend,
    /// Control law the controller unit runs.
    #[arg(long, value_enum, default_value = "abf-ntsmc")]
    controller: delta_control::ControllerKind,
    /// Gain profile the controller unit runs.
    #[arg(long, default_value = "recommended")]
    profile: String,
    /// Plant scenario of the simulated I/O unit.
    #[arg(long, default_value = "paper")]
    scenario: String,
    /// Trajectory the planner unit runs.
    #[arg(long, default_value = "door")]
    trajectory: String,
}

/// Everything the units are generated from.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitPlan {
    pub bin_dir: PathBuf,
    pub config_path: PathBuf,
    pub user: String,
    pub cell: String,
    pub controller: RealtimePlacement,
    pub io: RealtimePlacement,
    pub ipc_root: PathBuf,
    pub interface: Option<String>,
    pub io_backend: IoBackend,
    pub law: delta_control::ControllerKind,
    pub profile: String,
    pub scenario: String,
    pub trajectory: String,
    /// Cores for the non-real-time planner (online minus pinned), when any are left.
    pub housekeeping: Option<BTreeSet<usize>>,
}

/// Characters accepted in a path written into a unit (no quoting or specifier expansion needed).
fn unit_safe_path(what: &str, p: &Path) -> Result<String> {
    let s = p
        .to_str()
        .with_context(|| format!("{what} {}: not valid UTF-8", p.display()))?;
    let ok = s.starts_with('/')
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._+-@".contains(c));
    if !ok {
        bail!(
            "{what} {s:?}: allowed an absolute path of A-Z a-z 0-9 and / . _ + - @ (it goes into \
             systemd unit files unquoted)"
        );
    }
    Ok(s.to_string())
}

/// The `ExecStart=` line of the service `args` start, its binary in `bin`. Every value in it has
/// passed the checks above (no quoting needed in a unit), so the arguments are joined as they are.
fn exec_start<A: ServiceArgs>(bin: &str, args: &A) -> String {
    let mut line = format!("ExecStart={bin}/{}", A::BINARY);
    for arg in args.to_args() {
        line.push(' ');
        line.push_str(&arg.to_string_lossy());
    }
    line
}

/// A user name systemd-sysusers and useradd accept: `[a-z_][a-z0-9_-]*`, at most 31 characters.
fn check_user(user: &str) -> Result<()> {
    let mut chars = user.chars();
    let first_ok = chars
        .next()
        .is_some_and(|c| c.is_ascii_lowercase() || c == '_');
    let rest_ok =
        chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-');
    if !first_ok || !rest_ok || user.len() > 31 {
        bail!("--user {user:?}: allowed 1 to 31 characters of a-z 0-9 _ -, starting with a-z or _");
    }
    if user == "root" {
        bail!(
            "--user root: allowed any user but root: the cell runs as a dedicated user (e.g. --user delta)"
        );
    }
    Ok(())
}

fn check_interface(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= 15
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c));
    if !ok {
        bail!("--interface {name:?}: allowed 1 to 15 characters of A-Z a-z 0-9 . _ -");
    }
    Ok(())
}

/// Where the config goes for `prefix`.
pub fn config_dir(prefix: &Path) -> PathBuf {
    if prefix == Path::new("/usr") || prefix == Path::new("/") {
        PathBuf::from("/etc/delta-rt")
    } else {
        prefix.join("etc/delta-rt")
    }
}

fn join(cpus: &BTreeSet<usize>) -> String {
    cpus.iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The `[Service]` lines of a real-time process.
fn realtime_lines(out: &mut String, p: &RealtimePlacement) {
    let _ = writeln!(out, "CPUAffinity={}", p.core);
    let _ = writeln!(out, "CPUSchedulingPolicy=fifo");
    let _ = writeln!(out, "CPUSchedulingPriority={}", p.fifo_priority);
    let _ = writeln!(out, "CPUSchedulingResetOnFork=yes");
    let _ = writeln!(out, "LimitRTPRIO={}", p.fifo_priority);
    let _ = writeln!(out, "LimitMEMLOCK=infinity");
}

/// User, IPC and hardening lines every unit of the cell shares.
fn common_lines(out: &mut String, plan: &UnitPlan, root: &str) {
    let _ = writeln!(out, "User={}", plan.user);
    let _ = writeln!(out, "Group={}", plan.user);
    let _ = writeln!(
        out,
        "Environment={}=info",
        delta_rt_support::log::LOG_FILTER_ENV
    );
    let _ = writeln!(
        out,
        "# iceoryx2 keeps the cell's segments in /dev/shm and its files in {root}: systemd must not"
    );
    let _ = writeln!(
        out,
        "# remove them when one unit of the user stops (the others still use them)."
    );
    let _ = writeln!(out, "RemoveIPC=no");
    let _ = writeln!(out, "PrivateTmp=no");
    if let Some(rel) = root.strip_prefix("/run/") {
        let rel = rel.trim_end_matches('/');
        let _ = writeln!(out, "RuntimeDirectory={rel}");
        let _ = writeln!(out, "RuntimeDirectoryMode=0700");
        let _ = writeln!(out, "RuntimeDirectoryPreserve=yes");
    } else if let Some(rel) = root.strip_prefix("/var/lib/") {
        let rel = rel.trim_end_matches('/');
        let _ = writeln!(out, "StateDirectory={rel}");
        let _ = writeln!(out, "StateDirectoryMode=0700");
    }
    let _ = writeln!(out, "NoNewPrivileges=yes");
    let _ = writeln!(out, "ProtectSystem=full");
    let _ = writeln!(out, "ProtectHome=yes");
}

fn header(out: &mut String, plan: &UnitPlan) {
    let _ = writeln!(
        out,
        "# Generated by `deltactl install` from {} (cell {}). Re-run it after editing the config;",
        plan.config_path.display(),
        plan.cell
    );
    let _ = writeln!(out, "# edits here are overwritten.");
}

impl UnitPlan {
    /// The I/O unit's file name.
    pub fn io_unit(&self) -> &'static str {
        match self.io_backend {
            IoBackend::Sim => IO_UNIT,
            IoBackend::Ethercat => ETHERCAT_IO_UNIT,
        }
    }
}

/// The unit files, by file name, in install order.
pub fn units(plan: &UnitPlan) -> Result<Vec<(&'static str, String)>> {
    let bin = unit_safe_path("binary directory", &plan.bin_dir)?;
    let cfg = unit_safe_path("config path", &plan.config_path)?;
    let root = unit_safe_path("[ipc].root_path", &plan.ipc_root)?;
    check_user(&plan.user)?;
    if let Some(i) = &plan.interface {
        check_interface(i)?;
    }
    for (what, v) in [
        ("--profile", &plan.profile),
        ("--scenario", &plan.scenario),
        ("--trajectory", &plan.trajectory),
    ] {
        if v.is_empty()
            || !v
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-".contains(c))
        {
            bail!("{what} {v:?}: allowed 1 or more characters of A-Z a-z 0-9 _ -");
        }
    }
    let cell = &plan.cell;
    let io_unit = plan.io_unit();
    let nic = match (plan.io_backend, &plan.interface) {
        (IoBackend::Ethercat, None) => bail!(
            "--io ethercat: the I/O unit needs the segment's NIC: give --interface IF or set \
             [ethercat].interface in the config"
        ),
        (_, nic) => nic.clone(),
    };

    // Every service's command line: the cell's configuration, and the I/O clock on wall time
    // until the unit is stopped.
    let common = delta_service::CommonArgs {
        config: Some(cfg.clone().into()),
        ..delta_service::CommonArgs::default()
    };
    let runs_until_stopped = delta_io::ClockArgs {
        clock: ClockMode::Realtime,
        rate: None,
        duration: 0.0,
    };

    // --- I/O ---
    let mut io = String::new();
    header(&mut io, plan);
    let _ = writeln!(io, "[Unit]");
    let drives = match (&plan.io_backend, &nic) {
        (IoBackend::Ethercat, Some(n)) => format!("EtherCAT drives on {n}"),
        _ => "simulated drives".to_string(),
    };
    let _ = writeln!(
        io,
        "Description=delta-rt I/O of cell {cell} ({drives}, SCHED_FIFO {} on core {})",
        plan.io.fifo_priority, plan.io.core
    );
    let _ = writeln!(io, "PartOf={TARGET_UNIT}");
    let _ = writeln!(io, "Before={CONTROLLER_UNIT} {PLANNER_UNIT}");
    let _ = writeln!(io);
    let _ = writeln!(io, "[Service]");
    let _ = writeln!(io, "Type=exec");
    match (&plan.io_backend, &nic) {
        (IoBackend::Ethercat, Some(n)) => {
            let args = delta_ethercat_io::Args {
                common: common.clone(),
                interface: Some(n.clone()),
                timing: runs_until_stopped.clone(),
            };
            let _ = writeln!(io, "{}", exec_start(&bin, &args));
        }
        _ => {
            let args = delta_sim_io::Args {
                common: common.clone(),
                scenario: plan.scenario.clone(),
                trajectory: plan.trajectory.clone(),
                job: None,
                timing: runs_until_stopped.clone(),
                pace_logger: false,
                belt_seed: delta_sim_io::DEFAULT_BELT_SEED,
            };
            let _ = writeln!(io, "{}", exec_start(&bin, &args));
        }
    }
    common_lines(&mut io, plan, &root);
    realtime_lines(&mut io, &plan.io);
    match &nic {
        Some(nic) => {
            let _ = writeln!(io, "# Raw Ethernet frames on the EtherCAT NIC {nic}.");
            let _ = writeln!(io, "AmbientCapabilities=CAP_NET_RAW");
            let _ = writeln!(io, "CapabilityBoundingSet=CAP_NET_RAW");
        }
        None => {
            let _ = writeln!(io, "CapabilityBoundingSet=");
        }
    }
    let _ = writeln!(
        io,
        "# Never restart on its own: after a crash the drives are in their safe state with the"
    );
    let _ = writeln!(
        io,
        "# fault latched; an operator restarts the cell (`systemctl restart {TARGET_UNIT}`)."
    );
    let _ = writeln!(io, "Restart=no");
    let _ = writeln!(io, "KillSignal=SIGTERM");
    let _ = writeln!(io, "TimeoutStopSec=15");

    // --- controller ---
    let mut ctrl = String::new();
    header(&mut ctrl, plan);
    let _ = writeln!(ctrl, "[Unit]");
    let _ = writeln!(
        ctrl,
        "Description=delta-rt controller of cell {cell} ({}, SCHED_FIFO {} on core {})",
        plan.law.cli_name(),
        plan.controller.fifo_priority,
        plan.controller.core
    );
    let _ = writeln!(ctrl, "PartOf={TARGET_UNIT}");
    let _ = writeln!(
        ctrl,
        "# Needs the I/O process: started after it, stopped with it."
    );
    let _ = writeln!(ctrl, "BindsTo={io_unit}");
    let _ = writeln!(ctrl, "After={io_unit}");
    let _ = writeln!(ctrl, "Before={PLANNER_UNIT}");
    let _ = writeln!(ctrl);
    let _ = writeln!(ctrl, "[Service]");
    let _ = writeln!(ctrl, "Type=exec");
    let args = delta_controller::Args {
        common: common.clone(),
        controller: plan.law,
        profile: plan.profile.clone(),
        clock: ClockMode::Realtime,
        rate: None,
        trace: None,
        wake: None,
        trace_cycles: delta_controller::args::DEFAULT_TRACE_CYCLES,
    };
    let _ = writeln!(ctrl, "{}", exec_start(&bin, &args));
    common_lines(&mut ctrl, plan, &root);
    realtime_lines(&mut ctrl, &plan.controller);
    let _ = writeln!(ctrl, "CapabilityBoundingSet=");
    let _ = writeln!(
        ctrl,
        "# Never restart on its own: a restarted controller would command torque again into a"
    );
    let _ = writeln!(
        ctrl,
        "# robot nobody has looked at; the I/O watchdog has stopped the drives."
    );
    let _ = writeln!(ctrl, "Restart=no");
    let _ = writeln!(ctrl, "KillSignal=SIGTERM");
    let _ = writeln!(ctrl, "TimeoutStopSec=15");

    // --- planner ---
    let mut plan_u = String::new();
    header(&mut plan_u, plan);
    let _ = writeln!(plan_u, "[Unit]");
    let _ = writeln!(
        plan_u,
        "Description=delta-rt planner of cell {cell} (trajectory {}, not real-time)",
        plan.trajectory
    );
    let _ = writeln!(plan_u, "PartOf={TARGET_UNIT}");
    let _ = writeln!(
        plan_u,
        "# Plans ahead of the controller's cycle: started after it, stopped with it."
    );
    let _ = writeln!(plan_u, "BindsTo={CONTROLLER_UNIT}");
    let _ = writeln!(plan_u, "After={CONTROLLER_UNIT} {io_unit}");
    let _ = writeln!(plan_u, "StartLimitIntervalSec=60");
    let _ = writeln!(plan_u, "StartLimitBurst=5");
    let _ = writeln!(plan_u);
    let _ = writeln!(plan_u, "[Service]");
    let _ = writeln!(plan_u, "Type=exec");
    let args = delta_planner::Args::new(
        common.clone(),
        delta_planner::Motion::Trajectory(plan.trajectory.clone()),
    );
    let _ = writeln!(plan_u, "{}", exec_start(&bin, &args));
    common_lines(&mut plan_u, plan, &root);
    match &plan.housekeeping {
        Some(h) if !h.is_empty() => {
            let _ = writeln!(
                plan_u,
                "# The housekeeping cores at install time: online CPUs but the pinned ones."
            );
            let _ = writeln!(plan_u, "CPUAffinity={}", join(h));
        }
        _ => {
            let _ = writeln!(
                plan_u,
                "# No core was left beside the pinned ones at install time: no CPUAffinity (with"
            );
            let _ = writeln!(
                plan_u,
                "# isolcpus the scheduler keeps the planner off the isolated cores anyway)."
            );
        }
    }
    let _ = writeln!(plan_u, "CPUSchedulingPolicy=other");
    let _ = writeln!(plan_u, "LimitRTPRIO=0");
    let _ = writeln!(plan_u, "LimitMEMLOCK=64M");
    let _ = writeln!(plan_u, "CapabilityBoundingSet=");
    let _ = writeln!(
        plan_u,
        "# May restart itself: the controller holds the reference while no setpoints arrive and"
    );
    let _ = writeln!(
        plan_u,
        "# takes the new planner's stream (docs/DEPLOY.md, \"Swapping the planner\")."
    );
    let _ = writeln!(plan_u, "Restart=on-failure");
    let _ = writeln!(plan_u, "RestartSec=1");
    let _ = writeln!(plan_u, "KillSignal=SIGTERM");
    let _ = writeln!(plan_u, "TimeoutStopSec=10");

    // --- target ---
    let mut target = String::new();
    header(&mut target, plan);
    let _ = writeln!(target, "[Unit]");
    let _ = writeln!(
        target,
        "Description=delta-rt cell {cell}: logger, I/O, controller, planner"
    );
    let _ = writeln!(
        target,
        "Wants={LOGGER_UNIT} {io_unit} {CONTROLLER_UNIT} {PLANNER_UNIT}"
    );
    let _ = writeln!(
        target,
        "After={LOGGER_UNIT} {io_unit} {CONTROLLER_UNIT} {PLANNER_UNIT}"
    );
    let _ = writeln!(target);
    let _ = writeln!(target, "[Install]");
    let _ = writeln!(
        target,
        "# `systemctl enable {TARGET_UNIT}` starts the cell at boot: only where the line's safety"
    );
    let _ = writeln!(
        target,
        "# concept allows a robot to start moving without an operator."
    );
    let _ = writeln!(target, "WantedBy=multi-user.target");

    // --- logger ---
    let mut logger = String::new();
    header(&mut logger, plan);
    let _ = writeln!(logger, "[Unit]");
    let _ = writeln!(
        logger,
        "Description=delta-rt logger of cell {cell}: every service to MCAP in /var/log/delta-rt (not real-time)"
    );
    let _ = writeln!(logger, "PartOf={TARGET_UNIT}");
    let _ = writeln!(
        logger,
        "# Subscribed before the cell starts, so the file holds it from its first cycle."
    );
    let _ = writeln!(logger, "Before={io_unit} {CONTROLLER_UNIT} {PLANNER_UNIT}");
    let _ = writeln!(logger);
    let _ = writeln!(logger, "[Service]");
    let _ = writeln!(logger, "Type=exec");
    let args = delta_logger::args::Args {
        out_dir: Some("/var/log/delta-rt".into()),
        keep_running: true,
        ..delta_logger::args::Args::new(common.clone())
    };
    let _ = writeln!(logger, "{}", exec_start(&bin, &args));
    common_lines(&mut logger, plan, &root);
    let _ = writeln!(logger, "LogsDirectory=delta-rt");
    let _ = writeln!(logger, "LogsDirectoryMode=0750");
    match &plan.housekeeping {
        Some(h) if !h.is_empty() => {
            let _ = writeln!(logger, "CPUAffinity={}", join(h));
        }
        _ => {}
    }
    let _ = writeln!(logger, "CPUSchedulingPolicy=other");
    let _ = writeln!(logger, "LimitRTPRIO=0");
    let _ = writeln!(logger, "CapabilityBoundingSet=");
    let _ = writeln!(
        logger,
        "# May restart itself: an observer, it never disturbs the loop; SIGTERM finalises the file."
    );
    let _ = writeln!(logger, "Restart=on-failure");
    let _ = writeln!(logger, "RestartSec=1");
    let _ = writeln!(logger, "KillSignal=SIGTERM");
    let _ = writeln!(logger, "TimeoutStopSec=30");

    // --- bridge ---
    let mut bridge = String::new();
    header(&mut bridge, plan);
    let _ = writeln!(bridge, "[Unit]");
    let _ = writeln!(
        bridge,
        "Description=delta-rt bridge of cell {cell}: its services, liveliness and jobs over Zenoh ([bridge]; not real-time)"
    );
    let _ = writeln!(bridge, "PartOf={TARGET_UNIT}");
    let _ = writeln!(bridge, "After=network-online.target");
    let _ = writeln!(bridge, "Wants=network-online.target");
    let _ = writeln!(
        bridge,
        "# Subscribed before the cell starts, so remote logs hold it from its first cycle."
    );
    let _ = writeln!(bridge, "Before={io_unit} {CONTROLLER_UNIT} {PLANNER_UNIT}");
    let _ = writeln!(bridge);
    let _ = writeln!(bridge, "[Service]");
    let _ = writeln!(bridge, "Type=exec");
    let args = delta_bridge::Args::new(common.clone(), "/var/lib/delta-rt/jobs".into());
    let _ = writeln!(bridge, "{}", exec_start(&bin, &args));
    common_lines(&mut bridge, plan, &root);
    let _ = writeln!(bridge, "StateDirectory=delta-rt");
    let _ = writeln!(bridge, "StateDirectoryMode=0750");
    match &plan.housekeeping {
        Some(h) if !h.is_empty() => {
            let _ = writeln!(bridge, "CPUAffinity={}", join(h));
        }
        _ => {}
    }
    let _ = writeln!(bridge, "CPUSchedulingPolicy=other");
    let _ = writeln!(bridge, "LimitRTPRIO=0");
    let _ = writeln!(bridge, "CapabilityBoundingSet=");
    let _ = writeln!(
        bridge,
        "# A planner handed a job over the network is the bridge's child: it keeps running when"
    );
    let _ = writeln!(bridge, "# the bridge restarts.");
    let _ = writeln!(bridge, "KillMode=process");
    let _ = writeln!(bridge, "Restart=on-failure");
    let _ = writeln!(bridge, "RestartSec=1");
    let _ = writeln!(bridge, "KillSignal=SIGTERM");
    let _ = writeln!(bridge, "TimeoutStopSec=30");
    let _ = writeln!(bridge);
    let _ = writeln!(bridge, "[Install]");
    let _ = writeln!(
        bridge,
        "# `systemctl enable {BRIDGE_UNIT}` adds it to the cell: it starts with {TARGET_UNIT}."
    );
    let _ = writeln!(bridge, "WantedBy={TARGET_UNIT}");

    // --- doctor ---
    let mut doctor = String::new();
    header(&mut doctor, plan);
    let _ = writeln!(doctor, "[Unit]");
    let _ = writeln!(
        doctor,
        "Description=delta-rt machine check for cell {cell}, as the cell's services run"
    );
    let _ = writeln!(doctor);
    let _ = writeln!(doctor, "[Service]");
    let _ = writeln!(doctor, "Type=oneshot");
    let mut args = format!("--config {cfg} doctor --user {}", plan.user);
    if let Some(nic) = &nic {
        let _ = write!(args, " --interface {nic}");
    }
    let _ = writeln!(doctor, "ExecStart={bin}/deltactl {args}");
    let _ = writeln!(
        doctor,
        "# Exit 1 is \"degraded\": reported, not a failure of the unit."
    );
    let _ = writeln!(doctor, "SuccessExitStatus=1");
    common_lines(&mut doctor, plan, &root);
    let top = plan.controller.fifo_priority.max(plan.io.fifo_priority);
    let _ = writeln!(doctor, "LimitRTPRIO={top}");
    let _ = writeln!(doctor, "LimitMEMLOCK=infinity");
    match &nic {
        Some(_) => {
            let _ = writeln!(doctor, "AmbientCapabilities=CAP_NET_RAW");
            let _ = writeln!(doctor, "CapabilityBoundingSet=CAP_NET_RAW");
        }
        None => {
            let _ = writeln!(doctor, "CapabilityBoundingSet=");
        }
    }

    Ok(vec![
        (io_unit, io),
        (CONTROLLER_UNIT, ctrl),
        (PLANNER_UNIT, plan_u),
        (LOGGER_UNIT, logger),
        (BRIDGE_UNIT, bridge),
        (TARGET_UNIT, target),
        (DOCTOR_UNIT, doctor),
    ])
}

/// The sysusers.d line creating the service user.
pub fn sysusers(user: &str) -> String {
    format!(
        "# Generated by `deltactl install`: the user the delta-rt cell's services run as.\n\
         u {user} - \"delta-rt cell services\" - -\n"
    )
}

/// Where the binaries to install are: `$DELTA_RT_BIN_DIR`, else next to this deltactl.
fn source_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("DELTA_RT_BIN_DIR") {
        return Ok(PathBuf::from(dir));
    }
    let exe = std::env::current_exe().context("locating the running deltactl")?;
    exe.parent()
        .map(Path::to_path_buf)
        .context("the running deltactl has no directory")
}

/// Writes `bytes` to `path` through a temporary file and a rename (a running binary is replaced,
/// not overwritten).
fn write_atomic(path: &Path, bytes: &[u8], mode: u32) -> Result<()> {
    use std::os::unix::fs::PermissionsExt;
    let tmp = path.with_extension("deltactl-tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(mode))
        .with_context(|| format!("chmod {mode:o} {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

pub fn run(config_path: &Path, args: &InstallArgs) -> Result<ExitCode> {
    let config = CellConfig::load(config_path)?;
    config.profile(&args.profile).context("--profile")?;
    config.scenario(&args.scenario).context("--scenario")?;
    config
        .trajectory(&args.trajectory)
        .context("--trajectory")?;
    check_user(&args.user)?;
    if let Some(i) = &args.interface {
        check_interface(i)?;
    }
    let prefix = std::path::absolute(&args.prefix)
        .with_context(|| format!("--prefix {}", args.prefix.display()))?;
    unit_safe_path("--prefix", &prefix)?;
    let bin_dir = prefix.join("bin");
    let conf_dir = config_dir(&prefix);
    let conf_dest = conf_dir.join("delta-rt.toml");
    let unit_dir = prefix.join("lib/systemd/system");
    let sysusers_path = prefix.join("lib/sysusers.d/delta-rt.conf");

    let src = source_dir()?;
    if src.file_name().is_some_and(|n| n == "debug") {
        bail!(
            "the binaries in {} are a debug build: their timing is meaningless. Build with `cargo \
             build --release` and run target/release/deltactl install (or set DELTA_RT_BIN_DIR)",
            src.display()
        );
    }
    let missing: Vec<&str> = BINARIES
        .iter()
        .copied()
        .filter(|b| !src.join(b).is_file())
        .collect();
    if !missing.is_empty() {
        bail!(
            "{} not found in {} (next to this deltactl, or $DELTA_RT_BIN_DIR): build them with \
             `cargo build --release`",
            missing.join(", "),
            src.display()
        );
    }

    let pinned: BTreeSet<usize> = [
        config.runtime.controller.placement.core,
        config.runtime.io.placement.core,
    ]
    .into_iter()
    .collect();
    let housekeeping = delta_doctor::checks::online_cpus(&delta_doctor::SystemView::host())
        .ok()
        .map(|online| online.difference(&pinned).copied().collect::<BTreeSet<_>>());
    let plan = UnitPlan {
        bin_dir: bin_dir.clone(),
        config_path: conf_dest.clone(),
        user: args.user.clone(),
        cell: config.cell.name.clone(),
        controller: config.runtime.controller.placement,
        io: config.runtime.io.placement,
        ipc_root: config.runtime.ipc.root_path.clone(),
        interface: match args.io {
            IoBackend::Ethercat => args
                .interface
                .clone()
                .or_else(|| config.ethercat.as_ref().map(|e| e.interface.clone())),
            IoBackend::Sim => args.interface.clone(),
        },
        io_backend: args.io,
        law: args.controller,
        profile: args.profile.clone(),
        scenario: args.scenario.clone(),
        trajectory: args.trajectory.clone(),
        housekeeping,
    };
    let units = units(&plan)?;
    let config_text =
        std::fs::read(config_path).with_context(|| format!("reading {}", config_path.display()))?;

    if args.dry_run {
        for b in BINARIES {
            println!(
                "# would copy {} to {}",
                src.join(b).display(),
                bin_dir.join(b).display()
            );
        }
        println!(
            "# would copy {} to {}",
            config_path.display(),
            conf_dest.display()
        );
        println!(
            "# --- {}\n{}",
            sysusers_path.display(),
            sysusers(&args.user)
        );
        for (name, text) in &units {
            println!("# --- {}\n{text}", unit_dir.join(name).display());
        }
        return Ok(ExitCode::SUCCESS);
    }

    for d in [&bin_dir, &conf_dir, &unit_dir] {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    if let Some(d) = sysusers_path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    for b in BINARIES {
        let from = src.join(b);
        let to = bin_dir.join(b);
        if from.canonicalize().ok() == to.canonicalize().ok() && to.exists() {
            continue; // installing from the prefix itself
        }
        let bytes = std::fs::read(&from).with_context(|| format!("reading {}", from.display()))?;
        write_atomic(&to, &bytes, 0o755)?;
        println!("installed {}", to.display());
    }
    match std::fs::read(&conf_dest) {
        Ok(old) if old == config_text => println!("unchanged {}", conf_dest.display()),
        Ok(old) => {
            let keep = conf_dest.with_extension("toml.old");
            write_atomic(&keep, &old, 0o644)?;
            write_atomic(&conf_dest, &config_text, 0o644)?;
            println!(
                "installed {} (the previous one is {})",
                conf_dest.display(),
                keep.display()
            );
        }
        Err(_) => {
            write_atomic(&conf_dest, &config_text, 0o644)?;
            println!("installed {}", conf_dest.display());
        }
    }
    write_atomic(&sysusers_path, sysusers(&args.user).as_bytes(), 0o644)?;
    println!("installed {}", sysusers_path.display());
    for (name, text) in &units {
        let path = unit_dir.join(name);
        write_atomic(&path, text.as_bytes(), 0o644)?;
        println!("installed {}", path.display());
    }
    let searched = [
        "/usr/lib/systemd/system",
        "/lib/systemd/system",
        "/usr/local/lib/systemd/system",
    ]
    .iter()
    .any(|d| Path::new(d) == unit_dir);
    println!();
    println!("next (as root):");
    println!("  systemd-sysusers {}", sysusers_path.display());
    if !searched {
        println!(
            "  systemctl link {}",
            units
                .iter()
                .map(|(n, _)| unit_dir.join(n).display().to_string())
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    println!("  systemctl daemon-reload");
    println!("  systemctl start {DOCTOR_UNIT}; journalctl -u {DOCTOR_UNIT}   # check the machine");
    println!("  systemctl start {TARGET_UNIT}                                  # start the cell");
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_config::RealtimeRequirement;

    fn plan() -> UnitPlan {
        UnitPlan {
            bin_dir: "/opt/delta/bin".into(),
            config_path: "/opt/delta/etc/delta-rt/delta-rt.toml".into(),
            user: "delta".into(),
            cell: "cell0".into(),
            controller: RealtimePlacement {
                core: 3,
                fifo_priority: 80,
                realtime: RealtimeRequirement::Required,
            },
            io: RealtimePlacement {
                core: 2,
                fifo_priority: 85,
                realtime: RealtimeRequirement::Required,
            },
            ipc_root: "/run/delta-rt/".into(),
            interface: None,
            io_backend: IoBackend::Sim,
            law: delta_control::ControllerKind::AbfNtsmc,
            profile: "recommended".into(),
            scenario: "paper".into(),
            trajectory: "door".into(),
            housekeeping: Some([0, 1].into_iter().collect()),
        }
    }

    fn unit<'a>(units: &'a [(&str, String)], name: &str) -> &'a str {
        &units.iter().find(|(n, _)| *n == name).unwrap().1
    }

    fn lines(text: &str) -> Vec<&str> {
        text.lines().filter(|l| !l.starts_with('#')).collect()
    }

    #[test]
    fn realtime_units_pin_and_never_restart() {
        let u = units(&plan()).unwrap();
        let ctrl = lines(unit(&u, CONTROLLER_UNIT));
        for want in [
            "CPUAffinity=3",
            "CPUSchedulingPolicy=fifo",
            "CPUSchedulingPriority=80",
            "LimitRTPRIO=80",
            "LimitMEMLOCK=infinity",
            "RemoveIPC=no",
            "User=delta",
            "Restart=no",
            "BindsTo=delta-sim-io.service",
            "After=delta-sim-io.service",
            "PartOf=delta-cell.target",
            "RuntimeDirectory=delta-rt",
            "RuntimeDirectoryMode=0700",
            "RuntimeDirectoryPreserve=yes",
            "CapabilityBoundingSet=",
            "ExecStart=/opt/delta/bin/delta-controller --config /opt/delta/etc/delta-rt/delta-rt.toml --controller abf-ntsmc --profile recommended --clock realtime",
        ] {
            assert!(
                ctrl.contains(&want),
                "controller lacks {want:?}:\n{ctrl:#?}"
            );
        }
        let io = lines(unit(&u, IO_UNIT));
        for want in [
            "CPUAffinity=2",
            "CPUSchedulingPriority=85",
            "LimitRTPRIO=85",
            "Restart=no",
            "Before=delta-controller.service delta-planner.service",
            "CapabilityBoundingSet=",
        ] {
            assert!(io.contains(&want), "I/O lacks {want:?}:\n{io:#?}");
        }
        assert!(
            io.iter()
                .any(|l| l.ends_with("--clock realtime --duration 0"))
        );
        assert!(!io.iter().any(|l| l.starts_with("AmbientCapabilities")));
    }

    #[test]
    fn the_planner_may_restart_and_stays_off_the_pinned_cores() {
        let u = units(&plan()).unwrap();
        let p = lines(unit(&u, PLANNER_UNIT));
        for want in [
            "Restart=on-failure",
            "RestartSec=1",
            "BindsTo=delta-controller.service",
            "After=delta-controller.service delta-sim-io.service",
            "CPUAffinity=0 1",
            "CPUSchedulingPolicy=other",
            "LimitRTPRIO=0",
            "RemoveIPC=no",
        ] {
            assert!(p.contains(&want), "planner lacks {want:?}:\n{p:#?}");
        }
        let none = UnitPlan {
            housekeeping: Some(BTreeSet::new()),
            ..plan()
        };
        let u = units(&none).unwrap();
        assert!(
            !lines(unit(&u, PLANNER_UNIT))
                .iter()
                .any(|l| l.starts_with("CPUAffinity"))
        );
    }

    #[test]
    fn the_target_starts_the_cell() {
        let u = units(&plan()).unwrap();
        let t = lines(unit(&u, TARGET_UNIT));
        assert!(t.contains(
            &"Wants=delta-logger.service delta-sim-io.service delta-controller.service delta-planner.service"
        ));
        assert!(t.contains(&"WantedBy=multi-user.target"));
        let names: Vec<&str> = u.iter().map(|(n, _)| *n).collect();
        assert_eq!(
            names,
            [
                IO_UNIT,
                CONTROLLER_UNIT,
                PLANNER_UNIT,
                LOGGER_UNIT,
                BRIDGE_UNIT,
                TARGET_UNIT,
                DOCTOR_UNIT
            ]
        );
    }

    #[test]
    fn ethercat_io_runs_the_ethercat_process_on_the_nic_and_the_cell_orders_after_it() {
        let p = UnitPlan {
            interface: Some("enp3s0".into()),
            io_backend: IoBackend::Ethercat,
            ..plan()
        };
        let u = units(&p).unwrap();
        assert!(
            !u.iter().any(|(n, _)| *n == IO_UNIT),
            "no simulated I/O unit"
        );
        let io = lines(unit(&u, ETHERCAT_IO_UNIT));
        for want in [
            "ExecStart=/opt/delta/bin/delta-ethercat-io --config /opt/delta/etc/delta-rt/delta-rt.toml --interface enp3s0 --clock realtime --duration 0",
            "AmbientCapabilities=CAP_NET_RAW",
            "Restart=no",
            "CPUSchedulingPriority=85",
        ] {
            assert!(io.contains(&want), "I/O lacks {want:?}:\n{io:#?}");
        }
        let ctrl = lines(unit(&u, CONTROLLER_UNIT));
        assert!(ctrl.contains(&"BindsTo=delta-ethercat-io.service"));
        let t = lines(unit(&u, TARGET_UNIT));
        assert!(t.contains(
            &"Wants=delta-logger.service delta-ethercat-io.service delta-controller.service delta-planner.service"
        ));
        let without_nic = UnitPlan {
            interface: None,
            ..p
        };
        let err = units(&without_nic).unwrap_err().to_string();
        assert!(
            err.contains("--interface") && err.contains("[ethercat].interface"),
            "{err}"
        );
    }

    #[test]
    fn the_logger_starts_before_the_cell_may_restart_and_writes_to_var_log() {
        let u = units(&plan()).unwrap();
        let l = lines(unit(&u, LOGGER_UNIT));
        for want in [
            "Before=delta-sim-io.service delta-controller.service delta-planner.service",
            "PartOf=delta-cell.target",
            "ExecStart=/opt/delta/bin/delta-logger --config /opt/delta/etc/delta-rt/delta-rt.toml --out-dir /var/log/delta-rt --keep-running",
            "LogsDirectory=delta-rt",
            "Restart=on-failure",
            "CPUSchedulingPolicy=other",
            "LimitRTPRIO=0",
            "RemoveIPC=no",
            "CPUAffinity=0 1",
        ] {
            assert!(l.contains(&want), "logger lacks {want:?}:\n{l:#?}");
        }
    }

    #[test]
    fn the_bridge_is_an_observer_of_the_cell_enabled_on_request() {
        let u = units(&plan()).unwrap();
        let l = lines(unit(&u, BRIDGE_UNIT));
        for want in [
            "Before=delta-sim-io.service delta-controller.service delta-planner.service",
            "PartOf=delta-cell.target",
            "ExecStart=/opt/delta/bin/delta-bridge --config /opt/delta/etc/delta-rt/delta-rt.toml --jobs-dir /var/lib/delta-rt/jobs",
            "StateDirectory=delta-rt",
            "KillMode=process",
            "Restart=on-failure",
            "CPUSchedulingPolicy=other",
            "LimitRTPRIO=0",
            "RemoveIPC=no",
            "WantedBy=delta-cell.target",
        ] {
            assert!(l.contains(&want), "bridge lacks {want:?}:\n{l:#?}");
        }
        // Not started by the target unless enabled.
        let t = lines(unit(&u, TARGET_UNIT));
        assert!(t.iter().all(|l| !l.contains(BRIDGE_UNIT)), "{t:#?}");
    }

    #[test]
    fn an_interface_grants_cap_net_raw_to_the_io_and_the_doctor_only() {
        let p = UnitPlan {
            interface: Some("enp3s0".into()),
            ..plan()
        };
        let u = units(&p).unwrap();
        let io = lines(unit(&u, IO_UNIT));
        assert!(io.contains(&"AmbientCapabilities=CAP_NET_RAW"));
        assert!(io.contains(&"CapabilityBoundingSet=CAP_NET_RAW"));
        let d = lines(unit(&u, DOCTOR_UNIT));
        assert!(d.contains(&"ExecStart=/opt/delta/bin/deltactl --config /opt/delta/etc/delta-rt/delta-rt.toml doctor --user delta --interface enp3s0"));
        assert!(d.contains(&"AmbientCapabilities=CAP_NET_RAW"));
        assert!(d.contains(&"LimitRTPRIO=85"));
        assert!(d.contains(&"SuccessExitStatus=1"));
        for n in [CONTROLLER_UNIT, PLANNER_UNIT] {
            assert!(!unit(&u, n).contains("CAP_NET_RAW"), "{n}");
        }
    }

    #[test]
    fn root_paths_outside_run_get_no_runtime_directory() {
        let var = UnitPlan {
            ipc_root: "/var/lib/delta-rt/iox2/".into(),
            ..plan()
        };
        let u = units(&var).unwrap();
        assert!(lines(unit(&u, CONTROLLER_UNIT)).contains(&"StateDirectory=delta-rt/iox2"));
        let tmp = UnitPlan {
            ipc_root: "/tmp/delta-rt/".into(),
            ..plan()
        };
        let u = units(&tmp).unwrap();
        let c = unit(&u, CONTROLLER_UNIT);
        assert!(!c.contains("RuntimeDirectory") && !c.contains("StateDirectory"));
        assert!(c.contains("PrivateTmp=no"));
    }

    #[test]
    fn bad_inputs_name_the_value_and_the_rule() {
        for (p, what) in [
            (
                UnitPlan {
                    bin_dir: "/opt/my delta/bin".into(),
                    ..plan()
                },
                "binary directory \"/opt/my delta/bin\"",
            ),
            (
                UnitPlan {
                    user: "Delta User".into(),
                    ..plan()
                },
                "--user \"Delta User\"",
            ),
            (
                UnitPlan {
                    user: "root".into(),
                    ..plan()
                },
                "--user root",
            ),
            (
                UnitPlan {
                    interface: Some("eth0; rm".into()),
                    ..plan()
                },
                "--interface \"eth0; rm\"",
            ),
            (
                UnitPlan {
                    ipc_root: "/run/delta%i/".into(),
                    ..plan()
                },
                "[ipc].root_path \"/run/delta%i/\"",
            ),
        ] {
            let e = units(&p).unwrap_err().to_string();
            assert!(e.contains(what) && e.contains("allowed"), "{e}");
        }
    }

    #[test]
    fn config_goes_to_etc_for_system_prefixes() {
        assert_eq!(config_dir(Path::new("/usr")), Path::new("/etc/delta-rt"));
        assert_eq!(config_dir(Path::new("/")), Path::new("/etc/delta-rt"));
        assert_eq!(
            config_dir(Path::new("/opt/delta")),
            Path::new("/opt/delta/etc/delta-rt")
        );
        assert!(sysusers("delta").contains("\nu delta - "));
    }
}
