//! The per-draw table of `cargo xtask sweep` (one [`Record`] per draw,
//! scenario and controller; `draws.csv` written and read through it) and the
//! summary computed from it: percentiles, worst, beat fractions, failures by
//! reason, and the parameters the error depends on most (Spearman rank
//! correlation). The summary is a pure function of the sorted records, which
//! is what makes merged shards equal one run to the bit.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::config::Draw;
use crate::manifest::Manifest;
use sim_harness::run::Metrics;

/// The metric columns of a record, in table order.
pub const METRICS: [&str; 9] = [
    "leg_error_rms_mm",
    "leg_error_max_mm",
    "measured_leg_error_rms_mm",
    "position_error_rms_mm",
    "position_error_max_mm",
    "attitude_error_rms_mrad",
    "attitude_error_max_mrad",
    "valve_rms_v",
    "saturation_fraction",
];

/// One run of a sweep: the draw, what ran, and its metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Draw index.
    pub k: u64,
    /// Scenario.
    pub scenario: String,
    /// Controller.
    pub controller: String,
    /// Control period, s.
    pub period_s: f64,
    /// Whether the run finished.
    pub completed: bool,
    /// Why not (empty when it did).
    pub failure: String,
    /// The values of [`METRICS`] (NaN when the run never started).
    pub metrics: [f64; 9],
    /// Wall time of the run, s (not in the summary).
    pub wall_s: f64,
    /// The draw's noise seed.
    pub noise_seed: u64,
    /// The draw's parameters ([`Draw::names`]).
    pub params: Vec<f64>,
}

impl Record {
    /// A record of draw `d` without metrics yet.
    pub fn new(d: &Draw, scenario: &str, controller: &str, period_s: f64) -> Self {
        Record {
            k: d.k,
            scenario: scenario.into(),
            controller: controller.into(),
            period_s,
            completed: false,
            failure: String::new(),
            metrics: [f64::NAN; 9],
            wall_s: 0.0,
            noise_seed: d.noise_seed,
            params: d.values(),
        }
    }

    /// Take the metrics of a run (a run the loop stopped is a failure).
    pub fn set_metrics(&mut self, m: &Metrics) {
        self.metrics = [
            m.leg_error_rms_mm,
            m.leg_error_max_mm,
            m.measured_leg_error_rms_mm,
            m.position_error_rms_mm,
            m.position_error_max_mm,
            m.attitude_error_rms_mrad,
            m.attitude_error_max_mrad,
            m.valve_rms_v,
            m.saturation_fraction,
        ];
        self.completed = m.completed;
        if let Some(e) = &m.error {
            self.fail(e);
        }
    }

    /// Mark failed with `reason` (kept on one CSV field).
    pub fn fail(&mut self, reason: &str) {
        self.completed = false;
        self.failure = reason.replace([',', '\n', '\r'], ";").replace('"', "'");
    }

    /// The leg error RMS, mm.
    pub fn leg_rms(&self) -> f64 {
        self.metrics[0]
    }
}

/// Write `draws.csv`.
pub fn write_csv(path: &Path, recs: &[Record]) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let mut head: Vec<String> = [
        "k",
        "scenario",
        "controller",
        "period_s",
        "completed",
        "failure",
    ]
    .map(String::from)
    .to_vec();
    head.extend(METRICS.map(String::from));
    head.push("wall_s".into());
    head.push("noise_seed".into());
    head.extend(Draw::names());
    writeln!(w, "{}", head.join(","))?;
    for r in recs {
        let mut f = vec![
            r.k.to_string(),
            r.scenario.clone(),
            r.controller.clone(),
            format!("{}", r.period_s),
            r.completed.to_string(),
            r.failure.clone(),
        ];
        f.extend(r.metrics.iter().map(|x| format!("{x}")));
        f.push(format!("{}", r.wall_s));
        f.push(r.noise_seed.to_string());
        f.extend(r.params.iter().map(|x| format!("{x}")));
        writeln!(w, "{}", f.join(","))?;
    }
    w.flush()?;
    Ok(())
}

