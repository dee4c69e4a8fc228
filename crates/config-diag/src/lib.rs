//! Diagnostics and validators for TOML configuration files, shared by every
//! crate that loads one.
//!
//! A refused file is reported as one [`ConfigError`]: which file, which line (and
//! column, when a byte offset is known), which dotted key (`legs[2].lvdt.channel`),
//! and the reason in words a person can act on. Three kinds of refusal are told
//! apart by [`ErrorKind`]: the file could not be read, the text is not TOML or
//! does not fit the expected shape, or a value parsed but is implausible or
//! fails a check that relates it to others. Refusals found while deserializing
//! take their line from the parser's span and their key from
//! `serde_path_to_error`.
//!
//! The validators ([`Q`], [`Interval`], [`Int`], declared with [`plausible!`])
//! are in [`plausible`]; `docs/configs.md` describes the ranges and the
//! explicit override for study values. [`Ctx`] holds a file's name and text,
//! parses it and builds errors from `toml::Spanned` values.
//!
//! ```
//! use config_diag::{Ctx, ErrorKind, Q};
//! use serde::Deserialize;
//! use toml::Spanned;
//!
//! config_diag::plausible! {
//!     /// Supply pressure of a hydraulic power unit.
//!     SupplyBar = [1.0, 700.0], "bar";
//! }
//! #[derive(Deserialize)]
//! struct Raw {
//!     pump: Pump,
//! }
//! #[derive(Deserialize)]
//! struct Pump {
//!     pressure_bar: Spanned<Q<SupplyBar>>,
//!     return_bar: Spanned<Q<SupplyBar>>,
//! }
//!
//! let text = "[pump]\npressure_bar = 1e300\nreturn_bar = 2\n";
//! let e = Ctx::new("pump.toml", text).parse::<Raw>().err().unwrap();
//! assert_eq!((e.kind, e.key.as_str(), e.line), (ErrorKind::Invalid, "pump.pressure_bar", Some(2)));
//! assert!(e.to_string().starts_with("pump.toml:2:16: key `pump.pressure_bar`: 1e300 bar is outside"));
//!
//! // A check relating two values, after parsing, located at one of them.
//! let text = "[pump]\npressure_bar = 2\nreturn_bar = 3\n";
//! let ctx = Ctx::new("pump.toml", text);
//! let raw: Raw = ctx.parse().map_err(|e| e.to_string()).unwrap();
//! let r = &raw.pump.return_bar;
//! let e = ctx.invalid("pump.return_bar", r, "must be below pump.pressure_bar");
//! assert_eq!((e.kind, e.line, e.column), (ErrorKind::Invalid, Some(3), Some(14)));
//! ```

pub mod plausible;

pub use plausible::{AroundOne, Int, Interval, Num, Plausible, Q, Sign, Signed, common};

use std::fmt::Display;
use std::ops::Range;
use std::path::Path;

use toml::Spanned;

/// What kind of refusal a [`ConfigError`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The file could not be read (the OS error's kind).
    Io(std::io::ErrorKind),
    /// Not valid TOML, or a key missing, unknown or of the wrong type.
    Parse,
    /// A value that parsed but is not acceptable: outside its plausible range
    /// ([`Q`], [`Int`], ...), or failing a check that relates it to others.
    Invalid,
}

/// A configuration file refused: which file, where, which key and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{file}{}{}: {}{reason}",
    .line.map(|l| format!(":{l}")).unwrap_or_default(),
    .line.and(*.column).map(|c| format!(":{c}")).unwrap_or_default(),
    if .key.is_empty() { String::new() } else { format!("key `{}`: ", .key) }
)]
pub struct ConfigError {
    /// What kind of refusal.
    pub kind: ErrorKind,
    /// The file (or the name given for a string).
    pub file: String,
    /// 1-based line of the offending text, when known.
    pub line: Option<usize>,
    /// 1-based column (in characters) of the offending text, when known.
    pub column: Option<usize>,
    /// Dotted key path, e.g. `base.radius_m` (empty when the whole file is at fault).
    pub key: String,
    /// What is wrong, in words a person can act on.
    pub reason: String,
}

impl ConfigError {
    /// An error about the whole file or a key whose position is unknown.
    pub fn new(kind: ErrorKind, file: impl Into<String>, key: &str, reason: impl Display) -> Self {
        Self {
            kind,
            file: file.into(),
            line: None,
            column: None,
            key: key.to_string(),
            reason: reason.to_string(),
        }
    }
}

