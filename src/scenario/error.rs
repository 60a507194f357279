//! A scenario that cannot be read, parsed or written: the error, and the one-line excerpts of
//! the file that its messages quote.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// A scenario that cannot be read, parsed, written or run: the file, the key, what was expected.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("{path}: cannot read the scenario: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The reason.
        cause: std::io::Error,
    },
    /// The TOML does not parse, or does not fit the scenario's tables.
    #[error("{path}:{line}:{column}: {key}{message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// The column, from 1.
        column: usize,
        /// The key the error is about (`key: `), or empty.
        key: String,
        /// The parser's words.
        message: String,
    },
    /// The resolved scenario cannot be written as TOML.
    #[error("{path}: cannot write the resolved scenario as TOML: {message}")]
    Serialize {
        /// The file named.
        path: PathBuf,
        /// The serializer's words.
        message: String,
    },
    /// A value outside its range.
    #[error("{path}: {key}: expected {expected}, found {found}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key, e.g. `lidar.rate`.
        key: String,
        /// What the key allows.
        expected: String,
        /// What the file holds.
        found: String,
    },
}

/// Input echoed in a message: control characters escaped (a message stays one line and cannot
/// drive the terminal), cut to 120 characters.
pub fn clip(text: &str) -> String {
    one_line(text, 120)
}

/// `text` as one line: control characters escaped, cut to `max` characters.
pub fn one_line(text: &str, max: usize) -> String {
    let mut out = String::new();
    for (n, c) in text.chars().enumerate() {
        if n == max {
            out.push_str(&format!("… ({} characters in all)", text.chars().count()));
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Turns a toml error into one line: `file:line:col: table.key: message`.
pub(super) fn parse_error(text: &str, path: &Path, e: &toml::de::Error) -> ScenarioError {
    let offset = e.span().map(|s| s.start).unwrap_or(0).min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    ScenarioError::Parse {
        path: path.to_owned(),
        line,
        column,
        key: key_at(text, line, e.message().starts_with("missing field"))
            .map(|k| format!("{}: ", clip(&k)))
            .unwrap_or_default(),
        message: clip(e.message().replace('\n', " ").trim()),
    }
}

/// The dotted key defined on `line` (1-based), prefixed by the table header above it; with
/// `table_only` (a missing field: toml points at the table that lacks it), only a header.
pub(super) fn key_at(text: &str, line: usize, table_only: bool) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let this = lines.get(line.checked_sub(1)?)?.trim();
    let header = |l: &str| {
        l.strip_prefix('[')
            .map(|h| h.trim_matches(['[', ']', ' ']).to_owned())
    };
    if let Some(h) = header(this) {
        return Some(h);
    }
    if table_only {
        return None;
    }
    let key = this
        .split_once('=')
        .map(|(k, _)| k.trim().to_owned())
        .filter(|k| !k.is_empty())?;
    let table = lines[..line - 1]
        .iter()
        .rev()
        .find_map(|l| header(l.trim()));
    Some(match table {
        Some(t) => format!("{t}.{key}"),
        None => key,
    })
}
