//! A per-leg second-order section (biquad) given by its coefficients, for
//! the optional shaping filters of the control law (`[actuator]
//! force_error_biquad`, `[fuzzy] biquad`, `[actuator] command_biquad`):
//! `y_k = b0 x_k + b1 x_(k-1) + b2 x_(k-2) - a1 y_(k-1) - a2 y_(k-2)`.

use hal_traits::LEGS;

/// A biquad per leg; the first sample after [`Biquad::new`] or
/// [`Biquad::reset`] starts the filter in its steady state for that input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    x: [[f64; 2]; LEGS],
    y: [[f64; 2]; LEGS],
    primed: bool,
}

/// The largest DC gain a shaping filter may have: 2 (6 dB), the gain
/// margin the tuning keeps, so a filter cannot spend it as a gain.
pub const MAX_DC_GAIN: f64 = 2.0;

impl Biquad {
    /// `[b0, b1, b2, a1, a2]`; `None` when a coefficient is not finite, the
    /// poles are not strictly inside the unit circle (`|a2| < 1`, `|a1| <
    /// 1 + a2`) or the DC gain is not in `(0, MAX_DC_GAIN]` (a negative one
    /// would turn the loop it filters into positive feedback).
    pub fn new(c: [f64; 5]) -> Option<Self> {
        Self::checked(c).ok()
    }

