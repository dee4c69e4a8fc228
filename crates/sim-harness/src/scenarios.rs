//! What `cargo xtask sim` runs: the configs with the command line's
//! overrides (another controller config or calibration, the regressor, the
//! flow-gain fit, `--calibrate`), the scenarios named with `--period` and
//! `--duration` applied, each refused before anything runs if it leaves
//! the workspace, and every scenario with every controller in parallel.

use std::path::{Path, PathBuf};
use std::time::Instant;

use adaptive::RegressorSource;
use afc::{ControllerKind, Scenario, Setup};
use anyhow::{Context, Result, bail};
use config_diag::Q;
use config_diag::common::PeriodS;
use hal_sim::SimRig;
use hal_traits::LEGS;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::args::{SimArgs, duration_arg};
use crate::common::Shaping;
use crate::run::{Driver, RunData, run_one_with};

/// The scenario named or given as a file, and its file.
fn resolve_scenario_file(configs: &Path, s: &str) -> Result<(Scenario, PathBuf)> {
    let path = Scenario::file_of(configs, s);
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

/// `--controller-config` and `--calibration`: the files given, loaded in
/// place of the config directory's own.
pub fn override_files(
    setup: &mut Setup,
    controller: Option<&Path>,
    calibration: Option<&Path>,
) -> Result<()> {
    if let Some(p) = controller {
        setup.settings = afc::ControllerSettings::load(p)
            .with_context(|| format!("loading the controller config {}", p.display()))?;
    }
    if let Some(p) = calibration {
        setup.calibration = afc::Calibration::load(p)
            .with_context(|| format!("loading the calibration {}", p.display()))?;
    }
    Ok(())
}

/// The command line's overrides of the loaded configs: another controller
/// config or calibration, the regressor, the flow-gain fit.
pub fn apply_overrides(args: &SimArgs, setup: &mut Setup) -> Result<()> {
    override_files(
        setup,
        args.controller_config.as_deref(),
        args.calibration.as_deref(),
    )?;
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
    shaping: Option<&Shaping>,
    regressor: &str,
    driver: &Driver,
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
            let r = run_one_with(setup, s, k, me, shaping, driver).map(|mut d| {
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
