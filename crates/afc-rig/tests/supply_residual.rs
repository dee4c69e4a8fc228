//! Study: does the supervisor's supply-loss force residual
//! (`[supervisor.supply_residual]`, `Supervisor::with_hydraulics`) find a lost
//! supply without pressure transducers (LVDT + Hall only), and stay quiet on
//! healthy runs? Figures in docs/rig.md "Supply loss".
//!
//! What is measured is the production code: the in-process simulation
//! (`afc::control_loop::run` on `hal_sim::SimRig`, the AFC controller, 1 kHz)
//! feeds, every period, the same reading and demand the rig runner builds
//! (`runner.rs`, active loop: raw LVDT and Hall readings, lengths and forces
//! through the calibration, the reference's leg lengths, the command written
//! *last* period, the FK residual) to a bank of real [`Supervisor`]s, one per
//! detector setting (window N, valve-model error fraction c; the 1.3 x LVDT
//! noise margin is a constant of the code and is not varied). Their
//! per-leg evidence is read with `Supervisor::supply_residual_evidence_nats`,
//! their trips from `Supervisor::check`.
//!
//! The supervisor does not latch: after a trip (e.g. the following-error
//! limit on paper-step's 0.5 m step) the observations keep coming, as if the
//! run went on, so the residual is measured over the whole run; such other
//! trips are counted and printed.

use std::path::PathBuf;

use afc::{ControllerKind, Setup};
use hal_sim::SimRig;
use hal_traits::{
    HalError, LEGS, LegSensors, SensorFrame, Tick, TimeBase, ValveCommand, ValveOutputs,
};
use rig_config::SupplyResidualLimits;
use rig_loop::supervisor::tests_support::{self, CheckObservation, Observation};
use rig_loop::supervisor::{FaultReason, Supervisor};
use stewart_kin::{Geometry, Pose, Vector6};

fn configs() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs"))
}

/// SimRig that loses leg `fault.0`'s supply at tick `fault.1`.
struct Faulty {
    inner: SimRig,
    fault: Option<(usize, u64)>,
}
impl LegSensors for Faulty {
    /// No pressure transducers on this rig.
    fn capabilities(&self) -> hal_traits::Capabilities {
        hal_traits::Capabilities::NONE
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        self.inner.read(frame)?;
        (frame.chamber_pa, frame.supply_pa) = (None, None);
        Ok(())
    }
}
impl ValveOutputs for Faulty {
    fn write_valves(&mut self, c: &ValveCommand) -> Result<(), HalError> {
        self.inner.write_valves(c)
    }
    fn set_valve_enable(&mut self, e: bool) -> Result<(), HalError> {
        self.inner.set_valve_enable(e)
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.inner.heartbeat()
    }
}
impl TimeBase for Faulty {
    fn period_s(&self) -> f64 {
        self.inner.period_s()
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        if let Some((leg, at)) = self.fault
            && self.inner.tick() + 1 == at
        {
            // Lost during the period that ends at tick `at`.
            self.inner.set_supply_lost(leg, true).unwrap();
        }
        self.inner.wait_next_period()
    }
}

/// The detector settings studied: (window N, model error fraction c).
const SETTINGS: [(usize, f64); 7] = [
    (5, 0.05),
    (5, 0.1),
    (10, 0.05),
    (10, 0.1),
    (20, 0.05),
    (20, 0.1),
    (5, 0.2),
];

/// The shipped one (configs/rig.toml): N = 5, c = 0.1.
const SHIPPED: usize = 1;

/// The shipped limits with the residual's window and model error replaced.
fn limits(n: usize, c: f64) -> rig_config::SupervisorLimits {
    let mut l = tests_support::limits();
    let r = l.supply_residual.unwrap();
    l.supply_residual = Some(SupplyResidualLimits {
        window_periods: n,
        model_error_fraction: c,
        ..r
    });
    l
}

