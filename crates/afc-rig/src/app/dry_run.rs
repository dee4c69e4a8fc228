//! `afc-rig --dry-run`: the loop against the simulated plant, paced by the
//! real-time clock, for the wake-up latency figures. The supervisor runs in
//! full, deadlines included (a rig PC that stalls the loop must show it
//! here), and the plant models the rig's heartbeat watchdog
//! (`gpio.watchdog_timeout_s`). The plant keeps real time: after a late
//! wake-up it is stepped through every period that passed, on the last
//! command until the watchdog's relay opens, as a real plant would move;
//! what it truly did (each leg's extremes, the relay's open periods, the
//! enable at the end: [`PlantWatch`]) is printed with the latency report.
//! The simulated rig does both itself: paced by the real-time clock
//! ([`SimRig::pace_by`]), watching its plant ([`SimRig::plant_watch`]).

use afc::{Calibration, Setup};
use hal_sim::PlantWatch;
use hal_sim::SimRig;
use hal_traits::{LegSensors, SensorFrame, TimeBase};
use stewart_kin::Pose;

use super::common::{Prepared, RunOptions, resolve_scenario};
use super::run::{RunOutcome, run_on};
use hal_linux::rt::RtClock;
use rig_config::RigConfig;

/// Result of a dry run.
#[derive(Debug, Clone)]
pub struct DryRun {
    /// The loop's report.
    pub outcome: RunOutcome,
    /// Wake-up latency.
    pub latency: hal_linux::rt::LatencySummary,
    /// Latency histogram, (bucket start us, count).
    pub buckets: Vec<(u64, u64)>,
    /// The plant's truth over the whole dry run.
    pub truth: PlantWatch,
}

/// `afc-rig --dry-run`: the loop against the simulated plant at the rig's
/// period in real time, with the real-time settings applied (refusals
/// reported, never fatal here), for `duration_s`. A stalled loop trips the
/// supervisor as on the rig; the clock then runs on to the end, so the
/// latency figures cover the whole duration.
pub fn dry_run(opts: &RunOptions, duration_s: f64) -> anyhow::Result<DryRun> {
    // The dry run needs no rig and ignores the calibration's age: it uses the
    // plant's own configs.
    let mut rig_cfg = RigConfig::load(&opts.rig)?;
    super::common::check_stuck_decel(&rig_cfg, &opts.configs)?;
    rig_cfg.realtime.allow_unprivileged = true;
    let mut setup = Setup::load(&opts.configs)?;
    if let Ok(c) = Calibration::load(&rig_cfg.calibration.file) {
        setup.calibration = c;
    }
    let mut scenario = resolve_scenario(&opts.configs, &opts.scenario)?;
    scenario.period_s = rig_cfg.realtime.period_s;
    scenario.duration_s = duration_s;
    let mut sim = dry_run_plant(opts, &setup, &scenario, &mut rig_cfg)?;
    sim.pace_by(RtClock::new(rig_cfg.realtime.period_s))?;
    let rt = hal_linux::rt::apply(&rig_cfg.realtime)?;
    let p = Prepared {
        setup,
        scenario,
        rig: rig_cfg,
        motion: None,
        host: None,
    };
    let o = RunOptions {
        mcap: None,
        park_at_end: false,
        ..opts.clone()
    };
    let outcome = run_on(&p, &o, &mut sim, Some(rt));
    let _ = hal_linux::rt::leave_realtime();
    let outcome = outcome?;
    // If the supervisor stopped the loop early, keep the clock running (valves
    // null, plant stepping) to the end of the minute, so the latency figures
    // always cover the whole dry run.
    let total = (duration_s / p.rig.realtime.period_s).round() as u64;
    let done = outcome.report.periods + outcome.report.missed_periods;
    run_out_the_clock(&mut sim, done, total)?;
    let clock = sim
        .take_pacer::<RtClock>()
        .ok_or_else(|| anyhow::anyhow!("the dry run's plant is no longer paced by its clock"))?;
    Ok(DryRun {
        outcome,
        latency: clock.summary(),
        buckets: clock.buckets(1),
        truth: *sim.plant_watch(),
    })
}

/// The simulated plant of a dry run: at the scenario's first pose, the rig's
/// period and watchdog timeout; the rig's rest pose (`calibration.rest`)
/// moved to where the plant starts.
fn dry_run_plant(
    opts: &RunOptions,
    setup: &Setup,
    scenario: &afc::Scenario,
    rig_cfg: &mut RigConfig,
) -> anyhow::Result<SimRig> {
    let (q0, _, _) = setup
        .reference(scenario)?
        .pose_at(0.0)
        .map_err(|e| anyhow::anyhow!("scenario `{}`: {e}", scenario.name))?;
    let mut sim = SimRig::from_config_dir(&opts.configs, Some(&Pose::from_vector(&q0)))?;
    sim.set_period_s(rig_cfg.realtime.period_s)?;
    sim.set_watchdog_timeout_s(rig_cfg.gpio.watchdog_timeout_s);
    let q = sim.plant().pose().to_vector();
    if let Some(rest) = &mut rig_cfg.calibration.rest {
        rest.pose = std::array::from_fn(|i| q[i]);
    }
    Ok(sim)
}

/// Keep the clock running (valves null, plant stepping) from period `done`
/// to `total`.
fn run_out_the_clock(rest: &mut SimRig, mut done: u64, total: u64) -> anyhow::Result<()> {
    let mut frame = SensorFrame::default();
    while done < total {
        let t = rest.wait_next_period()?;
        let _ = rest.read(&mut frame);
        done += 1 + u64::from(t.missed);
    }
    Ok(())
}

/// The dry run's latency report, laid out like cyclictest's summary and
/// histogram (`-h`): one line per microsecond bucket that has samples.
pub fn latency_report(d: &DryRun) -> String {
    let l = &d.latency;
    let mut s = String::new();
    s.push_str(&format!(
        "# wake-up latency (wake-up minus deadline, CLOCK_MONOTONIC, TIMER_ABSTIME), {} samples\n",
        l.samples
    ));
    s.push_str(&format!(
        "# Min: {:.1} us  P50: {:.1} us  P99: {:.1} us  P99.9: {:.1} us  Max: {:.1} us  Avg: {:.1} us  Overruns: {}\n",
        l.min_us, l.p50_us, l.p99_us, l.p999_us, l.max_us, l.mean_us, l.overruns
    ));
    let [lo, hi] = d.truth.extremes_m();
    s.push_str(&format!(
        "# Plant truth: legs {lo:.4}..{hi:.4} m; watchdog relay open {} plant periods with the enable on; enable {} at the end\n",
        d.truth.relay_open_periods,
        if d.truth.enabled { "ON" } else { "off" }
    ));
    s.push_str("# Histogram (us, count)\n");
    for (b, c) in &d.buckets {
        s.push_str(&format!("{b:06} {c:06}\n"));
    }
    s
}
