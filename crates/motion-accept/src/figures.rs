//! The figures of each test, computed from a [`Trace`] with the functions of
//! [`crate::analysis`], and the per-controller report they are collected in.

use serde::Serialize;

use crate::analysis as an;
use crate::input::{Dwell, Input, REST_S};
use crate::plan::{
    ACCEL_LP_HZ, AXES, G, REPEAT_LEN_S, REPEAT_SECOND_S, REPEAT_TOL_G, RESIDUAL_MAX, STEP_AT_S,
    STEP_M, STEP_THRESHOLD, TURN_AMP_M, TURN_HZ, TURN_WINDOW, Test, turn_sine,
};
use crate::{Error, Trace};

/// One axis's Bode data.
#[derive(Debug, Clone, Default, Serialize)]
pub struct AxisBode {
    /// `x`, `y`, `z`, `roll`, `pitch`, `yaw`.
    pub axis: &'static str,
    /// Dwell frequencies, Hz.
    pub f_hz: Vec<f64>,
    /// Dwell amplitudes (m or rad).
    pub amplitude: Vec<f64>,
    /// Gain, dB.
    pub gain_db: Vec<f64>,
    /// Phase, deg (unwrapped).
    pub phase_deg: Vec<f64>,
    /// Per dwell, the fraction of the measured motion's variance that is not
    /// the fitted sine (noise, harmonics, other frequencies).
    pub residual: Vec<f64>,
    /// Per dwell, whether it is valid: its residual at most
    /// [`RESIDUAL_MAX`](crate::plan::RESIDUAL_MAX).
    pub valid: Vec<bool>,
    /// The last dwell of the leading run of valid dwells, Hz: the crossings
    /// are searched up to it only (None: the first dwell is invalid).
    pub last_valid_hz: Option<f64>,
    /// The largest gain over the leading valid dwells, dB, and its
    /// frequency, Hz (a resonance shows here).
    pub peak_gain_db: Option<(f64, f64)>,
    /// -3 dB frequency, Hz, between two valid dwells (None: not reached by
    /// `last_valid_hz`).
    pub bandwidth_3db_hz: Option<f64>,
    /// -90 deg frequency, Hz, between two valid dwells (None: not reached).
    pub f_90deg_hz: Option<f64>,
    /// The shaper's share (the shaped reference over the command): gain, dB,
    /// per dwell; only for a shaped input (a rig).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shaped_gain_db: Option<Vec<f64>>,
    /// The shaper's phase, deg, per dwell (a rig).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shaped_phase_deg: Option<Vec<f64>>,
}

/// The turn-around bump of one axis's low-frequency sine.
#[derive(Debug, Clone, Serialize)]
pub struct Turnaround {
    /// Axis.
    pub axis: &'static str,
    /// Sine frequency, Hz.
    pub f_hz: f64,
    /// Amplitude, m.
    pub amplitude_m: f64,
    /// Raw samples (the truth at 1 kHz, or a rig's differentiated pose), g.
    pub raw_g: an::Bump,
    /// Through the accelerometer conditioning low-pass, g.
    pub filtered_g: an::Bump,
}

/// Leg balance in the pure-heave sine.
#[derive(Debug, Clone, Serialize)]
pub struct LegBalance {
    /// Largest spread (max minus min of the six leg errors), mm.
    pub spread_peak_mm: f64,
    /// RMS of the spread, mm.
    pub spread_rms_mm: f64,
    /// Per-leg error RMS, mm.
    pub leg_rms_mm: [f64; 6],
}

/// The same input twice.
#[derive(Debug, Clone, Serialize)]
pub struct Repeatability {
    /// Largest difference of the platform's linear acceleration, raw, g.
    pub peak_raw_g: f64,
    /// Same through the conditioning low-pass, g.
    pub peak_filtered_g: f64,
    /// RMS of the filtered difference, g.
    pub rms_filtered_g: f64,
    /// Part 60's tolerance, g.
    pub tolerance_g: f64,
    /// Within it (filtered peak).
    pub within_tolerance: bool,
}

/// Transport delay of a heave step.
#[derive(Debug, Clone, Serialize)]
pub struct Delay {
    /// Step, m.
    pub step_m: f64,
    /// Motion threshold, m.
    pub threshold_m: f64,
    /// From the step to the first motion beyond the threshold, ms.
    pub delay_ms: Option<f64>,
    /// From the step to 50 % of it, ms.
    pub half_ms: Option<f64>,
    /// From the step to the shaped reference's first motion beyond the
    /// threshold, ms: the shaper's share of `delay_ms` (a shaped input only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shaped_delay_ms: Option<f64>,
}

