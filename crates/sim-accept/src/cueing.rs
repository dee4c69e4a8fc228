//! `cargo xtask sim --cueing FILE`: a vehicle cue recording through the
//! classical washout (`crates/washout`, `configs/washout.toml`), the workspace
//! check and the jerk-limited shaper, then the controller against the
//! simulated platform, through the rig's supervised runner
//! (`afc_rig::app::cueing`, a fresh simulated rig per controller). What the platform delivers at the pilot's head is
//! computed from the plant's truth (pose, twist and its rate at 1 kHz) and
//! compared with what the washout was asked to reproduce (the scaled cue).
//! Output per controller under `<out>/cueing/<controller>/`: `cues.csv`, the
//! plot `cues.svg`; a table of cue errors on standard output.

use std::path::Path;

use afc::{ControllerKind, Setup};
use afc_rig::app::cueing::{CueRun, run_cueing_on};
use anyhow::{Context, Result, anyhow};
use motion::WorkspaceCheck;
use nalgebra::Vector3;
use plotters::prelude::*;
use rayon::prelude::*;
use rig_loop::runner::Ending;
use stewart_kin::{Pose, Vector6};
use washout::{ClassicalWashout, CueFile, CueSource, VehicleCue, WashoutParams};

use crate::cue_score::{AxisUse, ChannelFigures, Scorer, workspace_use};
use crate::rig::{Trace, horizon_s, prepared, recording_plant, run_options, stopped, truth_trace};
use sim_harness::args::SimArgs;

/// Stroke margin of the workspace check of the workspace-use figures, m.
const MARGIN_M: f64 = 0.01;
/// The start-up window after the cue starts, s: its largest specific-force
/// error is reported on its own.
const STARTUP_S: f64 = 1.0;

/// Cue error figures of one run.
#[derive(Debug, Clone, serde::Serialize)]
struct CueErrors {
    controller: String,
    /// RMS and max of |delivered - scaled| specific force, m/s^2 (unfiltered).
    specific_force_rms_mps2: f64,
    specific_force_max_mps2: f64,
    /// The largest of it in the first `STARTUP_S` after the cue starts, m/s^2.
    startup_specific_force_max_mps2: f64,
    /// The same for the angular velocity, deg/s.
    angular_rate_rms_deg_s: f64,
    angular_rate_max_deg_s: f64,
    /// Largest excursion of the platform origin from home, m.
    origin_excursion_max_m: f64,
    /// Residual offset of the platform from home at the end, m.
    end_offset_m: f64,
    /// RMS over the run's control periods and the six legs of the true leg
    /// length against the shaped reference's, mm (the tracking the cue
    /// asked of the platform).
    true_leg_error_rms_mm: f64,
    /// Per cue channel, in the perceived band (`cue_score`).
    channels: Vec<ChannelFigures>,
    /// Per pose axis, the share of its single-axis workspace used.
    workspace: Vec<AxisUse>,
}

/// Per truth sample from the cue's start: time, vehicle (scaled) cue,
/// delivered cue, the shaped reference and the true pose (offsets from home).
struct CueSeries {
    t: Vec<f64>,
    vehicle: Vec<VehicleCue>,
    wanted: Vec<VehicleCue>,
    got: Vec<VehicleCue>,
    reference: Vec<[f64; 6]>,
    truth: Vec<[f64; 6]>,
}

/// What the platform delivers at the reference point at truth sample `k`.
pub(crate) fn delivered(
    tr: &Trace,
    k: usize,
    home: &Vector6,
    params: &WashoutParams,
) -> VehicleCue {
    let q = Vector6::from_fn(|i, _| home[i] + tr.meas[k][i]);
    let pose = Pose::from_vector(&q);
    washout::cue_from_twist(
        &pose,
        &Vector3::from(tr.acc[k]),
        &Vector3::from(tr.omega[k]),
        &Vector3::from(tr.omega_dot[k]),
        &params.reference_point_m,
        params.gravity_m_s2,
    )
}

