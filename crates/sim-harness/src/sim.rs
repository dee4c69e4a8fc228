//! `cargo xtask sim`: the paper's controller comparison in simulation.
//!
//! With no arguments: every controller on `paper-sine` and `paper-step` with the
//! model error of `configs/controller.toml` (20 %) at the scenarios' 0.01 s
//! period; one summary table, and per run a CSV time series and a
//! `summary.json` under `target/sim/` (plus the comparison plots).

use std::path::{Path, PathBuf};
use std::time::Instant;

use adaptive::RegressorSource;
use afc::{
    ControlOutput, ControllerKind, Estimate, Observer, ReferenceSample, Scenario, ScenarioKind,
    Setup,
};
use anyhow::{Context, Result, bail};
use clap::Args;
use config_diag::Q;
use config_diag::common::{DurationS, PeriodS};
use hal_sim::SimRig;
use hal_traits::{HalError, LEGS, LegSensors, Tick, TimeBase, ValveCommand, ValveOutputs};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use run_log::{CsvLog, Extension, McapLog, Meta, Record, Truth};
use run_metrics::{
    ErrorStats, G_M_S2, HighPassAccel, LimitFraction, StepSpec, StepTracker, diff_norm_sq,
};
use serde::Serialize;
use stewart_kin::{Pose, Vector6};

use crate::plot;

/// Options of `cargo xtask sim`.
#[derive(Args, Debug, Clone)]
pub struct SimArgs {
    /// Scenario name (in configs/scenarios/) or file; repeatable. Default: paper-sine and paper-step.
    #[arg(long = "scenario", value_name = "NAME|FILE")]
    pub scenarios: Vec<String>,
    /// Controller: afc, adaptive, pid, afc-gain, backstepping or all.
    #[arg(long, default_value = "all")]
    pub controller: String,
    /// Control period, s (overrides the scenario's; must be a whole number of plant steps).
    #[arg(long)]
    pub period: Option<f64>,
    /// Model error fraction (overrides the scenario and controller.toml).
    #[arg(long)]
    pub model_error: Option<f64>,
    /// Output directory (default target/sim/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Config directory.
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
    /// Print the summary as JSON on standard output, nothing else there.
    #[arg(long)]
    pub json: bool,
    /// Skip the plots (faster).
    #[arg(long)]
    pub no_plots: bool,
    /// Where the adaptive law evaluates its regressor (overrides
    /// `[adaptive] regressor` of controller.toml): `estimated` (the paper's
    /// (14)) or `desired` (Sadegh-Horowitz, no noise-driven parameter drift).
    #[arg(long, value_name = "estimated|desired")]
    pub regressor: Option<String>,
    /// Estimate each leg's valve flow gain online in afc and adaptive (the
    /// variant of `[actuator.flow_gain_adaptation]`, with its settings from
    /// controller.toml, or memory 2 s, 0.01 m/s, bounds [0.5, 2] if absent).
    #[arg(long)]
    pub flow_gain_adaptation: bool,
    /// Simulated duration, s (overrides the scenario's; e.g. 600 or 3600
    /// for the long runs of docs/results.md). With --host: the wall time
    /// after which the runner makes an operator stop (default 600 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Do not write the per-run timeseries.csv (long runs: about 2.5 MB per
    /// simulated minute and controller).
    #[arg(long)]
    pub no_timeseries: bool,
    /// Also write each run as `run.mcap` beside its CSV (the same records on
    /// typed JSON-schema channels: open it in Foxglove, File > Open local
    /// file; uncompressed, about 1.5 times the CSV's size).
    #[arg(long)]
    pub mcap: bool,
    /// Controller config to use instead of `<configs>/controller.toml` (e.g.
    /// the users' setting, `configs/tuned/controller.toml`).
    #[arg(long, value_name = "FILE")]
    pub controller_config: Option<PathBuf>,
    /// Calibration file to use instead of `<configs>/calibration.toml` (e.g.
    /// `configs/tuned/calibration.toml`, with the identified valves).
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Play a trajectory file (e.g. configs/motion/ship-seaway.csv) instead of
    /// scenarios: the whole file checked first, then every sample through the
    /// workspace check and the shaper (configs/shaping.toml).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["scenarios", "host"])]
    pub motion: Option<PathBuf>,
    /// Play the controller side of the host protocol (docs/host-protocol.md)
    /// on ADDR (default: configs/host.toml `udp.bind`) with one controller
    /// (default afc), in real time, through the rig's supervised runner
    /// (configs/rig.toml `[supervisor]`), until the host parks (exit 0) or a
    /// fault ends the run (exit 2) or --duration (default 600 s) passes
    /// (exit 1).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "", conflicts_with = "scenarios")]
    pub host: Option<String>,
    /// With --host: arm the platform locally from the start (the simulator's
    /// stand-in for the rig's arm input). Without it the host's engage is
    /// refused and reported in the status (`not_armed`).
    #[arg(long, requires = "host")]
    pub arm: bool,
    /// With --host: the pre-shared key file instead of configs/host.toml
    /// `auth.key_file` (32 raw bytes, mode 600).
    #[arg(
        long,
        value_name = "FILE",
        requires = "host",
        conflicts_with = "unauthenticated"
    )]
    pub key: Option<PathBuf>,
    /// With --host: the unauthenticated development mode (no key; loopback
    /// only) instead of configs/host.toml `[auth]`.
    #[arg(long, requires = "host")]
    pub unauthenticated: bool,
    /// Shape the scenarios' references (jerk-limited, configs/shaping.toml)
    /// instead of running the paper's raw references.
    #[arg(long)]
    pub shape: bool,
    /// Calibrate the LVDTs first: run the procedure of `afc-rig calibrate`
    /// (rig.toml `[calibration]`) on the simulated plant, references from its
    /// true leg lengths, and compare the controllers on the calibration it
    /// gives instead of calibration.toml's.
    #[arg(long)]
    pub calibrate: bool,
    /// Cue a vehicle recording (CSV of specific force and body rates, e.g.
    /// `configs/cueing/car-braking-lane-change.csv`) through the classical
    /// washout (`configs/washout.toml`), the workspace check and the shaper,
    /// and compare what the platform delivers at the pilot's head.
    #[arg(long, value_name = "FILE")]
    pub cueing: Option<PathBuf>,
    /// With --cueing: the washout parameters instead of
    /// `<configs>/washout.toml` (e.g. `configs/washout/car.toml`).
    #[arg(long, value_name = "FILE", requires = "cueing")]
    pub washout: Option<PathBuf>,
}

