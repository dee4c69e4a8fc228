//! [`run_from_reference`] on the simulated plant, its output calls and reads
//! recorded in order, a read error injected from a chosen period on.

use std::sync::{Arc, Mutex};

use afc::{ControllerKind, Scenario, Setup};
use hal_sim::SimRig;
use hal_traits::{
    Capabilities, Channel, ChannelKind, LegSensors, SensorFrame, TimeBase, ValveOutputs,
};

use super::*;
use crate::states::Configured;
use crate::supervisor::tests_support;
use rig_config::SupervisorLimits;

/// What the rig saw, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    /// A read (its number, from 0).
    Read(u64),
    /// A valve command written.
    Valves([f64; LEGS]),
    /// The enable line switched.
    Enable(bool),
    /// The host stream's arm input read.
    Arm,
    /// A wait for the next period.
    Wait,
    /// A message logged at `WARN` or above ([`Warnings`]).
    Warn,
}

/// A `tracing` subscriber that records each warning (or error) into the
/// run's events, where the rig's reads and writes are.
struct Warnings(Arc<Mutex<Vec<Event>>>);

impl tracing::Subscriber for Warnings {
    fn enabled(&self, metadata: &tracing::Metadata<'_>) -> bool {
        *metadata.level() <= tracing::Level::WARN
    }
    fn new_span(&self, _: &tracing::span::Attributes<'_>) -> tracing::span::Id {
        tracing::span::Id::from_u64(1)
    }
    fn record(&self, _: &tracing::span::Id, _: &tracing::span::Record<'_>) {}
    fn record_follows_from(&self, _: &tracing::span::Id, _: &tracing::span::Id) {}
    fn event(&self, _: &tracing::Event<'_>) {
        self.0.lock().unwrap().push(Event::Warn);
    }
    fn enter(&self, _: &tracing::span::Id) {}
    fn exit(&self, _: &tracing::span::Id) {}
}

/// An arm input that is always closed and records its reads.
#[derive(Debug)]
struct OrderArm(Arc<Mutex<Vec<Event>>>);

impl hal_traits::ArmSwitch for OrderArm {
    fn poll(&mut self) -> bool {
        self.0.lock().unwrap().push(Event::Arm);
        true
    }
    fn read_errors(&self) -> u64 {
        0
    }
    fn last_fault(&self) -> Option<&dyn core::fmt::Display> {
        None
    }
}

/// A host stream on a loopback port no host talks to, its arm input
/// recording into `events`.
fn host_stream(
    configs: &std::path::Path,
    setup: &Setup,
    park: &Vector6,
    period_s: f64,
    events: &Arc<Mutex<Vec<Event>>>,
) -> crate::host::HostStream {
    let cfg = host_link::HostConfig::load(configs.join("host.toml")).unwrap();
    let limits = motion::ShapingConfig::load(configs.join("shaping.toml"))
        .unwrap()
        .pose;
    let check = motion::WorkspaceCheck::new(*setup.geometry(), cfg.workspace_margin_m);
    let arm = crate::host::LocalArm::Input(Box::new(OrderArm(events.clone())));
    let addr = "127.0.0.1:0".parse().unwrap();
    let key = host_link::Key::new(&[7; 32]);
    crate::host::HostStream::bind(addr, &cfg, key, arm, limits, check, park, period_s, None)
        .unwrap()
}

/// The simulated plant behind a recorder. From read `fail_at` on, a read
/// copies the plant's LVDT channels, then fails with `error` (the Hall
/// channels and the transducers are not reached).
#[derive(Debug)]
struct Probe<'a> {
    sim: &'a mut SimRig,
    events: Arc<Mutex<Vec<Event>>>,
    reads: u64,
    fail_at: u64,
    error: HalError,
}

impl LegSensors for Probe<'_> {
    fn capabilities(&self) -> Capabilities {
        self.sim.capabilities()
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        let k = self.reads;
        self.reads += 1;
        self.events.lock().unwrap().push(Event::Read(k));
        if k < self.fail_at {
            return self.sim.read(frame);
        }
        let mut all = SensorFrame::default();
        self.sim.read(&mut all)?;
        frame.lvdt_v = all.lvdt_v;
        Err(self.error)
    }
}

