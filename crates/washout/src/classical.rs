//! The classical washout (Schmidt & Conrad 1970; Reid & Nahon, UTIAS reports
//! 296 and 307): per control period, the vehicle's specific force and angular
//! rate at the motion reference point become a platform pose with its first two
//! derivatives. Channels: translational (scale, clamp, rotate into {B} and add
//! gravity, high-pass, double integration), tilt coordination (low-pass of the
//! surge/sway specific force, `asin(f / g)`, rate-limited by a jerk-limited
//! [`motion::Shaper`]), rotational (scale, clamp, body rates to Euler rates,
//! high-pass, integration). The block diagram and the choices are in
//! `docs/washout.md`.

use motion::{AxisLimits, MotionSample, Shaper};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use stewart_kin::{Pose, Vector6};
use thiserror::Error;

use crate::lti::HeldInputFilter;
use crate::params::{RotationalHighPass, Tilt, TranslationalHighPass, WashoutParams};

/// What the vehicle feels at the motion reference point, in the vehicle frame
/// (x forward, y left, z up): at rest `f = (0, 0, g)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleCue {
    /// Specific force `f = a - g`, m/s^2.
    pub specific_force_mps2: [f64; 3],
    /// Angular velocity (body rates p, q, r), rad/s.
    pub angular_velocity_rad_s: [f64; 3],
}

/// Why the washout refused to be built or to step.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum WashoutError {
    /// A parameter is not finite or out of its range.
    #[error("washout parameter `{name}` = {value}: {reason}")]
    BadParameter {
        /// Which.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// A cue component is NaN or infinite.
    #[error("vehicle cue: {what} is not finite")]
    NonFiniteCue {
        /// `specific force` or `angular velocity`.
        what: &'static str,
    },
    /// The platform attitude reached a singularity of the Euler rates (pitch
    /// +-90 deg): cannot happen with tilts limited below that, reported anyway.
    #[error("platform pitch {pitch_rad} rad: Euler rates singular")]
    Singular {
        /// The pitch, rad.
        pitch_rad: f64,
    },
}

/// One translational axis: states `[x, v, z]` (`z` the first-order
/// high-pass's state, unused in order 2).
#[derive(Debug, Clone, Copy)]
struct TransChannel {
    filter: HeldInputFilter<3>,
    /// Row of `A` giving `v'` without the input: the acceleration output.
    acc_row: [f64; 3],
}

impl TransChannel {
    fn new(hp: &TranslationalHighPass, dt: f64) -> Self {
        let (w, zeta, wb, b2) = match *hp {
            TranslationalHighPass::Second { omega_rad_s, zeta } => (omega_rad_s, zeta, 0.0, 0.0),
            TranslationalHighPass::Third {
                omega_rad_s,
                zeta,
                omega_b_rad_s,
            } => (omega_rad_s, zeta, omega_b_rad_s, 1.0),
        };
        let acc_row = [-w * w, -2.0 * zeta * w, -wb];
        let a = Matrix3::new(
            0.0, 1.0, 0.0, //
            acc_row[0], acc_row[1], acc_row[2], //
            0.0, 0.0, -wb,
        );
        let b = Vector3::new(0.0, 1.0, b2);
        Self {
            filter: HeldInputFilter::new(a, b, dt),
            acc_row,
        }
    }

    /// Position, velocity, acceleration after holding `a` for a period (the
    /// acceleration is that of the period's end, with `a` still applied).
    fn step(&mut self, a: f64) -> [f64; 3] {
        let x = *self.filter.step(a);
        let acc = self.acc_row[0] * x[0] + self.acc_row[1] * x[1] + self.acc_row[2] * x[2] + a;
        [x[0], x[1], acc]
    }
}

/// One rotational axis: angle and rate outputs of the high-passed, integrated rate.
#[derive(Debug, Clone, Copy)]
struct RotChannel {
    filter: HeldInputFilter<2>,
    angle_row: [f64; 2],
    rate_row: [f64; 2],
}

