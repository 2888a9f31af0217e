//! `[[conveyors]]` and `[[cameras]]`: the shipped belt and camera, and each kind of defect named by
//! its key path, value and range.

use delta_config::{CellConfig, ConfigError, DEFAULT_RELATIVE_PATH, VariationKind};
use delta_conveyor::Variation;
use std::path::Path;

const ORIGIN: &str = "config/delta-rt.toml";

fn shipped_text() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(DEFAULT_RELATIVE_PATH);
    std::fs::read_to_string(path).unwrap()
}

/// The shipped file with the first line starting with `key =` after `[[section]]` replaced.
fn with(section: &str, key: &str, value: &str) -> String {
    let text = shipped_text();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header = format!("[[{section}]]");
    let start = lines
        .iter()
        .position(|l| l.trim_start().starts_with(&header))
        .unwrap_or_else(|| panic!("no {header}"));
    let i = (start + 1..lines.len())
        .find(|&i| lines[i].split('=').next().unwrap().trim() == key)
        .unwrap_or_else(|| panic!("no {key} after {header}"));
    lines[i] = format!("{key} = {value}");
    lines.join("\n") + "\n"
}

fn load(text: &str) -> Result<CellConfig, ConfigError> {
    CellConfig::from_toml_str(text, Path::new(ORIGIN))
}

fn refused(text: &str) -> (String, String, String) {
    match load(text) {
        Err(ConfigError::Invalid {
            key,
            value,
            allowed,
            ..
        }) => (key, value, allowed),
        other => panic!("expected an invalid value, got {other:?}"),
    }
}

#[test]
fn the_shipped_belt_and_camera_load_as_the_conveyor_crate_sees_them() {
    let c = load(&shipped_text()).unwrap();
    let (index, belt) = c.conveyor("infeed").unwrap();
    assert_eq!(index, 0);
    let b = belt.belt().unwrap();
    assert_eq!(b.counts_per_m(), 100_000.0);
    let sim = belt.sim.as_ref().unwrap();
    assert_eq!(sim.variation, VariationKind::Sine);
    assert_eq!(
        sim.profile().variation,
        Variation::Sine {
            fraction: 0.05,
            period_s: 10.0
        }
    );
    let model = c.cameras[0].model().unwrap();
    assert_eq!((model.items_per_min, model.across_spread_m), (60.0, 0.1));
    let e = c.conveyor("outfeed").unwrap_err().to_string();
    assert!(e.contains("outfeed") && e.contains("infeed"), "{e}");
}

#[test]
fn a_belt_without_conveyors_is_a_station_cell() {
    let text = shipped_text();
    let cut = text.find("# --- Conveyors and cameras").unwrap();
    // A drive that reads a belt encoder names a conveyor: without conveyors it reads none.
    let without = text[..cut].replacen("belt_encoder = \"infeed\"", "", 1);
    let e = load(&text[..cut]).unwrap_err().to_string();
    assert!(
        e.contains("ethercat.drives[0].belt_encoder = \"infeed\""),
        "{e}"
    );
    let c = load(&without).unwrap();
    assert!(c.conveyors.is_empty() && c.cameras.is_empty());
}

#[test]
fn each_defect_is_named_with_its_key_value_and_range() {
    let cases = [
        (
            with("conveyors", "counts_per_m", "0.5"),
            "conveyors[0].counts_per_m",
            "0.5",
            "1 <= counts_per_m <= 1e8",
        ),
        (
            with("conveyors", "direction_xy", "[0.0, 0.0]"),
            "conveyors[0].direction_xy",
            "[0.0, 0.0]",
            "a finite horizontal direction [x, y] that is not zero",
        ),
        (
            with("conveyors", "origin_m", "[-0.6, 0.0, 1000.0]"),
            "conveyors[0].origin_m[2]",
            "1000",
            "a finite number, |x| <= 100 m",
        ),
        (
            with("conveyors", "latch_behind_m", "0.0"),
            "conveyors[0].latch_behind_m",
            "0",
            "0.01 <= latch_behind_m <= 100",
        ),
        (
            with("conveyors", "variation_fraction", "0.9"),
            "conveyors[0].sim.variation_fraction",
            "0.9",
            "0 <= fraction <= 0.5",
        ),
        (
            with(
                "conveyors",
                "stops",
                "[{ at_s = 5.0, for_s = 2.0 }, { at_s = 6.0, for_s = 1.0 }]",
            ),
            "conveyors[0].sim.stops[1].at_s",
            "6",
            "finite, >= 0 and after the end of the stop before",
        ),
        (
            with("conveyors", "name", "\"in feed\""),
            "conveyors[0].name",
            "\"in feed\"",
            "1 to 64 characters of A-Z a-z 0-9 _ -",
        ),
        (
            with("cameras", "conveyor", "\"outfeed\""),
            "cameras[0].conveyor",
            "\"outfeed\"",
            "the name of one of the [[conveyors]]: [\"infeed\"]",
        ),
        (
            with("cameras", "trigger_every_m", "0.3"),
            "cameras[0].trigger_every_m",
            "0.3",
            "0 < trigger_every_m < the view's length (view_to_m - view_from_m)",
        ),
        (
            with("cameras", "miss_rate", "1.0"),
            "cameras[0].sim.miss_rate",
            "1",
            "0 <= miss_rate < 1",
        ),
    ];
    for (text, key, value, allowed) in cases {
        let (k, v, a) = refused(&text);
        assert_eq!((k.as_str(), v.as_str(), a.as_str()), (key, value, allowed));
    }
}

#[test]
fn two_conveyors_of_one_name_are_refused() {
    let text = shipped_text();
    let start = text.find("[[conveyors]]").unwrap();
    let end = text.find("[[cameras]]").unwrap();
    let twice = format!("{}{}{}", &text[..end], &text[start..end], &text[end..]);
    let (key, value, allowed) = refused(&twice);
    assert_eq!(key, "conveyors[1].name");
    assert_eq!(value, "\"infeed\"");
    assert_eq!(allowed, "a name no other conveyor has");
}
