//! `ControlLoop`, the period shared by `control_loop::run` (the simulation)
//! and the rig's supervised loop: stepping it by hand is `run`, bit for bit;
//! a non-finite reading names its channel with every channel already read;
//! `act` writes exactly the controller's command.

use afc::control_loop::{self, ControlLoop, Observer, Record};
use afc::{ControlOutput, ControllerKind, LoopError, ReferenceSample, Setup};
use hal_sim::SimRig;
use hal_traits::{
    Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, SensorFrame, TimeBase,
    ValveCommand, ValveOutputs,
};
use stewart_kin::Pose;

fn configs() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

struct Parts {
    setup: Setup,
    scenario: afc::Scenario,
}

fn parts() -> Parts {
    let setup = Setup::load(configs()).unwrap();
    let scenario = afc::Scenario::load(configs().join("scenarios/paper-sine.toml")).unwrap();
    Parts { setup, scenario }
}

impl Parts {
    /// A fresh run of the AFC on the scenario: its reference, the rig at
    /// its first pose, the controller (the setup's model error) and the
    /// estimator.
    fn fresh(
        &self,
    ) -> (
        afc::ReferenceGenerator,
        SimRig,
        afc::AnyController,
        afc::StateEstimator,
    ) {
        let (s, period_s) = (&self.setup, self.scenario.period_s);
        let mut reference = s.reference(&self.scenario).unwrap();
        let sim = rig(self, &mut reference);
        let err = s.model_error(None);
        let ctl = s.controller(ControllerKind::Afc, period_s, &err).unwrap();
        (reference, sim, ctl, s.estimator(period_s).unwrap())
    }
}

fn rig(p: &Parts, reference: &mut afc::ReferenceGenerator) -> SimRig {
    let (q0, _, _) = reference.pose_at(0.0).unwrap();
    let mut rig = SimRig::from_config_dir(configs(), Some(&Pose::from_vector(&q0))).unwrap();
    rig.set_period_s(p.scenario.period_s).unwrap();
    rig
}

#[derive(Default)]
struct Keep(Vec<([f64; LEGS], ControlOutput)>);

impl Observer for Keep {
    fn observe(&mut self, r: &Record<'_>) {
        self.0.push((*r.lvdt_v, *r.output));
    }
}

#[test]
fn stepping_the_period_by_hand_is_run_to_the_bit() {
    const N: u64 = 200;
    let p = parts();
    let settings = p.setup.loop_settings(N);

    let (mut reference, mut sim, mut ctl, mut est) = p.fresh();
    let mut kept = Keep::default();
    control_loop::run(
        &mut sim,
        &mut ctl,
        &mut est,
        &mut reference,
        &settings,
        &mut kept,
    )
    .unwrap();

    let (mut reference, mut sim, mut ctl, mut est) = p.fresh();
    sim.write_valves(&ValveCommand::NULL).unwrap();
    sim.set_valve_enable(true).unwrap();
    afc::Controller::reset(&mut ctl);
    let mut cycle = ControlLoop::new();
    let mut sample = ReferenceSample::default();
    let mut t_s = 0.0;
    for period in 0..N {
        cycle
            .sense(&mut sim, &settings, &mut est, period, t_s)
            .unwrap();
        reference.sample(t_s, &mut sample).unwrap();
        let out = *cycle
            .act(|c| sim.write_valves(c), &mut ctl, &sample, period, t_s)
            .unwrap();
        let (lvdt, expected) = &kept.0[period as usize];
        assert_eq!(
            &cycle.reading().raw.lvdt_v,
            lvdt,
            "period {period}: readings"
        );
        assert_eq!(&out, expected, "period {period}: output");
        t_s = sim.wait_next_period().unwrap().t_s;
    }
    // The comparison is not vacuous: the controller moved the valves.
    let moved = kept.0.iter().map(|(_, o)| o.command.volts()[0].abs());
    assert!(moved.fold(0.0, f64::max) > 0.1);
}

/// Hall of leg 3 reads NaN; valves recorded.
struct Faulty {
    sim: SimRig,
    written: Vec<ValveCommand>,
}

impl LegSensors for Faulty {
    /// No pressure transducers on this rig.
    fn capabilities(&self) -> hal_traits::Capabilities {
        hal_traits::Capabilities::NONE
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        self.sim.read(frame)?;
        frame.hall_a[2] = f64::NAN;
        (frame.chamber_pa, frame.supply_pa) = (None, None);
        Ok(())
    }
}

