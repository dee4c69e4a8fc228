//! Single random mutations of every shipped config, met as a user meets them:
//! the mutated file in a copy of `configs/`, then the `cargo xtask` command
//! that reads it (`sim`, `sim --shape`, `sim --motion`, `sim --cueing`,
//! `sweep`) run on it as a subprocess with a wall-time bound, or, for
//! `rig.toml`, its loader (the rig binary needs hardware). Each mutation must end in a run that exits 0
//! having completed, a run that exits non-zero having stopped, or a refusal
//! naming the mutated file and a line; never a panic, a hang or exit 0 after
//! a stop. `config_mutations_end_well` runs a few per file in CI;
//! `cargo test -p xtask --test config_fuzz -- --ignored --nocapture` runs
//! 1000 and prints the counts (docs/configs.md).

mod common;

use common::copy_dir;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
/// Wall-time bound of one run; a run still going then is a hang.
const BOUND: Duration = Duration::from_secs(60);

/// The shipped configs, relative to `configs/`.
const FILES: &[&str] = &[
    "geometry.toml",
    "hydraulics.toml",
    "plant.toml",
    "controller.toml",
    "calibration.toml",
    "fuzzy_tuner.toml",
    "rig.toml",
    "sweep.toml",
    "tuned/controller.toml",
    "tuned/calibration.toml",
    "scenarios/paper-sine.toml",
    "scenarios/paper-step.toml",
    "scenarios/multi-axis.toml",
    "scenarios/paper-sine-1ms.toml",
    "scenarios/paper-step-1ms.toml",
    "scenarios/multi-axis-1ms.toml",
    "shaping.toml",
    "host.toml",
    "washout.toml",
    "motion/braking-lane-change.csv",
    "motion/ship-seaway.csv",
    "motion/random-test-signal.csv",
    "cueing/car-braking-lane-change.csv",
    "cueing/aircraft-takeoff.csv",
];

/// Values a mutated number becomes.
const VALUES: &[&str] = &[
    "0", "-1", "1e300", "-1e300", "1e-300", "nan", "inf", "-inf", "\"word\"", "true", "[]", "{}",
];

/// How one mutation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Outcome {
    /// Ran to the end, exit 0.
    Ran,
    /// A run stopped and the command exited non-zero.
    StoppedNonZero,
    /// Refused, naming the file and a line.
    RefusedLocated,
    /// Refused without naming the file and a line.
    RefusedUnlocated,
    /// A panic.
    Panic,
    /// Still running after [`BOUND`].
    Hang,
    /// Exit 0 although a run stopped.
    ZeroAfterStop,
}

impl Outcome {
    fn is_good(self) -> bool {
        matches!(
            self,
            Outcome::Ran | Outcome::StoppedNonZero | Outcome::RefusedLocated
        )
    }
}

/// One single mutation of `text`, described: of a `key = value` line of a
/// TOML file, or of one field of a data row of a CSV file.
fn mutate(text: &str, csv: bool, rng: &mut ChaCha8Rng) -> (String, String) {
    let lines: Vec<&str> = text.lines().collect();
    let keyed: Vec<usize> = (0..lines.len())
        .filter(|&i| {
            let l = lines[i].trim_start();
            let data = if csv {
                // A data row: not a comment, not the header (which names `time_s`).
                !l.is_empty() && !l.contains("time_s")
            } else {
                !l.starts_with('[') && l.contains(" = ")
            };
            !l.starts_with('#') && data
        })
        .collect();
    let pick = |rng: &mut ChaCha8Rng, n: usize| (rng.next_u64() % n.max(1) as u64) as usize;
    let join = |ls: Vec<String>| ls.join("\n") + "\n";
    match pick(rng, 10) {
        0..=5 if !keyed.is_empty() => {
            let i = keyed[pick(rng, keyed.len())];
            let v = VALUES[pick(rng, VALUES.len())];
            let mut out: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
            if csv {
                let mut fields: Vec<&str> = lines[i].split(',').collect();
                let f = pick(rng, fields.len());
                fields[f] = v;
                out[i] = fields.join(",");
                (join(out), format!("line {} field {f}: `{v}`", i + 1))
            } else {
                let (key, _) = lines[i].split_once(" = ").unwrap_or((lines[i], ""));
                out[i] = format!("{key} = {v}");
                (join(out), format!("line {}: `{key} = {v}`", i + 1))
            }
        }
        8 => {
            let mut cut = pick(rng, text.len());
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            (text[..cut].to_string(), format!("truncated at byte {cut}"))
        }
        _ => {
            let mut at = pick(rng, text.len());
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            let garbage = ["\u{0}\u{1}\u{7f}", "]]][[", "= =", "\"\"\"", "\u{feff}x"];
            let g = garbage[pick(rng, garbage.len())];
            let out = format!("{}{g}{}", &text[..at], &text[at..]);
            (out, format!("{g:?} inserted at byte {at}"))
        }
    }
}

