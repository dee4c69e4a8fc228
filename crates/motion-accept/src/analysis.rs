//! The acceptance tests' analysis, on sampled signals only (no simulation
//! here, so a rig's recordings can go through the same functions): gain and
//! phase of a sine dwell by a single-bin discrete Fourier transform over whole
//! cycles, the -3 dB and -90 deg crossings of a Bode curve, the turn-around
//! bump, the leg balance spread, the repeatability difference and the
//! transport delay. Definitions and their sources are in `docs/acceptance.md`.

use std::f64::consts::TAU;

/// Gain (ratio), phase (rad) and residual of `measured` over `commanded` at
/// `f_hz`, both sampled at the times `t_s` (whole cycles give an exact answer
/// for a sine; the mean is removed first). The residual is the fraction of
/// the measured variance the fitted sine does not explain (noise, harmonics,
/// motion at other frequencies): near 0 for a clean linear response.
pub fn dwell_response(
    t_s: &[f64],
    commanded: &[f64],
    measured: &[f64],
    f_hz: f64,
) -> (f64, f64, f64) {
    let bin = |x: &[f64]| {
        let mean = x.iter().sum::<f64>() / x.len().max(1) as f64;
        let (mut re, mut im) = (0.0, 0.0);
        for (t, v) in t_s.iter().zip(x) {
            let (s, c) = (TAU * f_hz * t).sin_cos();
            re += (v - mean) * c;
            im -= (v - mean) * s;
        }
        (re, im)
    };
    let (cr, ci) = bin(commanded);
    let (mr, mi) = bin(measured);
    let c2 = cr * cr + ci * ci;
    let n = measured.len().max(1) as f64;
    if c2 == 0.0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    // H = M / C.
    let hr = (mr * cr + mi * ci) / c2;
    let hi = (mi * cr - mr * ci) / c2;
    let mean = measured.iter().sum::<f64>() / n;
    let var = measured.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let fit = 2.0 * (mr * mr + mi * mi) / (n * n);
    let residual = if var > 0.0 {
        (1.0 - fit / var).max(0.0)
    } else {
        0.0
    };
    (hr.hypot(hi), hi.atan2(hr), residual)
}

/// Unwrap a phase curve (rad) along increasing frequency: each step is taken
/// within +-pi of the previous value.
pub fn unwrap(phase: &mut [f64]) {
    for k in 1..phase.len() {
        let mut d = phase[k] - phase[k - 1];
        while d > std::f64::consts::PI {
            phase[k] -= TAU;
            d -= TAU;
        }
        while d < -std::f64::consts::PI {
            phase[k] += TAU;
            d += TAU;
        }
    }
}

/// The first frequency where `value` falls below `level`, interpolated
/// linearly in `value` against log frequency between the two dwells around
/// the crossing; `None` if it never does.
pub fn first_crossing_below(f_hz: &[f64], value: &[f64], level: f64) -> Option<f64> {
    if value.first().is_some_and(|v| *v < level) {
        return f_hz.first().copied();
    }
    for k in 1..f_hz.len().min(value.len()) {
        let (v0, v1) = (value[k - 1], value[k]);
        if v0 >= level && v1 < level {
            let u = (v0 - level) / (v0 - v1);
            let (l0, l1) = (f_hz[k - 1].ln(), f_hz[k].ln());
            return Some((l0 + u * (l1 - l0)).exp());
        }
    }
    None
}

/// The turn-around bump of a sine `x = A sin(2 pi f t)`: the largest
/// `|a_measured - a_ideal|` within `window` of a velocity reversal (the
/// sine's extremes), and the same outside the windows (the baseline the
/// bump stands out from), both in the units of `a`; the peak measured and
/// ideal accelerations near the reversals too.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Bump {
    /// Largest deviation near a reversal.
    pub at_reversal: f64,
    /// Largest deviation away from the reversals.
    pub elsewhere: f64,
    /// Largest |measured acceleration| near a reversal.
    pub peak_measured: f64,
    /// Largest |ideal acceleration| (the sine's `A w^2`).
    pub peak_ideal: f64,
}

