//! The line as one cell sees it: which queued item the robot takes next, and the account of every
//! item seen.
//!
//! [`PickScheduler`] holds the tracking buffer of the job's belt and the pick in progress. Each
//! cycle it is given the belt's count and measured speed; when the robot is free (at rest above
//! the place station) it plans a pick of the next item by the job's order, checking the planned
//! cycle against the torque limit. Every item it queues is in exactly one of: queued (being picked
//! included: claimed, until its grip ends), picked, or passed (past the zone's downstream limit, or no longer
//! pickable in time), so `seen = picked + passed + pending` at every instant.
//!
//! [`simulate`] runs the scheduler against a simulated belt and camera, with an ideal robot, to
//! give the line's capacity (picks per minute, items passed) before any process runs.

use crate::JobError;
use crate::conveyor::{ConveyorJob, PickOrder};
use crate::intercept::{BeltEstimate, BeltPick, PickError, check_cycle};
use delta_config::CellConfig;
use delta_conveyor::{
    Belt, BeltMotion, CameraSim, Detection, EncoderCount, Offer, Refusal, SpeedEstimator,
    TrackedItem, TrackingBuffer,
};
use delta_robot::{DeltaModel, Vector3};
use delta_trajectory::{CartesianSample, MotionLimits};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Items the tracking buffer holds at most.
pub const QUEUE_CAPACITY: usize = 256;
/// Step of the torque check of a planned cycle [s].
pub const CHECK_STEP_S: f64 = 0.004;
/// How many times a pick whose cycle breaks a limit is planned again at slower limits, and the
/// factor applied to the acceleration and jerk limits each time (the speed limit is kept: the
/// torque a move needs is mostly its acceleration's).
const SLOWER_ATTEMPTS: usize = 6;
const SLOWER_FACTOR: f64 = 0.8;
/// Candidates the `soonest` order plans before choosing.
const SOONEST_CANDIDATES: usize = 8;

/// What happened to an item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LineEvent {
    /// A pick was planned: the approach arrives above the item at `arrive_s`.
    Planned { item: u64, arrive_s: f64 },
    /// The grip ended: the item is in the gripper.
    Picked { item: u64, at_s: f64 },
    /// The item is past this cell: beyond the zone, or not pickable in time.
    Passed { item: u64, at_s: f64 },
}

/// The account of the items of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ItemAccount {
    pub items_seen: u64,
    pub items_refused: u64,
    pub items_picked: u64,
    pub items_passed: u64,
    pub items_pending: u64,
}

/// The pick in progress.
#[derive(Debug)]
struct InFlight {
    pick: BeltPick,
    gripped: bool,
}

/// Which item next, and the account.
#[derive(Debug)]
pub struct PickScheduler {
    job: ConveyorJob,
    belt: Belt,
    buffer: TrackingBuffer,
    current: Option<InFlight>,
    rest: Vector3<f64>,
    place: Vector3<f64>,
    empty: DeltaModel,
    loaded: DeltaModel,
    geometry: delta_robot::Geometry,
    workspace: delta_robot::WorkspaceLimits,
    torque_limit_nm: f64,
    picked: u64,
    passed: u64,
    slowed: u64,
}

impl PickScheduler {
    /// The scheduler of `job` on `cell` (both validated); the robot starts at rest above the
    /// place station.
    pub fn new(job: &ConveyorJob, cell: &CellConfig) -> Result<PickScheduler, JobError> {
        let section = &cell.conveyors[job.conveyor];
        let belt = section.belt().map_err(|e| {
            JobError::Config(delta_config::ConfigError::Invalid {
                file: job.origin().to_path_buf(),
                key: format!("conveyors[{}].{}", job.conveyor, e.field),
                value: e.value,
                allowed: e.allowed.into(),
            })
        })?;
        // The buffer indexes belts by a detection's conveyor: every belt of the cell is known,
        // and only this job's is picked from.
        let belts: Vec<Belt> = cell
            .conveyors
            .iter()
            .map(|c| c.belt().unwrap_or(belt))
            .collect();
        let place = Vector3::from(job.place_xyz_m);
        Ok(PickScheduler {
            job: job.clone(),
            belt,
            buffer: TrackingBuffer::new(
                belts,
                QUEUE_CAPACITY,
                section.duplicate_rule(),
                section.latch_window(),
                section.item_height_max_m,
            ),
            current: None,
            rest: place + Vector3::z() * job.lift_m,
            place,
            empty: cell.model(0.0),
            loaded: cell.model(job.payload_kg),
            geometry: cell.robot.geometry,
            workspace: cell.robot.limits,
            torque_limit_nm: job.limits.torque_fraction * cell.cell.torque_limit_nm,
            picked: 0,
            passed: 0,
            slowed: 0,
        })
    }

