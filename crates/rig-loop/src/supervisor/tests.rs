use super::tests_support::{CheckObservation, Observation};
use super::*;
use hal_traits::{Channel, ChannelKind, FaultKind, HalError};

const T: f64 = 0.001;

fn sup() -> Supervisor {
    Supervisor::new(tests_support::limits(), T)
}

/// A platform moving in a slow sine with tiny "noise" so readings differ.
fn moving(k: u64) -> Observation {
    let t = k as f64 * T;
    let mut o = Observation::at_rest(1.3 + 0.1 * (std::f64::consts::PI * t).sin());
    o.tick.index = k;
    for (i, v) in o.raw.lvdt_v.iter_mut().enumerate() {
        *v += 1e-6 * ((k as f64) * 1.7 + i as f64).sin();
    }
    o.leg_length_m = o.raw.lvdt_v.map(|v| 0.03 * v + 1.3);
    o.desired_length_m = Some(o.leg_length_m);
    o
}

fn run_ok(s: &mut Supervisor, n: u64) {
    for k in 0..n {
        s.check_obs(&moving(k)).unwrap();
    }
}

#[test]
fn healthy_motion_never_trips() {
    let mut s = sup();
    run_ok(&mut s, 3000);
}

#[test]
fn nan_and_infinity_trip_with_the_leg() {
    let mut s = sup();
    run_ok(&mut s, 10);
    let mut o = moving(10);
    o.raw.hall_a[4] = f64::NAN;
    assert_eq!(
        s.check_obs(&o),
        Err(FaultReason::NotFinite {
            kind: ChannelKind::Hall,
            leg: 4
        })
    );
    let mut o = moving(10);
    o.raw.lvdt_v[0] = f64::INFINITY;
    let e = s.check_obs(&o).unwrap_err();
    assert_eq!(e.to_string(), "LVDT reading of leg 1 is not finite");
    assert_eq!(e.stop_kind(), StopKind::Hold);
}

#[test]
fn supply_pressure_below_or_above_its_band_trips_a_hold_in_that_period() {
    let sup = || {
        let mut l = tests_support::limits();
        l.supply_range_pa = Some([70e5, 160e5]);
        Supervisor::new(l, T)
    };
    let mut s = sup();
    let healthy = |k| {
        let mut o = moving(k);
        o.raw.supply_pa = Some([100e5; LEGS]);
        o
    };
    for k in 0..100 {
        s.check_obs(&healthy(k)).unwrap();
    }
    // The P port of leg 5 falls to the return pressure (2 bar).
    let mut o = healthy(100);
    o.raw.supply_pa.as_mut().unwrap()[4] = 2e5;
    let e = s.check_obs(&o).unwrap_err();
    assert_eq!(
        e,
        FaultReason::SupplyPressure {
            leg: 4,
            pressure_pa: 2e5,
            limit_pa: 70e5,
            lost: true
        }
    );
    assert_eq!(e.stop_kind(), StopKind::Hold);
    assert_eq!(
        e.to_string(),
        "leg 5 supply pressure 2.0 bar is below 70.0 bar: supply lost"
    );
    // Just inside the band passes; above it is a sensor or relief fault.
    let mut s = sup();
    let mut o = healthy(0);
    o.raw.supply_pa.as_mut().unwrap()[1] = 70e5;
    s.check_obs(&o).unwrap();
    let mut o = healthy(1);
    o.raw.supply_pa.as_mut().unwrap()[1] = 170e5;
    assert!(matches!(
        s.check_obs(&o),
        Err(FaultReason::SupplyPressure {
            leg: 1,
            lost: false,
            ..
        })
    ));
    let mut o = healthy(2);
    o.raw.supply_pa.as_mut().unwrap()[5] = f64::NAN;
    assert_eq!(
        s.check_obs(&o),
        Err(FaultReason::NotFinite {
            kind: ChannelKind::Supply,
            leg: 5
        })
    );
    // Transducers in the config but no reading: refused, not ignored.
    let mut s = sup();
    assert_eq!(
        s.check_obs(&moving(0)),
        Err(FaultReason::Hardware(HalError::Read {
            channel: Channel::global(ChannelKind::Supply),
            fault: FaultKind::Missing
        }))
    );
    // No transducers in the config: nothing to check.
    let mut s = Supervisor::new(tests_support::limits(), T);
    s.check_obs(&moving(0)).unwrap();
}

