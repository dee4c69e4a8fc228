//! Plots of `cargo xtask sim`: every figure is written twice, as SVG and as
//! PNG (plotters' bitmap backend), with DejaVu Sans from the `dejavu` crate
//! compiled in (no system fonts; see `font.rs`).
//!
//! Per scenario, AFC against adaptive against PID on one figure:
//! - `comparison.{svg,png}`: sine scenarios: leg 1 desired vs measured
//!   length, leg 1 error, the error over all six legs, leg 1 valve command;
//!   step scenarios: the heave step (reference vs true, 10 %/90 % marks),
//!   the heave near its target with the 2 % band, leg 1 valve command, all
//!   zoomed on the step.
//! - `estimates.{svg,png}` (afc and adaptive): mass, inertia and first-moment
//!   estimates against the plant's payload, and AFC's `u_a` and `u_f` on leg 1.

use std::path::{Path, PathBuf};

use afc::{Scenario, Trajectory};
use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use run_log::{Extension, Record};

use crate::run::RunData;

const BLACK_REF: RGBColor = RGBColor(0, 0, 0);
const GREY: RGBColor = RGBColor(120, 120, 120);

fn colour(controller: &str) -> RGBColor {
    match controller {
        "afc" => RGBColor(214, 39, 40),
        "adaptive" => RGBColor(31, 119, 180),
        "afc-gain" => RGBColor(255, 127, 14),
        "backstepping" => RGBColor(148, 103, 189),
        _ => RGBColor(44, 160, 44),
    }
}

/// Draw order: PID first, AFC last (on top).
fn draw_rank(controller: &str) -> u8 {
    match controller {
        "pid" => 0,
        "adaptive" => 1,
        _ => 2,
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Dash {
    Solid,
    Dashed,
    Dotted,
}

struct Line {
    name: Option<String>,
    pts: Vec<(f64, f64)>,
    colour: RGBColor,
    width: u32,
    dash: Dash,
    /// Whether the y range is fitted to this line.
    fit: bool,
}

impl Line {
    fn new(name: impl Into<String>, pts: Vec<(f64, f64)>, colour: RGBColor) -> Self {
        Self {
            name: Some(name.into()),
            pts,
            colour,
            width: 2,
            dash: Dash::Solid,
            fit: true,
        }
    }
    fn dash(mut self, d: Dash) -> Self {
        self.dash = d;
        self
    }
    fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }
    fn unnamed(mut self) -> Self {
        self.name = None;
        self
    }
    fn no_fit(mut self) -> Self {
        self.fit = false;
        self
    }
}

struct Panel {
    title: String,
    y_desc: String,
    x: Option<(f64, f64)>,
    y: Option<(f64, f64)>,
    /// Ignore samples before this time when fitting the y range (start-up).
    fit_from_s: f64,
    /// Extra room above the data for the legend, as a fraction of its span.
    headroom: f64,
    lines: Vec<Line>,
    legend: SeriesLabelPosition,
}

impl Panel {
    fn new(title: impl Into<String>, y_desc: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            y_desc: y_desc.into(),
            x: None,
            y: None,
            fit_from_s: f64::NEG_INFINITY,
            headroom: 0.0,
            lines: vec![],
            legend: SeriesLabelPosition::UpperRight,
        }
    }
}

struct Figure {
    stem: &'static str,
    title: String,
    size: (u32, u32),
    panels: Vec<Panel>,
}

fn span(values: impl Iterator<Item = f64>, pad_frac: f64) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return None;
    }
    let pad = ((hi - lo) * pad_frac).max(1e-9 + 1e-6 * hi.abs().max(lo.abs()));
    Some((lo - pad, hi + pad))
}

fn draw_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing a plot: {e}")
}

