//! Job files as a user writes them: the shipped jobs plan within every limit, each kind of bad
//! job is refused with its exact message.

use delta_config::CellConfig;
use delta_job::{Job, JobError, JobPlan, PlanOptions};
use delta_robot::Vector3;
use delta_trajectory::joint_reference;
use std::path::{Path, PathBuf};

const ADEPT: &str = "config/jobs/adept-25-305-25.toml";
const FOUR: &str = "config/jobs/four-heights.toml";
/// The name the errors carry.
const ORIGIN: &str = "jobs/test.toml";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn cell() -> CellConfig {
    CellConfig::load(&root().join("config/delta-rt.toml")).unwrap()
}

fn text(job: &str) -> String {
    std::fs::read_to_string(root().join(job)).unwrap()
}

/// The adept job with `from` replaced by `to` (exactly once).
fn edited(from: &str, to: &str) -> String {
    let original = text(ADEPT);
    assert_eq!(original.matches(from).count(), 1, "{from:?}");
    original.replace(from, to)
}

fn load(text: &str) -> Result<Job, JobError> {
    Job::from_toml(text, Path::new(ORIGIN), &cell())
}

fn refused(text: &str) -> String {
    match load(text) {
        Ok(_) => panic!("the defect was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn an_unknown_key_is_refused_at_its_line() {
    let e = refused(&edited(
        "payload_kg = 0.0 ",
        "speed = 1.0\npayload_kg = 0.0 ",
    ));
    assert_eq!(
        e,
        "jobs/test.toml:12:1: job.speed: unknown field `speed`, expected one of `name`, `cycles`, \
         `lift_m`, `blend_radius_m`, `payload_kg`, `limits`, `stations`"
    );
    let e = refused(&edited("tcp_jerk_mps3 = 2000.0 ", "tcp_jerk = 2000.0 "));
    assert!(
        e.starts_with("jobs/test.toml:17:1: job.limits.tcp_jerk: unknown field `tcp_jerk`"),
        "{e}"
    );
}

#[test]
fn a_syntax_error_names_its_line_column_key_and_shows_the_line() {
    let original = text(ADEPT);
    let line = original.lines().count() + 1;
    let e = refused(&format!("{original}garbage = [\n"));
    assert_eq!(
        e,
        format!(
            "jobs/test.toml:{line}:12: job.stations[1].garbage: unclosed array, expected `]` \
             (line {line}: \"garbage = [\")"
        )
    );
}

#[test]
fn a_wrong_type_a_missing_key_and_an_unknown_action_are_refused() {
    let e = refused(&edited("cycles = 20 ", "cycles = -1 "));
    assert!(
        e.starts_with("jobs/test.toml:9:10: job.cycles: invalid value"),
        "{e}"
    );
    let e = refused(&edited("lift_m = 0.025 ", "# lift_m = 0.025 "));
    assert_eq!(e, "jobs/test.toml:7:1: job.lift_m: missing field `lift_m`");
    let e = refused(&edited("action = \"place\"", "action = \"grab\""));
    assert_eq!(
        e,
        "jobs/test.toml:30:10: job.stations[1].action: unknown variant `grab`, expected one of \
         `pick`, `place`, `none`"
    );
}

#[test]
fn out_of_range_values_name_the_key_path_and_the_range() {
    let cases = [
        (
            edited(
                "dwell_s = 0.05\naction = \"place\"",
                "dwell_s = -1.0\naction = \"place\"",
            ),
            "jobs/test.toml: job.stations[1].dwell_s = -1 is out of range (allowed: 0 <= dwell_s <= 60)",
        ),
        (
            edited("tcp_accel_mps2 = 50.0 ", "tcp_accel_mps2 = 0.0 "),
            "jobs/test.toml: job.limits.tcp_accel_mps2 = 0 is out of range (allowed: 0 < tcp_accel_mps2 <= 1000)",
        ),
        (
            edited("torque_fraction = 0.8 ", "torque_fraction = 1.2 "),
            "jobs/test.toml: job.limits.torque_fraction = 1.2 is out of range (allowed: 0 < torque_fraction <= 1)",
        ),
        (
            edited("lift_m = 0.025 ", "lift_m = nan "),
            "jobs/test.toml: job.lift_m = nan is out of range (allowed: 0 < lift_m <= 0.5)",
        ),
        (
            edited("payload_kg = 0.0 ", "payload_kg = 80.0 "),
            "jobs/test.toml: job.payload_kg = 80 is out of range (allowed: 0 <= payload_kg <= 50)",
        ),
        (
            edited("xyz_m = [0.1525, 0.0, -1.0]", "xyz_m = [0.1525, inf, -1.0]"),
            "jobs/test.toml: job.stations[1].xyz_m[1] = inf is out of range (allowed: xyz_m finite)",
        ),
        (
            edited("name = \"place\"", "name = \"pick\""),
            "jobs/test.toml: job.stations[1].name = \"pick\" is out of range (allowed: a name no \
             other station has (job.stations[0] has it))",
        ),
        (
            edited("name = \"adept-25-305-25\"", "name = \" \""),
            "jobs/test.toml: job.name = \" \" is out of range (allowed: 1 to 64 printable \
             characters, not blank)",
        ),
    ];
    for (text, want) in cases {
        assert_eq!(refused(&text), want);
    }
    // One station only.
    let one = text(ADEPT);
    let one = &one[..one.rfind("[[job.stations]]").unwrap()];
    assert_eq!(
        refused(one),
        "jobs/test.toml: job.stations = 1 stations is out of range (allowed: 2 to 64 stations)"
    );
}

#[test]
fn defaults_come_from_the_cell_configuration() {
    let text = text(ADEPT);
    let start = text.find("[job.limits]").unwrap();
    let end = text.find("[[job.stations]]").unwrap();
    let without = format!("{}{}", &text[..start], &text[end..]);
    let job = load(&without).unwrap();
    assert_eq!(job.limits, cell().runtime.planner.limits);
    let speed_only = without.replacen(
        "[[job.stations]]",
        "[job.limits]\ntcp_speed_mps = 1.5\n\n[[job.stations]]",
        1,
    );
    let job = load(&speed_only).unwrap();
    assert_eq!(job.limits.tcp_speed_mps, 1.5);
    assert_eq!(
        job.limits.tcp_accel_mps2,
        cell().runtime.planner.limits.tcp_accel_mps2
    );
}

#[test]
fn a_blend_too_large_for_a_leg_is_refused() {
    assert_eq!(
        refused(&edited("blend_radius_m = 0.010 ", "blend_radius_m = 0.03 ")),
        "jobs/test.toml: job.blend_radius_m = 0.03 is out of range (allowed: 0 < blend_radius_m \
         <= lift_m (0.025), the shortest vertical leg)"
    );
    // Two stations 15 mm apart horizontally: the 10 mm blends need 20 mm.
    let close = edited(
        "xyz_m = [0.1525, 0.0, -1.0]",
        "xyz_m = [-0.1375, 0.0, -1.0]",
    );
    assert_eq!(
        refused(&close),
        "jobs/test.toml: job.blend_radius_m = 0.01 is out of range (allowed: blend_radius_m <= \
         half the horizontal leg from station \"pick\" to \"place\" (0.0075 m))"
    );
}

#[test]
fn a_payload_needs_a_pick_and_a_place_station() {
    let text = edited("payload_kg = 0.0 ", "payload_kg = 1.0 ")
        .replace("action = \"place\"", "action = \"none\"");
    assert_eq!(
        refused(&text),
        "jobs/test.toml: job.payload_kg = 1 is out of range (allowed: payload_kg = 0 unless a \
         station has action = \"pick\" and one has action = \"place\")"
    );
    let job = load(&edited("payload_kg = 0.0 ", "payload_kg = 1.0 ")).unwrap();
    assert!(job.carries(0) && !job.carries(1));
}

#[test]
fn an_unreachable_station_is_named() {
    let e = load(&edited(
        "xyz_m = [0.1525, 0.0, -1.0]",
        "xyz_m = [0.9, 0.0, -1.0]",
    ))
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "jobs/test.toml: job.stations[1]: station \"place\" at [0.9, 0, -1] m is unreachable: \
         platform position (0.9000, 0.0000, -1.0000) m is out of reach of arm 2: |C| = 1.099900 \
         exceeds rho = 1.004151"
    );
    let violations = e.violations().unwrap();
    assert_eq!(violations.len(), 1);
    assert_eq!(violations[0].station.as_deref(), Some("place"));
    // Reachable but beyond the joint limit: the limit is named.
    let e = load(&edited(
        "xyz_m = [0.1525, 0.0, -1.0]",
        "xyz_m = [0.0, 0.0, -0.65]",
    ))
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "jobs/test.toml: job.stations[1]: station \"place\" at [0, 0, -0.65] m is unreachable: \
         joint 1 angle -0.664007 rad is outside [-0.6, 1.3] rad"
    );
}

