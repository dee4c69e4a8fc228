//! The pre-shared key file (feature `std`): exactly [`KEY_LEN`] raw bytes
//! (`head -c 32 /dev/urandom > host.key && chmod 600 host.key`), a regular
//! file, not a symbolic link, owned by the user the controller runs as,
//! that neither its group nor others may read or write (a key others can
//! read authenticates nobody; one they can write lets them choose it; a
//! symlink's target, or a file another user owns, is one whose mode that
//! user can change). The key's bytes never appear in an error, a log or a
//! `Debug`.

use std::io::Read;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use crate::codec::{KEY_LEN, Key};

/// Why a key file was refused.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// The file cannot be opened or read.
    #[error("host key {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not a regular file.
    #[error("host key {path}: not a regular file")]
    NotAFile {
        /// The file.
        path: PathBuf,
    },
    /// A symbolic link (refused unfollowed: its target's mode and owner are
    /// not the link's).
    #[error(
        "host key {path}: a symbolic link; name the key file itself in auth.key_file (or --key)"
    )]
    Symlink {
        /// The link.
        path: PathBuf,
    },
    /// Owned by another user than the one the controller runs as.
    #[error(
        "host key {path}: owned by uid {owner}, not by the user this runs as (uid {user}); `chown {user} {path}`"
    )]
    Owner {
        /// The file.
        path: PathBuf,
        /// The file's owner.
        owner: u32,
        /// The effective user of this process.
        user: u32,
    },
    /// Group or others have access.
    #[error(
        "host key {path}: mode {mode:03o} gives its group or others access; `chmod 600 {path}` (readable by its owner only)"
    )]
    Permissions {
        /// The file.
        path: PathBuf,
        /// The permission bits found.
        mode: u32,
    },
    /// Not exactly [`KEY_LEN`] bytes.
    #[error(
        "host key {path}: {len} bytes, expected exactly {KEY_LEN} raw bytes (`head -c {KEY_LEN} /dev/urandom > {path}`)"
    )]
    Length {
        /// The file.
        path: PathBuf,
        /// Bytes found (at most one more than expected is read).
        len: usize,
    },
}

/// Load the key in `path`, refusing a symbolic link, a file another user
/// owns, one its group or others can access and one that is not exactly
/// [`KEY_LEN`] bytes.
pub fn load_key(path: impl AsRef<Path>) -> Result<Key, KeyError> {
    let path = path.as_ref();
    let io = |source| KeyError::Io {
        path: path.to_owned(),
        source,
    };
    // O_NOFOLLOW: the link itself is refused (ELOOP), checked on the file
    // opened, not on a name that could be swapped between check and open.
    let opened = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path);
    let mut file = match opened {
        Err(e) if e.raw_os_error() == Some(libc::ELOOP) => {
            return Err(KeyError::Symlink {
                path: path.to_owned(),
            });
        }
        r => r.map_err(io)?,
    };
    check_metadata(path, &file.metadata().map_err(io)?)?;
    let mut bytes = [0u8; KEY_LEN + 1];
    let mut len = 0;
    while len < bytes.len() {
        match file.read(&mut bytes[len..]).map_err(io)? {
            0 => break,
            n => len += n,
        }
    }
    let key = match <&[u8; KEY_LEN]>::try_from(&bytes[..len]) {
        Ok(k) => Key::new(k),
        Err(_) => {
            return Err(KeyError::Length {
                path: path.to_owned(),
                len,
            });
        }
    };
    bytes.fill(0);
    Ok(key)
}

/// Refuse what `meta` (of the key file opened at `path`) shows unfit: not a
/// regular file, owned by another user, or open to its group or others.
fn check_metadata(path: &Path, meta: &std::fs::Metadata) -> Result<(), KeyError> {
    if !meta.is_file() {
        return Err(KeyError::NotAFile {
            path: path.to_owned(),
        });
    }
    let user = crate::sys::effective_uid();
    if meta.uid() != user {
        return Err(KeyError::Owner {
            path: path.to_owned(),
            owner: meta.uid(),
            user,
        });
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(KeyError::Permissions {
            path: path.to_owned(),
            mode,
        });
    }
    Ok(())
}
