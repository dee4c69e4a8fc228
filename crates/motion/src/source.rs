//! Motion sources: anything that yields the reference (pose, velocity,
//! acceleration) for a time, and the checks every source's sample passes before
//! it may reach a controller: finite, and inside the workspace by the inverse
//! kinematics (1) with a margin to both stroke ends. Trajectory files and the host
//! stream will be further implementations; [`Sines`] is the analytic one.

use stewart_kin::{Geometry, KinError, LEGS, Pose, Vector6};
use thiserror::Error;

/// A reference sample: pose `q = [x, y, z, roll, pitch, yaw]` (m, rad, absolute,
/// the project's Euler coordinates), its first and second time derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSample {
    /// `q_d`, m and rad.
    pub pose: Vector6,
    /// `q_dot_d`, m/s and rad/s.
    pub velocity: Vector6,
    /// `q_ddot_d`, m/s^2 and rad/s^2.
    pub acceleration: Vector6,
}

/// A sample that passed [`WorkspaceCheck::check`], with its leg lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckedSample {
    /// The sample.
    pub sample: MotionSample,
    /// Leg lengths of `sample.pose` (inverse kinematics (1)), m.
    pub leg_length_m: Vector6,
    /// Leg rates `J L q_dot_d`, m/s.
    pub leg_rate_mps: Vector6,
}

/// Why a sample is refused.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum MotionError {
    /// NaN or infinity in the sample or its time.
    #[error("t = {t_s} s: {what} is not finite")]
    NonFinite {
        /// Time of the sample, s.
        t_s: f64,
        /// "time", "pose", "velocity" or "acceleration".
        what: &'static str,
    },
    /// The pose has no inverse kinematics or a leg leaves its stroke.
    #[error("t = {t_s} s: pose out of the workspace: {source}")]
    Unreachable {
        /// Time of the sample, s.
        t_s: f64,
        /// The kinematics' reason (names the leg).
        source: KinError,
    },
    /// A leg is inside its stroke but closer to an end than the margin.
    #[error("t = {t_s} s: leg {} at {length_m:.4} m is within the {margin_m} m margin of its stroke end", .leg + 1)]
    InsideMargin {
        /// Time of the sample, s.
        t_s: f64,
        /// 0-based leg.
        leg: usize,
        /// Its length, m.
        length_m: f64,
        /// The margin, m.
        margin_m: f64,
    },
    /// The source has no sample for this time (e.g. before a file's first row).
    #[error("t = {t_s} s: outside the source's time range {start_s} s .. {end_s} s")]
    OutOfRange {
        /// Requested time, s.
        t_s: f64,
        /// First time, s.
        start_s: f64,
        /// Last time, s.
        end_s: f64,
    },
}

/// Anything that yields the reference for a time (s since the source's start).
pub trait MotionSource {
    /// The reference at `t_s`; a source refuses times it has no sample for.
    fn sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError>;
}

/// The checks shared by every source: finite, reachable, a margin to the stroke ends.
#[derive(Debug, Clone, Copy)]
pub struct WorkspaceCheck {
    geometry: Geometry,
    margin_m: f64,
}

/// The largest excursion [`WorkspaceCheck::reach`] looks for: 1 m or 1 rad.
pub const REACH_CAP: f64 = 1.0;

impl WorkspaceCheck {
    /// Checks against `geometry` keeping `margin_m` (>= 0, clamped) from both
    /// stroke ends.
    pub fn new(geometry: Geometry, margin_m: f64) -> Self {
        let margin_m = if margin_m.is_finite() {
            margin_m.max(0.0)
        } else {
            0.0
        };
        Self { geometry, margin_m }
    }

