//! The [`Controller`] trait and its three implementations: the paper's AFC, its
//! adaptive baseline (AFC without the fuzzy term), and a per-leg PID.

use adaptive::{
    AdaptiveOutput, InertialBounds, PlatformModel, Reference, SlotineLi, StateEstimate,
};
use fuzzy::SixLegTuner;
use hal_traits::{LEGS, VALVE_LIMIT_V, ValveCommand};
use nalgebra::SVector;
use stewart_kin::{Vector6, leg_forces_from_factored};

use crate::actuator::{ForceErrorFir, LegActuatorInput, NominalActuator};
use crate::biquad::Biquad;
use crate::flow_gain::FlowGainEstimator;
use crate::settings::{
    ActuatorSettings, AdaptiveSettings, FuzzyGainSettings, FuzzyTermSettings, PidSettings,
};
use crate::types::{ControlError, ControlOutput, ControllerKind, Estimate, ReferenceSample};
use crate::valve_id::ValveScales;

/// A controller: one period's estimate and reference in, valve commands out.
///
/// Implementations allocate nothing in [`Controller::step`] and never return a
/// non-finite command: a failure is an error, on which the loop puts the
/// valves to null.
pub trait Controller {
    /// Which controller this is.
    fn kind(&self) -> ControllerKind;

    /// Forget the state that depends on the past (integrators, windows, force
    /// history); adaptive estimates are kept.
    fn reset(&mut self);

    /// One control period. `out.command` is what goes to the valves.
    fn step(
        &mut self,
        estimate: &Estimate,
        reference: &ReferenceSample,
        out: &mut ControlOutput,
    ) -> Result<(), ControlError>;
}

/// The paper's controller (Section 6, Steps 1-9) and, without its fuzzy
/// tuner, the paper's adaptive baseline.
///
/// Per period (Step 1, the estimate, and Step 2, reading the LVDTs, are the
/// loop's and the [`crate::StateEstimator`]'s):
/// - Steps 3-4: Slotine-Li (11)-(14) in task space: `tau_d = Y theta_hat - K_D s`,
///   then `F_d = (J L)^-T tau_d`;
/// - Step 5: the actuator law per leg ([`NominalActuator::control`]):
///   `gamma1_hat f0 + gamma2_hat g0(u_a) = F_d_dot - a (F - F_d)`;
/// - Steps 6-7: torque error `F - F_d`, the windowed means (8)-(10), the 45-rule
///   tuner, `u_f = k_f F_i sat(sigma_i / sigma_ref)` with
///   `sigma_i = e_pos,i + lambda_f e_vel,i` (desired minus actual, this sample);
/// - Step 8: `u = sat_10V(u_a + u_f)` (26);
/// - then the adaptation (15) with projection, paused for the whole platform
///   when any leg saturated (the force asked of a saturated leg is not the
///   force applied, so `s` says nothing about `theta` then).
#[derive(Debug, Clone)]
pub struct AdaptiveFuzzy {
    kind: ControllerKind,
    stage: SlotineLiStage,
    bounds: InertialBounds,
    nominal: NominalActuator,
    actuator: ActuatorSettings,
    fuzzy: Option<(SixLegTuner, FuzzyTermSettings)>,
    /// The low-pass on `u_f` (`[fuzzy] lowpass_hz`; pass-through without it).
    fuzzy_lowpass: LowPass,
    /// Its second section (`[fuzzy] lowpass_second_hz`; pass-through without it).
    fuzzy_lowpass_second: LowPass,
    /// The force error's filter (`[actuator] force_error_smoothing`).
    force_error_fir: ForceErrorFir,
    /// Optional biquads on the force error, `u_f` and the command.
    force_error_biquad: Option<Biquad>,
    force_error_common_biquad: Option<Biquad>,
    fuzzy_biquad: Option<Biquad>,
    command_biquad: Option<Biquad>,
    /// `Some`: the gain reading `u = G u_a` of the fuzzy output (`afc-gain`).
    gain_reading: Option<FuzzyGainSettings>,
    flow_gain: Option<FlowGainEstimator>,
    valve_scales: Option<ValveScales>,
}

