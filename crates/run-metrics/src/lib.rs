//! # run-metrics: the figures a control run is judged by
//!
//! `cargo xtask sim` prints one table per comparison (README, "The two
//! commands"): error RMS and largest magnitude, the rise, settling and overshoot
//! of a step, valve RMS and the fraction of samples at the valve limit. This
//! crate computes those figures in one pass over a run's samples, so the
//! simulator, a rig log read back by `cargo xtask plot` and any user's own
//! scripts compute them the same way. The paper states its comparison in these
//! terms (tracking error magnitudes of Figs. 4-7) without defining them; the
//! definitions here are the usual ones of control engineering: 10-90 % rise
//! time, settling into a band of the step's size (2 % by default) measured from
//! the step, overshoot as the largest excursion past the target in % of the
//! step. Smoothness, which the paper does not state, is the acceleration
//! above a cut-off ([`HighPassAccel`]: differentiated twice, high-passed at
//! 5 Hz in `cargo xtask sim`, RMS in g per axis). Cue quality, for motion
//! cueing, is [`CueChannel`]: a channel's error in the band a person
//! perceives as motion, the vibration above it, the magnitude ratio and the
//! false cues.
//!
//! Everything is `no_std`, streaming (push one sample at a time, read the
//! figures at any point) and allocation-free.
//!
//! ```
//! use run_metrics::{ErrorStats, LimitFraction, StepSpec, step_response};
//!
//! // RMS and largest magnitude.
//! let mut e = ErrorStats::new();
//! for x in [3.0, -4.0] {
//!     e.push(x);
//! }
//! assert_eq!(e.max(), 4.0);
//! assert!((e.rms() - 12.5f64.sqrt()).abs() < 1e-12);
//!
//! // Fraction of samples at a +-1 limit.
//! let mut sat = LimitFraction::new(1.0);
//! for u in [0.5, 1.0, -2.0, 0.0] {
//!     sat.push(u);
//! }
//! assert_eq!(sat.fraction(), 0.5);
//!
//! // A first-order step (time constant 1 s, step at 0 s): rise ln 9 s,
//! // settling into 2 % after ln 50 s, no overshoot.
//! let spec = StepSpec::new(0.0, 1.0, 0.0);
//! let r = step_response(&spec, (0..10_000).map(|k| {
//!     let t = k as f64 * 1e-3;
//!     (t, 1.0 - (-t).exp())
//! }));
//! assert!((r.rise_time_s.unwrap() - 9f64.ln()).abs() < 2e-3);
//! assert!((r.settling_time_s.unwrap() - 50f64.ln()).abs() < 2e-3);
//! assert_eq!(r.overshoot_pct, Some(0.0));
//! ```
#![no_std]

mod cue;
mod smoothness;

pub use cue::CueChannel;
pub use smoothness::{
    Above, Band, Below, Butterworth4, G_M_S2, HighPass, HighPassAccel, LowPass, butterworth4_gain,
    high_pass_accel_gain,
};

/// Root-mean-square and largest magnitude of a stream of errors: scalars
/// ([`push`](Self::push)) or the norms of vectors ([`push_norm_sq`](Self::push_norm_sq)).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorStats {
    sum_sq: f64,
    max: f64,
    n: usize,
}

impl ErrorStats {
    /// No samples yet.
    pub const fn new() -> Self {
        Self {
            sum_sq: 0.0,
            max: 0.0,
            n: 0,
        }
    }

    /// One scalar error.
    pub fn push(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.max = self.max.max(e.abs());
        self.n += 1;
    }

    /// One vector error, given as its squared norm (see [`diff_norm_sq`]).
    pub fn push_norm_sq(&mut self, norm_sq: f64) {
        self.sum_sq += norm_sq;
        self.max = self.max.max(libm::sqrt(norm_sq));
        self.n += 1;
    }

    /// `sqrt(sum e^2 / n)`; 0 with no samples.
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            libm::sqrt(self.sum_sq / self.n as f64)
        }
    }

    /// The largest magnitude; 0 with no samples. NaN samples are ignored
    /// here (they make [`rms`](Self::rms) NaN).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// Samples pushed.
    pub fn count(&self) -> usize {
        self.n
    }
}

