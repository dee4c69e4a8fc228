//! Building the controllers from the config directory (feature `std`): the
//! same sensors, the same nominal model and the same gains for all three.

use std::path::{Path, PathBuf};

use fuzzy::SixLegTuner;
use fuzzy_interchange::TunerToml;
use hydraulic_model::ActuatorParams;
use stewart_kin::{Geometry, ParamVector, PlatformConfig};

use crate::actuator::NominalActuator;
use crate::backstepping::Backstepping;
use crate::calibration::Calibration;
use crate::config::ConfigError;
use crate::control_loop::LoopSettings;
use crate::controllers::{AdaptiveFuzzy, Controller, Pid};
use crate::estimator::StateEstimator;
use crate::scenario::Scenario;
use crate::settings::{ControllerSettings, ModelError, ValveModel};
use crate::trajectory::ReferenceGenerator;
use crate::types::{ControlError, ControlOutput, ControllerKind, Estimate, ReferenceSample};
use crate::valve_id::ValveScales;

/// Why the controllers could not be built from the configs.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// `controller.toml`, `calibration.toml`, a scenario, `geometry.toml` or
    /// `hydraulics.toml` (all report through `config-diag`).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// `fuzzy_tuner.toml`.
    #[error(transparent)]
    Fuzzy(#[from] fuzzy_interchange::ConfigError),
    /// A gain or filter setting the controllers refuse.
    #[error("configs/controller.toml: {0}")]
    Adaptive(#[from] adaptive::AdaptiveError),
    /// An estimator setting (velocity filter, forward kinematics) refused.
    #[error("configs/controller.toml [estimator]: {0}")]
    Estimator(#[from] crate::estimator::EstimatorError),
    /// `valve_model = "identified"` but the calibration has no `[valve]`.
    #[error(
        "controller.toml [actuator] valve_model = \"identified\", but the calibration file has no [valve] section: run `cargo xtask tune identify` (simulation) or the rig's valve identification first, or set valve_model = \"datasheet\""
    )]
    NoValveIdentification,
}

/// Everything the controllers are built from.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The config directory.
    pub dir: PathBuf,
    /// `geometry.toml`: geometry, nominal payload, gravity.
    pub platform: PlatformConfig,
    /// `hydraulics.toml` (the datasheet the controller's nominal copy starts from).
    pub hydraulics: ActuatorParams,
    /// `controller.toml`.
    pub settings: ControllerSettings,
    /// `calibration.toml`.
    pub calibration: Calibration,
    /// `fuzzy_tuner.toml`.
    pub tuner: SixLegTuner,
}

/// One of the three controllers, without boxing.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum AnyController {
    /// AFC or adaptive.
    AdaptiveFuzzy(AdaptiveFuzzy),
    /// PID.
    Pid(Pid),
    /// Backstepping (needs chamber pressures).
    Backstepping(Backstepping),
}

impl Controller for AnyController {
    fn kind(&self) -> ControllerKind {
        match self {
            AnyController::AdaptiveFuzzy(c) => c.kind(),
            AnyController::Pid(c) => c.kind(),
            AnyController::Backstepping(c) => c.kind(),
        }
    }
    fn reset(&mut self) {
        match self {
            AnyController::AdaptiveFuzzy(c) => c.reset(),
            AnyController::Pid(c) => c.reset(),
            AnyController::Backstepping(c) => c.reset(),
        }
    }
    fn step(
        &mut self,
        e: &Estimate,
        r: &ReferenceSample,
        o: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        match self {
            AnyController::AdaptiveFuzzy(c) => c.step(e, r, o),
            AnyController::Pid(c) => c.step(e, r, o),
            AnyController::Backstepping(c) => c.step(e, r, o),
        }
    }
}