/// One logged period of a simulated run: the run-log record with the
/// plant's truth (the one schema `cargo xtask plot` and `afc-rig` share).
pub type Row = Record<Truth>;

/// The rig wrapped so that the plant's truth is sampled with each sensor read.
pub(crate) struct TruthRig {
    inner: SimRig,
    /// Plant pose and true leg lengths at each sensor read (reserved up front).
    truths: Vec<([f64; 6], [f64; LEGS])>,
    /// Multiplier on every valve command on its way to the plant (1: none):
    /// the loop-gain multiplier of the stability margin (`tuning::margin`).
    loop_gain: f64,
}

impl TruthRig {
    /// `sim` whose truth is kept for `periods` sensor reads.
    pub(crate) fn new(sim: SimRig, periods: usize) -> Self {
        Self {
            inner: sim,
            truths: Vec::with_capacity(periods),
            loop_gain: 1.0,
        }
    }
}

impl LegSensors for TruthRig {
    fn capabilities(&self) -> hal_traits::Capabilities {
        self.inner.capabilities()
    }
    fn read_supply_pressures_pa(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.inner.read_supply_pressures_pa(out)
    }
    fn read_lvdt_v(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        if self.truths.len() < self.truths.capacity() {
            let p = self.inner.plant();
            self.truths
                .push((a6(&p.pose().to_vector()), p.legs().lengths_m));
        }
        self.inner.read_lvdt_v(out)
    }
    fn read_hall_a(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.inner.read_hall_a(out)
    }
    fn read_chamber_pressures_pa(&mut self, out: &mut [(f64, f64); LEGS]) -> Result<(), HalError> {
        self.inner.read_chamber_pressures_pa(out)
    }
}
impl ValveOutputs for TruthRig {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        if self.loop_gain == 1.0 {
            return self.inner.write_valves(cmd);
        }
        let scaled = ValveCommand::new(cmd.volts().map(|v| v * self.loop_gain))?;
        self.inner.write_valves(&scaled)
    }
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.inner.set_valve_enable(enabled)
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.inner.heartbeat()
    }
}
impl TimeBase for TruthRig {
    fn period_s(&self) -> f64 {
        self.inner.period_s()
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        self.inner.wait_next_period()
    }
}

