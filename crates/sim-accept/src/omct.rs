//! `cargo xtask accept --tests omct`: the objective motion cueing test of the
//! whole chain on the simulated platform. Each (controller, input channel,
//! frequency) is one run of the rig's supervised runner as `afc-rig accept
//! --tests omct` makes it ([`afc_rig::app::accept_omct::run_omct_on`]: the
//! supervisor of `configs/rig.toml`, settle, approach to home, the cue (an
//! OMCT dwell, `motion_accept::omct`) through the washout of
//! `configs/washout.toml`, the workspace check and the shaper, park) on a
//! fresh simulated rig; the delivered motion at the reference point from the
//! plant's truth at 1 kHz. The washout alone on an ideal platform is the
//! reference each curve is judged against. The runs go in parallel (rayon).
//! Output: `<out>/omct.md`, `omct.json`, `omct-N.svg`; exit non-zero when a
//! run could not run or a test fails its criterion.

use std::time::Instant;

use afc::ControllerKind;
use afc_rig::app::accept_omct::run_omct_on;
use afc_rig::app::common::Prepared;
use anyhow::{Context, Result, anyhow, bail};
use motion_accept::omct::{self, Curve, FREQ_RAD_S, OmctReport, OmctTest, Point, TESTS};
use rayon::prelude::*;
use rig_loop::runner::Ending;
use washout::WashoutParams;

use crate::cueing::delivered;
use crate::rig::{AcceptArgs, horizon_s, recording_plant, run_options, stopped, truth_trace};

/// A frequency's index and the points (test index, point) one run gave.
type FreqPoints = (usize, Vec<(usize, Point)>);

