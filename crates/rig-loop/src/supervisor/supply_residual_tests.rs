//! The supply-loss residual against an independent plant: the leg model
//! of `hydraulic-model` (`derivatives`, RK4) with a prescribed stroke and
//! a first-order Hall low-pass integrated with the plant, not the
//! detector's own discrete formulas.
use super::tests_support::{CheckObservation, Observation};
use super::*;
use hydraulic_model::{ActuatorParams, LegState, Supply, derivatives, rest_pressures_pa};

const T: f64 = 0.001;
/// Plant sub-steps per period.
const SUB: usize = 20;
/// LVDT and Hall calibrations of the tests (nominal).
const LVDT_M_PER_V: f64 = 0.03;
const LVDT_OFFSET_M: f64 = 1.30;
const HALL_N_PER_A: f64 = 2000.0;

fn shipped() -> SupervisorLimits {
    tests_support::limits()
}

fn checked() -> Supervisor {
    Supervisor::new(shipped(), T).with_hydraulics(ActuatorParams::reference())
}

fn threshold() -> f64 {
    shipped().supply_residual.unwrap().threshold_nats
}

/// Observation of six legs at lengths `y`, forces `f` (Hall, N), the
/// command written last period `u`; a tiny dither keeps the LVDT codes
/// changing (a live converter), as the plant's noise would.
fn obs(k: u64, y: [f64; LEGS], f: [f64; LEGS], u: [f64; LEGS]) -> Observation {
    let mut o = Observation::at_rest(1.3);
    o.tick.index = k;
    o.tick.t_s = k as f64 * T;
    for i in 0..LEGS {
        let dither = 1e-6 * ((k as f64) * 1.7 + i as f64).sin();
        o.raw.lvdt_v[i] = (y[i] - LVDT_OFFSET_M) / LVDT_M_PER_V + dither;
        o.leg_length_m[i] = LVDT_M_PER_V * o.raw.lvdt_v[i] + LVDT_OFFSET_M;
        o.leg_force_n[i] = f[i];
        o.raw.hall_a[i] = f[i] / HALL_N_PER_A;
    }
    o.last_command_v = u;
    o
}

/// One leg of the plant: stroke prescribed `s(t) = s0 + v t`, a constant
/// valve command, the supply switchable.
struct Leg {
    p: ActuatorParams,
    state: LegState,
    s0_m: f64,
    v_m_per_s: f64,
    hall_n: f64,
    t_s: f64,
}

impl Leg {
    /// Starts in steady flow for the speed and command: integrated
    /// healthy for 0.5 s before the test's first period.
    fn new(s0_m: f64, v_m_per_s: f64, command_v: f64) -> Leg {
        let p = ActuatorParams::reference();
        let (p1, p2) = rest_pressures_pa(&p, 0.0, &p.supply);
        let mut leg = Leg {
            p,
            state: LegState::at_rest(0.0, p1, p2),
            s0_m,
            v_m_per_s,
            hall_n: 0.0,
            t_s: -0.5,
        };
        let sup = p.supply;
        while leg.t_s < -0.5 * T {
            leg.step(command_v, &sup);
        }
        leg.hall_n = leg.force_n(&sup);
        leg.t_s = 0.0;
        leg
    }

    fn stroke_m(&self, t_s: f64) -> f64 {
        self.s0_m + self.v_m_per_s * t_s.max(0.0)
    }

    fn force_n(&self, sup: &Supply) -> f64 {
        let s = self.stroke_m(self.t_s);
        derivatives(&self.p, &self.state, s, self.v_m_per_s, 0.0, sup)
            .1
            .force_n
    }