impl RotChannel {
    fn new(hp: &RotationalHighPass, dt: f64) -> Self {
        match *hp {
            // angle = r / (s + w): state the angle.
            RotationalHighPass::First { omega_rad_s: w } => Self {
                filter: HeldInputFilter::new(
                    Matrix2::new(-w, 0.0, 0.0, 0.0),
                    Vector2::new(1.0, 0.0),
                    dt,
                ),
                angle_row: [1.0, 0.0],
                rate_row: [-w, 0.0],
            },
            // y = r / D2; angle = y', rate = y''.
            RotationalHighPass::Second {
                omega_rad_s: w,
                zeta,
            } => Self {
                filter: HeldInputFilter::new(
                    Matrix2::new(0.0, 1.0, -w * w, -2.0 * zeta * w),
                    Vector2::new(0.0, 1.0),
                    dt,
                ),
                angle_row: [0.0, 1.0],
                rate_row: [-w * w, -2.0 * zeta * w],
            },
        }
    }

    /// Angle and rate after holding the rate `r` for a period.
    fn step(&mut self, r: f64) -> [f64; 2] {
        let x = *self.filter.step(r);
        [
            self.angle_row[0] * x[0] + self.angle_row[1] * x[1],
            self.rate_row[0] * x[0] + self.rate_row[1] * x[1] + r,
        ]
    }
}

/// The tilt channel: low-pass per axis (states `[y, y']`), then the shaper.
#[derive(Debug, Clone, Copy)]
struct TiltChannel {
    low_pass: [HeldInputFilter<2>; 2],
    shaper: Shaper<2>,
    max_sin: f64,
}

impl TiltChannel {
    /// The channel of the tilt parameters `t`, at rest, stepped every
    /// `period_s`.
    fn new(t: &Tilt, period_s: f64) -> Result<Self, WashoutError> {
        let (w, z) = (t.omega_rad_s, t.zeta);
        let lp = HeldInputFilter::new(
            Matrix2::new(0.0, 1.0, -w * w, -2.0 * z * w),
            Vector2::new(0.0, w * w),
            period_s,
        );
        let lim = AxisLimits::new(
            t.rate_limit_rad_s,
            t.acceleration_limit_rad_s2,
            t.jerk_limit_rad_s3,
        )
        .map_err(|_| WashoutError::BadParameter {
            name: "tilt limits",
            value: t.rate_limit_rad_s,
            reason: "must be finite and > 0",
        })?;
        let shaper =
            Shaper::new([lim; 2], period_s, [0.0; 2]).map_err(|_| WashoutError::BadParameter {
                name: "period_s",
                value: period_s,
                reason: "must be finite and > 0",
            })?;
        Ok(Self {
            low_pass: [lp; 2],
            shaper,
            max_sin: libm::sin(t.max_tilt_rad),
        })
    }

    /// Tilt coordination over one period: the low-passed specific force
    /// `f_s` (gravity `g`) as roll and pitch, shaped; the attitude's share
    /// (angle, rate, acceleration per Euler angle, yaw none).
    fn step(&mut self, f_s: &Vector3<f64>, g: f64) -> Result<[[f64; 3]; 3], WashoutError> {
        let fx = self.low_pass[0].step(f_s[0])[0];
        let fy = self.low_pass[1].step(f_s[1])[0];
        // f_P = R^T (0, 0, g) = g (-sin theta, sin psi cos theta, ...).
        let pitch = -libm::asin((fx / g).clamp(-self.max_sin, self.max_sin));
        let roll = libm::asin((fy / (g * libm::cos(pitch))).clamp(-self.max_sin, self.max_sin));
        // The targets are finite (clamped asin of a finite filter state):
        // the shaper's only refusal cannot occur; mapped anyway.
        let s = self
            .shaper
            .step(&[roll, pitch])
            .map_err(|_| WashoutError::NonFiniteCue {
                what: "tilt target",
            })?;
        let mut beta = [[0.0; 3]; 3];
        for k in 0..2 {
            beta[k] = [s[k].position, s[k].velocity, s[k].acceleration];
        }
        Ok(beta)
    }
}

/// The engage/disengage fade: progress `u` in [0, 1] moved by a period per
/// step towards 1 (engaging) or 0 (disengaging); the cue's weight is the C2
/// quintic `u^3 (10 - 15 u + 6 u^2)`, so the filters' input starts and ends
/// with zero slope and curvature.
#[derive(Debug, Clone, Copy)]
struct Fade {
    /// Progress per period (1: no fade).
    step: f64,
    u: f64,
    engaging: bool,
}