impl AdaptiveFuzzy {
    /// The adaptive baseline (no fuzzy term).
    pub fn adaptive(
        settings: &AdaptiveSettings,
        theta0: SVector<f64, 10>,
        gravity_m_s2: f64,
        nominal: NominalActuator,
        actuator: ActuatorSettings,
        period_s: f64,
    ) -> Result<Self, adaptive::AdaptiveError> {
        Ok(Self {
            kind: ControllerKind::Adaptive,
            stage: SlotineLiStage::new(settings, theta0, gravity_m_s2, period_s)?,
            bounds: settings.bounds,
            nominal,
            actuator,
            fuzzy: None,
            fuzzy_lowpass: LowPass::PASS,
            fuzzy_lowpass_second: LowPass::PASS,
            force_error_fir: ForceErrorFir::new(actuator.force_error_smoothing).ok_or(
                adaptive::AdaptiveError::BadGain {
                    gain: "actuator.force_error_smoothing (0..1)",
                    index: 0,
                    value: actuator.force_error_smoothing,
                },
            )?,
            force_error_biquad: biquad(actuator.force_error_biquad, "actuator.force_error_biquad")?,
            force_error_common_biquad: biquad(
                actuator.force_error_common_biquad,
                "actuator.force_error_common_biquad",
            )?,
            fuzzy_biquad: None,
            command_biquad: biquad(actuator.command_biquad, "actuator.command_biquad")?,
            gain_reading: None,
            flow_gain: match actuator.flow_gain {
                Some(fg) if fg.enabled => Some(FlowGainEstimator::new(fg, period_s).ok_or(
                    adaptive::AdaptiveError::BadGain {
                        gain: "actuator.flow_gain_adaptation (memory_s > period, 0 < lo <= 1 <= hi)",
                        index: 0,
                        value: fg.memory_s,
                    },
                )?),
                _ => None,
            },
            valve_scales: None,
        })
    }

    /// The same controller on identified valves: each leg's nominal flow
    /// gain scaled by `scales` (by the direction of its desired motion).
    pub fn with_valve_scales(mut self, scales: ValveScales) -> Self {
        self.valve_scales = Some(scales);
        self
    }

    /// The AFC: the adaptive baseline plus the fuzzy tuner.
    #[allow(clippy::too_many_arguments)]
    pub fn afc(
        settings: &AdaptiveSettings,
        theta0: SVector<f64, 10>,
        gravity_m_s2: f64,
        nominal: NominalActuator,
        actuator: ActuatorSettings,
        tuner: SixLegTuner,
        fuzzy: FuzzyTermSettings,
        period_s: f64,
    ) -> Result<Self, adaptive::AdaptiveError> {
        let mut c = Self::adaptive(settings, theta0, gravity_m_s2, nominal, actuator, period_s)?;
        c.kind = ControllerKind::Afc;
        c.fuzzy_lowpass =
            LowPass::new(fuzzy.lowpass_hz, period_s).ok_or(adaptive::AdaptiveError::BadGain {
                gain: "fuzzy.lowpass_hz (0 = none, or > 0 and finite)",
                index: 0,
                value: fuzzy.lowpass_hz,
            })?;
        c.fuzzy_lowpass_second = LowPass::new(fuzzy.lowpass_second_hz, period_s).ok_or(
            adaptive::AdaptiveError::BadGain {
                gain: "fuzzy.lowpass_second_hz (0 = none, or > 0 and finite)",
                index: 0,
                value: fuzzy.lowpass_second_hz,
            },
        )?;
        if !(0.0..=1.0).contains(&fuzzy.lowpass_passthrough) {
            return Err(adaptive::AdaptiveError::BadGain {
                gain: "fuzzy.lowpass_passthrough (0..1)",
                index: 0,
                value: fuzzy.lowpass_passthrough,
            });
        }
        c.fuzzy_biquad = biquad(fuzzy.biquad, "fuzzy.biquad")?;
        c.fuzzy = Some((tuner, fuzzy));
        Ok(c)
    }

    /// This AFC (from [`afc`](Self::afc)) with the gain reading of the fuzzy
    /// output (`afc-gain`): the same tuner and `sigma`, `u = G u_a` with `G`
    /// in `gain.gain_range` (see [`FuzzyGainSettings`] and [`fuzzy_gain`]).
    pub fn with_gain_reading(mut self, gain: FuzzyGainSettings) -> Self {
        self.kind = ControllerKind::AfcGain;
        self.gain_reading = Some(gain);
        self
    }

