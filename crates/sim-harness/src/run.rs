//! One controller against the simulated plant in closed loop: a scenario,
//! raw or shaped, or any reference; the run's logged periods with the
//! plant's truth, and its [`Metrics`] (the figures of `run-metrics`).
//!
//! The loop is the run's [`Driver`]: the rig's supervised runner
//! (`rig_loop::runner::run_from_reference`, with `rig.toml` `[supervisor]`:
//! a limit breached here trips as on the rig), or the plain loop
//! (`afc::control_loop::run`), the paper comparison's unsupervised driver.
//! For a run that trips nothing the two give the same rows, to the bit.

use std::path::Path;
use std::time::Instant;

use afc::{
    ControlOutput, ControllerKind, Estimate, LoopSettings, Observer, ReferenceSample, Scenario,
    ScenarioKind, Setup,
};
use anyhow::{Context, Result};
use hal_sim::SimRig;
use hal_traits::Tick;
use rig_config::SupervisorLimits;
use rig_loop::runner::{CycleRecord, Ending, LoopParts, Phase, Source};
use rig_loop::supervisor::Supervisor;
use run_log::{Extension, Record, Truth};
use run_metrics::{
    ErrorStats, G_M_S2, HighPassAccel, LimitFraction, StepSpec, StepTracker, diff_norm_sq,
};
use serde::Serialize;
use stewart_kin::Pose;

use crate::common::Shaping;

/// One logged period of a simulated run: the run-log record with the
/// plant's truth (the one schema `cargo xtask plot` and `afc-rig` share).
pub type Row = Record<Truth>;

/// One period as a log row; its truth is filled from the plant after the run.
pub fn row(tick: &Tick, e: &Estimate, r: &ReferenceSample, o: &ControlOutput) -> Row {
    Row::from_period(tick.t_s, r, e, o, Truth::default())
}

/// Logs into a buffer reserved before the run: no allocation in the loop.
pub struct Logger<'a> {
    /// The buffer, reserved for the run's periods.
    pub rows: &'a mut Vec<Row>,
}

impl Observer for Logger<'_> {
    fn observe(&mut self, rec: &afc::Record<'_>) {
        if self.rows.len() < self.rows.capacity() {
            self.rows
                .push(row(&rec.tick, rec.estimate, rec.reference, rec.output));
        }
    }
}

/// Which loop a run went through, by name: what `--driver` takes, and what
/// the tables, each run's `summary.json` and a sweep's manifest and summary
/// write (`supervised`, `unsupervised`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum DriverKind {
    /// The plain loop of the paper comparison ([`Driver::Unsupervised`]).
    #[default]
    Unsupervised,
    /// The rig's runner ([`Driver::Supervised`]).
    Supervised,
}

impl DriverKind {
    /// Its name: `supervised` or `unsupervised`.
    pub fn name(self) -> &'static str {
        match self {
            DriverKind::Unsupervised => "unsupervised",
            DriverKind::Supervised => "supervised",
        }
    }
}

impl std::fmt::Display for DriverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which loop drives a simulated closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub enum Driver {
    /// The plain loop (`afc::control_loop::run`): no supervisor, no
    /// lifecycle; only a diverged plant or a failed controller ends the run
    /// early. The paper comparison's unsupervised driver.
    Unsupervised,
    /// The rig's supervised runner (`rig_loop::runner::run_from_reference`)
    /// with these limits (`rig.toml` `[supervisor]`): a trip ends the run
    /// (a *ramp* trip after the rig's controlled stop to park), the run not
    /// completed and its error the rig's fault text.
    Supervised(Box<SupervisorLimits>),
}

impl Driver {
    /// The supervised driver with `configs/rig.toml` `[supervisor]` (its
    /// stuck detector's deceleration checked against `shaping.toml`, as the
    /// rig binary checks it).
    pub fn supervised(configs: &Path) -> Result<Self> {
        let rig = crate::calibrate::rig_config(configs)?;
        afc_rig::app::common::check_stuck_decel(&rig, configs)?;
        Ok(Driver::Supervised(Box::new(rig.supervisor)))
    }