/// The cue file's run length, s: its span, or `--duration` when it is not longer.
fn cue_length(args: &SimArgs, file: &Path, span_s: f64, period: f64) -> Result<f64> {
    let full = span_s - period;
    match args.duration {
        None => Ok(full),
        Some(d) if d > 0.0 && d <= full + 1e-9 => Ok(d),
        Some(d) => anyhow::bail!(
            "--duration {d} s: {} holds {full:.3} s of cues (give at most that)",
            file.display()
        ),
    }
}

/// One controller's run of the cues of `file` through the rig's supervised
/// runner on a fresh simulated rig (`afc_rig::app::cueing`): its cue errors
/// and time series from the plant's truth.
fn run_one(
    setup: &Setup,
    kind: ControllerKind,
    args: &SimArgs,
    file: &Path,
    params: &WashoutParams,
) -> Result<(CueErrors, CueSeries)> {
    let period = args.period.unwrap_or(0.01);
    let home = setup.geometry().home().to_vector();
    let cues = CueFile::load(file)?;
    let (t0, t1) = cues.span_s();
    let length = cue_length(args, file, t1 - t0, period)?;
    let me = args
        .model_error
        .unwrap_or(setup.settings.model_error.fraction);
    let p = prepared(setup.clone(), &args.configs, period)?;
    let mut sim = recording_plant(&p, period, horizon_s(&p, length))?;
    let run = CueRun {
        params,
        cues: &cues,
        length_s: length,
        fade_out_s: (length - params.fade_s).max(0.0),
    };
    let (report, samples) = run_cueing_on(&p, &run_options(&args.configs, kind, me), run, &mut sim)
        .with_context(|| format!("{} on {}", kind.name(), file.display()))?;
    if !matches!(report.ending, Ending::Completed) {
        return Err(stopped(&report, &sim).context(format!(
            "{} on {}",
            kind.name(),
            file.display()
        )));
    }
    let tr = truth_trace(&sim, &samples, (length, None), &home)?;
    let scaler = ClassicalWashout::new(*params, period, home)?;
    let check = WorkspaceCheck::new(*setup.geometry(), MARGIN_M);
    errors(kind, &tr, cues, &scaler, file, params, &check)
}