impl Fade {
    fn advance(&mut self) -> f64 {
        let d = if self.engaging { self.step } else { -self.step };
        self.u = (self.u + d).clamp(0.0, 1.0);
        let u = self.u;
        u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    }
}

/// The classical washout, stepped once per control period. No allocation, no
/// panic per step.
#[derive(Debug, Clone)]
pub struct ClassicalWashout {
    params: WashoutParams,
    period_s: f64,
    neutral: Vector6,
    trans: [TransChannel; 3],
    rot: [RotChannel; 3],
    tilt: Option<TiltChannel>,
    /// Rotational channel's Euler rates of the last period (for its acceleration).
    rot_rate_prev: Vector3<f64>,
    /// The platform's last attitude and its Euler rates.
    last: MotionSample,
    fade: Fade,
}

fn positive(name: &'static str, value: f64) -> Result<f64, WashoutError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(WashoutError::BadParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

fn non_negative(name: &'static str, value: f64) -> Result<f64, WashoutError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(WashoutError::BadParameter {
            name,
            value,
            reason: "must be finite and >= 0",
        })
    }
}

/// Check every parameter's range (the TOML loader locates the same rules).
pub fn check_params(p: &WashoutParams) -> Result<(), WashoutError> {
    positive("gravity_m_s2", p.gravity_m_s2)?;
    for v in p.reference_point_m {
        if !v.is_finite() {
            return Err(WashoutError::BadParameter {
                name: "reference_point_m",
                value: v,
                reason: "must be finite",
            });
        }
    }
    for t in &p.translational {
        non_negative("translational.scale", t.scale)?;
        positive("translational.limit_mps2", t.limit_mps2)?;
        match t.high_pass {
            TranslationalHighPass::Second { omega_rad_s, zeta } => {
                positive("translational.omega_rad_s", omega_rad_s)?;
                positive("translational.zeta", zeta)?;
            }
            TranslationalHighPass::Third {
                omega_rad_s,
                zeta,
                omega_b_rad_s,
            } => {
                positive("translational.omega_rad_s", omega_rad_s)?;
                positive("translational.zeta", zeta)?;
                positive("translational.omega_b_rad_s", omega_b_rad_s)?;
            }
        }
    }
    for r in &p.rotational {
        non_negative("rotational.scale", r.scale)?;
        positive("rotational.limit_rad_s", r.limit_rad_s)?;
        match r.high_pass {
            RotationalHighPass::First { omega_rad_s } => {
                positive("rotational.omega_rad_s", omega_rad_s)?;
            }
            RotationalHighPass::Second { omega_rad_s, zeta } => {
                positive("rotational.omega_rad_s", omega_rad_s)?;
                positive("rotational.zeta", zeta)?;
            }
        }
    }
    if let Some(t) = &p.tilt {
        check_tilt(t)?;
    }
    non_negative("fade_s", p.fade_s)?;
    Ok(())
}

/// Check the tilt coordination's ranges.
fn check_tilt(t: &Tilt) -> Result<(), WashoutError> {
    positive("tilt.omega_rad_s", t.omega_rad_s)?;
    positive("tilt.zeta", t.zeta)?;
    positive("tilt.rate_limit", t.rate_limit_rad_s)?;
    positive("tilt.acceleration_limit", t.acceleration_limit_rad_s2)?;
    positive("tilt.jerk_limit", t.jerk_limit_rad_s3)?;
    positive("tilt.max_tilt", t.max_tilt_rad)?;
    if t.max_tilt_rad >= core::f64::consts::FRAC_PI_2 {
        return Err(WashoutError::BadParameter {
            name: "tilt.max_tilt",
            value: t.max_tilt_rad,
            reason: "must be below 90 deg",
        });
    }
    Ok(())
}