impl ValveOutputs for Probe<'_> {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        self.events
            .lock()
            .unwrap()
            .push(Event::Valves(*cmd.volts()));
        self.sim.write_valves(cmd)
    }
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.events.lock().unwrap().push(Event::Enable(enabled));
        self.sim.set_valve_enable(enabled)
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.sim.heartbeat()
    }
}

impl TimeBase for Probe<'_> {
    fn period_s(&self) -> f64 {
        self.sim.period_s()
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        self.events.lock().unwrap().push(Event::Wait);
        self.sim.wait_next_period()
    }
}

/// What a run gave: its log rows, its report, the rig's events, and the
/// plant after it (enable line, DAC).
struct Ran {
    rows: Vec<CycleRecord>,
    report: RunReport,
    events: Vec<Event>,
    enabled: bool,
    dac_v: [f64; LEGS],
    period_s: f64,
}

/// `run_from_reference` of the shipped AFC on `paper-sine` for `periods`
/// periods, the plant at rest at the reference's first pose, the shipped
/// supervisor limits; reads fail with `error` from read `fail_at` on. With
/// `host`, the runner's `run` instead, settling on a host stream that is
/// never engaged.
fn run(periods: u64, fail_at: u64, error: HalError, host: bool) -> Ran {
    let events = Arc::new(Mutex::new(Vec::new()));
    run_with(
        periods,
        fail_at,
        error,
        host,
        tests_support::limits(),
        events,
    )
}

/// [`run`] with these supervisor `limits`, the rig's events recorded into
/// `events`.
fn run_with(
    periods: u64,
    fail_at: u64,
    error: HalError,
    host: bool,
    limits: SupervisorLimits,
    events: Arc<Mutex<Vec<Event>>>,
) -> Ran {
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let setup = Setup::load(&configs).unwrap();
    let scenario = Scenario::load(configs.join("scenarios/paper-sine.toml")).unwrap();
    let period_s = scenario.period_s;
    let mut reference = setup.reference(&scenario).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut sim = SimRig::from_config_dir(&configs, Some(&Pose::from_vector(&q0))).unwrap();
    sim.set_period_s(period_s).unwrap();
    let kind = ControllerKind::Afc;
    let mut controller = setup
        .controller(kind, period_s, &setup.model_error(None))
        .unwrap();
    let mut estimator = setup.estimator(period_s).unwrap();
    let settings = setup.loop_settings_for(kind, periods);
    let park = Vector6::from(limits.park_pose);
    let mut supervisor = Supervisor::new(limits, period_s);
    let mut stream = host.then(|| host_stream(&configs, &setup, &park, period_s, &events));
    let mut parts = LoopParts {
        controller: &mut controller,
        estimator: &mut estimator,
        source: match &mut stream {
            Some(h) => Source::Host(h),
            None => Source::Scripted {
                reference: &mut reference,
                first_pose: None,
            },
        },
        calibration: &setup.calibration,
        geometry: *setup.geometry(),
        supervisor: &mut supervisor,
        force_source: settings.force_source,
        areas_m2: settings.areas_m2,
        stop_request: None,
        log_failed: None,
    };
    let probe = Probe {
        sim: &mut sim,
        events: events.clone(),
        reads: 0,
        fail_at,
        error,
    };
    let mut rows = Vec::new();
    let report = drive(probe, &mut parts, periods, host, &mut rows);
    let events = events.lock().unwrap().clone();
    Ran {
        rows,
        report,
        events,
        enabled: sim.valves_enabled(),
        dac_v: *sim.dac_v(),
        period_s,
    }
}

/// `probe` taken to `Inactive`, then `run_from_reference` for `periods`
/// (`host`: the runner's `run`, settling for 1 s), its rows into `rows`.
fn drive<C: Controller + ?Sized>(
    probe: Probe<'_>,
    parts: &mut LoopParts<'_, C>,
    periods: u64,
    host: bool,
    rows: &mut Vec<CycleRecord>,
) -> RunReport {
    let inactive = Configured::new(probe)
        .unwrap()
        .start_calibration()
        .unwrap()
        .accept()
        .unwrap();
    let mut sink = |r: &CycleRecord| rows.push(*r);
    let (_, report) = if host {
        let plan = RunPlan {
            settle_s: 1.0,
            scenario_periods: periods,
            park_at_end: false,
            hold_s: 0.0,
        };
        super::run(inactive, parts, &plan, &mut sink)
    } else {
        run_from_reference(inactive, parts, periods, &mut sink)
    };
    report
}

