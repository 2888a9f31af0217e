//! The vision input: what a real vision system puts on `delta/<cell>/vision/detections`
//! (`delta_fleet::vision_detections_key`), one JSON object per put, one detection per object:
//!
//! ```json
//! {"id": 17, "conveyor": "infeed", "camera": 0, "along_m": 0.412, "across_m": -0.031,
//!  "height_m": 0.025, "yaw_rad": 1.2, "latched_count": 123456}
//! ```
//!
//! | field | type | meaning |
//! | --- | --- | --- |
//! | `id` | integer, 0..2^64-1 | the vision system's identifier of the item |
//! | `conveyor` | string or integer | a `[[conveyors]]` name, or its index in that list |
//! | `camera` | integer, 0..65535 | the camera (the vision system's own number) |
//! | `along_m` | number | along the belt's frame, from its origin, when the image was taken (m) |
//! | `across_m` | number | across the belt from its centre line, positive to the left of travel (m) |
//! | `height_m` | number | the item's top above the belt surface (m) |
//! | `yaw_rad` | number, optional | orientation about the vertical (rad); absent: not measured |
//! | `latched_count` | integer, 0..2^32-1 | the conveyor's encoder count latched at the image's trigger |
//!
//! Every field but `yaw_rad` is required, and no other field is taken (a misspelt `yaw_rad`
//! would otherwise pass as "no orientation"). Numbers are finite: `null`, `NaN` and `Infinity`
//! are refused, and so is a place or angle outside the plausibility bounds of
//! `DetectedItem::validate`. A refused detection is counted by its [`Refusal`] and never reaches
//! the cell. Whether an item is on the belt, seen twice, or latched at a count the belt has not
//! reached is for the planner's tracking buffer to judge, not the bridge.

use delta_protocol::{DetectedItem, Header};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use thiserror::Error;

/// Why a detection was refused; `name` is its key in the bridge's summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refusal {
    /// Not a JSON object.
    NotJson,
    /// A required field is absent.
    MissingField,
    /// A field the schema does not have.
    UnknownField,
    /// A field of the wrong JSON type (a string for a number, a fraction for an integer).
    WrongType,
    /// `null`, `NaN` or an infinity where a number belongs.
    NotFinite,
    /// An integer outside its type, or a place or angle outside the plausibility bounds.
    OutOfRange,
    /// A conveyor name or index that the cell does not have.
    UnknownConveyor,
}

impl Refusal {
    pub const ALL: [Refusal; 7] = [
        Refusal::NotJson,
        Refusal::MissingField,
        Refusal::UnknownField,
        Refusal::WrongType,
        Refusal::NotFinite,
        Refusal::OutOfRange,
        Refusal::UnknownConveyor,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Refusal::NotJson => "not_json",
            Refusal::MissingField => "missing_field",
            Refusal::UnknownField => "unknown_field",
            Refusal::WrongType => "wrong_type",
            Refusal::NotFinite => "not_finite",
            Refusal::OutOfRange => "out_of_range",
            Refusal::UnknownConveyor => "unknown_conveyor",
        }
    }
}

/// A refused detection: why, the field, the value as received, and what is allowed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{}: {field} = {value}: allowed {allowed}", .reason.name())]
pub struct Refused {
    pub reason: Refusal,
    pub field: String,
    pub value: String,
    pub allowed: String,
}

fn refused(reason: Refusal, field: &str, value: impl Into<String>, allowed: &str) -> Refused {
    Refused {
        reason,
        field: field.to_string(),
        value: value.into(),
        allowed: allowed.to_string(),
    }
}

/// One accepted detection, with its conveyor resolved to an index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    pub id: u64,
    pub conveyor: u16,
    pub camera: u16,
    pub along_m: f64,
    pub across_m: f64,
    pub height_m: f64,
    pub yaw_rad: Option<f64>,
    pub latched_count: u32,
}

