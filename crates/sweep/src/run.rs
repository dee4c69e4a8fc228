//! `cargo xtask sweep`: the controller comparison as distributions, by Monte
//! Carlo over the plant's uncertainty and the controller's knowledge.
//!
//! Each draw of `configs/sweep.toml` ([`crate::config`]) builds one
//! plant per scenario and runs every chosen controller on it (the same draw
//! for all), in parallel over (draw, scenario) with rayon; a calibrated
//! sweep calibrates each draw's plant once, for all its scenarios. The per-draw table
//! (`draws.csv`), the plan (`manifest.json`) and the summary (`summary.json`,
//! also printed) go to the output directory, with the plots of
//! [`crate::plot`]. `--shard K/N` runs the draws `k` with
//! `k mod N == K`; `cargo xtask sweep merge DIR...` reads the shards' tables
//! and computes the summary from them with the same code, so N shards give
//! the single run's summary to the bit (the table's numbers are written in
//! Rust's shortest round-trip form). `docs/sweeps.md` has the job scripts.

use std::path::{Path, PathBuf};
use std::time::Instant;

use afc::{ControllerKind, ModelError, ReferenceGenerator, Scenario, Setup};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use hal_sim::{Plant, PlantConfig, SimRig};
use hal_traits::ValveOutputs;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use stewart_kin::{InertialParams, Pose};

use crate::config::{Draw, SweepConfig};
pub use crate::manifest::Manifest;
use crate::summary::{self, Record, Summary};

/// Options of `cargo xtask sweep`.
#[derive(Args, Debug, Clone)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    /// `merge DIR...`: combine shard outputs.
    #[command(subcommand)]
    pub cmd: Option<SweepCmd>,
    /// The sweep file.
    #[arg(long, default_value = "configs/sweep.toml")]
    pub sweep: PathBuf,
    /// Config directory (plant, controller, scenarios).
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
    /// Number of draws (overrides `[sweep] draws`).
    #[arg(long)]
    pub draws: Option<u64>,
    /// Base seed (overrides `[sweep] seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Scenario; repeatable (overrides `[sweep] scenarios`).
    #[arg(long = "scenario", value_name = "NAME")]
    pub scenarios: Vec<String>,
    /// Controller; repeatable, or `all` (overrides `[sweep] controllers`).
    #[arg(long = "controller", value_name = "NAME")]
    pub controllers: Vec<String>,
    /// Simulated duration of every scenario, s (long runs; default: each scenario's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Run only the draws k with k mod N == K (K in 0..N).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Run the draws on the nominal calibration.toml (default, unless
    /// `[sweep] calibrated = false`: each draw's plant is calibrated first by
    /// the procedure of `afc-rig calibrate`).
    #[arg(long)]
    pub no_calibrate: bool,
    /// The loop the runs go through: `unsupervised` (default: the plain
    /// loop of the paper comparison) or `supervised` (the rig's runner with
    /// configs/rig.toml `[supervisor]`: a trip stops the run, counted as
    /// failed). Written to `manifest.json`: shards that differ in it are
    /// not merged.
    #[arg(long, value_enum)]
    pub driver: Option<sim_harness::run::DriverKind>,
    /// The outputs.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// Where and how a sweep or a merge reports.
#[derive(Args, Debug, Clone)]
pub struct OutputArgs {
    /// Output directory (default target/sweep/, for a merge target/sweep/merged).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Skip the plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Print the summary as JSON on standard output, nothing else there.
    #[arg(long)]
    pub json: bool,
}

impl OutputArgs {
    /// The output directory: `--out`, else `default`.
    fn dir(&self, default: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from(default))
    }
}

/// Subcommands of `cargo xtask sweep`.
#[derive(Subcommand, Debug, Clone)]
pub enum SweepCmd {
    /// Combine the outputs of `--shard` runs into the summary one run gives.
    Merge(MergeArgs),
}

/// Options of `cargo xtask sweep merge`.
#[derive(Args, Debug, Clone)]
pub struct MergeArgs {
    /// The shards' output directories (each with manifest.json and draws.csv).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// The outputs.
    #[command(flatten)]
    pub output: OutputArgs,
}