/// What one supervisor of the bank saw in a run.
#[derive(Clone, Debug, Default)]
struct Seen {
    /// Largest evidence before the fault (whole run if none), nats, period, leg.
    max_nats: (f64, u64, usize),
    /// `SupplyLost` trips before the fault (whole run if none): (period, leg).
    false_trips: Vec<(u64, usize)>,
    /// Periods some other check tripped.
    other_trips: u64,
    /// The first other trip's message.
    first_other: Option<String>,
    /// From the fault on, per period: the evidence (None: window not full).
    after: Vec<Option<[f64; LEGS]>>,
    /// First `SupplyLost` trip from the fault on: (period after the fault, leg).
    trip: Option<(u64, usize)>,
}

/// Observer that drives the supervisor bank with the runner's observations.
struct Bank {
    lvdt: hal_traits::LvdtCalibration,
    hall: afc::HallCalibration,
    geometry: Geometry,
    sups: Vec<Supervisor>,
    seen: Vec<Seen>,
    last_command_v: [f64; LEGS],
    fault_at: Option<u64>,
}

impl afc::Observer for Bank {
    fn observe(&mut self, r: &afc::Record<'_>) {
        let mut leg_length_m = [0.0; LEGS];
        self.lvdt.apply(r.lvdt_v, &mut leg_length_m);
        let mut leg_force_n = [0.0; LEGS];
        self.hall.apply(r.hall_a, &mut leg_force_n);
        // The runner's FK residual: the estimate's legs against the readings.
        let fk = self
            .geometry
            .leg_lengths(&Pose::from_vector(&r.estimate.q))
            .map(|l| (l - Vector6::from(leg_length_m)).amax())
            .unwrap_or(f64::INFINITY);
        let o = Observation {
            reading: afc::Reading {
                tick: r.tick,
                raw: SensorFrame {
                    lvdt_v: *r.lvdt_v,
                    hall_a: *r.hall_a,
                    ..SensorFrame::default()
                },
                leg_length_m,
                leg_force_n,
                estimate: *r.estimate,
                fk_residual_m: Some(fk),
                ..afc::Reading::default()
            },
            desired_length_m: Some(r.reference.leg_length_m.into()),
            last_command_v: self.last_command_v,
            ramp_from_measured: false,
        };
        let k = r.tick.index;
        let after_fault = self.fault_at.map(|at| k.checked_sub(at));
        for (s, seen) in self.sups.iter_mut().zip(self.seen.iter_mut()) {
            let result = s.check_obs(&o);
            let evidence = s.supply_residual_evidence_nats();
            match after_fault {
                Some(Some(d)) => {
                    seen.after.push(evidence);
                    if let (Err(FaultReason::SupplyLost { leg, .. }), None) = (result, seen.trip) {
                        seen.trip = Some((d, leg));
                    }
                }
                _ => {
                    if let Some(e) = evidence {
                        for (leg, &v) in e.iter().enumerate() {
                            if v > seen.max_nats.0 {
                                seen.max_nats = (v, k, leg);
                            }
                        }
                    }
                    if let Err(FaultReason::SupplyLost { leg, .. }) = result {
                        seen.false_trips.push((k, leg));
                    }
                }
            }
            match result {
                Ok(()) | Err(FaultReason::SupplyLost { .. }) => {}
                Err(e) => {
                    seen.other_trips += 1;
                    if seen.first_other.is_none() {
                        seen.first_other = Some(format!("period {k}: {e}"));
                    }
                }
            }
        }
        self.last_command_v = *r.output.command.volts();
    }
}

