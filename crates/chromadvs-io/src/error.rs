//! The library's error type: every failure names the file (or parameter), the place and the problem,
//! so the CLI can print it on one line.
//!
//! Messages quote bytes from input files (a header value, a token) and paths given by the user. Their
//! control characters (ESC, CR, BEL, backspace, the C1 range) and the Unicode bidirectional overrides
//! are written as escapes (`\x1b`, `\r`, `\u{202e}`) when a message is displayed ([`escape_controls`]),
//! so a corrupt file cannot recolour, rewrite or hide the line a terminal shows.

use std::borrow::Cow;
use std::fmt;
use std::path::{Path, PathBuf};

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong, with enough context for a one-line message.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure on a named file.
    #[error("{}: {source}", shown(.path))]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// Content of a named file is malformed; `place` says where (line, frame, byte offset).
    #[error("{}: {}: {}", shown(.path), escape_controls(.place), escape_controls(.problem))]
    Format {
        /// The file.
        path: PathBuf,
        /// Where in it (line, byte offset, packet).
        place: String,
        /// What is wrong.
        problem: String,
    },
    /// A parameter (CLI flag, config key, sensor field) has a bad value.
    #[error("invalid {}: {}", escape_controls(.name), escape_controls(.problem))]
    Parameter {
        /// The flag or key.
        name: String,
        /// What is wrong with its value.
        problem: String,
    },
    /// An external program (e.g. ffmpeg) is missing or failed.
    #[error("{}", escape_controls(.0))]
    External(String),
    /// The run would need more memory than its budget ([`crate::limits::Limits`]).
    #[error("{}: {}{}", escape_controls(.what), escape_controls(.problem), hint_text(.hint))]
    Limit {
        /// What needs the memory (the file and the size).
        what: String,
        /// How much, against which budget.
        problem: String,
        /// How to proceed (empty when there is no advice).
        hint: String,
    },
    /// The run was stopped by a signal (SIGINT, SIGTERM, SIGHUP); its outputs were removed.
    #[error("interrupted by {}; no output was written", signal_name(*.signal))]
    Interrupted {
        /// The signal number.
        signal: i32,
    },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// A format error in `path` at `place`.
    pub fn format(path: impl AsRef<Path>, place: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::Format {
            path: path.as_ref().to_path_buf(),
            place: place.into(),
            problem: problem.into(),
        }
    }

    /// A bad parameter value.
    pub fn param(name: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::Parameter {
            name: name.into(),
            problem: problem.into(),
        }
    }

    /// A [`Error::Limit`] whose `what` is said of the input `path` (`x.txt: reconstructing its 9x9
    /// sensor`); other errors, which name their file themselves, are returned unchanged.
    pub fn in_file(self, path: &Path) -> Self {
        match self {
            Error::Limit { what, problem, hint } => Error::Limit {
                what: format!("{}: {what}", path.display()),
                problem,
                hint,
            },
            other => other,
        }
    }

    /// A [`Error::Limit`] with `hint` (how to proceed) added; other errors are returned unchanged.
    pub fn with_hint(self, hint: impl Into<String>) -> Self {
        match self {
            Error::Limit { what, problem, .. } => Error::Limit {
                what,
                problem,
                hint: hint.into(),
            },
            other => other,
        }
    }
}

fn hint_text(hint: &str) -> String {
    if hint.is_empty() {
        String::new()
    } else {
        format!("; {}", escape_controls(hint))
    }
}

fn shown(path: &Path) -> String {
    escape_controls(&path.to_string_lossy()).into_owned()
}

/// The name of a signal number (`SIGINT`), or `signal N`.
pub fn signal_name(signal: i32) -> String {
    match signal {
        1 => "SIGHUP".into(),
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

/// True for characters a terminal acts on or that reorder text: C0 controls other than tab and line
/// feed (which one-line messages turn into spaces), DEL, C1 controls, and the bidirectional marks,
/// embeddings, overrides and isolates.
fn needs_escape(c: char) -> bool {
    (c.is_control() && c != '\t' && c != '\n')
        || matches!(c, '\u{200e}' | '\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// `s` with every character a terminal would act on written as an escape: `\r`, `\x1b`, `\u{202e}`.
pub fn escape_controls(s: &str) -> Cow<'_, str> {
    if !s.chars().any(needs_escape) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if !needs_escape(c) {
            out.push(c);
        } else if c == '\r' {
            out.push_str("\\r");
        } else if (c as u32) < 0x100 {
            out.push_str(&format!("\\x{:02x}", c as u32));
        } else {
            out.push_str(&format!("\\u{{{:x}}}", c as u32));
        }
    }
    Cow::Owned(out)
}

/// A value displayed with [`escape_controls`] applied (for messages that are not errors, e.g. `info`).
pub struct Escaped<'a>(pub &'a str);

impl fmt::Display for Escaped<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&escape_controls(self.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_from_input_are_escaped() {
        let e = Error::format("a\x1b.txt", "line 3", "bad value `\x1b[31mred\r\u{202e}` \t ok\u{9b}");
        let m = e.to_string();
        assert_eq!(m, "a\\x1b.txt: line 3: bad value `\\x1b[31mred\\r\\u{202e}` \t ok\\x9b");
        assert!(!m.chars().any(|c| c.is_control() && c != '\t'));
        let p = Error::param("--format", "'x\x07y'").to_string();
        assert_eq!(p, "invalid --format: 'x\\x07y'");
        assert_eq!(escape_controls("µs ×, plain"), "µs ×, plain");
    }

    #[test]
    fn limit_errors_carry_a_hint() {
        let e = crate::limits::Limits::with_max_bytes(10)
            .reserve(11, "f.raw: a 9x9 sensor")
            .unwrap_err()
            .with_hint("pass --sensor-size");
        let m = e.to_string();
        assert!(
            m.starts_with("f.raw: a 9x9 sensor: needs about 11 B") && m.ends_with("; pass --sensor-size"),
            "{m}"
        );
        assert_eq!(
            Error::Interrupted { signal: 2 }.to_string(),
            "interrupted by SIGINT; no output was written"
        );
    }
}
