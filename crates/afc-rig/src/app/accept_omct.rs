//! `afc-rig accept --tests omct`: the objective motion cueing test of
//! `cargo xtask accept --tests omct` (`motion_accept::omct`: the same dwells,
//! analysis, reference and verdicts) on the rig, through its supervised
//! runner. Each (input channel, frequency) is one runner run, as every
//! `afc-rig accept` test: settle, approach to home, the cue at the pilot's
//! reference point through the washout (`configs/host.toml`
//! `cueing.washout`, else `configs/washout.toml`), the workspace check and
//! the shaper (`afc::ShapedSource`), the controller, park.
//!
//! A rig has neither the plant's truth nor an accelerometer: what it
//! delivers at the reference point is computed from the measured pose (the
//! estimator's, from the calibrated LVDTs) low-passed and differentiated
//! (`omct::delivered_from_poses`). It measures the platform's rigid-body
//! motion as the LVDTs see it; it cannot see what the legs' and the frame's
//! compliance add between the LVDTs and the occupant, nor a calibration
//! error of the LVDTs (`docs/acceptance.md`, "OMCT on a rig").

use std::time::Instant;

use afc::ShapedSource;
use motion_accept::omct::{
    self, Curve, DwellCue, FREQ_RAD_S, OmctOrigin, OmctReport, OmctTest, Point,
};
use stewart_kin::Vector6;
use washout::{ClassicalWashout, Cueing, WashoutParams};

use super::accept::{AcceptOptions, AcceptOutcome, Bench, Drive, Sample};
use super::common::{Prepared, RunOptions};
use rig_loop::runner::{After, Ending, RunReport};
use rig_loop::states::Inactive;

/// What `--tests omct` runs.
#[derive(Debug, Clone)]
pub struct OmctOptions {
    /// The tests (`--omct-tests`, default all ten).
    pub tests: Vec<OmctTest>,
    /// The frequencies, rad/s (`--omct-freqs`, default the twelve).
    pub freqs: Vec<f64>,
    /// Write each run's recording into this directory (`--traces`:
    /// `omct-<channel>-<w>.csv`).
    pub traces: Option<std::path::PathBuf>,
}

/// The washout the OMCT runs: the host's cueing mode's
/// (`configs/host.toml` `cueing.washout`), else `configs/washout.toml`.
fn washout_params(bench: &Bench<'_>) -> anyhow::Result<WashoutParams> {
    use anyhow::Context;
    if let Some(p) = bench
        .host
        .washout()
        .context("the washout of configs/host.toml cueing.washout")?
    {
        return Ok(p);
    }
    let path = bench.opts.configs.join("washout.toml");
    WashoutParams::load(&path).with_context(|| format!("loading {}", path.display()))
}

/// The cue of a dwell through the washout, from rest at `home`.
fn cueing(
    params: &WashoutParams,
    period_s: f64,
    home: Vector6,
    input: usize,
    w: f64,
) -> anyhow::Result<Cueing<DwellCue>> {
    let (dwell, _) = omct::dwell(input, w);
    let washout = ClassicalWashout::new(*params, period_s, home)?;
    let cue = DwellCue {
        dwell,
        g: params.gravity_m_s2,
    };
    Ok(Cueing::new(washout, cue))
}

/// The run's length, s: the dwell and the pad the pose differentiation needs.
fn run_length(input: usize, w: f64) -> f64 {
    omct::dwell(input, w).1 + omct::POSE_PAD_S
}

/// Check the washout's whole output for this dwell against the workspace
/// (a fresh washout stepped every period), before anything moves.
fn check_whole(
    bench: &Bench<'_>,
    params: &WashoutParams,
    input: usize,
    w: f64,
) -> anyhow::Result<()> {
    use motion::MotionSource as _;
    let period = bench.p.rig.realtime.period_s;
    let mut c = cueing(params, period, bench.home, input, w)?;
    let n = (run_length(input, w) / period).ceil() as usize;
    for k in 0..=n {
        let s = c.sample(k as f64 * period)?;
        bench.check.check(k as f64 * period, &s)?;
    }
    Ok(())
}

