//! The acceptance tests' outputs: `report.json` (every figure), `report.md`
//! (the tables and the plots), Bode plots as SVG (plotters, the embedded
//! DejaVu font), and the summary printed; headed by where the figures come
//! from ([`Origin`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::Error;
use crate::figures::{AxisBode, ControllerReport, Mode};

type Result<T> = std::result::Result<T, Error>;

/// Where the figures come from: the report's heading and notes, the
/// summary's last line.
#[derive(Debug, Clone, PartialEq)]
pub struct Origin {
    /// What ran the tests, in the title: `simulated platform`, `rig ...`.
    pub platform: String,
    /// The command, as the report names it.
    pub command: String,
    /// How the input's seconds were spent, in the summary: `simulated`.
    pub time_word: String,
    /// Where the report is, in the summary.
    pub report_hint: String,
    /// Paragraphs after the heading (what the figures mean here).
    pub notes: Vec<String>,
}

impl Origin {
    /// `cargo xtask accept` on the simulated platform.
    pub fn simulation() -> Self {
        Self {
            platform: "simulated platform".into(),
            command: "cargo xtask accept".into(),
            time_word: "simulated".into(),
            report_hint: "target/accept/report.md (or --out)".into(),
            notes: vec![],
        }
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("not reached".into(), |x| format!("{x:.digits$}"))
}

/// A crossing of `b`: its frequency, or where it is not: beyond the last
/// valid dwell (named), with the resonance that lifts the gain when the
/// curve rises above +3 dB (and the platform mode nearest it).
fn crossing(b: &AxisBode, v: Option<f64>, modes: &[Mode], gain: bool) -> String {
    if let Some(x) = v {
        return format!("{x:.2}");
    }
    let Some(last) = b.last_valid_hz else {
        return "none (first dwell invalid)".into();
    };
    let mut s = format!("> {last} Hz (last valid dwell)");
    if let Some((g, f)) = b.peak_gain_db.filter(|(g, _)| gain && *g > 3.0) {
        let _ = write!(s, ", resonance {g:+.1} dB at {f} Hz");
        if let Some(m) = modes
            .iter()
            .min_by(|a, c| (a.f_hz - f).abs().total_cmp(&(c.f_hz - f).abs()))
        {
            let _ = write!(
                s,
                " (nearest platform mode {:.1} Hz, {})",
                m.f_hz, m.dominant_axis
            );
        }
    }
    s
}

fn axis<'a>(r: &'a ControllerReport, name: &str) -> Option<&'a AxisBode> {
    r.bode.iter().find(|b| b.axis == name)
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The frequency-response table reports gain and phase at the dwell nearest
/// this, Hz (the acceptance target: a response measured to at least 20 Hz).
const REPORT_HZ: f64 = 20.0;

/// The dwell of `b` nearest `f_hz`: its frequency, gain (dB) and phase
/// (deg); NaN without dwells.
fn nearest_dwell(b: &AxisBode, f_hz: f64) -> (f64, f64, f64) {
    let k = (0..b.f_hz.len()).min_by(|&i, &j| {
        (b.f_hz[i] - f_hz)
            .abs()
            .total_cmp(&(b.f_hz[j] - f_hz).abs())
    });
    match k {
        Some(k) => (b.f_hz[k], b.gain_db[k], b.phase_deg[k]),
        None => (f64::NAN, f64::NAN, f64::NAN),
    }
}

/// Write `report.json` and `report.md` into `out`.
pub fn write(
    out: &Path,
    origin: &Origin,
    reports: &[ControllerReport],
    modes: &[Mode],
    failures: &[String],
    plots: &[PathBuf],
    wall_s: f64,
) -> Result<()> {
    let json = out.join("report.json");
    let verdicts: Vec<serde_json::Value> = reports
        .iter()
        .flat_map(|r| {
            r.verdicts()
                .into_iter()
                .map(|v| verdict_json(&r.controller, &v))
        })
        .collect();
    let all_pass = failures.is_empty() && verdicts.iter().all(|v| v["pass"] == true);
    let body = serde_json::json!({
        "controllers": reports, "platform_modes": modes, "failures": failures, "wall_s": wall_s,
        "verdicts": verdicts, "all_pass": all_pass,
    });
    std::fs::write(&json, serde_json::to_string_pretty(&body)?).map_err(io(&json))?;
    let mut md = String::new();
    markdown_head(&mut md, origin, reports.len(), modes, failures, wall_s)?;
    verdict_table(&mut md, reports, failures)?;
    frequency_table(&mut md, reports, modes)?;
    shaped_table(&mut md, reports)?;
    events_tables(&mut md, reports)?;
    writeln!(md, "\n## Plots\n")?;
    image_links(&mut md, plots)?;
    let path = out.join("report.md");
    std::fs::write(&path, md).map_err(io(&path))?;
    Ok(())
}

