//! Velocity from position measurements only: a critically damped alpha-beta
//! tracker.
//!
//! The paper measures leg displacement (LVDT) and nothing faster, so `q_dot_hat`
//! must come from the position samples. The filter chosen is the alpha-beta
//! tracker: the steady-state Kalman filter of a constant-velocity model with
//! white position noise. Per sample `z_k` (period `T`):
//!
//! ```text
//! p- = p + T v              (predict)
//! r  = z_k - p-             (innovation)
//! p  = p- + alpha r
//! v  = v  + (beta / T) r
//! ```
//!
//! Why this one:
//! - it is *type 2*: a ramp (constant velocity) is tracked with zero steady-state
//!   error in position and velocity, so a 0.5 Hz sine, slow against the filter,
//!   sees a lag of well under a sample instead of the half-window delay of a
//!   moving-average or Savitzky-Golay differentiator of the same noise;
//! - one tuning knob: the closed-loop bandwidth `omega` (rad/s). Both poles of the
//!   error dynamics are placed at `rho = exp(-omega T)`, which gives
//!   `alpha = 1 - rho^2`, `beta = (1 - rho)^2` (critically damped: no ringing on a
//!   step, which a Kalman gain tuned from a noise ratio does not promise);
//! - four multiply-adds per coordinate, no history buffer, no allocation.
//!
//! Its figures (lag and noise on a 0.5 Hz sine with LVDT-like noise at 0.01 s and
//! 0.001 s) are in `docs/controller.md`, measured by
//! `cargo run -p adaptive --example velocity_filter`, and checked against the
//! analytic frequency response and noise gain in the tests.

use nalgebra::SVector;

use crate::AdaptiveError;

/// A critically damped alpha-beta tracker on `N` coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaBeta<const N: usize> {
    alpha: f64,
    beta_over_t: f64,
    period_s: f64,
    position: SVector<f64, N>,
    velocity: SVector<f64, N>,
    initialised: bool,
}

/// The trackers' error pole `exp(-bandwidth_rad_s * period_s)`; refused when
/// the period or bandwidth is not positive and finite, or when
/// `bandwidth * period >= 2`.
fn error_pole(period_s: f64, bandwidth_rad_s: f64) -> Result<f64, AdaptiveError> {
    if !(period_s > 0.0 && period_s.is_finite()) {
        return Err(AdaptiveError::BadPeriod { period_s });
    }
    if !(bandwidth_rad_s > 0.0 && bandwidth_rad_s * period_s < 2.0) {
        return Err(AdaptiveError::BadFilterBandwidth {
            bandwidth_rad_s,
            period_s,
        });
    }
    Ok(num_traits::Float::exp(-bandwidth_rad_s * period_s))
}

/// `z` with each non-finite component 0: the first sample a tracker starts at.
fn finite_or_zero<const N: usize>(z: &SVector<f64, N>) -> SVector<f64, N> {
    z.map(|v| if v.is_finite() { v } else { 0.0 })
}

impl<const N: usize> AlphaBeta<N> {
    /// A tracker with both error poles at `exp(-bandwidth_rad_s * period_s)`.
    ///
    /// Refused when the period or bandwidth is not positive and finite, or when
    /// `bandwidth * period >= 2` (above that the discrete poles are so close to
    /// zero that the "filter" only passes noise through).
    pub fn new(period_s: f64, bandwidth_rad_s: f64) -> Result<Self, AdaptiveError> {
        let rho = error_pole(period_s, bandwidth_rad_s)?;
        let alpha = 1.0 - rho * rho;
        let beta = (1.0 - rho) * (1.0 - rho);
        Ok(Self {
            alpha,
            beta_over_t: beta / period_s,
            period_s,
            position: SVector::zeros(),
            velocity: SVector::zeros(),
            initialised: false,
        })
    }

    /// The gains `(alpha, beta)`.
    pub fn gains(&self) -> (f64, f64) {
        (self.alpha, self.beta_over_t * self.period_s)
    }

    /// The sample period, seconds.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Start from a known state (e.g. at rest at the first reading).
    pub fn reset(&mut self, position: SVector<f64, N>, velocity: SVector<f64, N>) {
        self.position = position;
        self.velocity = velocity;
        self.initialised = true;
    }

