//! `[[conveyors]]` and `[[cameras]]`: the belts that pass under the robot and the cameras that see
//! items on them, each with what a simulated cell needs to stand in for it (`[conveyors.sim]`, a
//! belt's speed profile; `[cameras.sim]`, the products a camera sees).
//!
//! Both are optional: a cell that only visits stations has none. The ranges are those of
//! `delta-conveyor`, which owns the belt, the speed profile and the camera model; this module
//! names the key of a breach.

use crate::error::ConfigError;
use crate::validate::toml_float;
use delta_conveyor::{
    Belt, BeltStop, CameraModel, DuplicateRule, LatchWindow, SpeedProfile, Variation,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Most conveyors of a cell: the belt counts each cycle's state carries.
pub const CONVEYORS_MAX: usize = delta_conveyor::CONVEYORS_MAX;
/// Most cameras of a cell.
pub const CAMERAS_MAX: usize = 16;
/// Longest conveyor or camera name [characters].
pub const CONVEYOR_NAME_MAX_LEN: usize = 64;

/// `[[conveyors]]`: one belt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConveyorSection {
    /// Unique in the cell: jobs and cameras name the belt by it.
    pub name: String,
    /// A point on the belt's surface, on its centre line, in the robot's base frame [m]: the
    /// origin of the belt's frame (along = 0).
    pub origin_m: [f64; 3],
    /// The direction of travel, horizontal, in the base frame (any length but zero).
    pub direction_xy: [f64; 2],
    /// Encoder counts per metre of belt travel; the count rises as the belt runs along
    /// `direction_xy`.
    pub counts_per_m: f64,
    /// Usable width, centred on the centre line [m].
    pub width_m: f64,
    /// The tallest item's top above the belt [m]: a detection above it is refused.
    pub item_height_max_m: f64,
    /// Two detections on this belt closer than this, carried to the same count, are one item [m].
    pub duplicate_tolerance_m: f64,
    /// How far the count latched with an image may be ahead of the newest count the cell read
    /// (the camera and the planner read the count from different samples) [m of travel].
    pub latch_ahead_m: f64,
    /// How far behind the newest count a latch may be before its detection is stale [m].
    pub latch_behind_m: f64,
    /// `[conveyors.sim]`: the belt of a simulated cell.
    #[serde(default)]
    pub sim: Option<BeltSimSection>,
}

/// How a simulated belt's speed varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VariationKind {
    Steady,
    Sine,
    RandomWalk,
}

/// `[conveyors.sim]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeltSimSection {
    /// Speed with no variation [m/s].
    pub nominal_mps: f64,
    /// Highest acceleration of the belt [m/s²].
    pub accel_mps2: f64,
    /// `steady`, `sine` or `random-walk` (seeded).
    pub variation: VariationKind,
    /// Largest deviation from the nominal speed, as a fraction of it.
    pub variation_fraction: f64,
    /// The sine's period, or the random walk's time constant [s].
    pub variation_period_s: f64,
    /// Scripted stops, in time order: `{ at_s = T, for_s = D }`.
    #[serde(default)]
    pub stops: Vec<StopEntry>,
}

/// One scripted stop of a simulated belt.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopEntry {
    pub at_s: f64,
    pub for_s: f64,
}

impl BeltSimSection {
    /// The speed profile `delta-conveyor` simulates.
    pub fn profile(&self) -> SpeedProfile {
        let (fraction, period) = (self.variation_fraction, self.variation_period_s);
        SpeedProfile {
            nominal_mps: self.nominal_mps,
            accel_mps2: self.accel_mps2,
            variation: match self.variation {
                VariationKind::Steady => Variation::Steady,
                VariationKind::Sine => Variation::Sine {
                    fraction,
                    period_s: period,
                },
                VariationKind::RandomWalk => Variation::RandomWalk {
                    fraction,
                    time_constant_s: period,
                },
            },
            stops: self
                .stops
                .iter()
                .map(|s| BeltStop {
                    at_s: s.at_s,
                    for_s: s.for_s,
                })
                .collect(),
        }
    }
}

