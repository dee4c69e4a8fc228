//! SimRig behind hal-traits: sensor truth and noise, determinism, valve
//! enable, command contract, fault injection, time base.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use hal_sim::{PlantConfig, SensorFault, SimError, SimRig};
use hal_traits::{
    Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, SensorFrame, TimeBase,
    ValveCommand, ValveOutputs,
};

fn rig() -> SimRig {
    SimRig::from_config_dir(CONFIGS, None).unwrap()
}

fn frame(r: &mut SimRig) -> SensorFrame {
    let mut f = SensorFrame::default();
    r.read(&mut f).unwrap();
    f
}

fn lvdt(r: &mut SimRig) -> [f64; LEGS] {
    frame(r).lvdt_v
}

fn hall(r: &mut SimRig) -> [f64; LEGS] {
    frame(r).hall_a
}

fn supply(r: &mut SimRig) -> [f64; LEGS] {
    frame(r).supply_pa.unwrap()
}

#[test]
fn sensors_follow_the_true_laws_with_the_configured_noise() {
    let mut r = rig();
    r.start_holding();
    let cfg = *r.config();
    let n = 400;
    let mut sum = [0.0; LEGS];
    let mut sum2 = [0.0; LEGS];
    let mut hsum = [0.0; LEGS];
    let mut hsum2 = [0.0; LEGS];
    for _ in 0..n {
        r.wait_next_period().unwrap();
        let v = lvdt(&mut r);
        let h = hall(&mut r);
        for i in 0..LEGS {
            sum[i] += v[i];
            sum2[i] += v[i] * v[i];
            hsum[i] += h[i];
            hsum2[i] += h[i] * h[i];
        }
    }
    let legs = r.plant().legs();
    for i in 0..LEGS {
        let truth_v = (legs.lengths_m[i] - cfg.lvdt.offset_m[i]) / cfg.lvdt.gain_m_per_v[i];
        let mean = sum[i] / n as f64;
        let sd = (sum2[i] / n as f64 - mean * mean).sqrt();
        // Mean within 4 standard errors; rms within 20 % of the configured one.
        let se = cfg.lvdt.noise_rms_v / (n as f64).sqrt();
        assert!(
            (mean - truth_v).abs() < 4.0 * se + cfg.lvdt.adc.lsb(),
            "leg {i}: {mean} vs {truth_v}"
        );
        assert!(
            (sd / cfg.lvdt.noise_rms_v - 1.0).abs() < 0.2,
            "leg {i}: sd {sd}"
        );
        let f = legs.outputs[i].force_n;
        let truth_a = f / cfg.hall.force_n_per_a[i] + cfg.hall.offset_a[i];
        let hmean = hsum[i] / n as f64;
        let hsd = (hsum2[i] / n as f64 - hmean * hmean).sqrt();
        let hse = cfg.hall.noise_rms_a / (n as f64).sqrt();
        assert!(
            (hmean - truth_a).abs() < 4.0 * hse + cfg.hall.adc.lsb(),
            "leg {i}: {hmean} vs {truth_a}"
        );
        assert!(
            (hsd / cfg.hall.noise_rms_a - 1.0).abs() < 0.2,
            "leg {i}: hall sd {hsd}"
        );
        // The nominal calibration (a = 0.03, b = 1.30) is off by the true law's
        // deviation: millimetres, as a real rig before calibration.
        let nominal_length = 0.03 * mean + 1.30;
        let cal_error = nominal_length - legs.lengths_m[i];
        assert!(
            cal_error.abs() > 1e-4 && cal_error.abs() < 0.01,
            "leg {i}: {cal_error}"
        );
    }
}

#[test]
fn same_seed_same_run_other_seed_other_noise() {
    let run = |seed: u64| {
        let mut cfg = plant_config();
        cfg.seed = seed;
        let plant = shipped_plant_at(&home());
        let mut r = SimRig::new(plant, &cfg).unwrap();
        r.start_holding();
        let mut out = Vec::new();
        for k in 0..50 {
            let mut u = *r.plant().holding_command_v();
            u[k % 6] += 0.5;
            r.write_valves(&ValveCommand::new(u).unwrap()).unwrap();
            r.wait_next_period().unwrap();
            out.push((lvdt(&mut r), hall(&mut r), *r.plant().state()));
        }
        out
    };
    let a = run(7);
    let b = run(7);
    let c = run(8);
    assert_eq!(a, b, "same seed must be bit-identical");
    assert!(
        a.iter().zip(c.iter()).any(|(x, y)| x.0 != y.0),
        "other seed, same LVDT noise"
    );
    // The plant itself does not depend on the noise seed.
    assert_eq!(a.last().map(|x| x.2), c.last().map(|x| x.2));
}