#[test]
fn chamber_pressures_are_checked_when_fitted() {
    let mut l = tests_support::limits();
    l.chamber_range_pa = Some([-1e5, 200e5]);
    let mut s = Supervisor::new(l, T);
    let with = |k, p: [(f64, f64); LEGS]| {
        let mut o = moving(k);
        o.raw.chamber_pa = Some(p);
        o
    };
    let healthy = [(40e5, 60e5); LEGS];
    for k in 0..50 {
        s.check_obs(&with(k, healthy)).unwrap();
    }
    let mut p = healthy;
    p[2].1 = 230e5;
    let e = s.check_obs(&with(50, p)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "leg 3 rod-side pressure 230.0 bar is outside [-1.0, 200.0] bar: transducer fault"
    );
    assert_eq!(e.stop_kind(), StopKind::Hold);
    let mut p = healthy;
    p[0].0 = f64::NAN;
    assert_eq!(
        s.check_obs(&with(51, p)),
        Err(FaultReason::NotFinite {
            kind: ChannelKind::Pressure,
            leg: 0
        })
    );
    // Fitted but not read: refused.
    assert!(matches!(
        s.check_obs(&moving(52)),
        Err(FaultReason::Hardware(HalError::Read {
            fault: FaultKind::Missing,
            ..
        }))
    ));
}

#[test]
fn range_check_on_raw_volts_and_amperes() {
    let mut s = sup();
    let mut o = Observation::at_rest(1.3);
    o.raw.lvdt_v[3] = 10.5;
    assert!(matches!(
        s.check_obs(&o),
        Err(FaultReason::OutOfRange {
            kind: ChannelKind::Lvdt,
            leg: 3,
            ..
        })
    ));
    let mut o = Observation::at_rest(1.3);
    o.raw.hall_a[1] = -7.0;
    assert!(matches!(
        s.check_obs(&o),
        Err(FaultReason::OutOfRange {
            kind: ChannelKind::Hall,
            leg: 1,
            ..
        })
    ));
    // Just inside passes.
    let mut o = Observation::at_rest(1.3);
    o.raw.hall_a[1] = -5.99;
    assert!(sup().check_obs(&o).is_ok());
}

#[test]
fn rate_of_change_trips_on_a_jump_not_on_fast_motion() {
    let mut s = sup();
    let mut o = Observation::at_rest(1.3);
    o.desired_length_m = None;
    s.check_obs(&o).unwrap();
    // 1.9 mm in 1 ms = 1.9 m/s: possible.
    for k in 1..4 {
        let mut n = o;
        n.leg_length_m[2] += 0.0019 * k as f64;
        n.raw.lvdt_v[2] += 0.0019 * k as f64 / 0.03;
        n.raw.lvdt_v[0] += 1e-5 * k as f64; // keep others from looking identical
        s.check_obs(&n).unwrap();
    }
    let mut n = o;
    n.leg_length_m[2] += 0.0019 * 3.0 + 0.003;
    n.raw.lvdt_v[2] += 0.1;
    let e = s.check_obs(&n).unwrap_err();
    assert!(matches!(e, FaultReason::RateOfChange { leg: 2, .. }), "{e}");
}

#[test]
fn missed_periods_widen_the_rate_bound() {
    let mut s = sup();
    s.check_obs(&Observation::at_rest(1.3)).unwrap();
    let mut n = Observation::at_rest(1.3 + 0.005);
    n.tick.missed = 2; // 3 ms elapsed: 6 mm possible
    s.check_obs(&n).unwrap();
}