/// Read a `draws.csv` written by [`write_csv`] (the header must match).
pub fn read_csv(path: &Path) -> Result<Vec<Record>> {
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut lines = std::io::BufReader::new(f).lines();
    let head = lines
        .next()
        .with_context(|| format!("{}: empty", path.display()))??;
    let cols = head.split(',').count();
    let want = 6 + METRICS.len() + 2 + Draw::names().len();
    if cols != want || !head.starts_with("k,scenario,controller,") {
        bail!(
            "{}: not a sweep table of this version ({cols} columns, expected {want})",
            path.display()
        );
    }
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let line = line?;
        let at = || format!("{}:{}", path.display(), i + 2);
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != want {
            bail!("{}: {} fields, expected {want}", at(), f.len());
        }
        let num =
            |s: &str| -> Result<f64> { s.parse().with_context(|| format!("{}: `{s}`", at())) };
        let mut metrics = [0.0; 9];
        for (m, s) in metrics.iter_mut().zip(&f[6..15]) {
            *m = num(s)?;
        }
        out.push(Record {
            k: f[0].parse().with_context(|| format!("{}: k", at()))?,
            scenario: f[1].into(),
            controller: f[2].into(),
            period_s: num(f[3])?,
            completed: f[4] == "true",
            failure: f[5].into(),
            metrics,
            wall_s: num(f[15])?,
            noise_seed: f[16]
                .parse()
                .with_context(|| format!("{}: noise_seed", at()))?,
            params: f[17..].iter().map(|s| num(s)).collect::<Result<_>>()?,
        });
    }
    Ok(out)
}

/// Sort by draw, then the manifest's scenario and controller order.
pub fn sort_records(m: &Manifest, recs: &mut [Record]) {
    let pos = |v: &[String], s: &str| v.iter().position(|x| x == s).unwrap_or(usize::MAX);
    recs.sort_by_key(|r| {
        (
            r.k,
            pos(&m.scenarios, &r.scenario),
            pos(&m.controllers, &r.controller),
        )
    });
}

/// Median, 5th and 95th percentile (linear interpolation between order
/// statistics), mean and worst (largest) of the completed runs.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Stats {
    /// 50th percentile.
    pub median: f64,
    /// 5th percentile.
    pub p5: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub worst: f64,
}

/// The `q` quantile of sorted `v` (type 7: `h = (n - 1) q`).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let h = (v.len() - 1) as f64 * q;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
}

fn stats(values: impl Iterator<Item = f64>) -> Option<Stats> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(Stats {
        median: quantile(&v, 0.5),
        p5: quantile(&v, 0.05),
        p95: quantile(&v, 0.95),
        mean: v.iter().sum::<f64>() / v.len() as f64,
        worst: v[v.len() - 1],
    })
}

/// One controller on one scenario over the draws.
#[derive(Debug, Clone, Serialize)]
pub struct Group {
    /// Scenario.
    pub scenario: String,
    /// Controller.
    pub controller: String,
    /// Control period, s.
    pub period_s: f64,
    /// Runs.
    pub runs: usize,
    /// Runs that completed (the statistics are over these).
    pub completed: usize,
    /// Failures by reason (numbers in the reason replaced by `#`).
    pub failures: BTreeMap<String, usize>,
    /// True leg error RMS, mm.
    pub leg_error_rms_mm: Stats,
    /// True leg error, largest, mm.
    pub leg_error_max_mm: Stats,
    /// Measured leg error RMS, mm.
    pub measured_leg_error_rms_mm: Stats,
    /// Position error RMS, mm.
    pub position_error_rms_mm: Stats,
    /// Attitude error RMS, mrad.
    pub attitude_error_rms_mrad: Stats,
    /// Attitude error, largest, mrad.
    pub attitude_error_max_mrad: Stats,
}

/// How often `a` beats `b` on a scenario.
#[derive(Debug, Clone, Serialize)]
pub struct Beat {
    /// Scenario.
    pub scenario: String,
    /// The winner counted.
    pub a: String,
    /// The other.
    pub b: String,
    /// Fraction of the draws (where at least one of the two completed) in
    /// which `a` completed with a smaller true leg error RMS than `b`, or
    /// completed where `b` did not.
    pub fraction: f64,
    /// Those draws.
    pub draws: usize,
}

/// A parameter's rank correlation with a controller's leg error.
#[derive(Debug, Clone, Serialize)]
pub struct Influence {
    /// Scenario.
    pub scenario: String,
    /// Controller.
    pub controller: String,
    /// Parameter ([`Draw::names`]).
    pub parameter: String,
    /// Its column in the table's parameters.
    pub column: usize,
    /// Spearman's rho with the true leg error RMS over the completed draws.
    pub spearman: f64,
}