/// Runs `cmd`, killing it after [`BOUND`]: `None` if it had to be killed.
fn run_bounded(cmd: &mut Command) -> Option<(bool, String)> {
    let dir = tempfile::tempdir().unwrap();
    let (out, err) = (dir.path().join("out"), dir.path().join("err"));
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > BOUND {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let text = std::fs::read_to_string(out).unwrap_or_default()
        + &std::fs::read_to_string(err).unwrap_or_default();
    Some((status.success(), text))
}

/// Whether `text` names `file` followed by `:LINE`.
fn located(text: &str, file: &Path) -> bool {
    let name = file.display().to_string();
    text.match_indices(&name).any(|(i, _)| {
        let rest = &text[i + name.len()..];
        rest.strip_prefix(':')
            .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit()))
    })
}

/// Loads `rig.toml` as `afc-rig` does (in process: the rig binary needs hardware).
fn rig_outcome(path: &Path) -> (Outcome, String) {
    let r = std::panic::catch_unwind(|| rig_config::RigConfig::load(path).map(|_| ()));
    match r {
        Err(_) => (Outcome::Panic, "panicked".into()),
        Ok(Ok(())) => (Outcome::Ran, String::new()),
        Ok(Err(e)) if e.line.is_some() => (Outcome::RefusedLocated, e.to_string()),
        Ok(Err(e)) => (Outcome::RefusedUnlocated, e.to_string()),
    }
}

/// Runs the command that reads `rel` on the config copy in `dir`.
fn outcome(dir: &Path, rel: &str) -> (Outcome, String) {
    let file = dir.join(rel);
    if rel == "rig.toml" {
        return rig_outcome(&file);
    }
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_xtask"));
    let out = dir.join("out");
    if rel == "sweep.toml" {
        cmd.args([
            "sweep",
            "--draws",
            "1",
            "--scenario",
            "paper-sine",
            "--controller",
            "afc",
        ]);
        cmd.args(["--duration", "0.2", "--no-calibrate", "--no-plots"]);
        cmd.arg("--sweep").arg(&file);
    } else {
        cmd.args([
            "sim",
            "--controller",
            "afc",
            "--no-plots",
            "--no-timeseries",
        ]);
        let short = ["--duration", "0.3"];
        let step = ["--scenario", "paper-step", "--duration", "0.3"];
        match rel {
            r if r.starts_with("scenarios/") => cmd.arg("--scenario").arg(&file),
            // The tuned pair is used together (docs/results.md): the tuned
            // controller needs the tuned calibration's [valve] section.
            "tuned/controller.toml" | "tuned/calibration.toml" => cmd
                .args(step)
                .arg("--controller-config")
                .arg(dir.join("tuned/controller.toml"))
                .arg("--calibration")
                .arg(dir.join("tuned/calibration.toml")),
            "shaping.toml" => cmd.args(step).arg("--shape"),
            "host.toml" => cmd
                .args(short)
                .arg("--motion")
                .arg(dir.join("motion/braking-lane-change.csv")),
            "washout.toml" => cmd
                .arg("--cueing")
                .arg(dir.join("cueing/car-braking-lane-change.csv")),
            r if r.starts_with("motion/") => cmd.args(short).arg("--motion").arg(&file),
            r if r.starts_with("cueing/") => cmd.arg("--cueing").arg(&file),
            _ => cmd.args(step),
        };
    }
    cmd.arg("--configs").arg(dir).arg("--out").arg(&out);
    let Some((ok, text)) = run_bounded(&mut cmd) else {
        return (Outcome::Hang, String::new());
    };
    // An unplanned stop, as the table, the sweep, the cueing run or the
    // motion run says it (no shipped scenario plans one).
    let stopped = [
        "  STOPPED: ",
        "stopped before the end",
        "did not end as their scenario expects",
    ]
    .iter()
    .any(|s| text.contains(s));
    let o = match (ok, stopped) {
        _ if text.contains("panicked at") => Outcome::Panic,
        (true, true) => Outcome::ZeroAfterStop,
        (true, false) => Outcome::Ran,
        (false, true) => Outcome::StoppedNonZero,
        (false, false) if located(&text, &file) => Outcome::RefusedLocated,
        (false, false) => Outcome::RefusedUnlocated,
    };
    (o, text)
}