#[test]
fn the_at_rest_count_is_the_configured_one() {
    let mut l = tests_support::limits();
    l.stuck_rest_identical_samples = 60;
    let mut s = Supervisor::new(l, T);
    let o = Observation::at_rest(1.3);
    for _ in 0..60 {
        s.check_obs(&o).unwrap();
    }
    assert!(matches!(
        s.check_obs(&o),
        Err(FaultReason::Stuck { periods: 60, .. })
    ));
    assert_eq!(s.stuck_trip_periods(0.0), 60);
}

#[test]
fn identical_readings_trip_stuck_after_the_count() {
    let mut s = sup();
    let o = Observation::at_rest(1.3);
    // The first observation primes; then 24 repeats pass.
    for _ in 0..STUCK_IDENTICAL_SAMPLES {
        s.check_obs(&o).unwrap();
    }
    let e = s.check_obs(&o).unwrap_err();
    assert_eq!(
        e,
        FaultReason::Stuck {
            leg: 0,
            identical: true,
            periods: STUCK_IDENTICAL_SAMPLES,
            speed_m_per_s: 0.0,
            evidence_nats: 0.0,
        }
    );
    assert_eq!(
        e.to_string(),
        "LVDT of leg 1 is stuck: identical readings for 25 periods (at-rest rule, last seen moving at 0 mm/s)"
    );
}

#[test]
fn no_motion_under_hard_command_trips_stuck() {
    let mut s = sup();
    let mut k = 0u64;
    let mut tripped = None;
    while k < 200 {
        let mut o = Observation::at_rest(1.3);
        // Noise inside the band, so readings are not identical.
        for (i, v) in o.raw.lvdt_v.iter_mut().enumerate() {
            *v += 1e-4 * ((k as f64) * 0.9 + i as f64).sin();
        }
        o.leg_length_m = o.raw.lvdt_v.map(|v| 0.03 * v + 1.3);
        o.last_command_v[5] = 5.0;
        if let Err(e) = s.check_obs(&o) {
            tripped = Some((k, e));
            break;
        }
        k += 1;
    }
    let (k, e) = tripped.unwrap();
    assert!(
        matches!(
            e,
            FaultReason::Stuck {
                leg: 5,
                identical: false,
                ..
            }
        ),
        "{e}"
    );
    // 50 ms window at 1 ms.
    assert!((49..=51).contains(&k), "{k}");
}

/// The stuck formula written out again, independently of `StuckModel`:
/// identical readings needed at a steady `speed` before the freeze.
fn predicted_stuck_periods(l: &SupervisorLimits, period_s: f64, speed: f64) -> u32 {
    let thr = (1.0 / l.stuck_false_alarm_per_sample).ln();
    let z = (2.0 * thr).sqrt();
    let sig = l.lvdt_noise_rms_m;
    let a = l.stuck_max_decel_m_per_s2;
    let m = ((2.0 * 2f64.sqrt() * z * sig / a).sqrt() / period_s)
        .round()
        .clamp(1.0, 31.0);
    let w = m * period_s;
    let floor = speed - z * 2f64.sqrt() * sig / w - a * w / 2.0;
    let mut nats = 0.0;
    for k in 1..STUCK_IDENTICAL_SAMPLES {
        let d = (floor - a * k as f64 * period_s).max(0.0) * period_s;
        if d > l.lvdt_noise_band_m {
            let zd = (d - l.lvdt_noise_band_m) / (2f64.sqrt() * sig);
            nats += zd * zd / 2.0 + 2f64.ln();
        }
        if nats >= thr {
            return k;
        }
    }
    STUCK_IDENTICAL_SAMPLES
}