    /// Offers a detection; `counts` are the newest count of every belt of the cell.
    pub fn offer(&mut self, d: &Detection, counts: &[EncoderCount]) -> Result<Offer, Refusal> {
        self.buffer.offer(d, counts)
    }

    /// The account now.
    pub fn account(&self) -> ItemAccount {
        ItemAccount {
            items_seen: self.buffer.queued(),
            items_refused: self.buffer.refused_total(),
            items_picked: self.picked,
            items_passed: self.passed,
            // The item being picked stays queued, claimed, until its grip ends.
            items_pending: self.buffer.items().len() as u64,
        }
    }

    /// Detections that were an item already queued.
    pub fn duplicates(&self) -> u64 {
        self.buffer.duplicated()
    }

    /// Picks planned again at slower limits because the first plan broke the torque limit.
    pub fn slowed(&self) -> u64 {
        self.slowed
    }

    /// The tracking buffer (what the monitor shows as the queue).
    pub fn queue(&self) -> &TrackingBuffer {
        &self.buffer
    }

    /// The pick in progress.
    pub fn current(&self) -> Option<&BeltPick> {
        self.current.as_ref().map(|c| &c.pick)
    }

    /// The reference at plan time `t`: the pick in progress, or at rest above the place station.
    pub fn sample(&self, t: f64) -> crate::intercept::BeltSample {
        match &self.current {
            Some(c) => c.pick.sample(t),
            None => crate::intercept::BeltSample {
                tcp: CartesianSample {
                    p: self.rest,
                    ..Default::default()
                },
                phase: crate::intercept::Phase::Raise,
                belt_weight: 0.0,
                belt_weight_rate: 0.0,
                forecast_travel_m: 0.0,
                forecast_count: EncoderCount(0),
                forecast_speed_mps: 0.0,
            },
        }
    }

    /// One cycle at plan time `t`: the job's belt reads `count` and runs at `speed_mps`.
    pub fn step(
        &mut self,
        t: f64,
        count: EncoderCount,
        speed_mps: f64,
        mut event: impl FnMut(LineEvent),
    ) {
        if let Some(c) = &mut self.current {
            if !c.gripped && t >= c.pick.grip_s().1 {
                c.gripped = true;
                self.buffer.take(c.pick.item().id);
                self.picked += 1;
                event(LineEvent::Picked {
                    item: c.pick.item().id,
                    at_s: t,
                });
            }
            if t >= c.pick.end_s() {
                self.current = None;
            }
        }
        let conveyor = self.job.conveyor as u16;
        let mut passed = 0;
        self.buffer
            .expire_past(conveyor, self.job.zone.downstream_m, count, |i| {
                passed += 1;
                event(LineEvent::Passed {
                    item: i.id,
                    at_s: t,
                });
            });
        self.passed += passed;
        if self.current.is_some() || self.job.items != 0 && self.picked >= u64::from(self.job.items)
        {
            return;
        }
        let estimate = BeltEstimate {
            belt: self.belt,
            count,
            time_s: t,
            speed_mps,
        };
        if let Some(pick) = self.choose(t, &estimate, &mut event) {
            event(LineEvent::Planned {
                item: pick.item().id,
                arrive_s: pick.arrive_s(),
            });
            self.buffer.claim(pick.item().id);
            self.current = Some(InFlight {
                pick,
                gripped: false,
            });
        }
    }

    /// Plans `item` from rest above the place station, slower when the cycle breaks the torque
    /// limit.
    fn plan(
        &mut self,
        t: f64,
        item: &TrackedItem,
        estimate: &BeltEstimate,
    ) -> Result<BeltPick, PickError> {
        let from = CartesianSample {
            p: self.rest,
            ..Default::default()
        };
        let mut motion = self.job.motion();
        let mut attempt = 0;
        loop {
            let pick = BeltPick::plan(
                &from,
                t,
                item,
                estimate,
                &self.job.zone,
                &motion,
                self.place,
            )?;
            let check = check_cycle(
                &pick,
                &self.empty,
                &self.loaded,
                &self.geometry,
                &self.workspace,
                self.torque_limit_nm,
                CHECK_STEP_S,
            );
            match check.breach {
                None => {
                    self.slowed += (attempt > 0) as u64;
                    return Ok(pick);
                }
                Some(breach) if attempt == SLOWER_ATTEMPTS => {
                    return Err(PickError::Limits {
                        item: item.id,
                        breach: breach.to_string(),
                    });
                }
                Some(_) => {}
            }
            attempt += 1;
            motion.limits = MotionLimits {
                accel_mps2: motion.limits.accel_mps2 * SLOWER_FACTOR,
                jerk_mps3: motion.limits.jerk_mps3 * SLOWER_FACTOR,
                ..motion.limits
            };
        }
    }

