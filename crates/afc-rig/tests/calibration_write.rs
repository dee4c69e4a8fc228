//! The calibration file's writer (`afc_rig::app::calibration_file::write_atomic`, what
//! `calibrate` and `identify` write with) killed at every system call: the
//! file is always the old or the new one, complete, and `.prev` always the
//! older or the previous one, complete (never empty). The kill is injected
//! with `strace -e inject=SYSCALL:signal=KILL:when=N` into a child running
//! one write; skipped, saying so, where strace is not installed.

use std::path::Path;
use std::process::Command;

const CHILD: &str = "AFC_RIG_WRITE_ATOMIC_CHILD";

const OLDER: &str = "older calibration\n";
const OLD: &str = "old calibration\n";
const NEW: &str = "new calibration\n";

/// The child: one write of `NEW` over the file the variable names.
#[test]
fn child_write() {
    if let Ok(p) = std::env::var(CHILD) {
        afc_rig::app::calibration_file::write_atomic(Path::new(&p), NEW).unwrap();
    }
}

#[test]
fn a_kill_at_any_system_call_of_the_write_leaves_both_files_complete() {
    if Command::new("strace").arg("-V").output().is_err() {
        eprintln!("SKIPPED: strace is not installed");
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let mut kills = 0;
    for syscall in [
        "openat",
        "write",
        "fsync",
        "rename",
        "renameat",
        "renameat2",
        "read",
        "close",
        "statx",
        "newfstatat",
        "fstat",
        "lseek",
        "fchmod",
        "ftruncate",
    ] {
        for n in 1.. {
            let d = tempfile::tempdir().unwrap();
            let p = d.path().join("calibration.toml");
            std::fs::write(&p, OLD).unwrap();
            std::fs::write(d.path().join("calibration.toml.prev"), OLDER).unwrap();
            let out = Command::new("strace")
                .args(["-f", "-qq", "-o", "/dev/null", "-e"])
                .arg(format!("inject={syscall}:signal=KILL:when={n}"))
                .arg(&exe)
                .args(["--exact", "child_write", "--test-threads=1"])
                .env(CHILD, &p)
                .output()
                .unwrap();
            let now = std::fs::read_to_string(&p).unwrap();
            let prev = std::fs::read_to_string(d.path().join("calibration.toml.prev")).unwrap();
            assert!(
                now == OLD || now == NEW,
                "killed at {syscall} #{n}: the file holds {now:?}"
            );
            assert!(
                prev == OLDER || prev == OLD,
                "killed at {syscall} #{n}: .prev holds {prev:?}"
            );
            // The new file in place means the previous one was kept first.
            if now == NEW {
                assert_eq!(prev, OLD, "killed at {syscall} #{n}");
            }
            if out.status.success() {
                // No n-th call of this syscall: the write ran to its end.
                assert_eq!(now, NEW);
                assert_eq!(prev, OLD);
                break;
            }
            kills += 1;
            assert!(n < 10_000, "{syscall}: never ran to its end");
        }
    }
    eprintln!("write_atomic killed at {kills} system calls: both files complete every time");
    assert!(kills > 20, "{kills}");
}