impl ValveOutputs for Faulty {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        self.written.push(*cmd);
        Ok(())
    }
    fn set_valve_enable(&mut self, _enabled: bool) -> Result<(), HalError> {
        Ok(())
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.sim.heartbeat()
    }
}

#[test]
fn a_nan_reading_names_its_channel_and_act_writes_the_controllers_command() {
    let p = parts();
    let s = &p.setup;
    let settings = s.loop_settings(1);
    let mut reference = s.reference(&p.scenario).unwrap();
    let mut f = Faulty {
        sim: rig(&p, &mut reference),
        written: Vec::new(),
    };
    let mut est = s.estimator(p.scenario.period_s).unwrap();
    let mut cycle = ControlLoop::new();
    let err = cycle
        .sense(&mut f, &settings, &mut est, 7, 0.07)
        .unwrap_err();
    assert_eq!(
        err,
        LoopError::Hal {
            period: 7,
            error: HalError::Read {
                channel: Channel::leg(ChannelKind::Hall, 2),
                fault: FaultKind::NotFinite,
            },
        }
    );
    // Every channel was read before the check: the LVDTs are there (the
    // platform sits near mid-stroke: within a few volts of 0).
    let sensed = cycle.reading();
    assert!(
        sensed
            .raw
            .lvdt_v
            .iter()
            .all(|v| v.is_finite() && v.abs() < 10.0)
    );
    assert!(sensed.raw.lvdt_v.iter().any(|v| *v != 0.0));
    assert!(sensed.leg_length_m.iter().all(|l| (1.0..1.6).contains(l)));
    assert!(sensed.leg_force_n[2].is_nan());

    // With the NaN gone, sense and act: the written command is the output's.
    let mut ctl = s
        .controller(
            ControllerKind::Afc,
            p.scenario.period_s,
            &s.model_error(None),
        )
        .unwrap();
    let mut sample = ReferenceSample::default();
    reference.sample(0.0, &mut sample).unwrap();
    cycle
        .sense(&mut f.sim, &settings, &mut est, 0, 0.0)
        .unwrap();
    let out = *cycle
        .act(|c| f.write_valves(c), &mut ctl, &sample, 0, 0.0)
        .unwrap();
    assert_eq!(f.written, vec![out.command]);
}

/// Chamber pressures with a NaN on leg 5's rod side.
struct NanPressure(SimRig);

impl LegSensors for NanPressure {
    /// Chamber transducers only.
    fn capabilities(&self) -> hal_traits::Capabilities {
        hal_traits::Capabilities::pressures(true, false)
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        self.0.read(frame)?;
        frame.supply_pa = None;
        if let Some(p) = &mut frame.chamber_pa {
            p[4].1 = f64::NAN;
        }
        Ok(())
    }
}

#[test]
fn with_the_pressure_force_source_a_nan_pressure_names_its_leg() {
    let p = parts();
    let s = &p.setup;
    let mut settings = s.loop_settings(1);
    let mut reference = s.reference(&p.scenario).unwrap();
    let mut est = s.estimator(p.scenario.period_s).unwrap();
    let mut cycle = ControlLoop::new();
    // Hall source: the rig has the transducers, so the period's one reading
    // reads them all the same and finds the NaN (the force does not use it).
    let mut r = NanPressure(rig(&p, &mut reference));
    let hall = cycle
        .sense(&mut r, &settings, &mut est, 0, 0.0)
        .unwrap_err();
    assert_eq!(
        hall,
        LoopError::Hal {
            period: 0,
            error: HalError::Read {
                channel: Channel::leg(ChannelKind::Pressure, 4),
                fault: FaultKind::NotFinite,
            },
        }
    );
    assert!(cycle.reading().leg_force_n.iter().all(|f| f.is_finite()));
    assert_eq!(
        cycle.reading().non_finite,
        Some(Channel::leg(ChannelKind::Pressure, 4))
    );
    settings.force_source = afc::ForceSource::Pressure;
    let err = cycle
        .sense(&mut r, &settings, &mut est, 3, 0.03)
        .unwrap_err();
    assert_eq!(
        err,
        LoopError::Hal {
            period: 3,
            error: HalError::Read {
                channel: Channel::leg(ChannelKind::Pressure, 4),
                fault: FaultKind::NotFinite,
            },
        }
    );
    assert_eq!(
        err.to_string(),
        "at period 3: reading the chamber pressure channel of leg 5 failed: reading is not finite"
    );
}

