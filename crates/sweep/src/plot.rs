//! Plots of `cargo xtask sweep`, as SVG and PNG with the embedded DejaVu
//! font (`font.rs`; no system libraries):
//! - `<scenario>-cdf`: per controller, the cumulative distribution of the true
//!   leg error RMS over the completed draws;
//! - `<scenario>-influence`: the leg error of every controller against each of
//!   the parameters with the largest |Spearman rho| for the first controller
//!   (`[sweep] influence_plots` of them).

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::summary::{Record, Summary};

fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(214, 39, 40),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    C[i % C.len()]
}

fn draw_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

/// One panel: named point sets (lines or dots), axis labels.
struct Panel {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<(String, Vec<(f64, f64)>)>,
    lines: bool,
}

fn bounds(p: &Panel) -> (f64, f64, f64, f64) {
    let pts = p.series.iter().flat_map(|s| s.1.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if x0 > x1 {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| {
        if b > a {
            0.03 * (b - a)
        } else {
            0.5 * a.abs().max(1e-6)
        }
    };
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    (x0 - px, x1 + px, y0 - py, y1 + py)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<()> {
    let (x0, x1, y0, y1) = bounds(p);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(draw_err)?;
    for (i, (name, pts)) in p.series.iter().enumerate() {
        let c = colour(i);
        let ann = if p.lines {
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(draw_err)?
        } else {
            chart
                .draw_series(pts.iter().map(|&q| Circle::new(q, 2, c.mix(0.5).filled())))
                .map_err(draw_err)?
        };
        ann.label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

fn render<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
) -> Result<()> {
    root.fill(&WHITE).map_err(draw_err)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(draw_err)?;
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    for (a, p) in root.split_evenly((rows, cols)).iter().zip(panels) {
        draw_panel(a, p)?;
    }
    root.present().map_err(draw_err)?;
    Ok(())
}

fn save(dir: &Path, stem: &str, title: &str, panels: &[Panel]) -> Result<Vec<PathBuf>> {
    let cols = panels.len().clamp(1, 3) as u32;
    let rows = panels.len().div_ceil(cols as usize).max(1) as u32;
    let size = (420 * cols + 40, 360 * rows + 40);
    let svg = dir.join(format!("{stem}.svg"));
    render(
        SVGBackend::new(&svg, size).into_drawing_area(),
        title,
        panels,
    )?;
    let png = dir.join(format!("{stem}.png"));
    render(
        BitMapBackend::new(&png, size).into_drawing_area(),
        title,
        panels,
    )?;
    Ok(vec![svg, png])
}

fn cdf_panel(scenario: &str, controllers: &[String], recs: &[Record]) -> Panel {
    let series = controllers
        .iter()
        .map(|c| {
            let mut v: Vec<f64> = recs
                .iter()
                .filter(|r| r.scenario == scenario && &r.controller == c && r.completed)
                .map(|r| r.leg_rms())
                .filter(|x| x.is_finite())
                .collect();
            v.sort_by(f64::total_cmp);
            let n = v.len() as f64;
            let pts = v
                .iter()
                .enumerate()
                .map(|(i, &x)| (x, (i + 1) as f64 / n))
                .collect();
            (c.clone(), pts)
        })
        .collect();
    Panel {
        title: "cumulative distribution over the draws".into(),
        x_label: "true leg error rms, mm".into(),
        y_label: "fraction of draws".into(),
        series,
        lines: true,
    }
}

/// Draw every figure of a summary into `out`.
pub fn plot_all(
    out: &Path,
    s: &Summary,
    recs: &[Record],
    n_influence: usize,
) -> Result<Vec<PathBuf>> {
    sim_harness::font::register()?;
    let mut files = Vec::new();
    let mut scenarios: Vec<&str> = s.groups.iter().map(|g| g.scenario.as_str()).collect();
    scenarios.dedup();
    for sc in scenarios {
        let ctls: Vec<String> = s
            .groups
            .iter()
            .filter(|g| g.scenario == sc)
            .map(|g| g.controller.clone())
            .collect();
        let title = format!("{sc}: {} draws", s.draws);
        files.extend(save(
            out,
            &format!("{sc}-cdf"),
            &title,
            &[cdf_panel(sc, &ctls, recs)],
        )?);
        let Some(first) = ctls.first() else { continue };
        let top: Vec<_> = s
            .influence
            .iter()
            .filter(|i| i.scenario == sc && &i.controller == first)
            .take(n_influence)
            .collect();
        if top.is_empty() {
            continue;
        }
        let panels: Vec<Panel> = top
            .iter()
            .map(|inf| Panel {
                title: format!("{} (rho {:+.2} for {first})", inf.parameter, inf.spearman),
                x_label: inf.parameter.clone(),
                y_label: "true leg error rms, mm".into(),
                series: ctls
                    .iter()
                    .map(|c| {
                        let pts = recs
                            .iter()
                            .filter(|r| r.scenario == sc && &r.controller == c && r.completed)
                            .map(|r| (r.params[inf.column], r.leg_rms()))
                            .collect();
                        (c.clone(), pts)
                    })
                    .collect(),
                lines: false,
            })
            .collect();
        files.extend(save(out, &format!("{sc}-influence"), &title, &panels)?);
    }
    Ok(files)
}