/// 1-based (line, column) of a byte offset in `text`. Lines end at `\n` (a
/// `\r` before it belongs to the line it ends); the column counts characters.
/// Offsets past the end are clamped to the end; an offset inside a multi-byte
/// character points at that character.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let bytes = text.as_bytes();
    let before = bytes.get(..offset).unwrap_or(bytes);
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let is_char_start = |b: &u8| b & 0xC0 != 0x80;
    let starts_before = before
        .get(line_start..)
        .unwrap_or_default()
        .iter()
        .filter(|b| is_char_start(b))
        .count();
    // Inside a character, its lead byte was counted already.
    let inside = bytes.get(before.len()).is_some_and(|b| !is_char_start(b));
    (line, starts_before + usize::from(!inside))
}

/// 1-based line of a byte offset in `text` (see [`line_col`]).
pub fn line_of(text: &str, offset: usize) -> usize {
    line_col(text, offset).0
}

/// The span of a dotted key path such as `legs[2].lvdt.channel` in `text`:
/// of the key itself if present, else of its deepest parent that is (for
/// checks made after parsing, which know the key but not its position).
/// `None` if the text does not parse or nothing of the path is there.
pub fn span_of_key(text: &str, key: &str) -> Option<Range<usize>> {
    use toml::de::{DeTable, DeValue};
    enum Seg<'k> {
        Key(&'k str),
        Index(usize),
    }
    let mut segs = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !name.is_empty() {
            segs.push(Seg::Key(name));
        }
        while let Some(stripped) = rest.strip_prefix('[') {
            let close = stripped.find(']').unwrap_or(stripped.len());
            if let Ok(i) = stripped[..close].parse() {
                segs.push(Seg::Index(i));
            }
            rest = stripped.get(close + 1..).unwrap_or("");
        }
    }
    let root = DeTable::parse(text).ok()?;
    let mut span = None;
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    let mut value: Option<&DeValue<'_>> = None;
    for seg in &segs {
        let next = match (seg, table, value) {
            (Seg::Key(k), Some(t), _) => t.get_key_value(*k).map(|(key, v)| (key.span(), v)),
            (Seg::Index(i), _, Some(DeValue::Array(a))) => a.get(*i).map(|v| (v.span(), v)),
            _ => None,
        };
        let Some((s, v)) = next else { break };
        span = Some(s);
        value = Some(v.get_ref());
        table = match v.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
    }
    span
}

/// The dotted key written on `line` (1-based), from the tree the parser
/// recovers around a syntax error; empty if none is.
fn key_on_line(text: &str, line: usize) -> String {
    use toml::de::{DeTable, DeValue};
    fn find(t: &DeTable<'_>, text: &str, line: usize, path: &str) -> Option<String> {
        for (k, v) in t.iter() {
            let here = if path.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{path}.{}", k.get_ref())
            };
            if line_of(text, k.span().start) == line {
                return Some(here);
            }
            let found = match v.get_ref() {
                DeValue::Table(t) => find(t, text, line, &here),
                DeValue::Array(a) => a.iter().enumerate().find_map(|(i, e)| match e.get_ref() {
                    DeValue::Table(t) => find(t, text, line, &format!("{here}[{i}]")),
                    _ => None,
                }),
                _ => None,
            };
            if found.is_some() {
                return found;
            }
        }
        None
    }
    let (root, _) = DeTable::parse_recoverable(text);
    find(root.get_ref(), text, line, "").unwrap_or_default()
}

/// Reads a config file to a string; a failure is an [`ErrorKind::Io`] error
/// naming the file.
pub fn read_file(path: impl AsRef<Path>) -> Result<String, ConfigError> {
    let path = path.as_ref();
    std::fs::read_to_string(path).map_err(|e| {
        ConfigError::new(
            ErrorKind::Io(e.kind()),
            path.display().to_string(),
            "",
            format!("cannot read the file: {e}"),
        )
    })
}

/// Reads the config file at `path` ([`read_file`]) and parses its text with
/// `parse`, given the text and the file's name (its path, displayed) for its
/// messages: the `load` of a config type in one call.
pub fn load_file<T>(
    path: impl AsRef<Path>,
    parse: impl FnOnce(&str, &str) -> Result<T, ConfigError>,
) -> Result<T, ConfigError> {
    let path = path.as_ref();
    let text = read_file(path)?;
    parse(&text, &path.display().to_string())
}