    /// The driver `--driver` names (`None`: the command's default,
    /// supervised when `default_supervised`), the supervised one's limits
    /// from `configs`.
    pub fn parse(
        kind: Option<DriverKind>,
        default_supervised: bool,
        configs: &Path,
    ) -> Result<Self> {
        let default = if default_supervised {
            DriverKind::Supervised
        } else {
            DriverKind::Unsupervised
        };
        match kind.unwrap_or(default) {
            DriverKind::Supervised => Self::supervised(configs),
            DriverKind::Unsupervised => Ok(Driver::Unsupervised),
        }
    }

    /// Its kind, as tables, `summary.json` and sweep manifests name it.
    pub fn kind(&self) -> DriverKind {
        match self {
            Driver::Unsupervised => DriverKind::Unsupervised,
            Driver::Supervised(_) => DriverKind::Supervised,
        }
    }
}

/// Metrics of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// Scenario name.
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// Control period, s.
    pub period_s: f64,
    /// Model error fraction.
    pub model_error: f64,
    /// Leg length error (true minus desired) RMS over legs and samples, mm.
    pub leg_error_rms_mm: f64,
    /// Its largest magnitude, mm.
    pub leg_error_max_mm: f64,
    /// Leg error as the controller measures it (calibrated LVDT minus
    /// desired) RMS, mm: what feedback can remove; the true error also holds
    /// the calibration's error.
    pub measured_leg_error_rms_mm: f64,
    /// Position error norm RMS, mm.
    pub position_error_rms_mm: f64,
    /// Position error norm max, mm.
    pub position_error_max_mm: f64,
    /// Attitude error norm RMS, mrad.
    pub attitude_error_rms_mrad: f64,
    /// Attitude error norm max, mrad.
    pub attitude_error_max_mrad: f64,
    /// Step: 10-90 % rise time, s.
    pub rise_time_s: Option<f64>,
    /// Step: 2 % settling time after the step, s.
    pub settling_time_s: Option<f64>,
    /// Step: overshoot, % of the step.
    pub overshoot_pct: Option<f64>,
    /// Valve command RMS, V.
    pub valve_rms_v: f64,
    /// Fraction of leg-samples at the +-10 V limit.
    pub saturation_fraction: f64,
    /// Smoothness: the tracked pose's acceleration above
    /// [`SMOOTHNESS_CUTOFF_HZ`] (differentiated twice, high-passed), RMS
    /// after the first [`SMOOTHNESS_SETTLE_S`], per axis x, y, z, g.
    pub accel_hf_rms_g: [f64; 3],
    /// The same of roll, pitch and yaw, rad/s^2.
    pub angular_accel_hf_rms_rad_s2: [f64; 3],
    /// The same figure of the reference pose, g: the floor the commanded
    /// motion itself puts into the band (its leakage through the filter).
    pub reference_accel_hf_rms_g: [f64; 3],
    /// Where the adaptive law evaluated its regressor (`estimated`, `desired`).
    pub regressor: String,
    /// The loop that ran it (`None` for a rig log: not written).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub driver: Option<DriverKind>,
    /// Whether the run finished (false: the loop stopped on an error).
    pub completed: bool,
    /// How the scenario meant it to end (its `expect` key).
    pub expected: afc::Expected,
    /// Whether it ended so: the command exits non-zero if any run did not.
    pub as_expected: bool,
    /// The error that stopped it.
    pub error: Option<String>,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// Where its files are.
    pub dir: String,
}

/// Result of one run (a simulated one by default; `cargo xtask plot` reads a
/// rig log into `RunData<RigChannels>`).
pub struct RunData<X = Truth> {
    /// Logged periods.
    pub rows: Vec<Record<X>>,
    /// The plant's true flow gain over the controller's nominal one, per leg.
    pub flow_gain_truth: [f64; 6],
    /// Metrics.
    pub metrics: Metrics,
}

