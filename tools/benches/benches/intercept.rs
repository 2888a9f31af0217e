//! Planning one pick from a moving belt (`delta_job::intercept::BeltPick::plan`: the arrival-time
//! iteration, the approach, the ride and the carry), for items at seeded places across the pick
//! zone and belt speeds from 0.3 to 0.7 m/s, from rest above the place station; and the same plan
//! followed by the line's torque and workspace check of the whole cycle (`check_cycle` at the
//! scheduler's step). Each is timed alone with the monotonic clock; the figures are percentiles
//! over all plans, which is what the line needs (an item must be scheduled within a few cycles of
//! being seen), not a mean.
//!
//! `cargo bench -p delta-benches --bench intercept`

use delta_conveyor::{Belt, BeltPoint, EncoderCount, SplitMix64, TrackedItem};
use delta_job::intercept::{BeltEstimate, BeltPick, PickMotion, PickZone, check_cycle};
use delta_job::line::CHECK_STEP_S;
use delta_robot::{DeltaModel, Geometry, MassParams, Vector3, WorkspaceLimits};
use delta_trajectory::{CartesianSample, MotionLimits};
use std::hint::black_box;
use std::time::{Duration, Instant};

const PLANS: usize = 5000;
const WARM_UP: usize = 200;

fn main() {
    let motion = PickMotion {
        lift_m: 0.05,
        grip_dwell_s: 0.05,
        place_dwell_s: 0.05,
        limits: MotionLimits {
            speed_mps: 3.0,
            accel_mps2: 20.0,
            jerk_mps3: 1000.0,
        },
    };
    let zone = PickZone {
        upstream_m: 0.35,
        downstream_m: 0.85,
    };
    let belt = Belt::new([-0.6, 0.0, -1.05], [1.0, 0.0], 100_000.0, 0.4).expect("belt");
    let place = Vector3::new(0.0, 0.3, -1.0);
    let from = CartesianSample {
        p: place + Vector3::z() * motion.lift_m,
        ..Default::default()
    };
    let mut rng = SplitMix64::new(2024);
    let empty = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.0);
    let loaded = DeltaModel::new(Geometry::RL5, &MassParams::RL5, 0.2);
    let mut times = Vec::with_capacity(PLANS);
    let mut checked = Vec::with_capacity(PLANS);
    let mut refused = 0usize;
    for k in 0..WARM_UP + PLANS {
        let estimate = BeltEstimate {
            belt,
            count: EncoderCount(rng.next_u64() as u32),
            time_s: 0.0,
            speed_mps: rng.between(0.3, 0.7),
        };
        let item = TrackedItem {
            id: k as u64,
            conveyor: 0,
            camera: 0,
            at_latch: BeltPoint {
                along_m: rng.between(0.0, 0.6),
                across_m: rng.between(-0.1, 0.1),
                height_m: 0.03,
            },
            yaw_rad: None,
            latched: estimate.count,
            claimed: false,
        };
        let started = Instant::now();
        let plan = BeltPick::plan(&from, 0.0, &item, &estimate, &zone, &motion, place);
        let took = started.elapsed();
        let plan = black_box(plan);
        refused += plan.is_err() as usize;
        if let Ok(pick) = &plan {
            let (g, w) = (Geometry::RL5, WorkspaceLimits::SPEC);
            let check = check_cycle(pick, &empty, &loaded, &g, &w, 80.0, CHECK_STEP_S);
            black_box(check);
            if k >= WARM_UP {
                checked.push(started.elapsed());
            }
        }
        if k >= WARM_UP {
            times.push(took);
        }
    }
    report(
        "intercept plan",
        &mut times,
        &format!("{refused} refused: not in time"),
    );
    report(
        "intercept plan + cycle check",
        &mut checked,
        "the plans that were made",
    );
}

fn report(what: &str, times: &mut [Duration], note: &str) {
    times.sort_unstable();
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    println!(
        "{what}: {} plans ({note}), \
         p50 {:.1} µs, p90 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        times.len(),
        us(at(0.5)),
        us(at(0.9)),
        us(at(0.99)),
        us(*times.last().expect("plans"))
    );
}
