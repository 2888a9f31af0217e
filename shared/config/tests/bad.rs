//! Bad configurations: each case is the shipped file with one defect, made by editing its text, and
//! asserts that the one error names the file, the key path, the field and (for values) the range.

use delta_config::{CellConfig, ConfigError, DEFAULT_RELATIVE_PATH, Location};
use std::path::Path;

/// The name the errors carry (as a tool run from the workspace root would pass it).
const ORIGIN: &str = "config/delta-rt.toml";

fn good() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(DEFAULT_RELATIVE_PATH);
    std::fs::read_to_string(path).unwrap()
}

/// Line range (header index, end index exclusive) of the body of `[table]`.
fn table_lines(lines: &[String], table: &str) -> (usize, usize) {
    let header = format!("[{table}]");
    let start = lines
        .iter()
        .position(|l| l.split('#').next().unwrap().trim() == header)
        .unwrap_or_else(|| panic!("no table {header}"));
    let end = lines[start + 1..]
        .iter()
        .position(|l| l.trim_start().starts_with('['))
        .map_or(lines.len(), |i| start + 1 + i);
    (start, end)
}

fn split(text: &str) -> Vec<String> {
    text.lines().map(str::to_string).collect()
}

fn join(lines: Vec<String>) -> String {
    lines.join("\n") + "\n"
}

fn key_line(lines: &[String], table: &str, key: &str) -> usize {
    let (start, end) = table_lines(lines, table);
    (start + 1..end)
        .find(|&i| lines[i].split('=').next().unwrap().trim() == key)
        .unwrap_or_else(|| panic!("no key {key} in [{table}]"))
}

/// `[table] key = value`, keeping the comment.
fn set(text: &str, table: &str, key: &str, value: &str) -> String {
    let mut lines = split(text);
    let i = key_line(&lines, table, key);
    let comment = lines[i]
        .split_once('#')
        .map(|(_, c)| c.to_string())
        .unwrap_or_default();
    lines[i] = format!("{key} = {value}  #{comment}");
    join(lines)
}

fn remove(text: &str, table: &str, key: &str) -> String {
    let mut lines = split(text);
    let i = key_line(&lines, table, key);
    lines.remove(i);
    join(lines)
}

/// Adds `line` as the first line of `[table]`.
fn insert(text: &str, table: &str, line: &str) -> String {
    let mut lines = split(text);
    let (start, _) = table_lines(&lines, table);
    lines.insert(start + 1, line.to_string());
    join(lines)
}

/// Removes every table whose name is `prefix` or starts with `prefix.`.
fn remove_tables(text: &str, prefix: &str) -> String {
    let mut lines = split(text);
    loop {
        let found = lines.iter().find_map(|l| {
            let name = l
                .split('#')
                .next()
                .unwrap()
                .trim()
                .strip_prefix('[')?
                .strip_suffix(']')?
                .to_string();
            (name == prefix || name.starts_with(&format!("{prefix}."))).then_some(name)
        });
        let Some(name) = found else { break };
        let (start, end) = table_lines(&lines, &name);
        lines.drain(start..end);
    }
    join(lines)
}

/// The tables under `prefix`, renamed to `new` (for a user-defined entry).
fn copy_tables(text: &str, prefix: &str, new: &str) -> String {
    let lines = split(text);
    let mut out = Vec::new();
    let mut copying = false;
    for l in &lines {
        let t = l.split('#').next().unwrap().trim();
        if let Some(name) = t.strip_prefix('[').and_then(|n| n.strip_suffix(']')) {
            copying = name == prefix || name.starts_with(&format!("{prefix}."));
            if copying {
                out.push(format!("[{new}{}]", &name[prefix.len()..]));
                continue;
            }
        }
        if copying {
            out.push(l.clone());
        }
    }
    format!("{text}\n{}\n", out.join("\n"))
}

fn load(text: &str) -> Result<CellConfig, ConfigError> {
    CellConfig::from_toml_str(text, Path::new(ORIGIN))
}

fn fail(text: &str) -> ConfigError {
    match load(text) {
        Ok(_) => panic!("the defect was accepted"),
        Err(e) => {
            let shown = e.to_string();
            assert!(
                shown.starts_with(ORIGIN),
                "error does not start with the file: {shown}"
            );
            assert_eq!(shown.lines().count(), 1, "error is not one line: {shown}");
            e
        }
    }
}