/// Run one controller on one scenario (its raw reference) on the plain
/// loop ([`Driver::Unsupervised`]).
pub fn run_one(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    model_error: f64,
) -> Result<RunData> {
    run_one_with(
        setup,
        scenario,
        kind,
        model_error,
        None,
        &Driver::Unsupervised,
    )
}

/// [`run_one`] on `driver`, the reference shaped by `shaping` when given
/// (the scenario as a `motion::MotionSource` through `afc::ShapedSource`).
pub fn run_one_with(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    model_error: f64,
    shaping: Option<&Shaping>,
    driver: &Driver,
) -> Result<RunData> {
    let start = Instant::now();
    let period = scenario.period_s;
    let error = setup.model_error(Some(model_error));
    let mut reference = setup.reference(scenario)?;
    let (q0, _, _) = reference
        .pose_at(0.0)
        .map_err(|e| anyhow::anyhow!("scenario `{}`: {e}", scenario.name))?;
    let pose0 = Pose::from_vector(&q0);
    let mut sim = SimRig::from_config_dir(&setup.dir, Some(&pose0))
        .with_context(|| format!("building the simulated plant from {}", setup.dir.display()))?;
    sim.set_period_s(period)
        .with_context(|| format!("control period {period} s"))?;
    let mut flow_gain_truth = sim.config().hydraulics_per_leg.flow_gain_scale;
    for r in &mut flow_gain_truth {
        *r /= error.flow_gain_factor();
    }
    let run = Run {
        setup,
        scenario,
        kind,
        error: &error,
        driver,
    };
    let mut data = match shaping {
        None => run.on(sim, &mut reference)?,
        Some(sh) => run.on(sim, &mut sh.shape(reference, period, &q0)?)?,
    };
    data.flow_gain_truth = flow_gain_truth;
    data.metrics.model_error = model_error;
    data.metrics.wall_s = start.elapsed().as_secs_f64();
    Ok(data)
}

/// Run one controller on one scenario against a plant built by the caller
/// (`sim`, at the scenario's period, resting at its start pose) with the
/// controller's knowledge off by `error` and `reference` from
/// [`Setup::reference`], on `driver`. `flow_gain_truth` of the result is
/// left at 1 and `metrics.model_error` at `error.fraction`.
pub fn run_on(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    error: &afc::ModelError,
    sim: SimRig,
    mut reference: afc::ReferenceGenerator,
    driver: &Driver,
) -> Result<RunData> {
    run_reference(setup, scenario, kind, error, sim, &mut reference, driver)
}

/// [`run_on`] with any [`afc::Reference`] (a scenario raw or shaped, a
/// trajectory file through `afc::ShapedSource`): `scenario` gives the name,
/// the period and the number of periods, and the step metrics when it is a
/// step. The seam other tasks (acceptance, cueing) reuse.
pub fn run_reference<F: afc::Reference>(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    error: &afc::ModelError,
    sim: SimRig,
    reference: &mut F,
    driver: &Driver,
) -> Result<RunData> {
    let run = Run {
        setup,
        scenario,
        kind,
        error,
        driver,
    };
    run.on(sim, reference)
}

/// One run's inputs besides the plant and the reference.
struct Run<'a> {
    setup: &'a Setup,
    scenario: &'a Scenario,
    kind: ControllerKind,
    error: &'a afc::ModelError,
    driver: &'a Driver,
}

/// The controller, the estimator and the loop settings of a run.
type Loop = (afc::AnyController, afc::StateEstimator, LoopSettings);

