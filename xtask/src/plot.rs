//! `cargo xtask plot LOG`: draw a run log with the same figures as `cargo
//! xtask sim` (its plotting code, its metrics).
//!
//! LOG is a run-log CSV (crate `run-log`): an `afc-rig run --log` per-cycle log,
//! or a `cargo xtask sim` `timeseries.csv`; its `# key = value` lines name the
//! kind, scenario, controller, period and config directory. Of a rig log only
//! the scenario phase (phase 2) is plotted, with time from the scenario's
//! start; a rig has no truth, so its figures are drawn on the estimate and the
//! measured legs.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use run_log::{Extension, LogError, Meta, Record, RigChannels, Truth, read_csv};

use sim_harness::run::{RunData, metrics};

/// Options of `cargo xtask plot`.
#[derive(Args, Debug, Clone)]
pub struct PlotArgs {
    /// A run log: `afc-rig run --log LOG`'s, or a `cargo xtask sim` timeseries.csv.
    pub log: PathBuf,
    /// Output directory (default: LOG without its extension, + `-plots`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Config directory, if the one in the log's header is not here.
    #[arg(long)]
    pub configs: Option<PathBuf>,
}

/// Entry point.
pub fn run(args: PlotArgs) -> Result<()> {
    match read_csv::<RigChannels>(&args.log) {
        Ok((meta, rows)) => {
            // The scenario phase only.
            let rows: Vec<_> = rows.into_iter().filter(|r| r.ext.phase == 2).collect();
            draw(&args, &meta, rows)
        }
        // Not a rig log: a simulated one?
        Err(LogError::Meta { key, .. }) if key == "kind" => {
            let (meta, rows) = read_csv::<Truth>(&args.log)?;
            draw(&args, &meta, rows)
        }
        Err(e) => Err(e.into()),
    }
}

fn draw<X: Extension>(args: &PlotArgs, meta: &Meta, rows: Vec<Record<X>>) -> Result<()> {
    if rows.is_empty() {
        bail!(
            "{}: no scenario periods in the log (the run stopped before the scenario started?)",
            args.log.display()
        );
    }
    let configs = args.configs.clone().unwrap_or_else(|| meta.configs.clone());
    let scenario = afc::Scenario::load(
        configs
            .join("scenarios")
            .join(format!("{}.toml", meta.scenario)),
    )
    .with_context(|| {
        format!(
            "loading scenario `{}` from {} (use --configs)",
            meta.scenario,
            configs.display()
        )
    })?;
    let kind = afc::ControllerKind::from_name(&meta.controller).with_context(|| {
        format!(
            "{}: controller `{}` is not one of this version's",
            args.log.display(),
            meta.controller
        )
    })?;
    let model_error = scenario.model_error_fraction.unwrap_or(0.0);
    let mut m = metrics(&rows, &scenario, kind, model_error);
    m.completed = true;
    let run = RunData {
        rows,
        metrics: m,
        flow_gain_truth: [1.0; 6],
    };
    let out = args.out.clone().unwrap_or_else(|| default_out(&args.log));
    // The estimates are drawn against the nominal payload of geometry.toml
    // (a rig's true payload is unknown).
    let geometry = configs.join("geometry.toml");
    let platform = stewart_kin::PlatformConfig::load(&geometry)
        .with_context(|| format!("loading the nominal payload from {}", geometry.display()))?;
    let mut nominal = [0.0; 10];
    nominal.copy_from_slice(platform.payload.theta.as_slice());
    let files = sim_harness::plot::plot_scenario(&out, &scenario, &[&run], &nominal)?;
    println!(
        "{}: {} {} log, {} scenario periods, leg error RMS {:.3} mm ({}), max {:.3} mm",
        args.log.display(),
        X::KIND,
        meta.controller,
        run.rows.len(),
        run.metrics.leg_error_rms_mm,
        if X::KIND == "rig" { "measured" } else { "true" },
        run.metrics.leg_error_max_mm
    );
    for f in files {
        println!("  {}", f.display());
    }
    Ok(())
}

fn default_out(log: &Path) -> PathBuf {
    let stem = log
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "log".into());
    log.with_file_name(format!("{stem}-plots"))
}
