//! The evidence behind the plant's integrator choice (docs/plant.md):
//! stability at the stiffest point and accuracy against a fine reference, for
//! plain RK4 at several steps, RK4 with the stiffness guard, and the
//! exponential RK4 (`integrator.scheme = "exp-rk4"`) with and without it.
//!
//! `cargo run --release -p hal-sim --example integrator_study`

use std::time::Instant;

use nalgebra::DMatrix;

use hal_sim::{IntegratorScheme, Plant, PlantConfig, leg_hydraulics};
use stewart_kin::{PlatformConfig, Pose, Vector6};

const CONFIGS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");

struct Setup {
    platform: PlatformConfig,
    hydraulics: hydraulic_model::ActuatorParams,
    plant: PlantConfig,
}

#[derive(Clone, Copy)]
enum Scenario {
    /// Holding command + 2 V sine at 1 Hz, a different phase per leg.
    Sine,
    /// +-10 V square wave at 1 Hz on all legs: the platform slams between the
    /// end stops, valves saturated, chambers stalled at supply / return.
    Square,
    /// At the bottom, -10 V (into the retracted stops) for 1 s, then +10 V.
    Stall,
    /// The paper's heave step z 0.90 -> 1.40 m under a proportional leg-length
    /// loop (50 V/m on the true lengths, 100 Hz): valves saturate on the way.
    Step,
}

impl Scenario {
    fn name(&self) -> &'static str {
        match self {
            Scenario::Sine => "sine 2 V, 1 Hz",
            Scenario::Square => "square +-10 V, 1 Hz (end stops)",
            Scenario::Stall => "stall at bottom stop, -10 V then +10 V",
            Scenario::Step => "closed-loop heave step 0.90 -> 1.40 m (saturating)",
        }
    }
    fn pose(&self, s: &Setup) -> Pose {
        match self {
            Scenario::Stall | Scenario::Step => Pose::new(0.0, 0.0, 0.90, 0.0, 0.0, 0.0),
            _ => s.platform.geometry.home(),
        }
    }
    fn command(&self, t: f64, hold: &[f64; 6], plant: &Plant, target: &[f64; 6]) -> [f64; 6] {
        let mut u = *hold;
        if let Scenario::Step = self {
            let now = plant.legs().lengths_m;
            for i in 0..6 {
                u[i] = hold[i] + 50.0 * (target[i] - now[i]);
            }
            return u;
        }
        for (i, c) in u.iter_mut().enumerate() {
            *c = match self {
                Scenario::Sine => hold[i] + 2.0 * (2.0 * std::f64::consts::PI * t + i as f64).sin(),
                Scenario::Square => {
                    if (t * 2.0).floor() as i64 % 2 == 0 {
                        10.0
                    } else {
                        -10.0
                    }
                }
                Scenario::Stall => {
                    if t < 1.0 {
                        -10.0
                    } else {
                        10.0
                    }
                }
                Scenario::Step => hold[i],
            };
        }
        u
    }
}

struct Run {
    samples: Vec<(Vector6, [f64; 12])>,
    diverged_at: Option<f64>,
    wall_s: f64,
    extra: u64,
    steps: u64,
    lambda_max: f64,
}

fn run(
    s: &Setup,
    sc: Scenario,
    scheme: IntegratorScheme,
    step_s: f64,
    guard: f64,
    t_end: f64,
) -> Run {
    let mut plant = Plant::at_rest(
        &s.platform.geometry,
        s.platform.gravity_m_s2,
        &s.platform.payload,
        &leg_hydraulics(&s.hydraulics, &s.plant),
        &s.plant.legs,
        step_s,
        &sc.pose(s),
    )
    .expect("scenario pose is reachable");
    plant.set_stiffness_limit(guard).expect("positive");
    plant.set_scheme(scheme);
    let hold = *plant.holding_command_v();
    let top = s
        .platform
        .geometry
        .leg_lengths(&Pose::new(0.0, 0.0, 1.40, 0.0, 0.0, 0.0))
        .expect("reachable");
    let target = [top[0], top[1], top[2], top[3], top[4], top[5]];
    let per = hal_sim::substeps(0.01, step_s).expect("whole number of steps");
    let n = (t_end / 0.01).round() as usize;
    let mut out = Run {
        samples: Vec::with_capacity(n),
        diverged_at: None,
        wall_s: 0.0,
        extra: 0,
        steps: 0,
        lambda_max: 0.0,
    };
    let t0 = Instant::now();
    'outer: for k in 0..n {
        let t = k as f64 * 0.01;
        plant
            .set_valve_commands_v(&sc.command(t, &hold, &plant, &target))
            .expect("finite");
        for _ in 0..per {
            out.lambda_max = out.lambda_max.max(plant.stiffest_rate_1_s());
            if plant.step().is_err() {
                out.diverged_at = Some(plant.time_s());
                break 'outer;
            }
            out.steps += 1;
        }
        let q = plant.pose().to_vector();
        let mut p = [0.0; 12];
        for (i, l) in plant.state().legs.iter().enumerate() {
            p[2 * i] = l.p1_pa;
            p[2 * i + 1] = l.p2_pa;
        }
        // A run that leaves the physical range has diverged even if finite.
        if !(q.amax() < 10.0 && p.iter().all(|x| x.abs() < 1e9)) {
            out.diverged_at = Some(plant.time_s());
            break;
        }
        out.samples.push((q, p));
    }
    out.wall_s = t0.elapsed().as_secs_f64();
    out.extra = plant.extra_substeps();
    out
}

