//! Plots of `cargo xtask sim` (SVG, plotters, a font shipped in xtask/assets/:
//! no system fonts).

use std::path::{Path, PathBuf};
use std::sync::Once;

use afc::Scenario;
use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use crate::sim::RunData;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in; a failure here would be a corrupt asset.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn colour(controller: &str) -> RGBColor {
    match controller {
        "afc" => RGBColor(200, 30, 30),
        "adaptive" => RGBColor(30, 80, 200),
        _ => RGBColor(20, 150, 60),
    }
}

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

type Series<'a> = (&'a str, Vec<(f64, f64)>, RGBColor);

fn panel(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    title: &str,
    y_desc: &str,
    series: &[Series<'_>],
) -> Result<()> {
    let (x0, x1) = span(series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let (y0, y1) = span(series.iter().flat_map(|s| s.1.iter().map(|p| p.1)));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("t, s")
        .y_desc(y_desc)
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (name, pts, c) in series {
        let c = *c;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(1)))
            .map_err(|e| anyhow!("{e}"))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Draw the comparison figures of one scenario into `dir`; returns their paths.
pub fn plot_scenario(dir: &Path, scenario: &Scenario, runs: &[&RunData]) -> Result<Vec<PathBuf>> {
    if runs.is_empty() {
        return Ok(vec![]);
    }
    register_font();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut out = Vec::new();

    // Tracking, error and valve command of leg 1, every controller on one figure.
    let path = dir.join("comparison.svg");
    {
        let root = SVGBackend::new(&path, (1100, 1000)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let areas = root.split_evenly((3, 1));
        let mut track: Vec<Series<'_>> = vec![(
            "reference",
            runs[0].rows.iter().map(|r| (r.t_s, r.l_d[0])).collect(),
            RGBColor(0, 0, 0),
        )];
        for r in runs {
            track.push((
                r.metrics.controller.as_str(),
                r.rows.iter().map(|x| (x.t_s, x.l_true[0])).collect(),
                colour(&r.metrics.controller),
            ));
        }
        panel(
            &areas[0],
            &format!(
                "{}: leg 1 length (true), {} s period",
                scenario.name, scenario.period_s
            ),
            "leg 1, m",
            &track,
        )?;
        let err: Vec<Series<'_>> = runs
            .iter()
            .map(|r| {
                (
                    r.metrics.controller.as_str(),
                    r.rows
                        .iter()
                        .map(|x| (x.t_s, (x.l_true[0] - x.l_d[0]) * 1e3))
                        .collect(),
                    colour(&r.metrics.controller),
                )
            })
            .collect();
        panel(&areas[1], "leg 1 error, true minus desired", "mm", &err)?;
        let valve: Vec<Series<'_>> = runs
            .iter()
            .map(|r| {
                (
                    r.metrics.controller.as_str(),
                    r.rows.iter().map(|x| (x.t_s, x.u_v[0])).collect(),
                    colour(&r.metrics.controller),
                )
            })
            .collect();
        panel(&areas[2], "leg 1 valve command", "V", &valve)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    out.push(path);

    // Parameter estimates (mass and Izz) and the fuzzy correction.
    let adaptive_runs: Vec<&&RunData> = runs
        .iter()
        .filter(|r| r.metrics.controller != "pid")
        .collect();
    if !adaptive_runs.is_empty() {
        let path = dir.join("estimates.svg");
        {
            let root = SVGBackend::new(&path, (1100, 700)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
            let areas = root.split_evenly((2, 1));
            let mass: Vec<Series<'_>> = adaptive_runs
                .iter()
                .map(|r| {
                    (
                        r.metrics.controller.as_str(),
                        r.rows.iter().map(|x| (x.t_s, x.theta[0])).collect(),
                        colour(&r.metrics.controller),
                    )
                })
                .collect();
            panel(&areas[0], "mass estimate theta_hat[0]", "kg", &mass)?;
            let uf: Vec<Series<'_>> = adaptive_runs
                .iter()
                .map(|r| {
                    (
                        r.metrics.controller.as_str(),
                        r.rows.iter().map(|x| (x.t_s, x.u_f_v[0])).collect(),
                        colour(&r.metrics.controller),
                    )
                })
                .collect();
            panel(&areas[1], "leg 1 fuzzy correction u_f", "V", &uf)?;
            root.present().map_err(|e| anyhow!("{e}"))?;
        }
        out.push(path);
    }
    Ok(out)
}