#[test]
fn a_job_beyond_the_torque_is_refused_before_any_motion() {
    let job = load(&edited("torque_fraction = 0.8 ", "torque_fraction = 0.1 ")).unwrap();
    let e = job.plan(&cell(), 0.0005).unwrap_err();
    let JobError::Infeasible { violations, .. } = &e else {
        panic!("{e}")
    };
    assert_eq!(violations.len(), 6, "{e}");
    assert_eq!(
        violations[0].to_string(),
        "segment pick -> place: joint 1 torque at rest [N·m] -21.6677 (allowed: |τ| <= 10)"
    );
    assert!(e.to_string().starts_with(
        "jobs/test.toml: job \"adept-25-305-25\" cannot be done within the limits: segment pick -> place: joint 1 torque at rest"
    ));
    // A path through the workspace limits: the stations are reachable, the lift above them is
    // not. One entry per limit and segment, the first breach along it.
    let high = edited("lift_m = 0.025 ", "lift_m = 0.1 ").replace("-1.0]", "-0.8]");
    let job = load(&high).unwrap();
    let e = job.plan(&cell(), 0.0005).unwrap_err();
    let violations = e.violations().unwrap();
    assert!(!violations.is_empty());
    for (i, v) in violations.iter().enumerate() {
        assert!(v.segment.is_some() && v.station.is_none(), "{v}");
        assert!(v.limit == "reach" || v.limit.contains("angle"), "{v}");
        let repeated = violations[..i]
            .iter()
            .any(|w| w.limit == v.limit && w.segment == v.segment);
        assert!(!repeated, "{e}");
    }
    assert_eq!(
        violations[0].to_string(),
        "segment pick -> place: joint 1 angle [rad] -0.600559 (allowed: -0.6 <= q <= 1.3)"
    );
}