/// Pack / unpack the plant state as 37 numbers.
fn pack(p: &Plant) -> Vec<f64> {
    p.state().components().to_vec()
}

fn unpack(p: &mut Plant, v: &[f64]) {
    let mut s = *p.state();
    s.position_m = nalgebra::Vector3::new(v[0], v[1], v[2]);
    s.orientation = nalgebra::Quaternion::from(nalgebra::Vector4::new(v[3], v[4], v[5], v[6]));
    s.velocity_mps = nalgebra::Vector3::new(v[7], v[8], v[9]);
    s.angular_velocity_rad_s = nalgebra::Vector3::new(v[10], v[11], v[12]);
    for (i, l) in s.legs.iter_mut().enumerate() {
        let b = 13 + 4 * i;
        *l = hydraulic_model::LegState {
            spool_pos: v[b],
            spool_vel: v[b + 1],
            p1_pa: v[b + 2],
            p2_pa: v[b + 3],
        };
    }
    p.set_state(s).expect("finite");
}

fn rate(p: &Plant) -> Vec<f64> {
    p.state_derivative().components().to_vec()
}

/// Eigenvalues of the plant linearised at its current state (central
/// differences, states scaled so pressures and positions are comparable).
fn print_modes(label: &str, plant: &Plant) {
    let mut p = plant.clone();
    let x0 = pack(&p);
    let scale: Vec<f64> = (0..37)
        .map(|k| {
            if k >= 13 && (k - 13) % 4 >= 2 {
                1e5
            } else {
                1e-3
            }
        })
        .collect();
    let mut jac = DMatrix::<f64>::zeros(37, 37);
    for k in 0..37 {
        let h = 1e-4 * scale[k];
        let mut xp = x0.clone();
        xp[k] += h;
        unpack(&mut p, &xp);
        let fp = rate(&p);
        let mut xm = x0.clone();
        xm[k] -= h;
        unpack(&mut p, &xm);
        let fm = rate(&p);
        for r in 0..37 {
            jac[(r, k)] = (fp[r] - fm[r]) / (2.0 * h) * scale[k] / scale[r];
        }
    }
    let ev = jac.complex_eigenvalues();
    let mut osc: Vec<(f64, f64)> = ev
        .iter()
        .filter(|z| z.im > 1.0)
        .map(|z| (z.norm() / (2.0 * std::f64::consts::PI), -z.re / z.norm()))
        .collect();
    osc.sort_by(|a, b| a.0.total_cmp(&b.0));
    let fastest = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let real_fastest = ev
        .iter()
        .filter(|z| z.im.abs() < 1e-6)
        .map(|z| -z.re)
        .fold(0.0, f64::max);
    println!(
        "\n{label}: largest |lambda| = {fastest:.3e} 1/s (largest real decay {real_fastest:.3e} 1/s; plain-RK4 step limit 2.785/|lambda| = {:.2e} s)",
        2.785 / fastest
    );
    println!(
        "oscillatory modes (undamped Hz, damping ratio): {}",
        osc.iter()
            .map(|(f, z)| format!("{f:.1} Hz/{z:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
}

/// The linearised plant's modes at three operating points.
fn print_mode_studies(s: &Setup) -> Result<(), Box<dyn std::error::Error>> {
    // Modes of the linearised plant: at home at rest (valves at null), and at the
    // stiffest point (on the retracted stops, valves fully open downwards),
    // reached by guarded RK4 at 2e-4 s whatever plant.toml ships.
    let rk4_2e4 = PlantConfig {
        scheme: IntegratorScheme::Rk4,
        step_s: 2e-4,
        ..s.plant
    };
    let home = Plant::from_configs_at_rest(
        &s.platform,
        &s.hydraulics,
        &rk4_2e4,
        &s.platform.geometry.home(),
    )?;
    print_modes("home, at rest, valves at null", &home);
    let mut mid = home.clone();
    let mut u = *mid.holding_command_v();
    for c in u.iter_mut() {
        *c += 5.0;
    }
    mid.set_valve_commands_v(&u)?;
    mid.advance_steps(200)?;
    print_modes("home, extending at 5 V (valves half open)", &mid);
    let mut stall = Plant::from_configs_at_rest(
        &s.platform,
        &s.hydraulics,
        &rk4_2e4,
        &Pose::new(0.0, 0.0, 0.90, 0.0, 0.0, 0.0),
    )?;
    stall.set_stiffness_limit(2.5)?;
    stall.set_valve_commands_v(&[-10.0; 6])?;
    stall.advance_steps(2500)?;
    print_modes(
        "on the retracted stops, valves fully open downwards",
        &stall,
    );
    Ok(())
}

/// Each integration scheme at its steps against the fine RK4 reference, per
/// scenario: a markdown table.
fn print_scheme_tables(s: &Setup) {
    let t_end = 2.0;
    let (rk4, exp) = (IntegratorScheme::Rk4, IntegratorScheme::ExpRk4);
    let off = f64::INFINITY;
    // Each method (name, scheme, stiffness guard) at its steps.
    let families: [(&str, IntegratorScheme, f64, &[f64]); 5] = [
        ("RK4", rk4, off, &[5e-5, 1e-4, 1.25e-4, 2e-4]),
        (
            "RK4 + guard 2.5",
            rk4,
            2.5,
            &[1e-4, 2e-4, 2.5e-4, 5e-4, 1e-3],
        ),
        ("exp-RK4", exp, off, &[2e-4, 5e-4, 1e-3]),
        ("exp-RK4 + guard 2.5", exp, 2.5, &[5e-4, 1e-3]),
        ("exp-RK4 + guard 10", exp, 10.0, &[1e-3]),
    ];
    let methods: Vec<(&str, IntegratorScheme, f64, f64)> = families
        .iter()
        .flat_map(|&(name, scheme, guard, steps)| {
            steps.iter().map(move |&h| (name, scheme, h, guard))
        })
        .collect();
    for sc in [
        Scenario::Sine,
        Scenario::Step,
        Scenario::Square,
        Scenario::Stall,
    ] {
        let reference = run(s, sc, rk4, 1e-5, 2.5, t_end);
        println!(
            "\n### {} (2 s; reference RK4 at 1e-5 s, max stiff rate {:.3e} 1/s)\n",
            sc.name(),
            reference.lambda_max
        );
        println!(
            "| method | step (s) | result | max pose error (m or rad) | max pressure error (bar) | extra sub-steps | wall per simulated s (ms) |"
        );
        println!("|---|---|---|---|---|---|---|");
        for &(name, scheme, h, guard) in &methods {
            let r = run(s, sc, scheme, h, guard, t_end);
            println!("{}", table_row(name, h, &r, &reference, t_end));
        }
    }
}

/// One row of a scheme table: `r` against the `reference` run.
fn table_row(name: &str, h: f64, r: &Run, reference: &Run, t_end: f64) -> String {
    let (mut dq, mut dp) = (0.0f64, 0.0f64);
    for ((qa, pa), (qb, pb)) in r.samples.iter().zip(reference.samples.iter()) {
        dq = dq.max((qa - qb).amax());
        for (x, y) in pa.iter().zip(pb.iter()) {
            dp = dp.max((x - y).abs());
        }
    }
    let result = match r.diverged_at {
        Some(t) => format!("diverged at {t:.4} s"),
        None => "stable".to_owned(),
    };
    format!(
        "| {name} | {h:.2e} | {result} | {} | {} | {:.2} % | {:.1} |",
        if r.diverged_at.is_some() {
            "-".to_owned()
        } else {
            format!("{dq:.2e}")
        },
        if r.diverged_at.is_some() {
            "-".to_owned()
        } else {
            format!("{:.2e}", dp / 1e5)
        },
        100.0 * r.extra as f64 / r.steps.max(1) as f64,
        1e3 * r.wall_s / t_end
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let s = Setup {
        platform: PlatformConfig::load(format!("{CONFIGS}/geometry.toml"))?,
        hydraulics: hydraulic_model::load_params(format!("{CONFIGS}/hydraulics.toml"))?,
        plant: PlantConfig::load(format!("{CONFIGS}/plant.toml"))?,
    };
    print_mode_studies(&s)?;
    print_scheme_tables(&s);
    Ok(())
}
