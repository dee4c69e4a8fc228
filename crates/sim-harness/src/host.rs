//! `cargo xtask sim --host [ADDR]`: the controller's side of
//! docs/host-protocol.md on the simulated platform, through the rig's own
//! supervised loop (`afc_rig::app::run::run_on_observed`, the runner of
//! `afc-rig run --host`) on hal-sim's [`SimRig`] paced to the wall clock.
//!
//! What runs is the rig's path: the lifecycle, the supervisor with
//! `configs/rig.toml` `[supervisor]` (a limit breached here trips as on the
//! rig, with the rig's fault text), settling, the wait for the host's
//! engage with the valves off, the polarity test at the first engage, the
//! approach and the join onto the host's motion, and the runner's
//! controlled stop. The host stream is the rig's (`rig_loop::host`): the
//! key of `auth.key_file` (or `--key`; `--unauthenticated` on loopback
//! only, announced loudly), armed by `--arm` (the rig's arm input's
//! stand-in), the status carrying the runner's phase, each stranger source
//! logged once (after the valve write). The control period is `--period`
//! (the rig's `realtime.period_s` is set to it).
//!
//! The run ends when the host has parked (exit 0, a park before any engage
//! included), when a fault ended it (exit 2, the rig binary's fault code),
//! or at `--duration` of wall time, which is the runner's operator stop
//! (an error, exit 1). Its table and files hold the periods from the
//! valves' enable on (not the settling), each with the plant's true pose
//! and leg lengths ([`SimRig::record_truth`]); at the end it reports the
//! link's counters and the periods it missed in real time.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use afc::{ControllerKind, Scenario, Setup};
use afc_rig::app::common::{ArmSource, HostPlan, Prepared, RunOptions, check_stuck_decel};
use afc_rig::app::run::{RunOutcome, describe_ending, run_on_observed};
use anyhow::{Context, Result, bail};
use hal_sim::SimRig;
use host_link::HostConfig;
use motion::MotionSample;
use rig_config::RigConfig;
use rig_loop::runner::{CycleRecord, Ending as RunEnding, Phase};
use rig_loop::supervisor::FaultReason;
use run_log::Truth;
use stewart_kin::Vector6;

use crate::args::{SimArgs, duration_arg};
use crate::common::{Shaping, host_config, host_key, kinds, period, plant_at, pseudo_scenario};
use crate::run::{Row, RunData, metrics};

/// How a host session ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// Parked on the host's command (or the host parked before engaging).
    Parked,
    /// A fault ended the run (host lost, a supervisor trip, ...): the
    /// runner's line of how it stopped.
    Faulted(String),
    /// `--duration` passed (the runner made an operator stop).
    Timeout(f64),
}

/// A host run: its scenario record, its rows and metrics, how it ended, the
/// end-of-session line, and the setup it ran on.
pub type HostRun = (Scenario, RunData, Ending, String, Setup);

/// At most this many periods of a host session are logged (33 min at 0.01 s).
const MAX_LOGGED_PERIODS: usize = 200_000;

/// Set when `--duration` has passed: the runner's operator stop.
static DURATION_OVER: AtomicBool = AtomicBool::new(false);

/// `cargo xtask sim --host`: the session through the rig's runner.
pub fn run_host(args: &SimArgs, setup: Setup) -> Result<HostRun> {
    log_to_stderr();
    let cfg = host_config(&args.configs)?;
    let addr = host_addr(args, &cfg)?;
    let [kind] = kinds(args, true)?[..] else {
        bail!("--host runs one controller");
    };
    let period = period(args)?;
    let duration = duration_arg(args.duration.unwrap_or(600.0))?;
    let model_error = args
        .model_error
        .unwrap_or(setup.settings.model_error.fraction);
    let mut rig = rig_at_period(&args.configs, period)?;
    let plan = host_plan(args, &setup, cfg, addr, &rig)?;
    let authenticated = plan.key.authenticates();
    let mut sim = supervised_plant(&setup, &mut rig, &plan.park, period)?;
    let scenario = pseudo_scenario(
        "host".into(),
        format!("host stream on {addr}"),
        period,
        duration,
    );
    let p = Prepared {
        setup,
        scenario: scenario.clone(),
        rig,
        motion: None,
        host: Some(plan),
    };
    let opts = RunOptions {
        scenario: "host".into(),
        stop_request: Some(&DURATION_OVER),
        host: Some(Some(addr)),
        arm: args.arm,
        ..run_options(args, kind, model_error)
    };
    let logged = periods_to_keep(duration, p.rig.supervisor.park_timeout_s, period);
    sim.record_truth(logged);
    sim.pace_real_time();
    let mut rows: Vec<(u64, Row)> = Vec::with_capacity(logged);
    let start = Instant::now();
    stop_after(duration);
    let outcome = run_on_observed(&p, &opts, &mut sim, None, &mut |rec| keep(&mut rows, rec))?;
    let wall_s = start.elapsed().as_secs_f64();
    let ending = ending_of(&outcome, duration);
    let t_end = rows.last().map_or(0.0, |(_, r)| r.t_s);
    let note = session_note(addr, authenticated, &outcome, &ending, t_end, &sim);
    // The end of the session on standard error too, where the start-up
    // lines went (a host's operator reads one stream).
    eprintln!("host-link: {note}");
    let data = run_data(rows, &sim, &scenario, (kind, model_error), &ending, wall_s);
    Ok((scenario, data, ending, note, p.setup))
}