/// Leg 1 ramps at `speed`, the other legs hold with readings that change
/// every period; leg 1's LVDT freezes after `freeze_at` periods. Returns
/// the number of frozen readings seen when the supervisor trips, and why.
fn freeze_while_ramping(period_s: f64, speed: f64, freeze_at: u64) -> (u64, FaultReason) {
    let mut s = Supervisor::new(tests_support::limits(), period_s);
    let mut frozen = None;
    for k in 0..freeze_at + 30 {
        let mut o = Observation::at_rest(1.3);
        o.tick.index = k;
        o.leg_length_m[0] = 1.2 + speed * k as f64 * period_s;
        o.raw.lvdt_v = o
            .leg_length_m
            .map(|y| (y - 1.3) / 0.03 + 1e-6 * (k % 2) as f64);
        if k >= freeze_at {
            let (v, y) = *frozen.get_or_insert((o.raw.lvdt_v[0], o.leg_length_m[0]));
            o.raw.lvdt_v[0] = v;
            o.leg_length_m[0] = y;
        }
        if let Err(e) = s.check_obs(&o) {
            // The reading at `freeze_at` is the one that repeats.
            let n = k.checked_sub(freeze_at);
            return (
                n.unwrap_or_else(|| panic!("tripped before the freeze: {e}")),
                e,
            );
        }
    }
    panic!("no trip");
}

#[test]
fn frozen_reading_at_0_3_m_per_s_trips_in_the_predicted_periods_at_1khz() {
    let l = tests_support::limits();
    let s = Supervisor::new(l.clone(), T);
    let want = predicted_stuck_periods(&l, T, 0.3);
    assert_eq!(s.stuck_trip_periods(0.3), want);
    assert!(want <= 5, "{want}");
    let (n, e) = freeze_while_ramping(T, 0.3, 200);
    assert_eq!(n, u64::from(want), "{e}");
    let FaultReason::Stuck {
        leg: 0,
        identical: true,
        periods,
        speed_m_per_s,
        evidence_nats,
    } = e
    else {
        panic!("{e}")
    };
    assert_eq!(u64::from(periods), n);
    assert!((speed_m_per_s - 0.3).abs() < 1e-6, "{speed_m_per_s}");
    assert!(evidence_nats >= s.stuck_threshold_nats());
    let msg = e.to_string();
    assert!(
        msg.starts_with("LVDT of leg 1 is stuck: identical readings for 5 periods while the leg was last seen moving at 300 mm/s"),
        "{msg}"
    );
}

#[test]
fn at_100_hz_one_period_suffices_from_0_25_m_per_s_not_at_0_05() {
    let l = tests_support::limits();
    let t = 0.01;
    let s = Supervisor::new(l.clone(), t);
    assert_eq!(s.stuck_velocity_window_periods(), 1);
    // 0.25 m/s: 2.5 mm per period, one frozen reading is enough.
    assert_eq!(predicted_stuck_periods(&l, t, 0.25), 1);
    assert_eq!(s.stuck_trip_periods(0.25), 1);
    let (n, e) = freeze_while_ramping(t, 0.25, 50);
    assert_eq!(n, 1, "{e}");
    // 0.05 m/s: the speed seen over the last 10 ms, less its noise
    // (31 mm/s at the false-alarm quantile) and 15 ms at 10 m/s^2, proves
    // no motion: only the at-rest rule is left.
    assert_eq!(
        predicted_stuck_periods(&l, t, 0.05),
        STUCK_IDENTICAL_SAMPLES
    );
    let (n, e) = freeze_while_ramping(t, 0.05, 50);
    assert_eq!(n, u64::from(STUCK_IDENTICAL_SAMPLES), "{e}");
    assert!(
        matches!(e, FaultReason::Stuck { evidence_nats, .. } if evidence_nats == 0.0),
        "{e}"
    );
    // The speed from which one period suffices at 100 Hz.
    let v1 = (1..=1000)
        .map(|i| i as f64 * 1e-3)
        .find(|&v| s.stuck_trip_periods(v) == 1)
        .unwrap();
    assert!((0.2..0.25).contains(&v1), "{v1}");
}

#[test]
fn the_documented_latency_table_holds() {
    // docs/rig.md and the module doc: 1 kHz and 100 Hz rows.
    let l = tests_support::limits();
    let speeds = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.5, 1.0];
    for (t, want) in [
        (T, [25, 25, 25, 25, 25, 5, 1, 1]),
        (0.01, [25, 25, 25, 25, 1, 1, 1, 1]),
    ] {
        let s = Supervisor::new(l.clone(), t);
        let got: Vec<u32> = speeds.iter().map(|&v| s.stuck_trip_periods(v)).collect();
        assert_eq!(got, want, "T = {t}");
    }
}