    /// [`Biquad::new`], or the index into `c` and the value that fail: a
    /// coefficient that is not finite, `a2` or `a1` for unstable poles, the
    /// DC gain (index 0) outside `(0, MAX_DC_GAIN]`.
    pub fn checked(c: [f64; 5]) -> Result<Self, (usize, f64)> {
        let [b0, b1, b2, a1, a2] = c;
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err((i, c[i]));
        }
        if a2.abs() >= 1.0 {
            return Err((4, a2));
        }
        if a1.abs() >= 1.0 + a2 {
            return Err((3, a1));
        }
        let f = Self {
            b: [b0, b1, b2],
            a: [a1, a2],
            x: [[0.0; 2]; LEGS],
            y: [[0.0; 2]; LEGS],
            primed: false,
        };
        let g = f.dc_gain();
        if g > 0.0 && g <= MAX_DC_GAIN {
            Ok(f)
        } else {
            Err((0, g))
        }
    }

    /// The gain at DC, `(b0 + b1 + b2) / (1 + a1 + a2)`.
    pub fn dc_gain(&self) -> f64 {
        (self.b[0] + self.b[1] + self.b[2]) / (1.0 + self.a[0] + self.a[1])
    }

    /// One sample of every leg; the outputs.
    pub fn push(&mut self, x: &[f64; LEGS]) -> [f64; LEGS] {
        if !self.primed {
            let g = self.dc_gain();
            self.x = x.map(|v| [v; 2]);
            self.y = x.map(|v| [g * v; 2]);
            self.primed = true;
        }
        let mut out = [0.0; LEGS];
        for leg in 0..LEGS {
            let (xs, ys) = (&mut self.x[leg], &mut self.y[leg]);
            let y = self.b[0] * x[leg] + self.b[1] * xs[0] + self.b[2] * xs[1]
                - self.a[0] * ys[0]
                - self.a[1] * ys[1];
            *xs = [x[leg], xs[0]];
            *ys = [y, ys[0]];
            out[leg] = y;
        }
        out
    }

    /// Forget the past.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// The response at `f_hz` for period `period_s`: `(magnitude, phase in
    /// rad)` of `B(z) / A(z)` at `z = exp(j 2 pi f T)`.
    pub fn response(&self, f_hz: f64, period_s: f64) -> (f64, f64) {
        use num_traits::Float as F;
        let w = 2.0 * core::f64::consts::PI * f_hz * period_s;
        let poly = |c0: f64, c1: f64, c2: f64| {
            (
                c0 + c1 * F::cos(w) + c2 * F::cos(2.0 * w),
                -c1 * F::sin(w) - c2 * F::sin(2.0 * w),
            )
        };
        let (nr, ni) = poly(self.b[0], self.b[1], self.b[2]);
        let (dr, di) = poly(1.0, self.a[0], self.a[1]);
        let mag = F::hypot(nr, ni) / F::hypot(dr, di);
        (mag, F::atan2(ni, nr) - F::atan2(di, dr))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sampled sine through the filter against [`Biquad::response`], and
    /// that against the analytic first-order low-pass a biquad can hold
    /// (`b = [alpha, 0, 0]`, `a = [alpha - 1, 0]`).
    #[test]
    fn biquad_matches_its_transfer_function() {
        let t = 0.01;
        let alpha = 1.0 - (-2.0 * core::f64::consts::PI * 5.0 * t).exp();
        let lp = Biquad::new([alpha, 0.0, 0.0, alpha - 1.0, 0.0]).unwrap();
        for f in [2.0, 5.0, 12.0, 37.5] {
            let w = 2.0 * core::f64::consts::PI * f * t;
            let (re, im) = (1.0 - (1.0 - alpha) * w.cos(), (1.0 - alpha) * w.sin());
            let (mag, ph) = lp.response(f, t);
            assert!((mag - alpha / re.hypot(im)).abs() < 1e-12, "{f} Hz");
            assert!((ph + im.atan2(re)).abs() < 1e-12, "{f} Hz");
        }
        // A notch-like section with both zeros and poles.
        let c = [0.8, -0.5, 0.4, -0.6, 0.3];
        for f in [3.0, 12.0, 37.5] {
            let mut q = Biquad::new(c).unwrap();
            let w = 2.0 * core::f64::consts::PI * f * t;
            let (mut ps, mut pc) = (0.0, 0.0);
            let n = 4000;
            for k in 0..n {
                let ph = w * k as f64;
                let y = q.push(&[ph.cos(); LEGS])[5];
                if k >= n / 2 {
                    ps += y * ph.sin();
                    pc += y * ph.cos();
                }
            }
            let s = 2.0 / (n / 2) as f64;
            let got = ((pc * s).hypot(ps * s), (-ps * s).atan2(pc * s));
            let (mag, ph) = q.response(f, t);
            assert!((got.0 - mag).abs() < 2e-3 * mag, "{f} Hz: {got:?} vs {mag}");
            let dph = (got.1 - ph).sin().abs();
            assert!(dph < 2e-3, "{f} Hz: {got:?} vs {ph}");
        }
        // A constant comes out times the DC gain from the first sample.
        let mut q = Biquad::new(c).unwrap();
        let g = q.dc_gain();
        for _ in 0..3 {
            assert!((q.push(&[1.5; LEGS])[0] - 1.5 * g).abs() < 1e-12);
        }
        assert!(Biquad::new([1.0, 0.0, 0.0, 0.0, 1.0]).is_none());
        assert!(Biquad::new([1.0, 0.0, 0.0, -2.1, 0.5]).is_none());
        assert!(Biquad::new([1.0, -1.0, 0.0, 0.0, 0.0]).is_none());
        assert!(Biquad::new([f64::NAN, 0.0, 0.0, 0.0, 0.0]).is_none());
        // A sign flip, or a gain that would spend the margin, is refused:
        // a filter shapes the loop, it does not invert or amplify it.
        assert_eq!(Biquad::checked([-1.0, 0.0, 0.0, 0.0, 0.0]), Err((0, -1.0)));
        let near = Biquad::checked([1.0, 0.0, 0.0, -1.999, 0.9995]);
        assert!(matches!(near, Err((0, g)) if g > 1000.0), "{near:?}");
        assert!(Biquad::new([2.0, 0.0, 0.0, 0.0, 0.0]).is_some());
        assert_eq!(Biquad::checked([1.0, 0.0, 0.0, -2.1, 0.5]), Err((3, -2.1)));
    }
}
