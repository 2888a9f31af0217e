//! TOML text to the configuration's types, with every serde error turned into one message that
//! names the dotted key path and the line and column.
//!
//! The text is parsed once into the toml crate's spanned document tree (`DeTable`). The tree is
//! deserialized with serde (`deny_unknown_fields` everywhere); a serde error carries the byte span
//! it is about, and the key path is found by looking that span up in the tree.
//!
//! Trajectories are decoded by hand instead of through an internally tagged serde enum: serde
//! buffers an internally tagged enum's content and loses the toml spans, so an error inside a
//! trajectory would only name the whole table. Here `kind` is taken out of the table first and the
//! rest is deserialized straight into `DoorPath` or `CirclePath`, whose own `deny_unknown_fields`
//! rejects any key that does not belong to that kind, with its exact position.

use crate::error::{ConfigError, Location};
use crate::{CellSection, RobotSection};
use delta_law::GainProfile;
use delta_robot::PlantKnobs;
use delta_trajectory::{CirclePath, DoorPath, Trajectory};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// The trajectory kinds and the value of `kind` that selects each.
pub(crate) const TRAJECTORY_KINDS: [&str; 2] = ["door", "circle"];

/// The `kind` string of a trajectory (an exhaustive match, so a new `Trajectory` variant does not
/// compile until it is given a name here and a decoder in `decode_trajectory`).
pub fn trajectory_kind(trajectory: &Trajectory) -> &'static str {
    match trajectory {
        Trajectory::Door(_) => TRAJECTORY_KINDS[0],
        Trajectory::Circle(_) => TRAJECTORY_KINDS[1],
    }
}

/// Everything but the trajectories, straight from serde.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawConfig {
    pub cell: CellSection,
    pub robot: RawRobot,
    pub scenarios: BTreeMap<String, PlantKnobs>,
    pub profiles: BTreeMap<String, GainProfile>,
    pub ipc: crate::IpcSection,
    pub controller: crate::ControllerSection,
    pub io: crate::IoSection,
    pub planner: crate::PlannerSection,
    pub logger: crate::LoggerSection,
    #[serde(default)]
    pub ethercat: Option<crate::EthercatSection>,
    #[serde(default)]
    pub bridge: Option<crate::BridgeSection>,
    #[serde(default)]
    pub conveyors: Vec<crate::ConveyorSection>,
    #[serde(default)]
    pub cameras: Vec<crate::CameraSection>,
}

/// `[robot]` as written: the model inline or in another file.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRobot {
    geometry: delta_robot::Geometry,
    mass: delta_robot::MassParams,
    limits: delta_robot::WorkspaceLimits,
    #[serde(default)]
    model: Option<delta_robot::ModelParams>,
    #[serde(default)]
    model_file: Option<String>,
}

/// A model file: its `[robot.model]` table (what `deltactl identify` writes).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    robot: ModelFileRobot,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFileRobot {
    model: delta_robot::ModelParams,
}

/// `[robot]` with `model_file` read (relative to the directory of `origin`).
pub(crate) fn resolve_robot(raw: RawRobot, origin: &Path) -> Result<RobotSection, ConfigError> {
    let model = match (raw.model, raw.model_file) {
        (Some(_), Some(file)) => {
            return Err(ConfigError::Invalid {
                file: origin.to_path_buf(),
                key: "robot.model_file".into(),
                value: format!("{file:?}"),
                allowed: "either robot.model_file or a [robot.model] table, not both".into(),
            });
        }
        (model, None) => model,
        (None, Some(file)) => {
            let path = origin
                .parent()
                .unwrap_or_else(|| Path::new("."))
                .join(&file);
            let text = std::fs::read_to_string(&path).map_err(|source| ConfigError::Io {
                path: path.clone(),
                source,
            })?;
            let parsed: ModelFile = parse_document(&text, &path)?;
            Some(parsed.robot.model)
        }
    };
    Ok(RobotSection {
        geometry: raw.geometry,
        mass: raw.mass,
        limits: raw.limits,
        model,
    })
}

/// The parsed document: serde sections plus the hand-decoded trajectories.
pub(crate) struct Parsed {
    pub raw: RawConfig,
    pub trajectories: BTreeMap<String, Trajectory>,
}

/// One segment of a key path.
#[derive(Debug, Clone, PartialEq)]
enum Segment {
    Key(String),
    Index(usize),
}

