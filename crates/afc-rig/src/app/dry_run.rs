//! `afc-rig --dry-run`: the loop against the simulated plant, paced by the
//! real-time clock, for the wake-up latency figures. The supervisor runs in
//! full, deadlines included (a rig PC that stalls the loop must show it
//! here), and the plant models the rig's heartbeat watchdog
//! (`gpio.watchdog_timeout_s`). The plant keeps real time: after a late
//! wake-up it is stepped through every period that passed, on the last
//! command until the watchdog's relay opens, as a real plant would move;
//! what it truly did (each leg's extremes, the relay's open periods, the
//! enable at the end: [`PlantWatch`]) is printed with the latency report.

use afc::{Calibration, Setup};
use hal_sim::SimRig;
use hal_traits::{
    HalError, LEGS, LegSensors, SensorFrame, Tick, TimeBase, ValveCommand, ValveOutputs,
};
use stewart_kin::Pose;

use super::common::{Prepared, RunOptions, resolve_scenario};
use super::run::{RunOutcome, run_on};
use hal_linux::rt::RtClock;
use rig_config::RigConfig;

/// A paced simulation: the real-time clock sleeps to the deadline, then the
/// plant advances as many periods as really passed. What `--dry-run` runs.
/// It stays a wrapper because its time base is not the plant's: each wait
/// steps the plant through the periods that really passed and watches it.
#[derive(Debug)]
pub struct PacedSim {
    /// The plant.
    pub sim: SimRig,
    /// The clock.
    pub clock: RtClock,
    /// What the plant truly did, every plant period.
    pub truth: PlantWatch,
    /// Plant periods stepped so far.
    pub stepped: u64,
}

/// The dry run's plant truth, watched every plant period (the loop's
/// missed periods included): what a stall did to the platform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantWatch {
    /// Each leg's shortest and longest true length, m.
    pub leg_m: [[f64; 2]; LEGS],
    /// Plant periods in which the enable was on but the watchdog's relay
    /// held the spools at null.
    pub relay_open_periods: u64,
    /// Whether the enable line was on at the last plant period.
    pub enabled: bool,
}

impl PlantWatch {
    /// Nothing seen yet.
    pub const NEW: PlantWatch = PlantWatch {
        leg_m: [[f64::INFINITY, f64::NEG_INFINITY]; LEGS],
        relay_open_periods: 0,
        enabled: false,
    };

    /// One plant period of `sim`.
    fn see(&mut self, sim: &SimRig) {
        let legs = sim.plant().legs().lengths_m;
        for (m, l) in self.leg_m.iter_mut().zip(legs) {
            *m = [m[0].min(l), m[1].max(l)];
        }
        self.enabled = sim.valves_enabled();
        if self.enabled && !sim.valves_live() {
            self.relay_open_periods += 1;
        }
    }

    /// The shortest and the longest true length of any leg, m.
    pub fn extremes_m(&self) -> [f64; 2] {
        self.leg_m
            .iter()
            .fold([f64::INFINITY, f64::NEG_INFINITY], |a, m| {
                [a[0].min(m[0]), a[1].max(m[1])]
            })
    }
}

impl LegSensors for PacedSim {
    fn capabilities(&self) -> hal_traits::Capabilities {
        self.sim.capabilities()
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        self.sim.read(frame)
    }
}
impl ValveOutputs for PacedSim {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        self.sim.write_valves(cmd)
    }
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.sim.set_valve_enable(enabled)
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.sim.heartbeat()
    }
}
impl TimeBase for PacedSim {
    fn period_s(&self) -> f64 {
        self.clock.period_s()
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        // Sleep to the deadline, then let the plant catch up with real time
        // (a real plant keeps moving), on the last command.
        let t = self.clock.wait_next_period()?;
        let now = plant_periods_due(t.index, t.late_s, self.clock.period_s());
        while self.stepped < now {
            self.sim.wait_next_period()?;
            self.truth.see(&self.sim);
            self.stepped += 1;
        }
        Ok(t)
    }
}