#[test]
fn enable_off_forces_null_and_commands_are_clamped_by_contract() {
    let mut r = rig();
    // Starts disabled: whatever is written, the spools go to null.
    assert!(!r.valves_enabled());
    r.write_valves(&ValveCommand::new([5.0; LEGS]).unwrap())
        .unwrap();
    r.wait_next_period().unwrap();
    r.wait_next_period().unwrap();
    for l in &r.plant().state().legs {
        assert!(l.spool_pos.abs() < 1e-3, "spool {}", l.spool_pos);
    }
    // Enabled: the spools follow the latched DAC value.
    r.set_valve_enable(true).unwrap();
    r.wait_next_period().unwrap();
    r.wait_next_period().unwrap();
    for l in &r.plant().state().legs {
        assert!((l.spool_pos - 0.5).abs() < 1e-3, "spool {}", l.spool_pos);
    }
    // Out of range is clamped by ValveCommand before it reaches the rig.
    let c = ValveCommand::new([15.0, -15.0, 3.0, 0.0, 0.0, 0.0]).unwrap();
    r.write_valves(&c).unwrap();
    assert_eq!(r.dac_v(), &[10.0, -10.0, 3.0, 0.0, 0.0, 0.0]);
    assert_eq!(
        r.plant().valve_commands_v(),
        &[10.0, -10.0, 3.0, 0.0, 0.0, 0.0]
    );
    // A NaN never becomes a command: refused with its leg, rig untouched.
    let before = r.plant().state().legs;
    let mut bad = [0.0; LEGS];
    bad[4] = f64::NAN;
    assert_eq!(
        ValveCommand::new(bad),
        Err(HalError::NonFiniteCommand { leg: 4 })
    );
    assert_eq!(r.dac_v(), &[10.0, -10.0, 3.0, 0.0, 0.0, 0.0]);
    assert_eq!(r.plant().state().legs, before);
    // Off again: null.
    r.set_valve_enable(false).unwrap();
    assert_eq!(r.plant().valve_commands_v(), &[0.0; LEGS]);
}

/// The external heartbeat watchdog: a heartbeat each period keeps the relay
/// closed; without one for the timeout it opens (spools to null, the enable
/// line still on), and stays open until the enable goes low and high again.
#[test]
fn the_watchdog_relay_opens_after_its_timeout_without_a_heartbeat() {
    let mut r = rig();
    let period = r.period_s();
    r.set_watchdog_timeout_s(Some(10.0 * period));
    r.write_valves(&ValveCommand::new([2.0; LEGS]).unwrap())
        .unwrap();
    r.set_valve_enable(true).unwrap();
    for _ in 0..50 {
        r.heartbeat().unwrap();
        r.wait_next_period().unwrap();
        assert!(r.valves_live());
    }
    assert_eq!(r.plant().valve_commands_v(), &[2.0; LEGS]);
    // The heartbeat stops: ten periods on the command, then null.
    let mut live = 0;
    for _ in 0..30 {
        r.wait_next_period().unwrap();
        if r.valves_live() {
            live += 1;
        }
    }
    assert_eq!(
        live, 9,
        "periods the relay stayed closed after the last beat"
    );
    assert!(
        r.valves_enabled(),
        "the enable line is the loop's, still on"
    );
    assert_eq!(r.plant().valve_commands_v(), &[0.0; LEGS]);
    // A late heartbeat does not close it again ...
    r.heartbeat().unwrap();
    r.wait_next_period().unwrap();
    assert!(!r.valves_live());
    // ... the enable cycled low and high does.
    r.set_valve_enable(false).unwrap();
    r.set_valve_enable(true).unwrap();
    r.heartbeat().unwrap();
    r.wait_next_period().unwrap();
    assert!(r.valves_live());
    assert_eq!(r.plant().valve_commands_v(), &[2.0; LEGS]);
}