/// A parse-stage error: returns (key, message, location) after checking the Display.
fn parse_failure(e: &ConfigError) -> (String, String, Option<Location>) {
    match e {
        ConfigError::Parse {
            file,
            key,
            message,
            location,
            ..
        } => {
            assert_eq!(file, Path::new(ORIGIN));
            let key = key.clone().expect("parse error names a key");
            let shown = e.to_string();
            assert!(
                shown.contains(&key) && shown.contains(message.as_str()),
                "{shown}"
            );
            if let Some(at) = location {
                assert!(
                    shown.starts_with(&format!("{ORIGIN}:{}:{}: ", at.line, at.column)),
                    "{shown}"
                );
            }
            (key, message.clone(), *location)
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

/// A value error: returns (key, value, allowed) after checking the Display.
fn invalid(e: &ConfigError) -> (String, String, String) {
    match e {
        ConfigError::Invalid {
            file,
            key,
            value,
            allowed,
        } => {
            assert_eq!(file, Path::new(ORIGIN));
            let shown = e.to_string();
            assert_eq!(
                shown,
                format!("{ORIGIN}: {key} = {value} is out of range (allowed: {allowed})")
            );
            (key.clone(), value.clone(), allowed.clone())
        }
        other => panic!("expected an out-of-range error, got {other:?}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle in text")
        + 1
}

#[test]
fn the_good_file_loads() {
    load(&good()).unwrap();
}

#[test]
fn display_names_file_key_value_and_range() {
    let text = set(&good(), "profiles.table1.instsmc", "omega1", "2.5");
    let e = fail(&text);
    assert_eq!(
        e.to_string(),
        "config/delta-rt.toml: profiles.table1.instsmc.omega1 = 2.5 is out of range (allowed: 1 < omega1 < 2)"
    );
    let (key, value, allowed) = invalid(&e);
    assert_eq!(
        (key.as_str(), value.as_str(), allowed.as_str()),
        ("profiles.table1.instsmc.omega1", "2.5", "1 < omega1 < 2")
    );
}

#[test]
fn unknown_key_is_rejected_at_its_line() {
    let text = insert(&good(), "profiles.table1.pid", "kp_typo = 1.0");
    let e = fail(&text);
    let (key, message, at) = parse_failure(&e);
    assert_eq!(key, "profiles.table1.pid.kp_typo");
    assert!(message.contains("unknown field `kp_typo`"), "{message}");
    assert_eq!(
        at,
        Some(Location {
            line: line_of(&text, "kp_typo"),
            column: 1
        })
    );
}

#[test]
fn unknown_section_is_rejected() {
    let text = format!("{}\n[extras]\nfoo = 1\n", good());
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "extras");
    assert!(message.contains("unknown field `extras`"), "{message}");
}

#[test]
fn key_of_another_trajectory_kind_is_rejected() {
    // A circle's key in a door: the per-kind structs deny unknown fields.
    let text = insert(
        &good(),
        "trajectories.door",
        "radius_m = 0.1  # not a door key",
    );
    let (key, message, at) = parse_failure(&fail(&text));
    assert_eq!(key, "trajectories.door.radius_m");
    assert!(message.contains("unknown field `radius_m`"), "{message}");
    assert_eq!(at.unwrap().line, line_of(&text, "not a door key"));
}

#[test]
fn wrong_type_names_the_key() {
    let text = set(&good(), "profiles.table1.instsmc", "omega1", "\"fast\"");
    let (key, message, at) = parse_failure(&fail(&text));
    assert_eq!(key, "profiles.table1.instsmc.omega1");
    assert!(
        message.contains("invalid type: string \"fast\""),
        "{message}"
    );
    assert_eq!(at.unwrap().line, line_of(&text, "\"fast\""));
}

#[test]
fn wrong_type_in_an_array_names_the_index() {
    let text = set(
        &good(),
        "profiles.recommended.pid",
        "kp",
        "[3750.0, \"x\", 3750.0]",
    );
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "profiles.recommended.pid.kp[1]");
    assert!(message.contains("invalid type: string \"x\""), "{message}");
}

#[test]
fn wrong_array_length_names_the_key() {
    let text = set(
        &good(),
        "scenarios.robust",
        "initial_offset_rad",
        "[0.0, 0.0]",
    );
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "scenarios.robust.initial_offset_rad");
    assert!(message.contains("invalid length 2"), "{message}");
}

#[test]
fn wrong_type_inside_a_trajectory_names_the_key() {
    let text = set(&good(), "trajectories.door", "lift_m", "\"high\"");
    let (key, message, at) = parse_failure(&fail(&text));
    assert_eq!(key, "trajectories.door.lift_m");
    assert!(
        message.contains("invalid type: string \"high\""),
        "{message}"
    );
    assert_eq!(at.unwrap().line, line_of(&text, "\"high\""));
}

#[test]
fn negative_count_is_a_type_error() {
    let text = set(&good(), "profiles.table1.fopid", "memory_samples", "-1");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "profiles.table1.fopid.memory_samples");
    assert!(message.contains("-1"), "{message}");
}

#[test]
fn missing_key_names_the_key() {
    let text = remove(&good(), "profiles.recommended.instsmc", "omega1");
    let (key, message, at) = parse_failure(&fail(&text));
    assert_eq!(key, "profiles.recommended.instsmc.omega1");
    assert_eq!(message, "missing field `omega1`");
    // Located at the table's header.
    assert_eq!(
        at.unwrap().line,
        line_of(&text, "[profiles.recommended.instsmc]")
    );
}

#[test]
fn missing_section_names_it() {
    let text = remove_tables(&good(), "robot.limits");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "robot.limits");
    assert_eq!(message, "missing field `limits`");
    let text = remove_tables(&good(), "cell");
    let (key, _, _) = parse_failure(&fail(&text));
    assert_eq!(key, "cell");
}

#[test]
fn nan_is_rejected_with_its_index() {
    let text = set(
        &good(),
        "profiles.table1.abf_ntsmc",
        "h",
        "[45.0, nan, 50.0]",
    );
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(key, "profiles.table1.abf_ntsmc.h[1]");
    assert_eq!(value, "nan");
    assert_eq!(allowed, "h >= 0 and finite");
}

