//! `cargo xtask fuzzy`: evaluate a fuzzy system, export it (FLL, `.fis`), and
//! draw its control surface.
//!
//! A system file is TOML (this project's format, e.g. `configs/fuzzy_tuner.toml`),
//! MATLAB `.fis` or fuzzylite `.fll` (by extension), read by `fuzzy-interchange`
//! into the one `FuzzySystem`.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};

/// Arguments of `cargo xtask fuzzy`.
#[derive(Args)]
pub struct FuzzyArgs {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate a system: one input vector from --input, or CSV lines on
    /// standard input (one output line each).
    Eval {
        /// The system (.toml, .fis or .fll).
        #[arg(long)]
        system: PathBuf,
        /// Comma-separated inputs in declaration order, e.g. 0.3,-0.1,0.5.
        #[arg(long, allow_hyphen_values = true)]
        input: Option<String>,
        /// Mamdani systems: sample the output at this many midpoints
        /// (fuzzylite's resolution) instead of the file's setting.
        #[arg(long)]
        resolution: Option<usize>,
        /// The smallest rule strength that fires, instead of the file's
        /// (1e-6 for FLL and for .fis files fuzzylite wrote, as fuzzylite's
        /// C++ engine; 0 otherwise). 0 reproduces pyfuzzylite.
        #[arg(long)]
        firing_threshold: Option<f64>,
    },
    /// Export a system to fuzzylite FLL or MATLAB .fis (standard output by default).
    Export {
        /// The system (.toml, .fis or .fll).
        #[arg(long)]
        system: PathBuf,
        /// Output format.
        #[arg(long, value_enum)]
        format: Format,
        /// Write to this file instead of standard output.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Draw the control surface over two inputs as a PNG or SVG image.
    Surface {
        /// The system (.toml, .fis or .fll).
        #[arg(long)]
        system: PathBuf,
        /// Input on the horizontal axis.
        #[arg(long)]
        x: String,
        /// Input on the depth axis.
        #[arg(long)]
        y: String,
        /// Output variable to draw (default: the first).
        #[arg(long)]
        output_var: Option<String>,
        /// Fixed values of the other inputs, e.g. --fix torque_error=0.5
        /// (default: the middle of each range).
        #[arg(long, allow_hyphen_values = true)]
        fix: Vec<String>,
        /// Grid points per axis.
        #[arg(long, default_value_t = 61)]
        resolution: usize,
        /// Image file, .png or .svg (default: target/fuzzy/surface-<system>-<x>-<y>.png).
        #[arg(long)]
        output: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    /// fuzzylite's FLL.
    Fll,
    /// MATLAB Fuzzy Logic Toolbox .fis.
    Fis,
}

/// Runs `cargo xtask fuzzy ...`.
pub fn run(args: FuzzyArgs) -> Result<()> {
    match args.command {
        Command::Eval {
            system,
            input,
            resolution,
            firing_threshold,
        } => eval(&system, input.as_deref(), resolution, firing_threshold),
        Command::Export {
            system,
            format,
            output,
        } => export(&system, format, output.as_deref()),
        Command::Surface {
            system,
            x,
            y,
            output_var,
            fix,
            resolution,
            output,
        } => surface(
            &system,
            &x,
            &y,
            output_var.as_deref(),
            &fix,
            resolution,
            output,
        ),
    }
}

/// The system in `path` (`.toml`, `.fis` or `.fll`, by extension) and its
/// workspace; Mamdani systems at `resolution` midpoints if given.
fn load(path: &Path, resolution: Option<usize>) -> Result<Loaded> {
    let sys = fuzzy_interchange::system_from_file(path)
        .with_context(|| format!("cannot load the fuzzy system {}", path.display()))?;
    let sys = match resolution {
        Some(_) if sys.mamdani().is_none() => bail!(
            "{}: --resolution applies to Mamdani systems",
            path.display()
        ),
        Some(n) => sys
            .with_resolution(Some(n))
            .with_context(|| format!("--resolution {n}"))?,
        None => sys,
    };
    let ws = sys.workspace();
    Ok(Loaded { sys, ws })
}

fn parse_row(text: &str, n: usize) -> Result<Vec<f64>> {
    let values: Vec<f64> = text
        .split(',')
        .map(|t| {
            let t = t.trim();
            t.parse::<f64>()
                .with_context(|| format!("`{t}` is not a number"))
        })
        .collect::<Result<_>>()?;
    if values.len() != n {
        bail!(
            "expected {n} comma-separated inputs, got {} in `{text}`",
            values.len()
        );
    }
    Ok(values)
}

fn format_outputs(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| format!("{v}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// A system to evaluate and its workspace.
struct Loaded {
    sys: ::fuzzy::FuzzySystem,
    ws: ::fuzzy::Workspace,
}

impl Loaded {
    fn names(&self) -> (Vec<String>, usize) {
        (
            self.sys.inputs().iter().map(|v| v.name.clone()).collect(),
            self.sys.outputs().len(),
        )
    }
    fn evaluate(&mut self, x: &[f64], out: &mut [f64]) -> Result<()> {
        let s = &self.sys;
        let name = |i: usize| s.inputs().get(i).map_or("?", |v| v.name.as_str());
        s.evaluate(x, out, &mut self.ws).map_err(|e| match e {
            ::fuzzy::EvalError::NotANumber { input } => {
                anyhow::anyhow!("input `{}` is NaN", name(input))
            }
            ::fuzzy::EvalError::OutOfRange { input, value } => anyhow::anyhow!(
                "input `{}` = {value} is outside its range (refused, or infinite)",
                name(input)
            ),
            other => other.into(),
        })
    }
    fn input_index(&self, name: &str) -> Option<usize> {
        self.sys.inputs().iter().position(|v| v.name == name)
    }
}

fn eval(
    path: &Path,
    input: Option<&str>,
    resolution: Option<usize>,
    firing_threshold: Option<f64>,
) -> Result<()> {
    let mut system = load(path, resolution)?;
    if let Some(t) = firing_threshold {
        let sys = system
            .sys
            .with_firing_threshold(t)
            .with_context(|| format!("--firing-threshold {t}"))?;
        system = Loaded {
            ws: sys.workspace(),
            sys,
        };
    }
    let (names, n_out) = system.names();
    let mut out = vec![0.0; n_out];
    if let Some(text) = input {
        let x = parse_row(text, names.len())
            .with_context(|| format!("--input (inputs: {})", names.join(", ")))?;
        system
            .evaluate(&x, &mut out)
            .with_context(|| format!("evaluating {} at {text}", path.display()))?;
        println!("{}", format_outputs(&out));
        return Ok(());
    }
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut stdout = stdout.lock();
    for (k, line) in stdin.lock().lines().enumerate() {
        let line = line.context("reading standard input")?;
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        // A header naming the inputs is allowed on the first line.
        if k == 0 && trimmed.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
            continue;
        }
        let x = parse_row(trimmed, names.len()).with_context(|| {
            format!(
                "standard input line {} (inputs: {})",
                k + 1,
                names.join(", ")
            )
        })?;
        system
            .evaluate(&x, &mut out)
            .with_context(|| format!("standard input line {}", k + 1))?;
        writeln!(stdout, "{}", format_outputs(&out)).context("writing standard output")?;
    }
    Ok(())
}

fn export(path: &Path, format: Format, output: Option<&Path>) -> Result<()> {
    let sys = load(path, None)?.sys;
    let text = match format {
        Format::Fll => fuzzy_interchange::system_to_fll(&sys),
        Format::Fis => {
            for var in sys.outputs() {
                let (min, max) = var.range;
                let mid = 0.5 * (min + max);
                if var.default != mid && !var.default.is_nan() {
                    eprintln!(
                        "note: .fis has no default value: MATLAB returns the middle of `{}`'s range ({mid}) when no rule fires, this system {}",
                        var.name, var.default
                    );
                }
            }
            if sys
                .inputs()
                .iter()
                .any(|v| v.policy == ::fuzzy::RangePolicy::Refuse)
            {
                eprintln!(
                    "note: .fis cannot say `out_of_range = \"refuse\"`; MATLAB evaluates out-of-range inputs without clamping"
                );
            }
            fuzzy_interchange::system_to_fis(&sys)
        }
    };
    write_export(text, output)
}

fn write_export(text: String, output: Option<&Path>) -> Result<()> {
    match output {
        Some(file) => {
            std::fs::write(file, text).with_context(|| format!("writing {}", file.display()))?;
            eprintln!("wrote {}", file.display());
        }
        None => print!("{text}"),
    }
    Ok(())
}

fn surface(
    path: &Path,
    x_name: &str,
    y_name: &str,
    output_var: Option<&str>,
    fix: &[String],
    resolution: usize,
    output: Option<PathBuf>,
) -> Result<()> {
    let mut system = load(path, None)?;
    let names: Vec<String> = system.names().0;
    let find = |name: &str| {
        system.input_index(name).with_context(|| {
            format!(
                "{} has no input `{name}` (inputs: {})",
                path.display(),
                names.join(", ")
            )
        })
    };
    let xi = find(x_name)?;
    let yi = find(y_name)?;
    if xi == yi {
        bail!("--x and --y must be different inputs");
    }
    let (oi, out_name) = output_of(&system.sys, path, output_var)?;
    if !(2..=400).contains(&resolution) {
        bail!("--resolution must be in 2..=400");
    }
    let base = base_point(&system.sys, fix, &find)?;
    let (x_min, x_max) = system.sys.inputs()[xi].range;
    let (y_min, y_max) = system.sys.inputs()[yi].range;
    let (grid, z_min, z_max) = surface_grid(&mut system, &base, (xi, yi, oi), resolution)?;
    let (o_min, o_max) = system.sys.outputs()[oi].range;
    let (z_lo, z_hi) = (z_min.min(o_min), z_max.max(o_max));

    let file = surface_file(path, x_name, y_name, output)?;

    let caption = surface_caption(
        &system.sys,
        &names,
        &base,
        (xi, yi),
        &out_name,
        (x_name, y_name),
    );
    draw_surface(
        &file,
        SurfacePlot {
            caption,
            x_name: x_name.to_string(),
            y_name: y_name.to_string(),
            out_name: out_name.clone(),
            x_range: (x_min, x_max),
            y_range: (y_min, y_max),
            z_range: (z_lo, z_hi),
            grid,
        },
    )?;
    eprintln!(
        "wrote {} ({resolution} x {resolution} points, {out_name} in [{z_min:.4}, {z_max:.4}])",
        file.display()
    );
    Ok(())
}

/// The file the surface goes to (`--output`, or the default name), its
/// directory created and the font registered.
fn surface_file(
    path: &Path,
    x_name: &str,
    y_name: &str,
    output: Option<PathBuf>,
) -> Result<PathBuf> {
    let file = output.unwrap_or_else(|| default_surface_file(path, x_name, y_name));
    if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    // Text needs a font: the embedded DejaVu Sans, never a system font.
    sim_harness::font::register()?;
    Ok(file)
}

/// The index and name of the output `--output` names (the first output
/// without it).
fn output_of(
    system: &::fuzzy::FuzzySystem,
    path: &Path,
    output_var: Option<&str>,
) -> Result<(usize, String)> {
    let oi = match output_var {
        Some(name) => system
            .outputs()
            .iter()
            .position(|v| v.name == name)
            .with_context(|| format!("{} has no output `{name}`", path.display()))?,
        None => 0,
    };
    let out_name = system
        .outputs()
        .get(oi)
        .map(|v| v.name.clone())
        .context("the system has no output")?;
    Ok((oi, out_name))
}

/// The surface's caption: the system, the output over the two inputs, and
/// the values the other inputs are held at.
fn surface_caption(
    system: &::fuzzy::FuzzySystem,
    names: &[String],
    base: &[f64],
    (xi, yi): (usize, usize),
    out_name: &str,
    (x_name, y_name): (&str, &str),
) -> String {
    let fixed: Vec<String> = names
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != xi && *i != yi)
        .map(|(i, n)| format!("{n} = {}", base[i]))
        .collect();
    format!(
        "{}: {out_name} over {x_name}, {y_name}{}",
        system.name(),
        if fixed.is_empty() {
            String::new()
        } else {
            format!(" ({})", fixed.join(", "))
        }
    )
}

/// Draw `plot` into `file`: SVG for a `.svg` name, a bitmap otherwise.
fn draw_surface(file: &Path, plot: SurfacePlot) -> Result<()> {
    use plotters::prelude::*;

    let is_svg = file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    let size = (960, 640);
    if is_svg {
        plot.draw(SVGBackend::new(file, size).into_drawing_area())
    } else {
        plot.draw(BitMapBackend::new(file, size).into_drawing_area())
    }
    .with_context(|| format!("drawing {}", file.display()))
}

/// The surface's base point: the middle of every input's range, then the
/// `--fix name=value` values (`find` names an input's index).
fn base_point(
    system: &::fuzzy::FuzzySystem,
    fix: &[String],
    find: &dyn Fn(&str) -> Result<usize>,
) -> Result<Vec<f64>> {
    let mut base: Vec<f64> = system
        .inputs()
        .iter()
        .map(|v| {
            let (min, max) = v.range;
            0.5 * (min + max)
        })
        .collect();
    for f in fix {
        let (name, value) = f
            .split_once('=')
            .with_context(|| format!("--fix `{f}` must read name=value"))?;
        let i = find(name.trim())?;
        base[i] = value
            .trim()
            .parse()
            .with_context(|| format!("--fix `{f}`: `{value}` is not a number"))?;
    }
    Ok(base)
}

/// `target/fuzzy/surface-<stem>-<x>-<y>.png`, the surface's file unless
/// `--output` names one.
fn default_surface_file(path: &Path, x_name: &str, y_name: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    PathBuf::from(format!("target/fuzzy/surface-{stem}-{x_name}-{y_name}.png"))
}

/// Output `oi` of `system` on a `resolution` x `resolution` grid over the
/// ranges of inputs `xi` (rows) and `yi` (columns), the others at `base`;
/// the grid and its smallest and largest value.
fn surface_grid(
    system: &mut Loaded,
    base: &[f64],
    (xi, yi, oi): (usize, usize, usize),
    resolution: usize,
) -> Result<(Vec<Vec<f64>>, f64, f64)> {
    let (x_min, x_max) = system.sys.inputs()[xi].range;
    let (y_min, y_max) = system.sys.inputs()[yi].range;
    let step =
        |min: f64, max: f64, k: usize| min + (max - min) * k as f64 / (resolution - 1) as f64;
    let mut out = vec![0.0; system.sys.outputs().len()];
    let mut grid = vec![vec![0.0; resolution]; resolution];
    let (mut z_min, mut z_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, row) in grid.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            let mut x = base.to_vec();
            x[xi] = step(x_min, x_max, i);
            x[yi] = step(y_min, y_max, j);
            system
                .evaluate(&x, &mut out)
                .with_context(|| format!("evaluating at {x:?}"))?;
            *cell = out[oi];
            z_min = z_min.min(out[oi]);
            z_max = z_max.max(out[oi]);
        }
    }
    Ok((grid, z_min, z_max))
}