fn parse_shard(s: &str) -> Result<(u64, u64)> {
    let (k, n) = s
        .split_once('/')
        .with_context(|| format!("--shard `{s}`: expected K/N, e.g. 0/4"))?;
    let k: u64 = k
        .trim()
        .parse()
        .with_context(|| format!("--shard `{s}`: K"))?;
    let n: u64 = n
        .trim()
        .parse()
        .with_context(|| format!("--shard `{s}`: N"))?;
    if n == 0 || k >= n {
        bail!("--shard `{s}`: need 0 <= K < N");
    }
    Ok((k, n))
}

/// The controllers a name list selects, from every controller `afc` offers.
pub fn select_controllers(names: &[String]) -> Result<Vec<ControllerKind>> {
    if names.iter().any(|n| n == "all") {
        return Ok(ControllerKind::ALL.to_vec());
    }
    let offered: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
    names
        .iter()
        .map(|n| {
            ControllerKind::from_name(n).with_context(|| {
                format!(
                    "controller `{n}`: expected one of {} or all",
                    offered.join(", ")
                )
            })
        })
        .collect()
}

/// Everything a sweep needs, loaded once.
pub struct Plan {
    /// The manifest.
    pub manifest: Manifest,
    /// The sweep file.
    pub config: SweepConfig,
    /// Controllers' setup (nominal knowledge before the draw).
    pub setup: Setup,
    /// plant.toml (the sensors' noise and bandwidths, leg masses, integrator).
    pub plant: PlantConfig,
    /// The scenarios, with their reference generators at t = 0.
    pub scenarios: Vec<(Scenario, ReferenceGenerator)>,
    /// The controllers.
    pub kinds: Vec<ControllerKind>,
    /// The loop every run goes through.
    pub driver: sim_harness::run::Driver,
    /// rig.toml, when each draw is calibrated first (its `[calibration]`).
    pub rig: Option<rig_config::RigConfig>,
    /// Wall time spent calibrating, ns (summed over threads).
    pub calibration_ns: std::sync::atomic::AtomicU64,
    /// Each draw's calibration, made once and shared by its scenarios and
    /// controllers (index: the draw; the calibration plant rests at home at
    /// rig.toml's period, so it depends on the draw only).
    calibrations: Vec<std::sync::OnceLock<Result<afc::Calibration, String>>>,
}

/// The sweep's scenarios `names` from the config directory, each with its
/// reference, `--duration` applied.
fn load_scenarios(
    args: &SweepArgs,
    setup: &Setup,
    names: &[String],
) -> Result<Vec<(Scenario, ReferenceGenerator)>> {
    let mut scenarios = Vec::new();
    for n in names {
        let path = args.configs.join("scenarios").join(format!("{n}.toml"));
        let mut s = Scenario::load(&path)?;
        if let Some(d) = args.duration {
            if !(d > 0.0 && d.is_finite()) {
                bail!("--duration {d}: must be a positive number of seconds");
            }
            s.duration_s = d;
        }
        let r = setup.reference(&s)?;
        scenarios.push((s, r));
    }
    Ok(scenarios)
}

impl Plan {
    /// Load the configs and apply the command-line overrides.
    pub fn load(args: &SweepArgs) -> Result<Self> {
        let mut config = SweepConfig::load(&args.sweep)?;
        config.draws = args.draws.unwrap_or(config.draws);
        config.seed = args.seed.unwrap_or(config.seed);
        if config.draws == 0 {
            bail!("--draws 0: nothing to run");
        }
        if !args.scenarios.is_empty() {
            config.scenarios = args.scenarios.clone();
        }
        if !args.controllers.is_empty() {
            config.controllers = args.controllers.clone();
        }
        let kinds = select_controllers(&config.controllers)?;
        let setup = Setup::load(&args.configs)
            .with_context(|| format!("loading the configs in {}", args.configs.display()))?;
        let plant = PlantConfig::load(args.configs.join("plant.toml"))?;
        let scenarios = load_scenarios(args, &setup, &config.scenarios)?;
        let shard = match &args.shard {
            Some(s) => parse_shard(s)?,
            None => (0, 1),
        };
        let calibrated = config.calibrated && !args.no_calibrate;
        let driver = sim_harness::run::Driver::parse(args.driver, false, &args.configs)?;
        let manifest = Manifest {
            sweep_toml: config.text.clone(),
            seed: config.seed,
            draws: config.draws,
            scenarios: config.scenarios.clone(),
            controllers: kinds.iter().map(|k| k.name().to_string()).collect(),
            duration_s: args.duration,
            calibrated,
            valves_identified: calibrated && setup.calibration.valve.is_some(),
            driver: driver.kind(),
            influence_plots: config.influence_plots,
            shard,
        };
        Ok(Plan {
            manifest,
            setup,
            plant,
            scenarios,
            kinds,
            driver,
            rig: if calibrated {
                Some(sim_harness::calibrate::rig_config(&args.configs)?)
            } else {
                None
            },
            calibration_ns: Default::default(),
            calibrations: (0..config.draws)
                .map(|_| std::sync::OnceLock::new())
                .collect(),
            config,
        })
    }