/// `--duration` checked as every config's duration is (finite, positive,
/// plausible), s.
pub fn duration_arg(d: f64) -> anyhow::Result<f64> {
    Ok(Q::<DurationS>::new(d)
        .map_err(|e| anyhow::anyhow!("--duration: {e}"))?
        .get())
}

fn a6(v: &Vector6) -> [f64; 6] {
    [v[0], v[1], v[2], v[3], v[4], v[5]]
}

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

/// Run one controller on one scenario (its raw reference).
pub fn run_one(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    model_error: f64,
) -> Result<RunData> {
    run_one_with(setup, scenario, kind, model_error, None)
}

/// [`run_one`], the reference shaped by `shaping` when given (the scenario
/// as a `motion::MotionSource` through `afc::ShapedSource`).
pub fn run_one_with(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    model_error: f64,
    shaping: Option<&crate::motion::Shaping>,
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
    let mut data = match shaping {
        None => run_on(setup, scenario, kind, &error, sim, reference)?,
        Some(sh) => {
            let mut shaped = sh.shape(reference, period, &q0)?;
            run_reference(setup, scenario, kind, &error, sim, &mut shaped)?
        }
    };
    data.flow_gain_truth = flow_gain_truth;
    data.metrics.model_error = model_error;
    data.metrics.wall_s = start.elapsed().as_secs_f64();
    Ok(data)
}

/// Run one controller on one scenario against a plant built by the caller
/// (`sim`, at the scenario's period, resting at its start pose) with the
/// controller's knowledge off by `error` and `reference` from
/// [`Setup::reference`]. `flow_gain_truth` of the result is left at 1 and
/// `metrics.model_error` at `error.fraction`.
pub fn run_on(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    error: &afc::ModelError,
    sim: SimRig,
    mut reference: afc::ReferenceGenerator,
) -> Result<RunData> {
    run_reference(setup, scenario, kind, error, sim, &mut reference)
}

/// [`run_on`] with any [`afc::Reference`] (a scenario raw or shaped, a
/// trajectory file through `afc::ShapedSource`): `scenario` gives the name,
/// the period and the number of periods, and the step metrics when it is a
/// step. The seam other tasks (acceptance, cueing) reuse.
pub fn run_reference<F: afc::Reference + ?Sized>(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    error: &afc::ModelError,
    sim: SimRig,
    reference: &mut F,
) -> Result<RunData> {
    run_reference_at_gain(setup, scenario, kind, error, sim, reference, 1.0)
}

/// [`run_reference`] with every valve command multiplied by `loop_gain` on
/// its way to the plant (the controller does not know): the loop-gain
/// multiplier of the stability margin (`tuning::margin`).
pub fn run_reference_at_gain<F: afc::Reference + ?Sized>(
    setup: &Setup,
    scenario: &Scenario,
    kind: ControllerKind,
    error: &afc::ModelError,
    sim: SimRig,
    reference: &mut F,
    loop_gain: f64,
) -> Result<RunData> {
    let start = Instant::now();
    let period = scenario.period_s;
    let model_error = error.fraction;
    let flow_gain_truth = [1.0; 6];
    let periods = scenario.periods();
    let mut rig = TruthRig::new(sim, periods as usize);
    rig.loop_gain = loop_gain;
    let mut controller = setup.controller(kind, period, error)?;
    let mut estimator = setup.estimator(period)?;
    let settings = setup.loop_settings_for(kind, periods);
    let mut rows = Vec::with_capacity(periods as usize);
    let result = {
        let mut obs = Logger { rows: &mut rows };
        afc::control_loop::run(
            &mut rig,
            &mut controller,
            &mut estimator,
            reference,
            &settings,
            &mut obs,
        )
    };
    for (r, (q, l)) in rows.iter_mut().zip(rig.truths.iter()) {
        r.ext = Truth {
            pose: *q,
            leg_length_m: *l,
        };
    }
    // A diverged plant shows in the loop as a failed clock: say what diverged.
    let (completed, err) = match (result, rig.inner.last_plant_error()) {
        (Ok(_), _) => (true, None),
        (Err(e), Some(p)) => (false, Some(format!("{p} (the loop saw: {e})"))),
        (Err(e), None) => (false, Some(e.to_string())),
    };
    let mut metrics = metrics(&rows, scenario, kind, model_error);
    metrics.completed = completed;
    metrics.as_expected = scenario.expect.met_by(completed);
    metrics.error = err;
    metrics.wall_s = start.elapsed().as_secs_f64();
    Ok(RunData {
        rows,
        flow_gain_truth,
        metrics,
    })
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
        completed: true,
        expected: scenario.expect,
        as_expected: scenario.expect.met_by(true),
        error: None,
        wall_s: 0.0,
        dir: String::new(),
    }
}