/// `report.md`'s heading, what ran it (`controllers` of them in `wall_s`),
/// the origin's notes, the tests that could not run and the platform modes.
fn markdown_head(
    md: &mut String,
    origin: &Origin,
    controllers: usize,
    modes: &[Mode],
    failures: &[String],
    wall_s: f64,
) -> Result<()> {
    writeln!(
        md,
        "# Motion-system acceptance tests ({})\n",
        origin.platform
    )?;
    writeln!(
        md,
        "`{}`: {} controllers, {wall_s:.1} s wall. Definitions: docs/acceptance.md.\n",
        origin.command, controllers
    )?;
    for n in &origin.notes {
        writeln!(md, "{n}\n")?;
    }
    if !failures.is_empty() {
        writeln!(md, "**Tests that could not run:**\n")?;
        for f in failures {
            writeln!(md, "- {f}")?;
        }
        writeln!(md)?;
    }
    if !modes.is_empty() {
        writeln!(
            md,
            "Platform modes on the oil columns at home (valves closed, linearised): {}\n",
            mode_list(modes)
        )?;
    }
    Ok(())
}

/// `v` as JSON, with its controller's name added.
pub(crate) fn verdict_json(controller: &str, v: &crate::verdict::Verdict) -> serde_json::Value {
    let mut j = serde_json::to_value(v).unwrap_or_default();
    j["controller"] = controller.into();
    j
}

/// A Markdown image line for each of `files`, by file name.
pub(crate) fn image_links(md: &mut String, files: &[PathBuf]) -> Result<()> {
    for p in files {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        writeln!(md, "![{name}]({name})\n")?;
    }
    Ok(())
}

/// One row of a verdict table: controller, test, figure, value (to
/// `decimals`), criterion, verdict, the source if `with_source`, and note.
pub(crate) fn verdict_row(
    md: &mut String,
    controller: &str,
    v: &crate::verdict::Verdict,
    decimals: usize,
    with_source: bool,
) -> Result<()> {
    let value = v.value.map_or("-".into(), |x| format!("{x:.decimals$}"));
    let source = if with_source {
        format!(" {} |", v.source)
    } else {
        String::new()
    };
    writeln!(
        md,
        "| {controller} | {} | {} | {value} | {} | **{}** |{source} {} |",
        v.test,
        v.figure,
        v.criterion,
        v.word(),
        v.note
    )?;
    Ok(())
}

/// The frequency-response table: per controller and axis, the -3 dB and
/// -90 deg frequencies and the gain and phase at the dwell nearest
/// [`REPORT_HZ`].
fn frequency_table(md: &mut String, reports: &[ControllerReport], modes: &[Mode]) -> Result<()> {
    writeln!(
        md,
        "\n## Frequency response (sine dwells, measured over commanded)\n"
    )?;
    writeln!(
        md,
        "A dwell whose residual is above {} is invalid: not judged, not used for a crossing; the crossings are searched up to the last dwell before the first invalid one.\n",
        crate::plan::RESIDUAL_MAX
    )?;
    writeln!(
        md,
        "| controller | axis | -3 dB, Hz | -90 deg, Hz | dwell near {REPORT_HZ} Hz, Hz | gain there, dB | phase there, deg |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    for r in reports {
        for b in &r.bode {
            let (f, gain, phase) = nearest_dwell(b, REPORT_HZ);
            writeln!(
                md,
                "| {} | {} | {} | {} | {f:.1} | {gain:.2} | {phase:.1} |",
                r.controller,
                b.axis,
                crossing(b, b.bandwidth_3db_hz, modes, true),
                crossing(b, b.f_90deg_hz, modes, false),
            )?;
        }
    }
    Ok(())
}

/// The verdicts: one row per test and controller, its figure beside its
/// criterion and where that comes from, and the overall result.
fn verdict_table(md: &mut String, reports: &[ControllerReport], failures: &[String]) -> Result<()> {
    let rows: Vec<(String, crate::verdict::Verdict)> = reports
        .iter()
        .flat_map(|r| r.verdicts().into_iter().map(|v| (r.controller.clone(), v)))
        .collect();
    let failed = rows.iter().filter(|(_, v)| !v.pass).count() + failures.len();
    writeln!(
        md,
        "## Verdicts: {}\n",
        if failed == 0 {
            "every test passes".to_string()
        } else {
            format!("{failed} of {} FAIL", rows.len() + failures.len())
        }
    )?;
    writeln!(
        md,
        "| controller | test | figure | value | criterion | verdict | source | note |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|")?;
    for (c, v) in &rows {
        verdict_row(md, c, v, 4, true)?;
    }
    for f in failures {
        writeln!(
            md,
            "| - | {f} | - | - | ran and analysed | **FAIL** | - | - |"
        )?;
    }
    Ok(())
}

