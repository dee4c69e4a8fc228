//! The acceptance tests' commanded motions, as offsets from the home pose with
//! exact first and second derivatives: sine dwells faded in and out (a C2
//! quintic envelope, so the reference starts and ends at rest), steps, and one
//! multi-axis excursion played twice. The dwell amplitudes follow an
//! [`Envelope`]: the simulated platform's ([`Envelope::SIM`], the constants
//! below) or one also capped by a rig's shaping limits
//! ([`Envelope::within_shaping`]); `docs/acceptance.md` says why.

use std::f64::consts::TAU;

/// Translational dwell amplitude: at most this, m ...
pub const TRANS_AMP_M: f64 = 0.02;
/// ... at most this peak velocity, m/s ...
pub const TRANS_VEL_MPS: f64 = 0.1;
/// ... and at most this peak acceleration, m/s^2.
pub const TRANS_ACC_MPS2: f64 = 2.0;
/// Rotational dwell amplitude, rad, peak rate rad/s, peak acceleration rad/s^2.
pub const ROT_AMP_RAD: f64 = 0.02;
/// See [`ROT_AMP_RAD`].
pub const ROT_VEL_RAD_S: f64 = 0.1;
/// See [`ROT_AMP_RAD`].
pub const ROT_ACC_RAD_S2: f64 = 2.0;
/// The dwell frequencies, Hz.
pub const DWELL_HZ: [f64; 13] = [
    0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 20.0, 28.0, 40.0,
];
/// Rest before the first motion, s (the estimator's filters settle).
pub const REST_S: f64 = 1.0;

/// The caps on one axis's dwell: amplitude, peak velocity, acceleration and
/// jerk of the sine (m or rad, per s, s^2, s^3).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AxisEnvelope {
    /// Largest amplitude.
    pub amplitude: f64,
    /// Largest peak velocity `A w`.
    pub velocity: f64,
    /// Largest peak acceleration `A w^2`.
    pub acceleration: f64,
    /// Largest peak jerk `A w^3` (infinite: no cap; not written to JSON).
    #[serde(skip_serializing_if = "is_infinite")]
    pub jerk: f64,
}

fn is_infinite(x: &f64) -> bool {
    x.is_infinite()
}

const TRANS: AxisEnvelope = AxisEnvelope {
    amplitude: TRANS_AMP_M,
    velocity: TRANS_VEL_MPS,
    acceleration: TRANS_ACC_MPS2,
    jerk: f64::INFINITY,
};
const ROT: AxisEnvelope = AxisEnvelope {
    amplitude: ROT_AMP_RAD,
    velocity: ROT_VEL_RAD_S,
    acceleration: ROT_ACC_RAD_S2,
    jerk: f64::INFINITY,
};

/// The dwell caps of the six pose axes (x, y, z, roll, pitch, yaw).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Envelope(pub [AxisEnvelope; 6]);

impl Envelope {
    /// The simulated platform's: the constants of this module, no jerk cap.
    pub const SIM: Envelope = Envelope([TRANS, TRANS, TRANS, ROT, ROT, ROT]);

    /// This envelope also kept to `margin` (e.g. 0.8) of a shaper's limits
    /// per axis (velocity, acceleration, jerk), so that the shaper passes the
    /// dwells through instead of clipping them: a dwell beyond its jerk limit
    /// would come out of the shaper smaller and distorted.
    pub fn within_shaping(&self, limits: &[[f64; 3]; 6], margin: f64) -> Envelope {
        Envelope(core::array::from_fn(|k| {
            let (e, [v, a, j]) = (self.0[k], limits[k]);
            AxisEnvelope {
                amplitude: e.amplitude,
                velocity: e.velocity.min(margin * v),
                acceleration: e.acceleration.min(margin * a),
                jerk: e.jerk.min(margin * j),
            }
        }))
    }

