//! Valve identification on the rig: each leg's flow gain `Kq` in both
//! directions and its null offset, from short open-loop voltage steps at rest.
//!
//! A hydraulic leg is a flow source: with the spool held at `u` the leg moves
//! at the speed the valve's flow gives it, whatever the other legs do. So the
//! procedure writes the same small command to all six valves (the platform
//! heaves a few centimetres), measures each leg's speed by a straight-line fit
//! of its calibrated LVDT length over the steady part of the step, and asks
//! the controller's own datasheet model which command that speed would have
//! needed at that leg length and Hall force
//! ([`NominalActuator::velocity_feedforward_v`]). The sqrt law is linear in the
//! spool opening, so `u_model = (Kq / Kq_datasheet) u`: the least-squares
//! slope through the origin over the steps of one direction gives that
//! direction's `Kq`. The line through the two amplitudes also gives a
//! zero-flow command `u0` per direction; their mean is reported as the null
//! offset and their gap as the deadband (on `hal-sim`, whose valve has
//! neither, they come out at 0.002 V and -0.025 V: the sqrt law's pressure
//! drops change a little with speed, which that two-point line reads as an
//! intercept; a real deadband of a few tenths of a volt would stand out).
//! The sequence is `+a, 0, -a, 0` for each amplitude, so the platform comes
//! back near where it started; a leg that leaves the allowed excursion around
//! its start ends the procedure with the valves at null. Written only against
//! the `hal_traits` rig traits: the same code runs on `hal-sim` in process and
//! on a rig. Derivation and figures: `docs/controller.md`, "Valve identification".

use hal_traits::{FaultKind, HalError, LEGS, Rig, SensorFrame, ValveCommand};
#[allow(unused_imports)] // the methods are inherent with std
use num_traits::Float;

use crate::actuator::NominalActuator;
use crate::calibration::Calibration;

/// Each leg's valve as identified (SI units; 1-sigma statistical uncertainty
/// from the LVDT noise in the speed fits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveIdentification {
    /// Flow gain per land while extending, m^3/s/sqrt(Pa).
    pub flow_gain_extend: [f64; LEGS],
    /// Flow gain per land while retracting, m^3/s/sqrt(Pa).
    pub flow_gain_retract: [f64; LEGS],
    /// 1-sigma uncertainty of `flow_gain_extend`, m^3/s/sqrt(Pa).
    pub flow_gain_extend_sigma: [f64; LEGS],
    /// 1-sigma uncertainty of `flow_gain_retract`, m^3/s/sqrt(Pa).
    pub flow_gain_retract_sigma: [f64; LEGS],
    /// Command of zero flow (mean of the two directions' intercepts), V.
    pub null_offset_v: [f64; LEGS],
    /// Gap between the two directions' zero-flow commands, V (0 for a
    /// critically centred valve; negative values are noise).
    pub deadband_v: [f64; LEGS],
}

/// Per-leg, per-direction multipliers on a controller's nominal flow gain:
/// what the identified valves mean for a model that believed another `Kq`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveScales {
    /// `Kq_identified / Kq_nominal` while extending.
    pub extend: [f64; LEGS],
    /// `Kq_identified / Kq_nominal` while retracting.
    pub retract: [f64; LEGS],
}

impl ValveScales {
    /// The scales of `id` against a nominal flow gain `kq_nominal`.
    pub fn new(id: &ValveIdentification, kq_nominal: f64) -> Self {
        let mut s = Self {
            extend: [1.0; LEGS],
            retract: [1.0; LEGS],
        };
        for leg in 0..LEGS {
            s.extend[leg] = id.flow_gain_extend[leg] / kq_nominal;
            s.retract[leg] = id.flow_gain_retract[leg] / kq_nominal;
        }
        s
    }

    /// The scale of `leg` for a leg moving at `rate_mps` (extension `>= 0`).
    pub fn for_rate(&self, leg: usize, rate_mps: f64) -> f64 {
        if rate_mps >= 0.0 {
            self.extend[leg]
        } else {
            self.retract[leg]
        }
    }
}

/// The procedure's settings (the shipped defaults move the platform by about
/// 4 cm at most).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveIdSettings {
    /// Step amplitudes, V (each applied in both directions).
    pub amplitudes_v: [f64; 2],
    /// Length of each step, s.
    pub step_s: f64,
    /// Null command between steps, s.
    pub rest_s: f64,
    /// Start of the fit after each step's start (spool and chamber transients), s.
    pub settle_s: f64,
    /// Largest allowed leg excursion from its starting length, m.
    pub max_excursion_m: f64,
}