impl ClassicalWashout {
    /// A washout at rest at the `neutral` pose (`q`, m and rad; usually the
    /// geometry's home pose), stepped every `period_s`.
    pub fn new(
        params: WashoutParams,
        period_s: f64,
        neutral: Vector6,
    ) -> Result<Self, WashoutError> {
        check_params(&params)?;
        positive("period_s", period_s)?;
        let tilt = match &params.tilt {
            None => None,
            Some(t) => Some(TiltChannel::new(t, period_s)?),
        };
        for v in neutral.iter() {
            if !v.is_finite() {
                return Err(WashoutError::BadParameter {
                    name: "neutral pose",
                    value: *v,
                    reason: "must be finite",
                });
            }
        }
        Ok(Self {
            trans: core::array::from_fn(|k| {
                TransChannel::new(&params.translational[k].high_pass, period_s)
            }),
            rot: core::array::from_fn(|k| {
                RotChannel::new(&params.rotational[k].high_pass, period_s)
            }),
            tilt,
            params,
            period_s,
            neutral,
            rot_rate_prev: Vector3::zeros(),
            fade: Fade {
                step: if params.fade_s > 0.0 {
                    (period_s / params.fade_s).min(1.0)
                } else {
                    1.0
                },
                u: 0.0,
                engaging: true,
            },
            last: MotionSample {
                pose: neutral,
                velocity: Vector6::zeros(),
                acceleration: Vector6::zeros(),
            },
        })
    }

    /// The parameters.
    pub fn params(&self) -> &WashoutParams {
        &self.params
    }

    /// The period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The last output (the neutral pose at rest before the first step).
    pub fn last(&self) -> &MotionSample {
        &self.last
    }

    /// Start fading the cue back to rest (over `fade_s`): the platform then
    /// washes out to neutral as it would after the vehicle came to rest.
    pub fn disengage(&mut self) {
        self.fade.engaging = false;
    }

    /// Fade the cue in again (after [`disengage`](Self::disengage)), from
    /// where the fade stands.
    pub fn engage(&mut self) {
        self.fade.engaging = true;
    }

    /// The fade's progress: 0 at rest (before the first step, or faded out),
    /// 1 fully engaged.
    pub fn fade_progress(&self) -> f64 {
        self.fade.u
    }

    /// The scaled and clamped cue: specific force (x, y as they are, z as its
    /// deviation from 1 g) and angular rate.
    pub fn scaled(&self, cue: &VehicleCue) -> (Vector3<f64>, Vector3<f64>) {
        let g = self.params.gravity_m_s2;
        let mut f = Vector3::zeros();
        let mut w = Vector3::zeros();
        for k in 0..3 {
            let t = &self.params.translational[k];
            let dev = cue.specific_force_mps2[k] - if k == 2 { g } else { 0.0 };
            f[k] =
                (t.scale * dev).clamp(-t.limit_mps2, t.limit_mps2) + if k == 2 { g } else { 0.0 };
            let r = &self.params.rotational[k];
            w[k] = (r.scale * cue.angular_velocity_rad_s[k]).clamp(-r.limit_rad_s, r.limit_rad_s);
        }
        (f, w)
    }

    /// Advance one period with `cue` held over it; returns the platform's
    /// reference (pose, Euler rates, their derivatives). A non-finite cue or
    /// a singular attitude is refused before anything changes.
    pub fn step(&mut self, cue: &VehicleCue) -> Result<MotionSample, WashoutError> {
        let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        if !finite(&cue.specific_force_mps2) {
            return Err(WashoutError::NonFiniteCue {
                what: "specific force",
            });
        }
        if !finite(&cue.angular_velocity_rad_s) {
            return Err(WashoutError::NonFiniteCue {
                what: "angular velocity",
            });
        }
        let g = self.params.gravity_m_s2;
        let (f_s, w_s) = self.scaled(cue);
        let prev = Pose::from_vector(&self.last.pose);
        // Euler rates of the scaled body rates at the last attitude: omega_B = R omega_P = T eta.
        let t_inv = prev
            .euler_rate_matrix()
            .try_inverse()
            .ok_or(WashoutError::Singular {
                pitch_rad: self.last.pose[4],
            })?;
        // The fade blends from rest, (0, 0, g) and no rotation, to the cue.
        let e = self.fade.advance();
        let f_s = Vector3::new(e * f_s[0], e * f_s[1], g + e * (f_s[2] - g));
        let w_s = w_s * e;
        let r_prev = prev.rotation_base_from_platform();
        let eta_in = t_inv * (r_prev * w_s);
        // Translational: the platform acceleration that gives f_s at the last attitude.
        let a_base = r_prev * f_s - Vector3::new(0.0, 0.0, g);
        let mut head = [[0.0; 3]; 3];
        for (k, h) in head.iter_mut().enumerate() {
            *h = self.trans[k].step(a_base[k]);
        }
        let mut beta = match &mut self.tilt {
            Some(t) => t.step(&f_s, g)?,
            None => [[0.0; 3]; 3],
        };
        // Rotational.
        let mut rot_rate = Vector3::zeros();
        for k in 0..3 {
            let [angle, rate] = self.rot[k].step(eta_in[k]);
            rot_rate[k] = rate;
            beta[k][0] += angle;
            beta[k][1] += rate;
            beta[k][2] += (rate - self.rot_rate_prev[k]) / self.period_s;
        }
        self.rot_rate_prev = rot_rate;
        self.last = self.compose(&head, &beta);
        Ok(self.last)
    }