    /// The current inertial estimate.
    pub fn theta_hat(&self) -> &SVector<f64, 10> {
        self.stage.theta_hat()
    }

    /// The projection set of the estimate.
    pub fn bounds(&self) -> &InertialBounds {
        &self.bounds
    }
}

/// A configured biquad, or the refusal naming its key.
fn biquad(
    c: Option<[f64; 5]>,
    key: &'static str,
) -> Result<Option<Biquad>, adaptive::AdaptiveError> {
    match c {
        None => Ok(None),
        Some(c) => Biquad::checked(c).map(Some).map_err(|(index, value)| {
            adaptive::AdaptiveError::BadGain {
                gain: key,
                index,
                value,
            }
        }),
    }
}

fn sat_unit(x: f64) -> f64 {
    x.clamp(-1.0, 1.0)
}

/// A first-order low-pass per leg, `y <- y + alpha (x - y)` with the pole of
/// the continuous one mapped exactly, `alpha = 1 - exp(-2 pi f T)` (unit DC
/// gain, stable for every corner; `alpha = 1` passes `x` through).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LowPass {
    alpha: f64,
    state: [f64; LEGS],
}

impl LowPass {
    /// The pass-through (no filter).
    pub(crate) const PASS: Self = Self {
        alpha: 1.0,
        state: [0.0; LEGS],
    };

    /// Corner `corner_hz` at period `period_s`: `0` is the pass-through;
    /// `None` for a negative or non-finite corner or a bad period.
    pub(crate) fn new(corner_hz: f64, period_s: f64) -> Option<Self> {
        let period_ok = period_s > 0.0 && period_s.is_finite();
        let corner_ok = corner_hz >= 0.0 && corner_hz.is_finite();
        if !(period_ok && corner_ok) {
            return None;
        }
        if corner_hz == 0.0 {
            return Some(Self::PASS);
        }
        let alpha =
            1.0 - num_traits::Float::exp(-2.0 * core::f64::consts::PI * corner_hz * period_s);
        Some(Self {
            alpha,
            state: [0.0; LEGS],
        })
    }

    /// One sample of leg `leg`: the filtered value (`x` itself, to the bit,
    /// for the pass-through: `y + (x - y)` need not round back to `x`).
    pub(crate) fn push(&mut self, leg: usize, x: f64) -> f64 {
        let y = &mut self.state[leg];
        if self.alpha == 1.0 {
            *y = x;
        } else {
            *y += self.alpha * (x - *y);
        }
        *y
    }

    /// Forget the past (the output starts from zero again).
    pub fn reset(&mut self) {
        self.state = [0.0; LEGS];
    }
}

/// The gain `G` of the gain reading for fuzzy magnitude `magnitude` (`F_i`
/// in `[0, 1]`), `sigma / sigma_ref` and the actuator command `u_a`:
/// `c = F_i sat(sigma / sigma_ref) sign(u_a)` in `[-1, 1]`, then `G = 1 + c
/// (hi - 1)` for `c >= 0` (the leg lags the way the valve pushes it: open
/// more) and `G = 1 + c (1 - lo)` for `c < 0` (it leads: open less).
pub fn fuzzy_gain(range: (f64, f64), magnitude: f64, sigma_ratio: f64, u_a_v: f64) -> f64 {
    let c = magnitude.clamp(0.0, 1.0) * sat_unit(sigma_ratio) * u_a_v.signum();
    if c >= 0.0 {
        1.0 + c * (range.1 - 1.0)
    } else {
        1.0 + c * (1.0 - range.0)
    }
}

