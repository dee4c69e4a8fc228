//! Membership functions of input terms and consequents of output terms.

use num_traits::Float;

/// The membership function of an input term, `mu(x) in [0, 1]`.
///
/// Conventions, identical to MATLAB's `trapmf` / `trimf` / `gaussmf` / `gbellmf`
/// and fuzzylite's terms on every finite input:
///
/// - [`Membership::Trapezoid`] `a <= b <= c <= d`: 0 outside `[a, d]`, rising
///   linearly on `[a, b]`, 1 on `[b, c]`, falling on `[c, d]`. A vertical edge
///   (`a == b` or `c == d`) belongs to the plateau: `mu(b) = 1`. **Open
///   shoulders**: `a = b = -inf` makes the term 1 for every `x <= c`, and
///   `c = d = +inf` makes it 1 for every `x >= b`. No other corner may be infinite.
/// - [`Membership::Triangle`] `a <= b <= c`, finite: the trapezoid with `b == c`.
/// - [`Membership::Gaussian`]: `exp(-(x - mean)^2 / (2 sigma^2))`, `sigma > 0`.
/// - [`Membership::Bell`] (generalized bell): `1 / (1 + |(x - center) / width|^(2 slope))`,
///   `width > 0`, `slope > 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Membership {
    /// Trapezoid with corners `a <= b <= c <= d` (open shoulders allowed, see above).
    Trapezoid {
        /// Left foot.
        a: f64,
        /// Left shoulder (start of the plateau).
        b: f64,
        /// Right shoulder (end of the plateau).
        c: f64,
        /// Right foot.
        d: f64,
    },
    /// Triangle with corners `a <= b <= c`, all finite.
    Triangle {
        /// Left foot.
        a: f64,
        /// Peak.
        b: f64,
        /// Right foot.
        c: f64,
    },
    /// Gaussian bell.
    Gaussian {
        /// Centre.
        mean: f64,
        /// Standard deviation, `> 0`.
        sigma: f64,
    },
    /// Generalized bell.
    Bell {
        /// Centre.
        center: f64,
        /// Half width at membership 0.5, `> 0`.
        width: f64,
        /// Slope exponent, `> 0`.
        slope: f64,
    },
}

/// Why a membership function's parameters are refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MembershipError {
    /// A parameter is NaN.
    NotANumber,
    /// A corner is infinite where only an open shoulder may be.
    InfiniteCorner,
    /// The corners are not in non-decreasing order.
    CornersOutOfOrder,
    /// A width (sigma, bell width or slope) is not finite and positive.
    NonPositiveWidth,
}

impl MembershipError {
    /// A human-readable reason.
    pub const fn reason(self) -> &'static str {
        match self {
            MembershipError::NotANumber => "a parameter is NaN",
            MembershipError::InfiniteCorner => {
                "only open shoulders may be infinite (a = b = -inf, or c = d = +inf)"
            }
            MembershipError::CornersOutOfOrder => "corners out of order (need a <= b <= c <= d)",
            MembershipError::NonPositiveWidth => "widths and slopes must be finite and > 0",
        }
    }
}