impl Run<'_> {
    /// The run on `sim` following `reference`: rows with the plant's truth,
    /// metrics, how it ended.
    fn on<F: afc::Reference>(&self, sim: SimRig, reference: &mut F) -> Result<RunData> {
        let start = Instant::now();
        let (scenario, period) = (self.scenario, self.scenario.period_s);
        let periods = scenario.periods();
        let mut rig = sim;
        rig.record_truth(periods as usize);
        let parts: Loop = (
            self.setup.controller(self.kind, period, self.error)?,
            self.setup.estimator(period)?,
            self.setup.loop_settings_for(self.kind, periods),
        );
        let mut rows = Vec::with_capacity(periods as usize);
        let ended = match self.driver {
            Driver::Unsupervised => plain(&mut rig, parts, reference, &mut rows),
            Driver::Supervised(limits) => {
                self.supervised(limits, &mut rig, parts, reference, &mut rows)
            }
        };
        // One truth a tick from the run's first reading on, as one row a period.
        for (r, t) in rows.iter_mut().zip(rig.truth()) {
            r.ext = Truth {
                pose: t.pose,
                leg_length_m: t.leg_length_m,
            };
        }
        let completed = ended.is_ok();
        let mut metrics = metrics(&rows, scenario, self.kind, self.error.fraction);
        metrics.completed = completed;
        metrics.as_expected = scenario.expect.met_by(completed);
        metrics.error = ended.err();
        metrics.driver = Some(self.driver.kind());
        metrics.wall_s = start.elapsed().as_secs_f64();
        Ok(RunData {
            rows,
            flow_gain_truth: [1.0; 6],
            metrics,
        })
    }

    /// The supervised run ([`Driver::Supervised`]): the rig's lifecycle and
    /// runner from `rig_loop::runner::run_from_reference`, the supervisor
    /// on `limits` at the scenario's period (with the supply-loss residual
    /// on the nominal hydraulics when the force comes from the Hall
    /// channel, as `afc-rig run`'s); the scenario's periods kept as rows.
    /// A trip's text is the rig's.
    fn supervised<F: afc::Reference>(
        &self,
        limits: &SupervisorLimits,
        rig: &mut SimRig,
        (mut controller, mut estimator, settings): Loop,
        reference: &mut F,
        rows: &mut Vec<Row>,
    ) -> Result<(), String> {
        let period = self.scenario.period_s;
        let mut supervisor = Supervisor::new(limits.clone(), period);
        if settings.force_source == afc::ForceSource::Hall {
            supervisor = supervisor.with_hydraulics(self.setup.hydraulics);
        }
        let mut parts = LoopParts {
            controller: &mut controller,
            estimator: &mut estimator,
            source: Source::Scripted {
                reference,
                // Not used: the run starts at the reference, no approach.
                first_pose: None,
            },
            calibration: &self.setup.calibration,
            geometry: *self.setup.geometry(),
            supervisor: &mut supervisor,
            force_source: settings.force_source,
            areas_m2: settings.areas_m2,
            stop_request: None,
            log_failed: None,
        };
        let inactive = inactive(rig)?;
        let mut keep = |rec: &CycleRecord| {
            if rec.phase == Phase::Scenario && rows.len() < rows.capacity() {
                let r = &rec.reading;
                rows.push(row(&r.tick, &r.estimate, &rec.reference, &rec.output));
            }
        };
        let periods = self.scenario.periods();
        let (_, report) =
            rig_loop::runner::run_from_reference(inactive, &mut parts, periods, &mut keep);
        match report.ending {
            Ending::Completed => Ok(()),
            Ending::Faulted { .. } => Err(afc_rig::app::run::describe_ending(&report)),
        }
    }
}

/// The plain loop's run ([`Driver::Unsupervised`]) on `rig`, each period a
/// row. A diverged plant shows in the loop as a failed clock: the error
/// says what diverged.
fn plain<F: afc::Reference>(
    rig: &mut SimRig,
    (mut controller, mut estimator, settings): Loop,
    reference: &mut F,
    rows: &mut Vec<Row>,
) -> Result<(), String> {
    let mut obs = Logger { rows };
    let result = afc::control_loop::run(
        rig,
        &mut controller,
        &mut estimator,
        reference,
        &settings,
        &mut obs,
    );
    match (result, rig.last_plant_error()) {
        (Ok(_), _) => Ok(()),
        (Err(e), Some(p)) => Err(format!("{p} (the loop saw: {e})")),
        (Err(e), None) => Err(e.to_string()),
    }
}

