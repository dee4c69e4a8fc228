//! `cargo xtask plot LOG`: draw an `afc-rig` per-cycle log with the same
//! figures as `cargo xtask sim` (its plotting code, its metrics).
//!
//! The log's `# key = value` header names the scenario, controller, period and
//! config directory; the CSV columns are `xtask sim`'s, then the rig's own.
//! Only the scenario phase (phase 2) is plotted, with time from the scenario's
//! start. A rig has no truth: the "true" curves are the measured legs.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;

use crate::sim::{Row, RunData, metrics};

/// Options of `cargo xtask plot`.
#[derive(Args, Debug, Clone)]
pub struct PlotArgs {
    /// The per-cycle log written by `afc-rig run --log LOG`.
    pub log: PathBuf,
    /// Output directory (default: LOG without its extension, + `-plots`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Config directory, if the one in the log's header is not here.
    #[arg(long)]
    pub configs: Option<PathBuf>,
}

fn cols(head: &[&str], prefix: &str, n: usize) -> Result<Vec<usize>> {
    (1..=n)
        .map(|i| {
            let name = format!("{prefix}_{i}");
            head.iter()
                .position(|h| *h == name)
                .with_context(|| format!("the log has no column `{name}`"))
        })
        .collect()
}

fn split(line: &str) -> Vec<&str> {
    // The trip column is quoted and may hold commas: it is last, cut it off.
    match line.find(",\"") {
        Some(i) => line[..i].split(',').collect(),
        None => line.split(',').collect(),
    }
}

/// Entry point.
pub fn run(args: PlotArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.log)
        .with_context(|| format!("reading {}", args.log.display()))?;
    let mut meta = HashMap::new();
    let mut lines = text.lines().peekable();
    while let Some(l) = lines.peek() {
        let Some(rest) = l.strip_prefix('#') else {
            break;
        };
        if let Some((k, v)) = rest.split_once('=') {
            meta.insert(k.trim().to_string(), v.trim().to_string());
        }
        lines.next();
    }
    let head: Vec<&str> = lines
        .next()
        .context("the log has no CSV header")?
        .split(',')
        .collect();
    let idx = |n: &str| {
        head.iter()
            .position(|h| *h == n)
            .with_context(|| format!("the log has no column `{n}`"))
    };
    let (t, phase) = (idx("t_s")?, idx("phase")?);
    let axes = ["x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"];
    let pose =
        |p: &str| -> Result<Vec<usize>> { axes.iter().map(|a| idx(&format!("{p}_{a}"))).collect() };
    let (q_d, q_true, q_hat) = (pose("ref")?, pose("true")?, pose("est")?);
    let g = |p: &str| cols(&head, p, 6);
    let (l_d, l_true, l_meas) = (g("leg_ref_m")?, g("leg_true_m")?, g("leg_meas_m")?);
    let (f, fd, u, ur, ua, uf, fz) = (
        g("force_n")?,
        g("force_desired_n")?,
        g("valve_v")?,
        g("valve_requested_v")?,
        g("u_a_v")?,
        g("u_f_v")?,
        g("fuzzy")?,
    );
    let theta: Vec<usize> = stewart_kin::PARAM_NAMES
        .iter()
        .map(|n| idx(&format!("theta_{n}")))
        .collect::<Result<_>>()?;
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let v = split(line);
        if v.get(phase) != Some(&"2") {
            continue;
        }
        let num = |i: usize| -> Result<f64> {
            v.get(i)
                .with_context(|| format!("line {}: short row", n + 2))?
                .parse::<f64>()
                .with_context(|| format!("line {}: column {} is not a number", n + 2, head[i]))
        };
        let six = |c: &[usize]| -> Result<[f64; 6]> {
            let mut o = [0.0; 6];
            for (o, &i) in o.iter_mut().zip(c) {
                *o = num(i)?;
            }
            Ok(o)
        };
        let mut th = [0.0; 10];
        for (o, &i) in th.iter_mut().zip(&theta) {
            *o = num(i)?;
        }
        rows.push(Row {
            t_s: num(t)?,
            q_d: six(&q_d)?,
            q_true: six(&q_true)?,
            q_hat: six(&q_hat)?,
            l_d: six(&l_d)?,
            l_true: six(&l_true)?,
            l_meas: six(&l_meas)?,
            force_n: six(&f)?,
            force_d_n: six(&fd)?,
            u_v: six(&u)?,
            u_req_v: six(&ur)?,
            u_a_v: six(&ua)?,
            u_f_v: six(&uf)?,
            fuzzy: six(&fz)?,
            theta: th,
        });
    }
    if rows.is_empty() {
        bail!(
            "{}: no scenario periods in the log (the run stopped before the scenario started?)",
            args.log.display()
        );
    }
    let configs = args
        .configs
        .clone()
        .or_else(|| meta.get("configs").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("configs"));
    let scenario_name = meta
        .get("scenario")
        .cloned()
        .unwrap_or_else(|| "paper-sine-1ms".into());
    let scenario = afc::Scenario::load(
        configs
            .join("scenarios")
            .join(format!("{scenario_name}.toml")),
    )
    .with_context(|| {
        format!(
            "loading scenario `{scenario_name}` from {} (use --configs)",
            configs.display()
        )
    })?;
    let kind = meta
        .get("controller")
        .and_then(|c| afc::ControllerKind::from_name(c))
        .unwrap_or(afc::ControllerKind::Afc);
    let model_error = scenario.model_error_fraction.unwrap_or(0.0);
    let mut m = metrics(&rows, &scenario, kind, model_error);
    m.completed = true;
    let run = RunData { rows, metrics: m };
    let out = args.out.clone().unwrap_or_else(|| default_out(&args.log));
    // The estimates are drawn against the nominal payload of geometry.toml.
    let platform =
        stewart_kin::PlatformConfig::load(configs.join("geometry.toml")).with_context(|| {
            format!(
                "loading geometry.toml from {} (use --configs)",
                configs.display()
            )
        })?;
    let mut truth = [0.0; 10];
    truth.copy_from_slice(platform.payload.theta.as_slice());
    let files = crate::sim_plot::plot_scenario(&out, &scenario, &[&run], &truth)?;
    println!(
        "{}: {} scenario periods, measured leg error RMS {:.3} mm, max {:.3} mm",
        args.log.display(),
        run.rows.len(),
        run.metrics.leg_error_rms_mm,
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