impl ConveyorSection {
    /// The shipped `config/delta-rt.toml`'s belt: 0.4 m wide, running along +x under the robot
    /// 50 mm below the stations' height, at 0.5 m/s ±5 % when simulated.
    pub fn shipped() -> ConveyorSection {
        ConveyorSection {
            name: "infeed".into(),
            origin_m: [-0.6, 0.0, -1.05],
            direction_xy: [1.0, 0.0],
            counts_per_m: 100_000.0,
            width_m: 0.4,
            item_height_max_m: 0.2,
            duplicate_tolerance_m: 0.01,
            latch_ahead_m: 0.01,
            latch_behind_m: 2.0,
            sim: Some(BeltSimSection {
                nominal_mps: 0.5,
                accel_mps2: 2.0,
                variation: VariationKind::Sine,
                variation_fraction: 0.05,
                variation_period_s: 10.0,
                stops: Vec::new(),
            }),
        }
    }

    /// The belt, once validated (a configuration that loaded has a valid one).
    pub fn belt(&self) -> Result<Belt, delta_conveyor::BeltError> {
        Belt::new(
            self.origin_m,
            self.direction_xy,
            self.counts_per_m,
            self.width_m,
        )
    }

    /// The tracking buffer's duplicate rule for this belt.
    pub fn duplicate_rule(&self) -> DuplicateRule {
        DuplicateRule {
            tolerance_m: self.duplicate_tolerance_m,
        }
    }

    /// The tracking buffer's latch window for this belt.
    pub fn latch_window(&self) -> LatchWindow {
        LatchWindow {
            ahead_m: self.latch_ahead_m,
            behind_m: self.latch_behind_m,
        }
    }
}

/// `[[cameras]]`: one camera over a belt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Unique among the cameras of the cell.
    pub name: String,
    /// The `[[conveyors]]` name of the belt it sees.
    pub conveyor: String,
    /// The field of view along the belt, from and to [m of the belt frame].
    pub view_from_m: f64,
    pub view_to_m: f64,
    /// Belt travel between two images [m]; less than the view's length, so images overlap.
    pub trigger_every_m: f64,
    /// `[cameras.sim]`: the products a simulated camera sees.
    #[serde(default)]
    pub sim: Option<CameraSimSection>,
}

/// `[cameras.sim]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSimSection {
    /// Mean arrival rate [items/min].
    pub items_per_min: f64,
    /// Spread of arrival times about the regular spacing, as a fraction of it.
    pub spacing_jitter: f64,
    /// Products land within ±this of the belt's centre line [m].
    pub across_spread_m: f64,
    /// Height of the products' tops above the belt [m].
    pub item_height_m: f64,
    /// Probability that one sighting in one image is missed.
    pub miss_rate: f64,
    /// Standard deviation of a measured position [m].
    pub position_noise_m: f64,
}

impl CameraSection {
    /// The shipped `config/delta-rt.toml`'s camera: over the first 0.3 m of the belt, an image
    /// every 0.2 m, seeing 60 products a minute within ±0.1 m of the centre line.
    pub fn shipped() -> CameraSection {
        CameraSection {
            name: "cam1".into(),
            conveyor: "infeed".into(),
            view_from_m: 0.0,
            view_to_m: 0.3,
            trigger_every_m: 0.2,
            sim: Some(CameraSimSection {
                items_per_min: 60.0,
                spacing_jitter: 0.5,
                across_spread_m: 0.1,
                item_height_m: 0.03,
                miss_rate: 0.0,
                position_noise_m: 0.0005,
            }),
        }
    }

    /// The model `delta-conveyor`'s simulated camera runs, when the section has `[cameras.sim]`.
    pub fn model(&self) -> Option<CameraModel> {
        self.sim.map(|s| CameraModel {
            items_per_min: s.items_per_min,
            spacing_jitter: s.spacing_jitter,
            across_spread_m: s.across_spread_m,
            item_height_m: s.item_height_m,
            view_from_m: self.view_from_m,
            view_to_m: self.view_to_m,
            trigger_every_m: self.trigger_every_m,
            miss_rate: s.miss_rate,
            position_noise_m: s.position_noise_m,
        })
    }
}

fn invalid(file: &Path, key: String, value: String, allowed: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        key,
        value,
        allowed: allowed.into(),
    }
}

fn name_rule(file: &Path, key: String, name: &str) -> Result<(), ConfigError> {
    let ok = (1..=CONVEYOR_NAME_MAX_LEN).contains(&name.chars().count())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    match ok {
        true => Ok(()),
        false => Err(invalid(
            file,
            key,
            format!("{name:?}"),
            "1 to 64 characters of A-Z a-z 0-9 _ -",
        )),
    }
}

