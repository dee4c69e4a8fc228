//! Smoothness: the acceleration a payload feels above a cut-off frequency.
//!
//! A motion platform that tracks well can still buzz: a lightly damped mode
//! (the oil columns), a limit cycle or switching in the controller shows as
//! acceleration far above the commanded motion's band, which an occupant
//! feels and a position-error RMS hides. [`HighPassAccel`] takes one sampled
//! position (m, or rad), differentiates it twice (the central second
//! difference), high-passes the result (a 4th-order Butterworth, bilinear
//! with the cut-off pre-warped, two second-order sections) and keeps the RMS
//! of what passes after a settling time. The definitions and their exact
//! discrete responses, which the tests check: `docs/controller.md`,
//! "Smoothness".

use crate::ErrorStats;

/// Standard gravity, m/s^2 (to state an acceleration in g).
pub const G_M_S2: f64 = 9.80665;

/// The quality factors of a 4th-order Butterworth's two sections,
/// `1 / (2 cos(pi/8))` and `1 / (2 cos(3 pi/8))`.
const BUTTERWORTH4_Q: [f64; 2] = [0.541_196_100_146_197, 1.306_562_964_876_376_5];

/// One second-order section, direct form II transposed: numerator
/// `b0 (1 + c z^-1 + z^-2)` (`c` = -2 for a high-pass, +2 for a low-pass).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Section {
    b0: f64,
    c: f64,
    a1: f64,
    a2: f64,
    z1: f64,
    z2: f64,
}

impl Section {
    /// `s^2 / (s^2 + (w/Q) s + w^2)` (high) or `w^2 / (...)` (low) through
    /// the bilinear transform, `k = tan(pi fc T)` (so that the cut-off is
    /// exact).
    fn new(k: f64, q: f64, high: bool) -> Self {
        let norm = 1.0 / (1.0 + k / q + k * k);
        Self {
            b0: if high { norm } else { k * k * norm },
            c: if high { -2.0 } else { 2.0 },
            a1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - k / q + k * k) * norm,
            z1: 0.0,
            z2: 0.0,
        }
    }

    /// One sample through the section.
    fn push(&mut self, x: f64) -> f64 {
        let y = self.b0 * x + self.z1;
        self.z1 = self.c * self.b0 * x - self.a1 * y + self.z2;
        self.z2 = self.b0 * x - self.a2 * y;
        y
    }
}

/// Which side of the cut-off a [`Butterworth4`] passes.
pub trait Band: Copy + core::fmt::Debug + PartialEq + private::Sealed {
    /// True for the high-pass.
    const HIGH: bool;
}

/// The band above the cut-off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Above;
/// The band below the cut-off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Below;

impl Band for Above {
    const HIGH: bool = true;
}
impl Band for Below {
    const HIGH: bool = false;
}

mod private {
    pub trait Sealed {}
    impl Sealed for super::Above {}
    impl Sealed for super::Below {}
}

/// A signal's part above ([`HighPass`]) or below ([`LowPass`]) a cut-off
/// frequency: a 4th-order Butterworth (bilinear, cut-off pre-warped), RMS and
/// largest magnitude of its output counted after a settling time; streaming
/// and allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth4<B: Band> {
    sections: [Section; 2],
    seen: usize,
    settle_samples: usize,
    stats: ErrorStats,
    band: core::marker::PhantomData<B>,
}

/// The 4th-order Butterworth high-pass.
pub type HighPass = Butterworth4<Above>;
/// The 4th-order Butterworth low-pass.
pub type LowPass = Butterworth4<Below>;

impl<B: Band> Butterworth4<B> {
    /// Samples every `period_s`, cut-off `cutoff_hz`, output counted from
    /// `settle_s` after the first sample on. `None` unless `0 < cutoff_hz <
    /// 1 / (2 period_s)` (below the Nyquist frequency), `period_s > 0` and
    /// `settle_s >= 0`, all finite.
    pub fn new(period_s: f64, cutoff_hz: f64, settle_s: f64) -> Option<Self> {
        let ok = period_s.is_finite()
            && period_s > 0.0
            && cutoff_hz.is_finite()
            && cutoff_hz > 0.0
            && cutoff_hz * 2.0 * period_s < 1.0
            && settle_s.is_finite()
            && settle_s >= 0.0;
        if !ok {
            return None;
        }
        let k = libm::tan(core::f64::consts::PI * cutoff_hz * period_s);
        Some(Self {
            sections: BUTTERWORTH4_Q.map(|q| Section::new(k, q, B::HIGH)),
            seen: 0,
            settle_samples: libm::ceil(settle_s / period_s - 1e-9) as usize,
            stats: ErrorStats::new(),
            band: core::marker::PhantomData,
        })
    }