    /// One period under `command_v` (RK4 sub-steps), the Hall low-pass
    /// (100 Hz, the shipped `hall_bandwidth_hz`) integrated alongside.
    fn step(&mut self, command_v: f64, sup: &Supply) {
        let h = T / SUB as f64;
        let tau = 1.0 / (2.0 * core::f64::consts::PI * 100.0);
        for _ in 0..SUB {
            let v = self.v_m_per_s;
            let f = |st: &LegState, t: f64| {
                derivatives(&self.p, st, self.stroke_m(t), v, command_v, sup)
            };
            let (k1, _) = f(&self.state, self.t_s);
            let (k2, _) = f(&self.state.add_scaled(&k1, 0.5 * h), self.t_s + 0.5 * h);
            let (k3, _) = f(&self.state.add_scaled(&k2, 0.5 * h), self.t_s + 0.5 * h);
            let (k4, _) = f(&self.state.add_scaled(&k3, h), self.t_s + h);
            let d = k1.add(&k2.scale(2.0)).add(&k3.scale(2.0)).add(&k4);
            self.state = self.state.add_scaled(&d, h / 6.0);
            self.t_s += h;
            let force = self.force_n(sup);
            self.hall_n += (force - self.hall_n) * (1.0 - (-h / tau).exp());
        }
    }
}

/// One period: the check's result and the evidence after it.
type Period = (Result<(), FaultReason>, Option<[f64; LEGS]>);

/// Six legs extending at 50 mm/s under +2 V (below the stuck detector's
/// hard-command figure), leg `lost`'s supply gone from period `at` on.
/// Returns the supervisor's result and evidence for each period.
fn extending_run(
    s: &mut Supervisor,
    lost: Option<(usize, u64)>,
    periods: u64,
    missed_at: Option<u64>,
) -> Vec<Period> {
    let u = 2.0;
    let mut legs: Vec<Leg> = (0..LEGS).map(|_| Leg::new(0.2, 0.05, u)).collect();
    let p = ActuatorParams::reference();
    let healthy = p.supply;
    let gone = Supply {
        supply_pa: p.supply.return_pa,
        return_pa: p.supply.return_pa,
    };
    let mut out = Vec::new();
    let mut last_u = [u; LEGS];
    for k in 0..periods {
        let y: [f64; LEGS] = core::array::from_fn(|i| 1.0 + legs[i].stroke_m(legs[i].t_s));
        let f: [f64; LEGS] = core::array::from_fn(|i| legs[i].hall_n);
        let mut o = obs(k, y, f, last_u);
        if missed_at == Some(k) {
            o.tick.missed = 1;
        }
        out.push((s.check_obs(&o), s.supply_residual_evidence_nats()));
        for (i, leg) in legs.iter_mut().enumerate() {
            let sup = match lost {
                Some((l, at)) if l == i && k + 1 >= at => &gone,
                _ => &healthy,
            };
            leg.step(u, sup);
        }
        last_u = [u; LEGS];
    }
    out
}

#[test]
fn a_constant_force_leg_at_rest_with_null_command_gives_no_evidence() {
    let mut s = checked();
    assert!(s.supply_residual_active());
    let mut max = 0.0f64;
    let mut valid = 0;
    for k in 0..2000 {
        let o = obs(k, [1.3; LEGS], [3000.0; LEGS], [0.0; LEGS]);
        s.check_obs(&o).unwrap();
        if let Some(e) = s.supply_residual_evidence_nats() {
            valid += 1;
            max = e.iter().fold(max, |m, v| m.max(v.abs()));
        }
    }
    // The first observation primes the model; the next five fill the
    // window (5 periods): evidence from the sixth on.
    assert_eq!(valid, 2000 - 5);
    assert!(max < 1e-6, "evidence {max} nats at rest");
}

#[test]
fn healthy_legs_extending_under_command_do_not_trip() {
    let mut s = checked();
    let run = extending_run(&mut s, None, 2000, None);
    let max = run
        .iter()
        .filter_map(|r| r.1)
        .flatten()
        .fold(f64::MIN, f64::max);
    eprintln!("healthy extending at 50 mm/s, +2 V: max evidence {max:.2} nats");
    assert!(run.iter().all(|r| r.0.is_ok()), "a healthy trip");
    assert!(max < 0.5 * threshold(), "{max}");
}