impl AdaptiveFuzzy {
    /// Step 5 of the control step: the actuator law per leg (on a nominal
    /// leg whose flow gain is the estimate, in the flow-gain variant). Writes
    /// `out.u_a_v`; returns the commands, the per-leg saturation flags and
    /// the flow-gain scale used.
    fn actuator_commands(
        &mut self,
        est: &Estimate,
        r: &ReferenceSample,
        q_dot_r: &Vector6,
        f_d: &Vector6,
        f_d_rate: &Vector6,
        out: &mut ControlOutput,
    ) -> ([f64; LEGS], [bool; LEGS], [f64; LEGS]) {
        let mut flow_gain_scale = [1.0; LEGS];
        if let Some(fg) = &mut self.flow_gain {
            let rates: [f64; LEGS] = est.leg_rate_mps.into();
            let forces: [f64; LEGS] = est.leg_force_n.into();
            fg.update(&self.nominal, &rates, &forces);
            flow_gain_scale = *fg.scale();
        }
        let leg_rate_reference = est.jl * q_dot_r;
        let force_error: [f64; LEGS] = (est.leg_force_n - f_d).into();
        let mut force_error = self.force_error_fir.push(&force_error);
        if let Some(bq) = &mut self.force_error_biquad {
            force_error = bq.push(&force_error);
        }
        if let Some(bq) = &mut self.force_error_common_biquad {
            let mean = force_error.iter().sum::<f64>() / LEGS as f64;
            let common = bq.push(&[mean; LEGS])[0];
            for e in &mut force_error {
                *e += common - mean;
            }
        }
        let mut u = [0.0; LEGS];
        let mut saturated = [false; LEGS];
        for leg in 0..LEGS {
            let inp = LegActuatorInput {
                leg_length_m: est.leg_length_m[leg],
                leg_rate_mps: est.leg_rate_mps[leg],
                leg_rate_desired_mps: r.leg_rate_mps[leg],
                leg_rate_reference_mps: leg_rate_reference[leg],
                force_n: est.leg_force_n[leg],
                force_desired_n: f_d[leg],
                force_desired_rate_n_per_s: f_d_rate[leg],
                pressures_pa: est.pressures_pa.map(|p| p[leg]),
            };
            let identified = self
                .valve_scales
                .map_or(1.0, |v| v.for_rate(leg, r.leg_rate_mps[leg]));
            let a = if self.flow_gain.is_some() || self.valve_scales.is_some() {
                self.nominal
                    .with_flow_gain_scale(flow_gain_scale[leg] * identified)
                    .control_on_force_error(&self.actuator, &inp, force_error[leg])
            } else {
                self.nominal
                    .control_on_force_error(&self.actuator, &inp, force_error[leg])
            };
            out.u_a_v[leg] = a.command_v;
            saturated[leg] = a.saturated;
            u[leg] = a.command_v;
        }
        (u, saturated, flow_gain_scale)
    }

    /// Steps 6-7 of the control step: the fuzzy correction added to the
    /// commands `u` (or, in the gain reading, the equivalent correction of
    /// scaling them). Writes `out.u_f_v` and `out.fuzzy_magnitude` (zero
    /// without a fuzzy term).
    fn fuzzy_correction(
        &mut self,
        est: &Estimate,
        r: &ReferenceSample,
        f_d: &Vector6,
        u: &mut [f64; LEGS],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        out.u_f_v = [0.0; LEGS];
        out.fuzzy_magnitude = [0.0; LEGS];
        if let Some((tuner, fs)) = &mut self.fuzzy {
            let mut e_pos = [0.0; LEGS];
            let mut e_vel = [0.0; LEGS];
            let mut e_tau = [0.0; LEGS];
            for leg in 0..LEGS {
                e_pos[leg] = r.leg_length_m[leg] - est.leg_length_m[leg];
                e_vel[leg] = r.leg_rate_mps[leg] - est.leg_rate_mps[leg];
                e_tau[leg] = est.leg_force_n[leg] - f_d[leg];
            }
            tuner.push_all(&e_pos, &e_vel, &e_tau)?;
            let mag = tuner.outputs()?;
            for leg in 0..LEGS {
                let sigma = e_pos[leg] + fs.lambda_f_s * e_vel[leg];
                // (26) adds u_f; the gain reading scales u_a (logged as the
                // equivalent correction (G - 1) u_a).
                let uf = match &self.gain_reading {
                    None => fs.gain_v * mag[leg] * sat_unit(sigma / fs.sigma_ref_m),
                    Some(g) => {
                        let gain =
                            fuzzy_gain(g.gain_range, mag[leg], sigma / fs.sigma_ref_m, u[leg]);
                        (gain - 1.0) * u[leg]
                    }
                };
                let lp = self.fuzzy_lowpass.push(leg, uf);
                let lp = self.fuzzy_lowpass_second.push(leg, lp);
                let r = fs.lowpass_passthrough;
                out.u_f_v[leg] = if r == 0.0 {
                    lp
                } else {
                    r * uf + (1.0 - r) * lp
                };
                out.fuzzy_magnitude[leg] = mag[leg];
            }
            if let Some(bq) = &mut self.fuzzy_biquad {
                out.u_f_v = bq.push(&out.u_f_v);
            }
            for (u, uf) in u.iter_mut().zip(out.u_f_v) {
                *u += uf;
            }
        }
        Ok(())
    }
}