    /// The controllers' setup for draw `d`: the nominal payload, flow gain
    /// and bulk modulus scaled by the controller's drawn knowledge.
    fn controller_setup(&self, d: &Draw) -> Setup {
        let mut s = self.setup.clone();
        s.platform.payload.theta *= d.ctl_payload_theta_scale;
        s.hydraulics.valve.flow_gain_m3_s_per_sqrt_pa *= d.ctl_flow_gain_scale;
        s.hydraulics.oil.bulk_modulus_pa *= d.ctl_bulk_modulus_scale;
        s
    }

    /// The plant of draw `d`, at rest at `pose`, at `period_s`.
    fn plant(&self, d: &Draw, pose: &Pose, period_s: f64) -> Result<SimRig> {
        let nominal = &self.setup.platform.payload;
        let com =
            nominal.com_m().unwrap_or_default() + nalgebra::Vector3::from(d.payload_com_offset_m);
        let inertia = nominal.inertia_about_com_kg_m2().unwrap_or_default();
        let mut platform = self.setup.platform;
        platform.payload = InertialParams::from_mass_com_inertia(
            d.payload_mass_kg,
            com,
            inertia * d.payload_inertia_scale,
        );
        let mut hyd = self.setup.hydraulics;
        hyd.oil.bulk_modulus_pa *= d.bulk_modulus_scale;
        hyd.supply.supply_pa *= d.supply_pressure_scale;
        let mut cfg = self.plant;
        cfg.hydraulics_per_leg.flow_gain_scale = d.flow_gain_scale;
        cfg.hydraulics_per_leg.leakage_scale = d.leakage_scale;
        cfg.hydraulics_per_leg.coulomb_friction_scale = d.coulomb_friction_scale;
        let cal = &self.setup.calibration.lvdt;
        for i in 0..6 {
            cfg.lvdt.gain_m_per_v[i] = cal.gain_m_per_v[i] * d.lvdt_gain_scale[i];
            cfg.lvdt.offset_m[i] = cal.offset_m[i] + d.lvdt_offset_m[i];
        }
        cfg.seed = d.noise_seed;
        let plant = Plant::from_configs_at_rest(&platform, &hyd, &cfg, pose)?;
        let mut sim = SimRig::new(plant, &cfg)?;
        sim.set_period_s(period_s)?;
        Ok(sim)
    }

    /// Draw `k`'s calibration (`d` the draw, `setup` its controllers' setup):
    /// the procedure of `afc-rig calibrate` on the drawn plant at rest at
    /// home, then, when the setting's calibration holds identified valves
    /// (`[valve]`, what `[actuator] valve_model = "identified"` uses), the
    /// valve identification on the drawn plant ([`Plan::identify_valves`]);
    /// run once per draw (the first scenario to ask runs it, the others
    /// wait for it and share the result: the same plant truth gives the same
    /// calibration). Without `rig` (not calibrated) it is `setup`'s own.
    fn calibration(&self, k: u64, d: &Draw, setup: &Setup) -> Result<afc::Calibration, String> {
        let Some(cfg) = &self.rig else {
            return Ok(setup.calibration.clone());
        };
        let make = || {
            let t0 = Instant::now();
            let home = self.setup.platform.geometry.home();
            let c = self
                .plant(d, &home, cfg.realtime.period_s)
                .and_then(|cal_sim| sim_harness::calibrate::calibrate_sim(setup, cfg, cal_sim))
                .map_err(|e| format!("calibration: {e:#}"))
                .and_then(|c| {
                    self.identify_valves(d, setup, c.calibration, cfg.realtime.period_s)
                        .map_err(|e| format!("valve identification: {e:#}"))
                });
            self.calibration_ns.fetch_add(
                t0.elapsed().as_nanos() as u64,
                std::sync::atomic::Ordering::Relaxed,
            );
            c
        };
        match self.calibrations.get(k as usize) {
            Some(cell) => cell.get_or_init(make).clone(),
            None => make(),
        }
    }