#[test]
fn trip_periods_follow_the_formula_over_speed_at_1khz_and_100hz() {
    let l = tests_support::limits();
    for t in [T, 0.01] {
        let s = Supervisor::new(l.clone(), t);
        let mut last = u32::MAX;
        for i in 1..=100 {
            let v = 0.01 * i as f64;
            let n = s.stuck_trip_periods(v);
            assert_eq!(n, predicted_stuck_periods(&l, t, v), "T = {t}, v = {v}");
            // Faster is never slower to detect.
            assert!(n <= last, "T = {t}, v = {v}");
            last = n;
        }
        let table: Vec<String> = [0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0]
            .iter()
            .map(|&v| format!("{v} m/s: {}", s.stuck_trip_periods(v)))
            .collect();
        eprintln!(
            "T = {t} s, window {} periods: {}",
            s.stuck_velocity_window_periods(),
            table.join(", ")
        );
        // The simulated freeze agrees with the prediction at a few speeds.
        for v in [0.1, 0.2, 0.5, 1.0] {
            let (n, e) = freeze_while_ramping(t, v, 25);
            assert_eq!(
                n,
                u64::from(s.stuck_trip_periods(v)),
                "T = {t}, v = {v}: {e}"
            );
        }
    }
}

/// splitmix64 -> standard normal (Box-Muller), seeded.
struct Gauss(u64);
impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

#[test]
fn live_noisy_lvdts_never_trip_stuck_in_a_minute() {
    // 1 mV rms white noise, 16-bit +-10.24 V converter, 60 s at 1 kHz.
    // Legs 1-3 at rest, legs 4-6 in a 0.5 Hz 0.1 m sine (0.31 m/s, 0.99
    // m/s^2 peaks) at three phases.
    let lsb = 20.48 / 65536.0;
    let mut s = sup();
    let mut g = Gauss(20_050_704);
    let (mut max_nats, mut repeats, mut longest) = (0.0f64, 0u64, 0u32);
    for k in 0..60_000u64 {
        let t = k as f64 * T;
        let mut o = Observation::at_rest(1.3);
        o.tick.index = k;
        for leg in 0..LEGS {
            let y = if leg < 3 {
                1.25 + 0.01 * leg as f64
            } else {
                1.3 + 0.1 * (std::f64::consts::PI * t + leg as f64).sin()
            };
            let v = ((y - 1.3) / 0.03 + 1e-3 * g.next()) / lsb;
            o.raw.lvdt_v[leg] = v.round() * lsb;
            o.leg_length_m[leg] = 0.03 * o.raw.lvdt_v[leg] + 1.3;
        }
        if let Err(e) = s.check_obs(&o) {
            panic!("tripped at {t:.3} s: {e}");
        }
        for h in &s.legs {
            max_nats = max_nats.max(h.stuck.evidence_nats);
            longest = longest.max(h.stuck.identical);
            repeats += u64::from(h.stuck.identical > 0);
        }
    }
    eprintln!(
        "live LVDTs, 60 s: {repeats} repeated readings, longest run {longest}, most evidence {max_nats:.2} nats (trip at {:.1})",
        s.stuck_threshold_nats()
    );
    // The signal does repeat (at rest ~12 % of samples): the test sees runs.
    assert!(repeats > 10_000, "{repeats}");
}

