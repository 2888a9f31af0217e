//! `deltactl plot` on real logged cells: a 2 s lockstep run logged to MCAP, plotted; every PNG
//! exists, decodes, has the figure size and is not blank, and every logged cycle was read; a
//! rotated log is plotted from all its files. Bad inputs are refused with the file's name.

use delta_integration_tests::{Sandbox, bin_dir};
use delta_protocol::registry;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The figures `deltactl plot` writes.
const FIGURES: [&str; 4] = ["joints.png", "torque.png", "sliding.png", "timing.png"];
const SIZE: (u32, u32) = (1600, 1200);

/// The counts of `plotted S controller statuses, J joint states and T torque commands from N
/// file(s)`.
fn plotted(stdout: &str) -> [u64; 4] {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("plotted "))
        .unwrap_or_else(|| panic!("no summary line: {stdout}"));
    let numbers: Vec<u64> = line
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    numbers
        .try_into()
        .unwrap_or_else(|_| panic!("four numbers: {line}"))
}

fn deltactl(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(bin_dir().join("deltactl"))
        .args(args)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .output()
        .expect("deltactl runs")
}

/// Decodes `file`: (width, height, distinct colours among a sample of pixels, share of
/// non-white pixels).
fn decode(file: &Path) -> (u32, u32, usize, f64) {
    let f = std::fs::File::open(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let mut decoder = png::Decoder::new(std::io::BufReader::new(f));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{} is not a PNG: {e}", file.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let channels = info.color_type.samples();
    let pixels = &buf[..info.buffer_size()];
    let mut colours = std::collections::BTreeSet::new();
    let mut ink = 0usize;
    let n = (info.width * info.height) as usize;
    for p in pixels.chunks(channels).take(n) {
        let rgb = [p[0], p[channels.min(2) - 1], p[channels.min(3) - 1]];
        if rgb != [255, 255, 255] {
            ink += 1;
        }
        colours.insert(rgb);
    }
    (
        info.width,
        info.height,
        colours.len(),
        ink as f64 / n as f64,
    )
}

#[test]
fn a_logged_lockstep_run_is_plotted() {
    let sandbox = Sandbox::new("plot");
    let run = sandbox.deltactl_run(&["--clock", "lockstep", "--duration", "2", "--json"]);
    assert!(
        run.status.success(),
        "deltactl run failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).expect("one JSON object");
    let file = PathBuf::from(
        report["log_files"][0]
            .as_str()
            .unwrap_or_else(|| panic!("no log file: {report}")),
    );
    let out = sandbox.out.join("plots");
    let plot = deltactl(&[
        "plot".as_ref(),
        file.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(
        plot.status.success(),
        "deltactl plot failed: {}",
        String::from_utf8_lossy(&plot.stderr)
    );
    let printed = String::from_utf8_lossy(&plot.stdout);
    let cycles = report["cycles"].as_u64().unwrap();
    let [statuses, states, torques, files] = plotted(&printed);
    assert_eq!((states, torques, files), (cycles, cycles, 1), "{printed}");
    // One status per cycle, and the controller's announcements before the first state.
    assert!(statuses >= cycles, "{printed}");
    for name in FIGURES {
        let png = out.join(name);
        assert!(printed.contains(&png.display().to_string()), "{printed}");
        let (w, h, colours, ink) = decode(&png);
        assert_eq!((w, h), SIZE, "{name}");
        // Axes, text and at least one coloured series: many colours (anti-aliased text and
        // lines), and a fair share of ink, but not a filled image.
        assert!(colours > 20, "{name}: {colours} colours: blank?");
        assert!(
            (0.01..0.9).contains(&ink),
            "{name}: {:.1} % ink",
            ink * 100.0
        );
    }
}

#[test]
fn a_rotated_log_is_plotted_from_all_its_files() {
    let sandbox = Sandbox::new("plot-rotated");
    let text = std::fs::read_to_string(sandbox.config()).unwrap();
    let rotating = text.replace("rotate_size_mib = 0 ", "rotate_size_mib = 1 ");
    assert_ne!(rotating, text, "the shipped file has rotate_size_mib = 0");
    let config = sandbox.out.join("rotating.toml");
    std::fs::write(&config, rotating).unwrap();
    let run = Command::new(bin_dir().join("deltactl"))
        .arg("--config")
        .arg(&config)
        .args(["run", "--clock", "lockstep", "--duration", "5", "--json"])
        .args(sandbox.ipc_args())
        .arg("--out")
        .arg(&sandbox.out)
        .env("DELTA_RT_BIN_DIR", bin_dir())
        .output()
        .expect("deltactl runs");
    assert!(
        run.status.success(),
        "deltactl run failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).expect("one JSON object");
    let files: Vec<PathBuf> = report["log_files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| PathBuf::from(f.as_str().unwrap()))
        .collect();
    assert!(files.len() >= 3, "1 MiB files: {files:?}");
    let out = sandbox.out.join("plots");
    let mut args: Vec<&std::ffi::OsStr> = vec!["plot".as_ref(), "--out".as_ref(), out.as_os_str()];
    args.extend(files.iter().map(|f| f.as_os_str()));
    let plot = deltactl(&args);
    assert!(
        plot.status.success(),
        "deltactl plot failed: {}",
        String::from_utf8_lossy(&plot.stderr)
    );
    let cycles = report["cycles"].as_u64().unwrap();
    let [_, states, torques, n] = plotted(&String::from_utf8_lossy(&plot.stdout));
    assert_eq!((states, torques, n), (cycles, cycles, files.len() as u64));
    for name in FIGURES {
        let (w, h, colours, _) = decode(&out.join(name));
        assert_eq!((w, h), SIZE, "{name}");
        assert!(colours > 20, "{name}: blank?");
    }
    // The first file alone holds only the start of the run.
    let first = deltactl(&[
        "plot".as_ref(),
        files[0].as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(first.status.success());
    let [_, states, _, _] = plotted(&String::from_utf8_lossy(&first.stdout));
    assert!(states < cycles, "{states} of {cycles}");
}

#[test]
fn bad_files_are_refused_by_name() {
    let sandbox = Sandbox::new("plot-bad");
    let missing = sandbox.out.join("missing.mcap");
    let out = deltactl(&["plot".as_ref(), missing.as_os_str()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("missing.mcap"), "{err}");

    let corrupt = sandbox.out.join("corrupt.mcap");
    std::fs::write(&corrupt, b"not an mcap file at all").unwrap();
    let out = deltactl(&["plot".as_ref(), corrupt.as_os_str()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("corrupt.mcap") && err.contains("not an MCAP file"),
        "{err}"
    );

    // A valid MCAP file without the cell's channels.
    let foreign = sandbox.out.join("foreign.mcap");
    {
        let f = std::fs::File::create(&foreign).unwrap();
        let mut w = mcap::WriteOptions::new()
            .create(std::io::BufWriter::new(f))
            .unwrap();
        let ch = w
            .add_channel(0, "/camera", "json", &Default::default())
            .unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&header, b"{}").unwrap();
        w.finish().unwrap();
    }
    let out = deltactl(&["plot".as_ref(), foreign.as_os_str()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("foreign.mcap") && err.contains(registry::CTRL_STATUS.leaf),
        "{err}"
    );
}
