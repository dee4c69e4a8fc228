//! Study: does a model-based force residual find a lost supply without
//! pressure transducers (LVDT + Hall only)? The detector shipped in
//! `supervisor.rs` (`[supervisor.supply_residual]`) is this one; figures in
//! docs/rig.md "Supply loss". The test prints the healthy maxima and fault
//! latencies for several windows and error models, and asserts the shipped
//! choice (N = 5, 1.3 x LVDT noise, 10 % model error) separates them.
#![allow(clippy::needless_range_loop, clippy::type_complexity)]

use std::path::PathBuf;

use afc::{ControllerKind, Setup};
use hal_sim::SimRig;
use hal_traits::{HalError, LEGS, LegSensors, Tick, TimeBase, ValveCommand, ValveOutputs};
use hydraulic_model::{
    ActuatorParams, Decomposition, PressureEstimate, Supply, pressures_from_force,
};
use stewart_kin::Pose;

fn configs() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs"))
}

/// SimRig that loses leg `fault.0`'s supply at tick `fault.1`.
struct Faulty {
    inner: SimRig,
    fault: Option<(usize, u64)>,
}
impl LegSensors for Faulty {
    fn read_lvdt_v(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.inner.read_lvdt_v(out)
    }
    fn read_hall_a(&mut self, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        self.inner.read_hall_a(out)
    }
}
impl ValveOutputs for Faulty {
    fn write_valves(&mut self, c: &ValveCommand) -> Result<(), HalError> {
        self.inner.write_valves(c)
    }
    fn set_valve_enable(&mut self, e: bool) -> Result<(), HalError> {
        self.inner.set_valve_enable(e)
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

/// Per period: calibrated lengths, calibrated Hall forces, command written.
#[derive(Default)]
struct Rec {
    y: Vec<[f64; LEGS]>,
    f: Vec<[f64; LEGS]>,
    u: Vec<[f64; LEGS]>,
    lvdt: hal_traits::LvdtCalibration,
    hall: Option<afc::HallCalibration>,
}
impl afc::Observer for Rec {
    fn observe(&mut self, r: &afc::Record<'_>) {
        let mut y = [0.0; LEGS];
        self.lvdt.apply(r.lvdt_v, &mut y);
        let mut f = [0.0; LEGS];
        self.hall.as_ref().unwrap().apply(r.hall_a, &mut f);
        self.y.push(y);
        self.f.push(f);
        self.u.push(*r.output.command.volts());
    }
}

fn run(
    scenario: &str,
    model_error: Option<f64>,
    periods: u64,
    fault: Option<(usize, u64)>,
) -> (Rec, ActuatorParams) {
    let c = configs();
    let setup = Setup::load(&c).unwrap();
    let mut scen = afc::Scenario::load(c.join(format!("scenarios/{scenario}.toml"))).unwrap();
    if let Some(m) = model_error {
        scen.model_error_fraction = Some(m);
    }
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
    let mut rec = Rec {
        lvdt: settings.lvdt,
        hall: Some(settings.hall),
        ..Default::default()
    };
    afc::control_loop::run(
        &mut rig,
        &mut ctl,
        &mut est,
        &mut reference,
        &settings,
        &mut rec,
    )
    .unwrap();
    (rec, setup.hydraulics)
}

/// Per leg: the nominal spool model and the last readings.
#[derive(Clone, Copy, Default)]
struct LegRes {
    x: f64,
    xd: f64,
    y: f64,
    h: f64,
    fnet: f64,
}

struct Model {
    p: ActuatorParams,
    t: f64,
    lmin: f64,
    alpha: f64,
    /// spool ZOH discretisation: [x, xd]' = phi [x, xd]' + gam * xref
    phi: [[f64; 2]; 2],
    gam: [f64; 2],
    legs: [LegRes; LEGS],
    primed: bool,
}

impl Model {
    fn new(p: ActuatorParams, t: f64) -> Self {
        let wn = p.valve.spool_natural_frequency_rad_s;
        let z = p.valve.spool_damping_ratio;
        // 3x3 augmented expm by Taylor with scaling and squaring.
        let a = [
            [0.0, 1.0, 0.0],
            [-wn * wn, -2.0 * z * wn, wn * wn],
            [0.0, 0.0, 0.0],
        ];
        let mut s = 0u32;
        let mut h = t;
        while h * wn > 0.05 {
            h *= 0.5;
            s += 1;
        }
        let mut m = [[0.0; 3]; 3];
        let mut term = [[0.0; 3]; 3];
        for i in 0..3 {
            term[i][i] = 1.0;
            m[i][i] = 1.0;
        }
        for k in 1..12 {
            let mut n = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    for l in 0..3 {
                        n[i][j] += term[i][l] * a[l][j] * h;
                    }
                    n[i][j] /= k as f64;
                }
            }
            term = n;
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += term[i][j];
                }
            }
        }
        for _ in 0..s {
            let mut n = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    for l in 0..3 {
                        n[i][j] += m[i][l] * m[l][j];
                    }
                }
            }
            m = n;
        }
        let hall_tau = 1.0 / (2.0 * std::f64::consts::PI * 100.0);
        Model {
            p,
            t,
            lmin: 1.0,
            alpha: 1.0 - (-t / hall_tau).exp(),
            phi: [[m[0][0], m[0][1]], [m[1][0], m[1][1]]],
            gam: [m[0][2], m[1][2]],
            legs: [LegRes::default(); LEGS],
            primed: false,
        }
    }

    /// Period k: readings y, F (Hall), the command written last period.
    /// Returns per leg (measured dF_net, nominal predicted dF, lost-supply dF, valve term nominal).
    fn step(
        &mut self,
        y: &[f64; LEGS],
        hall: &[f64; LEGS],
        u_last: &[f64; LEGS],
    ) -> Option<[(f64, f64, f64, f64, f64); LEGS]> {
        let mut out = [(0.0, 0.0, 0.0, 0.0, 0.0); LEGS];
        if !self.primed {
            for i in 0..LEGS {
                self.legs[i] = LegRes {
                    x: 0.0,
                    xd: 0.0,
                    y: y[i],
                    h: hall[i],
                    fnet: hall[i],
                };
            }
            self.primed = true;
            return None;
        }
        let p = &self.p;
        let lost = Supply {
            supply_pa: p.supply.return_pa,
            return_pa: p.supply.return_pa,
        };
        for i in 0..LEGS {
            let l = &mut self.legs[i];
            let xref = u_last[i] / p.valve.command_full_scale_v;
            let x0 = l.x;
            let x1 = self.phi[0][0] * l.x + self.phi[0][1] * l.xd + self.gam[0] * xref;
            let xd1 = self.phi[1][0] * l.x + self.phi[1][1] * l.xd + self.gam[1] * xref;
            l.x = x1;
            l.xd = xd1;
            let xm = 0.5 * (x0 + x1);
            let fnet = l.h + (hall[i] - l.h) / self.alpha;
            let mode = if xm > 0.0 {
                PressureEstimate::Extending
            } else {
                PressureEstimate::Retracting
            };
            let (p1, p2) = pressures_from_force(p, l.fnet, &p.supply, mode);
            let (p1, p2) = (
                p1.clamp(p.supply.return_pa, p.supply.supply_pa),
                p2.clamp(p.supply.return_pa, p.supply.supply_pa),
            );
            let ds = y[i] - l.y;
            let s = (0.5 * (y[i] + l.y) - self.lmin).clamp(0.0, p.cylinder.stroke_m);
            let nom = Decomposition::new(p, s, 0.0, xm, p1, p2, &p.supply);
            let bad = Decomposition::new(p, s, 0.0, xm, p1, p2, &lost);
            let motion = Decomposition::new(p, s, ds / self.t, 0.0, p1, p2, &p.supply);
            let dmotion = motion.gamma1 * motion.f0 * self.t;
            let dnom = dmotion + self.t * (nom.gamma1 * nom.leakage + nom.gamma2 * nom.g0);
            let dbad = dmotion + self.t * (bad.gamma1 * bad.leakage + bad.gamma2 * bad.g0);
            let kh = -motion.gamma1 * motion.f0 / (ds / self.t);
            out[i] = (
                fnet - l.fnet,
                dnom,
                dbad,
                self.t * nom.gamma2 * nom.g0,
                if kh.is_finite() { kh } else { 2.4e6 },
            );
            l.fnet = fnet;
            l.h = hall[i];
            l.y = y[i];
        }
        Some(out)
    }
}