/// The simulated plant through the lifecycle to `Inactive` (outputs made
/// safe; the calibration is the setup's own, nothing to check against).
fn inactive(rig: &mut SimRig) -> Result<rig_loop::states::Inactive<&mut SimRig>, String> {
    let configured = rig_loop::states::Configured::new(rig)
        .map_err(|(_, e)| format!("making the outputs safe at start: {e}"))?;
    configured
        .start_calibration()
        .and_then(|c| c.accept())
        .map_err(|f| format!("fault before the run: {}", f.reason()))
}

/// Smoothness: the cut-off of the acceleration figure, Hz.
pub const SMOOTHNESS_CUTOFF_HZ: f64 = 5.0;
/// Smoothness: the start of a run not counted (the start transient from
/// rest and the filter's own), s.
pub const SMOOTHNESS_SETTLE_S: f64 = 1.0;

/// Six [`HighPassAccel`]s, one per pose axis, at the smoothness settings;
/// `None` when the period puts the cut-off at or beyond Nyquist.
fn accel_filters(period_s: f64) -> Option<[HighPassAccel; 6]> {
    let h = HighPassAccel::new(period_s, SMOOTHNESS_CUTOFF_HZ, SMOOTHNESS_SETTLE_S)?;
    Some([h; 6])
}

/// The RMS of `f`'s translations in g and of its rotations in rad/s^2
/// (NaN without filters).
fn accel_rms(f: &Option<[HighPassAccel; 6]>) -> ([f64; 3], [f64; 3]) {
    match f {
        Some(f) => (
            core::array::from_fn(|k| f[k].rms() / G_M_S2),
            core::array::from_fn(|k| f[k + 3].rms()),
        ),
        None => ([f64::NAN; 3], [f64::NAN; 3]),
    }
}

/// The step of a step scenario, on the axis that steps most: what the rise,
/// settling and overshoot columns are measured on.
fn step_of(scenario: &Scenario) -> Option<(usize, StepSpec)> {
    let (ScenarioKind::Step, afc::Trajectory::Step { from, to, at_s }) =
        (scenario.kind, scenario.trajectory)
    else {
        return None;
    };
    let axis = (0..6)
        .max_by(|&a, &b| (to[a] - from[a]).abs().total_cmp(&(to[b] - from[b]).abs()))
        .unwrap_or(2);
    Some((axis, StepSpec::new(from[axis], to[axis], at_s)))
}

