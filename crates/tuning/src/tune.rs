//! `cargo xtask tune`: tune the controllers as their users would.
//!
//! - `identify`: the valve identification ([`afc::valve_id::identify`]) on the
//!   simulated plant at its home pose, written as a calibration file (the
//!   nominal sensor calibration plus a `[valve]` section);
//! - `pid` / `afc` / `adaptive`: feed-forward and model on the identified
//!   valves (`[actuator] valve_model = "identified"`), then the controller's
//!   free gains by a bounded pattern search over the tuning scenarios that
//!   keeps a 6 dB gain margin ([`crate::margin`]), written as a controller
//!   config;
//! - `margin`: every controller's gain margin ([`crate::margin`]);
//! - `grid`: the PID grid over Kp, Ki, Kd and feed-forward on the datasheet
//!   model (the check that the procedure's PID is near the best one).
//!
//! Every candidate runs on the rig's supervised runner (`configs/rig.toml`
//! `[supervisor]`): one that trips a limit fails as one that diverges. The
//! margin runs on the plain loop ([`crate::margin::ringing`]).
//!
//! The method and its figures: `docs/controller.md` "Tuning", `docs/results.md`.

use std::path::{Path, PathBuf};

use afc::{
    Calibration, ControllerKind, ControllerSettings, Scenario, Setup, ValveIdSettings, ValveModel,
};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use hal_sim::SimRig;
use hal_traits::ValveOutputs;
use rayon::prelude::*;

use crate::margin::{self, GainMargin};
use sim_harness::run as sim;

/// Options of `cargo xtask tune`.
#[derive(Args, Debug, Clone)]
pub struct TuneArgs {
    #[command(subcommand)]
    what: What,
    /// Config directory (plant, geometry, shipped controller.toml).
    #[arg(long, global = true, default_value = "configs")]
    configs: PathBuf,
}

#[derive(Subcommand, Debug, Clone)]
enum What {
    /// Identify the simulated plant's valves; write a calibration file.
    Identify {
        /// Output calibration file.
        #[arg(long, default_value = "configs/tuned/calibration.toml")]
        out: PathBuf,
    },
    /// Tune a controller (pid, afc or adaptive) on the identified valves.
    #[command(name = "pid")]
    Pid(TuneOne),
    /// Tune the AFC's fuzzy term (gain, scale, low-pass), its force gain and
    /// the adaptive law's K_D, Lambda and Gamma (shared with the adaptive
    /// baseline, which then runs on them).
    #[command(name = "afc")]
    Afc(TuneOne),
    /// Tune the adaptive law's force gain, K_D, Lambda and Gamma (shared
    /// with the AFC: for a config that runs the adaptive baseline only).
    #[command(name = "adaptive")]
    Adaptive(TuneOne),
    /// Every controller's gain margin: the loop-gain multiplier on the valve
    /// commands at which the kick's ringing stops dying out.
    Margin {
        /// Controller: afc, adaptive, pid, afc-gain, backstepping or all.
        #[arg(long, default_value = "all")]
        controller: String,
        /// Controller config instead of `<configs>/controller.toml` (e.g.
        /// the users' setting, `configs/tuned/controller.toml`).
        #[arg(long, value_name = "FILE")]
        controller_config: Option<PathBuf>,
        /// Calibration instead of `<configs>/calibration.toml` (e.g.
        /// `configs/tuned/calibration.toml`).
        #[arg(long, value_name = "FILE")]
        calibration: Option<PathBuf>,
        /// Instead of the search: the kick at these multipliers, dB
        /// (repeatable; e.g. `--at -6 --at 0 --at 3`).
        #[arg(long = "at", value_name = "DB", allow_hyphen_values = true)]
        at_db: Vec<f64>,
    },
    /// The PID grid over Kp, Ki, Kd, feed-forward on the datasheet model.
    Grid {
        /// Also evaluate this tuned controller config (with --calibration).
        #[arg(long)]
        compare: Option<PathBuf>,
        /// Calibration file for --compare.
        #[arg(long, default_value = "configs/tuned/calibration.toml")]
        calibration: PathBuf,
    },
}

/// Options of one controller's tuning.
#[derive(Args, Debug, Clone)]
struct TuneOne {
    /// Calibration file with the identified valves.
    #[arg(long, default_value = "configs/tuned/calibration.toml")]
    calibration: PathBuf,
    /// Controller config to start from (and to update; created from the
    /// shipped one if missing).
    #[arg(long, default_value = "configs/tuned/controller.toml")]
    out: PathBuf,
}

/// The tuning scenarios (the two the tuning set holds: sine and multi-axis).
pub const TUNING_SCENARIOS: [&str; 2] = ["paper-sine", "multi-axis"];

/// Entry point.
pub fn run(args: TuneArgs) -> Result<()> {
    match &args.what {
        What::Identify { out } => identify(&args.configs, out),
        What::Pid(t) => tune(&args.configs, t, ControllerKind::Pid),
        What::Afc(t) => tune(&args.configs, t, ControllerKind::Afc),
        What::Adaptive(t) => tune(&args.configs, t, ControllerKind::Adaptive),
        What::Grid {
            compare,
            calibration,
        } => grid(&args.configs, compare.as_deref(), calibration),
        What::Margin {
            controller,
            controller_config,
            calibration,
            at_db,
        } => print_margins(
            &args.configs,
            controller,
            (controller_config.as_deref(), calibration.as_deref()),
            at_db,
        ),
    }
}