/// Run `scenario` (with the controller's deliberate model error), up to
/// `periods`, leg `fault.0`'s supply lost at tick `fault.1`.
fn run(
    setup: &Setup,
    scenario: &str,
    model_error: f64,
    periods: u64,
    fault: Option<(usize, u64)>,
) -> Vec<Seen> {
    let c = configs();
    let mut scen = afc::Scenario::load(c.join(format!("scenarios/{scenario}.toml"))).unwrap();
    scen.model_error_fraction = Some(model_error);
    let mut reference = setup.reference(&scen).unwrap();
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut sim = SimRig::from_config_dir(&c, Some(&Pose::from_vector(&q0))).unwrap();
    sim.set_period_s(scen.period_s).unwrap();
    let mut rig = Faulty { inner: sim, fault };
    let error = setup.model_error(scen.model_error_fraction);
    let mut ctl = setup
        .controller(ControllerKind::Afc, scen.period_s, &error)
        .unwrap();
    let mut est = setup.estimator(scen.period_s).unwrap();
    let settings = setup.loop_settings(periods.min(scen.periods()));
    // The supervisor gets the nominal model, never the deliberate error (as
    // app/run.rs: `with_hydraulics(p.setup.hydraulics)`).
    let sups: Vec<Supervisor> = SETTINGS
        .iter()
        .map(|&(n, c)| {
            Supervisor::new(limits(n, c), scen.period_s).with_hydraulics(setup.hydraulics)
        })
        .collect();
    assert!(sups.iter().all(Supervisor::supply_residual_active));
    let mut bank = Bank {
        lvdt: settings.lvdt,
        hall: settings.hall,
        geometry: *setup.geometry(),
        seen: vec![
            Seen {
                max_nats: (f64::MIN, 0, 0),
                ..Default::default()
            };
            sups.len()
        ],
        sups,
        last_command_v: [0.0; LEGS],
        fault_at: fault.map(|f| f.1),
    };
    afc::control_loop::run(
        &mut rig,
        &mut ctl,
        &mut est,
        &mut reference,
        &settings,
        &mut bank,
    )
    .unwrap();
    bank.seen
}

/// First period from the fault on whose evidence on some leg exceeds `thr`:
/// (periods after the fault, the leg with the most evidence).
fn first_over(after: &[Option<[f64; LEGS]>], thr: f64) -> Option<(u64, usize)> {
    after.iter().enumerate().find_map(|(d, e)| {
        let e = (*e)?;
        let (leg, &v) = e
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))?;
        (v >= thr).then_some((d as u64, leg))
    })
}

#[test]
fn the_supervisors_force_residual_separates_supply_loss_from_healthy_runs() {
    let setup = Setup::load(configs()).unwrap();
    let threshold = tests_support::limits()
        .supply_residual
        .unwrap()
        .threshold_nats;
    let healthy_runs = [
        ("paper-sine-1ms", 0.0),
        ("paper-sine-1ms", 0.2),
        ("multi-axis-1ms", 0.0),
        ("multi-axis-1ms", 0.2),
        ("paper-step-1ms", 0.0),
        ("paper-step-1ms", 0.2),
    ];
    let healthy: Vec<(String, Vec<Seen>)> = healthy_runs
        .iter()
        .map(|&(sc, me)| (format!("{sc} me {me}"), run(&setup, sc, me, 10_000, None)))
        .collect();
    let fault_times = [2000u64, 2250, 2500, 2750, 3000, 3500];
    let tail = 200;
    let faults: Vec<(usize, u64, Vec<Seen>)> = fault_times
        .iter()
        .flat_map(|&at| (0..LEGS).map(move |leg| (leg, at)))
        .map(|(leg, at)| {
            (
                leg,
                at,
                run(&setup, "paper-sine-1ms", 0.0, at + tail, Some((leg, at))),
            )
        })
        .collect();

    print_table(&healthy, &faults, &fault_times, threshold);
    // The shipped setting, asserted.
    assert_shipped(&healthy, &faults, threshold, tail);
}