/// A mode of the platform on its oil columns (linearised at home).
#[derive(Debug, Clone, Serialize)]
pub struct Mode {
    /// Natural frequency, Hz.
    pub f_hz: f64,
    /// The pose axis its shape moves most (mass-normalised shape).
    pub dominant_axis: &'static str,
}

/// Everything measured for one controller.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerReport {
    /// Controller.
    pub controller: String,
    /// Control period, s.
    pub period_s: f64,
    /// Model error fraction.
    pub model_error: f64,
    /// Per-axis Bode data.
    pub bode: Vec<AxisBode>,
    /// Turn-around (surge, heave).
    pub turnaround: Vec<Turnaround>,
    /// Leg balance.
    pub leg_balance: Option<LegBalance>,
    /// Repeatability.
    pub repeatability: Option<Repeatability>,
    /// Transport delay.
    pub delay: Option<Delay>,
    /// Seconds of test input run over all its tests.
    pub simulated_s: f64,
}

/// What one test produced.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// A sweep's Bode data.
    Bode(AxisBode),
    /// A sine's turn-around bump, and in heave the leg balance.
    Sine(Turnaround, Option<LegBalance>),
    /// The repeatability.
    Repeat(Repeatability),
    /// The transport delay.
    Step(Delay),
}

impl ControllerReport {
    /// An empty report.
    pub fn new(controller: &str, period_s: f64, model_error: f64) -> Self {
        Self {
            controller: controller.into(),
            period_s,
            model_error,
            bode: vec![],
            turnaround: vec![],
            leg_balance: None,
            repeatability: None,
            delay: None,
            simulated_s: 0.0,
        }
    }

    /// Every test that ran judged against its criterion ([`crate::verdict`]).
    pub fn verdicts(&self) -> Vec<crate::verdict::Verdict> {
        crate::verdict::judge(self)
    }

    /// Add a test's outcome, whose input lasted `duration_s`.
    pub fn add(&mut self, outcome: Outcome, duration_s: f64) {
        self.simulated_s += duration_s;
        match outcome {
            Outcome::Bode(b) => self.bode.push(b),
            Outcome::Sine(t, lb) => {
                self.turnaround.push(t);
                if lb.is_some() {
                    self.leg_balance = lb;
                }
            }
            Outcome::Repeat(r) => self.repeatability = Some(r),
            Outcome::Step(d) => self.delay = Some(d),
        }
    }
}

/// The figures of `test`, which commanded `input`, from what `trace` recorded.
pub fn analyse(test: Test, input: &Input, trace: &Trace) -> Result<Outcome, Error> {
    let short = |why| Error::Analysis {
        test: test.name(),
        why,
    };
    let (_, dur) = test.input(&crate::input::Envelope::SIM);
    if trace.t_s.last().is_none_or(|t| *t < dur - 2.0 * trace.dt_s) {
        return Err(short("the trace ends before the input does"));
    }
    if trace.dt_s.is_nan() || trace.dt_s <= 0.0 || trace.acc.len() != trace.t_s.len() {
        return Err(short(
            "no uniform time base or no accelerations in the trace",
        ));
    }
    Ok(match (test, input) {
        (Test::Sweep(axis), Input::Dwells(ds)) => Outcome::Bode(bode(trace, axis, ds)),
        (Test::Sine(axis), _) => analyse_sine(trace, axis),
        (Test::Repeat, _) => analyse_repeat(trace),
        (Test::Step, _) => analyse_step(trace),
        (Test::Sweep(_), Input::Step { .. }) => return Err(short("a sweep without dwells")),
    })
}

fn response(tr: &Trace, axis: usize, d: &Dwell, of: &[[f64; 6]]) -> (f64, f64, f64) {
    let (a, b) = d.window_s();
    let idx: Vec<usize> = (0..tr.t_s.len())
        .filter(|&k| tr.t_s[k] >= a && tr.t_s[k] < b - 1e-9)
        .collect();
    let t: Vec<f64> = idx.iter().map(|&k| tr.t_s[k]).collect();
    let c: Vec<f64> = idx.iter().map(|&k| tr.cmd[k][axis]).collect();
    let m: Vec<f64> = idx.iter().map(|&k| of[k][axis]).collect();
    an::dwell_response(&t, &c, &m, d.f_hz)
}