/// The steps between a recording's samples that are not one period (a
/// period the loop missed leaves no sample).
fn gaps(samples: &[Sample], period_s: f64) -> usize {
    samples
        .windows(2)
        .filter(|w| ((w[1].t_s - w[0].t_s) - period_s).abs() > 1e-6 * period_s)
        .count()
}

/// The delivered channels of a run's recording (from its measured poses).
fn delivered(samples: &[Sample], params: &WashoutParams, period_s: f64) -> Vec<[f64; 6]> {
    let q: Vec<Vector6> = samples.iter().map(|s| s.measured).collect();
    let g = params.gravity_m_s2;
    omct::delivered_from_poses(&q, period_s, &params.reference_point_m, g)
}

/// The points of `tests` (those `input` drives) from a run's recording and
/// its delivered channels `out`.
fn analyse(
    samples: &[Sample],
    out: &[[f64; 6]],
    period_s: f64,
    (input, w): (usize, f64),
    tests: &[OmctTest],
) -> Vec<(u8, Point)> {
    let (d, _) = omct::dwell(input, w);
    let t: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
    tests
        .iter()
        .filter(|x| x.input == input)
        .map(|x| (x.number, omct::measure(&d, x.output, &t, out, period_s)))
        .collect()
}

/// One run's recording (`--traces`) as `path`: scenario time, the cue's
/// deviation on the driven channel, the measured pose (absolute) and the
/// delivered channels computed from it.
fn write_trace(
    path: &std::path::Path,
    samples: &[Sample],
    out: &[[f64; 6]],
    (input, w): (usize, f64),
) -> anyhow::Result<()> {
    use anyhow::Context;
    use std::io::Write as _;
    let (d, _) = omct::dwell(input, w);
    let mut text = String::from("t_s,cue");
    for a in ["x", "y", "z", "roll", "pitch", "yaw"] {
        text.push_str(&format!(",measured_{a}"));
    }
    for c in omct::CHANNELS {
        text.push_str(&format!(",delivered_{c}"));
    }
    text.push('\n');
    for (s, o) in samples.iter().zip(out) {
        let mut row = vec![s.t_s, d.at(s.t_s).0];
        row.extend(s.measured.iter());
        row.extend(o);
        let cells: Vec<String> = row.iter().map(|v| format!("{v:.6e}")).collect();
        text.push_str(&cells.join(","));
        text.push('\n');
    }
    let mut f =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// One OMCT run of `input` at `w` rad/s on `rig` (opened, at rest) as
/// `afc-rig accept --tests omct` runs each: the calibration checked against
/// the legs, the washout `params`' whole output checked against the
/// workspace, one runner run (settle, approach to home, the cue through the
/// washout, the workspace check and the shaper, park) with a fresh
/// controller and estimator for the dwell and [`omct::POSE_PAD_S`]. The
/// runner's report and the periods of the cue, in order. The simulation's
/// OMCT runs each so, on its own simulated rig.
pub fn run_omct_on<R: hal_traits::Rig>(
    p: &Prepared,
    opts: &RunOptions,
    params: &WashoutParams,
    (input, w): (usize, f64),
    rig: R,
) -> anyhow::Result<(RunReport, Vec<Sample>)> {
    let (mut bench, inactive, warm) = Bench::open(p, opts, rig)?;
    check_whole(&bench, params, input, w)?;
    let cue = prepare_cue(&bench, params, input, w)?;
    let (_after, run, samples) = run_cue(&mut bench, inactive, cue, (input, w), &warm);
    Ok((run, samples))
}

/// A cue's run, prepared: the cue through the washout and the shaper, and a
/// fresh controller and estimator.
type CueRun = (
    ShapedSource<Cueing<DwellCue>>,
    (afc::AnyController, afc::StateEstimator),
);

/// The cue of `input` at `w` rad/s prepared for its run (see [`CueRun`]).
fn prepare_cue(
    bench: &Bench<'_>,
    params: &WashoutParams,
    input: usize,
    w: f64,
) -> anyhow::Result<CueRun> {
    let period = bench.p.rig.realtime.period_s;
    let c = cueing(params, period, bench.home, input, w)?;
    let shaped = ShapedSource::new(c, bench.check, bench.limits, period, &bench.home)?;
    Ok((shaped, bench.fresh_loop()?))
}

/// One runner run of the prepared cue of `input` at `w` rad/s from
/// `inactive`, the estimator warm-started at `warm`.
fn run_cue<R: hal_traits::Rig>(
    bench: &mut Bench<'_>,
    inactive: Inactive<R>,
    (mut shaped, (mut controller, mut estimator)): CueRun,
    (input, w): (usize, f64),
    warm: &Vector6,
) -> (After<R>, RunReport, Vec<Sample>) {
    let drive = Drive {
        reference: &mut shaped,
        duration_s: run_length(input, w),
        controller: &mut controller,
        estimator: &mut estimator,
        hold_s: 0.0,
    };
    bench.run_reference(inactive, drive, warm)
}

/// What the OMCT met, in order.
#[derive(Default)]
struct Tally {
    /// Per (test number, frequency index), the point measured.
    points: Vec<(u8, usize, Point)>,
    failures: Vec<String>,
    fault: Option<String>,
}

/// One run of `input` at `freqs[f]` from `inactive`: its points into
/// `tally`; the rig inactive again, or `None` after a fault.
fn one_run<R: hal_traits::Rig>(
    bench: &mut Bench<'_>,
    inactive: Inactive<R>,
    warm: &Vector6,
    job: (&WashoutParams, &OmctOptions, usize, usize),
    tally: &mut Tally,
) -> Option<Inactive<R>> {
    let (params, o, input, f) = job;
    let w = o.freqs[f];
    let name = format!("OMCT {} at {w:.3} rad/s", omct::CHANNELS[input]);
    let period = bench.p.rig.realtime.period_s;
    let prepared =
        check_whole(bench, params, input, w).and_then(|()| prepare_cue(bench, params, input, w));
    let cue = match prepared {
        Ok(x) => x,
        Err(e) => {
            let why = super::common::error_chain(&e);
            tally.failures.push(format!("{name}: not run: {why}"));
            return Some(inactive);
        }
    };
    let (after, run, samples) = run_cue(bench, inactive, cue, (input, w), warm);
    match (after, run.ending) {
        (After::Inactive(i), Ending::Completed) if gaps(&samples, period) > 0 => {
            let n = gaps(&samples, period);
            tally.failures.push(format!(
                "{name}: not analysed: {n} gap(s) in the recording (missed periods): the analysis differences at a fixed period"
            ));
            Some(i)
        }
        (After::Inactive(i), Ending::Completed) => {
            let out = delivered(&samples, params, period);
            for (n, p) in analyse(&samples, &out, period, (input, w), &o.tests) {
                tally.points.push((n, f, p));
            }
            if let Some(dir) = &o.traces {
                let path = dir.join(format!("omct-{}-{w:.3}.csv", omct::CHANNELS[input]));
                if let Err(e) = write_trace(&path, &samples, &out, (input, w)) {
                    let why = super::common::error_chain(&e);
                    tally.failures.push(format!("{name}: trace: {why}"));
                }
            }
            Some(i)
        }
        _ => {
            let why = super::run::describe_ending(&run);
            tally.fault = Some(format!("{name}: the run stopped: {why}"));
            None
        }
    }
}

/// Run the OMCT `o` on the opened `bench` (the rig `inactive`, the pose
/// `warm`), one runner run per input channel and frequency; a fault stops
/// the series. Writes `omct.md`, `omct.json` (and the plots) either way.
pub(super) fn omct_on<R: hal_traits::Rig>(
    bench: &mut Bench<'_>,
    mut inactive: Inactive<R>,
    mut warm: Vector6,
    a: &AcceptOptions,
    o: &OmctOptions,
) -> anyhow::Result<AcceptOutcome> {
    let params = washout_params(bench)?;
    let period = bench.p.rig.realtime.period_s;
    let mut tally = Tally::default();
    let t0 = Instant::now();
    'runs: for input in omct::inputs_of(&o.tests) {
        for f in 0..o.freqs.len() {
            match one_run(bench, inactive, &warm, (&params, o, input, f), &mut tally) {
                Some(i) => inactive = i,
                None => break 'runs,
            }
            warm = Vector6::from(bench.p.rig.supervisor.park_pose);
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let report = curves(bench, &params, o, &tally)?;
    let verdicts = write(bench, a, &report, wall)?;
    let mut failures = tally.failures;
    if tally.points.is_empty() && tally.fault.is_none() && failures.is_empty() {
        failures.push("OMCT: no run was analysed".into());
    }
    Ok(AcceptOutcome {
        report: motion_accept::figures::ControllerReport::new(
            bench.opts.controller.name(),
            period,
            bench.opts.model_error_fraction.unwrap_or(0.0),
        ),
        omct: verdicts,
        failures,
        fault: tally.fault,
        report_md: a.out.join("omct.md"),
    })
}

/// The curves of the tests that ran against the washout alone on an ideal
/// platform at the rig's period (computed at every OMCT frequency, so the
/// judged region is the full test's).
fn curves(
    bench: &Bench<'_>,
    params: &WashoutParams,
    o: &OmctOptions,
    tally: &Tally,
) -> anyhow::Result<OmctReport> {
    let period = bench.p.rig.realtime.period_s;
    let blank = Point {
        gain: f64::NAN,
        phase_rad: f64::NAN,
        residual: f64::NAN,
    };
    let mut curves = Vec::new();
    for test in &o.tests {
        let mut full = Vec::with_capacity(FREQ_RAD_S.len());
        for w in FREQ_RAD_S {
            let pts = omct::ideal(params, period, bench.home, test.input, w)?;
            full.push(pts.iter().find(|(t, _)| t == test).map_or(blank, |x| x.1));
        }
        let reference: Vec<Point> = o
            .freqs
            .iter()
            .map(|w| {
                FREQ_RAD_S
                    .iter()
                    .position(|f| f == w)
                    .map_or(blank, |k| full[k])
            })
            .collect();
        let chain: Vec<Point> = (0..o.freqs.len())
            .map(|f| {
                tally
                    .points
                    .iter()
                    .find(|(n, g, _)| *n == test.number && *g == f)
                    .map_or(blank, |x| x.2)
            })
            .collect();
        let peak = omct::peak_db(&full);
        curves.push(Curve::at(*test, &o.freqs, &chain, &reference, peak));
    }
    Ok(OmctReport {
        controller: bench.opts.controller.name().into(),
        period_s: period,
        curves,
    })
}

/// Write the report's files into `a.out` and print the verdicts; the verdicts.
fn write(
    bench: &Bench<'_>,
    a: &AcceptOptions,
    report: &OmctReport,
    wall_s: f64,
) -> anyhow::Result<Vec<motion_accept::verdict::Verdict>> {
    let origin = OmctOrigin {
        platform: format!("rig, {}", bench.p.rig.path.display()),
        command: "`afc-rig accept --tests omct`".into(),
        notes: vec![
            "Measured, not true: the delivered specific force and angular rate at the reference point \
             are computed from the measured pose (the forward kinematics of the calibrated LVDTs each \
             period), low-passed (zero phase) at omct::POSE_LP_HZ and differentiated; there is no \
             accelerometer. The compliance between the LVDTs and the occupant and an LVDT \
             calibration error are not seen (docs/acceptance.md, \"OMCT on a rig\")."
                .into(),
        ],
    };
    let reports = std::slice::from_ref(report);
    omct::write_from(&a.out, &origin, reports, !a.no_plots, wall_s)?;
    let verdicts: Vec<_> = omct::verdicts(reports)
        .into_iter()
        .map(|(_, v)| v)
        .collect();
    for v in &verdicts {
        let value = v.value.map_or("-".into(), |x| format!("{x:.2} dB"));
        println!("{:<34} {} {value:>9}  {}", v.test, v.word(), v.note);
    }
    Ok(verdicts)
}