fn identify(configs: &Path, out: &Path) -> Result<()> {
    let setup = Setup::load(configs)
        .with_context(|| format!("loading the configs in {}", configs.display()))?;
    let mut rig = SimRig::from_config_dir(configs, None)
        .with_context(|| format!("building the simulated plant from {}", configs.display()))?;
    rig.set_valve_enable(true)
        .context("switching the valves on")?;
    // The controller's belief before identification: the datasheet with the
    // model error (20 % low).
    let believed = setup.nominal_actuator(&setup.settings.model_error);
    let id = afc::valve_id::identify(
        &mut rig,
        &setup.calibration,
        &believed,
        &ValveIdSettings::default(),
    )
    .context("valve identification on the simulated plant")?;
    let truth = rig.config().hydraulics_per_leg.flow_gain_scale;
    let kq_true = setup.hydraulics.valve.flow_gain_m3_s_per_sqrt_pa;
    let kq_believed = believed.params().valve.flow_gain_m3_s_per_sqrt_pa;
    println!(
        "leg  Kq extend (1e-7)  +-1s   Kq retract (1e-7)  +-1s   plant (1e-7)  err ext %  err ret %  believed (1e-7)  null V  deadband V"
    );
    let mut worst = 0.0_f64;
    for (leg, scale) in truth.iter().enumerate() {
        let t = kq_true * scale;
        let (e, r) = (
            id.flow_gain_extend[leg] / t - 1.0,
            id.flow_gain_retract[leg] / t - 1.0,
        );
        worst = worst.max(e.abs()).max(r.abs());
        println!(
            "{:>3}  {:>16.4}  {:.4}  {:>17.4}  {:.4}  {:>12.4}  {:>+9.2}  {:>+9.2}  {:>15.4}  {:>6.3}  {:>10.3}",
            leg + 1,
            id.flow_gain_extend[leg] * 1e7,
            id.flow_gain_extend_sigma[leg] * 1e7,
            id.flow_gain_retract[leg] * 1e7,
            id.flow_gain_retract_sigma[leg] * 1e7,
            t * 1e7,
            e * 100.0,
            r * 100.0,
            kq_believed * 1e7,
            id.null_offset_v[leg],
            id.deadband_v[leg]
        );
    }
    println!("largest error against the plant: {:.2} %", worst * 100.0);
    write_calibration(configs, out, &id)
}