/// One file being checked: its name (for messages) and its text (to turn
/// spans into lines and columns).
#[derive(Debug, Clone, Copy)]
pub struct Ctx<'a> {
    /// The file's name, as it appears in errors.
    pub file: &'a str,
    /// The file's text.
    pub text: &'a str,
}

impl<'a> Ctx<'a> {
    /// A context for the file named `file` holding `text`.
    pub fn new(file: &'a str, text: &'a str) -> Self {
        Self { file, text }
    }

    /// An error of `kind` at `key`, located at the start of `span` when given.
    pub fn error(
        &self,
        kind: ErrorKind,
        key: &str,
        span: Option<Range<usize>>,
        reason: impl Display,
    ) -> ConfigError {
        let (line, column) = match span {
            Some(s) => {
                let (l, c) = line_col(self.text, s.start);
                (Some(l), Some(c))
            }
            None => (None, None),
        };
        ConfigError {
            kind,
            file: self.file.to_string(),
            line,
            column,
            key: key.to_string(),
            reason: reason.to_string(),
        }
    }

    /// An [`ErrorKind::Invalid`] error at `key`, located at `span` when given.
    pub fn invalid_at(
        &self,
        key: &str,
        span: Option<Range<usize>>,
        reason: impl Display,
    ) -> ConfigError {
        self.error(ErrorKind::Invalid, key, span, reason)
    }

    /// An [`ErrorKind::Invalid`] error for the value `v` of `key`.
    pub fn invalid<T>(&self, key: &str, v: &Spanned<T>, reason: impl Display) -> ConfigError {
        self.invalid_at(key, Some(v.span()), reason)
    }

    /// An [`ErrorKind::Invalid`] error at `key`, located where the key (or
    /// its deepest parent present) stands in the text ([`span_of_key`]).
    pub fn invalid_key(&self, key: &str, reason: impl Display) -> ConfigError {
        self.invalid_at(key, span_of_key(self.text, key), reason)
    }

    /// `Err` of [`Ctx::invalid_at`], for `return ctx.err(...)`.
    pub fn err<T>(
        &self,
        key: &str,
        span: Option<Range<usize>>,
        reason: impl Display,
    ) -> Result<T, ConfigError> {
        Err(self.invalid_at(key, span, reason))
    }

    /// The [`ErrorKind::Parse`] error for a parser error on this file's text
    /// at the dotted key `key`: its span gives line and column.
    pub fn toml_error(&self, key: &str, e: &toml::de::Error) -> ConfigError {
        let found;
        let key = match (key, e.span()) {
            ("", Some(s)) => {
                found = key_on_line(self.text, line_of(self.text, s.start));
                found.as_str()
            }
            _ => key,
        };
        self.error(ErrorKind::Parse, key, e.span(), e.message().trim())
    }

    /// Deserializes this file's text. A refusal is located by the parser's
    /// span, its key the path `serde_path_to_error` recorded: an
    /// [`ErrorKind::Parse`] error for bad TOML or a missing, unknown or
    /// mistyped key, [`ErrorKind::Invalid`] for a value a validator ([`Q`],
    /// [`Int`], ...) refused.
    pub fn parse<T: serde::de::DeserializeOwned>(&self) -> Result<T, ConfigError> {
        let de = toml::Deserializer::parse(self.text).map_err(|e| self.toml_error("", &e))?;
        plausible::take_refused();
        serde_path_to_error::deserialize(de).map_err(|e| {
            let kind = if plausible::take_refused() {
                ErrorKind::Invalid
            } else {
                ErrorKind::Parse
            };
            let (key, inner) = (dotted(e.path()), e.into_inner());
            self.error(kind, &key, inner.span(), inner.message().trim())
        })
    }
}