fn bode(tr: &Trace, axis: usize, dwells: &[Dwell]) -> AxisBode {
    let (mut g, mut p, mut res) = (Vec::new(), Vec::new(), Vec::new());
    for d in dwells {
        let (gain, phase, residual) = response(tr, axis, d, &tr.meas);
        g.push(20.0 * gain.log10());
        p.push(phase);
        res.push(residual);
    }
    an::unwrap(&mut p);
    let phase_deg: Vec<f64> = p.iter().map(|v| v.to_degrees()).collect();
    let f_hz: Vec<f64> = dwells.iter().map(|d| d.f_hz).collect();
    let shaped = (tr.shaped.len() == tr.t_s.len()).then(|| {
        let (mut sg, mut sp) = (Vec::new(), Vec::new());
        for d in dwells {
            let (gain, phase, _) = response(tr, axis, d, &tr.shaped);
            sg.push(20.0 * gain.log10());
            sp.push(phase);
        }
        an::unwrap(&mut sp);
        (sg, sp.iter().map(|v| v.to_degrees()).collect())
    });
    let (shaped_gain_db, shaped_phase_deg) = shaped.unzip();
    let valid: Vec<bool> = res.iter().map(|r| *r <= RESIDUAL_MAX).collect();
    let n = valid.iter().take_while(|v| **v).count();
    let peak_gain_db = (0..n)
        .max_by(|&i, &j| g[i].total_cmp(&g[j]))
        .map(|k| (g[k], f_hz[k]));
    AxisBode {
        axis: AXES[axis],
        bandwidth_3db_hz: an::first_crossing_below(&f_hz[..n], &g[..n], -3.0),
        f_90deg_hz: an::first_crossing_below(&f_hz[..n], &phase_deg[..n], -90.0),
        last_valid_hz: n.checked_sub(1).map(|k| f_hz[k]),
        peak_gain_db,
        valid,
        amplitude: dwells.iter().map(|d| d.amplitude).collect(),
        f_hz,
        gain_db: g,
        phase_deg,
        residual: res,
        shaped_gain_db,
        shaped_phase_deg,
    }
}

fn conditioned(tr: &Trace, k: usize) -> Vec<f64> {
    let x: Vec<f64> = tr.acc.iter().map(|a| a[k]).collect();
    an::zero_phase_low_pass(&x, ACCEL_LP_HZ, 1.0 / tr.dt_s)
}

fn leg_balance(tr: &Trace, (from, to): (f64, f64)) -> LegBalance {
    let errs: Vec<[f64; 6]> = tr
        .leg_err
        .iter()
        .zip(&tr.leg_t_s)
        .filter(|(_, t)| **t >= from && **t < to)
        .map(|(e, _)| *e)
        .collect();
    let (peak, rms) = an::leg_spread(&errs);
    let n = errs.len().max(1) as f64;
    LegBalance {
        spread_peak_mm: peak * 1e3,
        spread_rms_mm: rms * 1e3,
        leg_rms_mm: core::array::from_fn(|i| {
            (errs.iter().map(|e| e[i] * e[i]).sum::<f64>() / n).sqrt() * 1e3
        }),
    }
}

fn analyse_sine(tr: &Trace, axis: usize) -> Outcome {
    let (_, d, _) = turn_sine(axis);
    let (from, to) = d.window_s();
    let keep: Vec<usize> = (0..tr.t_s.len())
        .filter(|&k| tr.t_s[k] >= from && tr.t_s[k] < to)
        .collect();
    let pick = |v: &[f64]| -> Vec<f64> { keep.iter().map(|&k| v[k] / G).collect() };
    let t: Vec<f64> = keep.iter().map(|&k| tr.t_s[k] - d.start_s).collect();
    let ideal: Vec<f64> = tr.cmd_acc.iter().map(|c| c[axis]).collect();
    let raw: Vec<f64> = tr.acc.iter().map(|c| c[axis]).collect();
    let filt = conditioned(tr, axis);
    let bump =
        |m: &[f64]| an::turnaround_bump(&t, &pick(&ideal), &pick(m), TURN_HZ, 0.0, TURN_WINDOW);
    let turn = Turnaround {
        axis: AXES[axis],
        f_hz: TURN_HZ,
        amplitude_m: TURN_AMP_M,
        raw_g: bump(&raw),
        filtered_g: bump(&filt),
    };
    let balance = (axis == 2).then(|| leg_balance(tr, (from, to)));
    Outcome::Sine(turn, balance)
}