/// The runner's log lines (trips, the polarity test, the link's strangers)
/// on standard error, as `afc-rig` writes them (`AFC_RIG_LOG` filters,
/// default `info`).
fn log_to_stderr() {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_env("AFC_RIG_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // A second call (tests in one process) keeps the first subscriber.
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(filter)
        .try_init();
}

/// The host stream's plan: `host.toml` with the key of `--key`,
/// `--unauthenticated` or `[auth]`, the shaping limits, the park pose of
/// `rig.toml` `[supervisor]` (checked against the workspace), the cueing
/// washout, and `--arm` as the local arm (the simulation has no arm input).
fn host_plan(
    args: &SimArgs,
    setup: &Setup,
    config: HostConfig,
    addr: SocketAddr,
    rig: &RigConfig,
) -> Result<HostPlan> {
    let shaping = Shaping::load(&args.configs, setup.geometry())?;
    let park = Vector6::from(rig.supervisor.park_pose);
    let at_rest = MotionSample {
        pose: park,
        velocity: Vector6::zeros(),
        acceleration: Vector6::zeros(),
    };
    shaping
        .check
        .check(0.0, &at_rest)
        .with_context(|| format!("{}: the park pose", rig.path.display()))?;
    let key = host_key(args, &config)?;
    let cueing = config
        .washout()
        .context("the host's cueing mode (configs/host.toml cueing.washout)")?;
    Ok(HostPlan {
        addr,
        config,
        check: shaping.check,
        limits: shaping.limits,
        park,
        key,
        cueing,
        arm: ArmSource::Flag(args.arm),
    })
}

/// `--host [ADDR]`, or `host.toml`'s `udp.bind`.
fn host_addr(args: &SimArgs, cfg: &HostConfig) -> Result<SocketAddr> {
    Ok(match args.host.as_deref() {
        None | Some("") => cfg.bind,
        Some(a) => a
            .parse()
            .with_context(|| format!("--host {a}: expected IP:PORT, e.g. 127.0.0.1:7400"))?,
    })
}

/// The periods to keep the truth and the rows of: the truth is kept from
/// the first tick (settling and the wait for the engage included) and the
/// rows from the enable, so room for the whole wall-clock duration and the
/// ramp to park after its stop (`park_s`), at most [`MAX_LOGGED_PERIODS`].
fn periods_to_keep(duration_s: f64, park_s: f64, period_s: f64) -> usize {
    (((duration_s + park_s) / period_s).ceil() as usize + 1).min(MAX_LOGGED_PERIODS)
}

/// Ask the runner for an operator stop once `duration_s` of wall time has
/// passed (the simulation keeps real time).
fn stop_after(duration_s: f64) {
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs_f64(duration_s));
        DURATION_OVER.store(true, Ordering::Relaxed);
    });
}

/// Keep a logged period from the valves' enable on (not the settling),
/// with its tick for the plant's truth, while the reserved room lasts.
fn keep(rows: &mut Vec<(u64, Row)>, rec: &CycleRecord) {
    if rec.phase == Phase::Settling || rows.len() >= rows.capacity() {
        return;
    }
    let r = &rec.reading;
    let row = Row::from_period(
        r.tick.t_s,
        &rec.reference,
        &r.estimate,
        &rec.output,
        Truth::default(),
    );
    rows.push((r.tick.index, row));
}

/// How the runner's report ended the session.
fn ending_of(outcome: &RunOutcome, duration_s: f64) -> Ending {
    match outcome.report.ending {
        RunEnding::Completed => Ending::Parked,
        RunEnding::Faulted {
            reason: FaultReason::Operator,
            ..
        } if DURATION_OVER.load(Ordering::Relaxed) => Ending::Timeout(duration_s),
        RunEnding::Faulted { .. } => Ending::Faulted(describe_ending(&outcome.report)),
    }
}