#[test]
fn inf_is_rejected() {
    let text = set(&good(), "cell", "torque_limit_nm", "inf");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(key, "cell.torque_limit_nm");
    assert_eq!(value, "inf");
    assert_eq!(allowed, "torque_limit_nm > 0 and finite");
    // Also where only finiteness is required.
    let text = set(
        &good(),
        "trajectories.circle",
        "centre_m",
        "[0.0, -inf, -1.0]",
    );
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("trajectories.circle.centre_m[1]", "-inf")
    );
    assert_eq!(allowed, "centre_m finite");
}

#[test]
fn omega1_outside_one_two_is_rejected() {
    for bad in ["1.0", "2.0", "0.5"] {
        let text = set(&good(), "profiles.recommended.instsmc", "omega1", bad);
        let (key, value, allowed) = invalid(&fail(&text));
        assert_eq!(key, "profiles.recommended.instsmc.omega1");
        assert_eq!(value, bad.trim_end_matches(".0"));
        assert_eq!(allowed, "1 < omega1 < 2");
    }
}

#[test]
fn alpha_outside_zero_one_is_rejected() {
    let text = set(&good(), "profiles.table1.abf_ntsmc", "alpha", "1.0");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("profiles.table1.abf_ntsmc.alpha", "1")
    );
    assert_eq!(allowed, "0 < alpha < 1");
}

#[test]
fn fractional_orders_and_exponents_are_checked() {
    let cases = [
        (
            "profiles.table1.fopid",
            "integral_order",
            "2.0",
            "0 < integral_order < 2",
        ),
        (
            "profiles.table1.fopid",
            "derivative_order",
            "0.0",
            "0 < derivative_order < 2",
        ),
        (
            "profiles.table1.abf_ntsmc",
            "gamma_over_beta",
            "2.5",
            "1 < gamma_over_beta < 2",
        ),
        ("profiles.table1.abf_ntsmc", "mu", "-0.1", "0 < mu < 1"),
    ];
    for (table, field, value, range) in cases {
        let (key, _, allowed) = invalid(&fail(&set(&good(), table, field, value)));
        assert_eq!(key, format!("{table}.{field}"));
        assert_eq!(allowed, range);
    }
}

#[test]
fn negative_length_is_rejected() {
    let text = set(&good(), "robot.geometry", "upper_arm_m", "-0.42");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("robot.geometry.upper_arm_m", "-0.42")
    );
    assert_eq!(allowed, "upper_arm_m > 0 and finite");
}

#[test]
fn forearm_shorter_than_the_radial_gap_is_rejected() {
    let text = set(&good(), "robot.geometry", "forearm_m", "0.2");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("robot.geometry.forearm_m", "0.2")
    );
    assert_eq!(
        allowed,
        "forearm_m > |base_radius_m - platform_radius_m| (0.205)"
    );
}

#[test]
fn geometry_that_does_not_close_is_rejected() {
    // A 1 cm upper arm cannot bring the platform to (0, 0, -l).
    let text = set(&good(), "robot.geometry", "upper_arm_m", "0.01");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(key, "robot.geometry");
    assert!(value.contains("upper_arm_m = 0.01"), "{value}");
    assert!(
        allowed.contains("(0, 0, -forearm_m)") && allowed.contains("out of reach"),
        "{allowed}"
    );
}

#[test]
fn mass_ranges_are_checked() {
    let (key, _, allowed) = invalid(&fail(&set(
        &good(),
        "robot.mass",
        "forearm_elbow_share",
        "1.5",
    )));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        (
            "robot.mass.forearm_elbow_share",
            "0 <= forearm_elbow_share <= 1"
        )
    );
    let (key, _, allowed) = invalid(&fail(&set(&good(), "robot.mass", "plate_mass_kg", "0.0")));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("robot.mass.plate_mass_kg", "plate_mass_kg > 0 and finite")
    );
    let (key, _, allowed) = invalid(&fail(&set(&good(), "robot.mass", "gear_ratio", "0")));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("robot.mass.gear_ratio", "gear_ratio > 0 and finite")
    );
    let (key, _, allowed) = invalid(&fail(&set(&good(), "robot.mass", "elbow_mass_kg", "-0.1")));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("robot.mass.elbow_mass_kg", "elbow_mass_kg >= 0 and finite")
    );
}

#[test]
fn initial_estimate_above_the_bound_is_rejected() {
    let text = set(&good(), "profiles.table1.abf_ntsmc", "b0_initial", "60.0");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("profiles.table1.abf_ntsmc.b0_initial", "60")
    );
    assert_eq!(allowed, "0 <= b0_initial <= b_max (50)");
    let text = set(
        &good(),
        "profiles.recommended.abf_ntsmc",
        "b1_initial",
        "25.0",
    );
    let (key, _, allowed) = invalid(&fail(&text));
    assert_eq!(key, "profiles.recommended.abf_ntsmc.b1_initial");
    assert_eq!(allowed, "0 <= b1_initial <= b_max (20)");
}

#[test]
fn zero_or_long_period_is_rejected() {
    for bad in ["0.0", "0.000001", "0.02", "-0.0005"] {
        let text = set(&good(), "cell", "control_period_s", bad);
        let (key, _, allowed) = invalid(&fail(&text));
        assert_eq!(key, "cell.control_period_s");
        assert_eq!(allowed, "0.00001 <= control_period_s <= 0.01");
    }
}