#[test]
fn time_base_advances_one_period_per_call() {
    let mut r = rig();
    assert_eq!(r.period_s(), 0.01);
    let t0 = r.plant().time_s();
    let tick = r.wait_next_period().unwrap();
    assert_eq!(tick.index, 1);
    assert!((tick.t_s - 0.01).abs() < 1e-12);
    assert!((r.plant().time_s() - t0 - 0.01).abs() < 1e-12);
    r.set_period_s(0.001).unwrap();
    let tick = r.wait_next_period().unwrap();
    assert_eq!(tick.index, 2);
    assert!((r.plant().time_s() - 0.011).abs() < 1e-12);
    assert!(matches!(
        r.set_period_s(0.00015),
        Err(SimError::BadPeriod { .. })
    ));
    assert!(matches!(
        r.set_period_s(f64::NAN),
        Err(SimError::BadPeriod { .. })
    ));
}

#[test]
fn sensor_faults_stuck_dropped_nan_spike_offset() {
    let mut r = rig();
    r.start_holding();
    r.wait_next_period().unwrap();
    let before = lvdt(&mut r);
    r.set_sensor_fault(ChannelKind::Lvdt, 1, Some(SensorFault::Stuck))
        .unwrap();
    r.set_sensor_fault(ChannelKind::Lvdt, 2, Some(SensorFault::NotANumber))
        .unwrap();
    r.set_sensor_fault(ChannelKind::Lvdt, 3, Some(SensorFault::Offset(1.0)))
        .unwrap();
    r.set_sensor_fault(
        ChannelKind::Lvdt,
        4,
        Some(SensorFault::Spike {
            amplitude: 5.0,
            every_ticks: 3,
        }),
    )
    .unwrap();
    // Move the platform up so the readings change.
    let mut u = *r.plant().holding_command_v();
    for c in u.iter_mut() {
        *c += 2.0;
    }
    r.write_valves(&ValveCommand::new(u).unwrap()).unwrap();
    let mut spikes = 0;
    for _ in 0..12 {
        r.wait_next_period().unwrap();
        let v = lvdt(&mut r);
        assert_eq!(v[1], before[1], "stuck channel moved");
        assert!(v[2].is_nan());
        assert!(v[0] > before[0] + 0.01, "healthy channel did not move");
        let truth = (r.plant().legs().lengths_m[4] - r.config().lvdt.offset_m[4])
            / r.config().lvdt.gain_m_per_v[4];
        if v[4] - truth > 4.0 {
            spikes += 1;
        }
        let truth3 = (r.plant().legs().lengths_m[3] - r.config().lvdt.offset_m[3])
            / r.config().lvdt.gain_m_per_v[3];
        assert!(
            (v[3] - truth3 - 1.0).abs() < 0.05,
            "offset: {} vs {}",
            v[3],
            truth3
        );
    }
    assert_eq!(spikes, 4, "one spike every 3 ticks over 12 ticks");
    // Dropped: the read fails naming the channel; the others are still filled.
    r.set_sensor_fault(ChannelKind::Hall, 5, Some(SensorFault::Dropped))
        .unwrap();
    let mut f = SensorFrame::default();
    let e = r.read(&mut f).unwrap_err();
    assert_eq!(
        e,
        HalError::Read {
            channel: Channel::leg(ChannelKind::Hall, 5),
            fault: FaultKind::Timeout
        }
    );
    assert!(e.to_string().contains("leg 6"));
    assert!(f.hall_a[0].is_finite() && f.hall_a[0] != 0.0);
    // Clearing restores the channel.
    r.set_sensor_fault(ChannelKind::Hall, 5, None).unwrap();
    r.read(&mut f).unwrap();
    r.set_sensor_fault(ChannelKind::Lvdt, 1, None).unwrap();
    r.wait_next_period().unwrap();
    assert_ne!(lvdt(&mut r)[1], before[1]);
    // No such channel.
    assert!(matches!(
        r.set_sensor_fault(ChannelKind::Lvdt, 6, Some(SensorFault::Stuck)),
        Err(SimError::NoSuchChannel { leg: 6, .. })
    ));
    assert!(r.set_sensor_fault(ChannelKind::Valve, 0, None).is_err());
}