/// The run's note: how the session ended, the periods run, the periods the
/// simulation missed in real time, the plant's valve enable and commands at
/// the end (its truth), and the link's counters (each by its name), receive
/// buffer and mailbox.
fn session_note(
    addr: SocketAddr,
    authenticated: bool,
    outcome: &RunOutcome,
    ending: &Ending,
    t_s: f64,
    sim: &SimRig,
) -> String {
    let pace = sim.pacing_report().unwrap_or_default();
    let dac_v = sim.dac_v().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    format!(
        "host session on {addr}{}: ended {ending:?}, {} periods run, {t_s:.2} s simulated, {} periods missed (worst {:.2} ms late); plant at the end: valve enable {}, valve commands at most {dac_v:.3} V; {}",
        if authenticated {
            ", authenticated"
        } else {
            ", UNAUTHENTICATED"
        },
        outcome.report.periods,
        pace.late_periods,
        pace.max_late_s * 1e3,
        if sim.valves_enabled() { "on" } else { "off" },
        outcome.host_link.as_deref().unwrap_or("no link figures"),
    )
}

/// The kept rows with the plant's true pose and leg lengths (a row whose
/// tick has no truth kept ends them), and the run's metrics (a fault marks
/// it not completed).
fn run_data(
    rows: Vec<(u64, Row)>,
    sim: &SimRig,
    scenario: &Scenario,
    (kind, model_error): (ControllerKind, f64),
    ending: &Ending,
    wall_s: f64,
) -> RunData {
    let rows = with_truth(rows, sim);
    let mut m = metrics(&rows, scenario, kind, model_error);
    m.driver = Some(crate::run::DriverKind::Supervised);
    m.wall_s = wall_s;
    if let Ending::Faulted(why) = ending {
        m.completed = false;
        m.error = Some(why.clone());
    }
    RunData {
        rows,
        flow_gain_truth: [1.0; 6],
        metrics: m,
    }
}

/// Settling before the host may engage, s (`afc-rig run`'s default).
const SETTLE_S: f64 = 0.5;

/// `rig.toml` of `configs` with the loop at `period_s` (its
/// `realtime.period_s`), its stuck detector checked against the shaper.
pub fn rig_at_period(configs: &Path, period_s: f64) -> Result<RigConfig> {
    let mut rig = crate::calibrate::rig_config(configs)?;
    rig.realtime.period_s = period_s;
    check_stuck_decel(&rig, configs)?;
    Ok(rig)
}

/// The simulated plant of a supervised run: at rest at `pose`, at the
/// period, with the rig's heartbeat watchdog (`gpio.watchdog_timeout_s`);
/// the rig's rest pose (`calibration.rest`) moved to where it rests.
pub fn supervised_plant(
    setup: &Setup,
    rig: &mut RigConfig,
    pose: &Vector6,
    period: f64,
) -> Result<SimRig> {
    let mut sim = plant_at(setup, pose, period)?;
    sim.set_watchdog_timeout_s(rig.gpio.watchdog_timeout_s);
    let q = sim.plant().pose().to_vector();
    if let Some(rest) = &mut rig.calibration.rest {
        rest.pose = std::array::from_fn(|i| q[i]);
    }
    Ok(sim)
}

/// The runner's options of a simulated run: no log files (the rows are
/// kept by the caller), no park ramp at the end, `afc-rig run`'s settling,
/// the scenario's model error; no motion source yet (the caller names it).
fn run_options(args: &SimArgs, kind: ControllerKind, model_error: f64) -> RunOptions {
    RunOptions {
        configs: args.configs.clone(),
        rig: args.configs.join("rig.toml"),
        scenario: "simulation".into(),
        controller: kind,
        log: None,
        mcap: None,
        park_at_end: false,
        settle_s: SETTLE_S,
        duration_s: None,
        stop_request: None,
        model_error_fraction: Some(model_error),
        motion: None,
        host: None,
        arm: false,
    }
}

/// The kept rows with the plant's true pose and leg lengths at their ticks
/// (a row whose tick has no truth kept ends them).
fn with_truth(rows: Vec<(u64, Row)>, sim: &SimRig) -> Vec<Row> {
    rows.into_iter()
        .map_while(|(tick, mut r)| {
            let truth = sim.truth_at(tick)?;
            r.ext.pose = truth.pose;
            r.ext.leg_length_m = truth.leg_length_m;
            Some(r)
        })
        .collect()
}