/// The run's time series, as CSV (always, unless `--no-timeseries`) and as
/// MCAP (`--mcap`), through the one run-log schema.
fn write_logs(dir: &Path, d: &RunData, meta: &Meta, csv: bool, mcap: bool) -> Result<()> {
    if csv {
        let mut w = CsvLog::create(&dir.join("timeseries.csv"), meta)?;
        for r in &d.rows {
            w.write(r)?;
        }
        w.finish()?;
    }
    if mcap {
        let mut w = McapLog::create(&dir.join("run.mcap"), meta)?;
        for r in &d.rows {
            w.write(r)?;
        }
        w.finish()?;
    }
    Ok(())
}

/// The scenario named or given as a file, and its file.
fn resolve_scenario_file(configs: &Path, s: &str) -> Result<(Scenario, PathBuf)> {
    let p = Path::new(s);
    let path = if p.exists() {
        p.to_path_buf()
    } else {
        configs.join("scenarios").join(format!("{s}.toml"))
    };
    if !path.exists() {
        bail!(
            "scenario `{s}`: no such file, and no {} (scenarios there: {})",
            path.display(),
            list_scenarios(configs).join(", ")
        );
    }
    Ok((Scenario::load(&path)?, path))
}

/// `valve_model = "identified"` needs the calibration's `[valve]` section:
/// refused before anything runs, at the calibration file's end (where the
/// section is missing) and naming the controller file's key.
fn check_valve_pair(args: &SimArgs, setup: &Setup) -> Result<()> {
    let identified = setup.settings.actuator.valve_model == afc::ValveModel::Identified;
    if !identified || setup.calibration.valve.is_some() {
        return Ok(());
    }
    let cal = args
        .calibration
        .clone()
        .unwrap_or_else(|| args.configs.join("calibration.toml"));
    let ctl = args
        .controller_config
        .clone()
        .unwrap_or_else(|| args.configs.join("controller.toml"));
    let lines = std::fs::read_to_string(&cal).map_or(1, |t| t.lines().count().max(1));
    bail!(
        "{}:{lines}: the file has no [valve] section, which {} `actuator.valve_model = \"identified\"` needs: run `cargo xtask tune identify`, give the calibration that has it (--calibration), or set valve_model = \"datasheet\"",
        cal.display(),
        ctl.display()
    )
}

/// A scenario whose reference leaves the workspace, refused at its
/// `[reference]` table (file and line: the keys to change are there).
fn refuse_reference(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let line =
        config_diag::span_of_key(&text, "reference").map(|s| config_diag::line_of(&text, s.start));
    let at = line.map_or(String::new(), |l| format!(":{l}"));
    anyhow::anyhow!("{}{at}: key `reference`: {e}", path.display())
}

