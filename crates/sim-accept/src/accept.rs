//! `cargo xtask accept`: the motion-system acceptance tests (14 CFR Part 60
//! Appendix A tests 3.a-3.f in spirit; ICAO 9625's frequency-domain test;
//! AGARD-AR-144) on the simulated platform, for afc, adaptive and pid:
//! frequency response per degree of freedom by sine dwells, turn-around bump,
//! leg balance, repeatability and transport delay. One report,
//! `target/accept/report.md` with Bode plots and `report.json`; a summary
//! table on standard output; a non-zero exit if a test could not run or a
//! criterion failed.
//!
//! Every test runs as `afc-rig accept` runs it on a rig
//! ([`afc_rig::app::accept::run_test_on`]): one run of the rig's supervised
//! runner, with the lifecycle and the supervisor of `configs/rig.toml`
//! `[supervisor]` (a limit breached here trips as on the rig, and the test
//! could not run, with the rig's fault text), settling, the approach to
//! home, the test input, and the park; each on a fresh hal-sim [`SimRig`]
//! at rest at home. The transport delay's step goes through the rig's
//! shaper (`configs/shaping.toml`: the delay includes it); the other tests
//! take the exact input ([`Shaping::Exact`], checked against the workspace
//! each period) at the simulation's envelope, so that they measure the
//! platform and its controller, not the shaper's lag. The figures
//! come from the plant's truth, which the simulated rig records at 1 kHz
//! ([`SimRig::record_motion`], a finer time base than the controller's, as
//! an accelerometer would sample), not from the LVDTs. The runs go in
//! parallel (rayon). The plan, its inputs, the analysis and the report are
//! crate `motion-accept`'s; definitions and results: `docs/acceptance.md`.

use std::path::PathBuf;
use std::time::Instant;

use afc::{ControllerKind, Setup};
use afc_rig::app::accept::{Sample, Shaping, run_test_on};
use afc_rig::app::common::{Prepared, RunOptions};
use afc_rig::app::run::describe_ending;
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use hal_sim::SimRig;
use hal_traits::TimeBase;
use motion_accept::figures::{self, ControllerReport, Mode};
use motion_accept::input::{Envelope, Input};
use motion_accept::plan::{AXES, Test, plan};
use motion_accept::report::{self, Origin};
use rayon::prelude::*;
use rig_loop::runner::{Ending, RunReport};
use stewart_kin::Vector6;

use sim_harness::motion::pseudo_scenario;

pub use motion_accept::Trace;

/// The truth's sampling period, s (a whole number of plant steps).
pub(crate) const TRUTH_DT_S: f64 = 1e-3;
/// The report's note on how the simulation runs the tests.
const SIM_NOTE: &str = "Each test ran through the rig's supervised runner (afc-rig accept's path: \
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

/// A test and what came of it.
type JobResult = (ControllerKind, Test, Result<(figures::Outcome, f64)>);

/// Settling with the valves off before each test, s (`afc-rig run`'s default).
const SETTLE_S: f64 = 0.5;
/// Room kept in the truth's recording for the approach to home, s.
const APPROACH_ROOM_S: f64 = 30.0;