impl Setup {
    /// Load `geometry.toml`, `hydraulics.toml`, `controller.toml`,
    /// `calibration.toml` and `fuzzy_tuner.toml` from `dir`.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self, SetupError> {
        let dir = dir.as_ref();
        Ok(Self {
            dir: dir.to_path_buf(),
            platform: PlatformConfig::load(dir.join("geometry.toml"))?,
            hydraulics: hydraulic_model::load_params(dir.join("hydraulics.toml"))?,
            settings: ControllerSettings::load(dir.join("controller.toml"))?,
            calibration: Calibration::load(dir.join("calibration.toml"))?,
            tuner: SixLegTuner::from_toml_file(dir.join("fuzzy_tuner.toml"))?,
        })
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.platform.geometry
    }

    /// The model error in force for `scenario` (its fraction if it gives one).
    pub fn model_error(&self, scenario_fraction: Option<f64>) -> ModelError {
        match scenario_fraction {
            Some(f) => self.settings.model_error.with_fraction(f),
            None => self.settings.model_error,
        }
    }

    /// The controller's nominal leg: the datasheet with bulk modulus and flow
    /// gain off by the model error.
    pub fn nominal_actuator(&self, error: &ModelError) -> NominalActuator {
        let mut p = self.hydraulics;
        p.oil.bulk_modulus_pa *= error.bulk_modulus_factor();
        p.valve.flow_gain_m3_s_per_sqrt_pa *= error.flow_gain_factor();
        NominalActuator::new(p, self.geometry().stroke().min_length_m)
    }

    /// With `valve_model = "identified"`: each leg's identified flow gain
    /// relative to [`Setup::nominal_actuator`]'s (which carries the model
    /// error's flow-gain factor; the identification replaces that belief).
    /// `None` for the datasheet model.
    pub fn valve_scales(&self, error: &ModelError) -> Result<Option<ValveScales>, SetupError> {
        match self.settings.actuator.valve_model {
            ValveModel::Datasheet => Ok(None),
            ValveModel::Identified => {
                let id = self
                    .calibration
                    .valve
                    .as_ref()
                    .ok_or(SetupError::NoValveIdentification)?;
                let kq = self
                    .nominal_actuator(error)
                    .params()
                    .valve
                    .flow_gain_m3_s_per_sqrt_pa;
                Ok(Some(ValveScales::new(id, kq)))
            }
        }
    }

    /// The controller's initial inertial estimate: the nominal payload off by
    /// the model error.
    pub fn initial_theta(&self, error: &ModelError) -> ParamVector {
        self.platform.payload.theta * error.inertial_factor()
    }

    /// Build controller `kind` at `period_s` with `error`.
    pub fn controller(
        &self,
        kind: ControllerKind,
        period_s: f64,
        error: &ModelError,
    ) -> Result<AnyController, SetupError> {
        let s = &self.settings;
        let nominal = self.nominal_actuator(error);
        let theta0 = self.initial_theta(error);
        let g = self.platform.gravity_m_s2;
        let scales = self.valve_scales(error)?;
        let c = match kind {
            ControllerKind::Adaptive => AnyController::AdaptiveFuzzy(AdaptiveFuzzy::adaptive(
                &s.adaptive,
                theta0,
                g,
                nominal,
                s.actuator.for_adaptive_baseline(),
                period_s,
            )?),
            ControllerKind::Afc | ControllerKind::AfcGain => {
                let afc = AdaptiveFuzzy::afc(
                    &s.adaptive,
                    theta0,
                    g,
                    nominal,
                    s.actuator,
                    self.tuner.clone(),
                    s.fuzzy,
                    period_s,
                )?;
                AnyController::AdaptiveFuzzy(match kind {
                    ControllerKind::AfcGain => afc.with_gain_reading(s.fuzzy_gain),
                    _ => afc,
                })
            }
            ControllerKind::Pid => AnyController::Pid(Pid::new(s.pid, nominal, period_s)),
            ControllerKind::Backstepping => AnyController::Backstepping(Backstepping::new(
                &s.adaptive,
                theta0,
                g,
                nominal,
                s.backstepping,
                period_s,
            )?),
        };
        Ok(match (c, scales) {
            (c, None) => c,
            (AnyController::AdaptiveFuzzy(c), Some(v)) => {
                AnyController::AdaptiveFuzzy(c.with_valve_scales(v))
            }
            (AnyController::Pid(c), Some(v)) => AnyController::Pid(c.with_valve_scales(v)),
            (AnyController::Backstepping(c), Some(v)) => {
                AnyController::Backstepping(c.with_valve_scales(v))
            }
        })
    }

    /// The state estimator at `period_s`.
    pub fn estimator(&self, period_s: f64) -> Result<StateEstimator, SetupError> {
        Ok(StateEstimator::new(
            *self.geometry(),
            self.settings.estimator,
            period_s,
        )?)
    }

    /// The reference generator of `scenario`, checked against the workspace
    /// over its whole duration (refused with the time and the leg).
    pub fn reference(&self, scenario: &Scenario) -> Result<ReferenceGenerator, ScenarioRefused> {
        let fk = self.settings.estimator.fk_options();
        let mut r = ReferenceGenerator::new(scenario.trajectory, *self.geometry(), fk);
        r.check_workspace(scenario.duration_s, scenario.period_s)
            .map_err(|e| ScenarioRefused {
                scenario: scenario.name.clone(),
                reason: e.to_string(),
            })?;
        Ok(r)
    }

    /// The loop settings for `periods` periods.
    pub fn loop_settings(&self, periods: u64) -> LoopSettings {
        let c = &self.hydraulics.cylinder;
        LoopSettings {
            lvdt: self.calibration.lvdt,
            hall: self.calibration.hall,
            force_source: self.settings.force_source,
            areas_m2: (c.cap_area_m2, c.annulus_area_m2),
            periods,
        }
    }
}

impl Setup {
    /// The loop settings for `periods` periods of controller `kind`: as
    /// [`Setup::loop_settings`], with the force source `kind` runs on
    /// ([`ControllerKind::force_source`]: the pressures for a controller that
    /// needs them, which makes the loop read them).
    pub fn loop_settings_for(&self, kind: ControllerKind, periods: u64) -> LoopSettings {
        let mut s = self.loop_settings(periods);
        s.force_source = kind.force_source(s.force_source);
        s
    }
}

/// A scenario refused before it runs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scenario `{scenario}` refused: {reason}")]
pub struct ScenarioRefused {
    /// The scenario's name.
    pub scenario: String,
    /// Why (for a workspace violation: the time and the leg).
    pub reason: String,
}