fn list_scenarios(configs: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(configs.join("scenarios"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let p = e.path();
                    if p.extension()? == "toml" {
                        Some(p.file_stem()?.to_string_lossy().into_owned())
                    } else {
                        None
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// `--calibrate`: calibrate the LVDTs of the plant of `configs` (at rest at
/// the home pose) and put the result in `setup`; the line to print.
pub fn calibrate_setup(setup: &mut Setup, configs: &Path) -> Result<String> {
    let cfg = crate::calibrate::rig_config(configs)?;
    let sim = SimRig::from_config_dir(configs, None)
        .with_context(|| format!("building the simulated plant from {}", configs.display()))?;
    let plant = hal_sim::PlantConfig::load(configs.join("plant.toml"))?;
    let c = crate::calibrate::calibrate_sim(setup, &cfg, sim)?;
    let (mut da, mut db) = (0.0f64, 0.0f64);
    for i in 0..LEGS {
        let (a, b) = (
            c.calibration.lvdt.gain_m_per_v[i],
            c.calibration.lvdt.offset_m[i],
        );
        da = da.max((a / plant.lvdt.gain_m_per_v[i] - 1.0).abs());
        db = db.max((b - plant.lvdt.offset_m[i]).abs());
    }
    for l in &c.log {
        eprintln!("calibrate: {l}");
    }
    setup.calibration = c.calibration;
    Ok(format!(
        "calibrated (afc-rig calibrate on the simulated plant, rig.toml [calibration]): {:.1} s simulated in {:.2} s wall; worst leg against plant.toml [lvdt]: gain {:.3} %, offset {:.3} mm",
        c.simulated_s,
        c.wall_s,
        da * 100.0,
        db * 1e3
    ))
}

/// The command line's overrides of the loaded configs: another controller
/// config or calibration, the regressor, the flow-gain fit.
pub fn apply_overrides(args: &SimArgs, setup: &mut Setup) -> Result<()> {
    if let Some(p) = &args.controller_config {
        setup.settings = afc::ControllerSettings::load(p)
            .with_context(|| format!("loading the controller config {}", p.display()))?;
    }
    if let Some(p) = &args.calibration {
        setup.calibration = afc::Calibration::load(p)
            .with_context(|| format!("loading the calibration {}", p.display()))?;
    }
    check_valve_pair(args, setup)?;
    match args.regressor.as_deref() {
        None => {}
        Some("estimated") => setup.settings.adaptive.regressor = RegressorSource::Estimated,
        Some("desired") => {
            setup.settings.adaptive.regressor = RegressorSource::Desired {
                window: setup.settings.adaptive.regressor_window,
            }
        }
        Some(other) => bail!("--regressor `{other}`: expected estimated or desired"),
    }
    if args.flow_gain_adaptation {
        let fg = setup
            .settings
            .actuator
            .flow_gain
            .get_or_insert(afc::FlowGainSettings {
                enabled: true,
                memory_s: 2.0,
                min_speed_mps: 0.01,
                scale_bounds: (0.5, 2.0),
            });
        fg.enabled = true;
    }
    Ok(())
}

/// The scenarios named on the command line (paper-sine and paper-step by
/// default) with `--period` and `--duration` applied, each refused before
/// anything runs if its reference leaves the workspace.
pub fn load_scenarios(args: &SimArgs, setup: &Setup) -> Result<Vec<Scenario>> {
    let names = if args.scenarios.is_empty() {
        vec!["paper-sine".to_string(), "paper-step".to_string()]
    } else {
        args.scenarios.clone()
    };
    let mut scenarios = Vec::new();
    for n in &names {
        let (mut s, path) = resolve_scenario_file(&args.configs, n)?;
        if let Some(p) = args.period {
            s.period_s = Q::<PeriodS>::new(p)
                .map_err(|e| anyhow::anyhow!("--period: {e}"))?
                .get();
        }
        if let Some(d) = args.duration {
            s.duration_s = duration_arg(d)?;
        }
        // Refuse a scenario that leaves the workspace before anything runs.
        setup
            .reference(&s)
            .map_err(|e| refuse_reference(&path, e))?;
        scenarios.push(s);
    }
    Ok(scenarios)
}

/// Every scenario with every controller, in parallel, with a progress bar;
/// the runs in order and the wall time, s.
pub fn run_jobs(
    args: &SimArgs,
    setup: &Setup,
    scenarios: &[Scenario],
    kinds: &[ControllerKind],
    shaping: Option<&crate::motion::Shaping>,
    regressor: &str,
) -> (Vec<Result<RunData>>, f64) {
    let jobs: Vec<(usize, ControllerKind)> = (0..scenarios.len())
        .flat_map(|i| kinds.iter().map(move |&k| (i, k)))
        .collect();
    let bar = if args.json {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(jobs.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{spinner} [{bar:30}] {pos}/{len} runs {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let t0 = Instant::now();
    let results: Vec<Result<RunData>> = jobs
        .par_iter()
        .map(|&(i, k)| {
            let s = &scenarios[i];
            let me = args
                .model_error
                .or(s.model_error_fraction)
                .unwrap_or(setup.settings.model_error.fraction);
            let r = run_one_with(setup, s, k, me, shaping).map(|mut d| {
                d.metrics.regressor = regressor.into();
                d
            });
            bar.inc(1);
            bar.set_message(format!("{} / {}", s.name, k));
            r
        })
        .collect();
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();

    (results, wall)
}

/// Each run's logs and `summary.json` under `out/<scenario>/<controller>/`
/// (the run's metrics learn their directory).
fn write_runs(args: &SimArgs, out: &Path, runs: &mut [RunData]) -> Result<()> {
    runs.par_iter_mut()
        .map(|d| -> Result<()> {
            let dir = out.join(&d.metrics.scenario).join(&d.metrics.controller);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let meta = Meta::new(
                &d.metrics.scenario,
                &d.metrics.controller,
                d.metrics.period_s,
                &args.configs,
            );
            write_logs(&dir, d, &meta, !args.no_timeseries, args.mcap)?;
            d.metrics.dir = dir.display().to_string();
            let summary = dir.join("summary.json");
            std::fs::write(&summary, serde_json::to_string_pretty(&d.metrics)?)
                .with_context(|| format!("writing {}", summary.display()))?;
            Ok(())
        })
        .collect::<Result<()>>()?;
    Ok(())
}

/// The notes, the adaptive law in use, and the table of every run's
/// metrics, on standard output.
fn print_table(setup: &Setup, all: &[&Metrics], regressor: &str, notes: &[String]) {
    for note in notes {
        println!("{note}");
    }
    print_adaptive_law(setup, regressor);
    print_header();
    for m in all {
        print_row(m);
    }
    println!(
        "ax>5 ay>5 az>5: the platform's true acceleration above {SMOOTHNESS_CUTOFF_HZ} Hz, RMS after the first {SMOOTHNESS_SETTLE_S} s, milli-g (docs/controller.md \"Smoothness\")"
    );
}

/// The line saying which regressor the adaptive law uses.
fn print_adaptive_law(setup: &Setup, regressor: &str) {
    if regressor == "desired" {
        println!(
            "adaptive law (afc, adaptive): regressor at the reference (Sadegh-Horowitz), adapting while |e| <= {}",
            setup.settings.adaptive.regressor_window
        );
    } else {
        println!(
            "adaptive law (afc, adaptive): regressor at the estimate (the paper's (14); --regressor desired for the drift-free variant)"
        );
    }
}

/// The table's two header lines: column names, then units.
fn print_header() {
    println!(
        "{:<16} {:<12} {:>7} {:>6} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} {:>8} | {:>6} {:>6} {:>6} | {:>6} {:>6} | {:>5} {:>5} {:>5}",
        "scenario",
        "ctl",
        "T s",
        "model",
        "leg rms",
        "leg max",
        "meas rms",
        "pos rms",
        "pos max",
        "att rms",
        "att max",
        "rise",
        "settle",
        "over%",
        "u rms",
        "sat",
        "ax>5",
        "ay>5",
        "az>5"
    );
    println!(
        "{:<16} {:<12} {:>7} {:>6} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} {:>8} | {:>6} {:>6} {:>6} | {:>6} {:>6} | {:>5} {:>5} {:>5}",
        "",
        "",
        "",
        "error",
        "mm",
        "mm",
        "mm",
        "mm",
        "mm",
        "mrad",
        "mrad",
        "s",
        "s",
        "",
        "V",
        "frac",
        "mg",
        "mg",
        "mg"
    );
}

/// One run's row of the table, with how it ended when that is not as expected.
fn print_row(m: &Metrics) {
    println!(
        "{:<16} {:<12} {:>7} {:>6} | {:>8.3} {:>8.3} {:>8.3} | {:>8.3} {:>8.3} {:>8.3} {:>8.3} | {:>6} {:>6} {:>6} | {:>6.2} {:>6.3} | {:>5.1} {:>5.1} {:>5.1}{}",
        m.scenario,
        m.controller,
        m.period_s,
        m.model_error,
        m.leg_error_rms_mm,
        m.leg_error_max_mm,
        m.measured_leg_error_rms_mm,
        m.position_error_rms_mm,
        m.position_error_max_mm,
        m.attitude_error_rms_mrad,
        m.attitude_error_max_mrad,
        fmt_opt(m.rise_time_s, 3),
        fmt_opt(m.settling_time_s, 3),
        fmt_opt(m.overshoot_pct, 1),
        m.valve_rms_v,
        m.saturation_fraction,
        m.accel_hf_rms_g[0] * 1e3,
        m.accel_hf_rms_g[1] * 1e3,
        m.accel_hf_rms_g[2] * 1e3,
        match (&m.error, m.as_expected) {
            (Some(e), true) => format!("  STOPPED as expected: {e}"),
            (Some(e), false) => format!("  STOPPED: {e}"),
            (None, true) => String::new(),
            (None, false) => "  COMPLETED, but the scenario expects a stop".into(),
        }
    );
}

/// Files of each run, the plots of each scenario, the summary and the table.
pub fn finish(
    args: &SimArgs,
    setup: &Setup,
    scenarios: &[Scenario],
    mut runs: Vec<RunData>,
    wall: f64,
    regressor: &str,
    notes: &[String],
) -> Result<()> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("target/sim"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    write_runs(args, &out, &mut runs)?;
    let mut truth = [0.0; 10];
    truth.copy_from_slice(setup.platform.payload.theta.as_slice());
    let plots: Vec<PathBuf> = if args.no_plots {
        vec![]
    } else {
        let per_scenario: Vec<Vec<PathBuf>> = scenarios
            .par_iter()
            .map(|s| {
                let these: Vec<&RunData> = runs
                    .iter()
                    .filter(|r| r.metrics.scenario == s.name)
                    .collect();
                plot::plot_scenario(&out.join(&s.name), s, &these, &truth)
            })
            .collect::<Result<_>>()?;
        per_scenario.into_iter().flatten().collect()
    };
    let all: Vec<&Metrics> = runs.iter().map(|r| &r.metrics).collect();
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&all)?,
    )?;

    if args.json {
        println!("{}", serde_json::to_string_pretty(&all)?);
        return all_completed(&all);
    }
    print_table(setup, &all, regressor, notes);
    println!(
        "\n{} runs in {wall:.2} s wall. Files: {}/<scenario>/<controller>/{{timeseries.csv,summary.json{}}}, {}/summary.json",
        all.len(),
        out.display(),
        if args.mcap { ",run.mcap" } else { "" },
        out.display()
    );
    for p in plots {
        println!("plot: {}", p.display());
    }
    all_completed(&all)
}

/// `Err` naming the runs that did not end as their scenario expects (a stop,
/// unless the scenario's `expect = "stopped"` plans one): the command then
/// exits non-zero.
pub fn all_completed(all: &[&Metrics]) -> Result<()> {
    let wrong: Vec<String> = all
        .iter()
        .filter(|m| !m.as_expected)
        .map(|m| {
            let how = if m.completed { "completed" } else { "stopped" };
            format!("{} / {} {how}", m.scenario, m.controller)
        })
        .collect();
    if wrong.is_empty() {
        Ok(())
    } else {
        bail!(
            "{} of {} runs did not end as their scenario expects ({}): runs stopped before the end unless the scenario says expect = \"stopped\"; see the table or `error` in summary.json",
            wrong.len(),
            all.len(),
            wrong.join(", ")
        )
    }
}

#[cfg(test)]
mod smoothness_tests {
    use super::*;

    fn road(controller: Option<&str>) -> Metrics {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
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