/// A panel's axis ranges: its own where set, else the span of its lines
/// (x) and of its fitted lines within that x range, with headroom (y).
fn panel_ranges(p: &Panel) -> ((f64, f64), (f64, f64)) {
    let (x0, x1) =
        p.x.or_else(|| span(p.lines.iter().flat_map(|l| l.pts.iter().map(|q| q.0)), 0.0))
            .unwrap_or((0.0, 1.0));
    let in_x = |q: &&(f64, f64)| q.0 >= x0 && q.0 <= x1 && q.0 >= p.fit_from_s;
    let (y0, y1) =
        p.y.or_else(|| {
            span(
                p.lines
                    .iter()
                    .filter(|l| l.fit)
                    .flat_map(|l| l.pts.iter().filter(in_x).map(|q| q.1)),
                0.08,
            )
            .map(|(lo, hi)| (lo, hi + p.headroom * (hi - lo)))
        })
        .unwrap_or((-1.0, 1.0));
    ((x0, x1), (y0, y1))
}

/// Segment `k` of five of a legend's 26 px sample of a line dashed `d`
/// (unused ones collapse onto the first).
fn legend_segment(d: Dash, k: i32) -> Vec<(i32, i32)> {
    let (on, off) = match d {
        Dash::Solid => (26, 0),
        Dash::Dashed => (8, 4),
        Dash::Dotted => (2, 4),
    };
    let x0 = k * (on + off);
    if x0 < 26 {
        vec![(x0, 0), ((x0 + on).min(26), 0)]
    } else {
        vec![(0, 0), (on.min(26), 0)]
    }
}

/// A panel's chart on `area` over `x` and `y`: its caption, time axis and
/// mesh drawn.
fn panel_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    p: &Panel,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Result<
    ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
