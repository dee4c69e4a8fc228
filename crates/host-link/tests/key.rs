//! The key file: a key readable by its group or others, of the wrong
//! length, or missing, is refused with an error that names the file and
//! the fix and never the key; a good one authenticates like the same bytes.

use std::os::unix::fs::PermissionsExt;

use host_link::codec::{self, FromHost, Key, Start};
use host_link::{KeyError, load_key};

fn write(dir: &std::path::Path, name: &str, bytes: &[u8], mode: u32) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
    p
}

#[test]
fn a_key_file_others_can_read_or_of_the_wrong_length_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let secret = [0x5a; codec::KEY_LEN];
    for mode in [0o644, 0o640, 0o604, 0o620, 0o602] {
        let p = write(dir.path(), "loose.key", &secret, mode);
        let e = load_key(&p).unwrap_err();
        assert!(
            matches!(e, KeyError::Permissions { mode: m, .. } if m == mode),
            "{mode:o}: {e}"
        );
        let text = e.to_string();
        assert!(
            text.contains("chmod 600") && text.contains("loose.key"),
            "{text}"
        );
    }
    for len in [0, 16, 31, 33, 64] {
        let p = write(dir.path(), "short.key", &vec![0x5a; len], 0o600);
        let e = load_key(&p).unwrap_err();
        assert!(matches!(e, KeyError::Length { .. }), "{len}: {e}");
        // Never the key's bytes in the message.
        assert!(!e.to_string().contains("5a") && !e.to_string().contains("90,"));
    }
    assert!(matches!(
        load_key(dir.path().join("absent.key")),
        Err(KeyError::Io { .. })
    ));
    assert!(matches!(
        load_key(dir.path()),
        Err(KeyError::NotAFile { .. })
    ));
    // 0600 and 0400 load, and the key is the file's bytes.
    for mode in [0o600, 0o400] {
        let p = write(dir.path(), &format!("good{mode:o}.key"), &secret, mode);
        let key = load_key(&p).unwrap();
        assert!(key.authenticates());
        let mut b = [0u8; codec::START_LEN];
        let st = Start {
            host_nonce: 1,
            host_time_us: 2,
        };
        codec::encode_start(&st, &Key::new(&secret), &mut b);
        assert_eq!(codec::decode_from_host(&b, &key), Ok(FromHost::Start(st)));
    }
}

#[test]
fn a_symlink_to_a_good_key_file_and_a_file_another_user_owns_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let secret = [0x5a; codec::KEY_LEN];
    let good = write(dir.path(), "good.key", &secret, 0o600);
    assert!(load_key(&good).is_ok());
    let link = dir.path().join("link.key");
    std::os::unix::fs::symlink(&good, &link).unwrap();
    let e = load_key(&link).unwrap_err();
    assert!(matches!(e, KeyError::Symlink { .. }), "{e}");
    assert!(e.to_string().contains("link.key"), "{e}");
    // Another owner: only a privileged test can make that file.
    let theirs = write(dir.path(), "theirs.key", &secret, 0o600);
    match std::os::unix::fs::chown(&theirs, Some(65534), None) {
        Ok(()) => {
            let e = load_key(&theirs).unwrap_err();
            assert!(matches!(e, KeyError::Owner { owner: 65534, .. }), "{e}");
            assert!(e.to_string().contains("chown"), "{e}");
        }
        Err(e) => eprintln!("not privileged ({e}): the owner check is not exercised here"),
    }
}