/// The tables of the turn-around bump, leg balance, repeatability and
/// transport delay.
fn events_tables(md: &mut String, reports: &[ControllerReport]) -> Result<()> {
    writeln!(
        md,
        "\n## Turn-around bump, leg balance, repeatability, transport delay\n"
    )?;
    writeln!(
        md,
        "| controller | axis | bump at reversal, g (raw / filtered) | elsewhere, g (raw / filtered) | ideal peak, g |"
    )?;
    writeln!(md, "|---|---|---|---|---|")?;
    for r in reports {
        for t in &r.turnaround {
            writeln!(
                md,
                "| {} | {} | {:.4} / {:.4} | {:.4} / {:.4} | {:.4} |",
                r.controller,
                t.axis,
                t.raw_g.at_reversal,
                t.filtered_g.at_reversal,
                t.raw_g.elsewhere,
                t.filtered_g.elsewhere,
                t.raw_g.peak_ideal
            )?;
        }
    }
    writeln!(
        md,
        "\n| controller | leg spread peak / rms, mm | repeatability peak raw / filtered, g (tol) | delay to 2 % / 50 %, ms |"
    )?;
    writeln!(md, "|---|---|---|---|")?;
    for r in reports {
        let lb = r.leg_balance.as_ref().map_or("-".into(), |l| {
            format!("{:.3} / {:.3}", l.spread_peak_mm, l.spread_rms_mm)
        });
        let rp = r.repeatability.as_ref().map_or("-".into(), |p| {
            format!(
                "{:.4} / {:.4} ({}, {})",
                p.peak_raw_g,
                p.peak_filtered_g,
                p.tolerance_g,
                if p.within_tolerance {
                    "within"
                } else {
                    "OUTSIDE"
                }
            )
        });
        let d = r.delay.as_ref().map_or("-".into(), |d| {
            let shaped = d
                .shaped_delay_ms
                .map_or(String::new(), |s| format!(" (shaped reference: {s:.1})"));
            format!("{} / {}{shaped}", opt(d.delay_ms, 1), opt(d.half_ms, 1))
        });
        writeln!(md, "| {} | {lb} | {rp} | {d} |", r.controller)?;
    }
    Ok(())
}

/// The shaper's share of a shaped input's Bode data (a rig's): per axis and
/// dwell, the shaped reference over the command, gain dB / phase deg.
fn shaped_table(md: &mut String, reports: &[ControllerReport]) -> Result<()> {
    let rows: Vec<(&str, &AxisBode, &Vec<f64>, &Vec<f64>)> = reports
        .iter()
        .flat_map(|r| r.bode.iter().map(move |b| (r.controller.as_str(), b)))
        .filter_map(|(c, b)| {
            Some((
                c,
                b,
                b.shaped_gain_db.as_ref()?,
                b.shaped_phase_deg.as_ref()?,
            ))
        })
        .collect();
    if rows.is_empty() {
        return Ok(());
    }
    writeln!(
        md,
        "\nThe shaper's share (shaped reference over command, gain dB / phase deg; dwell amplitude, m or rad):\n"
    )?;
    for (c, b, g, p) in rows {
        let cells: Vec<String> = (0..b.f_hz.len().min(g.len()).min(p.len()))
            .map(|k| {
                format!(
                    "{} Hz ({:.2e}): {:.2} / {:.1}",
                    b.f_hz[k], b.amplitude[k], g[k], p[k]
                )
            })
            .collect();
        writeln!(md, "- {c} {}: {}", b.axis, cells.join("; "))?;
    }
    Ok(())
}

fn mode_list(modes: &[Mode]) -> String {
    let v: Vec<String> = modes
        .iter()
        .map(|m| format!("{:.1} Hz ({})", m.f_hz, m.dominant_axis))
        .collect();
    v.join(", ")
}