/// `a.b."odd key".c[2]`.
fn render_path(path: &[Segment]) -> String {
    let mut out = String::new();
    for seg in path {
        match seg {
            Segment::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                if !k.is_empty()
                    && k.chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                {
                    out.push_str(k);
                } else {
                    out.push_str(&format!("{k:?}"));
                }
            }
            Segment::Index(i) => out.push_str(&format!("[{i}]")),
        }
    }
    out
}

/// 1-based line and column (in characters) of a byte offset.
fn location(text: &str, offset: usize) -> Location {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    Location {
        line: before.matches('\n').count() + 1,
        column: before[line_start..].chars().count() + 1,
    }
}

/// The key path of the innermost key or value of the tree whose span contains `span`.
fn path_of_span(root: &DeTable<'_>, span: &Range<usize>) -> Vec<Segment> {
    struct Best {
        len: usize,
        depth: usize,
        path: Vec<Segment>,
    }
    fn contains(outer: &Range<usize>, inner: &Range<usize>) -> bool {
        outer.start <= inner.start && inner.end <= outer.end && outer.start < outer.end
    }
    fn consider(
        best: &mut Option<Best>,
        node: &Range<usize>,
        span: &Range<usize>,
        path: &[Segment],
    ) {
        if !contains(node, span) {
            return;
        }
        let len = node.end - node.start;
        let better = match best {
            None => true,
            Some(b) => len < b.len || (len == b.len && path.len() > b.depth),
        };
        if better {
            *best = Some(Best {
                len,
                depth: path.len(),
                path: path.to_vec(),
            });
        }
    }
    fn walk_value(
        value: &Spanned<DeValue<'_>>,
        span: &Range<usize>,
        path: &mut Vec<Segment>,
        best: &mut Option<Best>,
    ) {
        consider(best, &value.span(), span, path);
        match value.get_ref() {
            DeValue::Table(table) => walk_table(table, span, path, best),
            DeValue::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    path.push(Segment::Index(i));
                    walk_value(item, span, path, best);
                    path.pop();
                }
            }
            _ => {}
        }
    }
    fn walk_table(
        table: &DeTable<'_>,
        span: &Range<usize>,
        path: &mut Vec<Segment>,
        best: &mut Option<Best>,
    ) {
        for (key, value) in table.iter() {
            path.push(Segment::Key(key.get_ref().to_string()));
            consider(best, &key.span(), span, path);
            walk_value(value, span, path, best);
            path.pop();
        }
    }
    // An empty span (toml uses 0..0 for the document itself) is the document.
    if span.start >= span.end {
        return Vec::new();
    }
    let mut best = None;
    walk_table(root, span, &mut Vec::new(), &mut best);
    best.map(|b| b.path).unwrap_or_default()
}

/// The name in serde's "missing field `name`" message.
fn missing_field(message: &str) -> Option<&str> {
    message.strip_prefix("missing field `")?.split('`').next()
}

/// Builds the one-line error for a serde error on a parsed document, with the key path resolved
/// in `tree`.
fn parse_error(
    file: &Path,
    text: &str,
    tree: &DeTable<'_>,
    error: &toml::de::Error,
) -> ConfigError {
    let message = error.message().trim().replace('\n', "; ");
    let span = error.span();
    let mut path = span
        .as_ref()
        .map(|span| path_of_span(tree, span))
        .unwrap_or_default();
    // "missing field `x`" points at the table that lacks x: name x itself.
    if let Some(field) = missing_field(&message) {
        path.push(Segment::Key(field.to_string()));
    }
    let key = (!path.is_empty()).then(|| render_path(&path));
    // A span that is the whole document carries no location worth printing.
    let location = span
        .filter(|s| s.start < s.end)
        .map(|s| location(text, s.start));
    ConfigError::Parse {
        file: file.to_path_buf(),
        location,
        key,
        message,
        source_line: None,
    }
}

