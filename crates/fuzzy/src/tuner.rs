//! The paper's fuzzy tuner (Section 5, Definition 1, Tables 1-3) with the
//! windowed inputs (8)-(10), for one leg ([`Tuner`]) or six ([`SixLegTuner`]).
//!
//! The tuner's system is a [`FuzzySystem`] like any other (the paper's 45
//! rules from `configs/fuzzy_tuner.toml`, or a `.fis` / `.fll` file, either
//! type). A system of the paper's shape runs through its compiled dense grid
//! ([`TunerCore::uses_grid`]); any other through [`FuzzySystem::evaluate`].

use num_traits::Float;

use crate::compiled::Grid;
use crate::error::{FuzzyError, TunerQuantity};
use crate::system::{Consequent, FuzzySystem, Workspace};

/// Number of legs of the platform.
pub const LEGS: usize = 6;

/// Largest window length `n` of (8)-(10) that the fixed ring buffer holds.
pub const MAX_WINDOW_SAMPLES: usize = 64;

/// Names the tuner requires of its system's inputs, in the order
/// position (8), velocity (9), torque (10).
pub const TUNER_INPUT_NAMES: [&str; 3] = ["position_error", "velocity_error", "torque_error"];

/// The tuner's numeric settings (the `[tuner]` table of `configs/fuzzy_tuner.toml`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TunerSettings {
    /// `n` of (8)-(10): the number of samples averaged, `1..=MAX_WINDOW_SAMPLES`.
    pub window_samples: usize,
    /// Position error that maps to 1 on the normalised universe, m.
    pub position_scale_m: f64,
    /// Velocity error that maps to 1 on the normalised universe, m/s.
    pub velocity_scale_m_per_s: f64,
    /// Torque (leg force) error magnitude that maps to 1, N.
    pub torque_scale_n: f64,
}

impl TunerSettings {
    /// Checks the window length and that every scale is finite and positive.
    pub fn validate(&self) -> Result<(), FuzzyError> {
        if !(1..=MAX_WINDOW_SAMPLES).contains(&self.window_samples) {
            return Err(FuzzyError::InvalidTunerSettings {
                reason: "window_samples must be in 1..=64",
            });
        }
        let scales = [
            self.position_scale_m,
            self.velocity_scale_m_per_s,
            self.torque_scale_n,
        ];
        if !scales.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(FuzzyError::InvalidTunerSettings {
                reason: "every normalisation scale must be finite and > 0",
            });
        }
        Ok(())
    }
}

/// The mean over the last `n` samples of the three errors, (8)-(10), in a
/// fixed-size ring buffer (no heap).
///
/// The sum is kept incrementally (one add and one subtract per push) and
/// recomputed exactly from the buffer each time the ring wraps, so rounding
/// drift cannot accumulate beyond one window.
#[derive(Clone, Debug)]
pub struct ErrorWindow {
    samples: [[f64; 3]; MAX_WINDOW_SAMPLES],
    n: usize,
    len: usize,
    head: usize,
    sum: [f64; 3],
    /// `1 / len` (0 while empty), updated when `len` changes, so a mean is
    /// three multiplications.
    inv_len: f64,
}

impl ErrorWindow {
    /// An empty window of `n` samples (`1..=MAX_WINDOW_SAMPLES`).
    pub fn new(n: usize) -> Result<Self, FuzzyError> {
        if !(1..=MAX_WINDOW_SAMPLES).contains(&n) {
            return Err(FuzzyError::InvalidTunerSettings {
                reason: "window_samples must be in 1..=64",
            });
        }
        Ok(ErrorWindow {
            samples: [[0.0; 3]; MAX_WINDOW_SAMPLES],
            n,
            len: 0,
            head: 0,
            sum: [0.0; 3],
            inv_len: 0.0,
        })
    }

    /// The window length `n`.
    pub fn capacity(&self) -> usize {
        self.n
    }

