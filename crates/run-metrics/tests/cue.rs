//! The low-pass and the cue-quality figures against sines whose filtered
//! amplitude, sign and time above a threshold are known in closed form.

use std::f64::consts::PI;

use run_metrics::{Above, Below, CueChannel, LowPass, butterworth4_gain};

const T: f64 = 1e-3;
const BAND_HZ: f64 = 10.0;

fn sine(a: f64, f: f64, k: usize) -> f64 {
    a * (2.0 * PI * f * k as f64 * T).sin()
}

#[test]
fn the_low_pass_passes_and_rejects_sines_as_its_exact_response_says() {
    for (f, lo, hi) in [(1.0, 0.999, 1.0), (10.0, 0.70, 0.71), (30.0, 0.0, 0.02)] {
        let g = butterworth4_gain::<Below>(T, BAND_HZ, f);
        assert!((lo..=hi).contains(&g), "{f} Hz: gain {g}");
        // 1 s to settle, then 10 s: whole periods of each sine.
        let mut lp = LowPass::new(T, BAND_HZ, 1.0).unwrap();
        for k in 0..11_000 {
            lp.push(sine(1.0, f, k));
        }
        let want = g / 2f64.sqrt();
        assert!(
            (lp.rms() - want).abs() < 2e-3 * want.max(1e-3),
            "{f} Hz: {} vs {want}",
            lp.rms()
        );
    }
    // The high-pass's and the low-pass's gains are power complementary.
    let (h, l) = (
        butterworth4_gain::<Above>(T, BAND_HZ, 7.0),
        butterworth4_gain::<Below>(T, BAND_HZ, 7.0),
    );
    assert!((h * h + l * l - 1.0).abs() < 1e-12);
}

fn channel(wanted: impl Fn(usize) -> f64, delivered: impl Fn(usize) -> f64) -> CueChannel {
    let mut c = CueChannel::new(T, BAND_HZ, 0.5, 1.0).unwrap();
    for k in 0..11_000 {
        c.push(wanted(k), delivered(k));
    }
    c
}

#[test]
fn a_cue_delivered_exactly_has_no_error_and_no_false_cue() {
    let c = channel(|k| sine(1.0, 0.5, k), |k| sine(1.0, 0.5, k));
    assert_eq!(c.count(), 10_000);
    assert!(c.error_rms() < 1e-12 && c.vibration_rms() < 1e-12);
    assert!((c.magnitude_ratio().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!((c.wrong_sign_fraction(), c.spurious_fraction()), (0.0, 0.0));
}

#[test]
fn a_reversed_cue_is_wrong_sign_for_the_time_both_are_above_the_threshold() {
    // |sin| above 0.5 for 1 - (2/pi) asin(0.5) = 2/3 of the time (0.5 Hz
    // lies in the band: the filter's lag is 0.05 rad there, its gain 1).
    let c = channel(|k| sine(1.0, 0.5, k), |k| -sine(1.0, 0.5, k));
    assert!(
        (c.wrong_sign_fraction() - 2.0 / 3.0).abs() < 2e-3,
        "{}",
        c.wrong_sign_fraction()
    );
    assert_eq!(c.spurious_fraction(), 0.0);
    assert!((c.magnitude_ratio().unwrap() - 1.0).abs() < 1e-3);
    assert!((c.error_rms() - 2.0 / 2f64.sqrt()).abs() < 2e-3);
}

#[test]
fn a_cue_where_none_was_wanted_is_spurious_and_a_half_cue_reads_half() {
    let c = channel(|_| 0.0, |k| sine(1.0, 0.5, k));
    assert!((c.spurious_fraction() - 2.0 / 3.0).abs() < 2e-3);
    assert_eq!(c.magnitude_ratio(), None);
    let half = channel(|k| sine(1.0, 0.5, k), |k| sine(0.5, 0.5, k));
    assert!((half.magnitude_ratio().unwrap() - 0.5).abs() < 1e-3);
    assert_eq!(half.wrong_sign_fraction(), 0.0);
}

#[test]
fn a_buzz_above_the_band_is_vibration_not_a_cue_error() {
    // 0.2 at 40 Hz on top of the delivered cue: the high-pass passes it
    // (gain 1 - 2e-5), the perceived band keeps 0.4 % of it.
    let c = channel(
        |k| sine(1.0, 0.5, k),
        |k| sine(1.0, 0.5, k) + sine(0.2, 40.0, k),
    );
    let buzz = 0.2 / 2f64.sqrt();
    let (hp, lp) = (
        butterworth4_gain::<Above>(T, BAND_HZ, 40.0),
        butterworth4_gain::<Below>(T, BAND_HZ, 40.0),
    );
    assert!(
        (c.vibration_rms() - hp * buzz).abs() < 2e-3 * buzz,
        "{}",
        c.vibration_rms()
    );
    assert!(
        (c.error_rms() - lp * buzz).abs() < 0.05 * lp * buzz,
        "{} vs {}",
        c.error_rms(),
        lp * buzz
    );
    assert_eq!((c.wrong_sign_fraction(), c.spurious_fraction()), (0.0, 0.0));
}

#[test]
fn bad_arguments_are_refused() {
    assert!(CueChannel::new(T, BAND_HZ, 0.0, 1.0).is_none());
    assert!(CueChannel::new(T, BAND_HZ, f64::NAN, 1.0).is_none());
    assert!(CueChannel::new(T, 600.0, 0.5, 1.0).is_none());
}