#[test]
fn bad_cell_name_is_rejected() {
    let text = set(&good(), "cell", "name", "\"cell 0/a\"");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("cell.name", "\"cell 0/a\"")
    );
    assert!(allowed.contains("a-z 0-9 _ -"), "{allowed}");
}

#[test]
fn runtime_sections_are_checked() {
    let cases = [
        ("ipc", "root_path", "\"relative/\"", "ipc.root_path"),
        ("ipc", "prefix", "\"has space\"", "ipc.prefix"),
        (
            "ipc",
            "cycle_creation_timeout_ms",
            "0",
            "ipc.cycle_creation_timeout_ms",
        ),
        (
            "ipc",
            "cycle_creation_timeout_ms",
            "1001",
            "ipc.cycle_creation_timeout_ms",
        ),
        (
            "controller",
            "fifo_priority",
            "0",
            "controller.fifo_priority",
        ),
        (
            "controller",
            "stale_state_timeout_s",
            "nan",
            "controller.stale_state_timeout_s",
        ),
        ("io", "watchdog_s", "-1.0", "io.watchdog_s"),
        (
            "controller",
            "spin_lead_us",
            "200000",
            "controller.spin_lead_us",
        ),
        (
            "planner",
            "lookahead_cycles",
            "0",
            "planner.lookahead_cycles",
        ),
    ];
    for (section, name, value, want_key) in cases {
        let text = set(&good(), section, name, value);
        let (key, got, _allowed) = invalid(&fail(&text));
        assert_eq!(key, want_key, "{section}.{name} = {value}");
        assert!(!got.is_empty());
    }
    let long_root = format!("\"/tmp/{}/\"", "x".repeat(60));
    let text = set(&good(), "ipc", "root_path", &long_root);
    let (key, _, allowed) = invalid(&fail(&text));
    assert_eq!(key, "ipc.root_path");
    assert!(allowed.contains("62 bytes"), "{allowed}");
}

#[test]
fn logger_section_is_checked() {
    let cases = [
        (
            "directory",
            "\"\"",
            "logger.directory",
            "\"\"",
            "a non-empty directory path",
        ),
        (
            "rotate_size_mib",
            "2000000",
            "logger.rotate_size_mib",
            "2000000",
            "rotate_size_mib = 0 (off) or 1 <= rotate_size_mib <= 1048576",
        ),
        (
            "rotate_interval_s",
            "0.5",
            "logger.rotate_interval_s",
            "0.5",
            "rotate_interval_s = 0 (off) or 1 <= rotate_interval_s <= 604800",
        ),
        (
            "rotate_interval_s",
            "nan",
            "logger.rotate_interval_s",
            "nan",
            "rotate_interval_s = 0 (off) or 1 <= rotate_interval_s <= 604800",
        ),
        (
            "chunk_size_kib",
            "8",
            "logger.chunk_size_kib",
            "8",
            "16 <= chunk_size_kib <= 65536",
        ),
        (
            "flush_interval_s",
            "0.01",
            "logger.flush_interval_s",
            "0.01",
            "0.05 <= flush_interval_s <= 60",
        ),
    ];
    for (name, value, want_key, want_value, want_allowed) in cases {
        let text = set(&good(), "logger", name, value);
        let (key, got, allowed) = invalid(&fail(&text));
        assert_eq!(
            (key.as_str(), got.as_str(), allowed.as_str()),
            (want_key, want_value, want_allowed),
            "logger.{name} = {value}"
        );
    }
    // Off and the ends of the ranges are accepted.
    let text = set(&good(), "logger", "rotate_size_mib", "1");
    let text = set(&text, "logger", "rotate_interval_s", "604800.0");
    let text = set(&text, "logger", "chunk_size_kib", "16");
    let c = load(&text).unwrap();
    assert_eq!(c.runtime.logger.rotate_size_mib, 1);
    assert_eq!(c.runtime.logger.rotate_interval_s, 604800.0);
}

/// Keys set, then the key, value and allowed range of the error.
type Case<'a> = (&'a [(&'a str, &'a str)], &'a str, &'a str, &'a str);

#[test]
fn logger_retention_and_guard_are_checked() {
    let cases: [Case; 6] = [
        (
            &[("max_total_mib", "1")],
            "logger.max_total_mib",
            "1",
            "max_total_mib = 0 (unbounded) or 2 <= max_total_mib <= 16777216",
        ),
        (
            &[("max_total_mib", "100")],
            "logger.rotate_size_mib",
            "0",
            "1 <= rotate_size_mib <= max_total_mib / 2 = 50 (with logger.max_total_mib = 100, \
             the open file counts too)",
        ),
        (
            &[("max_total_mib", "100"), ("rotate_size_mib", "51")],
            "logger.rotate_size_mib",
            "51",
            "1 <= rotate_size_mib <= max_total_mib / 2 = 50 (with logger.max_total_mib = 100, \
             the open file counts too)",
        ),
        (
            &[("max_age_h", "0.0001")],
            "logger.max_age_h",
            "0.0001",
            "max_age_h = 0 (off) or 0.001 <= max_age_h <= 87600",
        ),
        (
            &[("max_age_h", "1.0"), ("rotate_interval_s", "7200.0")],
            "logger.rotate_interval_s",
            "7200",
            "0 < rotate_interval_s <= max_age_h × 3600 = 3600 (with logger.max_age_h = 1, a file \
             must close to grow old)",
        ),
        (
            &[("min_free_mib", "2000000")],
            "logger.min_free_mib",
            "2000000",
            "min_free_mib = 0 (off) or 1 <= min_free_mib <= 1048576",
        ),
    ];
    for (keys, want_key, want_value, want_allowed) in cases {
        let mut text = good();
        for (name, value) in keys {
            text = set(&text, "logger", name, value);
        }
        let (key, got, allowed) = invalid(&fail(&text));
        assert_eq!(
            (key.as_str(), got.as_str(), allowed.as_str()),
            (want_key, want_value, want_allowed),
            "{keys:?}"
        );
    }
    let text = set(&good(), "logger", "max_total_mib", "100");
    let text = set(&text, "logger", "rotate_size_mib", "50");
    let text = set(&text, "logger", "max_age_h", "1.0");
    let text = set(&text, "logger", "rotate_interval_s", "3600.0");
    let text = set(&text, "logger", "min_free_mib", "0");
    let l = load(&text).unwrap().runtime.logger;
    assert_eq!(
        (l.max_total_mib, l.max_age_h, l.min_free_mib),
        (100, 1.0, 0)
    );
}