    /// `cal` with draw `d`'s valves identified on its own plant at rest at
    /// home (`afc::valve_id::identify`, as `afc-rig identify` and `cargo
    /// xtask tune identify` run it, at `period_s`), as a user identifies each
    /// rig's valves before its runs, when the setting's calibration has
    /// identified valves; else `cal` unchanged.
    fn identify_valves(
        &self,
        d: &Draw,
        setup: &Setup,
        mut cal: afc::Calibration,
        period_s: f64,
    ) -> Result<afc::Calibration> {
        if setup.calibration.valve.is_none() {
            return Ok(cal);
        }
        let mut sim = self.plant(d, &self.setup.platform.geometry.home(), period_s)?;
        sim.set_valve_enable(true)
            .context("switching the valves on")?;
        let believed = setup.nominal_actuator(&setup.settings.model_error);
        let settings = afc::ValveIdSettings::default();
        cal.valve = Some(afc::valve_id::identify(
            &mut sim, &cal, &believed, &settings,
        )?);
        Ok(cal)
    }

    /// Every controller on scenario `si` of draw `k`: one record each.
    pub fn run_draw(&self, k: u64, si: usize) -> Vec<Record> {
        let d = self.config.draw(k);
        let (scenario, reference) = &self.scenarios[si];
        let mut r0 = *reference;
        let plant = r0
            .pose_at(0.0)
            .map_err(|e| anyhow::anyhow!("start pose: {e}"))
            .and_then(|(q0, _, _)| self.plant(&d, &Pose::from_vector(&q0), scenario.period_s))
            .map_err(|e| anyhow::anyhow!("plant: {e:#}"));
        let mut setup = self.controller_setup(&d);
        let plant = plant.and_then(|sim| {
            if self.rig.is_some() {
                setup.calibration = self
                    .calibration(k, &d, &setup)
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
            }
            Ok(sim)
        });
        self.kinds
            .iter()
            .map(|&kind| {
                let t0 = Instant::now();
                let run = plant
                    .as_ref()
                    .map_err(|e| anyhow::anyhow!("{e:#}"))
                    .and_then(|sim| {
                        sim_harness::run::run_on(
                            &setup,
                            scenario,
                            kind,
                            &ModelError::NONE,
                            sim.clone(),
                            *reference,
                            &self.driver,
                        )
                    });
                let mut rec = Record::new(&d, &scenario.name, kind.name(), scenario.period_s);
                match run {
                    Ok(data) => rec.set_metrics(&data.metrics),
                    Err(e) => rec.fail(&format!("{e:#}")),
                }
                rec.wall_s = t0.elapsed().as_secs_f64();
                rec
            })
            .collect()
    }

    /// Run this shard's draws in parallel (a progress bar unless `quiet`).
    pub fn execute(&self, quiet: bool) -> Vec<Record> {
        let jobs: Vec<(u64, usize)> = self
            .manifest
            .shard_draws()
            .flat_map(|k| (0..self.scenarios.len()).map(move |s| (k, s)))
            .collect();
        let bar = if quiet {
            ProgressBar::hidden()
        } else {
            let b = ProgressBar::new(jobs.len() as u64);
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{bar:30}] {pos}/{len} draw-scenarios ({per_sec}, eta {eta}) {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        };
        let out: Vec<Vec<Record>> = jobs
            .par_iter()
            .map(|&(k, s)| {
                let r = self.run_draw(k, s);
                bar.inc(1);
                r
            })
            .collect();
        bar.finish_and_clear();
        out.into_iter().flatten().collect()
    }
}

/// Write the manifest, the table and the summary into `out`.
fn write_outputs(out: &Path, m: &Manifest, recs: &[Record], s: &Summary) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mp = out.join("manifest.json");
    std::fs::write(&mp, serde_json::to_string_pretty(m)?)
        .with_context(|| format!("writing {}", mp.display()))?;
    summary::write_csv(&out.join("draws.csv"), recs)?;
    let sp = out.join("summary.json");
    std::fs::write(&sp, serde_json::to_string_pretty(s)?)
        .with_context(|| format!("writing {}", sp.display()))?;
    Ok(())
}