fn float_in(file: &Path, key: String, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        return Ok(());
    }
    let leaf = key.rsplit('.').next().unwrap_or(&key).to_owned();
    Err(invalid(
        file,
        key,
        toml_float(v),
        format!("{} <= {leaf} <= {}", toml_float(lo), toml_float(hi)),
    ))
}

/// Checks `[[conveyors]]` and `[[cameras]]`.
pub(crate) fn validate(
    conveyors: &[ConveyorSection],
    cameras: &[CameraSection],
    file: &Path,
) -> Result<(), ConfigError> {
    if conveyors.len() > CONVEYORS_MAX {
        return Err(invalid(
            file,
            "conveyors".into(),
            format!("{} entries", conveyors.len()),
            format!("at most {CONVEYORS_MAX} conveyors"),
        ));
    }
    for (i, c) in conveyors.iter().enumerate() {
        let key = |leaf: &str| format!("conveyors[{i}].{leaf}");
        name_rule(file, key("name"), &c.name)?;
        if conveyors[..i].iter().any(|o| o.name == c.name) {
            return Err(invalid(
                file,
                key("name"),
                format!("{:?}", c.name),
                "a name no other conveyor has",
            ));
        }
        if let Err(e) = c.belt() {
            return Err(invalid(file, key(e.field), e.value, e.allowed));
        }
        float_in(
            file,
            key("item_height_max_m"),
            c.item_height_max_m,
            0.0,
            1.0,
        )?;
        float_in(
            file,
            key("duplicate_tolerance_m"),
            c.duplicate_tolerance_m,
            0.0,
            0.5,
        )?;
        float_in(file, key("latch_ahead_m"), c.latch_ahead_m, 0.0, 1.0)?;
        float_in(file, key("latch_behind_m"), c.latch_behind_m, 0.01, 100.0)?;
        if let Some(sim) = &c.sim
            && let Err(e) = sim.profile().validate()
        {
            // The profile's own field names, under the keys this file writes them with.
            let leaf = match e.field.as_str() {
                "variation.fraction" => "variation_fraction".to_owned(),
                "variation.period_s" | "variation.time_constant_s" => {
                    "variation_period_s".to_owned()
                }
                other => other.to_owned(),
            };
            return Err(invalid(
                file,
                key(&format!("sim.{leaf}")),
                e.value,
                e.allowed,
            ));
        }
    }
    if cameras.len() > CAMERAS_MAX {
        return Err(invalid(
            file,
            "cameras".into(),
            format!("{} entries", cameras.len()),
            format!("at most {CAMERAS_MAX} cameras"),
        ));
    }
    for (i, cam) in cameras.iter().enumerate() {
        let key = |leaf: &str| format!("cameras[{i}].{leaf}");
        name_rule(file, key("name"), &cam.name)?;
        if cameras[..i].iter().any(|o| o.name == cam.name) {
            return Err(invalid(
                file,
                key("name"),
                format!("{:?}", cam.name),
                "a name no other camera has",
            ));
        }
        if !conveyors.iter().any(|c| c.name == cam.conveyor) {
            let names: Vec<&str> = conveyors.iter().map(|c| c.name.as_str()).collect();
            return Err(invalid(
                file,
                key("conveyor"),
                format!("{:?}", cam.conveyor),
                format!("the name of one of the [[conveyors]]: {names:?}"),
            ));
        }
        // The view and trigger rules are the camera model's; without a simulation the same
        // rules hold, checked on a model with neutral products.
        let model = cam.model().unwrap_or(CameraModel {
            items_per_min: 1.0,
            spacing_jitter: 0.0,
            across_spread_m: 0.0,
            item_height_m: 0.0,
            view_from_m: cam.view_from_m,
            view_to_m: cam.view_to_m,
            trigger_every_m: cam.trigger_every_m,
            miss_rate: 0.0,
            position_noise_m: 0.0,
        });
        if let Err(e) = model.validate() {
            let leaf = match e.field {
                "view_from_m" | "view_to_m" | "trigger_every_m" => e.field.to_owned(),
                other => format!("sim.{other}"),
            };
            return Err(invalid(file, key(&leaf), toml_float(e.value), e.allowed));
        }
    }
    Ok(())
}