#[test]
fn logger_flight_recorder_keys_are_checked() {
    let cases: [(&str, &str, &str, &str, &str, &str); 4] = [
        (
            "logger",
            "flight_seconds",
            "0.05",
            "logger.flight_seconds",
            "0.05",
            "0.1 <= flight_seconds <= 300",
        ),
        (
            "logger",
            "flight_seconds",
            "301.0",
            "logger.flight_seconds",
            "301",
            "0.1 <= flight_seconds <= 300",
        ),
        (
            "logger.decimation",
            "\"io/state\"",
            "0",
            "logger.decimation.\"io/state\"",
            "0",
            "1 <= decimation <= 100000",
        ),
        (
            "logger.decimation",
            "\"ctrl/status\"",
            "100001",
            "logger.decimation.\"ctrl/status\"",
            "100001",
            "1 <= decimation <= 100000",
        ),
    ];
    for (table, name, value, want_key, want_value, want_allowed) in cases {
        let text = set(&good(), table, name, value);
        let (key, got, allowed) = invalid(&fail(&text));
        assert_eq!(
            (key.as_str(), got.as_str(), allowed.as_str()),
            (want_key, want_value, want_allowed),
            "[{table}] {name} = {value}"
        );
    }
    let text = insert(&good(), "logger.decimation", "\"log/status\" = 1");
    let (key, _, allowed) = invalid(&fail(&text));
    assert_eq!(key, "logger.decimation.\"log/status\"");
    assert!(allowed.starts_with("a service among io/state"), "{allowed}");
    let text = set(&good(), "logger", "mode", "\"black-box\"");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "logger.mode");
    assert!(
        message.contains("continuous") && message.contains("flight"),
        "{message}"
    );
    let text = set(&good(), "logger", "mode", "\"flight\"");
    let text = set(&text, "logger", "flight_seconds", "0.5");
    let l = load(&text).unwrap().runtime.logger;
    assert_eq!(l.mode, delta_config::LoggerMode::Flight);
    assert_eq!(l.flight_seconds, 0.5);
    assert_eq!(l.decimation["io/state"], 20);
}

#[test]
fn logger_compression_names_the_choices() {
    let text = set(&good(), "logger", "compression", "\"lz77\"");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "logger.compression");
    assert!(
        message.contains("lz77") && message.contains("zstd") && message.contains("none"),
        "{message}"
    );
}

#[test]
fn logger_poll_interval_is_bounded_by_the_control_period() {
    // 2 kHz: a subscriber's 256 samples last 128 ms; the 20 ms ceiling applies.
    let (key, value, allowed) = invalid(&fail(&set(&good(), "logger", "poll_interval_s", "0.05")));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("logger.poll_interval_s", "0.05")
    );
    assert!(
        allowed.starts_with("0.0002 <= poll_interval_s <= 0.02 "),
        "{allowed}"
    );
    // 100 kHz: 256 samples last 2.56 ms, so 1 ms is too slow a drain.
    let text = set(&good(), "cell", "control_period_s", "1e-5");
    match load(&text) {
        Err(ConfigError::Invalid { key, allowed, .. }) if key == "logger.poll_interval_s" => {
            assert!(allowed.contains("<= 0.00064"), "{allowed}");
            assert!(
                allowed.contains("cell.control_period_s = 0.00001"),
                "{allowed}"
            );
        }
        other => panic!("expected logger.poll_interval_s to be refused, got {other:?}"),
    }
}

#[test]
fn joint_limits_must_be_ordered() {
    let text = set(&good(), "robot.limits", "joint_max_rad", "-0.7");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("robot.limits.joint_max_rad", "-0.7")
    );
    assert_eq!(
        allowed,
        "joint_min_rad (-0.6) < joint_max_rad <= 3.141592653589793"
    );
}

#[test]
fn thresholds_are_checked() {
    let (key, _, allowed) = invalid(&fail(&set(&good(), "robot.limits", "min_mu_ii", "1.0")));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("robot.limits.min_mu_ii", "0 < min_mu_ii < 1")
    );
    let (key, _, allowed) = invalid(&fail(&set(&good(), "robot.limits", "max_cond_j", "0.5")));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("robot.limits.max_cond_j", "max_cond_j > 1 and finite")
    );
}