#[test]
fn a_lost_supply_while_extending_trips_on_that_leg_within_the_window() {
    let at = 500;
    for leg in [0, 4] {
        let mut s = checked();
        let run = extending_run(&mut s, Some((leg, at)), 700, None);
        let (k, reason) = run
            .iter()
            .enumerate()
            .find_map(|(k, r)| r.0.err().map(|e| (k as u64, e)))
            .expect("no trip");
        let Some(FaultReason::SupplyLost {
            leg: l,
            periods,
            residual_n,
            expected_n,
            evidence_nats,
        }) = Some(reason)
        else {
            panic!("{reason}");
        };
        eprintln!("leg {} lost at {at}: tripped at {k}: {reason}", leg + 1);
        assert_eq!(l, leg);
        assert_eq!(periods, 5);
        // Lost at `at`: the first reading that shows it is at `at`.
        assert!((at..=at + 5).contains(&k), "tripped at {k}");
        assert!(evidence_nats >= threshold());
        // The force fell, as the lost-supply model predicts.
        assert!(
            residual_n < 0.0 && expected_n < 0.0,
            "{residual_n} {expected_n}"
        );
        assert_eq!(reason.stop_kind(), StopKind::Hold);
        assert!(reason.to_string().contains("supply lost?"), "{reason}");
        // The diagnostic shows the same evidence; the other legs none.
        let e = run[k as usize].1.unwrap();
        assert_eq!(e[leg], evidence_nats);
        for (i, v) in e.iter().enumerate() {
            if i != leg {
                assert!(*v < 0.5 * threshold(), "leg {}: {v}", i + 1);
            }
        }
    }
}

#[test]
fn a_missed_period_restarts_the_window_instead_of_tripping() {
    let at = 500;
    let first = {
        let mut s = checked();
        let run = extending_run(&mut s, Some((2, at)), 700, None);
        run.iter().position(|r| r.0.is_err()).unwrap() as u64
    };
    let mut s = checked();
    let run = extending_run(&mut s, Some((2, at)), 700, Some(first));
    let n = 5;
    // The period that would have tripped is missed: no trip, no evidence,
    // and none until the window has filled again.
    for k in first..first + n {
        assert!(run[k as usize].0.is_ok(), "trip at {k}");
        assert!(run[k as usize].1.is_none(), "evidence at {k}");
    }
    assert!(run[(first + n) as usize].1.is_some());
    // The supply is still lost: found again once the window is full.
    let again = run.iter().position(|r| r.0.is_err()).unwrap() as u64;
    assert!(again >= first + n, "{again}");
    assert!(matches!(
        run[again as usize].0,
        Err(FaultReason::SupplyLost { leg: 2, .. })
    ));
}

#[test]
fn with_hydraulics_leaves_the_check_off_with_transducers_or_without_the_table() {
    let p = ActuatorParams::reference();
    let plain = Supervisor::new(shipped(), T);
    assert!(!plain.supply_residual_active());
    assert!(plain.supply_residual_evidence_nats().is_none());
    assert!(
        Supervisor::new(shipped(), T)
            .with_hydraulics(p)
            .supply_residual_active()
    );
    let mut with_transducers = shipped();
    with_transducers.supply_range_pa = Some([70e5, 160e5]);
    let s = Supervisor::new(with_transducers, T).with_hydraulics(p);
    assert!(!s.supply_residual_active());
    let mut without = shipped();
    without.supply_residual = None;
    let mut s = Supervisor::new(without, T).with_hydraulics(p);
    assert!(!s.supply_residual_active());
    // Off means off: the lost-supply pattern does not trip it.
    let run = extending_run(&mut s, Some((0, 100)), 300, None);
    assert!(run.iter().all(|r| r.0.is_ok() && r.1.is_none()));
}

#[test]
fn clear_history_restarts_the_window() {
    let mut s = checked();
    for k in 0..10 {
        s.check_obs(&obs(k, [1.3; LEGS], [0.0; LEGS], [0.0; LEGS]))
            .unwrap();
    }
    assert!(s.supply_residual_evidence_nats().is_some());
    s.clear_history();
    assert!(s.supply_residual_evidence_nats().is_none());
}