fn report(
    out: &Path,
    m: &Manifest,
    s: &Summary,
    recs: &[Record],
    plots: bool,
    json: bool,
) -> Result<()> {
    let files = if plots {
        crate::plot::plot_all(out, s, recs, m.influence_plots)?
    } else {
        vec![]
    };
    if json {
        println!("{}", serde_json::to_string_pretty(s)?);
        return Ok(());
    }
    print!("{}", summary::render(s));
    println!("loop: {} (--driver)", m.driver);
    println!(
        "files: {0}/draws.csv, {0}/summary.json, {0}/manifest.json",
        out.display()
    );
    for f in files {
        println!("plot: {}", f.display());
    }
    Ok(())
}

/// Entry point.
pub fn run(args: SweepArgs) -> Result<()> {
    if let Some(SweepCmd::Merge(m)) = args.cmd {
        return merge_cmd(m);
    }
    let plan = Plan::load(&args)?;
    let out = args.output.dir("target/sweep");
    let t0 = Instant::now();
    let cpu0 = cpu_time_s();
    let recs = plan.execute(args.output.json);
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_time_s() - cpu0;
    let summary = summary::summarise(&plan.manifest, &recs);
    write_outputs(&out, &plan.manifest, &recs, &summary)?;
    report(
        &out,
        &plan.manifest,
        &summary,
        &recs,
        !args.output.no_plots,
        args.output.json,
    )?;
    if !args.output.json {
        let sim_s: f64 = plan
            .scenarios
            .iter()
            .map(|(s, _)| s.duration_s)
            .sum::<f64>()
            * plan.kinds.len() as f64
            * plan.manifest.shard_draws().count() as f64;
        println!(
            "{} runs, {sim_s:.0} s simulated in {wall:.1} s wall, {cpu:.1} s CPU ({:.0} simulated s per CPU s, {} threads)",
            recs.len(),
            sim_s / cpu.max(1e-9),
            rayon::current_num_threads()
        );
        if plan.rig.is_some() {
            let n = plan.manifest.shard_draws().count();
            let cal = plan
                .calibration_ns
                .load(std::sync::atomic::Ordering::Relaxed) as f64
                * 1e-9;
            println!(
                "calibration (afc-rig calibrate on each drawn plant, once per draw for all its scenarios and controllers; --no-calibrate to skip): {cal:.1} s over threads, {:.2} s per draw",
                cal / n.max(1) as f64
            );
        }
    }
    all_completed(&recs)
}

/// `Err` counting the runs that stopped before their end (their rows in
/// `draws.csv` say why): the command then exits non-zero.
fn all_completed(recs: &[Record]) -> Result<()> {
    let stopped: Vec<&Record> = recs.iter().filter(|r| !r.completed).collect();
    match stopped.first() {
        None => Ok(()),
        Some(r) => anyhow::bail!(
            "{} of {} runs stopped before the end (first: draw {} {} / {}: {}); see `failure` in draws.csv",
            stopped.len(),
            recs.len(),
            r.k,
            r.scenario,
            r.controller,
            r.failure
        ),
    }
}

/// Read shard directories and summarise them as one sweep.
pub fn merge(dirs: &[PathBuf]) -> Result<(Manifest, Vec<Record>)> {
    let mut manifests = Vec::new();
    let mut recs = Vec::new();
    for d in dirs {
        let mp = d.join("manifest.json");
        let text =
            std::fs::read_to_string(&mp).with_context(|| format!("reading {}", mp.display()))?;
        let m: Manifest =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", mp.display()))?;
        recs.extend(summary::read_csv(&d.join("draws.csv"))?);
        manifests.push((d, m));
    }
    let (d0, first) = &manifests[0];
    let n = first.shard.1;
    let mut seen = vec![None::<&PathBuf>; n as usize];
    for (d, m) in &manifests {
        if !first.same_plan(m) {
            bail!(
                "{} and {} ran different sweeps (sweep.toml, seed, draws, scenarios, controllers, duration or driver differ)",
                d0.display(),
                d.display()
            );
        }
        if m.shard.1 != n {
            bail!(
                "{}: shard {}/{}, expected one of N = {n}",
                d.display(),
                m.shard.0,
                m.shard.1
            );
        }
        if let Some(prev) = seen[m.shard.0 as usize].replace(d) {
            bail!(
                "shard {}/{n} given twice: {} and {}",
                m.shard.0,
                prev.display(),
                d.display()
            );
        }
    }
    let missing: Vec<String> = (0..n)
        .filter(|&k| seen[k as usize].is_none())
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        bail!("shards missing: {}", missing.join(", "));
    }
    let manifest = Manifest {
        shard: (0, 1),
        ..first.clone()
    };
    summary::sort_records(&manifest, &mut recs);
    let expected = manifest.draws as usize * manifest.scenarios.len() * manifest.controllers.len();
    if recs.len() != expected {
        bail!(
            "the shards hold {} runs, the sweep has {expected}",
            recs.len()
        );
    }
    Ok((manifest, recs))
}

