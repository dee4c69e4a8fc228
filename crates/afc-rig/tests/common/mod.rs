//! What the HIL tests of a motion source share: a work directory with a
//! fresh calibration and the shipped rig.toml using it, and the simulated
//! plant served (`afc-rig serve-sim`) in lock-step.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use hal_traits::LEGS;

mod workdir;

/// The binary under test, unmodified.
pub const BIN: &str = env!("CARGO_BIN_EXE_afc-rig");

/// The shipped configs.
pub fn configs() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs"))
}

/// A work directory with a fresh nominal calibration and the shipped rig.toml using it.
pub fn workdir() -> tempfile::TempDir {
    workdir_with(|_| {})
}

/// As [`workdir`], with `edit` applied to the rig.toml (its calibration
/// file already set to the fresh one).
pub fn workdir_with(edit: impl FnOnce(&mut toml::Table)) -> tempfile::TempDir {
    workdir::fresh_workdir(&configs(), edit)
}

/// Copy the directory `from` (recursively) to `to`, e.g. the shipped
/// configs into a test's own copy to edit.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// Serve the plant for `dir`'s rig.toml with the configs of `configs`;
/// returns once the tree and its socket are up.
pub fn serve(dir: &Path, configs: &Path) -> Child {
    serve_injecting(dir, configs, &[])
}

/// [`serve`] with `--inject KIND:LEG@T_S` faults.
pub fn serve_injecting(dir: &Path, configs: &Path, inject: &[&str]) -> Child {
    serve_sim(dir, configs, &[], inject, Stdio::null())
}

/// Start `afc-rig serve-sim` for `dir`'s rig.toml with `configs`, the
/// extra `args` (a scenario, `--start-at-scenario`) and `--inject`ed faults,
/// its stderr to `stderr`; returns once the tree and its socket are up.
pub fn serve_sim(
    dir: &Path,
    configs: &Path,
    args: &[&str],
    inject: &[&str],
    stderr: Stdio,
) -> Child {
    let mut cmd = Command::new(BIN);
    cmd.arg("serve-sim")
        .arg("--configs")
        .arg(configs)
        .arg("--rig")
        .arg(dir.join("rig.toml"))
        .arg("--tree")
        .arg(dir.join("tree"))
        .args(args)
        .args(["--max-s", "120"]);
    for i in inject {
        cmd.args(["--inject", i]);
    }
    let child = cmd.stdout(Stdio::null()).stderr(stderr).spawn().unwrap();
    let t = Instant::now();
    while !(dir.join("tree/sys/lockstep.sock").exists() && dir.join("tree/rig.toml").exists()) {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "serve-sim did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// A per-cycle log (CSV): the header's columns and the rows.
pub struct Log {
    head: Vec<String>,
    /// The rows, as numbers (NaN where a cell is not one).
    pub rows: Vec<Vec<f64>>,
}

impl Log {
    /// Read `path`.
    pub fn read(path: &Path) -> Log {
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        let head = lines
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|c| c.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Log { head, rows }
    }

    /// The column named `name`.
    pub fn col(&self, name: &str) -> usize {
        self.head
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.head))
    }
}

/// Serve paper-sine from its first pose with `inject`; returns once the
/// tree is up.
pub fn serve_at_scenario(dir: &Path, inject: &[&str]) -> Child {
    let args = ["--scenario", "paper-sine-1ms", "--start-at-scenario"];
    serve_sim(dir, &configs(), &args, inject, Stdio::null())
}

/// `afc-rig run` of paper-sine (held at the end, the per-cycle log at
/// `run.csv`) against the tree served for `dir`.
pub fn run_cmd(dir: &Path) -> Command {
    let mut c = Command::new(BIN);
    c.args(["run", "--scenario", "paper-sine-1ms", "--hold-at-end"])
        .args(["--model-error", "0.2", "--log"])
        .arg(dir.join("run.csv"))
        .arg("--configs")
        .arg(configs())
        .arg("--rig")
        .arg(dir.join("tree/rig.toml"));
    c
}

/// `afc-rig` with `args`, the shipped configs and the rig.toml at `rig`
/// (the served tree's, or the work directory's when no plant is served).
pub fn afc_rig(args: &[&str], rig: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .arg("--configs")
        .arg(configs())
        .arg("--rig")
        .arg(rig)
        .output()
        .unwrap()
}

