//! Cue quality: how well a motion platform delivers what a motion cueing
//! algorithm was asked to reproduce, channel by channel, in the band a person
//! perceives as motion.
//!
//! One [`CueChannel`] takes, each sample, the cue wanted (the vehicle's cue as
//! the washout scales it) and the cue delivered (what the platform produced
//! at the occupant's head), in one channel: a specific force (m/s^2, its
//! deviation from 1 g for the vertical) or an angular rate (rad/s). Both pass
//! a 4th-order Butterworth low-pass at the perception band's top: the
//! vestibular organs read motion below it, and what lies above is felt as
//! vibration, counted on its own (the high-passed difference). In that band
//! it keeps the error's RMS and maximum, the delivered-to-wanted magnitude
//! ratio, and the false cues: time during which the delivered cue is above
//! the perception threshold with the opposite sign of a wanted cue that is
//! itself above it (*wrong sign*), or while the wanted cue is below it and
//! the two differ by more than the threshold (*spurious*: a washout's
//! return, a ringing). The definitions and the
//! thresholds used: `docs/acceptance.md`, "`cargo xtask sim --cueing`".

use crate::smoothness::{HighPass, LowPass};

/// The perceived-band figures of one cue channel, streaming and
/// allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CueChannel {
    wanted: LowPass,
    delivered: LowPass,
    error: crate::ErrorStats,
    vibration: HighPass,
    threshold: f64,
    sum_ww: f64,
    sum_dd: f64,
    wrong_sign: usize,
    spurious: usize,
}

impl CueChannel {
    /// Samples every `period_s`; the perception band below `band_hz`; a cue
    /// is perceived when its magnitude exceeds `threshold` (> 0); figures
    /// counted from `settle_s` after the first sample on. `None` on the
    /// arguments [`LowPass::new`](crate::LowPass::new) refuses or a threshold
    /// that is not positive and finite.
    pub fn new(period_s: f64, band_hz: f64, threshold: f64, settle_s: f64) -> Option<Self> {
        if !(threshold.is_finite() && threshold > 0.0) {
            return None;
        }
        Some(Self {
            wanted: LowPass::new(period_s, band_hz, settle_s)?,
            delivered: LowPass::new(period_s, band_hz, settle_s)?,
            error: crate::ErrorStats::new(),
            vibration: HighPass::new(period_s, band_hz, settle_s)?,
            threshold,
            sum_ww: 0.0,
            sum_dd: 0.0,
            wrong_sign: 0,
            spurious: 0,
        })
    }

    /// The next sample: the cue wanted and the cue delivered.
    pub fn push(&mut self, wanted: f64, delivered: f64) {
        let counted = self.wanted.settled();
        let w = self.wanted.push(wanted);
        let d = self.delivered.push(delivered);
        self.vibration.push(delivered - wanted);
        if !counted {
            return;
        }
        self.error.push(d - w);
        self.sum_ww += w * w;
        self.sum_dd += d * d;
        if d.abs() > self.threshold {
            if w.abs() <= self.threshold {
                if (d - w).abs() > self.threshold {
                    self.spurious += 1;
                }
            } else if (w > 0.0) != (d > 0.0) {
                self.wrong_sign += 1;
            }
        }
    }

    /// RMS of the perceived-band error (delivered minus wanted); 0 before any.
    pub fn error_rms(&self) -> f64 {
        self.error.rms()
    }

    /// Largest magnitude of the perceived-band error.
    pub fn error_max(&self) -> f64 {
        self.error.max()
    }

    /// RMS of the difference above the band (vibration, not a cue).
    pub fn vibration_rms(&self) -> f64 {
        self.vibration.rms()
    }

    /// RMS of the delivered over RMS of the wanted perceived-band cue: 1
    /// when the magnitudes agree; `None` when no cue was wanted.
    pub fn magnitude_ratio(&self) -> Option<f64> {
        (self.sum_ww > 0.0).then(|| libm::sqrt(self.sum_dd / self.sum_ww))
    }

    /// Fraction of the counted samples with a wrong-sign cue.
    pub fn wrong_sign_fraction(&self) -> f64 {
        self.fraction(self.wrong_sign)
    }

    /// Fraction of the counted samples with a spurious cue.
    pub fn spurious_fraction(&self) -> f64 {
        self.fraction(self.spurious)
    }

    /// Samples counted (after the settling time).
    pub fn count(&self) -> usize {
        self.error.count()
    }

    fn fraction(&self, n: usize) -> f64 {
        match self.count() {
            0 => 0.0,
            c => n as f64 / c as f64,
        }
    }
}