fn merge_cmd(args: MergeArgs) -> Result<()> {
    let (manifest, recs) = merge(&args.dirs)?;
    let out = args.output.dir("target/sweep/merged");
    let summary = summary::summarise(&manifest, &recs);
    write_outputs(&out, &manifest, &recs, &summary)?;
    report(
        &out,
        &manifest,
        &summary,
        &recs,
        !args.output.no_plots,
        args.output.json,
    )?;
    all_completed(&recs)
}

/// CPU time of this process (all threads), s; 0 where unknown.
fn cpu_time_s() -> f64 {
    // /proc/self/stat fields 14 and 15: utime and stime in clock ticks (100 Hz on Linux).
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            let u: f64 = f.get(11)?.parse().ok()?;
            let k: f64 = f.get(12)?.parse().ok()?;
            Some((u + k) / 100.0)
        })
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_harness::run::DriverKind;

    fn args(out: &Path, shard: Option<&str>) -> SweepArgs {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        SweepArgs {
            cmd: None,
            sweep: root.join("configs/sweep.toml"),
            configs: root.join("configs"),
            draws: Some(4),
            seed: None,
            scenarios: vec!["paper-sine".into()],
            controllers: vec!["all".into()],
            duration: Some(1.0),
            shard: shard.map(String::from),
            no_calibrate: false,
            driver: None,
            output: OutputArgs {
                out: Some(out.to_path_buf()),
                no_plots: true,
                json: true,
            },
        }
    }

    fn run_to(out: &Path, shard: Option<&str>) -> (Manifest, Vec<Record>) {
        let plan = Plan::load(&args(out, shard)).unwrap();
        let recs = plan.execute(true);
        let s = summary::summarise(&plan.manifest, &recs);
        write_outputs(out, &plan.manifest, &recs, &s).unwrap();
        (plan.manifest, recs)
    }

    #[test]
    fn three_shards_merged_equal_one_run_to_the_bit() {
        let tmp = tempfile::tempdir().unwrap();
        let (m, single) = run_to(&tmp.path().join("one"), None);
        assert_eq!(single.len(), 4 * ControllerKind::ALL.len());
        let dirs: Vec<PathBuf> = (0..3)
            .map(|k| {
                let d = tmp.path().join(format!("s{k}"));
                run_to(&d, Some(&format!("{k}/3")));
                d
            })
            .collect();
        let (mm, merged) = merge(&dirs).unwrap();
        assert_eq!(mm, m);
        let a = serde_json::to_string(&summary::summarise(&m, &single)).unwrap();
        let b = serde_json::to_string(&summary::summarise(&mm, &merged)).unwrap();
        assert_eq!(a, b);
        // The summary holds numbers (the runs completed), not only counts.
        let s = summary::summarise(&m, &single);
        assert!(s.groups.iter().all(|g| g.completed == 4), "{s:?}");
        assert!(s.groups[0].leg_error_rms_mm.median > 0.0);
        // Missing and doubled shards are refused.
        let e = merge(&dirs[..2]).unwrap_err().to_string();
        assert!(e.contains("missing: 2/3"), "{e}");
        let e = merge(&[dirs[0].clone(), dirs[0].clone(), dirs[2].clone()]).unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
    }

    /// Shards on the supervised runner merge to the supervised run's
    /// summary to the bit; a shard on the plain loop is refused with them.
    #[test]
    fn supervised_shards_merge_to_the_bit_and_not_with_unsupervised_ones() {
        let tmp = tempfile::tempdir().unwrap();
        let run = |name: &str, shard: Option<&str>, driver: DriverKind| {
            let out = tmp.path().join(name);
            let a = SweepArgs {
                driver: Some(driver),
                ..args(&out, shard)
            };
            let plan = Plan::load(&a).unwrap();
            let recs = plan.execute(true);
            let s = summary::summarise(&plan.manifest, &recs);
            write_outputs(&out, &plan.manifest, &recs, &s).unwrap();
            (out, plan.manifest, recs)
        };
        let (_, m, single) = run("one", None, DriverKind::Supervised);
        assert_eq!(m.driver, DriverKind::Supervised);
        let (d0, ..) = run("s0", Some("0/2"), DriverKind::Supervised);
        let (d1, ..) = run("s1", Some("1/2"), DriverKind::Supervised);
        let (u1, ..) = run("u1", Some("1/2"), DriverKind::Unsupervised);
        let (mm, merged) = merge(&[d0.clone(), d1]).unwrap();
        assert_eq!(mm, m);
        let a = serde_json::to_string(&summary::summarise(&m, &single)).unwrap();
        let b = serde_json::to_string(&summary::summarise(&mm, &merged)).unwrap();
        assert_eq!(a, b);
        let e = merge(&[d0, u1]).unwrap_err().to_string();
        assert!(e.contains("driver"), "{e}");
    }

    #[test]
    fn a_plant_that_cannot_hold_is_a_counted_failure() {
        let tmp = tempfile::tempdir().unwrap();
        let mut plan = Plan::load(&args(tmp.path(), None)).unwrap();
        plan.config.plant.supply_pressure_scale = crate::config::Dist::Fixed(0.05);
        plan.kinds = vec![ControllerKind::Pid];
        plan.manifest.controllers = vec!["pid".into()];
        let recs = plan.run_draw(0, 0);
        assert!(!recs[0].completed);
        assert!(recs[0].failure.starts_with("plant:"), "{}", recs[0].failure);
        let s = summary::summarise(&plan.manifest, &recs);
        assert_eq!(s.groups[0].failures.values().sum::<usize>(), 1);
    }

    #[test]
    fn shards_are_checked() {
        assert_eq!(parse_shard("2/3").unwrap(), (2, 3));
        assert!(parse_shard("3/3").is_err());
        assert!(parse_shard("1-3").is_err());
        assert!(select_controllers(&["nope".into()]).is_err());
        assert_eq!(
            select_controllers(&["all".into()]).unwrap(),
            ControllerKind::ALL.to_vec()
        );
    }

    /// The rig's polarity test on the drawn plants of configs/sweep.toml
    /// (their legs drift each its own way on the valves' null, which the
    /// test measures and takes out): every draw passes, and a sign-flipped
    /// LVDT on a drawn plant is still refused, naming the leg. With the
    /// test, each calibration starts from where the pulses left the legs,
    /// so the calibrations (and the sweep's figures) differ from those made
    /// without it: the sweeps keep `Wiring::ByConstruction`.
    #[test]
    fn the_polarity_test_passes_on_drawn_plants_and_still_refuses_a_flipped_lvdt() {
        use rig_loop::polarity::Wiring;
        use sim_harness::calibrate::calibrate_sim_wired;
        let tmp = tempfile::tempdir().unwrap();
        let plan = Plan::load(&args(tmp.path(), None)).unwrap();
        let cfg = plan.rig.as_ref().unwrap();
        let period = cfg.realtime.period_s;
        let home = plan.setup.platform.geometry.home();
        let mut changed = 0.0f64;
        for k in 0..6 {
            let d = plan.config.draw(k);
            let setup = plan.controller_setup(&d);
            let sim = plan.plant(&d, &home, period).unwrap();
            let tested = calibrate_sim_wired(&setup, cfg, sim.clone(), Wiring::Test)
                .unwrap_or_else(|e| panic!("draw {k}: {e:#}"));
            let plain = calibrate_sim_wired(&setup, cfg, sim, Wiring::ByConstruction).unwrap();
            // The test ran: it took its periods (0.4-0.6 s) before the sweep.
            let extra_s = tested.simulated_s - plain.simulated_s;
            assert!(extra_s > 0.3, "draw {k}: {extra_s} s");
            for i in 0..6 {
                let (a, b) = (&tested.calibration.lvdt, &plain.calibration.lvdt);
                changed = changed.max((a.offset_m[i] - b.offset_m[i]).abs());
            }
            eprintln!("draw {k}: the polarity test passed, {extra_s:.3} s");
        }
        eprintln!(
            "largest change of an LVDT offset by the test: {:.4} mm",
            changed * 1e3
        );
        // A sign-flipped LVDT on leg 2 of draw 0, reading its rest length
        // right: l = -g x + (2 l0 - o) for the true l = g x + o.
        let d = plan.config.draw(0);
        let setup = plan.controller_setup(&d);
        let mut flipped = Plan::load(&args(tmp.path(), None)).unwrap();
        let l0 = plan
            .plant(&d, &home, period)
            .unwrap()
            .plant()
            .legs()
            .lengths_m[1];
        // (the drawn truth is the nominal law with the draw's errors)
        let lvdt = &mut flipped.setup.calibration.lvdt;
        let o = lvdt.offset_m[1] + d.lvdt_offset_m[1];
        lvdt.gain_m_per_v[1] = -lvdt.gain_m_per_v[1];
        lvdt.offset_m[1] = 2.0 * l0 - o - d.lvdt_offset_m[1];
        let sim = flipped.plant(&d, &home, period).unwrap();
        let e = calibrate_sim_wired(&setup, cfg, sim, Wiring::Test).unwrap_err();
        let e = format!("{e:#}");
        assert!(e.contains("leg 2 moved") && e.contains("reversed"), "{e}");
    }

    fn copy_dir(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            let (src, dst) = (e.path(), to.join(e.file_name()));
            if src.is_dir() {
                copy_dir(&src, &dst);
            } else {
                std::fs::copy(&src, &dst).unwrap();
            }
        }
    }

    /// The users' setting (identified valves, `configs/tuned/`): each drawn
    /// plant's valves are identified on that plant, so the calibration of a
    /// draw holds its own flow gains (within the identification's few % of
    /// the drawn truth: within 1.6 % on the nominal plant, `cargo xtask tune
    /// identify`; the drawn leakage, friction and supply pressure add to it),
    /// not the nominal plant's that the users' file holds.
    #[test]
    fn a_users_sweep_identifies_each_drawn_plants_valves() {
        let tmp = tempfile::tempdir().unwrap();
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let dir = tmp.path().join("configs");
        copy_dir(&root, &dir);
        for f in ["controller.toml", "calibration.toml"] {
            std::fs::copy(root.join("tuned").join(f), dir.join(f)).unwrap();
        }
        let mut a = args(&tmp.path().join("out"), None);
        a.configs = dir;
        let plan = Plan::load(&a).unwrap();
        // Recorded, so `sweep merge` refuses to mix such shards with others.
        assert!(plan.manifest.valves_identified);
        let nominal = plan.setup.calibration.valve.unwrap();
        let kq = plan.setup.hydraulics.valve.flow_gain_m3_s_per_sqrt_pa;
        let (mut worst_draw, mut worst_nominal) = (0.0f64, 0.0f64);
        for k in 0..2 {
            let d = plan.config.draw(k);
            let cal = plan.calibration(k, &d, &plan.controller_setup(&d)).unwrap();
            let id = cal.valve.expect("the draw's valves");
            for i in 0..6 {
                let truth = kq * d.flow_gain_scale[i];
                for (got, file) in [
                    (id.flow_gain_extend[i], nominal.flow_gain_extend[i]),
                    (id.flow_gain_retract[i], nominal.flow_gain_retract[i]),
                ] {
                    worst_draw = worst_draw.max((got / truth - 1.0).abs());
                    worst_nominal = worst_nominal.max((file / truth - 1.0).abs());
                }
            }
        }
        eprintln!(
            "flow gains against the drawn plants: identified per draw within {:.2} %, the users' file's within {:.2} %",
            worst_draw * 100.0,
            worst_nominal * 100.0
        );
        assert!(worst_draw < 0.05, "{worst_draw}");
        assert!(
            worst_nominal > 2.0 * worst_draw,
            "{worst_nominal} {worst_draw}"
        );
    }
}