/// `a.b[2].c` from a recorded path, without `toml::Spanned`'s private fields.
fn dotted(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for seg in path.iter() {
        match seg {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } if !key.starts_with("$__") => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_and_last_line() {
        let t = "a = 1\nb = 22\nc = 333";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 4), (1, 5));
        // The '\n' ending line 1 is on line 1.
        assert_eq!(line_col(t, 5), (1, 6));
        assert_eq!(line_col(t, 6), (2, 1));
        let c = t.find("333").unwrap();
        assert_eq!(line_col(t, c), (3, 5));
        // End of text and past it: last line, after its last character.
        assert_eq!(line_col(t, t.len()), (3, 8));
        assert_eq!(line_col(t, t.len() + 100), (3, 8));
        assert_eq!(line_col("", 0), (1, 1));
        // A trailing newline opens a new (empty) line.
        assert_eq!(line_col("x\n", 2), (2, 1));
    }

    #[test]
    fn crlf_lines_and_columns() {
        let t = "a = 1\r\n[t]\r\nb = 2\r\n";
        let b = t.find('b').unwrap();
        assert_eq!(line_col(t, b), (3, 1));
        assert_eq!(line_col(t, b + 4), (3, 5));
        // The '\r' belongs to the line it ends.
        assert_eq!(line_col(t, t.find('\r').unwrap()), (1, 6));
    }

    #[test]
    fn columns_count_characters() {
        let t = "name = \"é€\" # ok\nx = 1";
        let o = t.find('#').unwrap();
        assert_eq!(line_col(t, o), (1, 13));
        // Inside a multi-byte character: that character's column.
        let e = t.find('€').unwrap();
        assert_eq!(line_col(t, e + 1), line_col(t, e));
    }

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Raw {
        t: T,
    }
    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct T {
        x: Spanned<f64>,
    }

    #[test]
    fn parser_errors_carry_file_line_key() {
        let text = "# head\n[t]\nx = \"one\"\n";
        let e = Ctx::new("f.toml", text).parse::<Raw>().unwrap_err();
        assert_eq!(e.kind, ErrorKind::Parse);
        assert_eq!(e.file, "f.toml");
        assert_eq!(e.line, Some(3));
        assert_eq!(e.key, "t.x");
        assert!(e.to_string().starts_with("f.toml:3:"), "{e}");
        let e = Ctx::new("f.toml", "[t]\nx = 1.0\ny = 2\n")
            .parse::<Raw>()
            .unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(e.reason.contains('y'), "{e}");
        let e = Ctx::new("f.toml", "[t\n").parse::<Raw>().unwrap_err();
        assert_eq!((e.kind, e.line), (ErrorKind::Parse, Some(1)));
    }

    #[test]
    fn invalid_values_and_display() {
        let text = "[t]\r\nx = -1.0\r\n";
        let ctx = Ctx::new("f.toml", text);
        let raw: Raw = ctx.parse().unwrap();
        let e = ctx.invalid("t.x", &raw.t.x, "must be positive");
        assert_eq!((e.line, e.column), (Some(2), Some(5)));
        assert_eq!(e.to_string(), "f.toml:2:5: key `t.x`: must be positive");
        let e: Result<(), _> = ctx.err("t", None, "missing");
        assert_eq!(e.unwrap_err().to_string(), "f.toml: key `t`: missing");
        let e = ConfigError::new(ErrorKind::Invalid, "g.toml", "", "empty");
        assert_eq!(e.to_string(), "g.toml: empty");
    }

    #[test]
    fn key_paths_are_found_in_tables_and_arrays() {
        const TEXT: &str = "a = 1\n[t]\nx = 2\n\n[[legs]]\nc = 1\n[[legs]]\nc = { d = 3 }\n";
        let line = |k: &str| span_of_key(TEXT, k).map(|s| line_of(TEXT, s.start));
        assert_eq!(line("a"), Some(1));
        assert_eq!(line("t.x"), Some(3));
        assert_eq!(line("legs[0].c"), Some(6));
        assert_eq!(line("legs[1].c.d"), Some(8));
        // A missing key falls back to its parent.
        assert_eq!(line("t.missing"), Some(2));
        assert_eq!(line("nothing"), None);
        assert_eq!(span_of_key("not toml [", "a"), None);
        let e = Ctx::new("f.toml", TEXT).invalid_key("legs[1].c.d", "too deep");
        assert_eq!(e.to_string(), "f.toml:8:7: key `legs[1].c.d`: too deep");
    }

    #[test]
    fn read_file_names_the_file() {
        let e = read_file("/nonexistent/dir/x.toml").unwrap_err();
        assert_eq!(e.kind, ErrorKind::Io(std::io::ErrorKind::NotFound));
        assert_eq!(e.file, "/nonexistent/dir/x.toml");
        assert!(
            e.to_string()
                .starts_with("/nonexistent/dir/x.toml: cannot read"),
            "{e}"
        );
    }
}