    /// The next pick by the job's order; items that can no longer be picked in time are passed.
    fn choose(
        &mut self,
        t: f64,
        estimate: &BeltEstimate,
        event: &mut impl FnMut(LineEvent),
    ) -> Option<BeltPick> {
        let conveyor = self.job.conveyor as u16;
        // Furthest downstream first: the order items came in.
        let mut candidates: Vec<TrackedItem> = self
            .buffer
            .items()
            .iter()
            .filter(|i| i.conveyor == conveyor && !i.claimed)
            .copied()
            .collect();
        candidates.sort_by(|a, b| {
            let along = |i: &TrackedItem| i.on_belt(&self.belt, estimate.count).along_m;
            along(b).total_cmp(&along(a))
        });
        let mut best: Option<BeltPick> = None;
        let mut planned = 0;
        for item in candidates {
            match self.plan(t, &item, estimate) {
                Ok(pick) => {
                    planned += 1;
                    let better = best.as_ref().is_none_or(|b| pick.arrive_s() < b.arrive_s());
                    if better {
                        best = Some(pick);
                    }
                    if self.job.order == PickOrder::FirstIn || planned == SOONEST_CANDIDATES {
                        break;
                    }
                }
                Err(PickError::NotInTime { .. } | PickError::Limits { .. }) => {
                    self.buffer.take(item.id);
                    self.passed += 1;
                    event(LineEvent::Passed {
                        item: item.id,
                        at_s: t,
                    });
                }
                // Not yet reachable (a stopped belt upstream of the zone): it waits.
                Err(_) => {}
            }
        }
        best
    }
}

/// The capacity of a line cell, from [`simulate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LineReport {
    pub job: String,
    pub file: PathBuf,
    pub seed: u64,
    pub duration_s: f64,
    pub items_landed: u64,
    #[serde(flatten)]
    pub account: ItemAccount,
    pub duplicates: u64,
    pub picks_per_min: f64,
    /// Share of the items seen that were picked, of those that left the zone or were picked.
    pub picked_share: f64,
    pub slowed_picks: u64,
}