    /// The platform origin's pose from the reference point's displacement
    /// `head` (position, velocity, acceleration per axis, {B}) and the attitude
    /// `beta` (angle, rate, acceleration per Euler angle).
    fn compose(&self, head: &[[f64; 3]; 3], beta: &[[f64; 3]; 3]) -> MotionSample {
        let mut q = self.neutral;
        let mut qd = Vector6::zeros();
        let mut qdd = Vector6::zeros();
        for k in 0..3 {
            q[3 + k] += beta[k][0];
            qd[3 + k] = beta[k][1];
            qdd[3 + k] = beta[k][2];
        }
        let pose = Pose::from_vector(&q);
        let r = Vector3::from(self.params.reference_point_m);
        let r_base = pose.rotation_base_from_platform() * r;
        let r_neutral = Pose::from_vector(&self.neutral).rotation_base_from_platform() * r;
        let t = pose.euler_rate_matrix();
        let eta = Vector3::new(qd[3], qd[4], qd[5]);
        let omega = t * eta;
        let omega_dot =
            t * Vector3::new(qdd[3], qdd[4], qdd[5]) + pose.euler_rate_matrix_dot(&qd) * eta;
        // d = p_head0 + S - R r: the platform turns about the reference point.
        for k in 0..3 {
            q[k] = self.neutral[k] + r_neutral[k] + head[k][0] - r_base[k];
        }
        let v = Vector3::new(head[0][1], head[1][1], head[2][1]) - omega.cross(&r_base);
        let a = Vector3::new(head[0][2], head[1][2], head[2][2])
            - omega_dot.cross(&r_base)
            - omega.cross(&omega.cross(&r_base));
        for k in 0..3 {
            qd[k] = v[k];
            qdd[k] = a[k];
        }
        MotionSample {
            pose: q,
            velocity: qd,
            acceleration: qdd,
        }
    }
}

/// What a platform moving with pose `q`, Euler rates `q_dot` and their rates
/// `q_ddot` delivers at the point `r_p` (in {P}): specific force and angular
/// velocity, both in {P} (what an occupant feels), with gravity `g` along -z of {B}.
pub fn cue_at_point(
    q: &Vector6,
    q_dot: &Vector6,
    q_ddot: &Vector6,
    r_p: &[f64; 3],
    g: f64,
) -> VehicleCue {
    let pose = Pose::from_vector(q);
    let t = pose.euler_rate_matrix();
    let eta = Vector3::new(q_dot[3], q_dot[4], q_dot[5]);
    let omega = t * eta;
    let omega_dot =
        t * Vector3::new(q_ddot[3], q_ddot[4], q_ddot[5]) + pose.euler_rate_matrix_dot(q_dot) * eta;
    let a_origin = Vector3::new(q_ddot[0], q_ddot[1], q_ddot[2]);
    cue_from_twist(&pose, &a_origin, &omega, &omega_dot, r_p, g)
}

/// [`cue_at_point`] from the twist in {B}: origin acceleration, angular
/// velocity and its rate (what the simulated plant integrates).
pub fn cue_from_twist(
    pose: &Pose,
    a_origin: &Vector3<f64>,
    omega: &Vector3<f64>,
    omega_dot: &Vector3<f64>,
    r_p: &[f64; 3],
    g: f64,
) -> VehicleCue {
    let rot = pose.rotation_base_from_platform();
    let r = rot * Vector3::from(*r_p);
    let a = a_origin + omega_dot.cross(&r) + omega.cross(&omega.cross(&r));
    let f = rot.transpose() * (a + Vector3::new(0.0, 0.0, g));
    let w = rot.transpose() * omega;
    VehicleCue {
        specific_force_mps2: [f[0], f[1], f[2]],
        angular_velocity_rad_s: [w[0], w[1], w[2]],
    }
}