/// The summary of a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Base seed.
    pub seed: u64,
    /// Draws summarised.
    pub draws: usize,
    /// Whether the sensors were calibrated before each run.
    pub calibrated: bool,
    /// The loop the runs went through (`manifest.driver`: `unsupervised`,
    /// the paper comparison's plain loop, or `supervised`, the rig's runner).
    pub driver: sim_harness::run::DriverKind,
    /// Duration override, s.
    pub duration_s: Option<f64>,
    /// Per scenario and controller.
    pub groups: Vec<Group>,
    /// Pairwise beat fractions.
    pub beats: Vec<Beat>,
    /// Per scenario and controller, the five parameters of largest |rho|.
    pub influence: Vec<Influence>,
}

fn reason_class(s: &str) -> String {
    let mut out = String::new();
    let mut in_num = false;
    for c in s.chars() {
        let numeric = c.is_ascii_digit() || (in_num && matches!(c, '.' | 'e' | '-' | '+'));
        if numeric {
            if !in_num {
                out.push('#');
            }
        } else {
            out.push(c);
        }
        in_num = numeric;
    }
    out
}

fn group(scenario: &str, controller: &str, rs: &[&Record]) -> Option<Group> {
    let done: Vec<&&Record> = rs.iter().filter(|r| r.completed).collect();
    let col = |i: usize| stats(done.iter().map(|r| r.metrics[i]));
    let mut failures = BTreeMap::new();
    for r in rs.iter().filter(|r| !r.completed) {
        *failures.entry(reason_class(&r.failure)).or_insert(0) += 1;
    }
    let nan = Stats {
        median: f64::NAN,
        p5: f64::NAN,
        p95: f64::NAN,
        mean: f64::NAN,
        worst: f64::NAN,
    };
    Some(Group {
        scenario: scenario.into(),
        controller: controller.into(),
        period_s: rs.first()?.period_s,
        runs: rs.len(),
        completed: done.len(),
        failures,
        leg_error_rms_mm: col(0).unwrap_or(nan),
        leg_error_max_mm: col(1).unwrap_or(nan),
        measured_leg_error_rms_mm: col(2).unwrap_or(nan),
        position_error_rms_mm: col(3).unwrap_or(nan),
        attitude_error_rms_mrad: col(5).unwrap_or(nan),
        attitude_error_max_mrad: col(6).unwrap_or(nan),
    })
}

fn beat(scenario: &str, a: &[&Record], b: &[&Record]) -> (f64, usize) {
    let (mut wins, mut n) = (0usize, 0usize);
    for (x, y) in a.iter().zip(b) {
        if !(x.completed || y.completed) {
            continue;
        }
        n += 1;
        if x.completed && (!y.completed || x.leg_rms() < y.leg_rms()) {
            wins += 1;
        }
    }
    let _ = scenario;
    (
        if n == 0 {
            f64::NAN
        } else {
            wins as f64 / n as f64
        },
        n,
    )
}

/// Average ranks (ties share the mean rank).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        for &t in &idx[i..=j] {
            r[t] = 0.5 * (i + j) as f64;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rho of `x` and `y` (0 when either is constant).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let (rx, ry) = (ranks(x), ranks(y));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        0.0
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

fn influence(scenario: &str, controller: &str, rs: &[&Record]) -> Vec<Influence> {
    let done: Vec<&&Record> = rs
        .iter()
        .filter(|r| r.completed && r.leg_rms().is_finite())
        .collect();
    if done.len() < 3 {
        return vec![];
    }
    let y: Vec<f64> = done.iter().map(|r| r.leg_rms()).collect();
    let names = Draw::names();
    let mut v: Vec<Influence> = (0..names.len())
        .map(|c| {
            let x: Vec<f64> = done.iter().map(|r| r.params[c]).collect();
            Influence {
                scenario: scenario.into(),
                controller: controller.into(),
                parameter: names[c].clone(),
                column: c,
                spearman: spearman(&x, &y),
            }
        })
        .collect();
    v.sort_by(|a, b| {
        b.spearman
            .abs()
            .total_cmp(&a.spearman.abs())
            .then(a.column.cmp(&b.column))
    });
    v.truncate(5);
    v
}