/// How many plant periods are due when the loop wakes at tick `index`,
/// `late_s` after its deadline: one past the tick, and through the periods
/// a late wake-up slept through except the one it woke in. The clock gives
/// the next tick that period's index (it counts the periods between as
/// missed), so that tick steps it: every tick steps the plant at least one
/// period, as a real converter samples afresh at every read. Counting the
/// period the loop woke in here as well left the tick after a late wake-up
/// with nothing to step and its LVDT reading identical to the last, which
/// the stuck detector took for a stuck LVDT on a moving leg.
fn plant_periods_due(index: u64, late_s: f64, period_s: f64) -> u64 {
    let slept = if late_s.is_finite() && late_s > 0.0 && period_s > 0.0 {
        (late_s / period_s).floor() as u64
    } else {
        0
    };
    index.saturating_add(slept.max(1))
}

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
    let sim = dry_run_plant(opts, &setup, &scenario, &mut rig_cfg)?;
    let rt = hal_linux::rt::apply(&rig_cfg.realtime)?;
    let mut paced = PacedSim {
        sim,
        clock: RtClock::new(rig_cfg.realtime.period_s),
        truth: PlantWatch::NEW,
        stepped: 0,
    };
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
    let outcome = run_on(&p, &o, &mut paced, Some(rt));
    let _ = hal_linux::rt::leave_realtime();
    let outcome = outcome?;
    // If the supervisor stopped the loop early, keep the clock running (valves
    // null, plant stepping) to the end of the minute, so the latency figures
    // always cover the whole dry run.
    let total = (duration_s / p.rig.realtime.period_s).round() as u64;
    let done = outcome.report.periods + outcome.report.missed_periods;
    run_out_the_clock(&mut paced, done, total)?;
    Ok(DryRun {
        outcome,
        latency: paced.clock.summary(),
        buckets: paced.clock.buckets(1),
        truth: paced.truth,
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
fn run_out_the_clock(rest: &mut PacedSim, mut done: u64, total: u64) -> anyhow::Result<()> {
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

#[cfg(test)]
mod tests {
    use super::plant_periods_due;

    /// A loop on `RtClock`'s tick rule (1 ms periods, deadline k at k ms):
    /// at each call it sleeps to its deadline, or skips to the last one
    /// passed when the next is already gone; it wakes `stall_ms[i]` late
    /// on call i and works 0.04 ms. Returns, per tick, the plant periods
    /// stepped and the plant's lead over the wall clock in periods.
    fn run(stall_ms: &[f64]) -> Vec<(u64, i64)> {
        let (mut next, mut now, mut stepped) = (0u64, 0.0f64, 0u64);
        let mut out = Vec::new();
        for stall in stall_ms {
            let mut k = next;
            if now > k as f64 + 1.0 {
                k += (now - k as f64).floor() as u64;
            }
            let woke = now.max(k as f64) + stall;
            let due = plant_periods_due(k, (woke - k as f64) * 1e-3, 1e-3);
            let steps = due.saturating_sub(stepped);
            stepped = stepped.max(due);
            out.push((steps, stepped as i64 - (woke.floor() as i64 + 1)));
            next = k + 1;
            now = woke + 0.04;
        }
        out
    }

    #[test]
    fn every_tick_steps_the_plant_and_the_plant_keeps_real_time() {
        // On time; the CI run's 2.66 ms late wake-up; a 500 ms stall.
        for stall in [0.0, 0.3, 1.5, 2.66, 3.2, 500.0] {
            let mut stalls = vec![0.02; 20];
            stalls[8] = stall;
            let ticks = run(&stalls);
            for (i, (steps, lead)) in ticks.iter().enumerate() {
                assert!(*steps >= 1, "stall {stall} ms: tick {i} stepped nothing");
                assert!(
                    (-1..=0).contains(lead),
                    "stall {stall} ms: tick {i} lead {lead}"
                );
            }
            // The stall's periods were stepped before the loop read the
            // plant, on the last command, as a real plant moves.
            assert!(
                ticks[8].0 as f64 >= stall.floor(),
                "stall {stall} ms: {ticks:?}"
            );
        }
    }
}
