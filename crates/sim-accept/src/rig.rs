//! The simulated rig an acceptance test runs on, as `afc-rig accept` runs
//! one on a rig: the options of `cargo xtask accept` ([`AcceptArgs`]), the
//! setup, `rig.toml` at the period, the runner's options, the plant that
//! records its truth at 1 kHz ([`TRUTH_DT_S`]) and the truth's trace; what
//! the tests of [`crate::accept`], the OMCT ([`crate::omct`]) and the
//! cueing runs ([`crate::cueing`]) share.

use std::path::{Path, PathBuf};

use afc::{ControllerKind, Setup};
use afc_rig::app::accept::Sample;
use afc_rig::app::common::{Prepared, RunOptions};
use afc_rig::app::run::describe_ending;
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use hal_sim::SimRig;
use hal_traits::TimeBase;
use motion_accept::input::Input;
use rig_loop::runner::RunReport;
use stewart_kin::Vector6;

use sim_harness::common::pseudo_scenario;

pub use motion_accept::Trace;

/// The truth's sampling period, s (a whole number of plant steps).
pub const TRUTH_DT_S: f64 = 1e-3;
/// The report's note on how the simulation runs the tests.
pub(crate) const SIM_NOTE: &str = "Each test ran through the rig's supervised runner (afc-rig accept's path: \
    rig.toml [supervisor] limits, settle, approach to home, the test, park) on a fresh simulated \
    rig; the transport delay's step through the shaper of configs/shaping.toml, the other tests' \
    exact input checked against the workspace each period. The figures are the plant's truth \
    sampled at 1 kHz, not the LVDTs (docs/acceptance.md).";
/// Options of `cargo xtask accept`.
#[derive(Args, Debug, Clone)]
pub struct AcceptArgs {
    /// Controller: afc, adaptive, pid (or any of `cargo xtask sim`'s), or all three.
    #[arg(long, default_value = "all")]
    pub controller: String,
    /// Control period, s (default: controller.toml's scenarios' 0.01 s).
    #[arg(long, default_value_t = 0.01)]
    pub period: f64,
    /// Model error fraction (default: controller.toml's).
    #[arg(long)]
    pub model_error: Option<f64>,
    /// Config directory.
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "target/accept")]
    pub out: PathBuf,
    /// The tests to run, comma-separated: sweeps, sweep-AXIS, turnaround,
    /// balance, repeatability, delay (default: all of them), or omct (the
    /// objective motion cueing test of the whole cueing chain, run alone).
    #[arg(long)]
    pub tests: Option<String>,
    /// With `--tests omct`: the OMCT tests to run, comma-separated numbers
    /// 1-10 (default all).
    #[arg(long, value_name = "LIST")]
    pub omct_tests: Option<String>,
    /// With `--tests omct`: the OMCT frequencies to run, rad/s,
    /// comma-separated, each one of the OMCT's twelve (default all).
    #[arg(long, value_name = "LIST")]
    pub omct_freqs: Option<String>,
    /// Skip the plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Also write each test's time series (1 kHz truth) as
    /// `<out>/<controller>/<test>.csv` (about 0.2 MB per simulated second;
    /// with `--tests omct` each run's as `omct-<channel>-<w>.csv`).
    #[arg(long)]
    pub traces: bool,
    /// Controller config instead of `<configs>/controller.toml` (e.g. the
    /// users' setting, `configs/tuned/controller.toml`).
    #[arg(long, value_name = "FILE")]
    pub controller_config: Option<PathBuf>,
    /// Calibration instead of `<configs>/calibration.toml` (e.g.
    /// `configs/tuned/calibration.toml`).
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
}

/// Settling with the valves off before each test, s (`afc-rig run`'s default).
const SETTLE_S: f64 = 0.5;
/// Room kept in the truth's recording for the approach to home, s.
const APPROACH_ROOM_S: f64 = 30.0;

/// What the rig's runner needs of the simulated rig: the setup, `rig.toml`
/// at `--period` with its `[supervisor]` limits, the calibration's rest
/// pose where the simulated plant rests (at home).
pub(crate) fn prepared(setup: Setup, configs: &Path, period_s: f64) -> Result<Prepared> {
    let mut rig = sim_harness::host::rig_at_period(configs, period_s)?;
    let home = setup.geometry().home().to_vector();
    sim_harness::host::supervised_plant(&setup, &mut rig, &home, period_s)?;
    let scenario = pseudo_scenario("accept".into(), "acceptance test".into(), period_s, 0.0);
    Ok(Prepared {
        setup,
        scenario,
        rig,
        motion: None,
        host: None,
    })
}

/// The runner's options of a simulated test: no log files, the settling,
/// the model error `me`.
pub(crate) fn run_options(configs: &Path, kind: ControllerKind, me: f64) -> RunOptions {
    RunOptions {
        configs: configs.to_path_buf(),
        rig: configs.join("rig.toml"),
        scenario: "accept".into(),
        controller: kind,
        log: None,
        mcap: None,
        park_at_end: true,
        settle_s: SETTLE_S,
        duration_s: None,
        stop_request: None,
        model_error_fraction: Some(me),
        motion: None,
        host: None,
        arm: false,
    }
}