/// The summary of `recs` (in any order) under manifest `m`.
pub fn summarise(m: &Manifest, recs: &[Record]) -> Summary {
    let mut sorted = recs.to_vec();
    sort_records(m, &mut sorted);
    let of = |s: &str, c: &str| -> Vec<&Record> {
        sorted
            .iter()
            .filter(|r| r.scenario == s && r.controller == c)
            .collect()
    };
    let mut groups = Vec::new();
    let mut beats = Vec::new();
    let mut infl = Vec::new();
    for s in &m.scenarios {
        for c in &m.controllers {
            let rs = of(s, c);
            groups.extend(group(s, c, &rs));
            infl.extend(influence(s, c, &rs));
        }
        for a in &m.controllers {
            for b in m.controllers.iter().filter(|b| *b != a) {
                let (fraction, draws) = beat(s, &of(s, a), &of(s, b));
                beats.push(Beat {
                    scenario: s.clone(),
                    a: a.clone(),
                    b: b.clone(),
                    fraction,
                    draws,
                });
            }
        }
    }
    let mut ks: Vec<u64> = sorted.iter().map(|r| r.k).collect();
    ks.dedup();
    Summary {
        seed: m.seed,
        draws: ks.len(),
        calibrated: m.calibrated,
        driver: m.driver,
        duration_s: m.duration_s,
        groups,
        beats,
        influence: infl,
    }
}

/// The summary as the text table `cargo xtask sweep` prints.
pub fn render(s: &Summary) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{} draws, seed {}, sensors {}{}",
        s.draws,
        s.seed,
        if s.calibrated {
            "calibrated"
        } else {
            "on the nominal calibration"
        },
        s.duration_s
            .map_or(String::new(), |d| format!(", {d} s per run"))
    );
    render_groups(&mut o, s);
    render_ranking(&mut o, s);
    o
}

/// The table of each scenario and controller's spread, with its failures.
fn render_groups(o: &mut String, s: &Summary) {
    use std::fmt::Write as _;
    let _ = writeln!(
        o,
        "{:<16} {:<12} {:>5} {:>5} | {:>7} {:>7} {:>7} {:>7} | {:>7} {:>7} | {:>7} {:>7} | {:>7}",
        "scenario",
        "ctl",
        "runs",
        "fail",
        "leg p5",
        "median",
        "p95",
        "worst",
        "max p95",
        "worst",
        "att p95",
        "worst",
        "meas md"
    );
    let _ = writeln!(
        o,
        "{:<16} {:<12} {:>5} {:>5} | {:>31} | {:>15} | {:>15} | {:>7}",
        "", "", "", "", "leg error rms, mm", "leg max, mm", "att max, mrad", "mm"
    );
    for g in &s.groups {
        let (l, x, a) = (
            &g.leg_error_rms_mm,
            &g.leg_error_max_mm,
            &g.attitude_error_max_mrad,
        );
        let _ = writeln!(
            o,
            "{:<16} {:<12} {:>5} {:>5} | {:>7.3} {:>7.3} {:>7.3} {:>7.3} | {:>7.3} {:>7.3} | {:>7.2} {:>7.2} | {:>7.3}",
            g.scenario,
            g.controller,
            g.runs,
            g.runs - g.completed,
            l.p5,
            l.median,
            l.p95,
            l.worst,
            x.p95,
            x.worst,
            a.p95,
            a.worst,
            g.measured_leg_error_rms_mm.median
        );
        for (why, n) in &g.failures {
            let _ = writeln!(o, "    {n} failed: {why}");
        }
    }
}

/// Which controller beats which, and the parameters that matter most.
fn render_ranking(o: &mut String, s: &Summary) {
    use std::fmt::Write as _;
    let _ = writeln!(
        o,
        "\nfraction of draws where A has the smaller true leg error rms than B:"
    );
    for b in &s.beats {
        let _ = writeln!(
            o,
            "  {:<16} {:>12} beats {:<12} {:.3} of {}",
            b.scenario, b.a, b.b, b.fraction, b.draws
        );
    }
    let _ = writeln!(
        o,
        "\nmost influential parameters (Spearman rho with the leg error rms):"
    );
    for i in &s.influence {
        let _ = writeln!(
            o,
            "  {:<16} {:<12} {:<28} {:+.3}",
            i.scenario, i.controller, i.parameter, i.spearman
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_and_ranks_on_known_data() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.05), 5.0);
        assert!((quantile(&[1.0, 2.0], 0.25) - 1.25).abs() < 1e-15);
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![2.5, 0.0, 2.5, 1.0]);
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        // Monotone (not linear) relations have rho = +-1.
        let y: Vec<f64> = x.iter().map(|a: &f64| a.powi(3)).collect();
        assert!((spearman(&x, &y) - 1.0).abs() < 1e-12);
        let z: Vec<f64> = x.iter().map(|a| -a.exp()).collect();
        assert!((spearman(&x, &z) + 1.0).abs() < 1e-12);
        assert_eq!(reason_class("leg 3 at t = 2.51 s"), "leg # at t = # s");
    }
}