impl Default for ValveIdSettings {
    fn default() -> Self {
        Self {
            amplitudes_v: [0.5, 1.0],
            step_s: 0.25,
            rest_s: 0.2,
            settle_s: 0.06,
            max_excursion_m: 0.08,
        }
    }
}

/// Why the identification stopped (the valves are at null whenever it does).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ValveIdError {
    /// A sensor, valve or clock failed.
    #[error(transparent)]
    Hal(#[from] HalError),
    /// A leg moved further from its start than allowed.
    #[error(
        "leg {} moved {excursion_m:.4} m from its start (limit {limit_m} m): identification stopped, valves at null",
        leg + 1
    )]
    Excursion {
        /// Leg index (0-based).
        leg: usize,
        /// Excursion, m.
        excursion_m: f64,
        /// The limit, m.
        limit_m: f64,
    },
    /// A leg's speed did not follow its command (valve off, supply lost, leg
    /// blocked): no gain can be fitted.
    #[error(
        "leg {} did not move with its valve ({direction}): check the supply, the valve enable and the leg",
        leg + 1
    )]
    NoMotion {
        /// Leg index (0-based).
        leg: usize,
        /// "extending" or "retracting".
        direction: &'static str,
    },
    /// Settings that cannot give a fit (too short steps, zero amplitude).
    #[error("valve identification settings unusable: {0}")]
    Settings(&'static str),
}

/// Straight-line fit sums of one leg over one step.
#[derive(Debug, Clone, Copy, Default)]
struct LineSums {
    n: f64,
    t: f64,
    tt: f64,
    y: f64,
    ty: f64,
    yy: f64,
    force: f64,
}

impl LineSums {
    fn push(&mut self, t: f64, y: f64, force: f64) {
        self.n += 1.0;
        self.t += t;
        self.tt += t * t;
        self.y += y;
        self.ty += t * y;
        self.yy += y * y;
        self.force += force;
    }

    /// Slope, its standard error, mean of y, mean force.
    fn fit(&self) -> Option<(f64, f64, f64, f64)> {
        if self.n < 4.0 {
            return None;
        }
        let sxx = self.tt - self.t * self.t / self.n;
        let sxy = self.ty - self.t * self.y / self.n;
        let syy = self.yy - self.y * self.y / self.n;
        if sxx <= 0.0 {
            return None;
        }
        let slope = sxy / sxx;
        let resid = (syy - slope * sxy).max(0.0) / (self.n - 2.0);
        Some((
            slope,
            (resid / sxx).sqrt(),
            self.y / self.n,
            self.force / self.n,
        ))
    }
}

/// One direction's points `(u_applied, u_model, sigma_model)`.
#[derive(Debug, Clone, Copy, Default)]
struct Points {
    u: [f64; 2],
    m: [f64; 2],
    sigma: [f64; 2],
    n: usize,
}

impl Points {
    /// Slope `k` of `m = k u` (through the origin: the two amplitudes'
    /// difference alone would amplify the noise), its sigma, and the
    /// zero-flow command `u0` of the free line `m = k' (u - u0)`.
    fn line(&self) -> Option<(f64, f64, f64)> {
        let pts = 0..self.n;
        let uu: f64 = pts.clone().map(|i| self.u[i] * self.u[i]).sum();
        let um: f64 = pts.clone().map(|i| self.u[i] * self.m[i]).sum();
        let var: f64 = pts
            .clone()
            .map(|i| (self.u[i] * self.sigma[i]).powi(2))
            .sum();
        if uu <= 0.0 || self.n < 2 {
            return None;
        }
        let k = um / uu;
        let (du, dm) = (self.u[1] - self.u[0], self.m[1] - self.m[0]);
        let k_free = dm / du;
        let u0 = if k_free.abs() > 0.0 && du != 0.0 {
            self.u[0] - self.m[0] / k_free
        } else {
            0.0
        };
        (k.is_finite() && k > 0.0).then(|| (k, var.sqrt() / uu, u0))
    }
}

/// Steps in the sequence.
const PHASES: usize = 8;

/// One step of the sequence: command and duration.
fn phases(s: &ValveIdSettings) -> [(f64, f64); PHASES] {
    let [a, b] = s.amplitudes_v;
    [
        (a, s.step_s),
        (0.0, s.rest_s),
        (-a, s.step_s),
        (0.0, s.rest_s),
        (b, s.step_s),
        (0.0, s.rest_s),
        (-b, s.step_s),
        (0.0, s.rest_s),
    ]
}