#[test]
fn transport_delay_too_long_is_rejected() {
    let text = set(&good(), "scenarios.robust", "transport_delay_samples", "16");
    let (key, value, allowed) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("scenarios.robust.transport_delay_samples", "16")
    );
    assert_eq!(allowed, "0 <= transport_delay_samples <= 15");
    // 15 is the longest the plant models.
    load(&set(
        &good(),
        "scenarios.robust",
        "transport_delay_samples",
        "15",
    ))
    .unwrap();
}

#[test]
fn plant_knobs_are_checked() {
    let (key, _, allowed) = invalid(&fail(&set(
        &good(),
        "scenarios.paper",
        "coulomb_smoothing_radps",
        "0.0",
    )));
    assert_eq!(key, "scenarios.paper.coulomb_smoothing_radps");
    assert_eq!(allowed, "coulomb_smoothing_radps > 0 and finite");
    let (key, _, _) = invalid(&fail(&set(
        &good(),
        "scenarios.robust",
        "viscous_friction_nms_per_rad",
        "-2.0",
    )));
    assert_eq!(key, "scenarios.robust.viscous_friction_nms_per_rad");
    let (key, value, allowed) = invalid(&fail(&set(
        &good(),
        "scenarios.paper",
        "initial_offset_rad",
        "[0.0, 0.0, 0.3]",
    )));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("scenarios.paper.initial_offset_rad[2]", "0.3")
    );
    assert_eq!(allowed, "-0.25 <= initial_offset_rad <= 0.25");
}

#[test]
fn the_collision_observer_is_checked() {
    let (key, value, allowed) = invalid(&fail(&set(
        &good(),
        "controller.collision",
        "observer_gain_per_s",
        "1001.0",
    )));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("controller.collision.observer_gain_per_s", "1001")
    );
    assert_eq!(allowed, "1 <= observer_gain_per_s <= 1000");
    // At 1 kHz the gain may be at most 0.5 / 0.001 s = 500/s: above, the observer would jump.
    let slow = set(&good(), "cell", "control_period_s", "0.001");
    let (key, _, allowed) = invalid(&fail(&set(
        &slow,
        "controller.collision",
        "observer_gain_per_s",
        "600.0",
    )));
    assert_eq!(key, "controller.collision.observer_gain_per_s");
    assert!(
        allowed.contains("observer_gain_per_s <= 500 at 0.001 s"),
        "{allowed}"
    );
    let (key, value, allowed) = invalid(&fail(&set(
        &good(),
        "controller.collision",
        "threshold_nm",
        "[5.0, 0.0, 5.0]",
    )));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("controller.collision.threshold_nm[1]", "0")
    );
    assert_eq!(allowed, "0 < threshold_nm < 100");
}

#[test]
fn collision_knobs_are_checked() {
    let (key, value, allowed) = invalid(&fail(&set(
        &good(),
        "scenarios.paper",
        "collision_force_n",
        "[0.0, 2e4, 0.0]",
    )));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("scenarios.paper.collision_force_n[1]", "20000")
    );
    assert_eq!(allowed, "-10000 <= collision_force_n <= 10000");
    let (key, _, allowed) = invalid(&fail(&set(
        &good(),
        "scenarios.robust",
        "collision_duration_s",
        "-0.1",
    )));
    assert_eq!(key, "scenarios.robust.collision_duration_s");
    assert!(
        allowed.starts_with("collision_duration_s >= 0"),
        "{allowed}"
    );
    let (key, _, _) = invalid(&fail(&set(
        &good(),
        "scenarios.paper",
        "collision_time_s",
        "nan",
    )));
    assert_eq!(key, "scenarios.paper.collision_time_s");
    let (key, value, allowed) = invalid(&fail(&insert(
        &good(),
        "scenarios.paper",
        "collision_zone_m = [[-0.1, -0.1, -0.9], [0.1, 0.1, -1.1]]",
    )));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("scenarios.paper.collision_zone_m[1][2]", "-1.1")
    );
    assert_eq!(
        allowed,
        "collision_zone_m[1][2] > collision_zone_m[0][2] (-0.9)"
    );
    // The three knobs are optional: a scenario without them has no collision.
    let c = load(&remove(
        &remove(
            &remove(&good(), "scenarios.paper", "collision_time_s"),
            "scenarios.paper",
            "collision_force_n",
        ),
        "scenarios.paper",
        "collision_duration_s",
    ))
    .unwrap();
    assert!(!c.scenario("paper").unwrap().collision_window(0.0));
}

#[test]
fn gains_are_checked() {
    let (key, value, allowed) = invalid(&fail(&set(
        &good(),
        "profiles.table1.pid",
        "kp",
        "[400.0, 400.0, -1.0]",
    )));
    assert_eq!(
        (key.as_str(), value.as_str(), allowed.as_str()),
        ("profiles.table1.pid.kp[2]", "-1", "kp >= 0 and finite")
    );
    let (key, _, allowed) = invalid(&fail(&set(
        &good(),
        "profiles.table1.instsmc",
        "c",
        "[15.0, 0.0, 15.0]",
    )));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("profiles.table1.instsmc.c[1]", "c > 0 and finite")
    );
    let (key, value, allowed) = invalid(&fail(&set(
        &good(),
        "profiles.table1.fopid",
        "memory_samples",
        "0",
    )));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("profiles.table1.fopid.memory_samples", "0")
    );
    assert_eq!(allowed, "1 <= memory_samples <= 100000");
    let (key, _, _) = invalid(&fail(&set(
        &good(),
        "profiles.recommended.abf_ntsmc",
        "memory_samples",
        "100001",
    )));
    assert_eq!(key, "profiles.recommended.abf_ntsmc.memory_samples");
    let (key, _, _) = invalid(&fail(&set(
        &good(),
        "profiles.recommended.abf_ntsmc",
        "b_max",
        "0.0",
    )));
    assert_eq!(key, "profiles.recommended.abf_ntsmc.b_max");
}