/// Compute the metrics of a run (the figures from `run-metrics`) on its
/// tracked pose and legs: the plant's truth in a simulation, the estimate
/// and the measured legs in a rig log.
pub fn metrics<X: Extension>(
    rows: &[Record<X>],
    scenario: &Scenario,
    kind: ControllerKind,
    model_error: f64,
) -> Metrics {
    let [mut leg, mut meas, mut pos, mut att] = [ErrorStats::new(); 4];
    let (mut valve, mut sat) = (
        ErrorStats::new(),
        LimitFraction::new(hal_traits::VALVE_LIMIT_V),
    );
    let step = step_of(scenario);
    let mut tracker = step.and_then(|(_, s)| StepTracker::new(s));
    let (mut acc, mut acc_ref) = (
        accel_filters(scenario.period_s),
        accel_filters(scenario.period_s),
    );
    for r in rows {
        let (q, l) = (r.tracked_pose(), r.tracked_legs());
        for (i, li) in l.iter().enumerate() {
            leg.push(li - r.leg_ref_m[i]);
            meas.push(r.leg_meas_m[i] - r.leg_ref_m[i]);
            valve.push(r.valve_v[i]);
            sat.push(r.valve_requested_v[i]);
        }
        pos.push_norm_sq(diff_norm_sq(&q[..3], &r.reference[..3]));
        att.push_norm_sq(diff_norm_sq(&q[3..], &r.reference[3..]));
        if let (Some(t), Some((axis, _))) = (tracker.as_mut(), step) {
            t.push(r.t_s, q[axis]);
        }
        for (f, x) in acc.iter_mut().flatten().zip(q) {
            f.push(*x);
        }
        for (f, x) in acc_ref.iter_mut().flatten().zip(&r.reference) {
            f.push(*x);
        }
    }
    let step = tracker.map(|t| t.response()).unwrap_or_default();
    let (accel_hf_rms_g, angular_accel_hf_rms_rad_s2) = accel_rms(&acc);
    Metrics {
        scenario: scenario.name.clone(),
        controller: kind.name().into(),
        period_s: scenario.period_s,
        model_error,
        leg_error_rms_mm: leg.rms() * 1e3,
        leg_error_max_mm: leg.max() * 1e3,
        measured_leg_error_rms_mm: meas.rms() * 1e3,
        position_error_rms_mm: pos.rms() * 1e3,
        position_error_max_mm: pos.max() * 1e3,
        attitude_error_rms_mrad: att.rms() * 1e3,
        attitude_error_max_mrad: att.max() * 1e3,
        rise_time_s: step.rise_time_s,
        settling_time_s: step.settling_time_s,
        overshoot_pct: step.overshoot_pct,
        valve_rms_v: valve.rms(),
        saturation_fraction: sat.fraction(),
        accel_hf_rms_g,
        angular_accel_hf_rms_rad_s2,
        reference_accel_hf_rms_g: accel_rms(&acc_ref).0,
        regressor: String::new(),
        driver: None,
        completed: true,
        expected: scenario.expect,
        as_expected: scenario.expect.met_by(true),
        error: None,
        wall_s: 0.0,
        dir: String::new(),
    }
}

#[cfg(test)]
mod smoothness_tests {
    use super::*;
    use std::path::Path;

    fn road(controller: Option<&str>) -> Metrics {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut setup = Setup::load(&configs).unwrap();
        if let Some(c) = controller {
            setup.settings = afc::ControllerSettings::load(configs.join(c)).unwrap();
        }
        let s = Scenario::load(configs.join("scenarios/road-like.toml")).unwrap();
        run_one(&setup, &s, ControllerKind::Afc, 0.2)
            .unwrap()
            .metrics
    }

    /// The shipped AFC's 13.8 Hz ringing shows in the smoothness figure on
    /// road-like motion (above 0.08 g in surge and sway), and a quarter of
    /// the Slotine-Li damping (`configs/smooth/`) takes it below a third,
    /// with the measured tracking within 2 %. The commanded motion itself
    /// puts under 2 mg into the band.
    #[test]
    fn a_quarter_kd_removes_the_afc_ringing_on_road_like_motion() {
        let (shipped, smooth) = (road(None), road(Some("smooth/controller.toml")));
        for axis in 0..2 {
            let (a, b) = (shipped.accel_hf_rms_g[axis], smooth.accel_hf_rms_g[axis]);
            assert!(a > 0.08 && b < a / 3.0, "axis {axis}: {a} g -> {b} g");
        }
        assert!(shipped.reference_accel_hf_rms_g.iter().all(|g| *g < 2e-3));
        let (e0, e1) = (
            shipped.measured_leg_error_rms_mm,
            smooth.measured_leg_error_rms_mm,
        );
        assert!((e1 / e0 - 1.0).abs() < 0.02, "{e0} mm -> {e1} mm");
    }
}

#[cfg(test)]
pub(crate) mod driver_tests {
    use super::*;
    use std::path::PathBuf;

    fn configs() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    fn scenario(name: &str) -> Scenario {
        Scenario::load(configs().join(format!("scenarios/{name}.toml"))).unwrap()
    }

