//! `delta-ecat-sim`: N emulated CiA 402 drives on a raw socket, their shafts the Delta plant.
//!
//! ```text
//! delta-ecat-sim --interface veth-sim [--drives 3] [--scenario paper] [--trajectory door]
//!                [--no-dc] [--sync-error-limit N] [--profile POSITION=NAME]...
//!                [--belt-seed N]
//! ```
//!
//! The drives are those of `[ethercat].drives` (identity, units, bus position, PDO profile;
//! `--profile` makes the drive at a bus position one of another profile); the plant is
//! placed at the trajectory's start, as `delta-sim-io` does. A drive with a `belt_encoder`
//! reads that conveyor's simulated belt (`[conveyors.sim]`, drawn from `--belt-seed` as
//! `delta-sim-io` draws it) at its auxiliary encoder input, 0x60E4:01. Fault knobs are read as lines from
//! standard input (`drop N`, `delay MS`, `fault I CODE`, `emergency I CODE`, `sync0 I NS`,
//! `refuse I STATE CODE`, `remove I INDEX`, `unplug`, `plug`, `status`).

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_config::{CellConfig, DriveEntry};
use delta_ecat_sim::raw::{RawSocket, serve};
use delta_ecat_sim::{Segment, knobs};
use delta_robot::plant::Plant;
use delta_robot::{PlantState, Vector3};
use std::io::BufRead;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

#[derive(Parser, Debug)]
#[command(
    name = "delta-ecat-sim",
    version,
    about = "Emulated CiA 402 EtherCAT drives moving the Delta plant"
)]
struct Args {
    /// Network interface to serve the segment on (raw socket: root or CAP_NET_RAW).
    #[arg(long, value_name = "IF")]
    interface: String,
    /// Drives on the segment: the first three are the joints of [ethercat].drives, more are
    /// free rotors.
    #[arg(long, default_value_t = 3)]
    drives: usize,
    /// Cell configuration file (default: config/delta-rt.toml of the checkout, or $DELTA_RT_CONFIG).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Plant scenario from the configuration.
    #[arg(long, default_value = "paper")]
    scenario: String,
    /// Trajectory whose start pose the robot is placed at.
    #[arg(long, default_value = "door")]
    trajectory: String,
    /// Bus cycle rate the MainDevice runs at [Hz] (one plant step per cycle); default from
    /// [cell].control_period_s.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Do not read fault knobs from standard input.
    #[arg(long)]
    no_knobs: bool,
    /// Drives without distributed clocks (the feature register says so; 0x09xx unanswered).
    #[arg(long)]
    no_dc: bool,
    /// The drives' sync error counter limit (0x10F1:02) as they power on: each frame outside
    /// the SYNC0 window and each SYNC0 without outputs while enabled adds 3, each good frame
    /// takes 1 off. delta-ethercat-io writes its own ([ethercat].sync_error_limit) at bring-up.
    #[arg(long, value_name = "N", default_value_t = delta_ecat_sim::dc::SYNC_ERROR_LIMIT,
          value_parser = clap::value_parser!(u16).range(1..))]
    sync_error_limit: u16,
    /// The drive at bus position POSITION is of PDO profile NAME (built in: delta-flexible,
    /// delta-fixed; or one of [[ethercat.profiles]]) instead of the one its
    /// [[ethercat.drives]] entry names; repeatable.
    #[arg(long = "profile", value_name = "POSITION=NAME", value_parser = parse_profile_arg)]
    profiles: Vec<(usize, String)>,
    /// Draws the simulated belts' speed variation (`[conveyors.sim]`) of the drives that read a
    /// belt encoder: the same seed, the same belts as `delta-sim-io --belt-seed`.
    #[arg(long, default_value_t = delta_config::DEFAULT_BELT_SEED)]
    belt_seed: u64,
}

/// `POSITION=NAME` of `--profile`.
fn parse_profile_arg(s: &str) -> Result<(usize, String), String> {
    let (pos, name) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: allowed POSITION=NAME, e.g. 1=delta-fixed"))?;
    let pos = pos
        .parse::<usize>()
        .map_err(|_| format!("{pos:?}: POSITION is a bus position 0..15"))?;
    if name.is_empty() {
        return Err(format!("{s:?}: NAME is a PDO profile name"));
    }
    Ok((pos, name.to_owned()))
}