> {
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 19))
        .margin_left(10)
        .margin_right(20)
        .margin_top(6)
        .margin_bottom(4)
        .x_label_area_size(42)
        .y_label_area_size(72)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_desc(&p.y_desc)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(draw_err)?;
    Ok(chart)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<()> {
    let ((x0, x1), y) = panel_ranges(p);
    let mut chart = panel_chart(area, p, (x0, x1), y)?;
    let mut any_label = false;
    for l in &p.lines {
        let style = ShapeStyle::from(&l.colour).stroke_width(l.width);
        let pts = l.pts.iter().copied().filter(|q| q.0 >= x0 && q.0 <= x1);
        let drawn = match l.dash {
            Dash::Solid => chart.draw_series(LineSeries::new(pts, style)),
            Dash::Dashed => chart.draw_series(DashedLineSeries::new(pts, 9, 6, style)),
            Dash::Dotted => chart.draw_series(DashedLineSeries::new(pts, 2, 4, style)),
        }
        .map_err(draw_err)?;
        if let Some(name) = &l.name {
            any_label = true;
            let (c, w, d) = (l.colour, l.width, l.dash);
            drawn.label(name.as_str()).legend(move |(x, y)| {
                let s = ShapeStyle::from(&c).stroke_width(w.max(2));
                // Five segments of the line's own pattern across 26 px.
                let seg = |k: i32| legend_segment(d, k);
                EmptyElement::at((x, y))
                    + PathElement::new(seg(0), s)
                    + PathElement::new(seg(1), s)
                    + PathElement::new(seg(2), s)
                    + PathElement::new(seg(3), s)
                    + PathElement::new(seg(4), s)
            });
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .position(p.legend.clone())
            .margin(8)
            .background_style(WHITE.mix(0.9))
            .border_style(GREY)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}

fn render<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<()> {
    root.fill(&WHITE).map_err(draw_err)?;
    let root = root
        .titled(&fig.title, ("sans-serif", 22))
        .map_err(draw_err)?;
    let areas = root.split_evenly((fig.panels.len(), 1));
    for (a, p) in areas.iter().zip(&fig.panels) {
        draw_panel(a, p)?;
    }
    root.present().map_err(draw_err)?;
    Ok(())
}

/// Write `fig` as `<stem>.svg` and `<stem>.png` in `dir`.
fn save(dir: &Path, fig: &Figure) -> Result<Vec<PathBuf>> {
    let svg = dir.join(format!("{}.svg", fig.stem));
    render(SVGBackend::new(&svg, fig.size).into_drawing_area(), fig)
        .with_context(|| format!("writing {}", svg.display()))?;
    let png = dir.join(format!("{}.png", fig.stem));
    let (w, h) = fig.size;
    let mut rgb = vec![0u8; 3 * w as usize * h as usize];
    render(
        BitMapBackend::with_buffer(&mut rgb, fig.size).into_drawing_area(),
        fig,
    )
    .with_context(|| format!("drawing {}", png.display()))?;
    write_palette_png(&png, &rgb, fig.size)
        .with_context(|| format!("writing {}", png.display()))?;
    Ok(vec![svg, png])
}

/// Write an RGB buffer as an 8-bit indexed PNG: the 256 most frequent
/// colours form the palette (a plot has a few line colours plus the
/// anti-aliased shades of its text), every other pixel takes the nearest
/// palette colour. About a fifth of the size of the RGB encoding.
/// The up to 256 most frequent colours of `rgb` (ties by colour), most
/// frequent first.
fn palette_of(rgb: &[u8]) -> Vec<[u8; 3]> {
    use std::collections::HashMap;
    // Runs of one colour (mostly white) are counted without a lookup.
    let mut count: HashMap<[u8; 3], u64> = HashMap::new();
    let mut run: Option<([u8; 3], u64)> = None;
    for px in rgb.chunks_exact(3) {
        let c = [px[0], px[1], px[2]];
        match &mut run {
            Some((rc, n)) if *rc == c => *n += 1,
            _ => {
                if let Some((rc, n)) = run {
                    *count.entry(rc).or_default() += n;
                }
                run = Some((c, 1));
            }
        }
    }
    if let Some((rc, n)) = run {
        *count.entry(rc).or_default() += n;
    }
    let mut by_freq: Vec<([u8; 3], u64)> = count.into_iter().collect();
    by_freq.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    by_freq.iter().take(256).map(|c| c.0).collect()
}

fn write_palette_png(path: &Path, rgb: &[u8], (w, h): (u32, u32)) -> Result<()> {
    use std::collections::HashMap;
    let palette = palette_of(rgb);
    let mut index: HashMap<[u8; 3], u8> = palette
        .iter()
        .enumerate()
        .map(|(i, c)| (*c, i as u8))
        .collect();
    let nearest = |c: [u8; 3]| -> u8 {
        let d = |p: &[u8; 3]| -> i32 {
            (0..3)
                .map(|k| (i32::from(p[k]) - i32::from(c[k])).pow(2))
                .sum()
        };
        let best = (0..palette.len())
            .min_by_key(|&i| d(&palette[i]))
            .unwrap_or(0);
        best as u8
    };
    let mut data = Vec::with_capacity(rgb.len() / 3);
    let mut last: Option<([u8; 3], u8)> = None;
    for px in rgb.chunks_exact(3) {
        let c = [px[0], px[1], px[2]];
        let i = match last {
            Some((lc, li)) if lc == c => li,
            _ => match index.get(&c) {
                Some(i) => *i,
                None => {
                    let i = nearest(c);
                    index.insert(c, i);
                    i
                }
            },
        };
        last = Some((c, i));
        data.push(i);
    }
    let file = std::fs::File::create(path)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_palette(palette.concat());
    enc.set_compression(png::Compression::Best);
    enc.set_filter(png::FilterType::NoFilter);
    let mut writer = enc.write_header()?;
    writer.write_image_data(&data)?;
    writer.finish()?;
    Ok(())
}

/// At most about `max` points, by keeping the min and max of each bucket
/// (peaks survive).
fn decimate(pts: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if pts.len() <= max || max < 4 {
        return pts;
    }
    let bucket = pts.len().div_ceil(max / 2);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in pts.chunks(bucket) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

fn series<X: Extension>(run: &RunData<X>, f: impl Fn(&Record<X>) -> f64) -> Vec<(f64, f64)> {
    decimate(run.rows.iter().map(|r| (r.t_s, f(r))).collect(), 2400)
}

fn controller_lines<X: Extension>(
    runs: &[&RunData<X>],
    f: impl Fn(&Record<X>) -> f64 + Copy,
    width: u32,
) -> Vec<Line> {
    runs.iter()
        .map(|r| {
            let c = r.metrics.controller.as_str();
            Line::new(c, series(r, f), colour(c)).width(width)
        })
        .collect()
}

fn hline(value: f64, x: (f64, f64), colour: RGBColor, dash: Dash) -> Line {
    Line::new("", vec![(x.0, value), (x.1, value)], colour)
        .unnamed()
        .dash(dash)
        .width(1)
        .no_fit()
}

fn t_range<X: Extension>(runs: &[&RunData<X>]) -> (f64, f64) {
    let t1 = runs
        .iter()
        .filter_map(|r| r.rows.last())
        .map(|r| r.t_s)
        .fold(0.0, f64::max);
    (0.0, t1.max(1e-3))
}

fn valve_panel<X: Extension>(
    runs: &[&RunData<X>],
    x: (f64, f64),
    title: &str,
    width: u32,
) -> Panel {
    let mut p = Panel::new(title, "valve command, V");
    p.x = Some(x);
    p.lines = controller_lines(runs, |r| r.valve_v[0], width);
    let peak = p
        .lines
        .iter()
        .flat_map(|l| l.pts.iter().filter(|q| q.0 >= x.0 && q.0 <= x.1))
        .map(|q| q.1.abs())
        .fold(0.0, f64::max);
    if peak > 6.0 {
        // Show the +-10 V limits when the commands come near them.
        for v in [-10.0, 10.0] {
            p.lines.push(hline(v, x, GREY, Dash::Dashed));
        }
        p.y = Some((-11.0, 11.0));
    }
    p
}

fn sine_comparison<X: Extension>(scenario: &Scenario, runs: &[&RunData<X>]) -> Figure {
    let x = t_range(runs);
    let mut track = Panel::new(
        "Tracking, leg 1: desired and measured (calibrated LVDT) length",
        "leg 1 length, m",
    );
    track.x = Some(x);
    track
        .lines
        .push(Line::new("desired", series(runs[0], |r| r.leg_ref_m[0]), BLACK_REF).width(3));
    track
        .lines
        .extend(controller_lines(runs, |r| r.leg_meas_m[0], 1));
    track.headroom = 0.45;
    track.legend = SeriesLabelPosition::UpperRight;

    let mut err = Panel::new(
        "Leg 1 error: measured minus desired (what feedback can remove)",
        "leg 1 error, mm",
    );
    err.x = Some(x);
    err.fit_from_s = 0.3;
    err.lines = controller_lines(runs, |r| (r.leg_meas_m[0] - r.leg_ref_m[0]) * 1e3, 2);
    err.lines.push(hline(0.0, x, GREY, Dash::Solid));
    err.headroom = 0.3;

    let mut all = Panel::new(
        "All six legs: RMS over the legs of the measured error",
        "leg error RMS, mm",
    );
    all.x = Some(x);
    all.fit_from_s = 0.3;
    all.lines = controller_lines(
        runs,
        |r| {
            let s: f64 = (0..6)
                .map(|i| (r.leg_meas_m[i] - r.leg_ref_m[i]).powi(2))
                .sum();
            (s / 6.0).sqrt() * 1e3
        },
        2,
    );
    all.headroom = 0.3;
    all.legend = SeriesLabelPosition::UpperRight;

    let valve = valve_panel(runs, x, "Leg 1 valve command (after the +-10 V clamp)", 1);
    comparison_figure(scenario, runs, 1300, vec![track, err, all, valve])
}

/// The controllers' comparison figure of `scenario` with `panels`, `height`
/// pixels tall.
fn comparison_figure<X: Extension>(
    scenario: &Scenario,
    runs: &[&RunData<X>],
    height: u32,
    panels: Vec<Panel>,
) -> Figure {
    Figure {
        stem: "comparison",
        title: format!(
            "{}: afc vs adaptive vs pid, {} % model error, {} s period",
            scenario.name,
            fmt_pct(runs[0].metrics.model_error),
            scenario.period_s
        ),
        size: (1100, height),
        panels,
    }
}

fn fmt_pct(fraction: f64) -> String {
    format!("{:.0}", fraction * 100.0)
}

fn step_comparison<X: Extension>(
    scenario: &Scenario,
    runs: &[&RunData<X>],
    axis: usize,
    z0: f64,
    z1: f64,
    at_s: f64,
) -> Figure {
    let (_, t_end) = t_range(runs);
    let x = (at_s - 0.1, (at_s + 1.2).min(t_end));
    let dz = z1 - z0;
    let axis_name = ["x", "y", "z (heave)", "roll", "pitch", "yaw"][axis];

    let step = step_panel(runs, axis, (axis_name, z0, z1), x);

    let near = settling_panel(runs, axis, (axis_name, z1, dz), x);
    let valve = valve_panel(
        runs,
        x,
        "Leg 1 valve command (after the +-10 V clamp): the step is flow-limited",
        2,
    );
    comparison_figure(scenario, runs, 1050, vec![step, near, valve])
}

/// The step panel of a step of `axis` (`name`) from `z0` to `z1`: the
/// reference and each controller's pose over `x`, 10 % and 90 % dotted.
fn step_panel<X: Extension>(
    runs: &[&RunData<X>],
    axis: usize,
    (axis_name, z0, z1): (&str, f64, f64),
    x: (f64, f64),
) -> Panel {
    let dz = z1 - z0;
    let unit = if axis < 3 { ("m", 1.0) } else { ("rad", 1.0) };
    let mut step = Panel::new(
        format!(
            "Step of {axis_name}: reference and true pose ({:.0} -> {:.0} {}); dotted: 10 % and 90 %",
            z0 * 100.0,
            z1 * 100.0,
            if axis < 3 { "cm" } else { "x 0.01 rad" }
        ),
        format!("{axis_name}, {}", unit.0),
    );
    step.x = Some(x);
    step.lines.push(
        Line::new(
            "reference",
            series(runs[0], |r| r.reference[axis]),
            BLACK_REF,
        )
        .width(2)
        .dash(Dash::Dashed),
    );
    step.lines.extend(controller_lines(
        runs,
        |r| r.tracked_pose()[axis] * unit.1,
        2,
    ));
    for f in [0.1, 0.9] {
        step.lines.push(hline(z0 + f * dz, x, GREY, Dash::Dotted));
    }
    step.legend = SeriesLabelPosition::LowerRight;
    step
}

/// The settling panel of a step of `axis` (`name`) to `z1` by `dz`: each
/// controller's pose minus the target over `x`, the 2 % band dashed.
fn settling_panel<X: Extension>(
    runs: &[&RunData<X>],
    axis: usize,
    (axis_name, z1, dz): (&str, f64, f64),
    x: (f64, f64),
) -> Panel {
    let band_mm = 0.02 * dz.abs() * 1e3;
    let mut near = Panel::new(
        format!("Settling: {axis_name} minus its target; dashed: the 2 % band (+-{band_mm:.0} mm)"),
        format!("{axis_name} - target, mm"),
    );
    near.x = Some(x);
    near.y = Some((-4.0 * band_mm, 2.5 * band_mm));
    near.lines = controller_lines(runs, |r| (r.tracked_pose()[axis] - z1) * 1e3, 2);
    for v in [-band_mm, band_mm] {
        near.lines.push(hline(v, x, GREY, Dash::Dashed));
    }
    near.lines.push(hline(0.0, x, GREY, Dash::Solid));
    near.legend = SeriesLabelPosition::LowerRight;
    near
}

fn estimates<X: Extension>(
    scenario: &Scenario,
    runs: &[&RunData<X>],
    truth: &[f64; 10],
) -> Option<Figure> {
    let adaptive: Vec<&RunData<X>> = runs
        .iter()
        .copied()
        .filter(|r| r.metrics.controller != "pid")
        .collect();
    if adaptive.is_empty() {
        return None;
    }
    let x = t_range(&adaptive);
    let mut panels = vec![
        mass_panel(&adaptive, x, truth),
        inertia_panel(&adaptive, x, truth),
        moments_panel(&adaptive, x),
    ];
    if adaptive
        .iter()
        .any(|r| r.rows.iter().any(|w| w.flow_gain_scale[0] != 1.0))
    {
        panels.push(flow_gain_panel(&adaptive, x));
    }
    let fuzzy = fuzzy_panel(&adaptive, x);
    if !fuzzy.lines.is_empty() {
        panels.push(fuzzy);
    }
    Some(Figure {
        stem: "estimates",
        title: format!(
            "{}: inertial estimates (initial model {} % off the payload) and the fuzzy term",
            scenario.name,
            fmt_pct(adaptive[0].metrics.model_error)
        ),
        size: (1100, 300 * panels.len() as u32 + 60),
        panels,
    })
}

/// The mass estimate of each adaptive controller against the plant's payload.
fn mass_panel<X: Extension>(adaptive: &[&RunData<X>], x: (f64, f64), truth: &[f64; 10]) -> Panel {
    let mut mass = Panel::new(
        "Mass estimate (theta_hat[0]); dashed: the plant's payload",
        "mass, kg",
    );
    mass.x = Some(x);
    mass.lines = controller_lines(adaptive, |r| r.theta[0], 2);
    mass.lines.push(
        Line::new(
            format!("true {:.0} kg", truth[0]),
            vec![(x.0, truth[0]), (x.1, truth[0])],
            BLACK_REF,
        )
        .dash(Dash::Dashed)
        .width(2),
    );
    mass.legend = SeriesLabelPosition::LowerRight;

    mass
}

/// A panel over `x` of the estimates `params` ([`theta_lines`]).
fn estimates_panel<X: Extension>(
    adaptive: &[&RunData<X>],
    x: (f64, f64),
    title: &str,
    y_desc: &str,
    params: &[(usize, Dash, &str)],
) -> Panel {
    let mut p = Panel::new(title, y_desc);
    p.x = Some(x);
    p.lines = theta_lines(adaptive, params);
    p
}

/// Per run, one line per parameter estimate `(index into theta, dash,
/// name)`, in the run's colour.
fn theta_lines<X: Extension>(runs: &[&RunData<X>], params: &[(usize, Dash, &str)]) -> Vec<Line> {
    let mut lines = Vec::new();
    for r in runs {
        let c = r.metrics.controller.as_str();
        for &(k, d, n) in params {
            lines.push(
                Line::new(format!("{c} {n}"), series(r, |w| w.theta[k]), colour(c))
                    .width(2)
                    .dash(d),
            );
        }
    }
    lines
}

/// The inertia diagonal's estimates (Ixx, Izz) against the truth.
fn inertia_panel<X: Extension>(
    adaptive: &[&RunData<X>],
    x: (f64, f64),
    truth: &[f64; 10],
) -> Panel {
    // Ixx solid, Izz dashed; truths in grey.
    let params = [(4, Dash::Solid, "Ixx"), (9, Dash::Dashed, "Izz")];
    let mut inertia = estimates_panel(
        adaptive,
        x,
        "Inertia estimates about the platform origin: Ixx (solid), Izz (dashed); grey: true",
        "inertia, kg m^2",
        &params,
    );
    for (k, d, n) in params {
        let mut l = hline(truth[k], x, GREY, d).width(2);
        l.name = Some(format!("true {n} {:.1}", truth[k]));
        l.fit = true;
        inertia.lines.push(l);
    }
    inertia.legend = SeriesLabelPosition::MiddleRight;

    inertia
}

/// The first-moment estimates `m c` (x, y, z).
fn moments_panel<X: Extension>(adaptive: &[&RunData<X>], x: (f64, f64)) -> Panel {
    let mut moments = estimates_panel(
        adaptive,
        x,
        "First-moment estimates m c: x (solid), y (dashed), z (dotted); true 0 for a centred payload",
        "m c, kg m",
        &[
            (1, Dash::Solid, "m cx"),
            (2, Dash::Dashed, "m cy"),
            (3, Dash::Dotted, "m cz"),
        ],
    );
    moments.legend = SeriesLabelPosition::UpperLeft;

    moments
}

/// The AFC's leg-1 actuator-law command and fuzzy correction (empty without
/// an AFC run).
fn fuzzy_panel<X: Extension>(adaptive: &[&RunData<X>], x: (f64, f64)) -> Panel {
    let mut fuzzy = Panel::new(
        "AFC, leg 1: actuator-law command u_a and fuzzy correction u_f",
        "command, V",
    );
    fuzzy.x = Some(x);
    fuzzy.fit_from_s = 0.3;
    if let Some(a) = adaptive.iter().find(|r| r.metrics.controller == "afc") {
        fuzzy
            .lines
            .push(Line::new("u_a", series(a, |w| w.u_a_v[0]), GREY).width(1));
        fuzzy
            .lines
            .push(Line::new("u_f", series(a, |w| w.u_f_v[0]), colour("afc")).width(2));
    }
    fuzzy
}

/// The flow-gain fit's leg-1 estimate against the truth (the variant).
fn flow_gain_panel<X: Extension>(adaptive: &[&RunData<X>], x: (f64, f64)) -> Panel {
    let mut kq = Panel::new(
        format!(
            "Flow-gain estimate Kq / Kq_nominal, leg 1 (variant); dashed: true {:.3}",
            adaptive[0].flow_gain_truth[0]
        ),
        "Kq / Kq_nominal",
    );
    kq.x = Some(x);
    kq.lines = controller_lines(adaptive, |w| w.flow_gain_scale[0], 2);
    let t = adaptive[0].flow_gain_truth[0];
    let mut l = hline(t, x, BLACK_REF, Dash::Dashed).width(2);
    l.fit = true;
    kq.lines.push(l);
    kq.legend = SeriesLabelPosition::LowerRight;
    kq
}

/// Draw the figures of one scenario into `dir` (SVG and PNG); returns their
/// paths. `truth` is the plant's payload `theta` (for the estimates figure).
pub fn plot_scenario<X: Extension>(
    dir: &Path,
    scenario: &Scenario,
    runs: &[&RunData<X>],
    truth: &[f64; 10],
) -> Result<Vec<PathBuf>> {
    if runs.is_empty() {
        return Ok(vec![]);
    }
    crate::font::register()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut runs: Vec<&RunData<X>> = runs.to_vec();
    runs.sort_by_key(|r| draw_rank(&r.metrics.controller));

    let comparison = match scenario.trajectory {
        Trajectory::Step { from, to, at_s } => {
            let axis = (0..6)
                .max_by(|&a, &b| (to[a] - from[a]).abs().total_cmp(&(to[b] - from[b]).abs()))
                .unwrap_or(2);
            step_comparison(scenario, &runs, axis, from[axis], to[axis], at_s)
        }
        _ => sine_comparison(scenario, &runs),
    };
    let estimates = estimates(scenario, &runs, truth);
    let (a, b) = rayon::join(
        || save(dir, &comparison),
        || estimates.as_ref().map(|f| save(dir, f)).transpose(),
    );
    let mut out = a?;
    out.extend(b?.unwrap_or_default());
    Ok(out)
}