#[test]
fn a_live_leg_braking_at_the_bound_then_resting_does_not_trip() {
    // Stop-and-go at 5 m/s^2 (the shipped bound) between 0 and 0.3 m/s,
    // with 1 mV noise, 16-bit quantised: each stop is a chance for a
    // stale speed to be taken as motion.
    let lsb = 20.48 / 65536.0;
    let a = tests_support::limits().stuck_max_decel_m_per_s2;
    let mut s = sup();
    let mut g = Gauss(7);
    let (mut y, mut v) = (1.2, 0.0f64);
    let cycle = 0.06 + 0.06 + 0.05; // accelerate, brake, rest (s)
    for k in 0..20_000u64 {
        let n = (k as f64 * T / cycle).floor();
        let tc = k as f64 * T - n * cycle;
        let acc = if tc < 0.06 {
            a
        } else if tc < 0.12 {
            -a
        } else {
            0.0
        };
        v = (v + acc * T).max(0.0);
        if tc >= 0.12 {
            v = 0.0;
        }
        // Out and back: 18 mm per move.
        y += if n % 2.0 == 0.0 { v * T } else { -v * T };
        let mut o = Observation::at_rest(1.3);
        o.tick.index = k;
        for leg in 0..LEGS {
            let yl = if leg == 0 { y } else { 1.3 };
            let x = ((yl - 1.3) / 0.03 + 1e-3 * g.next()) / lsb;
            o.raw.lvdt_v[leg] = x.round() * lsb;
            o.leg_length_m[leg] = 0.03 * o.raw.lvdt_v[leg] + 1.3;
        }
        if let Err(e) = s.check_obs(&o) {
            panic!("tripped at tick {k}: {e}");
        }
    }
}

#[test]
fn force_and_fk_residual() {
    let mut s = sup();
    let mut o = Observation::at_rest(1.3);
    o.raw.lvdt_v[0] += 1e-3;
    o.leg_force_n[2] = -12500.0;
    assert!(matches!(
        s.check_obs(&o),
        Err(FaultReason::Force { leg: 2, .. })
    ));
    let mut s = sup();
    let mut o = Observation::at_rest(1.3);
    o.fk_residual_m = Some(0.002);
    assert!(matches!(
        s.check_obs(&o),
        Err(FaultReason::FkResidual { .. })
    ));
    let mut s = sup();
    o.fk_residual_m = Some(f64::NAN);
    assert!(
        matches!(s.check_obs(&o), Err(FaultReason::FkResidual { residual_m, .. }) if residual_m.is_infinite())
    );
    let mut s = sup();
    o.fk_residual_m = Some(0.0005);
    assert!(s.check_obs(&o).is_ok());
}

#[test]
fn following_error_trips_and_ramps() {
    let mut s = sup();
    run_ok(&mut s, 5);
    let mut o = moving(5);
    let d = o.desired_length_m.as_mut().unwrap();
    d[3] += 0.021;
    let e = s.check_obs(&o).unwrap_err();
    assert!(
        matches!(e, FaultReason::FollowingError { leg: 3, .. }),
        "{e}"
    );
    assert_eq!(e.stop_kind(), StopKind::Ramp);
    assert!(
        e.to_string().contains("leg 4 following error -21.00 mm"),
        "{e}"
    );
}

#[test]
fn soft_end_stop_moving_in_trips_moving_out_does_not() {
    // Leg 2 inside the lower zone (< 1.01 m): moving out is fine.
    let mut s = sup();
    for k in 0..100u64 {
        let mut o = Observation::at_rest(1.3);
        o.leg_length_m[1] = 1.002 + 0.0001 * k as f64; // +0.1 m/s
        o.raw.lvdt_v = o.leg_length_m.map(|y| (y - 1.3) / 0.03 + 1e-7 * k as f64);
        s.check_obs(&o).unwrap();
    }
    // Moving in at 0.1 m/s trips once the filtered velocity passes the creep speed.
    let mut s = sup();
    let mut tripped = None;
    for k in 0..100u64 {
        let mut o = Observation::at_rest(1.3);
        o.leg_length_m[1] = 1.009 - 0.0001 * k as f64;
        o.raw.lvdt_v = o.leg_length_m.map(|y| (y - 1.3) / 0.03 + 1e-7 * k as f64);
        if let Err(e) = s.check_obs(&o) {
            tripped = Some((k, e));
            break;
        }
    }
    let (k, e) = tripped.unwrap();
    assert!(
        matches!(
            e,
            FaultReason::SoftEndStop {
                leg: 1,
                reference: false,
                ..
            }
        ),
        "{e}"
    );
    assert!(k < 20, "{k}");
    // Moving in: hold (lock the leg), not a ramp that starts in the zone.
    assert_eq!(e.stop_kind(), StopKind::Hold);
    // A reference in the zone trips at once, and is ramped away from.
    let mut s = sup();
    let mut o = Observation::at_rest(1.3);
    let mut d = [1.3; LEGS];
    d[5] = 1.595;
    o.desired_length_m = Some(d);
    let e = s.check_obs(&o).unwrap_err();
    assert!(matches!(
        e,
        FaultReason::SoftEndStop {
            leg: 5,
            reference: true,
            ..
        }
    ));
    assert_eq!(e.stop_kind(), StopKind::Ramp);
    // During that stop the ramp starts where the platform is, possibly in
    // the zone: not a second trip (which would turn the ramp into a hold).
    let mut s = sup();
    let mut o = Observation::at_rest(1.595);
    o.desired_length_m = Some([1.595; LEGS]);
    o.ramp_from_measured = true;
    s.check_obs(&o).unwrap();
    o.ramp_from_measured = false;
    assert!(s.check_obs(&o).is_err());
}