/// Everything needed to draw one surface.
struct SurfacePlot {
    caption: String,
    x_name: String,
    y_name: String,
    out_name: String,
    x_range: (f64, f64),
    y_range: (f64, f64),
    z_range: (f64, f64),
    /// `grid[i][j]`: output at the i-th x and j-th y grid point.
    grid: Vec<Vec<f64>>,
}

impl SurfacePlot {
    fn resolution(&self) -> usize {
        self.grid.len()
    }

    fn at(&self, axis: (f64, f64), k: usize) -> f64 {
        axis.0 + (axis.1 - axis.0) * k as f64 / (self.resolution() - 1) as f64
    }

    /// Blue (low) -> cyan -> green -> yellow -> red (high).
    fn colour(&self, z: f64) -> plotters::style::RGBColor {
        let (lo, hi) = self.z_range;
        let t = if hi > lo {
            ((z - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let stops = [
            (0.0, (48u8, 18u8, 160u8)),
            (0.35, (30, 150, 200)),
            (0.6, (120, 200, 60)),
            (0.8, (250, 200, 40)),
            (1.0, (200, 30, 30)),
        ];
        let k = stops
            .iter()
            .rposition(|(s, _)| *s <= t)
            .unwrap_or(0)
            .min(stops.len() - 2);
        let ((s0, c0), (s1, c1)) = (stops[k], stops[k + 1]);
        let u = (t - s0) / (s1 - s0);
        let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * u).round() as u8;
        plotters::style::RGBColor(mix(c0.0, c1.0), mix(c0.1, c1.1), mix(c0.2, c1.2))
    }

    fn draw<DB>(
        &self,
        area: plotters::drawing::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB: plotters::backend::DrawingBackend,
        DB::ErrorType: 'static,
    {
        use plotters::prelude::*;
        let n = self.resolution();
        let (x_min, x_max) = self.x_range;
        let (y_min, y_max) = self.y_range;
        let (z_lo, z_hi) = self.z_range;
        area.fill(&WHITE)?;
        let (left, right) = area.split_horizontally(800);
        let mut chart = ChartBuilder::on(&left)
            .caption(&self.caption, ("sans-serif", 18))
            .margin(10)
            .build_cartesian_3d(x_min..x_max, z_lo..z_hi, y_min..y_max)?;
        chart.with_projection(|mut pb| {
            pb.yaw = 0.6;
            pb.pitch = 0.45;
            pb.scale = 0.78;
            pb.into_matrix()
        });
        chart
            .configure_axes()
            .light_grid_style(BLACK.mix(0.1))
            .max_light_lines(4)
            .label_style(("sans-serif", 13))
            .x_formatter(&|v| format!("{v:.2}"))
            .y_formatter(&|v| format!("{v:.2}"))
            .z_formatter(&|v| format!("{v:.2}"))
            .draw()?;
        let lookup = |x: f64, y: f64| -> f64 {
            let i = ((x - x_min) / (x_max - x_min) * (n - 1) as f64).round() as usize;
            let j = ((y - y_min) / (y_max - y_min) * (n - 1) as f64).round() as usize;
            self.grid[i.min(n - 1)][j.min(n - 1)]
        };
        let xs: Vec<f64> = (0..n).map(|k| self.at(self.x_range, k)).collect();
        let ys: Vec<f64> = (0..n).map(|k| self.at(self.y_range, k)).collect();
        let style = |z: &f64| self.colour(*z).filled();
        chart.draw_series(
            SurfaceSeries::xoz(xs.into_iter(), ys.into_iter(), lookup).style_func(&style),
        )?;
        self.draw_axis_titles(&left)?;
        self.draw_colour_bar(&right)?;
        area.present()?;
        Ok(())
    }

    /// The axes' names in the chart's corner (plotters' 3D axes carry no
    /// titles).
    fn draw_axis_titles<DB>(
        &self,
        left: &plotters::drawing::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB: plotters::backend::DrawingBackend,
        DB::ErrorType: 'static,
    {
        use plotters::prelude::*;
        let (_, h) = left.dim_in_pixel();
        let h = h as i32;
        left.draw(&Text::new(
            format!("x (right): {}", self.x_name),
            (16, h - 66),
            ("sans-serif", 15),
        ))?;
        left.draw(&Text::new(
            format!("depth: {}", self.y_name),
            (16, h - 46),
            ("sans-serif", 15),
        ))?;
        left.draw(&Text::new(
            format!("height: {}", self.out_name),
            (16, h - 26),
            ("sans-serif", 15),
        ))?;
        Ok(())
    }

    /// The colour bar beside the chart: the colour scale with five labels
    /// and the output's name.
    fn draw_colour_bar<DB>(
        &self,
        right: &plotters::drawing::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB: plotters::backend::DrawingBackend,
        DB::ErrorType: 'static,
    {
        use plotters::prelude::*;
        let (z_lo, z_hi) = self.z_range;
        let (_, h) = right.dim_in_pixel();
        let top = 70i32;
        let bottom = h as i32 - 70;
        for py in top..bottom {
            let t = (bottom - py) as f64 / (bottom - top) as f64;
            right.draw(&Rectangle::new(
                [(30, py), (60, py + 1)],
                self.colour(z_lo + t * (z_hi - z_lo)).filled(),
            ))?;
        }
        for k in 0..=4 {
            let t = k as f64 / 4.0;
            let py = bottom - (t * (bottom - top) as f64) as i32;
            right.draw(&Text::new(
                format!("{:.2}", z_lo + t * (z_hi - z_lo)),
                (66, py - 7),
                ("sans-serif", 14),
            ))?;
        }
        right.draw(&Text::new(
            self.out_name.clone(),
            (20, top - 30),
            ("sans-serif", 15),
        ))?;
        Ok(())
    }
}
