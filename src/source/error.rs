//! A source's error: the file, the place in it and what was wrong.

use std::path::{Path, PathBuf};

/// A source that cannot be read as what it claims to be: the file, the place in it, and what
/// was wrong there. Its text is one line, e.g. `bad.txt:2: `ODOM 1 1e308 …`: dx: expected a
/// number within ±100.0 m, found 1e308`.
#[derive(Debug, thiserror::Error)]
#[error("{}{place}: {problem}", file.display())]
pub struct Error {
    /// The file read.
    pub file: PathBuf,
    /// Where in it.
    pub place: Place,
    /// What was wrong there (boxed: an error stays small to pass around).
    pub problem: Box<Problem>,
}

impl Error {
    /// An error at `place` of `file`.
    pub fn new(file: &Path, place: Place, problem: impl Into<Problem>) -> Self {
        Error {
            file: file.to_owned(),
            place,
            problem: Box::new(problem.into()),
        }
    }

    /// An error about the file as a whole.
    pub fn file(file: &Path, problem: impl Into<Problem>) -> Self {
        Error::new(file, Place::File, problem)
    }
}

/// Where in a source an [`Error`] is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Place {
    /// The file as a whole: opening it, its format, what it lacks.
    File,
    /// A line of a text file (from 1), with its text (the first 60 characters).
    Line {
        /// The line's number.
        number: usize,
        /// The line's text, clipped.
        text: String,
    },
    /// A message of a log.
    Message {
        /// Its topic.
        topic: String,
        /// Its place among the file's messages (from 0), where the reader counts them.
        index: Option<usize>,
        /// Its log time, ns.
        log_time_ns: u64,
    },
    /// A part of the file said in words: a topic as a whole (its messages' type, their
    /// order), the k-th message where its topic is unknown.
    Part(String),
}

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Place::File => Ok(()),
            Place::Line { number, text } => write!(f, ":{number}: `{text}`"),
            Place::Message {
                topic,
                index: Some(k),
                log_time_ns,
            } => write!(f, ": {topic}, message {k} (log time {log_time_ns} ns)"),
            Place::Message {
                topic,
                index: None,
                log_time_ns,
            } => write!(f, ": a {topic} message at t = {log_time_ns} ns"),
            Place::Part(part) => write!(f, ": {part}"),
        }
    }
}

/// What was wrong at an [`Error`]'s place.
#[derive(Debug, thiserror::Error)]
pub enum Problem {
    /// The file could not be read.
    #[error("{0}")]
    Read(#[from] std::io::Error),
    /// The file is not an MCAP file a reader can follow.
    #[error("not a readable MCAP file ({0})")]
    NotMcap(#[from] ::mcap::McapError),
    /// A message that does not decode as its schema.
    #[error("not a valid `{schema}` ({reason})")]
    Decode {
        /// The schema expected.
        schema: String,
        /// The decoder's words.
        reason: String,
    },
    /// A value outside what the estimator takes ([`crate::msg::limits`]).
    #[error("{0}")]
    Invalid(#[from] crate::msg::Invalid),
    /// Anything else the format does not allow, said as "expected …, found …".
    #[error("{0}")]
    Format(String),
}

impl From<String> for Problem {
    fn from(s: String) -> Self {
        Problem::Format(s)
    }
}

impl From<&str> for Problem {
    fn from(s: &str) -> Self {
        Problem::Format(s.to_owned())
    }
}

/// The first 60 characters of `s` (for an [`Place::Line`]'s text).
pub(crate) fn clip(s: &str) -> String {
    if s.chars().count() > 60 {
        format!("{}…", s.chars().take(60).collect::<String>())
    } else {
        s.to_owned()
    }
}