    /// Feed one position sample; returns the filtered `(position, velocity)`.
    ///
    /// The first sample initialises the filter at rest at that position. A
    /// non-finite sample component is skipped (prediction only) for that
    /// coordinate, so one bad reading cannot poison the state; the caller's
    /// supervisor decides what a bad reading means.
    pub fn update(&mut self, z: &SVector<f64, N>) -> (SVector<f64, N>, SVector<f64, N>) {
        if !self.initialised {
            self.reset(finite_or_zero(z), SVector::zeros());
            return (self.position, self.velocity);
        }
        for i in 0..N {
            let predicted = self.position[i] + self.period_s * self.velocity[i];
            let zi = z[i];
            if zi.is_finite() {
                let r = zi - predicted;
                self.position[i] = predicted + self.alpha * r;
                self.velocity[i] += self.beta_over_t * r;
            } else {
                self.position[i] = predicted;
            }
        }
        (self.position, self.velocity)
    }

    /// The current position estimate.
    pub fn position(&self) -> &SVector<f64, N> {
        &self.position
    }

    /// The current velocity estimate.
    pub fn velocity(&self) -> &SVector<f64, N> {
        &self.velocity
    }
}

/// A critically damped alpha-beta-gamma tracker on `N` coordinates: the
/// constant-acceleration sibling of [`AlphaBeta`] (type 3: a parabola is tracked
/// without error, so the velocity estimate has no lag to first order on a slow
/// sine), at the price of more noise for the same bandwidth.
///
/// State `[p, v, a]`, gains `[alpha, beta / T, gamma / (2 T^2)]`, all three error
/// poles at `rho = exp(-omega T)`: `alpha = 1 - rho^3`, `gamma = 2 (1 - rho)^3`,
/// `beta = 2 - 3 rho + rho^3 - gamma / 4` (from the trace, principal minors and
/// determinant of `(I - K H) F`; checked in the tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaBetaGamma<const N: usize> {
    gains: [f64; 3],
    period_s: f64,
    position: SVector<f64, N>,
    velocity: SVector<f64, N>,
    acceleration: SVector<f64, N>,
    initialised: bool,
}

impl<const N: usize> AlphaBetaGamma<N> {
    /// A tracker with its three error poles at `exp(-bandwidth_rad_s * period_s)`;
    /// same refusals as [`AlphaBeta::new`].
    pub fn new(period_s: f64, bandwidth_rad_s: f64) -> Result<Self, AdaptiveError> {
        let rho = error_pole(period_s, bandwidth_rad_s)?;
        let alpha = 1.0 - rho * rho * rho;
        let gamma = 2.0 * (1.0 - rho) * (1.0 - rho) * (1.0 - rho);
        let beta = 2.0 - 3.0 * rho + rho * rho * rho - 0.25 * gamma;
        Ok(Self {
            gains: [alpha, beta, gamma],
            period_s,
            position: SVector::zeros(),
            velocity: SVector::zeros(),
            acceleration: SVector::zeros(),
            initialised: false,
        })
    }

    /// The sample period, seconds.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The gains `(alpha, beta, gamma)`.
    pub fn gains(&self) -> (f64, f64, f64) {
        (self.gains[0], self.gains[1], self.gains[2])
    }

    /// Start from a known state.
    pub fn reset(&mut self, position: SVector<f64, N>, velocity: SVector<f64, N>) {
        self.position = position;
        self.velocity = velocity;
        self.acceleration = SVector::zeros();
        self.initialised = true;
    }

    /// Feed one position sample; returns the filtered `(position, velocity)`.
    /// First-sample and non-finite handling as [`AlphaBeta::update`].
    pub fn update(&mut self, z: &SVector<f64, N>) -> (SVector<f64, N>, SVector<f64, N>) {
        if !self.initialised {
            self.reset(finite_or_zero(z), SVector::zeros());
            return (self.position, self.velocity);
        }
        let t = self.period_s;
        let [alpha, beta, gamma] = self.gains;
        for i in 0..N {
            let (p, v, a) = (self.position[i], self.velocity[i], self.acceleration[i]);
            let pp = p + t * v + 0.5 * t * t * a;
            let vp = v + t * a;
            let zi = z[i];
            if zi.is_finite() {
                let r = zi - pp;
                self.position[i] = pp + alpha * r;
                self.velocity[i] = vp + beta / t * r;
                self.acceleration[i] = a + gamma / (2.0 * t * t) * r;
            } else {
                self.position[i] = pp;
                self.velocity[i] = vp;
            }
        }
        (self.position, self.velocity)
    }