/// Print the summary table.
pub fn print_summary(origin: &Origin, reports: &[ControllerReport], modes: &[Mode], wall_s: f64) {
    if !modes.is_empty() {
        println!(
            "platform modes on the oil columns at home: {}",
            mode_list(modes)
        );
    }
    println!(
        "{:<9} | {:>22} | {:>22} | {:>16} | {:>13} | {:>15} | {:>9}",
        "ctl",
        "heave -3dB / -90deg Hz",
        "surge -3dB / -90deg Hz",
        "heave bump g f/r",
        "leg spread mm",
        "repeat g (0.05)",
        "delay ms"
    );
    for r in reports {
        summary_row(r);
    }
    for r in reports {
        for v in r.verdicts().iter().filter(|v| !v.pass) {
            let value = v.value.map_or("-".into(), |x| format!("{x:.4}"));
            println!(
                "FAIL {} {}: {} = {value}, criterion {} ({}) {}",
                r.controller, v.test, v.figure, v.criterion, v.source, v.note
            );
        }
    }
    let sim: f64 = reports.iter().map(|r| r.simulated_s).sum();
    println!(
        "{sim:.0} s {} in {wall_s:.1} s wall; report: {}",
        origin.time_word, origin.report_hint
    );
}

/// Print one controller's row of the summary table.
fn summary_row(r: &ControllerReport) {
    let bw = |n: &str| {
        axis(r, n).map_or("-".into(), |b| {
            let c = |v: Option<f64>| match (v, b.last_valid_hz) {
                (Some(x), _) => format!("{x:.2}"),
                (None, Some(l)) => format!(">{l}"),
                (None, None) => "invalid".into(),
            };
            format!("{} / {}", c(b.bandwidth_3db_hz), c(b.f_90deg_hz))
        })
    };
    let bump = r
        .turnaround
        .iter()
        .find(|t| t.axis == "z")
        .map_or("-".into(), |t| {
            format!("{:.4}/{:.4}", t.filtered_g.at_reversal, t.raw_g.at_reversal)
        });
    let lb = r
        .leg_balance
        .as_ref()
        .map_or("-".into(), |l| format!("{:.3}", l.spread_peak_mm));
    let rp = r
        .repeatability
        .as_ref()
        .map_or("-".into(), |p| format!("{:.4}", p.peak_filtered_g));
    let d = r.delay.as_ref().map_or("-".into(), |d| opt(d.delay_ms, 1));
    println!(
        "{:<9} | {:>22} | {:>22} | {:>16} | {:>13} | {:>15} | {:>9}",
        r.controller,
        bw("z"),
        bw("x"),
        bump,
        lb,
        rp,
        d
    );
}

pub(crate) fn colour(k: usize) -> RGBColor {
    [
        RGBColor(214, 39, 40),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(120, 120, 120),
    ][k % 6]
}

/// A plotting failure at `path`.
pub(crate) fn perr<E: std::fmt::Display>(path: &Path, e: E) -> Error {
    Error::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// One Bode figure: gain and phase against log frequency, one line per curve.
fn bode_figure(path: &Path, title: &str, curves: &[(String, &AxisBode)]) -> Result<()> {
    let (root, top, bottom) = gain_phase_areas(path, title)?;
    let f_lo = 0.08;
    let f_hi = curves
        .iter()
        .flat_map(|c| c.1.f_hz.iter().copied())
        .fold(1.0, f64::max)
        * 1.25;
    let finite = |f: fn(&AxisBode) -> &Vec<f64>| {
        curves
            .iter()
            .flat_map(move |c| f(c.1).iter().copied())
            .filter(|v| v.is_finite())
    };
    let gmin = finite(|b| &b.gain_db).fold(-6.0, f64::min) - 1.0;
    let gmax = finite(|b| &b.gain_db).fold(3.0, f64::max) + 1.0;
    let pmin = finite(|b| &b.phase_deg).fold(-100.0, f64::min) - 10.0;
    for (area, y_desc, (y0, y1), is_gain) in [
        (&top, "gain, dB", (gmin, gmax), true),
        (&bottom, "phase, deg", (pmin, 20.0), false),
    ] {
        let mut chart = freq_chart(area, path, f_lo..f_hi, "frequency, Hz", y_desc, y0..y1)?;
        let level = if is_gain { -3.0 } else { -90.0 };
        chart
            .draw_series(DashedLineSeries::new(
                [(f_lo, level), (f_hi, level)],
                6,
                4,
                ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1),
            ))
            .map_err(|e| perr(path, e))?;
        let lines = curves.iter().enumerate().map(|(k, (name, b))| {
            let ys = if is_gain { &b.gain_db } else { &b.phase_deg };
            let pts = b.f_hz.iter().copied().zip(ys.iter().copied()).collect();
            (name.clone(), pts, colour(k))
        });
        draw_curves(&mut chart, lines, path)?;
    }
    root.present().map_err(|e| perr(path, e))?;
    Ok(())
}

