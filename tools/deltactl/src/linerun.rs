//! What a conveyor job did in a run: the items' account from the planner's summary, and how
//! closely the robot rode with the belt, from the controller's cycle trace.
//!
//! While the TCP rides with the belt (from its arrival above the item to the item lifted off),
//! the controller's reference is the item's place as the belt's measured count puts it, plus the
//! planned height above it (docs/CONTROL.md §5.1.1). The distance between the measured platform,
//! FK(q), and that reference, FK(q_ref), is the TCP-to-item error; the trace has both.

use crate::jobrun::TraceRow;
use delta_planner::LineSummary;
use delta_robot::DeltaKinematics;
use deltactl::run_report::ConveyorRunReport;

/// The conveyor report of a run of `duration_s`.
pub fn measure(
    line: &LineSummary,
    kinematics: &DeltaKinematics,
    rows: &[TraceRow],
    duration_s: f64,
) -> ConveyorRunReport {
    let mut ride_max = None::<f64>;
    let mut ride_sq = 0.0;
    let mut ride_n = 0u64;
    let mut grip_max = None::<f64>;
    // The trace is in cycle order; each pick's cycles are a window of it.
    let first = rows.first().map_or(0, |r| r.cycle);
    for pick in &line.picks {
        for cycle in pick.arrive_cycle..=pick.ride_end_cycle {
            let Some(row) = cycle
                .checked_sub(first)
                .and_then(|i| rows.get(i as usize))
                .filter(|r| r.cycle == cycle)
            else {
                continue;
            };
            let (Ok(p), Ok(p_ref)) = (kinematics.fk(&row.q), kinematics.fk(&row.q_ref)) else {
                continue;
            };
            let e_mm = (p - p_ref).norm() * 1e3;
            ride_max = Some(ride_max.map_or(e_mm, |m| m.max(e_mm)));
            ride_sq += e_mm * e_mm;
            ride_n += 1;
            if (pick.grip_from_cycle..=pick.grip_to_cycle).contains(&cycle) {
                grip_max = Some(grip_max.map_or(e_mm, |m| m.max(e_mm)));
            }
        }
    }
    let a = line.account;
    ConveyorRunReport {
        items_seen: a.items_seen,
        items_refused: a.items_refused,
        items_picked: a.items_picked,
        items_passed: a.items_passed,
        items_pending: a.items_pending,
        picks_per_min: a.items_picked as f64 * 60.0 / duration_s,
        ride_error_mm_max: ride_max,
        ride_error_mm_rms: (ride_n > 0).then(|| (ride_sq / ride_n as f64).sqrt()),
        grip_error_mm_max: grip_max,
    }
}
