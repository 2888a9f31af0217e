//! The per-cycle paths of the conveyor (the simulated belt's step, and the tracking buffer's offer,
//! take and expiry) do not allocate once the buffer is built.

use delta_alloc_counter::{CountingAllocator, count_allocations};
use delta_conveyor::{
    Belt, BeltMotion, BeltPoint, BeltStop, Detection, DuplicateRule, EncoderCount, LatchWindow,
    SpeedProfile, TrackingBuffer, Variation,
};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn a_belt_step_and_the_buffer_do_not_allocate() {
    let profile = SpeedProfile {
        nominal_mps: 0.5,
        variation: Variation::RandomWalk {
            fraction: 0.05,
            time_constant_s: 0.5,
        },
        accel_mps2: 2.0,
        stops: vec![BeltStop {
            at_s: 0.2,
            for_s: 0.1,
        }],
    };
    let mut motion = BeltMotion::new(profile, 10_000.0, 0.0005, 5, EncoderCount(0));
    let belt = Belt::new([-0.8, 0.0, -1.05], [1.0, 0.0], 10_000.0, 0.4).unwrap();
    let mut buffer = TrackingBuffer::new(
        vec![belt],
        64,
        DuplicateRule { tolerance_m: 0.01 },
        LatchWindow {
            ahead_m: 0.01,
            behind_m: 2.0,
        },
        0.2,
    );
    let (passed, allocations) = count_allocations(|| {
        let mut passed = 0u64;
        for k in 0..2000u64 {
            let now = motion.step();
            if k % 20 == 0 {
                let d = Detection {
                    id: k,
                    conveyor: 0,
                    camera: 0,
                    at_latch: BeltPoint {
                        along_m: 0.0,
                        across_m: 0.1 * ((k / 20) % 3) as f64 - 0.1,
                        height_m: 0.02,
                    },
                    yaw_rad: Some(0.3),
                    latched: now,
                };
                let _ = buffer.offer(&d, &[now]);
                let _ = buffer.offer(&Detection { id: k + 1, ..d }, &[now]);
            }
            if k % 200 == 0 {
                let oldest = buffer.items().first().map(|i| i.id);
                if let Some(id) = oldest {
                    buffer.take(id);
                }
            }
            buffer.expire_past(0, 0.3, now, |_| passed += 1);
        }
        passed
    });
    assert_eq!(allocations, 0);
    assert!(
        passed > 0 && buffer.duplicated() > 0,
        "the paths were exercised: {passed} passed, {} duplicates",
        buffer.duplicated()
    );
}