/// Run the identification on `rig` (valves already enabled by the caller,
/// platform at rest), unsupervised: [`ValveIdRun`] driven one period at a
/// time by this function's own reads and writes (the simulator's in-process
/// use; a rig runs the same procedure under its supervisor). `calibration`
/// turns LVDT volts and Hall amperes into lengths and forces; `datasheet` is
/// the controller's nominal leg with the datasheet flow gain. Ends with the
/// valves at null, also on error.
pub fn identify<R: Rig>(
    rig: &mut R,
    calibration: &Calibration,
    datasheet: &NominalActuator,
    settings: &ValveIdSettings,
) -> Result<ValveIdentification, ValveIdError> {
    let r = drive(rig, calibration, datasheet, settings);
    let null = rig.write_valves(&ValveCommand::NULL);
    let id = r?;
    null?;
    Ok(id)
}

/// Each period: wait, read, calibrate, one step of the procedure, write.
fn drive<R: Rig>(
    rig: &mut R,
    cal: &Calibration,
    datasheet: &NominalActuator,
    settings: &ValveIdSettings,
) -> Result<ValveIdentification, ValveIdError> {
    let mut run = ValveIdRun::new(datasheet, settings, rig.period_s())?;
    let mut raw = SensorFrame::default();
    let (mut len, mut force) = ([0.0; LEGS], [0.0; LEGS]);
    loop {
        rig.wait_next_period()?;
        rig.read(&mut raw)?;
        if let Some(channel) = raw.first_non_finite() {
            let fault = FaultKind::NotFinite;
            return Err(HalError::Read { channel, fault }.into());
        }
        cal.lvdt.apply(&raw.lvdt_v, &mut len);
        cal.hall.apply(&raw.hall_a, &mut force);
        match run.step(&len, &force)? {
            IdStep::Command(c) => rig.write_valves(&c)?,
            IdStep::Done(id) => return Ok(id),
        }
    }
}

type DirectionPoints = [Points; LEGS];

/// What the procedure asks of the period it was given.
// The result is returned once, by value: boxing it would allocate.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IdStep {
    /// Write this command to the valves and come back next period.
    Command(ValveCommand),
    /// The procedure is over (the caller puts the valves at null).
    Done(ValveIdentification),
}

/// The identification as a per-period procedure: each period the caller
/// reads the sensors once (calibrated leg lengths and forces, `SI`), hands
/// them to [`ValveIdRun::step`] and writes the command it answers. No I/O,
/// no allocation: a supervised loop runs its own checks on the same reading
/// around it. The sequence and the fits are those of the module doc.
#[derive(Debug, Clone)]
pub struct ValveIdRun<'d> {
    datasheet: &'d NominalActuator,
    settings: ValveIdSettings,
    period_s: f64,
    /// Index into [`phases`] of the step under way.
    phase: usize,
    /// Periods of that step seen so far.
    k: u64,
    sums: [LineSums; LEGS],
    ext: DirectionPoints,
    ret: DirectionPoints,
    start: Option<[f64; LEGS]>,
}

impl<'d> ValveIdRun<'d> {
    /// A procedure at its first period, for a loop of period `period_s`;
    /// refuses settings that cannot give a fit.
    pub fn new(
        datasheet: &'d NominalActuator,
        settings: &ValveIdSettings,
        period_s: f64,
    ) -> Result<Self, ValveIdError> {
        let s = settings;
        let long_enough = s.settle_s + 4.0 * period_s < s.step_s;
        if !long_enough || s.amplitudes_v.iter().any(|a| a.is_nan() || *a <= 0.0) {
            return Err(ValveIdError::Settings(
                "need amplitudes > 0 and steps longer than settle_s + 4 periods",
            ));
        }
        let mut run = Self {
            datasheet,
            settings: *s,
            period_s,
            phase: 0,
            k: 0,
            sums: [LineSums::default(); LEGS],
            ext: [Points::default(); LEGS],
            ret: [Points::default(); LEGS],
            start: None,
        };
        run.skip_empty_phases();
        Ok(run)
    }

    /// Periods in phase `i` (0 when past the last).
    fn periods_of(&self, i: usize) -> u64 {
        phases(&self.settings)
            .get(i)
            .map_or(0, |(_, d)| (d / self.period_s).round() as u64)
    }