fn main() -> std::process::ExitCode {
    delta_rt_support::log::init_stderr("info");
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "delta-ecat-sim: {}",
                delta_rt_support::log::error_line(e.as_ref())
            );
            std::process::ExitCode::FAILURE
        }
    }
}

/// Standard input has data to read now (poll without waiting).
fn stdin_readable() -> bool {
    let mut pfd = libc::pollfd {
        fd: libc::STDIN_FILENO,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd is passed; a timeout of 0 does not block.
    let rc = unsafe { libc::poll(&mut pfd, 1, 0) };
    rc > 0 && pfd.revents & libc::POLLIN != 0
}

fn run(args: Args) -> Result<()> {
    let path = args.config.clone().unwrap_or_else(CellConfig::default_path);
    let cfg = CellConfig::load(&path)?;
    let ecat = cfg
        .ethercat
        .as_ref()
        .with_context(|| format!("{}: no [ethercat] section", path.display()))?;
    if !(1..=16).contains(&args.drives) {
        bail!("--drives {}: allowed 1..=16", args.drives);
    }
    let period_s = match args.rate {
        None => cfg.cell.control_period_s,
        Some(hz) if hz.is_finite() && (100.0..=100_000.0).contains(&hz) => 1.0 / hz,
        Some(hz) => bail!("--rate {hz}: allowed 100 <= rate <= 100000 Hz"),
    };
    // Bus order: the configured drives sorted by position, then free rotors.
    let mut drives: Vec<DriveEntry> = ecat.drives.clone();
    drives.sort_by_key(|d| d.position);
    drives.truncate(args.drives);
    while drives.len() < args.drives {
        let mut extra = drives[0].clone();
        extra.joint = drives.len() as u8;
        extra.position = drives.len() as u16;
        // A free rotor reads no belt.
        extra.belt_encoder = None;
        drives.push(extra);
    }
    let knobs_cfg = *cfg.scenario(&args.scenario).context("--scenario")?;
    let trajectory = cfg.trajectory(&args.trajectory).context("--trajectory")?;
    let kin = delta_robot::DeltaKinematics::new(cfg.robot.geometry);
    let start = trajectory
        .joint_reference(&kin, 0.0)
        .context("start pose of the trajectory")?;
    let plant = Plant::new(
        cfg.robot.geometry,
        &cfg.robot.mass,
        knobs_cfg,
        cfg.cell.torque_limit_nm,
        period_s,
        PlantState {
            q: start.q + Vector3::from(knobs_cfg.initial_offset_rad),
            qdot: Vector3::zeros(),
        },
    )?;
    let mut segment = Segment::new(&drives, &ecat.profiles, plant, period_s)?;
    for (position, name) in &args.profiles {
        let profile = ecat.profile(name).with_context(|| {
            format!(
                "--profile {position}={name}: no such PDO profile (defined: {:?})",
                ecat.profile_names()
            )
        })?;
        segment
            .serve_profile(*position, profile)
            .with_context(|| format!("--profile {position}={name}"))?;
    }
    for (position, d) in drives.iter().enumerate() {
        let Some(name) = &d.belt_encoder else {
            continue;
        };
        let (index, conveyor) = cfg
            .conveyor(name)
            .with_context(|| format!("ethercat.drives (bus position {position}).belt_encoder"))?;
        if conveyor.sim.is_none() {
            tracing::warn!(
                conveyor = conveyor.name,
                "no [conveyors.sim]: the simulated belt stands still"
            );
        }
        let belt = conveyor
            .simulated_belt(index, period_s, args.belt_seed)
            .with_context(|| format!("[[conveyors]] {} ([conveyors.sim])", conveyor.name))?;
        segment.set_belt(position, belt)?;
        tracing::info!(
            conveyor = conveyor.name,
            position,
            belt_seed = args.belt_seed,
            "belt encoder at the drive's auxiliary input (0x60E4:01)"
        );
    }
    if args.no_dc {
        segment.set_distributed_clocks(false);
    }
    segment.set_sync_error_limit(args.sync_error_limit);
    let segment = Arc::new(Mutex::new(segment));
    if let Err(rule) = delta_config::InterfaceName::new(&args.interface) {
        anyhow::bail!("--interface {:?}: allowed {rule}", args.interface);
    }
    let socket = RawSocket::open(&args.interface)?;
    delta_rt_support::shutdown::install().context("signal handler")?;
    let stop = Arc::new(AtomicBool::new(false));
    if !args.no_knobs {
        let seg = Arc::clone(&segment);
        let (early_done, early) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name("knobs".into())
            .spawn(move || {
                let apply = |line: &str| {
                    let mut s = seg.lock().unwrap_or_else(PoisonError::into_inner);
                    match knobs::apply(&mut s, line) {
                        Ok(msg) if !msg.is_empty() => println!("{msg}"),
                        Ok(_) => {}
                        Err(e) => println!("error: {e}"),
                    }
                };
                // Read through our own buffer (not std's), so that what it holds is known.
                let Ok(fd) = std::os::fd::AsFd::as_fd(&std::io::stdin()).try_clone_to_owned()
                else {
                    let _ = early_done.send(());
                    return;
                };
                let mut stdin = std::io::BufReader::new(std::fs::File::from(fd));
                // Lines already written before the segment serves apply from the bring-up on.
                let mut line = String::new();
                while stdin.buffer().contains(&b'\n') || stdin_readable() {
                    line.clear();
                    match stdin.read_line(&mut line) {
                        Ok(0) | Err(_) => break,
                        Ok(_) => apply(&line),
                    }
                }
                let _ = early_done.send(());
                for line in stdin.lines() {
                    let Ok(line) = line else { break };
                    apply(&line);
                }
            })
            .context("knob thread")?;
        // The thread answers once the early lines are applied (or stdin is closed).
        let _ = early.recv();
    }
    {
        let stop = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("shutdown".into())
            .spawn(move || {
                while !delta_rt_support::shutdown::requested() {
                    std::thread::sleep(std::time::Duration::from_millis(50));
                }
                stop.store(true, Ordering::Release);
            })
            .context("shutdown thread")?;
    }
    tracing::info!(
        interface = %args.interface,
        drives = args.drives,
        period_s,
        "serving the emulated segment"
    );
    serve(&socket, &segment, &stop)?;
    let s = segment.lock().unwrap_or_else(PoisonError::into_inner);
    tracing::info!(stats = ?s.stats(), "stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_belt_seed_defaults_to_delta_sim_ios() {
        // The same seed, the same belts in both processes.
        assert_eq!(
            delta_config::DEFAULT_BELT_SEED,
            delta_sim_io::DEFAULT_BELT_SEED
        );
        let args = Args::try_parse_from(["delta-ecat-sim", "--interface", "veth0"]).unwrap();
        assert_eq!(args.belt_seed, delta_sim_io::DEFAULT_BELT_SEED);
        let args =
            Args::try_parse_from(["delta-ecat-sim", "--interface", "veth0", "--belt-seed", "9"])
                .unwrap();
        assert_eq!(args.belt_seed, 9);
    }

    #[test]
    fn profile_args_are_position_equals_name() {
        assert_eq!(
            parse_profile_arg("2=delta-fixed"),
            Ok((2, "delta-fixed".to_string()))
        );
        assert_eq!(
            parse_profile_arg("delta-fixed").unwrap_err(),
            "\"delta-fixed\": allowed POSITION=NAME, e.g. 1=delta-fixed"
        );
        assert_eq!(
            parse_profile_arg("x=delta-fixed").unwrap_err(),
            "\"x\": POSITION is a bus position 0..15"
        );
        assert_eq!(
            parse_profile_arg("1=").unwrap_err(),
            "\"1=\": NAME is a PDO profile name"
        );
        let args = Args::try_parse_from([
            "delta-ecat-sim",
            "--interface",
            "veth0",
            "--profile",
            "0=delta-fixed",
            "--profile",
            "2=my-drive",
        ])
        .unwrap();
        assert_eq!(
            args.profiles,
            [(0, "delta-fixed".into()), (2, "my-drive".into())]
        );
    }
}
