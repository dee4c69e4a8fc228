//! Config-file errors that name the file, the key and the line.
//!
//! Parsing (syntax, types, unknown keys) is serde's job and `toml` reports the
//! line itself. Checks that come after parsing (a channel that does not exist,
//! a limit of the wrong sign) know the key path; [`line_of`] finds that key's
//! line in the text so that the error points at it too.

use std::fmt;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seg {
    /// A table key.
    Key(String),
    /// An array index (0-based).
    Index(usize),
}

/// A dotted key path such as `legs[2].lvdt.channel`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct KeyPath(pub Vec<Seg>);

impl KeyPath {
    /// Parse `a.b[2].c` into segments.
    pub fn parse(s: &str) -> KeyPath {
        let mut segs = Vec::new();
        for part in s.split('.') {
            let mut rest = part;
            if let Some(open) = rest.find('[') {
                let (key, idx) = rest.split_at(open);
                if !key.is_empty() {
                    segs.push(Seg::Key(key.to_string()));
                }
                rest = idx;
                while let Some(stripped) = rest.strip_prefix('[') {
                    let close = stripped.find(']').unwrap_or(stripped.len());
                    if let Ok(i) = stripped[..close].parse() {
                        segs.push(Seg::Index(i));
                    }
                    rest = stripped.get(close + 1..).unwrap_or("");
                }
            } else if !rest.is_empty() {
                segs.push(Seg::Key(rest.to_string()));
            }
        }
        KeyPath(segs)
    }
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for s in &self.0 {
            match s {
                Seg::Key(k) => {
                    if !first {
                        f.write_str(".")?;
                    }
                    f.write_str(k)?;
                }
                Seg::Index(i) => write!(f, "[{i}]")?,
            }
            first = false;
        }
        Ok(())
    }
}

/// 1-based line of the deepest part of `path` that exists in `text` (the key
/// itself if present, else its closest parent). `None` if the text does not
/// parse or nothing of the path is there.
pub fn line_of(text: &str, path: &KeyPath) -> Option<usize> {
    let root = DeTable::parse(text).ok()?;
    let mut span: Option<core::ops::Range<usize>> = None;
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    let mut value: Option<&DeValue<'_>> = None;
    for seg in &path.0 {
        let next = match (seg, table, value) {
            (Seg::Key(k), Some(t), _) => {
                t.get_key_value(k.as_str()).map(|(key, v)| (key.span(), v))
            }
            (Seg::Index(i), _, Some(DeValue::Array(a))) => a.get(*i).map(|v| (v.span(), v)),
            _ => None,
        };
        let Some((s, v)) = next else { break };
        span = Some(s);
        match v.get_ref() {
            DeValue::Table(t) => {
                table = Some(t);
                value = Some(v.get_ref());
            }
            other => {
                table = None;
                value = Some(other);
            }
        }
    }
    let start = span?.start;
    Some(text.get(..start)?.matches('\n').count() + 1)
}

/// A config file that could not be used: which file, where, and why.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not fit the schema (the message from
    /// `toml` names line, column and key).
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A value parsed but is not acceptable.
    #[error("{}{}: `{key}`: {reason}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key, e.g. `legs[2].lvdt.channel`.
        key: String,
        /// 1-based line of the key, where it could be found.
        line: Option<usize>,
        /// Why the value is refused.
        reason: String,
    },
}

/// Builds [`ConfigError::Invalid`] for one file with the key's line looked up.
#[derive(Debug, Clone, Copy)]
pub struct Checker<'a> {
    /// The file's path (for messages).
    pub path: &'a Path,
    /// The file's text.
    pub text: &'a str,
}

impl Checker<'_> {
    /// An `Invalid` error for `key` with `reason`.
    pub fn invalid(&self, key: &str, reason: impl Into<String>) -> ConfigError {
        let kp = KeyPath::parse(key);
        ConfigError::Invalid {
            path: self.path.to_path_buf(),
            line: line_of(self.text, &kp),
            key: kp.to_string(),
            reason: reason.into(),
        }
    }

    /// Parse the text with serde, mapping errors to [`ConfigError::Parse`].
    pub fn parse<T: serde::de::DeserializeOwned>(&self) -> Result<T, ConfigError> {
        toml::from_str(self.text).map_err(|e| ConfigError::Parse {
            path: self.path.to_path_buf(),
            message: e.to_string(),
        })
    }
}

/// Read a file to a string with [`ConfigError::Io`] on failure.
pub fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "a = 1\n[t]\nx = 2\n\n[[legs]]\nc = 1\n[[legs]]\nc = { d = 3 }\n";

    #[test]
    fn key_paths_round_trip() {
        let k = KeyPath::parse("legs[1].c.d");
        assert_eq!(k.to_string(), "legs[1].c.d");
        assert_eq!(k.0.len(), 4);
    }

    #[test]
    fn lines_are_found() {
        assert_eq!(line_of(TEXT, &KeyPath::parse("a")), Some(1));
        assert_eq!(line_of(TEXT, &KeyPath::parse("t.x")), Some(3));
        assert_eq!(line_of(TEXT, &KeyPath::parse("legs[0].c")), Some(6));
        assert_eq!(line_of(TEXT, &KeyPath::parse("legs[1].c.d")), Some(8));
        // A missing key falls back to its parent.
        assert_eq!(line_of(TEXT, &KeyPath::parse("t.missing")), Some(2));
        assert_eq!(line_of(TEXT, &KeyPath::parse("nothing")), None);
    }
}
