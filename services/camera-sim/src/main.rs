//! `delta-camera-sim`: the simulated cameras of a cell. Products land on each conveyor that has a
//! `[[cameras]]` entry with `[cameras.sim]`, and an encoder-triggered camera over the belt takes
//! an image every `trigger_every_m` of travel, reporting each product it sees with the count
//! latched in that image (delta_conveyor's `CameraSim`).
//!
//! The camera runs on the belt counts of the I/O process's joint states and images at each
//! trigger's own count, so what it sees depends on the counts alone, never on when this process
//! is scheduled or how many states it read: a seed repeats its products. After each image, and at least every `SETPOINT_CHUNK_LEN`
//! states, it says how far it has looked (`vision/status`): a lockstep planner waits for that
//! before it plans with the items seen by then.
//!
//! Parse the arguments → open the ports → follow the states until shutdown or the I/O process is
//! gone → write the summary.

use anyhow::{Context, Result, bail};
use clap::Parser;
use delta_camera_sim::{Args, CameraAccount, Summary};
use delta_conveyor::{CameraSim, Detection, EncoderCount};
use delta_protocol::registry::{IO_STATE, VISION_ITEMS, VISION_STATUS};
use delta_protocol::{CameraStatus, DetectedItem, Epoch, Header, JointState, SETPOINT_CHUNK_LEN};
use delta_rt_support::{monotonic_ns, shutdown};
use delta_service::{AtService, Cell, connect_new_subscribers, publish};
use std::time::{Duration, Instant};

/// How often the states are drained; far below the 256 states a subscriber buffers at 2 kHz.
const POLL: Duration = Duration::from_millis(1);
/// With no new state for this long after the first, the I/O process is gone and the camera ends.
const CELL_GONE: Duration = Duration::from_secs(5);
/// A first count at most this far from 0 [m of travel] is a simulated belt's, started with the
/// cell; products land from count 0.
const FROM_ZERO_MAX_M: f64 = 100.0;
/// How long to wait for the first state.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);

fn main() -> std::process::ExitCode {
    delta_service::init_tracing();
    delta_service::exit_code("delta-camera-sim", run(Args::parse()))
}

/// One simulated camera and what it has done.
struct Camera {
    sim: Option<CameraSim>,
    /// Index into `[[cameras]]` and `[[conveyors]]`.
    index: u16,
    conveyor: usize,
    name: String,
    conveyor_name: String,
    counts_per_m: f64,
    nominal_mps: f64,
    seed: u64,
    model: delta_conveyor::CameraModel,
    images: u64,
    detections: u64,
    states_since_status: usize,
}

fn run(args: Args) -> Result<()> {
    let cell = Cell::open(&args.common)?;
    let cfg = &cell.config;
    let mut cameras = cameras(cfg, args.seed)?;
    if cameras.is_empty() {
        bail!(
            "{}: no [[cameras]] entry has [cameras.sim]: there is nothing to simulate",
            cell.config_path.display()
        );
    }
    let node = cell.node(delta_service::Role::CameraSim)?;
    let items = VISION_ITEMS
        .open(&node, &cell.name)?
        .publisher_builder()
        .create()
        .at(VISION_ITEMS.leaf)?;
    let status = VISION_STATUS
        .open(&node, &cell.name)?
        .publisher_builder()
        .create()
        .at(VISION_STATUS.leaf)?;
    let states = IO_STATE
        .open(&node, &cell.name)?
        .subscriber_builder()
        .buffer_size(delta_protocol::services::MAX_SUBSCRIBER_BUFFER)
        .create()
        .at(IO_STATE.leaf)?;
    let epoch = Epoch::generate();
    tracing::info!(
        cameras = cameras.len(),
        seed = args.seed,
        "camera-sim running"
    );
    let began = Instant::now();
    let mut last_state = None::<Instant>;
    let mut first_cycle = None;
    let mut last_cycle: Option<u64> = None;
    while !shutdown::requested() {
        let mut any = false;
        while let Some(s) = states.receive().at(IO_STATE.leaf)? {
            let state: JointState = *s.payload();
            drop(s);
            state
                .validate()
                .context("a joint state from the I/O process")?;
            let k = state.header.cycle;
            first_cycle.get_or_insert(k);
            last_cycle = Some(k);
            any = true;
            for cam in &mut cameras {
                look(cam, &state, epoch, |d| {
                    Ok(publish(&items, &d).at(VISION_ITEMS.leaf)?)
                })?;
                if cam.states_since_status >= SETPOINT_CHUNK_LEN || cam.states_since_status == 0 {
                    publish(&status, &cam.status(k, epoch)).at(VISION_STATUS.leaf)?;
                    cam.states_since_status = 0;
                }
                cam.states_since_status += 1;
            }
        }
        if any {
            last_state = Some(Instant::now());
        }
        // A subscriber that joined gets the newest status (the history) now, not at the next
        // image: a lockstep planner may be waiting for it while the clock waits for the planner.
        connect_new_subscribers(&status);
        connect_new_subscribers(&items);
        match last_state {
            Some(t) if t.elapsed() > CELL_GONE => {
                tracing::info!("no joint state for {CELL_GONE:?}: the cell stopped");
                break;
            }
            None if began.elapsed() > STARTUP_TIMEOUT => {
                bail!(
                    "no I/O process of cell '{}' published a state within {STARTUP_TIMEOUT:?}",
                    cell.name
                );
            }
            _ => {}
        }
        std::thread::sleep(POLL);
    }
    // The last word on how far the cameras looked.
    if let Some(k) = last_cycle {
        for cam in &cameras {
            publish(&status, &cam.status(k, epoch)).at(VISION_STATUS.leaf)?;
        }
    }
    tracing::info!(last_cycle, "camera-sim stopped");
    if let Some(path) = &args.common.summary {
        delta_service::write_summary(
            path,
            &Summary {
                seed: args.seed,
                first_cycle,
                last_cycle,
                cameras: cameras.iter().map(Camera::account).collect(),
            },
        )?;
    }
    Ok(())
}