/// One wake-up that missed many periods trips at once, whatever the
/// periods before it did (a streak of clean ticks does not dilute it).
#[test]
fn one_wake_up_that_misses_too_many_periods_is_a_stall_at_once() {
    let mut s = sup();
    for k in 0..20 {
        s.check_obs(&moving(k)).unwrap();
    }
    let mut o = moving(20);
    o.tick.missed = 1995;
    o.tick.late_s = 0.0004;
    match s.check_obs(&o) {
        Err(FaultReason::LoopStall {
            missed: 1995,
            extra_s,
            ..
        }) => assert!((extra_s - 1.9954).abs() < 1e-9, "{extra_s}"),
        e => panic!("{e:?}"),
    }
    assert_eq!(
        FaultReason::LoopStall {
            missed: 3,
            extra_s: 0.003,
            max_s: 0.005,
            misses_max: 3
        }
        .stop_kind(),
        StopKind::Hold
    );
    // Exactly `deadline_misses_max` in one wake-up: a stall too.
    let mut s = sup();
    s.check_obs(&moving(0)).unwrap();
    let mut o = moving(1);
    o.tick.missed = s.limits().deadline_misses_max;
    assert!(matches!(
        s.check_obs(&o),
        Err(FaultReason::LoopStall { .. })
    ));
    // One missed period is not: lateness below the time bound.
    let mut s = sup();
    s.check_obs(&moving(0)).unwrap();
    let mut o = moving(1);
    o.tick.missed = 1;
    o.tick.late_s = 0.0009;
    s.check_obs(&o).unwrap();
    // The time bound: soft end-stop zone over the top leg speed.
    let l = s.limits().clone();
    assert_eq!(s.stall_max_s(), l.soft_end_stop_m / l.max_leg_speed_m_per_s);
}

#[test]
fn consecutive_deadline_misses_trip() {
    let mut s = sup();
    let mut o = moving(0);
    s.check_obs(&o).unwrap();
    for k in 1..=2 {
        o = moving(k);
        o.tick.missed = 1;
        s.check_obs(&o).unwrap();
    }
    // A good period resets the streak.
    s.check_obs(&moving(3)).unwrap();
    for k in 4..=5 {
        o = moving(k);
        o.tick.missed = 1;
        s.check_obs(&o).unwrap();
    }
    o = moving(6);
    o.tick.missed = 1;
    o.tick.late_s = 0.0012;
    assert_eq!(
        s.check_obs(&o),
        Err(FaultReason::DeadlineMisses {
            consecutive: 3,
            late_s: 0.0012
        })
    );
}

#[test]
fn hardware_reasons_hold() {
    let r = FaultReason::Hardware(HalError::Write {
        channel: Channel::leg(ChannelKind::Valve, 2),
        fault: FaultKind::Bus,
    });
    assert_eq!(r.stop_kind(), StopKind::Hold);
    assert_eq!(
        r.to_string(),
        "hardware: writing the valve channel of leg 3 failed: bus transfer failed"
    );
}