/// A gain-over-phase figure's drawing areas at `path` (1000 x 800, white,
/// `title` above): the whole (to present when drawn), the gain half on top
/// and the phase half below.
pub(crate) fn gain_phase_areas<'b>(
    path: &'b Path,
    title: &str,
) -> Result<(SvgArea<'b>, SvgArea<'b>, SvgArea<'b>)> {
    crate::font::register()?;
    let root = SVGBackend::new(path, (1000, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| perr(path, e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| perr(path, e))?;
    let (top, bottom) = root.split_vertically(390);
    Ok((root, top, bottom))
}

/// A drawing area on an SVG file.
pub(crate) type SvgArea<'b> = DrawingArea<SVGBackend<'b>, plotters::coord::Shift>;

/// A frequency-response chart on `area`: log frequency `x` against linear
/// `y`, with its mesh and axis descriptions drawn.
pub(crate) fn freq_chart<'a, 'b>(
    area: &'a SvgArea<'b>,
    path: &Path,
    x: std::ops::Range<f64>,
    x_desc: &str,
    y_desc: &str,
    y: std::ops::Range<f64>,
) -> Result<FreqChart<'a, 'b>> {
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x.log_scale(), y)
        .map_err(|e| perr(path, e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| perr(path, e))?;
    Ok(chart)
}

/// A frequency-response chart (log frequency, linear value) on SVG.
pub(crate) type FreqChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<LogCoord<f64>, plotters::coord::types::RangedCoordf64>,
>;

/// Each of `lines` (name, points, colour) as a line with its dwells marked
/// and a legend entry, then the legend: what every Bode and OMCT chart
/// draws.
pub(crate) fn draw_curves<'a, 'b: 'a>(
    chart: &mut FreqChart<'a, 'b>,
    lines: impl Iterator<Item = (String, Vec<(f64, f64)>, RGBColor)>,
    path: &Path,
) -> Result<()> {
    for (name, pts, c) in lines {
        chart
            .draw_series(LineSeries::new(
                pts.clone(),
                ShapeStyle::from(&c).stroke_width(2),
            ))
            .map_err(|e| perr(path, e))?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    ShapeStyle::from(&c).stroke_width(2),
                )
            });
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
            .map_err(|e| perr(path, e))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(120, 120, 120))
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| perr(path, e))?;
    Ok(())
}

/// The Bode plots: one per controller (six axes), and heave and surge with
/// the three controllers together.
pub fn plots(out: &Path, reports: &[ControllerReport]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for name in ["z", "x", "roll", "yaw"] {
        let curves: Vec<(String, &AxisBode)> = reports
            .iter()
            .filter_map(|r| axis(r, name).map(|b| (r.controller.clone(), b)))
            .collect();
        if curves.is_empty() {
            continue;
        }
        let p = out.join(format!("bode-{name}.svg"));
        bode_figure(
            &p,
            &format!("Frequency response, {name}: measured over commanded"),
            &curves,
        )?;
        files.push(p);
    }
    for r in reports {
        let curves: Vec<(String, &AxisBode)> =
            r.bode.iter().map(|b| (b.axis.to_string(), b)).collect();
        if curves.is_empty() {
            continue;
        }
        let p = out.join(format!("bode-{}.svg", r.controller));
        bode_figure(
            &p,
            &format!(
                "Frequency response, {} at {} s: all axes",
                r.controller, r.period_s
            ),
            &curves,
        )?;
        files.push(p);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bode(f_hz: Vec<f64>) -> AxisBode {
        let n = f_hz.len();
        AxisBode {
            axis: "z",
            gain_db: (0..n).map(|k| -(k as f64)).collect(),
            phase_deg: (0..n).map(|k| -10.0 * k as f64).collect(),
            amplitude: vec![0.001; n],
            residual: vec![0.0; n],
            valid: vec![true; n],
            f_hz,
            ..AxisBode::default()
        }
    }

    #[test]
    fn the_table_reads_the_dwell_nearest_20_hz_not_the_last() {
        let b = bode(vec![10.0, 14.0, 20.0, 28.0, 40.0]);
        assert_eq!(nearest_dwell(&b, REPORT_HZ), (20.0, -2.0, -20.0));
        // Without a 20 Hz dwell, the nearest one, named.
        let b = bode(vec![10.0, 18.0, 40.0]);
        assert_eq!(nearest_dwell(&b, REPORT_HZ), (18.0, -1.0, -10.0));
        let (f, g, p) = nearest_dwell(&bode(vec![]), REPORT_HZ);
        assert!(f.is_nan() && g.is_nan() && p.is_nan());
    }
}