impl Detection {
    /// The sample published on `vision/items`.
    pub fn item(&self, header: Header) -> DetectedItem {
        DetectedItem {
            header,
            id: self.id,
            along_m: self.along_m,
            across_m: self.across_m,
            height_m: self.height_m,
            yaw_rad: self.yaw_rad.unwrap_or(0.0),
            latched_count: self.latched_count,
            conveyor: self.conveyor,
            camera: self.camera,
            has_yaw: u8::from(self.yaw_rad.is_some()),
            reserved: [0; 7],
        }
    }
}

const FIELDS: [&str; 8] = [
    "id",
    "conveyor",
    "camera",
    "along_m",
    "across_m",
    "height_m",
    "yaw_rad",
    "latched_count",
];

/// What a bare `NaN`, `Infinity` or `-Infinity` (not JSON, but what many JSON writers emit for
/// a float that is not finite) becomes, so that the refusal names the field and says `not_finite`
/// rather than "not JSON".
const NON_FINITE_MARK: char = '\u{0}';

/// `text` with each bare `NaN`, `Infinity` and `-Infinity` outside strings turned into the string
/// `"\u0000<token>"`.
fn mark_non_finite(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 16);
    let (mut in_string, mut escaped) = (false, false);
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, '\\') => escaped = true,
                (false, '"') => in_string = false,
                _ => {}
            }
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        if let Some(token) = ["NaN", "-Infinity", "Infinity"]
            .into_iter()
            .find(|t| rest.starts_with(t))
        {
            out.push_str(&format!("\"\\u0000{token}\""));
            rest = &rest[token.len()..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

fn shown(v: &Value) -> String {
    match v.as_str() {
        Some(s) => match s.strip_prefix(NON_FINITE_MARK) {
            Some(token) => token.to_string(),
            None => format!("{s:?}"),
        },
        None => v.to_string(),
    }
}

fn number(m: &Map<String, Value>, field: &'static str) -> Result<Option<f64>, Refused> {
    const ALLOWED: &str = "a finite number";
    match m.get(field) {
        None => Ok(None),
        Some(Value::Null) => Err(refused(Refusal::NotFinite, field, "null", ALLOWED)),
        Some(Value::Number(n)) => Ok(n.as_f64()),
        Some(v @ Value::String(s)) if s.starts_with(NON_FINITE_MARK) => {
            Err(refused(Refusal::NotFinite, field, shown(v), ALLOWED))
        }
        Some(v) => Err(refused(Refusal::WrongType, field, shown(v), ALLOWED)),
    }
}

fn required<T>(field: &'static str, v: Option<T>) -> Result<T, Refused> {
    v.ok_or_else(|| {
        refused(
            Refusal::MissingField,
            field,
            "absent",
            "a value (it is required)",
        )
    })
}

/// An integer field within `0..=max`.
fn integer(m: &Map<String, Value>, field: &'static str, max: u64) -> Result<u64, Refused> {
    let v = required(field, m.get(field))?;
    let allowed = format!("an integer 0..={max}");
    match v {
        Value::Number(n) => match n.as_u64() {
            Some(k) if k <= max => Ok(k),
            Some(_) => Err(refused(Refusal::OutOfRange, field, shown(v), &allowed)),
            None if n.is_i64() => Err(refused(Refusal::OutOfRange, field, shown(v), &allowed)),
            None => Err(refused(Refusal::WrongType, field, shown(v), &allowed)),
        },
        Value::Null => Err(refused(Refusal::NotFinite, field, "null", &allowed)),
        Value::String(s) if s.starts_with(NON_FINITE_MARK) => {
            Err(refused(Refusal::NotFinite, field, shown(v), &allowed))
        }
        _ => Err(refused(Refusal::WrongType, field, shown(v), &allowed)),
    }
}

/// The conveyor a detection names: one of `conveyors` (the cell's `[[conveyors]]` names, in
/// order) by name or by index.
fn conveyor(m: &Map<String, Value>, conveyors: &[String]) -> Result<u16, Refused> {
    const FIELD: &str = "conveyor";
    let v = required(FIELD, m.get(FIELD))?;
    let allowed = || {
        let names: Vec<String> = conveyors.iter().map(|c| format!("{c:?}")).collect();
        format!(
            "a [[conveyors]] name ({}) or its index 0..={}",
            names.join(", "),
            conveyors.len().saturating_sub(1)
        )
    };
    let index = match v {
        Value::String(s) if !s.starts_with(NON_FINITE_MARK) => {
            conveyors.iter().position(|c| c == s)
        }
        Value::Number(n) => match n.as_u64() {
            Some(i) => usize::try_from(i).ok().filter(|&i| i < conveyors.len()),
            None => return Err(refused(Refusal::WrongType, FIELD, shown(v), &allowed())),
        },
        Value::Null => return Err(refused(Refusal::NotFinite, FIELD, "null", &allowed())),
        _ => return Err(refused(Refusal::WrongType, FIELD, shown(v), &allowed())),
    };
    index
        .and_then(|i| u16::try_from(i).ok())
        .ok_or_else(|| refused(Refusal::UnknownConveyor, FIELD, shown(v), &allowed()))
}

/// The detection that `payload` (one put on `delta/<cell>/vision/detections`) carries, on one of
/// `conveyors`; its plausibility checked as `DetectedItem::validate` checks a sample.
pub fn parse(payload: &[u8], conveyors: &[String]) -> Result<Detection, Refused> {
    let not_json =
        |reason: String| refused(Refusal::NotJson, "(message)", reason, "one JSON object");
    let text = std::str::from_utf8(payload).map_err(|e| not_json(format!("not UTF-8: {e}")))?;
    let value: Value = serde_json::from_str(text)
        .or_else(|_| serde_json::from_str(&mark_non_finite(text)))
        .map_err(|e| not_json(e.to_string()))?;
    let m = match value {
        Value::Object(m) => m,
        other => return Err(not_json(shown(&other))),
    };
    if let Some(extra) = m.keys().find(|k| !FIELDS.contains(&k.as_str())) {
        return Err(refused(
            Refusal::UnknownField,
            extra,
            shown(&m[extra]),
            "only id, conveyor, camera, along_m, across_m, height_m, yaw_rad, latched_count",
        ));
    }
    let d = Detection {
        id: integer(&m, "id", u64::MAX)?,
        conveyor: conveyor(&m, conveyors)?,
        camera: integer(&m, "camera", u64::from(u16::MAX))? as u16,
        along_m: required("along_m", number(&m, "along_m")?)?,
        across_m: required("across_m", number(&m, "across_m")?)?,
        height_m: required("height_m", number(&m, "height_m")?)?,
        yaw_rad: number(&m, "yaw_rad")?,
        latched_count: integer(&m, "latched_count", u64::from(u32::MAX))? as u32,
    };
    // The sample's own bounds, in one place; its header is the publisher's, checked there.
    let probe = d.item(Header::new(
        0,
        0,
        delta_protocol::Epoch::from_raw(1).expect("not 0"),
    ));
    if let Err(e) = probe.validate() {
        let field = match e {
            delta_protocol::ValidationError::OutOfRange { field, .. }
            | delta_protocol::ValidationError::NonFinite { field, .. } => field.to_string(),
            _ => "(sample)".to_string(),
        };
        let value = m.get(&field).map(shown).unwrap_or_default();
        return Err(refused(Refusal::OutOfRange, &field, value, &e.to_string()));
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn belts() -> Vec<String> {
        vec!["infeed".into(), "outfeed".into()]
    }

    const GOOD: &str = r#"{"id": 17, "conveyor": "infeed", "camera": 2, "along_m": 0.412,
        "across_m": -0.031, "height_m": 0.025, "yaw_rad": 1.25, "latched_count": 4294967295}"#;

    fn with(field: &str, value: &str) -> String {
        let mut v: Map<String, Value> = serde_json::from_str(GOOD).unwrap();
        let mut text = serde_json::to_string(&{
            v.insert(field.into(), Value::String("@@".into()));
            v
        })
        .unwrap();
        text = text.replace("\"@@\"", value);
        text
    }

    fn without(field: &str) -> String {
        let mut v: Map<String, Value> = serde_json::from_str(GOOD).unwrap();
        v.remove(field);
        serde_json::to_string(&v).unwrap()
    }

    #[test]
    fn a_good_detection_is_taken_field_for_field() {
        let d = parse(GOOD.as_bytes(), &belts()).unwrap();
        assert_eq!(
            d,
            Detection {
                id: 17,
                conveyor: 0,
                camera: 2,
                along_m: 0.412,
                across_m: -0.031,
                height_m: 0.025,
                yaw_rad: Some(1.25),
                latched_count: u32::MAX,
            }
        );
        let by_index = parse(with("conveyor", "1").as_bytes(), &belts()).unwrap();
        assert_eq!(by_index.conveyor, 1);
        let no_yaw = parse(without("yaw_rad").as_bytes(), &belts()).unwrap();
        assert_eq!(no_yaw.yaw_rad, None);
        let item = no_yaw.item(Header::new(
            5,
            6,
            delta_protocol::Epoch::from_raw(9).unwrap(),
        ));
        assert_eq!((item.has_yaw, item.yaw_rad, item.header.cycle), (0, 0.0, 5));
        assert_eq!(item.validate(), Ok(()));
        let integral = parse(with("along_m", "1").as_bytes(), &belts()).unwrap();
        assert_eq!(integral.along_m, 1.0);
    }

    #[test]
    fn a_bad_detection_is_refused_naming_the_reason_the_field_and_the_value() {
        let cases: Vec<(String, Refusal, &str, &str)> = vec![
            ("not json".into(), Refusal::NotJson, "(message)", ""),
            ("[1, 2]".into(), Refusal::NotJson, "(message)", "[1,2]"),
            (
                without("latched_count"),
                Refusal::MissingField,
                "latched_count",
                "absent",
            ),
            (
                without("along_m"),
                Refusal::MissingField,
                "along_m",
                "absent",
            ),
            (with("score", "0.9"), Refusal::UnknownField, "score", "0.9"),
            (
                with("height_m", "\"high\""),
                Refusal::WrongType,
                "height_m",
                "\"high\"",
            ),
            (with("camera", "1.5"), Refusal::WrongType, "camera", "1.5"),
            (
                with("across_m", "null"),
                Refusal::NotFinite,
                "across_m",
                "null",
            ),
            (with("along_m", "NaN"), Refusal::NotFinite, "along_m", "NaN"),
            (
                with("yaw_rad", "-Infinity"),
                Refusal::NotFinite,
                "yaw_rad",
                "-Infinity",
            ),
            (
                with("camera", "65536"),
                Refusal::OutOfRange,
                "camera",
                "65536",
            ),
            (
                with("latched_count", "-1"),
                Refusal::OutOfRange,
                "latched_count",
                "-1",
            ),
            (
                with("along_m", "5000.0"),
                Refusal::OutOfRange,
                "along_m",
                "5000.0",
            ),
            (
                with("conveyor", "\"outfeed2\""),
                Refusal::UnknownConveyor,
                "conveyor",
                "\"outfeed2\"",
            ),
            (
                with("conveyor", "2"),
                Refusal::UnknownConveyor,
                "conveyor",
                "2",
            ),
        ];
        for (text, reason, field, value) in cases {
            let e = parse(text.as_bytes(), &belts()).unwrap_err();
            assert_eq!((e.reason, e.field.as_str()), (reason, field), "{text}: {e}");
            if !value.is_empty() {
                assert_eq!(e.value, value, "{text}: {e}");
            }
            let shown = e.to_string();
            assert!(
                shown.starts_with(reason.name()) && shown.contains(field),
                "{shown}"
            );
        }
        let e = parse(with("conveyor", "\"belt9\"").as_bytes(), &belts()).unwrap_err();
        assert!(e.allowed.contains("\"infeed\", \"outfeed\""), "{e}");
        // A NaN inside a string is text, not a number.
        let e = parse(with("conveyor", "\"NaN\"").as_bytes(), &belts()).unwrap_err();
        assert_eq!(e.reason, Refusal::UnknownConveyor);
    }
}