    /// The amplitude of a dwell at `f_hz` on `axis`: constant amplitude,
    /// then constant velocity, acceleration, jerk as the frequency grows.
    pub fn amplitude(&self, axis: usize, f_hz: f64) -> f64 {
        let w = TAU * f_hz;
        let e = self.0[axis.min(5)];
        e.amplitude
            .min(e.velocity / w)
            .min(e.acceleration / (w * w))
            .min(e.jerk / (w * w * w))
    }
}

/// The amplitude of a dwell at `f_hz` on `axis` (0-2 m, 3-5 rad) on the
/// simulated platform ([`Envelope::SIM`]): constant amplitude, then constant
/// velocity, then constant acceleration.
pub fn dwell_amplitude(axis: usize, f_hz: f64) -> f64 {
    Envelope::SIM.amplitude(axis, f_hz)
}

/// `e(u)` of the quintic smoothstep and its first two derivatives in `u`.
fn smooth(u: f64) -> (f64, f64, f64) {
    if u <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if u >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        (
            u * u * u * (10.0 - 15.0 * u + 6.0 * u * u),
            30.0 * u * u * (1.0 - u) * (1.0 - u),
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
        )
    }
}

/// One faded sine on one axis: `A e(t) sin(2 pi f (t - start))`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Dwell {
    /// Axis 0..6 (x, y, z, roll, pitch, yaw).
    pub axis: usize,
    /// Frequency, Hz.
    pub f_hz: f64,
    /// Amplitude, m or rad.
    pub amplitude: f64,
    /// Start, s.
    pub start_s: f64,
    /// Fade-in length, s.
    pub fade_in_s: f64,
    /// The whole-cycle measuring window after the fade-in, s.
    pub measure_s: f64,
    /// Fade-out length, s.
    pub fade_out_s: f64,
}

impl Dwell {
    /// A dwell of `axis` at `f_hz` starting at `start_s`, with the lengths
    /// the tests use: fade-in max(1 s, half a cycle), at least `min_measure_s`
    /// of whole cycles (at least one), fade-out max(0.3 s, a quarter cycle).
    pub fn new(axis: usize, f_hz: f64, amplitude: f64, start_s: f64, min_measure_s: f64) -> Self {
        let cycles = (min_measure_s * f_hz).ceil().max(1.0);
        Self {
            axis,
            f_hz,
            amplitude,
            start_s,
            fade_in_s: (0.5 / f_hz).max(1.0),
            measure_s: cycles / f_hz,
            fade_out_s: (0.25 / f_hz).max(0.3),
        }
    }

    /// End of the dwell, s.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.fade_in_s + self.measure_s + self.fade_out_s
    }

    /// The measuring window `(from, to)`, s.
    pub fn window_s(&self) -> (f64, f64) {
        let a = self.start_s + self.fade_in_s;
        (a, a + self.measure_s)
    }

    /// Offset, rate and acceleration at `t_s` (zero outside the dwell).
    pub fn at(&self, t_s: f64) -> (f64, f64, f64) {
        let tau = t_s - self.start_s;
        if tau <= 0.0 || t_s >= self.end_s() {
            return (0.0, 0.0, 0.0);
        }
        let (e, de, dde) = {
            let (ei, dei, ddei) = smooth(tau / self.fade_in_s);
            let u_out = (self.end_s() - t_s) / self.fade_out_s;
            let (eo, deo, ddeo) = smooth(u_out);
            let (fi, fo) = (1.0 / self.fade_in_s, -1.0 / self.fade_out_s);
            // Product of the two envelopes (each 1 outside its ramp).
            (
                ei * eo,
                dei * fi * eo + ei * deo * fo,
                ddei * fi * fi * eo + 2.0 * dei * fi * deo * fo + ei * ddeo * fo * fo,
            )
        };
        let w = TAU * self.f_hz;
        let (s, c) = (w * tau).sin_cos();
        let a = self.amplitude;
        (
            a * e * s,
            a * (de * s + e * w * c),
            a * (dde * s + 2.0 * de * w * c - e * w * w * s),
        )
    }
}