#[test]
fn failing_dac_keeps_previous_outputs_and_names_the_channel() {
    let mut r = rig();
    r.start_holding();
    let held = *r.dac_v();
    r.set_dac_failing(3, true).unwrap();
    let e = r
        .write_valves(&ValveCommand::new([4.0; LEGS]).unwrap())
        .unwrap_err();
    assert_eq!(
        e,
        HalError::Write {
            channel: Channel::leg(ChannelKind::Valve, 3),
            fault: FaultKind::Bus
        }
    );
    assert_eq!(r.dac_v(), &held);
    assert_eq!(r.plant().valve_commands_v(), &held);
    r.set_dac_failing(3, false).unwrap();
    r.write_valves(&ValveCommand::new([4.0; LEGS]).unwrap())
        .unwrap();
    assert_eq!(r.dac_v(), &[4.0; LEGS]);
}

#[test]
fn lost_supply_leg_cannot_push() {
    // Command all six valves open (+2 V over holding) for 0.3 s. With its P
    // port at return pressure, leg 3 cannot extend (opening P -> A drains its
    // cap side instead); at null it would still hold by trapped oil, as a
    // critically centred valve does.
    let run = |lost: bool| {
        let mut r = rig();
        r.start_holding();
        let l0 = r.plant().legs().lengths_m;
        r.set_supply_lost(2, lost).unwrap();
        assert_eq!(r.plant().supply_lost()[2], lost);
        let mut u = *r.plant().holding_command_v();
        for c in u.iter_mut() {
            *c += 2.0;
        }
        r.write_valves(&ValveCommand::new(u).unwrap()).unwrap();
        for _ in 0..30 {
            r.wait_next_period().unwrap();
        }
        let l1 = r.plant().legs().lengths_m;
        let mut d = [0.0; LEGS];
        for i in 0..LEGS {
            d[i] = l1[i] - l0[i];
        }
        d
    };
    let healthy = run(false);
    let faulty = run(true);
    assert!(
        healthy[2] > 0.05,
        "healthy leg 3 extended only {} m",
        healthy[2]
    );
    assert!(
        faulty[2] < 0.5 * healthy[2],
        "leg 3 without supply extended {} m (healthy {})",
        faulty[2],
        healthy[2]
    );
    // The other legs carry on.
    assert!(faulty[0] > 0.02);
    let mut r = rig();
    assert!(r.set_supply_lost(6, true).is_err());
}

#[test]
fn supply_transducers_read_the_p_port_and_see_a_loss_at_once() {
    let mut r = rig();
    let sup = hydraulic_model::load_params(format!("{CONFIGS}/hydraulics.toml"))
        .unwrap()
        .supply;
    for v in supply(&mut r) {
        // plant.toml: 0.05 bar rms noise; 1 bar is 20 sigma.
        assert!(
            (v - sup.supply_pa).abs() < 1e5,
            "{v} Pa vs {}",
            sup.supply_pa
        );
    }
    r.set_supply_lost(4, true).unwrap();
    // No period has passed: the latched reading already shows the loss.
    let p = supply(&mut r);
    assert!((p[4] - sup.return_pa).abs() < 1e5, "{} Pa", p[4]);
    assert!((p[3] - sup.supply_pa).abs() < 1e5);
    r.wait_next_period().unwrap();
    let p = supply(&mut r);
    assert!((p[4] - sup.return_pa).abs() < 1e5, "{} Pa", p[4]);
    r.set_supply_lost(4, false).unwrap();
    let p = supply(&mut r);
    assert!((p[4] - sup.supply_pa).abs() < 1e5, "{} Pa", p[4]);
}

#[test]
fn a_diverging_plant_is_stopped_and_reported() {
    let mut r = rig();
    let mut st = *r.plant().state();
    st.legs[0].p1_pa = 1.0e300;
    r.plant_mut().set_state(st).unwrap();
    let e = r.wait_next_period().unwrap_err();
    assert_eq!(
        e,
        HalError::Clock {
            fault: FaultKind::BadData
        }
    );
    assert!(r.last_plant_error().is_some());
    assert!(
        r.plant().state().is_finite(),
        "the failed step must be undone"
    );
}

