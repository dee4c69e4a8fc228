//! The files and the table of a set of runs: each run's logs and
//! `summary.json`, the comparison plots of each scenario, the summary, the
//! table on standard output, and the exit status (a run that did not end
//! as its scenario expects makes the command fail).

use std::path::{Path, PathBuf};

use afc::{Scenario, Setup};
use anyhow::{Context, Result, bail};

use rayon::prelude::*;
use run_log::{CsvLog, McapLog, Meta};

use crate::args::SimArgs;
use crate::plot;
use crate::run::{DriverKind, Metrics, RunData, SMOOTHNESS_CUTOFF_HZ, SMOOTHNESS_SETTLE_S};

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

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// The notes, the adaptive law in use, and the table of every run's
/// metrics, on standard output.
fn print_table(setup: &Setup, all: &[&Metrics], regressor: &str, notes: &[String]) {
    for note in notes {
        println!("{note}");
    }
    print_adaptive_law(setup, regressor);
    print_driver(all);
    print_header();
    for m in all {
        print_row(m);
    }
    println!(
        "ax>5 ay>5 az>5: the platform's true acceleration above {SMOOTHNESS_CUTOFF_HZ} Hz, RMS after the first {SMOOTHNESS_SETTLE_S} s, milli-g (docs/controller.md \"Smoothness\")"
    );
}

/// The line saying which loop ran the runs ([`crate::run::Driver`]).
fn print_driver(all: &[&Metrics]) {
    let mut kinds: Vec<DriverKind> = all.iter().filter_map(|m| m.driver).collect();
    kinds.dedup();
    for kind in kinds {
        match kind {
            DriverKind::Supervised => println!(
                "loop: supervised (the rig's runner, configs/rig.toml [supervisor]: a trip stops the run)"
            ),
            DriverKind::Unsupervised => println!(
                "loop: unsupervised (the plain loop of the paper comparison; --driver supervised for the rig's runner)"
            ),
        }
    }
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