/// A commanded motion: offsets from home per axis with their derivatives.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// Dwells one after another (possibly on several axes at once).
    Dwells(Vec<Dwell>),
    /// A step of `size` on `axis` at `at_s` (no derivatives: the raw step).
    Step {
        /// Axis.
        axis: usize,
        /// Size, m or rad.
        size: f64,
        /// Time, s.
        at_s: f64,
    },
}

impl Input {
    /// The swept sine dwells of one axis, from [`REST_S`] on, with the
    /// amplitudes of `envelope`; and its length.
    pub fn sweep(axis: usize, envelope: &Envelope) -> (Self, f64) {
        let mut t = REST_S;
        let mut d = Vec::new();
        for f in DWELL_HZ {
            let dw = Dwell::new(axis, f, envelope.amplitude(axis, f), t, 1.0);
            t = dw.end_s();
            d.push(dw);
        }
        (Self::Dwells(d), t)
    }

    /// Offsets `(q, q_dot, q_ddot)` from home at `t_s`.
    pub fn at(&self, t_s: f64) -> ([f64; 6], [f64; 6], [f64; 6]) {
        let (mut q, mut qd, mut qdd) = ([0.0; 6], [0.0; 6], [0.0; 6]);
        match self {
            Input::Dwells(ds) => {
                for d in ds {
                    let (x, v, a) = d.at(t_s);
                    q[d.axis] += x;
                    qd[d.axis] += v;
                    qdd[d.axis] += a;
                }
            }
            Input::Step { axis, size, at_s } => {
                if t_s >= *at_s {
                    q[*axis] = *size;
                }
            }
        }
        (q, qd, qdd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dwell_derivatives_by_finite_differences() {
        let d = Dwell::new(2, 2.0, 0.01, 0.5, 1.0);
        let h = 1e-5;
        let mut t = 0.4;
        while t < d.end_s() + 0.1 {
            let (_, v, a) = d.at(t);
            let vf = (d.at(t + h).0 - d.at(t - h).0) / (2.0 * h);
            let af = (d.at(t + h).1 - d.at(t - h).1) / (2.0 * h);
            assert!((v - vf).abs() < 1e-6, "t {t}: {v} vs {vf}");
            assert!((a - af).abs() < 1e-3, "t {t}: {a} vs {af}");
            t += 0.0137;
        }
        // Full amplitude inside the window, rest outside.
        let (w0, w1) = d.window_s();
        assert!((w1 - w0 - 1.0).abs() < 1e-12);
        assert_eq!(d.at(d.end_s() + 0.01), (0.0, 0.0, 0.0));
        let peak = (0..1000)
            .map(|k| d.at(w0 + k as f64 * 1e-3).0.abs())
            .fold(0.0, f64::max);
        assert!((peak - 0.01).abs() < 1e-6);
    }

    #[test]
    fn amplitudes_respect_the_velocity_and_acceleration_caps() {
        for axis in [0, 3] {
            for f in DWELL_HZ {
                let w = TAU * f;
                let a = dwell_amplitude(axis, f);
                assert!(a * w <= 0.1 + 1e-12 && a * w * w <= 2.0 + 1e-12 && a <= 0.02);
            }
        }
    }

    #[test]
    fn a_shaping_envelope_caps_the_jerk_of_the_fast_dwells_only() {
        let lim = [[0.75, 10.0, 200.0]; 6];
        let e = Envelope::SIM.within_shaping(&lim, 0.8);
        for f in DWELL_HZ {
            let w = TAU * f;
            let a = e.amplitude(2, f);
            assert!(a * w * w * w <= 160.0 * (1.0 + 1e-12), "{f} Hz");
            // Below 160 / 2 / (2 pi) Hz the acceleration cap binds first.
            if w * 2.0 < 160.0 {
                assert_eq!(a, dwell_amplitude(2, f), "{f} Hz");
            } else {
                assert!(a < dwell_amplitude(2, f), "{f} Hz");
            }
        }
    }
}