/// [`Bump`] over samples at `t_s` from `from_s` on; `phase(t)` of the sine is
/// `2 pi f t`; `window` is a fraction of the period on each side.
pub fn turnaround_bump(
    t_s: &[f64],
    ideal: &[f64],
    measured: &[f64],
    f_hz: f64,
    from_s: f64,
    window: f64,
) -> Bump {
    let mut b = Bump {
        at_reversal: 0.0,
        elsewhere: 0.0,
        peak_measured: 0.0,
        peak_ideal: 0.0,
    };
    for ((t, a_i), a_m) in t_s.iter().zip(ideal).zip(measured) {
        if *t < from_s {
            continue;
        }
        // Reversals at cycle fractions 1/4 and 3/4.
        let frac = (t * f_hz).fract();
        let near = [0.25, 0.75].iter().any(|r| (frac - r).abs() <= window);
        let d = (a_m - a_i).abs();
        b.peak_ideal = b.peak_ideal.max(a_i.abs());
        if near {
            b.at_reversal = b.at_reversal.max(d);
            b.peak_measured = b.peak_measured.max(a_m.abs());
        } else {
            b.elsewhere = b.elsewhere.max(d);
        }
    }
    b
}

/// The spread of the six legs' errors at each sample: max minus min; its
/// largest value and its RMS.
pub fn leg_spread(errors: &[[f64; 6]]) -> (f64, f64) {
    let (mut peak, mut sq) = (0.0_f64, 0.0);
    for e in errors {
        let hi = e.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = e.iter().copied().fold(f64::INFINITY, f64::min);
        peak = peak.max(hi - lo);
        sq += (hi - lo).powi(2);
    }
    (peak, (sq / errors.len().max(1) as f64).sqrt())
}

/// Largest and RMS norm of the difference of two equally long vector
/// series (the repeatability of an acceleration).
pub fn difference(a: &[[f64; 3]], b: &[[f64; 3]]) -> (f64, f64) {
    let (mut peak, mut sq, mut n) = (0.0_f64, 0.0, 0usize);
    for (x, y) in a.iter().zip(b) {
        let d = ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt();
        peak = peak.max(d);
        sq += d * d;
        n += 1;
    }
    (peak, (sq / n.max(1) as f64).sqrt())
}

/// The first time at or after `step_s` when `|x - x(step)|` exceeds
/// `threshold`, minus `step_s`; `None` if it never does.
pub fn first_motion(t_s: &[f64], x: &[f64], step_s: f64, threshold: f64) -> Option<f64> {
    let k0 = t_s.iter().position(|t| *t >= step_s - 1e-12)?;
    let x0 = x[k0];
    (k0..t_s.len().min(x.len()))
        .find(|&k| (x[k] - x0).abs() > threshold)
        .map(|k| t_s[k] - step_s)
}

