//! `afc-rig --dry-run`: the loop against the simulated plant, paced by the
//! real-time clock, for the wake-up latency figures. The supervisor runs in
//! full, deadlines included (a rig PC that stalls the loop must show it
//! here), and the plant models the rig's heartbeat watchdog
//! (`gpio.watchdog_timeout_s`).

use afc::{Calibration, Setup};
use hal_sim::SimRig;
use hal_traits::{HalError, LEGS, LegSensors, Tick, TimeBase, ValveCommand, ValveOutputs};
use stewart_kin::Pose;

use super::common::{Prepared, RunOptions, resolve_scenario};
use super::run::{RunOutcome, run_on};
use hal_linux::config::RigConfig;
use hal_linux::rt::RtClock;

/// A paced simulation: the real-time clock sleeps to the deadline, then the
/// plant advances as many periods as really passed. What `--dry-run` runs.
#[derive(Debug)]
pub struct PacedSim {
    /// The plant.
    pub sim: SimRig,
    /// The clock.
    pub clock: RtClock,
}

impl LegSensors for PacedSim {
    fn capabilities(&self) -> hal_traits::Capabilities {
        self.sim.capabilities()
    }
    fn read_chamber_pressures_pa(&mut self, out: &mut [(f64, f64); LEGS]) -> Result<(), HalError> {
        self.sim.read_chamber_pressures_pa(out)
    }
    fn read_lvdt_v(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.sim.read_lvdt_v(out)
    }
    fn read_hall_a(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.sim.read_hall_a(out)
    }
    fn read_supply_pressures_pa(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.sim.read_supply_pressures_pa(out)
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
        // Sleep to the deadline, then let the plant catch up with real time:
        // one period, plus any the loop missed (a real plant keeps moving).
        let t = self.clock.wait_next_period()?;
        for _ in 0..=t.missed {
            self.sim.wait_next_period()?;
        }
        Ok(t)
    }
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
}

/// Shares the paced sim's clock statistics after the run.
struct SharedPaced {
    inner: std::sync::Arc<std::sync::Mutex<PacedSim>>,
}

impl LegSensors for SharedPaced {
    fn capabilities(&self) -> hal_traits::Capabilities {
        self.inner
            .lock()
            .map(|p| p.capabilities())
            .unwrap_or(hal_traits::Capabilities::NONE)
    }
    fn read_chamber_pressures_pa(&mut self, out: &mut [(f64, f64); LEGS]) -> Result<(), HalError> {
        self.inner
            .lock()
            .map_err(|_| poisoned())?
            .read_chamber_pressures_pa(out)
    }
    fn read_lvdt_v(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.inner.lock().map_err(|_| poisoned())?.read_lvdt_v(out)
    }
    fn read_hall_a(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.inner.lock().map_err(|_| poisoned())?.read_hall_a(out)
    }
    fn read_supply_pressures_pa(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.inner
            .lock()
            .map_err(|_| poisoned())?
            .read_supply_pressures_pa(out)
    }
}
impl ValveOutputs for SharedPaced {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        self.inner.lock().map_err(|_| poisoned())?.write_valves(cmd)
    }
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.inner
            .lock()
            .map_err(|_| poisoned())?
            .set_valve_enable(enabled)
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.inner.lock().map_err(|_| poisoned())?.heartbeat()
    }
}
impl TimeBase for SharedPaced {
    fn period_s(&self) -> f64 {
        self.inner.lock().map(|p| p.period_s()).unwrap_or(0.001)
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        self.inner
            .lock()
            .map_err(|_| poisoned())?
            .wait_next_period()
    }
}
fn poisoned() -> HalError {
    HalError::Clock {
        fault: hal_traits::FaultKind::Bus,
    }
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
    rig_cfg.realtime.allow_unprivileged = true;
    let mut setup = Setup::load(&opts.configs)?;
    if let Ok(c) = Calibration::load(&rig_cfg.calibration.file) {
        setup.calibration = c;
    }
    let mut scenario = resolve_scenario(&opts.configs, &opts.scenario)?;
    scenario.period_s = rig_cfg.realtime.period_s;
    scenario.duration_s = duration_s;
    let (q0, _, _) = setup
        .reference(&scenario)?
        .pose_at(0.0)
        .map_err(|e| anyhow::anyhow!("scenario `{}`: {e}", scenario.name))?;
    let mut sim = SimRig::from_config_dir(&opts.configs, Some(&Pose::from_vector(&q0)))?;
    sim.set_period_s(rig_cfg.realtime.period_s)?;
    sim.set_watchdog_timeout_s(rig_cfg.gpio.watchdog_timeout_s);
    // The simulated rig rests where its plant starts.
    let q = sim.plant().pose().to_vector();
    if let Some(rest) = &mut rig_cfg.calibration.rest {
        rest.pose = std::array::from_fn(|i| q[i]);
    }
    let rt = hal_linux::rt::apply(&rig_cfg.realtime)?;
    let shared = std::sync::Arc::new(std::sync::Mutex::new(PacedSim {
        sim,
        clock: RtClock::new(rig_cfg.realtime.period_s),
    }));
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
    let outcome = run_on(
        &p,
        &o,
        SharedPaced {
            inner: shared.clone(),
        },
        Some(rt),
    );
    let _ = hal_linux::rt::leave_realtime();
    let outcome = outcome?;
    // If the supervisor stopped the loop early, keep the clock running (valves
    // null, plant stepping) to the end of the minute, so the latency figures
    // always cover the whole dry run.
    let total = (duration_s / p.rig.realtime.period_s).round() as u64;
    let mut rest = SharedPaced {
        inner: shared.clone(),
    };
    let mut lv = [0.0; LEGS];
    let mut done = outcome.report.periods + outcome.report.missed_periods;
    while done < total {
        let t = rest.wait_next_period()?;
        let _ = rest.read_lvdt_v(&mut lv);
        done += 1 + u64::from(t.missed);
    }
    let g = shared.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
    Ok(DryRun {
        outcome,
        latency: g.clock.summary(),
        buckets: g.clock.buckets(1),
    })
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
    s.push_str("# Histogram (us, count)\n");
    for (b, c) in &d.buckets {
        s.push_str(&format!("{b:06} {c:06}\n"));
    }
    s
}