/// Runs `job` on `cell` for `duration_s` at `period_s` against the simulated belt and camera of
/// the job's conveyor (`[conveyors.sim]`, the first `[[cameras]]` with `[cameras.sim]` over it),
/// seeded by `seed`, with a robot that follows its reference exactly.
pub fn simulate(
    job: &ConveyorJob,
    cell: &CellConfig,
    seed: u64,
    duration_s: f64,
    period_s: f64,
) -> Result<LineReport, JobError> {
    let section = &cell.conveyors[job.conveyor];
    let missing = |what: &str| {
        JobError::Config(delta_config::ConfigError::Missing {
            file: job.origin().to_path_buf(),
            key: what.into(),
            required: format!(
                "a simulated belt and camera for conveyor \"{}\"",
                section.name
            ),
        })
    };
    let sim = section
        .sim
        .as_ref()
        .ok_or_else(|| missing("conveyors.sim"))?;
    let camera = cell
        .cameras
        .iter()
        .find(|c| c.conveyor == section.name && c.sim.is_some())
        .ok_or_else(|| missing("cameras.sim"))?;
    let model = camera.model().ok_or_else(|| missing("cameras.sim"))?;
    let start = EncoderCount(0);
    let mut belt = BeltMotion::new(sim.profile(), section.counts_per_m, period_s, seed, start);
    let mut cam = CameraSim::new(
        model,
        job.conveyor as u16,
        0,
        section.counts_per_m,
        sim.nominal_mps,
        seed,
        start,
    );
    let mut speed = SpeedEstimator::new(section.counts_per_m);
    let mut scheduler = PickScheduler::new(job, cell)?;
    let mut counts = vec![start; cell.conveyors.len()];
    let cycles = (duration_s / period_s).round() as u64;
    for k in 1..=cycles {
        let t = k as f64 * period_s;
        let count = belt.step();
        counts[job.conveyor] = count;
        let v = speed.push(t, count);
        cam.advance(count, |d| {
            let _ = scheduler.offer(&d, &counts);
        });
        scheduler.step(t, count, v, |_| {});
    }
    let account = scheduler.account();
    let settled = account.items_picked + account.items_passed;
    Ok(LineReport {
        job: job.name.clone(),
        file: job.origin().to_path_buf(),
        seed,
        duration_s,
        items_landed: cam.landed(),
        account,
        duplicates: scheduler.duplicates(),
        picks_per_min: account.items_picked as f64 * 60.0 / duration_s,
        picked_share: match settled {
            0 => 1.0,
            n => account.items_picked as f64 / n as f64,
        },
        slowed_picks: scheduler.slowed(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_conveyor::BeltPoint;
    use std::path::Path;

    const TS: f64 = 0.0005;

    fn cell() -> CellConfig {
        CellConfig::load(&CellConfig::default_path()).unwrap()
    }

    fn job(cell: &CellConfig) -> ConveyorJob {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        ConveyorJob::load(&root.join("config/jobs/conveyor.toml"), cell).unwrap()
    }

    fn holds(a: &ItemAccount) {
        assert_eq!(
            a.items_seen,
            a.items_picked + a.items_passed + a.items_pending,
            "{a:?}"
        );
    }

    /// The shipped cell with its camera seeing `per_min` items a minute.
    fn at_rate(per_min: f64) -> CellConfig {
        let mut cell = cell();
        cell.cameras[0].sim.as_mut().unwrap().items_per_min = per_min;
        cell
    }

    #[test]
    fn a_rate_within_the_robots_capacity_is_picked_whole_and_each_item_accounted() {
        let cell = at_rate(20.0);
        let r = simulate(&job(&cell), &cell, 1, 60.0, TS).unwrap();
        holds(&r.account);
        assert!(r.account.items_seen >= 18, "{r:?}");
        assert_eq!(r.account.items_passed, 0, "{r:?}");
        assert!(r.account.items_pending <= 2, "{r:?}");
        assert!(
            r.duplicates > 0,
            "overlapping images see items twice: {r:?}"
        );
        assert_eq!(r.account.items_refused, 0);
    }

    #[test]
    fn a_seed_repeats_its_run_exactly() {
        let cell = cell();
        let j = job(&cell);
        let a = simulate(&j, &cell, 4, 20.0, TS).unwrap();
        let b = simulate(&j, &cell, 4, 20.0, TS).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn too_many_items_for_one_robot_are_passed_and_still_accounted() {
        let cell = at_rate(300.0);
        let r = simulate(&job(&cell), &cell, 2, 30.0, TS).unwrap();
        holds(&r.account);
        assert!(r.account.items_passed > 0, "{r:?}");
        assert!(r.picked_share < 0.99, "{r:?}");
        let within = simulate(&job(&cell), &at_rate(20.0), 2, 30.0, TS).unwrap();
        assert!(
            r.picks_per_min > within.picks_per_min,
            "the robot works flat out: {r:?}"
        );
    }

    #[test]
    fn a_stopped_belt_is_still_picked_from_and_the_account_holds() {
        let mut cell = at_rate(20.0);
        let sim = cell.conveyors[0].sim.as_mut().unwrap();
        sim.stops = vec![delta_config::StopEntry {
            at_s: 10.0,
            for_s: 5.0,
        }];
        let r = simulate(&job(&cell), &cell, 3, 30.0, TS).unwrap();
        holds(&r.account);
        assert_eq!(r.account.items_passed, 0, "{r:?}");
    }

    #[test]
    fn a_bad_detection_is_refused_counted_and_never_picked() {
        let cell = cell();
        let mut s = PickScheduler::new(&job(&cell), &cell).unwrap();
        let now = [EncoderCount(1000)];
        let mut d = Detection {
            id: 1,
            conveyor: 0,
            camera: 0,
            at_latch: BeltPoint {
                along_m: f64::NAN,
                across_m: 0.0,
                height_m: 0.03,
            },
            yaw_rad: None,
            latched: now[0],
        };
        assert!(s.offer(&d, &now).is_err());
        d.at_latch.along_m = 0.4;
        d.conveyor = 3;
        assert!(s.offer(&d, &now).is_err());
        for k in 0..4000 {
            s.step(k as f64 * TS, now[0], 0.0, |e| panic!("no item, yet {e:?}"));
        }
        let a = s.account();
        assert_eq!((a.items_refused, a.items_seen, a.items_picked), (2, 0, 0));
    }
}