/// A second-order Butterworth low-pass at `fc_hz` run forwards then
/// backwards (zero phase), for accelerations sampled at `fs_hz` (the usual
/// conditioning of an accelerometer channel; `docs/acceptance.md`).
pub fn zero_phase_low_pass(x: &[f64], fc_hz: f64, fs_hz: f64) -> Vec<f64> {
    // Bilinear transform with pre-warping.
    let k = (std::f64::consts::PI * fc_hz / fs_hz).tan();
    let q = std::f64::consts::FRAC_1_SQRT_2;
    let norm = 1.0 / (1.0 + k / q + k * k);
    let b0 = k * k * norm;
    let (b1, b2) = (2.0 * b0, b0);
    let a1 = 2.0 * (k * k - 1.0) * norm;
    let a2 = (1.0 - k / q + k * k) * norm;
    let run = |input: &mut dyn Iterator<Item = f64>| -> Vec<f64> {
        let mut out = Vec::new();
        let (mut x1, mut x2, mut y1, mut y2) = (f64::NAN, 0.0, 0.0, 0.0);
        for v in input {
            if x1.is_nan() {
                // Start at rest at the first value.
                (x1, x2, y1, y2) = (v, v, v, v);
            }
            let y = b0 * v + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
            (x2, x1, y2, y1) = (x1, v, y1, y);
            out.push(y);
        }
        out
    };
    let fwd = run(&mut x.iter().copied());
    let mut back = run(&mut fwd.iter().rev().copied());
    back.reverse();
    back
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(fs: f64, t1: f64) -> Vec<f64> {
        (0..(fs * t1) as usize).map(|k| k as f64 / fs).collect()
    }

    #[test]
    fn dwell_gain_and_phase_of_a_known_sine() {
        // measured = 0.7 sin(w t - 0.4) + offset + a harmonic: gain 0.7, phase -0.4.
        let f = 3.0;
        let t = grid(1000.0, 2.0);
        let c: Vec<f64> = t.iter().map(|t| 0.01 * (TAU * f * t).sin()).collect();
        let m: Vec<f64> = t
            .iter()
            .map(|t| 1.2 + 0.007 * (TAU * f * t - 0.4).sin() + 0.002 * (2.0 * TAU * f * t).sin())
            .collect();
        let (g, p, r) = dwell_response(&t, &c, &m, f);
        assert!((g - 0.7).abs() < 1e-9 && (p + 0.4).abs() < 1e-9, "{g} {p}");
        // The harmonic's share of the variance: 0.002^2 / (0.007^2 + 0.002^2).
        assert!((r - 4.0 / 53.0).abs() < 1e-9, "{r}");
    }

    #[test]
    fn crossings_of_a_first_order_lag() {
        // 1 / (1 + s / wc), wc = 2 pi 5 Hz: -3 dB and -45 deg at 5 Hz.
        let f: Vec<f64> = [0.1, 0.5, 1.0, 2.0, 4.0, 6.0, 10.0, 20.0].into();
        let h = |f: f64| 1.0 / (1.0 + (f / 5.0).powi(2)).sqrt();
        let db: Vec<f64> = f.iter().map(|f| 20.0 * h(*f).log10()).collect();
        let ph: Vec<f64> = f.iter().map(|f| -(f / 5.0).atan().to_degrees()).collect();
        let f3 = first_crossing_below(&f, &db, -3.0103).unwrap();
        assert!((f3 - 5.0).abs() < 0.15, "{f3}");
        // Linear in log frequency between dwells at 4 and 6 Hz: 2 % low.
        let f45 = first_crossing_below(&f, &ph, -45.0).unwrap();
        assert!((f45 - 5.0).abs() < 0.15, "{f45}");
        assert_eq!(first_crossing_below(&f, &ph, -90.0), None);
    }

    #[test]
    fn unwrap_keeps_a_growing_lag_continuous() {
        let mut p = vec![-3.0, 3.0, 2.0];
        unwrap(&mut p);
        assert!((p[1] - (3.0 - TAU)).abs() < 1e-12 && (p[2] - (2.0 - TAU)).abs() < 1e-12);
    }

    #[test]
    fn bump_found_at_the_reversal_only() {
        let f = 0.5;
        let t = grid(1000.0, 4.0);
        let w = TAU * f;
        let ideal: Vec<f64> = t.iter().map(|t| -0.1 * w * w * (w * t).sin()).collect();
        let meas: Vec<f64> = t
            .iter()
            .zip(&ideal)
            .map(|(t, a)| {
                if (t - 2.5).abs() < 0.005 {
                    a + 0.3
                } else {
                    *a + 0.01
                }
            })
            .collect();
        let b = turnaround_bump(&t, &ideal, &meas, f, 0.0, 0.05);
        assert!(
            (b.at_reversal - 0.3).abs() < 1e-12 && (b.elsewhere - 0.01).abs() < 1e-12,
            "{b:?}"
        );
        assert!((b.peak_ideal - 0.1 * w * w).abs() < 1e-3);
    }

    #[test]
    fn spread_difference_and_first_motion() {
        let e = [[0.0, 1.0, -1.0, 0.5, 0.0, 0.0], [0.0; 6]];
        let (peak, rms) = leg_spread(&e);
        assert_eq!(peak, 2.0);
        assert!((rms - 2.0_f64.sqrt()).abs() < 1e-12);
        let (p, r) = difference(&[[0.0, 3.0, 4.0], [0.0; 3]], &[[0.0; 3], [0.0; 3]]);
        assert_eq!((p, r), (5.0, (12.5_f64).sqrt()));
        let t = grid(1000.0, 1.0);
        let x: Vec<f64> = t
            .iter()
            .map(|t| if *t > 0.512 { t - 0.512 } else { 0.0 })
            .collect();
        let d = first_motion(&t, &x, 0.5, 1e-3).unwrap();
        assert!((d - 0.013).abs() < 1.5e-3, "{d}");
        assert_eq!(first_motion(&t, &x, 0.5, 10.0), None);
    }

    #[test]
    fn low_pass_passes_dc_and_cuts_above() {
        let fs = 1000.0;
        let t = grid(fs, 4.0);
        let x: Vec<f64> = t.iter().map(|t| 1.0 + (TAU * 100.0 * t).sin()).collect();
        let y = zero_phase_low_pass(&x, 10.0, fs);
        let mid = &y[1000..3000];
        // 100 Hz at 10 Hz cut-off, twice through a 2nd-order filter: -80 dB.
        assert!(
            mid.iter().all(|v| (v - 1.0).abs() < 1e-3),
            "{:?}",
            &mid[..4]
        );
    }
}