/// `sum_k (a_k - b_k)^2` over the common length: the squared norm of an
/// error vector, for [`ErrorStats::push_norm_sq`].
pub fn diff_norm_sq(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Fraction of samples whose magnitude is at or beyond a limit (e.g. valve
/// commands requested beyond the valve's +-10 V).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitFraction {
    limit: f64,
    at_limit: usize,
    n: usize,
}

impl LimitFraction {
    /// Count samples with `|x| >= limit`.
    pub const fn new(limit: f64) -> Self {
        Self {
            limit,
            at_limit: 0,
            n: 0,
        }
    }

    /// One sample.
    pub fn push(&mut self, x: f64) {
        if x.abs() >= self.limit {
            self.at_limit += 1;
        }
        self.n += 1;
    }

    /// Samples at the limit over samples; 0 with no samples.
    pub fn fraction(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.at_limit as f64 / self.n as f64
        }
    }
}

/// A commanded step: from `from` to `to` at time `at_s`, with the bands its
/// figures are measured in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSpec {
    /// Value before the step.
    pub from: f64,
    /// Target after the step.
    pub to: f64,
    /// Time of the step, s.
    pub at_s: f64,
    /// Rise time is measured between these fractions of the step (0.1, 0.9).
    pub rise_fractions: (f64, f64),
    /// Settled: within this fraction of the step around the target (0.02).
    pub settling_band: f64,
}

impl StepSpec {
    /// A step with the usual bands: 10-90 % rise, 2 % settling.
    pub const fn new(from: f64, to: f64, at_s: f64) -> Self {
        Self {
            from,
            to,
            at_s,
            rise_fractions: (0.1, 0.9),
            settling_band: 0.02,
        }
    }
}

/// The figures of a step response. `None` where the response does not give
/// one: no rise when it never reached the upper rise fraction, no settling when
/// it was outside the band at its last sample, none at all without a sample
/// after the step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepResponse {
    /// Time from the first sample at the lower rise fraction to the first at
    /// the upper, s.
    pub rise_time_s: Option<f64>,
    /// From the step to the first sample after which the response stays in
    /// the settling band, s (0 when it never left it).
    pub settling_time_s: Option<f64>,
    /// Largest excursion past the target, % of the step (0 when none).
    pub overshoot_pct: Option<f64>,
}

/// A step response measured one sample at a time (samples before the step
/// are ignored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTracker {
    spec: StepSpec,
    t_low: Option<f64>,
    t_high: Option<f64>,
    /// First sample after the latest one outside the band.
    settled_since: Option<f64>,
    left_band: bool,
    peak_pct: Option<f64>,
}

impl StepTracker {
    /// `None` when the step has no size (`from == to`, or not finite).
    pub fn new(spec: StepSpec) -> Option<Self> {
        let size = spec.to - spec.from;
        if !(size.abs() > 0.0 && size.is_finite()) {
            return None;
        }
        Some(Self {
            spec,
            t_low: None,
            t_high: None,
            settled_since: None,
            left_band: false,
            peak_pct: None,
        })
    }

    /// One sample `y` at time `t_s`; samples must come in time order.
    pub fn push(&mut self, t_s: f64, y: f64) {
        let s = &self.spec;
        if t_s < s.at_s {
            return;
        }
        let frac = (y - s.from) / (s.to - s.from);
        if self.t_low.is_none() && frac >= s.rise_fractions.0 {
            self.t_low = Some(t_s);
        }
        if self.t_high.is_none() && frac >= s.rise_fractions.1 {
            self.t_high = Some(t_s);
        }
        if (frac - 1.0).abs() > s.settling_band {
            self.left_band = true;
            self.settled_since = None;
        } else if self.settled_since.is_none() {
            self.settled_since = Some(t_s);
        }
        let pct = (frac - 1.0) * 100.0;
        self.peak_pct = Some(self.peak_pct.map_or(pct, |m| m.max(pct)));
    }

    /// The figures of the samples so far.
    pub fn response(&self) -> StepResponse {
        let Some(peak) = self.peak_pct else {
            return StepResponse::default();
        };
        let rise_time_s = match (self.t_low, self.t_high) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        };
        let settling_time_s = if self.left_band {
            self.settled_since.map(|t| t - self.spec.at_s)
        } else {
            Some(0.0)
        };
        StepResponse {
            rise_time_s,
            settling_time_s,
            overshoot_pct: Some(peak.max(0.0)),
        }
    }
}

/// The figures of `(t_s, y)` samples (in time order) of a response to `spec`;
/// all `None` for a step of no size.
pub fn step_response(
    spec: &StepSpec,
    samples: impl IntoIterator<Item = (f64, f64)>,
) -> StepResponse {
    let Some(mut tracker) = StepTracker::new(*spec) else {
        return StepResponse::default();
    };
    for (t, y) in samples {
        tracker.push(t, y);
    }
    tracker.response()
}