    /// Every number of two runs' rows, bit for bit: the plant's true leg
    /// lengths and pose, the estimate, the reference, the commands.
    pub(crate) fn assert_same_rows(a: &RunData, b: &RunData) {
        assert_eq!(a.rows.len(), b.rows.len());
        let bits = |r: &Row| -> Vec<u64> {
            let mut v: Vec<f64> = vec![r.t_s];
            v.extend(r.ext.leg_length_m);
            v.extend(r.ext.pose);
            v.extend(r.leg_ref_m);
            v.extend(r.leg_meas_m);
            v.extend(r.estimate);
            v.extend(r.force_n);
            v.extend(r.theta);
            v.extend(r.reference);
            v.extend(r.valve_v);
            v.extend(r.valve_requested_v);
            v.iter().map(|x| x.to_bits()).collect()
        };
        for (k, (x, y)) in a.rows.iter().zip(&b.rows).enumerate() {
            assert_eq!(bits(x), bits(y), "row {k}");
        }
    }

    /// The shipped AFC on paper-sine trips nothing, and the rig's
    /// supervised runner (started at the reference) gives the plain loop's
    /// rows to the bit: the same one reading a period, reference sample and
    /// command. Its metrics are the same numbers.
    #[test]
    fn the_supervised_runner_gives_the_plain_loops_rows_on_paper_sine() {
        let setup = Setup::load(configs()).unwrap();
        let s = scenario("paper-sine");
        let supervised = Driver::supervised(&configs()).unwrap();
        let run = |d: &Driver| run_one_with(&setup, &s, ControllerKind::Afc, 0.2, None, d).unwrap();
        let (a, b) = (run(&Driver::Unsupervised), run(&supervised));
        assert!(
            a.metrics.completed && b.metrics.completed,
            "{:?}",
            b.metrics.error
        );
        assert_eq!(a.rows.len() as u64, s.periods());
        assert_same_rows(&a, &b);
        assert_eq!(
            a.metrics.leg_error_rms_mm.to_bits(),
            b.metrics.leg_error_rms_mm.to_bits()
        );
        // Each run's `summary.json` names its loop.
        let named = |d: &RunData| serde_json::to_value(&d.metrics).unwrap()["driver"].clone();
        assert_eq!(
            (named(&a), named(&b)),
            ("unsupervised".into(), "supervised".into())
        );
    }

    /// A trip ends a supervised run where the plain loop goes on: the
    /// paper's raw step (0.5 m at once) breaches the following-error limit
    /// of `rig.toml` `[supervisor]` in its first period after the step; the
    /// run is not completed, its error the rig's fault text, and its rows
    /// stop before the plain loop's (which are the same up to there).
    #[test]
    fn the_raw_step_trips_the_following_error_limit_on_the_supervised_runner() {
        let setup = Setup::load(configs()).unwrap();
        let s = scenario("paper-step");
        let supervised = Driver::supervised(&configs()).unwrap();
        let run = |d: &Driver| run_one_with(&setup, &s, ControllerKind::Afc, 0.2, None, d).unwrap();
        let (a, b) = (run(&Driver::Unsupervised), run(&supervised));
        assert!(a.metrics.completed);
        assert!(!b.metrics.completed && !b.metrics.as_expected);
        let err = b.metrics.error.clone().unwrap_or_default();
        assert!(err.contains("following error"), "{err}");
        assert!(b.rows.len() < a.rows.len() && !b.rows.is_empty());
        let at_s = match s.trajectory {
            afc::Trajectory::Step { at_s, .. } => at_s,
            _ => unreachable!(),
        };
        let last = b.rows.last().unwrap().t_s;
        assert!(last < at_s + 0.1, "kept up to {last} s, step at {at_s} s");
        let head = RunData {
            rows: a.rows[..b.rows.len()].to_vec(),
            ..a
        };
        assert_same_rows(&head, &b);
    }
}
