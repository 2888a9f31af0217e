//! What a job did in a run, measured from the controller's cycle trace (`torque.csv`): when the
//! reference arrived at each station, how far the measured platform was from the station then,
//! how many round trips completed and how long one took.
//!
//! An arrival is the first cycle of a run of cycles in which the reference rests (q̇_ref = 0)
//! on a station's joint pose; the run the trace starts in (the robot placed on the first
//! station) is not one. This reads the stream as the controller followed it, so it holds across
//! planner restarts and hand-overs.

use anyhow::{Context, Result, bail};
use delta_robot::{DeltaKinematics, Vector3};
use deltactl::run_report::JobRunReport;
use std::path::Path;

/// One row of the controller's trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    pub cycle: u64,
    pub tau: Vector3<f64>,
    pub q: Vector3<f64>,
    pub q_ref: Vector3<f64>,
    pub qdot_ref: Vector3<f64>,
}

/// A station as the report names it.
#[derive(Debug, Clone)]
pub struct StationPose {
    pub name: String,
    pub xyz_m: Vector3<f64>,
}

/// How close the reference must be to a station's joint pose to rest on it [rad].
const AT_STATION_RAD: f64 = 1e-9;

pub fn read_trace(path: &Path) -> Result<Vec<TraceRow>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if !header.starts_with("cycle,tau1,tau2,tau3,q1,q2,q3,q_ref1") {
        bail!(
            "{}: not a controller trace with positions (header {header:?})",
            path.display()
        );
    }
    lines
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let bad = || anyhow::anyhow!("{} line {}: {line:?}", path.display(), i + 2);
            if f.len() != 13 {
                return Err(bad());
            }
            let num = |j: usize| f[j].parse::<f64>().map_err(|_| bad());
            let vec = |j: usize| -> Result<Vector3<f64>> {
                Ok(Vector3::new(num(j)?, num(j + 1)?, num(j + 2)?))
            };
            Ok(TraceRow {
                cycle: f[0].parse().map_err(|_| bad())?,
                tau: vec(1)?,
                q: vec(4)?,
                q_ref: vec(7)?,
                qdot_ref: vec(10)?,
            })
        })
        .collect()
}

/// The job's figures from the trace rows.
pub fn measure(
    name: &str,
    stations: &[StationPose],
    kinematics: &DeltaKinematics,
    rows: &[TraceRow],
    period_s: f64,
) -> Result<JobRunReport> {
    let poses = stations
        .iter()
        .map(|s| {
            kinematics
                .ik(&s.xyz_m)
                .with_context(|| format!("station {}", s.name))
        })
        .collect::<Result<Vec<_>>>()?;
    let at_rest_on = |r: &TraceRow| -> Option<usize> {
        if r.qdot_ref.iter().any(|v| *v != 0.0) {
            return None;
        }
        poses
            .iter()
            .position(|q| (r.q_ref - q).amax() <= AT_STATION_RAD)
    };
    let mut error_mm: Vec<Option<f64>> = vec![None; stations.len()];
    let mut arrival_cycles: Vec<Vec<u64>> = vec![Vec::new(); stations.len()];
    let mut previous = rows.first().and_then(at_rest_on);
    for r in rows.iter().skip(1) {
        let now = at_rest_on(r);
        if let Some(i) = now
            && previous != Some(i)
        {
            let p = kinematics
                .fk(&r.q)
                .with_context(|| format!("measured pose of cycle {}", r.cycle))?;
            let e = (p - stations[i].xyz_m).norm() * 1e3;
            error_mm[i] = Some(error_mm[i].map_or(e, |m: f64| m.max(e)));
            arrival_cycles[i].push(r.cycle);
        }
        previous = now;
    }
    let intervals: Vec<u64> = arrival_cycles
        .iter()
        .flat_map(|a| a.windows(2).map(|w| w[1] - w[0]))
        .collect();
    let cycle_time_s = (!intervals.is_empty())
        .then(|| intervals.iter().sum::<u64>() as f64 / intervals.len() as f64 * period_s);
    Ok(JobRunReport {
        name: name.to_string(),
        cycles_completed: arrival_cycles.first().map_or(0, |a| a.len() as u64),
        cycle_time_s,
        stations: stations.iter().map(|s| s.name.clone()).collect(),
        station_error_mm: error_mm,
        arrivals: arrival_cycles.iter().map(|a| a.len() as u64).collect(),
    })
}