/// Every control-period sample of one round trip, checked here from `JobPlan::sample` with the
/// robot model: the largest speed, acceleration, jerk, |torque| and acceleration step.
struct Measured {
    speed: f64,
    accel: f64,
    jerk: f64,
    torque: f64,
}

fn measure(job: &Job, plan: &JobPlan, dt: f64) -> Measured {
    let cell = cell();
    let empty = cell.model(0.0);
    let loaded = cell.model(job.payload_kg);
    let arrivals = plan.arrivals();
    let mut m = Measured {
        speed: 0.0,
        accel: 0.0,
        jerk: 0.0,
        torque: 0.0,
    };
    let steps = (plan.cycle_time_s() / dt).ceil() as usize;
    let mut last = plan.sample(0.0);
    for k in 0..=steps {
        let t = k as f64 * dt;
        let sample = plan.sample(t);
        // The transfer under way: the first arrival not yet reached.
        let transfer = arrivals.iter().position(|&(_, at)| t <= at).unwrap_or(0);
        let model = if job.carries(transfer) {
            &loaded
        } else {
            &empty
        };
        let reference = joint_reference(model.kinematics(), &sample).unwrap();
        let terms = model
            .kinematics()
            .terms_at(&reference.q, &sample.p)
            .unwrap();
        cell.robot
            .limits
            .check(&terms, &reference.qdot, &cell.robot.geometry)
            .unwrap();
        let torque = model
            .terms_from(&terms, &reference.qdot)
            .inverse_dynamics(&reference.qddot);
        m.torque = m.torque.max(torque.amax());
        m.speed = m.speed.max(sample.v.norm());
        m.accel = m.accel.max(sample.a.norm());
        if k > 0 {
            m.jerk = m.jerk.max((sample.a - last.a).norm() / dt);
        }
        last = sample;
    }
    m
}

#[test]
fn the_shipped_jobs_are_feasible_and_every_sample_is_within_the_limits() {
    let cell = cell();
    for (file, payloads) in [(ADEPT, &[0.0, 2.0][..]), (FOUR, &[0.5][..])] {
        for &payload in payloads {
            let job = Job::load(&root().join(file), &cell)
                .unwrap()
                .with_payload(payload)
                .unwrap();
            let plan = job.plan(&cell, cell.cell.control_period_s).unwrap();
            let report = plan.report();
            assert!(report.feasible && report.violations.is_empty());
            let torque_limit = job.limits.torque_fraction * cell.cell.torque_limit_nm;
            let m = measure(&job, &plan, cell.cell.control_period_s);
            let slack = 1.0 + 1e-6;
            assert!(
                m.speed <= job.limits.tcp_speed_mps * slack,
                "{file}: speed {}",
                m.speed
            );
            assert!(
                m.accel <= job.limits.tcp_accel_mps2 * slack,
                "{file}: accel {}",
                m.accel
            );
            assert!(
                m.jerk <= job.limits.tcp_jerk_mps3 * slack,
                "{file}: jerk {}",
                m.jerk
            );
            assert!(
                m.torque <= torque_limit * slack,
                "{file}: torque {}",
                m.torque
            );
            // The torque is what limits this robot: the plan uses it.
            assert!(
                m.torque > 0.95 * torque_limit,
                "{file}: torque {}",
                m.torque
            );
            // The report's peak, from its own samples (at the control period from each
            // transfer's departure), agrees with these.
            let peak = report
                .peak_torque_nm
                .unwrap()
                .iter()
                .fold(0.0_f64, |a, b| a.max(*b));
            assert!(
                (peak - m.torque).abs() < 0.01 * torque_limit,
                "{peak} vs {}",
                m.torque
            );
        }
    }
}