/// `afc-rig accept` with `args` against the plant served for `dir`, its
/// reports in `dir/accept`: the server (to finish or end) and the output.
pub fn accept_served(dir: &Path, args: &[&str]) -> (Child, Output) {
    let server = serve(dir, &configs());
    let out_dir = dir.join("accept");
    let args = [&["accept"], args, &["--out", out_dir.to_str().unwrap()]].concat();
    (server, afc_rig(&args, &dir.join("tree/rig.toml")))
}

/// Wait for serve-sim to end (the loop gone), successfully.
pub fn finish(mut server: Child) {
    let t = Instant::now();
    loop {
        if let Some(s) = server.try_wait().unwrap() {
            assert!(s.success(), "serve-sim failed: {s}");
            return;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "serve-sim did not finish"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `tree/truth.csv` as named columns of numbers.
pub struct Truth {
    head: Vec<String>,
    /// The rows (tick first).
    pub rows: Vec<Vec<f64>>,
}

impl Truth {
    /// `dir/tree/truth.csv`.
    pub fn read(dir: &Path) -> Truth {
        let text = std::fs::read_to_string(dir.join("tree/truth.csv")).unwrap();
        let mut lines = text.lines();
        let head = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
            .collect();
        Truth { head, rows }
    }
    pub fn col(&self, name: &str) -> usize {
        self.head
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in the truth"))
    }
    pub fn get(&self, row: &[f64], name: &str) -> f64 {
        row[self.col(name)]
    }
    pub fn legs(&self, row: &[f64]) -> [f64; LEGS] {
        std::array::from_fn(|i| self.get(row, &format!("true_leg_m_{}", i + 1)))
    }
    pub fn at(&self, tick: u64) -> &[f64] {
        self.rows
            .iter()
            .find(|r| r[0] as u64 == tick)
            .unwrap_or_else(|| panic!("no tick {tick} in the truth"))
    }
    /// The largest true leg travel from `from` over the rows of `ticks`, m.
    pub fn travel_m(&self, from: u64, ticks: std::ops::RangeInclusive<u64>) -> f64 {
        let l0 = self.legs(self.at(from));
        self.rows
            .iter()
            .filter(|r| ticks.contains(&(r[0] as u64)))
            .flat_map(|r| {
                let l = self.legs(r);
                (0..LEGS).map(move |i| (l[i] - l0[i]).abs())
            })
            .fold(0.0, f64::max)
    }
    /// The largest true leg travel from the first row over the whole trace, m.
    pub fn max_travel_m(&self) -> f64 {
        let first = self.rows[0][0] as u64;
        let last = self.rows.last().map_or(first, |r| r[0] as u64);
        self.travel_m(first, first..=last)
    }
    /// The valve enable is off at the last step.
    pub fn assert_disabled_at_end(&self) {
        let last = self.rows.last().unwrap();
        assert_eq!(self.get(last, "enabled"), 0.0, "enable still on at the end");
    }
    /// Whether the spools ever saw the valve enable.
    pub fn ever_live(&self) -> bool {
        self.rows.iter().any(|r| self.get(r, "valves_live") != 0.0)
    }
    /// Every true leg length inside `[lo, hi]` at every step.
    pub fn assert_inside(&self, [lo, hi]: [f64; 2]) {
        for r in &self.rows {
            for (i, l) in self.legs(r).iter().enumerate() {
                assert!(
                    (lo..=hi).contains(l),
                    "tick {}: leg {} at {l:.4} m, past its end stop [{lo}, {hi}]",
                    r[0],
                    i + 1
                );
            }
        }
    }
}

/// The binary's run report after a fault (its `afc-rig: FAULT` line) in
/// `msg`.
pub fn fault_report(msg: &str) -> &str {
    msg.lines()
        .find(|l| l.starts_with("afc-rig: FAULT"))
        .unwrap_or_else(|| panic!("no run report: {msg}"))
}

/// The log's first trip: its tick and its reason.
pub fn first_trip(dir: &Path) -> (u64, String) {
    let text = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let head = split_csv(lines.next().unwrap());
    let tick = head.iter().position(|h| h == "tick").unwrap();
    let trip = head.iter().position(|h| h == "trip").unwrap();
    lines
        .map(split_csv)
        .find(|r| !r[trip].is_empty())
        .map(|r| (r[tick].parse().unwrap(), r[trip].clone()))
        .expect("no trip in the log")
}

/// One CSV line's cells (a quoted cell may hold commas).
pub fn split_csv(l: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in l.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// A command's stdout and stderr.
pub fn text(out: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}