    /// Samples held so far (`<= n`).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no sample has been pushed since creation or [`ErrorWindow::clear`].
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
        self.sum = [0.0; 3];
        self.inv_len = 0.0;
    }

    /// Pushes `[e_pos, e_vel, e_torque]`, dropping the oldest sample once full.
    /// A sample with a NaN or infinite entry is refused and nothing is stored.
    pub fn push(&mut self, sample: [f64; 3]) -> Result<(), FuzzyError> {
        const QUANTITIES: [TunerQuantity; 3] = [
            TunerQuantity::Position,
            TunerQuantity::Velocity,
            TunerQuantity::Torque,
        ];
        for (value, quantity) in sample.iter().zip(QUANTITIES) {
            if !value.is_finite() {
                return Err(FuzzyError::NonFiniteSample {
                    leg_number: 1,
                    quantity,
                    value: *value,
                });
            }
        }
        self.push_finite(sample);
        Ok(())
    }

    /// [`ErrorWindow::push`] for a sample already checked finite.
    #[inline]
    fn push_finite(&mut self, sample: [f64; 3]) {
        let n = self.n;
        let Some(slot) = self.samples.get_mut(self.head) else {
            // Unreachable by construction (head < n <= capacity); stay defined.
            self.clear();
            return;
        };
        if self.len == n {
            for (s, old) in self.sum.iter_mut().zip(slot.iter()) {
                *s -= *old;
            }
        } else {
            self.len += 1;
            self.inv_len = 1.0 / self.len as f64;
        }
        *slot = sample;
        for (s, new) in self.sum.iter_mut().zip(sample.iter()) {
            *s += *new;
        }
        self.head += 1;
        if self.head >= n {
            self.head = 0;
            // Exact re-summation once per revolution bounds the drift.
            let mut sum = [0.0; 3];
            for s in self.samples.iter().take(self.len) {
                for (acc, v) in sum.iter_mut().zip(s.iter()) {
                    *acc += *v;
                }
            }
            self.sum = sum;
        }
    }

    /// The means `[e_q, e_qdot, e_tau]` of (8)-(10) over the samples held (all
    /// `n` once full), or `None` before the first sample.
    pub fn mean(&self) -> Option<[f64; 3]> {
        if self.len == 0 {
            return None;
        }
        let inv = self.inv_len;
        Some([self.sum[0] * inv, self.sum[1] * inv, self.sum[2] * inv])
    }
}

/// The shared, read-only part of a tuner: the system, its compiled grid
/// when it has the paper's shape, the settings and where each of the three
/// quantities enters the system.
#[derive(Clone, Debug)]
pub struct TunerCore {
    system: FuzzySystem,
    grid: Option<Grid>,
    settings: TunerSettings,
    /// `slot[k]`: system input index of quantity k (position, velocity, torque).
    slot: [usize; 3],
    /// Reciprocal scales, 1/m, s/m, 1/N.
    inv_scale: [f64; 3],
}

impl TunerCore {
    /// Checks that `system` has the tuner's shape: inputs named
    /// [`TUNER_INPUT_NAMES`] (any order), exactly one output whose default
    /// lies in `[0, 1]` and whose terms are constants in `[0, 1]`
    /// (Takagi-Sugeno) or sets on a range inside `[0, 1]` (Mamdani).
    pub fn new(system: FuzzySystem, settings: TunerSettings) -> Result<Self, FuzzyError> {
        settings.validate()?;
        let shape = |reason| Err(FuzzyError::InvalidTunerSettings { reason });
        if system.inputs().len() != 3 {
            return shape(
                "the tuner system needs exactly three inputs: position_error, velocity_error, torque_error",
            );
        }
        let mut slot = [0usize; 3];
        for (s, name) in slot.iter_mut().zip(TUNER_INPUT_NAMES) {
            let Some(i) = system.inputs().iter().position(|v| v.name == name) else {
                return shape(
                    "the tuner system needs inputs named position_error, velocity_error, torque_error",
                );
            };
            *s = i;
        }
        let [output] = system.outputs() else {
            return shape("the tuner system needs exactly one output");
        };
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        let terms_ok = output.terms.iter().all(|(_, t)| match t {
            Consequent::Constant(v) => unit(*v),
            Consequent::Set(_) => unit(output.range.0) && unit(output.range.1),
            Consequent::Linear(..) | Consequent::Function(..) => false,
        });
        if !terms_ok || !unit(output.default) {
            return shape(
                "the tuner output's terms must be constants (singletons) in [0, 1] or fuzzy sets on a range inside [0, 1], and its default in [0, 1]",
            );
        }
        Ok(TunerCore {
            grid: Grid::new(&system),
            system,
            settings,
            slot,
            inv_scale: [
                1.0 / settings.position_scale_m,
                1.0 / settings.velocity_scale_m_per_s,
                1.0 / settings.torque_scale_n,
            ],
        })
    }

    /// The fuzzy system.
    pub fn system(&self) -> &FuzzySystem {
        &self.system
    }

    /// Whether evaluation runs the compiled dense grid (the paper's shape:
    /// three inputs, product, constant outputs, trapezoid / triangle terms,
    /// every rule on all three inputs) rather than the general evaluator.
    pub fn uses_grid(&self) -> bool {
        self.grid.is_some()
    }

    /// Scratch storage for the general evaluator (make once per tuner).
    pub fn workspace(&self) -> Workspace {
        self.system.workspace()
    }