/// Builds the one-line error for a TOML syntax error (the text is not TOML): where the parser
/// stopped, the key being defined there and the text of that line. The parser gives only a
/// byte position, often an empty span at the end of a line (`key = `) or of the file (an
/// unclosed array): an error on a blank line is placed at the end of the last line with text
/// before it, the line the user has to fix.
fn syntax_error(file: &Path, text: &str, error: &toml::de::Error) -> ConfigError {
    let message = error.message().trim().replace('\n', "; ");
    let Some(span) = error.span() else {
        return ConfigError::Parse {
            file: file.to_path_buf(),
            location: None,
            key: None,
            message,
            source_line: None,
        };
    };
    let mut offset = span.start.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let line_start = |at: usize| text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line_end = |at: usize| text[at..].find('\n').map_or(text.len(), |i| at + i);
    let mut start = line_start(offset);
    while text[start..line_end(start)].trim().is_empty() && start > 0 {
        let previous = line_start(start - 1);
        offset = start - 1;
        start = previous;
    }
    let line = &text[start..line_end(start)];
    // The recovering parser keeps what it could read: a value the error lies within (an
    // unclosed array) names its key; a key whose value is missing is not kept and is read
    // from the line.
    let (tree, _) = DeTable::parse_recoverable(text);
    let inside = path_of_span(tree.get_ref(), &(offset..offset + 1));
    let path = if inside.is_empty() {
        key_of_line(text, start)
    } else {
        inside
    };
    ConfigError::Parse {
        file: file.to_path_buf(),
        location: Some(location(text, offset)),
        key: (!path.is_empty()).then(|| render_path(&path)),
        message,
        source_line: Some(line.to_string()),
    }
}

/// The key the line starting at byte `start` defines (`key = ...`, dotted keys split), under
/// the table header above it (`[a.b]`, or `[[a.b]]` with the index of that table): empty when
/// the line defines none.
fn key_of_line(text: &str, start: usize) -> Vec<Segment> {
    fn split_key(key: &str) -> Vec<Segment> {
        key.split('.')
            .map(|k| Segment::Key(k.trim().trim_matches(['"', '\'']).to_string()))
            .filter(|s| *s != Segment::Key(String::new()))
            .collect()
    }
    let mut table = Vec::new();
    let mut array_tables: BTreeMap<String, usize> = BTreeMap::new();
    for header in text[..start].lines().map(str::trim) {
        if let Some(name) = header.strip_prefix("[[").and_then(|h| h.split("]]").next()) {
            let n = array_tables.entry(name.trim().to_string()).or_insert(0);
            table = split_key(name);
            table.push(Segment::Index(*n));
            *n += 1;
        } else if let Some(name) = header.strip_prefix('[').and_then(|h| h.split(']').next()) {
            table = split_key(name);
        }
    }
    let line = text[start..].lines().next().unwrap_or_default().trim();
    if line.starts_with('[') || line.starts_with('#') {
        return Vec::new();
    }
    match line.split_once('=') {
        Some((key, _)) if !key.trim().is_empty() => {
            table.extend(split_key(key));
            table
        }
        _ => Vec::new(),
    }
}

/// An error found while decoding a trajectory by hand, at the given span.
fn shape_error(
    file: &Path,
    text: &str,
    path: &[Segment],
    span: Range<usize>,
    message: String,
) -> ConfigError {
    ConfigError::Parse {
        file: file.to_path_buf(),
        location: Some(location(text, span.start)),
        key: Some(render_path(path)),
        message,
        source_line: None,
    }
}

/// Parses a whole TOML document into `T` with the errors of the cell configuration: file,
/// line and column, dotted key path (`job.stations[1].xyz_m`) and serde's message. For other files
/// of the cell that follow the same rules (job files).
pub fn parse_document<T: serde::de::DeserializeOwned>(
    text: &str,
    file: &Path,
) -> Result<T, ConfigError> {
    let document = DeTable::parse(text).map_err(|e| syntax_error(file, text, &e))?;
    let tree = document.get_ref().clone();
    let root_span = document.span();
    T::deserialize(toml::de::Deserializer::from(Spanned::new(
        root_span,
        document.into_inner(),
    )))
    .map_err(|e| parse_error(file, text, &tree, &e))
}

/// Parses the whole document.
pub(crate) fn parse(text: &str, file: &Path) -> Result<Parsed, ConfigError> {
    let document = DeTable::parse(text).map_err(|e| syntax_error(file, text, &e))?;
    // A pristine copy to resolve spans against; the working copy is taken apart below.
    let tree = document.get_ref().clone();
    let root_span = document.span();
    let mut root = document.into_inner();

    let trajectories_value = root.remove("trajectories");
    let raw = RawConfig::deserialize(toml::de::Deserializer::from(Spanned::new(root_span, root)))
        .map_err(|e| parse_error(file, text, &tree, &e))?;

    let Some(trajectories_value) = trajectories_value else {
        return Err(ConfigError::Parse {
            file: file.to_path_buf(),
            location: None,
            key: Some("trajectories".into()),
            message: "missing field `trajectories`".into(),
            source_line: None,
        });
    };
    let span = trajectories_value.span();
    let DeValue::Table(table) = trajectories_value.into_inner() else {
        return Err(shape_error(
            file,
            text,
            &[Segment::Key("trajectories".into())],
            span,
            "invalid type, expected a table of trajectories".into(),
        ));
    };
    let mut trajectories = BTreeMap::new();
    for (name, value) in table {
        let name = name.into_inner().into_owned();
        let trajectory = decode_trajectory(file, text, &tree, &name, value)?;
        trajectories.insert(name, trajectory);
    }
    Ok(Parsed { raw, trajectories })
}