impl Controller for AdaptiveFuzzy {
    fn kind(&self) -> ControllerKind {
        self.kind
    }

    fn reset(&mut self) {
        self.stage.reset();
        if let Some((tuner, _)) = &mut self.fuzzy {
            tuner.reset();
        }
        self.fuzzy_lowpass.reset();
        self.fuzzy_lowpass_second.reset();
        self.force_error_fir.reset();
        for bq in [
            &mut self.force_error_biquad,
            &mut self.force_error_common_biquad,
            &mut self.fuzzy_biquad,
            &mut self.command_biquad,
        ]
        .into_iter()
        .flatten()
        {
            bq.reset();
        }
        if let Some(fg) = &mut self.flow_gain {
            fg.reset();
        }
    }

    fn step(
        &mut self,
        est: &Estimate,
        r: &ReferenceSample,
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        // Steps 3-4: the adaptive law and the desired leg forces.
        let (law, f_d, f_d_rate) = self.stage.desired_leg_forces(est, r)?;

        // Step 5: the actuator law per leg.
        let (mut u, mut saturated, flow_gain_scale) =
            self.actuator_commands(est, r, &law.q_dot_r, &f_d, &f_d_rate, out);

        // Steps 6-7: the fuzzy correction.
        self.fuzzy_correction(est, r, &f_d, &mut u, out)?;

        // Step 8: u = sat(u_a + u_f).
        if let Some(bq) = &mut self.command_biquad {
            u = bq.push(&u);
        }
        if let Some(leg) = u.iter().position(|v| !v.is_finite()) {
            return Err(ControlError::NonFiniteCommand { leg });
        }
        out.requested_v = u;
        out.command =
            ValveCommand::new(u).map_err(|_| ControlError::NonFiniteCommand { leg: 0 })?;
        if let Some(fg) = &mut self.flow_gain {
            fg.record_command(out.command.volts());
        }
        out.flow_gain_scale = flow_gain_scale;
        for leg in 0..LEGS {
            saturated[leg] |= u[leg].abs() >= VALVE_LIMIT_V;
        }
        out.saturated = saturated;

        // Adaptation (15), paused while any leg saturates (no wind-up).
        out.adapted = self.stage.adapt(&self.bounds, saturated.iter().any(|&s| s));
        out.tau_d = law.tau_d;
        out.force_desired_n = f_d;
        out.theta_hat = *self.stage.theta_hat();
        Ok(())
    }
}

/// Per-leg PID on leg length with velocity feed-forward: what an industrial
/// user runs on a hydraulic platform.
///
/// `u_i = k_ff u_ff(l_dot_d,i) + Kp e_i + I_i + Kd e_dot_i`, with `e = l_d - l`
/// (desired minus measured leg length), `e_dot = l_dot_d - l_dot_hat`, and
/// `u_ff` the nominal model's valve opening for the flow that the desired leg
/// velocity needs ([`NominalActuator::velocity_feedforward_v`]). The integral
/// is conditional (frozen while the leg saturates) and clamped.
#[derive(Debug, Clone)]
pub struct Pid {
    settings: PidSettings,
    nominal: NominalActuator,
    period_s: f64,
    integral_v: [f64; LEGS],
    saturated: [bool; LEGS],
    valve_scales: Option<ValveScales>,
}

impl Pid {
    /// A PID with these gains, using `nominal` for the feed-forward.
    pub fn new(settings: PidSettings, nominal: NominalActuator, period_s: f64) -> Self {
        Self {
            settings,
            nominal,
            period_s,
            integral_v: [0.0; LEGS],
            saturated: [false; LEGS],
            valve_scales: None,
        }
    }

    /// The same PID with its feed-forward on identified valves (each leg's
    /// nominal flow gain scaled by `scales`).
    pub fn with_valve_scales(mut self, scales: ValveScales) -> Self {
        self.valve_scales = Some(scales);
        self
    }
}