    /// The next sample (one period after the last); its filtered value.
    pub fn push(&mut self, x: f64) -> f64 {
        let y = self.sections.iter_mut().fold(x, |v, s| s.push(v));
        if self.seen >= self.settle_samples {
            self.stats.push(y);
        }
        self.seen += 1;
        y
    }

    /// Whether the next sample is counted (the settling time is over).
    pub fn settled(&self) -> bool {
        self.seen >= self.settle_samples
    }

    /// RMS of the output counted so far; 0 before any.
    pub fn rms(&self) -> f64 {
        self.stats.rms()
    }

    /// Its largest magnitude; 0 before any.
    pub fn max(&self) -> f64 {
        self.stats.max()
    }

    /// Samples counted (after the settling time).
    pub fn count(&self) -> usize {
        self.stats.count()
    }
}

/// The magnitude of a [`Butterworth4`] of cut-off `cutoff_hz` sampled every
/// `period_s` at `f_hz` (exact for the discrete filter:
/// `1 / sqrt(1 + r^8)` with `r = tan(pi fc T) / tan(pi f T)` above, its
/// inverse below).
pub fn butterworth4_gain<B: Band>(period_s: f64, cutoff_hz: f64, f_hz: f64) -> f64 {
    let pi = core::f64::consts::PI;
    let r = libm::tan(pi * cutoff_hz * period_s) / libm::tan(pi * f_hz * period_s);
    let r = if B::HIGH { r } else { 1.0 / r };
    1.0 / libm::sqrt(1.0 + libm::pow(r, 8.0))
}

/// The acceleration of a sampled position above a cut-off frequency: RMS and
/// largest magnitude (m/s^2, or rad/s^2 for an angle), streaming and
/// allocation-free.
///
/// Sample `k` gives the acceleration `(x_k - 2 x_(k-1) + x_(k-2)) / T^2`
/// (from the third sample on), which a [`HighPass`] filters; its output is
/// counted from `settle_s` after the first position sample on (the start of
/// a run and the filter's own transient are not the ride). The second
/// difference reads a sine of frequency `f` as `(2 sin(pi f T) / T)^2`
/// instead of `(2 pi f)^2`: 6 % low at 14 Hz sampled at 100 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HighPassAccel {
    period_s: f64,
    filter: HighPass,
    prev: [f64; 2],
    seen: usize,
}

impl HighPassAccel {
    /// Positions every `period_s`, cut-off `cutoff_hz`, counted from
    /// `settle_s` after the first position sample on (the first two are
    /// never counted: they give no acceleration); `None` on the arguments
    /// [`HighPass::new`] refuses.
    pub fn new(period_s: f64, cutoff_hz: f64, settle_s: f64) -> Option<Self> {
        if !(settle_s.is_finite() && settle_s >= 0.0) {
            return None;
        }
        // The filter sees its first sample at the third position sample.
        let filter_settle = (settle_s - 2.0 * period_s).max(0.0);
        Some(Self {
            period_s,
            filter: HighPass::new(period_s, cutoff_hz, filter_settle)?,
            prev: [0.0; 2],
            seen: 0,
        })
    }

    /// The next position sample (one period after the last).
    pub fn push(&mut self, x: f64) {
        if self.seen >= 2 {
            let a = (x - 2.0 * self.prev[1] + self.prev[0]) / (self.period_s * self.period_s);
            self.filter.push(a);
        }
        self.prev = [self.prev[1], x];
        self.seen += 1;
    }

    /// RMS of the high-passed acceleration counted so far; 0 before any.
    pub fn rms(&self) -> f64 {
        self.filter.rms()
    }

    /// Its largest magnitude; 0 before any.
    pub fn max(&self) -> f64 {
        self.filter.max()
    }

    /// Samples counted (after the settling time).
    pub fn count(&self) -> usize {
        self.filter.count()
    }
}

/// The magnitude of [`HighPassAccel`]'s filter at `f_hz`
/// ([`butterworth4_gain`]), and of the second difference relative to the true
/// acceleration, `(sin(pi f T) / (pi f T))^2`: what a sine of acceleration
/// amplitude `A` at `f_hz` reads as, in amplitude, is `A` times their product.
pub fn high_pass_accel_gain(period_s: f64, cutoff_hz: f64, f_hz: f64) -> f64 {
    let filter = butterworth4_gain::<Above>(period_s, cutoff_hz, f_hz);
    let x = core::f64::consts::PI * f_hz * period_s;
    let diff = libm::sin(x) / x;
    filter * diff * diff
}