impl Membership {
    /// Checks the parameters (see the type's documentation for the rules).
    pub fn validate(&self) -> Result<(), MembershipError> {
        match *self {
            Membership::Trapezoid { a, b, c, d } => {
                if [a, b, c, d].iter().any(|v| v.is_nan()) {
                    return Err(MembershipError::NotANumber);
                }
                if !(a <= b && b <= c && c <= d) {
                    return Err(MembershipError::CornersOutOfOrder);
                }
                let left_ok = a.is_finite() || (a == f64::NEG_INFINITY && b == f64::NEG_INFINITY);
                let right_ok = d.is_finite() || (c == f64::INFINITY && d == f64::INFINITY);
                // Only the outer pair may be infinite, each only as its own shoulder.
                if !left_ok || !right_ok || b == f64::INFINITY || c == f64::NEG_INFINITY {
                    return Err(MembershipError::InfiniteCorner);
                }
                Ok(())
            }
            Membership::Triangle { a, b, c } => {
                if [a, b, c].iter().any(|v| v.is_nan()) {
                    return Err(MembershipError::NotANumber);
                }
                if !(a.is_finite() && b.is_finite() && c.is_finite()) {
                    return Err(MembershipError::InfiniteCorner);
                }
                if !(a <= b && b <= c) {
                    return Err(MembershipError::CornersOutOfOrder);
                }
                Ok(())
            }
            Membership::Gaussian { mean, sigma } => {
                if mean.is_nan() || sigma.is_nan() {
                    return Err(MembershipError::NotANumber);
                }
                if !mean.is_finite() {
                    return Err(MembershipError::InfiniteCorner);
                }
                if !(sigma.is_finite() && sigma > 0.0) {
                    return Err(MembershipError::NonPositiveWidth);
                }
                Ok(())
            }
            Membership::Bell {
                center,
                width,
                slope,
            } => {
                if center.is_nan() || width.is_nan() || slope.is_nan() {
                    return Err(MembershipError::NotANumber);
                }
                if !center.is_finite() {
                    return Err(MembershipError::InfiniteCorner);
                }
                if !(width.is_finite() && width > 0.0 && slope.is_finite() && slope > 0.0) {
                    return Err(MembershipError::NonPositiveWidth);
                }
                Ok(())
            }
        }
    }

    /// The membership degree of `x` (finite `x`; a NaN `x` gives 0 for the
    /// piecewise-linear shapes, but the engine never passes one).
    #[inline]
    pub fn degree(&self, x: f64) -> f64 {
        match *self {
            Membership::Trapezoid { a, b, c, d } => {
                if x < a || x > d {
                    0.0
                } else if x < b {
                    // Here a < b, both finite (an open shoulder has b = -inf).
                    (x - a) / (b - a)
                } else if x <= c {
                    1.0
                } else if x < d {
                    (d - x) / (d - c)
                } else {
                    // x == d with c < d.
                    0.0
                }
            }
            Membership::Triangle { a, b, c } => {
                if x < a || x > c {
                    0.0
                } else if x < b {
                    (x - a) / (b - a)
                } else if x <= b {
                    1.0
                } else if x < c {
                    (c - x) / (c - b)
                } else {
                    0.0
                }
            }
            Membership::Gaussian { mean, sigma } => {
                let z = (x - mean) / sigma;
                Float::exp(-0.5 * z * z)
            }
            Membership::Bell {
                center,
                width,
                slope,
            } => {
                let z = Float::abs((x - center) / width);
                1.0 / (1.0 + Float::powf(z, 2.0 * slope))
            }
        }
    }
}

/// The consequent of an output term (Takagi-Sugeno, zero or first order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OutputTerm<const NI: usize> {
    /// A singleton / constant output `y = value`.
    Constant(f64),
    /// A first-order consequent `y = sum_i coefficients[i] x_i + constant`,
    /// with `x_i` the (clamped) inputs in declaration order; coefficients of
    /// unused input slots are zero.
    Linear {
        /// One coefficient per input, in input order.
        coefficients: [f64; NI],
        /// The constant term.
        constant: f64,
    },
}

impl<const NI: usize> OutputTerm<NI> {
    /// The term's value for the inputs `x` (only the first `n_inputs` matter).
    #[inline]
    pub fn value(&self, x: &[f64; NI]) -> f64 {
        match self {
            OutputTerm::Constant(v) => *v,
            OutputTerm::Linear {
                coefficients,
                constant,
            } => coefficients
                .iter()
                .zip(x.iter())
                .fold(*constant, |acc, (a, xi)| acc + a * xi),
        }
    }

    /// Whether every parameter is finite.
    pub fn is_finite(&self) -> bool {
        match self {
            OutputTerm::Constant(v) => v.is_finite(),
            OutputTerm::Linear {
                coefficients,
                constant,
            } => constant.is_finite() && coefficients.iter().all(|c| c.is_finite()),
        }
    }
}