    /// The settings.
    pub fn settings(&self) -> &TunerSettings {
        &self.settings
    }

    /// The system's output for normalised inputs `x` in the system's input
    /// order (what [`TunerCore::evaluate_mean`] computes after normalising).
    #[inline]
    pub fn evaluate(&self, x: &[f64; 3], ws: &mut Workspace) -> Result<f64, FuzzyError> {
        if let Some(grid) = &self.grid {
            return grid.evaluate(x).map_err(|_| FuzzyError::Evaluation {
                reason: "a tuner input is NaN",
            });
        }
        let mut out = [0.0];
        self.system
            .evaluate(x, &mut out, ws)
            .map_err(|_| FuzzyError::Evaluation {
                reason: "the tuner system refused its inputs",
            })?;
        Ok(out[0])
    }

    /// The normalised engine inputs for windowed means `[e_q, e_qdot, e_tau]`:
    /// `[e_q / s_q, e_qdot / s_qdot, |e_tau| / s_tau]`, in that order.
    #[inline]
    pub fn normalise(&self, mean: [f64; 3]) -> [f64; 3] {
        [
            mean[0] * self.inv_scale[0],
            mean[1] * self.inv_scale[1],
            Float::abs(mean[2]) * self.inv_scale[2],
        ]
    }

    /// `F in [0, 1]` for windowed means `[e_q, e_qdot, e_tau]` (Definition 1).
    #[inline]
    pub fn evaluate_mean(
        &self,
        mean: [f64; 3],
        leg_number: usize,
        ws: &mut Workspace,
    ) -> Result<f64, FuzzyError> {
        const QUANTITIES: [TunerQuantity; 3] = [
            TunerQuantity::Position,
            TunerQuantity::Velocity,
            TunerQuantity::Torque,
        ];
        for (m, quantity) in mean.iter().zip(QUANTITIES) {
            if !m.is_finite() {
                return Err(FuzzyError::NonFiniteMean {
                    leg_number,
                    quantity,
                });
            }
        }
        let normalised = self.normalise(mean);
        let mut x = [0.0; 3];
        for (value, &slot) in normalised.iter().zip(self.slot.iter()) {
            if let Some(xi) = x.get_mut(slot) {
                *xi = *value;
            }
        }
        let f = self.evaluate(&x, ws)?;
        // Singletons or sets in [0, 1] defuzzify into [0, 1]; the clamp only
        // removes rounding at the last ulp and guards the contract.
        Ok(f.clamp(0.0, 1.0))
    }
}

/// The fuzzy tuner of one leg: window (8)-(10) plus the 45-rule system.
///
/// ```
/// use fuzzy_interchange::TunerToml; // the TOML reader (std)
/// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/fuzzy_tuner.toml");
/// let mut tuner = fuzzy::Tuner::from_toml_file(path).unwrap();
/// tuner.push(0.002, -0.01, 150.0).unwrap(); // e_pos m, e_vel m/s, e_torque N
/// let f = tuner.output().unwrap();
/// assert!((0.0..=1.0).contains(&f));
/// ```
#[derive(Clone, Debug)]
pub struct Tuner {
    core: TunerCore,
    window: ErrorWindow,
    ws: Workspace,
}

impl Tuner {
    /// A tuner from a validated system and settings.
    pub fn new(system: FuzzySystem, settings: TunerSettings) -> Result<Self, FuzzyError> {
        let core = TunerCore::new(system, settings)?;
        let window = ErrorWindow::new(settings.window_samples)?;
        let ws = core.workspace();
        Ok(Tuner { core, window, ws })
    }

    /// The shared part (engine, settings).
    pub fn core(&self) -> &TunerCore {
        &self.core
    }

    /// The window.
    pub fn window(&self) -> &ErrorWindow {
        &self.window
    }

    /// Pushes one control sample: position error `e_pos_m` and velocity error
    /// `e_vel_m_per_s` (desired minus actual, (8)-(9)) and torque error
    /// `e_torque_n` (measured minus desired, (10)). Non-finite samples are
    /// refused and not stored.
    pub fn push(
        &mut self,
        e_pos_m: f64,
        e_vel_m_per_s: f64,
        e_torque_n: f64,
    ) -> Result<(), FuzzyError> {
        self.window.push([e_pos_m, e_vel_m_per_s, e_torque_n])
    }

    /// `F in [0, 1]` for the current window.
    pub fn output(&mut self) -> Result<f64, FuzzyError> {
        let mean = self
            .window
            .mean()
            .ok_or(FuzzyError::EmptyWindow { leg_number: 1 })?;
        self.core.evaluate_mean(mean, 1, &mut self.ws)
    }