/// What the rig's runner needs of the simulated rig: the setup, `rig.toml`
/// at `--period` with its `[supervisor]` limits, the calibration's rest
/// pose where the simulated plant rests (at home).
fn prepared(setup: Setup, a: &AcceptArgs) -> Result<Prepared> {
    let mut rig = sim_harness::host::rig_at_period(&a.configs, a.period)?;
    let home = setup.geometry().home().to_vector();
    sim_harness::host::supervised_plant(&setup, &mut rig, &home, a.period)?;
    let scenario = pseudo_scenario("accept".into(), "acceptance test".into(), a.period, 0.0);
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
pub(crate) fn run_options(a: &AcceptArgs, kind: ControllerKind, me: f64) -> RunOptions {
    RunOptions {
        configs: a.configs.clone(),
        rig: a.configs.join("rig.toml"),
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
    let mut sim = sim_harness::motion::plant_at(&p.setup, &home, period_s)?;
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

/// One test through the rig's supervised runner on a fresh simulated rig:
/// its trace from the plant's truth, its input and length.
fn supervised(
    p: &Prepared,
    kind: ControllerKind,
    a: &AcceptArgs,
    me: f64,
    test: Test,
) -> Result<(Trace, Input, f64)> {
    let (_, dur) = test.input(&Envelope::SIM);
    let mut sim = recording_plant(p, a.period, horizon_s(p, dur))?;
    // The delay's step through the shaper (the delay includes it, as on a
    // rig); the other tests' exact input (they measure the platform).
    let shaping = if test == Test::Step {
        Shaping::Rig
    } else {
        Shaping::Exact
    };
    let run = run_test_on(p, &run_options(a, kind, me), (test, shaping), &mut sim)?;
    if !matches!(run.report.ending, Ending::Completed) {
        return Err(stopped(&run.report, &sim));
    }
    let home = p.setup.geometry().home().to_vector();
    let mut tr = truth_trace(
        &sim,
        &run.samples,
        (run.duration_s, Some(&run.input)),
        &home,
    )?;
    if shaping == Shaping::Exact {
        tr.shaped.clear();
    }
    Ok((tr, run.input, run.duration_s))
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

/// Run one test: through the supervised runner, write its trace if asked,
/// analyse it.
fn run_job(
    p: &Prepared,
    kind: ControllerKind,
    a: &AcceptArgs,
    me: f64,
    test: Test,
) -> Result<(figures::Outcome, f64)> {
    let (tr, input, dur) = supervised(p, kind, a, me, test)?;
    if a.traces {
        let dir = a.out.join(kind.name());
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        tr.write_csv(&dir.join(format!("{}.csv", test.name())))?;
    }
    Ok((figures::analyse(test, &input, &tr)?, dur))
}

/// The controllers `--controller` names.
fn kinds(name: &str) -> Result<Vec<ControllerKind>> {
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

/// Entry point.
pub fn run(args: AcceptArgs) -> Result<()> {
    let setup = load_setup(&args)?;
    let me = args
        .model_error
        .unwrap_or(setup.settings.model_error.fraction);
    let kinds = kinds(&args.controller)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let omct = args.tests.as_deref().map(str::trim) == Some("omct");
    if !omct && (args.omct_tests.is_some() || args.omct_freqs.is_some()) {
        bail!("--omct-tests and --omct-freqs go with --tests omct");
    }
    let p = prepared(setup, &args)?;
    if omct {
        return crate::omct::run(&p, &args, &kinds, me);
    }
    let tests = match args.tests.as_deref() {
        None => plan(),
        Some(list) => motion_accept::plan::select(list).context("--tests")?,
    };
    let jobs: Vec<(ControllerKind, Test)> = kinds
        .iter()
        .flat_map(|&k| tests.iter().map(move |&j| (k, j)))
        .collect();
    let t0 = Instant::now();
    let results: Vec<JobResult> = jobs
        .par_iter()
        .map(|&(k, j)| (k, j, run_job(&p, k, &args, me, j)))
        .collect();
    let wall = t0.elapsed().as_secs_f64();
    let (reports, failures) = gather(&kinds, &args, me, results)?;
    let plant = hal_sim::PlantConfig::load(args.configs.join("plant.toml"))?;
    let modes = platform_modes(&p.setup, plant.legs.rod_mass_kg)?;
    let plots = if args.no_plots {
        vec![]
    } else {
        report::plots(&args.out, &reports)?
    };
    let origin = Origin {
        notes: vec![SIM_NOTE.into()],
        report_hint: args.out.join("report.md").display().to_string(),
        ..Origin::simulation()
    };
    report::write(
        &args.out, &origin, &reports, &modes, &failures, &plots, wall,
    )?;
    report::print_summary(&origin, &reports, &modes, wall);
    if !failures.is_empty() {
        for f in &failures {
            eprintln!("accept: test did not run: {f}");
        }
        bail!("{} acceptance test(s) could not run", failures.len());
    }
    check_verdicts(&reports, &args)
}

/// The setup of `--configs`, with `--controller-config` and `--calibration`
/// in place of its own files when given.
fn load_setup(args: &AcceptArgs) -> Result<Setup> {
    let mut setup = Setup::load(&args.configs)
        .with_context(|| format!("loading the configs in {}", args.configs.display()))?;
    if let Some(p) = &args.controller_config {
        setup.settings = afc::ControllerSettings::load(p)
            .with_context(|| format!("loading the controller config {}", p.display()))?;
    }
    if let Some(p) = &args.calibration {
        setup.calibration = afc::Calibration::load(p)
            .with_context(|| format!("loading the calibration {}", p.display()))?;
    }
    Ok(setup)
}

/// Each controller's report of the jobs that ran, and a line for each job
/// that could not run.
fn gather(
    kinds: &[ControllerKind],
    args: &AcceptArgs,
    me: f64,
    results: Vec<JobResult>,
) -> Result<(Vec<ControllerReport>, Vec<String>)> {
    let mut failures = Vec::new();
    let mut reports: Vec<ControllerReport> = kinds
        .iter()
        .map(|k| ControllerReport::new(k.name(), args.period, me))
        .collect();
    for (k, j, r) in results {
        let rep = reports
            .iter_mut()
            .find(|r| r.controller == k.name())
            .ok_or_else(|| anyhow!("no report for {}", k.name()))?;
        match r {
            Err(e) => failures.push(format!("{} {j:?}: {e:#}", k.name())),
            Ok((o, dur)) => rep.add(o, dur),
        }
    }
    Ok((reports, failures))
}

/// An error naming every test that failed its criterion, if any did.
fn check_verdicts(reports: &[ControllerReport], args: &AcceptArgs) -> Result<()> {
    let failed: Vec<String> = reports
        .iter()
        .flat_map(|r| {
            r.verdicts()
                .into_iter()
                .filter(|v| !v.pass)
                .map(|v| format!("{} {}", r.controller, v.test))
        })
        .collect();
    if !failed.is_empty() {
        bail!(
            "{} acceptance test(s) failed their criterion: {} (report: {})",
            failed.len(),
            failed.join(", "),
            args.out.join("report.md").display()
        );
    }
    Ok(())
}

/// The undamped modes of the platform at home on the legs' hydraulic
/// stiffness `k = beta (A1^2 / V1 + A2^2 / V2)` (Merritt; docs/design.md section 6):
/// `K = (J L)^T diag(k) (J L)` against the rigid body's `D(q)` plus the
/// rods' masses moving with the platform joints along the legs
/// (`m_rod J^T J`; the barrels' swing is left out). Valves closed: the
/// stiffness the controller has to live with.
pub fn platform_modes(setup: &Setup, rod_mass_kg: f64) -> Result<Vec<Mode>> {
    let g = setup.geometry();
    let home = g.home();
    let legs = g.inverse_kinematics(&home)?;
    let jl = legs.jacobian_l();
    let h = &setup.hydraulics;
    let c = &h.cylinder;
    let min = g.stroke().min_length_m;
    let mut kd = Vector6::zeros();
    for i in 0..6 {
        let s = legs.lengths_m[i] - min;
        let v1 = c.cap_dead_volume_m3 + c.cap_area_m2 * s;
        let v2 = c.rod_dead_volume_m3 + c.annulus_area_m2 * (c.stroke_m - s);
        kd[i] =
            h.oil.bulk_modulus_pa * (c.cap_area_m2.powi(2) / v1 + c.annulus_area_m2.powi(2) / v2);
    }
    let k = jl.transpose() * nalgebra::Matrix6::from_diagonal(&kd) * jl;
    let body = stewart_kin::RigidBody::new(setup.platform.payload, setup.platform.gravity_m_s2);
    let m = body.mass_matrix(&home) + jl.transpose() * jl * rod_mass_kg;
    let chol = m
        .cholesky()
        .ok_or_else(|| anyhow!("the platform's mass matrix is not positive definite"))?;
    let l_inv = chol
        .l()
        .try_inverse()
        .ok_or_else(|| anyhow!("the platform's mass matrix is singular"))?;
    let a = l_inv * k * l_inv.transpose();
    let eig = nalgebra::SymmetricEigen::new((a + a.transpose()) * 0.5);
    let mut modes: Vec<Mode> = (0..6)
        .map(|j| {
            let shape = l_inv.transpose() * eig.eigenvectors.column(j);
            let dom = (0..6)
                .max_by(|&p, &q| shape[p].abs().total_cmp(&shape[q].abs()))
                .unwrap_or(0);
            Mode {
                f_hz: eig.eigenvalues[j].max(0.0).sqrt() / std::f64::consts::TAU,
                dominant_axis: AXES[dom],
            }
        })
        .collect();
    modes.sort_by(|a, b| a.f_hz.total_cmp(&b.f_hz));
    Ok(modes)
}
