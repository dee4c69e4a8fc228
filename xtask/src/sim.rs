//! `cargo xtask sim`: the paper's controller comparison in simulation.
//!
//! With no arguments: every controller on `paper-sine` and `paper-step` with the
//! model error of `configs/controller.toml` (20 %) at the scenarios' 0.01 s
//! period; one summary table, and per run a CSV time series and a
//! `summary.json` under `target/sim/` (plus the comparison plots). The runs
//! themselves are `sim_harness`'s; `--cueing` is `sim_accept::cueing`'s.

use adaptive::RegressorSource;
use afc::{ControllerKind, Setup};
use anyhow::{Context, Result};
use sim_harness::common::Shaping;
use sim_harness::motion;
use sim_harness::report::finish;
use sim_harness::run::{Driver, RunData};
use sim_harness::scenarios::{apply_overrides, calibrate_setup, load_scenarios, run_jobs};

pub use sim_harness::args::SimArgs;

/// Entry point.
pub fn run(args: SimArgs) -> Result<()> {
    if let Some(file) = &args.cueing {
        return sim_accept::cueing::run(&args, file);
    }
    let mut setup = Setup::load(&args.configs)
        .with_context(|| format!("loading the configs in {}", args.configs.display()))?;
    apply_overrides(&args, &mut setup)?;
    let calibration_note = if args.calibrate {
        Some(calibrate_setup(&mut setup, &args.configs)?)
    } else {
        None
    };
    let regressor = match setup.settings.adaptive.regressor {
        RegressorSource::Estimated => "estimated",
        RegressorSource::Desired { .. } => "desired",
    };
    if args.motion.is_some() || args.host.is_some() {
        return motion::run(&args, setup, calibration_note, regressor);
    }
    let shaping = if args.shape {
        Some(Shaping::load(&args.configs, setup.geometry())?)
    } else {
        None
    };
    let scenarios = load_scenarios(&args, &setup)?;
    let kinds: Vec<ControllerKind> = match args.controller.as_str() {
        "all" => ControllerKind::ALL.to_vec(),
        n => vec![ControllerKind::from_name(n).with_context(|| {
            let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
            format!("--controller `{n}`: expected {} or all", names.join(", "))
        })?],
    };
    let driver = Driver::parse(args.driver, false, &args.configs)?;
    let (results, wall) = run_jobs(
        &args,
        &setup,
        &scenarios,
        &kinds,
        shaping.as_ref(),
        regressor,
        &driver,
    );
    let runs: Vec<RunData> = results.into_iter().collect::<Result<_>>()?;
    let notes: Vec<String> = calibration_note.into_iter().collect();
    finish(&args, &setup, &scenarios, runs, wall, regressor, &notes)
}
