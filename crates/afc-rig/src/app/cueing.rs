//! A vehicle cue recording through the classical washout on the rig's
//! supervised runner: what `cargo xtask sim --cueing FILE` runs on the
//! simulated rig. One runner run as every `afc-rig accept` test: settle,
//! approach to home, the cues through the washout (engaging over its
//! `fade_s`, fading out from a given cue time on), the workspace check and
//! the shaper (`afc::ShapedSource`), the controller, park; the supervisor of
//! `rig.toml` watching every period, so a limit breached in simulation trips
//! as it would on the rig.

use afc::ShapedSource;
use motion::{MotionError, MotionSample, MotionSource};
use washout::{ClassicalWashout, CueSource, Cueing, WashoutParams};

use super::accept::{Bench, Drive, Sample};
use super::common::{Prepared, RunOptions};
use rig_loop::runner::RunReport;

/// How long the platform holds home after the approach, the controller
/// running, before the cues' time 0, s: about six periods of the platform's
/// 11-14 Hz surge/sway mode, so the ringing of the runner's pulse test and
/// approach and the fresh controller's start are over before the cue (the
/// start-up error a cueing run reports is then the washout's fade-in).
pub const CUE_HOLD_S: f64 = 0.5;

/// The washout's output, its fade-out begun at cue time `fade_out_s`.
struct FadingOut<S> {
    cueing: Cueing<S>,
    fade_out_s: f64,
}

impl<S: CueSource> MotionSource for FadingOut<S> {
    fn sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError> {
        if t_s >= self.fade_out_s {
            self.cueing.washout_mut().disengage();
        }
        self.cueing.sample(t_s)
    }
}

/// What one cueing run plays: the washout's parameters, the cues, the run's
/// length and the cue time its fade-out begins, s.
#[derive(Debug, Clone, Copy)]
pub struct CueRun<'a, S> {
    /// The washout.
    pub params: &'a WashoutParams,
    /// The vehicle's cues from their time 0.
    pub cues: &'a S,
    /// The run's length from the cues' time 0, s.
    pub length_s: f64,
    /// The cue time the washout starts fading out, s.
    pub fade_out_s: f64,
}

/// One cueing run of `run` on `rig` (opened, at rest) with a fresh
/// controller and estimator: the runner's report and the periods of the
/// cue, in order.
pub fn run_cueing_on<R: hal_traits::Rig, S: CueSource + Clone>(
    p: &Prepared,
    opts: &RunOptions,
    run: CueRun<'_, S>,
    rig: R,
) -> anyhow::Result<(RunReport, Vec<Sample>)> {
    let (mut bench, inactive, warm) = Bench::open(p, opts, rig)?;
    let period = p.rig.realtime.period_s;
    let source = |home| -> anyhow::Result<FadingOut<S>> {
        Ok(FadingOut {
            cueing: Cueing::new(
                ClassicalWashout::new(*run.params, period, home)?,
                run.cues.clone(),
            ),
            fade_out_s: run.fade_out_s,
        })
    };
    // The washout's whole output checked against the workspace before
    // anything moves (a fresh washout stepped every period).
    let mut whole = source(bench.home)?;
    for k in 0..=(run.length_s / period).ceil() as usize {
        let t = k as f64 * period;
        bench.check.check(t, &whole.sample(t)?)?;
    }
    let source = source(bench.home)?;
    let mut shaped = ShapedSource::new(source, bench.check, bench.limits, period, &bench.home)?;
    let (mut controller, mut estimator) = bench.fresh_loop()?;
    let drive = Drive {
        reference: &mut shaped,
        duration_s: run.length_s,
        controller: &mut controller,
        estimator: &mut estimator,
        hold_s: CUE_HOLD_S,
    };
    let (_after, report, samples) = bench.run_reference(inactive, drive, &warm);
    Ok((report, samples))
}
