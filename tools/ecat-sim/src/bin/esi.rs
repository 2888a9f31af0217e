//! `delta-ecat-esi`: writes the ESI file (ETG.2000) of the emulated drive for the drives of
//! `[ethercat]`, from the object dictionary the emulator serves.
//!
//! ```text
//! delta-ecat-esi [--config FILE] [--out FILE]      (default: standard output)
//! ```
//!
//! `config/delta-ecat-drive.xml` is its output for the shipped configuration.

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_config::CellConfig;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "delta-ecat-esi",
    version,
    about = "Writes the ESI file (ETG.2000) of the emulated CiA 402 drive"
)]
struct Args {
    /// Cell configuration file (default: config/delta-rt.toml of the checkout, or $DELTA_RT_CONFIG).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where to write the file (default: standard output).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    delta_rt_support::log::init_stderr("info");
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "delta-ecat-esi: {}",
                delta_rt_support::log::error_line(e.as_ref())
            );
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let path = args.config.unwrap_or_else(CellConfig::default_path);
    let cfg = CellConfig::load(&path)?;
    let ecat = cfg
        .ethercat
        .as_ref()
        .with_context(|| format!("{}: no [ethercat] section", path.display()))?;
    let first = ecat
        .drives
        .first()
        .with_context(|| format!("{}: [ethercat] has no drives", path.display()))?;
    // One ESI device: every drive must have its identity.
    for (i, d) in ecat.drives.iter().enumerate() {
        if (d.vendor_id, d.product_id) != (first.vendor_id, first.product_id) {
            bail!(
                "{}: ethercat.drives[{i}] is vendor {:#010x} product {:#010x}, drives[0] vendor \
                 {:#010x} product {:#010x}: the emulated drives are one device type (allowed: the \
                 same identity for all)",
                path.display(),
                d.vendor_id,
                d.product_id,
                first.vendor_id,
                first.product_id
            );
        }
    }
    // One ESI device: every drive must be of one profile too.
    for (i, d) in ecat.drives.iter().enumerate() {
        if d.profile != first.profile {
            bail!(
                "{}: ethercat.drives[{i}].profile = {:?}, drives[0] is {:?}: the emulated drives \
                 are one device type (allowed: the same profile for all)",
                path.display(),
                d.profile,
                first.profile
            );
        }
    }
    let profile = ecat.profile(&first.profile).with_context(|| {
        format!(
            "{}: ethercat.drives[0].profile = {:?} is not defined",
            path.display(),
            first.profile
        )
    })?;
    delta_ecat_sim::segment::check_profile(&profile)
        .with_context(|| format!("{}: ethercat.drives[0].profile", path.display()))?;
    let xml = delta_ecat_sim::esi::esi_xml(first, &profile);
    match args.out {
        Some(out) => {
            std::fs::write(&out, xml).with_context(|| format!("writing {}", out.display()))?
        }
        None => print!("{xml}"),
    }
    Ok(())
}
