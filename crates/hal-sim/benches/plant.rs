//! Plant speed: one RK4 step, and 10 s of simulated time with open-loop valve
//! commands through the SimRig (sensors included). Target (issue): 10 s in
//! <= 100 ms, i.e. at least 100 times faster than real time.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hal_sim::SimRig;
use hal_traits::{TimeBase, ValveCommand, ValveOutputs};

const CONFIGS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");

fn moving_rig() -> SimRig {
    let mut rig = SimRig::from_config_dir(CONFIGS, None).expect("shipped configs load");
    rig.start_holding();
    rig
}

fn bench(c: &mut Criterion) {
    let mut rig = moving_rig();
    let mut u = *rig.plant().holding_command_v();
    u[0] += 0.5;
    u[3] -= 0.5;
    rig.plant_mut().set_valve_commands_v(&u).expect("finite");
    let mut plant = rig.plant().clone();
    c.bench_function("plant step (RK4, 1e-4 s, 6 legs + leg parts)", |b| {
        b.iter(|| {
            // Keep it in the stroke: restart from the initial state now and then.
            if plant.time_s() > 0.2 {
                plant = rig.plant().clone();
            }
            black_box(plant.step().expect("stable"))
        })
    });

    let mut g = c.benchmark_group("open loop");
    g.sample_size(10);
    g.bench_function(
        "10 s simulated (1e5 steps, 100 Hz commands, sensors)",
        |b| {
            b.iter(|| {
                let mut rig = moving_rig();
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
                black_box(rig.plant().pose())
            })
        },
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