    /// The geometry checked against.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Checks `s` (sampled at `t_s`) and returns it with its legs.
    pub fn check(&self, t_s: f64, s: &MotionSample) -> Result<CheckedSample, MotionError> {
        let finite = |v: &Vector6| v.iter().all(|x| x.is_finite());
        for (what, ok) in [
            ("time", t_s.is_finite()),
            ("pose", finite(&s.pose)),
            ("velocity", finite(&s.velocity)),
            ("acceleration", finite(&s.acceleration)),
        ] {
            if !ok {
                return Err(MotionError::NonFinite { t_s, what });
            }
        }
        let legs = self
            .geometry
            .inverse_kinematics_in_stroke(&Pose::from_vector(&s.pose))
            .map_err(|source| MotionError::Unreachable { t_s, source })?;
        let stroke = self.geometry.stroke();
        for leg in 0..LEGS {
            let l = legs.lengths_m[leg];
            if l < stroke.min_length_m + self.margin_m || l > stroke.max_length_m - self.margin_m {
                return Err(MotionError::InsideMargin {
                    t_s,
                    leg,
                    length_m: l,
                    margin_m: self.margin_m,
                });
            }
        }
        Ok(CheckedSample {
            sample: *s,
            leg_length_m: legs.lengths_m,
            leg_rate_mps: legs.jacobian_l() * s.velocity,
        })
    }

    /// The largest excursion from home along pose coordinate `axis` alone
    /// (0-2: x, y, z in m; 3-5: roll, pitch, yaw in rad) towards `+` when
    /// `positive`, else `-`, that this check allows, to 1e-9 of the unit;
    /// at most [`REACH_CAP`] (1 m or 1 rad). `None` when `axis` is not a
    /// pose coordinate or home itself is outside the margin. A bisection:
    /// it assumes that once an excursion along the axis leaves the
    /// workspace, every larger one does too (true of a leg-stroke limit on
    /// a single axis from a centred home; `motion`'s tests check the edge).
    pub fn reach(&self, axis: usize, positive: bool) -> Option<f64> {
        if axis >= 6 {
            return None;
        }
        let home = self.geometry.home().to_vector();
        let ok = |a: f64| {
            let mut pose = home;
            pose[axis] += if positive { a } else { -a };
            let s = MotionSample {
                pose,
                velocity: Vector6::zeros(),
                acceleration: Vector6::zeros(),
            };
            self.check(0.0, &s).is_ok()
        };
        if !ok(0.0) {
            return None;
        }
        if ok(REACH_CAP) {
            return Some(REACH_CAP);
        }
        let (mut lo, mut hi) = (0.0, REACH_CAP);
        while hi - lo > 1e-9 {
            let mid = 0.5 * (lo + hi);
            if ok(mid) { lo = mid } else { hi = mid }
        }
        Some(lo)
    }

    /// Samples `source` at `t_s` and checks the sample.
    pub fn sample<S: MotionSource + ?Sized>(
        &self,
        source: &mut S,
        t_s: f64,
    ) -> Result<CheckedSample, MotionError> {
        let s = source.sample(t_s)?;
        self.check(t_s, &s)
    }
}

/// `q(t) = centre + amplitude sin(2 pi f t + phase)` per axis, with exact derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sines {
    /// Centre pose, m and rad.
    pub centre: Vector6,
    /// Amplitude per axis, m and rad.
    pub amplitude: Vector6,
    /// Frequency per axis, Hz.
    pub frequency_hz: Vector6,
    /// Phase per axis, rad.
    pub phase_rad: Vector6,
}

impl MotionSource for Sines {
    fn sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError> {
        if !t_s.is_finite() {
            return Err(MotionError::NonFinite { t_s, what: "time" });
        }
        let mut out = MotionSample {
            pose: self.centre,
            velocity: Vector6::zeros(),
            acceleration: Vector6::zeros(),
        };
        for k in 0..6 {
            let w = core::f64::consts::TAU * self.frequency_hz[k];
            let arg = w * t_s + self.phase_rad[k];
            let (s, c) = (libm::sin(arg), libm::cos(arg));
            out.pose[k] += self.amplitude[k] * s;
            out.velocity[k] = self.amplitude[k] * w * c;
            out.acceleration[k] = -self.amplitude[k] * w * w * s;
        }
        Ok(out)
    }
}