/// The cue errors of a run, from the cue's start on.
fn errors(
    kind: ControllerKind,
    tr: &Trace,
    file_cues: CueFile,
    scaler: &ClassicalWashout,
    file: &Path,
    params: &WashoutParams,
    check: &WorkspaceCheck,
) -> Result<(CueErrors, CueSeries)> {
    let series = series(tr, file_cues, scaler, file, params)?;
    let g = params.gravity_m_s2;
    let mut scorer = Scorer::new(tr.dt_s, STARTUP_S.max(params.fade_s), g)?;
    let (mut fsq, mut fmax, mut wsq, mut wmax, mut origin, mut startup) =
        (0.0, 0.0_f64, 0.0, 0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..series.t.len() {
        let (want, got) = (&series.wanted[k], &series.got[k]);
        scorer.push(&series.vehicle[k], want, got);
        let d = |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>();
        let df = d(&got.specific_force_mps2, &want.specific_force_mps2);
        let dw = d(&got.angular_velocity_rad_s, &want.angular_velocity_rad_s);
        (fsq, fmax, wsq, wmax) = (fsq + df, fmax.max(df.sqrt()), wsq + dw, wmax.max(dw.sqrt()));
        if series.t[k] < STARTUP_S {
            startup = startup.max(df.sqrt());
        }
        let q = &series.truth[k];
        origin = origin.max((0..3).map(|i| q[i].powi(2)).sum::<f64>().sqrt());
    }
    let n = series.t.len().max(1) as f64;
    let last = tr.meas.last().copied().unwrap_or([0.0; 6]);
    let figures = CueErrors {
        controller: kind.name().into(),
        specific_force_rms_mps2: (fsq / n).sqrt(),
        specific_force_max_mps2: fmax,
        startup_specific_force_max_mps2: startup,
        angular_rate_rms_deg_s: (wsq / n).sqrt().to_degrees(),
        angular_rate_max_deg_s: wmax.to_degrees(),
        origin_excursion_max_m: origin,
        end_offset_m: (0..3).map(|i| last[i].powi(2)).sum::<f64>().sqrt(),
        true_leg_error_rms_mm: leg_rms_mm(&tr.leg_err),
        channels: scorer.figures(),
        workspace: workspace_use(check, &series.truth)?,
    };
    Ok((figures, series))
}

/// RMS of every leg's error over every period, mm.
fn leg_rms_mm(err: &[[f64; 6]]) -> f64 {
    let sq: f64 = err.iter().flatten().map(|e| e * e).sum();
    (sq / (6 * err.len()).max(1) as f64).sqrt() * 1e3
}

/// The run's samples from the cue's start on: the scaled vehicle cue, the
/// cue delivered at the head, the reference and the true pose.
fn series(
    tr: &Trace,
    mut file_cues: CueFile,
    scaler: &ClassicalWashout,
    file: &Path,
    params: &WashoutParams,
) -> Result<CueSeries> {
    let home = scaler.last().pose;
    let mut s = CueSeries {
        t: vec![],
        vehicle: vec![],
        wanted: vec![],
        got: vec![],
        reference: vec![],
        truth: vec![],
    };
    for k in 0..tr.t_s.len() {
        let t = tr.t_s[k];
        let raw = file_cues
            .cue(t.max(0.0))
            .map_err(|e| anyhow!("{}: {e}", file.display()))?;
        let (f, w) = scaler.scaled(&raw);
        s.t.push(t);
        s.vehicle.push(raw);
        s.wanted.push(VehicleCue {
            specific_force_mps2: [f[0], f[1], f[2]],
            angular_velocity_rad_s: [w[0], w[1], w[2]],
        });
        s.got.push(delivered(tr, k, &home, params));
        s.reference.push(tr.cmd[k]);
        s.truth.push(tr.meas[k]);
    }
    Ok(s)
}

/// Panel captions of the cue plot, one per cue channel.
const PANELS: [&str; 6] = [
    "specific force x, m/s^2",
    "specific force y, m/s^2",
    "specific force z, m/s^2",
    "roll rate, deg/s",
    "pitch rate, deg/s",
    "yaw rate, deg/s",
];

fn plot(path: &Path, title: &str, s: &CueSeries) -> Result<()> {
    sim_harness::font::register()?;
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    let root = SVGBackend::new(path, (1100, 1300)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(&e))?;
    for (i, area) in root.split_evenly((6, 1)).iter().enumerate() {
        panel(area, i, s).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// One cue channel's panel: the scaled vehicle cue and the platform's.
fn panel<D: DrawingBackend>(
    area: &DrawingArea<D, plotters::coord::Shift>,
    i: usize,
    s: &CueSeries,
) -> Result<(), DrawingAreaErrorKind<D::ErrorType>> {
    let val = |c: &VehicleCue| {
        if i < 3 {
            c.specific_force_mps2[i]
        } else {
            c.angular_velocity_rad_s[i - 3].to_degrees()
        }
    };
    let points = |cues: &[VehicleCue]| -> Vec<(f64, f64)> {
        s.t.iter()
            .zip(cues)
            .map(|(t, c)| (*t, val(c)))
            .step_by(5)
            .collect()
    };
    let (a, b) = (points(&s.wanted), points(&s.got));
    let values = || a.iter().chain(&b).map(|p| p.1);
    let lo = values().fold(f64::INFINITY, f64::min);
    let hi = values().fold(f64::NEG_INFINITY, f64::max);
    let pad = ((hi - lo) * 0.08).max(1e-3);
    let t1 = s.t.last().copied().unwrap_or(1.0);
    let mut chart = ChartBuilder::on(area)
        .margin(6)
        .x_label_area_size(28)
        .y_label_area_size(60)
        .caption(PANELS[i], ("sans-serif", 15))
        .build_cartesian_2d(0.0..t1, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .label_style(("sans-serif", 12))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (pts, c, name) in [
        (a, RGBColor(0, 0, 0), "vehicle, scaled"),
        (
            b.clone(),
            RGBColor(214, 39, 40),
            "platform at the head (truth)",
        ),
    ] {
        chart
            .draw_series(LineSeries::new(pts, ShapeStyle::from(&c).stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .label_font(("sans-serif", 12))
        .draw()
}

/// The CSV's columns: the scaled vehicle cue, the cue at the head (truth),
/// the shaped reference and the true pose (offsets from home).
const CSV_HEADER: &str = "time_s,\
cue_scaled_fx_mps2,cue_scaled_fy_mps2,cue_scaled_fz_mps2,\
cue_scaled_wx_rad_s,cue_scaled_wy_rad_s,cue_scaled_wz_rad_s,\
head_fx_mps2,head_fy_mps2,head_fz_mps2,head_wx_rad_s,head_wy_rad_s,head_wz_rad_s,\
ref_x_m,ref_y_m,ref_z_m,ref_roll_rad,ref_pitch_rad,ref_yaw_rad,\
true_x_m,true_y_m,true_z_m,true_roll_rad,true_pitch_rad,true_yaw_rad";

fn write_csv(path: &Path, s: &CueSeries) -> Result<()> {
    use std::io::Write;
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let io = |e: std::io::Error| anyhow!("writing {}: {e}", path.display());
    writeln!(w, "{CSV_HEADER}").map_err(io)?;
    for k in 0..s.t.len() {
        let (a, b) = (&s.wanted[k], &s.got[k]);
        let mut v = vec![s.t[k]];
        v.extend(a.specific_force_mps2);
        v.extend(a.angular_velocity_rad_s);
        v.extend(b.specific_force_mps2);
        v.extend(b.angular_velocity_rad_s);
        v.extend(s.reference[k]);
        v.extend(s.truth[k]);
        let t: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
        writeln!(w, "{}", t.join(",")).map_err(io)?;
    }
    w.flush().map_err(io)
}

/// The summary table's header and one controller's line.
fn print_summary(e: Option<&CueErrors>) {
    let Some(e) = e else {
        println!(
            "{:<10} | {:>12} {:>12} {:>14} | {:>12} {:>12} | {:>12} {:>10} | {:>11}",
            "ctl",
            "f rms m/s^2",
            "f max m/s^2",
            "f max 1st s",
            "w rms deg/s",
            "w max deg/s",
            "origin max m",
            "end off m",
            "true leg mm"
        );
        return;
    };
    println!(
        "{:<10} | {:>12.3} {:>12.3} {:>14.3} | {:>12.3} {:>12.3} | {:>12.3} {:>10.4} | {:>11.3}",
        e.controller,
        e.specific_force_rms_mps2,
        e.specific_force_max_mps2,
        e.startup_specific_force_max_mps2,
        e.angular_rate_rms_deg_s,
        e.angular_rate_max_deg_s,
        e.origin_excursion_max_m,
        e.end_offset_m,
        e.true_leg_error_rms_mm
    );
}

/// Per controller: each channel's perceived-band figures and each axis's
/// workspace use.
fn print_channels(all: &[CueErrors]) {
    use crate::cue_score::{
        ANGULAR_RATE_THRESHOLD_DEG_S as W, PERCEIVED_BAND_HZ as B,
        SPECIFIC_FORCE_THRESHOLD_MPS2 as F,
    };
    println!(
        "\nperceived band (below {B} Hz, from the fade's end on; thresholds {F} m/s^2, {W} deg/s):"
    );
    println!(
        "{:<10} {:<10} | {:>10} {:>10} {:>10} {:>10} | {:>6} {:>7} {:>9} | {:>6} {:>6}",
        "ctl",
        "channel",
        "veh rms",
        "err rms",
        "err max",
        "vib rms",
        "ratio",
        "wrong%",
        "spurious%",
        "ws+%",
        "ws-%"
    );
    for e in all {
        for (c, u) in e.channels.iter().zip(&e.workspace) {
            let ratio = c
                .magnitude_ratio
                .map_or_else(|| "-".into(), |r| format!("{r:.2}"));
            println!(
                "{:<10} {:<10} | {:>10.3} {:>10.3} {:>10.3} {:>10.3} | {:>6} {:>7.1} {:>9.1} | {:>6.1} {:>6.1}",
                e.controller,
                c.channel,
                c.vehicle_error_rms,
                c.perceived_error_rms,
                c.perceived_error_max,
                c.vibration_rms,
                ratio,
                c.wrong_sign_pct,
                c.spurious_pct,
                u.positive_pct,
                u.negative_pct
            );
        }
    }
    println!(
        "(m/s^2 for f_x f_y f_z, deg/s for the rates; veh: from the vehicle's own cue, err: from the scaled cue; ws+/ws-: the pose axis x y z roll pitch yaw of the same line, % of its single-axis reach)"
    );
}

/// The setup of `--configs` with the scenarios' overrides
/// (`--controller-config`, `--calibration`, `--regressor`,
/// `--flow-gain-adaptation`) and, with `--calibrate`, the LVDTs calibrated on
/// the simulated plant first, as on a rig.
fn cue_setup(args: &SimArgs) -> Result<Setup> {
    let mut setup = Setup::load(&args.configs)
        .with_context(|| format!("loading the configs in {}", args.configs.display()))?;
    sim_harness::scenarios::apply_overrides(args, &mut setup)?;
    if args.calibrate {
        let note = sim_harness::scenarios::calibrate_setup(&mut setup, &args.configs)?;
        println!("{note}");
    }
    Ok(setup)
}

/// One controller's files in `dir`: `cues.csv`, and `cues.svg` titled
/// `title` unless plots are off (`None`).
fn write_run(dir: &Path, s: &CueSeries, title: Option<&str>) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_csv(&dir.join("cues.csv"), s)?;
    match title {
        Some(t) => plot(&dir.join("cues.svg"), t, s),
        None => Ok(()),
    }
}

/// Entry point of `--cueing FILE`.
pub fn run(args: &SimArgs, file: &Path) -> Result<()> {
    let setup = cue_setup(args)?;
    let washout_file = args
        .washout
        .clone()
        .unwrap_or_else(|| args.configs.join("washout.toml"));
    let params = WashoutParams::load(&washout_file)?;
    CueFile::load(file)?;
    let kinds = crate::rig::kinds(&args.controller)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| "target/sim".into())
        .join("cueing");
    let results: Vec<Result<(CueErrors, CueSeries)>> = kinds
        .par_iter()
        .map(|&k| run_one(&setup, k, args, file, &params))
        .collect();
    print_summary(None);
    let mut all = Vec::new();
    let mut failed = Vec::new();
    for r in results {
        let (e, s) = match r {
            Ok(x) => x,
            Err(e) => {
                failed.push(format!("{e:#}"));
                continue;
            }
        };
        let title = (!args.no_plots).then(|| {
            format!(
                "{}: {} through {} (shaper, simulated platform)",
                e.controller,
                file.display(),
                washout_file.display()
            )
        });
        write_run(&out.join(&e.controller), &s, title.as_deref())?;
        print_summary(Some(&e));
        all.push(e);
    }
    print_channels(&all);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let summary = out.join("summary.json");
    std::fs::write(&summary, serde_json::to_string_pretty(&all)?)
        .with_context(|| format!("writing {}", summary.display()))?;
    println!(
        "files: {}/<controller>/{{cues.csv,cues.svg}}, summary.json",
        out.display()
    );
    if !failed.is_empty() {
        anyhow::bail!(
            "{} of {} cueing runs did not complete:\n  {}",
            failed.len(),
            kinds.len(),
            failed.join("\n  ")
        );
    }
    Ok(())
}