/// `n` mutations per file from `seed`: the count of each outcome, and the
/// mutations that ended badly.
fn campaign(
    per_file: usize,
    seed: u64,
) -> (std::collections::BTreeMap<Outcome, usize>, Vec<String>) {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    // The mutations in one fixed order from the seed, then run on
    // `CONFIG_FUZZ_THREADS` workers (default 1): the counts do not depend on it.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let shipped = PathBuf::from(ROOT).join("configs");
    let mut jobs = Vec::new();
    for rel in FILES {
        let text = std::fs::read_to_string(shipped.join(rel)).unwrap();
        for _ in 0..per_file {
            let (mutated, what) = mutate(&text, rel.ends_with(".csv"), &mut rng);
            jobs.push((*rel, mutated, what));
        }
    }
    let threads = std::env::var("CONFIG_FUZZ_THREADS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(1_usize)
        .max(1);
    let next = AtomicUsize::new(0);
    let results = Mutex::new((std::collections::BTreeMap::new(), Vec::new()));
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| {
                while let Some((rel, mutated, what)) =
                    jobs.get(next.fetch_add(1, Ordering::Relaxed))
                {
                    let tmp = tempfile::tempdir().unwrap();
                    copy_dir(&shipped, tmp.path());
                    std::fs::write(tmp.path().join(rel), mutated).unwrap();
                    let (o, said) = outcome(tmp.path(), rel);
                    let mut r = results.lock().unwrap();
                    *r.0.entry(o).or_insert(0) += 1;
                    if std::env::var_os("CONFIG_FUZZ_PROGRESS").is_some() {
                        // A long campaign's counts so far, one line per mutation.
                        eprintln!("{rel}, {what}: {o:?}; so far {:?}", r.0);
                    }
                    if !o.is_good() {
                        let tail: String =
                            said.lines().rev().take(3).collect::<Vec<_>>().join(" | ");
                        r.1.push(format!("{rel}, {what}: {o:?}: {tail}"));
                    }
                }
            });
        }
    });
    results.into_inner().unwrap()
}

#[test]
fn config_mutations_end_well() {
    let (counts, bad) = campaign(1, 11);
    assert!(bad.is_empty(), "{counts:?}\n{}", bad.join("\n"));
    assert!(counts.values().sum::<usize>() == FILES.len());
}

// 1000 mutations take minutes on 2 cores.
#[test]
#[ignore]
fn thousand_config_mutations() {
    let per_file = 1000_usize.div_ceil(FILES.len());
    let (counts, bad) = campaign(per_file, 2026);
    println!("{} mutations: {counts:?}", per_file * FILES.len());
    for b in &bad {
        println!("BAD {b}");
    }
    assert!(
        bad.is_empty(),
        "{} bad of {}",
        bad.len(),
        per_file * FILES.len()
    );
}