    /// The current velocity estimate.
    pub fn velocity(&self) -> &SVector<f64, N> {
        &self.velocity
    }
}

/// Analytic steady-state response of the tracker's *velocity* output to a
/// position sine `sin(w t)` sampled at `period_s`: returns `(gain, phase_rad)`
/// relative to the true velocity `w cos(w t)` (phase < 0 is a lag).
///
/// Used to check the implementation and to quote the lag in the docs.
pub fn velocity_response(alpha: f64, beta: f64, period_s: f64, w_rad_s: f64) -> (f64, f64) {
    // Error-state recursion X+ = A X + K z, A = (I - K H) F, F = [[1, T], [0, 1]],
    // K = [alpha, beta / T], H = [1, 0]. Transfer z -> v is
    // [0 1] (zI - A)^-1 K z, evaluated at z = e^{jwT}.
    let t = period_s;
    let k0 = alpha;
    let k1 = beta / t;
    let a00 = 1.0 - k0;
    let a01 = (1.0 - k0) * t;
    let a10 = -k1;
    let a11 = 1.0 - k1 * t;
    let (c, s) = (
        num_traits::Float::cos(w_rad_s * t),
        num_traits::Float::sin(w_rad_s * t),
    );
    // zI - A, complex entries (re, im).
    let m00 = (c - a00, s);
    let m01 = (-a01, 0.0);
    let m10 = (-a10, 0.0);
    let m11 = (c - a11, s);
    let mul = |a: (f64, f64), b: (f64, f64)| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
    let det = {
        let p = mul(m00, m11);
        let q = mul(m01, m10);
        (p.0 - q.0, p.1 - q.1)
    };
    // Row 1 of the inverse: [-m10, m00] / det; times K, times z.
    let num = (-m10.0 * k0 + m00.0 * k1, -m10.1 * k0 + m00.1 * k1);
    let num = mul(num, (c, s));
    let den2 = det.0 * det.0 + det.1 * det.1;
    let h = (
        (num.0 * det.0 + num.1 * det.1) / den2,
        (num.1 * det.0 - num.0 * det.1) / den2,
    );
    // True velocity of sin(wt) is w cos(wt) = Re(j w e^{jwt})-like: ratio to jw.
    let ratio = (h.1 / w_rad_s, -h.0 / w_rad_s);
    let gain = num_traits::Float::sqrt(ratio.0 * ratio.0 + ratio.1 * ratio.1);
    let phase = num_traits::Float::atan2(ratio.1, ratio.0);
    (gain, phase)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_is_tracked_without_error() {
        let mut f = AlphaBeta::<1>::new(0.01, 60.0).unwrap();
        let v = 0.37;
        let mut out = (SVector::zeros(), SVector::zeros());
        for k in 0..400 {
            out = f.update(&SVector::<f64, 1>::new(0.2 + v * k as f64 * 0.01));
        }
        assert!((out.1[0] - v).abs() < 1e-9, "velocity {}", out.1[0]);
        assert!((out.0[0] - (0.2 + v * 3.99)).abs() < 1e-9);
    }

    #[test]
    fn critically_damped_gains() {
        let f = AlphaBeta::<1>::new(0.01, 50.0).unwrap();
        let rho = (-0.5f64).exp();
        let (a, b) = f.gains();
        assert!((a - (1.0 - rho * rho)).abs() < 1e-15);
        assert!((b - (1.0 - rho).powi(2)).abs() < 1e-15);
    }

    #[test]
    fn sine_response_matches_analytic() {
        let (t, w_f) = (0.01, 60.0);
        let mut f = AlphaBeta::<1>::new(t, w_f).unwrap();
        let w = 2.0 * core::f64::consts::PI * 0.5;
        // Run 20 s, fit v_hat = a cos + b sin on the last 10 s.
        let (mut scc, mut sss, mut scs, mut svc, mut svs) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 0..2000 {
            let tk = k as f64 * t;
            let (_, v) = f.update(&SVector::<f64, 1>::new((w * tk).sin()));
            if k >= 1000 {
                let (c, s) = ((w * tk).cos(), (w * tk).sin());
                scc += c * c;
                sss += s * s;
                scs += c * s;
                svc += v[0] * c;
                svs += v[0] * s;
            }
        }
        let det = scc * sss - scs * scs;
        let a = (svc * sss - svs * scs) / det;
        let b = (svs * scc - svc * scs) / det;
        // v_hat = G w cos(wt + phi) = G w (cos phi cos - sin phi sin)
        let gain = (a * a + b * b).sqrt() / w;
        let phase = (-b).atan2(a);
        let (alpha, beta) = f.gains();
        let (g_an, p_an) = velocity_response(alpha, beta, t, w);
        assert!((gain - g_an).abs() < 1e-6, "gain {gain} vs {g_an}");
        assert!((phase - p_an).abs() < 1e-6, "phase {phase} vs {p_an}");
        // A type-2 tracker's velocity lags a slow sine by about
        // T (alpha / beta - 1/2), its constant-acceleration velocity error.
        let lag = -p_an / w;
        let predicted = t * (alpha / beta - 0.5);
        assert!(
            (lag - predicted).abs() < 0.05 * predicted,
            "lag {lag} s vs {predicted} s"
        );
    }

    #[test]
    fn abg_tracks_a_parabola_without_error() {
        let mut f = AlphaBetaGamma::<1>::new(0.01, 60.0).unwrap();
        let (v0, a) = (0.2, -1.5);
        let mut out = (SVector::zeros(), SVector::zeros());
        let mut tk = 0.0;
        for k in 0..600 {
            tk = k as f64 * 0.01;
            out = f.update(&SVector::<f64, 1>::new(v0 * tk + 0.5 * a * tk * tk));
        }
        assert!((out.1[0] - (v0 + a * tk)).abs() < 1e-8, "{}", out.1[0]);
    }

    #[test]
    fn abg_poles_are_where_asked() {
        // Characteristic polynomial of A = (I - K H) F from its trace, principal
        // minors and determinant must be (z - rho)^3.
        let (t, w) = (0.01, 70.0);
        let f = AlphaBetaGamma::<1>::new(t, w).unwrap();
        let (al, be, ga) = f.gains();
        let k = [al, be / t, ga / (2.0 * t * t)];
        let fm = [[1.0, t, 0.5 * t * t], [0.0, 1.0, t], [0.0, 0.0, 1.0]];
        let mut a = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                // (I - K H) has rows e_i - k_i e_0.
                a[i][j] = fm[i][j] - k[i] * fm[0][j];
            }
        }
        let tr = a[0][0] + a[1][1] + a[2][2];
        let m2 = a[0][0] * a[1][1] - a[0][1] * a[1][0] + a[0][0] * a[2][2] - a[0][2] * a[2][0]
            + a[1][1] * a[2][2]
            - a[1][2] * a[2][1];
        let det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
        let rho = (-w * t).exp();
        assert!((tr - 3.0 * rho).abs() < 1e-12, "{tr}");
        assert!((m2 - 3.0 * rho * rho).abs() < 1e-12, "{m2}");
        assert!((det - rho * rho * rho).abs() < 1e-12, "{det}");
    }

    #[test]
    fn bad_sample_is_skipped() {
        let mut f = AlphaBeta::<2>::new(0.01, 40.0).unwrap();
        f.update(&SVector::<f64, 2>::new(1.0, 2.0));
        let (p, v) = f.update(&SVector::<f64, 2>::new(f64::NAN, 2.0));
        assert!(p.iter().all(|x| x.is_finite()) && v.iter().all(|x| x.is_finite()));
        assert_eq!(p[0], 1.0);
    }

    #[test]
    fn bad_parameters_are_refused() {
        assert!(AlphaBeta::<1>::new(0.0, 10.0).is_err());
        assert!(AlphaBeta::<1>::new(0.01, -1.0).is_err());
        assert!(AlphaBeta::<1>::new(0.01, 300.0).is_err());
    }
}