#[test]
fn pressures_are_offered() {
    let mut r = rig();
    let p = frame(&mut r)
        .chamber_pa
        .expect("the simulated rig has chamber transducers");
    for (i, (p1, p2)) in p.iter().enumerate() {
        let l = r.plant().state().legs[i];
        assert!((p1 - l.p1_pa).abs() < 5.0 * r.config().pressure_noise_rms_pa + 1.0);
        assert!((p2 - l.p2_pa).abs() < 5.0 * r.config().pressure_noise_rms_pa + 1.0);
    }
}

#[test]
fn ideal_config_reads_the_truth() {
    let plant = shipped_plant_at(&tilted());
    let mut r = SimRig::new(plant, &PlantConfig::ideal()).unwrap();
    r.wait_next_period().unwrap();
    let v = lvdt(&mut r);
    let legs = r.plant().legs();
    for i in 0..LEGS {
        let l = 0.03 * v[i] + 1.30;
        assert!((l - legs.lengths_m[i]).abs() < 1e-6, "leg {i}");
    }
}

/// A noise-free rig with the shipped sensor filters (`lvdt.bandwidth_hz`,
/// `hall.bandwidth_hz`) and a fine ADC, the plant at step `step_s`, rising
/// with every valve opened by 1 V: the LVDT volts (nominal law) and the Hall
/// amperes (2000 N/A) at each of 30 ticks, and the true leg lengths and
/// rates there.
fn rising_readings(step_s: f64) -> Vec<([f64; LEGS], [f64; LEGS], hal_sim::LegReadout)> {
    let shipped = plant_config();
    let mut cfg = PlantConfig::ideal();
    cfg.step_s = step_s;
    cfg.lvdt.bandwidth_hz = shipped.lvdt.bandwidth_hz;
    cfg.hall.bandwidth_hz = shipped.hall.bandwidth_hz;
    let pf = platform();
    let plant = hal_sim::Plant::from_configs_at_rest(&pf, &datasheet(), &cfg, &home()).unwrap();
    let mut r = SimRig::new(plant, &cfg).unwrap();
    r.start_holding();
    let cmd = r.plant().holding_command_v().map(|v| v + 1.0);
    r.write_valves(&ValveCommand::new(cmd).unwrap()).unwrap();
    (0..30)
        .map(|_| {
            r.wait_next_period().unwrap();
            (lvdt(&mut r), hall(&mut r), r.plant().legs())
        })
        .collect()
}

#[test]
fn sensor_filters_lag_by_their_own_time_constant_at_any_plant_step() {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * plant_config().lvdt.bandwidth_hz);
    let fine = rising_readings(2e-4);
    let coarse = rising_readings(1e-3);
    let (mut worst_lag, mut worst_hall, mut fastest) = (0.0f64, 0.0f64, 0.0f64);
    // From 0.1 s on: the heave oil-column mode rung by the valve step has
    // died down, so the legs move nearly as ramps.
    for (k, (f, c)) in fine.iter().zip(&coarse).enumerate().skip(10) {
        for (run, (v, _, legs)) in [f, c].into_iter().enumerate() {
            for i in 0..LEGS {
                // A first-order filter on a ramp lags by tau: l(t - tau).
                let expect = legs.lengths_m[i] - tau * legs.rates_mps[i];
                let err = 0.03 * v[i] + 1.30 - expect;
                worst_lag = worst_lag.max(err.abs());
                fastest = fastest.max(legs.rates_mps[i].abs());
                assert!(err.abs() < 1e-6, "tick {k}, run {run}, leg {i}: {err:e} m");
            }
        }
        for i in 0..LEGS {
            worst_hall = worst_hall.max(2000.0 * (f.1[i] - c.1[i]).abs());
        }
    }
    println!(
        "LVDT against l(t - tau): {worst_lag:.2e} m at up to {fastest:.3} m/s; \
         Hall 2e-4 s against 1e-3 s: {worst_hall:.2} N"
    );
    // The rise is fast enough that half a 1e-3 s step of extra lag (what a
    // start-of-step hold adds) would be 50 times the bound above.
    assert!(
        fastest * 0.5e-3 > 50e-6,
        "the rise is too slow to test: {fastest} m/s"
    );
    assert!(
        worst_hall < 2.0,
        "Hall readings depend on the step: {worst_hall} N"
    );
}