/// The first sample at or after `t` (half a sample early counts).
fn index_at(tr: &Trace, t: f64) -> usize {
    tr.t_s
        .iter()
        .position(|s| *s >= t - 0.5 * tr.dt_s)
        .unwrap_or(tr.t_s.len())
}

fn analyse_repeat(tr: &Trace) -> Outcome {
    let n = (REPEAT_LEN_S / tr.dt_s).round() as usize;
    let len = tr.acc.len();
    let k1 = index_at(tr, REST_S).min(len);
    let k2 = index_at(tr, REPEAT_SECOND_S).min(len);
    let n = n.min(len - k1).min(len - k2);
    let filt: Vec<Vec<f64>> = (0..3).map(|k| conditioned(tr, k)).collect();
    let f3 = |k: usize| -> [f64; 3] { [filt[0][k], filt[1][k], filt[2][k]] };
    let (raw_peak, _) = an::difference(&tr.acc[k1..k1 + n], &tr.acc[k2..k2 + n]);
    let a1: Vec<[f64; 3]> = (k1..k1 + n).map(f3).collect();
    let a2: Vec<[f64; 3]> = (k2..k2 + n).map(f3).collect();
    let (peak, rms) = an::difference(&a1, &a2);
    Outcome::Repeat(Repeatability {
        peak_raw_g: raw_peak / G,
        peak_filtered_g: peak / G,
        rms_filtered_g: rms / G,
        tolerance_g: REPEAT_TOL_G,
        within_tolerance: peak / G <= REPEAT_TOL_G,
    })
}

fn analyse_step(tr: &Trace) -> Outcome {
    let th = STEP_THRESHOLD * STEP_M;
    let ms =
        |x: &[f64], level: f64| an::first_motion(&tr.t_s, x, STEP_AT_S, level).map(|d| d * 1e3);
    let z: Vec<f64> = tr.meas.iter().map(|m| m[2]).collect();
    let shaped: Vec<f64> = tr.shaped.iter().map(|m| m[2]).collect();
    Outcome::Step(Delay {
        step_m: STEP_M,
        threshold_m: th,
        delay_ms: ms(&z, th),
        half_ms: ms(&z, 0.5 * STEP_M),
        shaped_delay_ms: if shaped.is_empty() {
            None
        } else {
            ms(&shaped, th)
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::Envelope;

    #[test]
    fn a_crossing_never_rests_on_an_invalid_dwell() {
        // The platform follows exactly to 10 Hz; above, it moves a tenth of
        // the command buried in noise: -20 dB, but every such dwell invalid.
        let test = Test::Sweep(0);
        let (input, dur) = test.input(&Envelope::SIM);
        let mut tr = Trace {
            dt_s: 1e-3,
            ..Trace::default()
        };
        let mut seed = 12345_u64;
        for k in 0..=(dur / 1e-3) as usize {
            let t = k as f64 * 1e-3;
            let (q, _, a) = input.at(t);
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 2e-3;
            let fast = match &input {
                Input::Dwells(ds) => ds
                    .iter()
                    .any(|d| d.f_hz > 12.0 && d.at(t) != (0.0, 0.0, 0.0)),
                Input::Step { .. } => false,
            };
            let mut m = q;
            if fast {
                m[0] = 0.1 * q[0] + noise;
            }
            tr.t_s.push(t);
            tr.cmd.push(q);
            tr.cmd_acc.push(a);
            tr.meas.push(m);
        }
        tr.differentiate_pose();
        let Outcome::Bode(b) = analyse(test, &input, &tr).unwrap() else {
            panic!("a sweep gives Bode data");
        };
        let k14 = b.f_hz.iter().position(|f| *f == 14.0).unwrap();
        assert!(b.gain_db[k14] < -3.0 && !b.valid[k14], "{b:?}");
        assert!(b.valid[..k14].iter().all(|v| *v), "{b:?}");
        assert_eq!((b.bandwidth_3db_hz, b.last_valid_hz), (None, Some(10.0)));
        assert!(crate::verdict::frequency_response(&b).pass);
    }
}