#[test]
fn unreachable_trajectory_is_rejected() {
    let text = set(
        &good(),
        "trajectories.door",
        "start_m",
        "[-0.15, -0.05, -2.0]",
    );
    let e = fail(&text);
    match &e {
        ConfigError::Workspace { file, key, source } => {
            assert_eq!(file, Path::new(ORIGIN));
            assert_eq!(key, "trajectories.door");
            assert!(
                matches!(source, delta_trajectory::WorkspaceError::Breach { t, .. } if *t == 0.0),
                "{source}"
            );
        }
        other => panic!("expected a workspace error, got {other:?}"),
    }
    let shown = e.to_string();
    let want =
        "config/delta-rt.toml: trajectories.door: trajectory leaves the workspace at t = 0.0000 s";
    assert!(shown.starts_with(want), "{shown}");
    assert!(shown.contains("out of reach"), "{shown}");
}

#[test]
fn trajectory_outside_the_joint_limits_is_rejected() {
    // The reference paths reach θ = 0.558 rad (CONTROL.md §2.6); a 0.5 rad limit must catch them.
    let text = set(&good(), "robot.limits", "joint_max_rad", "0.5");
    let e = fail(&text);
    let ConfigError::Workspace { key, .. } = &e else {
        panic!("expected a workspace error, got {e:?}")
    };
    assert!(
        key == "trajectories.circle" || key == "trajectories.door",
        "{key}"
    );
    assert!(e.to_string().contains("outside [-0.6, 0.5] rad"), "{e}");
}

#[test]
fn too_fast_circle_breaches_the_rate_limit() {
    let text = set(&good(), "trajectories.circle", "rate_radps", "60.0");
    let e = fail(&text);
    let ConfigError::Workspace { key, .. } = &e else {
        panic!("expected a workspace error, got {e:?}")
    };
    assert_eq!(key, "trajectories.circle");
    assert!(e.to_string().contains("rad/s exceeds"), "{e}");
}

#[test]
fn trajectory_fields_are_checked() {
    let (key, _, allowed) = invalid(&fail(&set(&good(), "trajectories.door", "move_s", "0.0")));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("trajectories.door.move_s", "0 < move_s <= 60")
    );
    let (key, _, allowed) = invalid(&fail(&set(
        &good(),
        "trajectories.circle",
        "rate_radps",
        "0.0",
    )));
    assert_eq!(
        (key.as_str(), allowed.as_str()),
        ("trajectories.circle.rate_radps", "0.1 <= rate_radps <= 100")
    );
    let (key, _, _) = invalid(&fail(&set(
        &good(),
        "trajectories.circle",
        "radius_m",
        "-0.15",
    )));
    assert_eq!(key, "trajectories.circle.radius_m");
}

#[test]
fn missing_required_profile_is_rejected() {
    let text = remove_tables(&good(), "profiles.recommended");
    let e = fail(&text);
    match &e {
        ConfigError::Missing { key, .. } => assert_eq!(key, "profiles.recommended"),
        other => panic!("expected a missing-entry error, got {other:?}"),
    }
    assert_eq!(
        e.to_string(),
        "config/delta-rt.toml: profiles.recommended is missing: the configuration must define \
         [profiles.table1] and [profiles.recommended]"
    );
}

#[test]
fn missing_required_scenario_and_trajectory_are_rejected() {
    let e = fail(&remove_tables(&good(), "scenarios.paper"));
    assert!(
        matches!(&e, ConfigError::Missing { key, .. } if key == "scenarios.paper"),
        "{e:?}"
    );
    let e = fail(&remove_tables(&good(), "trajectories.circle"));
    assert!(
        matches!(&e, ConfigError::Missing { key, .. } if key == "trajectories.circle"),
        "{e:?}"
    );
}

#[test]
fn no_trajectories_at_all_is_rejected() {
    let text = remove_tables(&good(), "trajectories");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "trajectories");
    assert_eq!(message, "missing field `trajectories`");
}

#[test]
fn trajectory_without_kind_is_rejected() {
    let text = remove(&good(), "trajectories.circle", "kind");
    let (key, message, at) = parse_failure(&fail(&text));
    assert_eq!(key, "trajectories.circle.kind");
    assert!(
        message.contains("missing field `kind`") && message.contains("\"door\" or \"circle\""),
        "{message}"
    );
    assert_eq!(at.unwrap().line, line_of(&text, "[trajectories.circle]"));
}

#[test]
fn trajectory_with_unknown_kind_is_rejected() {
    let text = set(&good(), "trajectories.circle", "kind", "\"square\"");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "trajectories.circle.kind");
    assert!(
        message.contains("unknown trajectory kind `square`"),
        "{message}"
    );
    let text = set(&good(), "trajectories.circle", "kind", "3");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "trajectories.circle.kind");
    assert!(message.contains("invalid type: integer"), "{message}");
}

