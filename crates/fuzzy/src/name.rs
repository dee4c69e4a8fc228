//! Fixed-capacity names for variables, terms and systems (no heap).

use core::fmt;

/// Longest name, in bytes, that a variable, term or system may carry.
pub const MAX_NAME_LEN: usize = 32;

/// A short identifier stored inline: `[A-Za-z_][A-Za-z0-9_]*`, at most
/// [`MAX_NAME_LEN`] bytes.
///
/// The character set is the one that fuzzylite's FLL and MATLAB's `.fis` both
/// accept as an identifier, so every name survives an export unchanged.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Name {
    bytes: [u8; MAX_NAME_LEN],
    len: u8,
}

/// Why a string is not a valid [`Name`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameError {
    /// The string is empty.
    Empty,
    /// The string is longer than [`MAX_NAME_LEN`] bytes.
    TooLong,
    /// The string holds a character outside `[A-Za-z0-9_]` or starts with a digit.
    BadCharacter,
}

impl NameError {
    /// A human-readable reason.
    pub const fn reason(self) -> &'static str {
        match self {
            NameError::Empty => "a name must not be empty",
            NameError::TooLong => "a name must be at most 32 bytes long",
            NameError::BadCharacter => {
                "a name must match [A-Za-z_][A-Za-z0-9_]* (letters, digits, underscore; no leading digit)"
            }
        }
    }
}

impl Name {
    /// The empty placeholder name (used for unused slots).
    pub const EMPTY: Name = Name {
        bytes: [0; MAX_NAME_LEN],
        len: 0,
    };

    /// Builds a name, refusing empty, over-long or non-identifier strings.
    pub fn new(s: &str) -> Result<Name, NameError> {
        let b = s.as_bytes();
        if b.is_empty() {
            return Err(NameError::Empty);
        }
        if b.len() > MAX_NAME_LEN {
            return Err(NameError::TooLong);
        }
        let first_ok = b[0].is_ascii_alphabetic() || b[0] == b'_';
        if !first_ok || !b.iter().all(|c| c.is_ascii_alphanumeric() || *c == b'_') {
            return Err(NameError::BadCharacter);
        }
        let mut bytes = [0; MAX_NAME_LEN];
        bytes[..b.len()].copy_from_slice(b);
        Ok(Name {
            bytes,
            len: b.len() as u8,
        })
    }

    /// The name as a string slice.
    pub fn as_str(&self) -> &str {
        let len = usize::from(self.len).min(MAX_NAME_LEN);
        // Only ASCII is ever stored, so this cannot fail; fall back to "" anyway.
        core::str::from_utf8(&self.bytes[..len]).unwrap_or("")
    }
}

impl fmt::Display for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl PartialEq<str> for Name {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<&str> for Name {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}