/// A fresh simulated plant at rest at home with the rig's heartbeat
/// watchdog, recording its truth (the motion at 1 kHz, the legs each
/// period) for `horizon_s` of plant time.
pub(crate) fn recording_plant(p: &Prepared, period_s: f64, horizon_s: f64) -> Result<SimRig> {
    let every = (period_s / TRUTH_DT_S).round();
    if every < 1.0 || (every * TRUTH_DT_S - period_s).abs() > 1e-12 {
        bail!(
            "--period {period_s}: must be a whole number of {TRUTH_DT_S} s (the truth's sampling)"
        );
    }
    let home = p.setup.geometry().home().to_vector();
    let mut sim = sim_harness::common::plant_at(&p.setup, &home, period_s)?;
    sim.set_watchdog_timeout_s(p.rig.gpio.watchdog_timeout_s);
    sim.record_motion(TRUTH_DT_S, (horizon_s / TRUTH_DT_S).ceil() as usize)
        .context("the truth's sampling period")?;
    sim.record_truth((horizon_s / period_s).ceil() as usize + 1);
    Ok(sim)
}

/// The plant's time of plant-time horizon to record for a test of
/// `duration_s`: the settling, the test, the park and room for the approach.
pub(crate) fn horizon_s(p: &Prepared, duration_s: f64) -> f64 {
    SETTLE_S + duration_s + p.rig.supervisor.park_timeout_s + APPROACH_ROOM_S
}

/// Why a supervised run did not complete: the runner's fault text and the
/// plant's valve enable and commands at the end (its truth).
pub(crate) fn stopped(report: &RunReport, sim: &SimRig) -> anyhow::Error {
    let dac_v = sim.dac_v().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    anyhow!(
        "the run stopped: {}; plant at the end: valve enable {}, valve commands at most {dac_v:.3} V",
        describe_ending(report),
        if sim.valves_enabled() { "on" } else { "off" }
    )
}

/// The trace of a run from the plant's truth: the motion at 1 kHz from the
/// start of the runner's periods `s` for `duration_s` (with the shaped
/// reference of the period each sample falls in, and the test's `input` as
/// the command, else that reference), the legs' errors each period.
pub(crate) fn truth_trace(
    sim: &SimRig,
    s: &[Sample],
    (duration_s, input): (f64, Option<&Input>),
    home: &Vector6,
) -> Result<Trace> {
    let first = s
        .first()
        .context("the run recorded no period of the test")?;
    let t0 = first.tick as f64 * sim.period_s() - first.t_s;
    let all = sim.motion_truth();
    let k0 = all
        .iter()
        .position(|m| m.t_s >= t0 - 0.25 * TRUTH_DT_S)
        .context("the truth's recording ended before the test")?;
    let n = (duration_s / TRUTH_DT_S).ceil() as usize;
    let motion = all.get(k0..k0 + n).with_context(|| {
        format!(
            "the truth's recording holds {} of the test's {n} samples",
            all.len() - k0
        )
    })?;
    let off = |v: &Vector6| -> [f64; 6] { core::array::from_fn(|k| v[k] - home[k]) };
    let mut tr = Trace {
        dt_s: TRUTH_DT_S,
        ..Trace::default()
    };
    let mut j = 0;
    for (k, m) in motion.iter().enumerate() {
        let t = k as f64 * TRUTH_DT_S;
        while j + 1 < s.len() && s[j + 1].t_s <= t + 1e-9 {
            j += 1;
        }
        let shaped = off(&s[j].reference);
        let (q, _, qdd) = input.map_or((shaped, [0.0; 6], [0.0; 6]), |i| i.at(t));
        let a = m.twist_rate;
        tr.t_s.push(t);
        tr.cmd.push(q);
        tr.cmd_acc.push(qdd);
        tr.shaped.push(shaped);
        tr.meas.push(core::array::from_fn(|i| m.pose[i] - home[i]));
        tr.acc.push([a[0], a[1], a[2]]);
        tr.omega.push(m.angular_velocity_rad_s);
        tr.omega_dot.push([a[3], a[4], a[5]]);
    }
    let end = n as f64 * TRUTH_DT_S - 1e-9;
    for r in s.iter().take_while(|r| r.t_s < end) {
        let truth = sim
            .truth_at(r.tick)
            .with_context(|| format!("no truth kept at tick {}", r.tick))?;
        tr.leg_t_s.push(r.t_s);
        tr.leg_err.push(core::array::from_fn(|i| {
            truth.leg_length_m[i] - r.reference_legs_m[i]
        }));
    }
    Ok(tr)
}

/// The controllers `--controller` names.
pub(crate) fn kinds(name: &str) -> Result<Vec<ControllerKind>> {
    Ok(match name {
        "all" => vec![
            ControllerKind::Afc,
            ControllerKind::Adaptive,
            ControllerKind::Pid,
        ],
        n => vec![ControllerKind::from_name(n).with_context(|| {
            let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
            format!("--controller `{n}`: expected {} or all", names.join(", "))
        })?],
    })
}

/// The setup of `--configs`, with `--controller-config` and `--calibration`
/// in place of its own files when given.
pub(crate) fn load_setup(args: &AcceptArgs) -> Result<Setup> {
    let mut setup = Setup::load(&args.configs)
        .with_context(|| format!("loading the configs in {}", args.configs.display()))?;
    sim_harness::scenarios::override_files(
        &mut setup,
        args.controller_config.as_deref(),
        args.calibration.as_deref(),
    )?;
    Ok(setup)
}