/// The run ended in the runner's one fault exit on `error`, at the read
/// `fail_at`, with the outputs made safe before anything else was written.
fn assert_held_safe(ran: &Ran, fail_at: u64, error: HalError) {
    let reason = FaultReason::Hardware(error);
    assert_eq!(
        ran.report.ending,
        Ending::Faulted {
            reason,
            stop: StopKind::Hold,
            trip_period: fail_at,
            parked: false,
        }
    );
    let trips: Vec<_> = ran.report.trips().copied().collect();
    assert_eq!(
        trips,
        vec![TripRecord {
            reason,
            period: fail_at,
            stop: StopKind::Hold,
        }]
    );
    assert_eq!(ran.report.periods, fail_at + 1);
    // The failed read's period wrote no command: null, then the enable off.
    let tail = &ran.events[ran.events.len() - 3..];
    assert_eq!(
        tail,
        [
            Event::Read(fail_at),
            Event::Valves([0.0; LEGS]),
            Event::Enable(false)
        ]
    );
    assert!(!ran.enabled, "the plant's enable line is off");
    assert_eq!(ran.dac_v, [0.0; LEGS], "the plant's DAC holds the null");
    // The fault's row: its phase, its trip, the channels read this period
    // (the LVDTs) and NaN for those the failed read did not reach.
    let last = ran.rows.last().unwrap();
    assert_eq!((last.phase, last.trip), (Phase::Fault, Some(reason)));
    assert_eq!(last.reading.tick.index, fail_at);
    assert!(last.reading.raw.lvdt_v.iter().all(|v| v.is_finite()));
    assert!(last.reading.raw.hall_a.iter().all(|a| a.is_nan()));
}

#[test]
fn run_from_reference_is_active_on_the_reference_from_period_0_and_a_trip_ends_safe() {
    const FAIL_AT: u64 = 150;
    let error = HalError::Read {
        channel: Channel::leg(ChannelKind::Hall, 0),
        fault: hal_traits::FaultKind::Bus,
    };
    let ran = run(400, FAIL_AT, error, false);
    // Before the enable: only the null and the enable off (the lifecycle's
    // entries), and no read; the enable's last write is the null.
    let on = ran
        .events
        .iter()
        .position(|e| *e == Event::Enable(true))
        .expect("the run enabled the valves");
    assert!(
        ran.events[..on]
            .iter()
            .all(|e| matches!(e, Event::Valves(v) if *v == [0.0; LEGS])
                || *e == Event::Enable(false)),
        "{:?}",
        &ran.events[..on]
    );
    assert_eq!(ran.events[on - 1], Event::Valves([0.0; LEGS]));
    assert_eq!(ran.events[on + 1], Event::Read(0));
    // Active on the reference from period 0: every period before the trip
    // is the scenario's, at its own time since the reference's start.
    assert_eq!(ran.rows.len() as u64, FAIL_AT + 1);
    for (k, r) in ran.rows[..FAIL_AT as usize].iter().enumerate() {
        assert_eq!((r.phase, r.trip), (Phase::Scenario, None), "period {k}");
        assert_eq!(r.reading.tick.index, k as u64);
        let t = k as f64 * ran.period_s;
        assert!((r.t_scenario_s - t).abs() < 1e-9, "period {k}");
    }
    // Each period wrote its controller's command, and they moved the valves.
    let written: Vec<[f64; LEGS]> = ran.events[on..]
        .iter()
        .filter_map(|e| match e {
            Event::Valves(v) => Some(*v),
            _ => None,
        })
        .collect();
    for (k, r) in ran.rows[..FAIL_AT as usize].iter().enumerate() {
        assert_eq!(&written[k], r.output.command.volts(), "period {k}");
    }
    assert!(written.iter().flatten().any(|v| v.abs() > 0.1));
    assert_held_safe(&ran, FAIL_AT, error);
}