/// `[trajectories.NAME]`: `kind` plus the keys of that kind.
fn decode_trajectory(
    file: &Path,
    text: &str,
    tree: &DeTable<'_>,
    name: &str,
    value: Spanned<DeValue<'_>>,
) -> Result<Trajectory, ConfigError> {
    let path = [
        Segment::Key("trajectories".into()),
        Segment::Key(name.into()),
    ];
    let kind_path = [
        path[0].clone(),
        path[1].clone(),
        Segment::Key("kind".into()),
    ];
    let expected = format!("expected {}", quoted_list(&TRAJECTORY_KINDS));
    let span = value.span();
    let type_name = value.get_ref().type_str();
    let DeValue::Table(mut table) = value.into_inner() else {
        return Err(shape_error(
            file,
            text,
            &path,
            span,
            format!(
                "invalid type: {type_name}, expected a table with `kind` = {}",
                quoted_list(&TRAJECTORY_KINDS)
            ),
        ));
    };
    let Some(kind) = table.remove("kind") else {
        return Err(shape_error(
            file,
            text,
            &kind_path,
            span,
            format!("missing field `kind` ({expected})"),
        ));
    };
    let kind_span = kind.span();
    let kind = match kind.get_ref().as_str() {
        Some(k) => k.to_string(),
        None => {
            return Err(shape_error(
                file,
                text,
                &kind_path,
                kind_span,
                format!("invalid type: {}, {expected}", kind.get_ref().type_str()),
            ));
        }
    };
    let body = toml::de::Deserializer::from(Spanned::new(span, table));
    let decoded = match kind.as_str() {
        "door" => DoorPath::deserialize(body).map(Trajectory::Door),
        "circle" => CirclePath::deserialize(body).map(Trajectory::Circle),
        other => {
            return Err(shape_error(
                file,
                text,
                &kind_path,
                kind_span,
                format!("unknown trajectory kind `{other}`, {expected}"),
            ));
        }
    };
    decoded.map_err(|e| parse_error(file, text, tree, &e))
}

fn quoted_list(items: &[&str]) -> String {
    items
        .iter()
        .map(|s| format!("\"{s}\""))
        .collect::<Vec<_>>()
        .join(" or ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn location_counts_lines_and_characters() {
        let text = "a = 1\nbé = 2\n";
        assert_eq!(location(text, 0), Location { line: 1, column: 1 });
        let at = text.find("= 2").unwrap();
        assert_eq!(location(text, at), Location { line: 2, column: 4 });
    }

    #[test]
    fn paths_render_like_toml_keys() {
        let path = [
            Segment::Key("profiles".into()),
            Segment::Key("my gains".into()),
            Segment::Key("kp".into()),
            Segment::Index(2),
        ];
        assert_eq!(render_path(&path), "profiles.\"my gains\".kp[2]");
    }

    #[test]
    fn span_lookup_finds_the_innermost_key() {
        let text = "[a.b]\nx = 1\ny = [1, 2, 3]\n[c]\nz = { w = 4 }\n";
        let tree = DeTable::parse(text).unwrap().into_inner();
        let at = |needle: &str| {
            let s = text.find(needle).unwrap();
            s..s + needle.len()
        };
        assert_eq!(render_path(&path_of_span(&tree, &at("x"))), "a.b.x");
        assert_eq!(render_path(&path_of_span(&tree, &at("2"))), "a.b.y[1]");
        assert_eq!(render_path(&path_of_span(&tree, &at("[a.b]"))), "a.b");
        assert_eq!(render_path(&path_of_span(&tree, &at("4"))), "c.z.w");
        assert_eq!(render_path(&path_of_span(&tree, &(0..0))), "");
    }
}