    /// The normalised inputs `[e_q / s_q, e_qdot / s_qdot, |e_tau| / s_tau]` the
    /// system sees now (before clamping to the ranges), for logging.
    pub fn normalised_inputs(&self) -> Option<[f64; 3]> {
        self.window.mean().map(|m| self.core.normalise(m))
    }

    /// Forgets every sample.
    pub fn reset(&mut self) {
        self.window.clear();
    }
}

/// Six per-leg tuners sharing one system: six windows, one engine.
#[derive(Clone, Debug)]
pub struct SixLegTuner {
    core: TunerCore,
    windows: [ErrorWindow; LEGS],
    ws: Workspace,
}

impl SixLegTuner {
    /// Six tuners from one validated system and settings.
    pub fn new(system: FuzzySystem, settings: TunerSettings) -> Result<Self, FuzzyError> {
        let core = TunerCore::new(system, settings)?;
        let window = ErrorWindow::new(settings.window_samples)?;
        Ok(SixLegTuner {
            ws: core.workspace(),
            core,
            windows: [
                window.clone(),
                window.clone(),
                window.clone(),
                window.clone(),
                window.clone(),
                window,
            ],
        })
    }

    /// The shared part (engine, settings).
    pub fn core(&self) -> &TunerCore {
        &self.core
    }

    /// The window of leg `leg` (0-based).
    pub fn window(&self, leg: usize) -> Result<&ErrorWindow, FuzzyError> {
        self.windows
            .get(leg)
            .ok_or(FuzzyError::UnknownLeg { index: leg })
    }

    /// Pushes one sample for leg `leg` (0-based); see [`Tuner::push`].
    pub fn push(
        &mut self,
        leg: usize,
        e_pos_m: f64,
        e_vel_m_per_s: f64,
        e_torque_n: f64,
    ) -> Result<(), FuzzyError> {
        let window = self
            .windows
            .get_mut(leg)
            .ok_or(FuzzyError::UnknownLeg { index: leg })?;
        window
            .push([e_pos_m, e_vel_m_per_s, e_torque_n])
            .map_err(|e| with_leg(e, leg + 1))
    }

    /// Pushes one sample for every leg. All-or-nothing: if any value is not
    /// finite, no window changes and the error names the first bad leg.
    pub fn push_all(
        &mut self,
        e_pos_m: &[f64; LEGS],
        e_vel_m_per_s: &[f64; LEGS],
        e_torque_n: &[f64; LEGS],
    ) -> Result<(), FuzzyError> {
        for leg in 0..LEGS {
            let sample = [e_pos_m[leg], e_vel_m_per_s[leg], e_torque_n[leg]];
            let quantities = [
                TunerQuantity::Position,
                TunerQuantity::Velocity,
                TunerQuantity::Torque,
            ];
            for (value, quantity) in sample.iter().zip(quantities) {
                if !value.is_finite() {
                    return Err(FuzzyError::NonFiniteSample {
                        leg_number: leg + 1,
                        quantity,
                        value: *value,
                    });
                }
            }
        }
        for (((window, &p), &v), &t) in self
            .windows
            .iter_mut()
            .zip(e_pos_m)
            .zip(e_vel_m_per_s)
            .zip(e_torque_n)
        {
            window.push_finite([p, v, t]);
        }
        Ok(())
    }

    /// `F_i in [0, 1]` of leg `leg` (0-based).
    pub fn output(&mut self, leg: usize) -> Result<f64, FuzzyError> {
        let window = self
            .windows
            .get(leg)
            .ok_or(FuzzyError::UnknownLeg { index: leg })?;
        let mean = window.mean().ok_or(FuzzyError::EmptyWindow {
            leg_number: leg + 1,
        })?;
        self.core.evaluate_mean(mean, leg + 1, &mut self.ws)
    }

    /// `F_i in [0, 1]` of all six legs.
    pub fn outputs(&mut self) -> Result<[f64; LEGS], FuzzyError> {
        let mut f = [0.0; LEGS];
        for (leg, fi) in f.iter_mut().enumerate() {
            *fi = self.output(leg)?;
        }
        Ok(f)
    }

    /// Forgets every sample of every leg.
    pub fn reset(&mut self) {
        for w in &mut self.windows {
            w.clear();
        }
    }
}

fn with_leg(e: FuzzyError, leg_number: usize) -> FuzzyError {
    match e {
        FuzzyError::NonFiniteSample {
            quantity, value, ..
        } => FuzzyError::NonFiniteSample {
            leg_number,
            quantity,
            value,
        },
        other => other,
    }
}
