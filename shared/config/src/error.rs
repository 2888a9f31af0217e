//! What can go wrong when loading the configuration or looking a name up in it. Every variant is
//! one line of text naming the file and the key, so a tool can print it as it is.

use delta_trajectory::WorkspaceError;
use std::fmt;
use std::path::PathBuf;
use thiserror::Error;

/// Where in the file a parse error is: 1-based line and column (in characters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    pub line: usize,
    pub column: usize,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// A configuration error.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read the configuration file: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The text is not valid TOML, or does not have the shape of a configuration: an unknown
    /// key, a missing key, a wrong type or array length. `message` is the toml crate's (serde's)
    /// message; `key` is the dotted key path it is about, when known. For a TOML syntax error
    /// `source_line` is the text of the line it is on.
    #[error("{}", parse_line(.file, .location, .key, .message, .source_line))]
    Parse {
        file: PathBuf,
        location: Option<Location>,
        key: Option<String>,
        message: String,
        source_line: Option<String>,
    },

    /// A value is well-formed but not allowed: not finite, out of range, or inconsistent with
    /// another value. `value` is the value as written in TOML, `allowed` the rule it breaks.
    #[error("{}: {key} = {value} is out of range (allowed: {allowed})", .file.display())]
    Invalid {
        file: PathBuf,
        key: String,
        value: String,
        allowed: String,
    },

    /// A required entry of a name→value map (`profiles.table1`, ...) is absent.
    #[error("{}: {key} is missing: the configuration must define {required}", .file.display())]
    Missing {
        file: PathBuf,
        key: String,
        required: String,
    },

    /// A trajectory leaves the workspace of the configured robot (reach, joint limits, joint
    /// rates or singularity thresholds, checked at every control period).
    #[error("{}: {key}: {source}", .file.display())]
    Workspace {
        file: PathBuf,
        key: String,
        #[source]
        source: WorkspaceError,
    },

    /// A lookup by name (`--profile`, `--scenario`, `--trajectory`) found no such entry.
    #[error("no {kind} named `{name}` in the configuration (available: {})", .available.join(", "))]
    UnknownName {
        kind: &'static str,
        name: String,
        available: Vec<String>,
    },
}

fn parse_line(
    file: &std::path::Path,
    location: &Option<Location>,
    key: &Option<String>,
    message: &str,
    source_line: &Option<String>,
) -> String {
    let mut out = file.display().to_string();
    if let Some(at) = location {
        out.push_str(&format!(":{at}"));
    }
    out.push_str(": ");
    if let Some(key) = key {
        out.push_str(key);
        out.push_str(": ");
    }
    out.push_str(message);
    if let (Some(at), Some(text)) = (location, source_line) {
        // Quoted: a line that ends in blanks (`key = `) shows where it ends.
        out.push_str(&format!(" (line {}: {text:?})", at.line));
    }
    out
}