    /// Move past phases of no period (a zero rest).
    fn skip_empty_phases(&mut self) {
        while self.phase < PHASES && self.periods_of(self.phase) == 0 {
            self.phase += 1;
        }
    }

    /// One period: this period's calibrated leg lengths `len` (m) and forces
    /// `force` (N); the command to write for it, or the result once the last
    /// step is over. A leg past the excursion limit, or one that did not
    /// move, ends it with the error.
    pub fn step(&mut self, len: &[f64; LEGS], force: &[f64; LEGS]) -> Result<IdStep, ValveIdError> {
        if self.phase >= PHASES {
            return self.result().map(IdStep::Done);
        }
        check_excursion(
            len,
            self.start.get_or_insert(*len),
            self.settings.max_excursion_m,
        )?;
        let (u, _) = phases(&self.settings)[self.phase];
        let t = self.k as f64 * self.period_s;
        if u != 0.0 && t >= self.settings.settle_s {
            for leg in 0..LEGS {
                self.sums[leg].push(t, len[leg], force[leg]);
            }
        }
        self.k += 1;
        if self.k == self.periods_of(self.phase) {
            if u != 0.0 {
                let side = if u > 0.0 {
                    &mut self.ext
                } else {
                    &mut self.ret
                };
                add_step_points(side, &self.sums, u, self.datasheet)?;
            }
            self.sums = [LineSums::default(); LEGS];
            self.k = 0;
            self.phase += 1;
            self.skip_empty_phases();
            if self.phase >= PHASES {
                return self.result().map(IdStep::Done);
            }
        }
        Ok(IdStep::Command(ValveCommand::new([u; LEGS])?))
    }

    /// The identification from both directions' points.
    fn result(&self) -> Result<ValveIdentification, ValveIdError> {
        let kq = self.datasheet.params().valve.flow_gain_m3_s_per_sqrt_pa;
        let mut id = ValveIdentification {
            flow_gain_extend: [0.0; LEGS],
            flow_gain_retract: [0.0; LEGS],
            flow_gain_extend_sigma: [0.0; LEGS],
            flow_gain_retract_sigma: [0.0; LEGS],
            null_offset_v: [0.0; LEGS],
            deadband_v: [0.0; LEGS],
        };
        for leg in 0..LEGS {
            let (ke, se, u0e) = self.ext[leg].line().ok_or(ValveIdError::NoMotion {
                leg,
                direction: "extending",
            })?;
            let (kr, sr, u0r) = self.ret[leg].line().ok_or(ValveIdError::NoMotion {
                leg,
                direction: "retracting",
            })?;
            id.flow_gain_extend[leg] = ke * kq;
            id.flow_gain_extend_sigma[leg] = se * kq;
            id.flow_gain_retract[leg] = kr * kq;
            id.flow_gain_retract_sigma[leg] = sr * kq;
            id.null_offset_v[leg] = 0.5 * (u0e + u0r);
            id.deadband_v[leg] = u0e - u0r;
        }
        Ok(id)
    }
}

/// Trips when a leg's length `len` left its start `l0` by more than
/// `limit_m`.
fn check_excursion(len: &[f64; LEGS], l0: &[f64; LEGS], limit_m: f64) -> Result<(), ValveIdError> {
    for leg in 0..LEGS {
        let excursion_m = (len[leg] - l0[leg]).abs();
        if excursion_m > limit_m {
            return Err(ValveIdError::Excursion {
                leg,
                excursion_m,
                limit_m,
            });
        }
    }
    Ok(())
}

/// The step at command `u`: each leg's fitted speed through the datasheet
/// model as one point (command, model command, its sigma) of its
/// direction, the first two steps a direction sees.
fn add_step_points(
    side: &mut DirectionPoints,
    sums: &[LineSums; LEGS],
    u: f64,
    datasheet: &NominalActuator,
) -> Result<(), ValveIdError> {
    for leg in 0..LEGS {
        let (v, sv, l, f) = sums[leg].fit().ok_or(ValveIdError::Settings(
            "too few samples in a step to fit a speed",
        ))?;
        let m = datasheet.velocity_feedforward_v(l, v, f);
        let p = &mut side[leg];
        if p.n < 2 {
            p.u[p.n] = u;
            p.m[p.n] = m;
            p.sigma[p.n] = if v != 0.0 { (m * sv / v).abs() } else { 0.0 };
            p.n += 1;
        }
    }
    Ok(())
}
