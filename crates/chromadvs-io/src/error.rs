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
    /// Content of a named file is malformed, cut short or uses what is not supported; `place` says
    /// where (line, frame, byte offset), `kind` which of these it is.
    #[error("{}: {}: {}", shown(.path), escape_controls(.place), escape_controls(.problem))]
    Format {
        /// The file.
        path: PathBuf,
        /// Where in it (line, byte offset, packet).
        place: String,
        /// What is wrong.
        problem: String,
        /// [`ErrorKind::Malformed`], [`ErrorKind::Truncated`] or [`ErrorKind::Unsupported`].
        kind: ErrorKind,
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

/// What kind of failure an [`Error`] is, for callers that act on it (a fuzzer telling a limit that
/// held from corruption, a tool skipping unsupported files) and tests; the message says the rest.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The file ends before what it declares (a cut or still-being-written file).
    Truncated,
    /// The content contradicts the format (a bad signature, field, size or value).
    Malformed,
    /// Valid content this library does not read (a version, codec, filter or layout).
    Unsupported,
    /// Reading it would need more memory than the run's budget ([`crate::limits::Limits`]).
    Limit,
    /// The system refused an operation on a file ([`Error::Io`]).
    Io,
    /// A parameter has a bad value ([`Error::Parameter`]).
    Parameter,
    /// An external program is missing or failed ([`Error::External`]).
    External,
    /// The run was stopped by a signal ([`Error::Interrupted`]).
    Interrupted,
}

impl Error {
    /// What kind of failure this is.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Io { .. } => ErrorKind::Io,
            Error::Format { kind, .. } => *kind,
            Error::Parameter { .. } => ErrorKind::Parameter,
            Error::External(_) => ErrorKind::External,
            Error::Limit { .. } => ErrorKind::Limit,
            Error::Interrupted { .. } => ErrorKind::Interrupted,
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// Malformed content in `path` at `place` ([`ErrorKind::Malformed`]; the same as
    /// [`Error::malformed`]).
    pub fn format(path: impl AsRef<Path>, place: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::format_of(ErrorKind::Malformed, path, place, problem)
    }

    /// Malformed content in `path` at `place`: it contradicts the format.
    pub fn malformed(path: impl AsRef<Path>, place: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::format_of(ErrorKind::Malformed, path, place, problem)
    }

    /// `path` ends at `place`, before what it declares.
    pub fn truncated(path: impl AsRef<Path>, place: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::format_of(ErrorKind::Truncated, path, place, problem)
    }

    /// `path` uses, at `place`, something valid this library does not read.
    pub fn unsupported(path: impl AsRef<Path>, place: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::format_of(ErrorKind::Unsupported, path, place, problem)
    }

    /// A format error of `kind` ([`ErrorKind::Malformed`], [`ErrorKind::Truncated`] or
    /// [`ErrorKind::Unsupported`]) in `path` at `place`.
    pub fn format_of(
        kind: ErrorKind,
        path: impl AsRef<Path>,
        place: impl Into<String>,
        problem: impl Into<String>,
    ) -> Self {
        Error::Format {
            path: path.as_ref().to_path_buf(),
            place: place.into(),
            problem: problem.into(),
            kind,
        }
    }

    /// This error with its format kind changed to `kind` (a caller that knows better, e.g. that an
    /// inner parser's malformed value is the file's end); other errors are returned unchanged.
    pub fn with_kind(self, kind: ErrorKind) -> Self {
        match self {
            Error::Format {
                path, place, problem, ..
            } => Error::Format {
                path,
                place,
                problem,
                kind,
            },
            other => other,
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

/// Context for `std::io` results: the failure as an [`Error::Io`] naming the file, instead of a
/// hand-written `map_err(|e| Error::io(path, e))`.
pub trait ResultExt<T> {
    /// The I/O error, if any, as an [`Error::Io`] on `path`.
    fn at(self, path: impl AsRef<Path>) -> Result<T>;
}

impl<T> ResultExt<T> for std::result::Result<T, std::io::Error> {
    #[inline]
    fn at(self, path: impl AsRef<Path>) -> Result<T> {
        self.map_err(|e| Error::io(path, e))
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
    fn kinds_follow_the_constructor_and_messages_do_not_change() {
        let t = Error::truncated("a.dat", "byte 8", "the file ends inside a record");
        assert_eq!(t.kind(), ErrorKind::Truncated);
        assert_eq!(t.to_string(), "a.dat: byte 8: the file ends inside a record");
        assert_eq!(Error::format("a", "b", "c").kind(), ErrorKind::Malformed);
        assert_eq!(Error::unsupported("a", "b", "c").kind(), ErrorKind::Unsupported);
        assert_eq!(
            Error::malformed("a", "b", "c").with_kind(ErrorKind::Truncated).kind(),
            ErrorKind::Truncated
        );
        assert_eq!(Error::param("--x", "y").kind(), ErrorKind::Parameter);
        let missing: std::result::Result<(), std::io::Error> =
            Err(std::io::Error::new(std::io::ErrorKind::NotFound, "gone"));
        let e = missing.at("x.h5").unwrap_err();
        assert_eq!((e.kind(), e.to_string()), (ErrorKind::Io, "x.h5: gone".to_string()));
        let l = crate::limits::Limits::with_max_bytes(1).reserve(2, "f").unwrap_err();
        assert_eq!(l.kind(), ErrorKind::Limit);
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