/// Write to `out` the calibration in `configs` with the identified valves
/// `id`, checked to load back.
fn write_calibration(
    configs: &Path,
    out: &Path,
    id: &afc::valve_id::ValveIdentification,
) -> Result<()> {
    let base_path = configs.join("calibration.toml");
    let base = std::fs::read_to_string(&base_path)
        .with_context(|| format!("reading {}", base_path.display()))?;
    let base = base.replacen(
        "source = \"nominal\"",
        "source = \"cargo xtask tune identify (hal-sim)\"",
        1,
    );
    let text = format!("{base}\n{}", afc::valve_section_toml(id));
    Calibration::from_toml_str(&text, &out.display().to_string())
        .context("the written calibration does not load back")?;
    write(out, &text)?;
    println!("wrote {}", out.display());
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// One free gain of a controller: name (the config key), bounds, and how it
/// is read and written in the settings.
#[derive(Clone, Copy)]
struct Knob {
    section: &'static str,
    key: &'static str,
    lo: f64,
    hi: f64,
    get: fn(&ControllerSettings) -> f64,
    set: fn(&mut ControllerSettings, f64),
    /// The key's TOML value when it is not the scalar `get` (an array).
    toml: Option<fn(&ControllerSettings) -> String>,
}

impl Knob {
    /// The value to write for this knob.
    fn toml_value(&self, s: &ControllerSettings) -> String {
        match self.toml {
            Some(f) => f(s),
            None => format!("{:.6}", (self.get)(s)),
        }
    }
}

/// A knob on the plain field `section.key` of the settings (the TOML's
/// section and key of the same names), tuned within `lo..=hi`.
macro_rules! knob {
    ($section:ident . $key:ident, $lo:expr, $hi:expr) => {
        Knob {
            section: stringify!($section),
            key: stringify!($key),
            lo: $lo,
            hi: $hi,
            get: |s| s.$section.$key,
            set: |s, v| s.$section.$key = v,
            toml: None,
        }
    };
}

fn knobs(kind: ControllerKind) -> Vec<Knob> {
    match kind {
        ControllerKind::Pid => vec![
            knob!(pid.kp_v_per_m, 5.0, 400.0),
            knob!(pid.ki_v_per_m_s, 0.0, 5000.0),
            knob!(pid.kd_v_s_per_m, 0.0, 10.0),
        ],
        ControllerKind::Afc => vec![
            knob!(fuzzy.gain_v, 0.0, 5.0),
            knob!(fuzzy.sigma_ref_m, 5e-4, 0.05),
            FUZZY_LOWPASS,
            FORCE_GAIN,
            SLOTINE_LI_DAMPING,
            SLOTINE_LI_LAMBDA,
            ADAPTATION_GAIN,
        ],
        _ => vec![
            FORCE_GAIN,
            SLOTINE_LI_DAMPING,
            SLOTINE_LI_LAMBDA,
            ADAPTATION_GAIN,
        ],
    }
}

/// An array key of `[adaptive]` tuned as one scale on its entries (their
/// ratios stay those of the starting file): the knob's value is the first
/// entry.
macro_rules! array_knob {
    ($field:ident, $key:literal, $lo:expr, $hi:expr) => {
        Knob {
            section: "adaptive",
            key: $key,
            lo: $lo,
            hi: $hi,
            get: |s| s.adaptive.gains.$field[0],
            set: |s, v| {
                let k0 = s.adaptive.gains.$field[0];
                if k0 > 0.0 {
                    s.adaptive.gains.$field *= v / k0;
                }
            },
            toml: Some(|s| {
                let v: Vec<String> = s
                    .adaptive
                    .gains
                    .$field
                    .iter()
                    .map(|x| format!("{x:?}"))
                    .collect();
                format!("[{}]", v.join(", "))
            }),
        }
    };
}

/// `K_D` of the Slotine-Li law (afc, adaptive and the others on it), as
/// one scale: the knob's value is the surge entry, N s/m.
const SLOTINE_LI_DAMPING: Knob = array_knob!(kd, "kd", 50.0, 16000.0);

/// `Lambda` of the Slotine-Li law (`s = q_dot_hat - q_dot_d + Lambda e`),
/// one scale on its six entries: the surge entry, 1/s. Above 40/s the
/// position loop it closes through the motion term reaches the surge/sway
/// mode's band.
const SLOTINE_LI_LAMBDA: Knob = array_knob!(lambda_per_s, "lambda_per_s", 1.0, 40.0);

/// `Gamma` of the adaptation law (15), one scale on its ten entries: the
/// mass entry.
const ADAPTATION_GAIN: Knob = array_knob!(gamma, "gamma", 1.0, 20000.0);

/// The top of the fuzzy low-pass's search, Hz: the search reads "no
/// filter" (`lowpass_hz = 0`) as this corner and writes it back as 0.
const LOWPASS_OFF_HZ: f64 = 45.0;

/// `[fuzzy] lowpass_hz` searched on its corner, from "no filter" down by
/// factors (0 means no filter, not the heaviest one, so it cannot be a
/// point of a multiplicative search).
const FUZZY_LOWPASS: Knob = Knob {
    section: "fuzzy",
    key: "lowpass_hz",
    lo: 1.0,
    hi: LOWPASS_OFF_HZ,
    get: |s| {
        if s.fuzzy.lowpass_hz == 0.0 {
            LOWPASS_OFF_HZ
        } else {
            s.fuzzy.lowpass_hz
        }
    },
    set: |s, v| s.fuzzy.lowpass_hz = if v >= LOWPASS_OFF_HZ { 0.0 } else { v },
    toml: Some(|s| format!("{:.6}", s.fuzzy.lowpass_hz)),
};

const FORCE_GAIN: Knob = knob!(actuator.force_gain_per_s, 5.0, 100.0);

/// One evaluation: per tuning scenario, the measured leg RMS (mm) and the
/// payload's acceleration above 5 Hz on its worst axis (mg).
#[derive(Debug, Clone)]
struct Score {
    rms_mm: Vec<f64>,
    accel_mg: Vec<f64>,
}

/// Run `kind` on every scenario; `None` if a run stopped.
fn evaluate(setup: &Setup, scenarios: &TuningRuns, kind: ControllerKind) -> Option<Score> {
    let mut sc = Score {
        rms_mm: Vec::new(),
        accel_mg: Vec::new(),
    };
    for s in &scenarios.scenarios {
        let me = s
            .model_error_fraction
            .unwrap_or(setup.settings.model_error.fraction);
        let d = sim::run_one_with(setup, s, kind, me, None, &scenarios.driver).ok()?;
        if !d.metrics.completed || !d.metrics.measured_leg_error_rms_mm.is_finite() {
            return None;
        }
        sc.rms_mm.push(d.metrics.measured_leg_error_rms_mm);
        let worst = d
            .metrics
            .accel_hf_rms_g
            .iter()
            .fold(0.0_f64, |a, g| a.max(*g));
        sc.accel_mg.push(worst * 1e3);
    }
    Some(sc)
}

/// The mean measured leg RMS over the scenarios, mm (the grid's ranking:
/// tracking alone, as its published figures).
fn mean_rms(sc: &Score) -> f64 {
    sc.rms_mm.iter().sum::<f64>() / sc.rms_mm.len().max(1) as f64
}

/// The smoothness the tuning asks for: the payload's acceleration above
/// 5 Hz on every axis at most this, mg (`docs/controller.md` "Smoothness").
pub const ACCEL_LIMIT_MG: f64 = 15.0;

/// The objective: the mean measured leg RMS over the tuning scenarios,
/// times the penalty `max(1, a / ACCEL_LIMIT_MG)^2` of the worst
/// acceleration above 5 Hz `a` over them (no cost below the limit; twice
/// the limit costs as much as four times the tracking error).
fn cost(sc: &Score) -> f64 {
    let rms = mean_rms(sc);
    let worst = sc.accel_mg.iter().fold(0.0_f64, |a, g| a.max(*g));
    rms * (worst / ACCEL_LIMIT_MG).max(1.0).powi(2)
}

/// The gain margin the tuning keeps, dB.
pub const REQUIRED_MARGIN_DB: f64 = 6.0;

/// The tuning's margin check ([`margin::keeps`]): the kick's ringing dies
/// out at every multiplier of the scan up to [`REQUIRED_MARGIN_DB`].
fn has_margin(setup: &Setup, kick: &Scenario, kind: ControllerKind) -> bool {
    margin::keeps(setup, kick, kind, REQUIRED_MARGIN_DB)
}

/// The tuning scenarios and the loop a candidate runs them on: the rig's
/// supervised runner (`configs/rig.toml` `[supervisor]`), so a candidate
/// that trips a limit is a failed candidate, as one that diverges.
struct TuningRuns {
    scenarios: Vec<Scenario>,
    driver: sim::Driver,
}

impl TuningRuns {
    /// How many scenarios a candidate runs.
    fn len(&self) -> usize {
        self.scenarios.len()
    }
}

fn load_scenarios(configs: &Path) -> Result<TuningRuns> {
    let scenarios = TUNING_SCENARIOS
        .iter()
        .map(|n| {
            let p = configs.join("scenarios").join(format!("{n}.toml"));
            Scenario::load(&p).with_context(|| format!("loading {}", p.display()))
        })
        .collect::<Result<_>>()?;
    Ok(TuningRuns {
        scenarios,
        driver: sim::Driver::supervised(configs)?,
    })
}

/// Neighbours of `x` for knob `k` at step factor `f`.
fn neighbours(k: &Knob, x: f64, f: f64) -> Vec<f64> {
    let mut v = vec![x * f, x / f];
    if x == 0.0 {
        v = vec![k.hi * 0.02 / f.max(1.0)];
    } else if k.lo == 0.0 && f >= 2.0 {
        v.push(0.0);
    }
    v.into_iter()
        .map(|y| y.clamp(k.lo, k.hi))
        .filter(|y| (y - x).abs() > 1e-12)
        .collect()
}

/// Candidate moves from `x` at step factor `f`: every knob alone up and
/// down, and, for at most [`PAIRED_KNOBS`] knobs, every pair of knobs
/// together in the four diagonal directions (a coordinate search alone
/// stalls on the PID's Kp-Ki ridge; for more knobs the pairs would make a
/// round cost too much on two cores).
fn moves(ks: &[Knob], x: &ControllerSettings, f: f64) -> Vec<ControllerSettings> {
    let mut out = Vec::new();
    for (i, k) in ks.iter().enumerate() {
        for y in neighbours(k, (k.get)(x), f) {
            let mut c = *x;
            (k.set)(&mut c, y);
            out.push(c);
        }
        let partners = if ks.len() <= PAIRED_KNOBS {
            &ks[i + 1..]
        } else {
            &[]
        };
        for k2 in partners {
            for (a, b) in [(f, f), (f, 1.0 / f), (1.0 / f, f), (1.0 / f, 1.0 / f)] {
                let (v1, v2) = ((k.get)(x), (k2.get)(x));
                if v1 == 0.0 || v2 == 0.0 {
                    continue;
                }
                let mut c = *x;
                (k.set)(&mut c, (v1 * a).clamp(k.lo, k.hi));
                (k2.set)(&mut c, (v2 * b).clamp(k2.lo, k2.hi));
                out.push(c);
            }
        }
    }
    out
}

/// The most knobs whose pairs are tried too ([`moves`]).
const PAIRED_KNOBS: usize = 4;

/// Bounded pattern search: each round tries every move (in parallel), keeps
/// the best improvement that passes the gain-margin check, and shrinks the
/// step factor when nothing improves.
fn search(
    setup: &Setup,
    scenarios: &TuningRuns,
    kick: &Scenario,
    kind: ControllerKind,
) -> Result<(Setup, Score)> {
    let ks = knobs(kind);
    let mut best = setup.clone();
    let mut best_s = evaluate(&best, scenarios, kind)
        .context("the starting gains do not complete the tuning scenarios")?;
    // A start without the margin is no optimum to keep: any candidate with
    // the margin improves on it.
    let mut best_cost = if has_margin(&best, kick, kind) {
        cost(&best_s)
    } else {
        println!("the starting gains have less than {REQUIRED_MARGIN_DB} dB gain margin");
        f64::INFINITY
    };
    println!(
        "start: {} -> {}",
        describe(&ks, &best.settings),
        describe_score(&best_s)
    );
    let mut f = 2.0_f64;
    let mut evals = 1;
    while f > 1.04 {
        let candidates = moves(&ks, &best.settings, f);
        evals += candidates.len();
        let mut moved = false;
        for (c, sc, cand) in scored(&best, candidates, scenarios, kind) {
            if c >= best_cost * 0.999 {
                break;
            }
            evals += 1;
            if has_margin(&cand, kick, kind) {
                best = cand;
                best_s = sc;
                best_cost = c;
                moved = true;
                println!(
                    "step x{f:.3}: {} -> {}",
                    describe(&ks, &best.settings),
                    describe_score(&best_s)
                );
                break;
            }
        }
        if !moved {
            f = f.sqrt();
        }
    }
    println!("{evals} evaluations ({} scenarios each)", scenarios.len());
    if best_cost == f64::INFINITY {
        bail!(
            "no gains with a {REQUIRED_MARGIN_DB} dB gain margin found near the start (`cargo xtask tune margin` shows the start's)"
        );
    }
    Ok((best, best_s))
}

/// `base` with each of the `candidates` settings that completes the
/// `scenarios`, with its cost and score, cheapest first.
fn scored(
    base: &Setup,
    candidates: Vec<ControllerSettings>,
    scenarios: &TuningRuns,
    kind: ControllerKind,
) -> Vec<(f64, Score, Setup)> {
    let mut scored: Vec<(f64, Score, Setup)> = candidates
        .into_par_iter()
        .filter_map(|c| {
            let mut s = base.clone();
            s.settings = c;
            let sc = evaluate(&s, scenarios, kind)?;
            Some((cost(&sc), sc, s))
        })
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    scored
}

/// A score as the search prints it: per scenario leg RMS and worst-axis
/// acceleration above 5 Hz, and the cost.
fn describe_score(sc: &Score) -> String {
    let per: Vec<String> = sc
        .rms_mm
        .iter()
        .zip(&sc.accel_mg)
        .map(|(r, a)| format!("{r:.3} mm {a:.1} mg"))
        .collect();
    format!("{} (cost {:.4})", per.join(", "), cost(sc))
}

fn describe(ks: &[Knob], s: &ControllerSettings) -> String {
    ks.iter()
        .map(|k| format!("{} {:.4}", k.key, (k.get)(s)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The setup of the users' setting: `configs` with the controller config at
/// `controller` (if it exists) and the calibration at `calibration`.
pub fn users_setup(configs: &Path, controller: &Path, calibration: &Path) -> Result<Setup> {
    let mut setup = Setup::load(configs)
        .with_context(|| format!("loading the configs in {}", configs.display()))?;
    if controller.exists() {
        setup.settings = ControllerSettings::load(controller)
            .with_context(|| format!("loading {}", controller.display()))?;
    }
    setup.calibration = Calibration::load(calibration).with_context(|| {
        format!(
            "loading {} (run `cargo xtask tune identify` first)",
            calibration.display()
        )
    })?;
    Ok(setup)
}

fn tune(configs: &Path, t: &TuneOne, kind: ControllerKind) -> Result<()> {
    let mut setup = users_setup(configs, &t.out, &t.calibration)?;
    setup.settings.actuator.valve_model = ValveModel::Identified;
    if kind == ControllerKind::Pid {
        // The feed-forward is the identified valve model itself.
        setup.settings.pid.velocity_feedforward = 1.0;
    }
    let scenarios = load_scenarios(configs)?;
    let kick = margin::load_kick(configs)?;
    let cpu0 = cpu_seconds();
    let t0 = std::time::Instant::now();
    let (best, r) = search(&setup, &scenarios, &kick, kind)?;
    let m = margin::gain_margin(&best, &kick, kind)?;
    println!("{kind}: {}", describe_margin(&m));
    let ks = knobs(kind);
    report_bounds(&ks, &best.settings, kind);
    println!(
        "{kind}: search and margin {:.0} s wall, {} CPU",
        t0.elapsed().as_secs_f64(),
        cpu0.and_then(|c0| cpu_seconds().map(|c| format!("{:.0} s", c - c0)))
            .unwrap_or_else(|| "unknown".to_string())
    );
    let text = match std::fs::read_to_string(&t.out) {
        Ok(s) => s,
        Err(_) => std::fs::read_to_string(configs.join("controller.toml"))
            .with_context(|| format!("reading {}", configs.join("controller.toml").display()))?,
    };
    let marker = "# The users' setting, written by `cargo xtask tune";
    let text = if text.starts_with(marker) {
        text
    } else {
        format!(
            "{marker} pid|afc|adaptive` from\n# configs/controller.toml: identified valves, tuned gains (docs/results.md).\n{text}"
        )
    };
    let mut text = set_key(&text, "actuator", "valve_model", "\"identified\"");
    if kind == ControllerKind::Pid {
        text = set_key(&text, "pid", "velocity_feedforward", "1.0");
    }
    for k in &ks {
        text = set_key(&text, k.section, k.key, &k.toml_value(&best.settings));
    }
    ControllerSettings::from_toml_str(&text, &t.out.display().to_string())
        .context("the tuned config does not load back")?;
    write(&t.out, &text)?;
    println!(
        "{kind}: {} -> {} on {:?}; wrote {}",
        describe(&ks, &best.settings),
        describe_score(&r),
        TUNING_SCENARIOS,
        t.out.display()
    );
    Ok(())
}

/// Say which knobs ended on a bound of their search (an optimum there is
/// the bound's, not the loop's).
fn report_bounds(ks: &[Knob], s: &ControllerSettings, kind: ControllerKind) {
    for k in ks {
        let v = (k.get)(s);
        if v <= k.lo * (1.0 + 1e-9) || v >= k.hi * (1.0 - 1e-9) {
            println!(
                "{kind}: {}.{} = {v:.4} is at its bound [{}, {}]",
                k.section, k.key, k.lo, k.hi
            );
        }
    }
}

/// This process's CPU time (user + system, all threads), s, from
/// `/proc/self/stat` (Linux; `None` elsewhere or if unreadable).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name's closing parenthesis: utime and stime
    // are the 14th and 15th of the line, in clock ticks (100 per second on
    // Linux's usual USER_HZ).
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// `text` with `key = value` in `[section]` (replacing the value before any
/// comment, or inserting the key after the section header).
fn set_key(text: &str, section: &str, key: &str, value: &str) -> String {
    let header = format!("[{section}]");
    let mut out = Vec::new();
    let mut inside = false;
    let mut done = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            if inside && !done {
                out.push(format!("{key} = {value}"));
                done = true;
            }
            inside = t.starts_with(&header);
        }
        if inside
            && !done
            && (t.starts_with(&format!("{key} =")) || t.starts_with(&format!("{key}=")))
        {
            let comment = line.find('#').map(|i| &line[i..]).unwrap_or("");
            let pad = if comment.is_empty() { "" } else { "  " };
            out.push(format!("{key} = {value}{pad}{comment}"));
            done = true;
            continue;
        }
        out.push(line.to_string());
    }
    if inside && !done {
        out.push(format!("{key} = {value}"));
    }
    out.join("\n") + "\n"
}

/// One line on a gain margin: the bracket, the ringing's frequency, the
/// nominal kick.
fn describe_margin(m: &GainMargin) -> String {
    let nominal = format!(
        "after the kick at nominal gain {:.4} V early, {:.4} V late",
        m.nominal.early_v, m.nominal.late_v
    );
    match (m.db(), m.at_limit) {
        (Some(d), _) if m.stable_db == f64::NEG_INFINITY => {
            format!("gain margin <= {d:.1} dB: rings at nominal gain ({nominal})")
        }
        (Some(d), Some(r)) => format!(
            "gain margin {d:.1} dB (stable at {:.2} dB, rings at {d:.2} dB = x{:.3}, {:.1} Hz, late {:.3} V{}; {nominal})",
            m.stable_db,
            r.loop_gain,
            r.frequency_hz,
            r.late_v,
            if r.stopped { ", plant diverged" } else { "" }
        ),
        _ => format!(
            "gain margin > {:.1} dB (no ringing up to it; {nominal})",
            m.stable_db
        ),
    }
}

/// `cargo xtask tune margin`: every named controller's gain margin.
fn print_margins(
    configs: &Path,
    controller: &str,
    (controller_config, calibration): (Option<&Path>, Option<&Path>),
    at_db: &[f64],
) -> Result<()> {
    let mut setup = Setup::load(configs)
        .with_context(|| format!("loading the configs in {}", configs.display()))?;
    if let Some(p) = controller_config {
        setup.settings = ControllerSettings::load(p)
            .with_context(|| format!("loading the controller config {}", p.display()))?;
    }
    if let Some(p) = calibration {
        setup.calibration =
            Calibration::load(p).with_context(|| format!("loading {}", p.display()))?;
    }
    let kinds: Vec<ControllerKind> = match controller {
        "all" => ControllerKind::ALL.to_vec(),
        n => vec![
            ControllerKind::from_name(n)
                .with_context(|| format!("--controller `{n}`: not a controller"))?,
        ],
    };
    let kick = margin::load_kick(configs)?;
    if !at_db.is_empty() {
        for &k in &kinds {
            for &d in at_db {
                let r = margin::ringing(&setup, &kick, k, 10f64.powf(d / 20.0))?;
                println!(
                    "{:<13} {d:+6.2} dB: early {:.4} V, late {:.4} V, {:.1} Hz, {}",
                    k.name(),
                    r.early_v,
                    r.late_v,
                    r.frequency_hz,
                    if r.stopped {
                        "stopped (the plant diverged)"
                    } else if r.sustained() {
                        "rings"
                    } else {
                        "dies out"
                    }
                );
            }
        }
        return Ok(());
    }
    let found: Vec<Result<GainMargin>> = kinds
        .par_iter()
        .map(|&k| margin::gain_margin(&setup, &kick, k))
        .collect();
    for (k, m) in kinds.iter().zip(found) {
        println!("{:<13} {}", k.name(), describe_margin(&m?));
    }
    Ok(())
}

/// The grid: Kp x Ki x Kd x feed-forward.
pub const GRID_KP: [f64; 6] = [15.0, 22.0, 30.0, 45.0, 60.0, 90.0];
/// Integral gains of the grid, V/(m s).
pub const GRID_KI: [f64; 7] = [0.0, 100.0, 300.0, 600.0, 1000.0, 1500.0, 2500.0];
/// Derivative gains of the grid, V s/m.
pub const GRID_KD: [f64; 3] = [0.0, 0.5, 1.0];
/// Feed-forward weights of the grid (on the datasheet model believing Kq
/// 20 % low, 0.8 is the plant's mean valve).
pub const GRID_FF: [f64; 4] = [0.7, 0.8, 0.9, 1.0];

fn grid(configs: &Path, compare: Option<&Path>, calibration: &Path) -> Result<()> {
    let setup = Setup::load(configs)
        .with_context(|| format!("loading the configs in {}", configs.display()))?;
    if setup.settings.actuator.valve_model != ValveModel::Datasheet {
        bail!(
            "the grid runs on the datasheet model: controller.toml [actuator] valve_model must be \"datasheet\""
        );
    }
    let scenarios = load_scenarios(configs)?;
    let kick = margin::load_kick(configs)?;
    let points = grid_points();
    let t0 = std::time::Instant::now();
    let results: Vec<([f64; 4], Option<Score>)> = points
        .par_iter()
        .map(|&p| {
            (
                p,
                evaluate(&with_pid(&setup, &p), &scenarios, ControllerKind::Pid),
            )
        })
        .collect();
    println!(
        "grid: {} points x {} scenarios in {:.1} s wall",
        points.len(),
        scenarios.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut ok: Vec<([f64; 4], Score)> = results
        .into_iter()
        .filter_map(|(p, r)| r.map(|r| (p, r)))
        .collect();
    if ok.is_empty() {
        bail!("no grid point completed the scenarios");
    }
    ok.sort_by(|a, b| mean_rms(&a.1).total_cmp(&mean_rms(&b.1)));
    show_point("grid best", &ok[0].0, &ok[0].1.rms_mm);
    let best_margin = first_with_margin(&ok, &setup, &kick)
        .context("no grid point passes the gain-margin check")?;
    show_point(
        "grid best with 6 dB gain margin",
        &best_margin.0,
        &best_margin.1.rms_mm,
    );
    let Some(cfg) = compare else { return Ok(()) };
    compare_tuned(
        configs,
        cfg,
        calibration,
        &scenarios,
        &ok[0].1,
        &best_margin.1,
    )
}

/// Every point of the grid, `[Kp, Ki, Kd, ff]`, Kp slowest.
fn grid_points() -> Vec<[f64; 4]> {
    let mut points = Vec::new();
    for kp in GRID_KP {
        for ki in GRID_KI {
            for kd in GRID_KD {
                for ff in GRID_FF {
                    points.push([kp, ki, kd, ff]);
                }
            }
        }
    }
    points
}

/// `setup` with the PID of grid point `p` (`[Kp, Ki, Kd, ff]`).
fn with_pid(setup: &Setup, p: &[f64; 4]) -> Setup {
    let mut s = setup.clone();
    s.settings.pid.kp_v_per_m = p[0];
    s.settings.pid.ki_v_per_m_s = p[1];
    s.settings.pid.kd_v_s_per_m = p[2];
    s.settings.pid.velocity_feedforward = p[3];
    s
}

/// One grid point and its RMS errors on the two tuning scenarios.
fn show_point(what: &str, p: &[f64; 4], r: &[f64]) {
    println!(
        "{what}: {:.3} / {:.3} mm (paper-sine / multi-axis) at Kp {} Ki {} Kd {} ff {}",
        r[0], r[1], p[0], p[1], p[2], p[3]
    );
}

/// The first of `ok` (sorted by cost) that also passes the tuning's
/// gain-margin check, checked in order, a few at a time.
fn first_with_margin(
    ok: &[([f64; 4], Score)],
    setup: &Setup,
    kick: &Scenario,
) -> Option<([f64; 4], Score)> {
    for chunk in ok.chunks(4) {
        let pass: Vec<bool> = chunk
            .par_iter()
            .map(|(p, _)| has_margin(&with_pid(setup, p), kick, ControllerKind::Pid))
            .collect();
        if let Some(i) = pass.iter().position(|b| *b) {
            return Some(chunk[i].clone());
        }
    }
    None
}

/// The users' tuned PID (`cfg`) against the grid's `best` and its best with
/// margin `best_margin`: an error unless within 10 % of the latter on every
/// tuning scenario.
fn compare_tuned(
    configs: &Path,
    cfg: &Path,
    calibration: &Path,
    scenarios: &TuningRuns,
    best: &Score,
    best_margin: &Score,
) -> Result<()> {
    let tuned = users_setup(configs, cfg, calibration)?;
    let r = evaluate(&tuned, scenarios, ControllerKind::Pid)
        .context("the tuned PID does not complete the tuning scenarios")?
        .rms_mm;
    let mut within = true;
    for (i, v) in r.iter().enumerate() {
        let (a, b) = (v / best.rms_mm[i], v / best_margin.rms_mm[i]);
        within &= b <= 1.10;
        println!(
            "tuned PID ({}) on {:<11}: {v:.3} mm = {a:.3} x the grid's best, {b:.3} x its best with margin",
            cfg.display(),
            TUNING_SCENARIOS[i]
        );
    }
    if !within {
        bail!("the tuned PID is more than 10 % behind the grid's best with margin on a scenario");
    }
    println!(
        "the tuned PID is within 10 % of the grid's best with margin on every tuning scenario"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped users' setting (configs/tuned/, written by `cargo xtask
    /// tune`) loads, uses the identified valves, and its PID tracks
    /// paper-sine an order better than the shipped PID on the datasheet.
    #[test]
    fn users_setting_loads_and_its_pid_beats_the_shipped_one() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let tuned = users_setup(
            &configs,
            &configs.join("tuned/controller.toml"),
            &configs.join("tuned/calibration.toml"),
        )
        .unwrap();
        assert_eq!(tuned.settings.actuator.valve_model, ValveModel::Identified);
        let shipped = Setup::load(&configs).unwrap();
        let sine = Scenario::load(configs.join("scenarios/paper-sine.toml")).unwrap();
        let t = sim::run_one(&tuned, &sine, ControllerKind::Pid, 0.2).unwrap();
        let s = sim::run_one(&shipped, &sine, ControllerKind::Pid, 0.2).unwrap();
        let (t, s) = (
            t.metrics.measured_leg_error_rms_mm,
            s.metrics.measured_leg_error_rms_mm,
        );
        assert!(t < 0.5 && s > 10.0 * t, "tuned {t} mm, shipped {s} mm");
    }

    /// The cost is the mean leg RMS while every scenario's worst axis is
    /// within the acceleration limit, and grows with the square of the
    /// excess ratio above it.
    #[test]
    fn cost_penalises_the_acceleration_above_its_limit_only() {
        let sc = |a: [f64; 2]| Score {
            rms_mm: vec![0.2, 0.4],
            accel_mg: a.to_vec(),
        };
        let smooth = cost(&sc([3.0, ACCEL_LIMIT_MG]));
        assert!((smooth - 0.3).abs() < 1e-12, "{smooth}");
        let rough = cost(&sc([2.0 * ACCEL_LIMIT_MG, 1.0]));
        assert!((rough - 4.0 * 0.3).abs() < 1e-12, "{rough}");
        assert!(cost(&sc([1.1 * ACCEL_LIMIT_MG, 1.0])) > smooth);
        assert_eq!(mean_rms(&sc([1e3, 1e3])), mean_rms(&sc([0.0, 0.0])));
    }

    /// An array knob scales every entry alike: the ratios of the starting
    /// file stay, the knob reads the first entry, and the TOML value holds
    /// every entry.
    #[test]
    fn array_knobs_scale_all_entries_alike() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut s = Setup::load(&configs).unwrap().settings;
        for k in [SLOTINE_LI_DAMPING, SLOTINE_LI_LAMBDA, ADAPTATION_GAIN] {
            let before: Vec<f64> = match k.key {
                "kd" => s.adaptive.gains.kd.iter().copied().collect(),
                "lambda_per_s" => s.adaptive.gains.lambda_per_s.iter().copied().collect(),
                _ => s.adaptive.gains.gamma.iter().copied().collect(),
            };
            let v0 = (k.get)(&s);
            assert_eq!(v0, before[0]);
            (k.set)(&mut s, 0.25 * v0);
            let after: Vec<f64> = match k.key {
                "kd" => s.adaptive.gains.kd.iter().copied().collect(),
                "lambda_per_s" => s.adaptive.gains.lambda_per_s.iter().copied().collect(),
                _ => s.adaptive.gains.gamma.iter().copied().collect(),
            };
            for (b, a) in before.iter().zip(&after) {
                assert!((a - 0.25 * b).abs() < 1e-12 * b.abs().max(1.0), "{}", k.key);
            }
            let toml = k.toml_value(&s);
            assert_eq!(toml.matches(',').count() + 1, before.len(), "{toml}");
        }
    }

    /// The low-pass knob searches its corner from "no filter": 0 reads as
    /// the top of the range, the first move halves it, and the top writes
    /// back as 0 (no filter), never as the heaviest filter.
    #[test]
    fn the_lowpass_knob_starts_from_no_filter() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut s = Setup::load(&configs).unwrap().settings;
        s.fuzzy.lowpass_hz = 0.0;
        let k = FUZZY_LOWPASS;
        assert_eq!((k.get)(&s), LOWPASS_OFF_HZ);
        assert_eq!(neighbours(&k, (k.get)(&s), 2.0), vec![LOWPASS_OFF_HZ / 2.0]);
        (k.set)(&mut s, 10.0);
        assert_eq!(
            (s.fuzzy.lowpass_hz, k.toml_value(&s)),
            (10.0, "10.000000".into())
        );
        (k.set)(&mut s, LOWPASS_OFF_HZ);
        assert_eq!(k.toml_value(&s), "0.000000");
    }

    #[test]
    fn set_key_replaces_and_inserts() {
        let t = "[a]\nx = 1.0   # c\n[b]\ny = 2\n";
        let r = set_key(t, "a", "x", "3.5");
        assert_eq!(r, "[a]\nx = 3.5  # c\n[b]\ny = 2\n");
        let r = set_key(t, "a", "z", "\"q\"");
        assert_eq!(r, "[a]\nx = 1.0   # c\nz = \"q\"\n[b]\ny = 2\n");
        let r = set_key(t, "b", "z", "1");
        assert_eq!(r, "[a]\nx = 1.0   # c\n[b]\ny = 2\nz = 1\n");
    }
}