/// The simulated cameras of the configuration, in `[[cameras]]` order.
fn cameras(cfg: &delta_config::CellConfig, seed: u64) -> Result<Vec<Camera>> {
    let mut out = Vec::new();
    for (i, c) in cfg.cameras.iter().enumerate() {
        let Some(model) = c.model() else { continue };
        let conveyor = cfg
            .conveyors
            .iter()
            .position(|b| b.name == c.conveyor)
            .with_context(|| format!("[[cameras]] {}: no conveyor {:?}", c.name, c.conveyor))?;
        let belt = &cfg.conveyors[conveyor];
        let nominal_mps = belt.sim.as_ref().map_or(0.0, |s| s.nominal_mps);
        out.push(Camera {
            sim: None,
            // CAMERAS_MAX = 16: the index fits.
            index: i as u16,
            conveyor,
            name: c.name.clone(),
            conveyor_name: belt.name.clone(),
            counts_per_m: belt.counts_per_m,
            nominal_mps,
            seed: seed.wrapping_add(i as u64),
            model,
            images: 0,
            detections: 0,
            states_since_status: 0,
        });
    }
    Ok(out)
}

/// One state's count through camera `cam`: each sighting of an image it takes is published.
fn look(
    cam: &mut Camera,
    state: &JointState,
    epoch: Epoch,
    mut publish: impl FnMut(DetectedItem) -> Result<(), anyhow::Error>,
) -> Result<()> {
    if cam.conveyor as u32 >= state.belts {
        bail!(
            "camera {} sees conveyor {} ({}), but the I/O process's states carry {} belt counts",
            cam.name,
            cam.conveyor,
            cam.conveyor_name,
            state.belts
        );
    }
    let count = EncoderCount(state.belt_counts[cam.conveyor]);
    // Products land from count 0, where a simulated belt starts, so a camera that starts late
    // sees what one started first would (it images every trigger since, each at its own count).
    // A count far from 0 is a belt that was running before (a real one): products land from it.
    let sim = cam.sim.get_or_insert_with(|| {
        let travel_m = count.since(EncoderCount(0)) as f64 / cam.counts_per_m;
        let start = match (0.0..=FROM_ZERO_MAX_M).contains(&travel_m) {
            true => EncoderCount(0),
            false => {
                tracing::warn!(
                    camera = cam.name,
                    count = count.0,
                    "the belt was running: products land from its count now"
                );
                count
            }
        };
        CameraSim::new(
            cam.model,
            cam.conveyor as u16,
            cam.index,
            cam.counts_per_m,
            cam.nominal_mps,
            cam.seed,
            start,
        )
    });
    let mut seen: [Option<Detection>; 64] = [None; 64];
    let mut n = 0;
    let mut imaged = false;
    sim.advance(count, |d| {
        imaged = true;
        if n < seen.len() {
            seen[n] = Some(d);
        }
        n += 1;
    });
    if n > seen.len() {
        bail!(
            "camera {}: one image saw {n} items, more than the {} it reports",
            cam.name,
            seen.len()
        );
    }
    if imaged {
        cam.images += 1;
        // Published at the next status: the camera says it looked when it did.
        cam.states_since_status = SETPOINT_CHUNK_LEN;
    }
    for d in seen.iter().take(n).flatten() {
        publish(item_of(d, state.header.cycle, epoch))?;
        cam.detections += 1;
    }
    Ok(())
}

fn item_of(d: &Detection, cycle: u64, epoch: Epoch) -> DetectedItem {
    DetectedItem {
        header: Header::new(cycle, monotonic_ns(), epoch),
        id: d.id,
        along_m: d.at_latch.along_m,
        across_m: d.at_latch.across_m,
        height_m: d.at_latch.height_m,
        yaw_rad: d.yaw_rad.unwrap_or(0.0),
        latched_count: d.latched.0,
        conveyor: d.conveyor,
        camera: d.camera,
        has_yaw: d.yaw_rad.is_some() as u8,
        reserved: [0; 7],
    }
}

impl Camera {
    fn status(&self, cycle: u64, epoch: Epoch) -> CameraStatus {
        CameraStatus {
            header: Header::new(cycle, monotonic_ns(), epoch),
            images: self.images,
            detections: self.detections,
            missed: self.sim.as_ref().map_or(0, CameraSim::missed),
            camera: self.index,
            // CONVEYORS_MAX = 4: the index fits.
            conveyor: self.conveyor as u16,
            simulated: 1,
            reserved: [0; 3],
        }
    }

    fn account(&self) -> CameraAccount {
        CameraAccount {
            camera: self.name.clone(),
            conveyor: self.conveyor_name.clone(),
            products_landed: self.sim.as_ref().map_or(0, CameraSim::landed),
            images: self.images,
            detections: self.detections,
            missed: self.sim.as_ref().map_or(0, CameraSim::missed),
        }
    }
}
