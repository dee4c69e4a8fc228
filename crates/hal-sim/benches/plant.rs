//! Plant speed: one step, and 10 s of simulated time with open-loop valve
//! commands through the SimRig (sensors included), by the scheme and step of
//! `configs/plant.toml`, by the exponential RK4 at 1e-3 s, and by RK4 at
//! 2e-4 s (the default before 1e-3 s) and 1e-4 s (end-stop and energy
//! studies), each with the stiffness guard of plant.toml.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hal_sim::{IntegratorScheme, Plant, PlantConfig, SimRig};
use hal_traits::{TimeBase, ValveCommand, ValveOutputs};
use stewart_kin::PlatformConfig;

const CONFIGS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");

fn rig_with_step(scheme: IntegratorScheme, step_s: f64) -> SimRig {
    let platform = PlatformConfig::load(format!("{CONFIGS}/geometry.toml")).expect("geometry");
    let hydraulics =
        hydraulic_model::load_params(format!("{CONFIGS}/hydraulics.toml")).expect("hydraulics");
    let mut config = PlantConfig::load(format!("{CONFIGS}/plant.toml")).expect("plant");
    config.step_s = step_s;
    config.scheme = scheme;
    let plant =
        Plant::from_configs_at_rest(&platform, &hydraulics, &config, &platform.geometry.home())
            .expect("at rest");
    let mut rig = SimRig::new(plant, &config).expect("rig");
    rig.start_holding();
    rig
}

fn ten_seconds(scheme: IntegratorScheme, step_s: f64) -> f64 {
    let mut rig = rig_with_step(scheme, step_s);
    let hold = *rig.plant().holding_command_v();
    for k in 0..1000 {
        let t = k as f64 * 0.01;
        let mut u = hold;
        for (i, c) in u.iter_mut().enumerate() {
            *c += 1.5 * (2.0 * std::f64::consts::PI * 0.5 * t + i as f64).sin();
        }
        rig.write_valves(&ValveCommand::new(u).expect("finite"))
            .expect("dac");
        rig.wait_next_period().expect("stable");
    }
    rig.plant().pose().position_m.z
}

fn bench(c: &mut Criterion) {
    let shipped = PlantConfig::load(format!("{CONFIGS}/plant.toml")).expect("plant");
    let runs = [
        (
            format!("shipped {:?} {:e} s", shipped.scheme, shipped.step_s),
            shipped.scheme,
            shipped.step_s,
        ),
        ("ExpRk4 1e-3 s".to_string(), IntegratorScheme::ExpRk4, 1e-3),
        ("Rk4 2e-4 s".to_string(), IntegratorScheme::Rk4, 2e-4),
        ("Rk4 1e-4 s".to_string(), IntegratorScheme::Rk4, 1e-4),
    ];
    for (label, scheme, step) in &runs {
        let rig = rig_with_step(*scheme, *step);
        let mut start = rig.plant().clone();
        let mut u = *start.holding_command_v();
        u[0] += 0.5;
        u[3] -= 0.5;
        start.set_valve_commands_v(&u).expect("finite");
        let mut plant = start.clone();
        c.bench_function(&format!("plant step ({label}, 6 legs + leg parts)"), |b| {
            b.iter(|| {
                // Stay inside the stroke: restart from the initial state now and then.
                if plant.time_s() > 0.2 {
                    plant = start.clone();
                }
                black_box(plant.step().expect("stable"))
            })
        });
    }
    let mut g = c.benchmark_group("open loop 10 s simulated");
    g.sample_size(10);
    for (label, scheme, step) in &runs {
        g.bench_function(format!("{label} (100 Hz commands, sensors)"), |b| {
            b.iter(|| black_box(ten_seconds(*scheme, *step)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