/// Every setting's healthy maxima and fault latencies, for the record.
fn print_table(
    healthy: &[(String, Vec<Seen>)],
    faults: &[(usize, u64, Vec<Seen>)],
    fault_times: &[u64],
    threshold: f64,
) {
    for (j, &(n, c)) in SETTINGS.iter().enumerate() {
        let shipped = if j == SHIPPED { " (shipped)" } else { "" };
        eprintln!("N = {n}, c = {c}{shipped}:");
        let mut hmax = f64::MIN;
        for (name, seen) in healthy {
            let s = &seen[j];
            hmax = hmax.max(s.max_nats.0);
            eprintln!(
                "  healthy {name}: max {:.1} nats (period {}, leg {}); SupplyLost trips {}; other trips {}{}",
                s.max_nats.0,
                s.max_nats.1,
                s.max_nats.2 + 1,
                s.false_trips.len(),
                s.other_trips,
                s.first_other
                    .as_ref()
                    .map(|m| format!(", first {m}"))
                    .unwrap_or_default(),
            );
        }
        // The fault runs before the fault are healthy too.
        let pre = faults
            .iter()
            .map(|f| f.2[j].max_nats.0)
            .fold(f64::MIN, f64::max);
        eprintln!("  fault runs before the fault: max {pre:.1} nats");
        hmax = hmax.max(pre);
        let thr2 = 2.0 * hmax.max(1.0);
        eprintln!("  healthy max {hmax:.1} nats; latency (periods) by loss time, legs 1-6:");
        for &at in fault_times {
            let fmt = |lat: Option<(u64, usize)>, leg: usize| match lat {
                Some((d, l)) if l == leg => format!("{d}"),
                Some((d, l)) => format!("{d}WRONG(leg {})", l + 1),
                None => "-".into(),
            };
            let (mut a, mut b) = (String::new(), String::new());
            for (leg, _, seen) in faults.iter().filter(|f| f.1 == at) {
                a += &format!(" {}", fmt(seen[j].trip, *leg));
                b += &format!(" {}", fmt(first_over(&seen[j].after, thr2), *leg));
            }
            eprintln!(
                "    t = {:.2} s: trip at {threshold} nats:{a} | at 2 x healthy max ({thr2:.1}):{b}",
                at as f64 * 1e-3
            );
        }
    }
}

/// The shipped setting: no false trips, healthy evidence under 0.6 x the
/// threshold, every loss found on its leg in the stated latency.
fn assert_shipped(
    healthy: &[(String, Vec<Seen>)],
    faults: &[(usize, u64, Vec<Seen>)],
    threshold: f64,
    tail: u64,
) {
    let j = SHIPPED;
    for (name, seen) in healthy {
        let s = &seen[j];
        assert!(
            s.false_trips.is_empty(),
            "{name}: false trips {:?}",
            s.false_trips
        );
        // Stated bound: healthy evidence below 0.6 x the threshold.
        assert!(s.max_nats.0 < 0.6 * threshold, "{name}: {:?}", s.max_nats);
    }
    for (leg, at, seen) in faults {
        let s = &seen[j];
        assert!(
            s.false_trips.is_empty(),
            "leg {} at {at}: before the fault {:?}",
            leg + 1,
            s.false_trips
        );
        assert!(
            s.max_nats.0 < 0.6 * threshold,
            "leg {} at {at}: before the fault {:?}",
            leg + 1,
            s.max_nats
        );
        // The accessor and the trip agree: the trip is the first period the
        // evidence reaches the threshold, on the leg with the most.
        assert_eq!(
            s.trip,
            first_over(&s.after, threshold),
            "leg {} at {at}",
            leg + 1
        );
        let (d, l) = s
            .trip
            .unwrap_or_else(|| panic!("leg {} lost at {at}: not found in {tail} periods", leg + 1));
        // Never the wrong leg.
        assert_eq!(
            l,
            *leg,
            "leg {} lost at {at}: tripped leg {}",
            leg + 1,
            l + 1
        );
        // In motion (not at a turning point): within 10 periods.
        if [2000, 2250, 2750, 3000].contains(at) {
            assert!(d <= 10, "leg {} lost at {at}: {d} periods", leg + 1);
        } else {
            // At a turning point (valve near null): when the controller
            // opens it again, within 60 periods (measured 33-46).
            assert!(d <= 60, "leg {} lost at {at}: {d} periods", leg + 1);
        }
    }
}