#[test]
fn the_pressure_force_source_on_a_rig_without_chamber_transducers_is_refused() {
    let p = parts();
    let s = &p.setup;
    let mut settings = s.loop_settings(1);
    settings.force_source = afc::ForceSource::Pressure;
    let mut reference = s.reference(&p.scenario).unwrap();
    let mut f = Faulty {
        sim: rig(&p, &mut reference),
        written: Vec::new(),
    };
    let mut est = s.estimator(p.scenario.period_s).unwrap();
    let mut cycle = ControlLoop::new();
    let err = cycle
        .sense(&mut f, &settings, &mut est, 2, 0.02)
        .unwrap_err();
    assert_eq!(
        err,
        LoopError::Hal {
            period: 2,
            error: HalError::Read {
                channel: Channel::global(ChannelKind::Pressure),
                fault: FaultKind::Unsupported,
            },
        }
    );
    assert_eq!(cycle.reading().raw.chamber_pa, None);
    // The same rig's sensors with the chamber transducers: the force is theirs.
    let r = cycle
        .sense(&mut f.sim, &settings, &mut est, 2, 0.02)
        .unwrap();
    let (a1, a2) = settings.areas_m2;
    let (p1, p2) = r.raw.chamber_pa.unwrap()[0];
    assert_eq!(r.leg_force_n[0], a1 * p1 - a2 * p2);
}

/// A rig's sensors that read the LVDT channels, then fail on the Hall
/// channels from period `fail_from` on; with chamber transducers (never
/// reached after a failure) and no supply transducers.
struct HallFails {
    period: u64,
    fail_from: u64,
}

impl LegSensors for HallFails {
    fn capabilities(&self) -> hal_traits::Capabilities {
        hal_traits::Capabilities::pressures(true, false)
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        let k = self.period as f64;
        self.period += 1;
        frame.lvdt_v = core::array::from_fn(|i| 0.1 * k + 0.01 * i as f64);
        if self.period > self.fail_from {
            return Err(HalError::Read {
                channel: Channel::leg(ChannelKind::Hall, 0),
                fault: FaultKind::Bus,
            });
        }
        frame.hall_a = [0.5 + k; LEGS];
        frame.chamber_pa = Some([(1e6 + k, 2e6 + k); LEGS]);
        Ok(())
    }
}

#[test]
fn a_read_that_fails_part_way_leaves_nan_not_the_last_periods_values() {
    let p = parts();
    let settings = p.setup.loop_settings(1);
    let mut sensors = HallFails {
        period: 0,
        fail_from: 1,
    };
    let mut r = afc::Reading::default();
    r.read(&mut sensors, &settings).unwrap();
    assert_eq!(r.raw.hall_a, [0.5; LEGS]);
    assert_eq!(r.raw.chamber_pa, Some([(1e6, 2e6); LEGS]));
    assert_eq!(r.raw.supply_pa, None);
    let err = r.read(&mut sensors, &settings).unwrap_err();
    assert_eq!(
        err,
        HalError::Read {
            channel: Channel::leg(ChannelKind::Hall, 0),
            fault: FaultKind::Bus,
        }
    );
    // The LVDT channels, read before the failure, hold this period's values
    // (and their calibrated lengths), not the last period's.
    let lvdt: [f64; LEGS] = core::array::from_fn(|i| 0.1 + 0.01 * i as f64);
    assert_eq!(r.raw.lvdt_v, lvdt);
    let mut lengths = [0.0; LEGS];
    settings.lvdt.apply(&lvdt, &mut lengths);
    assert_eq!(r.leg_length_m, lengths);
    // The channels not reached are NaN: the Hall channels and their forces,
    // the chamber transducers the rig has; the supply it lacks stays `None`.
    assert!(r.raw.hall_a.iter().all(|a| a.is_nan()));
    assert!(r.leg_force_n.iter().all(|f| f.is_nan()));
    let chamber = r.raw.chamber_pa.expect("a transducer the rig has is Some");
    assert!(chamber.iter().all(|(a, b)| a.is_nan() && b.is_nan()));
    assert_eq!(r.raw.supply_pa, None);
    // The failed read is the error, not a non-finite value found after it.
    assert_eq!(r.non_finite, None);
    assert_eq!(r.fk_residual_m, None);
}