/// Per-period residual series for every leg: (e = meas - nom, sig = lost - nom, valve).
fn residuals(rec: &Rec, p: ActuatorParams) -> Vec<[(f64, f64, f64, f64); LEGS]> {
    let mut m = Model::new(p, 0.001);
    let mut v = Vec::new();
    for k in 0..rec.y.len() {
        let u_last = if k == 0 { [0.0; LEGS] } else { rec.u[k - 1] };
        match m.step(&rec.y[k], &rec.f[k], &u_last) {
            None => v.push([(0.0, 0.0, 0.0, 2.4e6); LEGS]),
            Some(o) => v.push(o.map(|(d, n, b, vt, kh)| (d - n, b - n, vt, kh))),
        }
    }
    v
}

/// LLR over a window of n periods: (R S - S^2/2) / (sn^2 + (c sum|valve|)^2).
fn llr(
    res: &[[(f64, f64, f64, f64); LEGS]],
    k: usize,
    leg: usize,
    n: usize,
    sn: f64,
    c: f64,
) -> f64 {
    let (mut r, mut s, mut v) = (0.0, 0.0, 0.0);
    for j in k + 1 - n..=k {
        r += res[j][leg].0;
        s += res[j][leg].1;
        v += res[j][leg].2.abs();
    }
    // sn: LVDT noise multiplier on sqrt(2) 30 um through K_h, plus Hall 35 N.
    let kh = res[k][leg].3;
    let noise = (kh * sn * 2f64.sqrt() * 30e-6).powi(2) + 35.0f64.powi(2);
    (r * s - 0.5 * s * s) / (noise + (c * v) * (c * v))
}