#[allow(clippy::needless_range_loop)]
impl Controller for Pid {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pid
    }

    fn reset(&mut self) {
        self.integral_v = [0.0; LEGS];
        self.saturated = [false; LEGS];
    }

    fn step(
        &mut self,
        est: &Estimate,
        r: &ReferenceSample,
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        let s = &self.settings;
        let mut u = [0.0; LEGS];
        for leg in 0..LEGS {
            let e = r.leg_length_m[leg] - est.leg_length_m[leg];
            let e_dot = r.leg_rate_mps[leg] - est.leg_rate_mps[leg];
            if !self.saturated[leg] {
                self.integral_v[leg] = (self.integral_v[leg] + s.ki_v_per_m_s * e * self.period_s)
                    .clamp(-s.integral_limit_v, s.integral_limit_v);
            }
            let ff = if s.velocity_feedforward > 0.0 {
                let nominal = match &self.valve_scales {
                    Some(v) => self
                        .nominal
                        .with_flow_gain_scale(v.for_rate(leg, r.leg_rate_mps[leg])),
                    None => self.nominal,
                };
                s.velocity_feedforward
                    * nominal.velocity_feedforward_v(
                        est.leg_length_m[leg],
                        r.leg_rate_mps[leg],
                        est.leg_force_n[leg],
                    )
            } else {
                0.0
            };
            u[leg] = ff + s.kp_v_per_m * e + self.integral_v[leg] + s.kd_v_s_per_m * e_dot;
            if !u[leg].is_finite() {
                return Err(ControlError::NonFiniteCommand { leg });
            }
            out.u_a_v[leg] = u[leg];
        }
        out.requested_v = u;
        out.command =
            ValveCommand::new(u).map_err(|_| ControlError::NonFiniteCommand { leg: 0 })?;
        out.saturated = ValveCommand::saturated(&u);
        self.saturated = out.saturated;
        out.u_f_v = [0.0; LEGS];
        out.fuzzy_magnitude = [0.0; LEGS];
        out.adapted = false;
        Ok(())
    }
}

/// The Slotine-Li stage every controller on the law shares (afc, adaptive,
/// afc-gain, backstepping): the law, the platform model, the period and the
/// previous period's desired leg forces.
#[derive(Debug, Clone)]
pub(crate) struct SlotineLiStage {
    law: SlotineLi<6, 10>,
    model: PlatformModel,
    /// The control period, s.
    pub(crate) period_s: f64,
    prev_force_desired_n: Option<Vector6>,
}

impl SlotineLiStage {
    /// The law from `settings` (gains, bounds, regressor) with the initial
    /// estimate `theta0`, at `period_s`.
    pub(crate) fn new(
        settings: &AdaptiveSettings,
        theta0: SVector<f64, 10>,
        gravity_m_s2: f64,
        period_s: f64,
    ) -> Result<Self, adaptive::AdaptiveError> {
        Ok(Self {
            law: SlotineLi::new(settings.gains, period_s, theta0, &settings.bounds)?
                .with_regressor(settings.regressor),
            model: PlatformModel { gravity_m_s2 },
            period_s,
            prev_force_desired_n: None,
        })
    }

    /// Forget the previous desired forces (the next rate is zero).
    pub(crate) fn reset(&mut self) {
        self.prev_force_desired_n = None;
    }

    /// The current inertial estimate.
    pub(crate) fn theta_hat(&self) -> &SVector<f64, 10> {
        self.law.theta_hat()
    }

    /// The adaptation (15) with projection on `bounds`, skipped when
    /// `paused`; whether it adapted.
    pub(crate) fn adapt(&mut self, bounds: &InertialBounds, paused: bool) -> bool {
        self.law.adapt(bounds, paused)
    }

    /// Steps 3-4: the law's output, the desired leg forces
    /// `F_d = (J L)^-T tau_d` and their rate by a backward difference on the
    /// previous period's (zero in the first period), which it updates.
    #[inline(always)]
    pub(crate) fn desired_leg_forces(
        &mut self,
        est: &Estimate,
        r: &ReferenceSample,
    ) -> Result<(AdaptiveOutput<6>, Vector6, Vector6), ControlError> {
        let out = self.law.control(
            &self.model,
            &StateEstimate {
                q: est.q,
                q_dot: est.q_dot,
            },
            &Reference {
                q: r.q,
                q_dot: r.q_dot,
                q_ddot: r.q_ddot,
            },
        )?;
        let f_d = leg_forces_from_factored(&est.jl_lu, &out.tau_d)?;
        let f_d_rate = match self.prev_force_desired_n {
            Some(p) => (f_d - p) / self.period_s,
            None => Vector6::zeros(),
        };
        self.prev_force_desired_n = Some(f_d);
        Ok((out, f_d, f_d_rate))
    }
}