/// The largest change of one joint's torque from one cycle to the next among `rows` [N·m]
/// (0 with fewer than two rows).
pub fn max_torque_step(rows: &[TraceRow]) -> f64 {
    rows.windows(2)
        .map(|w| (w[1].tau - w[0].tau).amax())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use delta_robot::Geometry;

    fn kin() -> DeltaKinematics {
        DeltaKinematics::new(Geometry::RL5)
    }

    /// A reference that rests on A, moves, rests on B, moves, rests on A, ... with the measured
    /// position `offset` rad away from the reference.
    fn rows(stations: &[Vector3<f64>], visits: &[usize], offset: f64) -> Vec<TraceRow> {
        let k = kin();
        let mut rows = Vec::new();
        let mut cycle = 0;
        for &v in visits {
            let q = k.ik(&stations[v]).unwrap();
            for _ in 0..10 {
                rows.push(TraceRow {
                    cycle,
                    tau: Vector3::zeros(),
                    q: q + Vector3::repeat(offset),
                    q_ref: q,
                    qdot_ref: Vector3::zeros(),
                });
                cycle += 1;
            }
            for _ in 0..5 {
                rows.push(TraceRow {
                    cycle,
                    tau: Vector3::zeros(),
                    q,
                    q_ref: q + Vector3::repeat(0.01),
                    qdot_ref: Vector3::repeat(0.1),
                });
                cycle += 1;
            }
        }
        rows
    }

    #[test]
    fn counts_arrivals_and_round_trips_and_measures_the_error_at_arrival() {
        let a = Vector3::new(-0.15, 0.0, -1.0);
        let b = Vector3::new(0.15, 0.0, -1.0);
        let stations = [
            StationPose {
                name: "pick".into(),
                xyz_m: a,
            },
            StationPose {
                name: "place".into(),
                xyz_m: b,
            },
        ];
        let trace = rows(&[a, b], &[0, 1, 0, 1, 0], 1e-4);
        let r = measure("job", &stations, &kin(), &trace, 0.001).unwrap();
        assert_eq!(
            r.arrivals,
            vec![2, 2],
            "the start on pick is not an arrival"
        );
        assert_eq!(r.cycles_completed, 2);
        assert_eq!(r.cycle_time_s, Some(0.030));
        let expected = |s: Vector3<f64>| {
            let k = kin();
            let q = k.ik(&s).unwrap() + Vector3::repeat(1e-4);
            (k.fk(&q).unwrap() - s).norm() * 1e3
        };
        assert!((r.station_error_mm[0].unwrap() - expected(a)).abs() < 1e-9);
        assert!((r.station_error_mm[1].unwrap() - expected(b)).abs() < 1e-9);
        assert!(r.station_error_mm[0].unwrap() > 0.01);
    }

    #[test]
    fn the_largest_torque_step_is_of_one_joint_between_two_cycles() {
        let row = |cycle, tau: [f64; 3]| TraceRow {
            cycle,
            tau: Vector3::from(tau),
            q: Vector3::zeros(),
            q_ref: Vector3::zeros(),
            qdot_ref: Vector3::zeros(),
        };
        let rows = [
            row(0, [1.0, 0.0, 0.0]),
            row(1, [1.5, -0.25, 0.0]),
            row(2, [0.0, 0.0, 0.75]),
        ];
        assert_eq!(max_torque_step(&rows), 1.5);
        assert_eq!(max_torque_step(&rows[..1]), 0.0);
    }

    #[test]
    fn a_station_never_reached_has_no_error_and_no_cycle_time_without_two_arrivals() {
        let a = Vector3::new(-0.15, 0.0, -1.0);
        let b = Vector3::new(0.15, 0.0, -1.0);
        let c = Vector3::new(0.0, 0.15, -0.95);
        let stations: Vec<StationPose> = [("a", a), ("b", b), ("c", c)]
            .into_iter()
            .map(|(n, x)| StationPose {
                name: n.into(),
                xyz_m: x,
            })
            .collect();
        let r = measure("j", &stations, &kin(), &rows(&[a, b], &[0, 1], 0.0), 0.001).unwrap();
        assert_eq!(r.arrivals, vec![0, 1, 0]);
        assert!(r.station_error_mm[0].is_none() && r.station_error_mm[2].is_none());
        assert!(r.station_error_mm[1].unwrap() < 1e-9, "FK(IK(b)) is b");
        assert_eq!(r.cycle_time_s, None);
        assert_eq!(r.cycles_completed, 0);
    }
}