#[test]
fn the_acceleration_is_continuous_with_the_jerk_limit_and_jumps_without() {
    let cell = cell();
    let job = Job::load(&root().join(ADEPT), &cell).unwrap();
    let smooth = job.plan(&cell, 0.0005).unwrap();
    let free = job
        .plan_with(&cell, 0.0005, PlanOptions { jerk_limit: false })
        .unwrap();
    // Sampled ten times finer than the control period, the largest acceleration step shrinks
    // tenfold with the jerk limit (bounded jerk: continuous) and stays a jump without it.
    let step = |plan: &JobPlan, dt: f64| measure(&job, plan, dt).jerk * dt;
    let (coarse, fine) = (step(&smooth, 5e-4), step(&smooth, 5e-5));
    assert!(fine <= coarse / 8.0, "{coarse} {fine}");
    assert!(fine <= job.limits.tcp_jerk_mps3 * 5e-5 * 1.001, "{fine}");
    let jump = step(&free, 5e-5);
    assert!(
        jump > 1.0,
        "a jerk-free plan has acceleration jumps: {jump}"
    );
}

#[test]
fn bound_free_and_jerk_limited_times_are_ordered() {
    let cell = cell();
    for file in [ADEPT, FOUR] {
        let job = Job::load(&root().join(file), &cell).unwrap();
        for payload in [0.0, 1.0, 2.0] {
            let job = job.with_payload(payload).unwrap();
            let smooth = job.plan(&cell, 0.0005).unwrap().report();
            let free = job
                .plan_with(&cell, 0.0005, PlanOptions { jerk_limit: false })
                .unwrap()
                .report();
            let bound = free.bound_cycle_time_s.unwrap();
            let (free_t, smooth_t) = (free.cycle_time_s.unwrap(), smooth.cycle_time_s.unwrap());
            assert_eq!(smooth.bound_cycle_time_s, free.bound_cycle_time_s);
            assert!(
                bound <= free_t && free_t <= smooth_t,
                "{file} {payload}: {bound} {free_t} {smooth_t}"
            );
            // The goals of the planner on these jobs: jerk-free within 3 %, jerk-limited within
            // 15 % of the bound; the trapezoid is slower than either.
            assert!(
                free_t <= 1.03 * bound,
                "{file} {payload}: {free_t} vs {bound}"
            );
            assert!(
                smooth_t <= 1.15 * bound,
                "{file} {payload}: {smooth_t} vs {bound}"
            );
            assert!(free.baseline_cycle_time_s.unwrap() > smooth_t);
        }
    }
}

#[test]
fn samples_rest_on_the_stations_at_the_arrivals_and_outside_the_job() {
    let cell = cell();
    let job = Job::load(&root().join(FOUR), &cell).unwrap();
    let plan = job.plan(&cell, 0.0005).unwrap();
    let stations = job.stations();
    let arrivals = plan.arrivals();
    assert_eq!(
        arrivals.iter().map(|a| a.0).collect::<Vec<_>>(),
        vec![1, 2, 3, 0]
    );
    let last = arrivals.last().unwrap().1;
    assert!((last + stations[0].dwell_s - plan.cycle_time_s()).abs() < 1e-12);
    for (k, &(station, at)) in arrivals.iter().enumerate() {
        for t in [
            at,
            at + stations[station].dwell_s / 2.0,
            at + plan.cycle_time_s() * 3.0,
        ] {
            let s = plan.sample(t);
            assert!(
                (s.p - Vector3::from(stations[station].xyz_m)).norm() < 1e-9,
                "arrival {k} t {t}"
            );
            assert!(
                s.v.norm() < 1e-6 && s.a.norm() < 1e-6,
                "arrival {k} t {t}: {s:?}"
            );
        }
        // Moving before the arrival.
        assert!(plan.sample(at - 0.01).v.norm() > 1e-3);
    }
    let home = Vector3::from(stations[0].xyz_m);
    assert_eq!(plan.sample(-1.0).p, home);
    let end = plan.end_s().unwrap();
    assert!((end - job.cycles as f64 * plan.cycle_time_s()).abs() < 1e-9);
    for t in [end, end + 0.3, end + 1e6] {
        let s = plan.sample(t);
        assert_eq!((s.p, s.v.norm(), s.a.norm()), (home, 0.0, 0.0));
    }
    // Deterministic: the same job plans to the same samples.
    let again = job.plan(&cell, 0.0005).unwrap();
    for k in 0..1000 {
        let t = k as f64 * 0.00137;
        assert_eq!(plan.sample(t), again.sample(t));
    }
}
