//! Picking off a moving belt in a running cell: the shipped conveyor job in lockstep, with the
//! simulated belt, the simulated camera (delta-camera-sim) and the planner's picks, repeated
//! exactly by its seed, every item accounted for, the robot on the item while it rides; and a
//! belt that stops while the gripper is on an item, followed by the reference.

use delta_integration_tests::{Sandbox, one_cell, workspace_root};
use delta_planner::{LineSummary, PickCycles};
use delta_robot::{DeltaKinematics, Vector3};
use serde_json::Value;

/// The shipped cell's period [s] (2 kHz).
const TS: f64 = 0.0005;

fn conveyor_job() -> String {
    workspace_root()
        .join("config/jobs/conveyor.toml")
        .display()
        .to_string()
}

/// A lockstep run of the shipped conveyor job: the report and the planner's line summary.
fn run(sandbox: &Sandbox, seed: u64, duration_s: &str) -> (Value, LineSummary) {
    let seed = seed.to_string();
    let out = sandbox.deltactl_run(&[
        "--job",
        &conveyor_job(),
        "--clock",
        "lockstep",
        "--seed",
        &seed,
        "--duration",
        duration_s,
        "--no-log",
        "--json",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "deltactl run --job conveyor.toml --seed {seed}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_str(stdout.trim()).expect("the run's report");
    let planner: delta_planner::Summary =
        delta_integration_tests::read_summary(&sandbox.out.join("delta-planner.json"));
    let line = planner
        .conveyor
        .expect("a conveyor job's summary has its line");
    (report, line)
}

/// The report's `conveyor` object, with exactly the keys the interface names.
fn conveyor(report: &Value) -> &Value {
    let c = &report["conveyor"];
    let mut keys: Vec<&str> = c
        .as_object()
        .unwrap_or_else(|| panic!("a conveyor object: {report}"))
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "grip_error_mm_max",
            "items_passed",
            "items_pending",
            "items_picked",
            "items_refused",
            "items_seen",
            "picks_per_min",
            "ride_error_mm_max",
            "ride_error_mm_rms",
        ]
    );
    let n = |k: &str| c[k].as_u64().unwrap();
    assert_eq!(
        n("items_seen"),
        n("items_picked") + n("items_passed") + n("items_pending"),
        "{c}"
    );
    c
}

fn no_faults(report: &Value) {
    assert_eq!(report["faults"], serde_json::json!([]), "{report}");
}

#[test]
fn a_lockstep_conveyor_run_repeats_itself_and_accounts_for_every_item() {
    let _cell = one_cell();
    let (a, b, other) = (
        Sandbox::new("conveyor-a"),
        Sandbox::new("conveyor-b"),
        Sandbox::new("conveyor-c"),
    );
    let (ra, la) = run(&a, 3, "12");
    let (rb, lb) = run(&b, 3, "12");
    let (ca, cb) = (conveyor(&ra), conveyor(&rb));
    no_faults(&ra);
    assert!(ca["items_picked"].as_u64().unwrap() >= 4, "{ca}");
    assert_eq!(ca["items_refused"], 0, "{ca}");
    // The same seed, the same items, the same picks at the same cycles, the same tracking.
    assert_eq!(la.picks, lb.picks);
    assert_eq!(la.passed, lb.passed);
    assert_eq!(ca, cb);
    // While riding with the belt the platform stays on its place over the item.
    let ride_max = ca["ride_error_mm_max"]
        .as_f64()
        .expect("picks rode with the belt");
    assert!(ride_max <= 0.5, "{ca}");
    assert!(
        ca["grip_error_mm_max"].as_f64().unwrap() <= ride_max,
        "{ca}"
    );
    assert!(
        ca["ride_error_mm_rms"].as_f64().unwrap() <= ride_max,
        "{ca}"
    );
    // Another seed is another belt and other products: the repetition above is the seed's.
    let (_, lc) = run(&other, 4, "12");
    assert_ne!(la.picks, lc.picks);
}

/// The platform's displacement along the belt (x) between two cycles of the reference.
fn reference_travel_m(sandbox: &Sandbox, from: u64, to: u64) -> f64 {
    let kin = DeltaKinematics::new(delta_integration_tests::shipped_config().robot.geometry);
    let rows = read_q_ref(&sandbox.out.join("torque.csv"));
    let at = |cycle: u64| {
        let q = rows
            .iter()
            .find(|(c, _)| *c == cycle)
            .unwrap_or_else(|| panic!("cycle {cycle} in the trace"))
            .1;
        kin.fk(&Vector3::from(q)).unwrap()
    };
    (at(to) - at(from)).x
}

/// (cycle, q_ref) of the controller's trace.
fn read_q_ref(path: &std::path::Path) -> Vec<(u64, [f64; 3])> {
    // The torque trace's columns: cycle, tau1..3, q1..3, q_ref1..3, qdot_ref1..3.
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (f[0] as u64, [f[7], f[8], f[9]])
        })
        .collect()
}

#[test]
fn a_belt_that_stops_under_the_gripper_is_followed_and_the_pick_finishes() {
    let _cell = one_cell();
    let steady = Sandbox::new("conveyor-steady");
    let (r0, l0) = run(&steady, 1, "5");
    let first: PickCycles = *l0.picks.first().expect("a pick within 5 s");
    let steady_m = reference_travel_m(&steady, first.grip_from_cycle, first.grip_to_cycle);
    no_faults(&r0);

    // The same run, the belt stopping 0.1 s before the grip: the pick was planned on the running
    // belt long before (its approach began earlier), and the planner sees the stop only a belt
    // lag later. The belt brakes at 2 m/s² ([conveyors.sim] accel_mps2) to a stop in 0.25 s.
    let stopped = Sandbox::new("conveyor-stop");
    let stop_at_s = first.grip_from_cycle as f64 * TS - 0.1;
    let text = std::fs::read_to_string(stopped.config()).unwrap();
    let shipped = "stops = []";
    assert_eq!(
        text.matches(shipped).count(),
        1,
        "the shipped belt has no stops"
    );
    let text = text.replacen(
        shipped,
        &format!("stops = [{{ at_s = {stop_at_s}, for_s = 1.0 }}]"),
        1,
    );
    std::fs::write(stopped.config(), text).unwrap();
    let (r1, l1) = run(&stopped, 1, "5");
    no_faults(&r1);
    let pick = *l1.picks.first().unwrap();
    assert_eq!(
        pick, first,
        "the pick was planned before the stop was measured"
    );
    let c = conveyor(&r1);
    assert!(c["items_picked"].as_u64().unwrap() >= 1, "{c}");
    // The reference moved with the braking belt, not with the forecast: over the grip the belt
    // runs 0.3 → 0.1 m/s instead of ≈ 0.5 m/s.
    let stopped_m = reference_travel_m(&stopped, pick.grip_from_cycle, pick.grip_to_cycle);
    assert!(
        steady_m > 0.02,
        "the steady belt carries the gripper {steady_m} m"
    );
    assert!(
        stopped_m < 0.6 * steady_m,
        "with the stop {stopped_m} m, without {steady_m} m"
    );
    // And the platform stayed on the item throughout: within a millimetre or two while the belt
    // brakes (the controller moves the reference with the measured count and the speed over 32
    // cycles, and leaves the belt's own deceleration to the law's feedback; CONTROL.md §5.1.1).
    assert!(c["ride_error_mm_max"].as_f64().unwrap() <= 2.0, "{c}");
}