#[test]
fn force_residual_separates_supply_loss_from_healthy_runs() {
    let healthy: Vec<(String, Vec<[(f64, f64, f64, f64); LEGS]>)> = [
        ("paper-sine-1ms", 0.0),
        ("paper-sine-1ms", 0.2),
        ("multi-axis-1ms", 0.0),
        ("multi-axis-1ms", 0.2),
        ("paper-step-1ms", 0.0),
        ("paper-step-1ms", 0.2),
    ]
    .iter()
    .map(|&(sc, me)| {
        let (rec, p) = run(sc, Some(me), 10_000, None);
        (format!("{sc} me {me}"), residuals(&rec, p))
    })
    .collect();
    let faults: Vec<(usize, u64, Vec<[(f64, f64, f64, f64); LEGS]>)> =
        [2000u64, 2250, 2500, 2750, 3000, 3500]
            .iter()
            .flat_map(|&at| (0..LEGS).map(move |leg| (leg, at)))
            .map(|(leg, at)| {
                let (rec, p) = run("paper-sine-1ms", Some(0.0), at + 200, Some((leg, at)));
                (leg, at, residuals(&rec, p))
            })
            .collect();
    {
        let res = &healthy[4].1;
        let (n, sn, c) = (10usize, 1.0, 0.05);
        let mut best = (f64::MIN, 0, 0);
        for k in n + 1..res.len() {
            for leg in 0..LEGS {
                let v = llr(res, k, leg, n, sn, c);
                if v > best.0 {
                    best = (v, k, leg);
                }
            }
        }
        eprintln!(
            "step max llr {:.1} at k={} leg {}",
            best.0,
            best.1,
            best.2 + 1
        );
        for k in best.1 - 12..best.1 + 3 {
            let (e, s, v, _) = res[k][best.2];
            eprintln!("  k={k} e={e:.0} sig={s:.0} valve={v:.0}");
        }
    }
    for n in [5usize, 10, 20] {
        for (sn, c) in [(1.0, 0.05), (1.0, 0.1), (1.3, 0.05), (1.3, 0.1)] {
            let mut line = format!("N={n} sn={sn} c={c}:");
            let mut hmax = 0.0f64;
            for (name, res) in &healthy {
                let mut m = f64::MIN;
                for k in n + 1..res.len() {
                    for leg in 0..LEGS {
                        m = m.max(llr(res, k, leg, n, sn, c));
                    }
                }
                hmax = hmax.max(m);
                line += &format!(" [{name}] {m:.1}");
            }
            line += &format!(" | healthy max {hmax:.1} | fault latency at thr = 2x:");
            let thr = 2.0 * hmax.max(1.0);
            for (leg, at, res) in &faults {
                let mut lat = None;
                for k in *at as usize..res.len() {
                    if (0..LEGS).any(|l| llr(res, k, l, n, sn, c) > thr) {
                        let which = (0..LEGS).find(|&l| llr(res, k, l, n, sn, c) > thr).unwrap();
                        lat = Some((k - *at as usize, which == *leg));
                        break;
                    }
                }
                line += &match lat {
                    Some((d, true)) => format!(" {}@{at}:{d}", leg + 1),
                    Some((d, false)) => format!(" {}@{at}:{d}WRONG", leg + 1),
                    None => format!(" {}@{at}:-", leg + 1),
                };
            }
            eprintln!("{line}");
            if n == 5 && sn == 1.3 && c == 0.1 {
                // The shipped choice: healthy below the 15-nat threshold with
                // a margin, every loss in motion found within 10 periods.
                assert!(hmax < 0.6 * 15.0, "healthy max {hmax}");
                for (leg, at, res) in &faults {
                    let first = (*at as usize..res.len())
                        .find(|&k| (0..LEGS).any(|l| llr(res, k, l, n, sn, c) > 15.0));
                    let k = first.unwrap_or(usize::MAX);
                    if [2000, 2250, 2750, 3000].contains(at) {
                        assert!(k - *at as usize <= 10, "leg {} at {at}: {k}", leg + 1);
                        assert!(llr(res, k, *leg, n, sn, c) > 15.0);
                    }
                }
            }
        }
    }
}