#[cfg(test)]
mod tests {
    use super::{LowPass, fuzzy_gain};

    /// The low-pass on `u_f` against the first-order filter it maps: unit DC
    /// gain, the continuous pole's step response at the sample instants,
    /// and the magnitude of a sine at the corner and at ten times it.
    #[test]
    fn fuzzy_lowpass_is_the_sampled_first_order_filter() {
        let (fc, t) = (10.0, 0.01);
        let tau = 1.0 / (2.0 * core::f64::consts::PI * fc);
        let mut lp = LowPass::new(fc, t).unwrap();
        for k in 1..=50 {
            let y = lp.push(0, 1.0);
            let exact = 1.0 - (-(k as f64) * t / tau).exp();
            assert!((y - exact).abs() < 1e-12, "step {k}: {y} vs {exact}");
        }
        // The legs are independent.
        assert_eq!(lp.push(1, 0.0), 0.0);
        // The pass-through is the identity to the bit (`y + (x - y)` is not:
        // from 1.732340106813079 to -2.4368424793545906 it rounds off).
        let mut pass = LowPass::new(0.0, t).unwrap();
        for x in [1.732340106813079, -2.4368424793545906, 1.3292401940446954] {
            assert_eq!(pass.push(2, x).to_bits(), x.to_bits());
        }
        // Sine magnitude after the transient, against the discrete
        // transfer function alpha / (1 - (1 - alpha) z^-1) at z = e^(jwT).
        for f in [fc, 4.0] {
            let mut lp = LowPass::new(fc, t).unwrap();
            let w = 2.0 * core::f64::consts::PI * f;
            // Amplitude by projection on sin and cos over whole periods.
            let (mut ps, mut pc) = (0.0, 0.0);
            for k in 0..2000 {
                let ph = w * k as f64 * t;
                let y = lp.push(0, ph.sin());
                if k >= 1000 {
                    ps += y * ph.sin() / 500.0;
                    pc += y * ph.cos() / 500.0;
                }
            }
            let peak = (ps * ps + pc * pc).sqrt();
            let a = 1.0 - (-t / tau).exp();
            let (re, im) = (1.0 - (1.0 - a) * (w * t).cos(), (1.0 - a) * (w * t).sin());
            let expect = a / (re * re + im * im).sqrt();
            assert!(
                (peak - expect).abs() < 1e-3 * expect,
                "{f} Hz: {peak} vs {expect}"
            );
        }
        // Zero passes through; a negative or non-finite corner is refused.
        let mut pass = LowPass::new(0.0, t).unwrap();
        assert_eq!(pass.push(2, 0.7), 0.7);
        assert!(LowPass::new(-1.0, t).is_none());
        assert!(LowPass::new(f64::NAN, t).is_none());
        assert!(LowPass::new(fc, 0.0).is_none());
        lp.reset();
        assert!((lp.push(0, 1.0) - (1.0 - (-t / tau).exp())).abs() < 1e-12);
    }

    #[test]
    fn fuzzy_gain_spans_its_interval_with_the_sign_of_the_lag() {
        let r = (0.8, 1.25);
        // No fuzzy output or no error: G = 1.
        assert_eq!(fuzzy_gain(r, 0.0, 1.0, 2.0), 1.0);
        assert_eq!(fuzzy_gain(r, 1.0, 0.0, 2.0), 1.0);
        // Full output, error the way the command pushes: hi; against: lo.
        assert!((fuzzy_gain(r, 1.0, 3.0, 2.0) - 1.25).abs() < 1e-12);
        assert!((fuzzy_gain(r, 1.0, -3.0, 2.0) - 0.8).abs() < 1e-12);
        assert!((fuzzy_gain(r, 1.0, 3.0, -2.0) - 0.8).abs() < 1e-12);
        // Half output, half error: a quarter of the way.
        assert!((fuzzy_gain(r, 0.5, 0.5, 1.0) - 1.0625).abs() < 1e-12);
    }
}