#[test]
fn trajectory_kind_mismatching_its_keys_is_rejected() {
    // A door table declared as a circle: the first door key is unknown to a circle.
    let text = set(&good(), "trajectories.door", "kind", "\"circle\"");
    let (key, message, _) = parse_failure(&fail(&text));
    assert!(key.starts_with("trajectories.door."), "{key}");
    assert!(message.contains("unknown field"), "{message}");
}

#[test]
fn trajectory_that_is_not_a_table_is_rejected() {
    let text = format!("{}\n[trajectories]\nline = 3\n", good());
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "trajectories.line");
    assert!(message.contains("invalid type: integer"), "{message}");
}

#[test]
fn syntax_error_has_a_location() {
    let text = set(&good(), "profiles.table1.instsmc", "omega1", "= 2");
    let e = fail(&text);
    let ConfigError::Parse { location, key, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(key.as_deref(), Some("profiles.table1.instsmc.omega1"));
    let line = line_of(&text, "omega1 = = 2");
    assert_eq!(location.unwrap().line, line);
    assert!(
        e.to_string()
            .starts_with(&format!("config/delta-rt.toml:{line}:")),
        "{e}"
    );
}

#[test]
fn a_missing_value_names_its_line_column_key_and_shows_the_line() {
    let good = good();
    let shipped = good
        .lines()
        .find(|l| l.starts_with("control_period_s ="))
        .expect("the shipped config sets control_period_s");
    let text = good.replacen(shipped, "control_period_s = ", 1);
    let line = line_of(&text, "control_period_s = ");
    let e = fail(&text);
    assert_eq!(
        e.to_string(),
        format!(
            "config/delta-rt.toml:{line}:20: cell.control_period_s: string values must be \
             quoted, expected literal string (line {line}: \"control_period_s = \")"
        )
    );
}

#[test]
fn user_entries_are_accepted_and_validated() {
    let text = copy_tables(&good(), "profiles.recommended", "profiles.fast");
    let text = copy_tables(&text, "scenarios.robust", "scenarios.heavy");
    let text = copy_tables(&text, "trajectories.circle", "trajectories.small-circle");
    let text = set(&text, "trajectories.small-circle", "radius_m", "0.05");
    let c = load(&text).unwrap();
    assert_eq!(
        c.profile("fast").unwrap(),
        c.profile("recommended").unwrap()
    );
    assert_eq!(c.scenario("heavy").unwrap(), c.scenario("robust").unwrap());
    assert!(c.trajectory("small-circle").is_ok());

    // A user entry whose name needs quoting is named quoted in errors.
    let text = copy_tables(&good(), "profiles.recommended", "profiles.\"my gains\"");
    let text = set(
        &text,
        "profiles.\"my gains\".pid",
        "kd",
        "[150.0, 150.0, nan]",
    );
    let (key, value, _) = invalid(&fail(&text));
    assert_eq!(
        (key.as_str(), value.as_str()),
        ("profiles.\"my gains\".pid.kd[2]", "nan")
    );
}

#[test]
fn integers_are_accepted_where_floats_are_expected() {
    let text = set(&good(), "cell", "torque_limit_nm", "100");
    assert_eq!(load(&text).unwrap().cell.torque_limit_nm, 100.0);
}

#[test]
fn unknown_key_in_a_runtime_section_is_rejected() {
    // [controller] flattens its placement keys; serde must still refuse a stray key there.
    let text = good().replace("wake = \"event\"", "wake = \"event\"\nbogus_key = 1");
    let msg = fail(&text).to_string();
    assert!(
        msg.contains("controller") && msg.contains("bogus_key"),
        "{msg}"
    );
    let text = good().replace("wake = \"event\"", "wake = \"sometimes\"");
    let msg = fail(&text).to_string();
    assert!(
        msg.contains("controller") && msg.contains("sometimes"),
        "{msg}"
    );
}

#[test]
fn planner_job_limits_are_checked() {
    let cases = [
        ("tcp_speed_mps", "0.0", "0 < tcp_speed_mps <= 20"),
        ("tcp_speed_mps", "25.0", "0 < tcp_speed_mps <= 20"),
        ("tcp_accel_mps2", "-1.0", "0 < tcp_accel_mps2 <= 1000"),
        ("tcp_jerk_mps3", "inf", "0 < tcp_jerk_mps3 <= 1000000"),
        ("torque_fraction", "1.5", "0 < torque_fraction <= 1"),
    ];
    for (name, value, want_allowed) in cases {
        let text = set(&good(), "planner", name, value);
        let (key, got, allowed) = invalid(&fail(&text));
        assert_eq!(key, format!("planner.{name}"), "{name} = {value}");
        assert_eq!(got, value.trim_end_matches(".0"), "{name} = {value}");
        assert_eq!(allowed, want_allowed);
    }
    let text = remove(&good(), "planner", "torque_fraction");
    let (key, message, _) = parse_failure(&fail(&text));
    assert_eq!(key, "planner.torque_fraction");
    assert!(
        message.contains("missing field `torque_fraction`"),
        "{message}"
    );
    let text = insert(&good(), "planner", "tcp_speed_typo = 1.0");
    let (_, message, _) = parse_failure(&fail(&text));
    assert!(
        message.contains("unknown field `tcp_speed_typo`"),
        "{message}"
    );
}