/// A backend that reports a non-finite value itself (`NotFinite` from its
/// read, the reading having found none) is a hardware fault naming its
/// channel, not left to the supervisor's finite check.
#[test]
fn a_backends_own_not_finite_error_is_a_hardware_fault_naming_its_channel() {
    const FAIL_AT: u64 = 40;
    let error = HalError::Read {
        channel: Channel::leg(ChannelKind::Hall, 4),
        fault: hal_traits::FaultKind::NotFinite,
    };
    let ran = run(100, FAIL_AT, error, false);
    assert_held_safe(&ran, FAIL_AT, error);
    let Ending::Faulted { reason, .. } = ran.report.ending else {
        unreachable!()
    };
    let text = reason.to_string();
    assert!(
        text.starts_with("hardware: ") && text.contains("Hall") && text.contains("leg 5"),
        "{text}"
    );
}

/// A host stream's I/O (the socket drained, the arm input read) comes
/// before the period's read. The host never engages here, so the run stays
/// `Inactive` and writes no valve command: this holds the poll's place at
/// the head of the period, not the absence of I/O in an `Active` period
/// (the same `period` function runs both; `Active`'s path is read, checks,
/// controller, write).
#[test]
fn the_host_poll_comes_before_the_periods_read() {
    const FAIL_AT: u64 = 30;
    let error = HalError::Read {
        channel: Channel::leg(ChannelKind::Lvdt, 2),
        fault: hal_traits::FaultKind::Bus,
    };
    let ran = run(100, FAIL_AT, error, true);
    // Settling in `Inactive` (the host never engages) until the read fails.
    assert_held_safe(&ran, FAIL_AT, error);
    // The stream's start reads the arm once; then every period polls (the
    // arm read), reads, and waits.
    let order: Vec<Event> = ran
        .events
        .iter()
        .copied()
        .filter(|e| matches!(e, Event::Arm | Event::Read(_) | Event::Wait))
        .collect();
    let mut expected = vec![Event::Arm];
    for k in 0..=FAIL_AT {
        expected.extend([Event::Arm, Event::Read(k)]);
        if k < FAIL_AT {
            expected.push(Event::Wait);
        }
    }
    assert_eq!(order, expected);
}

/// A supervisor trip's warning is logged after its period's valve write
/// (the controlled stop's first command), never between a read and the
/// write that follows it: no formatting on the path from the sensors to the
/// valves.
#[test]
fn a_trips_warning_comes_after_its_periods_valve_write() {
    let limits = SupervisorLimits {
        following_error_max_m: 1e-4,
        ..tests_support::limits()
    };
    let events = Arc::new(Mutex::new(Vec::new()));
    let never = HalError::Clock {
        fault: hal_traits::FaultKind::Bus,
    };
    let ran = tracing::subscriber::with_default(Warnings(events.clone()), || {
        run_with(300, u64::MAX, never, false, limits, events)
    });
    let first = ran.report.trips().next().expect("the tight limit trips");
    assert_eq!(first.stop, StopKind::Ramp);
    let warn = ran.events.iter().position(|e| *e == Event::Warn);
    let warn = warn.expect("the trip was logged");
    // Its period: the read before it, then the write, then the warning.
    let read = ran.events[..warn]
        .iter()
        .rposition(|e| matches!(e, Event::Read(_)))
        .unwrap();
    assert_eq!(ran.events[read], Event::Read(first.period));
    assert!(
        ran.events[read..warn]
            .iter()
            .any(|e| matches!(e, Event::Valves(_))),
        "{:?}",
        &ran.events[read..=warn]
    );
    // And for every period of the run: no warning between a read and the
    // valve write after it.
    for (r, _) in ran
        .events
        .iter()
        .enumerate()
        .filter(|(_, e)| matches!(e, Event::Read(_)))
    {
        let rest = &ran.events[r + 1..];
        let next = rest
            .iter()
            .position(|e| matches!(e, Event::Valves(_) | Event::Read(_) | Event::Wait));
        let upto = next.unwrap_or(rest.len());
        assert!(
            !rest[..upto].contains(&Event::Warn),
            "after event {r}: {:?}",
            &rest[..upto]
        );
    }
}