/// One run through the rig's supervised runner on a fresh simulated rig:
/// the points of every test `input` drives, from the plant's truth.
fn run_one(
    p: &Prepared,
    a: &AcceptArgs,
    kind: ControllerKind,
    me: f64,
    params: &WashoutParams,
    input: usize,
    w: f64,
) -> Result<Vec<(usize, Point)>> {
    let home = p.setup.geometry().home().to_vector();
    let (d, dur) = omct::dwell(input, w);
    let mut sim = recording_plant(p, a.period, horizon_s(p, dur + omct::POSE_PAD_S))?;
    let opts = run_options(&a.configs, kind, me);
    let samples = run_omct_on(p, &opts, params, (input, w), &mut sim)
        .and_then(|(r, s)| match r.ending {
            Ending::Completed => Ok(s),
            _ => Err(stopped(&r, &sim)),
        })
        .with_context(|| format!("OMCT input {} at {w:.3} rad/s", omct::CHANNELS[input]))?;
    let tr = truth_trace(&sim, &samples, (dur, None), &home)?;
    let g = params.gravity_m_s2;
    let out: Vec<[f64; 6]> = (0..tr.t_s.len())
        .map(|k| omct::channels(&delivered(&tr, k, &home, params), g))
        .collect();
    if a.traces {
        let dir = a.out.join(kind.name());
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(format!("omct-{}-{w:.3}.csv", omct::CHANNELS[input]));
        write_trace(&path, &d, &tr, &out).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(TESTS
        .iter()
        .enumerate()
        .filter(|(_, t)| t.input == input)
        .map(|(i, t)| (i, omct::measure(&d, t.output, &tr.t_s, &out, tr.dt_s)))
        .collect())
}

/// One run's time series (`--traces`): time, the cue's deviation on the
/// driven channel, the delivered channels, the shaped reference and the true
/// pose (offsets from home).
fn write_trace(
    path: &std::path::Path,
    d: &motion_accept::input::Dwell,
    tr: &crate::rig::Trace,
    out: &[[f64; 6]],
) -> Result<()> {
    use std::io::Write as _;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let ax = ["x", "y", "z", "roll", "pitch", "yaw"];
    let mut head = vec!["t_s".to_string(), "cue".into()];
    head.extend(omct::CHANNELS.iter().map(|c| format!("delivered_{c}")));
    head.extend(ax.iter().map(|a| format!("ref_{a}")));
    head.extend(ax.iter().map(|a| format!("true_{a}")));
    writeln!(f, "{}", head.join(","))?;
    for (k, o) in out.iter().enumerate().take(tr.t_s.len()) {
        let mut row = vec![tr.t_s[k], d.at(tr.t_s[k]).0];
        row.extend(o);
        row.extend(tr.cmd[k]);
        row.extend(tr.meas[k]);
        let cells: Vec<String> = row.iter().map(|v| format!("{v:.6e}")).collect();
        writeln!(f, "{}", cells.join(","))?;
    }
    f.flush()?;
    Ok(())
}

/// The points of the tests `tests` at the frequencies `freqs` (a row per
/// test of `tests`, a column per frequency), for the washout alone on an
/// ideal platform (`kind` `None`) or through the closed loop of `kind`; and
/// a line for each run that could not run (its points left blank: a
/// supervisor trip, say).
fn points(
    p: &Prepared,
    a: &AcceptArgs,
    kind: Option<ControllerKind>,
    me: f64,
    params: &WashoutParams,
    (tests, freqs): (&[OmctTest], &[f64]),
) -> Result<(Vec<Vec<Point>>, Vec<String>)> {
    let jobs: Vec<(usize, usize)> = omct::inputs_of(tests)
        .into_iter()
        .flat_map(|i| (0..freqs.len()).map(move |f| (i, f)))
        .collect();
    let home = p.setup.geometry().home().to_vector();
    let results: Vec<Result<FreqPoints>> = jobs
        .par_iter()
        .map(|&(i, f)| {
            let w = freqs[f];
            let pts = match kind {
                Some(k) => run_one(p, a, k, me, params, i, w)?,
                None => omct::ideal(params, a.period, home, i, w)?
                    .into_iter()
                    .map(|(t, p)| (usize::from(t.number) - 1, p))
                    .collect(),
            };
            Ok((f, pts))
        })
        .collect();
    let blank = Point {
        gain: f64::NAN,
        phase_rad: f64::NAN,
        residual: f64::NAN,
    };
    let mut table = vec![vec![blank; freqs.len()]; tests.len()];
    let mut failures = Vec::new();
    for r in results {
        let (f, pts) = match (r, kind) {
            (Ok(x), _) => x,
            (Err(e), Some(k)) => {
                failures.push(format!("{} {e:#}", k.name()));
                continue;
            }
            (Err(e), None) => return Err(e),
        };
        for (t, p) in pts {
            if let Some(row) = tests.iter().position(|x| usize::from(x.number) == t + 1) {
                table[row][f] = p;
            }
        }
    }
    Ok((table, failures))
}

/// The tests and frequencies `--omct-tests` and `--omct-freqs` name
/// (default all).
fn selection(a: &AcceptArgs) -> Result<(Vec<OmctTest>, Vec<f64>)> {
    let tests = match &a.omct_tests {
        Some(l) => omct::select_tests(l).context("--omct-tests")?,
        None => TESTS.to_vec(),
    };
    let freqs = match &a.omct_freqs {
        Some(l) => omct::select_freqs(l).context("--omct-freqs")?,
        None => FREQ_RAD_S.to_vec(),
    };
    Ok((tests, freqs))
}

/// Run the OMCT for `kinds`, write its report into `a.out`, print the
/// verdicts; an error when a run failed or a test fails its criterion.
pub fn run(p: &Prepared, a: &AcceptArgs, kinds: &[ControllerKind], me: f64) -> Result<()> {
    let path = a.configs.join("washout.toml");
    let params =
        WashoutParams::load(&path).with_context(|| format!("loading {}", path.display()))?;
    let (tests, freqs) = selection(a)?;
    let t0 = Instant::now();
    // The reference at every frequency: the judged region is the full test's.
    let (full, _) = points(p, a, None, me, &params, (&tests, &FREQ_RAD_S))?;
    let pick: Vec<usize> = freqs
        .iter()
        .filter_map(|w| FREQ_RAD_S.iter().position(|f| f == w))
        .collect();
    let mut failures = Vec::new();
    let reports: Vec<OmctReport> = kinds
        .iter()
        .map(|&k| {
            let (chain, failed) = points(p, a, Some(k), me, &params, (&tests, &freqs))?;
            failures.extend(failed);
            let curves = (0..tests.len())
                .map(|t| {
                    let reference: Vec<Point> = pick.iter().map(|&f| full[t][f]).collect();
                    let peak = omct::peak_db(&full[t]);
                    Curve::at(tests[t], &freqs, &chain[t], &reference, peak)
                })
                .collect();
            Ok(OmctReport {
                controller: k.name().into(),
                period_s: a.period,
                curves,
            })
        })
        .collect::<Result<_>>()?;
    let wall = t0.elapsed().as_secs_f64();
    omct::write(&a.out, &reports, !a.no_plots, wall)
        .map_err(|e| anyhow!("writing the OMCT report: {e}"))?;
    let failed = print_verdicts(&reports);
    println!(
        "OMCT: {} controller(s) in {wall:.1} s wall; report: {}",
        reports.len(),
        a.out.join("omct.md").display()
    );
    could_not_run(&failures)?;
    if !failed.is_empty() {
        bail!(
            "{} OMCT test(s) failed their criterion: {}",
            failed.len(),
            failed.join(", ")
        );
    }
    Ok(())
}

/// Print each curve's verdict; the tests that failed their criterion.
fn print_verdicts(reports: &[OmctReport]) -> Vec<String> {
    let mut failed = Vec::new();
    for r in reports {
        for c in &r.curves {
            let v = c.verdict();
            let value = v.value.map_or("-".into(), |x| format!("{x:.2} dB"));
            println!(
                "{:<9} {:<34} {} {value:>9}  {}",
                r.controller,
                v.test,
                v.word(),
                v.note
            );
            if !v.pass {
                failed.push(format!("{} {}", r.controller, v.test));
            }
        }
    }
    failed
}

/// Each run that could not run on standard error, and an error if any.
fn could_not_run(failures: &[String]) -> Result<()> {
    if failures.is_empty() {
        return Ok(());
    }
    for f in failures {
        eprintln!("accept: OMCT run did not run: {f}");
    }
    bail!(
        "{} OMCT run(s) could not run (their points are blank in the report)",
        failures.len()
    )
}
